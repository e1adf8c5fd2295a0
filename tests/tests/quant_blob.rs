//! The weight blob's border (docs/weights-format.md): every truncation and every single-bit
//! flip of the committed tiny sample blob is refused with a typed `BlobError`, each content
//! check has its own error, and the core's strict reader agrees with postcard's serde
//! decoding of the same bytes (the wire format is postcard).

use formica_core::blob::{Blob, BlobError, Payload, MAGIC};
use formica_core::quant::layout::linear_spec;
use formica_core::quant::layout::{block_linear, op, HEAD2, LINEARS};
use formica_core::quant::rule::BlobRule;
use formica_core::quant::{QuantWeights, RobotQuantModel};
use formica_host::export::{encode_payload, frame, serde_payload, serde_payload_bytes};

const TINY: &[u8] = include_bytes!("../golden/tiny-w8a8.fmw");
const PAPER16: &[u8] = include_bytes!("../golden/robot-w8a16.fmw");

type Tiny<'a> = QuantWeights<'a, i8, 4, 2, 2, 4, 4>;

/// The payload bytes of a valid blob (the frame decoded by postcard).
fn payload_of(blob: &[u8]) -> Vec<u8> {
    serde_payload_bytes(blob).expect("a valid frame").to_vec()
}

#[test]
fn the_sample_blobs_are_valid() {
    let t = Tiny::from_bytes(TINY).expect("tiny sample");
    assert_eq!(t.blob().act_bits(), 8);
    assert!(RobotQuantModel::<i16>::from_bytes(PAPER16).is_ok());
    // the tiny blob is small enough for an exhaustive test, and framed as documented
    assert!(TINY.len() < 4096, "{}", TINY.len());
    assert_eq!(&TINY[..4], &MAGIC);
    assert_eq!(TINY[4], 2, "version 2, one varint byte");
}

#[test]
fn every_truncation_is_refused_as_truncated() {
    for n in 0..TINY.len() {
        match Blob::parse(&TINY[..n]) {
            Err(BlobError::Truncated { .. }) => {}
            other => panic!("{n} of {} bytes: {other:?}", TINY.len()),
        }
    }
}

#[test]
fn every_single_bit_flip_is_refused_with_a_typed_error() {
    let mut blob = TINY.to_vec();
    let mut by_kind = std::collections::BTreeMap::<&str, usize>::new();
    for bit in 0..blob.len() * 8 {
        blob[bit / 8] ^= 1 << (bit % 8);
        let e = Blob::parse(&blob).expect_err("a flipped blob must be refused");
        let kind = match e {
            BlobError::BadMagic => "magic",
            BlobError::UnsupportedVersion { .. } => "version",
            BlobError::Truncated { .. } => "truncated",
            BlobError::TrailingBytes { .. } => "trailing",
            BlobError::BadVarint { .. } => "varint",
            BlobError::CrcMismatch { .. } => "crc",
            other => panic!("bit {bit}: {other:?} (the CRC should have caught it)"),
        };
        *by_kind.entry(kind).or_default() += 1;
        blob[bit / 8] ^= 1 << (bit % 8);
    }
    assert_eq!(blob, TINY);
    // 32 magic bits; 8 version bits (7 change its value; the continuation bit makes the
    // version swallow the length's bytes, a varint too long for u16); the rest is the
    // length (truncated, trailing or a malformed varint), the payload and the CRC (CRC
    // mismatch)
    assert_eq!(by_kind["magic"], 32, "{by_kind:?}");
    assert_eq!(by_kind["version"], 7, "{by_kind:?}");
    assert!(by_kind["varint"] >= 1, "{by_kind:?}");
    assert!(by_kind["crc"] > 8 * (TINY.len() - 16), "{by_kind:?}");
}

/// Re-frames a modified payload with a correct CRC, so the content checks are reached.
fn with_payload<'a>(edit: impl FnOnce(&mut Payload<'a>)) -> Result<(), BlobError> {
    let body: &'static [u8] = Box::leak(payload_of(TINY).into_boxed_slice());
    let mut p: Payload<'a> = serde_payload(body).expect("payload");
    edit(&mut p);
    let bytes = frame(&encode_payload(&p));
    Tiny::from_bytes(&bytes).map(|_| ())
}

#[test]
fn each_content_check_has_its_own_error() {
    assert_eq!(with_payload(|_| {}), Ok(()));
    assert_eq!(
        with_payload(|p| p.shape.heads = 3),
        Err(BlobError::UnsupportedShape)
    );
    assert_eq!(
        with_payload(|p| p.shape.dim = 128),
        Err(BlobError::UnsupportedShape)
    );
    assert_eq!(
        with_payload(|p| p.act_bits = 4),
        Err(BlobError::UnsupportedActivation { bits: 4 })
    );
    assert_eq!(
        with_payload(|p| p.rule = BlobRule::Quantile {
            level: 1.5,
            shift: 0.0
        }),
        Err(BlobError::InvalidRule)
    );
    assert_eq!(
        with_payload(|p| p.rule = BlobRule::RandomisedMarginal {
            beta: -1.0,
            seed: 0
        }),
        Err(BlobError::InvalidRule)
    );
    // every rule the format has round-trips
    for rule in [
        BlobRule::PAPER,
        BlobRule::Marginal {
            sigma: 0.25,
            seed: 9,
        },
        BlobRule::RandomisedMarginal {
            beta: 100.0,
            seed: u64::MAX,
        },
        BlobRule::ScaledRandomisedMarginal {
            beta: 300.0,
            robots: 16,
            exponent: 0.83,
            seed: 3,
        },
    ] {
        assert_eq!(with_payload(|p| p.rule = rule), Ok(()));
    }
    for (robots, exponent) in [(0, 0.5), (16, f32::NAN), (16, 4.5), (16, f32::INFINITY)] {
        assert_eq!(
            with_payload(|p| p.rule = BlobRule::ScaledRandomisedMarginal {
                beta: 300.0,
                robots,
                exponent,
                seed: 0
            }),
            Err(BlobError::InvalidRule),
            "N0 {robots}, exponent {exponent}"
        );
    }
    // an unknown rule tag (the varint after the 8 shape varints and the width byte; the
    // tiny shape's fields are all below 128, one byte each)
    let mut body = payload_of(TINY);
    assert_eq!(body[9], 0, "the quantile rule's tag");
    body[9] = 7;
    assert_eq!(
        Blob::parse(&frame(&body)).err(),
        Some(BlobError::UnknownRule { tag: 7 })
    );
    assert_eq!(
        with_payload(|p| p.input_inv_scale[3] = f32::NAN),
        Err(BlobError::InvalidInputScale { input: 3 })
    );
    assert_eq!(
        with_payload(|p| p.act_scale[7] = -1.0),
        Err(BlobError::InvalidActScale { tensor: 7 })
    );
    let short = [0u8; 3];
    assert_eq!(
        with_payload(|p| p.linears[5].data = &short),
        Err(BlobError::LinearLength {
            linear: 5,
            found: 3,
            expected: 4 * 4 + 9 * 4 // D → D with D = 4
        })
    );
    let body = payload_of(TINY);
    let p: Payload<'_> = serde_payload(&body).expect("payload");
    // a linear's data with one byte too many
    let mut long = p.linears[0].data.to_vec();
    long.push(0);
    assert_eq!(
        with_payload(|p| p.linears[0].data = &long),
        Err(BlobError::LinearLength {
            linear: 0,
            found: 5 * 4 + 9 * 4 + 1,
            expected: 5 * 4 + 9 * 4
        })
    );
    // offsets inside the logit layer's data (G = 4 inputs, 64 outputs): weights, biases,
    // multipliers, shifts
    let spec = linear_spec(&p.shape, HEAD2).expect("spec");
    let (o, i) = (spec.outputs, spec.inputs);
    let (bias_at, mult_at, shift_at) = (o * i, o * i + 4 * o, o * i + 8 * o);
    // a row shift of 0 or 33 and a row multiplier of 2^31 on channel 1 of the logit layer
    for bad in [0u8, 33] {
        let mut shifts = p.linears[HEAD2].data.to_vec();
        shifts[shift_at + 1] = bad;
        assert_eq!(
            with_payload(|p| p.linears[HEAD2].data = &shifts),
            Err(BlobError::InvalidRequant {
                linear: HEAD2 as u8,
                channel: 1
            })
        );
    }
    let mut mult = p.linears[HEAD2].data.to_vec();
    mult[mult_at + 4..mult_at + 8].copy_from_slice(&(1u32 << 31).to_le_bytes());
    assert_eq!(
        with_payload(|p| p.linears[HEAD2].data = &mult),
        Err(BlobError::InvalidRequant {
            linear: HEAD2 as u8,
            channel: 1
        })
    );
    // a pre-activation bound Σ|w|·127 + |b| that reaches 2^(n−1): a bias of i32::MAX, or a
    // shift so small that even the weights' bound does
    let mut bias = p.linears[HEAD2].data.to_vec();
    bias[bias_at..bias_at + 4].copy_from_slice(&i32::MAX.to_le_bytes());
    assert_eq!(
        with_payload(|p| p.linears[HEAD2].data = &bias),
        Err(BlobError::AccumulatorBound {
            linear: HEAD2 as u8,
            channel: 0
        })
    );
    let mut low = p.linears[HEAD2].data.to_vec();
    low[shift_at] = 2;
    assert_eq!(
        with_payload(|p| p.linears[HEAD2].data = &low),
        Err(BlobError::AccumulatorBound {
            linear: HEAD2 as u8,
            channel: 0
        })
    );
    // and the residual multipliers of a residual layer are checked too
    let ff2 = block_linear(1, op::B_FF2);
    let spec = linear_spec(&p.shape, ff2).expect("spec");
    let res_at = spec.outputs * spec.inputs + 9 * spec.outputs;
    let mut res = p.linears[ff2].data.to_vec();
    res[res_at..res_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    assert_eq!(
        with_payload(|p| p.linears[ff2].data = &res),
        Err(BlobError::InvalidRequant {
            linear: ff2 as u8,
            channel: 0
        })
    );
    assert_eq!(
        with_payload(|p| p.blocks[1].inducing_q = &short),
        Err(BlobError::InducingLength {
            layer: 1,
            found: 3,
            expected: 8
        })
    );
    assert_eq!(
        with_payload(|p| p.blocks[0].attn_b.shift = 63),
        Err(BlobError::InvalidBlockRequant { layer: 0 })
    );
    // a valid blob of another shape or width than the model that runs it
    assert!(matches!(
        RobotQuantModel::<i8>::from_bytes(TINY),
        Err(BlobError::ShapeMismatch { .. })
    ));
    assert_eq!(
        RobotQuantModel::<i8>::from_bytes(PAPER16).err(),
        Some(BlobError::ActivationMismatch {
            found: 16,
            expected: 8
        })
    );
    // bytes left after the payload's last field, with a correct CRC
    let mut body = payload_of(TINY);
    body.push(0);
    assert_eq!(
        Blob::parse(&frame(&body)).err(),
        Some(BlobError::PayloadTrailing { count: 1 })
    );
    body.truncate(body.len() - 2);
    assert!(matches!(
        Blob::parse(&frame(&body)),
        Err(BlobError::PayloadTruncated { .. })
    ));
}

#[test]
fn core_reader_agrees_with_postcard() {
    for blob in [TINY, PAPER16] {
        let core = *Blob::parse(blob).expect("valid").payload();
        let body = payload_of(blob);
        let serde = serde_payload(&body).expect("postcard decodes");
        assert_eq!(core, serde);
        // and postcard re-encodes the decoded structs to the same bytes
        assert_eq!(encode_payload(&serde), body);
        assert_eq!(frame(&body), blob);
        assert_eq!(core.linears.len(), LINEARS);
    }
}

#[test]
fn errors_display_what_and_where() {
    let e = BlobError::LinearLength {
        linear: 20,
        found: 3,
        expected: 832,
    };
    assert_eq!(e.to_string(), "head2: 3 bytes, the shape needs 832");
    assert_eq!(
        BlobError::CrcMismatch {
            stored: 1,
            computed: 2
        }
        .to_string(),
        "blob CRC-32 mismatch (stored 0x00000001, computed 0x00000002)"
    );
}
