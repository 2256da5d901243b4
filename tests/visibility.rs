//! Visibility (the paper's Eq. 3, K = visible / projected area) against an
//! analytic occluder: a camera straight above a grid of triangles and a plate
//! between them whose edge runs through the middle of one cell column. Every
//! triangle's visible share is known exactly from the geometry alone.

use glam::{DVec3, Vec3};
use lfm::capture::LinearImage;
use lfm::encode::visibility::{DepthBuffer, SampleRule, sample_triangle};
use lfm::model::Camera;
use lfm::model::texel_barycentrics;
use lfm::raycast::Bvh;

/// The grid: `n × n` cells of side `a` over [−1, 1]², each split along its
/// rising diagonal into a lower-right triangle (below it) and an upper-left one.
const N: usize = 8;
const A: f32 = 2.0 / N as f32;
/// The plate: z = 0.5, everything with x < EDGE, so that cell column 4
/// (x ∈ [0, 0.25]) is cut through its middle.
const EDGE: f32 = 0.125;

/// The share of a triangle's area with x > EDGE, for a lower-right
/// (`lower`) or upper-left triangle of the cell whose left side is at `x0`.
fn visible_share(x0: f32, lower: bool) -> f32 {
    let t = ((EDGE - x0) / A).clamp(0.0, 1.0); // the edge's place across the cell
    // Lower-right {0 ≤ y ≤ x ≤ a}: area right of x = t·a is (1 − t²)/2 of a².
    // Upper-left {0 ≤ x ≤ y ≤ a}: it is (1 − t)²/2.
    if lower {
        1.0 - t * t
    } else {
        (1.0 - t) * (1.0 - t)
    }
}

#[test]
fn visible_shares_match_an_analytic_occluder() {
    let mut positions = Vec::new();
    let mut triangles = Vec::new();
    let mut cells = Vec::new();
    for j in 0..N {
        for i in 0..N {
            let (x0, y0) = (-1.0 + i as f32 * A, -1.0 + j as f32 * A);
            let base = positions.len() as u32;
            positions.extend([
                Vec3::new(x0, y0, 0.0),
                Vec3::new(x0 + A, y0, 0.0),
                Vec3::new(x0 + A, y0 + A, 0.0),
                Vec3::new(x0, y0 + A, 0.0),
            ]);
            // Counter-clockwise seen from +z, where the camera is.
            triangles.push([base, base + 1, base + 2]);
            cells.push((x0, true));
            triangles.push([base, base + 2, base + 3]);
            cells.push((x0, false));
        }
    }
    let grid = triangles.len();
    // The plate, facing the camera too (it only has to occlude).
    let p = positions.len() as u32;
    positions.extend([
        Vec3::new(-3.0, -3.0, 0.5),
        Vec3::new(EDGE, -3.0, 0.5),
        Vec3::new(EDGE, 3.0, 0.5),
        Vec3::new(-3.0, 3.0, 0.5),
    ]);
    triangles.push([p, p + 1, p + 2]);
    triangles.push([p, p + 2, p + 3]);

    // Straight above the plate's edge, so the edge's shadow on the grid (as
    // the camera sees it) falls exactly at x = EDGE.
    let cam = Camera::look_at(
        "top".into(),
        Default::default(),
        DVec3::new(EDGE as f64, 0.0, 10.0),
        DVec3::new(EDGE as f64, 0.0, 0.0),
        DVec3::Y,
        2.0 * (1.3f64 / 10.0).atan(),
        640,
        640,
    );
    let bvh = Bvh::new(&positions, &triangles);
    let buf = DepthBuffer::render(&cam, &bvh);
    let img = LinearImage {
        width: 640,
        height: 640,
        pixels: vec![[0.5, 0.5, 0.5, 1.0]; 640 * 640],
        has_alpha: false,
    };
    // 32 texels a side: 528 area-uniform points, so K is the visible share
    // to within about one texel row (1/32 of the side).
    let bary = texel_barycentrics(32);
    for rule in [SampleRule::Strict, SampleRule::Coverage] {
        let mut checked = [0usize; 3];
        for t in 0..grid {
            let [a, b, c] = triangles[t].map(|v| positions[v as usize]);
            let points: Vec<Vec3> = bary
                .iter()
                .map(|w| a * w[0] + b * w[1] + c * w[2])
                .collect();
            let normal = (b - a).cross(c - a).normalize();
            let want = visible_share(cells[t].0, cells[t].1);
            let got =
                sample_triangle(&cam, 0, &img, &buf, normal, &points, rule).map_or(0.0, |s| s.k);
            assert!(
                (got - want).abs() < 0.08,
                "{rule:?}: triangle {t} (cell x0 {}, lower {}): K = {got}, visible share {want}",
                cells[t].0,
                cells[t].1
            );
            checked[if want == 0.0 {
                0
            } else if want == 1.0 {
                2
            } else {
                1
            }] += 1;
        }
        // Hidden, cut and fully visible triangles were all there.
        assert_eq!(checked, [64, 16, 48], "{checked:?}");
    }
    // A triangle facing away is not sampled at all.
    let [a, b, c] = triangles[grid - 1].map(|v| positions[v as usize]);
    let points: Vec<Vec3> = bary
        .iter()
        .map(|w| a * w[0] + b * w[1] + c * w[2])
        .collect();
    for rule in [SampleRule::Strict, SampleRule::Coverage] {
        assert!(sample_triangle(&cam, 0, &img, &buf, -Vec3::Z, &points, rule).is_none());
    }
}

/// At a silhouette the coverage rule reads the object's own colour from
/// partly covered pixels (weighting taps by the photo's alpha), where the
/// strict rule drops every texel whose bilinear taps touch the background.
#[test]
fn coverage_rule_keeps_silhouette_texels_with_the_object_colour() {
    let positions = vec![
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(1.0, 1.0, 0.0),
        Vec3::new(-1.0, 1.0, 0.0),
    ];
    let triangles = vec![[0, 1, 2], [0, 2, 3]];
    let cam = Camera::look_at(
        "top".into(),
        Default::default(),
        DVec3::new(0.0, 0.0, 10.0),
        DVec3::ZERO,
        DVec3::Y,
        2.0 * (1.3f64 / 10.0).atan(),
        640,
        640,
    );
    let bvh = Bvh::new(&positions, &triangles);
    let buf = DepthBuffer::render(&cam, &bvh);
    // The object is 0.8 grey with alpha 1 where the ray-cast sees it; the
    // background is white with alpha 0 (a mask), so any background colour
    // that leaks into a sample shows.
    let pixels = (0..640 * 640)
        .map(|k| {
            if buf.id(k % 640, k / 640) == u32::MAX {
                [1.0, 1.0, 1.0, 0.0]
            } else {
                [0.8, 0.8, 0.8, 1.0]
            }
        })
        .collect();
    let img = LinearImage {
        width: 640,
        height: 640,
        pixels,
        has_alpha: true,
    };
    // Points within half a pixel (1/246 of a unit) of the plate's edge x = 1.
    let px = 2.6 / 640.0;
    let points: Vec<Vec3> = (0..4)
        .map(|k| Vec3::new(1.0 - (0.1 + 0.1 * k as f32) * px, 0.013, 0.0))
        .collect();
    let strict = sample_triangle(&cam, 0, &img, &buf, Vec3::Z, &points, SampleRule::Strict);
    assert!(
        strict.is_none(),
        "strict rule kept {:?}",
        strict.map(|s| s.valid)
    );
    let cover = sample_triangle(&cam, 0, &img, &buf, Vec3::Z, &points, SampleRule::Coverage)
        .expect("coverage rule sees the silhouette texels");
    assert!(cover.valid.iter().all(|&v| v), "{:?}", cover.valid);
    for c in &cover.colour {
        for ch in c {
            assert!((ch.to_f32() - 0.8).abs() < 2e-3, "{c:?}");
        }
    }
}

/// The encoder's depth buffer is rasterised (a ray test per pixel in each
/// triangle's box) instead of ray-cast through the BVH: the same rays and
/// the same test, so every depth must be bit-identical and every hit a hit,
/// from outside, from close up and from inside the torus's hole (where
/// triangles reach behind the camera and are tested at every pixel).
#[test]
fn rasterised_depth_buffer_equals_the_ray_cast_one() {
    use lfm::simulate::{Scene, build_mesh};
    let text = crate::util::torus_scene("\"diffuse\"", 64, 48, 1, 1);
    let scene = Scene::parse(std::path::Path::new("t.toml"), &text).unwrap();
    let mesh = build_mesh(&scene, std::path::Path::new(".")).unwrap();
    let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
    let eyes = [
        (DVec3::new(3.0, -2.0, 1.5), DVec3::ZERO),
        (DVec3::new(0.0, 0.0, 4.0), DVec3::ZERO),
        (DVec3::new(1.3, 0.1, 0.05), DVec3::new(-1.0, 0.5, 0.0)),
        (DVec3::new(0.0, 0.0, 0.0), DVec3::new(1.0, 0.2, 0.1)),
    ];
    let mut hits = 0;
    for (i, (eye, target)) in eyes.into_iter().enumerate() {
        let cam = Camera::look_at(
            format!("c{i}"),
            Default::default(),
            eye,
            target,
            DVec3::Z,
            1.2,
            160,
            120,
        );
        let a = DepthBuffer::render(&cam, &bvh);
        let b = DepthBuffer::rasterize(&cam, &mesh.positions, &mesh.triangles);
        for y in 0..cam.height {
            for x in 0..cam.width {
                assert_eq!(
                    a.depth(x, y).to_bits(),
                    b.depth(x, y).to_bits(),
                    "camera {i} pixel ({x}, {y})"
                );
                assert_eq!(a.id(x, y) == u32::MAX, b.id(x, y) == u32::MAX);
                hits += (a.id(x, y) != u32::MAX) as usize;
            }
        }
    }
    // Enough of the torus in view for the comparison to mean something.
    assert!(hits > 20_000, "{hits}");
}
