//! Which way is up, and where to look from first: what the archive's
//! manifest tells the viewers so that a capture opens upright, from a view
//! its photographer would recognise, whatever axis its world calls up.

use super::Capture;
use glam::DVec3;

/// A capture's up direction and the training camera the viewers open at.
#[derive(Debug, Clone, PartialEq)]
pub struct Orientation {
    /// The mean of the training cameras' up vectors, normalised.
    pub up: DVec3,
    /// Index of the opening camera in `Capture::train`.
    pub camera: usize,
    /// The mesh's bounding-box centre, which the views turn about.
    pub centre: DVec3,
}

/// Cameras whose mean direction from the object is at least this long sit
/// within a cone of about 66° (a uniform cone of half-angle θ has mean
/// length (1 + cos θ) / 2): a capture from one side, meant to be seen from
/// there, opens at the camera nearest that mean. A hemisphere (0.5) or a
/// full sphere (0) has no such side.
pub const ONE_SIDED: f64 = 0.7;

/// Where a capture all around its object opens: the camera nearest this
/// elevation above the horizon, model-viewer's default polar angle of 75°
/// (a view of the side with a little of the top, as product photos are).
pub const OPENING_ELEVATION_DEG: f64 = 15.0;

/// The capture's orientation; `None` without training cameras or when
/// their up vectors cancel out.
pub fn orientation(capture: &Capture) -> Option<Orientation> {
    let cams = &capture.train;
    // OpenCV axes: y points down the image, so a camera's up is −y.
    let up: DVec3 = cams
        .iter()
        .map(|c| c.rotation.transpose() * DVec3::NEG_Y)
        .sum();
    if up.is_nan() || up.length() <= 1e-6 {
        return None;
    }
    let up = up.normalize();
    let b = capture.mesh.bounds();
    let centre = 0.5 * (b.min.as_dvec3() + b.max.as_dvec3());
    let dirs: Vec<DVec3> = cams
        .iter()
        .map(|c| (c.center() - centre).normalize_or_zero())
        .collect();
    let mean = dirs.iter().copied().sum::<DVec3>() / dirs.len() as f64;
    let one_side = (mean.length() >= ONE_SIDED).then(|| mean.normalize());
    let want = OPENING_ELEVATION_DEG.to_radians();
    let score = |d: DVec3| match one_side {
        Some(m) => d.dot(m),
        None => -(d.dot(up).clamp(-1.0, 1.0).asin() - want).abs(),
    };
    // The first camera of the best score: the same one on every run.
    let mut best = (0, f64::NEG_INFINITY);
    for (i, &d) in dirs.iter().enumerate() {
        let s = score(d);
        if s > best.1 {
            best = (i, s);
        }
    }
    Some(Orientation {
        up,
        camera: best.0,
        centre,
    })
}
