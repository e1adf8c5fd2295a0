//! Where 8-bit activations flip a model's decisions (docs/quantization.md, "Why a blob loses
//! parity at 8 bits"): on evaluation scenarios of the small preset, the float model under its
//! deployment rule against
//! - the 8-bit and the 16-bit blob of the exporter's defaults;
//! - the f64 forward with float weights and the 8-bit blob's activation grid applied to
//!   every tensor, to one tensor or input feature alone, or to all but one
//!   (`calibrate::float_trace_rounded`; against the unrounded f64 forward), so each row is
//!   one tensor's share of the 8-bit loss;
//!
//! and, for the 8-bit blob, how close to each robot's knapsack threshold the flipped
//! decisions are: the rule ranks a robot's tasks by `r = v/b' + ε/β` (`v` the marginal value,
//! `ε/β` the robot's logistic draw) and fills its capacity in that order.
//!
//! ```sh
//! cargo run --release -p formica-host --example int8_flips -- CKPT [SCENARIOS [EVAL_SEED]]
//! ```

use formica_core::grid::{Density, BINS};
use formica_core::model::INPUTS;
use formica_core::quant::layout::{act, block_tensor, tensor_name, ACT_TENSORS};
use formica_core::quant::rule::Deployed;
use formica_core::quant::{Activation, RobotQuantModel};
use formica_core::{decide_prepared, Choice, CompetitionModel, Scratch};
use formica_core::{DensitySource, Scenario};
use formica_host::calibrate::{calibrate, float_trace_rounded, CalibConfig, Ranges, Rounding};
use formica_host::checkpoint::Checkpoint;
use formica_host::export::{checkpoint_rule, export_with_ranges, ExportConfig};
use formica_host::formica::{model_from_checkpoint, DeployRule, PerTaskDensity};
use formica_host::metrics::disagreements;
use formica_host::policy::Allocation;
use formica_host::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use std::sync::Arc;

const CAP: usize = 64;

/// The f64 forward's densities (rounded as `rounding` says), one per task, as a source.
#[derive(Clone)]
struct Traced {
    shape: formica_core::model::Shape,
    weights: Arc<Vec<f32>>,
    rounding: Arc<Rounding>,
    d: Vec<Density>,
}

impl DensitySource for Traced {
    fn prepare(&mut self, scn: &Scenario<'_>) -> formica_core::Result<()> {
        let tr = float_trace_rounded(&self.shape, &self.weights, scn, &self.rounding);
        self.d = (0..scn.len())
            .map(|j| {
                let mut o: Density = [0.0; BINS];
                for (a, b) in o.iter_mut().zip(tr.density(j)) {
                    *a = b as f32;
                }
                o
            })
            .collect();
        Ok(())
    }
    fn density(&self, _scn: &Scenario<'_>, j: usize, out: &mut Density) {
        *out = self.d.get(j).copied().unwrap_or([0.0; BINS]);
    }
}

/// Per robot: the chosen tasks, and r = v/b (0 where b = 0) of every task.
type Round = (Vec<Vec<u16>>, Vec<Vec<f32>>);

fn round<M: CompetitionModel + Clone>(model: &M, data: &ScenarioData) -> anyhow::Result<Round> {
    let core = data.core()?;
    let mut m = model.clone();
    m.prepare(&core)?;
    let mut scratch = Box::new(Scratch::<CAP>::new());
    let mut out = Choice::<CAP>::new();
    let (mut chosen, mut ratios) = (Vec::new(), Vec::new());
    let n = data.tasks.len();
    for r in &data.robots {
        decide_prepared(&core, r, &m, &mut scratch, &mut out)?;
        chosen.push(out.to_vec());
        let (v, b) = (scratch.values(), scratch.bids());
        ratios.push(
            (0..n)
                .map(|j| if b[j] > 0.0 { v[j] / b[j] } else { 0.0 })
                .collect(),
        );
    }
    Ok((chosen, ratios))
}

fn objective(data: &ScenarioData, per_robot: &[Vec<u16>]) -> f64 {
    formica_host::formica::objective(
        data,
        &Allocation {
            per_robot: per_robot.to_vec(),
        },
    )
    .0
}

/// Agreement and relative objective difference of `quant` against the float rounds.
fn parity<A: Activation>(
    blob: &[u8],
    scns: &[ScenarioData],
    float: &[Round],
) -> anyhow::Result<(f64, f64)> {
    let q = RobotQuantModel::<A>::from_bytes(blob)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .deployed();
    let (mut differ, mut pairs, mut fa, mut fb) = (0usize, 0usize, 0.0, 0.0);
    for (data, f) in scns.iter().zip(float) {
        let (chosen, _) = round(&q, data)?;
        differ += disagreements(&f.0, &chosen, data.tasks.len()).0;
        pairs += data.tasks.len() * data.robots.len();
        fa += objective(data, &f.0);
        fb += objective(data, &chosen);
    }
    Ok((1.0 - differ as f64 / pairs as f64, (fb - fa).abs() / fa))
}

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let Some(path) = args.get(1) else {
        anyhow::bail!("usage: int8_flips CKPT [SCENARIOS [EVAL_SEED [BETA]]]");
    };
    let n: u64 = args.get(2).map_or(Ok(100), |s| s.parse())?;
    let seed: u64 = args.get(3).map_or(Ok(777), |s| s.parse())?;
    let mut ckpt = Checkpoint::load(std::path::Path::new(path))?;
    if let Some(b) = args.get(4) {
        // another β₁₆ for the checkpoint's randomised marginal rule
        let b: f32 = b.parse()?;
        match &mut ckpt.config.deploy {
            DeployRule::RandomisedMarginal { beta, .. }
            | DeployRule::ScaledRandomisedMarginal { beta, .. } => *beta = b,
            _ => anyhow::bail!("the checkpoint's rule has no β"),
        }
    }
    println!("rule: {:?}", ckpt.config.deploy);
    let rule = checkpoint_rule(&ckpt).ok_or_else(|| anyhow::anyhow!("no blob rule"))?;
    let ranges = calibrate(&ckpt.shape, &ckpt.weights, &CalibConfig::default())?;
    let params = ScenarioParams::preset(Preset::Small);
    let scns: Vec<ScenarioData> = (0..n)
        .map(|i| generate(&params, Domain::Eval, seed, i))
        .collect();
    let float_model = Deployed::new(PerTaskDensity::new(model_from_checkpoint(&ckpt)?), rule);
    let float: Vec<Round> = scns
        .iter()
        .map(|d| round(&float_model, d))
        .collect::<anyhow::Result<_>>()?;
    let export = |cfg: &ExportConfig, r: Ranges| -> anyhow::Result<Vec<u8>> {
        Ok(export_with_ranges(&ckpt.shape, &ckpt.weights, rule, 0, cfg, r)?.0)
    };
    let a8 = ExportConfig::for_bits(8);
    let a16 = ExportConfig::for_bits(16);
    let blob8 = export(&a8, ranges.clone())?;
    let p8 = parity::<i8>(&blob8, &scns, &float)?;
    let p16 = parity::<i16>(&export(&a16, ranges.clone())?, &scns, &float)?;
    println!("{n} small scenarios of evaluation seed {seed}, {path}");
    println!();
    println!("| blob | agreement | objective diff |");
    println!("|---|---|---|");
    println!(
        "| 8-bit (defaults) | {:.3} % | {:.3} % |",
        100.0 * p8.0,
        100.0 * p8.1
    );
    println!(
        "| 16-bit (defaults) | {:.3} % | {:.3} % |",
        100.0 * p16.0,
        100.0 * p16.1
    );
    // the 8-bit blob's grid (export's step 2 with its defaults) on float weights
    let amax = f64::from(i8::MAX);
    let act_scale: Vec<Option<f64>> = (0..ACT_TENSORS)
        .map(|t| {
            if let Some(l) = (0..2).find(|&l| block_tensor(l, act::A_Q) == t) {
                // constants: their exact maximum (from an unrounded trace of any scenario)
                let tr = float_trace_rounded(
                    &ckpt.shape,
                    &ckpt.weights,
                    &scns[0].core().ok()?,
                    &Rounding::default(),
                );
                let m = tr.tensors[block_tensor(l, act::A_Q)]
                    .iter()
                    .fold(0.0f64, |a, v| a.max(v.abs()));
                Some(m / amax)
            } else {
                Some(ranges.act[t] * a8.headroom / amax)
            }
        })
        .collect();
    let mut input_scale = [None; INPUTS];
    for (s, r) in input_scale.iter_mut().zip(&ranges.input) {
        *s = Some(1.0 / f64::from((1.0 / (r * a8.input_headroom / amax)) as f32));
    }
    let weights = Arc::new(ckpt.weights.clone());
    let traced = |rounding: Rounding| {
        Deployed::new(
            Traced {
                shape: ckpt.shape,
                weights: weights.clone(),
                rounding: Arc::new(rounding),
                d: Vec::new(),
            },
            rule,
        )
    };
    let reference: Vec<Round> = scns
        .iter()
        .map(|d| round(&traced(Rounding::default()), d))
        .collect::<anyhow::Result<_>>()?;
    let row = |name: String, rounding: Rounding| -> anyhow::Result<()> {
        let m = traced(rounding);
        let (mut differ, mut pairs, mut fa, mut fb) = (0usize, 0usize, 0.0, 0.0);
        for (data, f) in scns.iter().zip(&reference) {
            let (chosen, _) = round(&m, data)?;
            differ += disagreements(&f.0, &chosen, data.tasks.len()).0;
            pairs += data.tasks.len() * data.robots.len();
            fa += objective(data, &f.0);
            fb += objective(data, &chosen);
        }
        println!(
            "| {name} | {:.3} % | {:.3} % |",
            100.0 * (1.0 - differ as f64 / pairs as f64),
            100.0 * (fb - fa).abs() / fa
        );
        Ok(())
    };
    let none = Rounding {
        amax,
        input: [None; INPUTS],
        act: vec![None; ACT_TENSORS],
    };
    let all = Rounding {
        amax,
        input: input_scale,
        act: act_scale.clone(),
    };
    row(
        "f64, float weights, every tensor and input on the 8-bit grid".into(),
        all.clone(),
    )?;
    row(
        "f64, only the inputs on the 8-bit grid".into(),
        Rounding {
            input: input_scale,
            ..none.clone()
        },
    )?;
    row(
        "f64, every tensor but no input on the 8-bit grid".into(),
        Rounding {
            input: [None; INPUTS],
            ..all.clone()
        },
    )?;
    let inputs = ["x/W", "y/H", "R/R̄", "64/ℓ", "ln N/4"];
    for (i, name) in inputs.iter().enumerate() {
        let mut one = none.clone();
        one.input[i] = input_scale[i];
        row(format!("f64, only input {name}"), one)?;
    }
    for (t, scale) in act_scale.iter().enumerate() {
        let mut one = none.clone();
        one.act[t] = *scale;
        row(format!("f64, only {}", tensor_name(t)), one)?;
    }
    for t in 0..ACT_TENSORS {
        let mut but = all.clone();
        but.act[t] = None;
        row(format!("f64, all but {}", tensor_name(t)), but)?;
    }
    for (i, name) in inputs.iter().enumerate() {
        let mut but = all.clone();
        but.input[i] = None;
        row(format!("f64, all but input {name}"), but)?;
    }

    // the 8-bit blob's flips against each robot's threshold
    let q = RobotQuantModel::<i8>::from_bytes(&blob8)
        .map_err(|e| anyhow::anyhow!("{e}"))?
        .deployed();
    let (mut flips, mut q_only, mut robots, mut robots_flipped) = (0usize, 0usize, 0usize, 0usize);
    let mut gap_flip = Vec::new(); // |r_f − r*| of flipped pairs
    let mut gap_all = Vec::new(); // |r_f − r*| of every task with r_f > 0
    let mut dr_flip = Vec::new(); // |r_q − r_f| of flipped pairs
    let mut dr_all = Vec::new(); // |r_q − r_f| of every task with r_f > 0
    let mut rank_flip = Vec::new(); // rank of the flipped task in the float order − the last taken rank
    for (data, f) in scns.iter().zip(&float) {
        let (qc, qr) = round(&q, data)?;
        for (i, (fc, fr)) in f.0.iter().zip(&f.1).enumerate() {
            robots += 1;
            let thr = fc
                .iter()
                .map(|&j| fr[usize::from(j)])
                .fold(f32::INFINITY, f32::min);
            if !thr.is_finite() {
                continue;
            }
            let mut order: Vec<usize> = (0..fr.len()).collect();
            order.sort_by(|&a, &b| fr[b].total_cmp(&fr[a]));
            let last = order
                .iter()
                .rposition(|j| fc.contains(&(*j as u16)))
                .unwrap_or(0);
            let mut any = false;
            for j in 0..fr.len() {
                let (inf, inq) = (fc.contains(&(j as u16)), qc[i].contains(&(j as u16)));
                let dr = f64::from((qr[i][j] - fr[j]).abs());
                if fr[j] > 0.0 {
                    gap_all.push(f64::from((fr[j] - thr).abs()));
                    dr_all.push(dr);
                }
                if inf != inq {
                    any = true;
                    flips += 1;
                    q_only += usize::from(inq);
                    gap_flip.push(f64::from((fr[j] - thr).abs()));
                    dr_flip.push(dr);
                    let pos = order.iter().position(|&k| k == j).unwrap_or(0);
                    rank_flip.push(pos as f64 - last as f64);
                }
            }
            robots_flipped += usize::from(any);
        }
    }
    let med = |v: &mut Vec<f64>| -> f64 {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let share =
        |v: &[f64], x: f64| v.iter().filter(|&&g| g < x).count() as f64 / v.len().max(1) as f64;
    println!();
    println!(
        "8-bit blob: {flips} flipped (robot, task) pairs ({q_only} taken only by the int8 robot), on {robots_flipped} of {robots} robots"
    );
    println!(
        "|r_int8 − r_float|: median {:.5} / mean {:.5} over every task with r > 0; median {:.5} / mean {:.5} over the flipped ones",
        med(&mut dr_all.clone()),
        mean(&dr_all),
        med(&mut dr_flip.clone()),
        mean(&dr_flip)
    );
    println!(
        "|r_float − r*| (r* the robot's lowest taken r): median {:.5} over every task with r > 0, {:.5} over the flipped ones; share below 0.01: {:.1} % / {:.1} %; below 0.05: {:.1} % / {:.1} %",
        med(&mut gap_all.clone()),
        med(&mut gap_flip.clone()),
        100.0 * share(&gap_all, 0.01),
        100.0 * share(&gap_flip, 0.01),
        100.0 * share(&gap_all, 0.05),
        100.0 * share(&gap_flip, 0.05)
    );
    let within = |k: f64| {
        rank_flip.iter().filter(|&&d| d.abs() <= k).count() as f64 / rank_flip.len().max(1) as f64
    };
    println!(
        "rank of a flipped task in the float order minus the robot's last taken rank: within ±1 {:.1} %, ±3 {:.1} %, ±10 {:.1} %",
        100.0 * within(1.0),
        100.0 * within(3.0),
        100.0 * within(10.0)
    );
    Ok(())
}
