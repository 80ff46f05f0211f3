//! The floor map: the heading-free field over the whole floor with its
//! uncertainty, and where one can walk, borrowed from a weight file.
//!
//! Two grids, each with its south-west corner in metres in the map's
//! frame. The *field grid* (over the survey's extent) holds per cell the field's posterior mean
//! (`|m_h|`, `m_z`, a Gaussian-process estimate from the survey made on the
//! host) and its posterior standard deviation as a share of the prior's:
//! 0 where the survey went, 1 far from it, where the map knows nothing and
//! its mean is the prior's. The *walkable grid* (finer, from the floor plan
//! where there is one, and from the survey's coverage) has one bit a cell.
//!
//! What a step's field says about a place is the likelihood ratio of the
//! reading under the cell's posterior and under the prior
//! ([`FloorMap::log_evidence`]): far from the survey the two are the same
//! and the ratio is 1, so an unknown place neither attracts nor repels.
//!
//! Little-endian bytes, checked by [`FloorMap::check`]; nothing allocates
//! and nothing panics.

use serde::{Deserialize, Serialize};

use crate::pipeline::pathfilter::MapError;
use crate::pipeline::pdr::PdrParams;

/// The field's codes are `i8` steps of `prior_std * FIELD_RANGE / 127`
/// about the prior mean.
pub const FIELD_RANGE: f32 = 4.0;

/// A floor map, borrowed from a weight file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FloorMap<'a> {
    /// The walkable grid's south-west corner, metres.
    pub origin: [f32; 2],
    /// The field grid's south-west corner, metres (it covers the survey,
    /// which may be less than the floor).
    pub field_origin: [f32; 2],
    /// Side of a field cell, metres.
    pub cell_m: f32,
    /// Field cells along x and y.
    pub size: [u16; 2],
    /// Side of a walkable cell, metres.
    pub walk_cell_m: f32,
    /// Walkable cells along x and y.
    pub walk_size: [u16; 2],
    /// The prior's mean of `|m_h|`, `m_z`.
    pub prior_mean: [f32; 2],
    /// The prior's standard deviation (the field's spread over the floor).
    pub prior_std: [f32; 2],
    /// A reading's own noise, standard deviation, in the field's unit.
    pub noise: [f32; 2],
    /// Per field cell, row after row (x fastest): `|m_h|` then `m_z`, `i8`
    /// codes ([`FIELD_RANGE`]).
    #[serde(borrow)]
    pub mean: &'a [u8],
    /// Per field cell: the posterior standard deviation over the prior's,
    /// in 1/255ths.
    #[serde(borrow)]
    pub spread: &'a [u8],
    /// One bit per walkable cell (LSB first, row after row).
    #[serde(borrow)]
    pub walkable: &'a [u8],
    /// The step model.
    pub pdr: PdrParams,
    /// The particle filter's parameters.
    pub filter: FilterParams,
    /// The grids packed (weight file version 13, stored apart): `mean`
    /// and `spread` then hold the known cells' values alone, and
    /// `walkable` is empty.
    #[serde(skip)]
    pub packed: Option<Packed<'a>>,
}

/// A floor map's grids packed (weight file version 13), lossless: the
/// field's cells that are the prior's exactly (code 0, spread 255: most
/// of a floor, far from the survey) are not stored, and the walkable grid
/// is its rows' runs. ILC site2/F4's map: 82,912 B as grids.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Packed<'a> {
    /// One bit per field cell (LSB first, row after row): the cells whose
    /// values are stored in `mean` and `spread`, in cell order.
    #[serde(borrow)]
    pub known: &'a [u8],
    /// Per 64 field cells, `u32` little-endian: the known cells before
    /// them.
    #[serde(borrow)]
    pub rank: &'a [u8],
    /// Per walkable row, and one more, `u16` little-endian: the index in
    /// `runs` of its first run.
    #[serde(borrow)]
    pub rows: &'a [u8],
    /// The walkable runs, row by row and along x: `u16` little-endian
    /// pairs, the first cell and one past the last.
    #[serde(borrow)]
    pub runs: &'a [u8],
}

/// A floor map's grids packed ([`Packed`]), owned: what the host writes.
#[cfg(feature = "std")]
#[derive(Debug, Clone, PartialEq)]
pub struct PackedGrids {
    known: std::vec::Vec<u8>,
    rank: std::vec::Vec<u8>,
    rows: std::vec::Vec<u8>,
    runs: std::vec::Vec<u8>,
    mean: std::vec::Vec<u8>,
    spread: std::vec::Vec<u8>,
}

#[cfg(feature = "std")]
impl PackedGrids {
    /// `map`'s grids packed: the field's cells that are not the prior's
    /// exactly, the walkable rows' runs; `None` where `map` is packed
    /// already, or its runs are too many for `u16` indices (then its
    /// grids stay as they are).
    pub fn of(map: &FloorMap<'_>) -> Option<PackedGrids> {
        use std::vec::Vec;
        if map.packed.is_some() {
            return None;
        }
        let cells = map.cells();
        let mut known = std::vec![0u8; cells.div_ceil(8)];
        let (mut rank, mut mean, mut spread) = (Vec::new(), Vec::new(), Vec::new());
        let mut n = 0u32;
        for i in 0..cells {
            if i % 64 == 0 {
                rank.extend(n.to_le_bytes());
            }
            let (a, b, s) = (map.mean[2 * i], map.mean[2 * i + 1], map.spread[i]);
            if (a, b, s) != (0, 0, 255) {
                known[i / 8] |= 1 << (i % 8);
                mean.extend([a, b]);
                spread.push(s);
                n += 1;
            }
        }
        let (nx, ny) = (usize::from(map.walk_size[0]), usize::from(map.walk_size[1]));
        let (mut rows, mut runs) = (Vec::new(), Vec::new());
        let mut count = 0usize;
        for y in 0..ny {
            rows.extend(u16::try_from(count).ok()?.to_le_bytes());
            let mut x = 0;
            while x < nx {
                if map.walkable_cell(y * nx + x) {
                    let start = x;
                    while x < nx && map.walkable_cell(y * nx + x) {
                        x += 1;
                    }
                    runs.extend((start as u16).to_le_bytes());
                    runs.extend((x as u16).to_le_bytes());
                    count += 1;
                } else {
                    x += 1;
                }
            }
        }
        rows.extend(u16::try_from(count).ok()?.to_le_bytes());
        Some(PackedGrids {
            known,
            rank,
            rows,
            runs,
            mean,
            spread,
        })
    }

    /// `base` with these grids in place of its own.
    pub fn view<'a>(&'a self, base: FloorMap<'a>) -> FloorMap<'a> {
        FloorMap {
            mean: &self.mean,
            spread: &self.spread,
            walkable: &[],
            packed: Some(Packed {
                known: &self.known,
                rank: &self.rank,
                rows: &self.rows,
                runs: &self.runs,
            }),
            ..base
        }
    }
}

fn u16_at(b: &[u8], k: usize) -> usize {
    b.get(2 * k..2 * k + 2)
        .map_or(0, |v| usize::from(u16::from_le_bytes([v[0], v[1]])))
}

fn u32_at(b: &[u8], k: usize) -> usize {
    b.get(4 * k..4 * k + 4)
        .map_or(0, |v| u32::from_le_bytes([v[0], v[1], v[2], v[3]]) as usize)
}

impl Packed<'_> {
    /// The index of field cell `i`'s values, where they are stored.
    fn value_index(&self, i: usize) -> Option<usize> {
        let byte = *self.known.get(i / 8)?;
        if byte & (1 << (i % 8)) == 0 {
            return None;
        }
        // The known cells before `i`: its block's count, then the bits of
        // its block before it.
        let block = i / 64;
        let mut n = u32_at(self.rank, block);
        for b in &self.known[8 * block..i / 8] {
            n += b.count_ones() as usize;
        }
        n += (byte & ((1u8 << (i % 8)) - 1)).count_ones() as usize;
        Some(n)
    }

    /// Whether cell `x` of walkable row `y` is in one of its runs.
    fn walkable(&self, x: usize, y: usize) -> bool {
        let (mut lo, mut hi) = (u16_at(self.rows, y), u16_at(self.rows, y + 1));
        // The last run that starts at `x` or before.
        while lo < hi {
            let mid = (lo + hi) / 2;
            if u16_at(self.runs, 2 * mid) <= x {
                lo = mid + 1;
            } else {
                hi = mid;
            }
        }
        lo > 0 && lo > u16_at(self.rows, y) && x < u16_at(self.runs, 2 * (lo - 1) + 1)
    }

    /// What is wrong with it for a map of `cells` field cells and `ny`
    /// walkable rows, if anything: the lengths that the lookups index
    /// (a lookup past the values or the runs reads the prior or no wall,
    /// never out of bounds). That the counts agree with the bits and the
    /// runs are in order is the host's ([`PackedGrids::of`], checked on
    /// the host by [`Packed::consistent`]); the file's CRC and signature
    /// keep them.
    fn fault(&self, cells: usize, ny: usize) -> Option<&'static str> {
        if self.known.len() != cells.div_ceil(8) || self.rank.len() != 4 * cells.div_ceil(64) {
            return Some("floor_map.packed.known");
        }
        if self.rows.len() != 2 * (ny + 1) || self.runs.len() % 4 != 0 || self.runs.is_empty() {
            return Some("floor_map.packed.rows");
        }
        None
    }

    /// Whether the counts agree with the bits, the values with the known
    /// cells, and the runs are in order, inside their rows (what
    /// [`PackedGrids::of`] writes; `nx` walkable cells a row).
    #[cfg(feature = "std")]
    pub fn consistent(&self, nx: usize, values: (usize, usize)) -> bool {
        let mut n = 0usize;
        for (block, bytes) in self.known.chunks(8).enumerate() {
            if u32_at(self.rank, block) != n {
                return false;
            }
            n += bytes.iter().map(|b| b.count_ones() as usize).sum::<usize>();
        }
        let ny = (self.rows.len() / 2).saturating_sub(1);
        if values != (2 * n, n)
            || u16_at(self.rows, 0) != 0
            || u16_at(self.rows, ny) != self.runs.len() / 4
        {
            return false;
        }
        (0..ny).all(|y| {
            let (a, b) = (u16_at(self.rows, y), u16_at(self.rows, y + 1));
            let mut end = 0;
            a <= b
                && (a..b).all(|r| {
                    let (x0, x1) = (u16_at(self.runs, 2 * r), u16_at(self.runs, 2 * r + 1));
                    let ok = x0 < x1 && x1 <= nx && (r == a || x0 > end);
                    end = x1;
                    ok
                })
        })
    }
}

/// The particle filter's parameters ([`crate::pipeline::particles`]), as
/// the map carries them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
#[serde(default, deny_unknown_fields)]
pub struct FilterParams {
    /// Particles.
    pub particles: u16,
    /// Standard deviation of the start position, metres.
    pub start_sigma_m: f32,
    /// Standard deviation of the heading offset at the start, radians.
    pub start_heading_sigma: f32,
    /// Standard deviation of the step scale at the start.
    pub start_scale_sigma: f32,
    /// Drift of the heading offset per step, radians.
    pub heading_drift: f32,
    /// Noise of a step's length, as a share of it.
    pub step_noise: f32,
    /// Noise of the position per step, metres.
    pub pos_noise_m: f32,
    /// Exponent on the field's likelihood ratio (readings a step apart are
    /// not independent).
    pub field_weight: f32,
    /// Factor on a particle that lands where one cannot walk.
    pub wall_weight: f32,
    /// Steps over which the walk's field offset is averaged (0: off).
    pub bias_tau_steps: f32,
    /// Largest offset followed, in the field's unit.
    pub bias_max: f32,
    /// Smoothed log predictive likelihood under which the filter is lost.
    pub lost_below: f32,
    /// Share of the particles re-seeded at a step while lost.
    pub reseed_share: f32,
    /// Radius of the estimate's mode, metres.
    pub estimate_radius_m: f32,
    /// Steps before the field weighs (the attitude filter settles, and
    /// with it the world-frame field).
    pub field_after_steps: u16,
}

impl FilterParams {
    /// The defaults: 512 particles.
    pub const DEFAULT: FilterParams = FilterParams {
        particles: 512,
        start_sigma_m: 3.0,
        start_heading_sigma: 0.15,
        start_scale_sigma: 0.1,
        heading_drift: 0.01,
        step_noise: 0.05,
        pos_noise_m: 0.05,
        field_weight: 0.3,
        wall_weight: 0.01,
        bias_tau_steps: 30.0,
        bias_max: 10.0,
        lost_below: -2.0,
        reseed_share: 0.0,
        estimate_radius_m: 5.0,
        field_after_steps: 40,
    };

    /// The name of the first parameter out of range, if any.
    pub fn invalid(&self) -> Option<&'static str> {
        let nonneg = |v: f32| v.is_finite() && v >= 0.0;
        let share = |v: f32| v.is_finite() && (0.0..=1.0).contains(&v);
        if self.particles == 0 || usize::from(self.particles) > MAX_PARTICLES {
            return Some("filter.particles");
        }
        for (name, v) in [
            ("filter.start_sigma_m", self.start_sigma_m),
            ("filter.start_heading_sigma", self.start_heading_sigma),
            ("filter.start_scale_sigma", self.start_scale_sigma),
            ("filter.heading_drift", self.heading_drift),
            ("filter.step_noise", self.step_noise),
            ("filter.pos_noise_m", self.pos_noise_m),
            ("filter.field_weight", self.field_weight),
            ("filter.bias_tau_steps", self.bias_tau_steps),
            ("filter.bias_max", self.bias_max),
        ] {
            if !nonneg(v) {
                return Some(name);
            }
        }
        if !share(self.wall_weight) {
            return Some("filter.wall_weight");
        }
        if !share(self.reseed_share) {
            return Some("filter.reseed_share");
        }
        if !self.lost_below.is_finite() {
            return Some("filter.lost_below");
        }
        if !(self.estimate_radius_m.is_finite() && self.estimate_radius_m > 0.0) {
            return Some("filter.estimate_radius_m");
        }
        None
    }
}

impl Default for FilterParams {
    fn default() -> Self {
        FilterParams::DEFAULT
    }
}

/// The most particles a filter runs.
pub const MAX_PARTICLES: usize = 4096;

/// A field cell's estimate, in the field's unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellField {
    /// Posterior mean of `|m_h|`, `m_z`.
    pub mean: [f32; 2],
    /// Posterior standard deviation over the prior's, 0 to 1.
    pub spread: f32,
}

fn cell_of(origin: [f32; 2], side: f32, size: [u16; 2], p: [f32; 2]) -> Option<usize> {
    let fx = (p[0] - origin[0]) / side;
    let fy = (p[1] - origin[1]) / side;
    if !(fx >= 0.0 && fy >= 0.0) {
        return None;
    }
    let (ix, iy) = (fx as usize, fy as usize);
    let (nx, ny) = (usize::from(size[0]), usize::from(size[1]));
    if ix >= nx || iy >= ny {
        return None;
    }
    Some(iy * nx + ix)
}

impl FloorMap<'_> {
    /// Field cells.
    pub fn cells(&self) -> usize {
        usize::from(self.size[0]) * usize::from(self.size[1])
    }

    /// Walkable-grid cells.
    pub fn walk_cells(&self) -> usize {
        usize::from(self.walk_size[0]) * usize::from(self.walk_size[1])
    }

    /// The walkable grid's extent, metres: `[x0, y0, x1, y1]`.
    pub fn extent(&self) -> [f32; 4] {
        [
            self.origin[0],
            self.origin[1],
            self.origin[0] + f32::from(self.walk_size[0]) * self.walk_cell_m,
            self.origin[1] + f32::from(self.walk_size[1]) * self.walk_cell_m,
        ]
    }

    /// Checks every length and every parameter.
    ///
    /// # Errors
    /// [`MapError::Shape`] (`"floor_map"`) or [`MapError::BadValue`] naming
    /// the field.
    pub fn check(&self) -> Result<(), MapError> {
        let pos = |v: f32| v.is_finite() && v > 0.0;
        if !(self.origin[0].is_finite() && self.origin[1].is_finite()) {
            return Err(MapError::BadValue("floor_map.origin"));
        }
        if !(self.field_origin[0].is_finite() && self.field_origin[1].is_finite()) {
            return Err(MapError::BadValue("floor_map.field_origin"));
        }
        if !pos(self.cell_m) {
            return Err(MapError::BadValue("floor_map.cell_m"));
        }
        if !pos(self.walk_cell_m) {
            return Err(MapError::BadValue("floor_map.walk_cell_m"));
        }
        if self.cells() == 0 || self.walk_cells() == 0 {
            return Err(MapError::Shape("floor_map"));
        }
        match &self.packed {
            None => {
                if self.mean.len() != 2 * self.cells()
                    || self.spread.len() != self.cells()
                    || self.walkable.len() != self.walk_cells().div_ceil(8)
                {
                    return Err(MapError::Shape("floor_map"));
                }
                if !self.walkable.iter().any(|b| *b != 0) {
                    return Err(MapError::BadValue("floor_map.walkable"));
                }
            }
            Some(p) => {
                let ny = usize::from(self.walk_size[1]);
                if !self.walkable.is_empty() {
                    return Err(MapError::Shape("floor_map"));
                }
                if let Some(name) = p.fault(self.cells(), ny) {
                    return Err(MapError::Shape(name));
                }
            }
        }
        for (name, v) in [
            ("floor_map.prior_mean", self.prior_mean[0]),
            ("floor_map.prior_mean", self.prior_mean[1]),
        ] {
            if !v.is_finite() {
                return Err(MapError::BadValue(name));
            }
        }
        for (name, v) in [
            ("floor_map.prior_std", self.prior_std[0]),
            ("floor_map.prior_std", self.prior_std[1]),
            ("floor_map.noise", self.noise[0]),
            ("floor_map.noise", self.noise[1]),
        ] {
            if !pos(v) {
                return Err(MapError::BadValue(name));
            }
        }
        if let Some(name) = self.pdr.invalid() {
            return Err(MapError::BadValue(name));
        }
        if let Some(name) = self.filter.invalid() {
            return Err(MapError::BadValue(name));
        }
        Ok(())
    }

    /// Whether one can stand at `p` (false off the grid).
    pub fn walkable_at(&self, p: [f32; 2]) -> bool {
        match cell_of(self.origin, self.walk_cell_m, self.walk_size, p) {
            Some(i) => self.walkable_cell(i),
            None => false,
        }
    }

    /// Walkable cell `i`'s centre.
    pub fn walk_cell_centre(&self, i: usize) -> [f32; 2] {
        let nx = usize::from(self.walk_size[0]).max(1);
        [
            self.origin[0] + ((i % nx) as f32 + 0.5) * self.walk_cell_m,
            self.origin[1] + ((i / nx) as f32 + 0.5) * self.walk_cell_m,
        ]
    }

    /// Whether walkable cell `i` is walkable.
    pub fn walkable_cell(&self, i: usize) -> bool {
        match &self.packed {
            None => self
                .walkable
                .get(i / 8)
                .is_some_and(|b| b & (1 << (i % 8)) != 0),
            Some(p) => {
                let nx = usize::from(self.walk_size[0]).max(1);
                i < self.walk_cells() && p.walkable(i % nx, i / nx)
            }
        }
    }

    /// The field at `p`: the cell's estimate, or the prior off the grid.
    pub fn field_at(&self, p: [f32; 2]) -> CellField {
        let Some(i) = cell_of(self.field_origin, self.cell_m, self.size, p) else {
            return CellField {
                mean: self.prior_mean,
                spread: 1.0,
            };
        };
        // Where the values are: the cell's own, or none where a packed
        // map holds the prior's (code 0, spread 255, as the grid would).
        let at = match &self.packed {
            None => Some(i),
            Some(p) => p.value_index(i),
        };
        let code =
            |k: Option<usize>| f32::from(k.and_then(|k| self.mean.get(k)).map_or(0, |b| *b as i8));
        let step = FIELD_RANGE / 127.0;
        CellField {
            mean: [
                self.prior_mean[0] + code(at.map(|j| 2 * j)) * step * self.prior_std[0],
                self.prior_mean[1] + code(at.map(|j| 2 * j + 1)) * step * self.prior_std[1],
            ],
            spread: f32::from(at.and_then(|j| self.spread.get(j)).copied().unwrap_or(255)) / 255.0,
        }
    }

    /// The log of the likelihood ratio of a step's field `obs` (the walk's
    /// offset taken off) at `p`: under the cell's posterior against under
    /// the prior. 0 where the map knows nothing.
    pub fn log_evidence(&self, p: [f32; 2], obs: [f32; 2]) -> f32 {
        self.cell_log_evidence(&self.field_at(p), obs)
    }

    /// [`FloorMap::log_evidence`] for a cell's estimate `c` (from
    /// [`FloorMap::field_at`]).
    pub fn cell_log_evidence(&self, c: &CellField, obs: [f32; 2]) -> f32 {
        let mut ll = 0.0f32;
        for (k, o) in obs.iter().enumerate() {
            let (s, n) = (self.prior_std[k], self.noise[k]);
            let post = c.spread * c.spread * s * s + n * n;
            let prior = s * s + n * n;
            let d = o - c.mean[k];
            let d0 = o - self.prior_mean[k];
            ll += -0.5 * d * d / post
                + 0.5 * d0 * d0 / prior
                + 0.5 * crate::pipeline::fastmath::ln(prior / post);
        }
        ll
    }

    /// The log of the prior's density of a step's field `obs` (its
    /// normal's, the constant `2 pi` left out): what puts
    /// [`FloorMap::cell_log_evidence`]'s ratios of two floors' maps on one
    /// scale, the log density under the cell's estimate being the ratio
    /// plus this.
    pub fn prior_log_density(&self, obs: [f32; 2]) -> f32 {
        let mut ll = 0.0f32;
        for (k, o) in obs.iter().enumerate() {
            let (s, n) = (self.prior_std[k], self.noise[k]);
            let prior = s * s + n * n;
            let d0 = o - self.prior_mean[k];
            ll += -0.5 * d0 * d0 / prior - 0.5 * crate::pipeline::fastmath::ln(prior);
        }
        ll
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use std::vec::Vec;

    /// A 10 m x 10 m floor, 1 m field cells, 0.5 m walkable cells; the
    /// field known (spread 0) where x < 5, with `m_z` = x codes; walkable
    /// everywhere but the column 4.5 <= x < 5 where y < 8 (a wall with a
    /// door at the top).
    pub(crate) struct Bytes {
        pub mean: Vec<u8>,
        pub spread: Vec<u8>,
        pub walkable: Vec<u8>,
    }

    pub(crate) fn bytes() -> Bytes {
        let mut mean = Vec::new();
        let mut spread = Vec::new();
        for _y in 0..10 {
            for x in 0..10 {
                mean.push(0u8);
                // Where the map knows nothing its mean is the prior's.
                mean.push(if x < 5 { ((x as i8) * 10) as u8 } else { 0 });
                spread.push(if x < 5 { 0 } else { 255 });
            }
        }
        let mut walkable = std::vec![0u8; (20 * 20usize).div_ceil(8)];
        for y in 0..20 {
            for x in 0..20 {
                if !(x == 9 && y < 16) {
                    let i = y * 20 + x;
                    walkable[i / 8] |= 1 << (i % 8);
                }
            }
        }
        Bytes {
            mean,
            spread,
            walkable,
        }
    }

    pub(crate) fn map(b: &Bytes) -> FloorMap<'_> {
        FloorMap {
            origin: [0.0, 0.0],
            field_origin: [0.0, 0.0],
            cell_m: 1.0,
            size: [10, 10],
            walk_cell_m: 0.5,
            walk_size: [20, 20],
            prior_mean: [20.0, -40.0],
            prior_std: [2.0, 2.0],
            noise: [0.3, 0.3],
            mean: &b.mean,
            spread: &b.spread,
            walkable: &b.walkable,
            pdr: PdrParams::DEFAULT,
            filter: FilterParams::DEFAULT,
            packed: None,
        }
    }

    /// Packed grids give every lookup of the grids bit for bit: the field
    /// at every cell's centre, corner and off the grid, and every walkable
    /// cell, on a map of odd sizes (blocks of 64 cells cut short, rows of
    /// many runs, empty rows, runs at both edges).
    #[test]
    fn packed_grids_look_up_as_the_grids_do() {
        let (fx, fy, wx, wy) = (37usize, 23usize, 45usize, 31usize);
        let mut rng = 0x1234_5678u32;
        let mut next = move || {
            rng ^= rng << 13;
            rng ^= rng >> 17;
            rng ^= rng << 5;
            rng
        };
        let (mut mean, mut spread) = (Vec::new(), Vec::new());
        for _ in 0..fx * fy {
            // About a third known, some with a zero code or a full spread.
            let k = next() % 6;
            let (a, b, s) = match k {
                0 => (next() as u8, next() as u8, (next() % 255) as u8),
                1 => (0, 0, 200),
                2 => (5, 0, 255),
                _ => (0, 0, 255),
            };
            mean.extend([a, b]);
            spread.push(s);
        }
        let mut walkable = std::vec![0u8; (wx * wy).div_ceil(8)];
        for y in 0..wy {
            for x in 0..wx {
                let on = y % 7 != 3 && (x == 0 || x == wx - 1 || next() % 3 != 0);
                if on {
                    let i = y * wx + x;
                    walkable[i / 8] |= 1 << (i % 8);
                }
            }
        }
        let base = bytes();
        let dense = FloorMap {
            size: [fx as u16, fy as u16],
            walk_size: [wx as u16, wy as u16],
            origin: [-3.0, -2.0],
            field_origin: [-1.0, 0.5],
            mean: &mean,
            spread: &spread,
            walkable: &walkable,
            ..map(&base)
        };
        dense.check().unwrap();
        let grids = PackedGrids::of(&dense).unwrap();
        let packed = grids.view(dense);
        packed.check().unwrap();
        assert!(packed.mean.len() < dense.mean.len() / 2);
        assert!(PackedGrids::of(&packed).is_none());
        for i in 0..wx * wy {
            assert_eq!(packed.walkable_cell(i), dense.walkable_cell(i), "cell {i}");
        }
        assert!(!packed.walkable_cell(wx * wy));
        let bits = |c: CellField| (c.mean.map(f32::to_bits), c.spread.to_bits());
        for iy in -2..(fy as i32 + 2) {
            for ix in -2..(fx as i32 + 2) {
                for d in [0.0, 0.5, 0.999] {
                    let p = [-1.0 + ix as f32 + d, 0.5 + iy as f32 + d];
                    assert_eq!(bits(packed.field_at(p)), bits(dense.field_at(p)), "{p:?}");
                    assert_eq!(packed.walkable_at(p), dense.walkable_at(p), "{p:?}");
                }
            }
        }
        // Faults, by name: the lengths the lookups index.
        let mut short = grids.clone();
        short.rank.pop();
        let mut runs = grids.clone();
        runs.runs.truncate(runs.runs.len() - 2);
        let mut rows = grids.clone();
        rows.rows.pop();
        for (g, name) in [
            (short, "floor_map.packed.known"),
            (runs, "floor_map.packed.rows"),
            (rows, "floor_map.packed.rows"),
        ] {
            assert_eq!(g.view(dense).check(), Err(MapError::Shape(name)));
        }
        // The counts and the runs' order: what the host writes.
        let p = packed.packed.unwrap();
        assert!(p.consistent(wx, (packed.mean.len(), packed.spread.len())));
        let mut bad_rank = grids.clone();
        bad_rank.rank[4] ^= 1;
        let mut overlap = grids.clone();
        // The second run of the first row starts where the first ends.
        let end = [overlap.runs[2], overlap.runs[3]];
        overlap.runs[4..6].copy_from_slice(&end);
        let mut values = grids.clone();
        values.spread.pop();
        for g in [bad_rank, overlap, values] {
            let v = g.view(dense);
            let p = v.packed.unwrap();
            assert!(!p.consistent(wx, (v.mean.len(), v.spread.len())));
            // Never out of bounds: every lookup answers.
            for i in 0..wx * wy {
                let _ = v.walkable_cell(i);
            }
            for i in 0..fx * fy {
                let c = v.field_at([-1.0 + (i % fx) as f32, 0.5 + (i / fx) as f32]);
                assert!(c.spread <= 1.0);
            }
        }
        // Packed grids beside a grid of walkable cells.
        let both = FloorMap {
            walkable: &walkable,
            ..packed
        };
        assert_eq!(both.check(), Err(MapError::Shape("floor_map")));
    }

    #[test]
    fn lookups() {
        let b = bytes();
        let m = map(&b);
        m.check().unwrap();
        assert!(m.walkable_at([1.0, 1.0]));
        assert!(!m.walkable_at([4.7, 1.0]));
        assert!(m.walkable_at([4.7, 8.2]));
        assert!(!m.walkable_at([-0.1, 1.0]) && !m.walkable_at([1.0, 10.1]));
        let f = m.field_at([3.5, 2.0]);
        assert_eq!(f.spread, 0.0);
        assert!((f.mean[1] - (-40.0 + 30.0 * 4.0 / 127.0 * 2.0)).abs() < 1e-4);
        assert_eq!(m.field_at([50.0, 2.0]).spread, 1.0);
    }

    #[test]
    fn evidence_fades_where_the_map_knows_nothing() {
        let b = bytes();
        let m = map(&b);
        let at = m.field_at([2.5, 5.0]).mean;
        // A matching reading where the map is known is evidence for it; a
        // wrong one against it; where the map knows nothing, no evidence.
        assert!(m.log_evidence([2.5, 5.0], at) > 1.0);
        assert!(m.log_evidence([2.5, 5.0], [at[0], at[1] + 3.0]) < -1.0);
        for obs in [at, [0.0, 0.0], [25.0, -35.0]] {
            assert!(m.log_evidence([7.5, 5.0], obs).abs() < 1e-5);
        }
    }

    #[test]
    fn bad_maps_are_refused_by_name() {
        let b = bytes();
        let good = map(&b);
        let none = std::vec![0u8; b.walkable.len()];
        for (bad, want) in [
            (
                FloorMap {
                    mean: &b.mean[1..],
                    ..good
                },
                MapError::Shape("floor_map"),
            ),
            (
                FloorMap {
                    size: [0, 10],
                    ..good
                },
                MapError::Shape("floor_map"),
            ),
            (
                FloorMap {
                    cell_m: f32::NAN,
                    ..good
                },
                MapError::BadValue("floor_map.cell_m"),
            ),
            (
                FloorMap {
                    noise: [0.3, 0.0],
                    ..good
                },
                MapError::BadValue("floor_map.noise"),
            ),
            (
                FloorMap {
                    walkable: &none,
                    ..good
                },
                MapError::BadValue("floor_map.walkable"),
            ),
            (
                FloorMap {
                    pdr: PdrParams {
                        step_m: -1.0,
                        ..PdrParams::DEFAULT
                    },
                    ..good
                },
                MapError::BadValue("pdr.step_m"),
            ),
            (
                FloorMap {
                    filter: FilterParams {
                        particles: 0,
                        ..FilterParams::DEFAULT
                    },
                    ..good
                },
                MapError::BadValue("filter.particles"),
            ),
        ] {
            assert_eq!(bad.check(), Err(want));
        }
    }
}
