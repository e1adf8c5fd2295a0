//! Parity of the quantised core (docs/quantization.md, "Parity layers"):
//!
//! 1. **Integer path vs a scalar reference, exact.** [`Reference`] is a second, plain
//!    implementation of the integer specification (Vec and indices, every sum and product in
//!    i128, no streaming tricks beyond the online softmax the spec prescribes). The core's
//!    fast path (fixed-size arrays, i32/i64) must equal it bit for bit: on the committed
//!    blobs, and on 300 random *valid* blobs with extreme contents (weights ±127, biases up
//!    to the accumulator bound, 24-bit multipliers, shifts 1–62), which would expose any i64
//!    overflow the blob check failed to exclude.
//! 2. **Quantised core vs float model, per-stage budgets.** Each stage of the int8 path,
//!    dequantised, against the f64 float forward of `formica_host::calibrate`, within the
//!    budgets of [`BUDGETS`] (the one table, also in docs/quantization.md). Failures name the
//!    stage, the index, both values and the tolerance.
//! 3. Golden vectors: `quant_golden.rs`.
//!
//! Plus determinism: the same checkpoint and seed export the same bytes.

// The reference implementation is written plainly on purpose (nested Vecs, inline closures):
// it is a second, independent reading of the integer spec, not production code.
#![allow(clippy::type_complexity, clippy::redundant_closure_call)]

use formica_core::blob::{Blob, LinearParts, Payload};
use formica_core::fixed::{EXP2_COARSE, EXP2_FINE};
use formica_core::grid::BINS;
use formica_core::model::{features, Shape, INPUTS, LAYERS, ROBOT_SHAPE};
use formica_core::quant::layout::{
    act, block_linear, block_tensor, linear_spec, op, Kind, HEAD1, HEAD2, HEAD_U, LINEARS, X0,
};
use formica_core::quant::rule::BlobRule;
use formica_core::quant::{Activation, QuantModel};
use formica_core::quantile::{quantile, QuantileRule};
use formica_core::{DensitySource, Scenario, Task, World};
use formica_host::calibrate::float_trace;
use formica_host::export::{encode_payload, frame, serde_payload, serde_payload_bytes};
use formica_host::scenario::{generate, Domain, Preset, ScenarioParams};

const TINY: &[u8] = include_bytes!("../golden/tiny-w8a8.fmw");
const PAPER16: &[u8] = include_bytes!("../golden/robot-w8a16.fmw");
const PAPER8: &[u8] = include_bytes!("../golden/robot-w8a8.fmw");

// ---------------------------------------------------------------------------------------
// Layer 1: the reference integer implementation.

/// Round half up of `v / 2^n` in i128.
fn rs(v: i128, n: u32) -> i128 {
    if n == 0 {
        v
    } else {
        (v + (1i128 << (n - 1))) >> n
    }
}

fn word(b: &[u8], i: usize) -> i128 {
    i128::from(u32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap()))
}

fn sword(b: &[u8], i: usize) -> i128 {
    i128::from(i32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap()))
}

/// `2^15 · 2^(−y/4096)` by the specification: tables, one rounding.
fn exp2(y: i128) -> i128 {
    if y <= 0 {
        return 1 << 15;
    }
    let n = y >> 12;
    if n >= 16 {
        return 0;
    }
    let f = (y & 4095) as usize;
    let p = i128::from(EXP2_COARSE[f >> 6]) * i128::from(EXP2_FINE[f & 63]);
    rs(p, 45 + n as u32)
}

struct Reference<'a> {
    p: Payload<'a>,
    amax: i128,
    d: usize,
    m: usize,
    h: usize,
}

impl<'a> Reference<'a> {
    fn new(p: Payload<'a>) -> Self {
        let amax = if p.act_bits == 8 { 127 } else { 32767 };
        Self {
            amax,
            d: p.shape.dim as usize,
            m: p.shape.inducing as usize,
            h: p.shape.heads as usize,
            p,
        }
    }

    fn sat(&self, v: i128) -> i128 {
        v.clamp(-self.amax, self.amax)
    }

    /// The sections of linear `id`.
    fn parts(&self, id: usize) -> LinearParts<'a> {
        let spec = linear_spec(&self.p.shape, id).unwrap();
        self.p.linears[id].parts(spec.inputs, spec.outputs, spec.kind == Kind::Residual)
    }

    /// Accumulators `W x + b` of linear `id`.
    fn acc(&self, id: usize, x: &[i128]) -> Vec<i128> {
        let l = self.parts(id);
        let i = x.len();
        let o = l.shift.len();
        (0..o)
            .map(|r| {
                let s: i128 = (0..i)
                    .map(|c| i128::from(l.weight[r * i + c] as i8) * x[c])
                    .sum();
                s + sword(l.bias, r)
            })
            .collect()
    }

    fn linear(&self, id: usize, x: &[i128], relu: bool) -> Vec<i128> {
        let l = self.parts(id);
        self.acc(id, x)
            .iter()
            .enumerate()
            .map(|(r, &a)| {
                let v = rs(a * word(l.mult, r), u32::from(l.shift[r]));
                self.sat(if relu { v.max(0) } else { v })
            })
            .collect()
    }

    fn linear_res(&self, id: usize, u: &[i128], h: &[i128]) -> Vec<i128> {
        let l = self.parts(id);
        self.acc(id, u)
            .iter()
            .enumerate()
            .map(|(r, &a)| {
                let s = a * word(l.mult, r) + h[r] * word(l.residual, r);
                self.sat(rs(s, u32::from(l.shift[r])))
            })
            .collect()
    }

    fn logits(&self, x: &[i128]) -> Vec<i128> {
        self.log2_rows(HEAD2, x)
    }

    /// A linear whose outputs are Q.12 log2 units (the logits and the `a.score` rows).
    fn log2_rows(&self, id: usize, x: &[i128]) -> Vec<i128> {
        let l = self.parts(id);
        self.acc(id, x)
            .iter()
            .enumerate()
            .map(|(r, &a)| {
                rs(a * word(l.mult, r), u32::from(l.shift[r])).clamp(-(1 << 30), 1 << 30)
            })
            .collect()
    }

    fn input(&self, scn: &Scenario<'_>, t: &Task) -> Vec<i128> {
        features(scn, t)
            .iter()
            .zip(&self.p.input_inv_scale)
            .map(|(f, inv)| self.sat((f * inv).round() as i128))
            .collect()
    }

    fn inducing(&self, l: usize) -> Vec<Vec<i128>> {
        let b = self.p.blocks[l].inducing_q;
        let bytes = if self.p.act_bits == 8 { 1 } else { 2 };
        (0..self.m)
            .map(|r| {
                (0..self.d)
                    .map(|c| {
                        let k = (r * self.d + c) * bytes;
                        if bytes == 1 {
                            i128::from(b[k] as i8)
                        } else {
                            i128::from(i16::from_le_bytes([b[k], b[k + 1]]))
                        }
                    })
                    .collect()
            })
            .collect()
    }

    fn score(&self, r: &formica_core::fixed::Requant, a: &[i128], b: &[i128]) -> i128 {
        let s: i128 = a.iter().zip(b).map(|(x, y)| x * y).sum();
        rs(s * i128::from(r.mult), u32::from(r.shift)).clamp(-(1 << 30), 1 << 30)
    }

    /// `MAB_b` of block `l` for one task.
    fn mab_task(
        &self,
        l: usize,
        x: &[i128],
        keys: &[Vec<i128>],
        values: &[Vec<i128>],
    ) -> Vec<i128> {
        let blk = &self.p.blocks[l];
        let dh = self.d / self.h;
        let q = self.linear(block_linear(l, op::B_QUERY), x, false);
        let mut h = vec![0i128; self.d];
        for head in 0..self.h {
            let r = head * dh..(head + 1) * dh;
            let s: Vec<i128> = keys
                .iter()
                .map(|k| self.score(&blk.score_b, &q[r.clone()], &k[r.clone()]))
                .collect();
            let mx = *s.iter().max().unwrap();
            let w: Vec<i128> = s.iter().map(|v| exp2(mx - v)).collect();
            let total: i128 = w.iter().sum();
            let recip = (1i128 << 46) / total;
            let p: Vec<i128> = w.iter().map(|wm| rs(wm * recip, 31)).collect();
            for i in r {
                let att: i128 = p.iter().zip(values).map(|(pm, v)| pm * v[i]).sum();
                let a = &blk.attn_b;
                h[i] = self.sat(rs(
                    q[i] * i128::from(a.mult_a) + att * i128::from(a.mult_b),
                    u32::from(a.shift),
                ));
            }
        }
        let u = self.linear(block_linear(l, op::B_FF1), &h, true);
        self.linear_res(block_linear(l, op::B_FF2), &u, &h)
    }

    fn through(
        &self,
        state: &[(Vec<Vec<i128>>, Vec<Vec<i128>>)],
        scn: &Scenario<'_>,
        t: &Task,
    ) -> Vec<i128> {
        let mut x = self.linear(0, &self.input(scn, t), false);
        for (l, (k, v)) in state.iter().enumerate() {
            x = self.mab_task(l, &x, k, v);
        }
        x
    }

    /// The prepared state: per block, keys and values of the summary.
    fn prepare(&self, scn: &Scenario<'_>) -> Vec<(Vec<Vec<i128>>, Vec<Vec<i128>>)> {
        let mut state: Vec<(Vec<Vec<i128>>, Vec<Vec<i128>>)> = Vec::new();
        let dh = self.d / self.h;
        for l in 0..LAYERS {
            let blk = &self.p.blocks[l];
            let qi = self.inducing(l);
            let mut mx = vec![vec![i128::MIN / 4; self.h]; self.m];
            let mut den = vec![vec![0i128; self.h]; self.m];
            let mut acc = vec![vec![0i128; self.d]; self.m];
            for t in scn.tasks() {
                let x = self.through(&state, scn, t);
                let scores = self.log2_rows(block_linear(l, op::A_SCORE), &x);
                let v = self.linear(block_linear(l, op::A_VALUE), &x, false);
                for m in 0..self.m {
                    for head in 0..self.h {
                        let r = head * dh..(head + 1) * dh;
                        let s = scores[m * self.h + head];
                        if s > mx[m][head] {
                            let c = exp2(s - mx[m][head]);
                            den[m][head] = rs(den[m][head] * c, 15) + (1 << 15);
                            for i in r {
                                acc[m][i] = rs(acc[m][i] * c, 15) + (v[i] << 15);
                            }
                            mx[m][head] = s;
                        } else {
                            let w = exp2(mx[m][head] - s);
                            den[m][head] += w;
                            for i in r {
                                acc[m][i] += w * v[i];
                            }
                        }
                    }
                }
            }
            let (mut keys, mut values) = (Vec::new(), Vec::new());
            for m in 0..self.m {
                let mut h = vec![0i128; self.d];
                for i in 0..self.d {
                    let dn = den[m][i / dh];
                    // round(acc · 2^8 / den), half up: floor((2·acc·2^8 + den) / (2·den))
                    let att = (2 * (acc[m][i] << 8) + dn).div_euclid(2 * dn);
                    let a = &blk.attn_a;
                    h[i] = self.sat(rs(
                        qi[m][i] * i128::from(a.mult_a) + att * i128::from(a.mult_b),
                        u32::from(a.shift),
                    ));
                }
                let u = self.linear(block_linear(l, op::A_FF1), &h, true);
                let summary = self.linear_res(block_linear(l, op::A_FF2), &u, &h);
                keys.push(self.linear(block_linear(l, op::B_KEY), &summary, false));
                values.push(self.linear(block_linear(l, op::B_VALUE), &summary, false));
            }
            state.push((keys, values));
        }
        state
    }

    fn masses(&self, logits: &[i128]) -> Vec<i128> {
        let mx = *logits.iter().max().unwrap();
        let w: Vec<i128> = logits.iter().map(|l| exp2(mx - l)).collect();
        let total: i128 = w.iter().sum();
        let recip = (1i128 << 46) / total;
        w.iter().map(|wk| rs(wk * recip, 30)).collect()
    }
}

fn scenario(n_tasks: usize, seed: u64) -> (Vec<Task>, World) {
    let p = ScenarioParams {
        tasks: n_tasks,
        ..ScenarioParams::preset(Preset::Small)
    };
    let d = generate(&p, Domain::Eval, seed, 0);
    (d.tasks, d.world)
}

fn compare<
    A: Activation,
    const D: usize,
    const M: usize,
    const H: usize,
    const F: usize,
    const G: usize,
>(
    blob: &[u8],
    tasks: &[Task],
    world: World,
    what: &str,
) {
    let scn = Scenario::new(tasks, world).unwrap();
    let mut q = QuantModel::<A, D, M, H, F, G>::from_bytes(blob).unwrap();
    q.prepare(&scn).unwrap();
    let body = serde_payload_bytes(blob).unwrap();
    let r = Reference::new(serde_payload(body).unwrap());
    let state = r.prepare(&scn);
    for (l, (keys, values)) in state.iter().enumerate() {
        let ck = q.state().keys(l).unwrap();
        let cv = q.state().values(l).unwrap();
        for m in 0..M {
            for i in 0..D {
                assert_eq!(
                    i128::from(ck[m][i].get()),
                    keys[m][i],
                    "{what}: key {l}/{m}/{i}"
                );
                assert_eq!(
                    i128::from(cv[m][i].get()),
                    values[m][i],
                    "{what}: value {l}/{m}/{i}"
                );
            }
        }
    }
    for (j, t) in tasks.iter().enumerate() {
        let x = r.through(&state, &scn, t);
        let u = r.linear(HEAD1, &x, true);
        let logits = r.logits(&u);
        let masses = r.masses(&logits);
        let tr = q.trace(&scn, j).unwrap();
        for k in 0..BINS {
            assert_eq!(
                i128::from(tr.logits[k]),
                logits[k],
                "{what}: task {j} logit {k}"
            );
            assert_eq!(
                i128::from(tr.masses[k]),
                masses[k],
                "{what}: task {j} mass {k}"
            );
        }
    }
}

#[test]
fn layer1_fast_path_equals_the_reference_on_the_committed_blobs() {
    let (t, w) = scenario(64, 3);
    compare::<i16, 8, 8, 2, 16, 16>(PAPER16, &t, w, "robot-w8a16");
    compare::<i8, 8, 8, 2, 16, 16>(PAPER8, &t, w, "robot-w8a8");
    let (t, w) = scenario(500, 4);
    compare::<i8, 4, 2, 2, 4, 4>(TINY, &t, w, "tiny, 500 tasks");
}

struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn range(&mut self, lo: i64, hi: i64) -> i64 {
        lo + (self.next() % (hi - lo + 1) as u64) as i64
    }
}

/// A random valid tiny-shape blob with extreme contents.
fn random_blob(r: &mut SplitMix, act_bits: u8) -> Vec<u8> {
    let body = serde_payload_bytes(TINY).unwrap().to_vec();
    let base: Payload<'_> = serde_payload(&body).unwrap();
    let amax: i64 = if act_bits == 8 { 127 } else { 32767 };
    let mut owned: Vec<Vec<u8>> = Vec::new();
    for id in 0..LINEARS {
        let spec = linear_spec(&base.shape, id).unwrap();
        let (o, i) = (spec.outputs, spec.inputs);
        let has_residual = spec.kind == Kind::Residual;
        let mut w = Vec::new();
        let mut b = Vec::new();
        let (mut m, mut s, mut res) = (Vec::new(), Vec::new(), Vec::new());
        let wide = r.next().is_multiple_of(4); // a quarter of the layers at the extremes
        for _ in 0..o {
            let row: Vec<i8> = (0..i)
                .map(|_| {
                    if wide {
                        [127i8, -127][r.next() as usize % 2]
                    } else {
                        r.range(-127, 127) as i8
                    }
                })
                .collect();
            // format 2: a row shift n in 1..=32 whose 2^(n−1) exceeds the pre-activation bound
            // Σ|w|·A_max + |b| (and A_max for a residual row); the bias takes the room left
            let wsum = row.iter().map(|v| i64::from(v.unsigned_abs())).sum::<i64>() * amax;
            let floor = wsum.max(if has_residual { amax } else { 0 });
            let n_min = (1..=32i64).find(|n| floor < 1 << (n - 1)).unwrap();
            let n = if wide {
                [n_min, 32][r.next() as usize % 2]
            } else {
                r.range(n_min.max(20), 32)
            };
            let room = (1i64 << (n - 1)) - 1 - wsum;
            let bias = if wide {
                [room, -room][r.next() as usize % 2]
            } else {
                r.range(-room / 1000, room / 1000)
            };
            w.extend(row.iter().map(|v| *v as u8));
            b.extend((bias as i32).to_le_bytes());
            let top = (1i64 << 31) - 1;
            let mult = if wide { top } else { r.range(1 << 20, top) } as u32;
            m.extend(mult.to_le_bytes());
            s.push(n as u8);
            if has_residual {
                res.extend((r.range(0, top) as u32).to_le_bytes());
            }
        }
        owned.push([w, b, m, s, res].concat());
    }
    let mut inducing = Vec::new();
    for _ in 0..LAYERS {
        let n = base.shape.inducing as usize * base.shape.dim as usize;
        let v: Vec<u8> = (0..n)
            .flat_map(|_| {
                let x = r.range(-amax, amax);
                if act_bits == 8 {
                    vec![(x as i8) as u8]
                } else {
                    (x as i16).to_le_bytes().to_vec()
                }
            })
            .collect();
        inducing.push(v);
    }
    let mut p = base;
    p.act_bits = act_bits;
    for (l, o) in p.linears.iter_mut().zip(&owned) {
        l.data = o;
    }
    for (b, v) in p.blocks.iter_mut().zip(&inducing) {
        b.inducing_q = v;
        let mut rq = || formica_core::fixed::Requant {
            mult: r.range(0, (1 << 24) - 1) as u32,
            shift: r.range(1, 40) as u8,
        };
        b.score_b = rq();
        for a in [&mut b.attn_a, &mut b.attn_b] {
            a.mult_a = r.range(0, (1 << 24) - 1) as u32;
            a.mult_b = r.range(0, (1 << 24) - 1) as u32;
            a.shift = r.range(1, 62) as u8;
        }
    }
    frame(&encode_payload(&p))
}

#[test]
fn layer1_fast_path_equals_the_reference_on_extreme_valid_blobs() {
    let mut r = SplitMix(42);
    let (t, w) = scenario(40, 5);
    for k in 0..300 {
        let bits = if k % 2 == 0 { 8 } else { 16 };
        let blob = random_blob(&mut r, bits);
        Blob::parse(&blob).unwrap_or_else(|e| panic!("random blob {k}: {e}"));
        if bits == 8 {
            compare::<i8, 4, 2, 2, 4, 4>(&blob, &t, w, &format!("random blob {k}"));
        } else {
            compare::<i16, 4, 2, 2, 4, 4>(&blob, &t, w, &format!("random blob {k}"));
        }
    }
}

// ---------------------------------------------------------------------------------------
// Layer 2: per-stage budgets against the float model.

/// Per-stage error budgets of the int8 path against the f64 float forward, for both
/// activation widths: for the activations and logits the largest |dequantised − float| over
/// every element of every task of the budget scenarios (two small, one large), relative to the
/// stage's largest |float| value; for the density the largest absolute error of a bin mass;
/// for the quantile Q(0.7) the largest |ln Q_int − ln Q_float|. Measured on the golden model
/// (docs/quantization.md has the figures): a half to two thirds of each budget. The seeded
/// model's densities are flat (largest bin mass ≈ 0.08), so its CDF is shallow and the
/// quantile is ill-conditioned: a density error of 0.002 per bin moves Q(0.7) by up to 1.3
/// bins (0.16 in ln units at W8A16); the decisions, not the quantile, are what parity checks.
pub const BUDGETS: [(&str, f64, f64); 7] = [
    ("x0 (embedding)", 0.01, 0.035),
    ("x1 (block 1 output)", 0.01, 0.035),
    ("x2 (block 2 output)", 0.015, 0.05),
    ("head.u", 0.025, 0.07),
    ("logits (natural units, / max |logit|)", 0.015, 0.04),
    ("density (absolute, per bin)", 0.003, 0.007),
    (
        "ln Q(q_h) (absolute: relative error of the quantile)",
        0.25,
        0.35,
    ),
];

fn budget(stage: usize, bits: u8) -> f64 {
    let (_, a16, a8) = BUDGETS[stage];
    if bits == 8 {
        a8
    } else {
        a16
    }
}

/// Largest |q − f| relative to max |f|, with the worst index.
fn rel_err(q: &[f64], f: &[f64]) -> (f64, usize, f64, f64) {
    let scale = f.iter().fold(0.0f64, |m, v| m.max(v.abs())).max(1e-12);
    let mut worst = (0.0, 0, 0.0, 0.0);
    for (i, (a, b)) in q.iter().zip(f).enumerate() {
        let e = (a - b).abs() / scale;
        if e > worst.0 {
            worst = (e, i, *a, *b);
        }
    }
    worst
}

fn stage_errors<A: Activation>(blob: &[u8], shape: &Shape, weights: &[f32]) -> Vec<f64> {
    let p = *Blob::parse(blob).unwrap().payload();
    let bits = A::BITS;
    let mut worst = vec![0.0f64; BUDGETS.len()];
    for (preset, idx) in [(Preset::Small, 0), (Preset::Small, 1), (Preset::Large, 0)] {
        let data = generate(&ScenarioParams::preset(preset), Domain::Eval, 21, idx);
        let scn = data.core().unwrap();
        let ft = float_trace(shape, weights, &scn);
        let mut q = QuantModel::<A, 8, 8, 2, 16, 16>::from_bytes(blob).unwrap();
        q.prepare(&scn).unwrap();
        let rule = QuantileRule::PAPER;
        let tensors = [X0, block_tensor(0, act::B_OUT), block_tensor(1, act::B_OUT)];
        let t_count = scn.len().min(256);
        let mut qs: Vec<Vec<f64>> = vec![Vec::new(); BUDGETS.len()];
        let mut fs: Vec<Vec<f64>> = vec![Vec::new(); BUDGETS.len()];
        for j in 0..t_count {
            let tr = q.trace(&scn, j).unwrap();
            for (s, (x, &t)) in tr.x.iter().zip(&tensors).enumerate() {
                let sc = f64::from(p.act_scale[t]);
                qs[s].extend(x.iter().map(|v| f64::from(v.get()) * sc));
                fs[s].extend_from_slice(&ft.tensors[t][j * 8..(j + 1) * 8]);
            }
            let sc = f64::from(p.act_scale[HEAD_U]);
            qs[3].extend(tr.head_u.iter().map(|v| f64::from(v.get()) * sc));
            fs[3].extend_from_slice(&ft.tensors[HEAD_U][j * 16..(j + 1) * 16]);
            // Q.12 log2 → natural units; logits are defined up to a constant per task
            let ql: Vec<f64> = tr
                .logits
                .iter()
                .map(|v| f64::from(*v) / 4096.0 * std::f64::consts::LN_2)
                .collect();
            let fl = &ft.logits[j * BINS..(j + 1) * BINS];
            let (mq, mf) = (
                ql.iter().copied().fold(f64::MIN, f64::max),
                fl.iter().copied().fold(f64::MIN, f64::max),
            );
            qs[4].extend(ql.iter().map(|v| v - mq));
            fs[4].extend(fl.iter().map(|v| v - mf));
            let fd = ft.density(j);
            let (e, k, a, b) = tr
                .masses
                .iter()
                .zip(&fd)
                .enumerate()
                .map(|(k, (m, f))| {
                    (
                        (f64::from(*m) / 65536.0 - f).abs(),
                        k,
                        f64::from(*m) / 65536.0,
                        *f,
                    )
                })
                .fold((0.0, 0, 0.0, 0.0), |w, x| if x.0 > w.0 { x } else { w });
            assert!(
                e <= budget(5, bits),
                "density, task {j} bin {k}: {a} vs {b} (tolerance {})",
                budget(5, bits)
            );
            worst[5] = worst[5].max(e);
            let mut d = [0.0f32; BINS];
            q.density(&scn, j, &mut d);
            let mut df = [0.0f32; BINS];
            for (o, v) in df.iter_mut().zip(&fd) {
                *o = *v as f32;
            }
            let (lq, lf) = (
                f64::from(quantile(&d, rule.level)).ln(),
                f64::from(quantile(&df, rule.level)).ln(),
            );
            let e = (lq - lf).abs();
            assert!(
                e <= budget(6, bits),
                "ln Q(q_h), task {j}: {lq} vs {lf} (tolerance {})",
                budget(6, bits)
            );
            worst[6] = worst[6].max(e);
        }
        for s in 0..5 {
            let (e, i, a, b) = rel_err(&qs[s], &fs[s]);
            assert!(
                e <= budget(s, bits),
                "{} ({bits}-bit, {preset:?} {idx}): index {i}: {a} vs {b}, rel. error {e:.4} > {}",
                BUDGETS[s].0,
                budget(s, bits)
            );
            worst[s] = worst[s].max(e);
        }
    }
    worst
}

#[test]
fn layer2_every_stage_within_its_budget() {
    // the golden blobs' float model: the seeded initialisation the generator uses
    let w = formica_host::cli::golden::seeded_weights(ROBOT_SHAPE, 7, 1.5).unwrap();
    let e16 = stage_errors::<i16>(PAPER16, &ROBOT_SHAPE, &w);
    let e8 = stage_errors::<i8>(PAPER8, &ROBOT_SHAPE, &w);
    for (s, (name, _, _)) in BUDGETS.iter().enumerate() {
        println!("{name}: W8A16 {:.5}, W8A8 {:.5}", e16[s], e8[s]);
    }
    // the wider activations are never worse at the output
    assert!(e16[5] <= e8[5] + 1e-4, "{e16:?} vs {e8:?}");
}

#[test]
fn same_seed_same_bytes() {
    let w = formica_host::cli::golden::seeded_weights(ROBOT_SHAPE, 9, 1.0).unwrap();
    let mut cfg = formica_host::export::ExportConfig::for_bits(16);
    cfg.calib.scenarios = 2;
    let a = formica_host::export::export_weights(&ROBOT_SHAPE, &w, BlobRule::PAPER, 1, &cfg)
        .unwrap()
        .0;
    let b = formica_host::export::export_weights(&ROBOT_SHAPE, &w, BlobRule::PAPER, 1, &cfg)
        .unwrap()
        .0;
    assert_eq!(a, b);
    cfg.calib.seed = 1;
    let c = formica_host::export::export_weights(&ROBOT_SHAPE, &w, BlobRule::PAPER, 1, &cfg)
        .unwrap()
        .0;
    assert_ne!(a, c, "another calibration seed gives other scales");
    assert_eq!(INPUTS, 5);
}
