//! Ray casting against a mesh, shared by the simulator and the encoder's
//! visibility pass. A compact bounding volume hierarchy over triangles: binned SAH build,
//! flattened nodes, closest-hit and any-hit queries.
//!
//! Ours rather than a crate's: it is about 250 lines, exact about which
//! triangle a ray hits (the simulator's determinism rests on it), and the
//! encoder's visibility pass reuses it without pulling in a second maths library.

use glam::Vec3;

/// A ray-triangle hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the (unit) ray direction.
    pub t: f32,
    /// The triangle.
    pub triangle: u32,
    /// Barycentric weight of corner 1.
    pub u: f32,
    /// Barycentric weight of corner 2.
    pub v: f32,
}

#[derive(Debug, Clone, Copy)]
struct Node {
    min: Vec3,
    max: Vec3,
    /// Leaf: first primitive; inner: index of the right child (left is next).
    start: u32,
    /// Primitive count; 0 for inner nodes.
    count: u32,
}

/// The hierarchy, owning a copy of the triangles' corners in leaf order.
#[derive(Debug, Clone)]
pub struct Bvh {
    nodes: Vec<Node>,
    /// Triangle corners, reordered to follow the leaves.
    tris: Vec<[Vec3; 3]>,
    /// Original triangle id of each reordered triangle.
    ids: Vec<u32>,
}

const BINS: usize = 12;
const LEAF_MAX: usize = 4;

impl Bvh {
    /// Builds a BVH over the triangles of `positions`/`triangles`.
    pub fn new(positions: &[Vec3], triangles: &[[u32; 3]]) -> Bvh {
        let tris: Vec<[Vec3; 3]> = triangles
            .iter()
            .map(|t| t.map(|v| positions[v as usize]))
            .collect();
        let mut ids: Vec<u32> = (0..tris.len() as u32).collect();
        let centroids: Vec<Vec3> = tris.iter().map(|t| (t[0] + t[1] + t[2]) / 3.0).collect();
        let mut nodes = Vec::with_capacity(2 * tris.len().max(1));
        build(&tris, &centroids, &mut ids, (0, tris.len()), 0, &mut nodes);
        let ordered = ids.iter().map(|&i| tris[i as usize]).collect();
        Bvh {
            nodes,
            tris: ordered,
            ids,
        }
    }

    /// The closest hit with `t` in `(t_min, t_max)`.
    pub fn closest(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<Hit> {
        // An empty mesh has one empty root, which is not a leaf: nothing to hit.
        if self.tris.is_empty() {
            return None;
        }
        let inv = dir.recip();
        let mut best: Option<Hit> = None;
        let mut t_far = t_max;
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let node = &self.nodes[stack[sp] as usize];
            if slab(node, origin, inv, t_far).is_none() {
                continue;
            }
            if node.count > 0 {
                for k in node.start..node.start + node.count {
                    if let Some((t, u, v)) = intersect(&self.tris[k as usize], origin, dir) {
                        if t > t_min && t < t_far {
                            t_far = t;
                            best = Some(Hit {
                                t,
                                triangle: self.ids[k as usize],
                                u,
                                v,
                            });
                        }
                    }
                }
            } else {
                let left = stack[sp] + 1;
                let right = node.start;
                // Visit the nearer child first so t_far shrinks early.
                let dl = slab(&self.nodes[left as usize], origin, inv, t_far);
                let dr = slab(&self.nodes[right as usize], origin, inv, t_far);
                match (dl, dr) {
                    (Some(a), Some(b)) => {
                        let (near, far) = if a <= b { (left, right) } else { (right, left) };
                        stack[sp] = far;
                        stack[sp + 1] = near;
                        sp += 2;
                    }
                    (Some(_), None) => {
                        stack[sp] = left;
                        sp += 1;
                    }
                    (None, Some(_)) => {
                        stack[sp] = right;
                        sp += 1;
                    }
                    (None, None) => {}
                }
            }
        }
        best
    }

    /// Whether anything is hit with `t` in `(t_min, t_max)`.
    pub fn occluded(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> bool {
        if self.tris.is_empty() {
            return false;
        }
        let inv = dir.recip();
        let mut stack = [0u32; 64];
        let mut sp = 1;
        while sp > 0 {
            sp -= 1;
            let idx = stack[sp];
            let node = &self.nodes[idx as usize];
            if slab(node, origin, inv, t_max).is_none() {
                continue;
            }
            if node.count > 0 {
                for k in node.start..node.start + node.count {
                    if let Some((t, _, _)) = intersect(&self.tris[k as usize], origin, dir) {
                        if t > t_min && t < t_max {
                            return true;
                        }
                    }
                }
            } else {
                stack[sp] = idx + 1;
                stack[sp + 1] = node.start;
                sp += 2;
            }
        }
        false
    }
}

fn bounds(tris: &[[Vec3; 3]], ids: &[u32]) -> (Vec3, Vec3) {
    let mut min = Vec3::splat(f32::INFINITY);
    let mut max = Vec3::splat(f32::NEG_INFINITY);
    for &i in ids {
        for p in tris[i as usize] {
            min = min.min(p);
            max = max.max(p);
        }
    }
    (min, max)
}

fn area(min: Vec3, max: Vec3) -> f32 {
    let d = (max - min).max(Vec3::ZERO);
    d.x * d.y + d.y * d.z + d.z * d.x
}

/// Depth cap: keeps the fixed traversal stacks (64 entries) from overflowing
/// on pathological inputs, at worst by leaving a large leaf.
const MAX_DEPTH: u32 = 48;

fn build(
    tris: &[[Vec3; 3]],
    cent: &[Vec3],
    ids: &mut [u32],
    (start, end): (usize, usize),
    depth: u32,
    nodes: &mut Vec<Node>,
) -> u32 {
    let me = nodes.len() as u32;
    let (min, max) = bounds(tris, &ids[start..end]);
    nodes.push(Node {
        min,
        max,
        start: start as u32,
        count: (end - start) as u32,
    });
    let n = end - start;
    if n <= LEAF_MAX || depth >= MAX_DEPTH {
        return me;
    }
    // Binned surface area heuristic over the centroids' widest axis.
    let mut cmin = Vec3::splat(f32::INFINITY);
    let mut cmax = Vec3::splat(f32::NEG_INFINITY);
    for &i in &ids[start..end] {
        cmin = cmin.min(cent[i as usize]);
        cmax = cmax.max(cent[i as usize]);
    }
    let ext = cmax - cmin;
    let axis = if ext.x >= ext.y && ext.x >= ext.z {
        0
    } else if ext.y >= ext.z {
        1
    } else {
        2
    };
    if ext[axis] <= 0.0 {
        return me; // All centroids coincide: no split separates them.
    }
    let bin_of =
        |c: Vec3| (((c[axis] - cmin[axis]) / ext[axis] * BINS as f32) as usize).min(BINS - 1);
    let mut bmin = [Vec3::splat(f32::INFINITY); BINS];
    let mut bmax = [Vec3::splat(f32::NEG_INFINITY); BINS];
    let mut bcount = [0usize; BINS];
    for &i in &ids[start..end] {
        let b = bin_of(cent[i as usize]);
        bcount[b] += 1;
        for p in tris[i as usize] {
            bmin[b] = bmin[b].min(p);
            bmax[b] = bmax[b].max(p);
        }
    }
    let mut best = (f32::INFINITY, 0);
    for split in 1..BINS {
        let (mut lmin, mut lmax, mut lc) = (
            Vec3::splat(f32::INFINITY),
            Vec3::splat(f32::NEG_INFINITY),
            0,
        );
        for b in 0..split {
            lmin = lmin.min(bmin[b]);
            lmax = lmax.max(bmax[b]);
            lc += bcount[b];
        }
        let (mut rmin, mut rmax, mut rc) = (
            Vec3::splat(f32::INFINITY),
            Vec3::splat(f32::NEG_INFINITY),
            0,
        );
        for b in split..BINS {
            rmin = rmin.min(bmin[b]);
            rmax = rmax.max(bmax[b]);
            rc += bcount[b];
        }
        if lc == 0 || rc == 0 {
            continue;
        }
        let cost = area(lmin, lmax) * lc as f32 + area(rmin, rmax) * rc as f32;
        if cost < best.0 {
            best = (cost, split);
        }
    }
    if best.1 == 0 {
        return me;
    }
    // Partition in place; ties resolved by bin, which is deterministic.
    let slice = &mut ids[start..end];
    let mut l = 0;
    for k in 0..slice.len() {
        if bin_of(cent[slice[k] as usize]) < best.1 {
            slice.swap(l, k);
            l += 1;
        }
    }
    let mid = start + l;
    build(tris, cent, ids, (start, mid), depth + 1, nodes);
    let right = build(tris, cent, ids, (mid, end), depth + 1, nodes);
    nodes[me as usize].start = right;
    nodes[me as usize].count = 0;
    me
}

/// Entry distance of a ray into a node's box, if it enters before `t_max`.
#[inline]
fn slab(node: &Node, o: Vec3, inv: Vec3, t_max: f32) -> Option<f32> {
    let t0 = (node.min - o) * inv;
    let t1 = (node.max - o) * inv;
    let tn = t0.min(t1).max_element().max(0.0);
    let tf = t0.max(t1).min_element().min(t_max);
    // NaN (a zero direction component exactly on a slab) compares false: treated as a hit, conservatively.
    if tn > tf { None } else { Some(tn) }
}

/// Möller–Trumbore; returns (t, u, v), both faces. The encoder's depth
/// rasteriser (`encode::visibility`) repeats these operations with the
/// per-triangle terms hoisted: keep the two in step (a test compares them).
#[inline]
fn intersect(tri: &[Vec3; 3], o: Vec3, d: Vec3) -> Option<(f32, f32, f32)> {
    let e1 = tri[1] - tri[0];
    let e2 = tri[2] - tri[0];
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-12 {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - tri[0];
    let u = s.dot(p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    Some((e2.dot(q) * inv, u, v))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over all triangles, for reference.
    fn brute(tris: &[[Vec3; 3]], o: Vec3, d: Vec3) -> Option<(f32, u32)> {
        let mut best: Option<(f32, u32)> = None;
        for (i, t) in tris.iter().enumerate() {
            if let Some((t, _, _)) = intersect(t, o, d) {
                if t > 0.0 && best.is_none_or(|b| t < b.0) {
                    best = Some((t, i as u32));
                }
            }
        }
        best
    }

    #[test]
    fn an_empty_mesh_is_never_hit() {
        // The root of an empty hierarchy has no primitives and no children.
        let bvh = Bvh::new(&[], &[]);
        assert_eq!(bvh.closest(Vec3::ZERO, Vec3::Z, 0.0, f32::INFINITY), None);
        assert!(!bvh.occluded(Vec3::ZERO, Vec3::Z, 0.0, f32::INFINITY));
    }

    #[test]
    fn closest_hit_matches_brute_force() {
        let (pos, tris) = crate::simulate::shapes::blob(1.0, 6, 0.35);
        let bvh = Bvh::new(&pos, &tris);
        let corners: Vec<[Vec3; 3]> = tris.iter().map(|t| t.map(|v| pos[v as usize])).collect();
        let dirs = crate::simulate::fibonacci_sphere(400);
        let mut hits = 0;
        for (i, d) in dirs.iter().enumerate() {
            let o = d.as_vec3() * 3.0;
            // Aim near the centre, off by a varying amount, so some rays miss.
            let aim = Vec3::new((i % 7) as f32 * 0.5 - 1.5, (i % 5) as f32 * 0.6 - 1.2, 0.1);
            let dir = (aim - o).normalize();
            let got = bvh
                .closest(o, dir, 0.0, f32::INFINITY)
                .map(|h| (h.t, h.triangle));
            let want = brute(&corners, o, dir);
            assert_eq!(got, want, "ray {i}");
            assert_eq!(bvh.occluded(o, dir, 0.0, f32::INFINITY), want.is_some());
            hits += want.is_some() as usize;
        }
        assert!(
            hits > 100 && hits < 400,
            "{hits} hits: the test should see both hits and misses"
        );
    }
}
