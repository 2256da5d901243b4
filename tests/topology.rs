//! Mesh topology: boundary, interior and non-manifold edge counts and
//! degenerate triangles on small hand-built meshes; built-in shapes are closed.

use glam::Vec3;
use lfm::capture::{EdgeTable, Mesh, NO_EDGE};
use lfm::simulate::shapes;
use std::path::Path;

fn mesh(pos: &[[f32; 3]], tris: &[[u32; 3]]) -> Mesh {
    Mesh::new(
        Path::new("m"),
        pos.iter().map(|p| Vec3::from(*p)).collect(),
        None,
        tris.to_vec(),
    )
    .unwrap()
}

fn counts(t: &EdgeTable) -> (usize, usize, usize) {
    (
        t.boundary_count(),
        t.interior_count(),
        t.non_manifold_count(),
    )
}

#[test]
fn single_triangle_has_three_boundary_edges() {
    let m = mesh(
        &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        &[[0, 1, 2]],
    );
    assert_eq!(counts(&m.edge_table()), (3, 0, 0));
}

#[test]
fn quad_has_four_boundary_edges_and_one_interior() {
    let m = mesh(
        &[
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [1.0, 1.0, 0.0],
            [0.0, 1.0, 0.0],
        ],
        &[[0, 1, 2], [0, 2, 3]],
    );
    let t = m.edge_table();
    assert_eq!(counts(&t), (4, 1, 0));
    // The diagonal (0, 2) is shared by both triangles, side 2 of the first and side 0 of the second.
    let e = t.vertices.iter().position(|v| *v == [0, 2]).unwrap();
    assert_eq!(t.incident(e), &[0, 1]);
    assert_eq!(t.triangle_edges[0][2], e as u32);
    assert_eq!(t.triangle_edges[1][0], e as u32);
}

#[test]
fn three_triangles_on_one_edge_are_non_manifold() {
    // A "book" of three pages on the spine (0, 1).
    let m = mesh(
        &[
            [0.0, 0.0, 0.0],
            [0.0, 0.0, 1.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [-1.0, -1.0, 0.0],
        ],
        &[[0, 1, 2], [1, 0, 3], [0, 1, 4]],
    );
    let t = m.edge_table();
    assert_eq!(counts(&t), (6, 0, 1));
    let spine = t.vertices.iter().position(|v| *v == [0, 1]).unwrap();
    assert_eq!(t.incident(spine), &[0, 1, 2]);
}

#[test]
fn tetrahedron_is_closed() {
    let m = mesh(
        &[
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
        ],
        &[[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]],
    );
    assert_eq!(counts(&m.edge_table()), (0, 6, 0));
    assert_eq!(m.degenerate_count(), 0);
}

#[test]
fn degenerate_triangles_are_counted_and_slivers_are_not() {
    let angle = 0.05f32.to_radians();
    let m = mesh(
        &[
            [0.0, 0.0, 0.0],
            [1.0, 0.0, 0.0],
            [2.0, 0.0, 0.0],         // collinear with 0 and 1
            [1.0, angle.tan(), 0.0], // a 0.05° sliver with 0 and 1
        ],
        &[[0, 1, 2], [0, 0, 1], [0, 1, 3]],
    );
    assert_eq!(m.degenerate_count(), 2);
    assert!(!m.is_degenerate(2));
    let t = m.edge_table();
    // The repeated-index triangle has no edge on its collapsed side.
    assert_eq!(
        t.triangle_edges[1]
            .iter()
            .filter(|&&e| e == NO_EDGE)
            .count(),
        1
    );
    // Its remaining sides are both (0, 1), listed once for that triangle.
    let e01 = t.vertices.iter().position(|v| *v == [0, 1]).unwrap();
    assert_eq!(t.incident(e01), &[0, 1, 2]);
}

#[test]
fn built_in_shapes_are_closed_and_outward() {
    for (name, (pos, tris)) in [
        ("sphere", shapes::geodesic_sphere(5)),
        ("blob", shapes::blob(1.0, 7, 0.35)),
        ("torus", shapes::torus(1.0, 0.4, 16, 8)),
    ] {
        let m = shapes::to_mesh(pos, tris);
        let t = m.edge_table();
        assert_eq!(counts(&t).0, 0, "{name} has boundary edges");
        assert_eq!(counts(&t).2, 0, "{name} has non-manifold edges");
        assert_eq!(m.degenerate_count(), 0, "{name}");
        // Euler characteristic: 2 for spheres, 0 for the torus.
        let chi = m.positions.len() as i64 - t.len() as i64 + m.triangles.len() as i64;
        assert_eq!(chi, if name == "torus" { 0 } else { 2 }, "{name}");
        // Signed volume is positive when faces wind counter-clockwise seen from outside.
        let vol: f64 = (0..m.triangles.len())
            .map(|i| {
                let [a, b, c] = m.corners(i);
                a.dot(b.cross(c)) / 6.0
            })
            .sum();
        assert!(vol > 0.0, "{name} volume {vol}");
    }
    assert_eq!(shapes::geodesic_sphere(13).1.len(), 20 * 169);
}
