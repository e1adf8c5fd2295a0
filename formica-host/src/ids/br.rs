//! `id-br`: the per-ID best-response equilibrium on a shared virtual swarm (docs/ids.md §3).
//!
//! # The problem
//! Robot i (ID i of N) lies uniformly on Ω, unknown to the others; its policy π_i maps its
//! position to a task set. Let `F_ij` be the CDF of robot i's accepted bid on task j (0 if it
//! does not take j) over its position. The expected objective (SPEC.md §6) is
//!
//! `J = Σ_j ∫_0^∞ (1 − Π_i F_ij(y)) dy`,
//!
//! and for robot k it is `J = const_k + E_p[Σ_{j∈π_k(p)} v_kj(b_j(p))]` with
//! `v_kj(b) = ∫_0^b Π_{i≠k} F_ij(y) dy`, the expected gain over the best other taker: J is
//! linear in robot k's own policy, so its best response is, at every position, the knapsack
//! `max Σ v_kj(b_j) x_j  s.t.  Σ b_j x_j ≤ C`, and a person-by-person (Gauss–Seidel) sweep
//! over k = 0…N−1 never lowers J.
//!
//! # Method ([`IdEquilibrium::compute`])
//! - Virtual swarm: M Halton points (bases 2, 3; [`crate::mfe::virtual_positions`]) shared by
//!   every ID; policy i is its task set at each point (pure), so `F_ij` is an empirical CDF
//!   with atoms of mass 1/M. Every robot computes the same points, hence the same result.
//! - Starts: all IDs greedy, and the `id-deal` rule (own tasks nearest first, or by bid) at
//!   every point; each start runs its sweeps and the start with the largest virtual J wins.
//! - Sweep: for k = 0…N−1, `v_kj` at every virtual bid by one ascending pass per task over the
//!   M sorted bids and the atoms of the other IDs (O(M + atoms) per task), the DP knapsack
//!   ([`crate::mfe::dp`]) at every point, and the point's task set replaced where the DP's
//!   value is larger (so J never falls). Sweeps stop after `rounds`, or when the largest gain
//!   of a sweep is below `tol · J`.
//! - Certificate: one more sweep without changes gives, per ID, the gain it could get alone,
//!   `gain_k = (1/M) Σ_m (v·x_BR − v·x_m)`; [`IdEquilibrium::certificate`] is the largest.
//!   It is zero at a person-by-person optimum (up to the DP's rounding).
//!
//! The robot (ID k, its own position) then solves the same knapsack at its own bids against
//! `v_kj` of the final state ([`IdValueFn`]).
//!
//! # Cost
//! One sweep: N × (T passes of O(M + atoms) and M knapsacks of O(T + K · cells)). Measured
//! costs are in docs/ids.md. No randomness: the same scenario and configuration give the same
//! bits.

use crate::mfe::dp::Dp;
use crate::mfe::virtual_positions;
use crate::policy::{Allocation, Policy, PolicyError, RunInfo, HOST_MAX_TASKS};
use crate::scenario::ScenarioData;
use formica_core::bids::bid;
use formica_core::id_deal::{id_deal, DealConfig, DealScratch, OwnOrder};
use formica_core::knapsack::greedy_fill;
use formica_core::roster::Roster;
use formica_core::{Robot, Scenario};
use rayon::prelude::*;
use std::time::Instant;

use super::{believed_world, greedy_decision, RosterAssignment};

/// Settings of the `id-br` equilibrium.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BrConfig {
    /// Virtual points M (shared by every ID); 0 picks 256 for N ≤ 64, else `max(8192 / N, 32)`
    /// (docs/ids.md §3).
    pub virtual_robots: usize,
    /// Most sweeps over the IDs per start.
    pub rounds: usize,
    /// A sweep whose largest gain is below `tol · J` ends the start.
    pub tol: f64,
    /// Start from greedy.
    pub start_greedy: bool,
    /// Start from `id-deal` (own tasks nearest first).
    pub start_deal: bool,
    /// Start from `id-deal` with own tasks by bid.
    pub start_deal_bid: bool,
    /// DP knapsack: capacity cells.
    pub cells: usize,
    /// DP knapsack: candidate limit L.
    pub candidates: usize,
    /// DP knapsack: weight cover of the ratio candidates.
    pub cover: f64,
}

impl Default for BrConfig {
    /// M auto, at most 8 sweeps, tol 1e-4, the two deal starts (greedy was chosen in 1 of 20
    /// tuning scenarios, docs/ids.md §3), the `mfe` knapsack settings.
    fn default() -> Self {
        Self {
            virtual_robots: 0,
            rounds: 8,
            tol: 1e-4,
            start_greedy: false,
            start_deal: true,
            start_deal_bid: true,
            cells: 500,
            candidates: 48,
            cover: 2.0,
        }
    }
}

impl BrConfig {
    /// M for a swarm of `robots`.
    pub fn virtual_robots_for(&self, robots: u32) -> usize {
        if self.virtual_robots > 0 {
            self.virtual_robots
        } else {
            let n = robots.max(1) as usize;
            if n <= 64 {
                256
            } else {
                (8192 / n).max(32)
            }
        }
    }
}

/// Why the equilibrium cannot be computed.
#[derive(Debug, thiserror::Error)]
pub enum BrError {
    /// The core refused the scenario.
    #[error("core: {0}")]
    Core(#[from] formica_core::Error),
    /// A setting is out of range.
    #[error("id-br config: {0}")]
    Config(&'static str),
    /// The capacity is not a positive finite number.
    #[error("id-br: capacity {0} is not a positive finite number")]
    Capacity(f32),
    /// Fewer than two IDs.
    #[error("id-br: a swarm of {0} has no one to share tasks with")]
    TooFewRobots(u32),
}

/// One start's outcome.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StartLog {
    /// `greedy`, `deal` or `deal-bid`.
    pub start: String,
    /// Virtual J before the first sweep and after each sweep.
    pub objective: Vec<f64>,
}

/// A computed per-ID equilibrium (module header).
#[derive(Debug, Clone)]
pub struct IdEquilibrium {
    n: usize,
    m: usize,
    t: usize,
    cap: f32,
    /// Robot-major virtual bids `bids[m·T + j]`.
    bids: Vec<f32>,
    /// Task-major ascending: `sorted_bid[j·M + r]`.
    sorted_bid: Vec<f32>,
    /// Task-major: the point at sorted position r.
    order: Vec<u32>,
    /// Robot-major: the sorted position of point m on task j.
    rank: Vec<u32>,
    state: State,
    objective: f64,
    gains: Vec<f64>,
    starts: Vec<StartLog>,
    chosen: usize,
}

/// The policies of all IDs and what is derived from them.
#[derive(Debug, Clone)]
struct State {
    /// `choices[i·M + m]`: the task set of ID i at point m, ascending.
    choices: Vec<Vec<u32>>,
    /// `counts[i·T + j]`: points where ID i takes task j.
    counts: Vec<u32>,
    /// Per task, the atoms (sorted position, ID), ascending.
    atoms: Vec<Vec<(u32, u32)>>,
    /// Per task, `Π_{i: F_ij(0) > 0} F_ij(0)` and the number of IDs with `F_ij(0) = 0`.
    prod: Vec<f64>,
    zeros: Vec<u32>,
}

impl IdEquilibrium {
    /// Runs the sweeps for the tasks and world of `scn` (N from its world) and the common
    /// capacity `cap` (module header). Uses nothing about robot positions.
    ///
    /// # Errors
    /// [`BrError::Capacity`], [`BrError::TooFewRobots`] for N < 2, [`BrError::Config`] for
    /// zero cells or candidates, or more than 2²⁰ virtual points.
    pub fn compute(scn: &Scenario<'_>, cap: f32, config: &BrConfig) -> Result<Self, BrError> {
        if !(cap.is_finite() && cap > 0.0) {
            return Err(BrError::Capacity(cap));
        }
        let robots = scn.world().robots;
        if robots < Roster::MIN_ROBOTS {
            return Err(BrError::TooFewRobots(robots));
        }
        if config.cells == 0 || config.candidates == 0 {
            return Err(BrError::Config("cells and candidates must be at least 1"));
        }
        let m = config.virtual_robots_for(robots);
        if m > 1 << 20 {
            return Err(BrError::Config("at most 2^20 virtual points"));
        }
        let (n, t) = (robots as usize, scn.len());
        let world = scn.world();
        let pos = virtual_positions(m, world.width, world.height);
        let mut bids = vec![0.0f32; m * t];
        bids.par_chunks_mut(t).zip(&pos).for_each(|(row, &(x, y))| {
            for (b, task) in row.iter_mut().zip(scn.tasks()) {
                *b = bid(x, y, task, world.eps);
            }
        });
        let mut sorted_bid = vec![0.0f32; m * t];
        let mut order = vec![0u32; m * t];
        sorted_bid
            .par_chunks_mut(m)
            .zip(order.par_chunks_mut(m))
            .enumerate()
            .for_each(|(j, (sb, ord))| {
                let mut keys: Vec<u64> = (0..m)
                    .map(|r| (u64::from(bids[r * t + j].to_bits()) << 32) | r as u64)
                    .collect();
                keys.sort_unstable();
                for ((s, o), &k) in sb.iter_mut().zip(ord.iter_mut()).zip(&keys) {
                    *o = k as u32;
                    *s = f32::from_bits((k >> 32) as u32);
                }
            });
        let mut rank = vec![0u32; m * t];
        for (j, ord) in order.chunks(m).enumerate() {
            for (r, &o) in ord.iter().enumerate() {
                rank[o as usize * t + j] = r as u32;
            }
        }
        let mut eq = Self {
            n,
            m,
            t,
            cap,
            bids,
            sorted_bid,
            order,
            rank,
            state: State {
                choices: Vec::new(),
                counts: Vec::new(),
                atoms: Vec::new(),
                prod: Vec::new(),
                zeros: Vec::new(),
            },
            objective: 0.0,
            gains: vec![0.0; n],
            starts: Vec::new(),
            chosen: 0,
        };
        let mut best: Option<(f64, State)> = None;
        let mut starts = Vec::new();
        if config.start_greedy {
            starts.push("greedy");
        }
        if config.start_deal {
            starts.push("deal");
        }
        if config.start_deal_bid {
            starts.push("deal-bid");
        }
        if starts.is_empty() {
            starts.push("greedy");
        }
        let mut dps: Vec<Dp> = (0..m)
            .map(|_| Dp::new(config.cells, config.candidates, config.cover))
            .collect();
        for (s, name) in starts.iter().enumerate() {
            let choices = match *name {
                "greedy" => eq.greedy_start(),
                "deal" => eq.deal_start(scn, &pos, OwnOrder::Nearest)?,
                _ => eq.deal_start(scn, &pos, OwnOrder::Bid)?,
            };
            eq.state = eq.state_of(choices);
            let mut log = vec![eq.virtual_objective()];
            for _ in 0..config.rounds {
                let mut largest = 0.0f64;
                for k in 0..n {
                    largest = largest.max(eq.respond(k, &mut dps, true));
                }
                let j = eq.virtual_objective();
                log.push(j);
                if largest < config.tol * j {
                    break;
                }
            }
            let j = log.last().copied().unwrap_or(0.0);
            eq.starts.push(StartLog {
                start: (*name).to_string(),
                objective: log,
            });
            if best.as_ref().is_none_or(|(bj, _)| j > *bj) {
                eq.chosen = s;
                best = Some((j, eq.state.clone()));
            }
        }
        if let Some((j, state)) = best {
            eq.state = state;
            eq.objective = j;
        }
        // the certificate: every ID's gain alone against the final state, nothing changed
        for k in 0..n {
            eq.gains[k] = eq.respond(k, &mut dps, false);
        }
        Ok(eq)
    }

    fn greedy_start(&self) -> Vec<Vec<u32>> {
        let (m, t) = (self.m, self.t);
        let per_point: Vec<Vec<u32>> = (0..m)
            .into_par_iter()
            .map(|p| {
                let row = &self.bids[p * t..(p + 1) * t];
                let mut order = vec![0u16; t];
                let mut out = Box::new(heapless::Vec::<u16, HOST_MAX_TASKS>::new());
                greedy_fill(row, row, self.cap, &mut order, &mut out);
                let mut c: Vec<u32> = out.iter().map(|&j| u32::from(j)).collect();
                c.sort_unstable();
                c
            })
            .collect();
        (0..self.n).flat_map(|_| per_point.clone()).collect()
    }

    fn deal_start(
        &self,
        scn: &Scenario<'_>,
        pos: &[(f32, f32)],
        own: OwnOrder,
    ) -> Result<Vec<Vec<u32>>, BrError> {
        let config = DealConfig {
            own,
            fill_others: true,
        };
        let (n, cap) = (self.n as u32, self.cap);
        (0..self.n * self.m)
            .into_par_iter()
            .map_init(
                || {
                    (
                        Box::new(DealScratch::<HOST_MAX_TASKS>::new()),
                        Box::new(heapless::Vec::<u16, HOST_MAX_TASKS>::new()),
                    )
                },
                |(scratch, out), c| {
                    let (i, p) = (c / self.m, c % self.m);
                    let (x, y) = pos[p];
                    let robot = Robot {
                        x,
                        y,
                        capacity: cap,
                    };
                    let roster = Roster {
                        id: i as u32,
                        robots: n,
                    };
                    id_deal(scn, &robot, &roster, &config, scratch, out).map_err(|e| match e {
                        formica_core::id_deal::IdError::Core(c) => BrError::Core(c),
                        formica_core::id_deal::IdError::Roster(_) => BrError::TooFewRobots(n),
                    })?;
                    let mut v: Vec<u32> = out.iter().map(|&j| u32::from(j)).collect();
                    v.sort_unstable();
                    Ok(v)
                },
            )
            .collect()
    }

    fn state_of(&self, choices: Vec<Vec<u32>>) -> State {
        let (n, m, t) = (self.n, self.m, self.t);
        let mut counts = vec![0u32; n * t];
        let mut atoms: Vec<Vec<(u32, u32)>> = vec![Vec::new(); t];
        for i in 0..n {
            for p in 0..m {
                for &j in &choices[i * m + p] {
                    let j = j as usize;
                    counts[i * t + j] += 1;
                    atoms[j].push((self.rank[p * t + j], i as u32));
                }
            }
        }
        atoms.par_iter_mut().for_each(|a| a.sort_unstable());
        let mut state = State {
            choices,
            counts,
            atoms,
            prod: vec![1.0; t],
            zeros: vec![0; t],
        };
        for j in 0..t {
            self.refresh_task(&mut state, j);
        }
        state
    }

    fn refresh_task(&self, state: &mut State, j: usize) {
        let (m, t) = (self.m as u32, self.t);
        let (mut prod, mut zeros) = (1.0f64, 0u32);
        for i in 0..self.n {
            let c = state.counts[i * t + j];
            if c >= m {
                zeros += 1;
            } else if c > 0 {
                prod *= f64::from(m - c) / f64::from(m);
            }
        }
        state.prod[j] = prod;
        state.zeros[j] = zeros;
    }

    /// The virtual J of the current state.
    fn virtual_objective(&self) -> f64 {
        let (m, t, n) = (self.m, self.t, self.n);
        let st = &self.state;
        (0..t)
            .into_par_iter()
            .map_init(
                || vec![0u32; n],
                |seen, j| {
                    let mut zeros = st.zeros[j];
                    let mut prod = st.prod[j];
                    let level = |z: u32, p: f64| if z > 0 { 0.0 } else { p };
                    let mut lvl = level(zeros, prod);
                    let (mut obj, mut prev) = (0.0f64, 0.0f64);
                    for &(r, i) in &st.atoms[j] {
                        let y = f64::from(self.sorted_bid[j * m + r as usize]);
                        obj += (y - prev) * (1.0 - lvl);
                        prev = y;
                        step(&mut zeros, &mut prod, seen, st, i, j, m, t);
                        lvl = level(zeros, prod);
                    }
                    for &(_, i) in &st.atoms[j] {
                        seen[i as usize] = 0;
                    }
                    obj
                },
            )
            .collect::<Vec<f64>>()
            // summed in task order: rayon's own sum associates as the work was split, which
            // changes the last bit from run to run
            .iter()
            .sum()
    }

    /// `v_kj` at every virtual bid, task-major by point: `out[j·M + point]` (0 above C).
    fn values_of(&self, k: usize, out: &mut [f32]) {
        let (m, t, n) = (self.m, self.t, self.n);
        let st = &self.state;
        out.par_chunks_mut(m).enumerate().for_each_init(
            || vec![0u32; n],
            |seen, (j, vj)| {
                let nk = st.counts[k * t + j];
                let mut zeros = st.zeros[j];
                let mut prod = st.prod[j];
                if nk as usize >= m {
                    zeros -= 1;
                } else if nk > 0 {
                    prod /= (m as u32 - nk) as f64 / m as f64;
                }
                let level = |z: u32, p: f64| if z > 0 { 0.0 } else { p };
                let mut lvl = level(zeros, prod);
                let atoms = &st.atoms[j];
                let (mut g, mut prev, mut a) = (0.0f64, 0.0f64, 0usize);
                for r in 0..m {
                    let yf = self.sorted_bid[j * m + r];
                    let y = f64::from(yf);
                    g += (y - prev) * lvl;
                    prev = y;
                    vj[self.order[j * m + r] as usize] =
                        if yf <= self.cap { g as f32 } else { 0.0 };
                    while let Some(&(ar, i)) = atoms.get(a) {
                        if ar as usize != r {
                            break;
                        }
                        a += 1;
                        if i as usize != k {
                            step(&mut zeros, &mut prod, seen, st, i, j, m, t);
                            lvl = level(zeros, prod);
                        }
                    }
                }
                for &(_, i) in atoms {
                    seen[i as usize] = 0;
                }
            },
        );
    }

    /// ID k's best response at every point: its gain `(1/M) Σ_m (v·x_BR − v·x_m)`; with
    /// `update`, the points where the response is better take it.
    fn respond(&mut self, k: usize, dps: &mut [Dp], update: bool) -> f64 {
        let (m, t) = (self.m, self.t);
        let mut tm = vec![0.0f32; m * t];
        self.values_of(k, &mut tm);
        let mut rm = vec![0.0f32; m * t];
        for j in 0..t {
            for p in 0..m {
                rm[p * t + j] = tm[j * m + p];
            }
        }
        let cap = self.cap;
        let bids = &self.bids;
        let choices = &self.state.choices[k * m..(k + 1) * m];
        let results: Vec<(f64, Option<Vec<u32>>)> = dps
            .par_iter_mut()
            .enumerate()
            .map(|(p, dp)| {
                let row = &rm[p * t..(p + 1) * t];
                let current: f64 = choices[p].iter().map(|&j| f64::from(row[j as usize])).sum();
                let mut out = Vec::new();
                let best = dp.solve(row, &bids[p * t..(p + 1) * t], cap, &mut out);
                if best > current {
                    (best - current, Some(out))
                } else {
                    (0.0, None)
                }
            })
            .collect();
        let gain = results.iter().map(|r| r.0).sum::<f64>() / m as f64;
        if update && results.iter().any(|r| r.1.is_some()) {
            for (p, (_, new)) in results.into_iter().enumerate() {
                if let Some(new) = new {
                    self.state.choices[k * m + p] = new;
                }
            }
            self.rebuild(k);
        }
        gain
    }

    /// Recomputes counts, atoms and products after ID k's policy changed.
    fn rebuild(&mut self, k: usize) {
        let (m, t) = (self.m, self.t);
        let old: Vec<u32> = self.state.counts[k * t..(k + 1) * t].to_vec();
        let mut fresh: Vec<Vec<(u32, u32)>> = vec![Vec::new(); t];
        let mut counts = vec![0u32; t];
        for p in 0..m {
            for &j in &self.state.choices[k * m + p] {
                let j = j as usize;
                counts[j] += 1;
                fresh[j].push((self.rank[p * t + j], k as u32));
            }
        }
        self.state.counts[k * t..(k + 1) * t].copy_from_slice(&counts);
        let kk = k as u32;
        self.state
            .atoms
            .par_iter_mut()
            .zip(fresh.par_iter_mut())
            .enumerate()
            .for_each(|(j, (atoms, new))| {
                if old[j] == 0 && new.is_empty() {
                    return;
                }
                new.sort_unstable();
                let kept: Vec<(u32, u32)> = atoms.iter().copied().filter(|a| a.1 != kk).collect();
                let mut merged = Vec::with_capacity(kept.len() + new.len());
                let (mut a, mut b) = (0usize, 0usize);
                while a < kept.len() || b < new.len() {
                    let take_new = match (kept.get(a), new.get(b)) {
                        (Some(x), Some(y)) => y < x,
                        (None, Some(_)) => true,
                        _ => false,
                    };
                    if take_new {
                        merged.push(new[b]);
                        b += 1;
                    } else {
                        merged.push(kept[a]);
                        a += 1;
                    }
                }
                *atoms = merged;
            });
        let mut state = std::mem::replace(
            &mut self.state,
            State {
                choices: Vec::new(),
                counts: Vec::new(),
                atoms: Vec::new(),
                prod: Vec::new(),
                zeros: Vec::new(),
            },
        );
        for j in 0..t {
            if old[j] != counts[j] {
                self.refresh_task(&mut state, j);
            }
        }
        self.state = state;
    }

    /// Virtual points M.
    pub fn virtual_robots(&self) -> usize {
        self.m
    }

    /// The virtual J of the chosen start's final state.
    pub fn objective(&self) -> f64 {
        self.objective
    }

    /// Per ID, the virtual gain it could get alone against the final state.
    pub fn gains(&self) -> &[f64] {
        &self.gains
    }

    /// The person-by-person certificate: the largest of [`Self::gains`].
    pub fn certificate(&self) -> f64 {
        self.gains.iter().copied().fold(0.0, f64::max)
    }

    /// Every start's J history.
    pub fn starts(&self) -> &[StartLog] {
        &self.starts
    }

    /// The chosen start's name.
    pub fn chosen_start(&self) -> &str {
        self.starts
            .get(self.chosen)
            .map_or("", |s| s.start.as_str())
    }

    /// The value functions `v_kj` of ID k against the final state (`None` for k ≥ N).
    pub fn value_fn(&self, k: usize) -> Option<IdValueFn> {
        if k >= self.n {
            return None;
        }
        let (m, t) = (self.m, self.t);
        let st = &self.state;
        let mut seen = vec![0u32; self.n];
        let mut vf = IdValueFn::empty(self.cap, t);
        for j in 0..t {
            let nk = st.counts[k * t + j];
            let mut zeros = st.zeros[j];
            let mut prod = st.prod[j];
            if nk as usize >= m {
                zeros -= 1;
            } else if nk > 0 {
                prod /= (m as u32 - nk) as f64 / m as f64;
            }
            let level = |z: u32, p: f64| if z > 0 { 0.0 } else { p };
            let mut lvl = level(zeros, prod);
            vf.base.push(lvl);
            let (mut g, mut prev) = (0.0f64, 0.0f64);
            for &(r, i) in &st.atoms[j] {
                if i as usize == k {
                    continue;
                }
                let yf = self.sorted_bid[j * m + r as usize];
                g += (f64::from(yf) - prev) * lvl;
                prev = f64::from(yf);
                step(&mut zeros, &mut prod, &mut seen, st, i, j, m, t);
                lvl = level(zeros, prod);
                vf.y.push(yf);
                vf.g.push(g);
                vf.level.push(lvl);
            }
            for &(_, i) in &st.atoms[j] {
                seen[i as usize] = 0;
            }
            vf.off.push(vf.y.len());
        }
        Some(vf)
    }

    /// A DP solver with this run's knapsack settings.
    pub fn solver(config: &BrConfig) -> Dp {
        Dp::new(config.cells, config.candidates, config.cover)
    }
}

/// One atom of ID i on task j passed: F_ij rises by 1/M.
#[allow(clippy::too_many_arguments)]
#[inline]
fn step(
    zeros: &mut u32,
    prod: &mut f64,
    seen: &mut [u32],
    st: &State,
    i: u32,
    j: usize,
    m: usize,
    t: usize,
) {
    let i = i as usize;
    let c = m as u32 - st.counts[i * t + j] + seen[i];
    seen[i] += 1;
    if c == 0 {
        *zeros -= 1;
        *prod *= 1.0 / m as f64;
    } else {
        *prod *= f64::from(c + 1) / f64::from(c);
    }
}

/// `v_kj(b) = ∫_0^b Π_{i≠k} F_ij(y) dy` of one ID, for any bid: the same piecewise-linear
/// form as the anonymous equilibrium's value functions, so the same type.
pub type IdValueFn = crate::mfe::ValueFn;

/// The method `id-br` (module header).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct IdBrPolicy {
    /// Equilibrium settings.
    pub config: BrConfig,
}

/// The outcome of [`IdBrPolicy::allocate_with`].
#[derive(Debug, Clone)]
pub struct BrRun {
    /// Who takes what.
    pub allocation: Allocation,
    /// Robots that fell back to greedy (roster refused).
    pub fallbacks: usize,
    /// The equilibria computed (one per distinct capacity).
    pub equilibria: Vec<IdEquilibrium>,
}

impl IdBrPolicy {
    /// Every robot of `scn` plays its ID's best response (its entry of `roster`) at its own
    /// bids against the equilibrium for the believed N; robots whose entry is refused fall
    /// back to greedy. The equilibrium is the same for every robot of a capacity (it depends
    /// on the task list, the workspace, N and C only), so it is computed once and shared.
    ///
    /// # Errors
    /// The core's validation errors, a bad configuration.
    pub fn allocate_with(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<BrRun, PolicyError> {
        let world = believed_world(scn, roster);
        let core = Scenario::new(&scn.tasks, world)?;
        let mut per_robot = vec![Vec::new(); scn.robots.len()];
        let mut fallbacks = 0usize;
        let mut equilibria: Vec<IdEquilibrium> = Vec::new();
        let mut caps: Vec<f32> = Vec::new();
        let mut bids = vec![0.0f32; scn.tasks.len()];
        let (mut values, mut out) = (Vec::new(), Vec::new());
        let mut dp = IdEquilibrium::solver(&self.config);
        let mut cached: Option<(usize, usize, IdValueFn)> = None;
        for (k, robot) in scn.robots.iter().enumerate() {
            robot.check(&world)?;
            let entry = roster
                .entry(k)
                .filter(|e| e.check(&world, Roster::MIN_ROBOTS).is_ok());
            let Some(entry) = entry else {
                fallbacks += 1;
                per_robot[k] = greedy_decision(&core, robot)?;
                continue;
            };
            let e = match caps
                .iter()
                .position(|c| c.to_bits() == robot.capacity.to_bits())
            {
                Some(e) => e,
                None => {
                    let eq = IdEquilibrium::compute(&core, robot.capacity, &self.config).map_err(
                        |e| match e {
                            BrError::Core(c) => PolicyError::Core(c),
                            other => PolicyError::Other(other.to_string()),
                        },
                    )?;
                    caps.push(robot.capacity);
                    equilibria.push(eq);
                    equilibria.len() - 1
                }
            };
            let id = entry.id as usize;
            if cached.as_ref().is_none_or(|c| c.0 != e || c.1 != id) {
                let vf = equilibria[e]
                    .value_fn(id)
                    .ok_or_else(|| PolicyError::Other(format!("id-br: no ID {id}")))?;
                cached = Some((e, id, vf));
            }
            let Some((_, _, vf)) = cached.as_ref() else {
                continue;
            };
            for (b, task) in bids.iter_mut().zip(&scn.tasks) {
                *b = bid(robot.x, robot.y, task, world.eps);
            }
            vf.values_into(&bids, &mut values);
            out.clear();
            dp.solve(&values, &bids, robot.capacity, &mut out);
            per_robot[k] = out.iter().map(|&j| j as u16).collect();
        }
        Ok(BrRun {
            allocation: Allocation { per_robot },
            fallbacks,
            equilibria,
        })
    }
}

impl super::IdPolicy for IdBrPolicy {
    fn allocate_roster(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<(Allocation, usize), PolicyError> {
        let run = self.allocate_with(scn, roster)?;
        Ok((run.allocation, run.fallbacks))
    }
}

impl Policy for IdBrPolicy {
    fn name(&self) -> &str {
        "id-br"
    }
    fn communication_free(&self) -> bool {
        true
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = Instant::now();
        let run = self.allocate_with(scn, &RosterAssignment::by_index(scn))?;
        let status = run.equilibria.first().map_or_else(
            || format!("id-br: {} robots fell back to greedy", run.fallbacks),
            |eq| {
                format!(
                    "id-br: M={} start={} J={:.4} certificate={:.2e} fallbacks={}",
                    eq.virtual_robots(),
                    eq.chosen_start(),
                    eq.objective(),
                    eq.certificate(),
                    run.fallbacks
                )
            },
        );
        Ok((
            run.allocation,
            RunInfo {
                seconds: start.elapsed().as_secs_f64(),
                bound: None,
                gap: run.equilibria.first().map(IdEquilibrium::certificate),
                status: Some(status),
                ..RunInfo::default()
            },
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};

    fn config() -> BrConfig {
        BrConfig {
            virtual_robots: 64,
            rounds: 3,
            ..BrConfig::default()
        }
    }

    #[test]
    fn sweeps_never_lose_and_the_run_is_deterministic() {
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 2, 0);
        let core = scn.core().unwrap();
        let a = IdEquilibrium::compute(&core, 0.5, &config()).unwrap();
        let b = IdEquilibrium::compute(&core, 0.5, &config()).unwrap();
        assert_eq!(a.objective().to_bits(), b.objective().to_bits());
        assert_eq!(a.gains(), b.gains());
        for s in a.starts() {
            for w in s.objective.windows(2) {
                assert!(w[1] >= w[0] - 1e-9, "{:?}", s);
            }
        }
        // J ≤ Σ C = 8; and the person-by-person certificate is small against J
        assert!(a.objective() <= 8.0 + 1e-9);
        assert!(a.certificate() >= 0.0 && a.certificate() < 0.05 * a.objective());
        // ID rules go past the anonymous ceiling T·C·(1 − (1 − 1/T)^N) = 7.128 on the
        // virtual swarm
        assert!(a.objective() > 7.128, "{}", a.objective());
    }

    #[test]
    fn virtual_objective_matches_its_definition() {
        // J = Σ_j ∫ (1 − Π_i F_ij) from the policies, by brute force on a fine grid
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 2, 1);
        let core = scn.core().unwrap();
        let eq = IdEquilibrium::compute(&core, 0.5, &config()).unwrap();
        let (m, t, n) = (eq.m, eq.t, eq.n);
        let mut total = 0.0f64;
        for j in 0..t {
            let accepted: Vec<Vec<f64>> = (0..n)
                .map(|i| {
                    (0..m)
                        .filter(|&p| eq.state.choices[i * m + p].contains(&(j as u32)))
                        .map(|p| f64::from(eq.bids[p * t + j]))
                        .collect()
                })
                .collect();
            let top = accepted.iter().flatten().copied().fold(0.0, f64::max);
            let steps = 4000;
            let h = top / steps as f64;
            for s in 0..steps {
                let y = (s as f64 + 0.5) * h;
                let prod: f64 = accepted
                    .iter()
                    .map(|a| 1.0 - a.iter().filter(|&&b| b > y).count() as f64 / m as f64)
                    .product();
                total += h * (1.0 - prod);
            }
        }
        assert!(
            (total - eq.objective()).abs() < 1e-3 * eq.objective(),
            "{total} vs {}",
            eq.objective()
        );
        // v_kj of the robot side agrees with the definition at a few bids
        let vf = eq.value_fn(3).unwrap();
        for j in [0usize, 10, 40] {
            let b = 0.2f32;
            let steps = 4000;
            let h = f64::from(b) / steps as f64;
            let mut want = 0.0;
            for s in 0..steps {
                let y = (s as f64 + 0.5) * h;
                let prod: f64 = (0..n)
                    .filter(|&i| i != 3)
                    .map(|i| {
                        let above = (0..m)
                            .filter(|&p| {
                                eq.state.choices[i * m + p].contains(&(j as u32))
                                    && f64::from(eq.bids[p * t + j]) > y
                            })
                            .count();
                        1.0 - above as f64 / m as f64
                    })
                    .product();
                want += h * prod;
            }
            assert!(
                (vf.value(j, b) - want).abs() < 1e-3 * f64::from(b),
                "task {j}"
            );
        }
        assert!(eq.value_fn(16).is_none());
    }

    #[test]
    fn policy_is_feasible_and_bad_input_is_typed() {
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 2, 2);
        let policy = IdBrPolicy { config: config() };
        let (alloc, info) = policy.allocate(&scn).unwrap();
        crate::metrics::evaluate(&scn, &scn.bid_matrix(), &alloc).unwrap();
        assert!(info.status.unwrap().contains("fallbacks=0"));
        let core = scn.core().unwrap();
        assert!(matches!(
            IdEquilibrium::compute(&core, f32::NAN, &config()),
            Err(BrError::Capacity(_))
        ));
        assert!(matches!(
            IdEquilibrium::compute(
                &core,
                0.5,
                &BrConfig {
                    cells: 0,
                    ..config()
                }
            ),
            Err(BrError::Config(_))
        ));
        let one = crate::scenario::on_a_line(10.0, &[1.0, 2.0], &[(1.0, 1.0)]);
        let core1 = one.core().unwrap();
        assert!(matches!(
            IdEquilibrium::compute(&core1, 1.0, &config()),
            Err(BrError::TooFewRobots(1))
        ));
        // a swarm of one plays greedy
        let run = policy
            .allocate_with(&one, &RosterAssignment::by_index(&one))
            .unwrap();
        assert_eq!(run.fallbacks, 1);
    }
}
