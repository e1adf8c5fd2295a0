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
//! The head's 64 output rows (a quarter of the model's multiply-adds) are one `asm!` loop
//! instead ([`head_logits`]): the compiler reloads the 16 unpacked inputs from the stack for
//! every row (they do not fit its registers next to the row pointers), so the loop keeps
//! four of them in registers at a time and reads each row's pre-extended weights, bias and
//! requantisation from one record in RAM ([`HeadRow`], laid out by `prepare`): 21
//! instructions a row instead of about 45. These and the three blocks above are the crate's
//! only `unsafe`. The firmware CI runs them on the emulated Cortex-M4 and compares every
//! report byte for byte with firmware-sim's portable run (firmware/ci.sh).
#![allow(unsafe_code)]

use core::arch::asm;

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

/// The head's inputs `u` as halfword pairs in the order `SXTB16` unpacks four int8 values:
/// per four inputs `(u_4q, u_4q+2)`, then `(u_4q+1, u_4q+3)` (the rows of [`HeadRow`] are laid
/// out the same way). For i8 activations one load and two `SXTB16`s a quad.
#[inline(always)]
pub(super) fn pack_quads<A: super::Activation>(u: &[A; HEAD_INPUTS]) -> [u32; HEAD_INPUTS / 2] {
    let mut p = [0u32; HEAD_INPUTS / 2];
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

/// Inputs of the head's output rows that [`head_logits`] is written for (the robot shape's
/// G = 16).
pub(super) const HEAD_INPUTS: usize = 16;

/// One output row of the head laid out for [`head_logits`] (built by `prepare` from the
/// blob's section, `QState`): the bias, the 16 int8 weights sign-extended to halfwords in the
/// order of [`pack_quads`] (per four weights 0, 2, 1, 3), the row's multiplier, and
/// its left shift `(32 − n) & 31` (`fixed::RowRequant::apply`). 44 bytes, word-aligned, read
/// in order by one pointer.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub(super) struct HeadRow {
    pub(super) bias: i32,
    pub(super) w: [i16; HEAD_INPUTS],
    pub(super) mult: u32,
    pub(super) up: u32,
}

// two rows an iteration
const _: () = assert!(super::BINS > 0 && super::BINS.is_multiple_of(2));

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
    // bytes, word-aligned, `repr(C)` in the order read) per iteration, and stops at its end
    // (`BINS > 0`, so it runs exactly `BINS` times); it reads the 8 words of `x`; it writes
    // one i32 per iteration to `out`, `BINS` in all, so every element is written before
    // `assume_init`. It clobbers only the registers it declares, and no stack.
    unsafe {
        asm!(
            "2:",
            "ldr   {acc}, [{wp}], #4",
            "ldm   {xp}, {{r2, r3, r4, r5}}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r2, {acc}",
            "smlad {acc}, {w1}, r3, {acc}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r4, {acc}",
            "smlad {acc}, {w1}, r5, {acc}",
            "ldm   {xq}, {{r2, r3, r4, r5}}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r2, {acc}",
            "smlad {acc}, {w1}, r3, {acc}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r4, {acc}",
            "smlad {acc}, {w1}, r5, {acc}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "lsl   {acc}, {acc}, {w1}",
            "smull r2, r3, {acc}, {w0}",
            "add   {acc}, r3, r2, lsr #31",
            "str   {acc}, [{op}], #4",
            "ldr   {acc}, [{wp}], #4",
            "ldm   {xp}, {{r2, r3, r4, r5}}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r2, {acc}",
            "smlad {acc}, {w1}, r3, {acc}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r4, {acc}",
            "smlad {acc}, {w1}, r5, {acc}",
            "ldm   {xq}, {{r2, r3, r4, r5}}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r2, {acc}",
            "smlad {acc}, {w1}, r3, {acc}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "smlad {acc}, {w0}, r4, {acc}",
            "smlad {acc}, {w1}, r5, {acc}",
            "ldrd  {w0}, {w1}, [{wp}], #8",
            "lsl   {acc}, {acc}, {w1}",
            "smull r2, r3, {acc}, {w0}",
            "add   {acc}, r3, r2, lsr #31",
            "str   {acc}, [{op}], #4",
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
