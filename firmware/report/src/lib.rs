//! # formica-fw-report: what goes into a firmware image and what comes out
//!
//! Shared by the image (`firmware/src`), its build script, the host tools (`firmware/tools`)
//! and, later, `firmware-sim`, so that every side reads the same input and writes the same
//! report byte for byte (docs/firmware.md, "Input format" and "Report format"):
//!
//! - [`input`]: the binary input a build embeds, one robot's view of a scenario (task list,
//!   N, workspace, its own position and capacity), framed with a magic, a version and a
//!   CRC-32. Framing is checked here; the values are checked by the core ([`formica_core::Scenario::new`],
//!   [`formica_core::Robot::check`]).
//! - [`report`]: the text report (chosen task indices, FNV-1a-64 checksums of the bids and
//!   of the ĥ values, or the typed error), [`report::bid_checksum`] and
//!   [`report::h_checksum`], which recomputes ĥ through the model.
//! - [`checksum`]: CRC-32 (input framing) and FNV-1a 64 (report), bitwise, no tables.
//!
//! `no_std`, no allocation, no panics.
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

pub mod checksum;
pub mod input;
pub mod report;

pub use input::{Header, Input, InputError};
pub use report::{bid_checksum, h_checksum, Outcome, Report};

/// Quantile rule of the test model `amf-noshift`: the paper's level q_h = 0.70 without the
/// tempering (Δb' = 0). With the paper's Δb' = 1.6 the mean field gives ĥ = 0 for every task
/// of both presets (FINDINGS.md: AMF = greedy), so this model is the one whose ĥ values, and
/// with them the AMF density and the quantile, reach the report's checksum non-trivially.
pub const NOSHIFT_RULE: formica_core::QuantileRule = formica_core::QuantileRule {
    level: 0.70,
    shift: 0.0,
};

/// Task capacity `T` of the `small` memory profile (256 KiB flash, 64 KiB RAM).
pub const SMALL_CAPACITY: usize = 64;
/// Task capacity `T` of the default `big` memory profile (1 MiB flash, 192 KiB RAM).
pub const BIG_CAPACITY: usize = 4096;
