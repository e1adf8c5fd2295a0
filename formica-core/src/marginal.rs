//! Marginal-value competition: a density read as the distribution of the *accepted* bid of
//! one competitor, turned into the robot's expected gain over the best other taker
//! (docs/mean-field-equilibrium.md; SPEC.md §2–4 for the grid, the units and the knapsack).
//!
//! # Method
//! Let `F_j` be the CDF of `Y_j = b'_mj · x_mj`, the normalised bid with which ONE other
//! robot *takes* task j (0 if it does not take it). With N − 1 i.i.d. competitors the best
//! competing accepted bid has CDF `F_j^(N−1)`, so a robot bidding `b'` that takes j raises
//! the task's contribution `E[max]` by
//!
//! `v_j(b') = E[(b' − max_{N−1} Y)⁺] = ∫_0^{b'} F_j(y)^(N−1) dy`  (normalised units),
//!
//! the marginal value. [`MarginalValue`] returns the competing-bid estimate
//! `ĥ_kj = b_kj − v_j(b_kj) = E[min(b_kj, max_{N−1} Y)]`, the expected best competing
//! accepted bid capped at the robot's own ([`competing_accepted`]; bid units, converted by
//! `R̄/ℓ`), so that core
//! [`crate::decide()`] with knapsack values `(b − ĥ)⁺ = v_j(b)` runs the greedy marginal-value
//! knapsack (order `v/b` descending, SPEC.md §4). ĥ depends on the robot's own bid: it is a
//! robot-conditioned estimate, not a property of the task alone.
//!
//! # Reading the bins
//! The density's B = 64 masses (junk masses — NaN, ±∞, negative — count as 0, the rest are
//! normalised by their sum as in [`crate::quantile`]) are read as:
//! - **bin 0 is an atom at y = 0**: the "does not take the task" mass (the mean-field
//!   equilibrium puts it there, and genuine bids below e_1 = 0.0227 are negligible), so
//!   `F(y) = p_0` on `(0, e_1]`;
//! - bin k ≥ 1 spreads its mass **uniformly in b'** over `[e_k, e_{k+1})`, so F is linear in y
//!   inside the bin (not linear in ln b' as the quantiles of [`crate::quantile`]: within one
//!   bin, a ratio of 1.134, the two readings differ by < 0.4% of the bin's mass, and the linear
//!   one integrates in closed form);
//! - F = 1 above e_64.
//!
//! A density with no usable mass means no competitor ever takes the task: `v(b') = b'`.
//!
//! ĥ' is accumulated directly as `∫ (1 − F^(N−1))`, with F at the edges from the tail
//! masses above them, so it is exactly 0 wherever nobody competes (see
//! [`competing_accepted`]).
//!
//! # Evaluating the integral
//! On a segment where F runs linearly (length `len`), with n = N − 1, the segment adds
//! `len` times the mean of `φ(g) = 1 − (1 − g)^n` over the tail fractions `g` it spans
//! (F = 1 − g). Each edge's powers are computed once and shared by the two bins that meet
//! there (`Competitors::at`):
//! - `a = 1 − (1 − g)^N` by square-and-multiply over the bits of N on the complement (`a →
//!   a(2 − a)`, `a → a + g(1 − a)`: sums of non-negative terms, a few ulp per bit of N also
//!   where it is tiny), for `g ≤ 1/2`; then `φ = (a − g)/(1 − g)` and `φ' = n(1 − g)^(n−1)`,
//!   `φ‴ = n(n−1)(n−2)(1 − g)^(n−3)` from `(1 − g)^N = 1 − a`. For `g > 1/2`, where
//!   `w = 1 − g` is exact, from powers of `w` (squarings for N = 16, 256).
//!   Forming `1 − g` first and raising it to the n-th power would multiply its rounding by n
//!   (an error of 10⁻⁴ at N = 4096): the reason for the complement.
//! - A bin is *thick* if `n · Δg ≥ 0.6` (Δg its mass as a fraction, decided on the whole bin
//!   so that ĥ' is continuous in x): the divided difference `1 − (a_lo − a_hi)/(N Δg)`,
//!   whose rounding is at most a few ulp over `N Δg`.
//! - A thinner bin, where that difference would cancel, Euler–Maclaurin on the edge values:
//!   `(φ_lo + φ_hi)/2 + Δg/12 (φ'_hi − φ'_lo) − Δg³/720 (φ‴_hi − φ‴_lo)`, exact for φ up
//!   to degree 5 in g, its truncation below `(n Δg)^6 / 30240`.
//!
//! No `libm` call; the mean is exactly 0 where both edges have `g = 0` (nobody competes),
//! and `φ(g)` on an empty bin. Against an f64 evaluation, over N from 2 to 4096 and bins
//! from empty to the whole mass, the mean is within 1.0·10⁻⁶ (absolute; tested). The
//! previous evaluation, a joint square-and-multiply recurrence per bin on both edges'
//! complements (exact to a few ulp, and the tests' oracle), cost twice as much per bin.
//!
//! # Cost and accuracy
//! O(B · log₂ N) per task and call: one pass over the bins below the bid, each with one new
//! edge (`⌊log₂ N⌋` doublings, one reciprocal, a few products) and a few operations; no
//! allocation, no panic. ĥ' is in `[0, b']`, within 10⁻⁶ b' of the exact integral of the
//! reading above; `v = b' − ĥ'` is within that of b' (it cancels where v ≪ b'). The f64
//! twin `formica_host::swarm_loss::marginal_value_f64` agrees within 10⁻⁵ b' (tested).
//! Measured on the Cortex-M4 (docs/firmware.md): a T = 64 decision's rule took 0.63 M
//! instructions with the `log1pf`/`expm1f`/`expf` evaluation first used, 0.26 M with the
//! recurrence, 0.12 M now. [`competing_accepted_weights`] is the same integral on integer
//! bin weights (the quantised model's softmax weights): its tail masses are exact integers,
//! so its pass runs up from e_1 to the bid's bin and never sums the bins above.
//!
//! # Own randomness ([`Noise`])
//! A deterministic best response to the equilibrium makes neighbouring robots pick the same
//! tasks. [`Noise`] mimics the equilibrium's mixed policy with the robot's OWN randomness:
//! knapsack values `c · v_j · exp(σ · z_kj)`, `z_kj` standard normal clipped to ±3 and
//! `c = e^{−3σ}` (a common factor, so the greedy order is that of `v · e^{σz}` while the value
//! stays ≤ b). `z_kj` is drawn from a counter-based generator keyed by the configured seed,
//! the bits of the robot's own position ([`robot_seed`]) and the task index: local (no
//! message, no shared state), reproducible, and independent across robots because their
//! positions are.
//!
//! [`Jitter`] perturbs any model's competing estimate instead: `ĥ_kj · e^{σ z'_kj}` (another
//! stream of the same generator). Tasks nobody competes for (ĥ = 0) keep their value, so the
//! greedy's preference for the robot's own large bids survives; the measurements in
//! docs/mean-field-equilibrium.md compare both perturbations.

use crate::decide::{CompetitionModel, DensitySource};
use crate::error::{Error, Result};
use crate::float::{max as fmax, min as fmin};
use crate::grid::{bin_of, mass, Density, EDGES, EDGE_MAX};
use crate::problem::{Robot, Scenario};
use crate::quantile::BinWeights;

/// The standard normal draws of [`Noise`] are clipped to ±`Z_CLIP`.
const Z_CLIP: f32 = 3.0;

#[inline]
fn edge(k: usize) -> f32 {
    EDGES.get(k).copied().unwrap_or(EDGE_MAX)
}

/// `x^e` by square-and-multiply over the bits of `e` (1 for `e = 0`).
#[inline(always)]
fn powi(x: f32, mut e: u32) -> f32 {
    let (mut r, mut b) = (1.0f32, x);
    while e > 0 {
        if e & 1 == 1 {
            r *= b;
        }
        e >>= 1;
        if e > 0 {
            b *= b;
        }
    }
    r
}

/// A bin with `n · Δg` at least this (Δg its mass as a fraction) takes the divided
/// difference of [`Competitors::mean`]; a thinner one Euler–Maclaurin (module header,
/// "Evaluating the integral"): near where the two error bounds meet.
const THICK: f32 = 0.6;

/// The powers of `w = 1 − g` at one bin edge, `g` the tail mass above it as a fraction
/// (F = w): `a = 1 − w^N` (the complement, accurate where g is small), `φ = 1 − w^n` (the
/// mean of `1 − F^n` on an empty bin), and the derivatives `φ' = n w^(n−1)`,
/// `φ‴ = n(n−1)(n−2) w^(n−3)` (in g).
#[derive(Clone, Copy)]
struct EdgePowers {
    g: f32,
    a: f32,
    phi: f32,
    d1: f32,
    d3: f32,
}

/// The `n = N − 1 ≥ 1` competitors of one call: the constants of [`Self::at`] and
/// [`Self::mean`].
#[derive(Clone, Copy)]
struct Competitors {
    /// N.
    m: u32,
    n: u32,
    n_f: f32,
    m_f: f32,
    c3: f32,
}

/// Below this `w` the powers of `w` come from square-and-multiply, not from `w^N` and `1/w`.
const W_DIVIDE: f32 = 1.0 / 1024.0;

impl Competitors {
    fn new(robots: u32) -> Self {
        let n = robots.saturating_sub(1).max(1);
        let n_f = n as f32;
        Self {
            m: n + 1,
            n,
            n_f,
            m_f: n_f + 1.0,
            c3: n_f * (n_f - 1.0) * (n_f - 2.0),
        }
    }

    /// `1 − (1 − g)^N` by square-and-multiply over the bits of N on the complement
    /// (`a → a(2 − a)` squares `1 − a`, `a → a + g(1 − a)` multiplies it by `1 − g`): sums of
    /// non-negative terms only, so its relative error is a few ulp per bit of N also where
    /// it is tiny. Unrolled for the presets' N = 16 and 256.
    #[inline(always)]
    fn complement(&self, g: f32) -> f32 {
        let dbl = |a: f32| a * (2.0 - a);
        match self.m {
            16 => dbl(dbl(dbl(dbl(g)))),
            256 => dbl(dbl(dbl(dbl(dbl(dbl(dbl(dbl(g)))))))),
            m => {
                let mut a = g;
                for bit in (0..u32::BITS - 1 - m.leading_zeros()).rev() {
                    a = dbl(a);
                    if (m >> bit) & 1 == 1 {
                        a += g * (1.0 - a);
                    }
                }
                a
            }
        }
    }

    /// The powers at an edge with tail fraction `g ∈ [0, 1]`. For `g ≤ 1/2` from the
    /// complement: `φ = (a − g)/w` (`w^n = w^N / w`; `a ≥ g`, at most a factor 3 cancels)
    /// and the derivatives from `w^N = 1 − a` and `1/w`. For `g > 1/2`, where `w = 1 − g` is
    /// exact (Sterbenz), from powers of `w`, which are then small ([`Self::powers_of`]).
    /// Exactly `φ = 0` for `g = 0`.
    #[inline(always)]
    fn at(&self, g: f32) -> EdgePowers {
        let w = 1.0 - g;
        let (a, phi, w1, w3) = if g <= 0.5 {
            let a = self.complement(g);
            let iw = 1.0 / w;
            let iw2 = iw * iw;
            let w1 = (1.0 - a) * iw2;
            (a, (a - g) * iw, w1, w1 * iw2)
        } else {
            self.powers_of(w)
        };
        EdgePowers {
            g,
            a,
            phi,
            d1: self.n_f * w1,
            d3: self.c3 * w3,
        }
    }

    /// `(1 − w^N, 1 − w^n, w^(n−1), w^(n−3))` for an exact `w < 1/2`: for the presets'
    /// N = 16 and 256 (and `w` not tiny) 4 or 8 squarings and one reciprocal, otherwise
    /// square-and-multiply.
    #[inline(always)]
    fn powers_of(&self, w: f32) -> (f32, f32, f32, f32) {
        let sq = |v: f32| v * v;
        let w_m = match self.m {
            16 if w >= W_DIVIDE => sq(sq(sq(sq(w)))),
            256 if w >= W_DIVIDE => sq(sq(sq(sq(sq(sq(sq(sq(w)))))))),
            _ => return self.powers_any(w),
        };
        let iw = 1.0 / w;
        let iw2 = iw * iw;
        let w1 = w_m * iw2;
        (1.0 - w_m, 1.0 - w_m * iw, w1, w1 * iw2)
    }

    /// [`Self::powers_of`] by square-and-multiply, for any N and `w`. Out of line.
    #[inline(never)]
    fn powers_any(&self, w: f32) -> (f32, f32, f32, f32) {
        let w1 = powi(w, self.n - 1);
        let w3 = if self.n >= 3 {
            powi(w, self.n - 3)
        } else {
            0.0
        };
        let wn = w1 * w;
        (1.0 - wn * w, 1.0 - wn, w1, w3)
    }

    /// What the bid's own bin `kx ≥ 1` adds for `x ≥ e_kx`: its part below x, `low` its
    /// lower edge, `g_hi` the tail fraction at its upper edge. Whether it is thick is
    /// decided on the whole bin, so that ĥ' is continuous in x.
    #[inline(always)]
    fn part_below(&self, x: f32, kx: usize, low: &EdgePowers, g_hi: f32) -> f32 {
        let (lo, hi) = (edge(kx), edge(kx + 1));
        let p = low.g - g_hi;
        let (len, g1) = if x < hi {
            // F rises linearly inside the bin: the tail at x
            (x - lo, fmax(low.g - p * ((x - lo) / (hi - lo)), g_hi))
        } else {
            (hi - lo, g_hi)
        };
        len * self.mean(low, &self.at(g1), self.n_f * p >= THICK)
    }

    /// The mean of `1 − F^n` over a segment on which F runs linearly from `1 − lo.g` to
    /// `1 − hi.g` (`lo.g ≥ hi.g`): for a `thick` bin the divided difference
    /// `1 − (w_hi^N − w_lo^N) / (N Δg) = 1 − (a_lo − a_hi) / (N Δg)`; otherwise Euler–Maclaurin on the edges,
    /// `(φ_lo + φ_hi)/2 + Δg/12 (φ'_hi − φ'_lo) − Δg³/720 (φ‴_hi − φ‴_lo)` (exact up to
    /// degree 5 in g). Exactly 0 where both edges have `g = 0`.
    #[inline(always)]
    fn mean(&self, lo: &EdgePowers, hi: &EdgePowers, thick: bool) -> f32 {
        let dg = lo.g - hi.g;
        // thick: n · Δg ≥ THICK, so Δg > 0
        if thick {
            1.0 - (lo.a - hi.a) / (self.m_f * dg)
        } else {
            let dg2 = dg * dg;
            0.5 * (lo.phi + hi.phi)
                + dg * ((hi.d1 - lo.d1) * (1.0 / 12.0) - dg2 * (hi.d3 - lo.d3) * (1.0 / 720.0))
        }
    }
}

/// The pass over the bins below the bid, from the bid's own bin down to bin 1, shared by
/// both readings of the density: each bin's lower edge is computed once and is the next
/// bin's upper edge.
struct Pass {
    c: Competitors,
    x: f32,
    h: f32,
    /// The lower edge of the last bin added: the upper edge of the next.
    below: EdgePowers,
}

impl Pass {
    /// Starts with the bid's bin `kx` (`x ≥ e_kx`, or x below e_1 for `kx = 0`), with tail
    /// fractions `g0` at its lower and `g_hi` at its upper edge: the part of it below x.
    #[inline(always)]
    fn new(x: f32, robots: u32, kx: usize, g0: f32, g_hi: f32) -> Self {
        let c = Competitors::new(robots);
        let low = c.at(g0);
        let h = if kx >= 1 {
            c.part_below(x, kx, &low, g_hi)
        } else {
            0.0
        };
        Self {
            c,
            x,
            h,
            below: low,
        }
    }

    /// Adds the whole bin `[lo, hi)` below the last one, `g0` the tail fraction at `lo`
    /// (the means are not clamped one by one: each is within rounding of `[0, 1]`, and ĥ' is
    /// clamped to `[0, x]` at the end).
    #[inline(always)]
    fn bin(&mut self, lo: f32, hi: f32, g0: f32) {
        let low = self.c.at(g0);
        let p = g0 - self.below.g;
        self.h += (hi - lo) * self.c.mean(&low, &self.below, self.c.n_f * p >= THICK);
        self.below = low;
    }

    /// ĥ'(x) in `[0, x]`: adds `(0, e_1]`, where F = 1 − g (g the tail fraction at e_1,
    /// that of the last bin's lower edge).
    #[inline(always)]
    fn finish(self) -> f32 {
        fmax(
            fmin(self.h + fmin(self.x, edge(1)) * self.below.phi, self.x),
            0.0,
        )
    }
}

/// The competing estimate `ĥ'(x) = ∫_0^x (1 − F(y)^(robots−1)) dy = E[min(x, M)]`, M the
/// best accepted bid of the `robots − 1` competitors drawn from `d` (module header), in
/// normalised units; `x − ĥ'(x)` is the marginal value.
///
/// Computed directly (not as `x − v`), from the tail masses above each edge, so it is
/// **exactly 0** where nobody competes: above the highest non-empty bin F = 1 exactly and
/// adds nothing, and a task nobody takes (all mass in bin 0) gives 0 for every x. The core's
/// greedy then sees value = bid exactly, ratio 1, and breaks such ties by the larger bid, as
/// for `greedy`.
///
/// Returns 0 for `x ≤ 0` or NaN, for `robots ≤ 1` and for a density without usable mass, and
/// a value in `[0, x]` otherwise.
///
/// # Examples
/// ```
/// use formica_core::{grid::EDGES, marginal::competing_accepted};
/// // Two robots; the competitor skips the task with probability 1/2 (bin 0) and otherwise
/// // takes it at a bid uniform on bin 40. Below bin 40, 1 − F = 1/2.
/// let mut d = [0.0f32; 64];
/// d[0] = 0.5;
/// d[40] = 0.5;
/// assert!((competing_accepted(&d, EDGES[40], 2) - EDGES[40] / 2.0).abs() < 1e-6);
/// // nobody competes: nothing to subtract
/// assert_eq!(competing_accepted(&d, 1.5, 1), 0.0);
/// ```
pub fn competing_accepted(d: &Density, x: f32, robots: u32) -> f32 {
    if x.is_nan() || x <= 0.0 || robots <= 1 {
        return 0.0;
    }
    let x = fmin(x, f32::MAX);
    let total = d.iter().fold(0.0f32, |s, &m| s + mass(m));
    let inv = 1.0 / total;
    if !(total > 0.0 && total.is_finite() && inv.is_finite()) {
        return 0.0;
    }
    // One pass from the top bin down: `above` = Σ_{i > k} p_i and `tail` = Σ_{i ≥ k} p_i
    // are the tail masses at bin k's edges (F(e_k) = 1 − tail/total), summed from the top so
    // they stay accurate where F is near 1. Bins above the bid only add to the tail; above
    // the highest non-empty bin the tail is exactly 0 and so is what the bins add.
    // tail fractions: t ≤ total, so within rounding of 1 (and monotone in t)
    let frac = |t: f32| t * inv;
    // the tails from the top down to the bid's bin kx (x ≥ e_kx; bins above only add to
    // the tail), then kx's part below x, then the whole bins below it; a bin with lo = x
    // adds 0
    let kx = bin_of(x);
    let mut above = 0.0f32;
    for &m in d.iter().skip(kx + 1).rev() {
        above += mass(m);
    }
    let mass_at = |k: usize| d.get(k).map_or(0.0, |&m| mass(m));
    let mut tail = above + if kx >= 1 { mass_at(kx) } else { 0.0 };
    let mut pass = Pass::new(x, robots, kx, frac(tail), frac(above));
    let below = d.get(..kx).unwrap_or_default();
    for (&m, e) in below.iter().zip(EDGES.windows(2)).skip(1).rev() {
        tail += mass(m);
        if let [lo, hi] = e {
            pass.bin(*lo, *hi, frac(tail));
        }
    }
    // (0, e_1]: F = p_0 = 1 − tail[1]; above e_64 F = 1: nothing more
    pass.finish()
}

/// [`competing_accepted`] of the density `w_k / Σ w` given by integer bin weights, with the
/// tail masses exact: `Σ_{i ≥ k} w_i` is an integer (below 2^22), so the pass starts at the
/// bid's own bin (`Σ w` minus the weights up to it is the tail above) instead of summing
/// down from the top, and each tail fraction is one rounding of `tail · fl(1/Σw)`. The same
/// ĥ' as [`competing_accepted`] of the normalised f32 masses up to that function's rounding
/// of the masses and of its running sums. The quantised model's marginal rules read its
/// softmax weights this way ([`crate::DensitySource::competing_accepted_of`]).
///
/// # Examples
/// ```
/// use formica_core::{grid::EDGES, marginal::{competing_accepted, competing_accepted_weights}};
/// let (mut w, mut d) = ([0u16; 64], [0.0f32; 64]);
/// (w[0], w[40]) = (1, 1);
/// (d[0], d[40]) = (0.5, 0.5);
/// let x = EDGES[41] * 1.01;
/// let (a, b) = (competing_accepted_weights(&w, x, 2), competing_accepted(&d, x, 2));
/// assert!((a - b).abs() <= 1e-6 * x);
/// assert_eq!(competing_accepted_weights(&[0; 64], x, 2), 0.0);
/// ```
pub fn competing_accepted_weights(w: &BinWeights, x: f32, robots: u32) -> f32 {
    if x.is_nan() || x <= 0.0 || robots <= 1 {
        return 0.0;
    }
    // summed four at a time (fewer loop steps on the Cortex-M4)
    let total = w.as_chunks::<4>().0.iter().fold(0u32, |t, q| {
        t + (u32::from(q[0]) + u32::from(q[1])) + (u32::from(q[2]) + u32::from(q[3]))
    });
    if total == 0 {
        return 0.0;
    }
    let x = fmin(x, f32::MAX);
    let inv = 1.0 / total as f32;
    // tail fractions: t ≤ total, so within rounding of 1 (and monotone in t)
    let frac = |t: u32| t as f32 * inv;
    let c = Competitors::new(robots);
    // the bid's bin k_x (e_k ≤ x, clamped to 63); the bins below it whole
    let kx = bin_of(x);
    let (w0, upper) = w.split_first().map_or((0, &[][..]), |(&w0, u)| (w0, u));
    let mut tail = total - u32::from(w0);
    let mut low = c.at(frac(tail));
    // (0, e_1]: F = 1 − g there
    let mut h = fmin(x, edge(1)) * low.phi;
    let (whole, bid) = upper.split_at(kx.saturating_sub(1).min(upper.len()));
    for (&wk, e) in whole.iter().zip(EDGES.windows(2).skip(1)) {
        tail -= u32::from(wk);
        let high = c.at(frac(tail));
        if let [lo, hi] = e {
            let thick = c.n_f * (low.g - high.g) >= THICK;
            h += (hi - lo) * c.mean(&low, &high, thick);
        }
        low = high;
    }
    if let (Some(&wk), true) = (bid.first(), kx >= 1) {
        h += c.part_below(x, kx, &low, frac(tail - u32::from(wk)));
    }
    fmax(fmin(h, x), 0.0)
}

/// The marginal value `v(x) = ∫_0^x F(y)^(robots−1) dy = x − ĥ'(x)` of normalised bid `x`
/// ([`competing_accepted`]), in normalised units, in `[0, x]`; 0 for `x ≤ 0` or NaN.
///
/// # Examples
/// ```
/// use formica_core::{grid::EDGES, marginal::marginal_value};
/// let mut d = [0.0f32; 64];
/// d[0] = 0.5;
/// d[40] = 0.5;
/// // below bin 40, F = 1/2: v(e_40) = e_40 / 2
/// assert!((marginal_value(&d, EDGES[40], 2) - EDGES[40] / 2.0).abs() < 1e-6);
/// assert_eq!(marginal_value(&d, 1.5, 1), 1.5);
/// ```
pub fn marginal_value(d: &Density, x: f32, robots: u32) -> f32 {
    if x.is_nan() || x <= 0.0 {
        return 0.0;
    }
    let x = fmin(x, f32::MAX);
    fmax(x - competing_accepted(d, x, robots), 0.0)
}

/// SplitMix64 finaliser: a bijective 64-bit mix.
#[inline]
const fn mix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// The robot's own random seed: `seed` mixed with the bits of its position (`x` in the high,
/// `y` in the low 32 bits). Needs nothing but what the robot knows about itself; robots at
/// different positions get unrelated streams.
///
/// # Examples
/// ```
/// use formica_core::{marginal::robot_seed, Robot};
/// let a = Robot { x: 1.0, y: 2.0, capacity: 0.5 };
/// let b = Robot { x: 2.0, y: 1.0, capacity: 0.5 };
/// assert_eq!(robot_seed(7, &a), robot_seed(7, &a));
/// assert_ne!(robot_seed(7, &a), robot_seed(7, &b));
/// assert_ne!(robot_seed(7, &a), robot_seed(8, &a));
/// ```
pub fn robot_seed(seed: u64, robot: &Robot) -> u64 {
    let pos = (u64::from(robot.x.to_bits()) << 32) | u64::from(robot.y.to_bits());
    mix(mix(seed) ^ mix(pos))
}

/// A uniform draw in (0, 1] from stream `key`, counter `i` (24 bits of resolution).
#[inline]
fn uniform(key: u64, i: u64) -> f32 {
    let bits = mix(key ^ mix(i)) >> 40; // 24 bits
    (bits as f32 + 1.0) * (1.0 / 16_777_216.0)
}

/// A standard normal draw (Box–Muller) for stream `key`, index `j`, clipped to ±3.
#[inline]
pub fn normal_draw(key: u64, j: u64) -> f32 {
    let u1 = uniform(key, j.wrapping_mul(2));
    let u2 = uniform(key, j.wrapping_mul(2).wrapping_add(1));
    let r = libm::sqrtf(-2.0 * libm::logf(u1));
    let z = r * libm::cosf(core::f32::consts::TAU * u2);
    if z.is_finite() {
        z.clamp(-Z_CLIP, Z_CLIP)
    } else {
        0.0
    }
}

/// Multiplicative log-normal perturbation of the marginal values from the robot's own
/// randomness (module header). `sigma = 0` is the deterministic rule.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Noise {
    /// Log-scale σ ≥ 0 of the factor `exp(σ z)`.
    pub sigma: f32,
    /// Configured seed, mixed with the robot's position ([`robot_seed`]).
    pub seed: u64,
}

impl Noise {
    /// No perturbation.
    pub const NONE: Self = Self {
        sigma: 0.0,
        seed: 0,
    };

    /// Checks σ: finite and non-negative (without the feature `noise-rule`: zero).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] otherwise.
    pub fn check(&self) -> Result<()> {
        let built = cfg!(feature = "noise-rule") || self.sigma == 0.0;
        if self.sigma.is_finite() && self.sigma >= 0.0 && built {
            Ok(())
        } else {
            Err(Error::InvalidParameter)
        }
    }

    /// The factor `e^{σ (z_kj − 3)} ∈ (0, 1]` applied to robot `robot`'s value on task `j`.
    #[inline]
    pub fn factor(&self, robot: &Robot, j: usize) -> f32 {
        if self.sigma.is_nan() || self.sigma <= 0.0 {
            return 1.0;
        }
        // without the feature σ > 0 never passes `check` (a model refuses to prepare)
        #[cfg(not(feature = "noise-rule"))]
        {
            let _ = (robot, j);
            1.0
        }
        #[cfg(feature = "noise-rule")]
        {
            let z = normal_draw(robot_seed(self.seed, robot), j as u64);
            let f = libm::expf(self.sigma * (z - Z_CLIP));
            if f.is_finite() {
                f.min(1.0)
            } else {
                1.0
            }
        }
    }
}

impl Default for Noise {
    fn default() -> Self {
        Self::NONE
    }
}

/// The marginal-value competition model over a source of accepted-bid densities (module
/// header): `ĥ_kj = b_kj − c · v_j(b_kj) · e^{σ z_kj}`.
#[derive(Debug, Clone, Copy)]
pub struct MarginalValue<D> {
    /// Where the accepted-bid densities `F_j` come from.
    pub source: D,
    /// The robot's own perturbation ([`Noise::NONE`] for the deterministic rule).
    pub noise: Noise,
}

impl<D> MarginalValue<D> {
    /// The deterministic rule over `source`.
    pub const fn new(source: D) -> Self {
        Self {
            source,
            noise: Noise::NONE,
        }
    }
}

impl<D: DensitySource> CompetitionModel for MarginalValue<D> {
    /// Checks the noise ([`Error::InvalidParameter`]), then prepares the source.
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        self.noise.check()?;
        self.source.prepare(scn)
    }

    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        let k = scn.to_normalised();
        let robots = scn.world().robots;
        let h = (self.source.competing_accepted_of(scn, j, bid * k, robots) / k).min(bid);
        let factor = self.noise.factor(robot, j);
        if factor == 1.0 {
            h
        } else {
            bid - (bid - h) * factor
        }
    }
}

/// Salt of the [`Jitter`] stream, so it is independent of [`Noise`] with the same seed.
const JITTER_SALT: u64 = 0x4a49_5454_4552; // "JITTER"

/// Multiplies a model's competing estimate by the robot's own log-normal factor
/// `e^{σ z'_kj}`, `z'_kj` standard normal clipped to ±3 from the robot's own stream (seed and
/// position, [`robot_seed`]); ĥ ≤ 0 and NaN pass through unchanged (module header).
#[derive(Debug, Clone, Copy)]
pub struct Jitter<M> {
    /// The model whose estimate is perturbed.
    pub inner: M,
    /// Log-scale σ ≥ 0 (0: the inner model unchanged).
    pub sigma: f32,
    /// Configured seed.
    pub seed: u64,
}

impl<M: CompetitionModel> CompetitionModel for Jitter<M> {
    /// Checks σ (finite, ≥ 0; else [`Error::InvalidParameter`]), then prepares the inner
    /// model.
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        Noise {
            sigma: self.sigma,
            seed: 0,
        }
        .check()?;
        self.inner.prepare(scn)
    }

    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        let h = self.inner.competing_bid(scn, j, robot, bid);
        if !(self.sigma > 0.0 && h > 0.0 && h.is_finite()) {
            return h;
        }
        let z = normal_draw(robot_seed(self.seed ^ JITTER_SALT, robot), j as u64);
        let f = libm::expf(self.sigma * z);
        if f.is_finite() {
            h * f
        } else {
            h
        }
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    /// The exact mean by the previous method (square-and-multiply on the complements, with
    /// only sums of non-negative terms): the oracle of [`Competitors::mean`].
    ///
    /// The mean of `1 − F^n` over a segment on which `F` runs linearly from `1 − g0` to
    /// `1 − g1` (`g0, g1 ∈ [0, 1]`, the tail masses above its ends), for `m = n + 1 ≥ 1`:
    /// `D̄_m / m` with `D_j = Σ_{i<j} a^i b^{j−1−i} = (b^j − a^j)/(b − a)` (a = 1 − g0,
    /// b = 1 − g1) and `D̄_j = j − D_j` (the mean of `1 − F^n` is `1 − D_m / m`).
    ///
    /// Square-and-multiply over the bits of `m` on the complements `Ā_j = 1 − a^j`,
    /// `B̄_j = 1 − b^j`, `D_j` and `D̄_j`; every update adds non-negative terms only:
    /// - `j → 2j`: `D̄ ← 2D̄ + D(Ā + B̄)`, `D ← D(2 − Ā − B̄)`, `Ā ← Ā(2 − Ā)`, `B̄ ← B̄(2 − B̄)`;
    /// - `j → j + 1`: `D̄ ← D̄ + B̄ + g0·D`, `D ← (1 − g0)D + (1 − B̄)`, `Ā ← Ā + g0(1 − Ā)`,
    ///   `B̄ ← B̄ + g1(1 − B̄)`.
    ///
    /// So nothing cancels and the result has a relative error of a few ulp per bit of `m`, also
    /// where `1 − F^n` is tiny; it is exactly 0 for `g0 = g1 = 0` (nobody competes) and exactly
    /// `1 − (1 − g)^n` evaluated the same way for `g0 = g1 = g` (an empty bin).
    fn mean_competing(g0: f32, g1: f32, m: u32) -> f32 {
        let (mut a, mut b, mut d, mut dbar) = (g0, g1, 1.0f32, 0.0f32);
        let top = u32::BITS - 1 - m.leading_zeros();
        for bit in (0..top).rev() {
            let s = a + b;
            dbar = 2.0 * dbar + d * s;
            d *= 2.0 - s;
            a *= 2.0 - a;
            b *= 2.0 - b;
            if (m >> bit) & 1 == 1 {
                dbar = dbar + b + g0 * d;
                d = (1.0 - g0) * d + (1.0 - b);
                a += g0 * (1.0 - a);
                b += g1 * (1.0 - b);
            }
        }
        fmin(fmax(dbar / m as f32, 0.0), 1.0)
    }

    /// The same mean in f64: the divided difference, or for a segment too short for it the
    /// average of `1 − F^n` by Simpson's rule on 64 panels.
    fn mean_f64(g0: f64, g1: f64, robots: u32) -> f64 {
        let n = robots - 1;
        let phi = |g: f64| 1.0 - (1.0 - g).powi(n as i32);
        let dg = g0 - g1;
        if dg * f64::from(robots) > 1e-3 {
            let m = i32::try_from(robots).unwrap();
            1.0 - ((1.0 - g1).powi(m) - (1.0 - g0).powi(m)) / (f64::from(robots) * dg)
        } else {
            let k = 64;
            let h = dg / f64::from(k);
            let s: f64 = (0..=k)
                .map(|i| {
                    let w = if i == 0 || i == k {
                        1.0
                    } else if i % 2 == 1 {
                        4.0
                    } else {
                        2.0
                    };
                    w * phi(g1 + h * f64::from(i))
                })
                .sum();
            if dg == 0.0 {
                phi(g0)
            } else {
                s * h / 3.0 / dg
            }
        }
    }

    #[test]
    fn segment_means_match_the_exact_ones() {
        let mut next = crate::fixed::tests::splitmix(77);
        let mut unit = move || (next() >> 40) as f32 / (1u64 << 24) as f32;
        let (mut worst_f64, mut worst_oracle) = (0.0f64, 0.0f32);
        for robots in [2u32, 3, 4, 5, 16, 17, 100, 256, 257, 4096] {
            let c = Competitors::new(robots);
            for case in 0..20_000 {
                // tails anywhere, bins of every width from empty to the whole mass
                let g0 = match case % 4 {
                    0 => unit(),
                    1 => unit() * 1e-3,
                    2 => 1.0 - unit() * 1e-3,
                    _ => unit().powi(8),
                };
                let width = match case % 5 {
                    0 => 0.0,
                    1 => unit() * 1e-6,
                    2 => unit() * 1e-3,
                    3 => unit() * 0.05,
                    _ => unit(),
                };
                let g1 = fmax(g0 - width * g0, 0.0);
                let (lo, hi) = (c.at(g0), c.at(g1));
                let thick = c.n_f * (g0 - g1) >= THICK;
                let fast = fmin(fmax(c.mean(&lo, &hi, thick), 0.0), 1.0);
                let exact = mean_f64(f64::from(g0), f64::from(g1), robots);
                let err = (f64::from(fast) - exact).abs();
                worst_f64 = worst_f64.max(err);
                worst_oracle = fmax(worst_oracle, (fast - mean_competing(g0, g1, robots)).abs());
                assert!(err <= 2e-6, "N {robots} g0 {g0} g1 {g1}: {fast} vs {exact}");
                if g0 == 0.0 {
                    assert_eq!(fast, 0.0);
                }
            }
        }
        std::println!("worst |fast − f64| {worst_f64:e}, |fast − recurrence| {worst_oracle:e}");
    }

    #[test]
    fn integer_weights_match_the_f32_masses() {
        let mut next = crate::fixed::tests::splitmix(21);
        let mut worst = 0.0f32;
        for case in 0..600 {
            let w: BinWeights = core::array::from_fn(|_| {
                let r = next();
                match case % 3 {
                    0 => (r % 32769) as u16,
                    1 if r.is_multiple_of(4) => (r >> 8) as u16 % 32769,
                    2 if r.is_multiple_of(29) => 1 + (r >> 8) as u16 % 64,
                    _ => 0,
                }
            });
            let total: u32 = w.iter().map(|&v| u32::from(v)).sum();
            let d: Density = core::array::from_fn(|k| f32::from(w[k]) / total.max(1) as f32);
            for robots in [1u32, 2, 16, 256] {
                // below e_1, on edges, inside bins, above e_64
                let edges = EDGES.iter().copied().step_by(7);
                let xs = [0.001f32, 0.5, 1.7, 9.0, 100.0, f32::MAX, f32::INFINITY];
                for x in edges.chain(xs) {
                    let (a, b) = (
                        competing_accepted_weights(&w, x, robots),
                        competing_accepted(&d, x, robots),
                    );
                    let err = (a - b).abs() / fmin(x, f32::MAX);
                    worst = fmax(worst, err);
                    assert!(err <= 2e-6, "case {case} N {robots} x {x}: {a} vs {b}");
                    assert!((0.0..=fmin(x, f32::MAX)).contains(&a));
                    if total == 0 || robots == 1 {
                        assert_eq!(a, 0.0);
                    }
                }
            }
            for bad in [f32::NAN, 0.0, -1.0] {
                assert_eq!(competing_accepted_weights(&w, bad, 16), 0.0);
            }
        }
        assert!(worst > 0.0, "the two paths round differently somewhere");
    }
    use crate::decide::{decide, Choice, Scratch};
    use crate::grid::BINS;
    use crate::problem::{Task, World};

    fn close(a: f32, b: f32, tol: f32) -> bool {
        (a - b).abs() <= tol * b.abs().max(1e-30)
    }

    /// Half the mass at 0 (not taken), half uniform on bin k.
    fn half_at(k: usize) -> Density {
        let mut d = [0.0; BINS];
        d[0] = 0.5;
        d[k] = 0.5;
        d
    }

    #[test]
    fn hand_computed_two_and_three_robots() {
        let k = 30;
        let (lo, hi) = (EDGES[k], EDGES[k + 1]);
        let w = hi - lo;
        let d = half_at(k);
        // N = 2 (n = 1): below bin k F = 1/2, so v(e_k) = e_k/2; across the bin F rises
        // linearly from 1/2 to 1: ∫ = w · (1/2 + 1)/2 = 3w/4; above, F = 1.
        assert!(close(marginal_value(&d, lo, 2), lo / 2.0, 1e-5));
        assert!(close(marginal_value(&d, hi, 2), lo / 2.0 + 0.75 * w, 1e-5));
        let x = 2.0 * hi;
        assert!(close(
            marginal_value(&d, x, 2),
            lo / 2.0 + 0.75 * w + (x - hi),
            1e-5
        ));
        // halfway through the bin: ∫_0^{w/2} (1/2 + y/(2w)) dy = w/4 + w/16 = 5w/16
        let mid = lo + w / 2.0;
        assert!(close(
            marginal_value(&d, mid, 2),
            lo / 2.0 + 5.0 * w / 16.0,
            1e-5
        ));
        // N = 3 (n = 2): e_k/4 below; across the bin w ∫_0^1 ((1 + t)/2)² dt = w · 7/12.
        assert!(close(
            marginal_value(&d, hi, 3),
            lo / 4.0 + 7.0 * w / 12.0,
            1e-5
        ));
        // N = 1: no competitor, full bid
        assert_eq!(marginal_value(&d, 0.7, 1), 0.7);
    }

    #[test]
    fn many_robots_and_bin_zero() {
        // all mass at 0: nobody takes the task, v = x for any N
        let mut d = [0.0; BINS];
        d[0] = 1.0;
        assert!(close(marginal_value(&d, 0.9, 256), 0.9, 1e-6));
        assert!(close(marginal_value(&d, 0.01, 256), 0.01, 1e-6));
        // N = 256, half at 0 and half in bin 10: below bin 10 F^255 = 2^-255 underflows
        // to 0 in f32, inside the bin ∫_0^w ((1 + y/w)/2)^255 dy = w (1 − 2^-256)/128 = w/128
        let d = half_at(10);
        let w = EDGES[11] - EDGES[10];
        assert!(close(marginal_value(&d, EDGES[11], 256), w / 128.0, 1e-4));
        // above bin 10 F = 1: the rest of the bid counts in full, also beyond e_64
        assert!(close(
            marginal_value(&d, 100.0, 256),
            w / 128.0 + 100.0 - EDGES[11],
            1e-5
        ));
    }

    #[test]
    fn no_competition_is_exactly_zero() {
        let mut d = [0.0; BINS];
        d[0] = 1.0;
        for x in [0.001f32, 0.3, 5.0, 1e6] {
            assert_eq!(competing_accepted(&d, x, 256), 0.0);
            assert_eq!(marginal_value(&d, x, 256), x);
        }
        // mass up to bin 10 only: above e_11 F = 1 exactly and ĥ' stops growing
        let mut d = [0.0; BINS];
        d[0] = 0.7;
        d[4] = 0.1;
        d[10] = 0.2;
        let top = competing_accepted(&d, EDGES[11], 16);
        assert!(top > 0.0);
        for x in [EDGES[12], 1.0, 30.0, 1e4] {
            assert_eq!(competing_accepted(&d, x, 16), top);
        }
    }

    #[test]
    fn monotone_and_bounded() {
        let mut d = [0.0f32; BINS];
        for (k, m) in d.iter_mut().enumerate() {
            *m = ((k * 37) % 11) as f32; // uneven, some empty bins
        }
        for robots in [1u32, 2, 16, 256, 100_000] {
            let (mut last_v, mut last_h) = (0.0, 0.0);
            for i in 0..2000 {
                let x = 0.001 * 1.01f32.powi(i);
                // ĥ' is accumulated, so exactly non-decreasing; v = x − ĥ' to a few ulp of x
                let h = competing_accepted(&d, x, robots);
                let v = marginal_value(&d, x, robots);
                assert!(h >= last_h, "N={robots} x={x}: ĥ {h} < {last_h}");
                assert!(
                    v >= last_v - 4.0 * f32::EPSILON * x,
                    "N={robots} x={x}: {v} < {last_v}"
                );
                assert!((0.0..=x).contains(&v) && (0.0..=x).contains(&h));
                (last_v, last_h) = (v, h);
            }
        }
    }

    #[test]
    fn junk_never_panics_and_stays_in_range() {
        let mut junk = [f32::NAN; BINS];
        junk[3] = -1.0;
        junk[5] = f32::INFINITY;
        // no usable mass: no competitor takes the task
        assert_eq!(marginal_value(&junk, 0.3, 16), 0.3);
        assert_eq!(marginal_value(&[0.0; BINS], 0.3, 16), 0.3);
        junk[7] = 1e-40; // subnormal only
        let v = marginal_value(&junk, 0.3, 16);
        assert!((0.0..=0.3).contains(&v));
        let big = [f32::MAX; BINS]; // the sum overflows
        assert_eq!(marginal_value(&big, 0.3, 16), 0.3);
        let d = half_at(20);
        for x in [f32::NAN, -1.0, 0.0, f32::NEG_INFINITY] {
            assert_eq!(marginal_value(&d, x, 16), 0.0);
        }
        let v = marginal_value(&d, f32::INFINITY, 16);
        assert!(v.is_finite() && v > 0.0);
        for robots in [0, 1, u32::MAX] {
            let v = marginal_value(&d, 1.0, robots);
            assert!((0.0..=1.0).contains(&v), "{robots}: {v}");
        }
    }

    #[cfg(feature = "noise-rule")]
    #[test]
    fn noise_is_local_reproducible_and_bounded() {
        let a = Robot {
            x: 10.0,
            y: 20.0,
            capacity: 0.5,
        };
        let b = Robot { x: 10.5, ..a };
        let n = Noise {
            sigma: 0.7,
            seed: 3,
        };
        let fa: [f32; 8] = core::array::from_fn(|j| n.factor(&a, j));
        let fb: [f32; 8] = core::array::from_fn(|j| n.factor(&b, j));
        assert_eq!(fa, core::array::from_fn(|j| n.factor(&a, j)));
        assert_ne!(fa, fb);
        for f in fa.iter().chain(&fb) {
            assert!(*f > 0.0 && *f <= 1.0);
        }
        assert_eq!(Noise::NONE.factor(&a, 5), 1.0);
        assert!(Noise {
            sigma: f32::NAN,
            seed: 0
        }
        .check()
        .is_err());
        assert!(Noise {
            sigma: -1.0,
            seed: 0
        }
        .check()
        .is_err());
        // the draws look standard normal: mean ≈ 0, variance ≈ 1 over 20 000 draws
        let key = robot_seed(1, &a);
        let (mut s, mut s2) = (0.0f64, 0.0f64);
        for j in 0..20_000u64 {
            let z = f64::from(normal_draw(key, j));
            s += z;
            s2 += z * z;
        }
        let mean = s / 20_000.0;
        let var = s2 / 20_000.0 - mean * mean;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
    }

    /// Serves one fixed density for every task.
    struct Fixed(Density);
    impl DensitySource for Fixed {
        fn prepare(&mut self, _scn: &Scenario<'_>) -> Result<()> {
            Ok(())
        }
        fn density(&self, _scn: &Scenario<'_>, _j: usize, out: &mut Density) {
            *out = self.0;
        }
    }

    #[test]
    fn jitter_scales_only_positive_estimates() {
        let tasks = [Task {
            x: 30.0,
            y: 0.0,
            reward: 10.0,
        }];
        let world = World {
            width: 300.0,
            height: 200.0,
            robots: 16,
            eps: 0.5,
        };
        let scn = Scenario::new(&tasks, world).unwrap();
        let me = Robot {
            x: 0.0,
            y: 0.0,
            capacity: 0.5,
        };
        struct Const(f32);
        impl CompetitionModel for Const {
            fn prepare(&mut self, _scn: &Scenario<'_>) -> Result<()> {
                Ok(())
            }
            fn competing_bid(&self, _s: &Scenario<'_>, _j: usize, _r: &Robot, _b: f32) -> f32 {
                self.0
            }
        }
        let j = |h: f32, sigma: f32| Jitter {
            inner: Const(h),
            sigma,
            seed: 9,
        };
        // ĥ = 0, NaN and σ = 0 pass through; a positive ĥ is scaled by e^{σz}, |z| ≤ 3
        assert_eq!(j(0.0, 0.5).competing_bid(&scn, 0, &me, 0.3), 0.0);
        assert!(j(f32::NAN, 0.5).competing_bid(&scn, 0, &me, 0.3).is_nan());
        assert_eq!(j(0.1, 0.0).competing_bid(&scn, 0, &me, 0.3), 0.1);
        let h = j(0.1, 0.5).competing_bid(&scn, 0, &me, 0.3);
        assert!(h != 0.1 && h >= 0.1 * (-1.5f32).exp() && h <= 0.1 * 1.5f32.exp());
        // reproducible, and a different stream from Noise with the same seed
        assert_eq!(h, j(0.1, 0.5).competing_bid(&scn, 0, &me, 0.3));
        let mut bad = j(0.1, f32::NAN);
        assert_eq!(bad.prepare(&scn), Err(Error::InvalidParameter));
    }

    #[test]
    fn decide_uses_marginal_values() {
        // ℓ = sqrt(60000/16) = 61.237, R̄ = 10: to_normalised = 6.1237.
        let tasks = [
            Task {
                x: 30.0,
                y: 0.0,
                reward: 10.0,
            },
            Task {
                x: 0.0,
                y: 40.0,
                reward: 10.0,
            },
        ];
        let world = World {
            width: 300.0,
            height: 200.0,
            robots: 16,
            eps: 0.5,
        };
        let scn = Scenario::new(&tasks, world).unwrap();
        let me = Robot {
            x: 0.0,
            y: 0.0,
            capacity: 0.5,
        };
        let d = half_at(25);
        let mut model = MarginalValue::new(Fixed(d));
        let (mut scratch, mut out) = (Scratch::<2>::new(), Choice::<2>::new());
        decide(&scn, &me, &mut model, &mut scratch, &mut out).unwrap();
        let k = scn.to_normalised();
        for j in 0..2 {
            let b = scratch.bids()[j];
            let want = marginal_value(&d, b * k, 16) / k;
            assert!(close(scratch.values()[j], want, 1e-4), "task {j}");
            assert!(want < b);
        }
        // junk noise is refused at prepare
        let mut bad = MarginalValue {
            source: Fixed(d),
            noise: Noise {
                sigma: f32::INFINITY,
                seed: 0,
            },
        };
        assert_eq!(
            decide(&scn, &me, &mut bad, &mut scratch, &mut out),
            Err(Error::InvalidParameter)
        );
    }
}
