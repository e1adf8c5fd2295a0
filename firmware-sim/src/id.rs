//! `formica-id` from the weight blob (docs/ids.md §3b): a swarm of int8 cores, robot k with
//! its roster entry (ID k of N), against the float `formica-id` of the model the blob was
//! exported from (`formica_host::ids::learn::FormicaIdPolicy`).
//!
//! Each core owns its copy of the blob, validates it with the core's check, and decides with
//! [`formica_core::quant::QuantModel::deployed_id`] through
//! [`formica_core::id_rule::decide_or_anonymous`]: its own set-level pass, the deal, the
//! owners' shares and its knapsack, exactly as a robot does. A roster entry the core refuses
//! makes that robot decide with the blob's anonymous rule (counted in
//! [`IdSimReport::anonymous_fallbacks`]; the host's float method plays greedy there, so such
//! robots are not part of a parity claim; the by-index roster has none).
//!
//! The metric is the anonymous parity's: the share of (robot, task) pairs decided alike
//! ([`formica_host::metrics::disagreements`]) and the relative difference of the mean
//! objective; [`crate::sim::Agreement::holds`] applies the trainer's bounds
//! ([`formica_host::train::PARITY_AGREEMENT`], [`formica_host::train::PARITY_OBJECTIVE`]).

use crate::sim::{Agreement, SimConfig, SimError};
use crate::swarm::{BlobCopies, CAPACITY};
use formica_core::id_rule::{decide_or_anonymous, Decided, IdCorrection, IdOwned};
use formica_core::quant::rule::Deployed;
use formica_core::quant::{Activation, RobotQuantModel};
use formica_core::roster::Roster;
use formica_core::{Choice, Scratch};
use formica_host::ids::learn::{FormicaIdPolicy, IdModel};
use formica_host::metrics::{disagreements, evaluate};
use formica_host::policy::{Allocation, Policy};
use formica_host::scenario::{generate, Domain, ScenarioData, ScenarioParams};
use rayon::prelude::*;
use serde::Serialize;
use std::time::Instant;

/// One robot's `formica-id` on the int8 model.
type IdRule<'b, A> = IdOwned<Deployed<RobotQuantModel<'b, A>>, CAPACITY>;

/// One simulated `formica-id` robot: its blob copy's model under the ID rule with its own
/// roster entry, and its scratch.
#[derive(Debug)]
pub struct IdCore<'b, A: Activation> {
    rule: Box<IdRule<'b, A>>,
    scratch: Box<Scratch<CAPACITY>>,
    choice: Box<Choice<CAPACITY>>,
}

impl<'b, A: Activation> IdCore<'b, A> {
    /// Validates `blob` and builds the robot with roster entry `roster`.
    ///
    /// # Errors
    /// The core's [`formica_core::blob::BlobError`] (an anonymous blob:
    /// [`formica_core::blob::BlobError::NoIdSection`]).
    pub fn new(blob: &'b [u8], roster: Roster) -> Result<Self, SimError> {
        let model = RobotQuantModel::<A>::from_bytes(blob)?;
        Ok(Self {
            rule: Box::new(model.deployed_id::<CAPACITY>(roster)?),
            scratch: Box::new(Scratch::new()),
            choice: Box::new(Choice::new()),
        })
    }

    /// Decides on `data` as robot `k` (its position and capacity); returns the chosen tasks
    /// and which rule decided.
    ///
    /// # Errors
    /// The core's refusal of the scenario or the robot.
    pub fn decide(
        &mut self,
        data: &ScenarioData,
        k: usize,
    ) -> Result<(Vec<u16>, Decided), SimError> {
        let scn = data.core()?;
        let me = data
            .robots
            .get(k)
            .ok_or_else(|| SimError::Config(format!("no robot {k}")))?;
        let decided = decide_or_anonymous(
            &scn,
            me,
            &mut self.rule,
            &mut self.scratch,
            &mut self.choice,
        )?;
        Ok((self.choice.to_vec(), decided))
    }
}

/// Per-scenario figures of [`simulate_id`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdScenarioRow {
    /// Scenario index.
    pub index: u64,
    /// Float `formica-id` objective.
    pub objective_float: f64,
    /// Int8 `formica-id` objective.
    pub objective_quant: f64,
    /// (robot, task) pairs that differ.
    pub pair_disagreements: usize,
    /// Wall time of the int8 round (all cores), seconds.
    pub round_seconds: f64,
}

/// What the `formica-id` comparison reports.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct IdSimReport {
    /// Preset name.
    pub scale: String,
    /// Robots N.
    pub robots: u32,
    /// Tasks T.
    pub tasks: usize,
    /// Scenarios.
    pub scenarios: u32,
    /// Evaluation seed.
    pub seed: u64,
    /// Activation bits of the blob.
    pub act_bits: u8,
    /// Blob payload CRC-32.
    pub weights_crc: u32,
    /// The blob's anonymous rule, as text.
    pub rule: String,
    /// The blob's ID correction.
    pub correction: IdCorrection,
    /// Whether the model file's correction is the blob's.
    pub correction_is_models: bool,
    /// Whether the model file's anonymous rule is the blob's.
    pub rule_is_models: bool,
    /// Decisions and objective, int8 against float (flattened: the same JSON keys).
    #[serde(flatten)]
    pub agreement: Agreement,
    /// Int8 robots that decided with the anonymous rule (roster refused), over all scenarios.
    pub anonymous_fallbacks: usize,
    /// Mean wall time of one int8 round, seconds.
    pub round_seconds_mean: f64,
    /// Per scenario.
    pub per_scenario: Vec<IdScenarioRow>,
}

fn objective(data: &ScenarioData, per_robot: &[Vec<u16>]) -> Result<f64, SimError> {
    let alloc = Allocation {
        per_robot: per_robot.to_vec(),
    };
    Ok(evaluate(data, &data.bid_matrix(), &alloc)?.objective)
}

/// Runs the int8 `formica-id` swarm of `blob` against the float `formica-id` of `model` on
/// `cfg.scenarios` evaluation scenarios (robot k has ID k of N). Faults are not run here
/// (`cfg` must give none).
///
/// # Errors
/// [`SimError`] for a refused blob (an anonymous one included), model, scenario or settings.
pub fn simulate_id<A: Activation>(
    blob: &[u8],
    model: &IdModel,
    cfg: &SimConfig,
) -> Result<IdSimReport, SimError> {
    cfg.validate()?;
    if !(cfg.dropout.is_empty() && cfg.believed_robots.is_empty() && cfg.position_noise.is_empty())
    {
        return Err(SimError::Config(
            "the formica-id comparison runs no faults (docs/ids.md §5 has the ID rules' fault curves)"
                .into(),
        ));
    }
    let parsed = formica_core::blob::Blob::parse(blob)?;
    let correction = parsed
        .id_correction()
        .ok_or(formica_core::blob::BlobError::NoIdSection)?;
    // the float side runs the blob's rule and correction (whether the model file's are the
    // same is reported)
    let float = FormicaIdPolicy::with_rule(&model.base, parsed.rule(), correction)
        .map_err(|e| SimError::Config(format!("model: {e}")))?;
    let params = ScenarioParams::preset(cfg.scale);
    let n = params.robots as usize;
    let copies = BlobCopies::new(blob, n);
    let mut cores = copies
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let roster = Roster {
                id: u32::try_from(k).unwrap_or(u32::MAX),
                robots: params.robots,
            };
            IdCore::<A>::new(b, roster)
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut rows = Vec::new();
    let (mut pairs, mut robots_diff, mut fallbacks) = (0usize, 0usize, 0usize);
    for i in 0..u64::from(cfg.scenarios) {
        let data = generate(&params, Domain::Eval, cfg.seed, i);
        let (float_alloc, _) = float
            .allocate(&data)
            .map_err(|e| SimError::Config(format!("float formica-id: {e}")))?;
        let start = Instant::now();
        let decisions = cores
            .par_iter_mut()
            .enumerate()
            .map(|(k, core)| core.decide(&data, k))
            .collect::<Result<Vec<_>, _>>()?;
        let round_seconds = start.elapsed().as_secs_f64();
        fallbacks += decisions
            .iter()
            .filter(|(_, d)| matches!(d, Decided::Anonymous(_)))
            .count();
        let quant_alloc: Vec<Vec<u16>> = decisions.into_iter().map(|(c, _)| c).collect();
        let (p, r) = disagreements(&quant_alloc, &float_alloc.per_robot, data.tasks.len());
        pairs += p;
        robots_diff += r;
        rows.push(IdScenarioRow {
            index: i,
            objective_float: objective(&data, &float_alloc.per_robot)?,
            objective_quant: objective(&data, &quant_alloc)?,
            pair_disagreements: p,
            round_seconds,
        });
    }
    let mean = |f: &dyn Fn(&IdScenarioRow) -> f64| {
        rows.iter().map(f).sum::<f64>() / rows.len().max(1) as f64
    };
    let total_pairs = cfg.scenarios as usize * n * params.tasks;
    Ok(IdSimReport {
        scale: format!("{:?}", cfg.scale).to_lowercase(),
        robots: params.robots,
        tasks: params.tasks,
        scenarios: cfg.scenarios,
        seed: cfg.seed,
        act_bits: A::BITS,
        weights_crc: parsed.crc(),
        rule: format!("{:?}", parsed.rule()),
        correction,
        correction_is_models: correction == model.correction,
        rule_is_models: formica_host::export::checkpoint_rule(&model.base) == Some(parsed.rule()),
        agreement: Agreement::of(
            &rows
                .iter()
                .map(|r| (r.objective_float, r.objective_quant))
                .collect::<Vec<_>>(),
            pairs,
            robots_diff,
            total_pairs,
        ),
        anonymous_fallbacks: fallbacks,
        round_seconds_mean: mean(&|r| r.round_seconds),
        per_scenario: rows,
    })
}
