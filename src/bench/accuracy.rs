//! `lfm bench accuracy`: what accuracy costs. Encoder variants (partition,
//! terms rule, factoring, view grid, quantisation) share one visibility and
//! resampling pass; for each and every K the test views are rendered and
//! scored (PSNR, SSIM), beside two baselines (view-independent texture, ULR).

use super::baselines::{Lumigraph, render_texel_lumigraph, render_texture};
use super::photo_codecs::{PhotoCodec, PhotoInputs};
use super::{Accuracy, BenchError, Result, Row, png};
use crate::capture::Capture;
use crate::capture::Photo;
use crate::encode::{self, Encoded, Factoring, Options, TermsRule};
use crate::eval::{Sse, image_sse, image_ssim};
use crate::model::linear_to_srgb;
use crate::model::{Model, Partition, Truncated};
use crate::png::rendered_png;
use crate::raycast::Bvh;
use crate::render::GBuffer;
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone)]
pub struct AccuracyOptions {
    /// Fewer variants, K ≤ 2, at most 4 test views: under a minute on the demo.
    pub quick: bool,
    /// Largest K.
    pub k_max: usize,
    /// Target of the `psnr=DB` variant.
    pub psnr_target: f64,
}

impl Default for AccuracyOptions {
    fn default() -> Self {
        AccuracyOptions {
            quick: false,
            k_max: 6,
            psnr_target: 45.0,
        }
    }
}

/// A file to write into the report folder: (name, bytes).
pub type NamedFile = (String, Vec<u8>);

struct Variant {
    name: String,
    opts: Options,
    /// Round-trip the maps through 8-bit (the archive) or f16.
    quantise: Quantise,
}

#[derive(Clone, Copy, PartialEq)]
enum Quantise {
    None,
    Archive8,
    F16,
}

fn variants(base: &Options, a: &AccuracyOptions) -> Vec<Variant> {
    let v = |name: &str, f: &dyn Fn(&mut Options), quantise| {
        let mut opts = base.clone();
        f(&mut opts);
        Variant {
            name: name.to_string(),
            opts,
            quantise,
        }
    };
    let mut out = vec![
        v("edge-uniform", &|_| {}, Quantise::None),
        v(
            "vertex-uniform",
            &|o| o.partition = Partition::Vertex,
            Quantise::None,
        ),
        v(
            "edge-brightness",
            &|o| o.terms.rule = TermsRule::Brightness,
            Quantise::None,
        ),
        v("edge-uniform-8bit", &|_| {}, Quantise::Archive8),
        // Every map at its range / 255, no floor.
        v(
            "edge-uniform-8bit-range",
            &|o| o.store.quant_step = 0.0,
            Quantise::Archive8,
        ),
    ];
    if !a.quick {
        let t = a.psnr_target;
        out.push(v(
            &format!("edge-psnr={t}"),
            &|o| o.terms.rule = TermsRule::Psnr(t),
            Quantise::None,
        ));
        out.push(v(
            "edge-svd",
            &|o| o.factor.method = Factoring::Svd,
            Quantise::None,
        ));
        out.push(v("edge-view8", &|o| o.views.res = 8, Quantise::None));
        out.push(v("edge-view16", &|o| o.views.res = 16, Quantise::None));
        out.push(v("edge-view32", &|o| o.views.res = 32, Quantise::None));
        out.push(v("edge-uniform-f16", &|_| {}, Quantise::F16));
        // Our own quality sweep beside the photo codecs': coarser
        // quantisation floors (the default is 2 levels).
        for step in [4.0, 8.0] {
            out.push(v(
                &format!("edge-uniform-8bit-q{step}"),
                &|o| o.store.quant_step = step,
                Quantise::Archive8,
            ));
        }
        // The encoder's levers, each switched off alone (each with its own
        // sampling pass, charged to its encode time).
        out.push(v(
            "edge-strict-sampling",
            &|o| o.sample.rule = crate::encode::visibility::SampleRule::Strict,
            Quantise::None,
        ));
        out.push(v(
            "edge-paper-k",
            &|o| {
                o.views.k_full = 0.9;
                o.sample.k_part = 0.3;
            },
            Quantise::None,
        ));
        out.push(v(
            "edge-sharpest-texels",
            &|o| {
                o.sample.texel_rule = crate::encode::TexelRule::Sharpest;
                o.sample.texel_density = 0.5;
                o.sample.size_classes = vec![2, 4, 8, 16, 32];
            },
            Quantise::None,
        ));
        out.push(v("edge-fill", &|o| o.sample.fill = true, Quantise::None));
        out.push(v(
            "edge-unweighted-cells",
            &|o| o.factor.outside_weight = 1.0,
            Quantise::None,
        ));
        out.push(v(
            "edge-mean-unobserved",
            &|o| o.factor.fit_unobserved = false,
            Quantise::None,
        ));
        out.push(v(
            "edge-no-exposure",
            &|o| o.sample.exposure = false,
            Quantise::None,
        ));
        out.push(v(
            "edge-no-pose-refinement",
            &|o| o.sample.refine_poses = false,
            Quantise::None,
        ));
        out.push(v(
            "edge-one-sided",
            &|o| o.sample.two_sided = false,
            Quantise::None,
        ));
        out.push(v(
            "edge-own-chroma-views",
            &|o| o.store.chroma_codebook = 0,
            Quantise::None,
        ));
        // NMF terms are not nested: one encode per K.
        for k in 1..=base.terms.k {
            out.push(v(
                "edge-nmf",
                &|o| {
                    o.factor.method = Factoring::Nmf;
                    o.terms.k = k;
                },
                Quantise::None,
            ));
        }
    }
    out
}

/// The model as the variant stores it. The 8-bit variant goes through the
/// archive writer and decoder; if that fails the row would silently measure
/// the unquantised model, so it is an error instead.
fn quantised(model: &Model, q: Quantise, quantum: f32) -> Result<Model> {
    match q {
        Quantise::None => Ok(model.clone()),
        Quantise::F16 => {
            let mut m = model.clone();
            for e in &mut m.maps {
                for terms in &mut e.channels {
                    for t in terms {
                        for v in t.surface.iter_mut().chain(t.view.iter_mut()) {
                            *v = half::f16::from_f32(*v).to_f32();
                        }
                    }
                }
            }
            Ok(m)
        }
        Quantise::Archive8 => {
            let fail = BenchError::RoundTrip;
            let mut cur = std::io::Cursor::new(Vec::new());
            let info = crate::archive::WriteInfo {
                quantum,
                ..Default::default()
            };
            crate::archive::write_to(&mut cur, model, &info)
                .map_err(|e| fail(format!("writing: {e}")))?;
            let (asm, status) = crate::archive::read_bytes(cur.get_ref(), None);
            if let Some(why) = status.stopped {
                return Err(fail(format!("reading back: {why}")));
            }
            asm.into_model()
                .ok_or_else(|| fail("reading back: no geometry".into()))
        }
    }
}

/// The archive's byte count through each term, as `lfm encode` writes it
/// with the writer's `quantum`.
/// The table of contents of the archive `lfm encode` would write for `model`.
fn archive_toc(model: &Model, quantum: f32) -> Result<Vec<crate::archive::format::TocEntry>> {
    let mut cur = std::io::Cursor::new(Vec::new());
    let info = crate::archive::WriteInfo {
        quantum,
        ..Default::default()
    };
    crate::archive::write_to(&mut cur, model, &info)
        .map_err(|e| BenchError::RoundTrip(format!("writing: {e}")))
}

/// Bytes from the file start through each term.
fn archive_prefixes(model: &Model, quantum: f32) -> Result<Vec<u64>> {
    let toc = archive_toc(model, quantum)?;
    let terms = toc.iter().map(|e| e.term as usize).max().unwrap_or(0);
    Ok((1..=terms)
        .map(|k| {
            toc.iter()
                .filter(|e| e.term as usize == k)
                .map(|e| e.end())
                .max()
                .unwrap_or(0)
        })
        .collect())
}

/// Runs every variant and baseline on the capture's test views.
pub fn run(
    capture: &Capture,
    base: &Options,
    a: &AccuracyOptions,
) -> Result<(Accuracy, Vec<NamedFile>)> {
    let mut base = base.clone();
    base.terms.k = if a.quick { a.k_max.min(2) } else { a.k_max };
    let test: Vec<&crate::model::Camera> = capture
        .test
        .iter()
        .take(if a.quick { 4 } else { usize::MAX })
        .collect();
    let photos = test
        .iter()
        .map(|c| c.load_image())
        .collect::<Result<Vec<_>, _>>()?;
    let t0 = Instant::now();
    let sampled = encode::sample(capture, &base)?;
    let sampling = t0.elapsed().as_secs_f64();
    let mut rows = Vec::new();
    let mut raw = Vec::new();
    let mut images = Vec::new();
    let n_views = test.len().max(1) as f64;
    let mut fig5: Vec<(String, Vec<Option<[f32; 3]>>)> = Vec::new();
    for var in variants(&base, a) {
        let t = Instant::now();
        let o = &var.opts;
        let shares_sampling = o.sample == base.sample;
        let (enc, own_sampling): (Encoded, f64) = if shares_sampling {
            (encode::encode_sampled(capture, &sampled, o)?, sampling)
        } else {
            (encode::encode(capture, o)?, 0.0)
        };
        // What encoding to this row's K alone costs: the whole encode less the
        // factoring time that only larger K needed.
        let whole = own_sampling + t.elapsed().as_secs_f64();
        let full_factoring = enc.report.timings.factoring.as_secs_f64();
        let model = quantised(&enc.model, var.quantise, var.opts.quantum())?;
        let prefixes = archive_prefixes(&enc.model, var.opts.quantum())?;
        let geom = &model.geometry;
        let bvh = Bvh::new(&geom.positions, &geom.triangles);
        let gbs: Vec<GBuffer> = test.iter().map(|c| GBuffer::new(geom, &bvh, c)).collect();
        if var.quantise == Quantise::None && !raw.iter().any(|(n, _)| *n == var.name) {
            let mut sse = Sse::default();
            for (gb, photo) in gbs.iter().zip(&photos) {
                image_sse(
                    &gb.shade(
                        geom,
                        enc.report
                            .raw
                            .as_ref()
                            .expect("a whole encode keeps its field"),
                    ),
                    photo,
                    &mut sse,
                );
            }
            raw.push((var.name.clone(), sse.psnr()));
        }
        let raw_bytes = geom.raw_resampled_bytes();
        for (k, terms) in enc.report.row_terms.iter().enumerate() {
            let field = Truncated {
                model: &model,
                terms,
            };
            let (mut sse, mut ssim) = (Sse::default(), Sse::default());
            let mut shade_s = 0.0;
            for (i, (gb, photo)) in gbs.iter().zip(&photos).enumerate() {
                let t = Instant::now();
                let img = gb.shade(geom, &field);
                shade_s += t.elapsed().as_secs_f64();
                image_sse(&img, photo, &mut sse);
                image_ssim(&img, photo, &mut ssim);
                if i == 0 {
                    if var.name == "edge-uniform" {
                        images.push((format!("k{}", k + 1), img.clone()));
                    }
                    if k == 1 && (var.name == "edge-uniform" || var.name == "vertex-uniform") {
                        fig5.push((var.name.clone(), img));
                    }
                }
            }
            let (_, bytes) = model.map_bytes(|e| terms[e]);
            let err = &enc.report.row_error[k];
            rows.push(Row {
                variant: var.name.clone(),
                k: match var.opts.terms.rule {
                    TermsRule::Psnr(_) => (terms.iter().map(|t| t[0]).sum::<usize>() as f64
                        / terms.len().max(1) as f64)
                        .ceil() as usize,
                    _ => enc.report.row_k[k],
                },
                mean_y_terms: terms.iter().map(|t| t[0] as f64).sum::<f64>()
                    / terms.len().max(1) as f64,
                image_psnr_db: sse.psnr(),
                ssim: ssim.sum / ssim.count.max(1) as f64,
                approx_psnr_normal_db: crate::eval::psnr(err.sse_normal, err.n_normal),
                approx_psnr_highlight_db: crate::eval::psnr(err.sse_highlight, err.n_highlight),
                bytes,
                compression_ratio: raw_bytes as f64 / bytes.max(1) as f64,
                archive_bytes: prefixes
                    .get(enc.report.row_k[k].saturating_sub(1))
                    .or(prefixes.last())
                    .copied()
                    .unwrap_or(0),
                encode_seconds: whole - full_factoring
                    + enc.report.timings.row_factoring_seconds[k],
                view_resampling_seconds: enc.report.timings.view_resampling.as_secs_f64(),
                factoring_seconds: enc.report.timings.row_factoring_seconds[k],
                render_ms_per_frame: 1e3 * shade_s / n_views,
            });
        }
    }
    // Baselines, on the edge-uniform geometry.
    let enc = encode::encode_sampled(capture, &sampled, &base)?;
    let geom = &enc.model.geometry;
    let bvh = Bvh::new(&geom.positions, &geom.triangles);
    let raw_bytes = geom.raw_resampled_bytes();
    let texels: Vec<Vec<[f32; 3]>> = (0..geom.triangles.len())
        .map(|t| sampled.texel_median(t))
        .collect();
    let tex_bytes: u64 = texels.iter().map(|t| t.len() as u64 * 3).sum();
    // The mesh as the archive carries it (its geometry chunk): a lumigraph
    // needs it as much as the light field does.
    let mesh_bytes: u64 = archive_toc(&enc.model, base.quantum())?
        .iter()
        .filter(|e| e.kind == crate::archive::format::KIND_GEOMETRY)
        .map(|e| e.stored_len)
        .sum();
    let photo_files = capture.train_photo_bytes()?;
    let mut notes = Vec::new();
    // Each baseline is scored as soon as it is built and then dropped: a
    // lumigraph holds every photo decoded, and holding the dozen of them at
    // once took 5 GB on the demo.
    let mut score = |name: &str, bytes: u64, baseline: Baseline| {
        let (mut sse, mut ssim) = (Sse::default(), Sse::default());
        let mut shade_s = 0.0;
        for (i, (cam, photo)) in test.iter().zip(&photos).enumerate() {
            let gb = GBuffer::new(geom, &bvh, cam);
            let t = Instant::now();
            let img = match baseline {
                Baseline::Texture => render_texture(&gb, geom, &texels),
                Baseline::TexelLumigraph => {
                    render_texel_lumigraph(&gb, geom, &sampled, 4, cam.center())
                }
                Baseline::Photos(ulr) => ulr.render(&gb, geom, &bvh, cam),
            };
            shade_s += t.elapsed().as_secs_f64();
            image_sse(&img, photo, &mut sse);
            image_ssim(&img, photo, &mut ssim);
            if i == 0 && (name == "texture" || name == "ulr") {
                images.push((name.to_string(), img));
            }
        }
        rows.push(Row {
            variant: name.to_string(),
            k: 0,
            mean_y_terms: 0.0,
            image_psnr_db: sse.psnr(),
            ssim: ssim.sum / ssim.count.max(1) as f64,
            approx_psnr_normal_db: f64::NAN,
            approx_psnr_highlight_db: f64::NAN,
            bytes,
            compression_ratio: raw_bytes as f64 / bytes.max(1) as f64,
            // What a reader fetches: the photos' files (ulr), their encoded
            // files (ulr-CODEC-qQ), with the mesh; a texture has no file.
            archive_bytes: if matches!(baseline, Baseline::Photos(_)) {
                bytes
            } else {
                0
            },
            encode_seconds: if name == "texture" { sampling } else { 0.0 },
            view_resampling_seconds: 0.0,
            factoring_seconds: 0.0,
            render_ms_per_frame: 1e3 * shade_s / n_views,
        });
    };
    score("texture", tex_bytes, Baseline::Texture);
    // The photos' samples on the texels, as f16 RGB: the lattice's ceiling.
    let sample_bytes: u64 = (0..geom.triangles.len())
        .map(|t| {
            sampled
                .view_samples(t)
                .iter()
                .map(|s| s.colour.len() as u64 * 6)
                .sum::<u64>()
        })
        .sum();
    score("texel-lumigraph", sample_bytes, Baseline::TexelLumigraph);
    score(
        "ulr",
        photo_files + mesh_bytes,
        Baseline::Photos(&Lumigraph::new(capture, 4)?),
    );
    let codecs: Vec<PhotoCodec> = PhotoCodec::ALL
        .into_iter()
        .filter(|c| c.available())
        .collect();
    for codec in PhotoCodec::ALL.iter().filter(|c| !codecs.contains(c)) {
        notes.push(format!(
            "{}: its tools are not on PATH; no {} photo baseline",
            codec.name(),
            codec.name()
        ));
    }
    // The photos are decoded and written as the codecs' inputs once.
    let inputs = (!codecs.is_empty())
        .then(|| PhotoInputs::write(capture))
        .transpose()?;
    for &codec in &codecs {
        let Some(inputs) = &inputs else { break };
        for &q in codec.qualities(a.quick) {
            let (sizes, decoded) = inputs.ship(codec, q)?;
            score(
                &format!("ulr-{}-q{q}", codec.name()),
                sizes.iter().sum::<u64>() + mesh_bytes,
                Baseline::Photos(&Lumigraph::from_photos(&capture.train, &decoded, 4)),
            );
            // The progressive alternative to a light field: the first n
            // AVIF photos as they would stream (the capture's order), the
            // lumigraph of what has arrived.
            if codec == PhotoCodec::Avif && q == 50 {
                let all = capture.train.len();
                let firsts: &[usize] = if a.quick {
                    &[all / 4]
                } else {
                    &[all / 16, all / 8, all / 4, all / 2]
                };
                for &n in firsts.iter().filter(|&&n| n >= 4) {
                    score(
                        &format!("ulr-avif-q50-first{n}"),
                        sizes[..n].iter().sum::<u64>() + mesh_bytes,
                        Baseline::Photos(&Lumigraph::from_photos(
                            &capture.train[..n],
                            &decoded[..n],
                            4,
                        )),
                    );
                }
                // The same photos in the order a stream of them would best
                // take: each next the one farthest in angle from those sent.
                let order = spread_order(&capture.train, capture.mesh.bounds().center().as_dvec3());
                let cams: Vec<_> = order.iter().map(|&i| capture.train[i].clone()).collect();
                // Moved into that order, not copied: the photos decoded are
                // the largest thing the bench holds.
                let mut decoded: Vec<Option<_>> = decoded.into_iter().map(Some).collect();
                let spread: Vec<_> = order.iter().filter_map(|&i| decoded[i].take()).collect();
                for &n in firsts.iter().filter(|&&n| n >= 4) {
                    score(
                        &format!("ulr-avif-q50-spread{n}"),
                        order[..n].iter().map(|&i| sizes[i]).sum::<u64>() + mesh_bytes,
                        Baseline::Photos(&Lumigraph::from_photos(&cams[..n], &spread[..n], 4)),
                    );
                }
            }
        }
    }
    let mut files = Vec::new();
    if let (Some(cam), Some(photo)) = (test.first(), photos.first()) {
        let gt: Vec<Option<[f32; 3]>> = photo
            .pixels
            .iter()
            .map(|p| (!photo.has_alpha || p[3] > 0.5).then_some([p[0], p[1], p[2]]))
            .collect();
        let (w, h) = (cam.width, cam.height);
        let mut sheet: Vec<(String, Vec<Option<[f32; 3]>>)> =
            vec![("ground truth".into(), gt.clone())];
        sheet.extend(images);
        files.push((
            "contact.png".into(),
            png("contact.png", contact_sheet(w, h, &sheet, &gt))?,
        ));
        let mut f5 = vec![("ground truth".into(), gt.clone())];
        f5.extend(fig5);
        files.push((
            "fig5.png".into(),
            png("fig5.png", contact_sheet(w, h, &f5, &gt))?,
        ));
        files.push((
            "ground_truth.png".into(),
            png("ground_truth.png", rendered_png(w, h, &gt))?,
        ));
    }
    let acc = Accuracy {
        rows,
        raw_image_psnr_db: raw,
        sampling_seconds: sampling,
        test_views: test.len(),
        quick: a.quick,
        notes,
    };
    for (name, plot) in [
        ("rate_distortion.png", super::plots::rate_distortion(&acc)),
        ("psnr_vs_encode_time.png", super::plots::encode_time(&acc)),
    ] {
        let bytes = plot.map_err(|why| BenchError::Plot {
            name: name.to_string(),
            why,
        })?;
        files.push((name.to_string(), bytes));
    }
    Ok((acc, files))
}

/// Images side by side (top row) over their error heat maps against `gt`
/// (bottom row: |error| in sRGB, ×4, black → red → yellow → white).
fn contact_sheet(
    w: u32,
    h: u32,
    imgs: &[(String, Vec<Option<[f32; 3]>>)],
    gt: &[Option<[f32; 3]>],
) -> Result<Vec<u8>, ::image::ImageError> {
    let n = imgs.len() as u32;
    let (sw, sh) = (w * n, h * 2);
    let mut rgba = vec![0u8; (sw * sh * 4) as usize];
    let enc = |v: f32| (linear_to_srgb(v) * 255.0).round() as u8;
    for (k, (_, img)) in imgs.iter().enumerate() {
        for y in 0..h {
            for x in 0..w {
                let i = (y * w + x) as usize;
                let top = ((y * sw + k as u32 * w + x) * 4) as usize;
                if let Some(c) = img[i] {
                    rgba[top..top + 4].copy_from_slice(&[enc(c[0]), enc(c[1]), enc(c[2]), 255]);
                } else {
                    rgba[top + 3] = 255;
                }
                let bot = (((y + h) * sw + k as u32 * w + x) * 4) as usize;
                let g = gt[i].unwrap_or([0.0; 3]);
                let c = img[i].unwrap_or([0.0; 3]);
                let e: f32 = (0..3)
                    .map(|ch| (linear_to_srgb(c[ch]) - linear_to_srgb(g[ch])).abs())
                    .sum::<f32>()
                    / 3.0;
                let t = (e * 4.0).clamp(0.0, 1.0) * 3.0;
                let heat = [
                    t.min(1.0),
                    (t - 1.0).clamp(0.0, 1.0),
                    (t - 2.0).clamp(0.0, 1.0),
                ];
                rgba[bot..bot + 4].copy_from_slice(&[
                    (heat[0] * 255.0) as u8,
                    (heat[1] * 255.0) as u8,
                    (heat[2] * 255.0) as u8,
                    255,
                ]);
            }
        }
    }
    crate::png::write_png_rgba8(sw, sh, &rgba)
}

/// What a baseline row renders.
#[derive(Clone, Copy)]
enum Baseline<'a, 'c> {
    /// The per-texel median of the photos' samples.
    Texture,
    /// ULR over each camera's own texel samples.
    TexelLumigraph,
    /// ULR over photos a reader fetches (their files or a codec's).
    Photos(&'a Lumigraph<'c>),
}

/// The cameras in farthest-point order of their directions from
/// `centre`: first the one nearest the mean direction, then each next the
/// one whose smallest angle to those before is largest (ties to the lower
/// index), so that every prefix covers the sphere of views as evenly as
/// the capture allows.
pub(crate) fn spread_order(cams: &[crate::model::Camera], centre: glam::DVec3) -> Vec<usize> {
    let dirs: Vec<glam::DVec3> = cams
        .iter()
        .map(|c| (c.center() - centre).normalize_or_zero())
        .collect();
    let n = dirs.len();
    if n == 0 {
        return Vec::new();
    }
    let mean = dirs.iter().sum::<glam::DVec3>().normalize_or_zero();
    let first = (0..n)
        .max_by(|&a, &b| {
            dirs[a]
                .dot(mean)
                .total_cmp(&dirs[b].dot(mean))
                .then(b.cmp(&a))
        })
        .unwrap_or(0);
    // The largest cosine to any chosen direction: smallest angle.
    let mut nearest = vec![f64::MIN; n];
    let mut taken = vec![false; n];
    let mut order = Vec::with_capacity(n);
    let mut next = first;
    loop {
        taken[next] = true;
        order.push(next);
        if order.len() == n {
            return order;
        }
        for i in 0..n {
            nearest[i] = nearest[i].max(dirs[i].dot(dirs[next]));
        }
        next = (0..n)
            .filter(|&i| !taken[i])
            .min_by(|&a, &b| nearest[a].total_cmp(&nearest[b]).then(a.cmp(&b)))
            .unwrap_or(0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_spread_order_takes_the_farthest_view_next() {
        let cam = |x: f64, y: f64, z: f64| {
            crate::model::Camera::look_at(
                String::new(),
                std::path::PathBuf::new(),
                glam::DVec3::new(x, y, z) * 3.0,
                glam::DVec3::ZERO,
                if z.abs() > 0.9 {
                    glam::DVec3::Y
                } else {
                    glam::DVec3::Z
                },
                0.8,
                8,
                8,
            )
        };
        // Three cameras close together near +X, one at -X, one at +Y:
        // first the one nearest the mean (the +X one tilted to +Y), then
        // its antipode, then the lone +Y, and the near-duplicates last,
        // the farther of them first.
        let cams = [
            cam(1.0, 0.0, 0.0),
            cam(0.99, 0.1, 0.0),
            cam(0.99, -0.1, 0.0),
            cam(-1.0, 0.0, 0.0),
            cam(0.0, 1.0, 0.0),
        ];
        let order = spread_order(&cams, glam::DVec3::ZERO);
        assert_eq!(order, [1, 3, 4, 2, 0]);
    }

    #[test]
    fn a_failed_archive_round_trip_is_an_error_not_the_unquantised_model() {
        // A NaN map cannot be stored: the 8-bit row is an error, not a
        // silent measurement of the float model.
        let mut g = crate::model::Geometry {
            positions: vec![glam::Vec3::ZERO, glam::Vec3::X, glam::Vec3::Y],
            normals: vec![glam::Vec3::Z; 3],
            triangles: vec![[0, 1, 2]],
            partition: crate::model::Partition::Edge,
            elements: Vec::new(),
            triangle_elements: vec![[u32::MAX; 3]],
            triangle_slots: vec![[0; 3]],
            size_classes: vec![2],
            triangle_class: vec![0],
            view_res: 2,
            colour: Default::default(),
        };
        g.elements.push(crate::model::Element {
            triangles: vec![0],
            texel_offsets: vec![0],
            rows: 3,
            frame: [glam::Vec3::X, glam::Vec3::Y, glam::Vec3::Z],
            centre: glam::Vec3::ZERO,
        });
        g.triangle_elements[0][0] = 0;
        let mut maps = crate::model::ElementMaps::default();
        maps.channels[0].push(crate::model::Term {
            surface: vec![f32::NAN, 0.0, 0.0],
            view: vec![1.0; 4],
        });
        let model = Model {
            geometry: g,
            maps: vec![maps],
            coarse: Vec::new(),
        };
        let e = quantised(&model, Quantise::Archive8, 0.0)
            .expect_err("a NaN map cannot round-trip")
            .to_string();
        assert!(e.contains("8-bit archive round trip"), "{e}");
        maps_finite_round_trip(model);
    }

    fn maps_finite_round_trip(mut model: Model) {
        model.maps[0].channels[0][0].surface[0] = 0.5;
        let m = quantised(&model, Quantise::Archive8, 0.0).expect("a finite map round-trips");
        assert!((m.maps[0].channels[0][0].surface[0] - 0.5).abs() < 1e-3);
    }

    #[test]
    fn an_image_that_cannot_be_encoded_is_an_error() {
        // A zero-sized sheet has no PNG: an error, not an empty file.
        assert!(contact_sheet(0, 0, &[], &[]).is_err());
    }
}
