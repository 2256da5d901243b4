//! A golden render: a small simulated capture, encoded with two terms and
//! rendered by the CPU reference renderer, against a committed reference
//! image (`tests/golden/torus-k2.png`). A change detector by design: an
//! intended change to the simulator, the encoder or the renderer regenerates
//! it with `LFM_WRITE_GOLDEN=1 cargo test golden` (and says so in the commit).
//! The test fails when the reference is missing.

use crate::util;
use lfm::capture::Capture;
use lfm::encode::{Options, TermOptions, encode};
use std::path::Path;

#[test]
fn a_small_capture_renders_as_its_golden_image() {
    let dir = util::tmp();
    let cap = Capture::open(&util::simulate_into(
        dir.path(),
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 48, 40, 24, 1),
    ))
    .unwrap();
    let enc = encode(
        &cap,
        &Options {
            terms: TermOptions::with_k(2),
            ..Default::default()
        },
    )
    .unwrap();
    let g = &enc.model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let terms = enc.model.term_counts();
    let field = lfm::model::Truncated {
        model: &enc.model,
        terms: &terms,
    };
    let cam = &cap.test[0];
    let img = lfm::render::render(g, &bvh, &field, cam);
    let png = lfm::png::rendered_png(cam.width, cam.height, &img).unwrap();
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/golden/torus-k2.png");
    if std::env::var_os("LFM_WRITE_GOLDEN").is_some() {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &png).unwrap();
    }
    let want = image::open(&path)
        .unwrap_or_else(|e| {
            panic!(
                "{}: the golden image is missing or unreadable ({e}); LFM_WRITE_GOLDEN=1 writes it",
                path.display()
            )
        })
        .to_rgba8();
    let got = image::load_from_memory(&png).unwrap().to_rgba8();
    assert_eq!(got.dimensions(), want.dimensions());
    // Alpha (coverage) must match exactly; colour within 2 of 255 per
    // channel (float summation order is fixed, but libm's powf in the sRGB
    // encode may differ by an ulp across platforms), and 50 dB overall.
    let (mut sse, mut n, mut worst) = (0f64, 0u64, 0u8);
    for (a, b) in got.pixels().zip(want.pixels()) {
        assert_eq!(a[3], b[3], "coverage differs");
        for c in 0..3 {
            let d = a[c].abs_diff(b[c]);
            worst = worst.max(d);
            sse += (d as f64 / 255.0).powi(2);
            n += 1;
        }
    }
    let psnr = 10.0 * (n as f64 / sse.max(1e-30)).log10();
    assert!(
        worst <= 2 && psnr >= 50.0,
        "worst {worst}/255, {psnr:.1} dB against the golden image"
    );
    // And the image is not empty: the torus covers part of the view.
    assert!(got.pixels().filter(|p| p[3] == 255).count() > 100);
}
