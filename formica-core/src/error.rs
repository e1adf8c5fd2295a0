//! Typed errors of the core: one flat, `Copy` enum, so a robot can log or forward it cheaply.
//!
//! Every way the core's border checks ([`crate::Scenario::new`], [`crate::Robot::check`],
//! [`crate::decide()`]) can refuse input has its own variant; nothing in the core panics on bad
//! input, and after the border nothing fails.

use core::fmt;

/// Which field of the input was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Field {
    /// Task x coordinate.
    TaskX,
    /// Task y coordinate.
    TaskY,
    /// Task reward.
    TaskReward,
    /// Robot x coordinate.
    RobotX,
    /// Robot y coordinate.
    RobotY,
    /// Robot capacity.
    RobotCapacity,
    /// Workspace width.
    WorldWidth,
    /// Workspace height.
    WorldHeight,
    /// Bid regulariser ε.
    WorldEps,
}

/// Why a value was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Reason {
    /// NaN or ±∞.
    NotFinite,
    /// Below zero where only non-negative values make sense.
    Negative,
    /// Zero or below where only positive values make sense.
    NotPositive,
    /// A position outside the workspace `[0, W] × [0, H]`.
    OutsideWorkspace,
}

/// Everything the core can refuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Error {
    /// The world says the swarm has no robots.
    ZeroRobots,
    /// The task list is empty.
    NoTasks,
    /// More tasks than this core was built for (its const capacity), or more than `u16` indexes.
    TooManyTasks {
        /// Tasks offered.
        tasks: usize,
        /// Tasks this core can hold.
        capacity: usize,
    },
    /// A world field is unusable.
    InvalidWorld {
        /// The field.
        field: Field,
        /// Why.
        reason: Reason,
    },
    /// A task field is unusable.
    InvalidTask {
        /// Index of the task in the list.
        index: usize,
        /// The field.
        field: Field,
        /// Why.
        reason: Reason,
    },
    /// A robot field is unusable.
    InvalidRobot {
        /// The field.
        field: Field,
        /// Why.
        reason: Reason,
    },
    /// A model parameter (quantile level, temperature, …) is out of its range.
    InvalidParameter,
    /// The fields are valid one by one, but the derived constants are not usable in f32: the
    /// area |Ω| = W·H, the characteristic length ℓ = sqrt(|Ω| / N), or the normalisation
    /// factor ℓ / R̄ or its inverse overflows to ∞ or underflows to 0 (extreme magnitudes).
    DegenerateScale,
    /// The model's rule needs the robot's ID and N (a weight blob of `formica-id`, decided
    /// without a roster: [`crate::quant::QuantModel::deployed_id`]).
    RosterRequired,
}

/// The core's result type.
pub type Result<T> = core::result::Result<T, Error>;

impl fmt::Display for Field {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Field::TaskX => "task x",
            Field::TaskY => "task y",
            Field::TaskReward => "task reward",
            Field::RobotX => "robot x",
            Field::RobotY => "robot y",
            Field::RobotCapacity => "robot capacity",
            Field::WorldWidth => "workspace width",
            Field::WorldHeight => "workspace height",
            Field::WorldEps => "bid regulariser eps",
        })
    }
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Reason::NotFinite => "is NaN or infinite",
            Reason::Negative => "is negative",
            Reason::NotPositive => "is not positive",
            Reason::OutsideWorkspace => "lies outside the workspace",
        })
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Error::ZeroRobots => f.write_str("the swarm has zero robots"),
            Error::NoTasks => f.write_str("the task list is empty"),
            Error::TooManyTasks { tasks, capacity } => {
                write!(f, "{tasks} tasks, but this core holds at most {capacity}")
            }
            Error::InvalidWorld { field, reason } => write!(f, "{field} {reason}"),
            Error::InvalidTask {
                index,
                field,
                reason,
            } => write!(f, "task {index}: {field} {reason}"),
            Error::InvalidRobot { field, reason } => write!(f, "{field} {reason}"),
            Error::InvalidParameter => f.write_str("a model parameter is out of range"),
            Error::DegenerateScale => f.write_str(
                "workspace area, swarm size and rewards give a zero or infinite bid scale",
            ),
            Error::RosterRequired => f.write_str(
                "the weight blob's rule (formica-id) needs the robot's ID and N (a roster)",
            ),
        }
    }
}

impl core::error::Error for Error {}
