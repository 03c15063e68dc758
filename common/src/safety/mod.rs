//! The safety layer every agent runs after the paper's law: from its proximity sensor
//! only, the smallest change of the command that keeps its disc clear of every other disc
//! over the hold ([`filter`]), with the motion of each disc estimated from successive
//! readings ([`tracker`]). `../shared/SAFETY-NOTES.md` has the background.

pub mod filter;
pub mod qp;
pub mod tracker;

pub use filter::{Action, FilterParams, Filtered, Neighbour};

use crate::brief::RobotBrief;
use crate::msg::world_to_agent::SensorReading;
use crate::Vec2;
use qp::HalfPlane;
use tracker::DiscTracker;

impl FilterParams {
    /// The filter of the robot `brief` describes.
    pub fn of(brief: &RobotBrief) -> Self {
        let (p, s) = (&brief.params, &brief.safety);
        FilterParams {
            hold: brief.step,
            rate: s.rate,
            distance: s.distance,
            range: s.proximity_range,
            radius: p.radius,
            offset: brief.sensor_offset,
            max_speed: p.max_speed,
            max_turn_rate: p.max_turn_rate,
        }
    }
}

/// One robot's safety layer: its filter, the discs it tracks and its scratch space.
#[derive(Debug, Clone)]
pub struct SafetyLayer {
    params: FilterParams,
    tracker: DiscTracker,
    neighbours: Vec<Neighbour>,
    planes: Vec<HalfPlane>,
}

impl SafetyLayer {
    pub fn new(params: FilterParams) -> Self {
        Self { params, tracker: DiscTracker::default(), neighbours: Vec::new(), planes: Vec::new() }
    }

    /// Forgets the tracked discs (a fresh start).
    pub fn reset(&mut self) {
        self.tracker.reset();
    }

    /// Filters the law's command `nominal = (v, omega)` for `reading`, with the robot's
    /// dead-reckoned sensor point at `own` (odometry frame, m).
    pub fn apply(&mut self, reading: &SensorReading, own: Vec2, nominal: (f64, f64)) -> Filtered {
        let discs = reading.proximity_discs();
        self.tracker.update(reading.time, own, discs, self.params.hold, &mut self.neighbours);
        // With more discs in range than the reading holds, the nearest are given: nothing
        // unseen lies nearer than the farthest of them.
        let horizon = if reading.proximity_overflow != 0 {
            let gap = |n: &Neighbour| n.offset.norm() - self.params.radius - n.radius;
            self.neighbours.iter().map(gap).fold(0.0, f64::max)
        } else {
            self.params.range
        };
        filter::filter(&self.params, reading.heading, nominal, &self.neighbours, horizon, &mut self.planes)
    }
}
