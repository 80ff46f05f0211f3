//! IPIN GetSensorData logfiles (`;`-separated records, `%` header lines).
//!
//! Used records: `ACCE`, `GYRO`, `MAGN` (AppTimestamp, 3 values), `AHRS`
//! (AppTimestamp, pitch, roll, yaw, then the rotation vector's x, y, z: the
//! quaternion's `w` is `sqrt(1 - x^2 - y^2 - z^2)`), and `POSI` (timestamp,
//! counter, latitude, longitude, floor, building): the ground-truth reference
//! points and their floors; `PRES` (AppTimestamp, SensorTimestamp, mbar =
//! hPa): the barometer. AppTimestamp is the common time base of all sensors (the
//! per-sensor SensorTimestamp is not), so the clock is built on it.

use std::path::Path;

use anyhow::Result;
use magloc_shared::format::trace::Frame;
use magloc_shared::limits;

use super::recording::{numbers, read_text, within, Options, Recording};

/// Parses one logfile.
///
/// # Errors
/// Unreadable file, no `MAGN` record, or (strict) a malformed line.
pub fn parse(path: &Path, opts: &Options) -> Result<Recording> {
    let (text, name) = read_text(path)?;
    let mut rec = Recording::new("ipin2023-track3", &name, Frame::Device);
    let (mut maker, mut model) = (String::new(), String::new());
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        if let Some(h) = line.strip_prefix('%') {
            let h = h.trim();
            if let Some(v) = h.strip_prefix("Manufacturer:") {
                maker = v.trim().into();
            } else if let Some(v) = h.strip_prefix("Model:") {
                model = v.trim().into();
            }
            continue;
        }
        let fields: Vec<&str> = line.split(';').collect();
        let kind = fields[0];
        let ok = match kind {
            // KIND;AppTimestamp;SensorTimestamp;x;y;z;accuracy
            "ACCE" | "GYRO" | "MAGN" => numbers::<5>(&fields, 1).and_then(|v| {
                let (t, x) = (v[0], [v[2], v[3], v[4]]);
                let range = match kind {
                    "ACCE" => limits::ACC_AXIS_MS2,
                    "GYRO" => limits::GYRO_AXIS_RADS,
                    _ => limits::MAG_AXIS_UT,
                };
                within(&x, range, 3)?;
                let s = match kind {
                    "ACCE" => &mut rec.acc,
                    "GYRO" => &mut rec.gyro,
                    _ => &mut rec.mag,
                };
                if !s.push(t, x) {
                    rec.issues.out_of_order += 1;
                }
                Ok(())
            }),
            // AHRS;AppTimestamp;SensorTimestamp;pitch;roll;yaw;q2;q3;q4;accuracy
            "AHRS" => numbers::<8>(&fields, 1).and_then(|v| {
                let (x, y, z) = (v[5], v[6], v[7]);
                let n2 = x * x + y * y + z * z;
                if n2 > 1.0 + 1e-3 {
                    return Err(format!("rotation vector norm {:.4} exceeds 1", n2.sqrt()));
                }
                let w = (1.0 - n2).max(0.0).sqrt();
                if !rec.orientation.push(v[0], [w, x, y, z]) {
                    rec.issues.out_of_order += 1;
                }
                Ok(())
            }),
            // PRES;AppTimestamp;SensorTimestamp;pressure(mbar);accuracy
            "PRES" => numbers::<3>(&fields, 1).and_then(|v| {
                within(&v[2..3], limits::PRESSURE_HPA, 3)?;
                if !rec.pressure.push(v[0], [v[2]]) {
                    rec.issues.out_of_order += 1;
                }
                Ok(())
            }),
            "POSI" => numbers::<5>(&fields, 1).and_then(|v| {
                // v: timestamp, counter, lat, lon, floor
                within(&v[2..3], limits::LATITUDE_DEG, 3)?;
                within(&v[3..4], limits::LONGITUDE_DEG, 4)?;
                if v[4].fract() != 0.0 || v[4].abs() > 200.0 {
                    return Err(format!("field 6 is {}, not a floor number", v[4]));
                }
                rec.floor.get_or_insert(v[4] as i16);
                if rec.geo_positions.push(v[0], [v[2], v[3]]) {
                    rec.floors.push(v[0], [v[4]]);
                } else {
                    rec.issues.out_of_order += 1;
                }
                Ok(())
            }),
            _ => Ok(()),
        };
        if let Err(why) = ok {
            rec.issues
                .malformed(opts.strict, path, lineno, format!("{kind}: {why}"))?;
        }
    }
    rec.device = format!("{maker} {model}").trim().to_string();
    anyhow::ensure!(!rec.mag.is_empty(), "{}: no MAGN records", path.display());
    Ok(rec)
}
