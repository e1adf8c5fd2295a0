//! The evaluation harness (SPEC.md §6, issue 2): every method on the same seeded scenarios,
//! metrics per scenario, statistics per method, a Table-1-shaped text table and the JSON.
//!
//! Scenarios `0..scenarios` of `seed` in [`Domain::Eval`] run in parallel with rayon (one
//! scenario per task; all methods of a scenario run one after the other on the same worker,
//! so per-method wall times see the same contention). A method that returns
//! [`PolicyError::NoSolution`] (a time-limited MILP without incumbent) leaves that scenario
//! unsolved for it: its per-scenario entries are `null` and every statistic involving it is
//! taken over the scenarios where it has a value (the counts are reported). Any other error
//! stops the run.
//!
//! Upper bounds: Σ_i C_i on every scenario (the LP relaxation is exactly that here), and the
//! MILP's dual bound where the MILP ran; the best bound is the smaller of the two.
//!
//! JSON layout: the top level maps each method name to an object (see [`EvalReport::to_json`]
//! for its keys); run metadata sits under `"_meta"`, which cannot be a method name.

use crate::methods::{policy_by_name, MethodError, MethodOptions};
use crate::metrics::{evaluate, MetricsError, ScenarioMetrics};
use crate::policy::{Policy, PolicyError, RunInfo};
use crate::progress;
use crate::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use crate::stats::{compare, quantile, ratios, summary, Summary};
use formica_core::grid::{Density, BINS};
use formica_core::quantile::QuantileRule;
use rayon::prelude::*;
use serde_json::{json, Map, Value};
use std::fmt::Write as _;
use std::time::Instant;

/// What to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalConfig {
    /// The preset the parameters started from (reported only).
    pub scale: Preset,
    /// Scenario parameters (preset plus overrides).
    pub params: ScenarioParams,
    /// Number of scenarios (indices `0..scenarios`).
    pub scenarios: usize,
    /// Seed of the evaluation domain.
    pub seed: u64,
    /// Method names, in table order.
    pub methods: Vec<String>,
    /// Method settings.
    pub options: MethodOptions,
    /// Worker threads (None: rayon's default, one per core).
    pub jobs: Option<usize>,
    /// Draw a progress bar when stderr is a terminal.
    pub progress: bool,
}

impl EvalConfig {
    /// `scenarios` scenarios of `scale` with seed `seed` for `methods`, default options.
    pub fn new(scale: Preset, scenarios: usize, seed: u64, methods: &[&str]) -> Self {
        Self {
            scale,
            params: ScenarioParams::preset(scale),
            scenarios,
            seed,
            methods: methods.iter().map(|m| m.to_string()).collect(),
            options: MethodOptions::default(),
            jobs: None,
            progress: false,
        }
    }
}

/// Why an evaluation cannot run or was stopped.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A method name does not resolve.
    #[error(transparent)]
    Method(#[from] MethodError),
    /// No scenarios asked for.
    #[error("nothing to evaluate: --scenarios must be at least 1")]
    NoScenarios,
    /// No methods asked for.
    #[error("nothing to evaluate: --methods is empty")]
    NoMethods,
    /// A method named twice.
    #[error("method `{0}` is listed twice")]
    DuplicateMethod(String),
    /// A scenario parameter out of range.
    #[error(transparent)]
    Params(#[from] crate::scenario::ParamError),
    /// `bench --repeats 0`.
    #[error("--repeats must be at least 1, got 0")]
    NoRepeats,
    /// `jobs` is zero.
    #[error("--jobs must be at least 1, got 0")]
    NoJobs,
    /// The scenario parameters give scenarios the core refuses.
    #[error("invalid scenario parameters: {0}")]
    Scenario(formica_core::Error),
    /// A method failed on a scenario.
    #[error("scenario {index}, method `{method}`: {source}")]
    Policy {
        /// Scenario index.
        index: u64,
        /// Method name.
        method: String,
        /// What went wrong.
        source: PolicyError,
    },
    /// A method's allocation does not score (out of range, over capacity, …).
    #[error("scenario {index}, method `{method}`: invalid allocation: {source}")]
    Metrics {
        /// Scenario index.
        index: u64,
        /// Method name.
        method: String,
        /// What is wrong with it.
        source: MetricsError,
    },
    /// The worker pool could not start.
    #[error("thread pool: {0}")]
    Pool(String),
}

/// One method on one scenario.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MethodRun {
    /// Metrics, or `None` when the method found no solution.
    pub metrics: Option<ScenarioMetrics>,
    /// What the method reported; `seconds` is the harness's own wall time of the call.
    pub info: RunInfo,
    /// The reason when there is no solution.
    pub no_solution: Option<String>,
}

/// Every method on one scenario.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ScenarioResult {
    /// Scenario index within the seed.
    pub index: u64,
    /// Σ_i C_i.
    pub sum_capacity: f64,
    /// One run per method, in the config's order.
    pub runs: Vec<MethodRun>,
    /// `identical[a][b]`: methods a and b produced the same allocation.
    pub identical: Vec<Vec<bool>>,
    /// AMF diagnostics: the largest Q_j(q_h) − Δb' over tasks (normalised units) and the
    /// number of tasks with ĥ_j > 0, when `amf` runs.
    pub amf_h: Option<(f64, usize)>,
}

/// The results of a run.
#[derive(Debug, Clone)]
pub struct EvalReport {
    /// What was run.
    pub config: EvalConfig,
    /// Per scenario, in index order.
    pub results: Vec<ScenarioResult>,
    /// Wall time of the whole run, seconds.
    pub seconds: f64,
}

/// Runs the evaluation.
///
/// # Errors
/// [`EvalError`]: bad configuration, bad scenario parameters, or a method that fails on a
/// scenario (other than finding no solution).
pub fn run(config: &EvalConfig) -> Result<EvalReport, EvalError> {
    if config.scenarios == 0 {
        return Err(EvalError::NoScenarios);
    }
    if config.methods.is_empty() {
        return Err(EvalError::NoMethods);
    }
    config.params.validate()?;
    if config.jobs == Some(0) {
        return Err(EvalError::NoJobs);
    }
    for (k, m) in config.methods.iter().enumerate() {
        if config.methods[..k].contains(m) {
            return Err(EvalError::DuplicateMethod(m.clone()));
        }
    }
    let policies = config
        .methods
        .iter()
        .map(|m| policy_by_name(m, &config.options))
        .collect::<Result<Vec<_>, _>>()?;
    // Fail fast on parameters the core refuses, before any worker starts.
    let first = generate(&config.params, Domain::Eval, config.seed, 0);
    first.core().map_err(EvalError::Scenario)?;
    for r in &first.robots {
        r.check(&first.world).map_err(EvalError::Scenario)?;
    }

    let start = Instant::now();
    let bar = progress::bar(config.scenarios as u64, "eval", config.progress);
    let with_amf = config.methods.iter().any(|m| m == "amf");
    let work = || {
        (0..config.scenarios as u64)
            .into_par_iter()
            .map(|index| {
                let r = run_scenario(config, &policies, index, with_amf);
                bar.inc(1);
                r
            })
            .collect::<Result<Vec<_>, _>>()
    };
    let results = match config.jobs {
        Some(j) => rayon::ThreadPoolBuilder::new()
            .num_threads(j.max(1))
            .build()
            .map_err(|e| EvalError::Pool(e.to_string()))?
            .install(work),
        None => work(),
    }?;
    bar.finish_and_clear();
    Ok(EvalReport {
        config: config.clone(),
        results,
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn run_scenario(
    config: &EvalConfig,
    policies: &[Box<dyn Policy>],
    index: u64,
    with_amf: bool,
) -> Result<ScenarioResult, EvalError> {
    let scn = generate(&config.params, Domain::Eval, config.seed, index);
    let bids = scn.bid_matrix();
    let mut runs = Vec::with_capacity(policies.len());
    let mut allocs = Vec::with_capacity(policies.len());
    for p in policies {
        let t0 = Instant::now();
        let out = p.allocate(&scn);
        let seconds = t0.elapsed().as_secs_f64();
        match out {
            Ok((alloc, mut info)) => {
                info.seconds = seconds;
                let m = evaluate(&scn, &bids, &alloc).map_err(|source| EvalError::Metrics {
                    index,
                    method: p.name().to_string(),
                    source,
                })?;
                runs.push(MethodRun {
                    metrics: Some(m),
                    info,
                    no_solution: None,
                });
                allocs.push(Some(alloc));
            }
            Err(PolicyError::NoSolution(why)) => {
                runs.push(MethodRun {
                    metrics: None,
                    info: RunInfo {
                        seconds,
                        ..RunInfo::default()
                    },
                    no_solution: Some(why),
                });
                allocs.push(None);
            }
            Err(source) => {
                return Err(EvalError::Policy {
                    index,
                    method: p.name().to_string(),
                    source,
                })
            }
        }
    }
    let identical = allocs
        .iter()
        .map(|a| {
            allocs
                .iter()
                .map(|b| a.is_some() && a == b)
                .collect::<Vec<_>>()
        })
        .collect();
    Ok(ScenarioResult {
        index,
        sum_capacity: scn.robots.iter().map(|r| f64::from(r.capacity)).sum(),
        runs,
        identical,
        amf_h: if with_amf { amf_h(&scn) } else { None },
    })
}

/// The largest Q_j(0.70) − 1.6 over the tasks of `scn` and the count of tasks where it is
/// positive (ĥ_j > 0), with the AMF density of the core (SPEC.md §3).
fn amf_h(scn: &ScenarioData) -> Option<(f64, usize)> {
    let core = scn.core().ok()?;
    let rule = QuantileRule::PAPER;
    let mut d: Density = [0.0; BINS];
    let mut max = f64::NEG_INFINITY;
    let mut positive = 0;
    for t in &scn.tasks {
        formica_core::density::amf_density(&core, t, &mut d);
        let h = f64::from(formica_core::quantile::quantile(&d, rule.level) - rule.shift);
        max = max.max(h);
        positive += usize::from(h > 0.0);
    }
    Some((max, positive))
}

/// Per-method statistics derived from an [`EvalReport`].
#[derive(Debug, Clone)]
struct Stats {
    objective: Vec<Option<f64>>,
    coverage: Vec<Option<f64>>,
}

impl EvalReport {
    fn column(&self, k: usize, f: impl Fn(&MethodRun) -> Option<f64>) -> Vec<Option<f64>> {
        self.results.iter().map(|r| f(&r.runs[k])).collect()
    }

    fn stats(&self, k: usize) -> Stats {
        Stats {
            objective: self.column(k, |r| r.metrics.map(|m| m.objective)),
            coverage: self.column(k, |r| r.metrics.map(|m| m.coverage)),
        }
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        self.config.methods.iter().position(|m| m == name)
    }

    /// Per-scenario best upper bound: min(Σ C_i, MILP dual bound where it ran).
    fn best_bound(&self) -> Vec<f64> {
        let milp = self.index_of("milp");
        self.results
            .iter()
            .map(|r| {
                let b = milp.and_then(|k| r.runs[k].info.bound);
                b.map_or(r.sum_capacity, |b| b.min(r.sum_capacity))
            })
            .collect()
    }

    /// The JSON document. Per method: `objective_mean/_std`, `coverage_mean/_std` (coverage
    /// as a fraction), `ratio_to_amf_mean/_std`, `ratio_to_milp_mean/_std` (when those ran),
    /// `ratio_to_bound_mean/_std`, `win_rate_vs_<m>`, `tie_rate_vs_<m>`, `p_value_vs_<m>`,
    /// `identical_rate_vs_<m>` for every other method m (and `win_rate_vs_amf`,
    /// `win_rate_vs_greedy` as `null` when those did not run), `conflicts_mean`,
    /// `wasted_capacity_mean` (bid units), `wasted_share_mean`, `capacity_filled_mean`,
    /// `seconds_mean`, `solved`, the per-scenario arrays `objective`, `coverage`,
    /// `conflicts`, `wasted_capacity`, `seconds`, and for the MILP `bound`, `gap`, `status`
    /// (plus `bound_mean`, `gap_mean`, `gap_max`), for the auction and the protocols over
    /// the radio `messages` (and `messages_mean`), for the latter also `rounds_mean`,
    /// `packets_mean`, `bytes_mean`, `dropped_mean`, `settled_mean` ([`crate::network`]).
    /// Run metadata under `_meta`.
    pub fn to_json(&self) -> Value {
        let mut top = Map::new();
        let names = &self.config.methods;
        let bound = self.best_bound();
        let bound_opt: Vec<Option<f64>> = bound.iter().map(|b| Some(*b)).collect();
        for (k, name) in names.iter().enumerate() {
            let s = self.stats(k);
            let mut o = Map::new();
            let obj = flat(&s.objective);
            let cov = flat(&s.coverage);
            put_summary(&mut o, "objective", &summary(&obj));
            put_summary(&mut o, "coverage", &summary(&cov));
            o.insert("solved".into(), json!(obj.len()));
            for (r, other) in [("amf", "amf"), ("milp", "milp")] {
                if let Some(j) = self.index_of(other) {
                    let ratio = ratios(&s.objective, &self.stats(j).objective);
                    put_summary(&mut o, &format!("ratio_to_{r}"), &summary(&ratio));
                }
            }
            put_summary(
                &mut o,
                "ratio_to_bound",
                &summary(&ratios(&s.objective, &bound_opt)),
            );
            for reference in ["amf", "greedy"] {
                o.insert(format!("win_rate_vs_{reference}"), Value::Null);
            }
            for (j, other) in names.iter().enumerate() {
                if j == k {
                    continue;
                }
                let c = compare(&s.objective, &self.stats(j).objective);
                o.insert(format!("win_rate_vs_{other}"), num(c.win_rate()));
                o.insert(format!("tie_rate_vs_{other}"), num(c.tie_rate()));
                o.insert(
                    format!("p_value_vs_{other}"),
                    c.p_value.map_or(Value::Null, num),
                );
                let same = self.results.iter().filter(|r| r.identical[k][j]).count();
                o.insert(
                    format!("identical_rate_vs_{other}"),
                    num(same as f64 / self.results.len() as f64),
                );
            }
            let metric =
                |f: fn(&ScenarioMetrics) -> f64| self.column(k, move |r| r.metrics.map(|m| f(&m)));
            let conflicts = metric(|m| m.conflicts as f64);
            let wasted = metric(|m| m.wasted_capacity);
            let wasted_share = metric(|m| m.wasted_share());
            let filled = metric(|m| m.capacity_filled());
            let seconds = self.column(k, |r| Some(r.info.seconds));
            o.insert(
                "conflicts_mean".into(),
                num(summary(&flat(&conflicts)).mean),
            );
            o.insert(
                "wasted_capacity_mean".into(),
                num(summary(&flat(&wasted)).mean),
            );
            o.insert(
                "wasted_share_mean".into(),
                num(summary(&flat(&wasted_share)).mean),
            );
            o.insert(
                "capacity_filled_mean".into(),
                num(summary(&flat(&filled)).mean),
            );
            o.insert("seconds_mean".into(), num(summary(&flat(&seconds)).mean));
            o.insert("objective".into(), arr(&s.objective));
            o.insert("coverage".into(), arr(&s.coverage));
            o.insert("conflicts".into(), arr(&conflicts));
            o.insert("wasted_capacity".into(), arr(&wasted));
            o.insert("seconds".into(), arr(&seconds));
            // id-br: `gap` is its person-by-person certificate (docs/ids.md §3)
            if name.starts_with("milp") || name == "id-br" {
                let b = self.column(k, |r| r.info.bound);
                let g = self.column(k, |r| r.info.gap);
                let gaps = flat(&g);
                o.insert("bound_mean".into(), num(summary(&flat(&b)).mean));
                o.insert("gap_mean".into(), num(summary(&gaps).mean));
                o.insert(
                    "gap_max".into(),
                    num(gaps.iter().copied().fold(f64::NAN, f64::max)),
                );
                o.insert("bound".into(), arr(&b));
                o.insert("gap".into(), arr(&g));
                let status: Vec<Value> = self
                    .results
                    .iter()
                    .map(|r| {
                        let run = &r.runs[k];
                        match (&run.info.status, &run.no_solution) {
                            (Some(s), _) => json!(s),
                            (None, Some(why)) => json!(format!("no solution: {why}")),
                            (None, None) => Value::Null,
                        }
                    })
                    .collect();
                o.insert("status".into(), Value::Array(status));
            }
            let net = |f: fn(&crate::network::NetCounts) -> f64| {
                self.column(k, move |r| r.info.net.as_ref().map(f))
            };
            if self.results.iter().any(|r| r.runs[k].info.net.is_some()) {
                for (key, f) in [
                    (
                        "rounds",
                        (|c| f64::from(c.rounds)) as fn(&crate::network::NetCounts) -> f64,
                    ),
                    ("packets", |c| c.packets as f64),
                    ("bytes", |c| c.bytes as f64),
                    ("dropped", |c| c.dropped as f64),
                    ("settled", |c| f64::from(u8::from(c.settled))),
                ] {
                    o.insert(format!("{key}_mean"), num(summary(&flat(&net(f))).mean));
                }
            }
            let messages = self.column(k, |r| r.info.messages.map(|m| m as f64));
            if messages.iter().any(Option::is_some) {
                o.insert("messages_mean".into(), num(summary(&flat(&messages)).mean));
                o.insert("messages".into(), arr(&messages));
            }
            top.insert(name.clone(), Value::Object(o));
        }
        top.insert("_meta".into(), self.meta(&bound));
        Value::Object(top)
    }

    fn meta(&self, best_bound: &[f64]) -> Value {
        let c = &self.config;
        let sum_c: Vec<f64> = self.results.iter().map(|r| r.sum_capacity).collect();
        let mut bounds = Map::new();
        bounds.insert("sum_capacity_mean".into(), num(summary(&sum_c).mean));
        bounds.insert("sum_capacity".into(), json!(sum_c));
        if let Some(k) = self.index_of("milp") {
            let b = self.column(k, |r| r.info.bound);
            bounds.insert("milp_dual_bound_mean".into(), num(summary(&flat(&b)).mean));
            bounds.insert("milp_dual_bound".into(), arr(&b));
        }
        bounds.insert("best_bound_mean".into(), num(summary(best_bound).mean));
        bounds.insert("best_bound".into(), json!(best_bound));
        let amf = self
            .results
            .iter()
            .filter_map(|r| r.amf_h)
            .collect::<Vec<_>>();
        let amf_diag = if amf.is_empty() {
            Value::Null
        } else {
            json!({
                "max_quantile_minus_shift": amf.iter().map(|a| a.0).fold(f64::NEG_INFINITY, f64::max),
                "tasks_with_positive_h": amf.iter().map(|a| a.1).sum::<usize>(),
                "tasks": self.results.len() * c.params.tasks,
                "rule": {"level": QuantileRule::PAPER.level, "shift": QuantileRule::PAPER.shift},
            })
        };
        json!({
            "scale": format!("{:?}", c.scale).to_lowercase(),
            "params": c.params,
            "capacity_max": c.params.capacity_max,
            "seed": c.seed,
            "scenarios": c.scenarios,
            "domain": "eval",
            "methods": c.methods,
            "milp": c.options.milp,
            "model": c.options.model.as_ref().map(|p| p.display().to_string()),
            "paper_model": c.options.paper_model.as_ref().map(|p| p.display().to_string()),
            "net": c.options.net,
            "jobs": c.jobs,
            "seconds_total": self.seconds,
            "version": env!("CARGO_PKG_VERSION"),
            "bounds": Value::Object(bounds),
            "amf_diagnostics": amf_diag,
            "conventions": "std = sample std (n-1); ratios per scenario, then mean; coverage as a fraction; a win is strictly greater, ties counted apart; p-values: two-sided paired t-test; statistics over the scenarios where both methods have a solution",
        })
    }

    /// The Table-1-shaped table, a diagnostics table and the bounds, as Markdown text.
    pub fn table(&self) -> String {
        let names = &self.config.methods;
        let amf = self.index_of("amf");
        let greedy = self.index_of("greedy");
        let milp = self.index_of("milp");
        let mut out = String::new();
        let _ = writeln!(
            out,
            "{} scenarios, scale {:?} ({} robots, {} tasks, {} x {}), seed {}",
            self.results.len(),
            self.config.scale,
            self.config.params.robots,
            self.config.params.tasks,
            self.config.params.width,
            self.config.params.height,
            self.config.seed
        );
        let _ = writeln!(out);
        let _ = writeln!(out, "| Method | Objective | Coverage % | Ratio to AMF | Ratio to MILP | wins vs AMF | wins vs greedy |");
        let _ = writeln!(out, "|---|---|---|---|---|---|---|");
        for (k, name) in names.iter().enumerate() {
            let s = self.stats(k);
            let obj = summary(&flat(&s.objective));
            let cov = summary(&flat(&s.coverage));
            let ratio_to = |j: Option<usize>| match j {
                Some(j) => pm(&summary(&ratios(&s.objective, &self.stats(j).objective)), 3),
                None => "–".into(),
            };
            let wins = |j: Option<usize>| match j {
                Some(j) if j == k => "–".into(),
                Some(j) => {
                    let c = compare(&s.objective, &self.stats(j).objective);
                    if c.n == 0 {
                        "–".into()
                    } else if c.ties > 0 {
                        format!(
                            "{:.0}% ({:.0}% tied)",
                            100.0 * c.win_rate(),
                            100.0 * c.tie_rate()
                        )
                    } else {
                        format!("{:.0}%", 100.0 * c.win_rate())
                    }
                }
                None => "–".into(),
            };
            let solved = if obj.n < self.results.len() {
                format!(" (solved {}/{})", obj.n, self.results.len())
            } else {
                String::new()
            };
            let _ = writeln!(
                out,
                "| {name}{solved} | {} | {} | {} | {} | {} | {} |",
                pm(&obj, 2),
                pm(
                    &Summary {
                        mean: 100.0 * cov.mean,
                        std: 100.0 * cov.std,
                        n: cov.n
                    },
                    1
                ),
                ratio_to(amf),
                ratio_to(milp),
                wins(amf),
                wins(greedy),
            );
        }
        let _ = writeln!(out);
        let _ = writeln!(out, "| Method | Conflicts | Wasted % of ΣC | Filled % of ΣC | Ratio to best bound | s / scenario (median) | Messages (mean) |");
        let _ = writeln!(out, "|---|---|---|---|---|---|---|");
        let bound: Vec<Option<f64>> = self.best_bound().into_iter().map(Some).collect();
        for (k, name) in names.iter().enumerate() {
            let col = |f: fn(&ScenarioMetrics) -> f64| {
                flat(&self.column(k, move |r| r.metrics.map(|m| f(&m))))
            };
            let seconds = flat(&self.column(k, |r| Some(r.info.seconds)));
            let messages = flat(&self.column(k, |r| r.info.messages.map(|m| m as f64)));
            let _ = writeln!(
                out,
                "| {name} | {} | {} | {} | {} | {} | {} |",
                fixed(summary(&col(|m| m.conflicts as f64)).mean, 2),
                fixed(100.0 * summary(&col(|m| m.wasted_share())).mean, 1),
                fixed(100.0 * summary(&col(|m| m.capacity_filled())).mean, 1),
                pm(&summary(&ratios(&self.stats(k).objective, &bound)), 3),
                secs(quantile(&seconds, 0.5)),
                if messages.is_empty() {
                    "–".into()
                } else {
                    format!("{:.3e}", summary(&messages).mean)
                },
            );
        }
        let _ = writeln!(out);
        let sum_c: Vec<f64> = self.results.iter().map(|r| r.sum_capacity).collect();
        let _ = writeln!(out, "Upper bound Σ C_i = {}", pm(&summary(&sum_c), 3));
        if let Some(k) = milp {
            let b = flat(&self.column(k, |r| r.info.bound));
            let g = flat(&self.column(k, |r| r.info.gap));
            let solved = self
                .results
                .iter()
                .filter(|r| r.runs[k].metrics.is_some())
                .count();
            let _ = writeln!(
                out,
                "MILP (HiGHS, time limit {} s, warm start {}): incumbent on {}/{} scenarios, dual bound {} on {}/{}, gap {} % (max {} %)",
                self.config.options.milp.time_limit,
                if self.config.options.milp.warm_start { "on" } else { "off" },
                solved,
                self.results.len(),
                pm(&summary(&b), 3),
                b.len(),
                self.results.len(),
                pm(&scale(&summary(&g), 100.0), 2),
                fixed(100.0 * g.iter().copied().fold(f64::NAN, f64::max), 2),
            );
        }
        let best = self.best_bound();
        let _ = writeln!(
            out,
            "Best upper bound min(Σ C_i, MILP bound) = {}",
            pm(&summary(&best), 3)
        );
        let amf_h: Vec<(f64, usize)> = self.results.iter().filter_map(|r| r.amf_h).collect();
        if !amf_h.is_empty() {
            let _ = writeln!(
                out,
                "AMF: largest Q_j(0.70) - 1.6 over all tasks = {:.3} (normalised units); tasks with ĥ > 0: {} of {}",
                amf_h.iter().map(|a| a.0).fold(f64::NEG_INFINITY, f64::max),
                amf_h.iter().map(|a| a.1).sum::<usize>(),
                self.results.len() * self.config.params.tasks,
            );
        }
        let _ = writeln!(out, "Wall time {:.1} s", self.seconds);
        out
    }
}

fn flat(xs: &[Option<f64>]) -> Vec<f64> {
    xs.iter().filter_map(|x| *x).collect()
}

fn num(x: f64) -> Value {
    // NaN and ±inf are not JSON numbers: they become null.
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn arr(xs: &[Option<f64>]) -> Value {
    Value::Array(xs.iter().map(|x| x.map_or(Value::Null, num)).collect())
}

fn put_summary(o: &mut Map<String, Value>, key: &str, s: &Summary) {
    o.insert(format!("{key}_mean"), num(s.mean));
    o.insert(format!("{key}_std"), num(s.std));
}

fn scale(s: &Summary, k: f64) -> Summary {
    Summary {
        mean: s.mean * k,
        std: s.std * k,
        n: s.n,
    }
}

fn pm(s: &Summary, digits: usize) -> String {
    if s.n == 0 {
        "–".into()
    } else {
        format!("{:.*} ± {:.*}", digits, s.mean, digits, s.std)
    }
}

fn fixed(x: f64, digits: usize) -> String {
    if x.is_finite() {
        format!("{x:.digits$}")
    } else {
        "–".into()
    }
}

fn secs(s: f64) -> String {
    if !s.is_finite() {
        "–".into()
    } else if s >= 1.0 {
        format!("{s:.2} s")
    } else if s >= 1e-3 {
        format!("{:.2} ms", s * 1e3)
    } else {
        format!("{:.1} µs", s * 1e6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_configs_are_typed_errors() {
        let c = EvalConfig::new(Preset::Small, 0, 1, &["greedy"]);
        assert!(matches!(run(&c), Err(EvalError::NoScenarios)));
        let c = EvalConfig::new(Preset::Small, 1, 1, &[]);
        assert!(matches!(run(&c), Err(EvalError::NoMethods)));
        let c = EvalConfig::new(Preset::Small, 1, 1, &["greedy", "greedy"]);
        assert!(matches!(run(&c), Err(EvalError::DuplicateMethod(_))));
        let c = EvalConfig::new(Preset::Small, 1, 1, &["bogus"]);
        assert!(matches!(run(&c), Err(EvalError::Method(_))));
        let mut c = EvalConfig::new(Preset::Small, 1, 1, &["greedy"]);
        c.params.capacity = -1.0;
        assert!(matches!(run(&c), Err(EvalError::Params(_))));
        c.params.capacity = 0.5;
        c.params.robots = 0;
        assert!(matches!(run(&c), Err(EvalError::Params(_))));
        c.params.robots = 16;
        c.jobs = Some(0);
        assert!(matches!(run(&c), Err(EvalError::NoJobs)));
    }

    #[test]
    fn amf_equals_greedy_at_the_small_preset() {
        // SPEC.md literal reading: Q(0.70) − 1.6 < 0 for every task at N = 16, so ĥ = 0.
        let c = EvalConfig::new(Preset::Small, 4, 1, &["amf", "greedy", "auction"]);
        let r = run(&c).expect("runs");
        for s in &r.results {
            assert!(s.identical[0][1], "scenario {}", s.index);
            let (max_h, positive) = s.amf_h.expect("amf ran");
            assert!(max_h < 0.0 && positive == 0);
        }
        let j = r.to_json();
        assert_eq!(j["amf"]["identical_rate_vs_greedy"], json!(1.0));
        assert_eq!(j["amf"]["tie_rate_vs_greedy"], json!(1.0));
        assert_eq!(j["greedy"]["win_rate_vs_amf"], json!(0.0));
        assert!(j["auction"]["messages_mean"].as_f64().expect("counted") > 0.0);
        assert!(r.table().contains("| amf |"));
    }
}
