//! The point of a convex polygon (an intersection of half-planes) nearest to a given
//! point, solved exactly: the safety filter's "minimal change" of a command.

use crate::Vec2;

/// The half-plane `normal . u <= bound`, with `normal` a unit vector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HalfPlane {
    pub normal: Vec2,
    pub bound: f64,
}

impl HalfPlane {
    /// `direction . u <= bound` for any non-zero `direction`, normalized; None for a zero
    /// or non-finite direction.
    pub fn new(direction: Vec2, bound: f64) -> Option<Self> {
        let norm = direction.norm();
        (norm > 0.0 && norm.is_finite() && !bound.is_nan()).then(|| HalfPlane { normal: direction / norm, bound: bound / norm })
    }

    /// How far `u` lies outside (positive) or inside (negative) the half-plane.
    pub fn excess(&self, u: &Vec2) -> f64 {
        self.normal.dot(u) - self.bound
    }
}

/// `argmin |u - nominal|^2` subject to every `planes[k]`, or None when their
/// intersection is empty.
///
/// Seidel's incremental method, which holds for any strictly convex objective: take the
/// half-planes in order; when the optimum over the first `k` violates half-plane `k + 1`,
/// the optimum over the first `k + 1` lies on that half-plane's boundary line, where it
/// is the projection of `nominal` onto the line clamped to the interval the earlier
/// half-planes leave. Exact up to rounding (a point is taken as inside when it lies
/// within `1e-12 (1 + |nominal|)` of a boundary), deterministic, O(m^2) for m half-planes
/// and O(m) when few of them bind.
pub fn nearest_feasible(nominal: Vec2, planes: &[HalfPlane]) -> Option<Vec2> {
    let eps = 1e-12 * (1.0 + nominal.norm());
    let mut x = nominal;
    for (k, plane) in planes.iter().enumerate() {
        if plane.excess(&x) <= eps {
            continue;
        }
        // Nearest point to `nominal` on the line `normal . u = bound`, and the line's
        // direction: the optimum is `foot + t dir` with t in [lo, hi], as near 0 as it can.
        let foot = nominal - plane.excess(&nominal) * plane.normal;
        let dir = Vec2::new(-plane.normal.y, plane.normal.x);
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for earlier in &planes[..k] {
            let along = earlier.normal.dot(&dir);
            let room = -earlier.excess(&foot);
            if along.abs() <= 1e-12 {
                // Parallel: the whole line is inside or outside.
                if room < -eps {
                    return None;
                }
            } else if along > 0.0 {
                hi = hi.min(room / along);
            } else {
                lo = lo.max(room / along);
            }
        }
        if lo > hi + eps {
            return None;
        }
        let t = if lo > hi { 0.5 * (lo + hi) } else { 0.0f64.clamp(lo, hi) };
        x = foot + t * dir;
    }
    Some(x)
}

/// `argmin |u - nominal|^2` subject to every `planes[k]` and `|u| <= radius`, or None
/// when they leave nothing.
///
/// The set is convex, so when the optimum over the half-planes alone lies outside the
/// disc, the optimum lies on the circle: the circle's point nearest `nominal` (radially
/// out from the centre) if the half-planes hold there, otherwise an end of the arc of
/// the circle they leave, which is where the circle crosses one of their lines.
pub fn nearest_feasible_in_disc(nominal: Vec2, planes: &[HalfPlane], radius: f64) -> Option<Vec2> {
    if !(radius >= 0.0) {
        return None;
    }
    let x = nearest_feasible(nominal, planes)?;
    let eps = 1e-12 * (1.0 + nominal.norm() + radius);
    if x.norm() <= radius + eps {
        return Some(x);
    }
    let inside = |u: &Vec2| planes.iter().all(|p| p.excess(u) <= eps);
    let mut best: Option<Vec2> = None;
    let mut consider = |u: Vec2| {
        if inside(&u) && best.is_none_or(|b| (u - nominal).norm_squared() < (b - nominal).norm_squared()) {
            best = Some(u);
        }
    };
    let norm = nominal.norm();
    if norm > 0.0 {
        consider(nominal * (radius / norm));
    }
    for p in planes {
        // The line `normal . u = bound` meets the circle at `bound normal +- half dir`.
        let chord = radius * radius - p.bound * p.bound;
        if chord >= 0.0 {
            let dir = Vec2::new(-p.normal.y, p.normal.x) * chord.sqrt();
            let foot = p.normal * p.bound;
            consider(foot + dir);
            consider(foot - dir);
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn plane(nx: f64, ny: f64, bound: f64) -> HalfPlane {
        HalfPlane::new(Vec2::new(nx, ny), bound).unwrap()
    }

    #[test]
    fn inside_is_kept_one_plane_projects_two_meet_at_their_corner() {
        let p = Vec2::new(1.0, 2.0);
        assert_eq!(nearest_feasible(p, &[plane(1.0, 0.0, 3.0)]), Some(p));
        // x <= 0.5: the foot of the perpendicular.
        assert_eq!(nearest_feasible(p, &[plane(1.0, 0.0, 0.5)]), Some(Vec2::new(0.5, 2.0)));
        // x <= 0.5 and y <= 1: the corner.
        let got = nearest_feasible(p, &[plane(1.0, 0.0, 0.5), plane(0.0, 1.0, 1.0)]).unwrap();
        assert!((got - Vec2::new(0.5, 1.0)).norm() < 1e-15);
        // x + y <= 1 from (1, 2): foot at (0, 1).
        let got = nearest_feasible(p, &[plane(1.0, 1.0, 1.0)]).unwrap();
        assert!((got - Vec2::new(0.0, 1.0)).norm() < 1e-15);
    }

    #[test]
    fn an_empty_intersection_is_reported() {
        // x <= -1 and x >= 1.
        assert_eq!(nearest_feasible(Vec2::zeros(), &[plane(1.0, 0.0, -1.0), plane(-1.0, 0.0, -1.0)]), None);
        // A triangle's three sides pushed past each other.
        let planes = [plane(0.0, -1.0, -1.0), plane(1.0, 1.0, 0.0), plane(-1.0, 1.0, 0.0)];
        assert_eq!(nearest_feasible(Vec2::new(0.0, 5.0), &planes), None);
    }

    /// Every candidate an optimum can be: `nominal`, a foot on one line, a corner of two.
    fn brute_force(nominal: Vec2, planes: &[HalfPlane]) -> Option<Vec2> {
        let inside = |u: &Vec2| planes.iter().all(|p| p.excess(u) <= 1e-9);
        let mut candidates = vec![nominal];
        for (i, a) in planes.iter().enumerate() {
            candidates.push(nominal - a.excess(&nominal) * a.normal);
            for b in &planes[i + 1..] {
                let det = a.normal.x * b.normal.y - a.normal.y * b.normal.x;
                if det.abs() > 1e-9 {
                    let x = (a.bound * b.normal.y - b.bound * a.normal.y) / det;
                    let y = (a.normal.x * b.bound - b.normal.x * a.bound) / det;
                    candidates.push(Vec2::new(x, y));
                }
            }
        }
        candidates.into_iter().filter(inside).min_by(|a, b| (a - nominal).norm().total_cmp(&(b - nominal).norm()))
    }

    #[test]
    fn the_disc_cuts_where_the_polygon_does_not() {
        // Far out along x: the circle's point radially out.
        assert_eq!(nearest_feasible_in_disc(Vec2::new(3.0, 0.0), &[], 1.0), Some(Vec2::new(1.0, 0.0)));
        // y >= 0.6 leaves the arc above it: its end nearest (3, 0) is (0.8, 0.6).
        let got = nearest_feasible_in_disc(Vec2::new(3.0, 0.0), &[plane(0.0, -1.0, -0.6)], 1.0).unwrap();
        assert!((got - Vec2::new(0.8, 0.6)).norm() < 1e-12, "{got:?}");
        // y >= 1.5 misses the unit disc.
        assert_eq!(nearest_feasible_in_disc(Vec2::zeros(), &[plane(0.0, -1.0, -1.5)], 1.0), None);
    }

    proptest! {
        /// Against the best of a dense sampling of the circle and the polygon's own optimum
        /// and corners inside the disc.
        #[test]
        fn the_disc_optimum_is_feasible_and_nothing_sampled_is_nearer(
            nominal in (-5.0f64..5.0, -5.0f64..5.0),
            raw in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -3.0f64..3.0), 0..6),
            radius in 0.01f64..4.0,
        ) {
            let nominal = Vec2::new(nominal.0, nominal.1);
            let planes: Vec<HalfPlane> = raw.iter().filter_map(|&(x, y, b)| HalfPlane::new(Vec2::new(x, y), b)).collect();
            let inside = |u: &Vec2| u.norm() <= radius * (1.0 + 1e-9) && planes.iter().all(|p| p.excess(u) <= 1e-9);
            let mut samples: Vec<Vec2> = (0..4000).map(|k| {
                let a = std::f64::consts::TAU * k as f64 / 4000.0;
                Vec2::new(a.cos(), a.sin()) * radius
            }).collect();
            samples.extend(brute_force(nominal, &planes));
            let sampled = samples.into_iter().filter(|u| inside(u)).map(|u| (u - nominal).norm()).fold(f64::INFINITY, f64::min);
            match nearest_feasible_in_disc(nominal, &planes, radius) {
                Some(g) => {
                    prop_assert!(inside(&g), "{g:?} outside");
                    prop_assert!((g - nominal).norm() <= sampled + 1e-9, "{g:?} farther than a sample at {sampled}");
                }
                None => prop_assert!(sampled.is_infinite(), "None, but a sample at {sampled} is feasible"),
            }
        }

        #[test]
        fn matches_the_brute_force_optimum(
            nominal in (-5.0f64..5.0, -5.0f64..5.0),
            raw in proptest::collection::vec((-1.0f64..1.0, -1.0f64..1.0, -3.0f64..3.0), 1..9),
        ) {
            let nominal = Vec2::new(nominal.0, nominal.1);
            let planes: Vec<HalfPlane> = raw.iter().filter_map(|&(x, y, b)| HalfPlane::new(Vec2::new(x, y), b)).collect();
            prop_assume!(planes.iter().all(|p| p.normal.norm() > 0.5));
            let got = nearest_feasible(nominal, &planes);
            let want = brute_force(nominal, &planes);
            match (got, want) {
                (Some(g), Some(w)) => {
                    prop_assert!(planes.iter().all(|p| p.excess(&g) <= 1e-9), "{g:?} outside");
                    prop_assert!(((g - nominal).norm() - (w - nominal).norm()).abs() < 1e-7, "{g:?} vs {w:?}");
                }
                (None, None) => {}
                (g, w) => prop_assert!(false, "solver {g:?}, brute force {w:?}"),
            }
        }
    }
}
