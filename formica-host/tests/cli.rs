//! Command-line robustness of `formica-host` (issue 19): a table of bad invocations of every
//! subcommand (each bad value of each option, missing, unreadable and garbage files,
//! unwritable outputs), each a non-zero exit with one `Error: …` line naming the option or
//! file and no panic; the edge cases that must work (one robot and one task with every
//! method, T = the host core's capacity, heterogeneous capacities); and no partial output
//! from a failing command; a closed standard output ends the program quietly. Scenario counts
//! are 1, so the whole file takes seconds.

#[path = "cli_common/mod.rs"]
mod cli_common;

use cli_common::{bad_outcome, check_table, files, fixtures, run, table, tmp};

const EXE: &str = env!("CARGO_BIN_EXE_formica-host");

#[test]
fn bad_scenario_parameters_are_refused_by_name() {
    let dir = tmp("scenario");
    let rows: &[(&str, &str)] = &[
        ("--width=-5", "--width"),
        ("--width nan", "--width"),
        ("--width inf", "--width"),
        ("--width 0", "--width"),
        ("--width 1e30", "--width"),
        ("--width x", "--width"),
        ("--height=-1", "--height"),
        ("--height nan", "--height"),
        ("--height 1e30", "--height"),
        ("--sigma-frac=-1", "--sigma-frac"),
        ("--sigma-frac nan", "--sigma-frac"),
        ("--sigma-frac inf", "--sigma-frac"),
        ("--clusters 0", "--clusters"),
        ("--clusters 100000", "--clusters"),
        ("--clusters=-1", "--clusters"),
        ("--reward-min 10 --reward-max 5", "--reward-min"),
        ("--reward-min 0", "--reward-min"),
        ("--reward-min=-3", "--reward-min"),
        ("--reward-max nan", "--reward-max"),
        ("--reward-max inf", "--reward-max"),
        ("--eps 0", "--eps"),
        ("--eps=-1", "--eps"),
        ("--eps nan", "--eps"),
        ("--capacity 0", "--capacity"),
        ("--capacity=-1", "--capacity"),
        ("--capacity nan", "--capacity"),
        ("--capacity inf", "--capacity"),
        ("--capacity-min 0.6", "--capacity-min"),
        ("--capacity-min 0.5 --capacity-max 0.2", "--capacity-min"),
        ("--capacity-min 0 --capacity-max 0.2", "--capacity-min"),
        ("--capacity-max nan", "--capacity-max"),
        ("--capacity-max inf", "--capacity-max"),
        ("--capacity 0.5 --capacity-min 0.2", "--capacity"),
        ("--robots 0", "--robots"),
        ("--robots 100000", "--robots"),
        ("--robots=-1", "--robots"),
        ("--tasks 0", "--tasks"),
        ("--tasks 9000", "--tasks"),
        ("--scale huge", "--scale"),
    ];
    check_table(
        EXE,
        &table(&dir, "eval --scenarios 1 --methods greedy --quiet", rows),
    );
}

#[test]
fn bad_eval_and_bench_options_are_refused_by_name() {
    let dir = tmp("eval");
    fixtures(&dir);
    let rows: &[(&str, &str)] = &[
        ("--scenarios 0", "--scenarios"),
        ("--scenarios=-1", "--scenarios"),
        ("--methods bogus", "bogus"),
        ("--methods ,", "--methods"),
        ("--methods greedy,greedy", "greedy"),
        ("--jobs 0", "--jobs"),
        ("--milp-time-limit 0", "--milp-time-limit"),
        ("--milp-time-limit nan", "--milp-time-limit"),
        ("--milp-gap=-1", "--milp-gap"),
        ("--methods formica", "--model"),
        (
            "--methods formica --model {DIR}/missing.ckpt",
            "{DIR}/missing.ckpt",
        ),
        (
            "--methods formica --model {DIR}/garbage.bin",
            "{DIR}/garbage.bin",
        ),
        (
            "--methods formica --model {DIR}/empty.bin",
            "{DIR}/empty.bin",
        ),
        ("--methods formica --model {DIR}", "{DIR}"),
        (
            "--methods formica-paper --model {DIR}/model.ckpt",
            "--paper-model",
        ),
        ("--json {DIR}/a-file/out.json", "{DIR}/a-file/out.json"),
        ("--no-such-flag", "--no-such-flag"),
    ];
    check_table(
        EXE,
        &table(&dir, "eval --scenarios 1 --methods greedy --quiet", rows),
    );
    let rows: &[(&str, &str)] = &[
        ("--scenarios 0", "--scenarios"),
        ("--repeats 0", "--repeats"),
        ("--methods bogus", "bogus"),
        ("--scales tiny", "--scales"),
        ("--milp-time-limit inf", "--milp-time-limit"),
        ("--json {DIR}/a-file/b.json", "{DIR}/a-file/b.json"),
    ];
    check_table(
        EXE,
        &table(
            &dir,
            "bench --scales small --methods greedy --scenarios 1 --repeats 1 --warmup 0",
            rows,
        ),
    );
}

#[test]
fn bad_radio_options_are_refused_by_name() {
    let dir = tmp("radio");
    let rows: &[(&str, &str)] = &[
        ("--net-loss 1", "--net-loss"),
        ("--net-loss 1.5", "--net-loss"),
        ("--net-loss=-0.1", "--net-loss"),
        ("--net-loss nan", "--net-loss"),
        ("--net-range=-5", "--net-range"),
        ("--net-range=-1x", "--net-range"),
        ("--net-range nanx", "--net-range"),
        ("--net-range far", "--net-range"),
        ("--net-packet-bytes 8", "--net-packet-bytes"),
        ("--net-packet-bytes 0", "--net-packet-bytes"),
        ("--net-rounds 0", "--net-rounds"),
        ("--net-rounds=-1", "--net-rounds"),
        ("--net-burst 0.5", "--net-burst"),
        ("--net-burst 1 --net-loss 0.9", "--net-burst"),
        ("--net-fail 1.5", "--net-fail"),
        ("--net-fail=-0.5", "--net-fail"),
    ];
    check_table(
        EXE,
        &table(&dir, "eval --scenarios 1 --methods cbba --quiet", rows),
    );
    let rows: &[(&str, &str)] = &[
        ("--net-packet-bytes 8", "--net-packet-bytes"),
        ("--net-range=-2", "--net-range"),
        ("--budgets 0", "--net-rounds"),
        ("--budgets none", "--budgets"),
        ("--losses 1", "--net-loss"),
        ("--losses=-0.2", "--net-loss"),
        ("--ranges=-1", "--net-range"),
    ];
    check_table(
        EXE,
        &table(
            &dir,
            "network --scale small --scenarios 1 --methods cbba,greedy --out-dir {DIR}/out",
            rows,
        ),
    );
    assert!(!dir.join("out").exists(), "a refused sweep wrote output");
}

#[test]
fn bad_export_train_and_golden_options_are_refused_by_name() {
    let dir = tmp("export");
    fixtures(&dir);
    let rows: &[(&str, &str)] = &[
        ("--calib-scenarios 0", "--calib-scenarios"),
        ("--calib-scenarios=-1", "--calib-scenarios"),
        ("--act-bits 12", "--act-bits"),
        ("--act-bits 0", "--act-bits"),
        // the fixture is a paper-preset model: no selection scenarios to check parity on
        ("--act-bits auto", "--act-bits auto"),
        (
            "--act-bits auto --rule-level 0.5 --rule-shift 0",
            "--act-bits auto",
        ),
        ("--headroom 0", "--headroom"),
        ("--headroom nan", "--headroom"),
        ("--headroom=-2", "--headroom"),
        ("--input-headroom inf", "--input-headroom"),
        ("--rule-level 2 --rule-shift 0", "--rule-level"),
        ("--rule-level 0.5 --rule-shift nan", "--rule-shift"),
        ("--rule-level 0.5", "--rule-shift"),
        ("--out {DIR}/a-file/w.fmw", "{DIR}/a-file/w.fmw"),
        ("--report {DIR}/a-file/r.json", "{DIR}/a-file/r.json"),
    ];
    check_table(
        EXE,
        &table(
            &dir,
            "export --model {DIR}/model.ckpt --out {DIR}/out.fmw --calib-scenarios 1",
            rows,
        ),
    );
    let rows: &[(&str, &str)] = &[
        ("--model {DIR}/missing.ckpt", "{DIR}/missing.ckpt"),
        ("--model {DIR}/garbage.bin", "{DIR}/garbage.bin"),
        ("--model {DIR}/empty.bin", "{DIR}/empty.bin"),
        ("", "--model"),
    ];
    check_table(EXE, &table(&dir, "export --out {DIR}/out.fmw", rows));
    let rows: &[(&str, &str)] = &[
        ("--lr1 0", "--lr1"),
        ("--lr1 nan", "--lr1"),
        ("--lr2=-1", "--lr2"),
        ("--beta inf", "--beta"),
        ("--gamma 0", "--gamma"),
        ("--q-h 2", "--q-h"),
        ("--q-h nan", "--q-h"),
        ("--shift inf", "--shift"),
        ("--eta=-1", "--eta"),
        ("--ce-anchor nan", "--ce-anchor"),
        ("--validation 0", "--validation"),
        ("--steps1 x", "--steps1"),
        ("--preset nope", "--preset"),
        ("--out {DIR}/a-file/m.ckpt", "{DIR}/a-file"),
    ];
    check_table(
        EXE,
        &table(
            &dir,
            "train --steps1 1 --steps2 1 --validation 1 --quiet --out {DIR}/t.ckpt",
            rows,
        ),
    );
    check_table(EXE, &table(&dir, "train --steps1 1", &[("", "--out")]));
    let rows: &[(&str, &str)] = &[
        ("--robot 999", "999"),
        ("--robot x", "--robot"),
        ("--preset nope", "--preset"),
        ("--out {DIR}/a-file/in.bin", "{DIR}/a-file/in.bin"),
        ("--robot 0,1", "--out"),
    ];
    check_table(
        EXE,
        &table(
            &dir,
            "firmware-inputs --preset small --robot 0 --out {DIR}/a-file/x",
            rows,
        ),
    );
    check_table(
        EXE,
        &table(
            &dir,
            "golden",
            &[
                ("--out {DIR}/a-file/g", "{DIR}/a-file/g"),
                (
                    "--out {DIR}/g --model {DIR}/garbage.bin",
                    "{DIR}/garbage.bin",
                ),
            ],
        ),
    );
    // nothing was left behind by any of the failing commands above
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
fn edge_cases_work() {
    let dir = tmp("edges");
    fixtures(&dir);
    let model = dir.join("model.ckpt").display().to_string();
    // every method this build has (the MILPs need their features)
    let built: Vec<&str> = formica_host::methods::METHODS
        .iter()
        .copied()
        .filter(|m| cfg!(feature = "milp") || *m != "milp")
        .filter(|m| cfg!(feature = "cbc") || !m.starts_with("milp-cbc"))
        // formica-id needs a `train --ids` model (formica_host::ids::learn tests)
        .filter(|m| *m != "formica-id")
        .collect();
    let methods = built.join(",");
    // one robot and one task, with every method
    for extra in [
        &["--robots", "1", "--tasks", "1", "--clusters", "1"][..],
        // N = 1 at the small preset's 64 tasks
        &["--robots", "1"][..],
    ] {
        let mut args = vec![
            "eval",
            "--scenarios",
            "1",
            "--quiet",
            "--methods",
            &methods,
            "--model",
            &model,
            "--paper-model",
            &model,
            "--milp-time-limit",
            "2",
        ];
        args.extend_from_slice(extra);
        let o = run(EXE, &args);
        assert_eq!(o.code, Some(0), "{args:?}: {}", o.stderr);
        for m in &built {
            assert!(o.stdout.contains(m), "{m} missing from\n{}", o.stdout);
        }
    }
    // T = the host cores' capacity
    let t = formica_host::policy::HOST_MAX_TASKS.to_string();
    let o = run(
        EXE,
        &[
            "eval",
            "--scenarios",
            "1",
            "--quiet",
            "--methods",
            "greedy,amf",
            "--robots",
            "2",
            "--tasks",
            &t,
        ],
    );
    assert_eq!(o.code, Some(0), "T = {t}: {}", o.stderr);
    // heterogeneous capacities, equal ends, and a range given by one end
    for cap in [
        &["--capacity-min", "0.2", "--capacity-max", "0.8"][..],
        &["--capacity-min", "0.5", "--capacity-max", "0.5"][..],
        &["--capacity-min", "0.3"][..],
        &["--capacity-max", "0.9"][..],
    ] {
        let mut args = vec![
            "eval",
            "--scenarios",
            "1",
            "--quiet",
            "--methods",
            "greedy,amf",
        ];
        args.extend_from_slice(cap);
        let o = run(EXE, &args);
        assert_eq!(o.code, Some(0), "{cap:?}: {}", o.stderr);
    }
}

#[test]
fn failing_commands_leave_no_partial_output() {
    let dir = tmp("partial");
    fixtures(&dir);
    let d = dir.display().to_string();
    let before = files(&dir);
    // each writes into an existing folder but fails (bad value or bad input) first
    for args in [
        format!("eval --scenarios 1 --methods greedy --quiet --width=-5 --json {d}/e.json"),
        format!("eval --scenarios 1 --methods formica --model {d}/garbage.bin --quiet --json {d}/e.json"),
        format!("export --model {d}/garbage.bin --out {d}/w.fmw --report {d}/r.json"),
        format!("export --model {d}/model.ckpt --out {d}/w.fmw --headroom nan --report {d}/r.json"),
        format!("export --model {d}/model.ckpt --out {d}/w.fmw --calib-scenarios 1 --report {d}/a-file/r.json"),
        format!("train --lr1 nan --out {d}/t.ckpt"),
        // trains, writes the CSV, then cannot write the SVG (a-file is a file): nothing stays
        format!("train --preset paper --steps1 3 --steps2 3 --validation 1 --quiet --out {d}/t.ckpt --csv {d}/t.csv --svg {d}/a-file/t.svg"),
        format!("bench --scenarios 0 --json {d}/b.json"),
    ] {
        let a: Vec<&str> = args.split_whitespace().collect();
        let o = run(EXE, &a);
        assert!(bad_outcome(&o, "").is_none(), "{args}: {o:?}");
        assert_eq!(files(&dir), before, "{args} left a file");
    }
    // and a successful export writes the blob and the report, nothing else
    let o = run(
        EXE,
        &[
            "export",
            "--model",
            &format!("{d}/model.ckpt"),
            "--out",
            &format!("{d}/w.fmw"),
            "--calib-scenarios",
            "1",
            "--report",
            &format!("{d}/r.json"),
        ],
    );
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    let mut expected = before.clone();
    expected.extend(["r.json".to_string(), "w.fmw".to_string()]);
    expected.sort();
    assert_eq!(files(&dir), expected);
}

#[test]
fn a_closed_stdout_ends_quietly() {
    use std::process::{Command, Stdio};
    let mut child = Command::new(EXE)
        .args([
            "eval",
            "--scale",
            "small",
            "--scenarios",
            "1",
            "--methods",
            "greedy",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // the reader goes away before the program prints anything
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(141), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn rosters_are_read_and_bad_ones_refused_with_their_reason() {
    let dir = tmp("roster");
    fixtures(&dir);
    let write = |name: &str, robots: u32, ids: &[u32]| {
        let ids: Vec<String> = ids.iter().map(u32::to_string).collect();
        std::fs::write(
            dir.join(name),
            format!("{{\"robots\": {robots}, \"ids\": [{}]}}", ids.join(", ")),
        )
        .unwrap();
    };
    let all: Vec<u32> = (0..16).collect();
    let mut reversed = all.clone();
    reversed.reverse();
    write("reversed.json", 16, &reversed);
    let mut dup = all.clone();
    dup[1] = 0;
    write("dup.json", 16, &dup);
    let mut big = all.clone();
    big[3] = 16;
    write("big.json", 16, &big);
    write("short.json", 16, &all[..15]);
    write("n.json", 17, &all);
    write("one.json", 1, &[0]);
    let rows: &[(&str, &str)] = &[
        ("--roster {DIR}/missing.json", "--roster {DIR}/missing.json"),
        ("--roster {DIR}/garbage.bin", "--roster {DIR}/garbage.bin"),
        ("--roster {DIR}/dup.json", "robots 0 and 1 both carry ID 0"),
        ("--roster {DIR}/big.json", "robot ID 16 is not below"),
        ("--roster {DIR}/short.json", "the roster lists 15 robots"),
        ("--roster {DIR}/n.json", "the roster says 17 robots"),
        (
            "--roster {DIR}/one.json --robots 1",
            "needs at least 2 robots",
        ),
    ];
    check_table(
        EXE,
        &table(&dir, "eval --scenarios 1 --methods id-deal --quiet", rows),
    );
    // a valid roster other than the numbering by index is used, and changes the deal
    let d = dir.display().to_string();
    let json = |name: &str| format!("{d}/{name}");
    let base = [
        "eval",
        "--scenarios",
        "2",
        "--methods",
        "id-deal",
        "--quiet",
    ];
    let mut with = base.to_vec();
    let (roster, out_a) = (json("reversed.json"), json("a.json"));
    with.extend(["--roster", &roster, "--json", &out_a]);
    let o = run(EXE, &with);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    let mut without = base.to_vec();
    let out_b = json("b.json");
    without.extend(["--json", &out_b]);
    assert_eq!(run(EXE, &without).code, Some(0));
    let objective = |path: &str| -> serde_json::Value {
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        v["id-deal"]["objective"].clone()
    };
    let (a, b) = (objective(&out_a), objective(&out_b));
    assert!(a.is_array() && b.is_array());
    assert_ne!(a, b, "another roster deals the tasks otherwise");
}

#[test]
fn export_of_an_id_model_writes_its_id_section() {
    use formica_core::blob::Blob;
    use formica_core::id_rule::IdCorrection;
    use formica_host::checkpoint::Checkpoint;
    use formica_host::ids::learn::IdModel;
    let dir = tmp("export-id");
    fixtures(&dir);
    let correction = IdCorrection::constant(1.0, 0.0, 0.1, 0.5, 0.0);
    let m = IdModel {
        base: Checkpoint::load(&dir.join("model.ckpt")).unwrap(),
        correction,
        validation: [0.0, 0.0],
    };
    let (id, out) = (dir.join("id.ckpt"), dir.join("id.fmw"));
    m.save(&id).unwrap();
    let export = |out: &std::path::Path| {
        run(
            EXE,
            &[
                "export",
                "--model",
                id.to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--calib-scenarios",
                "1",
            ],
        )
    };
    let o = export(&out);
    assert_eq!(o.code, Some(0), "{}", o.stderr);
    assert!(o.stdout.contains("ID section"), "{}", o.stdout);
    let bytes = std::fs::read(&out).unwrap();
    assert_eq!(
        Blob::parse(&bytes).unwrap().id_correction(),
        Some(correction)
    );
    // a damaged ID model: one error line naming the file, nothing written
    let mut bad = std::fs::read(&id).unwrap();
    bad.truncate(bad.len() / 2);
    std::fs::write(&id, &bad).unwrap();
    let out2 = dir.join("id2.fmw");
    let o = export(&out2);
    let name = id.to_str().unwrap();
    assert_eq!(bad_outcome(&o, name), None, "{o:?}");
    assert!(!out2.exists());
}
