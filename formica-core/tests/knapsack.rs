//! Properties of the greedy knapsack (SPEC.md §4, `formica_core::knapsack`), on seeded random
//! instances:
//!
//! 1. it never exceeds the capacity, checked in exact (big-integer) arithmetic, and its
//!    result is maximal (no unchosen candidate still fits), over instances full of NaN, ±∞,
//!    zero, negative, subnormal and over-capacity entries and odd capacities;
//! 2. it equals a plain reference implementation of the SPEC §4 rule (a sorted `Vec`),
//!    index for index and in the same order;
//! 3. against the brute-force optimum OPT (n ≤ 12): `greedy ≤ OPT` and
//!    `greedy ≥ OPT − max_j v_j` always; `greedy = OPT` where the theory guarantees it:
//!    every candidate fits at once; equal ratios with divisible ("nested") weights; equal
//!    ratios with super-increasing weights.

use formica_core::knapsack::greedy_fill;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::cmp::Ordering;

const MAX_N: usize = 24;

fn run(values: &[f32], weights: &[f32], c: f32) -> (Vec<u16>, f32) {
    let mut order = [0u16; MAX_N];
    let mut out = heapless::Vec::<u16, MAX_N>::new();
    let load = greedy_fill(values, weights, c, &mut order, &mut out);
    (out.to_vec(), load)
}

fn is_candidate(v: f32, w: f32, c: f32) -> bool {
    v.is_finite() && v > 0.0 && w.is_finite() && w > 0.0 && w <= c
}

/// The SPEC §4 rule written plainly: filter, sort by (ratio desc, value desc, index asc) with
/// f64 ratios (distinct ratios of two f32 differ by more than an f64 rounding, so this is the
/// exact order), take each that still fits with an f64 running load.
fn reference(values: &[f32], weights: &[f32], c: f32) -> Vec<u16> {
    let mut cands: Vec<(usize, f64, f64)> = values
        .iter()
        .zip(weights)
        .enumerate()
        .filter(|(_, (&v, &w))| is_candidate(v, w, c))
        .map(|(j, (&v, &w))| (j, f64::from(v), f64::from(w)))
        .collect();
    cands.sort_by(|a, b| {
        (b.1 / b.2)
            .partial_cmp(&(a.1 / a.2))
            .unwrap()
            .then(b.1.partial_cmp(&a.1).unwrap())
            .then(a.0.cmp(&b.0))
    });
    let mut load = 0.0f64;
    let mut out = Vec::new();
    for (j, _, w) in cands {
        if load + w <= f64::from(c) {
            load += w;
            out.push(j as u16);
        }
    }
    out
}

/// Exact value of a sum of non-negative finite f32, as a little-endian 320-bit integer in
/// units of 2⁻¹⁴⁹ (the smallest subnormal).
#[derive(Clone, Copy, Debug)]
struct Exact([u64; 5]);

impl Exact {
    fn zero() -> Self {
        Exact([0; 5])
    }
    fn add(mut self, x: f32) -> Self {
        assert!(x.is_finite() && x >= 0.0);
        let bits = x.to_bits();
        let (e, m) = ((bits >> 23) & 0xff, u128::from(bits & 0x7f_ffff));
        let (m, shift) = if e == 0 { (m, 0) } else { (m | 1 << 23, e - 1) };
        let (limb, off) = ((shift / 64) as usize, shift % 64);
        let mut carry = m << off;
        for l in self.0.iter_mut().skip(limb) {
            let s = u128::from(*l) + (carry & u128::from(u64::MAX));
            *l = s as u64;
            carry = (carry >> 64) + (s >> 64);
        }
        assert_eq!(carry, 0);
        self
    }
    fn of(xs: impl IntoIterator<Item = f32>) -> Self {
        xs.into_iter().fold(Self::zero(), Self::add)
    }
    fn cmp_value(&self, other: &Self) -> Ordering {
        self.0.iter().rev().cmp(other.0.iter().rev())
    }
}

#[test]
fn exact_helper_is_exact() {
    // 0.3f32 + 0.2f32 > 0.5f32, 0.25 + 0.25 = 0.5, the smallest subnormal counts
    assert_eq!(
        Exact::of([0.3, 0.2]).cmp_value(&Exact::of([0.5])),
        Ordering::Greater
    );
    assert_eq!(
        Exact::of([0.25, 0.25]).cmp_value(&Exact::of([0.5])),
        Ordering::Equal
    );
    let tiny = f32::from_bits(1);
    assert_eq!(
        Exact::of([0.5, tiny]).cmp_value(&Exact::of([0.5])),
        Ordering::Greater
    );
    assert_eq!(
        Exact::of([f32::MAX, f32::MAX]).cmp_value(&Exact::of([f32::MAX])),
        Ordering::Greater
    );
}

/// A weight or value as the property tests draw it: mostly log-uniform around the capacity,
/// sometimes one of the awkward values.
fn awkward(rng: &mut ChaCha8Rng, c: f32, wild: bool) -> f32 {
    let scale = if c.is_finite() && c > 0.0 { c } else { 0.5 };
    match rng.random_range(0..20) {
        0 => f32::NAN,
        1 => f32::INFINITY,
        2 => f32::NEG_INFINITY,
        3 => 0.0,
        4 => -scale * rng.random::<f32>(),
        5 => scale * (1.0 + rng.random::<f32>() * 3.0), // above capacity
        6 if wild => f32::from_bits(rng.random_range(1..0x80_0000)), // subnormal
        7 if wild => f32::from_bits(rng.random_range(0x80_0000..0x7f80_0000)), // any normal
        8 => scale,                                     // exactly the capacity
        _ => scale * 10f32.powf(-6.0 * rng.random::<f32>()),
    }
}

fn capacity(rng: &mut ChaCha8Rng) -> f32 {
    match rng.random_range(0..12) {
        0 => 0.0,
        1 => -0.5,
        2 => f32::NAN,
        3 => f32::INFINITY,
        4 => 0.5,
        _ => 10f32.powf(rng.random_range(-3.0..1.0)),
    }
}

/// Random instance; a third of the values come as `ratio · weight` with one shared ratio
/// (exact ties of the ratio, broken by value) and some pairs are copies of earlier ones (ties
/// of ratio and value, broken by index).
fn instance(rng: &mut ChaCha8Rng, wild: bool) -> (Vec<f32>, Vec<f32>, f32) {
    let c = capacity(rng);
    let n = rng.random_range(0..=MAX_N);
    // a power of two, so `shared · w` is exact and the ratios tie exactly
    let shared = [0.25f32, 0.5, 1.0][rng.random_range(0..3)];
    let (mut values, mut weights) = (Vec::new(), Vec::new());
    for j in 0..n {
        if j > 0 && rng.random_bool(0.15) {
            let k = rng.random_range(0..j);
            values.push(values[k]);
            weights.push(weights[k]);
            continue;
        }
        let w = awkward(rng, c, wild);
        let v = match rng.random_range(0..3) {
            0 => shared * w,
            1 => awkward(rng, c, wild),
            _ => w * rng.random_range(0.0f32..1.5),
        };
        values.push(v);
        weights.push(w);
    }
    (values, weights, c)
}

#[test]
fn never_exceeds_capacity_and_is_maximal() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6b6e_6170);
    let mut chosen_total = 0usize;
    for case in 0..20_000 {
        let (values, weights, c) = instance(&mut rng, true);
        let (out, load) = run(&values, &weights, c);
        let ctx = || format!("case {case}: v {values:?} w {weights:?} C {c} → {out:?}");
        // distinct indices, each a candidate
        let mut seen = [false; MAX_N];
        for &j in &out {
            let j = usize::from(j);
            assert!(!seen[j], "{}", ctx());
            seen[j] = true;
            assert!(is_candidate(values[j], weights[j], c), "{}", ctx());
        }
        chosen_total += out.len();
        assert!(load <= c || out.is_empty(), "{}", ctx());
        if !(c.is_finite() && c > 0.0) {
            assert!(out.is_empty() || c == f32::INFINITY, "{}", ctx());
            continue;
        }
        // exact: Σ chosen w ≤ C
        let sum = Exact::of(out.iter().map(|&j| weights[usize::from(j)]));
        assert_ne!(
            sum.cmp_value(&Exact::of([c])),
            Ordering::Greater,
            "{}",
            ctx()
        );
        // maximal: every unchosen candidate overflows the final load (exactly)
        for j in 0..values.len() {
            if !seen[j] && is_candidate(values[j], weights[j], c) {
                let with = sum.add(weights[j]);
                // the core may refuse a fitting item only when some weight has bits below its
                // rounding unit 2^(e−52) ≤ 2^-51·C, i.e. a weight under 2^-27·C < 1e-8·C.
                let fits = with.cmp_value(&Exact::of([c])) != Ordering::Greater;
                let tiny = weights
                    .iter()
                    .any(|&w| w.is_finite() && w > 0.0 && w < c * 1e-8);
                assert!(!fits || tiny, "{}: {j} still fits", ctx());
            }
        }
    }
    assert!(
        chosen_total > 20_000,
        "the draw must exercise real fills: {chosen_total}"
    );
}

#[test]
fn equals_the_plain_reference() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x7265_6665);
    let mut nonempty = 0;
    for case in 0..20_000 {
        let (values, weights, c) = instance(&mut rng, false);
        let (out, _) = run(&values, &weights, c);
        let want = reference(&values, &weights, c);
        assert_eq!(out, want, "case {case}: v {values:?} w {weights:?} C {c}");
        nonempty += usize::from(!out.is_empty());
    }
    assert!(nonempty > 10_000, "{nonempty}");
}

/// Brute-force optimum over all subsets (n ≤ 12), f64 sums (exact for the weights drawn).
fn brute_force(values: &[f32], weights: &[f32], c: f32) -> f64 {
    let n = values.len();
    assert!(n <= 12);
    let mut best = 0.0f64;
    let (mut vs, mut ws) = (vec![0.0f64; 1 << n], vec![0.0f64; 1 << n]);
    for mask in 1usize..1 << n {
        let low = mask.trailing_zeros() as usize;
        let rest = mask & (mask - 1);
        vs[mask] = vs[rest] + f64::from(values[low]);
        ws[mask] = ws[rest] + f64::from(weights[low]);
        if ws[mask] <= f64::from(c) && vs[mask] > best {
            best = vs[mask];
        }
    }
    best
}

fn value_of(out: &[u16], values: &[f32]) -> f64 {
    out.iter().map(|&j| f64::from(values[usize::from(j)])).sum()
}

#[test]
fn within_max_value_of_the_optimum() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x6f70_7421);
    let (mut optimal, mut cases) = (0, 0);
    for case in 0..3_000 {
        let n = rng.random_range(1..=12);
        let weights: Vec<f32> = (0..n).map(|_| rng.random_range(0.01f32..0.5)).collect();
        let values: Vec<f32> = weights
            .iter()
            .map(|&w| w * rng.random_range(0.05f32..1.0))
            .collect();
        let c = rng.random_range(0.05f32..1.5);
        let (out, _) = run(&values, &weights, c);
        let greedy = value_of(&out, &values);
        let opt = brute_force(&values, &weights, c);
        let vmax = values
            .iter()
            .zip(&weights)
            .filter(|(_, &w)| w <= c)
            .map(|(&v, _)| f64::from(v))
            .fold(0.0, f64::max);
        let ctx = format!("case {case}: v {values:?} w {weights:?} C {c}");
        assert!(greedy <= opt + 1e-12, "greedy above OPT: {ctx}");
        assert!(
            greedy >= opt - vmax - 1e-12,
            "{greedy} < {opt} − {vmax}: {ctx}"
        );
        assert!(greedy.max(vmax) >= opt / 2.0 - 1e-12, "{ctx}");
        optimal += usize::from(greedy == opt);
        cases += 1;
    }
    // not a theorem, a sanity figure: the greedy is usually optimal on such instances
    assert!(optimal * 2 > cases, "{optimal} of {cases} optimal");
}

#[test]
fn optimal_where_theory_says_so() {
    let mut rng = ChaCha8Rng::seed_from_u64(0x7468_6579);
    for case in 0..3_000 {
        let n = rng.random_range(1..=12);
        // ratio shared by every item (a power of two, so values stay exact)
        let ratio = [1.0f32, 0.5, 0.25][rng.random_range(0..3)];
        let unit = 2f32.powi(-14);
        let kind = case % 3;
        let weights: Vec<f32> = match kind {
            // divisible ("nested") sizes: each divides every larger one
            0 => {
                let mut chain = vec![1u32];
                for _ in 0..4 {
                    let last = *chain.last().unwrap();
                    chain.push(last * rng.random_range(2..=4));
                }
                (0..n)
                    .map(|_| chain[rng.random_range(0..chain.len())] as f32 * unit * 8.0)
                    .collect()
            }
            // super-increasing sizes (each above the sum of all smaller), shuffled
            1 => {
                let mut sum = 0u32;
                let mut ws: Vec<f32> = (0..n)
                    .map(|_| {
                        let w = sum + rng.random_range(1..=sum + 3);
                        sum += w;
                        w as f32 * unit
                    })
                    .collect();
                for i in (1..ws.len()).rev() {
                    ws.swap(i, rng.random_range(0..=i));
                }
                ws
            }
            // any sizes and values, with a capacity that holds all of them
            _ => (0..n)
                .map(|_| rng.random_range(1u32..4000) as f32 * unit)
                .collect(),
        };
        let total: f32 = weights.iter().sum();
        let c = if kind == 2 {
            total * rng.random_range(1.0f32..2.0)
        } else {
            (rng.random_range(0.0f32..1.2) * total / unit)
                .ceil()
                .max(1.0)
                * unit
        };
        let values: Vec<f32> = if kind == 2 {
            weights
                .iter()
                .map(|&w| w * rng.random_range(0.01f32..1.0))
                .collect()
        } else {
            weights.iter().map(|&w| w * ratio).collect()
        };
        let (out, _) = run(&values, &weights, c);
        let greedy = value_of(&out, &values);
        let opt = brute_force(&values, &weights, c);
        assert_eq!(
            greedy, opt,
            "case {case} (kind {kind}): w {weights:?} C {c} → {out:?}"
        );
    }
}
