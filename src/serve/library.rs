//! The folder of archives: name checks, confinement to the folder, and a
//! cache of each archive's head keyed by the file's identity, so a replaced
//! archive is seen at once and an unchanged one is parsed once.

use super::cache::BlockCache;
use super::disk::read_at;
use super::error::ApiError;
use crate::archive::{Header, Manifest, TocEntry, inspect_bytes, read_head};
use std::collections::HashMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::SystemTime;

/// What the server knows of one archive, read from its head.
#[derive(Debug, Clone)]
pub struct Meta {
    /// Name without `.lfm`.
    pub name: String,
    /// File length.
    pub len: u64,
    /// Strong validator: CRC-32C of the header and TOC (which hold every
    /// chunk's checksum) and the length, so identical bytes give the same tag
    /// on every host.
    pub etag: String,
    /// The file's modification time.
    pub modified: SystemTime,
    /// `etag` parsed, and both validators as header values: computed once
    /// per version, not per response.
    pub validators: Validators,
    /// The header.
    pub header: Header,
    /// The chunk table.
    pub toc: Vec<TocEntry>,
    /// The manifest.
    pub manifest: Option<Manifest>,
}

/// An archive version's validators, ready to compare and to send.
#[derive(Debug, Clone)]
pub struct Validators {
    /// The strong entity tag.
    pub etag: headers::ETag,
    /// `etag` as a header value.
    pub etag_value: axum::http::HeaderValue,
    /// The modification time as an HTTP date.
    pub last_modified: axum::http::HeaderValue,
}

impl Validators {
    fn new(etag: &str, modified: SystemTime) -> Result<Validators, ApiError> {
        use headers::HeaderMapExt;
        let mut h = axum::http::HeaderMap::new();
        h.typed_insert(headers::LastModified::from(modified));
        let last_modified = h
            .remove(axum::http::header::LAST_MODIFIED)
            .ok_or_else(|| ApiError::internal("no Last-Modified"))?;
        Ok(Validators {
            etag: etag.parse().map_err(ApiError::internal)?,
            etag_value: axum::http::HeaderValue::from_str(etag).map_err(ApiError::internal)?,
            last_modified,
        })
    }
}

impl Meta {
    /// Where the bytes of the first `k` terms end (the header, TOC, manifest
    /// and geometry included).
    pub fn prefix_end(&self, k: usize) -> u64 {
        crate::archive::format::prefix_end(&self.header, &self.toc, Some(k))
    }
}

/// An opened archive: the file handle (so a replacement after this point
/// does not mix old and new bytes) and its head.
pub struct Opened {
    /// The open file, shared: read it only with positioned reads.
    pub file: Arc<File>,
    /// Its head.
    pub meta: Arc<Meta>,
    /// This file version's number in the block cache.
    pub id: u64,
    /// The block cache.
    pub cache: Arc<BlockCache>,
}

/// Identity of a file version: a replacement by rename changes the inode,
/// an in-place rewrite the time or length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Stamp {
    len: u64,
    modified: Option<SystemTime>,
    inode: u64,
}

fn stamp(md: &std::fs::Metadata) -> Stamp {
    #[cfg(unix)]
    let inode = std::os::unix::fs::MetadataExt::ino(md);
    #[cfg(not(unix))]
    let inode = 0;
    Stamp {
        len: md.len(),
        modified: md.modified().ok(),
        inode,
    }
}

/// A cache entry.
struct Cached {
    /// The resolved path.
    real: PathBuf,
    /// Whether it was opened as the plain file `NAME.lfm` in the folder,
    /// not through a link (only those are served by `open_cached`).
    plain: bool,
    /// The file version it was read at.
    stamp: Stamp,
    /// The head read from it.
    meta: Arc<Meta>,
    /// An open handle to it.
    file: Arc<File>,
    /// Its number in the block cache.
    id: u64,
}

/// The served folder.
pub struct Library {
    root: PathBuf,
    /// The folder itself, open: a file in it is looked up from here, one
    /// path component, where a path from `/` walks every component of the
    /// root again (that walk was a sixth of a cached range's `lstat`).
    /// The root is canonical and fixed at start either way.
    #[cfg(target_os = "linux")]
    dir: std::os::fd::OwnedFd,
    cache: Mutex<HashMap<String, Cached>>,
    blocks: Arc<BlockCache>,
    next_id: AtomicU64,
}

/// Checks an archive name from a URL (already percent-decoded): one plain
/// path component, so `..`, `/`, `\`, absolute paths and hidden files (the
/// encoder's temporary files start with a dot) never reach the filesystem.
pub fn check_name(name: &str) -> Result<(), ApiError> {
    let bad = name.is_empty()
        || name.len() > 255
        || name.starts_with('.')
        || name.contains(['/', '\\', '\0', ':'])
        || name.chars().any(char::is_control);
    if bad {
        Err(ApiError::bad_request(format!(
            "invalid archive name {name:?}: a plain file name is expected"
        )))
    } else {
        Ok(())
    }
}

impl Library {
    /// Serves `root`, which must be a readable folder, keeping up to
    /// `cache_bytes` of recently read archive bytes in memory.
    pub fn new(root: &Path, cache_bytes: u64) -> std::io::Result<Library> {
        let root = std::fs::canonicalize(root)?;
        if !root.is_dir() {
            return Err(std::io::Error::other("not a folder"));
        }
        #[cfg(target_os = "linux")]
        let dir = {
            use rustix::fs::{Mode, OFlags};
            rustix::fs::open(
                &root,
                OFlags::PATH | OFlags::DIRECTORY | OFlags::CLOEXEC,
                Mode::empty(),
            )?
        };
        Ok(Library {
            root,
            #[cfg(target_os = "linux")]
            dir,
            cache: Mutex::new(HashMap::new()),
            blocks: Arc::new(BlockCache::new(cache_bytes)),
            next_id: AtomicU64::new(1),
        })
    }

    /// [`open`](Self::open) without leaving the calling thread, for a plain
    /// file whose version is cached: one `lstat`, microseconds on a local
    /// disk, so the async handler skips a trip to the blocking pool. None
    /// means "use `open`" (not cached, a link, changed, or not there).
    pub fn open_cached(&self, name: &str) -> Option<Opened> {
        check_name(name).ok()?;
        let file_name = format!("{name}.lfm");
        let st = self.plain_file_stamp(&file_name)?;
        let cache = self.lock();
        let c = cache.get(name)?;
        (c.plain && c.stamp == st).then(|| self.opened(c))
    }

    /// The identity of `file_name` in the folder if it is a plain file
    /// (an `lstat`).
    #[cfg(target_os = "linux")]
    fn plain_file_stamp(&self, file_name: &str) -> Option<Stamp> {
        use rustix::fs::{AtFlags, FileType, StatxFlags};
        let want = StatxFlags::TYPE | StatxFlags::SIZE | StatxFlags::INO | StatxFlags::MTIME;
        let x = rustix::fs::statx(&self.dir, file_name, AtFlags::SYMLINK_NOFOLLOW, want).ok()?;
        if FileType::from_raw_mode(x.stx_mode.into()) != FileType::RegularFile {
            return None;
        }
        // The same instant std's `Metadata::modified` makes of statx's.
        let t = x.stx_mtime;
        let since = std::time::Duration::new(t.tv_sec.unsigned_abs(), 0);
        let modified = if t.tv_sec >= 0 {
            SystemTime::UNIX_EPOCH.checked_add(since)
        } else {
            SystemTime::UNIX_EPOCH.checked_sub(since)
        }
        .and_then(|s| s.checked_add(std::time::Duration::from_nanos(t.tv_nsec.into())));
        Some(Stamp {
            len: x.stx_size,
            modified,
            inode: x.stx_ino,
        })
    }

    #[cfg(not(target_os = "linux"))]
    fn plain_file_stamp(&self, file_name: &str) -> Option<Stamp> {
        let lmd = std::fs::symlink_metadata(self.root.join(file_name)).ok()?;
        lmd.file_type().is_file().then(|| stamp(&lmd))
    }

    /// Opens archive `name` (without `.lfm`). A plain file whose inode,
    /// length and time match the cache costs one `lstat`: the handle and the
    /// head are shared with earlier requests (bodies use positioned reads).
    pub fn open(&self, name: &str) -> Result<Opened, ApiError> {
        check_name(name)?;
        let not_found = || ApiError::not_found(format!("no archive named {name:?}"));
        let path = self.root.join(format!("{name}.lfm"));
        let lmd = std::fs::symlink_metadata(&path).map_err(|_| not_found())?;
        let plain = lmd.file_type().is_file();
        let real = if plain {
            // A plain file in the canonical folder, named by one plain
            // component: its path is already canonical.
            if let Some(hit) = self.cached(name, &path, stamp(&lmd)) {
                return Ok(hit);
            }
            path
        } else {
            // A link: resolve it, then insist on staying inside the folder.
            let real = std::fs::canonicalize(&path).map_err(|_| not_found())?;
            if !real.starts_with(&self.root) {
                tracing::warn!(name, "refused: the archive's path leaves the served folder");
                return Err(not_found());
            }
            real
        };
        // The open itself is confined: it follows no link and stays beneath
        // the folder, so a link swapped in after the checks above fails it
        // instead of leading it out (nginx's `disable_symlinks` makes the
        // check and the open one step the same way). A link inside the
        // folder is opened by the path it resolved to.
        let rel = real.strip_prefix(&self.root).map_err(|_| not_found())?;
        let file = self.open_beneath(rel).map_err(|e| {
            tracing::warn!(name, error = %e, "cannot open archive");
            not_found()
        })?;
        let md = file.metadata().map_err(ApiError::internal)?;
        if !md.is_file() {
            return Err(not_found());
        }
        let st = stamp(&md);
        if let Some(hit) = self.cached(name, &real, st) {
            return Ok(hit);
        }
        let meta = Arc::new(read_meta(name, &file, &md)?);
        let file = Arc::new(file);
        let id = self.next_id.fetch_add(1, Ordering::Relaxed);
        self.lock().insert(
            name.to_string(),
            Cached {
                real,
                plain,
                stamp: st,
                meta: Arc::clone(&meta),
                file: Arc::clone(&file),
                id,
            },
        );
        Ok(Opened {
            file,
            meta,
            id,
            cache: Arc::clone(&self.blocks),
        })
    }

    /// Opens `rel` (a path inside the folder) for reading with no link
    /// followed in any component and no step out of the folder (`openat2`
    /// with `RESOLVE_NO_SYMLINKS | RESOLVE_BENEATH`). Kernels without
    /// `openat2` (before 5.6) get `O_NOFOLLOW`, which guards the last
    /// component only.
    #[cfg(target_os = "linux")]
    fn open_beneath(&self, rel: &Path) -> std::io::Result<File> {
        use rustix::fs::{Mode, OFlags, ResolveFlags};
        let flags = OFlags::RDONLY | OFlags::CLOEXEC | OFlags::NOCTTY;
        let resolve = ResolveFlags::NO_SYMLINKS | ResolveFlags::BENEATH;
        let fd = match rustix::fs::openat2(&self.dir, rel, flags, Mode::empty(), resolve) {
            Err(rustix::io::Errno::NOSYS) => {
                rustix::fs::openat(&self.dir, rel, flags | OFlags::NOFOLLOW, Mode::empty())?
            }
            r => r?,
        };
        Ok(File::from(fd))
    }

    /// Elsewhere the check and the open stay two steps.
    #[cfg(not(target_os = "linux"))]
    fn open_beneath(&self, rel: &Path) -> std::io::Result<File> {
        File::open(self.root.join(rel))
    }

    /// The cached handle and head of `name` if they are of this file version.
    fn cached(&self, name: &str, real: &Path, st: Stamp) -> Option<Opened> {
        let cache = self.lock();
        let c = cache.get(name)?;
        (c.stamp == st && c.real == real).then(|| self.opened(c))
    }

    fn opened(&self, c: &Cached) -> Opened {
        Opened {
            file: Arc::clone(&c.file),
            meta: Arc::clone(&c.meta),
            id: c.id,
            cache: Arc::clone(&self.blocks),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, HashMap<String, Cached>> {
        // A panic while holding the lock leaves only a cache behind.
        self.cache.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Every complete, readable archive in the folder, by name. Files that
    /// are not archives, are incomplete or leave the folder are left out.
    pub fn list(&self) -> Result<Vec<Arc<Meta>>, ApiError> {
        let mut out = Vec::new();
        let dir = std::fs::read_dir(&self.root).map_err(ApiError::internal)?;
        let mut names: Vec<String> = dir
            .filter_map(|e| e.ok())
            .filter_map(|e| e.file_name().to_str().map(str::to_string))
            .filter_map(|n| n.strip_suffix(".lfm").map(str::to_string))
            .filter(|n| check_name(n).is_ok())
            .collect();
        names.sort();
        let mut seen = std::collections::HashSet::new();
        for n in names {
            match self.open(&n) {
                Ok(o) => {
                    seen.insert(o.meta.name.clone());
                    out.push(o.meta);
                }
                Err(e) => tracing::debug!(name = n, error = %e.message, "left out of the listing"),
            }
        }
        // Forget archives that are gone.
        self.lock().retain(|n, _| seen.contains(n));
        Ok(out)
    }
}

fn read_meta(name: &str, file: &File, md: &std::fs::Metadata) -> Result<Meta, ApiError> {
    let len = md.len();
    let head = read_head(|at, n| {
        read_at(file, at, n).map_err(|source| crate::archive::ArchiveError::Io {
            path: name.into(),
            source,
        })
    })
    .map_err(|e| ApiError::unprocessable(format!("{name:?} is not a readable lfm archive: {e}")))?;
    let insp = inspect_bytes(&head, false).map_err(|e| {
        ApiError::unprocessable(format!("{name:?} is not a readable lfm archive: {e}"))
    })?;
    if let Some(why) = &insp.stopped {
        return Err(ApiError::unprocessable(format!(
            "{name:?} is not a readable lfm archive: {why}"
        )));
    }
    // A file shorter than its header says is still being copied in place
    // (our encoder renames complete files into place; `cp` does not).
    if insp.header.file_len != len {
        return Err(ApiError::unavailable(format!(
            "archive {name:?} is incomplete: {len} of {} bytes",
            insp.header.file_len
        )));
    }
    let toc_end = (insp.header.body_start() as usize).min(head.len());
    let crc = crc32c::crc32c(&head[..toc_end]);
    let etag = format!("\"{len:x}-{crc:08x}\"");
    let modified = md.modified().unwrap_or(SystemTime::UNIX_EPOCH);
    Ok(Meta {
        name: name.to_string(),
        len,
        validators: Validators::new(&etag, modified)?,
        etag,
        modified,
        header: insp.header,
        toc: insp.chunks,
        manifest: insp.manifest,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn fixture(name: &str) -> Vec<u8> {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("format-spec/fixtures");
        std::fs::read(dir.join(name)).unwrap()
    }

    /// The lookup without the blocking pool hits for the version `open`
    /// cached (its `lstat` from the folder's handle identifies the file as
    /// std's did) and misses once the file is replaced, rewritten or gone.
    #[test]
    fn open_cached_hits_the_version_open_read_and_nothing_else() {
        let dir = tempfile::tempdir().unwrap();
        let a = fixture("tetra-edge-v1.0.lfm");
        let b = fixture("tetra-vertex-v1.0.lfm");
        let path = dir.path().join("t.lfm");
        std::fs::write(&path, &a).unwrap();
        let lib = Library::new(dir.path(), 1 << 20).unwrap();
        assert!(lib.open_cached("t").is_none(), "nothing cached yet");
        let first = lib.open("t").unwrap();
        let hit = lib.open_cached("t").unwrap();
        assert_eq!(hit.id, first.id);
        assert_eq!(hit.meta.etag, first.meta.etag);
        // Replaced by rename, as the encoder writes: a new inode.
        let tmp = dir.path().join("new.tmp");
        std::fs::write(&tmp, &b).unwrap();
        std::fs::rename(&tmp, &path).unwrap();
        assert!(lib.open_cached("t").is_none());
        let second = lib.open("t").unwrap();
        assert_ne!(second.id, first.id);
        assert_eq!(lib.open_cached("t").unwrap().id, second.id);
        // Rewritten in place with other bytes of another length.
        std::fs::write(&path, &a).unwrap();
        assert!(lib.open_cached("t").is_none());
        // A link in its place is left to `open`, which resolves it.
        let third = lib.open("t").unwrap();
        std::fs::remove_file(&path).unwrap();
        assert!(lib.open_cached("t").is_none());
        #[cfg(unix)]
        {
            std::fs::write(dir.path().join("real.bin"), &a).unwrap();
            std::os::unix::fs::symlink(dir.path().join("real.bin"), &path).unwrap();
            assert!(lib.open_cached("t").is_none());
            assert_ne!(lib.open("t").unwrap().id, third.id);
            // Cached through the link: still `open`'s, every time.
            assert!(lib.open_cached("t").is_none());
        }
    }

    /// A file swapped for a link to outside the folder, and back, while
    /// requests open it: every open that succeeds has the inside file's
    /// bytes, never the outside one's (a check-then-open in two steps let
    /// the open follow a link that arrived in between).
    #[cfg(target_os = "linux")]
    #[test]
    fn a_link_swapped_in_under_an_open_never_leads_outside() {
        use std::os::unix::fs::FileExt;
        let (inside, outside) = (
            fixture("tetra-edge-v1.0.lfm"),
            fixture("tetra-vertex-v1.0.lfm"),
        );
        assert_ne!(inside.len(), outside.len());
        let top = tempfile::tempdir().unwrap();
        let root = top.path().join("served");
        std::fs::create_dir(&root).unwrap();
        let secret = top.path().join("secret.lfm");
        std::fs::write(&secret, &outside).unwrap();
        let path = root.join("t.lfm");
        std::fs::write(&path, &inside).unwrap();
        let lib = Arc::new(Library::new(&root, 1 << 20).unwrap());
        let swaps = Arc::new(std::sync::atomic::AtomicU32::new(0));
        let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
        let swapper = {
            let (root, stop, swaps) = (root.clone(), Arc::clone(&stop), Arc::clone(&swaps));
            let inside = inside.clone();
            std::thread::spawn(move || {
                let tmp = root.join(".swap");
                while !stop.load(Ordering::Relaxed) {
                    // Each replacement is one rename: a new plain file (a
                    // new inode, so no cached hit), then a link to outside.
                    std::fs::write(&tmp, &inside).unwrap();
                    std::fs::rename(&tmp, root.join("t.lfm")).unwrap();
                    std::os::unix::fs::symlink(&secret, &tmp).unwrap();
                    std::fs::rename(&tmp, root.join("t.lfm")).unwrap();
                    swaps.fetch_add(1, Ordering::Relaxed);
                }
            })
        };
        // Until 500 swaps have happened and each reader has seen both
        // outcomes (a busy machine slows either side), for at most a minute.
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
        let readers: Vec<_> = (0..2)
            .map(|_| {
                let (lib, want, swaps) = (Arc::clone(&lib), inside.clone(), Arc::clone(&swaps));
                std::thread::spawn(move || {
                    let (mut served, mut refused) = (0u32, 0u32);
                    while (swaps.load(Ordering::Relaxed) < 500 || served == 0 || refused == 0)
                        && std::time::Instant::now() < deadline
                    {
                        match lib.open("t") {
                            Ok(o) => {
                                let mut buf = vec![0u8; o.file.metadata().unwrap().len() as usize];
                                o.file.read_exact_at(&mut buf, 0).unwrap();
                                assert_eq!(o.meta.len as usize, buf.len());
                                assert!(buf == want, "served {} bytes from outside", buf.len());
                                served += 1;
                            }
                            Err(_) => refused += 1,
                        }
                    }
                    (served, refused)
                })
            })
            .collect();
        let counts: Vec<(u32, u32)> = readers.into_iter().map(|r| r.join().unwrap()).collect();
        stop.store(true, Ordering::Relaxed);
        swapper.join().unwrap();
        // Both cases happened: opens of the plain file, and refusals of the link.
        let swaps = swaps.load(Ordering::Relaxed);
        assert!(swaps >= 500, "{swaps} swaps");
        assert!(counts.iter().all(|&(s, r)| s > 0 && r > 0), "{counts:?}");
    }
}
