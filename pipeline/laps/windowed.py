"""``headmon laps`` over a long recording in windows, so memory stays flat in its length.

Each window ``[c0, c1)`` of ``window_s`` is analysed (:func:`headmon.laps.core.analyse`) with
``overlap_s`` of context each side; it contributes the half laps that start in it and the
per-sample outputs of its own samples. The overlap is far longer than a half lap and than
the orientation filters' convergence, so a half lap near a window edge is seen whole by the
window it starts in. Track positions of a window are put on the same half of the lap as the
previous window's (compared over the overlap: a window that starts mid-straight cannot tell
which straight it is on); half laps and bouts are numbered again over the whole recording.

The stitcher reads nothing itself: the caller gives it each window's arrays (the dict of
:func:`headmon.laps.files.read_input`) and writes what it returns.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from headmon.laps.core import HALF_LAP_UNITS, LapsParams, analyse
from headmon.laps.track import Track


@dataclass
class WindowSamples:
    """Per-sample outputs of one window's own samples (the arrays of ``/speed``,
    ``/orientation`` and ``/accel_world``); ``half_lap`` numbered over the recording."""

    t_ns: np.ndarray
    sample_index: np.ndarray
    speed: np.ndarray
    speed_variance: np.ndarray
    track_position: np.ndarray
    forward_accel: np.ndarray
    half_lap: np.ndarray
    orientation: np.ndarray
    rpy: np.ndarray
    gyro_bias: np.ndarray
    flags: np.ndarray
    accel_world: np.ndarray


class WindowedLaps:
    """Stitch per-window :func:`analyse` results into one half-lap table and one stream.

    >>> w = WindowedLaps(track, params, window_s=3600, overlap_s=600)      # doctest: +SKIP
    >>> for c0, c1, lo, hi in w.windows(t_first_ns, t_last_ns):             # doctest: +SKIP
    ...     part = w.add(read(lo, hi), c0, c1)   # None when the window has no samples
    >>> w.table()                                                           # doctest: +SKIP
    """

    def __init__(self, track: Track = Track(), params: LapsParams = LapsParams(), window_s=3600.0, overlap_s=600.0):
        self.track, self.params = track, params
        self.window_ns, self.overlap_ns = int(window_s * 1e9), int(overlap_s * 1e9)
        self.rows: dict[str, list] = {k: [] for k in HALF_LAP_UNITS}
        self.messages: list[str] = []
        self.passes: list[str] = []
        self.n_samples = 0
        self.rate_hz: float | None = None
        self.direction = 1
        self.track_out = track            # with the detected skating direction once known
        self._bout_offset = 0
        self._prev_tail: tuple[np.ndarray, np.ndarray] | None = None   # (t_ns, track position) of the previous window's last overlap

    def windows(self, t_first_ns, t_last_ns):
        """``(c0, c1, read_from_ns, read_to_ns)`` of every window, the read range inclusive."""
        c0 = t_first_ns
        while c0 <= t_last_ns:
            c1 = min(c0 + self.window_ns, t_last_ns + 1)
            yield c0, c1, c0 - self.overlap_ns, c1 + self.overlap_ns - 1
            c0 = c1

    def add(self, d: dict, c0: int, c1: int) -> WindowSamples | None:
        """Analyse one window's arrays (with their context) and keep its half laps; returns
        the per-sample outputs of its own samples ``[c0, c1)``, or None if it has none."""
        if len(d["t_ns"]) < 2:
            return None
        r = analyse(d["t_ns"], d["gyro"], d["accel"], d["mag"], orientation=d["orientation"],
                    gyro_bias=d["gyro_bias"], sample_index=d["sample_index"], track=self.track, params=self.params)
        self.rate_hz = self.rate_hz or r.rate_hz
        self.passes = self.passes or r.passes
        if r.n_half_laps:
            self.direction, self.track_out = r.boundaries.direction, r.track
        flip = self._flipped(r)
        L = self.track.length_m
        position = np.mod(r.track_position + L / 2, L) if flip else r.track_position.copy()
        starts = np.array(r.table["t_start_ns"], dtype=np.int64)
        for j in np.flatnonzero((starts >= c0) & (starts < c1)):
            for k in HALF_LAP_UNITS:
                v = r.table[k][j]
                if k == "start_position_m" and flip:
                    v = float(np.mod(v + L / 2, L))
                if k == "bout":
                    v = int(v) + self._bout_offset
                self.rows[k].append(v)
        if r.n_half_laps and self.rows["bout"]:
            self._bout_offset = max(self.rows["bout"]) + 1
        self.messages += [m for m in r.messages if not m.startswith("no skating") and m not in self.messages]
        tail = (r.t_ns >= c1 - self.overlap_ns) & (r.t_ns < c1)
        self._prev_tail = (r.t_ns[tail], position[tail]) if r.n_half_laps else None
        own = (r.t_ns >= c0) & (r.t_ns < c1)
        self.n_samples += int(own.sum())
        if not own.any():
            return None
        t = r.t_ns[own]
        return WindowSamples(
            t_ns=t, sample_index=d["sample_index"][own], speed=r.speed[own],
            speed_variance=r.speed_variance[own], track_position=position[own], forward_accel=r.forward_accel[own],
            half_lap=self._half_lap_numbers(t), orientation=r.orientation[own], rpy=r.rpy[own],
            gyro_bias=r.gyro_bias[own], flags=np.asarray(r.flags[own], np.uint8), accel_world=r.accel_world[own])

    def _flipped(self, r) -> bool:
        """True when this window's track positions lie half a lap from the previous window's
        over their common overlap."""
        if self._prev_tail is None or not len(self._prev_tail[0]) or not r.n_half_laps:
            return False
        L = self.track.length_m
        t_prev, s_prev = self._prev_tail
        cur = np.interp(t_prev, r.t_ns, np.unwrap(r.track_position * 2 * np.pi / L)) * L / (2 * np.pi)
        diff = np.angle(np.exp(2j * np.pi * (cur - s_prev) / L)) * L / (2 * np.pi)
        ok = np.isfinite(diff)
        return bool(ok.any() and abs(abs(np.median(diff[ok])) - L / 2) < L / 4)

    def _half_lap_numbers(self, t):
        """Half-lap number (1-based over the recording, 0 outside one) of each time stamp."""
        starts = np.array(self.rows["t_start_ns"], dtype=np.int64)
        if not len(starts):
            return np.zeros(len(t), np.int32)
        ends = np.array(self.rows["t_end_ns"], dtype=np.int64)
        k = np.searchsorted(starts, t, side="right") - 1
        inside = (k >= 0) & (t < ends[np.clip(k, 0, None)])
        return np.where(inside, k + 1, 0).astype(np.int32)

    def table(self) -> dict:
        """The half-lap table over every window (:data:`HALF_LAP_UNITS` columns), numbered."""
        self.rows["half_lap"] = list(range(1, len(self.rows["t_start_ns"]) + 1))
        self.rows["lap"] = [(h - 1) // 2 + 1 for h in self.rows["half_lap"]]
        return self.rows
