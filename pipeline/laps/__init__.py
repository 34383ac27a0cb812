"""headmon.laps: speed-skating half laps, speeds, track position and skating-aware
orientation (thesis §5.3).

>>> from headmon.laps import analyse, make_track, LapsParams
>>> r = analyse(t_ns, gyro, accel, mag, track=make_track("short"))   # doctest: +SKIP
>>> r.table["speed_mps"], r.speed, r.track_position, r.orientation  # doctest: +SKIP

Modules: :mod:`.track` (oval geometry), :mod:`.halflaps` (boundary detection),
:mod:`.speed` (half-lap speeds, Kalman speed), :mod:`.orient` (centripetal correction),
:mod:`.core` (:func:`analyse`, per-half-lap table, comparison), :mod:`.files` (file wrapper).
"""
from headmon.laps.core import LapsParams, LapsResult, analyse, compare_traces
from headmon.laps.track import Track, make_track

__all__ = ["analyse", "LapsParams", "LapsResult", "compare_traces", "Track", "make_track", "laps_file"]


def __getattr__(name):
    if name == "laps_file":
        from headmon.laps.files import laps_file
        return laps_file
    raise AttributeError(name)
