//! # formica-host: FORMICA on the host
//!
//! Scenario generation ([`scenario`]), every allocation method behind one [`policy::Policy`]
//! trait (the communication-free `amf`, `greedy` and learned `formica`; the centralised exact
//! `milp` and sequential `auction`), metrics and statistics, the evaluation harness, the
//! trainer, export to the robot's weight blob, figures, and the `formica-host` CLI ([`cli`]).

pub mod checkpoint;
pub mod cli;
pub mod formica;
pub mod gradcheck;
pub mod loss;
pub mod nn;
pub mod policy;
pub mod scenario;
pub mod train;
