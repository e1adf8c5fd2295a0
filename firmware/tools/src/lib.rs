//! Host side of the firmware (docs/firmware.md): [`host_report`] runs one robot exactly as
//! the image does (same input parser, same core, same report function), so its text is the
//! image's expected report byte for byte; [`read_input`]/[`write_input`] handle input files.
#![deny(missing_docs)]

use std::path::Path;

use formica_core::blob::BlobError;
use formica_core::id_deal::IdDealModel;
use formica_core::quant::{model_name, RobotQuantModel};
use formica_core::roster::Roster;
use formica_core::{
    decide, Amf, Choice, CompetitionModel, DensityCompetition, Greedy, Scenario, Scratch, Task,
};
use formica_fw_report::input::{encode, encoded_len};
use formica_fw_report::{bid_checksum, h_checksum, Header, Input, Outcome, Report};

/// The models the image can be built with, by report name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelName {
    /// `amf-paper`: `DensityCompetition::amf_paper()`.
    AmfPaper,
    /// `amf-noshift`: the mean field with `formica_fw_report::NOSHIFT_RULE`.
    AmfNoShift,
    /// `greedy`: ĥ = 0.
    Greedy,
    /// `int8` (report name `formica-w8a8`): the core's quantised model
    /// `RobotQuantModel<i8>` from the weight blob, with the blob's rule (feature `int8`).
    Int8,
    /// `id-deal`: the `ids` build's fallback, `formica_core::id_deal::IdDealModel` for the
    /// robot whose ID is the input's robot index (greedy for an ID the core refuses).
    IdDeal,
}

impl ModelName {
    /// Parses a report name.
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "amf-paper" => Some(Self::AmfPaper),
            "amf-noshift" => Some(Self::AmfNoShift),
            "greedy" => Some(Self::Greedy),
            "int8" => Some(Self::Int8),
            "id-deal" => Some(Self::IdDeal),
            _ => None,
        }
    }

    /// The report name.
    pub fn name(self) -> &'static str {
        match self {
            Self::AmfPaper => "amf-paper",
            Self::AmfNoShift => "amf-noshift",
            Self::Greedy => "greedy",
            Self::Int8 => model_name(8),
            Self::IdDeal => "id-deal",
        }
    }
}

/// Errors of the host tools.
#[derive(Debug)]
pub enum ToolError {
    /// Reading or writing a file.
    Io(std::io::Error),
    /// A framing error where a valid input was needed.
    Input(formica_fw_report::InputError),
    /// A capacity other than the profiles' 64 and 4096.
    Capacity(usize),
    /// A bad command line.
    Usage(String),
}

impl std::fmt::Display for ToolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ToolError::Io(e) => write!(f, "{e}"),
            ToolError::Input(e) => write!(f, "input: {e}"),
            ToolError::Capacity(c) => write!(f, "capacity {c}: the profiles have 64 or 4096"),
            ToolError::Usage(u) => f.write_str(u),
        }
    }
}

impl std::error::Error for ToolError {}

impl From<std::io::Error> for ToolError {
    fn from(e: std::io::Error) -> Self {
        Self::Io(e)
    }
}

/// The report text the image built with `model` and task capacity `capacity` prints for
/// `bytes` (the input file), and whether it decided (the image's exit status 0).
///
/// # Errors
/// [`ToolError::Capacity`] for a capacity no profile has.
pub fn host_report(
    bytes: &[u8],
    model: ModelName,
    capacity: usize,
) -> Result<(String, bool), ToolError> {
    host_report_weights(bytes, model, capacity, &[])
}

/// As [`host_report`] for an image whose weights region holds the blob `weights` (read by
/// [`ModelName::Int8`] only, which validates it with the core's blob check).
///
/// # Errors
/// [`ToolError::Capacity`] for a capacity no profile has.
pub fn host_report_weights(
    bytes: &[u8],
    model: ModelName,
    capacity: usize,
    weights: &[u8],
) -> Result<(String, bool), ToolError> {
    let amf = |_: &Header| Ok(DensityCompetition::amf_paper());
    let greedy = |_: &Header| Ok(Greedy);
    let int8 = |_: &Header| Ok(RobotQuantModel::<i8>::from_bytes(weights)?.deployed());
    let roster = |h: &Header| Roster {
        id: h.robot_index,
        robots: h.world.robots,
    };
    let id_deal64 = |h: &Header| Ok(IdDealModel::<64>::new(roster(h)));
    let id_deal4096 = |h: &Header| Ok(IdDealModel::<4096>::new(roster(h)));
    match (model, capacity) {
        (ModelName::AmfPaper, 64) => Ok(run::<_, 64>(bytes, model, amf)),
        (ModelName::AmfPaper, 4096) => Ok(run::<_, 4096>(bytes, model, amf)),
        (ModelName::AmfNoShift, 64) => Ok(run::<_, 64>(bytes, model, noshift)),
        (ModelName::AmfNoShift, 4096) => Ok(run::<_, 4096>(bytes, model, noshift)),
        (ModelName::Greedy, 64) => Ok(run::<_, 64>(bytes, model, greedy)),
        (ModelName::Greedy, 4096) => Ok(run::<_, 4096>(bytes, model, greedy)),
        (ModelName::Int8, 64) => Ok(run::<_, 64>(bytes, model, int8)),
        (ModelName::Int8, 4096) => Ok(run::<_, 4096>(bytes, model, int8)),
        (ModelName::IdDeal, 64) => Ok(run::<_, 64>(bytes, model, id_deal64)),
        (ModelName::IdDeal, 4096) => Ok(run::<_, 4096>(bytes, model, id_deal4096)),
        (_, c) => Err(ToolError::Capacity(c)),
    }
}

fn noshift(_: &Header) -> Result<DensityCompetition<Amf>, BlobError> {
    Ok(DensityCompetition {
        source: Amf,
        rule: formica_fw_report::NOSHIFT_RULE,
    })
}

/// The image's sequence (src/main.rs `robot`): framing, model (`build`, the blob check),
/// validation, decision, ĥ checksum, report.
fn run<M: CompetitionModel, const T: usize>(
    bytes: &[u8],
    name: ModelName,
    build: impl FnOnce(&Header) -> Result<M, BlobError>,
) -> (String, bool) {
    let mut scratch = Box::new(Scratch::<T>::new());
    let mut out = Choice::<T>::new();
    let tasks: Vec<Task>;
    let report = match Input::parse(bytes) {
        Err(e) => Report {
            model: name.name(),
            robot: None,
            tasks: None,
            outcome: Outcome::Input(e),
        },
        Ok(input) => {
            let h = *input.header();
            tasks = input.tasks().collect();
            let outcome = match build(&h) {
                Err(e) => Outcome::Blob(e),
                Ok(mut model) => match Scenario::new(&tasks, h.world) {
                    Err(e) => Outcome::Core(e),
                    Ok(scn) => match decide(&scn, &h.robot, &mut model, &mut scratch, &mut out) {
                        Err(e) => Outcome::Core(e),
                        Ok(()) => Outcome::Decided {
                            chosen: out.as_slice(),
                            b_fnv1a64: bid_checksum(&scn, &scratch),
                            h_fnv1a64: h_checksum(&scn, &h.robot, &model, &scratch),
                        },
                    },
                },
            };
            Report {
                model: name.name(),
                robot: Some(h.robot_index),
                tasks: Some(h.tasks),
                outcome,
            }
        }
    };
    let mut text = String::new();
    // Writing to a String cannot fail.
    let _ = report.write_to(&mut text);
    (text, report.is_ok())
}

/// Reads and framing-checks an input file.
///
/// # Errors
/// I/O errors and [`ToolError::Input`].
pub fn read_input(path: &Path) -> Result<(Header, Vec<Task>), ToolError> {
    let bytes = std::fs::read(path)?;
    let input = Input::parse(&bytes).map_err(ToolError::Input)?;
    Ok((*input.header(), input.tasks().collect()))
}

/// Encodes `header` and `tasks` (the header's task count is set from `tasks`).
///
/// # Errors
/// [`ToolError::Input`] if `tasks` is too long for the format.
pub fn encode_input(header: &Header, tasks: &[Task]) -> Result<Vec<u8>, ToolError> {
    let len = encoded_len(tasks.len()).ok_or(ToolError::Capacity(tasks.len()))?;
    let mut buf = vec![0u8; len];
    encode(header, tasks, &mut buf).map_err(ToolError::Input)?;
    Ok(buf)
}

/// Encodes and writes an input file.
///
/// # Errors
/// As [`encode_input`], and I/O errors.
pub fn write_input(path: &Path, header: &Header, tasks: &[Task]) -> Result<(), ToolError> {
    std::fs::write(path, encode_input(header, tasks)?)?;
    Ok(())
}
