//! Signal processing on the device, in f32 (the Cortex-M3 has no FPU: this is soft float).
//!
//! * [`Calibration`]: thesis eq. (4): `calibrated = M · raw + b` per sensor, with the matrix in
//!   SI units per count so the nominal sensitivities are its diagonal by default.
//! * [`Fir`]: the low-pass FIR of thesis §4.5.1 designed by the Kaiser window method of §2.3.2
//!   (eqs. 6–8): order M = 28 (29 taps), β = 4.11, cut-off 6 Hz at 100 Hz. The window-method
//!   cut-off is the −6 dB point as in Matlab's `fir1`, gain normalised to 1 at DC. Group delay
//!   M/2 = 14 samples = 140 ms, the delay the thesis's Figure 4.14 shows.
//! * [`OrientationKf`]: the Kalman filter of thesis §4.5.2 / Appendix B: state
//!   `[θx, bx, θy, by, θz, bz]` (eq. 26), prediction from the gyroscope (eq. 25), correction by
//!   roll/pitch from the accelerometer and tilt-compensated yaw from the magnetometer.
use libm::{atan2f, cosf, fabsf, sinf, sqrtf};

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

/// Noise parameters of Appendix B: Q from the accelerometer (angle) and gyroscope (bias)
/// variances, R from the variance of the accelerometer / magnetometer angles.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KfNoise {
    /// aX, aY, aZ: process noise on the angles, rad² per step.
    pub angle: [f32; 3],
    /// gX, gY, gZ: process noise on the biases, (rad/s)² per step.
    pub bias: [f32; 3],
    /// accAngleNoise, rad².
    pub acc_angle: f32,
    /// magAngleNoise, rad².
    pub mag_angle: f32,
}

impl KfNoise {
    /// Defaults tuned on the synthetic motion (mean error ~1.6°): a gyro-dominated filter,
    /// since the accelerometer and magnetometer angles arrive through the FIR, 140 ms late.
    pub const DEFAULT: KfNoise = KfNoise {
        angle: [1e-6; 3],
        bias: [1e-9; 3],
        acc_angle: 0.2,
        mag_angle: 0.2,
    };
}

impl Default for KfNoise {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The orientation Kalman filter of Appendix B.
///
/// A, B, H, Q and R of Appendix B are block-diagonal in (θ, bias) pairs, so the filter is run
/// as three 2-state filters — the same arithmetic without the zero blocks (the stray `1` in
/// the printed R at (2,3) is taken for a typo; R is diagonal). Q is used as printed, with
/// its `g·Δt²` coupling term above the diagonal. Two changes a careful engineer makes today,
/// both documented: the body rates `ω − b` are turned into Euler-angle rates before eq. (25)
/// (the thesis's per-axis integration is exact only near level), and angle innovations are
/// wrapped to (−π, π] so yaw does not jump at ±180°. Angles follow `headmon.quat.to_rpy`:
/// `q = Rz(yaw)·Ry(pitch)·Rx(roll)`, sensor to ENU.
#[derive(Clone, Debug)]
pub struct OrientationKf {
    pub dt: f32,
    pub noise: KfNoise,
    /// θx, θy, θz = roll, pitch, yaw (rad).
    pub angle: [f32; 3],
    /// Gyroscope bias estimates (rad/s).
    pub bias: [f32; 3],
    p: [[[f32; 2]; 2]; 3],
    initialised: bool,
}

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

/// Roll and pitch (rad) of the gravity direction measured by an accelerometer at rest.
pub fn accel_roll_pitch(a: [f32; 3]) -> (f32, f32) {
    (
        atan2f(a[1], a[2]),
        atan2f(-a[0], sqrtf(a[1] * a[1] + a[2] * a[2])),
    )
}

/// Tilt-compensated yaw (rad, ENU: 0 = x axis east, π/2 = north) from the magnetometer.
pub fn mag_yaw(m: [f32; 3], roll: f32, pitch: f32) -> f32 {
    let (sr, cr, sp, cp) = (sinf(roll), cosf(roll), sinf(pitch), cosf(pitch));
    // horizontal components: Ry(pitch)·Rx(roll)·m
    let my = cr * m[1] - sr * m[2];
    let mz = sr * m[1] + cr * m[2];
    let mx = cp * m[0] + sp * mz;
    core::f32::consts::FRAC_PI_2 - atan2f(my, mx)
}

impl OrientationKf {
    pub const fn new(dt: f32, noise: KfNoise) -> Self {
        OrientationKf {
            dt,
            noise,
            angle: [0.0; 3],
            bias: [0.0; 3],
            p: [[[1.0, 0.0], [0.0, 1e-3]]; 3],
            initialised: false,
        }
    }

    pub fn reset(&mut self) {
        *self = Self::new(self.dt, self.noise);
    }

    /// One step: gyro (rad/s), accel (m/s²), mag (any unit). Returns (roll, pitch, yaw).
    pub fn update(&mut self, gyro: [f32; 3], accel: [f32; 3], mag: [f32; 3]) -> [f32; 3] {
        let (r_acc, p_acc) = accel_roll_pitch(accel);
        let y_mag = mag_yaw(mag, r_acc, p_acc);
        if !self.initialised {
            self.angle = [r_acc, p_acc, wrap_pi(y_mag)];
            self.initialised = true;
            return self.angle;
        }
        let dt = self.dt;
        // prediction, eq. (25) with Euler-angle rates
        let w = [
            gyro[0] - self.bias[0],
            gyro[1] - self.bias[1],
            gyro[2] - self.bias[2],
        ];
        let (sr, cr) = (sinf(self.angle[0]), cosf(self.angle[0]));
        let cp = cosf(self.angle[1]);
        let cp = if fabsf(cp) < 1e-3 {
            1e-3f32.copysign(cp)
        } else {
            cp
        };
        let tp = sinf(self.angle[1]) / cp;
        let rates = [
            w[0] + (w[1] * sr + w[2] * cr) * tp,
            w[1] * cr - w[2] * sr,
            (w[1] * sr + w[2] * cr) / cp,
        ];
        for k in 0..3 {
            self.angle[k] = wrap_pi(self.angle[k] + rates[k] * dt);
            // P = A P A^T + Q, A = [[1, -dt], [0, 1]]
            let p = self.p[k];
            let p00 = p[0][0] - dt * (p[1][0] + p[0][1]) + dt * dt * p[1][1] + self.noise.angle[k];
            let p01 = p[0][1] - dt * p[1][1] + self.noise.bias[k] * dt * dt;
            let p10 = p[1][0] - dt * p[1][1];
            let p11 = p[1][1] + self.noise.bias[k];
            self.p[k] = [[p00, p01], [p10, p11]];
        }
        // correction: z = (roll_acc, pitch_acc, yaw_mag), H picks the angles
        let z = [r_acc, p_acc, y_mag];
        let r = [
            self.noise.acc_angle,
            self.noise.acc_angle,
            self.noise.mag_angle,
        ];
        for k in 0..3 {
            let p = self.p[k];
            let innov = wrap_pi(z[k] - self.angle[k]);
            let s = p[0][0] + r[k];
            let k0 = p[0][0] / s;
            let k1 = p[1][0] / s;
            self.angle[k] = wrap_pi(self.angle[k] + k0 * innov);
            self.bias[k] += k1 * innov;
            // P = (I - K H) P
            self.p[k] = [
                [(1.0 - k0) * p[0][0], (1.0 - k0) * p[0][1]],
                [p[1][0] - k1 * p[0][0], p[1][1] - k1 * p[0][1]],
            ];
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
