//! The encode after sampling: partition, view resampling, factoring, shared
//! view maps, and the model with its report.

use super::coarse::coarse_colours;
use super::element::{FactoredElement, classify, factor_element};
use super::progress::progress;
use super::view_resample::{self, resample_views};
use super::views::Blend;
use super::{
    ElementClass, EncodeError, EncodeReport, Encoded, Factoring, Options, RawField, RefitTrace,
    Result, RowError, Sampled, TermsRule, Timings, codebook, partition, refit, sample,
};
use crate::capture::Capture;
use crate::model::{Geometry, Model};
use rayon::prelude::*;
use std::sync::Arc;
use std::time::Instant;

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
    let t_el = Instant::now();
    let mesh = &sampled.mesh;
    let cams = &sampled.train;
    let classes = &opts.sample.size_classes;
    let tps = &sampled.texels_per_side;
    let triangle_class = &sampled.triangle_class;
    let samples = &sampled.samples;
    let edges = mesh.edge_table();
    let (mut elements, triangle_elements, triangle_slots) = partition::build_elements(
        opts.partition,
        &mesh.positions,
        &mesh.normals,
        &mesh.triangles,
        &edges,
        tps,
    );
    partition::round_frames(&mut elements);
    let setup = sampled.setup + t_el.elapsed();
    let visibility_time = sampled.visibility;
    let view_samples = sampled.view_samples;

    // View resampling per element.
    let t2 = Instant::now();
    let n = opts.views.res;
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
    // Back sides (the last triangles, with vertices of their own, so their
    // elements hold nothing else) are left out of the brightness ranking:
    // an open surface's dark inside would take the highlights' terms.
    let first_back = (mesh.triangles.len() - sampled.back_sides) as u32;
    let back: Vec<bool> = elements
        .iter()
        .map(|el| !el.triangles.is_empty() && el.triangles.iter().all(|&t| t >= first_back))
        .collect();
    let mean_y: Vec<f32> = resampled
        .iter()
        .zip(&back)
        .map(|(r, &b)| if b { f32::NAN } else { r.mean_y })
        .collect();
    let (blends, hull): (Vec<Vec<Blend>>, Vec<Vec<bool>>) =
        resampled.into_iter().map(|r| (r.blends, r.hull)).unzip();
    let mut class = classify(&mean_y);
    for (c, &b) in class.iter_mut().zip(&back) {
        if b {
            *c = ElementClass::BackSide;
        }
    }
    let view_resampling = t2.elapsed();

    let weight_tables: Vec<Vec<[f32; 3]>> = classes
        .iter()
        .map(|&s| partition::weight_table(opts.partition, s))
        .collect();
    let raw = RawField {
        samples: Arc::clone(samples),
        fallback: Arc::clone(&sampled.fallback),
        blends,
        hull,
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
    let single =
        matches!(opts.terms.rule, TermsRule::Psnr(_)) || opts.factor.method == Factoring::Nmf;
    let kmax = if single { 1 } else { opts.terms.k };
    let row_k: Vec<usize> = if single {
        vec![opts.terms.k]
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
    let mut maps: Vec<crate::model::ElementMaps> = Vec::with_capacity(factored.len());
    let mut bases = Vec::new();
    for f in factored {
        maps.push(f.maps);
        if let Some(b) = f.basis {
            bases.push(b);
        }
    }
    if opts.codebook_sizes().iter().any(|&s| s > 0) && bases.len() == maps.len() {
        let keep: Vec<[usize; 3]> = maps
            .iter()
            .map(|m| std::array::from_fn(|c| m.channels[c].len()))
            .collect();
        let (books, shared) = codebook::share_views(
            &bases,
            &keep,
            opts.codebook_sizes(),
            12,
            opts.factor.power.seed,
        );
        let sources = crate::model::disc_sources(n);
        for (m, sh) in maps.iter_mut().zip(&shared) {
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
        colour: if opts.factor.method == Factoring::Nmf {
            crate::model::ColourSpace::Rgb
        } else {
            crate::model::ColourSpace::YCrCb
        },
    };
    let mut model = Model {
        geometry,
        maps,
        coarse: if opts.store.coarse {
            coarse_colours(sampled)
        } else {
            Vec::new()
        },
    };
    // NMF's maps stay non-negative: the fit is for the ordered YCrCb terms.
    let t_refit = Instant::now();
    let refit = if opts.factor.method == Factoring::Nmf || opts.refit.iterations == 0 {
        RefitTrace::default()
    } else {
        // Through the poses the samples were taken with.
        let posed = Capture {
            train: sampled.train.clone(),
            ..capture.clone()
        };
        refit::refit(&mut model, &posed, &sampled.exposure_gains, &opts.refit)?
    };
    let refit_time = t_refit.elapsed();
    Ok(Encoded {
        model,
        report: EncodeReport {
            refit,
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
                refit: refit_time,
            },
            view_samples,
            part_views_added: part_added,
            part_views_tried: part_tried,
            seen_area_share: sampled.seen_area_share,
            back_sides: sampled.back_sides,
            exposure_gains: sampled.exposure_gains.clone(),
            pose_fits: sampled.pose_fits.clone(),
        },
    })
}
