//! `formica-id`: the learned ID rule on the host (docs/ids.md §3b): an anonymous FORMICA
//! checkpoint, deployed through the core's [`formica_core::id_rule::IdOwned`] with a
//! correction fitted by `train --ids`.
//!
//! - [`IdModel`]: the file `train --ids --out m.ckpt` writes (magic `FORMICA-ID`, version,
//!   the correction, then the anonymous checkpoint's own bytes, CRC-32 over all of it);
//! - [`FormicaIdPolicy`]: the method `formica-id` (every robot decides with its own roster
//!   entry; a refused entry falls back to greedy, counted in `RunInfo::status`);
//! - [`fit`]: the correction's two anchors picked on a grid by the mean swarm objective on
//!   validation scenarios of the training domain, from a stream derived from the training
//!   seed (never an evaluation seed): the first on the small preset and 64 × 256 together,
//!   the second on the large preset ([`FitConfig`]). Every robot's anonymous ĥ is computed
//!   once per scenario and shared by the grid points. Deterministic: rayon splits the
//!   scenarios, the sums are taken in scenario order, ties go to the first grid point.

use super::{greedy_decision, RosterAssignment};
use crate::checkpoint::{crc32, Checkpoint, CheckpointError};
use crate::formica::{model_from_checkpoint, FormicaModel, PerTaskDensity};
use crate::policy::{Allocation, Policy, PolicyError, RunInfo, HOST_MAX_TASKS};
use crate::scenario::{generate, Domain, Preset, ScenarioData, ScenarioParams};
use formica_core::id_deal::IdError;
use formica_core::id_rule::{Anchor, IdCorrection, IdOwned};
use formica_core::quant::rule::{BlobRule, Deployed};
use formica_core::{decide_prepared, Choice, CompetitionModel, Robot, Scenario, Scratch};
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

/// Magic of an [`IdModel`] file.
pub const MAGIC: [u8; 10] = *b"FORMICA-ID";
/// Format version.
pub const VERSION: u16 = 1;

/// Why an ID model cannot be read, written or used.
#[derive(Debug, thiserror::Error)]
pub enum IdModelError {
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Not an ID model (an anonymous checkpoint is refused here, and the other way round).
    #[error("not a formica-id model (no FORMICA-ID header): train one with `train --ids`")]
    BadMagic,
    /// Another format version.
    #[error("formica-id model version {0}, this build reads {VERSION}")]
    Version(u16),
    /// Too short, or bytes after the end.
    #[error("formica-id model: {0}")]
    Corrupt(String),
    /// The CRC does not match.
    #[error("formica-id model: checksum mismatch")]
    Checksum,
    /// The correction is out of range.
    #[error("formica-id model: correction out of range: {0:?}")]
    Correction(IdCorrection),
    /// The anonymous checkpoint inside was refused.
    #[error("formica-id model: {0}")]
    Base(#[from] CheckpointError),
    /// The anonymous checkpoint's rule has no blob form.
    #[error("formica-id model: the anonymous rule has no deployable form")]
    Rule,
}

/// A `formica-id` model: the anonymous checkpoint and the fitted correction.
#[derive(Debug, Clone)]
pub struct IdModel {
    /// The anonymous FORMICA checkpoint.
    pub base: Checkpoint,
    /// The fitted correction.
    pub correction: IdCorrection,
    /// Mean validation objective of the picked correction on the small preset (first anchor)
    /// and the large preset (second anchor) ([`FitReport::validation`]).
    pub validation: [f64; 2],
}

fn anchor_bytes(a: &Anchor, out: &mut Vec<u8>) {
    out.extend_from_slice(&a.robots.to_le_bytes());
    out.extend_from_slice(&a.own.to_le_bytes());
    out.extend_from_slice(&a.floor.to_le_bytes());
    out.extend_from_slice(&a.anon.to_le_bytes());
    out.extend_from_slice(&a.bid.to_le_bytes());
    out.extend_from_slice(&a.free.to_le_bytes());
}

fn read_anchor(b: &[u8]) -> Anchor {
    let w = |i: usize| [b[i], b[i + 1], b[i + 2], b[i + 3]];
    Anchor {
        robots: u32::from_le_bytes(w(0)),
        own: f32::from_le_bytes(w(4)),
        floor: f32::from_le_bytes(w(8)),
        anon: f32::from_le_bytes(w(12)),
        bid: f32::from_le_bytes(w(16)),
        free: f32::from_le_bytes(w(20)),
    }
}

/// Bytes of the fixed part after the header: two anchors and two validation figures.
const FIXED: usize = 24 + 24 + 16;
const HEADER: usize = MAGIC.len() + 2;

impl IdModel {
    /// The file's bytes (module header).
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut out = Vec::new();
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        anchor_bytes(&self.correction.small, &mut out);
        anchor_bytes(&self.correction.large, &mut out);
        for v in self.validation {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&self.base.to_bytes());
        let crc = crc32(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        out
    }

    /// Reads [`Self::to_bytes`].
    ///
    /// # Errors
    /// Every [`IdModelError`] but `Io`.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, IdModelError> {
        if bytes.len() < MAGIC.len() || bytes[..MAGIC.len()] != MAGIC {
            return Err(IdModelError::BadMagic);
        }
        if bytes.len() < HEADER + FIXED + 4 {
            return Err(IdModelError::Corrupt(format!("{} bytes", bytes.len())));
        }
        let version = u16::from_le_bytes([bytes[MAGIC.len()], bytes[MAGIC.len() + 1]]);
        if version != VERSION {
            return Err(IdModelError::Version(version));
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        if crc32(body).to_le_bytes() != crc {
            return Err(IdModelError::Checksum);
        }
        let f = &body[HEADER..];
        let correction = IdCorrection {
            small: read_anchor(&f[0..24]),
            large: read_anchor(&f[24..48]),
        };
        if !correction.is_valid() {
            return Err(IdModelError::Correction(correction));
        }
        let v = |i: usize| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&f[i..i + 8]);
            f64::from_le_bytes(a)
        };
        let validation = [v(48), v(56)];
        let base = Checkpoint::from_bytes(&f[FIXED..])?;
        Ok(Self {
            base,
            correction,
            validation,
        })
    }

    /// Writes the file (atomically).
    ///
    /// # Errors
    /// [`IdModelError::Io`].
    pub fn save(&self, path: &Path) -> Result<(), IdModelError> {
        crate::atomic::write(path, self.to_bytes()).map_err(|source| IdModelError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Reads a file.
    ///
    /// # Errors
    /// [`IdModelError`].
    pub fn load(path: &Path) -> Result<Self, IdModelError> {
        let bytes = std::fs::read(path).map_err(|source| IdModelError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }
}

/// Whether the file at `path` starts with the [`IdModel`] magic (`formica` then plays the
/// anonymous checkpoint inside it).
pub fn is_id_model(path: &Path) -> bool {
    use std::io::Read;
    let mut head = [0u8; MAGIC.len()];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut head))
        .is_ok()
        && head == MAGIC
}

/// The anonymous part of a `formica-id` robot: the checkpoint's density network (densities
/// cached per task, as `formica` does) under the checkpoint's deployed rule.
pub type Inner = Deployed<PerTaskDensity<FormicaModel>>;

/// The method `formica-id`.
#[derive(Debug, Clone)]
pub struct FormicaIdPolicy {
    model: FormicaModel,
    rule: BlobRule,
    /// The correction.
    pub correction: IdCorrection,
}

/// A prepared model handed on without preparing it again (one prepare per scenario, shared
/// by every robot and, while fitting, by every grid point).
struct Prepared<'a, M>(&'a M);

impl<M: CompetitionModel> CompetitionModel for Prepared<'_, M> {
    fn prepare(&mut self, _scn: &Scenario<'_>) -> formica_core::Result<()> {
        Ok(())
    }
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        self.0.competing_bid(scn, j, robot, bid)
    }
}

/// Every robot's ĥ from a prepared inner model, computed once and read back: the fit scores
/// every grid point of a scenario on the same anonymous answers (robot-major rows of `t`
/// tasks; [`Rows::select`] picks the robot). The same bits as asking the inner model, which
/// is deterministic and sees the same bid.
struct Rows {
    h: Vec<f32>,
    t: usize,
    robot: std::cell::Cell<usize>,
}

impl Rows {
    /// The inner model's ĥ of every robot of `scn` on every task.
    fn of(scn: &ScenarioData, core: &Scenario<'_>, inner: &Inner) -> Result<Self, PolicyError> {
        let t = core.len();
        let mut h = vec![0.0f32; scn.robots.len() * t];
        let (mut values, mut weights, mut order) =
            (vec![0.0f32; t], vec![0.0f32; t], vec![0u16; t]);
        let mut out = vec![0u16; t];
        for (robot, row) in scn.robots.iter().zip(h.chunks_mut(t.max(1))) {
            let slices = formica_core::decide::ScratchSlices {
                values: &mut values,
                weights: &mut weights,
                order: &mut order,
            };
            formica_core::decide::decide_prepared_into(
                core,
                robot,
                &Prepared(inner),
                slices,
                &mut out,
                Some(row),
            )?;
        }
        Ok(Self {
            h,
            t,
            robot: std::cell::Cell::new(0),
        })
    }

    fn select(&self, k: usize) {
        self.robot.set(k);
    }
}

impl CompetitionModel for &Rows {
    fn prepare(&mut self, _scn: &Scenario<'_>) -> formica_core::Result<()> {
        Ok(())
    }
    fn competing_bid(&self, _scn: &Scenario<'_>, j: usize, _robot: &Robot, _bid: f32) -> f32 {
        self.h
            .get(self.robot.get() * self.t + j)
            .copied()
            .unwrap_or(0.0)
    }
}

impl FormicaIdPolicy {
    /// The method of an anonymous checkpoint and a correction.
    ///
    /// # Errors
    /// [`IdModelError::Base`] for a checkpoint the float model refuses, [`IdModelError::Rule`]
    /// for a rule without a blob form, [`IdModelError::Correction`] out of range.
    pub fn new(base: &Checkpoint, correction: IdCorrection) -> Result<Self, IdModelError> {
        if !correction.is_valid() {
            return Err(IdModelError::Correction(correction));
        }
        Ok(Self {
            model: model_from_checkpoint(base)?,
            rule: crate::export::checkpoint_rule(base).ok_or(IdModelError::Rule)?,
            correction,
        })
    }

    /// The method of an anonymous checkpoint under another deployment rule than its own (a
    /// blob's, for the int8-vs-float comparison) and a correction.
    ///
    /// # Errors
    /// As [`Self::new`] ([`IdModelError::Rule`] for a rule out of range).
    pub fn with_rule(
        base: &Checkpoint,
        rule: BlobRule,
        correction: IdCorrection,
    ) -> Result<Self, IdModelError> {
        if !rule.is_valid() {
            return Err(IdModelError::Rule);
        }
        Ok(Self {
            rule,
            ..Self::new(base, correction)?
        })
    }

    /// The method of an [`IdModel`].
    ///
    /// # Errors
    /// As [`Self::new`].
    pub fn from_model(m: &IdModel) -> Result<Self, IdModelError> {
        Self::new(&m.base, m.correction)
    }

    /// Loads an [`IdModel`] file.
    ///
    /// # Errors
    /// [`IdModelError`].
    pub fn load(path: &Path) -> Result<Self, IdModelError> {
        Self::from_model(&IdModel::load(path)?)
    }

    /// The anonymous model, prepared for `core`.
    fn inner(&self, core: &Scenario<'_>) -> Result<Inner, PolicyError> {
        let mut inner = Deployed::new(PerTaskDensity::new(self.model.clone()), self.rule);
        inner.prepare(core)?;
        Ok(inner)
    }

    /// Every robot's decision with roster `roster` under `correction`, on a prepared inner
    /// model; and how many robots fell back to greedy.
    fn decide_all(
        scn: &ScenarioData,
        core: &Scenario<'_>,
        inner: &Inner,
        correction: IdCorrection,
        roster: &RosterAssignment,
    ) -> Result<(Allocation, usize), PolicyError> {
        Self::decide_all_with(scn, core, Prepared(inner), correction, roster, |_, _| {})
    }

    /// [`Self::decide_all`] over any prepared inner model; `select(inner, k)` runs before
    /// robot k decides (the fit's cached rows switch to robot k's there).
    fn decide_all_with<M: CompetitionModel>(
        scn: &ScenarioData,
        core: &Scenario<'_>,
        inner: M,
        correction: IdCorrection,
        roster: &RosterAssignment,
        select: impl Fn(&M, usize),
    ) -> Result<(Allocation, usize), PolicyError> {
        let mut rule = Box::new(IdOwned::<_, HOST_MAX_TASKS>::new(
            inner,
            correction,
            roster
                .entry(0)
                .unwrap_or(formica_core::roster::Roster { id: 0, robots: 0 }),
        ));
        rule.assume_capacity(scn.robots.first().map_or(0.0, |r| r.capacity));
        let begun = rule.begin(core);
        let mut scratch = Box::new(Scratch::<HOST_MAX_TASKS>::new());
        let mut out = Box::new(Choice::<HOST_MAX_TASKS>::new());
        let mut per_robot = Vec::with_capacity(scn.robots.len());
        let mut fallbacks = 0usize;
        for (k, robot) in scn.robots.iter().enumerate() {
            let entry = match (&begun, roster.entry(k)) {
                (Err(IdError::Core(e)), _) => return Err((*e).into()),
                (Ok(()), Some(entry)) => rule.set_roster(entry).is_ok(),
                // the first entry refused: every robot whose own entry is fine still plays
                (Err(IdError::Roster(_)), Some(entry)) => rule.set_roster(entry).is_ok(),
                (_, None) => false,
            };
            if entry {
                select(&rule.inner, k);
                decide_prepared(core, robot, &*rule, &mut scratch, &mut out)?;
                per_robot.push(out.to_vec());
            } else {
                fallbacks += 1;
                per_robot.push(greedy_decision(core, robot)?);
            }
        }
        Ok((Allocation { per_robot }, fallbacks))
    }

    /// The allocation with an explicit roster (faults: the roster may be wrong).
    ///
    /// # Errors
    /// [`PolicyError::Core`] for a scenario the core refuses.
    pub fn allocate_with(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<(Allocation, usize), PolicyError> {
        let world = super::believed_world(scn, roster);
        let core = Scenario::new(&scn.tasks, world)?;
        let inner = self.inner(&core)?;
        Self::decide_all(scn, &core, &inner, self.correction, roster)
    }
}

impl super::IdPolicy for FormicaIdPolicy {
    fn allocate_roster(
        &self,
        scn: &ScenarioData,
        roster: &RosterAssignment,
    ) -> Result<(Allocation, usize), PolicyError> {
        self.allocate_with(scn, roster)
    }
}

impl Policy for FormicaIdPolicy {
    fn name(&self) -> &str {
        "formica-id"
    }
    fn communication_free(&self) -> bool {
        true
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = Instant::now();
        let (alloc, fallbacks) = self.allocate_with(scn, &RosterAssignment::by_index(scn))?;
        Ok((
            alloc,
            RunInfo {
                seconds: start.elapsed().as_secs_f64(),
                status: Some(format!(
                    "formica-id: {fallbacks} robots fell back to greedy"
                )),
                ..RunInfo::default()
            },
        ))
    }
}

/// Settings of [`fit`] (docs/ids.md §3b, "Training").
///
/// The correction's first anchor is fitted on two scales of the same task density (four
/// tasks and the same area per robot), `small` and `mid`, by the sum of their mean
/// objectives as shares of their bounds Σ C (so each scale counts alike), and placed at
/// `mid`'s swarm size; the second anchor is fitted on `large` and placed at its swarm size.
/// Between the two the weights follow ln N ([`IdCorrection::at`]).
#[derive(Debug, Clone, PartialEq)]
pub struct FitConfig {
    /// Candidate own-task bonuses.
    pub own: Vec<f32>,
    /// Candidate floors.
    pub floor: Vec<f32>,
    /// Candidate weights of the anonymous model's ratio.
    pub anon: Vec<f32>,
    /// Candidate weights of the normalised bid.
    pub bid: Vec<f32>,
    /// Candidate weights of the owner's share of leaving a task.
    pub free: Vec<f32>,
    /// Validation scenarios of the first anchor's smaller scale (the small preset).
    pub small: (ScenarioParams, u64),
    /// Validation scenarios of the first anchor's larger scale (64 × 256 on 600 × 400: the
    /// small preset with 4 × the robots, tasks and area); none (0 scenarios) places the
    /// first anchor at `small`'s swarm size.
    pub mid: (ScenarioParams, u64),
    /// Validation scenarios of the second anchor (the large preset).
    pub large: (ScenarioParams, u64),
}

/// The scale of [`FitConfig::mid`]: the small preset with 64 robots, 256 tasks on 600 × 400.
pub fn mid_scale() -> ScenarioParams {
    ScenarioParams {
        robots: 64,
        tasks: 256,
        width: 600.0,
        height: 400.0,
        ..ScenarioParams::preset(Preset::Small)
    }
}

impl Default for FitConfig {
    fn default() -> Self {
        Self {
            own: vec![0.0, 0.1, 0.25, 0.5, 1.0, 4.0],
            floor: vec![0.0],
            anon: vec![0.0, 0.1, 0.3, 1.0],
            bid: vec![0.0, 0.01, 0.1, 0.5],
            free: vec![0.0, 0.1],
            small: (ScenarioParams::preset(Preset::Small), 64),
            mid: (mid_scale(), 16),
            large: (ScenarioParams::preset(Preset::Large), 4),
        }
    }
}

/// What [`fit`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct FitReport {
    /// The picked correction.
    pub correction: IdCorrection,
    /// Mean validation objective of the pick on `small` (first anchor) and `large` (second).
    pub validation: [f64; 2],
    /// Mean validation objective of the first anchor on `mid` (0 without mid scenarios).
    pub mid: f64,
    /// Every grid point (its `robots` is 0) with its mean validation objective on `small`,
    /// `mid` and `large`.
    pub grid: Vec<(Anchor, [f64; 3])>,
}

/// The validation seed of training seed `seed` (a stream of the training domain no step
/// and no anonymous selection uses).
pub fn validation_seed(seed: u64) -> u64 {
    seed ^ 0x4944_5f46_4954_0000 // "ID_FIT"
}

/// Σ C of a scale's scenarios (robots × capacity; the mean capacity when it is drawn).
fn bound(params: &ScenarioParams) -> f64 {
    let c = match params.capacity_max {
        Some(hi) => 0.5 * (f64::from(params.capacity) + f64::from(hi)),
        None => f64::from(params.capacity),
    };
    (f64::from(params.robots) * c).max(f64::MIN_POSITIVE)
}

/// The first index of the largest value (ties to the first grid point).
fn argmax(v: &[f64]) -> usize {
    let mut k = 0usize;
    for (i, &x) in v.iter().enumerate() {
        if v.get(k).is_some_and(|&b| x > b) {
            k = i;
        }
    }
    k
}

/// Fits the correction of `base` (module header, [`FitConfig`]).
///
/// # Errors
/// [`IdModelError`] for a checkpoint that does not deploy; a scenario the core refuses is
/// reported as [`IdModelError::Corrupt`].
pub fn fit(base: &Checkpoint, seed: u64, cfg: &FitConfig) -> Result<FitReport, IdModelError> {
    let policy = FormicaIdPolicy::new(base, IdCorrection::constant(0.0, 0.0, 1.0, 0.0, 0.0))?;
    let mut grid: Vec<Anchor> = Vec::new();
    for &own in &cfg.own {
        for &floor in &cfg.floor {
            for &anon in &cfg.anon {
                for &bid in &cfg.bid {
                    for &free in &cfg.free {
                        let a = Anchor {
                            robots: 0,
                            own,
                            floor,
                            anon,
                            bid,
                            free,
                        };
                        if a.total() > 0.0 {
                            grid.push(a);
                        }
                    }
                }
            }
        }
    }
    if grid.is_empty() {
        return Err(IdModelError::Corrupt("empty fit grid".into()));
    }
    let vseed = validation_seed(seed);
    let score = |params: &ScenarioParams, n: u64| -> Result<Vec<f64>, IdModelError> {
        let per_scenario: Vec<Result<Vec<f64>, PolicyError>> = (0..n)
            .into_par_iter()
            .map(|i| {
                let scn = generate(params, Domain::Train, vseed, i);
                let roster = RosterAssignment::by_index(&scn);
                let core = Scenario::new(&scn.tasks, scn.world)?;
                let rows = Rows::of(&scn, &core, &policy.inner(&core)?)?;
                grid.iter()
                    .map(|a| {
                        let c = IdCorrection::constant(a.own, a.floor, a.anon, a.bid, a.free);
                        let (alloc, _) = FormicaIdPolicy::decide_all_with(
                            &scn,
                            &core,
                            &rows,
                            c,
                            &roster,
                            |r, k| r.select(k),
                        )?;
                        Ok(crate::formica::objective(&scn, &alloc).0)
                    })
                    .collect()
            })
            .collect();
        let mut sums = vec![0.0f64; grid.len()];
        for r in per_scenario {
            let r = r.map_err(|e| IdModelError::Corrupt(e.to_string()))?;
            for (s, v) in sums.iter_mut().zip(r) {
                *s += v;
            }
        }
        Ok(sums.into_iter().map(|s| s / n.max(1) as f64).collect())
    };
    let small = score(&cfg.small.0, cfg.small.1)?;
    let mid = score(&cfg.mid.0, cfg.mid.1)?;
    let large = score(&cfg.large.0, cfg.large.1)?;
    let (bs, bm) = (bound(&cfg.small.0), bound(&cfg.mid.0));
    let with_mid = cfg.mid.1 > 0;
    let first: Vec<f64> = small
        .iter()
        .zip(&mid)
        .map(|(&s, &m)| s / bs + if with_mid { m / bm } else { 0.0 })
        .collect();
    let (ks, kl) = (argmax(&first), argmax(&large));
    let at = |k: usize, robots: u32| Anchor { robots, ..grid[k] };
    let first_robots = if with_mid {
        cfg.mid.0.robots.max(cfg.small.0.robots)
    } else {
        cfg.small.0.robots
    };
    let correction = IdCorrection {
        small: at(ks, first_robots),
        large: at(kl, cfg.large.0.robots.max(first_robots)),
    };
    let pick = |v: &[f64], k: usize| v.get(k).copied().unwrap_or(0.0);
    Ok(FitReport {
        correction,
        validation: [pick(&small, ks), pick(&large, kl)],
        mid: if with_mid { pick(&mid, ks) } else { 0.0 },
        grid: grid
            .iter()
            .enumerate()
            .map(|(i, &a)| (a, [pick(&small, i), pick(&mid, i), pick(&large, i)]))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::{TrainConfig, TrainPreset};
    use formica_core::model::ROBOT_SHAPE;

    /// A checkpoint with small deterministic weights (not trained: enough for the plumbing).
    fn untrained() -> Checkpoint {
        let config = TrainConfig::preset(TrainPreset::Best, 3);
        let n = ROBOT_SHAPE.params();
        Checkpoint {
            shape: ROBOT_SHAPE,
            config,
            seed: 3,
            weights: (0..n)
                .map(|i| ((i * 37 % 101) as f32 - 50.0) * 1e-3)
                .collect(),
            summary: Default::default(),
        }
    }

    #[test]
    fn model_files_round_trip_and_refuse_bad_bytes() {
        let m = IdModel {
            base: untrained(),
            correction: IdCorrection {
                small: Anchor {
                    robots: 16,
                    own: 1.0,
                    floor: 0.05,
                    anon: 0.3,
                    bid: 0.1,
                    free: 0.5,
                },
                large: Anchor {
                    robots: 64,
                    own: 0.2,
                    floor: 0.0,
                    anon: 1.0,
                    bid: 0.0,
                    free: 0.0,
                },
            },
            validation: [7.0, 30.0],
        };
        let bytes = m.to_bytes();
        let back = IdModel::from_bytes(&bytes).unwrap();
        assert_eq!(back.correction, m.correction);
        assert_eq!(back.validation, m.validation);
        assert_eq!(back.base.to_bytes(), m.base.to_bytes());
        // an anonymous checkpoint is not an ID model, and an ID model is not a checkpoint
        assert!(matches!(
            IdModel::from_bytes(&m.base.to_bytes()),
            Err(IdModelError::BadMagic)
        ));
        assert!(Checkpoint::from_bytes(&bytes).is_err());
        let mut flipped = bytes.clone();
        flipped[HEADER + 5] ^= 1;
        assert!(matches!(
            IdModel::from_bytes(&flipped),
            Err(IdModelError::Checksum)
        ));
        assert!(matches!(
            IdModel::from_bytes(&bytes[..HEADER + 3]),
            Err(IdModelError::Corrupt(_))
        ));
        let mut bad = m.clone();
        bad.correction.small.own = -1.0;
        assert!(matches!(
            IdModel::from_bytes(&bad.to_bytes()),
            Err(IdModelError::Correction(_))
        ));
    }

    #[test]
    fn the_registry_loads_both_methods_from_an_id_model() {
        use crate::methods::{policy_by_name, MethodError, MethodOptions};
        let dir = std::env::temp_dir().join(format!("formica-id-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (id_path, anon_path) = (dir.join("m.ckpt"), dir.join("anon.ckpt"));
        let m = IdModel {
            base: untrained(),
            correction: IdCorrection::constant(1.0, 0.0, 0.1, 0.5, 0.0),
            validation: [0.0, 0.0],
        };
        m.save(&id_path).unwrap();
        m.base.save(&anon_path).unwrap();
        let opts = |p: &std::path::Path| MethodOptions {
            model: Some(p.to_path_buf()),
            ..MethodOptions::default()
        };
        assert!(is_id_model(&id_path) && !is_id_model(&anon_path));
        assert_eq!(
            policy_by_name("formica-id", &opts(&id_path))
                .unwrap()
                .name(),
            "formica-id"
        );
        assert_eq!(
            policy_by_name("formica", &opts(&id_path)).unwrap().name(),
            "formica"
        );
        // an anonymous checkpoint has no correction: a clear error, not a guess
        match policy_by_name("formica-id", &opts(&anon_path)) {
            Err(MethodError::Model(why)) => assert!(why.contains("train --ids"), "{why}"),
            other => panic!(
                "expected a model error, got {:?}",
                other.map(|p| p.name().to_string())
            ),
        }
        assert!(matches!(
            policy_by_name("formica-id", &MethodOptions::default()),
            Err(MethodError::ModelRequired)
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn cached_rows_decide_as_the_inner_model() {
        // the fit's shared ĥ rows give every grid point the decisions of the policy itself
        let p = FormicaIdPolicy::new(
            &untrained(),
            IdCorrection::constant(0.0, 0.0, 1.0, 0.0, 0.0),
        )
        .unwrap();
        for params in [ScenarioParams::preset(Preset::Small), mid_scale()] {
            let scn = generate(&params, Domain::Train, 9, 0);
            let roster = RosterAssignment::by_index(&scn);
            let core = Scenario::new(&scn.tasks, scn.world).unwrap();
            let inner = p.inner(&core).unwrap();
            let rows = Rows::of(&scn, &core, &inner).unwrap();
            for c in [
                IdCorrection::constant(0.0, 0.0, 1.0, 0.0, 0.0),
                IdCorrection::constant(0.25, 0.0, 0.3, 0.5, 0.0),
                IdCorrection::constant(1.0, 0.1, 0.1, 0.01, 0.1),
            ] {
                let direct = FormicaIdPolicy::decide_all(&scn, &core, &inner, c, &roster).unwrap();
                let cached =
                    FormicaIdPolicy::decide_all_with(&scn, &core, &rows, c, &roster, |r, k| {
                        r.select(k)
                    })
                    .unwrap();
                assert_eq!(direct.0.per_robot, cached.0.per_robot);
            }
        }
    }

    #[test]
    fn policy_runs_falls_back_and_fit_is_deterministic() {
        let base = untrained();
        let p =
            FormicaIdPolicy::new(&base, IdCorrection::constant(1.0, 0.05, 0.3, 0.1, 1.0)).unwrap();
        let scn = generate(&ScenarioParams::preset(Preset::Small), Domain::Eval, 1, 0);
        let (a, info) = p.allocate(&scn).unwrap();
        assert_eq!(a.per_robot.len(), 16);
        assert_eq!(
            info.status.as_deref(),
            Some("formica-id: 0 robots fell back to greedy")
        );
        // every robot within its capacity
        let bids = scn.bid_matrix();
        let t = scn.tasks.len();
        for (i, tasks) in a.per_robot.iter().enumerate() {
            let load: f32 = tasks.iter().map(|&j| bids[i * t + usize::from(j)]).sum();
            assert!(load <= scn.robots[i].capacity * (1.0 + 1e-5));
        }
        // an ID ≥ N falls back to greedy for that robot only
        let mut roster = RosterAssignment::by_index(&scn);
        roster.ids[0] = 99;
        let (b, fallbacks) = p.allocate_with(&scn, &roster).unwrap();
        assert_eq!(fallbacks, 1);
        assert_eq!(b.per_robot[1..], a.per_robot[1..]);
        // a swarm of one has nobody to share with: its robot plays greedy
        let one = crate::scenario::on_a_line(10.0, &[1.0, 2.0], &[(1.0, 1.0)]);
        let (c, info) = p.allocate(&one).unwrap();
        assert_eq!(
            info.status.as_deref(),
            Some("formica-id: 1 robots fell back to greedy")
        );
        assert_eq!(c.per_robot.len(), 1);
        // two robots with the same ID: nobody can see it, both play the same owner's part
        let mut dup = RosterAssignment::by_index(&scn);
        dup.ids[1] = 0;
        assert!(matches!(
            dup.validate(&scn),
            Err(super::super::IdsError::DuplicateId { id: 0, .. })
        ));
        let (_, fallbacks) = p.allocate_with(&scn, &dup).unwrap();
        assert_eq!(fallbacks, 0);
        // the fit on a tiny grid: same seed, same pick
        let cfg = FitConfig {
            own: vec![0.0, 1.0],
            floor: vec![0.0, 0.1],
            anon: vec![1.0],
            bid: vec![0.0],
            free: vec![0.0],
            small: (ScenarioParams::preset(Preset::Small), 2),
            mid: (mid_scale(), 1),
            large: (ScenarioParams::preset(Preset::Small), 1),
        };
        let f1 = fit(&base, 5, &cfg).unwrap();
        let f2 = fit(&base, 5, &cfg).unwrap();
        assert_eq!(f1, f2);
        assert_eq!(f1.grid.len(), 4);
        assert!(f1.correction.is_valid());
        // the first anchor sits at the mid scale's N, the second at the large scale's
        assert_eq!(
            (f1.correction.small.robots, f1.correction.large.robots),
            (64, 64)
        );
        // without mid scenarios the first anchor is the small preset's alone
        let small_only = fit(
            &base,
            5,
            &FitConfig {
                mid: (mid_scale(), 0),
                ..cfg.clone()
            },
        )
        .unwrap();
        assert_eq!(small_only.correction.small.robots, 16);
        assert_eq!(small_only.mid, 0.0);
        let best_small = small_only
            .grid
            .iter()
            .map(|g| g.1[0])
            .fold(f64::MIN, f64::max);
        assert_eq!(small_only.validation[0], best_small);
    }
}
