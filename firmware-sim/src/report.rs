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
//!
//! With [`Image::ids`] it reproduces the image's `ids` build: `formica-id` from an ID blob
//! (`deployed_id`, an anonymous blob is `error blob: … no ID section`) for the robot whose ID
//! is the input's robot index in a swarm of its N, through
//! `formica_core::id_rule::decide_or_anonymous`; the report's model is
//! `formica_core::quant::id_model_name(act_bits)`, or the blob's anonymous rule's name when
//! the core refused the roster entry and that rule decided.

use formica_core::id_rule::{decide_or_anonymous, Decided};
use formica_core::quant::{id_model_name, model_name, Activation, RobotQuantModel};
use formica_core::roster::Roster;
use formica_core::{decide, Choice, CompetitionModel, Scenario, Scratch, Task};
use formica_fw_report::{bid_checksum, h_checksum, Header, Input, Outcome, Report};

/// Which image to reproduce: its activation type, capacity and report name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Activation bits of the model type the image was built with (8 or 16).
    pub act_bits: u8,
    /// Task capacity of the memory profile (64 or 4096).
    pub capacity: usize,
    /// `model <name>` line (default: `formica_core::quant::model_name(act_bits)`, or
    /// `id_model_name` with [`Image::ids`]).
    pub name: Option<String>,
    /// The `ids` build: `formica-id` from an ID blob, the robot's ID its input's robot index.
    pub ids: bool,
}

/// The report text of one input and whether the robot decided.
///
/// # Errors
/// A capacity or width no image has, as text.
pub fn report_text(image: &Image, blob: &[u8], input: &[u8]) -> Result<(String, bool), String> {
    let anonymous = model_name(image.act_bits);
    let name = image.name.clone().unwrap_or_else(|| {
        if image.ids {
            id_model_name(image.act_bits)
        } else {
            anonymous
        }
        .to_string()
    });
    let names = Names {
        learned: &name,
        anonymous,
        ids: image.ids,
    };
    match (image.act_bits, image.capacity, image.ids) {
        (8, 64, _) => Ok(run::<i8, 64>(&names, blob, input)),
        (8, 4096, false) => Ok(run::<i8, 4096>(&names, blob, input)),
        (16, 64, _) => Ok(run::<i16, 64>(&names, blob, input)),
        (16, 4096, false) => Ok(run::<i16, 4096>(&names, blob, input)),
        (_, 4096, true) => Err("the ids build has the small profile only (capacity 64)".into()),
        (b, c, _) => Err(format!(
            "no image has {b}-bit activations and capacity {c} (8 or 16; 64 or 4096)"
        )),
    }
}

/// The report names of the image's rules.
struct Names<'a> {
    learned: &'a str,
    anonymous: &'a str,
    ids: bool,
}

/// The decision of one robot with the blob's model, as the image makes it: the outcome and
/// whether the blob's anonymous rule decided for a roster entry the core refused.
fn decide_with<'o, A: Activation, const T: usize>(
    names: &Names<'_>,
    blob: &[u8],
    h: &Header,
    tasks: &[Task],
    scratch: &mut Scratch<T>,
    out: &'o mut Choice<T>,
) -> (Outcome<'o>, bool) {
    let source = match RobotQuantModel::<A>::from_bytes(blob) {
        Err(e) => return (Outcome::Blob(e), false),
        Ok(s) => s,
    };
    /// The image's learned model: `formica-id` or the blob's rule.
    enum Rule<I, M> {
        Id(I),
        Anonymous(M),
    }
    let mut rule = if names.ids {
        let roster = Roster {
            id: h.robot_index,
            robots: h.world.robots,
        };
        match source.deployed_id::<T>(roster) {
            Ok(r) => Rule::Id(Box::new(r)),
            Err(e) => return (Outcome::Blob(e), false),
        }
    } else {
        Rule::Anonymous(source.deployed())
    };
    let scn = match Scenario::new(tasks, h.world) {
        Err(e) => return (Outcome::Core(e), false),
        Ok(scn) => scn,
    };
    match &mut rule {
        Rule::Id(rule) => match decide_or_anonymous(&scn, &h.robot, &mut **rule, scratch, out) {
            Err(e) => (Outcome::Core(e), false),
            Ok(d) => (
                decided(&scn, &h.robot, &**rule, scratch, out),
                matches!(d, Decided::Anonymous(_)),
            ),
        },
        Rule::Anonymous(model) => match decide(&scn, &h.robot, model, scratch, out) {
            Err(e) => (Outcome::Core(e), false),
            Ok(()) => (decided(&scn, &h.robot, &*model, scratch, out), false),
        },
    }
}

/// The outcome of a decision of `model`: the choice and the bid and ĥ checksums.
fn decided<'o, M: CompetitionModel, const T: usize>(
    scn: &Scenario<'_>,
    robot: &formica_core::Robot,
    model: &M,
    scratch: &Scratch<T>,
    out: &'o Choice<T>,
) -> Outcome<'o> {
    Outcome::Decided {
        chosen: out.as_slice(),
        b_fnv1a64: bid_checksum(scn, scratch),
        h_fnv1a64: h_checksum(scn, robot, model, scratch),
    }
}

fn run<A: Activation, const T: usize>(
    names: &Names<'_>,
    blob: &[u8],
    input: &[u8],
) -> (String, bool) {
    let mut scratch = Box::new(Scratch::<T>::new());
    let mut out = Choice::<T>::new();
    let tasks: Vec<Task>;
    let report = match Input::parse(input) {
        Err(e) => Report {
            model: names.learned,
            robot: None,
            tasks: None,
            outcome: Outcome::Input(e),
        },
        Ok(known) => {
            let h = *known.header();
            tasks = known.tasks().collect();
            let (outcome, by_anonymous) =
                decide_with::<A, T>(names, blob, &h, &tasks, &mut scratch, &mut out);
            Report {
                model: if by_anonymous {
                    names.anonymous
                } else {
                    names.learned
                },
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
