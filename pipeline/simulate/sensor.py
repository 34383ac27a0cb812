"""Sensor errors of the thesis's board, applied last (after motion and physics).

Error model, per sensor, in SI units (``m`` measured, nominal SI as ``counts_to_si`` gives it)::

    accel:  m_a = S_a f + o_a + n_a                      f: true specific force, m/s^2
    gyro:   m_g = S_g w + b_g(t) + n_g                   w: true angular rate, rad/s
    mag:    m_m = S_m B + h_m + n_m                      B: true field in the sensor frame, uT
    counts = si_to_counts(m_a, m_g, m_m)                 quantisation and saturation (headmon.device)

The thesis calibrates the *inverse* (its eq. 4/5/24): ``true = C m + c``; so the forward
matrix is ``S = C^-1`` and the offset ``o = -C^-1 c``. Both forms are recorded in the truth
(``truth_meta["sensor"]``, ``["inverse_model"]``) and :func:`invert` undoes them.

Where the numbers come from:

- accelerometer ``C_a, c_a``: centred on the thesis's measured matrices (§4.1.1: diagonal
  0.959-0.962, cross-axis up to 0.049, biases -17.8/11.8/20.3 mg), each entry jittered per
  device (sd 0.01 on the matrix, 10 mg on the bias), so every seed is another board of the
  same kind. White noise 220 ug/sqrt(Hz) (LSM303DLHC datasheet, the successor of the
  thesis's LSM303DLH, which states none), i.e. 1.6 mg RMS at 100 Hz: below the 3.9 mg LSB,
  which is why the thesis's Table 4.2 kurtosis is far above 3 (quantised low noise is
  peaked). z noise is 1.5x x/y (LSM303 parts have a noisier z axis; Table 4.2 z is least peaked).
- gyroscope ``C_g, c_g``: centred on §4.1.2 (diagonal 0.93-1.00, cross-axis up to 0.043,
  biases 5.56/-12.82/-0.16 deg/s) with sd 0.01 and 2 deg/s. Rate noise density
  0.023 deg/s/sqrt(Hz) (LPR430AL/LPR430AH datasheets, typ.), 0.16 deg/s RMS at 100 Hz:
  a quarter of the 0.59 deg/s LSB of the roll/pitch channels, about one LSB of yaw (again
  matching Table 4.2: x, y extremely peaked, z much less). Bias drift: first-order
  Gauss-Markov (a bounded random walk), sd 0.3 deg/s, correlation time 1800 s, i.e. a rate
  random walk of 0.01 deg/s/sqrt(s) over minutes — typical of un-compensated analog MEMS
  gyros of that generation (temperature-driven zero-rate drift).
- magnetometer: per-axis gain error sd 3 % and a symmetric soft-iron matrix
  (off-diagonal sd 2 %), hard iron sd 10 uT per axis (battery, helmet and board parts), white
  noise 0.3 uT RMS (AMR magnetometers of that period: ~2-3 mgauss at the 1.3 gauss range);
  Table 4.2's kurtosis near 3 for the magnetometer follows since that noise is several LSB.
- clock: the sample clock runs ``clock_drift_ppm`` fast (crystal tolerance, sd 20 ppm) and
  each sample instant jitters with sd 50 us (RTOS task release jitter); truth is evaluated
  at the true instants, while the device's files assume the nominal rate.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from headmon.quat import GRAVITY

DEG = np.pi / 180.0

THESIS_ACC_C = np.array([[0.9593, 0.0044, 0.005], [0.0487, 0.9624, 0.0068], [-0.0046, -0.0149, 0.9607]])
THESIS_ACC_c_g = np.array([-0.0178, 0.0118, 0.0203])           # g
THESIS_GYRO_C = np.array([[0.9451, 0.0197, 0.0003], [-0.0082, 0.9304, -0.0097], [0.02, 0.0427, 1.0017]])
THESIS_GYRO_c_dps = np.array([5.5561, -12.8228, -0.1553])     # deg/s


def _affine(x, S, o, noise):
    """``x @ S.T + o + noise`` for (N, 3) x, written per column (faster than matmul here)."""
    out = x[:, 0:1] * S[:, 0] + x[:, 1:2] * S[:, 1] + x[:, 2:3] * S[:, 2]
    out += o
    out += noise
    return out


@dataclass
class SensorModel:
    """One device's error parameters (see module docstring); SI units throughout."""

    accel_matrix: np.ndarray        # S_a (3,3)
    accel_offset: np.ndarray        # o_a (3,) m/s^2
    gyro_matrix: np.ndarray         # S_g (3,3)
    gyro_bias: np.ndarray           # b_g at t=0 (3,) rad/s
    gyro_bias_sd: float             # rad/s, stationary sd of the Gauss-Markov bias drift
    gyro_bias_tau_s: float          # s, its correlation time
    mag_matrix: np.ndarray          # S_m (3,3): sensor gain x soft iron
    mag_offset: np.ndarray          # h_m (3,) uT hard iron
    accel_noise_density: np.ndarray  # (3,) m/s^2/sqrt(Hz)
    gyro_noise_density: np.ndarray   # (3,) rad/s/sqrt(Hz)
    mag_noise_rms: np.ndarray        # (3,) uT
    clock_drift_ppm: float
    jitter_rms_ns: float
    noise: bool = True

    @classmethod
    def draw(cls, rng: np.random.Generator, noise: bool = True, errors: bool = True) -> "SensorModel":
        """A random board around the thesis's measured calibration (``errors=False``: ideal)."""
        if errors:
            Ca = THESIS_ACC_C + rng.normal(0, 0.01, (3, 3))
            ca = (THESIS_ACC_c_g + rng.normal(0, 0.010, 3)) * GRAVITY
            Cg = THESIS_GYRO_C + rng.normal(0, 0.01, (3, 3))
            cg = (THESIS_GYRO_c_dps + rng.normal(0, 2.0, 3)) * DEG
            gain = np.diag(1 + rng.normal(0, 0.03, 3))
            e = rng.normal(0, 0.02, (3, 3))
            soft = np.eye(3) + (e + e.T) / 2 - np.diag(np.diag(e))
            Sm = gain @ soft
            hm = rng.normal(0, 10.0, 3)
            drift = float(np.clip(rng.normal(0, 20.0), -60, 60))
        else:
            Ca, ca, Cg, cg, Sm, hm, drift = np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), 0.0
            rng.normal(size=37)  # keep the stream position independent of `errors`
        Sa = np.linalg.inv(Ca)
        Sg = np.linalg.inv(Cg)
        return cls(
            accel_matrix=Sa, accel_offset=-Sa @ ca,
            gyro_matrix=Sg, gyro_bias=-Sg @ cg,
            gyro_bias_sd=0.3 * DEG if errors else 0.0, gyro_bias_tau_s=1800.0,
            mag_matrix=Sm, mag_offset=hm,
            accel_noise_density=np.array([220e-6, 220e-6, 330e-6]) * GRAVITY,
            gyro_noise_density=np.full(3, 0.023 * DEG),
            mag_noise_rms=np.full(3, 0.3),
            clock_drift_ppm=drift, jitter_rms_ns=50_000.0 if errors else 0.0,
            noise=noise,
        )

    # -- application ---------------------------------------------------------------
    def noise_sd(self, rate_hz):
        """White-noise sd per sample (accel, gyro, mag), each (3,): density * sqrt(rate/2)."""
        bw = np.sqrt(rate_hz / 2.0)
        k = 1.0 if self.noise else 0.0
        return self.accel_noise_density * bw * k, self.gyro_noise_density * bw * k, self.mag_noise_rms * k

    def bias_path(self, rng, n, dt, state):
        """Gyro bias (n, 3) rad/s continuing from ``state`` (3,) (Gauss-Markov deviation)."""
        if self.gyro_bias_sd <= 0 or n == 0:
            return np.tile(self.gyro_bias, (n, 1)), state
        a = np.exp(-dt / self.gyro_bias_tau_s)
        drive = rng.standard_normal((n, 3)) * (self.gyro_bias_sd * np.sqrt(1 - a * a))
        dev = np.empty((n, 3))
        for j in range(3):
            dev[:, j], _ = lfilter([1.0], [1.0, -a], drive[:, j], zi=[a * state[j]])
        return self.gyro_bias + dev, dev[-1].copy()

    def measure(self, f, w, b, bias, rng, rate_hz):
        """Nominal-SI readings (accel, gyro, mag) of true f, w, b with gyro bias path ``bias``."""
        sa, sg, sm = self.noise_sd(rate_hz)
        n = f.shape[0]
        noise = rng.standard_normal((n, 9), dtype=np.float32)
        if self.noise:
            noise *= np.concatenate([sa, sg, sm]).astype(np.float32)
        else:
            noise[:] = 0
        ma = _affine(f, self.accel_matrix, self.accel_offset, noise[:, 0:3])
        mg = _affine(w, self.gyro_matrix, bias, noise[:, 3:6])
        mm = _affine(b, self.mag_matrix, self.mag_offset, noise[:, 6:9])
        return ma, mg, mm

    # -- records ---------------------------------------------------------------------
    def to_meta(self, rate_hz) -> dict:
        sa, sg, sm = self.noise_sd(rate_hz)
        Ca = np.linalg.inv(self.accel_matrix)
        Cg = np.linalg.inv(self.gyro_matrix)
        Cm = np.linalg.inv(self.mag_matrix)
        return {
            "model": "m = S x + o + n (x true, m nominal SI = counts_to_si(raw)); then si_to_counts",
            "units": {"accel": "m/s^2", "gyro": "rad/s", "mag": "uT", "accel_noise_density": "m/s^2/sqrt(Hz)",
                      "gyro_noise_density": "rad/s/sqrt(Hz)", "noise_sd": "per sample, SI"},
            "accel": {"matrix": self.accel_matrix.tolist(), "offset": self.accel_offset.tolist(),
                      "noise_density": self.accel_noise_density.tolist(), "noise_sd": sa.tolist()},
            "gyro": {"matrix": self.gyro_matrix.tolist(), "bias_t0": self.gyro_bias.tolist(),
                     "bias_drift": {"model": "first-order Gauss-Markov", "sd": self.gyro_bias_sd,
                                    "tau_s": self.gyro_bias_tau_s,
                                    "rate_random_walk": self.gyro_bias_sd * np.sqrt(2 / self.gyro_bias_tau_s),
                                    "per_sample_truth": "truth.parquet gyro_bias_x/y/z"},
                     "noise_density": self.gyro_noise_density.tolist(), "noise_sd": sg.tolist()},
            "mag": {"matrix": self.mag_matrix.tolist(), "hard_iron": self.mag_offset.tolist(),
                    "noise_sd": sm.tolist()},
            "clock": {"drift_ppm": self.clock_drift_ppm, "jitter_rms_ns": self.jitter_rms_ns},
            "noise_enabled": bool(self.noise),
            "thesis_form": {
                "doc": "true = C m + c (thesis eq. 4/24), m and true in SI",
                "accel_C": Ca.tolist(), "accel_c": (-Ca @ self.accel_offset).tolist(),
                "gyro_C": Cg.tolist(), "gyro_c_t0": (-Cg @ self.gyro_bias).tolist(),
                "mag_C": Cm.tolist(), "mag_c": (-Cm @ self.mag_offset).tolist(),
            },
        }


def invert(meta_sensor: dict, accel, gyro, mag, gyro_bias=None):
    """Undo the recorded error model: true (f, w, B) from nominal-SI readings.

    ``meta_sensor`` is ``truth_meta["sensor"]``; ``gyro_bias`` (N, 3) the per-sample bias from
    the truth (defaults to the bias at t=0). Quantisation, noise and saturation remain.
    """
    Sa = np.asarray(meta_sensor["accel"]["matrix"])
    oa = np.asarray(meta_sensor["accel"]["offset"])
    Sg = np.asarray(meta_sensor["gyro"]["matrix"])
    bg = np.asarray(meta_sensor["gyro"]["bias_t0"]) if gyro_bias is None else np.asarray(gyro_bias)
    Sm = np.asarray(meta_sensor["mag"]["matrix"])
    hm = np.asarray(meta_sensor["mag"]["hard_iron"])
    f = np.linalg.solve(Sa, (np.asarray(accel) - oa).T).T
    w = np.linalg.solve(Sg, (np.asarray(gyro) - bg).T).T
    b = np.linalg.solve(Sm, (np.asarray(mag) - hm).T).T
    return f, w, b
