//! Past decoding: whatever the decoder accepts (checksums resealed, so that
//! mutations reach every parser) is validated, inspected, assembled into a
//! model, given a BVH and rendered in one small view on the CPU at every term
//! count, as `lfm validate`, `inspect` and `eval` do, and laid out and packed
//! term slot by term slot for the GPU renderer as its feed does (without a
//! device). None may panic, and the packed slots hold the model's terms.
#![no_main]

use libfuzzer_sys::fuzz_target;

mod common;

fuzz_target!(|data: &[u8]| {
    common::exercise(&common::reseal(data));
});
