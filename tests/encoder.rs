//! The whole encoder on small captures: no NaN or Inf anywhere in the model,
//! the same input gives the same model, boundary and non-manifold edges are
//! encoded, view resampling survives grazing, duplicate and collinear views,
//! and on a reduced demo capture the paper's claims are measured.

use crate::util::{self, write};
use lfm::capture::Capture;
use lfm::encode::views::ViewSet;
use lfm::encode::{
    FactorOptions, Options, SampleOptions, TermOptions, TermsRule, ViewOptions, encode,
};
use lfm::model::Partition;

fn tiny_capture(dir: &std::path::Path) -> Capture {
    let out = util::simulate_into(
        dir,
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 48, 48, 16, 3),
    );
    Capture::open(&out).unwrap()
}

fn assert_finite(enc: &lfm::encode::Encoded) {
    assert_eq!(enc.model.first_non_finite(), None, "a map holds NaN or Inf");
    for el in &enc.model.geometry.elements {
        assert!(el.frame.iter().chain([&el.centre]).all(|v| v.is_finite()));
    }
}

#[test]
fn tiny_capture_encodes_finite_and_deterministic() {
    let dir = util::tmp();
    let cap = tiny_capture(dir.path());
    let opts = Options {
        terms: TermOptions::with_k(3),
        ..Default::default()
    };
    let a = encode(&cap, &opts).unwrap();
    assert_finite(&a);
    let g = &a.model.geometry;
    assert_eq!(g.elements.len(), cap.mesh.edge_table().len());
    // At most the rule's terms (3 for Y, 2 per chroma channel); fewer only
    // where the matrix runs out of rank (an element seen from one or two
    // cameras). With 16 small photos the torus's inner ring is partly never
    // seen well enough (K > 0.3) to sample: those elements have no term.
    for m in &a.model.maps {
        assert!(m.channels[0].len() <= 3 && m.channels[1].len() <= 2 && m.channels[2].len() <= 2);
    }
    let seen = a
        .model
        .maps
        .iter()
        .filter(|m| !m.channels[0].is_empty())
        .count();
    assert!(
        seen * 5 >= a.model.maps.len() * 4,
        "only {seen} of {} elements have a term",
        a.model.maps.len()
    );
    let full = a
        .model
        .maps
        .iter()
        .filter(|m| m.channels[0].len() == 3)
        .count();
    assert!(
        full * 2 >= a.model.maps.len(),
        "only {full} elements have 3 terms"
    );
    // Per-K factoring time: one row per K, growing with K, within the
    // measured wall time (the report's error rows are not encoding).
    let t = &a.report.timings.row_factoring_seconds;
    assert_eq!(t.len(), 3);
    assert!(t[0] > 0.0 && t.windows(2).all(|w| w[0] <= w[1]), "{t:?}");
    assert!(t[2] <= a.report.timings.factoring.as_secs_f64() + 1e-9);
    let b = encode(&cap, &opts).unwrap();
    assert!(
        a.model == b.model,
        "the same capture gave a different model"
    );
    // Without the report's approximation errors, the same model (they are
    // measured, not used) and no error rows.
    let quiet = encode(
        &cap,
        &Options {
            factor: FactorOptions {
                approximation_errors: false,
                ..opts.factor.clone()
            },
            ..opts.clone()
        },
    )
    .unwrap();
    assert!(
        quiet.model == a.model,
        "skipping the errors changed the model"
    );
    assert!(
        a.report
            .row_error
            .iter()
            .all(|r| r.n_normal + r.n_highlight > 0)
    );
    assert!(
        quiet
            .report
            .row_error
            .iter()
            .all(|r| r.n_normal + r.n_highlight == 0)
    );
    let report = lfm::bench::report(&cap, &a, &opts).unwrap();
    assert_eq!(report.terms.len(), 3);
    for r in &report.terms {
        assert!(
            r.image_psnr_db.is_finite() && r.image_psnr_db > 10.0,
            "{r:?}"
        );
        assert!(
            r.approx_psnr_normal_db.is_finite() && r.approx_psnr_highlight_db.is_finite(),
            "{r:?}"
        );
    }
    // More terms never approximate the matrices worse.
    for w in report.terms.windows(2) {
        assert!(w[1].approx_psnr_normal_db >= w[0].approx_psnr_normal_db - 1e-9);
        assert!(w[1].bytes >= w[0].bytes);
    }
    assert!(report.raw_image_psnr_db.is_finite());
    let json = serde_json::to_value(&report).unwrap();
    for key in ["raw_image_psnr_db", "terms"] {
        assert!(json.get(key).is_some(), "{key} missing");
    }
    for key in [
        "k",
        "image_psnr_db",
        "approx_psnr_normal_db",
        "approx_psnr_highlight_db",
        "bytes",
    ] {
        assert!(json["terms"][0].get(key).is_some(), "terms[].{key} missing");
    }
}

#[test]
fn every_rule_and_partition_stays_finite() {
    let dir = util::tmp();
    let cap = tiny_capture(dir.path());
    for (partition, rule) in [
        (Partition::Vertex, TermsRule::Uniform),
        (Partition::Edge, TermsRule::Brightness),
        (Partition::Edge, TermsRule::Psnr(40.0)),
    ] {
        let opts = Options {
            partition,
            terms: TermOptions {
                k: 2,
                rule,
                ..Default::default()
            },
            views: ViewOptions {
                res: 8,
                ..Default::default()
            },
            ..Default::default()
        };
        let enc = encode(&cap, &opts).unwrap();
        assert_finite(&enc);
        if partition == Partition::Vertex {
            assert_eq!(enc.model.geometry.elements.len(), cap.mesh.positions.len());
        }
        if let TermsRule::Psnr(_) = rule {
            assert!(
                enc.report
                    .psnr_terms
                    .iter()
                    .all(|&k| (1..=opts.terms.max).contains(&k))
            );
        }
    }
}

#[test]
fn open_and_non_manifold_meshes_encode() {
    // A hemisphere-like open cap plus a fin sharing one edge with it: boundary
    // edges, and a non-manifold edge used by three triangles.
    let dir = util::tmp();
    let mut obj = String::new();
    let n = 8;
    for j in 0..=3 {
        for i in 0..n {
            let (th, ph) = (j as f32 * 0.4, i as f32 * std::f32::consts::TAU / n as f32);
            obj += &format!(
                "v {} {} {}\n",
                th.sin() * ph.cos(),
                th.sin() * ph.sin(),
                th.cos()
            );
        }
    }
    for j in 0..3 {
        for i in 0..n {
            let a = j * n + i + 1;
            let b = j * n + (i + 1) % n + 1;
            let (c, d) = (a + n, b + n);
            obj += &format!("f {a} {c} {b}\nf {b} {c} {d}\n");
        }
    }
    // The fin: a triangle on the edge (v9, v10) sticking out.
    obj += "v 0.8 0.8 1.2\n";
    obj += &format!("f 9 10 {}\n", 4 * n + 1);
    // A sliver on a rim edge: its apex sits 1e-4 of the edge's length off
    // the edge's midpoint, so its angles at the rim are about 0.01°.
    let rim = |i: usize| {
        let (th, ph) = (1.2f32, i as f32 * std::f32::consts::TAU / n as f32);
        glam::Vec3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos())
    };
    let (a, b) = (rim(0), rim(1));
    let apex = 0.5 * (a + b) + (0.5 * (a + b)).normalize() * (1e-4 * (b - a).length());
    obj += &format!(
        "v {} {} {}\nf {} {} {}\n",
        apex.x,
        apex.y,
        apex.z,
        3 * n + 2,
        3 * n + 1,
        4 * n + 2
    );
    write(&dir.path().join("open.obj"), &obj);
    let scene = util::torus_scene(r#""diffuse""#, 40, 40, 14, 2).replace(
        "shape = \"torus\"\nsegments = 24\nrings = 12",
        "shape = \"file\"\npath = \"open.obj\"",
    );
    let cap = Capture::open(&util::simulate_into(dir.path(), &scene)).unwrap();
    let edges = cap.mesh.edge_table();
    assert!(edges.boundary_count() > 0 && edges.non_manifold_count() == 1);
    for partition in [Partition::Edge, Partition::Vertex] {
        let enc = encode(
            &cap,
            &Options {
                partition,
                terms: TermOptions::with_k(2),
                ..Default::default()
            },
        )
        .unwrap();
        assert_finite(&enc);
        // The fin (triangle 48) and the sliver (49): the fin's elements and
        // the sliver's shared ones get terms (the sliver alone is edge-on to
        // every camera, so an element of it alone has no view and no terms),
        // and where they show the factored field matches the unfactored one
        // closely (diffuse only: rank one is nearly exact; 30 dB is about 3%).
        let g = &enc.model.geometry;
        for t in [48usize, 49] {
            for &e in g.triangle_elements[t].iter().filter(|&&e| {
                e != u32::MAX && (t == 48 || g.elements[e as usize].triangles.len() > 1)
            }) {
                assert!(
                    !enc.model.maps[e as usize].channels[0].is_empty(),
                    "{partition:?}: element {e} of triangle {t} has no terms"
                );
            }
        }
        let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
        let terms = enc.model.term_counts();
        let field = lfm::model::Truncated {
            model: &enc.model,
            terms: &terms,
        };
        let (mut sse, mut n) = (0f64, 0usize);
        for cam in cap.test.iter().chain(&cap.train) {
            let gb = lfm::render::GBuffer::new(g, &bvh, cam);
            for f in gb.fragments.iter().filter(|f| f.triangle >= 48) {
                let a = lfm::render::shade_fragment(g, &field, f);
                let b = lfm::render::shade_fragment(g, enc.report.raw.as_ref().unwrap(), f);
                sse += (0..3).map(|c| ((a[c] - b[c]) as f64).powi(2)).sum::<f64>();
                n += 3;
            }
        }
        assert!(
            n > 30,
            "{partition:?}: the fin and the sliver cover only {} pixels",
            n / 3
        );
        let psnr = 10.0 * (n as f64 / sse).log10();
        assert!(
            psnr > 30.0,
            "{partition:?}: fin and sliver at {psnr:.1} dB of the unfactored field"
        );
    }
}

#[test]
fn view_sets_survive_grazing_duplicate_and_collinear_views() {
    // Grazing views (d·z < 1e-3) project onto the rim of the unit disk.
    let mut s = ViewSet::new();
    for i in 0..12 {
        let a = i as f64 / 12.0 * std::f64::consts::TAU;
        let r = (1.0f64 - 1e-7).sqrt(); // d·z = 1e-3.5
        s.add(i, [(r * a.cos() + 1.0) / 2.0, (r * a.sin() + 1.0) / 2.0]);
    }
    for q in [[0.5, 0.5], [0.0, 0.0], [1.0, 0.5], [0.51, 0.49]] {
        let b = s.blend(q);
        let sum: f32 = b.iter().map(|x| x.1).sum();
        assert!(
            (sum - 1.0).abs() < 1e-5 && b.iter().all(|x| x.1.is_finite() && x.1 >= 0.0),
            "{q:?}: {b:?}"
        );
    }
    // Only two views, then duplicates of them.
    let mut s = ViewSet::new();
    s.add(0, [0.2, 0.5]);
    s.add(1, [0.8, 0.5]);
    s.add(2, [0.8, 0.5]);
    let b = s.blend([0.5, 0.9]);
    let w = |id| b.iter().filter(|x| x.0 == id).map(|x| x.1).sum::<f32>();
    assert!(
        (w(0) - 0.5).abs() < 1e-6 && (w(1) - 0.25).abs() < 1e-6 && (w(2) - 0.25).abs() < 1e-6,
        "{b:?}"
    );
}

/// The demo scene, reduced so the suite stays quick: same mesh, material,
/// lights and effects; fewer and smaller photos.
fn reduced_demo() -> String {
    lfm::simulate::DEMO_SCENE
        .replace("train = 200", "train = 120")
        .replace("test = 20", "test = 8")
        .replace("width = 512", "width = 160")
        .replace("height = 512", "height = 160")
        .replace("detail = 13", "detail = 7")
}

#[test]
fn reduced_demo_meets_the_papers_claims() {
    let dir = util::tmp();
    let cap = Capture::open(&util::simulate_into(dir.path(), &reduced_demo())).unwrap();
    let uniform = Options {
        terms: TermOptions::with_k(3),
        ..Default::default()
    };
    let enc = encode(&cap, &uniform).unwrap();
    let rep = lfm::bench::report(&cap, &enc, &uniform).unwrap();
    let k3 = &rep.terms[2];
    assert!(
        k3.image_psnr_db > rep.raw_image_psnr_db - 1.5,
        "K = 3 image PSNR {:.2} dB is not within 1.5 dB of the unfactored {:.2} dB",
        k3.image_psnr_db,
        rep.raw_image_psnr_db
    );
    // Non-uniform at the same mean K gives highlight/shadow areas more PSNR.
    let brightness = Options {
        terms: TermOptions {
            rule: TermsRule::Brightness,
            ..uniform.terms.clone()
        },
        ..uniform.clone()
    };
    let enc_b = encode(&cap, &brightness).unwrap();
    let rep_b = lfm::bench::report(&cap, &enc_b, &brightness).unwrap();
    for k in [1, 2] {
        let (u, b) = (&rep.terms[k], &rep_b.terms[k]);
        assert!(
            (b.mean_y_terms - u.mean_y_terms).abs() < 0.01,
            "mean K differs: {} vs {}",
            b.mean_y_terms,
            u.mean_y_terms
        );
        assert!(
            b.approx_psnr_highlight_db > u.approx_psnr_highlight_db,
            "K={}: non-uniform highlight {:.2} dB <= uniform {:.2} dB",
            k + 1,
            b.approx_psnr_highlight_db,
            u.approx_psnr_highlight_db
        );
    }
}

#[test]
fn nmf_encodes_rgb_and_round_trips_through_the_archive() {
    let dir = util::tmp();
    let cap = tiny_capture(dir.path());
    let opts = Options {
        terms: TermOptions::with_k(2),
        factor: FactorOptions {
            method: lfm::encode::Factoring::Nmf,
            ..Default::default()
        },
        views: ViewOptions {
            res: 8,
            ..Default::default()
        },
        ..Default::default()
    };
    let enc = encode(&cap, &opts).unwrap();
    assert_finite(&enc);
    assert_eq!(enc.model.geometry.colour, lfm::model::ColourSpace::Rgb);
    assert_eq!(enc.report.row_k, vec![2]);
    // Non-negative factors in every channel, K terms for R, G and B alike
    // (fewer only in a channel that is all zero).
    let full = enc
        .model
        .maps
        .iter()
        .filter(|m| m.channels.iter().all(|c| c.len() == 2))
        .count();
    assert!(
        full * 2 > enc.model.maps.len(),
        "{full} of {}",
        enc.model.maps.len()
    );
    for m in &enc.model.maps {
        assert!(m.channels.iter().all(|c| c.len() <= 2));
        for t in m.channels.iter().flatten() {
            assert!(t.surface.iter().chain(&t.view).all(|&x| x >= 0.0));
        }
    }
    let rep = lfm::bench::report(&cap, &enc, &opts).unwrap();
    assert_eq!(rep.terms.len(), 1);
    assert_eq!(rep.terms[0].k, 2);
    assert!(rep.terms[0].image_psnr_db > 15.0, "{:?}", rep.terms[0]);
    // Brightness or PSNR rules with NMF are refused.
    let bad = Options {
        terms: TermOptions {
            rule: TermsRule::Brightness,
            ..opts.terms.clone()
        },
        ..opts.clone()
    };
    assert!(
        encode(&cap, &bad)
            .err()
            .expect("refused")
            .to_string()
            .contains("uniform")
    );
    // The archive records the colour space and the decoder restores it.
    let mut cur = std::io::Cursor::new(Vec::new());
    lfm::archive::write_to(&mut cur, &enc.model, &Default::default()).unwrap();
    let (asm, status) = lfm::archive::read_bytes(cur.get_ref(), None);
    assert_eq!(status.stopped, None);
    assert_eq!(
        asm.manifest().cloned().as_ref().unwrap().colour_space,
        "linear-rgb"
    );
    assert_eq!(
        asm.into_model().unwrap().geometry.colour,
        lfm::model::ColourSpace::Rgb
    );
}

/// Eq. 5: a part-visible view is added when the full-visible views
/// mispredict it. On the same torus and cameras, a glossy material (whose
/// highlights move with the view) gets more part-visible views added than a
/// diffuse one (which the full-visible views predict); a threshold of zero
/// adds every view it can, an infinite one none.
#[test]
fn eq5_adds_the_part_visible_views_that_carry_a_highlight() {
    let dir = util::tmp();
    let encode_with = |effects: &str, sub: &str, threshold: f32| {
        let d = dir.path().join(sub);
        std::fs::create_dir_all(&d).unwrap();
        let cap = Capture::open(&util::simulate_into(
            &d,
            &util::torus_scene(effects, 64, 64, 40, 1),
        ))
        .unwrap();
        encode(
            &cap,
            &Options {
                terms: TermOptions::with_k(1),
                views: ViewOptions {
                    part_threshold: threshold,
                    // The paper's thresholds, which leave Eq. 5 thousands of
                    // part-visible views to judge (the defaults leave a few dozen).
                    k_full: 0.9,
                    ..Default::default()
                },
                sample: SampleOptions {
                    k_part: 0.3,
                    ..Default::default()
                },
                ..Default::default()
            },
        )
        .unwrap()
    };
    let glossy = encode_with(r#""diffuse", "glossy""#, "g", 0.02);
    let diffuse = encode_with(r#""diffuse""#, "d", 0.02);
    assert!(glossy.report.part_views_tried > 0);
    assert_eq!(
        glossy.report.part_views_tried, diffuse.report.part_views_tried,
        "same geometry, same views"
    );
    assert!(
        glossy.report.part_views_added > 2 * diffuse.report.part_views_added.max(1),
        "glossy {} vs diffuse {} of {} tried",
        glossy.report.part_views_added,
        diffuse.report.part_views_added,
        glossy.report.part_views_tried
    );
    eprintln!(
        "eq5: glossy {} diffuse {} of {} tried",
        glossy.report.part_views_added,
        diffuse.report.part_views_added,
        glossy.report.part_views_tried
    );
    let none = encode_with(r#""diffuse", "glossy""#, "n", f32::INFINITY);
    assert_eq!(none.report.part_views_added, 0);
    let all = encode_with(r#""diffuse", "glossy""#, "a", 0.0);
    assert!(all.report.part_views_added > glossy.report.part_views_added);
}

/// The fit through the renderer: conjugate gradients lower each term's
/// objective at every iteration, and what they track is what rendering the
/// training photos with the CPU renderer measures, computed here apart.
#[test]
fn the_fit_through_the_renderer_lowers_the_training_error_it_tracks() {
    let dir = util::tmp();
    let cap = tiny_capture(dir.path());
    let opts = Options {
        terms: TermOptions::with_k(2),
        // The photos and poses as given: the error below is measured on them.
        sample: lfm::encode::SampleOptions {
            exposure: false,
            refine_poses: false,
            ..Default::default()
        },
        refit: lfm::encode::RefitOptions {
            iterations: 4,
            // No ridge: the objective is then the photos' error alone.
            ridge: 0.0,
        },
        ..Default::default()
    };
    let enc = encode(&cap, &opts).unwrap();
    let plain = encode(
        &cap,
        &Options {
            refit: Default::default(),
            ..opts.clone()
        },
    )
    .unwrap();
    let trace = &enc.report.refit.objective;
    assert_eq!(trace.len(), 2, "one fit per term: {trace:?}");
    // The training error at prefix K, in linear RGB over the inside pixels.
    let error = |model: &lfm::model::Model, k: usize| -> f64 {
        let geom = &model.geometry;
        let bvh = lfm::raycast::Bvh::new(&geom.positions, &geom.triangles);
        let terms = vec![[k; 3]; geom.elements.len()];
        let field = lfm::model::Truncated {
            model,
            terms: &terms,
        };
        let mut sse = 0.0;
        for cam in &cap.train {
            let photo = lfm::capture::Photo::load_image(cam).unwrap();
            let img = lfm::render::render(geom, &bvh, &field, cam);
            for (px, p) in img.iter().zip(&photo.pixels) {
                if let Some(c) = px
                    && (!photo.has_alpha || p[3] > lfm::encode::INSIDE_ALPHA)
                {
                    sse += (0..3).map(|i| ((p[i] - c[i]) as f64).powi(2)).sum::<f64>();
                }
            }
        }
        sse
    };
    for (j, obj) in trace.iter().enumerate() {
        assert!(obj.len() >= 2, "term {j} took no step: {obj:?}");
        for w in obj.windows(2) {
            assert!(w[1] <= w[0] * (1.0 + 1e-9), "term {j} rose: {obj:?}");
        }
        let measured = error(&enc.model, j + 1);
        let last = *obj.last().unwrap();
        assert!(
            (measured - last).abs() <= 1e-3 * measured,
            "term {j}: tracked {last}, measured {measured}"
        );
    }
    // Term 1's fit starts from the factored maps the plain encode keeps.
    let before = error(&plain.model, 1);
    assert!(
        (trace[0][0] - before).abs() <= 1e-3 * before,
        "{} vs {before}",
        trace[0][0]
    );
    assert!(*trace[0].last().unwrap() < before);
}
