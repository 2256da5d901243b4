//! Fidelity per byte (archive 2.0's encoder): the defaults against the 0.1
//! rules on an outside capture, and the shared chroma view maps (the
//! codebook) through the archive.

use crate::util;
use lfm::capture::Capture;
use lfm::encode::visibility::SampleRule;
use lfm::encode::{
    FactorOptions, Options, SampleOptions, StoreOptions, TermOptions, TexelRule, ViewOptions,
    encode,
};
use lfm::eval::eval_model;
use lfm::model::Model;

/// The 0.1 encoder's rules, each 2.0 lever switched back.
fn rules_0_1(terms: usize) -> Options {
    Options {
        terms: TermOptions::with_k(terms),
        sample: SampleOptions {
            rule: SampleRule::Strict,
            k_part: 0.3,
            texel_rule: TexelRule::Sharpest,
            texel_density: 0.5,
            size_classes: vec![2, 4, 8, 16, 32],
            two_sided: false,
            ..Default::default()
        },
        views: ViewOptions {
            k_full: 0.9,
            ..Default::default()
        },
        factor: FactorOptions {
            outside_weight: 1.0,
            fit_unobserved: false,
            ..Default::default()
        },
        store: StoreOptions {
            chroma_codebook: 0,
            ..Default::default()
        },
        ..Default::default()
    }
}

fn archive(model: &Model) -> Vec<u8> {
    let mut cur = std::io::Cursor::new(Vec::new());
    lfm::archive::write_to(&mut cur, model, &Default::default()).unwrap();
    cur.into_inner()
}

fn decoded(bytes: &[u8]) -> Model {
    let (asm, status) = lfm::archive::read_bytes(bytes, None);
    assert_eq!(status.stopped, None);
    asm.into_model().unwrap()
}

/// On the teapot (Mitsuba, anti-aliased silhouettes, a full sphere of 200
/// views) the defaults give more image PSNR for fewer bytes than the 0.1
/// rules: one term of the defaults against two of 0.1. Measured: 27.95
/// against 27.28 dB in 1.23 against 3.07 MB of archive (the whole
/// comparison in `docs/fidelity.md`, *Fidelity per byte*); the test asks for
/// +0.4 dB in at most half the bytes.
#[test]
fn defaults_beat_the_0_1_rules_per_byte_on_the_teapot() {
    let Some(dir) = util::shared_capture("teapot") else {
        return;
    };
    let cap = Capture::open(&dir).unwrap();
    let run = |opts: &Options| {
        let model = decoded(&archive(&encode(&cap, opts).unwrap().model));
        let bytes = archive(&model).len();
        let k = opts.terms.k;
        let psnr = eval_model(&cap, &model, &[(k, 0)], None).unwrap().terms[0].image_psnr_db;
        (psnr, bytes)
    };
    let (new_db, new_bytes) = run(&Options {
        terms: TermOptions::with_k(1),
        ..Default::default()
    });
    let (old_db, old_bytes) = run(&rules_0_1(2));
    eprintln!(
        "teapot: K=1 {new_db:.2} dB in {new_bytes} bytes against 0.1's K=2 {old_db:.2} dB in {old_bytes}"
    );
    assert!(new_db >= old_db + 0.4, "{new_db:.2} against {old_db:.2} dB");
    assert!(
        (new_bytes as f64) <= 0.5 * old_bytes as f64,
        "{new_bytes} against {old_bytes} bytes"
    );
}

/// The teapot is an open mesh: its body's inside shows through the gap
/// under the lid and inside the spout. With back sides those pixels get
/// the inside's own light field instead of the outside's, with one term
/// each. Measured at K = 1: 27.19 dB one-sided, 27.95 dB with 396 back
/// sides; the test asks for +0.5 dB, and at K = 2 for the back sides'
/// elements to hold one term per channel while the others hold two.
#[test]
fn back_sides_of_an_open_mesh_pay_on_the_teapot() {
    let Some(dir) = util::shared_capture("teapot") else {
        return;
    };
    let cap = Capture::open(&dir).unwrap();
    let n = cap.mesh.triangles.len();
    let run = |two_sided: bool| {
        let enc = encode(
            &cap,
            &Options {
                terms: TermOptions::with_k(2),
                sample: SampleOptions {
                    two_sided,
                    ..Default::default()
                },
                ..Default::default()
            },
        )
        .unwrap();
        let psnr = eval_model(&cap, &enc.model, &[(1, 0)], None).unwrap().terms[0].image_psnr_db;
        (psnr, enc)
    };
    let (one_db, one) = run(false);
    let (two_db, two) = run(true);
    let twins = two.report.back_sides;
    eprintln!("teapot K=1: one-sided {one_db:.2} dB, with {twins} back sides {two_db:.2} dB");
    assert_eq!(one.report.back_sides, 0);
    assert_eq!(one.model.geometry.triangles.len(), n);
    assert!(
        twins > 100 && two.model.geometry.triangles.len() == n + twins,
        "{twins} back sides"
    );
    assert!(two_db >= one_db + 0.5, "{two_db:.2} against {one_db:.2} dB");
    let geom = &two.model.geometry;
    let (mut back, mut front) = (0, 0);
    for (el, maps) in geom.elements.iter().zip(&two.model.maps) {
        let terms = maps.channels.each_ref().map(|c| c.len());
        if el.triangles.iter().all(|&t| t as usize >= n) {
            assert_eq!(terms, [1, 1, 1]);
            back += 1;
        } else {
            assert!(el.triangles.iter().all(|&t| (t as usize) < n));
            assert_eq!(terms[0], 2);
            front += 1;
        }
    }
    assert!(back > 0 && front > 0);
}

/// Two rules of the fit, each checked on top of the one before. The view
/// cells outside the hull of an element's views weigh 0.01: at full weight
/// they repeat the most grazing views many times over and take the first
/// terms' rank. Then the luma entries no view observes start at the best
/// rank-one fit to the observed ones instead of the texel's mean. Measured
/// on the teapot at K = 1 / 2: 27.95 / 28.87 dB with neither, 28.11 / 28.95
/// weighted, 28.24 / 29.02 with both (K = 3: 29.23, 29.27, 29.35). The
/// test asks for +0.08 dB at K = 1 from each and no loss at K = 2.
#[test]
fn the_fit_weighs_what_views_cover_on_the_teapot() {
    let Some(dir) = util::shared_capture("teapot") else {
        return;
    };
    let cap = Capture::open(&dir).unwrap();
    let base = Options {
        terms: TermOptions::with_k(2),
        ..Default::default()
    };
    let sampled = lfm::encode::sample(&cap, &base).unwrap();
    let run = |outside_weight: f32, fit_unobserved: bool| {
        let opts = Options {
            factor: FactorOptions {
                outside_weight,
                fit_unobserved,
                ..base.factor.clone()
            },
            ..base.clone()
        };
        let enc = lfm::encode::encode_sampled(&cap, &sampled, &opts).unwrap();
        let t = eval_model(&cap, &enc.model, &[(1, 0), (2, 0)], None)
            .unwrap()
            .terms;
        [t[0].image_psnr_db, t[1].image_psnr_db]
    };
    let flat = run(1.0, false);
    let weighted = run(base.factor.outside_weight, false);
    let both = run(base.factor.outside_weight, base.factor.fit_unobserved);
    eprintln!("teapot K=1/2: {flat:.2?}, weighted {weighted:.2?}, and filled {both:.2?} dB");
    for (new, old) in [(weighted, flat), (both, weighted)] {
        assert!(new[0] >= old[0] + 0.08, "{new:?} against {old:?}");
        assert!(new[1] >= old[1] - 0.01, "{new:?} against {old:?}");
    }
}

/// Chroma view maps are shared: per term and channel at most the codebook's
/// codewords appear, elements with one codeword decode to identical maps
/// (their bytes repeat, which zstd stores as a back-reference), the archive
/// round-trips each within its quantisation bound, and sharing costs little.
#[test]
fn shared_chroma_view_maps_round_trip_and_cost_little() {
    let dir = util::tmp();
    let cap = Capture::open(&util::simulate_into(
        dir.path(),
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 64, 64, 40, 3),
    ))
    .unwrap();
    let shared = encode(
        &cap,
        &Options {
            terms: TermOptions::with_k(2),
            store: StoreOptions {
                chroma_codebook: 4,
                ..Default::default()
            },
            ..Default::default()
        },
    )
    .unwrap()
    .model;
    let own = encode(
        &cap,
        &Options {
            terms: TermOptions::with_k(2),
            store: StoreOptions {
                chroma_codebook: 0,
                ..Default::default()
            },
            ..Default::default()
        },
    )
    .unwrap()
    .model;
    let distinct = |m: &Model, c: usize| {
        let mut maps: Vec<Vec<u32>> = m
            .maps
            .iter()
            .filter_map(|e| e.channels[c].first())
            .map(|t| t.view.iter().map(|v| v.to_bits()).collect())
            .collect();
        maps.sort();
        maps.dedup();
        maps.len()
    };
    for c in 1..3 {
        assert!(
            distinct(&shared, c) <= 4,
            "channel {c}: {}",
            distinct(&shared, c)
        );
        assert!(
            distinct(&own, c) > 100,
            "channel {c} unshared: {}",
            distinct(&own, c)
        );
    }
    // Luma keeps its own maps.
    assert!(distinct(&shared, 0) > 100);
    // Through the archive: within range / 510, and one codeword one map.
    let back = decoded(&archive(&shared));
    let mut by_word: std::collections::HashMap<Vec<u32>, Vec<f32>> = Default::default();
    for (m, b) in shared.maps.iter().zip(&back.maps) {
        for c in 1..3 {
            for (t, u) in m.channels[c].iter().zip(&b.channels[c]) {
                let lo = t.view.iter().copied().fold(f32::INFINITY, f32::min);
                let hi = t.view.iter().copied().fold(f32::NEG_INFINITY, f32::max);
                for (x, y) in t.view.iter().zip(&u.view) {
                    assert!((x - y).abs() <= (hi - lo) / 510.0 + 1e-6, "{x} vs {y}");
                }
                let key: Vec<u32> = t.view.iter().map(|v| v.to_bits()).collect();
                let prev = by_word.entry(key).or_insert_with(|| u.view.clone());
                assert_eq!(prev, &u.view, "one codeword decoded two ways");
            }
        }
    }
    // Sharing costs little image PSNR, and saves bytes.
    let psnr = |m: &Model| eval_model(&cap, m, &[(2, 0)], None).unwrap().terms[0].image_psnr_db;
    let (a, b) = (
        psnr(&decoded(&archive(&shared))),
        psnr(&decoded(&archive(&own))),
    );
    eprintln!("torus K=2: shared chroma {a:.2} dB, own {b:.2} dB");
    assert!(a >= b - 0.15, "{a:.2} against {b:.2} dB");
    assert!(archive(&shared).len() < archive(&own).len());
}

/// The coarse level (archive 2.1): the bytes up to its chunk decode alone
/// to a model with no term but a colour per vertex, within 8-bit sRGB of
/// the encoder's, that renders the object far better than background and
/// costs a few per cent of the archive.
#[test]
fn the_coarse_level_decodes_alone_and_shows_the_object() {
    let dir = util::tmp();
    let cap = Capture::open(&util::simulate_into(
        dir.path(),
        &util::torus_scene(r#""diffuse", "glossy""#, 64, 64, 40, 3),
    ))
    .unwrap();
    let model = encode(
        &cap,
        &Options {
            terms: TermOptions::with_k(2),
            ..Default::default()
        },
    )
    .unwrap()
    .model;
    assert_eq!(model.coarse.len(), model.geometry.positions.len());
    let bytes = archive(&model);
    let ins = lfm::archive::inspect_bytes(&bytes, true).unwrap();
    assert_eq!((ins.header.major, ins.header.minor), (2, 1));
    let coarse = &ins.chunks[2];
    assert_eq!(coarse.kind, lfm::archive::format::KIND_COARSE);
    let end = (coarse.offset + coarse.stored_len) as usize;
    let (asm, status) = lfm::archive::read_bytes(&bytes[..end], None);
    // A prefix: read to its end, which the reader reports, with no term.
    assert_eq!(status.complete_terms, 0);
    assert!(status.stopped.unwrap_or_default().contains("truncated"));
    let alone = asm.into_model().unwrap();
    assert!(
        alone
            .maps
            .iter()
            .all(|m| m.channels.iter().all(Vec::is_empty))
    );
    for (a, b) in alone.coarse.iter().zip(&model.coarse) {
        for ch in 0..3 {
            let (x, y) = (
                lfm::model::linear_to_srgb(a[ch]),
                lfm::model::linear_to_srgb(b[ch].clamp(0.0, 1.0)),
            );
            assert!((x - y).abs() <= 0.5 / 255.0 + 1e-5, "{a:?} against {b:?}");
        }
    }
    let k0 = eval_model(&cap, &alone, &[(0, 0)], None).unwrap().terms[0].image_psnr_db;
    let mut bare = alone.clone();
    bare.coarse.clear();
    let background = eval_model(&cap, &bare, &[(0, 0)], None).unwrap().terms[0].image_psnr_db;
    eprintln!(
        "coarse {k0:.2} dB, background {background:.2} dB, {end} of {} bytes",
        bytes.len()
    );
    assert!(k0 >= background + 6.0, "{k0:.2} against {background:.2} dB");
    // Header, geometry and the coarse level: 12 % here (a 64 × 64 capture's
    // maps are small against its mesh; the teapot's first picture is 3.8 %
    // of its archive, the demo's 3.2 %), and the coarse chunk itself three
    // bytes a vertex.
    assert!(end * 6 <= bytes.len(), "{end} of {} bytes", bytes.len());
    let stored = coarse.stored_len as usize;
    assert!(stored <= 4 + 3 * model.coarse.len(), "{stored} bytes");
    // And a prefix of the geometry alone, without it, still reads.
    let geometry_end = (ins.chunks[1].offset + ins.chunks[1].stored_len) as usize;
    let (asm, status) = lfm::archive::read_bytes(&bytes[..geometry_end], None);
    assert_eq!(status.complete_terms, 0);
    assert!(asm.into_model().unwrap().coarse.is_empty());
}

/// Archive 2.1's writer stored each map at its range / 255; the floor
/// (`--quant-step`, archive::quantise) stops flat maps from spending 8 bits
/// on noise, and the 20×20 grid that the saving pays for resolves the views
/// better. Measured with `--terms 3`: 29.35 dB in 2.52 MB (16×16, range /
/// 255), 29.57 dB in 2.94 MB (20×20, range / 255), 29.56 dB in 2.01 MB (the
/// defaults). The test asks the defaults for +0.1 dB in at most 90 % of the
/// old bytes, and the floor alone for at most 0.05 dB in at least a quarter
/// fewer bytes.
#[test]
fn the_quantisation_floor_pays_for_a_finer_view_grid_on_the_teapot() {
    let Some(dir) = util::shared_capture("teapot") else {
        return;
    };
    let cap = Capture::open(&dir).unwrap();
    let k = 3;
    let written = |model: &Model, quantum: f32| {
        let mut cur = std::io::Cursor::new(Vec::new());
        let info = lfm::archive::WriteInfo {
            quantum,
            ..Default::default()
        };
        lfm::archive::write_to(&mut cur, model, &info).unwrap();
        let bytes = cur.into_inner();
        let back = decoded(&bytes);
        let psnr = eval_model(&cap, &back, &[(k, 0)], None).unwrap().terms[0].image_psnr_db;
        (psnr, bytes.len())
    };
    let new = Options {
        terms: TermOptions {
            k,
            ..Default::default()
        },
        ..Default::default()
    };
    let old = Options {
        views: ViewOptions {
            res: 16,
            ..new.views.clone()
        },
        ..new.clone()
    };
    let fine = encode(&cap, &new).unwrap().model;
    let (new_db, new_bytes) = written(&fine, new.quantum());
    let (unfloored_db, unfloored_bytes) = written(&fine, 0.0);
    let (old_db, old_bytes) = written(&encode(&cap, &old).unwrap().model, 0.0);
    eprintln!(
        "teapot K=3: {new_db:.2} dB in {new_bytes} B; unfloored {unfloored_db:.2} in \
         {unfloored_bytes}; 16x16 unfloored {old_db:.2} in {old_bytes}"
    );
    assert!(new_db >= old_db + 0.1, "{new_db:.2} against {old_db:.2} dB");
    assert!(
        new_bytes as f64 <= 0.9 * old_bytes as f64,
        "{new_bytes} against {old_bytes} B"
    );
    assert!(
        new_db >= unfloored_db - 0.05,
        "{new_db:.2} against {unfloored_db:.2} dB"
    );
    assert!(
        new_bytes as f64 <= 0.75 * unfloored_bytes as f64,
        "{new_bytes} against {unfloored_bytes} B"
    );
}
