//! `formica-host seeds`: one model per training seed, each evaluated on the same evaluation
//! scenarios at the small and the large preset; prints the per-seed table with mean ± std
//! over seeds and the worst seed, and optionally writes the JSON (see `crate::seeds`).

use super::train::TrainOptions;
use crate::scenario::Preset;
use crate::seeds::{parse_seeds, sweep, EvalScale, SeedsConfig};
use anyhow::Context;
use std::path::PathBuf;

/// Arguments of `seeds`.
#[derive(Debug, Clone, clap::Args)]
pub struct SeedsArgs {
    /// Training seeds: a range `1-8`, a list `1,3,424242`, or both (`1-4,9`).
    #[arg(long, default_value = "1-8")]
    pub seeds: String,
    /// The preset and every hyper-parameter, as for `train`.
    #[command(flatten)]
    pub train: TrainOptions,
    /// Small-preset evaluation scenarios per model.
    #[arg(long, default_value_t = 100)]
    pub small_scenarios: u64,
    /// Evaluation seed of the small scenarios (never used by training).
    #[arg(long, default_value_t = 777)]
    pub small_seed: u64,
    /// Large-preset evaluation scenarios per model (0: small only).
    #[arg(long, default_value_t = 8)]
    pub large_scenarios: u64,
    /// Evaluation seed of the large scenarios (never used by training).
    #[arg(long, default_value_t = 778)]
    pub large_seed: u64,
    /// Also evaluate `mfe` on the same scenarios (about 10 s per large scenario).
    #[arg(long)]
    pub mfe: bool,
    /// Write each seed's checkpoint into this folder as `seed-S.ckpt`.
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// Evaluate the checkpoints `seed-S.ckpt` of this folder (a sweep's `--out-dir`) instead
    /// of training: the same models on other evaluation seeds.
    #[arg(long, value_name = "DIR", conflicts_with = "out_dir")]
    pub models: Option<PathBuf>,
    /// Write the JSON results here.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

/// Runs `seeds`.
///
/// # Errors
/// A malformed seed list, bad training options, a failed run, or a JSON file that cannot be
/// written.
pub fn run_seeds(args: SeedsArgs) -> anyhow::Result<()> {
    let seeds = parse_seeds(&args.seeds)?;
    let base = args.train.config(seeds.first().copied().unwrap_or(1))?;
    base.check()?;
    let mut scales = vec![EvalScale::preset(
        Preset::Small,
        args.small_scenarios,
        args.small_seed,
    )];
    if args.large_scenarios > 0 {
        scales.push(EvalScale::preset(
            Preset::Large,
            args.large_scenarios,
            args.large_seed,
        ));
    }
    scales.retain(|s| s.scenarios > 0);
    let cfg = SeedsConfig {
        seeds,
        base,
        scales,
        with_mfe: args.mfe,
        out_dir: args.out_dir.clone(),
        models: args.models.clone(),
    };
    if let Some(dir) = &args.out_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let report = sweep(&cfg, &mut |line| eprintln!("{line}"))?;
    print!("{}", report.table());
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report)?;
        crate::atomic::write(path, text).with_context(|| format!("writing {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}
