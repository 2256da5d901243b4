//! The head of an archive: header, TOC and manifest, read in one small
//! request for archives of up to about 300 chunks (spec: *Prefetch budget*),
//! by whatever reads the bytes (a file, an HTTP client, the server's cache).

use super::ArchiveError;
use super::format::*;

/// Reads the leading bytes that hold the header, the TOC and the manifest
/// through `read_at(offset, len)`, which may return fewer bytes at the end of
/// the data: two or three small reads, whatever the archive's size (one
/// [`PREFETCH`] read for archives of up to about 300 chunks).
/// Its errors are the reader's own (a file's, a URL's) or the header's.
pub fn read_head<E: From<ArchiveError>>(
    mut read_at: impl FnMut(u64, u64) -> Result<Vec<u8>, E>,
) -> Result<Vec<u8>, E> {
    let mut bytes = read_at(0, PREFETCH as u64)?;
    let mut extend = |bytes: &mut Vec<u8>, to: u64| -> Result<(), E> {
        let have = bytes.len() as u64;
        if to > have {
            let more = read_at(have, to - have)?;
            bytes.extend_from_slice(&more);
        }
        Ok(())
    };
    let h = Header::parse(&bytes)?;
    extend(&mut bytes, h.body_start())?;
    if let Some(first) = bytes
        .get(HEADER_LEN..HEADER_LEN + TOC_ENTRY_LEN)
        .map(TocEntry::parse)
    {
        // The manifest is the first chunk; a corrupt TOC is the decoder's to report.
        if first.kind == KIND_MANIFEST && first.stored_len <= MAX_CHUNK_LEN {
            extend(&mut bytes, first.end())?;
        }
    }
    Ok(bytes)
}
