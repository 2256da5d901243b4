//! The read loops: a byte buffer, a file or any reader through the push
//! decoder into the assembler, one chunk in memory at a time.

use super::assemble::{Assembler, Status};
use super::decode::{Decoder, Event};
use super::format::*;
use super::{ArchiveError, Result};
use std::path::Path;

/// Decodes a whole byte buffer (possibly a truncated prefix): the assembled
/// parts and a status saying where reading stopped.
pub fn read_bytes(bytes: &[u8], max_terms: Option<usize>) -> (Assembler, Status) {
    match read_stream(&mut &bytes[..], max_terms) {
        Ok(r) => r,
        // Reading a slice cannot fail; keep the type honest all the same.
        Err(e) => (
            Assembler::default(),
            Status {
                stopped: Some(e.to_string()),
                ..Default::default()
            },
        ),
    }
}

/// Reads an archive file in 64 KiB pieces (up to `max_terms` terms).
pub fn read_file(path: &Path, max_terms: Option<usize>) -> Result<(Assembler, Status)> {
    let io = |source| ArchiveError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::open(path).map_err(io)?;
    read_stream(&mut f, max_terms).map_err(io)
}

/// The one read loop: pulls 64 KiB at a time from `r` into the push decoder
/// and drains its events before reading more, so memory stays at one chunk.
pub fn read_stream(
    r: &mut impl std::io::Read,
    max_terms: Option<usize>,
) -> std::io::Result<(Assembler, Status)> {
    let mut d = Decoder::new();
    let mut a = Assembler::default();
    let mut status = Status::default();
    let mut buf = vec![0u8; 64 * 1024];
    let mut read = 0u64;
    'outer: loop {
        loop {
            // Enough terms; a read of none stops where the term chunks begin
            // (it still takes the geometry and the coarse level).
            if max_terms.is_some_and(|k| a.complete_terms() >= k && (k > 0 || at_terms(&d))) {
                break 'outer;
            }
            match d.next_event() {
                Ok(Some(Event::End)) => break 'outer,
                Ok(Some(ev)) => {
                    if let Err(e) = a.apply(ev) {
                        status.stopped = Some(e.to_string());
                        break 'outer;
                    }
                    status.prefix_bytes = d.position();
                }
                Ok(None) => break,
                Err(e) => {
                    status.stopped = Some(e.to_string());
                    break 'outer;
                }
            }
        }
        let n = r.read(&mut buf)?;
        if n == 0 {
            let want = match (d.header(), d.next_chunk()) {
                (Some(h), Some(i)) => d
                    .toc()
                    .get(i)
                    .map(|e| (e.name(), e.end()))
                    .unwrap_or(("end".into(), h.file_len)),
                (Some(h), None) => ("table of contents".into(), h.body_start()),
                _ => ("header".into(), HEADER_LEN as u64),
            };
            status.stopped = Some(format!(
                "truncated at byte {read}: the {} ends at byte {}",
                want.0, want.1
            ));
            break;
        }
        read += n as u64;
        d.push(&buf[..n]);
    }
    status.complete_terms = a.complete_terms();
    if let Some(h) = a.header() {
        status.declared_terms = h.terms as usize;
        status.declared_bytes = h.file_len;
    }
    Ok((a, status))
}

/// Whether the decoder has read its TOC and its next chunk is a term chunk
/// (or nothing is left).
fn at_terms(d: &Decoder) -> bool {
    !d.toc().is_empty()
        && d.next_chunk()
            .is_none_or(|i| d.toc().get(i).is_none_or(|e| e.kind == KIND_TERM))
}
