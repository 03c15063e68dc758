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

/// A pace: simulated seconds per wall second, a finite number in [1e-3, 1e6].
pub fn pace(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && (1e-3..=1e6).contains(&x) => Ok(x),
        _ => Err(format!("'{s}' is not a pace: simulated seconds per wall second, a finite number in [0.001, 1e6]")),
    }
}

/// An error and its causes in one line, each cause once: a cause whose text its error's
/// message already holds (`{path}: {source}` messages) is not repeated, as `{:#}` would.
pub fn describe(e: &(dyn std::error::Error + 'static)) -> String {
    let mut out = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let text = c.to_string();
        if !out.contains(&text) {
            out.push_str(": ");
            out.push_str(&text);
        }
        cause = c.source();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug)]
    struct Wrapped(String, std::io::Error);
    impl std::fmt::Display for Wrapped {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "{}: {}", self.0, self.1)
        }
    }
    impl std::error::Error for Wrapped {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.1)
        }
    }

    #[test]
    fn each_cause_is_said_once() {
        let e = Wrapped("/run/record.bin".into(), std::io::Error::other("No space left on device"));
        assert_eq!(describe(&e), "/run/record.bin: No space left on device");
        let plain = std::io::Error::other("disk on fire");
        assert_eq!(describe(&plain), "disk on fire");
    }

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
