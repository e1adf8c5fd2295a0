//! The robot's decision: bids → competing-bid estimates → greedy knapsack (SPEC.md §4).
//!
//! [`decide`] is the one entry point. It uses only what a robot has: the task list and the
//! world (shared knowledge), its own position and capacity, and a [`CompetitionModel`]
//! evaluated locally. Nothing is exchanged between robots.
//!
//! Memory: [`Scratch`] holds two f32 and one u16 per task (10 bytes × T); the result is a
//! fixed-capacity list of task indices. Both are sized by the const `T`, the largest task
//! count this core is built for.

use crate::bids::robot_bid;
use crate::density::Amf;
use crate::error::{Error, Result};
use crate::grid::Density;
use crate::knapsack::greedy_fill;
use crate::problem::{Robot, Scenario};
use crate::quantile::QuantileRule;

/// The chosen task indices of one robot, in the order the knapsack took them.
pub type Choice<const T: usize> = heapless::Vec<u16, T>;

/// How strongly the rest of the swarm competes for each task, seen from one robot.
pub trait CompetitionModel {
    /// Set-level work that depends on the task list only (for the learned model: the passes
    /// over the task set). Called once per decision round, before any [`competing_bid`].
    ///
    /// [`competing_bid`]: CompetitionModel::competing_bid
    ///
    /// # Errors
    /// Whatever the model cannot handle in this scenario (for instance more tasks than it
    /// was built for).
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()>;

    /// The competing-bid estimate ĥ_kj ≥ 0 in bid units for task `j`, given this robot and
    /// its bid `bid` on the task. Infallible after [`CompetitionModel::prepare`].
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32;
}

/// Baseline `greedy` (SPEC.md §4): ĥ = 0, every robot fills its own knapsack.
#[derive(Debug, Clone, Copy, Default)]
pub struct Greedy;

impl CompetitionModel for Greedy {
    fn prepare(&mut self, _scn: &Scenario<'_>) -> Result<()> {
        Ok(())
    }
    fn competing_bid(&self, _scn: &Scenario<'_>, _j: usize, _robot: &Robot, _bid: f32) -> f32 {
        0.0
    }
}

/// A source of per-task densities of one competitor's normalised bid (SPEC.md §3).
pub trait DensitySource {
    /// Set-level work, as [`CompetitionModel::prepare`].
    ///
    /// # Errors
    /// As [`CompetitionModel::prepare`].
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()>;
    /// Writes the density of task `j` (B bin masses summing to 1) into `out`.
    fn density(&self, scn: &Scenario<'_>, j: usize, out: &mut Density);
}

/// Turns a density source into a competition model through a quantile rule
/// (ĥ'_j = Q_j(q_h) − Δb', clamped at 0, converted to bid units).
#[derive(Debug, Clone, Copy)]
pub struct DensityCompetition<D> {
    /// Where the densities come from.
    pub source: D,
    /// How ĥ is read off a density.
    pub rule: QuantileRule,
}

impl DensityCompetition<Amf> {
    /// The paper's analytic mean-field baseline `amf` with the paper's rule
    /// (q_h = 0.70, Δb' = 1.6).
    pub const fn amf_paper() -> Self {
        Self {
            source: Amf,
            rule: QuantileRule::PAPER,
        }
    }
}

impl<D: DensitySource> CompetitionModel for DensityCompetition<D> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        self.source.prepare(scn)
    }
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, _robot: &Robot, _bid: f32) -> f32 {
        let mut d: Density = [0.0; crate::grid::BINS];
        self.source.density(scn, j, &mut d);
        self.rule.competing_bid(scn, &d)
    }
}

/// Per-decision scratch for up to `T` tasks: knapsack values, weights and order.
#[derive(Debug, Clone)]
pub struct Scratch<const T: usize> {
    values: [f32; T],
    weights: [f32; T],
    order: [u16; T],
}

impl<const T: usize> Scratch<T> {
    /// Zeroed scratch. `T` must be at least 1 and fit `u16` indices.
    ///
    /// ```compile_fail
    /// let s = formica_core::Scratch::<0>::new();
    /// ```
    pub const fn new() -> Self {
        const { assert!(T > 0 && T <= u16::MAX as usize, "T must be in 1..=65535") };
        Self {
            values: [0.0; T],
            weights: [0.0; T],
            order: [0; T],
        }
    }

    /// The knapsack values v_j = (b_kj − ĥ_kj)⁺ of the last decision.
    pub fn values(&self) -> &[f32; T] {
        &self.values
    }

    /// The bids b_kj (knapsack weights) of the last decision.
    pub fn bids(&self) -> &[f32; T] {
        &self.weights
    }
}

impl<const T: usize> Default for Scratch<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// Decides which tasks this robot takes: prepares the model on the task set, then
/// [`decide_prepared`].
///
/// # Errors
/// [`Error::TooManyTasks`] if the scenario has more than `T` tasks, the errors of
/// [`Robot::check`], and whatever [`CompetitionModel::prepare`] refuses.
///
/// # Examples
/// ```
/// use formica_core::{decide, Choice, Greedy, Robot, Scenario, Scratch, Task, World};
/// let tasks = [Task { x: 10.0, y: 0.0, reward: 6.0 }, Task { x: 30.0, y: 0.0, reward: 6.0 }];
/// let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
/// let scn = Scenario::new(&tasks, world)?;
/// let me = Robot { x: 0.0, y: 0.0, capacity: 0.5 };
/// let (mut scratch, mut out) = (Scratch::<8>::new(), Choice::<8>::new());
/// decide(&scn, &me, &mut Greedy, &mut scratch, &mut out)?;
/// // bids 6/10.5 = 0.571 (too heavy for C = 0.5) and 6/30.5 = 0.197: only task 1 fits.
/// assert_eq!(out.as_slice(), &[1]);
/// # Ok::<(), formica_core::Error>(())
/// ```
pub fn decide<M: CompetitionModel, const T: usize>(
    scn: &Scenario<'_>,
    robot: &Robot,
    model: &mut M,
    scratch: &mut Scratch<T>,
    out: &mut Choice<T>,
) -> Result<()> {
    check_fits::<T>(scn)?;
    robot.check(scn.world())?;
    model.prepare(scn)?;
    decide_prepared(scn, robot, model, scratch, out)
}

fn check_fits<const T: usize>(scn: &Scenario<'_>) -> Result<()> {
    if scn.len() > T {
        Err(Error::TooManyTasks {
            tasks: scn.len(),
            capacity: T,
        })
    } else {
        Ok(())
    }
}

/// [`decide`] for a model already prepared on this scenario: the host evaluates a swarm
/// with one prepared model, since every robot would compute the same set-level pass.
///
/// # Errors
/// [`Error::TooManyTasks`] and the errors of [`Robot::check`].
pub fn decide_prepared<M: CompetitionModel, const T: usize>(
    scn: &Scenario<'_>,
    robot: &Robot,
    model: &M,
    scratch: &mut Scratch<T>,
    out: &mut Choice<T>,
) -> Result<()> {
    check_fits::<T>(scn)?;
    robot.check(scn.world())?;
    let n = scn.len();
    for (j, ((task, v), w)) in scn
        .tasks()
        .iter()
        .zip(scratch.values.iter_mut())
        .zip(scratch.weights.iter_mut())
        .enumerate()
    {
        let b = robot_bid(scn, robot, task);
        let h = model.competing_bid(scn, j, robot, b);
        *w = b;
        *v = if b > h { b - h } else { 0.0 };
    }
    let (values, weights, order) = (&scratch.values, &scratch.weights, &mut scratch.order);
    let (values, weights) = (
        values.get(..n).unwrap_or_default(),
        weights.get(..n).unwrap_or_default(),
    );
    greedy_fill(values, weights, robot.capacity, order, out);
    Ok(())
}
