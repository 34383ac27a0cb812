#!/usr/bin/env python3
"""Regenerate the device-contract test vectors (packets.json, sdlog.json).

The vectors are the contract: the Python codec (headmon.device.protocol, headmon.device.sdlog) and the
Rust protocol crate (firmware/protocol) are both tested against these files. This script
builds the bytes from the written spec (device-protocol.md) with nothing but ``struct`` and
``zlib``, independently of either codec. A change to the bytes changes these vectors first;
run ``python schemas/vectors/generate.py`` and review the diff.
"""
import binascii
import json
import struct
import zlib
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
SYNC = b"\x55\x0e"


def crc16(b):
    return binascii.crc_hqx(b, 0xFFFF)


def packet(ptype, payload=b"", seq=0, length=None):
    body = struct.pack("<BBH", len(payload) if length is None else length, ptype, seq) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


def samples(first, rows):
    return struct.pack("<IB", first, len(rows)) + b"".join(struct.pack("<9h", *r) for r in rows)


ROWS = [[100 * k + j for j in range(9)] for k in range(3)]
ROWS[1] = [-1, -32768, 32767, 0, 256, -256, 1000, -1000, 5]

DESC: dict[str, Any] = dict(device_id="HM-0001", firmware_version="headmon-fw 0.1.0", protocol_version=1,
            log_format_version=1, sample_rate_mhz=100000, accel_range_g=8, mag_range_mgauss=1300,
            gyro_range_dps=[1200, 1200, 300], accel_sens=[0.0382459, 0.0382459, 0.0382459],
            gyro_sens=[0.0102265, 0.0102265, 0.00255663], mag_sens=[0.0909091, 0.0909091, 0.1020408])


def descriptor_bytes(d=DESC):
    return struct.pack("<16s16sHHIHH3HH3f3f3f", d["device_id"].encode(), d["firmware_version"].encode(),
                       d["protocol_version"], d["log_format_version"], d["sample_rate_mhz"], d["accel_range_g"],
                       d["mag_range_mgauss"], *d["gyro_range_dps"], 0, *d["accel_sens"], *d["gyro_sens"], *d["mag_sens"])


def f32(x):
    return struct.unpack("<f", struct.pack("<f", x))[0]


def desc_fields():
    d = dict(DESC)
    for k in ("accel_sens", "gyro_sens", "mag_sens"):
        d[k] = [f32(v) for v in d[k]]
    return d


def frame(off, ptype, seq, payload, fields):
    return {"offset": off, "type": ptype, "seq": seq, "payload_hex": payload.hex(), "fields": fields}


def stats(bytes_in, frames, frame_bytes, skipped=0, crc=0, length=0, unknown=0, tail=0, resyncs=0, first=None):
    return {"bytes_in": bytes_in, "frames": frames, "frame_bytes": frame_bytes, "skipped_bytes": skipped,
            "crc_errors": crc, "length_errors": length, "unknown_type": unknown,
            "truncated_tail_bytes": tail, "resyncs": resyncs, "first_problem_offset": first}


def packet_vectors():
    v = []

    def add(name, desc, data, frames, st):
        v.append({"name": name, "description": desc, "hex": data.hex(), "expect": {"frames": frames, "stats": st}})

    # --- good frames of every type ------------------------------------------------
    cmds = [("stop_record", 0x00, b"", {}), ("start_record", 0x01, b"", {}), ("stop_transmit", 0x02, b"", {}),
            ("start_transmit", 0x03, b"", {}), ("compute_orientation_on", 0x04, b"\x01", {"enable": 1}),
            ("get_info", 0x05, b"", {}),
            ("time_sync", 0x06, struct.pack("<q", 1765555200123456789), {"host_time_ns": 1765555200123456789}),
            ("error", 0x0F, struct.pack("<BBH", 1, 0x42, 7), {"code": 1, "offending_type": 0x42, "offending_seq": 7}),
            ("ack", 0x10, struct.pack("<BH", 0x03, 12), {"acked_type": 3, "acked_seq": 12}),
            ("time_sync_reply", 0x12, struct.pack("<qI", 1765555200123456789, 4242),
             {"host_time_ns": 1765555200123456789, "sample_index": 4242}),
            ("status", 0x22, struct.pack("<IBBHIIH", 1000, 3, 0, 3700, 2, 37, 0),
             {"sample_index": 1000, "state": 3, "battery_mv": 3700, "dropped_samples": 2, "sd_blocks_written": 37, "sd_errors": 0})]
    for seq, (name, t, p, f) in enumerate(cmds):
        b = packet(t, p, seq)
        add(name, f"one {name} packet", b, [frame(0, t, seq, p, f)], stats(len(b), 1, len(b)))

    p = samples(5000, ROWS)
    b = packet(0x20, p, 513)
    add("samples_3", "SAMPLES with 3 samples incl. int16 extremes, seq 513", b,
        [frame(0, 0x20, 513, p, {"first_sample_index": 5000, "count": 3, "samples": ROWS})], stats(len(b), 1, len(b)))

    rows13 = [[(k * 9 + j) * 37 % 65536 - 32768 for j in range(9)] for k in range(13)]
    p = samples(0xFFFFFFF8, rows13)
    b = packet(0x20, p, 65535)
    add("samples_13_wrap", "SAMPLES with the maximum 13 samples, index near u32 wrap, seq 65535", b,
        [frame(0, 0x20, 65535, p, {"first_sample_index": 0xFFFFFFF8, "count": 13, "samples": rows13})],
        stats(len(b), 1, len(b)))

    q = [[16384, 0, 0, 0], [11585, 11585, 0, 0]]
    p = struct.pack("<IB", 77, 2) + b"".join(struct.pack("<4h", *r) for r in q)
    b = packet(0x21, p, 3)
    add("orientation_2", "ORIENTATION with two Q14 quaternions", b,
        [frame(0, 0x21, 3, p, {"first_sample_index": 77, "count": 2, "quaternions": [[r / 16384 for r in x] for x in q]})],
        stats(len(b), 1, len(b)))

    p = descriptor_bytes() + struct.pack("<IB", 123, 2)
    b = packet(0x11, p, 9)
    add("device_info", "DEVICE_INFO: descriptor + sample index + state", b,
        [frame(0, 0x11, 9, p, {"descriptor": desc_fields(), "sample_index": 123, "state": 2})], stats(len(b), 1, len(b)))

    # --- corrupt cases -------------------------------------------------------------
    good1 = packet(0x20, samples(10, ROWS[:1]), 1)
    good2 = packet(0x20, samples(11, ROWS[1:2]), 2)
    f1 = frame(0, 0x20, 1, samples(10, ROWS[:1]), None)
    f2 = frame(0, 0x20, 2, samples(11, ROWS[1:2]), None)

    def at(f, off):
        g = dict(f)
        g["offset"] = off
        return {k: g[k] for k in ("offset", "type", "seq", "payload_hex")}

    b = b"\x55\x0f" + good1[2:]
    add("wrong_sync", "second sync byte wrong: the whole frame is skipped", b, [],
        stats(len(b), 0, 0, skipped=len(b), resyncs=1, first=0))

    bad = bytearray(good1)
    bad[-1] ^= 0xFF
    b = bytes(bad) + good2
    add("bad_crc", "a frame with a corrupted CRC, then a good frame", b, [at(f2, len(good1))],
        stats(len(b), 1, len(good2), skipped=len(good1), crc=1, resyncs=1, first=0))

    bad = bytearray(good1)
    bad[10] ^= 0x01  # a payload bit flip
    b = bytes(bad) + good2
    add("payload_bitflip", "one flipped payload bit is caught by the CRC", b, [at(f2, len(good1))],
        stats(len(b), 1, len(good2), skipped=len(good1), crc=1, resyncs=1, first=0))

    b = good1 + good2[:-5]
    add("truncated_frame", "a good frame, then a frame cut off by the end of the stream", b, [at(f1, 0)],
        stats(len(b), 1, len(good1), skipped=len(good2) - 5, tail=len(good2) - 5, resyncs=1, first=len(good1)))

    b = b"\x55\x0e\xf5\x20\x00\x00" + good1
    add("length_out_of_range", "length 245 > 240: skip the sync and resynchronise", b, [at(f1, 6)],
        stats(len(b), 1, len(good1), skipped=6, length=1, resyncs=1, first=0))

    unk = packet(0x42, b"\x01\x02", 5)
    b = unk + good1
    add("unknown_command", "a CRC-valid frame of unknown type 0x42: decoded, flagged, not used", b,
        [{"offset": 0, "type": 0x42, "seq": 5, "payload_hex": "0102"}, at(f1, len(unk))],
        stats(len(b), 2, len(b), unknown=1, first=0))

    garbage = bytes([0x00, 0xFF, 0x55, 0x55, 0x0E, 0x03, 0x99, 0x13, 0x37, 0x55])
    b = garbage + good1 + b"\xde\xad\xbe\xef" + good2 + b"\x55"
    add("garbage_between_frames", "random bytes (incl. false sync bytes) before, between and after frames", b,
        [at(f1, len(garbage)), at(f2, len(garbage) + len(good1) + 4)],
        stats(len(b), 2, len(good1) + len(good2), skipped=len(garbage) + 4 + 1, crc=1, tail=1, resyncs=3, first=0))

    b = b"\x55\x0e\xf0\x20\x07\x00" + good1
    add("frame_inside_truncated_candidate",
        "a false sync with length 240 at the end of the stream hides a complete frame: it is still found", b,
        [at(f1, 6)], stats(len(b), 1, len(good1), skipped=6, tail=6, resyncs=1, first=0))

    b = b""
    add("empty", "an empty stream", b, [], stats(0, 0, 0))
    return v


# --- SD log -----------------------------------------------------------------------------

def header(session_id=0xC0FFEE, file_index=0, start=1765555200000000000, first_block_seq=0, version=1, flags=1):
    h = struct.pack("<8sHHHHIHHqII", b"HMLOG\r\n\x1a", version, 512, 512, flags, session_id, file_index, 0, start,
                    first_block_seq, 0) + descriptor_bytes()
    h += bytes(508 - len(h))
    return h + struct.pack("<I", zlib.crc32(h))


def block(seq, first, rows):
    s = b"".join(struct.pack("<9h", *r) for r in rows) + bytes(18 * (27 - len(rows)))
    body = struct.pack("<2sBBII", b"HB", len(rows), 1, seq, first) + s + bytes(10)
    return body + struct.pack("<I", zlib.crc32(body))


def rows_for(first, n):
    return [[(first + k) % 1000 - 500 + j for j in range(9)] for k in range(n)]


def sdlog_vectors():
    v = []
    hdr_fields = {"format_version": 1, "session_id": 0xC0FFEE, "file_index": 0, "start_time_ns": 1765555200000000000,
                  "first_block_seq": 0, "flags": 1, "descriptor": desc_fields()}

    def add(name, desc, data, expect):
        v.append({"name": name, "description": desc, "hex": data.hex(), "expect": expect})

    def blocks_expect(spec):
        return [{"seq": s, "first_sample_index": f, "count": c} for s, f, c in spec]

    b0, b1, b2 = block(0, 0, rows_for(0, 27)), block(1, 27, rows_for(27, 27)), block(2, 54, rows_for(54, 10))
    data = header() + b0 + b1 + b2
    add("three_blocks", "header + two full blocks + a partial last block (10 samples)", data,
        {"header": hdr_fields, "blocks": blocks_expect([(0, 0, 27), (1, 27, 27), (2, 54, 10)]),
         "samples": rows_for(0, 64), "sample_index_first": 0,
         "stats": {"blocks": 3, "bad_blocks": 0, "empty_blocks": 0, "truncated_bytes": 0, "samples": 64,
                   "first_problem_offset": None}})

    bad = bytearray(b1)
    bad[100] ^= 0x40
    data = header() + b0 + bytes(bad) + b2
    add("bad_crc_block", "the middle block has a flipped bit: skipped and counted, its neighbours kept", data,
        {"header": hdr_fields, "blocks": blocks_expect([(0, 0, 27), (2, 54, 10)]),
         "samples": rows_for(0, 27) + rows_for(54, 10), "sample_index_first": 0,
         "stats": {"blocks": 2, "bad_blocks": 1, "empty_blocks": 0, "truncated_bytes": 0, "samples": 37,
                   "first_problem_offset": 1024}})

    data = header() + b0 + b1 + b2[:300]
    add("truncated_last_block", "power cut mid-block: the complete blocks are kept, 300 bytes lost", data,
        {"header": hdr_fields, "blocks": blocks_expect([(0, 0, 27), (1, 27, 27)]),
         "samples": rows_for(0, 54), "sample_index_first": 0,
         "stats": {"blocks": 2, "bad_blocks": 0, "empty_blocks": 0, "truncated_bytes": 300, "samples": 54,
                   "first_problem_offset": 1536}})

    data = header() + b0 + bytes(512) + b"\xff" * 512
    add("preallocated_tail", "unwritten (all 0x00 / all 0xFF) blocks after the data are not corruption", data,
        {"header": hdr_fields, "blocks": blocks_expect([(0, 0, 27)]), "samples": rows_for(0, 27),
         "sample_index_first": 0,
         "stats": {"blocks": 1, "bad_blocks": 0, "empty_blocks": 2, "truncated_bytes": 0, "samples": 27,
                   "first_problem_offset": None}})

    data = header(file_index=1, first_block_seq=3) + block(3, 81, rows_for(81, 27))
    f = dict(hdr_fields, file_index=1, first_block_seq=3)
    add("second_file", "file 1 of a split session continues block sequence and sample index", data,
        {"header": f, "blocks": blocks_expect([(3, 81, 27)]), "samples": rows_for(81, 27), "sample_index_first": 81,
         "stats": {"blocks": 1, "bad_blocks": 0, "empty_blocks": 0, "truncated_bytes": 0, "samples": 27,
                   "first_problem_offset": None}})

    add("wrong_version", "a header of format version 2: rejected with a clear error", header(version=2) + b0,
        {"error": "version"})
    h = bytearray(header())
    h[60] ^= 1
    add("bad_header_crc", "a corrupted header: the codec reports a CRC error (ingest then recovers the blocks)", bytes(h) + b0, {"error": "crc"})
    add("not_a_log", "text, not a log", b"Time (s),Gyroscope X (deg/s)\n" + bytes(600), {"error": "magic"})
    add("short_header", "a file shorter than the header", header()[:100], {"error": "short"})
    return v


def main():
    common = {"format": "headmon-test-vectors", "version": 1, "spec": "schemas/device-protocol.md"}
    (HERE / "packets.json").write_text(json.dumps(dict(common, kind="packets", crc16_check={"input_ascii": "123456789", "crc": 0x29B1},
                                                       vectors=packet_vectors()), indent=1) + "\n")
    (HERE / "sdlog.json").write_text(json.dumps(dict(common, kind="sdlog", crc32_check={"input_ascii": "123456789", "crc": 0xCBF43926},
                                                     vectors=sdlog_vectors()), indent=1) + "\n")
    print("wrote", HERE / "packets.json", HERE / "sdlog.json")


if __name__ == "__main__":
    main()
