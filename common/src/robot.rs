//! A robot's number: `i = 1..=n` as the paper writes it, in the logs, on the command
//! line and in every report. Arrays of per-robot state are 0-based; [`RobotId::index`]
//! and [`ByRobot`] are the one place the two meet, so that no `i + 1` or `id - 1` is
//! left to get wrong elsewhere.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::num::NonZeroU32;

/// Robot `i` of the paper, `1..=n` (never 0). On the wire and in JSON it is the plain
/// number.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(try_from = "u32", into = "u32")]
pub struct RobotId(NonZeroU32);

impl RobotId {
    /// Robot 1.
    pub const FIRST: RobotId = RobotId::nth(1);

    /// Robot `number`, or None for 0.
    pub const fn new(number: u32) -> Option<Self> {
        match NonZeroU32::new(number) {
            Some(n) => Some(Self(n)),
            None => None,
        }
    }

    /// Robot `number`, a constant known not to be 0 (in tests, examples); panics on 0.
    pub const fn nth(number: u32) -> Self {
        match Self::new(number) {
            Some(id) => id,
            None => panic!("robot numbers start at 1"),
        }
    }

    /// The robot at 0-based position `index` of the scenario's list (robot `index + 1`).
    ///
    /// Panics beyond `u32::MAX - 1` robots: validation caps `n` far below.
    pub fn from_index(index: usize) -> Self {
        let number = u32::try_from(index + 1).expect("a robot count within u32");
        Self(NonZeroU32::new(number).expect("index + 1 >= 1"))
    }

    /// Robots `1..=n`.
    pub fn all(n: usize) -> impl DoubleEndedIterator<Item = RobotId> + ExactSizeIterator + Clone {
        (0..n).map(Self::from_index)
    }

    /// Its 0-based position in per-robot arrays.
    pub fn index(self) -> usize {
        self.0.get() as usize - 1
    }

    /// Its number, as the paper, the logs and the messages write it.
    pub fn get(self) -> u32 {
        self.0.get()
    }

    /// Its next neighbour `i+` among `n` robots (robot 1 after robot n).
    pub fn next(self, n: usize) -> Self {
        Self::from_index((self.index() + 1) % n)
    }
}

/// The plain number, as everywhere else (logs list robots as `[4, 5]`).
impl fmt::Debug for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl fmt::Display for RobotId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

impl From<RobotId> for u32 {
    fn from(id: RobotId) -> u32 {
        id.get()
    }
}

/// Why a number is not a robot's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("robot numbers start at 1 (robot i of the paper, i = 1..n); 0 is none")]
pub struct ZeroRobot;

impl TryFrom<u32> for RobotId {
    type Error = ZeroRobot;
    fn try_from(number: u32) -> Result<Self, ZeroRobot> {
        Self::new(number).ok_or(ZeroRobot)
    }
}

impl std::str::FromStr for RobotId {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let number: u32 = s.parse().map_err(|e| format!("{s:?} is not a robot number: {e}"))?;
        Self::new(number).ok_or_else(|| ZeroRobot.to_string())
    }
}

/// Per-robot state kept in robot order (`[0]` is robot 1's), read by robot.
pub trait ByRobot<T> {
    /// Robot `id`'s entry.
    fn of(&self, id: RobotId) -> &T;
    /// Robot `id`'s entry, to change.
    fn of_mut(&mut self, id: RobotId) -> &mut T;
    /// Each entry with its robot.
    fn by_robot<'a>(&'a self) -> impl DoubleEndedIterator<Item = (RobotId, &'a T)> + ExactSizeIterator
    where
        T: 'a;
    /// Each entry, to change, with its robot.
    fn by_robot_mut<'a>(&'a mut self) -> impl DoubleEndedIterator<Item = (RobotId, &'a mut T)> + ExactSizeIterator
    where
        T: 'a;
}

impl<T> ByRobot<T> for [T] {
    fn of(&self, id: RobotId) -> &T {
        &self[id.index()]
    }
    fn of_mut(&mut self, id: RobotId) -> &mut T {
        &mut self[id.index()]
    }
    fn by_robot<'a>(&'a self) -> impl DoubleEndedIterator<Item = (RobotId, &'a T)> + ExactSizeIterator
    where
        T: 'a,
    {
        self.iter().enumerate().map(|(i, x)| (RobotId::from_index(i), x))
    }
    fn by_robot_mut<'a>(&'a mut self) -> impl DoubleEndedIterator<Item = (RobotId, &'a mut T)> + ExactSizeIterator
    where
        T: 'a,
    {
        self.iter_mut().enumerate().map(|(i, x)| (RobotId::from_index(i), x))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn zero_is_no_robot_anywhere() {
        assert_eq!(RobotId::new(0), None);
        assert!("0".parse::<RobotId>().unwrap_err().contains("start at 1"));
        assert!("-1".parse::<RobotId>().unwrap_err().contains("\"-1\""));
        assert!(serde_json::from_str::<RobotId>("0").is_err());
        assert_eq!(serde_json::to_string(&RobotId::new(7).unwrap()).unwrap(), "7", "the plain number in JSON");
    }

    #[test]
    fn per_robot_arrays_are_read_by_robot() {
        let mut v = ['a', 'b', 'c'];
        let two = RobotId::new(2).unwrap();
        assert_eq!(*v.of(two), 'b');
        *v.of_mut(RobotId::FIRST) = 'z';
        let seen: Vec<(u32, char)> = v.by_robot().map(|(id, c)| (id.get(), *c)).collect();
        assert_eq!(seen, [(1, 'z'), (2, 'b'), (3, 'c')]);
        assert_eq!(RobotId::all(3).map(RobotId::get).collect::<Vec<_>>(), [1, 2, 3]);
        assert_eq!(two.to_string(), "2");
    }

    proptest! {
        #[test]
        fn index_and_number_round_trip_and_the_ring_closes(i in 0usize..100_000, n in 1usize..1_000) {
            let id = RobotId::from_index(i);
            prop_assert_eq!(id.index(), i);
            prop_assert_eq!(id.get() as usize, i + 1);
            prop_assert_eq!(RobotId::new(id.get()), Some(id));
            let on_ring = RobotId::from_index(i % n);
            let next = on_ring.next(n);
            prop_assert_eq!(next.index(), (i % n + 1) % n);
            // n steps round the ring come back.
            let mut at = on_ring;
            for _ in 0..n.min(50) { at = at.next(n); }
            if n <= 50 { prop_assert_eq!(at, on_ring); }
        }
    }
}
