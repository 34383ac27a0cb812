//! The shared test vectors (`schemas/vectors/*.json`, read at test time) against this crate.
//! The Python codec is tested against the same files (tests/foundation, tests/firmware).
use protocol::packet::{self, Payload, StreamDecoder};
use protocol::sdlog::{self, HeaderError};
use protocol::{crc16, crc32, descriptor::field_str, Descriptor};
use serde_json::Value;
use std::path::PathBuf;

fn load(name: &str) -> Value {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../schemas/vectors")
        .join(name);
    let text =
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("cannot read {}: {e}", p.display()));
    serde_json::from_str(&text).unwrap()
}

fn unhex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn opt(v: &Value) -> Option<u64> {
    v.as_u64()
}

fn check_descriptor(d: &Descriptor, want: &Value, ctx: &str) {
    assert_eq!(
        field_str(&d.device_id),
        want["device_id"].as_str().unwrap(),
        "{ctx}"
    );
    assert_eq!(
        field_str(&d.firmware_version),
        want["firmware_version"].as_str().unwrap(),
        "{ctx}"
    );
    assert_eq!(
        d.protocol_version as u64,
        want["protocol_version"].as_u64().unwrap(),
        "{ctx}"
    );
    assert_eq!(
        d.log_format_version as u64,
        want["log_format_version"].as_u64().unwrap(),
        "{ctx}"
    );
    assert_eq!(
        d.sample_rate_mhz as u64,
        want["sample_rate_mhz"].as_u64().unwrap(),
        "{ctx}"
    );
    assert_eq!(
        d.accel_range_g as u64,
        want["accel_range_g"].as_u64().unwrap(),
        "{ctx}"
    );
    assert_eq!(
        d.mag_range_mgauss as u64,
        want["mag_range_mgauss"].as_u64().unwrap(),
        "{ctx}"
    );
    for k in 0..3 {
        assert_eq!(
            d.gyro_range_dps[k] as u64,
            want["gyro_range_dps"][k].as_u64().unwrap(),
            "{ctx}"
        );
        // the vectors hold the float32 values exactly (as decimal of the f64 widening)
        assert_eq!(
            d.accel_sens[k] as f64,
            want["accel_sens"][k].as_f64().unwrap(),
            "{ctx}"
        );
        assert_eq!(
            d.gyro_sens[k] as f64,
            want["gyro_sens"][k].as_f64().unwrap(),
            "{ctx}"
        );
        assert_eq!(
            d.mag_sens[k] as f64,
            want["mag_sens"][k].as_f64().unwrap(),
            "{ctx}"
        );
    }
}

fn check_fields(ptype: u8, payload: &[u8], want: &Value, ctx: &str) {
    let p = packet::decode_payload(ptype, payload).unwrap_or_else(|e| panic!("{ctx}: {e:?}"));
    let u = |k: &str| {
        want[k]
            .as_u64()
            .unwrap_or_else(|| panic!("{ctx}: field {k}"))
    };
    let i = |k: &str| want[k].as_i64().unwrap();
    match p {
        Payload::StopRecord
        | Payload::StartRecord
        | Payload::StopTransmit
        | Payload::StartTransmit
        | Payload::GetInfo => {
            assert!(want.as_object().unwrap().is_empty(), "{ctx}")
        }
        Payload::ComputeOrientation { enable } => assert_eq!(enable as u64, u("enable")),
        Payload::TimeSync { host_time_ns } => assert_eq!(host_time_ns, i("host_time_ns")),
        Payload::Error {
            code,
            offending_type,
            offending_seq,
        } => {
            assert_eq!(
                (code as u64, offending_type as u64, offending_seq as u64),
                (u("code"), u("offending_type"), u("offending_seq"))
            )
        }
        Payload::Ack {
            acked_type,
            acked_seq,
        } => assert_eq!(
            (acked_type as u64, acked_seq as u64),
            (u("acked_type"), u("acked_seq"))
        ),
        Payload::TimeSyncReply {
            host_time_ns,
            sample_index,
        } => {
            assert_eq!(
                (host_time_ns, sample_index as u64),
                (i("host_time_ns"), u("sample_index"))
            )
        }
        Payload::Status(s) => {
            assert_eq!(s.sample_index as u64, u("sample_index"));
            assert_eq!(s.state as u64, u("state"));
            assert_eq!(s.battery_mv as u64, u("battery_mv"));
            assert_eq!(s.dropped_samples as u64, u("dropped_samples"));
            assert_eq!(s.sd_blocks_written as u64, u("sd_blocks_written"));
            assert_eq!(s.sd_errors as u64, u("sd_errors"));
        }
        Payload::DeviceInfo {
            descriptor,
            sample_index,
            state,
        } => {
            check_descriptor(&descriptor, &want["descriptor"], ctx);
            assert_eq!(
                (sample_index as u64, state as u64),
                (u("sample_index"), u("state"))
            );
        }
        Payload::Samples(r) => {
            assert_eq!(r.first_sample_index as u64, u("first_sample_index"));
            assert_eq!(r.count as u64, u("count"));
            let rows: Vec<Vec<i64>> = r
                .iter()
                .map(|s| s.iter().map(|&v| v as i64).collect())
                .collect();
            let want_rows: Vec<Vec<i64>> = serde_json::from_value(want["samples"].clone()).unwrap();
            assert_eq!(rows, want_rows, "{ctx}");
        }
        Payload::Orientation(r) => {
            assert_eq!(r.first_sample_index as u64, u("first_sample_index"));
            assert_eq!(r.count as u64, u("count"));
            for k in 0..r.count as usize {
                let q = r.quat_q14(k);
                for j in 0..4 {
                    assert_eq!(
                        q[j] as f64 / 16384.0,
                        want["quaternions"][k][j].as_f64().unwrap(),
                        "{ctx}"
                    );
                }
            }
        }
    }
}

#[test]
fn crc_check_values_from_vectors() {
    let p = load("packets.json");
    assert_eq!(
        crc16(p["crc16_check"]["input_ascii"].as_str().unwrap().as_bytes()) as u64,
        p["crc16_check"]["crc"].as_u64().unwrap()
    );
    let s = load("sdlog.json");
    assert_eq!(
        crc32(s["crc32_check"]["input_ascii"].as_str().unwrap().as_bytes()) as u64,
        s["crc32_check"]["crc"].as_u64().unwrap()
    );
}

struct Got {
    offset: u64,
    ptype: u8,
    seq: u16,
    payload: Vec<u8>,
}

fn decode_all(data: &[u8], chunk: usize) -> (Vec<Got>, protocol::StreamStats) {
    let mut dec = StreamDecoder::new();
    let mut got = Vec::new();
    for c in data.chunks(chunk.max(1)) {
        dec.feed(c, |f| {
            got.push(Got {
                offset: f.offset,
                ptype: f.ptype,
                seq: f.seq,
                payload: f.payload.to_vec(),
            })
        });
    }
    let st = dec.finish_with(|f| {
        got.push(Got {
            offset: f.offset,
            ptype: f.ptype,
            seq: f.seq,
            payload: f.payload.to_vec(),
        })
    });
    (got, st)
}

#[test]
fn packet_vectors() {
    let p = load("packets.json");
    let vectors = p["vectors"].as_array().unwrap();
    assert!(vectors.len() >= 20);
    for v in vectors {
        let name = v["name"].as_str().unwrap();
        let data = unhex(v["hex"].as_str().unwrap());
        // whole stream, byte by byte and in odd-sized chunks: same result
        for chunk in [data.len().max(1), 1, 7] {
            let ctx = format!("{name} (chunk {chunk})");
            let (got, st) = decode_all(&data, chunk);
            let want = v["expect"]["frames"].as_array().unwrap();
            assert_eq!(got.len(), want.len(), "{ctx}: frame count");
            for (g, w) in got.iter().zip(want) {
                assert_eq!(g.offset, w["offset"].as_u64().unwrap(), "{ctx}");
                assert_eq!(g.ptype as u64, w["type"].as_u64().unwrap(), "{ctx}");
                assert_eq!(g.seq as u64, w["seq"].as_u64().unwrap(), "{ctx}");
                assert_eq!(hex(&g.payload), w["payload_hex"].as_str().unwrap(), "{ctx}");
                if let Some(f) = w.get("fields").filter(|f| !f.is_null()) {
                    check_fields(g.ptype, &g.payload, f, &ctx);
                    // and our encoder makes exactly these bytes
                    let mut out = [0u8; packet::MAX_FRAME];
                    let n = packet::encode_frame(g.ptype, g.seq, &g.payload, &mut out).unwrap();
                    assert_eq!(
                        &out[..n],
                        &data[g.offset as usize..g.offset as usize + n],
                        "{ctx}: re-encode"
                    );
                }
            }
            let ws = &v["expect"]["stats"];
            let u = |k: &str| ws[k].as_u64().unwrap();
            assert_eq!(st.bytes_in, u("bytes_in"), "{ctx}: bytes_in");
            assert_eq!(st.frames, u("frames"), "{ctx}: frames");
            assert_eq!(st.frame_bytes, u("frame_bytes"), "{ctx}: frame_bytes");
            assert_eq!(st.skipped_bytes, u("skipped_bytes"), "{ctx}: skipped_bytes");
            assert_eq!(st.crc_errors, u("crc_errors"), "{ctx}: crc_errors");
            assert_eq!(st.length_errors, u("length_errors"), "{ctx}: length_errors");
            assert_eq!(st.unknown_type, u("unknown_type"), "{ctx}: unknown_type");
            assert_eq!(
                st.truncated_tail_bytes,
                u("truncated_tail_bytes"),
                "{ctx}: truncated_tail_bytes"
            );
            assert_eq!(st.resyncs, u("resyncs"), "{ctx}: resyncs");
            assert_eq!(
                st.first_problem_offset,
                opt(&ws["first_problem_offset"]),
                "{ctx}: first_problem_offset"
            );
            assert_eq!(
                st.bytes_in,
                st.frame_bytes + st.skipped_bytes,
                "{ctx}: accounting"
            );
        }
    }
}

#[test]
fn typed_encoders_match_vectors() {
    let p = load("packets.json");
    let by_name = |n: &str| {
        let v = p["vectors"]
            .as_array()
            .unwrap()
            .iter()
            .find(|v| v["name"] == n)
            .unwrap();
        unhex(v["hex"].as_str().unwrap())
    };
    let mut out = [0u8; packet::MAX_FRAME];
    let n = packet::ack_frame(8, 3, 12, &mut out).unwrap();
    assert_eq!(&out[..n], &by_name("ack")[..]);
    let n = packet::error_frame(7, 1, 0x42, 7, &mut out).unwrap();
    assert_eq!(&out[..n], &by_name("error")[..]);
    let n = packet::time_sync_reply_frame(9, 1765555200123456789, 4242, &mut out).unwrap();
    assert_eq!(&out[..n], &by_name("time_sync_reply")[..]);
    let st = packet::Status {
        sample_index: 1000,
        state: 3,
        battery_mv: 3700,
        dropped_samples: 2,
        sd_blocks_written: 37,
        sd_errors: 0,
    };
    let n = packet::status_frame(10, &st, &mut out).unwrap();
    assert_eq!(&out[..n], &by_name("status")[..]);
    let rows = [
        [0, 1, 2, 3, 4, 5, 6, 7, 8],
        [-1, -32768, 32767, 0, 256, -256, 1000, -1000, 5],
        [200, 201, 202, 203, 204, 205, 206, 207, 208],
    ];
    let n = packet::samples_frame(513, 5000, &rows, &mut out).unwrap();
    assert_eq!(&out[..n], &by_name("samples_3")[..]);
    let n = packet::orientation_frame(3, 77, &[[16384, 0, 0, 0], [11585, 11585, 0, 0]], &mut out)
        .unwrap();
    assert_eq!(&out[..n], &by_name("orientation_2")[..]);
    // DEVICE_INFO: the vector's descriptor (rounded sensitivities), re-encoded from its fields
    let di = by_name("device_info");
    let d = Descriptor::decode(&di[6..]).unwrap();
    let n = packet::device_info_frame(9, &d, 123, 2, &mut out).unwrap();
    assert_eq!(&out[..n], &by_name("device_info")[..]);
}

#[test]
fn sdlog_vectors() {
    let s = load("sdlog.json");
    for v in s["vectors"].as_array().unwrap() {
        let name = v["name"].as_str().unwrap();
        let data = unhex(v["hex"].as_str().unwrap());
        let e = &v["expect"];
        let mut blocks = Vec::new();
        let mut samples: Vec<Vec<i64>> = Vec::new();
        let mut first_index = None;
        let r = sdlog::read_log(&data, |b| {
            blocks.push((b.seq as u64, b.first_sample_index as u64, b.count as u64));
            first_index.get_or_insert(b.first_sample_index as u64);
            for k in 0..b.count as usize {
                samples.push(b.sample(k).iter().map(|&x| x as i64).collect());
            }
        });
        if let Some(err) = e.get("error") {
            let got = r.expect_err(name);
            let kind = match got {
                HeaderError::Short(_) => "short",
                HeaderError::Magic => "magic",
                HeaderError::Version(_) => "version",
                HeaderError::Crc => "crc",
                HeaderError::Sizes(..) => "sizes",
            };
            assert_eq!(kind, err.as_str().unwrap(), "{name}");
            continue;
        }
        let (h, st) = r.unwrap_or_else(|e| panic!("{name}: {e:?}"));
        let wh = &e["header"];
        assert_eq!(
            h.format_version as u64,
            wh["format_version"].as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(
            h.session_id as u64,
            wh["session_id"].as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(
            h.file_index as u64,
            wh["file_index"].as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(
            h.start_time_ns,
            wh["start_time_ns"].as_i64().unwrap(),
            "{name}"
        );
        assert_eq!(
            h.first_block_seq as u64,
            wh["first_block_seq"].as_u64().unwrap(),
            "{name}"
        );
        assert_eq!(h.flags as u64, wh["flags"].as_u64().unwrap(), "{name}");
        check_descriptor(&h.descriptor, &wh["descriptor"], name);
        // our header encoder reproduces the vector's header bytes
        assert_eq!(&h.encode()[..], &data[..512], "{name}: header re-encode");
        let wb: Vec<(u64, u64, u64)> = e["blocks"]
            .as_array()
            .unwrap()
            .iter()
            .map(|b| {
                (
                    b["seq"].as_u64().unwrap(),
                    b["first_sample_index"].as_u64().unwrap(),
                    b["count"].as_u64().unwrap(),
                )
            })
            .collect();
        assert_eq!(blocks, wb, "{name}");
        let ws: Vec<Vec<i64>> = serde_json::from_value(e["samples"].clone()).unwrap();
        assert_eq!(samples, ws, "{name}");
        assert_eq!(first_index, e["sample_index_first"].as_u64(), "{name}");
        let es = &e["stats"];
        let u = |k: &str| es[k].as_u64().unwrap();
        assert_eq!(
            (
                st.blocks,
                st.bad_blocks,
                st.empty_blocks,
                st.truncated_bytes,
                st.samples
            ),
            (
                u("blocks"),
                u("bad_blocks"),
                u("empty_blocks"),
                u("truncated_bytes"),
                u("samples")
            ),
            "{name}"
        );
        assert_eq!(
            st.first_problem_offset,
            opt(&es["first_problem_offset"]),
            "{name}"
        );
    }
}

#[test]
fn block_encoder_matches_vector() {
    let s = load("sdlog.json");
    let v = s["vectors"]
        .as_array()
        .unwrap()
        .iter()
        .find(|v| v["name"] == "three_blocks")
        .unwrap();
    let data = unhex(v["hex"].as_str().unwrap());
    let rows = |first: i32, n: i32| -> Vec<[i16; 9]> {
        (0..n)
            .map(|k| core::array::from_fn(|j| (((first + k) % 1000) - 500 + j as i32) as i16))
            .collect()
    };
    let mut asm = sdlog::BlockAssembler::new(0);
    let mut out = [0u8; 512];
    let mut file = data[..512].to_vec();
    for (i, s) in rows(0, 64).iter().enumerate() {
        if asm.push(i as u32, *s, &mut out) == 1 {
            file.extend_from_slice(&out);
        }
    }
    assert!(asm.flush(&mut out));
    file.extend_from_slice(&out);
    assert_eq!(file, data);
}
