//! Property test of the blob border (docs/weights-format.md): 110 000 random and mutated
//! blobs go through `Blob::parse` without a panic, each refused one with a typed error, and
//! every accepted one then runs a whole prepare and density pass without a panic.
//!
//! Inputs, from a seeded SplitMix64 stream (so a failure repeats):
//! - 30 000 random byte strings (0–3 000 bytes);
//! - 20 000 random strings behind a valid magic and version;
//! - 30 000 mutations of the tiny sample blob (bit flips, byte overwrites, insertions,
//!   deletions, truncations, extensions), CRC left as it is;
//! - 30 000 mutations of its payload re-framed with a correct CRC, so the decoder and the
//!   content checks see them; most accepted ones have altered weights, biases, multipliers or
//!   scales and are run on a 64-task scenario.
//!
//! Runs in about a second in release.

use formica_core::blob::{Blob, BlobError};
use formica_core::quant::QuantModel;
use formica_core::{DensitySource, Scenario, Task, World};
use formica_host::export::{frame, serde_payload_bytes};

const TINY: &[u8] = include_bytes!("../golden/tiny-w8a8.fmw");

struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| self.next() as u8).collect()
    }
}

fn mutate(r: &mut SplitMix, base: &[u8]) -> Vec<u8> {
    let mut b = base.to_vec();
    for _ in 0..1 + r.below(4) {
        let at = r.below(b.len().max(1));
        match r.below(6) {
            0 if !b.is_empty() => b[at] ^= 1 << r.below(8),
            1 if !b.is_empty() => b[at] = r.next() as u8,
            2 => b.insert(at.min(b.len()), r.next() as u8),
            3 if !b.is_empty() => {
                b.remove(at);
            }
            4 => b.truncate(at),
            _ => {
                let n = r.below(16);
                let extra = r.bytes(n);
                b.extend(extra);
            }
        }
    }
    b
}

fn tasks() -> Vec<Task> {
    (0..64)
        .map(|i| Task {
            x: (i * 37 % 300) as f32,
            y: (i * 53 % 200) as f32,
            reward: 6.0 + (i % 7) as f32 * 3.0,
        })
        .collect()
}

/// Parses; an accepted blob must also run.
fn check(bytes: &[u8], scn: &Scenario<'_>) -> Result<(), BlobError> {
    let blob = Blob::parse(bytes)?;
    // every accepted blob runs: the tiny shape here (others are refused by `new`)
    if let Ok(mut m) = QuantModel::<i8, 4, 2, 2, 4, 4>::from_bytes(bytes) {
        m.prepare(scn).expect("prepare is infallible");
        let mut d = [0.0f32; 64];
        for j in [0, 31, 63] {
            m.density(scn, j, &mut d);
            let s: f32 = d.iter().sum();
            assert!(d.iter().all(|v| v.is_finite() && *v >= 0.0), "{d:?}");
            assert!((s - 1.0).abs() < 0.01 || s == 0.0, "masses sum to {s}");
        }
    }
    let _ = blob.crc();
    Ok(())
}

#[test]
fn a_hundred_thousand_random_blobs_never_panic() {
    let t = tasks();
    let world = World {
        width: 300.0,
        height: 200.0,
        robots: 16,
        eps: 0.5,
    };
    let scn = Scenario::new(&t, world).expect("scenario");
    let mut r = SplitMix(0x5EED_F00D);
    let body = serde_payload_bytes(TINY).expect("payload").to_vec();
    let (mut refused, mut accepted, mut deep_accepted) = (0usize, 0usize, 0usize);
    let mut count = 0usize;
    let mut run = |bytes: &[u8], deep: bool| {
        count += 1;
        match check(bytes, &scn) {
            Ok(()) => {
                accepted += 1;
                deep_accepted += usize::from(deep);
            }
            Err(e) => {
                // every refusal is a typed error with a message
                assert!(!e.to_string().is_empty());
                refused += 1;
            }
        }
    };
    for _ in 0..30_000 {
        let n = r.below(3000);
        let b = r.bytes(n);
        run(&b, false);
    }
    for _ in 0..20_000 {
        let n = r.below(3000);
        let mut b = b"FMWQ\x01".to_vec();
        b.extend(r.bytes(n));
        run(&b, false);
    }
    for _ in 0..30_000 {
        let b = mutate(&mut r, TINY);
        run(&b, false);
    }
    for _ in 0..30_000 {
        let b = frame(&mutate(&mut r, &body));
        run(&b, true);
    }
    assert_eq!(count, 110_000);
    assert_eq!(refused + accepted, count);
    // the deep mutations reach the content checks and beyond: many are accepted and run
    assert!(
        deep_accepted > 1000,
        "{deep_accepted} accepted deep mutations"
    );
    // and the unprotected ones are nearly all refused (a mutation can cancel out)
    assert!(accepted - deep_accepted < 100, "{accepted} accepted");
}
