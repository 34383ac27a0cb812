"""APDM Opal .h5 (Mobility Lab) as `headmon ingest` input: both layouts, several sensors,
against scikit-digital-health's reader, and damaged files."""
import json

import numpy as np
import pytest

from headmon.errors import CorruptInput, InputError
from headmon.ingest.core import IngestParams
from headmon.ingest.formats import apdm
from headmon.mcapio import StageFile

from tests.ingest.apdm_writer import FS, T0_US, write_current, write_legacy

h5py = pytest.importorskip("h5py")

# /imu holds float32 values on the steps of schemas/msg/Imu.msg: equal means within half a step
ACC, GYR, MAG = 2.0 ** -13, 2.0 ** -17, 2.0 ** -9


def detect(path):
    with open(path, "rb") as fh:
        return apdm.FORMAT.detect(path, fh.read(1 << 20))


@pytest.mark.parametrize("writer", [write_current, write_legacy])
def test_one_sensor_every_sample(tmp_path, run_format, writer):
    src = tmp_path / "walk.h5"
    want = writer(src, [("XI-010284", "Head", 3000, 1)])["XI-010284"]
    assert detect(src)
    rep, f = run_format(apdm.FORMAT, [src], tmp_path / "raw.mcap")
    imu = f.read("/imu")
    t, acc, gyr, mag, q = want
    np.testing.assert_array_equal(imu["log_time"].astype(np.int64), t.astype(np.int64) * 1000)
    np.testing.assert_array_equal(imu["sample_index"], np.arange(3000))
    np.testing.assert_allclose(imu["accel"], acc, rtol=0, atol=ACC)
    np.testing.assert_allclose(imu["gyro"], gyr, rtol=0, atol=GYR)
    np.testing.assert_allclose(imu["mag"], mag, rtol=0, atol=MAG)
    do = f.read("/device_orientation")
    # APDM's sensor -> NWU becomes sensor -> ENU: a sensor axis APDM puts at north (x of NWU)
    # is at north in ENU (y), one at west (y of NWU) is at -x of ENU, up stays up
    from headmon.quat import rotate
    for v_sensor_nwu, v_enu in (((1, 0, 0), (0, 1, 0)), ((0, 1, 0), (-1, 0, 0)), ((0, 0, 1), (0, 0, 1))):
        v_sensor = rotate(q * [1, -1, -1, -1], np.array(v_sensor_nwu, float))   # the sensor vector APDM maps there
        np.testing.assert_allclose(rotate(do["orientation"], v_sensor), np.broadcast_to(v_enu, v_sensor.shape),
                                   atol=1e-6)
    np.testing.assert_array_equal(do["log_time"], imu["log_time"])
    dev = f.metadata["device"]
    assert dev["device_id"] == "apdm:XI-010284" and dev["sensor_label"] == "Head"
    assert dev["sample_rate_hz"] == FS and dev["has_gyro"] and dev["has_mag"]
    assert "ENU" in dev["device_orientation_frame"] and "NWU" in dev["device_orientation_frame"]
    assert f.metadata["link_stats"]["time_gaps"] == 0 and rep.samples == 3000


def test_several_sensors_refused_naming_labels_unless_sensor(tmp_path, run_format):
    src = tmp_path / "two.h5"
    want = write_current(src, [("1262", "Head", 1500, 2), ("1338", "Lumbar", 1500, 3)])
    with pytest.raises(InputError, match=r"2 sensors .*'Head'.*'Lumbar'.*--sensor"):
        run_format(apdm.FORMAT, [src], tmp_path / "x.mcap")
    _, f = run_format(apdm.FORMAT, [src], tmp_path / "lumbar.mcap", IngestParams(sensor="lumbar"))
    np.testing.assert_allclose(f.read("/imu")["accel"], want["1338"][1], rtol=0, atol=ACC)
    assert f.metadata["device"]["case_id"] == "1338"
    _, f = run_format(apdm.FORMAT, [src], tmp_path / "head.mcap", IngestParams(sensor="1262"))
    np.testing.assert_allclose(f.read("/imu")["gyro"], want["1262"][2], rtol=0, atol=GYR)
    with pytest.raises(InputError, match="--sensor Wrist: no such sensor"):
        run_format(apdm.FORMAT, [src], tmp_path / "y.mcap", IngestParams(sensor="Wrist"))


def test_matches_skdh_reader(tmp_path, run_format):
    """Every sample equal to scikit-digital-health's ReadApdmH5 (g, seconds) to float precision."""
    skdh_io = pytest.importorskip("skdh.io", reason="scikit-digital-health (the dev extra) not installed")
    src = tmp_path / "two.h5"
    write_current(src, [("XI-1", "Head", 2000, 4), ("XI-2", "Lumbar", 2000, 5)])
    ref = skdh_io.ReadApdmH5("Lumbar", localize_timestamps=False, gravity_acceleration=9.81).predict(file=src)
    _, f = run_format(apdm.FORMAT, [src], tmp_path / "raw.mcap", IngestParams(sensor="Lumbar"))
    imu = f.read("/imu")
    np.testing.assert_allclose(imu["accel"] / 9.81, ref["accel"], rtol=0, atol=ACC / 9.81)
    np.testing.assert_allclose(imu["gyro"], ref["gyro"], rtol=0, atol=GYR)
    np.testing.assert_allclose(imu["log_time"] / 1e9, ref["time"], rtol=0, atol=1e-6)


def test_gaps_nan_rows_and_time_going_back_are_kept_and_counted(tmp_path, run_format):
    n = 2000
    t = (T0_US + np.round(np.arange(n) * 1e6 / FS)).astype(np.int64)
    t[1000:] += 1_000_000            # 1 s lost: 127 samples missing
    t[1500] = t[1499] - 5000         # one row 5 ms back
    src = tmp_path / "damaged.h5"
    want = write_current(src, [("XI-3", "Head", n, 6)], times=t.astype(np.uint64))["XI-3"]
    with h5py.File(src, "r+") as h:
        h["Sensors/XI-3/Accelerometer"][700:703] = np.nan
    rep, f = run_format(apdm.FORMAT, [src], tmp_path / "raw.mcap")
    imu = f.read("/imu")
    assert len(imu["log_time"]) == n                        # nothing dropped, nothing filled
    assert np.isnan(imu["accel"][700:703]).all() and np.isfinite(imu["accel"][703]).all()
    np.testing.assert_allclose(imu["accel"][:700], want[1][:700], rtol=0, atol=ACC)
    lt = imu["log_time"].astype(np.int64)
    assert lt[1500] == lt[1499] == t[1499] * 1000 and lt[1501] == t[1501] * 1000
    ls = f.metadata["link_stats"]
    assert ls["time_gaps"] == 1 and ls["time_gap_estimated_missing_samples"] == 128
    assert ls["rows_with_nan"] == 3 and ls["rows_time_backwards"] == 1 and ls["time_backwards_max_ns"] == 5_000_000
    assert ls["events_by_kind"] == {"gap": 1, "nan_rows": 1, "time_backwards": 1}
    ev = {e["kind"]: e for e in f.events("/events")}
    assert ev["gap"]["sample_index"] == 1000 and ev["gap"]["detail"]["estimated_missing_samples"] == 128
    assert ev["nan_rows"]["detail"]["rows"] == 3 and ev["time_backwards"]["detail"]["row"] == 1500
    assert any("NaN" in m for m in rep.messages) and any("goes back" in m for m in rep.messages)
    with pytest.raises(CorruptInput, match=r"row 700: NaN"):
        run_format(apdm.FORMAT, [src], tmp_path / "strict.mcap", IngestParams(strict=True))


def test_truncated_and_foreign_hdf5_refused(tmp_path):
    src = tmp_path / "cut.h5"
    write_current(src, [("XI-4", "Head", 5000, 7)])
    data = src.read_bytes()
    src.write_bytes(data[:len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.h5: a truncated HDF5 file .*export the recording"):
        detect(src)
    other = tmp_path / "model.h5"
    with h5py.File(other, "w") as h:
        h.create_dataset("weights", data=np.zeros(3))
    with pytest.raises(InputError, match=r"model\.h5: an HDF5 file, but not an APDM .*weights"):
        detect(other)
    txt = tmp_path / "notes.h5"
    txt.write_text("Time,Accel\n0,1\n")
    assert not detect(txt)


def test_summary(tmp_path):
    src = tmp_path / "two.h5"
    write_legacy(src, [("SI-1", "Head", 1280, 8), ("SI-2", "Sternum", 1280, 9)])
    s = apdm.FORMAT.summary(src)
    assert s["layout"] == "legacy" and s["file_format_version"] == 4
    assert [(x["label"], x["rows"], x["sample_rate_hz"]) for x in s["sensors"]] == [("Head", 1280, FS),
                                                                                           ("Sternum", 1280, FS)]
    assert s["sensors"][0]["duration_s"] == pytest.approx(1279 / FS, abs=1e-6)


def test_command_ingest_info_sensor_and_split(tmp_path, run_main):
    src = tmp_path / "clinic.h5"
    want = write_current(src, [("XI-7", "Head", 1500, 10), ("XI-8", "Lumbar", 1500, 11)])
    r = run_main("ingest", src, "-o", tmp_path / "raw.mcap")
    assert r.code == 1 and "2 sensors" in r.err and "--sensor" in r.err and not (tmp_path / "raw.mcap").exists()
    r = run_main("ingest", src, "--sensor", "Head", "-o", tmp_path / "head.mcap")
    assert r.code == 0, r.err
    assert "1,500 samples from 1 apdm file(s); 0 gaps (0 samples missing); sensor Head, 1,500 device orientation" \
        in r.out + r.err
    f = StageFile(tmp_path / "head.mcap")
    assert f.metadata["source"]["format"] == "apdm" and f.metadata["device"]["case_id"] == "XI-7"
    r = run_main("ingest", src, "--split-by", "sensor", "-o", tmp_path / "opal_{value}.mcap")
    assert r.code == 0, r.err
    for cid, label in (("XI-7", "Head"), ("XI-8", "Lumbar")):
        f = StageFile(tmp_path / f"opal_{label}.mcap")
        np.testing.assert_allclose(f.read("/imu")["accel"], want[cid][1], rtol=0, atol=ACC)
        assert f.metadata["device"]["device_id"] == f"apdm:{cid}"
    r = run_main("info", src)
    assert r.code == 0, r.err
    assert "raw input, --format apdm" in r.out
    assert "sensor Head: case XI-7, 1,500 rows, 128 Hz, 11.7 s from 2023-11-14T22:13:20Z; accel gyro mag orientation" in r.out
    assert "sensor Lumbar: case XI-8" in r.out and "--split-by sensor" in r.out
    r = run_main("info", "--json", src)
    s = json.loads(r.out)
    assert [x["label"] for x in s["sensors"]] == ["Head", "Lumbar"] and s["sensors"][0]["rows"] == 1500
    r = run_main("ingest", src, "--split-by", "side", "-o", tmp_path / "x_{value}.mcap")
    assert r.code == 1 and "--split-by sensor (not side)" in r.err
    cut = tmp_path / "cut.h5"
    cut.write_bytes(src.read_bytes()[:100_000])
    for argv in (("ingest", cut, "-o", tmp_path / "cut.mcap"), ("info", cut)):
        r = run_main(*argv)
        assert r.code == 1 and "cut.h5: a truncated HDF5 file" in r.err and not (tmp_path / "cut.mcap").exists()
    # --sensor on a format of one sensor is refused by name
    csv = tmp_path / "one.csv"
    csv.write_text("Time (s),Accelerometer X (g),Accelerometer Y (g),Accelerometer Z (g)\n0,0,0,1\n0.01,0,0,1\n")
    r = run_main("ingest", csv, "--sensor", "Head", "-o", tmp_path / "c.mcap")
    assert r.code == 1 and "--sensor applies to apdm; " in r.err and "leave --sensor out" in r.err


def test_units_attribute_is_honoured(tmp_path, run_format):
    src = tmp_path / "g.h5"
    want = write_current(src, [("XI-9", "Head", 1500, 12)])["XI-9"]
    with h5py.File(src, "r+") as h:
        d = h["Sensors/XI-9/Accelerometer"]
        d[...] = want[1] / 9.80665
        d.attrs["Units"] = np.bytes_(b"g")
        h["Sensors/XI-9/Gyroscope"][...] = np.degrees(want[2])
        h["Sensors/XI-9/Gyroscope"].attrs["Units"] = np.bytes_(b"deg/s")
    _, f = run_format(apdm.FORMAT, [src], tmp_path / "raw.mcap")
    imu = f.read("/imu")
    np.testing.assert_allclose(imu["accel"], want[1], rtol=0, atol=ACC)
    np.testing.assert_allclose(imu["gyro"], want[2], rtol=0, atol=GYR)
    assert f.metadata["device"]["units_in_file"] == {"accel": "g", "gyro": "deg/s", "mag": "µT"}
    with h5py.File(src, "r+") as h:
        h["Sensors/XI-9/Magnetometer"].attrs["Units"] = np.bytes_(b"furlongs")
    with pytest.raises(InputError, match=r"g\.h5: /Sensors/XI-9/Magnetometer: Units 'furlongs'"):
        run_format(apdm.FORMAT, [src], tmp_path / "x.mcap")


def test_split_by_sensor_hashes_the_file_once(tmp_path, run_main, monkeypatch):
    """--split-by sensor runs an ingest per sensor over one .h5: the file's sha256 is computed
    once for all of them (was: each run hashed the whole file again), the same in each output."""
    from headmon.ingest import hashing
    from headmon.mcapio import file_sha256
    src = tmp_path / "clinic.h5"
    write_current(src, [("XI-7", "Head", 1500, 10), ("XI-8", "Lumbar", 1500, 11), ("XI-9", "Wrist", 1500, 12)])
    made = []

    class Counted(hashing._State):
        def __init__(self, path):
            super().__init__(path)
            made.append(path)

    monkeypatch.setattr(hashing, "_State", Counted)
    r = run_main("ingest", src, "--split-by", "sensor", "-o", tmp_path / "opal_{value}.mcap")
    assert r.code == 0, r.err
    assert made == [src]
    for label in ("Head", "Lumbar", "Wrist"):
        (info,) = StageFile(tmp_path / f"opal_{label}.mcap").metadata["source"]["files"]
        assert info["sha256"] == file_sha256(src)
