//! One chart panel described as data (ranges, lines, notes) and drawn by [`draw_panel`].

use super::series::split_gaps;
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;

const MARGIN: u32 = 12;
const X_LABEL_AREA: u32 = 48;
const Y_LABEL_AREA: u32 = 78;
/// Font family for every text (the embedded font is registered under this name).
pub const FONT: FontFamily<'static> = FontFamily::SansSerif;

/// Largest magnitude a plotted value or axis end may have: beyond it a value is left out
/// (and the panel says so), and plotters never sees an axis it cannot divide into ticks
/// (an axis near 1e308 made its tick search spin for ever).
pub const PLOT_LIMIT: f64 = 1e9;

type Chart<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Colour of robot `i` (0-based), consistent across the figures.
pub fn robot_colour(i: usize) -> RGBColor {
    const PALETTE: [RGBColor; 9] = [
        RGBColor(31, 119, 180),
        RGBColor(255, 127, 14),
        RGBColor(44, 160, 44),
        RGBColor(214, 39, 40),
        RGBColor(148, 103, 189),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
        RGBColor(188, 189, 34),
        RGBColor(23, 190, 207),
    ];
    PALETTE[i % PALETTE.len()]
}

/// A polyline; NaN points are gaps.
#[derive(Clone)]
pub struct Line {
    pub label: Option<String>,
    pub colour: RGBColor,
    /// `(dash, gap)` lengths in pixels, or solid.
    pub dash: Option<(u32, u32)>,
    pub width: u32,
    pub points: Vec<(f64, f64)>,
}

impl Line {
    pub fn solid(colour: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Line { label: None, colour, dash: None, width: 2, points }
    }

    pub fn dashed(colour: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Line { dash: Some((8, 5)), width: 1, ..Line::solid(colour, points) }
    }

    pub fn dotted(colour: RGBColor, points: Vec<(f64, f64)>) -> Self {
        Line { dash: Some((2, 4)), width: 2, ..Line::solid(colour, points) }
    }

    pub fn labelled(self, label: impl Into<String>) -> Self {
        Line { label: Some(label.into()), ..self }
    }

    pub fn has_data(&self) -> bool {
        self.points.iter().any(|(x, y)| x.is_finite() && y.is_finite())
    }
}

/// A text placed at a data point.
pub struct Note {
    pub at: (f64, f64),
    pub text: String,
}

/// One chart: axes, lines and notes.
pub struct Panel {
    /// Shown above the chart; empty for none.
    pub caption: String,
    pub x_desc: String,
    pub y_desc: String,
    pub x_range: (f64, f64),
    pub y_range: (f64, f64),
    pub lines: Vec<Line>,
    pub notes: Vec<Note>,
}

impl Panel {
    pub fn new(caption: impl Into<String>, x_desc: &str, y_desc: &str) -> Self {
        Panel {
            caption: caption.into(),
            x_desc: x_desc.into(),
            y_desc: y_desc.into(),
            x_range: (0.0, 1.0),
            y_range: (0.0, 1.0),
            lines: Vec::new(),
            notes: Vec::new(),
        }
    }
}

/// Size in pixels of the plotting area that [`draw_panel`] makes in `area` for a panel without caption.
pub fn plot_dims<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> (u32, u32) {
    let (w, h) = area.dim_in_pixel();
    (w.saturating_sub(2 * MARGIN + Y_LABEL_AREA).max(1), h.saturating_sub(2 * MARGIN + X_LABEL_AREA).max(1))
}

/// An axis range plotters can draw: finite, within [`PLOT_LIMIT`], in order and not
/// empty (at least a millionth of its magnitude, or 1e-9).
pub fn bounded_range((lo, hi): (f64, f64)) -> (f64, f64) {
    let clamp = |v: f64, fallback: f64| if v.is_finite() { v.clamp(-PLOT_LIMIT, PLOT_LIMIT) } else { fallback };
    let (mut lo, mut hi) = (clamp(lo, -1.0), clamp(hi, 1.0));
    if lo > hi {
        std::mem::swap(&mut lo, &mut hi);
    }
    let min_span = 1e-6 * lo.abs().max(hi.abs()).max(1e-3);
    if hi - lo < min_span {
        let mid = 0.5 * (lo + hi);
        (lo, hi) = (mid - min_span, mid + min_span);
    }
    (lo, hi)
}

/// `panel` with its ranges bounded and its points beyond [`PLOT_LIMIT`] or not finite
/// left out (gaps); whether any point was left out.
fn sanitized(panel: &Panel) -> (Panel, bool) {
    let mut cut = false;
    let lines = panel
        .lines
        .iter()
        .map(|l| {
            let points = l
                .points
                .iter()
                .map(|&(x, y)| {
                    let wild = |v: f64| v.is_infinite() || v.abs() > PLOT_LIMIT;
                    if wild(x) || wild(y) {
                        cut = true;
                        (f64::NAN, f64::NAN)
                    } else {
                        (x, y)
                    }
                })
                .collect();
            Line { points, ..l.clone() }
        })
        .collect();
    let notes =
        panel.notes.iter().filter(|n| n.at.0.abs() <= PLOT_LIMIT && n.at.1.abs() <= PLOT_LIMIT).map(|n| Note { at: n.at, text: n.text.clone() }).collect();
    let safe = Panel {
        caption: panel.caption.clone(),
        x_desc: panel.x_desc.clone(),
        y_desc: panel.y_desc.clone(),
        x_range: bounded_range(panel.x_range),
        y_range: bounded_range(panel.y_range),
        lines,
        notes,
    };
    (safe, cut)
}

/// Draws `panel` into `area`. Values that are not finite or beyond [`PLOT_LIMIT`] are
/// left out and the panel says so.
pub fn draw_panel<DB>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let (safe, cut) = sanitized(panel);
    let panel = &safe;
    let area = match panel.caption.as_str() {
        "" => area.clone(),
        caption => area.titled(caption, (FONT, 17))?,
    };
    let (x0, x1) = panel.x_range;
    let (y0, y1) = panel.y_range;
    let mut chart =
        ChartBuilder::on(&area).margin(MARGIN).x_label_area_size(X_LABEL_AREA).y_label_area_size(Y_LABEL_AREA).build_cartesian_2d(x0..x1, y0..y1)?;
    draw_mesh(&mut chart, panel)?;
    for line in &panel.lines {
        draw_line(&mut chart, line, panel.y_range)?;
    }
    for note in &panel.notes {
        chart.draw_series(std::iter::once(Text::new(note.text.clone(), note.at, (FONT, 13))))?;
    }
    if cut {
        let (x0, x1) = panel.x_range;
        let (y0, y1) = panel.y_range;
        let at = (x0 + 0.02 * (x1 - x0), y0 + 0.04 * (y1 - y0));
        let text = format!("values beyond +-{PLOT_LIMIT:e} or not finite are left out");
        chart.draw_series(std::iter::once(Text::new(text, at, (FONT, 13).into_font().color(&RED))))?;
    }
    if panel.lines.iter().any(|l| l.label.is_some() && l.has_data()) {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK.mix(0.4))
            .label_font((FONT, 13))
            .draw()?;
    }
    Ok(())
}

fn draw_mesh<DB>(chart: &mut Chart<'_, DB>, panel: &Panel) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let x_digits = digits(panel.x_range);
    let y_digits = digits(panel.y_range);
    let x_fmt = move |v: &f64| format!("{v:.x_digits$}");
    let y_fmt = move |v: &f64| format!("{v:.y_digits$}");
    chart
        .configure_mesh()
        .x_desc(panel.x_desc.as_str())
        .y_desc(panel.y_desc.as_str())
        .x_label_formatter(&x_fmt)
        .y_label_formatter(&y_fmt)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;
    Ok(())
}

/// Decimals for tick labels of an axis spanning `range`.
fn digits((lo, hi): (f64, f64)) -> usize {
    (1.0 - (hi - lo).abs().log10().floor()).clamp(0.0, 6.0) as usize
}

/// Draws `line`, its values clamped into `y_range` (plotters does not clip),
/// with a legend entry on its first finite run.
fn draw_line<'a, DB>(chart: &mut Chart<'a, DB>, line: &Line, (y0, y1): (f64, f64)) -> anyhow::Result<()>
where
    DB: DrawingBackend + 'a,
    DB::ErrorType: 'static,
{
    let style = ShapeStyle::from(line.colour).stroke_width(line.width);
    let points: Vec<(f64, f64)> = line.points.iter().map(|&(x, y)| (x, y.clamp(y0.min(y1), y1.max(y0)))).collect();
    for (k, run) in split_gaps(&points).into_iter().enumerate() {
        let run = run.iter().copied();
        let anno = match line.dash {
            None => chart.draw_series(LineSeries::new(run, style))?,
            Some((dash, gap)) => chart.draw_series(DashedLineSeries::new(run, dash, gap, style))?,
        };
        if let (0, Some(label)) = (k, &line.label) {
            let gap = line.dash.map_or(0, |_| 5);
            anno.label(label.as_str()).legend(move |(x, y)| {
                EmptyElement::at((x, y)) + PathElement::new([(0, 0), (10, 0)], style) + PathElement::new([(10 + gap, 0), (22, 0)], style)
            });
        }
    }
    Ok(())
}
