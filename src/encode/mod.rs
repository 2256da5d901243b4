//! The encoder: capture → visibility → surface resampling → partition → view
//! resampling → non-uniform factoring → [`Model`].
//!
//! Stages, each in its own file: [`visibility`] (ID/depth buffers, K,
//! validity, bilinear texel samples), [`partition`] (edge or vertex weights,
//! local frames), [`views`] (Delaunay view resampling), [`factor`] (power
//! iteration). This file chooses size classes and term counts and runs the
//! stages in order, in parallel over cameras and then over elements.

pub mod factor;
pub mod partition;
pub mod views;
pub mod visibility;

use crate::capture::Photo;
use crate::capture::{Capture, CaptureError};
use crate::model::{
    Element, ElementMaps, Geometry, LightField, Model, Partition, Term, rgb_to_ycrcb,
    texel_barycentrics, texel_count, view_taps, ycrcb_to_rgb,
};
use crate::raycast::Bvh;
use factor::{Factors, PowerOptions, power_iteration};
use glam::Vec3;
use half::f16;
use rayon::prelude::*;
use std::sync::Arc;
use std::time::{Duration, Instant};
use views::{Blend, ViewSet};
use visibility::{DepthBuffer, ViewSample};

/// Result alias of this module.
pub type Result<T, E = EncodeError> = std::result::Result<T, E>;

/// What can stop an encode.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum EncodeError {
    /// A photo or the mesh could not be read.
    #[error(transparent)]
    Capture(#[from] CaptureError),
    /// The options are inconsistent.
    #[error("invalid option: {0}")]
    Options(String),
    /// The capture cannot be encoded (e.g. no training camera).
    #[error("{0}")]
    Input(String),
    /// A report or bench step failed (an image or plot that cannot be
    /// encoded, a model that does not survive the archive round trip).
    #[error("{0}")]
    Report(String),
}

/// How many terms each element gets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TermsRule {
    /// K terms for Y everywhere.
    Uniform,
    /// The paper's rule: more terms where the bi-triangle's average Y marks a
    /// highlight or a shadow (see [`HIGHLIGHT_SHARE`]), fewer where it is most
    /// ordinary, K on average.
    Brightness,
    /// Add terms until the Y residual meets this PSNR (dB), up to `max_terms`.
    Psnr(f64),
}

/// How element matrices are factored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Factoring {
    /// Power iteration with deflation (the paper's choice, after Camahort).
    Power,
    /// The exact truncated SVD: the reference, much slower on large matrices.
    Svd,
    /// Non-negative matrix factorisation (Lee–Seung multiplicative updates)
    /// of the R, G and B matrices, uniform terms (as in the paper).
    Nmf,
}

/// The share of elements, by deviation of their mean Y from the median, that
/// count as highlight/shadow (and the same share, least deviating, that gets
/// a term fewer under the brightness rule). A quarter keeps the mean K exact
/// and matches the paper's two-group split in spirit: the groups are chosen
/// from the data's own brightness distribution, not a fixed level.
pub const HIGHLIGHT_SHARE: f64 = 0.25;

/// Encoder settings; `Default` gives the values the README states.
#[derive(Debug, Clone)]
pub struct Options {
    /// Edge (paper) or vertex (Chen et al.) partition.
    pub partition: Partition,
    /// K above this: full-visible (paper: 0.9).
    pub k_full: f32,
    /// K above this (and up to `k_full`): part-visible (paper: 0.3).
    pub k_part: f32,
    /// View maps are `view_res × view_res` (16: beat 8 by about 1.5 dB on
    /// glossy data, while 32 quadruples view-map bytes).
    pub view_res: u32,
    /// K: uniform terms, or the mean under the brightness rule; also the
    /// largest K the report shows.
    pub terms: usize,
    /// How K varies per element.
    pub rule: TermsRule,
    /// Cap for the PSNR rule.
    pub max_terms: usize,
    /// Eq. 5 threshold: a part-visible view whose valid texels the current
    /// views mispredict by more than this mean absolute linear difference is
    /// added. 0.02 is about five 8-bit levels in mid-tones: above photo noise
    /// and quantisation, below the change a highlight makes.
    pub part_threshold: f32,
    /// Texels per pixel along a triangle's longest side in its sharpest view.
    pub texel_density: f32,
    /// Available texels-per-side classes, increasing.
    pub size_classes: Vec<u32>,
    /// Power iteration or the exact SVD.
    pub factoring: Factoring,
    /// Power iteration.
    pub power: PowerOptions,
    /// Progress bars on stderr.
    pub progress: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            partition: Partition::Edge,
            k_full: 0.9,
            k_part: 0.3,
            view_res: 16,
            terms: 4,
            rule: TermsRule::Uniform,
            max_terms: 8,
            part_threshold: 0.02,
            // Half a texel per pixel: bilinear sampling already averages
            // neighbouring pixels, and the matrix rows stay near the view
            // grid's 256 columns, where factoring compresses best.
            texel_density: 0.5,
            size_classes: vec![2, 4, 8, 16, 32],
            factoring: Factoring::Power,
            power: PowerOptions::default(),
            progress: false,
        }
    }
}

impl Options {
    fn check(&self) -> Result<()> {
        let bad = |m: &str| Err(EncodeError::Options(m.to_string()));
        if !(0.0..1.0).contains(&self.k_part) || !(self.k_part..=1.0).contains(&self.k_full) {
            return bad("visibility thresholds need 0 <= k_part < 1 and k_part <= k_full <= 1");
        }
        if !(2..=128).contains(&self.view_res) {
            return bad("view resolution must be in 2..=128");
        }
        if self.terms == 0 || self.terms > 64 || self.max_terms == 0 || self.max_terms > 64 {
            return bad("terms must be in 1..=64");
        }
        if self.size_classes.is_empty()
            || self.size_classes.windows(2).any(|w| w[0] >= w[1])
            || self.size_classes[0] == 0
        {
            return bad("size classes must be positive and increasing");
        }
        if !(self.texel_density > 0.0 && self.texel_density.is_finite()) {
            return bad("texel density must be positive");
        }
        if self.factoring == Factoring::Nmf && self.rule != TermsRule::Uniform {
            return bad("NMF takes uniform terms (its factors are not ordered by energy)");
        }
        if let TermsRule::Psnr(db) = self.rule {
            if !(db.is_finite() && db > 0.0) {
                return bad("the PSNR target must be a positive number of dB");
            }
        }
        Ok(())
    }

    /// Terms [Y, Cr, Cb] for an element under `rule` with mean `k`:
    /// `class` is +1 (highlight/shadow), 0, or −1 (least deviating).
    pub fn terms_for(&self, k: usize, class: i8, psnr_terms: usize) -> [usize; 3] {
        let y = match self.rule {
            TermsRule::Uniform => k,
            TermsRule::Brightness => match class {
                1 => k + 1,
                -1 => k.saturating_sub(1).max(1),
                _ => k,
            },
            TermsRule::Psnr(_) => psnr_terms,
        };
        // NMF factors R, G and B alike; YCrCb chroma gets half the terms.
        if self.factoring == Factoring::Nmf {
            return [y, y, y];
        }
        let c = y.div_ceil(2);
        [y, c, c]
    }
}

/// Wall time per stage.
#[derive(Debug, Clone, Default)]
pub struct Timings {
    /// Size classes and element construction.
    pub setup: Duration,
    /// ID/depth buffers, K and texel sampling (all photos).
    pub visibility: Duration,
    /// Delaunay view resampling and the part-visible test.
    pub view_resampling: Duration,
    /// Matrix assembly and power iteration.
    pub factoring: Duration,
    /// Wall seconds of `factoring` that report row k needed: the wall time in
    /// proportion to the thread time spent on assembly and on the terms up to
    /// that row's (measured per element and term; the threads share out
    /// elements evenly, so the proportion carries over to wall time).
    pub row_factoring_seconds: Vec<f64>,
}

/// Approximation error of one report row, summed over elements.
#[derive(Debug, Clone, Default)]
pub struct RowError {
    /// Sum of squared RGB errors over valid entries, normal elements.
    pub sse_normal: f64,
    /// Valid entries × 3 channels, normal elements.
    pub n_normal: u64,
    /// Sum of squared errors, highlight/shadow elements.
    pub sse_highlight: f64,
    /// Entries × 3, highlight/shadow elements.
    pub n_highlight: u64,
}

/// Everything an encode produces.
pub struct Encoded {
    /// The model, with the rule's terms at K = `options.terms`.
    pub model: Model,
    /// The unfactored resampled light field, for the upper-bound render.
    pub raw: RawField,
    /// Per element: +1 highlight/shadow, 0 normal, −1 least deviating.
    pub class: Vec<i8>,
    /// Per element, the Y terms the PSNR rule chose (0 for other rules).
    pub psnr_terms: Vec<usize>,
    /// Report rows K = 1..=terms: per-element term counts.
    pub row_terms: Vec<Vec<[usize; 3]>>,
    /// The K each report row stands for.
    pub row_k: Vec<usize>,
    /// Report rows: approximation error.
    pub row_error: Vec<RowError>,
    /// Stage times.
    pub timings: Timings,
    /// Texel samples kept (triangle × view pairs).
    pub view_samples: usize,
    /// Part-visible views that the Eq. 5 test added.
    pub part_views_added: usize,
    /// Part-visible views tried.
    pub part_views_tried: usize,
    /// The share of the mesh's area that at least one training photo sees.
    pub seen_area_share: f64,
}

/// Below this share of the surface seen, `lfm encode` warns: a capture
/// around an object misses little more than its underside, so seeing less
/// than half of it points at wrong masks or a misregistered mesh.
pub const SEEN_SHARE_WARNING: f64 = 0.5;

/// The unfactored field: each element's cell blends over its views, read
/// straight from the texel samples.
pub struct RawField {
    samples: Arc<Vec<Vec<ViewSample>>>,
    /// Per triangle and texel: mean linear RGB over its valid samples.
    fallback: Arc<Vec<Vec<[f32; 3]>>>,
    /// Per element, per view cell: the blend.
    blends: Vec<Vec<Blend>>,
    /// Per size class: slot weights per texel.
    weight_tables: Vec<Vec<[f32; 3]>>,
    triangle_class: Vec<u8>,
    triangle_elements: Vec<[u32; 3]>,
    view_res: u32,
}

impl RawField {
    /// Partition weight of element `e` at texel `i` of triangle `t` (summing
    /// slots that share the element, as a degenerate triangle's do).
    fn weight(&self, e: usize, t: usize, i: usize) -> f32 {
        let tab = &self.weight_tables[self.triangle_class[t] as usize][i];
        (0..3)
            .filter(|&k| self.triangle_elements[t][k] as usize == e)
            .map(|k| tab[k])
            .sum()
    }

    /// Resampled linear RGB of texel `i` of triangle `t` at view cell `c` of
    /// element `e`, before partition weighting, and whether any view was valid.
    fn value(&self, e: usize, t: usize, i: usize, c: usize) -> ([f32; 3], bool) {
        let mut acc = [0f32; 3];
        let mut wsum = 0f32;
        for &(cam, w) in &self.blends[e][c] {
            if let Ok(k) = self.samples[t].binary_search_by_key(&cam, |s| s.camera) {
                let s = &self.samples[t][k];
                if s.valid[i] {
                    for ch in 0..3 {
                        acc[ch] += w * s.colour[i][ch].to_f32();
                    }
                    wsum += w;
                }
            }
        }
        if wsum > 1e-6 {
            (acc.map(|v| v / wsum), true)
        } else {
            (self.fallback[t][i], false)
        }
    }
}

impl LightField for RawField {
    fn eval(
        &self,
        e: usize,
        _slot: usize,
        t: usize,
        taps: &[(u32, f32); 4],
        view: (f32, f32),
    ) -> [f32; 3] {
        let mut out = [0f32; 3];
        for (c, wc) in view_taps(self.view_res, view.0, view.1) {
            if wc == 0.0 {
                continue;
            }
            for &(i, wt) in taps {
                if wt == 0.0 {
                    continue;
                }
                let w = wc * wt * self.weight(e, t, i as usize);
                let (v, _) = self.value(e, t, i as usize, c as usize);
                for ch in 0..3 {
                    out[ch] += w * v[ch];
                }
            }
        }
        out
    }
}

fn progress(on: bool, len: u64, what: &str) -> indicatif::ProgressBar {
    let bar = if on {
        indicatif::ProgressBar::new(len)
    } else {
        indicatif::ProgressBar::hidden()
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(&format!(
            "{what:<16} {{bar:40}} {{pos}}/{{len}} eta {{eta}}"
        ))
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    bar
}

/// The photos sampled onto the surface: the part of encoding that does not
/// depend on the partition, the view grid, the terms or the factoring, so
/// variants of those can share it.
pub struct Sampled {
    /// The share of the mesh's area that at least one training photo sees
    /// (a visible texel with foreground alpha, K above the part-visible threshold).
    pub seen_area_share: f64,
    /// Each triangle's size class.
    pub triangle_class: Vec<u8>,
    /// Each triangle's texels per side.
    pub texels_per_side: Vec<u32>,
    size_classes: Vec<u32>,
    texel_density: f32,
    k_part: f32,
    samples: Arc<Vec<Vec<ViewSample>>>,
    fallback: Arc<Vec<Vec<[f32; 3]>>>,
    /// Triangle × photo sample sets kept.
    pub view_samples: usize,
    /// Size classes and texel points.
    pub setup: Duration,
    /// ID/depth buffers, K and texel sampling.
    pub visibility: Duration,
}

impl Sampled {
    /// Per texel of triangle `t`, the median over its valid samples of each
    /// channel (linear RGB; black where no photo saw it): a view-independent texture.
    pub fn texel_median(&self, t: usize) -> Vec<[f32; 3]> {
        let list = &self.samples[t];
        let n = texel_count(self.texels_per_side[t]) as usize;
        (0..n)
            .map(|i| {
                let mut out = [0f32; 3];
                for (ch, o) in out.iter_mut().enumerate() {
                    let mut v: Vec<f32> = list
                        .iter()
                        .filter(|s| s.valid[i])
                        .map(|s| s.colour[i][ch].to_f32())
                        .collect();
                    if !v.is_empty() {
                        v.sort_by(f32::total_cmp);
                        *o = v[v.len() / 2];
                    }
                }
                out
            })
            .collect()
    }
}

/// Encodes a capture's training views.
pub fn encode(capture: &Capture, opts: &Options) -> Result<Encoded> {
    let sampled = sample(capture, opts)?;
    encode_sampled(capture, &sampled, opts)
}

/// Visibility and surface resampling: every training photo sampled onto every texel.
pub fn sample(capture: &Capture, opts: &Options) -> Result<Sampled> {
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
    let mesh = &capture.mesh;
    let n_tris = mesh.triangles.len();
    let face_normals: Vec<Vec3> = (0..n_tris)
        .map(|t| {
            let [a, b, c] = mesh.triangles[t].map(|v| mesh.positions[v as usize]);
            (b - a).cross(c - a).normalize_or_zero()
        })
        .collect();

    // Size classes from each triangle's longest projected side in any photo that it faces.
    let mut longest = vec![0f64; n_tris];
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
            let side = (0..3)
                .map(|k| (p[k] - p[(k + 1) % 3]).length())
                .fold(0.0, f64::max);
            longest[t] = longest[t].max(side);
        }
    }
    let classes = &opts.size_classes;
    let triangle_class: Vec<u8> = longest
        .iter()
        .map(|&l| {
            let want = (l * opts.texel_density as f64).ceil() as u32;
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
    let bvh = Bvh::new(&mesh.positions, &mesh.triangles);
    let setup = t0.elapsed();

    // Visibility and surface resampling, one photo at a time per thread.
    let t1 = Instant::now();
    let bar = progress(opts.progress, cams.len() as u64, "visibility");
    let per_camera: Vec<Result<Vec<(u32, ViewSample)>>> = cams
        .par_iter()
        .enumerate()
        .map(|(ci, cam)| {
            let img = cam.load_image()?;
            let buf = DepthBuffer::render(cam, &bvh);
            let mut out = Vec::new();
            for t in 0..n_tris {
                if let Some(s) = visibility::sample_triangle(
                    cam,
                    ci as u32,
                    &img,
                    &buf,
                    face_normals[t],
                    &texel_points[t],
                ) {
                    if s.k > opts.k_part {
                        out.push((t as u32, s));
                    }
                }
            }
            bar.inc(1);
            Ok(out)
        })
        .collect();
    bar.finish_and_clear();
    let mut samples: Vec<Vec<ViewSample>> = (0..n_tris).map(|_| Vec::new()).collect();
    let mut view_samples = 0;
    for r in per_camera {
        for (t, s) in r? {
            samples[t as usize].push(s);
            view_samples += 1;
        }
    }
    // The share of the surface (by area) that some training photo sees:
    // none means the masks are empty or the mesh sits elsewhere than the
    // photos show it, and an encode would store an archive of nothing.
    let area: Vec<f64> = mesh
        .triangles
        .iter()
        .map(|tri| {
            let [a, b, c] = tri.map(|v| mesh.positions[v as usize].as_dvec3());
            0.5 * (b - a).cross(c - a).length()
        })
        .collect();
    let total_area: f64 = area.iter().sum();
    let seen_area: f64 = (0..n_tris)
        .filter(|&t| !samples[t].is_empty())
        .map(|t| area[t])
        .fold(0.0, |a, b| a + b);
    let seen_area_share = if total_area > 0.0 {
        seen_area / total_area
    } else {
        0.0
    };
    if view_samples == 0 || seen_area_share == 0.0 {
        return Err(EncodeError::Input(format!(
            "{}: no training photo shows the mesh (no triangle is visible with a foreground \
             alpha in any of {} photos): check that the alpha masks are not empty and that \
             the mesh is registered with the cameras (`lfm capture info` reports the coverage)",
            capture.root.display(),
            cams.len()
        )));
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
    let visibility_time = t1.elapsed();
    Ok(Sampled {
        seen_area_share,
        triangle_class,
        texels_per_side: tps,
        size_classes: classes.clone(),
        texel_density: opts.texel_density,
        k_part: opts.k_part,
        samples: Arc::new(samples),
        fallback: Arc::new(fallback),
        view_samples,
        setup,
        visibility: visibility_time,
    })
}

/// Encodes from shared samples: partition, view resampling and factoring.
/// `opts` must agree with the options the samples were made with on size
/// classes, texel density and `k_part`.
pub fn encode_sampled(capture: &Capture, sampled: &Sampled, opts: &Options) -> Result<Encoded> {
    opts.check()?;
    if opts.size_classes != sampled.size_classes
        || opts.texel_density != sampled.texel_density
        || opts.k_part != sampled.k_part
    {
        return Err(EncodeError::Options(
            "size classes, texel density and k_part must match the sampling's".into(),
        ));
    }
    let t_el = Instant::now();
    let mesh = &capture.mesh;
    let cams = &capture.train;
    let classes = &opts.size_classes;
    let tps = &sampled.texels_per_side;
    let triangle_class = &sampled.triangle_class;
    let samples = &sampled.samples;
    let edges = mesh.edge_table();
    let (elements, triangle_elements, triangle_slots) = partition::build_elements(
        opts.partition,
        &mesh.positions,
        &mesh.normals,
        &mesh.triangles,
        &edges,
        tps,
    );
    let setup = sampled.setup + t_el.elapsed();
    let visibility_time = sampled.visibility;
    let view_samples = sampled.view_samples;

    // View resampling per element.
    let t2 = Instant::now();
    let n = opts.view_res;
    let bar = progress(opts.progress, elements.len() as u64, "view resampling");
    let resampled: Vec<(Vec<Blend>, f32, usize, usize)> = elements
        .par_iter()
        .map(|el| {
            let r = resample_views(el, samples, cams, opts);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let part_tried = resampled.iter().map(|r| r.2).sum();
    let part_added = resampled.iter().map(|r| r.3).sum();
    let mean_y: Vec<f32> = resampled.iter().map(|r| r.1).collect();
    let blends: Vec<Vec<Blend>> = resampled.into_iter().map(|r| r.0).collect();
    let class = classify(&mean_y);
    let view_resampling = t2.elapsed();

    let weight_tables: Vec<Vec<[f32; 3]>> = classes
        .iter()
        .map(|&s| partition::weight_table(opts.partition, s))
        .collect();
    let raw = RawField {
        samples: Arc::clone(samples),
        fallback: Arc::clone(&sampled.fallback),
        blends,
        weight_tables,
        triangle_class: triangle_class.clone(),
        triangle_elements: triangle_elements.clone(),
        view_res: n,
    };

    // Matrices and factoring per element.
    let t3 = Instant::now();
    // Report rows K = 1..=terms. The PSNR rule has no K to vary, and NMF's
    // terms are not nested (a K-term NMF is not a prefix of a K+1-term
    // one): one row, at K = terms.
    let single = matches!(opts.rule, TermsRule::Psnr(_)) || opts.factoring == Factoring::Nmf;
    let kmax = if single { 1 } else { opts.terms };
    let row_k: Vec<usize> = if single {
        vec![opts.terms]
    } else {
        (1..=kmax).collect()
    };
    let bar = progress(opts.progress, elements.len() as u64, "factoring");
    let factored: Vec<FactoredElement> = elements
        .par_iter()
        .enumerate()
        .map(|(e, el)| {
            let r = factor_element(e, el, &raw, class[e], opts, &row_k);
            bar.inc(1);
            r
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let factoring = t3.elapsed();

    let total_cpu: f64 = factored.iter().map(|f| f.seconds).sum();
    let row_factoring_seconds: Vec<f64> = (0..row_k.len())
        .map(|k| {
            let cpu: f64 = factored.iter().map(|f| f.row_seconds[k]).sum();
            factoring.as_secs_f64()
                * if total_cpu > 0.0 {
                    cpu / total_cpu
                } else {
                    1.0
                }
        })
        .collect();
    let psnr_terms: Vec<usize> = factored.iter().map(|f| f.psnr_terms).collect();
    let row_terms: Vec<Vec<[usize; 3]>> = row_k
        .iter()
        .map(|&k| {
            (0..elements.len())
                .map(|e| opts.terms_for(k, class[e], psnr_terms[e]))
                .collect()
        })
        .collect();
    let mut row_error = vec![RowError::default(); row_k.len()];
    for f in &factored {
        for (acc, r) in row_error.iter_mut().zip(&f.errors) {
            acc.sse_normal += r.sse_normal;
            acc.n_normal += r.n_normal;
            acc.sse_highlight += r.sse_highlight;
            acc.n_highlight += r.n_highlight;
        }
    }
    let maps = factored.into_iter().map(|f| f.maps).collect();
    let geometry = Geometry {
        positions: mesh.positions.clone(),
        normals: mesh.normals.clone(),
        triangles: mesh.triangles.clone(),
        partition: opts.partition,
        elements,
        triangle_elements,
        triangle_slots,
        size_classes: classes.clone(),
        triangle_class: triangle_class.clone(),
        view_res: n,
        colour: if opts.factoring == Factoring::Nmf {
            crate::model::ColourSpace::Rgb
        } else {
            crate::model::ColourSpace::YCrCb
        },
    };
    Ok(Encoded {
        model: Model { geometry, maps },
        raw,
        class,
        psnr_terms,
        row_terms,
        row_k,
        row_error,
        timings: Timings {
            setup,
            visibility: visibility_time,
            view_resampling,
            factoring,
            row_factoring_seconds,
        },
        view_samples,
        part_views_added: part_added,
        part_views_tried: part_tried,
        seen_area_share: sampled.seen_area_share,
    })
}

/// One view of an element: its camera, projected position, best K, and
/// whether it is full-visible to any of the element's triangles.
struct ElementView {
    camera: u32,
    pos: [f64; 2],
    k: f32,
    full: bool,
}

/// Chooses an element's views (full-visible ones, then part-visible ones
/// that pass Eq. 5) and blends them onto the grid. Returns the blends, the
/// element's mean Y over its chosen views' valid texels, and the part-visible
/// views tried and added.
fn resample_views(
    el: &Element,
    samples: &[Vec<ViewSample>],
    cams: &[crate::capture::Camera],
    opts: &Options,
) -> (Vec<Blend>, f32, usize, usize) {
    let [fx, fy, fz] = el.frame;
    let mut views: Vec<ElementView> = Vec::new();
    for &t in &el.triangles {
        for s in &samples[t as usize] {
            let d = (cams[s.camera as usize].center().as_vec3() - el.centre).normalize_or_zero();
            // Back-facing in the element's frame: not part of its light field.
            if d.dot(fz) <= 0.0 {
                continue;
            }
            let full = s.k > opts.k_full;
            match views.iter_mut().find(|v| v.camera == s.camera) {
                Some(v) => {
                    v.k = v.k.max(s.k);
                    v.full |= full;
                }
                None => views.push(ElementView {
                    camera: s.camera,
                    pos: [
                        ((d.dot(fx) + 1.0) * 0.5) as f64,
                        ((d.dot(fy) + 1.0) * 0.5) as f64,
                    ],
                    k: s.k,
                    full,
                }),
            }
        }
    }
    views.sort_by_key(|v| v.camera);
    let mut set = ViewSet::new();
    let mut chosen: Vec<u32> = Vec::new();
    for v in views.iter().filter(|v| v.full) {
        if set.add(v.camera, v.pos) {
            chosen.push(v.camera);
        }
    }
    // Part-visible views in decreasing K (ties by camera, for determinism).
    let mut part: Vec<&ElementView> = views.iter().filter(|v| !v.full).collect();
    part.sort_by(|a, b| b.k.total_cmp(&a.k).then(a.camera.cmp(&b.camera)));
    let (mut tried, mut added) = (0, 0);
    for p in part {
        tried += 1;
        let error = if set.is_empty() {
            f32::INFINITY
        } else {
            prediction_error(el, samples, &set.blend(p.pos), p.camera)
        };
        if error > opts.part_threshold && set.add(p.camera, p.pos) {
            chosen.push(p.camera);
            added += 1;
        }
    }
    let n = opts.view_res;
    let blends = (0..n * n)
        .map(|c| {
            let (i, j) = (c % n, c / n);
            set.blend([(i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64])
        })
        .collect();
    // Mean luminance over the chosen views' valid texels.
    let (mut sum, mut cnt) = (0f64, 0f64);
    for &t in &el.triangles {
        for s in samples[t as usize]
            .iter()
            .filter(|s| chosen.contains(&s.camera))
        {
            for (c, &ok) in s.colour.iter().zip(&s.valid) {
                if ok {
                    sum += rgb_to_ycrcb(c.map(f16::to_f32))[0] as f64;
                    cnt += 1.0;
                }
            }
        }
    }
    // NaN marks an element that no chosen view sees: it has no brightness to rank.
    let mean = if cnt > 0.0 {
        (sum / cnt) as f32
    } else {
        f32::NAN
    };
    (blends, mean, tried, added)
}

/// Eq. 5: mean absolute difference between a view's valid texels and their
/// prediction by `blend` (over texels valid in both), averaged over channels.
fn prediction_error(el: &Element, samples: &[Vec<ViewSample>], blend: &Blend, camera: u32) -> f32 {
    let (mut sum, mut cnt) = (0f64, 0usize);
    for &t in &el.triangles {
        let list = &samples[t as usize];
        let Ok(pi) = list.binary_search_by_key(&camera, |s| s.camera) else {
            continue;
        };
        let p = &list[pi];
        let sources: Vec<(&ViewSample, f32)> = blend
            .iter()
            .filter_map(|&(c, w)| {
                list.binary_search_by_key(&c, |s| s.camera)
                    .ok()
                    .map(|k| (&list[k], w))
            })
            .collect();
        for i in 0..p.valid.len() {
            if !p.valid[i] {
                continue;
            }
            let (mut acc, mut ws) = ([0f32; 3], 0f32);
            for (s, w) in &sources {
                if s.valid[i] {
                    for ch in 0..3 {
                        acc[ch] += w * s.colour[i][ch].to_f32();
                    }
                    ws += w;
                }
            }
            if ws > 1e-6 {
                for ch in 0..3 {
                    sum += (acc[ch] / ws - p.colour[i][ch].to_f32()).abs() as f64;
                }
                cnt += 3;
            }
        }
    }
    // Nothing to compare: the view shows texels no current view has.
    if cnt == 0 {
        f32::INFINITY
    } else {
        (sum / cnt as f64) as f32
    }
}

/// Assembles an element's YCrCb matrices, factors them, and measures the
/// approximation error of every report row.
/// One element's factoring: its maps, the PSNR rule's term count, the
/// error per report row, and the thread time it took.
struct FactoredElement {
    maps: ElementMaps,
    psnr_terms: usize,
    errors: Vec<RowError>,
    /// Thread seconds for the whole element (the error rows included).
    seconds: f64,
    /// Thread seconds a model truncated at each row needs: assembly plus its terms.
    row_seconds: Vec<f64>,
}

fn factor_element(
    e: usize,
    el: &Element,
    raw: &RawField,
    class: i8,
    opts: &Options,
    row_k: &[usize],
) -> Result<FactoredElement> {
    let started = Instant::now();
    let kmax = row_k.iter().copied().max().unwrap_or(1);
    let n2 = (opts.view_res * opts.view_res) as usize;
    let rows = el.rows as usize;
    let mut mats = [
        vec![0f32; rows * n2],
        vec![0f32; rows * n2],
        vec![0f32; rows * n2],
    ];
    let mut valid = vec![false; rows * n2];
    // Each (triangle, camera) sample set decoded once to f32, and each cell's
    // blend resolved to those sets, so the inner loop runs over texels.
    for (slot, &t) in el.triangles.iter().enumerate() {
        let t = t as usize;
        let off = el.texel_offsets[slot] as usize;
        let list = &raw.samples[t];
        let texels = texel_count(raw_tps(raw, t, opts)) as usize;
        let decoded: Vec<Vec<[f32; 3]>> = list
            .iter()
            .map(|s| s.colour.iter().map(|c| c.map(f16::to_f32)).collect())
            .collect();
        let weights: Vec<f32> = (0..texels).map(|i| raw.weight(e, t, i)).collect();
        let mut acc = vec![[0f32; 3]; texels];
        let mut wsum = vec![0f32; texels];
        for c in 0..n2 {
            acc.iter_mut().for_each(|a| *a = [0.0; 3]);
            wsum.iter_mut().for_each(|w| *w = 0.0);
            for &(cam, w) in &raw.blends[e][c] {
                let Ok(k) = list.binary_search_by_key(&cam, |s| s.camera) else {
                    continue;
                };
                let (valid_k, col) = (&list[k].valid, &decoded[k]);
                for i in 0..texels {
                    if valid_k[i] {
                        for ch in 0..3 {
                            acc[i][ch] += w * col[i][ch];
                        }
                        wsum[i] += w;
                    }
                }
            }
            for i in 0..texels {
                let (v, ok) = if wsum[i] > 1e-6 {
                    (acc[i].map(|x| x / wsum[i]), true)
                } else {
                    (raw.fallback[t][i], false)
                };
                let weighted = v.map(|x| x * weights[i]);
                let ycc = if opts.factoring == Factoring::Nmf {
                    weighted
                } else {
                    rgb_to_ycrcb(weighted)
                };
                let idx = (off + i) * n2 + c;
                for ch in 0..3 {
                    mats[ch][idx] = ycc[ch];
                }
                valid[idx] = ok;
            }
        }
    }
    let originals = mats.clone();
    let assembly = started.elapsed().as_secs_f64();
    // Terms needed: the most any report row (or the rule) asks for.
    let need_y = match opts.rule {
        TermsRule::Uniform => kmax,
        TermsRule::Brightness => kmax + 1,
        TermsRule::Psnr(_) => opts.max_terms,
    };
    let target = match opts.rule {
        TermsRule::Psnr(db) => Some(10f64.powf(-db / 10.0) * (rows * n2) as f64),
        _ => None,
    };
    let [my, mcr, mcb] = &mut mats;
    let run = |m: &mut [f32], k: usize, stop: &dyn Fn(f64) -> bool| -> Result<Factors> {
        Ok(match opts.factoring {
            Factoring::Power => power_iteration(m, rows, n2, k, &opts.power, |_, res| stop(res)),
            Factoring::Nmf => factor::nmf(m, rows, n2, k, opts.power.seed),
            Factoring::Svd => {
                let mut f = factor::exact_svd(m, rows, n2, k)
                    .map_err(|why| EncodeError::Input(format!("element {e}: {why}")))?;
                // The same early stop as power iteration's, applied afterwards.
                if let Some(i) = f.residual.iter().position(|&r| stop(r)) {
                    f.truncate(i + 1);
                }
                f
            }
        })
    };
    let fy = run(my, need_y, &|res| target.is_some_and(|t| res <= t))?;
    let psnr_terms = fy.sigma.len().max(1);
    let need_c = match (opts.factoring, opts.rule) {
        (Factoring::Nmf, _) => need_y,
        (_, TermsRule::Psnr(_)) => psnr_terms.div_ceil(2),
        _ => need_y.div_ceil(2),
    };
    let fcr = run(mcr, need_c, &|_| false)?;
    let fcb = run(mcb, need_c, &|_| false)?;
    let factors = [fy, fcr, fcb];
    let row_seconds: Vec<f64> = row_k
        .iter()
        .map(|&k| {
            let want = opts.terms_for(k, class, psnr_terms);
            assembly
                + (0..3)
                    .map(|ch| {
                        factors[ch]
                            .seconds
                            .iter()
                            .take(want[ch].max(1))
                            .sum::<f64>()
                    })
                    .sum::<f64>()
        })
        .collect();

    // Approximation error per report row, in linear RGB over valid entries.
    let mut resid = originals;
    let mut applied = [0usize; 3];
    let mut errors = Vec::with_capacity(row_k.len());
    for &k in row_k {
        let want = opts.terms_for(k, class, psnr_terms);
        for ch in 0..3 {
            let f = &factors[ch];
            while applied[ch] < want[ch].min(f.sigma.len()) {
                let (u, v) = (&f.surface[applied[ch]], &f.view[applied[ch]]);
                for (r, row) in resid[ch].chunks_mut(n2).enumerate() {
                    for (x, &vc) in row.iter_mut().zip(v) {
                        *x -= u[r] * vc;
                    }
                }
                applied[ch] += 1;
            }
        }
        let (mut sse, mut cnt) = (0f64, 0u64);
        for idx in 0..rows * n2 {
            if valid[idx] {
                let r = [resid[0][idx], resid[1][idx], resid[2][idx]];
                let rgb = if opts.factoring == Factoring::Nmf {
                    r
                } else {
                    ycrcb_to_rgb(r)
                };
                sse += rgb.iter().map(|&d| (d as f64) * (d as f64)).sum::<f64>();
                cnt += 3;
            }
        }
        let mut r = RowError::default();
        if class == 1 {
            r.sse_highlight = sse;
            r.n_highlight = cnt;
        } else {
            r.sse_normal = sse;
            r.n_normal = cnt;
        }
        errors.push(r);
    }

    // The model keeps the rule's terms at K = opts.terms.
    let keep = opts.terms_for(opts.terms, class, psnr_terms);
    let mut maps = ElementMaps::default();
    for (ch, f) in factors.into_iter().enumerate() {
        maps.channels[ch] = f
            .surface
            .into_iter()
            .zip(f.view)
            .take(keep[ch])
            .map(|(surface, view)| Term { surface, view })
            .collect();
    }
    Ok(FactoredElement {
        maps,
        psnr_terms,
        errors,
        seconds: started.elapsed().as_secs_f64(),
        row_seconds,
    })
}

fn raw_tps(raw: &RawField, t: usize, opts: &Options) -> u32 {
    opts.size_classes[raw.triangle_class[t] as usize]
}

/// Splits elements by how far their mean Y lies from the median: the top
/// [`HIGHLIGHT_SHARE`] are highlight/shadow (+1), the bottom share least
/// deviating (−1). Elements no view sees (mean Y NaN) are left out of the
/// median and the ranking and stay normal: a 0 there would lie far from the
/// median and take highlight terms from elements that have a highlight.
pub(crate) fn classify(mean_y: &[f32]) -> Vec<i8> {
    let mut ys: Vec<f32> = mean_y.iter().copied().filter(|y| y.is_finite()).collect();
    ys.sort_by(f32::total_cmp);
    let median = if ys.is_empty() { 0.0 } else { ys[ys.len() / 2] };
    let dev: Vec<f32> = mean_y.iter().map(|y| (y - median).abs()).collect();
    let mut order: Vec<usize> = (0..dev.len()).filter(|&e| dev[e].is_finite()).collect();
    order.sort_by(|&a, &b| dev[b].total_cmp(&dev[a]).then(a.cmp(&b)));
    let share = ((order.len() as f64) * HIGHLIGHT_SHARE).round() as usize;
    let mut class = vec![0i8; dev.len()];
    for &e in order.iter().take(share) {
        class[e] = 1;
    }
    for &e in order.iter().rev().take(share) {
        if class[e] == 0 {
            class[e] = -1;
        }
    }
    class
}

#[cfg(test)]
mod tests {
    use super::classify;

    #[test]
    fn unseen_elements_are_not_ranked_as_highlights() {
        // Eight seen elements, one brighter (a highlight), and four that no
        // camera sees. Read as Y = 0, those four would lie farther from the
        // median than the highlight and take the top quarter.
        let mut y = vec![0.30, 0.31, 0.29, 0.32, 0.30, 0.28, 0.31, 0.45];
        y.extend([f32::NAN; 4]);
        let class = classify(&y);
        assert_eq!(class[7], 1, "the highlight: {class:?}");
        assert!(class[8..].iter().all(|&c| c == 0), "unseen: {class:?}");
        // A quarter of the eight seen elements: two highlights, two fewer.
        assert_eq!(class.iter().filter(|&&c| c == 1).count(), 2);
        assert_eq!(class.iter().filter(|&&c| c == -1).count(), 2);
        // The old reading (unseen as 0) does rank them first: the test can fail.
        let zeros: Vec<f32> = y
            .iter()
            .map(|v| if v.is_nan() { 0.0 } else { *v })
            .collect();
        assert_ne!(classify(&zeros)[7], 1);
    }
}
