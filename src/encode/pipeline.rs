//! The encode after sampling: partition, view resampling, factoring, shared
//! view maps, and the model with its report.

use super::coarse;
use super::element::{FactoredElement, classify, factor_element};
use super::progress::progress;
use super::view_resample::{self, resample_views};
use super::views::Blend;
use super::{
    ElementClass, EncodeError, EncodeReport, Encoded, Factoring, Options, RawField, RefitTrace,
    Result, RowError, Sampled, TermsRule, Timings, codebook, partition, refit, sample,
};
use crate::capture::Capture;
use crate::model::{Element, Geometry, Model};
use rayon::prelude::*;
use std::ops::Range;
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Encodes a capture's training views.
pub fn encode(capture: &Capture, opts: &Options) -> Result<Encoded> {
    let sampled = sample(capture, opts)?;
    encode_sampled(capture, &sampled, opts)
}

/// Encodes from shared samples: partition, view resampling and factoring.
/// `opts.sample` must be the options the samples were made with.
pub fn encode_sampled(capture: &Capture, sampled: &Sampled, opts: &Options) -> Result<Encoded> {
    opts.check()?;
    if opts.sample != sampled.options {
        return Err(EncodeError::Options(
            "the sample options must be the ones the samples were made with".into(),
        ));
    }
    let global = Global::of(sampled);
    let frame = Frame::from_mesh(
        &global.mesh,
        &global.texels_per_side,
        global.back_sides,
        opts,
    );
    let part = factor_range(&frame, sampled, opts, 0..frame.elements.len())?;
    finish(capture, &global, &frame, vec![part], opts)
}

/// What every part of an encode shares, whatever elements it factors: the
/// sampled mesh, the size classes and what the sampling found over all photos.
#[derive(Clone)]
pub(crate) struct Global {
    pub(super) mesh: crate::capture::Mesh,
    pub(super) back_sides: usize,
    pub(super) seen_area_share: f64,
    pub(super) triangle_class: Vec<u8>,
    pub(super) texels_per_side: Vec<u32>,
    pub(super) exposure_gains: Vec<[f32; 3]>,
    pub(super) pose_fits: Vec<super::PoseCorrection>,
    pub(super) view_samples: usize,
    pub(super) setup: Duration,
    pub(super) visibility: Duration,
    /// The poses the samples were taken with; not carried by a part file.
    pub(super) train: Option<Vec<crate::model::Camera>>,
}

impl Global {
    pub(super) fn of(s: &Sampled) -> Global {
        Global {
            mesh: s.mesh.clone(),
            back_sides: s.back_sides,
            seen_area_share: s.seen_area_share,
            triangle_class: s.triangle_class.clone(),
            texels_per_side: s.texels_per_side.clone(),
            exposure_gains: s.exposure_gains.clone(),
            pose_fits: s.pose_fits.clone(),
            view_samples: s.view_samples,
            setup: s.setup,
            visibility: s.visibility,
            train: Some(s.train.clone()),
        }
    }

    /// Whether two parts' surveys agree on everything the model depends on
    /// (their times aside).
    pub(super) fn same_survey(&self, o: &Global) -> bool {
        self.mesh.positions == o.mesh.positions
            && self.mesh.normals == o.mesh.normals
            && self.mesh.triangles == o.mesh.triangles
            && self.back_sides == o.back_sides
            && self.seen_area_share == o.seen_area_share
            && self.triangle_class == o.triangle_class
            && self.texels_per_side == o.texels_per_side
            && self.exposure_gains == o.exposure_gains
            && self.pose_fits == o.pose_fits
            && self.view_samples == o.view_samples
    }
}

/// The partition: elements, each triangle's elements and slots, which
/// elements are back sides. A function of the mesh and its size classes.
pub(crate) struct Frame {
    pub(super) elements: Vec<Element>,
    pub(super) triangle_elements: Vec<[u32; 3]>,
    pub(super) triangle_slots: Vec<[u32; 3]>,
    pub(super) back: Vec<bool>,
    pub(super) setup: Duration,
}

impl Frame {
    pub(super) fn from_mesh(
        mesh: &crate::capture::Mesh,
        texels_per_side: &[u32],
        back_sides: usize,
        opts: &Options,
    ) -> Frame {
        let t = Instant::now();
        let edges = mesh.edge_table();
        let (mut elements, triangle_elements, triangle_slots) = partition::build_elements(
            opts.partition,
            &mesh.positions,
            &mesh.normals,
            &mesh.triangles,
            &edges,
            texels_per_side,
        );
        partition::round_frames(&mut elements);
        // Back sides (the last triangles, with vertices of their own, so
        // their elements hold nothing else) are left out of the brightness
        // ranking: an open surface's dark inside would take the highlights'
        // terms.
        let first_back = (mesh.triangles.len() - back_sides) as u32;
        let back = elements
            .iter()
            .map(|el| !el.triangles.is_empty() && el.triangles.iter().all(|&t| t >= first_back))
            .collect();
        Frame {
            elements,
            triangle_elements,
            triangle_slots,
            back,
            setup: t.elapsed(),
        }
    }

    /// The element whose part computes triangle t's share of the coarse
    /// level: the lowest of its slots'.
    pub(super) fn coarse_owner(&self, t: usize) -> usize {
        self.triangle_elements[t].iter().copied().min().unwrap_or(0) as usize
    }

    /// Which triangles the elements of `range` cover.
    pub(crate) fn triangles_of(&self, range: &Range<usize>) -> Vec<bool> {
        let mut need = vec![false; self.triangle_elements.len()];
        for el in &self.elements[range.clone()] {
            for &t in &el.triangles {
                need[t as usize] = true;
            }
        }
        need
    }
}

/// The factoring of a contiguous range of elements: everything the final
/// model needs of them, and nothing of the samples.
pub(crate) struct Part {
    pub(super) range: Range<usize>,
    /// Empty when set aside (`spilled`), to be loaded back at the join.
    pub(super) factored: Vec<FactoredElement>,
    /// Per element: the PSNR rule's terms, thread seconds, seconds per
    /// report row and the rows' errors.
    pub(super) meta: Vec<ElementMeta>,
    pub(super) mean_y: Vec<f32>,
    pub(super) part_tried: usize,
    pub(super) part_added: usize,
    /// Per triangle whose coarse owner is in the range, in order: its
    /// texels' median colours and which texels a photo saw.
    pub(super) coarse: Vec<(u32, Vec<[f32; 3]>, Vec<bool>)>,
    pub(super) view_resampling: Duration,
    pub(super) factoring: Duration,
    /// The unfactored field, for a whole encode's report.
    pub(super) raw: Option<RawField>,
}

/// What the join needs of an element before its maps.
#[derive(Clone)]
pub(crate) struct ElementMeta {
    pub(super) psnr_terms: usize,
    pub(super) seconds: f64,
    pub(super) row_seconds: Vec<f64>,
    pub(super) errors: Vec<RowError>,
}

impl ElementMeta {
    pub(super) fn of(f: &FactoredElement) -> ElementMeta {
        ElementMeta {
            psnr_terms: f.psnr_terms,
            seconds: f.seconds,
            row_seconds: f.row_seconds.clone(),
            errors: f.errors.clone(),
        }
    }
}

/// View resampling and factoring of the elements in `range` from samples
/// that hold at least their triangles'. The whole range classifies its
/// elements before factoring, so that the report's error rows know them;
/// a part cannot (the ranking is over every element), so it factors
/// without the rows and its classes are decided when the parts are merged
/// — the terms factored and kept are the same either way.
pub(crate) fn factor_range(
    frame: &Frame,
    sampled: &Sampled,
    opts: &Options,
    range: Range<usize>,
) -> Result<Part> {
    let whole = range == (0..frame.elements.len());
    let elements = &frame.elements[range.clone()];
    let cams = &sampled.train;
    let samples = &sampled.samples;
    let t2 = Instant::now();
    let bar = progress(opts.progress, elements.len() as u64, "view resampling");
    let resampled: Vec<view_resample::ResampledViews> = elements
        .par_iter()
        .map(|el| {
            let r = resample_views(el, samples, cams, &opts.views);
            bar.inc(1);
            r
        })
        .collect();
    bar.finish_and_clear();
    let part_tried = resampled.iter().map(|r| r.part_tried).sum();
    let part_added = resampled.iter().map(|r| r.part_added).sum();
    let back = &frame.back[range.clone()];
    let mean_y: Vec<f32> = resampled
        .iter()
        .zip(back)
        .map(|(r, &b)| if b { f32::NAN } else { r.mean_y })
        .collect();
    let mut blends: Vec<Vec<Blend>> = vec![Vec::new(); frame.elements.len()];
    let mut hull: Vec<Vec<bool>> = vec![Vec::new(); frame.elements.len()];
    for (e, r) in range.clone().zip(resampled) {
        blends[e] = r.blends;
        hull[e] = r.hull;
    }
    let class: Vec<ElementClass> = if whole {
        classes(&mean_y, back)
    } else {
        back.iter()
            .map(|&b| {
                if b {
                    ElementClass::BackSide
                } else {
                    ElementClass::Normal
                }
            })
            .collect()
    };
    let view_resampling = t2.elapsed();

    let weight_tables: Vec<Vec<[f32; 3]>> = opts
        .sample
        .size_classes
        .iter()
        .map(|&s| partition::weight_table(opts.partition, s))
        .collect();
    let raw = RawField {
        samples: Arc::clone(samples),
        fallback: Arc::clone(&sampled.fallback),
        blends,
        hull,
        weight_tables,
        triangle_class: sampled.triangle_class.clone(),
        triangle_elements: frame.triangle_elements.clone(),
        view_res: opts.views.res,
    };
    let part_opts;
    let opts = if whole {
        opts
    } else {
        let mut o = opts.clone();
        o.factor.approximation_errors = false;
        part_opts = o;
        &part_opts
    };

    // Matrices and factoring per element.
    let t3 = Instant::now();
    let row_k = row_k(opts);
    let bar = progress(opts.progress, elements.len() as u64, "factoring");
    let factored: Vec<FactoredElement> = elements
        .par_iter()
        .enumerate()
        .map(|(i, el)| {
            let r = factor_element(range.start + i, el, &raw, class[i], opts, &row_k);
            bar.inc(1);
            r
        })
        .collect::<Result<_>>()?;
    bar.finish_and_clear();
    let factoring = t3.elapsed();
    let coarse = if opts.store.coarse {
        (0..frame.triangle_elements.len())
            .filter(|&t| range.contains(&frame.coarse_owner(t)))
            .collect::<Vec<_>>()
            .into_par_iter()
            .map(|t| {
                let (median, seen) = coarse::texel_summary(sampled, t);
                (t as u32, median, seen)
            })
            .collect()
    } else {
        Vec::new()
    };
    Ok(Part {
        range,
        meta: factored.iter().map(ElementMeta::of).collect(),
        factored,
        mean_y,
        part_tried,
        part_added,
        coarse,
        view_resampling,
        factoring,
        raw: whole.then_some(raw),
    })
}

/// Report rows K = 1..=terms. The PSNR rule has no K to vary, and NMF's
/// terms are not nested (a K-term NMF is not a prefix of a K+1-term one):
/// one row, at K = terms.
fn row_k(opts: &Options) -> Vec<usize> {
    let single =
        matches!(opts.terms.rule, TermsRule::Psnr(_)) || opts.factor.method == Factoring::Nmf;
    if single {
        vec![opts.terms.k]
    } else {
        (1..=opts.terms.k).collect()
    }
}

/// How many report rows an encode with these options has.
pub(super) fn row_count(opts: &Options) -> usize {
    row_k(opts).len()
}

/// The brightness classes of every element, back sides apart.
fn classes(mean_y: &[f32], back: &[bool]) -> Vec<ElementClass> {
    let mut class = classify(mean_y);
    for (c, &b) in class.iter_mut().zip(back) {
        if b {
            *c = ElementClass::BackSide;
        }
    }
    class
}

/// Joins the parts (in element order, covering every element once, each
/// holding its factors) into the model: classes over all elements, the
/// terms each keeps, the shared view maps, the coarse level, and the
/// report.
pub(crate) fn finish(
    capture: &Capture,
    global: &Global,
    frame: &Frame,
    mut parts: Vec<Part>,
    opts: &Options,
) -> Result<Encoded> {
    let (mut report, class) = join_report(global, frame, &mut parts, opts)?;
    let n = opts.views.res;
    let sizes = opts.codebook_sizes();
    let shared = sizes.map(|s| s > 0);
    // Part by part, each part's factors dropped once in its maps.
    let mut maps: Vec<crate::model::ElementMaps> = Vec::with_capacity(frame.elements.len());
    let mut bases: Vec<[codebook::Basis; 3]> = Vec::with_capacity(frame.elements.len());
    for (i, p) in parts.iter_mut().enumerate() {
        let factored = std::mem::take(&mut p.factored);
        if factored.len() != p.range.len() {
            return Err(EncodeError::Input(format!(
                "part {i} holds {} elements for its range of {}",
                factored.len(),
                p.range.len()
            )));
        }
        let (m, b): (Vec<_>, Vec<_>) = factored
            .into_par_iter()
            .zip(&class[p.range.clone()])
            .map(|(f, &c)| f.into_maps(c, opts, shared))
            .unzip();
        maps.extend(m);
        bases.extend(b);
    }
    if shared.contains(&true) {
        let keep: Vec<[usize; 3]> = maps
            .iter()
            .map(|m| std::array::from_fn(|c| m.channels[c].len()))
            .collect();
        let (books, sh) = codebook::share_views(&bases, &keep, sizes, 12, opts.factor.power.seed)?;
        drop(bases);
        let sources = crate::model::disc_sources(n);
        for (m, sh) in maps.iter_mut().zip(&sh) {
            for c in 0..3 {
                for (k, t) in m.channels[c].iter_mut().enumerate() {
                    if sh[c].word[k] == codebook::NOT_SHARED {
                        continue;
                    }
                    t.surface = sh[c].surface[k].clone();
                    let w = &books[k][c].words[sh[c].word[k] as usize];
                    t.view = crate::model::expand_disc(&sources, w);
                }
            }
        }
    }
    let coarse = join_coarse(global, &mut parts, opts)?;
    let mut model = Model {
        geometry: join_geometry(global, frame, opts),
        maps,
        coarse,
    };
    // NMF's maps stay non-negative: the fit is for the ordered YCrCb terms.
    let t_refit = Instant::now();
    report.refit = if opts.factor.method == Factoring::Nmf || opts.refit.iterations == 0 {
        RefitTrace::default()
    } else {
        let Some(train) = global.train.clone() else {
            return Err(EncodeError::Options(
                "the fit through the renderer (--refit) needs the samples' poses: encode in one part".into(),
            ));
        };
        // Through the poses the samples were taken with.
        let posed = Capture {
            train,
            ..capture.clone()
        };
        refit::refit(&mut model, &posed, &global.exposure_gains, &opts.refit)?
    };
    report.timings.refit = t_refit.elapsed();
    Ok(Encoded { model, report })
}

/// Part i's factors, loaded back in pieces (in element order) into `sink`.
pub(crate) type LoadFactors<'a> =
    dyn FnMut(usize, &mut dyn FnMut(Vec<FactoredElement>) -> Result<()>) -> Result<()> + 'a;

/// The join of [`finish`] with the maps set aside term by term as each
/// piece of each part is joined, for the writer to read back one term at
/// a time ([`super::spill::SpilledMaps`]), rather than into a model: the
/// join then holds only what the chroma codebook needs of every element
/// (the factors of the channels that share view maps, and their refitted
/// surface maps). Parts whose factors were set aside come back through
/// `load`. No fit through the renderer (it needs the whole model).
pub(crate) fn finish_streamed(
    global: &Global,
    frame: &Frame,
    mut parts: Vec<Part>,
    opts: &Options,
    load: &mut LoadFactors<'_>,
) -> Result<super::spill::Streamed> {
    if opts.refit.iterations > 0 && opts.factor.method != Factoring::Nmf {
        return Err(EncodeError::Options(
            "the fit through the renderer (--refit) needs the whole model in memory".into(),
        ));
    }
    let (report, class) = join_report(global, frame, &mut parts, opts)?;
    let n = opts.views.res;
    let sizes = opts.codebook_sizes();
    let shared = sizes.map(|s| s > 0);
    let mut spill = super::spill::Spill::new(shared);
    // The shared channels' factors, for the codebook (none without one).
    let mut bases = shared
        .contains(&true)
        .then(|| super::spill::SetAsideBases::new(JOIN_PIECE))
        .transpose()?;
    for (i, p) in parts.iter_mut().enumerate() {
        let mut done = p.range.start;
        let mut join = |factored: Vec<FactoredElement>| -> Result<()> {
            let end = done + factored.len();
            if end > p.range.end {
                return Err(EncodeError::Input(format!(
                    "part {i} holds more elements than its range of {}",
                    p.range.len()
                )));
            }
            let mut factored = factored.into_iter();
            // A piece at a time: its factors freed as its maps are set aside.
            while done < end {
                let piece: Vec<FactoredElement> = factored.by_ref().take(JOIN_PIECE).collect();
                let (m, b): (Vec<_>, Vec<_>) = piece
                    .into_par_iter()
                    .zip(&class[done..])
                    .map(|(f, &c)| f.into_maps(c, opts, shared))
                    .unzip();
                done += m.len();
                spill.append(&m)?;
                if let Some(bases) = bases.as_mut() {
                    bases.append(&b)?;
                }
            }
            Ok(())
        };
        if p.factored.is_empty() && !p.range.is_empty() {
            load(i, &mut join)?;
        } else {
            join(std::mem::take(&mut p.factored))?;
        }
        if done != p.range.end {
            return Err(EncodeError::Input(format!(
                "part {i} holds {} elements for its range of {}",
                done - p.range.start,
                p.range.len()
            )));
        }
    }
    let (books, sh) = if let Some(mut bases) = bases {
        bases.close()?;
        let (books, sh) =
            codebook::share_views(&bases, spill.counts(), sizes, 12, opts.factor.power.seed)?;
        drop(bases);
        let sources = crate::model::disc_sources(n);
        let words = books
            .iter()
            .map(|b| {
                b.each_ref().map(|b| {
                    b.words
                        .iter()
                        .map(|w| crate::model::expand_disc(&sources, w))
                        .collect()
                })
            })
            .collect();
        (words, sh)
    } else {
        (Vec::new(), Vec::new())
    };
    let coarse = join_coarse(global, &mut parts, opts)?;
    let maps = spill.finish(join_geometry(global, frame, opts), coarse, books, sh)?;
    Ok(super::spill::Streamed { report, maps })
}

/// Elements whose factors become maps at a time in [`finish_streamed`]
/// (`encode::parts` sets batches aside in pieces of this size too).
pub(crate) const JOIN_PIECE: usize = 64;

/// The join before the maps: the parts checked to cover every element
/// once, the classes over all elements, the report (no fit through the
/// renderer yet).
fn join_report(
    global: &Global,
    frame: &Frame,
    parts: &mut [Part],
    opts: &Options,
) -> Result<(EncodeReport, Vec<ElementClass>)> {
    let mut next = 0;
    for p in parts.iter() {
        if p.range.start != next {
            return Err(EncodeError::Input(format!(
                "the parts do not cover elements {next}..{} once",
                p.range.start
            )));
        }
        next = p.range.end;
    }
    if next != frame.elements.len() {
        return Err(EncodeError::Input(format!(
            "the parts end at element {next} of {}",
            frame.elements.len()
        )));
    }
    let mean_y: Vec<f32> = parts
        .iter()
        .flat_map(|p| p.mean_y.iter().copied())
        .collect();
    let class = classes(&mean_y, &frame.back);
    let raw = if parts.len() == 1 {
        parts[0].raw.take()
    } else {
        None
    };
    let meta: Vec<ElementMeta> = parts.iter().flat_map(|p| p.meta.iter().cloned()).collect();
    if meta.len() != frame.elements.len() {
        return Err(EncodeError::Input(
            "the parts' elements do not add up to the capture's".into(),
        ));
    }
    let view_resampling: Duration = parts.iter().map(|p| p.view_resampling).sum();
    let factoring: Duration = parts.iter().map(|p| p.factoring).sum();
    let part_tried = parts.iter().map(|p| p.part_tried).sum();
    let part_added = parts.iter().map(|p| p.part_added).sum();
    let row_k = row_k(opts);
    let total_cpu: f64 = meta.iter().map(|f| f.seconds).sum();
    let row_factoring_seconds: Vec<f64> = (0..row_k.len())
        .map(|k| {
            let cpu: f64 = meta.iter().map(|f| f.row_seconds[k]).sum();
            factoring.as_secs_f64()
                * if total_cpu > 0.0 {
                    cpu / total_cpu
                } else {
                    1.0
                }
        })
        .collect();
    let psnr_terms: Vec<usize> = meta.iter().map(|f| f.psnr_terms).collect();
    let row_terms: Vec<Vec<[usize; 3]>> = row_k
        .iter()
        .map(|&k| {
            (0..frame.elements.len())
                .map(|e| opts.terms_for(k, class[e], psnr_terms[e]))
                .collect()
        })
        .collect();
    let mut row_error = vec![RowError::default(); row_k.len()];
    for f in &meta {
        for (acc, r) in row_error.iter_mut().zip(&f.errors) {
            acc.sse_normal += r.sse_normal;
            acc.n_normal += r.n_normal;
            acc.sse_highlight += r.sse_highlight;
            acc.n_highlight += r.n_highlight;
        }
    }
    let report = EncodeReport {
        refit: RefitTrace::default(),
        raw,
        class: class.clone(),
        psnr_terms,
        row_terms,
        row_k,
        row_error,
        timings: Timings {
            setup: global.setup + frame.setup,
            visibility: global.visibility,
            view_resampling,
            factoring,
            row_factoring_seconds,
            refit: Duration::ZERO,
        },
        view_samples: global.view_samples,
        part_views_added: part_added,
        part_views_tried: part_tried,
        seen_area_share: global.seen_area_share,
        back_sides: global.back_sides,
        exposure_gains: global.exposure_gains.clone(),
        pose_fits: global.pose_fits.clone(),
    };
    Ok((report, class))
}

/// The coarse level from the parts' texel summaries (empty when not stored).
fn join_coarse(global: &Global, parts: &mut [Part], opts: &Options) -> Result<Vec<[f32; 3]>> {
    if !opts.store.coarse {
        return Ok(Vec::new());
    }
    let mesh = &global.mesh;
    let mut per_triangle: Vec<(Vec<[f32; 3]>, Vec<bool>)> =
        vec![(Vec::new(), Vec::new()); mesh.triangles.len()];
    for p in parts.iter_mut() {
        for (t, median, seen) in std::mem::take(&mut p.coarse) {
            let Some(slot) = per_triangle.get_mut(t as usize) else {
                return Err(EncodeError::Input(format!(
                    "a part's coarse level names triangle {t} of {}",
                    mesh.triangles.len()
                )));
            };
            *slot = (median, seen);
        }
    }
    Ok(coarse::coarse_colours(
        mesh,
        &global.texels_per_side,
        &per_triangle,
    ))
}

fn join_geometry(global: &Global, frame: &Frame, opts: &Options) -> Geometry {
    let mesh = &global.mesh;
    Geometry {
        positions: mesh.positions.clone(),
        normals: mesh.normals.clone(),
        triangles: mesh.triangles.clone(),
        partition: opts.partition,
        elements: frame.elements.clone(),
        triangle_elements: frame.triangle_elements.clone(),
        triangle_slots: frame.triangle_slots.clone(),
        size_classes: opts.sample.size_classes.clone(),
        triangle_class: global.triangle_class.clone(),
        view_res: opts.views.res,
        colour: if opts.factor.method == Factoring::Nmf {
            crate::model::ColourSpace::Rgb
        } else {
            crate::model::ColourSpace::YCrCb
        },
    }
}
