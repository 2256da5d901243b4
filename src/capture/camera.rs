//! The photo behind a camera: reading it and checking its size, for the
//! capture readers and every stage that samples photos.

use super::{CaptureError, LinearImage, Result};
use crate::model::Camera;

/// A camera model's intrinsics as a camera file states them, shared by
/// the photos of one sensor (COLMAP's camera, Metashape's sensor).
pub(super) struct Intrinsics {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) fx: f64,
    pub(super) fy: f64,
    pub(super) cx: f64,
    pub(super) cy: f64,
    pub(super) distortion: Option<crate::model::Distortion>,
}

impl Intrinsics {
    /// The camera of one photo taken with these intrinsics.
    pub(super) fn camera(
        &self,
        name: String,
        image_path: std::path::PathBuf,
        rotation: glam::DMat3,
        translation: glam::DVec3,
    ) -> Camera {
        Camera {
            name,
            image_path,
            width: self.width,
            height: self.height,
            fx: self.fx,
            fy: self.fy,
            cx: self.cx,
            cy: self.cy,
            rotation,
            translation,
            distortion: self.distortion,
        }
    }
}

/// Reading a camera's photo.
pub trait Photo {
    /// Reads only the photo's header and checks its size against the camera.
    fn check_image_header(&self) -> Result<()>;
    /// Checks a decoded size against the camera's.
    fn check_size(&self, w: u32, h: u32) -> Result<()>;
    /// Decodes the photo to linear colour, checking its size.
    fn load_image(&self) -> Result<LinearImage>;
}

impl Photo for Camera {
    fn check_image_header(&self) -> Result<()> {
        let reader = ::image::ImageReader::open(&self.image_path)
            .map_err(|e| CaptureError::io(&self.image_path, e))?
            .with_guessed_format()
            .map_err(|e| CaptureError::io(&self.image_path, e))?;
        let (w, h) = reader
            .into_dimensions()
            .map_err(|source| CaptureError::Image {
                path: self.image_path.clone(),
                source,
            })?;
        self.check_size(w, h)
    }

    fn check_size(&self, w: u32, h: u32) -> Result<()> {
        if (w, h) != (self.width, self.height) {
            return Err(CaptureError::ImageSize {
                path: self.image_path.clone(),
                found_w: w,
                found_h: h,
                want_w: self.width,
                want_h: self.height,
            });
        }
        Ok(())
    }

    fn load_image(&self) -> Result<LinearImage> {
        let img = LinearImage::read(&self.image_path)?;
        self.check_size(img.width, img.height)?;
        Ok(match self.distortion {
            Some(d) if !d.is_zero() => undistort(self, &d, &img),
            _ => img,
        })
    }
}

/// The pinhole photo a distorted one shows (what the encoder samples).
pub fn undistort(cam: &Camera, d: &crate::model::Distortion, img: &LinearImage) -> LinearImage {
    remap(cam, img, |x, y| d.distort(x, y))
}

/// The photo a lens with distortion `d` would have taken of pinhole photo
/// `img` (for making distorted test captures).
pub fn distort(cam: &Camera, d: &crate::model::Distortion, img: &LinearImage) -> LinearImage {
    remap(cam, img, |x, y| d.undistort(x, y))
}

/// Each output pixel centre, at normalised (x, y), sampled from `img` at
/// `source(x, y)` (Catmull–Rom, colour weighted by alpha, so the background
/// does not bleed in). Where that falls outside the photo the output is empty in
/// a photo with a mask, and the nearest edge pixel's colour in one without.
fn remap(cam: &Camera, img: &LinearImage, source: impl Fn(f64, f64) -> (f64, f64)) -> LinearImage {
    let (w, h) = (img.width as usize, img.height as usize);
    let mut pixels = vec![[0f32; 4]; w * h];
    for (i, out) in pixels.iter_mut().enumerate() {
        let (u, v) = ((i % w) as f64 + 0.5, (i / w) as f64 + 0.5);
        let (xs, ys) = source((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy);
        // Continuous source position, then pixel-centre grid coordinates.
        let sx = xs * cam.fx + cam.cx - 0.5;
        let sy = ys * cam.fy + cam.cy - 0.5;
        let inside = sx > -0.5 && sy > -0.5 && sx < w as f64 - 0.5 && sy < h as f64 - 0.5;
        if !inside && img.has_alpha {
            continue;
        }
        // Catmull–Rom, 4 × 4 taps: a bilinear tap blurs by some 0.3 px,
        // which costs more than the lens's error where photos are sharp.
        let (ix, iy) = (sx.floor(), sy.floor());
        let (fx, fy) = ((sx - ix) as f32, (sy - iy) as f32);
        let weights = |t: f32| {
            let (t2, t3) = (t * t, t * t * t);
            [
                0.5 * (-t3 + 2.0 * t2 - t),
                0.5 * (3.0 * t3 - 5.0 * t2 + 2.0),
                0.5 * (-3.0 * t3 + 4.0 * t2 + t),
                0.5 * (t3 - t2),
            ]
        };
        let (wx, wy) = (weights(fx), weights(fy));
        let (mut c, mut a) = ([0f32; 3], 0f32);
        for (j, wyj) in wy.iter().enumerate() {
            let y = (iy as i64 + j as i64 - 1).clamp(0, h as i64 - 1) as usize;
            for (i, wxi) in wx.iter().enumerate() {
                let x = (ix as i64 + i as i64 - 1).clamp(0, w as i64 - 1) as usize;
                let wt = wxi * wyj;
                let p = img.pixels[y * w + x];
                let pa = if img.has_alpha { p[3] } else { 1.0 };
                for k in 0..3 {
                    c[k] += wt * pa * p[k];
                }
                a += wt * pa;
            }
        }
        // The kernel's lobes may overshoot at an edge: alpha stays in [0, 1],
        // colour non-negative.
        let a_out = a.clamp(0.0, 1.0);
        *out = if a > 1e-6 {
            [
                (c[0] / a).max(0.0),
                (c[1] / a).max(0.0),
                (c[2] / a).max(0.0),
                a_out,
            ]
        } else {
            [0.0; 4]
        };
    }
    LinearImage {
        width: img.width,
        height: img.height,
        pixels,
        has_alpha: img.has_alpha,
    }
}
