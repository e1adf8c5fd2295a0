//! f32 minimum and maximum by an explicit compare and select: the same value, signed zeros
//! included, on every target, and no call. `f32::min`/`f32::max` leave the sign of a zero
//! result unspecified and are a library call (`fminf`, `fmaxf`) on a Cortex-M4F, whose FPU
//! has no min/max instruction: 0.11 M instructions per decision of the marginal-value rule.
//!
//! Both follow IEEE 754 minNum/maxNum for a NaN argument (the other argument is returned) and
//! the `libm` definitions for everything else: `min(x, y) = x` if `y` is NaN or `x < y`, else
//! `y`; `max(x, y) = y` if `x` is NaN or `x < y`, else `x`.
//!
//! [`hypot`] is `libm::hypotf` bit for bit without its f64 arithmetic: `libm` forms
//! `x² + y²` in f64 and rounds it to f32, which a Cortex-M4F (single-precision FPU) does in
//! software (≈ 0.35 k instructions a bid); here the same two roundings are done on the exact
//! integer sum of the squared significands.
//!
//! [`expf`] is `libm::expf` bit for bit, inlined: the same FreeBSD argument reduction and
//! rational approximation, operation for operation, with the final `scalbnf(y, k)` as one
//! multiplication by 2^k (what `scalbnf` does for every k the inlined range reaches); the
//! rare arguments (|x| ≥ 87.34, NaN) go to `libm` itself. The model's softmaxes call it
//! 8 192 times per T = 64 decision; x86-64 callgrind measured 45 instructions a call for
//! `libm::expf` (call, special cases and `scalbnf`'s general path).

/// The smaller of `x` and `y`; the other one if either is NaN (module header).
///
/// ```
/// use formica_core::float::min;
/// assert_eq!(min(1.0, 2.0), 1.0);
/// assert_eq!(min(f32::NAN, 2.0), 2.0);
/// assert_eq!(min(1.0, f32::NAN), 1.0);
/// ```
#[inline(always)]
pub fn min(x: f32, y: f32) -> f32 {
    if y.is_nan() || x < y {
        x
    } else {
        y
    }
}

/// The larger of `x` and `y`; the other one if either is NaN (module header).
///
/// ```
/// use formica_core::float::max;
/// assert_eq!(max(1.0, 2.0), 2.0);
/// assert_eq!(max(f32::NAN, 2.0), 2.0);
/// assert_eq!(max(1.0, f32::NAN), 1.0);
/// ```
#[inline(always)]
pub fn max(x: f32, y: f32) -> f32 {
    if x.is_nan() || x < y {
        y
    } else {
        x
    }
}

/// `(m, e)` with `x = m · 2^e` exactly, `m < 2^24`, for a positive finite f32 (normal:
/// the significand with its hidden bit; subnormal: the fraction at the smallest exponent).
#[inline]
pub(crate) fn split(x: f32) -> (u32, i32) {
    let bits = x.to_bits();
    let (exp, frac) = ((bits >> 23) & 0xff, bits & 0x7f_ffff);
    if exp == 0 {
        (frac, -149)
    } else {
        (frac | 0x80_0000, exp as i32 - 150)
    }
}

/// `s · 2^e` (`s > 0`) rounded to `bits ≤ 62` significant bits, to nearest, ties to even:
/// `(m, e')` with `m < 2^bits`. When `s` carries a sticky bit (bit 0 standing for "more
/// below"), the cut must be at least two bits above it, which every call here has.
#[inline]
fn round_to(s: u64, e: i32, bits: u32) -> (u64, i32) {
    let n = u64::BITS - s.leading_zeros();
    if n <= bits {
        return (s, e);
    }
    let sh = n - bits;
    let keep = s >> sh;
    let rem = s & ((1u64 << sh) - 1);
    let half = 1u64 << (sh - 1);
    let keep = keep + u64::from(rem > half || (rem == half && keep & 1 == 1));
    if keep >> bits != 0 {
        // rounded up to 2^bits: one bit fewer, exactly
        (keep >> 1, e + sh as i32 + 1)
    } else {
        (keep, e + sh as i32)
    }
}

/// `(x² + y²)` as `libm::hypotf` forms it, `((x as f64)² + (y as f64)²) as f32`, for
/// positive finite `x ≥ y` whose sum of squares is a normal f32 (what [`hypot`]'s scaling
/// guarantees). The squared significands are exact (below 2^48); their sum `x²·2^d + y²`,
/// `d` twice the exponent difference, is exact in u64 for `d ≤ 15`, and beyond that `y²` is
/// shifted down to fit with the bits it loses ORed into bit 0 (a sticky bit: the sum keeps
/// at least 62 bits, so both cuts below lie 9 or more bits above it and see the same
/// round-or-tie decision as the exact sum). Then it is rounded to 53 bits (the f64 sum) and
/// to 24 (the conversion), as the f64 path rounds.
#[inline]
fn sum_of_squares(x: f32, y: f32) -> f32 {
    let (m53, e53) = sum_of_squares_53(x, y);
    let (m24, e24) = round_to(m53, e53, 24);
    // m24 < 2^24 with its top bit set (the sum has at least 47 bits): a normal f32
    let biased = (e24 + 23 + 127).clamp(1, 254) as u32;
    f32::from_bits(biased << 23 | (m24 as u32 & 0x7f_ffff))
}

/// The f64 sum `x² + y²` of [`sum_of_squares`] as `(m, e)`, `m < 2^53`: the exact integer
/// sum (with its sticky bit) rounded once to 53 bits.
#[inline]
fn sum_of_squares_53(x: f32, y: f32) -> (u64, i32) {
    let ((mx, ex), (my, ey)) = (split(x), split(y));
    let (xx, yy) = (u64::from(mx) * u64::from(mx), u64::from(my) * u64::from(my));
    let d = (2 * (ex - ey)).max(0) as u32;
    let (s, e) = if d <= 15 {
        ((xx << d) + yy, 2 * ey)
    } else {
        let k = d - 15;
        let (low, lost) = if k < 64 {
            (yy >> k, yy & ((1u64 << k) - 1))
        } else {
            (0, yy)
        };
        (((xx << 15) + low) | u64::from(lost != 0), 2 * ey + k as i32)
    };
    round_to(s, e, 53)
}

/// `sqrt(x² + y²)`, bit for bit `libm::hypotf` (its special cases, its scaling by 2^±90 for
/// large and small arguments, its `sqrtf`), with the f64 sum of squares done in integers
/// (module header).
///
/// ```
/// use formica_core::float::hypot;
/// assert_eq!(hypot(3.0, 4.0), 5.0);
/// assert_eq!(hypot(-3.0, 0.0), 3.0);
/// assert_eq!(hypot(1.5, 2.5), libm::hypotf(1.5, 2.5));
/// assert_eq!(hypot(f32::NAN, f32::INFINITY), f32::INFINITY);
/// assert!(hypot(f32::NAN, 1.0).is_nan());
/// ```
pub fn hypot(x: f32, y: f32) -> f32 {
    let (a, b) = (x.to_bits() & 0x7fff_ffff, y.to_bits() & 0x7fff_ffff);
    let (a, b) = if a < b { (b, a) } else { (a, b) };
    let (big, small) = (f32::from_bits(a), f32::from_bits(b));
    const INF: u32 = 0xff << 23;
    if b == INF {
        return small;
    }
    if a >= INF || b == 0 || a - b >= 25 << 23 {
        return big + small;
    }
    let (up, down) = (f32::from_bits(0x6c80_0000), f32::from_bits(0x1280_0000)); // 2^90, 2^-90
    let (z, big, small) = if a >= (0x7f + 60) << 23 {
        (up, big * down, small * down)
    } else if b < (0x7f - 60) << 23 {
        (down, big * up, small * up)
    } else {
        (1.0, big, small)
    };
    z * sqrt(sum_of_squares(big, small))
}

/// `√x` of [`hypot`]'s sum of squares (positive, finite and normal after its scaling),
/// correctly rounded: `libm::sqrtf`, or on a Cortex-M4F/M7F (Arm hard-float targets) the
/// FPU's `VSQRT.F32`, one instruction where `libm::sqrtf` runs an integer square root (76
/// instructions; 4.9 k of a T = 64 decision). IEEE 754 rounds a square root correctly and so
/// does `libm::sqrtf`: the same bits (the firmware's reports are unchanged).
#[inline(always)]
fn sqrt(x: f32) -> f32 {
    #[cfg(all(target_arch = "arm", target_abi = "eabihf"))]
    #[allow(unsafe_code)]
    {
        let r: u32;
        // SAFETY: FPU register moves and one FPU instruction (every hard-float Arm target
        // has them) on s0, which the block declares it clobbers: no memory, no stack; it may
        // set FPSCR's cumulative exception bits, which no code reads.
        unsafe {
            core::arch::asm!("vmov s0, {x}", "vsqrt.f32 s0, s0", "vmov {r}, s0",
                             r = lateout(reg) r, x = in(reg) x.to_bits(), out("s0") _,
                             options(pure, nomem, nostack));
        }
        f32::from_bits(r)
    }
    #[cfg(not(all(target_arch = "arm", target_abi = "eabihf")))]
    libm::sqrtf(x)
}

// The constants of libm's (FreeBSD's) e_expf.c, by their bits.
const LN2_HI: f32 = f32::from_bits(0x3f31_7200);
const LN2_LO: f32 = f32::from_bits(0x35bf_be8e);
const INV_LN2: f32 = f32::from_bits(0x3fb8_aa3b);
const P1: f32 = f32::from_bits(0x3e2a_aa8f);
const P2: f32 = f32::from_bits(0xbb35_5215);
/// `|x|`'s bits from which libm's expf takes its special cases (|x| ≥ 87.34, NaN).
const EXP_SPECIAL: u32 = 0x42ae_ac50;

/// `e^x`, the same bits as `libm::expf` for every `x` (module header; tested on every f32).
/// libm's branches, kept for single calls: its branch-free form (used by [`expf_each`])
/// measured 65 k more instructions per T = 64 decision in the float model's set-level pass,
/// which exponentiates one score at a time.
///
/// ```
/// use formica_core::float::expf;
/// for x in [-100.0f32, -3.7, -0.2, 0.0, 1e-9, 0.3, 2.5, 88.0, f32::NAN, f32::NEG_INFINITY] {
///     assert_eq!(expf(x).to_bits(), libm::expf(x).to_bits());
/// }
/// ```
#[inline(always)]
pub fn expf(x: f32) -> f32 {
    let hx = x.to_bits() & 0x7fff_ffff;
    let negative = x.to_bits() >> 31 != 0;
    if hx >= EXP_SPECIAL {
        // |x| ≥ 87.34 or NaN: overflow, underflow and the scalbnf cases below 2^−126
        return libm::expf(x);
    }
    let (k, hi, lo, r) = if hx > 0x3eb1_7218 {
        // |x| > ln2 / 2
        let k = if hx > 0x3f85_1592 {
            // |x| > 1.5 ln2: round x / ln2 to nearest (libm's HALF[sign])
            (INV_LN2 * x + if negative { -0.5 } else { 0.5 }) as i32
        } else if negative {
            -1
        } else {
            1
        };
        let kf = k as f32;
        let hi = x - kf * LN2_HI;
        let lo = kf * LN2_LO;
        (k, hi, lo, hi - lo)
    } else if hx > 0x3900_0000 {
        // 2^−14 < |x| ≤ ln2 / 2
        (0, x, 0.0, x)
    } else {
        return 1.0 + x;
    };
    let rr = r * r;
    let c = r - rr * (P1 + rr * P2);
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    if k == 0 {
        y
    } else {
        // |x| < 87.34 keeps k within [−126, 126]: 2^k is a normal f32, and scalbnf(y, k) is
        // this one (correctly rounded) product
        y * f32::from_bits(((k + 127) as u32) << 23)
    }
}

/// [`expf`] of every element in place, the same bits. Where every |x| is below 87.34 (a
/// softmax's `x − max` nearly always is) each element takes a branch-free form of it, libm's
/// cases as selects: a loop the compiler vectorises, four elements an instruction on x86-64;
/// otherwise each takes [`expf`].
#[inline]
pub fn expf_each(x: &mut [f32]) {
    // the largest |x| by its bits (a max, not an early exit: it vectorises too)
    let widest = x
        .iter()
        .fold(0, |m: u32, v| m.max(v.to_bits() & 0x7fff_ffff));
    if widest < EXP_SPECIAL {
        x.iter_mut().for_each(|v| *v = expf_in_range(*v));
    } else {
        x.iter_mut().for_each(|v| *v = expf(*v));
    }
}

/// [`expf`] for |x| < 87.34 without branches (anything else gives garbage, never a panic).
/// Each of libm's cases is the same arithmetic with k = 0 where libm skips the reduction:
/// `x − 0·ln2_hi = x`, `0·ln2_lo = +0`, `x − 0 = x` and the final `y · 2^0 = y` are exact,
/// so one formula serves them all; only |x| ≤ 2^−14 (`1 + x`) is selected apart. The
/// truncation `t as i32` of libm's `t = x / ln2 ± ½` (|t| < 127) is done without a
/// float-to-integer conversion, which compilers scalarise for its saturation: `t + 1.5·2^23`
/// rounds t to the nearest integer n and holds n in its low bits; one step toward zero where
/// n lies beyond t makes it the truncation.
#[inline(always)]
fn expf_in_range(x: f32) -> f32 {
    const ROUND: f32 = 12_582_912.0; // 1.5 · 2^23: ulp 1, and |n| < 2^22 stays in the mantissa
    let hx = x.to_bits() & 0x7fff_ffff;
    let negative = x.to_bits() >> 31 != 0;
    let t = INV_LN2 * x + if negative { -0.5 } else { 0.5 };
    let shifted = t + ROUND;
    let nearest = shifted.to_bits() as i32 - ROUND.to_bits() as i32;
    // exact: the nearest integer as a float
    let n = shifted - ROUND;
    // t has x's sign (|t| > ½): beyond t is n > t for x > 0 and n < t for x < 0
    let truncated = if negative {
        nearest + i32::from(n < t)
    } else {
        nearest - i32::from(n > t)
    };
    let k = if hx > 0x3f85_1592 {
        truncated
    } else if hx > 0x3eb1_7218 {
        // ±1 with x's sign
        if negative {
            -1
        } else {
            1
        }
    } else {
        0
    };
    let kf = k as f32;
    let hi = x - kf * LN2_HI;
    let lo = kf * LN2_LO;
    let r = hi - lo;
    let rr = r * r;
    let c = r - rr * (P1 + rr * P2);
    let y = 1.0 + (r * c / (2.0 - c) - lo + hi);
    let scaled = y * f32::from_bits((k.wrapping_add(127) as u32) << 23);
    if hx > 0x3900_0000 {
        scaled
    } else {
        1.0 + x
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;

    /// libm's sum of squares, in f64.
    fn sum_of_squares_f64(x: f32, y: f32) -> f32 {
        (f64::from(x) * f64::from(x) + f64::from(y) * f64::from(y)) as f32
    }

    /// `(m, e)` of a positive normal f64, `m` with its hidden bit.
    fn f64_parts(v: f64) -> (u64, i32) {
        let b = v.to_bits();
        (
            (b & ((1 << 52) - 1)) | 1 << 52,
            ((b >> 52) & 0x7ff) as i32 - 1075,
        )
    }

    #[test]
    fn the_two_roundings_each_equal_the_hardware_ones() {
        let mut next = crate::fixed::tests::splitmix(43);
        for _ in 0..3_000_000 {
            // the f64 sum, sticky bit included: exponent differences up to 25 (d up to 50),
            // so every shift of y² and every cut position is met, ties among them (about
            // one pair in a thousand is a tie at the 53-bit cut of the shifted sum)
            let r = next();
            let ex = (r % 121) as i32 - 60;
            let ey = ex - ((r >> 8) % 26) as i32;
            let x = f32::from_bits(((ex + 127) as u32) << 23 | (next() as u32 & 0x7f_ffff));
            let y = f32::from_bits(((ey + 127) as u32) << 23 | (next() as u32 & 0x7f_ffff));
            let (x, y) = if x >= y { (x, y) } else { (y, x) };
            let exact = f64::from(x) * f64::from(x) + f64::from(y) * f64::from(y);
            let (m, e) = sum_of_squares_53(x, y);
            let (m, e) = (
                m << (53 - (64 - m.leading_zeros())),
                e - (53 - (64 - m.leading_zeros()) as i32),
            );
            assert_eq!((m, e), f64_parts(exact), "{x:e} {y:e}");
        }
        // the conversion: f64 values in the f32 normal range, with their low 29 bits random,
        // all zero, exactly a tie (1 then zeros) or a tie plus or minus one
        for i in 0..3_000_000u64 {
            let r = next();
            let tail = match i % 5 {
                0 => r & ((1 << 29) - 1),
                1 => 0,
                2 => 1 << 28,
                3 => (1 << 28) + 1,
                _ => (1 << 28) - 1,
            };
            let bits = ((((r >> 40) % 240) + 1023 - 120) << 52)
                | (r & !((1u64 << 29) - 1) & ((1 << 52) - 1))
                | tail;
            let v = f64::from_bits(bits);
            let (m, e) = f64_parts(v);
            let (m24, e24) = round_to(m, e, 24);
            let got = f32::from_bits(((e24 + 23 + 127) as u32) << 23 | (m24 as u32 & 0x7f_ffff));
            assert_eq!(got.to_bits(), (v as f32).to_bits(), "{v:e}");
        }
    }

    #[test]
    fn sum_of_squares_rounds_as_the_f64_path() {
        let mut next = crate::fixed::tests::splitmix(41);
        let mut n = 0;
        for _ in 0..3_000_000 {
            let r = next();
            // exponents within ±60 of 1 (hypot's unscaled range), differences 0..=25, random
            // significands, and significands with short tails (ties and near-ties)
            let ex = (r % 121) as i32 - 60;
            let ey = ex - ((r >> 8) % 26) as i32;
            let sig = |v: u64| {
                if (v >> 40).is_multiple_of(4) {
                    (v as u32 & 0xff) << 15 // few significant bits
                } else {
                    v as u32 & 0x7f_ffff
                }
            };
            let x = f32::from_bits(((ex + 127) as u32) << 23 | sig(next()));
            let y = f32::from_bits(((ey + 127).max(1) as u32) << 23 | sig(next()));
            let (x, y) = if x >= y { (x, y) } else { (y, x) };
            let (got, want) = (sum_of_squares(x, y), sum_of_squares_f64(x, y));
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "{x:e} {y:e}: {got:e} vs {want:e}"
            );
            n += 1;
        }
        assert_eq!(n, 3_000_000);
    }

    /// `expf` against `libm::expf` on every f32 it computes itself (|x| < 87.34, both signs:
    /// 2.2·10⁹ values, split over the machine's threads; about 15 s on two cores in
    /// release) and on a stride through the rest, which goes to `libm` (NaNs, infinities,
    /// overflow, underflow). A stride alone is not enough: a constant one ulp off (a
    /// decimal literal instead of libm's bits) changed about one result in 10⁵ and passed a
    /// stride of 211.
    #[test]
    fn expf_is_libm_expf_bit_for_bit() {
        fn differs(b: u32) -> bool {
            let x = f32::from_bits(b);
            let (got, want) = (expf(x), libm::expf(x));
            let mut each = [x];
            expf_each(&mut each);
            let same = |g: f32| g.to_bits() == want.to_bits() || (g.is_nan() && want.is_nan());
            !same(got) || !same(each[0]) || !same(expf_in_range(x)) && b & 0x7fff_ffff < EXP_SPECIAL
        }
        let threads = std::thread::available_parallelism().map_or(2, |n| n.get()) as u32;
        let chunk = EXP_SPECIAL.div_ceil(threads);
        let bad: std::vec::Vec<u32> = std::thread::scope(|s| {
            let jobs: std::vec::Vec<_> = (0..threads)
                .map(|t| {
                    s.spawn(move || {
                        let lo = t * chunk;
                        let hi = (lo + chunk).min(EXP_SPECIAL);
                        (lo..hi)
                            .flat_map(|b| [b, b | 0x8000_0000])
                            .filter(|&b| differs(b))
                            .take(4)
                            .collect::<std::vec::Vec<u32>>()
                    })
                })
                .collect();
            jobs.into_iter()
                .flat_map(|j| j.join().unwrap_or_default())
                .collect()
        });
        assert!(bad.is_empty(), "expf differs from libm at bits {bad:x?}");
        let rest = (EXP_SPECIAL..=u32::MAX).step_by(97).filter(|&b| differs(b));
        assert_eq!(rest.take(4).count(), 0);
    }

    #[test]
    fn hypot_is_libm_hypotf_bit_for_bit() {
        let mut next = crate::fixed::tests::splitmix(42);
        let same = |x: f32, y: f32| {
            let (a, b) = (hypot(x, y), libm::hypotf(x, y));
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "hypot({x:e}, {y:e}) = {a:e}, libm {b:e}"
            );
        };
        // every bit pattern class: random bits (NaN, ∞, subnormal, huge, tiny, negative)
        for _ in 0..2_000_000 {
            let r = next();
            same(f32::from_bits(r as u32), f32::from_bits((r >> 32) as u32));
        }
        // the bids' range: coordinate differences on workspaces up to 3000 × 2000, exact
        // zeros, near-equal and exponent differences around the early return at 25
        for _ in 0..2_000_000 {
            let r = next();
            let u = |v: u64| (v >> 40) as f32 / (1u64 << 24) as f32;
            let (x, y) = (u(r) * 3000.0 - 1500.0, u(next()) * 2000.0 - 1000.0);
            same(x, y);
            same(x, 0.0);
            same(x, x * (1.0 + f32::EPSILON));
            same(x, x * (-(((r >> 8) % 30) as f32)).exp2());
        }
        for (x, y) in [
            (0.0, -0.0),
            (f32::MAX, f32::MAX),
            (f32::MIN_POSITIVE, f32::MIN_POSITIVE),
            (1e-45, 1e-45),
            (1e-45, 3.0),
            (f32::INFINITY, f32::NAN),
            (1e19, 1e19),
            (1e-19, 1e-19),
        ] {
            same(x, y);
            same(y, x);
        }
    }

    #[test]
    fn agree_with_the_library_except_for_the_sign_of_zero() {
        let v = [
            f32::NAN,
            f32::NEG_INFINITY,
            -1.5,
            -0.0,
            0.0,
            1e-40,
            2.0,
            f32::MAX,
            f32::INFINITY,
        ];
        for &x in &v {
            for &y in &v {
                let (a, b) = (min(x, y), x.min(y));
                assert!(a == b || (a.is_nan() && b.is_nan()), "min {x} {y}");
                let (a, b) = (max(x, y), x.max(y));
                assert!(a == b || (a.is_nan() && b.is_nan()), "max {x} {y}");
            }
        }
        // the sign of zero is defined: min returns y and max x on a tie
        assert!(min(-0.0, 0.0).is_sign_positive() && min(0.0, -0.0).is_sign_negative());
        assert!(max(-0.0, 0.0).is_sign_negative() && max(0.0, -0.0).is_sign_positive());
    }
}
