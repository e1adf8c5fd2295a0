//! formica-fuzz: a seeded, structure-aware mutation fuzzer (no coverage feedback) for the
//! serial frame parser, the weight-blob parser and the C entry points of formica-c.
//!
//! ```text
//! formica-fuzz TARGET --execs N [--seed S] [--corpus DIR]
//!   TARGET frame   frame::parse_header / frame::check / formica_frame_* on mutated frames
//!          blob    formica_blob_extent + formica_init (the core's blob check) on mutated blobs
//!          capi    formica_input_parse + formica_decide or formica_decide_id (the message's
//!                  robot index as the ID) + formica_report_write on mutated tasks messages,
//!                  with the learned model, an ID blob and the fallback, and random
//!                  pointer/length/alignment arguments
//! ```
//! Mutations: bit flips, byte sets to edge values, 32-bit words set to edge floats (NaN, ±∞,
//! 0, subnormals, huge), chunk deletion, duplication and truncation, splicing two corpus
//! entries; then, half of the time, the structure is repaired (lengths and CRC-32s
//! recomputed) so the mutation reaches the checks behind the CRC. Every input must return a
//! status (a panic aborts the run: a crash), and the outputs must satisfy the invariants
//! below. Prints `formica-fuzz TARGET: N executions, 0 crashes, ...`.
#![allow(unsafe_code)] // calls the C entry points, as a C caller would
use std::path::Path;
use std::process::ExitCode;

use formica::frame::{self, FormicaFrameKind};
use formica::*;
use formica_fw_report::checksum::crc32;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

const EDGE_BYTES: [u8; 8] = [0, 1, 0x7f, 0x80, 0xff, 0xfe, 0x40, 0x20];
const EDGE_WORDS: [u32; 12] = [
    0x7fc0_0000, // NaN
    0xffc0_0001, // negative NaN with payload
    0x7f80_0000, // +inf
    0xff80_0000, // -inf
    0,
    0x8000_0000, // -0
    1,           // smallest subnormal
    0x7f7f_ffff, // f32::MAX
    0xbf80_0000, // -1
    0xffff_ffff,
    0x0001_0000,
    0x4000_0000,
];

fn mutate(rng: &mut Rng, data: &mut Vec<u8>, other: &[u8]) {
    for _ in 0..1 + rng.below(4) {
        let n = data.len();
        match rng.below(8) {
            0 if n > 0 => {
                let i = rng.below(n);
                data[i] ^= 1 << rng.below(8);
            }
            1 if n > 0 => {
                let i = rng.below(n);
                data[i] = EDGE_BYTES[rng.below(EDGE_BYTES.len())];
            }
            2 if n >= 4 => {
                let i = rng.below(n / 4) * 4;
                let w = EDGE_WORDS[rng.below(EDGE_WORDS.len())];
                data[i..i + 4].copy_from_slice(&w.to_le_bytes());
            }
            3 if n > 0 => {
                let a = rng.below(n);
                let b = (a + 1 + rng.below(64)).min(n);
                data.drain(a..b);
            }
            4 if n > 0 => {
                let a = rng.below(n);
                let b = (a + 1 + rng.below(64)).min(n);
                let chunk: Vec<u8> = data[a..b].to_vec();
                let at = rng.below(n + 1);
                data.splice(at..at, chunk);
            }
            5 => data.truncate(rng.below(n + 1)),
            6 if !other.is_empty() => {
                let at = rng.below(n + 1);
                let from = rng.below(other.len());
                data.truncate(at);
                data.extend_from_slice(&other[from..]);
            }
            _ if n > 0 => {
                let i = rng.below(n);
                data[i] = rng.next() as u8;
            }
            _ => data.push(rng.next() as u8),
        }
    }
}

/// Recomputes a frame's length field and CRC-32 (when its header is there).
fn repair_frame(d: &mut [u8]) {
    if d.len() < 16 {
        return;
    }
    let len = (d.len() - 16) as u32;
    d[8..12].copy_from_slice(&len.to_le_bytes());
    let body = d.len() - 4;
    let c = crc32(&d[..body]);
    d[body..].copy_from_slice(&c.to_le_bytes());
}

/// Recomputes a tasks message's task count and CRC-32.
fn repair_input(d: &mut Vec<u8>) {
    if d.len() < 48 {
        return;
    }
    let t = (d.len() - 48) / 12;
    d.truncate(48 + 12 * t);
    d[40..44].copy_from_slice(&(t as u32).to_le_bytes());
    let body = d.len() - 4;
    let c = crc32(&d[..body]);
    d[body..].copy_from_slice(&c.to_le_bytes());
}

/// Recomputes a blob's payload CRC-32 when its framing is readable (magic, version varint,
/// length varint): the payload's mutations then reach the content checks.
fn repair_blob(d: &mut [u8]) {
    let varint = |b: &[u8], at: usize| -> Option<(usize, usize)> {
        let mut v = 0usize;
        for i in 0..5 {
            let x = *b.get(at + i)?;
            v |= usize::from(x & 0x7f) << (7 * i);
            if x & 0x80 == 0 {
                return Some((v, at + i + 1));
            }
        }
        None
    };
    let Some((_, at)) = varint(d, 4) else { return };
    let Some((len, at)) = varint(d, at) else {
        return;
    };
    let end = at + len;
    if end + 4 == d.len() {
        let c = crc32(&d[at..end]);
        d[end..].copy_from_slice(&c.to_le_bytes());
    }
}

fn load(dir: &Path) -> Vec<Vec<u8>> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .map(|r| r.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_else(|_| Vec::new());
    v.sort();
    v.iter().filter_map(|p| std::fs::read(p).ok()).collect()
}

fn frame_one(d: &[u8]) {
    let mut kind = 0u8;
    let mut len = 0u32;
    // SAFETY: d and its length; valid out pointers.
    let s = unsafe { formica_frame_header(d.as_ptr(), d.len(), 1 << 16, &mut kind, &mut len) };
    let direct = frame::parse_header(d, 1 << 16);
    assert_eq!(s == FormicaStatus::Ok, direct.is_ok());
    // SAFETY: as above.
    let c = unsafe { formica_frame_check(d.as_ptr(), d.len()) };
    if let Ok((h, p)) = frame::check(d) {
        assert_eq!(c, FormicaStatus::Ok);
        // a checked frame re-encodes to itself
        let mut out = vec![0u8; p.len() + 16];
        let n = frame::write(h.kind, p, &mut out).unwrap_or(0);
        assert_eq!(&out[..n], d);
    } else {
        assert_ne!(c, FormicaStatus::Ok);
    }
    if d.len() >= 12 {
        let mut b = d.to_vec();
        let mut w = 0usize;
        // SAFETY: b and its length.
        let _ = unsafe {
            formica_frame_seal(
                b[4],
                b.as_mut_ptr(),
                b.len(),
                d.len().saturating_sub(16),
                &mut w,
            )
        };
        if w > 0 {
            assert_eq!(
                frame::check(&b[..w]).map(|(h, _)| h.kind).ok(),
                FormicaFrameKind::from_raw(b[4])
            );
        }
    }
}

struct Arena(Vec<u64>);

fn blob_one(d: &[u8], arena: &mut Arena) {
    let mut region = d.to_vec();
    region.extend_from_slice(&[0xff; 32]);
    let mut n = 0usize;
    // SAFETY: the region and its length.
    let e = unsafe { formica_blob_extent(region.as_ptr(), region.len(), &mut n) };
    if e == FormicaStatus::Ok {
        assert!(n <= region.len());
    }
    // SAFETY: the arena (u64-aligned) and the mutated bytes.
    let s = unsafe {
        formica_init(
            arena.0.as_mut_ptr().cast(),
            arena.0.len() * 8,
            64,
            d.as_ptr(),
            d.len(),
        )
    };
    assert!(
        s == FormicaStatus::Ok || s == FormicaStatus::Fallback,
        "{s:?}"
    );
    // SAFETY: the initialised arena.
    let w = unsafe { formica_weights_status(arena.0.as_mut_ptr().cast()) };
    assert_eq!(s == FormicaStatus::Ok, w == FormicaStatus::Ok);
}

fn capi_one(rng: &mut Rng, d: &[u8], arenas: &mut [Arena; 3]) {
    // a 4-aligned copy (and sometimes a misaligned one)
    let mut words = vec![0u32; d.len() / 4 + 2];
    let off = if rng.below(16) == 0 { 1 } else { 0 };
    // SAFETY: words holds d.len() + off bytes.
    unsafe {
        std::ptr::copy_nonoverlapping(
            d.as_ptr(),
            words.as_mut_ptr().cast::<u8>().add(off),
            d.len(),
        )
    };
    let p = words.as_ptr().cast::<u8>().wrapping_add(off);
    let mut hd = FormicaInputHeader {
        robot_index: 0,
        world: FormicaWorld {
            width: 0.0,
            height: 0.0,
            robots: 0,
            eps: 0.0,
        },
        robot: FormicaRobot {
            x: 0.0,
            y: 0.0,
            capacity: 0.0,
        },
        tasks: 0,
    };
    let mut tasks: *const FormicaTask = std::ptr::null();
    // SAFETY: p points to d.len() bytes of words.
    let s = unsafe { formica_input_parse(p, d.len(), &mut hd, &mut tasks) };
    if s != FormicaStatus::Ok {
        return;
    }
    let n = hd.tasks;
    let arena = &mut arenas[rng.below(3)];
    let cap = 64u32;
    // formica_decide_id's scratch (17 bytes a task) holds formica_decide's (10)
    let mut scratch = vec![0u64; 17 * cap as usize / 8 + 2];
    let with_id = rng.below(2) == 0;
    let mut chosen = vec![0xffffu16; cap as usize];
    let mut bids = vec![0f32; cap as usize];
    let mut hs = vec![0f32; cap as usize];
    let mut count = 0xdead_beefu32;
    // random argument faults: short buffers, NULLs
    let scratch_len = if rng.below(16) == 0 {
        rng.below(1200)
    } else {
        scratch.len() * 8
    };
    let chosen_len = if rng.below(16) == 0 {
        rng.below(70) as u32
    } else {
        cap
    };
    let hp = if rng.below(4) == 0 {
        std::ptr::null_mut()
    } else {
        hs.as_mut_ptr()
    };
    // SAFETY: every buffer is ours, of at least the length given.
    let s = unsafe {
        if with_id {
            // the message's robot index as the ID (mutated: often ≥ N)
            formica_decide_id(
                arena.0.as_mut_ptr().cast(),
                &hd.world,
                &hd.robot,
                hd.robot_index,
                tasks,
                n,
                scratch.as_mut_ptr().cast(),
                scratch_len,
                chosen.as_mut_ptr(),
                chosen_len,
                &mut count,
                bids.as_mut_ptr(),
                hp,
                cap,
            )
        } else {
            formica_decide(
                arena.0.as_mut_ptr().cast(),
                &hd.world,
                &hd.robot,
                tasks,
                n,
                scratch.as_mut_ptr().cast(),
                scratch_len,
                chosen.as_mut_ptr(),
                chosen_len,
                &mut count,
                bids.as_mut_ptr(),
                hp,
                cap,
            )
        }
    };
    if formica_status_is_ok(s as u32) == 1 {
        // invariants: distinct indices below n, the chosen bids fit the capacity
        assert!(count <= n);
        let c = &chosen[..count as usize];
        let mut seen = std::collections::HashSet::new();
        let mut load = 0f64;
        for &j in c {
            assert!(u32::from(j) < n && seen.insert(j));
            load += f64::from(bids[j as usize]);
        }
        assert!(
            load <= f64::from(hd.robot.capacity) * (1.0 + 1e-6),
            "load {load}"
        );
        let mut text = vec![0u8; 1024];
        let mut w = 0usize;
        // SAFETY: as above.
        let r = unsafe {
            formica_report_write(
                arena.0.as_mut_ptr().cast(),
                &hd,
                chosen.as_ptr(),
                count,
                bids.as_ptr(),
                hs.as_ptr(),
                n,
                text.as_mut_ptr().cast(),
                text.len(),
                &mut w,
            )
        };
        assert!(r == FormicaStatus::Ok || r == FormicaStatus::BufferTooSmall);
    } else {
        assert_eq!(count, 0xdead_beef, "a refused decision wrote its count");
        let mut text = vec![0u8; 256];
        let mut w = 0usize;
        // SAFETY: as above.
        let r = unsafe {
            formica_status_write(
                arena.0.as_mut_ptr().cast(),
                s as u32,
                text.as_mut_ptr().cast(),
                text.len(),
                &mut w,
            )
        };
        assert!(r == FormicaStatus::Ok || r == FormicaStatus::BufferTooSmall);
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .cloned()
    };
    let Some(target) = args.first().cloned() else {
        eprintln!("usage: formica-fuzz frame|blob|capi --execs N [--seed S] [--corpus DIR]");
        return ExitCode::from(2);
    };
    let execs: u64 = get("--execs")
        .and_then(|s| s.parse().ok())
        .unwrap_or(100_000);
    let seed: u64 = get("--seed").and_then(|s| s.parse().ok()).unwrap_or(1);
    let here = Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = get("--corpus").map_or_else(|| here.join("corpus").join(&target), Into::into);
    let corpus = load(&dir);
    if corpus.is_empty() {
        eprintln!("formica-fuzz: empty corpus {}", dir.display());
        return ExitCode::from(2);
    }
    let mut rng = Rng(seed);
    let mut sizes = FormicaSizes::default();
    // SAFETY: a valid out pointer.
    unsafe { formica_sizes(64, &mut sizes) };
    let words = sizes.arena_bytes.div_ceil(8);
    let mut arenas = [
        Arena(vec![0; words]),
        Arena(vec![0; words]),
        Arena(vec![0; words]),
    ];
    if target == "capi" {
        let blob =
            std::fs::read(here.join("../firmware/inputs/robot-w8a8.fmw")).unwrap_or_default();
        let leaked: &'static [u8] = Box::leak(blob.into_boxed_slice());
        let id_blob =
            std::fs::read(here.join("../firmware/inputs/id-w8a8.fmw")).unwrap_or_default();
        let id_leaked: &'static [u8] = Box::leak(id_blob.into_boxed_slice());
        // SAFETY: arenas and a blob that lives for the whole run.
        unsafe {
            formica_init(
                arenas[0].0.as_mut_ptr().cast(),
                words * 8,
                64,
                leaked.as_ptr(),
                leaked.len(),
            );
            formica_init(
                arenas[1].0.as_mut_ptr().cast(),
                words * 8,
                64,
                std::ptr::null(),
                0,
            );
            formica_init(
                arenas[2].0.as_mut_ptr().cast(),
                words * 8,
                64,
                id_leaked.as_ptr(),
                id_leaked.len(),
            );
        }
    }
    let t0 = std::time::Instant::now();
    let mut ok_statuses = 0u64;
    for i in 0..execs {
        if i > 0 && i % 1_000_000 == 0 {
            println!(
                "formica-fuzz {target}: {i} executions, 0 crashes so far, {:.0} s",
                t0.elapsed().as_secs_f64()
            );
        }
        let a = &corpus[rng.below(corpus.len())];
        let b = &corpus[rng.below(corpus.len())];
        let mut d = a.clone();
        if i % 8 != 0 {
            mutate(&mut rng, &mut d, b);
        }
        let repair = rng.below(2) == 0;
        match target.as_str() {
            "frame" => {
                if repair {
                    repair_frame(&mut d);
                }
                frame_one(&d);
                if frame::check(&d).is_ok() {
                    ok_statuses += 1;
                }
            }
            "blob" => {
                if repair {
                    repair_blob(&mut d);
                }
                let mut a0 = Arena(std::mem::take(&mut arenas[0].0));
                blob_one(&d, &mut a0);
                // SAFETY: the arena just initialised.
                if unsafe { formica_weights_status(a0.0.as_mut_ptr().cast()) } == FormicaStatus::Ok
                {
                    ok_statuses += 1;
                }
                arenas[0] = a0;
            }
            "capi" => {
                if repair {
                    repair_input(&mut d);
                }
                capi_one(&mut rng, &d, &mut arenas);
                ok_statuses += 1;
            }
            _ => {
                eprintln!("unknown target {target}");
                return ExitCode::from(2);
            }
        }
    }
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "formica-fuzz {target}: {execs} executions, 0 crashes, {ok_statuses} accepted inputs, seed {seed}, {:.1} s ({:.0} exec/s)",
        secs,
        execs as f64 / secs.max(1e-9)
    );
    ExitCode::SUCCESS
}
