//! Like `decoder`, but first rewrites every checksum so that mutations reach
//! the chunk parsers instead of stopping at a CRC mismatch.
#![no_main]

use libfuzzer_sys::fuzz_target;
use lfm::archive::format::{HEADER_LEN, TOC_ENTRY_LEN};

fuzz_target!(|data: &[u8]| {
    let mut b = data.to_vec();
    if b.len() >= HEADER_LEN {
        let n = u32::from_le_bytes([b[16], b[17], b[18], b[19]]) as usize;
        let toc_end = HEADER_LEN + TOC_ENTRY_LEN * n.min(4096);
        if n <= 4096 && b.len() >= toc_end {
            for i in 0..n {
                let e = HEADER_LEN + TOC_ENTRY_LEN * i;
                let off = u64::from_le_bytes(b[e + 8..e + 16].try_into().unwrap_or([0; 8])) as usize;
                let len = u64::from_le_bytes(b[e + 16..e + 24].try_into().unwrap_or([0; 8])) as usize;
                if let Some(chunk) = off.checked_add(len).and_then(|end| b.get(off..end)) {
                    let crc = crc32c::crc32c(chunk);
                    b[e + 32..e + 36].copy_from_slice(&crc.to_le_bytes());
                }
            }
            let crc = crc32c::crc32c(&b[HEADER_LEN..toc_end]);
            b[20..24].copy_from_slice(&crc.to_le_bytes());
        }
        let crc = crc32c::crc32c(&b[..60]);
        b[60..64].copy_from_slice(&crc.to_le_bytes());
    }
    let (asm, _status) = lfm::archive::read_bytes(&b, None);
    let _ = asm.into_model();
    let _ = lfm::archive::validate_bytes(&b);
});
