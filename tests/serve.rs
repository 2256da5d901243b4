//! lfm-serve: every route and error through `oneshot`, range and
//! conditional edge cases, path safety, atomic replacement, a throttled
//! stream over a real socket, and the HTTP range reader against it.

use crate::util;
use axum::body::Body;
use axum::http::{Request, StatusCode};
use lfm::archive;
use lfm::client::http as remote;
use std::path::{Path, PathBuf};
use tower::ServiceExt;

const FIXTURE: &str = "format-spec/fixtures/tetra-edge-v1.0.lfm";
const FIXTURE_2: &str = "format-spec/fixtures/tetra-vertex-v1.0.lfm";

fn fixture(p: &str) -> Vec<u8> {
    std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join(p)).unwrap()
}

/// A served folder with `tetra.lfm` (3 terms, 2878 bytes).
fn folder() -> (tempfile::TempDir, PathBuf) {
    let dir = util::tmp();
    let root = dir.path().join("served");
    std::fs::create_dir(&root).unwrap();
    std::fs::write(root.join("tetra.lfm"), fixture(FIXTURE)).unwrap();
    (dir, root)
}

struct Reply {
    status: StatusCode,
    headers: axum::http::HeaderMap,
    body: Vec<u8>,
}

impl Reply {
    fn json(&self) -> serde_json::Value {
        serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("{e}: {:?}", String::from_utf8_lossy(&self.body)))
    }
    fn header(&self, name: &str) -> &str {
        self.headers
            .get(name)
            .map(|v| v.to_str().unwrap())
            .unwrap_or("")
    }
}

async fn call(root: &Path, req: Request<Body>) -> Reply {
    let app = lfm::serve::app(root).unwrap();
    let res = app.oneshot(req).await.unwrap();
    let status = res.status();
    let headers = res.headers().clone();
    let body = axum::body::to_bytes(res.into_body(), usize::MAX)
        .await
        .unwrap()
        .to_vec();
    Reply {
        status,
        headers,
        body,
    }
}

async fn get(root: &Path, uri: &str, headers: &[(&str, &str)]) -> Reply {
    let mut b = Request::get(uri);
    for (k, v) in headers {
        b = b.header(*k, *v);
    }
    call(root, b.body(Body::empty()).unwrap()).await
}

/// An error: the status, a JSON body with `error`, and no server path in it.
fn assert_json_error(r: &Reply, status: StatusCode, root: &Path) {
    assert_eq!(r.status, status, "{:?}", String::from_utf8_lossy(&r.body));
    assert!(r.header("content-type").starts_with("application/json"));
    let j = r.json();
    assert!(j["error"].as_str().is_some_and(|s| !s.is_empty()), "{j}");
    let text = String::from_utf8_lossy(&r.body);
    let parent = root.parent().unwrap().to_str().unwrap();
    assert!(!text.contains(parent), "error leaks a path: {text}");
}

#[tokio::test]
async fn the_web_viewer_is_served_beside_the_archives_with_cors() {
    let (_d, root) = folder();
    // Every module in web/ (the page's and the element's), byte for byte
    // what web/ holds, as JavaScript; and the example page.
    let web = Path::new(env!("CARGO_MANIFEST_DIR")).join("web");
    let mut files: Vec<String> = std::fs::read_dir(&web)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".js"))
        .collect();
    assert!(files.len() >= 14, "{files:?}");
    files.push("vendor/zstd/fzstd.js".into());
    for f in &files {
        let r = get(&root, &format!("/{f}"), &[]).await;
        assert_eq!(r.status, StatusCode::OK, "{f}");
        assert!(
            r.header("content-type").starts_with("text/javascript"),
            "{f}"
        );
        assert_eq!(r.body, std::fs::read(web.join(f)).unwrap(), "{f}");
    }
    let r = get(&root, "/examples/embed.html", &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.header("content-type").starts_with("text/html"));
    assert_eq!(
        r.body,
        std::fs::read(web.join("examples/embed.html")).unwrap()
    );
    for f in [
        "/nope.js",
        "/vendor/zstd/nope",
        "/node_modules",
        "/examples/nope.html",
    ] {
        assert_json_error(&get(&root, f, &[]).await, StatusCode::NOT_FOUND, &root);
    }
    // A page on another origin reads a range and sees the validators.
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[
            ("origin", "http://elsewhere.example"),
            ("range", "bytes=0-63"),
        ],
    )
    .await;
    assert_eq!(r.status, StatusCode::PARTIAL_CONTENT);
    assert_eq!(r.header("access-control-allow-origin"), "*");
    let exposed = r
        .header("access-control-expose-headers")
        .to_ascii_lowercase();
    for h in ["etag", "content-range", "accept-ranges", "content-length"] {
        assert!(exposed.contains(h), "{h} not exposed: {exposed}");
    }
    // The preflight a Range header with If-None-Match brings.
    let pre = Request::builder()
        .method("OPTIONS")
        .uri("/archives/tetra.lfm")
        .header("origin", "http://elsewhere.example")
        .header("access-control-request-method", "GET")
        .header("access-control-request-headers", "range, if-none-match")
        .body(Body::empty())
        .unwrap();
    let r = call(&root, pre).await;
    assert!(r.status.is_success(), "{}", r.status);
    assert_eq!(r.header("access-control-allow-origin"), "*");
    let allowed = r
        .header("access-control-allow-headers")
        .to_ascii_lowercase();
    assert!(
        allowed.contains("range") && allowed.contains("if-none-match"),
        "{allowed}"
    );
}

#[tokio::test]
async fn health_index_listing_and_manifest() {
    let (_d, root) = folder();
    // Not archives, or not ready: left out of the listing.
    std::fs::write(root.join(".lfm-tmp-abc.lfm"), fixture(FIXTURE)).unwrap();
    std::fs::write(root.join("junk.lfm"), b"not an archive").unwrap();
    let bytes = fixture(FIXTURE_2);
    std::fs::write(root.join("half.lfm"), &bytes[..bytes.len() / 2]).unwrap();
    std::fs::write(root.join("notes.txt"), b"x").unwrap();

    let r = get(&root, "/healthz", &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.json()["status"], "ok");
    let r = get(&root, "/", &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    assert!(r.header("content-type").starts_with("text/html"));
    assert!(String::from_utf8_lossy(&r.body).contains(r#"src="./main.js""#));

    let r = get(&root, "/api/archives", &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    let j = r.json();
    let list = j["archives"].as_array().unwrap();
    assert_eq!(list.len(), 1, "{j}");
    let a = &list[0];
    assert_eq!(a["name"], "tetra");
    assert_eq!(a["bytes"], 2878);
    assert_eq!(a["terms"], 3);
    assert_eq!(a["triangles"], 0);
    let etag = a["etag"].as_str().unwrap();
    assert!(etag.starts_with('"') && etag.ends_with('"'));

    let r = get(&root, "/api/archives/tetra", &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    let j = r.json();
    let (asm, _) = archive::read_bytes(&fixture(FIXTURE), None);
    let want = serde_json::to_value(asm.manifest().cloned().unwrap()).unwrap();
    assert_eq!(j["manifest"], want);
    assert_eq!(j["terms"][0]["prefix_bytes"], 2035);
    assert_eq!(j["terms"][2]["prefix_bytes"], 2878);
    assert_eq!(r.header("etag"), etag);

    // Errors, each as JSON.
    assert_json_error(
        &get(&root, "/api/archives/nope", &[]).await,
        StatusCode::NOT_FOUND,
        &root,
    );
    assert_json_error(
        &get(&root, "/api/archives/junk", &[]).await,
        StatusCode::UNPROCESSABLE_ENTITY,
        &root,
    );
    assert_json_error(
        &get(&root, "/api/archives/half", &[]).await,
        StatusCode::SERVICE_UNAVAILABLE,
        &root,
    );
    assert_json_error(
        &get(&root, "/no/such/route", &[]).await,
        StatusCode::NOT_FOUND,
        &root,
    );
    let post = Request::post("/api/archives").body(Body::empty()).unwrap();
    assert_json_error(
        &call(&root, post).await,
        StatusCode::METHOD_NOT_ALLOWED,
        &root,
    );
    assert_json_error(
        &get(&root, "/archives/tetra.bin", &[]).await,
        StatusCode::NOT_FOUND,
        &root,
    );
    // A missing folder is refused at start, naming it.
    let e = lfm::serve::app(&root.join("missing")).err().unwrap();
    assert!(e.to_string().contains("missing"), "{e}");
}

#[tokio::test]
async fn raw_file_head_and_validators() {
    let (_d, root) = folder();
    let bytes = fixture(FIXTURE);
    let r = get(&root, "/archives/tetra.lfm", &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body, bytes);
    assert_eq!(r.header("content-length"), "2878");
    assert_eq!(r.header("accept-ranges"), "bytes");
    assert_eq!(r.header("content-type"), lfm::serve::ARCHIVE_TYPE);
    let etag = r.header("etag").to_string();
    let modified = r.header("last-modified").to_string();
    assert!(!modified.is_empty());

    let head = Request::head("/archives/tetra.lfm")
        .body(Body::empty())
        .unwrap();
    let h = call(&root, head).await;
    assert_eq!(h.status, StatusCode::OK);
    assert!(h.body.is_empty());
    assert_eq!(h.header("content-length"), "2878");
    assert_eq!(h.header("etag"), etag);

    // If-None-Match: a match (or *) is 304 with the validators; another tag is 200.
    for tag in [etag.as_str(), "*", &format!("\"x\", {etag}")] {
        let r = get(&root, "/archives/tetra.lfm", &[("if-none-match", tag)]).await;
        assert_eq!(r.status, StatusCode::NOT_MODIFIED, "{tag}");
        assert!(r.body.is_empty());
        assert_eq!(r.header("etag"), etag);
        // A length on a 304 would be the archive's (RFC 9110 §8.6), not 0.
        assert!(!r.headers.contains_key("content-length"), "{tag}");
    }
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[("if-none-match", "\"other\"")],
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);
    // If-Modified-Since at the file's time: 304; long ago: 200.
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[("if-modified-since", &modified)],
    )
    .await;
    assert_eq!(r.status, StatusCode::NOT_MODIFIED);
    let old = "Sun, 06 Nov 1994 08:49:37 GMT";
    let r = get(&root, "/archives/tetra.lfm", &[("if-modified-since", old)]).await;
    assert_eq!(r.status, StatusCode::OK);
    // If-None-Match wins over If-Modified-Since (RFC 9110 §13.2.2).
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[
            ("if-none-match", "\"other\""),
            ("if-modified-since", &modified),
        ],
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);

    // If-Range: the current tag gets the range, a stale one the whole file.
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[("range", "bytes=0-9"), ("if-range", &etag)],
    )
    .await;
    assert_eq!(r.status, StatusCode::PARTIAL_CONTENT);
    assert_eq!(r.body, &bytes[..10]);
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[("range", "bytes=0-9"), ("if-range", "\"stale\"")],
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body, bytes);
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[("range", "bytes=0-9"), ("if-range", old)],
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);
}

#[tokio::test]
async fn byte_range_edge_cases() {
    let (_d, root) = folder();
    let bytes = fixture(FIXTURE);
    let n = bytes.len();
    let range = |spec: &'static str| {
        let root = root.clone();
        async move { get(&root, "/archives/tetra.lfm", &[("range", spec)]).await }
    };
    // (spec, first byte, last byte) of a single satisfiable range.
    let cases: [(&str, usize, usize); 6] = [
        ("bytes=0-99", 0, 99),
        ("bytes=2800-", 2800, n - 1),
        ("bytes=-100", n - 100, n - 1),
        ("bytes=-99999", 0, n - 1),
        ("bytes=2870-9999", 2870, n - 1),
        ("bytes=5-5", 5, 5),
    ];
    for (spec, a, b) in cases {
        let r = range(spec).await;
        assert_eq!(r.status, StatusCode::PARTIAL_CONTENT, "{spec}");
        assert_eq!(r.body, &bytes[a..=b], "{spec}");
        assert_eq!(
            r.header("content-range"),
            format!("bytes {a}-{b}/{n}"),
            "{spec}"
        );
        assert_eq!(r.header("content-length"), (b - a + 1).to_string());
    }
    // Unsatisfiable or malformed: 416 with the length.
    for spec in [
        "bytes=5000-",
        "bytes=2878-",
        "bytes=10-5",
        "bytes=abc",
        "bytes=-0",
        "bytes=0-1,1-2",
    ] {
        let r = range(spec).await;
        assert_eq!(r.status, StatusCode::RANGE_NOT_SATISFIABLE, "{spec}");
        assert_eq!(r.header("content-range"), format!("bytes */{n}"), "{spec}");
    }
    // Another unit is ignored.
    let r = range("items=0-1").await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body.len(), n);
    // Multiple ranges: multipart/byteranges with both parts.
    let r = range("bytes=0-9,100-109").await;
    assert_eq!(r.status, StatusCode::PARTIAL_CONTENT);
    let ct = r.header("content-type").to_string();
    let boundary = ct
        .strip_prefix("multipart/byteranges; boundary=")
        .unwrap()
        .to_string();
    assert_eq!(r.header("content-length"), r.body.len().to_string());
    let parts = split_multipart(&r.body, &boundary);
    assert_eq!(parts.len(), 2);
    assert_eq!(parts[0].0, format!("bytes 0-9/{n}"));
    assert_eq!(parts[0].1, &bytes[0..10]);
    assert_eq!(parts[1].0, format!("bytes 100-109/{n}"));
    assert_eq!(parts[1].1, &bytes[100..110]);
    // Too many ranges: the whole file.
    let many = (0..20)
        .map(|i| format!("{}-{}", i * 10, i * 10 + 1))
        .collect::<Vec<_>>()
        .join(",");
    let r = get(
        &root,
        "/archives/tetra.lfm",
        &[("range", &format!("bytes={many}"))],
    )
    .await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body, bytes);
}

/// (Content-Range, bytes) of each part.
fn split_multipart(body: &[u8], boundary: &str) -> Vec<(String, Vec<u8>)> {
    let delim = format!("\r\n--{boundary}");
    let text = body;
    let mut out = Vec::new();
    let mut pos = 0;
    let find = |hay: &[u8], needle: &[u8], from: usize| {
        hay[from..]
            .windows(needle.len())
            .position(|w| w == needle)
            .map(|p| p + from)
    };
    while let Some(start) = find(text, delim.as_bytes(), pos) {
        let after = start + delim.len();
        if text[after..].starts_with(b"--") {
            break;
        }
        let head_end = find(text, b"\r\n\r\n", after).unwrap();
        let head = String::from_utf8_lossy(&text[after..head_end]).to_string();
        let cr = head
            .lines()
            .find_map(|l| l.strip_prefix("Content-Range: "))
            .unwrap()
            .to_string();
        let data_start = head_end + 4;
        let next = find(text, delim.as_bytes(), data_start).unwrap();
        out.push((cr, text[data_start..next].to_vec()));
        pos = next;
    }
    out
}

#[cfg(unix)]
#[tokio::test]
async fn only_archives_inside_the_folder_are_served() {
    let (d, root) = folder();
    // An archive outside the folder, and links to it and to one inside.
    let outside = d.path().join("secret.lfm");
    std::fs::write(&outside, fixture(FIXTURE_2)).unwrap();
    std::os::unix::fs::symlink(&outside, root.join("escape.lfm")).unwrap();
    std::os::unix::fs::symlink(root.join("tetra.lfm"), root.join("alias.lfm")).unwrap();
    std::os::unix::fs::symlink(d.path(), root.join("up")).unwrap();

    for uri in [
        "/archives/..%2Fsecret.lfm",
        "/archives/%2E%2E%2Fsecret.lfm",
        "/archives/%2Fetc%2Fpasswd.lfm",
        "/archives/up%2Fsecret.lfm",
        "/archives/..%5Csecret.lfm",
        "/api/archives/..%2Fsecret",
        "/api/archives/%2E%2E",
        "/api/archives/.lfm-tmp-x",
        "/api/archives/..%2Fsecret/stream",
    ] {
        assert_json_error(&get(&root, uri, &[]).await, StatusCode::BAD_REQUEST, &root);
    }
    // Dot segments never match a route; symlinks that leave the folder are not found.
    for uri in [
        "/archives/../secret.lfm",
        "/api/archives/../../secret",
        "/archives/escape.lfm",
        "/api/archives/escape",
        "/archives//etc/passwd",
    ] {
        let r = get(&root, uri, &[]).await;
        assert_json_error(&r, StatusCode::NOT_FOUND, &root);
    }
    // A link that stays inside is an ordinary archive.
    let r = get(&root, "/archives/alias.lfm", &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body, fixture(FIXTURE));
    let j = get(&root, "/api/archives", &[]).await.json();
    let names: Vec<&str> = j["archives"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["alias", "tetra"]);
}

#[tokio::test]
async fn replaced_archives_are_picked_up_without_restart() {
    let (d, root) = folder();
    let app = lfm::serve::app(&root).unwrap();
    let fetch = |app: lfm::serve::App| async move {
        let res = app
            .oneshot(
                Request::get("/archives/tetra.lfm")
                    .body(Body::empty())
                    .unwrap(),
            )
            .await
            .unwrap();
        let tag = res.headers()["etag"].to_str().unwrap().to_string();
        let body = axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap();
        (tag, body.to_vec())
    };
    let (tag1, body1) = fetch(app.clone()).await;
    assert_eq!(body1, fixture(FIXTURE));
    // Replace it the way the encoder does: write elsewhere, rename over.
    let tmp = d.path().join("new.lfm");
    std::fs::write(&tmp, fixture(FIXTURE_2)).unwrap();
    std::fs::rename(&tmp, root.join("tetra.lfm")).unwrap();
    let (tag2, body2) = fetch(app.clone()).await;
    assert_eq!(body2, fixture(FIXTURE_2));
    assert_ne!(tag1, tag2);
    // A new archive appears in the listing of the same router.
    std::fs::write(root.join("second.lfm"), fixture(FIXTURE)).unwrap();
    let res = app
        .oneshot(Request::get("/api/archives").body(Body::empty()).unwrap())
        .await
        .unwrap();
    let j: serde_json::Value = serde_json::from_slice(
        &axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap(),
    )
    .unwrap();
    assert_eq!(j["archives"].as_array().unwrap().len(), 2);
}

#[tokio::test]
async fn stream_route_sends_a_valid_prefix() {
    let (_d, root) = folder();
    let bytes = fixture(FIXTURE);
    for (q, end, terms) in [
        ("?terms=1", 2035, 1),
        ("?terms=2", 2647, 2),
        ("", 2878, 3),
        ("?terms=99", 2878, 3),
        ("?terms=0", 964, 0),
    ] {
        let r = get(&root, &format!("/api/archives/tetra/stream{q}"), &[]).await;
        assert_eq!(r.status, StatusCode::OK, "{q}");
        assert_eq!(r.body, &bytes[..end], "{q}");
        assert_eq!(r.header("x-lfm-terms"), terms.to_string());
        let (asm, status) = archive::read_bytes(&r.body, None);
        assert_eq!(status.complete_terms, terms, "{q}");
        assert!(asm.header().copied().is_some());
    }
    for q in ["?terms=abc", "?rate=10", "?terms=-1"] {
        assert_json_error(
            &get(&root, &format!("/api/archives/tetra/stream{q}"), &[]).await,
            StatusCode::BAD_REQUEST,
            &root,
        );
    }
    assert_json_error(
        &get(&root, "/api/archives/nope/stream", &[]).await,
        StatusCode::NOT_FOUND,
        &root,
    );
}

/// Starts the server on port 0 in a thread of its own; returns the base URL
/// and a sender that stops it.
pub fn spawn_server(root: &Path) -> (String, tokio::sync::oneshot::Sender<()>) {
    spawn_server_with(lfm::serve::Config {
        dir: root.to_path_buf(),
        addr: "127.0.0.1:0".into(),
        ..Default::default()
    })
}

fn spawn_server_with(config: lfm::serve::Config) -> (String, tokio::sync::oneshot::Sender<()>) {
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let (url_tx, url_rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
            .unwrap();
        rt.block_on(async move {
            let l = tokio::net::TcpListener::bind(&config.addr).await.unwrap();
            url_tx
                .send(format!("http://{}", l.local_addr().unwrap()))
                .unwrap();
            lfm::serve::serve(l, &config, async {
                let _ = rx.await;
            })
            .await
            .unwrap();
        });
    });
    (url_rx.recv().unwrap(), tx)
}

#[test]
fn throttled_stream_decodes_term_one_before_term_two_arrives() {
    use std::io::Read;
    let (_d, root) = folder();
    let (base, stop) = spawn_server(&root);
    let url = format!("{base}/api/archives/tetra/stream?rate=1024");
    let started = std::time::Instant::now();
    let resp = ureq::get(&url).call().unwrap();
    assert_eq!(resp.status(), 200);
    let mut body = resp.into_body().into_reader();
    let mut dec = archive::Decoder::new();
    let mut asm = archive::Assembler::default();
    let mut received = 0usize;
    let mut at_term = Vec::new();
    let mut buf = [0u8; 256];
    loop {
        let n = body.read(&mut buf).unwrap();
        if n == 0 {
            break;
        }
        received += n;
        dec.push(&buf[..n]);
        while let Some(ev) = dec.next_event().unwrap() {
            let term = matches!(ev, archive::Event::Term(_));
            asm.apply(ev).unwrap();
            if term && asm.complete_terms() > at_term.len() {
                at_term.push(received);
            }
        }
    }
    let elapsed = started.elapsed().as_secs_f64();
    assert_eq!(received, 2878);
    assert_eq!(at_term.len(), 3, "{at_term:?}");
    // Term 1 was whole when the bytes through its last chunk (2035) had
    // come, before the end of term 2's bytes (2647) was sent.
    assert!(at_term[0] < 2647, "term 1 decoded at {} bytes", at_term[0]);
    // At 1 KiB/s the 2878 bytes take well over a second (the first piece
    // leaves at once).
    assert!(elapsed > 1.2, "unthrottled: {elapsed} s");
    let _ = stop.send(());
}

/// A small simulated capture and its 3-term archive (a few tens of KiB,
/// larger than the reader's 16 KiB head read).
fn encoded_capture(dir: &Path) -> (PathBuf, PathBuf) {
    let cap_dir = util::simulate_into(
        dir,
        &util::torus_scene(r#""diffuse", "glossy""#, 48, 48, 14, 2),
    );
    let cap = lfm::capture::Capture::open(&cap_dir).unwrap();
    let opts = lfm::encode::Options {
        terms: lfm::encode::TermOptions::with_k(3),
        ..Default::default()
    };
    let enc = lfm::encode::encode(&cap, &opts).unwrap();
    let served = dir.join("served");
    std::fs::create_dir_all(&served).unwrap();
    let path = served.join("torus.lfm");
    archive::write(&path, &enc.model, &Default::default()).unwrap();
    (cap_dir, path)
}

#[test]
fn range_reader_fetches_only_what_the_terms_need() {
    let d = util::tmp();
    let (_, path) = encoded_capture(d.path());
    let root = path.parent().unwrap();
    let (base, stop) = spawn_server(root);
    let url = format!("{base}/archives/torus.lfm");
    let bytes = std::fs::read(&path).unwrap();
    let ins = archive::inspect_bytes(&bytes, true).unwrap();
    let term1_end = ins.terms[0].cumulative as usize;
    assert!(
        term1_end > archive::format::PREFETCH && bytes.len() > term1_end,
        "the archive should be larger than the head read"
    );
    let (local, _) = archive::read_bytes(&bytes, None);
    let (asm, status, fetched) = remote::read_url(&url, None).unwrap();
    assert_eq!(status.complete_terms, 3);
    assert_eq!(fetched as usize, bytes.len());
    assert_eq!(asm.into_model(), local.into_model());
    // One term: exactly the bytes through term 1's last chunk.
    let (asm1, status1, fetched1) = remote::read_url(&url, Some(1)).unwrap();
    assert_eq!(status1.complete_terms, 1);
    assert_eq!(fetched1 as usize, term1_end);
    let (want, _) = archive::read_bytes(&bytes, Some(1));
    assert_eq!(asm1.into_model(), want.into_model());
    // Inspect reads the head only.
    let ins_remote = remote::inspect_url(&url, false).unwrap();
    assert_eq!(ins_remote.bytes_present as usize, bytes.len());
    assert_eq!(ins_remote.complete_terms, 3);
    assert_eq!(ins_remote.chunks, ins.chunks);
    assert_eq!(remote::fetch_url(&url).unwrap(), bytes);
    // Errors name the URL and the status.
    let e = remote::read_url(&format!("{base}/archives/nope.lfm"), None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nope.lfm") && e.contains("404"), "{e}");
    let e = remote::read_url("http://127.0.0.1:9/x.lfm", None)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("127.0.0.1:9"), "{e}");
    let _ = stop.send(());
}

/// nginx on 127.0.0.1 with a temporary config; killed on drop.
pub(crate) struct Nginx {
    child: std::process::Child,
    pub(crate) port: u16,
}

impl Drop for Nginx {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

pub(crate) fn start_nginx(root: &Path, work: &Path) -> Option<Nginx> {
    let bin = ["/usr/sbin/nginx", "/usr/bin/nginx"]
        .into_iter()
        .find(|p| Path::new(p).exists());
    let Some(bin) = bin else {
        assert!(
            std::env::var_os("LFM_REQUIRE_NGINX").is_none(),
            "LFM_REQUIRE_NGINX is set but nginx is not installed"
        );
        eprintln!("note: nginx not installed; the static-hosting test is skipped");
        return None;
    };
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let w = work.display();
    // One process as the invoking user: no worker needs to read our files
    // under another uid, and nothing is written outside `work`.
    let conf = format!(
        r#"daemon off;
master_process off;
worker_processes 1;
pid {w}/nginx.pid;
error_log {w}/error.log;
events {{ worker_connections 64; }}
http {{
  access_log off;
  client_body_temp_path {w}/body;
  proxy_temp_path {w}/proxy;
  fastcgi_temp_path {w}/fastcgi;
  uwsgi_temp_path {w}/uwsgi;
  scgi_temp_path {w}/scgi;
  types {{ application/vnd.lfm lfm; text/html html; text/javascript js mjs; text/plain txt; }}
  server {{
    listen 127.0.0.1:{port};
    root {root};
    location /archives/ {{ alias {root}/; }}
  }}
}}
"#,
        root = root.display()
    );
    std::fs::write(work.join("nginx.conf"), conf).unwrap();
    let child = std::process::Command::new(bin)
        .arg("-p")
        .arg(work)
        .arg("-e")
        .arg(work.join("error.log"))
        .arg("-c")
        .arg(work.join("nginx.conf"))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let ng = Nginx { child, port };
    for _ in 0..100 {
        if std::net::TcpStream::connect(("127.0.0.1", port)).is_ok() {
            return Some(ng);
        }
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    panic!(
        "nginx did not start: {}",
        std::fs::read_to_string(work.join("error.log")).unwrap_or_default()
    );
}

#[test]
fn static_hosting_by_nginx_serves_the_same_archive() {
    let d = util::tmp();
    let (cap, path) = encoded_capture(d.path());
    let root = path.parent().unwrap();
    let work = d.path().join("nginx");
    std::fs::create_dir(&work).unwrap();
    let Some(ng) = start_nginx(root, &work) else {
        return;
    };
    let url = format!("http://127.0.0.1:{}/archives/torus.lfm", ng.port);
    let bytes = std::fs::read(&path).unwrap();
    let ins = archive::inspect_bytes(&bytes, true).unwrap();
    // By ranges, the same bytes as from disk.
    let (_, status1, fetched1) = remote::read_url(&url, Some(1)).unwrap();
    assert_eq!(status1.complete_terms, 1);
    assert_eq!(fetched1, ins.terms[0].cumulative);
    // The CLI end to end: eval over HTTP equals eval of the file.
    let lfm = |args: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_lfm"))
            .args(args)
            .output()
            .unwrap();
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        o
    };
    let (c, p) = (cap.to_str().unwrap(), path.to_str().unwrap());
    let remote_eval: serde_json::Value =
        serde_json::from_slice(&lfm(&["eval", &url, c, "--json", "--terms", "2"]).stdout).unwrap();
    let local_eval: serde_json::Value =
        serde_json::from_slice(&lfm(&["eval", p, c, "--json", "--terms", "2"]).stdout).unwrap();
    assert_eq!(remote_eval["terms"], local_eval["terms"]);
    let o = lfm(&["eval", &url, c, "--terms", "1"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!("fetched {} bytes", ins.terms[0].cumulative)),
        "{err}"
    );
    let o = lfm(&["validate", &url]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("valid"));
    let o = lfm(&["inspect", &url, "--json"]);
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["bytes_present"].as_u64(), Some(bytes.len() as u64));
}

/// Server-side connections on `port` from the clients at `peers` (their
/// local ports) that are open (ESTABLISHED) or that the peer closed but the
/// server still holds (CLOSE_WAIT: the leak a forgotten connection shows
/// as), from /proc/net/tcp. The file is read in pieces while other tests
/// open and close sockets, so a socket can be listed twice (20 streams
/// read as 21-23 about one run in four): each connection counts once.
#[cfg(target_os = "linux")]
fn server_connections(port: u16, peers: &[u16]) -> usize {
    let port_of = |addr: &str| u16::from_str_radix(addr.rsplit(':').next().unwrap(), 16).ok();
    let tcp = std::fs::read_to_string("/proc/net/tcp").unwrap();
    tcp.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let ours = port_of(f[1]) == Some(port)
                && port_of(f[2]).is_some_and(|p| peers.contains(&p))
                && (f[3] == "01" || f[3] == "08");
            ours.then(|| (f[1].to_string(), f[2].to_string()))
        })
        .collect::<std::collections::HashSet<_>>()
        .len()
}

#[cfg(target_os = "linux")]
#[test]
fn disconnected_and_stalled_clients_free_their_resources() {
    use std::io::{Read, Write};
    use std::time::{Duration, Instant};
    let (_d, root) = folder();
    // Longer than the 1 s between a 1 KiB/s stream's pieces: at 600 ms the
    // streams below were cut as stalled before the count when connecting
    // twenty took that long (a loaded machine).
    let (base, stop) = spawn_server_with(lfm::serve::Config {
        dir: root.clone(),
        addr: "127.0.0.1:0".into(),
        stall_timeout: Duration::from_millis(1500),
        ..Default::default()
    });
    let addr = base.trim_start_matches("http://").to_string();
    let port: u16 = addr.rsplit(':').next().unwrap().parse().unwrap();
    let held = |peers: &[u16]| server_connections(port, peers);
    // Until the count is `want` or 10 s pass (a read can also miss a socket
    // the table moved, so one read is not the answer).
    let settle = |peers: &[u16], want: usize| {
        let t = Instant::now();
        while held(peers) != want && t.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(50));
        }
        held(peers)
    };
    let request = "GET /api/archives/tetra/stream?rate=1024 HTTP/1.1\r\nHost: x\r\n\r\n";
    // Twenty throttled streams, each read a little, then dropped mid-stream:
    // the server holds a socket and a file per stream while they last, and
    // frees both when the client goes.
    let mut clients = Vec::new();
    for _ in 0..20 {
        let mut c = std::net::TcpStream::connect(&addr).unwrap();
        c.write_all(request.as_bytes()).unwrap();
        let mut buf = [0u8; 512];
        assert!(c.read(&mut buf).unwrap() > 0);
        clients.push(c);
    }
    let peers: Vec<u16> = clients
        .iter()
        .map(|c: &std::net::TcpStream| c.local_addr().unwrap().port())
        .collect();
    let during = settle(&peers, 20);
    assert_eq!(during, 20);
    drop(clients);
    let after = settle(&peers, 0);
    assert_eq!(after, 0, "{after} of 20 dropped streams still held");
    // A client that connects and never sends a request is closed by the
    // stall timer.
    let mut idle = std::net::TcpStream::connect(&addr).unwrap();
    idle.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
    let t = Instant::now();
    let mut buf = [0u8; 64];
    let n = idle.read(&mut buf).unwrap_or(0);
    assert_eq!(n, 0, "the server should close an idle connection");
    assert!(t.elapsed() < Duration::from_secs(4));
    // (A response whose client stops reading is the write side of the same
    // timer: tested in src/serve/conn.rs, where the socket can be filled.)
    let _ = stop.send(());
}

mod range_plan {
    //! `ranges::plan` against RFC 9110 §14.1.2 written out independently,
    //! for single ranges of every form on files of every small length.
    use axum::http::{HeaderMap, HeaderValue};
    use lfm::serve::ranges::{Plan, plan};
    use proptest::prelude::*;

    /// (first, last) of the bytes a single range selects, or None when
    /// unsatisfiable.
    fn expected(first: Option<u64>, last: Option<u64>, len: u64) -> Option<(u64, u64)> {
        match (first, last) {
            // a-b and a-: satisfiable when a < len and a <= b; b clamps to the end.
            (Some(a), Some(b)) if a <= b && a < len => Some((a, b.min(len - 1))),
            (Some(a), None) if a < len => Some((a, len - 1)),
            // -n: the last n bytes, all of them when n >= len; n = 0 selects nothing.
            (None, Some(n)) if n > 0 && len > 0 => Some((len.saturating_sub(n), len - 1)),
            _ => None,
        }
    }

    proptest! {
        #[test]
        fn single_ranges_follow_the_rfc(
            len in 1u64..5000,
            first in proptest::option::of(0u64..6000),
            last in proptest::option::of(0u64..6000),
        ) {
            prop_assume!(first.is_some() || last.is_some());
            let spec = format!(
                "bytes={}-{}",
                first.map(|x| x.to_string()).unwrap_or_default(),
                last.map(|x| x.to_string()).unwrap_or_default()
            );
            let mut h = HeaderMap::new();
            h.insert("range", HeaderValue::from_str(&spec).unwrap());
            let etag: headers::ETag = "\"t\"".parse().unwrap();
            let got = plan(&h, &etag, std::time::SystemTime::UNIX_EPOCH, len);
            let want = match expected(first, last, len) {
                Some((a, b)) => Plan::Partial(a..=b),
                None => Plan::Unsatisfiable,
            };
            prop_assert_eq!(got, want, "{} on {} bytes", spec, len);
        }
    }
}

/// Python's `http.server` ignores `Range` and answers 200 with the whole
/// file: the reader must still decode exactly the terms asked for.
#[test]
fn range_reader_copes_with_a_server_that_ignores_ranges() {
    let Some(python) = ["/usr/bin/python3", "/usr/local/bin/python3"]
        .into_iter()
        .find(|p| Path::new(p).exists())
        .map(str::to_string)
        .or_else(|| {
            std::process::Command::new("python3")
                .arg("--version")
                .output()
                .ok()
                .filter(|o| o.status.success())
                .map(|_| "python3".to_string())
        })
    else {
        // CI sets LFM_REQUIRE_PYTHON (and installs python3) so that this
        // test cannot pass there by skipping.
        assert!(
            std::env::var_os("LFM_REQUIRE_PYTHON").is_none(),
            "LFM_REQUIRE_PYTHON is set but python3 is not installed"
        );
        eprintln!("note: python3 not found; the no-range server test is skipped");
        return;
    };
    let d = util::tmp();
    let (_, path) = encoded_capture(d.path());
    let root = path.parent().unwrap();
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = std::process::Command::new(python)
        .args([
            "-m",
            "http.server",
            "--bind",
            "127.0.0.1",
            &port.to_string(),
        ])
        .current_dir(root)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    struct Kill(std::process::Child);
    impl Drop for Kill {
        fn drop(&mut self) {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
    let _guard = Kill(child);
    let url = format!("http://127.0.0.1:{port}/torus.lfm");
    let ready = (0..100).any(|_| {
        std::thread::sleep(std::time::Duration::from_millis(50));
        ureq::get(&url).call().is_ok()
    });
    assert!(ready, "python http.server did not start");
    let bytes = std::fs::read(&path).unwrap();
    for k in [Some(1), None] {
        let (asm, status, fetched) = remote::read_url(&url, k).unwrap();
        let (want, want_status) = archive::read_bytes(&bytes, k);
        assert_eq!(status.complete_terms, want_status.complete_terms);
        assert_eq!(asm.into_model(), want.into_model());
        assert!(fetched as usize >= want_status.prefix_bytes as usize);
    }
    let ins = remote::inspect_url(&url, false).unwrap();
    assert_eq!(ins.bytes_present as usize, bytes.len());
    assert_eq!(remote::fetch_url(&url).unwrap(), bytes);
}

/// The binary as deployed: two event loops on one socket. Connections are
/// answered alike whichever loop accepted them, from one router (one
/// counter of request ids: none repeats), and SIGTERM stops both loops:
/// the process exits cleanly once the grace period has cut off a stream.
#[test]
fn lfm_serve_runs_one_loop_per_worker_and_stops_them_all_on_sigterm() {
    use std::io::{BufRead, Read, Write};
    let (_d, root) = folder();
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_lfm-serve"))
        .arg(&root)
        .args([
            "--addr",
            "127.0.0.1:0",
            "--workers",
            "2",
            "--shutdown-grace",
            "1",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    let base = line
        .trim()
        .rsplit(' ')
        .next()
        .unwrap()
        .trim_end_matches('/')
        .to_string();
    let want = fixture(FIXTURE);
    // Sixteen connections, each asking twice (keep-alive): every answer is
    // the archive's bytes, and no two responses share an id.
    let addr = base.trim_start_matches("http://").to_string();
    let mut ids = std::collections::HashSet::new();
    for c in 0..16u64 {
        let mut s = std::net::TcpStream::connect(&addr).unwrap();
        for r in 0..2u64 {
            let (a, b) = (c * 7 + r, c * 7 + r + 40);
            write!(
                s,
                "GET /archives/tetra.lfm HTTP/1.1\r\nhost: x\r\nrange: bytes={a}-{b}\r\n\r\n"
            )
            .unwrap();
            let mut head = Vec::new();
            while !head.ends_with(b"\r\n\r\n") {
                let mut byte = [0u8];
                s.read_exact(&mut byte).unwrap();
                head.push(byte[0]);
            }
            let head = String::from_utf8(head).unwrap();
            assert!(head.starts_with("HTTP/1.1 206"), "{head}");
            let id = head
                .lines()
                .find_map(|l| l.strip_prefix("x-request-id: "))
                .unwrap()
                .to_string();
            assert!(ids.insert(id), "an id came twice: {head}");
            let mut body = vec![0u8; 41];
            s.read_exact(&mut body).unwrap();
            assert_eq!(body, want[a as usize..=b as usize]);
        }
    }
    // A stream at 1 KiB/s (about three seconds for the fixture), then SIGTERM.
    let mut slow = std::net::TcpStream::connect(&addr).unwrap();
    write!(
        slow,
        "GET /api/archives/tetra/stream?rate=1024 HTTP/1.1\r\nhost: x\r\n\r\n"
    )
    .unwrap();
    let mut first = [0u8; 64];
    assert!(slow.read(&mut first).unwrap() > 0);
    let killed = std::time::Instant::now();
    let ok = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(ok.success());
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            killed.elapsed() < std::time::Duration::from_secs(20),
            "lfm-serve still running 20 s after SIGTERM"
        );
        std::thread::sleep(std::time::Duration::from_millis(50));
    };
    assert!(status.success(), "{status}");
    assert!(killed.elapsed() >= std::time::Duration::from_millis(900));
    // New connections are refused once it has gone.
    assert!(std::net::TcpStream::connect(&addr).is_err());
}

/// The poster in an archive's manifest: its own route (the image file,
/// typed), named in the list, and the page for that archive carries the Open
/// Graph tags a link preview reads; an archive without one has none of it.
#[tokio::test]
async fn the_poster_is_served_listed_and_named_for_link_previews() {
    let (_d, root) = folder();
    std::fs::write(
        root.join("posted.lfm"),
        fixture("format-spec/fixtures/tetra-edge-v2.1-poster.lfm"),
    )
    .unwrap();
    let (a, _) = lfm::archive::read_bytes(
        &fixture("format-spec/fixtures/tetra-edge-v2.1-poster.lfm"),
        None,
    );
    let want = a.manifest().unwrap().poster.clone().unwrap();
    let r = get(&root, &lfm::routes::poster("posted"), &[]).await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.header("content-type"), "image/png");
    assert_eq!(r.body, want.bytes().unwrap());
    assert!(!r.header("etag").is_empty());
    assert_json_error(
        &get(&root, &lfm::routes::poster("tetra"), &[]).await,
        StatusCode::NOT_FOUND,
        &root,
    );
    let list = get(&root, lfm::routes::LIST, &[]).await.json();
    let entry = |name: &str| {
        list["archives"]
            .as_array()
            .unwrap()
            .iter()
            .find(|a| a["name"] == name)
            .unwrap()
            .clone()
    };
    assert_eq!(entry("posted")["poster"], lfm::routes::poster("posted"));
    assert_eq!(entry("tetra")["poster"], serde_json::Value::Null);
    let page = get(&root, "/?archive=posted", &[("host", "lfm.example:8080")]).await;
    let html = String::from_utf8(page.body.clone()).unwrap();
    assert!(page.header("content-type").starts_with("text/html"));
    assert!(
        html.contains(r#"<meta property="og:image" content="http://lfm.example:8080/api/archives/posted/poster">"#),
        "{html}"
    );
    assert!(html.contains(r#"<meta property="og:image:width" content="1">"#));
    // Behind a TLS proxy, and with a host that tries to break out of the attribute.
    let page = get(
        &root,
        "/?archive=posted",
        &[("host", "a\"b"), ("x-forwarded-proto", "https")],
    )
    .await;
    let html = String::from_utf8(page.body).unwrap();
    assert!(
        html.contains(r#"content="https://a&quot;b/api/archives/posted/poster""#),
        "{html}"
    );
    for uri in ["/?archive=tetra", "/?archive=missing", "/"] {
        let html = String::from_utf8(get(&root, uri, &[]).await.body).unwrap();
        assert!(!html.contains("og:image"), "{uri}");
        assert!(html.contains("<canvas id=\"canvas\">"), "{uri}");
    }
}
