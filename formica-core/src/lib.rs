//! # formica-core: what runs on the robot
//!
//! FORMICA (Field-Oriented Regret-Minimizing Implicit Coordination Algorithm) lets every robot
//! of a swarm pick its own tasks without exchanging a single message. Each robot
//!
//! 1. computes its bids `b_kj = R_j / (‖p_k − p_j‖ + ε)` for all tasks ([`bids`]),
//! 2. asks a [`CompetitionModel`] how strongly the rest of the swarm competes for each task,
//!    as a competing-bid estimate `ĥ_j` (the analytic mean field of [`density`] through the
//!    quantile rule of [`quantile`], or the learned model),
//! 3. solves its own knapsack `max Σ x_j (b_kj − ĥ_j)⁺  s.t. Σ b_kj x_j ≤ C_k` greedily
//!    ([`knapsack`]).
//!
//! [`decide()`] runs the three steps. Everything here is `no_std`, allocation-free and
//! panic-free; sizes are const generics; input is validated once at the border
//! ([`Scenario::new`], [`Robot::check`]) and the inner loops cannot fail.
//!
//! Formulas follow `SPEC.md` (shared with the paper reproduction) section by section; module
//! headers cite the section and state each algorithm's method, complexity and error bound.
//!
//! Layers, bottom up: [`error`] (the one error enum), [`problem`] (types and the border
//! checks), [`grid`] (the 64-bin log grid), [`bids`], [`density`] and [`quantile`] (the mean
//! field and what is read off a density), [`knapsack`], and [`mod@decide`] on top. Tests: unit
//! tests beside each module, properties against references in `tests/` (knapsack vs a plain
//! greedy and brute force, AMF vs Monte Carlo, quantile and CDF sweeps, every typed error).
//!
//! # On a robot
//! Load the int8 weight blob once ([`quant::RobotQuantModel::from_bytes`] checks it with
//! [`blob::Blob::parse`]), take the rule the blob carries ([`quant::QuantModel::deployed`]),
//! then call [`decide()`] every round. A blob that does not check leaves the robot deciding
//! with an analytic model instead (here the mean field, [`DensityCompetition::amf_paper`]).
//!
//! ```
//! use formica_core::quant::RobotQuantModel;
//! use formica_core::{decide, Choice, DensityCompetition, Robot, Scenario, Scratch, Task, World};
//!
//! // The blob `formica-host export` writes (here the repository's golden one; on a robot a
//! // flash section, or `include_bytes!("weights.fmw")`).
//! static BLOB: &[u8] =
//!     include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/golden/robot-w8a8.fmw"));
//!
//! // What every robot knows (the task list, the workspace, the swarm size) and what only
//! // this robot knows (its position and capacity): the small preset's 300 × 200, N = 16.
//! let tasks: [Task; 16] = core::array::from_fn(|j| Task {
//!     x: 10.0 + 18.0 * j as f32,
//!     y: if j % 2 == 0 { 50.0 } else { 150.0 },
//!     reward: 6.0 + 4.0 * (j % 5) as f32,
//! });
//! let world = World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 };
//! let scn = Scenario::new(&tasks, world)?;
//! let me = Robot { x: 100.0, y: 100.0, capacity: 0.5 };
//!
//! // Fixed-size working memory for up to 64 tasks: no allocation.
//! let (mut scratch, mut choice) = (Scratch::<64>::new(), Choice::<64>::new());
//! match RobotQuantModel::<i8>::from_bytes(BLOB) {
//!     Ok(model) => decide(&scn, &me, &mut model.deployed(), &mut scratch, &mut choice)?,
//!     Err(_) => {
//!         let mut amf = DensityCompetition::amf_paper();
//!         decide(&scn, &me, &mut amf, &mut scratch, &mut choice)?
//!     }
//! }
//!
//! // The tasks taken, in the order the knapsack took them, fit the robot's capacity.
//! let load: f32 = choice.iter().map(|&j| scratch.bids()[usize::from(j)]).sum();
//! assert!(!choice.is_empty() && load <= me.capacity);
//! # assert!(RobotQuantModel::<i8>::from_bytes(BLOB).is_ok());
//! # Ok::<(), formica_core::Error>(())
//! ```
#![no_std]
#![deny(missing_docs)]
#![cfg_attr(
    not(test),
    deny(
        clippy::unwrap_used,
        clippy::expect_used,
        clippy::panic,
        clippy::indexing_slicing
    )
)]

pub mod bids;
pub mod blob;
pub mod claims;
pub mod claims_auction;
pub mod crc;
pub mod decide;
pub mod density;
pub mod error;
pub mod fixed;
pub mod float;
pub mod frame;
pub mod grid;
pub mod id_deal;
pub mod id_rule;
pub mod knapsack;
pub mod marginal;
pub mod model;
pub mod problem;
pub mod quant;
pub mod quantile;
pub mod roster;

pub use decide::{
    decide, decide_into, decide_prepared, decide_prepared_into, Choice, CompetitionModel,
    DensityCompetition, DensitySource, Greedy, Scratch, ScratchSlices,
};
pub use density::Amf;
pub use error::{Error, Result};
pub use problem::{Robot, Scenario, Task, World};
pub use quantile::QuantileRule;
