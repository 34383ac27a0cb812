"""A built-in simulated device for ``headmon live --sim SCENARIO``.

:class:`headmon.ingest.emulator.DeviceEmulator` (a pty that speaks the device protocol,
paced in real time) fed with the counts of a :func:`headmon.simulate.simulate` session, so
the live view shows a known motion (default ``dizzyfix``: the Epley manoeuvre the DizzyFIX
assistant guided). The emulator sends row ``(i - first_sample_index) mod N`` of the session
for device sample index ``i`` (the session repeats), so :meth:`SimDevice.truth_quat` gives
the true sensor-to-ENU orientation of any sample the host receives; ``start_s`` starts the
stream that far into the session (e.g. just before a manoeuvre).

The device is ideal (``errors=False``: no misalignment, bias or hard iron, only white noise
and quantisation) because the live path fuses nominal, uncalibrated SI values; the
simulator's geomagnetic field points 14.9 deg west of north (its declination: Montreal's, see
:mod:`headmon.simulate.base`), which :attr:`SimDevice.declination_deg` gives for the filter.
"""
from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from headmon.ingest.emulator import DeviceEmulator


class SimDevice:
    """Context manager: ``with SimDevice("dizzyfix") as dev: dev.port``."""

    def __init__(self, scenario: str = "dizzyfix", seed: int = 0, speed: float = 1.0, noise: bool = True,
                 first_sample_index: int = 0, start_s: float = 0.0, **options):
        from headmon.simulate import simulate
        self.session = simulate(scenario, seed=seed, errors=False, noise=noise, **options)
        self.scenario = scenario
        raw = np.asarray(self.session.raw, np.int16)
        # start_s: the stream begins this far into the session (then wraps round)
        self.offset = int(round(start_s * self.session.descriptor.sample_rate_hz)) % len(raw)
        self.raw = np.roll(raw, -self.offset, axis=0)
        self.descriptor = self.session.descriptor
        self.speed = speed
        self.first_sample_index = int(first_sample_index)
        self.emulator: DeviceEmulator | None = None   # the running pty device, once started

    @property
    def declination_deg(self) -> float:
        """Declination of the simulator's earth field (deg east), for FuseParams.declination_deg."""
        b = np.asarray(self.session.scenario.earth_field, float)
        return math.degrees(math.atan2(b[0], b[1]))

    def truth_quat(self, sample_index) -> np.ndarray:
        """(n, 4) true sensor-to-ENU quaternions (w, x, y, z) of device sample indices."""
        i = (np.asarray(sample_index, np.int64) - self.first_sample_index + self.offset) % len(self.raw)
        return np.asarray(self.session.truth["quat"])[i]

    def start(self, emulator_cls=None, **kw):
        from headmon.ingest.emulator import DeviceEmulator
        cls = emulator_cls or DeviceEmulator
        self.emulator = cls(raw=self.raw, descriptor=self.descriptor, speed=self.speed,
                            first_sample_index=self.first_sample_index, **kw).start()
        return self

    @property
    def port(self) -> str:
        """The pty's path (the device is started: :meth:`start`, or ``with``)."""
        port = self.emulator.port if self.emulator is not None else None
        assert port is not None, "SimDevice.port before start()"
        return port

    def close(self):
        if self.emulator is not None:
            self.emulator.close()

    def __enter__(self):
        return self.start() if self.emulator is None else self

    def __exit__(self, *exc):
        self.close()
        return False
