//! Archive conformance: every golden fixture in `format-spec/fixtures/`
//! decodes to its expected contents; the writer is deterministic and
//! reproduces the fixture; truncation at every byte and bit flips in every
//! chunk never panic, name the chunk, and keep the complete terms readable.

use glam::Vec3;
use lfm::archive::{self, Assembler, WriteInfo, read_bytes, validate_bytes};
use lfm::capture::Mesh;
use lfm::model::{ElementMaps, Geometry, Model, Partition, Term};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};

fn fixtures_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures")
}

/// A tetrahedron model built by hand (independent of the encoder): two size
/// classes, 4×4 view maps, element e with 1 + e mod 3 luma terms, chroma
/// half that rounded up, values from a fixed formula.
fn tetra_model(partition: Partition) -> Model {
    let positions = vec![
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(0.0, 0.0, 1.0),
    ];
    let triangles = vec![[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]];
    let mesh = Mesh::new(Path::new("tetra"), positions, None, triangles).unwrap();
    let edges = mesh.edge_table();
    let sizes = [2u32, 4];
    let triangle_class = vec![0u8, 1, 0, 1];
    let tps: Vec<u32> = triangle_class.iter().map(|&c| sizes[c as usize]).collect();
    let (elements, triangle_elements, triangle_slots) = lfm::encode::partition::build_elements(
        partition,
        &mesh.positions,
        &mesh.normals,
        &mesh.triangles,
        &edges,
        &tps,
    );
    let n2 = 16;
    let maps = elements
        .iter()
        .enumerate()
        .map(|(e, el)| {
            let ky = 1 + e % 3;
            let kc = ky.div_ceil(2);
            let mut m = ElementMaps::default();
            for ch in 0..3 {
                let k = if ch == 0 { ky } else { kc };
                m.channels[ch] = (0..k)
                    .map(|t| {
                        let f = |i: usize, salt: f32| {
                            ((i as f32 * 0.37 + salt + e as f32 * 1.3 + t as f32 * 2.1 + ch as f32)
                                .sin()
                                * 0.5)
                                / (1.0 + t as f32)
                        };
                        Term {
                            surface: (0..el.rows as usize)
                                .map(|i| f(i, 0.0) + if t == 0 { 0.6 } else { 0.0 })
                                .collect(),
                            view: (0..n2).map(|i| f(i, 5.0)).collect(),
                        }
                    })
                    .collect();
            }
            m
        })
        .collect();
    Model {
        geometry: Geometry {
            positions: mesh.positions,
            normals: mesh.normals,
            triangles: mesh.triangles,
            partition,
            elements,
            triangle_elements,
            triangle_slots,
            size_classes: sizes.to_vec(),
            triangle_class,
            view_res: 4,
            colour: Default::default(),
        },
        maps,
        coarse: Vec::new(),
    }
}

/// A consistent capture summary: two 64×48 training photos, one test photo
/// (the writer fills in triangles and vertices from the geometry).
fn info() -> WriteInfo {
    WriteInfo {
        // The fixtures keep every map at its range / 255.
        quantum: 0.0,
        terms_rule: "uniform".into(),
        capture: archive::CaptureSummary {
            train_views: 2,
            test_views: 1,
            image_width: 64,
            image_height: 48,
            ..Default::default()
        },
        photo_bytes: 2 * 64 * 48 * 3,
        ..Default::default()
    }
}

/// A strip of eight triangles built by hand for the cases the tetrahedra
/// miss: two triangles of class 2 and six of class 683, whose atlas (one
/// 3·683-wide block per row, five rows per page) needs two pages; triangle
/// 0's boundary side (0, 1) has no element (slot 0 = none), and the element
/// that side had is kept without triangles (its view maps stay, in group 0).
/// Luma has two terms, chroma one, so term 2 stores absent chroma channels.
/// Surface values vary in runs of 64 texels along i and alternate along j,
/// so the two 42 MB pages compress to a few KiB.
fn strip_model() -> Model {
    let positions: Vec<Vec3> = (0..10)
        .map(|k| Vec3::new(k as f32 * 0.5, (k % 2) as f32, 0.1 * (k as f32 * 0.7).sin()))
        .collect();
    let triangles: Vec<[u32; 3]> = (0..8u32)
        .map(|k| {
            if k % 2 == 0 {
                [k, k + 1, k + 2]
            } else {
                [k + 1, k, k + 2]
            }
        })
        .collect();
    let mesh = Mesh::new(Path::new("strip"), positions, None, triangles).unwrap();
    let edges = mesh.edge_table();
    let sizes = [2u32, 683];
    let triangle_class = vec![0u8, 0, 1, 1, 1, 1, 1, 1];
    let tps: Vec<u32> = triangle_class.iter().map(|&c| sizes[c as usize]).collect();
    let (mut elements, mut triangle_elements, triangle_slots) =
        lfm::encode::partition::build_elements(
            Partition::Edge,
            &mesh.positions,
            &mesh.normals,
            &mesh.triangles,
            &edges,
            &tps,
        );
    // Side (0, 1) of triangle 0 is the strip's end, a boundary edge: its
    // element holds triangle 0 alone. Detach it.
    let lone = triangle_elements[0][0] as usize;
    assert_eq!(
        elements[lone].triangles,
        vec![0],
        "side (0, 1) of triangle 0 is a boundary"
    );
    triangle_elements[0][0] = u32::MAX;
    elements[lone].triangles.clear();
    elements[lone].texel_offsets.clear();
    elements[lone].rows = 0;
    let n2 = 16;
    let maps = elements
        .iter()
        .enumerate()
        .map(|(e, el)| {
            let mut m = ElementMaps::default();
            for ch in 0..3 {
                let k = if ch == 0 { 2 } else { 1 };
                m.channels[ch] = (0..k)
                    .map(|t| {
                        let mut surface = Vec::with_capacity(el.rows as usize);
                        for (slot, &tri) in el.triangles.iter().enumerate() {
                            let s = tps[tri as usize];
                            for j in 0..s {
                                for i in 0..s - j {
                                    let alt = ((i / 64 + j) % 2) as f32;
                                    surface.push(
                                        0.2 + 0.05 * (e % 5) as f32
                                            + 0.1 * slot as f32
                                            + 0.3 * alt / (1 + t + ch) as f32,
                                    );
                                }
                            }
                        }
                        Term {
                            surface,
                            view: (0..n2)
                                .map(|i| {
                                    ((i as f32 * 0.4 + e as f32 + ch as f32).cos() * 0.5)
                                        / (1 + t) as f32
                                })
                                .collect(),
                        }
                    })
                    .collect();
            }
            m
        })
        .collect();
    Model {
        geometry: Geometry {
            positions: mesh.positions,
            normals: mesh.normals,
            triangles: mesh.triangles,
            partition: Partition::Edge,
            elements,
            triangle_elements,
            triangle_slots,
            size_classes: sizes.to_vec(),
            triangle_class,
            view_res: 4,
            colour: Default::default(),
        },
        maps,
        coarse: Vec::new(),
    }
}

fn write_bytes(model: &Model) -> Vec<u8> {
    write_with(model, &info())
}

fn write_with(model: &Model, info: &WriteInfo) -> Vec<u8> {
    let mut cur = std::io::Cursor::new(Vec::new());
    archive::write_to(&mut cur, model, info).unwrap();
    cur.into_inner()
}

/// A map as the fixture JSON records it: every value (rounded to 1e-6) for
/// maps of up to 4096 values, else a digest (length, sum, first and last 8).
fn map_json(v: &[f32]) -> Value {
    if v.len() <= 4096 {
        json!(v.iter().map(|&x| round6(x)).collect::<Vec<_>>())
    } else {
        let sum: f64 = v.iter().map(|&x| x as f64).sum();
        json!({
            "len": v.len(),
            "sum": (sum * 1e3).round() / 1e3,
            "head": v[..8].iter().map(|&x| round6(x)).collect::<Vec<_>>(),
            "tail": v[v.len() - 8..].iter().map(|&x| round6(x)).collect::<Vec<_>>(),
        })
    }
}

fn round6(v: f32) -> f64 {
    (v as f64 * 1e6).round() / 1e6
}

/// The decoded contents a fixture's JSON records.
fn contents(a: &Assembler) -> Value {
    let h = a.header().copied().unwrap();
    let model = a.model().unwrap();
    let g = &model.geometry;
    let mut v = json!({
        "version": [h.major, h.minor],
        "terms": h.terms,
        "groups": h.groups,
        "file_len": h.file_len,
        "chunks": a.toc().iter().map(|e| json!([e.kind, e.term, e.group, e.raw_len])).collect::<Vec<_>>(),
        "partition": format!("{:?}", g.partition).to_lowercase(),
        "vertices": g.positions.len(),
        "triangles": g.triangles,
        "size_classes": g.size_classes,
        "triangle_class": g.triangle_class,
        "view_res": g.view_res,
        "elements": g.elements.iter().map(|e| json!({"triangles": e.triangles, "rows": e.rows})).collect::<Vec<_>>(),
        "maps": model.maps.iter().map(|m| m.channels.iter().map(|terms| terms.iter().map(|t| json!({
            "surface": map_json(&t.surface),
            "view": map_json(&t.view),
        })).collect::<Vec<_>>()).collect::<Vec<_>>()).collect::<Vec<_>>(),
    });
    // 2.1: the coarse level, linear RGB per vertex, when the archive has one.
    if !model.coarse.is_empty() {
        v["coarse"] = json!(
            model
                .coarse
                .iter()
                .map(|c| c.map(round6))
                .collect::<Vec<_>>()
        );
    }
    // The manifest's orientation, when it has one.
    if let Some(m) = a.manifest() {
        if let Some(up) = m.up {
            v["up"] = json!(up.map(round6));
        }
        if let Some(d) = &m.default_view {
            v["default_view"] = serde_json::to_value(d).unwrap();
        }
        if let Some(p) = &m.poster {
            v["poster"] = json!({
                "type": p.media_type, "width": p.width, "height": p.height,
                "camera": p.camera, "terms": p.terms, "bytes": p.bytes().unwrap().len(),
            });
        }
    }
    v
}

fn assert_close(got: &Value, want: &Value, path: &str) {
    match (got, want) {
        (Value::Number(a), Value::Number(b)) => {
            let (a, b) = (a.as_f64().unwrap(), b.as_f64().unwrap());
            assert!(
                (a - b).abs() <= 2e-6 * (1.0 + b.abs()),
                "{path}: {a} != {b}"
            );
        }
        (Value::Array(a), Value::Array(b)) => {
            assert_eq!(a.len(), b.len(), "{path}: lengths differ");
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                assert_close(x, y, &format!("{path}[{i}]"));
            }
        }
        (Value::Object(a), Value::Object(b)) => {
            for (k, y) in b {
                assert_close(
                    a.get(k).unwrap_or_else(|| panic!("{path}.{k} missing")),
                    y,
                    &format!("{path}.{k}"),
                );
            }
        }
        _ => assert_eq!(got, want, "{path}"),
    }
}

/// The fixtures this suite knows how to make, and what they were written
/// with. Fixtures are add-only: a missing one is written (set
/// LFM_WRITE_FIXTURES=1), an existing one is never touched. The v1.x ones
/// were written by 1.x writers and can no longer be reproduced (the writer
/// now writes 2.0); they stay to show that 1.x files are still read.
fn known_fixtures() -> Vec<(&'static str, Model, WriteInfo)> {
    vec![
        (
            "tetra-edge-v2.0",
            disc_model(tetra_model(Partition::Edge)),
            info(),
        ),
        (
            "tetra-vertex-v2.0",
            disc_model(tetra_model(Partition::Vertex)),
            info(),
        ),
        ("strip-pages-v2.0", disc_model(strip_model()), info()),
        (
            "tetra-edge-v2.1",
            with_coarse(disc_model(tetra_model(Partition::Edge))),
            info(),
        ),
        (
            "tetra-gap-v2.0",
            gap_model(disc_model(tetra_model(Partition::Edge))),
            info(),
        ),
        (
            "tetra-edge-v2.1-view",
            with_coarse(disc_model(tetra_model(Partition::Edge))),
            info_with_view(),
        ),
        (
            "tetra-edge-v2.1-poster",
            with_coarse(disc_model(tetra_model(Partition::Edge))),
            info_with_poster(),
        ),
    ]
}

/// A 1 × 1 PNG (one transparent pixel): a fixed image file, so that the
/// fixture's bytes do not depend on an image encoder.
const ONE_PIXEL_PNG: [u8; 67] = [
    0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x48, 0x44, 0x52,
    0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x08, 0x06, 0x00, 0x00, 0x00, 0x1f, 0x15, 0xc4,
    0x89, 0x00, 0x00, 0x00, 0x0d, 0x49, 0x44, 0x41, 0x54, 0x78, 0x9c, 0x63, 0x00, 0x01, 0x00, 0x00,
    0x05, 0x00, 0x01, 0x0d, 0x0a, 0x2d, 0xb4, 0x00, 0x00, 0x00, 0x00, 0x49, 0x45, 0x4e, 0x44, 0xae,
    0x42, 0x60, 0x82,
];

/// [`info_with_view`] with a poster: [`ONE_PIXEL_PNG`].
fn info_with_poster() -> WriteInfo {
    WriteInfo {
        poster: Some(archive::Poster::new(
            "image/png",
            1,
            1,
            "r_007",
            3,
            &ONE_PIXEL_PNG,
        )),
        ..info_with_view()
    }
}

/// [`info`] with the manifest's orientation: +Z up, a camera 15° above the
/// horizon at distance 3 looking at the origin.
fn info_with_view() -> WriteInfo {
    let el = 15f32.to_radians();
    let eye = [3.0 * el.cos(), 0.0, 3.0 * el.sin()];
    let forward = [-el.cos(), 0.0, -el.sin()];
    let up = [-el.sin(), 0.0, el.cos()];
    WriteInfo {
        up: Some([0.0, 0.0, 1.0]),
        default_view: Some(archive::DefaultView {
            camera: "r_007".into(),
            eye,
            forward,
            up,
            fov_deg: 40.0,
            target_distance: 3.0,
        }),
        ..info()
    }
}

#[test]
fn the_manifests_orientation_is_optional_and_changes_nothing_else() {
    let read = |name: &str| {
        let bytes = std::fs::read(fixtures_dir().join(format!("{name}.lfm"))).unwrap();
        let (a, status) = read_bytes(&bytes, None);
        assert_eq!(status.stopped, None, "{name}");
        a
    };
    let (with, without) = (read("tetra-edge-v2.1-view"), read("tetra-edge-v2.1"));
    let m = with.manifest().unwrap().clone();
    assert_eq!(m.up, Some([0.0, 0.0, 1.0]));
    let d = m.default_view.clone().unwrap();
    assert_eq!(
        (d.camera.as_str(), d.fov_deg, d.target_distance),
        ("r_007", 40.0, 3.0)
    );
    let old = without.manifest().unwrap().clone();
    assert_eq!((old.up, old.default_view.clone()), (None, None));
    // The same model either way.
    assert!(with.into_model().unwrap() == without.into_model().unwrap());
    // A reader that knows neither member reads the same manifest.
    let mut json = serde_json::to_value(&m).unwrap();
    let obj = json.as_object_mut().unwrap();
    obj.remove("up");
    obj.remove("default_view");
    let bare: archive::Manifest = serde_json::from_value(json).unwrap();
    assert_eq!(bare, old);
    // Bad values are violations.
    let mut bad = m.clone();
    bad.up = Some([0.0, 0.0, 2.0]);
    bad.default_view.as_mut().unwrap().fov_deg = 0.0;
    let mut info = info();
    info.up = bad.up;
    info.default_view = bad.default_view;
    let bytes = write_with(
        &with_coarse(disc_model(tetra_model(Partition::Edge))),
        &info,
    );
    let v = archive::validate(&bytes);
    assert_eq!(v.outcome(), archive::Outcome::Invalid, "{:?}", v.violations);
    let all = v.violations.join("\n");
    assert!(
        all.contains("up [0.0, 0.0, 2.0] is not a unit vector"),
        "{all}"
    );
    assert!(all.contains("fov_deg 0 outside"), "{all}");
}

/// The model with channels that skip terms: element 2 (three luma terms,
/// two chroma) loses luma term 2 and Cr term 1, so its luma terms are 1
/// and 3 and its Cr term is 2. All-zero maps are stored as absent, so the
/// writer clears those presence bits.
fn gap_model(mut model: Model) -> Model {
    let m = &mut model.maps[2];
    assert_eq!((m.channels[0].len(), m.channels[1].len()), (3, 2));
    for (c, k) in [(0, 1), (1, 0)] {
        let t = &mut m.channels[c][k];
        t.surface.iter_mut().for_each(|v| *v = 0.0);
        t.view.iter_mut().for_each(|v| *v = 0.0);
    }
    model
}

/// Term numbers are global: a channel that skips a term has zero maps in
/// its place, so the first K terms of every element are the terms of the
/// K-term prefix, and every reader counts the presence bits alike.
#[test]
fn the_manifests_poster_is_optional_checked_and_changes_nothing_else() {
    let read = |name: &str| {
        let bytes = std::fs::read(fixtures_dir().join(format!("{name}.lfm"))).unwrap();
        let (a, status) = read_bytes(&bytes, None);
        assert_eq!(status.stopped, None, "{name}");
        a
    };
    let (with, without) = (read("tetra-edge-v2.1-poster"), read("tetra-edge-v2.1-view"));
    let m = with.manifest().unwrap().clone();
    let old = without.manifest().unwrap().clone();
    let p = m.poster.clone().unwrap();
    assert_eq!(p.bytes().unwrap(), ONE_PIXEL_PNG);
    assert_eq!(
        (p.media_type.as_str(), p.width, p.height),
        ("image/png", 1, 1)
    );
    assert!(with.into_model().unwrap() == without.into_model().unwrap());
    // A reader that does not know the member reads the older manifest.
    let mut json = serde_json::to_value(&m).unwrap();
    json.as_object_mut().unwrap().remove("poster");
    let bare: archive::Manifest = serde_json::from_value(json).unwrap();
    assert_eq!(bare, old);
    // What the validator refuses: not base64, not the type it names, an
    // unknown type, too big, no size.
    let model = with_coarse(disc_model(tetra_model(Partition::Edge)));
    let bad = |poster: archive::Poster| {
        let info = WriteInfo {
            poster: Some(poster),
            ..info_with_view()
        };
        validate_bytes(&write_with(&model, &info))
    };
    let good = archive::Poster::new("image/png", 1, 1, "r_007", 3, &ONE_PIXEL_PNG);
    assert_eq!(bad(good.clone()), Vec::<String>::new());
    let cases = [
        (
            archive::Poster {
                data: "not base64!".into(),
                ..good.clone()
            },
            "not base64",
        ),
        (
            archive::Poster {
                media_type: "image/jpeg".into(),
                ..good.clone()
            },
            "not a image/jpeg file",
        ),
        (
            archive::Poster {
                media_type: "image/gif".into(),
                ..good.clone()
            },
            "\"image/gif\" is not one of",
        ),
        (
            archive::Poster::new(
                "image/png",
                1,
                1,
                "r_007",
                3,
                &[ONE_PIXEL_PNG.as_slice(), &[0u8; 13_000]].concat(),
            ),
            "more than 12288",
        ),
        (
            archive::Poster {
                width: 0,
                ..good.clone()
            },
            "each side must be 1..=1024",
        ),
    ];
    for (poster, want) in cases {
        let v = bad(poster);
        assert!(v.len() == 1 && v[0].contains(want), "{want}: {v:?}");
    }
}

/// The poster renderer adds the terms one at a time (as the writer reads
/// them); the sum is the CPU reference renderer's picture.
#[test]
fn the_poster_is_the_reference_render_drawn_term_by_term() {
    let model = with_coarse(disc_model(tetra_model(Partition::Edge)));
    let v = info_with_view().default_view.unwrap();
    let cam = lfm::render::poster::camera(&model.geometry, Some(&v), (64, 48), 64);
    assert_eq!((cam.width, cam.height), (64, 48));
    let (rgb, terms) =
        lfm::render::poster::draw(&lfm::model::ModelSource::new(&model), &cam).unwrap();
    assert_eq!(terms, 3);
    let g = &model.geometry;
    let bvh = lfm::raycast::Bvh::new(&g.positions, &g.triangles);
    let counts: Vec<[usize; 3]> = model
        .maps
        .iter()
        .map(|m| m.channels.each_ref().map(Vec::len))
        .collect();
    let field = lfm::model::Truncated {
        model: &model,
        terms: &counts,
    };
    let want = lfm::render::render(g, &bvh, &field, &cam);
    let mut covered = 0;
    for (i, px) in want.iter().enumerate() {
        let got = &rgb[3 * i..3 * i + 3];
        match px {
            None => assert_eq!(got, lfm::render::poster::BACKGROUND, "pixel {i}"),
            Some(c) => {
                covered += 1;
                for ch in 0..3 {
                    let w = (lfm::model::linear_to_srgb(c[ch].clamp(0.0, 1.0)) * 255.0).round();
                    assert!(
                        (got[ch] as f32 - w).abs() <= 1.0,
                        "pixel {i} channel {ch}: {} vs {w}",
                        got[ch]
                    );
                }
            }
        }
    }
    assert!(covered > 200, "{covered} pixels of the tetrahedron");
}

#[test]
fn a_channel_that_skips_a_term_renders_by_term_number() {
    let bytes = std::fs::read(fixtures_dir().join("tetra-gap-v2.0.lfm")).unwrap();
    let v = archive::validate(&bytes);
    assert_eq!(v.outcome(), archive::Outcome::Valid, "{:?}", v.violations);
    let (full, status) = read_bytes(&bytes, None);
    assert_eq!(status.stopped, None);
    let manifest = full.manifest().unwrap().clone();
    assert_eq!(full.present_counts()[2], [2, 1, 2]);
    let hist = &manifest.terms_per_element;
    let mut want = std::collections::BTreeMap::new();
    for c in full.present_counts() {
        *want.entry(c[0].to_string()).or_insert(0u64) += 1;
    }
    assert_eq!(hist, &want);
    assert_eq!(hist.get("2"), Some(&3), "{hist:?}");
    let model = full.into_model().unwrap();
    let m = &model.maps[2];
    assert_eq!(
        (
            m.channels[0].len(),
            m.channels[1].len(),
            m.channels[2].len()
        ),
        (3, 2, 2)
    );
    let zero = |t: &Term| t.surface.iter().chain(&t.view).all(|&x| x == 0.0);
    assert!(zero(&m.channels[0][1]) && zero(&m.channels[1][0]));
    assert!(!zero(&m.channels[0][2]) && !zero(&m.channels[1][1]));
    // Every prefix of k terms holds, per element and channel, the first k
    // positions of the whole model's lists (less skipped terms at the end,
    // which are zero maps in the whole model: the same rendering).
    for k in 0..=3 {
        let (a, _) = read_bytes(&bytes, Some(k));
        let part = a.into_model().unwrap();
        for (e, (p, w)) in part.maps.iter().zip(&model.maps).enumerate() {
            for c in 0..3 {
                let (p, w) = (&p.channels[c], &w.channels[c][..w.channels[c].len().min(k)]);
                assert!(
                    p.len() <= w.len() && p[..] == w[..p.len()],
                    "K={k} e{e} c{c}"
                );
                assert!(w[p.len()..].iter().all(zero), "K={k} e{e} c{c}");
            }
        }
    }
    // Inspect counts the terms as the decoder does.
    assert_eq!(
        archive::inspect_bytes(&bytes, true).unwrap().complete_terms,
        3
    );
    // Decoding the fixture's model gives the source model back.
    let src = gap_model(disc_model(tetra_model(Partition::Edge)));
    assert_maps_close("tetra-gap-v2.0", &src, &model);
}

#[test]
fn a_corrupt_chunk_in_a_full_length_file_is_reported_once() {
    let bytes = write_bytes(&tetra_model(Partition::Edge));
    let toc = archive::inspect_bytes(&bytes, true).unwrap().chunks;
    let t2 = toc.iter().find(|e| e.kind == 3 && e.term == 2).unwrap();
    let mut bad = bytes.clone();
    bad[(t2.offset + t2.stored_len / 2) as usize] ^= 0x08;
    let v = archive::validate(&bad);
    assert_eq!(v.violations.len(), 1, "{:?}", v.violations);
    assert!(v.violations[0].contains(&t2.name()), "{:?}", v.violations);
}

#[test]
fn a_flipped_version_byte_reads_as_a_corrupt_header() {
    let bytes = write_bytes(&tetra_model(Partition::Edge));
    let mut bad = bytes.clone();
    bad[8] ^= 0x01; // major 2 -> 3, checksum not resealed
    let (_, status) = read_bytes(&bad, None);
    let why = status.stopped.unwrap();
    assert!(why.contains("checksum"), "{why}");
    assert!(!why.contains("version 3"), "{why}");
    let v = archive::validate(&bad);
    assert!(
        v.violations.iter().any(|v| v.contains("checksum")),
        "{:?}",
        v.violations
    );
}

/// The model with a coarse level (2.1): a colour per vertex, chosen to be
/// exact in 8-bit sRGB (k/255 encoded) so the fixture's values are exact.
fn with_coarse(mut model: Model) -> Model {
    model.coarse = (0..model.geometry.positions.len())
        .map(|v| {
            [40 + 50 * v as u32, 128, 250 - 60 * v as u32]
                .map(|q| lfm::model::srgb_to_linear(q as f32 / 255.0))
        })
        .collect();
    model
}

/// The model as version 2 keeps it: each view map's cells outside the
/// unit disc repeat the nearest disc cell of their row (the spec's rule,
/// restated here rather than through the crate's helper).
fn disc_model(mut model: Model) -> Model {
    let n = model.geometry.view_res as i64;
    let inside = |u: i64, v: i64| (2 * u + 1 - n).pow(2) + (2 * v + 1 - n).pow(2) <= n * n;
    for m in &mut model.maps {
        for ch in m.channels.iter_mut() {
            for t in ch.iter_mut() {
                let full = t.view.clone();
                for v in 0..n {
                    let row: Vec<i64> = (0..n).filter(|&u| inside(u, v)).collect();
                    let (lo, hi) = (row[0], *row.last().unwrap());
                    for u in 0..n {
                        t.view[(v * n + u) as usize] = full[(v * n + u.clamp(lo, hi)) as usize];
                    }
                }
            }
        }
    }
    model
}

/// The v1.x fixtures still decode to the models they were written from.
#[test]
fn version_1_fixtures_still_decode_to_their_models() {
    for (name, model) in [
        ("tetra-edge-v1.0", tetra_model(Partition::Edge)),
        ("tetra-vertex-v1.0", tetra_model(Partition::Vertex)),
        ("tetra-edge-v1.1", tetra_model(Partition::Edge)),
        ("tetra-vertex-v1.1", tetra_model(Partition::Vertex)),
        ("strip-pages-v1.1", strip_model()),
    ] {
        let bytes = std::fs::read(fixtures_dir().join(format!("{name}.lfm"))).unwrap();
        let (a, status) = read_bytes(&bytes, None);
        assert_eq!(status.stopped, None, "{name}");
        assert_eq!(a.header().copied().unwrap().major, 1, "{name}");
        let back = a.into_model().unwrap();
        assert!(back.geometry == model.geometry, "{name}: geometry");
        assert_maps_close(name, &model, &back);
    }
}

fn assert_maps_close(name: &str, model: &Model, back: &Model) {
    for (e, (m, b)) in model.maps.iter().zip(&back.maps).enumerate() {
        for ch in 0..3 {
            assert_eq!(
                m.channels[ch].len(),
                b.channels[ch].len(),
                "{name} e{e} c{ch}"
            );
            for (t, u) in m.channels[ch].iter().zip(&b.channels[ch]) {
                // Error ≤ range / 510 per value; ranges here are below 2.
                for (x, y) in t
                    .surface
                    .iter()
                    .zip(&u.surface)
                    .chain(t.view.iter().zip(&u.view))
                {
                    assert!(
                        (x - y).abs() <= 2.0 / 510.0 + 1e-6,
                        "{name} e{e} c{ch}: {x} vs {y}"
                    );
                }
            }
        }
    }
}

#[test]
fn every_fixture_decodes_to_its_expected_contents() {
    let dir = fixtures_dir();
    if std::env::var_os("LFM_WRITE_FIXTURES").is_some() {
        for (name, model, info) in known_fixtures() {
            let lfm = dir.join(format!("{name}.lfm"));
            if !lfm.exists() {
                let bytes = write_with(&model, &info);
                std::fs::write(&lfm, &bytes).unwrap();
                let (a, _) = read_bytes(&bytes, None);
                let text = serde_json::to_string_pretty(&contents(&a)).unwrap();
                std::fs::write(dir.join(format!("{name}.json")), text + "\n").unwrap();
            }
        }
    }
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let p = entry.unwrap().path();
        if p.extension().is_some_and(|e| e == "lfm") {
            let bytes = std::fs::read(&p).unwrap();
            let v = archive::validate(&bytes);
            assert_eq!(
                v.outcome(),
                archive::Outcome::Valid,
                "{}: {:?}",
                p.display(),
                v.violations
            );
            let (a, status) = read_bytes(&bytes, None);
            assert_eq!(status.stopped, None, "{}", p.display());
            let mut want: Value =
                serde_json::from_str(&std::fs::read_to_string(p.with_extension("json")).unwrap())
                    .unwrap();
            // The v1.0 fixtures' JSON capitalises the partition ("Edge");
            // the manifest and newer fixtures write it lowercase.
            if let Some(Value::String(part)) = want.get_mut("partition") {
                *part = part.to_lowercase();
            }
            assert_close(&contents(&a), &want, &p.display().to_string());
            n += 1;
        }
    }
    assert!(n >= 5, "expected the golden fixtures in {}", dir.display());
}

#[test]
fn writer_is_deterministic_and_reproduces_the_fixtures() {
    for (name, model, info) in known_fixtures() {
        let a = write_with(&model, &info);
        assert_eq!(a, write_with(&model, &info));
        let golden = std::fs::read(fixtures_dir().join(format!("{name}.lfm"))).unwrap();
        assert!(
            a == golden,
            "{name}: the writer no longer reproduces the golden bytes"
        );
    }
}

#[test]
fn the_strip_fixture_has_two_pages_an_empty_slot_and_an_element_without_triangles() {
    let bytes = std::fs::read(fixtures_dir().join("strip-pages-v2.0.lfm")).unwrap();
    let (a, status) = read_bytes(&bytes, None);
    assert_eq!(status.stopped, None);
    let m = a.into_model().unwrap();
    let g = &m.geometry;
    let layout = archive::Layout::new(g);
    assert_eq!(layout.groups[1].pages, 2, "{:?}", layout.groups[1]);
    // Rank 5 opens page 1 at its origin.
    let p = layout.places[7];
    assert_eq!([p.page, p.x, p.y, p.rank], [1, 0, 0, 5]);
    assert_eq!(g.triangle_elements[0][0], u32::MAX);
    let empty = g
        .elements
        .iter()
        .position(|e| e.triangles.is_empty())
        .unwrap();
    assert_eq!(layout.views[empty].group, 0);
    assert_eq!(m.maps[empty].channels[0].len(), 2);
    // The page-1 triangle's values came back (not zeros from a misplaced page).
    let model = strip_model();
    let e = g.triangle_elements[7][0] as usize;
    for (x, y) in model.maps[e].channels[0][0]
        .surface
        .iter()
        .zip(&m.maps[e].channels[0][0].surface)
    {
        assert!((x - y).abs() <= 0.3 / 510.0 + 1e-6, "{x} vs {y}");
    }
}

/// The fixture JSON is the decoder's own output (a change detector); this
/// checks every 1.1 fixture's decoded maps against the model it was written
/// from instead, an independent source, within the quantisation bound.
#[test]
fn every_fixture_decodes_to_its_source_model_within_quantisation_error() {
    for (name, model, _) in known_fixtures() {
        let bytes = std::fs::read(fixtures_dir().join(format!("{name}.lfm"))).unwrap();
        let back = read_bytes(&bytes, None).0.into_model().unwrap();
        assert!(back.geometry == model.geometry, "{name}: geometry");
        assert_maps_close(name, &model, &back);
    }
}

#[test]
fn decoded_maps_are_within_quantisation_error() {
    let model = disc_model(tetra_model(Partition::Edge));
    let (a, _) = read_bytes(&write_bytes(&model), None);
    let back = a.into_model().unwrap();
    assert!(back.geometry == model.geometry);
    assert_maps_close("tetra", &model, &back);
}

fn term_ends(bytes: &[u8]) -> Vec<u64> {
    let ins = archive::inspect_bytes(bytes, true).unwrap();
    ins.terms.iter().map(|t| t.cumulative).collect()
}

#[test]
fn truncation_at_every_byte_keeps_complete_terms() {
    let bytes = write_bytes(&tetra_model(Partition::Edge));
    let ends = term_ends(&bytes);
    assert_eq!(ends.len(), 3);
    let toc = archive::inspect_bytes(&bytes, false).unwrap().chunks;
    assert_eq!(toc.len(), 8);
    for cut in 0..bytes.len() {
        let (a, status) = read_bytes(&bytes[..cut], None);
        let want = ends.iter().filter(|&&e| e <= cut as u64).count();
        assert_eq!(status.complete_terms, want, "cut at {cut}");
        assert!(status.stopped.is_some(), "cut at {cut} not reported");
        if want > 0 {
            let m = a.into_model().unwrap();
            assert!(m.maps.iter().all(|e| e.channels[0].len() <= want));
        }
        // A cut at a chunk boundary is a valid prefix (exit 3, k of T
        // terms), anywhere else a violation; never a complete archive.
        let v = archive::validate(&bytes[..cut]);
        let boundary = cut as u64 == 64 + 48 * 8 || toc.iter().any(|e| e.end() == cut as u64);
        let want_outcome = if boundary {
            archive::Outcome::Prefix
        } else {
            archive::Outcome::Invalid
        };
        assert_eq!(
            v.outcome(),
            want_outcome,
            "cut at {cut}: {:?}",
            v.violations
        );
        if boundary {
            assert_eq!(
                (v.complete_terms, v.declared_terms),
                (want, 3),
                "cut at {cut}"
            );
            // The inspector counts what the decoder counts.
            let ins = archive::inspect_bytes(&bytes[..cut], true).unwrap();
            assert_eq!(ins.complete_terms, want, "cut at {cut}");
        }
    }
    assert_eq!(archive::validate(&bytes).outcome(), archive::Outcome::Valid);
}

#[test]
fn bit_flips_in_every_chunk_name_the_chunk() {
    let bytes = write_bytes(&tetra_model(Partition::Edge));
    let toc = archive::inspect_bytes(&bytes, true).unwrap().chunks;
    for e in &toc {
        for at in [e.offset, e.offset + e.stored_len / 2, e.end() - 1] {
            let mut bad = bytes.clone();
            bad[at as usize] ^= 0x10;
            let (_, status) = read_bytes(&bad, None);
            let why = status.stopped.expect("a flipped bit went unnoticed");
            assert!(
                why.contains(&e.name()),
                "flip at {at} in {}: {why}",
                e.name()
            );
            // Terms wholly before the damaged chunk are still complete.
            let want = (1..=3u16)
                .filter(|&t| {
                    toc.iter()
                        .filter(|x| x.kind == 3 && x.term == t)
                        .all(|x| x.end() <= e.offset)
                })
                .count();
            assert_eq!(status.complete_terms, want, "{why}");
            // inspect verifies before it counts (it used to count lengths only).
            let ins = archive::inspect_bytes(&bad, true).unwrap();
            assert_eq!(
                ins.complete_terms,
                want,
                "inspect after a flip in {}",
                e.name()
            );
            assert!(ins.stopped.is_some_and(|w| w.contains(&e.name())));
            assert!(
                validate_bytes(&bad).iter().any(|v| v.contains(&e.name())),
                "validate missed {}",
                e.name()
            );
        }
    }
    // Header and TOC damage is reported as such.
    for (at, what) in [(20usize, "header"), (64 + 5, "table of contents")] {
        let mut bad = bytes.clone();
        bad[at] ^= 1;
        let (_, status) = read_bytes(&bad, None);
        assert!(
            status.stopped.as_deref().unwrap_or("").contains(what),
            "{at}: {:?}",
            status.stopped
        );
    }
    // A flipped TOC byte leaves no term complete, with or without --no-verify.
    let mut bad = bytes.clone();
    bad[64 + 5] ^= 1;
    for verify in [true, false] {
        let ins = archive::inspect_bytes(&bad, verify).unwrap();
        assert_eq!(ins.complete_terms, 0, "verify {verify}");
        assert!(ins.stopped.unwrap().contains("table of contents"));
    }
}

#[test]
fn versions_and_unknown_kinds_follow_the_spec() {
    let bytes = write_bytes(&tetra_model(Partition::Edge));
    let rehash = |b: &mut Vec<u8>| {
        let crc = crc32c_of(&b[..60]);
        b[60..64].copy_from_slice(&crc.to_le_bytes());
    };
    // Today's writer writes 2.0.
    assert_eq!((bytes[8], bytes[10]), (2, 0));
    // Unknown major: refused, saying which.
    let mut v3 = bytes.clone();
    v3[8] = 3;
    rehash(&mut v3);
    let (_, status) = read_bytes(&v3, None);
    assert!(status.stopped.unwrap().contains("version 3."));
    // Newer minor: read as usual.
    let mut minor = bytes.clone();
    minor[10] = 7;
    rehash(&mut minor);
    let (_, status) = read_bytes(&minor, None);
    assert_eq!((status.stopped, status.complete_terms), (None, 3));
    // Wrong magic.
    let (_, status) = read_bytes(
        b"PK\x03\x04 not an archive at all, but long enough to hold a header....",
        None,
    );
    assert!(status.stopped.unwrap().contains("magic"));
}

fn crc32c_of(b: &[u8]) -> u32 {
    // Bitwise CRC-32C (Castagnoli, reflected 0x82F63B78), independent of the crate's.
    let mut crc = !0u32;
    for &byte in b {
        crc ^= byte as u32;
        for _ in 0..8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
        }
    }
    !crc
}

#[test]
fn header_checksum_matches_an_independent_crc32c() {
    let bytes = write_bytes(&tetra_model(Partition::Edge));
    assert_eq!(
        u32::from_le_bytes(bytes[60..64].try_into().unwrap()),
        crc32c_of(&bytes[..60])
    );
    assert_eq!(&bytes[..8], b"\x89LFM\r\n\x1a\n");
    // The prefetch budget: header, TOC and manifest within 16 KiB.
    let ins = archive::inspect_bytes(&bytes, true).unwrap();
    assert!(ins.chunks[0].end() <= 16 * 1024);
}

/// The tetrahedron with `groups` size classes (the extra ones empty) and
/// `terms` luma terms per element.
fn wide_model(groups: usize, terms: usize) -> Model {
    let mut m = tetra_model(Partition::Edge);
    m.geometry.size_classes = (0..groups as u32)
        .map(|g| if g == 0 { 2 } else { 2 + 2 * g })
        .collect();
    for e in &mut m.maps {
        let t0 = e.channels[0][0].clone();
        e.channels[0] = vec![t0; terms];
    }
    m
}

#[test]
fn the_prefetch_budget_holds_as_the_spec_states_it() {
    // Up to 300 chunks, one 16 KiB read holds header, TOC and manifest.
    let bytes = write_bytes(&wide_model(8, 37));
    let (a, status) = read_bytes(&bytes, None);
    assert_eq!((status.stopped, a.toc().len()), (None, 2 + 37 * 8));
    assert!(a.toc()[0].end() <= 16 * 1024, "{}", a.toc()[0].end());
    let mut reads = 0;
    let head = archive::read_head(|at, n| {
        reads += 1;
        Ok::<_, archive::ArchiveError>(
            bytes[at as usize..(at + n).min(bytes.len() as u64) as usize].to_vec(),
        )
    })
    .unwrap();
    assert_eq!(reads, 1);
    assert!(head.len() as u64 >= a.toc()[0].end());
    // 64 terms × 8 groups: the TOC alone is 48 × 514 = 24,672 bytes, past
    // 16 KiB (1.0's text claimed otherwise); the reader reads on, once.
    let bytes = write_bytes(&wide_model(8, 64));
    let (a, _) = read_bytes(&bytes, None);
    assert_eq!(64 + 48 * a.toc().len(), 64 + 24_672);
    let mut reads = 0;
    let head = archive::read_head(|at, n| {
        reads += 1;
        Ok::<_, archive::ArchiveError>(
            bytes[at as usize..(at + n).min(bytes.len() as u64) as usize].to_vec(),
        )
    })
    .unwrap();
    assert!(
        reads <= 3 && head.len() as u64 >= a.toc()[0].end(),
        "{reads} reads"
    );
}

#[test]
fn unknown_chunk_kinds_are_skipped() {
    // Rebuild the fixture with one extra chunk of kind 9 at the end.
    let bytes = write_bytes(&tetra_model(Partition::Edge));
    let ins = archive::inspect_bytes(&bytes, true).unwrap();
    let n = ins.chunks.len();
    let extra = b"a future kind of chunk".to_vec();
    let shift = 48u64;
    let mut toc: Vec<u8> = Vec::new();
    for e in &ins.chunks {
        let mut e = *e;
        e.offset += shift;
        toc.extend_from_slice(&e.to_bytes());
    }
    let body_end = bytes.len() as u64 + shift;
    let unknown = archive::TocEntry {
        kind: 9,
        codec: 0,
        term: 0,
        group: 0,
        offset: body_end,
        stored_len: extra.len() as u64,
        raw_len: extra.len() as u64,
        crc: crc32c_of(&extra),
        reserved_zero: true,
    };
    toc.extend_from_slice(&unknown.to_bytes());
    let mut h = ins.header;
    h.chunks = n as u32 + 1;
    h.toc_crc = crc32c_of(&toc);
    h.file_len = body_end + extra.len() as u64;
    let mut out = h.to_bytes().to_vec();
    out.extend_from_slice(&toc);
    out.extend_from_slice(&bytes[64 + 48 * n..]);
    out.extend_from_slice(&extra);
    let (_, status) = read_bytes(&out, None);
    assert_eq!((status.stopped, status.complete_terms), (None, 3));
    let v = validate_bytes(&out);
    assert!(
        v.iter().all(|x| x.starts_with("note:")) && v.iter().any(|x| x.contains("kind 9")),
        "{v:?}"
    );
}
