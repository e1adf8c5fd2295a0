//! The Cortex-M4/M7 DSP instructions of the int8 dot products ([`super::dot`],
//! [`super::dot2`] with 8-bit activations) and of the head's output rows ([`head_logits`]),
//! on the targets that have them (`cfg(formica_dsp)`, set by build.rs for `thumbv7em-*`:
//! Cortex-M4 and M7, not thumbv6m); every other target takes the portable loops of the
//! parent module, with the same values.
//!
//! - `SXTB16 r, x` sign-extends bytes 0 and 2 of `x` into the two 16-bit halves of `r`;
//!   `SXTB16 r, x, ROR #8` bytes 1 and 3.
//! - `SMLAD r, a, b, acc` is `acc + a_lo · b_lo + a_hi · b_hi` (signed 16 × 16 products) in
//!   32-bit arithmetic, wrapping (it sets the sticky Q flag on overflow, which nothing here
//!   reads; the blob check keeps every row's sum within i32 anyway).
//!
//! So four int8 weights and four int8 inputs, each one 32-bit load, make four multiply-adds
//! in six instructions (`SXTB16` × 4, `SMLAD` × 2), where the portable loop needs about 2.8
//! instructions a multiply-add. Stable Rust has no intrinsics for them (`core::arch::arm`'s
//! DSP functions are unstable), so they are three one-instruction `asm!` blocks: pure
//! register arithmetic, no memory access, no stack.
//!
//! The head's 64 output rows (a quarter of the model's multiply-adds) and the per-task
//! 8-input linears are two `asm!` loops instead ([`head_logits`], [`rows8`]): the compiler
//! reloads the unpacked inputs from the stack for every row (they do not fit its registers
//! next to the row pointers), so the loops keep four of them in registers at a time and read
//! each row's pre-extended weights, bias and requantisation from one record in RAM ([`Row`],
//! laid out once by `with_dsp_tables`): 21 instructions a head row instead of about 45, 11.5
//! an 8-input row. These and the three blocks above are, with x86-64's SSE2 dot product (`quant/sse2.rs`), the crate's only `unsafe`. The firmware CI runs them on the emulated Cortex-M4 and compares every
//! report byte for byte with firmware-sim's portable run (firmware/ci.sh).
#![allow(unsafe_code)]

use core::arch::asm;

use crate::blob::LinearParts;

/// Bytes 0 and 2 of `x`, sign-extended into the low and high halfword.
#[inline(always)]
pub(super) fn sxtb16(x: u32) -> u32 {
    let r: u32;
    // SAFETY: one register-to-register instruction: no memory, no stack, no flags.
    unsafe {
        asm!("sxtb16 {r}, {x}", r = lateout(reg) r, x = in(reg) x,
             options(pure, nomem, nostack, preserves_flags));
    }
    r
}

/// Bytes 1 and 3 of `x`, sign-extended into the low and high halfword.
#[inline(always)]
pub(super) fn sxtb16_ror8(x: u32) -> u32 {
    let r: u32;
    // SAFETY: as `sxtb16`.
    unsafe {
        asm!("sxtb16 {r}, {x}, ror #8", r = lateout(reg) r, x = in(reg) x,
             options(pure, nomem, nostack, preserves_flags));
    }
    r
}

/// `acc + a_lo · b_lo + a_hi · b_hi` (signed halfwords), wrapping.
#[inline(always)]
pub(super) fn smlad(a: u32, b: u32, acc: i32) -> i32 {
    let r: i32;
    // SAFETY: one register-to-register instruction: no memory, no stack; it may set the
    // sticky Q flag (not the condition flags), which no code reads.
    unsafe {
        asm!("smlad {r}, {a}, {b}, {acc}", r = lateout(reg) r, a = in(reg) a, b = in(reg) b,
             acc = in(reg) acc, options(pure, nomem, nostack));
    }
    r
}

/// Inputs `u` as halfword pairs in the order `SXTB16` unpacks four int8 values: per four
/// inputs `(u_4q, u_4q+2)`, then `(u_4q+1, u_4q+3)` (the rows of [`HeadRow`] and [`Row8`] are
/// laid out the same way). For i8 activations one load and two `SXTB16`s a quad. `W` is
/// `N / 2`.
#[inline(always)]
pub(super) fn pack_quads<A: super::Activation, const N: usize, const W: usize>(
    u: &[A; N],
) -> [u32; W] {
    let mut p = [0u32; W];
    for (pair, q) in p
        .as_chunks_mut::<2>()
        .0
        .iter_mut()
        .zip(u.as_chunks::<4>().0)
    {
        *pair = if A::BITS == 8 {
            let w = u32::from_le_bytes(q.map(|a| a.low_byte()));
            [sxtb16(w), sxtb16_ror8(w)]
        } else {
            let [a, b, c, d] = q.map(|v| u32::from(v.get() as u16));
            [a | (c << 16), b | (d << 16)]
        };
    }
    p
}

/// Sign-extends int8 weights to halfwords in the order of [`pack_quads`].
#[inline(always)]
fn extend_quads<const N: usize>(w: &[u8; N], out: &mut [i16; N]) {
    for (h, q) in out
        .as_chunks_mut::<4>()
        .0
        .iter_mut()
        .zip(w.as_chunks::<4>().0)
    {
        let s = |b: u8| i16::from(b as i8);
        *h = [s(q[0]), s(q[2]), s(q[1]), s(q[3])];
    }
}

/// Inputs of the head's output rows that [`head_logits`] is written for (the robot shape's
/// G = 16).
pub(super) const HEAD_INPUTS: usize = 16;

/// One row of `N` int8 weights laid out for the DSP loops ([`head_logits`], [`rows8`]):
/// the bias, the weights sign-extended to halfwords in the order of [`pack_quads`] (per four
/// weights 0, 2, 1, 3), the row's multiplier, and its left shift `(32 − n) & 31`
/// (`fixed::RowRequant::apply`); word-aligned, read in order by one pointer (`12 + 2N`
/// bytes: 44 for the head's rows, 28 for 8-input rows).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Row<const N: usize> {
    bias: i32,
    w: [i16; N],
    mult: u32,
    up: u32,
}

impl<const N: usize> Row<N> {
    /// All zeros.
    const ZERO: Self = Self {
        bias: 0,
        w: [0; N],
        mult: 0,
        up: 0,
    };

    /// The row laid out from the blob's weights, bias, multiplier and shift `n`.
    pub(super) fn new(w: &[u8; N], bias: [u8; 4], mult: [u8; 4], n: u8) -> Self {
        let mut row = Self {
            bias: i32::from_le_bytes(bias),
            mult: u32::from_le_bytes(mult),
            up: 32u32.wrapping_sub(u32::from(n)) & 31,
            ..Self::ZERO
        };
        extend_quads(w, &mut row.w);
        row
    }
}

/// An output row of the head (16 inputs).
pub(super) type HeadRow = Row<HEAD_INPUTS>;

/// Inputs of the rows [`rows8`] runs (the robot shape's D = 8).
pub(super) const ROW8_INPUTS: usize = 8;

/// A row of 8 inputs.
pub(super) type Row8 = Row<ROW8_INPUTS>;

/// Rows of the set-level score linear (the robot shape's M · H = 16).
pub(super) const SCORE_ROWS: usize = 16;

/// Rows of the per-task 8-input linears [`Tables`] holds (the robot shape's: the head's
/// first layer, and per block the set-level scores and values, the task's query and its
/// first feed-forward layer: 16 + 2 · (16 + 8 + 8 + 16)).
pub(super) const ROWS8: usize = 112;

/// The rows the DSP loops read, laid out once by `QuantWeights::with_dsp_tables` in memory
/// the caller gives: the head's output rows, and the 8-input rows of the per-task linears,
/// flat, with each linear's place (start, length) by its id; length 0: not laid out (the
/// linear takes the generic loop). 5 964 bytes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Tables {
    pub(super) head: [HeadRow; super::BINS],
    rows8: [Row8; ROWS8],
    at: [(u8, u8); super::layout::LINEARS],
}

impl Default for Tables {
    fn default() -> Self {
        Self::new()
    }
}

impl Tables {
    /// Empty tables (nothing laid out), all zeros.
    pub const fn new() -> Self {
        Self {
            head: [HeadRow::ZERO; super::BINS],
            rows8: [Row8::ZERO; ROWS8],
            at: [(0, 0); super::layout::LINEARS],
        }
    }

    /// The laid-out rows of linear `id` (empty if it is not laid out).
    #[inline(always)]
    pub(super) fn rows(&self, id: usize) -> &[Row8] {
        let (start, len) = self.at.get(id).copied().unwrap_or((0, 0));
        let start = usize::from(start);
        self.rows8
            .get(start..start + usize::from(len))
            .unwrap_or_default()
    }

    /// Lays out the head's output rows from their weights, biases, multipliers and shifts
    /// (left as they are if a section is short). Not inlined, not generic: one copy, built
    /// for size (it runs once, when the weights are made).
    #[inline(never)]
    pub(super) fn lay_out_head(&mut self, parts: LinearParts<'_>) {
        let (weight, bias, mult) = (
            parts.weight.as_chunks::<HEAD_INPUTS>().0,
            parts.bias.as_chunks::<4>().0,
            parts.mult.as_chunks::<4>().0,
        );
        let src = weight.iter().zip(bias).zip(mult).zip(parts.shift);
        for (row, (((w, &b), &m), &n)) in self.head.iter_mut().zip(src) {
            *row = HeadRow::new(w, b, m, n);
        }
    }

    /// Lays out the 8-input linears `ids` in order, each from its weight rows and its
    /// biases, multipliers and shifts; a linear that does not fit the rest of [`ROWS8`] (or
    /// has an odd number of rows) is left out. Not inlined, not generic: one copy.
    #[inline(never)]
    pub(super) fn lay_out(&mut self, ids: &[(usize, &[[u8; ROW8_INPUTS]], LinearParts<'_>)]) {
        self.at = [(0, 0); super::layout::LINEARS];
        let mut next = 0usize;
        for (id, weight, parts) in ids {
            let n = weight.len();
            let (bias, mult) = (parts.bias.as_chunks::<4>().0, parts.mult.as_chunks::<4>().0);
            let fits = n > 0
                && n.is_multiple_of(2)
                && bias.len() >= n
                && mult.len() >= n
                && parts.shift.len() >= n
                && next + n <= ROWS8;
            let (Some(slot), Some(dst), true) = (
                self.at.get_mut(*id),
                self.rows8.get_mut(next..next + n),
                fits,
            ) else {
                continue;
            };
            let src = weight.iter().zip(bias).zip(mult).zip(parts.shift);
            for (row, (((w, &b), &m), &sh)) in dst.iter_mut().zip(src) {
                *row = Row8::new(w, b, m, sh);
            }
            // next + n ≤ ROWS8 = 112 and n ≤ 112: both fit u8
            *slot = (next as u8, n as u8);
            next += n;
        }
    }
}

// two rows an iteration
const _: () = assert!(super::BINS > 0 && super::BINS.is_multiple_of(2));

/// Eight multiply-adds of one row into `acc`: four weight pairs (two `LDRD`s) against the
/// four input words in r2–r5 (the body shared by [`head_logits`] and [`rows8`]).
macro_rules! macs8 {
    () => {
        concat!(
            "ldrd  {w0}, {w1}, [{wp}], #8\n",
            "smlad {acc}, {w0}, r2, {acc}\n",
            "smlad {acc}, {w1}, r3, {acc}\n",
            "ldrd  {w0}, {w1}, [{wp}], #8\n",
            "smlad {acc}, {w0}, r4, {acc}\n",
            "smlad {acc}, {w1}, r5, {acc}\n",
        )
    };
}

/// One row of [`head_logits`]' loop (two an iteration): bias, 16 multiply-adds with the
/// inputs reloaded once per half row, requantisation, store.
macro_rules! head_row {
    () => {
        concat!(
            "ldr   {acc}, [{wp}], #4\n",
            "ldm   {xp}, {{r2, r3, r4, r5}}\n",
            macs8!(),
            "ldm   {xq}, {{r2, r3, r4, r5}}\n",
            macs8!(),
            "ldrd  {w0}, {w1}, [{wp}], #8\n",
            "lsl   {acc}, {acc}, {w1}\n",
            "smull r2, r3, {acc}, {w0}\n",
            "add   {acc}, r3, r2, lsr #31\n",
            "str   {acc}, [{op}], #4\n",
        )
    };
}

/// One row of [`rows8`]' loop (two an iteration): bias, 8 multiply-adds against the inputs
/// in r2–r5, requantisation, store.
macro_rules! row8 {
    () => {
        concat!(
            "ldr   {acc}, [{wp}], #4\n",
            macs8!(),
            "ldrd  {w0}, {w1}, [{wp}], #8\n",
            "lsl   {acc}, {acc}, {w1}\n",
            "smull {w1}, {xp}, {acc}, {w0}\n",
            "add   {acc}, {xp}, {w1}, lsr #31\n",
            "str   {acc}, [{op}], #4\n",
        )
    };
}

/// The head's `BINS` logits `round(((W_o u + b_o) << up_o) · M_o · 2^−32)` of the packed
/// inputs `x` ([`pack_quads`]), one row of `rows` after the other: per row one load of the
/// bias, four `LDRD`s of weight pairs and eight `SMLAD`s against the inputs held in four
/// registers (reloaded once per half row), then the shift, one `SMULL` and the rounding
/// carry, one store; two rows an iteration: 21 instructions a row, where the generic row
/// loop (`Rows::each` over the blob's int8 rows) took about 45. The same values as
/// `logit_layer` bit for bit: the sums wrap in 32 bits in both, the rounding is
/// `fixed::round_high`'s `hi + (lo >> 31)`.
#[inline(never)]
pub(super) fn head_logits(
    rows: &[HeadRow; super::BINS],
    x: &[u32; HEAD_INPUTS / 2],
) -> [i32; super::BINS] {
    let mut out = core::mem::MaybeUninit::<[i32; super::BINS]>::uninit();
    let range = rows.as_ptr_range();
    // SAFETY: the loop reads `rows` from its first to its last row, one `HeadRow` (44
    // bytes, word-aligned, `repr(C)` in the order read) per row, two rows an iteration, and
    // stops at its end (`BINS` is even and positive, so it runs exactly `BINS / 2` times);
    // it reads the 8 words of `x`; it writes one i32 per row to `out`, `BINS` in all, so
    // every element is written before `assume_init`. It clobbers only the registers it
    // declares (and the condition flags), and no stack.
    unsafe {
        asm!(
            "2:",
            head_row!(),
            head_row!(),
            "cmp   {wp}, {end}",
            "bne   2b",
            wp = inout(reg) range.start => _,
            op = inout(reg) out.as_mut_ptr().cast::<i32>() => _,
            end = in(reg) range.end,
            xp = in(reg) x.as_ptr(),
            xq = in(reg) x.as_ptr().wrapping_add(4),
            acc = out(reg) _,
            w0 = out(reg) _,
            w1 = out(reg) _,
            out("r2") _,
            out("r3") _,
            out("r4") _,
            out("r5") _,
            options(nostack),
        );
        out.assume_init()
    }
}

/// `round(((W_o x + b_o) << up_o) · M_o · 2^−32)` for every row o of `rows` (8 inputs,
/// [`pack_quads`]): the inputs stay in four registers for all rows; per row one load of the
/// bias, two `LDRD`s of weight pairs, four `SMLAD`s, the requantisation as in
/// [`head_logits`], one store; two rows an iteration: 11.5 instructions a row. The same
/// values as `Rows::each` with `RowRequant::apply`. `None` (and nothing computed) for an odd
/// or zero `O`.
#[inline(never)]
pub(super) fn rows8<const O: usize>(
    rows: &[Row8; O],
    x: &[u32; ROW8_INPUTS / 2],
) -> Option<[i32; O]> {
    if O == 0 || !O.is_multiple_of(2) {
        return None;
    }
    let mut out = core::mem::MaybeUninit::<[i32; O]>::uninit();
    let range = rows.as_ptr_range();
    // SAFETY: `O` is even and positive, so the loop (two rows an iteration, stopping at the
    // end of `rows`) runs `O / 2` times, reading each `Row8` (28 bytes, word-aligned,
    // `repr(C)` in the order read) once and writing one i32 per row to `out`: every element
    // is written before `assume_init`. It reads the 4 words of `x` once. It clobbers only
    // the registers it declares, and no stack.
    unsafe {
        asm!(
            "ldm   {xp}, {{r2, r3, r4, r5}}",
            "2:",
            row8!(),
            row8!(),
            "cmp   {wp}, {end}",
            "bne   2b",
            wp = inout(reg) range.start => _,
            op = inout(reg) out.as_mut_ptr().cast::<i32>() => _,
            end = in(reg) range.end,
            xp = inout(reg) x.as_ptr() => _,
            acc = out(reg) _,
            w0 = out(reg) _,
            w1 = out(reg) _,
            out("r2") _,
            out("r3") _,
            out("r4") _,
            out("r5") _,
            options(nostack),
        );
        Some(out.assume_init())
    }
}
