//! Evaluation: per-scenario [`metrics`], [`stats`] over scenarios, the harness that runs every
//! method on the same seeded scenarios ([`eval`]), its figures ([`plots`]) and the timing
//! benchmark ([`mod@bench`]).

pub mod bench;
pub mod eval;
pub mod metrics;
pub mod plots;
pub mod stats;
