//! What a new user or another tool meets first: archives that validate are
//! handled by every tool, non-finite input is refused with the file and the
//! place, captures whose photos never show the mesh are refused, and the
//! crashes fuzzing found stay fixed.

use crate::util::{self, lfm, text};
use glam::Vec3;
use lfm::archive::{self, Outcome, WriteInfo};
use lfm::model::{ElementMaps, Geometry, Model, Partition, Term};
use std::path::Path;

fn write_bytes(model: &Model) -> Vec<u8> {
    let mut cur = std::io::Cursor::new(Vec::new());
    archive::write_to(&mut cur, model, &WriteInfo::default()).unwrap();
    cur.into_inner()
}

/// One size class, no triangles, no elements, no terms.
fn empty_model() -> Model {
    Model {
        geometry: Geometry {
            positions: Vec::new(),
            normals: Vec::new(),
            triangles: Vec::new(),
            partition: Partition::Edge,
            elements: Vec::new(),
            triangle_elements: Vec::new(),
            triangle_slots: Vec::new(),
            size_classes: vec![2],
            triangle_class: Vec::new(),
            view_res: 4,
            colour: Default::default(),
        },
        maps: Vec::new(),
        coarse: Vec::new(),
    }
}

/// A single triangle with one element (its own, slot 0) and one term.
fn one_triangle(value: f32) -> Model {
    let el = lfm::model::Element {
        triangles: vec![0],
        texel_offsets: vec![0],
        rows: 3,
        frame: [Vec3::X, Vec3::Y, Vec3::Z],
        centre: Vec3::ZERO,
    };
    let mut maps = ElementMaps::default();
    maps.channels[0].push(Term {
        surface: vec![value, 0.5, 0.5],
        view: vec![1.0; 16],
    });
    Model {
        geometry: Geometry {
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            normals: vec![Vec3::Z; 3],
            triangles: vec![[0, 1, 2]],
            partition: Partition::Edge,
            elements: vec![el],
            triangle_elements: vec![[0, u32::MAX, u32::MAX]],
            triangle_slots: vec![[0, 0, 0]],
            size_classes: vec![2],
            triangle_class: vec![0],
            view_res: 4,
            colour: Default::default(),
        },
        maps: vec![maps],
        coarse: Vec::new(),
    }
}

#[test]
fn an_empty_archive_validates_and_every_tool_handles_it() {
    let bytes = write_bytes(&empty_model());
    let v = archive::validate(&bytes);
    assert_eq!(v.outcome(), Outcome::Valid, "{:?}", v.violations);
    // Decoded, it renders as background (this panicked in the BVH).
    let (asm, status) = archive::read_bytes(&bytes, None);
    assert_eq!((status.stopped, status.complete_terms), (None, 0));
    let model = asm.into_model().unwrap();
    let bvh = lfm::raycast::Bvh::new(&model.geometry.positions, &model.geometry.triangles);
    let cam = lfm::render::overview_camera(&model.geometry, 8, 8);
    let img = lfm::render::render(
        &model.geometry,
        &bvh,
        &lfm::model::Truncated {
            model: &model,
            terms: &[],
        },
        &cam,
    );
    assert!(img.iter().all(Option::is_none));
    // And the command-line tools: inspect, validate, eval.
    let d = util::tmp();
    let path = d.path().join("empty.lfm");
    std::fs::write(&path, &bytes).unwrap();
    let cap = util::simulate_into(d.path(), &util::torus_scene(r#""diffuse""#, 16, 12, 3, 1));
    let p = path.to_str().unwrap();
    for args in [
        vec!["inspect", p],
        vec!["validate", p],
        vec!["eval", p, cap.to_str().unwrap(), "--json"],
    ] {
        let o = lfm(&args);
        assert_eq!(o.status.code(), Some(0), "{args:?}: {}", text(&o));
    }
    let o = lfm(&["eval", p, cap.to_str().unwrap(), "--json"]);
    let ev: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // One K = 0 row: the background against the photo's foreground.
    assert_eq!(ev["terms"].as_array().unwrap().len(), 1);
    assert_eq!(ev["terms"][0]["k"], 0);
    // Its bytes are the geometry's prefix: the whole file, which has no terms.
    assert_eq!(ev["terms"][0]["bytes"].as_u64(), Some(bytes.len() as u64));
}

#[test]
fn the_writer_refuses_non_finite_maps_and_leaves_no_file() {
    let d = util::tmp();
    let path = d.path().join("nan.lfm");
    for bad in [f32::NAN, f32::INFINITY] {
        let e = archive::write(&path, &one_triangle(bad), &WriteInfo::default()).unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("nan.lfm") && msg.contains("element 0, channel 0, term 1"),
            "{msg}"
        );
        assert!(!path.exists());
        assert_eq!(
            std::fs::read_dir(d.path()).unwrap().count(),
            0,
            "a temporary file was left"
        );
    }
    // The same model with a finite value is written and reads back.
    archive::write(&path, &one_triangle(0.25), &WriteInfo::default()).unwrap();
    assert_eq!(
        archive::validate(&std::fs::read(&path).unwrap()).outcome(),
        Outcome::Valid
    );
}

#[test]
fn non_finite_geometry_in_an_archive_is_refused() {
    // Patch vertex 1's x in a valid archive to NaN and reseal the checksums:
    // the decoder (and so validate and every tool) refuses it, by name.
    let mut bytes = write_bytes(&one_triangle(0.25));
    let (asm, _) = archive::read_bytes(&bytes, None);
    let geo = asm.toc()[1];
    assert_eq!(geo.codec, 1, "the geometry is zstd-compressed");
    let raw = zstd::decode_all(&bytes[geo.offset as usize..geo.end() as usize]).unwrap();
    let mut raw = raw.clone();
    // Counts (6 × u32), one size class, then positions: vertex 1 at 28 + 12.
    raw[40..44].copy_from_slice(&f32::NAN.to_le_bytes());
    let mut placed = raw.clone();
    bytes = reseal_with_chunk(&bytes, 1, &raw);
    let v = archive::validate(&bytes);
    assert_eq!(v.outcome(), Outcome::Invalid);
    assert!(
        v.violations
            .iter()
            .any(|m| m.contains("geometry chunk") && m.contains("vertex 1: non-finite")),
        "{:?}",
        v.violations
    );
    // The stored atlas place must repeat the layout rules: x = 7 is refused.
    placed[40..44].copy_from_slice(&1f32.to_le_bytes());
    // Counts, class, positions, normals, corners, class byte + padding,
    // elements and slots: the place (page, x, y, rank) starts at byte 140.
    placed[144..148].copy_from_slice(&7u32.to_le_bytes());
    let v = archive::validate(&reseal_with_chunk(
        &write_bytes(&one_triangle(0.25)),
        1,
        &placed,
    ));
    assert!(
        v.violations
            .iter()
            .any(|m| m.contains("triangle 0: atlas place")),
        "{:?}",
        v.violations
    );
}

/// Replaces chunk `i` by `raw` stored uncompressed, shifting later chunks and
/// recomputing every checksum.
pub fn reseal_with_chunk(bytes: &[u8], i: usize, raw: &[u8]) -> Vec<u8> {
    let (asm, _) = archive::read_bytes(bytes, None);
    let mut h = asm.header().copied().unwrap();
    let mut toc = asm.toc().to_vec();
    let mut body = Vec::new();
    let mut offset = h.body_start();
    for (k, e) in toc.iter_mut().enumerate() {
        let stored: Vec<u8> = if k == i {
            e.codec = 0;
            e.raw_len = raw.len() as u64;
            raw.to_vec()
        } else {
            bytes[e.offset as usize..e.end() as usize].to_vec()
        };
        e.offset = offset;
        e.stored_len = stored.len() as u64;
        e.crc = crc32c::crc32c(&stored);
        offset += stored.len() as u64;
        body.extend_from_slice(&stored);
    }
    let mut toc_bytes = Vec::new();
    for e in &toc {
        toc_bytes.extend_from_slice(&e.to_bytes());
    }
    h.toc_crc = crc32c::crc32c(&toc_bytes);
    h.file_len = offset;
    let mut out = h.to_bytes().to_vec();
    out.extend_from_slice(&toc_bytes);
    out.extend_from_slice(&body);
    out
}

#[test]
fn exr_pixels_that_are_nan_or_infinite_name_the_file_and_pixel() {
    let d = util::tmp();
    for (bad, word) in [(f32::NAN, "NaN"), (f32::INFINITY, "inf")] {
        let mut img = image::Rgba32FImage::from_pixel(4, 3, image::Rgba([0.5, 0.5, 0.5, 1.0]));
        img.put_pixel(2, 1, image::Rgba([0.5, bad, 0.5, 1.0]));
        let path = d.path().join("bad.exr");
        image::DynamicImage::ImageRgba32F(img)
            .save_with_format(&path, image::ImageFormat::OpenExr)
            .unwrap();
        let e = lfm::capture::LinearImage::read(&path)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("bad.exr") && e.contains("pixel (2, 1) channel 1") && e.contains(word),
            "{e}"
        );
    }
}

#[test]
fn the_exact_svd_refuses_non_finite_matrices_instead_of_spinning() {
    use lfm::encode::factor::{SvdError, exact_svd, svd_iteration_cap};
    let mut m = vec![1.0f32; 6 * 4];
    m[5] = f32::NAN;
    assert_eq!(
        exact_svd(&mut m, 6, 4, 2).unwrap_err(),
        SvdError::NonFinite { rows: 6, cols: 4 }
    );
    // LAPACK's cap, 6·n² sweeps for n = min(rows, cols).
    assert_eq!(svd_iteration_cap(6, 4), 96);
    // A finite matrix converges well inside it.
    let mut m: Vec<f32> = (0..24).map(|i| (i as f32 * 0.7).sin()).collect();
    assert!(!exact_svd(&mut m, 6, 4, 2).unwrap().sigma.is_empty());
}

/// Rewrites every photo of a split so that its alpha (the mask) is zero.
fn blank_masks(dir: &Path) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "png") {
            let mut img = image::open(&p).unwrap().to_rgba8();
            for px in img.pixels_mut() {
                px[3] = 0;
            }
            img.save(&p).unwrap();
        }
    }
}

#[test]
fn a_capture_whose_photos_never_show_the_mesh_is_refused() {
    let d = util::tmp();
    let cap = util::simulate_into(d.path(), &util::torus_scene(r#""diffuse""#, 24, 18, 4, 1));
    let capture = lfm::capture::Capture::open(&cap).unwrap();
    let before = lfm::capture::CaptureInfo::with_coverage(&capture).unwrap();
    assert!(before.mask_coverage.unwrap() > 0.9, "{before:?}");
    blank_masks(&cap.join("train"));
    let capture = lfm::capture::Capture::open(&cap).unwrap();
    // capture info: the centre is still in view, but the masks cover nothing.
    let info = lfm::capture::CaptureInfo::with_coverage(&capture).unwrap();
    assert_eq!(info.centre_in_view, 1.0);
    assert_eq!(info.mask_coverage, Some(0.0));
    let e = lfm::encode::encode(&capture, &Default::default())
        .err()
        .expect("an archive of nothing was encoded")
        .to_string();
    assert!(e.contains("no training photo shows the mesh"), "{e}");
    // The command says so too, and writes no archive.
    let out = d.path().join("x.lfm");
    let o = lfm(&["encode", cap.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2), "{}", text(&o));
    assert!(text(&o).contains("no training photo shows the mesh"));
    assert!(!out.exists());
    let o = lfm(&["capture", "info", cap.to_str().unwrap()]);
    assert!(text(&o).contains("mask coverage    0.0%"), "{}", text(&o));
}

#[path = "../fuzz/fuzz_targets/common.rs"]
mod fuzz_common;

/// Every input a fuzz target once crashed on (saved by `cargo fuzz` and
/// copied into `tests/fuzz-crashes/` with a name saying what broke) goes
/// through the same steps as the `render` target, here with overflow checks.
#[test]
fn inputs_that_crashed_the_fuzzers_no_longer_do() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz-crashes");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let p = e.unwrap().path();
        let bytes = std::fs::read(&p).unwrap();
        fuzz_common::exercise(&bytes);
        fuzz_common::exercise(&fuzz_common::reseal(&bytes));
        n += 1;
    }
    assert!(n >= 1, "no pinned inputs in {}", dir.display());
    // The fixtures go through the same steps, resealed or not.
    for e in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures"))
        .unwrap()
    {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "lfm") && !p.to_string_lossy().contains("strip") {
            fuzz_common::exercise(&std::fs::read(&p).unwrap());
        }
    }
}

/// The 1.1 consistency rules: each edit of a fixture's manifest (resealed)
/// is a violation naming the member; the 1.1-only ones do not apply to 1.0 files.
#[test]
fn manifest_consistency_rules_are_checked() {
    let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures");
    let edit = |name: &str, f: &dyn Fn(&mut serde_json::Value)| {
        let bytes = std::fs::read(fixtures.join(name)).unwrap();
        let (asm, _) = archive::read_bytes(&bytes, None);
        let m = asm.toc()[0];
        let raw = zstd::decode_all(&bytes[m.offset as usize..m.end() as usize])
            .unwrap_or_else(|_| bytes[m.offset as usize..m.end() as usize].to_vec());
        let mut json: serde_json::Value = serde_json::from_slice(&raw).unwrap();
        f(&mut json);
        let out = reseal_with_chunk(&bytes, 0, &serde_json::to_vec(&json).unwrap());
        archive::validate(&out)
    };
    type Edit = (&'static str, bool, fn(&mut serde_json::Value));
    let cases: [Edit; 7] = [
        ("capture", true, |j| j["capture"]["triangles"] = 5.into()),
        ("raw_resampled_bytes", true, |j| {
            j["raw_resampled_bytes"] = 1.into()
        }),
        ("terms_per_element", true, |j| {
            j["terms_per_element"] = serde_json::json!({"1": 6})
        }),
        ("photo_bytes", true, |j| {
            j["capture"]["train_views"] = 0.into();
            j["photo_bytes"] = 99.into();
        }),
        ("view_res", false, |j| j["view_res"] = 8.into()),
        ("terms", false, |j| j["terms"] = 2.into()),
        ("size_classes", false, |j| {
            j["size_classes"] = serde_json::json!([2, 8])
        }),
    ];
    for (member, only_1_1, f) in cases {
        let v = edit("tetra-edge-v1.1.lfm", &f);
        assert_eq!(v.outcome(), Outcome::Invalid, "{member}");
        assert!(
            v.violations.iter().any(|m| m.contains(member)),
            "{member}: {:?}",
            v.violations
        );
        let old = edit("tetra-edge-v1.0.lfm", &f);
        let want = if only_1_1 {
            Outcome::Valid
        } else {
            Outcome::Invalid
        };
        assert_eq!(old.outcome(), want, "{member} on 1.0: {:?}", old.violations);
    }
    // Unedited (but resealed as stored chunks), both are valid.
    for name in ["tetra-edge-v1.1.lfm", "tetra-edge-v1.0.lfm"] {
        assert_eq!(edit(name, &|_| {}).outcome(), Outcome::Valid, "{name}");
    }
}
