//! The simulated swarm: one [`RobotCore`] per robot, each with its own copy of the weight
//! blob, its own validated model, state and scratch, and nothing shared (issue 4,
//! "firmware-sim").
//!
//! A decision round hands every core only what a real robot has ([`RobotView`]: the task
//! list, N, the workspace, its own position and capacity); the core runs the whole
//! `formica_core::decide` (its own set-level pass, its own T density evaluations, its own
//! knapsack), exactly as the firmware does. Cores run in parallel (rayon) but touch only
//! their own memory, so the result does not depend on the thread count.

use formica_core::blob::BlobError;
use formica_core::quant::rule::Deployed;
use formica_core::quant::{Activation, RobotQuantModel};
use formica_core::{decide, Choice, CompetitionModel, Robot, Scenario, Scratch, Task, World};
use rayon::prelude::*;
use std::cell::RefCell;

/// Task capacity of a simulated core (the host's, 8192; the firmware's profiles are 64 and
/// 4096).
pub const CAPACITY: usize = formica_host::policy::HOST_MAX_TASKS;

/// What one robot knows when it decides.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotView {
    /// The task list (positions as this robot perceives them).
    pub tasks: Vec<Task>,
    /// The workspace, the swarm size N it assumes, ε.
    pub world: World,
    /// Its own position and capacity.
    pub me: Robot,
}

/// A competition model that records the ĥ it hands out (per core, no sharing).
#[derive(Debug)]
pub struct Recorder<C> {
    inner: C,
    h: RefCell<Vec<f32>>,
}

impl<C> Recorder<C> {
    /// Wraps a model.
    pub fn new(inner: C) -> Self {
        Self {
            inner,
            h: RefCell::new(Vec::new()),
        }
    }
    /// The wrapped model.
    pub fn inner(&self) -> &C {
        &self.inner
    }
    /// The ĥ of the last decision, by task (NaN where none was asked).
    pub fn h(&self) -> Vec<f32> {
        self.h.borrow().clone()
    }
}

impl<C: CompetitionModel> CompetitionModel for Recorder<C> {
    fn prepare(&mut self, scn: &Scenario<'_>) -> formica_core::Result<()> {
        {
            let mut h = self.h.borrow_mut();
            h.clear();
            h.resize(scn.len(), f32::NAN);
        }
        self.inner.prepare(scn)
    }
    fn competing_bid(&self, scn: &Scenario<'_>, j: usize, robot: &Robot, bid: f32) -> f32 {
        let v = self.inner.competing_bid(scn, j, robot, bid);
        if let Some(slot) = self.h.borrow_mut().get_mut(j) {
            *slot = v;
        }
        v
    }
}

/// The robot's model: the quantised density model under the blob's deployment rule.
pub type QuantCompetition<'b, A> = Deployed<RobotQuantModel<'b, A>>;

/// One robot's decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Chosen task indices, in the order taken.
    pub chosen: Vec<u16>,
    /// ĥ_j (bid units) the knapsack used.
    pub h: Vec<f32>,
    /// The bids b_kj.
    pub bids: Vec<f32>,
}

/// One simulated robot: a validated view of its own blob copy, its state and its scratch.
#[derive(Debug)]
pub struct RobotCore<'b, A: Activation> {
    model: Recorder<QuantCompetition<'b, A>>,
    scratch: Box<Scratch<CAPACITY>>,
    choice: Box<Choice<CAPACITY>>,
}

impl<'b, A: Activation> RobotCore<'b, A> {
    /// Validates `blob` (the core's own check) and builds the robot.
    ///
    /// # Errors
    /// The core's [`BlobError`].
    pub fn new(blob: &'b [u8]) -> Result<Self, BlobError> {
        Ok(Self {
            model: Recorder::new(RobotQuantModel::<A>::from_bytes(blob)?.deployed()),
            scratch: Box::new(Scratch::new()),
            choice: Box::new(Choice::new()),
        })
    }

    /// Decides from what the robot knows.
    ///
    /// # Errors
    /// The core's refusal of the view.
    pub fn decide(&mut self, view: &RobotView) -> formica_core::Result<Decision> {
        let scn = Scenario::new(&view.tasks, view.world)?;
        decide(
            &scn,
            &view.me,
            &mut self.model,
            &mut self.scratch,
            &mut self.choice,
        )?;
        Ok(Decision {
            chosen: self.choice.to_vec(),
            h: self.model.h(),
            bids: self.scratch.bids()[..scn.len()].to_vec(),
        })
    }

    /// The model (for reports that recompute ĥ).
    pub fn model(&self) -> &QuantCompetition<'b, A> {
        self.model.inner()
    }

    /// The scratch of the last decision.
    pub fn scratch(&self) -> &Scratch<CAPACITY> {
        &self.scratch
    }
}

/// Every robot's own copy of the blob bytes (they outlive the cores that borrow them).
#[derive(Debug, Clone)]
pub struct BlobCopies(Vec<Vec<u8>>);

impl BlobCopies {
    /// `n` independent copies of `blob`.
    pub fn new(blob: &[u8], n: usize) -> Self {
        Self((0..n).map(|_| blob.to_vec()).collect())
    }

    /// The copies, by robot.
    pub fn iter(&self) -> impl Iterator<Item = &[u8]> {
        self.0.iter().map(Vec::as_slice)
    }
}

/// N cores.
#[derive(Debug)]
pub struct Swarm<'b, A: Activation> {
    cores: Vec<RobotCore<'b, A>>,
}

impl<'b, A: Activation> Swarm<'b, A> {
    /// One core per blob copy.
    ///
    /// # Errors
    /// The first core's [`BlobError`].
    pub fn new(copies: &'b BlobCopies) -> Result<Self, BlobError> {
        let cores = copies
            .0
            .iter()
            .map(|b| RobotCore::new(b))
            .collect::<Result<_, _>>()?;
        Ok(Self { cores })
    }

    /// Number of cores.
    pub fn len(&self) -> usize {
        self.cores.len()
    }

    /// True without cores.
    pub fn is_empty(&self) -> bool {
        self.cores.is_empty()
    }

    /// One decision round: core i decides from `views[i]` (`views.len()` must equal the
    /// number of cores; extra views or cores are ignored).
    ///
    /// # Errors
    /// The first core error, by robot index.
    pub fn round(&mut self, views: &[RobotView]) -> formica_core::Result<Vec<Decision>> {
        self.cores
            .par_iter_mut()
            .zip(views.par_iter())
            .map(|(core, view)| core.decide(view))
            .collect()
    }
}
