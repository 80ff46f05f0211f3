//! magloc on the QEMU board `netduinoplus2` (STM32F405, Cortex-M4F): the
//! real drivers and the real pipeline on a recorded trace. The I2C bus is
//! `magloc_shared::board::replay::Replayer`, which answers the drivers' register
//! reads with the trace's samples as sensor counts; the trace is read over
//! semihosting, a chunk at a time. Weights come from the newest usable of
//! two flash slots (`memory.x`, `magloc_shared::format::slots`), put there by `qemu
//! -device loader`.
//!
//! Arguments (semihosting command line, `magloc_shared::board::contract`):
//! `TRACE [skip=N] [start=XBITS:YBITS] [faults=KIND@FIRST+COUNT;...]` — the
//! trace file, readings to skip before the first, the start position as
//! hexadecimal IEEE-754 bits (what `magloc qemu` passes so that the board
//! starts exactly where `magloc predict` does), and sensor faults to inject.
//!
//! Logs every position (`fix ...`, with its bits), a summary with the
//! instructions per update, and exits through semihosting: 0 when the
//! whole trace was read and its CRC matched, 1 otherwise. Bad weights are
//! reported and the firmware waits for good ones, re-reading the slots.
#![no_std]
#![no_main]

use core::cell::RefCell;

use cortex_m as _;
use cortex_m_rt::entry;
use defmt_semihosting as _;
use magloc_firmware::cycles::Stopwatch;
use magloc_firmware::qemu_flash::{self, FileFlash};
use magloc_firmware::report_fix;
use magloc_firmware::sensors::Sensors;
use magloc_shared::board::contract::{BoardArg, FaultSpan};
use magloc_shared::board::replay::{Fault, Replayer};
use magloc_shared::format::release::ReleaseStore;
use magloc_shared::format::trace_stream::{StreamError, TraceStream};
use magloc_shared::pipeline::locator::{BoardLocator, Reading};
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
/// `memory.x` reserves, or RAM for this run when there is none (or it does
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
fn signature_cost(clock: &Stopwatch) {
    use magloc_shared::format::{signature, slots};
    for s in magloc_firmware::slot::flash() {
        let Ok(h) = slots::Header::parse(s) else {
            continue;
        };
        let Some(file) = s.get(slots::BODY_OFFSET..slots::BODY_OFFSET + h.length as usize) else {
            continue;
        };
        let t = clock.now();
        let ok = signature::verify(file, &magloc_firmware::slot::keys::TRUSTED_KEYS).is_ok();
        let n = clock.instructions(clock.ticks_since(t));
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

#[entry]
fn main() -> ! {
    let _ = magloc_firmware::stack::paint();
    let cp = cortex_m::Peripherals::take().expect("first and only take");
    let mut clock = Stopwatch::new(cp.SYST);
    clock.calibrate();
    defmt::println!(
        "magloc-firmware {=str} on netduinoplus2 (QEMU): sensors replayed from a trace; {=u32} instructions per 1024 SysTick ticks",
        env!("CARGO_PKG_VERSION"),
        clock.instr_per_1024_ticks
    );
    let Some(args) = args() else {
        defmt::error!(
            "usage: magloc-firmware TRACE [skip=N] [start=XBITS:YBITS|start=none] [faults=KIND@FIRST+COUNT;...] [store=PATH] [cut=N]"
        );
        finish(2)
    };
    let mut store = release_store(&args);
    // The weights: the newest usable slot (refused ones are reported), the
    // slots read again until one is usable.
    magloc_firmware::boot!(loc, &mut store, || pause(50_000_000));
    let weights = loc.weights().clone();
    signature_cost(&clock);
    loc.set_clock(cortex_m::peripheral::SYST::get_current);
    if let Some(p) = args.start {
        loc.set_start(p);
    }
    if args.no_start {
        loc.clear_start();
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

    let bus = RefCell::new(Replayer::new());
    let mut sensors = match Sensors::new(&bus, weights.sample_rate_hz, &mut Spin) {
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
    let mut read = |buf: &mut [u8]| file.read(buf);
    let mut stream: TraceStream<512> = TraceStream::new();
    let header = match stream.header(&mut read) {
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

    let (mut readings, mut fixes, mut errors) = (0u32, 0u32, 0u32);
    let (mut total, mut worst) = (0u64, 0u64);
    let (mut t_tr, mut t_cnn, mut t_head, mut t_filter) = (0u64, 0u64, 0u64, 0u64);
    // Instructions of the readings that end no window (attitude, window
    // ring, the path filter's blocks), to add to an update's cost.
    let mut between = 0u64;
    let mut index = 0u32;
    // What the trace says of its sensors. A field in another sensor's own
    // unit (Aalto's Trivisio, |m| ~ 0.8) cannot pass through the LSM303AGR's
    // registers (0.15 uT a count would leave it 5 counts): the board takes
    // such samples as they are, as `magloc predict` does.
    let kind = magloc_shared::pipeline::health::Sensors::of_trace(
        header.has_imu,
        header.mag_unit,
        weights.alignment.is_some(),
    );
    let mut health =
        magloc_shared::pipeline::health::Health::new(weights.features.window_len, kind);
    let mut inference_stack: Option<usize> = None;
    // Painted again: what the loop (drivers, pipeline, kernels) adds below
    // main's frame is then measured on its own.
    let mut deepest = magloc_firmware::stack::peak().0; // boot, self-test
    let base = magloc_firmware::stack::paint();
    let status = loop {
        let sample = match stream.next_sample(&mut read) {
            Ok(Some(s)) => s,
            Ok(None) => break 0,
            Err(StreamError::Trace(e)) => {
                defmt::error!("trace: {}", e);
                break 1;
            }
            Err(StreamError::Read(_)) => {
                defmt::error!("trace: read error");
                break 1;
            }
        };
        index += 1;
        if index <= args.skip {
            continue;
        }
        let k = index - args.skip - 1;
        let fault = args
            .faults
            .iter()
            .find(|f| f.covers(k))
            .map_or(Fault::None, |f| f.fault);
        let recorded = Reading {
            acc: sample.acc,
            gyro: sample.gyro,
            mag: sample.mag,
        };
        bus.borrow_mut().load_with(&recorded, fault);
        let reading = match sensors.read() {
            Ok(r) if kind.through_counts() => r,
            Ok(_) => recorded,
            Err(e) => {
                errors += 1;
                if errors <= 3 {
                    defmt::warn!("reading {=u32}: sensors: {}", k, e);
                }
                health.missed(&mut loc);
                continue;
            }
        };
        if !health.admit(&reading, &mut loc) {
            continue;
        }
        readings += 1;
        // Once, on the reading that ends the first window: paint the stack,
        // so that what one position update (transforms, CNN, GRU) uses
        // below this frame is measured on its own.
        let first_window =
            readings == weights.features.window_len as u32 && inference_stack.is_none();
        let before = if first_window {
            deepest = deepest.max(magloc_firmware::stack::peak().0);
            Some(magloc_firmware::stack::paint())
        } else {
            None
        };
        let t = clock.now();
        let pushed = loc.push(reading);
        if let Some(b) = before {
            let p = magloc_firmware::stack::peak().0;
            deepest = deepest.max(p);
            inference_stack = Some(p.saturating_sub(b));
            magloc_firmware::stack::paint();
        }
        match pushed {
            Ok(Some(fix)) => {
                let n = clock.instructions(clock.ticks_since(t));
                total += n;
                worst = worst.max(n);
                let p = loc.profile();
                t_tr += clock.instructions(p.transforms);
                t_cnn += clock.instructions(p.cnn);
                t_head += clock.instructions(p.head);
                t_filter += clock.instructions(p.filter);
                fixes += 1;
                let degraded = health.fix(fix.position);
                report_fix(k, &fix, degraded);
            }
            Ok(None) => between += clock.instructions(clock.ticks_since(t)),
            Err(e) => {
                errors += 1;
                defmt::warn!("reading {=u32} refused: {}", readings, e);
            }
        }
    };
    let per = |v: u64| if fixes > 0 { v / fixes as u64 } else { 0 };
    let (stack, free) = magloc_firmware::stack::peak();
    let stack = stack.max(deepest);
    defmt::println!(
        "memory: peak stack {=usize} bytes of the {=usize} the statics leave; main's frame {=usize} bytes (the pipeline state inside it); one position update {=usize} bytes below its caller",
        stack,
        free,
        base,
        inference_stack.unwrap_or(0)
    );
    defmt::println!("health: {}", health.counters);
    defmt::println!(
        "done: {=u32} readings, {=u32} fixes, {=u32} errors; instructions per update: mean {=u64}, max {=u64} (transforms {=u64}, CNN {=u64}, head {=u64}, path filter {=u64}); the readings between two updates {=u64}",
        readings,
        fixes,
        errors,
        per(total),
        worst,
        per(t_tr),
        per(t_cnn),
        per(t_head),
        per(t_filter),
        per(between)
    );
    finish(status)
}

#[panic_handler]
fn panic(info: &core::panic::PanicInfo) -> ! {
    defmt::error!("panic: {}", defmt::Display2Format(info));
    semihosting::process::exit(101)
}
