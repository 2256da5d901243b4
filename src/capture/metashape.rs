//! Agisoft Metashape's camera XML (`cameras.xml`, from File → Export →
//! Export Cameras, "Agisoft XML"), read by the conventions nerfstudio's
//! `ns-process-data metashape` uses, with two differences that a mesh needs:
//!
//! - a `<camera>`'s `<transform>` is its camera-to-chunk matrix, row-major,
//!   camera axes as OpenCV's (+X right, +Y down, looking down +Z); the
//!   chunk's own `<transform>` (rotation, translation, scale), when present,
//!   is applied too, because Metashape exports the model in the chunk's
//!   coordinates, not its internal ones (nerfstudio drops it and recentres);
//! - the tangential terms are swapped into OpenCV's order: Metashape's P1
//!   multiplies r² + 2x², OpenCV's p2 does (Agisoft's manual, "Camera
//!   models"; nerfstudio issue 3714).
//!
//! Intrinsics come from each sensor's `<calibration>` (the adjusted one
//! where there are several): `f` in pixels, `b1` added to it for x, `cx`
//! and `cy` offsets from the image centre, `k1`–`k3`, `p1`, `p2`. A `k4` or
//! a skew `b2` that moves a corner by more than a tenth of a pixel is refused
//! by name. Cameras without a transform (not aligned) or on a sensor
//! without a calibration are left out. Photos are found by the camera's
//! `label` (with or without extension) in `images/` or the folder itself.
//! Metashape has no split: every [`HOLDOUT_EVERY`](super::HOLDOUT_EVERY)-th
//! photo by name is a test view.

use super::camera::Intrinsics;
use super::{CaptureError, Result};
use crate::model::{Camera, Distortion};
use glam::{DMat3, DQuat, DVec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// The file a capture folder holds.
pub const FILE: &str = "cameras.xml";

/// Photo extensions a label without one is matched against.
const PHOTO_EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "tif", "tiff", "exr"];

/// A skew moving no corner by more than this many pixels is dropped.
const SKEW_PIXELS: f64 = 0.1;

/// Reads `cameras.xml` in `dir`; `Ok(None)` when there is none.
pub fn read_dir(dir: &Path) -> Result<Option<(Vec<Camera>, Vec<Camera>)>> {
    let xml = dir.join(FILE);
    if !xml.is_file() {
        return Ok(None);
    }
    let mut cams = read_file(&xml, &super::split::image_root(dir))?;
    cams.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(Some(super::split::holdout_split(cams)))
}

/// Reads a Metashape camera XML; photos are resolved under `image_root`.
pub fn read_file(path: &Path, image_root: &Path) -> Result<Vec<Camera>> {
    let text = std::fs::read_to_string(path).map_err(|e| CaptureError::io(path, e))?;
    let doc = roxmltree::Document::parse(&text)
        .map_err(|e| CaptureError::parse(path, e.pos().row as usize, format!("not XML: {e}")))?;
    let line = |n: roxmltree::Node| doc.text_pos_at(n.range().start).row as usize;
    let err = |n: roxmltree::Node, msg: String| CaptureError::parse(path, line(n), msg);
    let root = doc.root_element();
    if root.tag_name().name() != "document" {
        return Err(err(
            root,
            format!(
                "the root element is <{}>, not Metashape's <document>",
                root.tag_name().name()
            ),
        ));
    }
    let chunk = child(root, "chunk").ok_or_else(|| err(root, "no <chunk>".into()))?;
    let mut sensors = HashMap::new();
    if let Some(list) = child(chunk, "sensors") {
        for s in list.children().filter(|n| n.has_tag_name("sensor")) {
            if let Some(intr) = sensor(s, path, &err)? {
                sensors.insert(s.attribute("id").unwrap_or("").to_string(), intr);
            }
        }
    }
    let to_world = chunk_transform(chunk, &err)?;
    let photos = PhotoIndex::new(image_root)?;
    let mut cams = Vec::new();
    if let Some(list) = child(chunk, "cameras") {
        // Cameras may sit in folders (`<group>`).
        for c in list.descendants().filter(|n| n.has_tag_name("camera")) {
            let Some(t) = child(c, "transform") else {
                continue;
            };
            let Some(k) = c.attribute("sensor_id").and_then(|id| sensors.get(id)) else {
                continue;
            };
            let label = c
                .attribute("label")
                .ok_or_else(|| err(c, "a <camera> has no label".into()))?;
            let m = numbers(t, 16, "a camera <transform>", &err)?;
            let rot =
                DMat3::from_cols_array(&[m[0], m[4], m[8], m[1], m[5], m[9], m[2], m[6], m[10]]);
            let centre = DVec3::new(m[3], m[7], m[11]);
            let rot = rigid(rot).ok_or_else(|| {
                err(
                    t,
                    format!("camera {label:?}: the transform's rotation is not orthonormal"),
                )
            })?;
            let (c2w, centre) = (
                to_world.0 * rot,
                to_world.0 * centre * to_world.2 + to_world.1,
            );
            let image_path = photos.find(label).ok_or_else(|| CaptureError::Io {
                path: image_root.join(label),
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("photo of camera {label:?} in {} not found", path.display()),
                ),
            })?;
            let rotation = c2w.transpose();
            cams.push(k.camera(
                stem(label).to_string(),
                image_path,
                rotation,
                -(rotation * centre),
            ));
        }
    }
    if cams.is_empty() {
        return Err(CaptureError::parse(
            path,
            0,
            "no aligned camera: none has both a <transform> and a calibrated sensor",
        ));
    }
    Ok(cams)
}

/// One `<sensor>`'s intrinsics; `None` without a calibration.
fn sensor(
    s: roxmltree::Node,
    path: &Path,
    err: &dyn Fn(roxmltree::Node, String) -> CaptureError,
) -> Result<Option<Intrinsics>> {
    let calibs: Vec<_> = s
        .children()
        .filter(|n| n.has_tag_name("calibration"))
        .collect();
    let Some(cal) = calibs
        .iter()
        .find(|n| n.attribute("class") == Some("adjusted"))
        .or(calibs.first())
        .copied()
    else {
        return Ok(None);
    };
    let id = s.attribute("id").unwrap_or("?");
    if let Some(t) = s.attribute("type").or(cal.attribute("type"))
        && t != "frame"
    {
        return Err(CaptureError::UnsupportedCamera {
            path: path.to_path_buf(),
            msg: format!(
                "line {}: sensor {id} is of type {t:?}; lfm reads frame (pinhole) sensors only",
                s.document().text_pos_at(s.range().start).row
            ),
        });
    }
    let res = child(cal, "resolution")
        .or_else(|| child(s, "resolution"))
        .ok_or_else(|| err(s, format!("sensor {id} has no <resolution>")))?;
    let dim = |name: &str| -> Result<u32> {
        res.attribute(name)
            .and_then(|v| v.parse::<u32>().ok())
            .filter(|&v| v > 0)
            .ok_or_else(|| err(res, format!("sensor {id}: bad resolution {name}")))
    };
    let (width, height) = (dim("width")?, dim("height")?);
    let value = |name: &str| -> Result<f64> {
        match child(cal, name) {
            None => Ok(0.0),
            Some(n) => n
                .text()
                .and_then(|t| t.trim().parse::<f64>().ok())
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(n, format!("sensor {id}: <{name}> is not a finite number"))),
        }
    };
    let f = value("f")?;
    if f <= 0.0 {
        return Err(err(
            cal,
            format!("sensor {id}: focal length <f> must be positive"),
        ));
    }
    let unsupported = |msg: String| CaptureError::UnsupportedCamera {
        path: path.to_path_buf(),
        msg: format!("sensor {id}: {msg}"),
    };
    if value("k4")? != 0.0 {
        return Err(unsupported(
            "a k4 (r⁸) term is not undistorted by lfm; export with k4 fixed at 0 or undistort the photos first".into(),
        ));
    }
    let skew = value("b2")?;
    if (skew * height as f64 / (2.0 * f)).abs() > SKEW_PIXELS {
        return Err(unsupported(format!(
            "a skew b2 = {skew} moves the corners by more than {SKEW_PIXELS} px; lfm's cameras have none"
        )));
    }
    let d = Distortion {
        k1: value("k1")?,
        k2: value("k2")?,
        k3: value("k3")?,
        p1: value("p2")?,
        p2: value("p1")?,
    };
    Ok(Some(Intrinsics {
        width,
        height,
        fx: f + value("b1")?,
        fy: f,
        cx: width as f64 / 2.0 + value("cx")?,
        cy: height as f64 / 2.0 + value("cy")?,
        distortion: (!d.is_zero()).then_some(d),
    }))
}

/// The chunk's internal-to-world rotation, translation and scale
/// (identity without a `<transform>`).
fn chunk_transform(
    chunk: roxmltree::Node,
    err: &dyn Fn(roxmltree::Node, String) -> CaptureError,
) -> Result<(DMat3, DVec3, f64)> {
    let Some(t) = child(chunk, "transform") else {
        return Ok((DMat3::IDENTITY, DVec3::ZERO, 1.0));
    };
    let rot = match child(t, "rotation") {
        Some(r) => {
            let m = numbers(r, 9, "the chunk's <rotation>", err)?;
            let m = DMat3::from_cols_array(&[m[0], m[3], m[6], m[1], m[4], m[7], m[2], m[5], m[8]]);
            rigid(m).ok_or_else(|| err(r, "the chunk's <rotation> is not orthonormal".into()))?
        }
        None => DMat3::IDENTITY,
    };
    let shift = match child(t, "translation") {
        Some(n) => DVec3::from_slice(&numbers(n, 3, "the chunk's <translation>", err)?),
        None => DVec3::ZERO,
    };
    let scale = match child(t, "scale") {
        Some(n) => numbers(n, 1, "the chunk's <scale>", err)?[0],
        None => 1.0,
    };
    if scale <= 0.0 {
        return Err(err(t, "the chunk's <scale> must be positive".into()));
    }
    Ok((rot, shift, scale))
}

/// A rotation that is orthonormal to 1e-6, re-orthonormalised; `None` if not.
fn rigid(m: DMat3) -> Option<DMat3> {
    let e = (m.transpose() * m - DMat3::IDENTITY).to_cols_array();
    (e.iter().all(|v| v.abs() < 1e-6) && m.determinant() > 0.0)
        .then(|| DMat3::from_quat(DQuat::from_mat3(&m).normalize()))
}

fn child<'a, 'i>(n: roxmltree::Node<'a, 'i>, name: &str) -> Option<roxmltree::Node<'a, 'i>> {
    n.children().find(|c| c.has_tag_name(name))
}

/// Exactly `count` finite numbers in an element's text.
fn numbers(
    n: roxmltree::Node,
    count: usize,
    what: &str,
    err: &dyn Fn(roxmltree::Node, String) -> CaptureError,
) -> Result<Vec<f64>> {
    let v: Option<Vec<f64>> = n
        .text()
        .unwrap_or("")
        .split_ascii_whitespace()
        .map(|s| s.parse::<f64>().ok().filter(|v| v.is_finite()))
        .collect();
    match v {
        Some(v) if v.len() == count => Ok(v),
        _ => Err(err(n, format!("{what} must hold {count} finite numbers"))),
    }
}

fn stem(label: &str) -> &str {
    let ext = Path::new(label).extension().and_then(|e| e.to_str());
    match ext {
        Some(e) if PHOTO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()) => {
            &label[..label.len() - e.len() - 1]
        }
        _ => label,
    }
}

/// The photos of a folder by name and by stem.
struct PhotoIndex {
    root: PathBuf,
    by_stem: HashMap<String, PathBuf>,
}

impl PhotoIndex {
    fn new(root: &Path) -> Result<Self> {
        let mut by_stem = HashMap::new();
        for entry in std::fs::read_dir(root).map_err(|e| CaptureError::io(root, e))? {
            let p = entry.map_err(|e| CaptureError::io(root, e))?.path();
            let Some(name) = p.file_name().and_then(|n| n.to_str()) else {
                continue;
            };
            let s = stem(name);
            if s.len() < name.len() && p.is_file() {
                by_stem.insert(s.to_string(), p.clone());
            }
        }
        Ok(PhotoIndex {
            root: root.to_path_buf(),
            by_stem,
        })
    }

    fn find(&self, label: &str) -> Option<PathBuf> {
        let direct = self.root.join(label);
        if direct.is_file() {
            return Some(direct);
        }
        self.by_stem.get(stem(label)).cloned()
    }
}

/// Writes cameras as a Metashape camera XML: one sensor per camera (its
/// adjusted calibration), the camera-to-chunk transforms, no chunk
/// transform; labels are the photos' file names relative to `image_root`.
pub fn to_xml(cameras: &[Camera], image_root: &Path) -> String {
    use std::fmt::Write as _;
    let mut s = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<document version=\"2.0.0\">\n  <chunk label=\"lfm\" enabled=\"true\">\n    <sensors next_id=\"",
    );
    let _ = writeln!(s, "{}\">", cameras.len());
    for (i, c) in cameras.iter().enumerate() {
        let d = c.distortion.unwrap_or_default();
        let _ = writeln!(
            s,
            "      <sensor id=\"{i}\" label=\"{}\" type=\"frame\">\n        <resolution width=\"{w}\" height=\"{h}\"/>\n        <calibration type=\"frame\" class=\"adjusted\">\n          <resolution width=\"{w}\" height=\"{h}\"/>\n          <f>{}</f>\n          <cx>{}</cx>\n          <cy>{}</cy>\n          <b1>{}</b1>\n          <k1>{}</k1>\n          <k2>{}</k2>\n          <k3>{}</k3>\n          <p1>{}</p1>\n          <p2>{}</p2>\n        </calibration>\n      </sensor>",
            escape(&c.name),
            c.fy,
            c.cx - c.width as f64 / 2.0,
            c.cy - c.height as f64 / 2.0,
            c.fx - c.fy,
            d.k1,
            d.k2,
            d.k3,
            d.p2,
            d.p1,
            w = c.width,
            h = c.height,
        );
    }
    let _ = writeln!(
        s,
        "    </sensors>\n    <cameras next_id=\"{}\">",
        cameras.len()
    );
    for (i, c) in cameras.iter().enumerate() {
        let r = c.rotation.transpose();
        let p = c.center();
        let rel = c
            .image_path
            .strip_prefix(image_root)
            .unwrap_or(&c.image_path);
        let m = [
            r.x_axis.x, r.y_axis.x, r.z_axis.x, p.x, r.x_axis.y, r.y_axis.y, r.z_axis.y, p.y,
            r.x_axis.z, r.y_axis.z, r.z_axis.z, p.z, 0.0, 0.0, 0.0, 1.0,
        ];
        let m: Vec<String> = m.iter().map(|v| v.to_string()).collect();
        let _ = writeln!(
            s,
            "      <camera id=\"{i}\" sensor_id=\"{i}\" label=\"{}\">\n        <transform>{}</transform>\n      </camera>",
            escape(&rel.to_string_lossy().replace('\\', "/")),
            m.join(" ")
        );
    }
    s.push_str("    </cameras>\n  </chunk>\n</document>\n");
    s
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('"', "&quot;")
}
