//! The 88-byte device descriptor (spec section "Device descriptor"), used in the SD-log header
//! and in the DEVICE_INFO packet so every recording is self-describing.
use crate::{f32_at, u16_at, u32_at};

pub const DESCRIPTOR_SIZE: usize = 88;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Descriptor {
    /// ASCII, NUL-padded.
    pub device_id: [u8; 16],
    /// ASCII, NUL-padded.
    pub firmware_version: [u8; 16],
    pub protocol_version: u16,
    pub log_format_version: u16,
    /// Sample rate in millihertz (100 000 = 100 Hz).
    pub sample_rate_mhz: u32,
    pub accel_range_g: u16,
    pub mag_range_mgauss: u16,
    pub gyro_range_dps: [u16; 3],
    /// m/s² per LSB.
    pub accel_sens: [f32; 3],
    /// rad/s per LSB.
    pub gyro_sens: [f32; 3],
    /// µT per LSB.
    pub mag_sens: [f32; 3],
}

/// A NUL-padded 16-byte ASCII field from a string (truncated at 16 bytes).
pub const fn ascii16(s: &str) -> [u8; 16] {
    let b = s.as_bytes();
    let mut out = [0u8; 16];
    let mut i = 0;
    while i < b.len() && i < 16 {
        out[i] = b[i];
        i += 1;
    }
    out
}

/// The text of a NUL-padded field (up to the first NUL; `"?"` if not UTF-8).
pub fn field_str(f: &[u8; 16]) -> &str {
    let n = f.iter().position(|&c| c == 0).unwrap_or(16);
    core::str::from_utf8(&f[..n]).unwrap_or("?")
}

// Computed in f64 and rounded once, exactly as the Python descriptor does.
const G: f64 = 9.80665;
const DEG: f64 = core::f64::consts::PI / 180.0;

impl Descriptor {
    /// The thesis's board (iNEMO V2): 100 Hz, LSM303DLH accel ±8 g at 3.9 mg/LSB (12-bit data:
    /// the datasheet's sensitivity; the thesis's "14-bit" is the board brief's figure, see
    /// `headmon.device`), LPR430AL (roll, pitch) and LPR430AH (yaw) gyros ±1200/±1200/±300 °/s
    /// over 2048 counts of the 12-bit ADC, magnetometer ±1.3 gauss at 1100/1100/980 LSB/gauss.
    /// Same values as `headmon.device.DEFAULT_DESCRIPTOR`.
    pub const fn thesis_default() -> Self {
        Descriptor {
            device_id: ascii16("HM-0001"),
            firmware_version: ascii16(concat!("headmon-fw ", env!("CARGO_PKG_VERSION"))),
            protocol_version: 1,
            log_format_version: 1,
            sample_rate_mhz: 100_000,
            accel_range_g: 8,
            mag_range_mgauss: 1300,
            gyro_range_dps: [1200, 1200, 300],
            accel_sens: [
                (0.0039 * G) as f32,
                (0.0039 * G) as f32,
                (0.0039 * G) as f32,
            ],
            gyro_sens: [
                (1200.0 / 2048.0 * DEG) as f32,
                (1200.0 / 2048.0 * DEG) as f32,
                (300.0 / 2048.0 * DEG) as f32,
            ],
            mag_sens: [
                (100.0 / 1100.0) as f32,
                (100.0 / 1100.0) as f32,
                (100.0 / 980.0) as f32,
            ],
        }
    }

    pub fn encode(&self) -> [u8; DESCRIPTOR_SIZE] {
        let mut b = [0u8; DESCRIPTOR_SIZE];
        b[0..16].copy_from_slice(&self.device_id);
        b[16..32].copy_from_slice(&self.firmware_version);
        b[32..34].copy_from_slice(&self.protocol_version.to_le_bytes());
        b[34..36].copy_from_slice(&self.log_format_version.to_le_bytes());
        b[36..40].copy_from_slice(&self.sample_rate_mhz.to_le_bytes());
        b[40..42].copy_from_slice(&self.accel_range_g.to_le_bytes());
        b[42..44].copy_from_slice(&self.mag_range_mgauss.to_le_bytes());
        for k in 0..3 {
            b[44 + 2 * k..46 + 2 * k].copy_from_slice(&self.gyro_range_dps[k].to_le_bytes());
            b[52 + 4 * k..56 + 4 * k].copy_from_slice(&self.accel_sens[k].to_le_bytes());
            b[64 + 4 * k..68 + 4 * k].copy_from_slice(&self.gyro_sens[k].to_le_bytes());
            b[76 + 4 * k..80 + 4 * k].copy_from_slice(&self.mag_sens[k].to_le_bytes());
        }
        b
    }

    /// `None` when fewer than 88 bytes are given.
    pub fn decode(b: &[u8]) -> Option<Self> {
        if b.len() < DESCRIPTOR_SIZE {
            return None;
        }
        let mut d = Descriptor {
            device_id: [0; 16],
            firmware_version: [0; 16],
            protocol_version: u16_at(b, 32),
            log_format_version: u16_at(b, 34),
            sample_rate_mhz: u32_at(b, 36),
            accel_range_g: u16_at(b, 40),
            mag_range_mgauss: u16_at(b, 42),
            gyro_range_dps: [u16_at(b, 44), u16_at(b, 46), u16_at(b, 48)],
            accel_sens: [0.0; 3],
            gyro_sens: [0.0; 3],
            mag_sens: [0.0; 3],
        };
        d.device_id.copy_from_slice(&b[0..16]);
        d.firmware_version.copy_from_slice(&b[16..32]);
        for k in 0..3 {
            d.accel_sens[k] = f32_at(b, 52 + 4 * k);
            d.gyro_sens[k] = f32_at(b, 64 + 4 * k);
            d.mag_sens[k] = f32_at(b, 76 + 4 * k);
        }
        Some(d)
    }

    /// Sample period in nanoseconds (10 000 000 at 100 Hz).
    pub fn sample_period_ns(&self) -> u64 {
        1_000_000_000_000u64 / self.sample_rate_mhz.max(1) as u64
    }
}
