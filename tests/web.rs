//! The web viewer (`web/`) in a real browser: Debian's Chromium driven by
//! playwright-core (`web/tools/browser.mjs`), WebGL2 on SwiftShader. Its
//! renders are compared with the native renderer's (`lfm render`, wgpu on
//! lavapipe) from the same cameras; the page is served by lfm-serve (ranges
//! and the throttled stream) and by nginx (a static host, ranges only, and
//! cross-origin from lfm-serve). Also runs the viewer's `node --test` unit
//! tests. Skipped where node, Chromium or `npm ci` in web/ are missing,
//! unless LFM_REQUIRE_BROWSER is set (CI sets it).

use crate::util;
use lfm::model::Camera;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// node and the driver's dependencies, or None (skip) where absent.
fn browser() -> Option<PathBuf> {
    let node_ok = Command::new("node")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let chromium = std::env::var_os("LFM_CHROMIUM")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/usr/bin/chromium"));
    let pw = root().join("web/node_modules/playwright-core");
    let missing: Vec<&str> = [
        (!node_ok).then_some("node"),
        (!chromium.exists()).then_some("/usr/bin/chromium"),
        (!pw.exists()).then_some("web/node_modules (run `npm ci` in web/)"),
    ]
    .into_iter()
    .flatten()
    .collect();
    if missing.is_empty() {
        return Some(root().join("web/tools/browser.mjs"));
    }
    assert!(
        std::env::var_os("LFM_REQUIRE_BROWSER").is_none(),
        "LFM_REQUIRE_BROWSER is set but {} missing",
        missing.join(", ")
    );
    eprintln!(
        "note: {} missing; the browser tests are skipped",
        missing.join(", ")
    );
    None
}

fn demo() -> Option<PathBuf> {
    let archive = root().join("demo/demo.lfm");
    if archive.is_file() {
        return Some(archive);
    }
    assert!(
        std::env::var_os("LFM_REQUIRE_DEMO").is_none(),
        "{} is missing and LFM_REQUIRE_DEMO is set",
        archive.display()
    );
    eprintln!("note: no demo archive (run `cargo run --release -- demo`); skipping");
    None
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// lfm-serve on a free port; killed on drop.
struct Serve {
    child: Child,
    port: u16,
}

impl Drop for Serve {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn serve(dir: &Path) -> Serve {
    let port = free_port();
    let child = Command::new(env!("CARGO_BIN_EXE_lfm-serve"))
        .arg(dir)
        .arg("--addr")
        .arg(format!("127.0.0.1:{port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let s = Serve { child, port };
    for _ in 0..200 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return s;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("lfm-serve did not start on {port}");
}

/// A camera as the page's `lfm.setCamera` takes it (rotation rows).
fn camera_json(c: &Camera) -> serde_json::Value {
    let r = c.rotation.transpose().to_cols_array();
    serde_json::json!({
        "width": c.width, "height": c.height, "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
        "rotation": r, "translation": [c.translation.x, c.translation.y, c.translation.z],
    })
}

/// Runs the driver with `spec` (its `out` set here); returns result.json.
fn drive(driver: &Path, out: &Path, mut spec: serde_json::Value) -> serde_json::Value {
    spec["out"] = serde_json::json!(out);
    let spec_path = out.with_extension("json");
    std::fs::create_dir_all(out).unwrap();
    std::fs::write(&spec_path, spec.to_string()).unwrap();
    let o = Command::new("node")
        .arg(driver)
        .arg(&spec_path)
        .output()
        .unwrap();
    // On a timeout it holds where the page stood (`stuck`, `startup`).
    let result = std::fs::read_to_string(out.join("result.json")).unwrap_or_default();
    assert!(
        o.status.success(),
        "browser driver failed for {}:\n{}\n{}\n{result}",
        spec["url"],
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    let r: serde_json::Value = serde_json::from_str(&result).unwrap();
    assert_eq!(
        r["pageErrors"].as_array().map(Vec::len),
        Some(0),
        "page errors: {r}"
    );
    r
}

/// PSNR (8-bit) of the browser's RGBA against a native PNG over the
/// object's pixels: those either image shows as not background (black).
fn psnr_object(web: &Path, native: &Path) -> (f64, usize) {
    let rgba = std::fs::read(web).unwrap();
    let img = image::open(native).unwrap().to_rgb8();
    let (w, h) = img.dimensions();
    assert_eq!(
        rgba.len(),
        (w * h * 4) as usize,
        "{} is not {w}x{h}",
        web.display()
    );
    let (mut se, mut n) = (0f64, 0usize);
    for (i, p) in img.pixels().enumerate() {
        let a = &rgba[4 * i..4 * i + 3];
        if a.iter().all(|&v| v == 0) && p.0.iter().all(|&v| v == 0) {
            continue;
        }
        n += 1;
        for c in 0..3 {
            let d = a[c] as f64 - p.0[c] as f64;
            se += d * d;
        }
    }
    assert!(n > 1000, "{}: only {n} object pixels", web.display());
    let mse = se / (3 * n) as f64;
    (10.0 * (255.0f64 * 255.0 / mse.max(1e-12)).log10(), n)
}

/// The demo's first two test cameras and their native renders after every term.
fn native_renders(archive: &Path, dir: &Path) -> Vec<(Camera, PathBuf)> {
    let demo_dir = archive.parent().unwrap();
    let cams = lfm::capture::nerf::read_file(&demo_dir.join("transforms_test.json")).unwrap();
    let cams: Vec<Camera> = cams.into_iter().take(2).collect();
    let json = dir.join("cameras.json");
    // Absolute photo paths (not under `dir`), so render finds the photos.
    std::fs::write(&json, lfm::capture::nerf::to_json(&cams, dir)).unwrap();
    let out = dir.join("native");
    let o = Command::new(env!("CARGO_BIN_EXE_lfm"))
        .args(["render"])
        .arg(archive)
        .arg("--cameras")
        .arg(&json)
        .arg("-o")
        .arg(&out)
        .arg("--every-term")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    cams.into_iter().map(|c| (c, out.clone())).collect()
}

fn cameras_spec(cams: &[(Camera, PathBuf)]) -> serde_json::Value {
    serde_json::Value::Array(
        cams.iter()
            .map(|(c, _)| serde_json::json!({"name": c.name, "camera": camera_json(c)}))
            .collect(),
    )
}

/// Every capture NAME-kK of `result` against the native NAME-kK.png; returns the worst PSNR.
fn compare_all(
    out: &Path,
    cams: &[(Camera, PathBuf)],
    captures: &[(&str, usize)],
    what: &str,
) -> f64 {
    let mut worst = f64::INFINITY;
    for (c, native) in cams {
        for &(cap, k) in captures {
            let (p, n) = psnr_object(
                &out.join(format!("{}-{cap}.rgba", c.name)),
                &native.join(format!("{}-k{k}.png", c.name)),
            );
            eprintln!("web {what}: {} K={k}: {p:.2} dB over {n} pixels", c.name);
            assert!(p >= 35.0, "{what}: {} K={k}: {p:.2} dB < 35 dB", c.name);
            worst = worst.min(p);
        }
    }
    worst
}

#[test]
fn web_unit_tests_pass_under_node() {
    if browser().is_none() {
        return;
    }
    // The archives crafted from a fixture (tests/crafted.rs), for the web
    // reader to take as the native one does.
    let dir = util::tmp();
    let mut list = Vec::new();
    for (name, bytes, expect, _) in crate::crafted::variants() {
        std::fs::write(dir.path().join(format!("{name}.lfm")), &bytes).unwrap();
        list.push(serde_json::json!([
            name,
            expect == crate::crafted::Expect::SameModel
        ]));
    }
    std::fs::write(
        dir.path().join("list.json"),
        serde_json::to_vec(&list).unwrap(),
    )
    .unwrap();
    let o = Command::new("node")
        .arg("--test")
        .current_dir(root().join("web"))
        .env("LFM_CRAFTED_DIR", dir.path())
        .arg("test/")
        .output()
        .unwrap();
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("# pass") && out.contains("crafted archives"),
        "{out}"
    );
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn web_viewer_matches_the_native_renderer_from_lfm_serve() {
    let Some(driver) = browser() else { return };
    let Some(archive) = demo() else { return };
    let d = util::tmp();
    let cams = native_renders(&archive, d.path());
    let s = serve(archive.parent().unwrap());
    let base = format!("http://127.0.0.1:{}/", s.port);
    // By ranges: term 1, then all four, every term count compared.
    let out = d.path().join("ranges");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("{base}?archive=demo&bg=000000"),
            "cameras": cameras_spec(&cams),
            "capture": [
                {"when": "term1", "terms": 1, "name": "t1"},
                {"when": "done", "terms": 1, "name": "k1"},
                {"when": "done", "terms": 2, "name": "k2"},
                {"when": "done", "terms": 3, "name": "k3"},
                {"when": "done", "terms": 4, "name": "k4"},
            ],
        }),
    );
    eprintln!("web adapter: {}", r["adapter"]);
    let worst = compare_all(
        &out,
        &cams,
        &[("t1", 1), ("k1", 1), ("k2", 2), ("k3", 3), ("k4", 4)],
        "lfm-serve ranges",
    );
    eprintln!("web demo: worst {worst:.2} dB (2 cameras × K 1–4)");
    assert_eq!(r["points"]["done"]["error"], serde_json::Value::Null, "{r}");
    // GPU memory within 3× the archive: the maps at 8 bits, each texel once.
    let gpu = r["points"]["done"]["gpuBytes"].as_u64().unwrap();
    let bytes = std::fs::metadata(&archive).unwrap().len();
    eprintln!("web demo: GPU memory {gpu} B for a {bytes} B archive");
    assert!(gpu <= 3 * bytes, "GPU memory {gpu} B > 3 × {bytes} B");

    // The throttled stream: term 1 on screen before the last byte arrived.
    let total = std::fs::metadata(&archive).unwrap().len();
    // Ten seconds for the whole: term 1 (a third of the bytes) has seven to
    // decode and draw in, with the rest of the suite beside it on 2 cores.
    let rate = total / 10;
    let out = d.path().join("stream");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("{base}?archive=demo&bg=000000&stream=1&rate={rate}"),
            "cameras": cameras_spec(&cams[..1]),
            "capture": [
                {"when": "term1", "terms": 1, "name": "t1"},
                {"when": "done", "name": "k4"},
            ],
            "screenshot": [{"when": "term1", "name": "page-term1"}, {"when": "done", "name": "page-done"}],
        }),
    );
    let at1 = &r["points"]["term1"];
    let shown_at = at1["bytesAtTerm"][0].as_u64().unwrap();
    eprintln!(
        "web stream at {rate} B/s: term 1 on screen at {shown_at} of {total} bytes ({} terms arrived then)",
        at1["termsArrived"]
    );
    assert!(
        shown_at < total && at1["bytes"].as_u64().unwrap() < total,
        "{at1}"
    );
    assert!(at1["termsArrived"].as_u64().unwrap() < 4, "{at1}");
    compare_all(
        &out,
        &cams[..1],
        &[("t1", 1), ("k4", 4)],
        "lfm-serve stream",
    );
}

#[test]
fn web_viewer_works_from_a_static_host_and_across_origins() {
    let Some(driver) = browser() else { return };
    let Some(archive) = demo() else { return };
    let d = util::tmp();
    let cams = native_renders(&archive, d.path());
    let Some((_, ng)) = static_site(d.path(), &archive) else {
        return;
    };
    let out = d.path().join("nginx-out");
    drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("http://127.0.0.1:{}/index.html?url=archives/demo.lfm&bg=000000", ng.port),
            "cameras": cameras_spec(&cams[..1]),
            "capture": [{"when": "done", "terms": 1, "name": "k1"}, {"when": "done", "terms": 4, "name": "k4"}],
        }),
    );
    compare_all(&out, &cams[..1], &[("k1", 1), ("k4", 4)], "nginx");
    // The page from nginx, the archive from lfm-serve: another origin (CORS).
    let s = serve(archive.parent().unwrap());
    let out = d.path().join("cors-out");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("http://127.0.0.1:{}/index.html?url=http://127.0.0.1:{}/archives/demo.lfm&bg=000000", ng.port, s.port),
            "cameras": cameras_spec(&cams[..1]),
            "capture": [{"when": "done", "terms": 4, "name": "k4"}],
        }),
    );
    assert_eq!(r["points"]["done"]["error"], serde_json::Value::Null, "{r}");
    compare_all(&out, &cams[..1], &[("k4", 4)], "cross-origin");
}

#[test]
fn web_viewer_reports_a_corrupt_chunk_and_keeps_term_one() {
    let Some(driver) = browser() else { return };
    let Some(archive) = demo() else { return };
    let d = util::tmp();
    let cams = native_renders(&archive, d.path());
    let mut bytes = std::fs::read(&archive).unwrap();
    // A bit flipped in the middle of term 2's largest chunk.
    let info = lfm::archive::inspect_bytes(&bytes, true).unwrap();
    assert_eq!(info.complete_terms, 4);
    let e = *info
        .chunks
        .iter()
        .filter(|e| e.term == 2)
        .max_by_key(|e| e.stored_len)
        .unwrap();
    let at = (e.offset + e.stored_len / 2) as usize;
    bytes[at] ^= 0x10;
    let dir = d.path().join("served");
    std::fs::create_dir(&dir).unwrap();
    std::fs::write(dir.join("flipped.lfm"), &bytes).unwrap();
    let s = serve(&dir);
    let out = d.path().join("corrupt");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("http://127.0.0.1:{}/?archive=flipped&bg=000000", s.port),
            "cameras": cameras_spec(&cams[..1]),
            "capture": [{"when": "error", "name": "kept"}],
            "screenshot": [{"when": "error", "name": "page-error"}],
        }),
    );
    let st = &r["points"]["error"];
    let msg = st["error"].as_str().unwrap_or_default();
    eprintln!(
        "web corrupt chunk: {msg:?}, terms shown {}",
        st["termsShown"]
    );
    assert!(
        msg.contains(&format!("term 2 group {}", e.group)) && msg.contains("checksum"),
        "{msg}"
    );
    assert_eq!(st["termsArrived"], 1, "{st}");
    compare_all(&out, &cams[..1], &[("kept", 1)], "after a corrupt term 2");
}

/// The page opens where `lfm render --orbit` does: at the archive's
/// default view, about its up (`web/controls.js` against
/// `src/bin/lfm/orbit.rs`, two implementations of the manifest's rule).
#[test]
fn web_viewer_opens_at_the_archives_default_view() {
    let Some(driver) = browser() else { return };
    let d = util::tmp();
    let (_, site, archive) = torus_archive(d.path(), "torus", &["--terms", "2"]);
    let (a, _) = lfm::archive::read_file(&archive, None).unwrap();
    assert!(a.manifest().unwrap().default_view.is_some());
    let native = d.path().join("native");
    util::lfm_ok(&[
        "render",
        archive.to_str().unwrap(),
        "--orbit",
        "1",
        "--size",
        "160x120",
        "-o",
        native.to_str().unwrap(),
    ]);
    let s = serve(&site);
    let out = d.path().join("page");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("http://127.0.0.1:{}/?archive=torus&bg=000000&size=160x120", s.port),
            "capture": [{"when": "done", "name": "opening"}],
        }),
    );
    assert_eq!(r["points"]["done"]["error"], serde_json::Value::Null, "{r}");
    let (p, n) = psnr_object(&out.join("opening.rgba"), &native.join("orbit-000.png"));
    eprintln!("web opening view against lfm render --orbit: {p:.2} dB over {n} pixels");
    assert!(p >= 35.0, "the page's opening view: {p:.2} dB");
}

/// nginx serving `dir/site`: web/'s files and `archive` as `/demo.lfm`, as
/// one would deploy them; None where nginx is missing.
fn static_site(dir: &Path, archive: &Path) -> Option<(PathBuf, crate::serve::Nginx)> {
    let site = dir.join("site");
    std::fs::create_dir(&site).unwrap();
    for e in std::fs::read_dir(root().join("web")).unwrap() {
        let e = e.unwrap();
        if e.file_name() != "node_modules" {
            std::os::unix::fs::symlink(e.path(), site.join(e.file_name())).unwrap();
        }
    }
    std::os::unix::fs::symlink(archive, site.join("demo.lfm")).unwrap();
    let work = dir.join("nginx");
    std::fs::create_dir(&work).unwrap();
    let ng = crate::serve::start_nginx(&site, &work)?;
    Some((site, ng))
}

/// A small glossy torus simulated under `dir` and encoded with `args` into
/// `dir/site/NAME.lfm`: (the capture, the site, the archive).
fn torus_archive(dir: &Path, name: &str, args: &[&str]) -> (PathBuf, PathBuf, PathBuf) {
    let cap = util::simulate_into(
        dir,
        &util::torus_scene(r#""diffuse", "glossy""#, 96, 96, 24, 2),
    );
    let site = dir.join("site");
    std::fs::create_dir_all(&site).unwrap();
    let archive = site.join(format!("{name}.lfm"));
    let mut all = vec![
        "encode",
        cap.to_str().unwrap(),
        "-o",
        archive.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    util::lfm_ok(&all);
    (cap, site, archive)
}

/// A folder for lfm-serve with the demo archive under each of `names`.
fn served_copies(dir: &Path, archive: &Path, names: &[&str]) -> PathBuf {
    let site = dir.join("served");
    std::fs::create_dir_all(&site).unwrap();
    for n in names {
        std::fs::copy(archive, site.join(format!("{n}.lfm"))).unwrap();
    }
    site
}

/// `web/examples/embed.html`: two `<lfm-viewer>` elements in a text column,
/// one reading by ranges, one by lfm-serve's stream route. Both reach their
/// last term, each matches `lfm render` from the same cameras, and they
/// decode in one shared worker pool.
#[test]
fn two_embedded_viewers_on_one_page_both_match_the_native_renderer() {
    let Some(driver) = browser() else { return };
    let Some(archive) = demo() else { return };
    let d = util::tmp();
    let cams = native_renders(&archive, d.path());
    let s = serve(&served_copies(d.path(), &archive, &["demo", "other"]));
    let out = d.path().join("embed");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!(
                "http://127.0.0.1:{}/examples/embed.html?src=../archives/demo.lfm&src=../api/archives/other/stream",
                s.port
            ),
            // Tall enough that both are in view.
            "viewport": {"width": 800, "height": 2400},
            "targets": ["#first", "#second"],
            "attrs": [["#first", "background", "black"], ["#second", "background", "#000"]],
            "cameras": cameras_spec(&cams[..1]),
            "capture": [
                {"when": "done", "terms": 1, "name": "k1"},
                {"when": "done", "terms": 4, "name": "k4"},
            ],
        }),
    );
    let done = &r["points"]["done"];
    for id in ["first", "second"] {
        let st = &done["elements"][id];
        assert_eq!(st["phase"], "loaded", "{id}: {st}");
        assert_eq!(st["termsArrived"], 4, "{id}: {st}");
        assert_eq!(st["error"], serde_json::Value::Null, "{id}: {st}");
    }
    let pool = &done["pool"];
    eprintln!("embedded viewers' decoder pool: {pool}");
    assert_eq!(pool["sessions"], 2, "{pool}");
    assert!(
        pool["workers"].as_u64().unwrap() <= pool["size"].as_u64().unwrap(),
        "{pool}"
    );
    let urls: Vec<&str> = r["requests"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|q| q["url"].as_str())
        .collect();
    assert!(
        urls.iter()
            .any(|u| u.ends_with("/api/archives/other/stream")),
        "the second element did not use the stream route: {urls:?}"
    );
    for id in ["first", "second"] {
        for (cap, k) in [("k1", 1), ("k4", 4)] {
            let c = &cams[0].0;
            let (p, n) = psnr_object(
                &out.join(format!("{id}-{}-{cap}.rgba", c.name)),
                &cams[0].1.join(format!("{}-k{k}.png", c.name)),
            );
            eprintln!(
                "<lfm-viewer id={id}>: {} K={k}: {p:.2} dB over {n} pixels",
                c.name
            );
            assert!(p >= 35.0, "{id}: {} K={k}: {p:.2} dB < 35 dB", c.name);
        }
    }
}

/// An element far below the fold reads its archive's head and nothing else
/// while the page's reader is elsewhere, and loads in full once scrolled to.
#[test]
fn an_embedded_viewer_out_of_view_fetches_only_the_head() {
    let Some(driver) = browser() else { return };
    let Some(archive) = demo() else { return };
    let d = util::tmp();
    let s = serve(&served_copies(d.path(), &archive, &["near", "far"]));
    let out = d.path().join("far");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!(
                "http://127.0.0.1:{}/examples/embed.html?src=../archives/near.lfm&src=../archives/far.lfm",
                s.port
            ),
            // Short: the second figure is well over a viewport below.
            "viewport": {"width": 800, "height": 400},
            "targets": ["#first"],
            "capture": [],
            "screenshot": [{"when": "done", "name": "near"}],
            "hold_ms": 2000,
            "then": "#second",
        }),
    );
    let far = format!("http://127.0.0.1:{}/archives/far.lfm", s.port);
    let far_requests = |upto: usize| -> Vec<(String, Option<String>)> {
        r["requests"].as_array().unwrap()[..upto]
            .iter()
            .filter(|q| q["url"].as_str().unwrap().starts_with(&far))
            .map(|q| {
                (
                    q["url"].as_str().unwrap().to_owned(),
                    q["range"].as_str().map(str::to_owned),
                )
            })
            .collect()
    };
    let held = r["heldRequests"].as_u64().unwrap() as usize;
    let before = far_requests(held);
    let st = &r["held"]["elements"]["second"];
    eprintln!(
        "out of view: {} bytes, {} terms, requests {before:?}",
        st["bytes"], st["termsArrived"]
    );
    assert_eq!(r["held"]["elements"]["first"]["phase"], "loaded", "{r}");
    assert!(!before.is_empty(), "the far element did not read its head");
    for (url, range) in &before {
        let range = range
            .as_deref()
            .unwrap_or_else(|| panic!("{url} without a range"));
        let end: u64 = range.rsplit('-').next().unwrap().parse().unwrap();
        assert!(end < 16384, "out of view, {url} read {range}");
    }
    assert!(st["bytes"].as_u64().unwrap() <= 16384, "{st}");
    assert_eq!(st["termsArrived"], 0, "{st}");
    // Its head brought the archive's poster, on show in the meantime.
    assert!(
        st["poster"]
            .as_str()
            .is_some_and(|p| p.starts_with("blob:")),
        "no poster while out of view: {st}"
    );
    let after = &r["then"]["elements"]["second"];
    assert_eq!(after["phase"], "loaded", "{after}");
    assert_eq!(after["termsArrived"], 4, "{after}");
    assert_eq!(after["poster"], serde_json::Value::Null, "{after}");
}

/// Chroma in every term (NMF's R, G, B) and no shared chroma view maps:
/// the page's chroma textures grow as the terms arrive (layers copied into
/// bigger arrays), and every term count still matches `lfm render`.
#[test]
fn web_viewer_grows_its_chroma_textures_and_still_matches() {
    let Some(driver) = browser() else { return };
    let d = util::tmp();
    let (cap, site, archive) = torus_archive(d.path(), "nmf", &["--factor", "nmf", "--terms", "3"]);
    let cams = lfm::capture::nerf::read_file(&cap.join("transforms_test.json")).unwrap();
    let cams: Vec<Camera> = cams.into_iter().take(1).collect();
    let json = d.path().join("cameras.json");
    std::fs::write(&json, lfm::capture::nerf::to_json(&cams, d.path())).unwrap();
    let native = d.path().join("native");
    util::lfm_ok(&[
        "render",
        archive.to_str().unwrap(),
        "--cameras",
        json.to_str().unwrap(),
        "-o",
        native.to_str().unwrap(),
        "--every-term",
    ]);
    let cams: Vec<(Camera, PathBuf)> = cams.into_iter().map(|c| (c, native.clone())).collect();
    let s = serve(&site);
    let out = d.path().join("page");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("http://127.0.0.1:{}/?archive=nmf&bg=000000", s.port),
            "cameras": cameras_spec(&cams),
            "capture": [
                {"when": "done", "terms": 1, "name": "k1"},
                {"when": "done", "terms": 2, "name": "k2"},
                {"when": "done", "terms": 3, "name": "k3"},
            ],
        }),
    );
    let st = &r["points"]["done"];
    assert_eq!(st["error"], serde_json::Value::Null, "{r}");
    let total = std::fs::metadata(&archive).unwrap().len();
    eprintln!(
        "NMF archive {total} B: GPU {} B, per term {}",
        st["gpuBytes"], st["gpuTermBytes"]
    );
    compare_all(&out, &cams, &[("k1", 1), ("k2", 2), ("k3", 3)], "NMF");
}

/// `&capture=URL`: the page jumps to the capture camera nearest its view
/// (from the opening view, the default view's own photo) and reports the
/// photo's PSNR against the render, which matches the same figure computed
/// here from `lfm render`'s image of that camera.
#[test]
fn web_viewer_compares_the_view_with_the_nearest_photo() {
    let Some(driver) = browser() else { return };
    let Some(archive) = demo() else { return };
    let d = util::tmp();
    let demo_dir = archive.parent().unwrap();
    let Some((site, ng)) = static_site(d.path(), &archive) else {
        return;
    };
    std::os::unix::fs::symlink(demo_dir, site.join("capture")).unwrap();
    let out = d.path().join("compare");
    let r = drive(
        &driver,
        &out,
        serde_json::json!({
            "url": format!("http://127.0.0.1:{}/index.html?url=archives/demo.lfm&capture=capture/", ng.port),
            "capture": [{"when": "done", "name": "k4"}],
            "compare": true,
        }),
    );
    let c = &r["compare"];
    let (a, _) = lfm::archive::read_file(&archive, None).unwrap();
    let want = a.manifest().unwrap().default_view.clone().unwrap().camera;
    assert_eq!(c["camera"], want.as_str(), "{c}");
    assert_eq!(c["split"], "train", "{c}");
    assert_eq!(c["terms"], 4, "{c}");
    // The same figure from the native renderer's picture of that camera.
    let cams = lfm::capture::nerf::read_file(&demo_dir.join("transforms_train.json")).unwrap();
    let cam = cams.into_iter().find(|x| x.name == want).unwrap();
    let json = d.path().join("camera.json");
    std::fs::write(
        &json,
        lfm::capture::nerf::to_json(std::slice::from_ref(&cam), d.path()),
    )
    .unwrap();
    let native = d.path().join("native");
    util::lfm_ok(&[
        "render",
        archive.to_str().unwrap(),
        "--cameras",
        json.to_str().unwrap(),
        "-o",
        native.to_str().unwrap(),
    ]);
    let png = std::fs::read_dir(&native)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "png"))
        .unwrap();
    let got = image::open(&png).unwrap().to_rgb8();
    let photo = image::open(&cam.image_path).unwrap().to_rgba8();
    let (mut se, mut n) = (0f64, 0u64);
    for (g, p) in got.pixels().zip(photo.pixels()) {
        if p.0[3] <= 127 {
            continue;
        }
        for ch in 0..3 {
            let e = (g.0[ch] as f64 - p.0[ch] as f64) / 255.0;
            se += e * e;
        }
        n += 3;
    }
    let native_psnr = -10.0 * (se / n as f64).log10();
    let page_psnr = c["psnr"].as_f64().unwrap();
    eprintln!("photo {want}: page {page_psnr:.3} dB, native render {native_psnr:.3} dB");
    assert!(
        (page_psnr - native_psnr).abs() < 0.3,
        "page {page_psnr:.3} dB vs native {native_psnr:.3} dB"
    );
    assert!(page_psnr > 20.0, "{page_psnr}");
}
