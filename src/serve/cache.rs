//! Recently read archive bytes, in aligned blocks, bounded in total: a range
//! reader asks for the same head and term chunks again and again (every
//! viewer, every CDN edge filling its cache), and answering those from
//! memory as `Bytes` slices costs no trip to the blocking pool and no copy.
//!
//! Blocks are keyed by the file version (a number the library gives each
//! opened version: a replaced or rewritten archive gets a new one, so old
//! and new bytes never mix) and the block index. Reads are positioned reads
//! (`pread`), not a memory map: a file truncated in place under us gives a
//! short read, which fails that one response, where a mapped page past the
//! new end would raise SIGBUS in the server.

use bytes::Bytes;
use std::collections::HashMap;
use std::fs::File;
use std::sync::{Arc, Mutex};

/// Block size: the body's piece size, so a whole-file GET streams blocks.
pub const BLOCK: u64 = super::disk::PIECE;

struct Entry {
    bytes: Bytes,
    used: u64,
}

/// An LRU of blocks, at most `capacity` bytes.
pub struct BlockCache {
    capacity: u64,
    inner: Mutex<Inner>,
}

#[derive(Default)]
struct Inner {
    blocks: HashMap<(u64, u64), Entry>,
    size: u64,
    clock: u64,
}

impl BlockCache {
    /// A cache of at most `capacity` bytes (0 turns it off).
    pub fn new(capacity: u64) -> BlockCache {
        BlockCache {
            capacity,
            inner: Mutex::new(Inner::default()),
        }
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Inner> {
        // A panic while holding the lock leaves only a cache behind.
        self.inner.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The bytes [start, start + len) of file version `id` if every block
    /// they need is cached: one slice per block touched.
    pub fn get(&self, id: u64, start: u64, len: u64) -> Option<Vec<Bytes>> {
        if len == 0 {
            return Some(Vec::new());
        }
        let mut g = self.lock();
        g.clock += 1;
        let now = g.clock;
        let mut out = Vec::new();
        let end = start + len;
        let mut pos = start;
        while pos < end {
            let b = pos / BLOCK;
            let e = g.blocks.get_mut(&(id, b))?;
            e.used = now;
            let off = (pos - b * BLOCK) as usize;
            let stop = ((end - b * BLOCK) as usize).min(e.bytes.len());
            if off >= stop {
                // A short last block: the request runs past what was read.
                return None;
            }
            out.push(e.bytes.slice(off..stop));
            pos = b * BLOCK + stop as u64;
        }
        Some(out)
    }

    /// Reads the blocks [start, start + len) needs that are missing (blocking
    /// I/O: call on the blocking pool), then answers as [`get`](Self::get).
    /// `file_len` bounds the last block.
    pub fn fill(
        &self,
        id: u64,
        file: &Arc<File>,
        file_len: u64,
        start: u64,
        len: u64,
    ) -> std::io::Result<Vec<Bytes>> {
        if self.capacity == 0 || len > self.capacity / 2 {
            // Off, or a request too big to keep: read it through.
            return Ok(vec![Bytes::from(super::disk::read_exact_at(
                file, start, len,
            )?)]);
        }
        let end = start + len;
        for b in start / BLOCK..end.div_ceil(BLOCK) {
            if self.lock().blocks.contains_key(&(id, b)) {
                continue;
            }
            let at = b * BLOCK;
            let n = BLOCK.min(file_len.saturating_sub(at));
            let bytes = super::sendfile::block(super::disk::read_exact_at(file, at, n)?, file, at);
            self.insert(id, b, bytes);
        }
        match self.get(id, start, len) {
            Some(v) => Ok(v),
            // Evicted meanwhile by other requests: read it through.
            None => Ok(vec![Bytes::from(super::disk::read_exact_at(
                file, start, len,
            )?)]),
        }
    }

    fn insert(&self, id: u64, b: u64, bytes: Bytes) {
        let mut g = self.lock();
        g.clock += 1;
        let used = g.clock;
        let n = bytes.len() as u64;
        if let Some(old) = g.blocks.insert((id, b), Entry { bytes, used }) {
            g.size -= old.bytes.len() as u64;
        }
        g.size += n;
        // Evict the least recently used until within bounds (a few hundred
        // entries at most: a scan is cheaper than keeping an order).
        while g.size > self.capacity {
            let Some((&k, _)) = g.blocks.iter().min_by_key(|(_, e)| e.used) else {
                break;
            };
            if let Some(e) = g.blocks.remove(&k) {
                g.size -= e.bytes.len() as u64;
            }
        }
    }

    /// Bytes held.
    #[cfg(test)]
    pub fn size(&self) -> u64 {
        self.lock().size
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;
    use std::io::Write;

    #[test]
    fn blocks_slice_evict_and_see_a_truncation_as_an_error() {
        let mut f = tempfile::NamedTempFile::new().unwrap();
        let data: Vec<u8> = (0..(3 * BLOCK + 100)).map(|i| (i % 251) as u8).collect();
        f.write_all(&data).unwrap();
        let file = Arc::new(File::open(f.path()).unwrap());
        let len = data.len() as u64;
        let c = BlockCache::new(2 * BLOCK);
        assert!(c.get(1, 10, 20).is_none());
        // A range across a block boundary: two slices, the right bytes.
        let at = BLOCK - 5;
        let v = c.fill(1, &file, len, at, 10).unwrap();
        assert_eq!(v.len(), 2);
        assert_eq!(v.concat(), &data[at as usize..at as usize + 10]);
        assert_eq!(c.get(1, at, 10).unwrap().concat(), v.concat());
        assert_eq!(c.size(), 2 * BLOCK);
        // The short last block; the bound holds (the oldest block goes).
        let v = c.fill(1, &file, len, 3 * BLOCK + 50, 50).unwrap();
        assert_eq!(v.concat(), &data[(3 * BLOCK + 50) as usize..]);
        assert!(c.size() <= 2 * BLOCK);
        // Another file version never sees these blocks.
        assert!(c.get(2, 3 * BLOCK + 50, 50).is_none());
        // Truncated in place: an error for the missing bytes, not a crash.
        f.as_file().set_len(BLOCK / 2).unwrap();
        let e = c.fill(3, &file, len, BLOCK, 10).unwrap_err();
        assert_eq!(e.kind(), std::io::ErrorKind::UnexpectedEof);
    }
}
