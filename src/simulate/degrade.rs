//! The simulator's flaws applied to a capture that already exists (ours or
//! another renderer's): its training photos re-exposed and made noisy in
//! linear light, its written training poses perturbed, its mesh coarsened,
//! so that a remedy can be measured on any capture. The output is a NeRF
//! capture; the test views are copied unchanged.

use super::flaws::{self, Development};
use super::run::{FlawReport, check_output, publish, stage, write_layout};
use super::scene::{Exposure, MeshError, PoseError, SensorNoise, check_flaws};
use super::{Result, SimulateError};
use crate::capture::{self, Capture, LinearImage, Photo, linear_to_srgb};
use crate::fsio::write_atomic;
use crate::model::{Camera, Distortion};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The flaws to apply; `None` leaves that part as it is.
#[derive(Debug, Clone, Default)]
pub struct Flaws {
    /// Perturb the written training poses.
    pub pose_error: Option<PoseError>,
    /// Re-expose the training photos.
    pub exposure: Option<Exposure>,
    /// Add sensor noise to the training photos.
    pub sensor_noise: Option<SensorNoise>,
    /// Write a coarser or displaced mesh.
    pub mesh_error: Option<MeshError>,
    /// Retake the training photos through a lens with this distortion, and
    /// write its coefficients with them.
    pub lens: Option<Distortion>,
}

impl Flaws {
    /// Whether every strength is in range; the message says what is not.
    pub fn check(&self) -> std::result::Result<(), String> {
        if let Some(d) = &self.lens {
            let c = [d.k1, d.k2, d.k3, d.p1, d.p2];
            if c.iter().any(|v| !v.is_finite() || v.abs() > 1.0) {
                return Err("lens: every coefficient must be finite and within ±1".into());
            }
        }
        check_flaws(
            self.pose_error.as_ref(),
            self.exposure.as_ref(),
            self.sensor_noise.as_ref(),
            self.mesh_error.as_ref(),
        )
    }
}

/// Writes `capture` with `flaws` into `out` (NeRF layout: `mesh.obj`,
/// `transforms_{train,test}.json`, `{train,test}/r_NNN.png`, and
/// `flaws.json`: what was drawn per photo); the folder appears only once
/// complete.
pub fn degrade_capture(
    capture: &Capture,
    out: &Path,
    flaws_: &Flaws,
    force: bool,
) -> Result<FlawReport> {
    let out_err = |msg: String| SimulateError::Output {
        path: out.to_path_buf(),
        msg,
    };
    check_output(out, force)?;
    let tmp = stage(out, ".lfm-degrade-")?;
    let root = tmp.path();
    let mut report = FlawReport::default();
    let placed = |cams: &[Camera], sub: &str| -> Vec<Camera> {
        cams.iter()
            .enumerate()
            .map(|(i, c)| {
                let mut c = c.clone();
                c.image_path = root.join(sub).join(format!("r_{i:03}.png"));
                c
            })
            .collect()
    };
    let train = placed(&capture.train, "train");
    let test = placed(&capture.test, "test");
    let written_train: Vec<Camera> = match &flaws_.pose_error {
        Some(p) => {
            let (cams, px) = flaws::perturb_all(&train, &capture.mesh, p);
            report.reprojection_px = px;
            cams
        }
        None => train.clone(),
    };
    let devs: Vec<Development> = (0..train.len())
        .map(|i| Development::new(flaws_.exposure.as_ref(), flaws_.sensor_noise.as_ref(), i))
        .collect();
    // A photo written anew is written undistorted, or through the new lens;
    // one copied keeps its lens.
    let rewritten: Vec<bool> = devs
        .iter()
        .map(|d| d.exposed() || d.noisy() || flaws_.lens.is_some())
        .collect();
    let written_train: Vec<Camera> = written_train
        .into_iter()
        .zip(&rewritten)
        .map(|(mut c, &new)| {
            if new {
                c.distortion = flaws_.lens.filter(|d| !d.is_zero());
            }
            c
        })
        .collect();
    if flaws_.exposure.is_some() {
        report.gains = devs.iter().map(|d| d.gain).collect();
    }
    // Photos: developed where a flaw changes them, else copied byte for byte.
    let jobs: Vec<(&Camera, &Camera, Option<&Development>)> = capture
        .train
        .iter()
        .zip(&train)
        .zip(devs.iter().zip(&rewritten))
        .map(|((from, to), (d, &new))| (from, to, new.then_some(d)))
        .chain(capture.test.iter().zip(&test).map(|(f, t)| (f, t, None)))
        .collect();
    jobs.par_iter()
        .try_for_each(|&(from, to, dev)| -> Result<()> {
            match dev {
                None => {
                    let bytes = std::fs::read(&from.image_path).map_err(|e| {
                        out_err(format!("cannot read {}: {e}", from.image_path.display()))
                    })?;
                    if is_png(&bytes) {
                        write_atomic(&to.image_path, &bytes)?;
                    } else {
                        let img = LinearImage::read(&from.image_path)?;
                        write_atomic(&to.image_path, &encode(&img, None)?)?;
                    }
                }
                Some(d) => {
                    // The photo as the capture's camera sees it (undistorted
                    // if its lens distorts), through the new lens, developed.
                    let mut img = from.load_image()?;
                    if let Some(lens) = &flaws_.lens {
                        img = capture::distort(from, lens, &img);
                    }
                    write_atomic(&to.image_path, &encode(&img, Some(d))?)?;
                }
            }
            Ok(())
        })?;
    let mesh = match &flaws_.mesh_error {
        Some(m) => {
            let d = flaws::degrade(&capture.mesh, m);
            report.mesh_triangles = Some(d.triangles.len());
            d
        }
        None => capture.mesh.clone(),
    };
    write_layout(root, &mesh, &written_train, &test)?;
    // The truth beside the flawed files, for measuring a remedy against it.
    let truth = serde_json::to_string_pretty(&report).map_err(|e| out_err(e.to_string()))?;
    write_atomic(&root.join("flaws.json"), truth.as_bytes())?;
    publish(tmp, out)?;
    Ok(report)
}

fn is_png(b: &[u8]) -> bool {
    b.starts_with(b"\x89PNG\r\n\x1a\n")
}

/// An 8-bit sRGB RGBA PNG of `img`, developed by `dev` (alpha kept).
fn encode(img: &LinearImage, dev: Option<&Development>) -> Result<Vec<u8>> {
    let (w, h) = (img.width as usize, img.height as usize);
    let mut rgba = vec![0u8; w * h * 4];
    for (i, (px, out)) in img.pixels.iter().zip(rgba.chunks_mut(4)).enumerate() {
        let mut c = glam::Vec3::new(px[0], px[1], px[2]);
        if let Some(d) = dev {
            c = d.add_noise(d.expose(c, i % w, i / w, w, h), i);
        }
        let enc = |v: f32| (linear_to_srgb(v) * 255.0).round() as u8;
        out[0] = enc(c.x);
        out[1] = enc(c.y);
        out[2] = enc(c.z);
        out[3] = (px[3].clamp(0.0, 1.0) * 255.0).round() as u8;
    }
    crate::png::write_png_rgba8(img.width, img.height, &rgba).map_err(|e| SimulateError::Output {
        path: PathBuf::new(),
        msg: format!("PNG encoding failed: {e}"),
    })
}
