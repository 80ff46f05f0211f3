//! The particle filter over the floor: dead-reckoned steps, walls, and the
//! field's evidence where the map has it. The same code on the board and
//! on the host; fixed size, in slices the caller owns, no allocation.
//!
//! A particle is a place (`x`, `y`, metres in the map's frame), a heading
//! offset (radians: the walker's grip and the heading filter's error) and a
//! step scale (the walker's stride against the survey's). At every step of
//! [`crate::pipeline::pdr`]:
//!
//! 1. resample (systematic) when the effective number of particles falls
//!    under half;
//! 2. move each particle by its scaled step along the step's heading plus
//!    its offset, with a little noise on each (the offset drifts slowly);
//! 3. weigh it: by `wall_weight` when it lands where one cannot walk (the
//!    floor plan), and by the field's likelihood ratio at its place
//!    ([`FloorMap::log_evidence`], tempered by `field_weight`), after the
//!    walk's own field offset is taken off. The offset follows, as a slow
//!    average over `bias_tau_steps` steps, the reading minus the field the
//!    belief expects where the map is known;
//! 4. when the field has fitted badly for a while (the smoothed log of the
//!    predictive likelihood under `lost_below`), re-seed a share of the
//!    particles at walkable places whose field fits the step's.
//!
//! Without a start the particles begin uniform over the walkable area.
//! The estimate is the weighted mean of the particles within
//! `estimate_radius_m` of the densest of a few candidates (the mean, the
//! best particle, eight others), moved three times (mean shift): one mode,
//! not the average of several.

use crate::pipeline::fastmath::{exp, ln, sin_cos_small};
pub use crate::pipeline::floormap::{FilterParams, FloorMap, MAX_PARTICLES};
use crate::pipeline::pathfilter::normalise;
use crate::pipeline::pdr::StepEvent;

/// `f32` words of state per particle: `x, y, heading offset, scale, weight`.
pub const STATE_WORDS: usize = 5;
/// `f32` words of scratch per particle (resampling).
pub const SCRATCH_WORDS: usize = 4;

/// A small deterministic generator (xorshift32): the same draws on every
/// target.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Rng(u32);

impl Rng {
    /// A generator from a seed (0 is taken as 1).
    pub const fn new(seed: u32) -> Self {
        Rng(if seed == 0 { 0x9E37_79B9 } else { seed })
    }

    /// The next 32 bits.
    pub fn next_u32(&mut self) -> u32 {
        let mut x = self.0;
        x ^= x << 13;
        x ^= x >> 17;
        x ^= x << 5;
        self.0 = x;
        x
    }

    /// Uniform in `[0, 1)`.
    pub fn uniform(&mut self) -> f32 {
        (self.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }

    /// About standard normal: the sum of four uniforms, centred and scaled
    /// to unit variance (no logarithm, no square root).
    pub fn normal(&mut self) -> f32 {
        let s = self.uniform() + self.uniform() + self.uniform() + self.uniform();
        (s - 2.0) * 1.732_050_8
    }
}

/// Floors a belief can span ([`ParticleFilter::start_on`]): a building's
/// floors with a floor map, when the walk's floor is not given.
pub const MAX_SPAN: usize = 5;

/// The exponent on the field's density when a belief's floors are weighed
/// against each other: the smallest of their maps' `field_weight`s. Within
/// a floor each map weighs the field by its own weight, which its survey
/// chose (0 where the field did not help to place a walker on that floor);
/// between floors every floor is weighed by the same evidence, its walls
/// and its field's density (not a ratio to its own prior) to this power: the
/// field tells floors apart only as far as every floor's survey found that
/// it places a walker. (On ILC site2, whose F4 survey weighs the field 0,
/// no power of it told F4 from F5 better than chance: docs/your-building.md.)
pub fn floor_evidence(maps: &[FloorMap<'_>]) -> f32 {
    let w = maps
        .iter()
        .map(|m| m.filter.field_weight)
        .fold(f32::INFINITY, f32::min);
    if w.is_finite() {
        w
    } else {
        0.0
    }
}

/// The filter's own state, beside the particles' slices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleFilter {
    rng: Rng,
    n: usize,
    /// The walk's field offset, as each floor's map sees it.
    bias: [[f32; 2]; MAX_SPAN],
    /// Smoothed log predictive likelihood of the field.
    fit: f32,
    /// Steps taken since the start.
    steps: u32,
    /// Floors the belief spans (1 but after [`ParticleFilter::start_on`]
    /// with several maps).
    groups: u8,
    /// Particles `ends[g - 1]..ends[g]` are on the `g`-th map (they stay in
    /// floor order: systematic resampling keeps the order).
    ends: [u16; MAX_SPAN],
}

/// The particles' slices inside a state slice.
struct Parts<'s> {
    x: &'s mut [f32],
    y: &'s mut [f32],
    dh: &'s mut [f32],
    k: &'s mut [f32],
    w: &'s mut [f32],
}

fn parts(state: &mut [f32], n: usize) -> Parts<'_> {
    let (x, rest) = state.split_at_mut(n);
    let (y, rest) = rest.split_at_mut(n);
    let (dh, rest) = rest.split_at_mut(n);
    let (k, rest) = rest.split_at_mut(n);
    Parts {
        x,
        y,
        dh,
        k,
        w: &mut rest[..n],
    }
}

/// A uniform walkable place, up to 64 tries (None when none was found).
fn walkable_place(map: &FloorMap<'_>, rng: &mut Rng) -> Option<[f32; 2]> {
    let cells = map.walk_cells();
    for _ in 0..64 {
        let i = (rng.next_u32() as usize) % cells;
        if map.walkable_cell(i) {
            let c = map.walk_cell_centre(i);
            let h = map.walk_cell_m;
            return Some([
                c[0] + (rng.uniform() - 0.5) * h,
                c[1] + (rng.uniform() - 0.5) * h,
            ]);
        }
    }
    None
}

impl ParticleFilter {
    /// `f32` words of state for `n` particles.
    pub const fn state_words(n: usize) -> usize {
        STATE_WORDS * n
    }

    /// `f32` words of scratch for `n` particles.
    pub const fn scratch_words(n: usize) -> usize {
        SCRATCH_WORDS * n
    }

    /// A filter for `map`'s particle count, drawing from `seed`. Call
    /// [`ParticleFilter::start`] before the first step.
    pub fn new(map: &FloorMap<'_>, seed: u32) -> Self {
        let n = usize::from(map.filter.particles);
        ParticleFilter {
            rng: Rng::new(seed),
            n,
            bias: [[0.0; 2]; MAX_SPAN],
            fit: 0.0,
            steps: 0,
            groups: 1,
            ends: [n as u16; MAX_SPAN],
        }
    }

    /// Particles.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether it has no particle (never, for a checked map).
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// The walk's field offset followed so far (on the first map).
    pub fn bias(&self) -> [f32; 2] {
        self.bias[0]
    }

    /// Steps since the start.
    pub fn steps(&self) -> u32 {
        self.steps
    }

    /// The particles' places, for pictures: `(x, y, weight)` of particle `i`.
    pub fn particle(&self, state: &[f32], i: usize) -> (f32, f32, f32) {
        let n = self.n;
        (state[i], state[n + i], state[4 * n + i])
    }

    /// The particles on the `g`-th map: their index range.
    fn group(&self, g: usize) -> core::ops::Range<usize> {
        let from = if g == 0 {
            0
        } else {
            usize::from(self.ends[g - 1])
        };
        from..usize::from(self.ends[g])
    }

    /// The map particle `i` is on.
    fn group_of(&self, i: usize) -> usize {
        (0..usize::from(self.groups))
            .find(|&g| i < usize::from(self.ends[g]))
            .unwrap_or(0)
    }

    /// The belief at the start: Gaussian of `start_sigma_m` about `start`,
    /// or uniform over the walkable area without one. `state` holds at least
    /// [`ParticleFilter::state_words`] words.
    pub fn start(&mut self, map: &FloorMap<'_>, state: &mut [f32], start: Option<[f32; 2]>) {
        self.groups = 1;
        self.ends = [self.n as u16; MAX_SPAN];
        self.start_group(map, state, 0, start);
        self.bias = [[0.0; 2]; MAX_SPAN];
        self.fit = 0.0;
        self.steps = 0;
    }

    /// The belief at a start without a floor: the particles shared evenly
    /// between `maps` (one floor each, up to [`MAX_SPAN`]; the floors then
    /// equally likely), uniform over each one's walkable area. Steps with
    /// [`ParticleFilter::step_on`] and [`ParticleFilter::estimate_on`] and
    /// the same maps in the same order.
    pub fn start_on(&mut self, maps: &[FloorMap<'_>], state: &mut [f32]) {
        let g = maps.len().clamp(1, MAX_SPAN);
        self.groups = g as u8;
        for k in 0..MAX_SPAN {
            self.ends[k] = (self.n * (k + 1).min(g) / g) as u16;
        }
        for (k, map) in maps.iter().take(g).enumerate() {
            self.start_group(map, state, k, None);
        }
        self.bias = [[0.0; 2]; MAX_SPAN];
        self.fit = 0.0;
        self.steps = 0;
    }

    fn start_group(
        &mut self,
        map: &FloorMap<'_>,
        state: &mut [f32],
        g: usize,
        start: Option<[f32; 2]>,
    ) {
        let fp = map.filter;
        let n = self.n;
        let range = self.group(g);
        let p = parts(state, n);
        let u = 1.0 / n as f32;
        let fallback = start.unwrap_or([
            0.5 * (map.extent()[0] + map.extent()[2]),
            0.5 * (map.extent()[1] + map.extent()[3]),
        ]);
        for i in range {
            let at = match start {
                Some(s) => [
                    s[0] + fp.start_sigma_m * self.rng.normal(),
                    s[1] + fp.start_sigma_m * self.rng.normal(),
                ],
                None => walkable_place(map, &mut self.rng).unwrap_or(fallback),
            };
            p.x[i] = at[0];
            p.y[i] = at[1];
            p.dh[i] = fp.start_heading_sigma * self.rng.normal();
            p.k[i] = 1.0 + fp.start_scale_sigma * self.rng.normal();
            p.w[i] = u;
        }
    }

    fn resample(&mut self, state: &mut [f32], scratch: &mut [f32]) {
        let n = self.n;
        let p = parts(state, n);
        let (sum, sq) =
            p.w.iter()
                .fold((0.0f32, 0.0f32), |(s, q), w| (s + w, q + w * w));
        if !(sum > 0.0 && sq > 0.0) || sum * sum / sq >= 0.5 * n as f32 {
            return;
        }
        let step = sum / n as f32;
        let mut u = self.rng.uniform() * step;
        let (mut j, mut c) = (0usize, p.w[0]);
        // The drawn particles stay in floor order: count each floor's.
        let groups = usize::from(self.groups);
        let (old, mut counts, mut g) = (self.ends, [0u16; MAX_SPAN], 0usize);
        for i in 0..n {
            while c < u && j + 1 < n {
                j += 1;
                c += p.w[j];
            }
            while g + 1 < groups && j >= usize::from(old[g]) {
                g += 1;
            }
            counts[g] += 1;
            scratch[4 * i] = p.x[j];
            scratch[4 * i + 1] = p.y[j];
            scratch[4 * i + 2] = p.dh[j];
            scratch[4 * i + 3] = p.k[j];
            u += step;
        }
        if groups > 1 {
            let mut end = 0u16;
            for (e, c) in self.ends.iter_mut().zip(counts) {
                end += c;
                *e = end;
            }
        }
        let w = 1.0 / n as f32;
        for i in 0..n {
            p.x[i] = scratch[4 * i];
            p.y[i] = scratch[4 * i + 1];
            p.dh[i] = scratch[4 * i + 2];
            p.k[i] = scratch[4 * i + 3];
            p.w[i] = w;
        }
    }

    /// One step. `state` and `scratch` hold at least
    /// [`ParticleFilter::state_words`] and [`ParticleFilter::scratch_words`]
    /// words.
    pub fn step(
        &mut self,
        map: &FloorMap<'_>,
        state: &mut [f32],
        scratch: &mut [f32],
        e: &StepEvent,
    ) {
        self.step_on(core::slice::from_ref(map), state, scratch, e);
    }

    /// One step of a belief over several floors' `maps` (as given to
    /// [`ParticleFilter::start_on`]; one map: [`ParticleFilter::step`]).
    /// Each floor's particles move and weigh by their own map; the floors
    /// are then weighed against each other by their predictive likelihood
    /// of the step (walls, and the field's density to the power
    /// [`floor_evidence`]), so that the share of the weight on each floor
    /// is the belief that the walker is there.
    pub fn step_on(
        &mut self,
        maps: &[FloorMap<'_>],
        state: &mut [f32],
        scratch: &mut [f32],
        e: &StepEvent,
    ) {
        let Some(first) = maps.first() else {
            return;
        };
        let n = self.n;
        let groups = usize::from(self.groups).min(maps.len()).max(1);
        self.resample(state, scratch);
        let (mut total, mut before) = (0.0f32, 0.0f32);
        // The step's heading once; each particle's offset by its series.
        let (sh, ch) = (libm::sinf(e.heading), libm::cosf(e.heading));
        let half_pi = core::f32::consts::FRAC_PI_2;
        // Between floors, the log of each floor's predictive likelihood.
        let mut evidence = [f32::NEG_INFINITY; MAX_SPAN];
        let lambda = if groups > 1 {
            floor_evidence(&maps[..groups])
        } else {
            0.0
        };
        let between = lambda > 0.0 && self.steps >= u32::from(first.filter.field_after_steps);
        // Each floor's view of the step's field, its offset taken off (as
        // it was before this step's update of the offset).
        let mut obs = [[0.0f32; 2]; MAX_SPAN];
        for (o, b) in obs.iter_mut().zip(&self.bias) {
            *o = [e.field[0] - b[0], e.field[1] - b[1]];
        }
        for (g, map) in maps.iter().enumerate().take(groups) {
            let fp = map.filter;
            let range = self.group(g);
            let p = parts(state, n);
            let obs = obs[g];
            let (mut ex, mut ew) = ([0.0f32; 2], 0.0f32);
            let mut mass = 0.0f32;
            let weigh = self.steps >= u32::from(fp.field_after_steps) && fp.field_weight > 0.0;
            for i in range {
                let d = (p.dh[i] + fp.heading_drift * self.rng.normal()).clamp(-half_pi, half_pi);
                p.dh[i] = d;
                let (sd, cd) = sin_cos_small(d);
                let len = e.length * p.k[i] * (1.0 + fp.step_noise * self.rng.normal());
                let nx = p.x[i] + len * (sh * cd + ch * sd) + fp.pos_noise_m * self.rng.normal();
                let ny = p.y[i] + len * (ch * cd - sh * sd) + fp.pos_noise_m * self.rng.normal();
                p.x[i] = nx;
                p.y[i] = ny;
                let mut f = 1.0;
                if !map.walkable_at([nx, ny]) {
                    f = fp.wall_weight;
                }
                let c = map.field_at([nx, ny]);
                let ratio = if weigh || between {
                    map.cell_log_evidence(&c, obs)
                } else {
                    0.0
                };
                let ll = if weigh { fp.field_weight * ratio } else { 0.0 };
                let r = exp(ll);
                let known = p.w[i] * (1.0 - c.spread);
                ex[0] += known * c.mean[0];
                ex[1] += known * c.mean[1];
                ew += known;
                before += p.w[i];
                total += p.w[i] * f * r;
                if groups > 1 {
                    let between_ll = if between { lambda * ratio } else { 0.0 };
                    mass += p.w[i] * f * exp(between_ll.max(-60.0));
                }
                p.w[i] *= f * r + 1e-9;
            }
            if groups > 1 && mass > 0.0 {
                // The ratios are to this floor's prior: its density of the
                // step's field brings them to one scale.
                let prior = if between {
                    lambda * map.prior_log_density(obs)
                } else {
                    0.0
                };
                evidence[g] = ln(mass) + prior;
            }
            // The walk's offset: the reading minus what the belief expects
            // where the map knows the field.
            if fp.bias_tau_steps > 0.0 && ew > 0.05 / groups as f32 {
                let a = (1.0 / fp.bias_tau_steps).min(1.0);
                for (c, x) in ex.iter().enumerate() {
                    let r = e.field[c] - x / ew;
                    let b = (1.0 - a) * self.bias[g][c] + a * r;
                    self.bias[g][c] = b.max(-fp.bias_max).min(fp.bias_max);
                }
            }
        }
        let predictive = if before > 0.0 { total / before } else { 0.0 };
        let lp = ln(predictive.max(1e-20));
        self.fit = if self.steps == 0 {
            lp
        } else {
            0.9 * self.fit + 0.1 * lp
        };
        if groups > 1 {
            self.weigh_floors(state, &evidence[..groups]);
        }
        let p = parts(state, n);
        normalise(p.w);
        // Lost: re-seed a share where the field fits (each particle on its
        // own floor).
        let fp = first.filter;
        if self.fit < fp.lost_below && fp.reseed_share > 0.0 {
            let m = ((n as f32 * fp.reseed_share) as usize).max(1);
            let w = 1.0 / n as f32;
            for _ in 0..m {
                let i = (self.rng.next_u32() as usize) % n;
                let g = self.group_of(i).min(groups - 1);
                let map = &maps[g];
                let obs = obs[g];
                for _ in 0..8 {
                    if let Some(q) = walkable_place(map, &mut self.rng) {
                        if map.log_evidence(q, obs) > 0.0 {
                            p.x[i] = q[0];
                            p.y[i] = q[1];
                            p.w[i] = w;
                            break;
                        }
                    }
                }
            }
            normalise(p.w);
        }
        self.steps = self.steps.saturating_add(1);
    }

    /// Each floor's weight to its share of the floors' evidence (the log
    /// of each one's predictive likelihood, `-inf` for a floor with no
    /// particle or none that could have made the step): the share a floor
    /// had times its likelihood, over the sum.
    fn weigh_floors(&mut self, state: &mut [f32], evidence: &[f32]) {
        let n = self.n;
        let top = evidence.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        if !top.is_finite() {
            return;
        }
        let mut share = [0.0f32; MAX_SPAN];
        let mut sum = 0.0f32;
        for (s, l) in share.iter_mut().zip(evidence) {
            *s = if l.is_finite() { exp(l - top) } else { 0.0 };
            sum += *s;
        }
        let p = parts(state, n);
        for (g, s) in share.iter().enumerate().take(evidence.len()) {
            let range = self.group(g);
            let now: f32 = p.w[range.clone()].iter().sum();
            let k = if now > 0.0 { s / (sum * now) } else { 0.0 };
            for w in &mut p.w[range] {
                *w *= k;
            }
        }
    }

    /// Weighs the particles by a position estimate with its standard
    /// deviation (a network's, or any other fix).
    pub fn fix(&mut self, state: &mut [f32], at: [f32; 2], sigma_m: f32) {
        let n = self.n;
        let p = parts(state, n);
        let w = 0.5 / (sigma_m * sigma_m).max(1e-6);
        for i in 0..n {
            let d2 = (p.x[i] - at[0]) * (p.x[i] - at[0]) + (p.y[i] - at[1]) * (p.y[i] - at[1]);
            p.w[i] *= libm::expf(-w * d2) + 1e-6;
        }
        normalise(p.w);
    }

    /// The estimate: the mode's weighted mean (see the module's text).
    pub fn estimate(&self, map: &FloorMap<'_>, state: &[f32]) -> [f32; 2] {
        self.estimate_in(map, state, 0..self.n)
    }

    /// The estimate of a belief over several floors' `maps`: the floor
    /// that holds most of the weight (its index in `maps`), and the mode on
    /// it.
    pub fn estimate_on(&self, maps: &[FloorMap<'_>], state: &[f32]) -> (usize, [f32; 2]) {
        let groups = usize::from(self.groups).min(maps.len());
        let shares = self.floor_shares(state);
        let mut best = (0, f32::NEG_INFINITY);
        for (g, &m) in shares.iter().enumerate().take(groups) {
            if m > best.1 {
                best = (g, m);
            }
        }
        let g = best.0;
        match maps.get(g) {
            Some(map) => (g, self.estimate_in(map, state, self.group(g))),
            None => (0, [state[0], state[self.n]]),
        }
    }

    /// The share of the weight on each of the belief's floors (in the
    /// order of [`ParticleFilter::start_on`]'s maps), up to [`MAX_SPAN`].
    pub fn floor_shares(&self, state: &[f32]) -> [f32; MAX_SPAN] {
        let w = &state[4 * self.n..5 * self.n];
        let mut out = [0.0; MAX_SPAN];
        for (g, o) in out.iter_mut().enumerate().take(usize::from(self.groups)) {
            *o = w[self.group(g)].iter().sum();
        }
        out
    }

    /// The mode of the particles `range`.
    fn estimate_in(
        &self,
        map: &FloorMap<'_>,
        state: &[f32],
        range: core::ops::Range<usize>,
    ) -> [f32; 2] {
        let n = self.n;
        let (x, rest) = state.split_at(n);
        let (y, rest) = rest.split_at(n);
        let w = &rest[2 * n..3 * n];
        let (a, b) = (range.start, range.end);
        if a >= b {
            return [x[0], y[0]];
        }
        let r2 = map.filter.estimate_radius_m * map.filter.estimate_radius_m;
        let around = |c: [f32; 2]| {
            let (mut sx, mut sy, mut sw) = (0.0f32, 0.0f32, 0.0f32);
            for i in a..b {
                let d2 = (x[i] - c[0]) * (x[i] - c[0]) + (y[i] - c[1]) * (y[i] - c[1]);
                if d2 <= r2 {
                    sx += w[i] * x[i];
                    sy += w[i] * y[i];
                    sw += w[i];
                }
            }
            (sx, sy, sw)
        };
        // From the densest of a few candidates: the mean, the best particle
        // and eight spread over the population (resampled particles are
        // drawn by weight).
        let (mut sx, mut sy, mut sw) = (0.0f32, 0.0f32, 0.0f32);
        let mut best = a;
        for i in a..b {
            sx += w[i] * x[i];
            sy += w[i] * y[i];
            sw += w[i];
            if w[i] > w[best] {
                best = i;
            }
        }
        let mut c = if sw > 0.0 {
            [sx / sw, sy / sw]
        } else {
            [x[a], y[a]]
        };
        let mut mass = around(c).2;
        let len = b - a;
        for k in 0..9 {
            let i = if k == 8 { best } else { a + k * len / 8 };
            let q = [x[i], y[i]];
            let m = around(q).2;
            if m > mass {
                mass = m;
                c = q;
            }
        }
        for _ in 0..3 {
            let (sx, sy, sw) = around(c);
            if sw > 0.0 {
                c = [sx / sw, sy / sw];
            }
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::floormap::tests::{bytes, map};
    use std::vec;

    fn event(heading: f32, field: [f32; 2]) -> StepEvent {
        StepEvent {
            heading,
            length: 0.5,
            field,
            dt: 0.5,
            tilt_rate: 0.0,
            gait: None,
            turned: false,
        }
    }

    #[test]
    fn follows_steps_and_stays_out_of_walls() {
        let b = bytes();
        let m = map(&b);
        let n = usize::from(m.filter.particles);
        let mut f = ParticleFilter::new(&m, 7);
        let (mut s, mut sc) = (vec![0.0; 5 * n], vec![0.0; 4 * n]);
        f.start(&m, &mut s, Some([2.0, 2.0]));
        // North 10 steps (5 m): unknown-field side only... then east into
        // the wall at x = 4.5..5: particles that cross die.
        for _ in 0..10 {
            let at = m.field_at([2.0, 5.0]).mean;
            f.step(&m, &mut s, &mut sc, &event(0.0, at));
        }
        let e = f.estimate(&m, &s);
        assert!(
            (e[1] - 7.0).abs() < 1.5 && (e[0] - 2.0).abs() < 1.5,
            "{e:?}"
        );
        let w_sum: f32 = s[4 * n..].iter().sum();
        assert!((w_sum - 1.0).abs() < 1e-3);
    }

    #[test]
    fn no_start_finds_the_walker_by_the_field() {
        let b = bytes();
        let mut m = map(&b);
        m.filter.field_after_steps = 0;
        let n = usize::from(m.filter.particles);
        let mut f = ParticleFilter::new(&m, 3);
        let (mut s, mut sc) = (vec![0.0; 5 * n], vec![0.0; 4 * n]);
        f.start(&m, &mut s, None);
        // Walk north then south along x = 1.25 (the field says m_z = 1 code
        // column), reading that column's field.
        for k in 0..30 {
            let h = if (k / 6) % 2 == 0 {
                0.0
            } else {
                core::f32::consts::PI
            };
            let at = m.field_at([1.25, 5.0]).mean;
            f.step(&m, &mut s, &mut sc, &event(h, at));
        }
        let e = f.estimate(&m, &s);
        assert!((e[0] - 1.25).abs() < 1.0, "{e:?}");
    }

    /// Walks north then south along x = 1.25, reading the field of `at`
    /// there, on a belief over `maps` from no start; the floors' shares.
    fn span_walk(
        maps: &[FloorMap<'_>],
        at: &FloorMap<'_>,
        steps: usize,
    ) -> ([f32; MAX_SPAN], usize, [f32; 2]) {
        let n = usize::from(maps[0].filter.particles);
        let mut f = ParticleFilter::new(&maps[0], 11);
        let (mut s, mut sc) = (vec![0.0; 5 * n], vec![0.0; 4 * n]);
        f.start_on(maps, &mut s);
        for k in 0..steps {
            let h = if (k / 6) % 2 == 0 {
                0.0
            } else {
                core::f32::consts::PI
            };
            let field = at.field_at([1.25, 5.0]).mean;
            f.step_on(maps, &mut s, &mut sc, &event(h, field));
        }
        let (g, e) = f.estimate_on(maps, &s);
        (f.floor_shares(&s), g, e)
    }

    /// A belief over two floors whose maps differ in their field only
    /// settles on the floor whose field the walker reads, in either order
    /// of the maps, and finds the walker's column there.
    #[test]
    fn a_belief_over_two_floors_finds_the_floor_by_its_field() {
        let a = bytes();
        let mut b = bytes();
        // The other floor's known field below the prior where this one's is
        // above it.
        for (k, m) in b.mean.iter_mut().enumerate() {
            if k % 2 == 1 && *m != 0 {
                *m = (-(*m as i8)).wrapping_sub(20) as u8;
            }
        }
        let (mut ma, mut mb) = (map(&a), map(&b));
        ma.filter.field_after_steps = 0;
        mb.filter.field_after_steps = 0;
        let (shares, g, e) = span_walk(&[ma, mb], &ma, 30);
        assert!(shares[0] > 0.95 && g == 0, "{shares:?}");
        assert!((shares[0] + shares[1] - 1.0).abs() < 1e-3, "{shares:?}");
        assert!((e[0] - 1.25).abs() < 1.0, "{e:?}");
        // Where one floor's survey found the field no help (its weight 0),
        // it does not tell the floors apart either: on walkable floors
        // alike, the belief stays split.
        let mut nb = mb;
        nb.filter.field_weight = 0.0;
        assert_eq!(floor_evidence(&[ma, nb]), 0.0);
        assert_eq!(floor_evidence(&[ma, mb]), ma.filter.field_weight);
        let (shares, _, _) = span_walk(&[ma, nb], &ma, 30);
        assert!((shares[0] - 0.5).abs() < 0.2, "{shares:?}");
        let (shares, g, _) = span_walk(&[mb, ma], &ma, 30);
        assert!(shares[1] > 0.95 && g == 1, "{shares:?}");
        // And the other floor's field read: the other floor.
        let (shares, g, _) = span_walk(&[ma, mb], &mb, 30);
        assert!(shares[1] > 0.95 && g == 1, "{shares:?}");
    }

    /// Without the field (its weight 0 and the same field on both), the
    /// walls tell the floors apart: a walk that goes 9 m north fits a
    /// floor open there and not one whose only room is 2 m deep.
    #[test]
    fn walls_alone_tell_the_floor_a_walk_fits() {
        let open = bytes();
        let mut room = bytes();
        room.walkable.fill(0);
        for y in 0..4 {
            for x in 0..20 {
                let i = y * 20 + x;
                room.walkable[i / 8] |= 1 << (i % 8);
            }
        }
        let (mut mo, mut mr) = (map(&open), map(&room));
        for m in [&mut mo, &mut mr] {
            m.filter.field_weight = 0.0;
        }
        let n = usize::from(mo.filter.particles);
        let maps = [mr, mo];
        let mut f = ParticleFilter::new(&mr, 5);
        let (mut s, mut sc) = (vec![0.0; 5 * n], vec![0.0; 4 * n]);
        f.start_on(&maps, &mut s);
        let before = f.floor_shares(&s);
        assert!((before[0] - 0.5).abs() < 1e-3, "{before:?}");
        // South to the floor's edge, then north 9 m.
        for k in 0..30 {
            let h = if k < 12 { core::f32::consts::PI } else { 0.0 };
            f.step_on(&maps, &mut s, &mut sc, &event(h, [20.0, -40.0]));
        }
        let shares = f.floor_shares(&s);
        assert!(shares[1] > 0.9, "{shares:?}");
        assert_eq!(f.estimate_on(&maps, &s).0, 1);
    }

    /// A belief over one floor is the one-floor filter's, particle for
    /// particle.
    #[test]
    fn a_belief_over_one_floor_is_the_one_floor_filter() {
        let b = bytes();
        let m = map(&b);
        let n = usize::from(m.filter.particles);
        let (mut f1, mut f2) = (ParticleFilter::new(&m, 9), ParticleFilter::new(&m, 9));
        let (mut s1, mut s2, mut sc) = (vec![0.0; 5 * n], vec![0.0; 5 * n], vec![0.0; 4 * n]);
        f1.start(&m, &mut s1, None);
        f2.start_on(&[m], &mut s2);
        for k in 0..50 {
            let e = event(0.1 * k as f32, m.field_at([1.0, 0.2 * k as f32]).mean);
            f1.step(&m, &mut s1, &mut sc, &e);
            f2.step_on(&[m], &mut s2, &mut sc, &e);
        }
        assert_eq!(s1, s2);
        assert_eq!(f1.estimate(&m, &s1), f2.estimate_on(&[m], &s2).1);
    }

    #[test]
    fn the_same_seed_gives_the_same_particles() {
        let b = bytes();
        let m = map(&b);
        let n = usize::from(m.filter.particles);
        let run = |seed| {
            let mut f = ParticleFilter::new(&m, seed);
            let (mut s, mut sc) = (vec![0.0; 5 * n], vec![0.0; 4 * n]);
            f.start(&m, &mut s, None);
            for _ in 0..5 {
                f.step(&m, &mut s, &mut sc, &event(0.3, [20.0, -40.0]));
            }
            s
        };
        assert_eq!(run(5), run(5));
        assert_ne!(run(5), run(6));
    }
}
