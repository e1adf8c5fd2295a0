//! `fmc`: host tool of the C interface (firmware-c/run.sh and ci.sh; docs/integration.md).
//!
//! ```text
//! fmc stream OUT ITEM...        writes a task stream (frames) for a robot's UART; ITEM is
//!     tasks=FILE                  a tasks frame around the tasks message FILE (FMFI v1)
//!     tasks-badcrc=FILE           the same with the frame's CRC-32 broken
//!     nan=FILE:J                  FILE with task J's reward NaN (message CRC recomputed)
//!     garbage=N                   N bytes of 0x55 (no frame)
//!     too-long=N                  a tasks frame header declaring N payload bytes, then N + 4
//!     unknown-kind                a well-formed frame of kind 0x7f
//!     end                         the END frame
//! fmc decode FILE               prints the payloads of the frames a robot sent, in order
//! fmc host --weights W|- --tasks STREAM --capacity N [--ids]
//!                               the reference: runs the C firmware's loop (firmware-c/src/
//!                               main.c) on the host through the C entry points and prints
//!                               what `decode` prints of the robot's output, less `#` lines
//!                               (--ids: the `ids` image's loop, formica_decide_id with the
//!                               message's robot index as the ID)
//! fmc feed --socket PATH --tasks STREAM --out FILE
//!                               connects to QEMU's UART socket, waits for the robot's ready
//!                               frame, sends STREAM, stores what comes back until QEMU exits
//! ```
#![allow(unsafe_code)] // calls the C entry points, as a C caller would
use std::io::{Read, Write};
use std::os::unix::net::UnixStream;
use std::path::Path;
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context as _, Result};
use formica::frame::{self, FormicaFrameKind};
use formica::*;

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fmc: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (cmd, rest) = args
        .split_first()
        .ok_or_else(|| anyhow!("usage: fmc stream|decode|host|feed ..."))?;
    match cmd.as_str() {
        "stream" => {
            let (out, items) = rest
                .split_first()
                .ok_or_else(|| anyhow!("fmc stream OUT ITEM..."))?;
            let mut bytes = Vec::new();
            for it in items {
                bytes.extend(item(it)?);
            }
            std::fs::write(out, bytes).with_context(|| format!("writing {out}"))
        }
        "decode" => {
            let path = rest.first().ok_or_else(|| anyhow!("fmc decode FILE"))?;
            let bytes = std::fs::read(path).with_context(|| format!("reading {path}"))?;
            print!("{}", decode(&bytes));
            Ok(())
        }
        "host" => {
            let weights = opt(rest, "--weights")?;
            let tasks = std::fs::read(opt(rest, "--tasks")?)?;
            let cap: u32 = opt(rest, "--capacity")?.parse()?;
            let ids = rest.iter().any(|a| a == "--ids");
            let blob = if weights == "-" {
                Vec::new()
            } else {
                std::fs::read(&weights).with_context(|| format!("reading {weights}"))?
            };
            let out = host(&blob, &tasks, cap, ids)?;
            let text = decode(&out);
            for line in text.lines().filter(|l| !l.starts_with('#')) {
                println!("{line}");
            }
            Ok(())
        }
        "feed" => feed(
            &opt(rest, "--socket")?,
            &std::fs::read(opt(rest, "--tasks")?)?,
            &opt(rest, "--out")?,
        ),
        _ => bail!("unknown command {cmd}"),
    }
}

fn opt(args: &[String], name: &str) -> Result<String> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .cloned()
        .ok_or_else(|| anyhow!("missing {name}"))
}

fn frame_of(kind: FormicaFrameKind, payload: &[u8]) -> Result<Vec<u8>> {
    let mut out = vec![0u8; payload.len() + 16];
    let n = frame::write(kind, payload, &mut out).map_err(|s| anyhow!("{}", s.name()))?;
    out.truncate(n);
    Ok(out)
}

fn item(it: &str) -> Result<Vec<u8>> {
    let (k, v) = it.split_once('=').unwrap_or((it, ""));
    Ok(match k {
        "tasks" => frame_of(FormicaFrameKind::Tasks, &std::fs::read(v)?)?,
        "tasks-badcrc" => {
            let mut f = frame_of(FormicaFrameKind::Tasks, &std::fs::read(v)?)?;
            if let Some(b) = f.last_mut() {
                *b ^= 0x01;
            }
            f
        }
        "nan" => {
            let (path, j) = v.rsplit_once(':').ok_or_else(|| anyhow!("nan=FILE:J"))?;
            let j: usize = j.parse()?;
            let mut m = std::fs::read(path)?;
            let at = 44 + 12 * j + 8;
            m.get_mut(at..at + 4)
                .ok_or_else(|| anyhow!("task {j} is not in {path}"))?
                .copy_from_slice(&f32::NAN.to_bits().to_le_bytes());
            let body = m.len() - 4;
            let crc = formica_fw_report::checksum::crc32(&m[..body]);
            m[body..].copy_from_slice(&crc.to_le_bytes());
            frame_of(FormicaFrameKind::Tasks, &m)?
        }
        "garbage" => vec![0x55; v.parse()?],
        "too-long" => {
            let n: usize = v.parse()?;
            let mut f = frame_of(FormicaFrameKind::Tasks, &[])?;
            f.truncate(12);
            f[8..12].copy_from_slice(&(n as u32).to_le_bytes());
            f.extend(std::iter::repeat_n(0xAAu8, n + 4));
            f
        }
        "unknown-kind" => {
            let mut f = frame_of(FormicaFrameKind::End, b"??")?;
            f[4] = 0x7f;
            let body = f.len() - 4;
            let crc = formica_fw_report::checksum::crc32(&f[..body]);
            f[body..].copy_from_slice(&crc.to_le_bytes());
            f
        }
        "end" => frame_of(FormicaFrameKind::End, &[])?,
        _ => bail!("unknown stream item {it}"),
    })
}

/// The payload texts of the frames in `bytes`, in order; bytes that are no frame are counted.
fn decode(bytes: &[u8]) -> String {
    let mut out = String::new();
    let mut at = 0;
    let mut junk = 0usize;
    while at < bytes.len() {
        let rest = &bytes[at..];
        if let Ok(h) = frame::parse_header(rest, u32::MAX) {
            let total = 16 + h.len as usize;
            if let Some(Ok((_, p))) = rest.get(..total).map(frame::check) {
                if junk > 0 {
                    out.push_str(&format!("# undecodable {junk} bytes\n"));
                    junk = 0;
                }
                out.push_str(&String::from_utf8_lossy(p));
                at += total;
                continue;
            }
        }
        junk += 1;
        at += 1;
    }
    if junk > 0 {
        out.push_str(&format!("# undecodable {junk} bytes\n"));
    }
    out
}

/// A robot on the host: firmware-c/src/main.c's loop over the C entry points.
struct HostRobot {
    arena: Vec<u64>,
    scratch: Vec<u64>,
    /// The `ids` image: `formica_decide_id`, the robot index as the ID.
    ids: bool,
    chosen: [Vec<u16>; 2],
    current: usize,
    previous: Option<usize>,
    previous_count: u32,
    bids: Vec<f32>,
    hs: Vec<f32>,
    cap: u32,
    out: Vec<u8>,
}

impl HostRobot {
    fn send(&mut self, kind: FormicaFrameKind, text: &[u8]) -> Result<()> {
        let f = frame_of(kind, text)?;
        self.out.extend(f);
        Ok(())
    }

    fn status_text(&mut self, s: FormicaStatus) -> Vec<u8> {
        let mut buf = vec![0u8; 1024];
        let mut n = 0usize;
        // SAFETY: the arena, an initialised one; the buffer and its length.
        let st = unsafe {
            formica_status_write(
                self.arena.as_mut_ptr().cast(),
                s as u32,
                buf.as_mut_ptr().cast(),
                buf.len(),
                &mut n,
            )
        };
        buf.truncate(if st == FormicaStatus::Ok { n } else { 0 });
        buf
    }

    fn refuse(&mut self, s: FormicaStatus) -> Result<()> {
        let mut t = self.status_text(s);
        match self.previous {
            Some(p) => {
                let c = &self.chosen[p][..self.previous_count as usize];
                t.extend(format!("kept chosen {}:", c.len()).bytes());
                for j in c {
                    t.extend(format!(" {j}").bytes());
                }
                t.push(b'\n');
            }
            None => t.extend(b"kept none\n"),
        }
        self.send(FormicaFrameKind::Status, &t)
    }

    fn on_tasks(&mut self, payload: &[u8]) -> Result<()> {
        // a 4-aligned copy, as the firmware's frame buffer
        let mut words = vec![0u32; payload.len().div_ceil(4)];
        // SAFETY: words holds at least payload.len() bytes.
        unsafe {
            std::ptr::copy_nonoverlapping(
                payload.as_ptr(),
                words.as_mut_ptr().cast(),
                payload.len(),
            )
        };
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
        // SAFETY: the copy of the payload and its length; valid out pointers.
        let s = unsafe {
            formica_input_parse(words.as_ptr().cast(), payload.len(), &mut hd, &mut tasks)
        };
        if s != FormicaStatus::Ok {
            return self.refuse(s);
        }
        let next = 1 - self.current;
        let mut count = 0u32;
        let cap = self.cap;
        // SAFETY: every buffer is the robot's own, of the lengths given.
        let s = unsafe {
            if self.ids {
                formica_decide_id(
                    self.arena.as_mut_ptr().cast(),
                    &hd.world,
                    &hd.robot,
                    hd.robot_index,
                    tasks,
                    hd.tasks,
                    self.scratch.as_mut_ptr().cast(),
                    self.scratch.len() * 8,
                    self.chosen[next].as_mut_ptr(),
                    cap,
                    &mut count,
                    self.bids.as_mut_ptr(),
                    self.hs.as_mut_ptr(),
                    cap,
                )
            } else {
                formica_decide(
                    self.arena.as_mut_ptr().cast(),
                    &hd.world,
                    &hd.robot,
                    tasks,
                    hd.tasks,
                    self.scratch.as_mut_ptr().cast(),
                    self.scratch.len() * 8,
                    self.chosen[next].as_mut_ptr(),
                    cap,
                    &mut count,
                    self.bids.as_mut_ptr(),
                    self.hs.as_mut_ptr(),
                    cap,
                )
            }
        };
        if formica_status_is_ok(s as u32) == 0 {
            return self.refuse(s);
        }
        self.current = next;
        self.previous = Some(next);
        self.previous_count = count;
        let mut text = vec![0u8; 256 + 6 * cap as usize];
        let mut n = 0usize;
        // SAFETY: as above.
        let s = unsafe {
            formica_report_write(
                self.arena.as_mut_ptr().cast(),
                &hd,
                self.chosen[next].as_ptr(),
                count,
                self.bids.as_ptr(),
                self.hs.as_ptr(),
                hd.tasks,
                text.as_mut_ptr().cast(),
                text.len(),
                &mut n,
            )
        };
        if s == FormicaStatus::Ok {
            text.truncate(n);
            self.send(FormicaFrameKind::Report, &text)?;
        }
        Ok(())
    }
}

/// Runs the firmware's loop over `stream` (ends at END or at the end of the bytes) and returns
/// the bytes the robot sent.
fn host(blob: &[u8], stream: &[u8], cap: u32, ids: bool) -> Result<Vec<u8>> {
    let mut sizes = FormicaSizes::default();
    // SAFETY: a valid out pointer.
    let s = unsafe {
        if ids {
            formica_id_sizes(cap, &mut sizes)
        } else {
            formica_sizes(cap, &mut sizes)
        }
    };
    if s != FormicaStatus::Ok {
        bail!("capacity {cap} refused");
    }
    let mut r = HostRobot {
        arena: vec![0u64; sizes.arena_bytes.div_ceil(8)],
        scratch: vec![0u64; sizes.scratch_bytes.div_ceil(8)],
        ids,
        chosen: [vec![0u16; cap as usize], vec![0u16; cap as usize]],
        current: 0,
        previous: None,
        previous_count: 0,
        bids: vec![0.0; cap as usize],
        hs: vec![0.0; cap as usize],
        cap,
        out: Vec::new(),
    };
    // the firmware's region: the blob, then erased flash
    let mut region = blob.to_vec();
    region.resize(blob.len() + 64, 0xFF);
    let mut blob_len = 0usize;
    // SAFETY: the region and its length.
    let ext = unsafe { formica_blob_extent(region.as_ptr(), region.len(), &mut blob_len) };
    let ok = ext == FormicaStatus::Ok;
    // SAFETY: the arena of formica_sizes' bytes (u64-aligned), the region.
    let s = unsafe {
        formica_init(
            r.arena.as_mut_ptr().cast(),
            r.arena.len() * 8,
            cap,
            if ok {
                region.as_ptr()
            } else {
                std::ptr::null()
            },
            if ok { blob_len } else { 0 },
        )
    };
    if formica_status_is_ok(s as u32) == 0 {
        bail!("init refused");
    }
    let max_payload = 48 + 12 * cap;
    let mut at = 0usize;
    let take = |at: &mut usize, n: usize| -> Option<&[u8]> {
        let s = stream.get(*at..*at + n)?;
        *at += n;
        Some(s)
    };
    while let Some(h) = take(&mut at, 12) {
        let mut hdr = h.to_vec();
        let mut parsed = frame::parse_header(&hdr, max_payload);
        if let Err((FormicaStatus::FrameBadMagic | FormicaStatus::FrameReservedNotZero, _)) = parsed
        {
            r.refuse(parsed.err().map_or(FormicaStatus::FrameBadMagic, |e| e.0))?;
            loop {
                let Some(b) = take(&mut at, 1) else {
                    return Ok(r.out);
                };
                hdr.remove(0);
                hdr.push(b[0]);
                if hdr[..4] == frame::MAGIC {
                    break;
                }
            }
            parsed = frame::parse_header(&hdr, max_payload);
        }
        let h = match parsed {
            Ok(h) => h,
            Err((s @ (FormicaStatus::FrameTooLong | FormicaStatus::FrameUnknownKind), len)) => {
                r.refuse(s)?;
                if take(&mut at, len as usize + 4).is_none() {
                    break;
                }
                continue;
            }
            Err((s, _)) => {
                r.refuse(s)?;
                continue;
            }
        };
        let Some(rest) = take(&mut at, h.len as usize + 4) else {
            break;
        };
        let mut whole = hdr.clone();
        whole.extend_from_slice(rest);
        let payload = match frame::check(&whole) {
            Ok((_, p)) => p.to_vec(),
            Err(s) => {
                r.refuse(s)?;
                continue;
            }
        };
        match h.kind {
            FormicaFrameKind::End => break,
            FormicaFrameKind::Tasks => r.on_tasks(&payload)?,
            _ => r.refuse(FormicaStatus::FrameUnknownKind)?,
        }
    }
    Ok(r.out)
}

/// `fmc feed`: see the module header.
fn feed(socket: &str, stream: &[u8], out: &str) -> Result<()> {
    let t0 = Instant::now();
    let mut s = loop {
        if Path::new(socket).exists() {
            if let Ok(s) = UnixStream::connect(socket) {
                break s;
            }
        }
        if t0.elapsed() > Duration::from_secs(20) {
            bail!("no QEMU socket at {socket}");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    s.set_read_timeout(Some(Duration::from_secs(120)))?;
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    // the ready frame ("# ready ..."): the UART is enabled, bytes sent now are not dropped
    while !decode(&got).contains("# ready") {
        let n = s
            .read(&mut buf)
            .context("waiting for the robot's ready frame")?;
        if n == 0 {
            bail!("QEMU closed the UART before the robot was ready");
        }
        got.extend_from_slice(&buf[..n]);
    }
    let mut w = s.try_clone()?;
    let data = stream.to_vec();
    let writer = std::thread::spawn(move || w.write_all(&data));
    loop {
        match s.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => got.extend_from_slice(&buf[..n]),
            Err(e) => return Err(e).context("reading the robot's output"),
        }
    }
    let _ = writer.join();
    std::fs::write(out, &got)?;
    Ok(())
}
