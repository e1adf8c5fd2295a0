//! Methods `formica-claims` and `greedy-claims` (and the variants `formica-claims-unlocated`,
//! `-repack`, `-bid`, `-rule`, `-heard`): each robot's own decision, then K rounds of the core's claims
//! protocol ([`formica_core::claims`]) over the radio of [`crate::network`] (issue 17,
//! docs/network.md).
//!
//! Every robot runs `formica_core::decide_prepared` with the method's competition model (the
//! checkpoint's deployment rule for `formica-claims*`, ĥ = 0 for `greedy-claims`). The
//! methods ([`Refill`]):
//! - `greedy-claims` (the baseline issue 17 defines) claims greedy's decision and refills by
//!   bid (`formica_core::knapsack::preference_order` with values = bids).
//! - `formica-claims` ([`Refill::Located`]) with a budget K is `formica-claims-unlocated`
//!   (below) whose packets also carry the sender's position where they have room; a robot
//!   that located at least [`LOCATED_SHARE`] of the others, more than a round before,
//!   holds its share of the sequential auction among the robots it located
//!   ([`formica_core::claims_auction`]). Without a budget it is `formica-claims-unlocated`.
//! - `formica-claims-unlocated` ([`Refill::Budgeted`]) with a budget K claims greedy's decision too (true bids: the protocol
//!   then gives each task to its highest bidder) and refills by bid; in round K it ends with
//!   [`formica_core::claims::Claims::end_last_round`]: a robot that read fewer than
//!   [`min_heard`] messages, and estimates that it heard the robots within its radio range
//!   poorly (`Claims::link_share` = [`FALLBACK_SHARE`]; it locates the senders on the task
//!   list), holds the rule's decision instead, and the refill ranks by the rule's values. It repacks while the budget leaves [`BUDGETED_REPACK_WINDOWS`] settle
//!   windows. Without a budget it is `formica-claims-repack`; with K = 0 it executes the
//!   rule's decision.
//! - `formica-claims-repack` claims the rule's decision, refills by bid, reads releases and
//!   repacks until W·m rounds before the budget ends ([`Refill::Repack`]; W is the radio's
//!   settle window, m = [`swarm_factor`]), where every robot hears every other (a complete
//!   graph); `-bid`, `-rule` and `-heard` claim the rule's decision with the plain refill
//!   by bid, in the rule's order, or by heard value.
//!
//! In each round, every working robot that holds a claim broadcasts one packet
//! ([`formica_core::claims::Claims::encode`]), every receiver reads it through the core, and
//! every working robot drops what it lost and refills (free tasks first). With K = 0 the
//! result is the rule's own allocation (tested); without a budget the rounds go on until
//! settled ([`crate::network`]). Failed robots execute nothing.
//!
//! The core state is const-sized for [`crate::policy::HOST_MAX_TASKS`] tasks (7 bytes per
//! task per robot: 14.7 MB for 256 robots), with one [`RefillScratch`] per run.

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::formica::{model_from_checkpoint, DeployRule, PerTask, PerTaskDensity};
use crate::network::{NetConfig, NetCounts, NetError, Network, NET_ROUND_CAP};
use crate::policy::{Allocation, Policy, PolicyError, RunInfo, HOST_MAX_TASKS};
use crate::scenario::ScenarioData;
use formica_core::claims::{claims_per_packet, Claims, RefillScratch, CLAIM_BYTES, HEADER_BYTES};
use formica_core::claims_auction::Located;
use formica_core::knapsack::{greedy_fill_into, preference_order};
use formica_core::marginal::{MarginalValue, Noise};
use formica_core::quant::rule::RandomisedMarginal;
use formica_core::{
    decide_prepared, Choice, CompetitionModel, DensityCompetition, Greedy, Scratch,
};
use std::path::Path;

/// What a claims run gives.
#[derive(Debug, Clone, PartialEq)]
pub struct ClaimsOutcome {
    /// The executed allocation.
    pub allocation: Allocation,
    /// The radio's counts (`dropped`: messages the cores refused).
    pub counts: NetCounts,
}

/// Whether the rule's values differ from the bids anywhere (a rule with competition).
fn has_competition(v: &[f32], b: &[f32]) -> bool {
    v.iter().zip(b).any(|(&v, &b)| v != b && b > 0.0)
}

/// `formica-claims` falls back to its communication-free decision in the last round of a
/// budget when it estimates that it heard fewer than this share of the other robots at
/// least once ([`min_heard`]), unless it estimates that it heard at least this share of the
/// robots in its radio range (`formica_core::claims::Claims::link_share`). Chosen among 0.3,
/// 0.5 and 0.7 on 100 small-preset scenarios of seed 2 (docs/network.md), never on reported
/// ones.
pub const FALLBACK_SHARE: f64 = 0.3;

/// `formica-claims` with a budget K repacks (and reads releases) up to round
/// K − 3·W·m (W the settle window, m = [`swarm_factor`]), `formica-claims-repack` up to
/// K − W·m: its claims are greedy's, whose conflicts take more rounds to clear after a
/// repack. Chosen among 1, 2 and 3 on 100 small-preset scenarios of seed 2
/// (docs/network.md).
pub const BUDGETED_REPACK_WINDOWS: u32 = 3;

/// How a claims method starts and refills.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refill {
    /// `formica-claims-unlocated`: the robot claims its own knapsack by bid (greedy's decision: true
    /// bids, so the protocol resolves each task to its highest bidder) and refills by bid;
    /// in the last round of a budget it holds the rule's communication-free decision instead
    /// if it heard too little ([`FALLBACK_SHARE`]) and refills by the rule's values
    /// ([`formica_core::claims::Claims::end_last_round`]); it repacks and reads releases
    /// while the budget leaves [`BUDGETED_REPACK_WINDOWS`] settle windows. Without a budget
    /// it is [`Refill::Repack`] (the rule's decision, repacking, releases: what settles best).
    /// With K = 0 it executes the rule's decision.
    Budgeted,
    /// `formica-claims`: [`Refill::Budgeted`], and a robot that located enough of the others from their
    /// claims ([`formica_core::claims_auction::locate`], [`LOCATED_SHARE`]) ends each round
    /// holding its own share of the sequential greedy auction among the robots it located
    /// ([`formica_core::claims_auction::auction_share`]).
    Located,
    /// By bid, descending (ties: lower task): `greedy-claims` and `formica-claims-bid`.
    Bid,
    /// By bid, and the robot also repacks while the budget leaves the rounds to settle
    /// (`Claims::repack_until` = K − W·m, W the settle window; every round without a budget)
    /// and forgets claims their senders released (`Claims::releases`):
    /// `formica-claims-repack`, started from the rule's decision.
    Repack,
    /// The starting rule's own knapsack ranking (value / weight), then the other tasks that
    /// fit by bid: `formica-claims-rule`.
    Rule,
    /// Ranked each round by what the robot heard
    /// ([`formica_core::claims::Claims::end_round_valued`]): a task with a heard lower claim
    /// c is worth b − c, one nobody claimed the rule's value b − ĥ.
    Heard,
}

impl Refill {
    /// [`Refill::Budgeted`] or [`Refill::Located`]: greedy's claims, the rule's last round.
    pub fn budgeted(self) -> bool {
        matches!(self, Refill::Budgeted | Refill::Located)
    }

    /// The refill of a `formica-claims*` method name (`formica-claims`, `-repack`, `-bid`,
    /// `-rule`, `-heard`); `None` for any other name.
    pub fn of_method(name: &str) -> Option<Self> {
        match name {
            "formica-claims" => Some(Refill::Located),
            "formica-claims-unlocated" => Some(Refill::Budgeted),
            "formica-claims-repack" => Some(Refill::Repack),
            "formica-claims-bid" => Some(Refill::Bid),
            "formica-claims-rule" => Some(Refill::Rule),
            "formica-claims-heard" => Some(Refill::Heard),
            _ => None,
        }
    }
}

/// Every robot's starting point: its decision, bid row and preference order.
#[derive(Debug, Clone)]
pub struct Start {
    bids: Vec<Vec<f32>>,
    /// The starting rule's values v = b − ĥ (for [`Refill::Heard`]).
    values: Vec<Vec<f32>>,
    refill: Refill,
    repack: bool,
    /// Which claims a robot announces first when they do not all fit in a packet.
    priority: Vec<Vec<f32>>,
    orders: Vec<Vec<u16>>,
    initial: Vec<Vec<u16>>,
    /// The rule's own decision ([`Refill::Budgeted`]'s fallback; the initial one otherwise).
    fallback: Vec<Vec<u16>>,
    capacities: Vec<f32>,
    tasks: usize,
    /// The task list and workspace (what every robot knows) and each robot's own position,
    /// for [`Claims::receive_located`].
    task_list: Vec<formica_core::Task>,
    world: formica_core::World,
    robots: Vec<formica_core::Robot>,
}

impl Start {
    /// The starting decisions of `model` on `scn` (module header).
    ///
    /// # Errors
    /// The core's refusals of the scenario or a robot.
    pub fn new<M: CompetitionModel + Clone>(
        scn: &ScenarioData,
        model: &M,
        refill: Refill,
    ) -> Result<Self, PolicyError> {
        let core = scn.core()?;
        let mut model = model.clone();
        model.prepare(&core)?;
        let n = scn.robots.len();
        let t = scn.tasks.len();
        let mut scratch = Box::new(Scratch::<HOST_MAX_TASKS>::new());
        let mut choice = Box::new(Choice::<HOST_MAX_TASKS>::new());
        let mut start = Self {
            bids: Vec::with_capacity(n),
            values: Vec::with_capacity(n),
            refill,
            repack: matches!(refill, Refill::Repack | Refill::Budgeted | Refill::Located),
            priority: Vec::with_capacity(n),
            orders: Vec::with_capacity(n),
            initial: Vec::with_capacity(n),
            fallback: Vec::with_capacity(n),
            capacities: scn.robots.iter().map(|r| r.capacity).collect(),
            tasks: t,
            task_list: scn.tasks.clone(),
            world: scn.world,
            robots: scn.robots.clone(),
        };
        let (mut order, mut claim) = (vec![0u16; t], vec![0u16; t]);
        for robot in &scn.robots {
            decide_prepared(&core, robot, &model, &mut scratch, &mut choice)?;
            let (v, b) = (&scratch.values()[..t], &scratch.bids()[..t]);
            let k = match refill {
                Refill::Budgeted
                | Refill::Located
                | Refill::Bid
                | Refill::Repack
                | Refill::Heard => preference_order(b, b, robot.capacity, &mut order),
                Refill::Rule => preference_order(v, b, robot.capacity, &mut order),
            };
            start.orders.push(order[..k].to_vec());
            start.bids.push(b.to_vec());
            start.values.push(v.to_vec());
            // the competing estimate ĥ = b − v for a rule with competition (the expected
            // duplicate), the bid for greedy (v = b)
            start.priority.push(if has_competition(v, b) {
                v.iter().zip(b).map(|(&v, &b)| b - v).collect()
            } else {
                b.to_vec()
            });
            start.fallback.push(choice.to_vec());
            start.initial.push(if refill.budgeted() {
                // greedy's decision: the knapsack by bid
                let (k, _) = greedy_fill_into(b, b, robot.capacity, &mut order, &mut claim);
                claim[..k].to_vec()
            } else {
                choice.to_vec()
            });
        }
        Ok(start)
    }

    /// The core's view of the scenario (task list and workspace).
    ///
    /// # Errors
    /// The core's refusal of the scenario.
    fn scenario(&self) -> Result<formica_core::Scenario<'_>, PolicyError> {
        Ok(formica_core::Scenario::new(&self.task_list, self.world)?)
    }

    /// The starting claims (what K = 0 executes, but for [`Refill::Budgeted`]).
    pub fn initial(&self) -> &[Vec<u16>] {
        &self.initial
    }

    /// The rule's communication-free decisions (what K = 0 executes).
    pub fn fallback(&self) -> &[Vec<u16>] {
        &self.fallback
    }
}

/// The claims protocol on one scenario: start from `model`'s decisions, then rounds over `net`.
///
/// # Errors
/// The core's refusals (scenario, robot, claims state).
pub fn run<M: CompetitionModel + Clone>(
    scn: &ScenarioData,
    model: &M,
    net: &mut Network,
    rounds: Option<u32>,
    packet_bytes: usize,
) -> Result<ClaimsOutcome, PolicyError> {
    rounds_from(
        &Start::new(scn, model, Refill::Bid)?,
        net,
        rounds,
        packet_bytes,
    )
}

/// The fewest messages a `formica-claims` robot of a swarm of `robots` must have read in
/// `rounds` rounds to keep its claims in the last round: with p̂ the share of the
/// (N − 1)·K messages it could have read, it estimates that it heard each other robot at
/// least once with probability 1 − (1 − p̂)^K, and falls back below [`FALLBACK_SHARE`]. So
/// p̂ must reach 1 − (1 − share)^(1/K).
pub fn min_heard(robots: usize, rounds: u32) -> u32 {
    if rounds == 0 {
        return 0;
    }
    let k = f64::from(rounds);
    let p = 1.0 - (1.0 - FALLBACK_SHARE).powf(1.0 / k);
    (p * robots.saturating_sub(1) as f64 * k).ceil() as u32
}

/// The smallest m ≥ 1 with 16^m ≥ `robots`: 1 up to 16 robots, 2 up to 256, 3 up to 4096.
pub fn swarm_factor(robots: usize) -> u32 {
    let (mut m, mut reach) = (1u32, 16usize);
    while reach < robots {
        m += 1;
        reach = reach.saturating_mul(16);
    }
    m
}

/// The rounds of the claims protocol from `start` over `net` (module header).
///
/// # Errors
/// The core's refusal of a claims state (more than 65534 robots, a bad capacity).
pub fn rounds_from(
    start: &Start,
    net: &mut Network,
    rounds: Option<u32>,
    packet_bytes: usize,
) -> Result<ClaimsOutcome, PolicyError> {
    let n = start.bids.len();
    let t = start.tasks;
    let robots = u16::try_from(n).map_err(|_| PolicyError::Other("too many robots".into()))?;
    let bids = &start.bids;
    let orders = &start.orders;
    // one packet: the header and as many claims as fit
    let full = HEADER_BYTES + claims_per_packet(packet_bytes) * CLAIM_BYTES;
    // repacking stops W·m rounds before the budget ends (W: the settle window; m: one more
    // per factor 16 of swarm size, as more robots repack at once), so that the conflicts of
    // the last repack have the rounds to clear; and it needs a radio on which
    // every robot hears every other (claims travel one hop: a release heard by the
    // neighbours only leaves the rest of the swarm with a stale claim)
    let repack_until = match rounds {
        _ if (0..n).any(|i| net.neighbours(i).len() + 1 < n) => 0,
        Some(k) => {
            let windows = match start.refill {
                Refill::Budgeted | Refill::Located => BUDGETED_REPACK_WINDOWS,
                _ => 1,
            };
            let w = net.settle_window(full).saturating_mul(swarm_factor(n));
            k.saturating_sub(w.saturating_mul(windows))
        }
        None => u32::MAX,
    };
    // Refill::Budgeted's fallback: fewer messages read than this share of (N − 1)·K
    let min_heard = rounds.map_or(0, |k| min_heard(n, k));
    let mut states: Vec<Box<Claims<HOST_MAX_TASKS>>> = Vec::with_capacity(n);
    for (i, (initial, &cap)) in start.initial.iter().zip(&start.capacities).enumerate() {
        let mut st = Box::new(
            Claims::<HOST_MAX_TASKS>::new(i as u16, robots, t, cap)
                .map_err(|e| PolicyError::Other(e.to_string()))?,
        );
        // no round, or no budget: the rule's own decision (Refill::Budgeted's claims are for
        // a budget; the others start from it anyway)
        let initial = if rounds.is_none_or(|k| k == 0) {
            &start.fallback[i]
        } else {
            initial
        };
        st.start(initial, &bids[i])
            .map_err(|e| PolicyError::Other(e.to_string()))?;
        if start.refill.budgeted() {
            // a robot that heard few senders but heard them well trusts its claims: few
            // robots were in range, the radio lost little (Claims::link_share)
            st.link_share = FALLBACK_SHARE as f32;
        }
        if start.refill == Refill::Located && rounds.is_some() {
            // the messages carry the sender's position when the packet has room
            st.position = Some((start.robots[i].x, start.robots[i].y));
        }
        if start.repack && repack_until > 0 {
            // releases only with repacking: a robot that dropped a beaten task also stops
            // listing it, and a receiver that missed the better claim would then take it
            st.releases = true;
            st.repack_until = repack_until;
            st.repack_room = claims_per_packet(packet_bytes);
        }
        states.push(st);
    }
    let (limit, window) = match rounds {
        Some(k) => (k, u32::MAX),
        None => (NET_ROUND_CAP, net.settle_window(full)),
    };
    let mut settled = rounds.is_some();
    let mut buf = vec![0u8; full];
    let mut msgs: Vec<Vec<u8>> = vec![Vec::new(); n];
    let mut out = Vec::new();
    let mut quiet = 0u32;
    let mut scratch = Box::new(RefillScratch::<HOST_MAX_TASKS>::new());
    // Refill::Budgeted's robots locate the senders they hear on the task list they know
    let located = match start.refill {
        Refill::Budgeted | Refill::Located => Some(start.scenario()?),
        _ => None,
    };
    let mut auction = match (start.refill, &located) {
        // without a budget the protocol settles higher from the rule's start with repacking
        (Refill::Located, Some(core)) if rounds.is_some() => LocatedAuction::new(n, t, *core),
        _ => None,
    };
    for round in 1..=limit {
        net.note_round(round);
        for (k, st) in states.iter().enumerate() {
            let len = st.encode(&bids[k], &start.priority[k], &mut buf);
            msgs[k].clear();
            if len > HEADER_BYTES {
                msgs[k].extend_from_slice(&buf[..len]);
            }
        }
        if let (Some(a), Some(core)) = (auction.as_mut(), &located) {
            a.locate_senders(&msgs, core, &start.capacities);
        }
        for (k, m) in msgs.iter().enumerate() {
            if m.is_empty() {
                continue; // nothing claimed, nothing to say
            }
            net.broadcast(round, k, m.len(), &mut out);
            for &r in &out {
                // a refused message is counted by the receiver's core
                let r = r as usize;
                if let Some(a) = auction.as_mut() {
                    a.heard(r, k);
                }
                let _ = match &located {
                    Some(core) => states[r].receive_located(m, core, &start.robots[r]),
                    None => states[r].receive(m),
                };
            }
        }
        let mut changed = false;
        for (i, st) in states.iter_mut().enumerate() {
            if net.alive(i, round) {
                let last = rounds == Some(round);
                if let Some(a) = auction.as_mut() {
                    if a.grew(i) {
                        let share = a
                            .share(i, start.capacities[i], &orders[i])
                            .map_err(|e| PolicyError::Other(e.to_string()))?;
                        let c = st
                            .hold_decision(&share, &bids[i])
                            .map_err(|e| PolicyError::Other(e.to_string()))?;
                        // the claims heard so far were the senders' starts, not their shares
                        st.forget_heard();
                        changed |= c.dropped > 0 || c.added > 0;
                        continue;
                    }
                }
                let c = match start.refill {
                    Refill::Budgeted | Refill::Located if last => st
                        .end_last_round(
                            &bids[i],
                            &start.values[i],
                            &start.fallback[i],
                            min_heard,
                            &mut scratch,
                        )
                        .map_err(|e| PolicyError::Other(e.to_string()))?,
                    Refill::Heard => st.end_round_valued(&bids[i], &start.values[i], &mut scratch),
                    Refill::Budgeted
                    | Refill::Located
                    | Refill::Bid
                    | Refill::Repack
                    | Refill::Rule => st.end_round(&bids[i], &orders[i]),
                };
                changed |= c.dropped > 0 || c.added > 0;
            }
        }
        if changed {
            quiet = 0;
        } else {
            quiet += 1;
            if quiet >= window {
                settled = true;
                break;
            }
        }
    }
    if limit == 0 {
        settled = true;
    }
    net.set_settled(settled);
    let dropped: u64 = states.iter().map(|s| u64::from(s.drops().total())).sum();
    net.note_dropped(dropped);
    let per_robot = states
        .iter()
        .enumerate()
        .map(|(i, s)| {
            if net.survives(i) {
                s.held().collect()
            } else {
                Vec::new()
            }
        })
        .collect();
    Ok(ClaimsOutcome {
        allocation: Allocation { per_robot },
        counts: net.counts(),
    })
}

/// [`Refill::Located`] holds its auction share when it located at least this share of the
/// other robots from their claims.
pub const LOCATED_SHARE: f64 = 0.8;

/// The largest swarm whose robots locate each other ([`Refill::Located`]); a larger one runs
/// the unlocated protocol. 9 bytes per robot and robot (36 KB per robot).
pub const LOCATED_ROBOTS: usize = 4096;

/// A robot, its located position and its capacity (the bits of the f32s).
type ListKey = (usize, u32, u32, u32);

/// What the robots of [`Refill::Located`] located, and the bid lists of the located
/// positions (each computed once: every receiver locates a message at the same point).
struct LocatedAuction<'s> {
    core: formica_core::Scenario<'s>,
    /// This round's located senders.
    now: Vec<Option<(f32, f32)>>,
    /// Each robot's core state of what it located.
    robots: Vec<Box<Located<LOCATED_ROBOTS>>>,
    /// Bid list and bid row per (robot, position, capacity).
    lists: std::collections::HashMap<ListKey, (Vec<u16>, Vec<f32>)>,
    tasks: usize,
}

impl<'s> LocatedAuction<'s> {
    /// `None` for a swarm larger than [`LOCATED_ROBOTS`] (the unlocated protocol runs).
    fn new(n: usize, tasks: usize, core: formica_core::Scenario<'s>) -> Option<Self> {
        let size = u16::try_from(n).ok()?;
        let robots = (0..size)
            .map(|i| Located::new(i, size).ok().map(Box::new))
            .collect::<Option<Vec<_>>>()?;
        Some(Self {
            core,
            now: vec![None; n],
            robots,
            lists: std::collections::HashMap::new(),
            tasks,
        })
    }

    /// Locates every message of the round once (every receiver computes the same point),
    /// and each sender notes its own position.
    fn locate_senders(
        &mut self,
        msgs: &[Vec<u8>],
        core: &formica_core::Scenario<'_>,
        capacities: &[f32],
    ) {
        let t = self.tasks;
        let (mut b, mut o, mut d) = (vec![0f32; t], vec![0u16; t], vec![0u16; t]);
        let mut s = formica_core::claims_auction::LocateScratch {
            bids: &mut b,
            order: &mut o,
            decision: &mut d,
        };
        for (k, m) in msgs.iter().enumerate() {
            self.now[k] = if m.is_empty() {
                None
            } else {
                formica_core::claims_auction::locate(m, core, capacities[k], &mut s)
            };
            self.robots[k].note(k as u16, self.now[k]);
        }
    }

    /// Robot r read robot k's message of this round.
    fn heard(&mut self, r: usize, k: usize) {
        self.robots[r].note(k as u16, self.now[k]);
    }

    /// Whether robot i holds its auction share at the end of this round
    /// ([`Located::end_round`] with [`LOCATED_SHARE`]).
    fn grew(&mut self, i: usize) -> bool {
        self.robots[i].end_round(LOCATED_SHARE)
    }

    /// Robot i's share of the auction among the robots it located (itself at its own
    /// located position; if it could not be located, nobody plans with it, and it takes in
    /// `order` what the auction leaves).
    fn share(
        &mut self,
        i: usize,
        capacity: f32,
        order: &[u16],
    ) -> Result<Vec<u16>, formica_core::claims_auction::ShareError> {
        let robots: Vec<(usize, (f32, f32))> = self.robots[i]
            .robots()
            .map(|(k, p)| (usize::from(k), p))
            .collect();
        let t = self.tasks;
        for &(k, (x, y)) in &robots {
            let key = (k, x.to_bits(), y.to_bits(), capacity.to_bits());
            self.lists.entry(key).or_insert_with(|| {
                let (mut list, mut row) = (vec![0u16; t], vec![0f32; t]);
                let len = formica_core::claims_auction::bid_list(
                    &self.core, x, y, capacity, &mut row, &mut list,
                );
                list.truncate(len);
                (list, row)
            });
        }
        let entries: Vec<&(Vec<u16>, Vec<f32>)> = robots
            .iter()
            .map(|&(k, (x, y))| &self.lists[&(k, x.to_bits(), y.to_bits(), capacity.to_bits())])
            .collect();
        let m = robots.len();
        let me = robots.iter().position(|&(k, _)| k == i);
        let (mut head, mut heap, mut load, mut taken) =
            (vec![0u32; m], vec![0u32; m], vec![0f64; m], vec![false; t]);
        let mut out = vec![0u16; t];
        let mut s = formica_core::claims_auction::ShareScratch {
            head: &mut head,
            heap: &mut heap,
            load: &mut load,
            taken: &mut taken,
        };
        let k = formica_core::claims_auction::auction_share(
            m,
            me,
            |r| &entries[r].0[..],
            |r, j| entries[r].1[usize::from(j)],
            |_| capacity,
            &mut s,
            &mut out,
        )?;
        Ok(match me {
            Some(_) => out[..k].to_vec(),
            None => order
                .iter()
                .copied()
                .filter(|&j| !taken[usize::from(j)])
                .collect(),
        })
    }
}

/// A claims method as a [`Policy`] (module header).
#[derive(Debug, Clone)]
pub struct ClaimsPolicy<M> {
    name: String,
    model: M,
    net: NetConfig,
    refill: Refill,
}

impl<M> ClaimsPolicy<M> {
    /// The method `name` starting from `model`'s decisions, over `net`.
    ///
    /// # Errors
    /// [`NetConfig::check`]'s errors.
    pub fn new(
        name: impl Into<String>,
        model: M,
        net: NetConfig,
        refill: Refill,
    ) -> Result<Self, NetError> {
        net.check()?;
        Ok(Self {
            name: name.into(),
            model,
            net,
            refill,
        })
    }
}

impl<M: CompetitionModel + Clone + Send + Sync> Policy for ClaimsPolicy<M> {
    fn name(&self) -> &str {
        &self.name
    }
    fn communication_free(&self) -> bool {
        false
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = std::time::Instant::now();
        let pos: Vec<(f32, f32)> = scn.robots.iter().map(|r| (r.x, r.y)).collect();
        let mut net = Network::new(&self.net, &pos, crate::network::scenario_key(scn))
            .map_err(|e| PolicyError::Other(e.to_string()))?;
        let out = rounds_from(
            &Start::new(scn, &self.model, self.refill)?,
            &mut net,
            self.net.rounds,
            self.net.packet_bytes,
        )?;
        let info = RunInfo {
            seconds: start.elapsed().as_secs_f64(),
            messages: Some(out.counts.messages),
            net: Some(out.counts),
            ..RunInfo::default()
        };
        Ok((out.allocation, info))
    }
}

/// A claims method: a [`Policy`] whose starting decisions can be computed once and reused
/// for many radios ([`rounds_from`]; the `network` sweep does).
pub trait ClaimsMethod: Policy {
    /// The starting decisions on `scn`.
    ///
    /// # Errors
    /// As [`Start::new`].
    fn start(&self, scn: &ScenarioData) -> Result<Start, PolicyError>;
}

impl<M: CompetitionModel + Clone + Send + Sync> ClaimsMethod for ClaimsPolicy<M> {
    fn start(&self, scn: &ScenarioData) -> Result<Start, PolicyError> {
        Start::new(scn, &self.model, self.refill)
    }
}

/// `greedy-claims` over `net`.
///
/// # Errors
/// [`NetConfig::check`]'s errors.
pub fn greedy_claims(net: NetConfig) -> Result<Box<dyn ClaimsMethod>, NetError> {
    Ok(Box::new(ClaimsPolicy::new(
        "greedy-claims",
        Greedy,
        net,
        Refill::Bid,
    )?))
}

/// Why `formica-claims` cannot be built.
#[derive(Debug, thiserror::Error)]
pub enum FormicaClaimsError {
    /// The checkpoint.
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    /// The radio.
    #[error(transparent)]
    Net(#[from] NetError),
}

/// A `formica-claims*` method (`refill` says which, [`Refill::of_method`]) with a
/// checkpoint's deployment rule as its rule (the same competition models as
/// `crate::formica::policy_from_checkpoint`), over `net`.
///
/// # Errors
/// [`FormicaClaimsError`].
pub fn formica_claims_from(
    ckpt: &Checkpoint,
    net: NetConfig,
    refill: Refill,
) -> Result<Box<dyn ClaimsMethod>, FormicaClaimsError> {
    let model = model_from_checkpoint(ckpt)?;
    let name = match refill {
        Refill::Budgeted => "formica-claims-unlocated",
        Refill::Located => "formica-claims",
        Refill::Repack => "formica-claims-repack",
        Refill::Bid => "formica-claims-bid",
        Refill::Heard => "formica-claims-heard",
        Refill::Rule => "formica-claims-rule",
    };
    Ok(match ckpt.config.deploy {
        DeployRule::Quantile(rule) => Box::new(ClaimsPolicy::new(
            name,
            PerTask::new(DensityCompetition {
                source: model,
                rule,
            }),
            net,
            refill,
        )?),
        DeployRule::Marginal { sigma, seed } => Box::new(ClaimsPolicy::new(
            name,
            MarginalValue {
                source: PerTaskDensity::new(model),
                noise: Noise { sigma, seed },
            },
            net,
            refill,
        )?),
        DeployRule::RandomisedMarginal { beta, seed } => Box::new(ClaimsPolicy::new(
            name,
            RandomisedMarginal::new(PerTaskDensity::new(model), beta, seed),
            net,
            refill,
        )?),
        DeployRule::ScaledRandomisedMarginal {
            beta,
            robots,
            exponent,
            seed,
        } => Box::new(ClaimsPolicy::new(
            name,
            RandomisedMarginal::scaled(
                PerTaskDensity::new(model),
                beta,
                crate::formica::BetaScale { robots, exponent },
                seed,
            ),
            net,
            refill,
        )?),
    })
}

/// `formica-claims` from a checkpoint file.
///
/// # Errors
/// [`FormicaClaimsError`].
pub fn formica_claims(
    path: &Path,
    net: NetConfig,
    refill: Refill,
) -> Result<Box<dyn ClaimsMethod>, FormicaClaimsError> {
    formica_claims_from(&Checkpoint::load(path)?, net, refill)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::metrics::evaluate;
    use crate::network::Range;
    use crate::policy::CorePolicy;
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};

    #[test]
    fn zero_rounds_is_the_starting_rule() {
        let p = ScenarioParams::preset(Preset::Small);
        let net = NetConfig {
            rounds: Some(0),
            ..NetConfig::default()
        };
        let claims = greedy_claims(net).unwrap();
        let greedy = CorePolicy::new("greedy", Greedy);
        for s in 0..10 {
            let scn = generate(&p, Domain::Eval, 3, s);
            let (a, info) = claims.allocate(&scn).unwrap();
            let (mut b, _) = greedy.allocate(&scn).unwrap();
            b.per_robot.iter_mut().for_each(|t| t.sort_unstable());
            assert_eq!(a, b);
            assert_eq!(info.net.unwrap().messages, 0);
        }
    }

    #[test]
    fn rounds_remove_duplicates_and_never_hurt_on_a_perfect_radio() {
        let p = ScenarioParams::preset(Preset::Small);
        for s in 0..10 {
            let scn = generate(&p, Domain::Eval, 4, s);
            let bids = scn.bid_matrix();
            let obj = |k: Option<u32>| {
                let pol = greedy_claims(NetConfig {
                    rounds: k,
                    ..NetConfig::default()
                })
                .unwrap();
                let (a, info) = pol.allocate(&scn).unwrap();
                (evaluate(&scn, &bids, &a).unwrap(), info.net.unwrap())
            };
            let (m0, _) = obj(Some(0));
            let (m3, c3) = obj(Some(3));
            let (mu, cu) = obj(None);
            assert!(m3.objective >= m0.objective - 1e-9, "{s}");
            assert!(cu.settled && mu.conflicts == 0, "{s} {cu:?}");
            // one packet per robot per round, at most
            assert!(c3.packets <= 3 * 16 && c3.packets == c3.messages);
        }
    }

    /// Every refill.
    const REFILLS: [Refill; 6] = [
        Refill::Bid,
        Refill::Rule,
        Refill::Repack,
        Refill::Heard,
        Refill::Budgeted,
        Refill::Located,
    ];

    /// On a radio that delivers every message, one round of `formica-claims` tells every
    /// robot where every other is, and each executes its share of the sequential auction:
    /// the swarm executes the auction's allocation.
    #[test]
    fn one_perfect_round_of_located_claims_is_the_auction() {
        let small = ScenarioParams::preset(Preset::Small);
        let wide = ScenarioParams {
            robots: 40,
            tasks: 200,
            width: 500.0,
            height: 400.0,
            ..small
        };
        for (p, seeds) in [(&small, 0..12u64), (&wide, 0..3)] {
            for s in seeds {
                let scn = generate(p, Domain::Eval, 5, s);
                let caps: Vec<f32> = scn.robots.iter().map(|r| r.capacity).collect();
                let (mut want, _) =
                    crate::auction::sequential_auction(&scn.bid_matrix(), scn.tasks.len(), &caps);
                want.per_robot.iter_mut().for_each(|t| t.sort_unstable());
                for k in [1, 3] {
                    let net = NetConfig {
                        rounds: Some(k),
                        ..NetConfig::default()
                    };
                    let m = ClaimsPolicy::new("m", Share, net, Refill::Located).unwrap();
                    let (mut a, info) = m.allocate(&scn).unwrap();
                    a.per_robot.iter_mut().for_each(|t| t.sort_unstable());
                    assert_eq!(a, want, "scenario {s}, {k} rounds");
                    // one packet per robot per round, the position included
                    let c = info.net.unwrap();
                    assert!(c.packets <= u64::from(k) * scn.robots.len() as u64);
                }
            }
        }
    }

    /// Under loss each robot plans with the robots it located: feasible, reproducible, and
    /// the unlocated protocol where it located too few.
    #[test]
    fn lossy_located_claims_are_feasible_and_reproducible() {
        let p = ScenarioParams::preset(Preset::Small);
        for s in 0..6 {
            let scn = generate(&p, Domain::Eval, 6, s);
            let bids = scn.bid_matrix();
            for (loss, k) in [(0.1, 1), (0.3, 2), (0.9, 3)] {
                let net = NetConfig {
                    rounds: Some(k),
                    loss,
                    ..NetConfig::default()
                };
                let m = ClaimsPolicy::new("m", Share, net, Refill::Located).unwrap();
                let (a, _) = m.allocate(&scn).unwrap();
                let (b, _) = m.allocate(&scn).unwrap();
                assert_eq!(a, b, "scenario {s}, loss {loss}");
                evaluate(&scn, &bids, &a).unwrap();
            }
        }
    }

    /// A competition model whose ĥ is a task-dependent share of the bid, so that the
    /// rule's value/weight order differs from the bid order.
    #[derive(Debug, Clone, Copy)]
    struct Share;
    impl CompetitionModel for Share {
        fn prepare(&mut self, _scn: &formica_core::Scenario<'_>) -> formica_core::Result<()> {
            Ok(())
        }
        fn competing_bid(
            &self,
            _scn: &formica_core::Scenario<'_>,
            j: usize,
            _robot: &formica_core::Robot,
            bid: f32,
        ) -> f32 {
            bid * 0.2 * (j % 5) as f32
        }
    }

    /// The `Policy` path (what `eval` runs) refills as the method says: through `allocate`,
    /// each refill gives the sweep's path with that refill, and the two differ somewhere.
    #[test]
    fn the_policy_path_keeps_the_refill() {
        let cfg = NetConfig {
            rounds: Some(2),
            ..NetConfig::default()
        };
        let p = ScenarioParams::preset(Preset::Small);
        let (mut differ, n) = (0, 10);
        for s in 0..n {
            let scn = generate(&p, Domain::Eval, 6, s);
            let mut got = Vec::new();
            for refill in REFILLS {
                let m = ClaimsPolicy::new("m", Share, cfg, refill).unwrap();
                let (a, _) = m.allocate(&scn).unwrap();
                let pos: Vec<(f32, f32)> = scn.robots.iter().map(|r| (r.x, r.y)).collect();
                let mut net = Network::new(&cfg, &pos, crate::network::scenario_key(&scn)).unwrap();
                let start = Start::new(&scn, &Share, refill).unwrap();
                let b = rounds_from(&start, &mut net, cfg.rounds, 60).unwrap();
                assert_eq!(a, b.allocation, "{refill:?}, scenario {s}");
                got.push(a);
            }
            differ += usize::from(got[0] != got[1] && got[0] != got[3]);
        }
        assert!(
            differ > 0,
            "the two refills never differed on {n} scenarios"
        );
    }

    /// With K = 0 every `formica-claims*` refill executes the rule's own decision.
    #[test]
    fn zero_rounds_of_every_refill_is_the_rule() {
        let p = ScenarioParams::preset(Preset::Small);
        let net = NetConfig {
            rounds: Some(0),
            ..NetConfig::default()
        };
        let rule = CorePolicy::new("share", Share);
        for s in 0..5 {
            let scn = generate(&p, Domain::Eval, 3, s);
            let (mut b, _) = rule.allocate(&scn).unwrap();
            b.per_robot.iter_mut().for_each(|t| t.sort_unstable());
            for refill in REFILLS {
                let m = ClaimsPolicy::new("m", Share, net, refill).unwrap();
                let (a, info) = m.allocate(&scn).unwrap();
                assert_eq!(a, b, "{refill:?}, scenario {s}");
                assert_eq!(info.net.unwrap().messages, 0);
            }
        }
    }

    /// Repacking and releases still settle, without a conflict, on a perfect radio, and on a
    /// lossy one give the same run twice.
    #[test]
    fn repacking_settles_without_conflicts() {
        let p = ScenarioParams::preset(Preset::Small);
        for s in 0..10 {
            let scn = generate(&p, Domain::Eval, 5, s);
            let m = ClaimsPolicy::new("m", Share, NetConfig::default(), Refill::Repack).unwrap();
            let (a, info) = m.allocate(&scn).unwrap();
            let met = evaluate(&scn, &scn.bid_matrix(), &a).unwrap();
            let c = info.net.unwrap();
            assert!(c.settled && met.conflicts == 0, "scenario {s}: {c:?}");
        }
        let lossy = NetConfig {
            loss: 0.3,
            rounds: Some(5),
            seed: 4,
            ..NetConfig::default()
        };
        let m = ClaimsPolicy::new("m", Share, lossy, Refill::Repack).unwrap();
        let scn = generate(&p, Domain::Eval, 5, 0);
        assert_eq!(m.allocate(&scn).unwrap().0, m.allocate(&scn).unwrap().0);
    }

    /// `formica-claims` claims greedy's decision; a robot that hears (almost) nothing holds
    /// the rule's decision at the end, one that hears everything keeps its claims' outcome.
    #[test]
    fn formica_claims_falls_back_on_the_rule_when_deaf() {
        let p = ScenarioParams::preset(Preset::Small);
        let rule = CorePolicy::new("share", Share);
        let deaf = NetConfig {
            loss: 0.999,
            rounds: Some(1),
            ..NetConfig::default()
        };
        for s in 0..5 {
            let scn = generate(&p, Domain::Eval, 7, s);
            let start = Start::new(&scn, &Share, Refill::Budgeted).unwrap();
            let greedy = CorePolicy::new("greedy", Greedy).allocate(&scn).unwrap().0;
            for (mine, g) in start.initial().iter().zip(&greedy.per_robot) {
                let (mut mine, mut g) = (mine.clone(), g.clone());
                mine.sort_unstable();
                g.sort_unstable();
                assert_eq!(mine, g, "scenario {s}: the claims are greedy's decision");
            }
            let (a, info) = ClaimsPolicy::new("m", Share, deaf, Refill::Budgeted)
                .unwrap()
                .allocate(&scn)
                .unwrap();
            let (r, _) = rule.allocate(&scn).unwrap();
            for (held, ruled) in a.per_robot.iter().zip(&r.per_robot) {
                assert!(ruled.iter().all(|j| held.contains(j)), "scenario {s}");
            }
            assert!(info.net.unwrap().messages > 0);
        }
    }

    /// On a perfect radio with a short range, `formica-claims` robots that read fewer than
    /// `min_heard` messages, because few robots were in range, mostly keep their claims
    /// after one round (they execute what a run whose fallback is the claims themselves
    /// gives them), where the message count alone would make them all fall back.
    #[test]
    fn formica_claims_trusts_a_short_range_it_heard_well() {
        let p = ScenarioParams::preset(Preset::Small);
        let cfg = NetConfig {
            range: Range::Times(1.0),
            rounds: Some(1),
            ..NetConfig::default()
        };
        let (mut few, mut kept) = (0, 0);
        for s in 0..5 {
            let scn = generate(&p, Domain::Eval, 9, s);
            let pos: Vec<(f32, f32)> = scn.robots.iter().map(|r| (r.x, r.y)).collect();
            let key = crate::network::scenario_key(&scn);
            let start = Start::new(&scn, &Share, Refill::Budgeted).unwrap();
            let mut net = Network::new(&cfg, &pos, key).unwrap();
            let got = rounds_from(&start, &mut net, cfg.rounds, 60).unwrap();
            let mut trusting = start.clone();
            trusting.fallback = trusting.initial.clone();
            let mut tnet = Network::new(&cfg, &pos, key).unwrap();
            let want = rounds_from(&trusting, &mut tnet, cfg.rounds, 60).unwrap();
            let n = scn.robots.len();
            for i in 0..n {
                // a robot whose fallback would change what it holds
                let (mut a, mut b) = (start.initial[i].clone(), start.fallback[i].clone());
                a.sort_unstable();
                b.sort_unstable();
                if (net.neighbours(i).len() as u32) < min_heard(n, 1) && a != b {
                    few += 1;
                    kept +=
                        usize::from(got.allocation.per_robot[i] == want.allocation.per_robot[i]);
                }
            }
        }
        assert!(
            few > 10 && 2 * kept > few,
            "{kept} of {few} kept their claims"
        );
    }

    #[test]
    fn min_heard_is_the_share_of_robots_heard_once() {
        // K = 1: 0.3 of the 15 others; K = 10: p = 1 − 0.7^0.1 = 0.0351 of 150 messages
        assert_eq!(min_heard(16, 1), 5);
        assert_eq!(min_heard(16, 10), 6);
        assert_eq!(min_heard(16, 0), 0);
        assert_eq!(min_heard(1, 3), 0);
        assert!((1..20).all(|k| min_heard(256, k) <= min_heard(256, k + 1)));
    }

    #[test]
    fn swarm_factor_counts_factors_of_16() {
        let got: Vec<u32> = [1, 16, 17, 64, 256, 257, 4096].map(swarm_factor).to_vec();
        assert_eq!(got, [1, 1, 2, 2, 2, 3, 3]);
    }

    #[test]
    fn lossy_runs_are_reproducible_and_feasible() {
        let p = ScenarioParams::preset(Preset::Small);
        let net = NetConfig {
            loss: 0.3,
            burst: Some(3.0),
            range: Range::Times(1.5),
            rounds: Some(3),
            fail: 0.1,
            seed: 2,
            ..NetConfig::default()
        };
        let pol = greedy_claims(net).unwrap();
        for s in 0..3 {
            let scn = generate(&p, Domain::Eval, 8, s);
            let (a, i1) = pol.allocate(&scn).unwrap();
            let (b, i2) = pol.allocate(&scn).unwrap();
            assert_eq!((a.clone(), i1.net), (b, i2.net));
            evaluate(&scn, &scn.bid_matrix(), &a).unwrap();
        }
    }
}
