//! Quadric edge-collapse decimation (Garland and Heckbert 1997), for the
//! `mesh_error` flaw: the coarser mesh a photogrammetry tool hands over.
//! Each collapse takes the edge whose merged vertex, placed where it best
//! fits the planes of both ends' faces, moves the surface least; a collapse
//! that would fold a face over or pinch the surface (the link condition) is
//! skipped, and open borders weigh as planes across them so they stay put.

use glam::{DMat3, DVec3, Vec3};
use std::cmp::Reverse;
use std::collections::{BinaryHeap, HashMap, HashSet};

/// A symmetric 4 × 4 quadric: the 3 × 3 block, the linear part, the constant.
#[derive(Clone, Copy, Default)]
struct Quadric {
    a: [f64; 6],
    b: DVec3,
    c: f64,
}

impl Quadric {
    /// The squared distance to the plane n·x + d = 0, times `w`.
    fn plane(n: DVec3, d: f64, w: f64) -> Quadric {
        Quadric {
            a: [
                w * n.x * n.x,
                w * n.x * n.y,
                w * n.x * n.z,
                w * n.y * n.y,
                w * n.y * n.z,
                w * n.z * n.z,
            ],
            b: n * (w * d),
            c: w * d * d,
        }
    }

    fn add(&mut self, o: &Quadric) {
        for (x, y) in self.a.iter_mut().zip(o.a) {
            *x += y;
        }
        self.b += o.b;
        self.c += o.c;
    }

    fn matrix(&self) -> DMat3 {
        let a = &self.a;
        DMat3::from_cols(
            DVec3::new(a[0], a[1], a[2]),
            DVec3::new(a[1], a[3], a[4]),
            DVec3::new(a[2], a[4], a[5]),
        )
    }

    fn cost(&self, x: DVec3) -> f64 {
        (x.dot(self.matrix() * x) + 2.0 * self.b.dot(x) + self.c).max(0.0)
    }

    /// The point of least cost, or the best of `ends` and their midpoint
    /// when the quadric is nearly singular (a flat or straight patch).
    fn best(&self, ends: [DVec3; 2]) -> DVec3 {
        let m = self.matrix();
        let scale = self.a.iter().map(|x| x.abs()).fold(0.0, f64::max);
        if m.determinant().abs() > 1e-9 * scale.powi(3) && scale > 0.0 {
            let x = -(m.inverse() * self.b);
            // Far outside the edge's neighbourhood is a numerical artefact.
            let mid = (ends[0] + ends[1]) * 0.5;
            if x.is_finite() && (x - mid).length() <= 2.0 * (ends[0] - ends[1]).length() {
                return x;
            }
        }
        let mid = (ends[0] + ends[1]) * 0.5;
        [ends[0], ends[1], mid]
            .into_iter()
            .min_by(|p, q| self.cost(*p).total_cmp(&self.cost(*q)))
            .unwrap_or(mid)
    }
}

fn face_normal(p: &[DVec3], t: [u32; 3]) -> DVec3 {
    let [a, b, c] = t.map(|i| p[i as usize]);
    (b - a).cross(c - a)
}

/// Decimates to at most `target` triangles (fewer collapses where every
/// remaining one is refused): positions and triangles, unused vertices
/// dropped, orientation kept.
pub fn decimate(
    positions: &[Vec3],
    triangles: &[[u32; 3]],
    target: usize,
) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut pos: Vec<DVec3> = positions.iter().map(|p| p.as_dvec3()).collect();
    let mut tris: Vec<[u32; 3]> = triangles.to_vec();
    let mut alive_t = vec![true; tris.len()];
    let mut faces: Vec<Vec<usize>> = vec![Vec::new(); pos.len()];
    for (t, tri) in tris.iter().enumerate() {
        for &v in tri {
            faces[v as usize].push(t);
        }
    }
    // Face planes, area-weighted, and border planes.
    let mut q = vec![Quadric::default(); pos.len()];
    let mut edge_faces: HashMap<(u32, u32), u32> = HashMap::new();
    for tri in &tris {
        let n = face_normal(&pos, *tri);
        let area = n.length();
        if area > 0.0 {
            let nn = n / area;
            let pl = Quadric::plane(nn, -nn.dot(pos[tri[0] as usize]), area * 0.5);
            for &v in tri {
                q[v as usize].add(&pl);
            }
        }
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            *edge_faces.entry((a.min(b), a.max(b))).or_default() += 1;
        }
    }
    for tri in &tris {
        let n = face_normal(&pos, *tri);
        for k in 0..3 {
            let (a, b) = (tri[k], tri[(k + 1) % 3]);
            if edge_faces.get(&(a.min(b), a.max(b))) == Some(&1) {
                let e = pos[b as usize] - pos[a as usize];
                let across = e.cross(n).normalize_or_zero();
                if across != DVec3::ZERO {
                    // Heavy, so that a border moves only along itself.
                    let pl = Quadric::plane(
                        across,
                        -across.dot(pos[a as usize]),
                        1e3 * e.length_squared(),
                    );
                    q[a as usize].add(&pl);
                    q[b as usize].add(&pl);
                }
            }
        }
    }
    let mut version = vec![0u32; pos.len()];
    let mut alive_v = vec![true; pos.len()];
    let mut heap = BinaryHeap::new();
    let push =
        |heap: &mut BinaryHeap<_>, q: &[Quadric], pos: &[DVec3], ver: &[u32], a: u32, b: u32| {
            let mut qq = q[a as usize];
            qq.add(&q[b as usize]);
            let x = qq.best([pos[a as usize], pos[b as usize]]);
            let cost = qq.cost(x);
            heap.push(Reverse((
                cost.to_bits(),
                a,
                b,
                ver[a as usize],
                ver[b as usize],
            )));
        };
    for &(a, b) in edge_faces.keys() {
        push(&mut heap, &q, &pos, &version, a, b);
    }
    let mut live = tris.len();
    let neighbours = |faces: &[Vec<usize>], tris: &[[u32; 3]], alive_t: &[bool], v: u32| {
        let mut s = HashSet::new();
        for &t in &faces[v as usize] {
            if alive_t[t] {
                for &w in &tris[t] {
                    if w != v {
                        s.insert(w);
                    }
                }
            }
        }
        s
    };
    while live > target {
        let Some(Reverse((_, a, b, va, vb))) = heap.pop() else {
            break;
        };
        let (ua, ub) = (a as usize, b as usize);
        if !(alive_v[ua] && alive_v[ub]) || version[ua] != va || version[ub] != vb {
            continue;
        }
        let shared: Vec<usize> = faces[ua]
            .iter()
            .copied()
            .filter(|&t| alive_t[t] && tris[t].contains(&b))
            .collect();
        if shared.is_empty() {
            continue;
        }
        // Link condition: the ends share exactly the vertices opposite the edge.
        let na = neighbours(&faces, &tris, &alive_t, a);
        let nb = neighbours(&faces, &tris, &alive_t, b);
        let common = na.intersection(&nb).count();
        if common != shared.len() {
            continue;
        }
        let mut qq = q[ua];
        qq.add(&q[ub]);
        let x = qq.best([pos[ua], pos[ub]]);
        // No face around either end may fold over.
        let folds = faces[ua].iter().chain(&faces[ub]).any(|&t| {
            if !alive_t[t] || shared.contains(&t) {
                return false;
            }
            let before = face_normal(&pos, tris[t]);
            let [p0, p1, p2] = tris[t].map(|v| if v == a || v == b { x } else { pos[v as usize] });
            let after = (p1 - p0).cross(p2 - p0);
            after.dot(before) <= 0.1 * before.length() * after.length()
        });
        if folds {
            continue;
        }
        for &t in &shared {
            alive_t[t] = false;
            live -= 1;
        }
        let moved: Vec<usize> = faces[ub].clone();
        for t in moved {
            if alive_t[t] {
                for w in tris[t].iter_mut() {
                    if *w == b {
                        *w = a;
                    }
                }
                faces[ua].push(t);
            }
        }
        faces[ub].clear();
        faces[ua].retain(|&t| alive_t[t]);
        faces[ua].sort_unstable();
        faces[ua].dedup();
        alive_v[ub] = false;
        pos[ua] = x;
        q[ua] = qq;
        version[ua] += 1;
        for w in neighbours(&faces, &tris, &alive_t, a) {
            push(&mut heap, &q, &pos, &version, a.min(w), a.max(w));
        }
    }
    // Compact.
    let mut remap = vec![u32::MAX; pos.len()];
    let mut out_p = Vec::new();
    let mut out_t = Vec::new();
    for (t, tri) in tris.iter().enumerate() {
        if !alive_t[t] {
            continue;
        }
        out_t.push(tri.map(|v| {
            let r = &mut remap[v as usize];
            if *r == u32::MAX {
                *r = out_p.len() as u32;
                out_p.push(pos[v as usize].as_vec3());
            }
            *r
        }));
    }
    (out_p, out_t)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::shapes::geodesic_sphere;

    #[test]
    fn a_sphere_decimated_keeps_its_shape_and_stays_closed() {
        let (p, t) = geodesic_sphere(12);
        let (dp, dt) = decimate(&p, &t, t.len() / 4);
        assert!(
            dt.len() <= t.len() / 4 && dt.len() >= t.len() / 4 - 2,
            "{}",
            dt.len()
        );
        // Closed: every edge in exactly two triangles, once each way.
        let mut e: HashMap<(u32, u32), i32> = HashMap::new();
        for tri in &dt {
            for k in 0..3 {
                *e.entry((tri[k], tri[(k + 1) % 3])).or_default() += 1;
            }
        }
        for (&(a, b), &n) in &e {
            assert_eq!(n, 1, "edge {a}-{b} used {n} times one way");
            assert_eq!(e.get(&(b, a)), Some(&1), "edge {a}-{b} is a border");
        }
        // Euler characteristic of a sphere.
        assert_eq!(dp.len() as i64 - e.len() as i64 / 2 + dt.len() as i64, 2);
        // Every vertex stays near the unit sphere, every face faces out.
        for v in &dp {
            assert!((v.length() - 1.0).abs() < 0.03, "{}", v.length());
        }
        for tri in &dt {
            let [a, b, c] = tri.map(|i| dp[i as usize]);
            assert!((b - a).cross(c - a).dot(a + b + c) > 0.0);
        }
    }
}
