//! Bad input gets a clear error naming the file and the problem, never a
//! panic: missing or wrong-size images, NaN vertices, bad indices, empty
//! meshes, unknown camera models, malformed JSON, truncated and garbage files.

use crate::formats::cube_files;
use crate::util::{self, write};
use lfm::capture::Photo;
use lfm::capture::{Capture, CaptureError, LinearImage, Mesh, colmap, nerf};
use proptest::prelude::*;
use std::path::{Path, PathBuf};

fn small_capture(dir: &Path) -> PathBuf {
    util::simulate_into(dir, &util::torus_scene(r#""diffuse""#, 16, 12, 3, 1))
}

fn err_text<T: std::fmt::Debug>(r: Result<T, CaptureError>) -> String {
    r.expect_err("expected an error").to_string()
}

#[test]
fn missing_image_names_the_file() {
    let dir = util::tmp();
    let cap = small_capture(dir.path());
    std::fs::remove_file(cap.join("train/r_001.png")).unwrap();
    let e = err_text(Capture::open(&cap));
    assert!(e.contains("train/r_001") && e.contains("not found"), "{e}");
}

#[test]
fn wrong_size_image_names_the_file_and_both_sizes() {
    let dir = util::tmp();
    let cap = small_capture(dir.path());
    let img = image::RgbaImage::new(17, 12);
    img.save(cap.join("test/r_000.png")).unwrap();
    let e = err_text(Capture::open(&cap));
    assert!(
        e.contains("test/r_000.png") && e.contains("17x12") && e.contains("16x12"),
        "{e}"
    );
}

#[test]
fn corrupt_image_is_an_error_at_load_time() {
    let dir = util::tmp();
    let cap = small_capture(dir.path());
    let c = Capture::open(&cap).unwrap();
    let png = std::fs::read(&c.train[0].image_path).unwrap();
    write(&c.train[0].image_path, &png[..png.len() / 2]);
    let e = err_text(c.train[0].load_image());
    assert!(e.contains("r_000.png") && e.contains("decode"), "{e}");
}

fn mesh_err(name: &str, text: &str) -> String {
    let dir = util::tmp();
    let p = dir.path().join(name);
    write(&p, text);
    err_text(Mesh::read(&p))
}

#[test]
fn mesh_problems_are_named() {
    let e = mesh_err("nan.obj", "v 0 0 0\nv 1 nan 0\nv 0 1 0\nf 1 2 3\n");
    assert!(
        e.contains("nan.obj") && e.contains("vertex 1") && e.contains("non-finite"),
        "{e}"
    );
    let e = mesh_err("idx.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n");
    assert!(e.contains("idx.obj:4") && e.contains("out of range"), "{e}");
    let e = mesh_err("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n");
    assert!(e.contains("index 0"), "{e}");
    let e = mesh_err("empty.obj", "# nothing\nv 0 0 0\n");
    assert!(e.contains("empty.obj") && e.contains("no triangles"), "{e}");
    let e = mesh_err("two.obj", "v 0 0 0\nv 1 0 0\nf 1 2\n");
    assert!(e.contains("two.obj:3") && e.contains("at least 3"), "{e}");
    let e = mesh_err("bad.obj", "v 0 zero 0\n");
    assert!(e.contains("bad.obj:1") && e.contains("zero"), "{e}");
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 9\n";
    let e = mesh_err("idx.ply", ply);
    assert!(e.contains("idx.ply") && e.contains("vertex 9"), "{e}");
    let e = mesh_err("be.ply", &ply.replace("ascii", "binary_big_endian"));
    assert!(
        e.contains("be.ply:2") && e.contains("binary_big_endian"),
        "{e}"
    );
    let e = mesh_err("mesh.stl", "solid x\n");
    assert!(e.contains("mesh.stl") && e.contains(".obj or .ply"), "{e}");
}

#[test]
fn truncated_ply_is_refused() {
    let dir = util::tmp();
    let [_, ascii, binary] = cube_files(dir.path());
    for p in [ascii, binary] {
        let bytes = std::fs::read(&p).unwrap();
        let cut = dir.path().join("cut.ply");
        write(&cut, &bytes[..bytes.len() - 5]);
        let e = err_text(Mesh::read(&cut));
        assert!(
            e.contains("cut.ply") && e.contains("truncated"),
            "{}: {e}",
            p.display()
        );
    }
    // A header declaring a billion vertices is refused before allocating.
    let huge = "ply\nformat binary_little_endian 1.0\nelement vertex 1000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
    let e = mesh_err("huge.ply", huge);
    assert!(e.contains("truncated") && e.contains("declares"), "{e}");
}

#[test]
fn camera_problems_are_named() {
    let dir = util::tmp();
    let d = dir.path();
    write(&d.join("a.png"), []);
    write(&d.join("images.txt"), "1 1 0 0 0 0 0 5 1 a.png\n\n");
    write(
        &d.join("cameras.txt"),
        "1 OPENCV_FISHEYE 64 48 50 50 32 24 0.1 0 0 0\n",
    );
    let e = err_text(colmap::read_model(
        &d.join("cameras.txt"),
        &d.join("images.txt"),
        d,
    ));
    assert!(
        e.contains("cameras.txt") && e.contains("OPENCV_FISHEYE") && e.contains("undistort"),
        "{e}"
    );
    write(
        &d.join("cameras.txt"),
        "1 FULL_OPENCV 64 48 50 50 32 24 0.1 0 0 0 0 0.01 0 0\n",
    );
    let e = err_text(colmap::read_model(
        &d.join("cameras.txt"),
        &d.join("images.txt"),
        d,
    ));
    assert!(e.contains("rational"), "{e}");
    write(&d.join("cameras.txt"), "1 MYSTERY 64 48 50\n");
    let e = err_text(colmap::read_model(
        &d.join("cameras.txt"),
        &d.join("images.txt"),
        d,
    ));
    assert!(
        e.contains("unknown camera model") && e.contains("MYSTERY"),
        "{e}"
    );
    write(&d.join("cameras.txt"), "1 PINHOLE 64 48 50 50 32\n");
    let e = err_text(colmap::read_model(
        &d.join("cameras.txt"),
        &d.join("images.txt"),
        d,
    ));
    assert!(
        e.contains("cameras.txt:1") && e.contains("4 parameters"),
        "{e}"
    );
    write(&d.join("cameras.txt"), "1 PINHOLE 64 48 50 50 32 24\n");
    write(&d.join("images.txt"), "1 1 0 0 0 0 0 5 2 a.png\n\n");
    let e = err_text(colmap::read_model(
        &d.join("cameras.txt"),
        &d.join("images.txt"),
        d,
    ));
    assert!(
        e.contains("images.txt:1") && e.contains("CAMERA_ID 2"),
        "{e}"
    );
    write(&d.join("images.txt"), "1 1 0 0 0 0 0 5 1 b.png\n\n");
    let e = err_text(colmap::read_model(
        &d.join("cameras.txt"),
        &d.join("images.txt"),
        d,
    ));
    assert!(e.contains("b.png") && e.contains("not found"), "{e}");

    let frame = r#""frames": [{"file_path": "a.png", "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,5],[0,0,0,1]]}]"#;
    write(
        &d.join("t.json"),
        format!(r#"{{"fl_x": 50, "w": 64, "h": 48, "k4": 0.02, {frame}}}"#),
    );
    let e = err_text(nerf::read_file(&d.join("t.json")));
    assert!(
        e.contains("t.json") && e.contains("k4") && e.contains("fisheye"),
        "{e}"
    );
    write(
        &d.join("t.json"),
        format!(r#"{{"camera_model": "OPENCV_FISHEYE", "fl_x": 50, "w": 64, "h": 48, {frame}}}"#),
    );
    let e = err_text(nerf::read_file(&d.join("t.json")));
    assert!(e.contains("OPENCV_FISHEYE"), "{e}");
    write(
        &d.join("t.json"),
        format!(r#"{{"w": 64, "h": 48, {frame}}}"#),
    );
    let e = err_text(nerf::read_file(&d.join("t.json")));
    assert!(e.contains("focal length"), "{e}");
    write(
        &d.join("t.json"),
        "{\"camera_angle_x\": 0.7,\n \"frames\": [ {\"file_path\": }\n",
    );
    let e = err_text(nerf::read_file(&d.join("t.json")));
    assert!(e.contains("t.json:2") && e.contains("malformed"), "{e}");
    write(
        &d.join("t.json"),
        r#"{"camera_angle_x": 0.7, "w": 64, "h": 48, "frames": [{"file_path": "a", "transform_matrix": [[2,0,0,0],[0,1,0,0],[0,0,1,5],[0,0,0,1]]}]}"#,
    );
    let e = err_text(nerf::read_file(&d.join("t.json")));
    assert!(e.contains("not a rotation"), "{e}");
}

#[test]
fn folder_without_a_capture_says_what_it_expected() {
    let dir = util::tmp();
    let e = err_text(Capture::open(dir.path()));
    assert!(e.contains("no mesh found"), "{e}");
    write(
        &dir.path().join("mesh.obj"),
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n",
    );
    let e = err_text(Capture::open(dir.path()));
    assert!(
        e.contains("not a capture") && e.contains("transforms_train.json"),
        "{e}"
    );
}

/// Every reader, fed a file by path.
/// Reads a file, returning the error text (empty on success).
type Reader = Box<dyn Fn(&Path) -> String>;

fn readers() -> Vec<(&'static str, Reader)> {
    fn s<T, E: std::fmt::Display>(r: Result<T, E>) -> String {
        r.err().map(|e| e.to_string()).unwrap_or_default()
    }
    vec![
        ("m.obj", Box::new(|p: &Path| s(Mesh::read(p)))),
        ("m.ply", Box::new(|p: &Path| s(Mesh::read(p)))),
        (
            "transforms.json",
            Box::new(|p: &Path| s(nerf::read_file(p))),
        ),
        (
            "cameras.txt",
            Box::new(|p: &Path| {
                s(colmap::read_model(
                    p,
                    &p.with_file_name("images.txt"),
                    p.parent().unwrap(),
                ))
            }),
        ),
        (
            "images.txt",
            Box::new(|p: &Path| {
                s(colmap::read_model(
                    &p.with_file_name("cameras.txt"),
                    p,
                    p.parent().unwrap(),
                ))
            }),
        ),
        ("i.png", Box::new(|p: &Path| s(LinearImage::read(p)))),
    ]
}

#[test]
fn truncated_files_never_panic_and_errors_name_the_file() {
    let dir = util::tmp();
    let cap = small_capture(dir.path());
    let [obj, ascii, binary] = cube_files(dir.path());
    let png = std::fs::read(cap.join("train/r_000.png")).unwrap();
    let samples: Vec<(&str, Vec<u8>)> = vec![
        ("m.obj", std::fs::read(obj).unwrap()),
        ("m.ply", std::fs::read(ascii).unwrap()),
        ("m.ply", std::fs::read(binary).unwrap()),
        (
            "transforms.json",
            std::fs::read(cap.join("transforms_train.json")).unwrap(),
        ),
        ("cameras.txt", b"1 PINHOLE 16 12 10 10 8 6\n".to_vec()),
        (
            "images.txt",
            b"1 1 0 0 0 0 0 5 1 train/r_000.png\n1 2 3 -1\n".to_vec(),
        ),
        ("i.png", png),
    ];
    let work = dir.path().join("out");
    for (name, bytes) in samples {
        let (_, read) = readers().into_iter().find(|(n, _)| *n == name).unwrap();
        let p = work.join(name);
        // The companion COLMAP file must be valid while the other is cut.
        write(&work.join("cameras.txt"), "1 PINHOLE 16 12 10 10 8 6\n");
        write(
            &work.join("images.txt"),
            "1 1 0 0 0 0 0 5 1 train/r_000.png\n\n",
        );
        let step = (bytes.len() / 300).max(1);
        for cut in (0..bytes.len()).step_by(step) {
            write(&p, &bytes[..cut]);
            let e = read(&p);
            if !e.is_empty() {
                assert!(
                    e.contains(name) || e.contains("r_000"),
                    "error does not name the file: {e}"
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    #[test]
    fn garbage_never_panics(bytes in proptest::collection::vec(any::<u8>(), 0..600), prefix in 0usize..4) {
        let dir = util::tmp();
        let heads: [&[u8]; 4] = [b"", b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n", b"v 1 2 3\nf ", b"{\"frames\": ["];
        let mut data = heads[prefix].to_vec();
        data.extend(&bytes);
        for (name, read) in readers() {
            let p = dir.path().join(name);
            write(&p, &data);
            let _ = read(&p); // Ok or Err, never a panic.
        }
    }
}
