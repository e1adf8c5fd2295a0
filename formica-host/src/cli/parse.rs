//! Shared clap value parsers for the three binaries: numbers that must be finite, positive,
//! probabilities or one of a few widths, refused at the command line with the option's name
//! (clap adds it). The library types check the same values again (`ScenarioParams::validate`,
//! `ExportConfig::validate`, `SimConfig::validate`, …), so library users get the checks too.

fn number<T: std::str::FromStr>(s: &str) -> Result<T, String>
where
    T::Err: std::fmt::Display,
{
    s.trim().parse::<T>().map_err(|e| format!("`{s}`: {e}"))
}

/// A finite f64.
///
/// # Errors
/// Not a number, NaN or ±∞.
pub fn finite_f64(s: &str) -> Result<f64, String> {
    let v: f64 = number(s)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be finite, got {v}"))
    }
}

/// A finite f64 ≥ 0.
///
/// # Errors
/// Not a number, not finite, or negative.
pub fn non_negative_f64(s: &str) -> Result<f64, String> {
    let v = finite_f64(s)?;
    if v >= 0.0 {
        Ok(v)
    } else {
        Err(format!("must be >= 0, got {v}"))
    }
}

/// A finite f64 > 0.
///
/// # Errors
/// Not a number, not finite, or ≤ 0.
pub fn positive_f64(s: &str) -> Result<f64, String> {
    let v = finite_f64(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be > 0, got {v}"))
    }
}

/// A share in [0, 1].
///
/// # Errors
/// Not a number or outside [0, 1].
pub fn unit_f64(s: &str) -> Result<f64, String> {
    let v = finite_f64(s)?;
    if (0.0..=1.0).contains(&v) {
        Ok(v)
    } else {
        Err(format!("must be in [0, 1], got {v}"))
    }
}

/// A finite f32.
///
/// # Errors
/// Not a number, NaN or ±∞ (also after rounding to f32).
pub fn finite_f32(s: &str) -> Result<f32, String> {
    let v: f32 = number(s)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("must be a finite f32, got {v}"))
    }
}

/// A finite f32 > 0.
///
/// # Errors
/// Not a number, not finite, or ≤ 0.
pub fn positive_f32(s: &str) -> Result<f32, String> {
    let v = finite_f32(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!("must be > 0, got {v}"))
    }
}

/// An activation width: 8 or 16.
///
/// # Errors
/// Anything else.
pub fn act_bits(s: &str) -> Result<u8, String> {
    match number::<u8>(s)? {
        b @ (8 | 16) => Ok(b),
        b => Err(format!("must be 8 or 16, got {b}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_what_it_should() {
        assert_eq!(finite_f64("1.5"), Ok(1.5));
        for s in ["nan", "inf", "-inf", "x", ""] {
            assert!(finite_f64(s).is_err(), "{s}");
        }
        assert!(non_negative_f64("-1").is_err());
        assert_eq!(non_negative_f64("0"), Ok(0.0));
        assert!(positive_f64("0").is_err());
        assert!(unit_f64("1.5").is_err() && unit_f64("-0.1").is_err());
        assert_eq!(unit_f64("1"), Ok(1.0));
        assert!(finite_f32("1e39").is_err());
        assert!(positive_f32("-2").is_err());
        assert_eq!(act_bits("8"), Ok(8));
        assert!(act_bits("12").is_err() && act_bits("300").is_err());
    }
}
