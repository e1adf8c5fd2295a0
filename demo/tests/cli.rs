//! Command-line robustness of `formica-demo` (issue 19): every bad flag value is refused
//! before anything runs, with a non-zero exit, one `Error: …` line naming the flag or folder,
//! no panic, and no report folder content left behind. Well under a second each.

#[path = "../../formica-host/tests/cli_common/mod.rs"]
mod cli_common;

use cli_common::{check_table, files, table, tmp};

const EXE: &str = env!("CARGO_BIN_EXE_formica-demo");

#[test]
fn bad_flags_are_refused_by_name() {
    let dir = tmp("demo");
    std::fs::write(dir.join("a-file"), b"x").unwrap();
    let rows: &[(&str, &str)] = &[
        ("--small-scenarios 0", "--small-scenarios"),
        ("--small-scenarios=-1", "--small-scenarios"),
        ("--milp-time-limit 0", "--milp-time-limit"),
        ("--milp-time-limit nan", "--milp-time-limit"),
        ("--milp-time-limit inf", "--milp-time-limit"),
        ("--calib-scenarios 0", "--calib-scenarios"),
        ("--act-bits 12", "--act-bits"),
        ("--export-rule 2,0", "--export-rule"),
        ("--export-rule 0.5,nan", "--export-rule"),
        ("--export-rule 0.5", "--export-rule"),
        ("--jobs 0", "--jobs"),
        ("--extra-methods bogus", "--extra-methods"),
        ("--steps1 5", "--steps2"),
        ("--seed x", "--seed"),
        ("--large-mfe --no-large-mfe", "--large-mfe"),
        ("--out {DIR}/a-file/report", "{DIR}/a-file/report"),
        ("--no-such-flag", "--no-such-flag"),
    ];
    check_table(EXE, &table(&dir, "--quick --out {DIR}/report", rows));
    assert_eq!(files(&dir), ["a-file"], "a refused run left files");
}
