//! The latency histogram of a real-time run: sensor-to-actuation latency of every
//! command of every robot, in simulated ms, with its p50 and p99 and the control period.

use super::chart::FONT;
use super::Figure;
use crate::plots::data::PlotData;
use plotters::coord::Shift;
use plotters::prelude::*;

const BAR: RGBColor = RGBColor(70, 110, 180);
const MARK: RGBColor = RGBColor(200, 0, 0);

pub struct Latency;

impl Figure for Latency {
    const NAME: &'static str = "latency";
    const SIZE: (u32, u32) = (1000, 600);

    fn draw<DB>(root: &DrawingArea<DB, Shift>, data: &PlotData) -> anyhow::Result<()>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static,
    {
        let Some(l) = &data.latency else { return Ok(()) };
        let title = format!("Sensor-to-actuation latency, real time at speed {} ({})", l.speed, data.title);
        let area = root.titled(&title, (FONT, 19))?;
        let bin = l.bin_ms.max(f64::MIN_POSITIVE);
        let x_hi = l.bins.iter().map(|b| b.0).fold(l.control_period_ms, f64::max) + bin;
        let y_hi = l.bins.iter().map(|b| b.1).max().unwrap_or(0).max(1) as f64 * 1.1;
        let mut chart = ChartBuilder::on(&area).margin(20).x_label_area_size(45).y_label_area_size(70).build_cartesian_2d(0.0..x_hi, 0.0..y_hi)?;
        chart
            .configure_mesh()
            .x_desc("latency: reading sampled -> command applied (simulated ms)")
            .y_desc("commands")
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .light_line_style(RGBColor(240, 240, 240))
            .draw()?;
        chart.draw_series(l.bins.iter().map(|&(upper, count)| Rectangle::new([(upper - bin, 0.0), (upper, count as f64)], BAR.filled())))?;
        for (x, label, dash) in [
            (l.p50, format!("p50 {:.2} ms", l.p50), false),
            (l.p99, format!("p99 {:.2} ms", l.p99), false),
            (l.control_period_ms, format!("control period {:.1} ms", l.control_period_ms), true),
        ] {
            let style = ShapeStyle::from(if dash { BLACK } else { MARK }).stroke_width(2);
            let points = [(x, 0.0), (x, y_hi)];
            if dash {
                chart.draw_series(DashedLineSeries::new(points, 6, 4, style))?;
            } else {
                chart.draw_series(LineSeries::new(points, style))?;
            }
            chart.draw_series(std::iter::once(Text::new(label, (x + 0.01 * x_hi, y_hi * 0.95), (FONT, 13))))?;
        }
        Ok(())
    }
}
