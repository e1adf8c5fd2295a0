//! Method `cbba`: the Consensus-Based Bundle Algorithm (Choi, Brunet and How, "Consensus-based
//! decentralized auctions for robust task allocation", IEEE T-RO 2009) over the radio of
//! [`crate::network`] (issue 17, docs/network.md).
//!
//! # Algorithm
//! Robot i keeps its bundle (tasks in the order it added them), winning bids `y_i` and
//! winners `z_i` (one per task, "none" at the start) and timestamps `s_i` (one per robot: the
//! round of the newest information from it). Each round:
//! 1. **Bundle building.** While some task fits: the marginal score of task j is its bid
//!    `c_ij = b_ij` if `load_i + b_ij ≤ C_i` (an additive score under a knapsack: adding tasks
//!    never raises a marginal score, so the diminishing-marginal-gain condition holds), else
//!    0. Among tasks not in the bundle whose `(c_ij, i)` beats `(y_ij, z_ij)` (a higher bid;
//!    equal bids go to the lower robot index, as in [`crate::auction`]), add the one with the
//!    largest `c_ij` (ties: lower task), set `y_ij = c_ij`, `z_ij = i`.
//! 2. **Consensus.** Every robot broadcasts its full state `(y_i, z_i, s_i)`; a receiver i
//!    processes the messages it got, senders in index order, each task with the update /
//!    reset / leave table of the paper (Table 1; [`decide`]), using the timestamps as they
//!    were before that message, then sets `s_ik` to the round and `s_im = max(s_im, s_km)`.
//! 3. **Release.** If i no longer wins a task of its bundle, that task and every task added
//!    after it leave the bundle, and the later ones are reset (`y = 0`, `z = none`).
//!
//! When the budget ends (or the run settled, [`crate::network`]), each working robot runs one
//! last bundle-building step on what it believes and executes its bundle; a task held by
//! several robots counts once ([`crate::metrics`]). With a perfect network CBBA converges to
//! the sequential greedy auction's allocation (the paper's Theorem 1 under the
//! diminishing-marginal-gain condition), i.e. exactly [`crate::auction::sequential_auction`]:
//! tested on seeded scenarios.
//!
//! # Message
//! Full state: sender u16, then per task winner u16 + bid f32, then per robot a u16
//! timestamp: `2 + 6T + 2N` bytes (418 at 16 × 64: 7 packets of 60 bytes; 25 090 at
//! 256 × 4096: 419 packets).
//!
//! # Cost
//! Bundle building scans each robot's positive bids in descending order (sorted once per
//! run) from the first that fits, so it stops at the first free task. A receiver reads a
//! message only where it matters ([`Reading::Sparse`]): each round has a reference view, the
//! per-task majority of the round's messages; a task on which both sender and receiver hold
//! the reference is equal on both, and the update table leaves an equal task alone, so only
//! the tasks where either differs from it are read, and off the sender's own differences its
//! view is read from the (small, cached) reference. That is exact (tested against the dense
//! reading, bit for bit, on lossy, bursty, range-limited and failing radios), and it is what
//! brings a 256 × 4096 scenario from about a minute to seconds (docs/network.md, Cost).
//! Timestamps cost O(N) per message received. Receivers are updated in parallel (rayon)
//! above 2^16 state entries.

use crate::network::{NetCounts, NetError, Network};
use crate::policy::{Allocation, Policy, PolicyError, RunInfo};
use crate::scenario::ScenarioData;
use rayon::prelude::*;

/// "No winner".
pub const NONE: u16 = u16::MAX;

/// Bytes of one full-state message for `robots` robots and `tasks` tasks.
pub fn message_bytes(robots: usize, tasks: usize) -> usize {
    2 + 6 * tasks + 2 * robots
}

/// Whether claim `(b1, r1)` beats `(b2, r2)`: a higher bid, or an equal bid of a lower robot.
#[inline]
fn beats(b1: f32, r1: u16, b2: f32, r2: u16) -> bool {
    b1 > b2 || (b1 == b2 && r1 < r2)
}

/// What a receiver does with one task of one message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Action {
    /// Keep its own `(y, z)`.
    Leave,
    /// Take the sender's `(y, z)`.
    Update,
    /// Set `y = 0`, `z = none`.
    Reset,
}

/// The update table (Choi, Brunet and How 2009, Table 1) for receiver `i` and sender `k` on
/// one task: the sender believes `(yk, zk)`, the receiver `(yi, zi)`; `sk(m)` and `si(m)` are
/// their timestamps of robot m. Bids are compared with `beats` (ties: lower robot index).
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn decide(
    i: u16,
    k: u16,
    (yk, zk): (f32, u16),
    (yi, zi): (f32, u16),
    sk: impl Fn(u16) -> u32,
    si: impl Fn(u16) -> u32,
) -> Action {
    use Action::{Leave, Reset, Update};
    let newer = |m: u16| sk(m) > si(m);
    if zk == k {
        if zi == i {
            if beats(yk, zk, yi, zi) {
                Update
            } else {
                Leave
            }
        } else if zi == k || zi == NONE || newer(zi) || beats(yk, zk, yi, zi) {
            Update
        } else {
            Leave
        }
    } else if zk == i {
        if zi == k {
            Reset
        } else if zi == i || zi == NONE {
            Leave
        } else if newer(zi) {
            Reset
        } else {
            Leave
        }
    } else if zk == NONE {
        if zi == k {
            Update
        } else if zi == i || zi == NONE {
            Leave
        } else if newer(zi) {
            Update
        } else {
            Leave
        }
    } else {
        // the sender believes a third robot m = zk wins
        let m = zk;
        if zi == i {
            if newer(m) && beats(yk, zk, yi, zi) {
                Update
            } else {
                Leave
            }
        } else if zi == k {
            if newer(m) {
                Update
            } else {
                Reset
            }
        } else if zi == m || zi == NONE {
            if newer(m) {
                Update
            } else {
                Leave
            }
        } else {
            let n = zi;
            if newer(m) && (newer(n) || beats(yk, zk, yi, zi)) {
                Update
            } else if newer(n) && si(m) > sk(m) {
                Reset
            } else {
                Leave
            }
        }
    }
}

/// One robot's CBBA state, borrowed row by row from the swarm's flat arrays.
struct Row<'a> {
    i: u16,
    bids: &'a [f32],
    /// The positive bids `(bid, task)` by bid, descending (ties: lower task).
    order: &'a [(f32, u16)],
    cap: f64,
    y: &'a mut [f32],
    z: &'a mut [u16],
    s: &'a mut [u32],
    bundle: &'a mut Vec<u16>,
    load: &'a mut f64,
}

impl Row<'_> {
    /// The task bundle building would add next on top of a prefix of load `load`: the
    /// largest bid that fits and beats the robot's current view of the task (ties: lower
    /// task). Tasks of the bundle from position `from` on count as available (the robot's own
    /// claim on them is no obstacle); tasks before it are taken.
    fn next_task(&self, load: f64, from: usize) -> Option<(f32, usize)> {
        // `order` holds the positive bids by bid, descending (ties: lower task): the tasks
        // that fit are a suffix of it, and the first free one there is the answer
        let fits = self
            .order
            .partition_point(|&(c, _)| load + f64::from(c) > self.cap);
        self.order.get(fits..)?.iter().find_map(|&(c, j)| {
            let free = if self.z[usize::from(j)] == self.i {
                !self.bundle[..from].contains(&j)
            } else {
                beats(c, self.i, self.y[usize::from(j)], self.z[usize::from(j)])
            };
            free.then_some((c, usize::from(j)))
        })
    }

    /// Bundle building (module header): with `revalidate`, first the check that every bundle
    /// position still holds what the greedy step would pick there (else that position and
    /// the rest are released), then tasks are added while one fits; whether anything changed.
    fn build(&mut self, revalidate: bool) -> bool {
        let mut changed = false;
        if revalidate {
            let mut load = 0.0f64;
            for n in 0..self.bundle.len() {
                let here = usize::from(self.bundle[n]);
                if self.next_task(load, n).map(|(_, j)| j) != Some(here) {
                    for &j in &self.bundle[n..] {
                        self.y[usize::from(j)] = 0.0;
                        self.z[usize::from(j)] = NONE;
                    }
                    self.bundle.truncate(n);
                    *self.load = load;
                    changed = true;
                    break;
                }
                load += f64::from(self.bids[here]);
            }
        }
        while let Some((c, j)) = self.next_task(*self.load, self.bundle.len()) {
            self.bundle.push(j as u16);
            self.y[j] = c;
            self.z[j] = self.i;
            *self.load += f64::from(c);
            changed = true;
        }
        changed
    }

    /// Consensus with the messages of `senders` (their states from the previous snapshot),
    /// then release; whether anything changed.
    fn consensus(
        &mut self,
        round: u32,
        senders: &[u32],
        prev: &Snapshot<'_>,
        robots: usize,
        tasks: usize,
    ) -> bool {
        let mut changed = false;
        for &k in senders {
            let ku = k as usize;
            let k = k as u16;
            let yk = &prev.y[ku * tasks..(ku + 1) * tasks];
            let zk = &prev.z[ku * tasks..(ku + 1) * tasks];
            let sk = &prev.s[ku * robots..(ku + 1) * robots];
            for j in 0..tasks {
                changed |= self.update_task(k, j, (yk[j], zk[j]), sk);
            }
            self.merge_timestamps(round, ku, sk);
        }
        changed | self.release()
    }

    /// [`Row::consensus`], reading only the tasks where the sender or the receiver differs
    /// from the round's reference view `reference` (`diffs[k]`: the tasks where sender k's
    /// snapshot differs from it). Exact: a task on which both agree with the reference has
    /// equal `(y, z)` at sender and receiver, which [`Row::consensus`] skips, and the tasks
    /// of one message are independent (the timestamps change after the whole message).
    #[allow(clippy::too_many_arguments)]
    fn consensus_sparse(
        &mut self,
        round: u32,
        senders: &[u32],
        prev: &Snapshot<'_>,
        reference: &Reference,
        diffs: &[Vec<u32>],
        robots: usize,
        tasks: usize,
    ) -> bool {
        let mut changed = false;
        // the receiver's own differences from the reference (a superset as it changes)
        let mut mine: Vec<u32> = Vec::new();
        let marked_at = |j: usize| !reference.agrees(j, self.y[j], self.z[j]);
        let mut marked: Vec<bool> = (0..tasks).map(marked_at).collect();
        mine.extend((0..tasks).filter(|&j| marked[j]).map(|j| j as u32));
        // the tasks of the current message where the sender differs from the reference
        let mut theirs_mark = vec![false; tasks];
        for &k in senders {
            let ku = k as usize;
            let k = k as u16;
            let yk = &prev.y[ku * tasks..(ku + 1) * tasks];
            let zk = &prev.z[ku * tasks..(ku + 1) * tasks];
            let sk = &prev.s[ku * robots..(ku + 1) * robots];
            let theirs = &diffs[ku];
            for &j in theirs {
                theirs_mark[j as usize] = true;
            }
            let own = mine.len();
            // off the sender's differences its view is the reference's (bit for bit), read
            // from the small reference instead of the sender's row
            let candidates = mine[..own]
                .iter()
                .map(|&j| (j, theirs_mark[j as usize]))
                .chain(
                    theirs
                        .iter()
                        .filter(|&&j| !marked[j as usize])
                        .map(|&j| (j, true)),
                );
            for (j, differs) in candidates {
                let j = j as usize;
                let (ykj, zkj) = if differs {
                    (yk[j], zk[j])
                } else {
                    (reference.y[j], reference.z[j])
                };
                changed |= self.update_task(k, j, (ykj, zkj), sk);
            }
            for &j in theirs {
                theirs_mark[j as usize] = false;
            }
            for &j in theirs {
                let ju = j as usize;
                if !marked[ju] && !reference.agrees(ju, self.y[ju], self.z[ju]) {
                    marked[ju] = true;
                    mine.push(j);
                }
            }
            self.merge_timestamps(round, ku, sk);
        }
        changed | self.release()
    }

    /// The update table (module header) on task `j` for sender `k`'s view `(y, z)` of it, with
    /// the sender's timestamps `sk`; whether the receiver's view changed. Equal views are
    /// left as they are.
    fn update_task(&mut self, k: u16, j: usize, (ykj, zkj): (f32, u16), sk: &[u32]) -> bool {
        let (yij, zij) = (self.y[j], self.z[j]);
        if zkj == zij && ykj == yij {
            return false;
        }
        let s_i = &*self.s;
        let act = decide(
            self.i,
            k,
            (ykj, zkj),
            (yij, zij),
            |m| sk.get(usize::from(m)).copied().unwrap_or(0),
            |m| s_i.get(usize::from(m)).copied().unwrap_or(0),
        );
        match act {
            Action::Leave => false,
            Action::Update => {
                self.y[j] = ykj;
                self.z[j] = zkj;
                true
            }
            Action::Reset => {
                self.y[j] = 0.0;
                self.z[j] = NONE;
                true
            }
        }
    }

    /// After sender `k`'s message: its timestamp is this round, every other robot's (but the
    /// receiver's own) the later of the two views'.
    fn merge_timestamps(&mut self, round: u32, k: usize, sk: &[u32]) {
        for (m, (own, &theirs)) in self.s.iter_mut().zip(sk).enumerate() {
            if m == k {
                *own = round;
            } else if m != usize::from(self.i) {
                *own = (*own).max(theirs);
            }
        }
    }

    /// Release (module header); whether the bundle shrank.
    fn release(&mut self) -> bool {
        let Some(cut) = self
            .bundle
            .iter()
            .position(|&j| self.z[usize::from(j)] != self.i)
        else {
            return false;
        };
        for &j in &self.bundle[cut + 1..] {
            let j = usize::from(j);
            if self.z[j] == self.i {
                self.y[j] = 0.0;
                self.z[j] = NONE;
            }
        }
        self.bundle.truncate(cut);
        *self.load = self
            .bundle
            .iter()
            .map(|&j| f64::from(self.bids[usize::from(j)]))
            .sum();
        true
    }
}

/// The swarm's states at the start of a consensus step.
struct Snapshot<'a> {
    y: &'a [f32],
    z: &'a [u16],
    s: &'a [u32],
}

/// A reference view of every task for one round's consensus: per task the `(y, z)` most
/// robots hold in the snapshot (a Boyer–Moore majority vote; any view is exact, a common one
/// makes the sender and receiver differences short).
struct Reference {
    y: Vec<f32>,
    z: Vec<u16>,
}

impl Reference {
    /// The majority view of the snapshot's `robots` rows of `tasks` tasks.
    fn majority(prev: &Snapshot<'_>, robots: usize, tasks: usize) -> Self {
        let mut y = vec![0.0f32; tasks];
        let mut z = vec![NONE; tasks];
        let mut votes = vec![0u32; tasks];
        for k in 0..robots {
            let yk = &prev.y[k * tasks..(k + 1) * tasks];
            let zk = &prev.z[k * tasks..(k + 1) * tasks];
            for j in 0..tasks {
                if votes[j] == 0 {
                    (y[j], z[j], votes[j]) = (yk[j], zk[j], 1);
                } else if z[j] == zk[j] && y[j].to_bits() == yk[j].to_bits() {
                    votes[j] += 1;
                } else {
                    votes[j] -= 1;
                }
            }
        }
        Self { y, z }
    }

    /// Whether `(y, z)` equals the reference on task `j`, bit for bit (so two views that
    /// agree with it are equal in the sense [`Row::consensus`] skips on).
    #[inline]
    fn agrees(&self, j: usize, y: f32, z: u16) -> bool {
        self.z[j] == z && self.y[j].to_bits() == y.to_bits()
    }

    /// The tasks where row `k` of the snapshot differs from the reference.
    fn differences(&self, prev: &Snapshot<'_>, k: usize, tasks: usize) -> Vec<u32> {
        let yk = &prev.y[k * tasks..(k + 1) * tasks];
        let zk = &prev.z[k * tasks..(k + 1) * tasks];
        (0..tasks)
            .filter(|&j| !self.agrees(j, yk[j], zk[j]))
            .map(|j| j as u32)
            .collect()
    }
}

/// How a receiver reads its messages (the same result either way; tested).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reading {
    /// Every task of every message.
    Dense,
    /// Only the tasks where sender or receiver differs from the round's majority view.
    Sparse,
}

/// What one CBBA run gives.
#[derive(Debug, Clone, PartialEq)]
pub struct CbbaOutcome {
    /// The executed allocation (failed robots execute nothing).
    pub allocation: Allocation,
    /// The radio's counts.
    pub counts: NetCounts,
}

/// Runs CBBA (module header) on a row-major N×T bid matrix with the robots' capacities over
/// `net`, for `rounds` rounds or, with `None`, until settled.
pub fn run(
    bids: &[f32],
    tasks: usize,
    caps: &[f32],
    net: &mut Network,
    rounds: Option<u32>,
) -> CbbaOutcome {
    run_with(bids, tasks, caps, net, rounds, true)
}

/// [`run`], with the bundle re-validation of the module header switched by `revalidate`
/// (off: the paper's bundle phase, which only adds).
pub fn run_with(
    bids: &[f32],
    tasks: usize,
    caps: &[f32],
    net: &mut Network,
    rounds: Option<u32>,
    revalidate: bool,
) -> CbbaOutcome {
    run_reading(bids, tasks, caps, net, rounds, revalidate, Reading::Sparse)
}

/// [`run_with`], with the receivers reading their messages as `reading` says.
pub fn run_reading(
    bids: &[f32],
    tasks: usize,
    caps: &[f32],
    net: &mut Network,
    rounds: Option<u32>,
    revalidate: bool,
    reading: Reading,
) -> CbbaOutcome {
    let n = caps.len();
    let mut y = vec![0.0f32; n * tasks];
    let mut z = vec![NONE; n * tasks];
    let mut s = vec![0u32; n * n];
    let mut bundles: Vec<Vec<u16>> = vec![Vec::new(); n];
    let mut loads = vec![0.0f64; n];
    let bytes = message_bytes(n, tasks);
    let (limit, window) = match rounds {
        Some(k) => (k, u32::MAX),
        None => (crate::network::NET_ROUND_CAP, net.settle_window(bytes)),
    };
    let parallel = n * tasks >= 1 << 16;
    let orders: Vec<Vec<(f32, u16)>> = bids
        .chunks(tasks.max(1))
        .take(n)
        .map(|row| {
            let mut o: Vec<(f32, u16)> = row
                .iter()
                .enumerate()
                .filter(|&(_, &c)| c > 0.0)
                .map(|(j, &c)| (c, j as u16))
                .collect();
            o.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
            o
        })
        .collect();
    let mut inbox: Vec<Vec<u32>> = vec![Vec::new(); n];
    let mut out = Vec::new();
    let mut quiet = 0u32;
    let mut settled = rounds.is_some();
    let (mut py, mut pz, mut ps) = (y.clone(), z.clone(), s.clone());
    for round in 1..=limit {
        net.note_round(round);
        let alive: Vec<bool> = (0..n).map(|i| net.alive(i, round)).collect();
        // 1. bundle building
        let built = for_rows(
            parallel,
            &mut y,
            &mut z,
            &mut s,
            &mut bundles,
            &mut loads,
            bids,
            &orders,
            caps,
            tasks,
            n,
            |i, row| alive[i] && row.build(revalidate),
        );
        // 2. messages of this round
        py.copy_from_slice(&y);
        pz.copy_from_slice(&z);
        ps.copy_from_slice(&s);
        inbox.iter_mut().for_each(Vec::clear);
        for k in 0..n {
            net.broadcast(round, k, bytes, &mut out);
            for &r in &out {
                inbox[r as usize].push(k as u32);
            }
        }
        let prev = Snapshot {
            y: &py,
            z: &pz,
            s: &ps,
        };
        let (reference, diffs) = match reading {
            Reading::Dense => (None, Vec::new()),
            Reading::Sparse => {
                let r = Reference::majority(&prev, n, tasks);
                let d: Vec<Vec<u32>> = if parallel {
                    (0..n)
                        .into_par_iter()
                        .map(|k| r.differences(&prev, k, tasks))
                        .collect()
                } else {
                    (0..n).map(|k| r.differences(&prev, k, tasks)).collect()
                };
                (Some(r), d)
            }
        };
        // 3. consensus and release
        let agreed = for_rows(
            parallel,
            &mut y,
            &mut z,
            &mut s,
            &mut bundles,
            &mut loads,
            bids,
            &orders,
            caps,
            tasks,
            n,
            |i, row| match &reference {
                None => row.consensus(round, &inbox[i], &prev, n, tasks),
                Some(r) => row.consensus_sparse(round, &inbox[i], &prev, r, &diffs, n, tasks),
            },
        );
        if built || agreed {
            quiet = 0;
        } else {
            quiet += 1;
            if quiet >= window {
                settled = true;
                break;
            }
        }
    }
    net.set_settled(settled);
    // the last bundle-building step on what each robot believes, then execute
    let last = net.counts().rounds.max(1);
    let alive: Vec<bool> = (0..n).map(|i| net.alive(i, last)).collect();
    for_rows(
        parallel,
        &mut y,
        &mut z,
        &mut s,
        &mut bundles,
        &mut loads,
        bids,
        &orders,
        caps,
        tasks,
        n,
        |i, row| alive[i] && row.build(revalidate),
    );
    let per_robot = bundles
        .into_iter()
        .enumerate()
        .map(|(i, b)| if net.survives(i) { b } else { Vec::new() })
        .collect();
    CbbaOutcome {
        allocation: Allocation { per_robot },
        counts: net.counts(),
    }
}

/// One robot's mutable slices, as the zipped iterators hand them out.
type RowParts<'a> = (
    (
        ((&'a mut [f32], &'a mut [u16]), &'a mut [u32]),
        &'a mut Vec<u16>,
    ),
    &'a mut f64,
);

/// Runs `f` on every robot's row (in parallel when `parallel`); whether any call returned true.
#[allow(clippy::too_many_arguments)]
fn for_rows(
    parallel: bool,
    y: &mut [f32],
    z: &mut [u16],
    s: &mut [u32],
    bundles: &mut [Vec<u16>],
    loads: &mut [f64],
    bids: &[f32],
    orders: &[Vec<(f32, u16)>],
    caps: &[f32],
    tasks: usize,
    robots: usize,
    f: impl Fn(usize, &mut Row<'_>) -> bool + Sync,
) -> bool {
    let one = |(i, ((((y, z), s), bundle), load)): (usize, RowParts<'_>)| {
        let mut row = Row {
            i: i as u16,
            bids: &bids[i * tasks..(i + 1) * tasks],
            order: &orders[i],
            cap: f64::from(caps[i]),
            y,
            z,
            s,
            bundle,
            load,
        };
        f(i, &mut row)
    };
    if parallel {
        y.par_chunks_mut(tasks)
            .zip(z.par_chunks_mut(tasks))
            .zip(s.par_chunks_mut(robots))
            .zip(bundles.par_iter_mut())
            .zip(loads.par_iter_mut())
            .enumerate()
            .map(one)
            .reduce(|| false, |a, b| a | b)
    } else {
        y.chunks_mut(tasks)
            .zip(z.chunks_mut(tasks))
            .zip(s.chunks_mut(robots))
            .zip(bundles.iter_mut())
            .zip(loads.iter_mut())
            .enumerate()
            .map(one)
            .fold(false, |a, b| a | b)
    }
}

/// The `cbba` method as a [`Policy`] over the configured radio.
#[derive(Debug, Clone, Copy)]
pub struct CbbaPolicy {
    /// The radio.
    pub net: crate::network::NetConfig,
}

impl CbbaPolicy {
    /// The policy, after checking the radio (a zero budget is refused: CBBA needs a round).
    ///
    /// # Errors
    /// [`NetError`] from [`crate::network::NetConfig::check`], and [`NetError::ZeroRounds`].
    pub fn new(net: crate::network::NetConfig) -> Result<Self, NetError> {
        net.check()?;
        if net.rounds == Some(0) {
            return Err(NetError::ZeroRounds("cbba".into()));
        }
        Ok(Self { net })
    }
}

impl Policy for CbbaPolicy {
    fn name(&self) -> &str {
        "cbba"
    }
    fn communication_free(&self) -> bool {
        false
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = std::time::Instant::now();
        let core = scn.core()?;
        for r in &scn.robots {
            r.check(core.world())?;
        }
        let bids = scn.bid_matrix();
        let caps: Vec<f32> = scn.robots.iter().map(|r| r.capacity).collect();
        let pos: Vec<(f32, f32)> = scn.robots.iter().map(|r| (r.x, r.y)).collect();
        let mut net = Network::new(&self.net, &pos, crate::network::scenario_key(scn))
            .map_err(|e| PolicyError::Other(e.to_string()))?;
        let out = run(&bids, scn.tasks.len(), &caps, &mut net, self.net.rounds);
        let info = RunInfo {
            seconds: start.elapsed().as_secs_f64(),
            messages: Some(out.counts.messages),
            net: Some(out.counts),
            ..RunInfo::default()
        };
        Ok((out.allocation, info))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::auction::{sequential_auction, AuctionPolicy};
    use crate::metrics::evaluate;
    use crate::network::{NetConfig, Range};
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};

    fn sorted(a: &Allocation) -> Vec<Vec<u16>> {
        a.per_robot
            .iter()
            .map(|t| {
                let mut t = t.clone();
                t.sort_unstable();
                t
            })
            .collect()
    }

    /// With the perfect network CBBA ends at the sequential greedy auction, on many seeded
    /// small scenarios (and on shrunken ones: fewer robots, tasks and a tighter world).
    #[test]
    fn perfect_network_equals_the_auction() {
        let base = ScenarioParams::preset(Preset::Small);
        let shapes = [
            base,
            ScenarioParams {
                robots: 5,
                tasks: 12,
                ..base
            },
            ScenarioParams {
                robots: 9,
                tasks: 40,
                width: 80.0,
                height: 60.0,
                capacity: 1.0,
                ..base
            },
        ];
        let policy = CbbaPolicy::new(NetConfig::default()).unwrap();
        for (k, p) in shapes.iter().enumerate() {
            for s in 0..40 {
                let scn = generate(p, Domain::Eval, 100 + k as u64, s);
                let (a, info) = policy.allocate(&scn).unwrap();
                let (b, _) = AuctionPolicy.allocate(&scn).unwrap();
                assert_eq!(sorted(&a), sorted(&b), "shape {k}, scenario {s}");
                let c = info.net.unwrap();
                assert!(c.settled && c.rounds >= 2, "{c:?}");
                let f = message_bytes(p.robots as usize, p.tasks).div_ceil(60) as u64;
                assert_eq!(c.packets, c.messages * f);
            }
        }
    }

    /// How often the paper's bundle phase alone (no re-validation) ends away from the
    /// auction on the perfect network (docs/network.md): run with `--ignored --nocapture`.
    #[test]
    #[ignore]
    fn plain_bundle_phase_differences() {
        let p = ScenarioParams::preset(Preset::Small);
        let (mut differ, mut lower, n) = (0, 0.0, 200);
        for s in 0..n {
            let scn = generate(&p, Domain::Eval, 1, s);
            let bids = scn.bid_matrix();
            let caps: Vec<f32> = scn.robots.iter().map(|r| r.capacity).collect();
            let pos: Vec<(f32, f32)> = scn.robots.iter().map(|r| (r.x, r.y)).collect();
            let mut net = Network::new(&NetConfig::default(), &pos, 0).unwrap();
            let plain = run_with(&bids, 64, &caps, &mut net, None, false);
            let (a, _) = sequential_auction(&bids, 64, &caps);
            if sorted(&plain.allocation) != sorted(&a) {
                differ += 1;
                let m = |x: &Allocation| evaluate(&scn, &bids, x).unwrap().objective;
                lower += m(&a) - m(&plain.allocation);
            }
        }
        println!("plain CBBA differs from the auction on {differ} of {n} small scenarios (seed 1), objective lower by {:.4} on average over those", lower / f64::from(differ.max(1)));
    }

    /// The sparse reading gives the dense reading's run, bit for bit (allocation and radio
    /// counts), on seeded lossy, bursty, range-limited and failing radios.
    #[test]
    fn sparse_reading_equals_dense_reading() {
        let base = ScenarioParams::preset(Preset::Small);
        // 64 × 1024 = 2^16 state entries: the parallel path
        let wide = ScenarioParams {
            robots: 64,
            tasks: 1024,
            width: 600.0,
            height: 400.0,
            capacity: 2.0,
            ..base
        };
        let radios = [
            NetConfig::default(),
            NetConfig {
                loss: 0.3,
                seed: 3,
                ..NetConfig::default()
            },
            NetConfig {
                loss: 0.1,
                burst: Some(4.0),
                rounds: Some(4),
                seed: 4,
                ..NetConfig::default()
            },
            NetConfig {
                range: Range::Times(1.0),
                loss: 0.2,
                fail: 0.25,
                seed: 5,
                ..NetConfig::default()
            },
        ];
        for (p, count) in [(base, 6), (wide, 1)] {
            for cfg in &radios {
                for s in 0..count {
                    let scn = generate(&p, Domain::Eval, 77, s);
                    let bids = scn.bid_matrix();
                    let caps: Vec<f32> = scn.robots.iter().map(|r| r.capacity).collect();
                    let pos: Vec<(f32, f32)> = scn.robots.iter().map(|r| (r.x, r.y)).collect();
                    let key = crate::network::scenario_key(&scn);
                    let go = |reading| {
                        let mut net = Network::new(cfg, &pos, key).unwrap();
                        run_reading(&bids, p.tasks, &caps, &mut net, cfg.rounds, true, reading)
                    };
                    assert_eq!(
                        go(Reading::Dense),
                        go(Reading::Sparse),
                        "{cfg:?}, scenario {s}"
                    );
                }
            }
        }
    }

    #[test]
    fn hand_made_case_and_message_size() {
        // auction's tiny case: 2 robots, 3 tasks, capacities 1.0 and 0.6
        let bids = [0.9, 0.8, 0.3, 0.7, 0.5, 0.4];
        let caps = [1.0, 0.6];
        let pos = [(0.0, 0.0), (1.0, 0.0)];
        let mut net = Network::new(&NetConfig::default(), &pos, 0).unwrap();
        let out = run(&bids, 3, &caps, &mut net, None);
        let (a, _) = sequential_auction(&bids, 3, &caps);
        assert_eq!(sorted(&out.allocation), sorted(&a));
        assert_eq!(message_bytes(16, 64), 418);
        assert_eq!(message_bytes(256, 4096), 25_090);
        // one round: both build greedily (r0: t0; r1: t0), consensus gives t0 to r0, r1's
        // last build takes t1 (0.5)
        let mut net = Network::new(&NetConfig::default(), &pos, 0).unwrap();
        let one = run(&bids, 3, &caps, &mut net, Some(1));
        assert_eq!(sorted(&one.allocation), vec![vec![0], vec![1]]);
        assert_eq!(one.counts.rounds, 1);
        assert_eq!(one.counts.messages, 2);
    }

    #[test]
    fn lossy_and_limited_runs_are_feasible_and_reproducible() {
        let p = ScenarioParams::preset(Preset::Small);
        for (loss, range, rounds, fail) in [
            (0.3, Range::Unlimited, None, 0.0),
            (0.0, Range::Times(1.0), Some(3), 0.0),
            (0.5, Range::Times(0.5), None, 0.25),
        ] {
            let cfg = NetConfig {
                loss,
                range,
                rounds,
                fail,
                seed: 5,
                ..NetConfig::default()
            };
            let policy = CbbaPolicy::new(cfg).unwrap();
            for s in 0..3 {
                let scn = generate(&p, Domain::Eval, 9, s);
                let (a, info) = policy.allocate(&scn).unwrap();
                let (b, _) = policy.allocate(&scn).unwrap();
                assert_eq!(a, b);
                evaluate(&scn, &scn.bid_matrix(), &a).expect("feasible");
                if let Some(k) = rounds {
                    assert_eq!(info.net.unwrap().rounds, k);
                }
            }
        }
        assert_eq!(
            CbbaPolicy::new(NetConfig {
                rounds: Some(0),
                ..NetConfig::default()
            })
            .unwrap_err(),
            NetError::ZeroRounds("cbba".into())
        );
    }
}
