//! `formica-host bench`: wall time per scenario of each method at both scales (see
//! `crate::bench` for the protocol).

use super::method_args::MethodArgs;
use crate::bench::{run, table, BenchConfig};
use crate::scenario::Preset;
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `bench`.
#[derive(Debug, Clone, clap::Args)]
pub struct BenchArgs {
    /// Comma-separated scales.
    #[arg(long, value_enum, value_delimiter = ',', default_value = "small,large")]
    pub scales: Vec<Preset>,
    /// Comma-separated methods.
    #[arg(long, value_delimiter = ',', default_value = "amf,greedy,auction,milp")]
    pub methods: Vec<String>,
    /// Distinct scenarios per scale.
    #[arg(long, default_value_t = 3)]
    pub scenarios: usize,
    /// Timed passes over the scenarios.
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Untimed warm-up calls.
    #[arg(long, default_value_t = 1)]
    pub warmup: usize,
    /// Seed of the evaluation scenarios.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also time the MILP at the large preset (one call per scenario, to its time limit).
    #[arg(long)]
    pub milp_large: bool,
    /// Method settings (the MILP time limit defaults to 1 s here).
    #[command(flatten)]
    pub method: MethodArgs,
    /// Write the rows as JSON here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

/// Runs `bench`.
///
/// # Errors
/// Bad arguments, a failed method, or a JSON file that cannot be written.
pub fn run_bench(args: BenchArgs) -> anyhow::Result<()> {
    let cfg = BenchConfig {
        scales: args.scales,
        methods: args.methods.iter().map(|m| m.trim().to_string()).collect(),
        scenarios: args.scenarios,
        repeats: args.repeats,
        warmup: args.warmup,
        seed: args.seed,
        options: args.method.options(1.0)?,
        milp_large: args.milp_large,
    };
    let rows = run(&cfg)?;
    print!("{}", table(&rows));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&rows)?;
        crate::atomic::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
