//! Service names of a run. The public ones ([`Names`]) are what an agent opens; the
//! ground-truth ones ([`TruthNames`]: the monitor's announcement with the whole scenario,
//! the frames, the report) carry the run's secret [`TruthKey`], which only the world and
//! the monitor are given: an agent cannot open them by guessing their names.

use enclose_common::RobotId;
use iceoryx2::prelude::ServiceName;

/// The environment variable that hands the run's [`TruthKey`] to the world and the
/// monitor (`enclose-launch` sets it for them, never for an agent).
pub const TRUTH_KEY_VAR: &str = "ENCLOSE_TRUTH_KEY";

fn service(run: &str, rest: &str) -> ServiceName {
    ServiceName::new(&format!("enclose/{run}/{rest}")).expect("checked run names and keys give valid service names")
}

/// The public service names of run `run`.
#[derive(Debug, Clone)]
pub struct Names {
    run: String,
}

impl Names {
    pub fn new(run: &str) -> Self {
        Self { run: run.to_string() }
    }

    fn name(&self, rest: &str) -> ServiceName {
        service(&self.run, rest)
    }

    /// World to robot `id`: its [`enclose_common::brief::RobotBrief`] (bincode, history 1).
    pub fn brief(&self, id: RobotId) -> ServiceName {
        self.name(&format!("robot/{id}/brief"))
    }
    /// World to robot `id`: its sensor readings.
    pub fn sensor(&self, id: RobotId) -> ServiceName {
        self.name(&format!("robot/{id}/sensor"))
    }
    /// World to robot `id`: wake-ups ([`crate::event::DATA`], [`crate::event::END`]).
    pub fn robot_wake(&self, id: RobotId) -> ServiceName {
        self.name(&format!("robot/{id}/wake"))
    }
    /// Robot `id` to world: its commands. One service a robot, not one for all: a
    /// subscriber's receive scans every publisher of its service, so one shared service
    /// made the world's collection of a step quadratic in the robots.
    pub fn commands(&self, id: RobotId) -> ServiceName {
        self.name(&format!("robot/{id}/commands"))
    }
    /// Agents to world: "a command is out" ([`crate::event::DATA`]).
    pub fn commands_ready(&self) -> ServiceName {
        self.name("world/commands-ready")
    }
}

/// The secret that names a run's ground-truth services: 32 hex digits.
#[derive(Clone, PartialEq, Eq)]
pub struct TruthKey(String);

impl std::fmt::Debug for TruthKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TruthKey(..)")
    }
}

/// Why a truth key was refused.
#[derive(Debug, thiserror::Error)]
pub enum TruthKeyError {
    #[error("{TRUTH_KEY_VAR} is not set: the world and the monitor share a secret that names the ground-truth topics (enclose-launch sets one; to start them by hand, export the same 32 hex digits to both)")]
    Missing,
    #[error("{TRUTH_KEY_VAR} must be 32 hex digits, got {0} characters")]
    Malformed(usize),
}

impl TruthKey {
    /// A new random key (from the operating system's generator).
    pub fn random() -> Self {
        let mut bytes = [0u8; 16];
        getrandom::fill(&mut bytes).expect("the operating system's random number generator");
        TruthKey(bytes.iter().map(|b| format!("{b:02x}")).collect())
    }

    /// Parses a key of 32 hex digits.
    pub fn parse(text: &str) -> Result<Self, TruthKeyError> {
        let t = text.trim();
        if t.len() == 32 && t.chars().all(|c| c.is_ascii_hexdigit()) {
            Ok(TruthKey(t.to_ascii_lowercase()))
        } else {
            Err(TruthKeyError::Malformed(t.len()))
        }
    }

    /// The key handed over in [`TRUTH_KEY_VAR`].
    pub fn from_env() -> Result<Self, TruthKeyError> {
        match std::env::var(TRUTH_KEY_VAR) {
            Ok(v) => Self::parse(&v),
            Err(_) => Err(TruthKeyError::Missing),
        }
    }

    /// The key as text (to hand it to a child process in [`TRUTH_KEY_VAR`]).
    pub fn expose(&self) -> &str {
        &self.0
    }
}

/// The ground-truth service names of run `run`, under its secret key.
#[derive(Debug, Clone)]
pub struct TruthNames {
    run: String,
    key: TruthKey,
}

impl TruthNames {
    pub fn new(run: &str, key: &TruthKey) -> Self {
        Self { run: run.to_string(), key: key.clone() }
    }

    fn name(&self, rest: &str) -> ServiceName {
        service(&self.run, &format!("truth-{}/{rest}", self.key.0))
    }

    /// World to monitor: the run announcement with the whole scenario (bincode, history 1).
    pub fn announcement(&self) -> ServiceName {
        self.name("announcement")
    }
    /// World to monitor: ground-truth frames (header + robot slice).
    pub fn frames(&self) -> ServiceName {
        self.name("frames")
    }
    /// World to monitor: frame wake-ups ([`crate::event::DATA`], [`crate::event::END`]).
    pub fn frames_ready(&self) -> ServiceName {
        self.name("frames-ready")
    }
    /// Monitor to world: "I drained my buffer".
    pub fn monitor_progress(&self) -> ServiceName {
        self.name("progress")
    }
    /// Monitor to world: the step of the last frame it has checked (history 1).
    pub fn monitor_checked(&self) -> ServiceName {
        self.name("checked")
    }
    /// World to monitor: the end-of-run report (bincode, history 1).
    pub fn report(&self) -> ServiceName {
        self.name("report")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_random_hex_and_name_services_apart() {
        let (a, b) = (TruthKey::random(), TruthKey::random());
        assert_ne!(a, b);
        assert!(TruthKey::parse(a.expose()).is_ok());
        assert!(matches!(TruthKey::parse("abc"), Err(TruthKeyError::Malformed(3))));
        assert!(TruthKey::parse(&"g".repeat(32)).is_err());
        let (x, y) = (TruthNames::new("r", &a), TruthNames::new("r", &b));
        assert_ne!(x.frames(), y.frames());
        assert!(x.frames().to_string().contains(a.expose()));
        assert!(!format!("{a:?}").contains(a.expose()), "Debug does not leak the key into logs");
    }
}
