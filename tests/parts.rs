//! Encoding in parts: shards merged, and batches under a memory bound,
//! give the archive of the whole encode byte for byte; a merge refuses
//! parts that are missing, damaged or from another encode, by name.

use crate::util::{self, lfm, lfm_ok, text};
use std::path::Path;
use std::process::Output;

fn s(p: &Path) -> String {
    p.to_str().unwrap().to_string()
}

/// A glossy, shadowed torus with exposure spread, so the global steps (the
/// exposure gains, the brightness classes, the chroma codebook, the coarse
/// level) all have something to do.
fn capture(d: &Path) -> std::path::PathBuf {
    util::simulate_into(
        d,
        &util::torus_scene(r#""diffuse", "glossy", "shadows""#, 40, 40, 16, 2),
    )
}

/// `lfm encode CAPTURE --shard SPEC -o PARTS FLAGS…`.
fn shard(cap: &Path, spec: &str, parts: &Path, flags: &[&str]) -> Output {
    let (cap, parts) = (s(cap), s(parts));
    let head = [
        "encode",
        cap.as_str(),
        "--shard",
        spec,
        "-o",
        parts.as_str(),
    ];
    lfm(&[&head[..], flags].concat())
}

/// [`shard`], which must succeed.
fn ok_shard(cap: &Path, spec: &str, parts: &Path, flags: &[&str]) {
    let o = shard(cap, spec, parts, flags);
    assert!(o.status.success(), "shard {spec} {flags:?}: {}", text(&o));
}

#[test]
fn shards_merge_into_the_whole_encodes_archive_and_a_missing_one_is_named() {
    let dir = util::tmp();
    let d = dir.path();
    let cap = capture(d);
    // The brightness rule, so that the classes the merge decides matter.
    let flags = ["--terms", "2", "--terms-rule", "brightness"];
    let whole = d.join("whole.lfm");
    lfm_ok(&[&["encode", &s(&cap), "-o", &s(&whole)], &flags[..]].concat());
    let parts = d.join("parts");
    for i in 0..4 {
        let shard = format!("{i}/4");
        ok_shard(&cap, &shard, &parts, &flags);
    }
    let merged = d.join("merged.lfm");
    lfm_ok(&["merge", &s(&parts), "-o", &s(&merged)]);
    assert_eq!(
        std::fs::read(&whole).unwrap(),
        std::fs::read(&merged).unwrap()
    );

    // A shard lost: the merge names it and writes nothing; rerun alone, it
    // completes the set.
    let lost = parts.join(lfm::encode::part_name(2, 4));
    std::fs::remove_file(&lost).unwrap();
    let again = d.join("again.lfm");
    let o = lfm(&["merge", &s(&parts), "-o", &s(&again)]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("shards 2 of 4 are missing"),
        "{}",
        text(&o)
    );
    assert!(!again.exists());
    ok_shard(&cap, "2/4", &parts, &flags);
    lfm_ok(&["merge", &s(&parts), "-o", &s(&again)]);
    assert_eq!(
        std::fs::read(&whole).unwrap(),
        std::fs::read(&again).unwrap()
    );

    // A damaged part is named, not merged.
    let p1 = parts.join(lfm::encode::part_name(1, 4));
    let mut bytes = std::fs::read(&p1).unwrap();
    let last = bytes.len() - 10;
    bytes[last] ^= 0x5a;
    std::fs::write(&p1, &bytes).unwrap();
    let o = lfm(&["merge", &s(&parts), "-o", &s(&again)]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("checksum") && text(&o).contains("part-0001-of-0004"),
        "{}",
        text(&o)
    );
}

#[test]
fn a_merge_refuses_parts_of_other_options_or_another_capture() {
    let dir = util::tmp();
    let d = dir.path();
    let cap = capture(d);
    let parts = d.join("parts");
    ok_shard(&cap, "0/2", &parts, &["--terms", "2"]);
    ok_shard(&cap, "1/2", &parts, &["--terms", "3"]);
    let o = lfm(&["merge", &s(&parts), "-o", &s(&d.join("x.lfm"))]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("other encode options") && text(&o).contains("part-0001-of-0002"),
        "{}",
        text(&o)
    );

    // The same shard of a capture whose photo changed.
    ok_shard(&cap, "1/2", &parts, &["--terms", "2"]);
    let photo = cap.join("train").join("r_003.png");
    let mut b = std::fs::read(&photo).unwrap();
    b.extend_from_slice(b"trailing bytes");
    std::fs::write(&photo, b).unwrap();
    let o = lfm(&["merge", &s(&parts), "-o", &s(&d.join("x.lfm"))]);
    assert!(!o.status.success());
    assert!(text(&o).contains("another capture"), "{}", text(&o));
}

#[test]
fn batches_give_the_whole_encodes_model_and_a_small_budget_is_refused_by_size() {
    let dir = util::tmp();
    let d = dir.path();
    let cap = lfm::capture::Capture::open(&capture(d)).unwrap();
    let mut opts = lfm::encode::Options::default();
    opts.terms.k = 2;
    opts.terms.rule = lfm::encode::TermsRule::Brightness;
    opts.factor.approximation_errors = false;
    let whole = lfm::encode::encode(&cap, &opts).unwrap();
    for n in [2, 5] {
        // The maps set aside term by term and read back.
        let batched = lfm::encode::encode_batches(&cap, &opts, n).unwrap();
        let model = batched.into_model().unwrap();
        assert!(model == whole.model, "{n} batches: another model");
    }
    // Every channel set aside (no codebook), and luma shared too: each way
    // the join can hold a channel's maps.
    for sizes in [(0, 0), (16, 8)] {
        let mut o = opts.clone();
        (o.store.luma_codebook, o.store.chroma_codebook) = sizes;
        let whole = lfm::encode::encode(&cap, &o).unwrap();
        let model = lfm::encode::encode_batches(&cap, &o, 3)
            .unwrap()
            .into_model()
            .unwrap();
        assert!(model == whole.model, "codebooks {sizes:?}: another model");
    }
    // Through the CLI: too small a budget is refused with the size it
    // needs, and nothing is written; that size is enough.
    let root = cap.root.clone();
    let bounded = d.join("bounded.lfm");
    let o = lfm(&[
        "encode",
        &s(&root),
        "-o",
        &s(&bounded),
        "--terms",
        "2",
        "--max-memory",
        "1K",
    ]);
    assert!(!o.status.success());
    let msg = text(&o);
    assert!(!bounded.exists());
    let need: u64 = msg
        .split(" bytes:")
        .next()
        .and_then(|a| a.rsplit('(').next())
        .and_then(|n| n.trim().parse().ok())
        .unwrap_or_else(|| panic!("no size in {msg}"));
    let budget = need.to_string();
    lfm_ok(&[
        "encode",
        &s(&root),
        "-o",
        &s(&bounded),
        "--terms",
        "2",
        "--max-memory",
        &budget,
    ]);
    let whole = d.join("whole.lfm");
    lfm_ok(&["encode", &s(&root), "-o", &s(&whole), "--terms", "2"]);
    assert_eq!(
        std::fs::read(&whole).unwrap(),
        std::fs::read(&bounded).unwrap()
    );
}

#[test]
fn shards_read_one_survey_and_refuse_a_survey_of_other_options() {
    let dir = util::tmp();
    let d = dir.path();
    let cap = capture(d);
    let whole = d.join("whole.lfm");
    lfm_ok(&["encode", &s(&cap), "-o", &s(&whole), "--terms", "2"]);
    let parts = d.join("parts");
    lfm_ok(&[
        "encode",
        &s(&cap),
        "--survey",
        "-o",
        &s(&parts),
        "--terms",
        "2",
    ]);
    assert!(parts.join(lfm::encode::SURVEY_FILE).is_file());
    for i in 0..2 {
        let shard = format!("{i}/2");
        ok_shard(&cap, &shard, &parts, &["--terms", "2"]);
    }
    let merged = d.join("merged.lfm");
    lfm_ok(&["merge", &s(&parts), "-o", &s(&merged)]);
    assert_eq!(
        std::fs::read(&whole).unwrap(),
        std::fs::read(&merged).unwrap()
    );
    // The survey is of --terms 2: a shard of --terms 3 refuses it by name.
    let o = shard(&cap, "0/2", &parts, &["--terms", "3"]);
    assert!(!o.status.success());
    assert!(
        text(&o).contains("survey.lfmsurvey") && text(&o).contains("other encode options"),
        "{}",
        text(&o)
    );
}

/// Shards of a capture whose mesh the encoder fits (decimated to a quarter)
/// each fit it the same way, so the merge still writes the whole encode's
/// archive, byte for byte.
#[test]
fn shards_of_a_fitted_mesh_merge_into_the_whole_encodes_archive() {
    let dir = util::tmp();
    let d = dir.path();
    let scene = util::torus_scene(r#""diffuse", "glossy", "mesh_error""#, 96, 80, 24, 2)
        + "\n[mesh_error]\nkeep = 0.25\n";
    let cap = util::simulate_into(d, &scene);
    let flags = ["--terms", "1"];
    let whole = d.join("whole.lfm");
    let o = lfm(&[&["encode", &s(&cap), "-o", &s(&whole)], &flags[..]].concat());
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("fitted to"), "{}", text(&o));
    let parts = d.join("parts");
    for i in 0..3 {
        ok_shard(&cap, &format!("{i}/3"), &parts, &flags);
    }
    let merged = d.join("merged.lfm");
    lfm_ok(&["merge", &s(&parts), "-o", &s(&merged)]);
    assert_eq!(
        std::fs::read(&whole).unwrap(),
        std::fs::read(&merged).unwrap()
    );
}
