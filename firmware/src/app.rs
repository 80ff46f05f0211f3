//! The application both boards run, apart from their hardware: sampling
//! apart from computing. RTIC 2 binds it to each board (`src/main.rs`,
//! `src/bin/nucleo.rs`):
//!
//! - the **sampling task** ([`sampling_task`], [`Sampler::tick`]), bound
//!   to SysTick at [`TICKS_PER_READING`] ticks a reading period
//!   ([`start_sampling`]), preempts everything else: it reads the sensors
//!   (a board's [`Source`]) into a queue and returns;
//! - the **pipeline** ([`Pipeline::handle`], driven by [`run`]) is `idle`,
//!   the lowest priority: it empties the queue, one reading at a time,
//!   and sleeps (WFI) when the queue is empty.
//!
//! A reading is lost when the queue is full (the pipeline fell behind by
//! [`QUEUE_LEN`]` - 1` readings) or when the sensor replaced it before the
//! sampling task read it; both are counted, and the pipeline treats a
//! lost reading as one the sensors did not give (a gap in its window).

use heapless::spsc::{Consumer, Producer, Queue};
use magloc_shared::pipeline::health::{self, Health};
use magloc_shared::pipeline::locator::{BoardLocator, Reading};

use crate::clock::{self, Rate};

/// The queue between the sampling task and the pipeline: it holds one
/// less than this, 63 readings (1.26 s at 50 Hz), which is how long one
/// update may take before a reading is lost.
pub const QUEUE_LEN: usize = 64;

/// SysTick ticks a reading period: the sampling task looks for a new
/// reading four times a period, so that it reads each within a quarter of
/// a period of its arrival (a sensor's data-ready is not in step with the
/// core's clock), and, under QEMU, within two ticks: with `-icount
/// sleep=off` QEMU's wake from WFI comes one SysTick period late (measured:
/// with one tick a reading, every second reading was replaced unread).
pub const TICKS_PER_READING: u32 = 4;

/// The queue's storage (a board's `init` splits it).
pub type EventQueue = Queue<Event, QUEUE_LEN>;

/// What the sampling task hands the pipeline.
#[derive(Clone, Copy, Debug)]
pub enum Event {
    /// Reading `k` (readings since the first the board was asked for).
    Reading {
        /// Its index.
        k: u32,
        /// Its values.
        reading: Reading,
        /// The barometer's pressure that came with it, hPa.
        pressure: Option<f32>,
    },
    /// The sensors did not give reading `k` (the source has said why).
    Failed {
        /// Its index.
        k: u32,
    },
    /// No readings after this: `status` 0 when the source ended well.
    End {
        /// The board's exit status.
        status: i32,
    },
}

/// What a board's sensors give at one tick of the sampling task.
#[derive(Clone, Copy, Debug)]
pub enum Sample {
    /// A new reading, with the barometer's pressure (hPa) when it had a
    /// new one.
    Reading(Reading, Option<f32>),
    /// The sensors failed for this reading.
    Failed,
    /// No reading arrived since the last tick.
    Nothing,
    /// The source has ended (a replayed trace): the exit status.
    End(i32),
}

/// A board's sensors, as the sampling task reads them.
pub trait Source {
    /// The newest reading and its index; an index that jumps over some
    /// means those were replaced in the sensor before they were read.
    fn sample(&mut self) -> (u32, Sample);
    /// Readings replaced in the sensor before they were read (as far as
    /// the board can tell).
    fn replaced(&self) -> u32;
    /// The longest a reading waited in the sensor before it was read, in
    /// TIM2 ticks (0 where the board cannot tell).
    fn latency(&self) -> u64;
}

/// The sampling task's state: the source and the queue's producer end.
pub struct Sampler<'q, S> {
    source: S,
    out: Producer<'q, Event>,
    full: u32,
    peak: usize,
    ticks: u32,
    empty_ticks: u32,
    end: Option<i32>,
    done: bool,
}

/// What the sampling side measured of lost readings.
#[derive(Clone, Copy, Debug, Default)]
pub struct Lost {
    /// Replaced in the sensor before they were read.
    pub replaced: u32,
    /// Read, but the queue was full.
    pub full: u32,
    /// The most readings the queue held at once.
    pub peak: usize,
    /// Ticks of the sampling task.
    pub ticks: u32,
    /// Ticks that found no new reading.
    pub empty_ticks: u32,
    /// The longest a reading waited before it was read (TIM2 ticks).
    pub latency: u64,
}

impl Lost {
    /// Readings lost in all.
    pub fn total(&self) -> u32 {
        self.replaced + self.full
    }
}

impl<'q, S: Source> Sampler<'q, S> {
    /// Samples `source` into `out`.
    pub fn new(source: S, out: Producer<'q, Event>) -> Self {
        Sampler {
            source,
            out,
            full: 0,
            peak: 0,
            ticks: 0,
            empty_ticks: 0,
            end: None,
            done: false,
        }
    }

    /// One tick: the newest reading into the queue (or counted lost when
    /// the queue is full). After the source ends, the end is queued as
    /// soon as there is room, and later ticks do nothing.
    pub fn tick(&mut self) {
        if self.done {
            return;
        }
        if let Some(status) = self.end {
            self.push_end(status);
            return;
        }
        self.ticks += 1;
        let (k, sample) = self.source.sample();
        let event = match sample {
            Sample::Reading(reading, pressure) => Event::Reading {
                k,
                reading,
                pressure,
            },
            Sample::Failed => Event::Failed { k },
            Sample::Nothing => {
                self.empty_ticks += 1;
                return;
            }
            Sample::End(status) => {
                self.push_end(status);
                return;
            }
        };
        if self.out.enqueue(event).is_err() {
            self.full += 1;
        }
        self.peak = self.peak.max(self.out.len());
    }

    fn push_end(&mut self, status: i32) {
        if self.out.enqueue(Event::End { status }).is_ok() {
            self.done = true;
            self.end = None;
        } else {
            self.end = Some(status);
        }
    }

    /// The counts so far.
    pub fn lost(&self) -> Lost {
        Lost {
            replaced: self.source.replaced(),
            full: self.full,
            peak: self.peak,
            ticks: self.ticks,
            empty_ticks: self.empty_ticks,
            latency: self.source.latency(),
        }
    }
}

/// The sampling task's body on every board: one [`Sampler::tick`] (once
/// the pipeline has handed the sampler over), its time added to
/// [`clock::sampling`].
pub fn sampling_task<S: Source>(sampler: &mut Option<Sampler<'_, S>>) {
    let t = clock::now();
    if let Some(s) = sampler {
        s.tick();
    }
    clock::sampling(clock::now().wrapping_sub(t));
}

/// Starts SysTick from the core clock, interrupting every `reload + 1`
/// ticks: the sampling task's pace, on every board.
pub fn start_sampling(syst: &mut cortex_m::peripheral::SYST, reload: u32) {
    syst.set_clock_source(cortex_m::peripheral::syst::SystClkSource::Core);
    syst.set_reload(reload);
    syst.clear_current();
    syst.enable_interrupt();
    syst.enable_counter();
}

/// Time awake and asleep, from TIM2 ([`clock::now`]).
#[derive(Clone, Copy, Debug)]
pub struct Duty {
    last: u32,
    /// Ticks since [`Duty::start`].
    pub total: u64,
    /// Ticks asleep in WFI.
    pub asleep: u64,
    sampling_last: u32,
    /// Ticks in the sampling task since [`Duty::start`] (its 32-bit count,
    /// [`clock::sampling_total`], wraps after about 7 hours of a board's
    /// sampling at 84 MHz; the NUCLEO reports without end).
    pub sampling: u64,
}

impl Duty {
    /// Counting from now.
    pub fn start() -> Self {
        Duty {
            last: clock::now(),
            total: 0,
            asleep: 0,
            sampling_last: clock::sampling_total(),
            sampling: 0,
        }
    }

    /// Brings `total` up to now (called more often than TIM2 wraps).
    pub fn update(&mut self) {
        let n = clock::now();
        self.total += n.wrapping_sub(self.last) as u64;
        self.last = n;
    }

    /// Brings `sampling` up to now (called more often than the sampling
    /// task's 32-bit count wraps: [`Pipeline::report`] does, every minute on
    /// the NUCLEO).
    pub fn update_sampling(&mut self) {
        let s = clock::sampling_total();
        self.sampling += s.wrapping_sub(self.sampling_last) as u64;
        self.sampling_last = s;
    }

    /// Sleeps until the next interrupt unless `ready()`: checked with
    /// interrupts masked, so that a reading queued between the check and
    /// the WFI wakes the core at once (WFI wakes on a pending interrupt
    /// even while PRIMASK masks it; the interrupt is taken after).
    pub fn sleep_unless(&mut self, ready: impl Fn() -> bool) {
        cortex_m::interrupt::free(|_| {
            if !ready() {
                let t = clock::now();
                cortex_m::asm::wfi();
                self.asleep += clock::now().wrapping_sub(t) as u64;
            }
        });
    }

    /// Ticks awake.
    pub fn awake(&self) -> u64 {
        self.total.saturating_sub(self.asleep)
    }
}

/// The pipeline's side: the locator's readings, the health checks, and
/// what the board reports at the end.
pub struct Pipeline {
    /// The readings' health.
    pub health: Health,
    rate: Rate,
    window_len: u32,
    next: u32,
    /// Readings given to the pipeline.
    pub readings: u32,
    /// Positions out.
    pub fixes: u32,
    /// Readings the sensors did not give, or the pipeline refused.
    pub errors: u32,
    /// Readings lost between the sensors and the pipeline (index gaps).
    pub gaps: u32,
    total: u64,
    worst: u64,
    stages: [u64; 4],
    between: u64,
    inference_stack: Option<usize>,
    deepest: usize,
    base: usize,
}

impl Pipeline {
    /// For `loc`'s weights and `sensors`; `base` is the frame the stack
    /// painting measured from (`stack::paint`), `deepest` what the boot used.
    pub fn new(
        loc: &BoardLocator<'_>,
        sensors: health::Sensors,
        rate: Rate,
        base: usize,
        deepest: usize,
    ) -> Self {
        let window_len = loc.weights().features.window_len;
        Pipeline {
            health: Health::new(window_len, sensors),
            rate,
            window_len: window_len as u32,
            next: 0,
            readings: 0,
            fixes: 0,
            errors: 0,
            gaps: 0,
            total: 0,
            worst: 0,
            stages: [0; 4],
            between: 0,
            inference_stack: None,
            deepest,
            base,
        }
    }

    /// Readings the index jumped over are gaps, as the sensors failing.
    /// Each run of them is logged (`magloc_shared::board::contract::GapLine`),
    /// so that the host can model the same readings.
    fn catch_up(&mut self, k: u32, loc: &mut BoardLocator<'_>) {
        let lost = k.saturating_sub(self.next);
        if lost > 0 {
            defmt::warn!(
                "lost {=u32}+{=u32} (the board fell behind, or read too late)",
                self.next,
                lost
            );
            self.gaps += lost;
            for _ in 0..lost {
                self.health.missed(loc);
            }
        }
        self.next = k.wrapping_add(1);
    }

    /// One event; `Some(status)` at the end.
    pub fn handle(&mut self, loc: &mut BoardLocator<'_>, event: Event) -> Option<i32> {
        let (k, reading) = match event {
            Event::End { status } => return Some(status),
            Event::Failed { k } => {
                self.catch_up(k, loc);
                self.errors += 1;
                self.health.missed(loc);
                return None;
            }
            Event::Reading {
                k,
                reading,
                pressure,
            } => {
                // Before the reading and its health check, as the host
                // replays it (`magloc predict`).
                if let Some(p) = pressure {
                    loc.push_pressure(p);
                }
                (k, reading)
            }
        };
        self.catch_up(k, loc);
        if !self.health.admit(&reading, loc) {
            return None;
        }
        self.readings += 1;
        // Once, on the reading that ends the first window: paint the
        // stack, so that what one position update uses below this frame
        // is measured on its own.
        let first_window = self.readings == self.window_len && self.inference_stack.is_none();
        let before = if first_window {
            self.deepest = self.deepest.max(crate::stack::peak().0);
            Some(crate::stack::paint())
        } else {
            None
        };
        let t = clock::pipeline_now();
        let pushed = loc.push(reading);
        let n = self
            .rate
            .instructions(clock::pipeline_now().wrapping_sub(t) as u64);
        if let Some(b) = before {
            let p = crate::stack::peak().0;
            self.deepest = self.deepest.max(p);
            self.inference_stack = Some(p.saturating_sub(b));
            crate::stack::paint();
        }
        match pushed {
            Ok(Some(fix)) => {
                self.total += n;
                self.worst = self.worst.max(n);
                let p = loc.profile();
                for (s, t) in self
                    .stages
                    .iter_mut()
                    .zip([p.transforms, p.cnn, p.head, p.filter])
                {
                    *s += self.rate.instructions(t as u64);
                }
                self.fixes += 1;
                let degraded = self.health.fix(fix.position);
                crate::report_fix(k, &fix, degraded);
            }
            Ok(None) => self.between += n,
            Err(e) => {
                self.errors += 1;
                defmt::warn!("reading {=u32} refused: {}", self.readings, e);
            }
        }
        None
    }

    /// The end-of-run report: memory, health, `loc`'s pressures,
    /// instructions per update, and (with the sampling side's `lost` and
    /// `duty`, whose sampling total it brings up to date) time: lost
    /// readings, the queue, time awake at `clock_hz` (ticks a second of the
    /// board being modelled).
    pub fn report(&self, loc: &BoardLocator<'_>, lost: &Lost, duty: &mut Duty, clock_hz: u32) {
        duty.update_sampling();
        let per = |v: u64| {
            if self.fixes > 0 {
                v / self.fixes as u64
            } else {
                0
            }
        };
        let (stack, free) = crate::stack::peak();
        let stack = stack.max(self.deepest);
        defmt::println!(
            "memory: peak stack {=usize} bytes of the {=usize} the statics leave; main's frame {=usize} bytes (the pipeline state inside it); one position update {=usize} bytes below its caller",
            stack,
            free,
            self.base,
            self.inference_stack.unwrap_or(0)
        );
        defmt::println!("health: {}", self.health.counters);
        let b = loc.barometer();
        defmt::println!(
            "pressure: {=u32} taken, {=u32} refused (not a number, or outside the barometer's 260 to 1260 hPa)",
            b.readings,
            b.refused
        );
        defmt::println!(
            "done: {=u32} readings, {=u32} fixes, {=u32} errors; instructions per update: mean {=u64}, max {=u64} (transforms {=u64}, CNN {=u64}, head {=u64}, path filter {=u64}); the readings between two updates {=u64}",
            self.readings,
            self.fixes,
            self.errors,
            per(self.total),
            self.worst,
            per(self.stages[0]),
            per(self.stages[1]),
            per(self.stages[2]),
            per(self.stages[3]),
            per(self.between)
        );
        let sampling = self.rate.instructions(duty.sampling);
        defmt::println!(
            "realtime: lost readings: {=u32} (replaced before they were read {=u32}, queue full {=u32}; gaps seen by the pipeline {=u32}); queue peak {=usize} of {=usize}; {=u32} sampling ticks ({=u32} found nothing new); longest wait in the sensor {=u64} ticks; awake {=u64} of {=u64} ticks at {=u32} Hz; sampling task {=u64} instructions",
            lost.total(),
            lost.replaced,
            lost.full,
            self.gaps,
            lost.peak,
            QUEUE_LEN - 1,
            lost.ticks,
            lost.empty_ticks,
            lost.latency,
            duty.awake(),
            duty.total,
            clock_hz,
            sampling
        );
    }
}

/// The pipeline's loop: empties `queue` into `loc`, sleeping while it is
/// empty, until the end of the readings; the exit status.
pub fn run(
    loc: &mut BoardLocator<'_>,
    pipeline: &mut Pipeline,
    queue: &mut Consumer<'_, Event>,
    duty: &mut Duty,
) -> i32 {
    loop {
        if let Some(status) = run_for(loc, pipeline, queue, duty, u32::MAX) {
            return status;
        }
    }
}

/// [`run`] for at most `events` events: `Some(status)` when the readings
/// ended, `None` after `events`.
pub fn run_for(
    loc: &mut BoardLocator<'_>,
    pipeline: &mut Pipeline,
    queue: &mut Consumer<'_, Event>,
    duty: &mut Duty,
    events: u32,
) -> Option<i32> {
    let mut n = 0;
    while n < events {
        duty.update();
        match queue.dequeue() {
            Some(event) => {
                n += 1;
                if let Some(status) = pipeline.handle(loc, event) {
                    duty.update();
                    return Some(status);
                }
            }
            None => duty.sleep_unless(|| queue.ready()),
        }
    }
    None
}
