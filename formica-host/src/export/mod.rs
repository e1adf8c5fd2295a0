//! `formica-host export`: a float checkpoint becomes the robot's quantised weight blob
//! (docs/quantization.md, docs/weights-format.md).
//!
//! Steps:
//! 1. calibrate activation ranges on `Domain::Calib` scenarios ([`crate::calibrate`]);
//! 2. scales: activation tensor t gets `s_t = headroom · max|t| / A_max` (A_max = 127 or
//!    32767), input feature i `s_i = input_headroom · max|φ_i| / A_max` (stored as the f32
//!    `1/s_i`, and `s_i` is then re-read from that f32 so the core and the exporter use the
//!    same scale); the inducing queries `W_q I + b_q` (constants) get their exact maximum;
//! 3. weights: symmetric int8 per output channel, `s_w[o] = max_i |W_oi| / 127`,
//!    `w_q = round(W / s_w)` (f64, half away from zero) — for the embedding, `W_oi · s_i`
//!    first, so each feature's scale is folded into the weights; biases
//!    `b_q = round(b / (s_in · s_w[o]))` as i32 (clamped to ±2^30, counted in the report);
//!    The `a.score` linears are derived here: `U_{m,h} = W_{k,h}ᵀ q_{I,m,h} / √(D/H)` (f64, from
//!    the float inducing queries), bias 0 (`formica_core::quant::layout` explains the fold);
//! 4. requantisation multipliers: every real ratio `m` (e.g. `s_in · s_w[o] / s_out`, with
//!    `log2 e · 2^12` for logits and scores, `/ √(D/H)` for the `MAB_b` scores) as a multiplier
//!    `M` and a shift `n` with `m ≈ M · 2^−n`: a linear row's ([`row_requant`]) with `M < 2^31`
//!    and the largest `n ≤ 32` (so `n = 32` for every ratio below ½; the core's check then
//!    bounds the row's pre-activations below 2^(n−1)), a block's ([`requant`]) with
//!    `2^23 ≤ M < 2^24` (relative error ≤ 2^−24); two-term requantisations take `n` from the
//!    larger ratio;
//! 5. the blob: a core [`Payload`] written with postcard, framed with magic, version and the
//!    payload's CRC-32, then read back with the core's own check.
//!
//! Everything is sequential and seeded: the same checkpoint, configuration and seed give the
//! same bytes.

pub mod calibrate;

use crate::calibrate::{calibrate, CalibConfig, Ranges};
use crate::checkpoint::{crc32, Checkpoint};
use crate::formica::DeployRule;
use formica_core::blob::{
    Blob, BlobError, Frame, Payload, Provenance, QBlock, QLinear, MAGIC, VERSION,
};
use formica_core::fixed::{
    Requant, Requant2, RowRequant, RowRequant2, ATT_FRAC, LOG2_FRAC, MULT_BITS, PROB_FRAC,
    ROW_MULT_BITS, ROW_SHIFT_MAX, SHIFT_MAX,
};
use formica_core::id_rule::IdCorrection;
use formica_core::model::{Shape, INPUTS, LAYERS};
use formica_core::quant::layout::{
    act, block_tensor, float_source, linear_name, linear_spec, tensor_name, Kind, ACT_TENSORS,
    BLOCK_LINEARS, EMBED, LINEARS,
};
use formica_core::quant::rule::BlobRule;
use formica_core::quantile::QuantileRule;
use std::path::Path;

/// Export settings.
#[derive(Debug, Clone, PartialEq)]
pub struct ExportConfig {
    /// Activation width: 8 or 16 bits.
    pub act_bits: u8,
    /// Calibration scenarios.
    pub calib: CalibConfig,
    /// Factor on the calibrated range of every activation tensor.
    pub headroom: f64,
    /// Factor on the calibrated range of every input feature.
    pub input_headroom: f64,
    /// A quantile rule to write instead of the checkpoint's deployment rule (`None`: the
    /// checkpoint's own, whichever kind).
    pub rule: Option<QuantileRule>,
    /// `formica-id`'s correction to write beside the rule (the blob's ID section,
    /// docs/weights-format.md; `None`: an anonymous blob). [`export_id_model`] sets it.
    pub id: Option<IdCorrection>,
}

impl ExportConfig {
    /// Defaults for a width: 16 scenarios of each preset, seed 0; headroom 2 (16-bit: a
    /// spare bit costs nothing) or 1.0 (8-bit: resolution matters more), input headroom 2
    /// or 1.25.
    pub fn for_bits(act_bits: u8) -> Self {
        let wide = act_bits > 8;
        Self {
            act_bits,
            calib: CalibConfig::default(),
            headroom: if wide { 2.0 } else { 1.0 },
            input_headroom: if wide { 2.0 } else { 1.25 },
            rule: None,
            id: None,
        }
    }

    /// Checks every setting: 8 or 16 activation bits, finite positive headrooms, at least one
    /// calibration scenario of at least one preset, a quantile rule with q_h in [0, 1] and a
    /// finite shift.
    ///
    /// # Errors
    /// [`ExportError::Config`] naming the setting (by its command-line option) and its value.
    pub fn validate(&self) -> Result<(), ExportError> {
        let bad = |s: String| Err(ExportError::Config(s));
        if self.act_bits != 8 && self.act_bits != 16 {
            return bad(format!("--act-bits must be 8 or 16, got {}", self.act_bits));
        }
        for (name, h) in [
            ("--headroom", self.headroom),
            ("--input-headroom", self.input_headroom),
        ] {
            if !(h.is_finite() && h > 0.0) {
                return bad(format!("{name} must be finite and > 0, got {h}"));
            }
        }
        if self.calib.scenarios == 0 || self.calib.presets.is_empty() {
            return bad(format!(
                "--calib-scenarios must be at least 1 (of at least one preset), got {}",
                self.calib.scenarios
            ));
        }
        if let Some(c) = self.id {
            if !c.is_valid() {
                return bad(format!("ID correction out of range: {c:?}"));
            }
        }
        if let Some(r) = self.rule {
            if !(0.0..=1.0).contains(&r.level) {
                return bad(format!("--rule-level must be in [0, 1], got {}", r.level));
            }
            if !r.shift.is_finite() {
                return bad(format!("--rule-shift must be finite, got {}", r.shift));
            }
        }
        Ok(())
    }
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// Reading the checkpoint or writing the blob.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The checkpoint is unusable.
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] crate::checkpoint::CheckpointError),
    /// The calibration scenarios were refused by the core.
    #[error("calibration: {0}")]
    Core(#[from] formica_core::Error),
    /// Settings out of range.
    #[error("invalid export settings: {0}")]
    Config(String),
    /// A ratio that no 24-bit multiplier and shift in 1..=62 represents.
    #[error("{what}: multiplier {value} cannot be represented")]
    Multiplier {
        /// Where.
        what: String,
        /// The real multiplier.
        value: f64,
    },
    /// The core refused the blob just written (a bug in the exporter).
    #[error("the core refuses the exported blob: {0}")]
    SelfCheck(BlobError),
    /// The `formica-id` model file is unusable.
    #[error("{0}")]
    IdModel(#[from] crate::ids::learn::IdModelError),
}

/// What an export did.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ExportReport {
    /// Activation width.
    pub act_bits: u8,
    /// Calibrated ranges.
    pub ranges: Ranges,
    /// Scale of each activation tensor, by name.
    pub scales: Vec<(String, f64)>,
    /// Scale of each input feature.
    pub input_scales: [f64; INPUTS],
    /// Biases clamped to ±2^30.
    pub clamped_biases: usize,
    /// Blob size in bytes.
    pub bytes: usize,
    /// Payload CRC-32.
    pub crc: u32,
}

/// The largest shift `n ≤ max_shift` (and ≥ 1) with `round(m · 2^n) < 2^bits`, and that
/// multiplier: the most precise representation of the real ratio `m` in that range.
fn multiplier(what: &str, m: f64, max_shift: u8, bits: u32) -> Result<(u32, u8), ExportError> {
    let bad = || ExportError::Multiplier {
        what: what.to_string(),
        value: m,
    };
    if !(m.is_finite() && m > 0.0) {
        return Err(bad());
    }
    let top = f64::from(1u32 << bits);
    (1..=max_shift)
        .rev()
        .find_map(|n| {
            let mult = (m * 2f64.powi(i32::from(n))).round();
            (mult < top).then_some((mult as u32, n))
        })
        .ok_or_else(bad)
}

/// `round(m · 2^shift)` if it is below 2^bits (the second ratio of a two-term
/// requantisation at the first one's shift).
fn at_shift(what: &str, m: f64, shift: u8, bits: u32) -> Result<u32, ExportError> {
    let v = (m * 2f64.powi(i32::from(shift))).round();
    if m.is_finite() && m >= 0.0 && v < f64::from(1u32 << bits) {
        Ok(v as u32)
    } else {
        Err(ExportError::Multiplier {
            what: what.to_string(),
            value: m,
        })
    }
}

/// A real multiplier as `M · 2^−n`, `M < 2^24`, `n ≤ 62` (the largest `n` that keeps `M`
/// below 2^24, so the most precise): a block's scalar requantisation.
///
/// # Errors
/// [`ExportError::Multiplier`] for non-finite, non-positive or too large values.
pub fn requant(what: &str, m: f64) -> Result<Requant, ExportError> {
    let (mult, shift) = multiplier(what, m, SHIFT_MAX, MULT_BITS)?;
    Ok(Requant { mult, shift })
}

/// Two ratios at a common shift (chosen for the larger one).
///
/// # Errors
/// As [`requant`].
pub fn requant2(what: &str, ma: f64, mb: f64) -> Result<Requant2, ExportError> {
    let r = requant(what, ma.max(mb))?;
    Ok(Requant2 {
        mult_a: at_shift(what, ma, r.shift, MULT_BITS)?,
        mult_b: at_shift(what, mb, r.shift, MULT_BITS)?,
        shift: r.shift,
    })
}

/// A linear row's ratio as `M · 2^−n` with `M < 2^31` and the largest `n ≤ 32` (blob format
/// 2, [`RowRequant`]): `n = 32` for every ratio below ½.
///
/// # Errors
/// [`ExportError::Multiplier`] for non-finite, non-positive or too large values (≥ 2^30).
pub fn row_requant(what: &str, m: f64) -> Result<RowRequant, ExportError> {
    let (mult, shift) = multiplier(what, m, ROW_SHIFT_MAX, ROW_MULT_BITS)?;
    Ok(RowRequant { mult, shift })
}

/// Two ratios of a residual row at a common shift (chosen for the larger one).
///
/// # Errors
/// As [`row_requant`].
pub fn row_requant2(what: &str, ma: f64, mb: f64) -> Result<RowRequant2, ExportError> {
    let r = row_requant(what, ma.max(mb))?;
    Ok(RowRequant2 {
        mult_a: at_shift(what, ma, r.shift, ROW_MULT_BITS)?,
        mult_b: at_shift(what, mb, r.shift, ROW_MULT_BITS)?,
        shift: r.shift,
    })
}

/// Owned bytes of one linear's sections.
#[derive(Debug, Clone, Default)]
struct LinearBytes {
    weight: Vec<u8>,
    bias: Vec<u8>,
    mult: Vec<u8>,
    shift: Vec<u8>,
    residual: Vec<u8>,
}

/// Everything the exporter derives before writing.
struct Quantised {
    scales: [f64; ACT_TENSORS],
    input_inv: [f32; INPUTS],
    input_scales: [f64; INPUTS],
    linears: Vec<LinearBytes>,
    inducing: Vec<Vec<u8>>,
    blocks: Vec<(Requant2, Requant, Requant2)>,
    clamped_biases: usize,
}

fn quantise(
    shape: &Shape,
    w: &[f32],
    ranges: &Ranges,
    cfg: &ExportConfig,
) -> Result<Quantised, ExportError> {
    let amax = if cfg.act_bits == 8 { 127.0 } else { 32767.0 };
    let (d, m, heads) = (
        shape.dim as usize,
        shape.inducing as usize,
        shape.heads as usize,
    );
    let layout = shape.layout();
    // inducing queries in f64 (constants of the blob)
    let inducing_q: Vec<Vec<f64>> = layout
        .isab
        .iter()
        .map(|isab| {
            let q = isab.a.query;
            (0..m)
                .flat_map(|row| {
                    let point = &w[isab.inducing + row * d..isab.inducing + (row + 1) * d];
                    (0..d).map(move |o| {
                        let wr = &w[q.weight + o * d..q.weight + (o + 1) * d];
                        f64::from(w[q.bias() + o])
                            + wr.iter()
                                .zip(point)
                                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                                .sum::<f64>()
                    })
                })
                .collect()
        })
        .collect();
    let mut scales = [0.0f64; ACT_TENSORS];
    for (t, s) in scales.iter_mut().enumerate() {
        let is_const = (0..LAYERS).any(|l| block_tensor(l, act::A_Q) == t);
        let range = if is_const {
            let l = (0..LAYERS)
                .find(|&l| block_tensor(l, act::A_Q) == t)
                .unwrap_or(0);
            inducing_q[l].iter().fold(0.0f64, |a, v| a.max(v.abs()))
        } else {
            ranges.act[t] * cfg.headroom
        };
        // an all-zero tensor still needs a usable positive scale
        *s = if range > 0.0 {
            range / amax
        } else {
            1.0 / amax
        };
    }
    let mut input_inv = [0.0f32; INPUTS];
    let mut input_scales = [0.0f64; INPUTS];
    for i in 0..INPUTS {
        let range = ranges.input[i] * cfg.input_headroom;
        let s = if range > 0.0 {
            range / amax
        } else {
            1.0 / amax
        };
        input_inv[i] = (1.0 / s) as f32;
        input_scales[i] = 1.0 / f64::from(input_inv[i]);
    }
    let log2e = std::f64::consts::LOG2_E;
    let q12 = f64::from(1u32 << LOG2_FRAC);
    let mut clamped_biases = 0usize;
    let mut linears = Vec::with_capacity(LINEARS);
    let dh_f = (d / heads) as f64;
    for id in 0..LINEARS {
        let Some(spec) = linear_spec(shape, id) else {
            return Err(ExportError::Config(format!("linear {id} missing")));
        };
        let name = linear_name(id);
        // the float rows and biases of this linear (module header, step 3)
        let (rows, biases): (Vec<Vec<f64>>, Vec<f64>) = match float_source(shape, id) {
            Some(src) => (
                (0..spec.outputs)
                    .map(|o| {
                        (0..spec.inputs)
                            .map(|i| {
                                let v = f64::from(w[src.weight + o * spec.inputs + i]);
                                if id == EMBED {
                                    v * input_scales[i]
                                } else {
                                    v
                                }
                            })
                            .collect()
                    })
                    .collect(),
                (0..spec.outputs)
                    .map(|o| f64::from(w[src.bias() + o]))
                    .collect(),
            ),
            None => {
                // a.score of block l: U_{m,h} = W_k,hᵀ q_I,m,h / √(D/H), bias 0 (layout.rs)
                let l = (id - 1) / BLOCK_LINEARS;
                let key = layout.isab[l].a.key;
                let dh = d / heads;
                let rows = (0..m * heads)
                    .map(|mh| {
                        let (row, h) = (mh / heads, mh % heads);
                        (0..d)
                            .map(|c| {
                                (h * dh..(h + 1) * dh)
                                    .map(|i| {
                                        inducing_q[l][row * d + i]
                                            * f64::from(w[key.weight + i * d + c])
                                    })
                                    .sum::<f64>()
                                    / dh_f.sqrt()
                            })
                            .collect()
                    })
                    .collect();
                (rows, vec![0.0; m * heads])
            }
        };
        let mut out = LinearBytes::default();
        for (o, (row, bias)) in rows.iter().zip(&biases).enumerate() {
            let s_in = match spec.input {
                Some(t) => scales[t],
                None => 1.0,
            };
            let wmax = row.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let s_w = if wmax > 0.0 { wmax / 127.0 } else { 1.0 };
            out.weight.extend(
                row.iter()
                    .map(|v| ((v / s_w).round().clamp(-127.0, 127.0) as i8) as u8),
            );
            let b = bias / (s_in * s_w);
            let limit = f64::from(1u32 << 30);
            if b.abs() > limit {
                clamped_biases += 1;
            }
            let bq = b.round().clamp(-limit, limit) as i32;
            out.bias.extend(bq.to_le_bytes());
            let acc_scale = s_in * s_w;
            let what = format!("{name} channel {o}");
            match spec.kind {
                Kind::Plain | Kind::Relu => {
                    let s_out = scales[spec.output.unwrap_or(0)];
                    let r = row_requant(&what, acc_scale / s_out)?;
                    out.mult.extend(r.mult.to_le_bytes());
                    out.shift.push(r.shift);
                }
                Kind::Residual => {
                    let s_out = scales[spec.output.unwrap_or(0)];
                    let s_res = scales[spec.residual.unwrap_or(0)];
                    let r = row_requant2(&what, acc_scale / s_out, s_res / s_out)?;
                    out.mult.extend(r.mult_a.to_le_bytes());
                    out.residual.extend(r.mult_b.to_le_bytes());
                    out.shift.push(r.shift);
                }
                Kind::Logits => {
                    let r = row_requant(&what, acc_scale * log2e * q12)?;
                    out.mult.extend(r.mult.to_le_bytes());
                    out.shift.push(r.shift);
                }
            }
        }
        linears.push(out);
    }
    let dh = (d / heads) as f64;
    let att = f64::from(1u32 << ATT_FRAC);
    let mut inducing = Vec::with_capacity(LAYERS);
    let mut blocks = Vec::with_capacity(LAYERS);
    for (l, q) in inducing_q.iter().enumerate() {
        let s = |k| scales[block_tensor(l, k)];
        let s_aq = s(act::A_Q);
        inducing.push(
            q.iter()
                .flat_map(|v| {
                    let x = (v / s_aq).round().clamp(-amax, amax) as i64;
                    if cfg.act_bits == 8 {
                        vec![(x as i8) as u8]
                    } else {
                        (x as i16).to_le_bytes().to_vec()
                    }
                })
                .collect(),
        );
        let name = |k: &str| format!("isab{l}.{k}");
        let attn_a = requant2(
            &name("a.attention"),
            s_aq / s(act::A_H),
            s(act::A_V) / att / s(act::A_H),
        )?;
        let score_b = requant(
            &name("b.score"),
            s(act::B_Q) * s(act::B_K) / dh.sqrt() * log2e * q12,
        )?;
        // p in Q0.15: the attention sum Σ p V is in units of s_V · 2^−15
        let attn_b = requant2(
            &name("b.attention"),
            s(act::B_Q) / s(act::B_H),
            s(act::B_V) / f64::from(1u32 << PROB_FRAC) / s(act::B_H),
        )?;
        blocks.push((attn_a, score_b, attn_b));
    }
    Ok(Quantised {
        scales,
        input_inv,
        input_scales,
        linears,
        inducing,
        blocks,
        clamped_biases,
    })
}

/// Exports float weights of `shape` with deployment `rule`, calibrating first.
///
/// # Errors
/// [`ExportError`] for bad settings, unrepresentable multipliers, or a blob the core refuses.
pub fn export_weights(
    shape: &Shape,
    weights: &[f32],
    rule: BlobRule,
    checkpoint_crc: u32,
    cfg: &ExportConfig,
) -> Result<(Vec<u8>, ExportReport), ExportError> {
    cfg.validate()?;
    if !rule.is_valid() {
        return Err(ExportError::Config(format!("deployment rule {rule:?}")));
    }
    if !shape.is_supported() || weights.len() != shape.params() {
        return Err(ExportError::Config(format!(
            "shape {shape:?} with {} weights",
            weights.len()
        )));
    }
    let ranges = calibrate(shape, weights, &cfg.calib)?;
    export_with_ranges(shape, weights, rule, checkpoint_crc, cfg, ranges)
}

/// As [`export_weights`] with given ranges (no calibration run).
///
/// # Errors
/// As [`export_weights`].
pub fn export_with_ranges(
    shape: &Shape,
    weights: &[f32],
    rule: BlobRule,
    checkpoint_crc: u32,
    cfg: &ExportConfig,
    ranges: Ranges,
) -> Result<(Vec<u8>, ExportReport), ExportError> {
    let q = quantise(shape, weights, &ranges, cfg)?;
    let mut act_scale = [0.0f32; ACT_TENSORS];
    for (a, s) in act_scale.iter_mut().zip(&q.scales) {
        *a = *s as f32;
    }
    let data: Vec<Vec<u8>> = q
        .linears
        .iter()
        .map(|b| [&b.weight[..], &b.bias, &b.mult, &b.shift, &b.residual].concat())
        .collect();
    let mut linears = [QLinear::default(); LINEARS];
    for (l, d) in linears.iter_mut().zip(&data) {
        *l = QLinear { data: d };
    }
    let mut blocks = [QBlock::default(); LAYERS];
    for ((b, iq), (aa, sb, ab)) in blocks.iter_mut().zip(&q.inducing).zip(&q.blocks) {
        *b = QBlock {
            inducing_q: iq,
            attn_a: *aa,
            score_b: *sb,
            attn_b: *ab,
        };
    }
    let payload = Payload {
        shape: *shape,
        act_bits: cfg.act_bits,
        rule,
        id: cfg.id.unwrap_or(formica_core::blob::NO_ID),
        input_inv_scale: q.input_inv,
        act_scale,
        linears,
        blocks,
        provenance: Provenance {
            checkpoint_crc,
            calib_seed: cfg.calib.seed,
            calib_scenarios: cfg.calib.scenarios,
        },
    };
    let bytes = encode(&payload);
    let blob = Blob::parse(&bytes).map_err(ExportError::SelfCheck)?;
    let report = ExportReport {
        act_bits: cfg.act_bits,
        scales: q
            .scales
            .iter()
            .enumerate()
            .map(|(t, s)| (tensor_name(t).to_string(), *s))
            .collect(),
        input_scales: q.input_scales,
        ranges,
        clamped_biases: q.clamped_biases,
        bytes: bytes.len(),
        crc: blob.crc(),
    };
    Ok((bytes, report))
}

/// The file bytes of a payload: postcard payload, then the postcard [`Frame`] around it.
pub fn encode(payload: &Payload<'_>) -> Vec<u8> {
    // postcard into a Vec cannot fail for these types (no maps, no unsized data)
    frame(&encode_payload(payload))
}

/// Frames payload bytes (magic, version, length, CRC-32): also used by tests that need a
/// blob whose payload was altered after encoding.
pub fn frame(body: &[u8]) -> Vec<u8> {
    let f = Frame {
        magic: MAGIC,
        version: VERSION,
        payload: body,
        crc: crc32(body).to_le_bytes(),
    };
    postcard::to_stdvec(&f).unwrap_or_default()
}

/// The payload bytes of a blob, decoded with postcard's own (serde) deserializer: the
/// reference the core's strict reader is tested against.
///
/// # Errors
/// postcard's decoding error.
pub fn serde_payload_bytes(blob: &[u8]) -> Result<&[u8], postcard::Error> {
    let f: Frame<'_> = postcard::from_bytes(blob)?;
    Ok(f.payload)
}

/// A payload decoded with postcard's serde deserializer (see [`serde_payload_bytes`]).
///
/// # Errors
/// postcard's decoding error.
pub fn serde_payload(body: &[u8]) -> Result<Payload<'_>, postcard::Error> {
    postcard::from_bytes(body)
}

/// A payload encoded with postcard (no frame).
pub fn encode_payload(payload: &Payload<'_>) -> Vec<u8> {
    postcard::to_stdvec(payload).unwrap_or_default()
}

/// The checkpoint's deployment rule as a blob rule (`None` for a rule the robot cannot run).
pub fn checkpoint_rule(ckpt: &Checkpoint) -> Option<BlobRule> {
    #[allow(unreachable_patterns)]
    match ckpt.config.deploy {
        DeployRule::Quantile(r) => Some(BlobRule::Quantile {
            level: r.level,
            shift: r.shift,
        }),
        DeployRule::Marginal { sigma, seed } => Some(BlobRule::Marginal { sigma, seed }),
        DeployRule::RandomisedMarginal { beta, seed } => {
            Some(BlobRule::RandomisedMarginal { beta, seed })
        }
        DeployRule::ScaledRandomisedMarginal {
            beta,
            robots,
            exponent,
            seed,
        } => Some(BlobRule::ScaledRandomisedMarginal {
            beta,
            robots,
            exponent,
            seed,
        }),
        _ => None,
    }
}

/// Exports a checkpoint with its deployment rule; `checkpoint_bytes` are the file's bytes
/// (their CRC-32 is recorded in the blob).
///
/// # Errors
/// As [`export_weights`].
pub fn export_checkpoint(
    ckpt: &Checkpoint,
    checkpoint_bytes: &[u8],
    cfg: &ExportConfig,
) -> Result<(Vec<u8>, ExportReport), ExportError> {
    ckpt.check()?;
    let quantile = cfg.rule.map(|r| BlobRule::Quantile {
        level: r.level,
        shift: r.shift,
    });
    let rule = quantile.or(checkpoint_rule(ckpt)).ok_or_else(|| {
        ExportError::Config(
            "this checkpoint deploys a rule the robot cannot run (give --rule-level and --rule-shift)"
                .into(),
        )
    })?;
    export_weights(
        &ckpt.shape,
        &ckpt.weights,
        rule,
        crc32(checkpoint_bytes),
        cfg,
    )
}

/// Exports a `formica-id` model ([`crate::ids::learn::IdModel`], `train --ids`): the
/// anonymous checkpoint inside it as [`export_checkpoint`] does, plus its correction in the
/// blob's ID section (docs/weights-format.md, "Rule"). `file_bytes` are the ID model file's
/// bytes (their CRC-32 is recorded). The anonymous part of the blob is byte-identical to the
/// export of the anonymous checkpoint alone except for the ID section and that CRC.
///
/// # Errors
/// As [`export_checkpoint`].
pub fn export_id_model(
    model: &crate::ids::learn::IdModel,
    file_bytes: &[u8],
    cfg: &ExportConfig,
) -> Result<(Vec<u8>, ExportReport), ExportError> {
    let cfg = ExportConfig {
        id: Some(model.correction),
        ..cfg.clone()
    };
    export_checkpoint(&model.base, file_bytes, &cfg)
}

/// Reads the checkpoint (or the `formica-id` model) at `model`, exports it and writes the
/// blob to `out`.
///
/// # Errors
/// As [`export_checkpoint`], and [`ExportError::Io`].
pub fn export_file(
    model: &Path,
    out: &Path,
    cfg: &ExportConfig,
) -> Result<ExportReport, ExportError> {
    let io = |path: &Path| {
        let path = path.display().to_string();
        move |source| ExportError::Io { path, source }
    };
    cfg.validate()?;
    let bytes = std::fs::read(model).map_err(io(model))?;
    let (blob, report) = if bytes.starts_with(&crate::ids::learn::MAGIC) {
        let m = crate::ids::learn::IdModel::from_bytes(&bytes)?;
        export_id_model(&m, &bytes, cfg)?
    } else {
        export_checkpoint(&Checkpoint::from_bytes(&bytes)?, &bytes, cfg)?
    };
    crate::atomic::write(out, &blob).map_err(io(out))?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn multipliers_are_24_bit_and_precise() {
        for m in [3.7e-5, 0.25, 0.6, 1.0, 3.0, 12345.678] {
            let r = requant("t", m).unwrap();
            assert!(r.is_valid(), "{m}: {r:?}");
            let back = f64::from(r.mult) * 2f64.powi(-i32::from(r.shift));
            assert!((back / m - 1.0).abs() < 2f64.powi(-23), "{m}: {back}");
            assert!(r.mult >= 1 << 23, "{m}: most precise shift");
        }
        // below 2^−38 the shift limit costs precision, but the value is still representable
        let tiny = requant("t", 1e-12).unwrap();
        assert_eq!(
            (tiny.shift, tiny.mult),
            (62, (1e-12 * 2f64.powi(62)).round() as u32)
        );
        assert!(requant("t", 0.0).is_err());
        assert!(requant("t", f64::NAN).is_err());
        assert!(requant("t", 1e12).is_err());
        let r2 = requant2("t", 0.5, 2.0).unwrap();
        assert_eq!(r2.mult_b, 4 * r2.mult_a); // 2.0 / 0.5
    }

    #[test]
    fn row_multipliers_take_the_largest_shift_up_to_32() {
        for m in [
            1e-9,
            3.7e-5,
            2f64.powi(-9),
            0.25,
            0.4999,
            0.6,
            1.0,
            3.0,
            12345.678,
        ] {
            let r = row_requant("t", m).unwrap();
            assert!(r.is_valid(), "{m}: {r:?}");
            // n = 32 below ½, else the largest n with M < 2^31 (so M ≥ 2^30)
            if m < 0.5 {
                assert_eq!(r.shift, 32, "{m}");
            } else {
                assert!(r.mult >= 1 << 30, "{m}: {r:?}");
            }
            // the multiplier is within ½ of m · 2^n
            let exact = m * 2f64.powi(i32::from(r.shift));
            assert!((f64::from(r.mult) - exact).abs() <= 0.5, "{m}: {r:?}");
        }
        assert!(row_requant("t", 0.0).is_err());
        assert!(row_requant("t", f64::INFINITY).is_err());
        assert!(row_requant("t", 2f64.powi(30)).is_err());
        let r2 = row_requant2("t", 0.25, 1.0).unwrap();
        assert_eq!((r2.shift, r2.mult_a, r2.mult_b), (30, 1 << 28, 1 << 30));
    }
}
