//! magloc on a real board: NUCLEO-F401RE (STM32F401RE, Cortex-M4F at
//! 84 MHz) with an X-NUCLEO-IKS01A2 shield (LSM6DSL at 0x6B, LSM303AGR) on
//! I2C1 (PB8 SCL, PB9 SDA: the Arduino D15/D14 pins). The same drivers,
//! pipeline and application (`magloc_firmware::app`, RTIC 2) as the QEMU
//! board, on stm32f4xx-hal's I2C; defmt over RTT (probe-rs). SysTick
//! ticks four times a reading period and the sampling task reads the
//! sensors when both say they have new data; the pipeline runs in idle
//! and the core sleeps (WFI) while the queue is empty.
//!
//! Build: `cargo build --release --bin nucleo --features nucleo` (in
//! `firmware/`); flash the weight slot with `magloc flash`.
#![no_std]
#![no_main]

use defmt_rtt as _;
use embedded_storage::nor_flash::{ErrorType, NorFlash, ReadNorFlash};
use magloc_firmware::app::{Sample, Source};
use magloc_firmware::sensors::Sensors;
use stm32f4xx_hal::flash::{FlashExt as _, LockedFlash};
use stm32f4xx_hal::i2c::I2c;
use stm32f4xx_hal::pac;

/// The chip's flash for the release store, unlocked only for the length of
/// each write (stm32f4xx-hal's driver; offsets from the start of flash).
pub struct Sector(LockedFlash);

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
    const ERASE_SIZE: usize = 16 * 1024;
    fn erase(&mut self, from: u32, to: u32) -> Result<(), Self::Error> {
        NorFlash::erase(&mut self.0.unlocked(), from, to)
    }
    fn write(&mut self, offset: u32, bytes: &[u8]) -> Result<(), Self::Error> {
        NorFlash::write(&mut self.0.unlocked(), offset, bytes)
    }
}

/// The shield's sensors, as the sampling task reads them.
pub struct Live {
    sensors: Sensors<'static, I2c<pac::I2C1>>,
    next: u32,
    overruns: u32,
    failures: u32,
}

impl Source for Live {
    fn sample(&mut self) -> (u32, Sample) {
        let k = self.next;
        match self.sensors.poll() {
            Ok(None) => (k, Sample::Nothing),
            Ok(Some((r, overrun))) => {
                // The LSM303AGR overwrote a reading nobody read: one lost
                // (the LSM6DSL's status says nothing of it).
                if overrun {
                    self.overruns += 1;
                    self.next += 1;
                }
                let k = self.next;
                self.next += 1;
                (k, Sample::Reading(r.reading, r.pressure))
            }
            Err(e) => {
                self.failures += 1;
                if self.failures <= 3 || self.failures % 1000 == 0 {
                    defmt::warn!("reading {=u32}: sensors: {}", k, defmt::Debug2Format(&e));
                }
                self.next += 1;
                (k, Sample::Failed)
            }
        }
    }

    fn replaced(&self) -> u32 {
        self.overruns
    }

    fn latency(&self) -> u64 {
        0
    }
}

#[rtic::app(device = magloc_firmware::pac, peripherals = true)]
mod app {
    use core::cell::RefCell;

    use critical_section::Mutex;
    use embedded_hal::delay::DelayNs as _;
    use heapless::spsc::{Consumer, Producer};
    use magloc_firmware::app::{self as magloc, Duty, Event, EventQueue, Pipeline, Sampler};
    use magloc_firmware::clock::{self, Rate};
    use magloc_firmware::sensors::Sensors;
    use magloc_shared::format::release::ReleaseStore;
    use stm32f4xx_hal::flash::LockedFlash;
    use stm32f4xx_hal::i2c::{I2c, Mode};
    use stm32f4xx_hal::pac;
    use stm32f4xx_hal::prelude::*;
    use stm32f4xx_hal::rcc::{Config, Enable as _};
    use stm32f4xx_hal::timer::DelayUs;

    use super::{Live, Sector};

    /// The core's clock.
    const SYSCLK_HZ: u32 = 84_000_000;

    #[shared]
    struct Shared {
        sampler: Option<Sampler<'static, Live>>,
    }

    #[local]
    struct Local {
        consumer: Consumer<'static, Event>,
        producer: Option<Producer<'static, Event>>,
        i2c: &'static Mutex<RefCell<I2c<pac::I2C1>>>,
        syst: cortex_m::peripheral::SYST,
        delay: DelayUs<pac::TIM5>,
        flash: Option<pac::FLASH>,
        rate: Rate,
    }

    #[init(local = [queue: EventQueue = EventQueue::new(), bus: Option<Mutex<RefCell<I2c<pac::I2C1>>>> = None])]
    fn init(cx: init::Context) -> (Shared, Local) {
        let _ = magloc_firmware::stack::paint();
        let dp = cx.device;
        let mut rcc = dp.RCC.freeze(Config::hsi().sysclk(SYSCLK_HZ.Hz()));
        let gpiob = dp.GPIOB.split(&mut rcc);
        let i2c = I2c::new(
            dp.I2C1,
            (gpiob.pb8, gpiob.pb9),
            Mode::standard(400.kHz()),
            &mut rcc,
        );
        pac::TIM2::enable(&mut rcc);
        clock::start(dp.TIM2);
        let rate = Rate::calibrate();
        let delay = dp.TIM5.delay_us(&mut rcc);
        defmt::println!(
            "magloc-firmware {=str} on NUCLEO-F401RE + X-NUCLEO-IKS01A2 (RTIC 2)",
            env!("CARGO_PKG_VERSION")
        );
        let (producer, consumer) = cx.local.queue.split();
        let i2c: &'static Mutex<RefCell<I2c<pac::I2C1>>> =
            cx.local.bus.insert(Mutex::new(RefCell::new(i2c)));
        (
            Shared { sampler: None },
            Local {
                consumer,
                producer: Some(producer),
                i2c,
                syst: cx.core.SYST,
                delay,
                flash: Some(dp.FLASH),
                rate,
            },
        )
    }

    /// The sampling task: a look at the sensors a tick.
    #[task(binds = SysTick, priority = 1, shared = [sampler])]
    fn tick(mut cx: tick::Context) {
        cx.shared.sampler.lock(magloc::sampling_task);
    }

    #[idle(local = [consumer, producer, i2c, syst, delay, flash, rate], shared = [sampler])]
    fn idle(mut cx: idle::Context) -> ! {
        let delay = cx.local.delay;
        // The release store (memory-nucleo.x's sector 1): a store that
        // cannot be read is reported, and the board waits rather than run
        // unchecked.
        let Some(flash) = cx.local.flash.take() else {
            loop {
                cortex_m::asm::wfi();
            }
        };
        let (base, len) = magloc_firmware::slot::release_region();
        let mut store = match ReleaseStore::open(Sector(LockedFlash::new(flash)), base, len) {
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
        loc.set_clock(clock::pipeline_down);

        let sensors = loop {
            match Sensors::new(*cx.local.i2c, weights.sample_rate_hz, &mut *delay) {
                Ok(s) => break s,
                Err(e) => {
                    defmt::error!("sensors: {}; retrying", defmt::Debug2Format(&e));
                    delay.delay_ms(1000);
                }
            }
        };
        let rate_hz = weights.sample_rate_hz.max(1.0);
        let reload = (SYSCLK_HZ as f32 / rate_hz / magloc::TICKS_PER_READING as f32) as u32;
        if !(2..=0x0100_0000).contains(&reload) {
            loop {
                defmt::error!(
                    "{=f32} Hz: SysTick cannot tick {=u32} times a reading at {=u32} Hz",
                    rate_hz,
                    magloc::TICKS_PER_READING,
                    SYSCLK_HZ
                );
                delay.delay_ms(1000);
            }
        }
        let deepest = magloc_firmware::stack::peak().0;
        let base = magloc_firmware::stack::paint();
        let mut pipeline = Pipeline::new(
            &loc,
            magloc_shared::pipeline::health::Sensors::BOARD,
            *cx.local.rate,
            base,
            deepest,
        );
        let Some(producer) = cx.local.producer.take() else {
            loop {
                cortex_m::asm::wfi();
            }
        };
        let live = Live {
            sensors,
            next: 0,
            overruns: 0,
            failures: 0,
        };
        let syst = cx.local.syst;
        cx.shared.sampler.lock(|s| {
            *s = Some(Sampler::new(live, producer));
            magloc::start_sampling(syst, reload - 1);
        });
        let mut duty = Duty::start();
        // A live board never ends; a report every minute of readings.
        loop {
            let _ = magloc::run_for(
                &mut loc,
                &mut pipeline,
                cx.local.consumer,
                &mut duty,
                (60.0 * rate_hz) as u32,
            );
            let lost = cx
                .shared
                .sampler
                .lock(|s| s.as_ref().map(|s| s.lost()).unwrap_or_default());
            pipeline.report(&loc, &lost, &mut duty, SYSCLK_HZ);
        }
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    loop {
        cortex_m::asm::wfi();
    }
}
