//! Command-line robustness of `firmware-sim` (issue 19): bad fault options, scenario counts,
//! image settings and files, each a non-zero exit with one `Error: …` line naming the option
//! or file and no panic; the edge cases that must work (dropout 0 and 1, believed N = 1,
//! noise 0, one scenario); and no partial output from a failing command. Seconds in release.

#[path = "../../formica-host/tests/cli_common/mod.rs"]
mod cli_common;

use cli_common::{bad_outcome, check_table, files, fixtures, run, table, tmp};

const EXE: &str = env!("CARGO_BIN_EXE_firmware-sim");

#[test]
fn bad_invocations_are_refused_by_name() {
    let dir = tmp("sim");
    fixtures(&dir);
    let rows: &[(&str, &str)] = &[
        ("--dropout 1.5", "--dropout"),
        ("--dropout=-0.1", "--dropout"),
        ("--dropout nan", "--dropout"),
        ("--dropout 0,inf", "--dropout"),
        ("--position-noise=-1", "--position-noise"),
        ("--position-noise nan", "--position-noise"),
        ("--position-noise inf", "--position-noise"),
        ("--believed-robots 0", "--believed-robots"),
        ("--believed-robots=-4", "--believed-robots"),
        ("--scenarios 0", "--scenarios"),
        ("--scale huge", "--scale"),
        ("--weights {DIR}/missing.fmw", "{DIR}/missing.fmw"),
        ("--weights {DIR}/garbage.bin", "weights {DIR}/garbage.bin"),
        ("--weights {DIR}/empty.bin", "weights {DIR}/empty.bin"),
        ("--model {DIR}/missing.ckpt", "{DIR}/missing.ckpt"),
        ("--model {DIR}/garbage.bin", "{DIR}/garbage.bin"),
        ("--json {DIR}/a-file/r.json", "{DIR}/a-file/r.json"),
        ("--plots {DIR}/a-file", "{DIR}/a-file"),
        ("--no-such-flag", "--no-such-flag"),
    ];
    check_table(
        EXE,
        &table(
            &dir,
            "--weights {DIR}/weights.fmw --model {DIR}/model.ckpt --scenarios 1",
            rows,
        ),
    );
    check_table(EXE, &table(&dir, "--scenarios 1", &[("", "--weights")]));
    let rows: &[(&str, &str)] = &[
        ("--act-bits 12 {DIR}/garbage.bin", "--act-bits"),
        ("--capacity 100 {DIR}/garbage.bin", "--capacity"),
        ("{DIR}/missing.bin", "{DIR}/missing.bin"),
        ("{DIR}/garbage.bin", "{DIR}/garbage.bin"),
        ("{DIR}/empty.bin", "{DIR}/empty.bin"),
        ("", "INPUTS"),
    ];
    check_table(
        EXE,
        &table(&dir, "report --weights {DIR}/weights.fmw", rows),
    );
    check_table(
        EXE,
        &table(
            &dir,
            "report",
            &[(
                "--weights {DIR}/missing.fmw {DIR}/garbage.bin",
                "{DIR}/missing.fmw",
            )],
        ),
    );
    let rows: &[(&str, &str)] = &[
        ("--impl bogus", "--impl"),
        ("--weights {DIR}/garbage.bin", "weights {DIR}/garbage.bin"),
        ("--model {DIR}/garbage.bin --impl f32", "{DIR}/garbage.bin"),
    ];
    check_table(
        EXE,
        &table(
            &dir,
            "bench --weights {DIR}/weights.fmw --model {DIR}/model.ckpt",
            rows,
        ),
    );
    let rows: &[(&str, &str)] = &[
        ("--weights {DIR}/garbage.bin", "weights {DIR}/garbage.bin"),
        ("--weights {DIR}/missing.fmw", "{DIR}/missing.fmw"),
        ("", "--weights"),
    ];
    check_table(EXE, &table(&dir, "memory", rows));
    // no failing command left a file behind
    assert_eq!(
        files(&dir),
        [
            "a-file",
            "empty.bin",
            "garbage.bin",
            "model.ckpt",
            "weights.fmw"
        ]
    );
}

#[test]
fn edge_cases_work_and_failures_leave_nothing() {
    let dir = tmp("sim-edges");
    fixtures(&dir);
    let d = dir.display().to_string();
    let o = run(
        EXE,
        &[
            "--weights",
            &format!("{d}/weights.fmw"),
            "--model",
            &format!("{d}/model.ckpt"),
            "--scenarios",
            "1",
            "--dropout",
            "0,1",
            "--believed-robots",
            "1,16",
            "--position-noise",
            "0",
            "--json",
            &format!("{d}/r.json"),
            "--plots",
            &format!("{d}/plots"),
        ],
    );
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(dir.join("r.json").exists());
    assert_eq!(
        files(&dir.join("plots")),
        [
            "small-believed-robots.svg",
            "small-dropout.svg",
            "small-position-noise.svg"
        ]
    );
    // a failing run with outputs in the same folder adds nothing
    let before = files(&dir);
    for bad in ["--dropout 2", "--weights {DIR}/garbage.bin"] {
        let mut args: Vec<String> = cli_common::merge(
            &format!(
                "--weights {d}/weights.fmw --model {d}/model.ckpt --scenarios 1 --json {d}/x.json"
            ),
            &bad.replace("{DIR}", &d),
        );
        args.retain(|a| !a.is_empty());
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        let o = run(EXE, &a);
        assert!(bad_outcome(&o, "").is_none(), "{bad}: {o:?}");
        assert_eq!(files(&dir), before, "{bad} left a file");
    }
}
