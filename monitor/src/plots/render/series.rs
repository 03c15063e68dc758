//! Data helpers for the figures: subsampling, NaN gaps and axis ranges.

use crate::plots::data::{PlotData, PlotSample};

/// Most points drawn for one line.
pub const MAX_POINTS: usize = 4000;

/// `(t, f(sample))` for every `stride`-th sample, so that at most [`MAX_POINTS`] remain.
pub fn series(data: &PlotData, f: impl Fn(&PlotSample) -> f64) -> Vec<(f64, f64)> {
    sampled(data).map(|s| (s.t, f(s))).collect()
}

/// `f(sample)` as an `(x, y)` point, subsampled like [`series`].
pub fn path(data: &PlotData, f: impl Fn(&PlotSample) -> Option<(f64, f64)>) -> Vec<(f64, f64)> {
    sampled(data).map(|s| f(s).unwrap_or((f64::NAN, f64::NAN))).collect()
}

/// The samples kept for drawing (the last one always included).
fn sampled(data: &PlotData) -> impl Iterator<Item = &PlotSample> {
    let n = data.samples.len();
    let stride = n.div_ceil(MAX_POINTS).max(1);
    data.samples.iter().enumerate().filter(move |(k, _)| k % stride == 0 || k + 1 == n).map(|(_, s)| s)
}

/// The runs of finite points: a NaN (or infinite) coordinate is a gap.
pub fn split_gaps(points: &[(f64, f64)]) -> Vec<&[(f64, f64)]> {
    points.split(|(x, y)| !x.is_finite() || !y.is_finite()).filter(|run| !run.is_empty()).collect()
}

/// Smallest and largest plottable value (finite, within [`super::chart::PLOT_LIMIT`]), if any.
pub fn finite_range(values: impl IntoIterator<Item = f64>) -> Option<(f64, f64)> {
    values.into_iter().filter(|v| v.abs() <= super::chart::PLOT_LIMIT).fold(None, |acc, v| match acc {
        None => Some((v, v)),
        Some((lo, hi)) => Some((lo.min(v), hi.max(v))),
    })
}

/// `range` widened by `frac` of its span on each side; never empty.
pub fn padded(range: Option<(f64, f64)>, frac: f64) -> (f64, f64) {
    let (lo, hi) = range.unwrap_or((0.0, 1.0));
    let span = hi - lo;
    if span > 1e-12 * lo.abs().max(hi.abs()).max(1.0) {
        (lo - frac * span, hi + frac * span)
    } else {
        let half = 0.5 * lo.abs().max(1e-3);
        (lo - half, hi + half)
    }
}

/// A y range that ignores rare spikes: the 1st..99th percentile widened by
/// half its span each side (never beyond the data, never narrower than a tenth
/// of its magnitude, so that a constant input is not magnified into noise).
/// Also tells whether any value falls outside it.
pub fn robust_range(values: impl IntoIterator<Item = f64>) -> ((f64, f64), bool) {
    let mut v: Vec<f64> = values.into_iter().filter(|v| v.abs() <= super::chart::PLOT_LIMIT).collect();
    if v.is_empty() {
        return (padded(None, 0.0), false);
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((v.len() - 1) as f64 * p).round() as usize];
    let (p1, p99) = (at(0.01), at(0.99));
    let widen = 0.5 * (p99 - p1);
    let (min, max) = (v[0], v[v.len() - 1]);
    let (lo, hi) = with_min_span(((p1 - widen).max(min), (p99 + widen).min(max)));
    (padded(Some((lo, hi)), 0.05), min < lo || max > hi)
}

/// `range`, widened about its middle to at least a tenth of its magnitude (and 1e-3).
fn with_min_span((lo, hi): (f64, f64)) -> (f64, f64) {
    let span = (0.1 * lo.abs().max(hi.abs())).max(1e-3);
    if hi - lo >= span {
        return (lo, hi);
    }
    let mid = 0.5 * (lo + hi);
    (mid - 0.5 * span, mid + 0.5 * span)
}

/// First and last sample time.
pub fn time_range(data: &PlotData) -> (f64, f64) {
    let t = data.samples.iter().map(|s| s.t);
    padded(finite_range(t), 0.0)
}

/// Index of the sample where obstacle `j` is closest to the target.
pub fn closest_approach(data: &PlotData, j: usize) -> Option<usize> {
    let dist = |s: &PlotSample| s.obstacles.get(j).map_or(f64::INFINITY, |o| (o.0 - s.target.0).hypot(o.1 - s.target.1));
    (0..data.samples.len()).filter(|&k| dist(&data.samples[k]).is_finite()).min_by(|&a, &b| dist(&data.samples[a]).total_cmp(&dist(&data.samples[b])))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaps_split_and_ranges_ignore_spikes() {
        let pts = [(0.0, 1.0), (1.0, f64::NAN), (2.0, 2.0), (3.0, 3.0)];
        assert_eq!(split_gaps(&pts).iter().map(|r| r.len()).collect::<Vec<_>>(), vec![1, 2]);
        let mut v: Vec<f64> = (0..1000).map(|k| (k as f64 * 0.01).sin()).collect();
        v[0] = 100.0;
        let ((lo, hi), clipped) = robust_range(v);
        assert!(clipped && hi < 3.0 && lo > -3.0);
    }
}
