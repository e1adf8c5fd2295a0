//! The per-robot report of the firmware (docs/firmware.md, "Report format"), produced on the
//! host by the same core code, so that `firmware-sim report` and the QEMU image can be
//! compared byte for byte.
//!
//! The robot reads a firmware input file (`formica_fw_report::input`: the task list, N, the
//! workspace, its own position and capacity), validates the weight blob with the core's own
//! check, decides with the int8 model through the blob's rule, and prints the report of
//! `formica_fw_report::report` with model name `formica_core::quant::model_name`.

use crate::swarm::RobotCore;
use formica_core::blob::Blob;
use formica_core::quant::{model_name, Activation};
use formica_core::{Scenario, Task};
use formica_fw_report::{bid_checksum, h_checksum, Input, Outcome, Report};

/// The report text for one input file's bytes and a blob.
///
/// # Errors
/// The blob's `BlobError` (the firmware reports it itself; the format has no line for it
/// yet), as text.
pub fn report_text(blob: &[u8], input: &[u8]) -> Result<String, String> {
    let parsed = Blob::parse(blob).map_err(|e| e.to_string())?;
    match parsed.act_bits() {
        8 => report_with::<i8>(blob, input),
        _ => report_with::<i16>(blob, input),
    }
}

fn report_with<A: Activation>(blob: &[u8], input: &[u8]) -> Result<String, String> {
    let mut core = RobotCore::<A>::new(blob).map_err(|e| e.to_string())?;
    let name = model_name(A::BITS);
    let mut text = String::new();
    let report = |robot, tasks, outcome| Report {
        model: name,
        robot,
        tasks,
        outcome,
    };
    let write = |r: Report<'_>, text: &mut String| r.write_to(text).map_err(|e| e.to_string());
    let known = match Input::parse(input) {
        Ok(k) => k,
        Err(e) => {
            write(report(None, None, Outcome::Input(e)), &mut text)?;
            return Ok(text);
        }
    };
    let h = *known.header();
    let tasks: Vec<Task> = known.tasks().collect();
    let (robot, count) = (Some(h.robot_index), Some(h.tasks));
    let view = crate::swarm::RobotView {
        tasks: tasks.clone(),
        world: h.world,
        me: h.robot,
    };
    match core.decide(&view) {
        Err(e) => write(report(robot, count, Outcome::Core(e)), &mut text)?,
        Ok(d) => {
            let scn = Scenario::new(&tasks, h.world).map_err(|e| e.to_string())?;
            let b = bid_checksum(&scn, core.scratch());
            let hc = h_checksum(&scn, &h.robot, core.model(), core.scratch());
            let outcome = Outcome::Decided {
                chosen: &d.chosen,
                b_fnv1a64: b,
                h_fnv1a64: hc,
            };
            write(report(robot, count, outcome), &mut text)?;
        }
    }
    Ok(text)
}
