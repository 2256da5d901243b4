//! Scene files (TOML): the mesh, the material, the lights, the effects to
//! compute, the camera rig and the background.

use super::{Result, SimulateError};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A whole scene file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The effects to compute; nothing else is.
    pub effects: Vec<Effect>,
    /// What to render.
    pub mesh: MeshSpec,
    /// Surface appearance.
    pub material: Material,
    /// Lights fixed in world space.
    #[serde(default)]
    pub lights: Vec<Light>,
    /// Ambient radiance, used by the `ambient` effect.
    #[serde(default)]
    pub ambient: Option<[f32; 3]>,
    /// The camera rig.
    pub cameras: Rig,
    /// Background colour composited under partly covered pixels; without it,
    /// pixels keep the surface's straight colour and alpha is coverage alone.
    #[serde(default)]
    pub background: Option<[f32; 3]>,
    /// Calibration error of the training cameras, used by `pose_error`.
    #[serde(default)]
    pub pose_error: Option<PoseError>,
    /// Per-photo exposure and white balance, used by `exposure`.
    #[serde(default)]
    pub exposure: Option<Exposure>,
    /// Sensor noise of the training photos, used by `sensor_noise`.
    #[serde(default)]
    pub sensor_noise: Option<SensorNoise>,
    /// How the capture's mesh differs from the one rendered, used by
    /// `mesh_error`.
    #[serde(default)]
    pub mesh_error: Option<MeshError>,
}

/// The training cameras' calibration error: each written pose is the true
/// one rotated and shifted at random, so that the object's image moves by
/// `pixels` (RMS over the cameras), half of it from rotation and half from
/// translation (in energy).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseError {
    /// RMS reprojection error at the object's centre, in pixels.
    pub pixels: f32,
    /// Seed of the draws.
    #[serde(default)]
    pub seed: u64,
}

/// Auto-exposure and auto white balance: each training photo's linear
/// values scaled by a gain exp(N(0, spread²)) and per channel by
/// exp(N(0, white_balance²)), and optionally darkened toward the corners.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Exposure {
    /// Standard deviation of the log gain (0.15: gains mostly within ±15 %).
    pub spread: f32,
    /// Standard deviation of each channel's log gain (default: a third of
    /// `spread`).
    #[serde(default)]
    pub white_balance: Option<f32>,
    /// Vignetting: the share of light lost at the image's corners, falling
    /// off as the squared distance from the centre (0: none).
    #[serde(default)]
    pub vignetting: f32,
    /// Seed of the draws.
    #[serde(default)]
    pub seed: u64,
}

/// Whether every flaw given is in range; the message names the first that
/// is not (for scene files and `lfm capture degrade` alike).
pub fn check_flaws(
    pose_error: Option<&PoseError>,
    exposure: Option<&Exposure>,
    sensor_noise: Option<&SensorNoise>,
    mesh_error: Option<&MeshError>,
) -> std::result::Result<(), String> {
    pose_error.map_or(Ok(()), PoseError::check)?;
    exposure.map_or(Ok(()), Exposure::check)?;
    sensor_noise.map_or(Ok(()), SensorNoise::check)?;
    mesh_error.map_or(Ok(()), MeshError::check)
}

fn non_negative(x: f32) -> bool {
    x.is_finite() && x >= 0.0
}

impl PoseError {
    /// Whether the strength is in range; the message says what is not.
    pub fn check(&self) -> std::result::Result<(), String> {
        if non_negative(self.pixels) {
            Ok(())
        } else {
            Err(format!(
                "pose_error.pixels {} must be finite and >= 0",
                self.pixels
            ))
        }
    }
}

impl SensorNoise {
    /// Whether the strength is in range; the message says what is not.
    pub fn check(&self) -> std::result::Result<(), String> {
        if non_negative(self.shot) && non_negative(self.read) {
            Ok(())
        } else {
            Err("sensor_noise: shot and read must be finite and >= 0".into())
        }
    }
}

impl MeshError {
    /// Whether the strength is in range; the message says what is not.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.keep.is_finite()
            && self.keep > 0.0
            && self.keep <= 1.0
            && non_negative(self.displace)
            && self.displace <= 0.5
        {
            Ok(())
        } else {
            Err("mesh_error: keep must be in (0, 1], displace in [0, 0.5]".into())
        }
    }
}

impl Exposure {
    /// Whether the strength is in range; the message says what is not.
    pub fn check(&self) -> std::result::Result<(), String> {
        let wb = self.white_balance();
        if non_negative(self.spread)
            && non_negative(wb)
            && self.spread <= 2.0
            && wb <= 2.0
            && self.vignetting >= 0.0
            && self.vignetting < 1.0
        {
            Ok(())
        } else {
            Err("exposure: spread and white_balance must be in [0, 2], vignetting in [0, 1)".into())
        }
    }

    /// The white-balance spread, its default applied.
    pub fn white_balance(&self) -> f32 {
        self.white_balance.unwrap_or(self.spread / 3.0)
    }
}

/// Signal-dependent sensor noise added to the training photos' linear
/// values before the 8-bit encode: variance `shot · value + read²`
/// (the Poisson–Gaussian model; `shot` is 1 / the full well in units of
/// value 1).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorNoise {
    /// Shot-noise variance per unit of linear value.
    pub shot: f32,
    /// Read-noise standard deviation, in linear units.
    #[serde(default)]
    pub read: f32,
    /// Seed of the draws.
    #[serde(default)]
    pub seed: u64,
}

/// The capture's mesh differs from the rendered one as a photogrammetry
/// mesh does: decimated, and each vertex moved along its normal.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshError {
    /// Share of the triangles kept by quadric edge collapse (1: all).
    #[serde(default = "one")]
    pub keep: f32,
    /// Standard deviation of each vertex's move along its normal, as a
    /// share of the mesh's bounding radius (0: none).
    #[serde(default)]
    pub displace: f32,
    /// Seed of the draws.
    #[serde(default)]
    pub seed: u64,
}

/// Effects a scene can ask for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Effect {
    /// Lambertian reflection of the lights.
    Diffuse,
    /// The material's glossy lobe lit by the lights.
    Glossy,
    /// Shadow rays towards each light; without it lights are never occluded.
    Shadows,
    /// Constant ambient radiance times albedo (unoccluded).
    Ambient,
    /// The training cameras written with a calibration error (`[pose_error]`).
    PoseError,
    /// Per-photo exposure, white balance and vignetting (`[exposure]`).
    Exposure,
    /// Poisson–Gaussian sensor noise (`[sensor_noise]`).
    SensorNoise,
    /// The capture carries a mesh other than the rendered one (`[mesh_error]`).
    MeshError,
}

impl Effect {
    /// All effects, in report order.
    pub const ALL: [Effect; 8] = [
        Effect::Diffuse,
        Effect::Glossy,
        Effect::Shadows,
        Effect::Ambient,
        Effect::PoseError,
        Effect::Exposure,
        Effect::SensorNoise,
        Effect::MeshError,
    ];

    /// The effect's place in [`Effect::ALL`] (and in per-effect tables).
    pub fn index(self) -> usize {
        Effect::ALL.iter().position(|&e| e == self).unwrap_or(0)
    }

    /// The effect's name as scene files spell it.
    pub fn name(self) -> &'static str {
        match self {
            Effect::Diffuse => "diffuse",
            Effect::Glossy => "glossy",
            Effect::Shadows => "shadows",
            Effect::Ambient => "ambient",
            Effect::PoseError => "pose_error",
            Effect::Exposure => "exposure",
            Effect::SensorNoise => "sensor_noise",
            Effect::MeshError => "mesh_error",
        }
    }
}

/// The mesh: a file or a built-in shape.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "shape", rename_all = "lowercase", deny_unknown_fields)]
pub enum MeshSpec {
    /// A geodesic sphere of 20·detail² triangles.
    Sphere {
        /// Radius.
        #[serde(default = "one")]
        radius: f32,
        /// Subdivisions per icosahedron edge.
        #[serde(default = "default_detail")]
        detail: u32,
    },
    /// A torus of 2·segments·rings triangles around +Z.
    Torus {
        /// Distance from the centre to the tube's centre.
        #[serde(default = "one")]
        major_radius: f32,
        /// The tube's radius.
        #[serde(default = "default_minor")]
        minor_radius: f32,
        /// Divisions around the main ring.
        #[serde(default = "default_segments")]
        segments: u32,
        /// Divisions around the tube.
        #[serde(default = "default_rings")]
        rings: u32,
    },
    /// A sphere with deep dimples: concave cups that hide and shadow each other.
    Blob {
        /// Radius before the dimples are pressed in.
        #[serde(default = "one")]
        radius: f32,
        /// Subdivisions per icosahedron edge.
        #[serde(default = "default_detail")]
        detail: u32,
        /// How deep each dimple is, as a share of the radius.
        #[serde(default = "default_dimple")]
        dimple_depth: f32,
    },
    /// A mesh file (OBJ or PLY), relative to the scene file.
    File {
        /// The file.
        path: PathBuf,
        /// Centre the mesh and scale it to unit bounding radius.
        #[serde(default)]
        normalize: bool,
    },
}

fn one() -> f32 {
    1.0
}
fn default_detail() -> u32 {
    12
}
fn default_minor() -> f32 {
    0.4
}
fn default_segments() -> u32 {
    48
}
fn default_rings() -> u32 {
    24
}
fn default_dimple() -> f32 {
    0.35
}

/// Surface appearance.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Material {
    /// Diffuse albedo, linear RGB in [0, 1].
    pub albedo: [f32; 3],
    /// Optional procedural pattern (solid texture in object space).
    #[serde(default)]
    pub pattern: Option<Pattern>,
    /// Optional glossy lobe.
    #[serde(default)]
    pub glossy: Option<Glossy>,
}

/// A procedural albedo pattern alternating between the base albedo and `albedo`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pattern {
    /// Pattern kind.
    pub kind: PatternKind,
    /// Cells (or stripes) per unit length.
    pub scale: f32,
    /// The second albedo.
    pub albedo: [f32; 3],
}

/// Pattern kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PatternKind {
    /// A 3-D checkerboard.
    Checker,
    /// Stripes along the object's Z axis.
    Stripes,
}

/// A glossy lobe.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Glossy {
    /// Microfacet model.
    pub model: GlossyModel,
    /// Perceptual roughness in (0, 1]; GGX α = roughness².
    pub roughness: f32,
    /// Specular colour (normal-incidence reflectance for GGX).
    pub specular: [f32; 3],
}

/// Glossy models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GlossyModel {
    /// GGX (Trowbridge–Reitz) microfacets with Smith shadowing and Schlick Fresnel.
    Ggx,
    /// Normalised Blinn–Phong, exponent 2/α² − 2 to match GGX's α.
    BlinnPhong,
}

/// A light fixed in world space.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "type", rename_all = "lowercase", deny_unknown_fields)]
pub enum Light {
    /// A point light: irradiance intensity / distance².
    Point {
        /// Position.
        position: [f32; 3],
        /// Radiant intensity, linear RGB.
        intensity: [f32; 3],
    },
    /// A light at infinity.
    Directional {
        /// Direction from the scene towards the light.
        direction: [f32; 3],
        /// Irradiance on a surface facing it, linear RGB.
        irradiance: [f32; 3],
    },
}

/// The camera rig: views spread evenly over a sphere around `target`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Rig {
    /// Training views.
    pub train: u32,
    /// Held-back test views, on a separate set of directions.
    pub test: u32,
    /// Distance from `target`.
    pub radius: f32,
    /// Horizontal field of view, degrees.
    pub fov_deg: f32,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Seed for the rig's random rotations.
    #[serde(default)]
    pub seed: u64,
    /// Samples per pixel along each axis (n² per pixel), for coverage and anti-aliasing.
    #[serde(default = "default_samples")]
    pub samples: u32,
    /// Point the cameras look at.
    #[serde(default)]
    pub target: [f32; 3],
    /// World up, for orienting images.
    #[serde(default = "default_up")]
    pub up: [f32; 3],
}

fn default_samples() -> u32 {
    2
}
fn default_up() -> [f32; 3] {
    [0.0, 0.0, 1.0]
}

impl Scene {
    /// Parses and checks a scene; `path` is only for messages.
    pub fn parse(path: &Path, text: &str) -> Result<Scene> {
        let scene: Scene = toml::from_str(text).map_err(|e| SimulateError::Scene {
            path: path.to_path_buf(),
            msg: e.to_string(),
        })?;
        scene.check(path)?;
        Ok(scene)
    }

    /// Whether the scene asks for `e`.
    pub fn has(&self, e: Effect) -> bool {
        self.effects.contains(&e)
    }

    fn check(&self, path: &Path) -> Result<()> {
        let bad = |msg: String| {
            Err(SimulateError::Scene {
                path: path.to_path_buf(),
                msg,
            })
        };
        if self.effects.is_empty() {
            return bad(
                "effects is empty: name at least one of diffuse, glossy, shadows, ambient".into(),
            );
        }
        if !(self.has(Effect::Diffuse) || self.has(Effect::Glossy) || self.has(Effect::Ambient)) {
            return bad(
                "effects shades nothing: name at least one of diffuse, glossy, ambient".into(),
            );
        }
        if self.has(Effect::Glossy) && self.material.glossy.is_none() {
            return bad("effects lists \"glossy\" but [material.glossy] is missing".into());
        }
        if self.has(Effect::Ambient) && self.ambient.is_none() {
            return bad(
                "effects lists \"ambient\" but the scene sets no ambient = [r, g, b]".into(),
            );
        }
        if self.ambient.is_some() && !self.has(Effect::Ambient) {
            return bad("ambient is set but effects does not list \"ambient\"".into());
        }
        if (self.has(Effect::Diffuse) || self.has(Effect::Glossy) || self.has(Effect::Shadows))
            && self.lights.is_empty()
        {
            return bad("diffuse, glossy and shadows need at least one [[lights]]".into());
        }
        if self.has(Effect::Shadows) && !(self.has(Effect::Diffuse) || self.has(Effect::Glossy)) {
            return bad(
                "\"shadows\" occludes lights, so it needs \"diffuse\" or \"glossy\" too".into(),
            );
        }
        // A flaw is computed only when listed, and listed only with its
        // strength stated.
        let flaws = [
            (Effect::PoseError, self.pose_error.is_some()),
            (Effect::Exposure, self.exposure.is_some()),
            (Effect::SensorNoise, self.sensor_noise.is_some()),
            (Effect::MeshError, self.mesh_error.is_some()),
        ];
        for (e, set) in flaws {
            let n = e.name();
            if self.has(e) && !set {
                return bad(format!("effects lists \"{n}\" but [{n}] is missing"));
            }
            if set && !self.has(e) {
                return bad(format!("[{n}] is set but effects does not list \"{n}\""));
            }
        }
        if let Err(msg) = check_flaws(
            self.pose_error.as_ref(),
            self.exposure.as_ref(),
            self.sensor_noise.as_ref(),
            self.mesh_error.as_ref(),
        ) {
            return bad(msg);
        }
        let r = &self.cameras;
        if r.train == 0 {
            return bad("cameras.train must be at least 1".into());
        }
        if !(r.width > 0 && r.height > 0 && r.width <= 16384 && r.height <= 16384) {
            return bad(format!(
                "image size {}x{} is out of range (1..=16384)",
                r.width, r.height
            ));
        }
        if !(r.fov_deg > 0.0 && r.fov_deg < 179.0) {
            return bad(format!("fov_deg {} must be in (0, 179)", r.fov_deg));
        }
        if !(r.radius.is_finite() && r.radius > 0.0) {
            return bad(format!("cameras.radius {} must be positive", r.radius));
        }
        if !(1..=16).contains(&r.samples) {
            return bad(format!("cameras.samples {} must be in 1..=16", r.samples));
        }
        if let Some(g) = &self.material.glossy {
            if !(g.roughness > 0.0 && g.roughness <= 1.0) {
                return bad(format!(
                    "glossy roughness {} must be in (0, 1]",
                    g.roughness
                ));
            }
        }
        let finite = |v: &[f32; 3]| v.iter().all(|x| x.is_finite() && *x >= 0.0);
        if !finite(&self.material.albedo) {
            return bad("albedo must be finite and non-negative".into());
        }
        for (i, l) in self.lights.iter().enumerate() {
            let ok = match l {
                Light::Point {
                    position,
                    intensity,
                } => position.iter().all(|x| x.is_finite()) && finite(intensity),
                Light::Directional {
                    direction,
                    irradiance,
                } => {
                    finite(irradiance)
                        && direction.iter().all(|x| x.is_finite())
                        && direction.iter().any(|&x| x != 0.0)
                }
            };
            if !ok {
                return bad(format!(
                    "light {i} has a non-finite, negative or zero parameter"
                ));
            }
        }
        match &self.mesh {
            MeshSpec::Sphere { detail, .. } | MeshSpec::Blob { detail, .. }
                if !(1..=256).contains(detail) =>
            {
                bad(format!("mesh detail {detail} must be in 1..=256"))
            }
            MeshSpec::Torus {
                segments, rings, ..
            } if !(3..=4096).contains(segments) || !(3..=4096).contains(rings) => {
                bad("torus segments and rings must be in 3..=4096".into())
            }
            _ => Ok(()),
        }
    }
}

/// The demo scene, compiled into the binary.
pub const DEMO_SCENE: &str = include_str!("demo.toml");
