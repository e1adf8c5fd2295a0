//! CDF, tail mass, coverage probability and the hard and soft quantile of a binned density
//! (SPEC.md §3).
//!
//! # Method
//! A density is read as B = 64 masses `m_k`; masses that are NaN, ±∞ or negative count as 0
//! and the rest are normalised by their sum S, `p_k = m_k / S` (a density that sums to 1 is
//! unchanged up to rounding). Inside bin k the mass is spread uniformly in ln b', so
//!
//! - the CDF is `F(e_k) = F_k = Σ_{i<k} p_i` at the edges (F(e_0) = 0, F(e_64) = 1) and linear
//!   in ln b' inside a bin: `F(x) = F_k + p_k · (ln x − ln e_k) / Δ_k`, `Δ_k = ln e_{k+1} −
//!   ln e_k`; `F(x) = 0` for x ≤ e_0 and 1 for x ≥ e_64;
//! - the tail is `1 − F(x)` and the coverage probability of a robot whose normalised bid is x
//!   is `q̂ = exp(−(N − 1) · tail(x))`;
//! - the hard quantile is the generalised inverse `Q(q) = min{x : F(x) ≥ q}` for q ∈ (0, 1],
//!   and `Q(0)` is the lower edge of the lowest non-empty bin (the limit q → 0⁺), so `Q` is
//!   non-decreasing and left-continuous on [0, 1], exactly the inverse of F where F increases,
//!   and jumps only across empty interior bins. In ln units it is
//!   `ln Q(q) = ln e_a + Σ_{k=a..z} Δ_k · u_k(q)`, a and z the lowest and highest non-empty
//!   bins, `u_k = clamp((q − F_k) / p_k, 0, 1)` (for an empty bin the step `[q > F_k]`).
//!
//! # Soft quantile (training; SPEC.md leaves the form open, this is ours)
//! Each `u_k` is replaced by its expectation under a logistic perturbation of the level,
//! `s_k(q) = E[u_k(q + γL)]`, L standard logistic (density σ'(t)), which in closed form is
//! `s_k = γ · (softplus((q − F_k)/γ) − softplus((q − F_{k+1})/γ)) / p_k` (for an empty or
//! nearly empty bin, `p_k < γ/100`, the limit `σ((q − F_k − p_k/2)/γ)`, error ≤ 5·10⁻⁷). So
//! `ln Q_γ(q) = E[ln Q(q + γL)]`, with Q extended by its end values outside [0, 1]: a
//! smooth, non-decreasing function of q and of every mass, with the temperature γ in
//! probability units. We read the paper's γ = 0.08 as this γ.
//!
//! **Error bound.** For every q ∈ [0, 1], δ > 0:
//! `|ln Q_γ(q) − ln Q(q)| ≤ 2 ln 2 · γ · Λ_δ(q) + 2 · ln(e_{z+1}/e_a) · e^{−δ/γ}`,
//! where `Λ_δ(q) = max Δ_k / p_k` over the bins whose interval `[F_k, F_{k+1}]` meets
//! `[q − δ, q + δ]` (the slope of ln Q there; ∞ if one of them is an empty interior bin, where Q
//! jumps). Hence `Q_γ(q) → Q(q)` as γ → 0 at every q where Q is continuous, including q = 0
//! and q = 1; at a jump it tends to the geometric midpoint of the two sides.
//! (Proof: `E[|γL|] = 2 ln 2 · γ`, `P(|γL| > δ) ≤ 2e^{−δ/γ}`, and ln Q varies by at most
//! `ln(e_{z+1}/e_a) ≤ ln 3200` in total.)
//!
//! # Degenerate densities
//! A density without usable mass (all entries 0, negative or not finite, or a sum that
//! overflows) is read as "no competitor bids above e_0": F(x) = 1 for x > e_0, tail 0,
//! q̂ = 1, Q(q) = e_0 (so ĥ = 0). Every function here returns a finite value in its range for
//! every input, NaN included.
//!
//! # Cost and accuracy
//! O(B) per call (two passes over the bins), f32 through `libm`, no state. The CDF and the hard
//! quantile are each other's inverse to a few f32 ulps of the probability, i.e. to
//! `|Δ ln x| ≲ Δ_k · 4·2⁻²⁴ / p_k` (measured in the tests).

use crate::error::{Error, Result};
use crate::float::{max, min};
use crate::grid::{bin_of, mass, Density, BINS, EDGE_MAX, EDGE_MIN, LN_EDGES};
use crate::problem::Scenario;

/// Bins below `γ · TINY_BIN` of probability use the derivative form of the soft clamp.
const TINY_BIN: f32 = 1e-2;

#[inline]
fn ln_edge(k: usize) -> f32 {
    LN_EDGES.get(k).copied().unwrap_or(0.0)
}

/// `1 / S`, S the sum of the usable masses; `None` if there is no usable mass.
fn inv_total(d: &Density) -> Option<f32> {
    let s = d.iter().fold(0.0f32, |s, &m| s + mass(m));
    let inv = 1.0 / s;
    if s > 0.0 && s.is_finite() && inv.is_finite() {
        Some(inv)
    } else {
        None
    }
}

/// ln x at fraction `u` ∈ [0, 1] of bin k, kept inside [ln e_k, ln e_{k+1}] so that the result
/// is monotone across bins.
#[inline]
fn ln_in_bin(k: usize, u: f32) -> f32 {
    let (lo, hi) = (ln_edge(k), ln_edge(k + 1));
    // max/min rather than clamp: no precondition on the bounds, so no panic path
    min(max(lo + (hi - lo) * u, lo), hi)
}

/// P(b' ≤ x) for one competitor (SPEC.md §3): cumulative sums at the edges, linear in ln b'
/// inside a bin. Non-decreasing in x, in [0, 1]; NaN gives 0.
///
/// # Examples
/// ```
/// use formica_core::{grid::EDGES, quantile::cdf};
/// let mut d = [0.0f32; 64];
/// d[10] = 0.25;
/// d[20] = 0.75;
/// assert_eq!(cdf(&d, EDGES[10]), 0.0);
/// assert_eq!(cdf(&d, EDGES[11]), 0.25);
/// // halfway through bin 20 in ln b': 0.25 + 0.75 / 2
/// let mid = (EDGES[20] * EDGES[21]).sqrt();
/// assert!((cdf(&d, mid) - 0.625).abs() < 1e-5);
/// assert_eq!(cdf(&d, 100.0), 1.0);
/// ```
pub fn cdf(d: &Density, x: f32) -> f32 {
    let lower = x.is_nan() || x <= EDGE_MIN;
    let Some(inv) = inv_total(d) else {
        return if lower { 0.0 } else { 1.0 };
    };
    if lower {
        return 0.0;
    }
    if x >= EDGE_MAX {
        return 1.0;
    }
    let k = bin_of(x);
    let below = d.iter().take(k).fold(0.0f32, |f, &m| f + mass(m) * inv);
    let p = mass(d.get(k).copied().unwrap_or(0.0)) * inv;
    let (lo, hi) = (ln_edge(k), ln_edge(k + 1));
    let u = ((libm::logf(x) - lo) / (hi - lo)).clamp(0.0, 1.0);
    (below + p * u).clamp(0.0, 1.0)
}

/// Tail mass P(b' > x) = 1 − F(x), in [0, 1].
pub fn tail(d: &Density, x: f32) -> f32 {
    (1.0 - cdf(d, x)).clamp(0.0, 1.0)
}

/// Coverage probability q̂ = exp(−(N − 1) · tail(x)) (SPEC.md §3): the chance that none of
/// the N − 1 competitors, each drawn from `d`, outbids a normalised bid `x`. In [0, 1]; 1 for
/// `robots ≤ 1`.
///
/// # Examples
/// ```
/// use formica_core::quantile::coverage_probability;
/// let mut d = [0.0f32; 64];
/// d[0] = 0.5;
/// d[63] = 0.5;
/// // x = 1 lies between the two masses: tail 0.5, so q̂ = exp(−15 · 0.5) with N = 16
/// let q = coverage_probability(&d, 1.0, 16);
/// assert!((q - (-7.5f32).exp()).abs() < 1e-7);
/// ```
pub fn coverage_probability(d: &Density, x: f32, robots: u32) -> f32 {
    let others = robots.saturating_sub(1) as f32;
    libm::expf(-others * tail(d, x)).clamp(0.0, 1.0)
}

/// ln of the hard quantile at level `q` ∈ [0, 1] of a density with usable mass.
fn ln_quantile(d: &Density, inv: f32, q: f32) -> f32 {
    let mut below = 0.0f32;
    let mut top = BINS;
    for (k, &m) in d.iter().enumerate() {
        let p = mass(m) * inv;
        if p > 0.0 {
            let above = below + p;
            if q <= above {
                return ln_in_bin(k, ((q - below) / p).clamp(0.0, 1.0));
            }
            top = k + 1;
        }
        below += p;
    }
    // q above the accumulated total (it falls short of 1 by rounding): the top of the support.
    ln_edge(top)
}

#[inline]
fn level(q: f32) -> f32 {
    if q.is_nan() {
        0.0
    } else {
        q.clamp(0.0, 1.0)
    }
}

/// Hard quantile in normalised units: `min{x : F(x) ≥ q}`, q clamped to [0, 1] (NaN → 0); see
/// the module header for q = 0 and degenerate densities. Non-decreasing in q, in
/// [e_0, e_64].
///
/// # Examples
/// ```
/// use formica_core::{grid::EDGES, quantile::quantile};
/// let mut d = [0.0f32; 64];
/// d[10] = 0.25;
/// d[20] = 0.75;
/// assert!((quantile(&d, 0.0) - EDGES[10]).abs() < 1e-6); // the bottom of the support
/// // F is flat at 0.25 from e_11 to e_20: the smallest x is e_11
/// assert!((quantile(&d, 0.25) - EDGES[11]).abs() < 1e-6);
/// assert!((quantile(&d, 1.0) - EDGES[21]).abs() < 1e-5);
/// ```
pub fn quantile(d: &Density, q: f32) -> f32 {
    match inv_total(d) {
        Some(inv) => libm::expf(ln_quantile(d, inv, level(q))),
        None => EDGE_MIN,
    }
}

/// Integer bin weights: the density `w_k / Σ w` (u16, so the sum of 64 stays below 2^22 and
/// every partial sum is exact in u32 and in f32). The quantised model's head gives its
/// softmax weights `2^(l_k − max)` in Q0.15 this way ([`crate::DensitySource::quantile_of`]).
pub type BinWeights = [u16; BINS];

/// The hard [`quantile`] at level `q` of the density `w_k / Σ w`, in normalised units, with
/// the cumulative masses exact: the bin is the first non-empty one whose cumulative weight
/// reaches `t = q · Σ w` (one f32 rounding; as integers, `≥ ⌈t⌉`), and inside it `u = (t −
/// below) / w_k` (one rounding), read in ln b' as [`quantile`] does. The same quantile as
/// [`quantile`] of the normalised f32 masses up to the latter's rounding of every `p_k` and
/// of its running sum (a few f32 ulps of probability); no array of f32 masses is formed.
/// No weight at all gives `e_0`, as a density without usable mass.
///
/// # Examples
/// ```
/// use formica_core::{grid::EDGES, quantile::{quantile, quantile_of_weights}};
/// let (mut w, mut d) = ([0u16; 64], [0.0f32; 64]);
/// (w[10], w[20]) = (1, 3);
/// (d[10], d[20]) = (0.25, 0.75);
/// // F is flat at 1/4 from e_11 to e_20: the smallest x is e_11
/// assert!((quantile_of_weights(&w, 0.25) / EDGES[11] - 1.0).abs() < 1e-6);
/// assert!((quantile_of_weights(&w, 0.7) / quantile(&d, 0.7) - 1.0).abs() < 1e-6);
/// assert_eq!(quantile_of_weights(&[0; 64], 0.7), EDGES[0]);
/// ```
pub fn quantile_of_weights(w: &BinWeights, q: f32) -> f32 {
    let total = w.iter().fold(0u32, |s, &wk| s + u32::from(wk));
    if total == 0 {
        return EDGE_MIN;
    }
    let t = level(q) * total as f32;
    // ⌈t⌉ (t ≥ 0 below 2^22: the truncation is exact, and so is the u32 → f32 conversion)
    let floor = t as u32;
    let need = if (floor as f32) < t { floor + 1 } else { floor };
    let mut below = 0u32;
    let mut top = BINS;
    for (k, &wk) in w.iter().enumerate() {
        if wk > 0 {
            let above = below + u32::from(wk);
            if above >= need {
                let u = ((t - below as f32) / f32::from(wk)).clamp(0.0, 1.0);
                return libm::expf(ln_in_bin(k, u));
            }
            below = above;
            top = k + 1;
        }
    }
    // unreachable for q ≤ 1 (⌈q · Σ w⌉ ≤ Σ w); kept total
    libm::expf(ln_edge(top))
}

/// `softplus(x) − max(x, 0) = ln(1 + e^{−|x|})`, in [0, ln 2], stable for all x.
#[inline]
fn softplus_excess(x: f32) -> f32 {
    libm::log1pf(libm::expf(-libm::fabsf(x)))
}

#[inline]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-x))
}

/// Soft quantile with temperature `gamma` (probability units), in normalised units: the
/// logistic smoothing of the hard [`quantile`] in ln b' described in the module header, with
/// its error bound. `gamma` that is not finite and positive gives the hard quantile.
/// Non-decreasing in q, in [e_0, e_64].
///
/// # Examples
/// ```
/// use formica_core::quantile::{quantile, soft_quantile};
/// let d = [1.0f32 / 64.0; 64]; // uniform in ln b': Q(q) = 0.02 · 3200^q
/// let hard = quantile(&d, 0.7);
/// assert!((hard / (0.02 * 3200f32.powf(0.7)) - 1.0).abs() < 1e-4);
/// // slope of ln Q is ln 3200 ≈ 8.07 everywhere: error ≤ 2 ln 2 · γ · 8.07 ≈ 1.1e-4 at γ = 1e-5
/// let soft = soft_quantile(&d, 0.7, 1e-5);
/// assert!((soft.ln() - hard.ln()).abs() < 2e-4);
/// ```
pub fn soft_quantile(d: &Density, q: f32, gamma: f32) -> f32 {
    if !(gamma.is_finite() && gamma > 0.0) {
        return quantile(d, q);
    }
    let Some(inv) = inv_total(d) else {
        return EDGE_MIN;
    };
    let q = level(q);
    // support: lowest non-empty bin a, highest z
    let occupied = |k: &usize| d.get(*k).is_some_and(|&m| mass(m) > 0.0);
    let a = (0..BINS).find(occupied).unwrap_or(0);
    let z = (0..BINS).rev().find(occupied).unwrap_or(BINS - 1);
    // ln Q_γ = ln Q + Σ_k Δ_k (s_k − u_k): only the smooth corrections are summed, so the
    // result tends to the hard quantile bit for bit as the corrections vanish.
    let mut correction = 0.0f32;
    let mut below = 0.0f32;
    for (k, &m) in d.iter().enumerate() {
        let p = mass(m) * inv;
        if (a..=z).contains(&k) {
            let zk = q - below;
            let delta = ln_edge(k + 1) - ln_edge(k);
            let ds = if p >= TINY_BIN * gamma {
                // γ(sp(z/γ) − sp((z−p)/γ))/p − clamp(z, 0, p)/p
                gamma * (softplus_excess(zk / gamma) - softplus_excess((zk - p) / gamma)) / p
            } else {
                let hard = if p > 0.0 {
                    (zk / p).clamp(0.0, 1.0)
                } else if zk > 0.0 {
                    1.0
                } else {
                    0.0
                };
                sigmoid((zk - 0.5 * p) / gamma) - hard
            };
            correction += delta * ds.clamp(-1.0, 1.0);
        }
        below += p;
    }
    let ln = (ln_quantile(d, inv, q) + correction)
        .max(ln_edge(a))
        .min(ln_edge(z + 1));
    libm::expf(ln)
}

/// The paper's competing-bid rule: ĥ'_j = Q_j(q_h) − Δb', clamped at 0 (SPEC.md §3).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct QuantileRule {
    /// Quantile level q_h ∈ [0, 1].
    pub level: f32,
    /// Subtractive tempering Δb' (normalised units, finite).
    pub shift: f32,
}

impl QuantileRule {
    /// The paper's values: q_h = 0.70, Δb' = 1.6.
    pub const PAPER: Self = Self {
        level: 0.70,
        shift: 1.6,
    };

    /// Checks the rule: a finite level in [0, 1] and a finite shift.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] otherwise.
    pub fn check(&self) -> Result<()> {
        if (0.0..=1.0).contains(&self.level) && self.shift.is_finite() {
            Ok(())
        } else {
            Err(Error::InvalidParameter)
        }
    }

    /// ĥ' in normalised units: `max(0, Q(q_h) − Δb')` (a NaN shift gives 0).
    pub fn competing_normalised(&self, d: &Density) -> f32 {
        positive_part(quantile(d, self.level) - self.shift)
    }

    /// ĥ' from the [`soft_quantile`] with temperature `gamma` (training): `max(0, Q_γ(q_h) −
    /// Δb')`.
    pub fn competing_normalised_soft(&self, d: &Density, gamma: f32) -> f32 {
        positive_part(soft_quantile(d, self.level, gamma) - self.shift)
    }

    /// ĥ in bid units: `max(0, Q(q_h) − Δb') · R̄ / ℓ`.
    pub fn competing_bid(&self, scn: &Scenario<'_>, d: &Density) -> f32 {
        self.competing_normalised(d) / scn.to_normalised()
    }

    /// [`Self::competing_bid`] given the quantile `Q(q_h)` itself (normalised units), as a
    /// source's [`crate::DensitySource::quantile_of`] gives it: `max(0, q − Δb') · R̄ / ℓ`.
    pub fn competing_bid_at(&self, scn: &Scenario<'_>, quantile: f32) -> f32 {
        positive_part(quantile - self.shift) / scn.to_normalised()
    }
}

#[inline]
fn positive_part(h: f32) -> f32 {
    if h > 0.0 {
        h
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::EDGES;

    fn two_bins() -> Density {
        let mut d = [0.0f32; BINS];
        d[10] = 0.25;
        d[20] = 0.75;
        d
    }

    /// The f64 quantile of integer weights (the definition, exact sums) and the bin it lies
    /// in; `None` for no weight.
    fn weights_quantile_f64(w: &BinWeights, q: f64) -> Option<(f64, usize)> {
        let total: f64 = w.iter().map(|&v| f64::from(v)).sum();
        if total == 0.0 {
            return None;
        }
        let t = q.clamp(0.0, 1.0) * total;
        let mut below = 0.0;
        for (k, &v) in w.iter().enumerate() {
            let v = f64::from(v);
            if v > 0.0 && below + v >= t {
                let u = ((t - below) / v).clamp(0.0, 1.0);
                let (lo, hi) = (f64::from(LN_EDGES[k]), f64::from(LN_EDGES[k + 1]));
                return Some((lo + (hi - lo) * u, k));
            }
            below += v;
        }
        None
    }

    #[test]
    fn quantile_of_weights_against_the_f64_definition() {
        let mut next = crate::fixed::tests::splitmix(11);
        let mut checked = 0;
        for case in 0..2000 {
            // dense, sparse and one-bin weight vectors, up to the model's 2^15 per bin
            let mut w = [0u16; BINS];
            for v in w.iter_mut() {
                let r = next();
                *v = match case % 3 {
                    0 => (r % 32769) as u16,
                    1 if r.is_multiple_of(5) => (r >> 8) as u16 % 32769,
                    2 if r.is_multiple_of(37) => 1 + (r >> 8) as u16 % 64,
                    _ => 0,
                };
            }
            let total: u32 = w.iter().map(|&v| u32::from(v)).sum();
            for i in 0..=20 {
                let q = if i == 20 {
                    (next() >> 40) as f32 / (1u64 << 24) as f32
                } else {
                    i as f32 / 19.0
                };
                let got = quantile_of_weights(&w, q);
                let Some((want, k)) = weights_quantile_f64(&w, f64::from(q)) else {
                    assert_eq!(got, EDGE_MIN);
                    continue;
                };
                // at a cumulative weight (to the rounding of t) Q may jump across empty
                // bins: either side is right there, the ends and monotonicity are checked below
                let t = f64::from(q) * f64::from(total);
                let near = w.iter().scan(0u32, |c, &v| {
                    *c += u32::from(v);
                    Some(*c)
                });
                if near
                    .into_iter()
                    .any(|c| (f64::from(c) - t).abs() <= f64::from(total) * 2f64.powi(-23))
                {
                    continue;
                }
                // t = q · Σw rounds once in f32 (≤ 2^-24 relative), u once more: the error in
                // ln b' is the bin's width times that error over the bin's weight, plus the
                // f32 rounding of the interpolation and of expf
                let width = f64::from(LN_EDGES[k + 1] - LN_EDGES[k]);
                let tol =
                    width * (f64::from(total) * 2f64.powi(-23) + 1e-6) / f64::from(w[k]) + 2e-6;
                let err = (f64::from(got).ln() - want).abs();
                assert!(
                    err <= tol,
                    "case {case} q {q}: {got} vs {} (k {k})",
                    want.exp()
                );
                checked += 1;
            }
            // the ends: q = 0 is the lowest non-empty bin's lower edge, q = 1 the highest's
            // upper edge; monotone in q
            if let (Some(a), Some(z)) = (
                w.iter().position(|&v| v > 0),
                w.iter().rposition(|&v| v > 0),
            ) {
                // (exp of ln e_k: within an ulp or two of e_k)
                assert!((quantile_of_weights(&w, 0.0) / EDGES[a] - 1.0).abs() < 3e-7);
                assert!((quantile_of_weights(&w, 1.0) / EDGES[z + 1] - 1.0).abs() < 3e-7);
                assert_eq!(
                    quantile_of_weights(&w, f32::NAN),
                    quantile_of_weights(&w, 0.0)
                );
            }
            let mut last = 0.0f32;
            for i in 0..=64 {
                let v = quantile_of_weights(&w, i as f32 / 64.0);
                assert!(v >= last, "case {case}: not monotone at {i}");
                last = v;
            }
        }
        assert!(checked > 30_000);
    }

    #[test]
    fn quantile_of_weights_matches_the_f32_quantile_of_the_masses() {
        // what the parity of the quantised model with the float one rests on: the same
        // quantile as the normalised f32 density, up to that path's rounding
        let mut next = crate::fixed::tests::splitmix(12);
        for _ in 0..2000 {
            let w: BinWeights = core::array::from_fn(|_| (next() % 32769) as u16);
            let total: u32 = w.iter().map(|&v| u32::from(v)).sum();
            let d: Density = core::array::from_fn(|k| f32::from(w[k]) / total as f32);
            for q in [0.1f32, 0.3, 0.5, 0.7, 0.9] {
                let (a, b) = (quantile_of_weights(&w, q), quantile(&d, q));
                assert!((a / b - 1.0).abs() < 2e-4, "q {q}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn cdf_by_hand() {
        let d = two_bins();
        // F is 0 up to e_10, rises linearly in ln b' to 0.25 at e_11, flat to e_20, then to 1.
        assert_eq!(cdf(&d, 0.01), 0.0);
        assert_eq!(cdf(&d, EDGES[5]), 0.0);
        let quarter = libm::expf(0.75 * LN_EDGES[10] + 0.25 * LN_EDGES[11]);
        assert!((cdf(&d, quarter) - 0.0625).abs() < 1e-6); // 0.25 · 1/4
        assert!((cdf(&d, EDGES[15]) - 0.25).abs() < 1e-7);
        assert!((cdf(&d, EDGES[20]) - 0.25).abs() < 1e-6);
        assert_eq!(cdf(&d, EDGES[21]), 1.0);
        assert_eq!(cdf(&d, 64.0), 1.0);
        assert_eq!(cdf(&d, f32::INFINITY), 1.0);
        assert_eq!(cdf(&d, f32::NAN), 0.0);
        assert_eq!(tail(&d, EDGES[15]), 0.75);
    }

    #[test]
    fn unnormalised_and_dirty_masses() {
        // masses 1 and 3 (sum 4) plus junk read as 0.25 / 0.75
        let mut d = [0.0f32; BINS];
        d[10] = 1.0;
        d[20] = 3.0;
        d[30] = f32::NAN;
        d[31] = -2.0;
        d[40] = f32::INFINITY;
        let clean = two_bins();
        for x in [0.03f32, 0.1, EDGES[10] * 1.05, 0.5, EDGES[20] * 1.1, 5.0] {
            assert!((cdf(&d, x) - cdf(&clean, x)).abs() < 1e-6, "x = {x}");
        }
        for q in [0.0f32, 0.1, 0.25, 0.3, 0.9, 1.0] {
            assert!(
                (quantile(&d, q) - quantile(&clean, q)).abs() < 1e-5,
                "q = {q}"
            );
        }
    }

    #[test]
    fn degenerate_density() {
        for d in [
            [0.0f32; BINS],
            [f32::NAN; BINS],
            [-1.0; BINS],
            [f32::MAX; BINS],
        ] {
            assert_eq!(cdf(&d, 0.01), 0.0);
            assert_eq!(cdf(&d, 1.0), 1.0);
            assert_eq!(tail(&d, 1.0), 0.0);
            assert_eq!(coverage_probability(&d, 1.0, 16), 1.0);
            assert_eq!(quantile(&d, 0.7), EDGE_MIN);
            assert_eq!(soft_quantile(&d, 0.7, 0.08), EDGE_MIN);
            assert_eq!(QuantileRule::PAPER.competing_normalised(&d), 0.0);
        }
    }

    #[test]
    fn quantile_by_hand() {
        let d = two_bins();
        assert!((quantile(&d, 0.0) - EDGES[10]).abs() <= 1e-6);
        // q = 0.125 is halfway through bin 10 in ln b': the geometric mean of its edges
        let mid10 = libm::sqrtf(EDGES[10] * EDGES[11]);
        assert!((quantile(&d, 0.125) / mid10 - 1.0).abs() < 1e-6);
        // the flat of F at 0.25: the smallest x is e_11; just above it Q jumps to e_20
        assert!((quantile(&d, 0.25) / EDGES[11] - 1.0).abs() < 1e-6);
        assert!((quantile(&d, 0.250_001) / EDGES[20] - 1.0).abs() < 1e-5);
        // q = 0.625 = 0.25 + 0.75 / 2: the geometric middle of bin 20
        let mid20 = libm::sqrtf(EDGES[20] * EDGES[21]);
        assert!((quantile(&d, 0.625) / mid20 - 1.0).abs() < 1e-6);
        assert!((quantile(&d, 1.0) / EDGES[21] - 1.0).abs() < 1e-6);
        // out-of-range levels are clamped
        assert_eq!(quantile(&d, -1.0), quantile(&d, 0.0));
        assert_eq!(quantile(&d, 2.0), quantile(&d, 1.0));
        assert_eq!(quantile(&d, f32::NAN), quantile(&d, 0.0));
    }

    #[test]
    fn soft_at_a_jump_tends_to_the_geometric_midpoint() {
        // at q = 0.25 Q jumps from e_11 to e_20; the logistic is symmetric, so the soft
        // quantile tends to sqrt(e_11 · e_20) there.
        let d = two_bins();
        let mid = libm::sqrtf(EDGES[11] * EDGES[20]);
        let s = soft_quantile(&d, 0.25, 1e-6);
        assert!((s / mid - 1.0).abs() < 1e-3, "{s} vs {mid}");
    }

    #[test]
    fn soft_quantile_at_the_ends_of_the_support() {
        // Q is continuous at q = 0 and 1 (extended by its end values), so soft → hard there.
        let d = two_bins();
        for q in [0.0f32, 1.0] {
            let (h, s) = (quantile(&d, q), soft_quantile(&d, q, 1e-6));
            // slope of ln Q at the ends: Δ / 0.25 and Δ / 0.75 ≤ 0.51; bound 2 ln 2 · 1e-6 · 0.51
            assert!(
                (libm::logf(s) - libm::logf(h)).abs() < 1e-5,
                "q = {q}: {s} vs {h}"
            );
        }
    }

    #[test]
    fn soft_with_bad_gamma_is_hard() {
        let d = two_bins();
        for g in [0.0f32, -1.0, f32::NAN, f32::INFINITY] {
            assert_eq!(soft_quantile(&d, 0.6, g), quantile(&d, 0.6));
        }
    }

    #[test]
    fn rule_by_hand() {
        let d = two_bins();
        let rule = QuantileRule {
            level: 0.625,
            shift: 0.1,
        };
        assert_eq!(rule.check(), Ok(()));
        let mid20 = libm::sqrtf(EDGES[20] * EDGES[21]);
        assert!((rule.competing_normalised(&d) - (mid20 - 0.1)).abs() < 1e-5);
        // a shift above the quantile clamps at 0
        let big = QuantileRule {
            level: 0.625,
            shift: 100.0,
        };
        assert_eq!(big.competing_normalised(&d), 0.0);
        assert_eq!(big.competing_normalised_soft(&d, 0.08), 0.0);
        for bad in [
            QuantileRule {
                level: 1.5,
                shift: 1.0,
            },
            QuantileRule {
                level: -0.1,
                shift: 1.0,
            },
            QuantileRule {
                level: f32::NAN,
                shift: 1.0,
            },
            QuantileRule {
                level: 0.5,
                shift: f32::INFINITY,
            },
            QuantileRule {
                level: 0.5,
                shift: f32::NAN,
            },
        ] {
            assert_eq!(bad.check(), Err(Error::InvalidParameter));
        }
        assert_eq!(QuantileRule::PAPER.check(), Ok(()));
    }
}
