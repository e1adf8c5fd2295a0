//! # formica-host: FORMICA on the host
//!
//! Scenario generation ([`scenario`]), every allocation method behind one [`policy::Policy`]
//! trait (the communication-free `amf`, `greedy` and learned `formica`; the centralised exact
//! `milp` and sequential `auction`), metrics and statistics, the evaluation harness, the
//! trainer, export to the robot's weight blob, figures, and the `formica-host` CLI ([`cli`]).

pub mod atomic;
pub mod auction;
pub mod bench;
pub mod calibrate;
pub mod cbba;
pub mod checkpoint;
pub mod claims;
pub mod cli;
pub mod eval;
pub mod export;
pub mod formica;
pub mod gradcheck;
pub mod ids;
pub mod loss;
pub mod methods;
pub mod metrics;
pub mod mfe;
#[cfg(any(feature = "milp", feature = "cbc"))]
pub mod milp;
pub mod network;
pub mod network_sweep;
pub mod nn;
pub mod plots;
pub mod policy;
pub mod progress;
pub mod scenario;
pub mod seeds;
pub mod stats;
pub mod swarm_loss;
pub mod train;
