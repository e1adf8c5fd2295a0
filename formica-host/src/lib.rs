//! # formica-host: FORMICA on the host
//!
//! The folders follow the pipeline: [`scenario`] draws the seeded scenarios; every allocation
//! method is a [`policy::Policy`] (the registry by name: [`policy::methods`]); the
//! [`baselines`] (auction, MILP, the mean-field equilibrium) and the robots' own rules of
//! `formica_core`; [`learning`] trains the density model and builds the `formica` policy from
//! its checkpoint; [`export`] turns a checkpoint into the robot's int8 blob; [`evaluation`]
//! runs every method on the same scenarios, with statistics, figures and timings; [`radio`]
//! simulates the network for the methods that talk; [`ids`] holds the rules for robots that
//! know their IDs; [`output`] writes files whole or not at all; [`cli`] is the `formica-host`
//! command.
//!
//! Every module is also reachable at the crate root under its own name
//! (`formica_host::train`, `formica_host::eval`, …), the paths the other crates use.

pub mod baselines;
pub mod cli;
pub mod evaluation;
pub mod export;
pub mod ids;
pub mod learning;
pub mod output;
pub mod policy;
pub mod radio;
pub mod scenario;

#[cfg(any(feature = "milp", feature = "cbc"))]
pub use baselines::milp;
pub use baselines::{auction, mfe};
pub use evaluation::{bench, eval, metrics, plots, stats};
pub use export::calibrate;
pub use learning::{checkpoint, formica, gradcheck, loss, nn, seeds, swarm_loss, train};
pub use output::{atomic, progress};
pub use policy::methods;
pub use radio::{cbba, claims, network, network_sweep};
