//! The claims protocol: a few radio packets after a communication-free decision (issue 17,
//! docs/network.md). The robot side only: what one robot keeps, sends and does with what it
//! hears. The radio itself (who hears whom, losses) is the host's network model.
//!
//! # Protocol
//! A robot starts from its communication-free decision (FORMICA's rule, or greedy) and holds
//! those tasks as its *claims*. Then, in each of K synchronous rounds:
//! 1. it broadcasts one claim message ([`Claims::encode`]): its robot index and up to
//!    [`claims_per_packet`] `(task, bid)` pairs in one packet, in the caller's priority order
//!    when it holds more than fit (the host: highest bid for greedy, highest competing
//!    estimate ĥ = b − v for FORMICA's rule, the claims most likely to be duplicated);
//! 2. it reads every message it hears ([`Claims::receive`]) and keeps, per task, the best
//!    claim heard so far (highest bid; equal bids: lower robot index);
//! 3. at the end of the round ([`Claims::end_round`]) it drops every held task on which it
//!    heard a better claim than its own, then refills its knapsack by walking its preference
//!    order (the communication-free rule's own ranking, [`crate::knapsack::preference_order`])
//!    and taking each task that it does not hold, on which it heard no better claim, and that
//!    still fits its capacity.
//!
//! The best heard claim of a task never needs to be forgotten: a robot drops a task only when
//! it hears a better claim on it, so the robot with the best claim on a task keeps it, and a
//! task's best claim in the swarm only grows. With K = 0 nothing is sent and the robot
//! executes its starting decision.
//!
//! # Wire format (little-endian, one packet)
//! | bytes | field |
//! |---|---|
//! | 0–1 | sender robot index, u16 |
//! | 2 | claim count n, u8 |
//! | 3 + 6k .. 9 + 6k | claim k: task index u16, bid f32 (IEEE 754 bits) |
//!
//! A message is exactly `3 + 6n` bytes. A message is dropped whole, with a typed
//! [`DropReason`] counted in [`DropCounts`], if it is malformed, comes from an index outside
//! the swarm or from the robot itself, names a task outside the task list, or carries a NaN,
//! negative or infinite bid; the robot keeps working on what it had.
//!
//! # Cost
//! Memory: 7 bytes per task (`T` const: held flag, best heard bid and robot). Time per round:
//! O(n) per message heard, O(T·n) to encode (selection of the n first by priority, no sort),
//! O(T) to drop and refill. The load is summed in f64 (exact for f32 bids whose ratio is
//! below 2^29), and a task is added only if `load + b ≤ C`.

use core::fmt;

/// Bytes of a message header (robot index u16, claim count u8).
pub const HEADER_BYTES: usize = 3;
/// Bytes of one claim (task index u16, bid f32).
pub const CLAIM_BYTES: usize = 6;
/// The smallest packet that carries one claim.
pub const MIN_PACKET_BYTES: usize = HEADER_BYTES + CLAIM_BYTES;
/// "Nobody": the robot field of a task on which no claim was heard.
pub const NO_ROBOT: u16 = u16::MAX;

/// Claims that fit in a packet of `packet_bytes` bytes (at most 255, the count's range).
///
/// # Examples
/// ```
/// // the Crazyflie's 60-byte peer-to-peer payload: 3 + 9 · 6 = 57 bytes
/// assert_eq!(formica_core::claims::claims_per_packet(60), 9);
/// assert_eq!(formica_core::claims::claims_per_packet(8), 0);
/// ```
pub const fn claims_per_packet(packet_bytes: usize) -> usize {
    if packet_bytes < HEADER_BYTES {
        return 0;
    }
    let k = (packet_bytes - HEADER_BYTES) / CLAIM_BYTES;
    if k > 255 {
        255
    } else {
        k
    }
}

/// Why a received message was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum DropReason {
    /// Shorter than a header, or its length is not `3 + 6n` for its count n.
    Malformed,
    /// The sender index is not a robot of this swarm.
    RobotOutOfRange,
    /// The sender index is this robot's own.
    FromSelf,
    /// A claim names a task index outside the task list.
    TaskOutOfRange,
    /// A claim's bid is NaN.
    NanBid,
    /// A claim's bid is negative or infinite.
    BadBid,
}

impl fmt::Display for DropReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            DropReason::Malformed => "malformed claim message",
            DropReason::RobotOutOfRange => "sender index outside the swarm",
            DropReason::FromSelf => "message carries this robot's own index",
            DropReason::TaskOutOfRange => "claim on a task index outside the task list",
            DropReason::NanBid => "claim with a NaN bid",
            DropReason::BadBid => "claim with a negative or infinite bid",
        })
    }
}

impl core::error::Error for DropReason {}

/// Dropped messages, per reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct DropCounts {
    /// [`DropReason::Malformed`].
    pub malformed: u32,
    /// [`DropReason::RobotOutOfRange`].
    pub robot_out_of_range: u32,
    /// [`DropReason::FromSelf`].
    pub from_self: u32,
    /// [`DropReason::TaskOutOfRange`].
    pub task_out_of_range: u32,
    /// [`DropReason::NanBid`].
    pub nan_bid: u32,
    /// [`DropReason::BadBid`].
    pub bad_bid: u32,
}

impl DropCounts {
    fn count(&mut self, r: DropReason) {
        let c = match r {
            DropReason::Malformed => &mut self.malformed,
            DropReason::RobotOutOfRange => &mut self.robot_out_of_range,
            DropReason::FromSelf => &mut self.from_self,
            DropReason::TaskOutOfRange => &mut self.task_out_of_range,
            DropReason::NanBid => &mut self.nan_bid,
            DropReason::BadBid => &mut self.bad_bid,
        };
        *c = c.saturating_add(1);
    }

    /// Every dropped message.
    pub fn total(&self) -> u32 {
        self.malformed
            .saturating_add(self.robot_out_of_range)
            .saturating_add(self.from_self)
            .saturating_add(self.task_out_of_range)
            .saturating_add(self.nan_bid)
            .saturating_add(self.bad_bid)
    }
}

/// Why a claims state cannot be set up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum ClaimsError {
    /// No tasks, or more than the const `T` this state holds.
    TaskCount {
        /// Tasks asked for.
        tasks: usize,
        /// Tasks this state holds.
        capacity: usize,
    },
    /// The robot's index is not below the swarm size, or the swarm size is 0 or `u16::MAX`.
    RobotIndex,
    /// The capacity is NaN, infinite or negative.
    Capacity,
    /// The bid row is shorter than the task list.
    Bids,
    /// The starting decision names a task outside the task list.
    StartTask,
}

impl fmt::Display for ClaimsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ClaimsError::TaskCount { tasks, capacity } => {
                write!(
                    f,
                    "{tasks} tasks, but this claims state holds 1 to {capacity}"
                )
            }
            ClaimsError::RobotIndex => f.write_str("robot index outside the swarm"),
            ClaimsError::Capacity => f.write_str("capacity is not a finite non-negative number"),
            ClaimsError::Bids => f.write_str("bid row shorter than the task list"),
            ClaimsError::StartTask => f.write_str("starting decision names an unknown task"),
        }
    }
}

impl core::error::Error for ClaimsError {}

/// What [`Claims::end_round`] changed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RoundChange {
    /// Held tasks dropped on hearing a better claim.
    pub dropped: u16,
    /// Tasks taken by the refill.
    pub added: u16,
}

/// One robot's claims state for up to `T` tasks (module header).
#[derive(Debug, Clone)]
pub struct Claims<const T: usize> {
    me: u16,
    robots: u16,
    tasks: u16,
    capacity: f32,
    load: f64,
    held: [bool; T],
    heard_bid: [f32; T],
    heard_robot: [u16; T],
    drops: DropCounts,
    /// Refill in two passes, the tasks nobody was heard claiming before those with a lower
    /// heard claim (default; `false`: one pass in the preference order).
    pub free_first: bool,
}

/// Whether claim `(b1, r1)` beats claim `(b2, r2)`: a higher bid, or an equal bid from a lower
/// robot index.
#[inline]
pub fn beats(b1: f32, r1: u16, b2: f32, r2: u16) -> bool {
    b1 > b2 || (b1 == b2 && r1 < r2)
}

impl<const T: usize> Claims<T> {
    /// An empty state for robot `me` of a swarm of `robots` with `tasks` tasks and capacity
    /// `capacity`: nothing held, nothing heard.
    ///
    /// ```compile_fail
    /// let s = formica_core::claims::Claims::<0>::new(0, 1, 1, 0.5);
    /// ```
    ///
    /// # Errors
    /// [`ClaimsError::TaskCount`], [`ClaimsError::RobotIndex`], [`ClaimsError::Capacity`].
    pub const fn new(
        me: u16,
        robots: u16,
        tasks: usize,
        capacity: f32,
    ) -> Result<Self, ClaimsError> {
        const { assert!(T > 0 && T <= u16::MAX as usize, "T must be in 1..=65535") };
        if tasks == 0 || tasks > T {
            return Err(ClaimsError::TaskCount { tasks, capacity: T });
        }
        if robots == 0 || robots == NO_ROBOT || me >= robots {
            return Err(ClaimsError::RobotIndex);
        }
        if !(capacity.is_finite() && capacity >= 0.0) {
            return Err(ClaimsError::Capacity);
        }
        Ok(Self {
            me,
            robots,
            tasks: tasks as u16,
            capacity,
            load: 0.0,
            held: [false; T],
            heard_bid: [0.0; T],
            heard_robot: [NO_ROBOT; T],
            drops: DropCounts {
                malformed: 0,
                robot_out_of_range: 0,
                from_self: 0,
                task_out_of_range: 0,
                nan_bid: 0,
                bad_bid: 0,
            },
            free_first: true,
        })
    }

    /// Forgets everything and holds the starting decision `initial` (task indices), with
    /// `bids` this robot's bid row.
    ///
    /// # Errors
    /// [`ClaimsError::Bids`] for a short bid row, [`ClaimsError::StartTask`] for an index
    /// outside the task list (the state is then empty).
    pub fn start(&mut self, initial: &[u16], bids: &[f32]) -> Result<(), ClaimsError> {
        self.held = [false; T];
        self.heard_bid = [0.0; T];
        self.heard_robot = [NO_ROBOT; T];
        self.load = 0.0;
        if bids.len() < usize::from(self.tasks) {
            return Err(ClaimsError::Bids);
        }
        for &j in initial {
            if j >= self.tasks {
                self.held = [false; T];
                self.load = 0.0;
                return Err(ClaimsError::StartTask);
            }
            if let Some(h) = self.held.get_mut(usize::from(j)) {
                if !*h {
                    *h = true;
                    self.load += f64::from(bids.get(usize::from(j)).copied().unwrap_or(0.0));
                }
            }
        }
        Ok(())
    }

    /// This robot's index.
    pub fn robot(&self) -> u16 {
        self.me
    }

    /// The tasks held, by index ascending.
    pub fn held(&self) -> impl Iterator<Item = u16> + '_ {
        self.held
            .iter()
            .take(usize::from(self.tasks))
            .enumerate()
            .filter(|(_, &h)| h)
            .map(|(j, _)| j as u16)
    }

    /// Whether task `j` is held.
    pub fn holds(&self, j: u16) -> bool {
        self.held.get(usize::from(j)).copied().unwrap_or(false)
    }

    /// The load `Σ b_j` of the held tasks.
    pub fn load(&self) -> f64 {
        self.load
    }

    /// The best claim heard on task `j` so far: `(bid, robot)`, robot [`NO_ROBOT`] if none.
    pub fn heard(&self, j: u16) -> (f32, u16) {
        let j = usize::from(j);
        (
            self.heard_bid.get(j).copied().unwrap_or(0.0),
            self.heard_robot.get(j).copied().unwrap_or(NO_ROBOT),
        )
    }

    /// Messages dropped so far, per reason.
    pub fn drops(&self) -> DropCounts {
        self.drops
    }

    /// Whether a better claim than this robot's own bid `bid` was heard on task `j`.
    fn beaten(&self, j: usize, bid: f32) -> bool {
        match (self.heard_bid.get(j), self.heard_robot.get(j)) {
            (Some(&b), Some(&r)) => r != NO_ROBOT && beats(b, r, bid, self.me),
            _ => false,
        }
    }

    /// Writes this robot's claim message into `buf` (wire format in the module header): the
    /// held tasks with the highest `priority` first (equal priorities: lower task; a NaN or
    /// missing priority ranks last), each with its bid from `bids`, as many as fit in `buf`
    /// (at most 255). Returns the bytes written, 0 if `buf` is shorter than a header.
    /// `priority = bids` announces the highest bids first.
    ///
    /// # Examples
    /// ```
    /// use formica_core::claims::Claims;
    /// let bids = [0.1, 0.3, 0.2];
    /// let mut c = Claims::<3>::new(1, 2, 3, 0.5)?;
    /// c.start(&[1, 2], &bids)?;
    /// let mut buf = [0u8; 60];
    /// let n = c.encode(&bids, &bids, &mut buf);
    /// assert_eq!(n, 3 + 2 * 6);
    /// assert_eq!(&buf[..5], &[1, 0, 2, 1, 0]); // robot 1, two claims, task 1 first
    /// # Ok::<(), formica_core::claims::ClaimsError>(())
    /// ```
    pub fn encode(&self, bids: &[f32], priority: &[f32], buf: &mut [u8]) -> usize {
        let room = claims_per_packet(buf.len());
        if buf.len() < HEADER_BYTES {
            return 0;
        }
        let key = |j: usize| match priority.get(j) {
            Some(&p) if !p.is_nan() => p,
            _ => f32::NEG_INFINITY,
        };
        let mut n = 0usize;
        // the previous pick (key, task): the next is the best strictly below it
        let mut prev: Option<(f32, usize)> = None;
        while n < room {
            let mut pick: Option<(f32, usize)> = None;
            for (j, &h) in self.held.iter().enumerate().take(usize::from(self.tasks)) {
                if !h {
                    continue;
                }
                let p = key(j);
                let below = match prev {
                    None => true,
                    Some((pp, pj)) => p < pp || (p == pp && j > pj),
                };
                let better = match pick {
                    None => true,
                    Some((kp, kj)) => p > kp || (p == kp && j < kj),
                };
                if below && better {
                    pick = Some((p, j));
                }
            }
            let Some((p, j)) = pick else { break };
            let b = bids.get(j).copied().unwrap_or(0.0);
            let at = HEADER_BYTES + n * CLAIM_BYTES;
            if let Some(slot) = buf.get_mut(at..at + CLAIM_BYTES) {
                let task = (j as u16).to_le_bytes();
                let bid = b.to_bits().to_le_bytes();
                for (d, s) in slot.iter_mut().zip(task.iter().chain(bid.iter())) {
                    *d = *s;
                }
            }
            n += 1;
            prev = Some((p, j));
        }
        let me = self.me.to_le_bytes();
        if let Some(h) = buf.get_mut(..HEADER_BYTES) {
            for (d, s) in h.iter_mut().zip([me[0], me[1], n as u8]) {
                *d = s;
            }
        }
        HEADER_BYTES + n * CLAIM_BYTES
    }

    /// Reads one received message (module header): validates it whole, then keeps each claim
    /// that beats the best heard on its task. Returns the number of claims in it.
    ///
    /// # Errors
    /// The [`DropReason`] of a dropped message (also counted in [`Claims::drops`]); nothing of
    /// a dropped message is kept.
    pub fn receive(&mut self, msg: &[u8]) -> Result<usize, DropReason> {
        match self.check(msg) {
            Ok((robot, n)) => {
                for k in 0..n {
                    let (j, b) = claim_at(msg, k);
                    let j = usize::from(j);
                    if let (Some(hb), Some(hr)) = (
                        self.heard_bid.get(j).copied(),
                        self.heard_robot.get(j).copied(),
                    ) {
                        if hr == NO_ROBOT || beats(b, robot, hb, hr) {
                            if let Some(x) = self.heard_bid.get_mut(j) {
                                *x = b;
                            }
                            if let Some(x) = self.heard_robot.get_mut(j) {
                                *x = robot;
                            }
                        }
                    }
                }
                Ok(n)
            }
            Err(r) => {
                self.drops.count(r);
                Err(r)
            }
        }
    }

    /// The sender and claim count of a valid message.
    fn check(&self, msg: &[u8]) -> Result<(u16, usize), DropReason> {
        let (Some(&r0), Some(&r1), Some(&count)) = (msg.first(), msg.get(1), msg.get(2)) else {
            return Err(DropReason::Malformed);
        };
        let n = usize::from(count);
        if msg.len() != HEADER_BYTES + n * CLAIM_BYTES {
            return Err(DropReason::Malformed);
        }
        let robot = u16::from_le_bytes([r0, r1]);
        if robot >= self.robots {
            return Err(DropReason::RobotOutOfRange);
        }
        if robot == self.me {
            return Err(DropReason::FromSelf);
        }
        for k in 0..n {
            let (j, b) = claim_at(msg, k);
            if j >= self.tasks {
                return Err(DropReason::TaskOutOfRange);
            }
            if b.is_nan() {
                return Err(DropReason::NanBid);
            }
            if b < 0.0 || b.is_infinite() {
                return Err(DropReason::BadBid);
            }
        }
        Ok((robot, n))
    }

    /// Ends a round (module header): drops every held task with a better heard claim, then
    /// walks `order` (this robot's preference order, task indices) and takes each task not
    /// held, not beaten, with a finite positive bid that fits the remaining capacity (free
    /// tasks first, [`Claims::free_first`]). Indices outside the task list are skipped.
    pub fn end_round(&mut self, bids: &[f32], order: &[u16]) -> RoundChange {
        let mut change = RoundChange::default();
        let tasks = usize::from(self.tasks);
        for j in 0..tasks {
            if !self.held.get(j).copied().unwrap_or(false) {
                continue;
            }
            let b = bids.get(j).copied().unwrap_or(0.0);
            if self.beaten(j, b) {
                if let Some(h) = self.held.get_mut(j) {
                    *h = false;
                }
                self.load -= f64::from(b);
                change.dropped = change.dropped.saturating_add(1);
            }
        }
        if change.dropped > 0 && self.held.iter().take(tasks).all(|h| !h) {
            self.load = 0.0; // no rounding residue on an empty knapsack
        }
        let cap = f64::from(self.capacity);
        // pass 0: tasks nobody was heard claiming; pass 1: tasks with a lower heard claim
        for pass in 0..2u8 {
            for &j in order {
                let ju = usize::from(j);
                if ju >= tasks || self.held.get(ju).copied().unwrap_or(true) {
                    continue;
                }
                let heard = self.heard_robot.get(ju).copied().unwrap_or(NO_ROBOT) != NO_ROBOT;
                if self.free_first && (pass == 0) == heard {
                    continue;
                }
                if !self.free_first && pass == 1 {
                    break;
                }
                let b = bids.get(ju).copied().unwrap_or(0.0);
                if !(b.is_finite() && b > 0.0)
                    || self.load + f64::from(b) > cap
                    || self.beaten(ju, b)
                {
                    continue;
                }
                if let Some(h) = self.held.get_mut(ju) {
                    *h = true;
                }
                self.load += f64::from(b);
                change.added = change.added.saturating_add(1);
            }
        }
        change
    }
}

/// Claim `k` of a message whose length was checked.
fn claim_at(msg: &[u8], k: usize) -> (u16, f32) {
    let at = HEADER_BYTES + k * CLAIM_BYTES;
    let byte = |i: usize| msg.get(at + i).copied().unwrap_or(0);
    let j = u16::from_le_bytes([byte(0), byte(1)]);
    let b = f32::from_bits(u32::from_le_bytes([byte(2), byte(3), byte(4), byte(5)]));
    (j, b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(robot: u16, claims: &[(u16, f32)]) -> heapless::Vec<u8, 64> {
        let mut v = heapless::Vec::new();
        let r = robot.to_le_bytes();
        v.extend_from_slice(&[r[0], r[1], claims.len() as u8])
            .unwrap();
        for &(j, b) in claims {
            v.extend_from_slice(&j.to_le_bytes()).unwrap();
            v.extend_from_slice(&b.to_bits().to_le_bytes()).unwrap();
        }
        v
    }

    #[test]
    fn encode_and_receive_round_trip() {
        let bids = [0.1, 0.3, 0.2, 0.3];
        let mut a = Claims::<4>::new(0, 3, 4, 1.0).unwrap();
        a.start(&[0, 1, 2, 3], &bids).unwrap();
        let mut buf = [0u8; 60];
        let n = a.encode(&bids, &bids, &mut buf);
        // highest first, equal bids by lower task: 1, 3, 2, 0
        assert_eq!(
            buf[..n],
            msg(0, &[(1, 0.3), (3, 0.3), (2, 0.2), (0, 0.1)])[..]
        );
        // a 9-byte buffer carries the best claim only
        let mut small = [0u8; 14];
        assert_eq!(a.encode(&bids, &bids, &mut small), 9);
        assert_eq!(small[..9], msg(0, &[(1, 0.3)])[..]);
        assert_eq!(a.encode(&bids, &bids, &mut [0u8; 2]), 0);
        // another priority: task 0 first, NaN last, the bids unchanged
        let prio = [0.9, f32::NAN, 0.5, 0.1];
        let n = a.encode(&bids, &prio, &mut buf);
        assert_eq!(
            buf[..n],
            msg(0, &[(0, 0.1), (2, 0.2), (3, 0.3), (1, 0.3)])[..]
        );
        let mut b = Claims::<4>::new(2, 3, 4, 1.0).unwrap();
        b.start(&[], &bids).unwrap();
        assert_eq!(b.receive(&buf[..n]), Ok(4));
        assert_eq!(b.heard(3), (0.3, 0));
        assert_eq!(b.drops().total(), 0);
    }

    #[test]
    fn bad_messages_are_dropped_and_counted() {
        let mut c = Claims::<4>::new(1, 3, 4, 1.0).unwrap();
        c.start(&[2], &[0.1, 0.1, 0.1, 0.1]).unwrap();
        let cases: [(&[u8], DropReason); 7] = [
            (&[0, 0], DropReason::Malformed),
            (&msg(0, &[(1, 0.2)])[..8], DropReason::Malformed),
            (&msg(3, &[(1, 0.2)]), DropReason::RobotOutOfRange),
            (&msg(1, &[(1, 0.2)]), DropReason::FromSelf),
            (&msg(0, &[(1, 0.2), (4, 0.2)]), DropReason::TaskOutOfRange),
            (&msg(0, &[(1, f32::NAN)]), DropReason::NanBid),
            (&msg(2, &[(1, -0.5)]), DropReason::BadBid),
        ];
        for (m, why) in cases {
            assert_eq!(c.receive(m), Err(why));
        }
        assert_eq!(
            c.receive(&msg(0, &[(1, f32::INFINITY)])),
            Err(DropReason::BadBid)
        );
        let d = c.drops();
        assert_eq!(
            (
                d.malformed,
                d.robot_out_of_range,
                d.from_self,
                d.task_out_of_range
            ),
            (2, 1, 1, 1)
        );
        assert_eq!((d.nan_bid, d.bad_bid, d.total()), (1, 2, 8));
        // nothing of a dropped message was kept: task 1 still unclaimed, task 2 still held
        assert_eq!(c.heard(1), (0.0, NO_ROBOT));
        assert_eq!(c.end_round(&[0.1; 4], &[2]), RoundChange::default());
        assert!(c.holds(2));
    }

    #[test]
    fn a_better_claim_makes_the_robot_drop_and_refill() {
        // robot 1, capacity 0.5, bids 0.3 / 0.25 / 0.2 / 0.6 (too heavy); starts with task 0
        let bids = [0.3, 0.25, 0.2, 0.6];
        let mut c = Claims::<4>::new(1, 3, 4, 0.5).unwrap();
        c.start(&[0], &bids).unwrap();
        // robot 0 claims task 0 at an equal bid (lower index wins), robot 2 task 1 lower
        c.receive(&msg(0, &[(0, 0.3)])).unwrap();
        c.receive(&msg(2, &[(1, 0.1)])).unwrap();
        // order prefers 1, then 2, then 0, then 3
        let change = c.end_round(&bids, &[1, 2, 0, 3, 9]);
        // 0 dropped; 1 taken (0.25 beats robot 2's 0.1), 2 taken (0.45 ≤ 0.5), 0 beaten,
        // 3 too heavy, 9 outside the task list
        assert_eq!(
            change,
            RoundChange {
                dropped: 1,
                added: 2
            }
        );
        assert_eq!(
            c.held().collect::<heapless::Vec<u16, 4>>(),
            [1u16, 2].as_slice()
        );
        assert!((c.load() - 0.45).abs() < 1e-7);
        // a round without news changes nothing
        assert_eq!(c.end_round(&bids, &[1, 2, 0, 3]), RoundChange::default());
    }

    #[test]
    fn refill_respects_capacity_and_keeps_the_order() {
        let bids = [0.2, 0.25, 0.2, 0.1];
        let mut c = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        c.start(&[], &bids).unwrap();
        let change = c.end_round(&bids, &[1, 2, 0, 3]);
        // 1 (0.25), 2 (0.45), 0 would be 0.65: skipped, 3 would be 0.55: skipped
        assert_eq!(change.added, 2);
        assert!(c.holds(1) && c.holds(2) && !c.holds(0) && !c.holds(3));
        assert!(c.load() <= 0.5);
    }

    #[test]
    fn setup_errors_are_typed() {
        assert_eq!(
            Claims::<4>::new(0, 2, 5, 0.5).err(),
            Some(ClaimsError::TaskCount {
                tasks: 5,
                capacity: 4
            })
        );
        assert_eq!(
            Claims::<4>::new(2, 2, 4, 0.5).err(),
            Some(ClaimsError::RobotIndex)
        );
        assert_eq!(
            Claims::<4>::new(0, 2, 4, f32::NAN).err(),
            Some(ClaimsError::Capacity)
        );
        let mut c = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        assert_eq!(c.start(&[0], &[0.1]), Err(ClaimsError::Bids));
        assert_eq!(c.start(&[7], &[0.1; 4]), Err(ClaimsError::StartTask));
        assert_eq!(c.held().count(), 0);
    }
}
