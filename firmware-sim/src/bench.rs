//! One robot's decision in a marker function, for instruction counts under callgrind
//! (docs/quantization.md, "Benchmarks"):
//!
//! ```text
//! valgrind --tool=callgrind --toggle-collect='*decision_marker*' \
//!     firmware-sim bench --weights W --model M --scale small --impl int8
//! ```
//!
//! counts exactly the instructions of [`decision_marker_int8`] or [`decision_marker_f32`]:
//! a full `formica_core::decide` (set-level pass, T density evaluations, the blob's rule,
//! knapsack) of robot 0 of evaluation scenario 0, nothing of the setup. The model is built
//! (and the blob validated) before, as on a robot that decides repeatedly.

use formica_core::model::RobotModel;
use formica_core::quant::rule::Deployed;
use formica_core::quant::{Activation, RobotQuantModel};
use formica_core::{decide, Choice, Robot, Scenario, Scratch};
use std::hint::black_box;

/// One int8 decision (not inlined: callgrind's collection toggles on its name).
#[inline(never)]
pub fn decision_marker_int8<A: Activation, const T: usize, const C: usize>(
    scn: &Scenario<'_>,
    me: &Robot,
    model: &mut Deployed<RobotQuantModel<'_, A, C>>,
    scratch: &mut Scratch<T>,
    out: &mut Choice<T>,
) -> formica_core::Result<()> {
    decide(black_box(scn), black_box(me), model, scratch, out)
}

/// One f32 decision with the core's float model (with an activation cache of `C` tasks).
#[inline(never)]
pub fn decision_marker_f32<S: AsRef<[f32]>, const T: usize, const C: usize>(
    scn: &Scenario<'_>,
    me: &Robot,
    model: &mut Deployed<RobotModel<S, C>>,
    scratch: &mut Scratch<T>,
    out: &mut Choice<T>,
) -> formica_core::Result<()> {
    decide(black_box(scn), black_box(me), model, scratch, out)
}
