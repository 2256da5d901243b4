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

/// `v` with each component rounded to 8 significant bits (bfloat16's
/// precision, the top half of an f32). Frames and centres are a sixth of
/// the geometry chunk, and at full precision their mantissas are noise that
/// zstd cannot shrink; the encoder rounds them before anything uses them
/// ([`round_frames`]), so it and every renderer see the same frame, and a
/// frame axis off by at most 0.2 % moves a view lookup by under a
/// twentieth of a 20×20 cell.
pub fn stored_precision(v: Vec3) -> Vec3 {
    let round = |x: f32| {
        let b = x.to_bits();
        // Round to nearest, ties to even, on the upper 16 bits; finite
        // values near f32::MAX could round to infinity, which a unit frame
        // or a mesh centre never reaches.
        let r = b.wrapping_add(0x7FFF + ((b >> 16) & 1)) & 0xFFFF_0000;
        let y = f32::from_bits(r);
        if y.is_finite() { y } else { x }
    };
    Vec3::new(round(v.x), round(v.y), round(v.z))
}

/// Every element's frame and centre at [`stored_precision`].
pub fn round_frames(elements: &mut [Element]) {
    for el in elements {
        el.frame = el.frame.map(stored_precision);
        el.centre = stored_precision(el.centre);
    }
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_precision_rounds_to_eight_significant_bits() {
        // Exact in bfloat16: unchanged.
        let v = Vec3::new(1.0, -0.5, 0.0);
        assert_eq!(stored_precision(v), v);
        // 0.1 = 0x3DCCCCCD rounds up to 0x3DCD0000; within half an ulp (2^-9
        // relative) for any value.
        let r = stored_precision(Vec3::splat(0.1)).x;
        assert_eq!(r.to_bits(), 0x3DCD_0000);
        for x in [0.123_456_7f32, -0.987_654_3, 3.0e-5, 1.234_5e4] {
            let y = stored_precision(Vec3::splat(x)).x;
            assert_eq!(y.to_bits() & 0xFFFF, 0);
            assert!(((y - x) / x).abs() <= 1.0 / 512.0, "{x} -> {y}");
        }
        // Ties go to the even upper half: 0x3F808000 -> 0x3F800000,
        // 0x3F818000 -> 0x3F820000.
        let tie = |b: u32| stored_precision(Vec3::splat(f32::from_bits(b))).x.to_bits();
        assert_eq!(tie(0x3F80_8000), 0x3F80_0000);
        assert_eq!(tie(0x3F81_8000), 0x3F82_0000);
    }
}
