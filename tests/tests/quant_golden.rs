//! Golden vectors (docs/quantization.md, "Golden vectors", parity layer 3): the committed
//! blobs and `tests/golden/vectors.json`, written by
//! `cargo run -p formica-host --no-default-features --release -- golden --out tests/golden`
//! (never by CI), are reproduced bit for bit by the core: the prepared state, every Q0.16 mass
//! and Q.12 logit of every task (as FNV-1a-64 hashes, plus tasks 0 and T−1 in full), every ĥ
//! as f32 bits and every robot's chosen tasks, for three scenarios per blob (T = 64 twice,
//! and T = 300 with N = 40 on a 1000 × 700 workspace), with and without the activation cache
//! (none, the first 100 tasks, every task).

use formica_core::grid::BINS;
use formica_core::model::LAYERS;
use formica_core::quant::{Activation, QuantModel};
use formica_core::quantile::{quantile, quantile_of_weights};
use formica_core::{
    decide_prepared, Choice, CompetitionModel, DensitySource, Robot, Scenario, Scratch, Task, World,
};
use serde_json::Value;

fn fnv1a64(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

fn f(v: &Value) -> f32 {
    f32::from_bits(v.as_u64().expect("bit pattern") as u32)
}

fn triple(v: &Value) -> [f32; 3] {
    let a = v.as_array().expect("triple");
    [f(&a[0]), f(&a[1]), f(&a[2])]
}

fn hex(v: &Value) -> u64 {
    u64::from_str_radix(v.as_str().expect("hex"), 16).expect("hex")
}

fn check_case<
    A: Activation,
    const D: usize,
    const M: usize,
    const H: usize,
    const F: usize,
    const G: usize,
    const C: usize,
>(
    blob: &[u8],
    case: &Value,
) {
    let name = &format!("{} (cache {C})", case["name"].as_str().unwrap_or("?"));
    let w = &case["world"];
    let world = World {
        width: f(&w["width"]),
        height: f(&w["height"]),
        robots: w["robots"].as_u64().expect("robots") as u32,
        eps: f(&w["eps"]),
    };
    let tasks: Vec<Task> = case["tasks"]
        .as_array()
        .expect("tasks")
        .iter()
        .map(|t| {
            let [x, y, reward] = triple(t);
            Task { x, y, reward }
        })
        .collect();
    let robots: Vec<Robot> = case["robots"]
        .as_array()
        .expect("robots")
        .iter()
        .map(|r| {
            let [x, y, capacity] = triple(r);
            Robot { x, y, capacity }
        })
        .collect();
    let scn = Scenario::new(&tasks, world).expect("scenario");
    let mut model = QuantModel::<A, D, M, H, F, G, C>::from_bytes(blob)
        .expect("blob")
        .deployed();
    model.prepare(&scn).expect("prepare");
    // the state: every key then every value of each block, as i64 little-endian
    let q = model.source();
    let mut state = Vec::new();
    for l in 0..LAYERS {
        for rows in [q.state().keys(l), q.state().values(l)]
            .into_iter()
            .flatten()
        {
            for v in rows.iter().flatten() {
                state.extend(i64::from(v.get()).to_le_bytes());
            }
        }
    }
    assert_eq!(fnv1a64(state), hex(&case["state_fnv"]), "{name}: state");
    let (mut masses, mut logits) = (Vec::new(), Vec::new());
    for j in 0..scn.len() {
        let tr = q.trace(&scn, j).expect("in range");
        assert_eq!(
            tr.masses,
            q.masses(&scn, j),
            "{name}: trace and masses agree"
        );
        // the head's two readings: the softmax weights, whose quantile the quantile rule
        // takes with exact sums, and the f32 density the marginal rules read
        let w = q.weights().softmax_weights(q.state(), &scn, j);
        let total: u32 = w.iter().map(|&v| u32::from(v)).sum();
        assert_eq!(
            w.iter().max(),
            Some(&(1 << 15)),
            "{name}: the largest weight is 2^15"
        );
        let mut d = [0.0; BINS];
        q.density(&scn, j, &mut d);
        let inv = 1.0 / total as f32;
        assert!(d.iter().zip(&w).all(|(&p, &wk)| p == f32::from(wk) * inv));
        for level in [0.0, 0.3, 0.7, 1.0] {
            let got = q.quantile_of(&scn, j, level);
            assert_eq!(got, quantile_of_weights(&w, level), "{name}: task {j}");
            let float = quantile(&d, level);
            assert!((got / float - 1.0).abs() < 1e-4, "{name}: {got} vs {float}");
        }
        masses.extend(tr.masses.iter().flat_map(|m| m.to_le_bytes()));
        logits.extend(tr.logits.iter().flat_map(|m| m.to_le_bytes()));
        for full in case["full"].as_array().expect("full") {
            if full["task"].as_u64() == Some(j as u64) {
                let want: Vec<u64> = full["masses"]
                    .as_array()
                    .expect("masses")
                    .iter()
                    .map(|v| v.as_u64().expect("mass"))
                    .collect();
                let got: Vec<u64> = tr.masses.iter().map(|&m| u64::from(m)).collect();
                assert_eq!(got, want, "{name}: masses of task {j}");
                let want: Vec<i64> = full["logits"]
                    .as_array()
                    .expect("logits")
                    .iter()
                    .map(|v| v.as_i64().expect("logit"))
                    .collect();
                let got: Vec<i64> = tr.logits.iter().map(|&m| i64::from(m)).collect();
                assert_eq!(got, want, "{name}: logits of task {j}");
            }
        }
    }
    assert_eq!(fnv1a64(masses), hex(&case["masses_fnv"]), "{name}: masses");
    assert_eq!(fnv1a64(logits), hex(&case["logits_fnv"]), "{name}: logits");
    let h = case["h_bits"].as_array().expect("h");
    assert_eq!(h.len(), scn.len());
    for (j, want) in h.iter().enumerate() {
        let got = model.competing_bid(&scn, j, &robots[0], 0.0);
        assert_eq!(
            got.to_bits() as u64,
            want.as_u64().expect("bits"),
            "{name}: ĥ of task {j}"
        );
    }
    let mut scratch = Box::new(Scratch::<512>::new());
    let mut out = Choice::<512>::new();
    let chosen = case["chosen"].as_array().expect("chosen");
    assert_eq!(chosen.len(), robots.len());
    for (i, (r, want)) in robots.iter().zip(chosen).enumerate() {
        decide_prepared(&scn, r, &model, &mut scratch, &mut out).expect("decide");
        let want: Vec<u16> = want
            .as_array()
            .expect("list")
            .iter()
            .map(|v| v.as_u64().expect("index") as u16)
            .collect();
        assert_eq!(out.as_slice(), &want[..], "{name}: robot {i}");
    }
}

#[test]
fn the_core_reproduces_the_golden_vectors_bit_for_bit() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/golden");
    let doc: Value = serde_json::from_str(
        &std::fs::read_to_string(format!("{dir}/vectors.json")).expect("vectors.json"),
    )
    .expect("json");
    assert_eq!(doc["format"].as_u64(), Some(1));
    let blobs = doc["blobs"].as_array().expect("blobs");
    assert_eq!(blobs.len(), 3);
    let mut cases = 0;
    for b in blobs {
        let file = b["file"].as_str().expect("file");
        let bytes = std::fs::read(format!("{dir}/{file}")).expect("blob file");
        assert_eq!(
            bytes.len() as u64,
            b["bytes"].as_u64().expect("bytes"),
            "{file}"
        );
        let blob = formica_core::blob::Blob::parse(&bytes).expect("valid blob");
        assert_eq!(
            u64::from(blob.crc()),
            b["crc"].as_u64().expect("crc"),
            "{file}"
        );
        for case in b["cases"].as_array().expect("cases") {
            // without the activation cache, with it for the first 100 tasks (all of T = 64,
            // part of T = 300) and for all tasks: the same bits every way
            match (b["shape"].as_str(), b["act_bits"].as_u64()) {
                (Some("robot"), Some(16)) => {
                    check_case::<i16, 8, 8, 2, 16, 16, 0>(&bytes, case);
                    check_case::<i16, 8, 8, 2, 16, 16, 100>(&bytes, case);
                    check_case::<i16, 8, 8, 2, 16, 16, 512>(&bytes, case);
                }
                (Some("robot"), Some(8)) => {
                    check_case::<i8, 8, 8, 2, 16, 16, 0>(&bytes, case);
                    check_case::<i8, 8, 8, 2, 16, 16, 100>(&bytes, case);
                    check_case::<i8, 8, 8, 2, 16, 16, 512>(&bytes, case);
                }
                (Some("tiny"), Some(8)) => {
                    check_case::<i8, 4, 2, 2, 4, 4, 0>(&bytes, case);
                    check_case::<i8, 4, 2, 2, 4, 4, 100>(&bytes, case);
                }
                other => panic!("{file}: unexpected {other:?}"),
            }
            cases += 1;
        }
    }
    assert_eq!(cases, 9);
}
