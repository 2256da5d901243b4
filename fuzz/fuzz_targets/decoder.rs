//! Feeds arbitrary bytes, in arbitrary slicing, to the push decoder and the
//! validator: neither may panic, loop or allocate beyond the declared limits.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The first byte picks a slice size, so pushes of every granularity are tried.
    let step = data.first().map(|&b| b as usize % 97 + 1).unwrap_or(1);
    let mut d = lfm::archive::Decoder::new();
    let mut asm = lfm::archive::Assembler::default();
    for piece in data.chunks(step) {
        d.push(piece);
        while let Ok(Some(ev)) = d.next_event() {
            if matches!(ev, lfm::archive::Event::End) || asm.apply(ev).is_err() {
                break;
            }
        }
    }
    let _ = lfm::archive::validate_bytes(data);
    let _ = lfm::archive::inspect_bytes(data, true);
});
