//! The analytic mean-field bid density (paper eq. AMF, SPEC.md §3) and empirical bid
//! histograms (SPEC.md §2, Phase 1 targets).
//!
//! # Method
//! For a swarm uniform on Ω the share of robots whose bid on task j is at least b is
//! `G_j(b) = min(1, π · max(0, R_j/b − ε)² / |Ω|)`: the bid is at least b exactly inside the
//! disc of radius `R_j/b − ε` around the task (boundary effects ignored, so the density is
//! exact for a task farther than `R_j·ℓ/(e_0·R̄) − ε` from every wall and an approximation
//! otherwise). Bin k gets `G_j(e_k) − G_j(e_{k+1})` with the edges converted to bid units
//! (`b = b' · R̄ / ℓ`); the mass below e_0, `1 − G_j(e_0)`, goes to bin 0 and the mass above
//! e_64, `G_j(e_64)`, to bin 63.
//!
//! # Complexity and error bound
//! 65 evaluations of G per task, O(B); no state, no allocation. Every mass is in [0, 1]
//! (G is evaluated monotonically in f32, so the differences are never negative) and the
//! masses sum to 1 within 64 f32 roundings (≤ 4·10⁻⁶, in practice ≤ 2·10⁻⁷). Against a
//! Monte Carlo histogram of 2·10⁵ uniform robots, with the task far enough from the walls
//! that G is exact, the total variation is 0.0024–0.0032 (sampling bound 0.0106;
//! `tests/amf_monte_carlo.rs`).
//!
//! [`histogram`] counts normalised bids per bin (`u32` counts, saturating) and normalises
//! them in f64: O(n + B).

use crate::decide::DensitySource;
use crate::error::Result;
use crate::grid::{bin_of, Density, BINS, EDGES};
use crate::problem::{Scenario, Task};

/// The analytic mean field as a [`DensitySource`]: stateless, needs no preparation.
#[derive(Debug, Clone, Copy, Default)]
pub struct Amf;

/// `G(b)`: share of a uniform swarm on a workspace of area `area` whose bid on a task of
/// reward `reward` is at least `bid` (regulariser `eps`).
///
/// Always in [0, 1] and non-increasing in `bid`: 1 for `bid ≤ 0`, 0 once `reward / bid ≤ eps`
/// (no robot can bid that much). NaN anywhere gives 1.
///
/// # Examples
/// ```
/// use formica_core::density::amf_share_at_least;
/// // R = 10, b = 1: radius 10 − 0.5 = 9.5, share π · 9.5² / 1000 = 0.2835
/// let g = amf_share_at_least(1.0, 10.0, 0.5, 1000.0);
/// assert!((g - 0.283_529).abs() < 1e-5);
/// assert_eq!(amf_share_at_least(25.0, 10.0, 0.5, 1000.0), 0.0); // 10/25 < 0.5
/// ```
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

/// Writes the AMF density of `task` in scenario `scn` into `out`: 64 masses in [0, 1] that sum
/// to 1 (module header).
///
/// # Examples
/// ```
/// use formica_core::{density::amf_density, grid::BINS, Scenario, Task, World};
/// let tasks = [Task { x: 150.0, y: 100.0, reward: 15.0 }];
/// let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
/// let scn = Scenario::new(&tasks, world)?;
/// let mut d = [0.0f32; BINS];
/// amf_density(&scn, &tasks[0], &mut d);
/// assert!((d.iter().sum::<f32>() - 1.0).abs() < 1e-6);
/// // the largest bid is R/ε = 30, i.e. b' = 30 · ℓ/R̄ = 30 · 61.24/15 = 122 > e_64: G(e_64) > 0
/// assert!(d[63] > 0.0);
/// # Ok::<(), formica_core::Error>(())
/// ```
pub fn amf_density(scn: &Scenario<'_>, task: &Task, out: &mut Density) {
    let to_bid = scn.mean_reward() / scn.ell();
    let (eps, area) = (scn.world().eps, scn.world().area());
    let g = |k: usize| {
        let e = EDGES.get(k).copied().unwrap_or(0.0);
        amf_share_at_least(e * to_bid, task.reward, eps, area)
    };
    let below_e0 = 1.0 - g(0);
    let mut upper = g(0);
    for (k, m) in out.iter_mut().enumerate() {
        let next = g(k + 1);
        *m = upper - next;
        upper = next;
    }
    // below e_0: 1 − G(e_0) into bin 0; above e_64: G(e_64) (now in `upper`) into bin 63.
    if let Some(m) = out.first_mut() {
        *m += below_e0;
    }
    if let Some(m) = out.last_mut() {
        *m += upper;
    }
}

impl DensitySource for Amf {
    fn prepare(&mut self, _scn: &Scenario<'_>) -> Result<()> {
        Ok(())
    }
    /// The AMF density of task `j`; all zeros (a degenerate density: no competitor) for an
    /// index outside the task list.
    fn density(&self, scn: &Scenario<'_>, j: usize, out: &mut Density) {
        match scn.tasks().get(j) {
            Some(t) => amf_density(scn, t, out),
            None => *out = [0.0; BINS],
        }
    }
}

/// The histogram of the normalised bids `bids`, normalised to sum 1, into `out` (cleared
/// first): the empirical Phase 1 target of SPEC.md §2. Values below e_0 count in bin 0, values
/// at or above e_64 in bin 63 ([`bin_of`]); NaN values are skipped. No counted values leave
/// all zeros.
///
/// # Examples
/// ```
/// use formica_core::{density::histogram, grid::BINS};
/// let mut h = [0.0f32; BINS];
/// // 0.001 (below e_0) and 0.02 (= e_0) both count in bin 0, 100 in bin 63, NaN is skipped
/// histogram([0.001, 0.02, 100.0, f32::NAN].into_iter(), &mut h);
/// assert_eq!(h[0], 2.0 / 3.0);
/// assert_eq!(h[63], 1.0 / 3.0);
/// ```
pub fn histogram(bids: impl Iterator<Item = f32>, out: &mut Density) {
    let mut counts = [0u32; BINS];
    for b in bids.filter(|b| !b.is_nan()) {
        if let Some(c) = counts.get_mut(bin_of(b)) {
            *c = c.saturating_add(1);
        }
    }
    let total: u64 = counts.iter().map(|&c| u64::from(c)).sum();
    *out = [0.0; BINS];
    if total > 0 {
        let inv = 1.0 / total as f64;
        for (m, &c) in out.iter_mut().zip(counts.iter()) {
            *m = (f64::from(c) * inv) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::World;

    #[test]
    fn share_by_hand() {
        // R = 12, ε = 0.5, |Ω| = 60000: at b = 0.1 the radius is 12/0.1 − 0.5 = 119.5,
        // share π · 119.5² / 60000 = 44862.6 / 60000 = 0.747710
        let g = amf_share_at_least(0.1, 12.0, 0.5, 60_000.0);
        assert!((g - 0.747_710).abs() < 1e-5, "{g}");
        // at b = 0.05 the disc (radius 239.5) exceeds the workspace: share 1
        assert_eq!(amf_share_at_least(0.05, 12.0, 0.5, 60_000.0), 1.0);
        // the largest possible bid is R/ε = 24: nobody bids 24 or more
        assert_eq!(amf_share_at_least(24.0, 12.0, 0.5, 60_000.0), 0.0);
        assert_eq!(amf_share_at_least(0.0, 12.0, 0.5, 60_000.0), 1.0);
        assert_eq!(amf_share_at_least(-1.0, 12.0, 0.5, 60_000.0), 1.0);
        assert_eq!(amf_share_at_least(f32::NAN, 12.0, 0.5, 60_000.0), 1.0);
        // non-increasing in b
        let mut last = 1.0;
        for i in 1..=10_000 {
            let g = amf_share_at_least(i as f32 * 0.003, 12.0, 0.5, 60_000.0);
            assert!(g <= last && (0.0..=1.0).contains(&g));
            last = g;
        }
    }

    #[test]
    fn amf_bins_by_hand() {
        // One task at the centre, R = R̄ = 10; |Ω| = 1000·1000, N = 10000 → ℓ = 10, so b = b'.
        let tasks = [Task {
            x: 500.0,
            y: 500.0,
            reward: 10.0,
        }];
        let world = World {
            width: 1000.0,
            height: 1000.0,
            robots: 10_000,
            eps: 0.5,
        };
        let scn = Scenario::new(&tasks, world).unwrap();
        assert_eq!(scn.to_normalised(), 1.0);
        let mut d = [0.0f32; BINS];
        amf_density(&scn, &tasks[0], &mut d);
        let area = 1e6f64;
        let g =
            |b: f64| (core::f64::consts::PI * (10.0 / b - 0.5).max(0.0).powi(2) / area).min(1.0);
        for k in 1..BINS - 1 {
            let (lo, hi) = (f64::from(EDGES[k]), f64::from(EDGES[k + 1]));
            let m = g(lo) - g(hi);
            assert!(
                (f64::from(d[k]) - m).abs() < 1e-6,
                "bin {k}: {} vs {m}",
                d[k]
            );
        }
        // bin 0: everything below e_1, i.e. 1 − G(e_1) (includes the mass below e_0 = 0.02,
        // 1 − π · 499.5² / 1e6 = 0.216172)
        let m0 = 1.0 - g(f64::from(EDGES[1]));
        assert!((f64::from(d[0]) - m0).abs() < 1e-6);
        // bin 63: G(e_63); the top bid R/ε = 20 < e_63 = 56.4, so it is empty
        assert_eq!(d[63], 0.0);
        let s: f32 = d.iter().sum();
        assert!((s - 1.0).abs() < 1e-6, "{s}");
        assert!(d.iter().all(|&m| m >= 0.0));
    }

    #[test]
    fn amf_mass_above_e64() {
        // One task R = R̄ = 10, |Ω| = 1e6, N = 100 → ℓ = 100, so b = b' · R̄/ℓ = b'/10 and
        // e_64 = 64 is the bid 6.4. The top bid R/ε = 20 exceeds it, so G(e_64) =
        // π (10/6.4 − 0.5)² / 1e6 > 0 goes to bin 63, which then holds
        // G(e_63) − G(e_64) + G(e_64) = G(e_63).
        let tasks = [Task {
            x: 500.0,
            y: 500.0,
            reward: 10.0,
        }];
        let world = World {
            width: 1000.0,
            height: 1000.0,
            robots: 100,
            eps: 0.5,
        };
        let scn = Scenario::new(&tasks, world).unwrap();
        let mut d = [0.0f32; BINS];
        amf_density(&scn, &tasks[0], &mut d);
        let g = |b: f64| core::f64::consts::PI * (10.0 / b - 0.5).max(0.0).powi(2) / 1e6;
        let top = g(f64::from(EDGES[63]) / 10.0); // G(e_63): bin 63 holds all of it
        assert!(top > 0.0);
        assert!((f64::from(d[63]) - top).abs() < 1e-8, "{} vs {top}", d[63]);
        // and G(e_64) > 0: part of bin 63's mass is above e_64
        assert!(g(6.4) > 0.0);
    }

    #[test]
    fn histogram_counts() {
        let mut h = [0.0f32; BINS];
        histogram([0.5f32, 0.5, 1.0, 70.0].into_iter(), &mut h);
        assert_eq!(h[bin_of(0.5)], 0.5);
        assert_eq!(h[31], 0.25);
        assert_eq!(h[63], 0.25);
        assert_eq!(h.iter().sum::<f32>(), 1.0);
        histogram(core::iter::empty(), &mut h);
        assert_eq!(h, [0.0; BINS]);
        histogram([f32::NAN].into_iter(), &mut h);
        assert_eq!(h, [0.0; BINS]);
    }
}
