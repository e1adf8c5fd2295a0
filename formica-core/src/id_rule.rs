//! `formica-id`: the learned anonymous rule corrected by the deal's ownership, for robots that
//! know their IDs (docs/ids.md §3b).
//!
//! # Method
//! An anonymous competition model (for the learned model: the density network under its
//! deployed rule) gives every task a knapsack ratio `r_j = (b_j − ĥ_j)/b_j ∈ [0, 1]`: the
//! share of the robot's bid it expects to add over the rest of the swarm. The deal of
//! [`crate::id_deal`] says which tasks are the robot's own. [`IdOwned`] ranks by the corrected
//! score
//!
//! ```text
//! s_j = own · [j is this robot's own in the deal] + floor + anon · r_j + bid · x_j/(1 + x_j)
//!       + free · [j is another robot's] · (1 − p_j)
//! ```
//!
//! (`x_j = b_j·ℓ/R̄`, the normalised bid; `p_j` the share of [`VIRTUAL`] fixed virtual
//! positions from which task j's owner, playing the deal's own part — its own tasks by bid,
//! each if it still fits a capacity equal to this robot's — takes task j) and hands the core's
//! knapsack `ĥ'_j = b_j · (1 − s_j / S)`, `S = own + floor + anon + bid + free > 0`, so the greedy fill's ratio
//! order is the order of `s_j` and its capacity guarantee is unchanged. `own` lifts the
//! robot's own tasks over the others' (`own > anon + bid`: own tasks first, as in `id-deal`),
//! `floor > 0` lets spare capacity go to tasks the anonymous model would leave (`id-deal`'s
//! fill of the others' tasks), `anon` weighs the anonymous model's view of the competition and
//! `bid` the robot's own bid (largest first, as in `id-deal`), `free` how likely the owner is
//! to leave the task. The five scalars are fitted per
//! swarm size on validation scenarios by formica-host's `train --ids` and follow N between two
//! fitted sizes ([`IdCorrection`]: linear in ln N, constant outside). With `own` large,
//! `anon = 0` and `floor, bid > 0` the rule is `id-deal` (own tasks, then the others' tasks,
//! each by bid); with `anon` alone it is the anonymous rule.
//!
//! # Cost
//! [`IdOwned::begin`] adds the deal ([`crate::id_deal::deal_ranks`]: O(T log T) integer
//! comparisons over keys of 8 bytes per task) and the owners' shares `p_j` (`VIRTUAL · T`
//! bids and, per virtual point and owner, an insertion sort of its about T/N tasks; 6 bytes
//! per task) to the inner model's prepare; the rule keeps 3 bytes per task (the ranks and the
//! shares' counts). [`IdOwned`] keeps them in arrays of `T` and the working memory in frames
//! of their own (the deal's ends before the inner prepare, the shares' start after it);
//! [`IdOwnedIn`] over [`DealSlices`] and [`ShareSlices`] keeps everything in the caller's
//! buffers sized at run time (the C interface's scratch), the working memory free for reuse
//! once [`IdOwnedIn::release`] lets go of it;
//! [`CompetitionModel::competing_bid`] adds a handful of f32 operations per task. No
//! allocation, no panic. The correction is f32 arithmetic on the inner model's ĥ, so an int8
//! and a float inner model that agree bit for bit give `formica-id` decisions that agree bit
//! for bit.
//!
//! # Bad input
//! A roster the core refuses ([`Roster::check`] with [`Roster::MIN_ROBOTS`]: ID ≥ N, N < 2, a
//! roster N that differs from the world's) is [`IdError::Roster`] from [`IdOwned::begin`] and
//! [`IdOwned::set_roster`] ([`Error::InvalidParameter`] through
//! [`CompetitionModel::prepare`]); a correction out of range is [`Error::InvalidParameter`].
//! [`decide_or_anonymous`] is the robot's whole decision with its fallback: a refused roster
//! entry makes it decide with the anonymous inner model alone.
//!
//! # From the weight blob
//! A blob exported from a `formica-id` model carries the correction beside the anonymous rule
//! ([`crate::blob::Blob::id_correction`]); [`crate::quant::QuantModel::deployed_id`] builds
//! this rule over the int8 model, and the anonymous `deployed()` of such a blob refuses to
//! decide ([`Error::RosterRequired`]).

use crate::decide::{decide_prepared, Choice, CompetitionModel, Scratch};
use crate::error::{Error, Result};
use crate::id_deal::{owner, DealSlices, DealStore, IdError};
use crate::problem::{Robot, Scenario, World};
use crate::roster::Roster;

/// The correction at one swarm size.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Anchor {
    /// The swarm size N ≥ 2 it was fitted at.
    pub robots: u32,
    /// Bonus of the robot's own tasks, in `[0, IdCorrection::MAX]`.
    pub own: f32,
    /// Score every task gets, in `[0, IdCorrection::MAX]`.
    pub floor: f32,
    /// Weight of the anonymous model's ratio, in `[0, IdCorrection::MAX]`.
    pub anon: f32,
    /// Weight of the normalised bid `x/(1 + x)`, in `[0, IdCorrection::MAX]`.
    pub bid: f32,
    /// Weight of the share of virtual positions from which another robot's task is left by its
    /// owner, in `[0, IdCorrection::MAX]`.
    pub free: f32,
}

impl Anchor {
    /// The largest score, `own + floor + anon + bid`.
    pub fn total(&self) -> f32 {
        self.own + self.floor + self.anon + self.bid + self.free
    }
}

/// The two scalars of `formica-id` as a function of the swarm size N: fitted at two sizes
/// `small.robots ≤ large.robots`, linear in ln N between them, constant outside.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct IdCorrection {
    /// The anchor at the smaller swarm size.
    pub small: Anchor,
    /// The anchor at the larger swarm size.
    pub large: Anchor,
}

impl IdCorrection {
    /// Largest `own` or `floor` accepted.
    pub const MAX: f32 = 16.0;

    /// The same correction at every N.
    pub const fn constant(own: f32, floor: f32, anon: f32, bid: f32, free: f32) -> Self {
        let a = Anchor {
            robots: 2,
            own,
            floor,
            anon,
            bid,
            free,
        };
        Self { small: a, large: a }
    }

    /// Whether both anchors have N ≥ 2 in order, scalars in `[0, MAX]` and a positive total.
    pub fn is_valid(&self) -> bool {
        let ok = |a: &Anchor| {
            let range = |v: f32| (0.0..=Self::MAX).contains(&v);
            a.robots >= Roster::MIN_ROBOTS
                && range(a.own)
                && range(a.floor)
                && range(a.anon)
                && range(a.bid)
                && range(a.free)
                && a.total() > 0.0
        };
        ok(&self.small) && ok(&self.large) && self.small.robots <= self.large.robots
    }

    /// The scalars at swarm size `n` (`robots` is `n`).
    ///
    /// ```
    /// use formica_core::id_rule::{Anchor, IdCorrection};
    /// let c = IdCorrection {
    ///     small: Anchor { robots: 16, own: 2.0, floor: 0.2, anon: 0.0, bid: 1.0, free: 0.5 },
    ///     large: Anchor { robots: 64, own: 0.0, floor: 0.0, anon: 1.0, bid: 0.0, free: 0.0 },
    /// };
    /// assert_eq!(c.at(16).own, 2.0);
    /// assert_eq!(c.at(8).floor, 0.2);
    /// assert_eq!(c.at(256).anon, 1.0);
    /// assert!((c.at(32).own - 1.0).abs() < 1e-5);
    /// ```
    pub fn at(&self, n: u32) -> Anchor {
        let (a, b) = (&self.small, &self.large);
        if n <= a.robots || a.robots >= b.robots {
            return Anchor { robots: n, ..*a };
        }
        if n >= b.robots {
            return Anchor { robots: n, ..*b };
        }
        let la = libm::logf(a.robots as f32);
        let t = (libm::logf(n as f32) - la) / (libm::logf(b.robots as f32) - la);
        let t = crate::float::min(crate::float::max(t, 0.0), 1.0);
        let mix = |x: f32, y: f32| x + t * (y - x);
        Anchor {
            robots: n,
            own: mix(a.own, b.own),
            floor: mix(a.floor, b.floor),
            anon: mix(a.anon, b.anon),
            bid: mix(a.bid, b.bid),
            free: mix(a.free, b.free),
        }
    }
}

/// An anonymous competition model corrected by the deal's ownership (module header), over at
/// most `T` tasks.
pub type IdOwned<M, const T: usize> = IdOwnedIn<M, [u16; T], [u8; T]>;

/// [`IdOwned`] with the deal's ranks in a [`DealStore`] and the owners' shares in a
/// [`ShareStore`].
#[derive(Debug, Clone)]
pub struct IdOwnedIn<M, D, S> {
    /// The anonymous model.
    pub inner: M,
    /// The fitted correction.
    pub correction: IdCorrection,
    roster: Roster,
    world: Option<World>,
    now: Anchor,
    /// The deal's rank of every task ([`DealStore::ranks`]).
    deal: D,
    /// The capacity this robot assumes of every other robot (its own, by default 0: set it
    /// with [`IdOwned::assume_capacity`] before [`IdOwned::begin`]).
    capacity: f32,
    /// The last [`IdOwned::begin`] refused the roster entry: the rule answers as the inner
    /// model (the robot's fallback, [`decide_or_anonymous`]).
    anonymous: bool,
    /// The owners' shares ([`ShareStore::left`]).
    shares: S,
}

/// Where a rule keeps the owners' shares `p_j` (counts out of [`VIRTUAL`]), and the working
/// memory that computes them: a `[u8; T]` (the work in a frame of its own) or [`ShareSlices`].
pub trait ShareStore {
    /// The counts of the last [`ShareStore::shares`], one a task.
    fn left(&self) -> &[u8];
    /// Tasks the store holds.
    fn capacity(&self) -> usize;
    /// The owners' shares for `scn` under the deal's `rank`, each owner with `capacity`.
    fn shares(&mut self, scn: &Scenario<'_>, rank: &[u16], capacity: f32);
    /// Lets go of the working memory (the counts stay): a caller may then reuse it.
    fn release(&mut self) {}
}

impl<const T: usize> ShareStore for [u8; T] {
    fn left(&self) -> &[u8] {
        self
    }
    fn capacity(&self) -> usize {
        T
    }
    /// Its buffers (6 bytes a task) live in this frame alone.
    #[inline(never)]
    fn shares(&mut self, scn: &Scenario<'_>, rank: &[u16], capacity: f32) {
        let mut order = [0u16; T];
        let mut vbids = [0.0f32; T];
        owner_shares(scn, rank, capacity, self, &mut order, &mut vbids);
    }
}

/// The owners' shares and their working memory in the caller's buffers (7 bytes a task):
/// [`ShareStore`] for a task count known at run time.
#[derive(Debug, Default)]
pub struct ShareSlices<'a> {
    /// The counts, one a task.
    pub left: &'a mut [u8],
    /// Working memory, one a task; emptied by [`ShareStore::release`].
    pub order: &'a mut [u16],
    /// Working memory, one a task; emptied by [`ShareStore::release`].
    pub bids: &'a mut [f32],
}

impl ShareStore for ShareSlices<'_> {
    fn left(&self) -> &[u8] {
        self.left
    }
    fn capacity(&self) -> usize {
        self.left.len().min(self.order.len()).min(self.bids.len())
    }
    fn shares(&mut self, scn: &Scenario<'_>, rank: &[u16], capacity: f32) {
        owner_shares(scn, rank, capacity, self.left, self.order, self.bids);
    }
    fn release(&mut self) {
        self.order = &mut [];
        self.bids = &mut [];
    }
}

/// [`IdOwnedIn`] over the caller's buffers.
pub type IdOwnedSlices<'a, M> = IdOwnedIn<M, DealSlices<'a>, ShareSlices<'a>>;

/// Virtual positions of the owners' shares `p_j` (module header).
pub const VIRTUAL: usize = 16;

/// Most tasks per owner the shares look at (the owner's first, by rank).
pub const OWNER_MAX: usize = 64;

/// Virtual position `m` of [`VIRTUAL`] in a `w × h` workspace: `x = (m + ½)/M · w`, `y` the
/// base-2 radical inverse of `m` (shifted by 1/(2M)) times `h`.
fn virtual_point(m: usize, w: f32, h: f32) -> (f32, f32) {
    let mut r = 0.0f32;
    let mut f = 0.5f32;
    let mut k = m;
    while k > 0 {
        if k & 1 == 1 {
            r += f;
        }
        f *= 0.5;
        k >>= 1;
    }
    let inv = 1.0 / VIRTUAL as f32;
    ((m as f32 + 0.5) * inv * w, (r + 0.5 * inv) * h)
}

/// The owners' shares `p_j` as counts out of [`VIRTUAL`] in `left` (module header), each
/// owner filling with `capacity`; `order` and `vbids` are working memory. Every buffer holds
/// at least the scenario's tasks (checked by [`IdOwnedIn::begin`]).
fn owner_shares(
    scn: &Scenario<'_>,
    rank: &[u16],
    capacity: f32,
    left: &mut [u8],
    order: &mut [u16],
    vbids: &mut [f32],
) {
    let n = scn.len();
    let w = scn.world();
    let robots = w.robots.max(1) as usize;
    // task index by rank, and the bids from one virtual position
    for (j, &r) in rank.iter().enumerate().take(n) {
        if let Some(slot) = order.get_mut(usize::from(r)) {
            *slot = j as u16;
        }
    }
    for c in left.iter_mut() {
        *c = 0;
    }
    // an owner's first OWNER_MAX tasks by rank (T/N: 4 at the small preset, 16 at the large)
    let mut own = [0u16; OWNER_MAX];
    for m in 0..VIRTUAL {
        let (px, py) = virtual_point(m, w.width, w.height);
        for (b, t) in vbids.iter_mut().zip(scn.tasks().iter()) {
            *b = crate::bids::bid(px, py, t, w.eps);
        }
        for o in 0..robots.min(n) {
            // the owner's tasks (ranks o, o + N, …), by bid (insertion sort, ties by index)
            let mut k = 0usize;
            let mut r = o;
            while r < n && k < own.len() {
                let j = order.get(r).copied().unwrap_or(0);
                let bj = vbids.get(usize::from(j)).copied().unwrap_or(0.0);
                let mut i = k;
                while i > 0 {
                    let prev = own.get(i - 1).copied().unwrap_or(0);
                    let bp = vbids.get(usize::from(prev)).copied().unwrap_or(0.0);
                    if bp > bj || (bp == bj && prev < j) {
                        break;
                    }
                    if let Some(slot) = own.get_mut(i) {
                        *slot = prev;
                    }
                    i -= 1;
                }
                if let Some(slot) = own.get_mut(i) {
                    *slot = j;
                }
                k += 1;
                r += robots;
            }
            let mut load = 0.0f32;
            for &j in own.iter().take(k) {
                let bj = vbids.get(usize::from(j)).copied().unwrap_or(0.0);
                if load + bj <= capacity {
                    load += bj;
                    if let Some(c) = left.get_mut(usize::from(j)) {
                        *c += 1;
                    }
                }
            }
        }
    }
}

impl<M, const T: usize> IdOwnedIn<M, [u16; T], [u8; T]> {
    /// The rule for the robot with roster entry `roster` (checked in [`IdOwnedIn::begin`]).
    pub const fn new(inner: M, correction: IdCorrection, roster: Roster) -> Self {
        Self::with_store(inner, correction, roster, [0; T], [0; T])
    }
}

impl<M, D, S> IdOwnedIn<M, D, S> {
    /// The rule for the robot with roster entry `roster` (checked in [`IdOwnedIn::begin`]),
    /// the deal's ranks in `deal` and the owners' shares in `shares`.
    pub const fn with_store(
        inner: M,
        correction: IdCorrection,
        roster: Roster,
        deal: D,
        shares: S,
    ) -> Self {
        Self {
            inner,
            correction,
            roster,
            world: None,
            now: Anchor {
                robots: 0,
                own: 0.0,
                floor: 0.0,
                anon: 0.0,
                bid: 0.0,
                free: 0.0,
            },
            deal,
            capacity: 0.0,
            anonymous: false,
            shares,
        }
    }
}

impl<M: CompetitionModel, D: DealStore, S: ShareStore> IdOwnedIn<M, D, S> {
    /// The capacity this robot assumes of the other robots for the shares `p_j` (its own
    /// capacity: the presets give every robot the same). Not finite or negative: 0.
    pub fn assume_capacity(&mut self, capacity: f32) {
        self.capacity = if capacity.is_finite() && capacity > 0.0 {
            capacity
        } else {
            0.0
        };
    }

    /// The roster entry in use.
    pub fn roster(&self) -> Roster {
        self.roster
    }

    /// Takes roster entry `roster` for the next scenario, checked by [`Self::begin`] (a robot
    /// whose ID or N arrives with each task list; [`Self::set_roster`] switches on a scenario
    /// already prepared).
    pub fn use_roster(&mut self, roster: Roster) {
        self.roster = roster;
        self.world = None;
    }

    /// Prepares the inner model and the deal for `scn` and checks the roster against it.
    ///
    /// # Errors
    /// [`IdError::Core`]: [`Error::InvalidParameter`] for a correction out of range, the
    /// inner model's error, [`Error::TooManyTasks`] for more than `T` tasks;
    /// [`IdError::Roster`] for a roster the core refuses: the rule is then prepared as the
    /// inner model alone (its [`CompetitionModel::competing_bid`] is the inner model's: the
    /// robot's fallback, [`decide_or_anonymous`]). After an [`IdError::Core`] the rule must
    /// not be used for `scn` (the robot keeps its previous decision).
    pub fn begin(&mut self, scn: &Scenario<'_>) -> core::result::Result<(), IdError> {
        self.world = None;
        if !self.correction.is_valid() {
            return Err(IdError::Core(Error::InvalidParameter));
        }
        self.deal.deal(scn)?;
        if scn.len() > self.shares.capacity() {
            return Err(IdError::Core(Error::TooManyTasks {
                tasks: scn.len(),
                capacity: self.shares.capacity(),
            }));
        }
        self.inner.prepare(scn)?;
        let now = self.correction.at(scn.world().robots);
        if now.total().partial_cmp(&0.0) != Some(core::cmp::Ordering::Greater) {
            return Err(IdError::Core(Error::InvalidParameter));
        }
        self.now = now;
        if now.free > 0.0 {
            self.shares.shares(scn, self.deal.ranks(), self.capacity);
        }
        self.world = Some(*scn.world());
        let checked = self.set_roster(self.roster);
        self.anonymous = checked.is_err();
        checked
    }

    /// Switches to another robot's roster entry on the prepared scenario (the deal and the
    /// inner model's prepare are shared by every robot).
    ///
    /// # Errors
    /// [`IdError::Roster`] for a roster the core refuses (the previous one is kept), and
    /// [`IdError::Core`] ([`Error::InvalidParameter`]) before a successful [`Self::begin`].
    pub fn set_roster(&mut self, roster: Roster) -> core::result::Result<(), IdError> {
        let world = self.world.ok_or(IdError::Core(Error::InvalidParameter))?;
        roster.check(&world, Roster::MIN_ROBOTS)?;
        self.roster = roster;
        self.anonymous = false;
        Ok(())
    }

    /// Lets go of the stores' working memory after [`Self::begin`] (the ranks and the shares'
    /// counts stay): the caller may reuse it, e.g. as the decision's scratch.
    pub fn release(&mut self) {
        self.deal.release();
        self.shares.release();
    }

    /// Whether task `j` is this robot's own in the prepared deal.
    pub fn is_own(&self, j: usize) -> bool {
        self.deal
            .ranks()
            .get(j)
            .is_some_and(|&r| owner(r, self.roster.robots) == self.roster.id)
    }
}

impl<M: CompetitionModel, D: DealStore, S: ShareStore> CompetitionModel for IdOwnedIn<M, D, S> {
    /// [`IdOwned::begin`], with every refusal as a core [`Error`] (a refused roster is
    /// [`Error::InvalidParameter`]).
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        self.begin(scn).map_err(|e| match e {
            IdError::Core(c) => c,
            IdError::Roster(_) => Error::InvalidParameter,
        })
    }

    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        let h = self.inner.competing_bid(scn, j, robot, bid);
        if self.anonymous || bid.is_nan() || bid <= 0.0 {
            return h;
        }
        let r = if h.is_nan() {
            0.0
        } else {
            crate::float::min(crate::float::max(1.0 - h / bid, 0.0), 1.0)
        };
        let a = &self.now;
        let x = bid * scn.to_normalised();
        let x = if x.is_nan() {
            0.0
        } else {
            crate::float::min(x, f32::MAX)
        };
        let bonus = if self.is_own(j) { a.own } else { 0.0 };
        let left = if bonus == 0.0 && a.free > 0.0 {
            let taken = self.shares.left().get(j).copied().unwrap_or(0);
            a.free * (1.0 - f32::from(taken) * (1.0 / VIRTUAL as f32))
        } else {
            0.0
        };
        let s = bonus + a.floor + a.anon * r + a.bid * (x / (1.0 + x)) + left;
        bid * (1.0 - s / a.total())
    }
}

/// Which rule decided in [`decide_or_anonymous`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decided {
    /// `formica-id`, with the robot's roster entry.
    Id,
    /// The anonymous inner model alone, because the core refused the roster entry (why).
    Anonymous(crate::roster::RosterError),
}

/// One robot's decision with `formica-id`, and the robot's fallback: with a roster entry the
/// core refuses (ID ≥ N, N < 2, a roster N that differs from the world's) the robot decides
/// with the anonymous inner model alone (for a weight blob: the anonymous rule it was
/// exported with) and keeps working. The robot assumes its own capacity of the others
/// ([`IdOwned::assume_capacity`]).
///
/// # Errors
/// The core's refusal of the scenario, the robot or the correction ([`IdError::Core`]'s
/// error); the choice is then not usable (keep the previous one).
pub fn decide_or_anonymous<M: CompetitionModel, D: DealStore, S: ShareStore, const C: usize>(
    scn: &Scenario<'_>,
    robot: &Robot,
    rule: &mut IdOwnedIn<M, D, S>,
    scratch: &mut Scratch<C>,
    out: &mut Choice<C>,
) -> Result<Decided> {
    rule.assume_capacity(robot.capacity);
    match rule.begin(scn) {
        Ok(()) => {
            decide_prepared(scn, robot, &*rule, scratch, out)?;
            Ok(Decided::Id)
        }
        Err(IdError::Roster(why)) => {
            // prepared, answering as the inner model: one decision path for both rules
            decide_prepared(scn, robot, &*rule, scratch, out)?;
            Ok(Decided::Anonymous(why))
        }
        Err(IdError::Core(e)) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::decide::{decide, Greedy};
    use crate::id_deal::{id_deal, DealConfig};
    use crate::problem::Task;
    use crate::roster::RosterError;

    fn world(robots: u32) -> World {
        World {
            width: 10.0,
            height: 10.0,
            robots,
            eps: 0.5,
        }
    }

    fn tasks() -> [Task; 16] {
        let mut t = [Task {
            x: 0.0,
            y: 0.0,
            reward: 1.0,
        }; 16];
        let mut s = 12345u32;
        for task in t.iter_mut() {
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            task.x = (s >> 16) as f32 % 10.0;
            s = s.wrapping_mul(1_103_515_245).wrapping_add(12345);
            task.y = (s >> 16) as f32 % 10.0;
            task.reward = 0.5 + ((s >> 8) % 100) as f32 / 100.0;
        }
        t
    }

    #[test]
    fn own_tasks_are_the_deals() {
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let mut m = IdOwned::<_, 16>::new(
            Greedy,
            IdCorrection::constant(1.0, 0.0, 1.0, 0.0, 0.0),
            Roster { id: 1, robots: 4 },
        );
        m.begin(&scn).unwrap();
        let mut count = [0usize; 4];
        for id in 0..4 {
            m.set_roster(Roster { id, robots: 4 }).unwrap();
            for j in 0..t.len() {
                if m.is_own(j) {
                    count[id as usize] += 1;
                }
            }
        }
        assert_eq!(count, [4, 4, 4, 4]);
    }

    #[test]
    fn large_own_bonus_puts_own_tasks_first() {
        // greedy inner (r = 1 everywhere) and own ≥ 1: the robot's own tasks come first, the
        // same own tasks as id-deal's, then (floor > 0) the others' tasks while they fit
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let robot = Robot {
            x: 3.0,
            y: 7.0,
            capacity: 2.5,
        };
        for id in 0..4 {
            let roster = Roster { id, robots: 4 };
            let mut m = IdOwned::<_, 16>::new(
                Greedy,
                IdCorrection::constant(2.0, 0.5, 0.0, 0.1, 0.0),
                roster,
            );
            m.prepare(&scn).unwrap();
            let mut scratch = Scratch::<16>::new();
            let mut out = Choice::<16>::new();
            decide_prepared(&scn, &robot, &m, &mut scratch, &mut out).unwrap();
            let mut ds = crate::id_deal::DealScratch::<16>::new();
            let mut deal = heapless::Vec::<u16, 16>::new();
            id_deal(
                &scn,
                &robot,
                &roster,
                &DealConfig::default(),
                &mut ds,
                &mut deal,
            )
            .unwrap();
            let own_in_deal: heapless::Vec<u16, 16> = deal
                .iter()
                .copied()
                .filter(|&j| m.is_own(usize::from(j)))
                .collect();
            let first: heapless::Vec<u16, 16> =
                out.iter().copied().take(own_in_deal.len()).collect();
            let (mut a, mut b) = (first.clone(), own_in_deal.clone());
            a.sort_unstable();
            b.sort_unstable();
            assert_eq!(a, b, "robot {id}");
            assert!(
                out.len() > own_in_deal.len(),
                "robot {id} fills with others' tasks"
            );
            let load: f32 = out
                .iter()
                .map(|&j| crate::bids::bid(robot.x, robot.y, &t[usize::from(j)], 0.5))
                .sum();
            assert!(load <= robot.capacity * (1.0 + 1e-6));
        }
    }

    #[test]
    fn owner_shares_follow_the_capacity() {
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let c = IdCorrection::constant(1.0, 0.0, 0.0, 0.1, 1.0);
        let mut m = IdOwned::<_, 16>::new(Greedy, c, Roster { id: 0, robots: 4 });
        m.assume_capacity(1e9);
        m.begin(&scn).unwrap();
        assert!(m.shares.iter().all(|&c| usize::from(c) == VIRTUAL));
        m.assume_capacity(0.0);
        m.begin(&scn).unwrap();
        assert!(m.shares.iter().all(|&c| c == 0));
        m.assume_capacity(1.0);
        m.begin(&scn).unwrap();
        let total: usize = m.shares.iter().map(|&c| usize::from(c)).sum();
        assert!(total > 0 && total < VIRTUAL * t.len());
        // the same shares from another robot's roster entry: they depend on the tasks only
        let before = m.shares;
        m.set_roster(Roster { id: 3, robots: 4 }).unwrap();
        m.begin(&scn).unwrap();
        assert_eq!(m.shares, before);
        for k in 0..VIRTUAL {
            let (x, y) = virtual_point(k, 10.0, 10.0);
            assert!((0.0..10.0).contains(&x) && (0.0..10.0).contains(&y));
        }
    }

    #[test]
    fn slices_decide_as_arrays() {
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let c = IdCorrection::constant(1.0, 0.05, 0.0, 0.1, 0.5);
        for id in 0..4 {
            let roster = Roster { id, robots: 4 };
            let robot = Robot {
                x: 2.0 + id as f32,
                y: 3.0,
                capacity: 1.0,
            };
            let mut arrays = IdOwned::<_, 16>::new(Greedy, c, roster);
            arrays.assume_capacity(robot.capacity);
            arrays.begin(&scn).unwrap();
            let (mut rank, mut keys, mut left, mut order, mut bids) =
                ([0u16; 16], [7u64; 16], [9u8; 16], [3u16; 16], [1.0f32; 16]);
            let mut slices = IdOwnedSlices::with_store(
                Greedy,
                c,
                roster,
                DealSlices {
                    rank: &mut rank,
                    keys: &mut keys,
                },
                ShareSlices {
                    left: &mut left,
                    order: &mut order,
                    bids: &mut bids,
                },
            );
            slices.assume_capacity(robot.capacity);
            slices.begin(&scn).unwrap();
            slices.release();
            assert!(slices.deal.keys.is_empty() && slices.shares.bids.is_empty());
            assert_eq!(slices.shares.left(), &arrays.shares[..]);
            assert_eq!(slices.deal.ranks(), &arrays.deal[..]);
            for (j, task) in t.iter().enumerate() {
                let b = crate::bids::bid(robot.x, robot.y, task, 0.5);
                assert_eq!(
                    slices.competing_bid(&scn, j, &robot, b).to_bits(),
                    arrays.competing_bid(&scn, j, &robot, b).to_bits()
                );
                assert_eq!(slices.is_own(j), arrays.is_own(j));
            }
        }
    }

    #[test]
    fn short_slices_are_a_typed_error() {
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let c = IdCorrection::constant(1.0, 0.05, 0.0, 0.1, 0.5);
        let (mut rank, mut keys, mut more, mut left, mut order, mut bids) = (
            [0u16; 16],
            [0u64; 8],
            [0u64; 16],
            [0u8; 15],
            [0u16; 16],
            [0.0f32; 16],
        );
        let mut short = IdOwnedSlices::with_store(
            Greedy,
            c,
            Roster { id: 0, robots: 4 },
            DealSlices {
                rank: &mut rank,
                keys: &mut keys,
            },
            ShareSlices {
                left: &mut left,
                order: &mut order,
                bids: &mut bids,
            },
        );
        let too_many = |capacity| {
            Err(IdError::Core(Error::TooManyTasks {
                tasks: 16,
                capacity,
            }))
        };
        assert_eq!(short.begin(&scn), too_many(8));
        short.deal.keys = &mut more;
        assert_eq!(short.begin(&scn), too_many(15));
    }

    #[test]
    fn zero_correction_is_the_inner_order() {
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let robot = Robot {
            x: 5.0,
            y: 1.0,
            capacity: 1.5,
        };
        let mut m = IdOwned::<_, 16>::new(
            Greedy,
            IdCorrection::constant(0.0, 0.0, 1.0, 0.0, 0.0),
            Roster { id: 0, robots: 4 },
        );
        m.prepare(&scn).unwrap();
        let (mut s1, mut s2) = (Scratch::<16>::new(), Scratch::<16>::new());
        let (mut o1, mut o2) = (Choice::<16>::new(), Choice::<16>::new());
        decide_prepared(&scn, &robot, &m, &mut s1, &mut o1).unwrap();
        decide_prepared(&scn, &robot, &Greedy, &mut s2, &mut o2).unwrap();
        assert_eq!(o1.as_slice(), o2.as_slice());
    }

    #[test]
    fn a_refused_roster_decides_as_the_inner_model() {
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let robot = Robot {
            x: 5.0,
            y: 1.0,
            capacity: 1.5,
        };
        let c = IdCorrection::constant(1.0, 0.1, 0.0, 1.0, 0.0);
        let mut m = IdOwned::<_, 16>::new(Greedy, c, Roster { id: 0, robots: 4 });
        let (mut s, mut o) = (Scratch::<16>::new(), Choice::<16>::new());
        let (mut gs, mut go) = (Scratch::<16>::new(), Choice::<16>::new());
        decide(&scn, &robot, &mut Greedy, &mut gs, &mut go).unwrap();
        for id in 0..4 {
            // a good entry: formica-id, own tasks first (greedy's ĥ = 0 everywhere)
            m.use_roster(Roster { id, robots: 4 });
            assert_eq!(
                decide_or_anonymous(&scn, &robot, &mut m, &mut s, &mut o),
                Ok(Decided::Id)
            );
            let first = o.as_slice().first().copied().unwrap();
            assert!(m.is_own(usize::from(first)));
            // an ID ≥ N: the inner model's decision and ĥ
            m.use_roster(Roster {
                id: 4 + id,
                robots: 4,
            });
            assert_eq!(
                decide_or_anonymous(&scn, &robot, &mut m, &mut s, &mut o),
                Ok(Decided::Anonymous(RosterError::IdOutOfRange {
                    id: 4 + id,
                    robots: 4
                }))
            );
            assert_eq!(o.as_slice(), go.as_slice());
            for (j, &b) in s.bids().iter().enumerate().take(scn.len()) {
                assert_eq!(m.competing_bid(&scn, j, &robot, b), 0.0);
            }
        }
    }

    #[test]
    fn bad_rosters_and_corrections_are_typed_errors() {
        let t = tasks();
        let scn = Scenario::new(&t, world(4)).unwrap();
        let c = IdCorrection::constant(1.0, 0.1, 1.0, 0.0, 0.0);
        let mut m = IdOwned::<_, 16>::new(Greedy, c, Roster { id: 4, robots: 4 });
        assert_eq!(
            m.begin(&scn),
            Err(IdError::Roster(RosterError::IdOutOfRange {
                id: 4,
                robots: 4
            }))
        );
        assert_eq!(m.prepare(&scn), Err(Error::InvalidParameter));
        let mut m = IdOwned::<_, 16>::new(Greedy, c, Roster { id: 0, robots: 5 });
        assert!(matches!(
            m.begin(&scn),
            Err(IdError::Roster(RosterError::SwarmSizeMismatch { .. }))
        ));
        let one = Scenario::new(&t, world(1)).unwrap();
        let mut m = IdOwned::<_, 16>::new(Greedy, c, Roster { id: 0, robots: 1 });
        assert!(matches!(
            m.begin(&one),
            Err(IdError::Roster(RosterError::TooFewRobots { .. }))
        ));
        // set_roster before begin, and a refused switch keeps the previous entry
        let mut m = IdOwned::<_, 16>::new(Greedy, c, Roster { id: 0, robots: 4 });
        assert_eq!(
            m.set_roster(Roster { id: 1, robots: 4 }),
            Err(IdError::Core(Error::InvalidParameter))
        );
        m.begin(&scn).unwrap();
        assert!(m.set_roster(Roster { id: 9, robots: 4 }).is_err());
        assert_eq!(m.roster(), Roster { id: 0, robots: 4 });
        // use_roster takes any entry and un-prepares: begin checks it
        m.use_roster(Roster { id: 9, robots: 4 });
        assert_eq!(
            m.set_roster(Roster { id: 1, robots: 4 }),
            Err(IdError::Core(Error::InvalidParameter))
        );
        assert!(matches!(m.begin(&scn), Err(IdError::Roster(_))));
        m.use_roster(Roster { id: 3, robots: 4 });
        m.begin(&scn).unwrap();
        assert_eq!(m.roster(), Roster { id: 3, robots: 4 });
        for bad in [
            IdCorrection::constant(-1.0, 0.0, 1.0, 0.0, 0.0),
            IdCorrection::constant(0.0, f32::NAN, 1.0, 0.0, 0.0),
            IdCorrection::constant(17.0, 0.0, 1.0, 0.0, 0.0),
            IdCorrection::constant(0.0, 0.0, 0.0, 0.0, 0.0),
        ] {
            let mut m = IdOwned::<_, 16>::new(Greedy, bad, Roster { id: 0, robots: 4 });
            assert_eq!(m.begin(&scn), Err(IdError::Core(Error::InvalidParameter)));
        }
        let mut few = IdOwned::<_, 8>::new(Greedy, c, Roster { id: 0, robots: 4 });
        assert!(matches!(
            few.begin(&scn),
            Err(IdError::Core(Error::TooManyTasks { .. }))
        ));
    }
}
