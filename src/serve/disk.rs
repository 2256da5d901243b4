//! Positioned reads of an archive file, shared by the block cache, the
//! folder's head reads and the bodies (a leaf, so none of them imports
//! another for them).

use std::fs::File;

/// Largest piece read and sent at once: 256 KiB makes a quarter of the
/// blocking-pool trips of 64 KiB on whole-file GETs and keeps 1,000
/// unthrottled clients under 256 MiB of buffers.
pub const PIECE: u64 = 256 * 1024;

/// Reads up to `n` bytes at `at` (fewer at the end of the file) without
/// moving the handle's offset, so one handle serves many readers.
pub fn read_at(file: &File, at: u64, n: u64) -> std::io::Result<Vec<u8>> {
    let mut out = vec![0u8; n as usize];
    let mut got = 0;
    while got < out.len() {
        #[cfg(unix)]
        let r = std::os::unix::fs::FileExt::read_at(file, &mut out[got..], at + got as u64);
        #[cfg(not(unix))]
        let r = std::os::windows::fs::FileExt::seek_read(file, &mut out[got..], at + got as u64);
        match r {
            Ok(0) => break,
            Ok(k) => got += k,
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    out.truncate(got);
    Ok(out)
}

/// Exactly `n` bytes at `at`, by a positioned read (the handle is shared
/// between responses); a file that shrank under us is an error.
pub fn read_exact_at(file: &std::fs::File, at: u64, n: u64) -> std::io::Result<Vec<u8>> {
    let buf = read_at(file, at, n)?;
    if (buf.len() as u64) < n {
        return Err(std::io::Error::new(
            std::io::ErrorKind::UnexpectedEof,
            "the archive shrank while it was being sent",
        ));
    }
    Ok(buf)
}
