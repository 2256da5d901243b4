//! Triangle meshes: the shared type, validation and derived quantities.

use super::{CaptureError, EdgeTable, Result};
use glam::{DVec3, Vec3};
use std::path::Path;

/// An indexed triangle mesh with one normal per vertex.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertex positions.
    pub positions: Vec<Vec3>,
    /// Unit vertex normals (from the file, or area-weighted from the faces).
    pub normals: Vec<Vec3>,
    /// Triangles as vertex indices, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// An axis-aligned bounding box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Aabb {
    /// The box's centre.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
}

impl Mesh {
    /// Builds a mesh from positions and triangles, checking it and computing
    /// area-weighted normals where `normals` is `None`.
    pub fn new(
        path: &Path,
        positions: Vec<Vec3>,
        normals: Option<Vec<Vec3>>,
        triangles: Vec<[u32; 3]>,
    ) -> Result<Mesh> {
        let bad = |msg: String| CaptureError::InvalidMesh {
            path: path.to_path_buf(),
            msg,
        };
        if let Some(i) = positions.iter().position(|p| !p.is_finite()) {
            return Err(bad(format!(
                "vertex {i} has a non-finite coordinate {:?}",
                positions[i].to_array()
            )));
        }
        if triangles.is_empty() {
            return Err(bad("the mesh has no triangles".into()));
        }
        let n = positions.len() as u64;
        for (t, tri) in triangles.iter().enumerate() {
            if let Some(&v) = tri.iter().find(|&&v| v as u64 >= n) {
                return Err(bad(format!(
                    "triangle {t} refers to vertex {v}, but there are only {n} vertices"
                )));
            }
        }
        let normals = match normals {
            Some(ns) if ns.len() == positions.len() && ns.iter().all(|v| v.is_finite()) => ns
                .into_iter()
                .map(|v| v.try_normalize().unwrap_or(Vec3::Z))
                .collect(),
            _ => area_weighted_normals(&positions, &triangles),
        };
        Ok(Mesh {
            positions,
            normals,
            triangles,
        })
    }

    /// The bounding box of the vertices.
    pub fn bounds(&self) -> Aabb {
        let mut min = Vec3::splat(f32::INFINITY);
        let mut max = Vec3::splat(f32::NEG_INFINITY);
        for &p in &self.positions {
            min = min.min(p);
            max = max.max(p);
        }
        Aabb { min, max }
    }

    /// The largest distance of a vertex from the bounding box's centre.
    pub fn radius(&self) -> f32 {
        let c = self.bounds().center();
        self.positions
            .iter()
            .map(|p| (*p - c).length())
            .fold(0.0, f32::max)
    }

    /// Area of triangle `t`, computed in double precision.
    pub fn triangle_area(&self, t: usize) -> f64 {
        let [a, b, c] = self.corners(t);
        0.5 * (b - a).cross(c - a).length()
    }

    /// A triangle's corners in double precision.
    pub fn corners(&self, t: usize) -> [DVec3; 3] {
        self.triangles[t].map(|v| self.positions[v as usize].as_dvec3())
    }

    /// Whether triangle `t` is degenerate: a repeated vertex index, or corners
    /// so nearly collinear that its area is below 1e-10 of its longest edge
    /// squared (far below any real sliver: a 0.1° angle gives about 1e-3).
    pub fn is_degenerate(&self, t: usize) -> bool {
        let [i, j, k] = self.triangles[t];
        if i == j || j == k || k == i {
            return true;
        }
        let [a, b, c] = self.corners(t);
        let longest = (b - a)
            .length_squared()
            .max((c - b).length_squared())
            .max((a - c).length_squared());
        self.triangle_area(t) <= 1e-10 * longest
    }

    /// Number of degenerate triangles (see [`Mesh::is_degenerate`]).
    pub fn degenerate_count(&self) -> usize {
        (0..self.triangles.len())
            .filter(|&t| self.is_degenerate(t))
            .count()
    }

    /// The edge table: each undirected edge with the triangles that use it.
    pub fn edge_table(&self) -> EdgeTable {
        EdgeTable::new(&self.triangles)
    }
}

/// Vertex normals as the area-weighted mean of the incident face normals (the
/// unnormalised cross product already carries twice the area).
pub fn area_weighted_normals(positions: &[Vec3], triangles: &[[u32; 3]]) -> Vec<Vec3> {
    let mut acc = vec![DVec3::ZERO; positions.len()];
    for tri in triangles {
        let [a, b, c] = tri.map(|v| positions[v as usize].as_dvec3());
        let n = (b - a).cross(c - a);
        for &v in tri {
            acc[v as usize] += n;
        }
    }
    acc.into_iter()
        .map(|n| n.try_normalize().unwrap_or(DVec3::Z).as_vec3())
        .collect()
}
