//! Bids and their normalisation (SPEC.md §2).
//!
//! Method: `b_kj = R_j / (‖p_k − p_j‖ + ε)`; normalised `b' = b · ℓ / R̄`
//! ([`Scenario::to_normalised`]). f32 throughout, the distance by [`crate::float::hypot`]
//! (`libm::hypotf` bit for bit, its f64 sum of squares done in integers: no intermediate
//! overflow, the same bits on every platform, no software f64 on a Cortex-M4F).
//!
//! Complexity O(1) per bid. Error bound: hypot, the addition and the division each round once
//! (≤ 1.5 ulp relative in total); for validated inputs (finite positions, ε > 0, R > 0) the bid
//! is finite and positive unless R/ε overflows f32, which only extreme magnitudes do.

use crate::problem::{Robot, Scenario, Task};

/// The bid of a robot at `(x, y)` on `task` with regulariser `eps`.
///
/// # Examples
/// ```
/// use formica_core::{bids::bid, Task};
/// // distance 5 (3-4-5 triangle), R = 11, eps = 0.5: 11 / 5.5 = 2
/// let t = Task { x: 3.0, y: 4.0, reward: 11.0 };
/// assert_eq!(bid(0.0, 0.0, &t, 0.5), 2.0);
/// ```
#[inline]
pub fn bid(x: f32, y: f32, task: &Task, eps: f32) -> f32 {
    task.reward / (crate::float::hypot(x - task.x, y - task.y) + eps)
}

/// The bid of `robot` on `task` (one of the scenario's tasks), with the scenario's ε.
#[inline]
pub fn robot_bid(scn: &Scenario<'_>, robot: &Robot, task: &Task) -> f32 {
    bid(robot.x, robot.y, task, scn.world().eps)
}

/// The normalised bid `b' = b · ℓ / R̄` of `robot` on `task` (SPEC.md §2).
///
/// # Examples
/// ```
/// use formica_core::{bids::normalised_bid, Robot, Scenario, Task, World};
/// // ℓ = sqrt(400 / 4) = 10 and R̄ = 10, so b' = b = 10 / (5 + 0.5) = 1.818182
/// let tasks = [Task { x: 3.0, y: 4.0, reward: 10.0 }];
/// let world = World { width: 20.0, height: 20.0, robots: 4, eps: 0.5 };
/// let scn = Scenario::new(&tasks, world)?;
/// let me = Robot { x: 0.0, y: 0.0, capacity: 0.5 };
/// assert!((normalised_bid(&scn, &me, &tasks[0]) - 1.818_182).abs() < 1e-5);
/// # Ok::<(), formica_core::Error>(())
/// ```
#[inline]
pub fn normalised_bid(scn: &Scenario<'_>, robot: &Robot, task: &Task) -> f32 {
    robot_bid(scn, robot, task) * scn.to_normalised()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::World;

    #[test]
    fn bids_by_hand() {
        // distance 0: R/ε = 6 / 0.5 = 12
        let t = Task {
            x: 10.0,
            y: 10.0,
            reward: 6.0,
        };
        assert_eq!(bid(10.0, 10.0, &t, 0.5), 12.0);
        // 5-12-13 triangle: 26 / (13 + 0.5) = 1.925926
        let t = Task {
            x: 5.0,
            y: 12.0,
            reward: 26.0,
        };
        assert!((bid(0.0, 0.0, &t, 0.5) - 1.925_926).abs() < 1e-6);
        // symmetric in the two positions' difference
        assert_eq!(bid(10.0, 24.0, &t, 0.5), bid(0.0, 0.0, &t, 0.5));
        // 8-15-17, ε = 1: 24 / 18 = 1.333333
        let t = Task {
            x: 108.0,
            y: 15.0,
            reward: 24.0,
        };
        assert!((bid(100.0, 0.0, &t, 1.0) - 1.333_333).abs() < 1e-6);
    }

    #[test]
    fn normalisation_by_hand() {
        // small preset shape: 300 × 200, N = 16 → ℓ = sqrt(3750) = 61.237244;
        // rewards 6 and 24 → R̄ = 15; ℓ/R̄ = 4.082483.
        let tasks = [
            Task {
                x: 0.0,
                y: 0.0,
                reward: 6.0,
            },
            Task {
                x: 30.0,
                y: 40.0,
                reward: 24.0,
            },
        ];
        let world = World {
            width: 300.0,
            height: 200.0,
            robots: 16,
            eps: 0.5,
        };
        let scn = Scenario::new(&tasks, world).unwrap();
        assert!((scn.to_normalised() - 4.082_483).abs() < 1e-5);
        let me = Robot {
            x: 0.0,
            y: 0.0,
            capacity: 0.5,
        };
        // task 0: b = 6/0.5 = 12, b' = 48.98979
        assert_eq!(robot_bid(&scn, &me, &tasks[0]), 12.0);
        assert!((normalised_bid(&scn, &me, &tasks[0]) - 48.989_79).abs() < 1e-3);
        // task 1 at distance 50: b = 24/50.5 = 0.475248, b' = 1.94019
        assert!((robot_bid(&scn, &me, &tasks[1]) - 0.475_248).abs() < 1e-6);
        assert!((normalised_bid(&scn, &me, &tasks[1]) - 1.940_19).abs() < 1e-5);
    }
}
