//! The learned method `formica` as a [`Policy`]: a checkpoint's float weights in the core's
//! own streaming model (`formica_core::model::RobotModel`), turned into competing-bid
//! estimates by the checkpoint's [`DeployRule`] — `DensityCompetition` with a quantile rule
//! (paper), or `formica_core::marginal::MarginalValue` (`--preset best`: the density read as
//! the accepted-bid distribution F_j, ĥ = b − ∫_0^b F^(N−1)) — and decided per robot by the
//! core's `decide` (SPEC.md §3–4). Nothing is exchanged between robots.
//!
//! `DensityCompetition` recomputes a density for every (robot, task) pair. Its ĥ_j does not
//! depend on the robot, so [`PerTask`] evaluates it once per task in `prepare` and hands
//! the same values to every robot: identical decisions, T instead of N·T density passes
//! (at 256 × 4096: 4096 instead of a million). The marginal rule's ĥ depends on the robot's
//! bid, so there [`PerTaskDensity`] caches the T densities instead (every robot would compute
//! the same ones) and the rule runs per robot on them.

use crate::checkpoint::{Checkpoint, CheckpointError};
use crate::policy::{Allocation, CorePolicy, Policy, PolicyError};
use crate::scenario::{generate, Domain, ScenarioData, ScenarioParams};
use formica_core::grid::{Density, BINS};
use formica_core::marginal::{MarginalValue, Noise};
use formica_core::model::{RobotModel, RobotWeights, ROBOT_SHAPE};
use formica_core::quantile::QuantileRule;
use formica_core::{CompetitionModel, DensityCompetition, DensitySource, Robot, Scenario};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::sync::Arc;

/// How the deployed robot reads ĥ off a predicted density. Add a variant to plug in another
/// rule (and build its competition model in [`policy_from_checkpoint`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum DeployRule {
    /// `ĥ'_j = max(0, Q_j(level) − shift)` with the hard quantile (the paper's rule).
    Quantile(QuantileRule),
    /// The density is the accepted-bid distribution F_j: knapsack value
    /// `v = ∫_0^{b'} F_j^(N−1)` (`formica_core::marginal::MarginalValue`), times the robot's own
    /// noise `e^{σ(z − 3)}` (`formica_core::marginal::Noise`; σ = 0: deterministic).
    Marginal {
        /// Log-scale σ ≥ 0 of the robot's own perturbation.
        sigma: f32,
        /// Seed of the perturbation (mixed with the robot's own position).
        seed: u64,
    },
    /// The marginal value with the robot's own logistic perturbation of the ratio
    /// (`r̃ = v/b + ε/β`, ε standard logistic; [`RandomisedMarginal`]): the hard, sampled
    /// version of the swarm loss's soft policy `σ(β(v/b − λ))`.
    RandomisedMarginal {
        /// Steepness β (the inverse scale of the noise), > 0.
        beta: f32,
        /// Seed of the perturbation (mixed with the robot's own position).
        seed: u64,
    },
    /// [`DeployRule::RandomisedMarginal`] with a steepness that follows the swarm size,
    /// `β(N) = beta · (N / robots)^exponent` (`formica_core::quant::rule::BetaScale`), as
    /// the trainer fits it on validation scenarios at two swarm sizes.
    ScaledRandomisedMarginal {
        /// Steepness at the reference swarm size, > 0.
        beta: f32,
        /// Reference swarm size N₀ ≥ 1.
        robots: u32,
        /// Exponent κ.
        exponent: f32,
        /// Seed of the perturbation (mixed with the robot's own position).
        seed: u64,
    },
}

impl DeployRule {
    /// The quantile rule, if this is one (what the int8 export and the firmware run).
    pub fn quantile(&self) -> Option<QuantileRule> {
        match self {
            DeployRule::Quantile(r) => Some(*r),
            DeployRule::Marginal { .. }
            | DeployRule::RandomisedMarginal { .. }
            | DeployRule::ScaledRandomisedMarginal { .. } => None,
        }
    }
}

/// The marginal-value rule with the robot's own logistic noise on the ratio (the `best`
/// preset's deployment when its β is set; docs/training.md). The host runs the core's own
/// no_std implementation, the one the int8 blob deploys, so float and int8 robots decide by
/// one rule.
pub use formica_core::quant::rule::{logistic_draw, BetaScale, RandomisedMarginal};

/// A density source evaluated once per task in `prepare`, then served from memory (for rules
/// that query every (robot, task) pair; same densities, T instead of N·T passes).
#[derive(Debug, Clone)]
pub struct PerTaskDensity<S> {
    inner: S,
    d: Vec<Density>,
}

impl<S> PerTaskDensity<S> {
    /// Wraps `inner`.
    pub fn new(inner: S) -> Self {
        Self {
            inner,
            d: Vec::new(),
        }
    }
}

impl<S: DensitySource> DensitySource for PerTaskDensity<S> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> formica_core::Result<()> {
        self.inner.prepare(scn)?;
        self.d = (0..scn.len())
            .map(|j| {
                let mut o: Density = [0.0; BINS];
                self.inner.density(scn, j, &mut o);
                o
            })
            .collect();
        Ok(())
    }

    /// The cached density; an empty one (no competitor) beyond the task list.
    fn density(&self, _scn: &Scenario<'_>, j: usize, out: &mut Density) {
        *out = self.d.get(j).copied().unwrap_or([0.0; BINS]);
    }
}

/// The core's robot-shape float model over shared host-owned weights.
pub type FormicaModel = RobotModel<Arc<[f32]>>;

/// A robot-independent competition model evaluated once per task in `prepare`.
///
/// Only for inner models whose `competing_bid` ignores the robot and its bid (as
/// `DensityCompetition` does): the inner model is asked with a placeholder robot.
#[derive(Debug, Clone)]
pub struct PerTask<C> {
    inner: C,
    h: Vec<f32>,
}

impl<C> PerTask<C> {
    /// Wraps `inner`.
    pub fn new(inner: C) -> Self {
        Self {
            inner,
            h: Vec::new(),
        }
    }

    /// The inner model.
    pub fn inner(&self) -> &C {
        &self.inner
    }
}

impl<C: CompetitionModel> CompetitionModel for PerTask<C> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> formica_core::Result<()> {
        self.inner.prepare(scn)?;
        let placeholder = Robot {
            x: 0.0,
            y: 0.0,
            capacity: 1.0,
        };
        self.h = (0..scn.len())
            .map(|j| self.inner.competing_bid(scn, j, &placeholder, 0.0))
            .collect();
        Ok(())
    }

    fn competing_bid(&self, _scn: &Scenario<'_>, j: usize, _robot: &Robot, _bid: f32) -> f32 {
        self.h.get(j).copied().unwrap_or(0.0)
    }
}

/// The core float model of a checkpoint.
///
/// # Errors
/// [`CheckpointError::ShapeMismatch`] unless the checkpoint has the robot shape (the only
/// one the core is instantiated for here); [`CheckpointError::WeightCount`] or
/// [`CheckpointError::NonFiniteWeight`] if the core refuses the weights.
pub fn model_from_checkpoint(ckpt: &Checkpoint) -> Result<FormicaModel, CheckpointError> {
    if ckpt.shape != ROBOT_SHAPE {
        return Err(CheckpointError::ShapeMismatch {
            found: ckpt.shape,
            expected: ROBOT_SHAPE,
        });
    }
    ckpt.check()?;
    let weights: Arc<[f32]> = ckpt.weights.clone().into();
    let w = RobotWeights::new(weights).map_err(|_| CheckpointError::WeightCount {
        expected: ROBOT_SHAPE.params(),
        found: ckpt.weights.len(),
    })?;
    Ok(RobotModel::new(w))
}

/// The `formica` policy of a checkpoint.
///
/// # Errors
/// As [`model_from_checkpoint`].
pub fn policy_from_checkpoint(ckpt: &Checkpoint) -> Result<Box<dyn Policy>, CheckpointError> {
    let model = model_from_checkpoint(ckpt)?;
    match ckpt.config.deploy {
        DeployRule::Quantile(rule) => Ok(Box::new(CorePolicy::new(
            "formica",
            PerTask::new(DensityCompetition {
                source: model,
                rule,
            }),
        ))),
        DeployRule::Marginal { sigma, seed } => Ok(Box::new(CorePolicy::new(
            "formica",
            MarginalValue {
                source: PerTaskDensity::new(model),
                noise: Noise { sigma, seed },
            },
        ))),
        DeployRule::RandomisedMarginal { beta, seed } => Ok(Box::new(CorePolicy::new(
            "formica",
            RandomisedMarginal::new(PerTaskDensity::new(model), beta, seed),
        ))),
        DeployRule::ScaledRandomisedMarginal {
            beta,
            robots,
            exponent,
            seed,
        } => Ok(Box::new(CorePolicy::new(
            "formica",
            RandomisedMarginal::scaled(
                PerTaskDensity::new(model),
                beta,
                BetaScale { robots, exponent },
                seed,
            ),
        ))),
    }
}

/// Loads the `formica` policy from a checkpoint file (for `eval --methods formica --model`).
///
/// # Errors
/// Every [`CheckpointError`]: unreadable, truncated, corrupt or mismatched files.
pub fn load_policy(path: &Path) -> Result<Box<dyn Policy>, CheckpointError> {
    policy_from_checkpoint(&Checkpoint::load(path)?)
}

/// The global objective of SPEC.md §6, `Σ_j max_i b_ij x_ij` (a task taken twice counts
/// once, at its highest bid), and the coverage (share of tasks taken by someone).
pub fn objective(scn: &ScenarioData, alloc: &Allocation) -> (f64, f64) {
    let t = scn.tasks.len();
    let bids = scn.bid_matrix();
    let mut best = vec![0.0f64; t];
    let mut taken = vec![false; t];
    for (i, tasks) in alloc.per_robot.iter().enumerate() {
        for &j in tasks {
            let j = usize::from(j);
            if j < t {
                best[j] = best[j].max(f64::from(bids[i * t + j]));
                taken[j] = true;
            }
        }
    }
    let covered = taken.iter().filter(|&&x| x).count() as f64 / t.max(1) as f64;
    (best.iter().sum(), covered)
}

/// Mean objective and coverage of one method over a quick evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct QuickResult {
    /// Method name.
    pub method: String,
    /// Per-scenario objectives.
    pub objectives: Vec<f64>,
    /// Mean coverage.
    pub coverage: f64,
}

/// A quick evaluation for training reports (the full harness is `formica-host eval`):
/// `policies` on scenarios `0..n` of `Domain::Eval` and `seed`.
///
/// # Errors
/// The first [`PolicyError`] of a policy.
pub fn quick_eval(
    policies: &[&dyn Policy],
    params: &ScenarioParams,
    n: u64,
    seed: u64,
) -> Result<Vec<QuickResult>, PolicyError> {
    let mut out: Vec<QuickResult> = policies
        .iter()
        .map(|p| QuickResult {
            method: p.name().to_string(),
            objectives: Vec::new(),
            coverage: 0.0,
        })
        .collect();
    for i in 0..n {
        let scn = generate(params, Domain::Eval, seed, i);
        for (p, r) in policies.iter().zip(out.iter_mut()) {
            let (alloc, _) = p.allocate(&scn)?;
            let (obj, cov) = objective(&scn, &alloc);
            r.objectives.push(obj);
            r.coverage += cov / n as f64;
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::Preset;
    use crate::train::{TrainConfig, TrainPreset, TrainSummary};

    fn ckpt() -> Checkpoint {
        let net = crate::nn::Net::new(ROBOT_SHAPE).unwrap();
        let weights =
            net.init(&mut <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(1));
        Checkpoint {
            shape: ROBOT_SHAPE,
            config: TrainConfig::preset(TrainPreset::Paper, 1),
            seed: 1,
            weights,
            summary: TrainSummary::default(),
        }
    }

    #[test]
    fn per_task_cache_gives_the_same_decisions() {
        let c = ckpt();
        let model = model_from_checkpoint(&c).unwrap();
        let rule = QuantileRule {
            level: 0.9,
            shift: 0.0,
        };
        let direct = CorePolicy::new(
            "direct",
            DensityCompetition {
                source: model.clone(),
                rule,
            },
        );
        let cached = CorePolicy::new(
            "cached",
            PerTask::new(DensityCompetition {
                source: model,
                rule,
            }),
        );
        let p = ScenarioParams::preset(Preset::Small);
        for i in 0..3 {
            let s = generate(&p, Domain::Eval, 5, i);
            let (a, _) = direct.allocate(&s).unwrap();
            let (b, _) = cached.allocate(&s).unwrap();
            assert_eq!(a, b);
        }
    }

    #[test]
    fn cached_densities_and_randomised_rule() {
        let c = ckpt();
        let model = model_from_checkpoint(&c).unwrap();
        let direct = CorePolicy::new("direct", MarginalValue::new(model.clone()));
        let cached = CorePolicy::new("cached", MarginalValue::new(PerTaskDensity::new(model)));
        let p = ScenarioParams::preset(Preset::Small);
        let s = generate(&p, Domain::Eval, 5, 0);
        assert_eq!(
            direct.allocate(&s).unwrap().0,
            cached.allocate(&s).unwrap().0
        );
        // the randomised rule: reproducible, differs by seed, refuses β ≤ 0
        let mut r = c.clone();
        r.config.deploy = DeployRule::RandomisedMarginal {
            beta: 30.0,
            seed: 1,
        };
        let a = policy_from_checkpoint(&r).unwrap().allocate(&s).unwrap().0;
        assert_eq!(
            a,
            policy_from_checkpoint(&r).unwrap().allocate(&s).unwrap().0
        );
        r.config.deploy = DeployRule::RandomisedMarginal {
            beta: 30.0,
            seed: 2,
        };
        assert_ne!(
            a,
            policy_from_checkpoint(&r).unwrap().allocate(&s).unwrap().0
        );
        r.config.deploy = DeployRule::RandomisedMarginal { beta: 0.0, seed: 2 };
        assert!(policy_from_checkpoint(&r).unwrap().allocate(&s).is_err());
        // standard logistic draws: mean 0, variance π²/3
        let (mut m, mut v) = (0.0, 0.0);
        for j in 0..40_000u64 {
            let z = f64::from(logistic_draw(7, j));
            m += z;
            v += z * z;
        }
        let (m, v) = (m / 40_000.0, v / 40_000.0);
        let var = std::f64::consts::PI.powi(2) / 3.0;
        assert!(m.abs() < 0.05 && (v - var).abs() < 0.1 * var, "{m} {v}");
    }

    #[test]
    fn wrong_shape_is_a_typed_error() {
        let mut c = ckpt();
        c.shape.dim = 4;
        c.config.shape.dim = 4;
        c.weights.truncate(c.shape.params());
        assert!(matches!(
            policy_from_checkpoint(&c),
            Err(CheckpointError::ShapeMismatch { .. })
        ));
        assert!(matches!(
            load_policy(Path::new("/nonexistent/model.ckpt")),
            Err(CheckpointError::Io { .. })
        ));
    }
}
