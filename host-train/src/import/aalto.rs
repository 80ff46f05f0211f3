//! The Aalto robot magnetometer data (Solin et al. 2018): for sequence `N`
//! of a sensor, `N-time.csv` (seconds), `N-mag.csv` (3 values, already
//! calibrated and rotated into the fixed frame) and `N-loc.csv` (x, y metres,
//! Vicon), one row per sample. The input path is `N-mag.csv`; the other two
//! are found beside it. The sensor is named by the folder (`invensense`,
//! `nexus`, `trivisio`); Trivisio's field is in its own normalised unit.

use std::path::Path;

use anyhow::{bail, Context, Result};
use magloc_shared::format::trace::{Frame, MagUnit};

use super::recording::{numbers, within, Options, Recording};

/// The rows of a CSV of `N` numbers each; a row that does not parse, or
/// (with `range`) holds a value outside that physical range, is malformed.
fn rows<const N: usize>(
    path: &Path,
    rec: &mut Recording,
    opts: &Options,
    range: Option<magloc_shared::limits::Range>,
) -> Result<Vec<Option<[f64; N]>>> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let fields: Vec<&str> = line.split(',').collect();
        let row = numbers::<N>(&fields, 0)
            .and_then(|v| range.map_or(Ok(()), |r| within(&v, r, 0)).map(|()| v));
        match row {
            Ok(v) => out.push(Some(v)),
            Err(why) => {
                rec.issues.malformed(opts.strict, path, i + 1, why)?;
                out.push(None);
            }
        }
    }
    Ok(out)
}

/// Parses one sequence, given its `N-mag.csv`.
///
/// # Errors
/// Missing sibling files, files of different lengths, or (strict) a malformed line.
pub fn parse(mag_path: &Path, opts: &Options) -> Result<Recording> {
    let file = mag_path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let Some(seq) = file.strip_suffix("-mag.csv") else {
        bail!("{}: expected a file named N-mag.csv", mag_path.display());
    };
    let dir = mag_path.parent().unwrap_or(Path::new("."));
    let sensor = dir
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let mut rec = Recording::new("aalto-solin2018", &format!("{sensor}-{seq}"), Frame::World);
    rec.device = sensor.clone();
    rec.mag_unit = if sensor.eq_ignore_ascii_case("trivisio") {
        MagUnit::Arbitrary
    } else {
        MagUnit::MicroTesla
    };
    let time_path = dir.join(format!("{seq}-time.csv"));
    let loc_path = dir.join(format!("{seq}-loc.csv"));
    use magloc_shared::limits::{MAG_AXIS_UT, POSITION_M, TRACE_TIME_S};
    let field = (rec.mag_unit == MagUnit::MicroTesla).then_some(MAG_AXIS_UT);
    let t = rows::<1>(&time_path, &mut rec, opts, Some(TRACE_TIME_S))?;
    let m = rows::<3>(mag_path, &mut rec, opts, field)?;
    let p = rows::<2>(&loc_path, &mut rec, opts, Some(POSITION_M))?;
    if t.len() != m.len() || t.len() != p.len() {
        bail!(
            "{}: {} rows, but {} has {} and {} has {}",
            time_path.display(),
            t.len(),
            mag_path.display(),
            m.len(),
            loc_path.display(),
            p.len()
        );
    }
    for ((t, m), p) in t.iter().zip(&m).zip(&p) {
        let Some([t]) = *t else { continue };
        if let Some(m) = *m {
            if !rec.mag.push(t, m) {
                rec.issues.out_of_order += 1;
            }
        }
        if let Some(p) = *p {
            rec.positions.push(t, p);
        }
    }
    anyhow::ensure!(!rec.mag.is_empty(), "{}: no readings", mag_path.display());
    Ok(rec)
}
