//! Ray-traced rendering of a scene: primary visibility, then exactly the
//! effects the scene lists.

use super::flaws::Development;
use super::scene::{Effect, GlossyModel, Light, PatternKind, Scene};
use crate::capture::{Mesh, linear_to_srgb};
use crate::model::Camera;
use crate::raycast::{Bvh, Hit};
use glam::Vec3;
use std::f32::consts::PI;
use std::time::{Duration, Instant};

/// Work counters of one render; added up over views.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RenderStats {
    /// Camera rays cast.
    pub primary_rays: u64,
    /// Shadow rays cast (zero unless the scene lists `shadows`).
    pub shadow_rays: u64,
    /// Time in primary visibility (ray casting from the camera), when timed.
    pub visibility: Duration,
    /// Time per effect, indexed like [`Effect::ALL`], when timed.
    pub effects: [Duration; Effect::ALL.len()],
}

impl RenderStats {
    /// Adds another render's counters to this one.
    pub fn add(&mut self, o: &RenderStats) {
        self.primary_rays += o.primary_rays;
        self.shadow_rays += o.shadow_rays;
        self.visibility += o.visibility;
        for (a, b) in self.effects.iter_mut().zip(o.effects) {
            *a += b;
        }
    }
}

struct Clock {
    on: bool,
}

impl Clock {
    #[inline]
    fn time<R>(&self, acc: &mut Duration, f: impl FnOnce() -> R) -> R {
        if self.on {
            let t = Instant::now();
            let r = f();
            *acc += t.elapsed();
            r
        } else {
            f()
        }
    }
}

enum PreparedLight {
    Point { position: Vec3, intensity: Vec3 },
    Directional { to_light: Vec3, irradiance: Vec3 },
}

/// A scene ready to render: mesh, hierarchy, and the effects switched on.
pub struct Renderer<'a> {
    scene: &'a Scene,
    mesh: &'a Mesh,
    bvh: Bvh,
    lights: Vec<PreparedLight>,
    diffuse: bool,
    glossy: bool,
    shadows: bool,
    ambient: bool,
    /// Offset of secondary rays, relative to the scene's size.
    eps: f32,
    /// Time each effect (costs a clock read per effect and sample).
    pub timed: bool,
}

impl<'a> Renderer<'a> {
    /// Prepares a scene's mesh for rendering.
    pub fn new(scene: &'a Scene, mesh: &'a Mesh) -> Renderer<'a> {
        let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
        let bb = mesh.bounds();
        let diag = (bb.max - bb.min).length().max(1e-6);
        let lights = scene
            .lights
            .iter()
            .map(|l| match l {
                Light::Point {
                    position,
                    intensity,
                } => PreparedLight::Point {
                    position: Vec3::from(*position),
                    intensity: Vec3::from(*intensity),
                },
                Light::Directional {
                    direction,
                    irradiance,
                } => PreparedLight::Directional {
                    to_light: Vec3::from(*direction).normalize(),
                    irradiance: Vec3::from(*irradiance),
                },
            })
            .collect();
        Renderer {
            scene,
            mesh,
            bvh,
            lights,
            diffuse: scene.has(Effect::Diffuse),
            glossy: scene.has(Effect::Glossy),
            shadows: scene.has(Effect::Shadows),
            ambient: scene.has(Effect::Ambient),
            eps: 1e-4 * diag,
            timed: false,
        }
    }

    /// The closest surface along a ray (for tests and the capture checks).
    pub fn trace(&self, origin: Vec3, dir: Vec3) -> Option<Hit> {
        self.bvh.closest(origin, dir, 0.0, f32::INFINITY)
    }

    /// Renders one view as 8-bit sRGB RGBA, alpha = coverage.
    pub fn render(&self, cam: &Camera) -> (Vec<u8>, RenderStats) {
        let (w, h) = (cam.width as usize, cam.height as usize);
        let mut out = vec![0u8; w * h * 4];
        let mut stats = RenderStats::default();
        for (y, row) in out.chunks_mut(w * 4).enumerate() {
            self.render_row(cam, y, row, &mut stats);
        }
        (out, stats)
    }

    /// Renders row `y` into `row` (width × 4 bytes).
    pub fn render_row(&self, cam: &Camera, y: usize, row: &mut [u8], stats: &mut RenderStats) {
        self.render_row_developed(cam, y, row, stats, &Development::identity());
    }

    /// Renders row `y` of a photo developed by `dev` (its exposure and
    /// noise, applied to the linear values before the 8-bit encode).
    pub(super) fn render_row_developed(
        &self,
        cam: &Camera,
        y: usize,
        row: &mut [u8],
        stats: &mut RenderStats,
        dev: &Development,
    ) {
        let w = cam.width as usize;
        let h = cam.height as usize;
        let (exposed, noisy) = (dev.exposed(), dev.noisy());
        let s = self.scene.cameras.samples.max(1);
        let n = (s * s) as f32;
        let clock = Clock { on: self.timed };
        let origin = cam.center().as_vec3();
        let bg = self.scene.background.map(Vec3::from);
        for (x, px) in row.chunks_mut(4).enumerate() {
            let mut sum = Vec3::ZERO;
            let mut hits = 0u32;
            for j in 0..s {
                for i in 0..s {
                    let fx = x as f64 + (i as f64 + 0.5) / s as f64;
                    let fy = y as f64 + (j as f64 + 0.5) / s as f64;
                    let dir = cam.ray_dir(fx, fy).as_vec3();
                    stats.primary_rays += 1;
                    let hit = clock.time(&mut stats.visibility, || {
                        self.bvh.closest(origin, dir, 0.0, f32::INFINITY)
                    });
                    if let Some(hit) = hit {
                        hits += 1;
                        sum += self.shade(&hit, dir, &clock, stats);
                    }
                }
            }
            let mut colour = match bg {
                Some(bg) => (sum + bg * (n - hits as f32)) / n,
                None if hits > 0 => sum / hits as f32,
                None => Vec3::ZERO,
            };
            if exposed {
                colour = clock.time(&mut stats.effects[Effect::Exposure.index()], || {
                    dev.expose(colour, x, y, w, h)
                });
            }
            if noisy {
                colour = clock.time(&mut stats.effects[Effect::SensorNoise.index()], || {
                    dev.add_noise(colour, y * w + x)
                });
            }
            let enc = |v: f32| (linear_to_srgb(v) * 255.0).round() as u8;
            px[0] = enc(colour.x);
            px[1] = enc(colour.y);
            px[2] = enc(colour.z);
            px[3] = (hits as f32 / n * 255.0).round() as u8;
        }
    }

    fn albedo(&self, p: Vec3) -> Vec3 {
        let m = &self.scene.material;
        let base = Vec3::from(m.albedo);
        let Some(pat) = &m.pattern else { return base };
        let q = p * pat.scale;
        let second = match pat.kind {
            PatternKind::Checker => {
                (q.x.floor() + q.y.floor() + q.z.floor()).rem_euclid(2.0) >= 1.0
            }
            PatternKind::Stripes => q.z.floor().rem_euclid(2.0) >= 1.0,
        };
        if second { Vec3::from(pat.albedo) } else { base }
    }

    fn shade(&self, hit: &Hit, dir: Vec3, clock: &Clock, stats: &mut RenderStats) -> Vec3 {
        let tri = self.mesh.triangles[hit.triangle as usize];
        let [a, b, c] = tri.map(|v| self.mesh.positions[v as usize]);
        let [na, nb, nc] = tri.map(|v| self.mesh.normals[v as usize]);
        let w0 = 1.0 - hit.u - hit.v;
        let p = a * w0 + b * hit.u + c * hit.v;
        let v = -dir;
        let mut ng = (b - a).cross(c - a).normalize_or_zero();
        let mut ns = (na * w0 + nb * hit.u + nc * hit.v).normalize_or(ng);
        // Two-sided: open meshes are seen from behind too.
        if ng.dot(v) < 0.0 {
            ng = -ng;
            ns = -ns;
        }
        let shadow_origin = if self.shadows {
            // Shadow-terminator offset (Hanika 2021): lift the point onto the
            // tangent planes the vertex normals imply, so a coarse mesh with
            // smooth normals does not shadow itself in facet-shaped steps.
            let flip = if ns.dot(na * w0 + nb * hit.u + nc * hit.v) < 0.0 {
                -1.0
            } else {
                1.0
            };
            let lift = |x: Vec3, n: Vec3| {
                let n = n * flip;
                (p - x).dot(n).min(0.0) * n
            };
            p - (w0 * lift(a, na) + hit.u * lift(b, nb) + hit.v * lift(c, nc)) + ng * self.eps
        } else {
            p
        };
        let albedo = self.albedo(p);
        let mut col = Vec3::ZERO;
        let [t_diffuse, t_glossy, t_shadows, t_ambient, ..] = &mut stats.effects;
        for light in &self.lights {
            let (l, dist, e) = match light {
                PreparedLight::Point {
                    position,
                    intensity,
                } => {
                    let d = *position - p;
                    let dist = d.length();
                    (d / dist, dist, *intensity / (dist * dist))
                }
                PreparedLight::Directional {
                    to_light,
                    irradiance,
                } => (*to_light, f32::INFINITY, *irradiance),
            };
            let ndl = ns.dot(l);
            if ndl <= 0.0 || ng.dot(l) <= 0.0 {
                continue;
            }
            if self.shadows {
                stats.shadow_rays += 1;
                let blocked = clock.time(t_shadows, || {
                    self.bvh
                        .occluded(shadow_origin, l, 0.0, dist * (1.0 - 1e-5))
                });
                if blocked {
                    continue;
                }
            }
            if self.diffuse {
                col += clock.time(t_diffuse, || albedo / PI * e * ndl);
            }
            if self.glossy {
                col += clock.time(t_glossy, || self.specular(ns, v, l) * e * ndl);
            }
        }
        if self.ambient {
            col += clock.time(t_ambient, || {
                albedo * Vec3::from(self.scene.ambient.unwrap_or_default())
            });
        }
        col
    }

    /// The glossy BRDF value for normal `n`, view `v` and light `l`.
    fn specular(&self, n: Vec3, v: Vec3, l: Vec3) -> Vec3 {
        let Some(g) = &self.scene.material.glossy else {
            return Vec3::ZERO;
        };
        let ks = Vec3::from(g.specular);
        let h = (v + l).normalize_or_zero();
        let ndh = n.dot(h).max(0.0);
        let ndv = n.dot(v).max(1e-4);
        let ndl = n.dot(l).max(1e-4);
        let alpha = (g.roughness * g.roughness).max(1e-4);
        match g.model {
            GlossyModel::Ggx => {
                let a2 = alpha * alpha;
                let d = a2 / (PI * (ndh * ndh * (a2 - 1.0) + 1.0).powi(2));
                let g1 = |x: f32| 2.0 * x / (x + (a2 + (1.0 - a2) * x * x).sqrt());
                let vdh = v.dot(h).clamp(0.0, 1.0);
                let f = ks + (Vec3::ONE - ks) * (1.0 - vdh).powi(5);
                f * (d * g1(ndv) * g1(ndl) / (4.0 * ndv * ndl))
            }
            GlossyModel::BlinnPhong => {
                let e = 2.0 / (alpha * alpha) - 2.0;
                ks * ((e + 8.0) / (8.0 * PI) * ndh.powf(e))
            }
        }
    }
}
