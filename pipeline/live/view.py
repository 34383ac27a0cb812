"""Terminal views of a live session: a redrawn status line on a TTY, or JSON lines for scripts.

Both are sinks of :class:`headmon.live.session.LiveSession` (they implement ``status(dict)``
and ``event(kind, detail)``); the dict is :meth:`LiveSession.status`. Angles are the
thesis's roll, pitch and yaw (its Figure 1.3; ``headmon.quat.to_rpy``) in degrees, angular
rates the gyroscope's in deg/s (sensor frame, nominal sensitivities), link quality the
decoder's CRC failures, the packets lost (sequence jumps) and the sample gaps.
"""
from __future__ import annotations

import json
import sys
from typing import Protocol


class LiveSink(Protocol):
    """A view the ``headmon live`` command hands to the session: ``status(dict)`` and
    ``event(kind, detail)`` calls, then ``close()`` at the end (a sink may also have
    ``pose(PoseUpdate)``: the session looks each of them up, so any may be missing there)."""

    def status(self, d: dict) -> None: ...

    def event(self, kind: str, detail: dict) -> None: ...

    def close(self) -> None: ...


def format_status(d: dict) -> str:
    """One line (no newline) for a terminal: pose, rates, rate, link quality, latency."""
    parts = []
    if "roll_deg" in d:
        parts.append(f"roll {d['roll_deg']:+7.1f}  pitch {d['pitch_deg']:+6.1f}  yaw {d['yaw_deg']:+7.1f} deg")
        if "gyro_dps" in d:
            g = d["gyro_dps"]
            parts.append(f"rate x {g[0]:+6.1f} y {g[1]:+6.1f} z {g[2]:+6.1f} deg/s")
        if d.get("flags", 0) & 4:
            parts.append("init")
    else:
        parts.append("waiting for samples")
    parts.append(f"{d.get('sample_rate_hz', 0.0):5.1f} Hz")
    parts.append(f"CRC {d.get('crc_errors', 0)}  lost {d.get('lost_frames', 0)}  gaps {d.get('gaps', 0)} "
                 f"({d.get('missing_samples', 0)} missing)")
    lat = d.get("latency_ms", {})
    if lat.get("count"):
        parts.append(f"latency {lat['median']:.1f} ms")
    if not d.get("connected", True):
        parts.append("DISCONNECTED, retrying")
    return " | ".join(parts)


class TerminalView:
    """A single status line redrawn in place (carriage return, erase line) on ``stream``."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stderr
        self._drawn = False

    def status(self, d: dict):
        import shutil
        width = shutil.get_terminal_size((160, 24)).columns - 1   # a wrapped line could not be redrawn
        self.stream.write("\r\x1b[K" + format_status(d)[:max(width, 20)])
        self.stream.flush()
        self._drawn = True

    def event(self, kind, detail):
        if kind in ("disconnected", "reconnected", "device_restarted"):
            self.line(f"{kind}: " + ", ".join(f"{k}={v}" for k, v in detail.items()))

    def line(self, text):
        """Print a message above the status line."""
        if self._drawn:
            self.stream.write("\r\x1b[K")
        self.stream.write(text + "\n")
        self.stream.flush()

    def close(self):
        if self._drawn:
            self.stream.write("\n")
            self.stream.flush()
            self._drawn = False


class JsonLinesView:
    """One JSON object per status update (``"type": "status"``) and per link event
    (``"type": "event"``) on ``stream`` (stdout), flushed at once."""

    def __init__(self, stream=None):
        self.stream = stream or sys.stdout

    def status(self, d: dict):
        self._write(dict(type="status", **d))

    def event(self, kind, detail):
        self._write({"type": "event", "kind": kind, **detail})

    def _write(self, obj):
        try:
            self.stream.write(json.dumps(obj, separators=(",", ":")) + "\n")
            self.stream.flush()
        except BrokenPipeError:   # `headmon live --json-lines | head` must not kill the recording
            pass

    def close(self):
        pass
