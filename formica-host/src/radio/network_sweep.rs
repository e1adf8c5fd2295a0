//! The `network` sweep (issue 17, docs/network.md): the protocols over the radio (`cbba`,
//! `formica-claims`, `greedy-claims`) at every point of three axes — loss (unlimited range),
//! range (no loss) and bursty loss (Gilbert–Elliott, unlimited range) — each at every round
//! budget, beside the methods that do not use the radio (`formica`, `greedy`, `mfe`, `auction`,
//! run once per scenario). JSON, a text table and three SVG figures: objective vs loss, vs
//! range, and vs packets sent.
//!
//! Scenarios `0..scenarios` of `seed` ([`Domain::Eval`]) run in parallel (rayon, one scenario
//! per task). A claims method's starting decisions are computed once per scenario and reused
//! at every point. The radio of every point is seeded by the `--net-seed` and the scenario
//! ([`crate::network::scenario_key`]), so a point is reproducible on its own (`eval` with the
//! same `--net-*` flags gives the same allocation). With `--net-fail F` the failed robots
//! (the same at every point) execute nothing in every method, the radio-free ones included.

use crate::claims::{formica_claims, greedy_claims, rounds_from, ClaimsMethod, Start};
use crate::methods::{policy_by_name, MethodError, MethodOptions};
use crate::metrics::evaluate;
use crate::network::{NetConfig, NetCounts, NetError, Network, Range};
use crate::policy::{Allocation, Policy, PolicyError};
use crate::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use crate::stats::summary;
use plotters::prelude::*;
use rayon::prelude::*;
use serde_json::{json, Map, Value};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The methods that talk over the radio.
pub const NET_METHODS: &[&str] = &["cbba", "formica-claims", "greedy-claims"];

/// Scenario scale of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize)]
pub enum NetScale {
    /// 16 robots, 64 tasks, 300 × 200 (the small preset).
    Small,
    /// 64 robots, 256 tasks, 600 × 400.
    Mid,
    /// 256 robots, 4096 tasks, 3000 × 2000 (the large preset).
    Large,
}

impl NetScale {
    /// The scenario parameters.
    pub fn params(self) -> ScenarioParams {
        match self {
            NetScale::Small => ScenarioParams::preset(Preset::Small),
            NetScale::Mid => ScenarioParams {
                robots: 64,
                tasks: 256,
                width: 600.0,
                height: 400.0,
                ..ScenarioParams::preset(Preset::Small)
            },
            NetScale::Large => ScenarioParams::preset(Preset::Large),
        }
    }
}

/// What to sweep.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepConfig {
    /// Scale (reported).
    pub scale: NetScale,
    /// Scenario parameters.
    pub params: ScenarioParams,
    /// Scenarios `0..scenarios`.
    pub scenarios: usize,
    /// Seed of the evaluation scenarios.
    pub seed: u64,
    /// Methods, radio ones and others.
    pub methods: Vec<String>,
    /// Model for `formica` and `formica-claims`.
    pub model: Option<PathBuf>,
    /// Loss axis (unlimited range).
    pub losses: Vec<f64>,
    /// Range axis, multiples of the connectivity radius (no loss).
    pub ranges: Vec<f64>,
    /// Round budgets (`None`: until settled).
    pub budgets: Vec<Option<u32>>,
    /// Mean burst length of the burst axis (the loss axis's losses above 0), if any.
    pub burst: Option<f64>,
    /// Packet size, failures and seed of every point (its loss, range, burst and rounds are
    /// the sweep's).
    pub base: NetConfig,
    /// Worker threads.
    pub jobs: Option<usize>,
}

/// One point of the sweep.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Point {
    /// `loss`, `range` or `burst`.
    pub axis: &'static str,
    /// Per-packet loss.
    pub loss: f64,
    /// Range.
    pub range: Range,
    /// Mean burst length.
    pub burst: Option<f64>,
    /// Round budget.
    pub rounds: Option<u32>,
}

impl Point {
    fn net(&self, base: &NetConfig) -> NetConfig {
        NetConfig {
            loss: self.loss,
            range: self.range,
            burst: self.burst,
            rounds: self.rounds,
            ..*base
        }
    }
}

/// Why a sweep cannot run.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    /// A method.
    #[error(transparent)]
    Method(#[from] MethodError),
    /// The radio.
    #[error(transparent)]
    Net(#[from] NetError),
    /// `formica-claims` without a model, or a model that does not load.
    #[error("method `formica-claims`: {0}")]
    Model(String),
    /// A method failed on a scenario.
    #[error("scenario {index}, method `{method}`: {source}")]
    Policy {
        /// Scenario.
        index: u64,
        /// Method.
        method: String,
        /// Why.
        source: PolicyError,
    },
    /// An allocation that does not score.
    #[error("scenario {index}, method `{method}`: {reason}")]
    Metrics {
        /// Scenario.
        index: u64,
        /// Method.
        method: String,
        /// Why.
        reason: String,
    },
    /// Nothing to do.
    #[error("nothing to sweep: {0}")]
    Empty(&'static str),
    /// A figure.
    #[error("figure {path}: {reason}")]
    Plot {
        /// File.
        path: String,
        /// Why.
        reason: String,
    },
    /// The worker pool.
    #[error("thread pool: {0}")]
    Pool(String),
}

/// One radio method at one point on one scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NetRun {
    /// Objective.
    pub objective: f64,
    /// Tasks taken twice or more.
    pub conflicts: usize,
    /// Radio counts.
    pub counts: NetCounts,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// Everything measured on one scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioSweep {
    /// Σ C_i of the robots.
    pub sum_capacity: f64,
    /// Objective of each radio-free method.
    pub fixed: Vec<f64>,
    /// `[point][radio method]`.
    pub net: Vec<Vec<NetRun>>,
}

/// The sweep's results.
#[derive(Debug, Clone)]
pub struct SweepReport {
    /// What ran.
    pub config: SweepConfig,
    /// The points, in order.
    pub points: Vec<Point>,
    /// Radio methods, in order.
    pub net_methods: Vec<String>,
    /// Other methods, in order.
    pub fixed_methods: Vec<String>,
    /// Per scenario.
    pub scenarios: Vec<ScenarioSweep>,
    /// Wall time, seconds.
    pub seconds: f64,
}

/// The points of `cfg` (module header).
pub fn points(cfg: &SweepConfig) -> Vec<Point> {
    let mut out = Vec::new();
    for &loss in &cfg.losses {
        for &rounds in &cfg.budgets {
            out.push(Point {
                axis: "loss",
                loss,
                range: Range::Unlimited,
                burst: None,
                rounds,
            });
        }
    }
    for &x in &cfg.ranges {
        for &rounds in &cfg.budgets {
            out.push(Point {
                axis: "range",
                loss: 0.0,
                range: Range::Times(x),
                burst: None,
                rounds,
            });
        }
    }
    if let Some(l) = cfg.burst {
        for &loss in cfg.losses.iter().filter(|&&p| p > 0.0) {
            // the chain needs L ≥ P / (1 − P): longer bursts where the loss asks for them
            let l = l.max(loss / (1.0 - loss));
            for &rounds in &cfg.budgets {
                out.push(Point {
                    axis: "burst",
                    loss,
                    range: Range::Unlimited,
                    burst: Some(l),
                    rounds,
                });
            }
        }
    }
    out
}

enum NetMethod {
    Cbba,
    Claims(Box<dyn ClaimsMethod>),
}

/// Runs the sweep.
///
/// # Errors
/// [`SweepError`].
pub fn run(cfg: &SweepConfig) -> Result<SweepReport, SweepError> {
    if cfg.scenarios == 0 {
        return Err(SweepError::Empty("--scenarios must be at least 1"));
    }
    if cfg.methods.is_empty() {
        return Err(SweepError::Empty("--methods is empty"));
    }
    cfg.base.check()?;
    let pts = points(cfg);
    for p in &pts {
        p.net(&cfg.base).check()?;
        if p.rounds == Some(0) && cfg.methods.iter().any(|m| m == "cbba") {
            return Err(NetError::ZeroRounds("cbba".into()).into());
        }
    }
    let opts = MethodOptions {
        model: cfg.model.clone(),
        net: cfg.base,
        ..MethodOptions::default()
    };
    let mut net_methods = Vec::new();
    let mut net_impls = Vec::new();
    let mut fixed_methods = Vec::new();
    let mut fixed_impls: Vec<Box<dyn Policy>> = Vec::new();
    for m in &cfg.methods {
        match m.as_str() {
            "cbba" => net_impls.push(NetMethod::Cbba),
            "greedy-claims" => net_impls.push(NetMethod::Claims(greedy_claims(cfg.base)?)),
            name if crate::claims::Refill::of_method(name).is_some() => {
                let refill = crate::claims::Refill::of_method(name)
                    .unwrap_or(crate::claims::Refill::Budgeted);
                let path = cfg
                    .model
                    .as_ref()
                    .ok_or_else(|| SweepError::Model("needs --model PATH".into()))?;
                net_impls.push(NetMethod::Claims(
                    formica_claims(path, cfg.base, refill)
                        .map_err(|e| SweepError::Model(e.to_string()))?,
                ));
            }
            other => {
                fixed_impls.push(policy_by_name(other, &opts)?);
                fixed_methods.push(other.to_string());
                continue;
            }
        }
        net_methods.push(m.clone());
    }
    let start = Instant::now();
    let work = || {
        (0..cfg.scenarios as u64)
            .into_par_iter()
            .map(|index| {
                scenario(
                    cfg,
                    &pts,
                    &net_impls,
                    &net_methods,
                    &fixed_impls,
                    &fixed_methods,
                    index,
                )
            })
            .collect::<Result<Vec<_>, _>>()
    };
    let scenarios = match cfg.jobs {
        Some(j) => rayon::ThreadPoolBuilder::new()
            .num_threads(j.max(1))
            .build()
            .map_err(|e| SweepError::Pool(e.to_string()))?
            .install(work),
        None => work(),
    }?;
    Ok(SweepReport {
        config: cfg.clone(),
        points: pts,
        net_methods,
        fixed_methods,
        scenarios,
        seconds: start.elapsed().as_secs_f64(),
    })
}

fn score(
    scn: &ScenarioData,
    bids: &[f32],
    alloc: &Allocation,
    index: u64,
    method: &str,
) -> Result<crate::metrics::ScenarioMetrics, SweepError> {
    evaluate(scn, bids, alloc).map_err(|e| SweepError::Metrics {
        index,
        method: method.to_string(),
        reason: e.to_string(),
    })
}

fn scenario(
    cfg: &SweepConfig,
    pts: &[Point],
    net_impls: &[NetMethod],
    net_names: &[String],
    fixed: &[Box<dyn Policy>],
    fixed_names: &[String],
    index: u64,
) -> Result<ScenarioSweep, SweepError> {
    let scn = generate(&cfg.params, Domain::Eval, cfg.seed, index);
    let bids = scn.bid_matrix();
    let key = crate::network::scenario_key(&scn);
    let pos: Vec<(f32, f32)> = scn.robots.iter().map(|r| (r.x, r.y)).collect();
    let caps: Vec<f32> = scn.robots.iter().map(|r| r.capacity).collect();
    let t = scn.tasks.len();
    // the robots that fail (the same at every point: failures do not depend on loss or range)
    let mask = Network::new(&cfg.base, &pos, key)?;
    let pol_err = |method: &str, source| SweepError::Policy {
        index,
        method: method.to_string(),
        source,
    };
    let mut fixed_obj = Vec::with_capacity(fixed.len());
    for (p, name) in fixed.iter().zip(fixed_names) {
        let (mut a, _) = p.allocate(&scn).map_err(|e| pol_err(name, e))?;
        for (i, tasks) in a.per_robot.iter_mut().enumerate() {
            if !mask.survives(i) {
                tasks.clear();
            }
        }
        fixed_obj.push(score(&scn, &bids, &a, index, name)?.objective);
    }
    let starts: Vec<Option<Start>> = net_impls
        .iter()
        .zip(net_names)
        .map(|(m, name)| match m {
            NetMethod::Cbba => Ok(None),
            NetMethod::Claims(c) => c.start(&scn).map(Some).map_err(|e| pol_err(name, e)),
        })
        .collect::<Result<_, _>>()?;
    let mut net = Vec::with_capacity(pts.len());
    for p in pts {
        let ncfg = p.net(&cfg.base);
        let mut row = Vec::with_capacity(net_impls.len());
        for ((m, start), name) in net_impls.iter().zip(&starts).zip(net_names) {
            let t0 = Instant::now();
            let mut radio = Network::new(&ncfg, &pos, key)?;
            let (alloc, counts) = match (m, start) {
                (NetMethod::Claims(_), Some(s)) => {
                    let o = rounds_from(s, &mut radio, p.rounds, ncfg.packet_bytes)
                        .map_err(|e| pol_err(name, e))?;
                    (o.allocation, o.counts)
                }
                _ => {
                    let o = crate::cbba::run(&bids, t, &caps, &mut radio, p.rounds);
                    (o.allocation, o.counts)
                }
            };
            let m = score(&scn, &bids, &alloc, index, name)?;
            row.push(NetRun {
                objective: m.objective,
                conflicts: m.conflicts,
                counts,
                seconds: t0.elapsed().as_secs_f64(),
            });
        }
        net.push(row);
    }
    Ok(ScenarioSweep {
        sum_capacity: caps.iter().map(|&c| f64::from(c)).sum(),
        fixed: fixed_obj,
        net,
    })
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let v: Vec<f64> = v.collect();
    summary(&v).mean
}

fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn budget_name(r: Option<u32>) -> String {
    r.map_or_else(|| "unlimited".to_string(), |k| k.to_string())
}

impl SweepReport {
    /// Mean objective of radio method `m` at point `p`.
    pub fn objective_mean(&self, p: usize, m: usize) -> f64 {
        mean(self.scenarios.iter().map(|s| s.net[p][m].objective))
    }

    /// Mean objective of radio-free method `m`.
    pub fn fixed_mean(&self, m: usize) -> f64 {
        mean(self.scenarios.iter().map(|s| s.fixed[m]))
    }

    fn counts_mean(&self, p: usize, m: usize, f: fn(&NetCounts) -> f64) -> f64 {
        mean(self.scenarios.iter().map(|s| f(&s.net[p][m].counts)))
    }

    /// The JSON document: `_meta`, `fixed` (per radio-free method: `objective_mean`,
    /// `objective_std`, `ratio_to_sum_c_mean`, `objective`), `points` (per point: its axis,
    /// loss, range, burst, rounds and per radio method `objective_mean`, `objective_std`,
    /// `ratio_to_sum_c_mean`, `conflicts_mean`, `rounds_mean`, `messages_mean`,
    /// `packets_mean`, `bytes_mean`, `dropped_mean`, `settled_rate`, `seconds_mean`, and
    /// `win_rate_vs_<m>` against every radio-free method).
    pub fn to_json(&self) -> Value {
        let sum_c: Vec<f64> = self.scenarios.iter().map(|s| s.sum_capacity).collect();
        let mut fixed = Map::new();
        for (k, name) in self.fixed_methods.iter().enumerate() {
            let obj: Vec<f64> = self.scenarios.iter().map(|s| s.fixed[k]).collect();
            let ratio: Vec<f64> = obj.iter().zip(&sum_c).map(|(a, b)| a / b).collect();
            let s = summary(&obj);
            fixed.insert(
                name.clone(),
                json!({
                    "objective_mean": num(s.mean),
                    "objective_std": num(s.std),
                    "ratio_to_sum_c_mean": num(summary(&ratio).mean),
                    "objective": obj,
                }),
            );
        }
        let mut points = Vec::new();
        for (p, pt) in self.points.iter().enumerate() {
            let mut ms = Map::new();
            for (m, name) in self.net_methods.iter().enumerate() {
                let obj: Vec<f64> = self
                    .scenarios
                    .iter()
                    .map(|s| s.net[p][m].objective)
                    .collect();
                let ratio: Vec<f64> = obj.iter().zip(&sum_c).map(|(a, b)| a / b).collect();
                let s = summary(&obj);
                let mut o = Map::new();
                o.insert("objective_mean".into(), num(s.mean));
                o.insert("objective_std".into(), num(s.std));
                o.insert("ratio_to_sum_c_mean".into(), num(summary(&ratio).mean));
                o.insert(
                    "conflicts_mean".into(),
                    num(mean(
                        self.scenarios.iter().map(|s| s.net[p][m].conflicts as f64),
                    )),
                );
                for (key, f) in [
                    (
                        "rounds_mean",
                        (|c| f64::from(c.rounds)) as fn(&NetCounts) -> f64,
                    ),
                    ("messages_mean", |c| c.messages as f64),
                    ("packets_mean", |c| c.packets as f64),
                    ("bytes_mean", |c| c.bytes as f64),
                    ("dropped_mean", |c| c.dropped as f64),
                    ("settled_rate", |c| f64::from(u8::from(c.settled))),
                ] {
                    o.insert(key.into(), num(self.counts_mean(p, m, f)));
                }
                o.insert(
                    "seconds_mean".into(),
                    num(mean(self.scenarios.iter().map(|s| s.net[p][m].seconds))),
                );
                for (k, other) in self.fixed_methods.iter().enumerate() {
                    let wins = self
                        .scenarios
                        .iter()
                        .filter(|s| s.net[p][m].objective > s.fixed[k])
                        .count();
                    o.insert(
                        format!("win_rate_vs_{other}"),
                        num(wins as f64 / self.scenarios.len() as f64),
                    );
                }
                o.insert("objective".into(), json!(obj));
                ms.insert(name.clone(), Value::Object(o));
            }
            points.push(json!({
                "axis": pt.axis,
                "loss": pt.loss,
                "range": pt.range.to_string(),
                "burst": pt.burst,
                "rounds": budget_name(pt.rounds),
                "methods": Value::Object(ms),
            }));
        }
        let c = &self.config;
        json!({
            "_meta": {
                "scale": c.scale,
                "params": c.params,
                "scenarios": c.scenarios,
                "seed": c.seed,
                "domain": "eval",
                "model": c.model.as_ref().map(|p| p.display().to_string()),
                "net_base": c.base,
                "sum_capacity_mean": num(summary(&sum_c).mean),
                "seconds_total": self.seconds,
                "range_unit": "multiples of the connectivity radius: the longest edge of the robots' Euclidean minimum spanning tree, per scenario",
            },
            "fixed": Value::Object(fixed),
            "points": points,
        })
    }

    /// The text table: per axis and budget, each radio method's mean objective and packets,
    /// then the radio-free methods' means.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let _ = writeln!(
            s,
            "network sweep: {:?}, {} scenarios, seed {} (objective mean; packets mean in brackets)",
            self.config.scale, self.config.scenarios, self.config.seed
        );
        for (k, name) in self.fixed_methods.iter().enumerate() {
            let _ = writeln!(s, "  {name:<16} {:.3}", self.fixed_mean(k));
        }
        let _ = write!(
            s,
            "{:<6} {:>9} {:>6} {:>10}",
            "axis", "value", "burst", "rounds"
        );
        for m in &self.net_methods {
            let _ = write!(s, " {m:>24}");
        }
        s.push('\n');
        for (p, pt) in self.points.iter().enumerate() {
            let value = match pt.axis {
                "range" => pt.range.to_string(),
                _ => format!("{}", pt.loss),
            };
            let burst = pt.burst.map_or("-".to_string(), |b| format!("{b:.1}"));
            let _ = write!(
                s,
                "{:<6} {:>9} {:>6} {:>10}",
                pt.axis,
                value,
                burst,
                budget_name(pt.rounds)
            );
            for m in 0..self.net_methods.len() {
                let cell = format!(
                    "{:.3} [{:.0}]",
                    self.objective_mean(p, m),
                    self.counts_mean(p, m, |c| c.packets as f64)
                );
                let _ = write!(s, " {cell:>24}");
            }
            s.push('\n');
        }
        s
    }

    /// Writes `objective_vs_loss.svg`, `objective_vs_range.svg`, `objective_vs_burst.svg` (if
    /// swept) and `objective_vs_packets.svg` into `dir`; returns the paths.
    ///
    /// # Errors
    /// [`SweepError::Plot`].
    pub fn figures(&self, dir: &Path) -> Result<Vec<PathBuf>, SweepError> {
        std::fs::create_dir_all(dir).map_err(|e| SweepError::Plot {
            path: dir.display().to_string(),
            reason: e.to_string(),
        })?;
        let mut out = Vec::new();
        for (axis, file, label) in [
            ("loss", "objective_vs_loss.svg", "per-packet loss"),
            (
                "range",
                "objective_vs_range.svg",
                "range / connectivity radius",
            ),
            (
                "burst",
                "objective_vs_burst.svg",
                "per-packet loss (bursts)",
            ),
        ] {
            if self.points.iter().any(|p| p.axis == axis) {
                let path = dir.join(file);
                self.axis_figure(&path, axis, label)
                    .map_err(|reason| SweepError::Plot {
                        path: path.display().to_string(),
                        reason,
                    })?;
                out.push(path);
            }
        }
        let path = dir.join("objective_vs_packets.svg");
        self.pareto_figure(&path)
            .map_err(|reason| SweepError::Plot {
                path: path.display().to_string(),
                reason,
            })?;
        out.push(path);
        Ok(out)
    }

    /// From 90 % of the lowest mean drawn to 2 % above Σ C.
    fn y_range(&self) -> (f64, f64) {
        let mut hi = mean(self.scenarios.iter().map(|s| s.sum_capacity));
        let mut lo = f64::INFINITY;
        for k in 0..self.fixed_methods.len() {
            hi = hi.max(self.fixed_mean(k));
            lo = lo.min(self.fixed_mean(k));
        }
        for p in 0..self.points.len() {
            for m in 0..self.net_methods.len() {
                lo = lo.min(self.objective_mean(p, m));
            }
        }
        let lo = if lo.is_finite() {
            0.9 * lo.max(0.0)
        } else {
            0.0
        };
        (lo, hi * 1.02)
    }

    fn axis_figure(&self, path: &Path, axis: &str, label: &str) -> Result<(), String> {
        let budgets = &self.config.budgets;
        let cols = 3usize;
        let rows = budgets.len().div_ceil(cols).max(1);
        let root = SVGBackend::new(path, (1200, 380 * rows as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let root = root
            .titled(
                &format!(
                    "Objective against {label}, one panel per round budget: where each talking \
                     method falls below the dashed lines of the methods that send nothing"
                ),
                ("sans-serif", 17),
            )
            .map_err(|e| e.to_string())?;
        let panels = root.split_evenly((rows, cols));
        let xval = |p: &Point| match p.range {
            Range::Times(x) if axis == "range" => x,
            _ => p.loss,
        };
        let xs: Vec<f64> = self
            .points
            .iter()
            .filter(|p| p.axis == axis)
            .map(xval)
            .collect();
        let (x0, x1) = xs
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let (x0, x1) = if x1 > x0 {
            (x0, x1)
        } else {
            (x0 - 0.5, x0 + 0.5)
        };
        let (y0, y1) = self.y_range();
        for (b, area) in budgets.iter().zip(panels.iter()) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("rounds: {}", budget_name(*b)), ("sans-serif", 18))
                .margin(8)
                .x_label_area_size(32)
                .y_label_area_size(44)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(|e| e.to_string())?;
            chart
                .configure_mesh()
                .light_line_style(TRANSPARENT)
                .bold_line_style(BLACK.mix(0.12))
                .x_desc(label)
                .y_desc("objective")
                .draw()
                .map_err(|e| e.to_string())?;
            for (m, name) in self.net_methods.iter().enumerate() {
                let color = Palette99::pick(m).to_rgba();
                let series: Vec<(f64, f64)> = self
                    .points
                    .iter()
                    .enumerate()
                    .filter(|(_, p)| p.axis == axis && p.rounds == *b)
                    .map(|(i, p)| (xval(p), self.objective_mean(i, m)))
                    .collect();
                chart
                    .draw_series(LineSeries::new(series.clone(), color.stroke_width(2)))
                    .map_err(|e| e.to_string())?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
                chart
                    .draw_series(
                        series
                            .iter()
                            .map(|&(x, y)| Circle::new((x, y), 3, color.filled())),
                    )
                    .map_err(|e| e.to_string())?;
            }
            for (k, name) in self.fixed_methods.iter().enumerate() {
                let color = Palette99::pick(self.net_methods.len() + k).to_rgba();
                let y = self.fixed_mean(k);
                chart
                    .draw_series(DashedLineSeries::new(
                        vec![(x0, y), (x1, y)],
                        6,
                        4,
                        color.stroke_width(1),
                    ))
                    .map_err(|e| e.to_string())?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .position(SeriesLabelPosition::LowerLeft)
                .draw()
                .map_err(|e| e.to_string())?;
        }
        root.present().map_err(|e| e.to_string())
    }

    fn pareto_figure(&self, path: &Path) -> Result<(), String> {
        let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| e.to_string())?;
        let mut pts: Vec<(usize, f64, f64)> = Vec::new();
        for (p, pt) in self.points.iter().enumerate() {
            if pt.axis != "loss" {
                continue;
            }
            for m in 0..self.net_methods.len() {
                let packets = self.counts_mean(p, m, |c| c.packets as f64);
                if packets > 0.0 {
                    pts.push((m, packets, self.objective_mean(p, m)));
                }
            }
        }
        let hi = pts.iter().map(|p| p.1).fold(10.0f64, f64::max) * 1.5;
        let (y0, y1) = self.y_range();
        let mut chart = ChartBuilder::on(&root)
            .caption(
                "Objective against packets sent (loss axis, every budget): up and to the left is \
                 better; the claims protocols reach most of it with a packet per robot and round",
                ("sans-serif", 15),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(50)
            .build_cartesian_2d((1.0f64..hi).log_scale(), y0..y1)
            .map_err(|e| e.to_string())?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .x_desc("packets sent per scenario (log)")
            .y_desc("objective")
            .draw()
            .map_err(|e| e.to_string())?;
        for (m, name) in self.net_methods.iter().enumerate() {
            let color = Palette99::pick(m).to_rgba();
            chart
                .draw_series(
                    pts.iter()
                        .filter(|p| p.0 == m)
                        .map(|&(_, x, y)| Circle::new((x, y), 4, color.filled())),
                )
                .map_err(|e| e.to_string())?
                .label(name.clone())
                .legend(move |(x, y)| Circle::new((x + 8, y), 4, color.filled()));
        }
        for (k, name) in self.fixed_methods.iter().enumerate() {
            let color = Palette99::pick(self.net_methods.len() + k).to_rgba();
            let y = self.fixed_mean(k);
            chart
                .draw_series(DashedLineSeries::new(
                    vec![(1.0, y), (hi, y)],
                    6,
                    4,
                    color.stroke_width(1),
                ))
                .map_err(|e| e.to_string())?
                .label(format!("{name} (0 packets)"))
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], color));
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(|e| e.to_string())?;
        root.present().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tiny_sweep_runs_and_draws() {
        let cfg = SweepConfig {
            scale: NetScale::Small,
            params: NetScale::Small.params(),
            scenarios: 2,
            seed: 1,
            methods: ["cbba", "greedy-claims", "greedy", "auction"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            model: None,
            losses: vec![0.0, 0.5],
            ranges: vec![1.0],
            budgets: vec![Some(1), None],
            burst: Some(3.0),
            base: NetConfig::default(),
            jobs: Some(1),
        };
        let r = run(&cfg).unwrap();
        // 2 losses + 1 range + 1 bursty loss, each at 2 budgets
        assert_eq!(r.points.len(), 8);
        let j = r.to_json();
        assert_eq!(j["points"].as_array().unwrap().len(), 8);
        // the perfect network's settled cbba equals the auction
        let cbba = r.objective_mean(1, 0);
        assert!((cbba - r.fixed_mean(1)).abs() < 1e-9, "{cbba}");
        let dir = std::env::temp_dir().join(format!("formica-net-{}", std::process::id()));
        let files = r.figures(&dir).unwrap();
        assert_eq!(files.len(), 4);
        for f in files {
            assert!(std::fs::read_to_string(&f).unwrap().contains("<svg"));
        }
        let _ = std::fs::remove_dir_all(dir);
        assert!(r.table().contains("greedy-claims"));
        let zero = SweepConfig {
            budgets: vec![Some(0)],
            ..cfg
        };
        assert!(matches!(
            run(&zero),
            Err(SweepError::Net(NetError::ZeroRounds(_)))
        ));
    }
}
