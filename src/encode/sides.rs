//! Back sides of open surfaces, before visibility.
//!
//! A light field element describes the hemisphere in front of its surface.
//! An open mesh (a teapot body whose inside shows through the gap under its
//! lid, a spout's inner wall) is also seen from behind, and its back side
//! looks nothing like its front: rendering the front's light field there
//! paints the dark inside with the outside's highlights. Measured on the
//! teapot capture: 1.2 % of the test views' pixels see a back side and
//! carried 42 % of the unfactored field's squared error.
//!
//! So each triangle that the training photos see from behind gets a twin:
//! the same corners moved [`OFFSET`] behind the surface, wound the other way,
//! so that it faces the back. The twins share their own copies of the
//! vertices, so they form a surface of their own with its own edges and
//! elements. Rays from the front reach the original first, rays from behind
//! the twin; the sampler's facing test gives each side only the photos in
//! front of it. Nothing downstream changes: the twins are ordinary
//! triangles, so archives, renderers and viewers need no new rule.

use super::visibility::DepthBuffer;
use crate::capture::{Mesh, area_weighted_normals};
use crate::model::Camera;
use glam::Vec3;
use rayon::prelude::*;

/// How far behind the surface a twin lies, as a share of the bounding box's
/// diagonal: far below a pixel at any capture's resolution (a teapot pixel
/// at 256² is 5e-3 of its diagonal), far above the rounding of f32
/// coordinates and of a depth buffer fitted to the object (1e-7 relative).
pub const OFFSET: f64 = 2e-4;

/// Photos that must see a triangle's back (at one pixel centre or more)
/// before it gets a twin: three, the fewest whose directions span a
/// triangle of the view map, so that the back side has a light field to
/// interpolate rather than one photo's colour.
pub const MIN_BACK_PHOTOS: u32 = 3;

/// The mesh with twins for the triangles seen from behind, and how many
/// twins it got. A closed mesh is returned as it is without looking: from
/// outside, only its front can be seen.
pub fn with_back_sides(mesh: &Mesh, cams: &[Camera]) -> (Mesh, usize) {
    if mesh.edge_table().boundary_count() == 0 || mesh.triangles.is_empty() {
        return (mesh.clone(), 0);
    }
    let back = back_photos(mesh, cams);
    let twinned: Vec<usize> = (0..mesh.triangles.len())
        .filter(|&t| back[t] >= MIN_BACK_PHOTOS)
        .collect();
    if twinned.is_empty() {
        return (mesh.clone(), 0);
    }
    let bb = mesh.bounds();
    let offset = OFFSET * (bb.max.as_dvec3() - bb.min.as_dvec3()).length();
    // The side the winding calls the front decides which way is behind: a
    // file's normals may point the other way, and a twin moved in front of
    // its original would hide the outside from every view.
    let winding = area_weighted_normals(&mesh.positions, &mesh.triangles);
    let outward: Vec<Vec3> = mesh
        .normals
        .iter()
        .zip(&winding)
        .map(|(&n, &w)| if n.dot(w) < 0.0 { -n } else { n })
        .collect();
    let mut out = mesh.clone();
    // One copy of each vertex the twins use, so adjacent twins share edges.
    let mut copy = vec![u32::MAX; mesh.positions.len()];
    for &t in &twinned {
        let tri = mesh.triangles[t];
        let ids = tri.map(|v| {
            let v = v as usize;
            if copy[v] == u32::MAX {
                copy[v] = out.positions.len() as u32;
                let n = outward[v];
                out.positions
                    .push((mesh.positions[v].as_dvec3() - offset * n.as_dvec3()).as_vec3());
                out.normals.push(-n);
            }
            copy[v]
        });
        out.triangles.push([ids[0], ids[2], ids[1]]);
    }
    (out, twinned.len())
}

/// Per triangle, the photos in which at least one pixel centre's ray meets
/// it from behind (the ray and the face normal on the same side).
fn back_photos(mesh: &Mesh, cams: &[Camera]) -> Vec<u32> {
    let normals: Vec<Vec3> = mesh
        .triangles
        .iter()
        .map(|tri| {
            let [a, b, c] = tri.map(|v| mesh.positions[v as usize]);
            (b - a).cross(c - a)
        })
        .collect();
    let per_photo: Vec<Vec<u32>> = cams
        .par_iter()
        .map(|cam| {
            let buf = DepthBuffer::rasterize(cam, &mesh.positions, &mesh.triangles);
            let mut seen = vec![false; mesh.triangles.len()];
            for y in 0..cam.height {
                for x in 0..cam.width {
                    let t = buf.id(x, y);
                    if t == u32::MAX || seen[t as usize] {
                        continue;
                    }
                    let d = cam.ray_dir(x as f64 + 0.5, y as f64 + 0.5).as_vec3();
                    if normals[t as usize].dot(d) > 0.0 {
                        seen[t as usize] = true;
                    }
                }
            }
            (0..seen.len() as u32)
                .filter(|&t| seen[t as usize])
                .collect()
        })
        .collect();
    let mut count = vec![0u32; mesh.triangles.len()];
    for list in per_photo {
        for t in list {
            count[t as usize] += 1;
        }
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::raycast::Bvh;
    use glam::DVec3;

    /// The unit cube's faces, wound counter-clockwise seen from outside;
    /// `open` leaves out the top (z = 1).
    fn cube(open: bool) -> Mesh {
        let positions: Vec<Vec3> = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32))
            .collect();
        let mut triangles = vec![
            [0, 2, 1],
            [1, 2, 3], // bottom, normal −z
            [0, 1, 5],
            [0, 5, 4], // y = 0, normal −y
            [2, 6, 7],
            [2, 7, 3], // y = 1, normal +y
            [0, 4, 6],
            [0, 6, 2], // x = 0, normal −x
            [1, 3, 7],
            [1, 7, 5], // x = 1, normal +x
        ];
        if !open {
            triangles.extend([[4, 5, 7], [4, 7, 6]]); // top, normal +z
        }
        let normals = area_weighted_normals(&positions, &triangles);
        Mesh {
            positions,
            normals,
            triangles,
        }
    }

    fn face_normal(m: &Mesh, t: usize) -> Vec3 {
        let [a, b, c] = m.triangles[t].map(|v| m.positions[v as usize]);
        (b - a).cross(c - a).normalize()
    }

    /// Three cameras above the box, looking down into it.
    fn cameras() -> Vec<Camera> {
        [(0.45, 0.5), (0.55, 0.5), (0.5, 0.55)]
            .iter()
            .map(|&(x, y)| {
                Camera::look_at(
                    "above".into(),
                    Default::default(),
                    DVec3::new(x, y, 3.0),
                    DVec3::new(0.5, 0.5, 0.5),
                    DVec3::Y,
                    40f64.to_radians(),
                    64,
                    64,
                )
            })
            .collect()
    }

    #[test]
    fn a_closed_mesh_gets_no_back_sides() {
        let m = cube(false);
        let (out, n) = with_back_sides(&m, &cameras());
        assert_eq!(n, 0);
        assert_eq!(out.triangles, m.triangles);
    }

    #[test]
    fn an_open_box_seen_from_above_gets_twins_behind_its_inside() {
        let m = cube(true);
        let (out, n) = with_back_sides(&m, &cameras());
        // The floor and the four walls all show their inner (back) side.
        assert_eq!(n, 10, "{n} twins");
        assert_eq!(out.triangles.len(), 20);
        assert_eq!(out.positions.len(), 16);
        let offset = (OFFSET * 3f64.sqrt()) as f32;
        for t in 0..10 {
            let twin = 10 + t;
            // Facing the other way, one offset behind the original.
            assert!(face_normal(&out, twin).dot(face_normal(&m, t)) < -0.999);
            for k in 0..3 {
                let v = m.triangles[t][k] as usize;
                let w = out.triangles[twin][[0, 2, 1][k]] as usize;
                let moved = out.positions[w] - m.positions[v];
                assert!((moved.length() - offset).abs() < 1e-6, "{moved}");
                assert!(moved.dot(m.normals[v]) < 0.0);
                assert_eq!(out.normals[w], -m.normals[v]);
            }
        }
        check_rays(&out);
    }

    #[test]
    fn twins_go_behind_the_winding_whatever_way_file_normals_point() {
        let mut m = cube(true);
        m.normals.iter_mut().for_each(|n| *n = -*n);
        let (out, n) = with_back_sides(&m, &cameras());
        assert_eq!(n, 10);
        for t in 0..10 {
            let twin = 10 + t;
            for k in 0..3 {
                let v = m.triangles[t][k] as usize;
                let w = out.triangles[twin][[0, 2, 1][k]] as usize;
                assert!((out.positions[w] - m.positions[v]).dot(face_normal(&m, t)) < 0.0);
            }
        }
        check_rays(&out);
    }

    fn check_rays(out: &Mesh) {
        // A ray from above meets the floor's twin first; one from below the
        // original floor.
        let bvh = Bvh::new(&out.positions, &out.triangles);
        let down = bvh.closest(Vec3::new(0.3, 0.4, 3.0), -Vec3::Z, 0.0, f32::INFINITY);
        assert!(
            down.is_some_and(
                |h| h.triangle >= 10 && face_normal(out, h.triangle as usize).z > 0.99
            )
        );
        let up = bvh.closest(Vec3::new(0.3, 0.4, -3.0), Vec3::Z, 0.0, f32::INFINITY);
        assert!(up.is_some_and(|h| h.triangle < 2));
    }
}
