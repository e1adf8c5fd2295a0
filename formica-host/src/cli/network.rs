//! `formica-host network`: the loss / range / round-budget sweep of the protocols over the
//! radio beside the radio-free methods (see `crate::network_sweep`, docs/network.md).

use super::net_args::NetArgs;
use crate::network_sweep::{run, NetScale, SweepConfig};
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `network`.
#[derive(Debug, Clone, clap::Args)]
pub struct NetworkArgs {
    /// Scale: small (16 robots, 64 tasks), mid (64, 256, 600 x 400) or large (256, 4096).
    #[arg(long, value_enum, default_value_t = NetScale::Small)]
    pub scale: NetScale,
    /// Number of scenarios (default: 100 small, 20 mid, 5 large).
    #[arg(long)]
    pub scenarios: Option<usize>,
    /// Seed of the evaluation scenarios.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Comma-separated methods.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "cbba,formica-claims,greedy-claims,formica,greedy,mfe,auction"
    )]
    pub methods: Vec<String>,
    /// Learned model for `formica` and `formica-claims`.
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
    /// Loss axis (unlimited range).
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "0,0.1,0.2,0.3,0.5,0.7,0.9"
    )]
    pub losses: Vec<f64>,
    /// Range axis, multiples of the connectivity radius (no loss).
    #[arg(long, value_delimiter = ',', default_value = "0.5,0.75,1,1.5,2,3")]
    pub ranges: Vec<f64>,
    /// Round budgets (`unlimited`: until settled).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,5,10,unlimited")]
    pub budgets: Vec<String>,
    /// Mean burst length of the bursty-loss axis (0: no burst axis).
    #[arg(long, default_value_t = 4.0)]
    pub burst: f64,
    /// Packet size, failures and seed of every point (`--net-loss`, `--net-range`,
    /// `--net-burst` and `--net-rounds` are set by the sweep and ignored here).
    #[command(flatten)]
    pub net: NetArgs,
    /// Output folder (JSON, table, figures).
    #[arg(long, default_value = "report/network")]
    pub out_dir: PathBuf,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
}

/// Runs `network`.
///
/// # Errors
/// Bad arguments, a failed run, or files that cannot be written.
pub fn run_network(args: NetworkArgs) -> anyhow::Result<()> {
    let budgets = args
        .budgets
        .iter()
        .map(|b| match b.trim() {
            "unlimited" | "inf" => Ok(None),
            k => k
                .parse::<u32>()
                .map(Some)
                .with_context(|| format!("--budgets: `{k}` is not a round count")),
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let base = args.net.config()?;
    let scenarios = args.scenarios.unwrap_or(match args.scale {
        NetScale::Small => 100,
        NetScale::Mid => 20,
        NetScale::Large => 5,
    });
    let cfg = SweepConfig {
        scale: args.scale,
        params: args.scale.params(),
        scenarios,
        seed: args.seed,
        methods: args
            .methods
            .iter()
            .map(|m| m.trim().to_string())
            .filter(|m| !m.is_empty())
            .collect(),
        model: args.model.clone(),
        losses: args.losses.clone(),
        ranges: args.ranges.clone(),
        budgets,
        burst: (args.burst > 0.0).then_some(args.burst),
        base,
        jobs: args.jobs,
    };
    let report = run(&cfg)?;
    let table = report.table();
    print!("{table}");
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("cannot create {}", args.out_dir.display()))?;
    let json = args.out_dir.join("network.json");
    std::fs::write(
        &json,
        serde_json::to_string_pretty(&report.to_json())? + "\n",
    )
    .with_context(|| format!("cannot write {}", json.display()))?;
    std::fs::write(args.out_dir.join("network.txt"), &table)?;
    let figs = report.figures(&args.out_dir)?;
    eprintln!(
        "wrote {} and {} figures ({:.1} s)",
        json.display(),
        figs.len(),
        report.seconds
    );
    Ok(())
}
