//! View resampling (paper §3.1, Eq. 4–5, Fig. 3).
//!
//! Each camera's direction from the element's centre is projected into the
//! element's frame, x = (d·x′ + 1)/2, y = (d·y′ + 1)/2. The full-visible views
//! are Delaunay-triangulated (spade); part-visible views are then tried in
//! K order, and one is added when the current triangulation mispredicts its
//! valid texels by more than a threshold (Eq. 5). The regular n×n grid is
//! sampled by blending the views of the enclosing triangle.
//!
//! Stable rules for awkward inputs: outside the hull of the views, a grid
//! cell takes the nearest point on the hull (so the border views extend
//! outward); views projecting to the same point are averaged; collinear views
//! interpolate along their line; one view is used everywhere; no view gives
//! no weights (the caller falls back to each texel's mean).

use spade::{DelaunayTriangulation, Point2, PositionInTriangulation, Triangulation};

/// Blend weights over views: (view index, weight), weights summing to one.
pub type Blend = Vec<(u32, f32)>;

/// A set of projected views that can be queried for blend weights.
pub struct ViewSet {
    /// Distinct projected positions; `groups[v]` lists the views at vertex v.
    tri: DelaunayTriangulation<Point2<f64>>,
    groups: Vec<Vec<u32>>,
    points: Vec<[f64; 2]>,
}

impl Default for ViewSet {
    fn default() -> Self {
        Self::new()
    }
}

impl ViewSet {
    /// An empty set.
    pub fn new() -> ViewSet {
        ViewSet {
            tri: DelaunayTriangulation::new(),
            groups: Vec::new(),
            points: Vec::new(),
        }
    }

    /// Number of distinct projected positions.
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    /// Whether no view was added.
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// Adds view `id` at projected position `p` (clamped into [0, 1]²; a
    /// non-finite position is ignored and `false` returned).
    pub fn add(&mut self, id: u32, p: [f64; 2]) -> bool {
        if !(p[0].is_finite() && p[1].is_finite()) {
            return false;
        }
        let p = [p[0].clamp(0.0, 1.0), p[1].clamp(0.0, 1.0)];
        match self.tri.insert(Point2::new(p[0], p[1])) {
            Ok(h) => {
                let i = h.index();
                if i == self.groups.len() {
                    self.groups.push(vec![id]);
                    self.points.push(p);
                } else {
                    self.groups[i].push(id);
                }
                true
            }
            Err(_) => false,
        }
    }

    /// Blend weights at `q`.
    pub fn blend(&self, q: [f64; 2]) -> Blend {
        self.blend_covered(q).0
    }

    /// Blend weights at `q`, and whether `q` lies in the hull of three or
    /// more views that span an area: where the blend interpolates rather
    /// than extends the border.
    pub fn blend_covered(&self, q: [f64; 2]) -> (Blend, bool) {
        let (per_vertex, covered) = self.vertex_weights(q);
        let mut out: Blend = Vec::with_capacity(per_vertex.len() + 2);
        for (v, w) in per_vertex {
            let g = &self.groups[v];
            let share = w / g.len() as f64;
            for &id in g {
                out.push((id, share as f32));
            }
        }
        (out, covered)
    }

    fn vertex_weights(&self, q: [f64; 2]) -> (Vec<(usize, f64)>, bool) {
        match self.groups.len() {
            0 => return (Vec::new(), false),
            1 => return (vec![(0, 1.0)], false),
            _ => {}
        }
        if self.tri.all_vertices_on_line() {
            return (self.along_line(q), false);
        }
        let qp = Point2::new(q[0], q[1]);
        match self.tri.locate(qp) {
            PositionInTriangulation::OnVertex(v) => (vec![(v.index(), 1.0)], true),
            PositionInTriangulation::OnEdge(e) => {
                let [a, b] = self
                    .tri
                    .directed_edge(e)
                    .vertices()
                    .map(|v| v.fix().index());
                (segment_weights(&self.points, a, b, q), true)
            }
            PositionInTriangulation::OnFace(f) => {
                let vs = self.tri.face(f).vertices().map(|v| v.fix().index());
                let [a, b, c] = vs.map(|i| self.points[i]);
                let w = match barycentric(a, b, c, q) {
                    Some(w) => vs.iter().zip(w).map(|(&i, w)| (i, w)).collect(),
                    None => self.nearest_on_hull(q),
                };
                (w, true)
            }
            PositionInTriangulation::OutsideOfConvexHull(_) => (self.nearest_on_hull(q), false),
            PositionInTriangulation::NoTriangulation => (vec![(0, 1.0)], false),
        }
    }

    /// The closest point of the hull boundary, as a blend of its edge's ends.
    fn nearest_on_hull(&self, q: [f64; 2]) -> Vec<(usize, f64)> {
        let mut best: Option<(f64, usize, usize)> = None;
        for e in self.tri.convex_hull() {
            let [a, b] = e.vertices().map(|v| v.fix().index());
            let d = segment_distance(self.points[a], self.points[b], q);
            if best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, a, b));
            }
        }
        match best {
            Some((_, a, b)) => segment_weights(&self.points, a, b, q),
            None => vec![(0, 1.0)],
        }
    }

    /// Collinear views: interpolate between the two neighbours along the line.
    fn along_line(&self, q: [f64; 2]) -> Vec<(usize, f64)> {
        // The line through the two points farthest apart.
        let (mut a, mut b, mut far) = (0, 0, -1.0);
        for i in 0..self.points.len() {
            for j in i + 1..self.points.len() {
                let d = dist2(self.points[i], self.points[j]);
                if d > far {
                    (a, b, far) = (i, j, d);
                }
            }
        }
        let (pa, pb) = (self.points[a], self.points[b]);
        let dir = [pb[0] - pa[0], pb[1] - pa[1]];
        let len2 = (dir[0] * dir[0] + dir[1] * dir[1]).max(1e-300);
        let param = |p: [f64; 2]| ((p[0] - pa[0]) * dir[0] + (p[1] - pa[1]) * dir[1]) / len2;
        let tq = param(q);
        let mut order: Vec<(f64, usize)> = (0..self.points.len())
            .map(|i| (param(self.points[i]), i))
            .collect();
        order.sort_by(|x, y| x.0.total_cmp(&y.0));
        if tq <= order[0].0 {
            return vec![(order[0].1, 1.0)];
        }
        for w in order.windows(2) {
            if tq <= w[1].0 {
                let span = (w[1].0 - w[0].0).max(1e-300);
                let s = ((tq - w[0].0) / span).clamp(0.0, 1.0);
                return vec![(w[0].1, 1.0 - s), (w[1].1, s)];
            }
        }
        vec![(order[order.len() - 1].1, 1.0)]
    }
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

fn segment_param(a: [f64; 2], b: [f64; 2], q: [f64; 2]) -> f64 {
    let d = [b[0] - a[0], b[1] - a[1]];
    let len2 = d[0] * d[0] + d[1] * d[1];
    if len2 <= 0.0 {
        return 0.0;
    }
    (((q[0] - a[0]) * d[0] + (q[1] - a[1]) * d[1]) / len2).clamp(0.0, 1.0)
}

fn segment_distance(a: [f64; 2], b: [f64; 2], q: [f64; 2]) -> f64 {
    let t = segment_param(a, b, q);
    dist2([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])], q)
}

fn segment_weights(points: &[[f64; 2]], a: usize, b: usize, q: [f64; 2]) -> Vec<(usize, f64)> {
    let t = segment_param(points[a], points[b], q);
    vec![(a, 1.0 - t), (b, t)]
}

/// Barycentric weights of `q` in triangle (a, b, c), clamped to the triangle
/// and renormalised; `None` for a numerically flat triangle.
fn barycentric(a: [f64; 2], b: [f64; 2], c: [f64; 2], q: [f64; 2]) -> Option<[f64; 3]> {
    let det = (b[1] - c[1]) * (a[0] - c[0]) + (c[0] - b[0]) * (a[1] - c[1]);
    if det.abs() < 1e-18 {
        return None;
    }
    let l0 = ((b[1] - c[1]) * (q[0] - c[0]) + (c[0] - b[0]) * (q[1] - c[1])) / det;
    let l1 = ((c[1] - a[1]) * (q[0] - c[0]) + (a[0] - c[0]) * (q[1] - c[1])) / det;
    let w = [l0.max(0.0), l1.max(0.0), (1.0 - l0 - l1).max(0.0)];
    let s = w[0] + w[1] + w[2];
    (s > 0.0 && s.is_finite()).then(|| w.map(|v| v / s))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sum(b: &Blend) -> f32 {
        b.iter().map(|x| x.1).sum()
    }

    #[test]
    fn inside_a_triangle_weights_are_barycentric() {
        let mut s = ViewSet::new();
        s.add(0, [0.0, 0.0]);
        s.add(1, [1.0, 0.0]);
        s.add(2, [0.0, 1.0]);
        let b = s.blend([0.25, 0.25]);
        let w = |id| b.iter().find(|x| x.0 == id).map(|x| x.1).unwrap_or(0.0);
        assert!(
            (w(0) - 0.5).abs() < 1e-6 && (w(1) - 0.25).abs() < 1e-6 && (w(2) - 0.25).abs() < 1e-6,
            "{b:?}"
        );
        // Outside: the nearest hull point, on the hypotenuse here.
        let b = s.blend([1.0, 1.0]);
        assert!(
            (w2(&b, 1) - 0.5).abs() < 1e-6 && (w2(&b, 2) - 0.5).abs() < 1e-6,
            "{b:?}"
        );
        // The hull covers its inside and border, not what lies beyond.
        let covers = |q| s.blend_covered(q).1;
        assert!(covers([0.25, 0.25]) && covers([0.5, 0.5]) && covers([0.0, 0.0]));
        assert!(!covers([1.0, 1.0]) && !covers([0.6, 0.6]));
    }

    fn w2(b: &Blend, id: u32) -> f32 {
        b.iter().filter(|x| x.0 == id).map(|x| x.1).sum()
    }

    #[test]
    fn degenerate_view_sets_still_blend() {
        let mut s = ViewSet::new();
        assert!(s.blend([0.5, 0.5]).is_empty());
        s.add(7, [0.3, 0.3]);
        assert_eq!(s.blend([0.9, 0.1]), vec![(7, 1.0)]);
        // One view (or views on a line) spans no area: nothing is covered.
        assert!(!s.blend_covered([0.3, 0.3]).1);
        // Duplicates are averaged.
        s.add(8, [0.3, 0.3]);
        let b = s.blend([0.0, 1.0]);
        assert!(
            (w2(&b, 7) - 0.5).abs() < 1e-6 && (w2(&b, 8) - 0.5).abs() < 1e-6,
            "{b:?}"
        );
        // Collinear: interpolate along the line, clamp at its ends.
        s.add(9, [0.5, 0.5]);
        s.add(10, [0.7, 0.7]);
        let b = s.blend([0.6, 0.6]);
        assert!(
            (w2(&b, 9) - 0.5).abs() < 1e-6 && (w2(&b, 10) - 0.5).abs() < 1e-6,
            "{b:?}"
        );
        let b = s.blend([1.0, 1.0]);
        assert_eq!(b, vec![(10, 1.0)]);
        // (0.9, 0.0) projects onto the line at (0.45, 0.45): three quarters of
        // the way from the duplicates at (0.3, 0.3) to view 9 at (0.5, 0.5).
        let b = s.blend([0.9, 0.0]);
        assert!((sum(&b) - 1.0).abs() < 1e-6);
        assert!(
            (w2(&b, 9) - 0.75).abs() < 1e-6
                && (w2(&b, 7) - 0.125).abs() < 1e-6
                && (w2(&b, 8) - 0.125).abs() < 1e-6,
            "{b:?}"
        );
        // NaN positions are refused, not inserted.
        assert!(!s.add(11, [f64::NAN, 0.0]));
    }
}
