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
    /// waits for an agent; each agent answers the newest reading it has when `answer`
    /// says, and the world applies a command when it arrives (zero-order hold).
    Realtime { speed: f64, answer: Answer },
}

/// Slack (a share of the hold) an agent adds to a reading's planned age in real time:
/// the transit, its own work and the world's lateness, which its clock cannot tell.
pub const REALTIME_SLACK: f64 = 0.5;

/// Where in its period an agent's own timer (`answer=timer`) aims to tick after a reading
/// arrives: a quarter, clear of the world's publish jitter (0.5 ms at p99 here).
pub const TIMER_PHASE: f64 = 0.25;

/// When an agent answers in real time (`--clock realtime,answer=...`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Answer {
    /// On its own timer at its control period (divided by the speed in wall time),
    /// phase-locked a quarter period after the readings arrive: a robot whose control
    /// loop keeps its own clock. A reading waits for its tick: a quarter period at least.
    #[default]
    Timer,
    /// As soon as a new reading arrives: a control loop triggered by its sensor, with no
    /// wait but the agent's own turn.
    Reading,
}

impl Answer {
    fn parse(v: &str) -> Result<Answer, String> {
        match v {
            "timer" => Ok(Answer::Timer),
            "reading" => Ok(Answer::Reading),
            _ => Err(format!("--clock realtime: answer={v:?} must be timer or reading")),
        }
    }

    /// `timer` or `reading`, as `--clock` writes it.
    pub fn name(self) -> &'static str {
        match self {
            Answer::Timer => "timer",
            Answer::Reading => "reading",
        }
    }
}

impl Clock {
    /// `lockstep`, `realtime` (speed 1, answers on the agents' timers) or
    /// `realtime,speed=X,answer=timer|reading` (either option may be left out).
    pub fn parse(s: &str) -> Result<Clock, String> {
        let mut parts = s.split(',');
        match parts.next().map(str::trim) {
            Some("lockstep") => match parts.next() {
                None => Ok(Clock::Lockstep),
                Some(p) => Err(format!("--clock lockstep takes no options, got {p:?}")),
            },
            Some("realtime") => {
                let (mut speed, mut answer) = (1.0, Answer::default());
                for p in parts {
                    match p.trim().split_once('=') {
                        Some(("speed", v)) => speed = v.trim().parse().map_err(|_| format!("--clock realtime: speed={v:?} is not a number"))?,
                        Some(("answer", v)) => answer = Answer::parse(v.trim())?,
                        _ => return Err(format!("--clock realtime: unknown option {p:?} (the options are speed=X and answer=timer|reading)")),
                    }
                }
                let clock = Clock::Realtime { speed, answer };
                clock.problem().map_or(Ok(clock), Err)
            }
            _ => Err(format!("--clock {s:?}: expected lockstep, realtime or realtime,speed=X,answer=timer|reading")),
        }
    }

    /// What is wrong with this clock, if anything.
    pub fn problem(&self) -> Option<String> {
        match *self {
            Clock::Lockstep => None,
            Clock::Realtime { speed, .. } if !(speed.is_finite() && (SPEED_RANGE.0..=SPEED_RANGE.1).contains(&speed)) => {
                Some(format!("--clock realtime: speed={speed} must be within [{}, {}] times real time", SPEED_RANGE.0, SPEED_RANGE.1))
            }
            Clock::Realtime { .. } => None,
        }
    }

    /// The speed-up over real time, if the run keeps wall-clock time.
    pub fn speed(&self) -> Option<f64> {
        match *self {
            Clock::Lockstep => None,
            Clock::Realtime { speed, .. } => Some(speed),
        }
    }

    /// When agents answer, in real time.
    pub fn answer(&self) -> Option<Answer> {
        match *self {
            Clock::Lockstep => None,
            Clock::Realtime { answer, .. } => Some(answer),
        }
    }

    /// The wall period of an agent's own timer: in real time with `answer=timer`, its
    /// control period `period` (simulated s) at this clock's speed; none in lockstep or
    /// when agents answer each reading as it arrives.
    pub fn agent_timer(&self, period: f64) -> Option<Duration> {
        match self {
            Clock::Realtime { answer: Answer::Timer, .. } => self.wall(period),
            _ => None,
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
            Clock::Realtime { speed, answer } => write!(f, "realtime,speed={speed},answer={}", answer.name()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clocks_parse_and_print_back() {
        assert_eq!(Clock::parse("lockstep"), Ok(Clock::Lockstep));
        let timer = |speed| Clock::Realtime { speed, answer: Answer::Timer };
        let reading = |speed| Clock::Realtime { speed, answer: Answer::Reading };
        assert_eq!(Clock::parse("realtime"), Ok(timer(1.0)));
        assert_eq!(Clock::parse("realtime,speed=4"), Ok(timer(4.0)));
        assert_eq!(Clock::parse("realtime,answer=reading"), Ok(reading(1.0)));
        assert_eq!(Clock::parse("realtime, answer=timer, speed=2"), Ok(timer(2.0)));
        for clock in [timer(0.5), reading(3.0), Clock::Lockstep] {
            assert_eq!(Clock::parse(&clock.to_string()), Ok(clock), "{clock}");
        }
        assert_eq!(timer(4.0).wall(0.01), Some(Duration::from_micros(2500)));
        assert_eq!(timer(4.0).agent_timer(0.01), Some(Duration::from_micros(2500)));
        assert_eq!(reading(4.0).agent_timer(0.01), None, "answering on readings, an agent has no timer");
        assert_eq!(reading(4.0).wall(0.01), Some(Duration::from_micros(2500)));
        assert_eq!(Clock::Lockstep.wall(1.0), None);
        assert_eq!(Clock::Lockstep.agent_timer(1.0), None);
    }

    #[test]
    fn bad_clocks_are_refused_with_what_is_wrong() {
        for (s, says) in [
            ("realtime,speed=0", "within"),
            ("realtime,speed=nan", "within"),
            ("realtime,speed=1e6", "within"),
            ("realtime,speed=x", "not a number"),
            ("realtime,pace=2", "unknown option"),
            ("realtime,answer=sometimes", "timer or reading"),
            ("lockstep,speed=2", "no options"),
            ("wallclock", "expected"),
        ] {
            let e = Clock::parse(s).unwrap_err();
            assert!(e.contains(says), "{s}: {e}");
        }
    }
}
