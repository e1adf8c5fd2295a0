//! Shared by the command-line robustness tests of `formica-host`, `firmware-sim` and
//! `formica-demo` (each crate's `tests/cli.rs` includes this file by path): run a built
//! binary, check a bad invocation's outcome (non-zero exit, no panic, exactly one line on
//! stderr starting with `Error:` and naming the option or file), temporary folders, and the
//! seeded test checkpoint as a file.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::Command;

/// What a run printed and how it ended.
#[derive(Debug)]
pub struct Outcome {
    /// Exit code (`None`: killed by a signal).
    pub code: Option<i32>,
    /// Standard output.
    pub stdout: String,
    /// Standard error.
    pub stderr: String,
}

/// Runs `exe` with `args` (no standard input).
pub fn run(exe: &str, args: &[&str]) -> Outcome {
    let out = Command::new(exe)
        .args(args)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap_or_else(|e| panic!("{exe}: {e}"));
    Outcome {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// Why a bad invocation's outcome is wrong, if it is (`None`: a non-zero exit that is not a
/// panic, and stderr exactly one line `Error: …` containing `names`).
pub fn bad_outcome(o: &Outcome, names: &str) -> Option<String> {
    let lines: Vec<&str> = o.stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    let why = if o.code == Some(0) {
        "exit 0".to_string()
    } else if o.code.is_none() || o.code == Some(101) || o.stderr.contains("panicked") {
        "panic or signal".to_string()
    } else if lines.len() != 1 {
        format!("{} lines on stderr", lines.len())
    } else if !lines[0].starts_with("Error: ") {
        "stderr does not start with `Error: `".to_string()
    } else if !lines[0].contains(names) {
        format!("message does not name `{names}`")
    } else if repeats_itself(&lines[0]["Error: ".len()..]) {
        "the message repeats itself".to_string()
    } else {
        return None;
    };
    Some(format!(
        "{why} (exit {:?})\n  stderr: {}",
        o.code,
        o.stderr.trim_end()
    ))
}

/// Whether `m` is `X: X` (a cause chain that shows one error twice).
fn repeats_itself(m: &str) -> bool {
    m.match_indices(": ")
        .any(|(i, _)| m[..i] == m[i + 2..] || m[i + 2..].starts_with(&format!("{}: ", &m[..i])))
}

/// Runs every `(args, names)` of `table` and fails with the list of those whose outcome is
/// wrong ([`bad_outcome`]).
pub fn check_table(exe: &str, table: &[(Vec<String>, String)]) {
    let failures: Vec<String> = table
        .iter()
        .filter_map(|(args, names)| {
            let a: Vec<&str> = args.iter().map(String::as_str).collect();
            bad_outcome(&run(exe, &a), names).map(|w| format!("{}: {w}", args.join(" ")))
        })
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {} bad invocations misbehave:\n{}",
        failures.len(),
        table.len(),
        failures.join("\n")
    );
}

/// `base` with `row` appended, minus every option of `base` that `row` gives again (with
/// its value), so a row can replace a base setting.
pub fn merge(base: &str, row: &str) -> Vec<String> {
    let flag = |t: &str| t.split('=').next().unwrap_or(t).to_string();
    let given: Vec<String> = row
        .split_whitespace()
        .filter(|t| t.starts_with("--"))
        .map(flag)
        .collect();
    let mut out = Vec::new();
    let mut skip_value = false;
    for t in base.split_whitespace() {
        if skip_value && !t.starts_with("--") {
            skip_value = false;
            continue;
        }
        skip_value = false;
        if t.starts_with("--") && given.contains(&flag(t)) {
            skip_value = !t.contains('=');
            continue;
        }
        out.push(t.to_string());
    }
    out.extend(row.split_whitespace().map(String::from));
    out
}

/// Turns `[("--a 1 --b", "--a")]`-style rows (arguments split at spaces, merged with `base`
/// by [`merge`]; `{DIR}` replaced by `dir`) into a table.
pub fn table(dir: &Path, base: &str, rows: &[(&str, &str)]) -> Vec<(Vec<String>, String)> {
    let d = dir.display().to_string();
    rows.iter()
        .map(|(args, names)| {
            let row = args.replace("{DIR}", &d);
            (
                merge(&base.replace("{DIR}", &d), &row),
                names.replace("{DIR}", &d),
            )
        })
        .collect()
}

/// A temporary folder, removed when dropped.
pub struct TmpDir(PathBuf);

impl std::ops::Deref for TmpDir {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.0
    }
}

impl Drop for TmpDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A fresh temporary folder for test `name`.
pub fn tmp(name: &str) -> TmpDir {
    let dir = std::env::temp_dir().join(format!("formica-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    TmpDir(dir)
}

/// The files in `dir` (names, sorted).
pub fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Fixture files in `dir`: `model.ckpt` (the seeded test model of `formica-host golden`, as a
/// checkpoint), `weights.fmw` (the committed golden blob of that model), `garbage.bin` (not a
/// checkpoint, blob or input), `empty.bin`, and `a-file` (a plain file, used as a directory
/// to make paths unwritable).
pub fn fixtures(dir: &Path) {
    use formica_core::model::ROBOT_SHAPE;
    use formica_host::checkpoint::Checkpoint;
    use formica_host::train::{TrainConfig, TrainPreset, TrainSummary};
    let ckpt = Checkpoint {
        shape: ROBOT_SHAPE,
        config: TrainConfig::preset(TrainPreset::Paper, 7),
        seed: 7,
        weights: formica_host::cli::golden::seeded_weights(ROBOT_SHAPE, 7, 1.5)
            .expect("seeded model"),
        summary: TrainSummary::default(),
    };
    ckpt.save(&dir.join("model.ckpt")).unwrap();
    std::fs::write(
        dir.join("weights.fmw"),
        include_bytes!("../../../tests/golden/robot-w8a16.fmw"),
    )
    .unwrap();
    std::fs::write(
        dir.join("garbage.bin"),
        b"this is not a checkpoint, blob or input\n",
    )
    .unwrap();
    std::fs::write(dir.join("empty.bin"), b"").unwrap();
    std::fs::write(dir.join("a-file"), b"x").unwrap();
}
