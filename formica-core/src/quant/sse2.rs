//! The 8-input int8 dot product of the portable path with x86-64's baseline SSE2, for i8
//! activations: LLVM keeps an i8 activation vector, which every row of a linear map reuses,
//! in eight scalar registers and multiplies term by term (about 56 instructions a row at
//! D = 8), where the same row against i16 activations becomes one `pmaddwd`. Here both
//! operands are widened to eight i16 lanes (`punpcklbw`, `psraw`), multiplied and summed in
//! pairs by `pmaddwd` and reduced: the same exact sum as [`super::dot`]'s loop.
//!
//! Compiled only where SSE2 is enabled (every x86-64 target has it). The one `unsafe` block
//! is needed because Rust calls an intrinsic safe only inside a function that itself enables
//! the feature; none of the intrinsics here reads or writes memory.
#![allow(unsafe_code)]

use core::arch::x86_64::{
    _mm_add_epi32, _mm_cvtsi128_si32, _mm_cvtsi64_si128, _mm_madd_epi16, _mm_shuffle_epi32,
    _mm_srai_epi16, _mm_unpacklo_epi8,
};

/// `Σ w_i x_i` of eight int8 weights and eight i8 activations (given as their bytes), exact.
#[inline(always)]
pub(super) fn dot8(w: &[u8; 8], x: [u8; 8]) -> i32 {
    // SAFETY: SSE2 is enabled for this build (the module's cfg), and the intrinsics work on
    // registers only.
    unsafe {
        // eight signed bytes as eight i16 lanes: each byte into the high half of its lane,
        // then shifted down with its sign
        let widen = |bytes: [u8; 8]| {
            let v = _mm_cvtsi64_si128(i64::from_le_bytes(bytes));
            _mm_srai_epi16::<8>(_mm_unpacklo_epi8(v, v))
        };
        let pairs = _mm_madd_epi16(widen(*w), widen(x));
        let halves = _mm_add_epi32(pairs, _mm_shuffle_epi32::<0b00_00_11_10>(pairs));
        let total = _mm_add_epi32(halves, _mm_shuffle_epi32::<0b00_00_00_01>(halves));
        _mm_cvtsi128_si32(total)
    }
}

#[cfg(test)]
mod tests {
    use super::dot8;

    /// Every extreme and a pseudo-random sweep against the scalar sum.
    #[test]
    fn matches_the_scalar_sum() {
        let mut s = 0x9e37_79b9u32;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 17;
            s ^= s << 5;
            s as u8
        };
        let mut cases: [([u8; 8], [u8; 8]); 4] = [
            ([0x80; 8], [0x80; 8]),
            ([0x7f; 8], [0x80; 8]),
            ([0x80; 8], [0x7f; 8]),
            ([0x7f; 8], [0x7f; 8]),
        ];
        for k in 0..100_000 {
            if let Some(c) = cases.get_mut(k % 4).filter(|_| k >= 4) {
                *c = (
                    core::array::from_fn(|_| next()),
                    core::array::from_fn(|_| next()),
                );
            }
            let (w, x) = cases[k % 4];
            let want: i32 = w
                .iter()
                .zip(&x)
                .map(|(&a, &b)| i32::from(a as i8) * i32::from(b as i8))
                .sum();
            assert_eq!(dot8(&w, x), want, "{w:?} · {x:?}");
        }
    }
}
