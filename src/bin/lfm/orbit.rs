//! An orbit camera of our own (no dependency): yaw and pitch about an up
//! axis through a target, a distance, a field of view. It opens where the
//! archive's manifest says (its default view, turning about the capture's
//! up), or, for an archive that says nothing, at a fixed view of the
//! bounding sphere with +Y up.

use glam::DVec3;
use lfm::archive::DefaultView;
use lfm::model::Camera;

/// The up axes U cycles through: the archive's, then +Y, then +Z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Up {
    Archive,
    Y,
    Z,
}

#[derive(Debug, Clone)]
pub struct Orbit {
    pub yaw: f64,
    pub pitch: f64,
    /// Distance from the target, world units.
    pub distance: f64,
    /// The axis the orbit turns about, and which one it is.
    up: DVec3,
    pub axis: Up,
    /// Two unit vectors perpendicular to `up` and each other: yaw 0 looks
    /// from `a`, yaw π/2 from `b`.
    a: DVec3,
    b: DVec3,
    target: DVec3,
    /// Field of view across the window's narrower side, radians.
    fov: f64,
    /// The bounding sphere's radius, for the zoom's limits.
    radius: f64,
}

/// What an orbit opens at: the manifest's up and default view, and the
/// model's bounding sphere.
#[derive(Debug, Clone, Default)]
pub struct Opening {
    pub up: Option<[f32; 3]>,
    pub view: Option<DefaultView>,
    pub bounds: (DVec3, f64),
}

fn unit(v: [f32; 3]) -> Option<DVec3> {
    let v = DVec3::from(v.map(f64::from));
    (v.is_finite() && v.length() > 1e-6).then(|| v.normalize())
}

impl Orbit {
    /// The opening view about `axis`.
    pub fn open(o: &Opening, axis: Up) -> Orbit {
        let (c, r) = o.bounds;
        let archive_up =
            o.up.and_then(unit)
                .or_else(|| o.view.as_ref().and_then(|v| unit(v.up)));
        let up = match axis {
            Up::Archive => archive_up.unwrap_or(DVec3::Y),
            Up::Y => DVec3::Y,
            Up::Z => DVec3::Z,
        };
        // The frame about `up`: `a` as near the view's side as it can be.
        let side = if up.dot(DVec3::Z).abs() < 0.9 {
            DVec3::Z
        } else {
            DVec3::NEG_Y
        };
        let a = (side - up * side.dot(up)).normalize();
        let b = up.cross(a);
        let view = o.view.as_ref().and_then(|v| {
            let eye = DVec3::from(v.eye.map(f64::from));
            let forward = unit(v.forward)?;
            let target = eye + forward * f64::from(v.target_distance);
            eye.is_finite()
                .then_some((eye, target, f64::from(v.fov_deg).to_radians()))
        });
        let mut orbit = Orbit {
            yaw: 0.6,
            pitch: 0.35,
            distance: 2.8 * r,
            up,
            axis,
            a,
            b,
            target: c,
            fov: 45f64.to_radians(),
            radius: r,
        };
        if let Some((eye, target, fov)) = view
            && axis == Up::Archive
        {
            let d = eye - target;
            let dist = d.length();
            if dist > 0.0 {
                let d = d / dist;
                orbit.pitch = d.dot(up).clamp(-1.0, 1.0).asin();
                orbit.yaw = d.dot(b).atan2(d.dot(a));
                orbit.distance = dist;
                orbit.target = target;
                if fov.is_finite() && fov > 0.0 && fov < std::f64::consts::PI {
                    orbit.fov = fov;
                }
            }
        }
        orbit
    }

    /// Turns by a drag of (dx, dy) in units of the window's height.
    pub fn drag(&mut self, dx: f64, dy: f64) {
        self.yaw -= 3.0 * dx;
        self.pitch = (self.pitch + 3.0 * dy).clamp(-1.55, 1.55);
    }

    /// Zooms by `lines` wheel notches (positive: closer).
    pub fn zoom(&mut self, lines: f64) {
        let r = self.radius.max(1e-9);
        self.distance = (self.distance * 0.9f64.powf(lines)).clamp(1.05 * r, 50.0 * r);
    }

    /// Turns about the up axis by `angle` radians (a turntable step).
    pub fn turn(&mut self, angle: f64) {
        self.yaw += angle;
    }

    /// The point the orbit turns about.
    pub fn target(&self) -> DVec3 {
        self.target
    }

    pub fn eye(&self) -> DVec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        self.target + (cp * (cy * self.a + sy * self.b) + sp * self.up) * self.distance
    }

    /// The camera for a `w` × `h` image.
    pub fn camera(&self, (w, h): (u32, u32)) -> Camera {
        let fov_x = if w >= h {
            2.0 * ((0.5 * self.fov).tan() * w as f64 / h.max(1) as f64).atan()
        } else {
            self.fov
        };
        Camera::look_at(
            "view".into(),
            Default::default(),
            self.eye(),
            self.target,
            self.up,
            fov_x,
            w.max(1),
            h.max(1),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_opening_view_is_the_manifests_camera() {
        // A Z-up capture's camera 15° above the horizon, looking at the origin.
        let el = 15f64.to_radians();
        let eye = DVec3::new(3.0 * el.cos(), 0.0, 3.0 * el.sin());
        let forward = (-eye).normalize();
        let up = DVec3::Z - forward * forward.dot(DVec3::Z);
        let v = DefaultView {
            camera: "r_007".into(),
            eye: eye.as_vec3().to_array(),
            forward: forward.as_vec3().to_array(),
            up: up.normalize().as_vec3().to_array(),
            fov_deg: 40.0,
            target_distance: 3.0,
        };
        let o = Opening {
            up: Some([0.0, 0.0, 1.0]),
            view: Some(v),
            bounds: (DVec3::ZERO, 1.0),
        };
        let orbit = Orbit::open(&o, Up::Archive);
        assert!((orbit.eye() - eye).length() < 1e-5, "{:?}", orbit.eye());
        assert!((orbit.pitch - el).abs() < 1e-6);
        let cam = orbit.camera((256, 256));
        assert!((cam.fov_x().to_degrees() - 40.0).abs() < 1e-4);
        // Upright: the image's up is +Z's projection.
        let cam_up = cam.rotation.transpose() * DVec3::NEG_Y;
        assert!(cam_up.dot(DVec3::Z) > 0.96, "{cam_up:?}");
        // A turn keeps the elevation: the orbit is about +Z.
        let mut turned = orbit.clone();
        turned.turn(1.0);
        assert!((turned.eye().z - eye.z).abs() < 1e-6);
        assert!((turned.eye() - eye).length() > 1.0);
        // Without a manifest's word: the fixed view about +Y.
        let plain = Orbit::open(&Opening::default(), Up::Archive);
        assert_eq!(plain.up, DVec3::Y);
    }
}
