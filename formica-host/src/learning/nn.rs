//! The host's batched copy of the Set Transformer density model of `formica_core::model`
//! (paper §3.4): forward over all T tasks at once with every intermediate cached, and a
//! hand-written reverse-mode backward for this fixed architecture (docs/model.md,
//! docs/training.md).
//!
//! Same flat weight layout as the core ([`formica_core::model::Shape::layout`]), so a
//! checkpoint's weights feed the core unchanged. Generic over [`Real`]: the trainer runs in
//! f32, the gradient checks ([`crate::gradcheck`]) in f64. The shape is a run-time value here,
//! so tests can use tiny models.
//!
//! Differences from the core's streaming forward: the inducing-point attention is a batch
//! softmax over the T tasks instead of an online one, and `exp` is the platform's; every
//! linear map, the per-task attention and the head sum in the same order as the core. The
//! parity test bounds the difference (docs/model.md).
//!
//! Cost per step at T = 64 and the robot shape: ≈ 0.2 M multiply-adds forward, ≈ 0.4 M backward.
//!
//! With an activation grid ([`Workspace::set_grid`]) the forward rounds the features and
//! every activation tensor to the 8-bit blob's grid where the quantised model stores them,
//! and the backward passes gradients through the rounding unchanged (a straight-through
//! estimator): the trainer's int8 repair (docs/training.md, "int8 parity per seed").

use crate::calibrate::Rounding;
use formica_core::model::{Layout, LinearLayout, MabLayout, Shape, LAYERS};
use formica_core::quant::layout::{act, block_tensor, HEAD_U, X0};
use rand::Rng;
use std::fmt::Debug;
use std::iter::Sum;
use std::ops::{Add, AddAssign, Div, Mul, MulAssign, Neg, Sub, SubAssign};

/// The scalar type of the host model: f32 for training, f64 for gradient checks.
pub trait Real:
    Copy
    + Default
    + PartialOrd
    + Debug
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + Sum
{
    /// 0.
    const ZERO: Self;
    /// 1.
    const ONE: Self;
    /// From f64 (rounding for f32).
    fn from_f64(v: f64) -> Self;
    /// From f32 (exact).
    fn from_f32(v: f32) -> Self;
    /// To f64 (exact).
    fn to_f64(self) -> f64;
    /// To f32 (rounding for f64).
    fn to_f32(self) -> f32;
    /// e^x.
    fn exp(self) -> Self;
    /// ln x.
    fn ln(self) -> Self;
    /// ln(1 + x).
    fn ln_1p(self) -> Self;
    /// √x.
    fn sqrt(self) -> Self;
    /// Larger of two (NaN-ignoring, as `f32::max`).
    fn max(self, o: Self) -> Self;
    /// Smaller of two.
    fn min(self, o: Self) -> Self;
}

macro_rules! impl_real {
    ($t:ty) => {
        impl Real for $t {
            const ZERO: Self = 0.0;
            const ONE: Self = 1.0;
            #[inline]
            fn from_f64(v: f64) -> Self {
                v as $t
            }
            #[inline]
            fn from_f32(v: f32) -> Self {
                v as $t
            }
            #[inline]
            fn to_f64(self) -> f64 {
                self as f64
            }
            #[inline]
            fn to_f32(self) -> f32 {
                self as f32
            }
            #[inline]
            fn exp(self) -> Self {
                <$t>::exp(self)
            }
            #[inline]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline]
            fn ln_1p(self) -> Self {
                <$t>::ln_1p(self)
            }
            #[inline]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline]
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
            #[inline]
            fn min(self, o: Self) -> Self {
                <$t>::min(self, o)
            }
        }
    };
}
impl_real!(f32);
impl_real!(f64);

/// Errors of the host model.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum NnError {
    /// The shape is not one the model supports (see `Shape::is_supported`).
    #[error("unsupported model shape {0:?}")]
    UnsupportedShape(Shape),
}

/// One named tensor of the flat parameter vector (for reports and gradient checks).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NamedTensor {
    /// Path-like name, e.g. `isab1.a.query.weight`.
    pub name: String,
    /// Offset in the flat vector.
    pub offset: usize,
    /// Number of entries.
    pub len: usize,
}

/// The batched model: a shape and its layout (weights live outside, in a flat slice).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Net {
    shape: Shape,
    layout: Layout,
}

/// Intermediates of one MAB over `nq` queries and `nk` keys.
#[derive(Debug, Clone, Default)]
struct MabCache<R> {
    nq: usize,
    nk: usize,
    q: Vec<R>,
    k: Vec<R>,
    v: Vec<R>,
    /// Attention probabilities, `heads × nq × nk`.
    p: Vec<R>,
    h: Vec<R>,
    /// FF pre-activation, `nq × F`.
    pre: Vec<R>,
    /// relu(pre).
    u: Vec<R>,
    out: Vec<R>,
}

/// The quantised model's tensor indices of one MAB's intermediates
/// (`formica_core::quant::layout::act`).
#[derive(Debug, Clone, Copy)]
struct MabTensors {
    q: usize,
    k: usize,
    v: usize,
    h: usize,
    u: usize,
    out: usize,
}

impl MabTensors {
    fn of(layer: usize, a: bool) -> Self {
        let t = |k| block_tensor(layer, k);
        if a {
            Self {
                q: t(act::A_Q),
                k: t(act::A_K),
                v: t(act::A_V),
                h: t(act::A_H),
                u: t(act::A_U),
                out: t(act::A_OUT),
            }
        } else {
            Self {
                q: t(act::B_Q),
                k: t(act::B_K),
                v: t(act::B_V),
                h: t(act::B_H),
                u: t(act::B_U),
                out: t(act::B_OUT),
            }
        }
    }
}

/// Backward scratch for one MAB (reused by every block).
#[derive(Debug, Clone, Default)]
struct MabGrad<R> {
    dq: Vec<R>,
    dk: Vec<R>,
    dv: Vec<R>,
    dh: Vec<R>,
    du: Vec<R>,
    dp: Vec<R>,
}

/// Every buffer of a forward and backward pass over T tasks; allocated once, reused.
#[derive(Debug, Clone, Default)]
pub struct Workspace<R> {
    tasks: usize,
    /// Weights with every linear map transposed to `[in][out]` (fast batched forward).
    wt: Vec<R>,
    feats: Vec<R>,
    x0: Vec<R>,
    a: Vec<MabCache<R>>,
    b: Vec<MabCache<R>>,
    head_pre: Vec<R>,
    head_u: Vec<R>,
    logits: Vec<R>,
    // backward
    dx: Vec<Vec<R>>,
    dsum: Vec<R>,
    dinducing: Vec<R>,
    dhead_u: Vec<R>,
    g: MabGrad<R>,
    /// The activation grid of the forward (`None`: plain float).
    grid: Option<Rounding>,
}

impl<R: Real> Workspace<R> {
    /// An empty workspace (buffers grow on first use).
    pub fn new() -> Self {
        Self::default()
    }

    /// The logits of the last forward, `T × B` row-major.
    pub fn logits(&self) -> &[R] {
        &self.logits
    }

    /// Task count of the last forward.
    pub fn tasks(&self) -> usize {
        self.tasks
    }

    /// Rounds the forward's features and activation tensors as `grid` says (module header;
    /// `None`: the plain float forward). The backward treats the rounding as the identity.
    pub fn set_grid(&mut self, grid: Option<Rounding>) {
        self.grid = grid;
    }
}

/// Rounds `v` to the grid of step `s` (half away from zero), saturated at `±amax` steps.
fn snap<R: Real>(s: Option<f64>, amax: f64, v: &mut [R]) {
    if let Some(s) = s.filter(|s| *s > 0.0) {
        for x in v {
            *x = R::from_f64((x.to_f64() / s).round().clamp(-amax, amax) * s);
        }
    }
}

/// [`snap`] with tensor `t`'s scale of `grid`, if any.
fn snap_tensor<R: Real>(grid: Option<&Rounding>, t: usize, v: &mut [R]) {
    if let Some(g) = grid {
        snap(g.act.get(t).copied().flatten(), g.amax, v);
    }
}

fn resize<R: Real>(v: &mut Vec<R>, n: usize) {
    v.clear();
    v.resize(n, R::ZERO);
}

/// `y[n][o] = b[o] + Σ_i x[n][i] · w[o][i]` with the transposed weights `wt[i][o]`; each
/// output sums left to right in i, as the core's `Lin::apply`.
#[inline]
fn lin_fwd<R: Real>(wt: &[R], b: &[R], x: &[R], i: usize, o: usize, y: &mut [R]) {
    for (xr, yr) in x.chunks_exact(i).zip(y.chunks_exact_mut(o)) {
        yr.copy_from_slice(b);
        for (xv, wrow) in xr.iter().zip(wt.chunks_exact(o)) {
            // relu outputs are often 0: adding 0·w changes no value (only, at most, the sign
            // of a zero), so skipping keeps the core's sums bit for bit
            if *xv == R::ZERO {
                continue;
            }
            for (yv, wv) in yr.iter_mut().zip(wrow) {
                *yv += *xv * *wv;
            }
        }
    }
}

/// Backward of [`lin_fwd`]: `dw += dyᵀ x`, `db += Σ dy`, and `dx += dy w` if asked.
#[inline]
fn lin_bwd<R: Real>(
    w: &[R],
    x: &[R],
    dy: &[R],
    i: usize,
    o: usize,
    dx: Option<&mut [R]>,
    dwb: &mut [R],
) {
    let (dw, db) = dwb.split_at_mut(i * o);
    for (xr, dyr) in x.chunks_exact(i).zip(dy.chunks_exact(o)) {
        for ((dyv, dwrow), dbv) in dyr.iter().zip(dw.chunks_exact_mut(i)).zip(db.iter_mut()) {
            if *dyv == R::ZERO {
                continue; // relu-masked: nothing to add
            }
            *dbv += *dyv;
            for (g, xv) in dwrow.iter_mut().zip(xr) {
                *g += *dyv * *xv;
            }
        }
    }
    if let Some(dx) = dx {
        for (dxr, dyr) in dx.chunks_exact_mut(i).zip(dy.chunks_exact(o)) {
            for (dyv, wrow) in dyr.iter().zip(w.chunks_exact(i)) {
                if *dyv == R::ZERO {
                    continue;
                }
                for (d, wv) in dxr.iter_mut().zip(wrow) {
                    *d += *dyv * *wv;
                }
            }
        }
    }
}

#[inline]
fn softmax_row<R: Real>(x: &mut [R]) {
    let max = x
        .iter()
        .fold(x.first().copied().unwrap_or(R::ZERO), |m, &v| m.max(v));
    let mut sum = R::ZERO;
    for v in x.iter_mut() {
        let d = *v - max;
        // e^{-80} ≈ 1.8e-35: flush what would be (nearly) subnormal in f32, whose
        // arithmetic is slow; the masses lost are below 1e-33 per entry
        *v = if d < R::from_f64(-80.0) {
            R::ZERO
        } else {
            d.exp()
        };
        sum += *v;
    }
    if sum > R::ZERO {
        let inv = R::ONE / sum;
        x.iter_mut().for_each(|v| *v *= inv);
    }
}

/// Softmax of each `bins`-wide row of `logits` into `out`.
pub fn softmax_rows<R: Real>(logits: &[R], bins: usize, out: &mut [R]) {
    out.copy_from_slice(logits);
    out.chunks_exact_mut(bins).for_each(softmax_row);
}

impl Net {
    /// A model of this shape.
    ///
    /// # Errors
    /// [`NnError::UnsupportedShape`] unless `shape.is_supported()`.
    pub fn new(shape: Shape) -> Result<Self, NnError> {
        if !shape.is_supported() {
            return Err(NnError::UnsupportedShape(shape));
        }
        Ok(Self {
            shape,
            layout: shape.layout(),
        })
    }

    /// The shape.
    pub fn shape(&self) -> Shape {
        self.shape
    }

    /// The flat layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// Number of parameters.
    pub fn params(&self) -> usize {
        self.layout.params
    }

    fn linears(&self) -> Vec<(String, LinearLayout)> {
        let l = &self.layout;
        let mut v = vec![("embed".to_string(), l.embed)];
        for (n, isab) in l.isab.iter().enumerate() {
            for (side, mab) in [("a", &isab.a), ("b", &isab.b)] {
                for (name, lin) in [
                    ("query", mab.query),
                    ("key", mab.key),
                    ("value", mab.value),
                    ("ff1", mab.ff1),
                    ("ff2", mab.ff2),
                ] {
                    v.push((format!("isab{}.{side}.{name}", n + 1), lin));
                }
            }
        }
        v.push(("head1".into(), l.head1));
        v.push(("head2".into(), l.head2));
        v
    }

    /// Every tensor with its name, in layout order.
    pub fn tensors(&self) -> Vec<NamedTensor> {
        let (m, d) = (self.shape.inducing as usize, self.shape.dim as usize);
        let mut out: Vec<NamedTensor> = Vec::new();
        for (name, lin) in self.linears() {
            out.push(NamedTensor {
                name: format!("{name}.weight"),
                offset: lin.weight,
                len: lin.inputs * lin.outputs,
            });
            out.push(NamedTensor {
                name: format!("{name}.bias"),
                offset: lin.bias(),
                len: lin.outputs,
            });
        }
        for (n, isab) in self.layout.isab.iter().enumerate() {
            out.push(NamedTensor {
                name: format!("isab{}.inducing", n + 1),
                offset: isab.inducing,
                len: m * d,
            });
        }
        out.sort_by_key(|t| t.offset);
        out
    }

    /// Initial weights: every linear map `U(±1/√in)` for weight and bias (PyTorch's
    /// default), inducing points `U(±√(6/(M + D)))` (Xavier, as the Set Transformer code).
    pub fn init<R: Real>(&self, rng: &mut impl Rng) -> Vec<R> {
        let mut w = vec![R::ZERO; self.params()];
        for t in self.tensors() {
            let bound = if t.name.ends_with("inducing") {
                let (m, d) = (self.shape.inducing as f64, self.shape.dim as f64);
                (6.0 / (m + d)).sqrt()
            } else {
                let fan_in = self
                    .linears()
                    .into_iter()
                    .find(|(n, _)| t.name.starts_with(&format!("{n}.")))
                    .map_or(1, |(_, l)| l.inputs);
                1.0 / (fan_in as f64).sqrt()
            };
            for v in &mut w[t.offset..t.offset + t.len] {
                *v = R::from_f64(rng.random_range(-bound..bound));
            }
        }
        w
    }

    /// Forward over `t` tasks with features `feats` (`t × INPUTS`); the logits (`t × B`) are
    /// in [`Workspace::logits`] afterwards, with every intermediate cached for
    /// [`Net::backward`].
    pub fn forward<R: Real>(&self, params: &[R], feats: &[R], ws: &mut Workspace<R>) {
        let s = &self.shape;
        let (ni, d, m, b) = (
            s.inputs as usize,
            s.dim as usize,
            s.inducing as usize,
            s.bins as usize,
        );
        let g = s.head_hidden as usize;
        let t = feats.len() / ni;
        ws.tasks = t;
        self.transpose_into(params, &mut ws.wt);
        resize(&mut ws.feats, t * ni);
        ws.feats.copy_from_slice(&feats[..t * ni]);
        let grid = ws.grid.as_ref();
        if let Some(g) = grid {
            for row in ws.feats.chunks_exact_mut(ni) {
                for (x, s) in row.iter_mut().zip(g.input) {
                    snap(s, g.amax, core::slice::from_mut(x));
                }
            }
        }
        let l = &self.layout;
        resize(&mut ws.x0, t * d);
        let (w, bias) = lin_parts(&ws.wt, l.embed);
        lin_fwd(w, bias, &ws.feats, ni, d, &mut ws.x0);
        snap_tensor(grid, X0, &mut ws.x0);
        ws.a.resize_with(LAYERS, MabCache::default);
        ws.b.resize_with(LAYERS, MabCache::default);
        for (layer, isab) in l.isab.iter().enumerate() {
            let points = &params[isab.inducing..isab.inducing + m * d];
            let (b_done, b_rest) = ws.b.split_at_mut(layer);
            let x: &[R] = if layer == 0 {
                &ws.x0
            } else {
                &b_done[layer - 1].out
            };
            let ca = &mut ws.a[layer];
            let at = grid.map(|g| (g, MabTensors::of(layer, true)));
            self.mab_fwd(&ws.wt, &isab.a, points, m, x, t, ca, at);
            let cb = &mut b_rest[0];
            let bt = grid.map(|g| (g, MabTensors::of(layer, false)));
            self.mab_fwd(&ws.wt, &isab.b, x, t, &ca.out, m, cb, bt);
        }
        let z = &ws.b[LAYERS - 1].out;
        resize(&mut ws.head_pre, t * g);
        let (w, bias) = lin_parts(&ws.wt, l.head1);
        lin_fwd(w, bias, z, d, g, &mut ws.head_pre);
        resize(&mut ws.head_u, t * g);
        for (u, p) in ws.head_u.iter_mut().zip(&ws.head_pre) {
            *u = p.max(R::ZERO);
        }
        snap_tensor(grid, HEAD_U, &mut ws.head_u);
        resize(&mut ws.logits, t * b);
        let (w, bias) = lin_parts(&ws.wt, l.head2);
        lin_fwd(w, bias, &ws.head_u, g, b, &mut ws.logits);
    }

    /// Reverse mode: accumulates dL/dθ into `grads` (same layout as `params`, not cleared)
    /// for the upstream gradient `dlogits` (`t × B`) of the last [`Net::forward`].
    pub fn backward<R: Real>(
        &self,
        params: &[R],
        ws: &mut Workspace<R>,
        dlogits: &[R],
        grads: &mut [R],
    ) {
        let s = &self.shape;
        let (ni, d, m, b) = (
            s.inputs as usize,
            s.dim as usize,
            s.inducing as usize,
            s.bins as usize,
        );
        let g = s.head_hidden as usize;
        let t = ws.tasks;
        let l = self.layout;
        ws.dx.resize_with(LAYERS + 1, Vec::new);
        for v in &mut ws.dx {
            resize(v, t * d);
        }
        // head
        resize(&mut ws.dhead_u, t * g);
        lin_bwd(
            &params[l.head2.weight..l.head2.bias()],
            &ws.head_u,
            dlogits,
            g,
            b,
            Some(&mut ws.dhead_u),
            &mut grads[l.head2.weight..l.head2.end()],
        );
        for (du, p) in ws.dhead_u.iter_mut().zip(&ws.head_pre) {
            if *p <= R::ZERO {
                *du = R::ZERO;
            }
        }
        lin_bwd(
            &params[l.head1.weight..l.head1.bias()],
            &ws.b[LAYERS - 1].out,
            &ws.dhead_u,
            d,
            g,
            Some(&mut ws.dx[LAYERS]),
            &mut grads[l.head1.weight..l.head1.end()],
        );
        for layer in (0..LAYERS).rev() {
            let isab = l.isab[layer];
            let (lo, hi) = ws.dx.split_at_mut(layer + 1);
            let dx_in = &mut lo[layer];
            let dz = &hi[0];
            let x: &[R] = if layer == 0 {
                &ws.x0
            } else {
                &ws.b[layer - 1].out
            };
            // MAB_b(X, H): queries X, keys H.
            resize(&mut ws.dsum, m * d);
            Self::mab_bwd(
                s,
                params,
                &isab.b,
                x,
                &ws.a[layer].out,
                &ws.b[layer],
                dz,
                dx_in,
                &mut ws.dsum,
                grads,
                &mut ws.g,
            );
            // MAB_a(I, X): queries I, keys X.
            let points = &params[isab.inducing..isab.inducing + m * d];
            resize(&mut ws.dinducing, m * d);
            Self::mab_bwd(
                s,
                params,
                &isab.a,
                points,
                x,
                &ws.a[layer],
                &ws.dsum,
                &mut ws.dinducing,
                dx_in,
                grads,
                &mut ws.g,
            );
            for (gp, di) in grads[isab.inducing..isab.inducing + m * d]
                .iter_mut()
                .zip(&ws.dinducing)
            {
                *gp += *di;
            }
        }
        lin_bwd(
            &params[l.embed.weight..l.embed.bias()],
            &ws.feats,
            &ws.dx[0],
            ni,
            d,
            None,
            &mut grads[l.embed.weight..l.embed.end()],
        );
    }

    fn transpose_into<R: Real>(&self, params: &[R], wt: &mut Vec<R>) {
        wt.clear();
        wt.extend_from_slice(params);
        for (_, lin) in self.linears() {
            let (i, o) = (lin.inputs, lin.outputs);
            let src = &params[lin.weight..lin.bias()];
            let dst = &mut wt[lin.weight..lin.bias()];
            for (r, row) in src.chunks_exact(i).enumerate() {
                for (c, v) in row.iter().enumerate() {
                    dst[c * o + r] = *v;
                }
            }
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn mab_fwd<R: Real>(
        &self,
        wt: &[R],
        mab: &MabLayout,
        qin: &[R],
        nq: usize,
        kin: &[R],
        nk: usize,
        c: &mut MabCache<R>,
        grid: Option<(&Rounding, MabTensors)>,
    ) {
        let snap_t = |t: fn(&MabTensors) -> usize, v: &mut [R]| {
            if let Some((g, ts)) = grid {
                snap_tensor(Some(g), t(&ts), v);
            }
        };
        let s = &self.shape;
        let (d, heads, f) = (s.dim as usize, s.heads as usize, s.ff as usize);
        c.nq = nq;
        c.nk = nk;
        resize(&mut c.q, nq * d);
        resize(&mut c.k, nk * d);
        resize(&mut c.v, nk * d);
        let (w, b) = lin_parts(wt, mab.query);
        lin_fwd(w, b, qin, d, d, &mut c.q);
        snap_t(|t| t.q, &mut c.q);
        let (w, b) = lin_parts(wt, mab.key);
        lin_fwd(w, b, kin, d, d, &mut c.k);
        snap_t(|t| t.k, &mut c.k);
        let (w, b) = lin_parts(wt, mab.value);
        lin_fwd(w, b, kin, d, d, &mut c.v);
        snap_t(|t| t.v, &mut c.v);
        // attention
        let dh = d / heads;
        let scale = R::ONE / R::from_f64(dh as f64).sqrt();
        resize(&mut c.p, heads * nq * nk);
        resize(&mut c.h, nq * d);
        let mut att = vec![R::ZERO; dh];
        for h in 0..heads {
            for a in 0..nq {
                let qa = &c.q[a * d + h * dh..a * d + (h + 1) * dh];
                let prow = &mut c.p[(h * nq + a) * nk..(h * nq + a + 1) * nk];
                for (bk, pv) in prow.iter_mut().enumerate() {
                    let kb = &c.k[bk * d + h * dh..bk * d + (h + 1) * dh];
                    *pv = qa.iter().zip(kb).fold(R::ZERO, |s, (x, y)| s + *x * *y) * scale;
                }
                softmax_row(prow);
                att.iter_mut().for_each(|v| *v = R::ZERO);
                for (bk, pv) in prow.iter().enumerate() {
                    let vb = &c.v[bk * d + h * dh..bk * d + (h + 1) * dh];
                    for (o, vv) in att.iter_mut().zip(vb) {
                        *o += *pv * *vv;
                    }
                }
                let hrow = &mut c.h[a * d + h * dh..a * d + (h + 1) * dh];
                for ((hv, qv), av) in hrow.iter_mut().zip(qa).zip(&att) {
                    *hv = *qv + *av;
                }
            }
        }
        snap_t(|t| t.h, &mut c.h);
        resize(&mut c.pre, nq * f);
        let (w, b) = lin_parts(wt, mab.ff1);
        lin_fwd(w, b, &c.h, d, f, &mut c.pre);
        resize(&mut c.u, nq * f);
        for (u, p) in c.u.iter_mut().zip(&c.pre) {
            *u = p.max(R::ZERO);
        }
        snap_t(|t| t.u, &mut c.u);
        resize(&mut c.out, nq * d);
        let (w, b) = lin_parts(wt, mab.ff2);
        lin_fwd(w, b, &c.u, f, d, &mut c.out);
        for (o, h) in c.out.iter_mut().zip(&c.h) {
            *o += *h;
        }
        snap_t(|t| t.out, &mut c.out);
    }

    /// Backward of one MAB: accumulates into `dqin` (`nq × D`), `dkin` (`nk × D`) and the
    /// block's weight gradients.
    #[allow(clippy::too_many_arguments)]
    fn mab_bwd<R: Real>(
        s: &Shape,
        params: &[R],
        mab: &MabLayout,
        qin: &[R],
        kin: &[R],
        c: &MabCache<R>,
        dout: &[R],
        dqin: &mut [R],
        dkin: &mut [R],
        grads: &mut [R],
        g: &mut MabGrad<R>,
    ) {
        let (d, heads, f) = (s.dim as usize, s.heads as usize, s.ff as usize);
        let (nq, nk) = (c.nq, c.nk);
        let w = |l: LinearLayout| &params[l.weight..l.bias()];
        // out = h + ff2(relu(ff1(h)))
        resize(&mut g.dh, nq * d);
        g.dh.copy_from_slice(dout);
        resize(&mut g.du, nq * f);
        lin_bwd(
            w(mab.ff2),
            &c.u,
            dout,
            f,
            d,
            Some(&mut g.du),
            &mut grads[mab.ff2.weight..mab.ff2.end()],
        );
        for (du, p) in g.du.iter_mut().zip(&c.pre) {
            if *p <= R::ZERO {
                *du = R::ZERO;
            }
        }
        lin_bwd(
            w(mab.ff1),
            &c.h,
            &g.du,
            d,
            f,
            Some(&mut g.dh),
            &mut grads[mab.ff1.weight..mab.ff1.end()],
        );
        // h = q + attention(q, k, v)
        resize(&mut g.dq, nq * d);
        g.dq.copy_from_slice(&g.dh);
        resize(&mut g.dk, nk * d);
        resize(&mut g.dv, nk * d);
        resize(&mut g.dp, nk);
        let dh = d / heads;
        let scale = R::ONE / R::from_f64(dh as f64).sqrt();
        for h in 0..heads {
            for a in 0..nq {
                let prow = &c.p[(h * nq + a) * nk..(h * nq + a + 1) * nk];
                let da = &g.dh[a * d + h * dh..a * d + (h + 1) * dh];
                let mut dot_pdp = R::ZERO;
                for (bk, (dpv, pv)) in g.dp.iter_mut().zip(prow).enumerate() {
                    let vb = &c.v[bk * d + h * dh..bk * d + (h + 1) * dh];
                    *dpv = da.iter().zip(vb).fold(R::ZERO, |s, (x, y)| s + *x * *y);
                    dot_pdp += *pv * *dpv;
                    let dvb = &mut g.dv[bk * d + h * dh..bk * d + (h + 1) * dh];
                    for (o, x) in dvb.iter_mut().zip(da) {
                        *o += *pv * *x;
                    }
                }
                let qa = &c.q[a * d + h * dh..a * d + (h + 1) * dh];
                for (bk, (dpv, pv)) in g.dp.iter().zip(prow).enumerate() {
                    let ds = *pv * (*dpv - dot_pdp) * scale;
                    let kb = &c.k[bk * d + h * dh..bk * d + (h + 1) * dh];
                    let dqa = &mut g.dq[a * d + h * dh..a * d + (h + 1) * dh];
                    for (o, kv) in dqa.iter_mut().zip(kb) {
                        *o += ds * *kv;
                    }
                    let dkb = &mut g.dk[bk * d + h * dh..bk * d + (h + 1) * dh];
                    for (o, qv) in dkb.iter_mut().zip(qa) {
                        *o += ds * *qv;
                    }
                }
            }
        }
        lin_bwd(
            w(mab.query),
            qin,
            &g.dq,
            d,
            d,
            Some(dqin),
            &mut grads[mab.query.weight..mab.query.end()],
        );
        lin_bwd(
            w(mab.key),
            kin,
            &g.dk,
            d,
            d,
            Some(&mut *dkin),
            &mut grads[mab.key.weight..mab.key.end()],
        );
        lin_bwd(
            w(mab.value),
            kin,
            &g.dv,
            d,
            d,
            Some(dkin),
            &mut grads[mab.value.weight..mab.value.end()],
        );
    }
}

fn lin_parts<R>(wt: &[R], l: LinearLayout) -> (&[R], &[R]) {
    (&wt[l.weight..l.bias()], &wt[l.bias()..l.end()])
}

/// Features of every task of a scenario, `T × INPUTS` row-major, from the core's
/// [`formica_core::model::features`].
pub fn scenario_features<R: Real>(scn: &formica_core::Scenario<'_>) -> Vec<R> {
    let mut out = Vec::with_capacity(scn.len() * formica_core::model::INPUTS);
    features_into(scn, &mut out);
    out
}

/// [`scenario_features`] into a reused buffer (cleared first).
pub fn features_into<R: Real>(scn: &formica_core::Scenario<'_>, out: &mut Vec<R>) {
    out.clear();
    for t in scn.tasks() {
        out.extend(
            formica_core::model::features(scn, t)
                .iter()
                .map(|v| R::from_f32(*v)),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formica_core::model::ROBOT_SHAPE;

    /// The activation grid: off it changes nothing; on, the features and tensors lie on it,
    /// the logits follow the f64 reference rounded the same way
    /// (`calibrate::float_trace_rounded`), and the backward passes finite gradients.
    #[test]
    fn grid_rounds_the_forward_like_the_rounded_reference() {
        use crate::calibrate::{float_trace_rounded, Rounding};
        use crate::scenario::{generate, Domain, Preset, ScenarioParams};
        use formica_core::model::INPUTS;
        use formica_core::quant::layout::ACT_TENSORS;
        use rand::SeedableRng;
        let net = Net::new(ROBOT_SHAPE).unwrap();
        let params: Vec<f32> = net.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(5));
        let data = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 9, 0);
        let scn = data.core().unwrap();
        let feats = scenario_features::<f32>(&scn);
        let mut plain = Workspace::new();
        net.forward(&params, &feats, &mut plain);
        let mut off = Workspace::new();
        off.set_grid(None);
        net.forward(&params, &feats, &mut off);
        assert_eq!(plain.logits(), off.logits());
        // steps that round visibly: 1/40 of a unit, saturating at ±127 steps (±3.175)
        let step = 0.025;
        let grid = Rounding {
            amax: 127.0,
            input: [Some(step); INPUTS],
            act: vec![Some(step); ACT_TENSORS],
        };
        let mut on = Workspace::new();
        on.set_grid(Some(grid.clone()));
        net.forward(&params, &feats, &mut on);
        for v in on
            .feats
            .iter()
            .chain(&on.x0)
            .chain(&on.head_u)
            .chain(&on.b[1].out)
        {
            let k = f64::from(*v) / step;
            assert!(
                (k - k.round()).abs() < 1e-3 && k.abs() <= 127.0 + 1e-3,
                "{v}"
            );
        }
        let tr = float_trace_rounded(&ROBOT_SHAPE, &params, &scn, &grid);
        let diff = |a: &[f32]| {
            a.iter()
                .zip(&tr.logits)
                .map(|(x, y)| (f64::from(*x) - y).abs())
                .sum::<f64>()
                / a.len() as f64
        };
        let (d_on, d_off) = (diff(on.logits()), diff(plain.logits()));
        println!("mean |logit − rounded reference|: gridded {d_on:.2e}, plain {d_off:.2e}");
        assert!(d_on < 1e-3 && d_off > 10.0 * d_on, "{d_on} {d_off}");
        let mut grads = vec![0.0f32; params.len()];
        let dlogits = vec![0.01f32; on.logits().len()];
        net.backward(&params, &mut on, &dlogits, &mut grads);
        assert!(grads.iter().all(|g| g.is_finite()) && grads.iter().any(|g| *g != 0.0));
    }

    /// Host batched forward vs the core's streaming forward (online softmax, per-task
    /// recomputation), both f32, on real scenarios of both presets, for initial weights and
    /// for weights after 100 Phase 1 steps.
    #[test]
    fn host_forward_matches_core_streaming_forward() {
        use crate::scenario::{generate, Domain, Preset, ScenarioParams};
        use crate::train::{train, TrainConfig, TrainPreset};
        use formica_core::grid::BINS;
        use formica_core::model::{RobotModel, RobotWeights};
        use formica_core::DensitySource;
        use rand::SeedableRng;
        let net = Net::new(ROBOT_SHAPE).unwrap();
        let init: Vec<f32> = net.init(&mut rand_chacha::ChaCha8Rng::seed_from_u64(11));
        let mut cfg = TrainConfig::preset(TrainPreset::Paper, 2);
        (cfg.phase1.steps, cfg.phase2.steps, cfg.validation) = (100, 0, 0);
        let trained = train(&cfg, &mut |_| {}).unwrap().checkpoint.weights;
        let cases = [
            (Preset::Small, 0),
            (Preset::Small, 1),
            (Preset::Small, 2),
            (Preset::Large, 0),
        ];
        let (mut worst_logit, mut worst_mass) = (0.0f32, 0.0f32);
        for params in [&init, &trained] {
            let mut core = RobotModel::new(RobotWeights::new(&params[..]).unwrap());
            for (preset, i) in cases {
                let s = generate(&ScenarioParams::preset(preset), Domain::Eval, 3, i);
                let scn = s.core().unwrap();
                let mut ws = Workspace::new();
                net.forward(params, &scenario_features::<f32>(&scn), &mut ws);
                core.prepare(&scn).unwrap();
                let mut probs = vec![0.0f32; ws.logits().len()];
                softmax_rows(ws.logits(), BINS, &mut probs);
                let step = if s.tasks.len() > 64 { 37 } else { 1 };
                let (mut wl, mut wm) = (0.0f32, 0.0f32);
                for j in (0..s.tasks.len()).step_by(step) {
                    let (mut z, mut d) = ([0.0f32; BINS], [0.0f32; BINS]);
                    core.logits(&scn, j, &mut z);
                    core.density(&scn, j, &mut d);
                    for b in 0..BINS {
                        let host = ws.logits()[j * BINS + b];
                        wl = wl.max((host - z[b]).abs() / (1.0 + host.abs()));
                        wm = wm.max((probs[j * BINS + b] - d[b]).abs());
                    }
                }
                println!("{preset:?} {i}: logits {wl:.2e} (relative), masses {wm:.2e}");
                worst_logit = worst_logit.max(wl);
                worst_mass = worst_mass.max(wm);
            }
        }
        assert!(worst_logit < 1e-5, "logits differ by {worst_logit}");
        assert!(worst_mass < 1e-6, "masses differ by {worst_mass}");
    }

    #[test]
    fn tensors_tile_the_parameter_vector() {
        let net = Net::new(ROBOT_SHAPE).unwrap();
        let ts = net.tensors();
        assert_eq!(ts.len(), 2 * (1 + LAYERS * 10 + 2) + LAYERS);
        let mut next = 0;
        for t in &ts {
            assert_eq!(t.offset, next, "{}", t.name);
            next += t.len;
        }
        assert_eq!(next, 3_392);
        assert!(Net::new(Shape {
            bins: 32,
            ..ROBOT_SHAPE
        })
        .is_err());
    }
}
