//! A calibrated pinhole camera, stored in one convention whatever file it
//! came from: what the capture readers produce and every renderer consumes.
//! Reading the photo behind a camera is the capture module's business
//! (`capture::Photo`).

use glam::{DMat3, DMat4, DVec2, DVec3, DVec4};
use std::path::PathBuf;

/// A pinhole camera and the photo it took.
///
/// Extrinsics are world-to-camera in the computer-vision convention (camera
/// looks down +Z, +X right, +Y down, as COLMAP and OpenCV use); pixel
/// coordinates are continuous, with pixel `(i, j)` covering `[i, i+1) × [j, j+1)`,
/// so the centre of the top-left pixel is `(0.5, 0.5)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Short name (the photo's file stem or its COLMAP name).
    pub name: String,
    /// The photo.
    pub image_path: PathBuf,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along x, in pixels.
    pub fx: f64,
    /// Focal length along y, in pixels.
    pub fy: f64,
    /// Principal point x, in pixels.
    pub cx: f64,
    /// Principal point y, in pixels.
    pub cy: f64,
    /// World-to-camera rotation.
    pub rotation: DMat3,
    /// World-to-camera translation: `x_cam = rotation · x_world + translation`.
    pub translation: DVec3,
    /// The lens's distortion, when the photo was taken through one: readers
    /// undistort the photo on load, so that everything else sees a pinhole
    /// camera with these intrinsics (`None`: the photo is pinhole already).
    pub distortion: Option<Distortion>,
}

/// OpenCV's radial–tangential (Brown–Conrady) lens model, as COLMAP's
/// `OPENCV`, `RADIAL` and `SIMPLE_RADIAL` and nerfstudio's `k1 k2 k3 p1 p2`
/// give it: a point at normalised coordinates (x, y) = ((u − cx) / fx,
/// (v − cy) / fy) of the pinhole image appears in the photo at
/// x·(1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x y + p2 (r² + 2x²), and likewise in y
/// with p1 and p2 swapped.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial coefficients.
    pub k1: f64,
    /// Radial, r⁴.
    pub k2: f64,
    /// Radial, r⁶.
    pub k3: f64,
    /// Tangential.
    pub p1: f64,
    /// Tangential.
    pub p2: f64,
}

impl Distortion {
    /// Whether every coefficient is zero (a pinhole lens).
    pub fn is_zero(&self) -> bool {
        *self == Distortion::default()
    }

    /// Where the lens puts normalised pinhole point (x, y).
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The pinhole point the lens puts at normalised (xd, yd): fixed-point
    /// iteration, exact to 1e-12 for the displacements of real lenses.
    pub fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..50 {
            let (dx, dy) = self.distort(x, y);
            let (ex, ey) = (dx - xd, dy - yd);
            x -= ex;
            y -= ey;
            if ex.abs().max(ey.abs()) < 1e-12 {
                break;
            }
        }
        (x, y)
    }
}

/// NeRF cameras look down −Z with +Y up; ours look down +Z with +Y down.
const FLIP_YZ: DMat3 = DMat3::from_cols(
    DVec3::new(1.0, 0.0, 0.0),
    DVec3::new(0.0, -1.0, 0.0),
    DVec3::new(0.0, 0.0, -1.0),
);

/// RMS distance in pixels between where cameras `a` and `b` put the
/// points in front of both (a pose error or correction, measured), over at
/// most some 4,000 of them evenly strided (a mesh's vertices: more change
/// the figure by nothing that matters).
pub fn reprojection_rms(a: &Camera, b: &Camera, points: &[glam::Vec3]) -> f64 {
    let step = (points.len() / 4000).max(1);
    let (mut s, mut n) = (0.0, 0usize);
    for p in points.iter().step_by(step) {
        let p = p.as_dvec3();
        if let (Some(x), Some(y)) = (a.project(p), b.project(p)) {
            s += (x - y).length_squared();
            n += 1;
        }
    }
    if n == 0 { 0.0 } else { (s / n as f64).sqrt() }
}

impl Camera {
    /// The camera's centre in world space.
    pub fn center(&self) -> DVec3 {
        -(self.rotation.transpose() * self.translation)
    }

    /// World point to camera space.
    pub fn to_camera(&self, p: DVec3) -> DVec3 {
        self.rotation * p + self.translation
    }

    /// Projects a world point to continuous pixel coordinates; `None` behind the camera.
    pub fn project(&self, p: DVec3) -> Option<DVec2> {
        let c = self.to_camera(p);
        if c.z <= 1e-12 {
            return None;
        }
        Some(DVec2::new(
            self.fx * c.x / c.z + self.cx,
            self.fy * c.y / c.z + self.cy,
        ))
    }

    /// Whether continuous pixel coordinates fall inside the image.
    pub fn in_image(&self, px: DVec2) -> bool {
        px.x >= 0.0 && px.y >= 0.0 && px.x < self.width as f64 && px.y < self.height as f64
    }

    /// The unit world-space direction of the ray through continuous pixel coordinates.
    pub fn ray_dir(&self, px: f64, py: f64) -> DVec3 {
        let d = DVec3::new((px - self.cx) / self.fx, (py - self.cy) / self.fy, 1.0);
        (self.rotation.transpose() * d).normalize()
    }

    /// Builds a camera from a NeRF/Blender camera-to-world matrix.
    #[allow(clippy::too_many_arguments)]
    pub fn from_nerf_c2w(
        name: String,
        image_path: PathBuf,
        c2w: DMat4,
        width: u32,
        height: u32,
        fx: f64,
        fy: f64,
        cx: f64,
        cy: f64,
    ) -> Camera {
        let r_c2w = DMat3::from_mat4(c2w);
        let center = c2w.w_axis.truncate();
        // x_cam(nerf) = R^T (x - c); ours = FLIP · x_cam(nerf).
        let rotation = FLIP_YZ * r_c2w.transpose();
        let translation = -(rotation * center);
        Camera {
            name,
            image_path,
            width,
            height,
            fx,
            fy,
            cx,
            cy,
            rotation,
            translation,
            distortion: None,
        }
    }

    /// The NeRF/Blender camera-to-world matrix of this camera.
    pub fn nerf_c2w(&self) -> DMat4 {
        let r_c2w = (FLIP_YZ * self.rotation).transpose();
        let c = self.center();
        DMat4::from_cols(
            r_c2w.x_axis.extend(0.0),
            r_c2w.y_axis.extend(0.0),
            r_c2w.z_axis.extend(0.0),
            DVec4::new(c.x, c.y, c.z, 1.0),
        )
    }

    /// A camera at `eye` looking at `target`, `up` giving the image's upward
    /// direction (any vector not parallel to the view direction), with a
    /// horizontal field of view and a centred principal point.
    #[allow(clippy::too_many_arguments)]
    pub fn look_at(
        name: String,
        image_path: PathBuf,
        eye: DVec3,
        target: DVec3,
        up: DVec3,
        fov_x: f64,
        width: u32,
        height: u32,
    ) -> Camera {
        let forward = (target - eye).normalize();
        let mut right = forward.cross(up);
        if right.length_squared() < 1e-12 {
            // Looking along `up`: any perpendicular will do, chosen stably.
            let alt = if forward.x.abs() < 0.9 {
                DVec3::X
            } else {
                DVec3::Y
            };
            right = forward.cross(alt);
        }
        let right = right.normalize();
        let down = forward.cross(right);
        let rotation = DMat3::from_cols(right, down, forward).transpose();
        let fx = 0.5 * width as f64 / (0.5 * fov_x).tan();
        Camera {
            name,
            image_path,
            width,
            height,
            fx,
            fy: fx,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
            rotation,
            translation: -(rotation * eye),
            distortion: None,
        }
    }

    /// Horizontal field of view in radians.
    pub fn fov_x(&self) -> f64 {
        2.0 * (0.5 * self.width as f64 / self.fx).atan()
    }
}
