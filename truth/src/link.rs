//! Link faults between the world and its agents (`--link
//! delay=MS[,jitter=MS][,loss=P][,robot=I][,seed=N]`): what was asked for and, in the
//! run's report, what was applied. Delays are in simulated milliseconds in both clocks,
//! so that a delay means the same to the robots at any speed.

use serde::{Deserialize, Serialize};

/// The largest delay or jitter accepted (simulated ms): beyond it the run is not a
/// control loop any more.
pub const MAX_DELAY_MS: f64 = 10_000.0;

/// Faults on the reading path (world -> agent) and on the command path (agent -> world),
/// each message drawn on its own: delayed by `delay_ms` plus a uniform jitter in
/// `[-jitter_ms, +jitter_ms]` (never below zero), lost with probability `loss`. A
/// robot's messages keep their order (a later one is never delivered before an earlier
/// one). `robot`: only that robot's link (none: every robot's).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinkSpec {
    pub delay_ms: f64,
    pub jitter_ms: f64,
    pub loss: f64,
    pub robot: Option<u32>,
    pub seed: u64,
}

impl LinkSpec {
    /// Parses the `--link` value; the message names the item and the accepted range.
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut spec = LinkSpec { delay_ms: 0.0, jitter_ms: 0.0, loss: 0.0, robot: None, seed: 1 };
        let ms = |key: &str, value: &str| -> Result<f64, String> {
            match value.parse::<f64>() {
                Ok(x) if (0.0..=MAX_DELAY_MS).contains(&x) => Ok(x),
                _ => Err(format!("--link {key}={value}: expected simulated milliseconds within [0, {MAX_DELAY_MS}]")),
            }
        };
        for item in text.split(',') {
            let (key, value) = item.split_once('=').unwrap_or((item, ""));
            match key {
                "delay" => spec.delay_ms = ms(key, value)?,
                "jitter" => spec.jitter_ms = ms(key, value)?,
                "loss" => match value.parse::<f64>() {
                    Ok(p) if (0.0..1.0).contains(&p) => spec.loss = p,
                    _ => return Err(format!("--link loss={value}: expected a probability within [0, 1)")),
                },
                "robot" => match value.parse::<u32>() {
                    Ok(i) if i >= 1 => spec.robot = Some(i),
                    _ => return Err(format!("--link robot={value}: expected a robot number from 1")),
                },
                "seed" => spec.seed = value.parse().map_err(|_| format!("--link seed={value}: expected a whole number"))?,
                _ => return Err(format!("unknown --link item '{item}' (delay=MS,jitter=MS,loss=P,robot=I,seed=N)")),
            }
        }
        Ok(spec)
    }

    /// Whether the spec fits a run of `n` robots.
    pub fn check(&self, n: usize) -> Result<(), String> {
        match self.robot {
            Some(i) if i as usize > n => Err(format!("--link robot={i}: the run has {n} robots")),
            _ => Ok(()),
        }
    }

    /// Whether robot `robot`'s link carries the faults.
    pub fn applies_to(&self, robot: enclose_common::RobotId) -> bool {
        self.robot.is_none_or(|i| i == robot.get())
    }
}

impl std::fmt::Display for LinkSpec {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "delay={},jitter={},loss={},seed={}", self.delay_ms, self.jitter_ms, self.loss, self.seed)?;
        if let Some(i) = self.robot {
            write!(f, ",robot={i}")?;
        }
        Ok(())
    }
}

/// What one path did over the run (messages of the robots the faults apply to).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PathReport {
    /// Messages handed to the path.
    pub sent: u64,
    pub delivered: u64,
    pub lost: u64,
    /// Delays applied to the delivered ones (simulated ms, rounded to whole steps).
    pub delay_ms_mean: f64,
    pub delay_ms_max: f64,
}

/// The link faults of a run: the spec and what each path did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LinkReport {
    pub spec: LinkSpec,
    pub readings: PathReport,
    pub commands: PathReport,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_spec_and_names_what_is_wrong() {
        let s = LinkSpec::parse("delay=5,jitter=2,loss=0.1,robot=3,seed=7").unwrap();
        assert_eq!(s, LinkSpec { delay_ms: 5.0, jitter_ms: 2.0, loss: 0.1, robot: Some(3), seed: 7 });
        assert_eq!(LinkSpec::parse(&s.to_string()).unwrap(), s, "Display round-trips");
        assert_eq!(LinkSpec::parse("delay=5").unwrap().robot, None);
        for (bad, says) in [
            ("delay=-1", "delay=-1"),
            ("delay=NaN", "delay=NaN"),
            ("jitter=1e9", "within [0, 10000]"),
            ("loss=1", "loss=1: expected a probability within [0, 1)"),
            ("robot=0", "robot=0"),
            ("seed=x", "seed=x"),
            ("lag=3", "unknown --link item 'lag=3'"),
        ] {
            let e = LinkSpec::parse(bad).unwrap_err();
            assert!(e.contains(says), "{bad}: {e}");
        }
        assert!(s.check(5).is_ok());
        assert!(s.check(2).unwrap_err().contains("the run has 2 robots"));
        let robot = |n| enclose_common::RobotId::new(n).unwrap();
        assert!(s.applies_to(robot(3)) && !s.applies_to(robot(1)));
    }
}
