//! Greedy knapsack for the robot's local problem (paper eq. LOCOBJ, SPEC.md §4).
//!
//! # Method
//! maximise Σ_j x_j v_j  s.t.  Σ_j w_j x_j ≤ C,  x_j ∈ {0, 1},  with v_j = (b_kj − ĥ_j)⁺ and
//! w_j = b_kj. Candidates are the tasks with a finite `v_j > 0` and a finite `w_j > 0` with
//! `w_j ≤ C` (NaN, ±∞, zero and negative entries are never candidates). They are ordered by
//! `v_j / w_j` descending, ties by larger `v_j`, then by lower index, and each is taken if it
//! still fits; the rest are skipped and the scan goes on (SPEC.md §4).
//!
//! The ratio order is exact: `v_a/w_a > v_b/w_b ⇔ v_a·w_b > v_b·w_a`, and the cross products
//! are compared exactly. Ties are ties of the real ratios, not of their f32 roundings, and
//! the comparison is a strict total order (the index breaks the last ties), so every correct
//! sort gives the same permutation. Two equivalent implementations, chosen by target (the
//! same order, tested against each other; the firmware's reports equal the host's):
//! - bare-metal targets (`target_os = "none"`: the robots' Cortex-M) compare the products as
//!   integers (a positive finite f32 is `m · 2^e` with an integer `m < 2^24`, so a product is
//!   `(m_1 m_2) · 2^(e_1 + e_2)` with a 48-bit `m_1 m_2`: one 32 × 32 → 64 multiply,
//!   `cmp_products`) where the two candidates' rounded f32 quotients `v/w` do not already
//!   decide (`ratio_before`), and sort with a bottom-up heapsort: no software double
//!   arithmetic on a single-precision FPU, 1.3 KB of code where `sort_unstable_by` takes
//!   6 KB;
//! - hosted targets multiply in f64 (exact: 48-bit significands) and use the library's
//!   `sort_unstable_by`, faster where doubles are hardware.
//!
//! # Capacity guarantee
//! The chosen weights never exceed C **in exact arithmetic**. The running load is bounded by
//! a sum of every weight rounded *up* to a multiple of `u = 2^(e−52)`, where `C < 2^e ≤ 2C`,
//! kept as an integer count of units (below 2^53, exact; the f64 sum of the same multiples
//! would be exact too), which bounds the true sum from above. A weight
//! `w ≥ 2^(e−29)` (in particular every `w ≥ 2⁻²⁸·C`) is a multiple of u and is not changed, so
//! for such weights this is the exact-arithmetic rule; smaller weights can make it refuse an
//! item only when the remaining slack is below `K·u ≤ K·2⁻⁵¹·C`. (A plain f32 running sum is not enough: 0.3f32 + 0.2f32 rounds to 0.5 but exceeds
//! 0.5f32 by 1.5·10⁻⁸.)
//!
//! # Complexity
//! O(T) to filter, O(K log K) to sort the K candidates (a heapsort, in place, no
//! allocation), O(K) to fill. The order lives in caller-provided scratch.
//!
//! # Quality
//! Every candidate fits on its own, so the classic argument applies: the greedy order is the
//! LP order, the LP optimum is at least the integer optimum OPT, and the greedy keeps the LP's
//! integral prefix, so `greedy ≥ OPT − max_j v_j` (and `max(greedy, max v) ≥ OPT / 2`). With
//! equal ratios and divisible (e.g. power-of-two) or super-increasing weights the greedy is
//! optimal. The tests check all three against brute force.

use crate::float::split;
use core::cmp::Ordering;

/// Whether (value, weight) makes a candidate under capacity `capacity`.
#[inline]
fn candidate(v: f32, w: f32, capacity: f32) -> bool {
    v.is_finite() && v > 0.0 && w.is_finite() && w > 0.0 && w <= capacity
}

/// Orders candidate `a` before `b` (SPEC.md §4): ratio descending (exact cross products,
/// compared by `cmp`: [`cmp_products`] on bare metal, behind [`ratio_before`]'s quotients,
/// [`cmp_products_f64`] on hosts),
/// then value descending, then index ascending.
#[inline]
fn before(
    values: &[f32],
    weights: &[f32],
    a: u16,
    b: u16,
    cmp: impl Fn(f32, f32, f32, f32) -> Ordering,
) -> Ordering {
    let (va, wa) = (get(values, a), get(weights, a));
    let (vb, wb) = (get(values, b), get(weights, b));
    // ratio_a > ratio_b ⇔ va·wb > vb·wa (all positive and finite); for positive floats the
    // order of the bit patterns is the order of the values
    cmp(vb, wa, va, wb)
        .then(vb.to_bits().cmp(&va.to_bits()))
        .then(a.cmp(&b))
}

/// Sorts the candidates into the order of [`before`] (module header: the implementation of
/// the target).
#[inline]
fn sort_candidates(cands: &mut [u16], values: &[f32], weights: &[f32]) {
    #[cfg(target_os = "none")]
    heap_sort(cands, |a, b| ratio_before(values, weights, a, b));
    #[cfg(not(target_os = "none"))]
    cands.sort_unstable_by(|&a, &b| before(values, weights, a, b, cmp_products_f64));
}

/// `before(..) == Less`, the heapsort's comparison on bare metal, with its fast path
/// inline: `v_a·w_b` vs `v_b·w_a` is `v_a/w_a` vs `v_b/w_b`, and correctly rounded division
/// is monotone, so two different rounded quotients are in the order of the exact ratios
/// (equal exact ratios round alike; the bit patterns of non-negative floats, ∞ included,
/// are ordered as their values). Only equal quotients go to the exact comparison and the
/// ties ([`before`] with [`cmp_products`], out of line). The same answer (tested).
#[cfg_attr(not(target_os = "none"), allow(dead_code))]
#[inline(always)]
fn ratio_before(values: &[f32], weights: &[f32], a: u16, b: u16) -> bool {
    let qa = (get(values, a) / get(weights, a)).to_bits();
    let qb = (get(values, b) / get(weights, b)).to_bits();
    if qa == qb {
        ratio_tie_before(values, weights, a, b)
    } else {
        qa > qb
    }
}

/// [`ratio_before`] for equal rounded quotients: the exact order of [`before`].
#[cfg_attr(not(target_os = "none"), allow(dead_code))]
#[inline(never)]
#[cold]
fn ratio_tie_before(values: &[f32], weights: &[f32], a: u16, b: u16) -> bool {
    before(values, weights, a, b, cmp_products) == Ordering::Less
}

/// The order of the products `a·b` and `c·d` of positive finite f32, in f64 (exact).
#[cfg_attr(target_os = "none", allow(dead_code))]
#[inline]
fn cmp_products_f64(a: f32, b: f32, c: f32, d: f32) -> Ordering {
    (f64::from(a) * f64::from(b)).total_cmp(&(f64::from(c) * f64::from(d)))
}

/// The exact order of the products `a·b` and `c·d` of positive finite f32 (module header):
/// integer significand products and exponent sums, compared by their binary magnitude
/// `⌊log2⌋` first, then by the significands aligned to the same top bit (exact: a product
/// has at most 48 bits). Zero products (never among candidates) order below all others.
#[cfg_attr(not(target_os = "none"), allow(dead_code))]
#[inline]
fn cmp_products(a: f32, b: f32, c: f32, d: f32) -> Ordering {
    let ((ma, ea), (mb, eb), (mc, ec), (md, ed)) = (split(a), split(b), split(c), split(d));
    let (p, q) = (u64::from(ma) * u64::from(mb), u64::from(mc) * u64::from(md));
    if p == 0 || q == 0 {
        return p.cmp(&q);
    }
    let (lp, lq) = (p.leading_zeros(), q.leading_zeros());
    // ⌊log2(p · 2^e)⌋ = 63 − lz(p) + e
    let mag_p = ea + eb - lp as i32;
    let mag_q = ec + ed - lq as i32;
    mag_p.cmp(&mag_q).then((p << lp).cmp(&(q << lq)))
}

#[inline]
fn get(s: &[f32], i: u16) -> f32 {
    s.get(usize::from(i)).copied().unwrap_or(0.0)
}

/// Sorts `v` ascending under `less`, a strict total order (so every correct sort gives the
/// same permutation): in-place heapsort, O(K log K) comparisons, no recursion, no
/// allocation, and a few hundred bytes of code where `sort_unstable_by` takes 6 KB on a
/// Cortex-M4 (docs/firmware.md, "int8 measurements"). The sift is Floyd's bottom-up one
/// ([`sift_down`]): about half the comparisons of the classic sift, and the same heap after
/// every step, so the same permutation even for an order with ties (tested against the
/// classic heapsort).
pub(crate) fn heap_sort<E: Copy>(v: &mut [E], mut less: impl FnMut(E, E) -> bool) {
    let n = v.len();
    for root in (0..n / 2).rev() {
        if let Some(&top) = v.get(root) {
            sift_down(v, root, top, n, &mut less);
        }
    }
    for end in (1..n).rev() {
        if let (Some(&first), Some(&last)) = (v.first(), v.get(end)) {
            set(v, end, first);
            sift_down(v, 0, last, end, &mut less);
        }
    }
}

/// `v[i] = x` where `i` is known to be in bounds: `get_mut`, so no bounds-check panic is
/// linked (`slice::swap` left one in the C image, formica-c).
#[inline(always)]
fn set<E: Copy>(v: &mut [E], i: usize, x: E) {
    if let Some(s) = v.get_mut(i) {
        *s = x;
    }
}

/// Puts `top` into the max-heap `v[root..end]` whose slot `root` it leaves free, where the
/// classic sift would (Floyd): the free slot goes down to a leaf along the larger child
/// (one comparison a level, each child moved up), then `top` climbs back while its parent
/// is not above it (usually a level or two: `top` came from the bottom). The classic sift
/// stops at the first child not above `top`; the slots below it are moved up and back down
/// here, so the heap is the same.
#[inline]
fn sift_down<E: Copy>(
    v: &mut [E],
    root: usize,
    top: E,
    end: usize,
    less: &mut impl FnMut(E, E) -> bool,
) {
    let end = end.min(v.len());
    let mut hole = root;
    loop {
        let left = 2 * hole + 1;
        let Some(&l) = v.get(left).filter(|_| left < end) else {
            break;
        };
        let (child, c) = match v.get(left + 1) {
            Some(&r) if left + 1 < end && less(l, r) => (left + 1, r),
            _ => (left, l),
        };
        set(v, hole, c);
        hole = child;
    }
    while hole > root {
        let parent = (hole - 1) / 2;
        let Some(&p) = v.get(parent) else {
            break;
        };
        if less(top, p) {
            break;
        }
        set(v, hole, p);
        hole = parent;
    }
    set(v, hole, top);
}

/// A finite capacity and the unit `u = 2^(e − 52)` of the running bound (module header).
struct Units {
    /// `e − 52`.
    exp: i32,
    /// The capacity in units (exact: an f32 `cap ≥ 2^(e−1)` is a multiple of `2^(e−24)`).
    cap: u64,
}

impl Units {
    /// The units of a positive finite `capacity` (`None` for an infinite one; candidates
    /// exist only for a positive capacity).
    fn of(capacity: f32) -> Option<Self> {
        if !(capacity.is_finite() && capacity > 0.0) {
            return None;
        }
        let (m, e) = split(capacity);
        // cap = m · 2^e < 2^(e + bits(m)) = 2^E, E − 52 the unit's exponent
        let big_e = e + (32 - m.leading_zeros()) as i32;
        Some(Self {
            exp: big_e - 52,
            cap: u64::from(m) << ((e - (big_e - 52)) as u32 & 63),
        })
    }

    /// `⌈w / u⌉` for a weight `0 < w ≤ cap` (so `w / u < 2^52`).
    fn up(&self, w: f32) -> u64 {
        let (m, e) = split(w);
        let sh = e - self.exp;
        if sh >= 0 {
            u64::from(m) << (sh as u32 & 63)
        } else if sh > -32 {
            let s = (-sh) as u32;
            (u64::from(m) + (1u64 << s) - 1) >> s
        } else {
            // 0 < w < u: one unit
            1
        }
    }
}

/// The candidates of [`greedy_fill`] in its order (module header): writes them to the front
/// of `order` and returns their count. Only the first
/// `min(values.len(), weights.len(), order.len(), 65535)` tasks are considered.
///
/// # Examples
/// ```
/// use formica_core::knapsack::rank;
/// let mut order = [0u16; 3];
/// // ratios 1, 0.5, 1: equal ratios go by the larger value; task 1 last
/// let k = rank(&[0.25, 0.1, 0.3], &[0.25, 0.2, 0.3], 0.5, &mut order);
/// assert_eq!(&order[..k], &[2, 0, 1]);
/// ```
pub fn rank(values: &[f32], weights: &[f32], capacity: f32, order: &mut [u16]) -> usize {
    let n = values
        .len()
        .min(weights.len())
        .min(order.len())
        .min(usize::from(u16::MAX));
    let mut k = 0usize;
    for (j, (&v, &w)) in values.iter().zip(weights.iter()).take(n).enumerate() {
        if candidate(v, w, capacity) {
            if let Some(slot) = order.get_mut(k) {
                // j < n ≤ 65535
                *slot = j as u16;
                k += 1;
            }
        }
    }
    sort_candidates(order.get_mut(..k).unwrap_or_default(), values, weights);
    k
}

/// [`rank`], then the tasks that fit on their own (`0 < w_j ≤ capacity`, finite) but are no
/// candidates (no positive value), by weight descending, ties by lower index: a robot's whole
/// preference order, the knapsack's candidates first. Returns the count written to `order`.
///
/// # Examples
/// ```
/// use formica_core::knapsack::preference_order;
/// let mut order = [0u16; 4];
/// // task 0 is the only candidate; 1 and 3 fit but have no value; 2 is too heavy
/// let k = preference_order(&[0.1, 0.0, 0.9, 0.0], &[0.2, 0.1, 0.9, 0.3], 0.5, &mut order);
/// assert_eq!(&order[..k], &[0, 3, 1]);
/// ```
pub fn preference_order(
    values: &[f32],
    weights: &[f32],
    capacity: f32,
    order: &mut [u16],
) -> usize {
    let k1 = rank(values, weights, capacity, order);
    let n = values
        .len()
        .min(weights.len())
        .min(order.len())
        .min(usize::from(u16::MAX));
    let mut k = k1;
    for (j, (&v, &w)) in values.iter().zip(weights.iter()).take(n).enumerate() {
        if !candidate(v, w, capacity) && candidate(w, w, capacity) {
            if let Some(slot) = order.get_mut(k) {
                *slot = j as u16;
                k += 1;
            }
        }
    }
    // equal ratios (w/w): by the larger weight, then the lower index
    sort_candidates(order.get_mut(k1..k).unwrap_or_default(), weights, weights);
    k
}

/// Greedy fill (module header). `values[j]`, `weights[j]` for every task; `order` is scratch
/// of at least `values.len()` entries; the chosen indices are pushed to `out` (cleared first),
/// in the order they were taken. Returns the load `Σ w_j` of the chosen tasks (≤ `capacity`).
///
/// Only the first `min(values.len(), weights.len(), order.len(), 65535)` tasks are
/// considered, and a candidate that fits but finds `out` full is skipped, so the function
/// cannot fail; [`crate::decide()`] passes buffers large enough for all tasks. A `capacity` that
/// is NaN, zero or negative admits no candidate.
///
/// # Examples
/// ```
/// use formica_core::knapsack::greedy_fill;
/// let values = [0.25, 0.125, 0.1875, 0.0];
/// let weights = [0.25, 0.125, 0.1875, 0.0625];
/// let mut order = [0u16; 4];
/// let mut out = heapless::Vec::<u16, 4>::new();
/// // all ratios are 1, so the larger value goes first: 0 (load 0.25), then 2 (0.4375), then
/// // 1 (0.5625 > 0.5, skipped); 3 has no value.
/// let load = greedy_fill(&values, &weights, 0.5, &mut order, &mut out);
/// assert_eq!(out.as_slice(), &[0, 2]);
/// assert_eq!(load, 0.4375);
/// ```
pub fn greedy_fill<const K: usize>(
    values: &[f32],
    weights: &[f32],
    capacity: f32,
    order: &mut [u16],
    out: &mut heapless::Vec<u16, K>,
) -> f32 {
    out.clear();
    fill_with(values, weights, capacity, order, |j| out.push(j).is_ok())
}

/// [`greedy_fill`] into a caller's slice: the chosen indices are written to `out[0..k]`, in
/// the order taken, and `(k, load)` is returned. The same fill, bit for bit; a candidate that
/// fits but finds `out` full is skipped. For callers that size their buffers at run time
/// (the C interface, formica-c).
///
/// # Examples
/// ```
/// use formica_core::knapsack::greedy_fill_into;
/// let values = [0.25, 0.125, 0.1875, 0.0];
/// let weights = [0.25, 0.125, 0.1875, 0.0625];
/// let (mut order, mut out) = ([0u16; 4], [0u16; 4]);
/// let (k, load) = greedy_fill_into(&values, &weights, 0.5, &mut order, &mut out);
/// assert_eq!(&out[..k], &[0, 2]);
/// assert_eq!(load, 0.4375);
/// ```
pub fn greedy_fill_into(
    values: &[f32],
    weights: &[f32],
    capacity: f32,
    order: &mut [u16],
    out: &mut [u16],
) -> (usize, f32) {
    let mut k = 0usize;
    let load = fill_with(values, weights, capacity, order, |j| match out.get_mut(k) {
        Some(slot) => {
            *slot = j;
            k += 1;
            true
        }
        None => false,
    });
    (k, load)
}

/// The fill of [`greedy_fill`]; `push` takes a chosen index and says whether it was kept.
#[inline(always)]
fn fill_with(
    values: &[f32],
    weights: &[f32],
    capacity: f32,
    order: &mut [u16],
    mut push: impl FnMut(u16) -> bool,
) -> f32 {
    let k = rank(values, weights, capacity, order);
    let cands = order.get(..k).unwrap_or_default();

    // weights in units u = 2^(e − 52), e with cap < 2^e ≤ 2·cap, rounded up (module header):
    // integers below 2^53, summed exactly; an infinite capacity needs no bound (every finite
    // candidate fits)
    let units = Units::of(capacity);
    let mut bound = 0u64; // Σ of rounded-up weights in units: exact, ≥ the true load
    let mut load = 0.0f64; // Σ of the weights, ≤ bound · u
    for &j in cands.iter() {
        let w = get(weights, j);
        let fits = match &units {
            Some(u) => {
                let next = bound + u.up(w);
                let ok = next <= u.cap;
                if ok && push(j) {
                    bound = next;
                    true
                } else {
                    false
                }
            }
            None => push(j),
        };
        if fits {
            load += f64::from(w);
        }
    }
    // load ≤ bound ≤ cap and cap is an f32, so the rounding to f32 stays ≤ capacity.
    load as f32
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    fn fill(values: &[f32], weights: &[f32], c: f32) -> (heapless::Vec<u16, 16>, f32) {
        let mut order = [0u16; 16];
        let mut out = heapless::Vec::new();
        let load = greedy_fill(values, weights, c, &mut order, &mut out);
        (out, load)
    }

    #[test]
    fn fill_into_a_slice_equals_the_vec_fill() {
        let mut z = 11u64;
        let mut next = move || {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((z >> 40) as f32) / (1u64 << 24) as f32
        };
        for round in 0..2000 {
            let n = 1 + round % 16;
            let values: std::vec::Vec<f32> = (0..n).map(|_| next() - 0.2).collect();
            let weights: std::vec::Vec<f32> = (0..n).map(|_| next()).collect();
            let c = next() * 3.0;
            let (want, load) = fill(&values, &weights, c);
            let mut order = [0u16; 16];
            let mut out = [u16::MAX; 16];
            let (k, l) = greedy_fill_into(&values, &weights, c, &mut order, &mut out);
            assert_eq!(&out[..k], want.as_slice(), "round {round}");
            assert_eq!(l.to_bits(), load.to_bits());
            // a short output keeps the first candidates that fit, as a full Vec does
            let mut short = [0u16; 1];
            let (k1, _) = greedy_fill_into(&values, &weights, c, &mut order, &mut short);
            assert_eq!(&short[..k1], &want[..want.len().min(1)]);
        }
    }

    #[test]
    fn integer_products_order_as_the_exact_f64_products() {
        let mut z = 7u64;
        let mut next = move || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut v = z;
            v = (v ^ (v >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            v = (v ^ (v >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            v ^ (v >> 31)
        };
        // positive finite floats: random bit patterns, and nearby ones (ties and one-ulp
        // differences), subnormals and the extremes included
        let special = [
            f32::MIN_POSITIVE,
            f32::from_bits(1),
            f32::from_bits(0x7f_ffff),
            f32::MAX,
            1.0,
            0.5,
            1.0 / 3.0,
            3.0,
        ];
        let mut pick = |k: u64| -> f32 {
            match k % 4 {
                0 => special[(k >> 2) as usize % special.len()],
                1 => f32::from_bits(1 + (next() as u32) % 0x7f7f_ffff),
                2 => f32::from_bits(0x3e00_0000 + (next() as u32) % 0x0200_0000),
                _ => f32::from_bits(1 + (next() as u32) % 0x00ff_ffff),
            }
        };
        for k in 0..400_000u64 {
            let (a, b, c) = (pick(k), pick(k >> 3), pick(k >> 5));
            // d: random, or the one that makes c·d close to a·b
            let d = if k % 3 == 0 {
                let t = (f64::from(a) * f64::from(b) / f64::from(c)) as f32;
                let t = f32::from_bits(t.to_bits().wrapping_add((k % 5) as u32).wrapping_sub(2));
                if t.is_finite() && t > 0.0 {
                    t
                } else {
                    1.0
                }
            } else {
                pick(k >> 7)
            };
            let want = cmp_products_f64(a, b, c, d);
            assert_eq!(cmp_products(a, b, c, d), want, "{a:e} {b:e} {c:e} {d:e}");
            // the bare-metal comparison of candidates (value, weight) = (c, b) and (a, d):
            // c·d vs a·b by their quotients c/b and a/d, then the exact products and ties
            let (values, weights) = ([c, a], [b, d]);
            assert_eq!(
                ratio_before(&values, &weights, 0, 1),
                before(&values, &weights, 0, 1, cmp_products_f64) == Ordering::Less,
                "{a:e} {b:e} {c:e} {d:e}"
            );
        }
        // exact ties of different factorisations
        assert_eq!(cmp_products(0.75, 2.0, 1.5, 1.0), Ordering::Equal);
        assert_eq!(
            cmp_products(f32::from_bits(1), 4.0, f32::from_bits(2), 2.0),
            Ordering::Equal
        );
    }

    /// The f64 definition of the bound: `ceil(w / u) · u` with `u = 2^(e − 52)` (frexp).
    fn f64_units(capacity: f32, w: f32) -> (f64, f64) {
        let (_, e) = libm::frexp(f64::from(capacity));
        let unit = libm::ldexp(1.0, e - 52);
        (libm::ceil(f64::from(w) / unit), f64::from(capacity) / unit)
    }

    #[test]
    fn integer_units_equal_the_f64_rounding() {
        let mut z = 5u64;
        let mut next = move || {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (z >> 32) as u32
        };
        for k in 0..200_000u32 {
            // capacities and weights over the whole positive range, subnormals included,
            // and weights near the capacity's scale
            let cap = f32::from_bits(1 + next() % 0x7f7f_ffff);
            let w = match k % 3 {
                0 => f32::from_bits(1 + next() % cap.to_bits()),
                1 => cap * (next() as f32 / u32::MAX as f32),
                _ => f32::from_bits(cap.to_bits().saturating_sub(next() % (1 << 26))),
            };
            if !(w > 0.0 && w <= cap) {
                continue;
            }
            let u = Units::of(cap).expect("finite");
            let (want_w, want_cap) = f64_units(cap, w);
            assert_eq!(u.up(w) as f64, want_w, "w {w:e} cap {cap:e}");
            assert_eq!(u.cap as f64, want_cap, "cap {cap:e}");
        }
        assert!(Units::of(f32::INFINITY).is_none() && Units::of(0.0).is_none());
    }

    #[test]
    fn heap_sort_sorts_like_the_library() {
        let mut z = 11u64;
        let mut next = move || {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (z >> 33) as u32
        };
        for n in (0..40).chain([63, 64, 65, 200, 1000]) {
            for _ in 0..20 {
                // keys with many ties, broken by index: a strict total order on indices
                let keys: std::vec::Vec<u32> = (0..n).map(|_| next() % 7).collect();
                let key = |i: u16| (keys[usize::from(i)], i);
                let mut v: std::vec::Vec<u16> = (0..n as u16).collect();
                // a shuffled start
                for i in (1..v.len()).rev() {
                    v.swap(i, next() as usize % (i + 1));
                }
                let mut want = v.clone();
                want.sort_unstable_by_key(|&i| key(i));
                heap_sort(&mut v, |a, b| key(a) < key(b));
                assert_eq!(v, want, "n {n}");
            }
        }
    }

    /// The classic heapsort (the sift stops at the first child not above the moving
    /// element): the reference order of [`heap_sort`].
    fn classic_heap_sort(v: &mut [u16], mut less: impl FnMut(u16, u16) -> bool) {
        fn sift(
            v: &mut [u16],
            mut root: usize,
            end: usize,
            less: &mut impl FnMut(u16, u16) -> bool,
        ) {
            loop {
                let left = 2 * root + 1;
                if left >= end {
                    return;
                }
                let child = if left + 1 < end && less(v[left], v[left + 1]) {
                    left + 1
                } else {
                    left
                };
                if !less(v[root], v[child]) {
                    return;
                }
                v.swap(root, child);
                root = child;
            }
        }
        let n = v.len();
        for root in (0..n / 2).rev() {
            sift(v, root, n, &mut less);
        }
        for end in (1..n).rev() {
            v.swap(0, end);
            sift(v, 0, end, &mut less);
        }
    }

    /// A shuffled `0..n` and `n` keys of `distinct` values (1: all equal).
    fn shuffled_with_keys(
        n: usize,
        distinct: u32,
        next: &mut impl FnMut() -> u32,
    ) -> (std::vec::Vec<u16>, std::vec::Vec<u32>) {
        let keys = (0..n).map(|_| next() % distinct).collect();
        let mut v: std::vec::Vec<u16> = (0..n).map(|i| i as u16).collect();
        for i in (1..v.len()).rev() {
            v.swap(i, next() as usize % (i + 1));
        }
        (v, keys)
    }

    #[test]
    fn bottom_up_heap_sort_equals_the_classic_one() {
        let mut z = 23u64;
        let mut next = move || {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (z >> 33) as u32
        };
        // orders with ties (keys alone, not broken by index: the permutation depends on the
        // algorithm, and must be the classic one), all keys equal, strict orders; T = 0, 1,
        // the small sizes, the firmware's T = 64 and 4096, and the largest T (65535)
        let sizes = (0..70).chain([127, 128, 129, 1000, 4096]);
        for n in sizes {
            for distinct in [1, 2, 7, 1 << 20] {
                let (v, keys) = shuffled_with_keys(n, distinct, &mut next);
                let key = |i: u16| keys[usize::from(i)];
                let (mut got, mut want) = (v.clone(), v);
                heap_sort(&mut got, |a, b| key(a) < key(b));
                classic_heap_sort(&mut want, |a, b| key(a) < key(b));
                assert_eq!(got, want, "n {n}, {distinct} keys");
                assert!(got.windows(2).all(|w| key(w[0]) <= key(w[1])));
            }
        }
        for distinct in [1, 3, u32::MAX] {
            let (v, keys) = shuffled_with_keys(65535, distinct, &mut next);
            let key = |i: u16| keys[usize::from(i)];
            let (mut got, mut want) = (v.clone(), v);
            heap_sort(&mut got, |a, b| key(a) < key(b));
            classic_heap_sort(&mut want, |a, b| key(a) < key(b));
            assert_eq!(got, want, "T = 65535, {distinct} keys");
        }
    }

    proptest::proptest! {
        #[test]
        fn bottom_up_heap_sort_equals_the_classic_one_on_any_keys(
            keys in proptest::collection::vec(0u8..4, 0..300),
        ) {
            let key = |i: u16| keys[usize::from(i)];
            let mut got: std::vec::Vec<u16> = (0..keys.len() as u16).rev().collect();
            let mut want = got.clone();
            heap_sort(&mut got, |a, b| key(a) < key(b));
            classic_heap_sort(&mut want, |a, b| key(a) < key(b));
            proptest::prop_assert_eq!(got, want);
        }
    }

    /// Random candidates with many exact ratio ties (the same ratio from different
    /// factorisations, equal values, equal pairs) and some no-candidates.
    fn tied_candidates(
        n: usize,
        next: &mut impl FnMut() -> u32,
    ) -> (std::vec::Vec<f32>, std::vec::Vec<f32>) {
        let ratios = [1.0f32, 0.5, 0.75, 1.0 / 3.0, 0.1, 2.0];
        let mut values = std::vec::Vec::with_capacity(n);
        let mut weights = std::vec::Vec::with_capacity(n);
        for _ in 0..n {
            let (v, w) = match next() % 6 {
                0 => (0.0, 0.25),
                1 => {
                    let w = (1 + next() % 8) as f32 / 16.0;
                    (w * ratios[next() as usize % ratios.len()], w)
                }
                2 => (0.125, 0.25),
                3 => {
                    let w = f32::from_bits(0x3c00_0000 + next() % 0x0300_0000);
                    (w * f32::from_bits(0x3e00_0000 + next() % 0x0100_0000), w)
                }
                4 => (f32::from_bits(1 + next() % 0x00ff_ffff), 0.5),
                _ => ((next() % 5) as f32 / 8.0, (1 + next() % 4) as f32 / 8.0),
            };
            values.push(v);
            weights.push(w);
        }
        (values, weights)
    }

    #[test]
    fn bare_metal_candidate_sort_equals_the_host_sort() {
        let mut z = 31u64;
        let mut next = move || {
            z = z
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (z >> 33) as u32
        };
        for n in (1..70).chain([200, 4096]) {
            for _ in 0..10 {
                let (values, weights) = tied_candidates(n, &mut next);
                let cands: std::vec::Vec<u16> = (0..n as u16)
                    .filter(|&j| candidate(values[usize::from(j)], weights[usize::from(j)], 1.0))
                    .collect();
                let (mut got, mut want) = (cands.clone(), cands);
                heap_sort(&mut got, |a, b| ratio_before(&values, &weights, a, b));
                want.sort_unstable_by(|&a, &b| before(&values, &weights, a, b, cmp_products_f64));
                assert_eq!(got, want, "n {n}");
            }
        }
        // all equal: the index decides
        let (values, weights) = ([0.25f32; 64], [0.5f32; 64]);
        let mut all: std::vec::Vec<u16> = (0..64).rev().collect();
        heap_sort(&mut all, |a, b| ratio_before(&values, &weights, a, b));
        assert!(all.iter().copied().eq(0..64));
    }

    #[test]
    fn order_and_ties_by_hand() {
        // ratios: 0 → 0.5, 1 → 0.8, 2 → 0.8, 3 → 0.8 (v 0.08 / w 0.1), 4 → 1.0
        // order: 4 (ratio 1), then ratio 0.8: 1 and 2 have v = 0.16, 3 has v = 0.08 →
        // 1, 2 (lower index first), 3; then 0.
        let values = [0.05, 0.16, 0.16, 0.08, 0.1];
        let weights = [0.1, 0.2, 0.2, 0.1, 0.1];
        // capacity 0.55: take 4 (0.1), 1 (0.3), 2 (0.5); 3 and 0 (0.6 > 0.55) are skipped.
        let (out, load) = fill(&values, &weights, 0.55);
        assert_eq!(out.as_slice(), &[4, 1, 2]);
        assert!((load - 0.5).abs() < 1e-6);
        // capacity 1: everything, in that order
        let (out, _) = fill(&values, &weights, 1.0);
        assert_eq!(out.as_slice(), &[4, 1, 2, 3, 0]);
    }

    #[test]
    fn skips_and_goes_on() {
        // 0 goes first (ratio 2), then 1 (ratio 1, w 0.4) does not fit (0.3 + 0.4 > 0.5) and
        // is skipped, then 2 (ratio 0.5, w 0.2) still fits: 0.3 + 0.2 ≤ 0.5 needs exact
        // arithmetic, and 0.3f32 + 0.2f32 > 0.5f32, so use 0.25 + 0.25 instead.
        let values = [0.5, 0.4, 0.125];
        let weights = [0.25, 0.4, 0.25];
        let (out, load) = fill(&values, &weights, 0.5);
        assert_eq!(out.as_slice(), &[0, 2]);
        assert_eq!(load, 0.5);
    }

    #[test]
    fn exact_capacity() {
        // 0.3f32 + 0.2f32 = 0.50000001490116… > 0.5f32 in exact arithmetic: only one fits.
        let (out, load) = fill(&[0.3, 0.2], &[0.3, 0.2], 0.5);
        assert_eq!(out.as_slice(), &[0]);
        assert!(load <= 0.5);
        // 0.25 + 0.25 = 0.5 exactly: both fit
        let (out, load) = fill(&[0.25, 0.25], &[0.25, 0.25], 0.5);
        assert_eq!(out.as_slice(), &[0, 1]);
        assert_eq!(load, 0.5);
    }

    #[test]
    fn ratio_ties_are_exact() {
        // v0/w0 = t (t = 1/3 in f32); v1 = t + 2^-25 (one ulp more), w1 = 1 + 2^-23.
        // Exactly, v1/w1 = (t + 2^-25)/(1 + 2^-23) < t because v1·w0 = t + 2^-25 is below
        // v0·w1 = t + t·2^-23 = t + 1.33·2^-25; but in f32 the division v1/w1 rounds to t, a
        // false tie that "larger value first" would break the other way.
        let t = 1.0f32 / 3.0;
        let v = [t, f32::from_bits(t.to_bits() + 1)];
        let w = [1.0f32, 1.0 + f32::EPSILON];
        assert_eq!(v[1] / w[1], v[0] / w[0], "premise: the f32 ratios tie");
        assert!(f64::from(v[1]) * f64::from(w[0]) < f64::from(v[0]) * f64::from(w[1]));
        let (out, _) = fill(&v, &w, 10.0);
        assert_eq!(out.as_slice(), &[0, 1]);
    }

    #[test]
    fn bad_entries_and_capacities() {
        let values = [f32::NAN, 0.5, f32::INFINITY, 0.2, -0.1, 0.0, 0.3];
        let weights = [0.1, f32::NAN, 0.1, f32::INFINITY, 0.1, 0.1, 0.0];
        for c in [1.0f32, f32::INFINITY] {
            let (out, load) = fill(&values, &weights, c);
            assert!(out.is_empty(), "{out:?}");
            assert_eq!(load, 0.0);
        }
        for c in [0.0f32, -1.0, f32::NAN, f32::NEG_INFINITY] {
            let (out, _) = fill(&[0.1], &[0.1], c);
            assert!(out.is_empty());
        }
        // a weight above capacity is never taken, the scan goes on
        let (out, _) = fill(&[0.9, 0.1], &[0.9, 0.1], 0.5);
        assert_eq!(out.as_slice(), &[1]);
        // infinite capacity takes every finite candidate
        let (out, _) = fill(&[1e30, 0.1], &[1e30, 3e38], f32::INFINITY);
        assert_eq!(out.as_slice(), &[0, 1]);
    }

    #[test]
    fn short_buffers_never_fail() {
        let values = [0.1f32; 8];
        let weights = [0.1f32; 8];
        let mut order = [0u16; 3];
        let mut out = heapless::Vec::<u16, 2>::new();
        let load = greedy_fill(&values, &weights, 10.0, &mut order, &mut out);
        assert_eq!(out.as_slice(), &[0, 1]);
        assert!((load - 0.2).abs() < 1e-7);
        let load = greedy_fill(&values[..0], &weights, 10.0, &mut order, &mut out);
        assert!(out.is_empty() && load == 0.0);
    }
}
