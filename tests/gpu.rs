//! The GPU renderer (wgpu; lavapipe where there is no GPU) against the CPU
//! reference renderer, and its shaders through naga.

use crate::util;
use lfm::capture::Capture;
use lfm::encode::{Options, TermOptions, encode};
use lfm::render::gpu::Headless;
use std::path::{Path, PathBuf};

/// PSNR (dB) between two renders, on 8-bit sRGB as the PNGs hold them;
/// an empty pixel is black, as in `lfm eval`.
pub fn render_psnr(a: &[Option<[f32; 3]>], b: &[Option<[f32; 3]>]) -> f64 {
    let mut acc = lfm::eval::Sse::default();
    for (x, y) in a.iter().zip(b) {
        let x = x.unwrap_or([0.0; 3]);
        let y = y.unwrap_or([0.0; 3]);
        for c in 0..3 {
            let q = |v: f32| (lfm::model::linear_to_srgb(v) * 255.0).round() / 255.0;
            let d = (q(x[c]) - q(y[c])) as f64;
            acc.sum += d * d;
        }
        acc.count += 3;
    }
    acc.psnr()
}

#[test]
fn shaders_validate_with_naga() {
    let mut failures = Vec::new();
    for (name, src) in lfm::render::gpu::shaders::ALL {
        let module = match naga::front::wgsl::parse_str(src) {
            Ok(m) => m,
            Err(e) => {
                failures.push(format!("{name}: {}", e.emit_to_string(src)));
                continue;
            }
        };
        // The capabilities the renderer asks for: none beyond WebGPU's.
        let mut v = naga::valid::Validator::new(
            naga::valid::ValidationFlags::all(),
            naga::valid::Capabilities::empty(),
        );
        if let Err(e) = v.validate(&module) {
            failures.push(format!("{name}: {}", e.emit_to_string(src)));
        }
    }
    assert_eq!(lfm::render::gpu::shaders::ALL.len(), 2);
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn gpu_matches_cpu_on_a_small_capture() {
    let dir = util::tmp();
    let cap = Capture::open(&util::simulate_into(
        dir.path(),
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 96, 80, 24, 2),
    ))
    .unwrap();
    let enc = encode(
        &cap,
        &Options {
            terms: TermOptions::with_k(3),
            ..Default::default()
        },
    )
    .unwrap();
    let model = &through_archive(&enc.model, dir.path());
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let mut gpu = Headless::new().unwrap();
    gpu.load(model).unwrap();
    // Both ways of drawing: every term of a group in one draw (the
    // default), and the paper's one additive pass per term; and the
    // fallback of a device that cannot blend float32 (RGBA16F sums).
    let ctx = lfm::render::gpu::Context::headless_with(lfm::render::gpu::wgpu::Features::empty())
        .unwrap();
    let mut f16 = Headless::with_context(ctx).unwrap();
    f16.load(model).unwrap();
    for (mode, batch) in [("f32", u32::MAX), ("f32", 1), ("f16", u32::MAX), ("f16", 1)] {
        let gpu = if mode == "f16" { &mut f16 } else { &mut gpu };
        gpu.set_terms_per_draw(batch);
        for cam in &cap.test {
            // K = 0: the coarse level, interpolated vertex colours.
            assert!(!model.coarse.is_empty());
            let gb = lfm::render::GBuffer::new(g, &bvh, cam);
            let p = render_psnr(
                &gpu.render(cam, 0).unwrap(),
                &gb.shade_coarse(g, &model.coarse),
            );
            eprintln!("{} K=0 (coarse), {mode}: {p:.2} dB", cam.name);
            assert!(p >= 45.0, "{} coarse, {mode}: {p:.2} dB", cam.name);
            for k in 1..=3 {
                let terms = vec![[k; 3]; g.elements.len()];
                let field = lfm::model::Truncated {
                    model,
                    terms: &terms,
                };
                let cpu = lfm::render::render(g, &bvh, &field, cam);
                let p = render_psnr(&gpu.render(cam, k).unwrap(), &cpu);
                eprintln!(
                    "{} K={k}, {mode}, {batch} terms per draw: {p:.2} dB",
                    cam.name
                );
                assert!(
                    p >= 45.0,
                    "{} K={k}, {mode}, {batch} per draw: {p:.2} dB",
                    cam.name
                );
            }
        }
    }
    // The maps stay at 8 bits, chroma only for the terms that have it (K = 3:
    // two), grown as they arrive: a byte a texel per term for luma, two more
    // for each chroma term.
    let m = gpu.model().unwrap();
    assert_eq!(m.chroma_terms(), 2);
    // Chroma view maps are kept once per distinct map (the encoder's
    // codebook shares them): the chroma view texture has the rows of cells
    // the most distinct maps of a term need.
    let l = m.layout();
    let distinct = (0..2)
        .map(|k| {
            let mut seen = std::collections::HashSet::new();
            for e in &model.maps {
                let bits = |c: usize| -> Option<Vec<u32>> {
                    let t = e.channels[c].get(k)?;
                    Some(t.view.iter().map(|v| v.to_bits()).collect())
                };
                if e.channels[1].len() > k || e.channels[2].len() > k {
                    seen.insert((bits(1), bits(2)));
                }
            }
            seen.len() as u32
        })
        .max()
        .unwrap();
    assert!(
        distinct * 4 < g.elements.len() as u32,
        "{distinct} distinct chroma view maps of {} elements",
        g.elements.len()
    );
    let chroma_view =
        l.view_size().0 as u64 * l.chroma_view_height(distinct) as u64 * l.view_pages as u64;
    let luma = l.slot_texels() + g.elements.len() as u64 * 16;
    let chroma = luma + 2 * (l.surface_texels() + chroma_view) + g.elements.len() as u64 * 48;
    assert_eq!(m.term_bytes(), vec![chroma, chroma, luma]);
    // NMF: R, G and B in every term, so the chroma textures hold them all.
    let nmf = encode(
        &cap,
        &Options {
            terms: TermOptions::with_k(2),
            factor: lfm::encode::FactorOptions {
                method: lfm::encode::Factoring::Nmf,
                ..Default::default()
            },
            ..Default::default()
        },
    )
    .unwrap();
    let nmf = through_archive(&nmf.model, dir.path());
    let worst = parity(&nmf, &cap.test, 2);
    assert!(worst >= 45.0, "NMF: worst {worst:.2} dB");
}

/// `model` as a viewer gets it: written to an archive in `dir` (its maps at
/// 8 bits) and read back. The GPU keeps those 8 bits, so it is compared
/// with the CPU on the same maps.
fn through_archive(model: &lfm::model::Model, dir: &Path) -> lfm::model::Model {
    let p = dir.join("parity.lfm");
    lfm::archive::write(&p, model, &Default::default()).unwrap();
    let (asm, status) = lfm::archive::read_file(&p, None).unwrap();
    assert!(status.stopped.is_none(), "{status:?}");
    asm.into_model().unwrap()
}

/// A small simulated capture in `dir/out` and its 3-term archive `dir/torus.lfm`.
fn torus_archive(dir: &Path) -> (PathBuf, PathBuf) {
    let cap = util::simulate_into(
        dir,
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 64, 56, 24, 3),
    );
    let archive = dir.join("torus.lfm");
    let out = util::lfm(&[
        "encode",
        cap.to_str().unwrap(),
        "-o",
        archive.to_str().unwrap(),
        "--terms",
        "3",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (cap, archive)
}

/// The demo archive the README's first command writes (`demo/demo.lfm`),
/// when it has been run; CI runs it first and sets LFM_REQUIRE_DEMO.
fn demo_archive() -> Option<(PathBuf, PathBuf)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("demo");
    let archive = dir.join("demo.lfm");
    if archive.is_file() {
        Some((dir, archive))
    } else if std::env::var_os("LFM_REQUIRE_DEMO").is_some() {
        panic!(
            "{} is missing and LFM_REQUIRE_DEMO is set",
            archive.display()
        );
    } else {
        eprintln!(
            "note: {} not found (run `cargo run --release -- demo`); skipping",
            archive.display()
        );
        None
    }
}

/// GPU against CPU for every K on the first `views` test views; the worst PSNR.
fn parity(model: &lfm::model::Model, cams: &[lfm::model::Camera], views: usize) -> f64 {
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let mut gpu = Headless::new().unwrap();
    gpu.load(model).unwrap();
    let kmax = model.term_counts().iter().map(|t| t[0]).max().unwrap_or(0);
    assert!(kmax >= 1);
    let mut worst = f64::INFINITY;
    for cam in cams.iter().take(views) {
        let gb = lfm::render::GBuffer::new(g, &bvh, cam);
        for k in 1..=kmax {
            let terms = vec![[k; 3]; g.elements.len()];
            let cpu = gb.shade(
                g,
                &lfm::model::Truncated {
                    model,
                    terms: &terms,
                },
            );
            let p = render_psnr(&gpu.render(cam, k).unwrap(), &cpu);
            eprintln!("{} K={k}: {p:.2} dB", cam.name);
            worst = worst.min(p);
        }
    }
    worst
}

#[test]
fn gpu_matches_cpu_on_the_teapot_at_every_term_count() {
    let Some(dir) = util::shared_capture("teapot") else {
        return;
    };
    let cap = Capture::open(&dir).unwrap();
    let enc = encode(&cap, &Options::default()).unwrap();
    let tmp = util::tmp();
    let worst = parity(&through_archive(&enc.model, tmp.path()), &cap.test, 4);
    eprintln!("teapot: worst {worst:.2} dB");
    assert!(worst >= 45.0, "worst {worst:.2} dB");
}

#[test]
fn gpu_matches_cpu_on_the_demo_at_every_term_count() {
    let Some((dir, archive)) = demo_archive() else {
        return;
    };
    let cap = Capture::open(&dir).unwrap();
    let (asm, status) = lfm::archive::read_file(&archive, None).unwrap();
    assert!(status.stopped.is_none(), "{status:?}");
    let model = asm.into_model().unwrap();
    let worst = parity(&model, &cap.test, 3);
    eprintln!("demo: worst {worst:.2} dB");
    assert!(worst >= 45.0, "worst {worst:.2} dB");
    // GPU memory within 3× the archive: the maps at 8 bits, each texel once.
    let mut gpu = Headless::new().unwrap();
    gpu.load(&model).unwrap();
    let held = gpu.model().unwrap().gpu_bytes();
    let bytes = std::fs::metadata(&archive).unwrap().len();
    eprintln!("demo: GPU memory {held} B for a {bytes} B archive");
    assert!(held <= 3 * bytes, "GPU memory {held} B > 3 × {bytes} B");
}

fn psnr_csv(path: &Path) -> Vec<(usize, f64)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            (f[0].parse().unwrap(), f[1].parse().unwrap())
        })
        .collect()
}

fn eval_rows(archive: &Path, capture: &Path) -> Vec<(usize, f64)> {
    let out = util::lfm(&[
        "eval",
        archive.to_str().unwrap(),
        capture.to_str().unwrap(),
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    v["terms"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            (
                r["k"].as_u64().unwrap() as usize,
                r["image_psnr_db"].as_f64().unwrap(),
            )
        })
        .collect()
}

#[test]
fn lfm_render_psnr_csv_agrees_with_lfm_eval() {
    let dir = util::tmp();
    let (cap, archive) = torus_archive(dir.path());
    let out_dir = dir.path().join("render");
    let out = util::lfm(&[
        "render",
        archive.to_str().unwrap(),
        "--cameras",
        cap.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--every-term",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = psnr_csv(&out_dir.join("psnr.csv"));
    let want = eval_rows(&archive, &cap);
    // K = 0 (the coarse level), then every term.
    assert_eq!(got.len(), 4);
    assert_eq!(
        got.iter().map(|r| r.0).collect::<Vec<_>>(),
        want.iter().map(|r| r.0).collect::<Vec<_>>()
    );
    for (g, w) in got.iter().zip(&want) {
        assert!(
            (g.1 - w.1).abs() <= 0.05,
            "K={}: render {:.4} dB, eval {:.4} dB",
            g.0,
            g.1,
            w.1
        );
    }
    // One PNG per camera and term, of the camera's size, not empty.
    for k in 1..=3 {
        let img = image::open(out_dir.join(format!("r_000-k{k}.png")))
            .unwrap()
            .to_rgba8();
        assert_eq!(img.dimensions(), (64, 56));
        assert!(img.pixels().filter(|p| p[3] == 255).count() > 200);
    }
    // --terms K writes NAME.png; --size rescales (and drops psnr.csv).
    let out2 = dir.path().join("render2");
    let out = util::lfm(&[
        "render",
        archive.to_str().unwrap(),
        "--cameras",
        cap.join("transforms_test.json").to_str().unwrap(),
        "-o",
        out2.to_str().unwrap(),
        "--terms",
        "2",
        "--size",
        "128x112",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let img = image::open(out2.join("r_000.png")).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (128, 112));
    assert!(!out2.join("psnr.csv").exists());
}

#[test]
fn lfm_render_psnr_csv_agrees_with_lfm_eval_on_the_demo() {
    let Some((dir, archive)) = demo_archive() else {
        return;
    };
    let tmp = util::tmp();
    let out = util::lfm(&[
        "render",
        archive.to_str().unwrap(),
        "--cameras",
        dir.to_str().unwrap(),
        "-o",
        tmp.path().to_str().unwrap(),
        "--every-term",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let got = psnr_csv(&tmp.path().join("psnr.csv"));
    let want = eval_rows(&archive, &dir);
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert!(
            (g.1 - w.1).abs() <= 0.05,
            "K={}: render {:.4} dB, eval {:.4} dB",
            g.0,
            g.1,
            w.1
        );
    }
}

/// PSNR between two 8-bit PNGs' colour (alpha 0 counting as black).
fn png_psnr(a: &Path, b: &Path) -> f64 {
    let (a, b) = (
        image::open(a).unwrap().to_rgba8(),
        image::open(b).unwrap().to_rgba8(),
    );
    assert_eq!(a.dimensions(), b.dimensions());
    let (mut sse, mut n) = (0f64, 0u64);
    for (x, y) in a.pixels().zip(b.pixels()) {
        for c in 0..3 {
            let v = |p: &image::Rgba<u8>| if p[3] == 0 { 0.0 } else { p[c] as f64 / 255.0 };
            sse += (v(x) - v(y)).powi(2);
            n += 1;
        }
    }
    lfm::eval::psnr(sse, n)
}

#[test]
fn a_throttled_stream_refines_term_by_term_like_prefix_files() {
    let dir = util::tmp();
    let (cap, archive) = torus_archive(dir.path());
    let bytes = std::fs::read(&archive).unwrap();
    let serve_dir = dir.path().join("served");
    std::fs::create_dir_all(&serve_dir).unwrap();
    std::fs::write(serve_dir.join("torus.lfm"), &bytes).unwrap();
    let (base, stop) = crate::serve::spawn_server(&serve_dir);
    let url = format!("{base}/archives/torus.lfm");
    let out_dir = dir.path().join("stream");
    // About two seconds for the whole archive, on a real socket.
    let rate = (bytes.len() / 2).max(1000).to_string();
    let out = util::lfm(&[
        "render",
        &url,
        "--stream",
        "--rate",
        &rate,
        "--cameras",
        cap.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--every-term",
    ]);
    let _ = stop.send(());
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let log = String::from_utf8_lossy(&out.stdout);
    // "term k/3: B of N bytes at T s; ..."
    let lines: Vec<(usize, u64, u64, f64)> = log
        .lines()
        .filter_map(|l| {
            let (k, rest) = l.strip_prefix("term ")?.split_once('/')?;
            let w: Vec<&str> = rest.split_whitespace().collect();
            Some((
                k.parse().ok()?,
                w[1].parse().ok()?,
                w[3].parse().ok()?,
                w[6].parse().ok()?,
            ))
        })
        .collect();
    assert_eq!(
        lines.iter().map(|l| l.0).collect::<Vec<_>>(),
        vec![0, 1, 2, 3],
        "{log}"
    );
    // The coarse level, then term 1, were rendered before the stream ended:
    // fewer bytes, earlier.
    assert!(lines[0].1 < lines[1].1 && lines[1].1 < lines[1].2, "{log}");
    assert!(lines[1].3 + 0.3 < lines[3].3, "{log}");
    let (h, toc) = {
        let (a, _) = lfm::archive::read_bytes(&bytes, None);
        (*a.header().unwrap(), a.toc().to_vec())
    };
    for k in 0..=3usize {
        let end = lfm::archive::format::prefix_end(&h, &toc, Some(k)) as usize;
        let prefix = dir.path().join(format!("prefix-{k}.lfm"));
        std::fs::write(&prefix, &bytes[..end]).unwrap();
        let pdir = dir.path().join(format!("prefix-{k}"));
        let out = util::lfm(&[
            "render",
            prefix.to_str().unwrap(),
            "--cameras",
            cap.to_str().unwrap(),
            "-o",
            pdir.to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        for cam in ["r_000", "r_001", "r_002"] {
            let p = png_psnr(
                &out_dir.join(format!("{cam}-k{k}.png")),
                &pdir.join(format!("{cam}.png")),
            );
            assert!(
                p >= 45.0,
                "{cam} K={k}: {p:.2} dB against the {k}-term prefix"
            );
        }
    }
}

/// Terms rendered, the failure if any, and the renders (K = 0 first).
type Fed = (Vec<usize>, Option<String>, Vec<Vec<Option<[f32; 3]>>>);

/// Feeds a source through the GPU client's path and renders the overview
/// after each term; the terms rendered and the failure, if any.
fn feed_and_render(src: impl lfm::client::loader::Source + 'static) -> Fed {
    feed_and_render_from(src, None)
}

/// [`feed_and_render`] from `view` (the overview from +z without one).
fn feed_and_render_from(
    src: impl lfm::client::loader::Source + 'static,
    view: Option<lfm::model::Camera>,
) -> Fed {
    use lfm::render::gpu::feed::{self, Update};
    let mut gpu = Headless::new().unwrap();
    let limits = gpu.ctx.device.limits();
    let rx = feed::spawn(src, None, gpu.ctx.device.clone(), limits, || {});
    let (mut terms, mut failed, mut images) = (Vec::new(), None, Vec::new());
    let mut cam = None;
    for u in rx {
        match u {
            Update::Geometry { data, bounds, .. } => {
                if let Err(e) = gpu.set_geometry(&data, bounds) {
                    failed = Some(e.to_string());
                    break;
                }
                // A view from +z at 2.5 radii, as overview_camera frames it.
                let (c, r) = bounds;
                cam = view.clone().or(Some(lfm::model::Camera::look_at(
                    "t".into(),
                    Default::default(),
                    c + glam::DVec3::Z * 2.5 * r,
                    c,
                    glam::DVec3::Y,
                    1.0,
                    40,
                    30,
                )));
                images.push(gpu.render(cam.as_ref().unwrap(), 0).unwrap());
            }
            Update::Term { k, uploads, .. } => {
                for up in &uploads {
                    gpu.upload(up).unwrap();
                }
                terms.push(k);
                images.push(gpu.render(cam.as_ref().unwrap(), k).unwrap());
            }
            Update::Status(lfm::client::LoadStatus::Failed(e)) => failed = Some(e),
            _ => {}
        }
    }
    (terms, failed, images)
}

#[test]
fn faults_keep_the_good_terms_and_say_what_broke() {
    let dir = util::tmp();
    let (cap, archive) = torus_archive(dir.path());
    let bytes = std::fs::read(&archive).unwrap();
    let (a, _) = lfm::archive::read_bytes(&bytes, None);
    let (h, toc) = (*a.header().unwrap(), a.toc().to_vec());
    let term1_end = lfm::archive::format::prefix_end(&h, &toc, Some(1)) as usize;
    let (full_terms, full_err, full) =
        feed_and_render(lfm::client::loader::FileSource::open(&archive).unwrap());
    assert_eq!((full_terms.clone(), full_err), (vec![1, 2, 3], None));

    // A stream cut inside term 2, resumed by ranges: the same renders.
    let serve_dir = dir.path().join("served");
    std::fs::create_dir_all(&serve_dir).unwrap();
    std::fs::write(serve_dir.join("torus.lfm"), &bytes).unwrap();
    let (base, stop) = crate::serve::spawn_server(&serve_dir);
    let src = lfm::client::loader::StreamSource::new(
        &crate::loader::dropping_stream(bytes.clone(), term1_end + 700),
        &format!("{base}/archives/torus.lfm"),
    )
    .unwrap();
    let (terms, err, imgs) = feed_and_render(src);
    let _ = stop.send(());
    assert_eq!((terms, err), (vec![1, 2, 3], None));
    for (a, b) in imgs.iter().zip(&full) {
        assert!(render_psnr(a, b) >= 60.0);
    }

    // A bit flipped in term 2: term 1 rendered, the error names the chunk.
    let chunk = toc
        .iter()
        .find(|e| e.kind == lfm::archive::format::KIND_TERM && e.offset as usize >= term1_end)
        .unwrap();
    let mut bad = bytes.clone();
    bad[chunk.offset as usize + chunk.stored_len as usize / 2] ^= 0x10;
    let bad_path = dir.path().join("flipped.lfm");
    std::fs::write(&bad_path, &bad).unwrap();
    let (terms, err, imgs) =
        feed_and_render(lfm::client::loader::FileSource::open(&bad_path).unwrap());
    assert_eq!(terms, vec![1]);
    let err = err.expect("the flip is reported");
    assert!(err.contains("term 2"), "{err}");
    assert!(render_psnr(&imgs[1], &full[1]) >= 60.0);
    // And the CLI: term 1's renders written, exit non-zero, the chunk named.
    let out_dir = dir.path().join("flipped");
    let out = util::lfm(&[
        "render",
        bad_path.to_str().unwrap(),
        "--cameras",
        cap.to_str().unwrap(),
        "-o",
        out_dir.to_str().unwrap(),
        "--every-term",
    ]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("term 2"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out_dir.join("r_000-k1.png").is_file() && !out_dir.join("r_000-k2.png").exists());
}

#[test]
fn every_fixture_and_crafted_archive_renders_or_is_refused_without_a_panic() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures");
    let mut n = 0;
    for e in std::fs::read_dir(&fixtures).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "lfm") {
            let bytes = std::fs::read(&p).unwrap();
            let (a, _) = lfm::archive::read_bytes(&bytes, None);
            let declared = a.header().unwrap().terms as usize;
            let (terms, err, imgs) =
                feed_and_render(lfm::client::loader::FileSource::open(&p).unwrap());
            assert_eq!((terms.len(), err), (declared, None), "{}", p.display());
            assert_eq!(imgs.len(), declared + 1);
            n += 1;
        }
    }
    assert!(n >= 5);
    // The archives crafted from a fixture (tests/crafted.rs): the valid ones
    // render every term, the others are refused without a panic.
    let dir = util::tmp();
    for (name, bytes, expect, _) in crate::crafted::variants() {
        let p = dir.path().join(format!("{name}.lfm"));
        std::fs::write(&p, &bytes).unwrap();
        let (terms, err, _) = feed_and_render(lfm::client::loader::FileSource::open(&p).unwrap());
        if expect == crate::crafted::Expect::SameModel {
            assert_eq!((terms, err), (vec![1, 2, 3], None), "{name}");
        } else {
            assert!(err.is_some(), "{name}");
        }
    }
    // The crafted inputs the fuzzers once crashed on, and an archive with
    // no triangles and no terms: each renders or is refused, no panic.
    let crashes = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-crashes");
    for e in std::fs::read_dir(&crashes).unwrap() {
        let p = e.unwrap().path();
        let _ = feed_and_render(lfm::client::loader::FileSource::open(&p).unwrap());
    }
    let empty = lfm::model::Model {
        geometry: lfm::model::Geometry {
            positions: vec![],
            normals: vec![],
            triangles: vec![],
            partition: lfm::model::Partition::Edge,
            elements: vec![],
            triangle_elements: vec![],
            triangle_slots: vec![],
            size_classes: vec![4],
            triangle_class: vec![],
            view_res: 8,
            colour: Default::default(),
        },
        maps: vec![],
        coarse: Vec::new(),
    };
    let path = dir.path().join("empty.lfm");
    lfm::archive::write(&path, &empty, &Default::default()).unwrap();
    let (terms, err, imgs) = feed_and_render(lfm::client::loader::FileSource::open(&path).unwrap());
    assert_eq!((terms.len(), err), (0, None));
    assert!(imgs[0].iter().all(Option::is_none));
}

fn tool(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    })
}

/// An Xvfb server on a free display, killed (SIGTERM, so that it removes
/// its lock file) when dropped.
struct Xvfb {
    display: String,
    server: std::process::Child,
}

impl Xvfb {
    /// `None` (or a panic under `LFM_REQUIRE_XVFB`) when Xvfb is missing.
    fn start() -> Option<Xvfb> {
        let Some(xvfb) = tool("Xvfb") else {
            if std::env::var_os("LFM_REQUIRE_XVFB").is_some() {
                panic!("Xvfb is missing and LFM_REQUIRE_XVFB is set");
            }
            eprintln!("note: Xvfb not found; skipping the window test");
            return None;
        };
        // A display no server holds: a killed Xvfb leaves its lock file behind,
        // and a second server on that display would refuse to start. Tests
        // in this process start servers at once, before either lock file
        // exists: each takes its own offset.
        static NEXT: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let offset = NEXT.fetch_add(7, std::sync::atomic::Ordering::Relaxed);
        let display = (0..200)
            .map(|i| 70 + (std::process::id() + offset + i) % 200)
            .find(|n| !Path::new(&format!("/tmp/.X{n}-lock")).exists())
            .map(|n| format!(":{n}"))
            .expect("a free X display");
        let server = std::process::Command::new(xvfb)
            .args([&display, "-screen", "0", "800x600x24", "-nolisten", "tcp"])
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let socket = PathBuf::from(format!("/tmp/.X11-unix/X{}", &display[1..]));
        for _ in 0..100 {
            if socket.exists() {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        Some(Xvfb { display, server })
    }

    /// `lfm view ARGS…` on this display: its stdout lines arrive on the
    /// receiver.
    fn view(
        &self,
        dir: &Path,
        args: &[&str],
    ) -> (std::process::Child, std::sync::mpsc::Receiver<String>) {
        let runtime = dir.join("xdg");
        std::fs::create_dir_all(&runtime).unwrap();
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            std::fs::set_permissions(&runtime, std::fs::Permissions::from_mode(0o700)).unwrap();
        }
        let mut view = std::process::Command::new(env!("CARGO_BIN_EXE_lfm"))
            .arg("view")
            .args(args)
            .env("DISPLAY", &self.display)
            .env("XDG_RUNTIME_DIR", &runtime)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let stdout = view.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in std::io::BufRead::lines(std::io::BufReader::new(stdout)) {
                let Ok(line) = line else { break };
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        (view, rx)
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = std::process::Command::new("kill")
            .arg(self.server.id().to_string())
            .status();
        let _ = self.server.wait();
    }
}

/// The lines of `rx` until one starts with `until` (or two minutes pass).
fn lines_until(rx: &std::sync::mpsc::Receiver<String>, until: &str) -> String {
    let mut log = String::new();
    while let Ok(line) = rx.recv_timeout(std::time::Duration::from_secs(120)) {
        log.push_str(&line);
        log.push('\n');
        if line.starts_with(until) {
            break;
        }
    }
    log
}

/// The background is linear (0.02, 0.025, 0.03): about (39, 44, 48) in sRGB.
fn is_background(p: &image::Rgb<u8>) -> bool {
    p[0].abs_diff(39) <= 3 && p[1].abs_diff(44) <= 3 && p[2].abs_diff(48) <= 3
}

/// The window for real: Xvfb, `lfm view` on the demo archive (a small
/// torus when the demo has not been run), a screenshot of the screen after
/// the last term, with the object lit and the display drawn.
#[test]
fn the_window_shows_the_object_and_the_display_under_xvfb() {
    let Some(import) = tool("import") else {
        if std::env::var_os("LFM_REQUIRE_XVFB").is_some() {
            panic!("ImageMagick's import is missing and LFM_REQUIRE_XVFB is set");
        }
        eprintln!("note: import not found; skipping the window test");
        return;
    };
    let Some(x) = Xvfb::start() else {
        return;
    };
    let dir = util::tmp();
    let archive = match demo_archive() {
        Some((_, a)) => a,
        None => torus_archive(dir.path()).1,
    };
    let (mut view, rx) = x.view(
        dir.path(),
        &[
            archive.to_str().unwrap(),
            "--size",
            "640x480",
            "--quit-after",
            "4",
        ],
    );
    let log = lines_until(&rx, "loaded:");
    // A few frames after the last term.
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let shot = dir.path().join("shot.png");
    let took = std::process::Command::new(import)
        .args([
            "-display",
            &x.display,
            "-window",
            "root",
            shot.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    let status = view.wait().unwrap();
    drop(x);
    assert!(took.success(), "the screenshot failed; {log}");
    assert!(status.success(), "lfm view exited with {status}; {log}");
    assert!(log.contains("loaded:") && log.contains("term 1/"), "{log}");
    let img = image::open(&shot).unwrap().to_rgb8();
    let (mut lit, mut n) = (0, 0);
    for y in 200..280 {
        for x in 280..360 {
            n += 1;
            if !is_background(img.get_pixel(x, y)) {
                lit += 1;
            }
        }
    }
    assert!(
        lit * 10 >= n * 8,
        "only {lit} of {n} pixels at the centre are not background"
    );
    // The display: light text in the top-left panel.
    let text = (10..120)
        .flat_map(|y| (10..250).map(move |x| (x, y)))
        .filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c > 150))
        .count();
    assert!(
        text > 100,
        "no display text in the top-left corner ({text} light pixels)"
    );
}

/// `lfm view` opens the teapot (a Z-up capture) upright at the default
/// view its manifest names: the window's first full picture (its S-key
/// screenshot, taken by `--screenshot` when the last term is in) has the
/// silhouette the CPU renderer gives from that capture camera.
#[test]
fn the_window_opens_the_teapot_upright_at_its_default_view() {
    let Some(cap_dir) = util::shared_capture("teapot") else {
        return;
    };
    let Some(x) = Xvfb::start() else {
        return;
    };
    let dir = util::tmp();
    let archive = dir.path().join("teapot.lfm");
    util::lfm_ok(&[
        "encode",
        cap_dir.to_str().unwrap(),
        "-o",
        archive.to_str().unwrap(),
        "--terms",
        "1",
    ]);
    let (a, _) = lfm::archive::read_file(&archive, None).unwrap();
    let m = a.manifest().unwrap().clone();
    let up = m.up.expect("the manifest's up");
    assert!(up[2] > 0.99, "the teapot is Z-up: {up:?}");
    let view = m.default_view.expect("the manifest's default view");
    let cap = Capture::open(&cap_dir).unwrap();
    let cam = cap
        .train
        .iter()
        .find(|c| c.name == view.camera)
        .unwrap_or_else(|| panic!("no training camera {}", view.camera))
        .clone();
    let size = format!("{}x{}", cam.width, cam.height);
    let (mut child, rx) = x.view(
        dir.path(),
        &[
            archive.to_str().unwrap(),
            "--size",
            &size,
            "--screenshot",
            "--quit-after",
            "1",
            "--capture",
            cap_dir.to_str().unwrap(),
            "--compare",
        ],
    );
    let log = lines_until(&rx, "screenshot:");
    // --compare follows once every term is in; by then the title is set.
    let log = log + &lines_until(&rx, "compare:");
    // The window's title shows the load (where xwininfo can read it).
    let title = tool("xwininfo").map(|xwininfo| {
        let o = std::process::Command::new(xwininfo)
            .args(["-display", &x.display, "-root", "-tree"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout).into_owned()
    });
    let status = child.wait().unwrap();
    drop(x);
    if let Some(tree) = title {
        assert!(
            tree.contains("lfm view teapot.lfm — term 1/1, "),
            "no progress in the window's title: {tree}"
        );
    }
    assert!(status.success(), "lfm view exited with {status}; {log}");
    let shot = dir.path().join(format!("teapot-{}-k1.png", view.camera));
    let img = image::open(&shot)
        .unwrap_or_else(|e| panic!("{}: {e}; {log}", shot.display()))
        .to_rgb8();
    assert_eq!((img.width(), img.height()), (cam.width, cam.height));
    // The silhouette the capture camera sees, by the CPU renderer.
    let model = a.into_model().unwrap();
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let terms = vec![[1; 3]; g.elements.len()];
    let cpu = lfm::render::GBuffer::new(g, &bvh, &cam).shade(
        g,
        &lfm::model::Truncated {
            model: &model,
            terms: &terms,
        },
    );
    let (mut both, mut either) = (0usize, 0usize);
    for (i, p) in cpu.iter().enumerate() {
        let (x, y) = (i as u32 % cam.width, i as u32 / cam.width);
        let win = !is_background(img.get_pixel(x, y));
        both += usize::from(win && p.is_some());
        either += usize::from(win || p.is_some());
    }
    let iou = both as f64 / either.max(1) as f64;
    eprintln!("default view {}: silhouette IoU {iou:.4}", view.camera);
    assert!(
        iou >= 0.95,
        "silhouette IoU {iou:.4} against {}",
        view.camera
    );
    // --compare (P): the photo nearest the opening view is the default
    // view's own, and its PSNR is the CPU renderer's against that photo on
    // `lfm eval`'s rule.
    let line = log
        .lines()
        .find(|l| l.starts_with("compare: "))
        .unwrap_or_else(|| panic!("no compare line: {log}"));
    assert!(
        line.starts_with(&format!("compare: {} (train), K = 1: ", view.camera)),
        "{line}"
    );
    let shown: f64 = line
        .rsplit(": ")
        .next()
        .unwrap()
        .trim_end_matches(" dB")
        .parse()
        .unwrap();
    let photo = lfm::capture::Photo::load_image(&cam).unwrap();
    let mut sse = lfm::eval::Sse::default();
    lfm::eval::image_sse(&cpu, &photo, &mut sse);
    eprintln!(
        "lfm view --compare {}: {shown:.3} dB, CPU renderer {:.3} dB",
        view.camera,
        sse.psnr()
    );
    assert!(
        (shown - sse.psnr()).abs() < 0.1,
        "{line} vs {:.3} dB",
        sse.psnr()
    );
}

/// The gap fixture (element 2 has luma terms 1 and 3, Cr term 2) through
/// the GPU client's feed, term by term, against the CPU renderer of the
/// decoded model at the same K: the same pictures, and K = 2 differs from
/// the same fixture without the gap.
#[test]
fn a_channel_that_skips_a_term_renders_on_the_gpu_as_on_the_cpu() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures");
    // The spec's worked example looks at triangle 1, whose slot 2 is element 2.
    let cam = lfm::model::Camera::look_at(
        "t".into(),
        Default::default(),
        glam::DVec3::new(0.5, -2.0, 0.0),
        glam::DVec3::new(0.33, 0.0, 0.33),
        glam::DVec3::Z,
        0.6,
        40,
        30,
    );
    let render_all = |name: &str| {
        let p = fixtures.join(name);
        let (terms, err, imgs) = feed_and_render_from(
            lfm::client::loader::FileSource::open(&p).unwrap(),
            Some(cam.clone()),
        );
        assert_eq!((terms, err), (vec![1, 2, 3], None), "{name}");
        let (a, _) = lfm::archive::read_bytes(&std::fs::read(&p).unwrap(), None);
        (a.into_model().unwrap(), imgs)
    };
    let (model, imgs) = render_all("tetra-gap-v2.0.lfm");
    let (_, plain) = render_all("tetra-edge-v2.0.lfm");
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let gb = lfm::render::GBuffer::new(g, &bvh, &cam);
    // Pixels both renderers cover: at 40 × 30 the silhouette's few
    // rasterised-against-ray-cast pixels would dominate the figure.
    let both = |a: &[Option<[f32; 3]>], b: &[Option<[f32; 3]>]| -> f64 {
        let (x, y): (Vec<_>, Vec<_>) = a
            .iter()
            .zip(b)
            .filter(|(p, q)| p.is_some() && q.is_some())
            .map(|(p, q)| (*p, *q))
            .unzip();
        assert!(x.len() > 100, "{} pixels in common", x.len());
        render_psnr(&x, &y)
    };
    for k in 1..=3 {
        let terms = vec![[k; 3]; g.elements.len()];
        let cpu = gb.shade(
            g,
            &lfm::model::Truncated {
                model: &model,
                terms: &terms,
            },
        );
        let p = both(&imgs[k], &cpu);
        assert!(p >= 45.0, "K={k}: GPU against CPU {p:.2} dB");
    }
    let d = both(&imgs[2], &plain[2]);
    assert!(d < 40.0, "the gap changes nothing at K = 2 ({d:.2} dB)");
}

/// `lfm render --orbit N`: N frames of a turn about the capture's up, the
/// first from the training camera the manifest names (the same picture as
/// rendering that camera), each turned from the last.
#[test]
fn render_orbit_turns_from_the_default_view() {
    let dir = util::tmp();
    let (cap, archive) = torus_archive(dir.path());
    let (a, _) = lfm::archive::read_file(&archive, None).unwrap();
    let view = a.manifest().unwrap().default_view.clone().unwrap();
    let capture = Capture::open(&cap).unwrap();
    let cam = capture
        .train
        .iter()
        .find(|c| c.name == view.camera)
        .unwrap()
        .clone();
    let size = format!("{}x{}", cam.width, cam.height);
    let out = dir.path().join("orbit");
    util::lfm_ok(&[
        "render",
        archive.to_str().unwrap(),
        "--orbit",
        "4",
        "--size",
        &size,
        "-o",
        out.to_str().unwrap(),
    ]);
    let frames: Vec<_> = (0..4)
        .map(|i| {
            image::open(out.join(format!("orbit-{i:03}.png")))
                .unwrap()
                .to_rgba8()
        })
        .collect();
    // The first frame is the named camera's picture, by the CPU renderer.
    let model = a.into_model().unwrap();
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let terms = model.term_counts();
    let cpu = lfm::render::GBuffer::new(g, &bvh, &cam).shade(
        g,
        &lfm::model::Truncated {
            model: &model,
            terms: &terms,
        },
    );
    let gpu0: Vec<Option<[f32; 3]>> = frames[0]
        .pixels()
        .map(|p| {
            (p[3] > 127)
                .then(|| [0, 1, 2].map(|c| lfm::capture::srgb_to_linear(p[c] as f32 / 255.0)))
        })
        .collect();
    let p = render_psnr(&gpu0, &cpu);
    assert!(p >= 35.0, "orbit-000 against {}: {p:.2} dB", view.camera);
    // Each frame turned: a different picture of the object.
    for w in frames.windows(2) {
        assert!(w[0] != w[1]);
        assert!(w[1].pixels().filter(|p| p[3] > 127).count() > 100);
    }
}
