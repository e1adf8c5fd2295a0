//! # firmware-sim: a swarm of independent robot cores in one process
//!
//! Every robot is a [`swarm::RobotCore`]: its own copy of the int8 weight blob validated by the
//! core's own check, its own model state and scratch, nothing shared, deciding from only what a
//! real robot knows (the task list, N, the workspace, its own position). [`sim`] compares such
//! a swarm with the float model (ĥ error in LSB, decision agreement over (robot, task) pairs,
//! objective) and runs the fault curves (dropout, wrong swarm size, position noise; SVG by
//! [`plot`]); [`report`] prints the firmware's per-robot report for the QEMU comparison;
//! [`bench`](mod@bench) holds the marker functions for callgrind instruction counts; [`id`]
//! runs `formica-id` from a blob with an ID section (robot k has ID k) against its float rule.
//! docs/quantization.md has the method and the measured figures.

pub mod bench;
pub mod id;
pub mod plot;
pub mod report;
pub mod sim;
pub mod swarm;
