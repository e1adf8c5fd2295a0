//! f32 minimum and maximum by an explicit compare and select: the same value, signed zeros
//! included, on every target, and no call. `f32::min`/`f32::max` leave the sign of a zero
//! result unspecified and are a library call (`fminf`, `fmaxf`) on a Cortex-M4F, whose FPU
//! has no min/max instruction: 0.11 M instructions per decision of the marginal-value rule.
//!
//! Both follow IEEE 754 minNum/maxNum for a NaN argument (the other argument is returned) and
//! the `libm` definitions for everything else: `min(x, y) = x` if `y` is NaN or `x < y`, else
//! `y`; `max(x, y) = y` if `x` is NaN or `x < y`, else `x`.

/// The smaller of `x` and `y`; the other one if either is NaN (module header).
///
/// ```
/// use formica_core::float::min;
/// assert_eq!(min(1.0, 2.0), 1.0);
/// assert_eq!(min(f32::NAN, 2.0), 2.0);
/// assert_eq!(min(1.0, f32::NAN), 1.0);
/// ```
#[inline(always)]
pub fn min(x: f32, y: f32) -> f32 {
    if y.is_nan() || x < y {
        x
    } else {
        y
    }
}

/// The larger of `x` and `y`; the other one if either is NaN (module header).
///
/// ```
/// use formica_core::float::max;
/// assert_eq!(max(1.0, 2.0), 2.0);
/// assert_eq!(max(f32::NAN, 2.0), 2.0);
/// assert_eq!(max(1.0, f32::NAN), 1.0);
/// ```
#[inline(always)]
pub fn max(x: f32, y: f32) -> f32 {
    if x.is_nan() || x < y {
        y
    } else {
        x
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn agree_with_the_library_except_for_the_sign_of_zero() {
        let v = [
            f32::NAN,
            f32::NEG_INFINITY,
            -1.5,
            -0.0,
            0.0,
            1e-40,
            2.0,
            f32::MAX,
            f32::INFINITY,
        ];
        for &x in &v {
            for &y in &v {
                let (a, b) = (min(x, y), x.min(y));
                assert!(a == b || (a.is_nan() && b.is_nan()), "min {x} {y}");
                let (a, b) = (max(x, y), x.max(y));
                assert!(a == b || (a.is_nan() && b.is_nan()), "max {x} {y}");
            }
        }
        // the sign of zero is defined: min returns y and max x on a tie
        assert!(min(-0.0, 0.0).is_sign_positive() && min(0.0, -0.0).is_sign_negative());
        assert!(max(-0.0, 0.0).is_sign_negative() && max(0.0, -0.0).is_sign_positive());
    }
}
