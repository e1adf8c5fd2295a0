//! Statistics over scenarios (SPEC.md §6): mean ± standard deviation, per-scenario ratios,
//! win rates and the paired t-test.
//!
//! Conventions, stated once:
//! - `std` is the sample standard deviation (divisor n − 1); it is 0 for a single value and
//!   NaN for none (NaN becomes `null` in the JSON).
//! - Ratios are taken per scenario, then averaged (SPEC.md §6); a scenario whose denominator
//!   is not positive is left out of the ratio (and the count says so).
//! - A *win* of a over b on a scenario is `a > b` strictly; exact ties (which happen: two
//!   methods that produce the same allocation give bit-identical objectives) are counted
//!   apart as ties and are not wins. Win rate = wins / n, tie rate = ties / n.
//! - The paired t-test is two-sided on the differences d = a − b, with n − 1 degrees of
//!   freedom: t = mean(d) / (std(d) / √n), p = 2·(1 − F_t(|t|)), computed as 2·sf(|t|) with
//!   statrs's survival function so that tiny p-values do not round to 0. If every difference is equal, p = 1 when they are all 0 and p = 0 otherwise;
//!   fewer than two pairs give no p-value.

use statrs::distribution::{ContinuousCDF, StudentsT};

/// Mean and sample standard deviation of a sample.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    /// Arithmetic mean (NaN if empty).
    pub mean: f64,
    /// Sample standard deviation, divisor n − 1 (0 for n = 1, NaN if empty).
    pub std: f64,
    /// Sample size.
    pub n: usize,
}

/// [`Summary`] of `xs`.
///
/// # Examples
/// ```
/// let s = formica_host::stats::summary(&[1.0, 2.0, 3.0, 4.0]);
/// // mean 2.5; squared deviations 2.25 + 0.25 + 0.25 + 2.25 = 5, / 3 → std = √(5/3)
/// assert_eq!(s.mean, 2.5);
/// assert!((s.std - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
/// ```
pub fn summary(xs: &[f64]) -> Summary {
    let n = xs.len();
    if n == 0 {
        return Summary {
            mean: f64::NAN,
            std: f64::NAN,
            n,
        };
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    let std = if n > 1 {
        (xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
    } else {
        0.0
    };
    Summary { mean, std, n }
}

/// Per-scenario ratios `a_s / b_s` over the pairs where both are present and `b_s > 0`.
pub fn ratios(a: &[Option<f64>], b: &[Option<f64>]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .filter_map(|(x, y)| match (x, y) {
            (Some(x), Some(y)) if *y > 0.0 => Some(x / y),
            _ => None,
        })
        .collect()
}

/// The pairs `(a_s, b_s)` where both are present.
pub fn paired(a: &[Option<f64>], b: &[Option<f64>]) -> (Vec<f64>, Vec<f64>) {
    a.iter()
        .zip(b)
        .filter_map(|(x, y)| Some(((*x)?, (*y)?)))
        .unzip()
}

/// How method a fares against method b over paired scenarios.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Comparison {
    /// Scenarios where a > b.
    pub wins: usize,
    /// Scenarios where a == b.
    pub ties: usize,
    /// Scenarios where a < b.
    pub losses: usize,
    /// Paired scenarios.
    pub n: usize,
    /// Two-sided paired t-test p-value, if defined.
    pub p_value: Option<f64>,
}

impl Comparison {
    /// wins / n (NaN if n = 0).
    pub fn win_rate(&self) -> f64 {
        rate(self.wins, self.n)
    }
    /// ties / n (NaN if n = 0).
    pub fn tie_rate(&self) -> f64 {
        rate(self.ties, self.n)
    }
}

fn rate(k: usize, n: usize) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        k as f64 / n as f64
    }
}

/// Compares a with b on the scenarios where both are present.
pub fn compare(a: &[Option<f64>], b: &[Option<f64>]) -> Comparison {
    let (a, b) = paired(a, b);
    let mut c = Comparison {
        wins: 0,
        ties: 0,
        losses: 0,
        n: a.len(),
        p_value: paired_t_test(&a, &b),
    };
    for (x, y) in a.iter().zip(&b) {
        if x > y {
            c.wins += 1;
        } else if x == y {
            c.ties += 1;
        } else {
            c.losses += 1;
        }
    }
    c
}

/// Two-sided paired t-test p-value of `a` against `b` (equal lengths; extra entries of the
/// longer one are ignored). `None` for fewer than two pairs.
///
/// # Examples
/// ```
/// // d = (1, 2, 3): mean 2, std 1, t = 2 / (1/√3) = 2√3 ≈ 3.4641, df = 2,
/// // p = 2·(1 − F_2(3.4641)) = 1 − t/√(t² + 2) = 1 − 3.4641/3.7417 ≈ 0.07418
/// let p = formica_host::stats::paired_t_test(&[2.0, 4.0, 6.0], &[1.0, 2.0, 3.0]).unwrap();
/// assert!((p - 0.074180).abs() < 1e-5, "{p}");
/// ```
pub fn paired_t_test(a: &[f64], b: &[f64]) -> Option<f64> {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    if n < 2 {
        return None;
    }
    let s = summary(&d);
    if s.std == 0.0 || !s.std.is_finite() {
        return Some(if s.mean == 0.0 { 1.0 } else { 0.0 });
    }
    let t = s.mean / (s.std / (n as f64).sqrt());
    let dist = StudentsT::new(0.0, 1.0, (n - 1) as f64).ok()?;
    Some((2.0 * dist.sf(t.abs())).clamp(0.0, 1.0))
}

/// The `q`-quantile (0 ≤ q ≤ 1) of `xs` by linear interpolation between order statistics
/// (type 7, as numpy's default). NaN for an empty sample.
pub fn quantile(xs: &[f64], q: f64) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    let mut v = xs.to_vec();
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_by_hand() {
        // 2, 4, 4, 4, 5, 5, 7, 9: mean 5, Σ(x − 5)² = 32, sample std = √(32/7)
        let s = summary(&[2.0, 4.0, 4.0, 4.0, 5.0, 5.0, 7.0, 9.0]);
        assert_eq!(s.mean, 5.0);
        assert!((s.std - (32.0f64 / 7.0).sqrt()).abs() < 1e-12);
        assert_eq!(summary(&[3.0]).std, 0.0);
        assert!(summary(&[]).mean.is_nan());
    }

    #[test]
    fn ratios_skip_missing_and_zero() {
        let a = [Some(1.0), Some(2.0), None, Some(3.0)];
        let b = [Some(2.0), Some(0.0), Some(1.0), Some(4.0)];
        assert_eq!(ratios(&a, &b), vec![0.5, 0.75]);
    }

    #[test]
    fn wins_ties_losses() {
        let a = [Some(1.0), Some(2.0), Some(3.0), Some(1.0), None];
        let b = [Some(0.5), Some(2.0), Some(4.0), Some(0.0), Some(9.0)];
        let c = compare(&a, &b);
        assert_eq!((c.wins, c.ties, c.losses, c.n), (2, 1, 1, 4));
        assert_eq!(c.win_rate(), 0.5);
        assert_eq!(c.tie_rate(), 0.25);
    }

    #[test]
    fn t_test_by_hand() {
        // d = (0.1, −0.1, 0.3, 0.1): mean 0.1, Σ(d − 0.1)² = 0.08, std = √(0.08/3) = 0.163299,
        // t = 0.1 / (0.163299 / 2) = 1.224745, df = 3; scipy.stats.ttest_rel gives
        // p = 0.308068.
        let a = [1.1, 0.9, 1.3, 1.1];
        let b = [1.0, 1.0, 1.0, 1.0];
        let p = paired_t_test(&a, &b).expect("defined");
        assert!((p - 0.308068).abs() < 1e-5, "{p}");
        // identical samples: no evidence of a difference
        assert_eq!(paired_t_test(&a, &a), Some(1.0));
        // a constant non-zero shift: certain
        assert_eq!(paired_t_test(&[2.0, 3.0], &[1.0, 2.0]), Some(0.0));
        assert_eq!(paired_t_test(&[1.0], &[0.0]), None);
    }

    #[test]
    fn quantile_type7() {
        let xs = [4.0, 1.0, 3.0, 2.0];
        assert_eq!(quantile(&xs, 0.5), 2.5);
        assert_eq!(quantile(&xs, 0.0), 1.0);
        assert_eq!(quantile(&xs, 1.0), 4.0);
        // h = 3 · 0.25 = 0.75 → 1 + 0.75 · (2 − 1)
        assert_eq!(quantile(&xs, 0.25), 1.75);
    }
}
