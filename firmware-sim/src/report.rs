//! The per-robot report of the firmware (docs/firmware.md, "Report format"), produced on the
//! host by the same core code, so that `firmware-sim report` and the QEMU image can be
//! compared byte for byte.
//!
//! The sequence is the image's (`firmware/src/main.rs`): the input framing
//! (`formica_fw_report::Input::parse`), then the model (the core's blob check, then
//! `RobotQuantModel::<A>::from_bytes(blob)?.deployed()`, the blob's rule), then the scenario
//! (`Scenario::new`), `decide` with a `Scratch<T>`/`Choice<T>` of the profile's capacity (64
//! or 4096), the bid and ĥ checksums, and `Report::write_to`. A refused framing, blob or
//! scenario gives the same `error input:`, `error blob:` or `error core:` line as the image.

use formica_core::quant::{model_name, Activation, RobotQuantModel};
use formica_core::{decide, Choice, Scenario, Scratch, Task};
use formica_fw_report::{bid_checksum, h_checksum, Input, Outcome, Report};

/// Which image to reproduce: its activation type, capacity and report name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Activation bits of the model type the image was built with (8 or 16).
    pub act_bits: u8,
    /// Task capacity of the memory profile (64 or 4096).
    pub capacity: usize,
    /// `model <name>` line (default: `formica_core::quant::model_name(act_bits)`).
    pub name: Option<String>,
}

/// The report text of one input and whether the robot decided.
///
/// # Errors
/// A capacity or width no image has, as text.
pub fn report_text(image: &Image, blob: &[u8], input: &[u8]) -> Result<(String, bool), String> {
    let name = image
        .name
        .clone()
        .unwrap_or_else(|| model_name(image.act_bits).to_string());
    match (image.act_bits, image.capacity) {
        (8, 64) => Ok(run::<i8, 64>(&name, blob, input)),
        (8, 4096) => Ok(run::<i8, 4096>(&name, blob, input)),
        (16, 64) => Ok(run::<i16, 64>(&name, blob, input)),
        (16, 4096) => Ok(run::<i16, 4096>(&name, blob, input)),
        (b, c) => Err(format!(
            "no image has {b}-bit activations and capacity {c} (8 or 16; 64 or 4096)"
        )),
    }
}

fn run<A: Activation, const T: usize>(name: &str, blob: &[u8], input: &[u8]) -> (String, bool) {
    let mut scratch = Box::new(Scratch::<T>::new());
    let mut out = Choice::<T>::new();
    let tasks: Vec<Task>;
    let report = match Input::parse(input) {
        Err(e) => Report {
            model: name,
            robot: None,
            tasks: None,
            outcome: Outcome::Input(e),
        },
        Ok(known) => {
            let h = *known.header();
            tasks = known.tasks().collect();
            let outcome = match RobotQuantModel::<A>::from_bytes(blob) {
                Err(e) => Outcome::Blob(e),
                Ok(source) => {
                    let mut model = source.deployed();
                    match Scenario::new(&tasks, h.world) {
                        Err(e) => Outcome::Core(e),
                        Ok(scn) => {
                            match decide(&scn, &h.robot, &mut model, &mut scratch, &mut out) {
                                Err(e) => Outcome::Core(e),
                                Ok(()) => Outcome::Decided {
                                    chosen: out.as_slice(),
                                    b_fnv1a64: bid_checksum(&scn, &scratch),
                                    h_fnv1a64: h_checksum(&scn, &h.robot, &model, &scratch),
                                },
                            }
                        }
                    }
                }
            };
            Report {
                model: name,
                robot: Some(h.robot_index),
                tasks: Some(h.tasks),
                outcome,
            }
        }
    };
    let mut text = String::new();
    // writing to a String cannot fail
    let _ = report.write_to(&mut text);
    (text, report.is_ok())
}
