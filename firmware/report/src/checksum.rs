//! Checksums, bitwise and table-free (a few hundred bytes of flash at most):
//!
//! - CRC-32 (IEEE 802.3 / zlib: reflected polynomial 0xEDB8_8320, initial value and final
//!   XOR 0xFFFF_FFFF) frames the firmware input ([`crate::input`]). Check value:
//!   CRC-32(`"123456789"`) = 0xCBF4_3926.
//! - FNV-1a 64 (offset basis 0xCBF2_9CE4_8422_2325, prime 0x0000_0100_0000_01B3) condenses the
//!   ĥ bit patterns of a report ([`crate::report`]). Check value: FNV-1a-64(`"a"`) =
//!   0xAF63_DC4C_8601_EC8C.
//!
//! Cost: 8 shift/xor steps per byte for CRC-32, one xor and one 64-bit multiply per byte for
//! FNV-1a.

/// CRC-32 (IEEE) of `bytes`.
///
/// # Examples
/// ```
/// assert_eq!(formica_fw_report::checksum::crc32(b"123456789"), 0xCBF4_3926);
/// ```
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut crc = 0xFFFF_FFFFu32;
    for &b in bytes {
        crc ^= u32::from(b);
        for _ in 0..8 {
            let mask = (crc & 1).wrapping_neg();
            crc = (crc >> 1) ^ (0xEDB8_8320 & mask);
        }
    }
    !crc
}

/// Incremental FNV-1a 64.
///
/// # Examples
/// ```
/// use formica_fw_report::checksum::Fnv1a64;
/// let mut h = Fnv1a64::new();
/// h.write(b"a");
/// assert_eq!(h.finish(), 0xAF63_DC4C_8601_EC8C);
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Fnv1a64(u64);

impl Fnv1a64 {
    /// The offset basis.
    pub const fn new() -> Self {
        Self(0xCBF2_9CE4_8422_2325)
    }

    /// Feeds `bytes`.
    pub fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01B3);
        }
    }

    /// The hash of everything fed so far.
    pub const fn finish(&self) -> u64 {
        self.0
    }
}

impl Default for Fnv1a64 {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_check_values() {
        assert_eq!(crc32(b""), 0);
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        // zlib.crc32(b"The quick brown fox jumps over the lazy dog")
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }

    #[test]
    fn fnv1a64_check_values() {
        let hash = |s: &[u8]| {
            let mut h = Fnv1a64::new();
            h.write(s);
            h.finish()
        };
        // The empty input leaves the offset basis; "a" and "foobar" are the reference
        // vectors of the FNV specification.
        assert_eq!(hash(b""), 0xCBF2_9CE4_8422_2325);
        assert_eq!(hash(b"a"), 0xAF63_DC4C_8601_EC8C);
        assert_eq!(hash(b"foobar"), 0x8594_4171_F739_67E8);
        // incremental = one shot
        let mut h = Fnv1a64::new();
        h.write(b"foo");
        h.write(b"bar");
        assert_eq!(h.finish(), hash(b"foobar"));
    }
}
