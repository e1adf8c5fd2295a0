//! The Cortex-M4/M7 DSP instructions of the int8 dot products ([`super::dot`],
//! [`super::dot2`] with 8-bit activations), on the targets that have them (`cfg(formica_dsp)`,
//! set by build.rs for `thumbv7em-*`: Cortex-M4 and M7, not thumbv6m); every other target
//! takes the portable loops of the parent module, with the same values.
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
//! register arithmetic, no memory access, no stack, the crate's only `unsafe`. The firmware
//! CI runs them on the emulated Cortex-M4 and compares every report byte for byte with
//! firmware-sim's portable run (firmware/ci.sh).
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
