//! Keeping positions coming when the sensors misbehave: readings that fail
//! (bus errors, timeouts), freeze, saturate or are implausible are dropped
//! and counted; a gap of half a second restarts the window (positions are
//! flagged degraded until it is full again); a gap of five seconds
//! re-bootstraps the GRU from its last position, since its history no
//! longer describes where the device is. The board and `magloc predict` run
//! the same checks, so that they drop the same readings.

use crate::pipeline::locator::Locator;
use crate::pipeline::reading::Reading;
use crate::Projection;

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
    sensors: Sensors,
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

/// What is behind the readings, so that a check judges only what is there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub struct Sensors {
    /// An accelerometer and a gyroscope are read. False for a recording
    /// without an IMU (Aalto's robot), whose `acc` and `gyro` are zeros:
    /// the specific force is then not judged.
    pub imu: bool,
    /// The field's unit, which says where its magnitude can be judged.
    pub field: Field,
}

/// The magnetometer's unit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "defmt", derive(defmt::Format))]
pub enum Field {
    /// uT, read through the board's magnetometer (its counts): the reading
    /// is judged as read, against the Earth's field and the sensor's full
    /// scale.
    MicroTesla,
    /// The sensor's own unit (Aalto's Trivisio), brought into the map's uT
    /// by the weight file's alignment: judged after it
    /// ([`Locator::field_norm`]).
    Aligned,
    /// The sensor's own unit and nothing to bring it into uT: only a zero
    /// field is refused.
    Own,
}

impl Sensors {
    /// The real board: LSM6DSL and LSM303AGR, the field in uT.
    pub const BOARD: Sensors = Sensors {
        imu: true,
        field: Field::MicroTesla,
    };

    /// Whether the field is read through the board's magnetometer, in its
    /// counts (a field in another sensor's unit is taken as recorded: the
    /// LSM303AGR's 0.15 uT a count would leave Aalto's Trivisio 5 counts).
    pub fn through_counts(self) -> bool {
        self.field == Field::MicroTesla
    }

    /// A recorded trace's: what its header says (`has_imu`, `mag_unit`),
    /// run with weights that carry an alignment (`aligned`) or not. A trace
    /// in uT is read through the board's magnetometer counts; one in
    /// another unit is taken as it is.
    pub fn of_trace(has_imu: bool, unit: crate::format::trace::MagUnit, aligned: bool) -> Sensors {
        let field = match (unit, aligned) {
            (crate::format::trace::MagUnit::MicroTesla, _) => Field::MicroTesla,
            (crate::format::trace::MagUnit::Arbitrary, true) => Field::Aligned,
            (crate::format::trace::MagUnit::Arbitrary, false) => Field::Own,
        };
        Sensors {
            imu: has_imu,
            field,
        }
    }
}

/// Whether a reading is physically possible for a device on Earth, judged
/// on what `sensors` has: every axis finite and physical
/// ([`crate::limits::physical`]: a NaN on one axis of a recorded reading,
/// which the board's counts would turn into a zero, is refused before
/// them); the specific force in [`crate::limits::FORCE_G`] (below the
/// +-4 g range) where there is an IMU; the field's magnitude `field_norm`
/// (the reading's own in uT, or after the alignment, see [`Field`]) in
/// [`crate::limits::FIELD_UT`] where it is in uT, and never zero; no axis at
/// the magnetometer's full scale where it was read in its counts.
pub fn plausible(r: &Reading, field_norm: f32, sensors: Sensors) -> bool {
    if !crate::limits::physical(&r.acc, &r.gyro, &r.mag, sensors.field == Field::MicroTesla) {
        return false;
    }
    let full = crate::pipeline::reading::MAG_NT_PER_COUNT as f32 * i16::MAX as f32 / 1000.0;
    let g = Projection::Xyz.apply(r.acc) / crate::pipeline::attitude::G;
    let force = !sensors.imu || crate::limits::FORCE_G.contains(g as f64);
    let field = match sensors.field {
        Field::MicroTesla | Field::Aligned => crate::limits::FIELD_UT.contains(field_norm as f64),
        Field::Own => field_norm > 0.0,
    };
    let scale = !sensors.through_counts() || r.mag.iter().all(|v| v.abs() < full * 0.99);
    force && field && scale
}

/// The magnitude [`plausible`] judges: the reading's own, or for a field
/// brought into uT by an alignment, the aligned one.
fn judged_norm<const A: usize, const B: usize, const C: usize, const D: usize, const E: usize>(
    r: &Reading,
    sensors: Sensors,
    loc: &Locator<'_, A, B, C, D, E>,
) -> f32 {
    match sensors.field {
        Field::Aligned => loc.field_norm(r.mag),
        Field::MicroTesla | Field::Own => Projection::Xyz.apply(r.mag),
    }
}

impl Health {
    /// For windows of `window_len` readings from `sensors`.
    pub fn new(window_len: usize, sensors: Sensors) -> Self {
        Health {
            sensors,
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
        if !plausible(r, judged_norm(r, self.sensors, loc), self.sensors) {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn reading(acc: [f32; 3], mag: [f32; 3]) -> Reading {
        Reading {
            acc,
            gyro: [0.0; 3],
            mag,
        }
    }

    fn norm(v: [f32; 3]) -> f32 {
        Projection::Xyz.apply(v)
    }

    #[test]
    fn the_force_is_judged_only_where_there_is_an_imu() {
        let still = reading([0.0, 0.0, 9.81], [20.0, 0.0, -40.0]);
        let no_imu = reading([0.0; 3], [20.0, 0.0, -40.0]);
        let m = norm(still.mag);
        assert!(plausible(&still, m, Sensors::BOARD));
        assert!(!plausible(&no_imu, m, Sensors::BOARD));
        let robot = Sensors::of_trace(false, crate::format::trace::MagUnit::MicroTesla, false);
        assert!(plausible(&no_imu, m, robot));
        // Free fall is still refused where there is an accelerometer.
        let fall = reading([0.0, 0.0, 0.5], still.mag);
        assert!(!plausible(&fall, m, Sensors::BOARD));
    }

    #[test]
    fn the_field_is_judged_in_the_pipelines_unit() {
        use crate::format::trace::MagUnit;
        // Aalto's Trivisio: |m| ~ 0.82 in its own unit.
        let own = reading([0.0; 3], [-0.06, 0.0, -0.82]);
        let raw = Sensors::of_trace(false, MagUnit::Arbitrary, false);
        assert_eq!(raw.field, Field::Own);
        assert!(plausible(&own, norm(own.mag), raw));
        // Aligned onto the map's sensor, the field is in uT: judged there.
        let aligned = Sensors::of_trace(false, MagUnit::Arbitrary, true);
        assert!(plausible(&own, 40.3, aligned));
        assert!(!plausible(&own, norm(own.mag), aligned));
        assert!(!plausible(&own, 900.0, aligned));
        // A zero field is refused whatever its unit.
        let zero = reading([0.0; 3], [0.0; 3]);
        assert!(!plausible(&zero, 0.0, raw));
    }

    #[test]
    fn full_scale_is_judged_on_the_magnetometers_counts() {
        let full = crate::pipeline::reading::MAG_NT_PER_COUNT as f32 * i16::MAX as f32 / 1000.0;
        let pinned = reading([0.0, 0.0, 9.81], [full, 0.0, -40.0]);
        // The counts of a uT magnetometer say it saturated.
        assert!(!plausible(&pinned, 45.0, Sensors::BOARD));
        // A sensor in its own unit was not read in those counts.
        let other = Sensors::of_trace(true, crate::format::trace::MagUnit::Arbitrary, true);
        assert!(plausible(&pinned, 45.0, other));
    }
}
