//! The C status enum: every way an entry point can end, the core's typed errors mapped onto
//! it, and one static message per status.

use formica_core::blob::BlobError;
use formica_core::Error;
use formica_fw_report::InputError;

/// How a call ended. `FORMICA_STATUS_OK`, `FORMICA_STATUS_FALLBACK` and
/// `FORMICA_STATUS_ROSTER_REFUSED` are successes (`formica_status_is_ok`); every other value
/// is a refusal that left the caller's outputs as they were (the previous decision stands). `formica_status_message` gives a static
/// message for each.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormicaStatus {
    /// Done with the learned model.
    Ok = 0,
    /// Done with the analytic fallback rule (AMF, the paper's quantile rule): the weights
    /// given to init were refused (`formica_weights_status` says why).
    Fallback = 1,
    /// A required pointer argument is NULL.
    NullPointer = 2,
    /// A pointer argument is not aligned for its type (the arena: `arena_align` of `formica_sizes`).
    Misaligned = 3,
    /// A buffer is shorter than the call needs (`formica_sizes` gives the arena and scratch).
    BufferTooSmall = 4,
    /// The arena was not initialised by `formica_init` (or was overwritten).
    NotInitialised = 5,
    /// A task capacity outside 1 … 65 535.
    CapacityOutOfRange = 6,
    /// Output buffers overlap each other, the scratch or the arena.
    BuffersOverlap = 7,
    /// Done without the robot's ID (`formica_decide_id`): the core refused its roster entry
    /// (ID ≥ N, N < 2), so the blob's anonymous rule decided (greedy without weights).
    RosterRefused = 8,
    /// The world says the swarm has no robots.
    ZeroRobots = 10,
    /// The task list is empty.
    NoTasks = 11,
    /// More tasks than the capacity given to init.
    TooManyTasks = 12,
    /// A world field (width, height, ε) is NaN, infinite or out of range.
    InvalidWorld = 13,
    /// A task field (x, y, reward) is NaN, infinite, outside the workspace or not positive.
    InvalidTask = 14,
    /// The robot's position or capacity is NaN, infinite, outside the workspace or not positive.
    InvalidRobot = 15,
    /// A model parameter is out of range.
    InvalidParameter = 16,
    /// The world and rewards give a zero or infinite bid scale.
    DegenerateScale = 17,
    /// The weights carry the ID rule (`formica-id`): decide with `formica_decide_id`.
    RosterRequired = 18,
    /// Weights: the blob ends inside its framing.
    BlobTruncated = 30,
    /// Weights: not a weight blob (bad magic; an erased or empty sector).
    BlobBadMagic = 31,
    /// Weights: a blob format version this core does not read.
    BlobUnsupportedVersion = 32,
    /// Weights: the blob's CRC-32 does not match.
    BlobCrcMismatch = 33,
    /// Weights: malformed encoding (varints, trailing bytes, payload framing).
    BlobMalformed = 34,
    /// Weights: a model shape or activation width this core does not run.
    BlobUnsupportedShape = 35,
    /// Weights: an unknown or invalid deployment rule.
    BlobInvalidRule = 36,
    /// Weights: scales, lengths or requantisations out of range.
    BlobInvalidContent = 37,
    /// Frame: the first four bytes are not `FMFR`.
    FrameBadMagic = 50,
    /// Frame: a reserved byte is not zero.
    FrameReservedNotZero = 51,
    /// Frame: a kind this build does not know.
    FrameUnknownKind = 52,
    /// Frame: the payload length exceeds what the receiver can hold.
    FrameTooLong = 53,
    /// Frame: fewer bytes than the header and its length call for.
    FrameTruncated = 54,
    /// Frame: the CRC-32 does not match.
    FrameCrcMismatch = 55,
    /// Tasks message: its framing (magic, version, length, CRC) was refused.
    InputInvalid = 56,
    /// Tasks message: a field this build cannot take in place (a big-endian target).
    InputUnsupported = 57,
}

impl FormicaStatus {
    /// Every status, in declaration order (tests, the header check).
    pub const ALL: [FormicaStatus; 34] = {
        use FormicaStatus::*;
        [
            Ok,
            Fallback,
            NullPointer,
            Misaligned,
            BufferTooSmall,
            NotInitialised,
            CapacityOutOfRange,
            BuffersOverlap,
            RosterRefused,
            ZeroRobots,
            NoTasks,
            TooManyTasks,
            InvalidWorld,
            InvalidTask,
            InvalidRobot,
            InvalidParameter,
            DegenerateScale,
            RosterRequired,
            BlobTruncated,
            BlobBadMagic,
            BlobUnsupportedVersion,
            BlobCrcMismatch,
            BlobMalformed,
            BlobUnsupportedShape,
            BlobInvalidRule,
            BlobInvalidContent,
            FrameBadMagic,
            FrameReservedNotZero,
            FrameUnknownKind,
            FrameTooLong,
            FrameTruncated,
            FrameCrcMismatch,
            InputInvalid,
            InputUnsupported,
        ]
    };

    /// The status for a raw value, if it is one (C can pass any integer).
    pub fn from_raw(v: u32) -> Option<Self> {
        Self::ALL.iter().copied().find(|s| *s as u32 == v)
    }

    /// A short, static, NUL-terminated message.
    pub const fn message(self) -> &'static str {
        use FormicaStatus::*;
        match self {
            Ok => "ok: decided with the learned model\0",
            Fallback => "fallback: decided with the analytic rule (no valid weights)\0",
            NullPointer => "a required pointer is NULL\0",
            Misaligned => "a pointer is not aligned for its type\0",
            BufferTooSmall => "a buffer is too small\0",
            NotInitialised => "the arena was not initialised by formica_init\0",
            CapacityOutOfRange => "task capacity outside 1..65535\0",
            BuffersOverlap => "output buffers overlap each other, the scratch or the arena\0",
            RosterRefused => {
                "decided without the ID: the roster entry was refused (ID >= N or N < 2)\0"
            }
            ZeroRobots => "the swarm has zero robots\0",
            NoTasks => "the task list is empty\0",
            TooManyTasks => "more tasks than the capacity given to init\0",
            InvalidWorld => "a workspace field is invalid\0",
            InvalidTask => "a task field is invalid\0",
            InvalidRobot => "the robot's position or capacity is invalid\0",
            InvalidParameter => "a model parameter is out of range\0",
            DegenerateScale => "workspace, swarm size and rewards give a degenerate bid scale\0",
            RosterRequired => "the weights carry the ID rule: decide with formica_decide_id\0",
            BlobTruncated => "weights: blob truncated\0",
            BlobBadMagic => "weights: not a weight blob (bad magic)\0",
            BlobUnsupportedVersion => "weights: unsupported blob format version\0",
            BlobCrcMismatch => "weights: blob CRC-32 mismatch\0",
            BlobMalformed => "weights: malformed blob encoding\0",
            BlobUnsupportedShape => "weights: unsupported model shape or activation width\0",
            BlobInvalidRule => "weights: unknown or invalid deployment rule\0",
            BlobInvalidContent => "weights: scales, lengths or requantisation out of range\0",
            FrameBadMagic => "frame: bad magic (expected FMFR)\0",
            FrameReservedNotZero => "frame: reserved byte is not zero\0",
            FrameUnknownKind => "frame: unknown kind\0",
            FrameTooLong => "frame: payload longer than the receiver holds\0",
            FrameTruncated => "frame: truncated\0",
            FrameCrcMismatch => "frame: CRC-32 mismatch\0",
            InputInvalid => "tasks message: framing refused (magic, version, length or CRC)\0",
            InputUnsupported => "tasks message: cannot be read in place on this target\0",
        }
    }

    /// A stable lowercase name (status frames, logs).
    pub const fn name(self) -> &'static str {
        use FormicaStatus::*;
        match self {
            Ok => "ok",
            Fallback => "fallback",
            NullPointer => "null-pointer",
            Misaligned => "misaligned",
            BufferTooSmall => "buffer-too-small",
            NotInitialised => "not-initialised",
            CapacityOutOfRange => "capacity-out-of-range",
            BuffersOverlap => "buffers-overlap",
            RosterRefused => "roster-refused",
            ZeroRobots => "zero-robots",
            NoTasks => "no-tasks",
            TooManyTasks => "too-many-tasks",
            InvalidWorld => "invalid-world",
            InvalidTask => "invalid-task",
            InvalidRobot => "invalid-robot",
            InvalidParameter => "invalid-parameter",
            DegenerateScale => "degenerate-scale",
            RosterRequired => "roster-required",
            BlobTruncated => "blob-truncated",
            BlobBadMagic => "blob-bad-magic",
            BlobUnsupportedVersion => "blob-unsupported-version",
            BlobCrcMismatch => "blob-crc-mismatch",
            BlobMalformed => "blob-malformed",
            BlobUnsupportedShape => "blob-unsupported-shape",
            BlobInvalidRule => "blob-invalid-rule",
            BlobInvalidContent => "blob-invalid-content",
            FrameBadMagic => "frame-bad-magic",
            FrameReservedNotZero => "frame-reserved-not-zero",
            FrameUnknownKind => "frame-unknown-kind",
            FrameTooLong => "frame-too-long",
            FrameTruncated => "frame-truncated",
            FrameCrcMismatch => "frame-crc-mismatch",
            InputInvalid => "input-invalid",
            InputUnsupported => "input-unsupported",
        }
    }

    /// True for the three successes.
    pub const fn is_ok(self) -> bool {
        matches!(
            self,
            FormicaStatus::Ok | FormicaStatus::Fallback | FormicaStatus::RosterRefused
        )
    }
}

impl From<Error> for FormicaStatus {
    fn from(e: Error) -> Self {
        match e {
            Error::ZeroRobots => FormicaStatus::ZeroRobots,
            Error::NoTasks => FormicaStatus::NoTasks,
            Error::TooManyTasks { .. } => FormicaStatus::TooManyTasks,
            Error::InvalidWorld { .. } => FormicaStatus::InvalidWorld,
            Error::InvalidTask { .. } => FormicaStatus::InvalidTask,
            Error::InvalidRobot { .. } => FormicaStatus::InvalidRobot,
            Error::InvalidParameter => FormicaStatus::InvalidParameter,
            Error::DegenerateScale => FormicaStatus::DegenerateScale,
            Error::RosterRequired => FormicaStatus::RosterRequired,
            // the core's enum is non-exhaustive: a future variant is a parameter refusal
            _ => FormicaStatus::InvalidParameter,
        }
    }
}

impl From<BlobError> for FormicaStatus {
    fn from(e: BlobError) -> Self {
        use BlobError as B;
        match e {
            B::Truncated { .. } => FormicaStatus::BlobTruncated,
            B::BadMagic => FormicaStatus::BlobBadMagic,
            B::UnsupportedVersion { .. } => FormicaStatus::BlobUnsupportedVersion,
            B::CrcMismatch { .. } => FormicaStatus::BlobCrcMismatch,
            B::BadVarint { .. }
            | B::TrailingBytes { .. }
            | B::PayloadTruncated { .. }
            | B::PayloadTrailing { .. } => FormicaStatus::BlobMalformed,
            B::UnsupportedShape
            | B::UnsupportedActivation { .. }
            | B::ShapeMismatch { .. }
            | B::ActivationMismatch { .. } => FormicaStatus::BlobUnsupportedShape,
            B::InvalidRule | B::UnknownRule { .. } | B::RuleNotInBuild { .. } => {
                FormicaStatus::BlobInvalidRule
            }
            _ => FormicaStatus::BlobInvalidContent,
        }
    }
}

impl From<InputError> for FormicaStatus {
    fn from(_: InputError) -> Self {
        FormicaStatus::InputInvalid
    }
}
