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
pub mod crc;
pub mod decide;
pub mod density;
pub mod error;
pub mod fixed;
pub mod float;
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
