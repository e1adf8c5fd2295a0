//! The scenario this image was built with: one robot's view (task list, N, workspace, its
//! own position and capacity), from the file named by `FW_INPUT` at build time
//! (docs/firmware.md, "Input format"; `formica_fw_report::input`).
//!
//! build.rs checks the framing and writes the header and a `static TASKS: [Task; T]`, so the
//! task list sits in flash and costs no RAM; the values are validated on the robot by the
//! core ([`formica_core::Scenario::new`], [`formica_core::Robot::check`]).

use formica_core::Task;
pub use formica_fw_report::{Header, InputError};

/// A framing-checked input.
#[derive(Debug, Clone, Copy)]
pub struct Known {
    /// Robot index, world, robot, T.
    pub header: Header,
    /// The task list (in flash).
    pub tasks: &'static [Task],
}

include!(concat!(env!("OUT_DIR"), "/input.rs"));
