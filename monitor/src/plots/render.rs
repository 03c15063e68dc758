//! Rendering of the paper's Figures 2-4, each as SVG and PNG.
//!
//! Text in the PNGs needs a font file: plotters' `ab_glyph` feature draws with a
//! font registered from bytes, DejaVu Sans from the `dejavu` crate: no system fonts,
//! fontconfig or network needed. The SVGs name
//! the family `sans-serif` and leave the glyphs to the viewer.

mod chart;
mod fig2;
mod fig34;
mod latency;
mod series;
mod sweep;

use super::PlotData;
use anyhow::{anyhow, Context};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One figure, drawn the same way on any backend.
trait Figure {
    /// File name without extension.
    const NAME: &'static str;
    /// Width and height in pixels.
    const SIZE: (u32, u32);

    fn draw<DB>(root: &DrawingArea<DB, Shift>, data: &PlotData) -> anyhow::Result<()>
    where
        DB: DrawingBackend,
        DB::ErrorType: 'static;
}

/// Writes every figure into `dir`; returns the files written.
pub fn render_all(dir: &Path, data: &PlotData) -> anyhow::Result<Vec<PathBuf>> {
    register_font()?;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut files = write::<fig2::Trajectories>(dir, data)?;
    files.extend(write::<fig34::Errors>(dir, data)?);
    files.extend(write::<fig34::Inputs>(dir, data)?);
    if data.latency.is_some() {
        files.extend(write::<latency::Latency>(dir, data)?);
    }
    Ok(files)
}

/// Writes the figure of `data` as `file` (SVG) and beside it as PNG (the same name,
/// extension `png`); returns the files written.
pub fn render_sweep(file: &Path, data: &crate::plots::sweep::Sweep) -> anyhow::Result<Vec<PathBuf>> {
    register_font()?;
    const SIZE: (u32, u32) = (1100, 650);
    let png = file.with_extension("png");
    present(SVGBackend::new(file, SIZE), |root| sweep::draw(root, data)).with_context(|| format!("writing {}", file.display()))?;
    present_png(&png, SIZE, |root| sweep::draw(root, data)).with_context(|| format!("writing {}", png.display()))?;
    Ok(vec![file.to_path_buf(), png])
}

/// Registers the embedded font as plotters' `sans-serif` (once per process).
fn register_font() -> anyhow::Result<()> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular()).is_ok());
    ok.then_some(()).ok_or_else(|| anyhow!("the embedded plot font could not be loaded"))
}

/// Writes figure `F` as `NAME.svg` and `NAME.png`.
fn write<F: Figure>(dir: &Path, data: &PlotData) -> anyhow::Result<Vec<PathBuf>> {
    let svg = dir.join(format!("{}.svg", F::NAME));
    let png = dir.join(format!("{}.png", F::NAME));
    present(SVGBackend::new(&svg, F::SIZE), |root| F::draw(root, data)).with_context(|| format!("writing {}", svg.display()))?;
    present_png(&png, F::SIZE, |root| F::draw(root, data)).with_context(|| format!("writing {}", png.display()))?;
    Ok(vec![svg, png])
}

/// Draws with `draw` on a white page of `backend` and writes it out.
fn present<DB>(backend: DB, draw: impl FnOnce(&DrawingArea<DB, Shift>) -> anyhow::Result<()>) -> anyhow::Result<()>
where
    DB: DrawingBackend,
    DB::ErrorType: 'static,
{
    let root = backend.into_drawing_area();
    root.fill(&WHITE)?;
    draw(&root)?;
    root.present()?;
    Ok(())
}

/// Draws with `draw` on a white page of `size` pixels and writes it to `path` as PNG,
/// every row with the `Paeth` filter and fast compression. The encoder plotters used
/// (through the image crate) tried all five filters on every row, most of the cost of a
/// run's figures: measured on the paper run for 5 s in-process, this takes 2% fewer
/// instructions for the whole run, for files about a fifth larger (`Up` or `Sub` with fast
/// compression give files three to four times larger; `Up` with the default compression
/// a third the size, for 30% more instructions).
fn present_png(path: &Path, size: (u32, u32), draw: impl FnOnce(&DrawingArea<BitMapBackend<'_>, Shift>) -> anyhow::Result<()>) -> anyhow::Result<()> {
    let mut pixels = vec![0u8; size.0 as usize * size.1 as usize * 3];
    present(BitMapBackend::with_buffer(&mut pixels, size), draw)?;
    let file = std::fs::File::create(path)?;
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), size.0, size.1);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder.set_filter(png::FilterType::Paeth);
    encoder.set_adaptive_filter(png::AdaptiveFilterType::NonAdaptive);
    encoder.set_compression(png::Compression::Fast);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(&pixels)?;
    writer.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plots::data::{LatencyPlot, PlotSample};

    /// Three robots circling a moving target, one obstacle passing by, start-up spikes.
    fn synthetic() -> PlotData {
        let samples = (0..=1500)
            .map(|k| {
                let t = k as f64 * 0.02;
                let decay = (-t).exp();
                let robot = |i: f64| {
                    let a = 0.4 * t + i * 2.1;
                    (0.1 * t + (1.0 + decay) * a.cos(), (1.0 + decay) * a.sin())
                };
                PlotSample {
                    t,
                    robots: vec![robot(0.0), robot(1.0), robot(2.0)],
                    target: (0.1 * t, 0.0),
                    obstacles: vec![(-2.0 + 0.2 * t, 1.5, 0.3)],
                    e_rho: vec![decay, -0.5 * decay, if (10.0..11.0).contains(&t) { f64::NAN } else { 0.2 * decay }],
                    e_alpha: vec![f64::NAN, 0.5 * decay + 0.002 * t.sin(), -0.4 * decay],
                    funnel: (-(0.6 * decay + 0.005), 0.6 * decay + 0.005),
                    v: vec![0.3 + 20.0 * (-20.0 * t).exp(), 0.3, 0.3 + 0.01 * t.sin()],
                    omega: vec![0.4, 0.4 - 15.0 * (-20.0 * t).exp(), 0.4],
                }
            })
            .collect();
        PlotData {
            title: "synthetic".into(),
            leader: enclose_common::RobotId::FIRST,
            distance_bounds: (-1.5, 1.2),
            angle_bounds: (-0.8, 0.8),
            samples,
            latency: None,
        }
    }

    #[test]
    fn renders_all_figures_as_svg_and_png() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("plots");
        let files = render_all(&out, &synthetic()).unwrap();
        assert_eq!(files.len(), 6);
        for file in &files {
            assert!(std::fs::metadata(file).unwrap().len() > 1000, "{} is empty", file.display());
        }
        let figures = [
            ("fig2-trajectories", "Fig. 2", fig2::Trajectories::SIZE),
            ("fig3-errors", "Fig. 3", fig34::Errors::SIZE),
            ("fig4-inputs", "Fig. 4", fig34::Inputs::SIZE),
        ];
        for (name, title, size) in figures {
            let svg = std::fs::read_to_string(out.join(format!("{name}.svg"))).unwrap();
            assert!(svg.contains(title), "{name}.svg lacks its title");
            assert!(svg.contains("robot 3"), "{name}.svg lacks its legend");
            // The PNG decodes to the figure's size, and is not a blank page.
            let decoder = png::Decoder::new(std::fs::File::open(out.join(format!("{name}.png"))).unwrap());
            let mut reader = decoder.read_info().unwrap();
            let mut pixels = vec![0; reader.output_buffer_size()];
            let frame = reader.next_frame(&mut pixels).unwrap();
            assert_eq!((frame.width, frame.height), size, "{name}");
            assert!(pixels[..frame.buffer_size()].iter().any(|&b| b < 128), "{name}.png has nothing drawn on it");
        }
        let empty = render_all(&dir.path().join("empty"), &PlotData { samples: Vec::new(), ..synthetic() }).unwrap();
        assert_eq!(empty.len(), 6, "a run without samples still gets (empty) figures");
        // To look at the figures: ENCLOSE_KEEP_PLOTS=/some/dir cargo test -p enclose-monitor plots
        if let Ok(keep) = std::env::var("ENCLOSE_KEEP_PLOTS") {
            render_all(Path::new(&keep), &synthetic()).unwrap();
        }
    }

    /// A sweep's figure names every setting, marks the runs that passed, and draws a
    /// line per constraint and for the contacts, whatever the counts (none at all, or
    /// tens of millions).
    #[test]
    fn a_sweep_is_drawn_with_every_setting_and_series() {
        use crate::plots::sweep::{Sweep, SweepCounts, SweepPoint};
        let counts = |k: u64| SweepCounts { distance_6: 0, angle_11: k, closing_angle_10: k / 10, funnel_14: 3 * k, obstacle_18: 7, contacts: k % 2 };
        let points =
            [0, 1, 40_000_000, 12].iter().enumerate().map(|(i, &k)| SweepPoint { label: format!("level {i}"), counts: counts(k), pass: k == 0 }).collect();
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("sweep.svg");
        let files = render_sweep(&file, &Sweep { title: "a sweep".into(), points }).unwrap();
        assert_eq!(files, vec![file.clone(), dir.path().join("sweep.png")]);
        let svg = std::fs::read_to_string(&file).unwrap();
        for text in ["a sweep", "level 0 (pass)", "level 1", "level 2", "level 3", "(14) funnel", "(18) obstacle", "contacts", "robot-steps + 1"] {
            assert!(svg.contains(text), "sweep.svg lacks {text:?}");
        }
        assert!(!svg.contains("level 1 (pass)"), "only passing runs are marked");
        assert!(svg.matches("<polyline").count() >= 6, "a line per series");
        assert!(std::fs::metadata(dir.path().join("sweep.png")).unwrap().len() > 1000);
    }

    #[test]
    fn a_real_time_run_gets_its_latency_histogram() {
        let mut data = synthetic();
        let bins = (1..=30).map(|k| (k as f64, (100.0 * (-(k as f64 - 8.0).powi(2) / 10.0).exp()) as u64)).collect();
        data.latency = Some(LatencyPlot { speed: 4.0, control_period_ms: 10.0, bin_ms: 1.0, bins, p50: 8.0, p99: 14.0 });
        let dir = tempfile::tempdir().unwrap();
        let files = render_all(dir.path(), &data).unwrap();
        assert_eq!(files.len(), 8);
        let svg = std::fs::read_to_string(dir.path().join("latency.svg")).unwrap();
        for text in ["speed 4", "p50 8.00 ms", "p99 14.00 ms", "control period 10.0 ms", "simulated ms"] {
            assert!(svg.contains(text), "latency.svg lacks {text:?}");
        }
        assert!(svg.matches("<rect").count() >= 25, "one bar per non-empty bin");
    }

    #[test]
    fn absurd_values_are_left_out_and_rendering_ends() {
        // A run gone wild: a robot at 1e308 m, infinite and NaN values, an input of -1e308.
        let mut data = synthetic();
        for (k, s) in data.samples.iter_mut().enumerate() {
            if k > 700 {
                s.robots[1] = (1e308, -1e308 * (k as f64 / 1500.0));
                s.e_rho[0] = 1e300;
                s.e_alpha[2] = f64::INFINITY;
                s.v[2] = -1e308;
                s.omega[0] = f64::NAN;
                s.target = (f64::NEG_INFINITY, 3.0);
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("plots");
        let (tx, rx) = std::sync::mpsc::channel();
        let target = out.clone();
        std::thread::spawn(move || tx.send(render_all(&target, &data).map(|f| f.len())).unwrap());
        let rendered = rx.recv_timeout(std::time::Duration::from_secs(60)).expect("rendering ends");
        assert_eq!(rendered.unwrap(), 6);
        let svg = std::fs::read_to_string(out.join("fig2-trajectories.svg")).unwrap();
        assert!(svg.contains("left out"), "the figure says values were left out");
    }
}
