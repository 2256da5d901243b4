//! The simulator: deterministic for a seed, and each effect changes the
//! images only where it acts.

use crate::util;
use lfm::capture::Capture;
use lfm::simulate::{Effect, Renderer, Scene, build_mesh, rig_cameras};
use std::path::Path;

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push((
                    p.strip_prefix(dir).unwrap().display().to_string(),
                    std::fs::read(&p).unwrap(),
                ));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn same_seed_gives_the_same_bytes() {
    let text = util::torus_scene(r#""diffuse", "glossy", "shadows""#, 40, 30, 5, 2);
    let (a, b) = (util::tmp(), util::tmp());
    let fa = files(&util::simulate_into(a.path(), &text));
    let fb = files(&util::simulate_into(b.path(), &text));
    let names: Vec<&str> = fa.iter().map(|(n, _)| n.as_str()).collect();
    assert!(
        names.contains(&"train/r_004.png") && names.contains(&"test/r_001.png"),
        "{names:?}"
    );
    assert!(names.contains(&"scene.toml") && names.contains(&"mesh.obj"));
    assert_eq!(fa, fb);
    // A different seed moves the cameras.
    let other = text.replace("seed = 11", "seed = 12");
    let c = util::tmp();
    let fc = files(&util::simulate_into(c.path(), &other));
    assert_ne!(fa, fc);
    // The output reads back as a capture.
    let cap = Capture::open(&a.path().join("out")).unwrap();
    assert_eq!(
        (
            cap.train.len(),
            cap.test.len(),
            cap.train[0].width,
            cap.train[0].height
        ),
        (5, 2, 40, 30)
    );
    assert_eq!(cap.mesh.triangles.len(), 2 * 24 * 12);
}

/// Renders every train view of `effects` in memory.
fn render(effects: &str) -> (Vec<Vec<u8>>, lfm::simulate::RenderStats) {
    let text = util::torus_scene(effects, 48, 48, 6, 0);
    let scene = Scene::parse(Path::new("t.toml"), &text).unwrap();
    let mesh = build_mesh(&scene, Path::new(".")).unwrap();
    let mut r = Renderer::new(&scene, &mesh);
    r.timed = true;
    let (cams, _) = rig_cameras(&scene, Path::new("."));
    let mut stats = lfm::simulate::RenderStats::default();
    let imgs = cams
        .iter()
        .map(|c| {
            let (img, s) = r.render(c);
            stats.add(&s);
            img
        })
        .collect();
    (imgs, stats)
}

#[test]
fn shadows_off_no_pixel_gets_darker() {
    let (with, s_with) = render(r#""diffuse", "glossy", "shadows""#);
    let (without, s_without) = render(r#""diffuse", "glossy""#);
    assert!(s_with.shadow_rays > 0);
    assert_eq!(s_without.shadow_rays, 0, "no shadow ray without the effect");
    assert_eq!(s_without.effects[2], std::time::Duration::ZERO);
    let mut brighter = 0;
    for (a, b) in with.iter().zip(&without) {
        for (pa, pb) in a.chunks(4).zip(b.chunks(4)) {
            assert_eq!(pa[3], pb[3], "coverage does not depend on lighting");
            for k in 0..3 {
                assert!(
                    pb[k] >= pa[k],
                    "a pixel got darker without shadows: {pa:?} -> {pb:?}"
                );
            }
            brighter += (pb[..3] != pa[..3]) as usize;
        }
    }
    // The torus shadows itself, so the effect must act somewhere.
    assert!(brighter > 50, "shadows changed only {brighter} pixels");
}

#[test]
fn glossy_off_equals_the_diffuse_only_render() {
    let (diffuse, _) = render(r#""diffuse""#);
    // Same scene without the glossy lobe at all: must be the same bytes.
    let text = util::torus_scene(r#""diffuse""#, 48, 48, 6, 0).replace(
        r#"glossy = { model = "ggx", roughness = 0.3, specular = [0.5, 0.5, 0.5] }"#,
        "",
    );
    let scene = Scene::parse(Path::new("t.toml"), &text).unwrap();
    assert!(scene.material.glossy.is_none());
    let mesh = build_mesh(&scene, Path::new(".")).unwrap();
    let r = Renderer::new(&scene, &mesh);
    let (cams, _) = rig_cameras(&scene, Path::new("."));
    for (cam, d) in cams.iter().zip(&diffuse) {
        assert_eq!(&r.render(cam).0, d);
    }
    // With glossy on, pixels only get brighter, and some do.
    let (glossy, stats) = render(r#""diffuse", "glossy""#);
    assert!(stats.effects[1] > std::time::Duration::ZERO);
    let mut changed = 0;
    for (a, b) in diffuse.iter().zip(&glossy) {
        for (pa, pb) in a.chunks(4).zip(b.chunks(4)) {
            assert!((0..3).all(|k| pb[k] >= pa[k]));
            changed += (pa != pb) as usize;
        }
    }
    assert!(changed > 20, "glossy changed only {changed} pixels");
}

#[test]
fn scene_errors_name_the_problem() {
    let p = Path::new("s.toml");
    let base = util::torus_scene(r#""diffuse", "glossy""#, 8, 8, 1, 0);
    let no_lobe = base.replace(
        r#"glossy = { model = "ggx", roughness = 0.3, specular = [0.5, 0.5, 0.5] }"#,
        "",
    );
    let err = Scene::parse(p, &no_lobe).unwrap_err().to_string();
    assert!(err.contains("s.toml") && err.contains("glossy"), "{err}");
    let err = Scene::parse(p, &base.replace("effects = [", "effects = [\"sparkle\", "))
        .unwrap_err()
        .to_string();
    assert!(err.contains("sparkle"), "{err}");
    let err = Scene::parse(p, &base.replace("width = 8", "width = 0"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("image size"), "{err}");
    let err = Scene::parse(p, &format!("{base}\nextra = 1\n"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("extra"), "{err}");
}

#[test]
fn demo_scene_matches_its_brief() {
    let scene = Scene::parse(Path::new("demo"), lfm::simulate::DEMO_SCENE).unwrap();
    for e in [Effect::Diffuse, Effect::Glossy, Effect::Shadows] {
        assert!(scene.has(e));
    }
    let mesh = build_mesh(&scene, Path::new(".")).unwrap();
    assert!(
        (2000..=5000).contains(&mesh.triangles.len()),
        "{}",
        mesh.triangles.len()
    );
    let edges = mesh.edge_table();
    assert_eq!((edges.boundary_count(), edges.non_manifold_count()), (0, 0));
    // The brief is the README's ("200 train and 20 test views at 512×512"),
    // read from it so that the two cannot drift apart.
    let readme =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("README.md")).unwrap();
    let brief = readme
        .split_once("the demo capture (")
        .and_then(|(_, rest)| rest.split_once(" of a "))
        .map(|(b, _)| b.to_string())
        .expect("the README describes the demo capture");
    let nums: Vec<u32> = brief
        .split(|c: char| !c.is_ascii_digit())
        .filter(|w| !w.is_empty())
        .map(|w| w.parse().unwrap())
        .collect();
    assert_eq!(nums.len(), 4, "{brief:?}");
    assert_eq!(
        (scene.cameras.train, scene.cameras.test),
        (nums[0], nums[1]),
        "{brief:?}"
    );
    assert_eq!(
        (scene.cameras.width, scene.cameras.height),
        (nums[2], nums[3]),
        "{brief:?}"
    );
    // Concave: some vertices lie well inside the sphere through the outermost one.
    let r_max = mesh
        .positions
        .iter()
        .map(|p| p.length())
        .fold(0.0, f32::max);
    let inner = mesh
        .positions
        .iter()
        .filter(|p| p.length() < 0.8 * r_max)
        .count();
    assert!(inner > 50, "{inner} vertices in the dimples");
}

#[test]
fn output_folder_is_not_clobbered_without_force() {
    let dir = util::tmp();
    let text = util::torus_scene(r#""diffuse""#, 8, 8, 1, 0);
    let out = util::simulate_into(dir.path(), &text);
    let scene = Scene::parse(Path::new("t.toml"), &text).unwrap();
    let err =
        lfm::simulate::simulate(&scene, &text, dir.path(), &out, &Default::default()).unwrap_err();
    assert!(err.to_string().contains("--force"), "{err}");
    let opts = lfm::simulate::Options {
        force: true,
        ..Default::default()
    };
    lfm::simulate::simulate(&scene, &text, dir.path(), &out, &opts).unwrap();
    // No temporary folders are left beside the output.
    let leftovers: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(".lfm"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn example_scenes_parse() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            let text = std::fs::read_to_string(&p).unwrap();
            let scene = Scene::parse(&p, &text).unwrap_or_else(|e| panic!("{e}"));
            build_mesh(&scene, &dir).unwrap();
            n += 1;
        }
    }
    assert!(n >= 2, "no example scenes found in {}", dir.display());
}

/// The torus scene with `flaws` added to its effects and their tables.
fn flawed(effects: &str, tables: &str) -> String {
    let base = r#""diffuse", "glossy", "shadows""#;
    util::torus_scene(&format!("{base}, {effects}"), 48, 40, 8, 2) + tables
}

fn flawless() -> String {
    util::torus_scene(r#""diffuse", "glossy", "shadows""#, 48, 40, 8, 2)
}

fn linear(png: &[u8]) -> Vec<[f32; 4]> {
    let img = image::load_from_memory(png).unwrap();
    let lin = lfm::capture::LinearImage::from_dynamic(&img);
    (0..lin.height)
        .flat_map(|y| (0..lin.width).map(move |x| (x, y)))
        .map(|(x, y)| lin.get(x, y))
        .collect()
}

fn by_name(files: &[(String, Vec<u8>)], name: &str) -> Vec<u8> {
    files.iter().find(|(n, _)| n == name).unwrap().1.clone()
}

#[test]
fn pose_error_moves_only_the_written_training_poses_by_the_stated_pixels() {
    let (a, b) = (util::tmp(), util::tmp());
    let truth = util::simulate_into(a.path(), &flawless());
    let text = flawed(
        r#""pose_error""#,
        "\n[pose_error]\npixels = 2.0\nseed = 5\n",
    );
    let out = util::simulate_into(b.path(), &text);
    let (fa, fb) = (files(&truth), files(&out));
    for ((na, ba), (nb, bb)) in fa.iter().zip(&fb) {
        assert_eq!(na, nb);
        if na != "transforms_train.json" && na != "scene.toml" {
            assert!(ba == bb, "{na} changed");
        }
    }
    let (ca, cb) = (Capture::open(&truth).unwrap(), Capture::open(&out).unwrap());
    let pts = &ca.mesh.positions;
    let moves: Vec<f64> = ca
        .train
        .iter()
        .zip(&cb.train)
        .map(|(t, w)| lfm::simulate::reprojection_rms(t, w, pts))
        .collect();
    let rms = (moves.iter().map(|m| m * m).sum::<f64>() / moves.len() as f64).sqrt();
    // Eight cameras' draws: within a factor 1.6 of the stated 2 px.
    assert!(
        (1.25..3.2).contains(&rms),
        "RMS reprojection {rms} px, moves {moves:?}"
    );
    assert!(moves.iter().all(|&m| m > 0.0));
    for (t, w) in ca.test.iter().zip(&cb.test) {
        assert_eq!(lfm::simulate::reprojection_rms(t, w, pts), 0.0);
    }
}

#[test]
fn exposure_scales_each_training_photo_by_its_gain_in_linear_light() {
    let (a, b) = (util::tmp(), util::tmp());
    let fa = files(&util::simulate_into(a.path(), &flawless()));
    let text = flawed(r#""exposure""#, "\n[exposure]\nspread = 0.25\nseed = 3\n");
    let scene = Scene::parse(Path::new("t.toml"), &text).unwrap();
    let out = b.path().join("out");
    let report = lfm::simulate::simulate(
        &scene,
        &text,
        b.path(),
        &out,
        &lfm::simulate::Options::default(),
    )
    .unwrap();
    let fb = files(&out);
    assert_eq!(
        by_name(&fa, "test/r_000.png"),
        by_name(&fb, "test/r_000.png")
    );
    let gains = &report.flaws.gains;
    assert_eq!(gains.len(), 8);
    let mut spread = 0.0;
    for (i, g) in gains.iter().enumerate() {
        let name = format!("train/r_{i:03}.png");
        let (pa, pb) = (linear(&by_name(&fa, &name)), linear(&by_name(&fb, &name)));
        let (mut num, mut den) = ([0f64; 3], [0f64; 3]);
        for (x, y) in pa.iter().zip(&pb) {
            // Covered, and below the 8-bit ceiling before and after the
            // gain (a clipped highlight keeps no ratio).
            if x[3] > 0.99 && (0..3).all(|c| x[c] > 0.05 && x[c] < 0.95 && y[c] < 0.95) {
                for c in 0..3 {
                    num[c] += (x[c] * y[c]) as f64;
                    den[c] += (x[c] * x[c]) as f64;
                }
            }
        }
        for c in 0..3 {
            let fit = num[c] / den[c];
            assert!(
                (fit / g[c] as f64 - 1.0).abs() < 0.01,
                "photo {i} channel {c}: fitted gain {fit}, drawn {}",
                g[c]
            );
        }
        spread += (g[1] as f64).ln().powi(2);
    }
    // White balance moves the channels apart; the drawn spread is of the
    // stated order (eight draws).
    assert!(gains.iter().any(|g| (g[0] - g[2]).abs() > 1e-3));
    let spread = (spread / 8.0).sqrt();
    assert!((0.08..0.6).contains(&spread), "{spread}");
}

#[test]
fn sensor_noise_has_the_stated_variance_and_leaves_the_test_views_alone() {
    let (a, b) = (util::tmp(), util::tmp());
    let fa = files(&util::simulate_into(a.path(), &flawless()));
    let (shot, read) = (0.004f64, 0.01f64);
    let text = flawed(
        r#""sensor_noise""#,
        &format!("\n[sensor_noise]\nshot = {shot}\nread = {read}\n"),
    );
    let fb = files(&util::simulate_into(b.path(), &text));
    assert_eq!(
        by_name(&fa, "test/r_001.png"),
        by_name(&fb, "test/r_001.png")
    );
    // Squared differences against the predicted variance, over mid-tones
    // (where 8-bit rounding, ±0.2 % there, is small beside the noise).
    let (mut got, mut want, mut n) = (0f64, 0f64, 0usize);
    for i in 0..8 {
        let name = format!("train/r_{i:03}.png");
        let (pa, pb) = (linear(&by_name(&fa, &name)), linear(&by_name(&fb, &name)));
        for (x, y) in pa.iter().zip(&pb) {
            for c in 0..3 {
                if x[3] > 0.99 && x[c] > 0.1 && x[c] < 0.8 {
                    got += ((y[c] - x[c]) as f64).powi(2);
                    want += shot * x[c] as f64 + read * read;
                    n += 1;
                }
            }
        }
    }
    assert!(n > 500, "{n} samples");
    let ratio = got / want;
    assert!(
        (0.85..1.15).contains(&ratio),
        "noise variance {ratio} of the predicted"
    );
}

#[test]
fn mesh_error_changes_the_written_mesh_only() {
    let (a, b) = (util::tmp(), util::tmp());
    let fa = files(&util::simulate_into(a.path(), &flawless()));
    let text = flawed(
        r#""mesh_error""#,
        "\n[mesh_error]\nkeep = 0.5\ndisplace = 0.01\nseed = 2\n",
    );
    let out = util::simulate_into(b.path(), &text);
    let fb = files(&out);
    for ((na, ba), (_, bb)) in fa.iter().zip(&fb) {
        if na != "mesh.obj" && na != "scene.toml" {
            assert!(ba == bb, "{na} changed");
        }
    }
    let mesh = Capture::open(&out).unwrap().mesh;
    // 576 triangles halved (a closed torus: collapses take two at a time).
    assert!(
        (280..=288).contains(&mesh.triangles.len()),
        "{}",
        mesh.triangles.len()
    );
    // Every vertex stays near the torus (major 1, minor 0.4): within the
    // decimation's and the displacement's reach.
    for p in &mesh.positions {
        let ring = (p.x * p.x + p.y * p.y).sqrt() - 1.0;
        let off = (ring * ring + p.z * p.z).sqrt() - 0.4;
        assert!(off.abs() < 0.08, "{p} is {off} off the torus");
    }
}

#[test]
fn a_flaw_is_computed_only_when_listed_with_its_strength() {
    let listed = flawed(r#""exposure""#, "");
    let err = Scene::parse(Path::new("s.toml"), &listed)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("s.toml") && err.contains("[exposure] is missing"),
        "{err}"
    );
    let unlisted = flawless() + "\n[pose_error]\npixels = 1.0\n";
    let err = Scene::parse(Path::new("s.toml"), &unlisted)
        .unwrap_err()
        .to_string();
    assert!(err.contains("does not list \"pose_error\""), "{err}");
    let bad = flawed(r#""mesh_error""#, "\n[mesh_error]\nkeep = 0.0\n");
    let err = Scene::parse(Path::new("s.toml"), &bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("keep must be in (0, 1]"), "{err}");
    let scene = Scene::parse(Path::new("s.toml"), &flawless()).unwrap();
    for e in [
        Effect::PoseError,
        Effect::Exposure,
        Effect::SensorNoise,
        Effect::MeshError,
    ] {
        assert!(!scene.has(e));
    }
}

#[test]
fn a_capture_with_every_flaw_still_encodes_to_finite_figures() {
    let dir = util::tmp();
    let text = flawed(
        r#""pose_error", "exposure", "sensor_noise", "mesh_error""#,
        "\n[pose_error]\npixels = 2.0\n[exposure]\nspread = 0.25\nvignetting = 0.3\n\
         [sensor_noise]\nshot = 0.002\nread = 0.005\n[mesh_error]\nkeep = 0.5\n",
    );
    let out = util::simulate_into(dir.path(), &text);
    let cap = Capture::open(&out).unwrap();
    let enc = lfm::encode::encode(&cap, &lfm::encode::Options::default()).unwrap();
    for m in &enc.model.maps {
        for ch in &m.channels {
            for t in ch {
                assert!(t.surface.iter().chain(&t.view).all(|x| x.is_finite()));
            }
        }
    }
}
