//! Board drivers: the LSM303DLH and gyroscope ADC reads, the USART2 transmit DMA (the
//! thesis's Listings 3 and 4), a bit-banged SPI bus for the card and the FAT log files.
use core::convert::Infallible;

use embedded_hal::spi::{ErrorType, SpiBus};
use embedded_hal_bus::spi::{ExclusiveDevice, NoDelay};
use embedded_sdmmc::{
    Mode, RawDirectory, RawFile, RawVolume, SdCard, TimeSource, Timestamp, VolumeIdx, VolumeManager,
};
use stm32f1xx_hal::{
    adc::{self, Adc, SetChannels},
    dma::dma1,
    gpio::{Analog, Input, Output, PullUp, PushPull, PC0, PC1, PC11, PC12, PC2, PC8, PD2},
    i2c::BlockingI2c,
    pac,
    prelude::*,
};

use device::SdOp;
use protocol::RawSample;

// --- sensors -------------------------------------------------------------------------------

const ACC_ADDR: u8 = 0x18; // LSM303DLH accelerometer, SA0 low
const MAG_ADDR: u8 = 0x1E;

pub struct GyroPins(pub PC0<Analog>, pub PC1<Analog>, pub PC2<Analog>);

impl SetChannels<GyroPins> for Adc<pac::ADC1> {
    fn set_samples(&mut self) {
        for ch in [10, 11, 12] {
            self.set_channel_sample_time(ch, adc::SampleTime::T_55);
        }
    }
    fn set_sequence(&mut self) {
        self.set_regular_sequence(&[10, 11, 12]);
    }
}

type GyroDma = adc::AdcDma<pac::ADC1, GyroPins, adc::Scan, dma1::C1>;

pub struct Sensors {
    i2c: BlockingI2c<pac::I2C1>,
    gyro: Option<(GyroDma, &'static mut [u16; 3])>,
    ok: bool,
}

impl Sensors {
    pub fn new(mut i2c: BlockingI2c<pac::I2C1>, gyro: GyroDma) -> Self {
        // accelerometer: normal mode, 100 Hz, x/y/z on (CTRL_REG1_A); +-8 g, block update (CTRL_REG4_A)
        let a = i2c
            .write(ACC_ADDR, &[0x20, 0x37])
            .and_then(|_| i2c.write(ACC_ADDR, &[0x23, 0xB0]));
        // magnetometer: 75 Hz (CRA_REG_M), +-1.3 gauss (CRB_REG_M), continuous (MR_REG_M)
        let m = i2c
            .write(MAG_ADDR, &[0x00, 0x18])
            .and_then(|_| i2c.write(MAG_ADDR, &[0x01, 0x20]))
            .and_then(|_| i2c.write(MAG_ADDR, &[0x02, 0x00]));
        let buf = cortex_m::singleton!(: [u16; 3] = [0; 3]).unwrap();
        Sensors {
            i2c,
            gyro: Some((gyro, buf)),
            ok: a.is_ok() && m.is_ok(),
        }
    }

    /// One raw sample, or `None` when a sensor did not answer (the device counts a lost sample).
    pub fn read(&mut self) -> Option<RawSample> {
        let mut acc = [0u8; 6];
        let mut mag = [0u8; 6];
        // OUT_X_L_A with the auto-increment bit; 12-bit left-justified little-endian (the
        // datasheet's 3.9 mg/digit at ±8 g is 12 bits; the thesis's "14-bit" is the board brief's)
        let a = self.i2c.write_read(ACC_ADDR, &[0x28 | 0x80], &mut acc);
        // OUT_X_H_M: X, Y, Z big-endian (LSM303DLH order)
        let m = self.i2c.write_read(MAG_ADDR, &[0x03], &mut mag);
        let (dma, buf) = self.gyro.take()?;
        let (buf, dma) = dma.read(buf).wait();
        let g = [buf[0], buf[1], buf[2]];
        self.gyro = Some((dma, buf));
        if a.is_err() || m.is_err() || !self.ok {
            return None;
        }
        let a16 = |k: usize| i16::from_le_bytes([acc[2 * k], acc[2 * k + 1]]) >> 4;
        let m16 = |k: usize| i16::from_be_bytes([mag[2 * k], mag[2 * k + 1]]);
        let g16 = |k: usize| g[k] as i16 - 2048;
        Some([
            a16(0),
            a16(1),
            a16(2),
            g16(0),
            g16(1),
            g16(2),
            m16(0),
            m16(1),
            m16(2),
        ])
    }
}

// --- USART2 transmit DMA (DMA1 channel 7), thesis Appendix A Listings 3 and 4 ---------------

pub fn tx_dma_init(_ch: dma1::C7) {
    let usart = unsafe { &*pac::USART2::ptr() };
    usart.cr3().modify(|_, w| w.dmat().set_bit());
    cortex_m::peripheral::NVIC::unpend(pac::Interrupt::DMA1_CHANNEL7);
    unsafe { cortex_m::peripheral::NVIC::unmask(pac::Interrupt::DMA1_CHANNEL7) };
}

/// Start sending `n` bytes at `ptr` (a 'static buffer nobody writes until [`tx_dma_finish`]).
pub fn tx_dma_start(ptr: *const u8, n: usize) {
    let dma = unsafe { &*pac::DMA1::ptr() };
    let usart = unsafe { &*pac::USART2::ptr() };
    let ch = dma.ch(6); // channel 7
    ch.cr().modify(|_, w| w.en().clear_bit());
    ch.par()
        .write(|w| unsafe { w.pa().bits(usart.dr().as_ptr() as u32) });
    ch.mar().write(|w| unsafe { w.ma().bits(ptr as u32) });
    ch.ndtr().write(|w| w.ndt().set(n as u16));
    cortex_m::asm::dsb();
    ch.cr().write(|w| {
        w.dir().set_bit(); // memory to peripheral
        w.minc().set_bit();
        w.tcie().set_bit();
        w.pl().high();
        w.en().set_bit()
    });
}

pub fn tx_dma_finish() {
    let dma = unsafe { &*pac::DMA1::ptr() };
    dma.ifcr().write(|w| w.cgif7().set_bit());
    dma.ch(6).cr().modify(|_, w| w.en().clear_bit());
}

// --- identity ------------------------------------------------------------------------------

/// The 96-bit unique id folded to 32 bits.
pub fn unique_id() -> u32 {
    let p = 0x1FFF_F7E8 as *const u32;
    let (a, b, c) = unsafe {
        (
            p.read_volatile(),
            p.add(1).read_volatile(),
            p.add(2).read_volatile(),
        )
    };
    a ^ b.rotate_left(11) ^ c.rotate_left(22)
}

pub fn hex8(x: u32, out: &mut [u8]) {
    for (k, o) in out.iter_mut().take(8).enumerate() {
        let d = ((x >> (28 - 4 * k)) & 0xF) as u8;
        *o = if d < 10 { b'0' + d } else { b'A' + d - 10 };
    }
}

// --- the card ------------------------------------------------------------------------------

/// SPI mode 0, MSB first, bit-banged (the socket is on the SDIO pins, see the crate docs).
pub struct SoftSpi {
    pub sck: PC12<Output<PushPull>>,
    pub mosi: PD2<Output<PushPull>>,
    pub miso: PC8<Input<PullUp>>,
}

impl ErrorType for SoftSpi {
    type Error = Infallible;
}

impl SoftSpi {
    #[inline]
    fn byte(&mut self, out: u8) -> u8 {
        let mut v = 0u8;
        for bit in (0..8).rev() {
            if out & (1 << bit) != 0 {
                self.mosi.set_high();
            } else {
                self.mosi.set_low();
            }
            cortex_m::asm::delay(8);
            self.sck.set_high();
            if self.miso.is_high() {
                v |= 1 << bit;
            }
            cortex_m::asm::delay(8);
            self.sck.set_low();
        }
        v
    }
}

impl SpiBus<u8> for SoftSpi {
    fn read(&mut self, words: &mut [u8]) -> Result<(), Infallible> {
        for w in words {
            *w = self.byte(0xFF);
        }
        Ok(())
    }
    fn write(&mut self, words: &[u8]) -> Result<(), Infallible> {
        for &w in words {
            self.byte(w);
        }
        Ok(())
    }
    fn transfer(&mut self, read: &mut [u8], write: &[u8]) -> Result<(), Infallible> {
        for i in 0..read.len().max(write.len()) {
            let r = self.byte(*write.get(i).unwrap_or(&0xFF));
            if let Some(x) = read.get_mut(i) {
                *x = r;
            }
        }
        Ok(())
    }
    fn transfer_in_place(&mut self, words: &mut [u8]) -> Result<(), Infallible> {
        for w in words {
            *w = self.byte(*w);
        }
        Ok(())
    }
    fn flush(&mut self) -> Result<(), Infallible> {
        Ok(())
    }
}

/// Busy-wait delay at 72 MHz, for the card's power-up timing.
pub struct AsmDelay;

impl embedded_hal::delay::DelayNs for AsmDelay {
    fn delay_ns(&mut self, ns: u32) {
        cortex_m::asm::delay(ns / 14 + 1); // 72 cycles per µs
    }
}

/// FAT timestamps: the device has no calendar clock; files carry a fixed date (the data's own
/// time is `start_time_ns` in the log header, set by TIME_SYNC).
pub struct FixedTime;

impl TimeSource for FixedTime {
    fn get_timestamp(&self) -> Timestamp {
        Timestamp {
            year_since_1970: 56,
            zero_indexed_month: 0,
            zero_indexed_day: 0,
            hours: 0,
            minutes: 0,
            seconds: 0,
        }
    }
}

type CardSpi = ExclusiveDevice<SoftSpi, PC11<Output<PushPull>>, NoDelay>;
type Vm = VolumeManager<SdCard<CardSpi, AsmDelay>, FixedTime, 4, 4, 1>;

/// The log files on the card's first FAT volume, in its root directory: `SSSSSSSS.NNN`
/// (session id in hex, file index), as the host simulator names them.
pub struct Card {
    vm: Vm,
    _volume: RawVolume,
    root: RawDirectory,
    file: Option<RawFile>,
}

impl Card {
    /// `None` without a card or without a FAT volume on it (START_RECORD then answers ERROR 3).
    pub fn open(spi: SoftSpi, cs: PC11<Output<PushPull>>) -> Option<Card> {
        let dev = ExclusiveDevice::new_no_delay(spi, cs).ok()?;
        let sd = SdCard::new(dev, AsmDelay);
        sd.num_bytes().ok()?; // initialises the card
        let vm: Vm = VolumeManager::new_with_limits(sd, FixedTime, 0);
        let volume = vm.open_raw_volume(VolumeIdx(0)).ok()?;
        let root = vm.open_root_dir(volume).ok()?;
        Some(Card {
            vm,
            _volume: volume,
            root,
            file: None,
        })
    }

    pub fn apply(&mut self, op: &SdOp) -> bool {
        match op {
            SdOp::Open {
                session_id,
                file_index,
                header,
            } => {
                if let Some(f) = self.file.take() {
                    let _ = self.vm.close_file(f);
                }
                let mut name = *b"00000000.000";
                hex8(*session_id, &mut name[..8]);
                let i = file_index % 1000;
                name[9] = b'0' + (i / 100) as u8;
                name[10] = b'0' + (i / 10 % 10) as u8;
                name[11] = b'0' + (i % 10) as u8;
                let name = core::str::from_utf8(&name).unwrap();
                match self
                    .vm
                    .open_file_in_dir(self.root, name, Mode::ReadWriteCreateOrTruncate)
                {
                    Ok(f) => {
                        self.file = Some(f);
                        self.vm.write(f, header).is_ok()
                    }
                    Err(_) => false,
                }
            }
            SdOp::Block(b) => match self.file {
                Some(f) => self.vm.write(f, b).is_ok(),
                None => false,
            },
            SdOp::Close => match self.file.take() {
                Some(f) => self.vm.close_file(f).is_ok(),
                None => true,
            },
        }
    }
}
