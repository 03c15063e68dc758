//! Outages seen from ground truth: when the world stopped a robot, how long it stayed
//! stopped, and how long after it came back its errors needed to be inside its distance
//! bounds (6) and, for a follower, its included-angle bounds (11) and funnel (14) again.

use crate::checks::RobotMargins;
use enclose_common::RobotId;
use enclose_truth::world_to_monitor::Frame;
use serde::{Deserialize, Serialize};

/// One outage of one robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    pub robot: RobotId,
    /// First and last step in which the world stopped the robot.
    pub first_step: u64,
    pub last_step: u64,
    pub outage_steps: u64,
    /// Simulated time the robot was back under its own command (s).
    pub resumed_t: Option<f64>,
    /// Simulated time from `resumed_t` until every margin of the robot was positive (s).
    pub recovery_seconds: Option<f64>,
    /// Robot-steps of true collisions (any robot) from the outage's start until recovery.
    pub collision_steps: u64,
}

/// Tracks outages frame by frame.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct FaultTracker {
    records: Vec<FaultRecord>,
    /// Index into `records` of each robot's outage not yet recovered.
    open: Vec<Option<usize>>,
}

fn inside(m: &RobotMargins, leader: bool) -> bool {
    m.distance_margin > 0.0 && (leader || (m.angle_margin > 0.0 && m.funnel_margin > 0.0))
}

impl FaultTracker {
    /// Whether a state read back from a checkpoint can be folded into: each open outage
    /// points at a record, and there are at most `n` robots.
    pub fn is_consistent(&self, n: usize) -> bool {
        self.open.len() <= n && self.open.iter().flatten().all(|&k| k < self.records.len())
    }

    /// Folds in one frame.
    pub fn add(&mut self, frame: &Frame, margins: &[RobotMargins], leader: RobotId) {
        if self.open.len() < margins.len() {
            self.open.resize(margins.len(), None);
        }
        let step = frame.header.step;
        let t = frame.header.time;
        let colliding = margins.iter().filter(|m| m.clearance() < 0.0).count() as u64;
        for (i, (m, r)) in margins.iter().zip(&frame.robots).enumerate() {
            let stopped = r.fallback != 0;
            match (self.open[i], stopped) {
                (None, true) => self.add_single(i, step),
                (Some(k), true) => {
                    if self.records[k].resumed_t.is_some() {
                        // Stopped again before recovering: a new outage.
                        self.add_single(i, step);
                    } else {
                        let rec = &mut self.records[k];
                        rec.last_step = step;
                        rec.outage_steps += 1;
                    }
                }
                (Some(k), false) => {
                    let rec = &mut self.records[k];
                    let resumed = *rec.resumed_t.get_or_insert(t);
                    if inside(m, m.robot == leader) {
                        rec.recovery_seconds = Some(t - resumed);
                        self.open[i] = None;
                    }
                }
                (None, false) => {}
            }
        }
        for k in self.open.iter().flatten() {
            self.records[*k].collision_steps += colliding;
        }
    }

    fn add_single(&mut self, i: usize, step: u64) {
        self.records.push(FaultRecord {
            robot: RobotId::from_index(i),
            first_step: step,
            last_step: step,
            outage_steps: 1,
            resumed_t: None,
            recovery_seconds: None,
            collision_steps: 0,
        });
        self.open[i] = Some(self.records.len() - 1);
    }

    pub fn records(&self) -> &[FaultRecord] {
        &self.records
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_truth::world_to_monitor::{FrameHeader, RobotTruth};

    fn margins(ok: bool) -> RobotMargins {
        let v = if ok { 1.0 } else { -1.0 };
        RobotMargins {
            robot: RobotId::nth(1),
            rho: 5.0,
            e_rho: 0.0,
            distance_margin: 1.0,
            alpha: 1.0,
            e_alpha: 0.0,
            angle_margin: v,
            funnel_lo: -0.1,
            funnel_hi: 0.1,
            funnel_margin: v,
            obstacle_margin: 1.0,
            clearance_robots: 1.0,
            clearance_obstacles: 1.0,
            clearance_target: 1.0,
            vhat: [0.0; 2],
            vhat_error: 0.0,
        }
    }

    fn frame(step: u64, stopped: bool) -> Frame {
        let header = FrameHeader { step, time: step as f64 * 0.1, robot_count: 1, ..Default::default() };
        Frame { header, robots: vec![RobotTruth { fallback: stopped as u32, ..Default::default() }] }
    }

    #[test]
    fn outage_then_recovery_is_timed_from_the_restart() {
        let mut f = FaultTracker::default();
        // steps 0-1 fine, 2-4 stopped, 5-7 back but outside its bounds, 8 inside.
        let script = [(false, true), (false, true), (true, false), (true, false), (true, false), (false, false), (false, false), (false, false), (false, true)];
        for (k, (stopped, ok)) in script.iter().enumerate() {
            f.add(&frame(k as u64, *stopped), &[margins(*ok)], RobotId::nth(2));
        }
        let r = &f.records()[0];
        assert_eq!(f.records().len(), 1);
        assert_eq!((r.first_step, r.last_step, r.outage_steps), (2, 4, 3));
        assert!((r.resumed_t.unwrap() - 0.5).abs() < 1e-12);
        assert!((r.recovery_seconds.unwrap() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn an_unrecovered_outage_has_no_recovery_time() {
        let mut f = FaultTracker::default();
        f.add(&frame(0, true), &[margins(false)], RobotId::nth(2));
        f.add(&frame(1, false), &[margins(false)], RobotId::nth(2));
        assert_eq!(f.records()[0].recovery_seconds, None);
    }

    #[test]
    fn a_tracker_read_back_must_point_at_its_own_records() {
        assert!(FaultTracker::default().is_consistent(5));
        let dangling = FaultTracker { records: Vec::new(), open: vec![None, Some(0)] };
        assert!(!dangling.is_consistent(5), "an open outage without its record would panic on the next frame");
        let too_many = FaultTracker { records: Vec::new(), open: vec![None; 6] };
        assert!(!too_many.is_consistent(5));
    }
}
