//! The streaming pipeline, the same on the board and on the host: readings
//! in, positions out.
//!
//! Per reading: calibration, the Mahony attitude, the field in the world
//! frame (and the alignment, when the weights carry one), the window ring
//! buffer and the step's motion cues. At the end of every window (each
//! `step` readings once `window_len` have come): the feature spec's images
//! and the level channels, quantized; the int8 CNN embedding; then the head
//! (for the GRU: the last `max_steps` windows from a zero state, each with
//! the position predicted before it, so the input grows at start-up as in
//! training; for the GRU that carries its state, one step from the state the
//! last window left). With a path filter map in the weights, its blocks are taken
//! in as the readings come, and the head's output is fused with it at every
//! window ([`crate::pipeline::pathfilter`]).
//!
//! Every buffer is inside the struct, sized by const generics: the window
//! ring holds `WIN` readings; a work area of `WORK` `f32` words holds, laid
//! out per model when it is loaded, the path filter's belief (and a carried
//! GRU's state) and then either
//! the filter's scratch or the window's buffers (the window, the transforms'
//! scratch, one image plane, the padded image codes, two activation
//! buffers). `PLANES`, `IMG` and `ACT` cap an image plane, the codes and an
//! activation buffer. [`Locator::new`] refuses weights that need more,
//! naming the buffer. Nothing allocates and nothing panics on bad readings:
//! a non-finite reading is refused and restarts the window.

use heapless::HistoryBuf;

pub use crate::pipeline::reading::Reading;

use crate::format::weights::{Attitude, Head, WeightError, Weights};
use crate::nn::quant::{self, f32_at, Segment};
use crate::pipeline::attitude::{rotate, Mahony};
use crate::pipeline::baro::{Barometer, FloorTracker};
use crate::pipeline::floormap::FloorMap;
use crate::pipeline::heads::{carried_step, fc_scores, instance_step, GruPair};
use crate::pipeline::motion::{CueAccumulator, CUES};
use crate::pipeline::particles::{ParticleFilter, MAX_SPAN};
use crate::pipeline::pathfilter::{BlockMean, TurnHistory};
use crate::pipeline::pdr::StepDetector;
use crate::pipeline::placefilter::{OffMap, PlaceMap, Progress};
use crate::pipeline::window;
use crate::transforms::levels::COUNT as LEVEL_COUNT;
use crate::{Error, SlidingWindow, MAX_IMAGE_SIZE};

/// The widest embedding (and FC hidden layer) a build runs.
pub const MAX_EMBEDDING: usize = 128;
pub use crate::pipeline::heads::{pair_age, MAX_HIDDEN};
/// The longest GRU input sequence.
pub const MAX_STEPS: usize = 20;
/// The most landmarks a classifier may score.
pub const MAX_CLASSES: usize = 256;

/// The pipeline as the firmware builds it: windows up to 512 readings (10 s
/// at 50 Hz), images up to 9 channels of 32 x 32 (or 12 of 16 x 16),
/// convolutions up to 8 channels of 32 x 32. Weights for it fit the board.
/// The work area is what the largest of those needs; a smaller model (16 x
/// 16) leaves room in it for a path filter's map (2,555 nodes for IPIN
/// floor 0's 9-channel model; [`Locator::fits`] says what fits).
pub type BoardLocator<'w> = Locator<
    'w,
    512,
    { 32 * 32 },
    { 9 * 34 * 34 },
    { 8 * 32 * 32 },
    { work_words(512, 32 * 32, 9 * 34 * 34, 8 * 32 * 32) },
>;

/// The pipeline as the host builds it: windows up to 2048 readings, up to 12
/// channels of 32 x 32, convolutions up to 32 channels of 32 x 32 (larger
/// models are refused by name, [`WeightError::TooLarge`]). About 200 KB:
/// keep it in a `Box` or on a main thread's stack. A 16 x 16 model leaves
/// room in the work area for a path filter map of about 15,000 nodes.
pub type HostLocator<'w> = Locator<
    'w,
    2048,
    { 4 * 32 * 32 },
    { 12 * 34 * 34 },
    { 32 * 32 * 32 },
    { work_words(2048, 4 * 32 * 32, 12 * 34 * 34, 32 * 32 * 32) },
>;

/// `f32` words of a work area that holds a window's scratch for the
/// largest model of the given capacities (`WIN`, `PLANES`, `IMG`, `ACT`):
/// the window (3 per reading), the transforms' scratch (2 per reading), an
/// image plane, the image codes and two activation buffers (4 codes a word).
pub const fn work_words(win: usize, planes: usize, img: usize, act: usize) -> usize {
    5 * win + planes + img.div_ceil(4) + 2 * act.div_ceil(4)
}

/// Where a model's buffers lie in the work area, in `f32` words: the path
/// filter's belief first (it lasts from window to window), then a carried
/// GRU's two hidden states (from `nodes`; they last too), then, from
/// `base`, either the filter's scratch (while a block is taken in) or the
/// window's buffers (while a window is computed): never both at once.
#[derive(Debug, Clone, Copy)]
struct Layout {
    nodes: usize,
    /// The floor localiser's scratch (resampling), from `base`.
    floor_scratch: usize,
    /// Where the place filter's belief begins (it ends at `nodes`).
    places: usize,
    /// The place filter's scratch (two values a state), from `base`.
    place_scratch: usize,
    base: usize,
    /// The window's buffers, from `base`.
    window: window::Sizes,
}

impl Layout {
    #[inline(never)]
    fn of(w: &Weights<'_>) -> Self {
        let particles = w.floor_map.map_or(0, |m| usize::from(m.filter.particles));
        let places = w.path_map.map_or(0, |m| m.len()) + ParticleFilter::state_words(particles);
        let states = w.place_map.map_or(0, |m| m.len());
        let nodes = places + states;
        let floor_scratch = ParticleFilter::scratch_words(particles);
        let carry = match &w.head {
            Head::GruCarried {
                layers, restart, ..
            } => {
                let instances = if *restart == 0 { 1 } else { 2 };
                instances * (layers[0].hidden_size() + layers[1].hidden_size())
            }
            _ => 0,
        };
        Layout {
            nodes,
            floor_scratch,
            places,
            place_scratch: 2 * states,
            base: nodes + carry,
            window: window::Sizes::of(w),
        }
    }

    /// Words the whole area must have.
    fn total(&self) -> usize {
        self.base
            + self
                .window
                .total()
                .max(self.nodes)
                .max(self.floor_scratch)
                .max(self.place_scratch)
    }
}

/// The bits of a [`Locator::set_clock`] reading: SysTick's current value
/// is a 24-bit down-counter, so the difference of two readings is taken
/// modulo 2^24.
pub const TICK_MASK: u32 = 0x00FF_FFFF;

/// A position estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Fix {
    /// Index of the reading that ended the window (0 = the first reading
    /// pushed since [`Locator::new`]).
    pub index: u32,
    /// Metres in the model's local east-north frame.
    pub position: [f32; 2],
    /// Metres above where the walk began, from the barometer
    /// ([`Locator::push_pressure`]); `None` without one.
    pub height_m: Option<f32>,
    /// The floor, where the weights name the building's floors: the
    /// walk's first floor ([`Locator::set_start_floor`], the survey's
    /// unless set), then the one the barometer's height says
    /// ([`crate::pipeline::baro::FloorTracker`]).
    pub floor: Option<i16>,
    /// Whether the floor has no map in the weights: the position is dead
    /// reckoning by steps from where the walker left the last mapped
    /// floor.
    pub unmapped: bool,
}

impl Fix {
    /// A fix of reading `index` at `position`, before the barometer's
    /// height and floor are added ([`Locator::push`]).
    fn at(index: u32, position: [f32; 2], unmapped: bool) -> Fix {
        Fix {
            index,
            position,
            height_m: None,
            floor: None,
            unmapped,
        }
    }
}

/// One more reading of the trial (`trial`); whether it ends a fix, one
/// every `step` readings (the floor localiser's, and the steps' alone).
fn trial_due(trial: &mut u32, step: usize) -> bool {
    *trial = trial.wrapping_add(1);
    *trial % (step as u32).max(1) == 0
}

/// The maps of one floor: what the locator swaps when the walker changes
/// floor ([`crate::format::weights::Storeys`]); the rest of the weights
/// is the same on every floor.
#[derive(Debug, Clone, Copy)]
struct Maps<'w> {
    place: Option<PlaceMap<'w>>,
    floor: Option<FloorMap<'w>>,
    site: Option<crate::format::weights::Site<'w>>,
    /// The attitude filter's gains the floor's survey chose.
    attitude: Attitude,
}

impl<'w> Maps<'w> {
    fn of(w: &Weights<'w>) -> Self {
        Maps {
            place: w.place_map,
            floor: w.floor_map,
            site: w.site,
            attitude: w.attitude,
        }
    }

    fn put(self, w: &mut Weights<'w>) {
        w.place_map = self.place;
        w.floor_map = self.floor;
        w.site = self.site;
        w.attitude = self.attitude;
    }
}

#[derive(Debug, Clone, Copy)]
struct Step {
    embedding: [i8; MAX_EMBEDDING],
    /// Standardised previous position, then the cues.
    prev: [f32; 2 + CUES],
}

/// The pipeline with its buffers: capacities `WIN` readings of window,
/// `PLANES`, `IMG` and `ACT` values of an image plane, image codes and
/// activations, and a work area of `WORK` `f32` words where a model's
/// buffers (and a path filter's belief) are laid out when it is loaded.
pub struct Locator<
    'w,
    const WIN: usize,
    const PLANES: usize,
    const IMG: usize,
    const ACT: usize,
    const WORK: usize,
> {
    w: Weights<'w>,
    ahrs: Option<Mahony>,
    window: SlidingWindow<[f32; 3], WIN>,
    cues: CueAccumulator,
    /// Readings since the window last restarted.
    filled: u32,
    /// Readings pushed in all.
    index: u32,
    /// The start position; None: not known (a path filter then starts
    /// uniform over its nodes, a GRU from the training positions' mean).
    start: Option<[f32; 2]>,
    last: Option<[f32; 2]>,
    history: HistoryBuf<Step, MAX_STEPS>,
    /// Windows since the trial started (a carried GRU pair's restarts, a
    /// place recogniser's cadence).
    windows: u32,
    /// A GRU pair's younger state's step, put off from the window's reading
    /// (whose output it does not give) to the next reading: which state,
    /// and the previous position's and cues' codes (the embedding stays in
    /// `embedding` until the next window).
    deferred: Option<(usize, [i8; 2 + CUES])>,
    /// The work area ([`Layout`]): the belief, then the window's buffers or
    /// the filter's scratch.
    work: [f32; WORK],
    layout: Layout,
    levels: [f32; LEVEL_COUNT * MAX_IMAGE_SIZE],
    levels_q: [i8; LEVEL_COUNT * MAX_IMAGE_SIZE],
    values: [f32; MAX_CLASSES],
    embedding: [i8; MAX_EMBEDDING],
    hidden_q: [i8; MAX_EMBEDDING],
    clock: Option<fn() -> u32>,
    profile: Profile,
    /// The walk's field offset.
    bias: [f32; 2],
    /// The block of readings being averaged.
    block: BlockMean,
    /// The last blocks' turn rates (a path map with turns).
    turns: TurnHistory,
    /// Whether the belief has started (at the first window's end).
    filtering: bool,
    /// Ticks in the filter since the last window.
    filter_ticks: u32,
    /// The floor localiser's filter (its particles are in the work area),
    /// from the first reading of a trial.
    particles: Option<ParticleFilter>,
    /// The floor localiser's steps.
    steps: StepDetector,
    /// Readings since the trial started (the floor localiser's fixes come
    /// every `step` of them).
    trial: u32,
    /// The particle filter's seed.
    seed: u32,
    /// The place filter's off-map state.
    off: OffMap,
    /// The place filter's steps and speed.
    progress: Progress,
    /// The barometer's height since the walk began.
    baro: Barometer,
    /// The floor the walk is on, where the weights name floors.
    floor: Option<FloorTracker>,
    /// The floor the walk starts on ([`Locator::set_start_floor`]; None:
    /// the survey's).
    start_floor: Option<i16>,
    /// The weights' own floor's maps (the building's other floors' are in
    /// [`Weights::storeys`]).
    home: Maps<'w>,
    /// The floor whose maps the localiser runs on (None: no floors).
    on: Option<i16>,
    /// Whether the walker is on a floor without a map (steps alone).
    unmapped: bool,
    /// Where the steps have taken the walker on a floor without a map.
    reckoned: [f32; 2],
    /// A belief over several floors (the walk's start and floor not
    /// given, the building's floors with floor maps): their floors and
    /// maps, the weights' own first; empty otherwise, and again from the
    /// first floor change the barometer says.
    span_floors: heapless::Vec<i16, MAX_SPAN>,
    span_maps: heapless::Vec<FloorMap<'w>, MAX_SPAN>,
    /// The floor that held most of that belief at the last fix.
    span_floor: Option<i16>,
}

/// The floor tracker of `w`'s floors from `start` (or the survey's floor);
/// `None` where `w` names no floors.
fn floor_tracker(w: &Weights<'_>, start: Option<i16>) -> Option<FloorTracker> {
    let start = start.or(w.site.and_then(|s| s.floor))?;
    FloorTracker::new(&w.floors?, start)
}

/// The particle filter's seed unless [`Locator::set_seed`] gives another.
pub const DEFAULT_SEED: u32 = 0x6d61_676c;

/// Where the last window's time went, in the ticks of the clock given to
/// [`Locator::set_clock`] (a down-counter such as SysTick); zeros without one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Profile {
    /// Images and levels, quantized.
    pub transforms: u32,
    /// Convolutions and the embedding.
    pub cnn: u32,
    /// The head (the GRU over its steps, or the FC layers).
    pub head: u32,
    /// The path filter: the blocks since the last window and the fusion.
    pub filter: u32,
}

fn too_large(what: &'static str, needed: usize, capacity: usize) -> Result<(), WeightError> {
    if needed > capacity {
        Err(WeightError::TooLarge {
            what,
            needed: needed as u32,
            capacity: capacity as u32,
        })
    } else {
        Ok(())
    }
}

impl<
        'w,
        const WIN: usize,
        const PLANES: usize,
        const IMG: usize,
        const ACT: usize,
        const WORK: usize,
    > Locator<'w, WIN, PLANES, IMG, ACT, WORK>
{
    /// Whether `weights` pass [`Weights::check`] and fit this build's
    /// buffers, without building the pipeline.
    ///
    /// # Errors
    /// As [`Locator::new`].
    pub fn fits(weights: &Weights<'_>) -> Result<(), WeightError> {
        weights.check()?;
        let f = &weights.features;
        let s = f.image_size;
        too_large("window", f.window_len, WIN)?;
        if let Some(im) = &weights.images {
            too_large("images", quant::padded_len(f.channels(), s), IMG)?;
            too_large("image plane", s * s, PLANES)?;
            let [c1, c2] = [im.conv[0].out_channels(), im.conv[1].out_channels()];
            too_large("conv[0] output", c1 * s * s, ACT)?;
            too_large("conv[1] input", quant::padded_len(c1, s / 2), ACT)?;
            too_large("conv[1] output", c2 * (s / 2) * (s / 2), ACT)?;
        }
        too_large(
            "embedding",
            weights.embedding.outputs as usize,
            MAX_EMBEDDING,
        )?;
        too_large("work area (f32 words)", Layout::of(weights).total(), WORK)?;
        if let Some(s) = &weights.storeys {
            // Every floor's map runs in the same work area (each floor's
            // file has this one's features and, as this one, no network).
            for floor in s.iter() {
                too_large("work area (f32 words)", Layout::of(&floor?).total(), WORK)?;
            }
        }
        match &weights.head {
            Head::Fc { hidden, .. } => {
                too_large("head.hidden", hidden.outputs as usize, MAX_EMBEDDING)?
            }
            Head::Landmarks { hidden, out, .. } => {
                too_large("head.hidden", hidden.outputs as usize, MAX_EMBEDDING)?;
                too_large("landmarks", out.outputs as usize, MAX_CLASSES)?;
            }
            Head::Gru { max_steps, .. } => too_large("max_steps", *max_steps as usize, MAX_STEPS)?,
            Head::GruCarried { .. } | Head::None => {}
        }
        if let Some((_, _, layers, _)) = weights.head.gru_parts() {
            for l in layers {
                too_large("gru hidden", l.hidden_size(), MAX_HIDDEN)?;
            }
        }
        Ok(())
    }

    /// A pipeline for `weights` (decoded and checked by
    /// [`Weights::from_bytes`]), starting at the weights' start position, or
    /// the training positions' mean without one.
    ///
    /// Inlined, so that a caller that binds it (the board's boot) builds it
    /// in place: returned from a call, the 54 KB pipeline was copied once
    /// more on the board's stack (main's frame 100,968 bytes against 60,288
    /// inlined, measured under QEMU with `magloc budget`).
    ///
    /// # Errors
    /// [`WeightError::TooLarge`] when the weights need more than this build's
    /// buffers (naming the buffer); [`Weights::check`]'s errors.
    #[inline(always)]
    pub fn new(weights: Weights<'w>) -> Result<Self, WeightError> {
        Self::fits(&weights)?;
        let start = Some(weights.start.unwrap_or(weights.output.mean));
        let layout = Layout::of(&weights);
        let floor = floor_tracker(&weights, None);
        let home = Maps::of(&weights);
        let on = floor.map(|t| t.floor);
        Ok(Locator {
            ahrs: match weights.attitude {
                Attitude::World => None,
                Attitude::Mahony(c) => Some(Mahony::new(c)),
            },
            w: weights,
            window: SlidingWindow::new(),
            cues: CueAccumulator::new(),
            filled: 0,
            index: 0,
            start,
            last: None,
            history: HistoryBuf::new(),
            windows: 0,
            deferred: None,
            work: [0.0; WORK],
            layout,
            levels: [0.0; LEVEL_COUNT * MAX_IMAGE_SIZE],
            levels_q: [0; LEVEL_COUNT * MAX_IMAGE_SIZE],
            values: [0.0; MAX_CLASSES],
            embedding: [0; MAX_EMBEDDING],
            hidden_q: [0; MAX_EMBEDDING],
            clock: None,
            profile: Profile::default(),
            bias: [0.0; 2],
            block: BlockMean::new(),
            turns: TurnHistory::new(),
            filtering: false,
            filter_ticks: 0,
            particles: None,
            steps: StepDetector::new(),
            trial: 0,
            seed: DEFAULT_SEED,
            off: OffMap::default(),
            progress: Progress::new(),
            baro: Barometer::new(),
            floor,
            start_floor: None,
            home,
            on,
            unmapped: false,
            reckoned: [0.0; 2],
            span_floors: heapless::Vec::new(),
            span_maps: heapless::Vec::new(),
            span_floor: None,
        })
    }

    /// The floor localiser's particles as they are, `(x, y, weight)` each
    /// (none before its first reading, or without a floor map): for
    /// pictures of the hypotheses.
    pub fn particles(&self) -> impl Iterator<Item = (f32, f32, f32)> + '_ {
        self.particles
            .iter()
            .flat_map(move |p| (0..p.len()).map(move |i| p.particle(&self.work, i)))
    }

    /// Seeds the floor localiser's particle filter (from the next trial on).
    pub fn set_seed(&mut self, seed: u32) {
        self.seed = seed;
    }

    /// Times the phases of every window with `clock`, a down-counter of
    /// 24 bits (SysTick's current value); see [`Locator::profile`].
    pub fn set_clock(&mut self, clock: fn() -> u32) {
        self.clock = Some(clock);
    }

    /// The phases of the last window.
    pub fn profile(&self) -> Profile {
        self.profile
    }

    fn tick(&self) -> u32 {
        self.clock.map_or(0, |c| c())
    }

    /// The weights it runs.
    pub fn weights(&self) -> &Weights<'w> {
        &self.w
    }

    /// Sets the start position (metres) and forgets the positions so far,
    /// so that the next window starts a new trial.
    pub fn set_start(&mut self, start: [f32; 2]) {
        self.start = Some(start);
        self.last = None;
        self.forget_steps();
        self.filtering = false;
        self.particles = None;
    }

    /// Forgets the start position and the positions so far: the next window
    /// starts a new trial from nowhere (a path filter's belief uniform over
    /// its nodes, a GRU from the training positions' mean).
    pub fn clear_start(&mut self) {
        self.start = None;
        self.particles = None;
        self.last = None;
        self.forget_steps();
        self.filtering = false;
    }

    /// Replaces the weights in place (no second pipeline is built: on the
    /// board this struct is most of the RAM) and resets the state.
    ///
    /// # Errors
    /// As [`Locator::new`]; the old weights stay on an error.
    pub fn load(&mut self, weights: Weights<'w>) -> Result<(), WeightError> {
        Self::fits(&weights)?;
        self.ahrs = match weights.attitude {
            Attitude::World => None,
            Attitude::Mahony(c) => Some(Mahony::new(c)),
        };
        self.start = Some(weights.start.unwrap_or(weights.output.mean));
        self.layout = Layout::of(&weights);
        self.home = Maps::of(&weights);
        self.w = weights;
        self.reset();
        Ok(())
    }

    /// Back to the state of [`Locator::new`]: attitude, window, cues and
    /// positions forgotten, index 0, the start position kept.
    pub fn reset(&mut self) {
        // The weights' own floor's maps and gains until the walk's floor
        // says another's.
        self.home.put(&mut self.w);
        if let (Some(f), Attitude::Mahony(c)) = (&mut self.ahrs, self.w.attitude) {
            f.set_config(c);
            f.reset();
        }
        self.window.clear();
        self.cues.clear();
        self.filled = 0;
        self.index = 0;
        self.last = None;
        self.forget_steps();
        self.filtering = false;
        self.block.clear();
        self.turns.clear();
        self.particles = None;
        self.baro = Barometer::new();
        self.floor = floor_tracker(&self.w, self.start_floor);
        self.on = self.floor.map(|t| t.floor);
        self.unmapped = false;
        self.layout = Layout::of(&self.w);
        if let Some(f) = self.on {
            self.enter_floor(f);
        }
    }

    /// The weights' own floor (their survey's), where they name one.
    fn home_floor(&self) -> Option<i16> {
        self.home.site.and_then(|s| s.floor)
    }

    /// The localiser moves to floor `floor`'s maps: the weights' own, a
    /// storey's ([`Weights::storeys`]), or none (the walker then goes by
    /// steps alone until a floor with a map). It starts again from the
    /// last position (its start spread about it), as after a gap: the
    /// nearest of the building's connectors ([`Weights::connectors`])
    /// within [`crate::format::weights::CONNECTOR_REACH_M`] of it, where
    /// there is one.
    fn enter_floor(&mut self, floor: i16) {
        // A move between floors is made at stairs or a lift: where the
        // building's file says one is near, the walker is there.
        if let (Some(c), Some(at)) = (self.w.connectors, self.last) {
            if let Some(p) = c.nearest(at) {
                self.last = Some(p);
            }
        }
        self.on = Some(floor);
        let home = self.home_floor();
        let maps = if home == Some(floor) {
            Some(self.home)
        } else {
            self.w
                .storeys
                .and_then(|s| s.find(floor))
                .map(|w| Maps::of(&w))
        };
        let was = self.unmapped;
        match maps {
            Some(m) => {
                m.put(&mut self.w);
                self.unmapped = false;
                // The floor's own gains from the next reading on.
                if let (Some(f), Attitude::Mahony(c)) = (&mut self.ahrs, m.attitude) {
                    f.set_config(c);
                }
            }
            None if was => {
                // From a floor without a map to another: the steps go on.
                return;
            }
            None => {
                // The last floor's step model carries the walker.
                self.unmapped = true;
                self.reckoned = self.last.or(self.start).unwrap_or(self.w.output.mean);
            }
        }
        if home == Some(floor) && !was && self.last.is_none() {
            // Where the walk starts on the weights' own floor: as without floors.
            return;
        }
        self.layout = Layout::of(&self.w);
        self.filtering = false;
        self.particles = None;
        self.steps.clear();
        self.trial = 0;
    }

    /// Forgets the GRU's steps: its history, and a carried GRU's state
    /// (zero again, as at a trial's start).
    fn forget_steps(&mut self) {
        self.history.clear();
        self.windows = 0;
        self.deferred = None;
        self.work[self.layout.nodes..self.layout.base].fill(0.0);
    }

    /// Starts the window again (after a gap in the readings), keeping the
    /// attitude and the positions: the GRU goes on from its last estimate.
    pub fn restart_window(&mut self) {
        self.window.clear();
        self.cues.clear();
        self.filled = 0;
        self.block.clear();
        self.turns.clear();
    }

    /// The field calibrated and, for a device-frame alignment, aligned: what
    /// the attitude filter and the rotation to the world frame take.
    fn device_field(&self, mag: [f32; 3]) -> [f32; 3] {
        let mut mag = match &self.w.calibration {
            Some(c) => c.apply(mag),
            None => mag,
        };
        if let Some(a) = &self.w.alignment {
            if a.frame == crate::pipeline::alignment::Frame::Device {
                mag = a.map.apply(mag);
            }
        }
        mag
    }

    /// The magnitude of the field `mag` as the pipeline works with it:
    /// calibrated and aligned, so in the unit of the map's sensor. A
    /// world-frame alignment is applied with the attitude so far (this
    /// reading has not updated it). What [`crate::pipeline::health`] judges a
    /// reading's field by: a sensor in its own unit (Aalto's Trivisio) is
    /// in the map's unit only once aligned.
    pub fn field_norm(&self, mag: [f32; 3]) -> f32 {
        let device = self.device_field(mag);
        let world_aligned = matches!(&self.w.alignment,
            Some(a) if a.frame == crate::pipeline::alignment::Frame::World);
        let m = if world_aligned {
            self.world_field(self.attitude(), device)
        } else {
            device
        };
        crate::Projection::Xyz.apply(m)
    }

    /// The attitude so far, `[w, x, y, z]` (the identity for readings
    /// already in the world frame).
    fn attitude(&self) -> [f32; 4] {
        match &self.ahrs {
            Some(f) => {
                let q = f.orientation();
                [q.w, q.i, q.j, q.k]
            }
            None => [1.0, 0.0, 0.0, 0.0],
        }
    }

    /// The device-frame field `device` turned into the world frame by `q`,
    /// and a world-frame alignment applied.
    fn world_field(&self, q: [f32; 4], device: [f32; 3]) -> [f32; 3] {
        let world = rotate(crate::pipeline::attitude::quat(q), device);
        match &self.w.alignment {
            Some(a) if a.frame == crate::pipeline::alignment::Frame::World => a.map.apply(world),
            _ => world,
        }
    }

    /// Adds one reading; returns a fix when it ends a window.
    ///
    /// # Errors
    /// [`Error::NonFinite`] (the axis, 0-8 over acc, gyro, mag) for a NaN or
    /// infinite reading, which is dropped and restarts the window (the
    /// positions so far are kept). A transform's error (none is expected
    /// with checked weights) drops that window.
    pub fn push(&mut self, r: Reading) -> Result<Option<Fix>, Error> {
        let fix = self.push_reading(r)?;
        Ok(fix.map(|f| {
            let height_m = self.baro.height_m();
            let unmapped = self.unmapped;
            let floor = match (&mut self.floor, self.w.floors) {
                (Some(t), Some(floors)) => Some(match height_m {
                    Some(h) => t.update(&floors, h),
                    None => t.floor,
                }),
                _ => None,
            };
            let floor = self.spanned_floor(floor, height_m);
            let spanning = self.span_floor.is_some();
            if let Some(f) = floor.filter(|f| Some(*f) != self.on && !spanning) {
                // From the next reading on, the other floor's map.
                self.enter_floor(f);
            }
            Fix {
                height_m,
                floor,
                unmapped,
                ..f
            }
        }))
    }

    /// The floor of a fix while the belief spans floors: the one that
    /// holds most of it, until the barometer's tracker (which started on
    /// the weights' own floor) says the walker has changed floor. Then the
    /// floor the belief held is taken as the walk's first, the tracker
    /// starts again from it with the height so far, and the localiser
    /// moves to the floor that gives (one floor's maps from then on).
    /// `tracked` as it is otherwise.
    fn spanned_floor(&mut self, tracked: Option<i16>, height_m: Option<f32>) -> Option<i16> {
        let (Some(held), Some(f), Some(floors)) = (self.span_floor, tracked, self.w.floors) else {
            return tracked;
        };
        if Some(f) == self.home_floor() {
            return Some(held);
        }
        self.span_floor = None;
        self.span_floors.clear();
        self.span_maps.clear();
        let mut t = FloorTracker::new(&floors, held)?;
        let now = height_m.map_or(t.floor, |h| t.update(&floors, h));
        self.floor = Some(t);
        // From the next reading on, that floor's maps (the belief's floor's
        // own where the move is not one floor: the localiser starts again
        // about the last position either way).
        self.on = None;
        self.enter_floor(now);
        Some(now)
    }

    /// The floor the walk starts on, where the weights name the building's
    /// floors (the survey's floor until this is called); false, and
    /// nothing changed, for a floor they do not name.
    pub fn set_start_floor(&mut self, floor: i16) -> bool {
        // The floors are the building's, whichever floor's map runs.
        match floor_tracker(&self.w, Some(floor)) {
            Some(t) => {
                self.start_floor = Some(floor);
                self.floor = Some(t);
                self.enter_floor(floor);
                true
            }
            None => false,
        }
    }

    /// One pressure from the barometer, hPa, given before the reading it
    /// came with ([`crate::pipeline::baro`]); false (and counted) when it
    /// is refused.
    pub fn push_pressure(&mut self, hpa: f32) -> bool {
        self.baro.push(hpa)
    }

    /// The barometer's counts so far.
    pub fn barometer(&self) -> &Barometer {
        &self.baro
    }

    /// [`Locator::push`] before the barometer's height is added.
    fn push_reading(&mut self, r: Reading) -> Result<Option<Fix>, Error> {
        self.deferred_step();
        let index = self.index;
        self.index = self.index.wrapping_add(1);
        let all = [r.acc, r.gyro, r.mag];
        if let Some(k) = all.iter().flatten().position(|v| !v.is_finite()) {
            self.restart_window();
            return Err(Error::NonFinite(k));
        }
        let wl = self.w.features.window_len as u32;
        let step = self.w.features.step as u32;
        let k = self.filled;
        self.filled += 1;
        let dt = 1.0 / self.w.sample_rate_hz;
        let (q, world) = self.attitude_stage(&r, dt);
        // The cues cover the `step` readings that end at a window's end.
        if (k + step - wl % step) % step == 0 {
            self.cues.clear();
        }
        if self.unmapped {
            return Ok(self.reckon_push(r.acc, q, world, dt, index));
        }
        if let Some(fm) = self.w.floor_map {
            return Ok(self.floor_push(fm, r.acc, q, world, dt, index));
        }
        if let Some(m) = self.w.place_map {
            return Ok(self.place_push(m, r, q, world, dt, index));
        }
        self.cues.push(q, r.acc);
        self.window.push(world);
        self.path_take(world, q, r.gyro, dt);
        if k + 1 < wl || (k + 1 - wl) % step != 0 {
            return Ok(None);
        }
        let cues = self.cues.finish();
        let network = !matches!(self.w.head, Head::None);
        let position = if network {
            self.window_done(cues)?
        } else {
            self.last.or(self.start).unwrap_or(self.w.output.mean)
        };
        self.profile.filter = core::mem::take(&mut self.filter_ticks);
        let position = self.path_fix(network, position);
        self.last = Some(position);
        Ok(Some(Fix::at(index, position, false)))
    }

    /// The attitude stage of a reading: the calibrated field, the attitude
    /// filter's update, and the attitude with the field in the world frame.
    #[inline(always)]
    fn attitude_stage(&mut self, r: &Reading, dt: f32) -> ([f32; 4], [f32; 3]) {
        let mag = self.device_field(r.mag);
        if let Some(f) = &mut self.ahrs {
            f.update(r.gyro, r.acc, Some(mag), dt);
        }
        let q = self.attitude();
        (q, self.world_field(q, mag))
    }

    /// The path filter's stage of a reading (once its belief has started):
    /// the reading into the block, and a finished block into the belief.
    #[inline(always)]
    fn path_take(&mut self, world: [f32; 3], q: [f32; 4], gyro: [f32; 3], dt: f32) {
        let (true, Some(m)) = (self.filtering, self.w.path_map) else {
            return;
        };
        // The turn only where the map weighs it.
        let turn = match m.turn {
            Some(_) => crate::pipeline::pathfilter::turn_rate(q, gyro),
            None => 0.0,
        };
        if let Some(mut f) = self.block.push(world, turn, m.params.block) {
            if let Some(t) = m.turn {
                f.turn = self.turns.push(f.turn, t.blocks);
            }
            let t0 = self.tick();
            let dt = f32::from(m.params.block) * dt;
            let (kept, rest) = self.work.split_at_mut(self.layout.base);
            m.step(&mut kept[..self.layout.nodes], rest, &mut self.bias, f, dt);
            let t = t0.wrapping_sub(self.tick()) & TICK_MASK;
            self.filter_ticks = self.filter_ticks.wrapping_add(t);
        }
    }

    /// The path filter's stage at a window's end: the belief starts (at
    /// the first), the head's output (with a network) weighs it, and its
    /// estimate is the answer and the previous position of the next
    /// window. `position` as it is without a path map.
    #[inline(always)]
    fn path_fix(&mut self, network: bool, position: [f32; 2]) -> [f32; 2] {
        let Some(m) = self.w.path_map else {
            return position;
        };
        let t0 = self.tick();
        if !self.filtering {
            let at = self.last.or(self.start);
            m.start(&mut self.work[..self.layout.nodes], &mut self.bias, at);
            self.block.clear();
            self.turns.clear();
            self.filtering = true;
        }
        let belief = &mut self.work[..self.layout.nodes];
        if network {
            m.fix(belief, position);
        }
        let position = m.estimate(belief);
        self.profile.filter = self
            .profile
            .filter
            .wrapping_add(t0.wrapping_sub(self.tick()) & TICK_MASK);
        position
    }

    /// The end of a reading through a localiser without a network (the
    /// place filter's, the floor localiser's): its ticks since `t0` added
    /// to the filter's, and with a fix, the profile of its update and the
    /// position kept as the last.
    fn localiser_done(&mut self, t0: u32, fix: Option<Fix>) -> Option<Fix> {
        let t = t0.wrapping_sub(self.tick()) & TICK_MASK;
        self.filter_ticks = self.filter_ticks.wrapping_add(t);
        if let Some(f) = &fix {
            self.profile = Profile {
                filter: core::mem::take(&mut self.filter_ticks),
                ..Profile::default()
            };
            self.last = Some(f.position);
        }
        fix
    }

    /// One reading through the place filter: its blocks are taken in from
    /// the first window's end (where the belief starts, as the path
    /// filter's), and a fix comes at every window's end.
    fn place_push(
        &mut self,
        m: PlaceMap<'w>,
        r: Reading,
        q: [f32; 4],
        world: [f32; 3],
        dt: f32,
        index: u32,
    ) -> Option<Fix> {
        let k = self.filled - 1;
        let wl = self.w.features.window_len as u32;
        let step = self.w.features.step as u32;
        let t0 = self.tick();
        let recogniser = matches!(self.w.head, Head::Landmarks { .. });
        if recogniser {
            self.window.push(world);
        }
        let (kept, rest) = self.work.split_at_mut(self.layout.base);
        let belief = &mut kept[self.layout.places..self.layout.nodes];
        if self.filtering {
            self.progress.push(&m.params, r.acc, q, world, dt);
            let turn = crate::pipeline::pathfilter::turn_rate(q, r.gyro);
            if let Some(f) = self.block.push(world, turn, m.params.block) {
                let bdt = f32::from(m.params.block) * dt;
                m.take(
                    belief,
                    &mut rest[..self.layout.place_scratch],
                    &mut self.bias,
                    &mut self.off,
                    &mut self.progress,
                    &mut self.turns,
                    f,
                    bdt,
                );
            }
        }
        let fix = if k + 1 < wl || (k + 1 - wl) % step != 0 {
            None
        } else {
            if !self.filtering {
                m.start(
                    belief,
                    &mut self.bias,
                    &mut self.off,
                    self.last.or(self.start),
                );
                self.block.clear();
                self.turns.clear();
                self.progress.clear();
                self.filtering = true;
            }
            // The recogniser at the trial's first window and every
            // `recognise_every`-th after it.
            let t = self.windows;
            self.windows = t.wrapping_add(1);
            let every = u32::from(self.w.recognise_every.max(1));
            let seen = if recogniser && t % every == 0 {
                self.recognise(m)
            } else {
                Profile::default()
            };
            let (kept, rest) = self.work.split_at_mut(self.layout.base);
            let belief = &mut kept[self.layout.places..self.layout.nodes];
            let fix = Some(Fix::at(
                index,
                m.estimate(belief, &mut rest[..self.layout.place_scratch], &self.off),
                false,
            ));
            // The window's stages are counted as such, not as the filter's.
            let window = seen.transforms + seen.cnn + seen.head;
            self.filter_ticks = self.filter_ticks.wrapping_sub(window);
            let fix = self.localiser_done(t0, fix);
            self.profile = Profile {
                filter: self.profile.filter,
                ..seen
            };
            return fix;
        };
        self.localiser_done(t0, fix)
    }

    /// The place recogniser at a window's end: the window's images, the
    /// CNN and the landmark head's scores, one a region, which weigh the
    /// place filter's belief ([`PlaceMap::recognise`]; the scores are the
    /// regions' tempered log-likelihoods, the head's positions their
    /// centres). A window the network cannot compute weighs nothing.
    /// Returns the window's stages' ticks.
    fn recognise(&mut self, m: PlaceMap<'w>) -> Profile {
        if self.window_done([0.0; CUES]).is_err() {
            return Profile::default();
        }
        let seen = self.profile;
        if let Head::Landmarks { out, positions, .. } = &self.w.head {
            let l = (out.outputs as usize).min(self.values.len());
            let (kept, rest) = self.work.split_at_mut(self.layout.base);
            let belief = &mut kept[self.layout.places..self.layout.nodes];
            let positions = *positions;
            m.recognise_spread(
                belief,
                &mut rest[..self.layout.place_scratch],
                &self.values[..l],
                self.w.recognise_floor,
                self.w.recognise_sure,
                |r| [f32_at(positions, 2 * r), f32_at(positions, 2 * r + 1)],
            );
        }
        seen
    }

    /// One reading through the floor localiser: the particles start at the
    /// trial's first reading, move at every step, and give a fix every
    /// `step` readings.
    fn floor_push(
        &mut self,
        fm: FloorMap<'w>,
        acc: [f32; 3],
        q: [f32; 4],
        world: [f32; 3],
        dt: f32,
        index: u32,
    ) -> Option<Fix> {
        let t0 = self.tick();
        if self.particles.is_none() {
            self.span_floors.clear();
            self.span_maps.clear();
            self.span_floor = None;
            if self.last.or(self.start).is_none() && self.start_floor.is_none() {
                self.gather_span(fm);
            }
        }
        let (state, rest) = self.work.split_at_mut(self.layout.base);
        let spans = self.span_maps.len() > 1;
        let pf = match &mut self.particles {
            Some(pf) => pf,
            None => {
                let mut pf = ParticleFilter::new(&fm, self.seed);
                if spans {
                    pf.start_on(&self.span_maps, state);
                } else {
                    pf.start(&fm, state, self.last.or(self.start));
                }
                self.steps.clear();
                self.trial = 0;
                self.particles.insert(pf)
            }
        };
        if let Some(e) = self.steps.push(&fm.pdr, acc, q, world, dt) {
            let scratch = &mut rest[..self.layout.floor_scratch];
            if spans {
                pf.step_on(&self.span_maps, state, scratch, &e);
            } else {
                pf.step(&fm, state, scratch, &e);
            }
        }
        let fix = trial_due(&mut self.trial, self.w.features.step).then(|| {
            if spans {
                let (g, at) = pf.estimate_on(&self.span_maps, state);
                self.span_floor = self.span_floors.get(g).copied();
                Fix::at(index, at, false)
            } else {
                Fix::at(index, pf.estimate(&fm, state), false)
            }
        });
        self.localiser_done(t0, fix)
    }

    /// The floors a belief without a start spans: the weights' own floor
    /// (`fm`, its floor map) and every storey with a floor map, up to
    /// [`MAX_SPAN`] (the particles are the weights' own map's count, shared
    /// between the floors); none where the weights name no floors or no
    /// storey has one.
    fn gather_span(&mut self, fm: FloorMap<'w>) {
        let (Some(home), Some(storeys)) = (self.home_floor(), self.w.storeys) else {
            return;
        };
        if self.on != Some(home) {
            return;
        }
        let _ = self.span_floors.push(home);
        let _ = self.span_maps.push(fm);
        for w in storeys.iter().flatten() {
            let (Some(m), Some(f)) = (w.floor_map, w.site.and_then(|s| s.floor)) else {
                continue;
            };
            if self.span_maps.is_full() {
                break;
            }
            let _ = self.span_floors.push(f);
            let _ = self.span_maps.push(m);
        }
    }

    /// One reading on a floor without a map: the last floor's step model
    /// carries the position, step by step along each step's heading, and
    /// a fix comes every `step` readings.
    fn reckon_push(
        &mut self,
        acc: [f32; 3],
        q: [f32; 4],
        world: [f32; 3],
        dt: f32,
        index: u32,
    ) -> Option<Fix> {
        let t0 = self.tick();
        if let Some(p) = self.w.pdr() {
            if let Some(e) = self.steps.push(p, acc, q, world, dt) {
                // On stairs, a step goes a stair's going across.
                let length = match (self.w.climb, self.baro.climb_mps()) {
                    (Some(c), Some(rate)) => c.across(e.length, rate),
                    _ => e.length,
                };
                self.reckoned[0] += length * libm::sinf(e.heading);
                self.reckoned[1] += length * libm::cosf(e.heading);
            }
        }
        let fix = trial_due(&mut self.trial, self.w.features.step).then_some(Fix::at(
            index,
            self.reckoned,
            true,
        ));
        self.localiser_done(t0, fix)
    }

    /// The paper's GRU: this window into the history, then both layers from
    /// zero over the last `max_steps` windows (inlined into the window's
    /// frame, where its buffers share the stack with the transforms').
    #[inline(always)]
    fn rerun_gru(&mut self, cues: [f32; CUES], gru: &mut GruPair) -> [f32; 2] {
        let Head::Gru {
            max_steps,
            cues: n_cues,
            prev_q,
            layers,
            out: o,
        } = &self.w.head
        else {
            return self.last.or(self.start).unwrap_or(self.w.output.mean);
        };
        let (e, out) = (self.w.embedding.outputs as usize, self.w.output);
        let p = self.last.or(self.start).unwrap_or(out.mean);
        let mut step = Step {
            embedding: [0; MAX_EMBEDDING],
            prev: [0.0; 2 + CUES],
        };
        step.embedding[..e].copy_from_slice(&self.embedding[..e]);
        step.prev[..2].copy_from_slice(&out.standardised(p));
        step.prev[2..].copy_from_slice(&cues);
        self.history.write(step);
        let k = self.history.len().min(*max_steps as usize);
        let skip = self.history.len() - k;
        let nc = *n_cues as usize;
        let (h1n, h2n) = (layers[0].hidden_size(), layers[1].hidden_size());
        let mut h1 = [0.0f32; MAX_HIDDEN];
        let mut h2 = [0.0f32; MAX_HIDDEN];
        for st in self.history.oldest_ordered().skip(skip) {
            let mut pq = [0i8; 2 + CUES];
            for (c, v) in pq.iter_mut().zip(&st.prev[..2 + nc]) {
                *c = prev_q.quantize(*v);
            }
            let input = [
                Segment {
                    codes: &st.embedding[..e],
                    q: self.w.embedding_q,
                },
                Segment {
                    codes: &pq[..2 + nc],
                    q: *prev_q,
                },
            ];
            gru.step(layers, &input, &mut h1[..h1n], &mut h2[..h2n]);
        }
        let seg = gru.codes(&h2[..h2n]);
        quant::dense(o, &[seg], &mut self.values[..2]);
        out.position([self.values[0], self.values[1]])
    }

    /// The GRU that carries its state: one step (of the older instance of
    /// a pair; the younger's is put off to the next reading). Not inlined,
    /// so that its buffers are on the stack only while it runs.
    #[inline(never)]
    fn carried_gru(&mut self, cues: [f32; CUES], gru: &mut GruPair) -> [f32; 2] {
        let Head::GruCarried {
            restart,
            cues: n_cues,
            prev_q,
            layers,
            out: o,
        } = &self.w.head
        else {
            return self.last.or(self.start).unwrap_or(self.w.output.mean);
        };
        let (e, out) = (self.w.embedding.outputs as usize, self.w.output);
        let emb = Segment {
            codes: &self.embedding[..e],
            q: self.w.embedding_q,
        };
        let lay = self.layout;
        let carried = &mut self.work[lay.nodes..lay.base];
        let p = self.last.or(self.start).unwrap_or(out.mean);
        let nc = *n_cues as usize;
        let mut pq = [0i8; 2 + CUES];
        let prev = out.standardised(p);
        for (c, v) in pq.iter_mut().zip(prev.iter().chain(&cues[..nc])) {
            *c = prev_q.quantize(*v);
        }
        let input = [
            emb,
            Segment {
                codes: &pq[..2 + nc],
                q: *prev_q,
            },
        ];
        let t = self.windows;
        self.windows = self.windows.wrapping_add(1);
        let (h2, younger) = carried_step(layers, *restart, t, carried, &input, gru);
        if let Some(i) = younger {
            self.deferred = Some((i, pq));
        }
        let seg = gru.codes(&carried[h2]);
        quant::dense(o, &[seg], &mut self.values[..2]);
        out.position([self.values[0], self.values[1]])
    }

    /// The GRU pair's younger state takes the last window's step, if it was
    /// put off.
    #[inline(never)]
    fn deferred_step(&mut self) {
        let Some((instance, pq)) = self.deferred.take() else {
            return;
        };
        let Head::GruCarried {
            cues,
            prev_q,
            layers,
            ..
        } = &self.w.head
        else {
            return;
        };
        let e = self.w.embedding.outputs as usize;
        let input = [
            Segment {
                codes: &self.embedding[..e],
                q: self.w.embedding_q,
            },
            Segment {
                codes: &pq[..2 + *cues as usize],
                q: *prev_q,
            },
        ];
        let lay = self.layout;
        let state = &mut self.work[lay.nodes..lay.base];
        instance_step(layers, state, instance, &input, &mut GruPair::new());
    }

    /// The network's stages at a window's end: the window's images (the
    /// CNN over them) and levels, quantized, the embedding, the head.
    fn window_done(&mut self, cues: [f32; CUES]) -> Result<[f32; 2], Error> {
        let f = &self.w.features;
        let wl = f.window_len;
        let s = f.image_size;
        let clock = self.clock;
        let tick = || clock.map_or(0, |c| c());
        // The window's buffers, from the work area past the belief.
        let lay = self.layout;
        let (linear, mut b) = window::Buffers::of(&mut self.work[lay.base..], lay.window);
        let skip = self.window.len() - wl;
        for (d, m) in linear.iter_mut().zip(self.window.iter().skip(skip)) {
            *d = *m;
        }
        let t0 = tick();
        let window = &linear[..wl];
        let (flat_len, t_cnn) = match &self.w.images {
            Some(im) => window::images(f, im, window, &mut b, tick)?,
            None => (0, 0),
        };
        let t_cnn = t_cnn & TICK_MASK;
        let mut segments: heapless::Vec<Segment<'_>, 2> = heapless::Vec::new();
        if let Some(im) = &self.w.images {
            let _ = segments.push(Segment {
                codes: &b.act_b[..flat_len],
                q: im.conv[1].out,
            });
        }
        if let Some(l) = &self.w.levels {
            let n = LEVEL_COUNT * s;
            let codes = &mut self.levels_q[..n];
            window::levels(
                l,
                window,
                s,
                &mut b.scratch[..wl],
                &mut self.levels[..n],
                codes,
            )?;
            let _ = segments.push(Segment { codes, q: l.q });
        }
        let t1 = tick();
        let e = self.w.embedding.outputs as usize;
        quant::dense_relu_q(
            &self.w.embedding,
            &segments,
            self.w.embedding_q,
            &mut self.values,
            &mut self.embedding[..e],
        );
        // The window's buffers are done with (the heads may borrow the work
        // area again).
        drop(segments);
        let t2 = tick();
        let position = self.head_stage(cues);
        let t3 = tick();
        let d = |a: u32, b: u32| a.wrapping_sub(b) & TICK_MASK;
        self.profile = Profile {
            transforms: d(t0, t1).wrapping_sub(t_cnn),
            cnn: t_cnn + d(t1, t2),
            head: d(t2, t3),
            filter: 0,
        };
        Ok(position)
    }

    /// The head's stage: the position from the window's embedding (and,
    /// for the GRU, the history and the cues).
    #[inline(always)]
    fn head_stage(&mut self, cues: [f32; CUES]) -> [f32; 2] {
        let e = self.w.embedding.outputs as usize;
        let emb = Segment {
            codes: &self.embedding[..e],
            q: self.w.embedding_q,
        };
        let out = &self.w.output;
        match &self.w.head {
            Head::Fc {
                hidden,
                hidden_q,
                out: o,
            } => {
                let h = hidden.outputs as usize;
                quant::dense_relu_q(
                    hidden,
                    &[emb],
                    *hidden_q,
                    &mut self.values,
                    &mut self.hidden_q[..h],
                );
                fc_scores(o, &self.hidden_q[..h], *hidden_q, &mut self.values[..2]);
                out.position([self.values[0], self.values[1]])
            }
            Head::Landmarks {
                hidden,
                hidden_q,
                out: o,
                positions,
            } => {
                let h = hidden.outputs as usize;
                quant::dense_relu_q(
                    hidden,
                    &[emb],
                    *hidden_q,
                    &mut self.values,
                    &mut self.hidden_q[..h],
                );
                let l = o.outputs as usize;
                fc_scores(o, &self.hidden_q[..h], *hidden_q, &mut self.values[..l]);
                let mut best = 0;
                for (i, v) in self.values[..l].iter().enumerate() {
                    if *v > self.values[best] {
                        best = i;
                    }
                }
                [f32_at(positions, 2 * best), f32_at(positions, 2 * best + 1)]
            }
            Head::Gru { .. } => self.rerun_gru(cues, &mut GruPair::new()),
            Head::GruCarried { .. } => self.carried_gru(cues, &mut GruPair::new()),
            // Not called without a network; the last position stands.
            Head::None => self.last.or(self.start).unwrap_or(out.mean),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::weights::tests::{owned, weights};
    use crate::nn::quant::QParams;

    fn reading(k: usize) -> Reading {
        let a = k as f32 * 0.05;
        Reading {
            acc: [0.1 * libm::sinf(a), 0.0, 9.8],
            gyro: [0.0, 0.0, 0.05],
            mag: [
                20.0 + 5.0 * libm::sinf(a),
                -3.0 * libm::cosf(0.7 * a),
                -40.0,
            ],
        }
    }

    #[test]
    fn a_fix_per_step_once_the_window_is_full() {
        let o = owned();
        let mut loc: Locator<'_, 64, 256, 320, 512, { work_words(64, 256, 320, 512) }> =
            Locator::new(weights(&o)).unwrap();
        let mut fixes = std::vec::Vec::new();
        for k in 0..100 {
            if let Some(f) = loc.push(reading(k)).unwrap() {
                assert!(f.position.iter().all(|v| v.is_finite()));
                fixes.push(f.index);
            }
        }
        // window 40, step 10: readings 39, 49, ..., 99 end windows.
        assert_eq!(fixes, [39, 49, 59, 69, 79, 89, 99]);
        // The same readings give the same positions (no hidden state left
        // behind by set_start).
        let mut again: Locator<'_, 64, 256, 320, 512, { work_words(64, 256, 320, 512) }> =
            Locator::new(weights(&o)).unwrap();
        let mut first = None;
        for k in 0..40 {
            if let Some(f) = again.push(reading(k)).unwrap() {
                first = Some(f.position);
            }
        }
        let mut loc2: Locator<'_, 64, 256, 320, 512, { work_words(64, 256, 320, 512) }> =
            Locator::new(weights(&o)).unwrap();
        let mut p = None;
        for k in 0..40 {
            p = loc2.push(reading(k)).unwrap().map(|f| f.position).or(p);
        }
        assert_eq!(first, p);
    }

    /// The test weights with the GRU re-run over `max_steps` windows, and
    /// the same layers carrying their state.
    fn gru_pair(o: &crate::format::weights::tests::Owned, max_steps: u16) -> [Weights<'_>; 2] {
        let mut rerun = weights(o);
        if let Head::Gru { max_steps: m, .. } = &mut rerun.head {
            *m = max_steps;
        }
        let mut carried = rerun.clone();
        carried.head = rerun.head.carried(0).unwrap();
        carried.version = carried.layout_version();
        [rerun, carried]
    }

    type Small<'w> = Locator<'w, 64, 256, 320, 512, { work_words(64, 256, 320, 512) }>;

    fn positions(
        loc: &mut Small<'_>,
        readings: core::ops::Range<usize>,
    ) -> std::vec::Vec<[u32; 2]> {
        readings
            .filter_map(|k| loc.push(reading(k)).unwrap())
            .map(|f| f.position.map(f32::to_bits))
            .collect()
    }

    #[test]
    fn the_carried_gru_is_the_rerun_gru_until_the_history_is_full() {
        // From a zero state both run the same steps on the same inputs for
        // the first `max_steps` windows; then the re-run GRU drops its
        // oldest window and the carried one does not.
        let o = owned();
        let [rerun, carried] = gru_pair(&o, MAX_STEPS as u16);
        let mut a = Small::new(rerun).unwrap();
        let mut b = Small::new(carried).unwrap();
        // window 40, step 10: fix k ends at reading 39 + 10 k.
        let n = 39 + 10 * MAX_STEPS;
        let (pa, pb) = (positions(&mut a, 0..n), positions(&mut b, 0..n));
        assert_eq!(pa.len(), MAX_STEPS);
        assert_eq!(pa, pb);
        let (qa, qb) = (positions(&mut a, n..n + 30), positions(&mut b, n..n + 30));
        assert_eq!(qa.len(), 3);
        assert_ne!(qa, qb, "the carried state reaches past max_steps");
        // A reset starts the state from zero again: a new locator's
        // positions.
        b.reset();
        let mut fresh = Small::new(gru_pair(&o, MAX_STEPS as u16)[1].clone()).unwrap();
        assert_eq!(positions(&mut b, 0..n), positions(&mut fresh, 0..n));
    }

    #[test]
    fn the_gru_pair_gives_the_rerun_gru_over_the_older_states_windows() {
        // Fixed inputs (no feedback): at every window the pair's output
        // state is, bit for bit, the two layers run from zero over the last
        // `pair_age` windows.
        let o = owned();
        let w = weights(&o);
        let Head::Gru { layers, .. } = w.head else {
            panic!("the test weights have a GRU")
        };
        let inputs = layers[0].input.inputs as usize;
        let (h1n, h2n) = (layers[0].hidden_size(), layers[1].hidden_size());
        let mut seed = 0x2468_ace1u32;
        let codes: std::vec::Vec<std::vec::Vec<i8>> = (0..60)
            .map(|_| {
                (0..inputs)
                    .map(|_| {
                        seed ^= seed << 13;
                        seed ^= seed >> 17;
                        seed ^= seed << 5;
                        seed as i8
                    })
                    .collect()
            })
            .collect();
        let seg = |t: usize| {
            [Segment {
                codes: &codes[t],
                q: QParams::UNIT,
            }]
        };
        for restart in [2u16, 5, 8] {
            let mut state = std::vec![0.0f32; 2 * (h1n + h2n)];
            let mut gru = GruPair::new();
            let mut deferred: Option<(usize, usize)> = None;
            for t in 0..codes.len() {
                // The younger state's step, put off to the reading after the
                // window, lands before this window's.
                if let Some((i, k)) = deferred.take() {
                    instance_step(&layers, &mut state, i, &seg(k), &mut gru);
                }
                let (at, younger) =
                    carried_step(&layers, restart, t as u32, &mut state, &seg(t), &mut gru);
                deferred = younger.map(|i| (i, t));
                let age = pair_age(t as u32, restart).unwrap() as usize;
                assert!(
                    age > usize::from(restart) / 2 || age == t + 1,
                    "t {t}: age {age}"
                );
                assert!(age <= usize::from(restart));
                let (mut h1, mut h2) = ([0.0f32; MAX_HIDDEN], [0.0f32; MAX_HIDDEN]);
                let mut again = GruPair::new();
                for k in t + 1 - age..=t {
                    again.step(&layers, &seg(k), &mut h1[..h1n], &mut h2[..h2n]);
                }
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<std::vec::Vec<_>>();
                assert_eq!(
                    bits(&state[at]),
                    bits(&h2[..h2n]),
                    "restart {restart}, window {t}"
                );
            }
        }
        assert_eq!(pair_age(7, 0), None);
    }

    /// Weights with no network and a floor map (the 10 m x 10 m test floor).
    fn floor_weights<'a>(
        o: &'a crate::format::weights::tests::Owned,
        b: &'a crate::pipeline::floormap::tests::Bytes,
    ) -> Weights<'a> {
        let mut w = weights(o);
        w.images = None;
        w.levels = None;
        w.embedding = quant::Matrix::EMPTY;
        w.head = Head::None;
        w.floor_map = Some(crate::pipeline::floormap::tests::map(b));
        w
    }

    #[test]
    fn the_floor_localiser_answers_from_the_first_step_with_or_without_a_start() {
        let o = owned();
        let b = crate::pipeline::floormap::tests::bytes();
        let w = floor_weights(&o, &b);
        w.check().unwrap();
        let mut loc: std::boxed::Box<HostLocator<'_>> =
            std::boxed::Box::new(Locator::new(w.clone()).unwrap());
        loc.set_start([2.0, 2.0]);
        // A walk north at two steps a second: a bounce of 3 m/s^2.
        let walk = |k: usize| {
            let t = k as f32 / 50.0;
            Reading {
                acc: [
                    0.0,
                    0.0,
                    9.8 + 3.0 * libm::sinf(2.0 * core::f32::consts::PI * 2.0 * t),
                ],
                gyro: [0.0; 3],
                mag: [0.0, 20.0, -40.0],
            }
        };
        let fixes: std::vec::Vec<Fix> = (0..400)
            .filter_map(|k| loc.push(walk(k)).unwrap())
            .collect();
        // A fix every `step` readings from the first, not after a window.
        let step = w.features.step;
        assert_eq!(fixes.len(), 400 / step);
        assert_eq!(fixes[0].index as usize, step - 1);
        let last = fixes.last().unwrap().position;
        assert!(last.iter().all(|v| v.is_finite()), "{last:?}");
        // Same readings, same fixes (the filter's draws are seeded).
        loc.set_start([2.0, 2.0]);
        loc.reset();
        let again: std::vec::Vec<Fix> = (0..400)
            .filter_map(|k| loc.push(walk(k)).unwrap())
            .collect();
        assert_eq!(
            fixes
                .iter()
                .map(|f| f.position)
                .collect::<std::vec::Vec<_>>(),
            again
                .iter()
                .map(|f| f.position)
                .collect::<std::vec::Vec<_>>()
        );
        // Without a start the particles begin everywhere one can walk.
        loc.clear_start();
        let nowhere: std::vec::Vec<Fix> =
            (0..50).filter_map(|k| loc.push(walk(k)).unwrap()).collect();
        assert_eq!(nowhere.len(), 50 / step);
        assert_ne!(nowhere[0].position, fixes[0].position);
    }

    #[test]
    fn a_network_beside_a_floor_map_is_refused() {
        let o = owned();
        let b = crate::pipeline::floormap::tests::bytes();
        let mut w = weights(&o);
        w.floor_map = Some(crate::pipeline::floormap::tests::map(&b));
        assert_eq!(w.check(), Err(WeightError::BadValue("floor_map")));
        let mut none = floor_weights(&o, &b);
        none.floor_map = None;
        assert_eq!(none.check(), Err(WeightError::BadValue("head")));
    }

    #[test]
    fn a_bad_reading_restarts_the_window() {
        let o = owned();
        let mut loc: Locator<'_, 64, 256, 320, 512, { work_words(64, 256, 320, 512) }> =
            Locator::new(weights(&o)).unwrap();
        for k in 0..30 {
            assert_eq!(loc.push(reading(k)), Ok(None));
        }
        let mut bad = reading(30);
        bad.mag[1] = f32::NAN;
        assert_eq!(loc.push(bad), Err(Error::NonFinite(7)));
        let mut ends = std::vec::Vec::new();
        for k in 31..120 {
            if let Some(f) = loc.push(reading(k)).unwrap() {
                ends.push(f.index);
            }
        }
        // 40 good readings after the bad one (index 30) end the first window.
        assert_eq!(ends[0], 70);
    }

    #[test]
    fn weights_larger_than_the_build_are_refused() {
        let o = owned();
        let r =
            Locator::<'_, 32, 256, 320, 512, { work_words(32, 256, 320, 512) }>::new(weights(&o));
        assert!(matches!(
            r.err(),
            Some(WeightError::TooLarge {
                what: "window",
                needed: 40,
                capacity: 32
            })
        ));
        let r =
            Locator::<'_, 64, 256, 320, 100, { work_words(64, 256, 320, 100) }>::new(weights(&o));
        assert!(matches!(
            r.err(),
            Some(WeightError::TooLarge {
                what: "conv[0] output",
                ..
            })
        ));
    }
}
