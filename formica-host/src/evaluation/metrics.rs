//! Per-scenario metrics of an allocation (SPEC.md §6).
//!
//! - Global objective `Σ_j max_i b_ij x_ij`: a task taken by several robots counts once, at
//!   its highest bid.
//! - Coverage: the share of tasks taken by at least one robot.
//! - Conflicts: tasks taken by two or more robots; the capacity wasted on them is the sum of
//!   every bid on a duplicated task except its highest one (the capacity those robots spent
//!   for nothing). FINDINGS.md reports the same quantity as a share of `Σ_i C_i`.
//! - Capacity filled: `Σ_ij b_ij x_ij / Σ_i C_i`.
//!
//! Every robot's load `Σ_j b_ij x_ij` is checked against its capacity; a violation is an
//! error ([`MetricsError::OverCapacity`]), never a silently reported number. The check allows
//! a relative slack of [`CAPACITY_REL_TOL`]: the core's knapsack accumulates its load in f32
//! (a few ulps of 0.5, about 1e-7 each, over a dozen tasks), HiGHS accepts rows within its
//! feasibility tolerance (1e-6 absolute), and both are far below anything that matters here.
//!
//! Bids are the f32 matrix of [`ScenarioData::bid_matrix`] (the core's bid function); every
//! sum is taken in f64. Cost: O(N·T) for the task owner table plus O(Σ_i |x_i|).

use crate::policy::Allocation;
use crate::scenario::ScenarioData;

/// Relative slack on the capacity check (see the module header).
pub const CAPACITY_REL_TOL: f64 = 1e-5;

/// What an allocation achieves on one scenario.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScenarioMetrics {
    /// Global objective `Σ_j max_i b_ij x_ij`.
    pub objective: f64,
    /// Share of tasks taken by at least one robot, in [0, 1].
    pub coverage: f64,
    /// Tasks taken by at least one robot.
    pub covered: usize,
    /// Tasks taken by two or more robots.
    pub conflicts: usize,
    /// Σ over duplicated tasks of every bid but the highest (bid units).
    pub wasted_capacity: f64,
    /// `Σ_ij b_ij x_ij`, the capacity spent (bid units).
    pub load: f64,
    /// `Σ_i C_i`, the trivial upper bound on the objective (and the LP relaxation here).
    pub sum_capacity: f64,
}

impl ScenarioMetrics {
    /// Share of the total capacity spent, `load / Σ C_i`.
    pub fn capacity_filled(&self) -> f64 {
        ratio(self.load, self.sum_capacity)
    }
    /// Share of the total capacity wasted on duplicates, `wasted / Σ C_i`.
    pub fn wasted_share(&self) -> f64 {
        ratio(self.wasted_capacity, self.sum_capacity)
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        0.0
    }
}

/// Why an allocation cannot be scored.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MetricsError {
    /// The allocation lists a different number of robots than the scenario has.
    #[error("allocation has {got} robots, the scenario has {expected}")]
    RobotCount {
        /// Robots in the allocation.
        got: usize,
        /// Robots in the scenario.
        expected: usize,
    },
    /// The bid matrix does not have N·T entries.
    #[error("bid matrix has {got} entries, expected {expected}")]
    BidShape {
        /// Entries given.
        got: usize,
        /// N·T.
        expected: usize,
    },
    /// A robot takes a task index the scenario does not have.
    #[error("robot {robot} takes task {task}, but the scenario has {tasks} tasks")]
    TaskOutOfRange {
        /// The robot.
        robot: usize,
        /// The task index.
        task: usize,
        /// Task count.
        tasks: usize,
    },
    /// A robot lists the same task twice.
    #[error("robot {robot} lists task {task} twice")]
    RepeatedTask {
        /// The robot.
        robot: usize,
        /// The task.
        task: usize,
    },
    /// A robot's load exceeds its capacity (beyond [`CAPACITY_REL_TOL`]).
    #[error("robot {robot} carries load {load} above its capacity {capacity}")]
    OverCapacity {
        /// The robot.
        robot: usize,
        /// Its load `Σ_j b_ij x_ij`.
        load: f64,
        /// Its capacity.
        capacity: f64,
    },
}

/// Whether `load` is within `capacity` up to [`CAPACITY_REL_TOL`].
pub fn within_capacity(load: f64, capacity: f64) -> bool {
    load <= capacity + CAPACITY_REL_TOL * capacity.abs()
}

/// Scores `alloc` on `scn`, with `bids` the row-major N×T bid matrix of the scenario.
///
/// # Errors
/// [`MetricsError`] when the allocation does not fit the scenario or breaks a capacity.
///
/// # Examples
/// ```
/// use formica_host::metrics::evaluate;
/// use formica_host::policy::Allocation;
/// use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
/// let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 1, 0);
/// let bids = scn.bid_matrix();
/// let nothing = Allocation { per_robot: vec![vec![]; scn.robots.len()] };
/// let m = evaluate(&scn, &bids, &nothing)?;
/// assert_eq!((m.objective, m.coverage, m.conflicts), (0.0, 0.0, 0));
/// # Ok::<(), formica_host::metrics::MetricsError>(())
/// ```
pub fn evaluate(
    scn: &ScenarioData,
    bids: &[f32],
    alloc: &Allocation,
) -> Result<ScenarioMetrics, MetricsError> {
    let (n, t) = (scn.robots.len(), scn.tasks.len());
    if alloc.per_robot.len() != n {
        return Err(MetricsError::RobotCount {
            got: alloc.per_robot.len(),
            expected: n,
        });
    }
    if bids.len() != n * t {
        return Err(MetricsError::BidShape {
            got: bids.len(),
            expected: n * t,
        });
    }
    // Per task: how many robots took it, the highest bid and the sum of bids on it.
    let mut takers = vec![0u32; t];
    let mut best = vec![0.0f64; t];
    let mut total = vec![0.0f64; t];
    let mut seen = vec![u32::MAX; t];
    let mut load_all = 0.0;
    for (i, (tasks, robot)) in alloc.per_robot.iter().zip(&scn.robots).enumerate() {
        let row = &bids[i * t..(i + 1) * t];
        let mut load = 0.0f64;
        for &j in tasks {
            let j = usize::from(j);
            if j >= t {
                return Err(MetricsError::TaskOutOfRange {
                    robot: i,
                    task: j,
                    tasks: t,
                });
            }
            if seen[j] == i as u32 {
                return Err(MetricsError::RepeatedTask { robot: i, task: j });
            }
            seen[j] = i as u32;
            let b = f64::from(row[j]);
            load += b;
            takers[j] += 1;
            total[j] += b;
            if b > best[j] {
                best[j] = b;
            }
        }
        let capacity = f64::from(robot.capacity);
        if !within_capacity(load, capacity) {
            return Err(MetricsError::OverCapacity {
                robot: i,
                load,
                capacity,
            });
        }
        load_all += load;
    }
    let mut m = ScenarioMetrics {
        objective: 0.0,
        coverage: 0.0,
        covered: 0,
        conflicts: 0,
        wasted_capacity: 0.0,
        load: load_all,
        sum_capacity: scn.robots.iter().map(|r| f64::from(r.capacity)).sum(),
    };
    for j in 0..t {
        if takers[j] >= 1 {
            m.covered += 1;
            m.objective += best[j];
        }
        if takers[j] >= 2 {
            m.conflicts += 1;
            m.wasted_capacity += total[j] - best[j];
        }
    }
    m.coverage = if t > 0 {
        m.covered as f64 / t as f64
    } else {
        0.0
    };
    Ok(m)
}

/// How two allocations of one scenario with `tasks` tasks differ, robot by robot (`a[i]`
/// against `b[i]`): the (robot, task) pairs taken in one and not the other, and the robots
/// with at least one such pair. Task indices ≥ `tasks` are ignored.
pub fn disagreements(a: &[Vec<u16>], b: &[Vec<u16>], tasks: usize) -> (usize, usize) {
    let (mut pairs, mut robots) = (0, 0);
    let mut mark = vec![0u8; tasks];
    for (x, y) in a.iter().zip(b) {
        mark.iter_mut().for_each(|m| *m = 0);
        for (list, bit) in [(x, 1u8), (y, 2u8)] {
            for &j in list {
                if let Some(m) = mark.get_mut(usize::from(j)) {
                    *m |= bit;
                }
            }
        }
        let d = mark.iter().filter(|&&m| m == 1 || m == 2).count();
        pairs += d;
        robots += usize::from(d > 0);
    }
    (pairs, robots)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disagreements_count_pairs_and_robots() {
        let a = vec![vec![0, 2], vec![1], vec![]];
        let b = vec![vec![2, 0], vec![3], vec![9]];
        // robot 0 alike (order does not matter), robot 1 differs on tasks 1 and 3, robot 2's
        // task 9 is beyond the 4 tasks and ignored
        assert_eq!(disagreements(&a, &b, 4), (2, 1));
        assert_eq!(disagreements(&a, &a, 4), (0, 0));
    }

    /// Two robots at x = 0 and x = 10 on a line, three tasks of reward 1 at x = 0.5, 4.5, 9.5
    /// (ε = 0.5). Bids: robot 0 → 1/1 = 1, 1/5 = 0.2, 1/10 = 0.1; robot 1 → 1/10 = 0.1,
    /// 1/6 ≈ 0.166667, 1/1 = 1. Capacities 1.5.
    fn line() -> ScenarioData {
        crate::scenario::on_a_line(10.0, &[0.5, 4.5, 9.5], &[(0.0, 1.5), (10.0, 1.5)])
    }

    #[test]
    fn duplicate_counts_once_at_the_highest_bid() {
        let scn = line();
        let bids = scn.bid_matrix();
        // robot 0 takes tasks 0 and 1; robot 1 takes 1 and 2: task 1 is duplicated.
        let alloc = Allocation {
            per_robot: vec![vec![0, 1], vec![1, 2]],
        };
        let m = evaluate(&scn, &bids, &alloc).expect("valid allocation");
        // objective = 1 + max(0.2, 0.166667) + 1 = 2.2
        assert!((m.objective - 2.2).abs() < 1e-6, "{}", m.objective);
        assert_eq!(m.covered, 3);
        assert!((m.coverage - 1.0).abs() < 1e-12);
        assert_eq!(m.conflicts, 1);
        // wasted = the non-max bid on task 1 = 1/6
        assert!((m.wasted_capacity - 1.0 / 6.0).abs() < 1e-6);
        // load = (1 + 0.2) + (1/6 + 1)
        assert!((m.load - (2.2 + 1.0 / 6.0)).abs() < 1e-6);
        assert!((m.sum_capacity - 3.0).abs() < 1e-12);
        assert!((m.wasted_share() - 1.0 / 18.0).abs() < 1e-6);
    }

    #[test]
    fn violations_are_errors() {
        let mut scn = line();
        let bids = scn.bid_matrix();
        let over = Allocation {
            per_robot: vec![vec![0, 1], vec![]],
        };
        scn.robots[0].capacity = 1.1; // load 1.2
        assert!(matches!(
            evaluate(&scn, &bids, &over),
            Err(MetricsError::OverCapacity { robot: 0, .. })
        ));
        let bad = Allocation {
            per_robot: vec![vec![3], vec![]],
        };
        assert!(matches!(
            evaluate(&scn, &bids, &bad),
            Err(MetricsError::TaskOutOfRange { task: 3, .. })
        ));
        let twice = Allocation {
            per_robot: vec![vec![2, 2], vec![]],
        };
        assert!(matches!(
            evaluate(&scn, &bids, &twice),
            Err(MetricsError::RepeatedTask { task: 2, .. })
        ));
        let short = Allocation {
            per_robot: vec![vec![]],
        };
        assert!(matches!(
            evaluate(&scn, &bids, &short),
            Err(MetricsError::RobotCount { got: 1, .. })
        ));
    }
}
