//! Fig. 2: phase-plane trajectories of the robots, the target and the obstacles.

use super::chart::{draw_panel, plot_dims, robot_colour, Line, Note, Panel, FONT, PLOT_LIMIT};
use super::series::{closest_approach, finite_range, padded, path};
use super::Figure;
use crate::plots::data::PlotData;
use enclose_common::RobotId;
use plotters::coord::Shift;
use plotters::prelude::*;

const OBSTACLE_PATH: RGBColor = RGBColor(130, 130, 130);
const OBSTACLE_DISC: RGBColor = RGBColor(90, 90, 90);

pub struct Trajectories;

impl Figure for Trajectories {
    const NAME: &'static str = "fig2-trajectories";
    const SIZE: (u32, u32) = (900, 860);

    fn draw<DB>(root: &DrawingArea<DB, Shift>, data: &PlotData) -> anyhow::Result<()>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let title = format!("Fig. 2  Phase-plane trajectories of robots, target and obstacles ({})", data.title);
        let area = root.titled(&title, (FONT, 19))?;
        let mut panel = Panel::new("", "x (m)", "y (m)");
        panel.lines = robot_lines(data);
        panel.lines.push(Line::solid(BLACK, path(data, |s| Some(s.target))).labelled("target"));
        // The view is the formation's region (robots, target, and each obstacle's disc at
        // its closest approach); obstacle paths far outside it are cut, not drawn.
        let mut region = panel.lines.clone();
        region.extend(closest_discs(data));
        let (x, y) = bounding_box(&region);
        (panel.x_range, panel.y_range) = equal_aspect(x, y, plot_dims(&area));
        let view = (panel.x_range, panel.y_range);
        panel.lines.extend(obstacle_lines(data).into_iter().map(|l| clipped(l, view)));
        panel.notes = closest_notes(data);
        draw_panel(&area, &panel)
    }
}

fn robot_count(data: &PlotData) -> usize {
    data.samples.iter().map(|s| s.robots.len()).max().unwrap_or(0)
}

fn obstacle_count(data: &PlotData) -> usize {
    data.samples.iter().map(|s| s.obstacles.len()).max().unwrap_or(0)
}

fn robot_lines(data: &PlotData) -> Vec<Line> {
    (0..robot_count(data))
        .map(|i| Line::solid(robot_colour(i), path(data, |s| s.robots.get(i).copied())).labelled(format!("robot {}", RobotId::from_index(i))))
        .collect()
}

/// Centre paths (dashed) and discs at the start, the end and the closest approach to the target.
fn obstacle_lines(data: &PlotData) -> Vec<Line> {
    let mut lines = Vec::new();
    for j in 0..obstacle_count(data) {
        let centre = Line::dashed(OBSTACLE_PATH, path(data, |s| s.obstacles.get(j).map(|o| (o.0, o.1))));
        lines.push(if j == 0 { centre.labelled("obstacle centre paths") } else { centre });
        for (n, k) in disc_samples(data, j).into_iter().enumerate() {
            let Some(&(x, y, r)) = data.samples[k].obstacles.get(j) else { continue };
            let disc = Line { width: 1, ..Line::solid(OBSTACLE_DISC, circle((x, y), r)) };
            lines.push(if j == 0 && n == 0 { disc.labelled("obstacles at start, closest approach, end") } else { disc });
        }
    }
    lines
}

/// Sample indices at which obstacle `j`'s disc is drawn.
fn disc_samples(data: &PlotData, j: usize) -> Vec<usize> {
    let Some(last) = data.samples.len().checked_sub(1) else { return Vec::new() };
    let mut k: Vec<usize> = [Some(0), closest_approach(data, j), Some(last)].into_iter().flatten().collect();
    k.dedup();
    k
}

/// "t = ... s" next to each obstacle's disc at its closest approach.
fn closest_notes(data: &PlotData) -> Vec<Note> {
    (0..obstacle_count(data))
        .filter_map(|j| {
            let s = &data.samples[closest_approach(data, j)?];
            let &(x, y, r) = s.obstacles.get(j)?;
            Some(Note { at: (x + 0.75 * r, y + 0.75 * r), text: format!("t = {:.1} s", s.t) })
        })
        .collect()
}

/// Each obstacle's disc at its closest approach to the target.
fn closest_discs(data: &PlotData) -> Vec<Line> {
    (0..obstacle_count(data))
        .filter_map(|j| {
            let &(x, y, r) = data.samples[closest_approach(data, j)?].obstacles.get(j)?;
            Some(Line::solid(OBSTACLE_DISC, circle((x, y), r)))
        })
        .collect()
}

/// `line` with its points outside the view turned into gaps.
fn clipped(mut line: Line, ((x0, x1), (y0, y1)): ((f64, f64), (f64, f64))) -> Line {
    for p in &mut line.points {
        if !(p.0 >= x0 && p.0 <= x1 && p.1 >= y0 && p.1 <= y1) {
            *p = (f64::NAN, f64::NAN);
        }
    }
    line
}

/// A closed polygon approximating the circle of radius `r` around `c`.
fn circle(c: (f64, f64), r: f64) -> Vec<(f64, f64)> {
    (0..=72)
        .map(|k| {
            let a = k as f64 * std::f64::consts::TAU / 72.0;
            (c.0 + r * a.cos(), c.1 + r * a.sin())
        })
        .collect()
}

fn bounding_box(lines: &[Line]) -> ((f64, f64), (f64, f64)) {
    let points = || lines.iter().flat_map(|l| l.points.iter().copied()).filter(|(x, y)| x.abs() <= PLOT_LIMIT && y.abs() <= PLOT_LIMIT);
    let x = padded(finite_range(points().map(|p| p.0)), 0.05);
    let y = padded(finite_range(points().map(|p| p.1)), 0.05);
    (x, y)
}

/// Widens the shorter of the two ranges so that one metre is as long on both axes of a `w` x `h` plot.
fn equal_aspect(x: (f64, f64), y: (f64, f64), (w, h): (u32, u32)) -> ((f64, f64), (f64, f64)) {
    let per_pixel = ((x.1 - x.0) / w as f64).max((y.1 - y.0) / h as f64);
    let centred = |(lo, hi): (f64, f64), pixels: u32| {
        let (mid, half) = (0.5 * (lo + hi), 0.5 * per_pixel * pixels as f64);
        (mid - half, mid + half)
    };
    (centred(x, w), centred(y, h))
}
