//! The learned bid-density model's float forward pass: a Set Transformer over the task set
//! (paper §3.4, Lee et al. 2019) whose per-task head gives the density of ONE competitor's
//! normalised bid on the 64-bin grid (SPEC.md §2–3). `docs/model.md` explains the choices.
//!
//! Architecture (shapes are const generics: width `D`, inducing points `M`, heads `H`,
//! feed-forward width `F`, head width `G`; [`LAYERS`] = 2 blocks, [`INPUTS`] = 5 features,
//! B = [`BINS`] = 64 logits):
//!
//! ```text
//! x_j  = W_e φ_j + b_e                                  φ_j: see [`features`]
//! ISAB_l(X) = MAB_b(X, MAB_a(I_l, X))                   l = 1, 2; I_l: M learned points
//! MAB(Q, K): q = W_q Q + b_q, k = W_k K + b_k, v = W_v K + b_v
//!            h = q + concat_h softmax(q_h k_hᵀ / √(D/H)) v_h      (no LayerNorm)
//!            out = h + W_2 relu(W_1 h + b_1) + b_2
//! logits_j = W_o2 relu(W_o1 z_j + b_o1) + b_o2,   ρ̂_j = softmax(logits_j)
//! ```
//!
//! Streaming, memory independent of T: [`Weights::prepare`] passes over the task list once
//! per block. Block 1's summary H_1 = MAB_a(I_1, X) is an attention of M queries over the T
//! tasks, accumulated with an online (running-max) softmax; block 2's H_2 = MAB_a(I_2, Z_1)
//! recomputes each task's Z_1 = MAB_b(X, H_1) on the fly. Only the keys and values of H_1
//! and H_2 are kept ([`State`]: 2 · 2 · M · D floats). [`Weights::density`] then recomputes
//! task j through both blocks and the head: O(M·D + D·F + D·G + G·B) per task. A model
//! built with an activation cache (`State`'s and [`FloatModel`]'s last const parameter `C`,
//! default 0) keeps each block's input of the first `C` tasks instead (`LAYERS · D` floats a
//! task, 64 bytes at the robot shape): one `MAB_b` fewer per task, the same floats.
//!
//! Cost at the robot shape [`ROBOT_SHAPE`] (D = 8, M = 8, H = 2, F = 16, G = 16): 3 392
//! parameters; `prepare` ≈ 0.9k multiply-adds per task, `density` ≈ 2.1k per task (T = 64:
//! ≈ 190k MACs for a whole decision).
//!
//! Weights are one flat `&[f32]` (any `S: AsRef<[f32]>`) laid out as [`Shape::layout`]
//! documents: tensors in the order embed, ISAB 1 (inducing, MAB_a q/k/v/ff1/ff2, MAB_b
//! q/k/v/ff1/ff2), ISAB 2 (same), head1, head2; every linear map is its weight, row-major
//! `[out][in]`, immediately followed by its bias `[out]`. The length is checked once in
//! [`Weights::new`]; after that nothing fails. Arithmetic is f32 through `libm` (`expf` as
//! [`crate::float::expf`], the same bits inlined).

use crate::decide::DensitySource;
use crate::error::{Error, Result};
use crate::float::{expf, expf_each};
use crate::grid::{Density, BINS};
use crate::problem::{Scenario, Task};

/// Number of per-task input features (see [`features`]).
pub const INPUTS: usize = 5;
/// Number of ISAB blocks.
pub const LAYERS: usize = 2;
/// Scale of the `1/ℓ` feature: `INV_ELL_SCALE / ℓ` is ≈ 1.05 at the small preset
/// (ℓ = 61.2) and ≈ 0.42 at the large one (ℓ = 153.1), instead of 0.016 and 0.0065.
pub const INV_ELL_SCALE: f32 = 64.0;
/// Scale of the `log N` feature: `LOG_N_SCALE · ln N` is 0.69 at N = 16, 1.39 at N = 256.
pub const LOG_N_SCALE: f32 = 0.25;

/// The paper's per-task features `[x/W, y/H, R/R̄, 1/ℓ, log N]`, the last two rescaled by
/// [`INV_ELL_SCALE`] and [`LOG_N_SCALE`] so that every feature is of order 1.
///
/// # Examples
/// ```
/// use formica_core::{model::features, Scenario, Task, World};
/// let tasks = [Task { x: 150.0, y: 50.0, reward: 6.0 }, Task { x: 0.0, y: 0.0, reward: 18.0 }];
/// let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
/// let scn = Scenario::new(&tasks, world)?;
/// let f = features(&scn, &tasks[0]);
/// assert_eq!(&f[..3], &[0.5, 0.25, 0.5]); // R̄ = 12
/// assert!((f[3] - 64.0 / 61.237_244).abs() < 1e-5 && (f[4] - 0.25 * 16f32.ln()).abs() < 1e-6);
/// # Ok::<(), formica_core::Error>(())
/// ```
pub fn features(scn: &Scenario<'_>, task: &Task) -> [f32; INPUTS] {
    let w = scn.world();
    [
        task.x / w.width,
        task.y / w.height,
        task.reward / scn.mean_reward(),
        INV_ELL_SCALE / scn.ell(),
        LOG_N_SCALE * libm::logf(w.robots as f32),
    ]
}

/// The model's shape as run-time values: what a checkpoint or blob records and what the
/// host's batched trainer runs on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Shape {
    /// Input features per task (must be [`INPUTS`]).
    pub inputs: u32,
    /// Model width D.
    pub dim: u32,
    /// Inducing points M per ISAB block.
    pub inducing: u32,
    /// Attention heads H (must divide D).
    pub heads: u32,
    /// Feed-forward width F inside each MAB.
    pub ff: u32,
    /// Hidden width G of the density head.
    pub head_hidden: u32,
    /// Output bins B (must be [`BINS`]).
    pub bins: u32,
    /// ISAB blocks (must be [`LAYERS`]).
    pub layers: u32,
}

/// Where one linear map `y = W x + b` sits in the flat weight vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinearLayout {
    /// Offset of W (`outputs × inputs`, row-major); b follows at `weight + outputs·inputs`.
    pub weight: usize,
    /// Input width.
    pub inputs: usize,
    /// Output width.
    pub outputs: usize,
}

impl LinearLayout {
    const fn at(offset: usize, inputs: usize, outputs: usize) -> Self {
        Self {
            weight: offset,
            inputs,
            outputs,
        }
    }
    /// Offset of the bias.
    pub const fn bias(&self) -> usize {
        self.weight + self.inputs * self.outputs
    }
    /// Offset just past the bias.
    pub const fn end(&self) -> usize {
        self.bias() + self.outputs
    }
}

/// The five linear maps of one multihead attention block (MAB).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct MabLayout {
    /// Query projection D → D.
    pub query: LinearLayout,
    /// Key projection D → D.
    pub key: LinearLayout,
    /// Value projection D → D.
    pub value: LinearLayout,
    /// Feed-forward D → F.
    pub ff1: LinearLayout,
    /// Feed-forward F → D.
    pub ff2: LinearLayout,
}

impl MabLayout {
    const fn at(offset: usize, d: usize, f: usize) -> Self {
        let query = LinearLayout::at(offset, d, d);
        let key = LinearLayout::at(query.end(), d, d);
        let value = LinearLayout::at(key.end(), d, d);
        let ff1 = LinearLayout::at(value.end(), d, f);
        let ff2 = LinearLayout::at(ff1.end(), f, d);
        Self {
            query,
            key,
            value,
            ff1,
            ff2,
        }
    }
    /// Offset just past the block.
    pub const fn end(&self) -> usize {
        self.ff2.end()
    }
}

/// One induced set attention block: `ISAB(X) = MAB_b(X, MAB_a(I, X))`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct IsabLayout {
    /// Offset of the inducing points I (`M × D`, row-major).
    pub inducing: usize,
    /// The block whose queries are the inducing points (keys: the tasks).
    pub a: MabLayout,
    /// The block whose queries are the tasks (keys: the summary `MAB_a(I, X)`).
    pub b: MabLayout,
}

/// Every tensor's offset in the flat weight vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Input embedding INPUTS → D.
    pub embed: LinearLayout,
    /// The ISAB blocks, in order.
    pub isab: [IsabLayout; LAYERS],
    /// Head D → G.
    pub head1: LinearLayout,
    /// Head G → B.
    pub head2: LinearLayout,
    /// Total parameter count.
    pub params: usize,
}

impl Shape {
    /// Whether this shape is one the model supports: [`INPUTS`] features, [`BINS`] bins,
    /// [`LAYERS`] blocks, all widths positive and H dividing D.
    pub const fn is_supported(&self) -> bool {
        self.inputs as usize == INPUTS
            && self.bins as usize == BINS
            && self.layers as usize == LAYERS
            && self.dim > 0
            && self.inducing > 0
            && self.heads > 0
            && self.ff > 0
            && self.head_hidden > 0
            && self.dim.is_multiple_of(self.heads)
    }

    /// The flat weight layout (see the module header for the order).
    pub const fn layout(&self) -> Layout {
        let (d, m, f, g, b) = (
            self.dim as usize,
            self.inducing as usize,
            self.ff as usize,
            self.head_hidden as usize,
            self.bins as usize,
        );
        let embed = LinearLayout::at(0, self.inputs as usize, d);
        let isab0 = Self::isab_at(embed.end(), m, d, f);
        let isab1 = Self::isab_at(isab0.b.end(), m, d, f);
        let head1 = LinearLayout::at(isab1.b.end(), d, g);
        let head2 = LinearLayout::at(head1.end(), g, b);
        Layout {
            embed,
            isab: [isab0, isab1],
            head1,
            head2,
            params: head2.end(),
        }
    }

    const fn isab_at(offset: usize, m: usize, d: usize, f: usize) -> IsabLayout {
        let a = MabLayout::at(offset + m * d, d, f);
        let b = MabLayout::at(a.end(), d, f);
        IsabLayout {
            inducing: offset,
            a,
            b,
        }
    }

    /// Total parameter count.
    pub const fn params(&self) -> usize {
        self.layout().params
    }
}

const _: () = assert!(LAYERS == 2, "Shape::layout spells out two ISAB blocks");

/// The shape robots run, the one the deployment types ([`RobotModel`],
/// `quant::RobotQuantModel`) are compiled for: D = 8, M = 8, H = 2, F = 16, G = 16
/// (3 392 parameters; docs/model.md, "Why this shape").
pub const ROBOT_SHAPE: Shape = Shape {
    inputs: INPUTS as u32,
    dim: 8,
    inducing: 8,
    heads: 2,
    ff: 16,
    head_hidden: 16,
    bins: BINS as u32,
    layers: LAYERS as u32,
};

const _: () = assert!(ROBOT_SHAPE.params() == 3_392);

/// Validated, immutable weights of a model of shape `<D, M, H, F, G>`. Cheap to share:
/// many cores can hold views of one flash array (`S = &[f32]`), the host an `Arc<[f32]>`.
#[derive(Debug, Clone)]
pub struct Weights<
    S,
    const D: usize,
    const M: usize,
    const H: usize,
    const F: usize,
    const G: usize,
> {
    data: S,
}

/// Per-core state left by [`Weights::prepare`]: the keys and values of each block's
/// inducing-point summary, `2 · LAYERS · M · D` floats, independent of T; and, for the first
/// `C` tasks, each block's input (the activation cache, `LAYERS · D` floats a task; 0: none).
/// With the cache, block l's pass starts from the cached input of block l − 1 and the density
/// from the cached input of the last block instead of recomputing the task from its
/// features: the same floats, computed once (tested), for one `MAB_b` fewer per task.
#[derive(Debug, Clone, PartialEq)]
pub struct State<const D: usize, const M: usize, const C: usize = 0> {
    keys: [[[f32; D]; M]; LAYERS],
    values: [[[f32; D]; M]; LAYERS],
    cache: [[[f32; D]; LAYERS]; C],
}

impl<const D: usize, const M: usize> State<D, M> {
    /// Zeroed state without a cache (a model used before `prepare` gives finite but
    /// meaningless densities).
    pub const fn new() -> Self {
        Self::with_cache()
    }
}

impl<const D: usize, const M: usize, const C: usize> State<D, M, C> {
    /// Zeroed state with an activation cache for the first `C` tasks.
    pub const fn with_cache() -> Self {
        Self {
            keys: [[[0.0; D]; M]; LAYERS],
            values: [[[0.0; D]; M]; LAYERS],
            cache: [[[0.0; D]; LAYERS]; C],
        }
    }
}

impl<const D: usize, const M: usize, const C: usize> Default for State<D, M, C> {
    fn default() -> Self {
        Self::with_cache()
    }
}

/// A borrowed linear map: `w` is `O × I` row-major, `b` has `O` entries.
#[derive(Clone, Copy)]
struct Lin<'a> {
    w: &'a [f32],
    b: &'a [f32],
}

impl Lin<'_> {
    /// `y = b + W x`; each output sums `b_o + w_o0 x_0 + w_o1 x_1 + …` left to right (the
    /// host's batched forward uses the same order, so both agree bit for bit here).
    #[inline]
    fn apply<const I: usize, const O: usize>(&self, x: &[f32; I], y: &mut [f32; O]) {
        for ((yo, row), b) in y.iter_mut().zip(self.w.chunks_exact(I)).zip(self.b) {
            *yo = row.iter().zip(x).fold(*b, |s, (w, x)| s + x * w);
        }
    }
}

#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y)
}

#[inline]
fn relu(x: &mut [f32]) {
    x.iter_mut().for_each(|v| *v = v.max(0.0));
}

/// Softmax in place: subtract the max, exponentiate, divide by the sum.
#[inline]
fn softmax(x: &mut [f32]) {
    let max = x.iter().fold(f32::NEG_INFINITY, |m, &v| m.max(v));
    x.iter_mut().for_each(|v| *v -= max);
    expf_each(x);
    let sum = x.iter().fold(0.0f32, |s, &v| s + v);
    if sum > 0.0 {
        let inv = 1.0 / sum;
        x.iter_mut().for_each(|v| *v *= inv);
    }
}

/// Head `h` of a D-vector: the chunk `[h·D/H, (h+1)·D/H)`.
#[inline]
fn head_of(v: &[f32], dh: usize, h: usize) -> &[f32] {
    v.chunks_exact(dh).nth(h).unwrap_or_default()
}

impl<
        S: AsRef<[f32]>,
        const D: usize,
        const M: usize,
        const H: usize,
        const F: usize,
        const G: usize,
    > Weights<S, D, M, H, F, G>
{
    /// The shape these const generics describe.
    pub const SHAPE: Shape = Shape {
        inputs: INPUTS as u32,
        dim: D as u32,
        inducing: M as u32,
        heads: H as u32,
        ff: F as u32,
        head_hidden: G as u32,
        bins: BINS as u32,
        layers: LAYERS as u32,
    };
    /// Where each tensor sits.
    pub const LAYOUT: Layout = Self::SHAPE.layout();
    /// Number of f32 weights expected.
    pub const PARAMS: usize = Self::LAYOUT.params;

    /// Checks the flat weights: exactly [`Self::PARAMS`] finite values.
    ///
    /// ```compile_fail
    /// // H must divide D.
    /// let w = [0.0f32; 10_000];
    /// let _ = formica_core::model::Weights::<_, 15, 8, 2, 32, 32>::new(&w[..]);
    /// ```
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for a wrong length or a non-finite weight.
    pub fn new(data: S) -> Result<Self> {
        const {
            assert!(
                D > 0 && M > 0 && H > 0 && F > 0 && G > 0 && D.is_multiple_of(H),
                "widths must be positive and H must divide D"
            )
        };
        let w = data.as_ref();
        if w.len() != Self::PARAMS || w.iter().any(|v| !v.is_finite()) {
            return Err(Error::InvalidParameter);
        }
        Ok(Self { data })
    }

    /// The flat weights.
    pub fn as_slice(&self) -> &[f32] {
        self.data.as_ref()
    }

    fn lin(&self, l: LinearLayout) -> Lin<'_> {
        let data = self.data.as_ref();
        Lin {
            w: data.get(l.weight..l.bias()).unwrap_or_default(),
            b: data.get(l.bias()..l.end()).unwrap_or_default(),
        }
    }

    fn embed(&self, scn: &Scenario<'_>, task: &Task) -> [f32; D] {
        let mut x = [0.0; D];
        self.lin(Self::LAYOUT.embed)
            .apply(&features(scn, task), &mut x);
        x
    }

    /// `out = h + W_2 relu(W_1 h + b_1) + b_2`.
    fn feed_forward(&self, mab: &MabLayout, h: &[f32; D]) -> [f32; D] {
        let mut u = [0.0; F];
        self.lin(mab.ff1).apply(h, &mut u);
        relu(&mut u);
        let mut out = [0.0; D];
        self.lin(mab.ff2).apply(&u, &mut out);
        for (o, hv) in out.iter_mut().zip(h) {
            *o += hv;
        }
        out
    }

    /// `MAB_b(x, H)` for one task vector `x` against the M keys and values of a summary.
    fn mab_task(
        &self,
        mab: &MabLayout,
        x: &[f32; D],
        keys: &[[f32; D]; M],
        values: &[[f32; D]; M],
    ) -> [f32; D] {
        let dh = D / H;
        let scale = 1.0 / libm::sqrtf(dh as f32);
        let mut q = [0.0; D];
        self.lin(mab.query).apply(x, &mut q);
        let mut att = [0.0; D];
        for (head, (qh, ah)) in q.chunks_exact(dh).zip(att.chunks_exact_mut(dh)).enumerate() {
            let mut p = [0.0f32; M];
            for (pm, k) in p.iter_mut().zip(keys) {
                *pm = dot(qh, head_of(k, dh, head)) * scale;
            }
            softmax(&mut p);
            for (pm, v) in p.iter().zip(values) {
                for (a, vv) in ah.iter_mut().zip(head_of(v, dh, head)) {
                    *a += pm * vv;
                }
            }
        }
        let mut h = [0.0; D];
        for ((hv, qv), av) in h.iter_mut().zip(&q).zip(&att) {
            *hv = qv + av;
        }
        self.feed_forward(mab, &h)
    }

    /// Task `j` (`task`) through the first `layer` blocks: block `layer − 1` of its input in
    /// the cache (written by `prepare`'s pass of that block), or recomputed from the task
    /// ([`Self::through`]). The same floats either way. `prepare` takes it for each block's
    /// input, the head for the last block's output.
    #[inline(always)]
    fn through_cached<const C: usize>(
        &self,
        state: &State<D, M, C>,
        layer: usize,
        scn: &Scenario<'_>,
        j: usize,
        task: &Task,
    ) -> [f32; D] {
        if let Some(prev) = layer.checked_sub(1) {
            let cached = state.cache.get(j).and_then(|c| c.get(prev));
            if let (Some(x), Some(isab), Some(k), Some(v)) = (
                cached,
                Self::LAYOUT.isab.get(prev),
                state.keys.get(prev),
                state.values.get(prev),
            ) {
                return self.mab_task(&isab.b, x, k, v);
            }
        }
        self.through(state, layer, scn, task)
    }

    /// Task `task` through the first `layers` blocks (0: the embedding only).
    fn through<const C: usize>(
        &self,
        state: &State<D, M, C>,
        layers: usize,
        scn: &Scenario<'_>,
        task: &Task,
    ) -> [f32; D] {
        let mut x = self.embed(scn, task);
        for ((isab, keys), values) in Self::LAYOUT
            .isab
            .iter()
            .zip(&state.keys)
            .zip(&state.values)
            .take(layers)
        {
            x = self.mab_task(&isab.b, &x, keys, values);
        }
        x
    }

    /// The set-level pass: streams the tasks through each block's inducing-point attention
    /// (online softmax over tasks) and stores the summaries' keys and values in `state`.
    /// O(T · (D² + M·D + D·F)) time, O(M·D) memory whatever T is.
    pub fn prepare<const C: usize>(&self, scn: &Scenario<'_>, state: &mut State<D, M, C>) {
        let dh = D / H;
        let scale = 1.0 / libm::sqrtf(dh as f32);
        for (layer, isab) in Self::LAYOUT.isab.iter().enumerate() {
            // Queries of the inducing points: W_q I + b_q.
            let mut qi = [[0.0f32; D]; M];
            let points = self
                .data
                .as_ref()
                .get(isab.inducing..isab.inducing + M * D)
                .unwrap_or_default();
            for (q, row) in qi.iter_mut().zip(points.chunks_exact(D)) {
                let point: [f32; D] = row.try_into().unwrap_or([0.0; D]);
                self.lin(isab.a.query).apply(&point, q);
            }
            // Online softmax over the tasks, per (inducing point, head): running max `mx`,
            // running denominator `den`, running weighted sum of values `acc`.
            let mut mx = [[f32::NEG_INFINITY; H]; M];
            let mut den = [[0.0f32; H]; M];
            let mut acc = [[0.0f32; D]; M];
            for (j, task) in scn.tasks().iter().enumerate() {
                let x = self.through_cached(state, layer, scn, j, task);
                if let Some(c) = state.cache.get_mut(j).and_then(|c| c.get_mut(layer)) {
                    *c = x;
                }
                let (mut k, mut v) = ([0.0; D], [0.0; D]);
                self.lin(isab.a.key).apply(&x, &mut k);
                self.lin(isab.a.value).apply(&x, &mut v);
                for (((q, mxm), denm), accm) in qi
                    .iter()
                    .zip(mx.iter_mut())
                    .zip(den.iter_mut())
                    .zip(acc.iter_mut())
                {
                    let heads = q
                        .chunks_exact(dh)
                        .zip(k.chunks_exact(dh))
                        .zip(v.chunks_exact(dh))
                        .zip(accm.chunks_exact_mut(dh))
                        .zip(mxm.iter_mut().zip(denm.iter_mut()));
                    for ((((qh, kh), vh), ah), (m, dn)) in heads {
                        let s = dot(qh, kh) * scale;
                        if s > *m {
                            let c = expf(*m - s);
                            *dn = *dn * c + 1.0;
                            for (a, vv) in ah.iter_mut().zip(vh) {
                                *a = *a * c + vv;
                            }
                            *m = s;
                        } else {
                            let w = expf(s - *m);
                            *dn += w;
                            for (a, vv) in ah.iter_mut().zip(vh) {
                                *a += w * vv;
                            }
                        }
                    }
                }
            }
            // H_l = FF(q_I + attention); then the keys and values MAB_b will attend to.
            let (mut keys, mut values) = ([[0.0f32; D]; M], [[0.0f32; D]; M]);
            for ((((q, accm), denm), key), value) in qi
                .iter()
                .zip(&acc)
                .zip(&den)
                .zip(keys.iter_mut())
                .zip(values.iter_mut())
            {
                let mut h = [0.0f32; D];
                for (((hh, qh), ah), dn) in h
                    .chunks_exact_mut(dh)
                    .zip(q.chunks_exact(dh))
                    .zip(accm.chunks_exact(dh))
                    .zip(denm)
                {
                    let inv = if *dn > 0.0 { 1.0 / dn } else { 0.0 };
                    for ((hv, qv), av) in hh.iter_mut().zip(qh).zip(ah) {
                        *hv = qv + av * inv;
                    }
                }
                let summary = self.feed_forward(&isab.a, &h);
                self.lin(isab.b.key).apply(&summary, key);
                self.lin(isab.b.value).apply(&summary, value);
            }
            if let (Some(k), Some(v)) = (state.keys.get_mut(layer), state.values.get_mut(layer)) {
                *k = keys;
                *v = values;
            }
        }
    }

    /// The B logits of task `j` (all zeros for `j` out of range). Needs [`Self::prepare`]
    /// on the same scenario first.
    pub fn logits<const C: usize>(
        &self,
        state: &State<D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
        out: &mut [f32; BINS],
    ) {
        match self.head_hidden(state, scn, j) {
            Some(a) => self.lin(Self::LAYOUT.head2).apply(&a, out),
            None => *out = [0.0; BINS],
        }
    }

    /// The density head's hidden layer `relu(W_o1 z_j + b_o1)` of task `j` (`None` out of
    /// range).
    #[inline]
    fn head_hidden<const C: usize>(
        &self,
        state: &State<D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
    ) -> Option<[f32; G]> {
        let task = scn.tasks().get(j)?;
        let z = self.through_cached(state, LAYERS, scn, j, task);
        let mut a = [0.0f32; G];
        self.lin(Self::LAYOUT.head1).apply(&z, &mut a);
        relu(&mut a);
        Some(a)
    }

    /// The head's output layer transposed, `[g][bin]` (see [`FloatModel`]).
    fn head_columns(&self) -> [[f32; BINS]; G] {
        let l = self.lin(Self::LAYOUT.head2);
        let mut t = [[0.0f32; BINS]; G];
        for (bin, row) in l.w.chunks_exact(G).enumerate() {
            for (col, &w) in t.iter_mut().zip(row) {
                if let Some(c) = col.get_mut(bin) {
                    *c = w;
                }
            }
        }
        t
    }

    /// The predicted density ρ̂_j = softmax(logits_j) (all zeros for `j` out of range).
    pub fn density<const C: usize>(
        &self,
        state: &State<D, M, C>,
        scn: &Scenario<'_>,
        j: usize,
        out: &mut Density,
    ) {
        self.logits(state, scn, j, out);
        if j < scn.len() {
            softmax(out);
        }
    }
}

/// A per-core model: shared immutable [`Weights`] plus this core's own [`State`] (with an
/// activation cache for the first `C` tasks; 0: none). It is a [`DensitySource`], so
/// `DensityCompetition { source: model, rule }` is a `CompetitionModel`.
///
/// It also keeps the head's output layer transposed (`G · B` floats, 4 KiB at the robot
/// shape), made once with the model: bin by bin each logit is the same sum in the same order
/// as [`Weights::logits`] (`b + w_0 a_0 + w_1 a_1 + …`, the same bits, tested), but the
/// inner loop runs over adjacent bins, which a host vectorises four or eight at a time
/// (x86-64 callgrind: 0.07 M fewer instructions per T = 64 decision).
#[derive(Debug, Clone)]
pub struct FloatModel<
    S,
    const D: usize,
    const M: usize,
    const H: usize,
    const F: usize,
    const G: usize,
    const C: usize = 0,
> {
    weights: Weights<S, D, M, H, F, G>,
    state: State<D, M, C>,
    head_columns: [[f32; BINS]; G],
}

/// The model robots run (see [`ROBOT_SHAPE`]), with an activation cache for the first `C`
/// tasks ([`State`]; 0: none).
pub type RobotModel<S, const C: usize = 0> = FloatModel<
    S,
    { ROBOT_SHAPE.dim as usize },
    { ROBOT_SHAPE.inducing as usize },
    { ROBOT_SHAPE.heads as usize },
    { ROBOT_SHAPE.ff as usize },
    { ROBOT_SHAPE.head_hidden as usize },
    C,
>;
/// Weights of the model robots run.
pub type RobotWeights<S> = Weights<
    S,
    { ROBOT_SHAPE.dim as usize },
    { ROBOT_SHAPE.inducing as usize },
    { ROBOT_SHAPE.heads as usize },
    { ROBOT_SHAPE.ff as usize },
    { ROBOT_SHAPE.head_hidden as usize },
>;

impl<
        S: AsRef<[f32]>,
        const D: usize,
        const M: usize,
        const H: usize,
        const F: usize,
        const G: usize,
    > FloatModel<S, D, M, H, F, G>
{
    /// A model with fresh (zeroed) state and no activation cache.
    pub fn new(weights: Weights<S, D, M, H, F, G>) -> Self {
        Self::with_cache(weights)
    }
}

impl<
        S: AsRef<[f32]>,
        const D: usize,
        const M: usize,
        const H: usize,
        const F: usize,
        const G: usize,
        const C: usize,
    > FloatModel<S, D, M, H, F, G, C>
{
    /// A model with fresh (zeroed) state and an activation cache for the first `C` tasks
    /// ([`State`]).
    pub fn with_cache(weights: Weights<S, D, M, H, F, G>) -> Self {
        Self {
            head_columns: weights.head_columns(),
            weights,
            state: State::with_cache(),
        }
    }

    /// The weights.
    pub fn weights(&self) -> &Weights<S, D, M, H, F, G> {
        &self.weights
    }

    /// The state of the last [`DensitySource::prepare`].
    pub fn state(&self) -> &State<D, M, C> {
        &self.state
    }

    /// The logits of task `j`: [`Weights::logits`] bit for bit, by the transposed output
    /// layer.
    pub fn logits(&self, scn: &Scenario<'_>, j: usize, out: &mut [f32; BINS]) {
        let Some(a) = self.weights.head_hidden(&self.state, scn, j) else {
            *out = [0.0; BINS];
            return;
        };
        let bias = self
            .weights
            .lin(Weights::<S, D, M, H, F, G>::LAYOUT.head2)
            .b;
        for (o, &b) in out.iter_mut().zip(bias) {
            *o = b;
        }
        for (&x, col) in a.iter().zip(&self.head_columns) {
            for (o, &w) in out.iter_mut().zip(col) {
                *o += x * w;
            }
        }
    }
}

impl<
        S: AsRef<[f32]>,
        const D: usize,
        const M: usize,
        const H: usize,
        const F: usize,
        const G: usize,
        const C: usize,
    > DensitySource for FloatModel<S, D, M, H, F, G, C>
{
    fn prepare(&mut self, scn: &Scenario<'_>) -> Result<()> {
        self.weights.prepare(scn, &mut self.state);
        Ok(())
    }
    fn density(&self, scn: &Scenario<'_>, j: usize, out: &mut Density) {
        self.logits(scn, j, out);
        if j < scn.len() {
            softmax(out);
        }
    }
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)]
mod tests {
    extern crate std;
    use super::*;
    use crate::{quantile::QuantileRule, DensityCompetition, World};
    use std::vec::Vec;

    fn pseudo_weights(n: usize, seed: u32) -> Vec<f32> {
        // A small LCG: deterministic weights in [-0.4, 0.4].
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                ((s >> 8) as f32 / (1u32 << 24) as f32 - 0.5) * 0.8
            })
            .collect()
    }

    fn tasks(n: usize) -> Vec<Task> {
        (0..n)
            .map(|i| Task {
                x: (i * 37 % 300) as f32,
                y: (i * 53 % 200) as f32,
                reward: 6.0 + (i % 7) as f32 * 3.0,
            })
            .collect()
    }

    const WORLD: World = World {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };

    #[test]
    fn layout_is_contiguous_and_counts_the_robot_shape() {
        let l = ROBOT_SHAPE.layout();
        assert_eq!(l.embed.weight, 0);
        assert_eq!(l.isab[0].inducing, l.embed.end());
        assert_eq!(l.isab[0].a.query.weight, l.isab[0].inducing + 8 * 8);
        assert_eq!(l.isab[1].inducing, l.isab[0].b.end());
        assert_eq!(l.head1.weight, l.isab[1].b.end());
        // embed 48 + 2 · (inducing 64 + 2 · MAB 496) + head 144 + 1088
        assert_eq!(l.params, 48 + 2 * (64 + 2 * 496) + 144 + 1088);
        assert!(ROBOT_SHAPE.is_supported());
        assert!(!Shape {
            heads: 3,
            ..ROBOT_SHAPE
        }
        .is_supported());
    }

    #[test]
    fn rejects_wrong_length_and_non_finite() {
        let mut w = pseudo_weights(RobotWeights::<&[f32]>::PARAMS, 1);
        assert!(RobotWeights::new(&w[..w.len() - 1]).is_err());
        w[7] = f32::NAN;
        assert_eq!(
            RobotWeights::new(&w[..]).err(),
            Some(Error::InvalidParameter)
        );
    }

    /// The activation cache changes nothing: every density and the state are the same bits
    /// with no cache, a cache for some of the tasks and one for all of them, and a cached
    /// model re-prepared on a smaller set does not read the larger set's entries. The
    /// model's transposed output layer gives the weights' row-major densities bit for bit.
    #[test]
    fn activation_cache_gives_the_same_bits() {
        fn densities<const C: usize>(w: &[f32], t: &[Task]) -> (Vec<u32>, State<8, 8>) {
            let mut model = RobotModel::<_, C>::with_cache(RobotWeights::new(w).unwrap());
            let mut out = Vec::new();
            // a larger set first, so that stale cache entries exist when the real one runs
            let big = tasks(t.len() + 13);
            let scn_big = Scenario::new(&big, WORLD).unwrap();
            model.prepare(&scn_big).unwrap();
            let scn = Scenario::new(t, WORLD).unwrap();
            model.prepare(&scn).unwrap();
            for j in 0..=t.len() {
                let mut d = [0.0; BINS];
                model.density(&scn, j, &mut d);
                out.extend(d.iter().map(|v| v.to_bits()));
                // the model's transposed head against the weights' row-major one
                let mut rows = [0.0; BINS];
                model.weights().density(model.state(), &scn, j, &mut rows);
                assert_eq!(d.map(f32::to_bits), rows.map(f32::to_bits), "task {j}");
            }
            let st = model.state();
            (
                out,
                State {
                    keys: st.keys,
                    values: st.values,
                    cache: [],
                },
            )
        }
        let w = pseudo_weights(RobotWeights::<&[f32]>::PARAMS, 5);
        let t: Vec<Task> = tasks(47).into_iter().rev().collect();
        let none = densities::<0>(&w, &t);
        assert_eq!(none, densities::<1>(&w, &t));
        assert_eq!(none, densities::<20>(&w, &t));
        assert_eq!(none, densities::<47>(&w, &t));
        assert_eq!(none, densities::<64>(&w, &t));
    }

    #[test]
    fn densities_sum_to_one_and_depend_on_the_set() {
        let w = pseudo_weights(RobotWeights::<&[f32]>::PARAMS, 2);
        let mut model = RobotModel::new(RobotWeights::new(&w[..]).unwrap());
        let t = tasks(40);
        let scn = Scenario::new(&t, WORLD).unwrap();
        model.prepare(&scn).unwrap();
        let mut d = [0.0; BINS];
        model.density(&scn, 3, &mut d);
        assert!((d.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        assert!(d.iter().all(|m| *m > 0.0));
        // Out of range: zeros, no panic.
        let mut z = [1.0; BINS];
        model.density(&scn, 40, &mut z);
        assert!(z.iter().all(|m| *m == 0.0));
        // The same task in a different set gets a different density (the set matters).
        let scn2 = Scenario::new(&t[..20], WORLD).unwrap();
        let mut model2 = model.clone();
        model2.prepare(&scn2).unwrap();
        let mut d2 = [0.0; BINS];
        model2.density(&scn2, 3, &mut d2);
        assert!(d.iter().zip(&d2).any(|(a, b)| (a - b).abs() > 1e-6));
    }

    #[test]
    fn online_softmax_matches_two_pass_reference() {
        // Block 1's summary from prepare vs a direct two-pass softmax over all tasks.
        type W<'a> = Weights<&'a [f32], 4, 3, 2, 6, 5>;
        let w = pseudo_weights(W::PARAMS, 3);
        let weights = W::new(&w[..]).unwrap();
        let t = tasks(50);
        let scn = Scenario::new(&t, WORLD).unwrap();
        let mut state = State::new();
        weights.prepare(&scn, &mut state);
        let isab = W::LAYOUT.isab[0];
        let xs: Vec<[f32; 4]> = t.iter().map(|task| weights.embed(&scn, task)).collect();
        let ks: Vec<[f32; 4]> = xs
            .iter()
            .map(|x| {
                let mut k = [0.0; 4];
                weights.lin(isab.a.key).apply(x, &mut k);
                k
            })
            .collect();
        let vs: Vec<[f32; 4]> = xs
            .iter()
            .map(|x| {
                let mut v = [0.0; 4];
                weights.lin(isab.a.value).apply(x, &mut v);
                v
            })
            .collect();
        for m in 0..3 {
            let point: [f32; 4] = w[isab.inducing + 4 * m..isab.inducing + 4 * m + 4]
                .try_into()
                .unwrap();
            let mut q = [0.0; 4];
            weights.lin(isab.a.query).apply(&point, &mut q);
            let mut h = q;
            for head in 0..2 {
                let mut s: Vec<f32> = ks
                    .iter()
                    .map(|k| {
                        dot(&q[2 * head..2 * head + 2], &k[2 * head..2 * head + 2]) / 2f32.sqrt()
                    })
                    .collect();
                softmax(&mut s);
                for c in 0..2 {
                    h[2 * head + c] += s
                        .iter()
                        .zip(&vs)
                        .map(|(p, v)| p * v[2 * head + c])
                        .sum::<f32>();
                }
            }
            let summary = weights.feed_forward(&isab.a, &h);
            let mut key = [0.0; 4];
            weights.lin(isab.b.key).apply(&summary, &mut key);
            for c in 0..4 {
                assert!(
                    (key[c] - state.keys[0][m][c]).abs() < 1e-5,
                    "m {m} c {c}: {} vs {}",
                    key[c],
                    state.keys[0][m][c]
                );
            }
        }
    }

    #[test]
    fn is_a_competition_model() {
        let w = pseudo_weights(RobotWeights::<&[f32]>::PARAMS, 4);
        let model = RobotModel::new(RobotWeights::new(&w[..]).unwrap());
        let mut comp = DensityCompetition {
            source: model,
            rule: QuantileRule::PAPER,
        };
        let t = tasks(10);
        let scn = Scenario::new(&t, WORLD).unwrap();
        let me = crate::Robot {
            x: 10.0,
            y: 10.0,
            capacity: 0.5,
        };
        let (mut scratch, mut out) = (crate::Scratch::<16>::new(), crate::Choice::<16>::new());
        crate::decide(&scn, &me, &mut comp, &mut scratch, &mut out).unwrap();
        assert!(scratch.values().iter().all(|v| v.is_finite() && *v >= 0.0));
    }
}
