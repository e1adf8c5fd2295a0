//! `firmware-sim report` reproduces the committed expected reports of the firmware's int8 and
//! `ids` cases (`firmware/inputs/cases.txt`, `firmware/expected/`), which the QEMU image
//! sends byte for byte (firmware/ci.sh): the `ids` build's `formica-id` among them, whose
//! core the firmware workspace's host tool does not build.
use std::path::PathBuf;

use firmware_sim::report::{report_text, Image};

fn firmware() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../firmware")
}

fn read(p: PathBuf) -> Vec<u8> {
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn int8_and_ids_cases_equal_the_committed_reports() {
    let cases = std::fs::read_to_string(firmware().join("inputs/cases.txt")).unwrap();
    let mut ids = 0;
    for line in cases
        .lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
    {
        let f: Vec<&str> = line.split_whitespace().collect();
        let (case, profile, model, input, weights, status) = (f[0], f[1], f[2], f[3], f[4], f[5]);
        if model != "int8" && model != "int8-id" {
            continue;
        }
        ids += usize::from(model == "int8-id");
        let blob = firmware().join(format!("inputs/{weights}.fmw"));
        let blob = if blob.exists() {
            read(blob)
        } else {
            read(firmware().join(format!("../firmware-c/inputs/{weights}.fmw")))
        };
        let image = Image {
            act_bits: 8,
            capacity: if profile == "small" { 64 } else { 4096 },
            name: None,
            ids: model == "int8-id",
        };
        let input = read(firmware().join(format!("inputs/{input}.bin")));
        let (text, ok) = report_text(&image, &blob, &input).unwrap();
        let want = String::from_utf8(read(firmware().join(format!("expected/{case}.report"))));
        assert_eq!(text, want.unwrap(), "{case}");
        assert_eq!(ok, status == "0", "{case}: status");
    }
    assert!(ids >= 4, "the ids cases");
}

#[test]
fn the_ids_build_names_its_rules_and_has_the_small_profile_only() {
    let blob = read(firmware().join("inputs/id-w8a8.fmw"));
    let input = read(firmware().join("inputs/small-r5.bin"));
    let ids = Image {
        act_bits: 8,
        capacity: 64,
        name: None,
        ids: true,
    };
    let (text, ok) = report_text(&ids, &blob, &input).unwrap();
    assert!(
        ok && text.contains("\nmodel formica-id-w8a8\nrobot 5\n"),
        "{text}"
    );
    // robot 16 of 16: the core refuses the roster entry, the blob's anonymous rule decides
    let bad = read(firmware().join("inputs/small-r0-id16.bin"));
    let (text, ok) = report_text(&ids, &blob, &bad).unwrap();
    assert!(
        ok && text.contains("\nmodel formica-w8a8\nrobot 16\n"),
        "{text}"
    );
    // the anonymous image cannot decide with an ID blob: the core's typed error
    let anon = Image {
        ids: false,
        ..ids.clone()
    };
    let (text, ok) = report_text(&anon, &blob, &input).unwrap();
    assert!(!ok && text.contains("error core: "), "{text}");
    assert!(report_text(
        &Image {
            capacity: 4096,
            ..ids
        },
        &blob,
        &input
    )
    .is_err());
}
