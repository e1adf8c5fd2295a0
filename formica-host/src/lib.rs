//! # formica-host: FORMICA on the host
//!
//! Scenario generation ([`scenario`]), every allocation method behind one [`policy::Policy`]
//! trait (the communication-free `amf`, `greedy` and learned `formica`; the centralised exact
//! `milp` and sequential `auction`), metrics and statistics, the evaluation harness, the
//! trainer, export to the robot's weight blob, figures, and the `formica-host` CLI ([`cli`]).

pub mod cli;
pub mod policy;
pub mod scenario;
