//! `/robot/<I>/state`: every signal of one robot at one recorded step, as a JSON message
//! with a JSON schema, so that Foxglove's Plot panel offers each field by name.

use crate::checks::RobotMargins;
use enclose_common::math::geometry::sensor_point;
use enclose_common::Vec2;
use enclose_truth::world_to_monitor::RobotTruth;
use serde::Serialize;

/// One robot at one recorded step. Margins: positive means satisfied.
#[derive(Debug, Clone, Serialize)]
pub struct RobotState {
    /// Simulated time (s) and world step.
    pub t: f64,
    pub step: u64,
    /// The pose: axle `x`, `y` (m) and heading `theta` (rad); the sensor point, centre of
    /// the robot's disc (m); the target's position (m).
    pub x: f64,
    pub y: f64,
    pub theta: f64,
    pub sensor_x: f64,
    pub sensor_y: f64,
    pub target_x: f64,
    pub target_y: f64,
    /// `alpha_i` (rad): the included angle to the next neighbour about the target.
    pub alpha: f64,
    /// `rho_i` (4) and `e_rho` (7) (m), with the bounds of `e_rho` that (6) allows.
    pub rho: f64,
    pub e_rho: f64,
    pub e_rho_lo: f64,
    pub e_rho_hi: f64,
    /// `e_alpha` (12) (rad) with the funnel (14) bounds (null for the leader).
    pub e_alpha: f64,
    pub funnel_lo: Option<f64>,
    pub funnel_hi: Option<f64>,
    /// Margins of (6), (11), (14) (null for the leader), (18) (null without obstacles),
    /// and the clearances to the nearest other disc.
    pub margin_6: f64,
    pub margin_11: f64,
    pub margin_14: Option<f64>,
    pub margin_18: Option<f64>,
    pub clearance_robots: f64,
    pub clearance_obstacles: Option<f64>,
    /// Whether any of them is violated (negative) at this step.
    pub violated: bool,
    /// Inputs applied (m/s, rad/s).
    pub v: f64,
    pub omega: f64,
    /// The agent's status bits, and whether the world applied its fallback.
    pub status: u32,
    pub fallback: bool,
    /// What the safety filter changed in the command (0: nothing).
    pub safety_change: f64,
    /// The agent's estimate of the target's velocity (m/s) and its distance to the true
    /// velocity (null when the agent has none).
    pub vhat_x: Option<f64>,
    pub vhat_y: Option<f64>,
    pub vhat_error: Option<f64>,
}

/// Where a frame puts things beside the robot's own truth: its sensor offset `d` (m) and
/// the target's position (m).
#[derive(Debug, Clone, Copy)]
pub struct Placement {
    pub offset: f64,
    pub target: [f64; 2],
}

/// A margin as JSON: infinite (no such constraint) is null.
fn finite(x: f64) -> Option<f64> {
    x.is_finite().then_some(x)
}

impl RobotState {
    /// The state of a robot from its margins and its ground truth; `e_rho_bounds` are
    /// `(rho_lo - r_des, rho_hi - r_des)`.
    pub fn new(t: f64, step: u64, m: &RobotMargins, truth: &RobotTruth, e_rho_bounds: (f64, f64), at: &Placement) -> Self {
        let [x, y, theta] = truth.pose;
        let sensor = sensor_point(&Vec2::new(x, y), theta, at.offset);
        Self {
            t,
            step,
            x,
            y,
            theta,
            sensor_x: sensor.x,
            sensor_y: sensor.y,
            target_x: at.target[0],
            target_y: at.target[1],
            alpha: m.alpha,
            rho: m.rho,
            e_rho: m.e_rho,
            e_rho_lo: e_rho_bounds.0,
            e_rho_hi: e_rho_bounds.1,
            e_alpha: m.e_alpha,
            funnel_lo: finite(m.funnel_lo),
            funnel_hi: finite(m.funnel_hi),
            margin_6: m.distance_margin,
            margin_11: m.angle_margin,
            margin_14: finite(m.funnel_margin),
            margin_18: finite(m.obstacle_margin),
            clearance_robots: m.clearance_robots,
            clearance_obstacles: finite(m.clearance_obstacles),
            violated: m.violated(),
            v: truth.v,
            omega: truth.omega,
            status: truth.diagnostics.status,
            fallback: truth.fallback != 0,
            safety_change: truth.diagnostics.safety_change,
            vhat_x: finite(m.vhat[0]),
            vhat_y: finite(m.vhat[1]),
            vhat_error: finite(m.vhat_error),
        }
    }
}

/// The JSON schema of [`RobotState`].
const SCHEMA: &str = r#"{
  "title": "enclose.RobotState",
  "description": "One robot at one recorded step: errors, funnel bounds, constraint margins (positive: satisfied), inputs, status",
  "type": "object",
  "properties": {
    "t": {"type": "number", "description": "simulated time (s)"},
    "step": {"type": "integer"},
    "x": {"type": "number", "description": "axle x, m"},
    "y": {"type": "number", "description": "axle y, m"},
    "theta": {"type": "number", "description": "heading, rad"},
    "sensor_x": {"type": "number", "description": "sensor point x (centre of the robot's disc), m"},
    "sensor_y": {"type": "number", "description": "sensor point y (centre of the robot's disc), m"},
    "target_x": {"type": "number", "description": "target x, m"},
    "target_y": {"type": "number", "description": "target y, m"},
    "alpha": {"type": "number", "description": "alpha_i, the included angle to the next neighbour, rad"},
    "rho": {"type": "number", "description": "rho_i (4), m"},
    "e_rho": {"type": "number", "description": "e_rho (7), m"},
    "e_rho_lo": {"type": "number", "description": "rho_lo - r_des, m"},
    "e_rho_hi": {"type": "number", "description": "rho_hi - r_des, m"},
    "e_alpha": {"type": "number", "description": "e_alpha (12), rad"},
    "funnel_lo": {"type": ["number", "null"], "description": "-Omega_lo(t) of (14), rad"},
    "funnel_hi": {"type": ["number", "null"], "description": "Omega_hi(t) of (14), rad"},
    "margin_6": {"type": "number", "description": "margin of (6), m"},
    "margin_11": {"type": "number", "description": "margin of (11) (leader: of (10)), rad"},
    "margin_14": {"type": ["number", "null"], "description": "margin of (14), rad"},
    "margin_18": {"type": ["number", "null"], "description": "margin of (18), m"},
    "clearance_robots": {"type": "number", "description": "to the nearest other robot disc, m"},
    "clearance_obstacles": {"type": ["number", "null"], "description": "to the nearest obstacle disc, m"},
    "violated": {"type": "boolean"},
    "v": {"type": "number", "description": "applied v, m/s"},
    "omega": {"type": "number", "description": "applied omega, rad/s"},
    "status": {"type": "integer", "description": "the agent's status bits"},
    "fallback": {"type": "boolean", "description": "the world applied its fallback"},
    "safety_change": {"type": "number", "description": "what the safety filter changed"},
    "vhat_x": {"type": ["number", "null"], "description": "the agent's estimate of the target's velocity, x, m/s"},
    "vhat_y": {"type": ["number", "null"], "description": "the agent's estimate of the target's velocity, y, m/s"},
    "vhat_error": {"type": ["number", "null"], "description": "|vhat - v_0|, the estimate's distance to the target's true velocity, m/s"}
  },
  "required": ["t", "step", "x", "y", "theta", "sensor_x", "sensor_y", "target_x", "target_y", "alpha", "rho", "e_rho", "e_rho_lo", "e_rho_hi",
    "e_alpha", "funnel_lo", "funnel_hi", "margin_6", "margin_11", "margin_14", "margin_18", "clearance_robots", "clearance_obstacles", "violated",
    "v", "omega", "status", "fallback", "safety_change", "vhat_x", "vhat_y", "vhat_error"]
}"#;

/// The JSON schema of [`RobotState`], as bytes.
pub fn schema_text() -> Vec<u8> {
    SCHEMA.as_bytes().to_vec()
}

json_message!(RobotState, "enclose.RobotState", SCHEMA);

#[cfg(test)]
mod tests {
    use super::*;
    use enclose_common::RobotId;

    #[test]
    fn the_schema_is_json_and_names_every_field() {
        let schema: serde_json::Value = serde_json::from_str(SCHEMA).unwrap();
        let m = RobotMargins {
            robot: RobotId::nth(1),
            rho: 2.0,
            e_rho: 0.1,
            distance_margin: 0.5,
            alpha: 1.0,
            e_alpha: 0.01,
            angle_margin: 0.2,
            funnel_lo: f64::NAN,
            funnel_hi: f64::NAN,
            funnel_margin: f64::INFINITY,
            obstacle_margin: f64::INFINITY,
            clearance_robots: -0.01,
            clearance_obstacles: f64::INFINITY,
            clearance_target: 1.0,
            vhat: [0.0; 2],
            vhat_error: 0.0,
        };
        let truth = RobotTruth { pose: [1.0, 2.0, std::f64::consts::FRAC_PI_2], ..RobotTruth::default() };
        let s = RobotState::new(1.0, 10, &m, &truth, (-0.5, 0.5), &Placement { offset: 0.2, target: [3.0, 4.0] });
        assert!((s.sensor_x - 1.0).abs() < 1e-12 && (s.sensor_y - 2.2).abs() < 1e-12, "the disc's centre 0.2 m ahead: {s:?}");
        assert_eq!((s.target_x, s.target_y, s.alpha), (3.0, 4.0, 1.0));
        assert!(s.violated, "a negative clearance is a violation");
        let value = serde_json::to_value(&s).unwrap();
        let fields: Vec<&String> = value.as_object().unwrap().keys().collect();
        let props = schema["properties"].as_object().unwrap();
        assert_eq!(fields.len(), props.len());
        let required: Vec<&str> = schema["required"].as_array().unwrap().iter().map(|r| r.as_str().unwrap()).collect();
        assert_eq!(required.len(), props.len(), "every field is required (nullable ones are null)");
        for f in fields {
            assert!(props.contains_key(f), "{f} is not in the schema");
            assert!(required.contains(&f.as_str()), "{f} is not required");
        }
        assert!(value["margin_14"].is_null() && value["funnel_lo"].is_null(), "no funnel for a leader: null, not NaN");
    }
}
