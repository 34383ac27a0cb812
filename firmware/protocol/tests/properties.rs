//! Property tests: round trips and robustness of the decoders against arbitrary bytes.
use proptest::prelude::*;
use protocol::packet::{self, Payload, StreamDecoder, MAX_FRAME};
use protocol::sdlog::{self, BlockStatus};

/// One decoded frame: (stream offset, packet type, sequence number, payload).
type Frame = (u64, u8, u16, Vec<u8>);

fn decode(data: &[u8], chunks: &[usize]) -> (Vec<Frame>, protocol::StreamStats) {
    let mut dec = StreamDecoder::new();
    let mut out = Vec::new();
    let mut rest = data;
    let mut k = 0;
    while !rest.is_empty() {
        let n = if chunks.is_empty() {
            rest.len()
        } else {
            chunks[k % chunks.len()].clamp(1, rest.len())
        };
        k += 1;
        dec.feed(&rest[..n], |f| {
            out.push((f.offset, f.ptype, f.seq, f.payload.to_vec()))
        });
        rest = &rest[n..];
    }
    (out, dec.finish())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn frame_round_trip(ptype in any::<u8>(), seq in any::<u16>(), payload in proptest::collection::vec(any::<u8>(), 0..=240)) {
        let mut out = [0u8; MAX_FRAME];
        let n = packet::encode_frame(ptype, seq, &payload, &mut out).unwrap();
        prop_assert_eq!(n, 8 + payload.len());
        let (frames, st) = decode(&out[..n], &[]);
        prop_assert_eq!(frames.len(), 1);
        prop_assert_eq!(&frames[0], &(0u64, ptype, seq, payload.clone()));
        prop_assert_eq!(st.skipped_bytes, 0);
    }

    #[test]
    fn samples_round_trip(first in any::<u32>(), seq in any::<u16>(), rows in proptest::collection::vec(any::<[i16; 9]>(), 1..=13)) {
        let mut out = [0u8; MAX_FRAME];
        let n = packet::samples_frame(seq, first, &rows, &mut out).unwrap();
        let p = packet::decode_payload(0x20, &out[6..n - 2]).unwrap();
        match p {
            Payload::Samples(r) => {
                prop_assert_eq!(r.first_sample_index, first);
                prop_assert_eq!(r.iter().collect::<Vec<_>>(), rows);
            }
            _ => prop_assert!(false),
        }
    }

    #[test]
    fn garbage_never_panics_and_accounts(data in proptest::collection::vec(any::<u8>(), 0..2000),
                                         chunks in proptest::collection::vec(1usize..64, 0..8)) {
        let (frames, st) = decode(&data, &chunks);
        prop_assert_eq!(st.bytes_in, data.len() as u64);
        prop_assert_eq!(st.bytes_in, st.frame_bytes + st.skipped_bytes);
        prop_assert_eq!(st.frames as usize, frames.len());
        // chunking never changes the result
        let (frames2, st2) = decode(&data, &[]);
        prop_assert_eq!(frames, frames2);
        prop_assert_eq!(st, st2);
    }

    #[test]
    fn frames_survive_garbage(gaps in proptest::collection::vec(proptest::collection::vec(any::<u8>().prop_filter("no sync byte", |b| *b != 0x55), 0..50), 1..6),
                              chunks in proptest::collection::vec(1usize..300, 0..5)) {
        // good frames separated by garbage without 0x55 bytes are all found, at their offsets
        let mut data = Vec::new();
        let mut want = Vec::new();
        for (i, g) in gaps.iter().enumerate() {
            data.extend_from_slice(g);
            let rows = [[i as i16; 9]; 10];
            let mut out = [0u8; MAX_FRAME];
            let n = packet::samples_frame(i as u16, 10 * i as u32, &rows, &mut out).unwrap();
            want.push((data.len() as u64, 0x20u8, i as u16, out[6..n - 2].to_vec()));
            data.extend_from_slice(&out[..n]);
        }
        let (frames, st) = decode(&data, &chunks);
        prop_assert_eq!(frames, want);
        prop_assert_eq!(st.crc_errors, 0);
        prop_assert_eq!(st.skipped_bytes, gaps.iter().map(|g| g.len() as u64).sum::<u64>());
    }

    #[test]
    fn bit_flip_is_caught(rows in proptest::collection::vec(any::<[i16; 9]>(), 1..=13), bit in 0usize..(8 * 240)) {
        let mut out = [0u8; MAX_FRAME];
        let n = packet::samples_frame(1, 2, &rows, &mut out).unwrap();
        let bit = bit % (8 * (n - 2));
        let mut bad = out[..n].to_vec();
        bad[2 + bit / 8] ^= 1 << (bit % 8);
        let (frames, st) = decode(&bad, &[]);
        prop_assert!(frames.is_empty());
        prop_assert_eq!(st.skipped_bytes, n as u64);
    }

    #[test]
    fn block_round_trip(seq in any::<u32>(), first in any::<u32>(), rows in proptest::collection::vec(any::<[i16; 9]>(), 1..=27)) {
        let mut b = [0u8; 512];
        sdlog::encode_block(seq, first, &rows, &mut b);
        match sdlog::decode_block(&b) {
            BlockStatus::Good(blk) => {
                prop_assert_eq!((blk.seq, blk.first_sample_index, blk.count as usize), (seq, first, rows.len()));
                for (k, r) in rows.iter().enumerate() { prop_assert_eq!(&blk.sample(k), r); }
            }
            other => prop_assert!(false, "{:?}", other),
        }
    }

    #[test]
    fn log_reader_never_panics(data in proptest::collection::vec(any::<u8>(), 0..3000)) {
        let mut n = 0u64;
        if let Ok((_, st)) = sdlog::read_log(&data, |b| n += b.count as u64) {
            prop_assert_eq!(st.samples, n);
        }
    }
}
