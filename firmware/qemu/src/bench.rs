//! Instruction counts per sample of the device logic, measured in QEMU.
//!
//! Run with instruction counting so that virtual time is instructions (`-icount shift=0`:
//! one instruction = 1 ns) and SysTick (core clock, 24 MHz on this machine) measures them:
//!
//! ```text
//! qemu-system-arm -M stm32vldiscovery -nographic -semihosting -icount shift=0 \
//!     -kernel target/thumbv7m-none-eabi/release/qemu-bench
//! ```
//!
//! QEMU is not cycle-accurate: these are executed Thumb-2 instructions. A Cortex-M3 takes
//! about 1–1.5 cycles per instruction on this kind of code (loads 2, taken branches 2–4,
//! flash wait states at 72 MHz mostly hidden by the prefetch buffer), so multiply by ~1.5
//! for a conservative cycle estimate against the budget of 720 000 cycles per 10 ms sample.
#![no_std]
#![no_main]

use core::sync::atomic::{AtomicU32, Ordering};

use cortex_m::peripheral::{syst::SystClkSource, SYST};
use cortex_m_rt::{entry, exception};
use cortex_m_semihosting::{debug, hprintln};
use panic_halt as _;
use stm32f1 as _; // the vector table's device interrupts

use device::{synth::Synth, Config, Device};
use protocol::packet::{self, StreamDecoder, MAX_FRAME};
use protocol::Descriptor;

static WRAPS: AtomicU32 = AtomicU32::new(0);
const RELOAD: u32 = 0x00FF_FFFF;

#[exception]
fn SysTick() {
    WRAPS.fetch_add(1, Ordering::Relaxed);
}

fn now() -> u64 {
    loop {
        let w = WRAPS.load(Ordering::Relaxed);
        let v = SYST::get_current();
        if WRAPS.load(Ordering::Relaxed) == w {
            return w as u64 * (RELOAD as u64 + 1) + (RELOAD - v) as u64;
        }
    }
}

/// Instructions (icount shift=0: 1 ns each; SysTick at 24 MHz) per call of `f`, over `n` calls.
fn measure(name: &str, n: u32, mut f: impl FnMut(u32)) -> u64 {
    let t0 = now();
    for i in 0..n {
        f(i);
    }
    let ticks = now() - t0;
    let instr = ticks * 1000 / 24 / n as u64;
    hprintln!("{}: {} instructions per call ({} calls)", name, instr, n);
    instr
}

#[entry]
fn main() -> ! {
    let mut cp = cortex_m::Peripherals::take().unwrap();
    cp.SYST.set_clock_source(SystClkSource::Core);
    cp.SYST.set_reload(RELOAD);
    cp.SYST.clear_current();
    cp.SYST.enable_interrupt();
    cp.SYST.enable_counter();

    let desc = Descriptor::thesis_default();
    let synth = Synth::new(&desc, 1);
    let n = 2000;
    let mut sink = 0i32;
    let empty = measure("empty loop", n, |i| sink = sink.wrapping_add(i as i32));
    let syn = measure("synthetic source (not on the real board)", n, |i| {
        sink ^= synth.sample(i)[0] as i32
    });
    let raws: [[i16; 9]; 16] = core::array::from_fn(|i| synth.sample(i as u32));

    let mut dev: Device<1024, 1> = Device::new(Config::new(desc));
    let mut cmd = [0u8; MAX_FRAME];
    let k = packet::encode_frame(0x03, 1, &[], &mut cmd).unwrap();
    dev.on_rx(&cmd[..k]);
    let raw_tx = measure("raw mode: on_sample + transmit, per sample", n, |i| {
        if dev.on_sample(Some(raws[i as usize % 16])).tx_ready {
            dev.transmit();
        }
        while dev.tx_pop().is_some() {}
    });
    let k = packet::encode_frame(0x04, 2, &[1], &mut cmd).unwrap();
    dev.on_rx(&cmd[..k]);
    let orient = measure(
        "orientation mode: calibration + FIR + Kalman + transmit, per sample",
        n,
        |i| {
            if dev.on_sample(Some(raws[i as usize % 16])).tx_ready {
                dev.transmit();
            }
            while dev.tx_pop().is_some() {}
        },
    );
    let mut frame = [0u8; MAX_FRAME];
    let fl = packet::samples_frame(7, 0, &raws[..10], &mut frame).unwrap();
    let mut dec = StreamDecoder::new();
    let decode = measure("stream decoder, per 193-byte SAMPLES frame", n / 4, |_| {
        dec.feed(&frame[..fl], |f| sink ^= f.seq as i32);
    });
    let budget = 720_000u64;
    let worst = orient.saturating_sub(empty);
    hprintln!(
        "budget: 720000 cycles per 10 ms sample at 72 MHz; orientation mode uses {} instructions (~{} cycles at 1.5 CPI) = {}.{}% of it",
        worst,
        worst * 3 / 2,
        worst * 3 / 2 * 100 / budget,
        (worst * 3 / 2 * 1000 / budget) % 10
    );
    let _ = (syn, raw_tx, decode, sink);
    debug::exit(debug::EXIT_SUCCESS);
    loop {
        cortex_m::asm::wfi();
    }
}
