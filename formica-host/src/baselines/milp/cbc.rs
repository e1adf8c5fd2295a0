//! Baselines `milp-cbc` and `milp-cbc-cpu`: the MILP of [`crate::milp`] solved with COIN-OR
//! CBC, the paper's solver
//! (paper §4, "we solve a Mixed-Integer Linear Program using CBC"; SPEC.md §6, §7), behind the
//! `cbc` feature. It links the system's libCbc through the `coin_cbc` crate (Debian:
//! `coinor-libcbc-dev`, 2.10.8 here).
//!
//! Same model as `milp` ([`build_model`]: pairs with b_ij > C_i dropped), same validation
//! ([`validate`]). CBC runs as its command-line program would (the C interface hands the
//! parameters to `CbcMain1`, as PuLP's CBC does): `-sec` = `--milp-time-limit`, `-threads 0`
//! (CBC's serial mode: no worker threads), `-ratioGap` only when `--milp-gap` is given,
//! logging off. The limit's clock ([`CbcClock`]): `milp-cbc` counts elapsed (wall-clock)
//! time (`-timeMode elapsed`, like HiGHS's `time_limit` and PuLP's default), so on a loaded
//! machine CBC gets less CPU than the limit; `milp-cbc-cpu` counts CPU time (`-timeMode cpu`,
//! CBC's own default), which makes the run independent of other processes' load. CBC's CPU
//! clock is the whole process's user time (`getrusage(RUSAGE_SELF)`), so it is exact only
//! while no other thread of this process computes: fine beside cheap methods (the other
//! rayon workers wait on the lock below), not beside `milp` or `amf` at `--jobs` > 1. No warm start, whatever `--no-milp-warm-start`
//! says: the paper's run started from nothing, and that is what this method reproduces.
//! CBC's default random seed is kept (`--milp-seed` is HiGHS's).
//!
//! Debian's libCbc is not thread-safe, so solves are serialised: one process-wide lock is held
//! from model construction to the end of the solve (the crate's own lock covers only its C
//! calls). Scenarios running in parallel under rayon wait their turn; the waiting is not part
//! of the time limit (CBC starts its clock inside the solve) nor of the reported seconds.
//!
//! Reported ([`RunInfo`]): the incumbent recomputed from the validated columns, CBC's best
//! possible value as the bound (it stays at the LP relaxation Σ C_i here, as HiGHS's does),
//! the gap, the wall time from model construction to the validated solution (the harness
//! replaces it with its own timing of the call, which includes any wait for the lock), and a
//! status with CBC's primary/secondary status, the column count, that solve time and the CPU
//! time the solving thread got (from `/proc/thread-self/schedstat`, when readable): on a
//! loaded machine that is less than the limit, and the incumbent depends on it. No incumbent within the limit (CBC's
//! objective still at its ±DBL_MAX sentinel) is [`PolicyError::NoSolution`], so the
//! harness reports the scenario as unsolved (`null`), never as 0.

use super::{build_model, validate};
use crate::methods::MilpOptions;
use crate::policy::{Allocation, Policy, PolicyError, RunInfo};
use crate::scenario::ScenarioData;
use coin_cbc::raw::{SecondaryStatus, Status};
use coin_cbc::{Model, Sense};
use std::sync::Mutex;
use std::time::Instant;

/// CBC's objective while it has no incumbent is ±DBL_MAX (`CbcModel::bestObjective_`
/// starts there); anything this large means "no solution".
const NO_SOLUTION_SENTINEL: f64 = 1e40;

/// Serialises every use of libCbc in this process (see the module header).
static CBC_LOCK: Mutex<()> = Mutex::new(());

/// What one CBC solve produced.
#[derive(Debug, Clone)]
pub struct CbcSolution {
    /// The validated allocation of the incumbent.
    pub allocation: Allocation,
    /// Σ b_ij x_ij of that allocation (f64, from the f32 bids).
    pub incumbent: f64,
    /// CBC's objective value for its incumbent.
    pub cbc_objective: f64,
    /// CBC's best possible value (upper bound), if finite.
    pub bound: Option<f64>,
    /// CBC's primary status.
    pub status: Status,
    /// CBC's secondary status (why it stopped).
    pub secondary: SecondaryStatus,
    /// Optimality proved.
    pub proven_optimal: bool,
    /// Binary columns in the model.
    pub columns: usize,
    /// Wall time of the solve (model construction to validated solution), seconds.
    pub seconds: f64,
    /// CPU time the solving thread got in that time, seconds (Linux only).
    pub cpu_seconds: Option<f64>,
}

impl CbcSolution {
    /// (bound − incumbent) / incumbent, if both exist and the incumbent is positive.
    pub fn gap(&self) -> Option<f64> {
        let b = self.bound?;
        (self.incumbent > 0.0).then(|| (b - self.incumbent).max(0.0) / self.incumbent)
    }
}

/// CPU time of the calling thread in seconds, from `/proc/thread-self/schedstat` (its first
/// field is the nanoseconds spent on a CPU); `None` where that file does not exist.
fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

/// Which clock CBC's time limit counts (CBC's `-timeMode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CbcClock {
    /// Wall-clock time (`elapsed`): method `milp-cbc`.
    Elapsed,
    /// The process's CPU time (`cpu`): method `milp-cbc-cpu`.
    Cpu,
}

/// Solves the multiple-knapsack MILP of `scn` with row-major bids `bids` with CBC, within
/// `opts.time_limit` seconds on `clock` (see the module header for the settings).
///
/// # Errors
/// [`PolicyError::NoSolution`] when CBC has no incumbent at its limit,
/// [`PolicyError::Solver`] when CBC abandons the run, claims infeasibility, or returns a
/// solution that does not validate, and the core's validation errors for a bad scenario.
pub fn solve(
    scn: &ScenarioData,
    bids: &[f32],
    opts: &MilpOptions,
    clock: CbcClock,
) -> Result<CbcSolution, PolicyError> {
    let km = build_model(scn, bids)?;
    let (n, t) = (km.robots, km.tasks);
    // A poisoned lock only means another solve panicked; libCbc holds no state between
    // models, so carrying on is sound.
    let _guard = CBC_LOCK.lock().unwrap_or_else(|p| p.into_inner());
    let start = Instant::now();
    let cpu0 = thread_cpu_seconds();
    if km.columns.is_empty() {
        // Nothing fits anywhere: the optimum is the empty allocation, proved.
        return Ok(CbcSolution {
            allocation: Allocation {
                per_robot: vec![Vec::new(); n],
            },
            incumbent: 0.0,
            cbc_objective: 0.0,
            bound: Some(0.0),
            status: Status::Finished,
            secondary: SecondaryStatus::HasSolution,
            proven_optimal: true,
            columns: 0,
            seconds: start.elapsed().as_secs_f64(),
            cpu_seconds: None,
        });
    }

    let mut m = Model::default();
    let cap_rows: Vec<_> = km
        .capacities
        .iter()
        .map(|&c| {
            let r = m.add_row();
            m.set_row_upper(r, f64::from(c));
            r
        })
        .collect();
    let task_rows: Vec<_> = (0..t)
        .map(|_| {
            let r = m.add_row();
            m.set_row_upper(r, 1.0);
            r
        })
        .collect();
    let cols: Vec<_> = km
        .columns
        .iter()
        .map(|&(i, j)| {
            let (i, j) = (i as usize, j as usize);
            let b = f64::from(bids[i * t + j]);
            let c = m.add_binary();
            m.set_obj_coeff(c, b);
            m.set_weight(cap_rows[i], c, b);
            m.set_weight(task_rows[j], c, 1.0);
            c
        })
        .collect();
    m.set_obj_sense(Sense::Maximize);
    m.set_log_level(0);
    m.set_parameter("log", "0");
    m.set_parameter("sec", &format!("{}", opts.time_limit));
    m.set_parameter(
        "timeMode",
        match clock {
            CbcClock::Elapsed => "elapsed",
            CbcClock::Cpu => "cpu",
        },
    );
    m.set_parameter("threads", "0");
    if let Some(g) = opts.rel_gap {
        m.set_parameter("ratioGap", &format!("{g}"));
    }

    let sol = m.solve();
    let raw = sol.raw();
    let (status, secondary) = (raw.status(), raw.secondary_status());
    let proven_optimal = raw.is_proven_optimal();
    let cbc_objective = raw.obj_value();
    let bound = Some(raw.best_possible_value()).filter(|b| b.is_finite() && b.abs() < 1e30);
    if raw.is_abandoned() || raw.is_proven_infeasible() {
        return Err(PolicyError::Solver(format!(
            "CBC: status {status:?} / {secondary:?}, abandoned {}, infeasible {} (the empty \
             allocation is always feasible)",
            raw.is_abandoned(),
            raw.is_proven_infeasible()
        )));
    }
    if !cbc_objective.is_finite() || cbc_objective.abs() >= NO_SOLUTION_SENTINEL {
        return Err(PolicyError::NoSolution(format!(
            "CBC status {status:?} / {secondary:?}, no incumbent, bound {bound:?}, {} columns",
            cols.len()
        )));
    }
    let values: Vec<f64> = cols.iter().map(|&c| sol.col(c)).collect();
    let (allocation, incumbent) = validate(&km, bids, &values, "CBC")?;
    let seconds = start.elapsed().as_secs_f64();
    let cpu_seconds = match (cpu0, thread_cpu_seconds()) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    Ok(CbcSolution {
        allocation,
        incumbent,
        cbc_objective,
        bound,
        status,
        secondary,
        proven_optimal,
        columns: cols.len(),
        seconds,
        cpu_seconds,
    })
}

/// The `milp-cbc` (or, on the CPU clock, `milp-cbc-cpu`) method as a [`Policy`]
/// (centralised: it sees every bid).
#[derive(Debug, Clone, Copy)]
pub struct CbcPolicy {
    /// Solver settings (`time_limit` and `rel_gap` are used; see the module header).
    pub options: MilpOptions,
    /// The time limit's clock.
    pub clock: CbcClock,
}

impl Policy for CbcPolicy {
    fn name(&self) -> &str {
        match self.clock {
            CbcClock::Elapsed => "milp-cbc",
            CbcClock::Cpu => "milp-cbc-cpu",
        }
    }
    fn communication_free(&self) -> bool {
        false
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let bids = scn.bid_matrix();
        let sol = solve(scn, &bids, &self.options, self.clock)?;
        // The harness times the whole call (including any wait for the CBC lock), so the
        // solve's own wall and CPU time go into the status.
        let cpu = sol
            .cpu_seconds
            .map_or(String::new(), |c| format!(", cpu {c:.3} s"));
        let info = RunInfo {
            bound: sol.bound,
            gap: sol.gap(),
            seconds: sol.seconds,
            messages: None,
            incumbent: Some(sol.incumbent),
            status: Some(format!(
                "CBC {:?} / {:?}{}, {} columns, solve {:.3} s{cpu}",
                sol.status,
                sol.secondary,
                if sol.proven_optimal { ", optimal" } else { "" },
                sol.columns,
                sol.seconds
            )),
            ..RunInfo::default()
        };
        Ok((sol.allocation, info))
    }
}

#[cfg(test)]
mod tests {
    use super::super::testing::{brute_force, hand_made, tiny};
    use super::*;
    use crate::metrics::evaluate;
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};

    fn opts(time_limit: f64) -> MilpOptions {
        MilpOptions {
            time_limit,
            warm_start: false,
            ..MilpOptions::default()
        }
    }

    #[test]
    fn tiny_instances_match_brute_force_and_highs() {
        for s in 0..4 {
            let scn = tiny(s);
            let bids = scn.bid_matrix();
            let exact = brute_force(&scn, &bids);
            let sol = solve(&scn, &bids, &opts(5.0), CbcClock::Elapsed).expect("solvable");
            assert!(
                (sol.incumbent - exact).abs() <= 1e-6 * exact.max(1.0),
                "scenario {s}: cbc {} vs brute force {exact}",
                sol.incumbent
            );
            assert!(sol.proven_optimal, "scenario {s}: {sol:?}");
            assert!((sol.cbc_objective - sol.incumbent).abs() < 1e-6);
            let bound = sol.bound.expect("tiny models are solved");
            assert!(bound >= exact - 1e-6, "bound {bound} below optimum {exact}");
            let m = evaluate(&scn, &bids, &sol.allocation).expect("feasible");
            assert!((m.objective - sol.incumbent).abs() < 1e-9);
            #[cfg(feature = "milp")]
            {
                let h = crate::milp::solve(&scn, &bids, &opts(5.0)).expect("solvable");
                assert!(
                    (h.incumbent - sol.incumbent).abs() <= 1e-6 * exact.max(1.0),
                    "scenario {s}: cbc {} vs HiGHS {}",
                    sol.incumbent,
                    h.incumbent
                );
            }
        }
    }

    #[test]
    fn hand_made_case_and_nothing_fits() {
        // testing::hand_made: one robot of capacity 0.5, bids 0.5, 1/3, 0.25; best {t0} = 0.5
        let mut scn = hand_made();
        let (a, info) = CbcPolicy {
            options: opts(5.0),
            clock: CbcClock::Cpu,
        }
        .allocate(&scn)
        .expect("solvable");
        assert_eq!(a.per_robot, vec![vec![0]]);
        assert!((info.incumbent.expect("has one") - 0.5).abs() < 1e-6);
        assert!(info.status.expect("reported").starts_with("CBC "));
        scn.robots[0].capacity = 0.1;
        let sol = solve(&scn, &scn.bid_matrix(), &opts(5.0), CbcClock::Elapsed).expect("trivial");
        assert_eq!((sol.columns, sol.incumbent), (0, 0.0));
        // a bad scenario is a typed error, not a panic
        scn.robots[0].capacity = f32::NAN;
        assert!(matches!(
            solve(&scn, &scn.bid_matrix(), &opts(5.0), CbcClock::Elapsed),
            Err(PolicyError::Core(_))
        ));
    }

    #[test]
    fn small_preset_time_limited_run_is_feasible_and_bounded() {
        // One small-preset scenario at 0.2 s: an incumbent that validates, at least 0, at
        // most Σ C_i, under CBC's bound. Its value depends on the load: not asserted.
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 3, 0);
        let bids = scn.bid_matrix();
        let policy = CbcPolicy {
            options: opts(0.2),
            clock: CbcClock::Elapsed,
        };
        let (a, info) = match policy.allocate(&scn) {
            Err(PolicyError::NoSolution(_)) => return, // possible on a very loaded machine
            other => other.expect("CBC runs"),
        };
        let m = evaluate(&scn, &bids, &a).expect("feasible");
        assert_eq!(m.conflicts, 0);
        let inc = info.incumbent.expect("reported");
        assert!((inc - m.objective).abs() < 1e-9 && inc >= 0.0);
        assert!(m.objective <= m.sum_capacity + 1e-9);
        if let Some(b) = info.bound {
            assert!(
                b + 1e-6 >= m.objective && b <= m.sum_capacity + 1e-6,
                "bound {b}"
            );
        }
    }
}
