//! The place filter: a hidden Markov model over a map of places and the
//! direction of travel through them; the same code on the board and on the
//! host.
//!
//! The survey is stored as *places* (a place every `spacing` metres along
//! each survey walk, the visits of any walk and direction that are the same
//! place pooled) joined by edges that can be walked both ways. A state is
//! a place and the neighbour the walker is heading to: an entry of the
//! place's adjacency list, so that the states are the map's edges, each in
//! both directions, and the map grows with the metres of corridor, not with
//! how long the survey walked.
//!
//! Every block of readings moves the mass on by 0 to 3 places (a
//! discretised Gaussian about the distance the walker is expected to have
//! gone, in places), onwards through each place's other neighbours (a dead
//! end turns the walker round), and lets a little of it turn round where it
//! is. It weighs each state by its place's field (`|m_h|`, `m_z`, world
//! frame, standardised, after the walk's own offset, as the path filter
//! does) and by the turn the survey made there in that direction of travel
//! (the world-frame gyroscope's vertical rate averaged over the last
//! [`crate::pipeline::pathfilter::Turn::blocks`] blocks; a direction the
//! survey never walked takes the other direction's turn ahead of the place,
//! negated, which is what walking it backwards gives).
//!
//! Beside the places, one more state: off the map ([`OffMap`]), carried by
//! the steps' dead reckoning.
//!
//! The map is borrowed from a weight file (little-endian integers, checked
//! by [`PlaceMap::check`]); the belief is an `f32` slice of one value per
//! state (with two more as scratch) and an [`OffMap`], all the caller's.
//! Nothing allocates, nothing panics.

use serde::{Deserialize, Serialize};

use crate::pipeline::pathfilter::{
    dist2, follow_offset, i16_at, normalise, positive, standardised, FIELD_SCALE, MAX_TURN_BLOCKS,
    POS_SCALE, TURN_SCALE,
};
pub use crate::pipeline::pathfilter::{Block, BlockMean, MapError, TurnHistory};
use crate::pipeline::pdr::{PdrParams, StepDetector};

/// The filter's parameters, as the trainer chose them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct PlaceParams {
    /// Readings per update.
    pub block: u16,
    /// Blocks the turn rates are averaged over, 1 to [`MAX_TURN_BLOCKS`].
    pub turn_blocks: u8,
    /// Metres between places along an edge, on average.
    pub hop_m: f32,
    /// The walker's expected speed where no step tells, metres a second.
    pub speed_mps: f32,
    /// The step model ([`Progress`]); a step length of 0: no steps, the
    /// expected speed alone moves the belief (a robot's wheels, a trace
    /// without an accelerometer).
    pub pdr: PdrParams,
    /// Time constant of the speed followed from the steps, seconds.
    pub speed_tau_s: f32,
    /// Concentration of the steps' heading about a state's direction of
    /// travel (0: the heading is not weighed).
    pub heading_kappa: f32,
    /// The off-map state's likelihood, a constant against a place's 1 for
    /// a perfect match; it adds to `off_rel`'s share (both 0: no off-map
    /// state, [`PlaceParams::has_off_map`]).
    pub off_like: f32,
    /// The off-map state's likelihood as a share of the mean of every
    /// state's likelihood in the block: a walker off the map matches the
    /// field and the turns as well as a state drawn at random does (0:
    /// `off_like` alone, every file before version 10). Not in the serde
    /// layout: the weight file carries it after the maps
    /// (`crate::format::weights`).
    #[serde(skip)]
    pub off_rel: f32,
    /// Probability per block of leaving the map, and of coming back.
    pub p_leave: f32,
    /// (see `p_leave`)
    pub p_enter: f32,
    /// Standard deviation of where the walker comes back onto the map
    /// about the off-map position, metres.
    pub enter_sigma_m: f32,
    /// Standard deviation of the places about the steps' track, per
    /// block, metres, at the last sure place (0: not weighed); it grows by
    /// [`TRACK_GROWTH`] of the distance walked since.
    pub track_sigma_m: f32,
    /// Standard deviation of the distance gone in a block, as a share of
    /// the expected distance, and its floor in places.
    pub progress_spread: f32,
    /// Probability per block of turning round where one is.
    pub p_turn_round: f32,
    /// Standard deviation of a place's standardised field.
    pub sigma: f32,
    /// Standard deviation of a block's averaged turn rate about a state's,
    /// rad/s.
    pub turn_sigma: f32,
    /// Standard deviation of the start position, metres.
    pub start_sigma_m: f32,
    /// Standard deviation of the network's position, metres.
    pub fix_sigma_m: f32,
    /// The estimate averages the places this near the most probable one.
    pub mode_radius_m: f32,
    /// Where a state puts the walker along the stretch from its place to
    /// the one it heads to: 0.5 halfway (every file before version 9), 1
    /// at that place ([`PlaceMap::state_pos`]). Not in the serde layout:
    /// the weight file carries it after the maps
    /// (`crate::format::weights`).
    #[serde(skip, default = "halfway")]
    pub state_at: f32,
    /// Time constant of the walk's field offset, seconds (0: off).
    pub bias_tau_s: f32,
    /// Largest offset followed, in the field's own unit.
    pub bias_max: f32,
    /// Mean of `|m_h|` and `m_z` over the map (the standardisation).
    pub mean: [f32; 2],
    /// Their standard deviations.
    pub std: [f32; 2],
}

/// [`PlaceParams::state_at`] of a file before version 9: halfway.
pub const HALFWAY: f32 = 0.5;

fn halfway() -> f32 {
    HALFWAY
}

impl PlaceParams {
    /// Whether the filter has an off-map state ([`OffMap`]).
    pub fn has_off_map(&self) -> bool {
        self.off_like > 0.0 || self.off_rel > 0.0
    }
}

/// A map of places, borrowed from a weight file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlaceMap<'a> {
    /// The parameters.
    pub params: PlaceParams,
    /// `x, y` per place, `i16` decimetres.
    #[serde(borrow)]
    pub pos: &'a [u8],
    /// `|m_h|, m_z` per place, standardised, `i16` in 1/1024ths.
    #[serde(borrow)]
    pub field: &'a [u8],
    /// The first state of each place and one past the last state, `u16`
    /// (`places + 1` values, the first 0, never decreasing).
    #[serde(borrow)]
    pub first: &'a [u8],
    /// The neighbours, `u16` place indices, place after place: one state
    /// each (at the place, heading to that neighbour).
    #[serde(borrow)]
    pub next: &'a [u8],
    /// The turn rate per state, `i16` in 1/1024ths of a rad/s.
    #[serde(borrow)]
    pub turn: &'a [u8],
}

/// The `i`-th `u16` of `b`, as an index.
fn u16_at(b: &[u8], i: usize) -> usize {
    usize::from(crate::pipeline::pathfilter::u16_at(b, i))
}

/// The steps' smoothed heading vector must be at least this long (steps
/// that agree) to be weighed.
pub const HEADING_AGREEMENT: f32 = 0.3;
/// ... and the walker going at least this fast, m/s.
pub const HEADING_SPEED_MPS: f32 = 0.2;
/// The share of a new step's heading in the smoothed one.
pub const HEADING_SMOOTHING: f32 = 0.3;

/// The smallest floor of a place recogniser's likelihood
/// ([`PlaceMap::recognise`]).
pub const MIN_RECOGNISE_FLOOR: f32 = 1e-6;

/// The most places a block may move the walker on.
pub const MAX_HOPS: usize = 3;

impl PlaceMap<'_> {
    /// Number of places.
    pub fn places(&self) -> usize {
        (self.first.len() / 2).saturating_sub(1)
    }

    /// Place `i`'s states: at `i`, heading to each of its neighbours.
    fn states_of(&self, i: usize) -> core::ops::Range<usize> {
        u16_at(self.first, i)..u16_at(self.first, i + 1)
    }

    /// Number of states (one value of the belief each).
    pub fn len(&self) -> usize {
        self.next.len() / 2
    }

    /// Whether the map has no state (refused by [`PlaceMap::check`]).
    pub fn is_empty(&self) -> bool {
        self.next.is_empty()
    }

    /// Place `i`'s position, metres.
    pub fn pos(&self, i: usize) -> [f32; 2] {
        [
            f32::from(i16_at(self.pos, 2 * i)) / POS_SCALE,
            f32::from(i16_at(self.pos, 2 * i + 1)) / POS_SCALE,
        ]
    }

    fn field(&self, i: usize) -> [f32; 2] {
        [
            f32::from(i16_at(self.field, 2 * i)) / FIELD_SCALE,
            f32::from(i16_at(self.field, 2 * i + 1)) / FIELD_SCALE,
        ]
    }

    /// State `s`'s turn rate, rad/s.
    pub fn turn(&self, s: usize) -> f32 {
        f32::from(i16_at(self.turn, s)) / TURN_SCALE
    }

    /// Checks every length against the place and state counts, every
    /// neighbour (in range, not the place itself, and listing the place
    /// back), and every parameter.
    ///
    /// # Errors
    /// [`MapError::Shape`] (`"place_map"`) or [`MapError::BadValue`]
    /// naming the parameter.
    pub fn check(&self) -> Result<(), MapError> {
        let n = self.places();
        let shape = Err(MapError::Shape("place_map"));
        if self.first.len() % 2 != 0 || n == 0 || n >= usize::from(u16::MAX) {
            return shape;
        }
        let states = self.len();
        if u16_at(self.first, 0) != 0
            || u16_at(self.first, n) != states
            || (0..n).any(|i| u16_at(self.first, i) > u16_at(self.first, i + 1))
        {
            return shape;
        }
        if states == 0
            || self.pos.len() != 4 * n
            || self.field.len() != 4 * n
            || self.next.len() != 2 * states
            || self.turn.len() != 2 * states
        {
            return shape;
        }
        for i in 0..n {
            for s in self.states_of(i) {
                let j = u16_at(self.next, s);
                if j >= n || j == i || self.state(j, i).is_none() {
                    return shape;
                }
            }
        }
        let p = &self.params;
        if p.block == 0 {
            return Err(MapError::BadValue("place_map.block"));
        }
        if !(1..=MAX_TURN_BLOCKS).contains(&usize::from(p.turn_blocks)) {
            return Err(MapError::BadValue("place_map.turn_blocks"));
        }
        for (name, v) in [
            ("place_map.hop_m", p.hop_m),
            ("place_map.speed_mps", p.speed_mps),
            ("place_map.progress_spread", p.progress_spread),
            ("place_map.sigma", p.sigma),
            ("place_map.turn_sigma", p.turn_sigma),
            ("place_map.start_sigma_m", p.start_sigma_m),
            ("place_map.fix_sigma_m", p.fix_sigma_m),
            ("place_map.mode_radius_m", p.mode_radius_m),
            ("place_map.std", p.std[0]),
            ("place_map.std", p.std[1]),
        ] {
            if !positive(v) {
                return Err(MapError::BadValue(name));
            }
        }
        if !(p.mean[0].is_finite() && p.mean[1].is_finite()) {
            return Err(MapError::BadValue("place_map.mean"));
        }
        if (p.pdr.step_m != 0.0 && p.pdr.invalid().is_some())
            || p.pdr.invalid_stored_apart().is_some()
        {
            return Err(MapError::BadValue("place_map.pdr"));
        }
        if !positive(p.speed_tau_s) {
            return Err(MapError::BadValue("place_map.speed_tau_s"));
        }
        if !(p.heading_kappa.is_finite() && p.heading_kappa >= 0.0) {
            return Err(MapError::BadValue("place_map.heading_kappa"));
        }
        for (name, v) in [
            ("place_map.off_like", p.off_like),
            ("place_map.p_leave", p.p_leave),
            ("place_map.p_enter", p.p_enter),
        ] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return Err(MapError::BadValue(name));
            }
        }
        if !positive(p.enter_sigma_m) {
            return Err(MapError::BadValue("place_map.enter_sigma_m"));
        }
        if !(p.track_sigma_m.is_finite() && p.track_sigma_m >= 0.0) {
            return Err(MapError::BadValue("place_map.track_sigma_m"));
        }
        if !(p.off_rel.is_finite() && (0.0..=MAX_OFF_REL).contains(&p.off_rel)) {
            return Err(MapError::BadValue("place_map.off_rel"));
        }
        if !(p.p_turn_round.is_finite() && (0.0..1.0).contains(&p.p_turn_round)) {
            return Err(MapError::BadValue("place_map.p_turn_round"));
        }
        if !(p.bias_tau_s.is_finite() && p.bias_tau_s >= 0.0) {
            return Err(MapError::BadValue("place_map.bias_tau_s"));
        }
        if !(p.bias_max.is_finite() && p.bias_max >= 0.0) {
            return Err(MapError::BadValue("place_map.bias_max"));
        }
        if !(p.state_at.is_finite() && (0.0..=1.0).contains(&p.state_at)) {
            return Err(MapError::BadValue("place_map.state_at"));
        }
        Ok(())
    }

    /// The state at place `i` heading to `j`, if they are neighbours.
    pub fn state(&self, i: usize, j: usize) -> Option<usize> {
        self.states_of(i).find(|&s| u16_at(self.next, s) == j)
    }

    /// Every state in order with its place: `(state, place)`.
    fn each(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        (0..self.places()).flat_map(move |i| self.states_of(i).map(move |s| (s, i)))
    }

    /// The belief at the start: a Gaussian of `start_sigma_m` about
    /// `start` over the states' places (both ways alike), or uniform
    /// without one; the walk's offset zeroed; the off-map state at the
    /// start with [`OFF_AT_START`] of the mass (none without a start).
    pub fn start(
        &self,
        p: &mut [f32],
        bias: &mut [f32; 2],
        off: &mut OffMap,
        start: Option<[f32; 2]>,
    ) {
        let s2 = 2.0 * self.params.start_sigma_m * self.params.start_sigma_m;
        let n = self.len();
        for (s, i) in self.each() {
            p[s] = match start {
                Some(start) => libm::expf(-dist2(self.pos(i), start) / s2),
                None => 1.0,
            };
        }
        normalise(&mut p[..n]);
        *bias = [0.0; 2];
        *off = OffMap::default();
        if let (Some(at), true) = (start, self.params.has_off_map()) {
            off.mass = OFF_AT_START;
            off.pos = at;
            off.placed = true;
            p[..n].iter_mut().for_each(|v| *v *= 1.0 - OFF_AT_START);
        }
    }

    /// The length of the steps' smoothed heading vector where it is to be
    /// weighed (the walker going, the steps agreeing, a concentration set).
    fn heading_norm(&self, heading: [f32; 2], speed: f32) -> Option<f32> {
        let hn = libm::sqrtf(heading[0] * heading[0] + heading[1] * heading[1]);
        (self.params.heading_kappa > 0.0 && hn > HEADING_AGREEMENT && speed > HEADING_SPEED_MPS)
            .then_some(hn)
    }

    /// How well state `s` (at a place at `a`) goes the way the steps'
    /// heading says, `hn` its length ([`PlaceMap::heading_norm`]; 1 where
    /// None).
    fn heading_weight(&self, s: usize, a: [f32; 2], heading: [f32; 2], hn: Option<f32>) -> f32 {
        let Some(hn) = hn else {
            return 1.0;
        };
        let c = self.pos(u16_at(self.next, s));
        let d = [c[0] - a[0], c[1] - a[1]];
        let l = libm::sqrtf(d[0] * d[0] + d[1] * d[1]);
        if l > 0.0 {
            let cos = (heading[0] * d[0] + heading[1] * d[1]) / (l * hn);
            libm::expf(self.params.heading_kappa * (cos - 1.0)) + 1e-2
        } else {
            1.0
        }
    }

    /// The off-map state's block: it goes on by the steps; a share
    /// `p_leave` of the map's mass leaves the map, a share `p_enter` of its
    /// own comes back onto the states near it going its way. (Where it is
    /// is dead reckoning from the last place the belief was sure of:
    /// [`PlaceMap::step`] puts it there.)
    /// `near` (one value a state) is scratch.
    #[allow(clippy::too_many_arguments)]
    fn off_map(
        &self,
        p: &mut [f32],
        near: &mut [f32],
        off: &mut OffMap,
        speed: f32,
        dt: f32,
        heading: [f32; 2],
        hn: Option<f32>,
    ) {
        let par = &self.params;
        let norm = libm::sqrtf(heading[0] * heading[0] + heading[1] * heading[1]);
        if norm > 1e-6 {
            let d = speed * dt / norm;
            off.pos[0] += d * heading[0];
            off.pos[1] += d * heading[1];
            off.walked += speed * dt;
        }
        if !off.placed {
            return;
        }
        let mut out = 0.0f32;
        for v in p[..self.len()].iter_mut() {
            let m = *v * par.p_leave;
            *v -= m;
            out += m;
        }
        // The mass coming back goes to the states near the off-map
        // position that go its way.
        let w = 0.5 / (par.enter_sigma_m * par.enter_sigma_m);
        let mut total = 0.0f32;
        for i in 0..self.places() {
            // A place's position and its Gaussian read once for its
            // states. Six spreads and more away, a state takes no mass
            // back (its share would be under 2e-8 of the nearest's) and
            // its heading is not weighed: the board's time.
            let a = self.pos(i);
            let x = -w * dist2(a, off.pos);
            let g = (x >= ENTER_CUT).then(|| libm::expf(x));
            for s in self.states_of(i) {
                near[s] = match g {
                    None => 0.0,
                    Some(g) => g * self.heading_weight(s, a, heading, hn),
                };
                total += near[s];
            }
        }
        let mut back = off.mass * par.p_enter;
        if total > 1e-12 && back > 0.0 {
            let k = back / total;
            for (v, q) in p.iter_mut().zip(near.iter()) {
                *v += k * q;
            }
        } else {
            back = 0.0;
        }
        off.mass = off.mass - back + out;
    }

    /// The probabilities of moving on 0 to [`MAX_HOPS`] places in a block
    /// of `dt` seconds at `speed` m/s.
    pub fn moves(&self, speed: f32, dt: f32) -> [f32; MAX_HOPS + 1] {
        let par = &self.params;
        let h = speed * dt / par.hop_m;
        let sd = (par.progress_spread * h).max(0.5);
        let mut m = [0.0f32; MAX_HOPS + 1];
        let mut total = 0.0;
        for (k, v) in m.iter_mut().enumerate() {
            let d = (k as f32 - h) / sd;
            *v = libm::expf(-0.5 * d * d);
            total += *v;
        }
        m.iter_mut().for_each(|v| *v /= total);
        m
    }

    /// Moves the mass of `from` on by one place into `to` (zeroed first):
    /// from the state at `i` heading to `j` to the states at `j` heading
    /// on to its other neighbours, evenly (back to `i` at a dead end).
    fn hop(&self, from: &[f32], to: &mut [f32]) {
        to.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..self.places() {
            for s in self.states_of(i) {
                let m = from[s];
                if m < 1e-12 {
                    continue;
                }
                let on = self.states_of(u16_at(self.next, s));
                if on.len() <= 1 {
                    // A dead end: the walker turns round.
                    to[on.start] += m;
                    continue;
                }
                let share = m / (on.len() - 1) as f32;
                for t in on {
                    if u16_at(self.next, t) != i {
                        to[t] += share;
                    }
                }
            }
        }
    }

    /// One block: moves the mass of `p` (with `a` and `b` as scratch, each
    /// at least [`PlaceMap::len`] values), weighs it by the block's mean
    /// field (not standardised) after the walk's offset `bias` and by its
    /// averaged turn rate, and follows the offset over the block's `dt`
    /// seconds, in which the walker went at `speed` m/s with the steps'
    /// smoothed heading `heading` ([`Progress`]).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &self,
        p: &mut [f32],
        a: &mut [f32],
        b: &mut [f32],
        bias: &mut [f32; 2],
        off: &mut OffMap,
        block: Block,
        speed: f32,
        dt: f32,
        heading: [f32; 2],
    ) {
        let n = self.len();
        let (p, a, b) = (&mut p[..n], &mut a[..n], &mut b[..n]);
        let par = &self.params;
        let moves = self.moves(speed, dt);
        let hn = self.heading_norm(heading, speed);
        if par.has_off_map() {
            self.off_map(p, a, off, speed, dt, heading, hn);
        }
        // Turning round where one is: from heading to one neighbour to
        // heading to the others (in a corridor, the one it came from).
        if par.p_turn_round > 0.0 {
            a.copy_from_slice(p);
            for i in 0..self.places() {
                let own = self.states_of(i);
                if own.len() > 1 {
                    for s in own.clone() {
                        let m = a[s] * par.p_turn_round;
                        p[s] -= m;
                        let share = m / (own.len() - 1) as f32;
                        for t in own.clone() {
                            if t != s {
                                p[t] += share;
                            }
                        }
                    }
                }
            }
        }
        // b accumulates the moved belief; a holds the mass after k hops.
        for (v, m) in b.iter_mut().zip(p.iter()) {
            *v = m * moves[0];
        }
        for &mk in &moves[1..] {
            self.hop(p, a);
            p.copy_from_slice(a);
            for (v, m) in b.iter_mut().zip(p.iter()) {
                *v += m * mk;
            }
        }
        let raw = block.field;
        let z = standardised(raw, par.mean, par.std);
        let o = [z[0] - bias[0], z[1] - bias[1]];
        let w = 0.5 / (par.sigma * par.sigma);
        let wt = 0.5 / (par.turn_sigma * par.turn_sigma);
        // The steps' heading, where they say one (walking, and steps
        // that agree), weighs too: a von Mises weight about each state's
        // direction of travel, with a floor (a compass indoors can be far
        // off).
        // With `off_rel`, every state's likelihood is summed (the mean
        // state's is the off-map state's), else a state without mass is
        // skipped. A place's field is weighed once for its states.
        let rel = par.off_rel > 0.0;
        let mut like_sum = 0.0f32;
        for i in 0..self.places() {
            let mut fw: Option<f32> = None;
            let at = self.pos(i);
            for s in self.states_of(i) {
                let q = b[s];
                if q == 0.0 && !rel {
                    p[s] = 0.0;
                    continue;
                }
                let hw = self.heading_weight(s, at, heading, hn);
                let fl = *fw.get_or_insert_with(|| {
                    let f = self.field(i);
                    let d2 = (o[0] - f[0]) * (o[0] - f[0]) + (o[1] - f[1]) * (o[1] - f[1]);
                    libm::expf(-w * d2) + 1e-3
                });
                let dr = block.turn - self.turn(s);
                let l = fl * (libm::expf(-wt * dr * dr) + 1e-3) * hw;
                like_sum += l;
                p[s] = q * l;
            }
        }
        // The places far from where the steps have gone since the belief
        // was last sure weigh less (a Gaussian widening with the distance
        // walked, per block as a share of it): the belief does not jump
        // across the building.
        if par.has_off_map() && off.placed && par.track_sigma_m > 0.0 {
            let sd = par.track_sigma_m + TRACK_GROWTH * off.walked;
            let wk = 0.5 / (sd * sd);
            for i in 0..self.places() {
                // A place's weight once for its states (the board's time).
                let mut g = None;
                for s in self.states_of(i) {
                    if p[s] != 0.0 {
                        p[s] *= *g.get_or_insert_with(|| {
                            libm::expf(-wk * dist2(self.pos(i), off.pos)) + 1e-3
                        });
                    }
                }
            }
        }
        // The off-map state matches any field and turn alike: a constant,
        // and a share of what a state drawn at random matches.
        if par.has_off_map() {
            off.mass *= par.off_like + par.off_rel * like_sum / n as f32;
            let total = p.iter().sum::<f32>() + off.mass;
            if total > 0.0 && total.is_finite() {
                let k = 1.0 / total;
                p.iter_mut().for_each(|v| *v *= k);
                off.mass *= k;
            } else {
                normalise(p);
                off.mass = 0.0;
            }
        } else {
            normalise(p);
        }
        if par.bias_tau_s > 0.0 {
            let mut expected = [0.0f32; 2];
            let on = (1.0 - off.mass).max(1e-6);
            for i in 0..self.places() {
                let f = self.field(i);
                for s in self.states_of(i) {
                    expected[0] += p[s] * f[0] / on;
                    expected[1] += p[s] * f[1] / on;
                }
            }
            follow_offset(bias, z, expected, dt, par.bias_tau_s, par.bias_max, par.std);
        }
        if par.has_off_map() && off.mass < ANCHOR_OFF {
            let (at, sure) = self.mode(p, a);
            // The position is put where the belief is sure of only near
            // where the steps have taken it since it was last put: a
            // belief that jumps to another corridor does not drag the
            // steps' track with it.
            let r = ANCHOR_GATE_M + ANCHOR_GATE_GROWTH * off.walked;
            let near = !off.anchored || dist2(at, off.pos) <= r * r;
            if sure >= ANCHOR_SURE * (1.0 - off.mass) && near {
                off.placed = true;
                off.anchored = true;
                off.pos = at;
                off.walked = 0.0;
            }
        }
    }

    /// A block's end, as the host and the board both take it: the speed
    /// and the turn over the blocks so far from `progress` and `turns`,
    /// then, unless the walker stands still ([`Progress::still`]), one
    /// [`PlaceMap::step`] of the belief `p` (`scratch`: two values a
    /// state).
    #[allow(clippy::too_many_arguments)]
    pub fn take(
        &self,
        p: &mut [f32],
        scratch: &mut [f32],
        bias: &mut [f32; 2],
        off: &mut OffMap,
        progress: &mut Progress,
        turns: &mut TurnHistory,
        mut block: Block,
        dt: f32,
    ) {
        let speed = progress.block(&self.params, dt);
        block.turn = turns.push(block.turn, self.params.turn_blocks);
        if progress.still(&self.params) {
            // Standing still: the belief holds.
            return;
        }
        let n = self.len();
        let (a, b) = scratch[..2 * n].split_at_mut(n);
        self.step(p, a, b, bias, off, block, speed, dt, progress.heading);
    }

    /// Weighs `p` by a position estimate (the network's).
    pub fn fix(&self, p: &mut [f32], at: [f32; 2]) {
        let w = 0.5 / (self.params.fix_sigma_m * self.params.fix_sigma_m);
        for (s, i) in self.each() {
            p[s] *= libm::expf(-w * dist2(self.pos(i), at)) + 1e-6;
        }
        normalise(&mut p[..self.len()]);
    }

    /// Weighs `p` by a place recogniser's scores for a window that ends
    /// now: `scores[r]` is the log-likelihood (up to a constant, already
    /// tempered) that the window ends in region `r`, the region of a place
    /// being the one whose centre (`centre(r)`, metres) is nearest. Each
    /// place's states are multiplied by
    /// `floor + (1 - floor) exp(scores[r] - max)`: the recogniser is wrong
    /// with a chance `floor`, and then
    /// says nothing, so that no state is ruled out for good (at least
    /// [`MIN_RECOGNISE_FLOOR`]). Then the belief is normalised; the off-map
    /// state is left as it is. No scores, or one that is not finite, leave
    /// the belief as it is (returns false).
    pub fn recognise(
        &self,
        p: &mut [f32],
        scores: &[f32],
        floor: f32,
        centre: impl Fn(usize) -> [f32; 2],
    ) -> bool {
        if scores.is_empty() || scores.iter().any(|v| !v.is_finite()) || !floor.is_finite() {
            return false;
        }
        let floor = floor.clamp(MIN_RECOGNISE_FLOOR, 1.0);
        let top = scores.iter().fold(f32::NEG_INFINITY, |a, &b| a.max(b));
        for i in 0..self.places() {
            let a = self.pos(i);
            let mut best = (0usize, f32::INFINITY);
            for r in 0..scores.len() {
                let d = dist2(a, centre(r));
                if d < best.1 {
                    best = (r, d);
                }
            }
            let k = floor + (1.0 - floor) * libm::expf(scores[best.0] - top);
            for s in self.states_of(i) {
                p[s] *= k;
            }
        }
        normalise(&mut p[..self.len()]);
        true
    }

    /// [`PlaceMap::recognise`] only where the belief is spread: where the
    /// mass within `mode_radius_m` of its most probable place
    /// ([`PlaceMap::estimate`]'s) is below `sure` (1: always). A sure
    /// belief is left to the field and the turns, so that a window the
    /// recogniser takes for another place cannot pull a walker who is
    /// found away; a spread one (no start, or lost) is reweighed.
    /// `scratch`: at least [`PlaceMap::places`] values. Returns whether
    /// the belief was weighed.
    pub fn recognise_spread(
        &self,
        p: &mut [f32],
        scratch: &mut [f32],
        scores: &[f32],
        floor: f32,
        sure: f32,
        centre: impl Fn(usize) -> [f32; 2],
    ) -> bool {
        if sure < 1.0 && self.mode(p, scratch).1 >= sure {
            return false;
        }
        self.recognise(p, scores, floor, centre)
    }

    /// The estimate: the posterior mean of the places within
    /// `mode_radius_m` of the most probable place's, and the off-map
    /// position, weighed by the off-map state's mass (once it has a
    /// place; `scratch`: at least [`PlaceMap::places`] values, the places'
    /// masses).
    pub fn estimate(&self, p: &[f32], scratch: &mut [f32], off: &OffMap) -> [f32; 2] {
        let on = self.mode(p, scratch).0;
        if off.mass <= 0.0 || !off.placed {
            return on;
        }
        // The mean of the two: on the map about its most probable place,
        // and off it.
        let m = off.mass.min(1.0);
        [
            on[0] + m * (off.pos[0] - on[0]),
            on[1] + m * (off.pos[1] - on[1]),
        ]
    }

    /// Where state `s` (at place `i`) puts the walker: `state_at` of the
    /// way from `i` to the place it heads to ([`PlaceParams::state_at`],
    /// chosen on the survey). The field that picks a state is a block's
    /// mean, from half a block back, matched against places' fields
    /// centred on them; how far past its place that leaves the walker
    /// depends on the walker (on IPIN floor 0 halfway lagged by 0.26 m
    /// median along the way, and the survey chooses the next place; a
    /// robot at its survey's speed is better halfway).
    pub fn state_pos(&self, s: usize, i: usize) -> [f32; 2] {
        self.state_pos_from(s, self.pos(i))
    }

    /// [`PlaceMap::state_pos`] of state `s` at a place at `a` (its
    /// position read once by a caller that goes through its states).
    fn state_pos_from(&self, s: usize, a: [f32; 2]) -> [f32; 2] {
        let b = self.pos(u16_at(self.next, s));
        let f = self.params.state_at;
        [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])]
    }

    /// The posterior mean of the states within `mode_radius_m` of the most
    /// probable place ([`PlaceMap::state_pos`]), and their mass. The most
    /// probable place is the one whose mass and its neighbours' is the
    /// largest, not the largest single state: a belief spread over the
    /// states of one stretch of corridor outweighs a sharper peak
    /// elsewhere (without a start on IPIN floor 0, 1.75 -> 1.46 m). Each
    /// place's mass is added up once, into `mass` (at least
    /// [`PlaceMap::places`] values).
    fn mode(&self, p: &[f32], mass: &mut [f32]) -> ([f32; 2], f32) {
        let mass = &mut mass[..self.places()];
        for (i, m) in mass.iter_mut().enumerate() {
            *m = p[self.states_of(i)].iter().sum();
        }
        let mut best = (0usize, -1.0f32);
        for (i, &own) in mass.iter().enumerate() {
            let mut m = own;
            for s in self.states_of(i) {
                m += mass[u16_at(self.next, s)];
            }
            if m > best.1 {
                best = (i, m);
            }
        }
        let c = self.pos(best.0);
        let r2 = self.params.mode_radius_m * self.params.mode_radius_m;
        let (mut sx, mut sy, mut sw) = (0.0f32, 0.0f32, 0.0f32);
        for (i, &own) in mass.iter().enumerate() {
            // A place without mass adds nothing (the board's time).
            if own == 0.0 {
                continue;
            }
            let a = self.pos(i);
            for s in self.states_of(i) {
                let q = self.state_pos_from(s, a);
                if dist2(q, c) <= r2 {
                    sx += p[s] * q[0];
                    sy += p[s] * q[1];
                    sw += p[s];
                }
            }
        }
        if sw > 0.0 {
            ([sx / sw, sy / sw], sw)
        } else {
            (c, 0.0)
        }
    }
}

/// Seconds without a step after which the walker stands still
/// ([`Progress::still`]): two steps' time at a walking pace of two steps a
/// second.
pub const STILL_S: f32 = 1.0;

/// The mass coming back onto the map goes to no state further from the
/// off-map position than six `enter_sigma_m`: where the re-entry
/// Gaussian's exponent, `-d^2 / (2 enter_sigma_m^2)`, is below this.
const ENTER_CUT: f32 = -18.0;

/// The largest [`PlaceParams::off_rel`] a map may have: the off-map state
/// a hundred times as likely as the mean state (more would take every
/// walker off the map).
pub const MAX_OFF_REL: f32 = 100.0;

/// The off-map state's share of the mass at the start (with a start).
pub const OFF_AT_START: f32 = 0.1;
/// The off-map position is put where the belief is sure of (the mass
/// within `mode_radius_m` of its most probable state at least this share
/// of the map's) ...
pub const ANCHOR_SURE: f32 = 0.7;
/// ... while the off-map state holds less than this.
pub const ANCHOR_OFF: f32 = 0.2;
/// The off-map position is put where the belief is sure of only within
/// this many metres of where the steps have taken it since it was last
/// put (once it has been put there: from the start, anywhere) ...
pub const ANCHOR_GATE_M: f32 = 2.0;
/// ... and this share of the distance walked since.
pub const ANCHOR_GATE_GROWTH: f32 = 0.2;
/// The steps' track's spread grows by this share of the distance walked.
pub const TRACK_GROWTH: f32 = 0.1;

/// The off-map state: the walker is on none of the map's places, at `pos`
/// (carried by the steps), with probability `mass`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct OffMap {
    /// Its share of the belief.
    pub mass: f32,
    /// Where it is, metres.
    pub pos: [f32; 2],
    /// Metres walked since it was last put where the belief was sure of.
    pub walked: f32,
    /// Whether it has a place: the start, or once the belief was sure of
    /// one (without a start, until then no mass leaves the map).
    pub placed: bool,
    /// Whether it has been put where the belief was sure of (until then,
    /// at the start, it is as unsure as the start and goes wherever the
    /// belief is first sure of).
    pub anchored: bool,
}

/// The walker's speed, from steps where the map has a step model, else the
/// map's expected speed.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Progress {
    detector: StepDetector,
    walked: f32,
    speed: f32,
    primed: bool,
    /// Seconds since the last step.
    since_step: f32,
    /// The steps' heading in the map frame, smoothed: the mean of
    /// `(sin, cos)` over the last steps (its length says how well they
    /// agree).
    pub heading: [f32; 2],
}

impl Progress {
    /// No reading yet.
    pub const fn new() -> Self {
        Progress {
            detector: StepDetector::new(),
            walked: 0.0,
            speed: 0.0,
            primed: false,
            since_step: 0.0,
            heading: [0.0; 2],
        }
    }

    /// One reading (as [`StepDetector::push`]).
    pub fn push(
        &mut self,
        par: &PlaceParams,
        acc: [f32; 3],
        orientation: [f32; 4],
        world: [f32; 3],
        dt: f32,
    ) {
        if par.pdr.step_m > 0.0 {
            self.since_step += dt;
            if let Some(e) = self.detector.push(&par.pdr, acc, orientation, world, dt) {
                self.since_step = 0.0;
                self.walked += e.length;
                let k = HEADING_SMOOTHING;
                self.heading[0] += k * (libm::sinf(e.heading) - self.heading[0]);
                self.heading[1] += k * (libm::cosf(e.heading) - self.heading[1]);
            }
        }
    }

    /// The end of a block of `dt` seconds: the speed followed over it.
    pub fn block(&mut self, par: &PlaceParams, dt: f32) -> f32 {
        if par.pdr.step_m <= 0.0 {
            return par.speed_mps;
        }
        let v = if dt > 0.0 { self.walked / dt } else { 0.0 };
        self.walked = 0.0;
        if self.primed {
            let a = dt / (par.speed_tau_s + dt);
            self.speed += a * (v - self.speed);
        } else {
            self.speed = v;
            self.primed = true;
        }
        self.speed
    }

    /// Whether the steps say the walker stands still: a step model, and no
    /// step for [`STILL_S`]. The belief then holds as it is: the field
    /// and the turn of a walker standing still say the same thing block
    /// after block, and are not new evidence each time.
    pub fn still(&self, par: &PlaceParams) -> bool {
        par.pdr.step_m > 0.0 && self.since_step >= STILL_S
    }

    /// Forgets everything.
    pub fn clear(&mut self) {
        *self = Progress::new();
    }
}

#[cfg(test)]
pub(crate) mod tests {
    extern crate std;
    use super::*;
    use crate::pipeline::attitude::G;
    use std::vec::Vec;

    /// A corridor of `n` places 0.5 m apart along x, each with its own
    /// field, joined in a line: its stored slices.
    pub(crate) struct Corridor {
        pub(crate) pos: Vec<u8>,
        pub(crate) field: Vec<u8>,
        pub(crate) first: Vec<u8>,
        pub(crate) next: Vec<u8>,
        pub(crate) turn: Vec<u8>,
    }

    fn field_at(i: usize) -> [f32; 2] {
        // Distinct along the corridor, and not symmetric about its middle.
        let x = i as f32;
        [libm::sinf(0.7 * x) + 0.02 * x, libm::cosf(0.45 * x)]
    }

    pub(crate) fn corridor(n: usize) -> Corridor {
        let mut c = Corridor {
            pos: Vec::new(),
            field: Vec::new(),
            first: Vec::new(),
            next: Vec::new(),
            turn: Vec::new(),
        };
        let mut s = 0u16;
        for i in 0..n {
            for v in [i as f32 * 0.5 * POS_SCALE, 0.0] {
                c.pos.extend((v as i16).to_le_bytes());
            }
            for v in field_at(i) {
                c.field.extend(((v * FIELD_SCALE) as i16).to_le_bytes());
            }
            c.first.extend(s.to_le_bytes());
            for j in [i.wrapping_sub(1), i + 1] {
                if j < n {
                    c.next.extend((j as u16).to_le_bytes());
                    c.turn.extend(0i16.to_le_bytes());
                    s += 1;
                }
            }
        }
        c.first.extend(s.to_le_bytes());
        c
    }

    fn params() -> PlaceParams {
        PlaceParams {
            block: 25,
            turn_blocks: 3,
            hop_m: 0.5,
            speed_mps: 1.0,
            pdr: PdrParams {
                step_m: 0.0,
                ..PdrParams::DEFAULT
            },
            speed_tau_s: 1.0,
            heading_kappa: 0.0,
            off_like: 0.0,
            off_rel: 0.0,
            p_leave: 0.01,
            p_enter: 0.05,
            enter_sigma_m: 3.0,
            track_sigma_m: 0.0,
            progress_spread: 0.5,
            p_turn_round: 0.01,
            sigma: 0.3,
            turn_sigma: 0.15,
            start_sigma_m: 3.0,
            fix_sigma_m: 6.0,
            mode_radius_m: 2.0,
            state_at: HALFWAY,
            bias_tau_s: 0.0,
            bias_max: 0.0,
            mean: [0.0; 2],
            std: [1.0; 2],
        }
    }

    pub(crate) fn map(c: &Corridor) -> PlaceMap<'_> {
        PlaceMap {
            params: params(),
            pos: &c.pos,
            field: &c.field,
            first: &c.first,
            next: &c.next,
            turn: &c.turn,
        }
    }

    /// Walks the corridor from place `a` to place `b` at 1 m/s (a place
    /// every half second, a block each), from a start 2 m off: the largest
    /// error after the first 4 m.
    fn walk(m: &PlaceMap<'_>, a: usize, b: usize) -> f32 {
        let n = m.len();
        let (mut p, mut x, mut y) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let mut bias = [0.0; 2];
        let mut off = OffMap::default();
        let s = m.pos(a);
        m.start(&mut p, &mut bias, &mut off, Some([s[0] + 2.0, s[1]]));
        let order: Vec<usize> = if a < b {
            (a..=b).collect()
        } else {
            (b..=a).rev().collect()
        };
        let mut worst = 0.0f32;
        for (k, &i) in order.iter().enumerate() {
            let block = Block {
                field: field_at(i),
                turn: 0.0,
            };
            m.step(
                &mut p, &mut x, &mut y, &mut bias, &mut off, block, 1.0, 0.5, [0.0; 2],
            );
            let e = m.estimate(&p, &mut x, &off);
            let t = m.pos(i);
            if k >= 8 {
                worst = worst.max((e[0] - t[0]).hypot(e[1] - t[1]));
            }
        }
        worst
    }

    #[test]
    fn a_corridor_is_followed_both_ways() {
        let c = corridor(60);
        let m = map(&c);
        assert_eq!(m.check(), Ok(()));
        assert_eq!((m.places(), m.len()), (60, 118));
        let fwd = walk(&m, 5, 55);
        let back = walk(&m, 55, 5);
        assert!(fwd < 1.0 && back < 1.0, "{fwd} m, {back} m");
    }

    #[test]
    fn a_recogniser_moves_a_uniform_belief_to_the_region_it_scores() {
        // A 30 m corridor (places 0.5 m apart) in three regions centred at
        // 5, 15 and 25 m.
        let c = corridor(60);
        let m = map(&c);
        let n = m.len();
        let mut p = vec![1.0 / n as f32; n];
        let centres = [5.0f32, 0.0, 15.0, 0.0, 25.0, 0.0];
        let centre = |r: usize| [centres[2 * r], centres[2 * r + 1]];
        // Region 2 scored e^2 times as likely as the others.
        assert!(m.recognise(&mut p, &[0.0, 0.0, 2.0], 0.0, centre));
        let mass = |p: &[f32], lo: f32, hi: f32| -> f32 {
            m.each()
                .filter(|&(_, i)| (lo..hi).contains(&m.pos(i)[0]))
                .map(|(s, _)| p[s])
                .sum()
        };
        // Places past 20 m are nearest 25 m (20 m itself is as near 15 m,
        // and goes to the first): 18 places of two states and the dead
        // end's one, against 81 states elsewhere.
        let e2 = core::f32::consts::E.powi(2);
        let k = MIN_RECOGNISE_FLOOR + (1.0 - MIN_RECOGNISE_FLOOR) / e2;
        let expect = 37.0 / (81.0 * k + 37.0);
        let got = mass(&p, 20.25, 30.0);
        assert!((got - expect).abs() < 1e-4, "{got} against {expect}");
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        // Scores that are not finite, or none, weigh nothing.
        let before = p.clone();
        assert!(!m.recognise(&mut p, &[0.0, f32::NAN, 1.0], 0.0, centre));
        assert!(!m.recognise(&mut p, &[], 0.0, centre));
        assert!(!m.recognise(&mut p, &[0.0, 0.0, 1.0], f32::NAN, centre));
        assert_eq!(p, before);
        // A belief sure of a place is left alone below `sure`, weighed at 1.
        let mut scratch = vec![0.0; m.places()];
        let mut sure = vec![0.0; n];
        sure[m.states_of(10).start] = 1.0;
        let held = sure.clone();
        assert!(!m.recognise_spread(&mut sure, &mut scratch, &[0.0, 0.0, 2.0], 0.0, 0.5, centre));
        assert_eq!(sure, held);
        assert!(m.recognise_spread(&mut sure, &mut scratch, &[0.0, 0.0, 2.0], 0.0, 1.0, centre));
        // A floor of 1: the recogniser says nothing.
        assert!(m.recognise(&mut p, &[0.0, 0.0, 9.0], 1.0, centre));
        assert!(p.iter().zip(&before).all(|(a, b)| (a - b).abs() < 1e-7));
    }

    #[test]
    fn a_walker_who_leaves_the_map_is_carried_by_the_steps_and_comes_back() {
        // The off-map state as a constant likelihood, and as the mean
        // state's.
        // Off the map the walker reads a field no place has, or (for the
        // second, whose off-map state is as likely as a state drawn at
        // random) fields that places elsewhere on the map have, as in a
        // real building, in an order no walk through the map gives (where
        // no place matches, every state matches alike, as the mean state
        // does, and nothing would say the walker left). The second lets go
        // of the map later: the off-map position stays where the map's
        // belief is until the off-map state holds a fifth of the mass
        // ([`ANCHOR_OFF`]), so its estimate lags the walker by up to 3.5 m
        // as it leaves, against 1 m.
        for (like, rel, elsewhere, within_m) in [(0.2, 0.0, false, 1.0), (0.0, 1.0, true, 3.5)] {
            leaves_and_comes_back(like, rel, elsewhere, within_m);
        }
    }

    /// A belief on `m` started at place `i`, with its two scratch values,
    /// the walk's offset, the off-map state, and the start.
    #[allow(clippy::type_complexity)]
    fn started(
        m: &PlaceMap<'_>,
        i: usize,
    ) -> (Vec<f32>, Vec<f32>, Vec<f32>, [f32; 2], OffMap, [f32; 2]) {
        let n = m.len();
        let (mut p, x, y) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
        let (mut bias, mut off) = ([0.0; 2], OffMap::default());
        let start = m.pos(i);
        m.start(&mut p, &mut bias, &mut off, Some(start));
        (p, x, y, bias, off, start)
    }

    fn leaves_and_comes_back(off_like: f32, off_rel: f32, elsewhere: bool, within_m: f32) {
        let c = corridor(60);
        let mut m = map(&c);
        m.params.off_like = off_like;
        m.params.off_rel = off_rel;
        m.params.heading_kappa = 1.0;
        // From place 10 along the corridor (x), 10 m out at right angles
        // (y) where no place is and the field matches none, and back.
        let (mut p, mut x, mut y, mut bias, mut off, start) = started(&m, 10);
        let mut at = start;
        let mut worst_off: f32 = 0.0;
        let legs: [([f32; 2], usize); 4] = [
            ([1.0, 0.0], 10),
            ([0.0, 1.0], 20),
            ([0.0, -1.0], 20),
            ([1.0, 0.0], 10),
        ];
        for (k, (dir, blocks)) in legs.iter().enumerate() {
            for _ in 0..*blocks {
                at = [at[0] + 0.5 * dir[0], at[1] + 0.5 * dir[1]];
                let field = if at[1] > 0.25 && elsewhere {
                    // Each block another place's, in no order the map has.
                    field_at((at[1] * 14.0) as usize % 60)
                } else if at[1] > 0.25 {
                    [5.0, -5.0]
                } else {
                    field_at((at[0] / 0.5).round() as usize)
                };
                let block = Block { field, turn: 0.0 };
                // Heading clockwise from y: (sin, cos) is (x, y).
                m.step(
                    &mut p, &mut x, &mut y, &mut bias, &mut off, block, 1.0, 0.5, *dir,
                );
                let e = m.estimate(&p, &mut x, &off);
                let err = (e[0] - at[0]).hypot(e[1] - at[1]);
                if k == 1 && at[1] > 3.0 {
                    worst_off = worst_off.max(err);
                    assert!(off.mass > 0.5, "off the map at {at:?}: {}", off.mass);
                }
            }
        }
        assert!(worst_off < within_m, "{worst_off} m off the map");
        // Back on the corridor and along it: the map has the walker again.
        assert!(off.mass < 0.5, "{}", off.mass);
        let e = m.estimate(&p, &mut x, &off);
        assert!(
            (e[0] - at[0]).hypot(e[1] - at[1]) < 1.0,
            "{e:?} against {at:?}"
        );
    }

    #[test]
    fn a_belief_that_jumps_does_not_drag_the_steps_track() {
        // A corridor of 60 places (0 to 29.5 m along x); the walker starts
        // at place 10 and walks along it, and from place 16 to 26 the
        // field it reads is that of the places 20 further on (a stretch
        // of like field): the belief jumps 10 m ahead, sure of it. The
        // off-map position is not put there: it stays with the steps.
        let c = corridor(60);
        let mut m = map(&c);
        m.params.off_rel = 1.0;
        m.params.heading_kappa = 1.0;
        let (mut p, mut x, mut y, mut bias, mut off, start) = started(&m, 10);
        let mut at = start;
        let mut jumped = false;
        for _ in 0..30 {
            at[0] += 0.5;
            let i = (at[0] / 0.5).round() as usize;
            let read = if (16..=26).contains(&i) { i + 20 } else { i };
            let block = Block {
                field: field_at(read),
                turn: 0.0,
            };
            m.step(
                &mut p,
                &mut x,
                &mut y,
                &mut bias,
                &mut off,
                block,
                1.0,
                0.5,
                [1.0, 0.0],
            );
            let (mode, _) = m.mode(&p, &mut x);
            jumped |= mode[0] - at[0] > 5.0;
            assert!(
                (off.pos[0] - at[0]).hypot(off.pos[1] - at[1]) < 2.0,
                "the off-map position {:?} with the walker at {at:?}",
                off.pos
            );
        }
        assert!(jumped, "the belief never jumped: the test tests nothing");
    }

    #[test]
    fn moves_follow_the_speed() {
        let c = corridor(10);
        let m = map(&c);
        let still = m.moves(0.0, 0.5);
        let walking = m.moves(1.0, 0.5);
        for v in [still, walking] {
            assert!((v.iter().sum::<f32>() - 1.0).abs() < 1e-5);
        }
        assert!(still[0] > 0.7, "{still:?}");
        assert!(
            walking[1] > walking[0] && walking[1] > walking[3],
            "{walking:?}"
        );
    }

    #[test]
    fn steps_stop_and_the_walker_stands_still() {
        let par = PlaceParams {
            pdr: PdrParams::DEFAULT,
            ..params()
        };
        let dt = 0.02;
        let q = [1.0, 0.0, 0.0, 0.0];
        let mut p = Progress::new();
        // Walking: a heel strike every 0.5 s (the magnitude 3 m/s^2 above
        // gravity for 0.1 s), then standing for 2 s.
        let (mut steps, mut still_at) = (0, None);
        for k in 0..250 {
            let t = k as f32 * dt;
            let walking = t < 3.0;
            let strike = walking && (t % 0.5) < 0.1;
            let a = if strike { G + 3.0 } else { G };
            p.push(&par, [0.0, 0.0, a], q, [20.0, 0.0, -40.0], dt);
            if p.walked > 0.0 {
                steps += 1;
                p.walked = 0.0;
            }
            if walking {
                assert!(t < 1.0 || !p.still(&par), "still while walking at {t} s");
            } else if p.still(&par) && still_at.is_none() {
                still_at = Some(t);
            }
        }
        assert!(steps >= 5, "{steps} steps");
        // Still one STILL_S after the last step (about 0.1 s after the
        // last strike at 2.5 s), and not before.
        let at = still_at.expect("still after 2 s standing");
        assert!((3.4..3.8).contains(&at), "still from {at} s");
        // Without a step model the speed is the map's: never still.
        assert!(!Progress::new().still(&params()));
    }

    #[test]
    fn a_state_puts_the_walker_its_share_of_the_way_to_the_place_it_heads_to() {
        let c = corridor(10);
        // Place 3 (at 1.5 m, places 0.5 m apart): its two states, one
        // heading to each neighbour.
        let mut m = map(&c);
        for (at, want) in [(HALFWAY, [1.25, 1.75]), (1.0, [1.0, 2.0])] {
            m.params.state_at = at;
            let xs: Vec<f32> = m.states_of(3).map(|s| m.state_pos(s, 3)[0]).collect();
            assert_eq!(xs.len(), 2);
            for w in want {
                assert!(xs.iter().any(|x| (x - w).abs() < 0.01), "{at}: {xs:?}");
            }
        }
    }

    #[test]
    fn a_bad_map_is_refused_by_name() {
        let c = corridor(10);
        // A neighbour that does not list the place back.
        let mut next = c.next.clone();
        next[0] = 5;
        let bad = PlaceMap {
            next: &next,
            ..map(&c)
        };
        assert_eq!(bad.check(), Err(MapError::Shape("place_map")));
        // The state count's end not where the neighbours end.
        let short = PlaceMap {
            next: &c.next[..c.next.len() - 2],
            ..map(&c)
        };
        assert_eq!(short.check(), Err(MapError::Shape("place_map")));
        let mut m = map(&c);
        m.params.sigma = f32::NAN;
        assert_eq!(m.check(), Err(MapError::BadValue("place_map.sigma")));
        let mut m = map(&c);
        m.params.p_turn_round = 1.0;
        assert_eq!(m.check(), Err(MapError::BadValue("place_map.p_turn_round")));
        let mut m = map(&c);
        m.params.turn_blocks = 0;
        assert_eq!(m.check(), Err(MapError::BadValue("place_map.turn_blocks")));
    }
}
