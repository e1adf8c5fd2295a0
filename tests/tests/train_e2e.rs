//! End to end: a short two-phase training (formica_host::train, SPEC.md §5) writes a
//! checkpoint file; `formica_host::formica::load_policy` reads it back and the `formica`
//! policy decides every robot of unseen evaluation scenarios through the core's float model
//! (SPEC.md §3–4). Also: corrupt and mismatched files give typed errors, and the same seed
//! gives the same checkpoint bytes.

use formica_core::model::RobotModel;
use formica_core::{decide, Choice, DensityCompetition, Scratch};
use formica_host::checkpoint::{Checkpoint, CheckpointError};
use formica_host::formica::{load_policy, model_from_checkpoint, objective};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use formica_host::train::{train, TrainConfig, TrainPreset};
use std::path::PathBuf;

fn short_config(seed: u64) -> TrainConfig {
    let mut c = TrainConfig::preset(TrainPreset::Paper, seed);
    c.phase1.steps = 30;
    c.phase2.steps = 30;
    c.validation = 4;
    c
}

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("formica-train-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir.join(name)
}

#[test]
fn trained_model_loads_and_decides_end_to_end() {
    let out = train(&short_config(7), &mut |_| {}).expect("training runs");
    let s = out.checkpoint.summary.clone();
    assert!(
        s.cross_entropy[1] < s.cross_entropy[0],
        "Phase 1 lowers the cross-entropy: {s:?}"
    );
    assert!(
        s.phase2_loss[2] < s.phase2_loss[1],
        "Phase 2 lowers its loss: {s:?}"
    );
    let path = temp("model.ckpt");
    out.checkpoint.save(&path).expect("save");
    // the file round-trips bit for bit
    let back = Checkpoint::load(&path).expect("load");
    assert_eq!(back, out.checkpoint);
    assert_eq!(std::fs::read(&path).unwrap(), back.to_bytes());

    let policy = load_policy(&path).expect("the formica policy loads");
    assert_eq!(policy.name(), "formica");
    assert!(policy.communication_free());
    let rule = back
        .config
        .deploy
        .quantile()
        .expect("paper preset: a quantile rule");
    let params = ScenarioParams::preset(Preset::Small);
    for i in 0..5 {
        let scn = generate(&params, Domain::Eval, 1, i);
        let (alloc, _) = policy.allocate(&scn).expect("allocates");
        assert_eq!(alloc.per_robot.len(), scn.robots.len());
        let bids = scn.bid_matrix();
        let t = scn.tasks.len();
        // every robot within its capacity, and exactly what a robot running the core's own
        // float model alone (prepare + decide, no host cache) would choose
        let core_scn = scn.core().unwrap();
        for (k, (robot, tasks)) in scn.robots.iter().zip(&alloc.per_robot).enumerate() {
            let load: f32 = tasks.iter().map(|&j| bids[k * t + usize::from(j)]).sum();
            assert!(
                load <= robot.capacity * (1.0 + 1e-6),
                "robot {k}: load {load}"
            );
            let model: RobotModel<_> = model_from_checkpoint(&back).unwrap();
            let mut own = DensityCompetition {
                source: model,
                rule,
            };
            let (mut scratch, mut choice) = (Scratch::<64>::new(), Choice::<64>::new());
            decide(&core_scn, robot, &mut own, &mut scratch, &mut choice).unwrap();
            assert_eq!(choice.as_slice(), tasks.as_slice(), "robot {k}");
        }
        let (value, coverage) = objective(&scn, &alloc);
        assert!(value.is_finite() && value >= 0.0 && (0.0..=1.0).contains(&coverage));
        assert!(value <= 8.0 + 1e-6, "objective {value} above Σ C_i = 8");
    }
    std::fs::remove_file(&path).ok();
}

#[test]
fn corrupt_or_mismatched_checkpoints_are_typed_errors() {
    let ckpt = train(
        &TrainConfig {
            validation: 0,
            ..short_config(8)
        },
        &mut |_| {},
    )
    .unwrap()
    .checkpoint;
    let bytes = ckpt.to_bytes();
    let path = temp("bad.ckpt");
    let load = |b: &[u8]| {
        std::fs::write(&path, b).unwrap();
        load_policy(&path).err().expect("refused")
    };
    assert!(matches!(
        load(&bytes[..bytes.len() / 2]),
        CheckpointError::Truncated { .. }
    ));
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 3] ^= 0x01;
    assert!(matches!(load(&flipped), CheckpointError::Checksum { .. }));
    assert!(matches!(
        load(b"not a checkpoint"),
        CheckpointError::BadMagic
    ));
    // a valid checkpoint of another shape: the loader runs only the robot shape
    let mut other = ckpt.clone();
    other.shape.dim = 16;
    other.config.shape = other.shape;
    other.weights = vec![0.0; other.shape.params()];
    assert!(matches!(
        load(&other.to_bytes()),
        CheckpointError::ShapeMismatch { .. }
    ));
    assert!(matches!(
        load_policy(&temp("missing.ckpt")),
        Err(CheckpointError::Io { .. })
    ));
    std::fs::remove_file(&path).ok();
}

#[test]
fn same_seed_same_checkpoint_bytes() {
    let cfg = TrainConfig {
        validation: 0,
        ..short_config(9)
    };
    let a = train(&cfg, &mut |_| {}).unwrap().checkpoint.to_bytes();
    let b = train(&cfg, &mut |_| {}).unwrap().checkpoint.to_bytes();
    assert_eq!(a, b);
    let c = train(
        &TrainConfig {
            seed: 10,
            ..cfg.clone()
        },
        &mut |_| {},
    )
    .unwrap()
    .checkpoint
    .to_bytes();
    assert_ne!(a, c);
}
