//! Visibility and surface resampling: every training photo sampled onto
//! every texel (paper §3.1, Eq. 3), shared by encoder variants.

use super::poses::PoseFit;
use super::progress::progress;
use super::views::ViewSet;
use super::visibility::{self, DepthBuffer, ViewSample};
use super::{EncodeError, Options, Result, SampleOptions, TexelRule};
use crate::capture::Mesh;
use crate::capture::{Capture, Photo};
use crate::model::Camera;
use crate::model::{texel_barycentrics, texel_count};
use glam::Vec3;
use half::f16;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The photos sampled onto the surface: the part of encoding that does not
/// depend on the partition, the view grid, the terms or the factoring, so
/// variants of those can share it.
pub struct Sampled {
    /// The mesh the samples index: the capture's, then the twins of the
    /// triangles seen from behind (see `encode::sides`).
    pub mesh: Mesh,
    /// How many twins it got.
    pub back_sides: usize,
    /// The share of the mesh's area that at least one training photo sees
    /// (a visible texel with foreground alpha, K above the part-visible threshold).
    pub seen_area_share: f64,
    /// Each triangle's size class.
    pub triangle_class: Vec<u8>,
    /// Each triangle's texels per side.
    pub texels_per_side: Vec<u32>,
    /// The options the samples were made with.
    pub options: SampleOptions,
    pub(super) samples: Arc<Vec<Vec<ViewSample>>>,
    pub(super) fallback: Arc<Vec<Vec<[f32; 3]>>>,
    /// Per training photo, the linear gain per channel divided out of its
    /// samples (empty unless `SampleOptions::exposure`).
    pub exposure_gains: Vec<[f32; 3]>,
    /// The training cameras the samples were taken with: the capture's, or
    /// refined against their masks (`SampleOptions::refine_poses`).
    pub train: Vec<Camera>,
    /// Per training photo, what the pose refinement did (empty without it).
    pub pose_fits: Vec<PoseCorrection>,
    /// Triangle × photo sample sets kept.
    pub view_samples: usize,
    /// Size classes and texel points.
    pub setup: Duration,
    /// ID/depth buffers, K and texel sampling.
    pub visibility: Duration,
}

/// What the pose refinement did to one training photo's camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseCorrection {
    /// RMS distance in pixels between where the given and the refined
    /// camera put the mesh's vertices.
    pub moved_px: f64,
    /// RMS distance of the mesh's outline to the photo's mask contour, in
    /// pixels, before the refinement.
    pub outline_before_px: f64,
    /// The same after it.
    pub outline_after_px: f64,
}

impl Sampled {
    /// Triangle `t`'s samples, one per training photo that sees it.
    pub fn view_samples(&self, t: usize) -> &[ViewSample] {
        &self.samples[t]
    }

    /// Per texel of triangle `t`, the median over its valid samples of each
    /// channel (linear RGB; black where no photo saw it): a view-independent texture.
    pub fn texel_median(&self, t: usize) -> Vec<[f32; 3]> {
        let list = &self.samples[t];
        let n = texel_count(self.texels_per_side[t]) as usize;
        let rgb: Vec<Vec<f32>> = list.iter().map(ViewSample::colour_f32).collect();
        let mut v: Vec<f32> = Vec::with_capacity(list.len());
        (0..n)
            .map(|i| {
                let mut out = [0f32; 3];
                for (ch, o) in out.iter_mut().enumerate() {
                    v.clear();
                    v.extend(
                        list.iter()
                            .zip(&rgb)
                            .filter(|(s, _)| s.valid[i])
                            .map(|(_, c)| c[3 * i + ch]),
                    );
                    if !v.is_empty() {
                        // The element a sort would put at len / 2 (the order
                        // is total, so the same value), without the sort.
                        let mid = v.len() / 2;
                        *o = *v.select_nth_unstable_by(mid, f32::total_cmp).1;
                    }
                }
                out
            })
            .collect()
    }
}

/// Visibility and surface resampling: every training photo sampled onto every texel.
pub fn sample(capture: &Capture, opts: &Options) -> Result<Sampled> {
    let setup = Setup::new(capture, opts)?;
    let t1 = Instant::now();
    let (samples, fits) = setup.samples(capture, opts, None)?;
    let (train, pose_fits) = poses(capture, fits);
    let mut samples = samples;
    let view_samples = samples.iter().map(Vec::len).sum();
    let seen: Vec<bool> = samples.iter().map(|l| !l.is_empty()).collect();
    let exposure_gains = if opts.sample.exposure {
        super::exposure::compensate(&mut samples, capture.train.len())
    } else {
        Vec::new()
    };
    let survey = Survey {
        setup,
        train,
        pose_fits,
        exposure_gains,
        seen_area_share: 0.0,
        sets: Vec::new(),
        view_samples,
        visibility: Duration::ZERO,
    };
    let survey = survey.checked(capture, &seen)?;
    survey.complete(capture, opts, samples, t1)
}

/// Size classes and texel points: what sampling needs before any photo.
pub(crate) struct Setup {
    mesh: Mesh,
    back_sides: usize,
    face_normals: Vec<Vec3>,
    triangle_class: Vec<u8>,
    tps: Vec<u32>,
    texel_points: Vec<Vec<Vec3>>,
    candidates: Vec<u32>,
    time: Duration,
}

/// What a first pass over the photos finds for the whole capture, so that
/// the surface can then be sampled in parts: the refined poses, the
/// exposure gains (from every triangle's voting texels, `exposure::Votes`,
/// the only ones it keeps), the seen share and the sample sets per triangle.
pub(crate) struct Survey {
    setup: Setup,
    pub(super) train: Vec<Camera>,
    pose_fits: Vec<PoseCorrection>,
    exposure_gains: Vec<[f32; 3]>,
    seen_area_share: f64,
    /// Per triangle, the photos that sample it.
    pub(super) sets: Vec<u32>,
    view_samples: usize,
    visibility: Duration,
}

/// A survey's findings, as a file holds them.
pub(crate) struct SurveyData {
    pub(crate) poses: Vec<(glam::DMat3, glam::DVec3)>,
    pub(crate) pose_fits: Vec<PoseCorrection>,
    pub(crate) exposure_gains: Vec<[f32; 3]>,
    pub(crate) seen_area_share: f64,
    pub(crate) sets: Vec<u32>,
    pub(crate) view_samples: usize,
    pub(crate) visibility: Duration,
}

impl Survey {
    /// The first pass.
    pub(crate) fn new(capture: &Capture, opts: &Options) -> Result<Survey> {
        let setup = Setup::new(capture, opts)?;
        let t1 = Instant::now();
        let mut votes =
            super::exposure::Votes::new(setup.mesh.triangles.len(), capture.train.len());
        let fits = setup.photo_pass(capture, opts, None, |t, s| votes.push(t as usize, &s))?;
        let (train, pose_fits) = poses(capture, fits);
        let sets: Vec<u32> = votes.sets().map(|n| n as u32).collect();
        let seen: Vec<bool> = sets.iter().map(|&n| n > 0).collect();
        let exposure_gains = if opts.sample.exposure {
            votes.gains(capture.train.len())
        } else {
            Vec::new()
        };
        drop(votes);
        let survey = Survey {
            setup,
            train,
            pose_fits,
            exposure_gains,
            seen_area_share: 0.0,
            view_samples: sets.iter().map(|&n| n as usize).sum(),
            sets,
            visibility: t1.elapsed(),
        };
        survey.checked(capture, &seen)
    }

    /// What the first pass found, to be written down and read back by
    /// [`Survey::import`]: the refined poses (rotation, translation per
    /// photo), what the refinement did, the gains, the seen share, the
    /// sample sets per triangle, the sample count, the pass's seconds.
    pub(crate) fn export(&self) -> SurveyData {
        SurveyData {
            poses: self
                .train
                .iter()
                .map(|c| (c.rotation, c.translation))
                .collect(),
            pose_fits: self.pose_fits.clone(),
            exposure_gains: self.exposure_gains.clone(),
            seen_area_share: self.seen_area_share,
            sets: self.sets.clone(),
            view_samples: self.view_samples,
            visibility: self.visibility,
        }
    }

    /// A survey from what [`Survey::export`] wrote for this capture and
    /// these options: the size classes computed again (they need no photo).
    pub(crate) fn import(capture: &Capture, opts: &Options, d: SurveyData) -> Result<Survey> {
        let setup = Setup::new(capture, opts)?;
        let triangles = setup.mesh.triangles.len();
        if d.poses.len() != capture.train.len() || d.sets.len() != triangles {
            return Err(EncodeError::Input(format!(
                "the survey has {} poses and {} triangles where the capture has {} photos and the mesh {}",
                d.poses.len(),
                d.sets.len(),
                capture.train.len(),
                triangles
            )));
        }
        let train = capture
            .train
            .iter()
            .zip(&d.poses)
            .map(|(c, &(rotation, translation))| Camera {
                rotation,
                translation,
                ..c.clone()
            })
            .collect();
        Ok(Survey {
            setup,
            train,
            pose_fits: d.pose_fits,
            exposure_gains: d.exposure_gains,
            seen_area_share: d.seen_area_share,
            sets: d.sets,
            view_samples: d.view_samples,
            visibility: d.visibility,
        })
    }

    /// The mesh the samples index (with back sides) and its texels per side.
    pub(crate) fn mesh(&self) -> (&Mesh, &[u32], usize) {
        (&self.setup.mesh, &self.setup.tps, self.setup.back_sides)
    }

    /// The samples of the `needed` triangles (the others' lists empty),
    /// with the poses and gains of the survey: for each, the samples
    /// [`sample`] gives it.
    pub(crate) fn sample(
        &self,
        capture: &Capture,
        opts: &Options,
        needed: &[bool],
    ) -> Result<Sampled> {
        let t1 = Instant::now();
        let posed = Capture {
            train: self.train.clone(),
            ..capture.clone()
        };
        let (mut samples, _) = self.setup.samples(&posed, opts, Some(needed))?;
        if opts.sample.exposure {
            super::exposure::divide(&mut samples, &self.exposure_gains);
        }
        let visibility = self.visibility;
        let mut out = Survey {
            setup: self.setup.clone(),
            train: self.train.clone(),
            pose_fits: self.pose_fits.clone(),
            exposure_gains: self.exposure_gains.clone(),
            seen_area_share: self.seen_area_share,
            sets: Vec::new(),
            view_samples: self.view_samples,
            visibility: Duration::ZERO,
        }
        .complete(capture, opts, samples, t1)?;
        out.visibility += visibility;
        Ok(out)
    }

    /// The share of the surface (by area) that some training photo sees:
    /// none means the masks are empty or the mesh sits elsewhere than the
    /// photos show it, and an encode would store an archive of nothing.
    fn checked(mut self, capture: &Capture, seen: &[bool]) -> Result<Survey> {
        let mesh = &self.setup.mesh;
        let area: Vec<f64> = mesh
            .triangles
            .iter()
            .map(|tri| {
                let [a, b, c] = tri.map(|v| mesh.positions[v as usize].as_dvec3());
                0.5 * (b - a).cross(c - a).length()
            })
            .collect();
        let total_area: f64 = area.iter().sum();
        let seen_area: f64 = (0..area.len())
            .filter(|&t| seen[t])
            .map(|t| area[t])
            .fold(0.0, |a, b| a + b);
        self.seen_area_share = if total_area > 0.0 {
            seen_area / total_area
        } else {
            0.0
        };
        if self.view_samples == 0 || self.seen_area_share == 0.0 {
            return Err(EncodeError::Input(format!(
                "{}: no training photo shows the mesh (no triangle is visible with a foreground \
                 alpha in any of {} photos): check that the alpha masks are not empty and that \
                 the mesh is registered with the cameras (`lfm capture info` reports the coverage)",
                capture.root.display(),
                capture.train.len()
            )));
        }
        Ok(self)
    }

    /// The samples filled and averaged into the fallback: the [`Sampled`].
    fn complete(
        self,
        capture: &Capture,
        opts: &Options,
        mut samples: Vec<Vec<ViewSample>>,
        t1: Instant,
    ) -> Result<Sampled> {
        let Setup {
            mesh,
            back_sides,
            face_normals,
            triangle_class,
            tps,
            time: setup,
            ..
        } = self.setup;
        let cams = &capture.train;
        if opts.sample.fill {
            samples.par_iter_mut().enumerate().for_each(|(t, list)| {
                let [a, b, c] = mesh.triangles[t].map(|v| mesh.positions[v as usize]);
                fill_invalid(list, cams, (a + b + c) / 3.0, b - a, face_normals[t]);
            });
        }
        let fallback: Vec<Vec<[f32; 3]>> = samples
            .iter()
            .enumerate()
            .map(|(t, list)| {
                let n = texel_count(tps[t]) as usize;
                (0..n)
                    .map(|i| {
                        let (mut acc, mut cnt) = ([0f32; 3], 0f32);
                        for s in list.iter().filter(|s| s.valid[i]) {
                            for ch in 0..3 {
                                acc[ch] += s.colour[i][ch].to_f32();
                            }
                            cnt += 1.0;
                        }
                        if cnt > 0.0 {
                            acc.map(|v| v / cnt)
                        } else {
                            [0.0; 3]
                        }
                    })
                    .collect()
            })
            .collect();
        Ok(Sampled {
            mesh,
            back_sides,
            seen_area_share: self.seen_area_share,
            triangle_class,
            texels_per_side: tps,
            options: opts.sample.clone(),
            samples: Arc::new(samples),
            fallback: Arc::new(fallback),
            exposure_gains: self.exposure_gains,
            train: self.train,
            pose_fits: self.pose_fits,
            view_samples: self.view_samples,
            setup,
            visibility: self.visibility + t1.elapsed(),
        })
    }
}

/// The refined cameras (the capture's without refinement) and what the
/// refinement did to each.
fn poses(capture: &Capture, fits: Vec<PoseFit>) -> (Vec<Camera>, Vec<PoseCorrection>) {
    let cams = &capture.train;
    let pts = &capture.mesh.positions;
    let pose_fits: Vec<PoseCorrection> = fits
        .iter()
        .zip(cams)
        .map(|(f, c)| PoseCorrection {
            moved_px: crate::model::reprojection_rms(c, &f.camera, pts),
            outline_before_px: f.before_px,
            outline_after_px: f.after_px,
        })
        .collect();
    let train: Vec<Camera> = if fits.is_empty() {
        cams.clone()
    } else {
        fits.into_iter().map(|f| f.camera).collect()
    };
    (train, pose_fits)
}

impl Clone for Setup {
    fn clone(&self) -> Self {
        Setup {
            mesh: self.mesh.clone(),
            back_sides: self.back_sides,
            face_normals: self.face_normals.clone(),
            triangle_class: self.triangle_class.clone(),
            tps: self.tps.clone(),
            texel_points: self.texel_points.clone(),
            candidates: self.candidates.clone(),
            time: self.time,
        }
    }
}

impl Setup {
    fn new(capture: &Capture, opts: &Options) -> Result<Setup> {
        opts.check()?;
        let cams = &capture.train;
        if cams.is_empty() {
            return Err(EncodeError::Input(format!(
                "{}: the capture has no training camera",
                capture.root.display()
            )));
        }
        if cams.len() > u32::MAX as usize / 2 {
            return Err(EncodeError::Input("too many cameras".into()));
        }
        let t0 = Instant::now();
        let (mesh, back_sides) = if opts.sample.two_sided {
            super::sides::with_back_sides(&capture.mesh, cams)
        } else {
            (capture.mesh.clone(), 0)
        };
        let owned = mesh;
        let mesh = &owned;
        let n_tris = mesh.triangles.len();
        let face_normals: Vec<Vec3> = (0..n_tris)
            .map(|t| {
                let [a, b, c] = mesh.triangles[t].map(|v| mesh.positions[v as usize]);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();

        // Size classes from each triangle's projected size in the photos that
        // it faces and that show it.
        let mut longest = vec![0f64; n_tris];
        let mut mean_sides: Vec<Vec<f32>> = vec![Vec::new(); n_tris];
        for cam in cams {
            let c = cam.center();
            for (t, tri) in mesh.triangles.iter().enumerate() {
                let corners = tri.map(|v| mesh.positions[v as usize].as_dvec3());
                let centroid = (corners[0] + corners[1] + corners[2]) / 3.0;
                if face_normals[t].as_dvec3().dot(c - centroid) <= 0.0 {
                    continue;
                }
                let Some(p) = corners
                    .iter()
                    .map(|&x| cam.project(x))
                    .collect::<Option<Vec<_>>>()
                else {
                    continue;
                };
                if !p.iter().any(|q| cam.in_image(*q)) {
                    continue;
                }
                let sides = [0, 1, 2].map(|k| (p[k] - p[(k + 1) % 3]).length());
                longest[t] = longest[t].max(sides.iter().copied().fold(0.0, f64::max));
                mean_sides[t].push(((sides[0] + sides[1] + sides[2]) / 3.0) as f32);
            }
        }
        let candidates: Vec<u32> = mean_sides.iter().map(|m| m.len() as u32).collect();
        let classes = &opts.sample.size_classes;
        let triangle_class: Vec<u8> = (0..n_tris)
            .map(|t| {
                let want = match opts.sample.texel_rule {
                    TexelRule::Sharpest => (longest[t] * opts.sample.texel_density as f64).ceil(),
                    TexelRule::Median => {
                        let m = &mut mean_sides[t];
                        m.sort_by(f32::total_cmp);
                        let l = m.get(m.len() / 2).copied().unwrap_or(0.0) as f64;
                        (l * opts.sample.texel_density as f64).round()
                    }
                } as u32;
                classes
                    .iter()
                    .position(|&s| s >= want)
                    .unwrap_or(classes.len() - 1) as u8
            })
            .collect();
        let tps: Vec<u32> = triangle_class
            .iter()
            .map(|&c| classes[c as usize])
            .collect();
        let texel_points: Vec<Vec<Vec3>> = (0..n_tris)
            .map(|t| {
                let [a, b, c] = mesh.triangles[t].map(|v| mesh.positions[v as usize]);
                texel_barycentrics(tps[t])
                    .iter()
                    .map(|w| a * w[0] + b * w[1] + c * w[2])
                    .collect()
            })
            .collect();
        Ok(Setup {
            mesh: owned,
            back_sides,
            face_normals,
            triangle_class,
            tps,
            texel_points,
            candidates,
            time: t0.elapsed(),
        })
    }

    /// The mesh sampled (with back sides), texels per side, back sides,
    /// and per triangle the photos it faces and falls in (an upper bound
    /// of those that sample it).
    pub(crate) fn plan(
        capture: &Capture,
        opts: &Options,
    ) -> Result<(Mesh, Vec<u32>, usize, Vec<u32>)> {
        let s = Setup::new(capture, opts)?;
        Ok((s.mesh, s.tps, s.back_sides, s.candidates))
    }

    /// One pass over the photos, one at a time per thread: each photo's
    /// pose refined against its mask when asked (and no pose is
    /// refined when sampling only `needed` triangles, which come with the
    /// refined cameras), then every (needed) triangle it shows sampled;
    /// Each sample goes to `take`, per triangle in photo order.
    fn photo_pass(
        &self,
        capture: &Capture,
        opts: &Options,
        needed: Option<&[bool]>,
        mut take: impl FnMut(u32, ViewSample),
    ) -> Result<Vec<PoseFit>> {
        let mesh = &self.mesh;
        let n_tris = mesh.triangles.len();
        let cams = &capture.train;
        let label = if needed.is_some() {
            "sampling"
        } else {
            "visibility"
        };
        let bar = progress(opts.progress, cams.len() as u64, label);
        let edges =
            (opts.sample.refine_poses && needed.is_none()).then(|| capture.mesh.edge_table());
        type PerCamera = (Vec<(u32, ViewSample)>, Option<PoseFit>);
        // A few photos per thread at a time, handed on in photo order, so
        // that what waits to be handed on stays a few photos' worth.
        let chunk = 2 * rayon::current_num_threads().max(1);
        let index: Vec<usize> = (0..cams.len()).collect();
        let mut fits = Vec::new();
        for group in index.chunks(chunk) {
            let per_camera: Vec<Result<PerCamera>> = group
                .par_iter()
                .map(|&ci| {
                    let cam = &cams[ci];
                    let img = cam.load_image()?;
                    // The pose the photo is sampled with: refined against
                    // its mask when asked.
                    let fit = edges
                        .as_ref()
                        .map(|e| super::poses::refine(cam, &img, &capture.mesh, e));
                    let cam = fit.as_ref().map_or(cam, |f| &f.camera);
                    let buf = DepthBuffer::rasterize(cam, &mesh.positions, &mesh.triangles);
                    let mut out = Vec::new();
                    for t in (0..n_tris).filter(|&t| needed.is_none_or(|n| n[t])) {
                        if let Some(s) = visibility::sample_triangle(
                            cam,
                            ci as u32,
                            &img,
                            &buf,
                            self.face_normals[t],
                            &self.texel_points[t],
                            opts.sample.rule,
                        ) {
                            if s.k > opts.sample.k_part {
                                out.push((t as u32, s));
                            }
                        }
                    }
                    bar.inc(1);
                    Ok((out, fit))
                })
                .collect();
            for r in per_camera {
                let (list, fit) = r?;
                for (t, s) in list {
                    take(t, s);
                }
                fits.extend(fit);
            }
        }
        bar.finish_and_clear();
        Ok(fits)
    }

    /// Every (needed) triangle's samples, per triangle in photo order.
    fn samples(
        &self,
        capture: &Capture,
        opts: &Options,
        needed: Option<&[bool]>,
    ) -> Result<(Vec<Vec<ViewSample>>, Vec<PoseFit>)> {
        let mut samples: Vec<Vec<ViewSample>> =
            (0..self.mesh.triangles.len()).map(|_| Vec::new()).collect();
        let fits = self.photo_pass(capture, opts, needed, |t, s| samples[t as usize].push(s))?;
        Ok((samples, fits))
    }
}

/// Fills each view's invalid texels of one triangle from the views that
/// see that texel: per texel, the views valid there are Delaunay-triangulated
/// by direction (in the triangle's tangent frame, as Eq. 4 does for an
/// element) and the missing view is interpolated at its own direction. A
/// view that sees most of a triangle but loses a few texels to an occluder
/// or the silhouette then keeps its view-dependent colour there, instead of
/// the cell blend dropping it for those texels alone. Texels that share a
/// validity pattern share one triangulation.
fn fill_invalid(list: &mut [ViewSample], cams: &[Camera], centre: Vec3, side: Vec3, normal: Vec3) {
    let Some(texels) = list.first().map(|s| s.valid.len()) else {
        return;
    };
    let tx = side.normalize_or_zero();
    let ty = normal.cross(tx);
    let pos: Vec<[f64; 2]> = list
        .iter()
        .map(|s| {
            let d = (cams[s.camera as usize].center().as_vec3() - centre).normalize_or_zero();
            [
                ((d.dot(tx) + 1.0) * 0.5) as f64,
                ((d.dot(ty) + 1.0) * 0.5) as f64,
            ]
        })
        .collect();
    let mut groups: std::collections::HashMap<Vec<bool>, Vec<usize>> = Default::default();
    for i in 0..texels {
        let pattern: Vec<bool> = list.iter().map(|s| s.valid[i]).collect();
        if pattern.iter().any(|&v| v) && !pattern.iter().all(|&v| v) {
            groups.entry(pattern).or_default().push(i);
        }
    }
    if groups.is_empty() {
        return;
    }
    for s in list.iter_mut() {
        s.filled = vec![false; texels];
    }
    for (pattern, members) in groups {
        let mut set = ViewSet::new();
        for (k, &ok) in pattern.iter().enumerate() {
            if ok {
                set.add(k as u32, pos[k]);
            }
        }
        for (j, &ok) in pattern.iter().enumerate() {
            if ok {
                continue;
            }
            let blend = set.blend(pos[j]);
            for &i in &members {
                let mut acc = [0f32; 3];
                for &(k, w) in &blend {
                    let c = list[k as usize].colour[i];
                    for ch in 0..3 {
                        acc[ch] += w * c[ch].to_f32();
                    }
                }
                list[j].colour[i] = acc.map(f16::from_f32);
                list[j].filled[i] = true;
            }
        }
    }
}
