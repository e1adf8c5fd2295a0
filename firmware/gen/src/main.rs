//! `fw-gen-inputs`: writes firmware inputs from formica-host's scenario
//! generator (SPEC.md §1), one file per robot (docs/firmware.md, "Inputs").
//!
//! ```text
//! fw-gen-inputs --preset small|large --seed S --index I --robot K --out PATH
//! ```
//! The scenario is `formica_host::scenario::generate(preset, Domain::Eval, S, I)`; the file
//! holds its task list and world and robot K's position and capacity.
use std::path::PathBuf;
use std::process::ExitCode;

use formica_fw_report::input::{encode, encoded_len};
use formica_fw_report::Header;
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};

/// Errors of this tool.
#[derive(Debug)]
enum ToolError {
    Usage(String),
    Input(formica_fw_report::InputError),
    Io(std::io::Error),
}

impl std::fmt::Display for ToolError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ToolError::Usage(u) => f.write_str(u),
            ToolError::Input(e) => write!(f, "input: {e}"),
            ToolError::Io(e) => write!(f, "{e}"),
        }
    }
}

fn write_input(
    path: &std::path::Path,
    header: &Header,
    tasks: &[formica_core::Task],
) -> Result<(), ToolError> {
    let len = encoded_len(tasks.len()).ok_or(ToolError::Usage("too many tasks".into()))?;
    let mut buf = vec![0u8; len];
    encode(header, tasks, &mut buf).map_err(ToolError::Input)?;
    std::fs::write(path, buf).map_err(ToolError::Io)
}

fn main_() -> Result<(), ToolError> {
    let usage = || {
        ToolError::Usage(
            "usage: fw-gen-inputs --preset small|large --seed S --index I --robot K --out PATH"
                .into(),
        )
    };
    let (mut preset, mut seed, mut index, mut robot, mut out) = (None, 0u64, 0u64, 0usize, None);
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut it = args.iter();
    while let Some(a) = it.next() {
        let v = it.next().ok_or_else(usage)?;
        let num = |v: &str| v.parse::<u64>().map_err(|_| usage());
        match a.as_str() {
            "--preset" => {
                preset = Some(match v.as_str() {
                    "small" => Preset::Small,
                    "large" => Preset::Large,
                    _ => return Err(usage()),
                })
            }
            "--seed" => seed = num(v)?,
            "--index" => index = num(v)?,
            "--robot" => robot = num(v)? as usize,
            "--out" => out = Some(PathBuf::from(v)),
            _ => return Err(usage()),
        }
    }
    let (preset, out) = (preset.ok_or_else(usage)?, out.ok_or_else(usage)?);
    let data = generate(&ScenarioParams::preset(preset), Domain::Eval, seed, index);
    let me = *data
        .robots
        .get(robot)
        .ok_or_else(|| ToolError::Usage(format!("robot {robot} of {}", data.robots.len())))?;
    let header = Header {
        robot_index: robot as u32,
        world: data.world,
        robot: me,
        tasks: data.tasks.len() as u32,
    };
    write_input(&out, &header, &data.tasks)
}

fn main() -> ExitCode {
    match main_() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fw-gen-inputs: {e}");
            ExitCode::FAILURE
        }
    }
}
