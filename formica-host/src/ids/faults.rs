//! What a wrong roster costs (docs/ids.md §5): fault injection, a scorer with true bids, and
//! the fault curves (JSON and SVG).
//!
//! Faults ([`Fault`]), each drawn from a seeded ChaCha8 stream per scenario:
//! - `Dropout(p)`: ⌊p·N + ½⌋ robots never show up; the others keep their IDs and still believe
//!   in N (so do the anonymous methods: the world's N stays N).
//! - `WrongN(r)`: every robot believes N' = ⌊r·N + ½⌋ (IDs stay 0…N−1, so for N' < N the robots
//!   with ID ≥ N' are refused by the core and fall back to greedy).
//! - `Duplicate(d)`: d robots carry the ID of another robot (theirs is then nobody's).
//! - `TaskNoise(s)`: every robot sees every task displaced by its own Gaussian error of
//!   σ = s · min(W, H) (clipped to Ω), and decides on what it sees; for `id-deal` this means
//!   the robots may no longer agree on the deal.
//!
//! Scoring ([`score`]): a robot carries out its chosen tasks in the order its method listed
//! them, skipping any whose true bid no longer fits its capacity (only noise can cause that);
//! the objective is SPEC.md §6's `Σ_j max_i b_ij x_ij` at the true bids.

use super::br::IdBrPolicy;
use super::{IdDealPolicy, RosterAssignment};
use crate::methods::{policy_by_name, MethodOptions};
use crate::policy::{Allocation, Policy, PolicyError};
use crate::scenario::{generate, Domain, ScenarioData, ScenarioParams};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rayon::prelude::*;

/// A roster or perception fault (module header).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Fault {
    /// No fault.
    None,
    /// A share of the robots is missing, unknown to the others.
    Dropout(f64),
    /// Every robot believes in N' = r·N.
    WrongN(f64),
    /// This many robots carry another robot's ID.
    Duplicate(usize),
    /// Every robot sees the tasks with its own position error σ = s·min(W, H).
    TaskNoise(f32),
}

/// A scenario under a fault: the robots that are there, their roster and what they see.
#[derive(Debug, Clone)]
pub struct Faulted {
    /// The physical robots (the world's N is what they believe).
    pub scenario: ScenarioData,
    /// Their IDs and believed N.
    pub roster: RosterAssignment,
    /// Per robot, the task list it sees (`None`: every robot sees the true list).
    pub views: Option<Vec<Vec<formica_core::Task>>>,
}

/// Applies `fault` to `scn` with the random stream `seed`.
pub fn apply(scn: &ScenarioData, fault: Fault, seed: u64) -> Faulted {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = scn.robots.len();
    let mut roster = RosterAssignment::by_index(scn);
    let mut out = scn.clone();
    let mut views = None;
    match fault {
        Fault::None => {}
        Fault::Dropout(p) => {
            let gone = ((p * n as f64) + 0.5).floor() as usize;
            let mut idx: Vec<usize> = (0..n).collect();
            idx.shuffle(&mut rng);
            let mut keep: Vec<usize> = idx[gone.min(n)..].to_vec();
            keep.sort_unstable();
            out.robots = keep.iter().map(|&k| scn.robots[k]).collect();
            roster.ids = keep.iter().map(|&k| k as u32).collect();
        }
        Fault::WrongN(r) => {
            let believed = ((r * n as f64) + 0.5).floor().max(1.0) as u32;
            out.world.robots = believed;
            roster.robots = believed;
        }
        Fault::Duplicate(d) => {
            let mut idx: Vec<usize> = (0..n).collect();
            idx.shuffle(&mut rng);
            // robot idx[2q] takes the ID of robot idx[2q + 1]
            for q in 0..d.min(n / 2) {
                roster.ids[idx[2 * q]] = idx[2 * q + 1] as u32;
            }
        }
        Fault::TaskNoise(s) => {
            let sigma = f64::from(s) * f64::from(scn.world.width.min(scn.world.height));
            // σ is NaN only for a NaN share: then nobody sees any error
            let normal = Normal::new(0.0, sigma.max(0.0)).ok();
            let (w, h) = (f64::from(scn.world.width), f64::from(scn.world.height));
            views = Some(
                (0..n)
                    .map(|_| {
                        scn.tasks
                            .iter()
                            .map(|t| formica_core::Task {
                                x: (f64::from(t.x) + normal.map_or(0.0, |d| d.sample(&mut rng)))
                                    .clamp(0.0, w) as f32,
                                y: (f64::from(t.y) + normal.map_or(0.0, |d| d.sample(&mut rng)))
                                    .clamp(0.0, h) as f32,
                                reward: t.reward,
                            })
                            .collect()
                    })
                    .collect(),
            );
        }
    }
    Faulted {
        scenario: out,
        roster,
        views,
    }
}

/// The objective of `alloc` at the true bids of `scn` (module header: tasks that no longer
/// fit are skipped, in the listed order).
pub fn score(scn: &ScenarioData, alloc: &Allocation) -> f64 {
    let t = scn.tasks.len();
    let mut best = vec![0.0f64; t];
    for (robot, tasks) in scn.robots.iter().zip(&alloc.per_robot) {
        let mut load = 0.0f64;
        for &j in tasks {
            let Some(task) = scn.tasks.get(usize::from(j)) else {
                continue;
            };
            let b = f64::from(formica_core::bids::bid(
                robot.x,
                robot.y,
                task,
                scn.world.eps,
            ));
            if crate::metrics::within_capacity(load + b, f64::from(robot.capacity)) {
                load += b;
                best[usize::from(j)] = best[usize::from(j)].max(b);
            }
        }
    }
    best.iter().sum()
}

/// A method under test: a registry policy (anonymous) or an ID rule.
enum Method {
    Anonymous(Box<dyn Policy>),
    Deal(IdDealPolicy),
    Br(IdBrPolicy),
}

impl Method {
    fn allocate(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<Allocation, PolicyError> {
        match self {
            Method::Anonymous(p) => p.allocate(scn).map(|a| a.0),
            Method::Deal(p) => p.allocate_with(scn, roster).map(|a| a.0),
            Method::Br(p) => p.allocate_with(scn, roster).map(|r| r.allocation),
        }
    }

    /// The allocation under `f`: with per-robot views, every robot runs the method on its own
    /// view and keeps its own decision.
    fn run(&self, f: &Faulted) -> Result<Allocation, PolicyError> {
        let Some(views) = &f.views else {
            return self.allocate(&f.scenario, &f.roster);
        };
        let mut per_robot = Vec::with_capacity(views.len());
        for (k, view) in views.iter().enumerate() {
            let seen = ScenarioData {
                tasks: view.clone(),
                ..f.scenario.clone()
            };
            let mut a = self.allocate(&seen, &f.roster)?;
            per_robot.push(std::mem::take(&mut a.per_robot[k]));
        }
        Ok(Allocation { per_robot })
    }
}

/// One point of a curve.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CurvePoint {
    /// The fault.
    pub fault: Fault,
    /// The fault's level as a number (share, ratio, count or σ share).
    pub level: f64,
    /// Per method (in the order asked), the mean objective.
    pub mean: Vec<f64>,
    /// Per method, the standard error of the mean.
    pub se: Vec<f64>,
    /// Per method, the share of scenarios it beats greedy under the same fault.
    pub wins_vs_greedy: Vec<f64>,
}

/// The curves of one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Curves {
    /// Scenario parameters.
    pub params: ScenarioParams,
    /// Evaluation seed.
    pub seed: u64,
    /// Scenarios per point.
    pub scenarios: usize,
    /// Method names.
    pub methods: Vec<String>,
    /// The points, fault by fault.
    pub points: Vec<CurvePoint>,
}

/// Why the curves cannot be measured.
#[derive(Debug, thiserror::Error)]
pub enum FaultError {
    /// A method name the registry does not know, or a model that does not load.
    #[error("{0}")]
    Method(#[from] crate::methods::MethodError),
    /// A method failed on a scenario.
    #[error("{method}, scenario {index}: {source}")]
    Policy {
        /// The method.
        method: String,
        /// The scenario.
        index: u64,
        /// Why.
        source: PolicyError,
    },
}

fn method(name: &str, opts: &MethodOptions) -> Result<Method, FaultError> {
    Ok(match name {
        "id-deal" => Method::Deal(IdDealPolicy::default()),
        "id-br" => Method::Br(IdBrPolicy::default()),
        other => Method::Anonymous(policy_by_name(other, opts)?),
    })
}

fn level(f: Fault) -> f64 {
    match f {
        Fault::None => 0.0,
        Fault::Dropout(p) => p,
        Fault::WrongN(r) => r,
        Fault::Duplicate(d) => d as f64,
        Fault::TaskNoise(s) => f64::from(s),
    }
}

/// Measures every method under every fault on scenarios 0…`scenarios` of `seed` (Domain::Eval);
/// the fault of scenario i is drawn from the scenario seed of `(seed XOR (f + 1)·2⁴⁰, i)`,
/// f the fault's index in `faults`.
/// `greedy` must be among the methods (the wins are counted against it).
///
/// # Errors
/// [`FaultError`] for an unknown method or one that fails.
pub fn curves(
    params: &ScenarioParams,
    seed: u64,
    scenarios: usize,
    methods: &[String],
    opts: &MethodOptions,
    faults: &[Fault],
) -> Result<Curves, FaultError> {
    let ms = methods
        .iter()
        .map(|m| method(m, opts))
        .collect::<Result<Vec<_>, _>>()?;
    let greedy = methods.iter().position(|m| m == "greedy");
    let mut points = Vec::with_capacity(faults.len());
    for (fi, &fault) in faults.iter().enumerate() {
        let per: Vec<Vec<f64>> = (0..scenarios as u64)
            .into_par_iter()
            .map(|i| {
                let scn = generate(params, Domain::Eval, seed, i);
                let f = apply(
                    &scn,
                    fault,
                    crate::scenario::scenario_seed(Domain::Eval, seed ^ ((fi as u64 + 1) << 40), i),
                );
                ms.iter()
                    .zip(methods)
                    .map(|(m, name)| {
                        m.run(&f).map(|a| score(&f.scenario, &a)).map_err(|source| {
                            FaultError::Policy {
                                method: name.clone(),
                                index: i,
                                source,
                            }
                        })
                    })
                    .collect::<Result<Vec<f64>, _>>()
            })
            .collect::<Result<_, _>>()?;
        let k = methods.len();
        let s = scenarios.max(1) as f64;
        let mean: Vec<f64> = (0..k)
            .map(|q| per.iter().map(|r| r[q]).sum::<f64>() / s)
            .collect();
        let se = (0..k)
            .map(|q| {
                let var =
                    per.iter().map(|r| (r[q] - mean[q]).powi(2)).sum::<f64>() / (s - 1.0).max(1.0);
                (var / s).sqrt()
            })
            .collect();
        let wins_vs_greedy = (0..k)
            .map(|q| {
                greedy.map_or(f64::NAN, |g| {
                    per.iter().filter(|r| r[q] > r[g] + 1e-9).count() as f64 / s
                })
            })
            .collect();
        points.push(CurvePoint {
            fault,
            level: level(fault),
            mean,
            se,
            wins_vs_greedy,
        });
    }
    Ok(Curves {
        params: *params,
        seed,
        scenarios,
        methods: methods.to_vec(),
        points,
    })
}

/// Draws one line chart per fault kind (mean objective against the level, one line per
/// method, ± one standard error as whiskers) side by side into an SVG at `path`.
///
/// # Errors
/// The plot's drawing errors, as text.
pub fn plot(curves: &Curves, path: &std::path::Path, heading: &str) -> Result<(), String> {
    use plotters::prelude::*;
    type Kind = (&'static str, fn(&Fault) -> bool);
    let kinds: [Kind; 4] = [
        ("dropout share", |f| {
            matches!(f, Fault::Dropout(_) | Fault::None)
        }),
        ("believed N / N", |f| matches!(f, Fault::WrongN(_))),
        ("robots with a duplicate ID", |f| {
            matches!(f, Fault::Duplicate(_))
        }),
        ("task position noise (share of min(W, H))", |f| {
            matches!(f, Fault::TaskNoise(_))
        }),
    ];
    let panels: Vec<(&str, Vec<&CurvePoint>)> = kinds
        .iter()
        .map(|(name, is)| {
            (
                *name,
                curves
                    .points
                    .iter()
                    .filter(|p| is(&p.fault))
                    .collect::<Vec<_>>(),
            )
        })
        .filter(|(_, v)| v.len() > 1)
        .collect();
    if panels.is_empty() {
        return Err("no curve has two points".into());
    }
    let e = |x: &dyn std::fmt::Display| x.to_string();
    let root = SVGBackend::new(path, (420 * panels.len() as u32, 400)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let root = root
        .titled(heading, ("sans-serif", 18))
        .map_err(|x| e(&x))?;
    let areas = root.split_evenly((1, panels.len()));
    let colours = [
        RED,
        BLUE,
        GREEN,
        MAGENTA,
        BLACK,
        CYAN,
        RGBColor(200, 120, 0),
    ];
    for (area, (name, pts)) in areas.iter().zip(&panels) {
        let xs: Vec<f64> = pts.iter().map(|p| p.level).collect();
        let (x0, x1) = (
            xs.iter().copied().fold(f64::INFINITY, f64::min),
            xs.iter().copied().fold(f64::NEG_INFINITY, f64::max),
        );
        let ys = pts.iter().flat_map(|p| p.mean.iter().copied());
        let (y0, y1) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), y| {
            (a.min(y), b.max(y))
        });
        let pad = (y1 - y0).max(0.1) * 0.08;
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(45)
            .build_cartesian_2d(x0..x1 + 1e-9, (y0 - pad)..(y1 + pad))
            .map_err(|x| e(&x))?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .x_desc(*name)
            .y_desc("mean objective")
            .draw()
            .map_err(|x| e(&x))?;
        for (q, m) in curves.methods.iter().enumerate() {
            let c = colours[q % colours.len()];
            let line: Vec<(f64, f64)> = pts.iter().map(|p| (p.level, p.mean[q])).collect();
            chart
                .draw_series(LineSeries::new(line.clone(), c.stroke_width(2)))
                .map_err(|x| e(&x))?
                .label(m.as_str())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2))
                });
            chart
                .draw_series(pts.iter().map(|p| {
                    PathElement::new(
                        vec![
                            (p.level, p.mean[q] - p.se[q]),
                            (p.level, p.mean[q] + p.se[q]),
                        ],
                        c.stroke_width(1),
                    )
                }))
                .map_err(|x| e(&x))?;
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .position(SeriesLabelPosition::LowerLeft)
            .draw()
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Preset;

    #[test]
    fn faults_do_what_they_say() {
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 2, 0);
        let f = apply(&scn, Fault::Dropout(0.25), 7);
        assert_eq!(f.scenario.robots.len(), 12);
        assert_eq!(f.scenario.world.robots, 16);
        assert_eq!(f.roster.ids.len(), 12);
        assert!(f.roster.ids.windows(2).all(|w| w[0] < w[1]));
        let f = apply(&scn, Fault::WrongN(0.75), 7);
        assert_eq!((f.scenario.world.robots, f.roster.robots), (12, 12));
        let f = apply(&scn, Fault::Duplicate(2), 7);
        let mut ids = f.roster.ids.clone();
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), 14);
        let f = apply(&scn, Fault::TaskNoise(0.01), 7);
        let views = f.views.unwrap();
        assert_eq!(views.len(), 16);
        assert_ne!(views[0], views[1]);
        // the same seed, the same fault
        assert_eq!(
            apply(&scn, Fault::Dropout(0.5), 3).roster,
            apply(&scn, Fault::Dropout(0.5), 3).roster
        );
    }

    #[test]
    fn score_is_the_objective_for_feasible_allocations() {
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 2, 1);
        let (alloc, _) = IdDealPolicy::default().allocate(&scn).unwrap();
        let m = crate::metrics::evaluate(&scn, &scn.bid_matrix(), &alloc).unwrap();
        assert!((score(&scn, &alloc) - m.objective).abs() < 1e-9);
        let c = curves(
            &ScenarioParams::preset(Preset::Small),
            2,
            2,
            &["greedy".to_string(), "id-deal".to_string()],
            &MethodOptions::default(),
            &[Fault::None, Fault::Dropout(0.5)],
        )
        .unwrap();
        assert_eq!(c.points.len(), 2);
        assert_eq!(c.points[0].wins_vs_greedy[0], 0.0);
    }
}
