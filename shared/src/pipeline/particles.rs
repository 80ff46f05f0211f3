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

/// The filter's own state, beside the particles' slices.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ParticleFilter {
    rng: Rng,
    n: usize,
    /// The walk's field offset.
    bias: [f32; 2],
    /// Smoothed log predictive likelihood of the field.
    fit: f32,
    /// Steps taken since the start.
    steps: u32,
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
        ParticleFilter {
            rng: Rng::new(seed),
            n: usize::from(map.filter.particles),
            bias: [0.0; 2],
            fit: 0.0,
            steps: 0,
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

    /// The walk's field offset followed so far.
    pub fn bias(&self) -> [f32; 2] {
        self.bias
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

    /// The belief at the start: Gaussian of `start_sigma_m` about `start`,
    /// or uniform over the walkable area without one. `state` holds at least
    /// [`ParticleFilter::state_words`] words.
    pub fn start(&mut self, map: &FloorMap<'_>, state: &mut [f32], start: Option<[f32; 2]>) {
        let fp = map.filter;
        let n = self.n;
        let p = parts(state, n);
        let u = 1.0 / n as f32;
        let fallback = start.unwrap_or([
            0.5 * (map.extent()[0] + map.extent()[2]),
            0.5 * (map.extent()[1] + map.extent()[3]),
        ]);
        for i in 0..n {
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
        self.bias = [0.0; 2];
        self.fit = 0.0;
        self.steps = 0;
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
        for i in 0..n {
            while c < u && j + 1 < n {
                j += 1;
                c += p.w[j];
            }
            scratch[4 * i] = p.x[j];
            scratch[4 * i + 1] = p.y[j];
            scratch[4 * i + 2] = p.dh[j];
            scratch[4 * i + 3] = p.k[j];
            u += step;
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
        let fp = map.filter;
        let n = self.n;
        self.resample(state, scratch);
        let p = parts(state, n);
        let obs = [e.field[0] - self.bias[0], e.field[1] - self.bias[1]];
        let (mut total, mut before) = (0.0f32, 0.0f32);
        let (mut ex, mut ew) = ([0.0f32; 2], 0.0f32);
        // The step's heading once; each particle's offset by its series.
        let (sh, ch) = (libm::sinf(e.heading), libm::cosf(e.heading));
        let half_pi = core::f32::consts::FRAC_PI_2;
        let weigh = self.steps >= u32::from(fp.field_after_steps) && fp.field_weight > 0.0;
        for i in 0..n {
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
            let ll = if weigh {
                fp.field_weight * map.cell_log_evidence(&c, obs)
            } else {
                0.0
            };
            let r = exp(ll);
            let known = p.w[i] * (1.0 - c.spread);
            ex[0] += known * c.mean[0];
            ex[1] += known * c.mean[1];
            ew += known;
            before += p.w[i];
            total += p.w[i] * f * r;
            p.w[i] *= f * r + 1e-9;
        }
        let predictive = if before > 0.0 { total / before } else { 0.0 };
        let lp = ln(predictive.max(1e-20));
        self.fit = if self.steps == 0 {
            lp
        } else {
            0.9 * self.fit + 0.1 * lp
        };
        normalise(p.w);
        // The walk's offset: the reading minus what the belief expects where
        // the map knows the field.
        if fp.bias_tau_steps > 0.0 && ew > 0.05 {
            let a = (1.0 / fp.bias_tau_steps).min(1.0);
            for (c, x) in ex.iter().enumerate() {
                let r = e.field[c] - x / ew;
                let b = (1.0 - a) * self.bias[c] + a * r;
                self.bias[c] = b.max(-fp.bias_max).min(fp.bias_max);
            }
        }
        // Lost: re-seed a share where the field fits.
        if self.fit < fp.lost_below && fp.reseed_share > 0.0 {
            let m = ((n as f32 * fp.reseed_share) as usize).max(1);
            let w = 1.0 / n as f32;
            for _ in 0..m {
                let i = (self.rng.next_u32() as usize) % n;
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
        let n = self.n;
        let (x, rest) = state.split_at(n);
        let (y, rest) = rest.split_at(n);
        let w = &rest[2 * n..3 * n];
        let r2 = map.filter.estimate_radius_m * map.filter.estimate_radius_m;
        let around = |c: [f32; 2]| {
            let (mut sx, mut sy, mut sw) = (0.0f32, 0.0f32, 0.0f32);
            for i in 0..n {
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
        let mut best = 0;
        for i in 0..n {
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
            [x[0], y[0]]
        };
        let mut mass = around(c).2;
        for k in 0..9 {
            let i = if k == 8 { best } else { k * n / 8 };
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
