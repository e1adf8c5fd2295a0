//! Training losses and their gradients with respect to the logits (SPEC.md §5, paper §3.4,
//! Algorithm 1): Phase 1 cross-entropy, Phase 2 Task Allocation Regret (TAR) through the soft
//! quantile and the soft knapsack, and the [`Phase2Loss`] trait that makes Phase 2 pluggable.
//!
//! TAR for robot k (docs/training.md gives every reading and its option):
//!
//! ```text
//! p_j   = softmax(logits_j)                       one competitor's density (64 bins)
//! Q_j   = SoftQuantile_γ(p_j, q_h)                formica_core::quantile::soft_quantile
//! ĥ'_j  = Q_j − Δb'              (HClamp::None)  or max(0, ·) (HClamp::Relu)
//! s_j   = β (b_j(1 − λ) − ĥ_j)                    b, ĥ in b' units (BetaUnits::Normalised)
//!                                                 or in bid units (BetaUnits::Bid)
//! y_j   = e^{s_j} / Σ w_j' e^{s_j'}               w = b_kj (Normalisation::Capacity: Σ b x̃ = C)
//!                                                 or 1 (Normalisation::Unit: Σ x̃ = C); x̃ = C y
//! L     = Σ_j ω_j (1 − c(y_j)) q̂_kj               ω = R_j or b_kj; c = id or min(1, ·)
//! q̂_kj  = exp(−(N − 1) tail_j(b'_kj))             no gradient (held constant)
//! λ    ← λ + η (Σ_j b_kj x̃_j − C_k)               after the step
//! ```
//!
//! Gradient (reverse mode, by hand): `g_j = ∂L/∂y_j = −ω_j q̂_j [c'(y_j)]`,
//! `∂L/∂s_i = y_i (g_i − w_i Σ_j g_j y_j)`, `∂s_i/∂ĥ'_i = −β` (normalised units) or
//! `−β R̄/ℓ` (bid units), then the soft quantile's `∂Q/∂p` ([`soft_quantile_grad`]) and the
//! softmax Jacobian `∂L/∂z = p ⊙ (∂L/∂p − ⟨p, ∂L/∂p⟩)`.

use crate::nn::{softmax_rows, Real};
use crate::scenario::ScenarioData;
use formica_core::grid::{Density, BINS, LN_EDGES};
use formica_core::quantile::coverage_probability;
use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

/// Phase 1 loss: `−(1/T) Σ_j Σ_b ρ_jb ln softmax(z_j)_b` for targets ρ (rows summing to 1).
/// Writes `∂L/∂z = (softmax(z) − ρ) / T` into `dlogits` when given.
pub fn cross_entropy<R: Real>(
    logits: &[R],
    targets: &[R],
    bins: usize,
    dlogits: Option<&mut [R]>,
) -> R {
    let t = logits.len() / bins;
    let inv_t = R::ONE / R::from_f64(t as f64);
    let mut loss = R::ZERO;
    let mut dl = dlogits;
    for (j, (z, rho)) in logits
        .chunks_exact(bins)
        .zip(targets.chunks_exact(bins))
        .enumerate()
    {
        let max = z.iter().fold(z[0], |m, &v| m.max(v));
        let sum: R = z.iter().map(|&v| (v - max).exp()).sum();
        let lse = max + sum.ln();
        let mass: R = rho.iter().copied().sum();
        loss += rho.iter().zip(z).map(|(&r, &v)| r * (lse - v)).sum::<R>() * inv_t;
        if let Some(d) = dl.as_deref_mut() {
            for ((dv, &v), &r) in d[j * bins..(j + 1) * bins].iter_mut().zip(z).zip(rho) {
                *dv = ((v - lse).exp() * mass - r) * inv_t;
            }
        }
    }
    loss
}

/// Bins below `γ · TINY_BIN` of probability use the limit form of the soft clamp (as
/// `formica_core::quantile::soft_quantile`).
const TINY_BIN: f64 = 1e-2;

#[inline]
fn sigmoid<R: Real>(x: R) -> R {
    R::ONE / (R::ONE + (-x).exp())
}

/// `(softplus(x), σ(x))` from one exponential: with `e = e^{−|x|}`,
/// `softplus(x) = max(x, 0) + ln(1 + e)` and `σ(x) = 1/(1 + e)` (x ≥ 0) or `e/(1 + e)`.
#[inline]
fn softplus_sigmoid<R: Real>(x: R) -> (R, R) {
    let neg = x < R::ZERO;
    let e = (if neg { x } else { -x }).exp();
    let inv = R::ONE / (R::ONE + e);
    (x.max(R::ZERO) + e.ln_1p(), if neg { e * inv } else { inv })
}

/// The soft quantile of `formica_core::quantile::soft_quantile` for a density with every
/// mass positive (a softmax), and its gradient: returns `Q_γ(q)` in b' units and writes
/// `∂Q_γ/∂p_k` into `grad` (B entries).
///
/// `ln Q_γ = ln e_0 + Σ_k Δ_k s_k` with `s_k = γ (sp(a_k) − sp(a_{k+1})) / p_k`,
/// `a_k = (q − F_k)/γ`, `F_k = Σ_{i<k} p_i` (for `p_k < γ/100`: `s_k = σ((q − F_k − p_k/2)/γ)`).
/// `∂s_k/∂F_k = −(σ(a_k) − σ(a_{k+1}))/p_k`,
/// `∂s_k/∂p_k|_{F_k} = (σ(a_{k+1}) − s_k)/p_k`, and `∂F_k/∂p_i = 1` for i < k, so
/// `∂ln Q/∂p_i = Δ_i ∂s_i/∂p_i − Σ_{k>i} Δ_k (σ(a_k) − σ(a_{k+1}))/p_k` (one backward
/// sweep). Consecutive bins share `a_{k+1}`: B + 1 exponentials and logarithms per call.
pub fn soft_quantile_grad<R: Real>(p: &[R], q: R, gamma: R, grad: &mut [R]) -> R {
    let tiny = gamma * R::from_f64(TINY_BIN);
    let half = R::from_f64(0.5);
    let inv_gamma = R::ONE / gamma;
    let mut below = R::ZERO;
    let mut ln_q = R::from_f32(LN_EDGES[0]);
    let (mut sp_lo, mut sig_lo) = softplus_sigmoid(q * inv_gamma);
    // forward sweep: keep −∂s_k/∂F_k (in `grad` for now) and ∂s_k/∂p_k|_F (in `dsdp`)
    let mut dsdp = [R::ZERO; BINS];
    for (k, ((&pk, dz), dp)) in p.iter().zip(grad.iter_mut()).zip(&mut dsdp).enumerate() {
        let delta = R::from_f32(LN_EDGES[k + 1]) - R::from_f32(LN_EDGES[k]);
        let (sp_hi, sig_hi) = softplus_sigmoid((q - (below + pk)) * inv_gamma);
        let s = if pk >= tiny {
            let s = gamma * (sp_lo - sp_hi) / pk;
            *dz = (sig_lo - sig_hi) / pk;
            *dp = (sig_hi - s) / pk;
            s
        } else {
            let s = sigmoid((q - below - half * pk) * inv_gamma);
            let ds = s * (R::ONE - s) * inv_gamma;
            *dz = ds;
            *dp = -half * ds;
            s
        };
        ln_q += delta * s;
        below += pk;
        (sp_lo, sig_lo) = (sp_hi, sig_hi);
    }
    // backward sweep
    let mut later = R::ZERO; // Σ_{k>i} Δ_k (−∂s_k/∂F_k)
    for k in (0..p.len()).rev() {
        let delta = R::from_f32(LN_EDGES[k + 1]) - R::from_f32(LN_EDGES[k]);
        let dz = grad[k];
        grad[k] = delta * dsdp[k] - later;
        later += delta * dz;
    }
    let qv = ln_q.exp();
    grad.iter_mut().for_each(|g| *g *= qv);
    qv
}

/// How the soft allocation is normalised (SPEC.md §5 (a)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum Normalisation {
    /// Capacity-true: `Σ_j b_kj x̃_j = C_k` (the paper's implementation; the dual step is then
    /// identically zero and λ never moves).
    Capacity,
    /// The paper's eq. SAF: `Σ_j x̃_j = C_k` (the dual step moves λ).
    Unit,
}

/// Units of the soft-knapsack exponent, i.e. of β (SPEC.md §5 (c)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum BetaUnits {
    /// `β (b' − ĥ' − λ b')` in normalised units (b' ≈ 0.1–60): β = 3.5 gives a real choice.
    Normalised,
    /// `β (b − ĥ − λ b)` in raw bid units (b ≈ 0.02–1): β = 3.5 is nearly flat.
    Bid,
}

/// Per-task weight of the regret (SPEC.md §5 (b)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum LossWeight {
    /// `R_j` (Algorithm 1).
    Reward,
    /// `b_kj` (eq. TAR-MF).
    Bid,
}

/// What `x̃_j / C_k` counts as in `1 − x̃_j/C_k` (SPEC.md §5 (d)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum TakeCap {
    /// Literal: `1 − x̃/C` may go negative (a near-hard choice of one cheap task then "covers"
    /// it many times over).
    None,
    /// A probability: `1 − min(1, x̃/C)`, no gradient where it is clipped.
    Clip,
}

/// Whether ĥ' is clamped at 0 in training.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum HClamp {
    /// `ĥ' = Q − Δb'` (Algorithm 1, line "ĥ_j ← SoftQuantile − Δb'").
    None,
    /// `ĥ' = max(0, Q − Δb')`, as at deployment (no gradient where Q < Δb').
    Relu,
}

/// Every constant and reading of the TAR loss.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TarConfig {
    /// Soft-knapsack steepness β.
    pub beta: f32,
    /// Quantile level q_h.
    pub level: f32,
    /// Subtractive tempering Δb' (normalised units).
    pub shift: f32,
    /// Soft-quantile temperature γ (probability units).
    pub gamma: f32,
    /// Dual step η.
    pub eta: f32,
    /// Soft-allocation normalisation.
    pub normalisation: Normalisation,
    /// Units of β.
    pub beta_units: BetaUnits,
    /// Per-task weight.
    pub weight: LossWeight,
    /// Reading of `x̃/C`.
    pub take_cap: TakeCap,
    /// Clamp of ĥ' in training.
    pub h_clamp: HClamp,
}

impl TarConfig {
    /// The paper's constants (Algorithm 1) with our readings (docs/training.md).
    pub const PAPER: Self = Self {
        beta: 3.5,
        level: 0.70,
        shift: 1.6,
        gamma: 0.08,
        eta: 1e-3,
        normalisation: Normalisation::Capacity,
        beta_units: BetaUnits::Normalised,
        weight: LossWeight::Reward,
        take_cap: TakeCap::Clip,
        h_clamp: HClamp::None,
    };
}

/// One robot's side of the TAR loss.
#[derive(Debug, Clone, Copy)]
pub struct TarRobot<'a, R> {
    /// Its bids b_kj in bid units (T).
    pub bids: &'a [R],
    /// Task rewards R_j (T).
    pub rewards: &'a [R],
    /// ℓ / R̄: bid units → normalised units.
    pub to_normalised: R,
    /// Capacity C_k.
    pub capacity: R,
    /// Current dual variable λ.
    pub lambda: R,
}

/// Value of the TAR loss and what the dual step needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TarValue<R> {
    /// L.
    pub loss: R,
    /// Σ_j b_kj x̃_j (bid units).
    pub usage: R,
}

/// Buffers of [`tar`], reused across steps.
#[derive(Debug, Clone, Default)]
pub struct TarScratch<R> {
    probs: Vec<R>,
    dqdp: Vec<R>,
    quant: Vec<R>,
    y: Vec<R>,
}

/// The coverage probabilities `q̂_kj = exp(−(N − 1) tail_j(b'_kj))` of one robot from the
/// densities `probs` (`T × B`), computed by the core's f32 `coverage_probability` (no
/// gradient flows through q̂).
pub fn coverage<R: Real>(probs: &[R], bids_normalised: &[R], robots: u32) -> Vec<R> {
    probs
        .chunks_exact(BINS)
        .zip(bids_normalised)
        .map(|(p, &b)| {
            let mut d: Density = [0.0; BINS];
            for (o, v) in d.iter_mut().zip(p) {
                *o = v.to_f32();
            }
            R::from_f32(coverage_probability(&d, b.to_f32(), robots))
        })
        .collect()
}

/// Where the TAR loss takes its coverage probabilities from.
#[derive(Debug, Clone, Copy)]
pub enum Coverage<'a, R> {
    /// Given values (T), e.g. held at the initial parameters in a gradient check.
    Given(&'a [R]),
    /// From the densities of these logits ([`coverage`]) for a swarm of this many robots;
    /// still no gradient through them.
    FromDensities(u32),
}

/// The TAR loss of one robot for `logits` (`T × B`) with the coverage held fixed (no
/// gradient); writes `∂L/∂logits` into `dlogits` when given.
pub fn tar<R: Real>(
    cfg: &TarConfig,
    robot: &TarRobot<'_, R>,
    logits: &[R],
    cov: Coverage<'_, R>,
    scratch: &mut TarScratch<R>,
    dlogits: Option<&mut [R]>,
) -> TarValue<R> {
    let t = robot.bids.len();
    let (beta, shift, gamma) = (
        R::from_f32(cfg.beta),
        R::from_f32(cfg.shift),
        R::from_f32(cfg.gamma),
    );
    let level = R::from_f32(cfg.level);
    scratch.probs.resize(t * BINS, R::ZERO);
    softmax_rows(&logits[..t * BINS], BINS, &mut scratch.probs);
    let own;
    let qhat: &[R] = match cov {
        Coverage::Given(q) => q,
        Coverage::FromDensities(robots) => {
            let bn: Vec<R> = robot
                .bids
                .iter()
                .map(|&b| b * robot.to_normalised)
                .collect();
            own = coverage(&scratch.probs, &bn, robots);
            &own
        }
    };
    scratch.dqdp.resize(t * BINS, R::ZERO);
    scratch.quant.clear();
    for (p, g) in scratch
        .probs
        .chunks_exact(BINS)
        .zip(scratch.dqdp.chunks_exact_mut(BINS))
    {
        scratch.quant.push(soft_quantile_grad(p, level, gamma, g));
    }
    // exponents s_j and the soft allocation y_j = x̃_j / C
    let (unit, dh_factor) = match cfg.beta_units {
        BetaUnits::Normalised => (robot.to_normalised, R::ONE),
        BetaUnits::Bid => (R::ONE, R::ONE / robot.to_normalised),
    };
    let h_of = |q: R| {
        let h = q - shift;
        match cfg.h_clamp {
            HClamp::None => (h, R::ONE),
            HClamp::Relu if h > R::ZERO => (h, R::ONE),
            HClamp::Relu => (R::ZERO, R::ZERO),
        }
    };
    let one_minus_lambda = R::ONE - robot.lambda;
    scratch.y.clear();
    let mut smax = None::<R>;
    for (&b, &q) in robot.bids.iter().zip(&scratch.quant) {
        let s = beta * (b * unit * one_minus_lambda - h_of(q).0 * dh_factor);
        smax = Some(smax.map_or(s, |m: R| m.max(s)));
        scratch.y.push(s);
    }
    let smax = smax.unwrap_or(R::ZERO);
    let weight_of = |b: R| match cfg.normalisation {
        Normalisation::Capacity => b,
        Normalisation::Unit => R::ONE,
    };
    let mut z = R::ZERO;
    for (y, &b) in scratch.y.iter_mut().zip(robot.bids) {
        *y = (*y - smax).exp();
        z += weight_of(b) * *y;
    }
    let inv_z = R::ONE / z;
    scratch.y.iter_mut().for_each(|y| *y *= inv_z);
    // loss, usage and g_j = ∂L/∂y_j
    let mut loss = R::ZERO;
    let mut usage = R::ZERO;
    let mut gy = R::ZERO;
    let omega = |j: usize| match cfg.weight {
        LossWeight::Reward => robot.rewards[j],
        LossWeight::Bid => robot.bids[j],
    };
    let take = |y: R| match cfg.take_cap {
        TakeCap::None => (y, R::ONE),
        TakeCap::Clip if y < R::ONE => (y, R::ONE),
        TakeCap::Clip => (R::ONE, R::ZERO),
    };
    for (j, &y) in scratch.y.iter().enumerate() {
        let (c, dc) = take(y);
        loss += omega(j) * (R::ONE - c) * qhat[j];
        usage += robot.bids[j] * robot.capacity * y;
        gy += -omega(j) * qhat[j] * dc * y;
    }
    if let Some(dl) = dlogits {
        for (j, (dz, (p, dq))) in dl
            .chunks_exact_mut(BINS)
            .zip(
                scratch
                    .probs
                    .chunks_exact(BINS)
                    .zip(scratch.dqdp.chunks_exact(BINS)),
            )
            .enumerate()
            .take(t)
        {
            let y = scratch.y[j];
            let g = -omega(j) * qhat[j] * take(y).1;
            let ds = y * (g - weight_of(robot.bids[j]) * gy);
            let dquant = ds * (-beta) * dh_factor * h_of(scratch.quant[j]).1;
            // ∂L/∂p = dquant · ∂Q/∂p; softmax Jacobian
            let dot: R = p.iter().zip(dq).map(|(&pv, &g)| pv * g).sum::<R>() * dquant;
            for ((o, &pv), &g) in dz.iter_mut().zip(p).zip(dq) {
                *o = pv * (dquant * g - dot);
            }
        }
    }
    TarValue { loss, usage }
}

/// What a Phase 2 loss sees of one training step.
#[derive(Debug, Clone, Copy)]
pub struct Phase2Context<'a> {
    /// The scenario (world, tasks and every robot's true position).
    pub scenario: &'a ScenarioData,
    /// The validated core view (R̄, ℓ).
    pub core: &'a formica_core::Scenario<'a>,
    /// Bids b_ij in bid units, `N × T` row-major.
    pub bids: &'a [f32],
    /// Phase 2 step index (0-based).
    pub step: usize,
}

/// One Phase 2 step's report.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Phase2Step {
    /// The loss value.
    pub loss: f64,
    /// The dual variable after the step (0 for losses without one).
    pub lambda: f64,
    /// Capacity usage Σ b x̃ of the step (bid units; 0 if not applicable).
    pub usage: f64,
}

/// A Phase 2 (decision-focused) loss: given the logits of every task, its value and
/// `∂L/∂logits`. The trainer runs the network forward, calls [`Phase2Loss::step`], runs the
/// backward pass on `dlogits` and takes an Adam step. Implement this trait (and a
/// `Phase2LossConfig` variant in `train.rs`) to plug in another loss; check its gradient with
/// [`crate::gradcheck`].
pub trait Phase2Loss {
    /// Short name for logs.
    fn name(&self) -> &'static str;
    /// Value of one training step and its gradient (`dlogits`, `T × B`, overwritten); may
    /// update internal state (the dual variable) and draw from `rng` (the random robot).
    fn step(
        &mut self,
        ctx: &Phase2Context<'_>,
        logits: &[f32],
        dlogits: &mut [f32],
        rng: &mut dyn RngCore,
    ) -> Phase2Step;
    /// A deterministic value of the loss for reporting (no state change, no gradient).
    fn value(&mut self, ctx: &Phase2Context<'_>, logits: &[f32]) -> f64;
}

/// The paper's TAR loss (one random robot per step) with its dual variable λ.
#[derive(Debug, Clone)]
pub struct Tar {
    /// Constants and readings.
    pub cfg: TarConfig,
    /// Dual variable (starts at 0, Algorithm 1).
    pub lambda: f64,
    scratch: TarScratch<f32>,
}

impl Tar {
    /// A TAR loss with λ = 0.
    pub fn new(cfg: TarConfig) -> Self {
        Self {
            cfg,
            lambda: 0.0,
            scratch: TarScratch::default(),
        }
    }

    fn robot_value(
        &mut self,
        ctx: &Phase2Context<'_>,
        k: usize,
        logits: &[f32],
        dlogits: Option<&mut [f32]>,
    ) -> TarValue<f32> {
        let t = ctx.scenario.tasks.len();
        let bids = &ctx.bids[k * t..(k + 1) * t];
        let rewards: Vec<f32> = ctx.scenario.tasks.iter().map(|t| t.reward).collect();
        let robot = TarRobot {
            bids,
            rewards: &rewards,
            to_normalised: ctx.core.to_normalised(),
            capacity: ctx.scenario.robots[k].capacity,
            lambda: self.lambda as f32,
        };
        let cov = Coverage::FromDensities(ctx.scenario.world.robots);
        tar(&self.cfg, &robot, logits, cov, &mut self.scratch, dlogits)
    }
}

impl Phase2Loss for Tar {
    fn name(&self) -> &'static str {
        "tar"
    }

    fn step(
        &mut self,
        ctx: &Phase2Context<'_>,
        logits: &[f32],
        dlogits: &mut [f32],
        rng: &mut dyn RngCore,
    ) -> Phase2Step {
        let k = rng.random_range(0..ctx.scenario.robots.len());
        let v = self.robot_value(ctx, k, logits, Some(dlogits));
        let c = f64::from(ctx.scenario.robots[k].capacity);
        self.lambda += f64::from(self.cfg.eta) * (f64::from(v.usage) - c);
        Phase2Step {
            loss: f64::from(v.loss),
            lambda: self.lambda,
            usage: f64::from(v.usage),
        }
    }

    /// Mean TAR over every robot of the scenario at the current λ.
    fn value(&mut self, ctx: &Phase2Context<'_>, logits: &[f32]) -> f64 {
        let n = ctx.scenario.robots.len();
        let total: f64 = (0..n)
            .map(|k| f64::from(self.robot_value(ctx, k, logits, None).loss))
            .sum();
        total / n.max(1) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use formica_core::quantile::soft_quantile;

    fn softmaxed(seed: u64) -> Vec<f64> {
        let mut s = seed;
        let z: Vec<f64> = (0..BINS)
            .map(|_| {
                s = s.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                ((s >> 11) as f64 / (1u64 << 53) as f64 - 0.5) * 8.0
            })
            .collect();
        let mut p = vec![0.0; BINS];
        softmax_rows(&z, BINS, &mut p);
        p
    }

    #[test]
    fn soft_quantile_matches_the_core() {
        for seed in 0..20 {
            let p = softmaxed(seed);
            let d: Density = std::array::from_fn(|k| p[k] as f32);
            for &(q, gamma) in &[(0.7, 0.08), (0.3, 0.02), (0.95, 0.2)] {
                let mut g = vec![0.0; BINS];
                let host = soft_quantile_grad(&p, q, gamma, &mut g);
                let core = f64::from(soft_quantile(&d, q as f32, gamma as f32));
                assert!(
                    (host / core - 1.0).abs() < 1e-4,
                    "seed {seed} q {q} γ {gamma}: host {host} core {core}"
                );
            }
        }
    }

    #[test]
    fn soft_quantile_gradient_matches_finite_differences() {
        // includes tiny bins (the limit branch): logits spread over 8 units
        for seed in 0..5 {
            let p = softmaxed(100 + seed);
            let mut g = vec![0.0; BINS];
            soft_quantile_grad(&p, 0.7, 0.08, &mut g);
            let h = 1e-7;
            for k in 0..BINS {
                let (mut a, mut b) = (p.clone(), p.clone());
                a[k] += h;
                b[k] -= h;
                let mut scratch = vec![0.0; BINS];
                let fd = (soft_quantile_grad(&a, 0.7, 0.08, &mut scratch)
                    - soft_quantile_grad(&b, 0.7, 0.08, &mut scratch))
                    / (2.0 * h);
                assert!(
                    (fd - g[k]).abs() <= 1e-5 * (1.0 + fd.abs()),
                    "bin {k}: fd {fd} analytic {}",
                    g[k]
                );
            }
        }
    }

    #[test]
    fn cross_entropy_of_the_target_itself_is_its_entropy() {
        let p = softmaxed(7);
        let logits: Vec<f64> = p.iter().map(|v| v.ln()).collect();
        let mut d = vec![0.0; BINS];
        let ce = cross_entropy(&logits, &p, BINS, Some(&mut d));
        let entropy: f64 = -p.iter().map(|v| v * v.ln()).sum::<f64>();
        assert!((ce - entropy).abs() < 1e-12);
        assert!(d.iter().all(|v| v.abs() < 1e-12));
    }

    #[test]
    fn capacity_true_normalisation_uses_exactly_the_capacity() {
        let bids = [0.1f64, 0.3, 0.05, 0.2];
        let rewards = [10.0, 20.0, 6.0, 15.0];
        let logits: Vec<f64> = (0..4 * BINS).map(|i| ((i * 7) % 11) as f64 * 0.1).collect();
        let qhat = [0.5, 0.9, 0.1, 0.7];
        let robot = TarRobot {
            bids: &bids,
            rewards: &rewards,
            to_normalised: 4.0,
            capacity: 0.5,
            lambda: 0.0,
        };
        let mut s = TarScratch::default();
        let v = tar(
            &TarConfig::PAPER,
            &robot,
            &logits,
            Coverage::Given(&qhat),
            &mut s,
            None,
        );
        assert!((v.usage - 0.5).abs() < 1e-12, "{v:?}");
        let unit = TarConfig {
            normalisation: Normalisation::Unit,
            ..TarConfig::PAPER
        };
        let v = tar(&unit, &robot, &logits, Coverage::Given(&qhat), &mut s, None);
        assert!(v.usage < 0.5 * 0.3 + 1e-12);
    }
}
