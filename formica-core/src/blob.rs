//! The quantised weight blob (`weights.fmw`): its wire structs, the one check that turns bytes
//! into a validated [`Blob`] view, and the [`BlobError`] for every way that check can refuse
//! them. docs/weights-format.md is the normative description of the format.
//!
//! # Wire format (postcard)
//! The file is the postcard encoding of a [`Frame`]: the magic `FMWQ` (4 raw bytes), the format
//! version (varint u16, [`VERSION`]), the payload (varint length + bytes) and the CRC-32
//! ([`crate::crc`]) of the payload bytes (4 bytes, little-endian). The payload is the postcard
//! encoding of a [`Payload`]: the model shape, the activation width, the deployment rule (for
//! `formica-id`: the ID tag, its correction and the anonymous rule), the input and activation scales, then per linear map its int8 weights and its per-channel i32
//! biases, requantisation multipliers, shifts and residual multipliers, then per ISAB block its
//! inducing queries and the scalar requantisations of its attentions, then the provenance.
//! Per-channel arrays are byte strings of little-endian words, so the view borrows them from
//! the blob without copying (no allocation, no alignment requirement). The same structs carry
//! serde derives (feature `serde`) with which the host writes the file; the core reads it with
//! its own strict postcard reader (canonical varints only, nothing left over) so that it needs
//! neither serde nor an allocator.
//!
//! # The check ([`Blob::parse`]), in this order
//! 1. framing: magic, version, payload length, CRC presence, nothing after the CRC;
//! 2. CRC-32 of the payload (so every single-bit error is refused here at the latest);
//! 3. payload decoding (canonical, complete);
//! 4. content: a shape the model supports and within the core's limits ([`MAX_DIM`] …), an
//!    activation width of 8 or 16 bits, a known and valid deployment rule (and for a blob of
//!    the ID rule, [`ID_TAG`], a valid [`IdCorrection`]), finite positive scales, every
//!    section of the exact length its shape calls for, every linear row's requantisation in
//!    range (multipliers below 2^31, shift n in 1..=32, [`crate::fixed::RowRequant`]) with its
//!    pre-activation bounded, `Σ_i |w_oi| · A_max + |b_o| < 2^(n−1)` (and `A_max < 2^(n−1)`
//!    for a residual row), so the row's requantisation is one shift and one multiply and
//!    nothing can overflow whatever the inputs are; every block requantisation a multiplier
//!    below 2^24 with a shift in 1..=62 ([`crate::fixed::Requant`]).
//!
//! After that, accessors cannot fail. [`crate::quant::QuantWeights::new`] adds the check
//! against the const-generic shape and activation type of the model that will run it.
//! Cost: one pass over the blob (CRC) and one over the weights (row bounds), no allocation.

use core::fmt;

use crate::crc::crc32;
use crate::fixed::{Requant, Requant2, RowRequant, RowRequant2};
use crate::id_rule::{Anchor, IdCorrection};
use crate::model::{Shape, INPUTS, LAYERS};
use crate::quant::layout::{linear_spec, tensor_name, ACT_TENSORS, LINEARS};
use crate::quant::rule::BlobRule;
#[cfg(any(feature = "id-blob", test))]
use crate::quant::rule::ID_TAG;

/// The file magic.
pub const MAGIC: [u8; 4] = *b"FMWQ";
/// The format version this core reads.
///
/// Version 2 (format 2) gives every linear row a multiplier below 2^31 with a shift in
/// 1..=32 ([`crate::fixed::RowRequant`]) and bounds the row's pre-activations below
/// 2^(n−1); version 1 blobs (24-bit row multipliers, shifts up to 62) are refused with
/// [`BlobError::UnsupportedVersion`]: export them again.
pub const VERSION: u16 = 2;

/// Largest model width D a blob may declare.
pub const MAX_DIM: u32 = 64;
/// Largest inducing-point count M.
pub const MAX_INDUCING: u32 = 64;
/// Largest feed-forward width F.
pub const MAX_FF: u32 = 256;
/// Largest head width G.
pub const MAX_HEAD_HIDDEN: u32 = 256;

/// [`Payload::id`] of an anonymous blob: both anchors at N = 0, which no valid correction has
/// ([`IdCorrection::is_valid`] needs N ≥ 2).
pub const NO_ID: IdCorrection = {
    let none = Anchor {
        robots: 0,
        own: 0.0,
        floor: 0.0,
        anon: 0.0,
        bid: 0.0,
        free: 0.0,
    };
    IdCorrection {
        small: none,
        large: none,
    }
};

/// The outer structure of the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Frame<'a> {
    /// [`MAGIC`].
    pub magic: [u8; 4],
    /// [`VERSION`].
    pub version: u16,
    /// The postcard encoding of a [`Payload`].
    pub payload: &'a [u8],
    /// CRC-32 of `payload`, little-endian.
    pub crc: [u8; 4],
}

/// One quantised linear map `y = W x + b` with its requantisation (see
/// [`crate::quant::layout`] for what each id is): one byte string holding, in this order, the
/// `O × I` int8 weights (row-major, one row per output channel), `O` i32 biases (units of input
/// scale × channel weight scale), `O` u32 multipliers (< 2^24), `O` shifts (1..=62) and, for
/// residual layers only, `O` u32 multipliers of the residual term; words little-endian.
/// One slice per linear keeps the validated view small (it lives in a robot's RAM).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct QLinear<'a> {
    /// The sections, concatenated.
    pub data: &'a [u8],
}

/// The sections of a [`QLinear`], split by its shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinearParts<'a> {
    /// `O × I` int8 weights.
    pub weight: &'a [u8],
    /// `O` i32 biases.
    pub bias: &'a [u8],
    /// `O` u32 multipliers.
    pub mult: &'a [u8],
    /// `O` shifts.
    pub shift: &'a [u8],
    /// `O` u32 residual multipliers (empty unless `residual`).
    pub residual: &'a [u8],
}

/// Bytes of a linear's data: `O·I + 4·O + 4·O + O (+ 4·O with a residual)`.
pub const fn linear_bytes(inputs: usize, outputs: usize, residual: bool) -> usize {
    outputs * inputs + 9 * outputs + if residual { 4 * outputs } else { 0 }
}

impl<'a> QLinear<'a> {
    /// Splits the data into its sections (short data gives short or empty sections; the blob
    /// check guarantees the exact length).
    #[inline(always)]
    pub fn parts(&self, inputs: usize, outputs: usize, residual: bool) -> LinearParts<'a> {
        let split = |d: &'a [u8], n: usize| -> (&'a [u8], &'a [u8]) {
            (d.get(..n).unwrap_or(d), d.get(n..).unwrap_or_default())
        };
        let (weight, d) = split(self.data, outputs * inputs);
        let (bias, d) = split(d, 4 * outputs);
        let (mult, d) = split(d, 4 * outputs);
        let (shift, d) = split(d, outputs);
        let residual = if residual {
            split(d, 4 * outputs).0
        } else {
            &[]
        };
        LinearParts {
            weight,
            bias,
            mult,
            shift,
            residual,
        }
    }
}

/// The per-block constants and scalar requantisations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct QBlock<'a> {
    /// `M × D` inducing queries `W_q I + b_q` as activations (little-endian, 1 or 2 bytes
    /// each), scale `isab{l}.a.q`.
    pub inducing_q: &'a [u8],
    /// `MAB_a` output: `q_I` (term a) + attention average with 8 extra fractional bits
    /// (term b) → `a.h` (the scores come from the `a.score` linear).
    pub attn_a: Requant2,
    /// `MAB_b` scores: `q · K` (per head) → Q.12 log2 units.
    pub score_b: Requant,
    /// `MAB_b` output: `q` (term a) + attention sum `Σ_m p_m V_m` with Q0.15 probabilities
    /// (term b) → `b.h`.
    pub attn_b: Requant2,
}

/// Where the blob came from (recorded, never used by the core).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct Provenance {
    /// CRC-32 of the float checkpoint file the blob was exported from.
    pub checkpoint_crc: u32,
    /// Seed of the calibration scenarios (`Domain::Calib`).
    pub calib_seed: u64,
    /// Calibration scenarios per preset.
    pub calib_scenarios: u32,
}

/// Everything the CRC protects.
///
/// On the wire `rule` and `id` are one field: without an ID correction the rule's own tag and
/// fields (tags 0–3, unchanged since before the ID rule existed); with one, the tag
/// [`ID_TAG`] (4), the correction (two anchors: varint N, then `own`, `floor`, `anon`, `bid`,
/// `free` as f32) and then the anonymous rule's tag and fields.
///
/// Without the feature `id-blob` (the robot image of firmware/ leaves it out) the payload has
/// no `id` and a blob with an ID section is refused as [`BlobError::UnknownRule`] (tag 4).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    all(feature = "serde", not(feature = "id-blob")),
    derive(serde::Serialize, serde::Deserialize)
)]
pub struct Payload<'a> {
    /// The model shape.
    pub shape: Shape,
    /// Activation width: 8 (i8) or 16 (i16) bits.
    pub act_bits: u8,
    /// The deployment rule ([`crate::quant::rule`]): for a blob with an ID correction, the
    /// anonymous rule it corrects.
    pub rule: BlobRule,
    /// `formica-id`'s correction ([`crate::id_rule::IdCorrection`]): the rule then needs the
    /// robot's ID and N ([`crate::roster::Roster`]); [`NO_ID`] for an anonymous blob (a plain
    /// value, not an `Option`: the payload lives inside every model, and an enum tag in it made
    /// the optimiser copy models field by field). Read it with [`Blob::id_correction`].
    #[cfg(feature = "id-blob")]
    pub id: IdCorrection,
    /// `1 / s_i` of each input feature: `φ_q = round(φ · inv)` (the one float step before
    /// the integer path, docs/quantization.md).
    pub input_inv_scale: [f32; INPUTS],
    /// Real value of one LSB of each activation tensor ([`crate::quant::layout`]; used
    /// only to dequantise for reports).
    pub act_scale: [f32; ACT_TENSORS],
    /// The linear maps, by id.
    #[cfg_attr(all(feature = "serde", not(feature = "id-blob")), serde(borrow))]
    pub linears: [QLinear<'a>; LINEARS],
    /// The ISAB blocks.
    #[cfg_attr(all(feature = "serde", not(feature = "id-blob")), serde(borrow))]
    pub blocks: [QBlock<'a>; LAYERS],
    /// Provenance.
    pub provenance: Provenance,
}

/// The serde form of a [`Payload`] (module `wire`): the same fields with `rule` and `id`
/// merged into one enum, so that an anonymous blob's bytes are exactly those of the format
/// before the ID rule.
#[cfg(all(feature = "serde", feature = "id-blob"))]
mod wire {
    use super::{BlobRule, IdCorrection, Payload, Provenance, QBlock, QLinear, Shape};
    use crate::model::{INPUTS, LAYERS};
    use crate::quant::layout::{ACT_TENSORS, LINEARS};
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    /// [`BlobRule`]'s variants with the same tags and fields, and tag 4 for the ID rule.
    #[derive(Serialize, Deserialize)]
    enum RuleWire {
        Quantile {
            level: f32,
            shift: f32,
        },
        Marginal {
            sigma: f32,
            seed: u64,
        },
        RandomisedMarginal {
            beta: f32,
            seed: u64,
        },
        ScaledRandomisedMarginal {
            beta: f32,
            robots: u32,
            exponent: f32,
            seed: u64,
        },
        Id {
            correction: IdCorrection,
            base: BlobRule,
        },
    }

    impl RuleWire {
        fn of(rule: BlobRule, id: Option<IdCorrection>) -> Self {
            if let Some(correction) = id {
                return RuleWire::Id {
                    correction,
                    base: rule,
                };
            }
            match rule {
                BlobRule::Quantile { level, shift } => RuleWire::Quantile { level, shift },
                BlobRule::Marginal { sigma, seed } => RuleWire::Marginal { sigma, seed },
                BlobRule::RandomisedMarginal { beta, seed } => {
                    RuleWire::RandomisedMarginal { beta, seed }
                }
                BlobRule::ScaledRandomisedMarginal {
                    beta,
                    robots,
                    exponent,
                    seed,
                } => RuleWire::ScaledRandomisedMarginal {
                    beta,
                    robots,
                    exponent,
                    seed,
                },
            }
        }

        fn split(self) -> (BlobRule, Option<IdCorrection>) {
            match self {
                RuleWire::Quantile { level, shift } => (BlobRule::Quantile { level, shift }, None),
                RuleWire::Marginal { sigma, seed } => (BlobRule::Marginal { sigma, seed }, None),
                RuleWire::RandomisedMarginal { beta, seed } => {
                    (BlobRule::RandomisedMarginal { beta, seed }, None)
                }
                RuleWire::ScaledRandomisedMarginal {
                    beta,
                    robots,
                    exponent,
                    seed,
                } => (
                    BlobRule::ScaledRandomisedMarginal {
                        beta,
                        robots,
                        exponent,
                        seed,
                    },
                    None,
                ),
                RuleWire::Id { correction, base } => (base, Some(correction)),
            }
        }
    }

    #[derive(Serialize, Deserialize)]
    struct PayloadWire<'a> {
        shape: Shape,
        act_bits: u8,
        rule: RuleWire,
        input_inv_scale: [f32; INPUTS],
        act_scale: [f32; ACT_TENSORS],
        #[serde(borrow)]
        linears: [QLinear<'a>; LINEARS],
        #[serde(borrow)]
        blocks: [QBlock<'a>; LAYERS],
        provenance: Provenance,
    }

    impl Serialize for Payload<'_> {
        fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
            PayloadWire {
                shape: self.shape,
                act_bits: self.act_bits,
                rule: RuleWire::of(self.rule, Some(self.id).filter(|c| *c != super::NO_ID)),
                input_inv_scale: self.input_inv_scale,
                act_scale: self.act_scale,
                linears: self.linears,
                blocks: self.blocks,
                provenance: self.provenance,
            }
            .serialize(s)
        }
    }

    impl<'de: 'a, 'a> Deserialize<'de> for Payload<'a> {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let w = PayloadWire::deserialize(d)?;
            let (rule, id) = w.rule.split();
            Ok(Payload {
                shape: w.shape,
                act_bits: w.act_bits,
                rule,
                id: id.unwrap_or(super::NO_ID),
                input_inv_scale: w.input_inv_scale,
                act_scale: w.act_scale,
                linears: w.linears,
                blocks: w.blocks,
                provenance: w.provenance,
            })
        }
    }
}

/// Every way [`Blob::parse`] and [`crate::quant::QuantWeights::new`] can refuse a blob.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum BlobError {
    /// The file ends inside its framing (offset where more bytes were needed).
    Truncated {
        /// Byte offset.
        offset: u32,
    },
    /// The first four bytes are not [`MAGIC`].
    BadMagic,
    /// A format version this core does not read.
    UnsupportedVersion {
        /// Version found.
        found: u16,
    },
    /// A varint that is overlong, too large for its type or unterminated.
    BadVarint {
        /// Byte offset of its first byte (in the file, or in the payload for payload fields).
        offset: u32,
    },
    /// Bytes after the CRC.
    TrailingBytes {
        /// How many.
        count: u32,
    },
    /// The payload's CRC-32 differs from the stored one.
    CrcMismatch {
        /// Stored CRC.
        stored: u32,
        /// CRC of the payload bytes.
        computed: u32,
    },
    /// The payload ends inside a field.
    PayloadTruncated {
        /// Offset in the payload.
        offset: u32,
    },
    /// Bytes left in the payload after its last field.
    PayloadTrailing {
        /// How many.
        count: u32,
    },
    /// A shape the model does not support or beyond the core's limits.
    UnsupportedShape,
    /// An activation width other than 8 or 16 bits.
    UnsupportedActivation {
        /// Bits found.
        bits: u8,
    },
    /// The deployment rule's parameters are out of range.
    InvalidRule,
    /// A deployment rule this core does not know.
    UnknownRule {
        /// Its tag.
        tag: u32,
    },
    /// A deployment rule this build leaves out: the marginal rule with log-normal noise
    /// (tag 1, σ > 0) without the feature `noise-rule`.
    RuleNotInBuild {
        /// Its tag.
        tag: u32,
    },
    /// An input scale that is not finite and positive.
    InvalidInputScale {
        /// Feature index.
        input: u8,
    },
    /// An activation scale that is not finite and positive.
    InvalidActScale {
        /// Tensor index ([`crate::quant::layout::TENSOR_NAMES`]).
        tensor: u8,
    },
    /// A linear map's data has the wrong length.
    LinearLength {
        /// Linear id ([`crate::quant::layout::LINEAR_NAMES`]).
        linear: u8,
        /// Bytes found.
        found: u32,
        /// Bytes the shape calls for.
        expected: u32,
    },
    /// A row multiplier ≥ 2^31 or a row shift outside 1..=32.
    InvalidRequant {
        /// Linear id.
        linear: u8,
        /// Output channel.
        channel: u16,
    },
    /// An output channel whose pre-activation could reach 2^(n−1) (n its shift), so the
    /// requantisation could overflow.
    AccumulatorBound {
        /// Linear id.
        linear: u8,
        /// Output channel.
        channel: u16,
    },
    /// A block's inducing queries have the wrong length.
    InducingLength {
        /// Block.
        layer: u8,
        /// Bytes found.
        found: u32,
        /// Bytes the shape calls for.
        expected: u32,
    },
    /// A block's scalar requantisation is out of range.
    InvalidBlockRequant {
        /// Block.
        layer: u8,
    },
    /// A valid blob of another shape than the model built to run it.
    ShapeMismatch {
        /// Shape in the blob.
        found: Shape,
        /// Shape of the model.
        expected: Shape,
    },
    /// A valid blob of another activation width than the model built to run it.
    ActivationMismatch {
        /// Bits in the blob.
        found: u8,
        /// Bits of the model.
        expected: u8,
    },
    /// The ID section ([`ID_TAG`]) is out of range: a correction that
    /// [`IdCorrection::is_valid`] refuses, or an ID rule nested in another.
    InvalidIdSection,
    /// `formica-id` asked of a blob without an ID correction (an anonymous blob).
    NoIdSection,
}

impl fmt::Display for BlobError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use crate::quant::layout::linear_name;
        match *self {
            BlobError::Truncated { offset } => write!(f, "blob truncated at byte {offset}"),
            BlobError::BadMagic => f.write_str("not a weight blob (bad magic)"),
            BlobError::UnsupportedVersion { found } => {
                write!(f, "blob format version {found}, this core reads {VERSION}")
            }
            BlobError::BadVarint { offset } => write!(f, "malformed varint at byte {offset}"),
            BlobError::TrailingBytes { count } => {
                write!(f, "{count} bytes after the blob's CRC")
            }
            BlobError::CrcMismatch { stored, computed } => write!(
                f,
                "blob CRC-32 mismatch (stored {stored:#010x}, computed {computed:#010x})"
            ),
            BlobError::PayloadTruncated { offset } => {
                write!(f, "blob payload ends inside a field at byte {offset}")
            }
            BlobError::PayloadTrailing { count } => {
                write!(f, "{count} bytes left in the blob payload")
            }
            BlobError::UnsupportedShape => {
                f.write_str("blob model shape is unsupported or beyond this core's limits")
            }
            BlobError::UnsupportedActivation { bits } => {
                write!(f, "blob activation width {bits} bits (8 or 16 supported)")
            }
            BlobError::InvalidRule => f.write_str("blob deployment rule is out of range"),
            BlobError::UnknownRule { tag } => write!(f, "blob deployment rule {tag} is unknown"),
            BlobError::RuleNotInBuild { tag } => write!(
                f,
                "blob deployment rule {tag} (log-normal noise) is not in this build \
                 (formica-core feature `noise-rule`)"
            ),
            BlobError::InvalidInputScale { input } => {
                write!(f, "blob input scale {input} is not finite and positive")
            }
            BlobError::InvalidActScale { tensor } => write!(
                f,
                "blob scale of {} is not finite and positive",
                tensor_name(tensor as usize)
            ),
            BlobError::LinearLength {
                linear,
                found,
                expected,
            } => write!(
                f,
                "{}: {found} bytes, the shape needs {expected}",
                linear_name(linear as usize)
            ),
            BlobError::InvalidRequant { linear, channel } => write!(
                f,
                "{} channel {channel}: requantisation out of range",
                linear_name(linear as usize)
            ),
            BlobError::AccumulatorBound { linear, channel } => write!(
                f,
                "{} channel {channel}: pre-activation bound too large for its shift",
                linear_name(linear as usize)
            ),
            BlobError::InducingLength {
                layer,
                found,
                expected,
            } => write!(
                f,
                "isab{layer} inducing queries: {found} bytes, the shape needs {expected}"
            ),
            BlobError::InvalidBlockRequant { layer } => {
                write!(f, "isab{layer}: attention requantisation out of range")
            }
            BlobError::ShapeMismatch { found, expected } => write!(
                f,
                "blob shape D={} M={} H={} F={} G={}, this model runs D={} M={} H={} F={} G={}",
                found.dim,
                found.inducing,
                found.heads,
                found.ff,
                found.head_hidden,
                expected.dim,
                expected.inducing,
                expected.heads,
                expected.ff,
                expected.head_hidden
            ),
            BlobError::ActivationMismatch { found, expected } => write!(
                f,
                "blob has {found}-bit activations, this model runs {expected}-bit ones"
            ),
            BlobError::InvalidIdSection => {
                f.write_str("blob ID correction is out of range (or nested)")
            }
            BlobError::NoIdSection => f.write_str(
                "blob has no ID correction (an anonymous blob: export one from `train --ids`)",
            ),
        }
    }
}

impl core::error::Error for BlobError {}

/// What can go wrong inside the reader (mapped to frame or payload errors by the caller).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ReadError {
    Eof(usize),
    Varint(usize),
    Rule(u32),
    #[cfg(feature = "id-blob")]
    BadId,
}

/// A strict postcard reader over borrowed bytes.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], ReadError> {
        let end = self.pos.checked_add(n).ok_or(ReadError::Eof(self.pos))?;
        let s = self
            .buf
            .get(self.pos..end)
            .ok_or(ReadError::Eof(self.pos))?;
        self.pos = end;
        Ok(s)
    }

    fn byte(&mut self) -> Result<u8, ReadError> {
        let b = self
            .buf
            .get(self.pos)
            .copied()
            .ok_or(ReadError::Eof(self.pos))?;
        self.pos += 1;
        Ok(b)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N], ReadError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }

    /// An unsigned LEB128 varint of at most `bits` bits, canonical (no overlong encoding).
    fn varint(&mut self, bits: u32) -> Result<u64, ReadError> {
        let start = self.pos;
        let max_bytes = bits.div_ceil(7);
        let mut v = 0u64;
        for i in 0..max_bytes {
            let b = self.byte()?;
            let low = u64::from(b & 0x7F);
            let shift = 7 * i;
            // bits of this byte beyond the type's width
            if shift + 7 > bits && low >> (bits - shift) != 0 {
                return Err(ReadError::Varint(start));
            }
            v |= low << shift;
            if b & 0x80 == 0 {
                // overlong: a zero final byte after the first
                if i > 0 && b == 0 {
                    return Err(ReadError::Varint(start));
                }
                return Ok(v);
            }
        }
        Err(ReadError::Varint(start))
    }

    fn u8(&mut self) -> Result<u8, ReadError> {
        self.byte()
    }
    fn u16(&mut self) -> Result<u16, ReadError> {
        Ok(self.varint(16)? as u16)
    }
    fn u32(&mut self) -> Result<u32, ReadError> {
        Ok(self.varint(32)? as u32)
    }
    fn u64(&mut self) -> Result<u64, ReadError> {
        self.varint(64)
    }
    fn f32(&mut self) -> Result<f32, ReadError> {
        Ok(f32::from_le_bytes(self.array::<4>()?))
    }
    fn bytes(&mut self) -> Result<&'a [u8], ReadError> {
        let start = self.pos;
        let n = self.varint(32)?;
        let n = usize::try_from(n).map_err(|_| ReadError::Varint(start))?;
        self.take(n)
    }

    fn rest(&self) -> usize {
        self.buf.len().saturating_sub(self.pos)
    }
}

fn read_frame<'a>(r: &mut Reader<'a>) -> Result<Frame<'a>, ReadError> {
    Ok(Frame {
        magic: r.array::<4>()?,
        version: r.u16()?,
        payload: r.bytes()?,
        crc: r.array::<4>()?,
    })
}

fn read_shape(r: &mut Reader<'_>) -> Result<Shape, ReadError> {
    Ok(Shape {
        inputs: r.u32()?,
        dim: r.u32()?,
        inducing: r.u32()?,
        heads: r.u32()?,
        ff: r.u32()?,
        head_hidden: r.u32()?,
        bins: r.u32()?,
        layers: r.u32()?,
    })
}

fn read_requant(r: &mut Reader<'_>) -> Result<Requant, ReadError> {
    Ok(Requant {
        mult: r.u32()?,
        shift: r.u8()?,
    })
}

fn read_requant2(r: &mut Reader<'_>) -> Result<Requant2, ReadError> {
    Ok(Requant2 {
        mult_a: r.u32()?,
        mult_b: r.u32()?,
        shift: r.u8()?,
    })
}

#[cfg(feature = "id-blob")]
fn read_anchor(r: &mut Reader<'_>) -> Result<Anchor, ReadError> {
    Ok(Anchor {
        robots: r.u32()?,
        own: r.f32()?,
        floor: r.f32()?,
        anon: r.f32()?,
        bid: r.f32()?,
        free: r.f32()?,
    })
}

/// Reads a payload into `p` field by field (in place: no copies of the whole struct).
fn read_payload<'a>(r: &mut Reader<'a>, p: &mut Payload<'a>) -> Result<(), ReadError> {
    p.shape = read_shape(r)?;
    p.act_bits = r.u8()?;
    #[cfg_attr(not(feature = "id-blob"), allow(unused_mut))]
    let mut tag = r.u32()?;
    #[cfg(feature = "id-blob")]
    if tag == ID_TAG {
        p.id = IdCorrection {
            small: read_anchor(r)?,
            large: read_anchor(r)?,
        };
        tag = r.u32()?;
        // a present section is a valid one (so it never reads as [`NO_ID`]), not nested
        if tag == ID_TAG || !p.id.is_valid() {
            return Err(ReadError::BadId);
        }
    }
    p.rule = match tag {
        0 => BlobRule::Quantile {
            level: r.f32()?,
            shift: r.f32()?,
        },
        1 => BlobRule::Marginal {
            sigma: r.f32()?,
            seed: r.u64()?,
        },
        2 => BlobRule::RandomisedMarginal {
            beta: r.f32()?,
            seed: r.u64()?,
        },
        3 => BlobRule::ScaledRandomisedMarginal {
            beta: r.f32()?,
            robots: r.u32()?,
            exponent: r.f32()?,
            seed: r.u64()?,
        },
        tag => return Err(ReadError::Rule(tag)),
    };
    for v in &mut p.input_inv_scale {
        *v = r.f32()?;
    }
    for v in &mut p.act_scale {
        *v = r.f32()?;
    }
    for l in &mut p.linears {
        l.data = r.bytes()?;
    }
    for b in &mut p.blocks {
        b.inducing_q = r.bytes()?;
        b.attn_a = read_requant2(r)?;
        b.score_b = read_requant(r)?;
        b.attn_b = read_requant2(r)?;
    }
    p.provenance = Provenance {
        checkpoint_crc: r.u32()?,
        calib_seed: r.u64()?,
        calib_scenarios: r.u32()?,
    };
    Ok(())
}

/// A payload with every field zero or empty.
const EMPTY_PAYLOAD: Payload<'static> = Payload {
    shape: Shape {
        inputs: 0,
        dim: 0,
        inducing: 0,
        heads: 0,
        ff: 0,
        head_hidden: 0,
        bins: 0,
        layers: 0,
    },
    act_bits: 0,
    rule: BlobRule::PAPER,
    #[cfg(feature = "id-blob")]
    id: NO_ID,
    input_inv_scale: [0.0; INPUTS],
    act_scale: [0.0; ACT_TENSORS],
    linears: [QLinear { data: &[] }; LINEARS],
    blocks: [QBlock {
        inducing_q: &[],
        attn_a: Requant2 {
            mult_a: 0,
            mult_b: 0,
            shift: 0,
        },
        score_b: Requant { mult: 0, shift: 0 },
        attn_b: Requant2 {
            mult_a: 0,
            mult_b: 0,
            shift: 0,
        },
    }; LAYERS],
    provenance: Provenance {
        checkpoint_crc: 0,
        calib_seed: 0,
        calib_scenarios: 0,
    },
};

/// A little-endian word of a per-channel section.
#[inline]
pub(crate) fn le_u32(b: &[u8]) -> u32 {
    let mut w = [0u8; 4];
    if let Some(s) = b.get(..4) {
        w.copy_from_slice(s);
    }
    u32::from_le_bytes(w)
}

fn sat_u32(v: usize) -> u32 {
    u32::try_from(v).unwrap_or(u32::MAX)
}

/// The shape checks: supported by the model and within the core's limits.
pub fn shape_within_limits(s: &Shape) -> bool {
    s.is_supported()
        && s.dim <= MAX_DIM
        && s.heads <= s.dim
        && s.inducing <= MAX_INDUCING
        && s.ff <= MAX_FF
        && s.head_hidden <= MAX_HEAD_HIDDEN
}

/// Largest activation magnitude of a width.
const fn act_max(bits: u8) -> i64 {
    if bits == 8 {
        i8::MAX as i64
    } else {
        i16::MAX as i64
    }
}

fn check_linear(p: &Payload<'_>, id: usize) -> Result<(), BlobError> {
    let (Some(spec), Some(l)) = (linear_spec(&p.shape, id), p.linears.get(id)) else {
        return Err(BlobError::UnsupportedShape);
    };
    let linear = id as u8;
    let residual = spec.residual_bytes() > 0;
    let expected = linear_bytes(spec.inputs, spec.outputs, residual);
    if l.data.len() != expected {
        return Err(BlobError::LinearLength {
            linear,
            found: sat_u32(l.data.len()),
            expected: sat_u32(expected),
        });
    }
    let l = l.parts(spec.inputs, spec.outputs, residual);
    let amax = act_max(p.act_bits);
    let rows = l
        .weight
        .chunks_exact(spec.inputs.max(1))
        .zip(l.bias.chunks_exact(4))
        .zip(l.mult.chunks_exact(4))
        .zip(l.shift.iter())
        .enumerate();
    for (channel, (((w, b), m), &shift)) in rows {
        let channel = u16::try_from(channel).unwrap_or(u16::MAX);
        let res = l.residual.get(4 * channel as usize..).map_or(0, le_u32);
        let r = RowRequant2 {
            mult_a: le_u32(m),
            mult_b: res,
            shift,
        };
        if !r.is_valid() {
            return Err(BlobError::InvalidRequant { linear, channel });
        }
        let bias = i64::from(le_u32(b) as i32);
        let wsum: i64 = w.iter().map(|&v| i64::from((v as i8).unsigned_abs())).sum();
        let bound = (wsum * amax + bias.abs()).unsigned_abs();
        let row = RowRequant {
            mult: r.mult_a,
            shift,
        };
        // a residual row's second term is an activation, |b| ≤ A_max
        if !row.admits(bound) || (residual && !row.admits(amax.unsigned_abs())) {
            return Err(BlobError::AccumulatorBound { linear, channel });
        }
    }
    Ok(())
}

fn check_payload(p: &Payload<'_>) -> Result<(), BlobError> {
    if !shape_within_limits(&p.shape) {
        return Err(BlobError::UnsupportedShape);
    }
    if p.act_bits != 8 && p.act_bits != 16 {
        return Err(BlobError::UnsupportedActivation { bits: p.act_bits });
    }
    if !p.rule.is_valid() {
        return Err(BlobError::InvalidRule);
    }
    #[cfg(not(feature = "noise-rule"))]
    if let BlobRule::Marginal { sigma, .. } = p.rule {
        if sigma > 0.0 {
            return Err(BlobError::RuleNotInBuild { tag: 1 });
        }
    }
    #[cfg(feature = "id-blob")]
    if p.id != NO_ID && !p.id.is_valid() {
        return Err(BlobError::InvalidIdSection);
    }
    let usable = |v: f32| v.is_finite() && v > 0.0;
    for (i, v) in p.input_inv_scale.iter().enumerate() {
        if !usable(*v) {
            return Err(BlobError::InvalidInputScale { input: i as u8 });
        }
    }
    for (i, v) in p.act_scale.iter().enumerate() {
        if !usable(*v) {
            return Err(BlobError::InvalidActScale { tensor: i as u8 });
        }
    }
    for id in 0..LINEARS {
        check_linear(p, id)?;
    }
    let expected = p.shape.inducing as usize * p.shape.dim as usize * (p.act_bits as usize / 8);
    for (layer, b) in p.blocks.iter().enumerate() {
        let layer = layer as u8;
        if b.inducing_q.len() != expected {
            return Err(BlobError::InducingLength {
                layer,
                found: sat_u32(b.inducing_q.len()),
                expected: sat_u32(expected),
            });
        }
        if !(b.attn_a.is_valid() && b.score_b.is_valid() && b.attn_b.is_valid()) {
            return Err(BlobError::InvalidBlockRequant { layer });
        }
    }
    Ok(())
}

/// A validated blob (see the module header): accessors cannot fail.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Blob<'a> {
    payload: Payload<'a>,
    crc: u32,
}

impl<'a> Blob<'a> {
    /// Checks `bytes` (module header, in that order) and returns the validated view.
    ///
    /// # Errors
    /// The first [`BlobError`] that applies.
    ///
    /// # Examples
    /// A blob `formica-host export` wrote (the repository's golden one), then bytes that are
    /// not one:
    /// ```
    /// use formica_core::blob::{Blob, BlobError};
    /// use formica_core::model::ROBOT_SHAPE;
    ///
    /// static BYTES: &[u8] =
    ///     include_bytes!(concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/golden/robot-w8a8.fmw"));
    /// let blob = Blob::parse(BYTES)?;
    /// assert_eq!((blob.shape(), blob.act_bits()), (ROBOT_SHAPE, 8));
    /// assert!(blob.rule().is_valid()); // the deployment rule the robot runs
    ///
    /// // One flipped bit in the payload: refused by the CRC-32.
    /// let mut bad = BYTES.to_vec();
    /// bad[100] ^= 0x10;
    /// assert!(matches!(Blob::parse(&bad), Err(BlobError::CrcMismatch { .. })));
    /// assert_eq!(Blob::parse(b"FMW"), Err(BlobError::Truncated { offset: 0 }));
    /// assert_eq!(Blob::parse(b"PNG\x89...."), Err(BlobError::BadMagic));
    /// # Ok::<(), BlobError>(())
    /// ```
    #[inline(never)]
    pub fn parse(bytes: &'a [u8]) -> Result<Self, BlobError> {
        if bytes.len() < MAGIC.len() {
            return Err(if MAGIC.starts_with(bytes) {
                BlobError::Truncated { offset: 0 }
            } else {
                BlobError::BadMagic
            });
        }
        let mut r = Reader::new(bytes);
        let frame_err = |e| match e {
            ReadError::Eof(at) => BlobError::Truncated {
                offset: sat_u32(at),
            },
            ReadError::Varint(at) => BlobError::BadVarint {
                offset: sat_u32(at),
            },
            ReadError::Rule(tag) => BlobError::UnknownRule { tag },
            #[cfg(feature = "id-blob")]
            ReadError::BadId => BlobError::InvalidIdSection,
        };
        let magic = r.array::<4>().map_err(frame_err)?;
        if magic != MAGIC {
            return Err(BlobError::BadMagic);
        }
        let version = r.u16().map_err(frame_err)?;
        if version != VERSION {
            return Err(BlobError::UnsupportedVersion { found: version });
        }
        let mut r = Reader::new(bytes);
        let frame = read_frame(&mut r).map_err(frame_err)?;
        if r.rest() > 0 {
            return Err(BlobError::TrailingBytes {
                count: sat_u32(r.rest()),
            });
        }
        let stored = u32::from_le_bytes(frame.crc);
        let computed = crc32(frame.payload);
        if stored != computed {
            return Err(BlobError::CrcMismatch { stored, computed });
        }
        let mut blob = Self {
            payload: EMPTY_PAYLOAD,
            crc: computed,
        };
        let mut pr = Reader::new(frame.payload);
        read_payload(&mut pr, &mut blob.payload).map_err(|e| match e {
            ReadError::Eof(at) => BlobError::PayloadTruncated {
                offset: sat_u32(at),
            },
            ReadError::Varint(at) => BlobError::BadVarint {
                offset: sat_u32(at),
            },
            ReadError::Rule(tag) => BlobError::UnknownRule { tag },
            #[cfg(feature = "id-blob")]
            ReadError::BadId => BlobError::InvalidIdSection,
        })?;
        if pr.rest() > 0 {
            return Err(BlobError::PayloadTrailing {
                count: sat_u32(pr.rest()),
            });
        }
        check_payload(&blob.payload)?;
        Ok(blob)
    }

    /// The decoded payload.
    pub fn payload(&self) -> &Payload<'a> {
        &self.payload
    }

    /// The model shape.
    pub fn shape(&self) -> Shape {
        self.payload.shape
    }

    /// Activation width in bits (8 or 16).
    pub fn act_bits(&self) -> u8 {
        self.payload.act_bits
    }

    /// The deployment rule (validated).
    pub fn rule(&self) -> BlobRule {
        self.payload.rule
    }

    /// `formica-id`'s correction (validated), `None` for an anonymous blob. A blob with one
    /// needs the robot's roster: [`crate::quant::QuantModel::deployed_id`].
    pub fn id_correction(&self) -> Option<IdCorrection> {
        #[cfg(feature = "id-blob")]
        return Some(self.payload.id).filter(|c| *c != NO_ID);
        #[cfg(not(feature = "id-blob"))]
        None
    }

    /// The payload's CRC-32 (identifies the blob).
    pub fn crc(&self) -> u32 {
        self.crc
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn varints_are_strict() {
        let mut r = Reader::new(&[0x96, 0x01]);
        assert_eq!(r.u32(), Ok(150));
        // overlong 0 (0x80 0x00)
        assert_eq!(Reader::new(&[0x80, 0x00]).u32(), Err(ReadError::Varint(0)));
        // u16 with bits beyond 16: 0xFF 0xFF 0x07 is 2^17 − 1
        assert_eq!(
            Reader::new(&[0xFF, 0xFF, 0x07]).u16(),
            Err(ReadError::Varint(0))
        );
        assert_eq!(Reader::new(&[0xFF, 0xFF, 0x03]).u16(), Ok(u16::MAX));
        // unterminated
        assert_eq!(
            Reader::new(&[0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x01]).u32(),
            Err(ReadError::Varint(0))
        );
        assert_eq!(
            Reader::new(&[0xFF, 0xFF, 0xFF, 0xFF, 0x0F]).u32(),
            Ok(u32::MAX)
        );
        assert_eq!(Reader::new(&[0xFF]).u32(), Err(ReadError::Eof(1)));
        let max = [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x01];
        assert_eq!(Reader::new(&max).u64(), Ok(u64::MAX));
        let over = [0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0x02];
        assert_eq!(Reader::new(&over).u64(), Err(ReadError::Varint(0)));
        // byte strings borrow
        let mut r = Reader::new(&[3, 7, 8, 9, 1]);
        assert_eq!(r.bytes(), Ok(&[7u8, 8, 9][..]));
        assert_eq!(r.rest(), 1);
    }

    /// The ID section (rule tag 4): read with the feature `id-blob`, an unknown rule without.
    mod id_section {
        use super::*;

        const GOLDEN: &[u8] = include_bytes!("../../tests/golden/robot-w8a8.fmw");
        type Bytes = heapless::Vec<u8, 8192>;

        fn anchor_wire(a: &Anchor, out: &mut Bytes) {
            let mut n = a.robots;
            loop {
                let b = (n & 0x7F) as u8;
                n >>= 7;
                out.push(if n > 0 { b | 0x80 } else { b }).unwrap();
                if n == 0 {
                    break;
                }
            }
            for v in [a.own, a.floor, a.anon, a.bid, a.free] {
                out.extend_from_slice(&v.to_le_bytes()).unwrap();
            }
        }

        /// The ID section of `c`: the tag and both anchors (the anonymous rule follows it).
        fn section(c: &IdCorrection) -> Bytes {
            let mut s = Bytes::new();
            s.push(ID_TAG as u8).unwrap();
            anchor_wire(&c.small, &mut s);
            anchor_wire(&c.large, &mut s);
            s
        }

        /// `blob` (a valid anonymous blob) with `insert` spliced in before its rule tag and the
        /// payload cut to `keep` bytes (all: `usize::MAX`), framed again with a correct CRC.
        fn spliced(blob: &[u8], insert: &[u8], keep: usize) -> Bytes {
            replaced(blob, insert, 0, keep)
        }

        /// [`spliced`], with the `drop` bytes after the insertion point left out.
        fn replaced(blob: &[u8], insert: &[u8], drop: usize, keep: usize) -> Bytes {
            let mut r = Reader::new(blob);
            let frame = read_frame(&mut r).unwrap();
            let mut pr = Reader::new(frame.payload);
            read_shape(&mut pr).unwrap();
            pr.u8().unwrap();
            let at = pr.pos;
            let mut body = Bytes::new();
            body.extend_from_slice(&frame.payload[..at]).unwrap();
            body.extend_from_slice(insert).unwrap();
            body.extend_from_slice(&frame.payload[at + drop..]).unwrap();
            body.truncate(keep.min(body.len()));
            let mut out = Bytes::new();
            out.extend_from_slice(&MAGIC).unwrap();
            out.push(VERSION as u8).unwrap();
            let mut n = body.len();
            loop {
                let b = (n & 0x7F) as u8;
                n >>= 7;
                out.push(if n > 0 { b | 0x80 } else { b }).unwrap();
                if n == 0 {
                    break;
                }
            }
            out.extend_from_slice(&body).unwrap();
            out.extend_from_slice(&crc32(&body).to_le_bytes()).unwrap();
            out
        }

        fn correction() -> IdCorrection {
            IdCorrection {
                small: Anchor {
                    robots: 16,
                    own: 1.0,
                    floor: 0.0,
                    anon: 0.3,
                    bid: 0.1,
                    free: 0.0,
                },
                large: Anchor {
                    robots: 64,
                    own: 0.25,
                    floor: 0.0,
                    anon: 1.0,
                    bid: 0.01,
                    free: 0.1,
                },
            }
        }

        /// The golden blob (quantile rule: tag 0 and two f32) with the marginal rule of noise
        /// `sigma` (tag 1, σ, seed 7) instead.
        fn with_noise(sigma: f32) -> Bytes {
            let mut rule = Bytes::new();
            rule.push(1).unwrap();
            rule.extend_from_slice(&sigma.to_le_bytes()).unwrap();
            rule.push(7).unwrap();
            replaced(GOLDEN, &rule, 9, usize::MAX)
        }

        #[test]
        fn the_noise_rule_is_in_the_build_or_refused() {
            let (zero, half) = (with_noise(0.0), with_noise(0.5));
            let deterministic = Blob::parse(&zero).unwrap();
            assert_eq!(
                deterministic.rule(),
                BlobRule::Marginal {
                    sigma: 0.0,
                    seed: 7
                }
            );
            let noisy = Blob::parse(&half);
            #[cfg(feature = "noise-rule")]
            assert_eq!(
                noisy.map(|b| b.rule()),
                Ok(BlobRule::Marginal {
                    sigma: 0.5,
                    seed: 7
                })
            );
            #[cfg(not(feature = "noise-rule"))]
            assert_eq!(noisy.err(), Some(BlobError::RuleNotInBuild { tag: 1 }));
            let noise = crate::marginal::Noise {
                sigma: 0.5,
                seed: 7,
            };
            assert_eq!(noise.check().is_ok(), cfg!(feature = "noise-rule"));
        }

        #[cfg(not(feature = "id-blob"))]
        #[test]
        fn without_the_feature_an_id_section_is_an_unknown_rule() {
            let bytes = spliced(GOLDEN, &section(&correction()), usize::MAX);
            assert_eq!(
                Blob::parse(&bytes).err(),
                Some(BlobError::UnknownRule { tag: ID_TAG })
            );
            assert_eq!(Blob::parse(GOLDEN).map(|b| b.id_correction()), Ok(None));
        }

        #[cfg(feature = "id-blob")]
        #[test]
        fn the_id_section_parses_beside_the_anonymous_rule() {
            let old = Blob::parse(GOLDEN).unwrap();
            assert_eq!(old.id_correction(), None);
            let c = correction();
            let bytes = spliced(GOLDEN, &section(&c), usize::MAX);
            let id = Blob::parse(&bytes).unwrap();
            assert_eq!(id.id_correction(), Some(c));
            assert_eq!(id.rule(), old.rule());
            assert_eq!(id.shape(), old.shape());
            assert_eq!(id.payload().linears, old.payload().linears);
            assert_ne!(id.crc(), old.crc());
            // splicing nothing gives the golden bytes back (the framing helper is exact)
            assert_eq!(spliced(GOLDEN, &[], usize::MAX).as_slice(), GOLDEN);
        }

        #[cfg(feature = "id-blob")]
        #[test]
        fn a_bad_id_section_is_a_typed_error() {
            let c = correction();
            let sec = section(&c);
            // cut inside the ID section, or just after it (the anonymous rule missing), with a
            // correct CRC: the payload ends inside a field
            let mut pr = Reader::new(GOLDEN);
            let f = read_frame(&mut pr).unwrap();
            let mut p = Reader::new(f.payload);
            read_shape(&mut p).unwrap();
            p.u8().unwrap();
            let at = p.pos;
            for keep in at + 1..=at + sec.len() {
                let b = spliced(GOLDEN, &sec, keep);
                assert!(
                    matches!(Blob::parse(&b), Err(BlobError::PayloadTruncated { .. })),
                    "{keep}: {:?}",
                    Blob::parse(&b)
                );
            }
            // every truncation of the file is refused by the framing
            let full = spliced(GOLDEN, &sec, usize::MAX);
            for n in [0, 5, 40, full.len() / 2, full.len() - 1] {
                assert!(Blob::parse(&full[..n]).is_err(), "{n}");
            }
            // every bit flip inside the ID section: the CRC
            let mut b = full.clone();
            let start = full.len() - 4 - (f.payload.len() + sec.len()) + at;
            for bit in 0..sec.len() * 8 {
                b[start + bit / 8] ^= 1 << (bit % 8);
                assert!(
                    matches!(Blob::parse(&b), Err(BlobError::CrcMismatch { .. })),
                    "bit {bit}"
                );
                b[start + bit / 8] ^= 1 << (bit % 8);
            }
            assert!(Blob::parse(&b).is_ok());
            // out-of-range corrections and a nested ID tag
            let mut bad = c;
            bad.small.own = -1.0;
            let b = spliced(GOLDEN, &section(&bad), usize::MAX);
            assert_eq!(Blob::parse(&b), Err(BlobError::InvalidIdSection));
            let mut bad = c;
            bad.large.anon = f32::NAN;
            let b = spliced(GOLDEN, &section(&bad), usize::MAX);
            assert_eq!(Blob::parse(&b), Err(BlobError::InvalidIdSection));
            let mut bad = c;
            bad.small.robots = 1;
            let b = spliced(GOLDEN, &section(&bad), usize::MAX);
            assert_eq!(Blob::parse(&b), Err(BlobError::InvalidIdSection));
            let b = spliced(GOLDEN, &section(&NO_ID), usize::MAX);
            assert_eq!(Blob::parse(&b), Err(BlobError::InvalidIdSection));
            let mut twice = sec.clone();
            twice.extend_from_slice(&sec).unwrap();
            let b = spliced(GOLDEN, &twice, usize::MAX);
            assert_eq!(Blob::parse(&b), Err(BlobError::InvalidIdSection));
            // an unknown anonymous rule after the ID section
            let mut unknown = sec.clone();
            unknown.push(9).unwrap();
            let b = spliced(GOLDEN, &unknown, usize::MAX);
            assert_eq!(Blob::parse(&b), Err(BlobError::UnknownRule { tag: 9 }));
        }

        #[cfg(feature = "id-blob")]
        #[test]
        fn an_id_blob_needs_a_roster_and_falls_back_without_one() {
            use crate::decide::{decide, Choice, CompetitionModel, Scratch};
            use crate::id_rule::{decide_or_anonymous, Decided};
            use crate::problem::{Robot, Scenario, Task, World};
            use crate::quant::RobotQuantModel;
            use crate::roster::{Roster, RosterError};
            use crate::Error;
            let mut tasks = [Task {
                x: 0.0,
                y: 0.0,
                reward: 1.0,
            }; 24];
            let mut z = 7u32;
            for t in tasks.iter_mut() {
                z = z.wrapping_mul(1_103_515_245).wrapping_add(12345);
                t.x = ((z >> 8) % 300) as f32;
                z = z.wrapping_mul(1_103_515_245).wrapping_add(12345);
                t.y = ((z >> 8) % 200) as f32;
                t.reward = 0.5 + ((z >> 4) % 50) as f32 / 100.0;
            }
            let world = World {
                width: 300.0,
                height: 200.0,
                robots: 4,
                eps: 0.5,
            };
            let scn = Scenario::new(&tasks, world).unwrap();
            let me = Robot {
                x: 100.0,
                y: 50.0,
                capacity: 0.5,
            };
            let anon_only = IdCorrection::constant(0.0, 0.0, 1.0, 0.0, 0.0);
            let bytes = spliced(GOLDEN, &section(&anon_only), usize::MAX);
            let (mut s, mut o) = (Scratch::<32>::new(), Choice::<32>::new());
            // deployed without a roster: a typed refusal, never a decision
            let mut m = RobotQuantModel::<i8>::from_bytes(&bytes)
                .unwrap()
                .deployed();
            assert_eq!(m.prepare(&scn), Err(Error::RosterRequired));
            assert_eq!(
                decide(&scn, &me, &mut m, &mut s, &mut o),
                Err(Error::RosterRequired)
            );
            // the anonymous blob has no ID rule
            assert!(matches!(
                RobotQuantModel::<i8>::from_bytes(GOLDEN)
                    .unwrap()
                    .deployed_id::<32>(Roster { id: 0, robots: 4 }),
                Err(BlobError::NoIdSection)
            ));
            // the anonymous decision of the same weights
            let mut anon = RobotQuantModel::<i8>::from_bytes(GOLDEN)
                .unwrap()
                .deployed();
            let mut want = Choice::<32>::new();
            decide(&scn, &me, &mut anon, &mut s, &mut want).unwrap();
            assert!(!want.is_empty());
            // `anon` alone is the anonymous order; a refused roster falls back to it
            for (roster, decided) in [
                (Roster { id: 1, robots: 4 }, Decided::Id),
                (
                    Roster { id: 9, robots: 4 },
                    Decided::Anonymous(RosterError::IdOutOfRange { id: 9, robots: 4 }),
                ),
            ] {
                let mut id = RobotQuantModel::<i8>::from_bytes(&bytes)
                    .unwrap()
                    .deployed_id::<32>(roster)
                    .unwrap();
                assert_eq!(
                    decide_or_anonymous(&scn, &me, &mut id, &mut s, &mut o),
                    Ok(decided)
                );
                assert_eq!(o.as_slice(), want.as_slice(), "{roster:?}");
            }
            // with an own-task bonus the robot takes its own tasks first
            let bonus = IdCorrection::constant(2.0, 0.5, 0.0, 0.1, 0.0);
            let bytes = spliced(GOLDEN, &section(&bonus), usize::MAX);
            let roster = Roster { id: 2, robots: 4 };
            let mut id = RobotQuantModel::<i8>::from_bytes(&bytes)
                .unwrap()
                .deployed_id::<32>(roster)
                .unwrap();
            assert_eq!(
                decide_or_anonymous(&scn, &me, &mut id, &mut s, &mut o),
                Ok(Decided::Id)
            );
            let first = o.first().copied().unwrap();
            assert!(id.is_own(usize::from(first)));
        }
    }
    #[test]
    fn framing_errors() {
        assert_eq!(Blob::parse(b""), Err(BlobError::Truncated { offset: 0 }));
        assert_eq!(
            Blob::parse(b"FMWQ"),
            Err(BlobError::Truncated { offset: 4 })
        );
        // format 1 (24-bit row multipliers) and anything newer are refused
        for v in [b"FMWQ\x01", b"FMWQ\x03"] {
            assert_eq!(
                Blob::parse(v),
                Err(BlobError::UnsupportedVersion { found: v[4].into() })
            );
        }
        assert_eq!(
            Blob::parse(b"FMWQ\x02\x05ab"),
            Err(BlobError::Truncated { offset: 6 })
        );
        // empty payload with a correct CRC (CRC of nothing is 0): decoding fails
        assert_eq!(
            Blob::parse(b"FMWQ\x02\x00\x00\x00\x00\x00"),
            Err(BlobError::PayloadTruncated { offset: 0 })
        );
        assert_eq!(
            Blob::parse(b"FMWQ\x02\x00\x00\x00\x00\x00!"),
            Err(BlobError::TrailingBytes { count: 1 })
        );
        assert_eq!(
            Blob::parse(b"FMWQ\x02\x00\x01\x00\x00\x00"),
            Err(BlobError::CrcMismatch {
                stored: 1,
                computed: 0
            })
        );
    }
}
