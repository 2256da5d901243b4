//! The progressive loader: a file, an HTTP host by ranges and a source that
//! fails mid-way all deliver the same events as the whole-buffer decoder,
//! term by term, fetching only what the asked-for terms need; failures are
//! resumed from the first byte not received, and a corrupt chunk ends the
//! load after the terms before it.

use lfm::archive::{self, Assembler};
use lfm::client::ClientError;
use lfm::client::loader::{self, FileSource, LoadStatus, Progress, RETRIES, Source};
use std::path::Path;

fn fixture(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("format-spec/fixtures")
        .join(name)
}

/// Drains a loader into an assembler: (assembler, terms completed in order,
/// resumes, the last message).
fn collect(
    rx: std::sync::mpsc::Receiver<Progress>,
) -> (Assembler, Vec<(usize, u64)>, usize, Progress) {
    let mut a = Assembler::default();
    let (mut terms, mut resumes) = (Vec::new(), 0);
    for p in rx.iter() {
        match p {
            Progress::Event(ev) => a.apply(ev).unwrap(),
            Progress::TermComplete { k, bytes } => {
                assert_eq!(
                    a.complete_terms(),
                    k,
                    "TermComplete after the assembler saw term {k}"
                );
                terms.push((k, bytes));
            }
            Progress::Status(LoadStatus::Resumed { .. }) => resumes += 1,
            last @ (Progress::Status(LoadStatus::Done { .. })
            | Progress::Status(LoadStatus::Failed(_))) => {
                return (a, terms, resumes, last);
            }
        }
    }
    panic!("the loader ended without Done or Failed");
}

#[test]
fn a_file_loads_term_by_term_to_the_same_model() {
    let path = fixture("strip-pages-v1.1.lfm");
    let bytes = std::fs::read(&path).unwrap();
    let (a, terms, resumes, last) = collect(loader::spawn(FileSource::open(&path).unwrap(), None));
    assert!(
        matches!(last, Progress::Status(LoadStatus::Done { bytes: b }) if b == bytes.len() as u64),
        "{last:?}"
    );
    assert_eq!(resumes, 0);
    assert_eq!(terms.iter().map(|t| t.0).collect::<Vec<_>>(), vec![1, 2]);
    assert!(terms[0].1 < terms[1].1);
    let (want, _) = archive::read_bytes(&bytes, None);
    assert!(a.into_model() == want.into_model());
}

/// lfm-serve on a folder holding the strip fixture as `strip.lfm`: the
/// folder (kept alive), the bytes, the base URL and the stop sender.
fn serve_strip() -> (
    tempfile::TempDir,
    Vec<u8>,
    String,
    tokio::sync::oneshot::Sender<()>,
) {
    let dir = tempfile::tempdir().unwrap();
    let bytes = std::fs::read(fixture("strip-pages-v1.1.lfm")).unwrap();
    std::fs::write(dir.path().join("strip.lfm"), &bytes).unwrap();
    let (base, stop) = crate::serve::spawn_server(dir.path());
    (dir, bytes, base, stop)
}

#[test]
fn over_http_only_the_asked_for_terms_are_fetched() {
    let (_dir, bytes, base, stop) = serve_strip();
    let url = format!("{base}/archives/strip.lfm");
    let (a, terms, _, last) = collect(loader::spawn(
        lfm::client::http::Remote::new(&url).unwrap(),
        Some(1),
    ));
    let Progress::Status(LoadStatus::Done { bytes: fetched }) = last else {
        panic!("{last:?}")
    };
    let (full, _) = archive::read_bytes(&bytes, None);
    let term1_end = archive::format::prefix_end(full.header().unwrap(), full.toc(), Some(1));
    // The head (one 16 KiB read), then one range through term 1's last chunk.
    assert_eq!(fetched, term1_end.max(16 * 1024));
    assert!(fetched < bytes.len() as u64);
    assert_eq!(terms, vec![(1, fetched)]);
    let (want, _) = archive::read_bytes(&bytes, Some(1));
    assert!(a.into_model() == want.into_model());
    let _ = stop.send(());
}

/// An archive in memory whose reads fail, `failures_left` times, when they
/// reach past `at`: a connection that drops mid-transfer. It records the
/// ranges asked for.
struct Flaky {
    bytes: Vec<u8>,
    at: u64,
    failures_left: u32,
    asked: std::sync::Arc<std::sync::Mutex<Vec<(u64, u64)>>>,
}

impl Flaky {
    fn new(bytes: &[u8], at: u64, failures_left: u32) -> Flaky {
        Flaky {
            bytes: bytes.to_vec(),
            at,
            failures_left,
            asked: Default::default(),
        }
    }
}

impl Source for Flaky {
    fn read_at(&mut self, offset: u64, len: u64) -> lfm::client::Result<Vec<u8>> {
        self.asked.lock().unwrap().push((offset, len));
        let end = (offset + len).min(self.bytes.len() as u64);
        if self.failures_left > 0 && offset < self.at && end > self.at {
            self.failures_left -= 1;
            return Err(ClientError::Http {
                url: "memory".into(),
                why: format!("connection reset after byte {}", self.at),
            });
        }
        Ok(self.bytes[offset as usize..end as usize].to_vec())
    }
}

/// Runs the loader on this thread with no pause between retries.
fn load_now(
    mut source: impl Source,
    max_terms: Option<usize>,
) -> (Assembler, Vec<(usize, u64)>, usize, Progress) {
    let (tx, rx) = std::sync::mpsc::channel();
    let last = match loader::load(&mut source, max_terms, &tx, |_| std::time::Duration::ZERO) {
        Ok(bytes) => Progress::Status(LoadStatus::Done { bytes }),
        Err(e) => Progress::Status(LoadStatus::Failed(e.to_string())),
    };
    tx.send(last).unwrap();
    collect(rx)
}

#[test]
fn retries_wait_longer_each_time_and_count_a_streak_of_failures_only() {
    // 0.5, 1, 2, 4 s: a restart of a few seconds is waited out.
    let waits: Vec<u64> = (1..=RETRIES)
        .map(|n| loader::backoff(n).as_millis() as u64)
        .collect();
    assert_eq!(waits, [500, 1000, 2000, 4000]);
    // A source that fails RETRIES times at each of two places, with bytes
    // delivered in between, loads: each streak stays within the limit.
    let bytes = std::fs::read(fixture("strip-pages-v1.1.lfm")).unwrap();
    let (full, _) = archive::read_bytes(&bytes, None);
    let t1 = archive::format::prefix_end(full.header().unwrap(), full.toc(), Some(1));
    struct Twice(Flaky, Flaky);
    impl Source for Twice {
        fn read_at(&mut self, offset: u64, len: u64) -> lfm::client::Result<Vec<u8>> {
            let a = self.0.read_at(offset, len)?;
            let b = self.1.read_at(offset, len)?;
            assert_eq!(a, b);
            Ok(a)
        }
    }
    let two = Twice(
        Flaky::new(&bytes, t1 - 10, RETRIES),
        Flaky::new(&bytes, t1 + 10, RETRIES),
    );
    let (a, terms, resumes, last) = load_now(two, None);
    assert!(
        matches!(last, Progress::Status(LoadStatus::Done { .. })),
        "{last:?}"
    );
    assert_eq!((resumes, terms.len()), (2 * RETRIES as usize, 2));
    assert!(a.into_model() == full.into_model());
}

#[test]
fn no_terms_reads_the_head_and_the_geometry_only() {
    for name in ["strip-pages-v1.1.lfm", "tetra-edge-v2.1.lfm"] {
        let bytes = std::fs::read(fixture(name)).unwrap();
        let (full, _) = archive::read_bytes(&bytes, None);
        let toc = full.toc();
        // Through the geometry, and the coarse chunk where there is one.
        let need = toc
            .iter()
            .filter(|e| e.kind == 2 || e.kind == 4)
            .map(|e| e.end())
            .max()
            .unwrap();
        let src = Flaky::new(&bytes, u64::MAX, 0);
        let asked = std::sync::Arc::clone(&src.asked);
        let (a, terms, _, last) = load_now(src, Some(0));
        assert!(
            matches!(last, Progress::Status(LoadStatus::Done { bytes }) if bytes >= need),
            "{name}: {last:?}"
        );
        assert!(terms.is_empty() && a.geometry().is_some(), "{name}");
        let first_term = toc.iter().find(|e| e.kind == 3).unwrap().offset;
        // The head read may take more (it asks for 16 KiB at once); no read
        // after it starts at or beyond term 1.
        let asked = asked.lock().unwrap();
        assert!(
            asked[1..].iter().all(|&(at, _)| at < first_term),
            "{name}: {asked:?}"
        );
        if bytes.len() > 16 * 1024 {
            assert!(
                matches!(last, Progress::Status(LoadStatus::Done { bytes: b }) if b < bytes.len() as u64),
                "{name}: {last:?}"
            );
        }
    }
}

#[test]
fn a_dropped_connection_is_resumed_and_a_lasting_one_ends_after_the_good_terms() {
    let bytes = std::fs::read(fixture("strip-pages-v1.1.lfm")).unwrap();
    let (full, _) = archive::read_bytes(&bytes, None);
    let term1_end = archive::format::prefix_end(full.header().unwrap(), full.toc(), Some(1));
    // Fails once inside term 2: resumed, same model.
    let flaky = Flaky::new(&bytes, term1_end + 100, 1);
    let (a, terms, resumes, last) = load_now(flaky, None);
    assert!(
        matches!(last, Progress::Status(LoadStatus::Done { .. })),
        "{last:?}"
    );
    assert_eq!((resumes, terms.len()), (1, 2));
    assert!(a.into_model() == full.into_model());
    // Fails every time: RETRIES resumes, then Failed, with term 1 delivered.
    let dead = Flaky::new(&bytes, term1_end + 100, u32::MAX);
    let (a, terms, resumes, last) = load_now(dead, None);
    assert!(
        matches!(&last, Progress::Status(LoadStatus::Failed(w)) if w.contains("connection reset")),
        "{last:?}"
    );
    assert_eq!(resumes, RETRIES as usize);
    assert_eq!(terms.iter().map(|t| t.0).collect::<Vec<_>>(), vec![1]);
    assert_eq!(a.complete_terms(), 1);
}

#[test]
fn a_corrupt_term_ends_the_load_after_the_terms_before_it() {
    let mut bytes = std::fs::read(fixture("tetra-edge-v1.1.lfm")).unwrap();
    let (full, _) = archive::read_bytes(&bytes, None);
    let t2 = *full
        .toc()
        .iter()
        .find(|e| e.kind == 3 && e.term == 2)
        .unwrap();
    bytes[(t2.offset + t2.stored_len / 2) as usize] ^= 0x40;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.lfm");
    std::fs::write(&path, &bytes).unwrap();
    let (a, terms, _, last) = collect(loader::spawn(FileSource::open(&path).unwrap(), None));
    assert!(
        matches!(&last, Progress::Status(LoadStatus::Failed(w)) if w.contains(&t2.name())),
        "{last:?}"
    );
    assert_eq!(terms.iter().map(|t| t.0).collect::<Vec<_>>(), vec![1]);
    assert_eq!(a.complete_terms(), 1);
}

/// A stream that sends the first `cut` bytes of `bytes` under a
/// Content-Length of all of them, then drops the connection.
pub fn dropping_stream(bytes: Vec<u8>, cut: usize) -> String {
    use std::io::{Read, Write};
    let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
    let url = format!(
        "http://{}/api/archives/strip/stream",
        l.local_addr().unwrap()
    );
    std::thread::spawn(move || {
        if let Ok((mut c, _)) = l.accept() {
            let mut req = [0u8; 4096];
            let _ = c.read(&mut req);
            let head = format!(
                "HTTP/1.1 200 OK\r\nContent-Type: application/vnd.lfm\r\nContent-Length: {}\r\n\r\n",
                bytes.len()
            );
            let _ = c.write_all(head.as_bytes());
            let _ = c.write_all(&bytes[..cut]);
            // Dropped here, mid-body.
        }
    });
    url
}

#[test]
fn the_stream_route_loads_and_a_dropped_stream_resumes_by_ranges() {
    let (_dir, bytes, base, stop) = serve_strip();
    let file_url = format!("{base}/archives/strip.lfm");
    let (want, _) = archive::read_bytes(&bytes, None);
    let term1_end = archive::format::prefix_end(want.header().unwrap(), want.toc(), Some(1));
    // The real stream route, throttled: every term, the same model.
    let src = loader::StreamSource::new(
        &format!("{base}/api/archives/strip/stream?rate=400000"),
        &file_url,
    )
    .unwrap();
    let (a, terms, resumes, last) = collect(loader::spawn(src, None));
    assert!(
        matches!(last, Progress::Status(LoadStatus::Done { .. })),
        "{last:?}"
    );
    assert_eq!((terms.len(), resumes), (2, 0));
    assert!(a.into_model() == want.into_model());
    // A stream that drops inside term 2: resumed once, by a range request
    // from the first byte missing, to the same model.
    let src = loader::StreamSource::new(
        &dropping_stream(bytes.clone(), term1_end as usize + 5000),
        &file_url,
    )
    .unwrap();
    let (a, terms, resumes, last) = collect(loader::spawn(src, None));
    assert!(
        matches!(last, Progress::Status(LoadStatus::Done { bytes: b }) if b == bytes.len() as u64),
        "{last:?}"
    );
    assert_eq!(resumes, 1);
    assert_eq!(terms.iter().map(|t| t.0).collect::<Vec<_>>(), vec![1, 2]);
    let (want, _) = archive::read_bytes(&bytes, None);
    assert!(a.into_model() == want.into_model());
    let _ = stop.send(());
}

#[test]
fn an_https_url_is_refused_at_once_with_the_reason() {
    let url = "https://example.invalid/a.lfm";
    for err in [
        lfm::client::http::Remote::new(url).err().unwrap(),
        loader::open(url, false, None).err().unwrap(),
        lfm::client::http::read_url(url, None).err().unwrap(),
    ] {
        let msg = err.to_string();
        assert!(msg.contains(url) && msg.contains("without TLS"), "{msg}");
    }
}
