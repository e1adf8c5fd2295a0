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
//!
//! The layout and the parser are the core's ([`formica_core::frame`], also used by the Rust
//! image `firmware/`); this module gives them the C kinds and statuses.

use formica_core::frame::{self as core_frame, FrameError, Kind};

use crate::status::FormicaStatus;

pub(crate) use core_frame::put;
pub use core_frame::{encoded_len, CRC_LEN, HEADER_LEN, MAGIC};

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
        Kind::from_raw(b).map(Self::from)
    }

    fn core(self) -> Kind {
        match self {
            Self::Tasks => Kind::Tasks,
            Self::End => Kind::End,
            Self::Report => Kind::Report,
            Self::Status => Kind::Status,
            Self::Info => Kind::Info,
        }
    }
}

impl From<Kind> for FormicaFrameKind {
    fn from(k: Kind) -> Self {
        match k {
            Kind::Tasks => Self::Tasks,
            Kind::End => Self::End,
            Kind::Report => Self::Report,
            Kind::Status => Self::Status,
            Kind::Info => Self::Info,
        }
    }
}

impl From<FrameError> for FormicaStatus {
    fn from(e: FrameError) -> Self {
        match e {
            FrameError::Truncated => FormicaStatus::FrameTruncated,
            FrameError::BadMagic => FormicaStatus::FrameBadMagic,
            FrameError::ReservedNotZero => FormicaStatus::FrameReservedNotZero,
            FrameError::UnknownKind => FormicaStatus::FrameUnknownKind,
            FrameError::CrcMismatch => FormicaStatus::FrameCrcMismatch,
            FrameError::BufferTooSmall => FormicaStatus::BufferTooSmall,
            // TooLong, and any later variant of the core's non-exhaustive enum
            _ => FormicaStatus::FrameTooLong,
        }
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

impl From<core_frame::Header> for Header {
    fn from(h: core_frame::Header) -> Self {
        Self {
            kind: h.kind.into(),
            len: h.len,
        }
    }
}

/// [`formica_core::frame::parse_header`] with the C statuses.
///
/// # Errors
/// `FrameTruncated`, `FrameBadMagic`, `FrameReservedNotZero`, `FrameUnknownKind`,
/// `FrameTooLong`, in that order (with the length for the last two).
pub fn parse_header(bytes: &[u8], max_payload: u32) -> Result<Header, (FormicaStatus, u32)> {
    core_frame::parse_header(bytes, max_payload)
        .map(Header::from)
        .map_err(|(e, len)| (e.into(), len))
}

/// [`formica_core::frame::check`] with the C statuses.
///
/// # Errors
/// Those of [`parse_header`], `FrameTruncated` when the length is not exactly what the
/// header calls for, `FrameCrcMismatch`.
pub fn check(bytes: &[u8]) -> Result<(Header, &[u8]), FormicaStatus> {
    core_frame::check(bytes)
        .map(|(h, p)| (h.into(), p))
        .map_err(FormicaStatus::from)
}

/// [`formica_core::frame::write`] with the C statuses.
///
/// # Errors
/// `BufferTooSmall`, `FrameTooLong`.
pub fn write(
    kind: FormicaFrameKind,
    payload: &[u8],
    out: &mut [u8],
) -> Result<usize, FormicaStatus> {
    core_frame::write(kind.core(), payload, out).map_err(FormicaStatus::from)
}

/// [`formica_core::frame::seal`] with the C statuses.
///
/// # Errors
/// `BufferTooSmall`, `FrameTooLong`.
pub fn seal(kind: FormicaFrameKind, buf: &mut [u8], len: usize) -> Result<usize, FormicaStatus> {
    core_frame::seal(kind.core(), buf, len).map_err(FormicaStatus::from)
}

#[cfg(test)]
mod tests {
    use super::*;

    // The bit-flip and truncation sweep of the layout is formica_core::frame's own test; here
    // the wrapper's part: the kinds and the statuses it maps them to.
    #[test]
    fn round_trip_and_a_bad_crc_maps_to_its_status() {
        let payload = b"hello robot";
        let mut buf = [0u8; 64];
        let n = write(FormicaFrameKind::Report, payload, &mut buf).unwrap();
        assert_eq!(n, 16 + payload.len());
        let (h, p) = check(&buf[..n]).unwrap();
        assert_eq!(h.kind, FormicaFrameKind::Report);
        assert_eq!(p, payload);
        let mut b = buf;
        b[n - 1] ^= 1;
        assert_eq!(
            check(&b[..n]).map(|_| ()),
            Err(FormicaStatus::FrameCrcMismatch)
        );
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
