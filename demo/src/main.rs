//! `formica-demo`: the whole pipeline on built-in defaults into a report folder (see the
//! library docs and docs/demo.md). Progress lines go to stderr; the report's path to stdout.
//!
//! ```text
//! formica-demo [--out DIR] [--quick] [--seed S] [--eval-seed S] [--small-scenarios N]
//!              [--large-scenarios N] [--milp-time-limit SECS] [--large-milp]
//!              [--large-mfe | --no-large-mfe]
//!              [--steps1 N --steps2 N] [--calib-scenarios N] [--act-bits 8|16]
//!              [--export-rule LEVEL,SHIFT] [--sim-small N] [--sim-large N]
//!              [--network-scenarios N]
//!              [--extra-methods LIST] [--jobs N]
//! ```

use clap::Parser;
use formica_demo::{run, DemoConfig};
use std::path::PathBuf;

/// The whole FORMICA pipeline: train (paper and best presets), evaluate small and large
/// against every baseline, export the int8 blob, simulate the swarm, write a report folder.
#[derive(Debug, Parser)]
#[command(name = "formica-demo", version, about)]
struct Args {
    /// The report folder.
    #[arg(long, default_value = "report", value_name = "DIR")]
    out: PathBuf,
    /// Smoke run: 20 + 20 training steps, 3 small and 3 large scenarios, MILP at 0.5 s,
    /// calibration on 2 + 2, 3 small and 1 large simulated scenarios (options below still
    /// override).
    #[arg(long)]
    quick: bool,
    /// Training seed.
    #[arg(long)]
    seed: Option<u64>,
    /// Evaluation and simulation seed.
    #[arg(long)]
    eval_seed: Option<u64>,
    /// Phase 1 steps instead of the presets' (needs --steps2).
    #[arg(long, requires = "steps2")]
    steps1: Option<u32>,
    /// Phase 2 steps instead of the presets' (needs --steps1).
    #[arg(long, requires = "steps1")]
    steps2: Option<u32>,
    /// Small evaluation scenarios [100; quick 3].
    #[arg(long)]
    small_scenarios: Option<usize>,
    /// Large evaluation scenarios, 0 for none [20; quick 3].
    #[arg(long)]
    large_scenarios: Option<usize>,
    /// MILP time limit per scenario, seconds [2; quick 0.5].
    #[arg(long, value_name = "SECS", value_parser = formica_host::cli::parse::positive_f64)]
    milp_time_limit: Option<f64>,
    /// Also run the MILP at the large preset (minutes per scenario).
    #[arg(long)]
    large_milp: bool,
    /// Run `mfe` at the large preset even with --quick (on by default otherwise).
    #[arg(long, conflicts_with = "no_large_mfe")]
    large_mfe: bool,
    /// No `mfe` at the large preset (about 5 s per scenario).
    #[arg(long)]
    no_large_mfe: bool,
    /// More registry methods for the small evaluation, comma-separated (e.g. milp-cbc).
    #[arg(long, value_delimiter = ',', value_name = "LIST")]
    extra_methods: Vec<String>,
    /// Calibration scenarios of each preset for the export [16; quick 2].
    #[arg(long)]
    calib_scenarios: Option<u32>,
    /// Activation width of the exported blob, 8 or 16 (weights are int8 either way) [16].
    #[arg(long, value_parser = formica_host::cli::parse::act_bits)]
    act_bits: Option<u8>,
    /// Quantile rule `LEVEL,SHIFT` for the blob when it cannot hold the model's own rule
    /// (every rule the presets train fits in it) [0.7,0].
    #[arg(long, value_parser = parse_rule, value_name = "LEVEL,SHIFT")]
    export_rule: Option<(f32, f32)>,
    /// Simulated small scenarios, 0 for none [10; quick 3].
    #[arg(long)]
    sim_small: Option<u32>,
    /// Simulated large scenarios, 0 for none [2; quick 1].
    #[arg(long)]
    sim_large: Option<u32>,
    /// Evaluation worker threads [one per core].
    #[arg(long)]
    jobs: Option<usize>,
    /// Small scenarios of the radio stage's network sweep, 0 for none [20; quick 2].
    #[arg(long)]
    network_scenarios: Option<usize>,
}

/// `LEVEL,SHIFT` with a level in [0, 1] and a finite shift.
fn parse_rule(s: &str) -> Result<(f32, f32), String> {
    let (l, r) = s
        .split_once(',')
        .ok_or_else(|| format!("expected LEVEL,SHIFT, got `{s}`"))?;
    let level: f32 = l.trim().parse().map_err(|e| format!("level `{l}`: {e}"))?;
    let shift: f32 = r.trim().parse().map_err(|e| format!("shift `{r}`: {e}"))?;
    if !(0.0..=1.0).contains(&level) || !shift.is_finite() {
        return Err(format!(
            "level must be in [0, 1] and shift finite, got {level}, {shift}"
        ));
    }
    Ok((level, shift))
}

fn main() -> std::process::ExitCode {
    formica_host::cli::exit::main_with(run_demo)
}

fn run_demo(a: Args) -> anyhow::Result<()> {
    let mut cfg = if a.quick {
        DemoConfig::quick(&a.out)
    } else {
        DemoConfig::full(&a.out)
    };
    cfg.seed = a.seed.unwrap_or(cfg.seed);
    cfg.eval_seed = a.eval_seed.unwrap_or(cfg.eval_seed);
    if let (Some(s1), Some(s2)) = (a.steps1, a.steps2) {
        cfg.steps = Some((s1, s2));
    }
    cfg.small_scenarios = a.small_scenarios.unwrap_or(cfg.small_scenarios);
    cfg.large_scenarios = a.large_scenarios.unwrap_or(cfg.large_scenarios);
    cfg.milp_time_limit = a.milp_time_limit.unwrap_or(cfg.milp_time_limit);
    cfg.large_milp = a.large_milp;
    cfg.large_mfe = (cfg.large_mfe || a.large_mfe) && !a.no_large_mfe;
    cfg.extra_methods = a.extra_methods;
    cfg.calib_scenarios = a.calib_scenarios.unwrap_or(cfg.calib_scenarios);
    cfg.act_bits = a.act_bits.unwrap_or(cfg.act_bits);
    if let Some((level, shift)) = a.export_rule {
        cfg.fallback_rule = formica_core::quantile::QuantileRule { level, shift };
    }
    cfg.sim_small = a.sim_small.unwrap_or(cfg.sim_small);
    cfg.sim_large = a.sim_large.unwrap_or(cfg.sim_large);
    cfg.jobs = a.jobs.or(cfg.jobs);
    cfg.network_scenarios = a.network_scenarios.unwrap_or(cfg.network_scenarios);
    cfg.command_line = std::iter::once("formica-demo".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ");
    let outcome = run(&cfg, &mut |line| eprintln!("[demo] {line}"))?;
    println!("{}", outcome.summary.display());
    Ok(())
}
