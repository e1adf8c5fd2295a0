//! `fw-input`: the firmware's input files on the host (docs/firmware.md, "Host tools").
//!
//! ```text
//! fw-input report [--model amf-paper|amf-noshift|greedy|int8|id-deal] [--weights BLOB] [--capacity 64|4096] INPUT   # expected report
//! fw-input show INPUT                                                     # header, T
//! fw-input set-reward INPUT OUTPUT J VALUE   # task J's reward := VALUE, CRC kept valid
//! fw-input set-robot INPUT OUTPUT K          # robot index := K (the ids build's ID), CRC kept valid
//! fw-input flip-byte INPUT OUTPUT OFFSET     # XOR 0x01 into one byte: breaks the CRC
//! ```
//! `report` exits 1 when the image would (typed error), like the image.
use std::path::Path;
use std::process::ExitCode;

use formica_fw_tools::{host_report_weights, read_input, write_input, ModelName, ToolError};

fn usage() -> ToolError {
    ToolError::Usage(
        "usage: fw-input report [--model amf-paper|amf-noshift|greedy|int8|id-deal] [--weights BLOB]\n                       [--capacity 64|4096] INPUT\n       \
         fw-input show INPUT\n       fw-input set-reward INPUT OUTPUT J VALUE\n       \
         fw-input set-robot INPUT OUTPUT K\n       fw-input flip-byte INPUT OUTPUT OFFSET"
            .into(),
    )
}

fn parse<T: std::str::FromStr>(s: &str) -> Result<T, ToolError> {
    s.parse()
        .map_err(|_| ToolError::Usage(format!("cannot parse {s:?}")))
}

fn main_() -> Result<bool, ToolError> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    match args.as_slice() {
        ["report", rest @ ..] => {
            let (mut model, mut capacity, mut input) = (ModelName::AmfPaper, 4096usize, None);
            let mut weights = Vec::new();
            let mut it = rest.iter();
            while let Some(&a) = it.next() {
                match a {
                    "--model" => {
                        let m = it.next().ok_or_else(usage)?;
                        model = ModelName::parse(m).ok_or_else(usage)?;
                    }
                    "--capacity" => capacity = parse(it.next().ok_or_else(usage)?)?,
                    "--weights" => weights = std::fs::read(it.next().ok_or_else(usage)?)?,
                    p if input.is_none() && !p.starts_with("--") => input = Some(p),
                    _ => return Err(usage()),
                }
            }
            let bytes = std::fs::read(input.ok_or_else(usage)?)?;
            let (text, ok) = host_report_weights(&bytes, model, capacity, &weights)?;
            print!("{text}");
            Ok(ok)
        }
        ["show", input] => {
            let (h, tasks) = read_input(Path::new(input))?;
            println!("robot {} of N = {}", h.robot_index, h.world.robots);
            println!(
                "workspace {} x {}, eps {}",
                h.world.width, h.world.height, h.world.eps
            );
            println!(
                "position ({}, {}), capacity {}",
                h.robot.x, h.robot.y, h.robot.capacity
            );
            println!("tasks {}", tasks.len());
            Ok(true)
        }
        ["set-reward", input, output, j, value] => {
            let (h, mut tasks) = read_input(Path::new(input))?;
            let j: usize = parse(j)?;
            let t = tasks
                .get_mut(j)
                .ok_or_else(|| ToolError::Usage(format!("no task {j}")))?;
            t.reward = parse(value)?;
            write_input(Path::new(output), &h, &tasks)?;
            Ok(true)
        }
        ["set-robot", input, output, k] => {
            let (mut h, tasks) = read_input(Path::new(input))?;
            h.robot_index = parse(k)?;
            write_input(Path::new(output), &h, &tasks)?;
            Ok(true)
        }
        ["flip-byte", input, output, offset] => {
            let mut bytes = std::fs::read(input)?;
            let at: usize = parse(offset)?;
            let b = bytes
                .get_mut(at)
                .ok_or_else(|| ToolError::Usage(format!("no byte {at}")))?;
            *b ^= 0x01;
            std::fs::write(output, bytes)?;
            Ok(true)
        }
        _ => Err(usage()),
    }
}

fn main() -> ExitCode {
    match main_() {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("fw-input: {e}");
            ExitCode::from(2)
        }
    }
}
