//! Signal processing on the device, in f32 (the Cortex-M3 has no FPU: this is soft float).
//!
//! * [`Calibration`]: thesis eq. (4): `calibrated = M · raw + b` per sensor, with the matrix in
//!   SI units per count so the nominal sensitivities are its diagonal by default.
//! * [`Fir`]: the low-pass FIR of thesis §4.5.1 designed by the Kaiser window method of §2.3.2
//!   (eqs. 6–8): order M = 28 (29 taps), β = 4.11, cut-off 6 Hz at 100 Hz. The window-method
//!   cut-off is the −6 dB point as in Matlab's `fir1`, gain normalised to 1 at DC. Group delay
//!   M/2 = 14 samples = 140 ms, the delay the thesis's Figure 4.14 shows.
//! * [`OrientationKf`]: the Kalman filter of thesis §4.5.2 / Appendix B as `schemas/kalman.md`
//!   defines it for the device and `headmon fuse --method kalman` alike: state
//!   `[θx, bx, θy, by, θz, bz]` (eq. 26), prediction from the gyroscope (eq. 25), correction by
//!   roll/pitch from the accelerometer and tilt-compensated yaw from the magnetometer.
use libm::{atan2f, atanf, cosf, fabsf, sinf, sqrtf};

/// Matrix + bias calibration of one triad, thesis eq. (4).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triad {
    /// SI per count, row-major; off-diagonal entries are cross-axis terms.
    pub m: [[f32; 3]; 3],
    /// SI.
    pub b: [f32; 3],
}

impl Triad {
    pub const fn diagonal(s: [f32; 3]) -> Self {
        Triad {
            m: [[s[0], 0.0, 0.0], [0.0, s[1], 0.0], [0.0, 0.0, s[2]]],
            b: [0.0; 3],
        }
    }

    #[inline]
    pub fn apply(&self, raw: &[i16]) -> [f32; 3] {
        let x = [raw[0] as f32, raw[1] as f32, raw[2] as f32];
        let mut o = [0.0f32; 3];
        for (i, oi) in o.iter_mut().enumerate() {
            *oi = self.m[i][0] * x[0] + self.m[i][1] * x[1] + self.m[i][2] * x[2] + self.b[i];
        }
        o
    }
}

/// On-device calibration of a raw sample (accelerometer m/s², gyroscope rad/s, magnetometer µT).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Calibration {
    pub accel: Triad,
    pub gyro: Triad,
    pub mag: Triad,
}

impl Calibration {
    /// The descriptor's nominal sensitivities, no bias or cross-axis terms.
    pub const fn nominal(d: &protocol::Descriptor) -> Self {
        Calibration {
            accel: Triad::diagonal(d.accel_sens),
            gyro: Triad::diagonal(d.gyro_sens),
            mag: Triad::diagonal(d.mag_sens),
        }
    }

    #[inline]
    pub fn apply(&self, raw: &protocol::RawSample) -> ([f32; 3], [f32; 3], [f32; 3]) {
        (
            self.accel.apply(&raw[0..3]),
            self.gyro.apply(&raw[3..6]),
            self.mag.apply(&raw[6..9]),
        )
    }
}

pub const FIR_ORDER: usize = 28;
pub const FIR_TAPS: usize = FIR_ORDER + 1;
pub const FIR_BETA: f32 = 4.11;
pub const FIR_CUTOFF_HZ: f32 = 6.0;

/// Zeroth-order modified Bessel function of the first kind (power series), for the window.
fn bessel_i0(x: f32) -> f32 {
    let mut sum = 1.0f32;
    let mut term = 1.0f32;
    let h = x * 0.5;
    let mut k = 1.0f32;
    while k < 30.0 {
        term *= (h / k) * (h / k);
        sum += term;
        if term < 1e-9 * sum {
            break;
        }
        k += 1.0;
    }
    sum
}

/// Kaiser-window low-pass taps (window method), normalised to unit DC gain.
pub fn kaiser_lowpass(cutoff_hz: f32, fs_hz: f32, beta: f32) -> [f32; FIR_TAPS] {
    let mut h = [0.0f32; FIR_TAPS];
    let wc = 2.0 * cutoff_hz / fs_hz; // normalised to Nyquist
    let mid = FIR_ORDER as f32 / 2.0;
    let i0b = bessel_i0(beta);
    let mut sum = 0.0;
    for (n, hn) in h.iter_mut().enumerate() {
        let t = n as f32 - mid;
        let sinc = if t == 0.0 {
            wc
        } else {
            sinf(core::f32::consts::PI * wc * t) / (core::f32::consts::PI * t)
        };
        let r = t / mid;
        let w = bessel_i0(beta * sqrtf((1.0 - r * r).max(0.0))) / i0b;
        *hn = sinc * w;
        sum += *hn;
    }
    for hn in h.iter_mut() {
        *hn /= sum;
    }
    h
}

/// A bank of `C` channels through the same FIR (direct form, circular history).
#[derive(Clone, Debug)]
pub struct Fir<const C: usize> {
    taps: [f32; FIR_TAPS],
    hist: [[f32; FIR_TAPS]; C],
    pos: usize,
    filled: usize,
}

impl<const C: usize> Fir<C> {
    pub const fn new(taps: [f32; FIR_TAPS]) -> Self {
        Fir {
            taps,
            hist: [[0.0; FIR_TAPS]; C],
            pos: 0,
            filled: 0,
        }
    }

    pub fn set_taps(&mut self, taps: [f32; FIR_TAPS]) {
        self.taps = taps;
        self.reset();
    }

    pub fn thesis(fs_hz: f32) -> Self {
        Self::new(kaiser_lowpass(FIR_CUTOFF_HZ, fs_hz, FIR_BETA))
    }

    pub fn taps(&self) -> &[f32; FIR_TAPS] {
        &self.taps
    }

    pub fn reset(&mut self) {
        self.filled = 0;
        self.pos = 0;
    }

    /// Push one sample per channel, get the filtered output. Until the history is full it is
    /// primed with the first sample (no start-up transient towards zero).
    pub fn push(&mut self, x: [f32; C]) -> [f32; C] {
        if self.filled == 0 {
            for c in 0..C {
                self.hist[c] = [x[c]; FIR_TAPS];
            }
            self.filled = FIR_TAPS;
        }
        for c in 0..C {
            self.hist[c][self.pos] = x[c];
        }
        let mut y = [0.0f32; C];
        // y[n] = sum_k h[k] x[n-k]
        for c in 0..C {
            let h = &self.hist[c];
            let mut acc = 0.0f32;
            let mut idx = self.pos;
            for k in 0..FIR_TAPS {
                acc += self.taps[k] * h[idx];
                idx = if idx == 0 { FIR_TAPS - 1 } else { idx - 1 };
            }
            y[c] = acc;
        }
        self.pos = (self.pos + 1) % FIR_TAPS;
        y
    }
}

/// Noise parameters of Appendix B as `schemas/kalman.md` reads them (the same numbers as
/// `headmon.fuse.methods.KalmanNoise`): Q per step `[[qa, qc], [qc, qb]]` per axis with
/// `qa = angle·Δt`, `qb = bias·Δt`, `qc = qb·Δt²` (the printed Q's one-sided `gX·Δt²`,
/// mirrored: a covariance is symmetric); R = diag(acc, acc, mag).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KfNoise {
    /// Angle process noise, rad²/s (Appendix B's aX, aY, aZ per second).
    pub angle_rw: f32,
    /// Gyroscope bias random walk, (rad/s)²/s (gX, gY, gZ per second).
    pub bias_rw: f32,
    /// accAngleNoise, rad².
    pub acc_angle: f32,
    /// magAngleNoise, rad².
    pub mag_angle: f32,
}

impl KfNoise {
    /// A gyro-dominated filter, since the accelerometer and magnetometer angles arrive through
    /// the FIR, 140 ms late (schemas/kalman.md says how they were chosen).
    pub const DEFAULT: KfNoise = KfNoise {
        angle_rw: 1e-5,
        bias_rw: 1e-8,
        acc_angle: 0.2,
        mag_angle: 1.0,
    };
}

impl Default for KfNoise {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// How roll and pitch are measured from the accelerometer (schemas/kalman.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tilt {
    /// `atan2(a_y, a_z)`, `atan2(−a_x, √(a_y² + a_z²))`: the exact z-y′-x″ angles (default).
    Euler,
    /// Thesis eqs. (11)–(12) as printed, in FLU: `atan(a_y / √(a_x² + a_z²))`,
    /// `atan(−a_x / √(a_y² + a_z²))`.
    Thesis,
}

/// Initial covariance per axis (p00 rad², p01, p11 (rad/s)²).
const P0: [f32; 3] = [0.1, 0.0, 1e-4];
/// Bias states are clipped to ±2°/s (VQF's `biasClip`).
pub const BIAS_CLIP: f32 = 0.035;

/// The orientation Kalman filter of thesis §4.5.2 / Appendix B, exactly as `schemas/kalman.md`
/// defines it (and `headmon fuse --method kalman` implements it; agreement is tested end to
/// end through host-sim): three 2-state filters `[θ, b]` (A, Q, R are block-diagonal; the
/// stray `1` of the printed R is a typo), prediction `θ += (u − b)Δt` with the body rates
/// mapped to z-y′-x″ angle rates, correction by the accelerometer's roll/pitch ([`Tilt`]) and
/// the heading tilt-compensated with the filter's own just-corrected roll and pitch. The
/// inputs are the FIR-filtered accelerometer and magnetometer (the caller filters). Angles
/// follow `headmon.quat.to_rpy`: `q = Rz(yaw)·Ry(pitch)·Rx(roll)`, sensor to ENU.
#[derive(Clone, Debug)]
pub struct OrientationKf {
    pub dt: f32,
    pub noise: KfNoise,
    pub tilt: Tilt,
    /// θx, θy, θz = roll, pitch, yaw (rad).
    pub angle: [f32; 3],
    /// Bias of the angle rates (rad/s).
    pub bias: [f32; 3],
    /// Per axis (p00, p01 = p10, p11).
    p: [[f32; 3]; 3],
    initialised: bool,
}

/// Wrap to (−π, π].
fn wrap_pi(a: f32) -> f32 {
    let pi = core::f32::consts::PI;
    let mut a = a;
    while a > pi {
        a -= 2.0 * pi;
    }
    while a <= -pi {
        a += 2.0 * pi;
    }
    a
}

/// Roll and pitch (rad) of the gravity direction measured by an accelerometer.
pub fn accel_roll_pitch(a: [f32; 3], tilt: Tilt) -> (f32, f32) {
    match tilt {
        Tilt::Euler => (
            atan2f(a[1], a[2]),
            atan2f(-a[0], sqrtf(a[1] * a[1] + a[2] * a[2])),
        ),
        Tilt::Thesis => (
            atanf(a[1] / sqrtf(a[0] * a[0] + a[2] * a[2])),
            atanf(-a[0] / sqrtf(a[1] * a[1] + a[2] * a[2])),
        ),
    }
}

/// Tilt-compensated yaw (rad, ENU: 0 = x axis east, π/2 = north) from the magnetometer,
/// eqs. (13)–(16): `m_h = Ry(pitch)·Rx(roll)·m`, `yaw = atan2(m_h,x, m_h,y)`.
pub fn mag_yaw(m: [f32; 3], roll: f32, pitch: f32) -> f32 {
    let (sr, cr, sp, cp) = (sinf(roll), cosf(roll), sinf(pitch), cosf(pitch));
    atan2f(
        cp * m[0] + sp * (sr * m[1] + cr * m[2]),
        cr * m[1] - sr * m[2],
    )
}

impl OrientationKf {
    pub const fn new(dt: f32, noise: KfNoise, tilt: Tilt) -> Self {
        OrientationKf {
            dt,
            noise,
            tilt,
            angle: [0.0; 3],
            bias: [0.0; 3],
            p: [P0; 3],
            initialised: false,
        }
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.dt, self.noise, self.tilt);
    }

    /// One step: gyro (rad/s), FIR-filtered accel (m/s²) and mag (any unit). Returns (roll,
    /// pitch, yaw).
    pub fn update(&mut self, gyro: [f32; 3], accel: [f32; 3], mag: [f32; 3]) -> [f32; 3] {
        let (r_acc, p_acc) = accel_roll_pitch(accel, self.tilt);
        if !self.initialised {
            // the first sample starts the filter; no filter estimate yet to tilt the heading with
            self.angle = [r_acc, p_acc, wrap_pi(mag_yaw(mag, r_acc, p_acc))];
            self.bias = [0.0; 3];
            self.p = [P0; 3];
            self.initialised = true;
            return self.angle;
        }
        let dt = self.dt;
        let qb = self.noise.bias_rw * dt;
        let (q00, q01, q11) = (self.noise.angle_rw * dt, qb * dt * dt, qb);
        let r = [
            self.noise.acc_angle,
            self.noise.acc_angle,
            self.noise.mag_angle,
        ];
        // body rates -> z-y'-x'' angle rates with the estimate before the step
        let (sr, cr) = (sinf(self.angle[0]), cosf(self.angle[0]));
        let cp = cosf(self.angle[1]);
        let cp = if fabsf(cp) < 1e-3 {
            1e-3f32.copysign(cp)
        } else {
            cp
        };
        let tp = sinf(self.angle[1]) / cp;
        let (wx, wy, wz) = (gyro[0], gyro[1], gyro[2]);
        let mut u = [
            wx + (wy * sr + wz * cr) * tp,
            wy * cr - wz * sr,
            (wy * sr + wz * cr) / cp,
        ];
        let pitch_pred = self.angle[1] + (u[1] - self.bias[1]) * dt;
        if fabsf(pitch_pred) > core::f32::consts::FRAC_PI_2 {
            // the same orientation in the canonical range |pitch| <= 90 deg:
            // (roll, pitch, yaw) == (roll + pi, +-pi - pitch, yaw + pi)
            let pi = core::f32::consts::PI;
            self.angle[1] = pi.copysign(pitch_pred) - self.angle[1];
            self.angle[0] = wrap_pi(self.angle[0] + pi);
            self.angle[2] = wrap_pi(self.angle[2] + pi);
            u[1] = -u[1];
        }
        for k in 0..3 {
            // predict: A = [[1, -dt], [0, 1]], B = [dt, 0]; P = A P A^T + Q
            let [p00, p01, p11] = self.p[k];
            let mut a = self.angle[k] + (u[k] - self.bias[k]) * dt;
            let mut b = self.bias[k];
            let mut p00 = p00 - dt * 2.0 * p01 + dt * dt * p11 + q00;
            let mut p01 = p01 - dt * p11 + q01;
            let mut p11 = p11 + q11;
            let z = match k {
                0 => r_acc,
                1 => p_acc,
                // eqs. (13)-(16) with the filter's own, just corrected roll and pitch
                _ => mag_yaw(mag, self.angle[0], self.angle[1]),
            };
            let innov = if k == 1 { z - a } else { wrap_pi(z - a) };
            let s = p00 + r[k];
            let (k0, k1) = (p00 / s, p01 / s);
            a += k0 * innov;
            b += k1 * innov;
            // P = (I - K H) P
            (p00, p01, p11) = ((1.0 - k0) * p00, (1.0 - k0) * p01, p11 - k1 * p01);
            if k != 1 {
                a = wrap_pi(a);
            }
            self.angle[k] = a;
            self.bias[k] = b.clamp(-BIAS_CLIP, BIAS_CLIP);
            self.p[k] = [p00, p01, p11];
        }
        self.angle
    }
}

/// Sensor-to-ENU quaternion (w, x, y, z) of (roll, pitch, yaw), as `headmon.quat.from_rpy`.
pub fn quat_from_rpy(rpy: [f32; 3]) -> [f32; 4] {
    let (sr, cr) = (sinf(rpy[0] * 0.5), cosf(rpy[0] * 0.5));
    let (sp, cp) = (sinf(rpy[1] * 0.5), cosf(rpy[1] * 0.5));
    let (sy, cy) = (sinf(rpy[2] * 0.5), cosf(rpy[2] * 0.5));
    [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]
}

/// Q14 fixed point (1.0 = 16384), rounded and saturated, as the ORIENTATION packet carries it.
pub fn quat_q14(q: [f32; 4]) -> [i16; 4] {
    q.map(|v| {
        let x = libm::roundf(v * 16384.0);
        x.clamp(-32768.0, 32767.0) as i16
    })
}
