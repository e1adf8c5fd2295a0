//! firmware-sim end to end on the committed golden blob (tests/golden/robot-w8a16.fmw, the
//! seeded model of `formica-host golden`): the swarm agrees with the float model, the same
//! seed gives the same report, the fault curves have their fixed points, cores share nothing,
//! and the per-robot report follows the firmware's format and order of checks.

use firmware_sim::report::{report_text, Image};
use firmware_sim::sim::{simulate, views, SimConfig, SimReport};
use firmware_sim::swarm::{BlobCopies, RobotCore, Swarm};
use formica_core::model::ROBOT_SHAPE;
use formica_host::checkpoint::Checkpoint;
use formica_host::cli::golden::seeded_weights;
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use formica_host::train::{TrainConfig, TrainPreset, TrainSummary};

const BLOB: &[u8] = include_bytes!("../../tests/golden/robot-w8a16.fmw");
const INPUT: &[u8] = include_bytes!("../../firmware/inputs/small-r0.bin");

fn checkpoint() -> Checkpoint {
    Checkpoint {
        shape: ROBOT_SHAPE,
        config: TrainConfig::preset(TrainPreset::Paper, 7),
        seed: 7,
        weights: seeded_weights(ROBOT_SHAPE, 7, 1.5).expect("seeded model"),
        summary: TrainSummary::default(),
    }
}

fn config() -> SimConfig {
    SimConfig {
        scale: Preset::Small,
        scenarios: 3,
        seed: 5,
        dropout: vec![0.0, 0.5, 1.0],
        believed_robots: vec![16, 32],
        position_noise: vec![0.0, 10.0],
    }
}

/// The report without its wall times.
fn timeless(mut r: SimReport) -> SimReport {
    r.round_seconds_mean = 0.0;
    r.round_seconds_max = 0.0;
    for row in &mut r.per_scenario {
        row.round_seconds = 0.0;
    }
    r
}

#[test]
fn the_swarm_decides_like_the_float_model_and_repeats_itself() {
    let ckpt = checkpoint();
    let a = simulate::<i16>(BLOB, &ckpt, &config()).expect("simulation");
    assert_eq!((a.robots, a.tasks, a.act_bits), (16, 64, 16));
    assert!(
        a.agreement.decision_agreement >= 0.99,
        "{}",
        a.agreement.decision_agreement
    );
    // the seeded test model's densities are nearly flat, so its quantiles are touchy (the
    // trained model's figures are in docs/quantization.md); here only a loose bound
    assert!(
        a.agreement.objective_rel_diff <= 0.1,
        "{}",
        a.agreement.objective_rel_diff
    );
    assert!(a.agreement.objective_float_mean > 0.0 && a.agreement.objective_quant_mean > 0.0);
    assert!(a.h_max_abs_err_lsb.is_finite() && a.h_max_abs_err_lsb < 256.0);
    assert!(
        !a.rule_is_checkpoints,
        "the golden blob carries its own rule"
    );
    // fixed points of the fault curves: nothing lost, everything lost, the true N, no noise
    let d = &a.faults.dropout;
    assert_eq!(
        (d[0].objective_quant_ratio, d[2].objective_quant_ratio),
        (1.0, 0.0)
    );
    assert!(d[1].objective_quant_ratio > 0.0 && d[1].objective_quant_ratio < 1.0);
    assert_eq!(a.faults.believed_robots[0].objective_quant_ratio, 1.0);
    assert_eq!(a.faults.believed_robots[0].objective_float_ratio, Some(1.0));
    assert_eq!(a.faults.position_noise[0].objective_quant_ratio, 1.0);
    // same seed, same numbers
    let b = simulate::<i16>(BLOB, &ckpt, &config()).expect("simulation");
    assert_eq!(timeless(a.clone()), timeless(b));
    // another seed, other scenarios
    let c = simulate::<i16>(
        BLOB,
        &ckpt,
        &SimConfig {
            seed: 6,
            ..config()
        },
    )
    .expect("sim");
    assert_ne!(
        a.agreement.objective_float_mean,
        c.agreement.objective_float_mean
    );
}

#[test]
fn noisy_robots_execute_what_fits_their_true_capacity() {
    use firmware_sim::sim::execute_within_capacity;
    use formica_core::{Robot, Task, World};
    use formica_host::scenario::ScenarioData;
    // two robots of capacity 0.5; true bids (row-major) 0.3, 0.2, 0.1 and 0.4, 0.4, 0.05
    let data = ScenarioData {
        world: World {
            width: 10.0,
            height: 1.0,
            robots: 2,
            eps: 0.5,
        },
        tasks: vec![
            Task {
                x: 1.0,
                y: 0.0,
                reward: 1.0
            };
            3
        ],
        robots: vec![
            Robot {
                x: 0.0,
                y: 0.0,
                capacity: 0.5
            };
            2
        ],
    };
    let bids = [0.3, 0.2, 0.1, 0.4, 0.4, 0.05];
    // robot 0 took 0, 2, 1 (0.6 > 0.5: its last-chosen task 1 goes); robot 1 took 2, 0
    // (0.45 fits)
    let (exec, over, dropped) = execute_within_capacity(&data, &bids, &[vec![0, 2, 1], vec![2, 0]]);
    assert_eq!(exec, [vec![0, 2], vec![2, 0]]);
    assert_eq!((over, dropped), (1, 1));
    // a first choice that alone exceeds the capacity leaves nothing
    let (exec, over, dropped) =
        execute_within_capacity(&data, &[0.6, 0.0, 0.0, 0.0, 0.0, 0.0], &[vec![0], vec![]]);
    assert_eq!(exec, [Vec::<u16>::new(), vec![]]);
    assert_eq!((over, dropped), (1, 1));
}

#[test]
fn cores_share_nothing() {
    let data = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 9, 0);
    let v = views(&data);
    let copies = BlobCopies::new(BLOB, v.len());
    let mut swarm = Swarm::<i16>::new(&copies).expect("blob");
    let together = swarm.round(&v).expect("round");
    // each robot alone, on a fresh core, decides the same
    for (i, view) in v.iter().enumerate() {
        let mut core = RobotCore::<i16>::new(BLOB).expect("blob");
        assert_eq!(core.decide(view).expect("decide"), together[i], "robot {i}");
    }
    // a second round after a different one is unaffected by the first
    let mut other = v.clone();
    for o in &mut other {
        o.world.robots = 40;
    }
    swarm.round(&other).expect("round");
    assert_eq!(swarm.round(&v).expect("round"), together);
}

#[test]
fn the_robot_report_follows_the_firmware_format() {
    let image = Image {
        act_bits: 16,
        capacity: 64,
        name: None,
        ids: false,
    };
    let (text, ok) = report_text(&image, BLOB, INPUT).expect("image");
    assert!(ok);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines[..4],
        [
            "formica-fw report 1",
            "model formica-w8a16",
            "robot 0",
            "tasks 64"
        ]
    );
    assert!(lines[4].starts_with("chosen "), "{text}");
    assert!(
        lines[5].starts_with("b fnv1a64 ") && lines[5].len() == 26,
        "{text}"
    );
    assert!(
        lines[6].starts_with("h fnv1a64 ") && lines[6].len() == 26,
        "{text}"
    );
    assert_eq!(lines[7], "ok");
    assert_eq!(report_text(&image, BLOB, INPUT).expect("image").0, text);
    // a flipped byte of the blob: the core's typed error, after the input framing
    let mut bad = BLOB.to_vec();
    bad[100] ^= 4;
    let (text, ok) = report_text(&image, &bad, INPUT).expect("image");
    assert!(!ok);
    assert!(
        text.contains("tasks 64\nerror blob: blob CRC-32 mismatch"),
        "{text}"
    );
    // a broken input is reported before the blob is looked at
    let (text, ok) = report_text(&image, &bad, &INPUT[..40]).expect("image");
    assert!(!ok);
    assert!(text.contains("\nerror input: truncated"), "{text}");
    // the image's model type decides: an 8-bit image refuses the 16-bit blob
    let a8 = Image {
        act_bits: 8,
        ..image
    };
    let (text, _) = report_text(&a8, BLOB, INPUT).expect("image");
    assert!(text.contains("model formica-w8a8\n"));
    assert!(text.contains("error blob: blob has 16-bit activations, this model runs 8-bit ones"));
    assert!(report_text(
        &Image {
            capacity: 100,
            ..a8
        },
        BLOB,
        INPUT
    )
    .is_err());
}
