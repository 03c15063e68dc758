//! Time series kept for the plots, sampled at a fixed interval of simulated time.

use crate::checks::RobotMargins;
use enclose_common::RobotId;
use enclose_truth::world_to_monitor::Frame;

/// One sample of every series.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotSample {
    pub t: f64,
    /// Robot positions `(x, y)` (m), index 0 = robot 1.
    pub robots: Vec<(f64, f64)>,
    pub target: (f64, f64),
    /// Obstacle centres `(x, y)` and radii (m).
    pub obstacles: Vec<(f64, f64, f64)>,
    /// `e_rho` per robot (m).
    pub e_rho: Vec<f64>,
    /// `e_alpha` per robot (rad); NaN for the leader.
    pub e_alpha: Vec<f64>,
    /// Funnel `(-Omega_lo, Omega_hi)` (rad), from the first follower.
    pub funnel: (f64, f64),
    /// `v` (m/s) and `omega` (rad/s) per robot.
    pub v: Vec<f64>,
    pub omega: Vec<f64>,
}

/// Everything the figures need.
#[derive(Debug, Clone, PartialEq)]
pub struct PlotData {
    /// Scenario name, for titles.
    pub title: String,
    /// The leader.
    pub leader: RobotId,
    /// Bounds of the distance error (8): `(-e_rho_lo, e_rho_hi)` (m), of robot 1.
    pub distance_bounds: (f64, f64),
    /// Hard angle-error bounds (13): `(-e_alpha_lo, e_alpha_hi)` (rad), of robot 1.
    pub angle_bounds: (f64, f64),
    pub samples: Vec<PlotSample>,
    /// A real-time run's latency distribution (none in lockstep: no latency figure).
    pub latency: Option<LatencyPlot>,
}

/// The latency histogram of a real-time run and what is marked on it (simulated ms).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LatencyPlot {
    pub speed: f64,
    pub control_period_ms: f64,
    /// Width of a bin.
    pub bin_ms: f64,
    /// `(upper bound of the bin, commands)`.
    pub bins: Vec<(f64, u64)>,
    pub p50: f64,
    pub p99: f64,
}

impl LatencyPlot {
    /// From a run report's timing, if it has any latency.
    pub fn of(t: &enclose_truth::world_to_monitor::RealtimeTiming) -> Option<Self> {
        let bin_ms = t.control_period * 1e3 / 10.0;
        (!t.latency_histogram.is_empty()).then(|| Self {
            speed: t.speed,
            control_period_ms: t.control_period * 1e3,
            bin_ms,
            bins: t.latency_histogram.clone(),
            p50: t.latency_ms.p50,
            p99: t.latency_ms.p99,
        })
    }
}

impl PlotData {
    /// Hands over what was gathered, leaving the figures' settings with no samples.
    pub fn take(&mut self) -> PlotData {
        let empty = PlotData { title: self.title.clone(), samples: Vec::new(), latency: None, ..*self };
        std::mem::replace(self, empty)
    }

    /// Adds a sample from a frame and its margins.
    pub fn push(&mut self, frame: &Frame, margins: &[RobotMargins]) {
        let funnel = margins.iter().find(|m| m.robot != self.leader).map(|m| (m.funnel_lo, m.funnel_hi)).unwrap_or((f64::NAN, f64::NAN));
        self.samples.push(PlotSample {
            t: frame.header.time,
            robots: frame.robots.iter().map(|r| (r.pose[0], r.pose[1])).collect(),
            target: (frame.header.target[0], frame.header.target[1]),
            obstacles: frame.obstacles().iter().map(|o| (o.position[0], o.position[1], o.radius)).collect(),
            e_rho: margins.iter().map(|m| m.e_rho).collect(),
            e_alpha: margins.iter().map(|m| if m.robot == self.leader { f64::NAN } else { m.e_alpha }).collect(),
            funnel,
            v: frame.robots.iter().map(|r| r.v).collect(),
            omega: frame.robots.iter().map(|r| r.omega).collect(),
        });
    }
}
