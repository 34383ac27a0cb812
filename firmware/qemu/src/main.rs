//! The headmon device logic on QEMU's `stm32vldiscovery` machine.
//!
//! QEMU models the STM32F100's Cortex-M3, SysTick, NVIC and USARTs (no I2C, ADC, RCC or SD),
//! so this build replaces the sensors by the deterministic synthetic motion of
//! `device::synth` and has no card (START_RECORD answers ERROR 3, SD failure). Everything
//! else is the firmware's logic: 100 Hz pacing from SysTick, the receive interrupt at the
//! highest priority (thesis §4.4.1), SAMPLES packets at 10 Hz on USART1, every command
//! answered. Run with `qemu-system-arm -M stm32vldiscovery -nographic -serial pty -kernel
//! target/thumbv7m-none-eabi/release/qemu`; QEMU prints the pseudo-terminal it maps USART1 to.
#![no_std]
#![no_main]

use core::sync::atomic::{AtomicU32, AtomicU8, Ordering};

use cortex_m::peripheral::{scb::SystemHandler, syst::SystClkSource};
use cortex_m_rt::{entry, exception};
use pac::{interrupt, Interrupt};
use panic_halt as _;
use stm32f1::stm32f100 as pac;

use device::{synth::Synth, Config, Device};
use protocol::descriptor::ascii16;
use protocol::Descriptor;

/// QEMU's stm32vldiscovery runs the core at 24 MHz (the STM32F100's maximum).
const SYSCLK_HZ: u32 = 24_000_000;
const BAUD: u32 = 115_200;

const DESC: Descriptor = Descriptor {
    device_id: ascii16("HM-QEMU"),
    ..Descriptor::thesis_default()
};
const CFG: Config = {
    let mut c = Config::new(DESC);
    c.has_storage = false; // no SD card on this machine
    c
};
static mut DEV: Device<1024, 1> = Device::new(CFG);

/// Sample ticks counted by SysTick (100 Hz); the main loop catches up on every one, so the
/// sample index stays locked to time even if the loop is late.
static TICKS: AtomicU32 = AtomicU32::new(0);

/// Receive ring filled by the USART1 interrupt (single producer, single consumer).
const RXN: usize = 256;
static RX_BUF: [AtomicU8; RXN] = [const { AtomicU8::new(0) }; RXN];
static RX_HEAD: AtomicU32 = AtomicU32::new(0);
static RX_TAIL: AtomicU32 = AtomicU32::new(0);
static RX_OVERRUN: AtomicU32 = AtomicU32::new(0);

fn rx_pop() -> Option<u8> {
    let t = RX_TAIL.load(Ordering::Relaxed);
    if t == RX_HEAD.load(Ordering::Acquire) {
        return None;
    }
    let b = RX_BUF[t as usize % RXN].load(Ordering::Relaxed);
    RX_TAIL.store(t.wrapping_add(1), Ordering::Release);
    Some(b)
}

#[interrupt]
fn USART1() {
    // wireless receive: move the byte out of DR (this also clears RXNE)
    let u = unsafe { &*pac::USART1::ptr() };
    while u.sr().read().rxne().bit_is_set() {
        let b = u.dr().read().bits() as u8;
        let h = RX_HEAD.load(Ordering::Relaxed);
        if h.wrapping_sub(RX_TAIL.load(Ordering::Acquire)) as usize >= RXN {
            RX_OVERRUN.fetch_add(1, Ordering::Relaxed);
        } else {
            RX_BUF[h as usize % RXN].store(b, Ordering::Relaxed);
            RX_HEAD.store(h.wrapping_add(1), Ordering::Release);
        }
    }
}

#[exception]
fn SysTick() {
    TICKS.fetch_add(1, Ordering::Release);
}

/// The UART drains the transmit queue (QEMU sends a byte as soon as DR is written; on
/// silicon this waits for TXE byte by byte).
fn drain_tx<const A: usize, const B: usize>(u: &pac::USART1, dev: &mut Device<A, B>) {
    while let Some(b) = dev.tx_pop() {
        while u.sr().read().txe().bit_is_clear() {}
        u.dr().write(|w| unsafe { w.bits(b as u16) });
    }
}

#[entry]
fn main() -> ! {
    let mut cp = cortex_m::Peripherals::take().unwrap();
    let dp = pac::Peripherals::take().unwrap();

    // USART1 on PA9/PA10, 115200 8N1 (clock enables matter on silicon; QEMU ignores RCC)
    dp.RCC
        .apb2enr()
        .modify(|_, w| w.usart1en().set_bit().iopaen().set_bit().afioen().set_bit());
    let u = &dp.USART1;
    u.brr()
        .write(|w| unsafe { w.bits((SYSCLK_HZ / BAUD) as u16) });
    u.cr1().write(|w| {
        w.ue()
            .set_bit()
            .te()
            .set_bit()
            .re()
            .set_bit()
            .rxneie()
            .set_bit()
    });

    // The device lives in a static (8 KB of RAM: no room for it on the stack); only `main`
    // touches it, the interrupt handlers talk to main through TICKS and the receive ring.
    let dev = unsafe { &mut *core::ptr::addr_of_mut!(DEV) };
    let synth = Synth::new(&DESC, 1);

    // priorities as the thesis's tasks: receive highest, sampling below it
    unsafe {
        cp.NVIC.set_priority(Interrupt::USART1, 0x00);
        cp.SCB.set_priority(SystemHandler::SysTick, 0x40);
        cortex_m::peripheral::NVIC::unmask(Interrupt::USART1);
    }
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(SYSCLK_HZ / 100 - 1);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();

    let mut done: u32 = 0;
    let mut chunk = [0u8; 32];
    loop {
        // wireless receive task (highest): commands first
        let mut n = 0;
        while let Some(b) = rx_pop() {
            chunk[n] = b;
            n += 1;
            if n == chunk.len() {
                dev.on_rx(&chunk);
                n = 0;
            }
        }
        if n > 0 {
            dev.on_rx(&chunk[..n]);
        }
        // data process task: one sample per elapsed 10 ms tick; transmit task at 10 Hz
        // (after a late wake-up several ticks are due: the UART is drained after each one,
        // so a burst of catch-up samples cannot overflow the transmit queue)
        let now = TICKS.load(Ordering::Acquire);
        while done != now {
            done = done.wrapping_add(1);
            let raw = synth.sample(dev.sample_index());
            let ev = dev.on_sample(Some(raw));
            if ev.tx_ready {
                dev.transmit();
            }
            drain_tx(u, dev);
        }
        drain_tx(u, dev);
        if dev.tx_pending() == 0
            && RX_HEAD.load(Ordering::Acquire) == RX_TAIL.load(Ordering::Relaxed)
        {
            cortex_m::asm::wfi();
        }
    }
}
