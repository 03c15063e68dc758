//! Command-line value parsers shared by the binaries (clap `value_parser`s), so that a
//! bad flag value is a clear error (exit 2) instead of a panic deep in the run.

/// Longest duration a flag may give (about 31 years): `Duration` panics past u64 seconds.
const MAX_SECONDS: f64 = 1e9;

/// A number of seconds: finite, not negative, at most 1e9.
pub fn seconds(s: &str) -> Result<f64, String> {
    let x: f64 = s.trim().parse().map_err(|_| format!("'{s}' is not a number of seconds"))?;
    if x.is_finite() && (0.0..=MAX_SECONDS).contains(&x) {
        Ok(x)
    } else {
        Err(format!("{s} s: a time must be finite, not negative and at most {MAX_SECONDS:e} s"))
    }
}

/// A clap value parser for a speed (m/s): a finite number > 0.
pub fn speed(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x > 0.0 => Ok(x),
        _ => Err(format!("'{s}' is not a speed: a finite number of m/s > 0")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_accepts_durations_and_names_what_is_wrong_otherwise() {
        assert_eq!(seconds("1.5"), Ok(1.5));
        assert_eq!(seconds("0"), Ok(0.0));
        for bad in ["-1", "nan", "inf", "1e30"] {
            assert!(seconds(bad).unwrap_err().contains("finite, not negative"), "{bad}");
        }
        assert!(seconds("soon").unwrap_err().contains("not a number"));
    }
}
