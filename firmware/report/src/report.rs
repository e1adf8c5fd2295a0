//! The report an image prints over semihosting, format version 1 (docs/firmware.md, "Report
//! format"): plain ASCII text, one fact per line, each line ended by `\n`.
//!
//! ```text
//! formica-fw report 1
//! model amf-paper
//! robot 3
//! tasks 64
//! chosen 3: 12 40 7
//! b fnv1a64 fedcba9876543210
//! h fnv1a64 0123456789abcdef
//! ok
//! ```
//!
//! - `model <name>`: which [`formica_core::CompetitionModel`] decided.
//! - `robot <k>` and `tasks <T>`: from the input header; absent when the input framing was
//!   refused.
//! - `chosen <count>: <j> <j> …`: the chosen task indices (0-based, decimal) in the order the
//!   knapsack took them; `chosen 0:` when none.
//! - `b fnv1a64 <16 lowercase hex digits>`: FNV-1a 64 ([`crate::checksum::Fnv1a64`]) over the
//!   little-endian bytes of the f32 bit patterns of this robot's bids b_kj for j = 0 … T−1
//!   ([`bid_checksum`]); it differs from robot to robot.
//! - `h fnv1a64 <16 lowercase hex digits>`: the same over the competing-bid estimates ĥ_j
//!   ([`h_checksum`]); for the analytic mean field it is the same for every robot.
//! - `ok`, or instead of `chosen`/`b`/`h`/`ok` a single `error core: <text>` (the core's
//!   typed [`formica_core::Error`], by its `Display`), `error blob: <text>` (the core's
//!   [`BlobError`], when the model's weight blob is refused) or `error input: <text>`
//!   ([`InputError`]).
//!
//! An image may print measurement lines after the report; they start with `# ` and are not
//! part of it (compare after dropping them).

use core::fmt;

use formica_core::blob::BlobError;
use formica_core::{CompetitionModel, Robot, Scenario, Scratch};

use crate::checksum::Fnv1a64;
use crate::input::InputError;

/// Version in the report's first line.
pub const REPORT_VERSION: u32 = 1;

/// How one robot's decision ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Outcome<'a> {
    /// The robot decided.
    Decided {
        /// Chosen task indices, in the order taken.
        chosen: &'a [u16],
        /// [`bid_checksum`] of the bids.
        b_fnv1a64: u64,
        /// [`h_checksum`] of the ĥ values.
        h_fnv1a64: u64,
    },
    /// The core refused the input.
    Core(formica_core::Error),
    /// The core refused the model's weight blob.
    Blob(BlobError),
    /// The input framing was refused.
    Input(InputError),
}

/// One robot's report.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report<'a> {
    /// Name of the competition model.
    pub model: &'a str,
    /// Robot index from the input header (`None` if the framing was refused).
    pub robot: Option<u32>,
    /// Task count from the input header (`None` if the framing was refused).
    pub tasks: Option<u32>,
    /// The outcome.
    pub outcome: Outcome<'a>,
}

impl Report<'_> {
    /// Writes the report in the format above.
    ///
    /// # Errors
    /// Only those of `w`.
    ///
    /// # Examples
    /// ```
    /// use formica_fw_report::{Outcome, Report};
    /// let r = Report {
    ///     model: "amf-paper",
    ///     robot: Some(3),
    ///     tasks: Some(64),
    ///     outcome: Outcome::Decided {
    ///         chosen: &[12, 40, 7],
    ///         b_fnv1a64: 0xfedc_ba98_7654_3210,
    ///         h_fnv1a64: 0x0123_4567_89ab_cdef,
    ///     },
    /// };
    /// let mut s = String::new();
    /// r.write_to(&mut s).unwrap();
    /// assert_eq!(s, "formica-fw report 1\nmodel amf-paper\nrobot 3\ntasks 64\n\
    ///                chosen 3: 12 40 7\nb fnv1a64 fedcba9876543210\nh fnv1a64 0123456789abcdef\nok\n");
    /// ```
    pub fn write_to<W: fmt::Write>(&self, w: &mut W) -> fmt::Result {
        writeln!(w, "formica-fw report {REPORT_VERSION}")?;
        writeln!(w, "model {}", self.model)?;
        if let Some(k) = self.robot {
            writeln!(w, "robot {k}")?;
        }
        if let Some(t) = self.tasks {
            writeln!(w, "tasks {t}")?;
        }
        match self.outcome {
            Outcome::Decided {
                chosen,
                b_fnv1a64,
                h_fnv1a64,
            } => {
                write!(w, "chosen {}:", chosen.len())?;
                for j in chosen {
                    write!(w, " {j}")?;
                }
                writeln!(w)?;
                writeln!(w, "b fnv1a64 {b_fnv1a64:016x}")?;
                writeln!(w, "h fnv1a64 {h_fnv1a64:016x}")?;
                writeln!(w, "ok")
            }
            Outcome::Core(e) => writeln!(w, "error core: {e}"),
            Outcome::Blob(e) => writeln!(w, "error blob: {e}"),
            Outcome::Input(e) => writeln!(w, "error input: {e}"),
        }
    }

    /// True when the robot decided (the image then exits with status 0).
    pub fn is_ok(&self) -> bool {
        matches!(self.outcome, Outcome::Decided { .. })
    }
}

/// FNV-1a 64 of the bids b_kj of the last decision (the knapsack weights `scratch` holds),
/// fed as the 4 little-endian bytes of each `b_kj.to_bits()`, j = 0 … T−1.
pub fn bid_checksum<const T: usize>(scn: &Scenario<'_>, scratch: &Scratch<T>) -> u64 {
    let mut f = Fnv1a64::new();
    for &b in scratch.bids().iter().take(scn.len()) {
        f.write(&b.to_bits().to_le_bytes());
    }
    f.finish()
}

/// FNV-1a 64 of the ĥ values of the last decision: for j = 0 … T−1,
/// `ĥ_j = model.competing_bid(scn, j, robot, b_j)` with the bids `b_j` the decision left in
/// `scratch`, fed as the 4 little-endian bytes of `ĥ_j.to_bits()`.
///
/// The model is the one that decided (already prepared on `scn`); `competing_bid` is a pure
/// function of its arguments, so these are the values the knapsack used.
pub fn h_checksum<M: CompetitionModel, const T: usize>(
    scn: &Scenario<'_>,
    robot: &Robot,
    model: &M,
    scratch: &Scratch<T>,
) -> u64 {
    let mut f = Fnv1a64::new();
    for (j, &b) in scratch.bids().iter().take(scn.len()).enumerate() {
        let h = model.competing_bid(scn, j, robot, b);
        f.write(&h.to_bits().to_le_bytes());
    }
    f.finish()
}

#[cfg(test)]
mod tests {
    extern crate std;
    use std::string::String;

    use formica_core::error::{Field, Reason};
    use formica_core::{decide, Choice, Greedy, Task, World};

    use super::*;

    fn text(r: &Report<'_>) -> String {
        let mut s = String::new();
        r.write_to(&mut s).unwrap();
        s
    }

    #[test]
    fn error_reports() {
        let core = Report {
            model: "amf-paper",
            robot: Some(2),
            tasks: Some(64),
            outcome: Outcome::Core(formica_core::Error::InvalidTask {
                index: 7,
                field: Field::TaskReward,
                reason: Reason::NotPositive,
            }),
        };
        assert!(!core.is_ok());
        assert_eq!(
            text(&core),
            "formica-fw report 1\nmodel amf-paper\nrobot 2\ntasks 64\n\
             error core: task 7: task reward is not positive\n"
        );
        let input = Report {
            model: "greedy",
            robot: None,
            tasks: None,
            outcome: Outcome::Input(InputError::CrcMismatch {
                stored: 0xdead_beef,
                computed: 0x0123_4567,
            }),
        };
        assert_eq!(
            text(&input),
            "formica-fw report 1\nmodel greedy\n\
             error input: CRC-32 mismatch (stored 0xdeadbeef, computed 0x01234567)\n"
        );
        let blob = Report {
            model: "int8",
            robot: Some(2),
            tasks: Some(64),
            outcome: Outcome::Blob(BlobError::BadMagic),
        };
        assert!(!blob.is_ok());
        let text_blob = text(&blob);
        assert!(text_blob
            .starts_with("formica-fw report 1\nmodel int8\nrobot 2\ntasks 64\nerror blob: "));
        assert_eq!(text_blob.lines().count(), 5);
        let none = Report {
            model: "greedy",
            robot: Some(0),
            tasks: Some(1),
            outcome: Outcome::Decided {
                chosen: &[],
                b_fnv1a64: 2,
                h_fnv1a64: 1,
            },
        };
        assert!(none.is_ok());
        assert!(text(&none).ends_with(
            "tasks 1\nchosen 0:\nb fnv1a64 0000000000000002\nh fnv1a64 0000000000000001\nok\n"
        ));
    }

    #[test]
    fn greedy_checksum_is_fnv_of_zero_bits() {
        // Greedy's ĥ is +0.0 for every task: the checksum is FNV-1a 64 of 4·T zero bytes.
        let tasks = [
            Task {
                x: 10.0,
                y: 0.0,
                reward: 6.0,
            },
            Task {
                x: 30.0,
                y: 0.0,
                reward: 6.0,
            },
        ];
        let world = World {
            width: 300.0,
            height: 200.0,
            robots: 16,
            eps: 0.5,
        };
        let scn = Scenario::new(&tasks, world).unwrap();
        let me = Robot {
            x: 0.0,
            y: 0.0,
            capacity: 0.5,
        };
        let (mut scratch, mut out) = (Scratch::<4>::new(), Choice::<4>::new());
        decide(&scn, &me, &mut Greedy, &mut scratch, &mut out).unwrap();
        let mut f = Fnv1a64::new();
        f.write(&[0u8; 8]);
        assert_eq!(h_checksum(&scn, &me, &Greedy, &scratch), f.finish());
        // The bids are 6/10.5 and 6/30.5 (see the core's `decide` example).
        let mut f = Fnv1a64::new();
        f.write(&(6.0f32 / 10.5).to_bits().to_le_bytes());
        f.write(&(6.0f32 / 30.5).to_bits().to_le_bytes());
        assert_eq!(bid_checksum(&scn, &scratch), f.finish());
    }
}
