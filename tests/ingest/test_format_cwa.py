"""Axivity .cwa (headmon.ingest.formats.cwa): detection by content, AX3 (packed and 16-bit)
and AX6 read and checked against an independent reader (scikit-digital-health's ReadCwa),
times against the writer's clock, damage kept, counted and located, --strict, metadata."""
import warnings

import numpy as np
import pytest

from headmon.errors import CorruptInput, InputError
from headmon.ingest import formats
from headmon.ingest.accounting import EventLog
from headmon.ingest.core import IngestParams, _Report, detect_format, ingest
from headmon.ingest.cwa_writer import write_cwa
from headmon.ingest.formats import cwa
from headmon.mcapio import StageFile
from headmon.quat import GRAVITY

KINDS = {"ax6": dict(gyro=True), "ax3_packed": dict(gyro=False, packed=True), "ax3": dict(gyro=False)}


def _read(path, **params):
    """The reader's own output (before the MCAP's storage steps): index, t, accel, gyro."""
    rep = _Report(format="cwa")
    rd = cwa._Reader(path, IngestParams(**params), EventLog(), rep)
    parts = list(rd.chunks())
    return tuple(np.concatenate([p[k] for p in parts]) for k in range(4)) + (rd,)


def _events(path):
    return StageFile(path).events()


@pytest.fixture(params=sorted(KINDS))
def kind(request):
    return request.param


def test_detected_by_content_whatever_the_name_and_a_fake_refused(tmp_path, run_main):
    write_cwa(tmp_path / "rec.cwa", n_samples=500)
    (tmp_path / "rec.cwa").rename(tmp_path / "renamed.bin")
    assert detect_format(tmp_path / "renamed.bin") == "cwa"
    assert formats.detect(tmp_path / "renamed.bin").title.startswith("Axivity")
    (tmp_path / "notes.cwa").write_text("time,x,y,z\n0,1,2,3\n")
    with pytest.raises(InputError, match=r"notes.cwa: not an Axivity .cwa recording \(no 'MD' header"):
        detect_format(tmp_path / "notes.cwa")
    # the CLI needs no option for a .cwa, and refuses the fake in one line
    r = run_main("ingest", tmp_path / "renamed.bin", "-o", tmp_path / "raw.mcap")
    assert r.code == 0, r.err
    assert "500 samples from 1 cwa file(s)" in r.out + r.err
    r = run_main("ingest", tmp_path / "notes.cwa", "-o", tmp_path / "x.mcap")
    assert r.code == 1 and "not an Axivity .cwa" in r.err and not (tmp_path / "x.mcap").exists()


def test_samples_and_times_match_scikit_digital_health(kind, tmp_path):
    """Every sample equal to float precision (1e-12 relative) to skdh's ReadCwa (g and deg/s
    converted to SI); times equal within 1 us on a file whose sectors carry no fractional
    second (skdh ignores it), and within one sample period (+10 us) on one that does."""
    skdh_io = pytest.importorskip("skdh.io", reason="scikit-digital-health (the dev extra) reads the reference")
    for fractional in (False, True):
        p = tmp_path / f"{kind}_{fractional}.cwa"
        w = write_cwa(p, n_samples=4000, fractional=fractional, **KINDS[kind])
        idx, t, accel, gyro, rd = _read(p)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")     # skdh warns that the file's times have no zone
            ref = skdh_io.ReadCwa().predict(file=str(p))
        assert len(idx) == 4000 and np.array_equal(idx, np.arange(4000))
        np.testing.assert_allclose(accel, ref["accel"][idx] * GRAVITY, rtol=1e-12, atol=1e-12)
        if KINDS[kind]["gyro"]:
            np.testing.assert_allclose(gyro, np.radians(ref["gyro"][idx]), rtol=1e-12, atol=1e-12)
        else:
            assert "gyro" not in ref and np.isnan(gyro).all()
        dt = np.abs(t / 1e9 - ref["time"][idx])
        tol = 1e-6 if not fractional else 1 / w.rate + 1e-5
        assert dt.max() <= tol, (fractional, dt.max())
        # and against the writer's own clock: the 15-bit fraction's step (30.5 us) at most
        assert np.abs(t - w.sample_time_s(idx) * 1e9).max() <= (31_000 if fractional else 1_000)


def test_times_follow_a_drifting_clock(tmp_path):
    """A device clock 80 ppm slow: the sectors' fractional times carry it, and so do ours
    (a nominal-rate timeline would be 80 us off per second, 29 ms after an hour's 6 min)."""
    w = write_cwa(tmp_path / "drift.cwa", n_samples=36_000, clock_ppm=80.0)
    idx, t, _a, _g, rd = _read(tmp_path / "drift.cwa")
    assert np.abs(t - w.sample_time_s(idx) * 1e9).max() <= 31_000
    nominal = w.start_s * 1e9 + idx * 1e7
    assert np.abs(t - nominal).max() > 20_000_000


def test_chunking_does_not_change_a_byte(tmp_path, monkeypatch):
    p = tmp_path / "rec.cwa"
    write_cwa(p, n_samples=5000, clock_ppm=-30.0)
    whole = _read(p)[:4]
    monkeypatch.setattr(cwa, "SECTORS_PER_CHUNK", 7)
    small = _read(p)[:4]
    for a, b in zip(whole, small):
        np.testing.assert_array_equal(a, b)


def test_ingest_writes_si_imu_and_device_metadata(kind, tmp_path):
    p = tmp_path / "rec.cwa"
    write_cwa(p, n_samples=3000, device_id=70001, session_id=99, **KINDS[kind])
    out = tmp_path / "raw.mcap"
    rep = ingest([p], out)
    f = StageFile(out)
    d = f.read("/imu")
    assert len(d["log_time"]) == 3000 == rep.samples
    g = np.linalg.norm(d["accel"], axis=1)
    assert 0.9 * GRAVITY < np.median(g) < 1.1 * GRAVITY       # m/s^2, not g
    dev = f.metadata["device"]
    has_gyro = KINDS[kind]["gyro"]
    assert dev["device_id"] == f"{'AX6' if has_gyro else 'AX3'}-70001" and dev["session_id"] == 99
    assert dev["has_gyro"] is has_gyro and dev["has_mag"] is False
    assert dev["units"] == {"accel": "m/s^2", "gyro": "rad/s", "mag": "uT"}
    assert dev["sample_rate_hz"] == 100.0 and dev["packing"] == ("3x10-bit + exponent" if "packed" in kind else "16-bit")
    assert dev["annotations"] == {"_sc": "S01", "_p": "head"}
    assert "local time" in dev["start_time_source"]
    assert np.isnan(d["mag"]).all()
    if has_gyro:
        assert np.isfinite(d["gyro"]).all() and np.abs(d["gyro"]).max() < 1.0     # rad/s, not deg/s
    else:
        assert np.isnan(d["gyro"]).all()
        assert any("accelerometer only" in m for m in rep.messages)
    ls = f.metadata["link_stats"]
    assert ls["source_format"] == "cwa" and ls["bad_sectors"] == 0 and ls["good_sectors"] == ls["sectors"]


def test_a_damaged_sector_is_skipped_counted_and_located(tmp_path, run_main):
    p = tmp_path / "rec.cwa"
    w = write_cwa(p, n_samples=4000)          # AX6: 40 samples a sector, 100 sectors
    intact = _read(p)
    data = bytearray(p.read_bytes())
    bad_off = 1024 + 37 * 512
    data[bad_off + 100:bad_off + 104] = b"\xde\xad\xbe\xef"   # flipped sample bytes: the checksum fails
    p.write_bytes(bytes(data))
    idx, t, accel, gyro, rd = _read(p)
    lost = np.arange(37 * 40, 38 * 40)
    keep = ~np.isin(intact[0], lost)
    np.testing.assert_array_equal(idx, intact[0][keep])
    np.testing.assert_array_equal(accel, intact[2][keep])
    # the others' times move by no more than the time stamps' 15-bit fraction (30.5 us): the
    # anchors on each side of the lost sector now span it
    assert np.abs(t - intact[1][keep]).max() <= 31_000
    out = tmp_path / "raw.mcap"
    rep = ingest([p], out)
    ls = StageFile(out).metadata["link_stats"]
    assert ls["bad_sectors"] == 1 and ls["checksum_errors"] == 1 and ls["missing_samples"] == 40
    assert ls["first_problem"] == {"file": str(p), "offset": bad_off}
    # the command's gap line and every later reader of link_stats (headmon.ingest.gap_summary) count them
    from headmon.ingest import gap_summary
    assert gap_summary(ls) == (1, 40)
    r = run_main("ingest", p, "-o", tmp_path / "cli.mcap")
    assert r.code == 0 and "1 gaps (40 samples missing)" in r.out + r.err, r.out + r.err
    ev = {e["kind"]: e for e in _events(out)}
    assert ev["bad_sector"]["detail"]["offset"] == bad_off and ev["bad_sector"]["sample_index"] == 37 * 40
    assert abs(ev["bad_sector"]["log_time"] - w.sample_time_s(37 * 40) * 1e9) < 1e6
    assert ev["gap"]["detail"]["missing_samples"] == 40 and ev["gap"]["sample_index"] == 37 * 40
    assert abs(ev["gap"]["log_time"] - w.sample_time_s(37 * 40) * 1e9) < 1e6
    assert any("1 bad sector(s) skipped" in m and f"byte {bad_off}" in m for m in rep.messages)
    with pytest.raises(CorruptInput, match=rf"rec.cwa: byte {bad_off}: sector checksum wrong"):
        ingest([p], tmp_path / "strict.mcap", IngestParams(strict=True))
    assert not (tmp_path / "strict.mcap").exists()


def test_a_cut_file_keeps_its_whole_sectors(tmp_path):
    p = tmp_path / "rec.cwa"
    write_cwa(p, n_samples=4000, gyro=False, packed=True)      # 120 a sector: 34 sectors, the last partial
    intact = _read(p)
    size = p.stat().st_size
    cut = size - 512 - 200                                      # mid-way through the second-last sector
    p.write_bytes(p.read_bytes()[:cut])
    idx, t, accel, _g, rd = _read(p)
    n_whole = (cut - 1024) // 512
    assert len(idx) == n_whole * 120
    np.testing.assert_array_equal(accel, intact[2][:n_whole * 120])
    # (the last whole sector's samples after its time stamp: extrapolated, within the fraction's step)
    assert np.abs(t - intact[1][:n_whole * 120]).max() <= 31_000
    out = tmp_path / "raw.mcap"
    ingest([p], out)
    ls = StageFile(out).metadata["link_stats"]
    assert ls["truncated_bytes"] == (cut - 1024) % 512 == 312
    ev = [e for e in _events(out) if e["kind"] == "truncated_sector"]
    assert len(ev) == 1 and ev[0]["detail"]["offset"] == 1024 + n_whole * 512 and ev[0]["detail"]["lost_bytes"] == 312
    with pytest.raises(CorruptInput, match=rf"byte {1024 + n_whole * 512}: truncated sector"):
        ingest([p], tmp_path / "strict.mcap", IngestParams(strict=True))


def test_a_repeated_sector_is_a_sequence_error(tmp_path):
    p = tmp_path / "rec.cwa"
    write_cwa(p, n_samples=2000)
    data = bytearray(p.read_bytes())
    s10 = 1024 + 10 * 512
    data[s10 + 512:s10 + 1024] = data[s10:s10 + 512]         # sector 10 written again over sector 11
    p.write_bytes(bytes(data))
    out = tmp_path / "raw.mcap"
    ingest([p], out)
    ls = StageFile(out).metadata["link_stats"]
    assert ls["sequence_errors"] == 1 and ls["bad_sectors"] == 1 and ls["missing_samples"] == 40
    d = StageFile(out).read("/imu")
    assert np.all(np.diff(d["sample_index"].astype(np.int64)) > 0)
    assert np.all(np.diff(d["log_time"]) > 0)


def test_info_summarises_a_cwa_without_reading_it(run_main, tmp_path):
    p = tmp_path / "rec.cwa"
    write_cwa(p, n_samples=2000, device_id=4242)
    r = run_main("info", p)
    assert r.code == 0, r.err
    assert "--format cwa" in r.out and "AX6 4242" in r.out and "gyro + accel" in r.out
    r = run_main("info", "--json", p)
    import json
    s = json.loads(r.out)
    assert s["kind"] == "raw" and s["input_format"] == "cwa" and s["samples_about"] == 2000


def test_the_readme_example_ingests_and_fuses(repo, run_main, tmp_path):
    """examples/ax6_day.cwa (the README's tour): no option needed, and fuse runs on it (6-axis)."""
    src = repo / "examples" / "ax6_day.cwa"
    r = run_main("ingest", src, "-o", tmp_path / "raw.mcap")
    assert r.code == 0, r.err
    f = StageFile(tmp_path / "raw.mcap")
    assert f.topics["/imu"][1] == 42454 and f.metadata["device"]["device_id"] == "AX6-12345"
    r = run_main("fuse", tmp_path / "raw.mcap", "-o", tmp_path / "fused.mcap")
    assert r.code == 0, r.err
    assert "6-axis" in r.out + r.err
    assert StageFile(tmp_path / "fused.mcap").topics["/orientation"][1] == 42454


def _fix_checksum(data: bytearray, off: int):
    words = np.frombuffer(bytes(data[off:off + 510]), "<u2")
    data[off + 510:off + 512] = int((-int(words.sum(dtype=np.uint64))) & 0xFFFF).to_bytes(2, "little")


def test_a_clock_set_while_logging_is_an_event_not_a_smear(tmp_path):
    """The RTC moved an hour on from sector 50 (sequence ids run on): the samples keep their
    nominal spacing up to the jump, then follow the new clock; a clock_jump event says so."""
    from headmon.ingest.cwa_writer import pack_time
    p = tmp_path / "rec.cwa"
    w = write_cwa(p, n_samples=4000)
    data = bytearray(p.read_bytes())
    for k in range(50, 100):
        off = 1024 + k * 512
        ts = int.from_bytes(data[off + 14:off + 18], "little")
        secs, _ = cwa.unpack_time_s(np.array([ts]))
        data[off + 14:off + 18] = int(pack_time(secs + 3600)[0]).to_bytes(4, "little")
        _fix_checksum(data, off)
    p.write_bytes(bytes(data))
    idx, t, _a, _g, rd = _read(p)
    assert rd.st["clock_jumps"] == 1 and rd.st["bad_sectors"] == 0
    assert np.all(np.diff(t) > 0)
    true = w.sample_time_s(idx) * 1e9 + np.where(idx >= 50 * 40, 3600e9, 0)
    # every sample but those of the sector whose time stamp straddles the jump: on its clock
    near = np.abs(idx - 50 * 40) <= 40
    assert np.abs(t - true)[~near].max() <= 31_000
    np.testing.assert_allclose(np.diff(t[(idx < 50 * 40 - 40)]), 1e7, atol=31_000)


def test_start_time_moves_the_first_sample(tmp_path):
    p = tmp_path / "rec.cwa"
    write_cwa(p, n_samples=1000)
    out = tmp_path / "raw.mcap"
    rep = ingest([p], out, IngestParams(start_time_ns=2_000_000_000_000_000_000))
    d = StageFile(out).read("/imu")
    assert d["log_time"][0] == 2_000_000_000_000_000_000
    np.testing.assert_allclose(np.diff(d["log_time"]), 1e7, atol=31_000)
    assert rep.device["start_time_source"].startswith("--start-time")
    assert not any("as if UTC" in m for m in rep.messages)


def test_from_mcap_writes_the_imu_as_a_cwa_and_refuses_an_empty_one(tmp_path):
    """cwa_writer.from_mcap: a raw.mcap's /imu back as an AX6 .cwa (ingested again: the same
    samples); an /imu without samples is refused by name (it failed with an AttributeError)."""
    from headmon.ingest.cwa_writer import from_mcap
    from headmon.mcapio import StageWriter
    src = tmp_path / "rec.cwa"
    write_cwa(src, n_samples=3000, **KINDS["ax6"])
    ingest([src], tmp_path / "raw.mcap")
    w = from_mcap(tmp_path / "raw.mcap", tmp_path / "again.cwa")
    assert w.samples == 3000
    ingest([tmp_path / "again.cwa"], tmp_path / "again.mcap")
    a, b = StageFile(tmp_path / "raw.mcap").read("/imu"), StageFile(tmp_path / "again.mcap").read("/imu")
    assert len(b["accel"]) == 3000
    np.testing.assert_allclose(b["accel"], a["accel"], rtol=0, atol=0.01 * GRAVITY)
    empty = tmp_path / "empty.mcap"
    with StageWriter(empty) as sw:
        sw.write("/imu", "Imu", np.zeros(0, np.int64), sample_index=np.zeros(0, np.uint32),
                 accel=np.zeros((0, 3)), gyro=np.zeros((0, 3)), mag=np.zeros((0, 3)))
    with pytest.raises(ValueError, match="/imu holds no samples"):
        from_mcap(empty, tmp_path / "none.cwa")
