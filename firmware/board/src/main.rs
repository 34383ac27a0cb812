//! headmon firmware for the thesis's board: the iNEMO V2 (STM32F103RE, LSM303DLH
//! accelerometer/magnetometer on I2C, LPR430AL (roll, pitch) and LPR430AH (yaw) analog
//! gyroscopes as the thesis names them (§2.2.2), micro-SD socket, STM32W radio module on
//! USART2).
//!
//! RTIC v2 tasks over the `device` crate, with the thesis's priority layout (§4.4.1,
//! Figure 4.9): wireless receive highest, sampling (data process) above wireless transmit;
//! the card is written at the lowest level, below transmit, so a card that is slow to
//! program a sector (up to hundreds of ms) delays neither the samples nor the radio. The
//! receive interrupt never takes the device lock (which the sample task holds for up to
//! ~1.2 ms in orientation mode, ~14 bytes at 115 200 baud): it only queues bytes, so none
//! are overrun; the command task decodes them at the sampling priority.
//!
//! | task        | binds / kind          | prio | does                                           |
//! |-------------|-----------------------|------|------------------------------------------------|
//! | `rx`        | USART2 (RXNE)         | 4    | move bytes into a lock-free queue (never waits)|
//! | `command`   | software              | 3    | feed the decoder, answer commands              |
//! | `sample`    | TIM2 update, 100 Hz   | 3    | I2C accel+mag, ADC scan DMA gyros, `on_sample` |
//! | `transmit`  | software              | 2    | queue → DMA1 channel 7 → USART2 (Listing 3/4)  |
//! | `tx_done`   | DMA1_CHANNEL7 (TC)    | 2    | transfer complete: start the next one          |
//! | `storage`   | software              | 1    | card operations through embedded-sdmmc (FAT)   |
//!
//! Pin and address assumptions (the iNEMO V2 schematic is not part of this repository; check
//! them against the board before flashing): 8 MHz HSE crystal; LSM303DLH on I2C1 PB6/PB7,
//! accelerometer at 0x18, magnetometer at 0x1E; gyroscopes roll/pitch/yaw on PC0/PC1/PC2
//! (ADC1 channels 10/11/12), 12-bit, zero rate at mid-scale; radio on USART2 PA2/PA3 at
//! 115 200 baud. The micro-SD socket is wired to the SDIO pins (CK PC12, CMD PD2, D0 PC8,
//! D3 PC11): embedded-sdmmc speaks the card's SPI mode, so SPI is bit-banged on those pins
//! (CLK = CK, MOSI = CMD, MISO = D0, CS = D3). A log needs 1.9 kB/s; the bit-banged bus
//! does several hundred kbit/s. An SDIO block driver would be faster and is future work.
#![no_std]
#![no_main]

use panic_halt as _;

mod hw;

#[rtic::app(device = stm32f1xx_hal::pac, peripherals = true, dispatchers = [EXTI0, EXTI1, EXTI2])]
mod app {
    use crate::hw::{self, Card, Sensors};
    use device::{Config, Device, SdOp};
    use heapless::spsc::{Consumer, Producer, Queue};
    use protocol::Descriptor;
    use stm32f1xx_hal::{
        adc::Adc,
        i2c::{BlockingI2c, Mode},
        pac,
        prelude::*,
        rcc,
        serial::{Config as SerialConfig, Rx, Serial},
        timer::{CounterHz, Event},
    };

    /// Transmit queue: about 10 SAMPLES packets; card queue: 8 operations (2 s of blocks).
    pub type Dev = Device<2048, 8>;
    const TX_CHUNK: usize = 256;

    #[shared]
    struct Shared {
        dev: Dev,
        tx_busy: bool,
    }

    #[local]
    struct Local {
        rx: Rx<pac::USART2>,
        rxq_in: Producer<'static, u8>,
        rxq_out: Consumer<'static, u8>,
        timer: CounterHz<pac::TIM2>,
        sensors: Sensors,
        card: Option<Card>,
    }

    #[init(local = [rxq: Queue<u8, 512> = Queue::new()])]
    fn init(cx: init::Context) -> (Shared, Local) {
        let (rxq_in, rxq_out) = cx.local.rxq.split();
        let mut core = cx.core;
        let dp = cx.device;
        // 72 MHz from the 8 MHz crystal; APB1 36 MHz; ADC 12 MHz
        let mut flash = dp.FLASH.constrain();
        let mut rcc = dp.RCC.freeze(
            rcc::Config::hse(8.MHz())
                .sysclk(72.MHz())
                .pclk1(36.MHz())
                .adcclk(12.MHz()),
            &mut flash.acr,
        );
        // the blocking I2C driver times out with the cycle counter
        core.DCB.enable_trace();
        core.DWT.enable_cycle_counter();

        let mut gpioa = dp.GPIOA.split(&mut rcc);
        let mut gpiob = dp.GPIOB.split(&mut rcc);
        let mut gpioc = dp.GPIOC.split(&mut rcc);
        let mut gpiod = dp.GPIOD.split(&mut rcc);
        let dma1 = dp.DMA1.split(&mut rcc);

        // radio: USART2, receive by interrupt, transmit by DMA1 channel 7
        let tx_pin = gpioa.pa2.into_alternate_push_pull(&mut gpioa.crl);
        let serial = Serial::new(
            dp.USART2,
            (tx_pin, gpioa.pa3),
            SerialConfig::default().baudrate(115_200.bps()),
            &mut rcc,
        );
        let (_tx, mut rx) = serial.split();
        rx.listen();
        hw::tx_dma_init(dma1.7);

        // LSM303DLH on I2C1
        let scl = gpiob.pb6.into_alternate_open_drain(&mut gpiob.crl);
        let sda = gpiob.pb7.into_alternate_open_drain(&mut gpiob.crl);
        let i2c = BlockingI2c::new(
            dp.I2C1,
            (scl, sda),
            Mode::fast(400.kHz(), stm32f1xx_hal::i2c::DutyCycle::Ratio2to1),
            &mut rcc,
            1000,
            3,
            1000,
            1000,
        );
        // gyroscopes on ADC1, one scan of three channels per sample, by DMA1 channel 1
        let gyro_pins = hw::GyroPins(
            gpioc.pc0.into_analog(&mut gpioc.crl),
            gpioc.pc1.into_analog(&mut gpioc.crl),
            gpioc.pc2.into_analog(&mut gpioc.crl),
        );
        let adc = Adc::new(dp.ADC1, &mut rcc);
        let sensors = Sensors::new(i2c, adc.with_scan_dma(gyro_pins, dma1.1));

        // the card (SPI mode, bit-banged on the SDIO pins)
        let spi = hw::SoftSpi {
            sck: gpioc.pc12.into_push_pull_output(&mut gpioc.crh),
            mosi: gpiod.pd2.into_push_pull_output(&mut gpiod.crl),
            miso: gpioc.pc8.into_pull_up_input(&mut gpioc.crh),
        };
        let cs = gpioc.pc11.into_push_pull_output(&mut gpioc.crh);
        let card = Card::open(spi, cs);

        // device identity from the chip's 96-bit unique id
        let uid = hw::unique_id();
        let mut id = *b"HM-00000000\0\0\0\0\0";
        hw::hex8(uid, &mut id[3..11]);
        let desc = Descriptor {
            device_id: id,
            ..Descriptor::thesis_default()
        };
        let mut cfg = Config::new(desc);
        cfg.has_storage = card.is_some();
        cfg.session_seed = uid;

        // 100 Hz sample clock
        let mut timer = dp.TIM2.counter_hz(&mut rcc);
        timer.start(100.Hz()).unwrap();
        timer.listen(Event::Update);

        (
            Shared {
                dev: Device::new(cfg),
                tx_busy: false,
            },
            Local {
                rx,
                rxq_in,
                rxq_out,
                timer,
                sensors,
                card,
            },
        )
    }

    #[idle]
    fn idle(_: idle::Context) -> ! {
        loop {
            cortex_m::asm::wfi();
        }
    }

    /// Wireless receive (Figure 4.13), highest priority: take the byte out of the UART at once.
    #[task(binds = USART2, priority = 4, local = [rx, rxq_in, overruns: u32 = 0])]
    fn rx(cx: rx::Context) {
        loop {
            match cx.local.rx.read() {
                Ok(b) => {
                    if cx.local.rxq_in.enqueue(b).is_err() {
                        *cx.local.overruns += 1; // the decoder's CRC check catches the damage
                    }
                }
                Err(nb::Error::WouldBlock) => break,
                Err(nb::Error::Other(_)) => *cx.local.overruns += 1,
            }
        }
        command::spawn().ok();
    }

    /// Command processing: decode the queued bytes, answer every command.
    #[task(priority = 3, shared = [dev], local = [rxq_out])]
    async fn command(mut cx: command::Context) {
        let mut buf = [0u8; 32];
        loop {
            let mut n = 0;
            while n < buf.len() {
                match cx.local.rxq_out.dequeue() {
                    Some(b) => {
                        buf[n] = b;
                        n += 1;
                    }
                    None => break,
                }
            }
            if n == 0 {
                break;
            }
            cx.shared.dev.lock(|d| d.on_rx(&buf[..n]));
        }
        if cx.shared.dev.lock(|d| d.tx_pending() > 0) {
            transmit::spawn().ok();
        }
    }

    /// Data process (Figure 4.11): one sample every 10 ms.
    #[task(binds = TIM2, priority = 3, shared = [dev], local = [timer, sensors])]
    fn sample(mut cx: sample::Context) {
        cx.local.timer.clear_interrupt(Event::Update);
        let raw = cx.local.sensors.read();
        let ev = cx.shared.dev.lock(|d| d.on_sample(raw));
        if ev.tx_ready {
            transmit::spawn().ok();
        }
        if ev.sd_ready {
            storage::spawn().ok();
        }
    }

    /// Wireless transmit (Figure 4.12): build the packets, hand the bytes to the DMA.
    #[task(priority = 2, shared = [dev, tx_busy], local = [buf: [u8; TX_CHUNK] = [0; TX_CHUNK]])]
    async fn transmit(mut cx: transmit::Context) {
        cx.shared.dev.lock(|d| d.transmit());
        let busy = cx.shared.tx_busy.lock(|b| *b);
        if busy {
            return; // tx_done starts the next transfer
        }
        let n = cx.shared.dev.lock(|d| d.tx_take(cx.local.buf));
        if n > 0 {
            cx.shared.tx_busy.lock(|b| *b = true);
            // the buffer is a 'static task local; nothing touches it until tx_done clears busy
            hw::tx_dma_start(cx.local.buf.as_ptr(), n);
        }
    }

    #[task(binds = DMA1_CHANNEL7, priority = 2, shared = [dev, tx_busy])]
    fn tx_done(mut cx: tx_done::Context) {
        hw::tx_dma_finish();
        cx.shared.tx_busy.lock(|b| *b = false);
        if cx.shared.dev.lock(|d| d.tx_pending() > 0) {
            transmit::spawn().ok();
        }
    }

    /// The card: one operation at a time, results back to the device logic.
    #[task(priority = 1, shared = [dev], local = [card])]
    async fn storage(mut cx: storage::Context) {
        while let Some(op) = cx.shared.dev.lock(|d| d.sd_pop()) {
            let is_block = matches!(op, SdOp::Block(_));
            let ok = match cx.local.card.as_mut() {
                Some(card) => card.apply(&op),
                None => false,
            };
            cx.shared.dev.lock(|d| d.sd_result(is_block, ok));
        }
    }
}
