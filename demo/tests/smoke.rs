//! Smoke tests of the demo pipeline with tiny settings: the binary writes a complete report
//! folder (every table, figure, JSON and the blob), the same seed gives the same models, blob
//! and objectives, and bad settings are typed errors. Seconds each in release.

use formica_demo::{run, train_preset, DemoConfig, DemoError};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn tmp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("formica-demo-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn json(path: &Path) -> Value {
    serde_json::from_str(&read(path)).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn assert_svg(path: &Path) -> String {
    let s = read(path);
    assert!(
        s.starts_with("<svg"),
        "{}: root is not <svg>",
        path.display()
    );
    assert!(
        s.trim_end().ends_with("</svg>"),
        "{}: unclosed",
        path.display()
    );
    assert!(s.len() > 2000, "{}: trivial SVG", path.display());
    s
}

#[test]
fn quick_run_writes_a_complete_report() {
    let out = tmp("quick");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_formica-demo"))
        .args([
            "--quick",
            "--small-scenarios",
            "2",
            "--large-scenarios",
            "1",
        ])
        .args(["--sim-large", "0", "--milp-time-limit", "0.3", "--out"])
        .arg(&out)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(run.status.success(), "demo failed:\n{stderr}");
    assert!(
        stderr.contains("[demo] == train paper preset"),
        "progress on stderr"
    );
    let summary_path = out.join("summary.md");
    assert_eq!(
        String::from_utf8_lossy(&run.stdout).trim(),
        summary_path.display().to_string()
    );
    let summary = read(&summary_path);
    let has_best = train_preset("best").is_some();

    // tables of every method at both scales, the parity table, links
    for row in ["| formica-paper |", "| amf |", "| greedy |", "| auction |"] {
        assert_eq!(
            summary.matches(row).count(),
            4,
            "{row}: 2 tables × 2 scales"
        );
    }
    // the ID rules (docs/ids.md): id-deal at both scales, id-br at the small one, formica-id
    // with the best preset
    assert_eq!(summary.matches("| id-deal |").count(), 4, "id-deal");
    assert_eq!(summary.matches("| id-br |").count(), 2, "id-br");
    if has_best {
        assert_eq!(summary.matches("| formica-id |").count(), 4, "formica-id");
        assert!(out.join("formica-id.ckpt").exists());
    }
    assert_eq!(
        summary.matches("| milp |").count(),
        2,
        "MILP at the small scale only"
    );
    assert_eq!(summary.contains("| formica |"), has_best);
    assert!(summary.contains("## Quantised swarm vs float model"));
    assert!(summary.contains("| small | 16 × 64 | 3 |"), "parity row");
    assert!(summary.contains("firmware-sim at the Large preset (0 scenarios)"));
    assert!(summary.contains("formica-demo --quick --small-scenarios 2"));
    assert!(summary.contains("formica-host export --model"));

    // eval JSONs: every method with one objective per scenario
    let small = json(&out.join("eval-small.json"));
    let large = json(&out.join("eval-large.json"));
    for m in ["formica-paper", "amf", "greedy", "milp", "auction"] {
        assert_eq!(
            small[m]["objective"].as_array().map(Vec::len),
            Some(2),
            "{m}"
        );
    }
    assert!(
        large.get("milp").is_none(),
        "no MILP at the large preset by default"
    );
    assert_eq!(
        large["auction"]["objective"].as_array().map(Vec::len),
        Some(1)
    );
    assert_eq!(large["_meta"]["params"]["tasks"], 4096);

    // figures
    for f in [
        "ratios-small.svg",
        "ratios-large.svg",
        "train-paper-loss.svg",
        "alloc-small-0-formica.svg",
        "alloc-small-0-greedy.svg",
        "alloc-small-0-milp.svg",
    ] {
        let s = assert_svg(&out.join(f));
        assert!(summary.contains(&format!("({f})")), "summary links {f}");
        if f.starts_with("alloc-small-0-") {
            assert_eq!(s.matches("<circle").count(), 64, "{f}: one mark per task");
            assert_eq!(s.matches("<polygon").count(), 16, "{f}: one mark per robot");
        }
    }
    let ratios = read(&out.join("ratios-small.svg"));
    for panel in ["FORMICA / AMF: ", "FORMICA / greedy: ", "FORMICA / MILP: "] {
        assert!(ratios.contains(panel), "{panel}");
    }
    let all = assert_svg(&out.join("alloc-small-0.svg"));
    assert_eq!(all.matches("<circle").count(), 3 * 64);

    // blob, simulation, training logs
    let blob = std::fs::read(out.join("weights.fmw")).expect("blob");
    assert!(blob.len() > 1000);
    let sim = json(&out.join("sim-small.json"));
    let agreement = sim["decision_agreement"].as_f64().expect("agreement");
    assert!((0.0..=1.0).contains(&agreement));
    assert_eq!(sim["scenarios"], 3);
    let csv = read(&out.join("train-paper.csv"));
    assert_eq!(csv.lines().count(), 1 + 40, "header + 20 + 20 steps");
    assert_eq!(out.join("model-best.ckpt").exists(), has_best);
    let _ = std::fs::remove_dir_all(&out);
}

fn tiny(out: PathBuf) -> DemoConfig {
    DemoConfig {
        steps: Some((6, 6)),
        small_scenarios: 2,
        large_scenarios: 0,
        milp_time_limit: 0.2,
        calib_scenarios: 1,
        sim_small: 1,
        sim_large: 0,
        command_line: "test".into(),
        ..DemoConfig::quick(out)
    }
}

#[test]
fn same_seed_same_models_blob_and_objectives() {
    let (a, b) = (tmp("det-a"), tmp("det-b"));
    let ra = run(&tiny(a.clone()), &mut |_| {}).expect("first run");
    let rb = run(&tiny(b.clone()), &mut |_| {}).expect("second run");
    for f in ["model-paper.ckpt", "weights.fmw", "train-paper.csv"] {
        assert_eq!(
            std::fs::read(a.join(f)).expect("a"),
            std::fs::read(b.join(f)).expect("b"),
            "{f} differs between runs of the same seed"
        );
    }
    let (ja, jb) = (
        json(&a.join("eval-small.json")),
        json(&b.join("eval-small.json")),
    );
    // everything but the time-limited MILP is a pure function of the seed
    for m in ra.small.config.methods.iter().filter(|m| *m != "milp") {
        assert_eq!(ja[m]["objective"], jb[m]["objective"], "{m}");
    }
    assert_eq!(
        ra.sims[0].agreement.objective_quant_mean,
        rb.sims[0].agreement.objective_quant_mean
    );
    assert!(ra.omitted.iter().any(|w| w.contains("large evaluation")));
    let _ = std::fs::remove_dir_all(&a);
    let _ = std::fs::remove_dir_all(&b);
}

#[test]
fn bad_settings_are_typed_errors() {
    let out = tmp("bad");
    let mut c = tiny(out.clone());
    c.small_scenarios = 0;
    assert!(matches!(run(&c, &mut |_| {}), Err(DemoError::Config(_))));
    let mut c = tiny(out.clone());
    c.act_bits = 12;
    assert!(matches!(run(&c, &mut |_| {}), Err(DemoError::Config(_))));
    let mut c = tiny(out.clone());
    c.milp_time_limit = 0.0;
    assert!(matches!(run(&c, &mut |_| {}), Err(DemoError::Config(_))));
    // a report folder under a regular file cannot be created
    std::fs::write(std::env::temp_dir().join("formica-demo-file"), b"x").expect("file");
    let c = tiny(
        std::env::temp_dir()
            .join("formica-demo-file")
            .join("report"),
    );
    assert!(matches!(run(&c, &mut |_| {}), Err(DemoError::Io { .. })));
}

#[test]
fn a_failed_run_leaves_none_of_its_files() {
    let out = tmp("fails-last");
    std::fs::create_dir_all(out.join("summary.md")).unwrap(); // the last file cannot be written
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_formica-demo"))
        .args([
            "--quick",
            "--small-scenarios",
            "2",
            "--large-scenarios",
            "0",
        ])
        .args(["--sim-large", "0", "--milp-time-limit", "0.3", "--out"])
        .arg(&out)
        .output()
        .expect("runs");
    assert!(!run.status.success(), "the summary cannot be written");
    fn files(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                files(&p, out);
            } else {
                out.push(p);
            }
        }
    }
    let mut left = Vec::new();
    files(&out, &mut left);
    assert!(left.is_empty(), "files left by a failed run: {left:?}");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn the_report_includes_the_network_sweep() {
    let out = tmp("network");
    let o = run(
        &DemoConfig {
            network_scenarios: 2,
            ..tiny(out.clone())
        },
        &mut |_| {},
    )
    .expect("demo runs");
    let summary = read(&o.summary);
    assert!(summary.contains("## Allocation over a radio (network sweep)"));
    let n = o.network.as_ref().expect("radio stage ran");
    assert_eq!(n.report.scenarios.len(), 2);
    assert_eq!(
        n.report.net_methods,
        ["cbba", "formica-claims", "greedy-claims"]
    );
    // every point and budget is a row: 3 losses + 1 range, 3 budgets each
    assert_eq!(summary.matches("| loss ").count(), 9);
    assert_eq!(summary.matches("| range 1x |").count(), 3);
    for f in [
        "network/objective_vs_loss.svg",
        "network/objective_vs_range.svg",
        "network/objective_vs_packets.svg",
    ] {
        assert_svg(&out.join(f));
        assert!(summary.contains(&format!("({f})")), "summary links {f}");
    }
    let j = json(&out.join("network/network.json"));
    assert!(j["points"].as_array().is_some_and(|p| p.len() == 12));
    assert!(summary.contains("formica-host network --scale small --scenarios 2"));
    let off = run(
        &DemoConfig {
            network_scenarios: 0,
            ..tiny(tmp("network-off"))
        },
        &mut |_| {},
    )
    .expect("demo runs");
    assert!(off.network.is_none());
    assert!(read(&off.summary).contains("the radio stage (`--network-scenarios 0`)"));
    let _ = std::fs::remove_dir_all(&out);
    let _ = std::fs::remove_dir_all(off.summary.parent().unwrap());
}
