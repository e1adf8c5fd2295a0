//! The analytic mean-field density (paper eq. AMF, SPEC.md §3) against a Monte Carlo
//! histogram of a uniform swarm (SPEC.md §2).
//!
//! Set-up: Ω = 1000 × 1000, the task under test at the centre, a second task in a corner so
//! that R̄ ≠ R_j and the bid ↔ normalised-bid conversion `b = b'·R̄/ℓ` is exercised. N is
//! chosen so that the disc of the lowest edge, radius `r_0 = R_j·ℓ/(e_0·R̄) − ε`, is 480 < 500:
//! every disc of G lies inside Ω, so the AMF is *exact* here (no boundary effect), and the only
//! difference between the two histograms is sampling noise (plus f32 rounding, < 10⁻⁶).
//!
//! Tolerances, for M samples and the AMF masses p_k (failure probability ≤ 10⁻⁸ each):
//! - total variation `TV = ½ Σ_k |p̂_k − p_k|`: `E[TV] ≤ ½ Σ_k sqrt(p_k(1 − p_k)/M)` (Jensen),
//!   and TV moves by at most 1/M when one sample changes, so McDiarmid gives
//!   `P(TV > E[TV] + t) ≤ exp(−2Mt²)`, `t = sqrt(ln(10⁸)/(2M))`. At M = 2·10⁵ the bound is
//!   0.0106 for both tasks (measured TV: 0.0024 at R_j/R̄ = 4/3, 0.0032 at 2/3); we also
//!   require the documented TV ≤ 0.02.
//! - per bin, Bernstein: `P(|p̂_k − p_k| > t_k) ≤ 2 exp(−M t_k² / (2 (p_k(1 − p_k) + t_k/3)))`,
//!   solved for t_k at 10⁻¹⁰ per bin.

use formica_core::density::{amf_density, histogram};
use formica_core::grid::{Density, BINS};
use formica_core::{bids, Robot, Scenario, Task, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const M: usize = 200_000;

fn bernstein(p: f64, m: f64, delta: f64) -> f64 {
    let l = (2.0 / delta).ln();
    let a = 2.0 * l / 3.0;
    (a + (a * a + 8.0 * l * m * p * (1.0 - p)).sqrt()) / (2.0 * m)
}

/// Compares the AMF density of a centre task of reward `reward` with Monte Carlo; the corner
/// task has reward `other`. Returns the total variation distance.
fn check(reward: f32, other: f32, seed: u64) -> f64 {
    let r_bar = f64::from((reward + other) / 2.0);
    // r_0 = R·ℓ/(0.02·R̄) − 0.5 = 480  →  ℓ = 480.5 · 0.02 · R̄ / R,  N = |Ω| / ℓ²
    let ell = 480.5 * 0.02 * r_bar / f64::from(reward);
    let robots = (1e6 / (ell * ell)).ceil() as u32; // rounding N up makes r_0 ≤ 480
    let tasks = [
        Task {
            x: 500.0,
            y: 500.0,
            reward,
        },
        Task {
            x: 0.0,
            y: 0.0,
            reward: other,
        },
    ];
    let world = World {
        width: 1000.0,
        height: 1000.0,
        robots,
        eps: 0.5,
    };
    let scn = Scenario::new(&tasks, world).unwrap();
    let r0 = f64::from(reward) / (0.02 * f64::from(scn.mean_reward()) / f64::from(scn.ell())) - 0.5;
    assert!(r0 <= 480.0 && r0 > 470.0, "r_0 = {r0}");

    let mut amf: Density = [0.0; BINS];
    amf_density(&scn, &tasks[0], &mut amf);

    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let to_norm = scn.to_normalised();
    let samples = (0..M).map(|_| {
        let me = Robot {
            x: rng.random_range(0.0f32..1000.0),
            y: rng.random_range(0.0f32..1000.0),
            capacity: 0.5,
        };
        bids::robot_bid(&scn, &me, &tasks[0]) * to_norm
    });
    let mut mc: Density = [0.0; BINS];
    histogram(samples, &mut mc);

    let m = M as f64;
    let mut tv = 0.0f64;
    let mut expected_tv = 0.0f64;
    for k in 0..BINS {
        let (p, q) = (f64::from(amf[k]), f64::from(mc[k]));
        tv += 0.5 * (p - q).abs();
        expected_tv += 0.5 * (p * (1.0 - p) / m).sqrt();
        let t = bernstein(p, m, 1e-10) + 1e-6;
        assert!(
            (p - q).abs() <= t,
            "R = {reward}, bin {k}: AMF {p:.6} vs MC {q:.6} (tol {t:.6})"
        );
    }
    let bound = expected_tv + (1e8f64.ln() / (2.0 * m)).sqrt() + 1e-5;
    assert!(tv <= bound, "R = {reward}: TV {tv:.5} > bound {bound:.5}");
    assert!(tv <= 0.02, "R = {reward}: TV {tv:.5}");
    // the test has teeth: bin 0 holds 1 − G(e_1) = 1 − π·(480.5/1.1344 − 0.5)²/10⁶ = 0.438
    // (0.276 of it below e_0); the other 0.56 is spread over many bins
    let inner: f64 = amf[1..].iter().map(|&p| f64::from(p)).sum();
    assert!(inner > 0.5, "{inner}");
    assert!(amf.iter().filter(|&&p| p > 1e-3).count() > 20);
    println!("R = {reward}, R̄ = {r_bar}, N = {robots}: TV = {tv:.5} (bound {bound:.5})");
    tv
}

#[test]
fn amf_matches_monte_carlo_above_mean_reward() {
    check(20.0, 10.0, 1);
}

#[test]
fn amf_matches_monte_carlo_below_mean_reward() {
    check(10.0, 20.0, 2);
}

#[test]
fn a_wrong_density_is_detected() {
    // Guard for the test itself: the same Monte Carlo histogram against the AMF of two
    // plausible bugs must fail the tolerance by far.
    let (reward, other) = (20.0f32, 10.0f32);
    let tasks = [
        Task {
            x: 500.0,
            y: 500.0,
            reward,
        },
        Task {
            x: 0.0,
            y: 0.0,
            reward: other,
        },
    ];
    let world = World {
        width: 1000.0,
        height: 1000.0,
        robots: 19_250,
        eps: 0.5,
    };
    let scn = Scenario::new(&tasks, world).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let to_norm = scn.to_normalised();
    let mut mc: Density = [0.0; BINS];
    histogram(
        (0..M).map(|_| {
            let (x, y) = (
                rng.random_range(0.0f32..1000.0),
                rng.random_range(0.0f32..1000.0),
            );
            bids::bid(x, y, &tasks[0], 0.5) * to_norm
        }),
        &mut mc,
    );
    let tv = |d: &Density| -> f64 {
        d.iter()
            .zip(&mc)
            .map(|(&a, &b)| 0.5 * f64::from(a - b).abs())
            .sum()
    };
    let mut good: Density = [0.0; BINS];
    amf_density(&scn, &tasks[0], &mut good);
    assert!(tv(&good) < 0.02, "{}", tv(&good));
    // bug 1: normalising by R_j instead of R̄ (the density of a task whose R_j = R̄)
    let same = [
        Task {
            reward: 15.0,
            ..tasks[0]
        },
        Task {
            reward: 15.0,
            ..tasks[1]
        },
    ];
    let scn_same = Scenario::new(&same, world).unwrap();
    let mut bug: Density = [0.0; BINS];
    amf_density(&scn_same, &same[0], &mut bug);
    assert!(tv(&bug) > 0.1, "R̄ bug: TV {}", tv(&bug));
    // bug 2: the density shifted by one bin (an off-by-one in the edges)
    let mut shifted: Density = [0.0; BINS];
    shifted[1..].copy_from_slice(&good[..BINS - 1]);
    shifted[BINS - 1] += good[BINS - 1];
    assert!(tv(&shifted) > 0.05, "shift bug: TV {}", tv(&shifted));
}
