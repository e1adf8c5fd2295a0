//! CDF, tail mass, coverage probability and the hard and soft quantile of a binned density
//! (SPEC.md §3).
//!
//! The CDF is known at the edges by cumulative sum (F(e_0) = 0, F(e_{k+1}) = Σ_{i≤k} m_i) and
//! interpolated linearly in ln b' inside a bin. The hard quantile inverts that piecewise
//! linear map: `ln Q(q) = ln e_0 + Σ_k Δ_k · u_k` with `Δ_k = ln e_{k+1} − ln e_k` and
//! `u_k = clamp(q − F_k, 0, m_k) / m_k`, the share of bin k below level q.
//!
//! Soft quantile (training; SPEC.md leaves the form open, this is ours): the clamp is
//! smoothed, `clamp(z, 0, m) ≈ γ·softplus(z/γ) − γ·softplus((z − m)/γ)`, with temperature γ
//! in probability units; it tends to the hard quantile as γ → 0 (error ≤ 2γ·ln 2 / m_k per
//! bin) and for an empty bin becomes `σ(z/γ)`. We read the paper's γ = 0.08 as this γ.
//!
//! Cost: O(B) per call. All f32, through `libm`.

use crate::grid::{Density, BINS, EDGES, LN_EDGES};
use crate::problem::Scenario;

fn ln_edge(k: usize) -> f32 {
    LN_EDGES.get(k).copied().unwrap_or(0.0)
}

/// P(b' ≤ x) for one competitor.
pub fn cdf(d: &Density, x: f32) -> f32 {
    if !(x > EDGES[0]) {
        return 0.0;
    }
    if x >= EDGES[BINS] {
        return 1.0;
    }
    let lx = libm::logf(x);
    let mut below = 0.0f32;
    for (k, &m) in d.iter().enumerate() {
        let (lo, hi) = (ln_edge(k), ln_edge(k + 1));
        if lx < hi {
            return below + m * (lx - lo) / (hi - lo);
        }
        below += m;
    }
    below.min(1.0)
}

/// Tail mass P(b' > x) = 1 − F(x), clamped to [0, 1].
pub fn tail(d: &Density, x: f32) -> f32 {
    let t = 1.0 - cdf(d, x);
    t.clamp(0.0, 1.0)
}

/// Coverage probability q̂ = exp(−(N − 1) · tail(x)): the chance that none of the N − 1
/// competitors outbids a normalised bid `x`.
pub fn coverage_probability(d: &Density, x: f32, robots: u32) -> f32 {
    let others = robots.saturating_sub(1) as f32;
    libm::expf(-others * tail(d, x))
}

/// Hard quantile in normalised units: the smallest x with F(x) = q (q clamped to [0, 1]).
pub fn quantile(d: &Density, q: f32) -> f32 {
    let q = if q.is_nan() { 0.0 } else { q.clamp(0.0, 1.0) };
    let mut below = 0.0f32;
    let mut ln_q = ln_edge(0);
    for (k, &m) in d.iter().enumerate() {
        let delta = ln_edge(k + 1) - ln_edge(k);
        if m > 0.0 {
            let u = ((q - below) / m).clamp(0.0, 1.0);
            ln_q += delta * u;
            if q <= below + m {
                break;
            }
        } else if q > below {
            ln_q += delta;
        }
        below += m;
    }
    libm::expf(ln_q)
}

fn softplus(z: f32) -> f32 {
    // log(1 + e^z), stable for large |z|.
    if z > 20.0 {
        z
    } else if z < -20.0 {
        libm::expf(z)
    } else {
        libm::log1pf(libm::expf(z))
    }
}

fn sigmoid(z: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-z))
}

/// Soft quantile with temperature `gamma` > 0 (probability units), in normalised units.
/// `gamma ≤ 0` gives the hard [`quantile`].
pub fn soft_quantile(d: &Density, q: f32, gamma: f32) -> f32 {
    if !(gamma > 0.0) {
        return quantile(d, q);
    }
    let mut below = 0.0f32;
    let mut ln_q = ln_edge(0);
    for (k, &m) in d.iter().enumerate() {
        let delta = ln_edge(k + 1) - ln_edge(k);
        let z = q - below;
        let u = if m > 1e-6 {
            gamma * (softplus(z / gamma) - softplus((z - m) / gamma)) / m
        } else {
            sigmoid(z / gamma)
        };
        ln_q += delta * u;
        below += m;
    }
    libm::expf(ln_q)
}

/// The paper's competing-bid rule: ĥ'_j = Q_j(q_h) − Δb', clamped at 0 (SPEC.md §3).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct QuantileRule {
    /// Quantile level q_h.
    pub level: f32,
    /// Subtractive tempering Δb' (normalised units).
    pub shift: f32,
}

impl QuantileRule {
    /// The paper's values: q_h = 0.70, Δb' = 1.6.
    pub const PAPER: Self = Self {
        level: 0.70,
        shift: 1.6,
    };

    /// ĥ in normalised units (≥ 0).
    pub fn competing_normalised(&self, d: &Density) -> f32 {
        let h = quantile(d, self.level) - self.shift;
        if h > 0.0 {
            h
        } else {
            0.0
        }
    }

    /// ĥ in bid units: `max(0, Q(q_h) − Δb') · R̄ / ℓ`.
    pub fn competing_bid(&self, scn: &Scenario<'_>, d: &Density) -> f32 {
        self.competing_normalised(d) / scn.to_normalised()
    }
}
