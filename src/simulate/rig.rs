//! Camera rigs: views spread evenly over a sphere (a Fibonacci lattice under a
//! seeded random rotation); test views use a second, independently rotated lattice.

use super::Scene;
use crate::model::Camera;
use glam::{DQuat, DVec3};
use std::path::Path;

/// SplitMix64: a tiny, well-distributed generator, so a seed gives the same rig everywhere.
struct SplitMix(u64);

impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A uniformly random rotation (Shoemake 1992).
    fn rotation(&mut self) -> DQuat {
        let (u1, u2, u3) = (self.next_f64(), self.next_f64(), self.next_f64());
        let tau = std::f64::consts::TAU;
        let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
        DQuat::from_xyzw(
            a * (tau * u2).sin(),
            a * (tau * u2).cos(),
            b * (tau * u3).sin(),
            b * (tau * u3).cos(),
        )
        .normalize()
    }
}

/// `n` nearly evenly spread unit vectors.
pub fn fibonacci_sphere(n: u32) -> Vec<DVec3> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - (2.0 * i as f64 + 1.0) / n as f64;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let phi = golden * i as f64;
            DVec3::new(r * phi.cos(), r * phi.sin(), z)
        })
        .collect()
}

/// The scene's train and test cameras; images are named `train/r_NNN.png`
/// and `test/r_NNN.png` under `root`.
pub fn rig_cameras(scene: &Scene, root: &Path) -> (Vec<Camera>, Vec<Camera>) {
    let rig = &scene.cameras;
    let mut rng = SplitMix(rig.seed);
    let target = DVec3::from(rig.target.map(f64::from));
    let up = DVec3::from(rig.up.map(f64::from));
    let fov = (rig.fov_deg as f64).to_radians();
    let digits = |n: u32| n.saturating_sub(1).to_string().len().max(3);
    let mut make = |split: &str, n: u32| -> Vec<Camera> {
        let rot = rng.rotation();
        let width = digits(n);
        fibonacci_sphere(n)
            .into_iter()
            .enumerate()
            .map(|(i, d)| {
                let eye = target + rot * d * rig.radius as f64;
                let name = format!("r_{i:0width$}");
                let path = root.join(split).join(format!("{name}.png"));
                Camera::look_at(name, path, eye, target, up, fov, rig.width, rig.height)
            })
            .collect()
    };
    let train = make("train", rig.train);
    let test = make("test", rig.test);
    (train, test)
}
