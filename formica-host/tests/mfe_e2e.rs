//! The mean-field equilibrium end to end (docs/mean-field-equilibrium.md): `mfe` from the
//! method registry through the evaluation harness next to greedy, and the core's
//! `MarginalValue` over the teacher's targets through core `decide`.

use formica_core::marginal::{MarginalValue, Noise};
use formica_core::{decide, Choice, Scratch};
use formica_host::eval::{run, EvalConfig};
use formica_host::metrics::evaluate;
use formica_host::mfe::{equilibrium_targets, MfeConfig, MfeDetPolicy, ServedDensities};
use formica_host::policy::{Allocation, HOST_MAX_TASKS};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};

#[test]
fn mfe_through_the_registry_and_eval() {
    let config = EvalConfig::new(Preset::Small, 3, 1, &["mfe", "greedy"]);
    let a = run(&config).expect("eval runs");
    let b = run(&config).expect("eval runs again");
    let (ja, jb) = (a.to_json(), b.to_json());
    // deterministic: the robots' own randomness comes from their positions and a seed
    assert_eq!(ja["mfe"]["objective"], jb["mfe"]["objective"]);
    let obj = ja["mfe"]["objective"]
        .as_array()
        .expect("per-scenario objectives");
    assert_eq!(obj.len(), 3);
    for o in obj {
        let o = o.as_f64().expect("a number");
        // feasible (the harness checks every capacity) and below Σ C_i = 8
        assert!(o > 0.0 && o <= 8.0, "{o}");
    }
    // the relative Frank–Wolfe gap is reported per run
    for r in &a.results {
        let gap = r.runs[0].info.gap.expect("mfe reports its gap");
        assert!((0.0..0.1).contains(&gap), "{gap}");
    }
}

#[test]
fn teacher_targets_drive_the_core_rule() {
    let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Train, 3, 0);
    let targets = equilibrium_targets(&scn, &MfeConfig::fast()).expect("targets");
    assert_eq!(targets.len(), scn.tasks.len());
    // core decide with MarginalValue over the targets, robot by robot ...
    let core = scn.core().expect("valid");
    let mut model = MarginalValue {
        source: ServedDensities(targets.clone()),
        noise: Noise {
            sigma: 0.03,
            seed: 4,
        },
    };
    let mut scratch = Box::new(Scratch::<HOST_MAX_TASKS>::new());
    let mut out = Box::new(Choice::<HOST_MAX_TASKS>::new());
    let mut per_robot = Vec::new();
    for robot in &scn.robots {
        decide(&core, robot, &mut model, &mut scratch, &mut out).expect("decides");
        per_robot.push(out.to_vec());
    }
    let alloc = Allocation { per_robot };
    // ... is the host's det rule, and feasible
    let host = MfeDetPolicy::with_densities(&scn, targets, model.noise).expect("host rule");
    assert_eq!(alloc, host);
    evaluate(&scn, &scn.bid_matrix(), &alloc).expect("within every capacity");
}
