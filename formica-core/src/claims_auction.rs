//! The auction a robot can compute from the claims it heard (issue 17, docs/network.md):
//! where each sender is ([`locate`]), and its own share of the sequential greedy auction
//! among the robots it located ([`auction_share`]).
//!
//! A claim `(j, b)` of the claims protocol ([`crate::claims`]) is the sender's bid
//! `b = R_j / (d + ε)` on task j, so it puts the sender at distance `R_j / b − ε` of task
//! j. Three claims on tasks that are not on one line fix the sender's position: [`locate`]
//! solves the circles by least squares and refines them by Gauss–Newton, in f64, and refuses
//! a message whose claims no position explains. Every receiver of a message runs the same
//! arithmetic on the same bytes, so every receiver places the sender at the same point
//! (rounded to [`GRID`] so that two messages of one robot give one point), and so does the
//! sender itself on its own message.
//!
//! With the positions of the robots it heard, a robot knows their bids on every task, and
//! (capacities being equal across the swarm, or known) it can run the sequential greedy
//! auction among them (SPEC.md: the `auction` baseline: the highest remaining bid whose task
//! is free and whose robot still has room, ties to the lower robot and then the lower task)
//! and execute its own share. Robots that located the same senders compute the same auction,
//! so on a radio that delivered every message the swarm executes the auction's allocation
//! after one round. The caller decides when it heard enough for this to pay
//! (`formica-host`'s `formica-claims`).
//!
//! [`auction_share`] walks the robots' bid lists (each sorted by bid, [`bid_list`]) with a
//! binary heap of the robots' next pairs: O(Σ list lengths · log n) time, stopping when
//! the robot's own list is done, with caller-owned scratch ([`ShareScratch`]); no
//! allocation, no panic.

use crate::claims::{CLAIM_BYTES, COMPLETE, HEADER_BYTES, POSITION_BYTES};
use crate::{Scenario, Task};
use core::fmt;

/// The grid a located position is rounded to (world units): 1/16.
pub const GRID: f64 = 1.0 / 16.0;

/// The largest distance residual [`locate`] accepts, relative to `1 + r` for a circle of
/// radius r (the bids are f32: about 10⁻⁷ of the distance).
pub const LOCATE_TOLERANCE: f64 = 1e-4;

/// Why [`auction_share`] could not run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ShareError {
    /// A scratch slice is shorter than the robots or the tasks it must hold.
    Scratch,
    /// The robot's own index is not one of the robots of the auction.
    Me,
    /// The swarm is empty or larger than the robots a [`Located`] holds, or the robot's
    /// index is not below its size.
    Robots,
}

impl fmt::Display for ShareError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            ShareError::Scratch => "auction scratch shorter than the robots or tasks",
            ShareError::Me => "the robot is not among the auction's robots",
            ShareError::Robots => "swarm size or robot index outside what this state holds",
        })
    }
}

impl core::error::Error for ShareError {}

/// The claims of a message: `(task, bid)` pairs, those naming a task of `tasks` only.
fn claims_of<'m>(msg: &'m [u8], tasks: &'m [Task]) -> impl Iterator<Item = (&'m Task, f64)> + 'm {
    let n = msg
        .get(2)
        .map_or(0, |&c| usize::from(c & !COMPLETE))
        .min(msg.len().saturating_sub(HEADER_BYTES) / CLAIM_BYTES);
    (0..n).filter_map(move |k| {
        let at = HEADER_BYTES + k * CLAIM_BYTES;
        let c = msg.get(at..at + CLAIM_BYTES)?;
        let (&t0, &t1, &b0, &b1, &b2, &b3) = (
            c.first()?,
            c.get(1)?,
            c.get(2)?,
            c.get(3)?,
            c.get(4)?,
            c.get(5)?,
        );
        let j = usize::from(u16::from_le_bytes([t0, t1]));
        let b = f32::from_bits(u32::from_le_bytes([b0, b1, b2, b3]));
        let task = tasks.get(j)?;
        (b.is_finite() && b > 0.0).then_some((task, f64::from(b)))
    })
}

/// Scratch of [`locate`] for `t` tasks: each slice at least `t` entries.
#[derive(Debug)]
pub struct LocateScratch<'a> {
    /// A candidate position's bid row.
    pub bids: &'a mut [f32],
    /// The knapsack's order.
    pub order: &'a mut [u16],
    /// The knapsack's decision.
    pub decision: &'a mut [u16],
}

/// Where the sender of claim message `msg` (wire format of [`crate::claims`]) is, from its
/// claims on the tasks of `scn` (module header). A message with the position trailer
/// ([`crate::claims::Claims::position`]) says it: that point, if it lies in the workspace.
/// Else the point is rounded to [`GRID`]. Three claims or more
/// on tasks not (nearly) on one line: the least-squares point, if it explains every claim
/// within [`LOCATE_TOLERANCE`]. Two claims leave the two crossings of their circles: the
/// one at which a robot of capacity `capacity` would have claimed exactly the listed tasks
/// (its knapsack by bid, greedy's decision; a message with the complete flag only), if just
/// one does. `None` otherwise (fewer claims, collinear tasks, claims no point explains, or
/// two claims that do not tell the crossings apart).
///
/// # Examples
/// ```
/// use formica_core::{bids::bid, claims::Claims, claims_auction::{locate, LocateScratch}, Scenario, Task, World};
/// let tasks = [
///     Task { x: 0.0, y: 0.0, reward: 1.0 },
///     Task { x: 10.0, y: 0.0, reward: 1.0 },
///     Task { x: 0.0, y: 10.0, reward: 1.0 },
/// ];
/// let world = World { width: 10.0, height: 10.0, robots: 2, eps: 0.5 };
/// let scn = Scenario::new(&tasks, world)?;
/// let bids: Vec<f32> = tasks.iter().map(|t| bid(3.0, 4.0, t, 0.5)).collect();
/// let mut c = Claims::<3>::new(1, 2, 3, 10.0).unwrap();
/// c.start(&[0, 1, 2], &bids).unwrap();
/// let mut buf = [0u8; 60];
/// let n = c.encode(&bids, &bids, &mut buf);
/// let (mut b, mut o, mut d) = ([0.0; 3], [0; 3], [0; 3]);
/// let mut s = LocateScratch { bids: &mut b, order: &mut o, decision: &mut d };
/// assert_eq!(locate(&buf[..n], &scn, 10.0, &mut s), Some((3.0, 4.0)));
/// # Ok::<(), formica_core::Error>(())
/// ```
pub fn locate(
    msg: &[u8],
    scn: &Scenario<'_>,
    capacity: f32,
    scratch: &mut LocateScratch<'_>,
) -> Option<(f32, f32)> {
    let tasks = scn.tasks();
    let eps = f64::from(scn.world().eps);
    let circle = |t: &Task, b: f64| {
        (
            f64::from(t.x),
            f64::from(t.y),
            f64::from(t.reward) / b - eps,
        )
    };
    let snap = |v: f64| (libm::round(v / GRID) * GRID) as f32;
    let n = msg.get(2).map_or(0, |&c| usize::from(c & !COMPLETE));
    let claims_end = HEADER_BYTES + n * CLAIM_BYTES;
    if msg.len() == claims_end + POSITION_BYTES {
        let w = scn.world();
        return crate::claims::position_at(msg, claims_end)
            .filter(|&(x, y)| (0.0..=w.width).contains(&x) && (0.0..=w.height).contains(&y));
    }
    let count = claims_of(msg, tasks).count();
    if count == 2 {
        return locate_two(msg, scn, capacity, scratch);
    }
    let mut it = claims_of(msg, tasks);
    let (t0, b0) = it.next()?;
    let (x0, y0, r0) = circle(t0, b0);
    // the circles minus the first: 2(x_k − x_0)·x + 2(y_k − y_0)·y = c_k, relative to task 0
    let (mut aa, mut ab, mut bb, mut ac, mut bc) = (0.0f64, 0.0, 0.0, 0.0, 0.0);
    for (t, b) in it {
        let (x, y, r) = circle(t, b);
        let (dx, dy) = (x - x0, y - y0);
        let (a, bcoef) = (2.0 * dx, 2.0 * dy);
        let c = r0 * r0 - r * r + dx * dx + dy * dy;
        aa += a * a;
        ab += a * bcoef;
        bb += bcoef * bcoef;
        ac += a * c;
        bc += bcoef * c;
    }
    if count < 3 {
        return None;
    }
    let det = aa * bb - ab * ab;
    let scale = (aa + bb) * (aa + bb);
    if det.is_nan() || det <= 1e-6 * scale {
        return None; // the tasks are (nearly) collinear
    }
    let (mut px, mut py) = ((bb * ac - ab * bc) / det, (aa * bc - ab * ac) / det);
    px += x0;
    py += y0;
    // Gauss–Newton on |p − t_k| − r_k
    for _ in 0..3 {
        let (mut jj_aa, mut jj_ab, mut jj_bb, mut jr_a, mut jr_b) = (0.0f64, 0.0, 0.0, 0.0, 0.0);
        for (t, b) in claims_of(msg, tasks) {
            let (x, y, r) = circle(t, b);
            let (dx, dy) = (px - x, py - y);
            let d = libm::sqrt(dx * dx + dy * dy);
            if d.is_nan() || d <= 0.0 {
                continue;
            }
            let (ux, uy, res) = (dx / d, dy / d, d - r);
            jj_aa += ux * ux;
            jj_ab += ux * uy;
            jj_bb += uy * uy;
            jr_a += ux * res;
            jr_b += uy * res;
        }
        let det = jj_aa * jj_bb - jj_ab * jj_ab;
        if det.is_nan() || det <= 1e-12 {
            break;
        }
        px -= (jj_bb * jr_a - jj_ab * jr_b) / det;
        py -= (jj_aa * jr_b - jj_ab * jr_a) / det;
    }
    for (t, b) in claims_of(msg, tasks) {
        let (x, y, r) = circle(t, b);
        let d = libm::sqrt((px - x) * (px - x) + (py - y) * (py - y));
        let res = d - r;
        if res.is_nan() || res.abs() > LOCATE_TOLERANCE * (1.0 + r) {
            return None;
        }
    }
    let (x, y) = (snap(px), snap(py));
    (x.is_finite() && y.is_finite()).then_some((x, y))
}

/// [`locate`] for a message of two claims: the crossing of their circles at which the
/// sender's knapsack by bid is the listed pair.
fn locate_two(
    msg: &[u8],
    scn: &Scenario<'_>,
    capacity: f32,
    scratch: &mut LocateScratch<'_>,
) -> Option<(f32, f32)> {
    if msg.get(2).is_none_or(|&c| c & COMPLETE == 0) {
        return None;
    }
    let tasks = scn.tasks();
    let world = scn.world();
    let eps = f64::from(world.eps);
    let mut it = claims_of(msg, tasks);
    let ((t0, b0), (t1, b1)) = (it.next()?, it.next()?);
    let (x0, y0, r0) = (
        f64::from(t0.x),
        f64::from(t0.y),
        f64::from(t0.reward) / b0 - eps,
    );
    let (x1, y1, r1) = (
        f64::from(t1.x),
        f64::from(t1.y),
        f64::from(t1.reward) / b1 - eps,
    );
    let (dx, dy) = (x1 - x0, y1 - y0);
    let d = libm::sqrt(dx * dx + dy * dy);
    if d.is_nan() || d <= 0.0 {
        return None;
    }
    // along the centre line a from task 0, then h across it
    let a = (r0 * r0 - r1 * r1 + d * d) / (2.0 * d);
    let h2 = r0 * r0 - a * a;
    let tol = LOCATE_TOLERANCE * (1.0 + r0);
    if h2 < -(tol * tol) - 2.0 * tol * r0 {
        return None; // the circles do not meet
    }
    let h = libm::sqrt(if h2 > 0.0 { h2 } else { 0.0 });
    let (mx, my) = (x0 + a * dx / d, y0 + a * dy / d);
    let (j0, j1) = listed_pair(msg)?;
    let mut found: Option<(f32, f32)> = None;
    for sign in [1.0f64, -1.0] {
        let px = mx - sign * h * dy / d;
        let py = my + sign * h * dx / d;
        let (x, y) = (
            (libm::round(px / GRID) * GRID) as f32,
            (libm::round(py / GRID) * GRID) as f32,
        );
        if !(x.is_finite() && y.is_finite()) {
            continue;
        }
        let outside = x < 0.0 || y < 0.0 || x > world.width || y > world.height;
        if outside || found == Some((x, y)) {
            continue;
        }
        if claims_pair_at(scn, x, y, capacity, scratch, j0, j1) {
            if found.is_some() {
                return None; // both crossings claim the pair
            }
            found = Some((x, y));
        }
    }
    found
}

/// The two task indices of a two-claim message.
fn listed_pair(msg: &[u8]) -> Option<(u16, u16)> {
    let at = |k: usize| {
        let i = HEADER_BYTES + k * CLAIM_BYTES;
        Some(u16::from_le_bytes([*msg.get(i)?, *msg.get(i + 1)?]))
    };
    Some((at(0)?, at(1)?))
}

/// Whether a robot at `(x, y)` with capacity `capacity` claims exactly tasks `j0` and `j1`
/// (its knapsack by bid).
fn claims_pair_at(
    scn: &Scenario<'_>,
    x: f32,
    y: f32,
    capacity: f32,
    scratch: &mut LocateScratch<'_>,
    j0: u16,
    j1: u16,
) -> bool {
    let eps = scn.world().eps;
    let n = scn.tasks().len();
    let Some(row) = scratch.bids.get_mut(..n) else {
        return false;
    };
    for (b, t) in row.iter_mut().zip(scn.tasks()) {
        *b = crate::bids::bid(x, y, t, eps);
    }
    let (k, _) =
        crate::knapsack::greedy_fill_into(row, row, capacity, scratch.order, scratch.decision);
    let got = scratch.decision.get(..k).unwrap_or_default();
    k == 2 && got.contains(&j0) && got.contains(&j1)
}

/// What one robot located (module header): the last located position of each sender it
/// read, its own (from its own message, as the others locate it), and how many others it
/// had located at the end of the previous round. Fixed size: `R` robots, 9 bytes each.
#[derive(Debug, Clone)]
pub struct Located<const R: usize> {
    me: u16,
    robots: u16,
    pos: [(f32, f32); R],
    known: [bool; R],
    before: u16,
}

impl<const R: usize> Located<R> {
    /// Nothing located, for robot `me` of a swarm of `robots`.
    ///
    /// # Errors
    /// [`ShareError::Robots`] if `robots` is 0 or above `R`, or `me ≥ robots`.
    pub const fn new(me: u16, robots: u16) -> Result<Self, ShareError> {
        if robots == 0 || robots as usize > R || me >= robots {
            return Err(ShareError::Robots);
        }
        Ok(Self {
            me,
            robots,
            pos: [(0.0, 0.0); R],
            known: [false; R],
            before: 0,
        })
    }

    /// Notes a message read from `sender` (or sent by this robot, `sender` = its own
    /// index), located at `at` ([`locate`]; `None`: not locatable, nothing changes). A
    /// sender outside the swarm is ignored.
    pub fn note(&mut self, sender: u16, at: Option<(f32, f32)>) {
        let Some(p) = at else { return };
        if sender >= self.robots {
            return;
        }
        let k = usize::from(sender);
        if let (Some(slot), Some(known)) = (self.pos.get_mut(k), self.known.get_mut(k)) {
            *slot = p;
            *known = true;
        }
    }

    /// The other robots located so far.
    pub fn others(&self) -> u16 {
        let n = self
            .known
            .iter()
            .take(usize::from(self.robots))
            .filter(|&&k| k)
            .count();
        let own = self
            .known
            .get(usize::from(self.me))
            .copied()
            .unwrap_or(false);
        (n - usize::from(own)) as u16
    }

    /// Ends a round: whether the robot located more others than at the end of the previous
    /// round and at least the share `bar` of the N − 1 others (then it holds its share of
    /// the auction, [`auction_share`]; else it goes on with what it holds).
    pub fn end_round(&mut self, bar: f64) -> bool {
        let now = self.others();
        let grew = now > self.before;
        self.before = now;
        let others = f64::from(self.robots.saturating_sub(1));
        self.robots > 1 && grew && f64::from(now) >= bar * others
    }

    /// The located robots, this one included if it located its own message, by index
    /// ascending (the auction's order of robots), with their positions.
    pub fn robots(&self) -> impl Iterator<Item = (u16, (f32, f32))> + '_ {
        self.known
            .iter()
            .zip(self.pos.iter())
            .take(usize::from(self.robots))
            .enumerate()
            .filter(|(_, (&k, _))| k)
            .map(|(r, (_, &p))| (r as u16, p))
    }
}

/// The bid list of a robot at `(x, y)` with capacity `capacity` on the tasks of `scn`: the
/// tasks whose bid fits the capacity (`0 < b ≤ C`), by bid descending, ties by the lower
/// task ([`crate::knapsack::rank`] with values = bids), written to `list`; `bids` receives
/// the bid row. Returns the list's length.
pub fn bid_list(
    scn: &Scenario<'_>,
    x: f32,
    y: f32,
    capacity: f32,
    bids: &mut [f32],
    list: &mut [u16],
) -> usize {
    let eps = scn.world().eps;
    for (b, t) in bids.iter_mut().zip(scn.tasks()) {
        *b = crate::bids::bid(x, y, t, eps);
    }
    let n = scn.tasks().len().min(bids.len());
    let row = bids.get(..n).unwrap_or_default();
    crate::knapsack::rank(row, row, capacity, list)
}

/// Scratch of [`auction_share`] for `n` robots and `t` tasks: `head` and `heap` at least `n`
/// entries, `load` at least `n`, `taken` at least `t`.
#[derive(Debug)]
pub struct ShareScratch<'a> {
    /// Each robot's position in its list.
    pub head: &'a mut [u32],
    /// The heap of robots.
    pub heap: &'a mut [u32],
    /// Each robot's load.
    pub load: &'a mut [f64],
    /// The tasks awarded.
    pub taken: &'a mut [bool],
}

/// The key of robot `r`'s next pair: its bid and task (`None` when its list is done).
fn next_pair<'l, L, B>(r: usize, head: &[u32], list: &L, bid: &B) -> Option<(f32, u16)>
where
    L: Fn(usize) -> &'l [u16],
    B: Fn(usize, u16) -> f32,
{
    let h = usize::try_from(*head.get(r)?).ok()?;
    let j = *list(r).get(h)?;
    Some((bid(r, j), j))
}

/// Whether robot `a`'s next pair comes before robot `b`'s in the auction (bid descending,
/// then lower robot; a finished robot last).
fn before(a: (usize, Option<(f32, u16)>), b: (usize, Option<(f32, u16)>)) -> bool {
    match (a.1, b.1) {
        (Some((ba, _)), Some((bb, _))) => ba > bb || (ba == bb && a.0 < b.0),
        (Some(_), None) => true,
        _ => false,
    }
}

/// Robot `me`'s share of the sequential greedy auction among robots `0..n` (module header;
/// `me = None`: the whole auction, whose awarded tasks `scratch.taken` then marks):
/// robot r's bid list is `list(r)` (tasks by bid descending, ties by lower task, each
/// fitting `capacity(r)` on its own: [`bid_list`]), its bid on task j `bid(r, j)`; the
/// robots are in the order of their indices (the lower wins a tie). Writes `me`'s tasks in
/// award order to `out` (as many as fit) and returns their count. It stops once `me`'s list
/// is done or its room is below its smallest bid (the last of its list).
///
/// # Errors
/// [`ShareError::Me`] if `me ≥ n`, [`ShareError::Scratch`] if a scratch slice is too short
/// for `n` robots or for a task of a list.
pub fn auction_share<'l, L, B, C>(
    n: usize,
    me: Option<usize>,
    list: L,
    bid: B,
    capacity: C,
    scratch: &mut ShareScratch<'_>,
    out: &mut [u16],
) -> Result<usize, ShareError>
where
    L: Fn(usize) -> &'l [u16],
    B: Fn(usize, u16) -> f32,
    C: Fn(usize) -> f32,
{
    if me.is_some_and(|m| m >= n) {
        return Err(ShareError::Me);
    }
    let me = me.unwrap_or(usize::MAX);
    // me's smallest bid: once its room is below it, nothing more fits
    let smallest = match me < n {
        true => list(me).last().map_or(f32::INFINITY, |&j| bid(me, j)),
        false => f32::INFINITY,
    };
    let ShareScratch {
        head,
        heap,
        load,
        taken,
    } = scratch;
    let (Some(head), Some(heap), Some(load)) =
        (head.get_mut(..n), heap.get_mut(..n), load.get_mut(..n))
    else {
        return Err(ShareError::Scratch);
    };
    head.fill(0);
    load.fill(0.0);
    taken.fill(false);
    // build the heap (a max-heap on `before`)
    for (k, slot) in heap.iter_mut().enumerate() {
        *slot = k as u32;
    }
    let key = |head: &[u32], r: u32| (r as usize, next_pair(r as usize, head, &list, &bid));
    let sift_down = |heap: &mut [u32], head: &[u32], mut i: usize| loop {
        let (l, r) = (2 * i + 1, 2 * i + 2);
        let mut best = i;
        for c in [l, r] {
            if let (Some(&hc), Some(&hb)) = (heap.get(c), heap.get(best)) {
                if before(key(head, hc), key(head, hb)) {
                    best = c;
                }
            }
        }
        if best == i {
            break;
        }
        heap.swap(i, best);
        i = best;
    };
    for i in (0..n / 2).rev() {
        sift_down(heap, head, i);
    }
    let mut own = 0usize;
    while let Some(&top) = heap.first() {
        let r = top as usize;
        let Some((b, j)) = next_pair(r, head, &list, &bid) else {
            break; // every list is done
        };
        let ju = usize::from(j);
        let Some(t) = taken.get_mut(ju) else {
            return Err(ShareError::Scratch);
        };
        if let Some(l) = load.get_mut(r) {
            let next = *l + f64::from(b);
            if !*t && next <= f64::from(capacity(r)) {
                *t = true;
                *l = next;
                if r == me {
                    if let Some(o) = out.get_mut(own) {
                        *o = j;
                        own += 1;
                    }
                }
            }
        }
        if let Some(h) = head.get_mut(r) {
            *h = h.saturating_add(1);
        }
        if r == me {
            let room = f64::from(capacity(me)) - load.get(me).copied().unwrap_or(0.0);
            if next_pair(r, head, &list, &bid).is_none() || room < f64::from(smallest) {
                break;
            }
        }
        sift_down(heap, head, 0);
    }
    Ok(own)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::claims::Claims;
    use crate::World;

    fn world(robots: u32) -> World {
        World {
            width: 100.0,
            height: 100.0,
            robots,
            eps: 0.5,
        }
    }

    /// Tasks on a 4 × 4 grid with rewards 1 to 4.
    fn grid() -> [Task; 16] {
        core::array::from_fn(|k| Task {
            x: 10.0 + 25.0 * (k % 4) as f32,
            y: 5.0 + 30.0 * (k / 4) as f32,
            reward: 1.0 + (k % 3) as f32,
        })
    }

    fn message(me: u16, robots: u16, held: &[u16], bids: &[f32]) -> heapless::Vec<u8, 60> {
        let mut c = Claims::<16>::new(me, robots, 16, 100.0).unwrap();
        c.start(held, bids).unwrap();
        let mut buf = [0u8; 60];
        let n = c.encode(bids, bids, &mut buf);
        heapless::Vec::from_slice(&buf[..n]).unwrap()
    }

    fn locate_t(msg: &[u8], scn: &Scenario<'_>, cap: f32) -> Option<(f32, f32)> {
        let (mut b, mut o, mut d) = ([0.0f32; 16], [0u16; 16], [0u16; 16]);
        let mut s = LocateScratch {
            bids: &mut b,
            order: &mut o,
            decision: &mut d,
        };
        locate(msg, scn, cap, &mut s)
    }

    #[test]
    fn a_sender_is_located_from_three_claims_and_refused_from_fewer() {
        let tasks = grid();
        let scn = Scenario::new(&tasks, world(3)).unwrap();
        let locate = |m: &[u8], scn: &Scenario<'_>| locate_t(m, scn, 100.0);
        let (x, y) = (37.3125f32, 61.5625f32); // on the grid of GRID
        let bids: heapless::Vec<f32, 16> = tasks
            .iter()
            .map(|t| crate::bids::bid(x, y, t, 0.5))
            .collect();
        assert_eq!(
            locate(&message(1, 3, &[0, 5, 9, 14], &bids), &scn),
            Some((x, y))
        );
        assert_eq!(
            locate(&message(1, 3, &[0, 5, 11], &bids), &scn),
            Some((x, y))
        );
        // two circles, or three tasks on one line, leave two points
        assert_eq!(locate(&message(1, 3, &[0, 5], &bids), &scn), None);
        assert_eq!(locate(&message(1, 3, &[0, 1, 2], &bids), &scn), None);
        // bids no position explains
        let mut wrong = bids.clone();
        wrong[5] *= 1.5;
        assert_eq!(locate(&message(1, 3, &[0, 5, 9, 14], &wrong), &scn), None);
        // a truncated or empty message locates nothing
        let m = message(1, 3, &[0, 5, 9, 14], &bids);
        assert_eq!(locate(&m[..10], &scn), None);
        assert_eq!(locate(&[], &scn), None);
    }

    #[test]
    fn two_claims_are_located_by_the_crossing_whose_knapsack_they_are() {
        let tasks = grid();
        let scn = Scenario::new(&tasks, world(3)).unwrap();
        let (x, y) = (22.5f32, 12.0f32);
        let bids: heapless::Vec<f32, 16> = tasks
            .iter()
            .map(|t| crate::bids::bid(x, y, t, 0.5))
            .collect();
        // a capacity that holds exactly the two highest bids
        let mut order = [0u16; 16];
        crate::knapsack::rank(&bids, &bids, 100.0, &mut order);
        let (a, b) = (order[0], order[1]);
        let cap = bids[usize::from(a)] + bids[usize::from(b)] + 1e-4;
        let m = message(1, 3, &[a, b], &bids);
        assert_eq!(locate_t(&m, &scn, cap), Some((x, y)));
        // without the complete flag the pair is not the whole knapsack: not located
        let mut open = m.clone();
        open[2] &= !COMPLETE;
        assert_eq!(locate_t(&open, &scn, cap), None);
        // a capacity under which neither crossing claims the pair
        assert_eq!(locate_t(&m, &scn, 100.0), None);
    }

    /// The auction by one sorted scan (the host's `sequential_auction`).
    fn scan(bids: &[[f32; 16]], cap: f32) -> [heapless::Vec<u16, 16>; 4] {
        let mut pairs: heapless::Vec<(f32, usize, u16), 64> = heapless::Vec::new();
        for (i, row) in bids.iter().enumerate() {
            for (j, &b) in row.iter().enumerate() {
                if b > 0.0 && b <= cap {
                    pairs.push((b, i, j as u16)).unwrap();
                }
            }
        }
        pairs.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut out: [heapless::Vec<u16, 16>; 4] = Default::default();
        let (mut taken, mut load) = ([false; 16], [0.0f64; 4]);
        for (b, i, j) in pairs {
            if !taken[usize::from(j)] && load[i] + f64::from(b) <= f64::from(cap) {
                taken[usize::from(j)] = true;
                load[i] += f64::from(b);
                out[i].push(j).unwrap();
            }
        }
        out
    }

    #[test]
    fn the_share_is_the_sequential_auctions() {
        let tasks = grid();
        let scn = Scenario::new(&tasks, world(4)).unwrap();
        let pos = [(12.0, 8.0), (40.0, 40.0), (41.0, 39.0), (90.0, 90.0)];
        for cap in [0.3f32, 0.6, 1.5, 4.0] {
            let mut bids = [[0.0f32; 16]; 4];
            let mut lists = [[0u16; 16]; 4];
            let mut lens = [0usize; 4];
            for (k, &(x, y)) in pos.iter().enumerate() {
                lens[k] = bid_list(&scn, x, y, cap, &mut bids[k], &mut lists[k]);
            }
            let want = scan(&bids, cap);
            for (me, want) in want.iter().enumerate() {
                let (mut head, mut heap, mut load, mut taken) =
                    ([0u32; 4], [0u32; 4], [0.0f64; 4], [false; 16]);
                let mut s = ShareScratch {
                    head: &mut head,
                    heap: &mut heap,
                    load: &mut load,
                    taken: &mut taken,
                };
                let mut out = [0u16; 16];
                let k = auction_share(
                    4,
                    Some(me),
                    |r| &lists[r][..lens[r]],
                    |r, j| bids[r][usize::from(j)],
                    |_| cap,
                    &mut s,
                    &mut out,
                )
                .unwrap();
                assert_eq!(&out[..k], want.as_slice(), "cap {cap} robot {me}");
            }
        }
    }

    #[test]
    fn a_robot_holds_its_share_when_it_located_more_and_enough() {
        assert_eq!(Located::<4>::new(0, 5).err(), Some(ShareError::Robots));
        assert_eq!(Located::<4>::new(4, 4).err(), Some(ShareError::Robots));
        let mut l = Located::<8>::new(1, 5).unwrap();
        l.note(1, Some((1.0, 2.0))); // its own message
        l.note(0, Some((3.0, 4.0)));
        l.note(2, None); // not locatable
        l.note(9, Some((0.0, 0.0))); // outside the swarm
        assert_eq!(l.others(), 1);
        // 1 of 4 others: below half
        assert!(!l.end_round(0.5));
        l.note(3, Some((5.0, 6.0)));
        assert!(l.end_round(0.5)); // 2 of 4, more than before
        assert!(!l.end_round(0.5)); // nothing new
        l.note(3, Some((5.0, 6.0)));
        assert!(!l.end_round(0.5)); // heard again, no one new
        let got: heapless::Vec<(u16, (f32, f32)), 8> = l.robots().collect();
        assert_eq!(
            got.as_slice(),
            &[(0, (3.0, 4.0)), (1, (1.0, 2.0)), (3, (5.0, 6.0))]
        );
    }

    #[test]
    fn share_errors_are_typed() {
        let lists = [[0u16, 1]; 2];
        let (mut head, mut heap, mut load, mut taken) =
            ([0u32; 1], [0u32; 2], [0.0f64; 2], [false; 2]);
        let mut s = ShareScratch {
            head: &mut head,
            heap: &mut heap,
            load: &mut load,
            taken: &mut taken,
        };
        let mut out = [0u16; 2];
        let run = |s: &mut ShareScratch<'_>, n, me, out: &mut [u16]| {
            auction_share(n, Some(me), |r| &lists[r][..], |_, _| 0.1, |_| 1.0, s, out)
        };
        assert_eq!(run(&mut s, 2, 2, &mut out), Err(ShareError::Me));
        assert_eq!(run(&mut s, 2, 0, &mut out), Err(ShareError::Scratch));
        let (mut head, mut taken) = ([0u32; 2], [false; 1]);
        let mut s = ShareScratch {
            head: &mut head,
            heap: &mut heap,
            load: &mut load,
            taken: &mut taken,
        };
        // task 1 is outside the scratch
        assert_eq!(run(&mut s, 2, 0, &mut out), Err(ShareError::Scratch));
    }
}
