//! The path filter: a hidden Markov model whose states are the places the
//! training walks went through, in their order; the same code on the board
//! and on the host.
//!
//! Where the same paths are walked again (IPIN's repetitions, a robot's
//! rounds) the position along a known path is what is to be found. A single
//! window cannot tell two stretches with similar fields apart, and a network
//! that feeds back its own single estimate drifts along a corridor once it
//! is off. The filter keeps every hypothesis instead. Each training walk is
//! cut into *nodes* of `block` readings; a node holds its position and the
//! block's mean heading-free field (`|m_h|`, `m_z`, world frame,
//! standardised). Every block of the walk being located moves the
//! probability mass along the walks (0 to 3 nodes: standing to twice the
//! mapped speed), lets a little of it jump to the nearest node of another
//! pass close by going the same way (where paths meet or repeat), and weighs
//! it by how well the node's field matches, after taking off the walk's own
//! field offset (a phone's calibration moves between walks), followed as a
//! slow average of the readings minus the field the belief expects.
//! Where the map has one, the block's turn (the mean rate of the device's
//! heading, the gyroscope's vertical axis in the world frame, which no
//! magnetic disturbance bends) weighs it too, against the rate the node's
//! own walk turned at there ([`Turn`]): corners and bends tell stretches of
//! like field apart.
//!
//! The map is borrowed from a weight file (little-endian integers, checked
//! by [`PathMap::check`]); the belief is two `f32` slices of one value per
//! node that the caller owns. Nothing allocates, nothing panics: an empty or
//! inconsistent map is refused when the weights are decoded.

use serde::{Deserialize, Serialize};

/// Why a path map was refused. A weight file reports it as the
/// [`crate::format::weights::WeightError`] variant of the same name, with
/// the same text.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum MapError {
    /// A slice's length does not match the node count, or a jump target is
    /// out of range.
    Shape(&'static str),
    /// A parameter is out of range. Names it.
    BadValue(&'static str),
}

impl core::fmt::Display for MapError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match *self {
            MapError::Shape(l) => write!(f, "layer `{l}`: shape mismatch"),
            MapError::BadValue(v) => write!(f, "field `{v}` out of range"),
        }
    }
}

impl core::error::Error for MapError {}

/// Positions are stored in decimetres.
pub const POS_SCALE: f32 = 10.0;
/// Standardised field values are stored in 1/1024ths.
pub const FIELD_SCALE: f32 = 1024.0;

/// The filter's parameters, as the trainer chose them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Params {
    /// Readings per node and per update.
    pub block: u16,
    /// Standard deviation of a node's standardised field.
    pub sigma: f32,
    /// Probabilities of moving 0, 1, 2 or 3 nodes per block.
    pub moves: [f32; 4],
    /// Probability per block of jumping to another pass's nearest node.
    pub p_jump: f32,
    /// Standard deviation of the start position, metres.
    pub start_sigma_m: f32,
    /// Standard deviation of the network's position, metres.
    pub fix_sigma_m: f32,
    /// The estimate averages the nodes this near the most probable one, metres.
    pub mode_radius_m: f32,
    /// Time constant of the walk's field offset, seconds (0: off).
    pub bias_tau_s: f32,
    /// Largest offset followed, in the field's own unit.
    pub bias_max: f32,
    /// Mean of `|m_h|` and `m_z` over the map (the standardisation).
    pub mean: [f32; 2],
    /// Their standard deviations.
    pub std: [f32; 2],
}

/// Standardised turn rates are stored in 1/1024ths of a radian a second.
pub const TURN_SCALE: f32 = 1024.0;

/// The most blocks a turn rate is averaged over ([`Turn::blocks`]).
pub const MAX_TURN_BLOCKS: usize = 8;

/// The turn at each node: the mean rate of the walk's heading (the
/// world-frame gyroscope's vertical axis, rad/s) over the node's block and
/// the `blocks - 1` before it on its pass, and how far the walk being
/// located, averaged the same way ([`TurnHistory`]), may stray from it
/// (weight format version 5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Turn<'a> {
    /// Standard deviation of a block's rate about its node's, rad/s.
    pub sigma: f32,
    /// Blocks the rates are averaged over, 1 to [`MAX_TURN_BLOCKS`].
    pub blocks: u8,
    /// The rate per node, `i16` in 1/1024ths of a rad/s.
    #[serde(borrow)]
    pub rate: &'a [u8],
}

impl Turn<'_> {
    /// Node `i`'s rate, rad/s.
    pub fn at(&self, i: usize) -> f32 {
        f32::from(i16_at(self.rate, i)) / TURN_SCALE
    }
}

/// The last blocks' turn rates of the walk being located, for their mean
/// over [`Turn::blocks`] (fewer at the start, as a node near its pass's
/// start averages fewer).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TurnHistory {
    rates: [f32; MAX_TURN_BLOCKS],
    next: u8,
    filled: u8,
}

impl TurnHistory {
    /// No block yet.
    pub const fn new() -> Self {
        TurnHistory {
            rates: [0.0; MAX_TURN_BLOCKS],
            next: 0,
            filled: 0,
        }
    }

    /// Adds a block's rate; returns the mean of the last `blocks` (at most
    /// [`MAX_TURN_BLOCKS`], at least 1), oldest first.
    pub fn push(&mut self, rate: f32, blocks: u8) -> f32 {
        let n = MAX_TURN_BLOCKS;
        self.rates[usize::from(self.next) % n] = rate;
        self.next = ((usize::from(self.next) + 1) % n) as u8;
        self.filled = (usize::from(self.filled) + 1).min(n) as u8;
        let k = usize::from(blocks).clamp(1, usize::from(self.filled));
        let mut sum = 0.0f32;
        for j in (1..=k).rev() {
            sum += self.rates[(usize::from(self.next) + n - j) % n];
        }
        sum / k as f32
    }

    /// Forgets the blocks (a new belief, or a gap in the readings).
    pub fn clear(&mut self) {
        *self = TurnHistory::new();
    }
}

/// A map of nodes, borrowed from a weight file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PathMap<'a> {
    /// The parameters.
    pub params: Params,
    /// `x, y` per node, `i16` decimetres.
    #[serde(borrow)]
    pub pos: &'a [u8],
    /// `|m_h|, m_z` per node, standardised, `i16` in 1/1024ths.
    #[serde(borrow)]
    pub field: &'a [u8],
    /// One bit per node (LSB first): the node ends its pass.
    #[serde(borrow)]
    pub last: &'a [u8],
    /// Jump targets per node.
    #[serde(borrow)]
    pub jump_count: &'a [u8],
    /// The targets, `u16` node indices, node after node.
    #[serde(borrow)]
    pub jumps: &'a [u8],
    /// The nodes' turns (None: the field alone weighs). Stored after the
    /// rest of a version 5 file, so that a file without it keeps the
    /// layout of versions 2 to 4 ([`crate::format::weights`]).
    #[serde(skip)]
    pub turn: Option<Turn<'a>>,
}

pub(crate) fn i16_at(b: &[u8], i: usize) -> i16 {
    i16::from_le_bytes([b[2 * i], b[2 * i + 1]])
}

pub(crate) fn u16_at(b: &[u8], i: usize) -> u16 {
    u16::from_le_bytes([b[2 * i], b[2 * i + 1]])
}

pub(crate) fn positive(v: f32) -> bool {
    v.is_finite() && v > 0.0
}

/// The squared distance between two points.
pub(crate) fn dist2(a: [f32; 2], b: [f32; 2]) -> f32 {
    (a[0] - b[0]) * (a[0] - b[0]) + (a[1] - b[1]) * (a[1] - b[1])
}

/// `raw` standardised by `mean` and `std`.
pub(crate) fn standardised(raw: [f32; 2], mean: [f32; 2], std: [f32; 2]) -> [f32; 2] {
    [(raw[0] - mean[0]) / std[0], (raw[1] - mean[1]) / std[1]]
}

/// Follows the walk's field offset `bias` (standardised) over `dt`
/// seconds: a slow average (time constant `tau_s`) of the standardised
/// reading `z` minus the field the belief `expected`, within `max` (in the
/// field's own unit, so `max / std` standardised).
pub(crate) fn follow_offset(
    bias: &mut [f32; 2],
    z: [f32; 2],
    expected: [f32; 2],
    dt: f32,
    tau_s: f32,
    max: f32,
    std: [f32; 2],
) {
    let a = (dt / tau_s).clamp(0.0, 1.0);
    for c in 0..2 {
        let lim = max / std[c];
        let r = z[c] - expected[c];
        // max/min, not clamp: clamp's assertion on bounds not known at
        // compile time formats floats (10 KB of code on the board).
        #[allow(clippy::manual_clamp)]
        let b = ((1.0 - a) * bias[c] + a * r).max(-lim).min(lim);
        bias[c] = b;
    }
}

impl PathMap<'_> {
    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.jump_count.len()
    }

    /// Whether the map has no node (refused by [`PathMap::check`]).
    pub fn is_empty(&self) -> bool {
        self.jump_count.is_empty()
    }

    /// Node `i`'s position, metres.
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

    fn is_last(&self, i: usize) -> bool {
        self.last[i / 8] & (1 << (i % 8)) != 0
    }

    /// Checks every length against the node count, every jump target, and
    /// every parameter.
    ///
    /// # Errors
    /// [`MapError::Shape`] (`"path_map"`) or [`MapError::BadValue`]
    /// naming the parameter.
    pub fn check(&self) -> Result<(), MapError> {
        let n = self.len();
        let shape = Err(MapError::Shape("path_map"));
        if n == 0
            || n > usize::from(u16::MAX)
            || self.pos.len() != 4 * n
            || self.field.len() != 4 * n
            || self.last.len() != n.div_ceil(8)
        {
            return shape;
        }
        let total: usize = self.jump_count.iter().map(|c| usize::from(*c)).sum();
        if self.jumps.len() != 2 * total {
            return shape;
        }
        if (0..total).any(|k| usize::from(u16_at(self.jumps, k)) >= n) {
            return shape;
        }
        if let Some(t) = &self.turn {
            if t.rate.len() != 2 * n {
                return Err(MapError::Shape("path_map.turn"));
            }
            if !positive(t.sigma) {
                return Err(MapError::BadValue("path_map.turn.sigma"));
            }
            if !(1..=MAX_TURN_BLOCKS).contains(&usize::from(t.blocks)) {
                return Err(MapError::BadValue("path_map.turn.blocks"));
            }
        }
        let p = &self.params;
        if p.block == 0 {
            return Err(MapError::BadValue("path_map.block"));
        }
        for (name, v) in [
            ("path_map.sigma", p.sigma),
            ("path_map.start_sigma_m", p.start_sigma_m),
            ("path_map.fix_sigma_m", p.fix_sigma_m),
            ("path_map.mode_radius_m", p.mode_radius_m),
            ("path_map.std", p.std[0]),
            ("path_map.std", p.std[1]),
        ] {
            if !positive(v) {
                return Err(MapError::BadValue(name));
            }
        }
        if !(p.mean[0].is_finite() && p.mean[1].is_finite()) {
            return Err(MapError::BadValue("path_map.mean"));
        }
        if p.moves.iter().any(|m| !(m.is_finite() && *m >= 0.0)) || !positive(p.moves.iter().sum())
        {
            return Err(MapError::BadValue("path_map.moves"));
        }
        if !(p.p_jump.is_finite() && (0.0..1.0).contains(&p.p_jump)) {
            return Err(MapError::BadValue("path_map.p_jump"));
        }
        if !(p.bias_tau_s.is_finite() && p.bias_tau_s >= 0.0) {
            return Err(MapError::BadValue("path_map.bias_tau_s"));
        }
        if !(p.bias_max.is_finite() && p.bias_max >= 0.0) {
            return Err(MapError::BadValue("path_map.bias_max"));
        }
        Ok(())
    }

    /// The belief at the start: a Gaussian of `start_sigma_m` about
    /// `start`, or uniform over the nodes without one, in `p` (one value per
    /// node); the walk's offset zeroed.
    pub fn start(&self, p: &mut [f32], bias: &mut [f32; 2], start: Option<[f32; 2]>) {
        let s2 = 2.0 * self.params.start_sigma_m * self.params.start_sigma_m;
        for (i, v) in p.iter_mut().enumerate().take(self.len()) {
            *v = match start {
                Some(start) => libm::expf(-dist2(self.pos(i), start) / s2),
                None => 1.0,
            };
        }
        normalise(&mut p[..self.len()]);
        *bias = [0.0; 2];
    }

    /// One block: moves the mass of `p` (using `next` as scratch), weighs it
    /// by the block's mean field (`|m_h|`, `m_z`, not standardised) after
    /// the walk's offset `bias`, and by its turn where the map has
    /// [`Turn`]s, and follows the offset over the block's `dt` seconds. `p`
    /// and `next` hold at least [`PathMap::len`] values.
    pub fn step(
        &self,
        p: &mut [f32],
        next: &mut [f32],
        bias: &mut [f32; 2],
        block: Block,
        dt: f32,
    ) {
        let raw = block.field;
        let n = self.len();
        let (p, next) = (&mut p[..n], &mut next[..n]);
        let par = &self.params;
        let total: f32 = par.moves.iter().sum();
        next.iter_mut().for_each(|v| *v = 0.0);
        let mut k = 0usize; // the first jump target of node i
        for (i, &m) in p.iter().enumerate() {
            let count = usize::from(self.jump_count[i]);
            if m >= 1e-12 {
                let stay = if count == 0 { 1.0 } else { 1.0 - par.p_jump };
                // Moves stop at the pass's last node.
                let mut to = i;
                for (d, pm) in par.moves.iter().enumerate() {
                    if d > 0 && !self.is_last(to) && to + 1 < n {
                        to += 1;
                    }
                    next[to] += m * stay * pm / total;
                }
                if count > 0 {
                    let share = m * par.p_jump / count as f32;
                    for j in 0..count {
                        next[usize::from(u16_at(self.jumps, k + j))] += share;
                    }
                }
            }
            k += count;
        }
        let z = standardised(raw, par.mean, par.std);
        let o = [z[0] - bias[0], z[1] - bias[1]];
        let w = 0.5 / (par.sigma * par.sigma);
        let wt = self.turn.map_or(0.0, |t| 0.5 / (t.sigma * t.sigma));
        for (i, (v, q)) in p.iter_mut().zip(next.iter()).enumerate() {
            // A node no mass reached stays empty (the same bits as weighing
            // it: 0 times a finite weight), at no cost.
            if *q == 0.0 {
                *v = 0.0;
                continue;
            }
            let f = self.field(i);
            let d2 = (o[0] - f[0]) * (o[0] - f[0]) + (o[1] - f[1]) * (o[1] - f[1]);
            // A floor keeps one outlying reading from wiping out the truth.
            *v = *q * (libm::expf(-w * d2) + 1e-3);
            if let Some(t) = &self.turn {
                // The turn has a floor of its own: a jolt of the phone's
                // heading does not wipe out the field's evidence.
                let dr = block.turn - t.at(i);
                *v *= libm::expf(-wt * dr * dr) + 1e-3;
            }
        }
        normalise(p);
        if par.bias_tau_s > 0.0 {
            let mut expected = [0.0f32; 2];
            for (i, v) in p.iter().enumerate() {
                let f = self.field(i);
                expected[0] += v * f[0];
                expected[1] += v * f[1];
            }
            follow_offset(bias, z, expected, dt, par.bias_tau_s, par.bias_max, par.std);
        }
    }

    /// Weighs `p` by a position estimate (the network's).
    pub fn fix(&self, p: &mut [f32], at: [f32; 2]) {
        let w = 0.5 / (self.params.fix_sigma_m * self.params.fix_sigma_m);
        let p = &mut p[..self.len()];
        for (i, v) in p.iter_mut().enumerate() {
            *v *= libm::expf(-w * dist2(self.pos(i), at)) + 1e-6;
        }
        normalise(p);
    }

    /// The estimate: the posterior mean of the nodes within `mode_radius_m`
    /// of the most probable one.
    pub fn estimate(&self, p: &[f32]) -> [f32; 2] {
        let p = &p[..self.len()];
        let mut best = 0;
        for (i, v) in p.iter().enumerate() {
            if *v > p[best] {
                best = i;
            }
        }
        let c = self.pos(best);
        let r2 = self.params.mode_radius_m * self.params.mode_radius_m;
        let (mut sx, mut sy, mut sw) = (0.0f32, 0.0f32, 0.0f32);
        for (i, v) in p.iter().enumerate() {
            let q = self.pos(i);
            if dist2(q, c) <= r2 {
                sx += v * q[0];
                sy += v * q[1];
                sw += v;
            }
        }
        if sw > 0.0 {
            [sx / sw, sy / sw]
        } else {
            c
        }
    }
}

/// Scales `p` to sum 1 (uniform when its sum is 0 or not finite).
pub(crate) fn normalise(p: &mut [f32]) {
    let s: f32 = p.iter().sum();
    if s > 0.0 && s.is_finite() {
        let k = 1.0 / s;
        p.iter_mut().for_each(|v| *v *= k);
    } else {
        let u = 1.0 / p.len().max(1) as f32;
        p.iter_mut().for_each(|v| *v = u);
    }
}

/// What a block of readings gives the filter.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Block {
    /// The mean heading-free field, `|m_h|, m_z`, world frame.
    pub field: [f32; 2],
    /// The mean rate of the heading, rad/s (the world-frame gyroscope's
    /// vertical axis).
    pub turn: f32,
}

/// The rate of a reading's heading, rad/s: the vertical axis of the
/// angular rate `gyro` turned into the world frame by the attitude `q`
/// (`[w, x, y, z]`, device to world).
pub fn turn_rate(q: [f32; 4], gyro: [f32; 3]) -> f32 {
    crate::pipeline::attitude::rotate(crate::pipeline::attitude::quat(q), gyro)[2]
}

/// The mean heading-free field and turn rate of a block of world-frame
/// readings.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BlockMean {
    sum: [f32; 3],
    n: u16,
}

impl BlockMean {
    /// An empty block.
    pub const fn new() -> Self {
        BlockMean {
            sum: [0.0; 3],
            n: 0,
        }
    }

    /// Adds a reading's world-frame field and the vertical axis of its
    /// world-frame angular rate; returns the block's means when it is the
    /// block's `block`-th, and starts the next block.
    pub fn push(&mut self, world: [f32; 3], turn: f32, block: u16) -> Option<Block> {
        self.sum[0] += libm::sqrtf(world[0] * world[0] + world[1] * world[1]);
        self.sum[1] += world[2];
        self.sum[2] += turn;
        self.n += 1;
        if self.n < block {
            return None;
        }
        let k = f32::from(self.n);
        let mean = Block {
            field: [self.sum[0] / k, self.sum[1] / k],
            turn: self.sum[2] / k,
        };
        *self = BlockMean::new();
        Some(mean)
    }

    /// Drops a partial block.
    pub fn clear(&mut self) {
        *self = BlockMean::new();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::vec::Vec;

    /// A straight corridor walked once, 0.1 m a node, with a field ramp in
    /// `m_z`; nodes 0..n.
    fn corridor(n: usize) -> Bytes {
        let mut pos = Vec::new();
        let mut field = Vec::new();
        for i in 0..n {
            for v in [i as i16, 0i16] {
                pos.extend(v.to_le_bytes());
            }
            let z = ((i as f32 / n as f32) * 4.0 - 2.0) * FIELD_SCALE;
            for v in [0i16, z as i16] {
                field.extend(v.to_le_bytes());
            }
        }
        let mut last = std::vec![0u8; n.div_ceil(8)];
        last[(n - 1) / 8] |= 1 << ((n - 1) % 8);
        (pos, field, last, std::vec![0u8; n])
    }

    fn params() -> Params {
        Params {
            block: 10,
            sigma: 0.3,
            moves: [0.25, 0.5, 0.15, 0.1],
            p_jump: 0.02,
            start_sigma_m: 3.0,
            fix_sigma_m: 6.0,
            mode_radius_m: 1.0,
            bias_tau_s: 0.0,
            bias_max: 8.0,
            mean: [0.0; 2],
            std: [1.0; 2],
        }
    }

    type Bytes = (Vec<u8>, Vec<u8>, Vec<u8>, Vec<u8>);

    /// The map of a corridor's bytes, without jumps.
    fn map(b: &Bytes) -> PathMap<'_> {
        PathMap {
            params: params(),
            pos: &b.0,
            field: &b.1,
            last: &b.2,
            jump_count: &b.3,
            jumps: &[],
            turn: None,
        }
    }

    #[test]
    fn follows_a_walk_along_a_ramp() {
        let bytes = corridor(200);
        let map = map(&bytes);
        map.check().unwrap();
        let (mut p, mut next, mut bias) = (std::vec![0.0; 200], std::vec![0.0; 200], [0.0; 2]);
        map.start(&mut p, &mut bias, Some([2.0, 0.0]));
        // The walker moves one node a block; the field it reads is node i's.
        for i in 0..150 {
            let z = (i as f32 / 200.0) * 4.0 - 2.0;
            let block = Block {
                field: [0.0, z],
                turn: 0.0,
            };
            map.step(&mut p, &mut next, &mut bias, block, 0.2);
        }
        let e = map.estimate(&p);
        assert!((e[0] - 14.9).abs() < 1.0 && e[1] == 0.0, "{e:?}");
        assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    }

    #[test]
    fn the_turn_tells_two_passes_of_like_field_apart() {
        // Two corridors 10 m apart with the same field, walked once each;
        // the second bends (0.5 rad/s) over its nodes 40 to 60.
        let n = 100;
        let (mut pos, mut rate) = (Vec::new(), Vec::new());
        for pass in 0..2 {
            for i in 0..n {
                for v in [i as i16, 100 * pass as i16] {
                    pos.extend(v.to_le_bytes());
                }
                let r = if pass == 1 && (40..60).contains(&i) {
                    0.5
                } else {
                    0.0
                };
                rate.extend(((r * TURN_SCALE) as i16).to_le_bytes());
            }
        }
        let field = std::vec![0u8; 8 * n];
        let mut last = std::vec![0u8; (2 * n).div_ceil(8)];
        for end in [n - 1, 2 * n - 1] {
            last[end / 8] |= 1 << (end % 8);
        }
        let counts = std::vec![0u8; 2 * n];
        let plain = PathMap {
            params: params(),
            pos: &pos,
            field: &field,
            last: &last,
            jump_count: &counts,
            jumps: &[],
            turn: None,
        };
        let turning = PathMap {
            turn: Some(Turn {
                sigma: 0.1,
                blocks: 1,
                rate: &rate,
            }),
            ..plain
        };
        turning.check().unwrap();
        // The walker goes down the second corridor, one node a block, from
        // no start.
        let walk = |map: &PathMap<'_>| {
            let (mut p, mut next, mut bias) =
                (std::vec![0.0; 2 * n], std::vec![0.0; 2 * n], [0.0; 2]);
            map.start(&mut p, &mut bias, None);
            for i in 0..70 {
                let turn = if (40..60).contains(&i) { 0.5 } else { 0.0 };
                let block = Block {
                    field: [0.0, 0.0],
                    turn,
                };
                map.step(&mut p, &mut next, &mut bias, block, 0.2);
            }
            p[n..].iter().sum::<f32>()
        };
        // The field alone cannot tell the corridors apart; the turn can.
        assert!((walk(&plain) - 0.5).abs() < 1e-3, "{}", walk(&plain));
        assert!(walk(&turning) > 0.999, "{}", walk(&turning));
        // Turns of the wrong length, or a deviation that is not positive.
        let bad = PathMap {
            turn: Some(Turn {
                sigma: 0.1,
                blocks: 1,
                rate: &rate[2..],
            }),
            ..plain
        };
        assert_eq!(bad.check(), Err(MapError::Shape("path_map.turn")));
        let bad = PathMap {
            turn: Some(Turn {
                sigma: -1.0,
                blocks: 1,
                rate: &rate,
            }),
            ..plain
        };
        assert_eq!(bad.check(), Err(MapError::BadValue("path_map.turn.sigma")));
        for blocks in [0, 9] {
            let bad = PathMap {
                turn: Some(Turn {
                    sigma: 0.1,
                    blocks,
                    rate: &rate,
                }),
                ..plain
            };
            assert_eq!(bad.check(), Err(MapError::BadValue("path_map.turn.blocks")));
        }
    }

    #[test]
    fn the_turn_history_averages_the_last_blocks() {
        let mut h = TurnHistory::new();
        // Fewer than `blocks` at the start: the mean of what there is.
        assert_eq!(h.push(3.0, 3), 3.0);
        assert_eq!(h.push(6.0, 3), 4.5);
        assert_eq!(h.push(9.0, 3), 6.0);
        assert_eq!(h.push(0.0, 3), 5.0);
        // One block: the block's own rate; past the ring's length, the last.
        assert_eq!(h.push(1.5, 1), 1.5);
        for k in 0..20 {
            h.push(k as f32, 8);
        }
        assert_eq!(h.push(20.0, 8), (13..=20).sum::<i32>() as f32 / 8.0);
        h.clear();
        assert_eq!(h.push(2.0, 8), 2.0);
    }

    #[test]
    fn inconsistent_maps_are_refused() {
        let bytes = corridor(16);
        let good = map(&bytes);
        let pos = &bytes.0;
        good.check().unwrap();
        let one = [1u8; 16];
        let target_out = 16u16.to_le_bytes().repeat(16);
        for (bad, want) in [
            (
                PathMap {
                    pos: &pos[..8],
                    ..good
                },
                MapError::Shape("path_map"),
            ),
            (PathMap { last: &[], ..good }, MapError::Shape("path_map")),
            (
                PathMap {
                    jump_count: &one,
                    ..good
                },
                MapError::Shape("path_map"),
            ),
            (
                PathMap {
                    jump_count: &one,
                    jumps: &target_out,
                    ..good
                },
                MapError::Shape("path_map"),
            ),
            (
                PathMap {
                    params: Params {
                        sigma: f32::NAN,
                        ..params()
                    },
                    ..good
                },
                MapError::BadValue("path_map.sigma"),
            ),
            (
                PathMap {
                    params: Params {
                        moves: [0.0; 4],
                        ..params()
                    },
                    ..good
                },
                MapError::BadValue("path_map.moves"),
            ),
            (
                PathMap {
                    params: Params {
                        block: 0,
                        ..params()
                    },
                    ..good
                },
                MapError::BadValue("path_map.block"),
            ),
        ] {
            assert_eq!(bad.check(), Err(want));
        }
    }
}
