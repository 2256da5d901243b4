//! COLMAP text models: `cameras.txt` (PINHOLE, SIMPLE_PINHOLE, and the
//! distorted SIMPLE_RADIAL, RADIAL and OPENCV, whose photos are undistorted
//! on load) and `images.txt` (world-to-camera quaternion and translation per
//! image).
//!
//! The model is looked for in `sparse/0/`, `sparse/` and the folder itself;
//! photos in `images/` or the folder itself. COLMAP has no split, so every
//! [`HOLDOUT_EVERY`](super::HOLDOUT_EVERY)-th image by name is a test view.

use super::camera::Intrinsics;
use super::{CaptureError, Result};
use crate::model::{Camera, Distortion};
use glam::{DMat3, DQuat, DVec3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

/// Models whose lens this crate does not undistort: named so the error can
/// say what to do.
const DISTORTED: [&str; 5] = [
    "OPENCV_FISHEYE",
    "FOV",
    "SIMPLE_RADIAL_FISHEYE",
    "RADIAL_FISHEYE",
    "THIN_PRISM_FISHEYE",
];

/// Finds and reads a COLMAP model; `Ok(None)` when the folder has none.
pub fn read_dir(dir: &Path) -> Result<Option<(Vec<Camera>, Vec<Camera>)>> {
    let Some(model) = ["sparse/0", "sparse", "."]
        .iter()
        .map(|s| dir.join(s))
        .find(|d| d.join("cameras.txt").is_file() && d.join("images.txt").is_file())
    else {
        return Ok(None);
    };
    let image_root = super::split::image_root(dir);
    let mut cams = read_model(
        &model.join("cameras.txt"),
        &model.join("images.txt"),
        &image_root,
    )?;
    cams.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(Some(super::split::holdout_split(cams)))
}

/// Reads `cameras.txt` and `images.txt`; photos are resolved under `image_root`.
pub fn read_model(cameras_txt: &Path, images_txt: &Path, image_root: &Path) -> Result<Vec<Camera>> {
    let intr = read_cameras(cameras_txt)?;
    let text = std::fs::read_to_string(images_txt).map_err(|e| CaptureError::io(images_txt, e))?;
    let lines: Vec<(usize, &str)> = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim()))
        .filter(|(_, l)| !l.starts_with('#'))
        .collect();
    let mut cams = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let (ln, line) = lines[i];
        i += 1;
        if line.is_empty() {
            continue;
        }
        let err = |msg: String| CaptureError::parse(images_txt, ln, msg);
        let tok: Vec<&str> = line.split_ascii_whitespace().collect();
        if tok.len() < 10 {
            return Err(err(format!(
                "expected IMAGE_ID QW QX QY QZ TX TY TZ CAMERA_ID NAME, found {} fields",
                tok.len()
            )));
        }
        let num = |k: usize| -> Result<f64> {
            tok[k]
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| {
                    err(format!(
                        "field {} is not a finite number: {:?}",
                        k + 1,
                        tok[k]
                    ))
                })
        };
        let q = DQuat::from_xyzw(num(2)?, num(3)?, num(4)?, num(1)?);
        if q.length() < 1e-9 {
            return Err(err("the rotation quaternion is zero".into()));
        }
        let t = DVec3::new(num(5)?, num(6)?, num(7)?);
        let cam_id: u64 = tok[8]
            .parse()
            .map_err(|_| err(format!("bad CAMERA_ID {:?}", tok[8])))?;
        let k = intr.get(&cam_id).ok_or_else(|| {
            err(format!(
                "CAMERA_ID {cam_id} is not in {}",
                cameras_txt.display()
            ))
        })?;
        let name = tok[9..].join(" ");
        // The next line lists 2-D points (possibly empty); a line with exactly
        // 10 fields is the next image instead, for files that omit it.
        if i < lines.len() && lines[i].1.split_ascii_whitespace().count() != 10 {
            i += 1;
        }
        let image_path = image_root.join(&name);
        if !image_path.is_file() {
            return Err(CaptureError::Io {
                path: image_path,
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("image listed in {} not found", images_txt.display()),
                ),
            });
        }
        cams.push(k.camera(name, image_path, DMat3::from_quat(q.normalize()), t));
    }
    Ok(cams)
}

fn read_cameras(path: &Path) -> Result<HashMap<u64, Intrinsics>> {
    let text = std::fs::read_to_string(path).map_err(|e| CaptureError::io(path, e))?;
    let mut out = HashMap::new();
    for (i, line) in text.lines().enumerate() {
        let ln = i + 1;
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let err = |msg: String| CaptureError::parse(path, ln, msg);
        let tok: Vec<&str> = line.split_ascii_whitespace().collect();
        if tok.len() < 4 {
            return Err(err("expected CAMERA_ID MODEL WIDTH HEIGHT PARAMS[]".into()));
        }
        let id: u64 = tok[0]
            .parse()
            .map_err(|_| err(format!("bad CAMERA_ID {:?}", tok[0])))?;
        let model = tok[1];
        let dim = |s: &str| -> Result<u32> {
            s.parse::<u32>()
                .ok()
                .filter(|&v| v > 0)
                .ok_or_else(|| err(format!("bad image size {s:?}")))
        };
        let (width, height) = (dim(tok[2])?, dim(tok[3])?);
        let params: Vec<f64> = tok[4..]
            .iter()
            .map(|s| s.parse::<f64>().ok().filter(|v| v.is_finite()))
            .collect::<Option<_>>()
            .ok_or_else(|| err("a camera parameter is not a finite number".into()))?;
        let need = |n: usize| -> Result<()> {
            if params.len() == n {
                Ok(())
            } else {
                Err(err(format!(
                    "{model} takes {n} parameters, found {}",
                    params.len()
                )))
            }
        };
        let radial = |k1: f64, k2: f64| Distortion {
            k1,
            k2,
            ..Default::default()
        };
        let (fx, fy, cx, cy, distortion) = match model {
            "PINHOLE" => {
                need(4)?;
                (params[0], params[1], params[2], params[3], None)
            }
            "SIMPLE_PINHOLE" => {
                need(3)?;
                (params[0], params[0], params[1], params[2], None)
            }
            "SIMPLE_RADIAL" => {
                need(4)?;
                let d = radial(params[3], 0.0);
                (params[0], params[0], params[1], params[2], Some(d))
            }
            "RADIAL" => {
                need(5)?;
                let d = radial(params[3], params[4]);
                (params[0], params[0], params[1], params[2], Some(d))
            }
            "OPENCV" => {
                need(8)?;
                let d = Distortion {
                    k1: params[4],
                    k2: params[5],
                    p1: params[6],
                    p2: params[7],
                    k3: 0.0,
                };
                (params[0], params[1], params[2], params[3], Some(d))
            }
            // The rational model; with its denominator 1 it is OPENCV with k3.
            "FULL_OPENCV" if params.len() == 12 && params[9..].iter().all(|&v| v == 0.0) => {
                let d = Distortion {
                    k1: params[4],
                    k2: params[5],
                    p1: params[6],
                    p2: params[7],
                    k3: params[8],
                };
                (params[0], params[1], params[2], params[3], Some(d))
            }
            "FULL_OPENCV" => {
                return Err(CaptureError::UnsupportedCamera {
                    path: path.to_path_buf(),
                    msg: format!(
                        "line {ln}: FULL_OPENCV with k4, k5 or k6 (the rational model) is not undistorted by lfm; undistort the images first (colmap image_undistorter)"
                    ),
                });
            }
            m if DISTORTED.contains(&m) => {
                return Err(CaptureError::UnsupportedCamera {
                    path: path.to_path_buf(),
                    msg: format!(
                        "line {ln}: camera model {m} is not undistorted by lfm (supported: PINHOLE, SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV); undistort the images first (colmap image_undistorter) to get a PINHOLE model"
                    ),
                });
            }
            m => {
                return Err(CaptureError::UnsupportedCamera {
                    path: path.to_path_buf(),
                    msg: format!(
                        "line {ln}: unknown camera model {m:?} (supported: PINHOLE, SIMPLE_PINHOLE, SIMPLE_RADIAL, RADIAL, OPENCV)"
                    ),
                });
            }
        };
        if fx <= 0.0 || fy <= 0.0 {
            return Err(err(format!(
                "focal length must be positive, got {fx}, {fy}"
            )));
        }
        out.insert(
            id,
            Intrinsics {
                distortion: distortion.filter(|d| !d.is_zero()),
                width,
                height,
                fx,
                fy,
                cx,
                cy,
            },
        );
    }
    Ok(out)
}

/// Writes cameras as COLMAP `cameras.txt` and `images.txt` text (one PINHOLE
/// camera per image, OPENCV where the lens distorts, FULL_OPENCV where it
/// also has a k3), image names relative to `image_root`.
pub fn to_text(cameras: &[Camera], image_root: &Path) -> (String, String) {
    use std::fmt::Write as _;
    let mut ct = String::from(
        "# Camera list with one line of data per camera:\n#   CAMERA_ID, MODEL, WIDTH, HEIGHT, PARAMS[]\n",
    );
    let mut it = String::from(
        "# Image list with two lines of data per image:\n#   IMAGE_ID, QW, QX, QY, QZ, TX, TY, TZ, CAMERA_ID, NAME\n#   POINTS2D[] as (X, Y, POINT3D_ID)\n",
    );
    for (i, c) in cameras.iter().enumerate() {
        let id = i + 1;
        match c.distortion {
            Some(d) if d.k3 != 0.0 => {
                let _ = writeln!(
                    ct,
                    "{id} FULL_OPENCV {} {} {} {} {} {} {} {} {} {} {} 0 0 0",
                    c.width, c.height, c.fx, c.fy, c.cx, c.cy, d.k1, d.k2, d.p1, d.p2, d.k3
                );
            }
            Some(d) => {
                let _ = writeln!(
                    ct,
                    "{id} OPENCV {} {} {} {} {} {} {} {} {} {}",
                    c.width, c.height, c.fx, c.fy, c.cx, c.cy, d.k1, d.k2, d.p1, d.p2
                );
            }
            None => {
                let _ = writeln!(
                    ct,
                    "{id} PINHOLE {} {} {} {} {} {}",
                    c.width, c.height, c.fx, c.fy, c.cx, c.cy
                );
            }
        }
        let q = DQuat::from_mat3(&c.rotation);
        let t = c.translation;
        let rel: PathBuf = c
            .image_path
            .strip_prefix(image_root)
            .unwrap_or(&c.image_path)
            .to_path_buf();
        let _ = writeln!(
            it,
            "{id} {} {} {} {} {} {} {} {id} {}\n",
            q.w,
            q.x,
            q.y,
            q.z,
            t.x,
            t.y,
            t.z,
            rel.to_string_lossy().replace('\\', "/")
        );
    }
    (ct, it)
}
