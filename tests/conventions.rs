//! Camera conventions: a 3-D point projected with the parsed cameras lands
//! where the simulator drew it, for transforms.json and for COLMAP files
//! describing the same cameras; hand-computed fixtures; an outside capture.

use crate::util::{self, write};
use glam::{DMat3, DVec2, DVec3};
use lfm::capture::Photo;
use lfm::capture::{Capture, colmap, nerf};
use lfm::model::Camera;
use std::fmt::Write as _;
use std::path::Path;

/// A small triangle away from the centre (so mirrored axes move it far).
const MARKER: [[f64; 3]; 3] = [[0.3, 0.1, 0.2], [0.65, 0.2, 0.3], [0.42, 0.5, 0.05]];

fn marker_capture(dir: &Path) -> std::path::PathBuf {
    let mut obj = String::new();
    for v in MARKER {
        writeln!(obj, "v {} {} {}", v[0], v[1], v[2]).unwrap();
    }
    obj.push_str("f 1 2 3\n");
    write(&dir.join("marker.obj"), obj);
    // Non-square images catch swapped width and height; ambient light only,
    // so every covered pixel is fully lit and alpha is pure coverage.
    let scene = r#"
effects = ["ambient"]
ambient = [1.0, 1.0, 1.0]
[mesh]
shape = "file"
path = "marker.obj"
[material]
albedo = [1.0, 1.0, 1.0]
[cameras]
train = 10
test = 4
radius = 2.5
fov_deg = 40.0
width = 96
height = 64
seed = 5
samples = 8
"#;
    util::simulate_into(dir, scene)
}

/// Coverage-weighted centroid of the alpha channel, and the covered area.
fn alpha_centroid(cam: &Camera) -> (DVec2, f64) {
    let img = cam.load_image().expect("image loads");
    let (mut sum, mut area) = (DVec2::ZERO, 0.0);
    for y in 0..img.height {
        for x in 0..img.width {
            let a = img.get(x, y)[3] as f64;
            sum += a * DVec2::new(x as f64 + 0.5, y as f64 + 0.5);
            area += a;
        }
    }
    (sum / area.max(1e-12), area)
}

/// The projected triangle's area centroid (the mean of its projected corners).
fn projected_centroid(cam: &Camera) -> DVec2 {
    MARKER
        .iter()
        .map(|v| {
            cam.project(DVec3::from(*v))
                .expect("marker in front of the camera")
        })
        .fold(DVec2::ZERO, |a, b| a + b)
        / 3.0
}

fn check_cameras(cams: &[Camera]) -> usize {
    let mut checked = 0;
    for cam in cams {
        let (c, area) = alpha_centroid(cam);
        if area < 20.0 {
            continue; // seen almost edge-on: too few pixels for a centroid
        }
        let p = projected_centroid(cam);
        assert!(
            (c - p).length() < 0.25,
            "{}: drawn at {c:?}, projects to {p:?} ({} px apart)",
            cam.name,
            (c - p).length()
        );
        checked += 1;
    }
    checked
}

#[test]
fn nerf_cameras_project_where_the_simulator_drew() {
    let dir = util::tmp();
    let out = marker_capture(dir.path());
    let cap = Capture::open(&out).expect("capture opens");
    assert_eq!((cap.train.len(), cap.test.len()), (10, 4));
    assert_eq!((cap.train[0].width, cap.train[0].height), (96, 64));
    let n = check_cameras(&cap.train) + check_cameras(&cap.test);
    assert!(n >= 10, "only {n} views saw the marker well enough");
}

/// Quaternion (w, x, y, z) of a rotation matrix, Shepperd's method: written
/// here independently of the crate's conversions.
fn quat(m: [[f64; 3]; 3]) -> [f64; 4] {
    let tr = m[0][0] + m[1][1] + m[2][2];
    if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (m[2][1] - m[1][2]) / s,
            (m[0][2] - m[2][0]) / s,
            (m[1][0] - m[0][1]) / s,
        ]
    } else if m[0][0] > m[1][1] && m[0][0] > m[2][2] {
        let s = (1.0 + m[0][0] - m[1][1] - m[2][2]).sqrt() * 2.0;
        [
            (m[2][1] - m[1][2]) / s,
            0.25 * s,
            (m[0][1] + m[1][0]) / s,
            (m[0][2] + m[2][0]) / s,
        ]
    } else if m[1][1] > m[2][2] {
        let s = (1.0 + m[1][1] - m[0][0] - m[2][2]).sqrt() * 2.0;
        [
            (m[0][2] - m[2][0]) / s,
            (m[0][1] + m[1][0]) / s,
            0.25 * s,
            (m[1][2] + m[2][1]) / s,
        ]
    } else {
        let s = (1.0 + m[2][2] - m[0][0] - m[1][1]).sqrt() * 2.0;
        [
            (m[1][0] - m[0][1]) / s,
            (m[0][2] + m[2][0]) / s,
            (m[1][2] + m[2][1]) / s,
            0.25 * s,
        ]
    }
}

#[test]
fn colmap_files_of_the_same_cameras_project_the_same() {
    let dir = util::tmp();
    let out = marker_capture(dir.path());
    // Convert transforms_train.json to COLMAP by hand: w2c = flip · c2w⁻¹.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("transforms_train.json")).unwrap())
            .unwrap();
    let angle = json["camera_angle_x"].as_f64().unwrap();
    let f = 0.5 * 96.0 / (0.5 * angle).tan();
    let mut cams = format!("1 SIMPLE_PINHOLE 96 64 {f} 48 32\n");
    cams.push_str("2 PINHOLE 96 64 1 1 1 1\n"); // unused, must not matter
    let mut images = String::from("# IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n");
    for (i, fr) in json["frames"].as_array().unwrap().iter().enumerate() {
        let m = |r: usize, c: usize| fr["transform_matrix"][r][c].as_f64().unwrap();
        let flip = [1.0, -1.0, -1.0];
        // R_w2c[r][c] = flip[r] * R_c2w[c][r]; t = -R_w2c * centre.
        let r: [[f64; 3]; 3] = std::array::from_fn(|a| std::array::from_fn(|b| flip[a] * m(b, a)));
        let c = [m(0, 3), m(1, 3), m(2, 3)];
        let t: [f64; 3] =
            std::array::from_fn(|a| -(r[a][0] * c[0] + r[a][1] * c[1] + r[a][2] * c[2]));
        let q = quat(r);
        let name = fr["file_path"].as_str().unwrap();
        writeln!(
            images,
            "{} {} {} {} {} {} {} {} 1 {name}.png",
            i + 1,
            q[0],
            q[1],
            q[2],
            q[3],
            t[0],
            t[1],
            t[2]
        )
        .unwrap();
        // Alternate empty and non-empty POINTS2D lines, as real models have.
        if i % 2 == 0 {
            images.push('\n');
        } else {
            images.push_str("10.5 20.25 -1 30.0 40.0 7\n");
        }
    }
    let model = dir.path().join("colmap");
    write(&model.join("cameras.txt"), cams);
    write(&model.join("images.txt"), images);
    let parsed = colmap::read_model(&model.join("cameras.txt"), &model.join("images.txt"), &out)
        .expect("COLMAP reads");
    assert_eq!(parsed.len(), 10);
    let n = check_cameras(&parsed);
    assert!(n >= 6, "only {n} views checked");
    // And they agree with the NeRF reading of the same cameras.
    let from_json = nerf::read_file(&out.join("transforms_train.json")).unwrap();
    for (a, b) in parsed.iter().zip(&from_json) {
        assert!((a.center() - b.center()).length() < 1e-9);
        let p = DVec3::new(0.1, -0.2, 0.3);
        assert!((a.project(p).unwrap() - b.project(p).unwrap()).length() < 1e-6);
    }
}

#[test]
fn colmap_hand_computed_projection() {
    let dir = util::tmp();
    let d = dir.path();
    write(
        &d.join("cameras.txt"),
        "# comment\n7 PINHOLE 640 480 500 400 320.5 240.25\n",
    );
    // Identity rotation, camera at world (0, 0, -5) looking along +Z.
    write(&d.join("images.txt"), "1 1 0 0 0 0 0 5 7 a.png\n\n");
    write(&d.join("a.png"), []);
    let cams = colmap::read_model(&d.join("cameras.txt"), &d.join("images.txt"), d).unwrap();
    let p = cams[0].project(DVec3::new(0.1, 0.2, 0.0)).unwrap();
    assert!(
        (p - DVec2::new(320.5 + 500.0 * 0.02, 240.25 + 400.0 * 0.04)).length() < 1e-9,
        "{p:?}"
    );
    assert!((cams[0].center() - DVec3::new(0.0, 0.0, -5.0)).length() < 1e-12);
    // A 90° turn about +Y: q = (cos 45°, 0, sin 45°, 0) maps world +X to camera −Z... check one point.
    let h = std::f64::consts::FRAC_1_SQRT_2;
    write(
        &d.join("images.txt"),
        format!("1 {h} 0 {h} 0 0 0 5 7 a.png\n"),
    );
    let cams = colmap::read_model(&d.join("cameras.txt"), &d.join("images.txt"), d).unwrap();
    let r = cams[0].rotation;
    let want = DMat3::from_cols(DVec3::new(0.0, 0.0, -1.0), DVec3::Y, DVec3::X);
    assert!(
        (r - want).to_cols_array().iter().all(|v| v.abs() < 1e-12),
        "{r:?}"
    );
}

#[test]
fn nerf_hand_computed_projection() {
    let dir = util::tmp();
    let d = dir.path();
    // Camera at (0, 0, 5), identity rotation: looks down −Z at the origin, +Y up.
    write(
        &d.join("transforms.json"),
        r#"{"fl_x": 300, "fl_y": 310, "cx": 100.5, "cy": 80.0, "w": 200, "h": 160,
           "frames": [{"file_path": "./img/a", "transform_matrix":
             [[1,0,0,0],[0,1,0,0],[0,0,1,5],[0,0,0,1]]}]}"#,
    );
    write(&d.join("img/a.png"), []);
    let cams = nerf::read_file(&d.join("transforms.json")).unwrap();
    assert_eq!(cams[0].image_path, d.join("./img/a.png"));
    let p = cams[0].project(DVec3::new(0.1, 0.2, 0.0)).unwrap();
    // +X right, +Y up: the point lands right of and above the centre.
    assert!(
        (p - DVec2::new(100.5 + 300.0 * 0.02, 80.0 - 310.0 * 0.04)).length() < 1e-9,
        "{p:?}"
    );
    assert!(
        cams[0].project(DVec3::new(0.0, 0.0, 6.0)).is_none(),
        "behind the camera"
    );
    // camera_angle_x gives fx = w / 2 / tan(angle / 2).
    write(
        &d.join("t2.json"),
        r#"{"camera_angle_x": 1.0, "w": 200, "h": 100, "frames": [{"file_path": "img/a.png",
           "transform_matrix": [[1,0,0,0],[0,1,0,0],[0,0,1,5],[0,0,0,1]]}]}"#,
    );
    let cams = nerf::read_file(&d.join("t2.json")).unwrap();
    assert!((cams[0].fx - 100.0 / 0.5f64.tan()).abs() < 1e-9);
    assert_eq!((cams[0].cx, cams[0].cy), (100.0, 50.0));
}

#[test]
fn outside_capture_vertices_land_inside_its_masks() {
    let Some(dir) = util::shared_capture("teapot") else {
        return;
    };
    let cap = Capture::open(&dir).expect("teapot capture opens");
    assert_eq!(
        (cap.mesh.positions.len(), cap.mesh.triangles.len()),
        (529, 992)
    );
    assert_eq!(cap.mesh.edge_table().boundary_count(), 64);
    assert_eq!((cap.train.len(), cap.test.len()), (200, 20));
    let (mut inside, mut total) = (0usize, 0usize);
    for cam in cap
        .train
        .iter()
        .step_by(20)
        .chain(cap.test.iter().step_by(5))
    {
        let img = cam.load_image().unwrap();
        assert!(img.has_alpha);
        for p in &cap.mesh.positions {
            let Some(px) = cam.project(p.as_dvec3()) else {
                continue;
            };
            total += 1;
            // Within one pixel of a covered pixel.
            let hit = (-1..=1).any(|dy| {
                (-1..=1).any(|dx| {
                    let (x, y) = (px.x.floor() as i64 + dx, px.y.floor() as i64 + dy);
                    x >= 0
                        && y >= 0
                        && x < img.width as i64
                        && y < img.height as i64
                        && img.get(x as u32, y as u32)[3] > 0.0
                })
            });
            inside += hit as usize;
        }
    }
    let share = inside as f64 / total as f64;
    assert!(
        share > 0.995,
        "only {:.4} of projected vertices fall on the masks",
        share
    );
}
