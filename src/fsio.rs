//! Atomic file output shared by every stage that writes files: a reader never
//! sees a half-written file, because data goes to a temporary file in the
//! destination's folder and is renamed into place only once complete.

use std::io::Write;
use std::path::{Path, PathBuf};

/// A failed write, naming the file.
#[derive(Debug, thiserror::Error)]
#[error("{path}: cannot write: {source}")]
pub struct WriteError {
    /// The file that could not be written.
    pub path: PathBuf,
    /// What the operating system said.
    #[source]
    pub source: std::io::Error,
}

fn parent_of(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// Writes `bytes` to `path` atomically (temporary file in the same folder, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic_with(path, |w| w.write_all(bytes))
}

/// Streams output through `fill` into a temporary file that replaces `path` only on success.
pub fn write_atomic_with(
    path: &Path,
    fill: impl FnOnce(&mut dyn Write) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    write_atomic_file(path, |f| {
        let mut buf = std::io::BufWriter::new(f);
        fill(&mut buf)?;
        buf.flush()
    })
}

/// Like [`write_atomic_with`], but hands out the file itself, for writers
/// that seek back to fill in a header once the body is written.
///
/// On Linux the data goes to a file with no name (`O_TMPFILE`), which a
/// crash (`kill -9`) simply frees; it gets a name only once complete, by a
/// link to a temporary name and a rename over `path`, microseconds apart.
/// Elsewhere, or where the filesystem has no unnamed files, it is a named
/// temporary file. Either name says which process made it, and each write
/// removes those of processes that no longer run, so a crash leaves nothing
/// behind past the next write into the folder.
pub fn write_atomic_file(
    path: &Path,
    fill: impl FnOnce(&mut std::fs::File) -> std::io::Result<()>,
) -> Result<(), WriteError> {
    let err = |source| WriteError {
        path: path.to_path_buf(),
        source,
    };
    let dir = parent_of(path);
    remove_stale_temporaries(dir);
    #[cfg(target_os = "linux")]
    if let Some(mut f) = unnamed_in(dir) {
        fill(&mut f).map_err(err)?;
        return publish_unnamed(f, dir, path).map_err(err);
    }
    let mut tmp = tempfile::Builder::new()
        .prefix(&temp_prefix())
        .tempfile_in(dir)
        .map_err(err)?;
    fill(tmp.as_file_mut()).map_err(err)?;
    publish(tmp, path).map_err(err)
}

/// The prefix of this process's temporary files: `.lfm-tmp-PID-`.
fn temp_prefix() -> String {
    format!("{TEMP_PREFIX}{}-", std::process::id())
}

const TEMP_PREFIX: &str = ".lfm-tmp-";

/// Removes `.lfm-tmp-PID-*` files in `dir` whose process no longer runs
/// (a crash's leftovers), once per folder and process: leftovers come from
/// other processes, and the simulator writes hundreds of photos into one
/// folder, each of which would list it again. Best effort: a folder that
/// cannot be listed, or a file that cannot be removed, is left as it is.
fn remove_stale_temporaries(dir: &Path) {
    static SWEPT: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());
    {
        let mut swept = SWEPT.lock().unwrap_or_else(|e| e.into_inner());
        if swept.iter().any(|d| d == dir) {
            return;
        }
        swept.push(dir.to_path_buf());
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(TEMP_PREFIX)) else {
            continue;
        };
        let Some(pid) = rest.split('-').next().and_then(|p| p.parse::<u32>().ok()) else {
            continue;
        };
        if pid != std::process::id() && !process_runs(pid) {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

/// Whether process `pid` runs (Linux: `/proc/PID` exists). Elsewhere every
/// process is taken to run, so nothing is removed.
fn process_runs(pid: u32) -> bool {
    if cfg!(target_os = "linux") && Path::new("/proc/self").exists() {
        Path::new("/proc").join(pid.to_string()).exists()
    } else {
        true
    }
}

/// A file with no name in `dir`, or `None` where the filesystem (or the
/// missing `/proc`, through which it is linked) does not allow one.
#[cfg(target_os = "linux")]
fn unnamed_in(dir: &Path) -> Option<std::fs::File> {
    use rustix::fs::{Mode, OFlags};
    if !Path::new("/proc/self/fd").is_dir() {
        return None;
    }
    let fd = rustix::fs::open(
        dir,
        OFlags::TMPFILE | OFlags::RDWR | OFlags::CLOEXEC,
        Mode::from_raw_mode(0o644),
    )
    .ok()?;
    Some(std::fs::File::from(fd))
}

/// Syncs the unnamed file, links it into `dir` under a temporary name and
/// renames that over `path`.
#[cfg(target_os = "linux")]
fn publish_unnamed(f: std::fs::File, dir: &Path, path: &Path) -> std::io::Result<()> {
    use std::os::fd::AsRawFd;
    use std::os::unix::fs::PermissionsExt;
    // Outputs are meant to be served and shared, whatever the umask.
    f.set_permissions(std::fs::Permissions::from_mode(0o644))?;
    f.sync_all()?;
    let proc_path = format!("/proc/self/fd/{}", f.as_raw_fd());
    let mut n = 0u32;
    let tmp = loop {
        let tmp = dir.join(format!("{}{n}", temp_prefix()));
        match rustix::fs::linkat(
            rustix::fs::CWD,
            proc_path.as_str(),
            rustix::fs::CWD,
            &tmp,
            rustix::fs::AtFlags::SYMLINK_FOLLOW,
        ) {
            Ok(()) => break tmp,
            Err(rustix::io::Errno::EXIST) if n < 1000 => n += 1,
            Err(e) => return Err(e.into()),
        }
    };
    std::fs::rename(&tmp, path).inspect_err(|_| {
        let _ = std::fs::remove_file(&tmp);
    })
}

/// Makes the finished temporary file readable by others (tempfile creates it
/// 0600; outputs are meant to be served and shared), syncs and renames it.
fn publish(tmp: tempfile::NamedTempFile, path: &Path) -> std::io::Result<()> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        tmp.as_file()
            .set_permissions(std::fs::Permissions::from_mode(0o644))?;
    }
    tmp.as_file().sync_all()?;
    tmp.persist(path).map_err(|e| e.error)?;
    Ok(())
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn temporaries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .filter(|n| n.starts_with(TEMP_PREFIX))
            .collect();
        v.sort();
        v
    }

    #[test]
    fn a_write_in_progress_has_no_name_and_a_crash_leaves_nothing_past_the_next_write() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a.lfm");
        // What a killed writer (a process that no longer runs) left, one of a
        // live process (this one), and a name that is not ours.
        let dead = format!("{TEMP_PREFIX}4194399-x1");
        let ours = format!("{}y", temp_prefix());
        for n in [&dead, &ours, &format!("{TEMP_PREFIX}abc.lfm")] {
            std::fs::write(dir.path().join(n), b"partial").unwrap();
        }
        write_atomic_file(&out, |f| {
            // Mid-write: on Linux the data has no name in the folder yet.
            if cfg!(target_os = "linux") {
                assert!(
                    !temporaries(dir.path())
                        .iter()
                        .any(|n| n.starts_with(&temp_prefix()) && *n != ours)
                );
            }
            f.write_all(b"complete")
        })
        .unwrap();
        assert_eq!(std::fs::read(&out).unwrap(), b"complete");
        let left = temporaries(dir.path());
        if cfg!(target_os = "linux") {
            assert!(!left.contains(&dead), "{left:?}");
        }
        assert!(
            left.contains(&ours) && left.contains(&format!("{TEMP_PREFIX}abc.lfm")),
            "{left:?}"
        );
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(&out).unwrap().permissions().mode() & 0o777;
            assert_eq!(mode, 0o644);
        }
        // A failed fill leaves the old file and no temporary of its own.
        let e = write_atomic_file(&out, |_| Err(std::io::Error::other("disk full"))).unwrap_err();
        assert!(
            e.to_string().contains("a.lfm") && e.to_string().contains("disk full"),
            "{e}"
        );
        assert_eq!(std::fs::read(&out).unwrap(), b"complete");
        assert_eq!(temporaries(dir.path()), left);
    }
}
