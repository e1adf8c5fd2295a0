//! The committed expected reports (`firmware/expected/<case>.report`) are what the host run
//! of the core prints for each case of `firmware/inputs/cases.txt`, with the exit status the
//! case names; and the inputs are the scenarios `inputs/README.md` says they are.
use std::path::PathBuf;

use formica_fw_tools::{host_report, host_report_weights, read_input, ModelName};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

struct Case {
    name: String,
    capacity: usize,
    model: ModelName,
    input: PathBuf,
    weights: Vec<u8>,
    status: i32,
}

fn cases() -> Vec<Case> {
    let text = std::fs::read_to_string(root().join("inputs/cases.txt")).unwrap();
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(f.len(), 8, "cases.txt line {l:?}");
            // the ids build's reports are firmware-sim's (firmware-sim/tests/report.rs)
            if f[2] == "int8-id" {
                return None;
            }
            Some(Case {
                name: f[0].into(),
                capacity: match f[1] {
                    "small" => 64,
                    "big" => 4096,
                    p => panic!("profile {p}"),
                },
                model: ModelName::parse(f[2]).unwrap(),
                input: root().join("inputs").join(format!("{}.bin", f[3])),
                weights: match f[4] {
                    "-" => Vec::new(),
                    w => {
                        let here = root().join("inputs").join(format!("{w}.fmw"));
                        let c = root().join("../firmware-c/inputs").join(format!("{w}.fmw"));
                        std::fs::read(if here.exists() { here } else { c }).unwrap()
                    }
                },
                status: f[5].parse().unwrap(),
            })
        })
        .collect()
}

#[test]
fn host_reports_equal_the_committed_ones() {
    let cases = cases();
    assert!(cases.len() >= 10);
    for c in cases {
        let bytes = std::fs::read(&c.input).unwrap();
        let (text, ok) = host_report_weights(&bytes, c.model, c.capacity, &c.weights).unwrap();
        let want =
            std::fs::read_to_string(root().join(format!("expected/{}.report", c.name))).unwrap();
        assert_eq!(text, want, "case {}", c.name);
        assert_eq!(ok, c.status == 0, "case {}: status", c.name);
    }
}

#[test]
fn inputs_are_the_documented_scenarios() {
    for (name, robots, tasks, width, robot) in [
        ("small-r0", 16, 64, 300.0, 0),
        ("small-r5", 16, 64, 300.0, 5),
        ("small-r11", 16, 64, 300.0, 11),
        ("large-r0", 256, 4096, 3000.0, 0),
        ("large-r128", 256, 4096, 3000.0, 128),
    ] {
        let (h, t) = read_input(&root().join(format!("inputs/{name}.bin"))).unwrap();
        assert_eq!(
            (h.world.robots, t.len(), h.world.width, h.robot_index),
            (robots, tasks, width, robot),
            "{name}"
        );
        assert_eq!(h.tasks as usize, t.len());
    }
    // The robots of one scenario share the task list and differ in position.
    let (a, ta) = read_input(&root().join("inputs/small-r0.bin")).unwrap();
    let (b, tb) = read_input(&root().join("inputs/small-r5.bin")).unwrap();
    assert_eq!(ta, tb);
    assert_ne!(a.robot, b.robot);
}

#[test]
fn bad_inputs_are_refused_with_the_typed_errors() {
    let report = |name: &str| {
        let bytes = std::fs::read(root().join(format!("inputs/{name}.bin"))).unwrap();
        host_report(&bytes, ModelName::AmfPaper, 64).unwrap()
    };
    let (text, ok) = report("bad-reward");
    assert!(!ok);
    assert!(
        text.ends_with("error core: task 7: task reward is not positive\n"),
        "{text}"
    );
    let (text, ok) = report("bad-crc");
    assert!(!ok);
    assert!(text.contains("\nerror input: CRC-32 mismatch"), "{text}");
    assert!(
        !text.contains("\nrobot "),
        "no header facts from a refused framing: {text}"
    );
    // AMF with the paper's rule gives ĥ = 0 for every task (FINDINGS.md: AMF = greedy): its
    // ĥ checksum is FNV-1a 64 of 4·T zero bytes, and greedy's is the same. Without the
    // tempering ĥ is not 0, so that checksum differs: the amf-noshift cases exercise the
    // density and the quantile.
    let small = std::fs::read(root().join("inputs/small-r0.bin")).unwrap();
    let h_line = |m| {
        let (text, ok) = host_report(&small, m, 64).unwrap();
        assert!(ok);
        text.lines()
            .find(|l| l.starts_with("h "))
            .unwrap()
            .to_string()
    };
    let mut zeros = formica_fw_report::checksum::Fnv1a64::new();
    zeros.write(&[0u8; 4 * 64]);
    let zero_line = format!("h fnv1a64 {:016x}", zeros.finish());
    assert_eq!(h_line(ModelName::AmfPaper), zero_line);
    assert_eq!(h_line(ModelName::Greedy), zero_line);
    assert_ne!(h_line(ModelName::AmfNoShift), zero_line);
    // Greedy decides on the same valid input too, and says which model it is.
    let bytes = std::fs::read(root().join("inputs/small-r0.bin")).unwrap();
    let (text, ok) = host_report(&bytes, ModelName::Greedy, 64).unwrap();
    assert!(ok);
    assert!(text.starts_with("formica-fw report 1\nmodel greedy\nrobot 0\ntasks 64\n"));
}
