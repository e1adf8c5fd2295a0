//! What every allocation method is to the evaluation harness: a [`Policy`] maps a scenario
//! to an [`Allocation`] (the tasks each robot takes).
//!
//! Communication-free policies run `formica_core::decide` once per robot with only that
//! robot's own knowledge ([`CorePolicy`]); centralised ones (MILP, auction) see everything.

pub mod methods;

use crate::scenario::ScenarioData;
use formica_core::{decide_prepared, Choice, CompetitionModel, Scratch};

/// Largest task count the host-side cores are built for (the `large` preset has 4096).
pub const HOST_MAX_TASKS: usize = 8192;

/// Which tasks each robot takes: `per_robot[i]` lists task indices of robot i.
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Allocation {
    /// Task indices per robot.
    pub per_robot: Vec<Vec<u16>>,
}

/// Errors a policy can meet.
#[derive(Debug, thiserror::Error)]
pub enum PolicyError {
    /// The core refused the scenario or a robot.
    #[error("core: {0}")]
    Core(#[from] formica_core::Error),
    /// The solver failed.
    #[error("solver: {0}")]
    Solver(String),
    /// The method ran but has no allocation to offer (a time-limited solver that found no
    /// incumbent); the harness reports the scenario as unsolved for this method.
    #[error("no solution: {0}")]
    NoSolution(String),
    /// Anything else, with its reason.
    #[error("{0}")]
    Other(String),
}

/// Extra facts a method reports about its run (solver bounds, message counts).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunInfo {
    /// Best bound on the optimum the method proved (MILP dual bound), if any.
    pub bound: Option<f64>,
    /// Relative gap |bound − incumbent| / |incumbent|, if the method has one.
    pub gap: Option<f64>,
    /// Wall time of the method on this scenario, seconds.
    pub seconds: f64,
    /// Messages a communication-based protocol would need to reach this allocation.
    pub messages: Option<u64>,
    /// Objective of the solver's incumbent as the solver reports it (MILP), if any.
    #[serde(default)]
    pub incumbent: Option<f64>,
    /// Solver status in words (MILP: HiGHS model status, warm start used or not).
    #[serde(default)]
    pub status: Option<String>,
    /// What a protocol over the radio used (`cbba`, `formica-claims`, `greedy-claims`;
    /// [`crate::network`]).
    #[serde(default)]
    pub net: Option<crate::network::NetCounts>,
}

/// An allocation method.
pub trait Policy: Send + Sync {
    /// Method name as used on the command line and in the JSON (`amf`, `greedy`, …).
    fn name(&self) -> &str;
    /// Whether the method runs without any robot-to-robot communication.
    fn communication_free(&self) -> bool;
    /// Allocates the tasks of one scenario.
    ///
    /// # Errors
    /// [`PolicyError`] when the method cannot run on this scenario.
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError>;
}

/// A communication-free policy that runs the core's `decide` for every robot, each with only
/// its own position and capacity. The model is prepared once per scenario (every robot would
/// compute the same set-level pass), which gives the same decisions as preparing per robot.
#[derive(Debug, Clone)]
pub struct CorePolicy<M> {
    name: String,
    model: M,
}

impl<M> CorePolicy<M> {
    /// Wraps a competition model under a method name.
    pub fn new(name: impl Into<String>, model: M) -> Self {
        Self {
            name: name.into(),
            model,
        }
    }
}

impl<M: CompetitionModel + Clone + Send + Sync> Policy for CorePolicy<M> {
    fn name(&self) -> &str {
        &self.name
    }
    fn communication_free(&self) -> bool {
        true
    }
    fn allocate(&self, scn: &ScenarioData) -> Result<(Allocation, RunInfo), PolicyError> {
        let start = std::time::Instant::now();
        let core = scn.core()?;
        let mut model = self.model.clone();
        model.prepare(&core)?;
        let mut scratch = Box::new(Scratch::<HOST_MAX_TASKS>::new());
        let mut out = Box::new(Choice::<HOST_MAX_TASKS>::new());
        let mut per_robot = Vec::with_capacity(scn.robots.len());
        for robot in &scn.robots {
            decide_prepared(&core, robot, &model, &mut scratch, &mut out)?;
            per_robot.push(out.to_vec());
        }
        let info = RunInfo {
            seconds: start.elapsed().as_secs_f64(),
            ..RunInfo::default()
        };
        Ok((Allocation { per_robot }, info))
    }
}
