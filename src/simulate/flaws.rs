//! The flaws of captures as they come from the real world, each applied
//! only when the scene lists it: calibration error in the written training
//! poses, per-photo exposure and white balance (and vignetting), sensor
//! noise, and a capture mesh that differs from the rendered one. The test
//! views stay exact: they are the truth the evaluation compares against.

use super::decimate::decimate;
use super::scene::{Exposure, MeshError, PoseError, Scene, SensorNoise};
use crate::capture::{Mesh, area_weighted_normals};
use crate::model::Camera;

use glam::{DMat3, DVec3, Vec3};

/// SplitMix64: a counter-based generator, so that every photo and pixel
/// draws the same numbers whatever thread renders it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Draws(u64);

impl Draws {
    /// The stream of `seed` for item `item` of `what` (0: poses, 1:
    /// exposure, 2: noise, 3: mesh).
    pub(super) fn new(seed: u64, what: u64, item: u64) -> Draws {
        let mut d = Draws(seed ^ what.wrapping_mul(0xD1B5_4A32_D192_ED03));
        d.0 = d.next_u64() ^ item.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        d.next_u64();
        d
    }

    pub(super) fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in (0, 1).
    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal (Box–Muller).
    pub(super) fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (std::f64::consts::TAU * b).cos()
    }
}

/// How one training photo is developed from the rendered radiance.
#[derive(Debug, Clone, PartialEq)]
pub struct Development {
    /// Linear gain per channel: exposure times white balance (1 without
    /// `exposure`).
    pub gain: [f32; 3],
    vignetting: f32,
    noise: Option<(f32, f32, Draws)>,
}

impl Development {
    /// Photo `index`'s development under the scene's exposure and noise.
    pub(super) fn new(
        exposure: Option<&Exposure>,
        noise: Option<&SensorNoise>,
        index: usize,
    ) -> Development {
        let mut gain = [1.0f32; 3];
        let mut vignetting = 0.0;
        if let Some(x) = exposure {
            let mut d = Draws::new(x.seed, 1, index as u64);
            let g = (x.spread as f64 * d.normal()).exp();
            let wb = x.white_balance() as f64;
            for c in gain.iter_mut() {
                *c = (g * (wb * d.normal()).exp()) as f32;
            }
            vignetting = x.vignetting;
        }
        Development {
            gain,
            vignetting,
            noise: noise.map(|n| (n.shot, n.read, Draws::new(n.seed, 2, index as u64))),
        }
    }

    /// The development of a photo without flaws: the radiance as it is.
    pub(super) fn identity() -> Development {
        Development {
            gain: [1.0; 3],
            vignetting: 0.0,
            noise: None,
        }
    }

    /// Whether exposing changes anything.
    pub(super) fn exposed(&self) -> bool {
        self.gain != [1.0; 3] || self.vignetting != 0.0
    }

    /// Whether the photo has noise added.
    pub(super) fn noisy(&self) -> bool {
        self.noise.is_some()
    }

    /// The exposed linear value at pixel (x, y) of a `w × h` image whose
    /// radiance there is `c`: the gains and the vignetting.
    pub(super) fn expose(&self, c: Vec3, x: usize, y: usize, w: usize, h: usize) -> Vec3 {
        let mut v = c * Vec3::from(self.gain);
        if self.vignetting > 0.0 {
            // Half the squared distance from the centre: 1 at the corners.
            let dx = (x as f32 + 0.5) / w as f32 * 2.0 - 1.0;
            let dy = (y as f32 + 0.5) / h as f32 * 2.0 - 1.0;
            v *= 1.0 - self.vignetting * (dx * dx + dy * dy) * 0.5;
        }
        v
    }

    /// `v` at pixel `pixel` with the sensor's noise added (clamped at 0, as
    /// a sensor reads no negative light).
    pub(super) fn add_noise(&self, v: Vec3, pixel: usize) -> Vec3 {
        let Some((shot, read, draws)) = self.noise else {
            return v;
        };
        let mut d = Draws::new(draws.0, 0, pixel as u64);
        let mut out = [0f32; 3];
        for (o, l) in out.iter_mut().zip(v.to_array()) {
            let sd = (shot * l.max(0.0) + read * read).sqrt();
            *o = (l + sd * d.normal() as f32).max(0.0);
        }
        Vec3::from(out)
    }
}

/// Every training photo's development: the identity unless the scene lists
/// `exposure` or `sensor_noise`.
pub(super) fn developments(scene: &Scene, train: usize) -> Vec<Development> {
    (0..train)
        .map(|i| Development::new(scene.exposure.as_ref(), scene.sensor_noise.as_ref(), i))
        .collect()
}

/// The small rotation exp([ω]×) (Rodrigues).
fn rotation(omega: DVec3) -> DMat3 {
    let angle = omega.length();
    if angle < 1e-300 {
        return DMat3::IDENTITY;
    }
    DMat3::from_axis_angle(omega / angle, angle)
}

/// Camera `index` as written under the pose error: rotated and shifted in
/// its own frame, the rotation and the shift each moving the image of
/// `centre` by pixels / √2 (RMS over the draws).
pub(super) fn perturb(cam: &Camera, centre: DVec3, p: &PoseError, index: usize) -> Camera {
    let mut d = Draws::new(p.seed, 0, index as u64);
    let f = 0.5 * (cam.fx + cam.fy);
    let dist = cam.to_camera(centre).z.abs().max(1e-9);
    // Two components of each move the image: 2σ² = (pixels / f)² / 2.
    let px = p.pixels as f64;
    let sigma_r = px / (2.0 * f);
    let sigma_t = px * dist / (2.0 * f);
    let omega = DVec3::new(d.normal(), d.normal(), d.normal()) * sigma_r;
    let shift = DVec3::new(d.normal(), d.normal(), d.normal()) * sigma_t;
    let r = rotation(omega);
    let mut out = cam.clone();
    out.rotation = r * cam.rotation;
    out.translation = r * cam.translation + shift;
    out
}

/// Every training camera as written under the pose error, and each one's
/// RMS reprojection error over the mesh's vertices.
pub(super) fn perturb_all(train: &[Camera], mesh: &Mesh, p: &PoseError) -> (Vec<Camera>, Vec<f64>) {
    let centre = mesh.bounds().center().as_dvec3();
    let cams: Vec<Camera> = train
        .iter()
        .enumerate()
        .map(|(i, c)| perturb(c, centre, p, i))
        .collect();
    let px = train
        .iter()
        .zip(&cams)
        .map(|(a, b)| crate::model::reprojection_rms(a, b, &mesh.positions))
        .collect();
    (cams, px)
}

/// The mesh the capture carries under `mesh_error`: decimated to `keep` of
/// its triangles, then each vertex moved along its normal.
pub(super) fn degrade(mesh: &Mesh, m: &MeshError) -> Mesh {
    let target = ((mesh.triangles.len() as f64 * m.keep as f64).round() as usize).max(4);
    let (mut positions, triangles) = if m.keep < 1.0 {
        decimate(&mesh.positions, &mesh.triangles, target)
    } else {
        (mesh.positions.clone(), mesh.triangles.clone())
    };
    if m.displace > 0.0 {
        let normals = area_weighted_normals(&positions, &triangles);
        let sd = m.displace * mesh.radius();
        for (i, (p, n)) in positions.iter_mut().zip(&normals).enumerate() {
            let mut d = Draws::new(m.seed, 3, i as u64);
            *p += *n * (sd * d.normal() as f32);
        }
    }
    let normals = area_weighted_normals(&positions, &triangles);
    Mesh {
        positions,
        normals,
        triangles,
    }
}
