//! Greedy knapsack for the robot's local problem (paper eq. LOCOBJ, SPEC.md §4).
//!
//! maximise Σ_j x_j v_j  s.t.  Σ_j w_j x_j ≤ C,  x_j ∈ {0, 1},  with v_j = (b_kj − ĥ_j)⁺ and
//! w_j = b_kj. Candidates are the tasks with `v_j > 0` and `w_j ≤ C`; they are ordered by
//! `v_j / w_j` descending, ties by larger `v_j`, then by lower index (a total order, so the
//! unstable sort of `core` is deterministic), and each is taken if it still fits; the rest are
//! skipped and the scan goes on.
//!
//! Cost: O(T) to filter, O(K log K) to sort the K candidates, O(K) to fill; no allocation
//! (the order lives in caller-provided scratch). The result never exceeds the capacity: the
//! running load is compared in f32 exactly as it is accumulated.

use core::cmp::Ordering;

/// Orders candidate `a` before `b` (SPEC.md §4): ratio descending, then value descending,
/// then index ascending.
#[inline]
fn before(values: &[f32], weights: &[f32], a: u16, b: u16) -> Ordering {
    let (va, wa) = (get(values, a), get(weights, a));
    let (vb, wb) = (get(values, b), get(weights, b));
    // v_a / w_a > v_b / w_b  ⇔  v_a · w_b > v_b · w_a for positive weights; the division form
    // is used so that the order is exactly the SPEC's, including f32 rounding of the ratio.
    let (ra, rb) = (va / wa, vb / wb);
    rb.total_cmp(&ra).then(vb.total_cmp(&va)).then(a.cmp(&b))
}

#[inline]
fn get(s: &[f32], i: u16) -> f32 {
    s.get(usize::from(i)).copied().unwrap_or(0.0)
}

/// Greedy fill. `values[j]`, `weights[j]` for every task; `order` is scratch of at least
/// `values.len()` entries; the chosen indices are pushed to `out` (cleared first), in the
/// order they were taken. Returns the load `Σ w_j` of the chosen tasks.
///
/// Tasks beyond `order.len()` or beyond `out`'s capacity are never considered, so the
/// function cannot fail; [`crate::decide`] guarantees both are large enough.
///
/// # Examples
/// ```
/// use formica_core::knapsack::greedy_fill;
/// let values = [0.3, 0.2, 0.25, 0.0];
/// let weights = [0.3, 0.2, 0.25, 0.1];
/// let mut order = [0u16; 4];
/// let mut out = heapless::Vec::<u16, 4>::new();
/// // all ratios are 1, so the larger value goes first: 0 (0.3), then 2 (0.25 > 0.2 left? no,
/// // 0.3 + 0.25 = 0.55 > 0.5), then 1 (0.3 + 0.2 = 0.5 fits); 3 has no value.
/// let load = greedy_fill(&values, &weights, 0.5, &mut order, &mut out);
/// assert_eq!(out.as_slice(), &[0, 1]);
/// assert!(load <= 0.5);
/// ```
pub fn greedy_fill<const K: usize>(
    values: &[f32],
    weights: &[f32],
    capacity: f32,
    order: &mut [u16],
    out: &mut heapless::Vec<u16, K>,
) -> f32 {
    out.clear();
    let n = values
        .len()
        .min(weights.len())
        .min(order.len())
        .min(usize::from(u16::MAX));
    let mut k = 0usize;
    for j in 0..n {
        let (v, w) = (get(values, j as u16), get(weights, j as u16));
        // `v > 0` and `w > 0` also reject NaN.
        if v > 0.0 && w > 0.0 && w <= capacity {
            if let Some(slot) = order.get_mut(k) {
                *slot = j as u16;
                k += 1;
            }
        }
    }
    let cands = order.get_mut(..k).unwrap_or_default();
    cands.sort_unstable_by(|&a, &b| before(values, weights, a, b));
    let mut load = 0.0f32;
    for &j in cands.iter() {
        let w = get(weights, j);
        let next = load + w;
        if next <= capacity && out.push(j).is_ok() {
            load = next;
        }
    }
    load
}
