#![no_main]
//! Arbitrary bytes, fed in chunks of arbitrary sizes, never panic the decoders, and the
//! accounting always adds up.
use libfuzzer_sys::fuzz_target;
use protocol::{sdlog, StreamDecoder};

fuzz_target!(|data: &[u8]| {
    if data.is_empty() {
        return;
    }
    let step = (data[0] as usize % 31) + 1;
    let mut dec = StreamDecoder::new();
    let mut frames = 0u64;
    for c in data[1..].chunks(step) {
        dec.feed(c, |f| {
            assert!(f.payload.len() <= 240);
            frames += 1;
        });
    }
    let st = dec.finish();
    assert_eq!(st.frames, frames);
    assert_eq!(st.bytes_in, st.frame_bytes + st.skipped_bytes);
    let _ = sdlog::read_log(data, |_| {});
});
