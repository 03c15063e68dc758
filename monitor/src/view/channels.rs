//! The run's Foxglove channels on one [`Context`], whatever sink (MCAP file, WebSocket
//! server) the context feeds.

use super::scene::{SceneGeometry, Timeline};
use super::signals::{Placement, RobotState};
use crate::checks::RobotMargins;
use enclose_common::RobotId;
use enclose_truth::scenario::Scenario;
use enclose_truth::world_to_monitor::Frame;
use foxglove::messages::{log, FrameTransforms, Log, SceneUpdate};
use foxglove::{Channel, Context};
use std::sync::Arc;

/// The scene, the frames, every robot's state and the events, with what drawing them
/// needs.
pub struct RunChannels {
    scene: Channel<SceneUpdate>,
    transforms: Channel<FrameTransforms>,
    robots: Vec<Channel<RobotState>>,
    events: Channel<Log>,
    geometry: SceneGeometry,
    /// Per robot, the bounds of `e_rho` that (6) allows: `(rho_lo - r_des, rho_hi - r_des)`.
    bounds: Vec<(f64, f64)>,
    timeline: Timeline,
}

/// Topic of robot `id`'s state.
pub fn robot_topic(id: RobotId) -> String {
    format!("/robot/{id}/state")
}

impl RunChannels {
    /// The channels of a run of `scenario` on `ctx`, stamped on `timeline`.
    pub fn new(ctx: &Arc<Context>, scenario: &Scenario, timeline: Timeline) -> Self {
        let n = scenario.robot_count();
        let bounds = RobotId::all(n)
            .map(|id| {
                let p = scenario.robot_params(id);
                (p.rho_min - p.desired_radius, p.rho_max - p.desired_radius)
            })
            .collect();
        Self {
            scene: ctx.channel_builder("/scene").build(),
            transforms: ctx.channel_builder("/tf").build(),
            robots: RobotId::all(n).map(|id| ctx.channel_builder(robot_topic(id)).build()).collect(),
            events: ctx.channel_builder("/events").build(),
            geometry: SceneGeometry::new(scenario, timeline),
            bounds,
            timeline,
        }
    }

    /// Stamps from here on with `timeline`.
    pub fn set_timeline(&mut self, timeline: Timeline) {
        self.timeline = timeline;
        self.geometry.set_timeline(timeline);
    }

    /// How simulated time is stamped.
    pub fn timeline(&self) -> Timeline {
        self.timeline
    }

    /// Logs `frame` (with its margins, robot order): the scene and every robot's state.
    pub fn log_frame(&self, frame: &Frame, margins: &[RobotMargins]) {
        let (t, stamp) = (frame.header.time, self.timeline.ns(frame.header.time));
        self.scene.log_with_time(&self.geometry.update(frame, margins), stamp);
        self.transforms.log_with_time(&self.geometry.transforms(frame), stamp);
        let at = Placement { offset: self.geometry.offset(), target: frame.header.target };
        for (((m, truth), channel), bounds) in margins.iter().zip(&frame.robots).zip(&self.robots).zip(&self.bounds) {
            channel.log_with_time(&RobotState::new(t, frame.header.step, m, truth, *bounds, &at), stamp);
        }
    }

    /// Logs an event at simulated time `t`.
    pub fn log_event(&self, t: f64, level: log::Level, message: String) {
        let entry = Log { timestamp: Some(self.timeline.timestamp(t)), level: level as i32, message, name: "enclose".into(), ..Default::default() };
        self.events.log_with_time(&entry, self.timeline.ns(t));
    }
}
