//! `formica-host golden --out tests/golden`: regenerates the committed golden vectors of the
//! quantised core (docs/quantization.md, "Golden vectors"). A deliberate command: CI only reads
//! the files (`tests/tests/quant_golden.rs`), it never writes them.
//!
//! What it writes:
//! - `robot-w8a16.fmw`, `robot-w8a8.fmw`: blobs of a robot-shape float model exported with
//!   16- and 8-bit activations; `tiny-w8a8.fmw`: a tiny-shape blob (D = 4, M = 2, H = 2,
//!   F = 4, G = 4; under 1 KB) for the exhaustive truncation and bit-flip test;
//! - `vectors.json`: for each blob and each of three scenarios (two small-preset evaluation
//!   scenarios and one of 300 tasks, 40 robots on 1000 × 700, which no preset has), the
//!   inputs as f32 bit patterns and what the core computed: an FNV-1a-64 of the prepared
//!   state, of all tasks' Q0.16 masses and of all logits, the masses and logits of tasks 0
//!   and T−1 in full, every ĥ_j as f32 bits, and every robot's chosen tasks.
//!
//! The float model is a seeded initialisation (`Net::init`, seed 7, weights × 1.5 so that the
//! densities are far from uniform) unless `--model` names a checkpoint; the blobs carry the
//! rule q_h = 0.5, Δb' = 0 so that ĥ is non-zero, the quantile path is exercised and robots
//! still take tasks.

use crate::calibrate::CalibConfig;
use crate::checkpoint::crc32;
use crate::export::{export_weights, ExportConfig};
use crate::nn::Net;
use crate::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use anyhow::Context;
use formica_core::model::{Shape, INPUTS, LAYERS, ROBOT_SHAPE};
use formica_core::quant::rule::BlobRule;
use formica_core::quant::{Activation, QuantModel};
use formica_core::{decide_prepared, Choice, CompetitionModel, Scratch};
use rand::SeedableRng;
use serde_json::{json, Value};
use std::path::PathBuf;

/// The tiny shape of the bit-flip sample blob.
pub const TINY_SHAPE: Shape = Shape {
    inputs: INPUTS as u32,
    dim: 4,
    inducing: 2,
    heads: 2,
    ff: 4,
    head_hidden: 4,
    bins: 64,
    layers: LAYERS as u32,
};

/// The rule written into the golden blobs.
pub const GOLDEN_RULE: BlobRule = BlobRule::Quantile {
    level: 0.5,
    shift: 0.0,
};

/// Arguments of `golden`.
#[derive(Debug, Clone, clap::Args)]
pub struct GoldenArgs {
    /// Output directory (the committed one is tests/golden).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Use this checkpoint's weights for the robot-shape blobs instead of the seeded model.
    #[arg(long, value_name = "PATH")]
    pub model: Option<PathBuf>,
}

/// FNV-1a 64 over bytes.
pub fn fnv1a64(bytes: impl IntoIterator<Item = u8>) -> u64 {
    bytes.into_iter().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// The seeded float model of the goldens: `Net::init(seed)` with every weight × `gain`.
///
/// # Errors
/// An unsupported shape.
pub fn seeded_weights(shape: Shape, seed: u64, gain: f32) -> anyhow::Result<Vec<f32>> {
    let net = Net::new(shape)?;
    let w: Vec<f32> = net.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(seed));
    Ok(w.into_iter().map(|v| v * gain).collect())
}

/// The three golden scenarios.
pub fn golden_scenarios() -> Vec<(String, ScenarioData)> {
    let small = ScenarioParams::preset(Preset::Small);
    let odd = ScenarioParams {
        robots: 40,
        tasks: 300,
        width: 1000.0,
        height: 700.0,
        ..small
    };
    vec![
        (
            "small-eval-s11-i0".into(),
            generate(&small, Domain::Eval, 11, 0),
        ),
        (
            "small-eval-s11-i1".into(),
            generate(&small, Domain::Eval, 11, 1),
        ),
        (
            "t300-n40-eval-s11-i0".into(),
            generate(&odd, Domain::Eval, 11, 0),
        ),
    ]
}

fn bits3(a: f32, b: f32, c: f32) -> Value {
    json!([a.to_bits(), b.to_bits(), c.to_bits()])
}

/// What the core computes for one blob and scenario (the golden record).
///
/// # Errors
/// Blob or scenario refusals.
pub fn case<
    A: Activation,
    const D: usize,
    const M: usize,
    const H: usize,
    const F: usize,
    const G: usize,
>(
    blob: &[u8],
    name: &str,
    data: &ScenarioData,
) -> anyhow::Result<Value> {
    let scn = data.core()?;
    let mut model = QuantModel::<A, D, M, H, F, G>::from_bytes(blob)?.deployed();
    model.prepare(&scn)?;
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
    let t = scn.len();
    let mut masses = Vec::new();
    let mut logits = Vec::new();
    let mut full = Vec::new();
    for j in 0..t {
        let tr = q.trace(&scn, j).context("task in range")?;
        masses.extend(tr.masses.iter().flat_map(|m| m.to_le_bytes()));
        logits.extend(tr.logits.iter().flat_map(|m| m.to_le_bytes()));
        if j == 0 || j + 1 == t {
            full.push(
                json!({"task": j, "masses": tr.masses.to_vec(), "logits": tr.logits.to_vec()}),
            );
        }
    }
    let me = data.robots.first().copied().context("robots")?;
    let h: Vec<u32> = (0..t)
        .map(|j| model.competing_bid(&scn, j, &me, 0.0).to_bits())
        .collect();
    let mut scratch = Box::new(Scratch::<{ crate::policy::HOST_MAX_TASKS }>::new());
    let mut out = Box::new(Choice::<{ crate::policy::HOST_MAX_TASKS }>::new());
    let mut chosen = Vec::new();
    for r in &data.robots {
        decide_prepared(&scn, r, &model, &mut scratch, &mut out)?;
        chosen.push(out.to_vec());
    }
    Ok(json!({
        "name": name,
        "world": {
            "width": data.world.width.to_bits(),
            "height": data.world.height.to_bits(),
            "robots": data.world.robots,
            "eps": data.world.eps.to_bits(),
        },
        "tasks": data.tasks.iter().map(|t| bits3(t.x, t.y, t.reward)).collect::<Vec<_>>(),
        "robots": data.robots.iter().map(|r| bits3(r.x, r.y, r.capacity)).collect::<Vec<_>>(),
        "state_fnv": format!("{:016x}", fnv1a64(state)),
        "masses_fnv": format!("{:016x}", fnv1a64(masses)),
        "logits_fnv": format!("{:016x}", fnv1a64(logits)),
        "full": full,
        "h_bits": h,
        "chosen": chosen,
    }))
}

/// Runs `golden`.
///
/// # Errors
/// Unreadable checkpoints, unwritable outputs, export failures.
pub fn run_golden(args: GoldenArgs) -> anyhow::Result<()> {
    let paper = match &args.model {
        Some(p) => {
            crate::checkpoint::Checkpoint::load(p)
                .with_context(|| format!("model {}", p.display()))?
                .weights
        }
        None => seeded_weights(ROBOT_SHAPE, 7, 1.5)?,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let tiny = seeded_weights(TINY_SHAPE, 7, 1.5)?;
    let calib = CalibConfig {
        scenarios: 4,
        seed: 0,
        ..CalibConfig::default()
    };
    let scenarios = golden_scenarios();
    let mut blobs = Vec::new();
    for (file, shape, weights, bits) in [
        ("robot-w8a16.fmw", ROBOT_SHAPE, &paper, 16u8),
        ("robot-w8a8.fmw", ROBOT_SHAPE, &paper, 8),
        ("tiny-w8a8.fmw", TINY_SHAPE, &tiny, 8),
    ] {
        let mut cfg = ExportConfig::for_bits(bits);
        cfg.calib = calib.clone();
        let weights_crc = crc32(
            &weights
                .iter()
                .flat_map(|w| w.to_le_bytes())
                .collect::<Vec<_>>(),
        );
        let (bytes, report) = export_weights(&shape, weights, GOLDEN_RULE, weights_crc, &cfg)?;
        let path = args.out.join(file);
        crate::atomic::write(&path, &bytes)
            .with_context(|| format!("writing {}", path.display()))?;
        let mut cases = Vec::new();
        for (name, data) in &scenarios {
            cases.push(match (shape == ROBOT_SHAPE, bits) {
                (true, 16) => case::<i16, 8, 8, 2, 16, 16>(&bytes, name, data)?,
                (true, _) => case::<i8, 8, 8, 2, 16, 16>(&bytes, name, data)?,
                (false, _) => case::<i8, 4, 2, 2, 4, 4>(&bytes, name, data)?,
            });
        }
        println!(
            "{}: {} bytes, CRC-32 {:#010x}",
            path.display(),
            bytes.len(),
            report.crc
        );
        blobs.push(json!({
            "file": file,
            "act_bits": bits,
            "shape": if shape == ROBOT_SHAPE { "robot" } else { "tiny" },
            "bytes": bytes.len(),
            "crc": report.crc,
            "cases": cases,
        }));
    }
    let doc = json!({
        "format": 1,
        "generator": "cargo run -p formica-host --no-default-features --release -- golden --out tests/golden",
        "model": args.model.as_ref().map_or("seeded: Net::init(seed 7) x 1.5".to_string(), |p| p.display().to_string()),
        "rule": format!("{GOLDEN_RULE:?}"),
        "blobs": blobs,
    });
    let path = args.out.join("vectors.json");
    crate::atomic::write(&path, serde_json::to_string(&doc)? + "\n")
        .with_context(|| format!("writing {}", path.display()))?;
    println!("{}", path.display());
    Ok(())
}
