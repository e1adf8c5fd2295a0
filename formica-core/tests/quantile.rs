//! CDF, tail, coverage and the hard and soft quantile (SPEC.md §3, `formica_core::quantile`)
//! over a family of densities: AMF densities at both presets, random positive ones, sparse
//! ones with empty interior bins (jumps of Q), point masses, a uniform one and dirty ones
//! (NaN, negative, unnormalised).
//!
//! - the hard and soft quantile are non-decreasing in q on a grid that includes q = 0 and 1;
//! - `F(Q(q)) = q` to 4·10⁻⁶ on every density (F is continuous), and `Q(F(x)) = x` where F
//!   increases, to `|Δ ln x| ≤ Δ_k · 4·2⁻²⁴ / p_k + 2·10⁻⁶` (the rounding of F, about one
//!   f32 ulp of a probability, divided by the slope p_k/Δ_k of F in ln b');
//! - the soft quantile stays within the documented bound of the hard one for γ from 0.08 down
//!   to 10⁻⁵, and equals its defining integral `exp E[ln Q(q + γL)]` (quadrature);
//! - the AMF quantile lies within the interpolation bound of the exact continuous quantile of
//!   G (and always in the same bin);
//! - tail and coverage are in [0, 1] and monotone, for any x (NaN and ±∞ included).

use formica_core::density::amf_density;
use formica_core::grid::{Density, BINS, EDGES, LN_EDGES};
use formica_core::quantile::{cdf, coverage_probability, quantile, soft_quantile, tail};
use formica_core::{Scenario, Task, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const SMALL: World = World {
    width: 300.0,
    height: 200.0,
    robots: 16,
    eps: 0.5,
};
const LARGE: World = World {
    width: 3000.0,
    height: 2000.0,
    robots: 256,
    eps: 0.5,
};

fn amf(world: World, reward: f32) -> Density {
    // two tasks so that R̄ = 15 whatever `reward` is
    let tasks = [
        Task {
            x: world.width / 2.0,
            y: world.height / 2.0,
            reward,
        },
        Task {
            x: 0.0,
            y: 0.0,
            reward: 30.0 - reward,
        },
    ];
    let scn = Scenario::new(&tasks, world).unwrap();
    let mut d = [0.0; BINS];
    amf_density(&scn, &tasks[0], &mut d);
    d
}

fn densities() -> Vec<(String, Density)> {
    let mut rng = ChaCha8Rng::seed_from_u64(0x7175_616e);
    let mut out = Vec::new();
    for r in [6.0f32, 15.0, 24.0] {
        out.push((format!("amf small R={r}"), amf(SMALL, r)));
        out.push((format!("amf large R={r}"), amf(LARGE, r)));
    }
    for i in 0..6 {
        let mut d = [0.0f32; BINS];
        d.iter_mut()
            .for_each(|m| *m = rng.random::<f32>().powi(3) + 1e-4);
        let s: f32 = d.iter().sum();
        d.iter_mut().for_each(|m| *m /= s);
        out.push((format!("random {i}"), d));
    }
    for i in 0..6 {
        let mut d = [0.0f32; BINS];
        for _ in 0..rng.random_range(1..6) {
            d[rng.random_range(0..BINS)] = rng.random_range(0.05f32..1.0);
        }
        out.push((format!("sparse {i} (unnormalised)"), d));
    }
    for k in [0usize, 30, 63] {
        let mut d = [0.0f32; BINS];
        d[k] = 1.0;
        out.push((format!("point mass in bin {k}"), d));
    }
    out.push(("uniform".into(), [1.0 / BINS as f32; BINS]));
    let mut dirty = amf(SMALL, 15.0);
    dirty[5] = f32::NAN;
    dirty[6] = -0.3;
    dirty[7] = f32::NEG_INFINITY;
    out.push(("dirty amf".into(), dirty));
    out
}

/// Normalised usable masses and the cumulative F_k, in f64.
fn normalised(d: &Density) -> (Vec<f64>, Vec<f64>) {
    let clean: Vec<f64> = d
        .iter()
        .map(|&m| {
            if m.is_finite() && m > 0.0 {
                f64::from(m)
            } else {
                0.0
            }
        })
        .collect();
    let s: f64 = clean.iter().sum();
    let p: Vec<f64> = clean.iter().map(|m| m / s).collect();
    let mut f = vec![0.0];
    for &pk in &p {
        f.push(f.last().unwrap() + pk);
    }
    (p, f)
}

/// q = 0, 1/n, …, 1.
fn levels(n: u32) -> impl Iterator<Item = f32> {
    (0..=n).map(move |i| i as f32 / n as f32)
}

#[test]
fn quantiles_are_monotone_in_q() {
    for (name, d) in densities() {
        for gamma in [0.0f32, 0.08, 0.01] {
            let mut last = 0.0f32;
            let n = if gamma == 0.0 { 10_000 } else { 2_000 };
            for q in levels(n) {
                let x = soft_quantile(&d, q, gamma);
                assert!(x >= last, "{name}, γ = {gamma}: Q({q}) = {x} < {last}");
                assert!(
                    (EDGES[0]..=EDGES[BINS]).contains(&x),
                    "{name}: Q({q}) = {x}"
                );
                last = x;
            }
        }
        // γ = 0 is the hard quantile
        assert_eq!(soft_quantile(&d, 0.3, 0.0), quantile(&d, 0.3));
    }
}

#[test]
fn cdf_inverts_the_quantile() {
    let mut worst = 0.0f32;
    for (name, d) in densities() {
        for q in levels(10_000) {
            let x = quantile(&d, q);
            let f = cdf(&d, x);
            assert!((f - q).abs() <= 4e-6, "{name}: F(Q({q})) = {f}");
            worst = worst.max((f - q).abs());
        }
    }
    println!("worst |F(Q(q)) − q| = {worst:.2e}");
}

#[test]
fn quantile_inverts_the_cdf_where_it_increases() {
    for (name, d) in densities() {
        let (p, _) = normalised(&d);
        let mut last = 0.0f32;
        for i in 1..4001 {
            // x log-uniform over (e_0, e_64); 4001 steps keep every x at least Δ/4001 in ln
            // away from an edge, so F(x) is never the value of a flat to its left
            let x = (f64::from(EDGES[0]) * 3200f64.powf(i as f64 / 4001.0)) as f32;
            let f = cdf(&d, x);
            assert!(
                f >= last && (0.0..=1.0).contains(&f),
                "{name}: F not monotone at {x}"
            );
            last = f;
            let k = formica_core::grid::bin_of(x);
            if p[k] == 0.0 {
                continue; // F is flat here: Q(F(x)) is the left end of the flat
            }
            let delta = f64::from(LN_EDGES[k + 1] - LN_EDGES[k]);
            let tol = delta * 4.0 * 2f64.powi(-24) / p[k] + 2e-6;
            let back = quantile(&d, f);
            let err = (f64::from(back).ln() - f64::from(x).ln()).abs();
            assert!(
                err <= tol,
                "{name}: Q(F({x})) = {back}, |Δln| {err:.3e} > {tol:.3e}"
            );
        }
    }
}

/// The documented bound `2 ln 2 · γ · Λ_δ(q) + 2 ln(e_{z+1}/e_a) e^{−δ/γ}` with δ = 25γ, or
/// `None` where an empty interior bin (a jump of Q) is within δ of q.
fn soft_bound(d: &Density, q: f64, gamma: f64) -> Option<f64> {
    let (p, f) = normalised(d);
    let a = p.iter().position(|&x| x > 0.0).unwrap();
    let z = p.iter().rposition(|&x| x > 0.0).unwrap();
    let delta_q = 25.0 * gamma;
    let mut lambda = 0.0f64;
    for k in a..=z {
        let (lo, hi) = (f[k], f[k + 1]);
        if hi >= q - delta_q && lo <= q + delta_q {
            if p[k] == 0.0 {
                return None;
            }
            lambda = lambda.max(f64::from(LN_EDGES[k + 1] - LN_EDGES[k]) / p[k]);
        }
    }
    let range = f64::from(LN_EDGES[z + 1] - LN_EDGES[a]);
    Some(2.0 * 2f64.ln() * gamma * lambda + 2.0 * range * (-25f64).exp())
}

#[test]
fn soft_quantile_tends_to_hard_within_the_bound() {
    let mut checked = 0;
    let mut worst = 0.0f64;
    for (name, d) in densities() {
        for gamma in [0.08f32, 1e-2, 1e-3, 1e-4, 1e-5] {
            for i in 0..=200 {
                let q = i as f32 / 200.0;
                let Some(bound) = soft_bound(&d, f64::from(q), f64::from(gamma)) else {
                    continue;
                };
                let (h, s) = (quantile(&d, q), soft_quantile(&d, q, gamma));
                let err = (f64::from(s).ln() - f64::from(h).ln()).abs();
                assert!(
                    err <= bound + 3e-6,
                    "{name}, γ = {gamma}, q = {q}: |ln Q_γ − ln Q| = {err:.3e} > {bound:.3e}"
                );
                checked += 1;
                worst = worst.max(err / (bound + 3e-6));
            }
        }
    }
    println!("soft vs hard: {checked} points, worst error / bound = {worst:.3}");
    assert!(checked > 20_000, "{checked}");
    // and the bound does go to 0: on the uniform density (slope ln 3200 everywhere)
    let u = [1.0 / BINS as f32; BINS];
    let b = soft_bound(&u, 0.7, 1e-5).unwrap();
    assert!(b < 2e-4, "{b}");
}

/// ln of the hard quantile in f64 (the generalised inverse of the piecewise log-linear CDF),
/// Q clamped to its end values outside [0, 1]: an independent reference.
fn ln_quantile_f64(p: &[f64], f: &[f64], t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    let z = p.iter().rposition(|&x| x > 0.0).unwrap();
    for k in 0..BINS {
        if p[k] > 0.0 && t <= f[k + 1] {
            let u = ((t - f[k]) / p[k]).clamp(0.0, 1.0);
            let (lo, hi) = (f64::from(EDGES[k]).ln(), f64::from(EDGES[k + 1]).ln());
            return lo + (hi - lo) * u;
        }
    }
    f64::from(EDGES[z + 1]).ln()
}

#[test]
fn soft_quantile_is_its_defining_integral() {
    // ln Q_γ(q) = ∫ ln Q̃(q + γs) σ'(s) ds, Q̃ = Q with its end values outside [0, 1].
    // ln Q̃ is linear in t between its breakpoints (the F_k, 0 and 1), so the integral is
    // split there (some pieces are near-vertical: tail bins of 10⁻⁶ mass) and each piece
    // integrated by the midpoint rule with steps ≤ 0.005 in s (error ≈ h²/24 · ∫|σ'''| · |ln Q|
    // < 10⁻⁵), on s ∈ [−30, 30] (the tails beyond carry < 2e^{−30} of the weight). Densities
    // with empty interior bins are left out (there Q jumps, covered by the unit tests).
    let smooth = densities()
        .into_iter()
        .filter(|(n, _)| !n.starts_with("point") && !n.starts_with("sparse"));
    let mut worst = 0.0f64;
    for (name, d) in smooth {
        let (p, f) = normalised(&d);
        for gamma in [0.08f64, 0.02] {
            for q in [0.0f32, 0.1, 0.37, 0.5, 0.7, 0.93, 1.0] {
                let qd = f64::from(q);
                let mut cuts: Vec<f64> = f
                    .iter()
                    .chain(&[0.0, 1.0])
                    .map(|&t| (t - qd) / gamma)
                    .filter(|s| s.abs() < 30.0)
                    .chain([-30.0, 30.0])
                    .collect();
                cuts.sort_by(f64::total_cmp);
                cuts.dedup();
                let mut acc = 0.0f64;
                for w in cuts.windows(2) {
                    let nodes = ((w[1] - w[0]) / 0.005).ceil().max(8.0) as usize;
                    let h = (w[1] - w[0]) / nodes as f64;
                    for i in 0..nodes {
                        let s = w[0] + (i as f64 + 0.5) * h;
                        let weight = 1.0 / (2.0 + s.exp() + (-s).exp()); // σ'(s)
                        acc += weight * h * ln_quantile_f64(&p, &f, qd + gamma * s);
                    }
                }
                let got = f64::from(soft_quantile(&d, q, gamma as f32)).ln();
                worst = worst.max((got - acc).abs());
                assert!(
                    (got - acc).abs() < 5e-5,
                    "{name}, γ = {gamma}, q = {q}: {got} vs integral {acc}"
                );
            }
        }
    }
    println!("worst |ln Q_γ − integral| = {worst:.2e}");
}

#[test]
fn amf_quantile_matches_the_exact_one() {
    // For b' inside the grid with 0 < G < 1, F(y) = 1 − c (A e^{−y} − ε)² in y = ln b', with
    // c = π/|Ω| and A = R_j ℓ / R̄. The binned quantile interpolates F linearly in y between
    // the edges, so (both quantiles in one bin k)
    //   |ln Q − ln Q_exact| ≤ (Δ²/8) · max|F''| / min F'  over the bin,
    // with F' = 2cA e^{−y}(A e^{−y} − ε) and |F''| = 2cA e^{−y}(2A e^{−y} − ε), both largest
    // at the lower edge and smallest at the upper edge.
    let mut worst = 0.0f64;
    for world in [SMALL, LARGE] {
        let ell =
            (f64::from(world.width) * f64::from(world.height) / f64::from(world.robots)).sqrt();
        let c = std::f64::consts::PI / (f64::from(world.width) * f64::from(world.height));
        for reward in [6.0f32, 12.0, 15.0, 24.0] {
            let d = amf(world, reward);
            let a = f64::from(reward) * ell / 15.0;
            let eps = 0.5;
            for q in [0.3f64, 0.5, 0.7, 0.9, 0.99] {
                // exact: G(b) = 1 − q at radius r = sqrt((1 − q)/c), b' = A/(r + ε)
                let exact = a / (((1.0 - q) / c).sqrt() + eps);
                let got = f64::from(quantile(&d, q as f32));
                let k = formica_core::grid::bin_of(exact as f32);
                let (y0, y1) = (f64::from(LN_EDGES[k]), f64::from(LN_EDGES[k + 1]));
                let g = |y: f64| c * (a * (-y).exp() - eps).powi(2);
                if !(g(y0) < 1.0 && g(y1) > 0.0 && a * (-y1).exp() > eps) {
                    continue;
                }
                let f1 = |y: f64| 2.0 * c * a * (-y).exp() * (a * (-y).exp() - eps);
                let f2 = |y: f64| 2.0 * c * a * (-y).exp() * (2.0 * a * (-y).exp() - eps);
                let bound = (y1 - y0).powi(2) / 8.0 * f2(y0) / f1(y1) + 1e-6;
                let err = (got.ln() - exact.ln()).abs();
                assert!(
                    err <= bound,
                    "R = {reward}, q = {q}: {got} vs {exact} ({err} > {bound})"
                );
                assert!(err <= y1 - y0, "not in the same bin");
                worst = worst.max(err);
            }
        }
    }
    // the paper's rule reads ĥ' off Q(0.7): at the small preset, R_j = R̄, G = 0.3 at
    // r = sqrt(0.3 · 60000/π) = 75.694, so Q(0.7) = ℓ/(r + ε) = 61.237/76.194 = 0.8037
    // (≈ 0.81 · R_j/R̄ of FINDINGS.md, which drops ε), below Δb' = 1.6 for every R_j ≤ 24:
    // ĥ = 0 at the small preset.
    // The binned value is 0.33% higher, inside the interpolation bound checked above.
    let q = f64::from(quantile(&amf(SMALL, 15.0), 0.7));
    assert!((q / 0.8037).ln().abs() < 0.005, "{q}");
    assert!(f64::from(quantile(&amf(SMALL, 24.0), 0.7)) < 1.6);
    println!("worst |ln Q − ln Q_exact| = {worst:.2e}");
}

#[test]
fn tail_and_coverage_in_range_and_monotone() {
    let xs: Vec<f32> = [f32::NEG_INFINITY, -1.0, 0.0, f32::NAN]
        .into_iter()
        .chain((0..=600).map(|i| 0.01 * 7000f32.powf(i as f32 / 600.0)))
        .chain([f32::INFINITY])
        .collect();
    for (name, d) in densities() {
        let mut last_tail = 1.0f32;
        for &x in &xs {
            let t = tail(&d, x);
            assert!((0.0..=1.0).contains(&t), "{name}: tail({x}) = {t}");
            if !x.is_nan() {
                assert!(t <= last_tail, "{name}: tail not monotone at {x}");
                last_tail = t;
            }
            let mut last_q = 1.0f32;
            for n in [0u32, 1, 2, 16, 256, 100_000, u32::MAX] {
                let q = coverage_probability(&d, x, n);
                assert!((0.0..=1.0).contains(&q), "{name}: q̂({x}, {n}) = {q}");
                assert!(q <= last_q, "{name}: q̂ grows with N at {x}");
                last_q = q;
                // the formula itself
                let want = (-(n.saturating_sub(1) as f64) * f64::from(t)).exp();
                assert!((f64::from(q) - want).abs() <= 1e-6 + want * 3e-5, "{name}");
            }
            assert_eq!(coverage_probability(&d, x, 1), 1.0);
        }
        assert_eq!(tail(&d, f32::INFINITY), 0.0);
        assert_eq!(tail(&d, 0.0), 1.0);
    }
}
