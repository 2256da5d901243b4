//! Mesh and image readers: OBJ and PLY (ASCII, binary little-endian) give the
//! same mesh; polygons are fan-triangulated; normals from the file or
//! area-weighted; 8/16-bit PNG, JPEG and EXR decode to linear colour.

use crate::util::{self, write};
use glam::Vec3;
use lfm::capture::{LinearImage, Mesh, srgb_to_linear};

/// A unit cube as quads, written by hand, CCW from outside.
const CUBE_POS: [[f32; 3]; 8] = [
    [0.0, 0.0, 0.0],
    [1.0, 0.0, 0.0],
    [1.0, 1.0, 0.0],
    [0.0, 1.0, 0.0],
    [0.0, 0.0, 1.0],
    [1.0, 0.0, 1.0],
    [1.0, 1.0, 1.0],
    [0.0, 1.0, 1.0],
];
const CUBE_QUADS: [[u32; 4]; 6] = [
    [0, 3, 2, 1],
    [4, 5, 6, 7],
    [0, 1, 5, 4],
    [2, 3, 7, 6],
    [1, 2, 6, 5],
    [0, 4, 7, 3],
];

fn cube_obj() -> String {
    let mut s = String::from("# cube\no cube\n");
    for p in CUBE_POS {
        s += &format!("v {} {} {}\n", p[0], p[1], p[2]);
    }
    s += "vt 0 0\n";
    for (i, q) in CUBE_QUADS.iter().enumerate() {
        // Mix the index forms OBJ allows, and negative indices.
        let f = |v: u32| match i % 3 {
            0 => format!("{}", v + 1),
            1 => format!("{}/1", v + 1),
            _ => format!("{}", v as i64 - 8),
        };
        s += &format!("f {} {} {} {}\n", f(q[0]), f(q[1]), f(q[2]), f(q[3]));
    }
    s
}

fn cube_ply_ascii() -> String {
    let mut s = String::from(
        "ply\nformat ascii 1.0\ncomment a cube\nelement vertex 8\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nelement face 6\nproperty list uchar int vertex_indices\nend_header\n",
    );
    for p in CUBE_POS {
        s += &format!("{} {} {} 255\n", p[0], p[1], p[2]);
    }
    for q in CUBE_QUADS {
        s += &format!("4 {} {} {} {}\n", q[0], q[1], q[2], q[3]);
    }
    s
}

fn cube_ply_binary() -> Vec<u8> {
    let mut b = b"ply\r\nformat binary_little_endian 1.0\r\nelement vertex 8\r\nproperty double x\r\nproperty double y\r\nproperty double z\r\nelement face 6\r\nproperty list uchar uint vertex_index\r\nproperty float quality\r\nelement extra 1\r\nproperty short s\r\nend_header\r\n".to_vec();
    for p in CUBE_POS {
        for c in p {
            b.extend((c as f64).to_le_bytes());
        }
    }
    for q in CUBE_QUADS {
        b.push(4);
        for v in q {
            b.extend(v.to_le_bytes());
        }
        b.extend(0.5f32.to_le_bytes());
    }
    b.extend(7i16.to_le_bytes());
    b
}

pub(crate) fn cube_files(dir: &std::path::Path) -> [std::path::PathBuf; 3] {
    let files = [
        dir.join("cube.obj"),
        dir.join("cube_ascii.ply"),
        dir.join("cube_bin.ply"),
    ];
    write(&files[0], cube_obj());
    write(&files[1], cube_ply_ascii());
    write(&files[2], cube_ply_binary());
    files
}

#[test]
fn obj_and_ply_give_the_same_cube() {
    let dir = util::tmp();
    let meshes: Vec<Mesh> = cube_files(dir.path())
        .iter()
        .map(|p| Mesh::read(p).unwrap())
        .collect();
    for m in &meshes {
        assert_eq!(m.positions.len(), 8);
        assert_eq!(m.triangles.len(), 12, "quads are fan-triangulated");
        assert_eq!(m.edge_table().boundary_count(), 0);
        // Area-weighted over incident triangles: corner 6 is in both halves
        // of the top and x=1 quads but in one half of the y=1 quad.
        let n = m.normals[6];
        assert!(
            (n - Vec3::new(1.0, 0.5, 1.0).normalize()).length() < 1e-6,
            "{n:?}"
        );
        let n0 = m.normals[0];
        assert!((n0 + Vec3::ONE.normalize()).length() < 1e-6, "{n0:?}");
    }
    assert_eq!(meshes[0], meshes[1]);
    assert_eq!(meshes[0], meshes[2]);
    // Fan order: quad (a b c d) -> (a b c), (a c d).
    assert_eq!(meshes[0].triangles[0], [0, 3, 2]);
    assert_eq!(meshes[0].triangles[1], [0, 2, 1]);
}

#[test]
fn area_weighting_favours_the_larger_face() {
    // Vertex 0 is shared by a large triangle in z=0 and a small one in x=0.
    let dir = util::tmp();
    let p = dir.path().join("w.obj");
    write(
        &p,
        "v 0 0 0\nv 4 0 0\nv 0 4 0\nv 0 0 1\nv 0 -1 0\nf 1 2 3\nf 1 4 5\n",
    );
    let m = Mesh::read(&p).unwrap();
    // Cross products: (4,0,0)x(0,4,0) = (0,0,16) and (0,0,1)x(0,-1,0) = (1,0,0).
    let want = (Vec3::new(0.0, 0.0, 16.0) + Vec3::new(1.0, 0.0, 0.0)).normalize();
    assert!((m.normals[0] - want).length() < 1e-6, "{:?}", m.normals[0]);
}

#[test]
fn normals_from_the_file_are_kept() {
    let dir = util::tmp();
    let p = dir.path().join("n.obj");
    write(
        &p,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 2\nvn 0 1 1\nvn 1 0 0\nf 1//1 2//2 3//3\n",
    );
    let m = Mesh::read(&p).unwrap();
    assert_eq!(m.normals[0], Vec3::Z);
    assert!((m.normals[1] - Vec3::new(0.0, 1.0, 1.0).normalize()).length() < 1e-7);
    assert_eq!(m.normals[2], Vec3::X);
    // A mesh written by lfm reads back identically.
    let q = dir.path().join("back.obj");
    write(&q, lfm::capture::write_obj(&m));
    let back = Mesh::read(&q).unwrap();
    assert_eq!(
        (back.positions.clone(), back.triangles.clone()),
        (m.positions.clone(), m.triangles.clone())
    );
    for (a, b) in back.normals.iter().zip(&m.normals) {
        assert!((*a - *b).length() < 1e-6, "{a:?} vs {b:?}");
    }
}

fn png_of(img: image::DynamicImage) -> Vec<u8> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn images_decode_to_linear_colour() {
    let dir = util::tmp();
    let d = dir.path();
    // 8-bit RGBA: sRGB 128 -> 0.2158605 linear, alpha kept.
    let rgba8 = image::RgbaImage::from_pixel(3, 2, image::Rgba([128, 0, 255, 64]));
    write(&d.join("a.png"), png_of(rgba8.into()));
    let img = LinearImage::read(&d.join("a.png")).unwrap();
    assert!(img.has_alpha);
    let p = img.get(2, 1);
    assert!((p[0] - 0.215_860_5).abs() < 1e-6 && p[1] == 0.0 && (p[2] - 1.0).abs() < 1e-7);
    assert!((p[3] - 64.0 / 255.0).abs() < 1e-7);
    // 16-bit RGB: 32768/65535 decoded through the sRGB curve; no alpha means opaque.
    let rgb16 =
        image::ImageBuffer::<image::Rgb<u16>, _>::from_pixel(2, 2, image::Rgb([32768, 65535, 0]));
    write(
        &d.join("b.png"),
        png_of(image::DynamicImage::ImageRgb16(rgb16)),
    );
    let img = LinearImage::read(&d.join("b.png")).unwrap();
    assert!(!img.has_alpha);
    let p = img.get(0, 0);
    assert!(
        (p[0] - srgb_to_linear(32768.0 / 65535.0)).abs() < 1e-6,
        "{p:?}"
    );
    assert_eq!(p[3], 1.0);
    // 8-bit grey.
    write(
        &d.join("g.png"),
        png_of(image::GrayImage::from_pixel(1, 1, image::Luma([188])).into()),
    );
    let p = LinearImage::read(&d.join("g.png")).unwrap().get(0, 0);
    assert!((p[0] - srgb_to_linear(188.0 / 255.0)).abs() < 1e-6 && p[0] == p[2]);
    // JPEG (lossy): a flat grey stays within a couple of code values.
    let mut jpg = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageRgb8(image::RgbImage::from_pixel(
        16,
        16,
        image::Rgb([100, 100, 100]),
    ))
    .write_to(&mut jpg, image::ImageFormat::Jpeg)
    .unwrap();
    write(&d.join("c.jpg"), jpg.into_inner());
    let p = LinearImage::read(&d.join("c.jpg")).unwrap().get(8, 8);
    assert!(
        (p[1] - srgb_to_linear(100.0 / 255.0)).abs() < 0.005,
        "{p:?}"
    );
    // EXR is linear already: values above 1 survive.
    let exr = image::Rgba32FImage::from_pixel(2, 2, image::Rgba([2.5, 0.25, 0.0, 0.5]));
    let mut e = std::io::Cursor::new(Vec::new());
    image::DynamicImage::ImageRgba32F(exr)
        .write_to(&mut e, image::ImageFormat::OpenExr)
        .unwrap();
    write(&d.join("h.exr"), e.into_inner());
    let img = LinearImage::read(&d.join("h.exr")).unwrap();
    assert!(img.has_alpha);
    assert_eq!(img.get(1, 1), [2.5, 0.25, 0.0, 0.5]);
}

#[test]
fn srgb_round_trips() {
    for i in 0..=255u32 {
        let v = i as f32 / 255.0;
        assert!((lfm::capture::linear_to_srgb(srgb_to_linear(v)) - v).abs() < 1e-5);
    }
}

/// Cameras with OpenCV lenses, written by our writers and read back.
fn lens_cameras(root: &std::path::Path) -> Vec<lfm::model::Camera> {
    let lenses = [
        lfm::model::Distortion {
            k1: 0.12,
            k2: -0.05,
            k3: 0.0,
            p1: 0.001,
            p2: -0.0007,
        },
        lfm::model::Distortion {
            k1: -0.08,
            k2: 0.01,
            k3: 0.003,
            p1: 0.0,
            p2: 0.0004,
        },
    ];
    (0..4)
        .map(|i| {
            let mut c = lfm::model::Camera::look_at(
                format!("r_{i:03}"),
                root.join(format!("r_{i:03}.png")),
                glam::DVec3::new(3.0 * (i as f64).cos(), 3.0 * (i as f64).sin(), 1.0),
                glam::DVec3::ZERO,
                glam::DVec3::Z,
                0.8,
                64,
                48,
            );
            c.distortion = Some(lenses[i % 2]);
            c
        })
        .collect()
}

fn same_cameras(a: &[lfm::model::Camera], b: &[lfm::model::Camera]) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        let (dx, dy) = (x.distortion.unwrap(), y.distortion.expect("lens read back"));
        let pairs = [
            (x.fx, y.fx),
            (x.fy, y.fy),
            (x.cx, y.cx),
            (x.cy, y.cy),
            (dx.k1, dy.k1),
            (dx.k2, dy.k2),
            (dx.k3, dy.k3),
            (dx.p1, dy.p1),
            (dx.p2, dy.p2),
        ];
        for (p, q) in pairs {
            assert!((p - q).abs() <= 1e-6, "{p} vs {q}");
        }
        assert!((x.center() - y.center()).length() <= 1e-6);
        let r = x.rotation - y.rotation;
        assert!(r.to_cols_array().iter().all(|v| v.abs() <= 1e-6));
    }
}

#[test]
fn opencv_lenses_round_trip_through_nerfstudio_keys() {
    let dir = util::tmp();
    let cams = lens_cameras(dir.path());
    for c in &cams {
        std::fs::write(&c.image_path, b"").unwrap();
    }
    let json = lfm::capture::nerf::to_json(&cams, dir.path());
    assert!(json.contains("\"camera_model\": \"OPENCV\"") && json.contains("\"k1\""));
    let path = dir.path().join("transforms_train.json");
    std::fs::write(&path, json).unwrap();
    same_cameras(&cams, &lfm::capture::nerf::read_file(&path).unwrap());
}

#[test]
fn opencv_lenses_round_trip_through_colmap_text() {
    let dir = util::tmp();
    let cams = lens_cameras(dir.path());
    for c in &cams {
        std::fs::write(&c.image_path, b"").unwrap();
    }
    let (ct, it) = lfm::capture::colmap::to_text(&cams, dir.path());
    // k3 = 0 is OPENCV; a k3 needs FULL_OPENCV with its denominator 1.
    assert!(
        ct.contains(" OPENCV ") && ct.contains(" FULL_OPENCV "),
        "{ct}"
    );
    std::fs::write(dir.path().join("cameras.txt"), ct).unwrap();
    std::fs::write(dir.path().join("images.txt"), it).unwrap();
    let back = lfm::capture::colmap::read_model(
        &dir.path().join("cameras.txt"),
        &dir.path().join("images.txt"),
        dir.path(),
    )
    .unwrap();
    same_cameras(&cams, &back);
}

#[test]
fn colmap_radial_models_read_as_their_opencv_equivalents() {
    let dir = util::tmp();
    std::fs::write(dir.path().join("a.png"), b"").unwrap();
    std::fs::write(dir.path().join("images.txt"), "1 1 0 0 0 0 0 5 1 a.png\n\n").unwrap();
    for (line, want) in [
        ("1 SIMPLE_RADIAL 64 48 50 32 24 0.07\n", [0.07, 0.0]),
        ("1 RADIAL 64 48 50 32 24 0.07 -0.02\n", [0.07, -0.02]),
    ] {
        std::fs::write(dir.path().join("cameras.txt"), line).unwrap();
        let cams = lfm::capture::colmap::read_model(
            &dir.path().join("cameras.txt"),
            &dir.path().join("images.txt"),
            dir.path(),
        )
        .unwrap();
        let d = cams[0].distortion.unwrap();
        assert_eq!(
            [d.k1, d.k2, d.k3, d.p1, d.p2],
            [want[0], want[1], 0.0, 0.0, 0.0]
        );
        assert_eq!((cams[0].fx, cams[0].fy), (50.0, 50.0));
    }
}

#[test]
fn a_lens_undoes_what_it_does() {
    let d = lfm::model::Distortion {
        k1: 0.12,
        k2: -0.05,
        k3: 0.01,
        p1: 0.001,
        p2: -0.002,
    };
    for i in 0..50 {
        let (x, y) = ((i as f64 * 0.37).sin() * 0.6, (i as f64 * 0.71).cos() * 0.5);
        let (xd, yd) = d.distort(x, y);
        let (xu, yu) = d.undistort(xd, yd);
        assert!((xu - x).abs() < 1e-10 && (yu - y).abs() < 1e-10, "{x} {y}");
    }
}

/// A photo retaken through a lens and undistorted on load is the photo
/// again, to the two resamplings' error, where the lens keeps it in frame.
#[test]
fn an_undistorted_photo_matches_the_pinhole_one() {
    let cam = lfm::model::Camera::look_at(
        "c".into(),
        "c.png".into(),
        glam::DVec3::new(0.0, -3.0, 0.0),
        glam::DVec3::ZERO,
        glam::DVec3::Z,
        0.8,
        96,
        80,
    );
    let d = lfm::model::Distortion {
        k1: 0.12,
        k2: -0.05,
        k3: 0.0,
        p1: 0.001,
        p2: -0.001,
    };
    // A smooth pattern with a mask.
    let pixels: Vec<[f32; 4]> = (0..96 * 80)
        .map(|i| {
            let (x, y) = ((i % 96) as f32, (i / 96) as f32);
            let v = 0.5 + 0.3 * (x * 0.21).sin() * (y * 0.17).cos();
            [v, 0.8 - 0.5 * v, 0.3, 1.0]
        })
        .collect();
    let img = lfm::capture::LinearImage {
        width: 96,
        height: 80,
        pixels,
        has_alpha: true,
    };
    let through = lfm::capture::distort(&cam, &d, &img);
    let back = lfm::capture::undistort(&cam, &d, &through);
    let (mut worst, mut n) = (0f32, 0);
    for y in 8..72 {
        for x in 8..88 {
            let (a, b) = (img.pixels[y * 96 + x], back.pixels[y * 96 + x]);
            for k in 0..3 {
                worst = worst.max((a[k] - b[k]).abs());
            }
            n += 1;
        }
    }
    assert!(n > 4000 && worst < 0.01, "worst {worst}");
    // The lens moved the corners by pixels: the retaken photo differs.
    let moved = (0..96 * 80)
        .filter(|&i| (through.pixels[i][0] - img.pixels[i][0]).abs() > 0.02)
        .count();
    assert!(moved > 500, "{moved}");
}

/// Blank photos of the cameras' sizes, so that readers that take the size
/// from the photo find one.
fn blank_photos(cams: &[lfm::model::Camera]) {
    for c in cams {
        image::RgbaImage::new(c.width, c.height)
            .save(&c.image_path)
            .unwrap();
    }
}

#[test]
fn opencv_lenses_round_trip_through_metashape_xml() {
    let dir = util::tmp();
    let cams = lens_cameras(dir.path());
    blank_photos(&cams);
    let xml = lfm::capture::metashape::to_xml(&cams, dir.path());
    // Metashape's P1 is OpenCV's p2: the writer swaps them.
    assert!(
        xml.contains("<p1>-0.0007</p1>") && xml.contains("<p2>0.001</p2>"),
        "{xml}"
    );
    let path = dir.path().join("cameras.xml");
    std::fs::write(&path, xml).unwrap();
    same_cameras(
        &cams,
        &lfm::capture::metashape::read_file(&path, dir.path()).unwrap(),
    );
}

#[test]
fn opencv_lenses_round_trip_through_realitycapture_csv() {
    let dir = util::tmp();
    let cams = lens_cameras(dir.path());
    blank_photos(&cams);
    let csv = lfm::capture::realitycapture::to_csv(&cams, dir.path()).unwrap();
    assert!(csv.starts_with("#name,x,y,alt,heading,pitch,roll,f,px,py,k1,k2,k3,k4,t1,t2\n"));
    let path = dir.path().join("registration.csv");
    std::fs::write(&path, csv).unwrap();
    same_cameras(
        &cams,
        &lfm::capture::realitycapture::read_file(&path, dir.path()).unwrap(),
    );
    // One focal length only: fx ≠ fy is refused by name.
    let mut squeezed = cams.clone();
    squeezed[1].fx *= 1.01;
    let e = lfm::capture::realitycapture::to_csv(&squeezed, dir.path()).unwrap_err();
    assert!(e.to_string().contains("one focal length"), "{e}");
}

/// A Metashape file by hand, as Metashape writes one: a folder group, a
/// camera not aligned, the initial and adjusted calibrations, and a chunk
/// transform with a scale.
#[test]
fn metashape_reads_the_chunk_transform_and_the_adjusted_calibration() {
    let dir = util::tmp();
    let images = dir.path().join("images");
    std::fs::create_dir(&images).unwrap();
    for name in ["IMG_1.JPG", "IMG_2.JPG"] {
        image::RgbImage::new(40, 30)
            .save_with_format(images.join(name), image::ImageFormat::Png)
            .unwrap();
    }
    let xml = r#"<?xml version="1.0" encoding="UTF-8"?>
<document version="2.0.0">
  <chunk label="Chunk 1" enabled="true">
    <sensors next_id="1">
      <sensor id="0" label="cam" type="frame">
        <resolution width="40" height="30"/>
        <calibration type="frame" class="initial"><resolution width="40" height="30"/><f>10</f></calibration>
        <calibration type="frame" class="adjusted">
          <resolution width="40" height="30"/>
          <f>50</f><cx>1.5</cx><cy>-0.5</cy><b1>0.25</b1><k1>0.1</k1><p1>0.002</p1>
        </calibration>
      </sensor>
    </sensors>
    <cameras next_id="2" next_group_id="1">
      <group id="0" label="Folder" type="folder">
        <camera id="0" sensor_id="0" label="IMG_1">
          <transform>1 0 0 1 0 1 0 2 0 0 1 3 0 0 0 1</transform>
        </camera>
        <camera id="1" sensor_id="0" label="IMG_2"/>
      </group>
    </cameras>
    <transform>
      <rotation locked="false">0 -1 0 1 0 0 0 0 1</rotation>
      <translation locked="false">10 20 30</translation>
      <scale locked="false">2</scale>
    </transform>
  </chunk>
</document>
"#;
    std::fs::write(dir.path().join("cameras.xml"), xml).unwrap();
    let (train, test) = lfm::capture::metashape::read_dir(dir.path())
        .unwrap()
        .unwrap();
    // IMG_2 has no transform: left out; one camera, held out as the test view.
    assert!(train.is_empty());
    let c = &test[0];
    assert_eq!(c.name, "IMG_1");
    assert_eq!((c.width, c.height), (40, 30));
    assert_eq!((c.fx, c.fy, c.cx, c.cy), (50.25, 50.0, 21.5, 14.5));
    let d = c.distortion.unwrap();
    assert_eq!((d.k1, d.p1, d.p2), (0.1, 0.0, 0.002));
    // Centre: 2 · Rz(90°) (1, 2, 3) + (10, 20, 30) = (6, 22, 36).
    assert!((c.center() - glam::DVec3::new(6.0, 22.0, 36.0)).length() < 1e-12);
    // The camera looks down the chunk's rotated +Z, which Rz keeps.
    let forward = c.rotation.transpose() * glam::DVec3::Z;
    assert!((forward - glam::DVec3::Z).length() < 1e-12);
    let right = c.rotation.transpose() * glam::DVec3::X;
    assert!((right - glam::DVec3::Y).length() < 1e-12, "{right}");
}

#[test]
fn metashape_and_realitycapture_refuse_what_lfm_does_not_undistort() {
    let dir = util::tmp();
    let cams = lens_cameras(dir.path());
    blank_photos(&cams);
    let xml = lfm::capture::metashape::to_xml(&cams, dir.path()).replacen(
        "<k3>0</k3>",
        "<k3>0</k3><k4>0.01</k4>",
        1,
    );
    let path = dir.path().join("cameras.xml");
    std::fs::write(&path, xml).unwrap();
    let e = lfm::capture::metashape::read_file(&path, dir.path()).unwrap_err();
    assert!(
        e.to_string().contains("k4") && e.to_string().contains("cameras.xml"),
        "{e}"
    );
    let fisheye = lfm::capture::metashape::to_xml(&cams, dir.path()).replacen(
        "type=\"frame\"",
        "type=\"fisheye\"",
        1,
    );
    std::fs::write(&path, fisheye).unwrap();
    let e = lfm::capture::metashape::read_file(&path, dir.path()).unwrap_err();
    assert!(e.to_string().contains("fisheye"), "{e}");
    std::fs::write(&path, "<document><chunk>").unwrap();
    let e = lfm::capture::metashape::read_file(&path, dir.path()).unwrap_err();
    assert!(e.to_string().contains("not XML"), "{e}");

    let csv = lfm::capture::realitycapture::to_csv(&cams, dir.path()).unwrap();
    let mut rows: Vec<String> = csv.lines().map(str::to_string).collect();
    let mut f: Vec<String> = rows[1].split(',').map(str::to_string).collect();
    f[13] = "0.02".into();
    rows[1] = f.join(",");
    let path = dir.path().join("reg.csv");
    std::fs::write(&path, rows.join("\n")).unwrap();
    let e = lfm::capture::realitycapture::read_file(&path, dir.path()).unwrap_err();
    assert!(
        e.to_string().contains("k4") && e.to_string().contains("line 2"),
        "{e}"
    );
}

/// A simulated capture rewritten in Metashape's and RealityCapture's formats
/// opens as the same cameras, with the same photos, as the original.
#[test]
fn a_capture_opens_the_same_from_metashape_and_realitycapture_files() {
    let src = util::tmp();
    let original = lfm::capture::Capture::open(&util::simulate_into(
        src.path(),
        &util::torus_scene(r#""diffuse""#, 16, 12, 7, 2),
    ))
    .unwrap();
    // Train and test photos share names (r_000, …): one folder needs new ones.
    let all: Vec<lfm::model::Camera> = (original.train.iter().map(|c| ("train", c)))
        .chain(original.test.iter().map(|c| ("test", c)))
        .map(|(split, c)| lfm::model::Camera {
            name: format!("{split}_{}", c.name),
            ..c.clone()
        })
        .collect();
    for format in ["metashape", "realitycapture"] {
        let dir = util::tmp();
        let images = dir.path().join("images");
        std::fs::create_dir(&images).unwrap();
        std::fs::copy(&original.mesh_path, dir.path().join("mesh.obj")).unwrap();
        let moved: Vec<lfm::model::Camera> = all
            .iter()
            .map(|c| {
                let to = images.join(format!("{}.png", c.name));
                std::fs::copy(&c.image_path, &to).unwrap();
                lfm::model::Camera {
                    image_path: to,
                    ..c.clone()
                }
            })
            .collect();
        if format == "metashape" {
            let xml = lfm::capture::metashape::to_xml(&moved, &images);
            std::fs::write(dir.path().join("cameras.xml"), xml).unwrap();
        } else {
            let csv = lfm::capture::realitycapture::to_csv(&moved, &images).unwrap();
            std::fs::write(dir.path().join("cameras.csv"), csv).unwrap();
        }
        let back = lfm::capture::Capture::open(dir.path()).unwrap();
        assert_eq!(
            serde_json::to_value(back.format).unwrap(),
            serde_json::json!(format)
        );
        let mut read: Vec<lfm::model::Camera> = back.cameras().cloned().collect();
        read.sort_by(|a, b| a.name.cmp(&b.name));
        let mut want = moved.clone();
        want.sort_by(|a, b| a.name.cmp(&b.name));
        assert_eq!(read.len(), want.len());
        for (x, y) in want.iter().zip(&read) {
            assert_eq!((&x.name, &x.image_path), (&y.name, &y.image_path));
            assert_eq!((x.width, x.height), (y.width, y.height));
            for (p, q) in [(x.fx, y.fx), (x.fy, y.fy), (x.cx, y.cx), (x.cy, y.cy)] {
                assert!((p - q).abs() <= 1e-6, "{format}: {p} vs {q}");
            }
            assert!((x.center() - y.center()).length() <= 1e-6);
            let r = (x.rotation - y.rotation).to_cols_array();
            assert!(r.iter().all(|v| v.abs() <= 1e-6), "{format}");
        }
    }
}
