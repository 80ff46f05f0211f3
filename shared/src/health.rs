//! Keeping positions coming when the sensors misbehave: readings that fail
//! (bus errors, timeouts), freeze, saturate or are implausible are dropped
//! and counted; a gap of half a second restarts the window (positions are
//! flagged degraded until it is full again); a gap of five seconds
//! re-bootstraps the GRU from its last position, since its history no
//! longer describes where the device is. The board and `magloc predict` run
//! the same checks, so that they drop the same readings.

use crate::locator::{Locator, Reading};

/// Missed readings that restart the window.
pub const GAP: u32 = 25;
/// Missed readings that re-bootstrap the GRU.
pub const REBOOTSTRAP: u32 = 250;
/// Identical magnetometer readings in a row taken for a stuck sensor (a
/// real one always shows noise).
pub const STUCK: u32 = 10;

/// What was seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Counters {
    /// Readings that failed on the bus or timed out.
    pub failed: u32,
    /// Readings dropped as stuck.
    pub stuck: u32,
    /// Readings dropped as implausible (saturated, zero, out of range).
    pub implausible: u32,
    /// Window restarts.
    pub restarts: u32,
    /// GRU re-bootstraps.
    pub rebootstraps: u32,
}

/// The state.
#[derive(Debug)]
pub struct Health {
    window: u32,
    missed: u32,
    same: u32,
    since_drop: u32,
    restarted: bool,
    last_mag: Option<[f32; 3]>,
    last_position: Option<[f32; 2]>,
    /// Counts.
    pub counters: Counters,
}

/// Whether a reading is physically possible for a device on Earth: the
/// specific force between 0.2 g and 3.9 g (below the +-4 g range), the
/// field between 5 and 500 uT and not at the sensor's full scale.
pub fn plausible(r: &Reading) -> bool {
    let n = |v: [f32; 3]| libm::sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    let g = n(r.acc) / crate::attitude::G;
    let m = n(r.mag);
    let full = crate::sensors::MAG_NT_PER_COUNT as f32 * i16::MAX as f32 / 1000.0;
    (0.2..3.9).contains(&g)
        && (5.0..500.0).contains(&m)
        && r.mag.iter().all(|v| v.abs() < full * 0.99)
}

impl Health {
    /// For windows of `window_len` readings.
    pub fn new(window_len: usize) -> Self {
        Health {
            window: window_len as u32,
            missed: 0,
            same: 0,
            since_drop: u32::MAX,
            restarted: false,
            last_mag: None,
            last_position: None,
            counters: Counters::default(),
        }
    }

    /// A reading could not be read.
    pub fn missed<
        const A: usize,
        const B: usize,
        const C: usize,
        const D: usize,
        const E: usize,
    >(
        &mut self,
        loc: &mut Locator<'_, A, B, C, D, E>,
    ) {
        self.counters.failed += 1;
        self.gap(loc);
    }

    fn gap<const A: usize, const B: usize, const C: usize, const D: usize, const E: usize>(
        &mut self,
        loc: &mut Locator<'_, A, B, C, D, E>,
    ) {
        self.missed += 1;
        self.since_drop = 0;
        if self.missed == GAP {
            loc.restart_window();
            self.restarted = true;
            self.counters.restarts += 1;
        }
        if self.missed == REBOOTSTRAP {
            if let Some(p) = self.last_position {
                loc.set_start(p);
            }
            self.counters.rebootstraps += 1;
        }
    }

    /// A reading arrived: true when it may go to the pipeline.
    pub fn admit<const A: usize, const B: usize, const C: usize, const D: usize, const E: usize>(
        &mut self,
        r: &Reading,
        loc: &mut Locator<'_, A, B, C, D, E>,
    ) -> bool {
        if !plausible(r) {
            self.counters.implausible += 1;
            self.gap(loc);
            return false;
        }
        if self.last_mag == Some(r.mag) {
            self.same += 1;
        } else {
            self.same = 0;
        }
        self.last_mag = Some(r.mag);
        if self.same >= STUCK {
            self.counters.stuck += 1;
            self.gap(loc);
            return false;
        }
        self.missed = 0;
        self.since_drop = self.since_drop.saturating_add(1);
        true
    }

    /// A position came out: whether it is degraded (its window has a hole
    /// where readings were dropped, or it is the first after a restart,
    /// whose GRU history jumps over the gap).
    pub fn fix(&mut self, position: [f32; 2]) -> bool {
        self.last_position = Some(position);
        let d = self.since_drop < self.window || self.restarted;
        self.restarted = false;
        d
    }
}
