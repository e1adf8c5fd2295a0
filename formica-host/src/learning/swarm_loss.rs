//! The `best` preset's Phase 2 loss: the exact expected swarm objective (SPEC.md §6) under a
//! soft marginal-value policy computed from the predicted accepted-bid distributions F̂_j
//! (docs/training.md, "The `best` preset"; the robot-side rule is
//! `formica_core::marginal`, the teacher `crate::mfe`).
//!
//! # The loss
//! For one training scenario with N robots, per task j the density `p_j = softmax(z_j)` is
//! read as F̂_j, the distribution of the accepted normalised bid of ONE robot (bin 0 the atom
//! "does not take j"), exactly as `formica_core::marginal::marginal_value` reads it. Then, for
//! every robot i and task j (normalised bid `x_ij = b_ij·ℓ/R̄`, computed in f32 as the core
//! does):
//!
//! ```text
//! v_ij  = ∫_0^{x_ij} F̂_j(y)^(N−1) dy                          marginal value (b' units)
//! r_ij  = v_ij / x_ij ∈ [0, 1]                                  value per unit of capacity
//! π_ij  = σ(β (r_ij − λ_i))  if b_ij ≤ C_i, else 0               soft take probability
//! λ_i   : Σ_j b_ij π_ij = C_i  (bisection; λ_i = −∞, π = 1 if every eligible task fits)
//! E_j   = Σ_r b_(r)j π_(r)j Π_{r'<r} (1 − π_(r')j)              robots sorted by b_·j desc
//! L     = −Σ_j E_j / Σ_i C_i
//! ```
//!
//! E_j is the exact expectation of `max_i b_ij x_ij` (the task counts once, at its best
//! taker) when every robot takes j independently with probability π_ij; the greedy
//! marginal-value knapsack a robot deploys is the hard limit of the soft policy (it takes
//! tasks in decreasing r until the capacity is used). L is in units of the upper bound
//! Σ C_i, so −L is the fraction of it the soft swarm reaches.
//!
//! # The gradient (by hand, reverse mode)
//! - `∂E_j/∂π_s = P_s (b_s − S_s)` with `P_s = Π_{r<s}(1 − π_r)` and the suffix value
//!   `S_s = b_{s+1} π_{s+1} + (1 − π_{s+1}) S_{s+1}` (no division by `1 − π`).
//! - `∂π/∂r = β π (1 − π)` with λ held constant ([`LambdaGrad::Constant`]: the root search
//!   is not differentiated), or through the implicit function theorem on the capacity
//!   constraint ([`LambdaGrad::Implicit`], the `best` default): `∂λ_i/∂r_ij = b_ij π'_ij /
//!   Σ_k b_ik π'_ik`, so `∂L/∂r_ij = π'_ij (g_ij − b_ij Σ_k g_ik π'_ik / Σ_k b_ik π'_ik)`,
//!   `g = ∂L/∂π`. With λ constant `∂L/∂r ≤ 0` for every pair (taking more never lowers E), so
//!   that gradient only ever raises every v towards b, i.e. towards greedy; the implicit one
//!   keeps the capacity spent and moves it between tasks (docs/training.md measures both).
//! - `∂r/∂v = 1/x`.
//! - `∂v/∂p`: F̂ is piecewise linear in y (segment 0 = (0, e_1] at level p_0, segment k ≥ 1 =
//!   [e_k, e_{k+1}] rising by p_k, F̂ = 1 above e_64). In segment k with start level a, slope
//!   s = p_k/w_k and length L, `∫_0^L (a + s t)^n dt = ((a+u)^{n+1} − a^{n+1})/((n+1) s)`,
//!   u = sL, whose derivatives are `∂/∂a = ((a+u)^n − a^n)/s` (every mass below the segment)
//!   and `∂/∂s = ∫_0^L n (a+st)^{n−1} t dt` (the segment's own mass, divided by w_k); all in
//!   f64 with `log1p`/`expm1`, and a series for `n u/a < 10⁻³` where the closed form of
//!   `∂/∂s` cancels. Per task the robots' weights are aggregated with prefix sums over the
//!   segments: O(B + N) per task instead of O(N·B).
//! - the softmax Jacobian `∂L/∂z = p ⊙ (∂L/∂p − ⟨p, ∂L/∂p⟩)`.
//!
//! The density is used as it comes from the softmax (its sum is 1 up to rounding), where the
//! core normalises by the sum: the same function on the simplex, so the same gradient after
//! the softmax Jacobian. Checked against central differences for every parameter tensor by
//! the tests of [`crate::gradcheck`] (docs/training.md gives the errors).
//!
//! Cost per scenario: T tables of 64 segments (≈ 5 transcendental functions each), N·T
//! partial segments, N root searches for λ (a few Newton steps over T tasks); f64 throughout.

use crate::loss::{Phase2Context, Phase2Loss, Phase2Step};
use formica_core::grid::{BINS, EDGES};
use rand::RngCore;
use serde::{Deserialize, Serialize};

/// How the capacity multiplier λ_i enters the gradient.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum LambdaGrad {
    /// λ_i held constant (the bisection is not differentiated).
    Constant,
    /// λ_i differentiated through the capacity constraint (implicit function theorem).
    Implicit,
}

/// Settings of the swarm loss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SwarmConfig {
    /// Steepness β of the soft policy in units of r = v/b' (r ∈ [0, 1]).
    pub beta: f32,
    /// How λ enters the gradient.
    pub lambda_grad: LambdaGrad,
}

impl SwarmConfig {
    /// The `best` preset's values (docs/training.md: the constant-λ gradient only ever raises
    /// every v, which turns the rule into greedy; the implicit one trains).
    pub const BEST: Self = Self {
        beta: 100.0,
        lambda_grad: LambdaGrad::Implicit,
    };

    /// Checks β: finite and positive.
    pub fn is_valid(&self) -> bool {
        self.beta.is_finite() && self.beta > 0.0
    }
}

/// The robots' side of one scenario, f64.
#[derive(Debug, Clone, Default)]
pub struct SwarmInput {
    /// Robots N (also the exponent N − 1).
    pub robots: usize,
    /// Tasks T.
    pub tasks: usize,
    /// Bids in bid units, `N × T`.
    pub bids: Vec<f64>,
    /// Normalised bids `b·ℓ/R̄` (the core's f32 product), `N × T`.
    pub normalised: Vec<f64>,
    /// Capacities C_i.
    pub capacity: Vec<f64>,
    /// Per task, the robots by bid descending (ties by lower index), `T × N`.
    order: Vec<u32>,
}

impl SwarmInput {
    /// From a training step's context: every real robot of the scenario.
    pub fn from_context(ctx: &Phase2Context<'_>) -> Self {
        let caps: Vec<f32> = ctx.scenario.robots.iter().map(|r| r.capacity).collect();
        Self::new(ctx.bids, &caps, ctx.core.to_normalised())
    }

    /// From f32 bids (`N × T`), capacities and the scale ℓ/R̄.
    pub fn new(bids: &[f32], capacity: &[f32], to_normalised: f32) -> Self {
        let n = capacity.len();
        let t = bids.len().checked_div(n).unwrap_or(0);
        let mut order = Vec::with_capacity(n * t);
        for j in 0..t {
            let start = order.len();
            order.extend(0..n as u32);
            order[start..].sort_by(|&a, &b| {
                let (ba, bb) = (bids[a as usize * t + j], bids[b as usize * t + j]);
                bb.total_cmp(&ba).then(a.cmp(&b))
            });
        }
        Self {
            robots: n,
            tasks: t,
            bids: bids[..n * t].iter().map(|&b| f64::from(b)).collect(),
            normalised: bids[..n * t]
                .iter()
                .map(|&b| f64::from(b * to_normalised))
                .collect(),
            capacity: capacity.iter().map(|&c| f64::from(c)).collect(),
            order,
        }
    }
}

/// Where λ comes from.
#[derive(Debug, Clone, Copy)]
pub enum Lambdas<'a> {
    /// Solved by bisection for the current values (training).
    Solve,
    /// Given per robot (a gradient check with λ held at its value for other parameters).
    Given(&'a [f64]),
}

/// The loss value and what it says about the soft policy.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SwarmValue {
    /// L = −Σ_j E_j / Σ_i C_i.
    pub loss: f64,
    /// λ_i per robot (−∞ where every eligible task fits).
    pub lambdas: Vec<f64>,
    /// Mean over robots of Σ_j b_ij π_ij / C_i.
    pub usage: f64,
}

/// One segment integral `∫_0^len (a + s t)^n dt` and its derivatives with respect to a and s.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Seg {
    v: f64,
    da: f64,
    ds: f64,
}

fn segment(a: f64, s: f64, len: f64, n: i32) -> Seg {
    if len.is_nan() || len <= 0.0 {
        return Seg::default();
    }
    let nf = f64::from(n);
    let u = s * len;
    let an = a.powi(n);
    let an1 = if n >= 1 { a.powi(n - 1) } else { 0.0 };
    if u.is_nan() || u <= 1e-12 * a || s.is_nan() || s <= 0.0 {
        // linear limit (F constant over the segment), first order in u
        return Seg {
            v: len * an + nf * an1 * s * len * len * 0.5,
            da: nf * an1 * len,
            ds: nf * an1 * len * len * 0.5,
        };
    }
    let b = a + u;
    let (q1, q0) = if a > 0.0 {
        let l = (u / a).ln_1p();
        (-(-(nf + 1.0) * l).exp_m1(), -(-nf * l).exp_m1())
    } else {
        (1.0, if n >= 1 { 1.0 } else { 0.0 })
    };
    let bn = b.powi(n);
    let v = bn * b * q1 / ((nf + 1.0) * s);
    let da = bn * q0 / s;
    let rho = if a > 0.0 { u / a } else { f64::INFINITY };
    let ds = if nf * rho < 1e-3 {
        let m = nf - 1.0;
        nf * an1 * len * len * (0.5 + m * rho / 3.0 + m * (m - 1.0) * rho * rho / 8.0)
    } else {
        (len * bn - v) / s
    };
    Seg { v, da, ds }
}

/// Per-task tables of the marginal value over the 65 segments (module header).
#[derive(Debug, Clone)]
struct Table {
    /// F̂ at the start of segment k (k = 0: p_0; k = 64: 1).
    a: [f64; BINS + 1],
    /// Slope of segment k ≥ 1.
    s: [f64; BINS],
    /// v at the start of segment k (k = 0…64).
    vstart: [f64; BINS + 1],
    /// ∂(full segment k)/∂(mass m) for m = k: `jfull[0] = ∂/∂p_0` of segment 0.
    jfull: [f64; BINS],
    /// `cpre[k] = Σ_{k' < k}` of ∂(full segment k')/∂a.
    cpre: [f64; BINS + 2],
}

impl Default for Table {
    fn default() -> Self {
        Self {
            a: [0.0; BINS + 1],
            s: [0.0; BINS],
            vstart: [0.0; BINS + 1],
            jfull: [0.0; BINS],
            cpre: [0.0; BINS + 2],
        }
    }
}

#[inline]
fn edge(k: usize) -> f64 {
    f64::from(EDGES[k])
}

impl Table {
    fn build(&mut self, p: &[f64], n: i32) {
        let nf = f64::from(n);
        let e1 = edge(1);
        let p0 = p[0];
        self.a[0] = p0;
        self.vstart[0] = 0.0;
        self.vstart[1] = e1 * p0.powi(n);
        let i0 = if n >= 1 {
            nf * p0.powi(n - 1) * e1
        } else {
            0.0
        };
        self.jfull[0] = i0;
        self.cpre[0] = 0.0;
        self.cpre[1] = i0;
        let mut f = p0;
        for (k, &pk) in p.iter().enumerate().take(BINS).skip(1) {
            let w = edge(k + 1) - edge(k);
            let s = pk / w;
            let seg = segment(f, s, w, n);
            self.a[k] = f;
            self.s[k] = s;
            self.jfull[k] = seg.ds / w;
            self.vstart[k + 1] = self.vstart[k] + seg.v;
            self.cpre[k + 1] = self.cpre[k] + seg.da;
            f += pk;
        }
        self.a[BINS] = 1.0;
        self.cpre[BINS + 1] = self.cpre[BINS]; // the top segment has F̂ = 1: no gradient
    }
}

/// The segment of normalised bid x: 0 for x ≤ e_1, k for e_k < x ≤ e_{k+1}, 64 above e_64
/// (the core's `marginal_value` loop).
#[inline]
fn segment_of(x: f64) -> usize {
    // number of edges e_1 … e_64 strictly below x
    EDGES[1..=BINS].partition_point(|&e| f64::from(e) < x)
}

/// v at x with the partial-segment derivatives: `(v, ∂v/∂a_K, ∂v/∂p_K, K)`.
#[inline]
fn value_at(t: &Table, x: f64, n: i32) -> (f64, f64, f64, usize) {
    let k = segment_of(x);
    let nf = f64::from(n);
    if k == 0 {
        let a = t.a[0];
        let d = if n >= 1 { nf * a.powi(n - 1) * x } else { 0.0 };
        return (x * a.powi(n), d, d, 0);
    }
    if k == BINS {
        return (t.vstart[BINS] + (x - edge(BINS)), 0.0, 0.0, BINS);
    }
    let w = edge(k + 1) - edge(k);
    let seg = segment(t.a[k], t.s[k], x - edge(k), n);
    (t.vstart[k] + seg.v, seg.da, seg.ds / w, k)
}

/// Marginal value `∫_0^x F(y)^(robots−1) dy` of one density `p` (sums to 1) at normalised
/// bid `x`, f64, the host twin of `formica_core::marginal::marginal_value`.
pub fn marginal_value_f64(p: &[f64], x: f64, robots: u32) -> f64 {
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    if robots <= 1 {
        return x;
    }
    let n = (robots - 1).min(i32::MAX as u32) as i32;
    let mut t = Table::default();
    t.build(p, n);
    value_at(&t, x, n).0.min(x)
}

#[inline]
fn sigmoid(z: f64) -> f64 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// Reused buffers of [`swarm_loss`].
#[derive(Debug, Clone, Default)]
pub struct SwarmScratch {
    tables: Vec<Table>,
    probs: Vec<f64>,
    v: Vec<f64>,
    /// ∂v/∂a_K, ∂v/∂p_K and K per (robot, task).
    da: Vec<f64>,
    dk: Vec<f64>,
    seg: Vec<u8>,
    r: Vec<f64>,
    pi: Vec<f64>,
    gpi: Vec<f64>,
    gv: Vec<f64>,
    prefix: Vec<f64>,
    /// Sampled loss: noise draws and choices per (sample, robot, task).
    eps: Vec<f64>,
    taken: Vec<bool>,
}

/// λ of one robot for ratios `r` and bids `b` (eligible tasks only, `ok`), and capacity c:
/// Σ b σ(β(r − λ)) = c by Newton's method safeguarded by bisection (the bracket always holds
/// the root; ends at f64 rounding, which the implicit-gradient check needs); −∞ if every
/// eligible task fits.
fn solve_lambda(r: &[f64], b: &[f64], ok: &[bool], c: f64, beta: f64) -> f64 {
    let total: f64 = b.iter().zip(ok).filter(|x| *x.1).map(|x| *x.0).sum();
    if total <= c {
        return f64::NEG_INFINITY;
    }
    // (Σ b π − c, ∂/∂λ)
    let eval = |lambda: f64| -> (f64, f64) {
        let (mut u, mut d) = (0.0, 0.0);
        for ((&r, &b), _) in r.iter().zip(b).zip(ok).filter(|x| *x.1) {
            let p = sigmoid(beta * (r - lambda));
            u += b * p;
            d -= b * beta * p * (1.0 - p);
        }
        (u - c, d)
    };
    let (mut lo, mut hi) = (-1.0f64, 2.0f64);
    let mut grow = 1.0;
    while eval(lo).0 < 0.0 && lo > -1e6 {
        grow *= 2.0;
        lo -= grow;
    }
    grow = 1.0;
    while eval(hi).0 > 0.0 && hi < 1e6 {
        grow *= 2.0;
        hi += grow;
    }
    let mut x = 0.5 * (lo + hi);
    for _ in 0..200 {
        let (f, d) = eval(x);
        if f == 0.0 {
            break;
        }
        if f > 0.0 {
            lo = x;
        } else {
            hi = x;
        }
        let newton = x - f / d;
        let next = if d < 0.0 && newton > lo && newton < hi {
            newton
        } else {
            0.5 * (lo + hi)
        };
        if next == x || hi - lo <= 4.0 * f64::EPSILON * x.abs().max(1.0) {
            x = next;
            break;
        }
        x = next;
    }
    x
}

/// The swarm loss (module header) for `logits` (`T × B`); writes `∂L/∂logits` into
/// `dlogits` when given.
pub fn swarm_loss(
    cfg: &SwarmConfig,
    input: &SwarmInput,
    logits: &[f64],
    lambdas: Lambdas<'_>,
    scratch: &mut SwarmScratch,
    dlogits: Option<&mut [f64]>,
) -> SwarmValue {
    let (nr, t) = (input.robots, input.tasks);
    let beta = f64::from(cfg.beta);
    let sc = scratch;
    values(input, logits, sc);
    // soft policy
    let mut lam = Vec::with_capacity(nr);
    let mut ok = vec![false; t];
    let mut usage = 0.0;
    for i in 0..nr {
        let row = i * t..(i + 1) * t;
        let c = input.capacity[i];
        for (o, &b) in ok.iter_mut().zip(&input.bids[row.clone()]) {
            *o = b > 0.0 && b <= c;
        }
        let l = match lambdas {
            Lambdas::Solve => {
                solve_lambda(&sc.r[row.clone()], &input.bids[row.clone()], &ok, c, beta)
            }
            Lambdas::Given(g) => g.get(i).copied().unwrap_or(f64::NEG_INFINITY),
        };
        let mut used = 0.0;
        for (((pi, &r), &b), &eligible) in sc.pi[row.clone()]
            .iter_mut()
            .zip(&sc.r[row.clone()])
            .zip(&input.bids[row])
            .zip(&ok)
        {
            *pi = if eligible {
                sigmoid(beta * (r - l))
            } else {
                0.0
            };
            used += b * *pi;
        }
        usage += if c > 0.0 { used / c } else { 0.0 };
        lam.push(l);
    }
    // expected objective, task by task, and ∂E/∂π
    let cap_total: f64 = input.capacity.iter().sum::<f64>().max(f64::MIN_POSITIVE);
    let total = expected_objective(input, &sc.pi, &mut sc.prefix, &mut sc.gpi);
    sc.gpi.iter_mut().for_each(|g| *g /= -cap_total);
    let value = SwarmValue {
        loss: -total / cap_total,
        lambdas: lam,
        usage: usage / nr.max(1) as f64,
    };
    let Some(dl) = dlogits else {
        return value;
    };
    // ∂L/∂r, then ∂L/∂v = ∂L/∂r / x
    for i in 0..nr {
        let row = i * t..(i + 1) * t;
        let (mut gp, mut bp) = (0.0, 0.0);
        if cfg.lambda_grad == LambdaGrad::Implicit && value.lambdas[i].is_finite() {
            for j in row.clone() {
                let d = beta * sc.pi[j] * (1.0 - sc.pi[j]);
                gp += sc.gpi[j] * d;
                bp += input.bids[j] * d;
            }
        }
        let shift = if bp > 0.0 { gp / bp } else { 0.0 };
        for j in row {
            let d = beta * sc.pi[j] * (1.0 - sc.pi[j]);
            let gr = d * (sc.gpi[j] - input.bids[j] * shift);
            let x = input.normalised[j];
            sc.gv[j] = if x > 0.0 { gr / x } else { 0.0 };
        }
    }
    backward_values(input, sc, dl);
    value
}

/// `E = Σ_j E_j` for take probabilities `pi` (`N × T`), and `∂E/∂π` into `grad` (module
/// header); `prefix` is scratch.
fn expected_objective(
    input: &SwarmInput,
    pi: &[f64],
    prefix: &mut Vec<f64>,
    grad: &mut [f64],
) -> f64 {
    let (nr, t) = (input.robots, input.tasks);
    let mut total = 0.0;
    prefix.resize(nr, 0.0);
    for j in 0..t {
        let ord = &input.order[j * nr..(j + 1) * nr];
        let mut p_none = 1.0;
        for (slot, &i) in prefix.iter_mut().zip(ord) {
            let idx = i as usize * t + j;
            *slot = p_none;
            total += input.bids[idx] * pi[idx] * p_none;
            p_none *= 1.0 - pi[idx];
        }
        let mut s = 0.0;
        for (&pp, &i) in prefix.iter().zip(ord).rev() {
            let idx = i as usize * t + j;
            let b = input.bids[idx];
            grad[idx] = pp * (b - s);
            s = b * pi[idx] + (1.0 - pi[idx]) * s;
        }
    }
    total
}

/// Softmax, the per-task tables and, per (robot, task), v, its partial-segment derivatives
/// and r = v/x into the scratch (every per-pair buffer sized N·T and zeroed).
fn values(input: &SwarmInput, logits: &[f64], sc: &mut SwarmScratch) {
    let (nr, t) = (input.robots, input.tasks);
    let n = (nr.max(1) - 1).min(i32::MAX as usize) as i32;
    sc.probs.resize(t * BINS, 0.0);
    crate::nn::softmax_rows(&logits[..t * BINS], BINS, &mut sc.probs);
    sc.tables.resize(t, Table::default());
    for (tab, p) in sc.tables.iter_mut().zip(sc.probs.chunks_exact(BINS)) {
        tab.build(p, n);
    }
    let m = nr * t;
    for buf in [
        &mut sc.v,
        &mut sc.da,
        &mut sc.dk,
        &mut sc.r,
        &mut sc.pi,
        &mut sc.gpi,
        &mut sc.gv,
    ] {
        buf.clear();
        buf.resize(m, 0.0);
    }
    sc.seg.clear();
    sc.seg.resize(m, 0);
    // values and ratios
    for i in 0..nr {
        for j in 0..t {
            let x = input.normalised[i * t + j];
            let idx = i * t + j;
            if x.is_nan() || x <= 0.0 {
                continue;
            }
            let (v, da, dk, k) = if n == 0 {
                (x, 0.0, 0.0, BINS)
            } else {
                value_at(&sc.tables[j], x, n)
            };
            let v = v.min(x);
            sc.v[idx] = v;
            sc.da[idx] = da;
            sc.dk[idx] = dk;
            sc.seg[idx] = k as u8;
            sc.r[idx] = v / x;
        }
    }
}

/// From `sc.gv = ∂L/∂v` (`N × T`) through the tables and the softmax into `dl = ∂L/∂logits`.
fn backward_values(input: &SwarmInput, sc: &mut SwarmScratch, dl: &mut [f64]) {
    let (nr, t) = (input.robots, input.tasks);
    // ∂L/∂p per task through the tables, then the softmax Jacobian
    let mut gk = [0.0f64; BINS + 1]; // Σ g over robots in segment K
    let mut hk = [0.0f64; BINS + 1]; // Σ g (cpre[K] + ∂v/∂a_K)
    let mut jk = [0.0f64; BINS + 1]; // Σ g ∂v/∂p_K
    let mut dp = [0.0f64; BINS];
    for (j, dz) in dl.chunks_exact_mut(BINS).enumerate().take(t) {
        let tab = &sc.tables[j];
        gk.fill(0.0);
        hk.fill(0.0);
        jk.fill(0.0);
        for i in 0..nr {
            let idx = i * t + j;
            let g = sc.gv[idx];
            if g == 0.0 {
                continue;
            }
            let k = usize::from(sc.seg[idx]);
            gk[k] += g;
            hk[k] += g * (tab.cpre[k] + sc.da[idx]);
            jk[k] += g * sc.dk[idx];
        }
        // p_0 is "below" every segment (segment 0 included); p_m (m ≥ 1) ramps in segment m
        // and is below every segment K > m.
        let (mut b_above, mut a_above) = (0.0, 0.0);
        for mm in (1..BINS).rev() {
            b_above += gk[mm + 1];
            a_above += hk[mm + 1];
            dp[mm] = b_above * (tab.jfull[mm] - tab.cpre[mm + 1]) + a_above + jk[mm];
        }
        dp[0] = hk.iter().sum::<f64>();
        let p = &sc.probs[j * BINS..(j + 1) * BINS];
        let dot: f64 = p.iter().zip(&dp).map(|(a, b)| a * b).sum();
        for ((o, &pv), &g) in dz.iter_mut().zip(p).zip(&dp) {
            *o = pv * (g - dot);
        }
    }
}

/// Settings of the sampled loss ([`sampled_loss`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SampledConfig {
    /// β of the deployed rule `r̃ = v/b' + ε/β` (ε standard logistic).
    pub beta: f32,
    /// Noise samples per step.
    pub samples: u32,
}

impl SampledConfig {
    /// Checks β > 0 and at least two samples (the baseline leaves one out).
    pub fn is_valid(&self) -> bool {
        self.beta.is_finite() && self.beta > 0.0 && self.samples >= 2
    }
}

/// A standard logistic draw from a uniform of 53 bits.
fn logistic(rng: &mut dyn RngCore) -> f64 {
    let u = ((rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64;
    (u / (1.0 - u)).ln()
}

/// The objective of the DEPLOYED randomised marginal-value rule
/// (`crate::formica::RandomisedMarginal`) and an unbiased estimate of its gradient, from
/// `samples` draws of every robot's own noise.
///
/// Per sample every robot fills its knapsack greedily (the core's order: key
/// `min(1, r + ε/β)` descending, then value `b·key`, then index; only tasks with key > 0 and
/// b ≤ C), and the sample's objective `O = Σ_j max_i b_ij x_ij / Σ C` is recorded. The
/// returned loss is `−mean O`. The gradient is the score-function (perturbed optimiser)
/// identity for `r̃ = r + ε/β`: `∂E[O]/∂r_ij = β E[O · tanh(ε_ij/2)]` (`tanh(ε/2) = −(ln p)'`
/// of the logistic density), with O replaced by its part that depends on robot i,
/// `U_i = Σ_j x_ij Δ_ij` with `Δ_ij = ∂E_j/∂π_ij` at the sampled take frequencies of the
/// others (robots are independent, so `E[O | x_i] = U_i + const`), and a leave-one-out
/// baseline: unbiased up to the estimate of the others' frequencies, and with the variance of
/// robot i's own choices only. Then `∂r/∂v = 1/x` and the tables' backward as in
/// [`swarm_loss`]. Not a deterministic function of the logits, so it has no finite-difference
/// check; `tests` checks the estimator against an exact expectation instead.
pub fn sampled_loss(
    cfg: &SampledConfig,
    input: &SwarmInput,
    logits: &[f64],
    rng: &mut dyn RngCore,
    scratch: &mut SwarmScratch,
    dlogits: Option<&mut [f64]>,
) -> f64 {
    let (nr, t) = (input.robots, input.tasks);
    let m = nr * t;
    let beta = f64::from(cfg.beta);
    let ns = cfg.samples.max(2) as usize;
    let sc = scratch;
    values(input, logits, sc);
    let cap_total: f64 = input.capacity.iter().sum::<f64>().max(f64::MIN_POSITIVE);
    sc.eps.clear();
    sc.eps.resize(ns * m, 0.0);
    sc.taken.clear();
    sc.taken.resize(ns * m, false);
    let mut cand: Vec<(f64, f64, usize)> = Vec::with_capacity(t);
    let mut best = vec![0.0f64; t];
    let mut total = 0.0;
    for smp in 0..ns {
        let (eps, taken) = (
            &mut sc.eps[smp * m..(smp + 1) * m],
            &mut sc.taken[smp * m..(smp + 1) * m],
        );
        best.fill(0.0);
        for i in 0..nr {
            let c = input.capacity[i];
            cand.clear();
            for j in 0..t {
                let idx = i * t + j;
                let b = input.bids[idx];
                if !(b > 0.0 && b <= c) {
                    continue;
                }
                let e = logistic(rng);
                eps[idx] = e;
                let key = (sc.r[idx] + e / beta).min(1.0);
                if key > 0.0 {
                    cand.push((key, b * key, j));
                }
            }
            cand.sort_by(|a, b| {
                b.0.total_cmp(&a.0)
                    .then(b.1.total_cmp(&a.1))
                    .then(a.2.cmp(&b.2))
            });
            let mut used = 0.0;
            for &(_, _, j) in &cand {
                let b = input.bids[i * t + j];
                if used + b <= c {
                    used += b;
                    taken[i * t + j] = true;
                    best[j] = best[j].max(b);
                }
            }
        }
        total += best.iter().sum::<f64>();
    }
    let loss = -total / (ns as f64 * cap_total);
    let Some(dl) = dlogits else {
        return loss;
    };
    // take frequencies q and the marginal gains Δ = ∂E/∂π at q
    for (k, q) in sc.pi.iter_mut().enumerate() {
        *q = (0..ns).filter(|&smp| sc.taken[smp * m + k]).count() as f64 / ns as f64;
    }
    expected_objective(input, &sc.pi, &mut sc.prefix, &mut sc.gpi);
    // U_i per sample, leave-one-out baselines, score-function estimate
    let mut u = vec![0.0f64; ns];
    sc.gv.iter_mut().for_each(|g| *g = 0.0);
    let scale = -beta / (cap_total * (ns as f64));
    for i in 0..nr {
        let row = i * t..(i + 1) * t;
        for (smp, us) in u.iter_mut().enumerate() {
            *us = row
                .clone()
                .filter(|&k| sc.taken[smp * m + k])
                .map(|k| sc.gpi[k])
                .sum();
        }
        let sum: f64 = u.iter().sum();
        for (smp, &us) in u.iter().enumerate() {
            let w = us - (sum - us) / (ns as f64 - 1.0);
            if w == 0.0 {
                continue;
            }
            for k in row.clone() {
                let e = sc.eps[smp * m + k];
                if e != 0.0 {
                    sc.gv[k] += scale * w * (0.5 * e).tanh();
                }
            }
        }
        for k in row {
            let x = input.normalised[k];
            sc.gv[k] = if x > 0.0 { sc.gv[k] / x } else { 0.0 };
        }
    }
    backward_values(input, sc, dl);
    loss
}

/// The sampled loss as a [`Phase2Loss`]: every real robot, `samples` draws per step from the
/// trainer's robot stream; `value` uses a fixed stream (deterministic reports).
#[derive(Debug, Clone)]
pub struct Sampled {
    /// Settings.
    pub cfg: SampledConfig,
    scratch: SwarmScratch,
    logits: Vec<f64>,
    grad: Vec<f64>,
}

impl Sampled {
    /// A sampled loss with these settings.
    pub fn new(cfg: SampledConfig) -> Self {
        Self {
            cfg,
            scratch: SwarmScratch::default(),
            logits: Vec::new(),
            grad: Vec::new(),
        }
    }
}

impl Phase2Loss for Sampled {
    fn name(&self) -> &'static str {
        "sampled"
    }

    fn step(
        &mut self,
        ctx: &Phase2Context<'_>,
        logits: &[f32],
        dlogits: &mut [f32],
        rng: &mut dyn RngCore,
    ) -> Phase2Step {
        let input = SwarmInput::from_context(ctx);
        self.logits.clear();
        self.logits.extend(logits.iter().map(|&z| f64::from(z)));
        self.grad.resize(self.logits.len(), 0.0);
        let loss = sampled_loss(
            &self.cfg,
            &input,
            &self.logits,
            rng,
            &mut self.scratch,
            Some(&mut self.grad),
        );
        for (o, &g) in dlogits.iter_mut().zip(&self.grad) {
            *o = g as f32;
        }
        Phase2Step {
            loss,
            lambda: 0.0,
            usage: 0.0,
        }
    }

    /// The sampled objective with 4 × `samples` draws of a fixed stream.
    fn value(&mut self, ctx: &Phase2Context<'_>, logits: &[f32]) -> f64 {
        use rand::SeedableRng;
        let input = SwarmInput::from_context(ctx);
        self.logits.clear();
        self.logits.extend(logits.iter().map(|&z| f64::from(z)));
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0x5eed);
        let cfg = SampledConfig {
            samples: self.cfg.samples.saturating_mul(4),
            ..self.cfg
        };
        sampled_loss(
            &cfg,
            &input,
            &self.logits,
            &mut rng,
            &mut self.scratch,
            None,
        )
    }
}

/// The swarm loss as a [`Phase2Loss`]: every real robot of the training scenario each step.
#[derive(Debug, Clone)]
pub struct Swarm {
    /// Settings.
    pub cfg: SwarmConfig,
    scratch: SwarmScratch,
    logits: Vec<f64>,
    grad: Vec<f64>,
}

impl Swarm {
    /// A swarm loss with these settings.
    pub fn new(cfg: SwarmConfig) -> Self {
        Self {
            cfg,
            scratch: SwarmScratch::default(),
            logits: Vec::new(),
            grad: Vec::new(),
        }
    }

    fn run(&mut self, ctx: &Phase2Context<'_>, logits: &[f32], grad: bool) -> SwarmValue {
        let input = SwarmInput::from_context(ctx);
        self.logits.clear();
        self.logits.extend(logits.iter().map(|&z| f64::from(z)));
        self.grad.resize(self.logits.len(), 0.0);
        let dl = if grad {
            Some(self.grad.as_mut_slice())
        } else {
            None
        };
        swarm_loss(
            &self.cfg,
            &input,
            &self.logits,
            Lambdas::Solve,
            &mut self.scratch,
            dl,
        )
    }
}

impl Phase2Loss for Swarm {
    fn name(&self) -> &'static str {
        "swarm"
    }

    /// Mean finite λ in `lambda`, mean capacity usage Σ b π / C in `usage`.
    fn step(
        &mut self,
        ctx: &Phase2Context<'_>,
        logits: &[f32],
        dlogits: &mut [f32],
        _rng: &mut dyn RngCore,
    ) -> Phase2Step {
        let v = self.run(ctx, logits, true);
        for (o, &g) in dlogits.iter_mut().zip(&self.grad) {
            *o = g as f32;
        }
        let finite: Vec<f64> = v
            .lambdas
            .iter()
            .copied()
            .filter(|l| l.is_finite())
            .collect();
        Phase2Step {
            loss: v.loss,
            lambda: finite.iter().sum::<f64>() / finite.len().max(1) as f64,
            usage: v.usage,
        }
    }

    fn value(&mut self, ctx: &Phase2Context<'_>, logits: &[f32]) -> f64 {
        self.run(ctx, logits, false).loss
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formica_core::grid::Density;

    fn density(seed: u64, spread: f64) -> Vec<f64> {
        let mut s = seed;
        let z: Vec<f64> = (0..BINS)
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * spread
            })
            .collect();
        let mut p = vec![0.0; BINS];
        crate::nn::softmax_rows(&z, BINS, &mut p);
        p
    }

    #[test]
    fn marginal_value_matches_the_core() {
        use formica_core::marginal::marginal_value;
        // the error that matters is relative to the bid (ĥ = b − v): both compute the same
        // integral, the core in f32
        let mut worst = 0.0f64;
        for seed in 0..30 {
            let p = density(seed, if seed % 2 == 0 { 4.0 } else { 12.0 });
            let d: Density = std::array::from_fn(|k| p[k] as f32);
            for robots in [2u32, 16, 256] {
                for i in 0..200 {
                    let x = 0.01f32 * 1.05f32.powi(i);
                    let host = marginal_value_f64(&p, f64::from(x), robots);
                    let core = f64::from(marginal_value(&d, x, robots));
                    let err = (host - core).abs() / f64::from(x);
                    worst = worst.max(err);
                    assert!(
                        err < 1e-5,
                        "seed {seed} N {robots} x {x}: host {host} core {core}"
                    );
                }
            }
        }
        println!("worst |host f64 − core f32| / b': {worst:.2e}");
    }

    #[test]
    fn marginal_value_of_integer_weights_matches_the_core() {
        use formica_core::marginal::competing_accepted_weights;
        // the quantised model's path: Q0.15 softmax weights, exact integer tails
        let mut worst = 0.0f64;
        for seed in 0..30 {
            let p = density(seed, if seed % 2 == 0 { 4.0 } else { 12.0 });
            let top = p.iter().cloned().fold(0.0, f64::max);
            let w: [u16; BINS] = std::array::from_fn(|k| (p[k] / top * 32768.0).round() as u16);
            let total: f64 = w.iter().map(|&v| f64::from(v)).sum();
            let pw: Vec<f64> = w.iter().map(|&v| f64::from(v) / total).collect();
            for robots in [2u32, 16, 256] {
                for i in 0..200 {
                    let x = 0.01f32 * 1.05f32.powi(i);
                    let host = marginal_value_f64(&pw, f64::from(x), robots);
                    let x1 = f64::from(x);
                    let core = (x1 - f64::from(competing_accepted_weights(&w, x, robots))).max(0.0);
                    let err = (host - core).abs() / x1;
                    worst = worst.max(err);
                    assert!(
                        err < 1e-5,
                        "seed {seed} N {robots} x {x}: host {host} core {core}"
                    );
                }
            }
        }
        println!("worst |host f64 − core f32 (weights)| / b': {worst:.2e}");
    }

    #[test]
    fn segment_derivatives_match_finite_differences() {
        for &(a, s, len, n) in &[
            (0.3, 0.5, 0.2, 15),
            (0.9, 1e-4, 0.05, 15),
            (0.0, 2.0, 0.1, 15),
            (0.5, 3.0, 0.01, 1),
            (0.7, 1e-9, 0.3, 255),
            (0.2, 0.8, 0.4, 2),
        ] {
            let g = segment(a, s, len, n);
            let h = 1e-6;
            let fa = if a > h {
                (segment(a + h, s, len, n).v - segment(a - h, s, len, n).v) / (2.0 * h)
            } else {
                (segment(a + h, s, len, n).v - g.v) / h
            };
            let hs = 1e-6 * s.max(1e-3);
            let fs = (segment(a, s + hs, len, n).v - segment(a, (s - hs).max(0.0), len, n).v)
                / (s + hs - (s - hs).max(0.0));
            assert!(
                (fa - g.da).abs() <= 1e-5 * (1.0 + g.da.abs()),
                "{a} {s}: {fa} vs {}",
                g.da
            );
            assert!(
                (fs - g.ds).abs() <= 1e-5 * (1.0 + g.ds.abs()),
                "{a} {s}: {fs} vs {}",
                g.ds
            );
        }
    }

    /// Two robots, one task with no competition in F̂ (all mass at 0): v = b, r = 1, both
    /// take it if it fits; E = b_1 π_1 + b_2 π_2 (1 − π_1).
    #[test]
    fn expected_objective_by_hand() {
        let bids = [0.3f32, 0.2]; // N = 2, T = 1
        let input = SwarmInput::new(&bids, &[0.5, 0.5], 1.0);
        let mut logits = vec![-50.0; BINS];
        logits[0] = 50.0;
        let mut sc = SwarmScratch::default();
        let cfg = SwarmConfig::BEST;
        // every task fits: λ = −∞, π = 1: E = 0.3
        let v = swarm_loss(&cfg, &input, &logits, Lambdas::Solve, &mut sc, None);
        assert!(v.lambdas.iter().all(|l| *l == f64::NEG_INFINITY));
        assert!((v.loss + 0.3).abs() < 1e-7, "{v:?}");
        // given λ: π_i = σ(β(1 − λ_i)); λ = 1 → π = 1/2 for both: E = 0.15 + 0.2·0.25
        let v = swarm_loss(
            &cfg,
            &input,
            &logits,
            Lambdas::Given(&[1.0, 1.0]),
            &mut sc,
            None,
        );
        assert!((v.loss + (0.15 + 0.05)).abs() < 1e-7, "{v:?}");
        // a bid above the capacity is never taken
        let input = SwarmInput::new(&[0.6f32, 0.2], &[0.5, 0.5], 1.0);
        let v = swarm_loss(&cfg, &input, &logits, Lambdas::Solve, &mut sc, None);
        assert!((v.loss + 0.2).abs() < 1e-7, "{v:?}");
    }

    #[test]
    fn bisection_meets_the_capacity() {
        let bids: Vec<f32> = (0..3 * 20)
            .map(|k| 0.02 + 0.01 * ((k * 7) % 13) as f32)
            .collect();
        let input = SwarmInput::new(&bids, &[0.5, 0.4, 0.3], 6.0);
        let logits: Vec<f64> = (0..20 * BINS)
            .map(|k| ((k * 31) % 17) as f64 * 0.3)
            .collect();
        let mut sc = SwarmScratch::default();
        let v = swarm_loss(
            &SwarmConfig::BEST,
            &input,
            &logits,
            Lambdas::Solve,
            &mut sc,
            None,
        );
        for (i, l) in v.lambdas.iter().enumerate() {
            assert!(l.is_finite());
            let used: f64 = (0..20)
                .map(|j| input.bids[i * 20 + j] * sc.pi[i * 20 + j])
                .sum();
            assert!((used - input.capacity[i]).abs() < 1e-9, "robot {i}: {used}");
        }
        assert!((v.usage - 1.0).abs() < 1e-9);
    }
}
