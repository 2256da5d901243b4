//! The encoder's remedies for real captures, on small simulated ones with
//! each flaw drawn: what they recover of the flaw's loss, checked against
//! the truth the simulator knows (the true poses, the drawn gains), and
//! what they cost where nothing is wrong.

use crate::util;
use lfm::capture::Capture;
use lfm::encode::{Options, TermOptions, encode, sample};
use lfm::eval::eval_model;
use lfm::simulate::{self, Scene};
use std::path::{Path, PathBuf};

const EFFECTS: &str = r#""diffuse", "glossy", "shadows""#;

fn scene(flaws: &str, tables: &str) -> String {
    let effects = if flaws.is_empty() {
        EFFECTS.to_string()
    } else {
        format!("{EFFECTS}, {flaws}")
    };
    util::torus_scene(&effects, 96, 80, 40, 4) + tables
}

fn capture(dir: &Path, text: &str) -> (PathBuf, simulate::Report) {
    let scene = Scene::parse(Path::new("t.toml"), text).unwrap();
    let out = dir.join("out");
    let r = simulate::simulate(&scene, text, dir, &out, &simulate::Options::default()).unwrap();
    (out, r)
}

fn opts(exposure: bool, refine_poses: bool) -> Options {
    let mut o = Options {
        terms: TermOptions::with_k(2),
        ..Default::default()
    };
    o.sample.exposure = exposure;
    o.sample.refine_poses = refine_poses;
    o
}

/// Image PSNR of the test views at K = `o.terms.k`.
fn psnr(cap: &Capture, o: &Options) -> f64 {
    let enc = encode(cap, o).unwrap();
    eval_model(cap, &enc.model, &[(o.terms.k, 0)], None)
        .unwrap()
        .terms[0]
        .image_psnr_db
}

#[test]
fn pose_refinement_finds_the_true_poses_and_recovers_the_loss() {
    let (a, b) = (util::tmp(), util::tmp());
    let truth = Capture::open(&capture(a.path(), &scene("", "")).0).unwrap();
    let text = scene(
        r#""pose_error""#,
        "\n[pose_error]\npixels = 1.5\nseed = 3\n",
    );
    let flawed = Capture::open(&capture(b.path(), &text).0).unwrap();
    // The refined cameras against the true ones the photos were rendered from.
    let pts = &truth.mesh.positions;
    let rms = |cams: &[lfm::model::Camera]| {
        let s: f64 = cams
            .iter()
            .zip(&truth.train)
            .map(|(c, t)| lfm::model::reprojection_rms(c, t, pts).powi(2))
            .sum();
        (s / cams.len() as f64).sqrt()
    };
    let given = rms(&flawed.train);
    let refined = rms(&sample(&flawed, &opts(false, true)).unwrap().train);
    assert!(given > 1.0, "the drawn error is {given} px");
    assert!(
        refined < 0.4 * given,
        "refined poses {refined} px from the truth, given {given} px"
    );
    // In the image: most of the loss back, and next to nothing lost where
    // the poses were right.
    let clean = psnr(&truth, &opts(false, false));
    let lost = psnr(&flawed, &opts(false, false));
    let back = psnr(&flawed, &opts(false, true));
    let clean_refined = psnr(&truth, &opts(false, true));
    assert!(clean - lost > 0.5, "the flaw costs {} dB", clean - lost);
    assert!(
        back - lost >= 0.6 * (clean - lost),
        "refinement recovers {:.2} of {:.2} dB",
        back - lost,
        clean - lost
    );
    assert!(clean_refined > clean - 0.1, "{clean_refined} vs {clean}");
}

#[test]
fn exposure_compensation_finds_the_drawn_gains() {
    let dir = util::tmp();
    let text = scene(r#""exposure""#, "\n[exposure]\nspread = 0.25\nseed = 4\n");
    let (out, report) = capture(dir.path(), &text);
    let flawed = Capture::open(&out).unwrap();
    let found = sample(&flawed, &opts(true, false)).unwrap().exposure_gains;
    let drawn = &report.flaws.gains;
    // Up to the one global reference (the geometric mean), per channel: the
    // log error of a typical photo is small beside the drawn spread. A glossy
    // sheen that one photo sees over much of its surface reads as exposure
    // (the worst photo here is some 20 % off), so the test is on the typical.
    for c in 0..3 {
        let logs: Vec<f64> = found
            .iter()
            .zip(drawn)
            .map(|(f, d)| (f[c] as f64).ln() - (d[c] as f64).ln())
            .collect();
        let mean = logs.iter().sum::<f64>() / logs.len() as f64;
        let mut err: Vec<f64> = logs.iter().map(|l| (l - mean).abs()).collect();
        err.sort_by(f64::total_cmp);
        let drawn_rms = (drawn
            .iter()
            .map(|d| (d[c] as f64).ln().powi(2))
            .sum::<f64>()
            / drawn.len() as f64)
            .sqrt();
        let median = err[err.len() / 2];
        assert!(median < 0.05, "channel {c}: median log error {median}");
        assert!(
            median < 0.25 * drawn_rms,
            "channel {c}: {median} of {drawn_rms}"
        );
    }
}

/// Every other training photo of the teapot: the capture's order leaves
/// whole sides unseen until late, so its first half would not cover it.
fn half_teapot() -> Option<Capture> {
    let mut cap = Capture::open(&util::shared_capture("teapot")?).unwrap();
    cap.train = cap.train.into_iter().step_by(2).collect();
    Some(cap)
}

/// Half the teapot's training photos, re-exposed (a 25 % spread), encoded at K = 1
/// with and without the compensation.
#[test]
fn exposure_compensation_recovers_the_loss_on_a_reduced_teapot() {
    let Some(cap) = half_teapot() else {
        return;
    };
    let dir = util::tmp();
    let flaws = simulate::Flaws {
        exposure: Some(simulate::Exposure {
            spread: 0.25,
            white_balance: None,
            vignetting: 0.0,
            seed: 1,
        }),
        ..Default::default()
    };
    let out = dir.path().join("exp");
    simulate::degrade_capture(&cap, &out, &flaws, false).unwrap();
    let flawed = Capture::open(&out).unwrap();
    let k1 = |cap: &Capture, exposure: bool| {
        let o = Options {
            terms: TermOptions::with_k(1),
            ..opts(exposure, false)
        };
        psnr(cap, &o)
    };
    let clean = k1(&cap, false);
    let lost = k1(&flawed, false);
    let back = k1(&flawed, true);
    let clean_compensated = k1(&cap, true);
    assert!(clean - lost > 0.3, "the flaw costs {} dB", clean - lost);
    assert!(
        back - lost >= 0.8 * (clean - lost),
        "compensation recovers {:.2} of {:.2} dB",
        back - lost,
        clean - lost
    );
    assert!(
        clean_compensated > clean - 0.05,
        "{clean_compensated} vs {clean}"
    );
}

#[test]
fn a_capture_with_every_flaw_encodes_with_both_remedies_and_names_its_worst_photos() {
    let dir = util::tmp();
    let text = scene(
        r#""pose_error", "exposure", "sensor_noise""#,
        "\n[pose_error]\npixels = 2.0\n[exposure]\nspread = 0.25\n\
         [sensor_noise]\nshot = 0.002\nread = 0.005\n",
    );
    let cap = Capture::open(&capture(dir.path(), &text).0).unwrap();
    let o = opts(true, true);
    let enc = encode(&cap, &o).unwrap();
    let report = lfm::bench::report(&cap, &enc, &o).unwrap();
    assert!(report.terms.iter().all(|r| r.image_psnr_db.is_finite()));
    let text = report.to_string();
    assert!(text.contains("poses refined: moved"), "{text}");
    assert!(text.contains("exposure compensated"), "{text}");
    assert_eq!(report.poses.len(), 40);
    assert!(report.poses.iter().all(|p| p.moved_px.is_finite()));
}

/// Half the teapot's training photos retaken through an OpenCV lens (5 px
/// at the corners, nerfstudio's keys): undistorted on load, the encode is
/// within 0.3 dB of the pinhole one — though the retaking itself resamples
/// each photo once more than a real lens would.
#[test]
fn a_capture_through_an_opencv_lens_encodes_as_the_pinhole_one() {
    let Some(cap) = half_teapot() else {
        return;
    };
    let dir = util::tmp();
    let flaws = simulate::Flaws {
        lens: Some(lfm::model::Distortion {
            k1: 0.12,
            k2: -0.05,
            k3: 0.0,
            p1: 0.001,
            p2: -0.001,
        }),
        ..Default::default()
    };
    let out = dir.path().join("lens");
    simulate::degrade_capture(&cap, &out, &flaws, false).unwrap();
    let text = std::fs::read_to_string(out.join("transforms_train.json")).unwrap();
    assert!(
        text.contains("\"k1\": 0.12") && text.contains("OPENCV"),
        "{text}"
    );
    let lens = Capture::open(&out).unwrap();
    assert!(lens.train.iter().all(|c| c.distortion.is_some()));
    let k1 = |cap: &Capture| {
        let o = Options {
            terms: TermOptions::with_k(1),
            ..Default::default()
        };
        psnr(cap, &o)
    };
    let (pinhole, through) = (k1(&cap), k1(&lens));
    assert!(
        through > pinhole - 0.3,
        "{through} dB through the lens, {pinhole} pinhole"
    );
}

#[test]
fn the_diagnosis_sees_pose_error_and_exposure_spread() {
    let (a, b, c) = (util::tmp(), util::tmp(), util::tmp());
    let clean = Capture::open(&capture(a.path(), &scene("", "")).0).unwrap();
    let posed = scene(
        r#""pose_error""#,
        "\n[pose_error]\npixels = 2.0\nseed = 3\n",
    );
    let posed = Capture::open(&capture(b.path(), &posed).0).unwrap();
    let exposed = scene(r#""exposure""#, "\n[exposure]\nspread = 0.25\nseed = 4\n");
    let exposed = Capture::open(&capture(c.path(), &exposed).0).unwrap();
    let (d0, d1, d2) = (
        lfm::encode::diagnose(&clean).unwrap(),
        lfm::encode::diagnose(&posed).unwrap(),
        lfm::encode::diagnose(&exposed).unwrap(),
    );
    assert!(
        d1.outline_px > 2.0 * d0.outline_px,
        "{} vs {}",
        d1.outline_px,
        d0.outline_px
    );
    assert!(d1.pose_correction_px > 1.0, "{}", d1.pose_correction_px);
    assert!(
        d0.exposure_log_spread < 0.1 && d2.exposure_log_spread > 0.15,
        "{d0:?} {d2:?}"
    );
    assert_eq!(d1.outline_worst.len(), 3);
    let text = d1.to_string();
    assert!(
        text.contains("silhouettes") && text.contains(&d1.outline_worst[0].photo),
        "{text}"
    );
}

/// A torus whose capture carries the mesh decimated to a quarter: the fit
/// puts the outline back on the masks (subdividing it) and recovers most
/// of the image PSNR the approximate mesh cost, while the exact mesh is
/// left as it is (the same encode, byte for byte, as without the fit).
#[test]
fn mesh_fitting_recovers_most_of_an_approximate_meshs_loss_and_keeps_an_exact_one() {
    let (a, b) = (util::tmp(), util::tmp());
    let torus = |effects: &str, tables: &str| {
        util::torus_scene(&format!("{EFFECTS}{effects}"), 160, 128, 40, 4) + tables
    };
    let exact = Capture::open(&capture(a.path(), &torus("", "")).0).unwrap();
    let text = torus(r#", "mesh_error""#, "\n[mesh_error]\nkeep = 0.25\n");
    let flawed = Capture::open(&capture(b.path(), &text).0).unwrap();
    let o = opts(true, true);
    assert!(lfm::encode::fit_mesh(&exact, &o).unwrap().is_none());
    let fit = lfm::encode::fit_mesh(&flawed, &o)
        .unwrap()
        .expect("the decimated mesh lies off the masks");
    assert_eq!(fit.triangles_before, flawed.mesh.triangles.len());
    assert!(fit.subdivisions >= 1, "{fit:?}");
    assert_eq!(
        fit.mesh.triangles.len(),
        fit.triangles_before << (2 * fit.subdivisions)
    );
    assert!(
        fit.before_px > 0.8 && fit.after_px < 0.5 * fit.before_px,
        "outline {:.2} → {:.2} px",
        fit.before_px,
        fit.after_px
    );
    // The fitted capture is what the encoder is then given.
    let (fitted, again) = lfm::encode::with_fitted_mesh(flawed.clone(), &o).unwrap();
    assert_eq!(again.map(|f| f.mesh), Some(fit.mesh.clone()));
    assert_eq!(fitted.mesh, fit.mesh);
    let clean = psnr(&exact, &o);
    let lost = psnr(&flawed, &o);
    let back = psnr(&fitted, &o);
    assert!(
        clean - lost > 1.0,
        "the approximate mesh costs {} dB",
        clean - lost
    );
    assert!(
        back - lost >= 0.6 * (clean - lost),
        "the fit recovers {:.2} of {:.2} dB",
        back - lost,
        clean - lost
    );
}
