//! magloc on a real board: NUCLEO-F401RE (STM32F401RE, Cortex-M4F at
//! 84 MHz) with an X-NUCLEO-IKS01A2 shield (LSM6DSL at 0x6B, LSM303AGR) on
//! I2C1 (PB8 SCL, PB9 SDA: the Arduino D15/D14 pins). The same drivers and
//! pipeline as the QEMU board, on stm32f4xx-hal's I2C; defmt over RTT
//! (probe-rs). Readings are paced at the weights' sample rate by TIM2.
//!
//! Build: `cargo build --release --bin nucleo --features nucleo` (in
//! `firmware/`); flash the weight slot with `magloc flash`.
#![no_std]
#![no_main]

use core::cell::RefCell;

use cortex_m_rt::entry;
use defmt_rtt as _;
use embedded_storage::nor_flash::{ErrorType, NorFlash, ReadNorFlash};
use magloc_firmware::report_fix;
use magloc_firmware::sensors::Sensors;
use magloc_shared::format::release::ReleaseStore;
use stm32f4xx_hal::flash::{FlashExt as _, LockedFlash};
use stm32f4xx_hal::i2c::{I2c, Mode};
use stm32f4xx_hal::pac;
use stm32f4xx_hal::prelude::*;
use stm32f4xx_hal::rcc::Config;

/// The chip's flash for the release store, unlocked only for the length of
/// each write (stm32f4xx-hal's driver; offsets from the start of flash).
struct Sector(LockedFlash);

impl ErrorType for Sector {
    type Error = stm32f4xx_hal::flash::Error;
}

impl ReadNorFlash for Sector {
    const READ_SIZE: usize = 1;
    fn read(&mut self, offset: u32, bytes: &mut [u8]) -> Result<(), Self::Error> {
        ReadNorFlash::read(&mut self.0, offset, bytes)
    }
    fn capacity(&self) -> usize {
        ReadNorFlash::capacity(&self.0)
    }
}

impl NorFlash for Sector {
    const WRITE_SIZE: usize = 1;
    const ERASE_SIZE: usize = 128 * 1024;
    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        NorFlash::erase(&mut self.0.unlocked(), from, to)
    }
    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        NorFlash::write(&mut self.0.unlocked(), offset, bytes)
    }
}

#[entry]
fn main() -> ! {
    let dp = pac::Peripherals::take().expect("first and only take");
    let mut rcc = dp.RCC.freeze(Config::hsi().sysclk(84.MHz()));
    let gpiob = dp.GPIOB.split(&mut rcc);
    let i2c = I2c::new(
        dp.I2C1,
        (gpiob.pb8, gpiob.pb9),
        Mode::standard(400.kHz()),
        &mut rcc,
    );
    let mut delay = dp.TIM5.delay_us(&mut rcc);
    defmt::println!(
        "magloc-firmware {=str} on NUCLEO-F401RE + X-NUCLEO-IKS01A2",
        env!("CARGO_PKG_VERSION")
    );

    // The release store (memory-nucleo.x's sector 5): a store that cannot
    // be read is reported, and the board waits rather than run unchecked.
    let (base, len) = magloc_firmware::slot::release_region();
    let mut store = match ReleaseStore::open(Sector(LockedFlash::new(dp.FLASH)), base, len) {
        Ok(s) => s,
        Err(e) => loop {
            defmt::error!("release store: {}; not starting", e);
            delay.delay_ms(1000);
        },
    };
    magloc_firmware::boot!(loc, &mut store, || delay.delay_ms(1000));
    let weights = loc.weights().clone();
    if let Some(p) = weights.start {
        loc.set_start(p);
    }

    let bus = RefCell::new(i2c);
    let mut sensors = loop {
        match Sensors::new(&bus, weights.sample_rate_hz, &mut delay) {
            Ok(s) => break s,
            Err(e) => {
                defmt::error!("sensors: {}; retrying", defmt::Debug2Format(&e));
                delay.delay_ms(1000);
            }
        }
    };
    let mut timer = dp.TIM2.counter_hz(&mut rcc);
    let rate = (weights.sample_rate_hz as u32).max(1);
    if timer.start(rate.Hz()).is_err() {
        defmt::error!("TIM2 cannot tick at {=u32} Hz", rate);
    }
    let mut n = 0u32;
    let mut health = magloc_shared::pipeline::health::Health::new(
        weights.features.window_len,
        magloc_shared::pipeline::health::Sensors::BOARD,
    );
    loop {
        let _ = nb::block!(timer.wait());
        match sensors.read() {
            Ok(r) if health.admit(&r, &mut loc) => match loc.push(r) {
                Ok(Some(fix)) => {
                    let degraded = health.fix(fix.position);
                    report_fix(n, &fix, degraded);
                }
                Ok(None) => {}
                Err(e) => defmt::warn!("reading {=u32} refused: {}", n, e),
            },
            Ok(_) => {}
            Err(e) => {
                defmt::warn!("reading {=u32}: sensors: {}", n, defmt::Debug2Format(&e));
                health.missed(&mut loc);
            }
        }
        n = n.wrapping_add(1);
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    loop {
        cortex_m::asm::wfi();
    }
}
