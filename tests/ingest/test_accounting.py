"""SequenceTracker and EventLog: ordering, duplicates, gaps, wrap-around; chunked equals whole."""
import numpy as np
from hypothesis import given, settings, strategies as st

from headmon.ingest.accounting import EventLog, SequenceTracker, gap_summary, sample_times_ns, unwrap_u32


def _raw_for(idx):
    idx = np.asarray(idx, dtype=np.int64)
    return np.stack([(idx * 7 + k) % 30000 for k in range(9)], axis=1).astype(np.int16)


def _run(idx_u32, chunks=1, window=16):
    tr = SequenceTracker(window=window)
    parts = np.array_split(np.arange(len(idx_u32)), chunks)
    out_i, out_r = [], []
    raw = _raw_for(idx_u32)
    for p in parts:
        i, r = tr.feed(np.asarray(idx_u32, dtype=np.uint32)[p], raw[p])
        out_i.append(i)
        out_r.append(r)
    i, r = tr.finish()
    out_i.append(i)
    out_r.append(r)
    return tr, np.concatenate(out_i), np.concatenate(out_r)


def test_clean_stream_passes_through():
    tr, idx, raw = _run(np.arange(1000), chunks=7)
    assert idx.tolist() == list(range(1000))
    np.testing.assert_array_equal(raw, _raw_for(np.arange(1000)))
    assert (tr.gaps, tr.duplicates, tr.out_of_order, tr.missing_samples) == (0, 0, 0, 0)


def test_gap_reported_never_filled():
    seq = np.r_[np.arange(0, 100), np.arange(130, 200)]
    tr, idx, _ = _run(seq, chunks=3)
    assert idx.tolist() == seq.tolist()
    assert tr.gaps == 1 and tr.missing_samples == 30 and tr.gap_list == [(100, 30)]


def test_duplicates_dropped_first_copy_kept_and_counted():
    seq = np.r_[np.arange(0, 50), np.arange(40, 60)]       # 40..49 arrive twice
    tr = SequenceTracker(window=16)
    raw = _raw_for(seq)
    raw[50:60] = -1                                         # the second copies differ
    i1, r1 = tr.feed(seq.astype(np.uint32), raw)
    i2, r2 = tr.finish()
    idx, out = np.r_[i1, i2], np.concatenate([r1, r2])
    assert idx.tolist() == list(range(60))
    assert tr.duplicates == 10 and tr.out_of_order == 0
    assert not (out[40:50] == -1).any()


def test_out_of_order_within_window_sorted():
    seq = np.arange(100)
    seq[[20, 21, 22, 23, 24, 25, 26, 27, 28, 29]] = seq[[25, 26, 27, 28, 29, 20, 21, 22, 23, 24]]
    tr, idx, raw = _run(seq, chunks=4, window=16)
    assert idx.tolist() == list(range(100))
    np.testing.assert_array_equal(raw, _raw_for(np.arange(100)))
    assert tr.out_of_order == 5 and tr.duplicates == 0 and tr.gaps == 0


def test_u32_wrap_is_unwrapped():
    start = 2**32 - 50
    seq = (np.arange(start, start + 100) & 0xFFFFFFFF).astype(np.uint32)
    tr, idx, _ = _run(seq, chunks=3)
    assert idx.tolist() == list(range(start, start + 100))
    assert tr.gaps == 0


def test_unwrap_u32_continues_across_calls_and_steps_back():
    """The one unwrap (SequenceTracker and the device-orientation stream): across the wrap in
    two calls, and a late value a little behind comes out behind, not 2**32 ahead."""
    a = unwrap_u32(np.array([2**32 - 2, 2**32 - 1], np.uint32))
    assert a.tolist() == [2**32 - 2, 2**32 - 1]
    b = unwrap_u32(np.array([0, 1, 2**32 - 3, 5], np.uint32), last_u32=2**32 - 1, last_abs=int(a[-1]))
    assert b.tolist() == [2**32, 2**32 + 1, 2**32 - 3, 2**32 + 5]


def test_restarted_counter_is_out_of_window():
    seq = np.r_[np.arange(1000, 1500), np.arange(0, 100)]   # device restarted its counter
    tr, idx, _ = _run(seq, chunks=2)
    assert idx.tolist() == list(range(1000, 1500))
    assert tr.out_of_window == 100


@settings(max_examples=60, deadline=None, derandomize=True)
@given(st.lists(st.integers(0, 3), min_size=1, max_size=400), st.integers(1, 6), st.integers(0, 2**32 - 1),
       st.randoms(use_true_random=False))
def test_chunked_equals_whole_and_accounting_adds_up(steps, chunks, start, rnd):
    # steps: 0 = duplicate of previous, 1 = next, 2-3 = a gap; then local swaps within the window
    seq = (start + np.cumsum(steps)) & 0xFFFFFFFF
    seq = seq.astype(np.int64)
    for _ in range(len(seq) // 10):
        i = rnd.randrange(len(seq))
        j = min(len(seq) - 1, i + rnd.randrange(1, 5))
        seq[i], seq[j] = seq[j], seq[i]
    whole = _run(seq, 1)
    part = _run(seq, chunks)
    assert whole[1].tolist() == part[1].tolist()
    for k in ("duplicates", "out_of_order", "gaps", "missing_samples", "out_of_window"):
        assert getattr(whole[0], k) == getattr(part[0], k), k
    tr, idx, _ = whole
    assert np.all(np.diff(idx) > 0)
    uniq = len(np.unique(seq))
    assert len(idx) == uniq                       # every distinct sample exactly once
    assert tr.received == len(idx) + tr.duplicates + tr.out_of_window
    assert idx[-1] - idx[0] + 1 == len(idx) + tr.missing_samples


def test_sample_times_exact_integer_arithmetic():
    idx = np.array([0, 1, 3, 8_640_000, 2**33 + 5], dtype=np.int64)
    t = sample_times_ns(idx, 1_765_555_200_000_000_000, 100_000)
    assert t.tolist() == [1_765_555_200_000_000_000 + i * 10_000_000 for i in idx.tolist()]
    # 102.4 Hz: 9765625 ns per sample exactly
    assert sample_times_ns(np.array([1, 1024]), 0, 102_400).tolist() == [9_765_625, 10_000_000_000]


def test_event_log_bounded_and_summarised():
    ev = EventLog(max_per_kind=5)
    for i in range(100):
        ev.add("crc_error", i, 0, offset=i)
    ev.add("gap", 3, 7, missing_samples=2)
    ev.finalise(1000)
    t, idx, kinds, details = ev.sorted_arrays()
    assert kinds.count("crc_error") == 5 and kinds.count("gap") == 1
    summary = [d for k, d in zip(kinds, details) if k == "events_truncated"]
    assert summary == [{"kind": "crc_error", "total": 100, "kept": 5,
                        "note": "the link_stats metadata has the full counts"}]
    assert np.all(np.diff(t) >= 0)


def test_async_writer_keeps_order_and_reraises_worker_errors():
    import pytest
    from headmon.ingest.core import AsyncWriter

    class Rec:
        def __init__(self):
            self.calls = []

        def write(self, *a, **k):
            if a and a[0] == "boom":
                raise ValueError("log times must not decrease")
            self.calls.append(a)

    r = Rec()
    w = AsyncWriter(r, depth=2)
    for i in range(50):
        w.write(i)
    w.join()
    assert r.calls == [(i,) for i in range(50)]
    w = AsyncWriter(Rec())
    w.write("boom")
    with pytest.raises(ValueError, match="decrease"):
        for i in range(100):
            w.write(i)
        w.join()


def test_gap_summary_reads_the_counter_then_the_time_column():
    tr, _, _ = _run(np.r_[np.arange(0, 100), np.arange(130, 200)])
    assert gap_summary(tr.to_dict()) == (1, 30)
    assert gap_summary({"time_gaps": 2, "time_gap_estimated_missing_samples": 17}) == (2, 17)
    assert gap_summary({"bytes_skipped": 0, "bad_frames": 0}) == (None, None)     # --format thesis: unknown
