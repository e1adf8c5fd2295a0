//! The firmware input, format version 1: one robot's view of one scenario (SPEC.md §1–2: the
//! task list, N, the workspace and ε, its own position and capacity), as a robot receives it.
//!
//! All fields little-endian, no padding; `T` tasks make `48 + 12·T` bytes:
//!
//! | offset   | size | type  | field                                                   |
//! |----------|------|-------|---------------------------------------------------------|
//! | 0        | 4    | bytes | magic `FMFI`                                            |
//! | 4        | 2    | u16   | format version, 1                                       |
//! | 6        | 2    | u16   | reserved, 0                                             |
//! | 8        | 4    | u32   | robot index k in its scenario (the `ids` build's ID)    |
//! | 12       | 4    | u32   | swarm size N                                            |
//! | 16       | 4    | f32   | workspace width W                                       |
//! | 20       | 4    | f32   | workspace height H                                      |
//! | 24       | 4    | f32   | bid regulariser ε                                       |
//! | 28       | 4    | f32   | robot x                                                 |
//! | 32       | 4    | f32   | robot y                                                 |
//! | 36       | 4    | f32   | robot capacity C_k                                      |
//! | 40       | 4    | u32   | task count T                                            |
//! | 44 + 12j | 12   | f32×3 | task j: x, y, reward                                    |
//! | 44 + 12T | 4    | u32   | CRC-32 ([`crate::checksum::crc32`]) of bytes 0..44 + 12T |
//!
//! [`Input::parse`] checks the framing only (length, magic, version, reserved, CRC) and
//! returns a view whose accessors cannot fail; the values (finite, positive, inside the
//! workspace, T within the core's capacity) are the core's to check, so a bad value reaches
//! the robot and is refused there with the core's typed error.

use core::fmt;

use formica_core::{Robot, Task, World};

use crate::checksum::crc32;

/// The magic at offset 0.
pub const MAGIC: [u8; 4] = *b"FMFI";
/// The format version this crate reads and writes.
pub const VERSION: u16 = 1;
/// Bytes before the first task.
pub const HEADER_LEN: usize = 44;
/// Bytes per task.
pub const TASK_LEN: usize = 12;
/// Bytes of the trailing CRC.
pub const CRC_LEN: usize = 4;

/// Everything in the input except the tasks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Header {
    /// Index of this robot in its scenario (reported; the firmware's `ids` build takes it
    /// as the robot's ID).
    pub robot_index: u32,
    /// The workspace, N and ε.
    pub world: World,
    /// This robot's position and capacity.
    pub robot: Robot,
    /// Task count T.
    pub tasks: u32,
}

/// Why an input's framing was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum InputError {
    /// Fewer bytes than a header and a CRC.
    Truncated {
        /// Bytes given.
        len: usize,
    },
    /// The first four bytes are not [`MAGIC`].
    BadMagic,
    /// A version this crate does not read.
    UnsupportedVersion {
        /// The version found.
        found: u16,
    },
    /// The reserved field is not 0.
    ReservedNotZero,
    /// The length does not match `48 + 12·T`.
    LengthMismatch {
        /// Bytes given.
        len: usize,
        /// Bytes the header's T calls for.
        expected: usize,
    },
    /// The stored CRC-32 differs from the one computed over the bytes before it.
    CrcMismatch {
        /// CRC in the input.
        stored: u32,
        /// CRC of the bytes.
        computed: u32,
    },
    /// The output buffer of [`encode`] is too short.
    BufferTooSmall {
        /// Bytes needed.
        needed: usize,
    },
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            InputError::Truncated { len } => {
                write!(f, "truncated: {len} bytes, a header and CRC need 48")
            }
            InputError::BadMagic => f.write_str("bad magic (expected FMFI)"),
            InputError::UnsupportedVersion { found } => {
                write!(f, "unsupported format version {found} (expected {VERSION})")
            }
            InputError::ReservedNotZero => f.write_str("reserved field is not zero"),
            InputError::LengthMismatch { len, expected } => {
                write!(f, "length {len} bytes, the task count calls for {expected}")
            }
            InputError::CrcMismatch { stored, computed } => write!(
                f,
                "CRC-32 mismatch (stored {stored:#010x}, computed {computed:#010x})"
            ),
            InputError::BufferTooSmall { needed } => {
                write!(f, "output buffer too small ({needed} bytes needed)")
            }
        }
    }
}

impl core::error::Error for InputError {}

/// A framing-checked input: the header and the raw task bytes.
#[derive(Debug, Clone, Copy)]
pub struct Input<'a> {
    header: Header,
    tasks: &'a [u8],
}

/// `48 + 12·t`, or `None` on overflow.
pub fn encoded_len(tasks: usize) -> Option<usize> {
    tasks
        .checked_mul(TASK_LEN)?
        .checked_add(HEADER_LEN + CRC_LEN)
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    if let Some(s) = b.get(at..at + 4) {
        w.copy_from_slice(s);
    }
    u32::from_le_bytes(w)
}

fn f32_at(b: &[u8], at: usize) -> f32 {
    f32::from_bits(u32_at(b, at))
}

impl<'a> Input<'a> {
    /// Checks the framing of `bytes` (length, magic, version, reserved field, CRC-32).
    ///
    /// # Errors
    /// The first [`InputError`] that applies, in the order truncation, magic, version,
    /// reserved, length, CRC.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, InputError> {
        let len = bytes.len();
        if len < HEADER_LEN + CRC_LEN {
            return Err(InputError::Truncated { len });
        }
        if bytes.get(..4) != Some(&MAGIC[..]) {
            return Err(InputError::BadMagic);
        }
        let head = u32_at(bytes, 4);
        let (version, reserved) = ((head & 0xFFFF) as u16, (head >> 16) as u16);
        if version != VERSION {
            return Err(InputError::UnsupportedVersion { found: version });
        }
        if reserved != 0 {
            return Err(InputError::ReservedNotZero);
        }
        let tasks = u32_at(bytes, 40);
        let expected = usize::try_from(tasks)
            .ok()
            .and_then(encoded_len)
            .unwrap_or(usize::MAX);
        if len != expected {
            return Err(InputError::LengthMismatch { len, expected });
        }
        let body = len - CRC_LEN;
        let (stored, computed) = (
            u32_at(bytes, body),
            crc32(bytes.get(..body).unwrap_or_default()),
        );
        if stored != computed {
            return Err(InputError::CrcMismatch { stored, computed });
        }
        let header = Header {
            robot_index: u32_at(bytes, 8),
            world: World {
                robots: u32_at(bytes, 12),
                width: f32_at(bytes, 16),
                height: f32_at(bytes, 20),
                eps: f32_at(bytes, 24),
            },
            robot: Robot {
                x: f32_at(bytes, 28),
                y: f32_at(bytes, 32),
                capacity: f32_at(bytes, 36),
            },
            tasks,
        };
        Ok(Self {
            header,
            tasks: bytes.get(HEADER_LEN..body).unwrap_or_default(),
        })
    }

    /// The header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Task count T.
    pub fn len(&self) -> usize {
        self.tasks.len() / TASK_LEN
    }

    /// True for T = 0 (the framing allows it; the core refuses it).
    pub fn is_empty(&self) -> bool {
        self.tasks.is_empty()
    }

    /// The tasks, decoded in order.
    pub fn tasks(&self) -> impl ExactSizeIterator<Item = Task> + 'a {
        self.tasks.chunks_exact(TASK_LEN).map(|c| Task {
            x: f32_at(c, 0),
            y: f32_at(c, 4),
            reward: f32_at(c, 8),
        })
    }
}

/// Writes `header` and `tasks` into `out` (the header's task count is taken from
/// `tasks.len()`); returns the number of bytes written, [`encoded_len`]`(tasks.len())`.
///
/// # Errors
/// [`InputError::BufferTooSmall`] if `out` is shorter than that, or
/// [`InputError::LengthMismatch`] if `tasks.len()` does not fit the u32 count.
///
/// # Examples
/// ```
/// use formica_core::{Robot, Task, World};
/// use formica_fw_report::input::{encode, encoded_len, Header, Input};
/// let tasks = [Task { x: 1.0, y: 2.0, reward: 6.0 }];
/// let header = Header {
///     robot_index: 3,
///     world: World { width: 300.0, height: 200.0, robots: 16, eps: 0.5 },
///     robot: Robot { x: 10.0, y: 20.0, capacity: 0.5 },
///     tasks: 1,
/// };
/// let mut buf = [0u8; 60];
/// assert_eq!(encode(&header, &tasks, &mut buf)?, encoded_len(1).unwrap());
/// let input = Input::parse(&buf)?;
/// assert_eq!(input.header(), &header);
/// assert_eq!(input.tasks().next(), Some(tasks[0]));
/// # Ok::<(), formica_fw_report::InputError>(())
/// ```
pub fn encode(header: &Header, tasks: &[Task], out: &mut [u8]) -> Result<usize, InputError> {
    let count = u32::try_from(tasks.len()).map_err(|_| InputError::LengthMismatch {
        len: tasks.len(),
        expected: u32::MAX as usize,
    })?;
    let needed =
        encoded_len(tasks.len()).ok_or(InputError::BufferTooSmall { needed: usize::MAX })?;
    let out = out
        .get_mut(..needed)
        .ok_or(InputError::BufferTooSmall { needed })?;
    let mut at = 0usize;
    let mut put = |word: [u8; 4]| {
        if let Some(s) = out.get_mut(at..at + 4) {
            s.copy_from_slice(&word);
        }
        at += 4;
    };
    put(MAGIC);
    put((u32::from(VERSION)).to_le_bytes());
    put(header.robot_index.to_le_bytes());
    put(header.world.robots.to_le_bytes());
    for v in [
        header.world.width,
        header.world.height,
        header.world.eps,
        header.robot.x,
        header.robot.y,
        header.robot.capacity,
    ] {
        put(v.to_bits().to_le_bytes());
    }
    put(count.to_le_bytes());
    for t in tasks {
        for v in [t.x, t.y, t.reward] {
            put(v.to_bits().to_le_bytes());
        }
    }
    let body = needed - CRC_LEN;
    let crc = crc32(out.get(..body).unwrap_or_default());
    if let Some(s) = out.get_mut(body..needed) {
        s.copy_from_slice(&crc.to_le_bytes());
    }
    Ok(needed)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> ([u8; 84], Header, [Task; 3]) {
        let tasks = [
            Task {
                x: 1.0,
                y: 2.0,
                reward: 6.0,
            },
            Task {
                x: 299.5,
                y: 0.0,
                reward: 23.75,
            },
            Task {
                x: f32::NAN,
                y: -1.0,
                reward: 0.0,
            },
        ];
        let header = Header {
            robot_index: 7,
            world: World {
                width: 300.0,
                height: 200.0,
                robots: 16,
                eps: 0.5,
            },
            robot: Robot {
                x: 150.0,
                y: 100.0,
                capacity: 0.5,
            },
            tasks: 3,
        };
        let mut buf = [0u8; 84];
        assert_eq!(encode(&header, &tasks, &mut buf), Ok(84));
        (buf, header, tasks)
    }

    #[test]
    fn layout_is_the_documented_one() {
        let (buf, _, _) = sample();
        assert_eq!(encoded_len(3), Some(84)); // 44 + 3·12 + 4
        assert_eq!(&buf[..4], b"FMFI");
        assert_eq!(&buf[4..8], &[1, 0, 0, 0]); // version 1, reserved 0
        assert_eq!(&buf[8..12], &[7, 0, 0, 0]); // robot index
        assert_eq!(&buf[12..16], &[16, 0, 0, 0]); // N
        assert_eq!(&buf[16..20], &300.0f32.to_le_bytes());
        assert_eq!(&buf[36..40], &0.5f32.to_le_bytes()); // capacity
        assert_eq!(&buf[40..44], &[3, 0, 0, 0]); // T
        assert_eq!(&buf[44 + 12 + 4..44 + 12 + 8], &0.0f32.to_le_bytes()); // task 1 y
        assert_eq!(&buf[80..84], &crc32(&buf[..80]).to_le_bytes());
    }

    #[test]
    fn round_trip_keeps_every_bit_even_of_bad_values() {
        let (buf, header, tasks) = sample();
        let input = Input::parse(&buf).unwrap();
        assert_eq!(*input.header(), header);
        assert_eq!(input.len(), 3);
        for (got, want) in input.tasks().zip(tasks.iter()) {
            assert_eq!(got.x.to_bits(), want.x.to_bits());
            assert_eq!(got.y.to_bits(), want.y.to_bits());
            assert_eq!(got.reward.to_bits(), want.reward.to_bits());
        }
    }

    #[test]
    fn every_truncation_is_refused() {
        let (buf, _, _) = sample();
        for len in 0..buf.len() {
            let err = Input::parse(&buf[..len]).unwrap_err();
            let expected = if len < 48 {
                InputError::Truncated { len }
            } else {
                InputError::LengthMismatch { len, expected: 84 }
            };
            assert_eq!(err, expected, "truncated to {len} bytes");
        }
    }

    #[test]
    fn every_single_bit_flip_is_refused() {
        let (buf, _, _) = sample();
        for bit in 0..buf.len() * 8 {
            let mut b = buf;
            b[bit / 8] ^= 1 << (bit % 8);
            assert!(Input::parse(&b).is_err(), "flip of bit {bit} accepted");
        }
    }

    #[test]
    fn framing_errors_name_the_field() {
        let (buf, _, _) = sample();
        let mut b = buf;
        b[0] = b'X';
        assert_eq!(Input::parse(&b).unwrap_err(), InputError::BadMagic);
        let mut b = buf;
        b[4] = 2;
        assert_eq!(
            Input::parse(&b).unwrap_err(),
            InputError::UnsupportedVersion { found: 2 }
        );
        let mut b = buf;
        b[6] = 1;
        assert_eq!(Input::parse(&b).unwrap_err(), InputError::ReservedNotZero);
        let mut b = buf;
        b[40] = 0xFF; // T = 255 tasks
        assert_eq!(
            Input::parse(&b).unwrap_err(),
            InputError::LengthMismatch {
                len: 84,
                expected: 48 + 255 * 12
            }
        );
        let mut b = buf;
        b[50] ^= 0x10;
        assert!(matches!(
            Input::parse(&b).unwrap_err(),
            InputError::CrcMismatch { .. }
        ));
        let mut small = [0u8; 83];
        let (_, header, tasks) = sample();
        assert_eq!(
            encode(&header, &tasks, &mut small),
            Err(InputError::BufferTooSmall { needed: 84 })
        );
    }
}
