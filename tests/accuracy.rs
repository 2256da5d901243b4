//! `lfm bench accuracy --quick` on a small capture: the report has every
//! variant and baseline, each figure is finite and in range, and the files
//! are written.

use crate::util;
use lfm::bench::accuracy::{AccuracyOptions, run};
use lfm::capture::Capture;

#[test]
fn quick_accuracy_report_is_complete_and_in_range() {
    let dir = util::tmp();
    let cap = Capture::open(&util::simulate_into(
        dir.path(),
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 48, 48, 24, 3),
    ))
    .unwrap();
    let a = AccuracyOptions {
        quick: true,
        ..Default::default()
    };
    let (acc, files) = run(&cap, &Default::default(), &a).unwrap();
    let names: Vec<&str> = acc.rows.iter().map(|r| r.variant.as_str()).collect();
    for v in [
        "edge-uniform",
        "vertex-uniform",
        "edge-brightness",
        "edge-uniform-8bit",
        "edge-uniform-8bit-range",
        "texture",
        "texel-lumigraph",
        "ulr",
    ] {
        assert!(names.contains(&v), "{v} missing from {names:?}");
    }
    assert_eq!(
        acc.rows
            .iter()
            .filter(|r| r.variant == "edge-uniform")
            .count(),
        2,
        "quick mode stops at K = 2"
    );
    for r in &acc.rows {
        assert!(
            r.image_psnr_db.is_finite() && (5.0..80.0).contains(&r.image_psnr_db),
            "{r:?}"
        );
        // SSIM of a render this close to its photo (PSNR above 5 dB and
        // well below 80) lies well inside (0, 1): a sign or window bug, or
        // a constant, lands outside.
        assert!(r.ssim > 0.3 && r.ssim < 0.9999, "{r:?}");
        assert!(
            r.bytes > 0 && r.compression_ratio > 0.0 && r.render_ms_per_frame > 0.0,
            "{r:?}"
        );
        if r.k > 0 {
            assert!(
                r.approx_psnr_normal_db.is_finite() && r.approx_psnr_normal_db > 10.0,
                "{r:?}"
            );
            assert!(r.encode_seconds > 0.0, "{r:?}");
        }
    }
    // The photos through each codec: fewer bytes than the photos' PNG files,
    // and, being lossy, no better a lumigraph than the PNGs give (a margin
    // for the blend's own rounding).
    let ulr = acc.rows.iter().find(|r| r.variant == "ulr").unwrap();
    for codec in ["avif-q50", "webp-q50", "jpeg-q80"] {
        let name = format!("ulr-{codec}");
        let Some(r) = acc.rows.iter().find(|r| r.variant == name) else {
            assert!(
                std::env::var_os("LFM_REQUIRE_CODECS").is_none(),
                "{name} missing and LFM_REQUIRE_CODECS is set: {:?}",
                acc.notes
            );
            eprintln!("note: {name} skipped: {:?}", acc.notes);
            continue;
        };
        assert!(r.bytes < ulr.bytes, "{r:?} against {ulr:?}");
        assert_eq!(r.archive_bytes, r.bytes);
        assert!(
            r.image_psnr_db < ulr.image_psnr_db + 0.05,
            "{r:?} against {ulr:?}"
        );
        assert!(
            r.image_psnr_db > ulr.image_psnr_db - 6.0,
            "{r:?} against {ulr:?}"
        );
    }
    // The lumigraph of the photos' texel samples: the same photos through
    // the lattice, so near the lumigraph of the photos (a wrong camera or
    // tap index would blend other photos' colours, dBs below it).
    let texels = acc
        .rows
        .iter()
        .find(|r| r.variant == "texel-lumigraph")
        .unwrap();
    assert!(
        (ulr.image_psnr_db - 3.0..ulr.image_psnr_db + 0.5).contains(&texels.image_psnr_db),
        "{texels:?} against {ulr:?}"
    );
    // The first quarter of the AVIF photos, as they would stream in the
    // capture's order and spread over the views: a part of the full set's
    // bytes, and no better a lumigraph than all of them.
    let n = cap.train.len() / 4;
    let row = |v: String| acc.rows.iter().find(|r| r.variant == v);
    if let (Some(full), Some(first), Some(spread)) = (
        row("ulr-avif-q50".into()),
        row(format!("ulr-avif-q50-first{n}")),
        row(format!("ulr-avif-q50-spread{n}")),
    ) {
        for part in [first, spread] {
            assert!(part.bytes < full.bytes, "{part:?} against {full:?}");
            assert!(
                part.image_psnr_db < full.image_psnr_db + 0.05,
                "{part:?} against {full:?}"
            );
        }
    } else {
        assert!(
            std::env::var_os("LFM_REQUIRE_CODECS").is_none(),
            "the first {n} AVIF photos missing: {:?}",
            acc.rows.iter().map(|r| &r.variant).collect::<Vec<_>>()
        );
    }
    // 8-bit quantisation costs well under a dB here.
    let get = |v: &str, k: usize| {
        acc.rows
            .iter()
            .find(|r| r.variant == v && r.k == k)
            .unwrap()
    };
    // The 8-bit row measures the model read back from an archive, not the
    // float one (a silent fallback would give exactly the same figure).
    let (f, q) = (get("edge-uniform", 2), get("edge-uniform-8bit", 2));
    assert!(
        (f.image_psnr_db - q.image_psnr_db).abs() < 0.5,
        "{f:?} {q:?}"
    );
    assert_ne!(
        f.image_psnr_db, q.image_psnr_db,
        "the 8-bit row is the float model"
    );

    // Archive bytes grow with K; the floor stores the same model in fewer
    // bytes than every map at its range / 255, for little PSNR.
    let (floor, range) = (
        get("edge-uniform-8bit", 2),
        get("edge-uniform-8bit-range", 2),
    );
    assert!(get("edge-uniform-8bit", 1).archive_bytes < floor.archive_bytes);
    assert!(
        floor.archive_bytes < range.archive_bytes,
        "{floor:?} {range:?}"
    );
    assert!(
        floor.image_psnr_db > range.image_psnr_db - 0.1,
        "{floor:?} {range:?}"
    );
    // Archive bytes are what a reader fetches: the variants' archives and
    // the lumigraphs' files; a texture has no file.
    assert!(
        acc.rows
            .iter()
            .all(|r| (r.k > 0 || r.variant.starts_with("ulr")) == (r.archive_bytes > 0))
    );
    let md = acc.markdown();
    assert!(
        md.contains("Table 1") && md.contains("| edge-uniform | 2 |"),
        "{md}"
    );
    let csv = acc.csv();
    assert_eq!(csv.lines().count(), acc.rows.len() + 1);
    let file_names: Vec<&str> = files.iter().map(|f| f.0.as_str()).collect();
    assert!(
        file_names.contains(&"contact.png") && file_names.contains(&"fig5.png"),
        "{file_names:?}"
    );
    for (_, png) in &files {
        assert!(png.starts_with(b"\x89PNG"));
    }
}
