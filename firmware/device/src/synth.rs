//! A deterministic synthetic head motion, for the QEMU build (which has no sensors) and the host
//! simulator. Sample `i` depends only on `i` (and the seed), so the QEMU firmware, the host
//! simulator and a test can all reproduce the same stream bit for bit (libm is pure software,
//! so the f32 results are identical on the Cortex-M3 soft float and on x86-64).
//!
//! Motion: roll, pitch and yaw are sinusoids (0.5 Hz ±17°, 0.25 Hz ±11°, 0.1 Hz ±57° about
//! north-east), plus a 2 Hz vertical "walking" bob of ±0.8 m/s². Gyroscope = the exact body
//! rates of that motion; accelerometer = specific force in the body frame (FLU; reads +g up
//! at rest); magnetometer = an ENU field of (0, 20, −40) µT in the body frame. Counts use the
//! descriptor's sensitivities, ±1 count of deterministic dither, saturation at the ranges.
use libm::{cosf, roundf, sinf};
use protocol::{Descriptor, RawSample};

const TAU: f32 = core::f32::consts::TAU;
const G: f32 = 9.80665;

#[derive(Clone, Debug)]
pub struct Synth {
    sens: [f32; 9],
    limit: [f32; 9],
    seed: u32,
}

/// Phase 2π·(i mod n)/n, computed without losing precision over a long run.
fn phase(i: u32, n: u32) -> f32 {
    TAU * ((i % n) as f32) / (n as f32)
}

fn xorshift(mut x: u32) -> u32 {
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    x
}

impl Synth {
    pub fn new(d: &Descriptor, seed: u32) -> Self {
        let mut sens = [0.0; 9];
        let mut full = [0.0; 9];
        for k in 0..3 {
            sens[k] = d.accel_sens[k];
            sens[3 + k] = d.gyro_sens[k];
            sens[6 + k] = d.mag_sens[k];
            full[k] = d.accel_range_g as f32 * G;
            full[3 + k] = d.gyro_range_dps[k] as f32 * core::f32::consts::PI / 180.0;
            full[6 + k] = d.mag_range_mgauss as f32 / 10.0;
        }
        let mut limit = [0.0; 9];
        for k in 0..9 {
            limit[k] = libm::floorf(full[k] / sens[k]).min(32767.0);
        }
        Synth { sens, limit, seed }
    }

    /// The true (roll, pitch, yaw) in rad at sample `i` (100 Hz).
    pub fn rpy(&self, i: u32) -> [f32; 3] {
        [
            0.3 * sinf(phase(i, 200)),
            0.2 * sinf(phase(i, 400) + 1.0),
            0.785 + 1.0 * sinf(phase(i, 1000)),
        ]
    }

    /// SI values (accel m/s², gyro rad/s, mag µT) at sample `i`.
    pub fn si(&self, i: u32) -> ([f32; 3], [f32; 3], [f32; 3]) {
        let [r, p, y] = self.rpy(i);
        // Euler-angle rates (rad/s)
        let dr = 0.3 * TAU * 0.5 * cosf(phase(i, 200));
        let dp = 0.2 * TAU * 0.25 * cosf(phase(i, 400) + 1.0);
        let dy = 1.0 * TAU * 0.1 * cosf(phase(i, 1000));
        let (sr, cr, sp, cp, sy, cy) = (sinf(r), cosf(r), sinf(p), cosf(p), sinf(y), cosf(y));
        let gyro = [
            dr - dy * sp,
            dp * cr + dy * cp * sr,
            -dp * sr + dy * cp * cr,
        ];
        // body = Rx^T Ry^T Rz^T world
        let to_body = |v: [f32; 3]| -> [f32; 3] {
            let a = [cy * v[0] + sy * v[1], -sy * v[0] + cy * v[1], v[2]];
            let b = [cp * a[0] - sp * a[2], a[1], sp * a[0] + cp * a[2]];
            [b[0], cr * b[1] + sr * b[2], -sr * b[1] + cr * b[2]]
        };
        let bob = 0.8 * sinf(phase(i, 50));
        let accel = to_body([0.0, 0.0, G + bob]);
        let mag = to_body([0.0, 20.0, -40.0]);
        (accel, gyro, mag)
    }

    /// The raw counts of sample `i`.
    pub fn sample(&self, i: u32) -> RawSample {
        let (a, g, m) = self.si(i);
        let v = [a[0], a[1], a[2], g[0], g[1], g[2], m[0], m[1], m[2]];
        let mut h = xorshift(i.wrapping_mul(0x9E37_79B9) ^ self.seed ^ 0x1234_5678);
        let mut out = [0i16; 9];
        for k in 0..9 {
            h = xorshift(h);
            let dither = (h % 3) as f32 - 1.0;
            let c = roundf(v[k] / self.sens[k]) + dither;
            out[k] = c.clamp(-self.limit[k] - 1.0, self.limit[k]) as i16;
        }
        out
    }
}
