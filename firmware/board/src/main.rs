#![no_std]
#![no_main]
use panic_halt as _;
use stm32f1xx_hal as _;
#[cortex_m_rt::entry] fn main() -> ! { loop {} }
