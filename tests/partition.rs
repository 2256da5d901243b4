//! Partition weights: for every texel of every size class they sum to one
//! and vanish on the far edges; slivers and texels next to a vertex stay
//! finite; local frames are orthonormal whatever the normals.

use glam::Vec3;
use lfm::encode::partition::{local_frame, weight_table, weights};
use lfm::model::{Partition, texel_barycentrics};
use proptest::prelude::*;

const CLASSES: [u32; 6] = [1, 2, 4, 8, 16, 32];

#[test]
fn tables_sum_to_one_and_vanish_on_far_edges() {
    for p in [Partition::Edge, Partition::Vertex] {
        for s in CLASSES {
            let bary = texel_barycentrics(s);
            let table = weight_table(p, s);
            assert_eq!(table.len(), bary.len());
            for w in &table {
                let sum: f64 = w.iter().map(|&x| x as f64).sum();
                assert!((sum - 1.0).abs() < 1e-6, "{p:?} s={s}: {w:?}");
                assert!(w.iter().all(|x| x.is_finite() && *x >= 0.0));
            }
            // The diagonal texels (i + j = s − 1) sit on side (1, 2), found by
            // index rather than by an exact b0 == 0 test that rounding can
            // dodge: there the other two sides' edge weights vanish.
            if p == Partition::Edge {
                let mut on_side = 0;
                for j in 0..s {
                    let i = s - 1 - j;
                    let w = table[lfm::model::texel_index(s, i, j) as usize];
                    assert!(
                        w[0].abs() < 1e-6 && w[2].abs() < 1e-6,
                        "s={s} ({i}, {j}): {w:?}"
                    );
                    assert!((w[1] - 1.0).abs() < 1e-6, "s={s} ({i}, {j}): {w:?}");
                    on_side += 1;
                }
                assert_eq!(on_side, s);
            }
        }
    }
}

#[test]
fn texel_centres_never_sit_on_a_vertex() {
    for s in CLASSES {
        for b in texel_barycentrics(s) {
            assert!(b.iter().all(|&x| x < 1.0), "s={s}: {b:?}");
        }
    }
}

#[test]
fn near_vertex_and_at_vertex_weights_stay_finite() {
    for eps in [1e-3, 1e-8, 1e-13, 1e-300, 0.0] {
        let b = [1.0 - 2.0 * eps, eps, eps];
        let w = weights(Partition::Edge, b);
        assert!(w.iter().all(|x| x.is_finite()), "{eps}: {w:?}");
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{eps}: {w:?}");
        // Vertex 0 lies on sides (0,1) and (2,0), not on (1,2).
        assert!(w[1] <= eps, "{eps}: {w:?}");
    }
}

proptest! {
    #[test]
    fn weights_partition_unity_everywhere(a in 0.0f64..1.0, b in 0.0f64..1.0) {
        let (b1, b2) = if a + b > 1.0 { (1.0 - a, 1.0 - b) } else { (a, b) };
        let bary = [1.0 - b1 - b2, b1, b2];
        for p in [Partition::Edge, Partition::Vertex] {
            let w = weights(p, bary);
            prop_assert!(w.iter().all(|x| x.is_finite() && *x >= -1e-12));
            prop_assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn edge_weights_vanish_off_their_side(t in 0.001f64..0.999, side in 0usize..3) {
        // A point on side (side, side+1): the third corner's weight is zero.
        let mut b = [0.0; 3];
        b[side] = t;
        b[(side + 1) % 3] = 1.0 - t;
        let w = weights(Partition::Edge, b);
        prop_assert!((w[side] - 1.0).abs() < 1e-12);
        prop_assert!(w[(side + 1) % 3].abs() < 1e-12 && w[(side + 2) % 3].abs() < 1e-12);
    }
}

#[test]
fn frames_are_orthonormal_for_slivers_and_opposite_normals() {
    let sliver_edge = Vec3::new(1.0, (0.05f32).to_radians().tan(), 0.0);
    for (z, fallback, x) in [
        (Vec3::Z, Vec3::Z, sliver_edge),
        (Vec3::new(0.0, 0.0, 1e-30), Vec3::Y, Vec3::X), // normals cancel: fall back
        (Vec3::ZERO, Vec3::ZERO, Vec3::ZERO),           // nothing known
        (Vec3::X, Vec3::Z, Vec3::X),                    // edge along the normal
    ] {
        let f = local_frame(z, fallback, x);
        for a in 0..3 {
            assert!((f[a].length() - 1.0).abs() < 1e-5, "{f:?}");
            for b in a + 1..3 {
                assert!(f[a].dot(f[b]).abs() < 1e-5, "{f:?}");
            }
        }
        assert!(
            (f[0].cross(f[1]) - f[2]).length() < 1e-5,
            "right-handed: {f:?}"
        );
    }
}
