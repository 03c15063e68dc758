//! The figure of a sweep ([`crate::plots::sweep`]): robot-steps in violation of each of
//! the paper's constraints, and contacts, against the runs' settings in order, on a log
//! axis of `count + 1` (so that none sits on the bottom line).

use super::chart::{robot_colour, FONT};
use crate::plots::sweep::Sweep;
use plotters::coord::Shift;
use plotters::prelude::*;

const CONTACTS: RGBColor = BLACK;

pub fn draw<DB>(root: &DrawingArea<DB, Shift>, sweep: &Sweep) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let area = root.titled(&sweep.title, (FONT, 19))?;
    let n = sweep.points.len().max(1) as i32;
    // (A segmented range `0..k` has a segment for each of 0..=k.)
    let last = (n - 1).max(1);
    let most = sweep.points.iter().flat_map(|p| p.counts.series().map(|(_, c)| c)).max().unwrap_or(0);
    // Up to the power of ten above the largest count (+1), and two more for the legend.
    let top = 10f64.powf(((most as f64 + 1.0).log10() + 0.05).ceil().max(1.0) + 2.0);
    let mut chart = ChartBuilder::on(&area)
        .margin(20)
        .x_label_area_size(70)
        .y_label_area_size(80)
        .build_cartesian_2d((0..last).into_segmented(), (1f64..top).log_scale())?;
    let labels: Vec<String> = sweep.points.iter().map(|p| format!("{}{}", p.label, if p.pass { " (pass)" } else { "" })).collect();
    chart
        .configure_mesh()
        .x_desc("setting (each a run)")
        .y_desc("robot-steps + 1 (log; 1: none)")
        .x_labels(n as usize)
        .x_label_formatter(&|x| match x {
            SegmentValue::CenterOf(i) => labels.get(*i as usize).cloned().unwrap_or_default(),
            _ => String::new(),
        })
        .y_label_formatter(&|y| if *y < 1e3 { format!("{y:.0}") } else { format!("{y:.0e}") })
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(240, 240, 240))
        .draw()?;
    for (k, (name, _)) in sweep.points.first().map_or([("", 0); 6], |p| p.counts.series()).into_iter().enumerate() {
        let (colour, width) = if name == "contacts" { (CONTACTS, 3) } else { (robot_colour(k), 2) };
        let style = ShapeStyle::from(colour).stroke_width(width);
        let points: Vec<(SegmentValue<i32>, f64)> =
            sweep.points.iter().enumerate().map(|(i, p)| (SegmentValue::CenterOf(i as i32), p.counts.series()[k].1 as f64 + 1.0)).collect();
        chart.draw_series(LineSeries::new(points, style).point_size(4))?.label(name).legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], style));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .label_font((FONT, 13))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()?;
    Ok(())
}
