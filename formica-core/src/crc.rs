//! CRC-32 of the weight blob ([`crate::blob`]): IEEE 802.3 / zlib (reflected polynomial
//! 0xEDB8_8320, initial value and final XOR 0xFFFF_FFFF), check value
//! CRC-32(`"123456789"`) = 0xCBF4_3926, the same CRC as the float checkpoint and the firmware
//! input framing.
//!
//! Method: a 16-entry (64-byte) nibble table built at compile time, two lookups per byte, no
//! state. It detects every single-bit error and every burst up to 32 bits.

// Evaluated at compile time only: an out-of-range index would be a build error, not a panic.
#[allow(clippy::indexing_slicing)]
const fn nibble_table() -> [u32; 16] {
    let mut t = [0u32; 16];
    let mut i = 0;
    while i < 16 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 4 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static TABLE: [u32; 16] = nibble_table();

#[inline]
fn step(c: u32) -> u32 {
    TABLE.get((c & 0xF) as usize).copied().unwrap_or(0) ^ (c >> 4)
}

/// CRC-32 (IEEE) of `bytes`.
///
/// # Examples
/// ```
/// assert_eq!(formica_core::crc::crc32(b"123456789"), 0xCBF4_3926);
/// assert_eq!(formica_core::crc::crc32(b""), 0);
/// ```
pub fn crc32(bytes: &[u8]) -> u32 {
    !crc32_update(!0, bytes)
}

/// The CRC-32 register after `bytes`, from `state` (`!0` to start; the CRC is `!state` at
/// the end): [`crc32`] in pieces, for data that is never in one buffer.
///
/// ```
/// use formica_core::crc::{crc32, crc32_update};
/// assert_eq!(!crc32_update(crc32_update(!0, b"1234"), b"56789"), crc32(b"123456789"));
/// ```
pub fn crc32_update(state: u32, bytes: &[u8]) -> u32 {
    bytes
        .iter()
        .fold(state, |c, &b| step(step(c ^ u32::from(b))))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_values() {
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        // zlib.crc32(b"The quick brown fox jumps over the lazy dog")
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
    }

    #[test]
    fn every_single_bit_flip_changes_the_crc() {
        let data = *b"formica blob sample";
        let base = crc32(&data);
        for bit in 0..data.len() * 8 {
            let mut d = data;
            d[bit / 8] ^= 1 << (bit % 8);
            assert_ne!(crc32(&d), base, "bit {bit}");
        }
    }
}
