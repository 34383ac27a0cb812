"""Sample-sequence accounting shared by every device source (SD log, serial capture, live port).

The device numbers every sample period since power-on with a u32 counter
(``schemas/device-protocol.md``: "a missing index is a sample the device lost or a packet the
link lost. The host never fills gaps"). :class:`SequenceTracker` takes the samples in the order
they were received, in chunks of any size, and emits them

- with the counter unwrapped to int64 (a u32 wraps after 497 days at 100 Hz),
- sorted, when a sample arrives late but within ``window`` samples of the newest one
  (counted as out of order),
- without duplicates (the same index again is dropped and counted; the first copy is kept),
- with every gap reported (where and how many samples), never filled.

Samples older than the window (e.g. a device that restarted its counter mid-capture) cannot
be put back in time order and are dropped and counted as ``out_of_window``.

Feeding the stream in two halves gives exactly what feeding it whole gives (a test).

:class:`EventLog` keeps at most ``max_per_kind`` events of each kind (a day-long file with a
bad link would otherwise produce millions) and summarises the rest.
"""
from __future__ import annotations

import numpy as np

U32 = 1 << 32


def sample_times_ns(index, start_time_ns: int, rate_mhz: int) -> np.ndarray:
    """Sample time ``start_time_ns + index * 1e9 / rate`` in integer ns, exactly rounded.

    index: (N,) int64 unwrapped sample indices; rate_mhz: sample rate in millihertz (the
    descriptor's integer field, 100000 = 100 Hz). Integer arithmetic: no float rounding for
    indices of any size (the split keeps every product below 2**63 for rates below 9 kHz).
    """
    idx = np.asarray(index, dtype=np.int64)
    r = int(rate_mhz)
    if r <= 0:
        raise ValueError(f"sample rate must be positive, got {r} mHz")
    q, rem = np.divmod(idx, r)
    return np.int64(start_time_ns) + q * np.int64(10**12) + (rem * np.int64(10**12) + r // 2) // r


def unwrap_u32(idx_u32, last_u32: int | None = None, last_abs: int | None = None) -> np.ndarray:
    """The device's u32 counter as int64: each value taken as the shortest signed step
    (-2**31 .. 2**31-1) from the one before, the first from ``last_u32`` (whose unwrapped value
    is ``last_abs``); without them the first value is its own. The one unwrap of every device
    stream (samples, the device's orientation)."""
    idx = np.asarray(idx_u32).astype(np.int64)
    if last_u32 is None:
        last_u32 = last_abs = int(idx[0])
    d = np.diff(idx, prepend=last_u32)
    d = (d + (U32 >> 1)) % U32 - (U32 >> 1)
    return last_abs + np.cumsum(d)


def gap_summary(link_stats: dict) -> tuple[int | None, int | None]:
    """(gaps, missing samples) as ingest recorded them in ``link_stats``: from the device's
    sample counter (SD log, capture, live port: ``sequence_gaps``, ``missing_samples``), else
    from a CSV's time column (``time_gaps``, ``time_gap_estimated_missing_samples``).
    (None, None) when neither was recorded (e.g. ``--format thesis``): unknown, not 0."""
    for gaps, missing in (("sequence_gaps", "missing_samples"),
                          ("time_gaps", "time_gap_estimated_missing_samples")):
        if gaps in link_stats:
            return int(link_stats[gaps]), int(link_stats.get(missing) or 0)
    return None, None


class SequenceTracker:
    """Order, de-duplicate and account a device's sample stream (see module docstring).

    ``feed(idx_u32, raw)`` returns ``(index_int64, raw)`` ready to write, in increasing index
    order; ``finish()`` returns what the window still holds. ``window`` is in samples
    (default 256: 2.56 s at 100 Hz, far more than a radio link reorders).
    """

    def __init__(self, window: int = 256, max_gap_list: int = 100):
        self.window = int(window)
        self.max_gap_list = max_gap_list
        self._last_u32: int | None = None      # last received raw counter (for unwrapping)
        self._last_abs: int = 0
        self._max_abs: int | None = None        # newest index received so far
        self._pend_idx = np.zeros(0, np.int64)  # held back, sorted, unique
        self._pend_raw = np.zeros((0, 9), np.int16)
        self._emitted_last: int | None = None   # highest index emitted
        self._recent = np.zeros(0, np.int64)    # the last `window` emitted indices
        self.received = 0
        self.emitted = 0
        self.duplicates = 0
        self.out_of_order = 0
        self.out_of_window = 0
        self.gaps = 0
        self.missing_samples = 0
        self.gap_list: list[tuple[int, int]] = []   # (first missing index, how many)
        self.first_index: int | None = None
        self.last_index: int | None = None
        self.new_gaps: list[tuple[int, int]] = []   # gaps found by the latest feed/finish call
        self.new_anomalies: list[tuple[str, int, int]] = []  # (kind, index, count) of the latest call

    # -- unwrapping ------------------------------------------------------------------
    def _unwrap(self, idx32: np.ndarray) -> np.ndarray:
        absidx = unwrap_u32(idx32, self._last_u32, self._last_abs)
        self._last_u32, self._last_abs = int(idx32[-1]), int(absidx[-1])
        return absidx

    # -- main entry ------------------------------------------------------------------
    def feed(self, idx_u32, raw) -> tuple[np.ndarray, np.ndarray]:
        self.new_gaps = []
        self.new_anomalies = []
        idx_u32 = np.asarray(idx_u32)
        if len(idx_u32) == 0:
            return np.zeros(0, np.int64), np.zeros((0, 9), np.int16)
        raw = np.asarray(raw, dtype=np.int16).reshape(-1, 9)
        self.received += len(idx_u32)
        fast = self._continues(idx_u32)
        if fast is not None:       # the common case: the next samples, in order, none missing
            return self._emit_in_order(fast, raw)
        a = self._unwrap(idx_u32)

        # out of order: below the newest index received before it (stream order)
        prev_max = np.maximum.accumulate(a)
        before = np.empty_like(prev_max)
        before[0] = self._max_abs if self._max_abs is not None else a[0] - 1
        before[1:] = prev_max[:-1]
        if self._max_abs is not None:
            before = np.maximum(before, self._max_abs)
        late = a <= before                      # not newer than something already received
        self._max_abs = int(max(prev_max[-1], before[0]))

        keep = np.ones(len(a), bool)
        if late.any():
            # too old to sort back in: below what the window still holds
            floor = self._emitted_last
            if floor is not None:
                old = late & (a <= floor)
                # an old index that was emitted recently is a duplicate, otherwise out of window
                dup_old = old & np.isin(a, self._recent)
                oow = old & ~dup_old
                n_dup, n_oow = int(dup_old.sum()), int(oow.sum())
                if n_dup:
                    self.duplicates += n_dup
                    self.new_anomalies.append(("duplicate", int(a[dup_old][0]), n_dup))
                if n_oow:
                    self.out_of_window += n_oow
                    self.new_anomalies.append(("out_of_window", int(a[oow][0]), n_oow))
                keep &= ~old

        a_k, raw_k, late_k = a[keep], raw[keep], late[keep]
        # merge with the held-back samples; stable sort keeps the first copy first
        all_idx = np.concatenate([self._pend_idx, a_k])
        all_raw = np.concatenate([self._pend_raw, raw_k])
        if len(all_idx) > 1 and not np.all(np.diff(all_idx) > 0):
            order = np.argsort(all_idx, kind="stable")
            all_idx, all_raw = all_idx[order], all_raw[order]
            dup = np.zeros(len(all_idx), bool)
            dup[1:] = all_idx[1:] == all_idx[:-1]
            n_dup = int(dup.sum())
            if n_dup:
                self.duplicates += n_dup
                self.new_anomalies.append(("duplicate", int(all_idx[dup][0]), n_dup))
                all_idx, all_raw = all_idx[~dup], all_raw[~dup]
            n_late = int(late_k.sum()) - n_dup
            if n_late > 0:
                self.out_of_order += n_late
                self.new_anomalies.append(("out_of_order", int(a_k[late_k][0]), n_late))
        # hold back the newest `window` indices: a late sample may still arrive for them
        cut = np.searchsorted(all_idx, self._max_abs - self.window, side="right")
        out_idx, out_raw = all_idx[:cut], all_raw[:cut]
        self._pend_idx, self._pend_raw = all_idx[cut:], all_raw[cut:]
        self._account(out_idx)
        return out_idx, out_raw

    def _continues(self, idx_u32: np.ndarray) -> np.ndarray | None:
        """Unwrapped indices if this chunk simply continues the stream (+1 each), else None."""
        if self._last_u32 is None or self._max_abs != self._last_abs:
            return None
        n = len(idx_u32)
        first = int(idx_u32[0])
        if first != (self._last_u32 + 1) & 0xFFFFFFFF or int(idx_u32[-1]) != (first + n - 1) & 0xFFFFFFFF:
            return None
        if n > 1 and not np.all(np.mod(np.diff(idx_u32.astype(np.int64)), U32) == 1):
            return None
        a = self._last_abs + 1 + np.arange(n, dtype=np.int64)
        self._last_u32, self._last_abs = int(idx_u32[-1]), int(a[-1])
        return a

    def _emit_in_order(self, a: np.ndarray, raw: np.ndarray):
        self._max_abs = int(a[-1])
        limit = self._max_abs - self.window
        npend = len(self._pend_idx)
        cut_new = int(np.searchsorted(a, limit, side="right"))
        if npend:
            out_idx = np.concatenate([self._pend_idx, a[:cut_new]])
            out_raw = np.concatenate([self._pend_raw, raw[:cut_new]])
        else:
            out_idx, out_raw = a[:cut_new], raw[:cut_new]
        keep_pend = int(np.searchsorted(out_idx, limit, side="right"))
        self._pend_idx = np.concatenate([out_idx[keep_pend:], a[cut_new:]])
        self._pend_raw = np.concatenate([out_raw[keep_pend:], raw[cut_new:]])
        out_idx, out_raw = out_idx[:keep_pend], out_raw[:keep_pend]
        self._account(out_idx)
        return out_idx, out_raw

    def finish(self) -> tuple[np.ndarray, np.ndarray]:
        self.new_gaps = []
        self.new_anomalies = []
        out_idx, out_raw = self._pend_idx, self._pend_raw
        self._pend_idx, self._pend_raw = np.zeros(0, np.int64), np.zeros((0, 9), np.int16)
        self._account(out_idx)
        return out_idx, out_raw

    def _account(self, out_idx: np.ndarray):
        if len(out_idx) == 0:
            return
        if self.first_index is None:
            self.first_index = int(out_idx[0])
        prev = self._emitted_last
        d = np.diff(out_idx, prepend=out_idx[0] - 1 if prev is None else prev)
        where = np.flatnonzero(d > 1)
        if len(where):
            miss = d[where] - 1
            self.gaps += len(where)
            self.missing_samples += int(miss.sum())
            first_missing = out_idx[where] - miss
            new = list(zip(first_missing.tolist(), miss.tolist()))
            self.new_gaps = new
            room = self.max_gap_list - len(self.gap_list)
            if room > 0:
                self.gap_list.extend(new[:room])
        self._emitted_last = int(out_idx[-1])
        self.last_index = self._emitted_last
        self.emitted += len(out_idx)
        self._recent = np.concatenate([self._recent, out_idx])[-max(self.window, 1):]

    def to_dict(self) -> dict:
        return {
            "samples_received": self.received,
            "samples_written": self.emitted,
            "first_sample_index": self.first_index,
            "last_sample_index": self.last_index,
            "sequence_gaps": self.gaps,
            "missing_samples": self.missing_samples,
            "gap_list": [list(g) for g in self.gap_list],
            "gap_list_columns": ["first_missing_index", "missing_samples"],
            "gap_list_truncated": self.gaps > len(self.gap_list),
            "duplicates": self.duplicates,
            "out_of_order": self.out_of_order,
            "out_of_window": self.out_of_window,
            "reorder_window_samples": self.window,
        }


class EventLog:
    """Events for the ``/events`` channel, bounded per kind (the rest are summarised)."""

    def __init__(self, max_per_kind: int = 1000):
        self.max_per_kind = max_per_kind
        self.t: list[int] = []
        self.idx: list[int] = []
        self.kinds: list[str] = []
        self.details: list[dict] = []
        self.counts: dict[str, int] = {}
        self.kept: dict[str, int] = {}

    def count_only(self, kind: str, n: int = 1):
        """Count ``n`` events of ``kind`` that have no details to keep (summarised at the end)."""
        self.counts[kind] = self.counts.get(kind, 0) + n

    def add(self, kind: str, t_ns: int, sample_index: int = 0, /, **detail):
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if self.kept.get(kind, 0) >= self.max_per_kind:
            return
        self.kept[kind] = self.kept.get(kind, 0) + 1
        self.t.append(int(t_ns))
        self.idx.append(int(sample_index) & 0xFFFFFFFF)
        self.kinds.append(kind)
        self.details.append(detail)

    def finalise(self, t_end_ns: int):
        """Add one ``events_truncated`` event per kind that went over the bound."""
        for kind, n in sorted(self.counts.items()):
            kept = self.kept.get(kind, 0)
            if n > kept and kind != "events_truncated":
                self.t.append(int(t_end_ns))
                self.idx.append(0)
                self.kinds.append("events_truncated")
                self.details.append({"kind": kind, "total": n, "kept": kept,
                                     "note": "the link_stats metadata has the full counts"})

    def sorted_arrays(self):
        order = np.argsort(np.asarray(self.t, dtype=np.int64), kind="stable")
        t = np.asarray(self.t, dtype=np.int64)[order]
        idx = np.asarray(self.idx, dtype=np.int64)[order]
        return t, idx, [self.kinds[i] for i in order], [self.details[i] for i in order]

    def __len__(self):
        return len(self.t)
