//! NeRF/Blender camera files: `transforms_train.json` and `transforms_test.json`
//! (or one `transforms.json`, split by [`HOLDOUT_EVERY`](super::HOLDOUT_EVERY)).
//!
//! Intrinsics come from `camera_angle_x` (and optionally `camera_angle_y`), or
//! `fl_x`/`fl_y`/`cx`/`cy`/`w`/`h`, at the top level or per frame. Each frame has
//! a `file_path` (extension optional) and a 4×4 camera-to-world
//! `transform_matrix`; the camera looks down −Z with +Y up and +X right.

use super::{CaptureError, Result};
use crate::model::{Camera, Distortion};
use glam::{DMat4, DVec4};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Intrinsics fields, allowed at the top level and per frame.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
pub struct Intrinsics {
    /// Horizontal field of view, radians.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_angle_x: Option<f64>,
    /// Vertical field of view, radians.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_angle_y: Option<f64>,
    /// Focal length x, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fl_x: Option<f64>,
    /// Focal length y, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fl_y: Option<f64>,
    /// Principal point x, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cx: Option<f64>,
    /// Principal point y, pixels.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cy: Option<f64>,
    /// Image width.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub w: Option<f64>,
    /// Image height.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub h: Option<f64>,
    /// Camera model name (nerfstudio): only pinhole models are accepted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera_model: Option<String>,
    /// OpenCV distortion coefficients (nerfstudio's `OPENCV` model): the
    /// photos are undistorted on load. `k4` belongs to the fisheye model
    /// only, which is refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[allow(missing_docs)]
    pub k2: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[allow(missing_docs)]
    pub k3: Option<f64>,
    #[serde(default, skip_serializing)]
    #[allow(missing_docs)]
    pub k4: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[allow(missing_docs)]
    pub p1: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[allow(missing_docs)]
    pub p2: Option<f64>,
}

impl Intrinsics {
    fn overlay(&self, base: &Intrinsics) -> Intrinsics {
        macro_rules! pick {
            ($($f:ident),*) => { Intrinsics { $($f: self.$f.clone().or(base.$f.clone())),* } };
        }
        pick!(
            camera_angle_x,
            camera_angle_y,
            fl_x,
            fl_y,
            cx,
            cy,
            w,
            h,
            camera_model,
            k1,
            k2,
            k3,
            k4,
            p1,
            p2
        )
    }
}

/// One frame.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct Frame {
    /// The photo, relative to the JSON file, with or without extension.
    pub file_path: String,
    /// Camera-to-world, row-major.
    pub transform_matrix: [[f64; 4]; 4],
    /// Per-frame intrinsics override the top-level ones.
    #[serde(flatten)]
    pub intrinsics: Intrinsics,
}

/// A whole `transforms*.json`.
#[derive(Debug, Clone, Deserialize, Serialize)]
pub struct Transforms {
    /// Shared intrinsics.
    #[serde(flatten)]
    pub intrinsics: Intrinsics,
    /// The frames.
    pub frames: Vec<Frame>,
}

const EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "exr", "PNG", "JPG"];

/// Reads the cameras of a NeRF-layout folder; `Ok(None)` when it has no transforms files.
pub fn read_dir(dir: &Path) -> Result<Option<(Vec<Camera>, Vec<Camera>)>> {
    let train = dir.join("transforms_train.json");
    if train.is_file() {
        let train = read_file(&train)?;
        let test_path = dir.join("transforms_test.json");
        let test = if test_path.is_file() {
            read_file(&test_path)?
        } else {
            Vec::new()
        };
        return Ok(Some((train, test)));
    }
    let single = dir.join("transforms.json");
    if single.is_file() {
        let mut cams = read_file(&single)?;
        cams.sort_by(|a, b| a.image_path.cmp(&b.image_path));
        return Ok(Some(super::split::holdout_split(cams)));
    }
    Ok(None)
}

/// Reads one `transforms*.json`.
pub fn read_file(path: &Path) -> Result<Vec<Camera>> {
    let text = std::fs::read_to_string(path).map_err(|e| CaptureError::io(path, e))?;
    let tf: Transforms = serde_json::from_str(&text).map_err(|e| {
        CaptureError::parse(path, e.line(), format!("malformed transforms JSON: {e}"))
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut cams = Vec::with_capacity(tf.frames.len());
    for (i, frame) in tf.frames.iter().enumerate() {
        let ctx = |msg: String| {
            CaptureError::parse(path, 0, format!("frame {i} ({}): {msg}", frame.file_path))
        };
        let image_path = resolve_image(base, &frame.file_path).ok_or_else(|| CaptureError::Io {
            path: base.join(&frame.file_path),
            source: std::io::Error::new(
                std::io::ErrorKind::NotFound,
                format!(
                    "image of frame {i} in {} not found (tried extensions {EXTENSIONS:?})",
                    path.display()
                ),
            ),
        })?;
        let k = frame.intrinsics.overlay(&tf.intrinsics);
        let distortion = check_lens(path, &k)?;
        let (w, h) = match (k.w, k.h) {
            (Some(w), Some(h)) => (w, h),
            _ => {
                let (w, h) = ::image::image_dimensions(&image_path).map_err(|source| {
                    CaptureError::Image {
                        path: image_path.clone(),
                        source,
                    }
                })?;
                (w as f64, h as f64)
            }
        };
        if !(w >= 1.0 && h >= 1.0 && w <= 1e6 && h <= 1e6) {
            return Err(ctx(format!("bad image size {w}x{h}")));
        }
        let fx = match (k.fl_x, k.camera_angle_x) {
            (Some(f), _) => f,
            (None, Some(a)) => 0.5 * w / (0.5 * a).tan(),
            (None, None) => {
                return Err(ctx("no focal length: needs camera_angle_x or fl_x".into()));
            }
        };
        let fy = match (k.fl_y, k.camera_angle_y) {
            (Some(f), _) => f,
            (None, Some(a)) => 0.5 * h / (0.5 * a).tan(),
            (None, None) => fx,
        };
        if !(fx.is_finite() && fy.is_finite() && fx > 0.0 && fy > 0.0) {
            return Err(ctx(format!(
                "focal length must be positive and finite, got {fx}, {fy}"
            )));
        }
        let m = frame.transform_matrix;
        if m.iter().flatten().any(|v| !v.is_finite()) {
            return Err(ctx("transform_matrix has a non-finite entry".into()));
        }
        let c2w = DMat4::from_cols(
            DVec4::new(m[0][0], m[1][0], m[2][0], m[3][0]),
            DVec4::new(m[0][1], m[1][1], m[2][1], m[3][1]),
            DVec4::new(m[0][2], m[1][2], m[2][2], m[3][2]),
            DVec4::new(m[0][3], m[1][3], m[2][3], m[3][3]),
        );
        let r = glam::DMat3::from_mat4(c2w);
        // Blender exports may carry scale; a rotation is needed for a pinhole camera.
        let ortho = (r.transpose() * r - glam::DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .map(|v| v.abs())
            .fold(0.0, f64::max);
        if ortho > 1e-3 || r.determinant() < 0.0 {
            return Err(ctx("transform_matrix's 3x3 part is not a rotation".into()));
        }
        let name = Path::new(&frame.file_path)
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| format!("frame_{i}"));
        cams.push(Camera::from_nerf_c2w(
            name,
            image_path,
            c2w,
            w.round() as u32,
            h.round() as u32,
            fx,
            fy,
            k.cx.unwrap_or(0.5 * w),
            k.cy.unwrap_or(0.5 * h),
        ));
        if let Some(c) = cams.last_mut() {
            c.distortion = distortion;
        }
    }
    Ok(cams)
}

/// The lens model's distortion (None for a pinhole), or why it is refused.
fn check_lens(path: &Path, k: &Intrinsics) -> Result<Option<Distortion>> {
    let refuse = |msg: String| {
        Err(CaptureError::UnsupportedCamera {
            path: path.to_path_buf(),
            msg,
        })
    };
    if let Some(model) = &k.camera_model
        && !matches!(
            model.as_str(),
            "PINHOLE" | "SIMPLE_PINHOLE" | "OPENCV" | "pinhole" | "perspective"
        )
    {
        return refuse(format!(
            "camera_model {model:?}: only pinhole and OPENCV (radial-tangential) cameras are supported; undistort fisheye and other images first"
        ));
    }
    if let Some(v) = k.k4.filter(|&v| v != 0.0) {
        return refuse(format!(
            "k4 = {v} belongs to the fisheye model, which is not supported: undistort the images first"
        ));
    }
    let coeffs = [k.k1, k.k2, k.k3, k.p1, k.p2];
    if let Some(v) = coeffs.iter().flatten().find(|v| !v.is_finite()) {
        return refuse(format!("a distortion coefficient is not finite ({v})"));
    }
    let d = Distortion {
        k1: k.k1.unwrap_or(0.0),
        k2: k.k2.unwrap_or(0.0),
        k3: k.k3.unwrap_or(0.0),
        p1: k.p1.unwrap_or(0.0),
        p2: k.p2.unwrap_or(0.0),
    };
    Ok((!d.is_zero()).then_some(d))
}

fn resolve_image(base: &Path, file_path: &str) -> Option<PathBuf> {
    let p = base.join(file_path);
    if p.is_file() {
        return Some(p);
    }
    EXTENSIONS.iter().find_map(|ext| {
        let mut s = p.clone().into_os_string();
        s.push(".");
        s.push(ext);
        let q = PathBuf::from(s);
        q.is_file().then_some(q)
    })
}

/// Serialises cameras as a `transforms*.json` whose `file_path`s are relative
/// to `base` and carry no extension (the Blender convention).
pub fn to_json(cameras: &[Camera], base: &Path) -> String {
    let first = cameras.first();
    let same = |a: &Camera, b: &Camera| {
        (a.width, a.height, a.fx, a.fy, a.cx, a.cy, a.distortion)
            == (b.width, b.height, b.fx, b.fy, b.cx, b.cy, b.distortion)
    };
    let lens = |c: &Camera, k: Intrinsics| match c.distortion {
        Some(d) => Intrinsics {
            camera_model: Some("OPENCV".into()),
            k1: Some(d.k1),
            k2: Some(d.k2),
            k3: Some(d.k3),
            p1: Some(d.p1),
            p2: Some(d.p2),
            ..k
        },
        None => k,
    };
    let frames = cameras
        .iter()
        .map(|c| {
            // Frames whose intrinsics differ from the first carry their own.
            let intrinsics = match first {
                Some(f) if !same(f, c) => lens(
                    c,
                    Intrinsics {
                        fl_x: Some(c.fx),
                        fl_y: Some(c.fy),
                        cx: Some(c.cx),
                        cy: Some(c.cy),
                        w: Some(c.width as f64),
                        h: Some(c.height as f64),
                        ..Default::default()
                    },
                ),
                _ => Intrinsics::default(),
            };
            let m = c.nerf_c2w();
            let rel = c.image_path.strip_prefix(base).unwrap_or(&c.image_path);
            let rel = rel.with_extension("");
            Frame {
                file_path: rel.to_string_lossy().replace('\\', "/"),
                transform_matrix: std::array::from_fn(|r| std::array::from_fn(|col| m.col(col)[r])),
                intrinsics,
            }
        })
        .collect();
    let top = Intrinsics {
        camera_angle_x: first.map(|c| c.fov_x()),
        fl_x: first.map(|c| c.fx),
        fl_y: first.map(|c| c.fy),
        cx: first.map(|c| c.cx),
        cy: first.map(|c| c.cy),
        w: first.map(|c| c.width as f64),
        h: first.map(|c| c.height as f64),
        ..Default::default()
    };
    let tf = Transforms {
        intrinsics: match first {
            Some(f) => lens(f, top),
            None => top,
        },
        frames,
    };
    let mut s = serde_json::to_string_pretty(&tf).unwrap_or_default();
    s.push('\n');
    s
}
