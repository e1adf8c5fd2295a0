//! Fixed-point arithmetic of the quantised model ([`crate::quant`]; docs/quantization.md):
//! Q-format values that carry their fractional bits as a const generic, the one rounding rule,
//! integer requantisation (multiplier + shift), and a table-driven `2^−y`.
//!
//! # The rounding rule (one, everywhere)
//! Every narrowing step of the integer path is [`round_shift`]: `(v + 2^(n−1)) >> n` on i64
//! with an arithmetic shift, i.e. **round half up** (ties toward +∞), applied **once** per
//! requantisation. A requantisation `y = round(x · m)` with a real multiplier `m ≈ M · 2^−n`
//! is a single 64-bit product followed by a single [`round_shift`] ([`Requant::apply`]); a
//! two-term one (`y = round(a · m_a + b · m_b)`, residual connections) sums both products at
//! the common shift before that one rounding ([`Requant2::apply`]). This deliberately avoids
//! the gemmlowp/TFLM/CMSIS-NN scheme (`SaturatingRoundingDoublingHighMul`, which rounds the
//! high half of a doubled product, then `RoundingDivideByPOT`, which rounds again): two
//! roundings in a row differ from one at about one value in 2^(shift) and are exactly where
//! independent implementations stop agreeing bit for bit. Where an operation has two integer
//! steps of its own (a reciprocal, then a product), each step uses this same rule and the
//! documentation of the step says so.
//!
//! # Multipliers
//! A multiplier is a 24-bit unsigned integer `M < 2^24` with a shift `1 ≤ n ≤ 62`
//! ([`MULT_BITS`], [`SHIFT_MIN`], [`SHIFT_MAX`]): relative precision 2^−23 (as f32), and any
//! input below 2^37 in magnitude keeps `|x · M| + 2^(n−1) < 2^62`, so no product or sum here
//! can overflow i64 (the blob check enforces these bounds, [`crate::blob`]).
//!
//! # `2^−y`
//! [`exp2_neg`] maps `y ≥ 0` in Q.12 (log2 units) to `2^15 · 2^(−y/4096)` in Q0.15 from two
//! 64-entry tables of Q1.30 values (`2^(−i/64)` and `2^(−i/4096)`; 512 bytes of flash) and a
//! single rounding: error ≤ 0.5 LSB + 2^−14 LSB against the exact value (tested over every
//! fractional part). Cost: two loads, one 64-bit multiply, one shift.

/// Bits of a requantisation multiplier: `M < 2^MULT_BITS`.
pub const MULT_BITS: u32 = 24;
/// Smallest requantisation shift.
pub const SHIFT_MIN: u8 = 1;
/// Largest requantisation shift.
pub const SHIFT_MAX: u8 = 62;

/// Fractional bits of scores and logits: Q.12 in log2 units (LSB = 2^−12 bits of e^x).
pub const LOG2_FRAC: u32 = 12;
/// Fractional bits of softmax weights: Q0.15 (1.0 = 32768).
pub const PROB_FRAC: u32 = 15;
/// Fractional bits of density masses handed to the float quantile: Q0.16 (1.0 = 65536).
pub const MASS_FRAC: u32 = 16;
/// Extra fractional bits of an attention average before it is requantised.
pub const ATT_FRAC: u32 = 8;

/// A value in Q-format with `F` fractional bits in an `i32`: real value `raw · 2^−F`.
///
/// ```
/// use formica_core::fixed::Q;
/// let half = Q::<12>::from_raw(2048);
/// assert_eq!(half.to_f64(), 0.5);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Q<const F: u32>(i32);

impl<const F: u32> Q<F> {
    /// One LSB, as a real number.
    pub const DELTA: f64 = {
        assert!(F < 31, "an i32 Q-format keeps at least the sign bit");
        1.0 / (1u64 << F) as f64
    };
    /// The value with this raw representation.
    pub const fn from_raw(raw: i32) -> Self {
        Self(raw)
    }
    /// The raw representation.
    pub const fn raw(self) -> i32 {
        self.0
    }
    /// The real value (exact in f64).
    pub fn to_f64(self) -> f64 {
        f64::from(self.0) * Self::DELTA
    }
}

/// `round(v · 2^−n)`, ties toward +∞ (the one rounding rule, module header); `n = 0` is `v`.
/// Exact for every `v` with `|v| < 2^62`; `n` is taken modulo 64 by the shifts, so callers
/// keep `n ≤ 62` (the blob check does).
///
/// ```
/// use formica_core::fixed::round_shift;
/// assert_eq!(round_shift(5, 1), 3);   // 2.5 → 3
/// assert_eq!(round_shift(-5, 1), -2); // −2.5 → −2 (half up)
/// assert_eq!(round_shift(-6, 2), -1); // −1.5 → −1
/// assert_eq!(round_shift(7, 0), 7);
/// ```
#[inline(always)]
pub const fn round_shift(v: i64, n: u32) -> i64 {
    if n == 0 {
        v
    } else {
        round_shift_nz(v, n)
    }
}

/// [`round_shift`] for `1 ≤ n ≤ 63`, computed as `((v >> (n − 1)) + 1) >> 1`: the same value
/// (with `v = 2^(n−1)·k + r`, `0 ≤ r < 2^(n−1)`, both sides are `⌊(k + 1)/2⌋`) for every
/// `v < i64::MAX` (at `n = 1`, `i64::MAX` wraps), with one shift amount fewer to build. For
/// `n = 0` the result is unspecified (but there is no panic); requantisation shifts are
/// validated to be ≥ 1.
#[inline(always)]
pub const fn round_shift_nz(v: i64, n: u32) -> i64 {
    (v >> (n.wrapping_sub(1) & 63)).wrapping_add(1) >> 1
}

/// Saturates to the i32 range.
#[inline(always)]
pub const fn sat_i32(v: i64) -> i32 {
    if v > i32::MAX as i64 {
        i32::MAX
    } else if v < i32::MIN as i64 {
        i32::MIN
    } else {
        v as i32
    }
}

/// A single-term requantisation `y = round(x · M · 2^−n)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Requant {
    /// Multiplier M < 2^24.
    pub mult: u32,
    /// Shift n in 1..=62.
    pub shift: u8,
}

impl Requant {
    /// Whether `mult` and `shift` are in range ([`MULT_BITS`], [`SHIFT_MIN`]..=[`SHIFT_MAX`]).
    pub const fn is_valid(&self) -> bool {
        self.mult < (1 << MULT_BITS) && self.shift >= SHIFT_MIN && self.shift <= SHIFT_MAX
    }
    /// `round(x · M · 2^−n)`; exact for `|x| < 2^37` and a valid requantisation
    /// ([`Requant::is_valid`]; the blob check guarantees it).
    #[inline(always)]
    pub const fn apply(&self, x: i64) -> i64 {
        round_shift_nz(x.wrapping_mul(self.mult as i64), self.shift as u32)
    }

    /// [`Requant::apply`] of an i32, saturated to i32 ([`sat_i32`]): the same value for every `x`
    /// and every valid requantisation ([`Requant::is_valid`]), with 32-bit arithmetic on a
    /// 32-bit core wherever the shift allows (every caller saturates further, to an activation
    /// or to ±2^30). With `p = x · M` (`|p| < 2^55`):
    /// - `n ≤ 32` and `M < 2^(n−1)`: `M' = M · 2^(32−n) < 2^31`, so `p' = x · M' = p ·
    ///   2^(32−n)` is exact (`|p'| < 2^62`) and `round(p · 2^−n) = round(p' · 2^−32)` = its
    ///   high word plus the top bit of its low word (round half up): one signed 32 × 32 → 64
    ///   multiply and two operations;
    /// - else `n ≤ 32` and `|x| < 2^(n−1)`: the same with `x' = x · 2^(32−n)` (`|x'| < 2^31`);
    /// - `n > 32`: `p >> (n − 1) = (p >> 32) >> (n − 33)` reads only the high word
    ///   (`|p >> 32| < 2^23`), then one 32-bit rounding;
    /// - otherwise the 64-bit shift of [`Requant::apply`], then [`sat_i32`].
    #[inline(always)]
    pub const fn apply_i32(&self, x: i32) -> i32 {
        let n = self.shift as u32;
        if let Some(m) = pre_shift(self.mult, n) {
            return round_high((x as i64).wrapping_mul(m as i64));
        }
        if self.mult < (1 << MULT_BITS) {
            if let Some(x) = pre_shift_value(x, n) {
                return round_high((x as i64).wrapping_mul(self.mult as i64));
            }
        }
        let p = (x as i64).wrapping_mul(self.mult as i64);
        if n > 32 {
            let hi = (p >> 32) as i32;
            (hi >> ((n - 33) & 31)).wrapping_add(1) >> 1
        } else {
            sat_i32(round_shift_nz(p, n))
        }
    }

    /// [`Requant::apply_i32`] clamped to ±2^30 (scores and logits, Q.12). When the multiplier
    /// pre-shifts (`n ≤ 32`, `M < 2^(n−1)`: the exporter's usual case) the product
    /// `x · M'` is below 2^62 in magnitude, so its rounded high word is within ±2^30 already
    /// and the clamp is skipped; the value is the same for every `x` (tested).
    #[inline(always)]
    pub const fn apply_i32_clamp30(&self, x: i32) -> i32 {
        const LIMIT: i32 = 1 << 30;
        if let Some(m) = pre_shift(self.mult, self.shift as u32) {
            return round_high((x as i64).wrapping_mul(m as i64));
        }
        let v = self.apply_i32(x);
        if v > LIMIT {
            LIMIT
        } else if v < -LIMIT {
            -LIMIT
        } else {
            v
        }
    }
}

/// `M · 2^(32−n)` if it is below 2^31 (`n ≤ 32`, `M < 2^(n−1)`): the multiplier that moves a
/// rounding shift of `n` to 32.
#[inline(always)]
const fn pre_shift(mult: u32, n: u32) -> Option<i32> {
    if n >= 1 && n <= 32 && (mult >> (n - 1)) == 0 {
        Some((mult << ((32 - n) & 31)) as i32)
    } else {
        None
    }
}

/// `x · 2^(32−n)` if its magnitude stays below 2^31 (`n ≤ 32`, `|x| < 2^(n−1)`): the value
/// side of [`pre_shift`], for a multiplier too large to move (`|x · 2^(32−n) · M| < 2^55`).
#[inline(always)]
const fn pre_shift_value(x: i32, n: u32) -> Option<i32> {
    if n >= 1 && n <= 32 && (x.unsigned_abs() >> (n - 1)) == 0 {
        Some(x << ((32 - n) & 31))
    } else {
        None
    }
}

/// `round(p · 2^−32)`, half up, for `|p| < 2^62`: the high word plus the top bit of the low
/// (one `add … lsr #31` after a Cortex-M `smull`). 64-bit targets add 2^31 and shift
/// instead (two instructions on x86-64 where the split took five): the same value for every
/// i64 `p`, wrapping included, since the result is taken mod 2^32 (tested).
#[inline(always)]
const fn round_high(p: i64) -> i32 {
    if cfg!(target_pointer_width = "64") {
        (p.wrapping_add(1 << 31) >> 32) as i32
    } else {
        round_high_split(p)
    }
}

/// [`round_high`] as the high word plus the top bit of the low (32-bit targets).
#[inline(always)]
const fn round_high_split(p: i64) -> i32 {
    ((p >> 32) as i32).wrapping_add(((p as u32) >> 31) as i32)
}

/// A two-term requantisation `y = round((a · M_a + b · M_b) · 2^−n)`: both products summed at
/// the common shift, then one rounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Requant2 {
    /// Multiplier of the first term, < 2^24.
    pub mult_a: u32,
    /// Multiplier of the second term, < 2^24.
    pub mult_b: u32,
    /// Common shift, 1..=62.
    pub shift: u8,
}

impl Requant2 {
    /// Whether both multipliers and the shift are in range.
    pub const fn is_valid(&self) -> bool {
        self.mult_a < (1 << MULT_BITS)
            && self.mult_b < (1 << MULT_BITS)
            && self.shift >= SHIFT_MIN
            && self.shift <= SHIFT_MAX
    }
    /// `round((a · M_a + b · M_b) · 2^−n)`; exact for `|a|, |b| < 2^37`.
    #[inline(always)]
    pub const fn apply(&self, a: i64, b: i64) -> i64 {
        let s = a
            .wrapping_mul(self.mult_a as i64)
            .wrapping_add(b.wrapping_mul(self.mult_b as i64));
        round_shift_nz(s, self.shift as u32)
    }

    /// [`Requant2::apply`] of two i32 terms, saturated to i32 ([`sat_i32`]): the same value
    /// for every `a`, `b` and valid requantisation. When both multipliers pre-shift to
    /// `M · 2^(32−n) < 2^31` (`n ≤ 32`, `M < 2^(n−1)`; exact: `|a M'_a + b M'_b| < 2^63`) the
    /// rounding reads the high word and the top bit of the low word, as in
    /// [`Requant::apply_i32`], or else both terms do (`|a|, |b| < 2^(n−1)`); for `n > 32` it
    /// reads the high word of the exact 64-bit sum
    /// (`< 2^56`); otherwise it takes the 64-bit path.
    #[inline(always)]
    pub const fn apply_i32(&self, a: i32, b: i32) -> i32 {
        let n = self.shift as u32;
        if let (Some(ma), Some(mb)) = (pre_shift(self.mult_a, n), pre_shift(self.mult_b, n)) {
            let p = (a as i64)
                .wrapping_mul(ma as i64)
                .wrapping_add((b as i64).wrapping_mul(mb as i64));
            return round_high(p);
        }
        if self.is_valid() {
            if let (Some(a), Some(b)) = (pre_shift_value(a, n), pre_shift_value(b, n)) {
                // |a'|, |b'| < 2^31 and M < 2^24: the sum stays below 2^56
                let p = (a as i64)
                    .wrapping_mul(self.mult_a as i64)
                    .wrapping_add((b as i64).wrapping_mul(self.mult_b as i64));
                return round_high(p);
            }
        }
        let s = (a as i64)
            .wrapping_mul(self.mult_a as i64)
            .wrapping_add((b as i64).wrapping_mul(self.mult_b as i64));
        if n > 32 && self.is_valid() {
            let hi = (s >> 32) as i32;
            (hi >> ((n - 33) & 31)).wrapping_add(1) >> 1
        } else {
            sat_i32(round_shift_nz(s, n))
        }
    }
}

/// Bits of a linear row's multiplier (blob format 2): `M < 2^ROW_MULT_BITS`.
pub const ROW_MULT_BITS: u32 = 31;
/// Largest shift of a linear row (blob format 2): `1 ≤ n ≤ 32`.
pub const ROW_SHIFT_MAX: u8 = 32;

/// A linear row's requantisation (blob format 2, one per output channel):
/// `y = round(x · M · 2^−n)` with `M < 2^31` ([`ROW_MULT_BITS`]) and `1 ≤ n ≤ 32`
/// ([`ROW_SHIFT_MAX`]), for pre-activations `|x| < 2^(n−1)` (the blob check bounds every row
/// so, [`RowRequant::admits`]). Then `x · 2^(32−n)` fits i32 and the value is
/// `round_high((x << (32 − n)) · M)`: one shift, one signed 32 × 32 → 64 multiply, and the
/// rounding reads the high word and the top bit of the low word; no test and no 64-bit
/// shift, whatever the row. The exporter takes `n = 32` (the most precise) unless the ratio
/// is ≥ ½; the multiplier's own rounding then costs at most ¼ output LSB (`|x · 2^(32−n)| <
/// 2^31`, and M is within ½ of its real value).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct RowRequant {
    /// Multiplier M < 2^31.
    pub mult: u32,
    /// Shift n in 1..=32.
    pub shift: u8,
}

impl RowRequant {
    /// Whether `mult` and `shift` are in range.
    pub const fn is_valid(&self) -> bool {
        self.mult < (1 << ROW_MULT_BITS) && self.shift >= 1 && self.shift <= ROW_SHIFT_MAX
    }

    /// Whether every `|x| ≤ bound` satisfies `|x| < 2^(n−1)` (for a valid requantisation).
    pub const fn admits(&self, bound: u64) -> bool {
        self.shift >= 1 && (bound >> ((self.shift - 1) & 63)) == 0
    }

    /// `round(x · M · 2^−n)` for a valid requantisation and an `x` it admits (so `|y| <
    /// 2^30`); wrapping, never panicking, otherwise.
    #[inline(always)]
    pub const fn apply(&self, x: i32) -> i32 {
        let up = 32u32.wrapping_sub(self.shift as u32) & 31;
        // M < 2^31 as i32: a signed 32 × 32 multiply (one `smull`), not u32 × i32
        round_high((x.wrapping_shl(up) as i64).wrapping_mul(self.mult as i32 as i64))
    }
}

/// A residual row's requantisation (blob format 2): `y = round((a · M_a + b · M_b) ·
/// 2^−n)`, both multipliers below 2^31 and `1 ≤ n ≤ 32`, for `|a|, |b| < 2^(n−1)`: both terms
/// shifted up by `32 − n`, two multiplies summed exactly in i64 (`< 2^63`), one rounding.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct RowRequant2 {
    /// Multiplier of the row's pre-activation, < 2^31.
    pub mult_a: u32,
    /// Multiplier of the residual activation, < 2^31.
    pub mult_b: u32,
    /// Common shift, 1..=32.
    pub shift: u8,
}

impl RowRequant2 {
    /// Whether both multipliers and the shift are in range.
    pub const fn is_valid(&self) -> bool {
        self.mult_b < (1 << ROW_MULT_BITS)
            && RowRequant {
                mult: self.mult_a,
                shift: self.shift,
            }
            .is_valid()
    }

    /// `round((a · M_a + b · M_b) · 2^−n)` for a valid requantisation and `a`, `b` it admits
    /// ([`RowRequant::admits`] of both bounds).
    #[inline(always)]
    pub const fn apply(&self, a: i32, b: i32) -> i32 {
        let up = 32u32.wrapping_sub(self.shift as u32) & 31;
        let p = (a.wrapping_shl(up) as i64)
            .wrapping_mul(self.mult_a as i32 as i64)
            .wrapping_add((b.wrapping_shl(up) as i64).wrapping_mul(self.mult_b as i32 as i64));
        round_high(p)
    }
}

/// A [`Requant`] prepared once for many applications (a block's score or attention
/// requantisation, hoisted out of the loop over keys), so that each application is one
/// multiply and no test of the multiplier: one word, the same value as [`Requant::apply_i32`]
/// for every input within the bound it was prepared for (tested).
/// - `w ≥ 0`: the multiplier pre-shifts ([`Requant::apply_i32`]'s first case), `w = M ·
///   2^(32−n)`: `y = round_high(x · w)`;
/// - `−2^29 ≤ w < 0`: the value pre-shifts for every input of the row (its bound `|x| <
///   2^(n−1)`, checked here; the second case), `−1 − w = M · 2^5 + (32 − n)`:
///   `y = round_high((x << (32 − n)) · M)`;
/// - `i32::MIN`: neither; [`Requant::apply_i32`] of the blob's `(M, n)`.
///
/// Either fast case gives `|y| < 2^30`, so it is also [`Requant::apply_i32_clamp30`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Prepared(i32);

impl Prepared {
    /// Neither fast case: the row takes [`Requant::apply_i32`].
    pub const GENERIC: Self = Self(i32::MIN);

    /// `r` prepared for a row whose pre-activations all satisfy `|x| ≤ bound`.
    pub const fn new(r: &Requant, bound: u32) -> Self {
        let n = r.shift as u32;
        if !r.is_valid() {
            return Self::GENERIC;
        }
        if let Some(m) = pre_shift(r.mult, n) {
            return Self(m);
        }
        match value_shift(n, bound) {
            // M < 2^24, so M · 2^5 + l < 2^29
            Some(l) => Self(-1 - ((r.mult << 5) | l) as i32),
            None => Self::GENERIC,
        }
    }

    /// Whether this row takes one of the two fast cases.
    pub const fn is_fast(self) -> bool {
        self.0 != i32::MIN
    }

    /// `round(x · M · 2^−n)` saturated to i32, the value of [`Requant::apply_i32`], for `x`
    /// within the bound given to [`Prepared::new`]; `slow` gives the blob's requantisation
    /// for a [`Prepared::GENERIC`] row.
    #[inline(always)]
    pub fn apply(self, x: i32, slow: impl FnOnce() -> Requant) -> i32 {
        if self.0 >= 0 {
            return round_high((x as i64).wrapping_mul(self.0 as i64));
        }
        if self.0 != i32::MIN {
            let v = (-1 - self.0) as u32;
            return round_high((x.wrapping_shl(v & 31) as i64).wrapping_mul((v >> 5) as i64));
        }
        cold_apply(slow(), x)
    }

    /// [`Requant::apply_i32_clamp30`]: [`Prepared::apply`] where it is fast (within ±2^30
    /// already), else the blob's requantisation clamped.
    #[inline(always)]
    pub fn apply_clamp30(self, x: i32, slow: impl FnOnce() -> Requant) -> i32 {
        if self.is_fast() {
            self.apply(x, slow)
        } else {
            cold_apply_clamp30(slow(), x)
        }
    }
}

/// The value pre-shift `32 − n` if every `|x| ≤ bound` stays below 2^(n−1) (`n ≤ 32`).
const fn value_shift(n: u32, bound: u32) -> Option<u32> {
    if n >= 1 && n <= 32 && (bound >> (n - 1)) == 0 {
        Some(32 - n)
    } else {
        None
    }
}

/// A row's [`Requant2`] (residual connection: the row's pre-activation `a` and the residual
/// activation `b`) prepared as [`Prepared`]: both multipliers pre-shift (`a_w, b_w ≥ 0`:
/// `y = round_high(a · a_w + b · b_w)`), or both values do (`a_w` as a negative
/// [`Prepared`] word with `M_a`, `b_w = M_b`), or neither (`a_w = i32::MIN`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Prepared2 {
    a: i32,
    b: i32,
}

impl Prepared2 {
    /// Neither fast case: the row takes [`Requant2::apply_i32`].
    pub const GENERIC: Self = Self { a: i32::MIN, b: 0 };

    /// `r` prepared for a row with `|a| ≤ bound_a` and `|b| ≤ bound_b`.
    pub const fn new(r: &Requant2, bound_a: u32, bound_b: u32) -> Self {
        let n = r.shift as u32;
        if !r.is_valid() {
            return Self::GENERIC;
        }
        if let (Some(a), Some(b)) = (pre_shift(r.mult_a, n), pre_shift(r.mult_b, n)) {
            return Self { a, b };
        }
        let bound = if bound_a > bound_b { bound_a } else { bound_b };
        match value_shift(n, bound) {
            Some(l) => Self {
                a: -1 - ((r.mult_a << 5) | l) as i32,
                b: r.mult_b as i32,
            },
            None => Self::GENERIC,
        }
    }

    /// Whether this row takes one of the two fast cases.
    pub const fn is_fast(self) -> bool {
        self.a != i32::MIN
    }

    /// The value of [`Requant2::apply_i32`] for `a`, `b` within the bounds given to
    /// [`Prepared2::new`]; `slow` gives the blob's requantisation for a generic row.
    #[inline(always)]
    pub fn apply(self, a: i32, b: i32, slow: impl FnOnce() -> Requant2) -> i32 {
        if self.a >= 0 {
            let p = (a as i64)
                .wrapping_mul(self.a as i64)
                .wrapping_add((b as i64).wrapping_mul(self.b as i64));
            return round_high(p);
        }
        if self.a != i32::MIN {
            let v = (-1 - self.a) as u32;
            let l = v & 31;
            let p = (a.wrapping_shl(l) as i64)
                .wrapping_mul((v >> 5) as i64)
                .wrapping_add((b.wrapping_shl(l) as i64).wrapping_mul(self.b as i64));
            return round_high(p);
        }
        // On 64-bit hosts the generic two-term case (16-bit activations' attention sums, too
        // large to pre-shift) is a few 64-bit operations: inline. On 32-bit cores it is out
        // of line (no blob for them takes it).
        #[cfg(target_pointer_width = "64")]
        return slow().apply_i32(a, b);
        #[cfg(not(target_pointer_width = "64"))]
        cold_apply2(slow(), a, b)
    }
}

// The generic rows' requantisations, out of line: a row that is neither fast case is rare
// (none at all in most blobs), so its code is kept once instead of at every row loop.
#[cold]
#[inline(never)]
fn cold_apply(r: Requant, x: i32) -> i32 {
    r.apply_i32(x)
}

#[cold]
#[inline(never)]
fn cold_apply_clamp30(r: Requant, x: i32) -> i32 {
    r.apply_i32_clamp30(x)
}

#[cfg(not(target_pointer_width = "64"))]
#[cold]
#[inline(never)]
fn cold_apply2(r: Requant2, a: i32, b: i32) -> i32 {
    r.apply_i32(a, b)
}

/// `round(2^30 · 2^(−i/64))`, i = 0‥63 (Q1.30).
pub const EXP2_COARSE: [u32; 64] = [
    0x40000000, 0x3F4F8303, 0x3EA0ECB7, 0x3DF437DD, 0x3D495F45, 0x3CA05DCF, 0x3BF92E67, 0x3B53CC08,
    0x3AB031BA, 0x3A0E5A94, 0x396E41BA, 0x38CFE25D, 0x383337BB, 0x37983D21, 0x36FEEDE6, 0x36674571,
    0x35D13F33, 0x353CD6AB, 0x34AA0764, 0x3418CCF7, 0x33892305, 0x32FB0540, 0x326E6F62, 0x31E35D32,
    0x3159CA84, 0x30D1B337, 0x304B1333, 0x2FC5E66E, 0x2F4228E8, 0x2EBFD6AD, 0x2E3EEBD2, 0x2DBF6479,
    0x2D413CCD, 0x2CC47105, 0x2C48FD60, 0x2BCEDE2B, 0x2B560FBB, 0x2ADE8E6D, 0x2A6856AD, 0x29F364ED,
    0x297FB5AA, 0x290D456C, 0x289C10C1, 0x282C1444, 0x27BD4C98, 0x274FB66A, 0x26E34E6E, 0x26781165,
    0x260DFC14, 0x25A50B4E, 0x253D3BEA, 0x24D68ACC, 0x2470F4DD, 0x240C7711, 0x23A90E63, 0x2346B7D7,
    0x22E57079, 0x2285355D, 0x222603A0, 0x21C7D866, 0x216AB0DA, 0x210E8A31, 0x20B361A6, 0x2059347D,
];

/// `round(2^30 · 2^(−i/4096))`, i = 0‥63 (Q1.30).
pub const EXP2_FINE: [u32; 64] = [
    0x40000000, 0x3FFD3A47, 0x3FFA74AD, 0x3FF7AF31, 0x3FF4E9D4, 0x3FF22496, 0x3FEF5F77, 0x3FEC9A76,
    0x3FE9D595, 0x3FE710D1, 0x3FE44C2D, 0x3FE187A7, 0x3FDEC340, 0x3FDBFEF8, 0x3FD93ACE, 0x3FD676C3,
    0x3FD3B2D6, 0x3FD0EF09, 0x3FCE2B5A, 0x3FCB67C9, 0x3FC8A457, 0x3FC5E104, 0x3FC31DD0, 0x3FC05ABA,
    0x3FBD97C3, 0x3FBAD4EA, 0x3FB81230, 0x3FB54F95, 0x3FB28D18, 0x3FAFCABA, 0x3FAD087A, 0x3FAA4659,
    0x3FA78457, 0x3FA4C273, 0x3FA200AE, 0x3F9F3F08, 0x3F9C7D7F, 0x3F99BC16, 0x3F96FACB, 0x3F94399F,
    0x3F917891, 0x3F8EB7A2, 0x3F8BF6D1, 0x3F89361F, 0x3F86758B, 0x3F83B516, 0x3F80F4BF, 0x3F7E3487,
    0x3F7B746D, 0x3F78B472, 0x3F75F495, 0x3F7334D7, 0x3F707537, 0x3F6DB5B6, 0x3F6AF654, 0x3F68370F,
    0x3F6577EA, 0x3F62B8E2, 0x3F5FF9F9, 0x3F5D3B2F, 0x3F5A7C83, 0x3F57BDF5, 0x3F54FF86, 0x3F524136,
];

/// `2^15 · 2^(−y / 2^12)` rounded once (Q0.15, in 0..=32768), for `y ≥ 0` in Q.12 log2 units;
/// 0 once the result rounds to 0 (`y ≥ 16 · 2^12`). Negative `y` is read as 0.
///
/// ```
/// use formica_core::fixed::exp2_neg;
/// assert_eq!(exp2_neg(0), 32768);
/// assert_eq!(exp2_neg(4096), 16384); // 2^−1
/// assert_eq!(exp2_neg(2048), 23170); // 2^15/√2 = 23170.48
/// assert_eq!(exp2_neg(16 * 4096), 0);
/// ```
#[inline]
pub fn exp2_neg(y: i64) -> u32 {
    exp2_neg_u32(y.clamp(0, i64::from(u32::MAX)) as u32)
}

/// [`exp2_neg`] of a non-negative `y < 2^32` (a difference `max − s` of two Q.12 values
/// within ±2^30 fits): the same value in 32-bit arithmetic.
#[inline]
pub fn exp2_neg_u32(y: u32) -> u32 {
    let n = y >> LOG2_FRAC; // integer part
    if n >= 16 {
        return 0;
    }
    let f = (y & ((1 << LOG2_FRAC) - 1)) as usize;
    let coarse = EXP2_COARSE.get(f >> 6).copied().unwrap_or(0);
    let fine = EXP2_FINE.get(f & 63).copied().unwrap_or(0);
    // Q1.30 · Q1.30 = Q2.60 → Q0.15 needs a shift of 45, plus n for 2^−n: one rounding.
    let p = u64::from(coarse) * u64::from(fine);
    // = round_shift_nz(p, 45 + n): a shift of at least 45 reads only the high word
    let hi = (p >> 32) as u32;
    ((hi >> (12 + n)) + 1) >> 1
}

/// `floor(2^k / d)` for `d > 0` (0 for `d ≤ 0`); the reciprocal step of a normalisation
/// (floor, then the product that uses it is rounded by [`round_shift`]).
///
/// On 32-bit targets, for `d < 2^22` (every normalisation of the model: at most 64 weights
/// of 2^15), it is a long division in 10-bit digits with the 32-bit hardware divide (the
/// remainder stays below `d`, so `rem · 2^10 < 2^32`): five `udiv`s instead of a software
/// 64-bit division, which costs a Cortex-M4 about 270 instructions. 64-bit targets divide
/// in one instruction. The value is the same (tested against the 64-bit quotient).
#[inline]
pub fn recip(k: u32, d: i64) -> i64 {
    if d <= 0 || k > 62 {
        0
    } else if cfg!(target_pointer_width = "32") && d < (1 << (32 - RECIP_DIGIT)) {
        recip_digits(k, d as u32)
    } else {
        (1i64 << k) / d
    }
}

/// Bits per digit of [`recip_digits`].
const RECIP_DIGIT: u32 = 10;

/// `floor(2^k / d)` for `0 < d < 2^22`, `k ≤ 62`, by long division in 10-bit digits with
/// 32-bit divisions ([`recip`]).
#[inline]
fn recip_digits(k: u32, d: u32) -> i64 {
    let lead = 1u32 << (k % RECIP_DIGIT);
    let (mut q, mut rem) = (u64::from(lead / d), lead % d);
    for _ in 0..k / RECIP_DIGIT {
        let n = rem << RECIP_DIGIT;
        q = (q << RECIP_DIGIT) | u64::from(n / d);
        rem = n % d;
    }
    q as i64
}

/// `⌊n / d⌋` for `d > 0` (0 for `d ≤ 0`): `n.div_euclid(d)`. On 32-bit targets, for
/// `d < 2^23` and `|n| < 2^62` (every attention average of `prepare` at T = 64: numerators
/// below 2^46, denominators at most 2^22), a long division of `|n|` in 9-bit digits with the
/// 32-bit hardware divide instead of a software 64-bit division, the same value; for the
/// rest (larger T) a binary long division (`div_floor_binary`), so that no software
/// 64-bit division (about 1 KB of a Cortex-M image) is linked.
#[inline]
pub fn div_floor(n: i64, d: i64) -> i64 {
    if d <= 0 {
        0
    } else if cfg!(target_pointer_width = "32") {
        if d < (1 << 23) && n.unsigned_abs() < (1 << 62) {
            div_floor_digits(n, d as u32)
        } else {
            div_floor_binary(n, d)
        }
    } else {
        n.div_euclid(d)
    }
}

/// [`div_floor`] for any `n` and `d > 0` by binary long division (shift and subtract over
/// the bits of `|n|`, rounded toward −∞ as [`div_floor_digits`]): no 64-bit divide.
#[inline(never)]
fn div_floor_binary(n: i64, d: i64) -> i64 {
    let d = d.unsigned_abs();
    // |n| ≤ 2^63 and d − 1 < 2^63: no overflow
    let m = if n >= 0 {
        n.unsigned_abs()
    } else {
        n.unsigned_abs() + (d - 1)
    };
    let (mut q, mut rem) = (0u64, 0u64);
    for i in (0..u64::BITS - m.leading_zeros()).rev() {
        // rem < d < 2^63: the shift cannot overflow
        rem = (rem << 1) | ((m >> i) & 1);
        if rem >= d {
            rem -= d;
            q |= 1 << i;
        }
    }
    if n >= 0 {
        q as i64
    } else {
        (q as i64).wrapping_neg()
    }
}

/// [`div_floor`]'s 32-bit path, for `0 < d < 2^23` and `|n| < 2^62`: `⌊n/d⌋ = ⌊|n|/d⌋` for
/// `n ≥ 0` and `−⌊(|n| + d − 1)/d⌋` for `n < 0`, the quotient in eight digits of 9 bits
/// (the remainder stays below `d`, so `rem · 2^9 + digit < 2^32`).
#[inline]
fn div_floor_digits(n: i64, d: u32) -> i64 {
    let m = if n >= 0 {
        n as u64
    } else {
        n.unsigned_abs() + u64::from(d - 1)
    };
    let (mut q, mut rem) = (0u64, 0u32);
    for i in (0..8).rev() {
        let cur = (rem << 9) | ((m >> (9 * i)) & 0x1ff) as u32;
        q = (q << 9) | u64::from(cur / d);
        rem = cur % d;
    }
    if n >= 0 {
        q as i64
    } else {
        -(q as i64)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    extern crate std;
    use super::*;

    /// A SplitMix64 stream (test inputs; the quantised model's tests use it too).
    pub(crate) fn splitmix(mut z: u64) -> impl FnMut() -> u64 {
        move || {
            z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut v = z;
            v = (v ^ (v >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            v = (v ^ (v >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            v ^ (v >> 31)
        }
    }

    #[test]
    fn the_digit_division_is_the_euclidean_one() {
        let mut next = splitmix(5);
        let edges = [1u32, 2, 3, 511, 512, (1 << 22) + 1, (1 << 23) - 1];
        for i in 0..2_000_000u64 {
            let r = next();
            let d = if i % 7 == 0 {
                edges[(r % edges.len() as u64) as usize]
            } else {
                1 + ((r >> 40) as u32 % ((1 << 23) - 1))
            };
            let bits = (next() >> 2) as i64; // below 2^62
            let n = match i % 4 {
                0 => bits,
                1 => -bits,
                2 => bits >> (r % 60), // small magnitudes
                _ => -(bits >> (r % 60)),
            };
            let n = n.clamp(-(1 << 62) + 1, (1 << 62) - 1);
            assert_eq!(
                div_floor_digits(n, d),
                n.div_euclid(i64::from(d)),
                "{n} / {d}"
            );
            assert_eq!(div_floor(n, i64::from(d)), n.div_euclid(i64::from(d)));
        }
        // exact multiples and their neighbours, both signs
        for d in [1u32, 7, 4096, (1 << 23) - 1] {
            for k in [0i64, 1, 2, 1000, (1 << 30) + 3] {
                for n in [k * i64::from(d), k * i64::from(d) - 1, k * i64::from(d) + 1] {
                    for n in [n, -n] {
                        assert_eq!(
                            div_floor_digits(n, d),
                            n.div_euclid(i64::from(d)),
                            "{n} / {d}"
                        );
                    }
                }
            }
        }
        // the binary long division (32-bit targets beyond the digits' range), against
        // div_euclid, over the whole range
        for i in 0..400_000u64 {
            let (r, t) = (next(), next());
            let d = match i % 4 {
                0 => (r >> (t % 63)).max(1) as i64 & i64::MAX,
                1 => (1 + (r >> 41)) as i64,
                2 => ((1i64 << 23) + (r >> 40) as i64).max(1),
                _ => i64::MAX - (r % 3) as i64,
            }
            .max(1);
            let n = match i % 3 {
                0 => t as i64,
                1 => (t >> (r % 64)) as i64,
                _ => [i64::MIN, i64::MAX, 0, -1, 1][(r % 5) as usize],
            };
            assert_eq!(div_floor_binary(n, d), n.div_euclid(d), "{n} / {d}");
        }
        assert_eq!(div_floor(5, 0), 0);
        assert_eq!(div_floor(-5, -2), 0);
        assert_eq!(
            div_floor(-(1 << 62) - 5, 3),
            (-(1i64 << 62) - 5).div_euclid(3)
        );
    }

    #[test]
    fn both_roundings_of_the_high_word_agree() {
        // every target's round_high against the 32-bit targets' split, over the whole i64
        // range, the wrapping ends and the ties
        let mut next = splitmix(11);
        let edges = [
            i64::MIN,
            i64::MAX,
            0,
            -1,
            1,
            (1 << 31) - 1,
            1 << 31,
            -(1 << 31),
        ];
        for &p in &edges {
            assert_eq!(round_high(p), round_high_split(p), "{p}");
        }
        for i in 0..2_000_000u64 {
            let r = next() as i64;
            let p = match i % 4 {
                0 => r,
                1 => r >> (i % 63),
                // ties and their neighbours: low word 2^31 − 1, 2^31, 2^31 + 1
                2 => (r & !0xffff_ffff) | ((1 << 31) + (i % 3) as i64 - 1),
                _ => i64::MAX - (r & 0xffff_ffff),
            };
            let want = (i128::from(p) + (1 << 31)).div_euclid(1 << 32) as i32;
            assert_eq!(round_high(p), round_high_split(p), "{p}");
            assert_eq!(round_high(p), want, "{p}");
        }
    }

    #[test]
    fn recip_equals_the_64_bit_quotient() {
        let mut next = splitmix(3);
        for k in 0..=62u32 {
            // the 32-bit long division itself (the path of 32-bit targets)
            for d in (1..=2000u32).chain([(1 << 22) - 1, (1 << 21) + 7, 65_537]) {
                assert_eq!(
                    recip_digits(k, d),
                    (1i64 << k) / i64::from(d),
                    "k {k} d {d}"
                );
            }
            let edge = 1i64 << 22;
            for d in (1..=300).chain([edge - 2, edge - 1, edge, edge + 1, 1 << 40, i64::MAX]) {
                assert_eq!(recip(k, d), (1i64 << k) / d, "k {k} d {d}");
            }
            for _ in 0..2000 {
                let d = (next() >> (next() % 64)) as i64;
                let want = if d > 0 { (1i64 << k) / d } else { 0 };
                assert_eq!(recip(k, d), want, "k {k} d {d}");
            }
        }
        assert_eq!((recip(10, 0), recip(10, -3), recip(63, 1)), (0, 0, 0));
    }

    #[test]
    fn apply_i32_equals_saturated_apply_for_every_valid_shift() {
        let mut next = splitmix(1);
        let xs = [
            0,
            1,
            -1,
            2,
            -2,
            3,
            -3,
            i32::MAX,
            i32::MIN,
            i32::MIN + 1,
            1 << 30,
            -(1 << 30),
        ];
        let top = (1 << MULT_BITS) - 1;
        for shift in SHIFT_MIN..=SHIFT_MAX {
            for mult in [0, 1, 2, 3, 255, 256, top, top - 1, 1 << (MULT_BITS - 1)] {
                let r = Requant { mult, shift };
                for &x in &xs {
                    assert_eq!(r.apply_i32(x), sat_i32(r.apply(i64::from(x))), "{x} {r:?}");
                    let clamped = r.apply(i64::from(x)).clamp(-(1 << 30), 1 << 30) as i32;
                    assert_eq!(r.apply_i32_clamp30(x), clamped, "{x} {r:?}");
                }
                // around the rounding boundaries k · 2^(n−1) of this shift, where it fits i32
                for k in [1i64, 3, -1, -3] {
                    let b = k << (shift - 1);
                    for d in -2..=2 {
                        if let Ok(x) = i32::try_from(b + d) {
                            assert_eq!(r.apply_i32(x), sat_i32(r.apply(i64::from(x))), "{x} {r:?}");
                            let clamped = r.apply(i64::from(x)).clamp(-(1 << 30), 1 << 30) as i32;
                            assert_eq!(r.apply_i32_clamp30(x), clamped, "{x} {r:?}");
                        }
                    }
                }
            }
            for _ in 0..4000 {
                let v = next();
                let r = Requant {
                    mult: (v >> 40) as u32 & top,
                    shift,
                };
                let x = (v as i32) >> (v >> 59);
                assert_eq!(r.apply_i32(x), sat_i32(r.apply(i64::from(x))), "{x} {r:?}");
                let clamped = r.apply(i64::from(x)).clamp(-(1 << 30), 1 << 30) as i32;
                assert_eq!(r.apply_i32_clamp30(x), clamped, "{x} {r:?}");
            }
        }
    }

    /// `round(v · 2^−n)`, half up, of an exact i128 value.
    fn exact_round(v: i128, n: u32) -> i128 {
        (v + (1i128 << (n - 1))) >> n
    }

    #[test]
    fn row_requant_is_one_rounding_of_the_exact_product() {
        let mut next = splitmix(13);
        let top = (1u32 << ROW_MULT_BITS) - 1;
        for shift in 1..=ROW_SHIFT_MAX {
            let edge = (1u32 << (shift - 1)) - 1; // the largest admitted |x|
            for k in 0..3000 {
                let v = next();
                let mult = match k % 5 {
                    0 => top,
                    1 => 1 << (ROW_MULT_BITS - 1),
                    2 => (v >> 60) as u32,
                    _ => (v >> 33) as u32 & top,
                };
                let r = RowRequant { mult, shift };
                assert!(
                    r.is_valid() && r.admits(u64::from(edge)) && !r.admits(u64::from(edge) + 1)
                );
                let x = within(next(), edge);
                let want = exact_round(i128::from(x) * i128::from(mult), u32::from(shift));
                assert_eq!(i128::from(r.apply(x)), want, "{x} {r:?}");
                assert!(want.abs() < 1 << 30);
                let mb = (next() >> 33) as u32 & top;
                let r2 = RowRequant2 {
                    mult_a: mult,
                    mult_b: mb,
                    shift,
                };
                let b = within(next(), edge);
                let want2 = exact_round(
                    i128::from(x) * i128::from(mult) + i128::from(b) * i128::from(mb),
                    u32::from(shift),
                );
                assert_eq!(i128::from(r2.apply(x, b)), want2, "{x} {b} {r2:?}");
            }
        }
        let bad = [
            RowRequant {
                mult: 1 << 31,
                shift: 32,
            },
            RowRequant { mult: 1, shift: 0 },
            RowRequant { mult: 1, shift: 33 },
        ];
        assert!(bad.iter().all(|r| !r.is_valid()));
        assert!(!RowRequant2 {
            mult_a: 1,
            mult_b: 1 << 31,
            shift: 32
        }
        .is_valid());
    }

    /// A random input within `bound` (its extremes often).
    fn within(v: u64, bound: u32) -> i32 {
        let b = i64::from(bound);
        let x = match v % 5 {
            0 => b,
            1 => -b,
            _ => (v >> 8) as i64 % (b + 1) * if v & 8 == 0 { 1 } else { -1 },
        };
        x as i32
    }

    #[test]
    fn prepared_equals_apply_i32_within_the_bound() {
        let mut next = splitmix(11);
        let top = (1 << MULT_BITS) - 1;
        let (mut fast_mult, mut fast_value, mut generic) = (0, 0, 0);
        for shift in SHIFT_MIN..=SHIFT_MAX {
            for k in 0..600 {
                let v = next();
                let mult = match k % 4 {
                    0 => top,
                    1 => 1 << (MULT_BITS - 1),
                    _ => (v >> 40) as u32 & top,
                };
                let r = Requant { mult, shift };
                // bounds of every size, often right at 2^(n−1) − 1 or 2^(n−1)
                let bound = match k % 3 {
                    0 => (1u64 << (shift - 1).min(31)).saturating_sub(1 + (v & 1)) as u32,
                    1 => (v >> 33) as u32,
                    _ => u32::MAX >> (v % 32),
                };
                let p = Prepared::new(&r, bound.min(i32::MAX as u32));
                match p.0 {
                    w if w >= 0 => fast_mult += 1,
                    i32::MIN => generic += 1,
                    _ => fast_value += 1,
                }
                for _ in 0..8 {
                    let x = within(next(), bound.min(i32::MAX as u32));
                    assert_eq!(p.apply(x, || r), r.apply_i32(x), "{x} {r:?} {bound}");
                    assert_eq!(
                        p.apply_clamp30(x, || r),
                        r.apply_i32_clamp30(x),
                        "{x} {r:?} {bound}"
                    );
                }
            }
        }
        // all three kinds were exercised
        assert!(fast_mult > 1000 && fast_value > 1000 && generic > 1000);
        let bad = Requant {
            mult: 1 << MULT_BITS,
            shift: 20,
        };
        assert_eq!(Prepared::new(&bad, 0), Prepared::GENERIC);
    }

    #[test]
    fn prepared2_equals_apply_i32_within_the_bounds() {
        let mut next = splitmix(12);
        let top = (1 << MULT_BITS) - 1;
        let mut kinds = [0u32; 3];
        for shift in SHIFT_MIN..=SHIFT_MAX {
            for k in 0..600 {
                let (v, w) = (next(), next());
                let r = Requant2 {
                    mult_a: if k % 5 == 0 {
                        top
                    } else {
                        (v >> 40) as u32 & top
                    },
                    mult_b: if k % 7 == 0 {
                        top
                    } else {
                        (w >> 40) as u32 & top
                    },
                    shift,
                };
                let edge = (1u64 << (shift - 1).min(31)).saturating_sub(1) as u32;
                let (ba, bb) = match k % 3 {
                    0 => (edge, edge >> (w % 8)),
                    1 => ((v >> 33) as u32, 32767),
                    _ => (u32::MAX >> (v % 32), u32::MAX >> (w % 32)),
                };
                let (ba, bb) = (ba.min(i32::MAX as u32), bb.min(i32::MAX as u32));
                let p = Prepared2::new(&r, ba, bb);
                kinds[if !p.is_fast() {
                    2
                } else if p.a >= 0 {
                    0
                } else {
                    1
                }] += 1;
                for _ in 0..8 {
                    let (a, b) = (within(next(), ba), within(next(), bb));
                    assert_eq!(p.apply(a, b, || r), r.apply_i32(a, b), "{a} {b} {r:?}");
                }
            }
        }
        assert!(kinds.iter().all(|&k| k > 1000), "{kinds:?}");
    }

    #[test]
    fn requant2_apply_i32_equals_saturated_apply() {
        let mut next = splitmix(2);
        let top = (1 << MULT_BITS) - 1;
        let xs = [
            0,
            1,
            -1,
            127,
            -127,
            32767,
            -32767,
            i32::MAX,
            i32::MIN,
            1 << 30,
        ];
        for shift in SHIFT_MIN..=SHIFT_MAX {
            for (mult_a, mult_b) in [(0, 0), (1, 1), (top, top), (top, 1), (1 << 23, 3)] {
                let r = Requant2 {
                    mult_a,
                    mult_b,
                    shift,
                };
                for &a in &xs {
                    for &b in &xs {
                        let want = sat_i32(r.apply(i64::from(a), i64::from(b)));
                        assert_eq!(r.apply_i32(a, b), want, "{a} {b} {r:?}");
                    }
                }
            }
            for _ in 0..3000 {
                let (u, v) = (next(), next());
                let r = Requant2 {
                    mult_a: (u >> 40) as u32 & top,
                    mult_b: (v >> 40) as u32 & top,
                    shift,
                };
                let (a, b) = ((u as i32) >> (u >> 59), (v as i32) >> (v >> 59));
                let want = sat_i32(r.apply(i64::from(a), i64::from(b)));
                assert_eq!(r.apply_i32(a, b), want, "{a} {b} {r:?}");
            }
        }
    }

    #[test]
    fn exp2_neg_equals_the_64_bit_rounding() {
        for y in 0..(16i64 << LOG2_FRAC) {
            let f = (y & ((1 << LOG2_FRAC) - 1)) as usize;
            let p = u64::from(EXP2_COARSE[f >> 6]) * u64::from(EXP2_FINE[f & 63]);
            let want = round_shift_nz(p as i64, 45 + (y >> LOG2_FRAC) as u32) as u32;
            assert_eq!(exp2_neg(y), want, "{y}");
            assert_eq!(exp2_neg_u32(y as u32), want, "{y}");
        }
        for y in [16u32 << LOG2_FRAC, 1 << 30, 1 << 31, u32::MAX] {
            assert_eq!((exp2_neg_u32(y), exp2_neg(i64::from(y))), (0, 0));
        }
    }

    #[test]
    fn tables_are_the_rounded_exact_values() {
        for i in 0..64 {
            let c = (2f64.powf(-(i as f64) / 64.0) * (1u64 << 30) as f64).round() as u32;
            let f = (2f64.powf(-(i as f64) / 4096.0) * (1u64 << 30) as f64).round() as u32;
            assert_eq!(EXP2_COARSE[i], c, "coarse {i}");
            assert_eq!(EXP2_FINE[i], f, "fine {i}");
        }
    }

    #[test]
    fn exp2_within_half_an_lsb_over_every_fraction() {
        // every y in [0, 17) bits at Q.12, compared with the exact value in f64
        let mut worst = 0.0f64;
        for y in 0..(17 << 12) {
            let exact = 32768.0 * 2f64.powf(-(y as f64) / 4096.0);
            let got = f64::from(exp2_neg(y));
            let err = (got - exact).abs();
            worst = worst.max(err);
            assert!(err <= 0.5 + 1.0 / 16384.0, "y {y}: {got} vs {exact}");
        }
        assert!(worst > 0.4, "the bound is tight ({worst})");
        assert_eq!(exp2_neg(-5), 32768);
        assert_eq!(exp2_neg(i64::MAX), 0);
        // monotone non-increasing
        let mut last = u32::MAX;
        for y in 0..(17 << 12) {
            let v = exp2_neg(y);
            assert!(v <= last, "y {y}");
            last = v;
        }
    }

    #[test]
    fn round_shift_is_round_half_up() {
        for v in -1000i64..1000 {
            for n in 1..8u32 {
                let exact = v as f64 / (1u64 << n) as f64;
                let want = (exact + 0.5).floor() as i64;
                assert_eq!(round_shift(v, n), want, "{v} >> {n}");
            }
        }
        // the shift-first form is the same function
        for v in (-70_000i64..70_000).step_by(7) {
            for n in 1..20u32 {
                assert_eq!(round_shift_nz(v, n), round_shift(v, n), "{v} >> {n}");
            }
        }
        for v in [i64::MIN, i64::MIN + 1, -1, 0, 1, i64::MAX - 1, i64::MAX] {
            for n in 1..=63u32 {
                if v == i64::MAX && n == 1 {
                    continue;
                }
                let exact = ((v as i128 + (1i128 << (n - 1))) >> n) as i64;
                assert_eq!(round_shift_nz(v, n), exact, "{v} >> {n}");
            }
        }
        // extremes: |v| < 2^62 at the largest shift
        assert_eq!(round_shift((1i64 << 62) - 1, 62), 1);
        assert_eq!(round_shift(-(1i64 << 62), 62), -1);
    }

    #[test]
    fn requant_is_one_rounding_of_the_exact_product() {
        let r = Requant {
            mult: 0xB5_04F3, // ≈ 0.7071 · 2^24
            shift: 24,
        };
        assert!(r.is_valid());
        for x in [-100_000i64, -3, -1, 0, 1, 2, 3, 77, 1 << 36] {
            let exact = x as f64 * f64::from(r.mult) / (1u64 << 24) as f64;
            assert_eq!(r.apply(x), (exact + 0.5).floor() as i64, "{x}");
        }
        let r2 = Requant2 {
            mult_a: 1 << 23,
            mult_b: 3 << 21,
            shift: 24,
        };
        // 0.5·3 + 0.375·1 = 1.875 → 2. 0.5·(−1) + 0.375·(−1) = −0.875 → −1 with one rounding,
        // where rounding each term first (−0.5 → 0, −0.375 → 0) would give 0.
        assert_eq!(r2.apply(3, 1), 2);
        assert_eq!(r2.apply(-1, -1), -1);
        assert!(!Requant {
            mult: 1 << 24,
            shift: 3
        }
        .is_valid());
        assert!(!Requant { mult: 1, shift: 0 }.is_valid());
        assert!(!Requant2 {
            mult_a: 1,
            mult_b: 1,
            shift: 63
        }
        .is_valid());
    }

    #[test]
    fn recip_floors() {
        assert_eq!(recip(10, 3), 341);
        assert_eq!(recip(10, 0), 0);
        assert_eq!(recip(63, 1), 0);
    }
}
