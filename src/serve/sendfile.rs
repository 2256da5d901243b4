//! Cached archive blocks sent with `sendfile(2)` instead of copied.
//!
//! A response body is a list of `Bytes` that hyper hands to the connection
//! as `IoSlice`s; a plain write copies each slice into the socket. The block
//! cache's slices are verbatim copies of file ranges, so each cached block
//! records where it came from: a registry maps the block's memory to its
//! file and offset for as long as the block lives, and the connection
//! ([`super::conn`]) sends registered slices with `sendfile` from the file
//! (consecutive ones that continue each other in one call), which hands the
//! kernel the page-cache pages (one copy less per byte: profiles showed the
//! copy into the socket as the largest single cost of a 64 KiB range).
//!
//! What a client receives is still exactly the block's bytes: the block was
//! read from this file version (the library gives a replaced or rewritten
//! file a new version, so its blocks are never served for it), and a file
//! truncated in place under us makes `sendfile` stop short, at which point
//! the rest is written from the block in memory. (A file rewritten in place
//! while a response is in flight sends what it holds by then, as with
//! nginx; the encoder replaces archives by rename, which leaves the old
//! file, and every response reading it, intact.) No memory map is involved,
//! so no client request can raise SIGBUS. Like nginx's `sendfile on`, a page
//! evicted from the page cache is read back inside the send; the blocks
//! sent this way are the hot ones, whose pages every send keeps recent.

use bytes::Bytes;
use std::collections::BTreeMap;
use std::fs::File;
use std::sync::{Arc, Mutex, MutexGuard};

/// Slices shorter than this are copied: below a few pages, pinning them for
/// the socket costs about what copying them does.
pub const MIN_SENDFILE: usize = 16 * 1024;

struct Origin {
    len: usize,
    file: Arc<File>,
    offset: u64,
}

/// Registered blocks by the address of their first byte.
static BLOCKS: Mutex<BTreeMap<usize, Origin>> = Mutex::new(BTreeMap::new());

fn blocks() -> MutexGuard<'static, BTreeMap<usize, Origin>> {
    // A panic while holding the lock leaves only lookups behind.
    BLOCKS.lock().unwrap_or_else(|e| e.into_inner())
}

/// A block of file bytes that knows where it came from.
struct FileBlock {
    data: Box<[u8]>,
    registered: bool,
}

impl AsRef<[u8]> for FileBlock {
    fn as_ref(&self) -> &[u8] {
        &self.data
    }
}

impl Drop for FileBlock {
    fn drop(&mut self) {
        // Before the memory is freed, so a later allocation at the same
        // address is never taken for this block.
        if self.registered {
            blocks().remove(&(self.data.as_ptr() as usize));
        }
    }
}

/// `data`, read from `file` at `offset`, as `Bytes` whose slices can be sent
/// from the file.
pub fn block(data: Vec<u8>, file: &Arc<File>, offset: u64) -> Bytes {
    let data = data.into_boxed_slice();
    let registered = cfg!(target_os = "linux") && data.len() >= MIN_SENDFILE;
    if registered {
        // A boxed slice's heap address stays put while the box moves.
        blocks().insert(
            data.as_ptr() as usize,
            Origin {
                len: data.len(),
                file: Arc::clone(file),
                offset,
            },
        );
    }
    Bytes::from_owner(FileBlock { data, registered })
}

/// Slices that can leave in one `sendfile`.
pub struct Run {
    /// Index of the first slice sent from the file.
    pub first: usize,
    /// The file.
    pub file: Arc<File>,
    /// Where the first slice's bytes start in it.
    pub offset: u64,
    /// Bytes of the first slice and of those right after it that continue
    /// it in the file.
    pub len: usize,
}

/// The first slice of `slices` that lies in a live registered block (and
/// is long enough to be worth sending from the file), with the slices right
/// after it that continue it in the same file: a body's queued blocks then
/// leave in one call, not one call each. One lock for all.
pub fn run<S: std::ops::Deref<Target = [u8]>>(slices: &[S]) -> Option<Run> {
    let g = blocks();
    let find = |s: &[u8]| -> Option<(Arc<File>, u64)> {
        if s.len() < MIN_SENDFILE {
            return None;
        }
        let p = s.as_ptr() as usize;
        let (&start, o) = g.range(..=p).next_back()?;
        (p + s.len() <= start + o.len).then(|| (Arc::clone(&o.file), o.offset + (p - start) as u64))
    };
    let (first, (file, offset)) = slices
        .iter()
        .enumerate()
        .find_map(|(i, s)| find(s).map(|o| (i, o)))?;
    let mut len = slices[first].len();
    for s in &slices[first + 1..] {
        match find(s) {
            Some((f, o)) if Arc::ptr_eq(&f, &file) && o == offset + len as u64 => len += s.len(),
            _ => break,
        }
    }
    Some(Run {
        first,
        file,
        offset,
        len,
    })
}

#[cfg(all(test, target_os = "linux"))]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    /// Slices of a block map back to their file offsets; other memory, short
    /// slices and dropped blocks do not.
    #[test]
    fn slices_map_to_their_file_range_while_the_block_lives() {
        let file = Arc::new(tempfile::tempfile().unwrap());
        let b = block(vec![7u8; 3 * MIN_SENDFILE], &file, 1000);
        let s = b.slice(MIN_SENDFILE..3 * MIN_SENDFILE);
        let r = run(&[&s[..]]).unwrap();
        assert_eq!((r.first, r.offset), (0, 1000 + MIN_SENDFILE as u64));
        assert!(run(&[&b[..MIN_SENDFILE - 1]]).is_none());
        let other = vec![7u8; 3 * MIN_SENDFILE];
        assert!(run(&[&other[..]]).is_none());
        let addr = b.as_ptr();
        drop(s);
        drop(b);
        // The registry no longer holds the block (another test's block may
        // since have been given the address).
        assert!(
            blocks()
                .get(&(addr as usize))
                .is_none_or(|o| o.offset != 1000)
        );
    }

    /// A run starts at the first slice long enough and registered, and takes
    /// the slices after it while they continue it in the same file.
    #[test]
    fn runs_join_slices_that_continue_each_other_in_one_file() {
        let (f, g) = (
            Arc::new(tempfile::tempfile().unwrap()),
            Arc::new(tempfile::tempfile().unwrap()),
        );
        let m = MIN_SENDFILE;
        let a = block(vec![1u8; 2 * m], &f, 0);
        let b = block(vec![2u8; 2 * m], &f, 2 * m as u64);
        let c = block(vec![3u8; 2 * m], &g, 4 * m as u64);
        let head = [0u8; 100];
        // head, a, b: one run over a and b (b starts where a ends in f).
        let r = run(&[&head[..], &a[..], &b[..]]).unwrap();
        assert_eq!((r.first, r.offset, r.len), (1, 0, 4 * m));
        // a's second half, then b: still contiguous.
        let r = run(&[&a[m..], &b[..]]).unwrap();
        assert_eq!((r.offset, r.len), (m as u64, 3 * m));
        // A gap (b's second half after a) or another file (c) ends the run.
        assert_eq!(run(&[&a[..], &b[m..]]).unwrap().len, 2 * m);
        assert_eq!(run(&[&b[..], &c[..]]).unwrap().len, 2 * m);
        // A short slice after the run is not sent from the file.
        assert_eq!(run(&[&a[..], &b[..m - 1]]).unwrap().len, 2 * m);
        // Nothing registered: no run.
        assert!(run(&[&head[..]]).is_none());
    }
}
