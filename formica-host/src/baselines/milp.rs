//! The exact multiple-knapsack MILP (SPEC.md §6): the model and the validation shared by its
//! two backends, and the baseline `milp` with HiGHS (feature `milp`). The baseline
//! `milp-cbc` solves the same model with CBC, the paper's solver, in [`cbc`] (feature `cbc`).
//!
//! Model ([`build_model`]): maximise Σ_ij b_ij x_ij subject to Σ_j b_ij x_ij ≤ C_i for every
//! robot i, Σ_i x_ij ≤ 1 for every task j, x_ij ∈ {0, 1}. Variables with b_ij > C_i are
//! dropped (they can never be 1), so the model has N + T rows and at most N·T binary columns
//! (about one million at the large preset: nearly every pair fits there).
//!
//! HiGHS settings ([`MilpOptions`]): a wall-clock `time_limit` (default 10 s), HiGHS's
//! relative gap `mip_rel_gap` (HiGHS default 1e-4 unless set), `threads` = 1 (many scenarios
//! are solved at once under rayon; since HiGHS 1.2 every calling thread has its own scheduler,
//! so concurrent instances do not share workers), a fixed `random_seed`, and optionally a
//! warm start with the [`crate::auction`] allocation, passed as a complete MIP start through
//! `Highs_setSolution` (HiGHS checks it and keeps it as its first incumbent).
//!
//! HiGHS never proves optimality here at the default gap: the LP relaxation is Σ_i C_i
//! (weights equal values, so every robot fills up fractionally), and closing the gap is a
//! subset-sum search. The time limit therefore always binds and the incumbent depends on the
//! machine's load (TOOLCHAIN.md, FINDINGS.md). A short HiGHS run does not reproduce the
//! paper's 7.22 (docs/foundation-results.md); `milp-cbc` does.
//!
//! The returned columns are validated ([`validate`]) before anything is reported: every
//! value within 1e-6 of 0 or 1 (HiGHS's and CBC's integrality tolerance), then rounded; no
//! task twice; every capacity within [`crate::metrics::CAPACITY_REL_TOL`]. A failure is an
//! error, not a repaired solution. [`RunInfo`] carries the incumbent (recomputed from the
//! validated columns in f64), the solver's dual bound (HiGHS: `mip_dual_bound`), the gap
//! (bound − incumbent) / incumbent, the solver status and the wall time (model build +
//! solve).

#[cfg(feature = "cbc")]
pub mod cbc;

#[cfg(feature = "milp")]
use crate::auction::sequential_auction;
#[cfg(feature = "milp")]
use crate::methods::MilpOptions;
use crate::metrics::within_capacity;
use crate::policy::{Allocation, PolicyError};
#[cfg(feature = "milp")]
use crate::policy::{Policy, RunInfo};
use crate::scenario::ScenarioData;
#[cfg(feature = "milp")]
use highs::{ColProblem, HighsModelStatus, HighsOptionValue, HighsSolutionStatus, Model, Sense};

/// Integrality tolerance on the returned column values.
pub const INTEGRALITY_TOL: f64 = 1e-6;

/// The MILP of one scenario, independent of the solver: its columns and capacities.
#[derive(Debug, Clone)]
pub struct KnapsackModel {
    /// Robots N.
    pub robots: usize,
    /// Tasks T.
    pub tasks: usize,
    /// C_i of every robot.
    pub capacities: Vec<f32>,
    /// (robot, task) of every column, robot-major: the pairs with 0 < b_ij ≤ C_i.
    pub columns: Vec<(u32, u32)>,
    /// Column of pair (i, j) at `i·T + j`, `u32::MAX` where the pair was dropped.
    pub column_of: Vec<u32>,
}

/// Checks the scenario and the bid matrix and builds the model's columns (pairs with
/// b_ij > C_i or b_ij ≤ 0 dropped).
///
/// # Errors
/// The core's validation errors for a bad scenario or robot, [`PolicyError::Other`] when
/// `bids` is not N·T long.
pub fn build_model(scn: &ScenarioData, bids: &[f32]) -> Result<KnapsackModel, PolicyError> {
    let core = scn.core()?;
    for r in &scn.robots {
        r.check(core.world())?;
    }
    let (n, t) = (scn.robots.len(), scn.tasks.len());
    if bids.len() != n * t {
        return Err(PolicyError::Other(format!(
            "bid matrix has {} entries, expected {}",
            bids.len(),
            n * t
        )));
    }
    let capacities: Vec<f32> = scn.robots.iter().map(|r| r.capacity).collect();
    let mut columns = Vec::new();
    let mut column_of = vec![u32::MAX; n * t];
    for (i, &c) in capacities.iter().enumerate() {
        for j in 0..t {
            let b = bids[i * t + j];
            if b > 0.0 && b <= c {
                column_of[i * t + j] = columns.len() as u32;
                columns.push((i as u32, j as u32));
            }
        }
    }
    Ok(KnapsackModel {
        robots: n,
        tasks: t,
        capacities,
        columns,
        column_of,
    })
}

/// Validates a solver's column values against `model` and returns the allocation and its
/// objective Σ b_ij x_ij (f64 from the f32 bids): every value binary within
/// [`INTEGRALITY_TOL`], no task twice, every capacity within
/// [`crate::metrics::CAPACITY_REL_TOL`].
///
/// # Errors
/// [`PolicyError::Solver`] (prefixed with `solver`) naming the first violation; a wrong
/// number of values is one too.
pub fn validate(
    model: &KnapsackModel,
    bids: &[f32],
    values: &[f64],
    solver: &str,
) -> Result<(Allocation, f64), PolicyError> {
    let fail = |what: String| PolicyError::Solver(format!("{solver}: {what}"));
    let (n, t) = (model.robots, model.tasks);
    if values.len() != model.columns.len() {
        return Err(fail(format!(
            "{} column values for {} columns",
            values.len(),
            model.columns.len()
        )));
    }
    let mut per_robot = vec![Vec::new(); n];
    let mut load = vec![0.0f64; n];
    let mut owner = vec![u32::MAX; t];
    let mut incumbent = 0.0;
    for (&v, &(i, j)) in values.iter().zip(&model.columns) {
        let on = if (v - 1.0).abs() <= INTEGRALITY_TOL {
            true
        } else if v.abs() <= INTEGRALITY_TOL {
            false
        } else {
            return Err(fail(format!("x[{i},{j}] = {v} is not binary")));
        };
        if !on {
            continue;
        }
        let (iu, ju) = (i as usize, j as usize);
        if owner[ju] != u32::MAX {
            return Err(fail(format!(
                "task {j} assigned to robots {} and {i}",
                owner[ju]
            )));
        }
        owner[ju] = i;
        let b = f64::from(bids[iu * t + ju]);
        load[iu] += b;
        incumbent += b;
        per_robot[iu].push(j as u16);
    }
    for (i, (&l, &c)) in load.iter().zip(&model.capacities).enumerate() {
        if !within_capacity(l, f64::from(c)) {
            return Err(fail(format!("robot {i} load {l} above its capacity {c}")));
        }
    }
    Ok((Allocation { per_robot }, incumbent))
}

/// What one MILP solve produced.
#[cfg(feature = "milp")]
#[derive(Debug, Clone)]
pub struct MilpSolution {
    /// The validated allocation of the incumbent.
    pub allocation: Allocation,
    /// Σ b_ij x_ij of that allocation (f64, from the f32 bids).
    pub incumbent: f64,
    /// HiGHS's objective value for its incumbent.
    pub highs_objective: f64,
    /// HiGHS's dual (upper) bound, if finite.
    pub dual_bound: Option<f64>,
    /// HiGHS model status.
    pub status: HighsModelStatus,
    /// Objective of the warm start, if one was passed.
    pub warm_start: Option<f64>,
    /// Binary columns in the model.
    pub columns: usize,
}

#[cfg(feature = "milp")]
impl MilpSolution {
    /// (bound − incumbent) / incumbent, if both exist and the incumbent is positive.
    pub fn gap(&self) -> Option<f64> {
        let b = self.dual_bound?;
        (self.incumbent > 0.0).then(|| (b - self.incumbent).max(0.0) / self.incumbent)
    }
}

#[cfg(feature = "milp")]
fn solver(what: &str) -> PolicyError {
    PolicyError::Solver(format!("HiGHS: {what}"))
}

#[cfg(feature = "milp")]
fn set_option<V: HighsOptionValue>(
    model: &mut Model,
    name: &str,
    value: V,
) -> Result<(), PolicyError> {
    model
        .try_set_option(name, value)
        .map_err(|_| solver(&format!("cannot set option {name}")))
}

/// Solves the multiple-knapsack MILP of `scn` with row-major bids `bids` with HiGHS.
///
/// # Errors
/// [`PolicyError::NoSolution`] when HiGHS returns no incumbent within its limits,
/// [`PolicyError::Solver`] when HiGHS fails or returns a solution that does not validate,
/// and the core's validation errors for a bad scenario.
#[cfg(feature = "milp")]
pub fn solve(
    scn: &ScenarioData,
    bids: &[f32],
    opts: &MilpOptions,
) -> Result<MilpSolution, PolicyError> {
    let km = build_model(scn, bids)?;
    let (n, t) = (km.robots, km.tasks);
    let caps = &km.capacities;
    let cols = &km.columns;

    let mut pb = ColProblem::new();
    let cap_rows: Vec<_> = caps.iter().map(|&c| pb.add_row(..=f64::from(c))).collect();
    let task_rows: Vec<_> = (0..t).map(|_| pb.add_row(..=1.0)).collect();
    for &(i, j) in cols {
        let (i, j) = (i as usize, j as usize);
        let b = f64::from(bids[i * t + j]);
        pb.add_integer_column(b, 0.0..=1.0, [(cap_rows[i], b), (task_rows[j], 1.0)]);
    }
    if cols.is_empty() {
        // Nothing fits anywhere: the optimum is the empty allocation, proved.
        return Ok(MilpSolution {
            allocation: Allocation {
                per_robot: vec![Vec::new(); n],
            },
            incumbent: 0.0,
            highs_objective: 0.0,
            dual_bound: Some(0.0),
            status: HighsModelStatus::Optimal,
            warm_start: None,
            columns: 0,
        });
    }

    let mut model = pb
        .try_optimise(Sense::Maximise)
        .map_err(|e| solver(&format!("model rejected ({e:?})")))?;
    set_option(&mut model, "time_limit", opts.time_limit)?;
    set_option(&mut model, "threads", opts.threads.max(1) as i32)?;
    set_option(&mut model, "random_seed", opts.random_seed)?;
    set_option(&mut model, "output_flag", false)?;
    if let Some(g) = opts.rel_gap {
        set_option(&mut model, "mip_rel_gap", g)?;
    }

    let mut warm_start = None;
    if opts.warm_start {
        let (start, _) = sequential_auction(bids, t, caps);
        let mut x = vec![0.0f64; cols.len()];
        let mut value = 0.0;
        for (i, tasks) in start.per_robot.iter().enumerate() {
            for &j in tasks {
                let c = km.column_of[i * t + usize::from(j)];
                if let Some(v) = x.get_mut(c as usize) {
                    *v = 1.0;
                    value += f64::from(bids[i * t + usize::from(j)]);
                }
            }
        }
        model
            .try_set_solution(Some(&x), None, None, None)
            .map_err(|e| solver(&format!("warm start rejected ({e:?})")))?;
        warm_start = Some(value);
    }

    let solved = model
        .try_solve()
        .map_err(|e| solver(&format!("run failed ({e:?})")))?;
    let status = solved.status();
    let dual_bound = solved
        .double_info_value(c"mip_dual_bound")
        .ok()
        .filter(|b| b.is_finite());
    if solved.primal_solution_status() != HighsSolutionStatus::Feasible {
        return Err(PolicyError::NoSolution(format!(
            "HiGHS status {status:?}, no incumbent, dual bound {dual_bound:?}, {} columns",
            cols.len()
        )));
    }
    let highs_objective = solved.objective_value();
    let values = solved.get_solution();
    let (allocation, incumbent) = validate(&km, bids, values.columns(), "HiGHS")?;
    Ok(MilpSolution {
        allocation,
        incumbent,
        highs_objective,
        dual_bound,
        status,
        warm_start,
        columns: cols.len(),
    })
}

/// The `milp` method as a [`Policy`] (centralised: it sees every bid).
#[cfg(feature = "milp")]
#[derive(Debug, Clone, Copy)]
pub struct MilpPolicy {
    /// Solver settings.
    pub options: MilpOptions,
}

#[cfg(feature = "milp")]
impl Policy for MilpPolicy {
    fn name(&self) -> &str {
        "milp"
    }
    fn communication_free(&self) -> bool {
        false
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = std::time::Instant::now();
        let bids = scn.bid_matrix();
        let sol = solve(scn, &bids, &self.options)?;
        let improved = match sol.warm_start {
            Some(w) if sol.incumbent > w + 1e-9 => ", improved on the warm start",
            Some(_) => ", incumbent = warm start",
            None => "",
        };
        let info = RunInfo {
            bound: sol.dual_bound,
            gap: sol.gap(),
            seconds: start.elapsed().as_secs_f64(),
            messages: None,
            incumbent: Some(sol.incumbent),
            status: Some(format!(
                "{:?}, {} columns{improved}",
                sol.status, sol.columns
            )),
            ..RunInfo::default()
        };
        Ok((sol.allocation, info))
    }
}

/// Helpers shared by the tests of both backends.
#[cfg(test)]
pub(crate) mod testing {
    use crate::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};

    /// The hand-made case of both backends' tests: one robot with capacity 0.5 at the
    /// origin; tasks of reward 1 at distance 1.5, 2.5, 3.5 (ε = 0.5): bids 0.5, 1/3, 0.25.
    /// Best: {t0} = 0.5 (t1 + t2 = 0.583 > 0.5).
    pub(crate) fn hand_made() -> ScenarioData {
        crate::scenario::on_a_line(10.0, &[1.5, 2.5, 3.5], &[(0.0, 0.5)])
    }

    /// Best Σ b x by trying every assignment of each task to nobody or one robot.
    pub(crate) fn brute_force(scn: &ScenarioData, bids: &[f32]) -> f64 {
        let (n, t) = (scn.robots.len(), scn.tasks.len());
        let mut best = 0.0f64;
        let mut code = vec![0usize; t]; // 0 = nobody, k = robot k − 1
        loop {
            let mut load = vec![0.0f64; n];
            let mut value = 0.0;
            for (j, &k) in code.iter().enumerate() {
                if k > 0 {
                    let b = f64::from(bids[(k - 1) * t + j]);
                    load[k - 1] += b;
                    value += b;
                }
            }
            if load
                .iter()
                .zip(&scn.robots)
                .all(|(l, r)| *l <= f64::from(r.capacity))
            {
                best = best.max(value);
            }
            // next code in base n + 1
            let mut j = 0;
            loop {
                if j == t {
                    return best;
                }
                code[j] += 1;
                if code[j] <= n {
                    break;
                }
                code[j] = 0;
                j += 1;
            }
        }
    }

    /// Tiny scenario `s`: 3 robots, 6 tasks on a 40 × 30 field, 4^6 = 4096 assignments.
    pub(crate) fn tiny(s: u64) -> ScenarioData {
        let p = ScenarioParams {
            robots: 3,
            tasks: 6,
            width: 40.0,
            height: 30.0,
            clusters: 2,
            ..ScenarioParams::preset(Preset::Small)
        };
        generate(&p, Domain::Eval, 5, s)
    }
}

#[cfg(all(test, feature = "milp"))]
mod tests {
    use super::testing::{brute_force, hand_made, tiny};
    use super::*;
    use crate::auction::AuctionPolicy;
    use crate::metrics::evaluate;
    use crate::policy::CorePolicy;
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};
    use formica_core::Greedy;

    fn short(time_limit: f64, warm_start: bool) -> MilpOptions {
        MilpOptions {
            time_limit,
            warm_start,
            ..MilpOptions::default()
        }
    }

    #[test]
    fn tiny_instances_match_brute_force() {
        for s in 0..4 {
            let scn = tiny(s);
            let bids = scn.bid_matrix();
            let exact = brute_force(&scn, &bids);
            let sol = solve(&scn, &bids, &short(5.0, false)).expect("solvable");
            assert!(
                (sol.incumbent - exact).abs() <= 1e-6 * exact.max(1.0),
                "scenario {s}: milp {} vs brute force {exact}",
                sol.incumbent
            );
            let bound = sol.dual_bound.expect("tiny models are solved");
            assert!(bound >= exact - 1e-6, "bound {bound} below optimum {exact}");
        }
    }

    #[test]
    fn hand_made_case_and_nothing_fits() {
        // testing::hand_made: the best allocation is {t0} = 0.5
        let mut scn = hand_made();
        let (a, info) = MilpPolicy {
            options: short(5.0, true),
        }
        .allocate(&scn)
        .expect("solvable");
        assert_eq!(a.per_robot, vec![vec![0]]);
        assert!((info.incumbent.expect("has one") - 0.5).abs() < 1e-6);
        // capacity below every bid: no column, empty optimum
        scn.robots[0].capacity = 0.1;
        let sol = solve(&scn, &scn.bid_matrix(), &short(5.0, true)).expect("trivial");
        assert_eq!((sol.columns, sol.incumbent), (0, 0.0));
    }

    #[test]
    fn small_preset_feasible_and_never_below_greedy_or_auction() {
        let p = ScenarioParams::preset(Preset::Small);
        let greedy = CorePolicy::new("greedy", Greedy);
        for s in 0..3 {
            let scn = generate(&p, Domain::Eval, 3, s);
            let bids = scn.bid_matrix();
            let score = |a: &Allocation| evaluate(&scn, &bids, a).expect("feasible");
            let g = score(&greedy.allocate(&scn).expect("ok").0);
            let au = score(&AuctionPolicy.allocate(&scn).expect("ok").0);
            // With the default warm start the auction is HiGHS's first incumbent, so the MILP
            // can only improve on it, whatever the machine's load. Without it the incumbent
            // after 1 s depends on the load (HiGHS alone can end below the auction: seen on
            // scenario 2 of this seed, 7.871 vs 7.921), so only feasibility and the bound
            // are checked there.
            for warm_start in [true, false] {
                let out = MilpPolicy {
                    options: short(1.0, warm_start),
                }
                .allocate(&scn);
                let (a, info) = match out {
                    Err(PolicyError::NoSolution(_)) if !warm_start => continue,
                    other => other.expect("a warm-started MILP always has an incumbent"),
                };
                let m = score(&a);
                assert_eq!(m.conflicts, 0);
                if warm_start {
                    assert!(m.objective >= g.objective, "milp {m:?} < greedy {g:?}");
                    assert!(m.objective >= au.objective, "milp {m:?} < auction {au:?}");
                }
                assert!(m.objective <= m.sum_capacity + 1e-9);
                let inc = info.incumbent.expect("reported");
                assert!((inc - m.objective).abs() < 1e-9);
                let bound = info.bound.expect("HiGHS has a bound");
                assert!(bound + 1e-6 >= m.objective && bound <= m.sum_capacity + 1e-6);
            }
        }
    }
}
