//! Indoor Location Competition 2.0 traces: tab-separated
//! `unix_ms TYPE values...`, `#` header lines.
//!
//! Used records: `TYPE_ACCELEROMETER`, `TYPE_GYROSCOPE`,
//! `TYPE_MAGNETIC_FIELD` (or `TYPE_MAGNETIC_FIELD_UNCALIBRATED`, its first
//! three values, with `uncalibrated_mag`), `TYPE_ROTATION_VECTOR` (x, y, z;
//! `w = sqrt(1 - |v|^2)`) and `TYPE_WAYPOINT` (x, y in metres: the ground
//! truth). Time is Unix milliseconds; the trace's time base is Unix seconds.

use std::path::Path;

use anyhow::Result;
use magloc_shared::format::trace::Frame;
use magloc_shared::limits;

use super::recording::{clip, numbers, read_text, within, Options, Recording};

/// Parses one trace.
///
/// # Errors
/// Unreadable file, no magnetometer record, or (strict) a malformed line.
pub fn parse(path: &Path, opts: &Options) -> Result<Recording> {
    let (text, name) = read_text(path)?;
    let mut rec = Recording::new("ilc2020", &name, Frame::Device);
    let mag_kind = if opts.uncalibrated_mag {
        "TYPE_MAGNETIC_FIELD_UNCALIBRATED"
    } else {
        "TYPE_MAGNETIC_FIELD"
    };
    let (mut brand, mut model) = (String::new(), String::new());
    for (i, line) in text.lines().enumerate() {
        let lineno = i + 1;
        let fields: Vec<&str> = line.split('\t').collect();
        if fields[0].starts_with('#') {
            for f in &fields[1..] {
                if let Some(v) = f.strip_prefix("Brand:") {
                    brand = v.into();
                } else if let Some(v) = f.strip_prefix("Model:") {
                    model = v.into();
                } else if let Some(v) = f.strip_prefix("FloorName:") {
                    rec.floor = parse_floor(v);
                }
            }
            continue;
        }
        if line.trim().is_empty() || fields.len() < 2 {
            continue;
        }
        let kind = fields[1];
        let used = matches!(
            kind,
            "TYPE_ACCELEROMETER" | "TYPE_GYROSCOPE" | "TYPE_ROTATION_VECTOR" | "TYPE_WAYPOINT"
        ) || kind == mag_kind;
        if !used {
            continue;
        }
        let t = match fields[0].trim().parse::<f64>() {
            Ok(ms) if ms.is_finite() => ms / 1000.0,
            _ => {
                rec.issues.malformed(
                    opts.strict,
                    path,
                    lineno,
                    format!("{}: time {} is not a number", clip(kind), clip(fields[0])),
                )?;
                continue;
            }
        };
        let ok = match kind {
            "TYPE_WAYPOINT" => numbers::<2>(&fields, 2).and_then(|v| {
                within(&v, limits::POSITION_M, 2)?;
                if !rec.positions.push(t, v) {
                    rec.issues.out_of_order += 1;
                }
                Ok(())
            }),
            "TYPE_ROTATION_VECTOR" => numbers::<3>(&fields, 2).and_then(|v| {
                let n2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                if n2 > 1.0 + 1e-3 {
                    return Err(format!("rotation vector norm {:.4} exceeds 1", n2.sqrt()));
                }
                if !rec
                    .orientation
                    .push(t, [(1.0 - n2).max(0.0).sqrt(), v[0], v[1], v[2]])
                {
                    rec.issues.out_of_order += 1;
                }
                Ok(())
            }),
            _ => numbers::<3>(&fields, 2).and_then(|v| {
                let (s, range) = match kind {
                    "TYPE_ACCELEROMETER" => (&mut rec.acc, limits::ACC_AXIS_MS2),
                    "TYPE_GYROSCOPE" => (&mut rec.gyro, limits::GYRO_AXIS_RADS),
                    _ => (&mut rec.mag, limits::MAG_AXIS_UT),
                };
                within(&v, range, 2)?;
                if !s.push(t, v) {
                    rec.issues.out_of_order += 1;
                }
                Ok(())
            }),
        };
        if let Err(why) = ok {
            rec.issues
                .malformed(opts.strict, path, lineno, format!("{kind}: {why}"))?;
        }
    }
    rec.device = format!("{brand} {model}").trim().to_string();
    anyhow::ensure!(
        !rec.mag.is_empty(),
        "{}: no {mag_kind} records",
        path.display()
    );
    Ok(rec)
}

/// `F4` -> 4, `B1` -> -1, `1F` -> 1.
fn parse_floor(name: &str) -> Option<i16> {
    let n = name.trim();
    if let Some(d) = n.strip_prefix('F').or_else(|| n.strip_suffix('F')) {
        d.parse().ok()
    } else if let Some(d) = n.strip_prefix('B') {
        d.parse::<i16>().ok().map(|v| -v)
    } else {
        n.parse().ok()
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn floors() {
        assert_eq!(super::parse_floor("F4"), Some(4));
        assert_eq!(super::parse_floor("B2"), Some(-2));
        assert_eq!(super::parse_floor("1F"), Some(1));
        assert_eq!(super::parse_floor("roof"), None);
    }
}
