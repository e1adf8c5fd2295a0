//! Peak stack by painting (docs/firmware.md, "Measurements"): [`paint`] fills the free RAM
//! between the end of the statics (`_stack_end`, cortex-m-rt) and the current stack pointer
//! with [`PAINT`]; [`peak`] scans up from `_stack_end` for the first word that is no longer
//! the pattern. Everything between it and `_stack_start` (the top of RAM) has been used.
//!
//! The measure is exact up to one word unless a frame happens to store the pattern itself at
//! its deepest word (it would be under-counted by at most that frame's unused slots).
#![allow(unsafe_code)]

/// The paint pattern.
pub const PAINT: u32 = 0xC0DE_57AC;

extern "C" {
    static _stack_end: u32;
    static _stack_start: u32;
}

// Only the addresses of the linker symbols are taken (safe since Rust 1.82); they are never
// read as `u32`.
fn bottom() -> usize {
    core::ptr::addr_of!(_stack_end) as usize
}

fn top() -> usize {
    core::ptr::addr_of!(_stack_start) as usize
}

/// Bytes of RAM the stack may grow into (top of RAM down to the end of the statics).
pub fn region() -> usize {
    top() - bottom()
}

/// Paints `[_stack_end, sp)` with [`PAINT`]. Call once, first thing in `main`.
#[inline(always)]
pub fn paint() {
    #[cfg(target_arch = "arm")]
    // SAFETY: writes only words below the current stack pointer and above the statics: RAM
    // that no live object occupies (no interrupts are enabled, so nothing else runs). The loop
    // itself uses registers only.
    unsafe {
        core::arch::asm!(
            "2:",
            "cmp {p}, sp",
            "bhs 3f",
            "str {v}, [{p}], #4",
            "b 2b",
            "3:",
            p = inout(reg) bottom() => _,
            v = in(reg) PAINT,
            options(nostack)
        );
    }
}

/// Peak stack use since [`paint`], in bytes.
#[inline(never)]
pub fn peak() -> usize {
    let mut p = bottom();
    while p < top() {
        // SAFETY: `p` is word-aligned (cortex-m-rt aligns _stack_end to 4) and inside RAM;
        // a volatile read of plain memory has no side effect.
        let w = unsafe { core::ptr::read_volatile(p as *const u32) };
        if w != PAINT {
            break;
        }
        p += 4;
    }
    top() - p
}
