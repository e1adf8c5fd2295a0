//! End-to-end `eval` through the library (issue 2): a few small scenarios with every
//! baseline, checking the JSON's shape and the sanity relations between methods.
//!
//! The binary is not run: `CARGO_BIN_EXE_formica-host` exists only for tests of the
//! `formica-host` package itself, not for this workspace-level crate; the CLI is a thin
//! layer over `formica_host::eval::run`, which is what runs here.

use formica_host::eval::{run, EvalConfig};
use formica_host::methods::{policy_by_name, MilpOptions};
use formica_host::metrics::{evaluate, within_capacity};
use formica_host::scenario::{generate, Domain, Preset};
use serde_json::Value;

const METHODS: [&str; 4] = ["amf", "greedy", "milp", "auction"];

fn config(scenarios: usize) -> EvalConfig {
    let mut c = EvalConfig::new(Preset::Small, scenarios, 7, &METHODS);
    // 1 s and the auction warm start: HiGHS can only improve on the auction.
    c.options.milp = MilpOptions {
        time_limit: 1.0,
        ..MilpOptions::default()
    };
    c
}

fn per_scenario(j: &Value, method: &str, key: &str) -> Vec<f64> {
    j[method][key]
        .as_array()
        .unwrap_or_else(|| panic!("{method}.{key} is an array"))
        .iter()
        .map(|v| v.as_f64().unwrap_or_else(|| panic!("{method}.{key}: {v}")))
        .collect()
}

#[test]
fn eval_json_shape_and_sanity() {
    let n = 3;
    let report = run(&config(n)).expect("eval runs");
    let j = report.to_json();
    let top = j.as_object().expect("top level is an object");
    for m in METHODS {
        let o = top[m].as_object().unwrap_or_else(|| panic!("{m} present"));
        for key in [
            "objective_mean",
            "objective_std",
            "coverage_mean",
            "coverage_std",
            "ratio_to_amf_mean",
            "ratio_to_amf_std",
            "ratio_to_milp_mean",
            "ratio_to_milp_std",
            "win_rate_vs_amf",
            "win_rate_vs_greedy",
            "conflicts_mean",
            "wasted_capacity_mean",
            "seconds_mean",
        ] {
            assert!(o.contains_key(key), "{m}.{key} missing");
        }
        for other in METHODS.iter().filter(|o| **o != m) {
            for prefix in ["win_rate_vs_", "p_value_vs_"] {
                assert!(
                    o.contains_key(&format!("{prefix}{other}")),
                    "{m}: {prefix}{other}"
                );
            }
        }
        assert_eq!(per_scenario(&j, m, "objective").len(), n);
        assert_eq!(per_scenario(&j, m, "coverage").len(), n);
    }
    assert_eq!(per_scenario(&j, "milp", "bound").len(), n);
    assert_eq!(per_scenario(&j, "milp", "gap").len(), n);
    let meta = top["_meta"].as_object().expect("_meta");
    assert_eq!(meta["scenarios"], Value::from(n));
    assert_eq!(meta["seed"], Value::from(7));

    // Sanity per scenario: milp ≥ greedy and ≥ auction; everything ≤ Σ C_i ≤ bound checks.
    let sum_c = per_scenario(&j["_meta"], "bounds", "sum_capacity");
    let milp = per_scenario(&j, "milp", "objective");
    let bound = per_scenario(&j, "milp", "bound");
    for s in 0..n {
        for m in METHODS {
            let v = per_scenario(&j, m, "objective")[s];
            assert!(v > 0.0 && v <= sum_c[s] + 1e-9, "{m} scenario {s}: {v}");
            assert!(v <= bound[s] + 1e-6, "{m} above the MILP bound on {s}");
        }
        for m in ["greedy", "auction", "amf"] {
            let v = per_scenario(&j, m, "objective")[s];
            assert!(milp[s] >= v, "milp {} < {m} {v} on scenario {s}", milp[s]);
        }
    }
    // Centralised methods have no duplicates; the communication-free ones here do.
    assert_eq!(j["milp"]["conflicts_mean"], Value::from(0.0));
    assert_eq!(j["auction"]["conflicts_mean"], Value::from(0.0));
    assert!(j["greedy"]["conflicts_mean"].as_f64().expect("number") > 0.0);
    assert_eq!(j["milp"]["ratio_to_milp_mean"], Value::from(1.0));
    assert!(report
        .table()
        .contains("| Method | Objective | Coverage % |"));
}

#[test]
fn every_load_within_capacity() {
    // The harness already refuses over-capacity allocations; check it independently here.
    let opts = config(1).options;
    for s in 0..2 {
        let scn = generate(
            &formica_host::scenario::ScenarioParams::preset(Preset::Small),
            Domain::Eval,
            7,
            s,
        );
        let bids = scn.bid_matrix();
        let t = scn.tasks.len();
        for m in ["amf", "greedy", "auction", "milp"] {
            let p = policy_by_name(m, &opts).expect("known method");
            let (alloc, _) = p.allocate(&scn).expect("allocates");
            for (i, tasks) in alloc.per_robot.iter().enumerate() {
                let load: f64 = tasks
                    .iter()
                    .map(|&j| f64::from(bids[i * t + usize::from(j)]))
                    .sum();
                let cap = f64::from(scn.robots[i].capacity);
                assert!(within_capacity(load, cap), "{m} robot {i}: {load} > {cap}");
            }
            evaluate(&scn, &bids, &alloc).expect("scores");
        }
    }
}
