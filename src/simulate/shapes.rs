//! Built-in shapes. Geodesic spheres (a subdivided icosahedron) keep triangles
//! close to equal in size, so texel density is even over the surface.

use crate::capture::Mesh;
use glam::Vec3;
use std::collections::HashMap;

/// A geodesic unit sphere: each icosahedron face split into `n²` triangles.
pub fn geodesic_sphere(n: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let ico: [Vec3; 12] = [
        Vec3::new(-1.0, t, 0.0),
        Vec3::new(1.0, t, 0.0),
        Vec3::new(-1.0, -t, 0.0),
        Vec3::new(1.0, -t, 0.0),
        Vec3::new(0.0, -1.0, t),
        Vec3::new(0.0, 1.0, t),
        Vec3::new(0.0, -1.0, -t),
        Vec3::new(0.0, 1.0, -t),
        Vec3::new(t, 0.0, -1.0),
        Vec3::new(t, 0.0, 1.0),
        Vec3::new(-t, 0.0, -1.0),
        Vec3::new(-t, 0.0, 1.0),
    ];
    let faces: [[usize; 3]; 20] = [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let n = n.max(1);
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    // Shared points are keyed by their exact lattice position on the
    // icosahedron, as integer barycentrics over the sorted corner ids.
    let mut index: HashMap<[(usize, u32); 3], u32> = HashMap::new();
    for f in faces {
        let [a, b, c] = f.map(|i| ico[i]);
        let mut vid = |i: u32, j: u32| -> u32 {
            let k = n - i - j;
            let mut key = [(f[0], k), (f[1], i), (f[2], j)];
            key.sort_unstable();
            // Zero weights do not identify a point: drop their corner ids.
            for e in key.iter_mut() {
                if e.1 == 0 {
                    *e = (usize::MAX, 0);
                }
            }
            key.sort_unstable();
            *index.entry(key).or_insert_with(|| {
                let p = (a * k as f32 + b * i as f32 + c * j as f32) / n as f32;
                positions.push(p.normalize());
                (positions.len() - 1) as u32
            })
        };
        for i in 0..n {
            for j in 0..n - i {
                let v0 = vid(i, j);
                let v1 = vid(i + 1, j);
                let v2 = vid(i, j + 1);
                triangles.push([v0, v1, v2]);
                if i + j + 1 < n {
                    let v3 = vid(i + 1, j + 1);
                    triangles.push([v1, v3, v2]);
                }
            }
        }
    }
    (positions, triangles)
}

/// Directions of the blob's dimples: the 6 axis directions and 4 more, so
/// that cups face every camera and the key light.
const DIMPLES: [[f32; 3]; 8] = [
    [1.0, 0.0, 0.0],
    [-1.0, 0.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, -1.0, 0.0],
    [0.0, 0.0, 1.0],
    [0.0, 0.0, -1.0],
    [0.577, 0.577, 0.577],
    [-0.577, -0.577, 0.577],
];

/// A sphere with smooth dimples of the given depth (a share of the radius).
pub fn blob(radius: f32, detail: u32, depth: f32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let (mut pos, tris) = geodesic_sphere(detail);
    // A cup of angular radius about 25°: deep enough that its far wall hides
    // its floor at grazing views and its rim shadows the floor.
    let width = 0.42f32;
    for p in pos.iter_mut() {
        let mut r = 1.0;
        for d in DIMPLES {
            let d = Vec3::from(d).normalize();
            let ang = p.dot(d).clamp(-1.0, 1.0).acos();
            r -= depth * (-(ang / width).powi(2)).exp();
        }
        *p *= radius * r.max(0.05);
    }
    (pos, tris)
}

/// A torus around +Z.
pub fn torus(major: f32, minor: f32, segments: u32, rings: u32) -> (Vec<Vec3>, Vec<[u32; 3]>) {
    let mut pos = Vec::with_capacity((segments * rings) as usize);
    for i in 0..segments {
        let u = i as f32 / segments as f32 * std::f32::consts::TAU;
        for j in 0..rings {
            let v = j as f32 / rings as f32 * std::f32::consts::TAU;
            let r = major + minor * v.cos();
            pos.push(Vec3::new(r * u.cos(), r * u.sin(), minor * v.sin()));
        }
    }
    let id = |i: u32, j: u32| (i % segments) * rings + (j % rings);
    let mut tris = Vec::with_capacity((2 * segments * rings) as usize);
    for i in 0..segments {
        for j in 0..rings {
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            tris.push([a, b, c]);
            tris.push([a, c, d]);
        }
    }
    (pos, tris)
}

/// Builds a mesh with area-weighted normals.
pub fn to_mesh(pos: Vec<Vec3>, tris: Vec<[u32; 3]>) -> Mesh {
    let normals = crate::capture::area_weighted_normals(&pos, &tris);
    Mesh {
        positions: pos,
        normals,
        triangles: tris,
    }
}
