//! The device logic driven as a platform would: commands in, packets and card operations out.
use device::dsp::{self, Fir};
use device::synth::Synth;
use device::{Config, Device, ProcessMode, RecordState, SdOp};
use protocol::packet::{self, error_code, Payload, StreamDecoder, MAX_FRAME};
use protocol::sdlog;
use protocol::Descriptor;

type Dev = Device<4096, 8>;

fn cmd(t: u8, seq: u16, payload: &[u8]) -> Vec<u8> {
    let mut out = [0u8; MAX_FRAME];
    let n = packet::encode_frame(t, seq, payload, &mut out).unwrap();
    out[..n].to_vec()
}

#[derive(Debug)]
struct F {
    ptype: u8,
    seq: u16,
    payload: Vec<u8>,
}

fn drain(d: &mut Dev, dec: &mut StreamDecoder) -> Vec<F> {
    let mut bytes = Vec::new();
    while let Some(b) = d.tx_pop() {
        bytes.push(b);
    }
    let mut out = Vec::new();
    dec.feed(&bytes, |f| {
        out.push(F {
            ptype: f.ptype,
            seq: f.seq,
            payload: f.payload.to_vec(),
        })
    });
    out
}

fn run(d: &mut Dev, s: &Synth, n: u32, ops: &mut Vec<SdOp>) {
    run_tx(d, s, n, ops, None);
}

/// Run `n` sample periods; with `tx`, drain the UART queue every period into it.
fn run_tx(d: &mut Dev, s: &Synth, n: u32, ops: &mut Vec<SdOp>, mut tx: Option<&mut Vec<u8>>) {
    for _ in 0..n {
        if let Some(buf) = tx.as_deref_mut() {
            while let Some(b) = d.tx_pop() {
                buf.push(b);
            }
        }
        let i = d.sample_index();
        let ev = d.on_sample(Some(s.sample(i)));
        if ev.tx_ready {
            d.transmit();
        }
        while let Some(op) = d.sd_pop() {
            let is_block = matches!(op, SdOp::Block(_));
            ops.push(op);
            d.sd_result(is_block, true);
        }
    }
}

fn setup() -> (Dev, Synth, StreamDecoder) {
    let desc = Descriptor::thesis_default();
    (
        Dev::new(Config::new(desc)),
        Synth::new(&desc, 1),
        StreamDecoder::new(),
    )
}

fn acked(f: &F, t: u8, seq: u16) -> bool {
    matches!(packet::decode_payload(f.ptype, &f.payload), Ok(Payload::Ack { acked_type, acked_seq }) if acked_type == t && acked_seq == seq)
}

#[test]
fn transmit_streams_10_samples_per_packet_without_gaps() {
    let (mut d, s, mut dec) = setup();
    let mut ops = Vec::new();
    run(&mut d, &s, 37, &mut ops); // some time passes before the host connects
    d.on_rx(&cmd(0x03, 7, &[]));
    let f = drain(&mut d, &mut dec);
    assert_eq!(f.len(), 1);
    assert!(acked(&f[0], 0x03, 7));
    let mut bytes = Vec::new();
    run_tx(&mut d, &s, 500, &mut ops, Some(&mut bytes));
    d.on_rx(&cmd(0x02, 8, &[]));
    while let Some(b) = d.tx_pop() {
        bytes.push(b);
    }
    let mut frames = Vec::new();
    dec.feed(&bytes, |f| {
        frames.push(F {
            ptype: f.ptype,
            seq: f.seq,
            payload: f.payload.to_vec(),
        })
    });
    assert!(acked(frames.last().unwrap(), 0x02, 8));
    let mut idx = Vec::new();
    let mut status = 0;
    for f in &frames {
        match packet::decode_payload(f.ptype, &f.payload).unwrap() {
            Payload::Samples(r) => {
                assert_eq!(r.count, 10);
                for (k, smp) in r.iter().enumerate() {
                    let i = r.first_sample_index + k as u32;
                    assert_eq!(smp, s.sample(i), "sample {i}");
                    idx.push(i);
                }
            }
            Payload::Status(st) => {
                status += 1;
                assert_eq!(st.dropped_samples, 0);
                assert_eq!(st.state & 0x02, 0x02);
            }
            Payload::Ack { .. } => {}
            p => panic!("unexpected {p:?}"),
        }
    }
    assert_eq!(idx, (37..537).collect::<Vec<_>>());
    assert_eq!(status, 5);
    // sequence numbers: one counter, consecutive
    assert_eq!(frames[0].seq, f[0].seq + 1);
    for w in frames.windows(2) {
        assert_eq!(w[1].seq, w[0].seq.wrapping_add(1));
    }
    assert_eq!(dec.stats.skipped_bytes, 0);
    // no more data after STOP_TRANSMIT
    run(&mut d, &s, 50, &mut ops);
    assert!(drain(&mut d, &mut dec).is_empty());
}

#[test]
fn every_command_is_answered() {
    let (mut d, s, mut dec) = setup();
    let mut ops = Vec::new();
    run(&mut d, &s, 10, &mut ops);
    let mut stream = Vec::new();
    stream.extend(cmd(0x05, 1, &[])); // GET_INFO
    stream.extend(cmd(0x06, 2, &1_765_555_200_000_000_000i64.to_le_bytes())); // TIME_SYNC
    stream.extend(cmd(0x04, 3, &[1])); // COMPUTE_ORIENTATION on
    stream.extend(cmd(0x04, 4, &[7])); // bad value
    stream.extend(cmd(0x03, 5, &[1, 2])); // START_TRANSMIT with a payload: bad payload
    stream.extend(cmd(0x42, 6, &[])); // unknown type
    stream.extend(cmd(0x20, 7, &[0; 23])); // a device-to-host type sent to the device
    stream.extend([0x55, 0x0E, 0x01, 0x02]); // garbage
    stream.extend(cmd(0x00, 8, &[])); // STOP_RECORD while idle: still ACKed
    d.on_rx(&stream);
    let f = drain(&mut d, &mut dec);
    assert_eq!(f.len(), 8, "{f:?}");
    match packet::decode_payload(f[0].ptype, &f[0].payload).unwrap() {
        Payload::DeviceInfo {
            descriptor,
            sample_index,
            state,
        } => {
            assert_eq!(descriptor, Descriptor::thesis_default());
            assert_eq!((sample_index, state), (10, 0));
        }
        p => panic!("{p:?}"),
    }
    match packet::decode_payload(f[1].ptype, &f[1].payload).unwrap() {
        Payload::TimeSyncReply {
            host_time_ns,
            sample_index,
        } => {
            assert_eq!(
                (host_time_ns, sample_index),
                (1_765_555_200_000_000_000, 10)
            )
        }
        p => panic!("{p:?}"),
    }
    assert_eq!(
        d.start_time_ns(),
        (1_765_555_200_000_000_000 - 10 * 10_000_000, true)
    );
    assert!(acked(&f[2], 0x04, 3));
    assert_eq!(d.mode, ProcessMode::ComputeOrientation);
    let err = |f: &F| match packet::decode_payload(f.ptype, &f.payload).unwrap() {
        Payload::Error {
            code,
            offending_type,
            offending_seq,
        } => (code, offending_type, offending_seq),
        p => panic!("{p:?}"),
    };
    assert_eq!(err(&f[3]), (error_code::BAD_PAYLOAD, 0x04, 4));
    assert_eq!(err(&f[4]), (error_code::BAD_PAYLOAD, 0x03, 5));
    assert_eq!(err(&f[5]), (error_code::UNKNOWN_COMMAND, 0x42, 6));
    assert_eq!(err(&f[6]), (error_code::UNKNOWN_COMMAND, 0x20, 7));
    assert!(acked(&f[7], 0x00, 8));
    assert_eq!(d.rx_stats().crc_errors, 1);
}

#[test]
fn no_card_means_sd_failure() {
    let desc = Descriptor::thesis_default();
    let mut cfg = Config::new(desc);
    cfg.has_storage = false;
    let mut d = Dev::new(cfg);
    let mut dec = StreamDecoder::new();
    d.on_rx(&cmd(0x01, 3, &[]));
    let f = drain(&mut d, &mut dec);
    assert_eq!(
        packet::decode_payload(f[0].ptype, &f[0].payload).unwrap(),
        Payload::Error {
            code: 3,
            offending_type: 1,
            offending_seq: 3
        }
    );
    assert_eq!(d.record, RecordState::Idle);
}

#[test]
fn receive_timeout_recovers_a_command_after_a_stray_header() {
    let (mut d, s, mut dec) = setup();
    let mut ops = Vec::new();
    // a stray sync + length 200 header: the decoder waits for 208 bytes ...
    let mut stream = vec![0x55, 0x0E, 200, 0x03, 0, 0];
    stream.extend(cmd(0x03, 9, &[]));
    d.on_rx(&stream);
    assert!(drain(&mut d, &mut dec).is_empty());
    // ... until the receive time-out gives up the candidate and finds the real command inside
    run(&mut d, &s, 6, &mut ops);
    let f = drain(&mut d, &mut dec);
    assert!(acked(&f[0], 0x03, 9), "{f:?}");
    assert!(d.is_transmitting());
    assert_eq!(d.rx_stats().timeouts, 1);
}

fn collect_files(ops: &[SdOp]) -> Vec<Vec<u8>> {
    let mut files: Vec<Vec<u8>> = Vec::new();
    let mut open = false;
    for op in ops {
        match op {
            SdOp::Open { header, .. } => {
                assert!(!open);
                open = true;
                files.push(header.to_vec());
            }
            SdOp::Block(b) => {
                assert!(open);
                files.last_mut().unwrap().extend_from_slice(b);
            }
            SdOp::Close => {
                assert!(open);
                open = false;
            }
        }
    }
    assert!(!open);
    files
}

#[test]
fn recording_writes_a_readable_log_split_across_files() {
    let desc = Descriptor::thesis_default();
    let mut cfg = Config::new(desc);
    cfg.blocks_per_file = 4;
    let mut d = Dev::new(cfg);
    let s = Synth::new(&desc, 1);
    let mut dec = StreamDecoder::new();
    let mut ops = Vec::new();
    run(&mut d, &s, 5, &mut ops);
    d.on_rx(&cmd(0x06, 1, &1_700_000_000_000_000_000i64.to_le_bytes()));
    d.on_rx(&cmd(0x01, 2, &[]));
    run(&mut d, &s, 300, &mut ops);
    d.on_rx(&cmd(0x00, 3, &[]));
    run(&mut d, &s, 10, &mut ops);
    let f = drain(&mut d, &mut dec);
    assert_eq!(f.len(), 3);
    assert!(acked(&f[1], 0x01, 2) && acked(&f[2], 0x00, 3));
    let files = collect_files(&ops);
    // 300 samples = 11 full blocks + 3: 12 blocks, 4 per file
    assert_eq!(files.len(), 3);
    let mut all = Vec::new();
    let mut seqs = Vec::new();
    let mut session = None;
    for (k, file) in files.iter().enumerate() {
        let (h, st) = sdlog::read_log(file, |b| {
            seqs.push(b.seq);
            for j in 0..b.count as usize {
                all.push((b.first_sample_index + j as u32, b.sample(j)));
            }
        })
        .unwrap();
        assert_eq!(h.file_index as usize, k);
        assert_eq!(h.first_block_seq, 4 * k as u32);
        assert_eq!(h.flags, sdlog::FLAG_TIME_SYNCED);
        assert_eq!(h.start_time_ns, 1_700_000_000_000_000_000 - 5 * 10_000_000);
        assert_eq!(*session.get_or_insert(h.session_id), h.session_id);
        assert_eq!((st.bad_blocks, st.truncated_bytes), (0, 0));
    }
    assert_eq!(seqs, (0..12).collect::<Vec<_>>());
    assert_eq!(all.len(), 300);
    for (i, smp) in all {
        assert_eq!(smp, s.sample(i));
    }
    assert_eq!(d.counters.sd_blocks_written, 12);
}

#[test]
fn fir_matches_the_thesis_design() {
    let fir = Fir::<1>::thesis(100.0);
    let h = fir.taps();
    assert_eq!(h.len(), 29);
    // linear phase: symmetric taps
    for k in 0..29 {
        assert!((h[k] - h[28 - k]).abs() < 1e-7);
    }
    let gain = |f: f32| {
        let (mut re, mut im) = (0.0f64, 0.0f64);
        for (k, &c) in h.iter().enumerate() {
            let w = 2.0 * std::f64::consts::PI * f as f64 / 100.0 * k as f64;
            re += c as f64 * w.cos();
            im -= c as f64 * w.sin();
        }
        (re * re + im * im).sqrt()
    };
    assert!((gain(0.0) - 1.0).abs() < 1e-5);
    assert!(gain(2.0) > 0.95, "{}", gain(2.0));
    assert!((gain(6.0) - 0.5).abs() < 0.06, "6 Hz: {}", gain(6.0));
    for f in [11.0f32, 15.0, 25.0, 40.0] {
        assert!(gain(f) < 0.01, "{f} Hz: {} (>-40 dB)", gain(f));
    }
    // group delay of 14 samples = 140 ms (thesis Figure 4.14): a step reaches half at 14
    let mut fir = Fir::<1>::thesis(100.0);
    fir.push([0.0]);
    let ys: Vec<f32> = (0..40).map(|_| fir.push([1.0])[0]).collect();
    assert!(ys[13] < 0.5 && ys[14] >= 0.5, "{ys:?}");
}

#[test]
fn orientation_filter_tracks_the_synthetic_motion() {
    let desc = Descriptor::thesis_default();
    let s = Synth::new(&desc, 3);
    let mut d = Dev::new(Config::new(desc));
    d.on_rx(&cmd(0x04, 1, &[1]));
    let mut worst = 0.0f32;
    let mut sum = 0.0f64;
    let mut n = 0;
    for i in 0..6000u32 {
        let q = d.orientation_step(&s.sample(i));
        if i < 1000 {
            continue;
        }
        // truth, 14 samples (the FIR delay) earlier for accel/mag-driven parts is not
        // compensated: the gyro prediction keeps the estimate current
        let t = dsp::quat_from_rpy(s.rpy(i));
        let qf = q.map(|v| v as f32 / 16384.0);
        let dot = (0..4).map(|k| qf[k] * t[k]).sum::<f32>().abs().min(1.0);
        let err = 2.0 * dot.acos().to_degrees();
        worst = worst.max(err);
        sum += err as f64;
        n += 1;
    }
    let mean = sum / n as f64;
    println!("orientation error: mean {mean:.2} deg, worst {worst:.2} deg");
    assert!(mean < 2.5, "mean {mean}");
    assert!(worst < 5.0, "worst {worst}");
}

#[test]
fn orientation_mode_streams_orientation_packets() {
    let (mut d, s, mut dec) = setup();
    let mut ops = Vec::new();
    d.on_rx(&cmd(0x04, 1, &[1]));
    d.on_rx(&cmd(0x03, 2, &[]));
    run(&mut d, &s, 30, &mut ops);
    let f = drain(&mut d, &mut dec);
    let n = f.iter().filter(|f| f.ptype == 0x21).count();
    assert_eq!(n, 3);
    let o = f.iter().find(|f| f.ptype == 0x21).unwrap();
    match packet::decode_payload(o.ptype, &o.payload).unwrap() {
        Payload::Orientation(r) => assert_eq!((r.first_sample_index, r.count), (0, 10)),
        p => panic!("{p:?}"),
    }
}

#[test]
fn a_failed_sensor_read_is_a_gap_not_a_value() {
    let (mut d, s, mut dec) = setup();
    d.on_rx(&cmd(0x03, 1, &[]));
    let mut got = Vec::new();
    for i in 0..40u32 {
        let ev = d.on_sample(if i == 15 { None } else { Some(s.sample(i)) });
        if ev.tx_ready {
            d.transmit();
        }
    }
    d.on_rx(&cmd(0x02, 2, &[]));
    for f in drain(&mut d, &mut dec) {
        if let Ok(Payload::Samples(r)) = packet::decode_payload(f.ptype, &f.payload) {
            for k in 0..r.count as u32 {
                got.push(r.first_sample_index + k);
            }
        }
    }
    let want: Vec<u32> = (0..40).filter(|&i| i != 15).collect();
    assert_eq!(got, want);
}

mod props {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Any sequence of CRC-valid frames, with garbage between them, gets exactly one answer
        /// per frame, in order, and the device never panics or streams a gap.
        #[test]
        fn every_frame_gets_exactly_one_answer(
            cmds in proptest::collection::vec((0u8..0x30, proptest::collection::vec(any::<u8>(), 0..10),
                                               proptest::collection::vec(any::<u8>().prop_filter("no sync", |b| *b != 0x55), 0..6),
                                               0u32..15), 1..25)
        ) {
            let desc = Descriptor::thesis_default();
            let mut d = Dev::new(Config::new(desc));
            let s = Synth::new(&desc, 2);
            let mut ops = Vec::new();
            let mut bytes = Vec::new();
            for (k, (t, p, garbage, wait)) in cmds.iter().enumerate() {
                let mut stream = garbage.clone();
                stream.extend(cmd(*t, k as u16, p));
                d.on_rx(&stream);
                run_tx(&mut d, &s, *wait, &mut ops, Some(&mut bytes));
            }
            run_tx(&mut d, &s, 1, &mut ops, Some(&mut bytes));
            let mut dec = StreamDecoder::new();
            let mut answers = Vec::new();
            let mut idx = Vec::new();
            dec.feed(&bytes, |f| match packet::decode_payload(f.ptype, f.payload) {
                Ok(Payload::Ack { acked_seq, .. }) => answers.push(acked_seq),
                Ok(Payload::Error { offending_seq, .. }) => answers.push(offending_seq),
                Ok(Payload::DeviceInfo { .. }) | Ok(Payload::TimeSyncReply { .. }) => answers.push(u16::MAX),
                Ok(Payload::Samples(r)) => idx.extend((0..r.count as u32).map(|j| r.first_sample_index + j)),
                Ok(Payload::Orientation(r)) => idx.extend((0..r.count as u32).map(|j| r.first_sample_index + j)),
                _ => {}
            });
            prop_assert_eq!(dec.stats.skipped_bytes, 0);
            prop_assert_eq!(answers.len(), cmds.len());
            for (k, a) in answers.iter().enumerate() {
                prop_assert!(*a == k as u16 || *a == u16::MAX);
            }
            prop_assert_eq!(d.counters.tx_overflows, 0);
            // streamed samples are consecutive within each transmit period
            for w in idx.windows(2) {
                prop_assert!(w[1] > w[0]);
            }
        }
    }
}

#[test]
fn tilt_forms_euler_is_exact_and_thesis_is_eq_11_as_printed() {
    // gravity seen by a sensor at roll = pitch = 30 deg (q = Rz Ry Rx): a = g (-sin p, sin r cos p, cos r cos p)
    let (r, p) = (30f32.to_radians(), 30f32.to_radians());
    let a = [-p.sin(), r.sin() * p.cos(), r.cos() * p.cos()].map(|v| v * 9.81);
    let (re, pe) = dsp::accel_roll_pitch(a, dsp::Tilt::Euler);
    assert!((re - r).abs() < 1e-5 && (pe - p).abs() < 1e-5, "{re} {pe}");
    let (rt, pt) = dsp::accel_roll_pitch(a, dsp::Tilt::Thesis);
    // eq. (11): atan(a_y / sqrt(a_x^2 + a_z^2)) = asin(sin r cos p) = 25.66 deg; eq. (12) = pitch
    assert!(
        (rt.to_degrees() - 25.659).abs() < 0.01,
        "{}",
        rt.to_degrees()
    );
    assert!((pt - p).abs() < 1e-5);
}
