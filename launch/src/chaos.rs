//! The fault schedule (`--chaos`) and the restart policy (`--restart`): their syntax, and
//! the plan of kills and restarts a seed gives, in exact world steps.

use enclose_common::RobotId;
use enclose_world::gate::{Gate, GateAction};
use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};

/// Which processes the schedule kills.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// A random robot's agent.
    Agents,
    Monitor,
    World,
    /// A random agent, the world or the monitor.
    Any,
    /// Robot I's agent.
    Agent(RobotId),
}

/// `--chaos kill-every=S[,down=S][,seed=N][,target=T][,until=S]`, times in simulated
/// seconds (`down` of the world in wall seconds: simulated time stands still while it is
/// down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChaosSpec {
    pub every: f64,
    pub down: f64,
    pub seed: u64,
    pub target: Target,
    pub until: Option<f64>,
}

fn seconds(key: &str, value: &str) -> Result<f64, String> {
    let v = value.strip_suffix('s').unwrap_or(value);
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() && (0.0..=MAX_SECONDS).contains(&x) && !v.starts_with('+') => Ok(x),
        _ => Err(format!("{key} needs a number of seconds, got '{value}' (from 0 to {MAX_SECONDS:e})")),
    }
}

/// Longest time a schedule or a policy may name (about 31 years).
const MAX_SECONDS: f64 = 1e9;

impl ChaosSpec {
    /// Parses the `--chaos` value (a clap value parser: errors exit with status 2).
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut spec = ChaosSpec { every: f64::NAN, down: 2.0, seed: 1, target: Target::Agents, until: None };
        for item in text.split(',') {
            let (key, value) = item.split_once('=').unwrap_or((item, ""));
            match key {
                "kill-every" => spec.every = seconds(key, value)?,
                "down" => spec.down = seconds(key, value)?,
                "until" => spec.until = Some(seconds(key, value)?),
                "seed" => spec.seed = value.parse().map_err(|_| format!("seed must be a whole number, got '{value}'"))?,
                "target" => spec.target = Target::parse(value)?,
                _ => return Err(format!("unknown --chaos item '{item}' (kill-every=S,down=S,seed=N,target=T,until=S)")),
            }
        }
        if spec.every.is_nan() {
            return Err("--chaos needs kill-every=S".into());
        }
        if spec.every <= 0.0 {
            return Err(format!("kill-every must be more than 0 s, got {}", spec.every));
        }
        Ok(spec)
    }
}

impl Target {
    fn parse(value: &str) -> Result<Self, String> {
        let bad = || format!("--chaos target must be agents, monitor, world, any or agent-I, got '{value}'");
        Ok(match value {
            "agents" => Target::Agents,
            "monitor" => Target::Monitor,
            "world" => Target::World,
            "any" => Target::Any,
            _ => match value.strip_prefix("agent-").and_then(|i| i.parse::<RobotId>().ok()) {
                Some(i) => Target::Agent(i),
                None => return Err(bad()),
            },
        })
    }
}

/// `--restart no | on-failure[,max=N][,backoff=S]` (backoff in wall seconds).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RestartPolicy {
    pub on_failure: bool,
    pub max: u32,
    pub backoff: f64,
}

impl RestartPolicy {
    pub const NO: RestartPolicy = RestartPolicy { on_failure: false, max: 5, backoff: 1.0 };

    /// Parses the `--restart` value (a clap value parser).
    pub fn parse(text: &str) -> Result<Self, String> {
        let mut items = text.split(',');
        let mut p = RestartPolicy::NO;
        match items.next() {
            Some("no") if text == "no" => return Ok(p),
            Some("on-failure") => p.on_failure = true,
            _ => return Err(format!("--restart must be 'no' or 'on-failure[,max=N][,backoff=S]', got '{text}'")),
        }
        for item in items {
            let (key, value) = item.split_once('=').unwrap_or((item, ""));
            match key {
                "max" => p.max = value.parse().map_err(|_| format!("--restart max must be a whole number, got '{value}'"))?,
                "backoff" => p.backoff = seconds("backoff", value)?,
                _ => return Err(format!("unknown --restart item '{item}'")),
            }
        }
        Ok(p)
    }
}

/// A process of the run, as the schedule and the supervisor name it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Proc {
    World,
    Monitor,
    Agent(RobotId),
    /// A bridge to agents on other hosts (`--hosts`): 0 on the world's host, k on the
    /// k-th host of the file.
    Bridge(usize),
}

impl std::fmt::Display for Proc {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Proc::World => f.write_str("world"),
            Proc::Monitor => f.write_str("monitor"),
            Proc::Agent(i) => write!(f, "agent-{i}"),
            Proc::Bridge(0) => f.write_str("bridge-world"),
            Proc::Bridge(k) => write!(f, "bridge-host-{k}"),
        }
    }
}

/// One planned kill: `victim` at world step `step`, back at `back` (agents and the
/// monitor: a world step; the world: after `down` wall seconds, so None).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Kill {
    pub step: u64,
    pub victim: Proc,
    pub back: Option<u64>,
}

/// The kills `spec` gives for a run of `robots` robots, `duration` simulated seconds at
/// `step` s per step and `per_control` steps per control period: one every `every`
/// seconds (no earlier than the last victim's return), none at or after `until` nor less
/// than `down` before the end, each kill and return at a control instant; victims from a
/// ChaCha8 generator seeded with `seed`, so the same spec gives the same plan on any
/// machine.
pub fn plan(spec: &ChaosSpec, robots: usize, duration: f64, step: f64, per_control: u64) -> Vec<Kill> {
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let last = (duration - spec.down).min(spec.until.unwrap_or(f64::INFINITY));
    let period = per_control.max(1);
    let at = |t: f64| (t / (step * period as f64)).round() as u64 * period;
    let mut kills = Vec::new();
    let mut free_from = 0u64;
    for n in 1.. {
        let t = n as f64 * spec.every;
        if t >= last {
            break;
        }
        let victim = match spec.target {
            // Drawn as ever from 1..=n (the same draws, the same schedule as before RobotId).
            Target::Agents => Proc::Agent(RobotId::from_index(rng.random_range(1..=robots) - 1)),
            Target::Monitor => Proc::Monitor,
            Target::World => Proc::World,
            Target::Agent(i) => Proc::Agent(i),
            Target::Any => match rng.random_range(0..robots + 2) {
                0 => Proc::World,
                1 => Proc::Monitor,
                i => Proc::Agent(RobotId::from_index(i - 2)),
            },
        };
        let kill_step = at(t).max(free_from);
        if kill_step as f64 * step >= last {
            break;
        }
        // Down for one control period at least, so that a return never shares its kill's gate.
        let back = (victim != Proc::World).then(|| kill_step + at(spec.down).max(period));
        // The next victim falls no earlier than this one's return (for the world: the
        // next control instant, since simulated time stands still while it is down). So a
        // return and the next kill share a gate whenever `down` >= `kill-every`: the gate
        // settles that (`enclose_world::gate::settle`).
        free_from = back.unwrap_or(kill_step + period);
        kills.push(Kill { step: kill_step, victim, back });
    }
    kills
}

/// The world's gates for `kills`: each kill, and each return of an agent or the monitor.
pub fn gates(kills: &[Kill]) -> Vec<Gate> {
    let mut out = Vec::new();
    for k in kills {
        let (down, up) = match k.victim {
            Proc::World => (GateAction::WorldDown, None),
            Proc::Monitor => (GateAction::MonitorDown, Some(GateAction::MonitorUp)),
            Proc::Agent(robot) => (GateAction::AgentDown { robot }, Some(GateAction::AgentUp { robot })),
            // The schedule never kills a bridge (its faults are the user's: kill -9, a cut link).
            Proc::Bridge(_) => continue,
        };
        out.push(Gate { step: k.step, action: down });
        if let (Some(back), Some(up)) = (k.back, up) {
            out.push(Gate { step: back, action: up });
        }
    }
    out.sort_by_key(|g| g.step);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_name_what_is_wrong() {
        let s = ChaosSpec::parse("kill-every=10s,down=2s,seed=7").unwrap();
        assert_eq!(s, ChaosSpec { every: 10.0, down: 2.0, seed: 7, target: Target::Agents, until: None });
        let s = ChaosSpec::parse("kill-every=4,target=agent-3,until=13s").unwrap();
        assert_eq!((s.target, s.until), (Target::Agent(RobotId::nth(3)), Some(13.0)));
        for (bad, message) in [
            ("down=1s", "--chaos needs kill-every=S"),
            ("kill-every=soon", "kill-every needs a number of seconds, got 'soon'"),
            ("kill-every=1s,foo=1", "unknown --chaos item 'foo=1'"),
            ("kill-every=1s,until=x", "until needs a number of seconds, got 'x'"),
            ("kill-every=1s,target=agent-0", "got 'agent-0'"),
            ("kill-every=-1", "kill-every needs a number of seconds, got '-1'"),
            ("kill-every=0", "more than 0 s"),
        ] {
            assert!(ChaosSpec::parse(bad).unwrap_err().contains(message), "{bad}");
        }
        assert_eq!(RestartPolicy::parse("no").unwrap(), RestartPolicy::NO);
        let p = RestartPolicy::parse("on-failure,max=2,backoff=0.2s").unwrap();
        assert_eq!((p.on_failure, p.max, p.backoff), (true, 2, 0.2));
        assert!(RestartPolicy::parse("always").unwrap_err().contains("got 'always'"));
        assert!(RestartPolicy::parse("no,max=2").is_err());
    }

    #[test]
    fn the_plan_is_exact_in_steps_and_the_same_for_a_seed() {
        let spec = ChaosSpec::parse("kill-every=10s,down=2s,seed=7").unwrap();
        let a = plan(&spec, 5, 200.0, 1e-4, 1);
        assert_eq!(a, plan(&spec, 5, 200.0, 1e-4, 1), "same seed, same plan");
        assert_eq!(a.len(), 19, "10, 20, ... 190 s: none less than down = 2 s before the end");
        for (i, k) in a.iter().enumerate() {
            assert_eq!(k.step, (i as u64 + 1) * 100_000);
            assert_eq!(k.back, Some(k.step + 20_000));
            assert!(matches!(k.victim, Proc::Agent(r) if (1..=5).contains(&r.get())));
        }
        let other = plan(&ChaosSpec { seed: 8, ..spec }, 5, 200.0, 1e-4, 1);
        assert_ne!(a.iter().map(|k| k.victim).collect::<Vec<_>>(), other.iter().map(|k| k.victim).collect::<Vec<_>>());
        // until= cuts the schedule; a long down time delays the next kill to the return.
        let s = ChaosSpec::parse("kill-every=4s,down=5s,seed=3,until=13s,target=monitor").unwrap();
        let steps: Vec<(u64, Option<u64>)> = plan(&s, 5, 22.0, 1e-4, 1).iter().map(|k| (k.step, k.back)).collect();
        assert_eq!(steps, vec![(40_000, Some(90_000)), (90_000, Some(140_000))]);
        let g = gates(&plan(&s, 5, 22.0, 1e-4, 1));
        assert_eq!(g.iter().map(|g| g.step).collect::<Vec<_>>(), vec![40_000, 90_000, 90_000, 140_000]);
        // The world comes back in wall time: no return gate, the next kill the step after.
        let w = plan(&ChaosSpec::parse("kill-every=2s,down=0.5s,target=world").unwrap(), 5, 7.0, 1e-4, 1);
        assert_eq!(w.iter().map(|k| (k.step, k.back)).collect::<Vec<_>>(), vec![(20_000, None), (40_000, None), (60_000, None)]);
        assert_eq!(gates(&w).len(), 3);
        // With a control period of 30 steps, kills and returns fall on control instants.
        let c = plan(&ChaosSpec::parse("kill-every=1s,down=0.25s").unwrap(), 5, 4.0, 1e-4, 30);
        assert!(c.iter().all(|k| k.step % 30 == 0 && k.back.is_some_and(|b| b % 30 == 0)), "{c:?}");
        assert_eq!(c[0].step, 9_990, "1 s is the control instant nearest to step 10 000");
        // A down time shorter than a control period still lasts one, on control instants.
        let z = plan(&ChaosSpec::parse("kill-every=1s,down=0,target=agent-1").unwrap(), 5, 4.0, 1e-4, 30);
        assert!(z.iter().all(|k| k.back == Some(k.step + 30)), "{z:?}");
        let w = plan(&ChaosSpec::parse("kill-every=0.001s,down=0,target=world").unwrap(), 5, 0.02, 1e-4, 30);
        assert!(w.windows(2).all(|p| p[1].step - p[0].step == 30), "the world's next kill one control period on: {w:?}");
    }

    #[test]
    fn with_kill_every_equal_to_down_returns_and_kills_share_gates_and_settle() {
        use enclose_world::gate::{settle, GateAction};
        // 50 robots, 40 s: kills at 2, 4, ... 36 s, each return on the next kill's step.
        let spec = ChaosSpec::parse("kill-every=2s,down=2s,seed=7").unwrap();
        let kills = plan(&spec, 50, 40.0, 1e-4, 1);
        assert_eq!(kills.len(), 18);
        for w in kills.windows(2) {
            assert_eq!(w[0].back, Some(w[1].step), "{w:?}");
        }
        let mut by_step: std::collections::BTreeMap<u64, Vec<GateAction>> = Default::default();
        for g in gates(&kills) {
            by_step.entry(g.step).or_default().push(g.action);
        }
        for (step, actions) in &by_step {
            let settled = settle(actions);
            // Never a return followed by a kill of the same agent: the world would wait
            // for an agent killed before it could answer.
            for (i, a) in settled.iter().enumerate() {
                let killed_later = settled[i + 1..].iter().any(|b| b.peer() == a.peer() && !b.is_return());
                assert!(!(a.is_return() && killed_later), "step {step}: {settled:?}");
            }
        }
        // A schedule that draws the same victim twice in a row (agent-3, always): each
        // inner gate is only the kill, the agent stays down from the first kill to the last return.
        let same = plan(&ChaosSpec::parse("kill-every=2s,down=2s,target=agent-3").unwrap(), 5, 10.0, 1e-4, 1);
        let g = gates(&same);
        let at = |s: u64| settle(&g.iter().filter(|g| g.step == s).map(|g| g.action).collect::<Vec<_>>());
        assert_eq!(same.iter().map(|k| k.step).collect::<Vec<_>>(), vec![20_000, 40_000, 60_000]);
        assert_eq!(at(40_000), vec![GateAction::AgentDown { robot: RobotId::nth(3) }]);
        assert_eq!(at(60_000), vec![GateAction::AgentDown { robot: RobotId::nth(3) }]);
        assert_eq!(at(80_000), vec![GateAction::AgentUp { robot: RobotId::nth(3) }]);
    }
}
