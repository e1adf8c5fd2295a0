//! The two-phase trainer of the density model (paper §3.4, Algorithm 1; SPEC.md §5;
//! docs/training.md): Phase 1 supervised cross-entropy against per-task targets
//! ([`Phase1Target`]: the empirical bid histograms of the paper, or the equilibrium
//! accepted-bid distributions of the [`crate::mfe`] teacher for `--preset best`), Phase 2
//! decision-focused through a pluggable [`Phase2Loss`] (the paper's TAR, or the swarm loss of
//! [`crate::swarm_loss`]), both with Adam.
//!
//! Scenarios: with histogram targets step i of Phase 1 is scenario i of `Domain::Train` and
//! seed `seed`; with teacher targets it is pool scenario `i mod pool` (the targets of the
//! `pool` scenarios 0…pool−1 are computed once, before the steps). Step i of Phase 2 is
//! scenario `s₁ + i`, s₁ the number of distinct Phase 1 scenarios; the validation set is
//! scenarios `VALIDATION_BASE + v` of the same domain and seed, never used for a step.
//! Evaluation uses `Domain::Eval`, so training never sees an evaluation scenario. The steps
//! are single-threaded with a fixed order of operations (the teacher parallelises over its
//! virtual robots with a split-independent result): the same config gives the same
//! checkpoint bytes.
//!
//! Cost per step (robot shape, T = 64): ≈ 0.2 M multiply-adds forward and ≈ 0.4 M backward;
//! measured figures are in docs/training.md (`formica-host train --bench`).

use crate::calibrate::Rounding;
use crate::checkpoint::Checkpoint;
use crate::formica::DeployRule;
use crate::loss::{cross_entropy, Phase2Context, Phase2Loss, Tar, TarConfig};
use crate::mfe::{equilibrium_targets, MfeConfig, MfeError};
use crate::nn::{features_into, Net, NnError, Workspace};
use crate::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use crate::swarm_loss::{Sampled, SampledConfig, Swarm, SwarmConfig};
use formica_core::density::histogram;
use formica_core::grid::{Density, BINS};
use formica_core::model::{Shape, ROBOT_SHAPE};
use formica_core::quant::layout::{act as act_kind, block_tensor};
use formica_core::quantile::QuantileRule;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// First scenario index of the validation set (far beyond any step index).
pub const VALIDATION_BASE: u64 = 1 << 40;

/// Named hyper-parameter sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
pub enum TrainPreset {
    /// The paper's Algorithm 1 with our readings of its open points (docs/training.md).
    Paper,
    /// Equilibrium teacher targets, the swarm loss and the marginal-value rule
    /// (docs/training.md, "The `best` preset").
    Best,
}

/// Adam's constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AdamConfig {
    /// First-moment decay β₁.
    pub beta1: f32,
    /// Second-moment decay β₂.
    pub beta2: f32,
    /// Denominator guard ε.
    pub eps: f32,
    /// Start Phase 2 with fresh moments (true) or keep Phase 1's.
    pub reset_between_phases: bool,
}

impl AdamConfig {
    /// Kingma & Ba's defaults (β₁ = 0.9, β₂ = 0.999, ε = 1e-8); moments reset per phase.
    pub const DEFAULT: Self = Self {
        beta1: 0.9,
        beta2: 0.999,
        eps: 1e-8,
        reset_between_phases: true,
    };
}

/// What Phase 1 fits the densities to.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Phase1Target {
    /// Per task, the histogram of b'_ij over all N robots of the step's scenario (paper
    /// §3.4, SPEC.md §2): one fresh scenario per step.
    Histogram,
    /// Per task, the equilibrium distribution F_j of ONE robot's accepted normalised bid
    /// (bin 0 also holds "not taken"), [`crate::mfe::equilibrium_targets`], on a pool of
    /// training scenarios computed once and cycled through.
    Equilibrium {
        /// Scenarios in the pool (at most the Phase 1 steps are used).
        pool: u32,
        /// The teacher's Frank–Wolfe settings.
        mfe: MfeConfig,
    },
}

/// Phase 1: supervised cross-entropy.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Phase1Config {
    /// Steps p₁.
    pub steps: u32,
    /// Learning rate α.
    pub lr: f32,
    /// The targets.
    pub target: Phase1Target,
}

impl Phase1Config {
    /// Distinct training scenarios Phase 1 uses (indices 0…n−1); Phase 2 starts after them.
    pub fn scenarios(&self) -> u32 {
        match self.target {
            Phase1Target::Histogram => self.steps,
            Phase1Target::Equilibrium { pool, .. } => pool.min(self.steps),
        }
    }
}

/// Which loss Phase 2 minimises. Add a variant (and its [`Phase2Loss`]) to plug in another.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Phase2LossConfig {
    /// The paper's Task Allocation Regret of one random robot per step.
    Tar(TarConfig),
    /// The exact expected swarm objective under the soft marginal-value policy of every robot
    /// ([`crate::swarm_loss`]).
    Swarm(SwarmConfig),
    /// The sampled objective of the deployed randomised marginal rule with a score-function
    /// gradient ([`crate::swarm_loss::sampled_loss`]).
    Sampled(SampledConfig),
}

impl Phase2LossConfig {
    /// A fresh loss (state such as λ starts at its initial value).
    pub fn build(&self) -> Box<dyn Phase2Loss> {
        match self {
            Phase2LossConfig::Tar(c) => Box::new(Tar::new(*c)),
            Phase2LossConfig::Swarm(c) => Box::new(Swarm::new(*c)),
            Phase2LossConfig::Sampled(c) => Box::new(Sampled::new(*c)),
        }
    }
}

/// Phase 2: decision-focused.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Phase2Config {
    /// Steps p₂.
    pub steps: u32,
    /// Learning rate (Algorithm 1 uses the same α in both phases).
    pub lr: f32,
    /// The loss.
    pub loss: Phase2LossConfig,
    /// Weight of the Phase 1 cross-entropy added to the Phase 2 loss on the same scenario
    /// (0 in the paper; a positive weight anchors the densities, docs/training.md).
    pub ce_anchor: f32,
}

/// The `best` preset's starting deployment noise: the robot's logistic perturbation of v/b'
/// has scale 1/β. The preset then fits β(N) on its selection scenarios ([`Selection::betas`]);
/// this value is what `--fit-betas none` deploys (docs/training.md, "The deployed β").
pub const BEST_DEPLOY_BETA: f32 = 300.0;

/// A further scenario family for training besides [`TrainConfig::scenario`]: its own teacher
/// pool (Phase 1) and its share of the Phase 2 steps, so that the swarm-size features
/// (ln N, 1/ℓ) vary during training instead of being constants the network extrapolates
/// from (docs/training.md, "Why single-scale models collapse at N = 256").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TrainScale {
    /// The family's generator parameters.
    pub params: ScenarioParams,
    /// Teacher-pool scenarios of this family (Phase 1 cycles through every pool).
    pub pool: u32,
    /// Phase 2 steps on this family (in addition to [`Phase2Config::steps`] on the base
    /// family; the steps of all families are interleaved evenly).
    pub phase2_steps: u32,
}

/// Everything that determines a training run (and so its checkpoint bytes).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// The preset these values started from.
    pub preset: TrainPreset,
    /// Training seed: scenarios, initial weights and robot draws.
    pub seed: u64,
    /// Scenario generator parameters of the base family (the small preset); validation
    /// and the paper's histogram targets use it.
    pub scenario: ScenarioParams,
    /// Further families trained on (teacher targets only; empty for `paper`).
    pub scales: Vec<TrainScale>,
    /// Model shape.
    pub shape: Shape,
    /// Phase 1.
    pub phase1: Phase1Config,
    /// Phase 2.
    pub phase2: Phase2Config,
    /// Adam.
    pub adam: AdamConfig,
    /// How the deployed policy turns a density into ĥ.
    pub deploy: DeployRule,
    /// Validation scenarios for the before/after losses.
    pub validation: u32,
    /// Restarts and the selection among them.
    pub selection: Selection,
}

/// Several restarts of both phases, the best kept by its deployed objective on held-out
/// training-domain scenarios of every family ([`train`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    /// Restarts (1: a single run, no selection).
    pub restarts: u32,
    /// Selection scenarios of the base family.
    pub base_scenarios: u32,
    /// Selection scenarios of each further family.
    pub family_scenarios: u32,
    /// Candidate deployment steepnesses β of the randomised marginal rule. Non-empty: each
    /// restart's β is chosen per family on its selection scenarios and the checkpoint
    /// deploys `β(N) = β₀ (N/N₀)^κ` through the base family's choice (N₀, β₀) and, with
    /// further families, the least-squares slope κ of ln β against ln N (clamped to
    /// [0, 2]); empty: the configured rule is deployed as it is.
    pub betas: Vec<f32>,
    /// Keep only a restart whose 8-bit blob (`export --act-bits 8`) keeps int8 parity with
    /// its float model on the selection scenarios of every family ([`Parity::holds`]): the
    /// restarts are checked in the order of their scores and the first that holds is kept
    /// (the best-scoring one if none does).
    pub int8_parity: bool,
}

impl Selection {
    /// One run, no selection.
    pub const SINGLE: Self = Self {
        restarts: 1,
        base_scenarios: 0,
        family_scenarios: 0,
        betas: Vec::new(),
        int8_parity: false,
    };

    /// Whether there is anything to score (restarts to choose from or a β to fit).
    pub fn active(&self) -> bool {
        self.restarts > 1 || !self.betas.is_empty()
    }
}

impl TrainConfig {
    /// A preset's configuration for `seed`.
    pub fn preset(preset: TrainPreset, seed: u64) -> Self {
        match preset {
            TrainPreset::Paper => Self {
                preset,
                seed,
                scenario: ScenarioParams::preset(Preset::Small),
                scales: Vec::new(),
                shape: ROBOT_SHAPE,
                phase1: Phase1Config {
                    steps: 400,
                    lr: 3e-3,
                    target: Phase1Target::Histogram,
                },
                phase2: Phase2Config {
                    steps: 1200,
                    lr: 3e-3,
                    loss: Phase2LossConfig::Tar(TarConfig::PAPER),
                    ce_anchor: 0.0,
                },
                adam: AdamConfig::DEFAULT,
                deploy: DeployRule::Quantile(QuantileRule {
                    level: TarConfig::PAPER.level,
                    shift: TarConfig::PAPER.shift,
                }),
                validation: 16,
                selection: Selection::SINGLE,
            },
            TrainPreset::Best => Self {
                preset,
                seed,
                scenario: ScenarioParams::preset(Preset::Small),
                scales: best_scales(),
                shape: ROBOT_SHAPE,
                phase1: Phase1Config {
                    steps: 400,
                    lr: 3e-3,
                    target: Phase1Target::Equilibrium {
                        pool: 64,
                        mfe: MfeConfig::fast(),
                    },
                },
                phase2: Phase2Config {
                    steps: 1200,
                    lr: 1e-3,
                    loss: Phase2LossConfig::Swarm(SwarmConfig::BEST),
                    ce_anchor: 0.0,
                },
                adam: AdamConfig::DEFAULT,
                deploy: DeployRule::RandomisedMarginal {
                    beta: BEST_DEPLOY_BETA,
                    seed: 0,
                },
                validation: 16,
                selection: Selection {
                    restarts: 3,
                    base_scenarios: 64,
                    family_scenarios: 8,
                    betas: vec![100.0, 200.0, 400.0, 1000.0, 3000.0],
                    int8_parity: true,
                },
            },
        }
    }

    /// Phase 2 steps over every family.
    pub fn phase2_steps(&self) -> u32 {
        self.scales
            .iter()
            .fold(self.phase2.steps, |a, s| a.saturating_add(s.phase2_steps))
    }

    /// Checks every value for range.
    ///
    /// # Errors
    /// [`TrainError::InvalidConfig`] naming the first bad value.
    pub fn check(&self) -> Result<(), TrainError> {
        let bad = |what: &str| Err(TrainError::InvalidConfig(what.to_string()));
        let pos = |v: f32| v.is_finite() && v > 0.0;
        if !self.shape.is_supported() {
            return bad("model shape");
        }
        if !(self.phase2.ce_anchor.is_finite() && self.phase2.ce_anchor >= 0.0) {
            return bad("cross-entropy anchor must be finite and ≥ 0");
        }
        if !pos(self.phase1.lr) || !pos(self.phase2.lr) {
            return bad("learning rates must be finite and > 0");
        }
        let a = &self.adam;
        if !(0.0..1.0).contains(&a.beta1) || !(0.0..1.0).contains(&a.beta2) || !pos(a.eps) {
            return bad("Adam constants (β₁, β₂ in [0, 1), ε > 0)");
        }
        if self.scenario.tasks == 0 || self.scenario.robots == 0 {
            return bad("scenario needs tasks and robots");
        }
        if self.scenario.tasks > crate::policy::HOST_MAX_TASKS {
            return bad("too many tasks");
        }
        let sel = &self.selection;
        if sel.restarts == 0 || sel.restarts > 64 {
            return bad("restarts must be between 1 and 64");
        }
        if sel.active() && sel.base_scenarios == 0 {
            return bad("a selection needs base-family selection scenarios");
        }
        if sel.betas.iter().any(|&b| !pos(b)) {
            return bad("every candidate deployment β must be finite and > 0");
        }
        if !sel.betas.is_empty()
            && !matches!(
                self.deploy,
                DeployRule::RandomisedMarginal { .. } | DeployRule::ScaledRandomisedMarginal { .. }
            )
        {
            return bad("fitting β needs the randomised marginal rule");
        }
        if self.scales.len() > 15 {
            return bad("at most 15 further training families");
        }
        for sc in &self.scales {
            if sc.params.tasks == 0 || sc.params.robots == 0 {
                return bad("a training family needs tasks and robots");
            }
            if sc.params.tasks > crate::policy::HOST_MAX_TASKS {
                return bad("a training family has too many tasks");
            }
            if sc.pool > 0 && matches!(self.phase1.target, Phase1Target::Histogram) {
                return bad("further training families need teacher targets");
            }
            if formica_core::World::check(&sc.params.world()).is_err() {
                return bad("a training family's world is invalid");
            }
        }
        match &self.phase2.loss {
            Phase2LossConfig::Tar(c) => {
                if !pos(c.beta) || !pos(c.gamma) || !c.eta.is_finite() || c.eta < 0.0 {
                    return bad("TAR: β and γ must be > 0, η ≥ 0");
                }
                if !(0.0..=1.0).contains(&c.level) || !c.shift.is_finite() {
                    return bad("TAR: q_h in [0, 1], Δb' finite");
                }
            }
            Phase2LossConfig::Swarm(c) => {
                if !c.is_valid() {
                    return bad("swarm loss: β must be finite and > 0");
                }
            }
            Phase2LossConfig::Sampled(c) => {
                if !c.is_valid() {
                    return bad("sampled loss: β must be finite and > 0, at least 2 samples");
                }
            }
        }
        if let Phase1Target::Equilibrium { pool, mfe } = &self.phase1.target {
            if *pool == 0 && self.phase1.steps > 0 {
                return bad("teacher pool must hold at least one scenario");
            }
            if mfe.check().is_err() {
                return bad("teacher (MFE) settings");
            }
        }
        match self.deploy {
            DeployRule::Quantile(r) => {
                if r.check().is_err() {
                    return bad("deployment quantile rule");
                }
            }
            DeployRule::Marginal { sigma, .. } => {
                if !(sigma.is_finite() && sigma >= 0.0) {
                    return bad("deployment noise σ must be finite and ≥ 0");
                }
            }
            DeployRule::RandomisedMarginal { beta, .. } => {
                if !pos(beta) {
                    return bad("deployment β must be finite and > 0");
                }
            }
            DeployRule::ScaledRandomisedMarginal {
                beta,
                robots,
                exponent,
                ..
            } => {
                let scale = crate::formica::BetaScale { robots, exponent };
                if !pos(beta) || !scale.is_valid() {
                    return bad("deployment β must be > 0, its reference N ≥ 1, |κ| ≤ 4");
                }
            }
        }
        Ok(())
    }
}

/// Errors of training.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// A hyper-parameter is out of range.
    #[error("invalid training configuration: {0}")]
    InvalidConfig(String),
    /// The model shape is unsupported.
    #[error(transparent)]
    Nn(#[from] NnError),
    /// A generated scenario was refused by the core.
    #[error("scenario: {0}")]
    Core(#[from] formica_core::Error),
    /// The equilibrium teacher failed on a training scenario.
    #[error("teacher: {0}")]
    Teacher(#[from] MfeError),
    /// The loss became NaN or infinite.
    #[error("phase {phase} step {step}: loss is not finite ({loss})")]
    Diverged {
        /// 1 or 2.
        phase: u8,
        /// Step index.
        step: u32,
        /// The value.
        loss: f64,
    },
    /// Writing an output failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Drawing the loss curve failed.
    #[error("plot {path}: {reason}")]
    Plot {
        /// The file.
        path: String,
        /// The cause.
        reason: String,
    },
}

/// One step's record (a CSV row).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    /// 1 or 2.
    pub phase: u8,
    /// Step within the phase (0-based).
    pub step: u32,
    /// Loss of the step (Phase 1: cross-entropy; Phase 2: the Phase 2 loss).
    pub loss: f64,
    /// Dual variable after the step (Phase 2; 0 in Phase 1).
    pub lambda: f64,
    /// Capacity usage Σ b x̃ of the step (Phase 2; 0 in Phase 1).
    pub usage: f64,
}

/// Validation losses at the three points of a run (mean over the validation scenarios;
/// Phase 2 loss: mean over every robot, λ as at that point).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TrainSummary {
    /// Cross-entropy: initial, after Phase 1, after Phase 2.
    pub cross_entropy: [f64; 3],
    /// Phase 2 loss: initial, after Phase 1, after Phase 2.
    pub phase2_loss: [f64; 3],
    /// λ at the end.
    pub lambda: f64,
    /// Reference: cross-entropy of the analytic mean-field density (AMF, masses floored at
    /// 1e-9) against the same validation histograms.
    pub amf_cross_entropy: f64,
    /// Selection score of every restart (mean over families of the deployed objective over
    /// greedy's), when there was a selection; the kept restart has the highest.
    pub selection: Vec<f64>,
}

/// Wall times of a run (never stored in the checkpoint: they would break reproducibility).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Timing {
    /// Teacher targets (the Phase 1 pool and the validation set), seconds.
    pub teacher: f64,
    /// Phase 1 steps, seconds.
    pub phase1: f64,
    /// Phase 2 steps, seconds.
    pub phase2: f64,
    /// Validation passes, seconds.
    pub validation: f64,
    /// Scoring the restarts on the selection scenarios, seconds.
    pub selection: f64,
    /// Exporting restarts and checking their int8 parity ([`Selection::int8_parity`]), seconds.
    pub parity: f64,
    /// The restarts (both phases, validation and selection of each; they run in parallel),
    /// wall seconds. `phase1`, `phase2`, `validation` and `selection` are summed over the
    /// restarts, so they can add up to more.
    pub restarts: f64,
    /// Everything, seconds.
    pub total: f64,
}

/// The result of [`train`].
#[derive(Debug, Clone)]
pub struct TrainOutcome {
    /// The trained model.
    pub checkpoint: Checkpoint,
    /// Every step.
    pub steps: Vec<StepRecord>,
    /// Wall times.
    pub timing: Timing,
    /// The int8 parity of the restarts checked, `(restart, parity)` in the order checked
    /// (empty without [`Selection::int8_parity`]).
    pub parity: Vec<(u32, Parity)>,
    /// When no restart kept parity: the kept restart after each round of the int8 repair
    /// ([`REPAIR_ROUNDS`]; empty otherwise). The repaired weights are kept if the last round
    /// is [`RepairRound::accepted`], the restart's own otherwise.
    pub repair: Vec<RepairRound>,
}

/// One round of the int8 repair, measured on the selection scenarios.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RepairRound {
    /// The 8-bit blob's parity.
    pub parity: Parity,
    /// The float model's selection score under the kept rule (mean over families of the
    /// mean objective over greedy's).
    pub score: f64,
    /// The restart's own score before the repair.
    pub before: f64,
}

impl RepairRound {
    /// Parity holds and the score lost at most [`REPAIR_SCORE_LOSS`] (relative).
    pub fn accepted(&self) -> bool {
        self.parity.holds() && self.score >= self.before * (1.0 - REPAIR_SCORE_LOSS)
    }
}

/// Largest relative loss of selection score the int8 repair may cost.
pub const REPAIR_SCORE_LOSS: f64 = 0.005;

/// Rounds of the int8 repair: when no restart's 8-bit blob keeps parity, the best-scoring
/// restart is fine-tuned for [`REPAIR_STEPS`] Phase 2 steps per round with its forward on
/// the 8-bit blob's activation grid (quantisation-aware: straight-through gradients,
/// [`Workspace::set_grid`]), and its parity and score are checked after every round; the
/// first round accepted ([`RepairRound::accepted`]) ends it.
pub const REPAIR_ROUNDS: u32 = 6;

/// Phase 2 steps of one round of the int8 repair.
pub const REPAIR_STEPS: u32 = 50;

/// Agreement a kept restart's 8-bit blob must reach with its float model: the share of
/// (robot, task) pairs decided alike (issue 4's bound, docs/quantization.md).
pub const PARITY_AGREEMENT: f64 = 0.995;

/// Largest relative difference of the mean objectives of a kept restart's 8-bit blob and its
/// float model.
pub const PARITY_OBJECTIVE: f64 = 0.005;

/// How a restart's 8-bit blob decides against its float model on the selection scenarios.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parity {
    /// The lowest over the families of the share of (robot, task) pairs decided alike.
    pub agreement: f64,
    /// The largest over the families of `|J_int8 − J_float| / J_float`, J the family's mean
    /// objective.
    pub objective: f64,
}

impl Parity {
    /// Whether both bounds hold ([`PARITY_AGREEMENT`], [`PARITY_OBJECTIVE`]).
    pub fn holds(&self) -> bool {
        self.agreement >= PARITY_AGREEMENT && self.objective <= PARITY_OBJECTIVE
    }
}

/// Adam (Kingma & Ba 2015) with bias correction, f32 state.
#[derive(Debug, Clone)]
pub struct Adam {
    cfg: AdamConfig,
    m: Vec<f32>,
    v: Vec<f32>,
    t: u32,
}

impl Adam {
    /// Zero moments for `n` parameters.
    pub fn new(cfg: AdamConfig, n: usize) -> Self {
        Self {
            cfg,
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// `θ ← θ − lr · m̂ / (√v̂ + ε)`.
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        self.t += 1;
        let (b1, b2) = (self.cfg.beta1, self.cfg.beta2);
        let c1 = 1.0 - f64::from(b1).powi(self.t as i32);
        let c2 = 1.0 - f64::from(b2).powi(self.t as i32);
        let step = (f64::from(lr) / c1) as f32;
        let inv_c2 = (1.0 / c2) as f32;
        for (((p, &g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *p -= step * *m / ((*v * inv_c2).sqrt() + self.cfg.eps);
        }
    }
}

/// What the trainer reports while it runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// A phase starts with this many steps.
    Phase {
        /// 1 or 2.
        phase: u8,
        /// Its steps.
        steps: u32,
    },
    /// A step finished.
    Step(StepRecord),
}

/// One training scenario with everything derived from it.
struct Sample {
    data: ScenarioData,
    bids: Vec<f32>,
    feats: Vec<f32>,
}

impl Sample {
    fn new(params: &ScenarioParams, seed: u64, index: u64) -> Result<Self, TrainError> {
        let data = generate(params, Domain::Train, seed, index);
        let bids = data.bid_matrix();
        let mut feats = Vec::new();
        features_into(&data.core()?, &mut feats);
        Ok(Self { data, bids, feats })
    }

    /// The paper's Phase 1 targets: per task, the histogram of b'_ij over all N robots.
    fn targets(&self, out: &mut Vec<f32>) -> Result<(), TrainError> {
        let core = self.data.core()?;
        let (n, t) = (self.data.robots.len(), self.data.tasks.len());
        let k = core.to_normalised();
        out.clear();
        for j in 0..t {
            let mut h: Density = [0.0; BINS];
            histogram((0..n).map(|i| self.bids[i * t + j] * k), &mut h);
            out.extend_from_slice(&h);
        }
        Ok(())
    }

    /// The Phase 1 targets of `target` for this scenario (`T × B`).
    fn targets_for(&self, target: &Phase1Target, out: &mut Vec<f32>) -> Result<(), TrainError> {
        match target {
            Phase1Target::Histogram => self.targets(out),
            Phase1Target::Equilibrium { mfe, .. } => {
                let d = equilibrium_targets(&self.data, mfe)?;
                out.clear();
                d.iter().for_each(|x| out.extend_from_slice(x));
                Ok(())
            }
        }
    }
}

fn seeded(seed: u64, tag: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(crate::scenario::scenario_seed(Domain::Train, seed, tag))
}

/// Tags of the trainer's own random streams (distinct from every scenario index).
const INIT_STREAM: u64 = u64::MAX;
const ROBOT_STREAM: u64 = u64::MAX - 1;

/// Training scenarios with their Phase 1 targets (the teacher's pool, or the validation set).
struct Targeted {
    samples: Vec<Sample>,
    targets: Vec<Vec<f32>>,
}

impl Targeted {
    /// Scenarios `base + 0 … base + n − 1` of the base family with the targets of `target`.
    fn new(cfg: &TrainConfig, base: u64, n: u32) -> Result<Self, TrainError> {
        let mut out = Self {
            samples: Vec::with_capacity(n as usize),
            targets: Vec::with_capacity(n as usize),
        };
        out.extend(cfg, &cfg.scenario, base, n)?;
        Ok(out)
    }

    /// Appends scenarios `base + 0 … base + n − 1` of `params` with their targets.
    fn extend(
        &mut self,
        cfg: &TrainConfig,
        params: &ScenarioParams,
        base: u64,
        n: u32,
    ) -> Result<(), TrainError> {
        // one scenario per task (the teacher's result does not depend on the threads)
        let done: Vec<(Sample, Vec<f32>)> = (0..u64::from(n))
            .into_par_iter()
            .map(|v| {
                let s = Sample::new(params, cfg.seed, base + v)?;
                let mut t = Vec::new();
                s.targets_for(&cfg.phase1.target, &mut t)?;
                Ok((s, t))
            })
            .collect::<Result<_, TrainError>>()?;
        for (s, t) in done {
            self.samples.push(s);
            self.targets.push(t);
        }
        Ok(())
    }

    /// The base pool followed by every further family's pool, interleaved so that a cycle
    /// through the first k entries visits the families in proportion to their pool sizes.
    fn pool(cfg: &TrainConfig) -> Result<Self, TrainError> {
        let mut parts = vec![Self::new(cfg, 0, cfg.phase1.scenarios())?];
        for (k, sc) in cfg.scales.iter().enumerate() {
            let mut p = Self {
                samples: Vec::new(),
                targets: Vec::new(),
            };
            p.extend(cfg, &sc.params, scale_base(k), sc.pool)?;
            parts.push(p);
        }
        let counts: Vec<u32> = parts.iter().map(|p| p.samples.len() as u32).collect();
        let mut iters: Vec<_> = parts
            .into_iter()
            .map(|p| p.samples.into_iter().zip(p.targets))
            .collect();
        let mut out = Self {
            samples: Vec::new(),
            targets: Vec::new(),
        };
        for family in interleave(&counts) {
            if let Some((s, t)) = iters.get_mut(family).and_then(|it| it.next()) {
                out.samples.push(s);
                out.targets.push(t);
            }
        }
        Ok(out)
    }
}

/// The family of every Phase 2 step: 0 the base family, k ≥ 1 `cfg.scales[k − 1]`.
fn phase2_schedule(cfg: &TrainConfig) -> Vec<usize> {
    let counts: Vec<u32> = core::iter::once(cfg.phase2.steps)
        .chain(cfg.scales.iter().map(|s| s.phase2_steps))
        .collect();
    interleave(&counts)
}

/// The further families of `--preset best`: a mid-size swarm between the small and the
/// large preset (docs/training.md, "Training across swarm sizes").
pub fn best_scales() -> Vec<TrainScale> {
    let small = ScenarioParams::preset(Preset::Small);
    vec![TrainScale {
        params: ScenarioParams {
            robots: 64,
            tasks: 512,
            width: 950.0,
            height: 632.0,
            ..small
        },
        pool: 16,
        phase2_steps: 300,
    }]
}

/// First scenario index of further family `k` (far from the base family's indices and from
/// [`VALIDATION_BASE`]).
fn scale_base(k: usize) -> u64 {
    (k as u64 + 1) << 36
}

/// An even interleaving of families with `counts[f]` items each: the sequence of family
/// indices (length Σ counts) that at every prefix has taken from each family as close to
/// its share as possible (largest remaining deficit first, ties to the lower index).
fn interleave(counts: &[u32]) -> Vec<usize> {
    let total: u64 = counts.iter().map(|&c| u64::from(c)).sum();
    let mut taken = vec![0u64; counts.len()];
    let mut out = Vec::with_capacity(total as usize);
    for i in 1..=total {
        // deficit of family f after i items: counts[f]·i/total − taken[f], compared exactly
        let pick = (0..counts.len())
            .filter(|&f| taken[f] < u64::from(counts[f]))
            .max_by(|&a, &b| {
                let da = i128::from(counts[a]) * i128::from(i) - i128::from(taken[a] * total);
                let db = i128::from(counts[b]) * i128::from(i) - i128::from(taken[b] * total);
                da.cmp(&db).then(b.cmp(&a))
            });
        if let Some(f) = pick {
            taken[f] += 1;
            out.push(f);
        }
    }
    out
}

/// Mean validation losses of `params`.
fn validate(
    val: &Targeted,
    net: &Net,
    params: &[f32],
    loss2: &mut dyn Phase2Loss,
    ws: &mut Workspace<f32>,
) -> Result<(f64, f64), TrainError> {
    let (mut ce, mut l2) = (0.0, 0.0);
    for (s, targets) in val.samples.iter().zip(&val.targets) {
        net.forward(params, &s.feats, ws);
        ce += f64::from(cross_entropy(ws.logits(), targets, BINS, None));
        let core = s.data.core()?;
        let ctx = Phase2Context {
            scenario: &s.data,
            core: &core,
            bids: &s.bids,
            step: 0,
        };
        l2 += loss2.value(&ctx, ws.logits());
    }
    let n = val.samples.len().max(1) as f64;
    Ok((ce / n, l2 / n))
}

/// Mean cross-entropy of the AMF density against the validation targets.
fn amf_cross_entropy(val: &Targeted) -> Result<f64, TrainError> {
    let mut total = 0.0;
    for (s, targets) in val.samples.iter().zip(&val.targets) {
        let core = s.data.core()?;
        let t = s.data.tasks.len();
        for (task, rho) in s.data.tasks.iter().zip(targets.chunks_exact(BINS)) {
            let mut d: Density = [0.0; BINS];
            formica_core::density::amf_density(&core, task, &mut d);
            let ce: f64 = rho
                .iter()
                .zip(&d)
                .map(|(&r, &m)| -f64::from(r) * f64::from(m).max(1e-9).ln())
                .sum();
            total += ce / t as f64;
        }
    }
    Ok(total / val.samples.len().max(1) as f64)
}

/// Trains a model. `progress` sees every phase start and step (of every restart).
///
/// With [`Selection::restarts`] > 1 the two phases run once per restart, from initial
/// weights and robot draws of streams derived from the seed (restart 0 is the single run),
/// and the restart whose deployed policy scores best on the selection scenarios (training
/// domain, never a step's or the loss validation's) is kept: the same seed still gives the
/// same bytes.
///
/// # Errors
/// [`TrainError`] for a bad configuration or a diverging loss.
pub fn train(
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(Progress),
) -> Result<TrainOutcome, TrainError> {
    cfg.check()?;
    let start = Instant::now();
    let net = Net::new(cfg.shape)?;
    let mut timing = Timing::default();

    let t0 = Instant::now();
    let val = Targeted::new(cfg, VALIDATION_BASE, cfg.validation)?;
    let pool = match cfg.phase1.target {
        Phase1Target::Histogram => None,
        Phase1Target::Equilibrium { .. } => Some(Targeted::pool(cfg)?),
    };
    if pool.is_some() {
        timing.teacher = t0.elapsed().as_secs_f64();
    }
    let t0 = Instant::now();
    let amf_ce = amf_cross_entropy(&val)?;
    let selection = SelectionSet::new(cfg)?;
    timing.validation += t0.elapsed().as_secs_f64();

    // The restarts are independent (own initial weights and robot streams, shared targets),
    // so they run on threads of their own; restart 0 runs here and reports progress. The
    // result does not depend on the threads: the kept restart is the first best in order.
    let restarts = if cfg.selection.active() {
        cfg.selection.restarts.max(1)
    } else {
        1
    };
    let t0 = Instant::now();
    let run = |restart: u32, progress: &mut dyn FnMut(Progress)| -> Result<Scored, TrainError> {
        let mut ws = Workspace::new();
        let fit = fit_once(cfg, &net, restart, pool.as_ref(), &val, &mut ws, progress)?;
        if !cfg.selection.active() {
            return Ok((0.0, cfg.deploy, fit, 0.0));
        }
        let t0 = Instant::now();
        let (score, rule) = selection.score(cfg, &fit.params)?;
        Ok((score, rule, fit, t0.elapsed().as_secs_f64()))
    };
    let results: Vec<Result<Scored, TrainError>> = std::thread::scope(|scope| {
        let others: Vec<_> = (1..restarts)
            .map(|r| scope.spawn(move || run(r, &mut |_| {})))
            .collect();
        let mut all = vec![run(0, progress)];
        for h in others {
            all.push(h.join().unwrap_or_else(|_| {
                Err(TrainError::InvalidConfig(
                    "a restart's thread panicked".into(),
                ))
            }));
        }
        all
    });
    timing.restarts = t0.elapsed().as_secs_f64();
    let mut fits: Vec<(f64, DeployRule, Fit)> = Vec::new();
    let mut scores = Vec::new();
    for result in results {
        let (score, rule, fit, seconds) = result?;
        timing.phase1 += fit.phase1_seconds;
        timing.phase2 += fit.phase2_seconds;
        timing.validation += fit.validation_seconds;
        timing.selection += seconds;
        if cfg.selection.active() {
            scores.push(score);
        }
        fits.push((score, rule, fit));
    }
    // by score, the first best in restart order first
    let mut order: Vec<usize> = (0..fits.len()).collect();
    order.sort_by(|&a, &b| fits[b].0.total_cmp(&fits[a].0).then(a.cmp(&b)));
    let mut keep = order.first().copied();
    let mut parity = Vec::new();
    // the best-scoring restart's score under its rule and its 8-bit export report
    let mut kept_check = None;
    if cfg.selection.int8_parity && cfg.selection.active() {
        let t0 = Instant::now();
        for &k in &order {
            let (p, score, report) = selection.parity_full(
                cfg,
                &fits[k].2.params,
                fits[k].1,
                &crate::export::ExportConfig::for_bits(8),
            )?;
            parity.push((k as u32, p));
            if keep == Some(k) {
                kept_check = Some((score, report));
            }
            if p.holds() {
                keep = Some(k);
                break;
            }
        }
        timing.parity = t0.elapsed().as_secs_f64();
    }
    let mut repair = Vec::new();
    let missed = parity.last().is_some_and(|(_, p)| !p.holds());
    if let (true, Some(k), Some(check)) = (missed, keep, kept_check) {
        let t0 = Instant::now();
        let (_, rule, fit) = &mut fits[k];
        let mut ws = Workspace::new();
        let (repaired, rounds) = int8_repair(cfg, &net, &fit.params, *rule, &selection, check)?;
        repair = rounds;
        if let Some((params, steps)) = repaired {
            fit.params = params;
            // Phase 2's records go on where Phase 2 ended
            let base = cfg.phase2_steps();
            fit.steps.extend(steps.into_iter().map(|r| StepRecord {
                step: base + r.step,
                ..r
            }));
            let mut loss2 = cfg.phase2.loss.build();
            (fit.summary.cross_entropy[2], fit.summary.phase2_loss[2]) =
                validate(&val, &net, &fit.params, &mut *loss2, &mut ws)?;
        }
        timing.parity += t0.elapsed().as_secs_f64();
    }
    let Some((_, deploy, fit)) = keep.map(|k| fits.swap_remove(k)) else {
        return Err(TrainError::InvalidConfig("no restart ran".into()));
    };
    let mut summary = fit.summary;
    summary.amf_cross_entropy = amf_ce;
    summary.selection = scores;
    timing.total = start.elapsed().as_secs_f64();
    Ok(TrainOutcome {
        checkpoint: Checkpoint {
            shape: cfg.shape,
            config: TrainConfig {
                deploy,
                ..cfg.clone()
            },
            seed: cfg.seed,
            weights: fit.params,
            summary,
        },
        steps: fit.steps,
        timing,
        parity,
        repair,
    })
}

/// The next Phase 2 sample of `family` (0 the base scenario, k the k-th extra scale): the
/// base family's scenarios continue after its pool, family k's after its own pool, and with
/// `after_phase2` (the int8 repair) after Phase 2's samples too; `next` counts the samples
/// drawn per family.
fn phase2_sample(
    cfg: &TrainConfig,
    family: usize,
    next: &mut [u64],
    after_phase2: bool,
) -> Result<Sample, TrainError> {
    let n = next.get(family).copied().unwrap_or(0);
    let s = match family.checked_sub(1).and_then(|k| cfg.scales.get(k)) {
        Some(sc) => {
            let skip = if after_phase2 {
                u64::from(sc.phase2_steps)
            } else {
                0
            };
            Sample::new(
                &sc.params,
                cfg.seed,
                scale_base(family - 1) + u64::from(sc.pool) + skip + n,
            )?
        }
        None => {
            let skip = if after_phase2 {
                u64::from(cfg.phase2.steps)
            } else {
                0
            };
            Sample::new(
                &cfg.scenario,
                cfg.seed,
                u64::from(cfg.phase1.scenarios()) + skip + n,
            )?
        }
    };
    if let Some(c) = next.get_mut(family) {
        *c += 1;
    }
    Ok(s)
}

/// One Phase 2 step's loss on sample `s`: the forward, then the loss's value and its
/// gradient with respect to the logits in `dlogits` (Phase 2 and the int8 repair).
#[allow(clippy::too_many_arguments)]
fn phase2_step(
    net: &Net,
    params: &[f32],
    s: &Sample,
    step: u32,
    loss2: &mut dyn Phase2Loss,
    ws: &mut Workspace<f32>,
    dlogits: &mut Vec<f32>,
    rng: &mut ChaCha8Rng,
) -> Result<crate::loss::Phase2Step, TrainError> {
    net.forward(params, &s.feats, ws);
    let core = s.data.core()?;
    let ctx = Phase2Context {
        scenario: &s.data,
        core: &core,
        bids: &s.bids,
        step: step as usize,
    };
    dlogits.resize(ws.logits().len(), 0.0);
    Ok(loss2.step(&ctx, ws.logits(), dlogits, rng))
}

/// Repaired weights and the repair's step records.
type Repaired = (Vec<f32>, Vec<StepRecord>);

/// The random stream of the int8 repair's robot draws.
const REPAIR_STREAM: u64 = u64::MAX - 2;

/// The 8-bit blob's activation grid from its export report (the exporter's scales). The
/// `MAB_a` keys get none: the quantised model folds them into its scores and never stores
/// them (docs/quantization.md).
fn int8_grid(report: &crate::export::ExportReport) -> Rounding {
    let mut act: Vec<Option<f64>> = report.scales.iter().map(|(_, s)| Some(*s)).collect();
    for l in 0..formica_core::model::LAYERS {
        if let Some(a) = act.get_mut(block_tensor(l, act_kind::A_K)) {
            *a = None;
        }
    }
    Rounding {
        amax: f64::from(i8::MAX),
        input: report.input_scales.map(Some),
        act,
    }
}

/// The int8 repair ([`REPAIR_ROUNDS`]) of `params`, whose score and 8-bit export report the
/// gate measured (`before`, `report`): quantisation-aware fine-tuning with
/// Phase 2's loss on the forward of the 8-bit blob's activation grid (recalibrated every
/// round), on fresh training-domain scenarios of every family (indices after Phase 2's, in
/// Phase 2's interleaving), the parity and the score checked after every round. Returns the
/// repaired weights and their step records if a round is accepted, and every round.
fn int8_repair(
    cfg: &TrainConfig,
    net: &Net,
    params: &[f32],
    rule: DeployRule,
    selection: &SelectionSet,
    (before, mut report): (f64, crate::export::ExportReport),
) -> Result<(Option<Repaired>, Vec<RepairRound>), TrainError> {
    let export8 = crate::export::ExportConfig::for_bits(8);
    let mut params = params.to_vec();
    let mut grads = vec![0.0f32; params.len()];
    let mut adam = Adam::new(cfg.adam, params.len());
    let mut loss2 = cfg.phase2.loss.build();
    let mut robot_rng = restart_stream(cfg, REPAIR_STREAM, 0);
    let mut ws = Workspace::new();
    let mut dlogits = Vec::new();
    let schedule = phase2_schedule(cfg);
    let mut next = vec![0u64; cfg.scales.len() + 1];
    let mut steps = Vec::new();
    let mut rounds = Vec::new();
    for round in 0..REPAIR_ROUNDS {
        ws.set_grid(Some(int8_grid(&report)));
        for k in 0..REPAIR_STEPS {
            let step = round * REPAIR_STEPS + k;
            let family = schedule
                .get(step as usize % schedule.len().max(1))
                .copied()
                .unwrap_or(0);
            let s = phase2_sample(cfg, family, &mut next, true)?;
            let out = phase2_step(
                net,
                &params,
                &s,
                step,
                &mut *loss2,
                &mut ws,
                &mut dlogits,
                &mut robot_rng,
            )?;
            if !out.loss.is_finite() {
                return Err(TrainError::Diverged {
                    phase: 2,
                    step: cfg.phase2_steps() + step,
                    loss: out.loss,
                });
            }
            grads.iter_mut().for_each(|g| *g = 0.0);
            net.backward(&params, &mut ws, &dlogits, &mut grads);
            adam.step(&mut params, &grads, cfg.phase2.lr);
            steps.push(StepRecord {
                phase: 2,
                step,
                loss: out.loss,
                lambda: out.lambda,
                usage: out.usage,
            });
        }
        if params.iter().any(|p| !p.is_finite()) {
            return Err(TrainError::Diverged {
                phase: 2,
                step: cfg.phase2_steps() + (round + 1) * REPAIR_STEPS,
                loss: f64::NAN,
            });
        }
        let (parity, score, next_report) = selection.parity_full(cfg, &params, rule, &export8)?;
        report = next_report;
        let r = RepairRound {
            parity,
            score,
            before,
        };
        rounds.push(r);
        if r.accepted() {
            return Ok((Some((params, steps)), rounds));
        }
    }
    Ok((None, rounds))
}

/// A restart's selection score, deployed rule, fit and scoring seconds.
type Scored = (f64, DeployRule, Fit, f64);

/// One restart's result.
struct Fit {
    params: Vec<f32>,
    steps: Vec<StepRecord>,
    summary: TrainSummary,
    phase1_seconds: f64,
    phase2_seconds: f64,
    validation_seconds: f64,
}

/// The random stream `tag` of restart `restart` (restart 0: the single run's streams).
fn restart_stream(cfg: &TrainConfig, tag: u64, restart: u32) -> ChaCha8Rng {
    seeded(
        cfg.seed,
        tag.wrapping_sub(2 * u64::from(restart) * 0x1_0000),
    )
}

/// Phase 1 and Phase 2 from restart `restart`'s initial weights.
fn fit_once(
    cfg: &TrainConfig,
    net: &Net,
    restart: u32,
    pool: Option<&Targeted>,
    val: &Targeted,
    ws: &mut Workspace<f32>,
    progress: &mut dyn FnMut(Progress),
) -> Result<Fit, TrainError> {
    let mut params: Vec<f32> = net.init(&mut restart_stream(cfg, INIT_STREAM, restart));
    let mut grads = vec![0.0f32; params.len()];
    let mut loss2 = cfg.phase2.loss.build();
    let mut robot_rng = restart_stream(cfg, ROBOT_STREAM, restart);
    let mut steps = Vec::with_capacity((cfg.phase1.steps + cfg.phase2_steps()) as usize);
    let mut summary = TrainSummary::default();
    let mut validation_seconds = 0.0;

    let t0 = Instant::now();
    (summary.cross_entropy[0], summary.phase2_loss[0]) =
        validate(val, net, &params, &mut *loss2, ws)?;
    validation_seconds += t0.elapsed().as_secs_f64();

    // Phase 1
    let t1 = Instant::now();
    progress(Progress::Phase {
        phase: 1,
        steps: cfg.phase1.steps,
    });
    let mut adam = Adam::new(cfg.adam, params.len());
    let mut targets = Vec::new();
    let mut dlogits = Vec::new();
    for step in 0..cfg.phase1.steps {
        let fresh;
        let (s, tg): (&Sample, &[f32]) = match pool {
            Some(p) => {
                let k = step as usize % p.samples.len().max(1);
                (&p.samples[k], &p.targets[k])
            }
            None => {
                fresh = Sample::new(&cfg.scenario, cfg.seed, u64::from(step))?;
                fresh.targets(&mut targets)?;
                (&fresh, &targets)
            }
        };
        net.forward(&params, &s.feats, ws);
        dlogits.resize(ws.logits().len(), 0.0);
        let loss = cross_entropy(ws.logits(), tg, BINS, Some(&mut dlogits));
        let loss = f64::from(loss);
        if !loss.is_finite() {
            return Err(TrainError::Diverged {
                phase: 1,
                step,
                loss,
            });
        }
        grads.iter_mut().for_each(|g| *g = 0.0);
        net.backward(&params, ws, &dlogits, &mut grads);
        adam.step(&mut params, &grads, cfg.phase1.lr);
        let rec = StepRecord {
            phase: 1,
            step,
            loss,
            lambda: 0.0,
            usage: 0.0,
        };
        steps.push(rec);
        progress(Progress::Step(rec));
    }
    let phase1_seconds = t1.elapsed().as_secs_f64();

    let t0 = Instant::now();
    (summary.cross_entropy[1], summary.phase2_loss[1]) =
        validate(val, net, &params, &mut *loss2, ws)?;
    validation_seconds += t0.elapsed().as_secs_f64();

    // Phase 2
    let t2 = Instant::now();
    progress(Progress::Phase {
        phase: 2,
        steps: cfg.phase2_steps(),
    });
    if cfg.adam.reset_between_phases {
        adam = Adam::new(cfg.adam, params.len());
    }
    let mut last_lambda = 0.0;
    let mut danchor = Vec::new();
    let mut next = vec![0u64; cfg.scales.len() + 1];
    for (step, family) in (0u32..).zip(phase2_schedule(cfg)) {
        let s = phase2_sample(cfg, family, &mut next, false)?;
        let out = phase2_step(
            net,
            &params,
            &s,
            step,
            &mut *loss2,
            ws,
            &mut dlogits,
            &mut robot_rng,
        )?;
        let anchor = cfg.phase2.ce_anchor;
        if anchor > 0.0 {
            s.targets_for(&cfg.phase1.target, &mut targets)?;
            danchor.resize(dlogits.len(), 0.0);
            cross_entropy(ws.logits(), &targets, BINS, Some(&mut danchor));
            for (d, a) in dlogits.iter_mut().zip(&danchor) {
                *d += anchor * a;
            }
        }
        if !out.loss.is_finite() {
            return Err(TrainError::Diverged {
                phase: 2,
                step,
                loss: out.loss,
            });
        }
        grads.iter_mut().for_each(|g| *g = 0.0);
        net.backward(&params, ws, &dlogits, &mut grads);
        adam.step(&mut params, &grads, cfg.phase2.lr);
        last_lambda = out.lambda;
        let rec = StepRecord {
            phase: 2,
            step,
            loss: out.loss,
            lambda: out.lambda,
            usage: out.usage,
        };
        steps.push(rec);
        progress(Progress::Step(rec));
    }
    let phase2_seconds = t2.elapsed().as_secs_f64();
    if params.iter().any(|p| !p.is_finite()) {
        return Err(TrainError::Diverged {
            phase: 2,
            step: cfg.phase2_steps(),
            loss: f64::NAN,
        });
    }

    let t0 = Instant::now();
    (summary.cross_entropy[2], summary.phase2_loss[2]) =
        validate(val, net, &params, &mut *loss2, ws)?;
    validation_seconds += t0.elapsed().as_secs_f64();
    summary.lambda = last_lambda;
    Ok(Fit {
        params,
        steps,
        summary,
        phase1_seconds,
        phase2_seconds,
        validation_seconds,
    })
}

/// First scenario index of the selection scenarios (distinct from the loss validation's).
const SELECTION_BASE: u64 = VALIDATION_BASE + (1 << 20);

/// The scenarios restarts are compared on, with greedy's objective on each.
struct SelectionSet {
    /// Per family (base first): scenarios and greedy's mean objective.
    families: Vec<(Vec<ScenarioData>, f64)>,
}

impl SelectionSet {
    fn new(cfg: &TrainConfig) -> Result<Self, TrainError> {
        let sel = &cfg.selection;
        if !sel.active() {
            return Ok(Self {
                families: Vec::new(),
            });
        }
        let mut families = Vec::new();
        let mut add = |params: &ScenarioParams, base: u64, n: u32| -> Result<(), TrainError> {
            let scns: Vec<ScenarioData> = (0..u64::from(n))
                .map(|v| generate(params, Domain::Train, cfg.seed, base + v))
                .collect();
            let greedy = crate::policy::CorePolicy::new("greedy", formica_core::Greedy);
            let mut total = 0.0;
            for scn in &scns {
                total += objective_of(&greedy, scn)?;
            }
            families.push((scns, total / f64::from(n.max(1))));
            Ok(())
        };
        add(&cfg.scenario, SELECTION_BASE, sel.base_scenarios)?;
        for (k, sc) in cfg.scales.iter().enumerate() {
            add(&sc.params, scale_base(k) + (1 << 30), sel.family_scenarios)?;
        }
        Ok(Self { families })
    }

    /// The mean over families of the deployed policy's mean objective over greedy's, and
    /// the rule deployed (with its β fitted when [`Selection::betas`] is non-empty).
    fn score(&self, cfg: &TrainConfig, params: &[f32]) -> Result<(f64, DeployRule), TrainError> {
        let betas = &cfg.selection.betas;
        let seed = match cfg.deploy {
            DeployRule::Marginal { seed, .. }
            | DeployRule::RandomisedMarginal { seed, .. }
            | DeployRule::ScaledRandomisedMarginal { seed, .. } => seed,
            DeployRule::Quantile(_) => 0,
        };
        let rules: Vec<DeployRule> = if betas.is_empty() {
            vec![cfg.deploy]
        } else {
            betas
                .iter()
                .map(|&beta| DeployRule::RandomisedMarginal { beta, seed })
                .collect()
        };
        // per family: the best candidate and its score
        let mut chosen: Vec<(f32, usize, f64)> = Vec::new();
        for (family, (scns, greedy)) in self.families.iter().enumerate() {
            if scns.is_empty() || *greedy <= 0.0 {
                continue;
            }
            let robots = match family {
                0 => cfg.scenario.robots,
                k => cfg.scales.get(k - 1).map_or(0, |s| s.params.robots),
            };
            let mut best = (0usize, f64::NEG_INFINITY);
            for (k, rule) in rules.iter().enumerate() {
                let ckpt = candidate(cfg, params, *rule);
                let policy = crate::formica::policy_from_checkpoint(&ckpt)
                    .map_err(|e| TrainError::InvalidConfig(format!("selection: {e}")))?;
                let objs: Vec<f64> = scns
                    .par_iter()
                    .map(|scn| objective_of(&*policy, scn))
                    .collect::<Result<_, _>>()?;
                let score = objs.iter().sum::<f64>() / objs.len() as f64 / greedy;
                if score > best.1 {
                    best = (k, score);
                }
            }
            chosen.push((robots as f32, best.0, best.1));
        }
        let n = chosen.len().max(1) as f64;
        let score = chosen.iter().map(|c| c.2).sum::<f64>() / n;
        if betas.is_empty() {
            return Ok((score, cfg.deploy));
        }
        let Some(&(n0, k0, _)) = chosen.first() else {
            return Ok((score, cfg.deploy));
        };
        let beta0 = betas[k0];
        // least-squares slope of ln β against ln N over the families
        let pts: Vec<(f64, f64)> = chosen
            .iter()
            .map(|&(nr, k, _)| (f64::from(nr).ln(), f64::from(betas[k]).ln()))
            .collect();
        let mx = pts.iter().map(|p| p.0).sum::<f64>() / pts.len() as f64;
        let my = pts.iter().map(|p| p.1).sum::<f64>() / pts.len() as f64;
        let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
        let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
        let exponent = if sxx > 0.0 {
            (sxy / sxx).clamp(0.0, 2.0) as f32
        } else {
            0.0
        };
        let rule = if exponent == 0.0 {
            DeployRule::RandomisedMarginal { beta: beta0, seed }
        } else {
            DeployRule::ScaledRandomisedMarginal {
                beta: beta0,
                robots: n0 as u32,
                exponent,
                seed,
            }
        };
        Ok((score, rule))
    }
}

impl SelectionSet {
    /// The int8 parity of `params` deployed with `rule`: exported with `act_bits`-bit
    /// activations (the exporter's defaults otherwise), then the blob's robots
    /// (`formica_core::quant::RobotQuantModel` under the blob's rule, each deciding on its
    /// own) against the float model on the selection scenarios of every family.
    fn parity(
        &self,
        cfg: &TrainConfig,
        params: &[f32],
        rule: DeployRule,
        export: &crate::export::ExportConfig,
    ) -> Result<Parity, TrainError> {
        Ok(self.parity_full(cfg, params, rule, export)?.0)
    }

    /// [`SelectionSet::parity`], the float model's score under `rule` (as
    /// [`RepairRound::score`]) and the export's report.
    fn parity_full(
        &self,
        cfg: &TrainConfig,
        params: &[f32],
        rule: DeployRule,
        export: &crate::export::ExportConfig,
    ) -> Result<(Parity, f64, crate::export::ExportReport), TrainError> {
        let ckpt = candidate(cfg, params, rule);
        let (blob, report) =
            crate::export::export_checkpoint(&ckpt, &[], export).map_err(|e| parity_error(&e))?;
        let float = crate::formica::policy_from_checkpoint(&ckpt).map_err(|e| parity_error(&e))?;
        let (parity, score) = match export.act_bits {
            8 => self.parity_of::<i8>(&*float, &blob),
            _ => self.parity_of::<i16>(&*float, &blob),
        }?;
        Ok((parity, score, report))
    }

    /// The parity of `blob` against `float` and `float`'s score.
    fn parity_of<A: formica_core::quant::Activation>(
        &self,
        float: &dyn crate::policy::Policy,
        blob: &[u8],
    ) -> Result<(Parity, f64), TrainError> {
        use crate::policy::Policy;
        let quant = crate::policy::CorePolicy::new(
            "int8",
            formica_core::quant::RobotQuantModel::<A>::from_bytes(blob)
                .map_err(|e| parity_error(&e))?
                .deployed(),
        );
        let mut out = Parity {
            agreement: 1.0,
            objective: 0.0,
        };
        let mut scores = Vec::new();
        for (scns, greedy) in &self.families {
            let per: Vec<(usize, usize, f64, f64)> = scns
                .par_iter()
                .map(|scn| {
                    let (a, _) = float.allocate(scn).map_err(|e| parity_error(&e))?;
                    let (b, _) = quant.allocate(scn).map_err(|e| parity_error(&e))?;
                    let tasks = scn.tasks.len();
                    let pairs = tasks * scn.robots.len();
                    Ok((
                        crate::metrics::disagreements(&a.per_robot, &b.per_robot, tasks).0,
                        pairs,
                        crate::formica::objective(scn, &a).0,
                        crate::formica::objective(scn, &b).0,
                    ))
                })
                .collect::<Result<_, TrainError>>()?;
            let differ: usize = per.iter().map(|p| p.0).sum();
            let pairs: usize = per.iter().map(|p| p.1).sum();
            let fa: f64 = per.iter().map(|p| p.2).sum();
            let fb: f64 = per.iter().map(|p| p.3).sum();
            if pairs > 0 {
                out.agreement = out.agreement.min(1.0 - differ as f64 / pairs as f64);
            }
            if fa > 0.0 {
                out.objective = out.objective.max((fb - fa).abs() / fa);
            }
            if !scns.is_empty() && *greedy > 0.0 {
                scores.push(fa / scns.len() as f64 / greedy);
            }
        }
        Ok((out, scores.iter().sum::<f64>() / scores.len().max(1) as f64))
    }
}

/// A restart's weights deployed with `rule`, as a checkpoint (for scoring and the int8 gate).
fn candidate(cfg: &TrainConfig, params: &[f32], rule: DeployRule) -> Checkpoint {
    Checkpoint {
        shape: cfg.shape,
        config: TrainConfig {
            deploy: rule,
            ..cfg.clone()
        },
        seed: cfg.seed,
        weights: params.to_vec(),
        summary: TrainSummary::default(),
    }
}

fn parity_error(e: &dyn std::fmt::Display) -> TrainError {
    TrainError::InvalidConfig(format!("int8 parity: {e}"))
}

/// The int8 parity of a checkpoint's model exported with `export`, on the selection
/// scenarios its training configuration defines (the ones [`Selection::int8_parity`] checks
/// in training; never evaluation scenarios). `None` if the configuration has none.
///
/// # Errors
/// [`TrainError`] if the scenarios, the export or a decision fails.
pub fn int8_parity(
    ckpt: &Checkpoint,
    export: &crate::export::ExportConfig,
) -> Result<Option<Parity>, TrainError> {
    let set = SelectionSet::new(&ckpt.config)?;
    if set.families.iter().all(|f| f.0.is_empty()) {
        return Ok(None);
    }
    set.parity(&ckpt.config, &ckpt.weights, ckpt.config.deploy, export)
        .map(Some)
}

/// The objective of `policy` on `scn`.
fn objective_of(policy: &dyn crate::policy::Policy, scn: &ScenarioData) -> Result<f64, TrainError> {
    let (alloc, _) = policy
        .allocate(scn)
        .map_err(|e| TrainError::InvalidConfig(format!("selection: {e}")))?;
    Ok(crate::formica::objective(scn, &alloc).0)
}

/// Writes the step records as CSV: `phase,step,loss,lambda,usage`.
///
/// # Errors
/// [`TrainError::Io`].
pub fn write_csv(path: &Path, steps: &[StepRecord]) -> Result<(), TrainError> {
    let mut s = String::from("phase,step,loss,lambda,usage\n");
    for r in steps {
        s.push_str(&format!(
            "{},{},{},{},{}\n",
            r.phase, r.step, r.loss, r.lambda, r.usage
        ));
    }
    crate::atomic::write(path, s).map_err(|source| TrainError::Io {
        path: path.display().to_string(),
        source,
    })
}

/// Trailing moving average over `w` steps.
fn moving_average(v: &[f64], w: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(v.len());
    let mut sum = 0.0;
    for (i, x) in v.iter().enumerate() {
        sum += x;
        if i >= w {
            sum -= v[i - w];
        }
        out.push(sum / (i + 1).min(w) as f64);
    }
    out
}

/// Draws the loss curves (one panel per phase: every step, and a 25-step moving average)
/// as an SVG.
///
/// # Errors
/// [`TrainError::Plot`].
pub fn write_svg(path: &Path, steps: &[StepRecord]) -> Result<(), TrainError> {
    use plotters::prelude::*;
    let err = |e: &dyn std::fmt::Display| TrainError::Plot {
        path: path.display().to_string(),
        reason: e.to_string(),
    };
    let out = crate::atomic::Pending::new(path);
    let tmp = out.path().to_path_buf();
    let root = SVGBackend::new(&tmp, (1100, 420)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let panels = root.split_evenly((1, 2));
    for (panel, (phase, title)) in panels.iter().zip([
        (1u8, "Phase 1: cross-entropy"),
        (2u8, "Phase 2: decision-focused loss"),
    ]) {
        let v: Vec<f64> = steps
            .iter()
            .filter(|r| r.phase == phase)
            .map(|r| r.loss)
            .collect();
        if v.is_empty() {
            continue;
        }
        let (lo, hi) = v
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
                (a.min(x), b.max(x))
            });
        let pad = ((hi - lo) * 0.05).max(1e-9);
        let panel = panel
            .titled(&loss_verdict(title, &v), ("sans-serif", 16))
            .map_err(|e| err(&e))?;
        let mut chart = ChartBuilder::on(&panel)
            .caption(title, ("sans-serif", 13))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(55)
            .build_cartesian_2d(0f64..v.len() as f64, (lo - pad)..(hi + pad))
            .map_err(|e| err(&e))?;
        chart
            .configure_mesh()
            .light_line_style(TRANSPARENT)
            .bold_line_style(BLACK.mix(0.12))
            .x_label_formatter(&|x| format!("{x:.0}"))
            .x_desc("step")
            .y_desc("loss")
            .draw()
            .map_err(|e| err(&e))?;
        chart
            .draw_series(LineSeries::new(
                v.iter().enumerate().map(|(i, &y)| (i as f64, y)),
                RGBColor(170, 190, 230),
            ))
            .map_err(|e| err(&e))?
            .label("per step")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RGBColor(170, 190, 230)));
        chart
            .draw_series(LineSeries::new(
                moving_average(&v, 25)
                    .into_iter()
                    .enumerate()
                    .map(|(i, y)| (i as f64, y)),
                BLUE.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label("25-step mean")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLUE));
        chart
            .configure_series_labels()
            .border_style(BLACK)
            .background_style(WHITE.mix(0.8))
            .draw()
            .map_err(|e| err(&e))?;
    }
    root.present().map_err(|e| err(&e))?;
    out.commit().map_err(|e| err(&e))?;
    Ok(())
}

/// What a reader should see in a loss panel: where the 25-step mean of the first and of the
/// last 25 steps lies, and whether that is a fall or a rise.
fn loss_verdict(title: &str, v: &[f64]) -> String {
    let w = v.len().clamp(1, 25);
    let head = v.iter().take(w).sum::<f64>() / w as f64;
    let tail = v.iter().rev().take(w).sum::<f64>() / w as f64;
    let phase = title.split(':').next().unwrap_or(title);
    let how = if tail < head {
        "falls"
    } else {
        "does not fall"
    };
    format!("{phase}: the loss {how}, {head:.3} → {tail:.3} (mean of the first and last {w} steps)")
}

/// CPU time of the calling thread in seconds (Linux `/proc/thread-self/schedstat`, whose
/// first field is nanoseconds on the CPU); `None` elsewhere. Unlike wall time it does not
/// grow when other processes share the cores.
pub fn thread_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = s.split_whitespace().next()?.parse().ok()?;
    Some(ns as f64 * 1e-9)
}

/// Training time against a forward-only baseline over the same scenarios.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BenchReport {
    /// Steps timed (p₁ + p₂).
    pub steps: u32,
    /// CPU seconds of the fastest full training run (validation included), if known.
    pub train_cpu_seconds: Option<f64>,
    /// CPU seconds of the fastest forward-only pass, if known.
    pub forward_cpu_seconds: Option<f64>,
    /// Full training (both phases, validation excluded), seconds: the best of the repeats.
    pub train_seconds: f64,
    /// Phase 1 part of it.
    pub phase1_seconds: f64,
    /// Phase 2 part of it.
    pub phase2_seconds: f64,
    /// Scenario generation + features + forward for the same scenarios, seconds (best).
    pub forward_seconds: f64,
    /// `train_seconds / forward_seconds`.
    pub ratio: f64,
}

/// Times [`train`] (steps only) and the forward-only baseline, best of `repeats` each.
///
/// # Errors
/// As [`train`].
pub fn bench(cfg: &TrainConfig, repeats: u32) -> Result<BenchReport, TrainError> {
    let cfg = TrainConfig {
        validation: 0,
        ..cfg.clone()
    };
    let net = Net::new(cfg.shape)?;
    let params: Vec<f32> = net.init(&mut seeded(cfg.seed, INIT_STREAM));
    let total = cfg.phase1.steps + cfg.phase2_steps();
    let (mut best_train, mut best_fwd) = ((f64::INFINITY, 0.0, 0.0), f64::INFINITY);
    let (mut cpu_train, mut cpu_fwd) = (None::<f64>, None::<f64>);
    let min = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    };
    for _ in 0..repeats.max(1) {
        let c0 = thread_cpu_seconds();
        let out = train(&cfg, &mut |_| {})?;
        let c1 = thread_cpu_seconds();
        cpu_train = min(cpu_train, c0.zip(c1).map(|(a, b)| b - a));
        let t = out.timing.phase1 + out.timing.phase2;
        if t < best_train.0 {
            best_train = (t, out.timing.phase1, out.timing.phase2);
        }
        let mut ws = Workspace::new();
        let c0 = thread_cpu_seconds();
        let start = Instant::now();
        let mut sink = 0.0f32;
        for i in 0..total {
            let s = Sample::new(&cfg.scenario, cfg.seed, u64::from(i))?;
            net.forward(&params, &s.feats, &mut ws);
            sink += ws.logits().first().copied().unwrap_or(0.0);
        }
        std::hint::black_box(sink);
        best_fwd = best_fwd.min(start.elapsed().as_secs_f64());
        let c1 = thread_cpu_seconds();
        cpu_fwd = min(cpu_fwd, c0.zip(c1).map(|(a, b)| b - a));
    }
    Ok(BenchReport {
        steps: total,
        train_cpu_seconds: cpu_train,
        forward_cpu_seconds: cpu_fwd,
        train_seconds: best_train.0,
        phase1_seconds: best_train.1,
        phase2_seconds: best_train.2,
        forward_seconds: best_fwd,
        ratio: best_train.0 / best_fwd,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn short(seed: u64) -> TrainConfig {
        let mut c = TrainConfig::preset(TrainPreset::Paper, seed);
        c.phase1.steps = 40;
        c.phase2.steps = 40;
        c.validation = 6;
        c
    }

    #[test]
    fn short_run_lowers_both_losses_and_is_deterministic() {
        let cfg = short(3);
        let a = train(&cfg, &mut |_| {}).unwrap();
        let s = a.checkpoint.summary.clone();
        println!("{s:?}");
        assert!(
            s.cross_entropy[1] < s.cross_entropy[0] - 0.3,
            "Phase 1 must lower the cross-entropy: {:?}",
            s.cross_entropy
        );
        assert!(
            s.phase2_loss[2] < s.phase2_loss[1],
            "Phase 2 must lower its loss: {:?}",
            s.phase2_loss
        );
        assert_eq!(a.steps.len(), 80);
        let b = train(&cfg, &mut |_| {}).unwrap();
        assert_eq!(a.checkpoint.to_bytes(), b.checkpoint.to_bytes());
        let c = train(&short(4), &mut |_| {}).unwrap();
        assert_ne!(a.checkpoint.weights, c.checkpoint.weights);
    }

    #[test]
    fn short_best_run_lowers_both_losses() {
        let mut c = TrainConfig::preset(TrainPreset::Best, 3);
        c.phase1.steps = 60;
        c.phase2.steps = 60;
        c.validation = 4;
        if let Phase1Target::Equilibrium { pool, mfe } = &mut c.phase1.target {
            *pool = 8;
            mfe.iterations = 6;
        }
        // the preset's further family, restarts and β fit, all shrunk
        for sc in &mut c.scales {
            (sc.pool, sc.phase2_steps) = (1, 6);
        }
        c.selection.restarts = 2;
        (c.selection.base_scenarios, c.selection.family_scenarios) = (4, 1);
        c.selection.betas = vec![100.0, 1000.0];
        let a = train(&c, &mut |_| {}).unwrap();
        let s = a.checkpoint.summary.clone();
        println!("{s:?} {:?}", a.timing);
        assert!(
            s.cross_entropy[1] < s.cross_entropy[0] - 1.0,
            "Phase 1 must fit the teacher: {:?}",
            s.cross_entropy
        );
        assert!(
            s.phase2_loss[2] < s.phase2_loss[1] - 0.01,
            "Phase 2 must raise the expected objective: {:?}",
            s.phase2_loss
        );
        // the checkpoint deploys the randomised marginal rule and allocates
        let back = Checkpoint::from_bytes(&a.checkpoint.to_bytes()).unwrap();
        assert!(matches!(
            back.config.deploy,
            DeployRule::RandomisedMarginal { .. } | DeployRule::ScaledRandomisedMarginal { .. }
        ));
        assert_eq!(s.selection.len(), 2, "both restarts scored");
        // the int8 gate checked restarts in the order of their scores, the kept one last
        assert!(!a.parity.is_empty() && a.parity.len() <= 2);
        let first = a.parity[0].0 as usize;
        assert!(s.selection.iter().all(|&x| x <= s.selection[first]));
        for (_, p) in &a.parity {
            assert!((0.0..=1.0).contains(&p.agreement) && p.objective >= 0.0);
        }
        let (_, last) = a.parity[a.parity.len() - 1];
        if last.holds() {
            // the kept model's blob is the one checked: the same parity again
            assert_eq!(
                int8_parity(&back, &crate::export::ExportConfig::for_bits(8)).unwrap(),
                Some(last)
            );
        }
        assert!(
            int8_parity(&back, &crate::export::ExportConfig::for_bits(16))
                .unwrap()
                .is_some()
        );
        let policy = crate::formica::policy_from_checkpoint(&back).unwrap();
        let scn = generate(&c.scenario, Domain::Eval, 1, 0);
        let (alloc, _) = policy.allocate(&scn).unwrap();
        let bids = scn.bid_matrix();
        let t = scn.tasks.len();
        for (i, tasks) in alloc.per_robot.iter().enumerate() {
            let used: f32 = tasks.iter().map(|&j| bids[i * t + usize::from(j)]).sum();
            assert!(used <= scn.robots[i].capacity * (1.0 + 1e-6));
        }
        assert!(alloc.per_robot.iter().any(|x| !x.is_empty()));
    }

    /// The int8 repair is deterministic, checks every round it runs, and returns weights
    /// exactly when its last round is accepted (parity and score kept).
    #[test]
    fn int8_repair_is_deterministic_and_keeps_only_accepted_rounds() {
        let mut c = TrainConfig::preset(TrainPreset::Best, 5);
        for sc in &mut c.scales {
            (sc.pool, sc.phase2_steps) = (1, 6);
        }
        (c.selection.base_scenarios, c.selection.family_scenarios) = (4, 1);
        let net = Net::new(c.shape).unwrap();
        let params: Vec<f32> = net.init(&mut restart_stream(&c, INIT_STREAM, 0));
        let selection = SelectionSet::new(&c).unwrap();
        let export8 = crate::export::ExportConfig::for_bits(8);
        let run = || {
            let (_, before, report) = selection
                .parity_full(&c, &params, c.deploy, &export8)
                .unwrap();
            int8_repair(&c, &net, &params, c.deploy, &selection, (before, report)).unwrap()
        };
        let (a, rounds) = run();
        assert!(!rounds.is_empty() && rounds.len() <= REPAIR_ROUNDS as usize);
        for r in &rounds {
            assert!((0.0..=1.0).contains(&r.parity.agreement) && r.score.is_finite());
        }
        let accepted = rounds.last().is_some_and(|r| r.accepted());
        assert_eq!(a.is_some(), accepted);
        assert!(rounds[..rounds.len() - 1].iter().all(|r| !r.accepted()));
        if let Some((w, steps)) = &a {
            assert_eq!(steps.len(), rounds.len() * REPAIR_STEPS as usize);
            assert!(w.iter().all(|x| x.is_finite()) && *w != params);
        } else {
            assert_eq!(rounds.len(), REPAIR_ROUNDS as usize);
        }
        let (b, again) = run();
        assert_eq!(rounds, again);
        assert_eq!(a, b);
        // acceptance: both parity bounds, and at most REPAIR_SCORE_LOSS of the score lost
        let round = |agreement, score| RepairRound {
            parity: Parity {
                agreement,
                objective: 0.0,
            },
            score,
            before: 1.0,
        };
        assert!(round(0.995, 1.0 - REPAIR_SCORE_LOSS).accepted());
        assert!(!round(0.995, 0.99).accepted());
        assert!(!round(0.99, 1.1).accepted());
    }

    #[test]
    fn parity_bounds_are_issue_4s() {
        let p = |agreement, objective| Parity {
            agreement,
            objective,
        };
        assert!(p(PARITY_AGREEMENT, PARITY_OBJECTIVE).holds());
        assert!(!p(0.9949, 0.0).holds());
        assert!(!p(1.0, 0.0051).holds());
        // a configuration without selection scenarios has nothing to check on
        let paper = short(1);
        let out = train(&paper, &mut |_| {}).unwrap();
        assert!(out.parity.is_empty());
        assert_eq!(
            int8_parity(&out.checkpoint, &crate::export::ExportConfig::for_bits(8)).unwrap(),
            None
        );
    }

    #[test]
    fn interleave_is_even_and_complete() {
        assert_eq!(interleave(&[2, 1]), vec![0, 1, 0]);
        assert_eq!(interleave(&[3]), vec![0, 0, 0]);
        assert_eq!(interleave(&[0, 2]), vec![1, 1]);
        assert!(interleave(&[]).is_empty());
        let seq = interleave(&[1200, 300, 100]);
        assert_eq!(seq.len(), 1600);
        for (f, n) in [(0, 1200), (1, 300), (2, 100)] {
            assert_eq!(seq.iter().filter(|&&x| x == f).count(), n);
        }
        // every prefix is within one item of each family's share
        let mut taken = [0i64; 3];
        for (i, &f) in seq.iter().enumerate() {
            taken[f] += 1;
            for (g, n) in [1200i64, 300, 100].iter().enumerate() {
                let share = n * (i as i64 + 1);
                assert!((taken[g] * 1600 - share).abs() <= 1600, "prefix {i}");
            }
        }
    }

    #[test]
    fn families_enter_both_phases_and_stay_deterministic() {
        let mut c = TrainConfig::preset(TrainPreset::Best, 5);
        (c.phase1.steps, c.phase2.steps, c.validation) = (12, 6, 1);
        if let Phase1Target::Equilibrium { pool, mfe } = &mut c.phase1.target {
            *pool = 2;
            mfe.iterations = 3;
        }
        let small = ScenarioParams::preset(Preset::Small);
        c.scales = vec![TrainScale {
            params: ScenarioParams {
                robots: 24,
                tasks: 96,
                ..small
            },
            pool: 1,
            phase2_steps: 3,
        }];
        assert_eq!(c.phase2_steps(), 9);
        let a = train(&c, &mut |_| {}).unwrap();
        assert_eq!(a.steps.len(), 12 + 9);
        let b = train(&c, &mut |_| {}).unwrap();
        assert_eq!(a.checkpoint.to_bytes(), b.checkpoint.to_bytes());
        let mut single = c.clone();
        single.scales.clear();
        let s = train(&single, &mut |_| {}).unwrap();
        assert_ne!(s.checkpoint.weights, a.checkpoint.weights);
        // a family whose targets cannot come from histograms is refused
        let mut paper = TrainConfig::preset(TrainPreset::Paper, 1);
        paper.scales = c.scales.clone();
        assert!(matches!(paper.check(), Err(TrainError::InvalidConfig(_))));
    }

    #[test]
    fn bad_configs_are_refused() {
        let mut c = short(1);
        c.phase1.lr = -1.0;
        assert!(matches!(
            train(&c, &mut |_| {}),
            Err(TrainError::InvalidConfig(_))
        ));
        let mut c = short(1);
        c.shape.heads = 3;
        assert!(matches!(c.check(), Err(TrainError::InvalidConfig(_))));
    }
}
