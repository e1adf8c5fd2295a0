//! Bids and their normalisation (SPEC.md §2).
//!
//! `b_kj = R_j / (‖p_k − p_j‖ + ε)`; normalised `b' = b · ℓ / R̄`. f32 throughout, distance by
//! `libm::hypotf` so the value is the same on every platform.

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
    task.reward / (libm::hypotf(x - task.x, y - task.y) + eps)
}

/// The bid of `robot` on task `j` of a validated scenario.
#[inline]
pub fn robot_bid(scn: &Scenario<'_>, robot: &Robot, task: &Task) -> f32 {
    bid(robot.x, robot.y, task, scn.world().eps)
}
