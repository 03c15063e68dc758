//! Which remote agents the world's host treats as alive: those a host of agents last
//! said were subscribed, while that host is heard from. A host not heard for
//! [`Presence::lost_after`] (bridge killed, link cut) has lost all its agents at once.

use crate::wire::HostAlive;
use enclose_common::RobotId;
use std::collections::{BTreeMap, BTreeSet};
use std::time::{Duration, Instant};

/// How often a host of agents says which of its agents are alive.
pub const HEARTBEAT: Duration = Duration::from_millis(50);

/// Silence after which a host of agents counts as lost (ten heartbeats).
pub const LOST_AFTER: Duration = Duration::from_millis(500);

struct Host {
    last: Instant,
    /// Carried robots the host runs, and those of them alive.
    serves: BTreeSet<RobotId>,
    live: BTreeSet<RobotId>,
    /// Robots it named that this bridge does not carry (said once).
    foreign: BTreeSet<RobotId>,
    lost: bool,
}

/// What one heartbeat or silence changed, for the log.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Change {
    /// A host first heard, or heard again after it was lost.
    HostUp { host: String },
    /// A host silent for [`LOST_AFTER`].
    HostLost { host: String, robots: Vec<RobotId> },
    /// A host named robots this bridge does not carry (ignored).
    Foreign { host: String, robots: Vec<RobotId> },
}

/// What the readings' side of the bridge needs, copied out under the lock.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Snapshot {
    /// [`Presence::live`].
    pub live: BTreeSet<RobotId>,
    /// The host of each robot of [`Presence::hosted`].
    pub host_of: BTreeMap<RobotId, String>,
}

/// The world-side bridge's view of the hosts of agents.
pub struct Presence {
    /// The robots this bridge carries (whose agents run elsewhere).
    carried: BTreeSet<RobotId>,
    hosts: BTreeMap<String, Host>,
    pub lost_after: Duration,
}

impl Presence {
    pub fn new(carried: impl IntoIterator<Item = RobotId>) -> Self {
        Self { carried: carried.into_iter().collect(), hosts: BTreeMap::new(), lost_after: LOST_AFTER }
    }

    /// A heartbeat from a host, at `now`.
    pub fn heard(&mut self, alive: &HostAlive, now: Instant) -> Vec<Change> {
        let mut changes = Vec::new();
        let carried = |r: &RobotId| self.carried.contains(r);
        let (serves, foreign): (BTreeSet<RobotId>, BTreeSet<RobotId>) = alive.serves.iter().filter_map(|&r| RobotId::new(r)).partition(carried);
        let live = alive.live.iter().filter_map(|&r| RobotId::new(r)).filter(|r| serves.contains(r)).collect();
        let host = self.hosts.entry(alive.host.clone()).or_insert_with(|| Host {
            last: now,
            serves: BTreeSet::new(),
            live: BTreeSet::new(),
            foreign: BTreeSet::new(),
            lost: true,
        });
        if host.lost {
            changes.push(Change::HostUp { host: alive.host.clone() });
        }
        if !foreign.is_empty() && foreign != host.foreign {
            changes.push(Change::Foreign { host: alive.host.clone(), robots: foreign.iter().copied().collect() });
        }
        *host = Host { last: now, serves, live, foreign, lost: false };
        changes
    }

    /// Marks hosts silent since `now - lost_after` as lost.
    pub fn expire(&mut self, now: Instant) -> Vec<Change> {
        let mut changes = Vec::new();
        for (name, h) in &mut self.hosts {
            if !h.lost && now.duration_since(h.last) >= self.lost_after {
                h.lost = true;
                changes.push(Change::HostLost { host: name.clone(), robots: h.live.iter().copied().collect() });
                h.live.clear();
            }
        }
        changes
    }

    /// The carried robots whose agents are alive: on a host heard from, which said so. A
    /// robot two hosts claim is alive if either says so (the world sees one subscriber).
    pub fn live(&self) -> BTreeSet<RobotId> {
        self.hosts.values().filter(|h| !h.lost).flat_map(|h| h.live.iter().copied()).collect()
    }

    /// [`Snapshot`] of now.
    pub fn snapshot(&self) -> Snapshot {
        let host_of = self.hosted().into_iter().filter_map(|r| self.host_of(r).map(|h| (r, h.to_string()))).collect();
        Snapshot { live: self.live(), host_of }
    }

    /// The host heard from that runs carried robot `robot`.
    pub fn host_of(&self, robot: RobotId) -> Option<&str> {
        self.hosts.iter().find(|(_, h)| !h.lost && h.serves.contains(&robot)).map(|(name, _)| name.as_str())
    }

    /// The carried robots some host heard from runs, alive or not (an agent subscribes
    /// to its readings only once it has its brief): their briefs go there.
    pub fn hosted(&self) -> BTreeSet<RobotId> {
        self.hosts.values().filter(|h| !h.lost).flat_map(|h| h.serves.iter().copied()).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alive(host: &str, live: &[u32], _beat: u64) -> HostAlive {
        HostAlive { host: host.into(), serves: vec![3, 4, 5], live: live.to_vec(), sent_ns: 1, clock: None }
    }

    fn ids(numbers: &[u32]) -> Vec<RobotId> {
        numbers.iter().map(|&n| RobotId::nth(n)).collect()
    }

    fn set(numbers: &[u32]) -> BTreeSet<RobotId> {
        ids(numbers).into_iter().collect()
    }

    #[test]
    fn a_host_s_agents_are_alive_while_it_is_heard_and_lost_together() {
        let t0 = Instant::now();
        let mut p = Presence::new(ids(&[3, 4, 5]));
        assert_eq!(p.heard(&alive("b", &[3, 5], 0), t0), vec![Change::HostUp { host: "b".into() }]);
        assert_eq!(p.live(), set(&[3, 5]));
        assert_eq!(p.hosted(), set(&[3, 4, 5]), "robot 4 is not alive but gets its brief");
        assert_eq!((p.host_of(RobotId::nth(4)), p.host_of(RobotId::nth(1))), (Some("b"), None));
        assert_eq!(p.snapshot().host_of.keys().copied().collect::<Vec<_>>(), ids(&[3, 4, 5]));
        assert!(p.heard(&alive("b", &[3, 4, 5], 1), t0 + HEARTBEAT).is_empty());
        assert!(p.expire(t0 + HEARTBEAT + LOST_AFTER / 2).is_empty(), "not yet");
        let lost = p.expire(t0 + HEARTBEAT + LOST_AFTER);
        assert_eq!(lost, vec![Change::HostLost { host: "b".into(), robots: ids(&[3, 4, 5]) }]);
        assert!(p.live().is_empty() && p.hosted().is_empty() && p.host_of(RobotId::nth(4)).is_none());
        assert!(p.expire(t0 + 10 * LOST_AFTER).is_empty(), "lost once");
        assert_eq!(p.heard(&alive("b", &[4], 0), t0 + 10 * LOST_AFTER), vec![Change::HostUp { host: "b".into() }]);
        assert_eq!(p.live(), set(&[4]));
    }

    #[test]
    fn robots_this_bridge_does_not_carry_are_ignored_and_said_once() {
        let t0 = Instant::now();
        let mut p = Presence::new(ids(&[4]));
        let c = p.heard(&alive("b", &[3, 4], 0), t0);
        assert!(c.contains(&Change::Foreign { host: "b".into(), robots: ids(&[3, 5]) }), "{c:?}");
        assert_eq!((p.live(), p.hosted()), (set(&[4]), set(&[4])));
        assert!(p.heard(&alive("b", &[3, 4], 1), t0).is_empty(), "said once");
    }
}
