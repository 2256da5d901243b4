//! Like `decoder`, but first rewrites every checksum so that mutations reach
//! the chunk parsers instead of stopping at a CRC mismatch.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod common;

fuzz_target!(|data: &[u8]| {
    let b = common::reseal(data);
    let (asm, _status) = lfm::archive::read_bytes(&b, None);
    let _ = asm.into_model();
    let _ = lfm::archive::validate_bytes(&b);
});
