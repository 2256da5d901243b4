//! Partition of the surface light field into elements (paper §2).
//!
//! Edge-based: in a triangle with barycentrics (b0, b1, b2), side (i, j) gets
//! w_ij = b_i·b_j normalised by w01 + w12 + w20; the three add to one, each is
//! one along its side and zero on the other two, so every edge light field
//! vanishes on its bi-triangle's boundary. Vertex-based (Chen et al.): corner v
//! gets its hat function b_v. Weights are tabulated per size class.

use crate::capture::{EdgeTable, NO_EDGE};
use crate::model::{Element, Partition, texel_barycentrics, texel_count};
use glam::Vec3;

/// Below this the edge weights' denominator is treated as zero: only a point
/// at a vertex gets there (texel centres never do), and it splits its weight
/// between the two sides that meet there.
const DENOM_EPS: f64 = 1e-12;

/// The three slot weights at barycentrics `b`.
pub fn weights(partition: Partition, b: [f64; 3]) -> [f64; 3] {
    match partition {
        Partition::Vertex => b,
        Partition::Edge => {
            let w = [b[0] * b[1], b[1] * b[2], b[2] * b[0]];
            let d = w[0] + w[1] + w[2];
            if d > DENOM_EPS {
                [w[0] / d, w[1] / d, w[2] / d]
            } else {
                // At (or numerically at) vertex v: sides v-1 and v share it.
                let v = (0..3).max_by(|&a, &c| b[a].total_cmp(&b[c])).unwrap_or(0);
                let mut out = [0.0; 3];
                out[v] = 0.5;
                out[(v + 2) % 3] = 0.5;
                out
            }
        }
    }
}

/// Slot weights of every texel of a size class, in texel order.
pub fn weight_table(partition: Partition, s: u32) -> Vec<[f32; 3]> {
    texel_barycentrics(s)
        .into_iter()
        .map(|b| {
            let w = weights(partition, b.map(f64::from));
            w.map(|v| v as f32)
        })
        .collect()
}

/// Builds the elements and the triangle → element map for a partition.
/// `classes[t]` is each triangle's texels per side.
pub fn build_elements(
    partition: Partition,
    positions: &[Vec3],
    normals: &[Vec3],
    triangles: &[[u32; 3]],
    edges: &EdgeTable,
    texels_per_side: &[u32],
) -> (Vec<Element>, Vec<[u32; 3]>, Vec<[u32; 3]>) {
    let face_normal = |t: usize| {
        let [a, b, c] = triangles[t].map(|v| positions[v as usize]);
        (b - a).cross(c - a)
    };
    // Which element each triangle slot belongs to.
    let (n_elements, slot_element): (usize, Vec<[u32; 3]>) = match partition {
        Partition::Edge => (edges.len(), edges.triangle_edges.clone()),
        Partition::Vertex => (positions.len(), triangles.to_vec()),
    };
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); n_elements];
    for (t, slots) in slot_element.iter().enumerate() {
        for &e in slots {
            if e != NO_EDGE && members[e as usize].last() != Some(&(t as u32)) {
                members[e as usize].push(t as u32);
            }
        }
    }
    let mut elements = Vec::with_capacity(n_elements);
    for (e, tris) in members.into_iter().enumerate() {
        let (z_hint, x_hint, centre) = match partition {
            Partition::Edge => {
                let [a, b] = edges.vertices[e];
                let (pa, pb) = (positions[a as usize], positions[b as usize]);
                (
                    normals[a as usize] + normals[b as usize],
                    pb - pa,
                    0.5 * (pa + pb),
                )
            }
            Partition::Vertex => (normals[e], Vec3::ZERO, positions[e]),
        };
        let fallback_z: Vec3 = tris.iter().map(|&t| face_normal(t as usize)).sum();
        let frame = local_frame(z_hint, fallback_z, x_hint);
        let mut offsets = Vec::with_capacity(tris.len());
        let mut rows = 0u32;
        for &t in &tris {
            offsets.push(rows);
            rows += texel_count(texels_per_side[t as usize]);
        }
        elements.push(Element {
            triangles: tris,
            texel_offsets: offsets,
            rows,
            frame,
            centre,
        });
    }
    // Slot positions: where each triangle sits in its elements' lists.
    let slot_index = slot_element
        .iter()
        .enumerate()
        .map(|(t, slots)| {
            slots.map(|e| {
                if e == NO_EDGE {
                    return u32::MAX;
                }
                elements[e as usize]
                    .triangles
                    .binary_search(&(t as u32))
                    .map(|i| i as u32)
                    .unwrap_or(u32::MAX)
            })
        })
        .collect();
    (elements, slot_element, slot_index)
}

/// An orthonormal frame: z along `z_hint` (or `fallback_z` when that is
/// zero, e.g. opposite vertex normals), x along `x_hint` made orthogonal to z
/// (or any stable perpendicular).
pub fn local_frame(z_hint: Vec3, fallback_z: Vec3, x_hint: Vec3) -> [Vec3; 3] {
    let z = z_hint
        .try_normalize()
        .or_else(|| fallback_z.try_normalize())
        .unwrap_or(Vec3::Z);
    let x = (x_hint - z * x_hint.dot(z))
        .try_normalize()
        .unwrap_or_else(|| z.any_orthonormal_vector());
    [x, z.cross(x), z]
}
