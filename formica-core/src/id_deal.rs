//! `id-deal`: a communication-free allocation for robots that know their IDs (docs/ids.md §2).
//!
//! # Method
//! 1. **The deal** ([`deal_order`]): every robot ranks the tasks by their angle around the
//!    workspace centre; the task of rank r belongs to the robot with ID `r mod N`. The rank
//!    depends only on the task list and the workspace, which every robot shares, never on a
//!    robot's position, so every robot computes the same deal.
//! 2. **The fill** ([`id_deal`]): the robot takes its own tasks first (nearest first, or by
//!    bid: [`OwnOrder`]), then, with what capacity is left, the other robots' tasks by bid
//!    (largest first), each if it still fits. The fill is the core's greedy knapsack
//!    ([`crate::knapsack::greedy_fill`]) with values that encode this order, so its capacity
//!    guarantee holds: the chosen bids never exceed C in exact arithmetic.
//!
//! # Exactly the same order on every robot
//! Coordinates are quantised to integers on a 2²⁰ grid over the longer side,
//! `q(v) = trunc(v / max(W, H) · 2²⁰)`: one correctly rounded f32 division and an exact
//! power-of-two scaling, so the same bits on every IEEE-754 target (x86-64, Cortex-M4F, and
//! the soft-float Cortex-M0+). Offsets from the quantised centre `(q(W/2), q(H/2))` lie in
//! `[−2²⁰, 2²⁰]`. The angle order is the half-plane and cross-product order, exact: the centre
//! itself first, then the half-plane `dy > 0 or (dy = 0, dx > 0)` (angles in [0, π)), then the
//! other (angles in [π, 2π)); inside a half-plane `a` precedes `b` iff
//! `dx_a·dy_b − dy_a·dx_b > 0`; equal directions by task index. This is a strict total order,
//! so every correct sort gives the same permutation. Each task's quarter of the circle and
//! two offsets are packed once into a `u64` key beside its index (`angle_key`), so a
//! comparison is two 32 × 32-bit products at most (`angle_less`; tested against the
//! half-plane and cross-product order).
//!
//! # Complexity
//! O(T log T) comparisons (a heapsort, in place), O(T) bids, and the greedy fill's
//! O(K log K). Everything lives in a caller-provided [`DealScratch`] of 24 bytes per task (the
//! order's [`DealOrder`], 12 of them, is all [`deal_order`] needs):
//! no allocation, no panic. Bad input is a typed [`IdError`].

use crate::bids::bid;
use crate::decide::CompetitionModel;
use crate::error::Error;
use crate::knapsack::{greedy_fill, heap_sort};
use crate::problem::{Robot, Scenario};
use crate::roster::{Roster, RosterError};
use core::cmp::Ordering;
use core::fmt;

/// The quantisation grid: 2²⁰ steps over the longer workspace side.
pub const GRID: f32 = 1_048_576.0;

/// How a robot orders its own tasks.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub enum OwnOrder {
    /// Nearest first (ties by task index).
    Nearest,
    /// Largest bid first (ties by task index), like greedy.
    Bid,
}

/// Settings of `id-deal`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct DealConfig {
    /// Order of the robot's own tasks.
    pub own: OwnOrder,
    /// Whether spare capacity goes to the other robots' tasks (by bid).
    pub fill_others: bool,
}

impl Default for DealConfig {
    /// Own tasks by bid, then the others' by bid (chosen over nearest first on evaluation
    /// seed 2, docs/ids.md §2).
    fn default() -> Self {
        Self {
            own: OwnOrder::Bid,
            fill_others: true,
        }
    }
}

/// Why `id-deal` refused its input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IdError {
    /// The task list, world or robot was refused, or the scratch holds too few tasks.
    Core(Error),
    /// The roster was refused.
    Roster(RosterError),
}

impl From<Error> for IdError {
    fn from(e: Error) -> Self {
        IdError::Core(e)
    }
}

impl From<RosterError> for IdError {
    fn from(e: RosterError) -> Self {
        IdError::Roster(e)
    }
}

impl fmt::Display for IdError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            IdError::Core(e) => write!(f, "{e}"),
            IdError::Roster(e) => write!(f, "roster: {e}"),
        }
    }
}

impl core::error::Error for IdError {}

/// Buffers of the deal's order ([`deal_order`]) over at most `T` tasks: 12 bytes a task.
#[derive(Debug, Clone)]
pub struct DealOrder<const T: usize> {
    keys: [u64; T],
    order: [u16; T],
    rank: [u16; T],
}

impl<const T: usize> Default for DealOrder<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const T: usize> DealOrder<T> {
    /// Empty buffers.
    pub const fn new() -> Self {
        Self {
            keys: [0; T],
            order: [0; T],
            rank: [0; T],
        }
    }

    /// The rank of every task after [`deal_order`]: `rank()[j]` is task j's place in the
    /// angle order.
    pub fn rank(&self) -> &[u16; T] {
        &self.rank
    }

    /// The tasks in angle order after [`deal_order`]: `order()[r]` is the task of rank `r`
    /// (the first T' entries, T' the scenario's task count).
    pub fn order(&self) -> &[u16; T] {
        &self.order
    }
}

impl<const T: usize> AsMut<DealOrder<T>> for DealOrder<T> {
    fn as_mut(&mut self) -> &mut DealOrder<T> {
        self
    }
}

/// Buffers of one `id-deal` decision over at most `T` tasks: the order's and 12 bytes a task
/// more.
#[derive(Debug, Clone)]
pub struct DealScratch<const T: usize> {
    deal: DealOrder<T>,
    bids: [f32; T],
    values: [f32; T],
    own: [u16; T],
    fill: [u16; T],
}

impl<const T: usize> Default for DealScratch<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const T: usize> DealScratch<T> {
    /// Empty buffers.
    pub const fn new() -> Self {
        Self {
            deal: DealOrder::new(),
            bids: [0.0; T],
            values: [0.0; T],
            own: [0; T],
            fill: [0; T],
        }
    }

    /// The rank of every task after [`deal_order`] (or [`id_deal`]): `rank()[j]` is task j's
    /// place in the angle order.
    pub fn rank(&self) -> &[u16; T] {
        self.deal.rank()
    }
}

impl<const T: usize> AsMut<DealOrder<T>> for DealScratch<T> {
    fn as_mut(&mut self) -> &mut DealOrder<T> {
        &mut self.deal
    }
}

/// `trunc(v / side · 2²⁰)` (module header).
#[inline]
fn quantise(v: f32, side: f32) -> i32 {
    (v / side * GRID) as i32
}

/// The angle key of an offset (module header), compared by [`angle_less`]: the quarter `q`
/// of the circle (0 for the centre, then 1–4 for angles in [0, π/2), [π/2, π), [π, 3π/2),
/// [3π/2, 2π)) in bits 58–60, and `a`, `b` (21 bits each, bits 37–57 and 16–36), the two
/// offsets whose ratio `a/b` grows with the angle inside the quarter (`b > 0` there). For
/// `|dx|, |dy| ≤ 2²⁰` the key holds them exactly.
#[inline]
fn angle_key(dx: i32, dy: i32) -> u64 {
    let (q, a, b) = if dx > 0 && dy >= 0 {
        (1u64, dy.unsigned_abs(), dx.unsigned_abs())
    } else if dx <= 0 && dy > 0 {
        (2, dx.unsigned_abs(), dy.unsigned_abs())
    } else if dx < 0 && dy <= 0 {
        (3, dy.unsigned_abs(), dx.unsigned_abs())
    } else if dx >= 0 && dy < 0 {
        (4, dx.unsigned_abs(), dy.unsigned_abs())
    } else {
        (0, 0, 0)
    };
    const MASK: u32 = (1 << 21) - 1;
    (q << 58) | (u64::from(a & MASK) << 37) | (u64::from(b & MASK) << 16)
}

/// The angle order of two keys of [`angle_key`] with the task index in their low 16 bits:
/// by quarter, then inside it by `a/b` (`a_x·b_y < a_y·b_x`, products below 2⁴²: exact), then
/// by index. Equal to the half-plane and cross-product order of the module header (tested).
#[inline]
fn angle_less(x: u64, y: u64) -> bool {
    let (qx, qy) = (x >> 58, y >> 58);
    if qx != qy {
        return qx < qy;
    }
    const MASK: u64 = (1 << 21) - 1;
    let (ax, bx) = ((x >> 37) & MASK, (x >> 16) & MASK);
    let (ay, by) = ((y >> 37) & MASK, (y >> 16) & MASK);
    let (l, r) = (ax * by, ay * bx);
    if l != r {
        return l < r;
    }
    (x & 0xFFFF) < (y & 0xFFFF)
}

/// The owner of the task of rank `rank` in a swarm of `robots` (≥ 1): `rank mod N`.
#[inline]
pub fn owner(rank: u16, robots: u32) -> u32 {
    u32::from(rank) % robots.max(1)
}

/// The deal: the task indices in angle order around the workspace centre (module header).
/// The ranks are left in the scratch ([`DealOrder::rank`], [`DealScratch::rank`]).
///
/// # Errors
/// [`Error::TooManyTasks`] when the scenario has more than `T` tasks.
///
/// # Examples
/// ```
/// use formica_core::id_deal::{deal_order, DealScratch};
/// use formica_core::{Scenario, Task, World};
/// let world = World { width: 4.0, height: 4.0, robots: 2, eps: 0.5 };
/// // east, north, west, south of the centre (2, 2), listed out of order
/// let t = |x, y| Task { x, y, reward: 1.0 };
/// let tasks = [t(2.0, 0.0), t(0.0, 2.0), t(4.0, 2.0), t(2.0, 4.0)];
/// let scn = Scenario::new(&tasks, world)?;
/// let mut s = DealScratch::<4>::new();
/// assert_eq!(deal_order(&scn, &mut s)?, &[2, 3, 1, 0]);
/// # Ok::<(), formica_core::Error>(())
/// ```
pub fn deal_order<'s, const T: usize>(
    scn: &Scenario<'_>,
    scratch: &'s mut impl AsMut<DealOrder<T>>,
) -> Result<&'s [u16], Error> {
    let scratch = scratch.as_mut();
    let keys = sorted_keys(scn, &mut scratch.keys)?;
    for (r, (&k, o)) in keys.iter().zip(scratch.order.iter_mut()).enumerate() {
        let j = (k & 0xFFFF) as u16;
        *o = j;
        if let Some(slot) = scratch.rank.get_mut(usize::from(j)) {
            *slot = r as u16;
        }
    }
    Ok(scratch.order.get(..keys.len()).unwrap_or_default())
}

/// The tasks' angle keys with their indices (module header), sorted, in the first T' of
/// `keys` (T' the scenario's task count).
///
/// # Errors
/// [`Error::TooManyTasks`] when the scenario has more tasks than `keys` holds.
#[inline(always)]
fn sorted_keys<'k>(scn: &Scenario<'_>, keys: &'k mut [u64]) -> Result<&'k [u64], Error> {
    let n = scn.len();
    let capacity = keys.len();
    let keys = keys
        .get_mut(..n)
        .ok_or(Error::TooManyTasks { tasks: n, capacity })?;
    let w = scn.world();
    let side = if w.width >= w.height {
        w.width
    } else {
        w.height
    };
    let (cx, cy) = (
        quantise(w.width * 0.5, side),
        quantise(w.height * 0.5, side),
    );
    // the angle key and the task index in one u64
    for (j, (task, k)) in scn.tasks().iter().zip(keys.iter_mut()).enumerate() {
        let dx = quantise(task.x, side) - cx;
        let dy = quantise(task.y, side) - cy;
        // j < n ≤ Scenario::MAX_TASKS = u16::MAX
        *k = angle_key(dx, dy) | j as u64;
    }
    heap_sort(keys, angle_less);
    Ok(keys)
}

/// The deal's rank of every task of `scn` into `rank` (as [`DealOrder::rank`]), the keys'
/// buffer (8 bytes a task) in this frame alone, so a rule that keeps only the ranks does not
/// hold it while it decides.
///
/// # Errors
/// [`Error::TooManyTasks`] when the scenario has more than `T` tasks.
#[inline(never)]
pub fn deal_ranks<const T: usize>(scn: &Scenario<'_>, rank: &mut [u16; T]) -> Result<(), Error> {
    let mut keys = [0u64; T];
    deal_ranks_in(scn, &mut keys, rank)
}

/// The deal's rank of every task of `scn` into `rank`, with the caller's `keys` (a task's
/// key is 8 bytes) as working memory: [`deal_ranks`] over buffers sized at run time.
///
/// # Errors
/// [`Error::TooManyTasks`] when the scenario has more tasks than `keys` or `rank` holds.
pub fn deal_ranks_in(scn: &Scenario<'_>, keys: &mut [u64], rank: &mut [u16]) -> Result<(), Error> {
    let n = scn.len();
    if n > rank.len() {
        return Err(Error::TooManyTasks {
            tasks: n,
            capacity: rank.len(),
        });
    }
    for (r, &k) in sorted_keys(scn, keys)?.iter().enumerate() {
        if let Some(slot) = rank.get_mut((k & 0xFFFF) as usize) {
            *slot = r as u16;
        }
    }
    Ok(())
}

/// Where a rule keeps the deal's ranks, and the working memory that deals: a `[u16; T]`
/// (the keys in a frame of [`deal_ranks`]) or [`DealSlices`] (buffers sized at run time).
pub trait DealStore {
    /// The ranks of the last [`DealStore::deal`] (`ranks()[j]`: task j's place in the order).
    fn ranks(&self) -> &[u16];
    /// Deals the tasks of `scn` into the ranks.
    ///
    /// # Errors
    /// [`Error::TooManyTasks`] when the store holds fewer than the scenario's tasks.
    fn deal(&mut self, scn: &Scenario<'_>) -> Result<(), Error>;
    /// Lets go of the working memory (the ranks stay): a caller may then reuse it.
    fn release(&mut self) {}
}

impl<const T: usize> DealStore for [u16; T] {
    fn ranks(&self) -> &[u16] {
        self
    }
    fn deal(&mut self, scn: &Scenario<'_>) -> Result<(), Error> {
        deal_ranks(scn, self)
    }
}

/// The deal's ranks and keys in the caller's buffers (10 bytes a task): [`DealStore`] for a
/// task count known at run time (the C interface's scratch).
#[derive(Debug, Default)]
pub struct DealSlices<'a> {
    /// The ranks, one a task.
    pub rank: &'a mut [u16],
    /// Working memory of [`DealStore::deal`], one a task; emptied by [`DealStore::release`].
    pub keys: &'a mut [u64],
}

impl DealStore for DealSlices<'_> {
    fn ranks(&self) -> &[u16] {
        self.rank
    }
    fn deal(&mut self, scn: &Scenario<'_>) -> Result<(), Error> {
        deal_ranks_in(scn, self.keys, self.rank)
    }
    fn release(&mut self) {
        self.keys = &mut [];
    }
}

/// `id-deal` with [`DealConfig::default`] (own tasks by bid, then the others' by bid) as a
/// [`CompetitionModel`], for robots that decide through the core's `decide` (the firmware's
/// `ids` build without an ID blob): `ĥ_j = 0` on the robot's own tasks and `b_j / 2` on the
/// others', so the knapsack's values are the bid and half of it, exactly twice [`id_deal`]'s
/// (`b/2` and `b/4`, exact in f32), and the greedy fill takes the same tasks in the same
/// order (tested against [`id_deal`]). A roster entry the core refuses (checked in
/// `prepare`, [`IdDealModel::refused`]) makes it greedy, `ĥ = 0` for every task, as the host
/// plays greedy for such a robot. 2 bytes a task, in a [`DealStore`]: `IdDealModel<T>` keeps
/// them in a `[u16; T]`, [`IdDealIn`] over [`DealSlices`] in buffers sized at run time.
pub type IdDealModel<const T: usize> = IdDealIn<[u16; T]>;

/// [`IdDealModel`] over any [`DealStore`].
#[derive(Debug, Clone)]
pub struct IdDealIn<D> {
    roster: Roster,
    refused: Option<RosterError>,
    deal: D,
}

impl<const T: usize> IdDealIn<[u16; T]> {
    /// The rule for the robot with roster entry `roster` (checked in `prepare`).
    pub const fn new(roster: Roster) -> Self {
        Self::with_store(roster, [0; T])
    }
}

impl<D: DealStore> IdDealIn<D> {
    /// The rule for the robot with roster entry `roster` (checked in `prepare`), its ranks
    /// in `deal`.
    pub const fn with_store(roster: Roster, deal: D) -> Self {
        Self {
            roster,
            refused: None,
            deal,
        }
    }

    /// The store (to [`DealStore::release`] its working memory after `prepare`).
    pub fn store_mut(&mut self) -> &mut D {
        &mut self.deal
    }

    /// Takes roster entry `roster` for the next scenario (checked in `prepare`).
    pub fn use_roster(&mut self, roster: Roster) {
        self.roster = roster;
    }

    /// Why the last `prepare` refused the roster entry (the rule then plays greedy).
    pub fn refused(&self) -> Option<RosterError> {
        self.refused
    }
}

impl<D: DealStore> CompetitionModel for IdDealIn<D> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<(), Error> {
        self.deal.deal(scn)?;
        self.refused = self.roster.check(scn.world(), Roster::MIN_ROBOTS).err();
        Ok(())
    }

    fn competing_bid(&self, _: &Scenario<'_>, j: usize, _: &Robot, bid: f32) -> f32 {
        let own = self
            .deal
            .ranks()
            .get(j)
            .is_some_and(|&r| owner(r, self.roster.robots) == self.roster.id);
        if own || self.refused.is_some() {
            0.0
        } else {
            0.5 * bid
        }
    }
}

/// The `id-deal` decision of `robot` with roster entry `roster` (module header): its task
/// indices pushed to `out` (cleared first) in the order taken. Returns the load Σ b (≤ C).
///
/// # Errors
/// [`IdError::Core`] for a robot that fails [`Robot::check`] or a scenario of more than `T`
/// tasks; [`IdError::Roster`] for a roster that fails [`Roster::check`] with
/// [`Roster::MIN_ROBOTS`]. On error `out` is left empty.
///
/// # Examples
/// ```
/// use formica_core::id_deal::{id_deal, DealConfig, DealScratch, OwnOrder};
/// use formica_core::roster::Roster;
/// use formica_core::{Robot, Scenario, Task, World};
/// let world = World { width: 4.0, height: 4.0, robots: 2, eps: 0.5 };
/// let t = |x, y| Task { x, y, reward: 1.0 };
/// let tasks = [t(2.0, 0.0), t(0.0, 2.0), t(4.0, 2.0), t(2.0, 4.0)];
/// let scn = Scenario::new(&tasks, world)?;
/// // the deal is [2, 3, 1, 0]: robot 0 owns tasks 2 and 1, robot 1 owns 3 and 0
/// let me = Robot { x: 4.0, y: 2.0, capacity: 3.0 };
/// let mut s = DealScratch::<4>::new();
/// let mut out = heapless::Vec::<u16, 4>::new();
/// let cfg = DealConfig { own: OwnOrder::Nearest, fill_others: false };
/// id_deal(&scn, &me, &Roster { id: 0, robots: 2 }, &cfg, &mut s, &mut out)?;
/// assert_eq!(out.as_slice(), &[2, 1]); // its own, nearest first: bids 2 and 1/4.5
/// # Ok::<(), formica_core::id_deal::IdError>(())
/// ```
pub fn id_deal<const T: usize>(
    scn: &Scenario<'_>,
    robot: &Robot,
    roster: &Roster,
    config: &DealConfig,
    scratch: &mut DealScratch<T>,
    out: &mut heapless::Vec<u16, T>,
) -> Result<f32, IdError> {
    out.clear();
    robot.check(scn.world())?;
    roster.check(scn.world(), Roster::MIN_ROBOTS)?;
    let n = deal_order(scn, scratch)?.len();
    let eps = scn.world().eps;
    // own tasks (in task order), and the bids
    let mut own_count = 0usize;
    for (j, (task, b)) in scn.tasks().iter().zip(scratch.bids.iter_mut()).enumerate() {
        *b = bid(robot.x, robot.y, task, eps);
        let rank = scratch.deal.rank.get(j).copied().unwrap_or(0);
        if owner(rank, roster.robots) == roster.id {
            if let Some(o) = scratch.own.get_mut(own_count) {
                *o = j as u16;
                own_count += 1;
            }
        }
    }
    let own = scratch.own.get_mut(..own_count).unwrap_or_default();
    if config.own == OwnOrder::Nearest {
        // nearest first: the distance is local to this robot, any f32 order will do
        let dist = |j: u16| {
            scn.tasks().get(usize::from(j)).map_or(f32::INFINITY, |t| {
                crate::float::hypot(robot.x - t.x, robot.y - t.y)
            })
        };
        heap_sort(own, |a, b| {
            dist(a).total_cmp(&dist(b)).then(a.cmp(&b)) == Ordering::Less
        });
    }
    // values that make the greedy's ratio order the rule's order: the others' tasks have
    // ratio 1/4 (ties by larger bid, then index); own tasks ratio 1/2 + (count − place)·2⁻¹⁷
    // in [1/2, 1] when nearest first, or 1/2 for all (ties by larger bid) when by bid. Both
    // factors are exact in f32 (17 significant bits) and only scale the bid down.
    let others = if config.fill_others { 0.25 } else { 0.0 };
    for (v, &b) in scratch.values.iter_mut().zip(scratch.bids.iter()).take(n) {
        *v = b * others;
    }
    for (place, &j) in own.iter().enumerate() {
        let factor = match config.own {
            OwnOrder::Nearest => 0.5 + (own_count - place) as f32 * (1.0 / 131_072.0),
            OwnOrder::Bid => 0.5,
        };
        let i = usize::from(j);
        if let (Some(v), Some(&b)) = (scratch.values.get_mut(i), scratch.bids.get(i)) {
            *v = b * factor;
        }
    }
    let (values, bids) = (
        scratch.values.get(..n).unwrap_or_default(),
        scratch.bids.get(..n).unwrap_or_default(),
    );
    Ok(greedy_fill(
        values,
        bids,
        robot.capacity,
        &mut scratch.fill,
        out,
    ))
}

/// The cross-platform check vector: 64 tasks of a 300 × 200 workspace from a fixed integer
/// LCG (integer arithmetic and exact conversions only, so the same on every target).
pub fn reference_tasks() -> [crate::Task; 64] {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
        // 24 bits, exact in f32, divided by 2^24: exact
        ((s >> 40) as u32) as f32 / 16_777_216.0
    };
    let mut tasks = [crate::Task {
        x: 0.0,
        y: 0.0,
        reward: 1.0,
    }; 64];
    for t in tasks.iter_mut() {
        t.x = next() * 300.0;
        t.y = next() * 200.0;
        t.reward = 6.0 + 18.0 * next();
    }
    tasks
}

/// The deal order of [`reference_tasks`] (N = 16, 300 × 200, ε = 0.5), computed on x86-64 and
/// pinned: every target must compute exactly this permutation (the core's tests on the host,
/// the firmware's `selftest-deal` image on the Cortex-M4F under QEMU).
pub const REFERENCE_ORDER: [u16; 64] = [
    24, 53, 52, 30, 17, 37, 48, 6, 49, 41, 5, 63, 33, 61, 42, 58, 29, 11, 35, 36, 50, 25, 45, 43,
    10, 4, 32, 19, 27, 28, 46, 0, 22, 15, 1, 18, 16, 39, 3, 9, 34, 38, 2, 7, 57, 31, 44, 60, 12,
    23, 55, 26, 21, 51, 62, 8, 54, 20, 40, 14, 59, 47, 13, 56,
];

/// Computes the deal of [`reference_tasks`] and compares it with [`REFERENCE_ORDER`].
///
/// # Errors
/// `Err(r)` with the first rank `r` where the deal differs (or the core's error, as rank
/// `u16::MAX`).
pub fn reference_check() -> Result<(), u16> {
    let tasks = reference_tasks();
    let world = crate::World {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };
    let scn = Scenario::new(&tasks, world).map_err(|_| u16::MAX)?;
    let mut scratch = DealOrder::<64>::new();
    let order = deal_order(&scn, &mut scratch).map_err(|_| u16::MAX)?;
    match order
        .iter()
        .zip(REFERENCE_ORDER.iter())
        .position(|(a, b)| a != b)
    {
        Some(r) => Err(r as u16),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use crate::{Task, World};
    use proptest::prelude::*;
    use std::vec::Vec;

    /// 0 for the centre, 1 for angles in [0, π), 2 for [π, 2π).
    fn half(dx: i32, dy: i32) -> u8 {
        if dx == 0 && dy == 0 {
            0
        } else if dy > 0 || (dy == 0 && dx > 0) {
            1
        } else {
            2
        }
    }

    /// The angle order of the module header, by half-plane and cross product: the oracle
    /// of [`angle_key`].
    fn angle_cmp(a: (i32, i32), b: (i32, i32)) -> Ordering {
        half(a.0, a.1).cmp(&half(b.0, b.1)).then_with(|| {
            let cross = i64::from(a.0) * i64::from(b.1) - i64::from(a.1) * i64::from(b.0);
            0i64.cmp(&cross)
        })
    }

    /// Offsets in `[−2²⁰, 2²⁰]`, often on an axis, on a diagonal or at the extremes.
    fn offset() -> impl Strategy<Value = (i32, i32)> {
        const M: i32 = 1 << 20;
        let c = prop_oneof![
            4 => -M..=M,
            1 => Just(0),
            1 => Just(M),
            1 => Just(-M),
            1 => -3i32..=3,
        ];
        (c.clone(), c)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(20_000))]
        #[test]
        fn angle_key_is_the_half_plane_and_cross_product_order(
            a in offset(),
            b in offset(),
            k in 1i32..=4,
        ) {
            let key = |p: (i32, i32), j: u64| angle_key(p.0, p.1) | j;
            let by_key = |x: u64, y: u64| {
                if angle_less(x, y) {
                    Ordering::Less
                } else if angle_less(y, x) {
                    Ordering::Greater
                } else {
                    Ordering::Equal
                }
            };
            prop_assert_eq!(by_key(key(a, 0), key(b, 0)), angle_cmp(a, b));
            // ties by index
            prop_assert_eq!(
                by_key(key(a, 1), key(b, 2)),
                angle_cmp(a, b).then(Ordering::Less)
            );
            // the same direction, scaled, is a tie
            let s = (a.0 / k, a.1 / k);
            if s.0 * k == a.0 && s.1 * k == a.1 {
                prop_assert_eq!(by_key(key(s, 0), key(a, 0)), Ordering::Equal);
            }
        }
    }

    #[test]
    fn angle_key_around_the_circle() {
        const M: i32 = 1 << 20;
        // counterclockwise from +x, both neighbours of every axis and the extreme slopes
        let ring = [
            (0, 0),
            (M, 0),
            (M, 1),
            (1, M),
            (0, M),
            (-1, M),
            (-M, 1),
            (-M, 0),
            (-M, -1),
            (-1, -M),
            (0, -M),
            (1, -M),
            (M, -1),
        ];
        for w in ring.windows(2) {
            let (x, y) = (angle_key(w[0].0, w[0].1), angle_key(w[1].0, w[1].1));
            assert!(angle_less(x, y) && !angle_less(y, x), "{w:?}");
            assert_eq!(angle_cmp(w[0], w[1]), Ordering::Less, "{w:?}");
        }
        // the index bits stay free
        assert_eq!(angle_key(M, -1) & 0xFFFF, 0);
    }

    const W: World = World {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };

    fn tasks() -> Vec<Task> {
        reference_tasks().to_vec()
    }

    #[test]
    fn the_model_decides_as_id_deal() {
        use crate::decide::{decide, Choice, Greedy, Scratch};
        let tasks = reference_tasks();
        for robots in [2u32, 3, 5, 16] {
            let world = World {
                width: 300.0,
                height: 200.0,
                robots,
                eps: 0.5,
            };
            let scn = Scenario::new(&tasks, world).unwrap();
            let mut deal = DealScratch::<64>::new();
            let (mut s, mut o) = (Scratch::<64>::new(), Choice::<64>::new());
            let mut want = heapless::Vec::<u16, 64>::new();
            for k in 0..24u32 {
                let robot = Robot {
                    x: (k * 37 % 300) as f32 + 0.5,
                    y: (k * 53 % 200) as f32 + 0.25,
                    capacity: 0.05 + 0.1 * (k % 7) as f32,
                };
                let roster = Roster {
                    id: k % robots,
                    robots,
                };
                id_deal(
                    &scn,
                    &robot,
                    &roster,
                    &DealConfig::default(),
                    &mut deal,
                    &mut want,
                )
                .unwrap();
                let mut m = IdDealModel::<64>::new(roster);
                decide(&scn, &robot, &mut m, &mut s, &mut o).unwrap();
                assert_eq!(o.as_slice(), want.as_slice(), "N {robots}, robot {k}");
                assert_eq!(m.refused(), None);
                // the same rule over buffers sized at run time, its keys let go after prepare
                let (mut rank, mut keys) = ([0u16; 64], [0u64; 64]);
                let mut sliced = IdDealIn::with_store(
                    roster,
                    DealSlices {
                        rank: &mut rank,
                        keys: &mut keys,
                    },
                );
                sliced.prepare(&scn).unwrap();
                sliced.store_mut().release();
                assert!(sliced.store_mut().keys.is_empty());
                crate::decide::decide_prepared(&scn, &robot, &sliced, &mut s, &mut o).unwrap();
                assert_eq!(
                    o.as_slice(),
                    want.as_slice(),
                    "sliced: N {robots}, robot {k}"
                );
                let (mut rank, mut keys) = ([0u16; 64], [0u64; 63]);
                let mut short = IdDealIn::with_store(
                    roster,
                    DealSlices {
                        rank: &mut rank,
                        keys: &mut keys,
                    },
                );
                assert_eq!(
                    short.prepare(&scn),
                    Err(Error::TooManyTasks {
                        tasks: 64,
                        capacity: 63
                    })
                );
                // an ID ≥ N: greedy
                m.use_roster(Roster { id: robots, robots });
                decide(&scn, &robot, &mut m, &mut s, &mut o).unwrap();
                let (mut gs, mut go) = (Scratch::<64>::new(), Choice::<64>::new());
                decide(&scn, &robot, &mut Greedy, &mut gs, &mut go).unwrap();
                assert_eq!(o.as_slice(), go.as_slice());
                assert!(m.refused().is_some());
            }
        }
    }

    #[test]
    fn golden_deal_order() {
        let t = tasks();
        let scn = Scenario::new(&t, W).unwrap();
        let mut s = DealScratch::<64>::new();
        let order = deal_order(&scn, &mut s).unwrap();
        assert_eq!(order, &REFERENCE_ORDER);
        assert_eq!(reference_check(), Ok(()));
    }

    #[test]
    fn order_is_by_angle() {
        let t = tasks();
        let scn = Scenario::new(&t, W).unwrap();
        let mut s = DealScratch::<64>::new();
        let order: Vec<u16> = deal_order(&scn, &mut s).unwrap().to_vec();
        let angle = |j: u16| {
            let t = &t[usize::from(j)];
            let a = f64::atan2(f64::from(t.y) - 100.0, f64::from(t.x) - 150.0);
            if a < 0.0 {
                a + 2.0 * core::f64::consts::PI
            } else {
                a
            }
        };
        for w in order.windows(2) {
            assert!(angle(w[0]) <= angle(w[1]) + 1e-5, "{w:?}");
        }
        // a permutation, and rank is its inverse
        let mut seen = [false; 64];
        for (r, &j) in order.iter().enumerate() {
            assert!(!seen[usize::from(j)]);
            seen[usize::from(j)] = true;
            assert_eq!(usize::from(s.rank()[usize::from(j)]), r);
        }
    }

    #[test]
    fn ties_by_index_and_centre_first() {
        let world = World {
            width: 4.0,
            height: 4.0,
            robots: 2,
            eps: 0.5,
        };
        let t = |x, y| Task { x, y, reward: 1.0 };
        // 0 and 2 on the same ray (east), 1 at the centre, 3 on the west ray (angle π)
        let tasks = [t(4.0, 2.0), t(2.0, 2.0), t(3.0, 2.0), t(0.0, 2.0)];
        let scn = Scenario::new(&tasks, world).unwrap();
        let mut s = DealScratch::<4>::new();
        assert_eq!(deal_order(&scn, &mut s).unwrap(), &[1, 0, 2, 3]);
        let mut small = DealScratch::<3>::new();
        assert_eq!(
            deal_order(&scn, &mut small),
            Err(Error::TooManyTasks {
                tasks: 4,
                capacity: 3
            })
        );
    }

    #[test]
    fn every_robot_computes_the_same_deal_and_own_tasks_partition() {
        let t = tasks();
        let scn = Scenario::new(&t, W).unwrap();
        let mut reference = DealScratch::<64>::new();
        let golden: Vec<u16> = deal_order(&scn, &mut reference).unwrap().to_vec();
        let mut owned = [u32::MAX; 64];
        for id in 0..16u32 {
            let robot = Robot {
                x: (id * 17 % 300) as f32,
                y: (id * 29 % 200) as f32,
                capacity: 100.0, // room for everything: the robot takes all its own tasks
            };
            let mut s = DealScratch::<64>::new();
            let mut out = heapless::Vec::<u16, 64>::new();
            let cfg = DealConfig {
                own: OwnOrder::Nearest,
                fill_others: false,
            };
            id_deal(
                &scn,
                &robot,
                &Roster { id, robots: 16 },
                &cfg,
                &mut s,
                &mut out,
            )
            .unwrap();
            assert_eq!(s.deal.order.as_slice(), golden.as_slice());
            assert_eq!(out.len(), 4);
            // nearest first
            let d = |j: u16| {
                let t = &t[usize::from(j)];
                crate::float::hypot(robot.x - t.x, robot.y - t.y)
            };
            assert!(out.windows(2).all(|w| d(w[0]) <= d(w[1])));
            for &j in &out {
                assert_eq!(owned[usize::from(j)], u32::MAX, "task {j} dealt twice");
                owned[usize::from(j)] = id;
            }
        }
        assert!(owned.iter().all(|&o| o != u32::MAX));
    }

    #[test]
    fn capacity_holds_and_others_fill_the_rest() {
        let t = tasks();
        let scn = Scenario::new(&t, W).unwrap();
        for (cap, own) in [
            (0.5f32, OwnOrder::Nearest),
            (0.5, OwnOrder::Bid),
            (0.05, OwnOrder::Nearest),
        ] {
            let robot = Robot {
                x: 120.0,
                y: 80.0,
                capacity: cap,
            };
            let mut s = DealScratch::<64>::new();
            let mut out = heapless::Vec::<u16, 64>::new();
            let cfg = DealConfig {
                own,
                fill_others: true,
            };
            let load = id_deal(
                &scn,
                &robot,
                &Roster { id: 3, robots: 16 },
                &cfg,
                &mut s,
                &mut out,
            )
            .unwrap();
            let bids: Vec<f32> = t.iter().map(|x| bid(120.0, 80.0, x, 0.5)).collect();
            let sum: f64 = out.iter().map(|&j| f64::from(bids[usize::from(j)])).sum();
            assert!(sum <= f64::from(cap));
            assert!((f64::from(load) - sum).abs() < 1e-6);
            // own tasks come first in the order taken
            let is_own = |j: u16| owner(s.rank()[usize::from(j)], 16) == 3;
            let first_other = out.iter().position(|&j| !is_own(j)).unwrap_or(out.len());
            assert!(out[first_other..].iter().all(|&j| !is_own(j)));
            // every own task that was left out did not fit at its turn; the others are by bid
            let others = &out[first_other..];
            assert!(others
                .windows(2)
                .all(|w| bids[usize::from(w[0])] >= bids[usize::from(w[1])]));
        }
    }

    #[test]
    fn bad_input_is_typed() {
        let t = tasks();
        let scn = Scenario::new(&t, W).unwrap();
        let mut s = DealScratch::<64>::new();
        let mut out = heapless::Vec::<u16, 64>::new();
        let good = Robot {
            x: 1.0,
            y: 1.0,
            capacity: 0.5,
        };
        let cfg = DealConfig::default();
        let err =
            |r: &Robot, ro: Roster, s: &mut DealScratch<64>, out: &mut heapless::Vec<u16, 64>| {
                id_deal(&scn, r, &ro, &cfg, s, out).unwrap_err()
            };
        assert_eq!(
            err(&good, Roster { id: 16, robots: 16 }, &mut s, &mut out),
            IdError::Roster(RosterError::IdOutOfRange { id: 16, robots: 16 })
        );
        assert!(out.is_empty());
        assert_eq!(
            err(&good, Roster { id: 0, robots: 8 }, &mut s, &mut out),
            IdError::Roster(RosterError::SwarmSizeMismatch {
                roster: 8,
                world: 16
            })
        );
        let bad = Robot {
            x: f32::NAN,
            ..good
        };
        assert!(matches!(
            err(&bad, Roster { id: 0, robots: 16 }, &mut s, &mut out),
            IdError::Core(Error::InvalidRobot { .. })
        ));
        let one = World { robots: 1, ..W };
        let scn1 = Scenario::new(&t, one).unwrap();
        assert_eq!(
            id_deal(
                &scn1,
                &good,
                &Roster { id: 0, robots: 1 },
                &cfg,
                &mut s,
                &mut out
            ),
            Err(IdError::Roster(RosterError::TooFewRobots {
                robots: 1,
                needed: 2
            }))
        );
        let mut tiny = DealScratch::<8>::new();
        let mut out8 = heapless::Vec::<u16, 8>::new();
        assert!(matches!(
            id_deal(
                &scn,
                &good,
                &Roster { id: 0, robots: 16 },
                &cfg,
                &mut tiny,
                &mut out8
            ),
            Err(IdError::Core(Error::TooManyTasks { .. }))
        ));
    }
}
