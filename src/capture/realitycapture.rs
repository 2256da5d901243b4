//! RealityCapture's registration export ("Internal/External camera
//! parameters", a CSV with the header `#name,x,y,alt,heading,pitch,roll,
//! f,px,py,k1,k2,k3,k4,t1,t2`), read by the conventions nerfstudio's
//! `ns-process-data realitycapture` uses (after Epic's note on
//! RealityCapture's XMP camera maths):
//!
//! - `f` is the 35 mm-equivalent focal length: pixels = f · max(w, h) / 36;
//! - `px`, `py` are the principal point's offset from the image centre in
//!   units of max(w, h);
//! - the camera-to-world rotation is Rz(−heading) · Rx(pitch) · Ry(roll)
//!   (degrees) in OpenGL's camera axes (+Y up, looking down −Z), the camera
//!   at (x, y, alt);
//! - `k1`–`k3` radial and `t1`, `t2` tangential as OpenCV's k and p; a `k4`
//!   is refused by name.
//!
//! Columns are found by name, so their order may differ. The image size is
//! read from each photo's header. The file is the one `.csv` in the folder
//! whose header names those columns; photos are looked for in `images/` or
//! the folder itself. RealityCapture has no split: every
//! [`HOLDOUT_EVERY`](super::HOLDOUT_EVERY)-th photo by name is a test view.

use super::{CaptureError, Result};
use crate::model::{Camera, Distortion};
use glam::{DMat3, DVec3};
use std::path::Path;

/// The columns the export has, in its order.
pub const COLUMNS: [&str; 16] = [
    "#name", "x", "y", "alt", "heading", "pitch", "roll", "f", "px", "py", "k1", "k2", "k3", "k4",
    "t1", "t2",
];

/// The width in millimetres that the 35 mm-equivalent focal length refers to.
const FILM_MM: f64 = 36.0;

/// OpenGL's camera axes in OpenCV's: Y and Z flipped.
const FLIP_YZ: DMat3 = DMat3::from_cols(DVec3::X, DVec3::NEG_Y, DVec3::NEG_Z);

/// Reads the registration CSV in `dir`; `Ok(None)` when there is none.
pub fn read_dir(dir: &Path) -> Result<Option<(Vec<Camera>, Vec<Camera>)>> {
    let entries = std::fs::read_dir(dir).map_err(|e| CaptureError::io(dir, e))?;
    let mut found = Vec::new();
    for entry in entries {
        let p = entry.map_err(|e| CaptureError::io(dir, e))?.path();
        let csv = p
            .extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| e.eq_ignore_ascii_case("csv"));
        if csv && p.is_file() && is_registration(&p) {
            found.push(p);
        }
    }
    found.sort();
    let Some(csv) = found.first() else {
        return Ok(None);
    };
    if found.len() > 1 {
        return Err(CaptureError::parse(
            &found[1],
            0,
            format!(
                "two RealityCapture registrations in one folder ({} too); keep one",
                csv.display()
            ),
        ));
    }
    let mut cams = read_file(csv, &super::split::image_root(dir))?;
    cams.sort_by(|a, b| a.name.cmp(&b.name));
    Ok(Some(super::split::holdout_split(cams)))
}

/// Whether a file's first line is a registration export's header.
fn is_registration(path: &Path) -> bool {
    use std::io::BufRead as _;
    let Ok(f) = std::fs::File::open(path) else {
        return false;
    };
    let mut first = String::new();
    if std::io::BufReader::new(f).read_line(&mut first).is_err() {
        return false;
    }
    let names: Vec<&str> = first.trim().split(',').map(str::trim).collect();
    ["#name", "heading", "pitch", "roll"]
        .iter()
        .all(|c| names.contains(c))
}

/// Reads a registration CSV; photos are resolved under `image_root`.
pub fn read_file(path: &Path, image_root: &Path) -> Result<Vec<Camera>> {
    let text = std::fs::read_to_string(path).map_err(|e| CaptureError::io(path, e))?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let (_, header) = lines
        .next()
        .ok_or_else(|| CaptureError::parse(path, 0, "the file is empty"))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let mut col = [0usize; COLUMNS.len()];
    for (slot, want) in col.iter_mut().zip(COLUMNS) {
        *slot = names.iter().position(|n| *n == want).ok_or_else(|| {
            CaptureError::parse(path, 1, format!("the header has no column {want:?}"))
        })?;
    }
    let mut cams = Vec::new();
    for (i, line) in lines {
        let ln = i + 1;
        let err = |msg: String| CaptureError::parse(path, ln, msg);
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() < names.len() {
            return Err(err(format!(
                "{} fields where the header names {}",
                fields.len(),
                names.len()
            )));
        }
        let num = |k: usize| -> Result<f64> {
            let s = fields[col[k]];
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| err(format!("{} is not a finite number: {s:?}", COLUMNS[k])))
        };
        let file = fields[col[0]];
        let image_path = image_root.join(file);
        if !image_path.is_file() {
            return Err(CaptureError::Io {
                path: image_path,
                source: std::io::Error::new(
                    std::io::ErrorKind::NotFound,
                    format!("photo listed in {} not found", path.display()),
                ),
            });
        }
        let (width, height) = ::image::ImageReader::open(&image_path)
            .map_err(|e| CaptureError::io(&image_path, e))?
            .with_guessed_format()
            .map_err(|e| CaptureError::io(&image_path, e))?
            .into_dimensions()
            .map_err(|source| CaptureError::Image {
                path: image_path.clone(),
                source,
            })?;
        if num(13)? != 0.0 {
            return Err(CaptureError::UnsupportedCamera {
                path: path.to_path_buf(),
                msg: format!(
                    "line {ln}: a k4 (r⁸) term is not undistorted by lfm; register with the Brown 3 model or undistort the photos first"
                ),
            });
        }
        let scale = width.max(height) as f64;
        let f = num(7)? * scale / FILM_MM;
        if f <= 0.0 {
            return Err(err("the focal length f must be positive".into()));
        }
        let c2w = euler(num(4)?, num(5)?, num(6)?) * FLIP_YZ;
        let rotation = c2w.transpose();
        let centre = DVec3::new(num(1)?, num(2)?, num(3)?);
        let d = Distortion {
            k1: num(10)?,
            k2: num(11)?,
            k3: num(12)?,
            p1: num(14)?,
            p2: num(15)?,
        };
        cams.push(Camera {
            name: Path::new(file)
                .file_stem()
                .map_or_else(|| file.to_string(), |s| s.to_string_lossy().into_owned()),
            image_path,
            width,
            height,
            fx: f,
            fy: f,
            cx: width as f64 / 2.0 + num(8)? * scale,
            cy: height as f64 / 2.0 + num(9)? * scale,
            rotation,
            translation: -(rotation * centre),
            distortion: (!d.is_zero()).then_some(d),
        });
    }
    if cams.is_empty() {
        return Err(CaptureError::parse(
            path,
            0,
            "no camera rows after the header",
        ));
    }
    Ok(cams)
}

/// Rz(−heading) · Rx(pitch) · Ry(roll), degrees.
fn euler(heading: f64, pitch: f64, roll: f64) -> DMat3 {
    DMat3::from_rotation_z((-heading).to_radians())
        * DMat3::from_rotation_x(pitch.to_radians())
        * DMat3::from_rotation_y(roll.to_radians())
}

/// Heading, pitch and roll (degrees) of a camera-to-world rotation in
/// OpenGL's camera axes: the inverse of [`euler`] (pitch in [−90°, 90°]).
fn angles(r: DMat3) -> (f64, f64, f64) {
    // Row 2 of Rz·Rx·Ry is Rx·Ry's: (−cos p sin r, sin p, cos p cos r);
    // column 1 is Rz (0, cos p, sin p): (−sin a cos p, cos a cos p, sin p).
    let at = |row: usize, col: usize| r.col(col)[row];
    let pitch = at(2, 1).clamp(-1.0, 1.0).asin();
    let roll = (-at(2, 0)).atan2(at(2, 2));
    let a = (-at(0, 1)).atan2(at(1, 1));
    (-a.to_degrees(), pitch.to_degrees(), roll.to_degrees())
}

/// Writes cameras as a registration CSV, photo names relative to
/// `image_root`. The format has one focal length and RealityCapture's
/// lens terms only: a camera with fx ≠ fy is refused.
pub fn to_csv(cameras: &[Camera], image_root: &Path) -> Result<String> {
    use std::fmt::Write as _;
    let mut s = COLUMNS.join(",");
    s.push('\n');
    for c in cameras {
        if (c.fx - c.fy).abs() > 1e-9 * c.fx.abs() {
            return Err(CaptureError::UnsupportedCamera {
                path: c.image_path.clone(),
                msg: format!(
                    "camera {:?}: fx {} ≠ fy {}; RealityCapture's CSV has one focal length",
                    c.name, c.fx, c.fy
                ),
            });
        }
        let scale = c.width.max(c.height) as f64;
        let (h, p, r) = angles(c.rotation.transpose() * FLIP_YZ);
        let pos = c.center();
        let d = c.distortion.unwrap_or_default();
        let rel = c
            .image_path
            .strip_prefix(image_root)
            .unwrap_or(&c.image_path);
        let _ = writeln!(
            s,
            "{},{},{},{},{h},{p},{r},{},{},{},{},{},{},0,{},{}",
            rel.to_string_lossy().replace('\\', "/"),
            pos.x,
            pos.y,
            pos.z,
            c.fx * FILM_MM / scale,
            (c.cx - c.width as f64 / 2.0) / scale,
            (c.cy - c.height as f64 / 2.0) / scale,
            d.k1,
            d.k2,
            d.k3,
            d.p1,
            d.p2
        );
    }
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angles_undo_euler() {
        for (h, p, r) in [
            (30.0, 10.0, -20.0),
            (-170.0, 80.0, 5.0),
            (90.0, -45.0, 179.0),
        ] {
            let (h2, p2, r2) = angles(euler(h, p, r));
            let back = euler(h2, p2, r2);
            let d = (back - euler(h, p, r)).to_cols_array();
            assert!(
                d.iter().all(|v| v.abs() < 1e-12),
                "{h} {p} {r}: {h2} {p2} {r2}"
            );
            assert!((p2 - p).abs() < 1e-9);
        }
    }
}
