//! Activation ranges for quantisation (docs/quantization.md, "Calibration"): a float
//! reference forward of the density model that records every tensor the quantised model
//! gives a scale to ([`formica_core::quant::layout`]), and the running maxima over a set of
//! calibration scenarios.
//!
//! The forward ([`float_trace`]) is the model of `formica_core::model` evaluated in f64 over
//! the whole task set at once (two-pass softmax over the tasks instead of the core's online
//! one; same features, same layout, same order of blocks): it differs from the core's f32
//! streaming model by float rounding only (the parity test bounds the densities to 1e-5).
//! Besides the calibration it is the float side of the per-stage parity tests.
//!
//! Calibration scenarios come from `Domain::Calib`, disjoint from training (`Domain::Train`)
//! and evaluation (`Domain::Eval`), `scenarios` of each preset (small and large), so the
//! ranges cover both scales the robot meets. A range is the maximum |value| seen; for the
//! inducing queries, which do not depend on the tasks, it is their exact maximum. Cost: one
//! batched forward per scenario, O(T · 3k) multiply-adds at the robot shape.

use crate::scenario::{generate, Domain, Preset, ScenarioParams};
use formica_core::grid::BINS;
use formica_core::model::{features, LinearLayout, Shape, INPUTS, LAYERS};
use formica_core::quant::layout::{act, block_tensor, ACT_TENSORS, HEAD_U, X0};
use formica_core::Scenario;

/// Every recorded intermediate of one scenario, row-major, in the quantised model's tensor
/// indexing (`tensors[t]` has `rows(t) × width(t)` values).
#[derive(Debug, Clone, PartialEq)]
pub struct FloatTrace {
    /// Task count T.
    pub tasks: usize,
    /// The features `T × INPUTS`.
    pub features: Vec<f64>,
    /// The activation tensors (task tensors `T × width`, summary tensors `M × width`).
    pub tensors: Vec<Vec<f64>>,
    /// The logits `T × B`, natural-log units.
    pub logits: Vec<f64>,
}

impl FloatTrace {
    /// The softmax density of task `j`.
    pub fn density(&self, j: usize) -> Vec<f64> {
        let l = &self.logits[j * BINS..(j + 1) * BINS];
        let mx = l.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let e: Vec<f64> = l.iter().map(|v| (v - mx).exp()).collect();
        let s: f64 = e.iter().sum();
        e.into_iter().map(|v| v / s).collect()
    }
}

/// `y = W x + b` for each row of `x` (`rows × l.inputs`).
fn lin(w: &[f32], l: LinearLayout, x: &[f64]) -> Vec<f64> {
    let wt = &w[l.weight..l.bias()];
    let b = &w[l.bias()..l.end()];
    let mut y = Vec::with_capacity(x.len() / l.inputs * l.outputs);
    for row in x.chunks_exact(l.inputs) {
        for (o, bias) in b.iter().enumerate() {
            let wr = &wt[o * l.inputs..(o + 1) * l.inputs];
            let s: f64 = wr
                .iter()
                .zip(row)
                .map(|(w, x)| f64::from(*w) * x)
                .sum::<f64>();
            y.push(f64::from(*bias) + s);
        }
    }
    y
}

fn relu(v: &mut [f64]) {
    v.iter_mut().for_each(|x| *x = x.max(0.0));
}

fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    a.iter().zip(b).map(|(x, y)| x + y).collect()
}

/// Multihead attention of `nq` queries over `nk` keys: `q + concat_h softmax(q_h k_hᵀ/√dh) v_h`.
fn attend(q: &[f64], k: &[f64], v: &[f64], d: usize, heads: usize) -> Vec<f64> {
    let dh = d / heads;
    let scale = 1.0 / (dh as f64).sqrt();
    let mut out = q.to_vec();
    for (qi, orow) in q.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
        for h in 0..heads {
            let r = h * dh..(h + 1) * dh;
            let s: Vec<f64> = k
                .chunks_exact(d)
                .map(|kr| {
                    qi[r.clone()]
                        .iter()
                        .zip(&kr[r.clone()])
                        .map(|(a, b)| a * b)
                        .sum::<f64>()
                        * scale
                })
                .collect();
            let mx = s.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let e: Vec<f64> = s.iter().map(|x| (x - mx).exp()).collect();
            let total: f64 = e.iter().sum();
            for (p, vr) in e.iter().zip(v.chunks_exact(d)) {
                for (o, vv) in orow[r.clone()].iter_mut().zip(&vr[r.clone()]) {
                    *o += p / total * vv;
                }
            }
        }
    }
    out
}

/// The float forward with every intermediate (module header). `weights` is the flat f32
/// vector of `shape` (`shape.params()` values).
///
/// # Panics
/// If `weights` is shorter than `shape.params()` (callers pass validated checkpoints).
pub fn float_trace(shape: &Shape, weights: &[f32], scn: &Scenario<'_>) -> FloatTrace {
    float_trace_rounded(shape, weights, scn, &Rounding::default())
}

/// Activation rounding for [`float_trace_rounded`]: the input features and the tensors given a
/// scale are rounded to that scale's grid (half away from zero) and saturated at `±amax`
/// steps where they are computed, as the quantised model stores them; everything else stays
/// f64. It tells which tensor's quantisation moves the decisions (the `int8_flips` example,
/// docs/quantization.md).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Rounding {
    /// Largest magnitude in steps (127 for 8-bit activations).
    pub amax: f64,
    /// Per input feature: its scale, or `None` (unrounded).
    pub input: [Option<f64>; INPUTS],
    /// Per activation tensor (empty: none rounded).
    pub act: Vec<Option<f64>>,
}

impl Rounding {
    fn round(&self, s: Option<f64>, v: &mut [f64]) {
        if let Some(s) = s.filter(|s| *s > 0.0) {
            for x in v {
                *x = (*x / s).round().clamp(-self.amax, self.amax) * s;
            }
        }
    }
    fn tensor(&self, t: usize, v: &mut [f64]) {
        self.round(self.act.get(t).copied().flatten(), v);
    }
}

/// [`float_trace`] with the activations rounded as `rounding` says.
///
/// # Panics
/// As [`float_trace`].
pub fn float_trace_rounded(
    shape: &Shape,
    weights: &[f32],
    scn: &Scenario<'_>,
    rounding: &Rounding,
) -> FloatTrace {
    let layout = shape.layout();
    let (d, m, heads) = (
        shape.dim as usize,
        shape.inducing as usize,
        shape.heads as usize,
    );
    let feats: Vec<f64> = scn
        .tasks()
        .iter()
        .flat_map(|t| features(scn, t).map(f64::from))
        .collect();
    let rq = |t: usize, mut v: Vec<f64>| {
        rounding.tensor(t, &mut v);
        v
    };
    let mut fin = feats.clone();
    for row in fin.chunks_exact_mut(INPUTS) {
        for (i, x) in row.iter_mut().enumerate() {
            rounding.round(rounding.input[i], core::slice::from_mut(x));
        }
    }
    let mut tensors = vec![Vec::new(); ACT_TENSORS];
    tensors[X0] = rq(X0, lin(weights, layout.embed, &fin));
    for (l, isab) in layout.isab.iter().enumerate() {
        let x = if l == 0 {
            tensors[X0].clone()
        } else {
            tensors[block_tensor(l - 1, act::B_OUT)].clone()
        };
        let t = |k| block_tensor(l, k);
        let points: Vec<f64> = weights[isab.inducing..isab.inducing + m * d]
            .iter()
            .map(|v| f64::from(*v))
            .collect();
        let aq = rq(t(act::A_Q), lin(weights, isab.a.query, &points));
        let ak = rq(t(act::A_K), lin(weights, isab.a.key, &x));
        let av = rq(t(act::A_V), lin(weights, isab.a.value, &x));
        let ah = rq(t(act::A_H), attend(&aq, &ak, &av, d, heads));
        let mut au = lin(weights, isab.a.ff1, &ah);
        relu(&mut au);
        let au = rq(t(act::A_U), au);
        let aout = rq(t(act::A_OUT), add(&ah, &lin(weights, isab.a.ff2, &au)));
        let bk = rq(t(act::B_K), lin(weights, isab.b.key, &aout));
        let bv = rq(t(act::B_V), lin(weights, isab.b.value, &aout));
        let bq = rq(t(act::B_Q), lin(weights, isab.b.query, &x));
        let bh = rq(t(act::B_H), attend(&bq, &bk, &bv, d, heads));
        let mut bu = lin(weights, isab.b.ff1, &bh);
        relu(&mut bu);
        let bu = rq(t(act::B_U), bu);
        let bout = rq(t(act::B_OUT), add(&bh, &lin(weights, isab.b.ff2, &bu)));
        tensors[t(act::A_K)] = ak;
        tensors[t(act::A_V)] = av;
        tensors[t(act::A_Q)] = aq;
        tensors[t(act::A_H)] = ah;
        tensors[t(act::A_U)] = au;
        tensors[t(act::A_OUT)] = aout;
        tensors[t(act::B_K)] = bk;
        tensors[t(act::B_V)] = bv;
        tensors[t(act::B_Q)] = bq;
        tensors[t(act::B_H)] = bh;
        tensors[t(act::B_U)] = bu;
        tensors[t(act::B_OUT)] = bout;
    }
    let mut hu = lin(
        weights,
        layout.head1,
        &tensors[block_tensor(LAYERS - 1, act::B_OUT)],
    );
    relu(&mut hu);
    let hu = rq(HEAD_U, hu);
    let logits = lin(weights, layout.head2, &hu);
    tensors[HEAD_U] = hu;
    FloatTrace {
        tasks: scn.len(),
        features: feats,
        tensors,
        logits,
    }
}

/// Maximum |value| of every input feature, activation tensor and logit seen so far.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ranges {
    /// Per input feature.
    pub input: [f64; INPUTS],
    /// Per activation tensor.
    pub act: Vec<f64>,
    /// Over all logits.
    pub logits: f64,
    /// Scenarios observed.
    pub scenarios: usize,
}

impl Default for Ranges {
    fn default() -> Self {
        Self {
            input: [0.0; INPUTS],
            act: vec![0.0; ACT_TENSORS],
            logits: 0.0,
            scenarios: 0,
        }
    }
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, x| m.max(x.abs()))
}

impl Ranges {
    /// Takes the maxima of one trace into account.
    pub fn observe(&mut self, tr: &FloatTrace) {
        for row in tr.features.chunks_exact(INPUTS) {
            for (r, v) in self.input.iter_mut().zip(row) {
                *r = r.max(v.abs());
            }
        }
        for (r, t) in self.act.iter_mut().zip(&tr.tensors) {
            *r = r.max(max_abs(t));
        }
        self.logits = self.logits.max(max_abs(&tr.logits));
        self.scenarios += 1;
    }
}

/// Which calibration scenarios to run.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibConfig {
    /// Scenarios of each preset.
    pub scenarios: u32,
    /// Seed in `Domain::Calib`.
    pub seed: u64,
    /// The presets (both by default).
    pub presets: Vec<Preset>,
}

impl Default for CalibConfig {
    /// 16 scenarios of each preset, seed 0.
    fn default() -> Self {
        Self {
            scenarios: 16,
            seed: 0,
            presets: vec![Preset::Small, Preset::Large],
        }
    }
}

/// The ranges over the calibration scenarios of `cfg`.
///
/// # Errors
/// The core's refusal of a generated scenario (only with broken generator parameters).
pub fn calibrate(
    shape: &Shape,
    weights: &[f32],
    cfg: &CalibConfig,
) -> Result<Ranges, formica_core::Error> {
    let mut r = Ranges::default();
    for &p in &cfg.presets {
        let params = ScenarioParams::preset(p);
        for i in 0..u64::from(cfg.scenarios) {
            let data = generate(&params, Domain::Calib, cfg.seed, i);
            let scn = data.core()?;
            r.observe(&float_trace(shape, weights, &scn));
        }
    }
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::Net;
    use formica_core::model::{RobotModel, RobotWeights, ROBOT_SHAPE};
    use formica_core::DensitySource;
    use rand::SeedableRng;

    #[test]
    fn trace_matches_the_core_float_model() {
        let w: Vec<f32> = Net::new(ROBOT_SHAPE)
            .unwrap()
            .init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(3));
        let data = generate(&ScenarioParams::preset(Preset::Small), Domain::Calib, 1, 0);
        let scn = data.core().unwrap();
        let tr = float_trace(&ROBOT_SHAPE, &w, &scn);
        let mut model = RobotModel::new(RobotWeights::new(&w[..]).unwrap());
        model.prepare(&scn).unwrap();
        for j in 0..scn.len() {
            let mut d = [0.0f32; BINS];
            model.density(&scn, j, &mut d);
            for (k, (a, b)) in d.iter().zip(tr.density(j)).enumerate() {
                assert!(
                    (f64::from(*a) - b).abs() < 1e-5,
                    "task {j} bin {k}: {a} vs {b}"
                );
            }
        }
        let mut r = Ranges::default();
        r.observe(&tr);
        assert!(r.act.iter().all(|v| *v > 0.0 && v.is_finite()));
        // positions are fractions of the workspace
        assert!(r.input[0] <= 1.0 && r.input[1] <= 1.0);
    }
}
