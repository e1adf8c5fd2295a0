//! The training-seed sweep (`formica-host seeds`): train one model per seed with the same
//! configuration, evaluate every model on the same evaluation scenarios at two scales against
//! greedy (and optionally `mfe`), and summarise the distribution over seeds (mean ± std,
//! worst seed, spread). What a method delivers is that distribution, not one seed's figure
//! (docs/training.md, "Seed sweep").
//!
//! The evaluation scenarios (`Domain::Eval`, their own seeds) are never used by training or
//! by any choice inside it, so the sweep measures what a user who retrains gets.
//! Training runs one seed after another (each single-threaded but for its teacher); the
//! evaluation of a model runs its scenarios on rayon. Everything is deterministic.

use crate::checkpoint::Checkpoint;
use crate::formica::policy_from_checkpoint;
use crate::methods::{policy_by_name, MethodOptions};
use crate::metrics::evaluate;
use crate::policy::{Policy, PolicyError};
use crate::scenario::{generate, Domain, Preset, ScenarioParams};
use crate::stats::{summary, Summary};
use crate::train::{train, TrainConfig, TrainError};
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Instant;

/// Which seeds to train, parsed from `1-8`, `1,3,424242` or a mix (`1-4,9`).
///
/// # Errors
/// [`SeedsError::Range`] for an empty list, a malformed item, a range whose end is below
/// its start, a repeated seed, or more than 1000 seeds.
///
/// # Examples
/// ```
/// use formica_host::seeds::parse_seeds;
/// assert_eq!(parse_seeds("1-3,424242").unwrap(), vec![1, 2, 3, 424242]);
/// assert!(parse_seeds("").is_err());
/// assert!(parse_seeds("5-2").is_err());
/// assert!(parse_seeds("1,x").is_err());
/// ```
pub fn parse_seeds(text: &str) -> Result<Vec<u64>, SeedsError> {
    let bad = |why: &str| SeedsError::Range(format!("`{text}`: {why}"));
    let mut out: Vec<u64> = Vec::new();
    for item in text.split(',').map(str::trim) {
        if item.is_empty() {
            return Err(bad("empty item (expected e.g. 1-8 or 1,3,424242)"));
        }
        let (a, b) = match item.split_once('-') {
            Some((a, b)) => (a.trim(), b.trim()),
            None => (item, item),
        };
        let parse = |v: &str| {
            v.parse::<u64>()
                .map_err(|_| bad(&format!("`{v}` is not a whole number")))
        };
        let (a, b) = (parse(a)?, parse(b)?);
        if b < a {
            return Err(bad(&format!("range {a}-{b} ends before it starts")));
        }
        if b - a >= 1000 || out.len() as u64 + (b - a) >= 1000 {
            return Err(bad("more than 1000 seeds"));
        }
        for s in a..=b {
            if out.contains(&s) {
                return Err(bad(&format!("seed {s} is listed twice")));
            }
            out.push(s);
        }
    }
    Ok(out)
}

/// One evaluation scale of the sweep.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EvalScale {
    /// A name for the tables (`small`, `large`, …).
    pub name: String,
    /// Generator parameters.
    pub params: ScenarioParams,
    /// Scenarios (indices `0..scenarios`).
    pub scenarios: u64,
    /// Seed of the `Domain::Eval` scenarios.
    pub seed: u64,
}

impl EvalScale {
    /// `scenarios` scenarios of `preset` with evaluation seed `seed`.
    pub fn preset(preset: Preset, scenarios: u64, seed: u64) -> Self {
        Self {
            name: match preset {
                Preset::Small => "small",
                Preset::Large => "large",
            }
            .to_string(),
            params: ScenarioParams::preset(preset),
            scenarios,
            seed,
        }
    }
}

/// What to sweep.
#[derive(Debug, Clone)]
pub struct SeedsConfig {
    /// Training seeds.
    pub seeds: Vec<u64>,
    /// The training configuration of seed `s` is `make(s)`.
    pub base: TrainConfig,
    /// Evaluation scales.
    pub scales: Vec<EvalScale>,
    /// Also evaluate `mfe` (the equilibrium the model learns from; costly at the large
    /// preset: seconds per scenario).
    pub with_mfe: bool,
    /// Write each seed's checkpoint here as `seed-S.ckpt`.
    pub out_dir: Option<std::path::PathBuf>,
    /// Read each seed's checkpoint `seed-S.ckpt` from here instead of training it (its
    /// `train_seconds` is then 0).
    pub models: Option<std::path::PathBuf>,
}

/// Why a sweep cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SeedsError {
    /// A malformed seed list.
    #[error("--seeds {0}")]
    Range(String),
    /// Nothing to evaluate.
    #[error("no evaluation scale has scenarios")]
    NoScenarios,
    /// Training a seed failed.
    #[error("training seed {seed}: {source}")]
    Train {
        /// The seed.
        seed: u64,
        /// Why.
        source: TrainError,
    },
    /// A trained model does not load as a policy.
    #[error("seed {seed}: {reason}")]
    Model {
        /// The seed.
        seed: u64,
        /// Why.
        reason: String,
    },
    /// A method failed on a scenario.
    #[error("{scale} scenario {index}, method `{method}`: {reason}")]
    Eval {
        /// Scale name.
        scale: String,
        /// Scenario index.
        index: u64,
        /// Method.
        method: String,
        /// Why.
        reason: String,
    },
}

/// One model (or reference method) on one scale.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaleResult {
    /// Scale name.
    pub scale: String,
    /// Objective per scenario.
    pub objectives: Vec<f64>,
    /// Mean objective.
    pub mean: f64,
    /// Mean of the per-scenario ratios to greedy.
    pub ratio_to_greedy: f64,
    /// Scenarios strictly better than greedy, out of `objectives.len()`.
    pub wins: usize,
    /// Mean number of tasks taken by two or more robots.
    pub conflicts: f64,
    /// Mean coverage (share of tasks taken by someone).
    pub coverage: f64,
}

/// One seed's model.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedResult {
    /// Training seed.
    pub seed: u64,
    /// Training wall time, seconds (not reproducible; reported only).
    pub train_seconds: f64,
    /// Per scale.
    pub scales: Vec<ScaleResult>,
}

/// The distribution over seeds on one scale.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScaleSummary {
    /// Scale name.
    pub scale: String,
    /// Greedy's mean objective on the scale's scenarios.
    pub greedy: f64,
    /// `mfe`'s mean objective, if evaluated.
    pub mfe: Option<f64>,
    /// Mean objective over seeds (mean and std of the per-seed means).
    pub objective: Summary,
    /// The worst seed and its mean objective.
    pub worst: (u64, f64),
    /// `(max − min) / mean` of the per-seed means.
    pub spread: f64,
    /// The per-seed means' gain over greedy, `mean / greedy − 1`: worst seed.
    pub worst_gain: f64,
    /// The lowest win rate over seeds.
    pub worst_wins: f64,
    /// Mean over seeds of `mean / mfe`, if `mfe` ran.
    pub to_mfe: Option<f64>,
}

/// The sweep's results.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SeedsReport {
    /// Scales in order, with the reference methods' per-scenario objectives.
    pub scales: Vec<EvalScale>,
    /// Greedy per scale (same order).
    pub greedy: Vec<ScaleResult>,
    /// `mfe` per scale, if asked for.
    pub mfe: Option<Vec<ScaleResult>>,
    /// Per seed.
    pub seeds: Vec<SeedResult>,
    /// Per scale.
    pub summary: Vec<ScaleSummary>,
}

fn run_method(
    policy: &dyn Policy,
    scale: &EvalScale,
    greedy: Option<&[f64]>,
) -> Result<ScaleResult, SeedsError> {
    let per: Vec<(f64, f64, f64)> = (0..scale.scenarios)
        .into_par_iter()
        .map(|index| {
            let scn = generate(&scale.params, Domain::Eval, scale.seed, index);
            let bids = scn.bid_matrix();
            let fail = |reason: String| SeedsError::Eval {
                scale: scale.name.clone(),
                index,
                method: policy.name().to_string(),
                reason,
            };
            let (alloc, _) = policy
                .allocate(&scn)
                .map_err(|e: PolicyError| fail(e.to_string()))?;
            let m = evaluate(&scn, &bids, &alloc).map_err(|e| fail(e.to_string()))?;
            Ok((m.objective, m.conflicts as f64, m.coverage))
        })
        .collect::<Result<_, SeedsError>>()?;
    let objectives: Vec<f64> = per.iter().map(|p| p.0).collect();
    let n = objectives.len().max(1) as f64;
    let (ratio, wins) = match greedy {
        Some(g) => {
            let r: Vec<f64> = objectives
                .iter()
                .zip(g)
                .filter(|(_, &g)| g > 0.0)
                .map(|(a, g)| a / g)
                .collect();
            let wins = objectives.iter().zip(g).filter(|(a, g)| a > g).count();
            (summary(&r).mean, wins)
        }
        None => (1.0, 0),
    };
    Ok(ScaleResult {
        scale: scale.name.clone(),
        mean: summary(&objectives).mean,
        ratio_to_greedy: ratio,
        wins,
        conflicts: per.iter().map(|p| p.1).sum::<f64>() / n,
        coverage: per.iter().map(|p| p.2).sum::<f64>() / n,
        objectives,
    })
}

/// Trains and evaluates every seed. `progress` gets one line per finished stage.
///
/// # Errors
/// [`SeedsError`]: no scenarios, a failed training run or evaluation.
pub fn sweep(cfg: &SeedsConfig, progress: &mut dyn FnMut(&str)) -> Result<SeedsReport, SeedsError> {
    if cfg.seeds.is_empty() {
        return Err(SeedsError::Range("no seeds".into()));
    }
    if cfg.scales.iter().all(|s| s.scenarios == 0) {
        return Err(SeedsError::NoScenarios);
    }
    let reference = |name: &str| -> Result<Vec<ScaleResult>, SeedsError> {
        let p = policy_by_name(name, &MethodOptions::default()).map_err(|e| SeedsError::Model {
            seed: 0,
            reason: e.to_string(),
        })?;
        cfg.scales
            .iter()
            .map(|s| run_method(&*p, s, None))
            .collect()
    };
    let greedy = reference("greedy")?;
    progress("greedy evaluated");
    let mfe = if cfg.with_mfe {
        let mut m = reference("mfe")?;
        for (r, g) in m.iter_mut().zip(&greedy) {
            *r = rescore(r, g);
        }
        progress("mfe evaluated");
        Some(m)
    } else {
        None
    };
    let mut seeds = Vec::with_capacity(cfg.seeds.len());
    for &seed in &cfg.seeds {
        let tc = TrainConfig {
            seed,
            ..cfg.base.clone()
        };
        let t0 = Instant::now();
        let ckpt: Checkpoint = match &cfg.models {
            Some(dir) => {
                let path = dir.join(format!("seed-{seed}.ckpt"));
                Checkpoint::load(&path).map_err(|e| SeedsError::Model {
                    seed,
                    reason: format!("{}: {e}", path.display()),
                })?
            }
            None => {
                train(&tc, &mut |_| {})
                    .map_err(|source| SeedsError::Train { seed, source })?
                    .checkpoint
            }
        };
        let train_seconds = if cfg.models.is_some() {
            0.0
        } else {
            t0.elapsed().as_secs_f64()
        };
        if let Some(dir) = &cfg.out_dir {
            let path = dir.join(format!("seed-{seed}.ckpt"));
            ckpt.save(&path).map_err(|e| SeedsError::Model {
                seed,
                reason: format!("{}: {e}", path.display()),
            })?;
        }
        let policy = policy_from_checkpoint(&ckpt).map_err(|e| SeedsError::Model {
            seed,
            reason: e.to_string(),
        })?;
        let scales = cfg
            .scales
            .iter()
            .zip(&greedy)
            .map(|(s, g)| run_method(&*policy, s, Some(&g.objectives)))
            .collect::<Result<Vec<_>, _>>()?;
        let mut line = if cfg.models.is_some() {
            format!("seed {seed}: read")
        } else {
            format!("seed {seed}: trained in {train_seconds:.1} s")
        };
        for r in &scales {
            let _ = write!(line, "; {} {:.3} ({} wins)", r.scale, r.mean, r.wins);
        }
        progress(&line);
        seeds.push(SeedResult {
            seed,
            train_seconds,
            scales,
        });
    }
    let summary = cfg
        .scales
        .iter()
        .enumerate()
        .map(|(k, s)| summarise(&s.name, k, &greedy[k], mfe.as_ref().map(|m| &m[k]), &seeds))
        .collect();
    Ok(SeedsReport {
        scales: cfg.scales.clone(),
        greedy,
        mfe,
        seeds,
        summary,
    })
}

/// `r` with its ratio and wins against `greedy`.
fn rescore(r: &ScaleResult, greedy: &ScaleResult) -> ScaleResult {
    let ratios: Vec<f64> = r
        .objectives
        .iter()
        .zip(&greedy.objectives)
        .filter(|(_, &g)| g > 0.0)
        .map(|(a, g)| a / g)
        .collect();
    ScaleResult {
        ratio_to_greedy: summary(&ratios).mean,
        wins: r
            .objectives
            .iter()
            .zip(&greedy.objectives)
            .filter(|(a, g)| a > g)
            .count(),
        ..r.clone()
    }
}

fn summarise(
    name: &str,
    k: usize,
    greedy: &ScaleResult,
    mfe: Option<&ScaleResult>,
    seeds: &[SeedResult],
) -> ScaleSummary {
    let means: Vec<f64> = seeds.iter().map(|s| s.scales[k].mean).collect();
    let objective = summary(&means);
    let (mut worst, mut lo, mut hi) = ((0, f64::INFINITY), f64::INFINITY, f64::NEG_INFINITY);
    for (s, &m) in seeds.iter().zip(&means) {
        if m < worst.1 {
            worst = (s.seed, m);
        }
        lo = lo.min(m);
        hi = hi.max(m);
    }
    let worst_wins = seeds
        .iter()
        .map(|s| s.scales[k].wins as f64 / s.scales[k].objectives.len().max(1) as f64)
        .fold(f64::INFINITY, f64::min);
    ScaleSummary {
        scale: name.to_string(),
        greedy: greedy.mean,
        mfe: mfe.map(|m| m.mean),
        objective,
        worst,
        spread: (hi - lo) / objective.mean,
        worst_gain: worst.1 / greedy.mean - 1.0,
        worst_wins,
        to_mfe: mfe.map(|m| objective.mean / m.mean),
    }
}

impl SeedsReport {
    /// The per-seed table and the summary, as Markdown.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = write!(s, "| training seed |");
        for sc in &self.scales {
            let _ = write!(
                s,
                " {} ({} × {}, {} scenarios, eval seed {}): objective, / greedy, wins, conflicts |",
                sc.name, sc.params.robots, sc.params.tasks, sc.scenarios, sc.seed
            );
        }
        let _ = writeln!(s, " train s |");
        let _ = writeln!(s, "|---|{}---|", "---|".repeat(self.scales.len()));
        let row = |s: &mut String, label: &str, rs: &[ScaleResult], extra: &str| {
            let _ = write!(s, "| {label} |");
            for r in rs {
                let _ = write!(
                    s,
                    " {:.3}, {:.3}, {}/{}, {:.0} |",
                    r.mean,
                    r.ratio_to_greedy,
                    r.wins,
                    r.objectives.len(),
                    r.conflicts
                );
            }
            let _ = writeln!(s, " {extra} |");
        };
        row(&mut s, "greedy", &self.greedy, "–");
        if let Some(m) = &self.mfe {
            row(&mut s, "mfe", m, "–");
        }
        for r in &self.seeds {
            row(
                &mut s,
                &r.seed.to_string(),
                &r.scales,
                &if r.train_seconds > 0.0 {
                    format!("{:.1}", r.train_seconds)
                } else {
                    "–".to_string() // read with `--models`, not trained
                },
            );
        }
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "| scale | seeds | mean ± std over seeds | worst seed | worst gain over greedy | lowest win rate | spread (max − min) / mean | mean / mfe |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
        for x in &self.summary {
            let _ = writeln!(
                s,
                "| {} | {} | {:.3} ± {:.3} | {} ({:.3}) | {:+.1} % | {:.0} % | {:.1} % | {} |",
                x.scale,
                x.objective.n,
                x.objective.mean,
                x.objective.std,
                x.worst.0,
                x.worst.1,
                100.0 * x.worst_gain,
                100.0 * x.worst_wins,
                100.0 * x.spread,
                x.to_mfe.map_or("–".to_string(), |r| format!("{r:.3}"))
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_parse_or_fail_clearly() {
        assert_eq!(parse_seeds("1-8").unwrap(), (1..=8).collect::<Vec<_>>());
        assert_eq!(parse_seeds(" 3 , 1 ").unwrap(), vec![3, 1]);
        for bad in ["", ",", "1,", "a-3", "3-1", "1,1", "1-2,2", "0-5000", "-3"] {
            assert!(
                matches!(parse_seeds(bad), Err(SeedsError::Range(_))),
                "{bad:?} must be refused"
            );
        }
    }

    #[test]
    fn a_tiny_sweep_is_deterministic_and_summarised() {
        let mut base = TrainConfig::preset(crate::train::TrainPreset::Best, 1);
        base.phase1.steps = 20;
        base.phase2.steps = 10;
        base.validation = 1;
        base.scales.clear();
        if let crate::train::Phase1Target::Equilibrium { pool, mfe } = &mut base.phase1.target {
            *pool = 2;
            mfe.iterations = 3;
        }
        let cfg = SeedsConfig {
            seeds: vec![1, 2],
            base,
            scales: vec![EvalScale::preset(Preset::Small, 3, 777)],
            with_mfe: false,
            out_dir: None,
            models: None,
        };
        let a = sweep(&cfg, &mut |_| {}).unwrap();
        let dir = std::env::temp_dir().join(format!("formica-seeds-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let saved = SeedsConfig {
            out_dir: Some(dir.clone()),
            ..cfg.clone()
        };
        let b = sweep(&saved, &mut |_| {}).unwrap();
        // the saved checkpoints evaluate to the same figures without training
        let read = SeedsConfig {
            models: Some(dir.clone()),
            ..cfg.clone()
        };
        let c = sweep(&read, &mut |_| {}).unwrap();
        let missing = SeedsConfig {
            seeds: vec![3],
            ..read
        };
        assert!(matches!(
            sweep(&missing, &mut |_| {}),
            Err(SeedsError::Model { seed: 3, .. })
        ));
        let _ = std::fs::remove_dir_all(&dir);
        assert_eq!(a.seeds.len(), 2);
        for ((x, y), z) in a.seeds.iter().zip(&b.seeds).zip(&c.seeds) {
            assert_eq!(x.scales, y.scales);
            assert_eq!(x.scales, z.scales);
            assert_eq!(z.train_seconds, 0.0);
        }
        let s = &a.summary[0];
        assert_eq!(s.objective.n, 2);
        assert!(s.worst.1 <= s.objective.mean + 1e-12);
        assert!(a.table().contains("| 2 |"));
    }
}
