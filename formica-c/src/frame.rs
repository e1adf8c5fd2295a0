//! The serial frame: how task messages reach a robot over a byte stream (a USART) and how its
//! reports leave it. docs/integration.md, "The frame format", is the normative table.
//!
//! Little-endian, no padding, `16 + L` bytes:
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 4 | magic `FMFR` |
//! | 4 | 1 | kind ([`FormicaFrameKind`]) |
//! | 5 | 3 | reserved, 0 |
//! | 8 | 4 | payload length L (u32) |
//! | 12 | L | payload |
//! | 12 + L | 4 | CRC-32 (IEEE, as the input format's) of bytes 0 … 11 + L |
//!
//! A receiver reads the 12-byte header, checks it ([`parse_header`]: magic, reserved bytes,
//! kind, `L` against what it can hold), then reads `L + 4` more bytes and checks the CRC
//! ([`check`]). A refused header whose length is still plausible lets the receiver skip the
//! frame; after a bad magic it scans for the next `FMFR`.

use formica_fw_report::checksum::crc32;

use crate::status::FormicaStatus;

/// The frame magic.
pub const MAGIC: [u8; 4] = *b"FMFR";
/// Header bytes before the payload.
pub const HEADER_LEN: usize = 12;
/// CRC bytes after the payload.
pub const CRC_LEN: usize = 4;

/// What a frame carries.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FormicaFrameKind {
    /// To the robot: one tasks message (the input format of docs/firmware.md, `FMFI` v1).
    Tasks = 1,
    /// To the robot: no more messages (the QEMU images then print their figures and exit).
    End = 2,
    /// From the robot: a decision report (the report text of docs/firmware.md).
    Report = 0x81,
    /// From the robot: a refused message (status line; the previous decision stands).
    Status = 0x82,
    /// From the robot: measurement lines (`# key value`).
    Info = 0x83,
}

impl FormicaFrameKind {
    /// The kind for a raw byte.
    pub fn from_raw(b: u8) -> Option<Self> {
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
    pub kind: FormicaFrameKind,
    /// Payload length L.
    pub len: u32,
}

/// Little-endian u32 at `at` (0 past the end).
pub(crate) fn u32_at(b: &[u8], at: usize) -> u32 {
    let mut w = [0u8; 4];
    put(&mut w, 0, b.get(at..).unwrap_or_default());
    u32::from_le_bytes(w)
}

/// Copies `src` into `dst` from `at` on, as far as both go (no length panics).
pub(crate) fn put(dst: &mut [u8], at: usize, src: &[u8]) {
    for (d, s) in dst.iter_mut().skip(at).zip(src) {
        *d = *s;
    }
}

/// Checks a frame header (its first [`HEADER_LEN`] bytes) against a receiver that holds at
/// most `max_payload` payload bytes. On [`FormicaStatus::FrameTooLong`] and
/// [`FormicaStatus::FrameUnknownKind`] the header is otherwise well formed and its length is
/// returned with the error, so the receiver can skip `L + 4` bytes.
///
/// # Errors
/// `FrameTruncated`, `FrameBadMagic`, `FrameReservedNotZero`, `FrameUnknownKind`,
/// `FrameTooLong`, in that order.
pub fn parse_header(bytes: &[u8], max_payload: u32) -> Result<Header, (FormicaStatus, u32)> {
    if bytes.len() < HEADER_LEN {
        return Err((FormicaStatus::FrameTruncated, 0));
    }
    if bytes.get(..4) != Some(&MAGIC[..]) {
        return Err((FormicaStatus::FrameBadMagic, 0));
    }
    if bytes.get(5..8) != Some(&[0u8; 3][..]) {
        return Err((FormicaStatus::FrameReservedNotZero, 0));
    }
    let len = u32_at(bytes, 8);
    let Some(kind) = bytes.get(4).copied().and_then(FormicaFrameKind::from_raw) else {
        return Err((FormicaStatus::FrameUnknownKind, len));
    };
    if len > max_payload {
        return Err((FormicaStatus::FrameTooLong, len));
    }
    Ok(Header { kind, len })
}

/// Checks a whole frame (`HEADER_LEN + L + CRC_LEN` bytes, nothing after) and returns its
/// header and payload.
///
/// # Errors
/// Those of [`parse_header`] (with `max_payload` = `u32::MAX`), `FrameTruncated` when the
/// length is not exactly what the header calls for, `FrameCrcMismatch`.
pub fn check(bytes: &[u8]) -> Result<(Header, &[u8]), FormicaStatus> {
    let h = parse_header(bytes, u32::MAX).map_err(|(s, _)| s)?;
    let body = usize::try_from(h.len)
        .ok()
        .and_then(|l| l.checked_add(HEADER_LEN))
        .ok_or(FormicaStatus::FrameTooLong)?;
    if body.checked_add(CRC_LEN) != Some(bytes.len()) {
        return Err(FormicaStatus::FrameTruncated);
    }
    let stored = u32_at(bytes, body);
    let computed = crc32(bytes.get(..body).unwrap_or_default());
    if stored != computed {
        return Err(FormicaStatus::FrameCrcMismatch);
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
/// `BufferTooSmall` if `out` is shorter than [`encoded_len`], `FrameTooLong` for a payload
/// above `u32::MAX` bytes.
pub fn write(
    kind: FormicaFrameKind,
    payload: &[u8],
    out: &mut [u8],
) -> Result<usize, FormicaStatus> {
    let len = u32::try_from(payload.len()).map_err(|_| FormicaStatus::FrameTooLong)?;
    let total = encoded_len(payload.len()).ok_or(FormicaStatus::FrameTooLong)?;
    let body = total - CRC_LEN;
    let dst = out.get_mut(..total).ok_or(FormicaStatus::BufferTooSmall)?;
    let mut head = [0u8; HEADER_LEN];
    put(&mut head, 0, &MAGIC);
    put(&mut head, 4, &[kind as u8]);
    put(&mut head, 8, &len.to_le_bytes());
    put(dst, 0, &head);
    put(dst, HEADER_LEN, payload);
    let c = crc32(dst.get(..body).unwrap_or_default());
    put(dst, body, &c.to_le_bytes());
    Ok(total)
}

/// Seals a frame whose payload is already in place at `buf[12 .. 12 + len]`: writes the
/// header before it and the CRC after it (no copy); returns the frame's length.
///
/// # Errors
/// `BufferTooSmall` if `buf` is shorter than [`encoded_len`]`(len)`, `FrameTooLong` for a
/// payload above `u32::MAX` bytes.
pub fn seal(kind: FormicaFrameKind, buf: &mut [u8], len: usize) -> Result<usize, FormicaStatus> {
    let l = u32::try_from(len).map_err(|_| FormicaStatus::FrameTooLong)?;
    let total = encoded_len(len).ok_or(FormicaStatus::FrameTooLong)?;
    let dst = buf.get_mut(..total).ok_or(FormicaStatus::BufferTooSmall)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_every_single_bit_flip_refused() {
        let payload = b"hello robot";
        let mut buf = [0u8; 64];
        let n = write(FormicaFrameKind::Report, payload, &mut buf).unwrap();
        assert_eq!(n, 16 + payload.len());
        let (h, p) = check(&buf[..n]).unwrap();
        assert_eq!(h.kind, FormicaFrameKind::Report);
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
    fn seal_equals_write() {
        let mut a = [0u8; 40];
        let mut b = [0u8; 40];
        let n = write(FormicaFrameKind::Status, b"abc", &mut a).unwrap();
        b[12..15].copy_from_slice(b"abc");
        assert_eq!(seal(FormicaFrameKind::Status, &mut b, 3), Ok(n));
        assert_eq!(a, b);
        assert_eq!(
            seal(FormicaFrameKind::Status, &mut b[..18], 3),
            Err(FormicaStatus::BufferTooSmall)
        );
    }

    #[test]
    fn header_errors_in_order() {
        let mut buf = [0u8; 32];
        let n = write(FormicaFrameKind::Tasks, &[1, 2, 3], &mut buf).unwrap();
        assert_eq!(
            parse_header(&buf[..n], 2),
            Err((FormicaStatus::FrameTooLong, 3))
        );
        assert_eq!(
            parse_header(&buf[..n], 3),
            Ok(Header {
                kind: FormicaFrameKind::Tasks,
                len: 3
            })
        );
        let mut b = buf;
        b[4] = 7;
        assert_eq!(
            parse_header(&b, 3),
            Err((FormicaStatus::FrameUnknownKind, 3))
        );
        b[6] = 1;
        assert_eq!(
            parse_header(&b, 3),
            Err((FormicaStatus::FrameReservedNotZero, 0))
        );
        b[0] = b'X';
        assert_eq!(parse_header(&b, 3), Err((FormicaStatus::FrameBadMagic, 0)));
        assert_eq!(
            parse_header(&b[..11], 3),
            Err((FormicaStatus::FrameTruncated, 0))
        );
        assert_eq!(
            write(FormicaFrameKind::End, &[], &mut [0u8; 15]),
            Err(FormicaStatus::BufferTooSmall)
        );
    }
}
