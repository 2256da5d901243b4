//! Past decoding: whatever the decoder accepts (checksums resealed, so that
//! mutations reach every parser) is validated, inspected, assembled into a
//! model, given a BVH and rendered in one small view on the CPU at every term
//! count, as `lfm validate`, `inspect` and `eval` do. None may panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod common;

fuzz_target!(|data: &[u8]| {
    common::exercise(&common::reseal(data));
});
