//! The `lfm` binary end to end on a small capture: simulate, capture info,
//! encode to an archive, then inspect, validate and eval it and a truncated
//! copy, checking exit codes and output.

use crate::util::{self, lfm, text};
use std::path::Path;

#[test]
fn simulate_encode_inspect_validate_eval() {
    let dir = util::tmp();
    let d = dir.path();
    let scene = d.join("s.toml");
    util::write(
        &scene,
        util::torus_scene(r#""diffuse", "glossy""#, 40, 40, 14, 3),
    );
    let cap = d.join("cap");
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let o = lfm(&["simulate", &s(&scene), "-o", &s(&cap)]);
    assert!(o.status.success(), "{}", text(&o));
    let o = lfm(&["capture", "info", &s(&cap), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let info: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(info["train_cameras"], 14);
    assert_eq!(info["centre_in_view"], 1.0);
    // Every photo has a mask, and the masks cover the torus' visible surface
    // (its inner side is hidden in some views, never in all).
    assert_eq!(info["masked_photos"], 14);
    let cov = info["mask_coverage"].as_f64().unwrap();
    assert!(cov > 0.95, "mask coverage {cov}");

    let archive = d.join("m.lfm");
    let o = lfm(&[
        "encode",
        &s(&cap),
        "-o",
        &s(&archive),
        "--terms",
        "2",
        "--json",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let report: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(report["terms"].as_array().unwrap().len(), 2);

    let o = lfm(&["validate", &s(&archive)]);
    assert!(o.status.success(), "{}", text(&o));
    let o = lfm(&["inspect", &s(&archive), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let ins: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(ins["header"]["terms"], 2);
    let o = lfm(&["eval", &s(&archive), &s(&cap), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let ev: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let rows = ev["terms"].as_array().unwrap();
    // K = 0 (the coarse level), 1 and 2.
    assert_eq!(rows.len(), 3);
    assert_eq!(rows[0]["k"], 0);
    // The archive renders as the encoder's model did, up to 8-bit quantisation.
    for (a, b) in rows[1..].iter().zip(report["terms"].as_array().unwrap()) {
        let (x, y) = (
            a["image_psnr_db"].as_f64().unwrap(),
            b["image_psnr_db"].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 0.3, "archive {x} dB vs model {y} dB");
    }
    assert!(ev["compression_ratio"]["raw_resampled"].as_f64().unwrap() > 1.0);
    // The ratio against the photos is against their files, summed here from
    // the folder: the training views are the capture's `train/` images.
    let files: u64 = std::fs::read_dir(cap.join("train"))
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    assert_eq!(ev["photo_file_bytes"].as_u64().unwrap(), files);
    for r in rows {
        let want = files as f64 / r["bytes"].as_f64().unwrap();
        let got = r["ratio_photo_files"].as_f64().unwrap();
        assert!((got - want).abs() < 1e-9 * want, "{got} vs {want}");
    }

    // A truncated copy: validate fails, inspect and eval still work on the complete terms.
    let bytes = std::fs::read(&archive).unwrap();
    let term1_end = ins["terms"][0]["cumulative"].as_u64().unwrap() as usize;
    let cut = d.join("cut.lfm");
    std::fs::write(&cut, &bytes[..term1_end + (bytes.len() - term1_end) / 2]).unwrap();
    let o = lfm(&["validate", &s(&cut)]);
    assert_eq!(o.status.code(), Some(1), "{}", text(&o));
    assert!(text(&o).contains("bytes"), "{}", text(&o));
    let o = lfm(&["inspect", &s(&cut)]);
    assert!(
        o.status.success() && text(&o).contains("truncated"),
        "{}",
        text(&o)
    );
    let o = lfm(&["eval", &s(&cut), &s(&cap), "--json"]);
    assert!(o.status.success(), "{}", text(&o));
    let ev: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    // The coarse level and term 1.
    assert_eq!(ev["terms"].as_array().unwrap().len(), 2);
    assert_eq!(
        ev["terms"][1]["bytes"].as_u64().unwrap() as usize,
        term1_end
    );

    // A cut at the end of term 1 is a valid prefix: exit 3, and --json says 1 of 2.
    let prefix = d.join("prefix.lfm");
    std::fs::write(&prefix, &bytes[..term1_end]).unwrap();
    let o = lfm(&["validate", &s(&prefix)]);
    assert_eq!(o.status.code(), Some(3), "{}", text(&o));
    assert!(
        text(&o).contains("valid prefix: 1 of 2 terms"),
        "{}",
        text(&o)
    );
    let o = lfm(&["validate", &s(&prefix), "--json"]);
    assert_eq!(o.status.code(), Some(3));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(v["outcome"], "prefix");
    assert_eq!(
        (v["complete_terms"].as_u64(), v["declared_terms"].as_u64()),
        (Some(1), Some(2))
    );
    let o = lfm(&["validate", &s(&archive), "--json"]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (o.status.code(), v["outcome"].as_str()),
        (Some(0), Some("valid"))
    );

    // Errors name the file and exit 2.
    let o = lfm(&["inspect", &s(&d.join("missing.lfm"))]);
    assert_eq!(o.status.code(), Some(2));
    assert!(text(&o).contains("missing.lfm"), "{}", text(&o));
    let o = lfm(&["validate", &s(&scene)]);
    assert_eq!(o.status.code(), Some(1));
    assert!(text(&o).contains("magic"), "{}", text(&o));
}

/// Every subcommand that reads a file, on a set of bad inputs: each fails
/// with a message that names the input it could not use and says what is
/// wrong (never `lfm: error: FILE: ` and nothing after it), and no panic.
#[test]
fn every_subcommand_names_its_bad_input_and_what_is_wrong() {
    let dir = util::tmp();
    let d = dir.path();
    let capture = util::simulate_into(d, &util::torus_scene(r#""diffuse""#, 16, 12, 3, 1));
    let fixture =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures/tetra-edge-v2.1.lfm");
    let good = std::fs::read(&fixture).unwrap();
    let mut flipped = good.clone();
    flipped[8] ^= 1;
    let archives: Vec<(&str, Vec<u8>)> = vec![
        ("empty.lfm", Vec::new()),
        (
            "garbage.lfm",
            b"PK\x03\x04 a zip file, not an archive, long enough for a header..".to_vec(),
        ),
        ("head-only.lfm", good[..100].to_vec()),
        ("flipped-version.lfm", flipped),
    ];
    let mut cases: Vec<(Vec<String>, String)> = Vec::new();
    let s = |p: &Path| p.display().to_string();
    let out = s(&d.join("out"));
    let missing = s(&d.join("missing.lfm"));
    let mut bad_archives = vec![missing];
    for (name, bytes) in &archives {
        let p = d.join(name);
        std::fs::write(&p, bytes).unwrap();
        bad_archives.push(s(&p));
    }
    for a in &bad_archives {
        for args in [
            vec!["inspect", a],
            vec!["validate", a],
            vec!["eval", a, &s(&capture)],
            vec!["eval", "--terms", "0", a, &s(&capture)],
        ] {
            cases.push((args.iter().map(|x| x.to_string()).collect(), a.clone()));
        }
    }
    // Bad captures and scenes.
    let no_capture = d.join("not-a-capture");
    std::fs::create_dir_all(&no_capture).unwrap();
    let bad_scene = d.join("bad.toml");
    std::fs::write(
        &bad_scene,
        "effects = [\"diffuse\"]\n[mesh]\nshape = \"klein bottle\"\n",
    )
    .unwrap();
    for (args, input) in [
        (vec!["capture", "info", &s(&no_capture)], s(&no_capture)),
        (vec!["encode", &s(&no_capture), "-o", &out], s(&no_capture)),
        (vec!["eval", &s(&fixture), &s(&no_capture)], s(&no_capture)),
        (vec!["simulate", &s(&bad_scene), "-o", &out], s(&bad_scene)),
        (
            vec!["simulate", &s(&d.join("missing.toml")), "-o", &out],
            s(&d.join("missing.toml")),
        ),
    ] {
        cases.push((args.iter().map(|x| x.to_string()).collect(), input));
    }
    for (args, input) in &cases {
        let o = lfm(&args.iter().map(String::as_str).collect::<Vec<_>>());
        let err = String::from_utf8_lossy(&o.stderr).to_string();
        let all = text(&o);
        assert!(!o.status.success(), "{args:?} succeeded: {all}");
        assert!(!all.contains("panicked"), "{args:?}: {all}");
        // validate reports on stdout (the report is its output), the others on stderr.
        let msg = if args[0] == "validate" { &all } else { &err };
        assert!(
            msg.contains(input.as_str()),
            "{args:?}: the message does not name {input}: {all}"
        );
        // Something follows the name: the message says what is wrong.
        let last = msg
            .lines()
            .rev()
            .find(|l| l.contains(input.as_str()))
            .unwrap();
        let after = last
            .rsplit(input.as_str())
            .next()
            .unwrap()
            .trim_matches([':', ' ']);
        assert!(
            after.len() >= 8,
            "{args:?}: says nothing after {input}: {all:?}"
        );
    }
    // K = 0 reads the geometry (and the coarse level) and evaluates it.
    for f in ["tetra-edge-v2.0.lfm", "tetra-edge-v2.1.lfm"] {
        let p = fixture.with_file_name(f);
        let o = lfm(&["eval", "--terms", "0", "--json", &s(&p), &s(&capture)]);
        assert!(o.status.success(), "{f}: {}", text(&o));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        let ks: Vec<u64> = j["terms"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| r["k"].as_u64().unwrap())
            .collect();
        assert_eq!(ks, [0], "{f}: {j}");
    }
    // A flipped version byte is corruption, not an unknown version.
    let o = lfm(&["inspect", &s(&d.join("flipped-version.lfm"))]);
    assert!(text(&o).contains("checksum"), "{}", text(&o));
    // An https URL is refused at once, saying why.
    let o = lfm(&["inspect", "https://127.0.0.1:9/a.lfm"]);
    assert!(text(&o).contains("without TLS"), "{}", text(&o));
}
