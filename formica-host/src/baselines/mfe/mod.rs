//! The mean-field equilibrium (MFE): the best communication-free policy of an anonymous
//! swarm, computed by Frank–Wolfe (fictitious play) on a virtual swarm
//! (docs/mean-field-equilibrium.md; SPEC.md §1–2, §4, §6).
//!
//! # The problem
//! Robots are i.i.d. uniform on Ω and know only the task list, N, the workspace and the
//! capacity, so a communication-free rule is a (mixed) policy π: position → task set, shared
//! by all robots. Let `Y_j = b_j(p) · 1[j ∈ S]` be the accepted bid of ONE robot (0 if it does
//! not take j), `F_j` its CDF over positions and π. The expected objective (SPEC.md §6) is
//!
//! `J(π) = Σ_j E[max of N i.i.d. Y_j] = Σ_j ∫_0^∞ (1 − F_j(y)^N) dy`,
//!
//! concave in π (F_j is linear in π). Its gradient with respect to "a robot at p takes S" is
//! `N · Σ_{j∈S} v_j(b_j(p))` with `v_j(b) = ∫_0^b F_j(y)^(N−1) dy`, the expected gain over the
//! best other taker; so the Frank–Wolfe linear step is, at every position, the
//! marginal-value knapsack `max Σ_j v_j(b_j) x_j  s.t.  Σ_j b_j x_j ≤ C`.
//!
//! # Method ([`Equilibrium::compute`])
//! - Virtual swarm: M points of the Halton sequence (bases 2, 3; indices 1…M) scaled to Ω,
//!   the same for every robot. `F_j` is the empirical CDF over those M points.
//! - Iterate 0: every virtual robot plays greedy (SPEC.md §4, ĥ = 0).
//! - Step k = 1…K: compute `v_j` of the current mixture at every virtual bid (one ascending
//!   pass per task over the M bids, O(M·T)); solve each virtual robot's knapsack by DP
//!   ([`dp`], rayon over virtual robots, each robot's answer independent of the split, so
//!   deterministic); the FW duality gap `g_k = N/M · Σ_m (v·x_BR − v·p_m)` bounds
//!   `J* − J_k` (up to the knapsack's grid rounding); exact line search on the new
//!   iterate's weight γ (J is concave in γ: safeguarded Newton on J'(γ)); mixture weights `w ← ((1−γ)w, γ)`.
//! - Output: iterates S_k (per virtual robot), the weight history, per-step J, gap and γ,
//!   the certificate `bound = min_k (J_k + g_k)`, and per task the final mixture's `F_j` on
//!   the core's 64-bin grid in normalised units b' = b·ℓ/R̄ ([`Equilibrium::densities`]),
//!   the mass of "not taken" in bin 0.
//!
//! Deterministic: same scenario and configuration, same bits (no randomness at all).
//!
//! # Cost
//! Per step: two O(M·T) passes, M knapsacks of O(T + 1.5 L · cells), a line search of
//! O(A) per evaluation over the A (virtual robot, task) pairs with positive mixture mass.
//! Memory: about 33 bytes per (virtual robot, task) pair (≈ 70 MB at the large preset). Figures in the docs.
//!
//! The robot side lives in [`policy`]: the `mfe` method (each robot samples an iterate from
//! the weights with its own randomness and plays its best response at its own bids) and the
//! deterministic marginal-value rule over the binned `F_j` with the core's
//! [`formica_core::marginal::MarginalValue`].

pub mod dp;
pub mod policy;

use dp::Dp;
use formica_core::bids::bid;
use formica_core::grid::{bin_of, Density, BINS};
use formica_core::knapsack::greedy_fill;
use formica_core::{Robot, Scenario};
use rayon::prelude::*;

pub use policy::{equilibrium_targets, MfeDetPolicy, MfePolicy, ServedDensities};

/// Settings of the Frank–Wolfe run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MfeConfig {
    /// Virtual robots M; 0 picks `max(512, 2N)`.
    pub virtual_robots: usize,
    /// Frank–Wolfe steps K (iterates 0…K).
    pub iterations: usize,
    /// Knapsack candidate limit L (at least L by ratio, plus L/2 by value; [`dp`]).
    pub candidates: usize,
    /// The ratio candidates cover at least this many capacities of weight ([`dp`]).
    pub cover: f64,
    /// Capacity cells of the DP grid.
    pub cells: usize,
    /// Newton steps (at most) of the line search.
    pub line_search: usize,
}

impl Default for MfeConfig {
    /// M auto, K = 40, L = 48, cover 2, 500 cells, at most 24 line-search steps.
    fn default() -> Self {
        Self {
            virtual_robots: 0,
            iterations: 40,
            candidates: 48,
            cover: 2.0,
            cells: 500,
            line_search: 24,
        }
    }
}

impl MfeConfig {
    /// A cheaper run for teacher targets: M = 256 (K = 40), about 2.5× faster than the
    /// default at the small preset with nearly the same targets
    /// (docs/mean-field-equilibrium.md §7 measures both, and M = 128, K = 20).
    pub fn fast() -> Self {
        Self {
            virtual_robots: 256,
            ..Self::default()
        }
    }

    /// M for a swarm of `robots`.
    pub fn virtual_robots_for(&self, robots: u32) -> usize {
        if self.virtual_robots > 0 {
            self.virtual_robots
        } else {
            (2 * robots as usize).max(512)
        }
    }

    /// Checks the settings.
    ///
    /// # Errors
    /// [`MfeError::Config`] for a zero candidate limit, cell count or line-search length,
    /// more than 2²⁰ cells, or more than 2²⁴ virtual robots.
    pub fn check(&self) -> Result<(), MfeError> {
        if self.candidates == 0 || self.cells == 0 || self.line_search == 0 {
            return Err(MfeError::Config(
                "candidates, cells and line_search must be at least 1",
            ));
        }
        if !(self.cover.is_finite() && self.cover >= 0.0) {
            return Err(MfeError::Config("cover must be a finite number >= 0"));
        }
        if self.cells > 1 << 20 {
            return Err(MfeError::Config("at most 2^20 capacity cells"));
        }
        if self.virtual_robots > 1 << 24 {
            return Err(MfeError::Config("at most 2^24 virtual robots"));
        }
        Ok(())
    }
}

/// Why an equilibrium cannot be computed.
#[derive(Debug, thiserror::Error)]
pub enum MfeError {
    /// The core refused the scenario or a robot.
    #[error("core: {0}")]
    Core(#[from] formica_core::Error),
    /// A setting is out of range.
    #[error("mfe config: {0}")]
    Config(&'static str),
    /// The capacity is not a positive finite number.
    #[error("mfe: capacity {0} is not a positive finite number")]
    Capacity(f32),
    /// The scenario has no robots (the teacher needs their capacity).
    #[error("mfe: the scenario has no robots")]
    NoRobots,
    /// An iterate index beyond the run.
    #[error("mfe: iterate {0} does not exist")]
    Iterate(usize),
}

/// One Frank–Wolfe step's record.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FwStep {
    /// J of the mixture before the step (bid units).
    pub objective: f64,
    /// Duality gap of the mixture before the step: `J* − objective ≤ gap`.
    pub gap: f64,
    /// Weight γ given to the new iterate.
    pub gamma: f64,
}

/// The virtual swarm: its bids in per-task ascending order and robot-major.
#[derive(Debug, Clone)]
struct Swarm {
    m: usize,
    t: usize,
    /// N − 1 as the exponent of F.
    n1: i32,
    cap: f32,
    /// Task-major, ascending: `sorted_bid[j·M + r]` is the r-th smallest virtual bid on j.
    sorted_bid: Vec<f32>,
    /// Task-major: `order[j·M + r]` is the robot at sorted position r on task j.
    order: Vec<u32>,
    /// Robot-major: `rank[m·T + j]` is the sorted position of robot m on task j.
    rank: Vec<u32>,
    /// Robot-major bids `bids[m·T + j]`.
    bids: Vec<f32>,
}

/// The radical inverse of `i` in `base` (Halton coordinate).
fn radical_inverse(mut i: u64, base: u64) -> f64 {
    let (mut f, mut r) = (1.0f64, 0.0f64);
    let inv = 1.0 / base as f64;
    while i > 0 {
        f *= inv;
        r += f * (i % base) as f64;
        i /= base;
    }
    r
}

/// The M virtual robot positions: Halton points (bases 2, 3), indices 1…M, scaled to Ω.
pub fn virtual_positions(m: usize, width: f32, height: f32) -> Vec<(f32, f32)> {
    (1..=m as u64)
        .map(|i| {
            (
                (radical_inverse(i, 2) * f64::from(width)) as f32,
                (radical_inverse(i, 3) * f64::from(height)) as f32,
            )
        })
        .collect()
}

impl Swarm {
    fn new(scn: &Scenario<'_>, m: usize, cap: f32) -> Self {
        let world = scn.world();
        let t = scn.len();
        let pos = virtual_positions(m, world.width, world.height);
        let mut bids = vec![0.0f32; m * t];
        bids.par_chunks_mut(t).zip(&pos).for_each(|(row, &(x, y))| {
            for (b, task) in row.iter_mut().zip(scn.tasks()) {
                *b = bid(x, y, task, world.eps);
            }
        });
        // per task, the virtual robots by ascending bid (ties by index): packed u64 keys,
        // order-preserving bits of the positive bid, then the robot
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
        let n1 = i32::try_from(world.robots.saturating_sub(1)).unwrap_or(i32::MAX);
        Self {
            m,
            t,
            n1,
            cap,
            sorted_bid,
            order,
            rank,
            bids,
        }
    }

    #[inline]
    fn slot(&self, robot: usize, j: usize) -> usize {
        j * self.m + self.rank[robot * self.t + j] as usize
    }
}

/// Per-worker buffers of the best-response step.
#[derive(Debug, Clone)]
struct Worker {
    dp: Dp,
    picks: Vec<u32>,
    counts: Vec<u32>,
    values: Vec<f64>,
}

/// The value functions `v_j` of one mixture, for bids anywhere (not only virtual ones).
#[derive(Debug, Clone)]
pub struct ValueFn {
    cap: f32,
    /// `F_j(0)^(N−1)` per task (the "not taken" level).
    pub(crate) base: Vec<f64>,
    /// `off[j]..off[j + 1]` indexes `y`, `g` and `level` for task j.
    pub(crate) off: Vec<usize>,
    /// Per task, ascending: the bids with positive mass, `v` there, and `F^(N−1)` just above.
    pub(crate) y: Vec<f32>,
    pub(crate) g: Vec<f64>,
    pub(crate) level: Vec<f64>,
}

impl ValueFn {
    /// No task yet, for a robot of capacity `cap` (room for `tasks` tasks); a builder pushes
    /// each task's `base`, its atoms' `y`, `g` and `level`, then the end of its run to `off`.
    pub(crate) fn empty(cap: f32, tasks: usize) -> Self {
        Self {
            cap,
            base: Vec::with_capacity(tasks),
            off: vec![0],
            y: Vec::new(),
            g: Vec::new(),
            level: Vec::new(),
        }
    }

    /// `v_j(b)` in bid units: the expected gain over the best of N − 1 competitors drawn
    /// from the mixture.
    pub fn value(&self, j: usize, b: f32) -> f64 {
        let (Some(&lo), Some(&hi)) = (self.off.get(j), self.off.get(j + 1)) else {
            return 0.0;
        };
        if b.is_nan() || b <= 0.0 {
            return 0.0;
        }
        let ys = &self.y[lo..hi];
        let q = ys.partition_point(|&y| y < b);
        if q == 0 {
            f64::from(b) * self.base[j]
        } else {
            let i = lo + q - 1;
            self.g[i] + f64::from(b - self.y[i]) * self.level[i]
        }
    }

    /// The knapsack values of a robot with bids `bids` (0 where a bid exceeds the capacity).
    pub fn values_into(&self, bids: &[f32], out: &mut Vec<f32>) {
        out.clear();
        out.extend(bids.iter().enumerate().map(|(j, &b)| {
            if b <= self.cap {
                self.value(j, b) as f32
            } else {
                0.0
            }
        }));
    }
}

/// A computed equilibrium (module header).
#[derive(Debug, Clone)]
pub struct Equilibrium {
    swarm: Swarm,
    config: MfeConfig,
    to_normalised: f32,
    /// Flat task lists of every (iterate, virtual robot).
    picks: Vec<u32>,
    /// `offsets[k·M + m]..offsets[k·M + m + 1]` indexes `picks` for iterate k, robot m.
    offsets: Vec<usize>,
    /// `history[k]`: the mixture weights over iterates 0…k after step k.
    history: Vec<Vec<f64>>,
    steps: Vec<FwStep>,
    objective: f64,
    /// Final mixture probabilities in the task-major sorted layout.
    p: Vec<f64>,
}

impl Equilibrium {
    /// Runs Frank–Wolfe for the task list and world of `scn` and the common capacity `cap`
    /// (module header). Uses nothing about robot positions.
    ///
    /// # Errors
    /// [`MfeError::Config`] from [`MfeConfig::check`], [`MfeError::Capacity`] for a capacity
    /// that is not positive and finite.
    pub fn compute(scn: &Scenario<'_>, cap: f32, config: &MfeConfig) -> Result<Self, MfeError> {
        config.check()?;
        if !(cap.is_finite() && cap > 0.0) {
            return Err(MfeError::Capacity(cap));
        }
        let m = config.virtual_robots_for(scn.world().robots);
        let sw = Swarm::new(scn, m, cap);
        let t = sw.t;
        let robots = f64::from(scn.world().robots);
        let n_robots = i32::try_from(scn.world().robots).unwrap_or(i32::MAX);
        let inv_m = 1.0 / m as f64;

        // iterate 0: greedy
        let mut picks = Vec::new();
        let mut offsets = vec![0usize];
        {
            let mut order = vec![0u16; t];
            let mut out = Box::new(heapless::Vec::<u16, { crate::policy::HOST_MAX_TASKS }>::new());
            for r in 0..m {
                let row = &sw.bids[r * t..(r + 1) * t];
                greedy_fill(row, row, cap, &mut order, &mut out);
                let mut chosen: Vec<u32> = out.iter().map(|&j| u32::from(j)).collect();
                chosen.sort_unstable();
                picks.extend_from_slice(&chosen);
                offsets.push(picks.len());
            }
        }
        let mut p = vec![0.0f64; m * t];
        for r in 0..m {
            for &j in &picks[offsets[r]..offsets[r + 1]] {
                p[sw.slot(r, j as usize)] = 1.0;
            }
        }
        let mut history = vec![vec![1.0f64]];
        let mut steps = Vec::with_capacity(config.iterations);

        let threads = rayon::current_num_threads().max(1);
        let chunk = m.div_ceil(threads);
        let mut workers: Vec<Worker> = (0..m.div_ceil(chunk))
            .map(|_| Worker {
                dp: Dp::new(config.cells, config.candidates, config.cover),
                picks: Vec::new(),
                counts: Vec::new(),
                values: Vec::new(),
            })
            .collect();
        // v at every virtual bid: task-major by robot (`vals[j·M + robot]`), and robot-major
        let mut vals = vec![0.0f32; m * t];
        let mut vals_rm = vec![0.0f32; m * t];
        let mut per_task: Vec<(f64, f64)> = Vec::with_capacity(t);
        let mut s = vec![0u8; m * t];
        let mut ls = LineSearch::default();

        for _ in 0..config.iterations {
            // values of the current mixture at every virtual bid
            vals.par_chunks_mut(m)
                .zip(p.par_chunks(m))
                .zip(sw.sorted_bid.par_chunks(m))
                .zip(sw.order.par_chunks(m))
                .map(|(((vj, pj), yj), oj)| walk_values(yj, pj, oj, vj, inv_m, sw.n1, cap))
                .collect_into_vec(&mut per_task);
            transpose(&vals, &mut vals_rm, t, m);
            let current: f64 = per_task.iter().map(|x| x.0).sum();
            let objective: f64 = per_task.iter().map(|x| x.1).sum();

            // best responses of the virtual robots
            let swr = &sw;
            let valsr = &vals_rm;
            workers.par_iter_mut().enumerate().for_each(|(w, wk)| {
                wk.picks.clear();
                wk.counts.clear();
                wk.values.clear();
                let lo = w * chunk;
                let hi = ((w + 1) * chunk).min(m);
                for r in lo..hi {
                    let before = wk.picks.len();
                    let bids = &swr.bids[r * t..(r + 1) * t];
                    let row = &valsr[r * t..(r + 1) * t];
                    let val = wk.dp.solve(row, bids, cap, &mut wk.picks);
                    wk.counts.push((wk.picks.len() - before) as u32);
                    wk.values.push(val);
                }
            });
            let base = offsets.len() - 1;
            let mut br_value = 0.0f64;
            for wk in &workers {
                let mut at = 0usize;
                for (&c, &v) in wk.counts.iter().zip(&wk.values) {
                    picks.extend_from_slice(&wk.picks[at..at + c as usize]);
                    at += c as usize;
                    offsets.push(picks.len());
                    br_value += v;
                }
            }
            let gap = robots * inv_m * (br_value - current);
            for r in 0..m {
                let k = base + r;
                for &j in &picks[offsets[k]..offsets[k + 1]] {
                    s[sw.slot(r, j as usize)] = 1;
                }
            }

            // line search on the new iterate's weight
            ls.build(&sw, &p, &s, inv_m);
            let gamma = ls.newton(n_robots, config.line_search);
            for (pv, sv) in p.iter_mut().zip(s.iter_mut()) {
                *pv = (1.0 - gamma) * *pv + if *sv != 0 { gamma } else { 0.0 };
                *sv = 0;
            }
            let last = history.last().cloned().unwrap_or_default();
            let mut w: Vec<f64> = last.iter().map(|x| x * (1.0 - gamma)).collect();
            w.push(gamma);
            history.push(w);
            steps.push(FwStep {
                objective,
                gap,
                gamma,
            });
        }
        let objective = final_objective(&sw, &p, inv_m);
        Ok(Self {
            swarm: sw,
            config: *config,
            to_normalised: scn.to_normalised(),
            picks,
            offsets,
            history,
            steps,
            objective,
            p,
        })
    }

    /// The configuration the run used.
    pub fn config(&self) -> &MfeConfig {
        &self.config
    }

    /// Virtual robots M.
    pub fn virtual_robots(&self) -> usize {
        self.swarm.m
    }

    /// Number of iterates K + 1 (iterate 0 is greedy).
    pub fn iterates(&self) -> usize {
        self.history.len()
    }

    /// The final mixture weights over iterates 0…K (they sum to 1).
    pub fn weights(&self) -> &[f64] {
        self.history.last().map_or(&[], Vec::as_slice)
    }

    /// The per-step records.
    pub fn steps(&self) -> &[FwStep] {
        &self.steps
    }

    /// J of the final mixture on the virtual swarm (bid units).
    pub fn objective(&self) -> f64 {
        self.objective
    }

    /// The Frank–Wolfe certificate `min_k (J_k + gap_k)` ≥ J* (virtual swarm, up to the
    /// knapsack's rounding), and at least [`Self::objective`].
    pub fn bound(&self) -> f64 {
        self.steps
            .iter()
            .map(|s| s.objective + s.gap)
            .fold(f64::INFINITY, f64::min)
            .max(self.objective)
    }

    /// `(bound − J) / J`: the final mixture is within this fraction of the virtual optimum.
    pub fn relative_gap(&self) -> f64 {
        if self.objective > 0.0 {
            (self.bound() - self.objective) / self.objective
        } else {
            0.0
        }
    }

    /// Per task, the final mixture's accepted-bid distribution `F_j` on the core's 64-bin
    /// grid in normalised units b' = b·ℓ/R̄: bin k holds the mass of accepted bids in
    /// `[e_k, e_{k+1})` (bins 0 and 63 also below e_0 and above e_64), and **bin 0 also holds
    /// the "not taken" mass**; each sums to 1.
    pub fn densities(&self) -> Vec<Density> {
        let (m, inv_m) = (self.swarm.m, 1.0 / self.swarm.m as f64);
        self.p
            .chunks(m)
            .zip(self.swarm.sorted_bid.chunks(m))
            .map(|(pj, yj)| {
                let mut acc = [0.0f64; BINS];
                let mut taken = 0.0f64;
                for (&pr, &y) in pj.iter().zip(yj) {
                    if pr > 0.0 {
                        acc[bin_of(y * self.to_normalised)] += pr * inv_m;
                        taken += pr * inv_m;
                    }
                }
                acc[0] += (1.0 - taken).max(0.0);
                let sum: f64 = acc.iter().sum();
                let mut d = [0.0f32; BINS];
                for (o, a) in d.iter_mut().zip(acc) {
                    *o = (a / sum) as f32;
                }
                d
            })
            .collect()
    }

    /// The value functions that iterate `k ≥ 1` best-responds to: those of the mixture after
    /// step k − 1.
    ///
    /// # Errors
    /// [`MfeError::Iterate`] for k = 0 (greedy needs none) or k beyond the run.
    pub fn value_fn(&self, k: usize) -> Result<ValueFn, MfeError> {
        if k == 0 || k >= self.history.len() {
            return Err(MfeError::Iterate(k));
        }
        let w = &self.history[k - 1];
        let sw = &self.swarm;
        let (m, t) = (sw.m, sw.t);
        let mut p = vec![0.0f64; m * t];
        for (it, &wk) in w.iter().enumerate() {
            if wk == 0.0 {
                continue;
            }
            for r in 0..m {
                let c = it * m + r;
                for &j in &self.picks[self.offsets[c]..self.offsets[c + 1]] {
                    p[sw.slot(r, j as usize)] += wk;
                }
            }
        }
        Ok(value_fn_of(sw, &p))
    }

    /// The value functions of the final mixture.
    pub fn final_value_fn(&self) -> ValueFn {
        value_fn_of(&self.swarm, &self.p)
    }

    /// The decision of a robot with bids `bids` (its own, one per task) at iterate `k`:
    /// greedy for k = 0, else its marginal-value DP knapsack against `vf`
    /// (= [`Self::value_fn`]`(k)`). Task indices, ascending.
    pub fn respond(
        &self,
        bids: &[f32],
        capacity: f32,
        vf: Option<&ValueFn>,
        dp: &mut Dp,
        values: &mut Vec<f32>,
        out: &mut Vec<u32>,
    ) {
        out.clear();
        match vf {
            None => {
                let t = bids.len();
                let mut order = vec![0u16; t];
                let mut chosen =
                    Box::new(heapless::Vec::<u16, { crate::policy::HOST_MAX_TASKS }>::new());
                greedy_fill(bids, bids, capacity, &mut order, &mut chosen);
                out.extend(chosen.iter().map(|&j| u32::from(j)));
                out.sort_unstable();
            }
            Some(vf) => {
                vf.values_into(bids, values);
                dp.solve(values, bids, capacity, out);
            }
        }
    }

    /// A DP solver with this run's settings.
    pub fn solver(&self) -> Dp {
        Dp::new(self.config.cells, self.config.candidates, self.config.cover)
    }
}

/// One ascending pass over task j's virtual bids: writes `v_j` at every bid (0 above the
/// capacity) into `vj[robot]` and returns `(Σ_r p_r v_j(y_r), ∫ (1 − F^N))`.
fn walk_values(
    yj: &[f32],
    pj: &[f64],
    oj: &[u32],
    vj: &mut [f32],
    inv_m: f64,
    n1: i32,
    cap: f32,
) -> (f64, f64) {
    let total: f64 = pj.iter().sum::<f64>() * inv_m;
    let mut f = (1.0 - total).clamp(0.0, 1.0);
    let mut fp = f.powi(n1);
    let mut fnn = fp * f;
    let (mut g, mut prev, mut cur, mut obj) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
    for ((&y, &pr), &o) in yj.iter().zip(pj).zip(oj) {
        let y64 = f64::from(y);
        let dy = y64 - prev;
        g += dy * fp;
        obj += dy * (1.0 - fnn);
        prev = y64;
        if let Some(v) = vj.get_mut(o as usize) {
            *v = if y <= cap { g as f32 } else { 0.0 };
        }
        if pr > 0.0 {
            cur += pr * g;
            f = (f + pr * inv_m).min(1.0);
            fp = f.powi(n1);
            fnn = fp * f;
        }
    }
    (cur, obj)
}

fn final_objective(sw: &Swarm, p: &[f64], inv_m: f64) -> f64 {
    let mut scratch = vec![0.0f32; sw.m];
    p.chunks(sw.m)
        .zip(sw.sorted_bid.chunks(sw.m))
        .zip(sw.order.chunks(sw.m))
        .map(|((pj, yj), oj)| walk_values(yj, pj, oj, &mut scratch, inv_m, sw.n1, sw.cap).1)
        .sum()
}

fn value_fn_of(sw: &Swarm, p: &[f64]) -> ValueFn {
    let (m, inv_m) = (sw.m, 1.0 / sw.m as f64);
    let mut vf = ValueFn::empty(sw.cap, sw.t);
    for (pj, yj) in p.chunks(m).zip(sw.sorted_bid.chunks(m)) {
        let total: f64 = pj.iter().sum::<f64>() * inv_m;
        let mut f = (1.0 - total).clamp(0.0, 1.0);
        let mut fp = f.powi(sw.n1);
        vf.base.push(fp);
        let (mut g, mut prev) = (0.0f64, 0.0f64);
        for (&pr, &y) in pj.iter().zip(yj) {
            if pr > 0.0 {
                let y64 = f64::from(y);
                g += (y64 - prev) * fp;
                prev = y64;
                f = (f + pr * inv_m).min(1.0);
                fp = f.powi(sw.n1);
                vf.y.push(y);
                vf.g.push(g);
                vf.level.push(fp);
            }
        }
        vf.off.push(vf.y.len());
    }
    vf
}

/// `dst[c·rows + r] = src[r·cols + c]` for a `rows × cols` matrix `src`, by 64 × 64 tiles.
fn transpose(src: &[f32], dst: &mut [f32], rows: usize, cols: usize) {
    const TILE: usize = 64;
    for r0 in (0..rows).step_by(TILE) {
        for c0 in (0..cols).step_by(TILE) {
            for r in r0..(r0 + TILE).min(rows) {
                for c in c0..(c0 + TILE).min(cols) {
                    dst[c * rows + r] = src[r * cols + c];
                }
            }
        }
    }
}

/// The compact form of J along the segment from the mixture p to the new iterate s:
/// per active (robot, task) pair in descending bid order, the interval length below it and
/// the tail masses of p and s from it upward.
#[derive(Debug, Default)]
struct LineSearch {
    dv: Vec<f64>,
    a: Vec<f64>,
    c: Vec<f64>,
}

impl LineSearch {
    fn build(&mut self, sw: &Swarm, p: &[f64], s: &[u8], inv_m: f64) {
        self.dv.clear();
        self.a.clear();
        self.c.clear();
        let m = sw.m;
        for ((pj, sj), yj) in p.chunks(m).zip(s.chunks(m)).zip(sw.sorted_bid.chunks(m)) {
            let (mut ta, mut tc) = (0.0f64, 0.0f64);
            let start = self.dv.len();
            for r in (0..m).rev() {
                let (pr, sr) = (pj[r], sj[r]);
                if pr > 0.0 || sr != 0 {
                    ta += pr * inv_m;
                    if sr != 0 {
                        tc += inv_m;
                    }
                    self.dv.push(f64::from(yj[r]));
                    self.a.push(ta);
                    self.c.push(tc);
                }
            }
            // lengths: y_i − y_(next lower active), the lowest down to 0
            let seg = &mut self.dv[start..];
            for i in 0..seg.len() {
                let lower = seg.get(i + 1).copied().unwrap_or(0.0);
                seg[i] -= lower;
            }
        }
    }

    /// `(J'(γ), J''(γ))` along the segment.
    fn derivatives(&self, gamma: f64, robots: i32) -> (f64, f64) {
        let n = f64::from(robots);
        let (mut d1, mut d2) = (0.0f64, 0.0f64);
        for ((&dv, &a), &c) in self.dv.iter().zip(&self.a).zip(&self.c) {
            let slope = c - a;
            if slope == 0.0 {
                continue;
            }
            let q = (1.0 - ((1.0 - gamma) * a + gamma * c)).clamp(0.0, 1.0);
            let q_n2 = if robots >= 2 { q.powi(robots - 2) } else { 0.0 };
            let q_n1 = if robots >= 2 { q_n2 * q } else { 1.0 };
            d1 += dv * q_n1 * slope;
            d2 -= dv * (n - 1.0) * q_n2 * slope * slope;
        }
        (n * d1, n * d2)
    }

    /// The maximiser of the concave J(γ) on [0, 1]: the root of J' by Newton steps kept
    /// inside a shrinking bracket (bisection when a step leaves it), at most `steps` steps.
    fn newton(&self, robots: i32, steps: usize) -> f64 {
        let (d0, h0) = self.derivatives(0.0, robots);
        if d0.is_nan() || d0 <= 0.0 {
            return 0.0;
        }
        let (d1, _) = self.derivatives(1.0, robots);
        if d1 >= 0.0 {
            return 1.0;
        }
        let (mut lo, mut hi) = (0.0f64, 1.0f64);
        let mut g = if h0 < 0.0 {
            (-d0 / h0).clamp(0.0, 1.0)
        } else {
            0.5
        };
        if !(g > lo && g < hi) {
            g = 0.5;
        }
        for _ in 0..steps {
            let (d, h) = self.derivatives(g, robots);
            if d > 0.0 {
                lo = g;
            } else {
                hi = g;
            }
            let mut next = if h < 0.0 { g - d / h } else { f64::NAN };
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            let done = (next - g).abs() < 1e-10 || hi - lo < 1e-10;
            g = next;
            if done {
                break;
            }
        }
        g
    }
}

/// The robot's own iterate: a draw from the mixture weights with the robot's own randomness
/// (seed mixed with its position bits, [`formica_core::marginal::robot_seed`]).
pub fn draw_iterate(weights: &[f64], seed: u64, robot: &Robot) -> usize {
    let h = formica_core::marginal::robot_seed(seed, robot);
    let u = (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    let total: f64 = weights.iter().sum();
    let target = u * total;
    let mut acc = 0.0;
    for (k, &w) in weights.iter().enumerate() {
        acc += w;
        if target < acc {
            return k;
        }
    }
    weights.iter().rposition(|&w| w > 0.0).unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{generate, Domain, Preset, ScenarioParams};

    fn small_config() -> MfeConfig {
        MfeConfig {
            virtual_robots: 96,
            iterations: 8,
            ..MfeConfig::default()
        }
    }

    fn small(i: u64) -> crate::scenario::ScenarioData {
        generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 1, i)
    }

    /// `∫_0^b F(y)^(N−1) dy` by brute force from the mixture's atoms: F(y) = P(Y ≤ y) with
    /// mass p/M at every virtual bid (the robot's own atom at b does not count below b).
    fn brute_value(eq: &Equilibrium, j: usize, b: f32, steps: usize) -> f64 {
        let sw = &eq.swarm;
        let (m, n1) = (sw.m, sw.n1);
        let atoms: Vec<(f64, f64)> = (0..m)
            .map(|r| {
                (
                    f64::from(sw.sorted_bid[j * m + r]),
                    eq.p[j * m + r] / m as f64,
                )
            })
            .collect();
        let taken: f64 = atoms.iter().map(|a| a.1).sum();
        let f = |y: f64| (1.0 - taken) + atoms.iter().filter(|a| a.0 < y).map(|a| a.1).sum::<f64>();
        let h = f64::from(b) / steps as f64;
        (0..steps)
            .map(|i| h * f((i as f64 + 0.5) * h).min(1.0).powi(n1))
            .sum()
    }

    #[test]
    fn deterministic_and_well_formed() {
        let scn = small(0);
        let core = scn.core().unwrap();
        let a = Equilibrium::compute(&core, 0.5, &small_config()).unwrap();
        let b = Equilibrium::compute(&core, 0.5, &small_config()).unwrap();
        assert_eq!(a.weights(), b.weights());
        assert_eq!(a.densities(), b.densities());
        assert_eq!(a.objective().to_bits(), b.objective().to_bits());
        assert_eq!(a.iterates(), 9);
        assert_eq!(a.steps().len(), 8);
        let wsum: f64 = a.weights().iter().sum();
        assert!((wsum - 1.0).abs() < 1e-12, "{wsum}");
        assert!(a.weights().iter().all(|&w| (0.0..=1.0).contains(&w)));
        for d in a.densities() {
            let s: f32 = d.iter().sum();
            assert!((s - 1.0).abs() < 1e-5 && d.iter().all(|&m| m >= 0.0));
        }
    }

    #[test]
    fn objective_improves_and_gap_certifies() {
        let scn = small(1);
        let core = scn.core().unwrap();
        let eq = Equilibrium::compute(&core, 0.5, &small_config()).unwrap();
        let steps = eq.steps();
        // Frank–Wolfe with exact line search never loses: J of the final mixture ≥ J of
        // greedy (iterate 0) and every J_k ≤ the next one
        for w in steps.windows(2) {
            assert!(w[1].objective >= w[0].objective - 1e-9);
        }
        assert!(eq.objective() > steps[0].objective);
        // the certificate is above J, every gap is non-negative up to the grid rounding,
        // and J ≤ Σ capacities = N·C
        assert!(eq.bound() >= eq.objective());
        assert!(steps.iter().all(|s| s.gap > -1e-6));
        assert!(eq.objective() <= 16.0 * 0.5);
        // the communication-free bound T·C·(1 − (1 − 1/T)^N) = 7.128 holds for the virtual
        // swarm too (each virtual robot's accepted bids sum to at most C)
        assert!(eq.objective() <= 64.0 * 0.5 * (1.0 - (1.0f64 - 1.0 / 64.0).powi(16)));
    }

    #[test]
    fn value_fn_matches_brute_force() {
        let scn = small(2);
        let core = scn.core().unwrap();
        let eq = Equilibrium::compute(&core, 0.5, &small_config()).unwrap();
        let vf = eq.final_value_fn();
        for j in [0usize, 7, 33, 63] {
            for b in [0.01f32, 0.05, 0.2, 0.45, 2.0] {
                let got = vf.value(j, b);
                let want = brute_value(&eq, j, b, 20_000);
                assert!(
                    (got - want).abs() <= 2e-4 * f64::from(b),
                    "task {j}, b {b}: {got} vs {want}"
                );
                assert!(got >= 0.0 && got <= f64::from(b) + 1e-12);
            }
        }
        // out of range and junk bids
        assert_eq!(vf.value(64, 0.3), 0.0);
        assert_eq!(vf.value(0, f32::NAN), 0.0);
        assert_eq!(vf.value(0, -1.0), 0.0);
        // iterate 0 needs no value functions; iterates beyond the run do not exist
        assert!(matches!(eq.value_fn(0), Err(MfeError::Iterate(0))));
        assert!(matches!(eq.value_fn(9), Err(MfeError::Iterate(9))));
        // the value functions of the final mixture equal those rebuilt from the iterates
        let last = Equilibrium::compute(
            &core,
            0.5,
            &MfeConfig {
                iterations: 9,
                ..small_config()
            },
        )
        .unwrap()
        .value_fn(9)
        .unwrap();
        for j in 0..64 {
            assert!((last.value(j, 0.3) - vf.value(j, 0.3)).abs() < 1e-9);
        }
    }

    #[test]
    fn densities_hold_not_taken_mass_in_bin_zero() {
        let scn = small(3);
        let core = scn.core().unwrap();
        let eq = Equilibrium::compute(&core, 0.5, &small_config()).unwrap();
        let k = core.to_normalised();
        for (j, d) in eq.densities().iter().enumerate() {
            let m = eq.swarm.m;
            let taken: f64 = eq.p[j * m..(j + 1) * m].iter().sum::<f64>() / m as f64;
            let below_e1: f64 = (0..m)
                .filter(|&r| bin_of(eq.swarm.sorted_bid[j * m + r] * k) == 0)
                .map(|r| eq.p[j * m + r] / m as f64)
                .sum();
            assert!((f64::from(d[0]) - (1.0 - taken + below_e1)).abs() < 1e-5);
        }
    }

    #[test]
    fn bad_inputs_are_typed_errors() {
        let scn = small(0);
        let core = scn.core().unwrap();
        for cap in [0.0f32, -1.0, f32::NAN, f32::INFINITY] {
            assert!(matches!(
                Equilibrium::compute(&core, cap, &small_config()),
                Err(MfeError::Capacity(_))
            ));
        }
        for bad in [
            MfeConfig {
                candidates: 0,
                ..small_config()
            },
            MfeConfig {
                cells: 0,
                ..small_config()
            },
            MfeConfig {
                cover: f64::NAN,
                ..small_config()
            },
        ] {
            assert!(matches!(
                Equilibrium::compute(&core, 0.5, &bad),
                Err(MfeError::Config(_))
            ));
        }
        // zero iterations is greedy alone: weights [1], J = J of greedy
        let eq = Equilibrium::compute(
            &core,
            0.5,
            &MfeConfig {
                iterations: 0,
                ..small_config()
            },
        )
        .unwrap();
        assert_eq!(eq.weights(), &[1.0]);
        assert!(eq.objective() > 0.0);
    }

    #[test]
    fn draw_iterate_follows_the_weights() {
        let r = |i: u32| Robot {
            x: i as f32 * 0.37,
            y: (i % 17) as f32,
            capacity: 0.5,
        };
        assert!((0..50).all(|i| draw_iterate(&[0.0, 1.0, 0.0], 3, &r(i)) == 1));
        assert!((0..50).all(|i| draw_iterate(&[1.0], 3, &r(i)) == 0));
        // 4000 robots against weights (0.2, 0.5, 0.3): shares within 3 standard errors
        let mut count = [0usize; 3];
        for i in 0..4000 {
            count[draw_iterate(&[0.2, 0.5, 0.3], 11, &r(i))] += 1;
        }
        for (c, w) in count.iter().zip([0.2, 0.5, 0.3]) {
            let se = (w * (1.0 - w) / 4000.0f64).sqrt();
            assert!((*c as f64 / 4000.0 - w).abs() < 3.0 * se, "{count:?}");
        }
        // the robot's own position decides; another seed gives another draw sequence
        let a: Vec<usize> = (0..64)
            .map(|i| draw_iterate(&[0.5, 0.5], 1, &r(i)))
            .collect();
        let b: Vec<usize> = (0..64)
            .map(|i| draw_iterate(&[0.5, 0.5], 2, &r(i)))
            .collect();
        assert_ne!(a, b);
    }
}
