//! The quantised density model: the float Set Transformer of [`crate::model`] run with int8
//! weights, int8 or int16 activations and integer arithmetic, from a validated weight blob
//! ([`crate::blob`]). docs/quantization.md derives every step and its error budget.
//!
//! # Arithmetic (docs/quantization.md, "Integer path")
//! - Weights: int8, symmetric, one scale per output channel. Activations: `A` = i8 or i16
//!   ([`Activation`]), symmetric (zero point 0, range ±`A::MAX`), one scale per tensor,
//!   calibrated by the exporter. Accumulators: i32 for weight × activation sums (bounded by
//!   the blob check) and for probability-weighted sums, i64 for activation × activation dot
//!   products and the running sums of the set-level softmax.
//! - Every narrowing step is one requantisation with a multiplier and a shift, rounded once,
//!   half up ([`crate::fixed`]): a linear row's multiplier is below 2^31 with a shift of at
//!   most 32 ([`crate::fixed::RowRequant`], blob format 2), a block's scalar one 24-bit
//!   ([`crate::fixed::Requant`]); residual connections add both terms before that rounding.
//! - Scores and logits are Q.12 in log2 units (the exporter folds log2 e and 1/√(D/H) into
//!   the multipliers); `MAB_a`'s key projection is folded into per-(inducing point, head)
//!   score rows ([`layout`]); softmax weights `2^(s − max)` come from the table-driven
//!   [`exp2_neg`](crate::fixed::exp2_neg) in Q0.15; `MAB_b` turns them into Q0.15 probabilities with one integer
//!   reciprocal per head, the set-level pass averages with an exact integer division.
//! - Float appears in exactly two documented places: the input features (computed by
//!   [`crate::model::features`] in f32 and quantised with `round(φ · inv_scale)`, `libm`), and
//!   the deployment rule's reading of the head's integer softmax weights `2^(l − max)` and
//!   the rule itself ([`rule::Deployed`], f32 through `libm`). The quantile rule takes the
//!   quantile of the weights with exact integer sums ([`QuantWeights::quantile_of`],
//!   [`crate::quantile::quantile_of_weights`]: one f32 product `q · Σw`, one division inside
//!   the bin); the marginal rules take their exact integer tail sums times one f32
//!   reciprocal of `Σw` ([`crate::marginal::competing_accepted_weights`]);
//!   [`QuantWeights::density_of`] is the same weights as an f32 density. Everything in
//!   between is integer and the float steps are IEEE single operations, so the result is
//!   the same bit for bit on every target (the firmware's
//!   Cortex-M4F reports equal firmware-sim's, docs/quantization.md). [`QuantWeights::masses`]
//!   gives the same density in integer Q0.16 masses (the golden vectors pin both).
//!
//! # Streaming, memory independent of T
//! As the float model: [`QuantWeights::prepare`] passes over the task list once per block;
//! block l's summary is an online (running-max) softmax of the M inducing queries over the T
//! tasks, kept as a running max (Q.12), a running denominator and a running weighted sum per
//! (inducing point, head) — O(M·D) integers — and rescaled by `2^(old − new max)` when the
//! max grows. Block 2's pass recomputes each task through block 1 on the fly. [`QState`]
//! keeps only the keys and values of the two summaries (2 · 2 · M · D activations).
//! [`QuantWeights::masses`] then recomputes task j through both blocks and the head.
//! Per task nothing is stored: O(1) scalars, and O(M·D + D·F + D·G + G·B) time.
//!
//! # Activation cache
//! A core built with a cache capacity `C > 0` ([`QState`], [`QuantModel`]'s last const
//! parameter, default 0) keeps each block's input for the first `C` tasks (`LAYERS · D`
//! activations a task, 16 bytes at the robot shape with i8): the pass of block l starts from
//! the cached input of block l − 1 instead of recomputing the task from its features, and
//! the masses start from the cached input of the last block. Tasks beyond `C` are
//! recomputed as above, so memory stays fixed whatever T is and the result is the same bit
//! for bit (tests/tests/quant_golden.rs runs the goldens with C = 0, 100 and 512). The
//! small firmware profile caches all its 64 tasks (1 KiB); the T = 4096 profile none.

#[cfg(formica_dsp)]
mod dsp;
pub mod layout;
pub mod rule;
#[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
mod sse2;

use core::fmt;
use core::marker::PhantomData;

use crate::blob::{Blob, BlobError, LinearParts, QBlock, QLinear};
use crate::decide::DensitySource;
use crate::error::Result;
use crate::fixed::{
    div_floor, exp2_neg_u32, recip, round_shift_nz, Prepared, Prepared2, Requant, RowRequant,
    RowRequant2, ATT_FRAC, MASS_FRAC, PROB_FRAC,
};
use crate::grid::{Density, BINS};
use crate::marginal::competing_accepted_weights;
use crate::model::{features, Shape, INPUTS, LAYERS, ROBOT_SHAPE};
use crate::problem::{Scenario, Task};
use crate::quantile::{quantile_of_weights, BinWeights};
use layout::{block_linear, op, EMBED, HEAD1, HEAD2};
use rule::{BlobRule, Deployed};

mod sealed {
    pub trait Sealed {}
    impl Sealed for i8 {}
    impl Sealed for i16 {}
}

/// An activation type: i8 or i16, symmetric (range `−MAX ..= MAX`).
pub trait Activation:
    Copy + Default + PartialEq + Eq + fmt::Debug + Send + Sync + 'static + sealed::Sealed
{
    /// Width in bits (the blob's `act_bits`).
    const BITS: u8;
    /// Bytes per value in the blob.
    const BYTES: usize;
    /// Largest magnitude.
    const MAX: i32;
    /// Saturates to `−MAX ..= MAX`.
    fn sat(v: i64) -> Self;
    /// Saturates an i32 to `−MAX ..= MAX` (the same as [`Activation::sat`], in 32 bits).
    fn sat32(v: i32) -> Self;
    /// The value.
    fn get(self) -> i32;
    /// Reads a little-endian value (0 if `b` is too short).
    fn read_le(b: &[u8]) -> Self;
    /// The low byte of the two's-complement value (all of an i8).
    fn low_byte(self) -> u8;
}

/// The two activation types: the same saturating arithmetic, their own width.
macro_rules! activation {
    ($t:ty, $bytes:literal) => {
        impl Activation for $t {
            const BITS: u8 = <$t>::BITS as u8;
            const BYTES: usize = $bytes;
            const MAX: i32 = <$t>::MAX as i32;
            #[inline(always)]
            fn sat(v: i64) -> Self {
                v.clamp(
                    -(<Self as Activation>::MAX as i64),
                    <Self as Activation>::MAX as i64,
                ) as $t
            }
            #[inline(always)]
            fn sat32(v: i32) -> Self {
                v.clamp(-<Self as Activation>::MAX, <Self as Activation>::MAX) as $t
            }
            #[inline(always)]
            fn get(self) -> i32 {
                i32::from(self)
            }
            #[inline(always)]
            fn low_byte(self) -> u8 {
                self as u8
            }
            #[inline]
            fn read_le(b: &[u8]) -> Self {
                match b.get(..$bytes).map(<[u8; $bytes]>::try_from) {
                    Some(Ok(v)) => <$t>::from_le_bytes(v),
                    _ => 0,
                }
            }
        }
    };
}
activation!(i8, 1);
activation!(i16, 2);

/// The name of a quantised model in reports (`model <name>` of the firmware report):
/// `formica-w8a8` or `formica-w8a16` (int8 weights, 8- or 16-bit activations).
pub const fn model_name(act_bits: u8) -> &'static str {
    if act_bits == 8 {
        "formica-w8a8"
    } else {
        "formica-w8a16"
    }
}

/// The report name of `formica-id` (docs/ids.md §3b) over the int8 model with `act_bits`-bit
/// activations: `formica-id-w8a8` or `formica-id-w8a16`.
pub const fn id_model_name(act_bits: u8) -> &'static str {
    if act_bits == 8 {
        "formica-id-w8a8"
    } else {
        "formica-id-w8a16"
    }
}

/// Scores and logits are clamped to ±2^30 in Q.12 (±2^18 bits: far beyond any softmax that
/// matters), so differences of two of them fit i32.
const SCORE_LIMIT: i64 = 1 << 30;

/// `Σ w_i x_i` of one row of `I` int8 weights (i32: the blob check bounds every row), four
/// terms a step: on the Cortex-M4 at opt-level `s` (no automatic unrolling) 4.25 instructions
/// a term (`ldrsb`, `ldrsb`, `smlabb`, the step's counter) instead of 6 for a plain loop.
#[inline(always)]
fn dot<A: Activation, const I: usize>(w: &[u8; I], x: &[A; I]) -> i32 {
    #[cfg(formica_dsp)]
    if A::BITS == 8 {
        return dsp_dot2(w, None, x).0;
    }
    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    if let (8, Ok(w8), Ok(x8)) = (
        A::BITS,
        <&[u8; 8]>::try_from(&w[..]),
        <&[A; 8]>::try_from(&x[..]),
    ) {
        return sse2::dot8(w8, x8.map(A::low_byte));
    }
    let term = |w: u8, x: A| i32::from(w as i8).wrapping_mul(x.get());
    // four terms per step even where the compiler does not unroll (opt-level "s")
    let quads = w
        .chunks_exact(4)
        .zip(x.chunks_exact(4))
        .fold(0i32, |s, (w, x)| match (w, x) {
            ([w0, w1, w2, w3], [x0, x1, x2, x3]) => s
                .wrapping_add(term(*w0, *x0))
                .wrapping_add(term(*w1, *x1))
                .wrapping_add(term(*w2, *x2))
                .wrapping_add(term(*w3, *x3)),
            _ => s,
        });
    let rest = w.chunks_exact(4).remainder().iter();
    rest.zip(x.chunks_exact(4).remainder())
        .fold(quads, |s, (&w, &x)| s.wrapping_add(term(w, x)))
}

/// Rows with fewer inputs than this take [`dot2`] for i8 activations: `I · 128² < 2^22`.
const PAIR_INPUTS: usize = 1 << 8;

/// `Σ w_i x_i` and `Σ v_i x_i` of two rows of `I < 256` int8 weights against one i8
/// activation vector, in one 64-bit accumulator (SWAR, "two rows per multiply"): the
/// weights enter as `p_i = w_i + v_i · 2^23` (fits i32 for every int8 pair) and
/// `acc = Σ p_i x_i = L + H · 2^23` with `L = Σ w_i x_i`, `|L| ≤ I · 128² < 2^22`, so the low
/// 23 bits of `acc`, sign-extended, are `L` and `(acc − L) / 2^23` is `H = Σ v_i x_i`: both
/// exact, the same values as two [`dot`]s. On the Cortex-M4 a term pair is `ldrsb`, `ldrsb`,
/// `add … lsl #23`, `smlal` and the shared `ldrsb` of `x_i`: about 2.8 instructions a
/// multiply-add with the loop (measured), where one row at a time took 4.25.
#[inline(always)]
fn dot2<A: Activation, const I: usize>(w: &[u8; I], v: &[u8; I], x: &[A; I]) -> (i32, i32) {
    #[cfg(formica_dsp)]
    if A::BITS == 8 {
        return dsp_dot2(w, Some(v), x);
    }
    let term = |w: u8, v: u8, x: A| {
        let p = i32::from(w as i8).wrapping_add(i32::from(v as i8) << 23);
        i64::from(p) * i64::from(x.get())
    };
    // index loops over fixed-size chunks: constant trip counts, no bounds checks, and no
    // iterator adaptors left un-inlined at opt-level "s"
    let (w4, wr) = w.as_chunks::<4>();
    let (v4, vr) = v.as_chunks::<4>();
    let (x4, xr) = x.as_chunks::<4>();
    let mut acc = 0i64;
    for k in 0..w4.len() {
        if let (Some(&[w0, w1, w2, w3]), Some(&[v0, v1, v2, v3]), Some(&[x0, x1, x2, x3])) =
            (w4.get(k), v4.get(k), x4.get(k))
        {
            acc = acc
                .wrapping_add(term(w0, v0, x0))
                .wrapping_add(term(w1, v1, x1))
                .wrapping_add(term(w2, v2, x2))
                .wrapping_add(term(w3, v3, x3));
        }
    }
    for k in 0..wr.len() {
        if let (Some(&w), Some(&v), Some(&x)) = (wr.get(k), vr.get(k), xr.get(k)) {
            acc = acc.wrapping_add(term(w, v, x));
        }
    }
    let lo = ((acc as i32) << 9) >> 9;
    let hi = (acc.wrapping_sub(i64::from(lo)) >> 23) as i32;
    (lo, hi)
}

/// [`dot2`] (or [`dot`] with `v = None`) of i8 activations with the DSP instructions
/// ([`dsp`]): per four inputs one load of the inputs and one of each row's weights, `SXTB16`
/// twice for each, `SMLAD` twice per row; the same sums as the portable loops.
#[cfg(formica_dsp)]
#[inline(always)]
fn dsp_dot2<A: Activation, const I: usize>(
    w: &[u8; I],
    v: Option<&[u8; I]>,
    x: &[A; I],
) -> (i32, i32) {
    let word = |b: &[u8; 4]| u32::from_le_bytes(*b);
    let (w4, wr) = w.as_chunks::<4>();
    let (x4, xr) = x.as_chunks::<4>();
    let (mut a, mut b) = (0i32, 0i32);
    for (k, (wq, xq)) in w4.iter().zip(x4).enumerate() {
        let xw = u32::from_le_bytes([
            xq[0].low_byte(),
            xq[1].low_byte(),
            xq[2].low_byte(),
            xq[3].low_byte(),
        ]);
        let (xe, xo) = (dsp::sxtb16(xw), dsp::sxtb16_ror8(xw));
        let ww = word(wq);
        a = dsp::smlad(dsp::sxtb16(ww), xe, a);
        a = dsp::smlad(dsp::sxtb16_ror8(ww), xo, a);
        if let Some(vq) = v.and_then(|v| v.as_chunks::<4>().0.get(k)) {
            let vw = word(vq);
            b = dsp::smlad(dsp::sxtb16(vw), xe, b);
            b = dsp::smlad(dsp::sxtb16_ror8(vw), xo, b);
        }
    }
    let vr = v.map_or(&[][..], |v| v.as_chunks::<4>().1);
    for (k, (&wi, xi)) in wr.iter().zip(xr).enumerate() {
        a = a.wrapping_add(i32::from(wi as i8).wrapping_mul(xi.get()));
        if let Some(&vi) = vr.get(k) {
            b = b.wrapping_add(i32::from(vi as i8).wrapping_mul(xi.get()));
        }
    }
    (a, b)
}

/// `W_o x` for every row o of `weight` (i8 activations: two rows at a time, [`dot2`]).
#[inline(always)]
fn row_dots<A: Activation, const I: usize>(
    weight: &[[u8; I]],
    x: &[A; I],
    mut f: impl FnMut(usize, i32),
) {
    if A::BITS == 8 && I < PAIR_INPUTS && cfg!(not(target_pointer_width = "64")) {
        let (pairs, odd) = weight.as_chunks::<2>();
        for (k, [w, v]) in pairs.iter().enumerate() {
            let (a, b) = dot2(w, v, x);
            for (o, acc) in [(2 * k, a), (2 * k + 1, b)] {
                f(o, acc);
            }
        }
        if let Some(w) = odd.first() {
            f(weight.len() - 1, dot(w, x));
        }
    } else {
        for (o, w) in weight.iter().enumerate() {
            f(o, dot(w, x));
        }
    }
}

/// `Σ a_i b_i` of two activation vectors, exact in i64. Products are summed in pairs in i32
/// first: `|a_0 b_0 + a_1 b_1| ≤ 2 · 32767² < 2^31` (activations are symmetric, never −32768).
#[inline(always)]
fn dot_act<A: Activation>(a: &[A], b: &[A]) -> i64 {
    let pairs = a
        .chunks_exact(2)
        .zip(b.chunks_exact(2))
        .fold(0i64, |s, (x, y)| match (x, y) {
            ([x0, x1], [y0, y1]) => s + i64::from(x0.get() * y0.get() + x1.get() * y1.get()),
            _ => s,
        });
    let odd = a
        .chunks_exact(2)
        .remainder()
        .iter()
        .zip(b.chunks_exact(2).remainder())
        .fold(0i64, |s, (x, y)| s + i64::from(x.get() * y.get()));
    pairs + odd
}

/// A `MAB_b` score `q_h · K_m,h` in Q.12 log2 units (within ±2^30); `p` is `r` prepared for
/// `|q_h · K_m,h| ≤ dh · 127²` (used for i8 activations only).
#[inline(always)]
fn score<A: Activation>(r: &Requant, p: Prepared, a: &[A], b: &[A]) -> i32 {
    if A::BITS == 8 {
        // |Σ a_i b_i| ≤ dh · 127² fits i32 (dh < 2^17): the same value in 32 bits
        let d = a
            .iter()
            .zip(b)
            .fold(0i32, |s, (x, y)| s.wrapping_add(x.get() * y.get()));
        // = apply_i32_clamp30(d) of the block's requantisation
        p.apply_clamp30(d, || *r)
    } else {
        r.apply(dot_act(a, b)).clamp(-SCORE_LIMIT, SCORE_LIMIT) as i32
    }
}

/// `round(w · r · 2^−n)` for a softmax weight `w ≤ 2^15` and a reciprocal `r ≤ 2^46`
/// (non-negative, so round half up is `(w r + 2^(n−1)) >> n`; the product stays below 2^61).
#[inline(always)]
fn scale_weight(w: u32, r: i64, n: u32) -> u64 {
    (u64::from(w) * r as u64 + (1 << (n - 1))) >> n
}

/// A linear map's `O` rows of `I` inputs as fixed-size arrays: weights, little-endian biases
/// and multipliers, shifts (and residual multipliers). Built once per use from the blob's
/// sections; fixed sizes let the compiler drop every bounds check and run the row loop on one
/// counter.
struct Rows<'a, const I: usize, const O: usize> {
    weight: &'a [[u8; I]; O],
    bias: &'a [[u8; 4]; O],
    mult: &'a [[u8; 4]; O],
    shift: &'a [u8; O],
    /// Every row's shift is 32 (no pre-shift; [`Lin::shift32`]).
    shift32: bool,
}

/// A linear map of the blob, with whether every one of its rows has the shift 32 (found once,
/// when the weights are made: [`QuantWeights::new`]). Such rows need no pre-shift, and their
/// loop is compiled with the shift as a constant: `RowRequant::apply` is one `smull` and the
/// rounding, with no per-row shift loaded (the exporter picks n = 32 wherever the row's
/// requantisation scale is below 1/2, nearly every non-residual row).
#[derive(Clone, Copy)]
struct Lin<'b, 'a> {
    linear: &'b QLinear<'a>,
    shift32: bool,
    /// On the Cortex-M4/M7: its rows as laid out for [`dsp::rows8`] (empty: not laid out).
    #[cfg(formica_dsp)]
    rows8: &'b [dsp::Row8],
}

/// The first `O` items of `s` as an array (`None` if `s` is shorter).
#[inline(always)]
fn first<T, const O: usize>(s: &[T]) -> Option<&[T; O]> {
    s.get(..O).and_then(|s| s.try_into().ok())
}

impl<'a, const I: usize, const O: usize> Rows<'a, I, O> {
    /// The rows of `l` (`None` for short sections: never for a checked blob).
    #[inline(always)]
    fn of(l: &LinearParts<'a>, shift32: bool) -> Option<Self> {
        Some(Self {
            weight: first(l.weight.as_chunks::<I>().0)?,
            bias: first(l.bias.as_chunks::<4>().0)?,
            mult: first(l.mult.as_chunks::<4>().0)?,
            shift: first(l.shift)?,
            shift32,
        })
    }

    /// Row o's pre-activation `W_o x + b_o` and its requantisation, for every row (i8
    /// activations: two rows at a time, [`dot2`]); the loop is compiled twice, once with
    /// the shift 32 as a constant ([`Lin`]).
    #[inline(always)]
    fn each<A: Activation>(&self, x: &[A; I], mut f: impl FnMut(usize, i32, RowRequant)) {
        // on x86-64 the second loop measured slower (inlining), so hosts keep one
        if cfg!(formica_dsp) && self.shift32 {
            self.each_shift(x, |_| Some(32), &mut f);
        } else {
            self.each_shift(x, |o| self.shift.get(o).copied(), &mut f);
        }
    }

    #[inline(always)]
    fn each_shift<A: Activation>(
        &self,
        x: &[A; I],
        shift: impl Fn(usize) -> Option<u8>,
        f: &mut impl FnMut(usize, i32, RowRequant),
    ) {
        let row = |o: usize, acc: i32| {
            let (Some(b), Some(m), Some(shift)) = (self.bias.get(o), self.mult.get(o), shift(o))
            else {
                return;
            };
            let r = RowRequant {
                mult: u32::from_le_bytes(*m),
                shift,
            };
            f(o, acc.wrapping_add(i32::from_le_bytes(*b)), r);
        };
        row_dots(self.weight, x, row);
    }
}

/// `y = requant(W x + b)` (optionally clamped at 0).
#[inline]
fn linear<A: Activation, const I: usize, const O: usize>(
    l: Lin<'_, '_>,
    x: &[A; I],
    relu: bool,
) -> [A; O] {
    #[cfg(formica_dsp)]
    if let (Ok(rows), Ok(x8)) = (
        <&[dsp::Row8; O]>::try_from(l.rows8),
        <&[A; dsp::ROW8_INPUTS]>::try_from(&x[..]),
    ) {
        if let Some(v) = dsp::rows8(rows, &dsp::pack_quads(x8)) {
            return v.map(|v| A::sat32(if relu { v.max(0) } else { v }));
        }
    }
    let mut y = [A::default(); O];
    if let Some(rows) = Rows::<I, O>::of(&l.linear.parts(I, O, false), l.shift32) {
        rows.each(x, |o, acc, r| {
            let v = r.apply(acc);
            if let Some(yo) = y.get_mut(o) {
                *yo = A::sat32(if relu { v.max(0) } else { v });
            }
        });
    }
    y
}

/// `y = requant(W u + b, residual h)`: both terms, one rounding.
#[inline]
fn linear_res<A: Activation, const I: usize, const O: usize>(
    l: Lin<'_, '_>,
    u: &[A; I],
    h: &[A; O],
) -> [A; O] {
    let mut y = [A::default(); O];
    let l = l.linear.parts(I, O, true);
    // residual rows take the generic loop (their scale is near 1: shifts below 32)
    let (Some(rows), Some(res)) = (
        Rows::<I, O>::of(&l, false),
        first::<_, O>(l.residual.as_chunks::<4>().0),
    ) else {
        return y;
    };
    rows.each(u, |o, acc, r| {
        let (Some(yo), Some(hv), Some(res)) = (y.get_mut(o), h.get(o), res.get(o)) else {
            return;
        };
        let r2 = RowRequant2 {
            mult_a: r.mult,
            mult_b: u32::from_le_bytes(*res),
            shift: r.shift,
        };
        *yo = A::sat32(r2.apply(acc, hv.get()));
    });
    y
}

/// The set-level scores of a task by the DSP loop ([`dsp::rows8`]) where the score rows are
/// laid out (D = 8, M · H = 16, on the Cortex-M4/M7): `true` if it wrote `scores`.
#[inline(always)]
fn score_rows8<A: Activation, const D: usize, const M: usize, const H: usize>(
    l: Lin<'_, '_>,
    x: &[A; D],
    scores: &mut [[i32; H]; M],
) -> bool {
    #[cfg(formica_dsp)]
    if let (Ok(rows), Ok(x8)) = (
        <&[dsp::Row8; dsp::SCORE_ROWS]>::try_from(l.rows8),
        <&[A; dsp::ROW8_INPUTS]>::try_from(&x[..]),
    ) {
        if let (Some(v), true) = (
            dsp::rows8(rows, &dsp::pack_quads(x8)),
            M * H == dsp::SCORE_ROWS,
        ) {
            for (s, v) in scores.as_flattened_mut().iter_mut().zip(v) {
                // within ±2^30: the row's bound (blob check)
                *s = v;
            }
            return true;
        }
    }
    let _ = (l, x, scores);
    false
}

/// The logits in Q.12 log2 units (inlined as [`QuantWeights::logits`] is).
#[cfg_attr(formica_dsp, inline(always))]
#[cfg_attr(not(formica_dsp), inline)]
fn logit_layer<A: Activation, const I: usize>(l: Lin<'_, '_>, x: &[A; I]) -> [i32; BINS] {
    let mut y = [0i32; BINS];
    if let Some(rows) = Rows::<I, BINS>::of(&l.linear.parts(I, BINS, false), l.shift32) {
        rows.each(x, |o, acc, r| {
            if let Some(yo) = y.get_mut(o) {
                // within ±2^30 (= SCORE_LIMIT): the row's bound (blob check)
                *yo = r.apply(acc);
            }
        });
    }
    y
}

/// The largest logit. One small loop, not inlined: the 64 logits' maximum fully unrolled
/// took 488 bytes more of the Cortex-M4 image's flash (for 14 k fewer instructions per
/// T = 64 decision: the flash margin was 108 bytes).
#[inline(never)]
fn max_of(v: &[i32; BINS]) -> i32 {
    // eight at a time (two `LDM`s and eight compare-and-selects a step; the same maximum)
    let (eights, rest) = v.as_chunks::<8>();
    let m = eights.iter().fold(i32::MIN, |m, c| {
        let [a, b, c, d, e, f, g, h] = *c;
        m.max(a).max(b).max(c).max(d).max(e).max(f).max(g).max(h)
    });
    rest.iter().fold(m, |m, &x| m.max(x))
}
/// Softmax of Q.12 log2 logits into Q0.16 masses: `w_k = 2^(l_k − max)` in Q0.15
/// ([`exp2_neg`](crate::fixed::exp2_neg)), `S = Σ w_k`, `p_k = round(w_k · floor(2^46 / S) · 2^−30)` (one reciprocal,
/// then one rounding per mass). The masses sum to 2^16 within ±B.
pub fn softmax_q16(logits: &[i32; BINS]) -> [u32; BINS] {
    let mx = logits.iter().copied().max().unwrap_or(0);
    // logits lie within ±2^30: 0 ≤ mx − l ≤ 2^31, exact as u32 (`map`: nothing cleared first)
    let w = logits.map(|l| exp2_neg_u32(mx.wrapping_sub(l) as u32));
    let total = w.iter().fold(0i64, |t, &wk| t + i64::from(wk));
    let r = recip(PROB_FRAC + MASS_FRAC + 15, total);
    w.map(|wk| scale_weight(wk, r, 30) as u32)
}

/// Per-core state left by [`QuantWeights::prepare`]: keys and values of both summaries, and
/// every block's inputs of the first `C` tasks (the activation cache, module header).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct QState<A, const D: usize, const M: usize, const C: usize = 0> {
    keys: [[[A; D]; M]; LAYERS],
    values: [[[A; D]; M]; LAYERS],
    cache: [[[A; D]; LAYERS]; C],
}

/// The model's rows laid out for the Cortex-M4/M7 DSP loops (5 964 bytes there, nothing on
/// other targets): memory the caller gives [`QuantWeights::with_dsp_tables`] once, next to
/// the blob, so that the model itself stays small to move.
#[cfg(formica_dsp)]
pub type DspTables = dsp::Tables;

/// The model's rows laid out for the Cortex-M4/M7 DSP loops: nothing on this target (it has
/// no DSP loops).
#[cfg(not(formica_dsp))]
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct DspTables;

#[cfg(not(formica_dsp))]
impl DspTables {
    /// Empty tables (nothing to lay out on this target).
    pub const fn new() -> Self {
        Self
    }
}

impl<A: Activation, const D: usize, const M: usize, const C: usize> QState<A, D, M, C> {
    /// Zeroed state.
    pub fn new() -> Self {
        Self {
            keys: [[[A::default(); D]; M]; LAYERS],
            values: [[[A::default(); D]; M]; LAYERS],
            cache: [[[A::default(); D]; LAYERS]; C],
        }
    }
    /// Summary keys of block `layer` (scale `isab{l}.b.k`).
    pub fn keys(&self, layer: usize) -> Option<&[[A; D]; M]> {
        self.keys.get(layer)
    }
    /// Summary values of block `layer` (scale `isab{l}.b.v`).
    pub fn values(&self, layer: usize) -> Option<&[[A; D]; M]> {
        self.values.get(layer)
    }
}

impl<A: Activation, const D: usize, const M: usize, const C: usize> Default for QState<A, D, M, C> {
    fn default() -> Self {
        Self::new()
    }
}

/// One task's intermediates (for the parity tests and firmware-sim's reports).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TaskTrace<A, const D: usize, const G: usize> {
    /// `x0`, `x1`, `x2` (the embedding and each block's output).
    pub x: [[A; D]; LAYERS + 1],
    /// `head.u`.
    pub head_u: [A; G],
    /// Logits, Q.12 log2 units.
    pub logits: [i32; BINS],
    /// Masses, Q0.16.
    pub masses: [u32; BINS],
}

/// Validated quantised weights of shape `<D, M, H, F, G>` with activations `A`: a view into
/// the blob's bytes (flash on a robot), `Copy`, checked once in [`QuantWeights::new`].
#[derive(Debug, Clone, Copy)]
pub struct QuantWeights<
    'a,
    A,
    const D: usize,
    const M: usize,
    const H: usize,
    const F: usize,
    const G: usize,
> {
    blob: Blob<'a>,
    /// Bit `id` set: every row of linear `id` has the shift 32 ([`Lin`]).
    shift32: u32,
    /// On the Cortex-M4/M7: the rows laid out for the DSP loops, if given
    /// ([`Self::with_dsp_tables`]).
    #[cfg(formica_dsp)]
    tables: Option<&'a dsp::Tables>,
    _act: PhantomData<fn() -> A>,
}

impl<
        'a,
        A: Activation,
        const D: usize,
        const M: usize,
        const H: usize,
        const F: usize,
        const G: usize,
    > QuantWeights<'a, A, D, M, H, F, G>
{
    /// The shape these const generics describe.
    pub const SHAPE: Shape = Shape {
        inputs: INPUTS as u32,
        dim: D as u32,
        inducing: M as u32,
        heads: H as u32,
        ff: F as u32,
        head_hidden: G as u32,
        bins: BINS as u32,
        layers: LAYERS as u32,
    };

    /// Takes a validated blob for this shape and activation type.
    ///
    /// ```compile_fail
    /// // H must divide D.
    /// let _ = formica_core::quant::QuantWeights::<i8, 15, 8, 2, 32, 32>::from_bytes(&[]);
    /// ```
    ///
    /// # Errors
    /// [`BlobError::ShapeMismatch`] and [`BlobError::ActivationMismatch`].
    pub fn new(blob: Blob<'a>) -> core::result::Result<Self, BlobError> {
        const {
            assert!(
                D > 0 && M > 0 && H > 0 && F > 0 && G > 0 && D.is_multiple_of(H),
                "widths must be positive and H must divide D"
            );
            assert!(
                D as u32 <= crate::blob::MAX_DIM
                    && M as u32 <= crate::blob::MAX_INDUCING
                    && F as u32 <= crate::blob::MAX_FF
                    && G as u32 <= crate::blob::MAX_HEAD_HIDDEN,
                "beyond the core's limits"
            );
        };
        if blob.shape() != Self::SHAPE {
            return Err(BlobError::ShapeMismatch {
                found: blob.shape(),
                expected: Self::SHAPE,
            });
        }
        if blob.act_bits() != A::BITS {
            return Err(BlobError::ActivationMismatch {
                found: blob.act_bits(),
                expected: A::BITS,
            });
        }
        let mut shift32 = 0u32;
        for (id, l) in blob.payload().linears.iter().enumerate() {
            let Some(spec) = layout::linear_spec(&Self::SHAPE, id) else {
                continue;
            };
            let parts = l.parts(spec.inputs, spec.outputs, spec.residual_bytes() > 0);
            if id < 32 && !parts.shift.is_empty() && parts.shift.iter().all(|&n| n == 32) {
                shift32 |= 1 << id;
            }
        }
        Ok(Self {
            blob,
            shift32,
            #[cfg(formica_dsp)]
            tables: None,
            _act: PhantomData,
        })
    }

    /// These weights with their rows laid out in `tables` for the Cortex-M4/M7 DSP loops
    /// (`quant/dsp.rs`: the head's output rows and the per-task 8-input linears of the
    /// robot shape, pre-extended to halfwords with their requantisation, 5 964 bytes).
    /// The same values bit for bit, in about 15 % fewer instructions per decision there; on
    /// other targets, and for other shapes, the weights unchanged. Laid out once, here;
    /// `tables` stays borrowed for as long as the weights.
    #[must_use]
    pub fn with_dsp_tables(self, tables: &'a mut DspTables) -> Self {
        #[cfg(formica_dsp)]
        {
            self.lay_out(tables);
            Self {
                tables: Some(tables),
                ..self
            }
        }
        #[cfg(not(formica_dsp))]
        {
            let DspTables = *tables;
            self
        }
    }

    /// [`Blob::parse`] then [`Self::new`].
    ///
    /// # Errors
    /// Every [`BlobError`].
    #[inline(never)]
    pub fn from_bytes(bytes: &'a [u8]) -> core::result::Result<Self, BlobError> {
        Self::new(Blob::parse(bytes)?)
    }

    /// The validated blob.
    pub fn blob(&self) -> &Blob<'a> {
        &self.blob
    }

    /// The blob's deployment rule.
    pub fn rule(&self) -> BlobRule {
        self.blob.rule()
    }

    #[inline(always)]
    fn lin(&self, id: usize) -> Lin<'_, 'a> {
        const EMPTY: QLinear<'static> = QLinear { data: &[] };
        Lin {
            linear: self.blob.payload().linears.get(id).unwrap_or(&EMPTY),
            shift32: id < 32 && (self.shift32 >> id) & 1 == 1,
            #[cfg(formica_dsp)]
            rows8: self.tables.map_or(&[], |t| t.rows(id)),
        }
    }

    #[inline(always)]
    fn block(&self, layer: usize) -> QBlock<'a> {
        self.blob
            .payload()
            .blocks
            .get(layer)
            .copied()
            .unwrap_or_default()
    }

    /// The quantised features of a task: `round(φ_i · inv_i)` saturated (float, then integer).
    pub fn input(&self, scn: &Scenario<'_>, task: &Task) -> [A; INPUTS] {
        let phi = features(scn, task);
        let mut q = [A::default(); INPUTS];
        for ((qi, f), inv) in q
            .iter_mut()
            .zip(&phi)
            .zip(&self.blob.payload().input_inv_scale)
        {
            // `as i32` saturates (NaN → 0), then to the activation range (i32, not i64: one
            // `vcvt` on an FPU instead of a software conversion); the blob check keeps `inv`
            // finite and positive
            *qi = A::sat32(libm::roundf(f * inv) as i32);
        }
        q
    }

    fn embed(&self, scn: &Scenario<'_>, task: &Task) -> [A; D] {
        linear::<A, INPUTS, D>(self.lin(EMBED), &self.input(scn, task), false)
    }

    /// `MAB_b(x, summary)` of block `layer` for one task: per head, scores `q_h · K_m,h`
    /// (Q.12 log2), weights `w_m = 2^(s_m − max)` (Q0.15), probabilities
    /// `p_m = round(w_m · floor(2^46 / Σw) · 2^−31)` (Q0.15, one reciprocal per head), the
    /// attention sum `Σ_m p_m V_m,h` in i32 (`≤ (2^15 + M) · A_max < 2^31`), then
    /// `h = requant(q, attention)`, `FF(h)`.
    fn mab_task(
        &self,
        layer: usize,
        x: &[A; D],
        keys: &[[A; D]; M],
        values: &[[A; D]; M],
    ) -> [A; D] {
        let dh = D / H;
        let blk = self.block(layer);
        // the block's score and attention requantisations, prepared once for this task: the
        // bounds of a score (dh products of two activations) and of the attention terms
        // (an activation; Σ_m p_m V ≤ (2^15 + M) · A::MAX)
        let a_max = A::MAX as u32;
        let score_p = Prepared::new(&blk.score_b, (dh as u32).saturating_mul(a_max * a_max));
        let attn_p = Prepared2::new(
            &blk.attn_b,
            a_max,
            ((1u32 << PROB_FRAC) + M as u32).saturating_mul(a_max),
        );
        let q: [A; D] = linear(self.lin(block_linear(layer, op::B_QUERY)), x, false);
        let mut h = [A::default(); D];
        for (head, (qh, hh)) in q.chunks_exact(dh).zip(h.chunks_exact_mut(dh)).enumerate() {
            let lo = head * dh;
            let mut s = [0i32; M];
            for (sm, k) in s.iter_mut().zip(keys) {
                *sm = score(
                    &blk.score_b,
                    score_p,
                    qh,
                    k.get(lo..lo + dh).unwrap_or_default(),
                );
            }
            let mx = s.iter().copied().max().unwrap_or(0);
            let mut w = [0u32; M];
            let mut total = 0i64;
            for (wm, &sm) in w.iter_mut().zip(&s) {
                // 0 ≤ mx − sm ≤ 2^31: exact as u32
                *wm = exp2_neg_u32(mx.wrapping_sub(sm) as u32);
                total += i64::from(*wm);
            }
            let r = recip(PROB_FRAC + 31, total);
            let mut att = [0i32; D];
            for (&wm, v) in w.iter().zip(values) {
                // p_m in Q0.15 (≤ 2^15)
                let p = scale_weight(wm, r, 31) as i32;
                for (a, vv) in att.iter_mut().zip(v.get(lo..lo + dh).unwrap_or_default()) {
                    *a = a.wrapping_add(p.wrapping_mul(vv.get()));
                }
            }
            for ((hv, qv), a) in hh.iter_mut().zip(qh).zip(&att) {
                *hv = A::sat32(attn_p.apply(qv.get(), *a, || blk.attn_b));
            }
        }
        let u: [A; F] = linear(self.lin(block_linear(layer, op::B_FF1)), &h, true);
        linear_res(self.lin(block_linear(layer, op::B_FF2)), &u, &h)
    }

    /// The input of block `layer` for task `j` (`task`) during [`Self::prepare`]: block
    /// `layer − 1` of the input cached by the previous pass, or recomputed from the task
    /// ([`Self::through`]). The same value either way.
    #[inline(always)]
    fn pass_input<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        layer: usize,
        scn: &Scenario<'_>,
        j: usize,
        task: &Task,
    ) -> [A; D] {
        if let Some(prev) = layer.checked_sub(1) {
            let cached = state.cache.get(j).and_then(|c| c.get(prev));
            if let (Some(x), Some(k), Some(v)) =
                (cached, state.keys.get(prev), state.values.get(prev))
            {
                return self.mab_task(prev, x, k, v);
            }
        }
        self.through(state, layer, scn, task)
    }

    /// Task `task` through the first `layers` blocks (0: the embedding only).
    fn through<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        layers: usize,
        scn: &Scenario<'_>,
        task: &Task,
    ) -> [A; D] {
        let mut x = self.embed(scn, task);
        for (layer, (keys, values)) in state
            .keys
            .iter()
            .zip(&state.values)
            .take(layers)
            .enumerate()
        {
            x = self.mab_task(layer, &x, keys, values);
        }
        x
    }

    /// The set-level pass (module header): streams the tasks through each block's
    /// inducing-point attention and stores the summaries' keys and values in `state`.
    /// O(T · (D² + M·D + D·F)) time, O(M·D) memory whatever T is.
    ///
    /// Per task and (inducing point m, head h), with the score `s` of the `a.score` row
    /// (m, h) and the task's value vector `v`: if `s` exceeds the running max, the running
    /// denominator and value sums are rescaled by `c = 2^(old − s)` (Q0.15, each product
    /// rounded once) and the task enters with weight 1 (2^15); otherwise it enters with
    /// weight `2^(s − max)`. At the end `att = round(acc · 2^8 / den)` (exact division,
    /// half up) and `a.h = requant(q_I, att)`.
    ///
    /// Not inlined: its O(M·D) working arrays then live in its own stack frame, released
    /// when it returns, instead of widening the caller's.
    #[inline(never)]
    pub fn prepare<const C: usize>(&self, scn: &Scenario<'_>, state: &mut QState<A, D, M, C>) {
        let dh = D / H;
        for layer in 0..LAYERS {
            let blk = self.block(layer);
            let mut qi = [[A::default(); D]; M];
            for (row, bytes) in qi.iter_mut().zip(blk.inducing_q.chunks_exact(D * A::BYTES)) {
                for (v, b) in row.iter_mut().zip(bytes.chunks_exact(A::BYTES)) {
                    *v = A::read_le(b);
                }
            }
            let (score_l, value_l) = (
                self.lin(block_linear(layer, op::A_SCORE)),
                self.lin(block_linear(layer, op::A_VALUE)),
            );
            // running max (Q.12), denominator (Q0.15 sum) and weighted value sums per
            // (inducing point, head); i32::MIN as "no task yet" (every score is within
            // ±2^30) makes the first rescale 0
            let mut mx = [[i32::MIN; H]; M];
            let mut den = [[0i64; H]; M];
            let mut acc = [[0i64; D]; M];
            let score_parts = score_l.linear.parts(D, M * H, false);
            let score_rows = score_parts.weight.as_chunks::<D>().0;
            // the M·H scores of a task, Q.12 log2 units (row o = m·H + h); cleared once a
            // layer, not once a task: the DSP rows write every score of every task
            let mut scores = [[0i32; H]; M];
            for (j, task) in scn.tasks().iter().enumerate() {
                let x = self.pass_input(state, layer, scn, j, task);
                if let Some(c) = state.cache.get_mut(j).and_then(|c| c.get_mut(layer)) {
                    *c = x;
                }
                let v: [A; D] = linear(value_l, &x, false);
                if !score_rows8(score_l, &x, &mut scores) {
                    scores = [[0i32; H]; M];
                    row_dots(score_rows, &x, |o, dot| {
                        let (Some(b), Some(mult), Some(&shift), Some(s)) = (
                            score_parts.bias.as_chunks::<4>().0.get(o),
                            score_parts.mult.as_chunks::<4>().0.get(o),
                            score_parts.shift.get(o),
                            scores.get_mut(o / H).and_then(|r| r.get_mut(o % H)),
                        ) else {
                            return;
                        };
                        let r = RowRequant {
                            mult: u32::from_le_bytes(*mult),
                            shift,
                        };
                        // within ±2^30: the row's bound (blob check)
                        *s = r.apply(dot.wrapping_add(i32::from_le_bytes(*b)));
                    });
                }
                let per_point = mx.iter_mut().zip(&mut den).zip(&mut acc).zip(&scores);
                for (((mxm, denm), accm), sm) in per_point {
                    let heads = accm
                        .chunks_exact_mut(dh)
                        .zip(v.chunks_exact(dh))
                        .zip(mxm.iter_mut().zip(denm.iter_mut()))
                        .zip(sm);
                    for (((ah, vh), (m, dn)), &s) in heads {
                        // s − m and m − s as u32: exact, both lie within ±2^30 or m is i32::MIN
                        if s > *m {
                            // new max: rescale what was summed by 2^(old − new), then add 1
                            let c = i64::from(exp2_neg_u32((s as u32).wrapping_sub(*m as u32)));
                            *dn = round_shift_nz(*dn * c, PROB_FRAC) + (1 << PROB_FRAC);
                            for (a, vv) in ah.iter_mut().zip(vh) {
                                *a = round_shift_nz(a.wrapping_mul(c), PROB_FRAC)
                                    + (i64::from(vv.get()) << PROB_FRAC);
                            }
                            *m = s;
                        } else {
                            // w ≤ 2^15: w · v fits i32, summed into the i64 (`smlal`)
                            let w = exp2_neg_u32((*m as u32).wrapping_sub(s as u32)) as i32;
                            *dn += i64::from(w);
                            for (a, vv) in ah.iter_mut().zip(vh) {
                                *a += i64::from(w) * i64::from(vv.get());
                            }
                        }
                    }
                }
            }
            let (ff1, ff2, bk, bv) = (
                self.lin(block_linear(layer, op::A_FF1)),
                self.lin(block_linear(layer, op::A_FF2)),
                self.lin(block_linear(layer, op::B_KEY)),
                self.lin(block_linear(layer, op::B_VALUE)),
            );
            let (Some(keys), Some(values)) =
                (state.keys.get_mut(layer), state.values.get_mut(layer))
            else {
                continue;
            };
            let rows = qi
                .iter()
                .zip(&acc)
                .zip(&den)
                .zip(keys.iter_mut().zip(values.iter_mut()));
            for (((q, accm), denm), (key, value)) in rows {
                let mut h = [A::default(); D];
                let heads = h
                    .chunks_exact_mut(dh)
                    .zip(q.chunks_exact(dh))
                    .zip(accm.chunks_exact(dh))
                    .zip(denm);
                for (((hh, qh), ah), &dn) in heads {
                    for ((hv, qv), &a) in hh.iter_mut().zip(qh).zip(ah) {
                        // round(a · 2^8 / den), half up, exact integer division (0 for
                        // den = 0)
                        let att = div_floor((a << (ATT_FRAC + 1)) + dn, 2 * dn);
                        *hv = A::sat(blk.attn_a.apply(i64::from(qv.get()), att));
                    }
                }
                let u: [A; F] = linear(ff1, &h, true);
                let summary: [A; D] = linear_res(ff2, &u, &h);
                *key = linear(bk, &summary, false);
                *value = linear(bv, &summary, false);
            }
        }
    }

    /// Everything about task `j` after [`Self::prepare`] (`None` for `j` out of range).
    pub fn trace<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
    ) -> Option<TaskTrace<A, D, G>> {
        let task = scn.tasks().get(j)?;
        let mut x = [[A::default(); D]; LAYERS + 1];
        let mut cur = self.embed(scn, task);
        if let Some(x0) = x.first_mut() {
            *x0 = cur;
        }
        for (layer, (slot, (keys, values))) in x
            .iter_mut()
            .skip(1)
            .zip(state.keys.iter().zip(&state.values))
            .enumerate()
        {
            cur = self.mab_task(layer, &cur, keys, values);
            *slot = cur;
        }
        let head_u: [A; G] = linear(self.lin(HEAD1), &cur, true);
        let logits = logit_layer(self.lin(HEAD2), &head_u);
        let masses = softmax_q16(&logits);
        Some(TaskTrace {
            x,
            head_u,
            logits,
            masses,
        })
    }

    /// The logits of task `j` in Q.12 log2 units (zeros for `j` out of range).
    ///
    /// Inlined on the Cortex-M4 (`formica_dsp`) into [`Self::softmax_weights`], which both
    /// rules call there: measured 1.101 M / 1.350 M instructions per T = 64 decision
    /// (quantile / marginal rule), against 1.117 M / 1.362 M with `logits` called and
    /// 1.089 M / 1.350 M with the weights inlined into both rules (1.5 KB more flash, 12 B
    /// under 64 KiB), before the DSP loops. On x86-64 the call measured faster (0.92 M
    /// against 1.02 M for the quantile rule, w8a16 with the cache).
    #[cfg_attr(formica_dsp, inline(always))]
    pub fn logits<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
    ) -> [i32; BINS] {
        let Some(task) = scn.tasks().get(j) else {
            return [0; BINS];
        };
        let last = LAYERS - 1;
        // the last block's input: cached by prepare's last pass, or recomputed
        let x = match state.cache.get(j).and_then(|c| c.get(last)) {
            Some(x) => *x,
            None => self.through(state, last, scn, task),
        };
        let (Some(keys), Some(values)) = (state.keys.get(last), state.values.get(last)) else {
            return [0; BINS];
        };
        let z = self.mab_task(last, &x, keys, values);
        let u: [A; G] = linear(self.lin(HEAD1), &z, true);
        #[cfg(formica_dsp)]
        if let (Some(t), Ok(u)) = (self.tables, <&[A; dsp::HEAD_INPUTS]>::try_from(&u[..])) {
            return dsp::head_logits(&t.head, &dsp::pack_quads(u));
        }
        logit_layer(self.lin(HEAD2), &u)
    }

    /// The rows of the DSP loops ([`dsp::Tables`]): the head's output rows (G = 16; left as
    /// they are otherwise) and the per-task 8-input linears (D = 8).
    #[cfg(formica_dsp)]
    fn lay_out(&self, t: &mut dsp::Tables) {
        if G == dsp::HEAD_INPUTS {
            t.lay_out_head(self.lin(HEAD2).linear.parts(G, BINS, false));
        }
        if D != dsp::ROW8_INPUTS {
            return;
        }
        // the head's first layer, then per block the set-level scores and values, the
        // task's query and its first feed-forward layer
        let mut ids = [(HEAD1, G); 1 + 4 * LAYERS];
        let mut k = 1;
        for l in 0..LAYERS {
            for (op, n) in [
                (op::A_SCORE, M * H),
                (op::A_VALUE, D),
                (op::B_QUERY, D),
                (op::B_FF1, F),
            ] {
                if let Some(e) = ids.get_mut(k) {
                    *e = (block_linear(l, op), n);
                }
                k += 1;
            }
        }
        let parts = ids.map(|(id, n)| {
            let parts = self.lin(id).linear.parts(dsp::ROW8_INPUTS, n, false);
            let weight = parts.weight.as_chunks::<{ dsp::ROW8_INPUTS }>().0;
            (id, weight.get(..n).unwrap_or_default(), parts)
        });
        t.lay_out(&parts);
    }

    /// The Q0.16 density masses of task `j` (zeros for `j` out of range).
    pub fn masses<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
    ) -> [u32; BINS] {
        if j >= scn.len() {
            return [0; BINS];
        }
        softmax_q16(&self.logits(state, scn, j))
    }

    /// The density of task `j` as f32, the one the rules read ([`Self::density_of`]).
    pub fn density<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
        out: &mut Density,
    ) {
        *out = self.density_of(state, scn, j);
    }

    /// [`Self::density`] by value (built by `map`, nothing cleared first): the softmax weights
    /// `w_k = 2^(l_k − max)` in Q0.15 (integers below 2^16, exact in f32) times `1 / Σ w` in
    /// f32, one rounding each; no integer reciprocal and no per-mass integer rounding as in
    /// [`Self::masses`] (0.04 M fewer instructions per T = 64 decision on the Cortex-M4).
    #[inline]
    pub fn density_of<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
    ) -> Density {
        if j >= scn.len() {
            return [0.0; BINS];
        }
        // the softmax weights (exact in f32; their largest is 2^15, so the sum is positive)
        // times one f32 reciprocal of their sum (exact as f32: below 2^22). Neither rule
        // reads this on the robot any more (both take the weights themselves).
        let w = self.softmax_weights(state, scn, j);
        let total = w.iter().fold(0u32, |t, &wk| t + u32::from(wk));
        let inv = 1.0 / total as f32;
        w.map(|wk| f32::from(wk) * inv)
    }

    /// The head's softmax weights `w_k = 2^(l_k − max)` of task `j` in Q0.15 (each in
    /// `0..=2^15`, the largest exactly 2^15): the density is `w_k / Σ w`. Zeros for `j` out
    /// of range. One shared copy on the Cortex-M4 ([`Self::logits`]), inlined elsewhere.
    #[cfg_attr(formica_dsp, inline(never))]
    #[cfg_attr(not(formica_dsp), inline(always))]
    pub fn softmax_weights<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
    ) -> BinWeights {
        if j >= scn.len() {
            return [0; BINS];
        }
        let logits = self.logits(state, scn, j);
        let mx = max_of(&logits);
        // logits lie within ±2^30: 0 ≤ mx − l ≤ 2^31, exact as u32; each weight ≤ 2^15
        logits.map(|l| exp2_neg_u32(mx.wrapping_sub(l) as u32) as u16)
    }

    /// The hard quantile at level `q` of task `j`'s density in normalised units, read off
    /// the softmax weights with exact integer sums ([`quantile_of_weights`]); `e_0` for `j`
    /// out of range. No f32 density is formed.
    #[inline(always)]
    pub fn quantile_of<const C: usize>(
        &self,
        state: &QState<A, D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
        q: f32,
    ) -> f32 {
        quantile_of_weights(&self.softmax_weights(state, scn, j), q)
    }
}

/// A per-core quantised model: validated weights plus this core's own [`QState`]. It is a
/// [`DensitySource`]; under the blob's rule ([`QuantModel::deployed`], a
/// [`rule::Deployed`]) it is the robot's `CompetitionModel`.
///
/// # Examples
/// Load a blob, run the model under the rule it carries, read one task's ĥ and density:
/// ```
/// use formica_core::blob::BlobError;
/// use formica_core::bids::robot_bid;
/// use formica_core::quant::RobotQuantModel;
/// use formica_core::{CompetitionModel, Robot, Scenario, Task, World};
///
/// // int8 weights and 8-bit activations (the repository's golden blob).
/// static BLOB: &[u8] =
///     include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/golden/robot-w8a8.fmw"));
/// let model = RobotQuantModel::<i8>::from_bytes(BLOB)?;
/// assert!(model.rule().is_valid());
/// // The same bytes are refused for a model with 16-bit activations.
/// assert!(matches!(
///     RobotQuantModel::<i16>::from_bytes(BLOB),
///     Err(BlobError::ActivationMismatch { .. })
/// ));
///
/// let tasks = [
///     Task { x: 50.0, y: 50.0, reward: 12.0 },
///     Task { x: 250.0, y: 150.0, reward: 6.0 },
/// ];
/// let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
/// let scn = Scenario::new(&tasks, world)?;
/// let me = Robot { x: 60.0, y: 40.0, capacity: 0.5 };
///
/// let mut robot = model.deployed();
/// robot.prepare(&scn)?; // the passes over the task set, once per round
/// let bid = robot_bid(&scn, &me, &tasks[0]);
/// let h = robot.competing_bid(&scn, 0, &me, bid); // ĥ of task 0, in bid units
/// assert!(h.is_finite() && h >= 0.0);
/// // Task 0's predicted density: Q0.16 masses over the 64-bin log grid, summing to 1.
/// let total: u32 = robot.source().masses(&scn, 0).iter().sum();
/// assert!(total.abs_diff(1 << 16) <= 64);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct QuantModel<
    'a,
    A,
    const D: usize,
    const M: usize,
    const H: usize,
    const F: usize,
    const G: usize,
    const C: usize = 0,
> {
    weights: QuantWeights<'a, A, D, M, H, F, G>,
    state: QState<A, D, M, C>,
    /// The blob carries the ID rule and no roster was given: `prepare` refuses
    /// ([`crate::Error::RosterRequired`]; cleared by [`Self::deployed_id`] and
    /// [`Self::deployed_anonymous`]). Only with the feature `id-blob` (the check costs the
    /// firmware's decision 319 instructions: `prepare` is no longer inlined).
    #[cfg(feature = "id-blob")]
    needs_roster: bool,
}

/// The quantised model robots run ([`crate::model::ROBOT_SHAPE`]: D = 8, M = 8, H = 2, F = 16,
/// G = 16), with an activation cache for the first `C` tasks (module header; 0: none).
pub type RobotQuantModel<'a, A, const C: usize = 0> = QuantModel<
    'a,
    A,
    { ROBOT_SHAPE.dim as usize },
    { ROBOT_SHAPE.inducing as usize },
    { ROBOT_SHAPE.heads as usize },
    { ROBOT_SHAPE.ff as usize },
    { ROBOT_SHAPE.head_hidden as usize },
    C,
>;
/// Weights of [`RobotQuantModel`].
pub type RobotQuantWeights<'a, A> = QuantWeights<
    'a,
    A,
    { ROBOT_SHAPE.dim as usize },
    { ROBOT_SHAPE.inducing as usize },
    { ROBOT_SHAPE.heads as usize },
    { ROBOT_SHAPE.ff as usize },
    { ROBOT_SHAPE.head_hidden as usize },
>;

impl<
        'a,
        A: Activation,
        const D: usize,
        const M: usize,
        const H: usize,
        const F: usize,
        const G: usize,
        const C: usize,
    > QuantModel<'a, A, D, M, H, F, G, C>
{
    /// A model with fresh (zeroed) state.
    pub fn new(weights: QuantWeights<'a, A, D, M, H, F, G>) -> Self {
        Self {
            #[cfg(feature = "id-blob")]
            needs_roster: weights.blob().id_correction().is_some(),
            weights,
            state: QState::new(),
        }
    }

    /// Parses and validates `bytes`, then [`Self::new`].
    ///
    /// # Errors
    /// Every [`BlobError`].
    #[inline(never)]
    pub fn from_bytes(bytes: &'a [u8]) -> core::result::Result<Self, BlobError> {
        Ok(Self::new(QuantWeights::from_bytes(bytes)?))
    }

    /// The weights.
    pub fn weights(&self) -> &QuantWeights<'a, A, D, M, H, F, G> {
        &self.weights
    }

    /// The state of the last prepare.
    pub fn state(&self) -> &QState<A, D, M, C> {
        &self.state
    }

    /// The blob's deployment rule.
    pub fn rule(&self) -> BlobRule {
        self.weights.rule()
    }

    /// This model under the blob's rule: the robot's competition model. A blob of the ID
    /// rule (`formica-id`) needs the robot's roster: here its model refuses to prepare
    /// ([`crate::Error::RosterRequired`]); use [`Self::deployed_id`] (or, without a roster,
    /// [`Self::deployed_anonymous`]).
    pub fn deployed(self) -> Deployed<Self> {
        let rule = self.rule();
        Deployed::new(self, rule)
    }

    /// This model under the blob's anonymous rule, ignoring an ID correction the blob may
    /// carry (the fallback of a `formica-id` robot without a usable roster).
    #[cfg_attr(not(feature = "id-blob"), allow(unused_mut))]
    pub fn deployed_anonymous(mut self) -> Deployed<Self> {
        #[cfg(feature = "id-blob")]
        {
            self.needs_roster = false;
        }
        self.deployed()
    }

    /// `formica-id` (docs/ids.md §3b): the model under the blob's anonymous rule, corrected
    /// by the deal's ownership with the blob's [`crate::id_rule::IdCorrection`], for the
    /// robot with roster entry `roster` over at most `T` tasks (the roster is checked
    /// against each scenario in [`crate::id_rule::IdOwned::begin`]).
    ///
    /// # Errors
    /// [`BlobError::NoIdSection`] for an anonymous blob.
    pub fn deployed_id<const T: usize>(
        self,
        roster: crate::roster::Roster,
    ) -> core::result::Result<crate::id_rule::IdOwned<Deployed<Self>, T>, BlobError> {
        let correction = self
            .weights
            .blob()
            .id_correction()
            .ok_or(BlobError::NoIdSection)?;
        Ok(crate::id_rule::IdOwned::new(
            self.deployed_anonymous(),
            correction,
            roster,
        ))
    }

    /// See [`QuantWeights::trace`].
    pub fn trace(&self, scn: &Scenario<'_>, j: usize) -> Option<TaskTrace<A, D, G>> {
        self.weights.trace(&self.state, scn, j)
    }

    /// See [`QuantWeights::masses`].
    pub fn masses(&self, scn: &Scenario<'_>, j: usize) -> [u32; BINS] {
        self.weights.masses(&self.state, scn, j)
    }
}

impl<
        A: Activation,
        const D: usize,
        const M: usize,
        const H: usize,
        const F: usize,
        const G: usize,
        const C: usize,
    > DensitySource for QuantModel<'_, A, D, M, H, F, G, C>
{
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        #[cfg(feature = "id-blob")]
        if self.needs_roster {
            return Err(crate::Error::RosterRequired);
        }
        self.weights.prepare(scn, &mut self.state);
        Ok(())
    }
    fn density(&self, scn: &Scenario<'_>, j: usize, out: &mut Density) {
        self.weights.density(&self.state, scn, j, out);
    }
    #[inline(always)]
    fn with_density<R>(&self, scn: &Scenario<'_>, j: usize, f: impl FnOnce(&Density) -> R) -> R {
        f(&self.weights.density_of(&self.state, scn, j))
    }
    /// [`QuantWeights::quantile_of`]: no f32 density is formed.
    #[inline(always)]
    fn quantile_of(&self, scn: &Scenario<'_>, j: usize, q: f32) -> f32 {
        self.weights.quantile_of(&self.state, scn, j, q)
    }
    /// [`competing_accepted_weights`] of the softmax weights: exact tail sums, no f32
    /// density formed.
    #[inline(always)]
    fn competing_accepted_of(&self, scn: &Scenario<'_>, j: usize, x: f32, robots: u32) -> f32 {
        let w = self.weights.softmax_weights(&self.state, scn, j);
        competing_accepted_weights(&w, x, robots)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixed::tests::splitmix;

    /// `dot2` and `row_dots` against the one-row `dot` for `O` rows of `I` inputs: random
    /// weights (all 256 byte values, −128 included) and activations, and the extremes that
    /// make the low lane largest (|Σ| = I · 128 · 127).
    fn pair_rows_equal_single_rows<const I: usize, const O: usize>(seed: u64) {
        let mut next = splitmix(seed);
        for round in 0..200 {
            let mut w = [[0u8; I]; O];
            let mut x = [0i8; I];
            for (o, row) in w.iter_mut().enumerate() {
                for b in row.iter_mut() {
                    *b = match round {
                        0 => 0x80, // −128 everywhere
                        1 => {
                            if o % 2 == 0 {
                                0x80
                            } else {
                                0x7f
                            }
                        }
                        _ => next() as u8,
                    };
                }
            }
            for v in x.iter_mut() {
                *v = match round {
                    0 | 1 => 127,
                    2 => -127,
                    _ => ((next() % 255) as i32 - 127) as i8,
                };
            }
            let want: [i32; O] = core::array::from_fn(|o| dot(&w[o], &x));
            let mut got = [i32::MIN; O];
            row_dots(&w, &x, |o, acc| got[o] = acc);
            assert_eq!(got, want, "I {I} O {O} round {round}");
            if O >= 2 && I < PAIR_INPUTS {
                assert_eq!(
                    dot2(&w[0], &w[1], &x),
                    (want[0], want[1]),
                    "I {I} round {round}"
                );
            }
        }
    }

    #[test]
    fn two_rows_per_multiply_are_exact() {
        pair_rows_equal_single_rows::<1, 2>(1);
        pair_rows_equal_single_rows::<3, 5>(2);
        pair_rows_equal_single_rows::<5, 8>(3);
        pair_rows_equal_single_rows::<8, 16>(4);
        pair_rows_equal_single_rows::<16, 64>(5);
        pair_rows_equal_single_rows::<17, 7>(6);
        pair_rows_equal_single_rows::<255, 3>(7);
        // beyond PAIR_INPUTS the single-row path is taken (from 258 inputs on, the lanes
        // would not separate: 258 · 128 · 127 > 2^22)
        pair_rows_equal_single_rows::<300, 2>(8);
    }

    #[test]
    fn rows_with_the_constant_shift_equal_the_generic_loop() {
        // the loop the Cortex-M4 compiles for linears whose shifts are all 32, run here
        // directly: the same requantised rows as the generic one
        let mut next = splitmix(31);
        for _ in 0..300 {
            let w: [[u8; 16]; 64] =
                core::array::from_fn(|_| core::array::from_fn(|_| next() as u8));
            let bias: [[u8; 4]; 64] =
                core::array::from_fn(|_| ((next() % 200_001) as i32 - 100_000).to_le_bytes());
            let mult: [[u8; 4]; 64] =
                core::array::from_fn(|_| ((next() >> 33) as u32).to_le_bytes());
            let shift = [32u8; 64];
            let rows = Rows::<16, 64> {
                weight: &w,
                bias: &bias,
                mult: &mult,
                shift: &shift,
                shift32: true,
            };
            let x: [i8; 16] = core::array::from_fn(|_| ((next() % 255) as i32 - 127) as i8);
            let (mut fast, mut any) = ([0i32; 64], [0i32; 64]);
            rows.each_shift(&x, |_| Some(32), &mut |o, acc, r: RowRequant| {
                fast[o] = r.apply(acc)
            });
            rows.each_shift(
                &x,
                |o| shift.get(o).copied(),
                &mut |o, acc, r: RowRequant| any[o] = r.apply(acc),
            );
            assert_eq!(fast, any);
        }
    }

    #[test]
    fn the_constant_shift_is_found_where_every_row_has_it() {
        let blob = include_bytes!("../../../tests/golden/robot-w8a8.fmw");
        let q = RobotQuantWeights::<i8>::from_bytes(blob).expect("golden blob");
        for id in 0..layout::LINEARS {
            let spec = layout::linear_spec(&ROBOT_SHAPE, id).expect("linear");
            let parts =
                q.lin(id)
                    .linear
                    .parts(spec.inputs, spec.outputs, spec.residual_bytes() > 0);
            assert_eq!(
                q.lin(id).shift32,
                parts.shift.iter().all(|&n| n == 32),
                "linear {id}"
            );
        }
        // the golden blob: the head's logit layer has it, the residual rows do not
        assert!(q.lin(HEAD2).shift32);
        assert!(!q.lin(block_linear(0, op::A_FF2)).shift32);
    }

    #[test]
    fn softmax_q16_by_hand() {
        // logits 0 and −1 bit (−4096 in Q.12), the rest far below: masses 2/3 and 1/3
        let mut l = [-(1 << 20); BINS];
        l[0] = 0;
        l[1] = -4096;
        let p = softmax_q16(&l);
        // 32768 / 49152 · 65536 = 43690.67 → r = floor(2^46 / 49152) = 1431655765,
        // 32768 · r / 2^30 = 43690.666… → 43691; 16384 · r / 2^30 = 21845.33 → 21845
        assert_eq!((p[0], p[1]), (43691, 21845));
        assert!(p[2..].iter().all(|&v| v == 0));
        // all equal: 1024 each (2^16 / 64)
        assert!(softmax_q16(&[7; BINS]).iter().all(|&v| v == 1024));
    }

    #[test]
    fn activations_saturate_symmetrically() {
        assert_eq!(i8::sat(1000), 127);
        assert_eq!(i8::sat(-1000), -127);
        assert_eq!(i16::sat(-40_000), -32767);
        assert_eq!(i16::read_le(&[0x34, 0x12]), 0x1234);
        assert_eq!(i16::read_le(&[0x34]), 0);
        assert_eq!(i8::read_le(&[0xFF]), -1);
    }
}
