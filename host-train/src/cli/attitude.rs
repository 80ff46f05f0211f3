//! `magloc attitude`: Compare the attitude filter with the phones' own
//! orientation (median and 95th percentile tilt and heading differences),
//! 6-axis and 9-axis.

use super::args::f32_in;

use std::path::PathBuf;

use magloc_train::import::OwnedTrace;

/// The arguments of `magloc attitude` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Device-frame traces with orientation (IPIN, ILC).
    #[arg(required = true)]
    pub traces: Vec<PathBuf>,
    /// Seconds at the start of each trace left out while the filter settles.
    #[arg(long, default_value_t = 5.0, value_parser = f32_in(0.0, 3600.0))]
    pub settle: f32,
    /// Proportional gain on gravity.
    #[arg(long, default_value_t = 1.0, value_parser = f32_in(0.0, 100.0))]
    pub kp: f32,
    /// Integral gain (gyroscope bias).
    #[arg(long, default_value_t = 0.02, value_parser = f32_in(0.0, 10.0))]
    pub ki: f32,
    /// Proportional gain on the magnetic heading (9-axis).
    #[arg(long, default_value_t = 0.2, value_parser = f32_in(0.0, 100.0))]
    pub kp_mag: f32,
    /// One line per trace as well as the totals.
    #[arg(long)]
    pub per_trace: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        traces,
        settle,
        kp,
        ki,
        kp_mag,
        per_trace,
    } = args;
    run_attitude(&traces, settle, kp, ki, kp_mag, per_trace)
}

fn run_attitude(
    traces: &[PathBuf],
    settle: f32,
    kp: f32,
    ki: f32,
    kp_mag: f32,
    per_trace: bool,
) -> anyhow::Result<()> {
    use magloc_train::attitude::Comparison;
    use magloc_train::eval::percentile;
    let config = magloc_shared::pipeline::attitude::MahonyConfig {
        kp,
        ki,
        kp_mag,
        ..Default::default()
    };
    let mut totals = [Comparison::default(), Comparison::default()];
    println!(
        "| trace | filter | samples | tilt median | tilt p95 | heading median | heading p95 |"
    );
    println!("|---|---|---:|---:|---:|---:|---:|");
    let row = |name: &str, label: &str, c: &Comparison| {
        println!(
            "| {name} | {label} | {} | {:.2} deg | {:.2} deg | {:.1} deg | {:.1} deg |",
            c.tilt.len(),
            percentile(&c.tilt, 50.0),
            percentile(&c.tilt, 95.0),
            percentile(&c.heading, 50.0),
            percentile(&c.heading, 95.0)
        )
    };
    for path in traces {
        let mut t = OwnedTrace::read(path)?;
        let bad = t.drop_unphysical();
        if bad.any() {
            eprintln!(
                "warning: {}: unphysical readings left out ({bad})",
                path.display()
            );
        }
        anyhow::ensure!(
            t.has_orientation && t.has_imu,
            "{}: no IMU or no recorded orientation to compare with",
            path.display()
        );
        for (k, (use_mag, label)) in [
            (false, "6-axis (acc+gyro)"),
            (true, "9-axis (+mag heading)"),
        ]
        .into_iter()
        .enumerate()
        {
            let c = Comparison::of(&t, config, use_mag, settle);
            if per_trace {
                row(&t.recording, label, &c);
            }
            totals[k].extend(c);
        }
    }
    row("all", "6-axis (acc+gyro)", &totals[0]);
    row("all", "9-axis (+mag heading)", &totals[1]);
    Ok(())
}
