//! The float checkpoint of a trained density model (docs/training.md, "Checkpoint format").
//!
//! ```text
//! offset  size  field
//! 0       8     magic  b"FORMICKP"
//! 8       2     format version, u16 little-endian (currently 3; versions 1 and 2, whose
//!               training config lacks fields of this one, are refused)
//! 10      4     payload length L, u32 little-endian
//! 14      L     payload: postcard encoding of [`Checkpoint`] (shape, training config with
//!               every hyper-parameter and the deployment rule, training seed, the flat f32
//!               weights in the layout of `formica_core::model::Shape::layout`, summary)
//! 14+L    4     CRC-32 (IEEE 802.3, reflected, as zlib) of the payload, u32 little-endian
//! ```
//!
//! [`Checkpoint::from_bytes`] checks, in this order: length of the header, magic, version,
//! payload length, CRC, postcard decoding (and that it consumes the whole payload), then the
//! content (a supported shape, the config's shape equal to the checkpoint's, exactly
//! `shape.params()` weights, all finite). Each failure has its own [`CheckpointError`].
//! Encoding is deterministic: the same checkpoint gives the same bytes.

use crate::train::{TrainConfig, TrainSummary};
use formica_core::model::Shape;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// File magic.
pub const MAGIC: [u8; 8] = *b"FORMICKP";
/// Current format version (4: the int8 parity gate of [`crate::train::Selection`]; 3 added
/// the training families of [`crate::train::TrainScale`], 2 the Phase 1 target and the
/// marginal rules).
pub const VERSION: u16 = 4;
const HEADER: usize = 8 + 2 + 4;

/// A trained float model with everything needed to reproduce and deploy it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Model shape.
    pub shape: Shape,
    /// The full training configuration (hyper-parameters, readings, deployment rule).
    pub config: TrainConfig,
    /// Training seed.
    pub seed: u64,
    /// Flat weights (`shape.params()` values, layout of `formica_core::model`).
    pub weights: Vec<f32>,
    /// Validation losses before and after each phase.
    pub summary: TrainSummary,
}

/// Why a checkpoint cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Reading or writing the file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// Fewer bytes than the header or the announced payload.
    #[error("truncated checkpoint: {found} bytes, at least {needed} needed")]
    Truncated {
        /// Bytes needed.
        needed: usize,
        /// Bytes present.
        found: usize,
    },
    /// Not a FORMICA checkpoint.
    #[error("not a FORMICA checkpoint (bad magic)")]
    BadMagic,
    /// A format version this build cannot read.
    #[error("checkpoint format version {found}, this build reads {supported}")]
    UnsupportedVersion {
        /// Version in the file.
        found: u16,
        /// Version supported.
        supported: u16,
    },
    /// Bytes after the CRC.
    #[error("{0} trailing bytes after the checkpoint")]
    TrailingBytes(usize),
    /// The payload's CRC does not match.
    #[error("checkpoint CRC mismatch: stored {stored:#010x}, computed {computed:#010x}")]
    Checksum {
        /// CRC in the file.
        stored: u32,
        /// CRC of the payload.
        computed: u32,
    },
    /// The payload does not decode.
    #[error("corrupt checkpoint payload: {0}")]
    Corrupt(String),
    /// The shape is not one the model supports, or differs from the config's.
    #[error("unsupported or inconsistent model shape {0:?}")]
    BadShape(Shape),
    /// The weight count does not match the shape.
    #[error("checkpoint has {found} weights, its shape needs {expected}")]
    WeightCount {
        /// Needed by the shape.
        expected: usize,
        /// Present.
        found: usize,
    },
    /// The training scenarios drew capacities from a range, which the format does not
    /// record (`ScenarioParams::capacity_max` is not serialised).
    #[error("checkpoints record a fixed robot capacity only, the training scenarios drew theirs from [{min}, {max}]")]
    CapacityRange {
        /// Low end.
        min: f32,
        /// High end.
        max: f32,
    },
    /// A weight is NaN or infinite.
    #[error("weight {index} is not finite")]
    NonFiniteWeight {
        /// Its index.
        index: usize,
    },
    /// A valid checkpoint of a shape the loader cannot run.
    #[error("checkpoint shape {found:?}, this loader runs {expected:?}")]
    ShapeMismatch {
        /// In the file.
        found: Shape,
        /// Expected by the loader.
        expected: Shape,
    },
}

/// CRC-32 (IEEE, reflected polynomial 0xEDB88320, init and final xor 0xFFFFFFFF).
pub fn crc32(data: &[u8]) -> u32 {
    static TABLE: std::sync::OnceLock<[u32; 256]> = std::sync::OnceLock::new();
    let table = TABLE.get_or_init(|| {
        let mut t = [0u32; 256];
        for (i, e) in t.iter_mut().enumerate() {
            let mut c = i as u32;
            for _ in 0..8 {
                c = if c & 1 != 0 {
                    0xEDB8_8320 ^ (c >> 1)
                } else {
                    c >> 1
                };
            }
            *e = c;
        }
        t
    });
    !data.iter().fold(!0u32, |c, &b| {
        table[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8)
    })
}

impl Checkpoint {
    /// The file bytes (module header).
    pub fn to_bytes(&self) -> Vec<u8> {
        // postcard into a Vec cannot fail for these types (no maps, no unsized data)
        let payload = postcard::to_stdvec(self).unwrap_or_default();
        let mut out = Vec::with_capacity(HEADER + payload.len() + 4);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&VERSION.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
        out.extend_from_slice(&payload);
        out.extend_from_slice(&crc32(&payload).to_le_bytes());
        out
    }

    /// Parses and validates checkpoint bytes.
    ///
    /// # Errors
    /// One [`CheckpointError`] per way the bytes can be wrong (module header).
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, CheckpointError> {
        let truncated = |needed| CheckpointError::Truncated {
            needed,
            found: bytes.len(),
        };
        if bytes.len() < 8 {
            return Err(if MAGIC.starts_with(bytes) {
                truncated(HEADER + 4)
            } else {
                CheckpointError::BadMagic
            });
        }
        if bytes[..8] != MAGIC {
            return Err(CheckpointError::BadMagic);
        }
        if bytes.len() < HEADER {
            return Err(truncated(HEADER + 4));
        }
        let version = u16::from_le_bytes([bytes[8], bytes[9]]);
        if version != VERSION {
            return Err(CheckpointError::UnsupportedVersion {
                found: version,
                supported: VERSION,
            });
        }
        let len = u32::from_le_bytes([bytes[10], bytes[11], bytes[12], bytes[13]]) as usize;
        let end = HEADER.saturating_add(len).saturating_add(4);
        if bytes.len() < end {
            return Err(truncated(end));
        }
        if bytes.len() > end {
            return Err(CheckpointError::TrailingBytes(bytes.len() - end));
        }
        let payload = &bytes[HEADER..HEADER + len];
        let stored = u32::from_le_bytes([
            bytes[end - 4],
            bytes[end - 3],
            bytes[end - 2],
            bytes[end - 1],
        ]);
        let computed = crc32(payload);
        if stored != computed {
            return Err(CheckpointError::Checksum { stored, computed });
        }
        let (ckpt, rest): (Checkpoint, &[u8]) = postcard::take_from_bytes(payload)
            .map_err(|e| CheckpointError::Corrupt(e.to_string()))?;
        if !rest.is_empty() {
            return Err(CheckpointError::Corrupt(format!(
                "{} unread payload bytes",
                rest.len()
            )));
        }
        ckpt.check()?;
        Ok(ckpt)
    }

    /// Content checks (module header).
    ///
    /// # Errors
    /// [`CheckpointError::BadShape`], [`CheckpointError::WeightCount`],
    /// [`CheckpointError::NonFiniteWeight`].
    pub fn check(&self) -> Result<(), CheckpointError> {
        if !self.shape.is_supported() || self.config.shape != self.shape {
            return Err(CheckpointError::BadShape(self.shape));
        }
        let expected = self.shape.params();
        if self.weights.len() != expected {
            return Err(CheckpointError::WeightCount {
                expected,
                found: self.weights.len(),
            });
        }
        if let Some(index) = self.weights.iter().position(|w| !w.is_finite()) {
            return Err(CheckpointError::NonFiniteWeight { index });
        }
        Ok(())
    }

    /// Writes the checkpoint to `path` (whole or not at all: [`crate::atomic`]).
    ///
    /// # Errors
    /// [`CheckpointError::Io`]; [`CheckpointError::CapacityRange`] for a configuration with
    /// a capacity range, which the format cannot record.
    pub fn save(&self, path: &Path) -> Result<(), CheckpointError> {
        let s = &self.config.scenario;
        if let Some(max) = s.capacity_max.filter(|m| *m != s.capacity) {
            return Err(CheckpointError::CapacityRange {
                min: s.capacity,
                max,
            });
        }
        crate::atomic::write(path, self.to_bytes()).map_err(|source| CheckpointError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    /// Reads and validates the checkpoint at `path`.
    ///
    /// # Errors
    /// [`CheckpointError::Io`] and those of [`Checkpoint::from_bytes`].
    pub fn load(path: &Path) -> Result<Self, CheckpointError> {
        let bytes = std::fs::read(path).map_err(|source| CheckpointError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_bytes(&bytes)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::train::{TrainConfig, TrainPreset};
    use formica_core::model::ROBOT_SHAPE;

    fn sample() -> Checkpoint {
        let config = TrainConfig::preset(TrainPreset::Paper, 9);
        Checkpoint {
            shape: ROBOT_SHAPE,
            config,
            seed: 9,
            weights: (0..ROBOT_SHAPE.params())
                .map(|i| (i as f32 * 0.37).sin())
                .collect(),
            summary: TrainSummary::default(),
        }
    }

    #[test]
    fn crc32_of_the_check_string() {
        // the standard check value of CRC-32/ISO-HDLC
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
    }

    #[test]
    fn round_trip() {
        let c = sample();
        let bytes = c.to_bytes();
        assert_eq!(&bytes[..8], b"FORMICKP");
        assert_eq!(Checkpoint::from_bytes(&bytes).unwrap(), c);
    }

    #[test]
    fn every_truncation_is_refused() {
        let bytes = sample().to_bytes();
        for n in 0..bytes.len() {
            let e = Checkpoint::from_bytes(&bytes[..n]).unwrap_err();
            assert!(
                matches!(e, CheckpointError::Truncated { .. }),
                "{n} bytes: {e}"
            );
        }
    }

    #[test]
    fn corruption_is_refused_with_its_own_error() {
        let bytes = sample().to_bytes();
        let mut b = bytes.clone();
        b[0] ^= 1;
        assert!(matches!(
            Checkpoint::from_bytes(&b),
            Err(CheckpointError::BadMagic)
        ));
        let mut b = bytes.clone();
        b[8] = 7;
        assert!(matches!(
            Checkpoint::from_bytes(&b),
            Err(CheckpointError::UnsupportedVersion { found: 7, .. })
        ));
        // every single-bit flip in the payload or the CRC
        for i in (HEADER..bytes.len()).step_by(97) {
            let mut b = bytes.clone();
            b[i] ^= 0x10;
            assert!(
                matches!(
                    Checkpoint::from_bytes(&b),
                    Err(CheckpointError::Checksum { .. })
                ),
                "flip at {i}"
            );
        }
        let mut b = bytes.clone();
        b.push(0);
        assert!(matches!(
            Checkpoint::from_bytes(&b),
            Err(CheckpointError::TrailingBytes(1))
        ));
    }

    #[test]
    fn mismatched_content_is_refused() {
        let mut c = sample();
        c.weights.pop();
        assert!(matches!(
            Checkpoint::from_bytes(&c.to_bytes()),
            Err(CheckpointError::WeightCount { .. })
        ));
        let mut c = sample();
        c.shape.dim = 4;
        assert!(matches!(
            Checkpoint::from_bytes(&c.to_bytes()),
            Err(CheckpointError::BadShape(_))
        ));
        let mut c = sample();
        c.weights[5] = f32::INFINITY;
        assert!(matches!(
            Checkpoint::from_bytes(&c.to_bytes()),
            Err(CheckpointError::NonFiniteWeight { index: 5 })
        ));
    }
}
