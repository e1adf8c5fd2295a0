//! `formica-id` in the weight blob (docs/ids.md §3b, docs/weights-format.md "Rule"):
//! `export` of a `train --ids` model writes the anonymous blob plus an ID section and nothing
//! else changes; old blobs load as before; the int8 `formica-id` swarm decides like the float
//! `formica-id` (within the parity bounds on the seeded golden model); the core's f32 model
//! under the same rule decides exactly like the host's float method; a blob whose rule needs
//! IDs is refused without a roster and falls back with a bad one.

use firmware_sim::id::{simulate_id, IdCore};
use firmware_sim::sim::SimConfig;
use formica_core::blob::{Blob, BlobError, NO_ID};
use formica_core::id_rule::{decide_or_anonymous, Anchor, Decided, IdCorrection, IdOwned};
use formica_core::model::{RobotModel, RobotWeights, ROBOT_SHAPE};
use formica_core::quant::rule::Deployed;
use formica_core::quant::RobotQuantModel;
use formica_core::roster::Roster;
use formica_core::{decide, Choice, Scratch};
use formica_host::checkpoint::Checkpoint;
use formica_host::cli::golden::seeded_weights;
use formica_host::export::{
    encode, export_checkpoint, export_file, export_id_model, serde_payload, serde_payload_bytes,
    ExportConfig,
};
use formica_host::formica::model_from_checkpoint;
use formica_host::ids::learn::{FormicaIdPolicy, IdModel};
use formica_host::policy::Policy;
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};
use formica_host::train::{TrainConfig, TrainPreset, TrainSummary};

const GOLDEN: [&[u8]; 3] = [
    include_bytes!("../../tests/golden/robot-w8a16.fmw"),
    include_bytes!("../../tests/golden/robot-w8a8.fmw"),
    include_bytes!("../../tests/golden/tiny-w8a8.fmw"),
];

/// The seeded model of the golden blobs, as a checkpoint.
fn checkpoint() -> Checkpoint {
    Checkpoint {
        shape: ROBOT_SHAPE,
        config: TrainConfig::preset(TrainPreset::Best, 7),
        seed: 7,
        weights: seeded_weights(ROBOT_SHAPE, 7, 1.5).expect("seeded model"),
        summary: TrainSummary::default(),
    }
}

fn correction() -> IdCorrection {
    IdCorrection {
        small: Anchor {
            robots: 16,
            own: 0.25,
            floor: 0.0,
            anon: 0.1,
            bid: 0.5,
            free: 0.1,
        },
        large: Anchor {
            robots: 64,
            own: 0.25,
            floor: 0.0,
            anon: 1.0,
            bid: 0.01,
            free: 0.0,
        },
    }
}

/// `blob` (an anonymous blob) with the ID section of `c`, re-encoded.
fn with_id(blob: &[u8], c: IdCorrection) -> Vec<u8> {
    let mut p = serde_payload(serde_payload_bytes(blob).expect("frame")).expect("payload");
    assert_eq!(p.id, NO_ID);
    p.id = c;
    encode(&p)
}

#[test]
fn old_blobs_load_and_encode_exactly_as_before() {
    for g in GOLDEN {
        let b = Blob::parse(g).expect("golden blob");
        assert_eq!(b.id_correction(), None);
        // serde's reading and writing of an anonymous payload gives the same bytes
        let p = serde_payload(serde_payload_bytes(g).unwrap()).unwrap();
        assert_eq!(encode(&p), g);
        // the ID section round-trips through the core's reader and serde's
        let id = with_id(g, correction());
        let back = Blob::parse(&id).expect("ID blob");
        assert_eq!(back.id_correction(), Some(correction()));
        assert_eq!(back.rule(), b.rule());
        let q = serde_payload(serde_payload_bytes(&id).unwrap()).unwrap();
        assert_eq!(q.id, correction());
        assert_eq!(*back.payload(), q);
    }
    // the golden robot blobs still run anonymously
    let m = RobotQuantModel::<i16>::from_bytes(GOLDEN[0]).unwrap();
    assert!(matches!(m.deployed(), Deployed::Quantile(_)));
}

#[test]
fn export_of_an_id_model_adds_only_the_id_section() {
    let base = checkpoint();
    let m = IdModel {
        base: base.clone(),
        correction: correction(),
        validation: [0.0, 0.0],
    };
    let file = m.to_bytes();
    let mut cfg = ExportConfig::for_bits(8);
    cfg.calib.scenarios = 1;
    cfg.calib.presets = vec![Preset::Small];
    let (id_blob, _) = export_id_model(&m, &file, &cfg).expect("export");
    let (anon_blob, _) = export_checkpoint(&base, &file, &cfg).expect("export");
    let id = Blob::parse(&id_blob).unwrap();
    let anon = Blob::parse(&anon_blob).unwrap();
    assert_eq!(id.id_correction(), Some(correction()));
    assert_eq!(anon.id_correction(), None);
    // dropping the section gives the anonymous export byte for byte
    let mut p = *id.payload();
    p.id = NO_ID;
    assert_eq!(encode(&p), anon_blob);
    // through the file path, as `formica-host export --model id.ckpt` does
    let dir = std::env::temp_dir().join(format!("formica-idblob-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (model, out) = (dir.join("id.ckpt"), dir.join("id.fmw"));
    m.save(&model).unwrap();
    export_file(&model, &out, &cfg).expect("export_file");
    assert_eq!(std::fs::read(&out).unwrap(), id_blob);
    // a bad correction is refused before anything is written
    let mut bad = cfg.clone();
    bad.id = Some(IdCorrection::constant(-1.0, 0.0, 1.0, 0.0, 0.0));
    assert!(export_checkpoint(&base, &file, &bad).is_err());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_int8_swarm_decides_like_the_float_formica_id() {
    let base = checkpoint();
    let m = IdModel {
        base,
        correction: correction(),
        validation: [0.0, 0.0],
    };
    let cfg = SimConfig {
        scale: Preset::Small,
        scenarios: 3,
        seed: 5,
        dropout: vec![],
        believed_robots: vec![],
        position_noise: vec![],
    };
    let blob = with_id(GOLDEN[0], correction());
    let r = simulate_id::<i16>(&blob, &m, &cfg).expect("simulation");
    assert_eq!((r.robots, r.tasks, r.act_bits), (16, 64, 16));
    assert!(r.correction_is_models && !r.rule_is_models);
    assert_eq!(r.anonymous_fallbacks, 0);
    assert!(r.agreement.decision_agreement >= 0.995, "{r:?}");
    assert!(r.agreement.objective_rel_diff <= 0.005, "{r:?}");
    assert!(r.agreement.holds());
    // same seed, same numbers
    let again = simulate_id::<i16>(&blob, &m, &cfg).unwrap();
    assert_eq!(
        again.agreement.pair_disagreements,
        r.agreement.pair_disagreements
    );
    assert_eq!(
        again.agreement.objective_quant_mean,
        r.agreement.objective_quant_mean
    );
    // an anonymous blob, or faults, are refused
    assert!(simulate_id::<i16>(GOLDEN[0], &m, &cfg).is_err());
    let faults = SimConfig {
        dropout: vec![0.5],
        ..cfg
    };
    assert!(simulate_id::<i16>(&blob, &m, &faults).is_err());
}

#[test]
fn the_f32_core_under_the_id_rule_is_the_host_float_method_exactly() {
    // a robot running the core's f32 model under the blob's rule and correction decides
    // exactly as the host's float formica-id (both are the same core code)
    let base = checkpoint();
    let rule = Blob::parse(GOLDEN[0]).unwrap().rule();
    let host = FormicaIdPolicy::with_rule(&base, rule, correction()).unwrap();
    let weights: RobotWeights<_> = model_from_checkpoint(&base).unwrap().weights().clone();
    for i in 0..3 {
        let data = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 777, i);
        let (alloc, _) = host.allocate(&data).unwrap();
        let scn = data.core().unwrap();
        let (mut s, mut o) = (
            Box::new(Scratch::<64>::new()),
            Box::new(Choice::<64>::new()),
        );
        for (k, me) in data.robots.iter().enumerate() {
            let inner = Deployed::new(RobotModel::<_, 64>::with_cache(weights.clone()), rule);
            let roster = Roster {
                id: k as u32,
                robots: data.robots.len() as u32,
            };
            let mut r = Box::new(IdOwned::<_, 64>::new(inner, correction(), roster));
            assert_eq!(
                decide_or_anonymous(&scn, me, &mut *r, &mut *s, &mut *o),
                Ok(Decided::Id)
            );
            assert_eq!(
                o.as_slice(),
                alloc.per_robot[k].as_slice(),
                "scenario {i} robot {k}"
            );
        }
    }
}

#[test]
fn an_id_blob_without_a_roster_is_refused_and_a_bad_roster_falls_back() {
    let blob = with_id(GOLDEN[0], correction());
    let data = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 5, 0);
    let scn = data.core().unwrap();
    let me = &data.robots[3];
    let (mut s, mut o) = (
        Box::new(Scratch::<64>::new()),
        Box::new(Choice::<64>::new()),
    );
    // the anonymous path on an ID blob: a typed error, never a decision
    let mut anon = RobotQuantModel::<i16>::from_bytes(&blob)
        .unwrap()
        .deployed();
    assert_eq!(
        decide(&scn, me, &mut anon, &mut *s, &mut *o),
        Err(formica_core::Error::RosterRequired)
    );
    // the ID path on an anonymous blob: a typed error
    assert!(matches!(
        IdCore::<i16>::new(GOLDEN[0], Roster { id: 0, robots: 16 }),
        Err(firmware_sim::sim::SimError::Blob(BlobError::NoIdSection))
    ));
    // a roster the core refuses: the robot decides with the blob's anonymous rule
    let mut fallback = RobotQuantModel::<i16>::from_bytes(&blob)
        .unwrap()
        .deployed_anonymous();
    let mut want = Box::new(Choice::<64>::new());
    decide(&scn, me, &mut fallback, &mut *s, &mut *want).unwrap();
    for bad in [Roster { id: 16, robots: 16 }, Roster { id: 0, robots: 15 }] {
        let mut core = IdCore::<i16>::new(&blob, bad).unwrap();
        let (chosen, decided) = core.decide(&data, 3).unwrap();
        assert!(matches!(decided, Decided::Anonymous(_)), "{bad:?}");
        assert_eq!(chosen.as_slice(), want.as_slice());
    }
}
