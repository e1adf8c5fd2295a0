//! The radio between robots (issue 17, docs/network.md): synchronous rounds over a
//! range-limited disk graph, per-packet losses (i.i.d. or Gilbert–Elliott bursts), a packet
//! payload limit with fragmentation, a round budget and robot failures. Seeded and
//! deterministic: the same configuration, scenario and seed give the same deliveries.
//!
//! # Model
//! - **Rounds.** Synchronous: in round r (1-based) every working robot broadcasts one message
//!   built from its state after round r − 1; every message of the round is delivered (or not)
//!   before any robot updates.
//! - **Graph.** Robot k hears robot i iff `‖p_i − p_k‖ ≤ R` ([`Range`]). The **connectivity
//!   radius** of a swarm ([`connectivity_radius`]) is the smallest R at which its disk graph is
//!   connected: the longest edge of the Euclidean minimum spanning tree of the robots'
//!   positions (computed per scenario, Prim's algorithm, O(N²)). At 1× the graph is connected
//!   with a bottleneck link; below 1× it is not.
//! - **Packets.** A message of m bytes is sent as `⌈m / B⌉` packets of at most B payload bytes
//!   (`--net-packet-bytes`, default 60: a Crazyflie peer-to-peer packet); a receiver gets the
//!   message only if it gets every packet. Counts: `messages` broadcasts, `packets` packets
//!   sent, `bytes` payload bytes sent (a broadcast is one transmission, whatever the number
//!   of receivers).
//! - **Loss.** Each packet is lost independently per receiver with probability P
//!   (`--net-loss`, in [0, 1)). A message of F packets then arrives with probability
//!   (1 − P)^F; that one draw is made per (message, receiver), the same distribution as F
//!   packet draws. With `--net-burst L` the loss of each directed link follows a Gilbert
//!   chain instead (the Gilbert–Elliott model with no loss in the good state and certain
//!   loss in the bad one), stepped once per packet on the link: bad → good with probability
//!   1/L (mean burst length L packets), good → bad with `P / (L (1 − P))`, so the stationary
//!   loss is P. That needs `L ≥ 1` and `L ≥ P / (1 − P)`. A message's F steps are drawn in
//!   O(1) from the chain's closed form (the first bad packet is a truncated geometric draw;
//!   the state m steps after a bad packet is bad with probability π_B + (1 − π_B) λ^m,
//!   λ = 1 − p_GB − p_BG).
//! - **Failures.** `--net-fail F`: ⌊F·N + 0.5⌋ robots, drawn by a seeded shuffle, work in
//!   round 1 and then stop: they send and hear nothing more and execute no task.
//! - **Budget.** `--net-rounds K`; without it a protocol runs until settled: until no robot
//!   changed its state for W consecutive rounds, `W = max(2, ⌈2·D / p⌉)` with D the hop
//!   diameter of the graph (largest over its components, at least 1) and p the probability
//!   that one message of the protocol's size gets through one link
//!   ([`Network::settle_window`]), capped at [`NET_ROUND_CAP`] rounds. A robot can apply
//!   this rule itself (it knows the nominal loss and a bound on D).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Most rounds of an "until settled" run.
pub const NET_ROUND_CAP: u32 = 500;

/// The radio's range.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Range {
    /// Everybody hears everybody.
    Unlimited,
    /// A range in world units.
    Units(f64),
    /// A multiple of the scenario's connectivity radius ([`connectivity_radius`]).
    Times(f64),
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Range::Unlimited => f.write_str("unlimited"),
            Range::Units(r) => write!(f, "{r}"),
            Range::Times(x) => write!(f, "{x}x"),
        }
    }
}

impl FromStr for Range {
    type Err = NetError;
    /// `unlimited` (or `inf`), `R` (world units) or `Rx` (times the connectivity radius).
    fn from_str(s: &str) -> Result<Self, NetError> {
        let s = s.trim();
        if s.eq_ignore_ascii_case("unlimited") || s.eq_ignore_ascii_case("inf") {
            return Ok(Range::Unlimited);
        }
        let (num, times) = match s.strip_suffix(['x', 'X']) {
            Some(n) => (n, true),
            None => (s, false),
        };
        let v: f64 = num
            .trim()
            .parse()
            .map_err(|_| NetError::RangeSyntax(s.to_string()))?;
        if !(v.is_finite() && v >= 0.0) {
            return Err(NetError::Range(v));
        }
        Ok(if times {
            Range::Times(v)
        } else {
            Range::Units(v)
        })
    }
}

/// Everything the network model needs (module header; CLI flags `--net-*`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NetConfig {
    /// Radio range.
    pub range: Range,
    /// Per-packet loss probability P in [0, 1).
    pub loss: f64,
    /// Mean burst length L (packets) of the Gilbert–Elliott chain; `None`: i.i.d. losses.
    pub burst: Option<f64>,
    /// Payload bytes per packet.
    pub packet_bytes: usize,
    /// Round budget; `None`: until settled (capped at [`NET_ROUND_CAP`]).
    pub rounds: Option<u32>,
    /// Fraction of robots that stop after round 1, in [0, 1].
    pub fail: f64,
    /// Seed of losses and failures (mixed with the scenario).
    pub seed: u64,
}

impl Default for NetConfig {
    /// The perfect network: unlimited range, no loss, 60-byte packets, until settled.
    fn default() -> Self {
        Self {
            range: Range::Unlimited,
            loss: 0.0,
            burst: None,
            packet_bytes: 60,
            rounds: None,
            fail: 0.0,
            seed: 0,
        }
    }
}

/// Why a network configuration is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NetError {
    /// `--net-loss` outside [0, 1).
    #[error("--net-loss must be in [0, 1), got {0}")]
    Loss(f64),
    /// A negative or non-finite range.
    #[error(
        "--net-range must be a non-negative number (world units) or multiple (`1.5x`), got {0}"
    )]
    Range(f64),
    /// A range that does not parse.
    #[error("--net-range: cannot read `{0}` (expected `unlimited`, `R` or `Rx`)")]
    RangeSyntax(String),
    /// A burst length the chain cannot have.
    #[error("--net-burst {burst} with --net-loss {loss}: the mean burst length must be >= 1 and >= loss / (1 - loss)")]
    Burst {
        /// Mean burst length asked for.
        burst: f64,
        /// The loss.
        loss: f64,
    },
    /// A packet too small for one claim.
    #[error("--net-packet-bytes {bytes}: a packet must carry at least one claim ({min} bytes)")]
    PacketTooSmall {
        /// Bytes asked for.
        bytes: usize,
        /// The smallest usable packet.
        min: usize,
    },
    /// A zero round budget where the protocol needs a round (`cbba`).
    #[error("--net-rounds 0: method `{0}` needs at least one round")]
    ZeroRounds(String),
    /// `--net-fail` outside [0, 1].
    #[error("--net-fail must be in [0, 1], got {0}")]
    Fail(f64),
    /// The scenario's robots and the graph disagree (internal use).
    #[error("network built for {built} robots, asked about {asked}")]
    Robots {
        /// Robots of the network.
        built: usize,
        /// Robots asked about.
        asked: usize,
    },
}

impl NetConfig {
    /// Checks every field (the CLI's validation, [`NetError`]).
    ///
    /// # Errors
    /// Loss outside [0, 1), a negative range, an impossible burst length, a packet smaller
    /// than one claim ([`formica_core::claims::MIN_PACKET_BYTES`]), a failure fraction
    /// outside [0, 1].
    pub fn check(&self) -> Result<(), NetError> {
        if !(self.loss >= 0.0 && self.loss < 1.0) {
            return Err(NetError::Loss(self.loss));
        }
        match self.range {
            Range::Unlimited => {}
            Range::Units(r) | Range::Times(r) => {
                if !(r.is_finite() && r >= 0.0) {
                    return Err(NetError::Range(r));
                }
            }
        }
        if let Some(l) = self.burst {
            if !(l.is_finite() && l >= 1.0 && l >= self.loss / (1.0 - self.loss)) {
                return Err(NetError::Burst {
                    burst: l,
                    loss: self.loss,
                });
            }
        }
        let min = formica_core::claims::MIN_PACKET_BYTES;
        if self.packet_bytes < min {
            return Err(NetError::PacketTooSmall {
                bytes: self.packet_bytes,
                min,
            });
        }
        if !(0.0..=1.0).contains(&self.fail) {
            return Err(NetError::Fail(self.fail));
        }
        Ok(())
    }

    /// Whether every message reaches every robot (no loss, no range limit, no failure).
    pub fn is_perfect(&self) -> bool {
        self.loss == 0.0 && self.range == Range::Unlimited && self.fail == 0.0
    }
}

/// What a protocol used on one scenario.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct NetCounts {
    /// Rounds run.
    pub rounds: u32,
    /// Messages broadcast.
    pub messages: u64,
    /// Packets sent.
    pub packets: u64,
    /// Payload bytes sent.
    pub bytes: u64,
    /// Messages received whole (one per receiver).
    pub received: u64,
    /// Received messages the robot dropped as invalid (claims protocol).
    pub dropped: u64,
    /// Whether an "until settled" run settled before the cap (always true with a budget).
    pub settled: bool,
}

/// The smallest range at which the disk graph of `positions` is connected: the longest edge
/// of the Euclidean minimum spanning tree (0 for fewer than two robots).
///
/// # Examples
/// ```
/// use formica_host::network::connectivity_radius;
/// // 0 — 3 — 4 on a line: the MST edges are 3 and 1, the radius 3
/// assert_eq!(connectivity_radius(&[(0.0, 0.0), (3.0, 0.0), (4.0, 0.0)]), 3.0);
/// ```
pub fn connectivity_radius(positions: &[(f32, f32)]) -> f64 {
    let n = positions.len();
    if n < 2 {
        return 0.0;
    }
    let d = |a: usize, b: usize| {
        let (pa, pb) = (positions[a], positions[b]);
        (f64::from(pa.0) - f64::from(pb.0)).hypot(f64::from(pa.1) - f64::from(pb.1))
    };
    let mut in_tree = vec![false; n];
    let mut dist = vec![f64::INFINITY; n];
    dist[0] = 0.0;
    let mut longest = 0.0f64;
    for _ in 0..n {
        let mut u = usize::MAX;
        for v in 0..n {
            if !in_tree[v] && (u == usize::MAX || dist[v] < dist[u]) {
                u = v;
            }
        }
        in_tree[u] = true;
        longest = longest.max(dist[u]);
        for v in 0..n {
            if !in_tree[v] {
                dist[v] = dist[v].min(d(u, v));
            }
        }
    }
    longest
}

/// A 64-bit key of a scenario's robots (positions and capacities) and task count, to seed
/// the network per scenario without an index.
pub fn scenario_key(scn: &crate::scenario::ScenarioData) -> u64 {
    let mut h = mix(scn.tasks.len() as u64);
    for r in &scn.robots {
        h = mix(h ^ u64::from(r.x.to_bits()));
        h = mix(h ^ u64::from(r.y.to_bits()));
        h = mix(h ^ u64::from(r.capacity.to_bits()));
    }
    h
}

/// SplitMix64's finaliser.
pub fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The Gilbert chain's transition probabilities.
#[derive(Debug, Clone, Copy)]
struct Gilbert {
    /// good → bad.
    gb: f64,
    /// bad → good.
    bg: f64,
}

impl Gilbert {
    fn pi_bad(&self) -> f64 {
        if self.gb + self.bg > 0.0 {
            self.gb / (self.gb + self.bg)
        } else {
            0.0
        }
    }
}

/// One scenario's radio (module header).
#[derive(Debug, Clone)]
pub struct Network {
    n: usize,
    neighbours: Vec<Vec<u32>>,
    loss: f64,
    gilbert: Option<Gilbert>,
    /// Per directed link (sender · n + receiver): is the chain in the bad state.
    bad: Vec<bool>,
    failed: Vec<bool>,
    rng: ChaCha8Rng,
    packet_bytes: usize,
    range: f64,
    diameter: u32,
    counts: NetCounts,
}

impl Network {
    /// The radio of a swarm at `positions` under `cfg`, seeded by `seed` (mixed with
    /// `cfg.seed`).
    ///
    /// # Errors
    /// [`NetConfig::check`]'s errors.
    pub fn new(cfg: &NetConfig, positions: &[(f32, f32)], seed: u64) -> Result<Self, NetError> {
        cfg.check()?;
        let n = positions.len();
        let range = match cfg.range {
            Range::Unlimited => f64::INFINITY,
            Range::Units(r) => r,
            Range::Times(x) => x * connectivity_radius(positions),
        };
        let neighbours: Vec<Vec<u32>> = (0..n)
            .map(|i| {
                (0..n)
                    .filter(|&k| {
                        k != i && {
                            let (a, b) = (positions[i], positions[k]);
                            let d = (f64::from(a.0) - f64::from(b.0))
                                .hypot(f64::from(a.1) - f64::from(b.1));
                            d <= range
                        }
                    })
                    .map(|k| k as u32)
                    .collect()
            })
            .collect();
        let mut rng = ChaCha8Rng::seed_from_u64(mix(cfg.seed ^ mix(seed)));
        let gilbert = cfg.burst.map(|l| Gilbert {
            gb: (cfg.loss / (l * (1.0 - cfg.loss))).min(1.0),
            bg: 1.0 / l,
        });
        let bad = match gilbert {
            Some(g) if cfg.loss > 0.0 => {
                let pb = g.pi_bad();
                (0..n * n).map(|_| rng.random::<f64>() < pb).collect()
            }
            _ => vec![false; n * n],
        };
        let mut failed = vec![false; n];
        let k = ((cfg.fail * n as f64) + 0.5).floor() as usize;
        if k > 0 {
            let mut idx: Vec<usize> = (0..n).collect();
            // Fisher–Yates on a separate stream, so failures do not move the loss draws
            let mut frng = ChaCha8Rng::seed_from_u64(mix(cfg.seed ^ mix(seed ^ 0xFA11)));
            for a in (1..n).rev() {
                let b = frng.random_range(0..=a);
                idx.swap(a, b);
            }
            for &i in idx.iter().take(k.min(n)) {
                failed[i] = true;
            }
        }
        let mut net = Self {
            n,
            neighbours,
            loss: cfg.loss,
            gilbert,
            bad,
            failed,
            rng,
            packet_bytes: cfg.packet_bytes.max(1),
            range,
            diameter: 0,
            counts: NetCounts::default(),
        };
        net.diameter = net.hop_diameter();
        Ok(net)
    }

    /// Robots of the swarm.
    pub fn robots(&self) -> usize {
        self.n
    }

    /// The range in world units (∞ when unlimited).
    pub fn range(&self) -> f64 {
        self.range
    }

    /// Robot `i`'s neighbours (the robots that hear it and that it hears).
    pub fn neighbours(&self, i: usize) -> &[u32] {
        self.neighbours.get(i).map_or(&[], Vec::as_slice)
    }

    /// The largest hop diameter over the graph's components (0 for isolated robots).
    pub fn diameter(&self) -> u32 {
        self.diameter
    }

    fn hop_diameter(&self) -> u32 {
        let mut best = 0u32;
        let mut dist = vec![u32::MAX; self.n];
        let mut queue = std::collections::VecDeque::new();
        for s in 0..self.n {
            dist.iter_mut().for_each(|d| *d = u32::MAX);
            dist[s] = 0;
            queue.clear();
            queue.push_back(s);
            while let Some(u) = queue.pop_front() {
                best = best.max(dist[u]);
                for &v in &self.neighbours[u] {
                    let v = v as usize;
                    if dist[v] == u32::MAX {
                        dist[v] = dist[u] + 1;
                        queue.push_back(v);
                    }
                }
            }
        }
        best
    }

    /// Whether robot `i` works in round `round` (1-based): failed robots work in round 1 only.
    pub fn alive(&self, i: usize, round: u32) -> bool {
        !self.failed.get(i).copied().unwrap_or(true) || round <= 1
    }

    /// Whether robot `i` executes its tasks at the end (it did not fail).
    pub fn survives(&self, i: usize) -> bool {
        !self.failed.get(i).copied().unwrap_or(true)
    }

    /// Packets of a message of `bytes` bytes (at least one).
    pub fn fragments(&self, bytes: usize) -> u64 {
        bytes.div_ceil(self.packet_bytes).max(1) as u64
    }

    /// Probability that one message of `bytes` bytes gets through one link (stationary).
    pub fn delivery_probability(&self, bytes: usize) -> f64 {
        let f = self.fragments(bytes) as f64;
        match self.gilbert {
            Some(g) if self.loss > 0.0 => (1.0 - g.pi_bad()) * (1.0 - g.gb).powf(f - 1.0),
            _ => (1.0 - self.loss).powf(f),
        }
    }

    /// Quiet rounds after which an "until settled" run of messages of `bytes` bytes stops
    /// (module header): `max(2, ⌈2·max(D, 1) / p⌉)`, at most [`NET_ROUND_CAP`].
    pub fn settle_window(&self, bytes: usize) -> u32 {
        let p = self.delivery_probability(bytes);
        let d = f64::from(self.diameter.max(1));
        let w = if p > 0.0 {
            (2.0 * d / p).ceil()
        } else {
            f64::INFINITY
        };
        w.clamp(2.0, f64::from(NET_ROUND_CAP)) as u32
    }

    /// Counts so far.
    pub fn counts(&self) -> NetCounts {
        self.counts
    }

    /// Notes that round `round` ran (the count of rounds is the largest noted).
    pub fn note_round(&mut self, round: u32) {
        self.counts.rounds = self.counts.rounds.max(round);
    }

    /// Adds `k` invalid messages dropped by receivers.
    pub fn note_dropped(&mut self, k: u64) {
        self.counts.dropped += k;
    }

    /// Marks the run settled (or not).
    pub fn set_settled(&mut self, settled: bool) {
        self.counts.settled = settled;
    }

    /// Robot `sender` broadcasts a message of `bytes` bytes in round `round`: counts it and
    /// pushes every working neighbour that receives it whole to `out` (cleared first), in
    /// index order. A robot that does not work this round sends nothing.
    pub fn broadcast(&mut self, round: u32, sender: usize, bytes: usize, out: &mut Vec<u32>) {
        out.clear();
        if sender >= self.n || !self.alive(sender, round) {
            return;
        }
        let f = self.fragments(bytes);
        self.counts.messages += 1;
        self.counts.packets += f;
        self.counts.bytes += bytes as u64;
        let p_iid = (1.0 - self.loss).powf(f as f64);
        for idx in 0..self.neighbours[sender].len() {
            let r = self.neighbours[sender][idx] as usize;
            if !self.alive(r, round) {
                continue;
            }
            let ok = if self.loss == 0.0 {
                true
            } else if let Some(g) = self.gilbert {
                self.gilbert_message(g, sender * self.n + r, f)
            } else {
                self.rng.random::<f64>() < p_iid
            };
            if ok {
                out.push(r as u32);
                self.counts.received += 1;
            }
        }
    }

    /// Steps link `link`'s chain over the `f` packets of one message (module header);
    /// whether all of them got through.
    fn gilbert_message(&mut self, g: Gilbert, link: usize, f: u64) -> bool {
        let pi_b = g.pi_bad();
        let lambda = 1.0 - g.gb - g.bg;
        let was_bad = self.bad[link];
        // the first packet's state
        let first_bad = if was_bad {
            self.rng.random::<f64>() >= g.bg
        } else {
            self.rng.random::<f64>() < g.gb
        };
        // steps left after the first bad packet, if any
        let steps_after_bad = if first_bad {
            Some(f - 1)
        } else {
            let rest = f - 1; // transitions after the first (good) packet
            let all_good = (1.0 - g.gb).powf(rest as f64);
            let u: f64 = self.rng.random();
            if u < all_good {
                None
            } else {
                // k good → good steps before the first good → bad one, k < rest
                let k = if g.gb >= 1.0 {
                    0
                } else {
                    let v: f64 = self.rng.random();
                    let x = (1.0 - v * (1.0 - all_good)).ln() / (1.0 - g.gb).ln();
                    (x.floor().max(0.0) as u64).min(rest.saturating_sub(1))
                };
                Some(rest - k - 1)
            }
        };
        match steps_after_bad {
            None => {
                self.bad[link] = false;
                true
            }
            Some(m) => {
                let p_bad = pi_b + (1.0 - pi_b) * lambda.powf(m as f64);
                self.bad[link] = self.rng.random::<f64>() < p_bad;
                false
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, step: f32) -> Vec<(f32, f32)> {
        (0..n).map(|i| (i as f32 * step, 0.0)).collect()
    }

    #[test]
    fn validation_is_typed() {
        let ok = NetConfig::default();
        ok.check().unwrap();
        let bad = |c: NetConfig| c.check().unwrap_err();
        assert_eq!(bad(NetConfig { loss: 1.0, ..ok }), NetError::Loss(1.0));
        assert_eq!(bad(NetConfig { loss: -0.1, ..ok }), NetError::Loss(-0.1));
        assert!(matches!(
            bad(NetConfig {
                loss: f64::NAN,
                ..ok
            }),
            NetError::Loss(_)
        ));
        assert_eq!(
            bad(NetConfig {
                range: Range::Units(-1.0),
                ..ok
            }),
            NetError::Range(-1.0)
        );
        assert_eq!(
            bad(NetConfig {
                packet_bytes: 8,
                ..ok
            }),
            NetError::PacketTooSmall { bytes: 8, min: 9 }
        );
        assert!(matches!(
            bad(NetConfig {
                loss: 0.9,
                burst: Some(2.0),
                ..ok
            }),
            NetError::Burst { .. }
        ));
        assert_eq!(bad(NetConfig { fail: 1.5, ..ok }), NetError::Fail(1.5));
        assert_eq!("1.5x".parse::<Range>().unwrap(), Range::Times(1.5));
        assert_eq!("80".parse::<Range>().unwrap(), Range::Units(80.0));
        assert_eq!("unlimited".parse::<Range>().unwrap(), Range::Unlimited);
        assert_eq!("-2x".parse::<Range>().unwrap_err(), NetError::Range(-2.0));
        assert!(matches!(
            "far".parse::<Range>().unwrap_err(),
            NetError::RangeSyntax(_)
        ));
    }

    #[test]
    fn range_graph_and_diameter() {
        let pos = grid(5, 10.0);
        assert_eq!(connectivity_radius(&pos), 10.0);
        let cfg = NetConfig {
            range: Range::Times(1.0),
            ..NetConfig::default()
        };
        let net = Network::new(&cfg, &pos, 1).unwrap();
        assert_eq!(net.neighbours(0), &[1]);
        assert_eq!(net.neighbours(2), &[1, 3]);
        assert_eq!(net.diameter(), 4);
        let half = Network::new(
            &NetConfig {
                range: Range::Times(0.5),
                ..cfg
            },
            &pos,
            1,
        )
        .unwrap();
        assert!(half.neighbours(2).is_empty());
        assert_eq!(half.diameter(), 0);
        let all = Network::new(&NetConfig::default(), &pos, 1).unwrap();
        assert_eq!(all.neighbours(0), &[1, 2, 3, 4]);
        assert_eq!(all.diameter(), 1);
        assert_eq!(all.settle_window(100), 2);
    }

    #[test]
    fn fragments_and_counts() {
        let pos = grid(3, 1.0);
        let mut net = Network::new(&NetConfig::default(), &pos, 1).unwrap();
        assert_eq!(net.fragments(418), 7);
        assert_eq!(net.fragments(60), 1);
        assert_eq!(net.fragments(0), 1);
        let mut out = Vec::new();
        net.broadcast(1, 0, 418, &mut out);
        assert_eq!(out, vec![1, 2]);
        let c = net.counts();
        assert_eq!((c.messages, c.packets, c.bytes, c.received), (1, 7, 418, 2));
    }

    /// The measured loss rates match the model: i.i.d. per message (1 − P)^F, and the
    /// Gilbert chain's stationary loss P with mean burst length L on one-packet messages.
    #[test]
    fn loss_rates_match_the_model() {
        let pos = grid(2, 1.0);
        for (burst, f_bytes) in [(None, 120usize), (Some(4.0), 60), (Some(4.0), 180)] {
            let cfg = NetConfig {
                loss: 0.3,
                burst,
                ..NetConfig::default()
            };
            let mut net = Network::new(&cfg, &pos, 7).unwrap();
            let mut out = Vec::new();
            let trials = 40_000;
            let (mut got, mut runs, mut lost_run, mut prev_lost) = (0usize, 0usize, 0usize, false);
            for r in 0..trials {
                net.broadcast(1 + r, 0, f_bytes, &mut out);
                let lost = out.is_empty();
                got += usize::from(!lost);
                if lost {
                    lost_run += 1;
                    if !prev_lost {
                        runs += 1;
                    }
                }
                prev_lost = lost;
            }
            let rate = got as f64 / f64::from(trials);
            let expect = net.delivery_probability(f_bytes);
            assert!((rate - expect).abs() < 0.015, "{burst:?} {rate} {expect}");
            if burst.is_some() && f_bytes == 60 {
                let mean_burst = lost_run as f64 / runs as f64;
                assert!((mean_burst - 4.0).abs() < 0.3, "{mean_burst}");
                assert!((expect - 0.7).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn same_seed_same_deliveries_and_failures() {
        let pos = grid(20, 1.0);
        let cfg = NetConfig {
            loss: 0.5,
            fail: 0.25,
            ..NetConfig::default()
        };
        let run = |seed| {
            let mut net = Network::new(&cfg, &pos, seed).unwrap();
            let mut out = Vec::new();
            let mut log = Vec::new();
            for r in 1..4 {
                for s in 0..20 {
                    net.broadcast(r, s, 30, &mut out);
                    log.push(out.clone());
                }
            }
            (log, (0..20).filter(|&i| !net.survives(i)).count())
        };
        let (a, failed) = run(3);
        assert_eq!(a, run(3).0);
        assert_ne!(a, run(4).0);
        assert_eq!(failed, 5);
    }
}
