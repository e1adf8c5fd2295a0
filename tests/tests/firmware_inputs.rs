//! `formica-host firmware-inputs` writes the committed firmware inputs byte for byte
//! (firmware/inputs/README.md; scenario SPEC.md §1, format firmware/report/src/input.rs):
//! robots 0, 5 and 11 of `small` and robot 0 of `large`, evaluation seed 0, scenario 0. A robot
//! index ≥ N is a typed error, and so is an unwritable path, never a panic.

use formica_host::cli::firmware_inputs::{
    file_name, robot_inputs, run_firmware_inputs, FirmwareInputError, FirmwareInputsArgs,
};
use formica_host::scenario::Preset;
use std::path::PathBuf;

const SMALL_R0: &[u8] = include_bytes!("../../firmware/inputs/small-r0.bin");
const SMALL_R5: &[u8] = include_bytes!("../../firmware/inputs/small-r5.bin");
const SMALL_R11: &[u8] = include_bytes!("../../firmware/inputs/small-r11.bin");
const LARGE_R0: &[u8] = include_bytes!("../../firmware/inputs/large-r0.bin");

/// A fresh directory under the system's temp dir, unique to this test and process.
fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("formica-fwin-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Names the first differing byte, so a failure says where the encodings part.
fn assert_same(name: &str, got: &[u8], want: &[u8]) {
    assert_eq!(got.len(), want.len(), "{name}: length");
    if let Some(i) = got.iter().zip(want).position(|(a, b)| a != b) {
        panic!(
            "{name}: byte {i} is {:#04x}, committed {:#04x}",
            got[i], want[i]
        );
    }
}

#[test]
fn the_command_writes_the_committed_small_inputs() {
    let dir = scratch("small");
    run_firmware_inputs(FirmwareInputsArgs {
        preset: Preset::Small,
        seed: 0,
        index: 0,
        robot: vec![0, 5, 11],
        out: None,
        out_dir: Some(dir.clone()),
    })
    .expect("firmware-inputs --out-dir");
    for (k, want) in [(0, SMALL_R0), (5, SMALL_R5), (11, SMALL_R11)] {
        let name = file_name(Preset::Small, k);
        let got = std::fs::read(dir.join(&name)).expect("written file");
        assert_same(&name, &got, want);
    }
    // 48 + 12 · 64 bytes (T = 64)
    assert_eq!(SMALL_R0.len(), 48 + 12 * 64);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_large_input_is_the_committed_one() {
    let got = robot_inputs(Preset::Large, 0, 0, &[0]).expect("robot 0 of large");
    assert_eq!(got.len(), 1);
    assert_same("large-r0.bin", &got[0], LARGE_R0);
    // 48 + 12 · 4096 bytes (T = 4096)
    assert_eq!(LARGE_R0.len(), 48 + 12 * 4096);
}

#[test]
fn a_robot_out_of_range_is_a_typed_error() {
    // small has N = 16: robot 15 is the last, 16 is refused, even after valid ones
    assert!(robot_inputs(Preset::Small, 0, 0, &[15]).is_ok());
    match robot_inputs(Preset::Small, 0, 0, &[0, 16, 3]) {
        Err(FirmwareInputError::RobotOutOfRange { robot, robots }) => {
            assert_eq!((robot, robots), (16, 16));
        }
        other => panic!("expected RobotOutOfRange, got {other:?}"),
    }
    // the command refuses it too, and writes nothing
    let dir = scratch("range");
    let err = run_firmware_inputs(FirmwareInputsArgs {
        preset: Preset::Small,
        seed: 0,
        index: 0,
        robot: vec![0, 16],
        out: None,
        out_dir: Some(dir.clone()),
    })
    .expect_err("robot 16 of 16");
    assert!(
        matches!(
            err.downcast_ref::<FirmwareInputError>(),
            Some(FirmwareInputError::RobotOutOfRange { robot: 16, .. })
        ),
        "{err:#}"
    );
    assert!(!dir.join(file_name(Preset::Small, 0)).exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_unwritable_path_is_an_error() {
    let missing = scratch("missing").join("no-such-dir").join("small-r0.bin");
    let err = run_firmware_inputs(FirmwareInputsArgs {
        preset: Preset::Small,
        seed: 0,
        index: 0,
        robot: vec![0],
        out: Some(missing.clone()),
        out_dir: None,
    })
    .expect_err("a path in a missing directory");
    assert!(format!("{err:#}").contains("writing"), "{err:#}");
    assert!(!missing.exists());
}
