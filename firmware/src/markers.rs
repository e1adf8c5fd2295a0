//! Instruction-count markers (docs/firmware.md, "Measurements"). The QEMU plugin
//! `plugin/insn_count.c` counts the instructions executed from entering [`begin`] to
//! entering [`end`], once per interval; [`measure`] brackets one piece of work with them.
//!
//! The two markers have different bodies so that LTO or the linker cannot fold them onto one
//! address; `black_box` around the work keeps it between them. Interval 0 ([`calibrate`])
//! brackets nothing: its count is the marker overhead, subtracted from the others.

use core::hint::black_box;

/// Start of an interval.
#[inline(never)]
pub fn begin() {
    black_box(0xB391_0001u32);
}

/// End of an interval.
#[inline(never)]
pub fn end() {
    black_box(0xE4D0_0002u32);
    black_box(0xE4D0_0003u32);
}

/// Runs `f` between the markers and returns its result.
#[inline(always)]
pub fn measure<A, R>(arg: A, f: impl FnOnce(A) -> R) -> R {
    begin();
    let r = f(black_box(arg));
    let r = black_box(r);
    end();
    r
}

/// The empty interval: the cost of the markers themselves.
#[inline(always)]
pub fn calibrate() {
    measure((), |()| ());
}
