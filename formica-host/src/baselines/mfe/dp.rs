//! The 0/1 knapsack of one best response (docs/mean-field-equilibrium.md §3):
//! `max Σ_j v_j x_j  s.t.  Σ_j b_j x_j ≤ C` by dynamic programming over a capacity grid.
//!
//! Method: candidates are the tasks with a finite `v_j > 0` and `0 < b_j ≤ C`; if there are
//! more than `L + L/2`, the best by `v/b` are kept — at least `L`, and more (doubling, up to
//! 8 L) until their weights add up to `cover · C`, since at the large preset the best ratios
//! belong to many tiny bids — together with the `L/2` best by `v` (ties by lower index, so
//! the set is unique). Weights are rounded **up** to whole cells of
//! `C / cells`, so every solution is feasible in exact arithmetic; the DP over the cells is
//! then exact. Cost O(T) to filter, O(T) selection, O(K · cells) for the DP with K ≤ 8.5 L
//! candidates; the buffers live in [`Dp`] and are reused, so a solve allocates nothing once
//! they have grown.
//!
//! Loss against the exact knapsack: at most half a cell per chosen item on average (the
//! rounding), plus what the candidate cut removes (nothing when K ≤ 1.5 L).

/// Reusable buffers and settings of the DP knapsack.
#[derive(Debug, Clone)]
pub struct Dp {
    cells: usize,
    limit: usize,
    cover: f64,
    best: Vec<f32>,
    next: Vec<f32>,
    keep: Vec<u8>,
    cand: Vec<u32>,
    by_value: Vec<u32>,
    keys: Vec<u64>,
    cell_w: Vec<usize>,
}

impl Dp {
    /// A solver with `cells` capacity cells, candidate limit `limit` (both ≥ 1) and
    /// weight cover `cover` (module header).
    pub fn new(cells: usize, limit: usize, cover: f64) -> Self {
        Self {
            cells: cells.max(1),
            limit: limit.max(1),
            cover: if cover.is_finite() {
                cover.max(0.0)
            } else {
                0.0
            },
            best: Vec::new(),
            next: Vec::new(),
            keep: Vec::new(),
            cand: Vec::new(),
            by_value: Vec::new(),
            keys: Vec::new(),
            cell_w: Vec::new(),
        }
    }

    /// Solves the knapsack over `values[j]`, `weights[j]` with capacity `cap`; the chosen
    /// task indices are appended to `out` in ascending order. Returns `Σ v_j` of the choice.
    pub fn solve(&mut self, values: &[f32], weights: &[f32], cap: f32, out: &mut Vec<u32>) -> f64 {
        self.cand.clear();
        for (j, (&v, &w)) in values.iter().zip(weights).enumerate() {
            if v.is_finite() && v > 0.0 && w.is_finite() && w > 0.0 && w <= cap {
                self.cand.push(j as u32);
            }
        }
        if self.cand.is_empty() {
            return 0.0;
        }
        self.cut(values, weights, cap);
        let g = self.cells;
        let unit = f64::from(cap) / g as f64;
        self.cell_w.clear();
        for &j in &self.cand {
            let w = f64::from(weights[j as usize]);
            self.cell_w.push(((w / unit).ceil() as usize).max(1));
        }
        let k = self.cand.len();
        self.best.clear();
        self.best.resize(g + 1, 0.0);
        self.next.clear();
        self.next.resize(g + 1, 0.0);
        self.keep.clear();
        self.keep.resize(k * (g + 1), 0);
        for (n, (&j, &a)) in self.cand.iter().zip(&self.cell_w).enumerate() {
            if a > g {
                self.next.copy_from_slice(&self.best);
                continue;
            }
            let v = values[j as usize];
            let keep = &mut self.keep[n * (g + 1)..(n + 1) * (g + 1)];
            self.next[..a].copy_from_slice(&self.best[..a]);
            let (from, stay) = (&self.best[..=g - a], &self.best[a..]);
            for (((nx, kp), &b), &f) in self.next[a..]
                .iter_mut()
                .zip(keep[a..].iter_mut())
                .zip(stay)
                .zip(from)
            {
                let c = f + v;
                let take = c > b;
                *nx = if take { c } else { b };
                *kp = u8::from(take);
            }
            std::mem::swap(&mut self.best, &mut self.next);
        }
        let start = out.len();
        let mut cell = g;
        let mut total = 0.0f64;
        for n in (0..k).rev() {
            if self.keep[n * (g + 1) + cell] != 0 {
                let j = self.cand[n];
                out.push(j);
                total += f64::from(values[j as usize]);
                cell -= self.cell_w[n];
            }
        }
        out[start..].reverse();
        total
    }

    /// Keeps the best candidates by ratio — at least `L`, more until their weights sum to
    /// `cover · C` (at most `8 L`) — and the `L/2` best by value, sorted by index. Keys are
    /// packed into `u64` (order-preserving bits of the positive f32 key, inverted for
    /// "descending", then the index), so the selections compare integers.
    fn cut(&mut self, values: &[f32], weights: &[f32], cap: f32) {
        let (l1, l2) = (self.limit, self.limit / 2);
        if self.cand.len() <= l1 + l2 {
            return;
        }
        let pack = |key: f32, j: u32| (u64::from(!key.to_bits()) << 32) | u64::from(j);
        self.keys.clear();
        self.keys.extend(self.cand.iter().map(|&j| {
            let (v, w) = (values[j as usize], weights[j as usize]);
            pack(v / w, j)
        }));
        let need = f64::from(cap) * self.cover;
        let most = (8 * l1).min(self.keys.len());
        let mut l = l1.min(self.keys.len());
        loop {
            self.keys.select_nth_unstable(l - 1);
            let load: f64 = self.keys[..l]
                .iter()
                .map(|&k| f64::from(weights[(k as u32) as usize]))
                .sum();
            if load >= need || l >= most {
                break;
            }
            l = (2 * l).min(most);
        }
        let mut chosen: Vec<u32> = std::mem::take(&mut self.by_value);
        chosen.clear();
        chosen.extend(self.keys[..l].iter().map(|&k| k as u32));
        if l2 > 0 {
            self.keys.clear();
            self.keys
                .extend(self.cand.iter().map(|&j| pack(values[j as usize], j)));
            self.keys.select_nth_unstable(l2 - 1);
            chosen.extend(self.keys[..l2].iter().map(|&k| k as u32));
        }
        chosen.sort_unstable();
        chosen.dedup();
        std::mem::swap(&mut self.cand, &mut chosen);
        self.by_value = chosen;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over all subsets (n ≤ 16), weights rounded up as the DP does.
    fn brute(values: &[f32], weights: &[f32], cap: f32, cells: usize) -> f64 {
        let unit = f64::from(cap) / cells as f64;
        let n = values.len();
        let mut best = 0.0f64;
        for mask in 0u32..(1 << n) {
            let (mut w, mut v) = (0usize, 0.0f64);
            for j in 0..n {
                if mask & (1 << j) != 0 {
                    if !(values[j] > 0.0 && weights[j] <= cap) {
                        w = usize::MAX / 2;
                    }
                    w += (f64::from(weights[j]) / unit).ceil() as usize;
                    v += f64::from(values[j]);
                }
            }
            if w <= cells && v > best {
                best = v;
            }
        }
        best
    }

    #[test]
    fn matches_brute_force_and_is_feasible() {
        let mut s = 12345u64;
        let mut rnd = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut dp = Dp::new(200, 48, 2.0);
        for _ in 0..200 {
            let n = 12;
            let weights: Vec<f32> = (0..n).map(|_| 0.01 + 0.3 * rnd()).collect();
            let values: Vec<f32> = weights.iter().map(|w| w * (0.2 + rnd())).collect();
            let mut out = Vec::new();
            let got = dp.solve(&values, &weights, 0.5, &mut out);
            let want = brute(&values, &weights, 0.5, 200);
            assert!((got - want).abs() < 1e-6, "{got} vs {want}");
            let load: f64 = out.iter().map(|&j| f64::from(weights[j as usize])).sum();
            assert!(load <= 0.5 + 1e-9);
            let sum: f64 = out.iter().map(|&j| f64::from(values[j as usize])).sum();
            assert!((sum - got).abs() < 1e-9);
            assert!(out.windows(2).all(|w| w[0] < w[1]));
        }
    }

    #[test]
    fn junk_and_heavy_items_are_never_taken() {
        let values = [f32::NAN, 1.0, 0.0, -1.0, 0.3, f32::INFINITY];
        let weights = [0.1, 0.6, 0.1, 0.1, 0.2, 0.1];
        let mut dp = Dp::new(100, 4, 2.0);
        let mut out = Vec::new();
        let v = dp.solve(&values, &weights, 0.5, &mut out);
        assert_eq!(out, vec![4]);
        assert!((v - 0.3).abs() < 1e-7);
        out.clear();
        assert_eq!(dp.solve(&[], &[], 0.5, &mut out), 0.0);
        assert!(out.is_empty());
    }

    #[test]
    fn candidate_cut_keeps_ratio_and_value_leaders() {
        // 10 candidates, L = 2: the two best ratios (tasks 0, 1) and the best value (task 9).
        let mut values = vec![0.0f32; 10];
        let mut weights = vec![0.0f32; 10];
        for j in 0..10 {
            weights[j] = 0.05 + 0.01 * j as f32;
            values[j] = weights[j] * (1.0 - 0.05 * j as f32);
        }
        values[9] = 0.2;
        weights[9] = 0.45;
        let mut dp = Dp::new(500, 2, 2.0);
        dp.cand = (0..10).collect();
        dp.cut(&values, &weights, 0.01);
        assert_eq!(dp.cand, vec![0, 1, 9]);
    }
}
