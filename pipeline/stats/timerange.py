"""A time range inside one recording: ``headmon stats --start TIME --end TIME`` (issue 29, the
day of surgery inside one continuous recording: the study's ``split_at``).

A bound is either

- an ISO 8601 date and time with a UTC offset (``2026-01-06T00:01:00+01:00``, ``...Z``): that
  instant;
- an ISO 8601 date and time without one (``2026-01-06T00:01:00``): the wall-clock time in
  ``--tz`` when given, else in the time zone the recording's metadata records
  (:func:`headmon.stats.daily.recorded_tz`); with neither it is refused (no guessing of UTC);
- a number of seconds from the recording's first sample, optionally with a unit: ``90``,
  ``90s``, ``15min``, ``1.5h``.

The range holds the samples with ``start <= t < end`` (:data:`RULE`): a bound falling inside an
activity window cuts it, its samples inside the range keep the window's label and count, the
others do not (the statistics are over samples). Either bound may be left open. A range that
holds no sample of the recording (wholly before its first or after its last sample, or in a
gap) is refused, naming the bound and the recording's span; a range reaching past an end of the
recording is cut to it, and the output's metadata records both (:func:`metadata`).
"""
from __future__ import annotations

import datetime as dt
import re
from dataclasses import dataclass

from headmon.errors import ConfigError, InputError

RULE = ("samples with start <= t < end; an activity window (and a walking bout) cut by a bound counts with its "
        "samples inside the range")
_UNITS = {"": 1.0, "s": 1.0, "min": 60.0, "h": 3600.0}
_OFFSET = re.compile(r"(\d+(?:\.\d*)?|\.\d+)\s*(s|min|h)?\Z")


@dataclass(frozen=True)
class Bound:
    """One bound as given: ``kind`` ``instant`` (``ns`` since the Unix epoch), ``local`` (a
    wall-clock ``local`` time, its zone still to come) or ``offset`` (``ns`` after the first
    sample). ``text``: as given; ``option``: ``--start`` or ``--end`` (for messages)."""
    text: str
    option: str
    kind: str
    ns: int | None = None
    local: dt.datetime | None = None


def _epoch_ns(d: dt.datetime) -> int:
    delta = d - dt.datetime(1970, 1, 1, tzinfo=dt.timezone.utc)
    return (delta.days * 86400 + delta.seconds) * 10**9 + delta.microseconds * 1000


def parse_bound(text, option="--start") -> Bound:
    """``text`` as a :class:`Bound`; ConfigError naming ``option`` for anything else."""
    s = str(text).strip()
    m = _OFFSET.fullmatch(s)
    if m:
        return Bound(s, option, "offset", ns=int(round(float(m.group(1)) * _UNITS[m.group(2) or ""] * 1e9)))
    if s.startswith("-") and _OFFSET.fullmatch(s[1:]):
        raise ConfigError(f"{option} {s!r}: a time before the recording's first sample; give seconds from it (0 or "
                          "more) or an ISO 8601 time")
    d = None
    if re.match(r"\d{4}-\d\d-\d\d[T ]\d", s):   # a date alone would be midnight by accident
        try:
            d = dt.datetime.fromisoformat(s[:-1] + "+00:00" if s.endswith(("Z", "z")) else s)
        except ValueError:
            d = None
    if d is None:
        raise ConfigError(f"{option} {s!r}: not a time; give an ISO 8601 date and time (2026-01-06T00:01:00+01:00, "
                          "or without the offset for --tz's or the recording's time zone) or seconds from the "
                          "recording's first sample (90, 15min, 1.5h)")
    if d.tzinfo is None:
        return Bound(s, option, "local", local=d)
    return Bound(s, option, "instant", ns=_epoch_ns(d))


def iso(ns: int, tz=None) -> str:
    """``ns`` as ISO 8601 to the millisecond, in ``tz`` (UTC when None), with its offset."""
    d = dt.datetime.fromtimestamp(ns // 10**9, tz or dt.timezone.utc) + dt.timedelta(microseconds=(ns % 10**9) // 1000)
    return d.isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class TimeRange:
    """A resolved range: ``start_ns``/``end_ns`` (None: open), ``tz`` the zone a wall-clock
    bound was read in (and messages are written in), ``tz_name`` and where it came from."""
    start: Bound | None
    end: Bound | None
    start_ns: int | None
    end_ns: int | None
    tz: object = None
    tz_name: str | None = None
    tz_source: str | None = None
    source: str | None = None

    def clip_windows(self, a, b):
        """Windows ``[a, b)`` (ns arrays) cut to the range: (a, b, keep mask) with ``a < b``."""
        import numpy as np
        a = np.asarray(a, np.int64)
        b = np.asarray(b, np.int64)
        if self.start_ns is not None:
            a = np.maximum(a, self.start_ns)
        if self.end_ns is not None:
            b = np.minimum(b, self.end_ns)
        return a, b, b > a


def _named(bound: Bound, source, ns=None, tz=None) -> str:
    """``--start TEXT (source) = ISO``: the bound as given, where from, and the instant it is (when
    the text is not already that instant written out)."""
    at = "" if ns is None or bound.kind == "instant" and bound.text.endswith(("Z", "z", "+00:00")) \
        else f" = {iso(ns, tz)}"
    return f"{bound.option} {bound.text}" + (f" ({source})" if source else "") + at


def _instant(b: Bound, first_ns: int, tz, where, source) -> int:
    """The instant (ns since the Unix epoch) bound ``b`` is: an offset from ``first_ns``, an
    instant as given, or a wall-clock time read in ``tz`` (ConfigError when there is none)."""
    if b.kind == "offset":
        assert b.ns is not None   # parse_bound gives an offset its ns
        return first_ns + b.ns
    if b.kind == "instant":
        assert b.ns is not None   # and an instant its ns
        return b.ns
    assert b.local is not None   # a local bound has its wall-clock time
    if tz is None:
        raise ConfigError(f"{where}: {_named(b, source)} has no UTC offset, and no time zone is given (--tz) "
                          "or recorded in the file: write it with its offset (e.g. "
                          f"{b.local.isoformat()}+01:00) or give the zone (--tz Europe/Zurich)")
    # fold 0: in the hour repeated at the end of summer time, the first of the two
    return _epoch_ns(b.local.replace(tzinfo=tz))


def resolve(start, end, meta: dict, first_ns: int, last_ns: int, tz_given=None, where="", source=None) -> TimeRange:
    """The range ``[start, end)`` (texts, or None for an open end) of a recording whose samples
    run from ``first_ns`` to ``last_ns`` (metadata ``meta``); ``tz_given``: ``--tz``. ``source``:
    where the bounds came from, for messages (the study's ``split_at of study.csv line 3``).
    ConfigError for an unreadable bound or an empty range; InputError for a range that holds no
    part of the recording."""
    from headmon.stats.daily import parse_tz, recorded_tz
    bounds = [parse_bound(t, o) if t is not None and str(t).strip() else None
              for t, o in ((start, "--start"), (end, "--end"))]
    tz = tz_name = tz_source = None
    if tz_given:
        tz, tz_name, tz_source = parse_tz(tz_given), str(tz_given), "given (--tz)"
    elif recorded_tz(meta):
        tz_name = recorded_tz(meta)
        tz, tz_source = parse_tz(tz_name), "recorded"
    a, e = (None if b is None else _instant(b, first_ns, tz, where, source) for b in bounds)
    sb, eb = bounds
    span = f"the recording runs from {iso(first_ns, tz)} to {iso(last_ns, tz)}"
    if sb is not None and eb is not None and a is not None and e is not None and e <= a:
        raise ConfigError(f"{where}: {_named(eb, source, e, tz)} is not after "
                          f"{_named(sb, source, a, tz)}: the range is empty")
    if sb is not None and a is not None and a > last_ns:
        raise InputError(f"{where}: {_named(sb, source, a, tz)} is after the recording's last sample: "
                         f"{span}; the range holds none of it")
    if eb is not None and e is not None and e <= first_ns:
        raise InputError(f"{where}: {_named(eb, source, e, tz)} is at or before the recording's first "
                         f"sample: {span}; the range holds none of it")
    return TimeRange(bounds[0], bounds[1], a, e, tz, tz_name, tz_source, source)


def metadata(r: TimeRange, first_ns, last_ns, n_samples) -> dict:
    """The range in the output's ``headmon`` metadata: as given, as resolved (ns and ISO), the
    samples it held, the zone of a wall-clock bound and the rule for windows it cuts."""
    def one(b: Bound | None, ns):
        if b is None:
            return {"given": None, "ns": None, "iso": None}
        return {"given": b.text, "kind": b.kind, "ns": ns, "iso": iso(ns, r.tz)}
    return {"start": one(r.start, r.start_ns), "end": one(r.end, r.end_ns),
            "first_sample_ns": first_ns, "last_sample_ns": last_ns, "samples": n_samples,
            "timezone": r.tz_name, "timezone_source": r.tz_source, "source": r.source, "rule": RULE}
