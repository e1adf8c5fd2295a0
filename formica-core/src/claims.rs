//! The claims protocol: a few radio packets after a communication-free decision (issue 17,
//! docs/network.md). The robot side only: what one robot keeps, sends and does with what it
//! hears. The radio itself (who hears whom, losses) is the host's network model.
//!
//! # Protocol
//! A robot starts from a decision of its own (greedy's knapsack by bid, or FORMICA's
//! communication-free rule) and holds those tasks as its *claims*. Then, in each of K
//! synchronous rounds:
//! 1. it broadcasts one claim message ([`Claims::encode`]): its robot index and up to
//!    [`claims_per_packet`] `(task, bid)` pairs in one packet, in the caller's priority order
//!    when it holds more than fit (the host: highest bid for greedy, highest competing
//!    estimate ĥ = b − v for FORMICA's rule, the claims most likely to be duplicated);
//! 2. it reads every message it hears ([`Claims::receive`]) and keeps, per task, the best
//!    claim heard so far (highest bid; equal bids: lower robot index);
//! 3. at the end of the round ([`Claims::end_round`]) it drops every held task on which it
//!    heard a better claim than its own, then refills its knapsack by walking its preference
//!    order (the host passes the robot's bids, highest first) and taking each task that it
//!    does not hold, on which it heard no better claim, and that still fits its capacity
//!    (the tasks nobody was heard claiming first, [`Claims::free_first`]).
//!
//! # Last round
//! [`Claims::end_last_round`] ends the last round of a known budget (method
//! `formica-claims-unlocated`, and `formica-claims` for a robot that located too few of the
//! others, [`crate::claims_auction`]; both claim greedy's decision so that each task goes
//! to its highest bidder). What it adds there is never announced, so it refills by the communication-free
//! rule's values instead of by bid ([`Claims::end_round_valued`]: `b − c` on a task with a
//! heard lower claim c, the rule's `b − ĥ` on one nobody claimed). And a robot that read
//! fewer messages than the caller's threshold ([`Claims::received`]; the host's rule is
//! `formica_host::claims::min_heard`) cannot trust its claims: it holds the rule's
//! communication-free decision instead before that refill. With K = 0 the caller executes
//! that decision.
//!
//! Few messages may also mean few robots in radio range, whose claims the robot did hear.
//! With [`Claims::link_share`] set it tells the two apart from what it read. After one round
//! it locates its senders ([`Claims::receive_located`]: a claim's bid gives the sender's
//! distance to that task, its own bid its own, so their difference bounds the distance
//! between the two) and compares the distinct senders with the robots the workspace holds
//! within the largest such distance ([`Claims::located_share`]). After two rounds or more
//! it estimates the per-round delivery of a link from how often each sender was heard
//! ([`Claims::range_share`]). Either way, a robot that heard the robots in its range well
//! (at least [`MIN_SENDERS`] of them) keeps its claims however few messages it read.
//!
//! # Repacking and releases
//! Two options, both off by default (the protocol `greedy-claims` runs), used by
//! `formica-claims-repack` and by `formica-claims` without a budget:
//! - **Releases** ([`Claims::releases`]). A message that lists every claim its sender holds
//!   carries the *complete* flag. A receiver whose best heard claim on a task is that
//!   sender's, and whose message no longer lists it, forgets it: the task was released.
//! - **Repacking** ([`Claims::repack_until`]). Up to that round, the refill packs again in
//!   the preference order from every task the robot is not beaten on, held or not, and keeps
//!   the new pack if it raises the robot's own load and both packs fit one message
//!   ([`Claims::repack_room`]; so its messages are complete and the others learn what it
//!   released). A robot whose start holds small uncontested tasks can so trade them for a
//!   larger one that a lower bid holds. The host stops repacking W rounds before the budget
//!   ends (W: the settle window of docs/network.md), so that the conflicts the last repack
//!   makes have the rounds to clear.
//!
//! Without releases, the best heard claim of a task never needs to be forgotten: a robot
//! drops a task only when it hears a better claim on it, so the robot with the best claim on
//! a task keeps it, and a task's best claim in the swarm only grows. A repacking robot may
//! release a task it held best; its complete message says so.
//!
//! [`Claims::end_round_valued`] is also a refill for every round (method
//! `formica-claims-heard`).
//!
//! # Wire format (little-endian, one packet)
//! | bytes | field |
//! |---|---|
//! | 0–1 | sender robot index, u16 |
//! | 2 | bits 0–6: claim count n (at most [`MAX_CLAIMS`]); bit 7 ([`COMPLETE`]): the message lists every claim the sender holds |
//! | 3 + 6k .. 9 + 6k | claim k: task index u16, bid f32 (IEEE 754 bits) |
//! | 3 + 6n .. 11 + 6n | optional: the sender's position x, y (f32 each; [`Claims::position`]) |
//!
//! A message is exactly `3 + 6n` bytes, or `11 + 6n` with a finite position. A message is dropped whole, with a typed
//! [`DropReason`] counted in [`DropCounts`], if it is malformed, comes from an index outside
//! the swarm or from the robot itself, names a task outside the task list, or carries a NaN,
//! negative or infinite bid; the robot keeps working on what it had.
//!
//! # Cost
//! Memory: 7 bytes per task (`T` const: held flag, best heard bid and robot) and 40 bytes
//! (the senders heard, one bit per index modulo 256, and the located range), plus a
//! [`RefillScratch`] (6 bytes per task) for [`Claims::end_round_valued`]. Time per round:
//! O(n) per message heard (O(T·n) for a complete one with releases on), O(T·n) to encode
//! (selection of the n first by priority, no sort), O(T) to drop and refill (O(T log T) for
//! the valued refill). A repack copies the `T` held flags on the stack. The load is summed
//! in f64 (exact for f32 bids whose ratio is below 2^29), and a task is added only if
//! `load + b ≤ C`.

use core::fmt;

/// Bytes of a message header (robot index u16, claim count u8).
pub const HEADER_BYTES: usize = 3;
/// Bytes of one claim (task index u16, bid f32).
pub const CLAIM_BYTES: usize = 6;
/// The smallest packet that carries one claim.
pub const MIN_PACKET_BYTES: usize = HEADER_BYTES + CLAIM_BYTES;
/// Most claims in one message (the count's 7 bits).
pub const MAX_CLAIMS: usize = 127;
/// Bit 7 of the count byte: the message lists every claim its sender holds.
pub const COMPLETE: u8 = 0x80;
/// Bytes of the optional position trailer (x and y, f32 each; [`Claims::position`]).
pub const POSITION_BYTES: usize = 8;
/// The fewest distinct senders on which [`Claims::end_last_round`] trusts its estimate of the
/// robots in range (one sender is one link to judge the radio by). Chosen among 0, 2, 3
/// and 4 on seed-2 scenarios (docs/network.md).
pub const MIN_SENDERS: f32 = 2.0;

/// Bytes of the set of senders heard ([`Claims::senders`]): one bit per robot index modulo 256.
const SENDER_BYTES: usize = 32;

/// `x^e` by squaring.
fn powu(x: f32, mut e: u32) -> f32 {
    let (mut acc, mut base) = (1.0f32, x);
    while e > 0 {
        if e & 1 == 1 {
            acc *= base;
        }
        base *= base;
        e >>= 1;
    }
    acc
}

/// "Nobody": the robot field of a task on which no claim was heard.
pub const NO_ROBOT: u16 = u16::MAX;

/// Claims that fit in a packet of `packet_bytes` bytes (at most 127, the count's range).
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
    if k > MAX_CLAIMS {
        MAX_CLAIMS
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
    /// Reads the *complete* flag of a message (count byte bit 7: the sender holds exactly
    /// the claims listed): a task whose best heard claim is the sender's and that the
    /// message no longer lists was released, and is forgotten (default `false`).
    pub releases: bool,
    /// Up to this round (1-based, counted by [`Claims::end_round`]) the refill may repack:
    /// the robot packs again in `order` from every task it is not beaten on, held or not,
    /// and keeps the new pack if it raises its own load (module header). 0 (the default):
    /// never; `u32::MAX`: every round.
    pub repack_until: u32,
    /// A robot repacks only if it holds at most this many tasks before and after: the claims
    /// one packet carries, so that its messages list its whole pack (complete) and the
    /// others learn exactly what it released (default [`MAX_CLAIMS`]).
    pub repack_room: usize,
    /// [`Claims::end_last_round`] keeps the claims, whatever `min_heard` says, when from
    /// round 2 on the robot estimates that it heard each robot in its radio range at least
    /// once with at least this probability ([`Claims::range_share`]): the radio then lost
    /// few packets, and few messages mean few robots in range (default 0: off).
    pub link_share: f32,
    /// The robot's own position, which [`Claims::encode`] appends to a message after its
    /// claims when the packet has room for it ([`POSITION_BYTES`]; default `None`: never).
    /// A receiver then knows the sender's bid on every task
    /// ([`crate::claims_auction::locate`]).
    pub position: Option<(f32, f32)>,
    round: u32,
    received: u32,
    /// Senders heard since [`Claims::start`], one bit per index modulo 256.
    senders: [u8; SENDER_BYTES],
    /// The largest lower bound on a heard sender's distance ([`Claims::receive_located`]).
    reach: f32,
    /// The workspace area, once a message was read with [`Claims::receive_located`].
    area: f32,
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
            releases: false,
            repack_until: 0,
            repack_room: MAX_CLAIMS,
            link_share: 0.0,
            position: None,
            round: 0,
            received: 0,
            senders: [0; SENDER_BYTES],
            reach: 0.0,
            area: 0.0,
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
        self.round = 0;
        self.received = 0;
        self.senders = [0; SENDER_BYTES];
        self.reach = 0.0;
        self.area = 0.0;
        self.hold(initial, bids)
    }

    /// Holds `decision` (task indices) instead of the current claims; what was heard and
    /// counted is kept. The errors and the empty state on error are [`Claims::start`]'s.
    fn hold(&mut self, decision: &[u16], bids: &[f32]) -> Result<(), ClaimsError> {
        self.held = [false; T];
        self.load = 0.0;
        if bids.len() < usize::from(self.tasks) {
            return Err(ClaimsError::Bids);
        }
        for &j in decision {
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

    /// Messages read since [`Claims::start`] (the dropped ones not counted).
    pub fn received(&self) -> u32 {
        self.received
    }

    /// The bit of `robot` in the set of senders: its index in a swarm of up to 256, else a
    /// hash of it (so that the linear count of [`Claims::senders`] sees spread bits).
    fn sender_bit(&self, robot: u16) -> usize {
        let bits = 8 * SENDER_BYTES;
        if usize::from(self.robots) <= bits {
            usize::from(robot)
        } else {
            // lowbias32 (Wellons): consecutive indices land on unrelated bits
            let mut x = u32::from(robot);
            x ^= x >> 16;
            x = x.wrapping_mul(0x7feb_352d);
            x ^= x >> 15;
            x = x.wrapping_mul(0x846c_a68b);
            x ^= x >> 16;
            x as usize % bits
        }
    }

    /// Distinct senders read since [`Claims::start`]: exact for a swarm of up to 256
    /// robots (one bit per index), else the linear-counting estimate `−256 · ln(z / 256)`
    /// from the z bits still clear (capped at N − 1).
    pub fn senders(&self) -> f32 {
        let bits = (8 * SENDER_BYTES) as f32;
        let set: u32 = self.senders.iter().map(|b| b.count_ones()).sum();
        if usize::from(self.robots) <= 8 * SENDER_BYTES {
            return set as f32;
        }
        let zero = bits - set as f32;
        let cap = f32::from(self.robots - 1);
        if zero < 1.0 {
            return cap;
        }
        crate::float::min(-bits * libm::logf(zero / bits), cap)
    }

    /// The probability that this robot heard a robot in its radio range at least once in
    /// `rounds` rounds, estimated from what it read: with D distinct senders and M messages,
    /// the per-round delivery q solves `q·K / (1 − (1 − q)^K) = M / D` (the mean number of
    /// rounds a sender was heard in, given that it was heard), and the share is
    /// `1 − (1 − q)^K`. It does not depend on how many robots are in range. 0 if nothing
    /// was read, 1 for `rounds` < 2 (one round cannot tell a lossy radio from a short range).
    pub fn range_share(&self, rounds: u32) -> f32 {
        let d = self.senders();
        if d < 1.0 {
            return 0.0;
        }
        if rounds < 2 {
            return 1.0;
        }
        let k = rounds as f32;
        let ratio = self.received as f32 / d;
        if ratio >= k {
            return 1.0;
        }
        // g(q) = qK / (1 − (1 − q)^K) rises from 1 (q → 0) to K (q = 1): bisection
        let miss = |q: f32| powu(1.0 - q, rounds);
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        for _ in 0..32 {
            let q = 0.5 * (lo + hi);
            let g = q * k / (1.0 - miss(q));
            if g < ratio {
                lo = q;
            } else {
                hi = q;
            }
        }
        1.0 - miss(0.5 * (lo + hi))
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
    /// (at most [`MAX_CLAIMS`]), with the [`COMPLETE`] flag if they are all it holds.
    /// Returns the bytes written, 0 if `buf` is shorter than a header. `priority = bids`
    /// announces the highest bids first.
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
    /// // robot 1, two claims (0x80: all it holds), task 1 first
    /// assert_eq!(&buf[..5], &[1, 0, 0x80 | 2, 1, 0]);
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
        let complete = if n == self.held().count() {
            COMPLETE
        } else {
            0
        };
        if let Some(h) = buf.get_mut(..HEADER_BYTES) {
            for (d, s) in h.iter_mut().zip([me[0], me[1], n as u8 | complete]) {
                *d = s;
            }
        }
        let end = HEADER_BYTES + n * CLAIM_BYTES;
        if let (Some((x, y)), Some(slot)) = (self.position, buf.get_mut(end..end + POSITION_BYTES))
        {
            let (x, y) = (x.to_bits().to_le_bytes(), y.to_bits().to_le_bytes());
            for (d, s) in slot.iter_mut().zip(x.iter().chain(y.iter())) {
                *d = *s;
            }
            return end + POSITION_BYTES;
        }
        end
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
                self.received = self.received.saturating_add(1);
                let bit = self.sender_bit(robot);
                if let Some(b) = self.senders.get_mut(bit / 8) {
                    *b |= 1 << (bit % 8);
                }
                for k in 0..n {
                    let (j, b) = claim_at(msg, k);
                    let j = usize::from(j);
                    if let (Some(hb), Some(hr)) = (
                        self.heard_bid.get(j).copied(),
                        self.heard_robot.get(j).copied(),
                    ) {
                        // the sender's own earlier claim is replaced (it may have changed)
                        if hr == NO_ROBOT || hr == robot || beats(b, robot, hb, hr) {
                            if let Some(x) = self.heard_bid.get_mut(j) {
                                *x = b;
                            }
                            if let Some(x) = self.heard_robot.get_mut(j) {
                                *x = robot;
                            }
                        }
                    }
                }
                let complete = msg.get(2).is_some_and(|&c| c & COMPLETE != 0);
                if self.releases && complete {
                    self.forget_released(msg, robot, n);
                }
                Ok(n)
            }
            Err(r) => {
                self.drops.count(r);
                Err(r)
            }
        }
    }

    /// [`Claims::receive`], and, for a message it keeps, a lower bound on how far its sender
    /// is from this robot (`me`, on the tasks of `scn`): a claim `(j, b)` puts the sender at
    /// distance `R_j / b − ε` from task j (the bid is `R_j / (d + ε)`), and this robot is at
    /// its own distance from j, so the two are at least the difference apart. The largest
    /// such bound over every message read is the robot's estimate of its radio range
    /// ([`Claims::located_share`]).
    ///
    /// # Errors
    /// As [`Claims::receive`].
    pub fn receive_located(
        &mut self,
        msg: &[u8],
        scn: &crate::Scenario<'_>,
        me: &crate::Robot,
    ) -> Result<usize, DropReason> {
        let n = self.receive(msg)?;
        let w = scn.world();
        self.area = w.width * w.height;
        for k in 0..n {
            let (j, b) = claim_at(msg, k);
            let Some(t) = scn.tasks().get(usize::from(j)) else {
                continue;
            };
            if b <= 0.0 {
                continue;
            }
            let theirs = t.reward / b - w.eps;
            let mine = crate::float::hypot(me.x - t.x, me.y - t.y);
            let gap = if theirs > mine {
                theirs - mine
            } else {
                mine - theirs
            };
            if gap.is_finite() && gap > self.reach {
                self.reach = gap;
            }
        }
        Ok(n)
    }

    /// The share of the robots within its estimated range that this robot heard at least
    /// once: D distinct senders ([`Claims::senders`]) over `(N − 1) · min(1, π r² / A)`, r the
    /// largest distance bound of [`Claims::receive_located`] and A the workspace area (the
    /// robots spread evenly). On a radio without range limit r is of the workspace's size
    /// and this is D / (N − 1); on a short range, few senders are expected. 0 before a
    /// located message.
    pub fn located_share(&self) -> f32 {
        let d = self.senders();
        if !(self.area > 0.0 && d >= 1.0) {
            return 0.0;
        }
        let disk = core::f32::consts::PI * self.reach * self.reach / self.area;
        let others = f32::from(self.robots - 1);
        let expected = crate::float::max(others * crate::float::min(disk, 1.0), 1.0);
        crate::float::min(d / expected, 1.0)
    }

    /// Forgets every best heard claim of `robot` on a task its complete message `msg` (of
    /// `n` checked claims) does not list: the sender released it.
    fn forget_released(&mut self, msg: &[u8], robot: u16, n: usize) {
        let tasks = usize::from(self.tasks);
        for j in 0..tasks {
            if self.heard_robot.get(j).copied() != Some(robot) {
                continue;
            }
            let listed = (0..n).any(|k| usize::from(claim_at(msg, k).0) == j);
            if !listed {
                if let Some(x) = self.heard_robot.get_mut(j) {
                    *x = NO_ROBOT;
                }
                if let Some(x) = self.heard_bid.get_mut(j) {
                    *x = 0.0;
                }
            }
        }
    }

    /// The sender and claim count of a valid message.
    fn check(&self, msg: &[u8]) -> Result<(u16, usize), DropReason> {
        let (Some(&r0), Some(&r1), Some(&count)) = (msg.first(), msg.get(1), msg.get(2)) else {
            return Err(DropReason::Malformed);
        };
        let n = usize::from(count & !COMPLETE);
        let claims_end = HEADER_BYTES + n * CLAIM_BYTES;
        if msg.len() == claims_end + POSITION_BYTES {
            if !position_at(msg, claims_end).is_some_and(|(x, y)| x.is_finite() && y.is_finite()) {
                return Err(DropReason::Malformed);
            }
        } else if msg.len() != claims_end {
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

    /// Drops every held task with a better heard claim; returns how many.
    fn drop_beaten(&mut self, bids: &[f32]) -> u16 {
        let mut dropped = 0u16;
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
                dropped = dropped.saturating_add(1);
            }
        }
        if dropped > 0 && self.held.iter().take(tasks).all(|h| !h) {
            self.load = 0.0; // no rounding residue on an empty knapsack
        }
        dropped
    }

    /// Takes each task of `order` that is not held, not beaten, has a finite positive bid
    /// and fits the remaining capacity; with [`Claims::free_first`], in two passes (the
    /// tasks nobody was heard claiming first). Returns how many were taken.
    fn fill(&mut self, bids: &[f32], order: &[u16]) -> u16 {
        let mut added = 0u16;
        let tasks = usize::from(self.tasks);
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
                added = added.saturating_add(1);
            }
        }
        added
    }

    /// Ends a round (module header): drops every held task with a better heard claim, then
    /// walks `order` (this robot's preference order, task indices) and takes each task not
    /// held, not beaten, with a finite positive bid that fits the remaining capacity (free
    /// tasks first, [`Claims::free_first`]). Indices outside the task list are skipped.
    pub fn end_round(&mut self, bids: &[f32], order: &[u16]) -> RoundChange {
        self.round = self.round.saturating_add(1);
        let dropped = self.drop_beaten(bids);
        if self.round <= self.repack_until {
            return self.repack(bids, order, dropped);
        }
        let added = self.fill(bids, order);
        RoundChange { dropped, added }
    }

    /// Packs again in `order` (one pass) from the tasks not beaten, held or not; keeps that
    /// pack if its load is higher and both packs fit one message ([`Claims::repack_room`]),
    /// else refills as [`Claims::end_round`] does. The change
    /// counts what differs from the held set (after `dropped` drops).
    fn repack(&mut self, bids: &[f32], order: &[u16], dropped: u16) -> RoundChange {
        let (before, before_load) = (self.held, self.load);
        let before_count = self.held().count();
        let free_first = self.free_first;
        self.held = [false; T];
        self.load = 0.0;
        self.free_first = false;
        self.fill(bids, order);
        self.free_first = free_first;
        if self.load <= before_load
            || self.held().count() > self.repack_room
            || before_count > self.repack_room
        {
            // no gain: keep what it held, topped up as a plain refill
            self.held = before;
            self.load = before_load;
            let added = self.fill(bids, order);
            return RoundChange { dropped, added };
        }
        self.changes_since(&before, dropped)
    }

    /// What differs between `before` and the held set, on top of `dropped` drops.
    fn changes_since(&self, before: &[bool; T], dropped: u16) -> RoundChange {
        let mut change = RoundChange { dropped, added: 0 };
        for (&was, &now) in before
            .iter()
            .zip(self.held.iter())
            .take(usize::from(self.tasks))
        {
            if was && !now {
                change.dropped = change.dropped.saturating_add(1);
            } else if now && !was {
                change.added = change.added.saturating_add(1);
            }
        }
        change
    }

    /// Ends a round with a refill ranked by what was heard: drops as
    /// [`Claims::end_round`], then values every task it may take at `(b − c)` if it heard a
    /// lower claim `c` on it (a competitor is known: taking the task adds exactly that) and
    /// at `values[j]` (the communication-free rule's predicted value `b − ĥ`) if it heard
    /// none, ranks them by value / bid ([`crate::knapsack::preference_order`]: ratio, then
    /// value, then index; the tasks without value after, by bid), and fills in that order.
    /// `scratch` is overwritten. O(T log T).
    pub fn end_round_valued(
        &mut self,
        bids: &[f32],
        values: &[f32],
        scratch: &mut RefillScratch<T>,
    ) -> RoundChange {
        let dropped = self.drop_beaten(bids);
        let tasks = usize::from(self.tasks);
        for j in 0..tasks {
            let b = bids.get(j).copied().unwrap_or(0.0);
            let held = self.held.get(j).copied().unwrap_or(true);
            let a = if held || self.beaten(j, b) {
                0.0
            } else {
                match (self.heard_robot.get(j), self.heard_bid.get(j)) {
                    (Some(&r), Some(&c)) if r != NO_ROBOT => b - c,
                    _ => values.get(j).copied().unwrap_or(0.0),
                }
            };
            if let Some(x) = scratch.value.get_mut(j) {
                *x = a;
            }
        }
        let (value, order) = (
            scratch.value.get(..tasks).unwrap_or_default(),
            scratch.order.get_mut(..tasks).unwrap_or_default(),
        );
        let k = crate::knapsack::preference_order(
            value,
            bids.get(..tasks).unwrap_or_default(),
            self.capacity,
            order,
        );
        let order = scratch.order.get(..k).unwrap_or_default();
        let added = self.fill(bids, order);
        RoundChange { dropped, added }
    }
}

impl<const T: usize> Claims<T> {
    /// Forgets every claim heard so far (what was counted is kept): a robot that holds a
    /// decision computed from the senders' positions ([`crate::claims_auction`]) planned
    /// with what they would hold, and their earlier claims no longer say it.
    pub fn forget_heard(&mut self) {
        self.heard_bid = [0.0; T];
        self.heard_robot = [NO_ROBOT; T];
    }

    /// Holds `decision` (task indices, in order) instead of the current claims, taking each
    /// task that fits the capacity with this robot's own `bids` and skipping the others
    /// (a decision computed from a located position, [`crate::claims_auction`], may exceed
    /// the capacity by a rounding); what was heard and counted is kept. Returns what changed.
    ///
    /// # Errors
    /// [`ClaimsError::Bids`] for a short bid row, [`ClaimsError::StartTask`] for an index
    /// outside the task list (the state then holds nothing).
    pub fn hold_decision(
        &mut self,
        decision: &[u16],
        bids: &[f32],
    ) -> Result<RoundChange, ClaimsError> {
        let before = self.held;
        self.held = [false; T];
        self.load = 0.0;
        if bids.len() < usize::from(self.tasks) {
            return Err(ClaimsError::Bids);
        }
        let cap = f64::from(self.capacity);
        for &j in decision {
            let Some(h) = self.held.get_mut(usize::from(j)).filter(|_| j < self.tasks) else {
                self.held = [false; T];
                self.load = 0.0;
                return Err(ClaimsError::StartTask);
            };
            let b = f64::from(bids.get(usize::from(j)).copied().unwrap_or(0.0));
            if !*h && b > 0.0 && self.load + b <= cap {
                *h = true;
                self.load += b;
            }
        }
        Ok(self.changes_since(&before, 0))
    }

    /// Ends the last round of a budget (method `formica-claims`, module header "Last
    /// round"): if fewer than `min_heard` messages were read since the start, and (with
    /// [`Claims::link_share`] set) the robot does not estimate that it heard the robots in
    /// its range well (after one round [`Claims::located_share`], after more
    /// [`Claims::range_share`] of this round count, below `link_share`, or it heard fewer
    /// than [`MIN_SENDERS`] distinct senders), the robot
    /// holds its communication-free decision `fallback` instead of its claims (the radio
    /// told it too little to trust them); then it drops and refills as
    /// [`Claims::end_round_valued`] does, with `values` the communication-free rule's
    /// values `b − ĥ`. No claim made here is ever announced, so the refill's ranking by
    /// value is what keeps it from the tasks every robot would take.
    ///
    /// # Errors
    /// [`ClaimsError::StartTask`] if `fallback` names a task outside the task list (the
    /// robot then holds nothing, and the refill fills its knapsack).
    pub fn end_last_round(
        &mut self,
        bids: &[f32],
        values: &[f32],
        fallback: &[u16],
        min_heard: u32,
        scratch: &mut RefillScratch<T>,
    ) -> Result<RoundChange, ClaimsError> {
        let rounds = self.round.saturating_add(1);
        // one round: located senders; more: how often each sender was heard
        let in_range = self.link_share > 0.0
            && self.senders() >= MIN_SENDERS
            && if rounds >= 2 {
                self.range_share(rounds) >= self.link_share
            } else {
                self.located_share() >= self.link_share
            };
        if self.received >= min_heard || in_range {
            return Ok(self.end_round_valued(bids, values, scratch));
        }
        let before = self.held;
        let held = self.hold(fallback, bids);
        self.end_round_valued(bids, values, scratch);
        held.map(|()| self.changes_since(&before, 0))
    }
}

/// Scratch of [`Claims::end_round_valued`] for up to `T` tasks (6 bytes per task).
#[derive(Debug, Clone)]
pub struct RefillScratch<const T: usize> {
    value: [f32; T],
    order: [u16; T],
}

impl<const T: usize> RefillScratch<T> {
    /// Zeroed scratch.
    pub const fn new() -> Self {
        Self {
            value: [0.0; T],
            order: [0; T],
        }
    }
}

impl<const T: usize> Default for RefillScratch<T> {
    fn default() -> Self {
        Self::new()
    }
}

/// The position trailer at byte `at` of a message, if the message holds one there.
pub(crate) fn position_at(msg: &[u8], at: usize) -> Option<(f32, f32)> {
    let b = msg.get(at..at + POSITION_BYTES)?;
    let f = |i: usize| {
        let w = [*b.get(i)?, *b.get(i + 1)?, *b.get(i + 2)?, *b.get(i + 3)?];
        Some(f32::from_bits(u32::from_le_bytes(w)))
    };
    Some((f(0)?, f(4)?))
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
        with_flag(robot, claims, 0)
    }

    /// A message that lists every claim of its sender.
    fn complete(robot: u16, claims: &[(u16, f32)]) -> heapless::Vec<u8, 64> {
        with_flag(robot, claims, COMPLETE)
    }

    fn with_flag(robot: u16, claims: &[(u16, f32)], flag: u8) -> heapless::Vec<u8, 64> {
        let mut v = heapless::Vec::new();
        let r = robot.to_le_bytes();
        v.extend_from_slice(&[r[0], r[1], claims.len() as u8 | flag])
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
            complete(0, &[(1, 0.3), (3, 0.3), (2, 0.2), (0, 0.1)])[..]
        );
        // a 9-byte buffer carries the best claim only, without the complete flag
        let mut small = [0u8; 14];
        assert_eq!(a.encode(&bids, &bids, &mut small), 9);
        assert_eq!(small[..9], msg(0, &[(1, 0.3)])[..]);
        assert_eq!(a.encode(&bids, &bids, &mut [0u8; 2]), 0);
        // another priority: task 0 first, NaN last, the bids unchanged
        let prio = [0.9, f32::NAN, 0.5, 0.1];
        let n = a.encode(&bids, &prio, &mut buf);
        assert_eq!(
            buf[..n],
            complete(0, &[(0, 0.1), (2, 0.2), (3, 0.3), (1, 0.3)])[..]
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
    fn a_complete_message_releases_what_it_no_longer_lists() {
        let bids = [0.2, 0.2, 0.2, 0.2];
        let mut c = Claims::<4>::new(2, 3, 4, 1.0).unwrap();
        c.start(&[], &bids).unwrap();
        c.releases = true;
        c.receive(&complete(0, &[(0, 0.3), (1, 0.3)])).unwrap();
        c.receive(&msg(1, &[(2, 0.4)])).unwrap();
        // robot 0 now lists task 1 only: task 0 was released and is forgotten
        c.receive(&complete(0, &[(1, 0.3)])).unwrap();
        assert_eq!(c.heard(0), (0.0, NO_ROBOT));
        assert_eq!(c.heard(1), (0.3, 0));
        // an incomplete message releases nothing
        c.receive(&msg(1, &[(3, 0.4)])).unwrap();
        assert_eq!(c.heard(2), (0.4, 1));
        // robot 1 lists nothing of task 2 in a complete message: forgotten; 3 too
        c.receive(&complete(1, &[])).unwrap();
        assert_eq!((c.heard(2), c.heard(3)), ((0.0, NO_ROBOT), (0.0, NO_ROBOT)));
        // without `releases` the flag is read as a plain message
        let mut d = Claims::<4>::new(2, 3, 4, 1.0).unwrap();
        d.start(&[], &bids).unwrap();
        d.receive(&complete(0, &[(0, 0.3)])).unwrap();
        d.receive(&complete(0, &[])).unwrap();
        assert_eq!(d.heard(0), (0.3, 0));
        // the count's flag bit does not change the length check
        assert_eq!(
            d.receive(&complete(0, &[(1, 0.3)])[..8]),
            Err(DropReason::Malformed)
        );
    }

    #[test]
    fn repacking_raises_the_load_and_stops_after_its_round() {
        // capacity 0.5; holds task 0 (0.25) and task 1 (0.125): load 0.375. Task 2 (0.5) is
        // free; robot 1 claims task 3 (0.0625) higher
        let bids = [0.25, 0.125, 0.5, 0.0625];
        let order = [2u16, 0, 1, 3]; // by bid
        let mut c = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        c.start(&[0, 1], &bids).unwrap();
        c.receive(&msg(1, &[(3, 0.3)])).unwrap();
        // the plain refill cannot use what is left
        let mut plain = c.clone();
        assert_eq!(plain.end_round(&bids, &order), RoundChange::default());
        // repacking in round 1 packs 2 alone: a higher load; 0 and 1 are released
        c.repack_until = 1;
        assert_eq!(
            c.end_round(&bids, &order),
            RoundChange {
                dropped: 2,
                added: 1
            }
        );
        assert!(c.holds(2) && !c.holds(0) && !c.holds(1));
        assert_eq!(c.load(), 0.5);
        // a repack that would not raise the load (0 + 1 + 3 = 0.4375 < 0.5) keeps task 2
        let mut k = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        k.start(&[2], &bids).unwrap();
        k.repack_until = u32::MAX;
        assert_eq!(k.end_round(&bids, &[0, 1, 2, 3]), RoundChange::default());
        assert!(k.holds(2));
        // a repack of more tasks than one message carries is not kept (nor one from a pack
        // that large)
        let mut m = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        m.start(&[2], &[0.25, 0.125, 0.0625, 0.0625]).unwrap();
        m.repack_until = 1;
        m.repack_room = 2;
        let few = [0.25, 0.125, 0.0625, 0.0625];
        assert_eq!(m.end_round(&few, &[0, 1, 2, 3]).dropped, 0);
        assert!(m.holds(2) && m.held().count() == 4); // the plain refill took the rest
        let big = [0.5, 0.125, 0.0625, 0.0625];
        let mut o = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        o.start(&[1, 2, 3], &big).unwrap();
        o.repack_until = 1;
        o.repack_room = 2;
        // task 0 alone would be a higher load, but three held tasks did not fit one message
        assert_eq!(o.end_round(&big, &[0, 1, 2, 3]), RoundChange::default());
        o.repack_room = 3;
        o.start(&[1, 2, 3], &big).unwrap();
        assert_eq!(o.end_round(&big, &[0, 1, 2, 3]).added, 1);
        assert!(o.holds(0) && o.held().count() == 1);
        // after round `repack_until` the refill is plain again
        let mut r = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        r.repack_until = 1;
        r.start(&[0, 1], &bids).unwrap();
        r.end_round(&bids, &[0, 1, 3, 2]); // round 1: the repack adds 3 (0.4375)
        assert!(r.holds(0) && r.holds(1) && r.holds(3));
        assert_eq!(r.end_round(&bids, &order), RoundChange::default()); // round 2
        assert!(!r.holds(2));
        // `start` counts rounds from 0 again: round 1 repacks
        r.start(&[0, 1], &bids).unwrap();
        assert_eq!(r.end_round(&bids, &order).added, 1);
        assert!(r.holds(2));
    }

    #[test]
    fn the_valued_refill_ranks_by_what_was_heard() {
        // capacity 0.5; bids 0.25 / 0.25 / 0.125 / 0.25; rule values (b − ĥ) 0.05 / 0.2 /
        // 0.1 / 0.2 (ratios 0.2 / 0.8 / 0.8 / 0.8)
        let bids = [0.25, 0.25, 0.125, 0.25];
        let values = [0.05, 0.2, 0.1, 0.2];
        let heard = msg(0, &[(0, 0.02), (1, 0.5)]);
        let mut c = Claims::<4>::new(1, 3, 4, 0.5).unwrap();
        c.start(&[], &bids).unwrap();
        // task 0 heard at 0.02 from robot 0: worth 0.23 (ratio 0.92); task 1 heard higher
        c.receive(&heard).unwrap();
        let mut s = RefillScratch::<4>::new();
        // free first: 3 (0.8, the larger value), then 2 (0.8): 0.375; then 0 does not fit
        let change = c.end_round_valued(&bids, &values, &mut s);
        assert_eq!(change.added, 2);
        assert!(c.holds(3) && c.holds(2) && !c.holds(0) && !c.holds(1));
        // one pass: 0 (0.92), then 3: 0.5; then 2 does not fit
        let mut d = Claims::<4>::new(1, 3, 4, 0.5).unwrap();
        d.start(&[], &bids).unwrap();
        d.free_first = false;
        d.receive(&heard).unwrap();
        d.end_round_valued(&bids, &values, &mut s);
        assert!(d.holds(0) && d.holds(3) && !d.holds(2) && !d.holds(1));
        assert_eq!(d.load(), 0.5);
    }

    /// The bids and rule values of the last-round tests.
    const LAST_BIDS: [f32; 4] = [0.25, 0.25, 0.125, 0.25];
    const LAST_VALUES: [f32; 4] = [0.05, 0.2, 0.1, 0.2];

    /// Robot 1 of 3 claiming task 0, having read robot 0's claim on task 1 at 0.5.
    fn claiming_task_0() -> Claims<4> {
        let mut c = Claims::<4>::new(1, 3, 4, 0.5).unwrap();
        c.start(&[0], &LAST_BIDS).unwrap();
        assert_eq!(c.received(), 0);
        c.receive(&msg(0, &[(1, 0.5)])).unwrap();
        c
    }

    #[test]
    fn the_last_round_keeps_the_claims_of_a_robot_that_heard_enough() {
        let (bids, values) = (LAST_BIDS, LAST_VALUES);
        let mut c = claiming_task_0();
        // a refused message is not counted
        assert!(c.receive(&msg(7, &[(1, 0.5)])).is_err());
        assert_eq!(c.received(), 1);
        let mut s = RefillScratch::<4>::new();
        // one message read, one needed: the claims stay and the refill adds 3 (free, 0.8)
        let change = c.end_last_round(&bids, &values, &[2], 1, &mut s).unwrap();
        assert_eq!(
            change,
            RoundChange {
                dropped: 0,
                added: 1
            }
        );
        assert!(c.holds(0) && c.holds(3) && !c.holds(1) && !c.holds(2));
    }

    #[test]
    fn the_last_round_falls_back_on_the_rule_when_the_radio_said_too_little() {
        let (bids, values) = (LAST_BIDS, LAST_VALUES);
        let mut c = claiming_task_0();
        let mut s = RefillScratch::<4>::new();
        // two messages needed: it holds the rule's decision {1, 2} instead; 1 is beaten
        // (dropped), then the valued refill takes 3 (ratio 0.8, free); 0 no longer fits
        let change = c
            .end_last_round(&bids, &values, &[1, 2], 2, &mut s)
            .unwrap();
        assert_eq!(
            change,
            RoundChange {
                dropped: 1,
                added: 2
            }
        );
        assert!(c.holds(2) && c.holds(3) && !c.holds(0) && !c.holds(1));
        assert_eq!(c.load(), 0.375);
        // a fallback naming an unknown task: typed error, and the robot still fills
        let mut d = Claims::<4>::new(1, 3, 4, 0.5).unwrap();
        d.start(&[0], &bids).unwrap();
        assert_eq!(
            d.end_last_round(&bids, &values, &[9], 1, &mut s),
            Err(ClaimsError::StartTask)
        );
        assert!(d.load() > 0.0 && d.load() <= 0.5);
    }

    #[test]
    fn senders_are_counted_once_and_the_delivery_is_solved_for() {
        let mut c = Claims::<4>::new(0, 4, 4, 1.0).unwrap();
        c.start(&[], &[0.1; 4]).unwrap();
        assert_eq!((c.senders(), c.range_share(2)), (0.0, 0.0));
        for _ in 0..2 {
            c.receive(&msg(1, &[(0, 0.2)])).unwrap();
            c.receive(&msg(2, &[(1, 0.2)])).unwrap();
        }
        // two senders, each heard in both rounds: a perfect radio
        assert_eq!((c.senders(), c.received()), (2.0, 4));
        assert_eq!(c.range_share(2), 1.0);
        // one round tells nothing
        assert_eq!(c.range_share(1), 1.0);
        // a third sender heard once: M / D = 5/3 = 2 / (2 − q), so q = 0.8 and the share is
        // 1 − 0.2² = 0.96
        c.receive(&msg(3, &[(2, 0.2)])).unwrap();
        assert!(
            (c.range_share(2) - 0.96).abs() < 1e-4,
            "{}",
            c.range_share(2)
        );
        // a refused message counts no sender; `start` forgets them
        assert!(c.receive(&msg(9, &[(2, 0.2)])).is_err());
        assert_eq!(c.senders(), 3.0);
        c.start(&[], &[0.1; 4]).unwrap();
        assert_eq!(c.senders(), 0.0);
    }

    #[test]
    fn senders_of_a_large_swarm_are_estimated() {
        let mut c = Claims::<4>::new(0, 2000, 4, 1.0).unwrap();
        c.start(&[], &[0.1; 4]).unwrap();
        for r in 1..=300u16 {
            c.receive(&msg(r, &[(0, 0.2)])).unwrap();
        }
        let d = c.senders();
        assert!((d - 300.0).abs() < 30.0, "{d}"); // 307.6
        for r in 301..=1999u16 {
            c.receive(&msg(r, &[(0, 0.2)])).unwrap();
        }
        assert!(c.senders() <= 1999.0 && c.senders() > 900.0);
    }

    /// Tasks of reward 1 on the x axis of a 100 × 100 workspace with 5 robots (ε = 0.5).
    const LINE: [crate::Task; 4] = [
        crate::Task {
            x: 10.0,
            y: 0.0,
            reward: 1.0,
        },
        crate::Task {
            x: 20.0,
            y: 0.0,
            reward: 1.0,
        },
        crate::Task {
            x: 90.0,
            y: 0.0,
            reward: 1.0,
        },
        crate::Task {
            x: 0.0,
            y: 90.0,
            reward: 1.0,
        },
    ];

    #[test]
    fn located_senders_tell_a_short_range_from_a_lossy_radio() {
        let world = crate::World {
            width: 100.0,
            height: 100.0,
            robots: 5,
            eps: 0.5,
        };
        let scn = crate::Scenario::new(&LINE, world).unwrap();
        let me = crate::Robot {
            x: 0.0,
            y: 0.0,
            capacity: 1.0,
        };
        let mut c = Claims::<4>::new(0, 5, 4, 1.0).unwrap();
        c.start(&[], &[0.1; 4]).unwrap();
        assert_eq!(c.located_share(), 0.0);
        // robot 1 sits 2 from task 0 (bid 1 / 2.5): at least 10 − 2 = 8 from this robot;
        // within 8 of it, 4 · π · 64 / 10⁴ < 1 robot is expected: the one heard is all
        let near = msg(1, &[(0, 1.0 / 2.5)]);
        assert_eq!(c.receive_located(&near, &scn, &me), Ok(1));
        assert_eq!(c.located_share(), 1.0);
        // robot 2 sits 1 from task 2 (at 90): at least 89 away, so about every other robot
        // is in range, and 2 of 4 were heard
        let far = msg(2, &[(2, 1.0 / 1.5)]);
        c.receive_located(&far, &scn, &me).unwrap();
        assert!(
            (c.located_share() - 0.5).abs() < 1e-6,
            "{}",
            c.located_share()
        );
        // a refused message locates nothing
        assert!(c.receive_located(&msg(7, &[(3, 1.0)]), &scn, &me).is_err());
        assert!((c.located_share() - 0.5).abs() < 1e-6);
    }

    #[test]
    fn the_last_round_trusts_a_robot_that_heard_few_but_heard_them_well() {
        let (bids, values) = (LAST_BIDS, LAST_VALUES);
        let mut s = RefillScratch::<4>::new();
        // two rounds, robots 0 and 2 heard in both: too few messages (5 needed), but
        // perfect links; with link_share the claims stay
        let mut heard_twice = |link: f32, senders: &[u16]| {
            let mut c = claiming_task_0();
            c.link_share = link;
            let low = msg(2, &[(1, 0.1)]);
            if senders.contains(&2) {
                c.receive(&low).unwrap();
            }
            c.end_round(&bids, &[2]);
            for &r in senders {
                let m = if r == 0 {
                    msg(0, &[(1, 0.5)])
                } else {
                    low.clone()
                };
                c.receive(&m).unwrap();
            }
            c.end_last_round(&bids, &values, &[1, 2], 5, &mut s)
                .unwrap();
            c
        };
        let c = heard_twice(0.3, &[0, 2]);
        assert!(c.holds(0) && !c.holds(1));
        // without it the robot falls back on the rule's decision {1, 2} (1 beaten)
        let c = heard_twice(0.0, &[0, 2]);
        assert!(!c.holds(0) && c.holds(2));
        // one sender is too few to judge the radio by
        let c = heard_twice(0.3, &[0]);
        assert!(!c.holds(0) && c.holds(2));
    }

    #[test]
    fn the_position_rides_after_the_claims_when_the_packet_has_room() {
        let bids = [0.1, 0.3, 0.2, 0.05];
        let mut c = Claims::<4>::new(1, 3, 4, 1.0).unwrap();
        c.start(&[1, 2], &bids).unwrap();
        c.position = Some((12.5, -0.0));
        let mut buf = [0u8; 60];
        let n = c.encode(&bids, &bids, &mut buf);
        assert_eq!(n, HEADER_BYTES + 2 * CLAIM_BYTES + POSITION_BYTES);
        assert_eq!(position_at(&buf[..n], 15), Some((12.5, -0.0)));
        // a receiver reads the claims as before
        let mut r = Claims::<4>::new(0, 3, 4, 1.0).unwrap();
        r.start(&[], &bids).unwrap();
        assert_eq!(r.receive(&buf[..n]), Ok(2));
        assert_eq!(r.heard(1), (0.3, 1));
        // no room for it: the claims alone
        let mut short = [0u8; 20];
        assert_eq!(c.encode(&bids, &bids, &mut short), 15);
        // a non-finite position, or a trailer of another length, is malformed
        let mut bad = buf;
        bad[15..19].copy_from_slice(&f32::NAN.to_bits().to_le_bytes());
        assert_eq!(r.receive(&bad[..n]), Err(DropReason::Malformed));
        assert_eq!(r.receive(&buf[..n - 1]), Err(DropReason::Malformed));
        assert_eq!(r.drops().malformed, 2);
    }

    #[test]
    fn a_held_decision_fits_the_own_bids_and_forgetting_keeps_the_counts() {
        let bids = [0.25, 0.2, 0.2, 0.1];
        let mut c = Claims::<4>::new(0, 2, 4, 0.5).unwrap();
        c.start(&[3], &bids).unwrap();
        c.receive(&msg(1, &[(0, 0.9)])).unwrap();
        // 0 and 1 fit (0.45), 2 would exceed 0.5: skipped; 3 is released
        let change = c.hold_decision(&[0, 1, 2], &bids).unwrap();
        assert_eq!(
            change,
            RoundChange {
                dropped: 1,
                added: 2
            }
        );
        assert!(c.holds(0) && c.holds(1) && !c.holds(2) && !c.holds(3));
        assert!((c.load() - 0.45).abs() < 1e-7);
        assert_eq!(c.hold_decision(&[9], &bids), Err(ClaimsError::StartTask));
        assert_eq!(c.held().count(), 0);
        assert_eq!(c.hold_decision(&[0], &bids[..2]), Err(ClaimsError::Bids));
        // forgetting what was heard keeps what was counted
        assert_eq!(c.heard(0), (0.9, 1));
        c.forget_heard();
        assert_eq!(
            (c.heard(0), c.received(), c.senders()),
            ((0.0, NO_ROBOT), 1, 1.0)
        );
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
