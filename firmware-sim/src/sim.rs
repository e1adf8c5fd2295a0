//! The comparison of the int8 swarm with the float model (issue 4), and the fault curves.
//!
//! Per scenario (`Domain::Eval`, unseen in training and calibration):
//! - the float reference: the checkpoint's weights in the core's f32 streaming model under
//!   the blob's deployment rule (the exporter copies the checkpoint's unless told otherwise),
//!   the densities computed once per task (every robot would compute the same
//!   set-level pass), each robot deciding with `decide_prepared`;
//! - the int8 swarm: every core decides on its own ([`crate::swarm`]);
//! - per (robot, task): the ĥ error, in units of [`H_LSB`] of normalised bid (ĥ' = ĥ·ℓ/R̄;
//!   the marginal rules make ĥ depend on the robot's own bid);
//! - decision agreement over the N·T (robot, task) pairs: the share of pairs with the same
//!   x_ij in both;
//! - the global objective Σ_j max_i b_ij x_ij (SPEC.md §6, `formica_host::metrics`) of both.
//!
//! Faults, each against the fault-free run of the same scenario (objective ratio, averaged over
//! scenarios, as a curve over the fault's size):
//! - dropout F: ⌊F·N + ½⌋ robots, drawn per scenario, fail after deciding; their tasks are
//!   lost (no re-decision; float and int8);
//! - believed robots N': every robot decides as if the swarm had N' robots (int8 and float);
//! - position noise S: every robot sees every task position plus its own N(0, S²) noise per
//!   axis (clipped to the workspace), draws independent per robot, and decides on what it
//!   sees; it still has its true capacity, so it executes its chosen set minus its
//!   last-chosen tasks until the true bid sum fits ([`execute_within_capacity`]), and that is
//!   scored with the true bids and the capacity check (the share of robots that had to drop
//!   tasks is reported); int8 only (the float model would need a set-level pass per robot).
//!
//! Settings are checked first ([`SimConfig::validate`]).
//!
//! Random draws come from ChaCha8 seeded by SplitMix64 of (seed, scenario, fault, size), so
//! the same seed gives the same numbers.

use crate::swarm::{BlobCopies, Decision, Recorder, RobotView, Swarm};
use formica_core::quant::rule::Deployed;
use formica_core::quant::Activation;
use formica_core::{decide_prepared, Choice, CompetitionModel, DensitySource, Scratch, Task};
use formica_host::checkpoint::Checkpoint;
use formica_host::formica::{model_from_checkpoint, PerTaskDensity};
use formica_host::metrics::{disagreements, evaluate};
use formica_host::policy::Allocation;
use formica_host::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use rand::seq::index::sample;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::Serialize;
use std::time::Instant;

/// The LSB in which ĥ errors are reported: 2^−8 of normalised bid (a Q8.8 ĥ').
pub const H_LSB: f64 = 1.0 / 256.0;

/// What to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    /// The preset.
    pub scale: Preset,
    /// Scenarios.
    pub scenarios: u32,
    /// Evaluation seed.
    pub seed: u64,
    /// Dropout shares to run.
    pub dropout: Vec<f64>,
    /// Believed swarm sizes to run.
    pub believed_robots: Vec<u32>,
    /// Position-noise standard deviations (workspace units) to run.
    pub position_noise: Vec<f64>,
}

impl SimConfig {
    /// Checks every setting: at least one scenario; dropout shares in [0, 1]; believed swarm
    /// sizes at least 1; position-noise σ finite and ≥ 0.
    ///
    /// # Errors
    /// [`SimError::Config`] naming the option and the value.
    pub fn validate(&self) -> Result<(), SimError> {
        let bad = |s: String| Err(SimError::Config(s));
        if self.scenarios == 0 {
            return bad("--scenarios must be at least 1, got 0".into());
        }
        if let Some(d) = self.dropout.iter().find(|d| !(0.0..=1.0).contains(*d)) {
            return bad(format!("--dropout must be a share in [0, 1], got {d}"));
        }
        if self.believed_robots.contains(&0) {
            return bad("--believed-robots must be at least 1, got 0".into());
        }
        if let Some(s) = self
            .position_noise
            .iter()
            .find(|s| !(s.is_finite() && **s >= 0.0))
        {
            return bad(format!(
                "--position-noise must be a finite sigma >= 0, got {s}"
            ));
        }
        Ok(())
    }
}

/// One point of a fault curve.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FaultPoint {
    /// The fault's size.
    pub size: f64,
    /// Mean over scenarios of objective(fault) / objective(fault-free), int8 swarm.
    pub objective_quant_ratio: f64,
    /// The same for the float model, where run.
    pub objective_float_ratio: Option<f64>,
    /// Mean objective of the int8 swarm under the fault.
    pub objective_quant_mean: f64,
    /// Position noise: share of robots whose perceived choice exceeds their true capacity in
    /// true bids (they drop their last-chosen tasks until it fits; 0 for the other faults).
    pub over_capacity_share: f64,
    /// Position noise: mean share of the chosen tasks dropped that way (0 for the others).
    pub dropped_task_share: f64,
}

/// The fault curves.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Faults {
    /// `--dropout`.
    pub dropout: Vec<FaultPoint>,
    /// `--believed-robots`.
    pub believed_robots: Vec<FaultPoint>,
    /// `--position-noise`.
    pub position_noise: Vec<FaultPoint>,
}

/// Per-scenario figures.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ScenarioRow {
    /// Scenario index.
    pub index: u64,
    /// Float objective.
    pub objective_float: f64,
    /// Int8 objective.
    pub objective_quant: f64,
    /// (robot, task) pairs that differ.
    pub pair_disagreements: usize,
    /// Largest |ĥ'_q − ĥ'_f| in [`H_LSB`].
    pub h_max_abs_err_lsb: f64,
    /// Wall time of the int8 round (all cores), seconds.
    pub round_seconds: f64,
}

/// How far an int8 swarm's decisions and objective are from the float model's, over all
/// scenarios of a run (`firmware-sim` and its `formica-id` mode).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Agreement {
    /// Share of (robot, task) pairs decided alike.
    pub decision_agreement: f64,
    /// (robot, task) pairs that differ, over all scenarios.
    pub pair_disagreements: usize,
    /// Robots whose chosen set differs, over all scenarios.
    pub robots_with_other_choice: usize,
    /// Mean float objective.
    pub objective_float_mean: f64,
    /// Mean int8 objective.
    pub objective_quant_mean: f64,
    /// `|mean_q − mean_f| / mean_f`.
    pub objective_rel_diff: f64,
    /// Largest per-scenario `|q − f| / f`.
    pub objective_rel_diff_max: f64,
}

impl Agreement {
    /// From the per-scenario `(float, int8)` objectives, the (robot, task) pairs that differ,
    /// the robots whose chosen set differs, and the (robot, task) pairs compared.
    pub fn of(
        objectives: &[(f64, f64)],
        pairs: usize,
        robots_diff: usize,
        total_pairs: usize,
    ) -> Self {
        let n = objectives.len().max(1) as f64;
        let mf = objectives.iter().map(|o| o.0).sum::<f64>() / n;
        let mq = objectives.iter().map(|o| o.1).sum::<f64>() / n;
        let rel = |f: f64, q: f64| if f > 0.0 { (q - f).abs() / f } else { 0.0 };
        Self {
            decision_agreement: 1.0 - pairs as f64 / total_pairs.max(1) as f64,
            pair_disagreements: pairs,
            robots_with_other_choice: robots_diff,
            objective_float_mean: mf,
            objective_quant_mean: mq,
            objective_rel_diff: rel(mf, mq),
            objective_rel_diff_max: objectives
                .iter()
                .map(|&(f, q)| rel(f, q))
                .fold(0.0, f64::max),
        }
    }

    /// Whether the trainer's int8 parity bounds hold (agreement and objective).
    pub fn holds(&self) -> bool {
        self.decision_agreement >= formica_host::train::PARITY_AGREEMENT
            && self.objective_rel_diff <= formica_host::train::PARITY_OBJECTIVE
    }
}

/// Everything `firmware-sim` reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimReport {
    /// Preset name.
    pub scale: String,
    /// Robots N.
    pub robots: u32,
    /// Tasks T.
    pub tasks: usize,
    /// Scenarios.
    pub scenarios: u32,
    /// Seed.
    pub seed: u64,
    /// Activation bits of the blob.
    pub act_bits: u8,
    /// Blob payload CRC-32.
    pub weights_crc: u32,
    /// The rule both sides use (the blob's), as text.
    pub rule: String,
    /// Whether the checkpoint's own deployment rule is the same.
    pub rule_is_checkpoints: bool,
    /// Decisions and objective, int8 against float (flattened: the same JSON keys).
    #[serde(flatten)]
    pub agreement: Agreement,
    /// The ĥ LSB in normalised bid units ([`H_LSB`]).
    pub h_lsb: f64,
    /// Largest |ĥ'_q − ĥ'_f| over all tasks and robots, in LSB.
    pub h_max_abs_err_lsb: f64,
    /// Mean |ĥ'_q − ĥ'_f| in LSB.
    pub h_mean_abs_err_lsb: f64,
    /// Share of tasks whose int8 ĥ is 0 exactly when the float one is.
    pub h_zero_agreement: f64,
    /// Mean wall time of one int8 round (N cores deciding), seconds.
    pub round_seconds_mean: f64,
    /// Largest wall time of one round.
    pub round_seconds_max: f64,
    /// Per scenario.
    pub per_scenario: Vec<ScenarioRow>,
    /// Fault curves.
    pub faults: Faults,
}

/// Why a simulation could not run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The blob was refused.
    #[error("weights: {0}")]
    Blob(#[from] formica_core::blob::BlobError),
    /// The checkpoint was refused.
    #[error("model: {0}")]
    Checkpoint(#[from] formica_host::checkpoint::CheckpointError),
    /// The core refused a scenario or robot.
    #[error("core: {0}")]
    Core(#[from] formica_core::Error),
    /// Scoring failed.
    #[error("metrics: {0}")]
    Metrics(#[from] formica_host::metrics::MetricsError),
    /// Settings out of range.
    #[error("{0}")]
    Config(String),
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

fn rng(seed: u64, scenario: u64, fault: u64, size: f64) -> ChaCha8Rng {
    let s =
        splitmix64(splitmix64(splitmix64(seed ^ 0x4649_524d) ^ scenario) ^ fault) ^ size.to_bits();
    ChaCha8Rng::seed_from_u64(splitmix64(s))
}

/// The views of the fault-free round.
pub fn views(data: &ScenarioData) -> Vec<RobotView> {
    data.robots
        .iter()
        .map(|r| RobotView {
            tasks: data.tasks.clone(),
            world: data.world,
            me: *r,
        })
        .collect()
}

/// The float model's decisions and ĥ of every robot: the model under the blob's rule over
/// per-task cached densities, prepared once (every robot would compute the same set-level
/// pass and densities; the rule may still depend on the robot and its bid).
#[allow(clippy::type_complexity)]
fn float_round<S: DensitySource + Clone>(
    model: &Deployed<PerTaskDensity<S>>,
    data: &ScenarioData,
    world: formica_core::World,
) -> Result<(Vec<Vec<u16>>, Vec<Vec<f32>>), SimError> {
    let core = formica_core::Scenario::new(&data.tasks, world)?;
    let mut m = Recorder::new(model.clone());
    m.prepare(&core)?;
    let mut scratch = Box::new(Scratch::<{ crate::swarm::CAPACITY }>::new());
    let mut out = Box::new(Choice::<{ crate::swarm::CAPACITY }>::new());
    let mut per_robot = Vec::with_capacity(data.robots.len());
    let mut h = Vec::with_capacity(data.robots.len());
    for r in &data.robots {
        decide_prepared(&core, r, &m, &mut scratch, &mut out)?;
        per_robot.push(out.to_vec());
        h.push(m.h());
    }
    Ok((per_robot, h))
}

fn objective(data: &ScenarioData, bids: &[f32], per_robot: &[Vec<u16>]) -> Result<f64, SimError> {
    let alloc = Allocation {
        per_robot: per_robot.to_vec(),
    };
    Ok(evaluate(data, bids, &alloc)?.objective)
}

/// What each robot executes of what it chose on perceived bids: its chosen tasks (in the
/// order it took them) minus the last-chosen ones, until the sum of its true bids fits its
/// true capacity (the longest prefix that fits: bids are positive). Returns the executed
/// sets, how many robots had to drop tasks, and how many tasks were dropped.
pub fn execute_within_capacity(
    data: &ScenarioData,
    bids: &[f32],
    per_robot: &[Vec<u16>],
) -> (Vec<Vec<u16>>, usize, usize) {
    let t = data.tasks.len();
    let (mut over, mut dropped) = (0, 0);
    let executed = per_robot
        .iter()
        .zip(&data.robots)
        .enumerate()
        .map(|(i, (tasks, robot))| {
            let cap = f64::from(robot.capacity);
            let mut load = 0.0f64;
            let keep = tasks
                .iter()
                .take_while(|&&j| {
                    let b = bids
                        .get(i * t + usize::from(j))
                        .copied()
                        .unwrap_or(f32::NAN);
                    load += f64::from(b);
                    formica_host::metrics::within_capacity(load, cap)
                })
                .count();
            over += usize::from(keep < tasks.len());
            dropped += tasks.len() - keep;
            tasks[..keep].to_vec()
        })
        .collect();
    (executed, over, dropped)
}

fn chosen(decisions: &[Decision]) -> Vec<Vec<u16>> {
    decisions.iter().map(|d| d.chosen.clone()).collect()
}

fn mean(v: &[f64]) -> f64 {
    if v.is_empty() {
        0.0
    } else {
        v.iter().sum::<f64>() / v.len() as f64
    }
}

fn ratio(a: f64, b: f64) -> f64 {
    if b > 0.0 {
        a / b
    } else {
        1.0
    }
}

/// Runs the comparison and the fault curves with activations `A`.
///
/// # Errors
/// [`SimError`] for a refused blob, checkpoint, scenario or allocation.
pub fn simulate<A: Activation>(
    blob: &[u8],
    ckpt: &Checkpoint,
    cfg: &SimConfig,
) -> Result<SimReport, SimError> {
    cfg.validate()?;
    let params = ScenarioParams::preset(cfg.scale);
    let n = params.robots as usize;
    let copies = BlobCopies::new(blob, n);
    let mut swarm = Swarm::<A>::new(&copies)?;
    let parsed = formica_core::blob::Blob::parse(blob)?;
    // both sides decide with the blob's rule (the deployment); the checkpoint's is recorded
    let ckpt_rule = formica_host::export::checkpoint_rule(ckpt);
    let rule = parsed.rule();
    let float = Deployed::new(PerTaskDensity::new(model_from_checkpoint(ckpt)?), rule);
    let mut rows = Vec::new();
    let (mut pairs, mut robots_diff) = (0usize, 0usize);
    let (mut h_max, mut h_sum, mut h_count, mut h_zero_same) = (0.0f64, 0.0f64, 0usize, 0usize);
    let mut faults = Faults::default();
    let mut drop_q = vec![Vec::new(); cfg.dropout.len()];
    let mut drop_f = vec![Vec::new(); cfg.dropout.len()];
    let mut drop_abs = vec![Vec::new(); cfg.dropout.len()];
    let mut bel_q = vec![Vec::new(); cfg.believed_robots.len()];
    let mut bel_f = vec![Vec::new(); cfg.believed_robots.len()];
    let mut bel_abs = vec![Vec::new(); cfg.believed_robots.len()];
    let mut noise_q = vec![Vec::new(); cfg.position_noise.len()];
    let mut noise_abs = vec![Vec::new(); cfg.position_noise.len()];
    let mut noise_over = vec![Vec::new(); cfg.position_noise.len()];
    let mut noise_dropped = vec![Vec::new(); cfg.position_noise.len()];
    for i in 0..u64::from(cfg.scenarios) {
        let data = generate(&params, Domain::Eval, cfg.seed, i);
        let bids = data.bid_matrix();
        let core = data.core()?;
        let to_norm = f64::from(core.to_normalised());
        let (float_alloc, h_f) = float_round(&float, &data, data.world)?;
        let start = Instant::now();
        let decisions = swarm.round(&views(&data))?;
        let round_seconds = start.elapsed().as_secs_f64();
        let quant_alloc = chosen(&decisions);
        let (p, r) = disagreements(&quant_alloc, &float_alloc, data.tasks.len());
        pairs += p;
        robots_diff += r;
        let mut scn_h_max = 0.0f64;
        for (d, hf_robot) in decisions.iter().zip(&h_f) {
            for (hq, hf) in d.h.iter().zip(hf_robot) {
                let e = (f64::from(*hq) - f64::from(*hf)).abs() * to_norm / H_LSB;
                scn_h_max = scn_h_max.max(e);
                h_sum += e;
                h_count += 1;
                h_zero_same += usize::from((*hq == 0.0) == (*hf == 0.0));
            }
        }
        h_max = h_max.max(scn_h_max);
        let obj_f = objective(&data, &bids, &float_alloc)?;
        let obj_q = objective(&data, &bids, &quant_alloc)?;
        rows.push(ScenarioRow {
            index: i,
            objective_float: obj_f,
            objective_quant: obj_q,
            pair_disagreements: p,
            h_max_abs_err_lsb: scn_h_max,
            round_seconds,
        });
        // dropout: lose the tasks of a random subset after deciding
        for (k, &share) in cfg.dropout.iter().enumerate() {
            let fail = ((share.clamp(0.0, 1.0) * n as f64) + 0.5).floor() as usize;
            let gone = sample(&mut rng(cfg.seed, i, 1, share), n, fail.min(n)).into_vec();
            let cut = |alloc: &[Vec<u16>]| {
                let mut a = alloc.to_vec();
                for &g in &gone {
                    a[g].clear();
                }
                a
            };
            let oq = objective(&data, &bids, &cut(&quant_alloc))?;
            let of = objective(&data, &bids, &cut(&float_alloc))?;
            drop_q[k].push(ratio(oq, obj_q));
            drop_f[k].push(ratio(of, obj_f));
            drop_abs[k].push(oq);
        }
        // believed swarm size
        for (k, &nb) in cfg.believed_robots.iter().enumerate() {
            let mut world = data.world;
            world.robots = nb;
            let v: Vec<RobotView> = views(&data)
                .into_iter()
                .map(|mut v| {
                    v.world = world;
                    v
                })
                .collect();
            let oq = objective(&data, &bids, &chosen(&swarm.round(&v)?))?;
            let (fa, _) = float_round(&float, &data, world)?;
            let of = objective(&data, &bids, &fa)?;
            bel_q[k].push(ratio(oq, obj_q));
            bel_f[k].push(ratio(of, obj_f));
            bel_abs[k].push(oq);
        }
        // position noise, independent per robot
        for (k, &sigma) in cfg.position_noise.iter().enumerate() {
            let mut g = rng(cfg.seed, i, 3, sigma);
            let normal = Normal::new(0.0f64, sigma.max(0.0))
                .map_err(|e| SimError::Config(format!("position noise {sigma}: {e}")))?;
            let (w, h) = (f64::from(data.world.width), f64::from(data.world.height));
            let v: Vec<RobotView> = data
                .robots
                .iter()
                .map(|r| RobotView {
                    tasks: data
                        .tasks
                        .iter()
                        .map(|t| Task {
                            x: (f64::from(t.x) + normal.sample(&mut g)).clamp(0.0, w) as f32,
                            y: (f64::from(t.y) + normal.sample(&mut g)).clamp(0.0, h) as f32,
                            reward: t.reward,
                        })
                        .collect(),
                    world: data.world,
                    me: *r,
                })
                .collect();
            let perceived = chosen(&swarm.round(&v)?);
            let (executed, over, dropped) = execute_within_capacity(&data, &bids, &perceived);
            let oq = objective(&data, &bids, &executed)?;
            let picked: usize = perceived.iter().map(Vec::len).sum();
            noise_q[k].push(ratio(oq, obj_q));
            noise_abs[k].push(oq);
            noise_over[k].push(over as f64 / n.max(1) as f64);
            noise_dropped[k].push(if picked > 0 {
                dropped as f64 / picked as f64
            } else {
                0.0
            });
        }
    }
    let point = |size: f64, q: &[f64], f: Option<&[f64]>, abs: &[f64]| FaultPoint {
        size,
        objective_quant_ratio: mean(q),
        objective_float_ratio: f.map(mean),
        objective_quant_mean: mean(abs),
        over_capacity_share: 0.0,
        dropped_task_share: 0.0,
    };
    for (k, &s) in cfg.dropout.iter().enumerate() {
        faults
            .dropout
            .push(point(s, &drop_q[k], Some(&drop_f[k]), &drop_abs[k]));
    }
    for (k, &s) in cfg.believed_robots.iter().enumerate() {
        faults
            .believed_robots
            .push(point(f64::from(s), &bel_q[k], Some(&bel_f[k]), &bel_abs[k]));
    }
    for (k, &s) in cfg.position_noise.iter().enumerate() {
        let mut p = point(s, &noise_q[k], None, &noise_abs[k]);
        p.over_capacity_share = mean(&noise_over[k]);
        p.dropped_task_share = mean(&noise_dropped[k]);
        faults.position_noise.push(p);
    }
    let secs: Vec<f64> = rows.iter().map(|r| r.round_seconds).collect();
    let total_pairs = cfg.scenarios as usize * n * params.tasks;
    Ok(SimReport {
        scale: format!("{:?}", cfg.scale).to_lowercase(),
        robots: params.robots,
        tasks: params.tasks,
        scenarios: cfg.scenarios,
        seed: cfg.seed,
        act_bits: A::BITS,
        weights_crc: parsed.crc(),
        rule: format!("{rule:?}"),
        rule_is_checkpoints: Some(rule) == ckpt_rule,
        agreement: Agreement::of(
            &rows
                .iter()
                .map(|r| (r.objective_float, r.objective_quant))
                .collect::<Vec<_>>(),
            pairs,
            robots_diff,
            total_pairs,
        ),
        h_lsb: H_LSB,
        h_max_abs_err_lsb: h_max,
        h_mean_abs_err_lsb: if h_count > 0 {
            h_sum / h_count as f64
        } else {
            0.0
        },
        h_zero_agreement: if h_count > 0 {
            h_zero_same as f64 / h_count as f64
        } else {
            1.0
        },
        round_seconds_mean: mean(&secs),
        round_seconds_max: secs.iter().copied().fold(0.0, f64::max),
        per_scenario: rows,
        faults,
    })
}
