//! How a run keeps time (`--clock`): in lockstep, or against the wall clock.

use serde::{Deserialize, Serialize};
use std::time::Duration;

/// Slowest and fastest real-time speeds `--clock realtime,speed=X` takes.
pub const SPEED_RANGE: (f64, f64) = (0.01, 100.0);

/// How the world and the agents keep time.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum Clock {
    /// The world senses at each control instant and waits (bounded) for every command:
    /// deterministic, as fast as the machine goes.
    #[default]
    Lockstep,
    /// The world integrates against the wall clock at `speed` times real time and never
    /// waits for an agent; each agent runs on its own timer at its control period
    /// (divided by `speed` in wall time), answers the newest reading it has, and the
    /// world applies a command when it arrives (zero-order hold).
    Realtime { speed: f64 },
}

impl Clock {
    /// `lockstep`, `realtime` (speed 1) or `realtime,speed=X`.
    pub fn parse(s: &str) -> Result<Clock, String> {
        let mut parts = s.split(',');
        match parts.next().map(str::trim) {
            Some("lockstep") => match parts.next() {
                None => Ok(Clock::Lockstep),
                Some(p) => Err(format!("--clock lockstep takes no options, got {p:?}")),
            },
            Some("realtime") => {
                let mut speed = 1.0;
                for p in parts {
                    match p.trim().split_once('=') {
                        Some(("speed", v)) => speed = v.trim().parse().map_err(|_| format!("--clock realtime: speed={v:?} is not a number"))?,
                        _ => return Err(format!("--clock realtime: unknown option {p:?} (the only one is speed=X)")),
                    }
                }
                let clock = Clock::Realtime { speed };
                clock.problem().map_or(Ok(clock), Err)
            }
            _ => Err(format!("--clock {s:?}: expected lockstep, realtime or realtime,speed=X")),
        }
    }

    /// What is wrong with this clock, if anything.
    pub fn problem(&self) -> Option<String> {
        match *self {
            Clock::Lockstep => None,
            Clock::Realtime { speed } if !(speed.is_finite() && (SPEED_RANGE.0..=SPEED_RANGE.1).contains(&speed)) => {
                Some(format!("--clock realtime: speed={speed} must be within [{}, {}] times real time", SPEED_RANGE.0, SPEED_RANGE.1))
            }
            Clock::Realtime { .. } => None,
        }
    }

    /// The speed-up over real time, if the run keeps wall-clock time.
    pub fn speed(&self) -> Option<f64> {
        match *self {
            Clock::Lockstep => None,
            Clock::Realtime { speed } => Some(speed),
        }
    }

    /// The wall time `simulated` seconds take at this clock's speed (lockstep: none).
    pub fn wall(&self, simulated: f64) -> Option<Duration> {
        self.speed().map(|x| Duration::from_secs_f64((simulated / x).max(0.0)))
    }
}

impl std::fmt::Display for Clock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Clock::Lockstep => write!(f, "lockstep"),
            Clock::Realtime { speed } => write!(f, "realtime,speed={speed}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clocks_parse_and_print_back() {
        assert_eq!(Clock::parse("lockstep"), Ok(Clock::Lockstep));
        assert_eq!(Clock::parse("realtime"), Ok(Clock::Realtime { speed: 1.0 }));
        assert_eq!(Clock::parse("realtime,speed=4"), Ok(Clock::Realtime { speed: 4.0 }));
        assert_eq!(Clock::parse(&Clock::Realtime { speed: 0.5 }.to_string()), Ok(Clock::Realtime { speed: 0.5 }));
        assert_eq!(Clock::Realtime { speed: 4.0 }.wall(0.01), Some(Duration::from_micros(2500)));
        assert_eq!(Clock::Lockstep.wall(1.0), None);
    }

    #[test]
    fn bad_clocks_are_refused_with_what_is_wrong() {
        for (s, says) in [
            ("realtime,speed=0", "within"),
            ("realtime,speed=nan", "within"),
            ("realtime,speed=1e6", "within"),
            ("realtime,speed=x", "not a number"),
            ("realtime,pace=2", "unknown option"),
            ("lockstep,speed=2", "no options"),
            ("wallclock", "expected"),
        ] {
            let e = Clock::parse(s).unwrap_err();
            assert!(e.contains(says), "{s}: {e}");
        }
    }
}
