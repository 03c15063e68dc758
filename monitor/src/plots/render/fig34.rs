//! Fig. 3 (formation errors) and Fig. 4 (control inputs): time plots per robot.

use super::chart::{draw_panel, robot_colour, Line, Panel, FONT};
use super::series::{finite_range, padded, robust_range, series, time_range};
use super::Figure;
use crate::plots::data::{PlotData, PlotSample};
use enclose_common::RobotId;
use plotters::coord::Shift;
use plotters::prelude::*;

const BOUND: RGBColor = RGBColor(0, 0, 0);
const HARD_BOUND: RGBColor = RGBColor(200, 0, 0);
/// Half height (rad) of the zoomed angle panel when the funnel gives none.
const DEFAULT_ZOOM: f64 = 0.01;

pub struct Errors;

impl Figure for Errors {
    const NAME: &'static str = "fig3-errors";
    const SIZE: (u32, u32) = (1000, 1150);

    fn draw<DB>(root: &DrawingArea<DB, Shift>, data: &PlotData) -> anyhow::Result<()>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let title = format!("Fig. 3  Evolution of the formation errors ({})", data.title);
        let rows = root.titled(&title, (FONT, 19))?.split_evenly((3, 1));
        draw_panel(&rows[0], &distance_panel(data))?;
        draw_panel(&rows[1], &angle_panel(data))?;
        draw_panel(&rows[2], &zoom_panel(data))
    }
}

pub struct Inputs;

impl Figure for Inputs {
    const NAME: &'static str = "fig4-inputs";
    const SIZE: (u32, u32) = (1000, 800);

    fn draw<DB>(root: &DrawingArea<DB, Shift>, data: &PlotData) -> anyhow::Result<()>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let title = format!("Fig. 4  Control inputs ({})", data.title);
        let rows = root.titled(&title, (FONT, 19))?.split_evenly((2, 1));
        let v = InputSeries { name: "(a) linear velocity v_i", y_desc: "v (m/s)", unit: "m/s", pick: |s| &s.v };
        let omega = InputSeries { name: "(b) angular velocity ω_i", y_desc: "ω (rad/s)", unit: "rad/s", pick: |s| &s.omega };
        draw_panel(&rows[0], &input_panel(data, &v))?;
        draw_panel(&rows[1], &input_panel(data, &omega))
    }
}

/// Which per-robot values of a sample to plot.
type Pick = fn(&PlotSample) -> &[f64];

fn robot_count(data: &PlotData, pick: Pick) -> usize {
    data.samples.iter().map(|s| pick(s).len()).max().unwrap_or(0)
}

/// One solid line per robot that has any finite value (so the leader drops out of `e_alpha`).
fn robot_lines(data: &PlotData, pick: Pick) -> Vec<Line> {
    (0..robot_count(data, pick))
        .map(|i| {
            let points = series(data, |s| pick(s).get(i).copied().unwrap_or(f64::NAN));
            Line::solid(robot_colour(i), points).labelled(format!("robot {}", RobotId::from_index(i)))
        })
        .filter(Line::has_data)
        .collect()
}

/// Two horizontal lines at the constant bounds `(lo, hi)`; only the first keeps its label.
fn constant_bounds(data: &PlotData, (lo, hi): (f64, f64), make: impl Fn(Vec<(f64, f64)>) -> Line) -> Vec<Line> {
    let (t0, t1) = time_range(data);
    let mut upper = make(vec![(t0, hi), (t1, hi)]);
    upper.label = None;
    vec![make(vec![(t0, lo), (t1, lo)]), upper]
}

fn funnel_lines(data: &PlotData) -> Vec<Line> {
    vec![Line::dashed(BOUND, series(data, |s| s.funnel.0)).labelled("funnel −Ω_lo(t), Ω_hi(t)"), Line::dashed(BOUND, series(data, |s| s.funnel.1))]
}

/// y range holding every finite point of `lines`.
fn fit_y(lines: &[Line]) -> (f64, f64) {
    padded(finite_range(lines.iter().flat_map(|l| l.points.iter().map(|p| p.1))), 0.06)
}

fn distance_panel(data: &PlotData) -> Panel {
    let mut panel = Panel::new("(a) Distance errors e_ρ,i to the target, with bounds −e_ρ,lo and e_ρ,hi (dashed)", "t (s)", "e_ρ (m)");
    panel.lines = robot_lines(data, |s| &s.e_rho);
    panel.lines.extend(constant_bounds(data, data.distance_bounds, |p| Line::dashed(BOUND, p).labelled("distance bounds")));
    panel.x_range = time_range(data);
    panel.y_range = fit_y(&panel.lines);
    panel
}

fn angle_panel(data: &PlotData) -> Panel {
    let mut panel = Panel::new("(b) Included-angle errors e_α,i of the followers, funnel (dashed) and hard bounds (dotted)", "t (s)", "e_α (rad)");
    panel.lines = robot_lines(data, |s| &s.e_alpha);
    panel.lines.extend(funnel_lines(data));
    panel.lines.extend(constant_bounds(data, data.angle_bounds, |p| Line::dotted(HARD_BOUND, p).labelled("hard bounds")));
    panel.x_range = time_range(data);
    panel.y_range = fit_y(&panel.lines);
    panel
}

/// Panel (b) again from `zoom_start` on, with the y range fitted to the funnel's steady state.
fn zoom_panel(data: &PlotData) -> Panel {
    let (t0, t1) = time_range(data);
    let start = zoom_start(t0, t1);
    let caption = format!("(c) Zoom of (b) for t ≥ {start:.1} s: steady-state e_α,i inside the funnel");
    let mut panel = Panel::new(caption, "t (s)", "e_α (rad)");
    panel.lines = robot_lines(data, |s| &s.e_alpha);
    panel.lines.extend(funnel_lines(data));
    for line in &mut panel.lines {
        line.points.retain(|p| p.0 >= start);
    }
    panel.lines.retain(Line::has_data);
    let half = zoom_half_height(data, start);
    panel.x_range = (start, t1.max(start + 1e-3));
    panel.y_range = (-half, half);
    panel
}

/// 5 s into the run, or halfway for runs shorter than 10 s.
fn zoom_start(t0: f64, t1: f64) -> f64 {
    if t1 - t0 > 10.0 {
        t0 + 5.0
    } else {
        0.5 * (t0 + t1)
    }
}

/// 1.25 times the largest funnel bound from `start` on (falls back to the errors, then to 0.01 rad).
fn zoom_half_height(data: &PlotData, start: f64) -> f64 {
    let late = || data.samples.iter().filter(|s| s.t >= start);
    let largest = |values: Vec<f64>| finite_range(values.into_iter().map(f64::abs)).map(|r| 1.25 * r.1).filter(|h| *h > 0.0);
    let funnel = late().flat_map(|s| [s.funnel.0, s.funnel.1]).collect();
    let errors = || late().flat_map(|s| s.e_alpha.iter().copied()).collect();
    largest(funnel).or_else(|| largest(errors())).unwrap_or(DEFAULT_ZOOM)
}

/// The per-robot values of one control input.
struct InputSeries {
    name: &'static str,
    y_desc: &'static str,
    unit: &'static str,
    pick: Pick,
}

fn input_panel(data: &PlotData, input: &InputSeries) -> Panel {
    let values = data.samples.iter().flat_map(|s| (input.pick)(s).iter().copied());
    let (y_range, clipped) = robust_range(values);
    let caption = if clipped {
        format!("{} (y clipped to [{:.3}, {:.3}] {}: start-up spikes cut off)", input.name, y_range.0, y_range.1, input.unit)
    } else {
        input.name.to_string()
    };
    let mut panel = Panel::new(caption, "t (s)", input.y_desc);
    panel.lines = robot_lines(data, input.pick);
    panel.x_range = time_range(data);
    panel.y_range = y_range;
    panel
}
