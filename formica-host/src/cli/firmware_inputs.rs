//! `formica-host firmware-inputs`: writes the inputs a firmware build embeds (docs/firmware.md,
//! "Inputs and expected reports"), one robot's view of one scenario per file.
//!
//! ```text
//! formica-host firmware-inputs --preset small|large --seed S --index I --robot K --out PATH
//! formica-host firmware-inputs --preset small|large --seed S --index I --robot 0,5,11 --out-dir DIR
//! ```
//! The scenario is `scenario::generate(preset, Domain::Eval, S, I)` (SPEC.md §1); each file
//! holds its task list and world and robot k's position and capacity (SPEC.md §2), encoded by
//! `formica_fw_report::input::encode` (format version 1, firmware/report/src/input.rs). With
//! `--out-dir` every robot k goes to `DIR/<preset>-r<k>.bin` (the names of firmware/inputs/).
//! Every robot index is checked before anything is written. Run by `firmware/regen.sh
//! --inputs` (a deliberate command, never by CI).

use crate::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use anyhow::Context;
use formica_fw_report::input::{encode, encoded_len};
use formica_fw_report::{Header, InputError};
use std::path::PathBuf;

/// Arguments of `firmware-inputs`.
#[derive(Debug, Clone, clap::Args)]
pub struct FirmwareInputsArgs {
    /// Scenario preset (SPEC.md §1).
    #[arg(long, value_enum)]
    pub preset: Preset,
    /// Seed of the evaluation scenarios.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Index of the scenario under that seed.
    #[arg(long, default_value_t = 0)]
    pub index: u64,
    /// Robot index k (0 ≤ k < N), or several separated by commas (then use --out-dir).
    #[arg(long, value_delimiter = ',', required = true)]
    pub robot: Vec<usize>,
    /// The file to write (one robot only).
    #[arg(
        long,
        value_name = "PATH",
        required_unless_present = "out_dir",
        conflicts_with = "out_dir"
    )]
    pub out: Option<PathBuf>,
    /// Directory to write `<preset>-r<k>.bin` in, for every robot k (created if missing).
    #[arg(long, value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
}

/// Why an input could not be made.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum FirmwareInputError {
    /// The robot index is not one of the scenario's robots.
    #[error("robot {robot} is out of range: robot indices are below the swarm size N = {robots}")]
    RobotOutOfRange {
        /// The index asked for.
        robot: usize,
        /// Swarm size N.
        robots: usize,
    },
    /// More tasks than the input format's u32 count and usize length hold.
    #[error("{tasks} tasks do not fit the input format")]
    TooManyTasks {
        /// Task count T.
        tasks: usize,
    },
    /// The encoder refused (cannot happen with a buffer of `encoded_len` bytes).
    #[error("encoding the input: {0}")]
    Encode(#[source] InputError),
}

/// The file name of robot `k`'s input under `--out-dir`: `small-r5.bin`, `large-r0.bin`.
pub fn file_name(preset: Preset, robot: usize) -> String {
    let p = match preset {
        Preset::Small => "small",
        Preset::Large => "large",
    };
    format!("{p}-r{robot}.bin")
}

/// Robot `robot`'s input of an already generated scenario: the exact bytes a firmware build
/// embeds.
///
/// # Errors
/// [`FirmwareInputError::RobotOutOfRange`] if `robot ≥ N`; the others only for absurd sizes.
pub fn encode_robot(data: &ScenarioData, robot: usize) -> Result<Vec<u8>, FirmwareInputError> {
    let out_of_range = || FirmwareInputError::RobotOutOfRange {
        robot,
        robots: data.robots.len(),
    };
    let me = *data.robots.get(robot).ok_or_else(out_of_range)?;
    let robot_index = u32::try_from(robot).map_err(|_| out_of_range())?;
    let too_many = || FirmwareInputError::TooManyTasks {
        tasks: data.tasks.len(),
    };
    let header = Header {
        robot_index,
        world: data.world,
        robot: me,
        tasks: u32::try_from(data.tasks.len()).map_err(|_| too_many())?,
    };
    let mut buf = vec![0u8; encoded_len(data.tasks.len()).ok_or_else(too_many)?];
    let written = encode(&header, &data.tasks, &mut buf).map_err(FirmwareInputError::Encode)?;
    buf.truncate(written);
    Ok(buf)
}

/// The inputs of robots `robots` of evaluation scenario `(seed, index)` of `preset`, in that
/// order; the scenario is generated once.
///
/// # Errors
/// [`FirmwareInputError::RobotOutOfRange`] for the first robot index `≥ N`, before any
/// encoding.
pub fn robot_inputs(
    preset: Preset,
    seed: u64,
    index: u64,
    robots: &[usize],
) -> Result<Vec<Vec<u8>>, FirmwareInputError> {
    let data = generate(&ScenarioParams::preset(preset), Domain::Eval, seed, index);
    if let Some(&robot) = robots.iter().find(|&&k| k >= data.robots.len()) {
        return Err(FirmwareInputError::RobotOutOfRange {
            robot,
            robots: data.robots.len(),
        });
    }
    robots.iter().map(|&k| encode_robot(&data, k)).collect()
}

/// Runs `firmware-inputs`.
///
/// # Errors
/// A robot index out of range, `--out` with several robots, an unwritable path.
pub fn run_firmware_inputs(args: FirmwareInputsArgs) -> anyhow::Result<()> {
    let paths: Vec<PathBuf> = match (&args.out, &args.out_dir) {
        (Some(out), None) => {
            if args.robot.len() != 1 {
                anyhow::bail!(
                    "--out takes one robot, {} given ({:?}): use --out-dir for several",
                    args.robot.len(),
                    args.robot
                );
            }
            vec![out.clone()]
        }
        (None, Some(dir)) => {
            std::fs::create_dir_all(dir)
                .with_context(|| format!("creating directory {}", dir.display()))?;
            args.robot
                .iter()
                .map(|&k| dir.join(file_name(args.preset, k)))
                .collect()
        }
        _ => anyhow::bail!("give exactly one of --out and --out-dir"),
    };
    let inputs = robot_inputs(args.preset, args.seed, args.index, &args.robot)?;
    for ((path, bytes), k) in paths.iter().zip(&inputs).zip(&args.robot) {
        crate::atomic::write(path, bytes).with_context(|| format!("writing {}", path.display()))?;
        println!("{}: robot {k}, {} bytes", path.display(), bytes.len());
    }
    Ok(())
}
