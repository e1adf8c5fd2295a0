//! The analytic mean-field bid density (paper eq. AMF, SPEC.md §3) and empirical bid
//! histograms (SPEC.md §2, Phase 1 targets).
//!
//! For a swarm uniform on Ω the share of robots whose bid on task j is at least b is
//! `G_j(b) = min(1, π · max(0, R_j/b − ε)² / |Ω|)` (a disc of radius R_j/b − ε around the
//! task; boundary effects ignored). Bin k gets `G_j(e_k) − G_j(e_{k+1})` with the edges
//! converted to bid units (`b = b' · R̄ / ℓ`); the mass below e_0 goes to bin 0, the mass
//! above e_64 to bin 63, so the masses sum to 1 up to f32 rounding (≤ 1e-6).
//!
//! Cost: 65 evaluations of G per task, O(B); no state.

use crate::decide::DensitySource;
use crate::error::Result;
use crate::grid::{bin_of, Density, BINS, EDGES};
use crate::problem::{Scenario, Task};

/// The analytic mean field as a [`DensitySource`]: stateless, needs no preparation.
#[derive(Debug, Clone, Copy, Default)]
pub struct Amf;

/// `G(b)`: share of a uniform swarm with bid ≥ `b` on a task of reward `reward`.
#[inline]
pub fn amf_share_at_least(bid: f32, reward: f32, eps: f32, area: f32) -> f32 {
    if bid <= 0.0 {
        return 1.0;
    }
    let r = reward / bid - eps;
    if r <= 0.0 {
        return 0.0;
    }
    let g = core::f32::consts::PI * r * r / area;
    if g < 1.0 {
        g
    } else {
        1.0
    }
}

/// Writes the AMF density of `task` in scenario `scn` into `out`.
pub fn amf_density(scn: &Scenario<'_>, task: &Task, out: &mut Density) {
    let to_bid = scn.mean_reward() / scn.ell();
    let (eps, area) = (scn.world().eps, scn.world().area());
    let g = |k: usize| {
        let e = EDGES.get(k).copied().unwrap_or(0.0);
        amf_share_at_least(e * to_bid, task.reward, eps, area)
    };
    let mut upper = g(0);
    for (k, m) in out.iter_mut().enumerate() {
        let next = g(k + 1);
        *m = upper - next;
        upper = next;
    }
    // below e_0: 1 − G(e_0); above e_64: G(e_64).
    if let Some(m) = out.first_mut() {
        *m += 1.0 - g(0);
    }
    if let Some(m) = out.last_mut() {
        *m += upper;
    }
}

impl DensitySource for Amf {
    fn prepare(&mut self, _scn: &Scenario<'_>) -> Result<()> {
        Ok(())
    }
    fn density(&self, scn: &Scenario<'_>, j: usize, out: &mut Density) {
        match scn.tasks().get(j) {
            Some(t) => amf_density(scn, t, out),
            None => *out = [0.0; BINS],
        }
    }
}

/// Adds the normalised bids `bids` to a histogram `out` (cleared first) and normalises it to
/// sum 1: the empirical Phase 1 target of SPEC.md §2. An empty iterator leaves all zeros.
pub fn histogram(bids: impl Iterator<Item = f32>, out: &mut Density) {
    *out = [0.0; BINS];
    let mut n = 0u32;
    for b in bids {
        if let Some(m) = out.get_mut(bin_of(b)) {
            *m += 1.0;
            n += 1;
        }
    }
    if n > 0 {
        let inv = 1.0 / n as f32;
        out.iter_mut().for_each(|m| *m *= inv);
    }
}
