//! The serial frame: how task messages reach a robot over a byte stream (a USART) and how its
//! reports leave it, shared by formica-c (the C interface, `formica_frame_*`) and the Rust
//! image (`firmware/`). docs/integration.md, "The frame format", is the normative table.
//!
//! Little-endian, no padding, `16 + L` bytes:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `FMFR` |
//! | 4 | 1 | kind ([`Kind`]) |
//! | 5 | 3 | reserved, 0 |
//! | 8 | 4 | payload length L (u32) |
//! | 12 | L | payload |
//! | 12 + L | 4 | CRC-32 ([`crate::crc::crc32`], IEEE/zlib) of bytes 0 … 11 + L |
//!
//! A receiver reads the 12-byte header, checks it ([`parse_header`]: magic, reserved bytes,
//! kind, `L` against what it can hold), then reads `L + 4` more bytes and checks the CRC
//! ([`check`]). A refused header whose length is still plausible lets the receiver skip the
//! frame; after a bad magic it scans for the next `FMFR`.

use core::fmt;

use crate::crc::crc32;

/// The frame magic.
pub const MAGIC: [u8; 4] = *b"FMFR";
/// Header bytes before the payload.
pub const HEADER_LEN: usize = 12;
/// CRC bytes after the payload.
pub const CRC_LEN: usize = 4;

/// What a frame carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u8)]
pub enum Kind {
    /// To the robot: one tasks message (the input format of docs/firmware.md, `FMFI` v1).
    Tasks = 1,
    /// To the robot: no more messages (the QEMU images then print their figures and exit).
    End = 2,
    /// From the robot: a decision report (the report text of docs/firmware.md).
    Report = 0x81,
    /// From the robot: a refused message (the previous decision stands).
    Status = 0x82,
    /// From the robot: measurement lines (`# key value`).
    Info = 0x83,
}

impl Kind {
    /// The kind for a raw byte.
    pub const fn from_raw(b: u8) -> Option<Self> {
        Some(match b {
            1 => Self::Tasks,
            2 => Self::End,
            0x81 => Self::Report,
            0x82 => Self::Status,
            0x83 => Self::Info,
            _ => return None,
        })
    }
}

/// A checked header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    /// The kind.
    pub kind: Kind,
    /// Payload length L.
    pub len: u32,
}

/// Why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum FrameError {
    /// Fewer bytes than the header, or than the header's length calls for.
    Truncated,
    /// The first four bytes are not `FMFR`.
    BadMagic,
    /// A reserved header byte is not zero.
    ReservedNotZero,
    /// An unknown kind byte.
    UnknownKind,
    /// A payload longer than the receiver holds.
    TooLong,
    /// The CRC-32 does not match.
    CrcMismatch,
    /// The output buffer is too small for the frame.
    BufferTooSmall,
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FrameError::Truncated => "frame truncated",
            FrameError::BadMagic => "not a frame (bad magic)",
            FrameError::ReservedNotZero => "frame reserved bytes are not zero",
            FrameError::UnknownKind => "unknown frame kind",
            FrameError::TooLong => "frame payload longer than this receiver holds",
            FrameError::CrcMismatch => "frame CRC-32 mismatch",
            FrameError::BufferTooSmall => "buffer too small for the frame",
        })
    }
}

/// Little-endian u32 at `at` (0 past the end).
pub fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    put(&mut w, 0, b.get(at..).unwrap_or_default());
    u32::from_le_bytes(w)
}

/// Copies `src` into `dst` from `at` on, as far as both go (no length panics).
pub fn put(dst: &mut [u8], at: usize, src: &[u8]) {
    for (d, s) in dst.iter_mut().skip(at).zip(src) {
        *d = *s;
    }
}

/// Checks a frame header (its first [`HEADER_LEN`] bytes) against a receiver that holds at
/// most `max_payload` payload bytes. On [`FrameError::TooLong`] and
/// [`FrameError::UnknownKind`] the header is otherwise well formed and its length is
/// returned with the error, so the receiver can skip `L + 4` bytes.
///
/// # Errors
/// `Truncated`, `BadMagic`, `ReservedNotZero`, `UnknownKind`, `TooLong`, in that order.
///
/// ```
/// use formica_core::frame::{parse_header, write, FrameError, Kind};
/// let mut buf = [0u8; 19];
/// let n = write(Kind::Tasks, b"abc", &mut buf).unwrap();
/// assert_eq!(parse_header(&buf[..n], 3).unwrap().len, 3);
/// assert_eq!(parse_header(&buf[..n], 2), Err((FrameError::TooLong, 3)));
/// ```
pub fn parse_header(bytes: &[u8], max_payload: u32) -> Result<Header, (FrameError, u32)> {
    if bytes.len() < HEADER_LEN {
        return Err((FrameError::Truncated, 0));
    }
    if bytes.get(..4) != Some(&MAGIC[..]) {
        return Err((FrameError::BadMagic, 0));
    }
    if bytes.get(5..8) != Some(&[0u8; 3][..]) {
        return Err((FrameError::ReservedNotZero, 0));
    }
    let len = u32_at(bytes, 8);
    let Some(kind) = bytes.get(4).copied().and_then(Kind::from_raw) else {
        return Err((FrameError::UnknownKind, len));
    };
    if len > max_payload {
        return Err((FrameError::TooLong, len));
    }
    Ok(Header { kind, len })
}

/// Checks a whole frame (`HEADER_LEN + L + CRC_LEN` bytes, nothing after) and returns its
/// header and payload.
///
/// # Errors
/// Those of [`parse_header`] (with `max_payload` = `u32::MAX`), `Truncated` when the length
/// is not exactly what the header calls for, `CrcMismatch`.
pub fn check(bytes: &[u8]) -> Result<(Header, &[u8]), FrameError> {
    let h = parse_header(bytes, u32::MAX).map_err(|(s, _)| s)?;
    let body = usize::try_from(h.len)
        .ok()
        .and_then(|l| l.checked_add(HEADER_LEN))
        .ok_or(FrameError::TooLong)?;
    if body.checked_add(CRC_LEN) != Some(bytes.len()) {
        return Err(FrameError::Truncated);
    }
    let stored = u32_at(bytes, body);
    let computed = crc32(bytes.get(..body).unwrap_or_default());
    if stored != computed {
        return Err(FrameError::CrcMismatch);
    }
    Ok((h, bytes.get(HEADER_LEN..body).unwrap_or_default()))
}

/// Bytes a frame with an `len`-byte payload takes, or `None` on overflow.
pub fn encoded_len(len: usize) -> Option<usize> {
    len.checked_add(HEADER_LEN + CRC_LEN)
}

/// Writes a frame of `kind` around `payload` into `out`; returns the bytes written.
///
/// # Errors
/// `BufferTooSmall` if `out` is shorter than [`encoded_len`], `TooLong` for a payload above
/// `u32::MAX` bytes.
pub fn write(kind: Kind, payload: &[u8], out: &mut [u8]) -> Result<usize, FrameError> {
    let total = encoded_len(payload.len()).ok_or(FrameError::TooLong)?;
    let dst = out.get_mut(..total).ok_or(FrameError::BufferTooSmall)?;
    put(dst, HEADER_LEN, payload);
    seal(kind, dst, payload.len())
}

/// Seals a frame whose payload is already in place at `buf[12 .. 12 + len]`: writes the
/// header before it and the CRC after it (no copy); returns the frame's length.
///
/// # Errors
/// `BufferTooSmall` if `buf` is shorter than [`encoded_len`]`(len)`, `TooLong` for a payload
/// above `u32::MAX` bytes.
pub fn seal(kind: Kind, buf: &mut [u8], len: usize) -> Result<usize, FrameError> {
    let l = u32::try_from(len).map_err(|_| FrameError::TooLong)?;
    let total = encoded_len(len).ok_or(FrameError::TooLong)?;
    let dst = buf.get_mut(..total).ok_or(FrameError::BufferTooSmall)?;
    let mut head = [0u8; HEADER_LEN];
    put(&mut head, 0, &MAGIC);
    put(&mut head, 4, &[kind as u8]);
    put(&mut head, 8, &l.to_le_bytes());
    put(dst, 0, &head);
    let body = total - CRC_LEN;
    let c = crc32(dst.get(..body).unwrap_or_default());
    put(dst, body, &c.to_le_bytes());
    Ok(total)
}

/// Sends a frame of `kind` whose payload `text` writes, to `sink`, without a payload buffer:
/// `text` runs twice, once to count its bytes (the header's length), once to send them as
/// the CRC is formed. `text` must write the same bytes both times.
///
/// # Errors
/// `text`'s error (nothing sent after it), or [`fmt::Error`] for a payload above `u32::MAX`
/// bytes (nothing sent).
///
/// ```
/// use formica_core::frame::{check, send_text, Kind};
/// let mut out = [0u8; 32];
/// let mut n = 0;
/// send_text(Kind::Info, |w| writeln!(w, "# x {}", 7), |b| {
///     out[n..n + b.len()].copy_from_slice(b);
///     n += b.len();
/// })
/// .unwrap();
/// assert_eq!(check(&out[..n]).unwrap().1, b"# x 7\n");
/// ```
pub fn send_text(
    kind: Kind,
    text: impl Fn(&mut dyn fmt::Write) -> fmt::Result,
    mut sink: impl FnMut(&[u8]),
) -> fmt::Result {
    struct Count(usize);
    impl fmt::Write for Count {
        fn write_str(&mut self, s: &str) -> fmt::Result {
            self.0 = self.0.saturating_add(s.len());
            Ok(())
        }
    }
    struct Send<'s, S: FnMut(&[u8])> {
        crc: u32,
        sink: &'s mut S,
    }
    impl<S: FnMut(&[u8])> fmt::Write for Send<'_, S> {
        fn write_str(&mut self, s: &str) -> fmt::Result {
            self.crc = crate::crc::crc32_update(self.crc, s.as_bytes());
            (self.sink)(s.as_bytes());
            Ok(())
        }
    }
    let mut count = Count(0);
    text(&mut count)?;
    let len = u32::try_from(count.0).map_err(|_| fmt::Error)?;
    let mut head = [0u8; HEADER_LEN];
    put(&mut head, 0, &MAGIC);
    put(&mut head, 4, &[kind as u8]);
    put(&mut head, 8, &len.to_le_bytes());
    sink(&head);
    let mut w = Send {
        crc: crate::crc::crc32_update(!0, &head),
        sink: &mut sink,
    };
    text(&mut w)?;
    let crc = !w.crc;
    sink(&crc.to_le_bytes());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_every_single_bit_flip_refused() {
        let payload = b"hello robot";
        let mut buf = [0u8; 64];
        let n = write(Kind::Report, payload, &mut buf).unwrap();
        assert_eq!(n, 16 + payload.len());
        let (h, p) = check(&buf[..n]).unwrap();
        assert_eq!(h.kind, Kind::Report);
        assert_eq!(p, payload);
        for bit in 0..n * 8 {
            let mut b = buf;
            b[bit / 8] ^= 1 << (bit % 8);
            assert!(check(&b[..n]).is_err(), "bit {bit}");
        }
        for cut in 0..n {
            assert!(check(&buf[..cut]).is_err(), "cut {cut}");
        }
    }

    #[test]
    fn send_text_equals_write() {
        let mut a = [0u8; 64];
        let n = write(Kind::Report, b"chosen 2: 3 4\n", &mut a).unwrap();
        let mut b = [0u8; 64];
        let mut m = 0;
        send_text(
            Kind::Report,
            |w| writeln!(w, "chosen {}: {} {}", 2, 3, 4),
            |s| {
                b[m..m + s.len()].copy_from_slice(s);
                m += s.len();
            },
        )
        .unwrap();
        assert_eq!(&a[..n], &b[..m]);
    }

    #[test]
    fn header_errors_in_order() {
        let mut buf = [0u8; 32];
        let n = write(Kind::Tasks, &[1, 2, 3], &mut buf).unwrap();
        assert_eq!(parse_header(&buf[..n], 2), Err((FrameError::TooLong, 3)));
        let mut b = buf;
        b[4] = 7;
        assert_eq!(parse_header(&b, 3), Err((FrameError::UnknownKind, 3)));
        b[6] = 1;
        assert_eq!(parse_header(&b, 3), Err((FrameError::ReservedNotZero, 0)));
        b[0] = b'X';
        assert_eq!(parse_header(&b, 3), Err((FrameError::BadMagic, 0)));
        assert_eq!(parse_header(&b[..11], 3), Err((FrameError::Truncated, 0)));
        assert_eq!(
            write(Kind::End, &[], &mut [0u8; 15]),
            Err(FrameError::BufferTooSmall)
        );
        for k in [
            Kind::Tasks,
            Kind::End,
            Kind::Report,
            Kind::Status,
            Kind::Info,
        ] {
            assert_eq!(Kind::from_raw(k as u8), Some(k));
        }
    }
}
