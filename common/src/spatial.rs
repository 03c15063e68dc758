//! Neighbours among many discs in about O(n) per step: the discs' centres sorted by x
//! (sweep and prune), re-sorted from the previous step's order, which robots moving a
//! little per step leave almost sorted.

use crate::Vec2;

/// Points sorted by their x coordinate.
#[derive(Debug, Clone, Default)]
pub struct SweepIndex {
    /// Point indices in increasing x.
    order: Vec<usize>,
    /// `rank[i]`: position of point `i` in `order`.
    rank: Vec<usize>,
    /// x of `order[k]`, for the scans.
    xs: Vec<f64>,
}

impl SweepIndex {
    /// Sorts `points` by x, starting from the last order (insertion sort: linear when
    /// points kept their order, quadratic at worst). NaN coordinates sort last.
    pub fn update(&mut self, points: &[Vec2]) {
        let n = points.len();
        if self.order.len() != n {
            self.order = (0..n).collect();
        }
        let key = |i: usize| points[i].x;
        for k in 1..n {
            let item = self.order[k];
            let mut at = k;
            while at > 0 && key(self.order[at - 1]).total_cmp(&key(item)).is_gt() {
                self.order[at] = self.order[at - 1];
                at -= 1;
            }
            self.order[at] = item;
        }
        self.rank.resize(n, 0);
        self.xs.clear();
        for (k, &i) in self.order.iter().enumerate() {
            self.rank[i] = k;
            self.xs.push(points[i].x);
        }
    }

    /// Calls `f(j)` for every indexed point `j` other than `skip` whose x lies within
    /// `reach` of `x`.
    pub fn for_each_near(&self, x: f64, reach: f64, skip: Option<usize>, mut f: impl FnMut(usize)) {
        let start = self.xs.partition_point(|&xk| xk < x - reach);
        for k in start..self.xs.len() {
            if self.xs[k] > x + reach {
                break;
            }
            let j = self.order[k];
            if Some(j) != skip {
                f(j);
            }
        }
    }

    /// The smallest clearance `|p_i - p_j| - r_i - r_j` between disc `i` and any other
    /// indexed disc (+inf if there is none), exactly: the scan outwards in x stops once
    /// the x distance alone rules out anything smaller.
    ///
    /// where `points`, `radii` are the discs' centres and radii (m, the points the index
    /// was updated with) and `r_max` at least every radius (m).
    pub fn min_clearance(&self, i: usize, points: &[Vec2], radii: &[f64], r_max: f64) -> f64 {
        let (me, ri) = (points[i], radii[i]);
        let mut best = f64::INFINITY;
        let visit = |k: usize, best: &mut f64| -> bool {
            let j = self.order[k];
            if (self.xs[k] - me.x).abs() - ri - r_max > *best {
                return false;
            }
            *best = best.min((points[j] - me).norm() - ri - radii[j]);
            true
        };
        let at = self.rank[i];
        for k in (0..at).rev() {
            if !visit(k, &mut best) {
                break;
            }
        }
        for k in at + 1..self.order.len() {
            if !visit(k, &mut best) {
                break;
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn brute_min(i: usize, points: &[Vec2], radii: &[f64]) -> f64 {
        (0..points.len()).filter(|&j| j != i).map(|j| (points[j] - points[i]).norm() - radii[i] - radii[j]).fold(f64::INFINITY, f64::min)
    }

    proptest! {
        #[test]
        fn neighbours_and_clearances_match_brute_force(
            raw in proptest::collection::vec((-50.0f64..50.0, -50.0f64..50.0, 0.1f64..3.0), 1..60),
            moves in proptest::collection::vec((-2.0f64..2.0, -2.0f64..2.0), 60),
            reach in 0.0f64..10.0,
        ) {
            let mut points: Vec<Vec2> = raw.iter().map(|&(x, y, _)| Vec2::new(x, y)).collect();
            let radii: Vec<f64> = raw.iter().map(|r| r.2).collect();
            let r_max = radii.iter().cloned().fold(0.0, f64::max);
            let mut index = SweepIndex::default();
            // Twice: once fresh, once re-sorted from the first order after a move.
            for round in 0..2 {
                if round == 1 {
                    for (p, m) in points.iter_mut().zip(&moves) { *p += Vec2::new(m.0, m.1); }
                }
                index.update(&points);
                for i in 0..points.len() {
                    let want = brute_min(i, &points, &radii);
                    let got = index.min_clearance(i, &points, &radii, r_max);
                    prop_assert!(got == want || (got - want).abs() < 1e-12, "{got} vs {want}");
                    let mut near = Vec::new();
                    index.for_each_near(points[i].x, reach, Some(i), |j| near.push(j));
                    near.sort();
                    let want: Vec<usize> = (0..points.len()).filter(|&j| j != i && (points[j].x - points[i].x).abs() <= reach).collect();
                    prop_assert_eq!(near, want);
                }
            }
        }
    }
}
