//! Tracing set-up shared by the binaries: JSON lines into `<run dir>/logs/<name>.jsonl`
//! and human-readable warnings on stderr.

use std::path::Path;
use tracing_subscriber::prelude::*;
use tracing_subscriber::{fmt, EnvFilter};

/// What the live view's server logs of each bad message a viewer sends: answered to that
/// viewer, and not logged, so that a client cannot grow the run's logs without bound.
const QUIET: &str = "foxglove::websocket::connected_client=off";

/// Installs the global subscriber. `RUST_LOG` overrides the default level (info) of the
/// log file. Returns the guard that flushes the file writer on drop.
pub fn init(run_dir: &Path, name: &str) -> std::io::Result<tracing_appender::non_blocking::WorkerGuard> {
    let logs = run_dir.join("logs");
    std::fs::create_dir_all(&logs)?;
    let file = std::fs::OpenOptions::new().create(true).append(true).open(logs.join(format!("{name}.jsonl")))?;
    let (writer, guard) = tracing_appender::non_blocking(file);
    let json = fmt::layer()
        .json()
        .with_span_list(false)
        .with_current_span(true)
        .with_writer(writer)
        .with_filter(EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(format!("info,{QUIET}"))));
    let stderr = fmt::layer().with_target(false).with_writer(std::io::stderr).with_filter(EnvFilter::new(format!("warn,{QUIET}")));
    tracing_subscriber::registry().with(json).with(stderr).init();
    Ok(guard)
}

/// The variable that sets this process's wall clock off the machine's by a number of
/// seconds ([`wall_ns`]): hosts simulated on one machine share its clock, and this makes
/// one of them keep its own, as another computer's does (its bridge measures the offset
/// over the heartbeat and puts the stamps that cross on the reader's clock).
pub const WALL_CLOCK_OFFSET_VAR: &str = "ENCLOSE_WALL_CLOCK_OFFSET";

/// The largest [`WALL_CLOCK_OFFSET_VAR`] taken: a day.
const MAX_OFFSET_S: f64 = 86_400.0;

/// [`WALL_CLOCK_OFFSET_VAR`] in ns (0 when unset), or what is wrong with it.
pub fn wall_clock_offset() -> Result<i64, String> {
    static OFFSET: std::sync::OnceLock<Result<i64, String>> = std::sync::OnceLock::new();
    OFFSET
        .get_or_init(|| {
            let Some(text) = std::env::var_os(WALL_CLOCK_OFFSET_VAR) else { return Ok(0) };
            parse_offset(&text.to_string_lossy())
        })
        .clone()
}

/// A [`WALL_CLOCK_OFFSET_VAR`] value in ns.
fn parse_offset(text: &str) -> Result<i64, String> {
    match text.trim().parse::<f64>() {
        Ok(s) if s.is_finite() && s.abs() <= MAX_OFFSET_S => Ok((s * 1e9).round() as i64),
        _ => Err(format!("{WALL_CLOCK_OFFSET_VAR}={text:?}: not a number of seconds within a day either way")),
    }
}

/// Wall-clock time in ns since the Unix epoch (off by [`WALL_CLOCK_OFFSET_VAR`] when it
/// is set): the `wall_ns` field of the timing events (`sensor_publish`,
/// `reading_received`, `command_published`, `commands_received`) and the stamps readings
/// and commands carry. Across hosts the bridges put the stamps that cross on the
/// reader's clock; the logs' own timestamps stay the machine's clock.
pub fn wall_ns() -> u64 {
    let now = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as u64);
    now.saturating_add_signed(wall_clock_offset().unwrap_or(0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_clock_offset_is_seconds_within_a_day() {
        assert_eq!(parse_offset("-5"), Ok(-5_000_000_000));
        assert_eq!(parse_offset(" 0.25 "), Ok(250_000_000));
        assert_eq!(parse_offset("86400"), Ok(86_400_000_000_000));
        for bad in ["", "abc", "1e300", "NaN", "-inf", "86401", "5s"] {
            let e = parse_offset(bad).unwrap_err();
            assert!(e.contains(WALL_CLOCK_OFFSET_VAR) && e.contains("seconds"), "{bad:?}: {e}");
        }
    }
}
