//! The robot's decision: bids → competing-bid estimates → greedy knapsack (SPEC.md §4).
//!
//! [`decide`] is the one entry point. It uses only what a robot has: the task list and the
//! world (shared knowledge), its own position and capacity, and a [`CompetitionModel`]
//! evaluated locally. Nothing is exchanged between robots.
//!
//! Method (SPEC.md §4): for every task j the robot computes its bid `b_kj` ([`crate::bids`]),
//! asks the model for the competing-bid estimate `ĥ_kj`, and sets the knapsack value
//! `v_j = b_kj − ĥ_kj` if positive, else 0, weight `w_j = b_kj`; [`greedy_fill`] then picks
//! the tasks under the capacity `C_k`. A model's ĥ is read as `max(0, ĥ)` (SPEC.md §3 clamps
//! it at 0), and a NaN ĥ drops the task, so a misbehaving model cannot produce NaN values.
//!
//! Complexity: O(T) bids plus T model queries (for [`DensityCompetition`] with [`Amf`]:
//! 65 evaluations of G and two O(B) passes per task, so O(T·B)), then O(K log K) for the
//! knapsack. Memory: [`Scratch`] holds two f32 and one u16 per task (10 bytes × T); the result
//! is a fixed-capacity list of task indices. Both are sized by the const `T`, the largest task
//! count this core is built for; more tasks give [`Error::TooManyTasks`]. Error bound: the
//! decision is exact given the f32 bids and estimates (the knapsack's order and capacity test
//! are exact, see [`crate::knapsack`]).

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
    /// its bid `bid` on the task. Infallible after [`CompetitionModel::prepare`]. [`decide`]
    /// reads a negative value as 0 and a NaN as "drop the task".
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32;
}

/// Baseline `greedy` (SPEC.md §4): ĥ = 0, every robot fills its own knapsack.
#[derive(Debug, Clone, Copy, Default)]
pub struct Greedy;

/// A model borrowed mutably is the model (a rule that wraps a model it does not own).
impl<M: CompetitionModel + ?Sized> CompetitionModel for &mut M {
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        (**self).prepare(scn)
    }
    #[inline(always)]
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        (**self).competing_bid(scn, j, robot, bid)
    }
}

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

    /// `f` of the density of task `j`: [`DensitySource::density`] into a zeroed array on
    /// this frame, unless the source builds the array itself (the quantised model does, so
    /// the rules that read its densities do not clear and copy 256 bytes per task).
    #[inline(always)]
    fn with_density<R>(&self, scn: &Scenario<'_>, j: usize, f: impl FnOnce(&Density) -> R) -> R
    where
        Self: Sized,
    {
        let mut d = [0.0; crate::grid::BINS];
        self.density(scn, j, &mut d);
        f(&d)
    }

    /// The hard quantile `Q_j(q)` of task `j`'s density in normalised units: by default
    /// [`crate::quantile::quantile`] of [`DensitySource::with_density`]. A source whose
    /// densities are integer weights reads it off them with exact sums instead
    /// ([`crate::quantile::quantile_of_weights`]; the quantised model does, with no f32
    /// density formed).
    #[inline(always)]
    fn quantile_of(&self, scn: &Scenario<'_>, j: usize, q: f32) -> f32
    where
        Self: Sized,
    {
        self.with_density(scn, j, |d| crate::quantile::quantile(d, q))
    }

    /// The competing estimate ĥ'(x) of the marginal rules for normalised bid `x` and
    /// `robots` robots: by default [`crate::marginal::competing_accepted`] of
    /// [`DensitySource::with_density`]; a source of integer weights reads it with exact
    /// tail sums ([`crate::marginal::competing_accepted_weights`]; the quantised model does).
    #[inline(always)]
    fn competing_accepted_of(&self, scn: &Scenario<'_>, j: usize, x: f32, robots: u32) -> f32
    where
        Self: Sized,
    {
        self.with_density(scn, j, |d| {
            crate::marginal::competing_accepted(d, x, robots)
        })
    }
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
    /// Checks the rule ([`QuantileRule::check`], [`Error::InvalidParameter`]), then prepares
    /// the source.
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        self.rule.check()?;
        self.source.prepare(scn)
    }
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, _robot: &Robot, _bid: f32) -> f32 {
        let q = self.source.quantile_of(scn, j, self.rule.level);
        self.rule.competing_bid_at(scn, q)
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

/// Knapsack value `(b − max(0, h))⁺`; 0 for a NaN `h`.
#[inline]
fn value(b: f32, h: f32) -> f32 {
    if h.is_nan() {
        return 0.0;
    }
    let h = if h > 0.0 { h } else { 0.0 };
    if b > h {
        b - h
    } else {
        0.0
    }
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
/// with one prepared model, since every robot would compute the same set-level pass. After
/// the call, [`Scratch::bids`] and [`Scratch::values`] hold this robot's `b_kj` and `v_j` for
/// the scenario's tasks.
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
    bid_and_value(
        scn,
        robot,
        model,
        &mut scratch.values,
        &mut scratch.weights,
        None,
    );
    let (values, weights, order) = (&scratch.values, &scratch.weights, &mut scratch.order);
    let (values, weights) = (
        values.get(..n).unwrap_or_default(),
        weights.get(..n).unwrap_or_default(),
    );
    greedy_fill(values, weights, robot.capacity, order, out);
    Ok(())
}

/// Per task: the bid into `weights`, the knapsack value into `values`, and, if asked, the
/// model's raw ĥ into `h` (as [`CompetitionModel::competing_bid`] returned it).
#[inline(always)]
fn bid_and_value<M: CompetitionModel>(
    scn: &Scenario<'_>,
    robot: &Robot,
    model: &M,
    values: &mut [f32],
    weights: &mut [f32],
    mut h_out: Option<&mut [f32]>,
) {
    for (j, ((task, v), w)) in scn
        .tasks()
        .iter()
        .zip(values.iter_mut())
        .zip(weights.iter_mut())
        .enumerate()
    {
        let b = robot_bid(scn, robot, task);
        let h = model.competing_bid(scn, j, robot, b);
        if let Some(slot) = h_out.as_deref_mut().and_then(|hs| hs.get_mut(j)) {
            *slot = h;
        }
        *w = b;
        *v = value(b, h);
    }
}

/// Scratch of a size chosen at run time, in the caller's memory: knapsack values, weights
/// (the bids) and order, one entry per task each (10 bytes a task, as [`Scratch`]).
#[derive(Debug)]
pub struct ScratchSlices<'a> {
    /// Knapsack values v_j (written).
    pub values: &'a mut [f32],
    /// Bids b_kj (written).
    pub weights: &'a mut [f32],
    /// The knapsack's order (scratch).
    pub order: &'a mut [u16],
}

impl ScratchSlices<'_> {
    /// Tasks these slices hold: the shortest of the three, at most 65 535.
    pub fn capacity(&self) -> usize {
        self.values
            .len()
            .min(self.weights.len())
            .min(self.order.len())
            .min(usize::from(u16::MAX))
    }
}

/// [`decide`] with the scratch and the result in slices the caller sized at run time (the C
/// interface, formica-c): the same decision bit for bit. The chosen indices go to
/// `out[..k]`, in the order taken, and `k` is returned; with `h` given, `h[j]` receives the
/// model's ĥ of task j as [`CompetitionModel::competing_bid`] returned it (what
/// firmware reports checksum). After the call `scratch.weights[..T]` holds the bids.
///
/// # Errors
/// [`Error::TooManyTasks`] if the scenario has more tasks than the shortest of the scratch
/// slices, `out` and (when given) `h` hold; the errors of [`Robot::check`]; whatever
/// [`CompetitionModel::prepare`] refuses.
///
/// # Examples
/// ```
/// use formica_core::{decide_into, Greedy, Robot, Scenario, ScratchSlices, Task, World};
/// let tasks = [Task { x: 10.0, y: 0.0, reward: 6.0 }, Task { x: 30.0, y: 0.0, reward: 6.0 }];
/// let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
/// let scn = Scenario::new(&tasks, world)?;
/// let me = Robot { x: 0.0, y: 0.0, capacity: 0.5 };
/// let (mut v, mut w, mut o, mut out) = ([0.0; 4], [0.0; 4], [0u16; 4], [0u16; 4]);
/// let scratch = ScratchSlices { values: &mut v, weights: &mut w, order: &mut o };
/// let k = decide_into(&scn, &me, &mut Greedy, scratch, &mut out, None)?;
/// assert_eq!(&out[..k], &[1]);
/// # Ok::<(), formica_core::Error>(())
/// ```
pub fn decide_into<M: CompetitionModel>(
    scn: &Scenario<'_>,
    robot: &Robot,
    model: &mut M,
    scratch: ScratchSlices<'_>,
    out: &mut [u16],
    h: Option<&mut [f32]>,
) -> Result<usize> {
    check_into(scn, robot, &scratch, out, h.as_deref())?;
    model.prepare(scn)?;
    decide_prepared_into(scn, robot, model, scratch, out, h)
}

/// The border checks of [`decide_into`] and [`decide_prepared_into`]: every buffer holds the
/// task list, and the robot is valid in the world.
fn check_into(
    scn: &Scenario<'_>,
    robot: &Robot,
    scratch: &ScratchSlices<'_>,
    out: &[u16],
    h: Option<&[f32]>,
) -> Result<()> {
    let capacity = scratch
        .capacity()
        .min(out.len())
        .min(h.map_or(usize::MAX, <[f32]>::len));
    let n = scn.len();
    if n > capacity {
        return Err(Error::TooManyTasks { tasks: n, capacity });
    }
    robot.check(scn.world())
}

/// [`decide_into`] for a model already prepared on this scenario
/// ([`CompetitionModel::prepare`]): a caller that prepares in a frame of its own keeps the
/// set-level pass's working memory off the stack the per-task work then uses (formica-c).
///
/// # Errors
/// [`Error::TooManyTasks`] and the errors of [`Robot::check`].
pub fn decide_prepared_into<M: CompetitionModel>(
    scn: &Scenario<'_>,
    robot: &Robot,
    model: &M,
    scratch: ScratchSlices<'_>,
    out: &mut [u16],
    h: Option<&mut [f32]>,
) -> Result<usize> {
    check_into(scn, robot, &scratch, out, h.as_deref())?;
    let n = scn.len();
    let ScratchSlices {
        values,
        weights,
        order,
    } = scratch;
    bid_and_value(scn, robot, model, values, weights, h);
    let (values, weights) = (
        values.get(..n).unwrap_or_default(),
        weights.get(..n).unwrap_or_default(),
    );
    let (k, _load) = crate::knapsack::greedy_fill_into(values, weights, robot.capacity, order, out);
    Ok(k)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::{Field, Reason};
    use crate::problem::{Task, World};

    // Hand-made scenario: 300 × 200, N = 2, ε = 0.5, four tasks of reward 10 (R̄ = 10), the
    // robot at the origin with C = 0.5.
    //   bids: 10/30.5 = 0.327869, 10/40.5 = 0.246914, 10/120.5 = 0.082988,
    //         10/(hypot(300, 200) + 0.5) = 10/361.055 = 0.027697.
    const TASKS: [Task; 4] = [
        Task {
            x: 30.0,
            y: 0.0,
            reward: 10.0,
        },
        Task {
            x: 0.0,
            y: 40.0,
            reward: 10.0,
        },
        Task {
            x: 120.0,
            y: 0.0,
            reward: 10.0,
        },
        Task {
            x: 300.0,
            y: 200.0,
            reward: 10.0,
        },
    ];
    const WORLD: World = World {
        width: 300.0,
        height: 200.0,
        robots: 2,
        eps: 0.5,
    };
    const ME: Robot = Robot {
        x: 0.0,
        y: 0.0,
        capacity: 0.5,
    };
    const BIDS: [f32; 4] = [0.327_869, 0.246_914, 0.082_988, 0.027_697];

    #[test]
    fn greedy_by_hand() {
        let scn = Scenario::new(&TASKS, WORLD).unwrap();
        let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
        decide(&scn, &ME, &mut Greedy, &mut scratch, &mut out).unwrap();
        for (j, (&b, &v)) in scratch.bids().iter().zip(scratch.values()).enumerate() {
            assert!((b - BIDS[j]).abs() < 1e-6, "bid {j}");
            assert_eq!(v, b);
        }
        // ĥ = 0: all ratios 1, larger value first: 0 (load 0.3279), 1 would make 0.5748 > 0.5
        // (skipped), 2 (0.4109), 3 (0.4385).
        assert_eq!(out.as_slice(), &[0, 2, 3]);
    }

    #[test]
    fn amf_paper_by_hand() {
        // AMF ĥ: the 0.7-quantile of one competitor's bid is the bid at the radius r where
        // G = π r²/|Ω| = 0.3, r = sqrt(0.3 · 60000/π) = 75.694; b = 10/76.194 = 0.131244, in
        // normalised units (ℓ = sqrt(30000) = 173.205, ℓ/R̄ = 17.3205) Q' = 2.27321;
        // ĥ' = 2.27321 − 1.6 = 0.67321, ĥ = 0.67321/17.3205 = 0.038868 for every task.
        // The binned, log-linear quantile is within 1% of Q' (interpolation error
        // ≈ Δ²/8 · |F''|/F' ≈ 0.4% for this G), i.e. ĥ within 0.0013.
        let scn = Scenario::new(&TASKS, WORLD).unwrap();
        let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
        let mut amf = DensityCompetition::amf_paper();
        decide(&scn, &ME, &mut amf, &mut scratch, &mut out).unwrap();
        let h = 0.038_868f32;
        for (j, (&v, &b)) in scratch.values().iter().zip(&BIDS).take(3).enumerate() {
            assert!((v - (b - h)).abs() < 0.0013, "value {j}: {v}");
        }
        // task 3's bid 0.0277 is below ĥ: no value
        assert_eq!(scratch.values()[3], 0.0);
        // ratios 0.881, 0.843, 0.532: take 0, skip 1 (0.5748 > 0.5), take 2; 3 is no candidate.
        assert_eq!(out.as_slice(), &[0, 2]);
    }

    struct Fixed([f32; 4]);
    impl CompetitionModel for Fixed {
        fn prepare(&mut self, _scn: &Scenario<'_>) -> Result<()> {
            Ok(())
        }
        fn competing_bid(&self, _s: &Scenario<'_>, j: usize, _r: &Robot, _b: f32) -> f32 {
            self.0.get(j).copied().unwrap_or(0.0)
        }
    }

    #[test]
    fn misbehaving_model_is_contained() {
        let scn = Scenario::new(&TASKS, WORLD).unwrap();
        let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
        let mut m = Fixed([f32::NAN, -1.0, f32::INFINITY, 0.01]);
        decide(&scn, &ME, &mut m, &mut scratch, &mut out).unwrap();
        let v = scratch.values();
        assert_eq!(v[0], 0.0); // NaN: dropped
        assert_eq!(v[1], scratch.bids()[1]); // negative: read as 0
        assert_eq!(v[2], 0.0); // ∞: no value
        assert!((v[3] - (BIDS[3] - 0.01)).abs() < 1e-6);
        assert_eq!(out.as_slice(), &[1, 3]);
    }

    #[test]
    fn slices_decide_as_the_arrays() {
        let scn = Scenario::new(&TASKS, WORLD).unwrap();
        for cap in [0.1f32, 0.3, 0.5, 2.0] {
            let me = Robot {
                capacity: cap,
                ..ME
            };
            let mut m = Fixed([0.2, 0.01, f32::NAN, 0.0]);
            let (mut scratch, mut want) = (Scratch::<4>::new(), Choice::<4>::new());
            decide(&scn, &me, &mut m, &mut scratch, &mut want).unwrap();
            let (mut v, mut w, mut o, mut out, mut h) =
                ([9.0; 5], [9.0; 5], [9u16; 5], [9u16; 4], [9.0; 4]);
            let s = ScratchSlices {
                values: &mut v,
                weights: &mut w,
                order: &mut o,
            };
            let k = decide_into(&scn, &me, &mut m, s, &mut out, Some(&mut h)).unwrap();
            assert_eq!(&out[..k], want.as_slice(), "capacity {cap}");
            assert_eq!(&w[..4], scratch.bids());
            assert_eq!(&v[..4], scratch.values());
            assert_eq!(h[..2], [0.2, 0.01]);
            assert!(h[2].is_nan());
        }
        let (mut v, mut w, mut o, mut out) = ([0.0; 4], [0.0; 4], [0u16; 4], [0u16; 3]);
        let s = ScratchSlices {
            values: &mut v,
            weights: &mut w,
            order: &mut o,
        };
        assert_eq!(
            decide_into(&scn, &ME, &mut Greedy, s, &mut out, None),
            Err(Error::TooManyTasks {
                tasks: 4,
                capacity: 3
            })
        );
    }

    #[test]
    fn errors() {
        let scn = Scenario::new(&TASKS, WORLD).unwrap();
        let (mut scratch, mut out) = (Scratch::<2>::new(), Choice::<2>::new());
        assert_eq!(
            decide(&scn, &ME, &mut Greedy, &mut scratch, &mut out),
            Err(Error::TooManyTasks {
                tasks: 4,
                capacity: 2
            })
        );
        assert_eq!(
            decide_prepared(&scn, &ME, &Greedy, &mut scratch, &mut out),
            Err(Error::TooManyTasks {
                tasks: 4,
                capacity: 2
            })
        );
        let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
        let outside = Robot { x: 301.0, ..ME };
        assert_eq!(
            decide(&scn, &outside, &mut Greedy, &mut scratch, &mut out),
            Err(Error::InvalidRobot {
                field: Field::RobotX,
                reason: Reason::OutsideWorkspace
            })
        );
        let mut bad = DensityCompetition::amf_paper();
        bad.rule.level = 2.0;
        assert_eq!(
            decide(&scn, &ME, &mut bad, &mut scratch, &mut out),
            Err(Error::InvalidParameter)
        );
    }
}
