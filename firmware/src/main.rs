//! magloc on the QEMU board `netduinoplus2` (STM32F405, Cortex-M4F): the
//! real drivers and the real pipeline on a recorded trace, in real time.
//! The I2C bus is `magloc_shared::board::replay::Replayer`, which answers
//! the drivers' register reads with the trace's samples as sensor counts;
//! the trace is read over semihosting, a chunk at a time. Weights come from
//! the newest usable of two flash slots (`memory-qemu.x`,
//! `magloc_shared::format::slots`), put there by `qemu -device loader`.
//!
//! Time (RTIC 2, `magloc_firmware::app`): SysTick ticks four times a
//! reading period and the sampling task reads the sensors into a queue;
//! the pipeline runs in `idle` and sleeps (WFI) when the queue is empty.
//! Under `qemu -icount shift=0,sleep=off` an instruction is a nanosecond of
//! virtual time and a sleep jumps to the next tick; the board stands for
//! one at `clock=HZ` (84 MHz without it, one instruction a cycle): reading
//! k of the trace is in the sensor from k periods of that clock after the
//! first, so a reading the sampling task comes to after the next one
//! arrived has been replaced, and is lost.
//!
//! Arguments (semihosting command line, `magloc_shared::board::contract`):
//! `TRACE [skip=N] [start=XBITS:YBITS] [faults=KIND@FIRST+COUNT;...]
//! [store=PATH] [cut=N] [clock=HZ] [floor=F]` — the trace file, readings to
//! skip before the first, the start position as hexadecimal IEEE-754 bits
//! (what `magloc qemu` passes so that the board starts exactly where
//! `magloc predict` does), sensor faults to inject, the release store's
//! file, a power cut in it, the board's clock, and the floor the walk
//! starts on.
//!
//! Logs every position (`fix ...`, with its bits), a summary with the
//! instructions per update and the lost readings, and exits through
//! semihosting: 0 when the whole trace was read and its CRC matched, 1
//! otherwise. Bad weights are reported and the firmware waits for good
//! ones, re-reading the slots.
#![no_std]
#![no_main]

use core::cell::RefCell;

use critical_section::Mutex;
use defmt_semihosting as _;
use magloc_firmware::app::{Sample, Source};
use magloc_firmware::clock::{self, Rate};
use magloc_firmware::qemu_flash::{self, FileFlash};
use magloc_firmware::sensors::Sensors;
use magloc_shared::board::contract::{BoardArg, FaultSpan, DEFAULT_CLOCK_HZ};
use magloc_shared::board::replay::{Fault, Replayer};
use magloc_shared::board::sensors::taken_as_recorded;
use magloc_shared::format::release::ReleaseStore;
use magloc_shared::format::trace::Sample as TraceSample;
use magloc_shared::format::trace_stream::{StreamError, TraceStream};
use magloc_shared::pipeline::health;
use magloc_shared::pipeline::locator::Reading;
use semihosting::fs::File;
use semihosting::io::Read as _;

struct Args {
    trace: heapless::String<120>,
    skip: u32,
    start: Option<[f32; 2]>,
    no_start: bool,
    faults: heapless::Vec<FaultSpan, 8>,
    store: heapless::String<120>,
    cut: Option<u32>,
    clock_hz: u32,
    floor: Option<i16>,
}

/// The command line, as `magloc_shared::board::contract::board_argv` writes it.
fn args() -> Option<Args> {
    let args = semihosting::experimental::env::args::<256>().ok()?;
    let mut it = (&args).filter_map(|a| a.ok());
    let _program = it.next()?;
    let mut out = Args {
        trace: heapless::String::new(),
        skip: 0,
        start: None,
        no_start: false,
        faults: heapless::Vec::new(),
        store: heapless::String::new(),
        cut: None,
        clock_hz: DEFAULT_CLOCK_HZ,
        floor: None,
    };
    for a in it {
        match BoardArg::parse(a)? {
            BoardArg::Skip(n) => out.skip = n,
            BoardArg::Start(p) => out.start = Some(p),
            BoardArg::NoStart => out.no_start = true,
            BoardArg::Faults(list) => {
                for f in BoardArg::faults(list) {
                    out.faults.push(f?).ok()?;
                }
            }
            BoardArg::Store(p) => out.store.push_str(p).ok()?,
            BoardArg::Cut(n) => out.cut = Some(n),
            BoardArg::Clock(hz) => out.clock_hz = hz,
            BoardArg::Floor(f) => out.floor = Some(f),
            BoardArg::Trace(t) => out.trace.push_str(t).ok()?,
        }
    }
    (!out.trace.is_empty()).then_some(out)
}

/// Busy-waits about `n` instructions.
fn pause(n: u32) {
    cortex_m::asm::delay(n);
}

/// A `DelayNs` for the drivers' power-on waits (the replayer needs none).
struct Spin;
impl embedded_hal::delay::DelayNs for Spin {
    fn delay_ns(&mut self, ns: u32) {
        pause(ns / 6 + 1);
    }
}

fn finish(code: i32) -> ! {
    semihosting::process::exit(code)
}

/// A NUL-terminated copy of `s` for semihosting.
fn c_path<'a>(s: &str, buf: &'a mut [u8; 121]) -> Option<&'a core::ffi::CStr> {
    buf.fill(0);
    buf.get_mut(..s.len())?.copy_from_slice(s.as_bytes());
    core::ffi::CStr::from_bytes_until_nul(buf).ok()
}

/// The release store: the `store=` file standing in for the sector
/// `memory-qemu.x` reserves, or RAM for this run when there is none (or it does
/// not open), with a warning either way.
fn release_store(args: &Args) -> ReleaseStore<FileFlash> {
    let (_, len) = magloc_firmware::slot::release_region();
    let mut buf = [0u8; 121];
    let flash = match c_path(&args.store, &mut buf) {
        Some(p) if !args.store.is_empty() => match FileFlash::open(p, len) {
            Ok(f) => f,
            Err(_) => {
                defmt::error!(
                    "release store {=str}: cannot open it; the confirmed release is kept in RAM for this run only",
                    args.store.as_str()
                );
                FileFlash::in_ram()
            }
        },
        _ => {
            defmt::warn!("no release store (store=PATH): the confirmed release is kept in RAM for this run only");
            FileFlash::in_ram()
        }
    };
    let mut flash = flash;
    flash.cut_at = args.cut;
    let len = flash.len();
    match ReleaseStore::open(flash, 0, len) {
        Ok(s) => s,
        Err(e) => {
            defmt::error!(
                "release store: {}; the confirmed release is kept in RAM for this run only",
                e
            );
            match ReleaseStore::open(FileFlash::in_ram(), 0, qemu_flash::RAM_LEN as u32) {
                Ok(s) => s,
                Err(_) => finish(1),
            }
        }
    }
}

/// The cost of the boot's signature check, measured once more on the
/// newest slot that verifies: instructions under `-icount`, and the bytes
/// signed.
fn signature_cost(rate: Rate) {
    use magloc_shared::format::{signature, slots};
    for s in magloc_firmware::slot::flash() {
        let Ok(h) = slots::Header::parse(s) else {
            continue;
        };
        let Some(file) = s.get(slots::BODY_OFFSET..slots::BODY_OFFSET + h.length as usize) else {
            continue;
        };
        let t = clock::now();
        let ok = signature::verify(file, &magloc_firmware::slot::keys::TRUSTED_KEYS).is_ok();
        let n = rate.instructions(clock::now().wrapping_sub(t) as u64);
        if ok {
            defmt::println!(
                "signature: verified in {=u64} instructions ({=usize} bytes signed)",
                n,
                file.len() - 64
            );
            return;
        }
    }
}

/// The trace, replayed through the sensors' registers in virtual time.
pub struct Replay {
    file: File,
    stream: TraceStream<512>,
    bus: &'static Mutex<RefCell<Replayer>>,
    sensors: Sensors<'static, Replayer>,
    kind: health::Sensors,
    /// The trace's sample rate (the barometer's conversions are placed by it).
    rate_hz: f32,
    faults: heapless::Vec<FaultSpan, 8>,
    /// Ticks of TIM2 between two readings.
    period: u64,
    /// Ticks since the first reading arrived.
    elapsed: u64,
    last: u32,
    /// The next reading of the trace (counted from the first fed).
    next: u32,
    replaced: u32,
    failures: u32,
    /// The longest a reading waited in the sensor, in ticks.
    latency: u64,
}

impl Replay {
    /// The next sample of the trace; `Err(0)` at its end (the whole trace
    /// read and its CRC matched), `Err(1)` when it is damaged or unreadable.
    fn read(&mut self) -> Result<TraceSample, i32> {
        let file = &mut self.file;
        match self
            .stream
            .next_sample(&mut |buf: &mut [u8]| file.read(buf))
        {
            Ok(Some(s)) => Ok(s),
            Ok(None) => Err(0),
            Err(StreamError::Trace(e)) => {
                defmt::error!("trace: {}", e);
                Err(1)
            }
            Err(StreamError::Read(_)) => {
                defmt::error!("trace: read error");
                Err(1)
            }
        }
    }
}

impl Source for Replay {
    fn sample(&mut self) -> (u32, Sample) {
        let now = clock::now();
        self.elapsed += now.wrapping_sub(self.last) as u64;
        self.last = now;
        let elapsed = self.elapsed;
        // Reading k arrives k periods after reading 0.
        let newest = (elapsed / self.period) as u32;
        if newest < self.next {
            return (self.next, Sample::Nothing);
        }
        // Those before the newest were replaced unread.
        while self.next < newest {
            if let Err(status) = self.read() {
                return (self.next, Sample::End(status));
            }
            self.replaced += 1;
            self.next += 1;
        }
        let sample = match self.read() {
            Ok(s) => s,
            Err(status) => return (self.next, Sample::End(status)),
        };
        let k = self.next;
        self.next += 1;
        self.latency = self.latency.max(elapsed - k as u64 * self.period);
        let fault = self
            .faults
            .iter()
            .find(|f| f.covers(k))
            .map_or(Fault::None, |f| f.fault);
        let recorded = Reading {
            acc: sample.acc,
            gyro: sample.gyro,
            mag: sample.mag,
        };
        critical_section::with(|cs| {
            let mut bus = self.bus.borrow_ref_mut(cs);
            bus.load_with(&recorded, fault);
            if let Some(p) = sample.pressure {
                bus.load_pressure(k, self.rate_hz, p);
            }
        });
        // What the trace says of its sensors: a field in another sensor's
        // own unit, or a sample with a NaN or an unphysical axis, cannot
        // pass through the LSM303AGR's registers; the board takes such
        // samples as they are (and the health checks drop the second kind),
        // as `magloc predict` does.
        match self.sensors.read() {
            Ok(r) if taken_as_recorded(&recorded, self.kind) => {
                (k, Sample::Reading(recorded, r.pressure))
            }
            Ok(r) => (k, Sample::Reading(r.reading, r.pressure)),
            Err(e) => {
                self.failures += 1;
                if self.failures <= 3 {
                    defmt::warn!("reading {=u32}: sensors: {}", k, e);
                }
                (k, Sample::Failed)
            }
        }
    }

    fn replaced(&self) -> u32 {
        self.replaced
    }

    fn latency(&self) -> u64 {
        self.latency
    }
}

#[rtic::app(device = magloc_firmware::pac, peripherals = true)]
mod app {
    use core::cell::RefCell;

    use critical_section::Mutex;
    use heapless::spsc::{Consumer, Producer};
    use magloc_firmware::app::{self as magloc, Duty, Event, EventQueue, Pipeline, Sampler};
    use magloc_firmware::clock::{self, Rate};
    use magloc_firmware::sensors::Sensors;
    use magloc_shared::board::replay::Replayer;
    use magloc_shared::format::trace_stream::{StreamError, TraceStream};
    use magloc_shared::pipeline::locator::BoardLocator;
    use semihosting::fs::File;
    use semihosting::io::Read as _;

    use super::{args, c_path, finish, pause, release_store, signature_cost, Replay, Spin};

    #[shared]
    struct Shared {
        sampler: Option<Sampler<'static, Replay>>,
    }

    #[local]
    struct Local {
        consumer: Consumer<'static, Event>,
        producer: Option<Producer<'static, Event>>,
        replayer: &'static Mutex<RefCell<Replayer>>,
        syst: cortex_m::peripheral::SYST,
        rate: Rate,
    }

    #[init(local = [queue: EventQueue = EventQueue::new(), bus: Option<Mutex<RefCell<Replayer>>> = None])]
    fn init(cx: init::Context) -> (Shared, Local) {
        let _ = magloc_firmware::stack::paint();
        clock::start(cx.device.TIM2);
        let rate = Rate::calibrate();
        defmt::println!(
            "magloc-firmware {=str} on netduinoplus2 (QEMU): sensors replayed from a trace in real time (RTIC 2); {=u32} instructions per 1024 TIM2 ticks",
            env!("CARGO_PKG_VERSION"),
            rate.instr_per_1024_ticks
        );
        let (producer, consumer) = cx.local.queue.split();
        let bus: &'static Mutex<RefCell<Replayer>> = cx
            .local
            .bus
            .insert(Mutex::new(RefCell::new(Replayer::new())));
        (
            Shared { sampler: None },
            Local {
                consumer,
                producer: Some(producer),
                replayer: bus,
                syst: cx.core.SYST,
                rate,
            },
        )
    }

    /// The sampling task: one reading a tick.
    #[task(binds = SysTick, priority = 1, shared = [sampler])]
    fn tick(mut cx: tick::Context) {
        cx.shared.sampler.lock(magloc::sampling_task);
    }

    #[idle(local = [consumer, producer, replayer, syst, rate], shared = [sampler])]
    fn idle(mut cx: idle::Context) -> ! {
        let rate = *cx.local.rate;
        let Some(args) = args() else {
            defmt::error!(
                "usage: magloc-firmware TRACE [skip=N] [start=XBITS:YBITS|start=none] [faults=KIND@FIRST+COUNT;...] [store=PATH] [cut=N] [clock=HZ] [floor=F]"
            );
            finish(2)
        };
        let mut store = release_store(&args);
        // The weights: the newest usable slot (refused ones are reported),
        // the slots read again until one is usable.
        magloc_firmware::boot!(loc, &mut store, || pause(50_000_000));
        let weights = loc.weights().clone();
        signature_cost(rate);
        loc.set_clock(clock::pipeline_down);
        if let Some(p) = args.start {
            loc.set_start(p);
        }
        if args.no_start {
            loc.clear_start();
        }
        if let Some(f) = args.floor {
            if !loc.set_start_floor(f) {
                defmt::warn!(
                    "floor={=i16}: the weights name no such floor (or no floors); starting on the survey's",
                    f
                );
            }
        }
        defmt::println!(
            "pipeline state (BoardLocator: window, images, activations, GRU history): {=usize} bytes",
            core::mem::size_of::<BoardLocator<'static>>()
        );
        defmt::println!(
            "weights {=str}: {=usize} bytes of parameters; window {=usize} readings, step {=usize}, {=usize} channels of {=usize}x{=usize}",
            weights.name,
            weights.parameter_bytes(),
            weights.features.window_len,
            weights.features.step,
            weights.features.channels(),
            weights.features.image_size,
            weights.features.image_size
        );

        let bus = *cx.local.replayer;
        let sensors = match Sensors::new(bus, weights.sample_rate_hz, &mut Spin) {
            Ok(s) => s,
            Err(e) => {
                defmt::error!("sensors: {}", e);
                finish(1)
            }
        };
        let mut path = [0u8; 121];
        let Some(cpath) = c_path(&args.trace, &mut path) else {
            finish(2)
        };
        let mut file = match File::open(cpath) {
            Ok(f) => f,
            Err(_) => {
                defmt::error!("cannot open trace {=str}", args.trace.as_str());
                finish(1)
            }
        };
        let mut stream: TraceStream<512> = TraceStream::new();
        let header = match stream.header(&mut |buf: &mut [u8]| file.read(buf)) {
            Ok(h) => h,
            Err(StreamError::Trace(e)) => {
                defmt::error!("trace {=str}: {}", args.trace.as_str(), e);
                finish(1)
            }
            Err(StreamError::Read(_)) => {
                defmt::error!("trace {=str}: read error", args.trace.as_str());
                finish(1)
            }
        };
        if (header.sample_rate_hz - weights.sample_rate_hz).abs() > 1e-3 {
            defmt::error!(
                "trace at {=f32} Hz, weights at {=f32} Hz",
                header.sample_rate_hz,
                weights.sample_rate_hz
            );
            finish(1)
        }
        let kind = magloc_shared::pipeline::health::Sensors::of_trace(
            header.has_imu,
            header.mag_unit,
            weights.alignment.is_some(),
        );
        // The board's clock: a reading every clock/rate cycles, one
        // instruction (a tick of TIM2) a cycle.
        let cycles = (args.clock_hz as f32 / header.sample_rate_hz) as u64;
        let period = cycles * 1024 / rate.instr_per_1024_ticks.max(1) as u64;
        let mut replay = Replay {
            file,
            stream,
            bus,
            sensors,
            kind,
            rate_hz: header.sample_rate_hz,
            faults: args.faults.clone(),
            period: period.max(1),
            elapsed: 0,
            last: 0,
            next: 0,
            replaced: 0,
            failures: 0,
            latency: 0,
        };
        for _ in 0..args.skip {
            match replay.read() {
                Ok(_) => {}
                Err(0) => break,
                Err(status) => finish(status),
            }
        }
        let Some(syst_period) =
            systick_period(cx.local.syst, period / magloc::TICKS_PER_READING as u64)
        else {
            defmt::error!(
                "clock={=u32}: {=u64} ticks between readings do not fit SysTick's 24 bits",
                args.clock_hz,
                period
            );
            finish(2)
        };
        defmt::println!(
            "realtime: a reading every {=u64} cycles of a {=u32} Hz board ({=f32} Hz); SysTick {=u32} times a reading (reload {=u32}); queue of {=usize}",
            cycles,
            args.clock_hz,
            header.sample_rate_hz,
            magloc::TICKS_PER_READING,
            syst_period,
            magloc::QUEUE_LEN - 1
        );

        // Painted again: what the loop (drivers, pipeline, kernels) adds
        // below this frame is then measured on its own.
        let deepest = magloc_firmware::stack::peak().0; // boot, self-test
        let base = magloc_firmware::stack::paint();
        let mut pipeline = Pipeline::new(&loc, kind, rate, base, deepest);
        let Some(producer) = cx.local.producer.take() else {
            finish(1)
        };
        let mut duty = Duty::start();
        cx.shared.sampler.lock(|s| {
            // Reading 0 is in the sensor now; SysTick's ticks bring the others.
            (replay.elapsed, replay.last) = (0, clock::now());
            let s = s.insert(Sampler::new(replay, producer));
            s.tick();
            magloc::start_sampling(cx.local.syst, syst_period);
        });
        let status = magloc::run(&mut loc, &mut pipeline, cx.local.consumer, &mut duty);
        cx.local.syst.disable_interrupt();
        let lost = cx
            .shared
            .sampler
            .lock(|s| s.as_ref().map(|s| s.lost()).unwrap_or_default());
        pipeline.report(&loc, &lost, &mut duty, args.clock_hz);
        finish(status)
    }

    /// SysTick's reload for a tick every `period` TIM2 ticks (SysTick runs from the
    /// core clock, at its own rate against TIM2, measured here).
    fn systick_period(syst: &mut cortex_m::peripheral::SYST, period: u64) -> Option<u32> {
        use cortex_m::peripheral::syst::SystClkSource;
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00FF_FFFF);
        syst.clear_current();
        syst.enable_counter();
        let (s0, t0) = (cortex_m::peripheral::SYST::get_current(), clock::now());
        magloc_firmware::cycles::spin(200_000);
        let (s1, t1) = (cortex_m::peripheral::SYST::get_current(), clock::now());
        syst.disable_counter();
        let ticks = (s0.wrapping_sub(s1) & 0x00FF_FFFF) as u64;
        let tim = t1.wrapping_sub(t0).max(1) as u64;
        let reload = (period * ticks + tim / 2) / tim;
        (1..=0x00FF_FFFF)
            .contains(&reload)
            .then_some(reload as u32 - 1)
    }
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    semihosting::process::exit(101)
}
