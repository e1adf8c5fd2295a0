//! `formica-host eval`: every method on seeded evaluation scenarios; prints the
//! Table-1-shaped table and optionally writes the JSON (see `crate::eval`).

use super::method_args::MethodArgs;
use super::scenario_args::ScenarioArgs;
use crate::eval::{run, EvalConfig};
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `eval`.
#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// Scenario preset and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Number of scenarios (indices 0..N of the seed).
    #[arg(long, default_value_t = 100)]
    pub scenarios: usize,
    /// Seed of the evaluation scenarios.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Comma-separated methods: amf, greedy, milp, auction, formica.
    #[arg(long, value_delimiter = ',', default_value = "amf,greedy,milp,auction")]
    pub methods: Vec<String>,
    /// Method settings.
    #[command(flatten)]
    pub method: MethodArgs,
    /// The radio of `cbba`, `formica-claims`, `greedy-claims`.
    #[command(flatten)]
    pub net: super::net_args::NetArgs,
    /// Write the JSON results here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// Runs `eval`.
///
/// # Errors
/// Bad arguments, a failed evaluation, or a JSON file that cannot be written.
pub fn run_eval(args: EvalArgs) -> anyhow::Result<()> {
    let config = EvalConfig {
        scale: args.scenario.scale,
        params: args.scenario.params(),
        scenarios: args.scenarios,
        seed: args.seed,
        methods: args
            .methods
            .iter()
            .map(|m| m.trim().to_string())
            .filter(|m| !m.is_empty())
            .collect(),
        options: crate::methods::MethodOptions {
            net: args.net.config()?,
            ..args.method.options(10.0)?
        },
        jobs: args.jobs,
        progress: !args.quiet,
    };
    let report = run(&config)?;
    print!("{}", report.table());
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report.to_json())?;
        crate::atomic::write(path, text + "\n")
            .with_context(|| format!("cannot write {}", path.display()))?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}
