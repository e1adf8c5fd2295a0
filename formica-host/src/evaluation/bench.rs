//! `formica-host bench`: wall time per scenario of each method at each scale (issue 2).
//!
//! Protocol, per scale and method: the same `scenarios` seeded evaluation scenarios for
//! every method; `warmup` untimed calls on scenario 0; then `repeats` passes over all
//! scenarios, each call timed on its own with `Instant` (so a method gets
//! `repeats × scenarios` samples). Reported: median, quartiles (type 7), min and max, the
//! median per robot for communication-free methods (every robot runs its own `decide`, so
//! that is one robot's decision time), and the ratio of medians to `greedy` measured in the
//! same run. Everything runs on the calling thread, one call at a time.
//!
//! The MILP always runs to its time limit here (it never proves optimality, see
//! [`crate::milp`]), so it gets no warm-up and one pass, and its time says more about the
//! limit than about the solver; at the large preset it is skipped unless asked for.
//! The machine may be shared: figures are wall time under whatever load there was.

use crate::eval::EvalError;
use crate::methods::{policy_by_name, MethodOptions};
use crate::scenario::{generate, Domain, Preset, ScenarioParams};
use crate::stats::quantile;
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Instant;

/// What to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchConfig {
    /// Scales to run.
    pub scales: Vec<Preset>,
    /// Methods, in table order.
    pub methods: Vec<String>,
    /// Distinct scenarios per scale.
    pub scenarios: usize,
    /// Timed passes over the scenarios.
    pub repeats: usize,
    /// Untimed calls before timing.
    pub warmup: usize,
    /// Evaluation seed of the scenarios.
    pub seed: u64,
    /// Method settings.
    pub options: MethodOptions,
    /// Also time the MILP at the large preset.
    pub milp_large: bool,
}

/// One method at one scale.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// Scale name.
    pub scale: String,
    /// Method name.
    pub method: String,
    /// Robots in the scenarios.
    pub robots: u32,
    /// Tasks in the scenarios.
    pub tasks: usize,
    /// Timed samples, seconds.
    pub samples: Vec<f64>,
    /// Median seconds per scenario.
    pub median: f64,
    /// First quartile.
    pub p25: f64,
    /// Third quartile.
    pub p75: f64,
    /// Fastest sample.
    pub min: f64,
    /// Slowest sample.
    pub max: f64,
    /// Median per robot (communication-free methods only).
    pub per_robot_median: Option<f64>,
    /// Median divided by greedy's median at the same scale.
    pub ratio_to_greedy: Option<f64>,
    /// Why the row is special (time-limited, skipped).
    pub note: Option<String>,
}

/// Measures every method at every scale.
///
/// # Errors
/// [`EvalError`] for an unknown method or a method that fails on a scenario.
pub fn run(cfg: &BenchConfig) -> Result<Vec<BenchRow>, EvalError> {
    if cfg.scenarios == 0 || cfg.scales.is_empty() {
        return Err(EvalError::NoScenarios);
    }
    if cfg.methods.iter().all(|m| m.is_empty()) {
        return Err(EvalError::NoMethods);
    }
    if cfg.repeats == 0 {
        return Err(EvalError::NoRepeats);
    }
    let mut rows = Vec::new();
    for &scale in &cfg.scales {
        let params = ScenarioParams::preset(scale);
        let scenarios: Vec<_> = (0..cfg.scenarios.max(1) as u64)
            .map(|i| generate(&params, Domain::Eval, cfg.seed, i))
            .collect();
        let name = format!("{scale:?}").to_lowercase();
        let mut scale_rows: Vec<BenchRow> = Vec::new();
        for m in &cfg.methods {
            let policy = policy_by_name(m, &cfg.options)?;
            let is_milp = m == "milp";
            let mut row = BenchRow {
                scale: name.clone(),
                method: m.clone(),
                robots: params.robots,
                tasks: params.tasks,
                samples: Vec::new(),
                median: f64::NAN,
                p25: f64::NAN,
                p75: f64::NAN,
                min: f64::NAN,
                max: f64::NAN,
                per_robot_median: None,
                ratio_to_greedy: None,
                note: None,
            };
            if is_milp && scale == Preset::Large && !cfg.milp_large {
                row.note = Some("skipped at the large preset (see eval)".into());
                scale_rows.push(row);
                continue;
            }
            let (warmup, repeats) = if is_milp {
                row.note = Some(format!(
                    "runs to its {} s time limit",
                    cfg.options.milp.time_limit
                ));
                (0, 1)
            } else {
                (cfg.warmup, cfg.repeats.max(1))
            };
            let call = |index: usize| -> Result<f64, EvalError> {
                let scn = &scenarios[index];
                let t0 = Instant::now();
                let out = policy.allocate(scn);
                let dt = t0.elapsed().as_secs_f64();
                match out {
                    Ok(_) | Err(crate::policy::PolicyError::NoSolution(_)) => Ok(dt),
                    Err(source) => Err(EvalError::Policy {
                        index: index as u64,
                        method: m.clone(),
                        source,
                    }),
                }
            };
            for _ in 0..warmup {
                call(0)?;
            }
            for _ in 0..repeats {
                for i in 0..scenarios.len() {
                    row.samples.push(call(i)?);
                }
            }
            row.median = quantile(&row.samples, 0.5);
            row.p25 = quantile(&row.samples, 0.25);
            row.p75 = quantile(&row.samples, 0.75);
            row.min = row.samples.iter().copied().fold(f64::INFINITY, f64::min);
            row.max = row
                .samples
                .iter()
                .copied()
                .fold(f64::NEG_INFINITY, f64::max);
            if policy.communication_free() && params.robots > 0 {
                row.per_robot_median = Some(row.median / f64::from(params.robots));
            }
            scale_rows.push(row);
        }
        let greedy = scale_rows
            .iter()
            .find(|r| r.method == "greedy")
            .map(|r| r.median);
        for r in &mut scale_rows {
            r.ratio_to_greedy = greedy
                .filter(|g| *g > 0.0 && r.median.is_finite())
                .map(|g| r.median / g);
        }
        rows.extend(scale_rows);
    }
    Ok(rows)
}

fn secs(s: f64) -> String {
    if !s.is_finite() {
        "–".into()
    } else if s >= 1.0 {
        format!("{s:.2} s")
    } else if s >= 1e-3 {
        format!("{:.3} ms", s * 1e3)
    } else {
        format!("{:.1} µs", s * 1e6)
    }
}

/// The rows as a Markdown table.
pub fn table(rows: &[BenchRow]) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "| Scale | Method | Samples | Median / scenario | IQR | Min – max | Per robot | × greedy | Note |");
    let _ = writeln!(out, "|---|---|---|---|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            out,
            "| {} ({}×{}) | {} | {} | {} | {} – {} | {} – {} | {} | {} | {} |",
            r.scale,
            r.robots,
            r.tasks,
            r.method,
            r.samples.len(),
            secs(r.median),
            secs(r.p25),
            secs(r.p75),
            secs(r.min),
            secs(r.max),
            r.per_robot_median.map_or("–".into(), secs),
            r.ratio_to_greedy.map_or("–".into(), |x| format!("{x:.2}")),
            r.note.as_deref().unwrap_or(""),
        );
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_bench_has_a_row_per_method_and_greedy_is_its_own_unit() {
        let cfg = BenchConfig {
            scales: vec![Preset::Small],
            methods: vec!["greedy".into(), "auction".into()],
            scenarios: 2,
            repeats: 2,
            warmup: 1,
            seed: 1,
            options: MethodOptions::default(),
            milp_large: false,
        };
        let rows = run(&cfg).expect("runs");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].samples.len(), 4);
        assert_eq!(rows[0].ratio_to_greedy, Some(1.0));
        assert!(rows[0].per_robot_median.is_some() && rows[1].per_robot_median.is_none());
        assert!(rows.iter().all(|r| r.min <= r.median && r.median <= r.max));
        assert!(table(&rows).contains("| auction |"));
    }
}
