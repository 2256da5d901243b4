//! The worked examples of `format-spec/v2/spec.md` (*Worked example*): one
//! pixel of the `tetra-edge-v1.1` and `tetra-edge-v2.0` fixtures computed from the spec's formulas
//! alone (its own texel taps, view coordinates, bilinear view lookup and
//! colour transforms, none of `lfm::model`'s), checked against the numbers
//! the spec prints and against the CPU reference renderer.

use glam::{DVec3, Vec3};
use std::path::Path;

/// The spec's inputs: the eye, and the surface point on triangle 1 at
/// barycentrics (0.1, 0.45, 0.45) that the 1 × 1 camera's pixel looks at.
const EYE: [f32; 3] = [0.5, -2.0, 0.0];
const TRIANGLE: usize = 1;
const BARY: [f32; 3] = [0.1, 0.45, 0.45];

/// The numbers the spec prints, to the digits it prints them.
const SPEC_YCRCB: [f32; 3] = [0.409_4, -0.190_3, -0.580_2];
const SPEC_RGB: [f32; 3] = [0.142_5, 0.745_0, -0.618_7];
const SPEC_SRGB8: [u8; 3] = [105, 224, 0];

fn srgb(v: f32) -> f32 {
    let v = v.clamp(0.0, 1.0);
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

struct Trace {
    taps: Vec<(u32, f32)>,
    /// Per slot, channel and term: (slot, channel, term, surface value, view value).
    products: Vec<(usize, usize, usize, f32, f32)>,
    slots: Vec<(usize, u32, (f32, f32))>,
    ycrcb: [f32; 3],
    rgb: [f32; 3],
    srgb8: [u8; 3],
}

/// Eq. 8 at one surface point, written from the spec's text.
fn by_the_spec(model: &lfm::model::Model, t: usize, b: [f32; 3], eye: Vec3) -> Trace {
    let g = &model.geometry;
    let s = g.size_classes[g.triangle_class[t] as usize];
    // Surface taps on the triangular lattice.
    let x = (b[1] * s as f32 - 0.5).clamp(0.0, (s - 1) as f32);
    let y = (b[2] * s as f32 - 0.5).clamp(0.0, (s - 1) as f32);
    let (i0, j0) = (x.floor() as u32, y.floor() as u32);
    let (fx, fy) = (x - i0 as f32, y - j0 as f32);
    let tap = |i: u32, j: u32, w: f32| {
        let (mut i, mut j) = (i.min(s - 1), j.min(s - 1));
        while i + j > s - 1 {
            if i >= j { i -= 1 } else { j -= 1 }
        }
        (j * s - j * j.saturating_sub(1) / 2 + i, w)
    };
    let taps = vec![
        tap(i0, j0, (1.0 - fx) * (1.0 - fy)),
        tap(i0 + 1, j0, fx * (1.0 - fy)),
        tap(i0, j0 + 1, (1.0 - fx) * fy),
        tap(i0 + 1, j0 + 1, fx * fy),
    ];
    let corners = g.triangles[t].map(|v| g.positions[v as usize]);
    let mut ycc = [0f32; 3];
    let mut slots = Vec::new();
    let mut products = Vec::new();
    for k in 0..3 {
        let e = g.triangle_elements[t][k];
        if e == u32::MAX || (0..k).any(|j| g.triangle_elements[t][j] == e) {
            continue;
        }
        let el = &g.elements[e as usize];
        // Eye direction per corner in the element's frame, interpolated.
        let (mut vx, mut vy) = (0f32, 0f32);
        for (c, p) in corners.iter().enumerate() {
            let d = (eye - *p).normalize_or_zero();
            vx += b[c] * (d.dot(el.frame[0]) + 1.0) * 0.5;
            vy += b[c] * (d.dot(el.frame[1]) + 1.0) * 0.5;
        }
        slots.push((k, e, (vx, vy)));
        let r = g.view_res;
        let u = (vx * r as f32 - 0.5).clamp(0.0, (r - 1) as f32);
        let v = (vy * r as f32 - 0.5).clamp(0.0, (r - 1) as f32);
        let (u0, v0) = (u.floor() as u32, v.floor() as u32);
        let (u1, v1) = ((u0 + 1).min(r - 1), (v0 + 1).min(r - 1));
        let (au, av) = (u - u0 as f32, v - v0 as f32);
        let off = el.texel_offsets[g.triangle_slots[t][k] as usize] as usize;
        for (c, terms) in model.maps[e as usize].channels.iter().enumerate() {
            for (n, term) in terms.iter().enumerate() {
                let sv: f32 = taps
                    .iter()
                    .map(|&(i, w)| w * term.surface[off + i as usize])
                    .sum();
                let at = |uu: u32, vv: u32| term.view[(vv * r + uu) as usize];
                let vv = (1.0 - au) * (1.0 - av) * at(u0, v0)
                    + au * (1.0 - av) * at(u1, v0)
                    + (1.0 - au) * av * at(u0, v1)
                    + au * av * at(u1, v1);
                products.push((k, c, n + 1, sv, vv));
                ycc[c] += sv * vv;
            }
        }
    }
    let r = ycc[0] + 1.402 * ycc[1];
    let bl = ycc[0] + 1.772 * ycc[2];
    let gr = (ycc[0] - 0.299 * r - 0.114 * bl) / 0.587;
    let rgb = [r, gr, bl];
    Trace {
        taps,
        products,
        slots,
        ycrcb: ycc,
        rgb,
        srgb8: rgb.map(|v| (srgb(v) * 255.0).round() as u8),
    }
}

/// The same pixel of the 2.0 fixture, whose view maps keep only their disc
/// cells (the spec's second worked example, for a 2.x-only reader).
const SPEC2_YCRCB: [f32; 3] = [0.397_1, -0.215_8, -0.627_6];
const SPEC2_RGB: [f32; 3] = [0.094_5, 0.767_3, -0.714_9];
const SPEC2_SRGB8: [u8; 3] = [87, 227, 0];

#[test]
fn the_worked_example_pixel_matches_the_spec_and_the_renderer() {
    check_example("tetra-edge-v1.1.lfm", SPEC_YCRCB, SPEC_RGB, SPEC_SRGB8);
}

#[test]
fn the_version_2_worked_example_pixel_matches_the_spec_and_the_renderer() {
    check_example("tetra-edge-v2.0.lfm", SPEC2_YCRCB, SPEC2_RGB, SPEC2_SRGB8);
}

fn check_example(fixture: &str, want_ycrcb: [f32; 3], want_rgb: [f32; 3], want_srgb8: [u8; 3]) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("format-spec/fixtures")
        .join(fixture);
    let (asm, status) = lfm::archive::read_bytes(&std::fs::read(path).unwrap(), None);
    assert_eq!(status.stopped, None);
    let major = asm.header().unwrap().major;
    let model = asm.into_model().unwrap();
    let g = &model.geometry;
    if major >= 2 {
        // *Disc cells*, integer rule: outside the disc a cell reads the
        // nearest disc cell of its row.
        let n = g.view_res as i64;
        let inside = |u: i64, v: i64| (2 * u + 1 - n).pow(2) + (2 * v + 1 - n).pow(2) <= n * n;
        for m in &model.maps {
            for term in m.channels.iter().flatten() {
                for v in 0..n {
                    let row: Vec<i64> = (0..n).filter(|&u| inside(u, v)).collect();
                    for u in 0..n {
                        let src = u.clamp(row[0], *row.last().unwrap());
                        assert_eq!(
                            term.view[(v * n + u) as usize],
                            term.view[(v * n + src) as usize]
                        );
                    }
                }
            }
        }
    }
    let t = TRIANGLE;
    let corners = g.triangles[t].map(|v| g.positions[v as usize]);
    let p = corners[0] * BARY[0] + corners[1] * BARY[1] + corners[2] * BARY[2];
    let eye = Vec3::from(EYE);
    let tr = by_the_spec(&model, t, BARY, eye);
    println!(
        "triangle {t}: corners {:?}, s = {}",
        g.triangles[t], g.size_classes[g.triangle_class[t] as usize]
    );
    println!("point {p:?}; taps {:?}", tr.taps);
    for (k, e, v) in &tr.slots {
        let el = &g.elements[*e as usize];
        println!(
            "slot {k}: element {e} (triangles {:?}, offset {}), frame x {:?} y {:?}, view ({:.4}, {:.4}), terms {:?}",
            el.triangles,
            el.texel_offsets[g.triangle_slots[t][*k] as usize],
            el.frame[0],
            el.frame[1],
            v.0,
            v.1,
            model.maps[*e as usize]
                .channels
                .iter()
                .map(Vec::len)
                .collect::<Vec<_>>()
        );
    }
    for p in &tr.products {
        println!(
            "slot {} channel {} term {}: surface {:.4} view {:.4} product {:.4}",
            p.0,
            p.1,
            p.2,
            p.3,
            p.4,
            p.3 * p.4
        );
    }
    println!("YCrCb {:?} RGB {:?} sRGB8 {:?}", tr.ycrcb, tr.rgb, tr.srgb8);
    for c in 0..3 {
        assert!((tr.ycrcb[c] - want_ycrcb[c]).abs() < 1e-4, "{:?}", tr.ycrcb);
        assert!((tr.rgb[c] - want_rgb[c]).abs() < 1e-4, "{:?}", tr.rgb);
    }
    assert_eq!(tr.srgb8, want_srgb8);

    // The CPU reference renderer: a 1 × 1 camera at the eye looking at p.
    let cam = lfm::model::Camera::look_at(
        "example".into(),
        Default::default(),
        eye.as_dvec3(),
        p.as_dvec3(),
        DVec3::Z,
        0.5,
        1,
        1,
    );
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let gb = lfm::render::GBuffer::new(g, &bvh, &cam);
    assert_eq!(gb.fragments.len(), 1);
    let f = &gb.fragments[0];
    assert_eq!(f.triangle as usize, t);
    assert!(
        (f.b.0 - BARY[1]).abs() < 1e-4 && (f.b.1 - BARY[2]).abs() < 1e-4,
        "{:?}",
        f.b
    );
    let terms = model.term_counts();
    let field = lfm::model::Truncated {
        model: &model,
        terms: &terms,
    };
    let rendered = lfm::render::shade_fragment(g, &field, f);
    for c in 0..3 {
        assert!(
            (rendered[c] - tr.rgb[c]).abs() < 1e-4,
            "renderer {rendered:?} vs spec {:?}",
            tr.rgb
        );
    }
}
