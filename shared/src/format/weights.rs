//! The weight file: a quantized network and everything the board needs to
//! run it (feature spec, attitude, normalisation, output frame). The byte
//! layout is specified in `docs/weight-format.md`.
//!
//! A weight file is `MAGIC | postcard(Weights) | CRC-32`, with the CRC over
//! every byte before it. Decoding borrows: every weight, bias and scale is a
//! slice of the input buffer (the flash image on the board), so nothing is
//! copied into RAM; multi-byte values are little-endian bytes read in place
//! ([`crate::nn::quant::f32_at`]), so the slices need no alignment.

use serde::{Deserialize, Serialize};

use crate::format::trace::Geodetic;
use crate::nn::quant::{Conv, GruLayer, Matrix, QParams};
pub use crate::pipeline::alignment::{Aligned, Alignment};
use crate::pipeline::attitude::MahonyConfig;
use crate::pipeline::calibration::Calibration;
use crate::pipeline::pathfilter::Turn;
use crate::transforms::levels::LevelNorm;
use crate::FeatureSpec;

/// The first 8 bytes of every weight file.
pub const MAGIC: [u8; 8] = *b"MAGLOCWT";
/// The newest layout version this code reads and writes. A file is written
/// at the oldest version that holds it ([`Weights::layout_version`]): 13
/// for a building's file with steps on stairs
/// ([`crate::pipeline::baro::Climb`]) or its other floors' maps
/// ([`Storeys`]), both stored after the floors, or a floor map with packed
/// grids ([`crate::pipeline::floormap::Packed`], stored after them), 12
/// for a file that names its building's floors
/// ([`crate::pipeline::baro::Floors`], stored after the facing values), 11
/// for a step model that turns a step's heading round when the gait says
/// the device faces back ([`crate::pipeline::pdr::PdrParams::facing_gain`]
/// and `facing_mid`, two `f32` stored after `off_rel`), 10
/// for a place map whose off-map state weighs a share of the mean state's
/// likelihood ([`crate::pipeline::placefilter::PlaceParams::off_rel`], an
/// `f32` stored after `state_at`), 9 for
/// a place map whose states put the walker elsewhere than halfway to the
/// next place ([`crate::pipeline::placefilter::PlaceParams::state_at`], an
/// `f32` stored after the tilt limit), 8 for
/// a step model that refuses handling
/// ([`crate::pipeline::pdr::PdrParams::max_tilt_rate`], an `f32` stored
/// after the place map), 7 for
/// a place filter's map ([`crate::pipeline::placefilter::PlaceMap`],
/// stored after the site), 6 for a file that says which site it is for ([`Site`], stored after the
/// turns), 5 for a path map with turns
/// ([`crate::pipeline::pathfilter::Turn`], stored after the rest), 4 for a
/// GRU that carries its state ([`Head::GruCarried`]), 3 otherwise, so that
/// a build that reads an older version names a file it cannot run by its
/// version.
pub const VERSION: u16 = 15;
/// The oldest layout version this code reads (version 2 has no
/// `floor_map`; it is read as a file without one).
pub const OLDEST_VERSION: u16 = 2;

/// How the device's readings are brought into the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Attitude {
    /// The readings already are in the world frame (a robot's fixed mount).
    World,
    /// The shared Mahony filter on the accelerometer, gyroscope and field.
    Mahony(MahonyConfig),
}

/// The images' part of the encoder.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Images<'a> {
    /// Quantization of the feature spec's images.
    pub input: QParams,
    /// Two 3 x 3 convolutions, each followed by ReLU and 2 x 2 max pooling.
    #[serde(borrow)]
    pub conv: [Conv<'a>; 2],
}

/// The level channels' standardisation and quantization.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Levels {
    /// Training-set mean and deviation of each projection.
    pub norm: LevelNorm,
    /// Quantization of the standardised values.
    pub q: QParams,
}

/// What follows the window's embedding.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Head<'a> {
    /// CNN+FC regression: dense + ReLU, then dense to the standardised
    /// position.
    Fc {
        /// `[E][E]`.
        #[serde(borrow)]
        hidden: Matrix<'a>,
        /// Quantization of the hidden layer's output.
        hidden_q: QParams,
        /// `[2][E]`.
        #[serde(borrow)]
        out: Matrix<'a>,
    },
    /// CNN+FC classification of the nearest landmark (the AMID baseline).
    Landmarks {
        /// `[E][E]`.
        #[serde(borrow)]
        hidden: Matrix<'a>,
        /// Quantization of the hidden layer's output.
        hidden_q: QParams,
        /// `[L][E]`: one score per landmark.
        #[serde(borrow)]
        out: Matrix<'a>,
        /// `L` positions `[x, y]` in metres, little-endian `f32` pairs.
        #[serde(borrow)]
        positions: &'a [u8],
    },
    /// CNN+GRU regression: each step's input is the window's embedding, the
    /// previous position (standardised) and the motion cues; two GRU layers
    /// run over the last `max_steps` steps from a zero state; a dense layer
    /// maps the last hidden state to the standardised position.
    Gru {
        /// The longest input sequence.
        max_steps: u16,
        /// Motion cues per step (0 or [`crate::pipeline::motion::CUES`]).
        cues: u8,
        /// Quantization of the previous position and the cues.
        prev_q: QParams,
        /// The two layers; the first's inputs are `E + 2 + cues`.
        #[serde(borrow)]
        layers: [GruLayer<'a>; 2],
        /// `[2][H]`.
        #[serde(borrow)]
        out: Matrix<'a>,
    },
    /// No network (version 3): the localiser alone (a path filter or a floor
    /// map) gives the positions; the embedding is empty and there are
    /// neither images nor levels.
    None,
    /// CNN+GRU regression that carries its state (version 4): at each
    /// window the two GRU layers take one step, the window's embedding, the
    /// previous position (standardised) and the motion cues, from the
    /// hidden states the previous window left (zero at a trial's start);
    /// a dense layer maps the second layer's state to the standardised
    /// position. With `restart = 0`, one state for the whole trial (a GRU
    /// trained that way, `model.carry`): one step an update, where
    /// [`Head::Gru`] re-runs `max_steps`. With `restart = R` (at least 2),
    /// two states restarted from zero in turn, every `R` windows and `R / 2`
    /// apart, the older one's output
    /// ([`crate::pipeline::locator::pair_age`]): at each window exactly the
    /// re-run GRU over the older one's `R / 2 + 1` to `R` windows, for two
    /// steps an update (a GRU trained as the paper's).
    GruCarried {
        /// Windows between a state's restarts; 0: never.
        restart: u16,
        /// Motion cues per step (0 or [`crate::pipeline::motion::CUES`]).
        cues: u8,
        /// Quantization of the previous position and the cues.
        prev_q: QParams,
        /// The two layers; the first's inputs are `E + 2 + cues`.
        #[serde(borrow)]
        layers: [GruLayer<'a>; 2],
        /// `[2][H]`.
        #[serde(borrow)]
        out: Matrix<'a>,
    },
}

impl<'a> Head<'a> {
    /// The re-run GRU's layers as a GRU that carries its state, restarted
    /// every `restart` windows (0: never): with `restart` at least 2 the
    /// same network deployed as a pair ([`Head::GruCarried`]); None for any
    /// other head.
    pub fn carried(&self, restart: u16) -> Option<Head<'a>> {
        match *self {
            Head::Gru {
                cues,
                prev_q,
                layers,
                out,
                ..
            } => Some(Head::GruCarried {
                restart,
                cues,
                prev_q,
                layers,
                out,
            }),
            _ => None,
        }
    }

    /// The GRU's parts, for either GRU head: `(cues, prev_q, layers, out)`.
    pub fn gru_parts(&self) -> Option<(u8, QParams, &[GruLayer<'_>; 2], &Matrix<'_>)> {
        match self {
            Head::Gru {
                cues,
                prev_q,
                layers,
                out,
                ..
            }
            | Head::GruCarried {
                cues,
                prev_q,
                layers,
                out,
                ..
            } => Some((*cues, *prev_q, layers, out)),
            _ => None,
        }
    }
}

/// The model's output frame: `position = mean + scale * output`, metres in
/// the training traces' local east-north frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Output {
    /// Mean of the training positions.
    pub mean: [f32; 2],
    /// Scale of the positions.
    pub scale: f32,
}

impl Output {
    /// The position `p`, metres, standardised as the model's inputs and
    /// outputs are ([`Output::position`] undoes it).
    pub fn standardised(&self, p: [f32; 2]) -> [f32; 2] {
        [
            (p[0] - self.mean[0]) / self.scale,
            (p[1] - self.mean[1]) / self.scale,
        ]
    }

    /// The position, metres, of the model's standardised output `v`.
    pub fn position(&self, v: [f32; 2]) -> [f32; 2] {
        [
            v[0] * self.scale + self.mean[0],
            v[1] * self.scale + self.mean[1],
        ]
    }
}

/// A decoded weight file; every slice borrows from the file's bytes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Weights<'a> {
    /// Layout version ([`VERSION`]); first, so that a reader can name an
    /// unknown one.
    pub version: u16,
    /// The model's name (its training config's).
    #[serde(borrow)]
    pub name: &'a str,
    /// Samples per second the model expects.
    pub sample_rate_hz: f32,
    /// Windows and images.
    pub features: FeatureSpec,
    /// How readings reach the world frame.
    pub attitude: Attitude,
    /// Magnetometer calibration applied before the attitude.
    pub calibration: Option<Calibration>,
    /// Map onto the training sensor.
    #[serde(borrow)]
    pub alignment: Option<Aligned<'a>>,
    /// The images' encoder (None: the model uses levels only).
    #[serde(borrow)]
    pub images: Option<Images<'a>>,
    /// The level channels (None: images only).
    pub levels: Option<Levels>,
    /// The embedding: dense + ReLU over the flattened image features, then
    /// the levels.
    #[serde(borrow)]
    pub embedding: Matrix<'a>,
    /// Quantization of the embedding.
    pub embedding_q: QParams,
    /// The head.
    #[serde(borrow)]
    pub head: Head<'a>,
    /// Output frame.
    pub output: Output,
    /// Geodetic origin of the local frame.
    pub origin: Option<Geodetic>,
    /// Default start position for the GRU, metres.
    pub start: Option<[f32; 2]>,
    /// The path filter's map (the training walks' places), fused with the
    /// head's output at every window (version 2).
    #[serde(borrow)]
    pub path_map: Option<crate::pipeline::pathfilter::PathMap<'a>>,
    /// The floor localiser's map (version 3): steps, walls and the field
    /// over the floor, a particle filter. At most one of `path_map` and
    /// `floor_map`.
    #[serde(borrow)]
    pub floor_map: Option<crate::pipeline::floormap::FloorMap<'a>>,
    /// The self-test the board runs before it uses these weights.
    pub self_test: Option<SelfTest>,
    /// What the file is for (version 6): the survey's source and floor and
    /// the map's area, so that a trace from elsewhere is named before it
    /// runs. Stored after the turns, so that a file without it keeps the
    /// layout of versions 3 to 5.
    #[serde(skip)]
    pub site: Option<Site<'a>>,
    /// The place filter's map (version 7): the survey as places walkable
    /// both ways, with steps and an off-map state. Stored after the site;
    /// at most one of `path_map`, `floor_map` and `place_map`, and no
    /// network with it.
    #[serde(skip)]
    pub place_map: Option<crate::pipeline::placefilter::PlaceMap<'a>>,
    /// The building's floors (version 12): each floor's number and level,
    /// so that the barometer's height says which floor the walker is on
    /// ([`crate::pipeline::baro::FloorTracker`]); the file's own floor, its
    /// site's, among them. Stored after the facing values.
    #[serde(skip)]
    pub floors: Option<crate::pipeline::baro::Floors<'a>>,
    /// The building's other floors' maps (version 13): each a weight file
    /// of its own for one floor, in this file's frame and with its
    /// features, which the locator moves to when the barometer says the
    /// walker is on that floor ([`crate::pipeline::locator::Locator`]).
    /// Stored after the climb.
    #[serde(skip)]
    pub storeys: Option<Storeys<'a>>,
    /// Steps on stairs (version 13): how the barometer's climb rate says a
    /// step is on stairs, for dead reckoning on a floor without a map.
    /// Stored after the floors; only with them.
    #[serde(skip)]
    pub climb: Option<crate::pipeline::baro::Climb>,
    /// Where the building's floors connect (version 14): stairs, lifts,
    /// escalators, in this file's frame; the locator starts again at the
    /// one nearest the walker when the barometer says another floor.
    /// Stored after the packed grids; only with the floors.
    #[serde(skip)]
    pub connectors: Option<Connectors<'a>>,
    /// How often a place recogniser weighs the place filter (version 15):
    /// at every `recognise_every`-th window's end (1: every window), the
    /// window's images, the CNN and the landmark head's scores, one a
    /// region ([`crate::pipeline::placefilter::PlaceMap::recognise`]); 0
    /// without a recogniser (a place map beside a landmark head needs 1 to
    /// [`MAX_RECOGNISE_EVERY`]). Stored after the connectors.
    #[serde(skip)]
    pub recognise_every: u16,
    /// The floor of the place recogniser's likelihood (version 15, stored
    /// after `recognise_every`): the chance that it is wrong and says
    /// nothing ([`crate::pipeline::placefilter::PlaceMap::recognise`]); 0
    /// without a recogniser, else
    /// [`crate::pipeline::placefilter::MIN_RECOGNISE_FLOOR`] to 1.
    #[serde(skip)]
    pub recognise_floor: f32,
    /// The share of the place filter's belief within its mode radius at
    /// or above which the recogniser is not weighed (version 15, after
    /// `recognise_floor`; [`crate::pipeline::placefilter::PlaceMap::recognise_spread`]):
    /// 1 always weighs it; 0 without a recogniser, else above 0 to 1.
    #[serde(skip)]
    pub recognise_sure: f32,
}

/// The most windows a place recogniser may skip between two looks.
pub const MAX_RECOGNISE_EVERY: u16 = 60;

/// The most connectors a building's file holds.
pub const MAX_CONNECTORS: usize = 64;

/// How far from the walker's last position a connector is taken as the
/// one the walker changed floor at, metres (a belief a few metres off
/// still finds the stairs it took; beyond this, the last position is
/// kept).
pub const CONNECTOR_REACH_M: f32 = 10.0;

/// Where a building's floors connect (version 14): points of 8 bytes, `x`
/// then `y` (metres, `f32` little-endian), read in place.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Connectors<'a> {
    /// The points' bytes.
    #[serde(borrow)]
    pub records: &'a [u8],
}

impl Connectors<'_> {
    /// Points held.
    pub fn len(&self) -> usize {
        self.records.len() / 8
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.records.len() < 8
    }

    /// Point `k`.
    pub fn get(&self, k: usize) -> Option<[f32; 2]> {
        let r = self.records.get(8 * k..8 * k + 8)?;
        Some([
            f32::from_le_bytes([r[0], r[1], r[2], r[3]]),
            f32::from_le_bytes([r[4], r[5], r[6], r[7]]),
        ])
    }

    /// Whether the bytes are 1 to [`MAX_CONNECTORS`] whole points, each
    /// finite and within the frame's 1,000 km.
    pub fn is_valid(&self) -> bool {
        let n = self.len();
        self.records.len() % 8 == 0
            && (1..=MAX_CONNECTORS).contains(&n)
            && (0..n).all(|k| {
                self.get(k)
                    .is_some_and(|p| p.iter().all(|v| v.is_finite() && v.abs() <= 1.0e6))
            })
    }

    /// The point nearest `at` within [`CONNECTOR_REACH_M`], if any.
    pub fn nearest(&self, at: [f32; 2]) -> Option<[f32; 2]> {
        let mut best: Option<([f32; 2], f32)> = None;
        for k in 0..self.len() {
            let Some(p) = self.get(k) else { continue };
            let d2 = (p[0] - at[0]) * (p[0] - at[0]) + (p[1] - at[1]) * (p[1] - at[1]);
            if d2 <= CONNECTOR_REACH_M * CONNECTOR_REACH_M && best.is_none_or(|(_, b)| d2 < b) {
                best = Some((p, d2));
            }
        }
        best.map(|(p, _)| p)
    }

    /// The bytes of `points`.
    #[cfg(feature = "std")]
    pub fn encode(points: &[[f32; 2]]) -> std::vec::Vec<u8> {
        points
            .iter()
            .flat_map(|p| p[0].to_le_bytes().into_iter().chain(p[1].to_le_bytes()))
            .collect()
    }
}

/// A building's other floors (version 13): weight files, one a floor,
/// each `u32` length (little-endian) then the file, one after another.
/// Each is a whole weight file (magic, version, CRC) that names its floor
/// ([`Site::floor`]) and holds a map (a place map or a floor map) and no
/// network and no storeys of its own; it shares the enclosing file's
/// sample rate, features, origin and kind of attitude filter (checked);
/// its attitude filter's gains apply on its floor (each floor's survey
/// chooses its own: a floor's steel pulls the compass more or less), and
/// its calibration and alignment are not used (the enclosing file's apply
/// on every floor; `magloc export` writes them the same), so that the
/// pipeline's attitude, steps and field go on when the walker changes
/// floor and only the map and the gains are another. The enclosing file
/// holds no network either.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Storeys<'a> {
    /// The files, each after its length.
    #[serde(borrow)]
    pub files: &'a [u8],
}

impl<'a> Storeys<'a> {
    /// Each floor's file's bytes in turn, as stored (each after its
    /// length); a length that runs past the end ends the walk with
    /// `Shape("storeys")` in its place.
    pub fn raw(&self) -> impl Iterator<Item = Result<&'a [u8], WeightError>> + 'a {
        let mut rest = self.files;
        core::iter::from_fn(move || {
            if rest.is_empty() {
                return None;
            }
            let Some((len, tail)) = rest.split_first_chunk::<4>() else {
                rest = &[];
                return Some(Err(WeightError::Shape("storeys")));
            };
            let n = u32::from_le_bytes(*len) as usize;
            if n > tail.len() {
                rest = &[];
                return Some(Err(WeightError::Shape("storeys")));
            }
            let (file, tail) = tail.split_at(n);
            rest = tail;
            Some(Ok(file))
        })
    }

    /// Each floor's weights in turn, decoded and checked
    /// ([`Weights::from_bytes`]).
    pub fn iter(&self) -> impl Iterator<Item = Result<Weights<'a>, WeightError>> + 'a {
        self.raw().map(|f| f.and_then(Weights::from_bytes))
    }

    /// Floors held.
    pub fn len(&self) -> usize {
        self.raw().count()
    }

    /// Whether it holds none.
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }

    /// Floor `floor`'s weights, where it holds them (the files were
    /// checked with the enclosing file: [`Weights::check`]).
    pub fn find(&self, floor: i16) -> Option<Weights<'a>> {
        self.iter()
            .filter_map(Result::ok)
            .find(|w| w.site.and_then(|s| s.floor) == Some(floor))
    }

    /// The bytes of `files` laid out as storeys: each file after its
    /// length.
    #[cfg(feature = "std")]
    pub fn encode(files: &[std::vec::Vec<u8>]) -> std::vec::Vec<u8> {
        let mut out = std::vec::Vec::new();
        for f in files {
            out.extend_from_slice(&(f.len() as u32).to_le_bytes());
            out.extend_from_slice(f);
        }
        out
    }
}

/// Where a weight file's map was surveyed (version 6): what the host checks
/// a trace against before it runs one (`magloc predict`, `eval`, `qemu`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Site<'a> {
    /// The survey traces' `source` (their header's: `ipin2023-track3`,
    /// `ilc2020`, `aalto-solin2018`, `magloc-sim`, a board's recorder).
    #[serde(borrow)]
    pub source: &'a str,
    /// The survey's floor, where its traces name one.
    pub floor: Option<i16>,
    /// The surveyed area, `[min x, min y, max x, max y]` in metres of the
    /// file's frame (`origin`): the survey's ground truth's bounding box.
    pub area: [f32; 4],
}

impl Site<'_> {
    /// Whether the fields are in range: a finite area whose minima are
    /// not above its maxima, within [`crate::limits::POSITION_M`].
    pub fn is_valid(&self) -> bool {
        let [x0, y0, x1, y1] = self.area;
        self.area
            .iter()
            .all(|v| crate::limits::POSITION_M.contains(*v as f64))
            && x0 <= x1
            && y0 <= y1
    }

    /// How far `p` lies outside the surveyed area, metres (0 inside it).
    pub fn distance_outside(&self, p: [f32; 2]) -> f32 {
        let [x0, y0, x1, y1] = self.area;
        let dx = (x0 - p[0]).max(p[0] - x1).max(0.0);
        let dy = (y0 - p[1]).max(p[1] - y1).max(0.0);
        libm::sqrtf(dx * dx + dy * dy)
    }
}

/// Version 2's layout: [`Weights`] without `floor_map`.
#[derive(Deserialize)]
struct WeightsV2<'a> {
    version: u16,
    #[serde(borrow)]
    name: &'a str,
    sample_rate_hz: f32,
    features: FeatureSpec,
    attitude: Attitude,
    calibration: Option<Calibration>,
    #[serde(borrow)]
    alignment: Option<Aligned<'a>>,
    #[serde(borrow)]
    images: Option<Images<'a>>,
    levels: Option<Levels>,
    #[serde(borrow)]
    embedding: Matrix<'a>,
    embedding_q: QParams,
    #[serde(borrow)]
    head: Head<'a>,
    output: Output,
    origin: Option<Geodetic>,
    start: Option<[f32; 2]>,
    #[serde(borrow)]
    path_map: Option<crate::pipeline::pathfilter::PathMap<'a>>,
    self_test: Option<SelfTest>,
}

impl<'a> From<WeightsV2<'a>> for Weights<'a> {
    fn from(w: WeightsV2<'a>) -> Self {
        let _ = w.version;
        Weights {
            // Encoded again, it is a version 3 file.
            version: 3,
            name: w.name,
            sample_rate_hz: w.sample_rate_hz,
            features: w.features,
            attitude: w.attitude,
            calibration: w.calibration,
            alignment: w.alignment,
            images: w.images,
            levels: w.levels,
            embedding: w.embedding,
            embedding_q: w.embedding_q,
            head: w.head,
            output: w.output,
            origin: w.origin,
            start: w.start,
            path_map: w.path_map,
            floor_map: None,
            self_test: w.self_test,
            site: None,
            place_map: None,
            floors: None,
            storeys: None,
            climb: None,
            connectors: None,
            recognise_every: 0,
            recognise_floor: 0.0,
            recognise_sure: 0.0,
        }
    }
}

/// The self-test's record: what the host stored when it exported, and the
/// board checks before it uses the weights ([`crate::pipeline::selftest`]
/// runs it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct SelfTest {
    /// Readings pushed ([`crate::pipeline::selftest::reading`] 0, 1, ...).
    pub readings: u32,
    /// The bits of the last position they give.
    pub expect: [u32; 2],
}

/// Takes a trailing `f32` of the place map's parameters from `left` into
/// `map` with `set`: a non-zero value without a map is `Shape(name)`.
fn take_place_f32<'b>(
    left: &'b [u8],
    map: &mut Option<crate::pipeline::placefilter::PlaceMap<'_>>,
    name: &'static str,
    set: fn(&mut crate::pipeline::placefilter::PlaceParams, f32),
) -> Result<&'b [u8], WeightError> {
    let (v, left) = postcard::take_from_bytes::<f32>(left).map_err(|_| WeightError::Malformed)?;
    match map {
        Some(m) => set(&mut m.params, v),
        None if v == 0.0 => {}
        None => return Err(WeightError::Shape(name)),
    }
    Ok(left)
}

/// Why a weight file was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum WeightError {
    /// The file does not start with [`MAGIC`].
    BadMagic,
    /// A layout version this code does not read.
    UnsupportedVersion(u16),
    /// The file ends before its CRC (or before its version).
    Truncated,
    /// The CRC does not match the contents.
    BadCrc {
        /// CRC stored in the file.
        stored: u32,
        /// CRC of the contents.
        computed: u32,
    },
    /// The contents could not be decoded.
    Malformed,
    /// Bytes remain between the contents and the CRC.
    TrailingBytes,
    /// A layer's slices do not match its shape, or a layer's inputs do not
    /// match what feeds it. Names the layer.
    Shape(&'static str),
    /// A value is out of range (a non-finite scale, say). Names the field.
    BadValue(&'static str),
    /// The model needs more than the firmware was built for. Names the
    /// buffer.
    TooLarge {
        /// The buffer.
        what: &'static str,
        /// Values the model needs.
        needed: u32,
        /// Values compiled in.
        capacity: u32,
    },
    /// The feature spec is invalid.
    Features(crate::Error),
}

impl core::fmt::Display for WeightError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            WeightError::BadMagic => write!(f, "not a magloc weight file (bad magic)"),
            WeightError::UnsupportedVersion(v) => {
                write!(
                    f,
                    "weight format version {v} is not supported (this build reads {OLDEST_VERSION} to {VERSION})"
                )
            }
            WeightError::Truncated => write!(f, "weight file is truncated"),
            WeightError::BadCrc { stored, computed } => write!(
                f,
                "weight file CRC mismatch (a truncated or corrupted file): stored {stored:#010x}, computed {computed:#010x}"
            ),
            WeightError::Malformed => write!(f, "weight file contents could not be decoded"),
            WeightError::TrailingBytes => write!(f, "bytes left between the contents and the CRC"),
            WeightError::Shape(l) => write!(f, "layer `{l}`: shape mismatch"),
            WeightError::BadValue(v) => write!(f, "field `{v}` out of range"),
            WeightError::TooLarge {
                what,
                needed,
                capacity,
            } => write!(
                f,
                "`{what}` needs {needed} values, this build holds {capacity}"
            ),
            WeightError::Features(e) => write!(f, "feature spec: {e}"),
        }
    }
}

impl core::error::Error for WeightError {}

impl From<crate::pipeline::pathfilter::MapError> for WeightError {
    fn from(e: crate::pipeline::pathfilter::MapError) -> Self {
        match e {
            crate::pipeline::pathfilter::MapError::Shape(l) => WeightError::Shape(l),
            crate::pipeline::pathfilter::MapError::BadValue(v) => WeightError::BadValue(v),
        }
    }
}

impl<'a> Weights<'a> {
    /// Decodes and checks a weight file, borrowing every slice from `bytes`.
    ///
    /// Checks, in order: the magic, the version, the CRC, the contents, then
    /// every layer's shape against its neighbours and every scale's range
    /// ([`Weights::check`]). Capacities of a build are checked by
    /// [`crate::pipeline::locator::Locator::new`].
    ///
    /// # Errors
    /// A [`WeightError`] naming what was wrong; never panics.
    pub fn from_bytes(bytes: &'a [u8]) -> Result<Self, WeightError> {
        if bytes.len() < MAGIC.len() {
            return Err(if MAGIC.starts_with(bytes) {
                WeightError::Truncated
            } else {
                WeightError::BadMagic
            });
        }
        if bytes[..MAGIC.len()] != MAGIC {
            return Err(WeightError::BadMagic);
        }
        let rest = &bytes[MAGIC.len()..];
        // The version comes first: name it even when the rest is unreadable.
        let (version, _) =
            postcard::take_from_bytes::<u16>(rest).map_err(|_| WeightError::Truncated)?;
        if !(OLDEST_VERSION..=VERSION).contains(&version) {
            return Err(WeightError::UnsupportedVersion(version));
        }
        if rest.len() < 4 {
            return Err(WeightError::Truncated);
        }
        let (body, crc) = bytes.split_at(bytes.len() - 4);
        let stored = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
        let computed = crate::format::crc::crc32(body);
        if stored != computed {
            return Err(WeightError::BadCrc { stored, computed });
        }
        let contents = &body[MAGIC.len()..];
        let (mut w, mut left) = if version >= 3 {
            postcard::take_from_bytes::<Weights<'a>>(contents)
        } else {
            postcard::take_from_bytes::<WeightsV2<'a>>(contents).map(|(w, l)| (w.into(), l))
        }
        .map_err(|_| WeightError::Malformed)?;
        if version >= 5 {
            // The path map's turns follow the rest (a file without them
            // keeps the older layout).
            let (turn, l) = postcard::take_from_bytes::<Option<Turn<'a>>>(left)
                .map_err(|_| WeightError::Malformed)?;
            left = l;
            match (&mut w.path_map, turn) {
                (Some(m), t) => m.turn = t,
                (None, Some(_)) => return Err(WeightError::Shape("path_map.turn")),
                (None, None) => {}
            }
        }
        if version >= 6 {
            // What the file is for follows the turns.
            let (site, l) = postcard::take_from_bytes::<Option<Site<'a>>>(left)
                .map_err(|_| WeightError::Malformed)?;
            left = l;
            w.site = site;
        }
        if version >= 7 {
            // The place filter's map follows the site.
            let (map, l) = postcard::take_from_bytes::<
                Option<crate::pipeline::placefilter::PlaceMap<'a>>,
            >(left)
            .map_err(|_| WeightError::Malformed)?;
            left = l;
            w.place_map = map;
        }
        if version >= 8 {
            // The step model's tilt limit follows the place map.
            let (rate, l) =
                postcard::take_from_bytes::<f32>(left).map_err(|_| WeightError::Malformed)?;
            left = l;
            match w.pdr_mut() {
                Some(p) => p.max_tilt_rate = rate,
                None if rate == 0.0 => {}
                None => return Err(WeightError::Shape("pdr.max_tilt_rate")),
            }
        }
        if version >= 9 {
            // Where the place map's states put the walker follows the
            // tilt limit.
            left = take_place_f32(left, &mut w.place_map, "place_map.state_at", |p, v| {
                p.state_at = v
            })?;
        }
        if version >= 10 {
            // The off-map state's share of the mean state follows where
            // the states put the walker.
            left = take_place_f32(left, &mut w.place_map, "place_map.off_rel", |p, v| {
                p.off_rel = v
            })?;
        }
        if version >= 11 {
            // The step model's facing gain and midpoint follow the
            // off-map share.
            let (gain, l) =
                postcard::take_from_bytes::<f32>(left).map_err(|_| WeightError::Malformed)?;
            let (mid, l) =
                postcard::take_from_bytes::<f32>(l).map_err(|_| WeightError::Malformed)?;
            left = l;
            match w.pdr_mut() {
                Some(p) => {
                    p.facing_gain = gain;
                    p.facing_mid = mid;
                }
                None if gain == 0.0 && mid == 0.0 => {}
                None => return Err(WeightError::Shape("pdr.facing_gain")),
            }
        }
        if version >= 12 {
            // The building's floors follow the facing values.
            let (floors, l) =
                postcard::take_from_bytes::<Option<crate::pipeline::baro::Floors<'a>>>(left)
                    .map_err(|_| WeightError::Malformed)?;
            left = l;
            w.floors = floors;
        }
        if version >= 13 {
            // Steps on stairs follow the floors, then the other floors.
            let (climb, l) =
                postcard::take_from_bytes::<Option<crate::pipeline::baro::Climb>>(left)
                    .map_err(|_| WeightError::Malformed)?;
            let (storeys, l) = postcard::take_from_bytes::<Option<Storeys<'a>>>(l)
                .map_err(|_| WeightError::Malformed)?;
            // The floor map's packed grids follow the storeys.
            let (packed, l) =
                postcard::take_from_bytes::<Option<crate::pipeline::floormap::Packed<'a>>>(l)
                    .map_err(|_| WeightError::Malformed)?;
            left = l;
            (w.climb, w.storeys) = (climb, storeys);
            match (&mut w.floor_map, packed) {
                (Some(m), p) => m.packed = p,
                (None, Some(_)) => return Err(WeightError::Shape("floor_map.packed")),
                (None, None) => {}
            }
        }
        if version >= 14 {
            // Where the floors connect follows the packed grids.
            let (connectors, l) = postcard::take_from_bytes::<Option<Connectors<'a>>>(left)
                .map_err(|_| WeightError::Malformed)?;
            left = l;
            w.connectors = connectors;
        }
        if version >= 15 {
            // The recogniser's cadence follows the connectors.
            let (every, l) =
                postcard::take_from_bytes::<u16>(left).map_err(|_| WeightError::Malformed)?;
            left = l;
            w.recognise_every = every;
            let (floor, l) =
                postcard::take_from_bytes::<f32>(left).map_err(|_| WeightError::Malformed)?;
            left = l;
            w.recognise_floor = floor;
            let (sure, l) =
                postcard::take_from_bytes::<f32>(left).map_err(|_| WeightError::Malformed)?;
            left = l;
            w.recognise_sure = sure;
        }
        if !left.is_empty() {
            return Err(WeightError::TrailingBytes);
        }
        if matches!(w.head, Head::GruCarried { .. }) && version < 4 {
            // A version 3 file cannot hold a carried GRU: written by
            // something other than this code.
            return Err(WeightError::BadValue("head"));
        }
        if w.place_map.is_some() && matches!(w.head, Head::Landmarks { .. }) && version < 15 {
            // Nor a file before 15 a place recogniser.
            return Err(WeightError::BadValue("head"));
        }
        w.check()?;
        Ok(w)
    }

    /// The oldest layout version that holds these weights, which the
    /// writer puts in `version`: 15 for a place map with a place recogniser
    /// (a [`Head::Landmarks`] whose scores weigh the place filter; the
    /// layout of 14), 14 for a building's file that says where
    /// its floors connect, 13 for a building's file with its other
    /// floors' maps, 12 for a file that names its building's
    /// floors, 11 for a step model with a facing gain,
    /// 10 for a place map with an `off_rel`, 9
    /// for a place map whose states are not halfway, 8 for a step model with a tilt limit, 7
    /// for a place filter's map, 6 for a file
    /// with a [`Site`], 5 for a path map with turns, 4 for a
    /// [`Head::GruCarried`], 3 otherwise.
    pub fn layout_version(&self) -> u16 {
        if self.place_map.is_some() && !matches!(self.head, Head::None) {
            15
        } else if self.connectors.is_some() {
            14
        } else if self.storeys.is_some()
            || self.climb.is_some()
            || self.floor_map.is_some_and(|m| m.packed.is_some())
        {
            13
        } else if self.floors.is_some() {
            12
        } else if self.facing_gain() != 0.0 {
            11
        } else if self.place_map.is_some_and(|m| m.params.off_rel != 0.0) {
            10
        } else if self
            .place_map
            .is_some_and(|m| m.params.state_at != crate::pipeline::placefilter::HALFWAY)
        {
            9
        } else if self.max_tilt_rate() != 0.0 {
            8
        } else if self.place_map.is_some() {
            7
        } else if self.site.is_some() {
            6
        } else if self.path_map.is_some_and(|m| m.turn.is_some()) {
            5
        } else if matches!(self.head, Head::GruCarried { .. }) {
            4
        } else {
            3
        }
    }

    /// The step model's tilt limit
    /// ([`crate::pipeline::pdr::PdrParams::max_tilt_rate`]) of the floor
    /// or the place map; 0 without a step model.
    pub fn max_tilt_rate(&self) -> f32 {
        self.pdr().map_or(0.0, |p| p.max_tilt_rate)
    }

    /// The step model's facing gain
    /// ([`crate::pipeline::pdr::PdrParams::facing_gain`]) of the floor or
    /// the place map; 0 without a step model.
    pub fn facing_gain(&self) -> f32 {
        self.pdr().map_or(0.0, |p| p.facing_gain)
    }

    /// The step model the file's map holds (the floor map's or the place
    /// map's).
    pub fn pdr(&self) -> Option<&crate::pipeline::pdr::PdrParams> {
        match (&self.floor_map, &self.place_map) {
            (Some(m), _) => Some(&m.pdr),
            (None, Some(m)) => Some(&m.params.pdr),
            (None, None) => None,
        }
    }

    /// [`Weights::pdr`], to set what is stored apart.
    fn pdr_mut(&mut self) -> Option<&mut crate::pipeline::pdr::PdrParams> {
        match (&mut self.floor_map, &mut self.place_map) {
            (Some(m), _) => Some(&mut m.pdr),
            (None, Some(m)) => Some(&mut m.params.pdr),
            (None, None) => None,
        }
    }

    /// Checks shapes and values (what [`Weights::from_bytes`] does after
    /// decoding).
    ///
    /// # Errors
    /// [`WeightError::Shape`], [`WeightError::BadValue`],
    /// [`WeightError::Features`].
    pub fn check(&self) -> Result<(), WeightError> {
        self.features.validate().map_err(WeightError::Features)?;
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(WeightError::BadValue("sample_rate_hz"));
        }
        if let Some(a) = &self.alignment {
            if !a.map.is_valid() {
                return Err(WeightError::Shape("alignment"));
            }
        }
        if let Some(f) = &self.floors {
            // The file's own floor is its survey's: it must be among them.
            let own = self.site.and_then(|s| s.floor);
            if !own.is_some_and(|own| f.is_valid(own)) {
                return Err(WeightError::Shape("floors"));
            }
        }
        if self.site.is_some_and(|s| !s.is_valid()) {
            return Err(WeightError::BadValue("site.area"));
        }
        if let Some(s) = &self.storeys {
            self.check_storeys(s)?;
        }
        if let Some(c) = &self.connectors {
            if self.floors.is_none() {
                return Err(WeightError::Shape("connectors"));
            }
            if !c.is_valid() {
                return Err(WeightError::BadValue("connectors"));
            }
        }
        if let Some(c) = &self.climb {
            if self.floors.is_none() {
                return Err(WeightError::Shape("climb"));
            }
            if !c.is_valid() {
                return Err(WeightError::BadValue("climb.flat_sigma_mps"));
            }
        }
        if let Some(m) = &self.floor_map {
            m.check()?;
            if self.path_map.is_some() {
                return Err(WeightError::BadValue("floor_map"));
            }
        }
        let recognition = [self.recognise_floor, self.recognise_sure];
        if (self.recognise_every != 0 || recognition != [0.0; 2]) && self.place_map.is_none() {
            return Err(WeightError::BadValue("recognise_every"));
        }
        if let Some(m) = &self.place_map {
            m.check()?;
            if self.path_map.is_some() || self.floor_map.is_some() {
                return Err(WeightError::BadValue("place_map"));
            }
            if !matches!(self.head, Head::None | Head::Landmarks { .. }) {
                // Only a place recogniser (a landmark head scoring regions)
                // weighs the place filter.
                return Err(WeightError::BadValue("place_map"));
            }
            let seeing = matches!(self.head, Head::Landmarks { .. });
            if seeing != (1..=MAX_RECOGNISE_EVERY).contains(&self.recognise_every) {
                return Err(WeightError::BadValue("recognise_every"));
            }
            let floors = crate::pipeline::placefilter::MIN_RECOGNISE_FLOOR..=1.0;
            if seeing != floors.contains(&self.recognise_floor) {
                return Err(WeightError::BadValue("recognise_floor"));
            }
            let sure = self.recognise_sure;
            if seeing != (sure > 0.0 && sure <= 1.0) {
                return Err(WeightError::BadValue("recognise_sure"));
            }
            // Window ends fall on block ends, also after a window restart.
            let b = usize::from(m.params.block);
            if self.features.step % b != 0 || self.features.window_len % b != 0 {
                return Err(WeightError::BadValue("place_map.block"));
            }
        }
        if matches!(self.head, Head::None) {
            if self.images.is_some()
                || self.levels.is_some()
                || self.embedding.inputs != 0
                || self.embedding.outputs != 0
            {
                return Err(WeightError::Shape("embedding"));
            }
            if self.path_map.is_none() && self.floor_map.is_none() && self.place_map.is_none() {
                return Err(WeightError::BadValue("head"));
            }
        } else if self.floor_map.is_some() {
            // The network as the particle filter's observation is not built.
            return Err(WeightError::BadValue("floor_map"));
        }
        if let Some(m) = &self.path_map {
            m.check()?;
            // Window ends fall on block ends, also after a window restart.
            let b = usize::from(m.params.block);
            if self.features.step % b != 0 || self.features.window_len % b != 0 {
                return Err(WeightError::BadValue("path_map.block"));
            }
        }
        let s = self.features.image_size;
        let matrix = |m: &Matrix<'_>, name: &'static str| {
            if !m.is_consistent() {
                return Err(WeightError::Shape(name));
            }
            if !m.scales_valid() {
                return Err(WeightError::BadValue(name));
            }
            Ok(())
        };
        let qp = |q: &QParams, name: &'static str| {
            if q.is_valid() {
                Ok(())
            } else {
                Err(WeightError::BadValue(name))
            }
        };
        let mut flat = 0usize;
        if let Some(im) = &self.images {
            qp(&im.input, "images.input")?;
            let names = ["images.conv[0]", "images.conv[1]"];
            let mut cin = self.features.channels();
            for (c, name) in im.conv.iter().zip(names) {
                matrix(&c.kernel, name)?;
                qp(&c.out, name)?;
                if c.kernel.inputs as usize != 9 * cin || c.kernel.inputs % 9 != 0 {
                    return Err(WeightError::Shape(name));
                }
                cin = c.out_channels();
            }
            if s < 4 {
                return Err(WeightError::Shape("images.conv[1]"));
            }
            flat = cin * (s / 4) * (s / 4);
        }
        let mut levels = 0usize;
        if let Some(l) = &self.levels {
            if !l.norm.is_valid() {
                return Err(WeightError::BadValue("levels.norm"));
            }
            qp(&l.q, "levels.q")?;
            levels = crate::transforms::levels::COUNT * s;
        }
        if flat + levels == 0 && !matches!(self.head, Head::None) {
            return Err(WeightError::Shape("embedding"));
        }
        matrix(&self.embedding, "embedding")?;
        qp(&self.embedding_q, "embedding_q")?;
        if self.embedding.inputs as usize != flat + levels {
            return Err(WeightError::Shape("embedding"));
        }
        let e = self.embedding.outputs as usize;
        match &self.head {
            Head::None => {}
            Head::Fc {
                hidden,
                hidden_q,
                out,
            }
            | Head::Landmarks {
                hidden,
                hidden_q,
                out,
                ..
            } => {
                matrix(hidden, "head.hidden")?;
                qp(hidden_q, "head.hidden_q")?;
                matrix(out, "head.out")?;
                if hidden.inputs as usize != e || out.inputs != hidden.outputs {
                    return Err(WeightError::Shape("head"));
                }
                if let Head::Landmarks { positions, .. } = &self.head {
                    if out.outputs == 0 || positions.len() != 8 * out.outputs as usize {
                        return Err(WeightError::Shape("head.positions"));
                    }
                } else if out.outputs != 2 {
                    return Err(WeightError::Shape("head.out"));
                }
            }
            Head::Gru { max_steps: 0, .. } => {
                return Err(WeightError::BadValue("head.max_steps"));
            }
            Head::GruCarried { restart: 1, .. } => {
                return Err(WeightError::BadValue("head.restart"));
            }
            Head::Gru { .. } | Head::GruCarried { .. } => {}
        }
        if let Some((cues, prev_q, layers, out)) = self.head.gru_parts() {
            if !(cues == 0 || cues as usize == crate::pipeline::motion::CUES) {
                return Err(WeightError::BadValue("head.cues"));
            }
            qp(&prev_q, "head.prev_q")?;
            let mut inputs = e + 2 + cues as usize;
            let names = [
                ("head.layers[0].input", "head.layers[0].hidden"),
                ("head.layers[1].input", "head.layers[1].hidden"),
            ];
            for (l, (ni, nh)) in layers.iter().zip(names) {
                matrix(&l.input, ni)?;
                matrix(&l.hidden, nh)?;
                let h = l.hidden_size();
                if h == 0
                    || l.input.inputs as usize != inputs
                    || l.input.outputs as usize != 3 * h
                    || l.hidden.outputs as usize != 3 * h
                {
                    return Err(WeightError::Shape(ni));
                }
                inputs = h;
            }
            matrix(out, "head.out")?;
            if out.inputs as usize != inputs || out.outputs != 2 {
                return Err(WeightError::Shape("head.out"));
            }
        }
        if !(self.output.scale.is_finite()
            && self.output.scale > 0.0
            && self.output.mean.iter().all(|m| m.is_finite()))
        {
            return Err(WeightError::BadValue("output"));
        }
        Ok(())
    }

    /// The building's other floors against this file: each decodes, names
    /// a floor of [`Weights::floors`] that no other file (this one
    /// included) names, holds a map and no network or storeys, and
    /// shares this file's rate, features and origin; this file holds no
    /// network.
    fn check_storeys(&self, storeys: &Storeys<'_>) -> Result<(), WeightError> {
        let (Some(floors), Some(own)) = (&self.floors, self.site.and_then(|s| s.floor)) else {
            return Err(WeightError::Shape("storeys"));
        };
        // A building of localisers: every floor's file, this one's too,
        // a map without a network.
        if storeys.is_empty() || !matches!(self.head, Head::None) {
            return Err(WeightError::Shape("storeys"));
        }
        let mut seen = [own; crate::pipeline::baro::MAX_FLOORS];
        for (n, w) in (1..).zip(storeys.iter()) {
            let w = w?;
            let floor = w.site.and_then(|s| s.floor);
            let Some(floor) = floor.filter(|f| floors.level_of(*f).is_some()) else {
                return Err(WeightError::BadValue("storeys.floor"));
            };
            if seen[..n].contains(&floor) || n == seen.len() {
                return Err(WeightError::BadValue("storeys.floor"));
            }
            seen[n] = floor;
            if w.storeys.is_some()
                || !matches!(w.head, Head::None)
                || (w.place_map.is_none() && w.floor_map.is_none())
            {
                return Err(WeightError::Shape("storeys.map"));
            }
            let differs = [
                (
                    w.sample_rate_hz != self.sample_rate_hz,
                    "storeys.sample_rate_hz",
                ),
                (w.features != self.features, "storeys.features"),
                (w.origin != self.origin, "storeys.origin"),
                // The floor's own gains apply there, of the same filter;
                // its calibration and alignment are the enclosing file's
                // (`magloc export` writes them the same).
                (
                    core::mem::discriminant(&w.attitude) != core::mem::discriminant(&self.attitude),
                    "storeys.attitude",
                ),
            ];
            if let Some((_, name)) = differs.iter().find(|(d, _)| *d) {
                return Err(WeightError::BadValue(name));
            }
        }
        Ok(())
    }

    /// Bytes of weights, biases and scales (what the budget counts).
    pub fn parameter_bytes(&self) -> usize {
        let m = |m: &Matrix<'_>| m.weights.len() + m.bias.len() + m.scales.len();
        let mut n = m(&self.embedding);
        if let Some(im) = &self.images {
            n += m(&im.conv[0].kernel) + m(&im.conv[1].kernel);
        }
        n += match &self.head {
            Head::Fc { hidden, out, .. } => m(hidden) + m(out),
            Head::Landmarks {
                hidden,
                out,
                positions,
                ..
            } => m(hidden) + m(out) + positions.len(),
            Head::Gru { layers, out, .. } | Head::GruCarried { layers, out, .. } => {
                layers
                    .iter()
                    .map(|l| m(&l.input) + m(&l.hidden))
                    .sum::<usize>()
                    + m(out)
            }
            Head::None => 0,
        };
        if let Some(f) = &self.floor_map {
            n += f.mean.len() + f.spread.len() + f.walkable.len();
            if let Some(p) = &f.packed {
                n += p.known.len() + p.rank.len() + p.rows.len() + p.runs.len();
            }
        }
        if let Some(p) = &self.place_map {
            n += p.pos.len() + p.field.len() + p.first.len() + p.next.len() + p.turn.len();
        }
        if let Some(s) = &self.storeys {
            // The other floors' files whole.
            n += s.files.len();
        }
        n
    }

    /// Encodes the file: magic, contents, CRC.
    ///
    /// # Errors
    /// postcard's, which for these types means out of memory only.
    #[cfg(feature = "std")]
    pub fn to_bytes(&self) -> Result<std::vec::Vec<u8>, postcard::Error> {
        let mut out = MAGIC.to_vec();
        out.extend(postcard::to_stdvec(self)?);
        if self.version >= 5 {
            out.extend(postcard::to_stdvec(&self.path_map.and_then(|m| m.turn))?);
        }
        if self.version >= 6 {
            out.extend(postcard::to_stdvec(&self.site)?);
        }
        if self.version >= 7 {
            out.extend(postcard::to_stdvec(&self.place_map)?);
        }
        if self.version >= 8 {
            out.extend(postcard::to_stdvec(&self.max_tilt_rate())?);
        }
        if self.version >= 9 {
            let at = self.place_map.map_or(0.0, |m| m.params.state_at);
            out.extend(postcard::to_stdvec(&at)?);
        }
        if self.version >= 10 {
            let rel = self.place_map.map_or(0.0, |m| m.params.off_rel);
            out.extend(postcard::to_stdvec(&rel)?);
        }
        if self.version >= 11 {
            let mid = self.pdr().map_or(0.0, |p| p.facing_mid);
            out.extend(postcard::to_stdvec(&self.facing_gain())?);
            out.extend(postcard::to_stdvec(&mid)?);
        }
        if self.version >= 12 {
            out.extend(postcard::to_stdvec(&self.floors)?);
        }
        if self.version >= 13 {
            out.extend(postcard::to_stdvec(&self.climb)?);
            out.extend(postcard::to_stdvec(&self.storeys)?);
            out.extend(postcard::to_stdvec(&self.floor_map.and_then(|m| m.packed))?);
        }
        if self.version >= 14 {
            out.extend(postcard::to_stdvec(&self.connectors)?);
        }
        if self.version >= 15 {
            out.extend(postcard::to_stdvec(&self.recognise_every)?);
            out.extend(postcard::to_stdvec(&self.recognise_floor)?);
            out.extend(postcard::to_stdvec(&self.recognise_sure)?);
        }
        let crc = crate::format::crc::crc32(&out);
        out.extend_from_slice(&crc.to_le_bytes());
        Ok(out)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::nn::quant::{Conv, GruLayer, Matrix, QParams};
    use std::vec::Vec;

    /// Buffers of a small model with pseudo-random weights: 3 channels of
    /// 8 x 8, convolutions of 4 and 4 channels, levels, embedding 8, a GRU
    /// of hidden size 6 with cues.
    /// Inputs, outputs, weights, biases, scales.
    pub(crate) type OwnedMatrix = (u16, u16, Vec<u8>, Vec<u8>, Vec<u8>);

    pub(crate) struct Owned {
        pub(crate) mats: Vec<OwnedMatrix>,
    }

    pub(crate) fn owned() -> Owned {
        let mut seed = 0x1234_5678u32;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 17;
            seed ^= seed << 5;
            seed
        };
        let shapes = [
            (27u16, 4u16), // conv 0: 3 channels x 9
            (36, 4),       // conv 1
            (4 * 2 * 2 + 24, 8),
            (8 + 2 + 4, 18),
            (6, 18),
            (6, 18),
            (6, 18),
            (6, 2),
            // A landmark head on the embedding: hidden, then 3 scores.
            (8, 8),
            (8, 3),
        ];
        let mats = shapes
            .iter()
            .map(|&(i, o)| {
                let w: Vec<u8> = (0..i as usize * o as usize).map(|_| next() as u8).collect();
                let b: Vec<u8> = (0..o)
                    .flat_map(|_| ((next() % 2001) as i32 - 1000).to_le_bytes())
                    .collect();
                let s: Vec<u8> = (0..o).flat_map(|_| (0.004f32).to_le_bytes()).collect();
                (i, o, w, b, s)
            })
            .collect();
        Owned { mats }
    }

    /// The `k`-th of `o`'s matrices.
    pub(crate) fn matrix(o: &Owned, k: usize) -> Matrix<'_> {
        let (i, out, w, b, s) = &o.mats[k];
        Matrix {
            inputs: *i,
            outputs: *out,
            weights: w,
            bias: b,
            scales: s,
        }
    }

    pub(crate) fn weights(o: &Owned) -> Weights<'_> {
        let m = |k: usize| matrix(o, k);
        let relu = QParams {
            scale: 0.02,
            zero: -128,
        };
        Weights {
            version: 3,
            name: "test",
            sample_rate_hz: 50.0,
            features: FeatureSpec::paper(3, 40, 10, 8).unwrap(),
            attitude: Attitude::Mahony(MahonyConfig::default()),
            calibration: None,
            alignment: None,
            images: Some(Images {
                input: QParams {
                    scale: 1.0 / 127.0,
                    zero: 0,
                },
                conv: [
                    Conv {
                        kernel: m(0),
                        out: relu,
                    },
                    Conv {
                        kernel: m(1),
                        out: relu,
                    },
                ],
            }),
            levels: Some(Levels {
                norm: LevelNorm {
                    mean: [30.0, -20.0, 45.0],
                    std: [5.0, 5.0, 5.0],
                },
                q: QParams::covering(-4.0, 4.0),
            }),
            embedding: m(2),
            embedding_q: relu,
            head: Head::Gru {
                max_steps: 5,
                cues: 4,
                prev_q: QParams::covering(-4.0, 4.0),
                layers: [
                    GruLayer {
                        input: m(3),
                        hidden: m(4),
                    },
                    GruLayer {
                        input: m(5),
                        hidden: m(6),
                    },
                ],
                out: m(7),
            },
            output: Output {
                mean: [10.0, 20.0],
                scale: 5.0,
            },
            origin: None,
            start: Some([1.0, 2.0]),
            path_map: None,
            floor_map: None,
            self_test: None,
            site: None,
            place_map: None,
            floors: None,
            storeys: None,
            climb: None,
            connectors: None,
            recognise_every: 0,
            recognise_floor: 0.0,
            recognise_sure: 0.0,
        }
    }

    #[test]
    fn a_carried_gru_is_version_4_and_a_version_3_file_cannot_hold_one() {
        let o = owned();
        let mut w = weights(&o);
        assert_eq!(w.layout_version(), 3);
        w.head = w.head.carried(0).unwrap();
        assert_eq!(w.layout_version(), 4);
        w.version = 4;
        let bytes = w.to_bytes().unwrap();
        assert_eq!(Weights::from_bytes(&bytes).unwrap(), w);
        w.version = 3;
        assert_eq!(
            Weights::from_bytes(&w.to_bytes().unwrap()),
            Err(WeightError::BadValue("head"))
        );
        // Its shapes are checked as the re-run GRU's are.
        w.version = 4;
        if let Head::GruCarried { out, .. } = &mut w.head {
            out.outputs = 3;
        }
        assert_eq!(w.check(), Err(WeightError::Shape("head.out")));
        if let Head::GruCarried { out, restart, .. } = &mut w.head {
            out.outputs = 2;
            *restart = 1;
        }
        assert_eq!(w.check(), Err(WeightError::BadValue("head.restart")));
    }

    #[test]
    fn version_2_files_are_read_as_files_without_a_floor_map() {
        let o = owned();
        let w = weights(&o);
        let v3 = w.to_bytes().unwrap();
        // Version 2's layout: no `floor_map` (its `None` is the byte before
        // the self-test's), version 2.
        let body = &v3[MAGIC.len()..v3.len() - 4];
        let v2_body = {
            let tail = postcard::to_stdvec(&w.self_test).unwrap();
            let cut = body.len() - tail.len() - 1;
            assert_eq!(body[cut], 0, "floor_map: None");
            let mut b = body[..cut].to_vec();
            b.extend_from_slice(&tail);
            b[..1].copy_from_slice(&postcard::to_stdvec(&2u16).unwrap());
            b
        };
        let mut v2 = MAGIC.to_vec();
        v2.extend(v2_body);
        let crc = crate::format::crc::crc32(&v2);
        v2.extend(crc.to_le_bytes());
        let read = Weights::from_bytes(&v2).unwrap();
        assert_eq!(read, w);
        assert_eq!(read.to_bytes().unwrap(), v3);
        let mut v1 = v2.clone();
        v1[MAGIC.len()] = 1;
        assert_eq!(
            Weights::from_bytes(&v1),
            Err(WeightError::UnsupportedVersion(1))
        );
    }

    #[test]
    fn round_trips_and_borrows() {
        let o = owned();
        let w = weights(&o);
        w.check().unwrap();
        let bytes = w.to_bytes().unwrap();
        let back = Weights::from_bytes(&bytes).unwrap();
        assert_eq!(back, w);
        // Zero-copy: the decoded weights point into the file's bytes.
        let range = bytes.as_ptr_range();
        assert!(range.contains(&back.embedding.weights.as_ptr()));
    }

    #[test]
    fn every_truncation_and_flip_is_refused() {
        let o = owned();
        let bytes = weights(&o).to_bytes().unwrap();
        for n in 0..bytes.len() {
            assert!(
                Weights::from_bytes(&bytes[..n]).is_err(),
                "truncated to {n}"
            );
        }
        for i in 0..bytes.len() {
            for bit in [0x01u8, 0x80] {
                let mut b = bytes.clone();
                b[i] ^= bit;
                let e = Weights::from_bytes(&b).unwrap_err();
                if i < 8 {
                    assert_eq!(e, WeightError::BadMagic);
                } else if i >= 9 {
                    assert!(matches!(e, WeightError::BadCrc { .. }), "byte {i}: {e:?}");
                }
            }
        }
    }

    #[test]
    fn a_place_map_is_version_7_and_is_refused_beside_another_map_or_a_network() {
        use crate::pipeline::placefilter::tests::{corridor, map};
        let o = owned();
        let net = weights(&o);
        let c = corridor(12);
        let empty = Matrix::EMPTY;
        let mut w = Weights {
            images: None,
            levels: None,
            embedding: empty,
            head: Head::None,
            path_map: None,
            place_map: Some(map(&c)),
            ..net.clone()
        };
        w.features.step = 50;
        w.features.window_len = 350;
        assert_eq!(w.layout_version(), 7);
        w.version = 7;
        let v7 = w.to_bytes().unwrap();
        let back = Weights::from_bytes(&v7).unwrap();
        assert_eq!(back, w);
        assert!(v7
            .as_ptr_range()
            .contains(&back.place_map.unwrap().next.as_ptr()));
        // Its states fit the host's and the board's work areas.
        crate::pipeline::locator::HostLocator::fits(&back).unwrap();
        crate::pipeline::locator::BoardLocator::fits(&back).unwrap();
        let refused = |w: &Weights<'_>, e: WeightError| {
            assert_eq!(Weights::from_bytes(&w.to_bytes().unwrap()), Err(e));
        };
        // A block that does not divide the windows' step.
        let mut bad = w.clone();
        bad.features.step = 40;
        refused(&bad, WeightError::BadValue("place_map.block"));
        // Beside a network.
        let beside = Weights {
            place_map: Some(map(&c)),
            ..net.clone()
        };
        refused(
            &Weights {
                version: 7,
                ..beside
            },
            WeightError::BadValue("place_map"),
        );
        // Beside a place recogniser (a landmark head scoring regions):
        // version 15, and the locator takes it.
        let positions: Vec<u8> = [0.0f32, 0.0, 2.5, 0.0, 5.0, 0.0]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        let mut seeing = Weights {
            place_map: Some(map(&c)),
            head: Head::Landmarks {
                hidden: matrix(&o, 8),
                hidden_q: QParams::covering(0.0, 4.0),
                out: matrix(&o, 9),
                positions: &positions,
            },
            features: w.features.clone(),
            recognise_every: 1,
            recognise_floor: 0.01,
            recognise_sure: 0.9,
            ..net.clone()
        };
        assert_eq!(seeing.layout_version(), 15);
        seeing.version = 15;
        let v15 = seeing.to_bytes().unwrap();
        assert_eq!(Weights::from_bytes(&v15).unwrap(), seeing);
        crate::pipeline::locator::HostLocator::fits(&seeing).unwrap();
        refused(
            &Weights {
                version: 14,
                ..seeing.clone()
            },
            WeightError::BadValue("head"),
        );
        for (every, floor, what) in [
            (0, 0.01, "recognise_every"),
            (61, 0.01, "recognise_every"),
            (1, 0.0, "recognise_floor"),
            (1, 1.5, "recognise_floor"),
            (1, f32::NAN, "recognise_floor"),
        ] {
            refused(
                &Weights {
                    recognise_every: every,
                    recognise_floor: floor,
                    ..seeing.clone()
                },
                WeightError::BadValue(what),
            );
        }
        for sure in [0.0, 1.5, f32::NAN] {
            refused(
                &Weights {
                    recognise_sure: sure,
                    ..seeing.clone()
                },
                WeightError::BadValue("recognise_sure"),
            );
        }
        // A broken map, by name.
        let mut next = c.next.clone();
        next[0] = 9;
        let broken = Weights {
            place_map: Some(crate::pipeline::placefilter::PlaceMap {
                next: &next,
                ..map(&c)
            }),
            ..w.clone()
        };
        refused(&broken, WeightError::Shape("place_map"));
        // In a version 6 file the same bytes are trailing.
        let mut v6 = Weights {
            version: 6,
            ..w.clone()
        };
        v6.place_map = None;
        v6.path_map = None;
        let mut body = v6.to_bytes().unwrap();
        body.truncate(body.len() - 4);
        body.extend(postcard::to_stdvec(&Some(map(&c))).unwrap());
        let crc = crate::format::crc::crc32(&body);
        body.extend(crc.to_le_bytes());
        assert_eq!(Weights::from_bytes(&body), Err(WeightError::TrailingBytes));

        // A step model with a tilt limit is version 8: the limit is stored
        // after the place map and read back into it.
        let mut gated = w.clone();
        gated.place_map.as_mut().unwrap().params.pdr.max_tilt_rate = 1.25;
        assert_eq!(gated.layout_version(), 8);
        gated.version = 8;
        let v8 = gated.to_bytes().unwrap();
        assert_eq!(v8.len(), v7.len() + 4);
        let back = Weights::from_bytes(&v8).unwrap();
        assert_eq!(back.max_tilt_rate(), 1.25);
        assert_eq!(back, gated);
        // A bad limit is refused by name; a limit with no step model too.
        let mut bad = gated.clone();
        bad.place_map.as_mut().unwrap().params.pdr.max_tilt_rate = -1.0;
        refused(&bad, WeightError::BadValue("place_map.pdr"));
        assert_eq!(
            Weights::from_bytes(&last_field_without_a_map(&w, 8, 1.25)),
            Err(WeightError::Shape("pdr.max_tilt_rate"))
        );

        // States that put the walker at the next place are version 9: the
        // share is stored after the tilt limit and read back into the map;
        // a version 8 file's map puts it halfway.
        let mut ahead = gated.clone();
        ahead.place_map.as_mut().unwrap().params.state_at = 1.0;
        assert_eq!(gated.layout_version(), 8);
        assert_eq!(ahead.layout_version(), 9);
        ahead.version = 9;
        let v9 = ahead.to_bytes().unwrap();
        assert_eq!(v9.len(), v8.len() + 4);
        let back = Weights::from_bytes(&v9).unwrap();
        assert_eq!(back.place_map.unwrap().params.state_at, 1.0);
        assert_eq!(back, ahead);
        let old = Weights::from_bytes(&v8).unwrap();
        assert_eq!(
            old.place_map.unwrap().params.state_at,
            crate::pipeline::placefilter::HALFWAY
        );
        // Out of range, by name; a share with no place map too.
        let mut bad = ahead.clone();
        bad.place_map.as_mut().unwrap().params.state_at = 1.5;
        refused(&bad, WeightError::BadValue("place_map.state_at"));
        assert_eq!(
            Weights::from_bytes(&last_field_without_a_map(&w, 9, 1.0)),
            Err(WeightError::Shape("place_map.state_at"))
        );

        // An off-map state weighed against the mean state is version 10:
        // the share is stored after `state_at`; a version 9 file's has none.
        let mut rel = ahead.clone();
        rel.place_map.as_mut().unwrap().params.off_rel = 2.0;
        assert_eq!(rel.layout_version(), 10);
        rel.version = 10;
        let v10 = rel.to_bytes().unwrap();
        assert_eq!(v10.len(), v9.len() + 4);
        let back = Weights::from_bytes(&v10).unwrap();
        assert_eq!(back.place_map.unwrap().params.off_rel, 2.0);
        assert_eq!(back, rel);
        assert_eq!(
            Weights::from_bytes(&v9)
                .unwrap()
                .place_map
                .unwrap()
                .params
                .off_rel,
            0.0
        );
        for v in [-1.0, f32::NAN, 1000.0] {
            let mut bad = rel.clone();
            bad.place_map.as_mut().unwrap().params.off_rel = v;
            refused(&bad, WeightError::BadValue("place_map.off_rel"));
        }
        assert_eq!(
            Weights::from_bytes(&last_field_without_a_map(&w, 10, 2.0)),
            Err(WeightError::Shape("place_map.off_rel"))
        );

        // A step model that turns steps round by the gait is version 11:
        // the gain is stored after `off_rel` and read back into the step
        // model; a version 10 file's gain is 0.
        let mut facing = rel.clone();
        let pdr = &mut facing.place_map.as_mut().unwrap().params.pdr;
        pdr.facing_gain = 55.5;
        pdr.facing_mid = -0.25;
        assert_eq!(rel.layout_version(), 10);
        assert_eq!(facing.layout_version(), 11);
        facing.version = 11;
        let v11 = facing.to_bytes().unwrap();
        assert_eq!(v11.len(), v10.len() + 8);
        let back = Weights::from_bytes(&v11).unwrap();
        assert_eq!(back.facing_gain(), 55.5);
        assert_eq!(back.place_map.unwrap().params.pdr.facing_mid, -0.25);
        assert_eq!(back, facing);
        assert_eq!(Weights::from_bytes(&v10).unwrap().facing_gain(), 0.0);
        for (gain, mid) in [
            (-1.0, 0.0),
            (f32::NAN, 0.0),
            (2000.0, 0.0),
            (1.0, 1.5),
            (1.0, f32::NAN),
        ] {
            let mut bad = facing.clone();
            let pdr = &mut bad.place_map.as_mut().unwrap().params.pdr;
            pdr.facing_gain = gain;
            pdr.facing_mid = mid;
            refused(&bad, WeightError::BadValue("place_map.pdr"));
        }
        // A gain with no step model: the file's last field is the
        // midpoint, the gain before it.
        let mut no_map = Weights {
            version: 11,
            ..w.clone()
        };
        no_map.place_map = None;
        let mut bytes = no_map.to_bytes().unwrap();
        bytes.truncate(bytes.len() - 12);
        bytes.extend(postcard::to_stdvec(&55.5f32).unwrap());
        bytes.extend(postcard::to_stdvec(&0.0f32).unwrap());
        let crc = crate::format::crc::crc32(&bytes);
        bytes.extend(crc.to_le_bytes());
        assert_eq!(
            Weights::from_bytes(&bytes),
            Err(WeightError::Shape("pdr.facing_gain"))
        );
    }

    /// A survey of `source` on `floor`, over a 10 m square.
    fn site_on(source: &str, floor: i16) -> Site<'_> {
        Site {
            source,
            floor: Some(floor),
            area: [0.0, 0.0, 10.0, 10.0],
        }
    }

    /// `w` without its place map as a file of `version`, its last field
    /// before the CRC (that version's own) set to `value`, the CRC made
    /// again: a value that belongs to a map the file does not hold.
    fn last_field_without_a_map(w: &Weights<'_>, version: u16, value: f32) -> Vec<u8> {
        let mut no_map = Weights {
            version,
            ..w.clone()
        };
        no_map.place_map = None;
        let mut bytes = no_map.to_bytes().unwrap();
        bytes.truncate(bytes.len() - 8);
        bytes.extend(postcard::to_stdvec(&value).unwrap());
        let crc = crate::format::crc::crc32(&bytes);
        bytes.extend(crc.to_le_bytes());
        bytes
    }

    /// A file that names its building's floors is version 12: the floors
    /// are stored after the facing values, borrowed from the file; a
    /// version 11 file names none; floors that are not a building's, or
    /// that do not name the site's floor, are refused by name.
    #[test]
    fn a_building_s_floors_are_version_12() {
        use crate::pipeline::baro::Floors;
        let o = owned();
        let mut w = weights(&o);
        w.site = Some(site_on("ipin2023-track3", 0));
        w.version = w.layout_version();
        assert_eq!(w.version, 6);
        let plain = w.to_bytes().unwrap();
        let rec = Floors::encode(&[(-2, -7.0), (-1, -3.5), (0, 0.0)]);
        let mut b = w.clone();
        b.floors = Some(Floors { records: &rec });
        assert_eq!(b.layout_version(), 12);
        b.version = 12;
        let v12 = b.to_bytes().unwrap();
        let back = Weights::from_bytes(&v12).unwrap();
        assert_eq!(back, b);
        assert!(v12
            .as_ptr_range()
            .contains(&back.floors.unwrap().records.as_ptr()));
        // The same file at version 11 names no floors.
        let mut v11 = w.clone();
        v11.version = 11;
        assert_eq!(
            Weights::from_bytes(&v11.to_bytes().unwrap())
                .unwrap()
                .floors,
            None
        );
        assert!(v12.len() > plain.len());
        for bad in [
            Floors::encode(&[(0, 0.0), (-1, -3.5)]),
            Floors::encode(&[(-1, -1.0), (0, 0.0)]),
            Floors::encode(&[(-2, -7.0), (-1, f32::NAN), (0, 0.0)]),
            Floors::encode(&[(1, 3.5), (2, 7.0)]),
            rec[..7].to_vec(),
        ] {
            let mut f = b.clone();
            f.floors = Some(Floors { records: &bad });
            assert_eq!(
                Weights::from_bytes(&f.to_bytes().unwrap()),
                Err(WeightError::Shape("floors")),
                "{bad:?}"
            );
        }
        // A site that names no floor cannot say which floor the file maps.
        let mut f = b.clone();
        f.site = Some(Site {
            floor: None,
            ..f.site.unwrap()
        });
        assert_eq!(
            Weights::from_bytes(&f.to_bytes().unwrap()),
            Err(WeightError::Shape("floors"))
        );
    }

    /// Where a building's floors connect is version 14: points after the
    /// packed grids, borrowed from the file; refused without floors
    /// (`Shape("connectors")`), and empty, cut short, too many, not finite
    /// or beyond the frame (`BadValue("connectors")`); the nearest within
    /// reach is the one a walker changed floor at.
    #[test]
    fn a_building_s_connectors_are_version_14() {
        use crate::pipeline::baro::Floors;
        let o = owned();
        let mut w = weights(&o);
        w.site = Some(site_on("magloc-sim", 0));
        let rec = Floors::encode(&[(0, 0.0), (1, 3.5)]);
        w.floors = Some(Floors { records: &rec });
        w.version = w.layout_version();
        assert_eq!(w.version, 12);
        let pts = Connectors::encode(&[[22.8, 17.8], [-3.0, 40.0]]);
        let mut c = w.clone();
        c.connectors = Some(Connectors { records: &pts });
        assert_eq!(c.layout_version(), 14);
        c.version = 14;
        let v14 = c.to_bytes().unwrap();
        let back = Weights::from_bytes(&v14).unwrap();
        assert_eq!(back, c);
        let got = back.connectors.unwrap();
        assert!(v14.as_ptr_range().contains(&got.records.as_ptr()));
        assert_eq!(got.len(), 2);
        assert_eq!(got.get(1), Some([-3.0, 40.0]));
        // The nearest within reach, or none beyond it.
        assert_eq!(got.nearest([20.0, 15.0]), Some([22.8, 17.8]));
        assert_eq!(got.nearest([0.0, 35.0]), Some([-3.0, 40.0]));
        assert_eq!(got.nearest([40.0, 40.0]), None);
        // Version 13 of the same file has no place for them.
        let mut v13 = c.clone();
        v13.version = 13;
        assert_eq!(
            Weights::from_bytes(&v13.to_bytes().unwrap())
                .unwrap()
                .connectors,
            None
        );
        let mut none = c.clone();
        none.floors = None;
        assert_eq!(
            Weights::from_bytes(&none.to_bytes().unwrap()),
            Err(WeightError::Shape("connectors"))
        );
        let many = Connectors::encode(&std::vec![[1.0, 1.0]; MAX_CONNECTORS + 1]);
        for bad in [
            std::vec::Vec::new(),
            pts[..12].to_vec(),
            many,
            Connectors::encode(&[[f32::NAN, 0.0]]),
            Connectors::encode(&[[0.0, f32::INFINITY]]),
            Connectors::encode(&[[2.0e6, 0.0]]),
        ] {
            let mut f = c.clone();
            f.connectors = Some(Connectors { records: &bad });
            assert_eq!(
                Weights::from_bytes(&f.to_bytes().unwrap()),
                Err(WeightError::BadValue("connectors")),
                "{bad:?}"
            );
        }
    }

    /// A building's file is version 13: steps on stairs and the other
    /// floors' maps, each a weight file of its own, are stored after the
    /// floors and borrowed from the file; a floor's file that is not of
    /// the building, of another frame, with a network or storeys of its
    /// own, or cut short is refused by name.
    #[test]
    fn a_building_s_other_floors_and_stairs_are_version_13() {
        use crate::pipeline::baro::{Climb, Floors};
        use crate::pipeline::placefilter::tests::{corridor, map};
        let o = owned();
        let net = weights(&o);
        let (c0, c2) = (corridor(12), corridor(7));
        let site = |floor| site_on("ipin2023-track3", floor);
        let mut home = Weights {
            images: None,
            levels: None,
            embedding: Matrix::EMPTY,
            head: Head::None,
            path_map: None,
            place_map: Some(map(&c0)),
            site: Some(site(0)),
            ..net.clone()
        };
        home.features.step = 50;
        home.features.window_len = 350;
        let mut other = home.clone();
        other.place_map = Some(map(&c2));
        other.site = Some(site(-2));
        other.version = other.layout_version();
        let file = |w: &Weights<'_>| w.to_bytes().unwrap();
        let f2 = file(&other);
        let rec = Floors::encode(&[(-2, -7.0), (-1, -3.5), (0, 0.0)]);
        home.floors = Some(Floors { records: &rec });
        assert_eq!(home.layout_version(), 12);
        home.climb = Some(Climb {
            flat_sigma_mps: 0.05,
        });
        assert_eq!(home.layout_version(), 13);
        let packed = Storeys::encode(std::slice::from_ref(&f2));
        home.storeys = Some(Storeys { files: &packed });
        home.version = home.layout_version();
        assert_eq!(home.version, 13);
        let v13 = file(&home);
        let back = Weights::from_bytes(&v13).unwrap();
        assert_eq!(back, home);
        let s = back.storeys.unwrap();
        assert_eq!(s.len(), 1);
        let floor2 = s.find(-2).unwrap();
        assert_eq!(floor2.place_map, other.place_map);
        assert!(v13
            .as_ptr_range()
            .contains(&floor2.place_map.unwrap().next.as_ptr()));
        assert_eq!(s.find(-1), None);
        assert_eq!(s.find(0), None);
        // Both floors fit the board's work area.
        crate::pipeline::locator::BoardLocator::fits(&back).unwrap();
        // A version 12 file holds neither.
        let mut v12 = home.clone();
        (v12.storeys, v12.climb, v12.version) = (None, None, 12);
        let v12 = file(&v12);
        let v12 = Weights::from_bytes(&v12).unwrap();
        assert_eq!((v12.storeys, v12.climb), (None, None));

        let refused = |w: &Weights<'_>, e: WeightError| {
            assert_eq!(Weights::from_bytes(&file(w)), Err(e));
        };
        let with = |files: &[Vec<u8>], check: &dyn Fn(&Weights<'_>)| {
            let packed = Storeys::encode(files);
            let mut w = home.clone();
            w.storeys = Some(Storeys { files: &packed });
            check(&w);
        };
        // A floor the building does not name, its own floor again, twice
        // the same floor.
        for floor in [1, 0] {
            let mut o = other.clone();
            o.site = Some(site(floor));
            with(&[file(&o)], &|w| {
                refused(w, WeightError::BadValue("storeys.floor"))
            });
        }
        with(&[f2.clone(), f2.clone()], &|w| {
            refused(w, WeightError::BadValue("storeys.floor"))
        });
        // Another frame.
        let mut o = other.clone();
        o.origin = Some(Geodetic { lat: 1.0, lon: 2.0 });
        with(&[file(&o)], &|w| {
            refused(w, WeightError::BadValue("storeys.origin"))
        });
        let mut o = other.clone();
        o.features.step = 25;
        with(&[file(&o)], &|w| {
            refused(w, WeightError::BadValue("storeys.features"))
        });
        // A network's file, with no map.
        let mut o = net.clone();
        o.site = Some(site(-2));
        o.version = o.layout_version();
        with(&[file(&o)], &|w| {
            refused(w, WeightError::Shape("storeys.map"))
        });
        // A floor's file with storeys of its own.
        let mut plain0 = home.clone();
        (plain0.floors, plain0.climb, plain0.storeys) = (None, None, None);
        plain0.version = plain0.layout_version();
        let inner = Storeys::encode(&[file(&plain0)]);
        let mut o = other.clone();
        (o.floors, o.storeys) = (
            Some(Floors { records: &rec }),
            Some(Storeys { files: &inner }),
        );
        o.version = 13;
        with(&[file(&o)], &|w| {
            refused(w, WeightError::Shape("storeys.map"))
        });
        // Cut short: a length past the end, a flipped byte (its own CRC).
        let mut cut = Storeys::encode(std::slice::from_ref(&f2));
        cut.truncate(cut.len() - 3);
        let mut w = home.clone();
        w.storeys = Some(Storeys { files: &cut });
        refused(&w, WeightError::Shape("storeys"));
        let mut flipped = f2.clone();
        flipped[20] ^= 1;
        with(&[flipped], &|w| {
            assert!(matches!(
                Weights::from_bytes(&file(w)),
                Err(WeightError::BadCrc { .. })
            ))
        });
        // Beside a network (a building of localisers).
        let mut w = home.clone();
        (w.head, w.embedding, w.images, w.levels) =
            (net.head, net.embedding, net.images, net.levels);
        (w.place_map, w.features) = (None, net.features.clone());
        refused(&w, WeightError::Shape("storeys"));
        // No storeys without the building's floors, nor an empty list;
        // steps on stairs only with floors, and a spread in range.
        let mut w = home.clone();
        w.floors = None;
        w.climb = None;
        refused(&w, WeightError::Shape("storeys"));
        let mut w = home.clone();
        w.storeys = Some(Storeys { files: &[] });
        refused(&w, WeightError::Shape("storeys"));
        let mut w = home.clone();
        (w.floors, w.storeys) = (None, None);
        refused(&w, WeightError::Shape("climb"));
        for bad in [0.0, -0.1, 2.0, f32::NAN] {
            let mut w = home.clone();
            w.climb = Some(Climb {
                flat_sigma_mps: bad,
            });
            refused(&w, WeightError::BadValue("climb.flat_sigma_mps"));
        }
    }

    /// A floor map with packed grids is version 13: the packed grids
    /// stored after the storeys, borrowed; a file without a floor map
    /// that stores some is refused by name.
    #[test]
    fn a_floor_map_s_packed_grids_are_version_13() {
        use crate::pipeline::floormap::{tests as fm, PackedGrids};
        let o = owned();
        let net = weights(&o);
        let b = fm::bytes();
        let dense = fm::map(&b);
        let grids = PackedGrids::of(&dense).unwrap();
        let mut w = Weights {
            images: None,
            levels: None,
            embedding: Matrix::EMPTY,
            head: Head::None,
            path_map: None,
            floor_map: Some(dense),
            ..net.clone()
        };
        w.version = w.layout_version();
        assert!(w.version < 13);
        Weights::from_bytes(&w.to_bytes().unwrap()).unwrap();
        w.floor_map = Some(grids.view(dense));
        assert_eq!(w.layout_version(), 13);
        w.version = 13;
        let v13 = w.to_bytes().unwrap();
        let back = Weights::from_bytes(&v13).unwrap();
        assert_eq!(back, w);
        let p = back.floor_map.unwrap().packed.unwrap();
        assert!(v13.as_ptr_range().contains(&p.runs.as_ptr()));
        // Packed grids with no floor map to hold them.
        let mut bytes = Vec::new();
        let mut none = w.clone();
        none.floor_map = None;
        let c = crate::pipeline::placefilter::tests::corridor(4);
        none.place_map = Some(crate::pipeline::placefilter::tests::map(&c));
        none.features.step = 50;
        none.features.window_len = 350;
        // Version 13 with a climb, so that the packed grids' place is
        // written (None) last.
        let rec = crate::pipeline::baro::Floors::encode(&[(0, 0.0)]);
        let source = std::string::String::from("x");
        none.site = Some(Site {
            source: &source,
            floor: Some(0),
            area: [0.0, 0.0, 1.0, 1.0],
        });
        none.floors = Some(crate::pipeline::baro::Floors { records: &rec });
        none.climb = Some(crate::pipeline::baro::Climb {
            flat_sigma_mps: 0.05,
        });
        none.version = none.layout_version();
        assert_eq!(none.version, 13);
        Weights::from_bytes(&none.to_bytes().unwrap()).unwrap();
        let plain = none.to_bytes().unwrap();
        // Its last field (None) swapped for the packed grids' bytes.
        bytes.extend_from_slice(&plain[..plain.len() - 5]);
        bytes.extend(postcard::to_stdvec(&Some(p)).unwrap());
        let crc = crate::format::crc::crc32(&bytes);
        bytes.extend(crc.to_le_bytes());
        assert_eq!(
            Weights::from_bytes(&bytes),
            Err(WeightError::Shape("floor_map.packed"))
        );
    }

    #[test]
    fn a_site_is_version_6_and_a_file_without_one_keeps_its_bytes() {
        let o = owned();
        let mut w = weights(&o);
        w.version = w.layout_version();
        let plain = w.to_bytes().unwrap();
        let source = std::string::String::from("ipin2023-track3");
        let site = Site {
            source: &source,
            floor: Some(-2),
            area: [-3.5, 0.0, 40.25, 12.0],
        };
        w.site = Some(site);
        assert_eq!(w.layout_version(), 6);
        w.version = 6;
        let v6 = w.to_bytes().unwrap();
        let back = Weights::from_bytes(&v6).unwrap();
        assert_eq!(back, w);
        // Borrowed from the file's bytes, like every slice.
        assert!(v6
            .as_ptr_range()
            .contains(&back.site.unwrap().source.as_ptr()));
        assert_eq!(site.distance_outside([0.0, 5.0]), 0.0);
        assert_eq!(site.distance_outside([43.25, 16.0]), 5.0);
        // The contents are the older file's, then no turns, then the site.
        assert_eq!(v6[9..plain.len() - 4], plain[9..plain.len() - 4]);
        // Without a site, a version 6 file is the older layout, a `None`
        // for the turns and one for the site.
        w.site = None;
        let empty = w.to_bytes().unwrap();
        assert_eq!(empty.len(), plain.len() + 2);
        assert_eq!(Weights::from_bytes(&empty).unwrap().site, None);
        // An area that is not one is named.
        for area in [
            [f32::NAN, 0.0, 1.0, 1.0],
            [2.0, 0.0, 1.0, 1.0],
            [0.0, 0.0, 1.0, 1e9],
        ] {
            w.site = Some(Site { area, ..site });
            assert_eq!(
                Weights::from_bytes(&w.to_bytes().unwrap()),
                Err(WeightError::BadValue("site.area"))
            );
        }
        // In a version 5 file the same bytes are trailing.
        w.site = Some(site);
        w.version = 5;
        let mut body = w.to_bytes().unwrap();
        body.truncate(body.len() - 4);
        body.extend(postcard::to_stdvec(&Some(site)).unwrap());
        let crc = crate::format::crc::crc32(&body);
        body.extend(crc.to_le_bytes());
        assert_eq!(Weights::from_bytes(&body), Err(WeightError::TrailingBytes));
    }

    #[test]
    fn unknown_version_and_bad_shapes_are_named() {
        let o = owned();
        let mut w = weights(&o);
        w.version = VERSION + 1;
        let bytes = w.to_bytes().unwrap();
        assert_eq!(
            Weights::from_bytes(&bytes),
            Err(WeightError::UnsupportedVersion(VERSION + 1))
        );
        // A consistent file (CRC right) whose embedding does not match its inputs.
        let mut w = weights(&o);
        w.embedding.inputs -= 1;
        let (i, out, wt, b, s) = &o.mats[2];
        let short = &wt[..(*i as usize - 1) * *out as usize];
        w.embedding = Matrix {
            inputs: i - 1,
            outputs: *out,
            weights: short,
            bias: b,
            scales: s,
        };
        let bytes = w.to_bytes().unwrap();
        assert_eq!(
            Weights::from_bytes(&bytes),
            Err(WeightError::Shape("embedding"))
        );
        let mut w = weights(&o);
        w.embedding_q.scale = f32::NAN;
        assert_eq!(w.check(), Err(WeightError::BadValue("embedding_q")));
        let mut w = weights(&o);
        w.features.window_len = 4;
        assert!(matches!(w.check(), Err(WeightError::Features(_))));
    }

    #[test]
    fn a_path_map_round_trips_and_its_faults_are_named() {
        use crate::pipeline::pathfilter::{Params, PathMap};
        let o = owned();
        let n = 16usize;
        let pos: Vec<u8> = (0..2 * n).flat_map(|i| (i as i16).to_le_bytes()).collect();
        let field = std::vec![0u8; 4 * n];
        let last = std::vec![0u8, 0x80];
        let mut counts = std::vec![0u8; n];
        counts[3] = 1;
        let jumps = 9u16.to_le_bytes();
        let map = PathMap {
            params: Params {
                block: 10,
                sigma: 0.7,
                moves: [0.25, 0.5, 0.15, 0.1],
                p_jump: 0.02,
                start_sigma_m: 3.0,
                fix_sigma_m: 6.0,
                mode_radius_m: 4.0,
                bias_tau_s: 30.0,
                bias_max: 8.0,
                mean: [20.0, -30.0],
                std: [3.0, 3.0],
            },
            pos: &pos,
            field: &field,
            last: &last,
            jump_count: &counts,
            jumps: &jumps,
            turn: None,
        };
        let mut w = weights(&o);
        w.path_map = Some(map);
        let bytes = w.to_bytes().unwrap();
        let back = Weights::from_bytes(&bytes).unwrap();
        assert_eq!(back, w);
        assert!(bytes
            .as_ptr_range()
            .contains(&back.path_map.unwrap().pos.as_ptr()));
        // Blocks that do not divide the window's step.
        let mut bad = map;
        bad.params.block = 3;
        w.path_map = Some(bad);
        assert_eq!(w.check(), Err(WeightError::BadValue("path_map.block")));
        // A jump to a node that is not there, in a file with a right CRC.
        let out_of_range = 16u16.to_le_bytes();
        w.path_map = Some(PathMap {
            jumps: &out_of_range,
            ..map
        });
        let bytes = w.to_bytes().unwrap();
        assert_eq!(
            Weights::from_bytes(&bytes),
            Err(WeightError::Shape("path_map"))
        );
        // Turns: a version 5 file, its rates borrowed from the bytes; the
        // file without them keeps version 3's bytes.
        w.path_map = Some(map);
        assert_eq!(w.layout_version(), 3);
        let v3 = w.to_bytes().unwrap();
        let rate: Vec<u8> = (0..n).flat_map(|i| (i as i16 * 50).to_le_bytes()).collect();
        let turn = Turn {
            sigma: 0.1,
            blocks: 3,
            rate: &rate,
        };
        w.path_map = Some(PathMap {
            turn: Some(turn),
            ..map
        });
        assert_eq!(w.layout_version(), 5);
        w.version = 5;
        let v5 = w.to_bytes().unwrap();
        let back = Weights::from_bytes(&v5).unwrap();
        assert_eq!(back, w);
        let t = back.path_map.unwrap().turn.unwrap();
        assert!(v5.as_ptr_range().contains(&t.rate.as_ptr()));
        assert_eq!(t.at(3), 150.0 / 1024.0);
        // Version 5 without turns is version 3's layout and a `None`.
        w.path_map = Some(map);
        let plain = w.to_bytes().unwrap();
        assert_eq!(plain.len(), v3.len() + 1);
        // The version (one byte after the magic) differs, nothing else.
        assert_eq!(plain[9..plain.len() - 5], v3[9..v3.len() - 4]);
        assert_eq!(Weights::from_bytes(&plain).unwrap().path_map, Some(map));
        // Turns of the wrong length, a deviation that is not positive,
        // turns with no path map: named, in files with a right CRC.
        let short = &rate[..rate.len() - 2];
        for (t, want) in [
            (
                Turn {
                    rate: short,
                    ..turn
                },
                WeightError::Shape("path_map.turn"),
            ),
            (
                Turn { sigma: 0.0, ..turn },
                WeightError::BadValue("path_map.turn.sigma"),
            ),
            (
                Turn {
                    sigma: f32::NAN,
                    ..turn
                },
                WeightError::BadValue("path_map.turn.sigma"),
            ),
            (
                Turn { blocks: 0, ..turn },
                WeightError::BadValue("path_map.turn.blocks"),
            ),
        ] {
            w.path_map = Some(PathMap {
                turn: Some(t),
                ..map
            });
            assert_eq!(Weights::from_bytes(&w.to_bytes().unwrap()), Err(want));
        }
        let mut body = {
            w.path_map = None;
            let b = w.to_bytes().unwrap();
            b[..b.len() - 5].to_vec()
        };
        body.extend(postcard::to_stdvec(&Some(turn)).unwrap());
        let crc = crate::format::crc::crc32(&body);
        body.extend(crc.to_le_bytes());
        assert_eq!(
            Weights::from_bytes(&body),
            Err(WeightError::Shape("path_map.turn"))
        );
    }
}
