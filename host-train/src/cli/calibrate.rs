//! `magloc calibrate`: Fit a hard/soft-iron calibration to a trace's
//! magnetometer readings and report the spread of |m| before and after.

use super::args::f32_in;

use std::path::PathBuf;

use magloc_train::import::OwnedTrace;

/// The arguments of `magloc calibrate` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The trace (ideally one where the sensor turns through many directions).
    #[arg(long)]
    pub trace: PathBuf,
    /// sphere (offset only), ellipsoid (offset and soft iron), or auto.
    #[arg(long, default_value = "auto")]
    pub method: magloc_train::calibrate::Method,
    /// First second of the trace to use.
    #[arg(long, value_parser = f32_in(0.0, 1e6))]
    pub from: Option<f32>,
    /// Last second of the trace to use.
    #[arg(long, value_parser = f32_in(0.0, 1e6))]
    pub to: Option<f32>,
    /// Write the calibration as JSON.
    #[arg(long)]
    pub output: Option<PathBuf>,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        trace,
        method,
        from,
        to,
        output,
    } = args;
    run_calibrate(&trace, method, from, to, output.as_deref())
}

fn run_calibrate(
    path: &std::path::Path,
    method: magloc_train::calibrate::Method,
    from: Option<f32>,
    to: Option<f32>,
    output: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use magloc_train::calibrate::{fit, magnitude_spread};
    if let (Some(f), Some(e)) = (from, to) {
        anyhow::ensure!(
            f < e,
            "--from {f} is not before --to {e}: no seconds between them"
        );
    }
    let t = OwnedTrace::read(path)?;
    let span = t.samples.last().map_or(0.0, |s| s.t);
    let (m, bad): (Vec<[f32; 3]>, Vec<[f32; 3]>) = t
        .samples
        .iter()
        .filter(|s| from.is_none_or(|f| s.t >= f) && to.is_none_or(|e| s.t <= e))
        .map(|s| s.mag)
        .partition(|r| r.iter().all(|v| v.is_finite()));
    if m.is_empty() && bad.is_empty() {
        anyhow::bail!(
            "{}: no readings between --from {} and --to {} (the trace runs from 0 to {span:.1} s)",
            path.display(),
            from.map_or("0".into(), |f| f.to_string()),
            to.map_or(format!("{span:.1}"), |e| e.to_string())
        );
    }
    if !bad.is_empty() {
        eprintln!(
            "warning: {}: {} readings with a non-finite axis left out of the fit",
            path.display(),
            bad.len()
        );
    }
    let f = fit(&m, method).map_err(|e| e.context(format!("{}", path.display())))?;
    // The Earth's field is 22-67 uT at the surface: a fit far outside that did
    // not see enough directions (a phone held flat turns about one axis only,
    // and the offset along it is then unobservable).
    if t.mag_unit == magloc_shared::format::trace::MagUnit::MicroTesla
        && !(20.0..=70.0).contains(&f.radius)
    {
        anyhow::bail!(
            "{}: the fitted field magnitude is {:.1} uT, outside the Earth's 20-70 uT: the readings do not \
             turn through enough directions to calibrate (turn the sensor through all orientations, or pick \
             such a segment with --from/--to)",
            path.display(),
            f.radius
        );
    }
    let (mean0, sd0) = magnitude_spread(m.iter().copied());
    let (mean1, sd1) = magnitude_spread(m.iter().map(|r| f.calibration.apply(*r)));
    println!(
        "{}: {} readings, {:?} fit, offset [{:.2}, {:.2}, {:.2}], radius {:.2}",
        t.recording,
        m.len(),
        f.method,
        f.calibration.offset[0],
        f.calibration.offset[1],
        f.calibration.offset[2],
        f.radius
    );
    println!("  |m| before: mean {mean0:.2}, std {sd0:.2}; after: mean {mean1:.2}, std {sd1:.2}");
    if let Some(out) = output {
        let json = serde_json::to_string_pretty(&f.calibration)?;
        magloc_train::atomic::write_atomically(out, |w| Ok(w.write_all(json.as_bytes())?))?;
    }
    Ok(())
}
