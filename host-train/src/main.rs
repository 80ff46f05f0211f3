//! `magloc`: the host tool of magloc.

use std::path::PathBuf;
use std::process::ExitCode;

use burn::module::Module as _;
use clap::{Parser, Subcommand};
use magloc_shared::trace::Geodetic;
use magloc_shared::Metric;
use magloc_train::images::{self, Method, Precision};
use magloc_train::import::{self, Format, OwnedTrace};

#[derive(Parser)]
#[command(
    name = "magloc",
    version,
    about = "Indoor positioning from the magnetic field: host tool"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Turn series (one per CSV line) into images (one per output line, row-major).
    Images {
        /// rp, gasf, gadf, mtf (or paa: the reduced series alone).
        #[arg(long)]
        method: Method,
        /// Image side S (at most 64, and at most the series length).
        #[arg(long)]
        size: usize,
        /// RP distance: euclidean, sqeuclidean, canberra, braycurtis, chebyshev, cityblock.
        #[arg(long, default_value = "canberra", value_parser = parse_metric)]
        metric: Metric,
        /// RP time-delay embedding dimension (pyts' `dimension`).
        #[arg(long, default_value_t = 1)]
        dimension: usize,
        /// RP time delay (pyts' `time_delay`).
        #[arg(long, default_value_t = 1)]
        time_delay: usize,
        /// MTF quantile bins Q.
        #[arg(long, default_value_t = 8)]
        bins: usize,
        /// PAA with overlapping segments (paa only).
        #[arg(long)]
        overlapping: bool,
        /// Float type: f64, or f32 (what the board computes, bit for bit).
        #[arg(long, default_value = "f64")]
        precision: Precision,
        /// Input CSV: one series per line.
        #[arg(long)]
        input: PathBuf,
        /// Output CSV: one image per line; written whole or not at all.
        #[arg(long)]
        output: PathBuf,
    },
    /// Import real recordings into traces (one .mlt file per recording).
    Import {
        /// ipin (GetSensorData logfile), ilc (Indoor Location Competition 2.0), aalto (N-mag.csv).
        #[arg(long)]
        format: Format,
        /// Input files.
        #[arg(long, num_args = 1.., required = true)]
        input: Vec<PathBuf>,
        /// Output directory.
        #[arg(long)]
        output: PathBuf,
        /// Rate of the common clock, Hz.
        #[arg(long, default_value_t = 50.0)]
        rate: f64,
        /// Refuse a file at its first malformed line (default: skip and count).
        #[arg(long)]
        strict: bool,
        /// Origin LAT,LON of the local frame (default: first reference point, on a 0.001 degree grid).
        #[arg(long, value_parser = parse_origin)]
        origin: Option<Geodetic>,
        /// Use the uncalibrated magnetometer stream (ILC).
        #[arg(long)]
        uncalibrated_mag: bool,
        /// Also write each trace as CSV beside it.
        #[arg(long)]
        csv: bool,
    },
    /// Compare the attitude filter with the phones' own orientation (median and
    /// 95th percentile tilt and heading differences), 6-axis and 9-axis.
    Attitude {
        /// Device-frame traces with orientation (IPIN, ILC).
        #[arg(required = true)]
        traces: Vec<PathBuf>,
        /// Seconds at the start of each trace left out while the filter settles.
        #[arg(long, default_value_t = 5.0)]
        settle: f32,
        /// Proportional gain on gravity.
        #[arg(long, default_value_t = 1.0)]
        kp: f32,
        /// Integral gain (gyroscope bias).
        #[arg(long, default_value_t = 0.02)]
        ki: f32,
        /// Proportional gain on the magnetic heading (9-axis).
        #[arg(long, default_value_t = 0.2)]
        kp_mag: f32,
        /// One line per trace as well as the totals.
        #[arg(long)]
        per_trace: bool,
    },
    /// Fit a hard/soft-iron calibration to a trace's magnetometer readings and
    /// report the spread of |m| before and after.
    Calibrate {
        /// The trace (ideally one where the sensor turns through many directions).
        #[arg(long)]
        trace: PathBuf,
        /// sphere (offset only), ellipsoid (offset and soft iron), or auto.
        #[arg(long, default_value = "auto")]
        method: magloc_train::calibrate::Method,
        /// First second of the trace to use.
        #[arg(long)]
        from: Option<f32>,
        /// Last second of the trace to use.
        #[arg(long)]
        to: Option<f32>,
        /// Write the calibration as JSON.
        #[arg(long)]
        output: Option<PathBuf>,
    },
    /// Simulate a building and walks/drives through it, written as traces.
    Simulate {
        /// Seed: the same seed gives the same building and the same traces.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output directory.
        #[arg(long, default_value = "out/sim")]
        output: PathBuf,
        /// Pedestrian routes.
        #[arg(long, default_value_t = 1)]
        walkers: usize,
        /// Robots.
        #[arg(long, default_value_t = 2)]
        robots: usize,
        /// All robots drive the first robot's route.
        #[arg(long)]
        shared_route: bool,
        /// Passes over each route.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// Corridor segments per route.
        #[arg(long, default_value_t = 8)]
        legs: usize,
        /// Earth's field intensity, uT.
        #[arg(long, default_value_t = 48.0)]
        intensity: f64,
        /// Inclination, degrees (positive down).
        #[arg(long, default_value_t = 64.0)]
        inclination: f64,
        /// Declination, degrees.
        #[arg(long, default_value_t = 3.0)]
        declination: f64,
        /// Also draw the field map and each trace (PNG).
        #[arg(long)]
        plot: bool,
    },
    /// Draw a trace's ground-truth path coloured by |m|, or a simulated
    /// building's field map (PNG).
    Plot {
        /// A trace with ground-truth positions.
        #[arg(
            long,
            conflicts_with = "building",
            required_unless_present = "building"
        )]
        trace: Option<PathBuf>,
        /// A simulation's building.json.
        #[arg(long)]
        building: Option<PathBuf>,
        /// PNG to write.
        #[arg(long)]
        output: PathBuf,
    },
    /// The yardsticks of ../shared/data/README.md on a config's split, measured
    /// by our code: kNN (k = 1) on |m| and on world-frame levels, and the mean.
    Baseline {
        /// A training config (its data split and window length/step are used).
        #[arg(long)]
        config: PathBuf,
        /// Attitude for the world frame: mahony (ours) or phone (the recording's own).
        #[arg(long, default_value = "phone")]
        attitude: String,
        /// PAA points per level series.
        #[arg(long, default_value_t = 32)]
        points: usize,
    },
    /// Locate a config's validation walks with the path filter (a hidden
    /// Markov model over the training walks' places), in the deployable mode.
    Pathfilter {
        /// A training config (its data split, window ends and `[filter]`).
        #[arg(long)]
        config: PathBuf,
        /// Override a `[filter]` field, `NAME=VALUE` (TOML syntax), repeatable.
        #[arg(long = "set")]
        set: Vec<String>,
        /// Also write predictions.csv, report.json/.md and plots here.
        #[arg(long)]
        output: Option<PathBuf>,
        /// A trained CNN+GRU (`magloc train --output DIR`) to fuse with the
        /// filter: its prediction weighs the belief, the belief's estimate
        /// is fed back to it.
        #[arg(long)]
        model: Option<PathBuf>,
        /// Standard deviation of the noise added to the true start, metres
        /// (default: the config's train.start_noise_m).
        #[arg(long)]
        start_noise_m: Option<f64>,
        /// Seed of the start noise's draws (default: the config's
        /// train.seed, or the model's).
        #[arg(long)]
        seed: Option<u64>,
    },
    /// Train a model from a config (configs/*.toml) and evaluate it on the
    /// config's validation recordings in the deployable mode.
    Train {
        /// The config.
        #[arg(long)]
        config: PathBuf,
        /// Output directory (model, metadata, report).
        #[arg(long)]
        output: PathBuf,
        /// Override the config's number of epochs.
        #[arg(long)]
        epochs: Option<usize>,
        /// Override the config's channel set (1, 3, 9, 12; 0: levels only).
        #[arg(long)]
        channels: Option<usize>,
        /// Override: use level channels or not.
        #[arg(long)]
        levels: Option<bool>,
        /// Override the model kind (gru, fc, landmarks).
        #[arg(long)]
        kind: Option<magloc_train::model::ModelKind>,
        /// Override: feed the GRU the IMU's motion cues or not.
        #[arg(long)]
        motion: Option<bool>,
        /// Continue from OUTPUT/checkpoint (written after every epoch).
        #[arg(long)]
        resume: bool,
    },
    /// Positions for traces (.mlt, or raw recordings with --format), in the
    /// deployable mode: CSV `trace,t,x,y[,lat,lon]`.
    Predict {
        /// Model directory (from magloc train), or a weight file (from magloc export).
        #[arg(long)]
        model: PathBuf,
        /// Traces, or raw recordings with --format.
        #[arg(long, num_args = 1.., required = true)]
        input: Vec<PathBuf>,
        /// Raw recording format (ipin, ilc, aalto).
        #[arg(long)]
        format: Option<Format>,
        /// Start position X,Y (metres) instead of the first ground truth plus noise.
        #[arg(long, value_parser = parse_xy)]
        start: Option<[f32; 2]>,
        /// CSV to write.
        #[arg(long)]
        output: PathBuf,
        /// Fuse a CNN+GRU with the path filter, its map built from this
        /// config's training recordings (the model's own config, as a rule).
        #[arg(long)]
        map: Option<PathBuf>,
    },
    /// Evaluate a model on traces with ground truth: report.json, report.md,
    /// predictions.csv, cdf.png, paths.png.
    Eval {
        /// Model directory, or a weight file.
        #[arg(long)]
        model: PathBuf,
        /// Traces, or raw recordings with --format.
        #[arg(long, num_args = 1.., required = true)]
        input: Vec<PathBuf>,
        /// Raw recording format.
        #[arg(long)]
        format: Option<Format>,
        /// Output directory.
        #[arg(long)]
        output: PathBuf,
        /// Fuse a CNN+GRU with the path filter, its map built from this
        /// config's training recordings (the model's own config, as a rule).
        #[arg(long)]
        map: Option<PathBuf>,
    },
    /// Quantize a trained model to int8 (calibrated on its training windows)
    /// and write the weight file the board and `magloc predict` run.
    Export {
        /// Model directory (from magloc train).
        #[arg(long)]
        model: PathBuf,
        /// Training config to calibrate on (default: the one stored with the model).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Training windows to calibrate on (evenly spread).
        #[arg(long, default_value_t = 2000)]
        windows: usize,
        /// Weight file to write (.mlw).
        #[arg(long)]
        output: PathBuf,
        /// Add the path filter's map, built from the config's training
        /// recordings with its `[filter]` parameters: the board then fuses
        /// the network with it.
        #[arg(long)]
        path_filter: bool,
    },
    /// Run the firmware under QEMU (netduinoplus2) with a weight file on
    /// traces: the board's own positions, in predict's CSV layout.
    Qemu {
        /// Weight file (from magloc export).
        #[arg(long)]
        weights: PathBuf,
        /// Traces, or raw recordings with --format.
        #[arg(long, num_args = 1.., required = true)]
        trace: Vec<PathBuf>,
        /// Raw recording format (ipin, ilc, aalto).
        #[arg(long)]
        format: Option<Format>,
        /// Start position X,Y (metres) instead of the first ground truth plus noise.
        #[arg(long, value_parser = parse_xy)]
        start: Option<[f32; 2]>,
        /// CSV to write.
        #[arg(long)]
        output: PathBuf,
        /// A firmware ELF to run (default: build firmware/ in release).
        #[arg(long)]
        elf: Option<PathBuf>,
        /// Seconds before a run is killed.
        #[arg(long, default_value_t = 600)]
        timeout: u64,
    },
    /// The whole chain end to end: simulate a building and walks (or, with
    /// --data, IPIN floor 0), train a CNN+GRU, export it to int8, run the
    /// firmware under QEMU on walks it never trained on, and report the
    /// board's error with a plot of its paths against the truth.
    Demo {
        /// Dataset root (for example ../shared/data): IPIN floor 0 instead of the simulator.
        #[arg(long)]
        data: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/demo")]
        output: PathBuf,
        /// Training epochs (default: the config's).
        #[arg(long)]
        epochs: Option<usize>,
        /// A firmware ELF to run (default: build firmware/ in release).
        #[arg(long)]
        elf: Option<PathBuf>,
    },
    /// Fit an alignment of a target sensor's field onto the reference
    /// sensor's (pairs matched by position), and store it in a weight file.
    Align {
        /// Traces of the reference sensor (the map's), or raw recordings with --format.
        #[arg(long, num_args = 1.., required = true)]
        reference: Vec<PathBuf>,
        /// Traces of the target sensor.
        #[arg(long, num_args = 1.., required = true)]
        target: Vec<PathBuf>,
        /// Raw recording format (ipin, ilc, aalto).
        #[arg(long)]
        format: Option<Format>,
        /// linear (rotation, with offset and scale where the data ask) or deep.
        #[arg(long, default_value = "linear")]
        method: String,
        /// Common segment: target readings from this second of each trace...
        #[arg(long, default_value_t = 0.0)]
        from: f32,
        /// ... to this one (the rest is held out for testing).
        #[arg(long, default_value_t = 60.0)]
        to: f32,
        /// Common segment as a region X0,Y0,X1,Y1 (metres) instead of a time range.
        #[arg(long)]
        region: Option<String>,
        /// Largest distance between matched positions, metres.
        #[arg(long, default_value_t = 0.5)]
        epsilon: f32,
        /// Nearest reference readings considered per target reading.
        #[arg(long, default_value_t = 5)]
        k: usize,
        /// Deep: epochs (the paper: 5000).
        #[arg(long, default_value_t = 300)]
        epochs: usize,
        /// Deep: hidden width.
        #[arg(long, default_value_t = 32)]
        hidden: usize,
        /// Deep: peak of the cyclic learning rate (the cycle runs from a tenth of it).
        #[arg(long, default_value_t = 1e-3)]
        lr: f64,
        /// Weight file to add the alignment to.
        #[arg(long)]
        weights: PathBuf,
        /// Weight file to write (with the alignment); a report goes beside it (.json).
        #[arg(long)]
        output: PathBuf,
    },
    /// Write a weight file into a board's inactive slot (A/B): erase,
    /// program page by page, verify, and activate by writing its header
    /// last. Through a debug probe (probe-rs), or into a QEMU flash image.
    Flash {
        /// Weight file (from magloc export or magloc align).
        #[arg(long)]
        weights: PathBuf,
        /// probe-rs chip name of the board behind the probe (STM32F401RETx
        /// for the NUCLEO-F401RE, whose slot layout is used).
        #[arg(long)]
        chip: Option<String>,
        /// Write the QEMU board's flash image (both slots) here instead.
        #[arg(long)]
        qemu_image: Option<PathBuf>,
        /// The QEMU image to update (default: both slots erased).
        #[arg(long)]
        from: Option<PathBuf>,
        /// Print what would be written where, and write nothing.
        #[arg(long)]
        dry_run: bool,
    },
    /// Print a trace's header and a summary of its samples.
    Info {
        /// Trace files.
        #[arg(required = true)]
        traces: Vec<PathBuf>,
    },
    /// Export a trace as CSV.
    Csv {
        /// Trace file.
        #[arg(long)]
        trace: PathBuf,
        /// CSV file to write.
        #[arg(long)]
        output: PathBuf,
    },
}

fn parse_origin(s: &str) -> Result<Geodetic, String> {
    let (lat, lon) = s.split_once(',').ok_or("expected LAT,LON")?;
    let lat: f64 = lat
        .trim()
        .parse()
        .map_err(|_| format!("latitude {lat:?} is not a number"))?;
    let lon: f64 = lon
        .trim()
        .parse()
        .map_err(|_| format!("longitude {lon:?} is not a number"))?;
    if !(-90.0..=90.0).contains(&lat) || !(-180.0..=180.0).contains(&lon) {
        return Err(format!("{lat},{lon} is not a latitude,longitude"));
    }
    Ok(Geodetic { lat, lon })
}

fn parse_metric(s: &str) -> Result<Metric, String> {
    Metric::from_name(s).map_err(|_| {
        let names: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown metric {s:?} (expected one of {})",
            names.join(", ")
        )
    })
}

#[allow(clippy::too_many_arguments)]
fn run_import(
    format: Format,
    inputs: &[PathBuf],
    out_dir: &std::path::Path,
    rate: f64,
    strict: bool,
    origin: Option<Geodetic>,
    uncalibrated_mag: bool,
    csv: bool,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        rate.is_finite() && rate > 0.0,
        "--rate must be positive (got {rate})"
    );
    let opts = import::Options {
        rate,
        strict,
        origin,
        uncalibrated_mag,
    };
    for d in import::import(format, inputs, out_dir, &opts)? {
        if csv {
            d.trace.write_csv(&d.output.with_extension("csv"))?;
        }
        let s = &d.issues;
        eprintln!(
            "{} -> {}: {} samples, {:.1} s{}{}",
            d.input.display(),
            d.output.display(),
            d.trace.samples.len(),
            d.trace.samples.len() as f64 / d.trace.sample_rate_hz as f64,
            if s.skipped > 0 {
                format!(
                    ", {} malformed lines skipped ({})",
                    s.skipped,
                    s.examples.join("; ")
                )
            } else {
                String::new()
            },
            if s.out_of_order > 0 {
                format!(", {} out-of-order readings dropped", s.out_of_order)
            } else {
                String::new()
            },
        );
    }
    Ok(())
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
    let config = magloc_shared::attitude::MahonyConfig {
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
        let t = OwnedTrace::read(path)?;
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

fn run_calibrate(
    path: &std::path::Path,
    method: magloc_train::calibrate::Method,
    from: Option<f32>,
    to: Option<f32>,
    output: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use magloc_train::calibrate::{fit, magnitude_spread};
    let t = OwnedTrace::read(path)?;
    let m: Vec<[f32; 3]> = t
        .samples
        .iter()
        .filter(|s| from.is_none_or(|f| s.t >= f) && to.is_none_or(|e| s.t <= e))
        .map(|s| s.mag)
        .collect();
    let f = fit(&m, method).map_err(|e| e.context(format!("{}", path.display())))?;
    // The Earth's field is 22-67 uT at the surface: a fit far outside that did
    // not see enough directions (a phone held flat turns about one axis only,
    // and the offset along it is then unobservable).
    if t.mag_unit == magloc_shared::trace::MagUnit::MicroTesla && !(20.0..=70.0).contains(&f.radius)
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

fn run_simulate(
    cfg: &magloc_train::sim::Config,
    output: &std::path::Path,
    plot: bool,
) -> anyhow::Result<()> {
    let start = std::time::Instant::now();
    let sim = magloc_train::sim::simulate(cfg);
    let paths = magloc_train::sim::write(&sim, output)?;
    let n: usize = sim.traces.iter().map(|t| t.samples.len()).sum();
    eprintln!(
        "building: {:.0} x {:.0} m, {} dipoles, {} corridor segments; {} traces, {} samples ({:.1} s of recording) in {:.2} s",
        sim.building.size[0],
        sim.building.size[1],
        sim.building.dipoles.len(),
        sim.building.edges.len(),
        sim.traces.len(),
        n,
        n as f64 / cfg.rate,
        start.elapsed().as_secs_f64()
    );
    for p in &paths {
        eprintln!("  {}", p.display());
    }
    if plot {
        let map = output.join("field-map.png");
        magloc_train::plot::field_map(&sim.building, &sim.traces, &map)?;
        eprintln!("  {}", map.display());
        for (t, p) in sim.traces.iter().zip(&paths) {
            let png = p.with_extension("png");
            magloc_train::plot::trace_path(t, &png)?;
            eprintln!("  {}", png.display());
        }
    }
    Ok(())
}

fn run_baseline(config: &std::path::Path, attitude: &str, points: usize) -> anyhow::Result<()> {
    use magloc_train::dataset::{AttitudeSource, Dataset, WindowSpec};
    use magloc_train::eval::Errors;
    use magloc_train::knn::{predict, predict_mean, KnnInput};
    let mut cfg = magloc_train::config::Config::read(config)?;
    cfg.features.image_size = points;
    cfg.features.channels = 1;
    cfg.features.attitude = match attitude {
        "phone" => AttitudeSource::Phone,
        "mahony" => AttitudeSource::Mahony,
        other => anyhow::bail!("--attitude {other:?}: expected phone or mahony"),
    };
    let spec = WindowSpec {
        features: cfg.feature_spec()?,
        attitude: cfg.features.attitude,
    };
    let (train, test) = magloc_train::training::load_split(&cfg)?;
    let train = Dataset::build(&train, &spec)?;
    let test = Dataset::build(&test, &spec)?;
    let truth: Vec<[f32; 2]> = test.windows.iter().map(|w| w.target).collect();
    println!(
        "{}: {} training windows, {} test windows ({attitude} attitude)",
        cfg.name,
        train.windows.len(),
        test.windows.len()
    );
    println!("| yardstick | mean | median | p75 | p90 |");
    println!("|---|---:|---:|---:|---:|");
    for (name, pred) in [
        (
            "kNN (k=1) on |m|",
            predict(&train, &test, points, KnnInput::Magnitude),
        ),
        (
            "kNN (k=1) on world-frame levels",
            predict(&train, &test, points, KnnInput::Levels),
        ),
        ("predict the training mean", predict_mean(&train, &test)),
    ] {
        let e = Errors::of(&pred, &truth);
        println!(
            "| {name} | {:.1} m | {:.1} m | {:.1} m | {:.1} m |",
            e.mean, e.median, e.p75, e.p90
        );
    }
    Ok(())
}

fn run_pathfilter(
    config: &std::path::Path,
    set: &[String],
    output: Option<&std::path::Path>,
    model: Option<&std::path::Path>,
    start_noise_m: Option<f64>,
    seed: Option<u64>,
) -> anyhow::Result<()> {
    use magloc_train::dataset::{Dataset, WindowSpec};
    use magloc_train::eval::Errors;
    let mut cfg = magloc_train::config::Config::read(config)?;
    cfg.filter = magloc_train::pathfilter::with_overrides(&cfg.filter, set)?;
    if let Some(n) = start_noise_m {
        anyhow::ensure!(
            n.is_finite() && n >= 0.0,
            "--start-noise-m {n}: must be 0 or positive"
        );
        cfg.train.start_noise_m = n;
    }
    if let Some(s) = seed {
        cfg.train.seed = s;
    }
    let (train, test) = magloc_train::training::load_split(&cfg)?;
    let started = std::time::Instant::now();
    let map = magloc_train::pathfilter::PathMap::build(&train, cfg.features.attitude, cfg.filter)?;
    let built = started.elapsed().as_secs_f64();
    let (ds, pred, what) = match model {
        None => {
            // Only the window ends are needed: no images.
            cfg.features.channels = 0;
            cfg.features.levels = true;
            let spec = WindowSpec {
                features: cfg.feature_spec()?,
                attitude: cfg.features.attitude,
            };
            let ds = Dataset::build(&test, &spec)?;
            let pred = magloc_train::pathfilter::predict(
                &map,
                &test,
                &ds,
                cfg.train.start_noise_m,
                cfg.train.seed,
            )?;
            (ds, pred, "path filter".to_string())
        }
        Some(dir) => {
            use anyhow::Context as _;
            let m = magloc_train::inference::Model::load(dir)?;
            let net = m.gru().with_context(|| dir.display().to_string())?;
            let spec = WindowSpec {
                features: m.saved.features.clone(),
                attitude: m.saved.attitude,
            };
            let ds = Dataset::build(&test, &spec)?;
            let pred = magloc_train::pathfilter::predict_fused(
                &map,
                &test,
                net,
                &m.saved.meta,
                &ds,
                start_noise_m.unwrap_or(m.saved.start_noise_m),
                seed.unwrap_or(m.saved.seed),
                &burn::tensor::Device::default(),
            )?;
            (
                ds,
                pred,
                format!("CNN+GRU ({}) + path filter", dir.display()),
            )
        }
    };
    let truth: Vec<[f32; 2]> = ds.windows.iter().map(|w| w.target).collect();
    let e = Errors::of(&pred, &truth);
    println!(
        "{} {what} ({} nodes, built in {built:.1} s, run in {:.1} s): deployable mean {:.2} m, median {:.2} m, p75 {:.2} m, p90 {:.2} m ({} windows)",
        cfg.name,
        map.len(),
        started.elapsed().as_secs_f64() - built,
        e.mean,
        e.median,
        e.p75,
        e.p90,
        e.n
    );
    if let Some(dir) = output {
        let name = format!("{} {what}", cfg.name);
        write_evaluation(dir, &test, &ds, &pred, &name, "deployable".into())?;
    }
    Ok(())
}

/// What `eval` writes into `dir`: predictions.csv, report.json, report.md,
/// cdf.png and paths.png; prints the Markdown table.
fn write_evaluation(
    dir: &std::path::Path,
    traces: &[magloc_train::import::OwnedTrace],
    ds: &magloc_train::dataset::Dataset,
    pred: &[[f32; 2]],
    name: &str,
    mode: String,
) -> anyhow::Result<()> {
    use magloc_train::inference::{write_predictions, Report};
    // Nothing to evaluate is an error, not a report of 0 m.
    anyhow::ensure!(
        ds.windows.iter().any(|w| !w.target[0].is_nan()),
        "no position to evaluate: {} positions, none at a ground-truth position",
        pred.len()
    );
    std::fs::create_dir_all(dir)?;
    write_predictions(&dir.join("predictions.csv"), traces, ds, pred)?;
    let mut report = Report::of(name, ds, pred);
    report.mode = mode;
    let json = serde_json::to_string_pretty(&report)?;
    magloc_train::atomic::write_atomically(&dir.join("report.json"), |w| {
        Ok(w.write_all(json.as_bytes())?)
    })?;
    let md = report.markdown();
    magloc_train::atomic::write_atomically(&dir.join("report.md"), |w| {
        Ok(w.write_all(md.as_bytes())?)
    })?;
    magloc_train::plot::error_cdf(ds, pred, &dir.join("cdf.png"))?;
    magloc_train::plot::predicted_paths(ds, pred, &dir.join("paths.png"))?;
    print!("{md}");
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn run_train(
    config: &std::path::Path,
    output: &std::path::Path,
    epochs: Option<usize>,
    channels: Option<usize>,
    levels: Option<bool>,
    kind: Option<magloc_train::model::ModelKind>,
    motion: Option<bool>,
    resume: bool,
) -> anyhow::Result<()> {
    use magloc_train::dataset::{Dataset, WindowSpec};
    use magloc_train::eval::Errors;
    use magloc_train::training::{load_split, predict, train};
    let mut cfg = magloc_train::config::Config::read(config)?;
    if let Some(e) = epochs {
        cfg.train.epochs = e;
    }
    if let Some(c) = channels {
        cfg.features.channels = c;
    }
    if let Some(l) = levels {
        cfg.features.levels = l;
    }
    if let Some(k) = kind {
        cfg.model.kind = k;
    }
    if let Some(m) = motion {
        cfg.features.motion = m;
    }
    cfg.check()?;
    let mut spec = WindowSpec {
        features: cfg.feature_spec()?,
        attitude: cfg.features.attitude,
    };
    if cfg.features.channels == 0 {
        spec.features.transforms.clear();
    }
    let (tr, te) = load_split(&cfg)?;
    let build_spec = WindowSpec {
        features: cfg.feature_spec()?,
        attitude: cfg.features.attitude,
    };
    let train_ds = if cfg.train.reverse {
        Dataset::build_augmented(&tr, &build_spec)?
    } else {
        Dataset::build(&tr, &build_spec)?
    };
    let test_ds = Dataset::build(&te, &build_spec)?;
    let landmarks = if cfg.model.kind == magloc_train::model::ModelKind::Landmarks {
        let l = magloc_train::landmarks::find(&tr, magloc_train::landmarks::Params::default());
        eprintln!("{} landmarks in the training traces", l.len());
        l
    } else {
        Vec::new()
    };
    eprintln!(
        "{}: {} training windows from {} traces, {} validation windows from {} traces",
        cfg.name,
        train_ds.windows.len(),
        tr.len(),
        test_ds.windows.len(),
        te.len()
    );
    let out = train(
        &cfg.model,
        &cfg.train,
        &spec,
        cfg.features.levels,
        cfg.features.motion,
        &train_ds,
        &test_ds,
        true,
        Some(&output.join("checkpoint")),
        resume,
        &landmarks,
    )?;
    let device = burn::tensor::Device::default();
    let truth: Vec<[f32; 2]> = test_ds.windows.iter().map(|w| w.target).collect();
    let deploy = predict(
        &out.net,
        &out.meta,
        &test_ds,
        cfg.train.start_noise_m,
        cfg.train.seed,
        false,
        &device,
    );
    let e = Errors::of(&deploy, &truth);
    println!(
        "{} {} channels={} levels={} motion={}: deployable mean {:.2} m, median {:.2} m, p75 {:.2} m, p90 {:.2} m ({} windows); trained in {:.0} s",
        cfg.name, cfg.model.kind, cfg.features.channels, cfg.features.levels, cfg.features.motion, e.mean, e.median, e.p75, e.p90, e.n, out.seconds
    );
    let params = match &out.net {
        magloc_train::training::Trained::Fc(n) | magloc_train::training::Trained::Landmarks(n) => {
            n.num_params()
        }
        magloc_train::training::Trained::Gru(n) => n.num_params(),
    };
    println!(
        "  {params} parameters: {:.1} KiB as int8 weights (budget 128 KiB)",
        params as f64 / 1024.0
    );
    if cfg.model.kind == magloc_train::model::ModelKind::Gru {
        let diag = predict(
            &out.net,
            &out.meta,
            &test_ds,
            cfg.train.start_noise_m,
            cfg.train.seed,
            true,
            &device,
        );
        let d = Errors::of(&diag, &truth);
        println!("  diagnostic only (previous positions restarted from the truth): mean {:.2} m, median {:.2} m", d.mean, d.median);
    }
    // Beyond the paper: the same network fused with the path filter, its
    // map from the training recordings (deployable, the same start draws).
    let fused = match &out.net {
        magloc_train::training::Trained::Gru(net) => {
            let map =
                magloc_train::pathfilter::PathMap::build(&tr, cfg.features.attitude, cfg.filter)?;
            let f = magloc_train::pathfilter::predict_fused(
                &map,
                &te,
                net,
                &out.meta,
                &test_ds,
                cfg.train.start_noise_m,
                cfg.train.seed,
                &device,
            )?;
            let e = Errors::of(&f, &truth);
            println!(
                "  fused with the path filter ({} nodes from the training recordings): deployable mean {:.2} m, median {:.2} m, p90 {:.2} m",
                map.len(),
                e.mean,
                e.median,
                e.p90
            );
            Some(magloc_train::inference::Report::of(&cfg.name, &test_ds, &f))
        }
        _ => None,
    };
    let saved = magloc_train::inference::SavedModel {
        name: cfg.name.clone(),
        meta: out.meta.clone(),
        features: build_spec.features.clone(),
        images: cfg.features.channels > 0,
        attitude: cfg.features.attitude,
        start_noise_m: cfg.train.start_noise_m,
        seed: cfg.train.seed,
        origin: tr.iter().find_map(|t| t.origin),
        rate: cfg.data.rate,
        world_frame: tr
            .iter()
            .all(|t| t.frame == magloc_shared::trace::Frame::World),
        config: Some(cfg.clone()),
    };
    magloc_train::inference::Model::save(&saved, &out.net, output)?;
    let report = magloc_train::inference::Report::of(&cfg.name, &test_ds, &deploy);
    let json = serde_json::to_string_pretty(&serde_json::json!({
        "config": cfg.name, "kind": cfg.model.kind, "channels": cfg.features.channels, "levels": cfg.features.levels, "motion": cfg.features.motion,
        "train_seconds": out.seconds, "parameters": params, "validation": report,
        "validation_fused_with_path_filter": fused,
    }))?;
    magloc_train::atomic::write_atomically(&output.join("report.json"), |w| {
        Ok(w.write_all(json.as_bytes())?)
    })?;
    eprintln!("model -> {}", output.display());
    Ok(())
}

fn parse_xy(s: &str) -> Result<[f32; 2], String> {
    let (x, y) = s.split_once(',').ok_or("expected X,Y")?;
    Ok([
        x.trim()
            .parse()
            .map_err(|_| format!("{x:?} is not a number"))?,
        y.trim()
            .parse()
            .map_err(|_| format!("{y:?} is not a number"))?,
    ])
}

fn run_predict(
    model: &std::path::Path,
    input: &[PathBuf],
    format: Option<Format>,
    start: Option<[f32; 2]>,
    output: &std::path::Path,
    map: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use magloc_train::inference::{read_inputs, write_predictions, AnyModel};
    let m = AnyModel::load(model)?;
    let (rate, origin) = m.rate_and_origin();
    let traces = read_inputs(input, format, rate, origin)?;
    let (ds, pred, _) = predict_maybe_fused(&m, &traces, start, map)?;
    write_predictions(output, &traces, &ds, &pred)?;
    eprintln!("{} positions -> {}", pred.len(), output.display());
    Ok(())
}

fn run_eval(
    model: &std::path::Path,
    input: &[PathBuf],
    format: Option<Format>,
    output: &std::path::Path,
    map: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use magloc_train::inference::{read_inputs, AnyModel};
    let m = AnyModel::load(model)?;
    let (rate, origin) = m.rate_and_origin();
    let traces = read_inputs(input, format, rate, origin)?;
    anyhow::ensure!(
        traces.iter().all(|t| t.has_position),
        "eval needs traces with ground truth"
    );
    let (ds, pred, mode) = predict_maybe_fused(&m, &traces, None, map)?;
    write_evaluation(output, &traces, &ds, &pred, &m.name(), mode)
}

/// The model's predictions, fused with the path filter when `map` names a
/// config (its training recordings make the map); and the report's mode.
fn predict_maybe_fused(
    m: &magloc_train::inference::AnyModel,
    traces: &[magloc_train::import::OwnedTrace],
    start: Option<[f32; 2]>,
    map: Option<&std::path::Path>,
) -> anyhow::Result<(magloc_train::dataset::Dataset, Vec<[f32; 2]>, String)> {
    use magloc_train::inference::AnyModel;
    let Some(config) = map else {
        let (ds, pred) = m.predict(traces, start)?;
        return Ok((ds, pred, m.mode().into()));
    };
    let AnyModel::Float(f) = m else {
        anyhow::bail!(
            "--map: the path filter runs on the host with a model directory (from magloc train), not a weight file"
        );
    };
    let cfg = magloc_train::config::Config::read(config)?;
    let (train, _) = magloc_train::training::load_split(&cfg)?;
    let pm = magloc_train::pathfilter::PathMap::build(&train, cfg.features.attitude, cfg.filter)?;
    let (ds, pred) = f.predict_fused(traces, start, &pm)?;
    Ok((
        ds,
        pred,
        format!(
            "deployable, float CNN+GRU fused with the path filter (map: {}'s training recordings; start position with noise, then the fused estimates)",
            cfg.name
        ),
    ))
}

fn run_export(
    model: &std::path::Path,
    config: Option<&std::path::Path>,
    windows: usize,
    output: &std::path::Path,
    path_filter: bool,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use magloc_train::dataset::{Dataset, WindowSpec};
    use magloc_train::inference::Model;
    let m = Model::load(model)?;
    let cfg = match config {
        Some(p) => magloc_train::config::Config::read(p)?,
        None => m.saved.config.clone().ok_or_else(|| {
            anyhow::anyhow!(
                "{}: model.json does not carry its training config (trained by an older magloc); give --config FILE",
                model.display()
            )
        })?,
    };
    let (tr, _) = magloc_train::training::load_split(&cfg)?;
    let spec = WindowSpec {
        features: m.saved.features.clone(),
        attitude: m.saved.attitude,
    };
    let ds = Dataset::build(&tr, &spec)?;
    let ranges = magloc_train::quantize::calibrate(&m, &ds, windows);
    eprintln!(
        "calibrated on {} of {} training windows: {ranges:?}",
        windows.min(ds.windows.len()),
        ds.windows.len()
    );
    let map = if path_filter {
        let pm = magloc_train::pathfilter::PathMap::build(&tr, m.saved.attitude, cfg.filter)?;
        eprintln!(
            "path filter: {} nodes from {} training recordings",
            pm.len(),
            tr.len()
        );
        Some(pm)
    } else {
        None
    };
    let bytes = magloc_train::quantize::export(&m, &ranges, map.as_ref().map(|p| p.view()))?;
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    magloc_train::atomic::write_atomically(output, |w| Ok(w.write_all(&bytes)?))?;
    let w = magloc_shared::weights::Weights::from_bytes(&bytes).expect("checked by export");
    let board = magloc_shared::locator::BoardLocator::new(w.clone());
    println!(
        "{}: {} bytes ({:.1} KiB; weights, biases and scales {:.1} KiB, budget 128 KiB); {}",
        output.display(),
        bytes.len(),
        bytes.len() as f64 / 1024.0,
        w.parameter_bytes() as f64 / 1024.0,
        match board {
            Ok(_) => "fits the board's buffers".to_string(),
            Err(e) => format!("does NOT fit the board: {e}"),
        }
    );
    Ok(())
}

fn run_qemu(
    weights: &std::path::Path,
    input: &[PathBuf],
    format: Option<Format>,
    start: Option<[f32; 2]>,
    output: &std::path::Path,
    elf: Option<&std::path::Path>,
    timeout: u64,
) -> anyhow::Result<()> {
    use magloc_train::inference::{read_inputs, write_predictions, QuantModel, Report};
    let m = QuantModel::load(weights)?;
    let w = m.weights();
    let traces = read_inputs(input, format, w.sample_rate_hz as f64, w.origin)?;
    let elf = magloc_train::board::firmware_elf(elf)?;
    let (ds, pred, runs) = magloc_train::board::predict(
        &m,
        &elf,
        &traces,
        start,
        std::time::Duration::from_secs(timeout),
    )?;
    let failed = runs.iter().any(|r| r.exit_code != Some(0));

    write_predictions(output, &traces, &ds, &pred)?;
    eprintln!("{} positions -> {}", pred.len(), output.display());
    if ds.windows.iter().any(|w| !w.target[0].is_nan()) {
        let r = Report::of(m.weights().name, &ds, &pred);
        println!(
            "board (QEMU): mean error {:.2} m, median {:.2} m over {} positions",
            r.overall.mean, r.overall.median, r.overall.n
        );
    }
    if failed {
        anyhow::bail!("the firmware did not finish every trace cleanly (see above)");
    }
    Ok(())
}

fn run_demo(
    data: Option<&std::path::Path>,
    output: &std::path::Path,
    epochs: Option<usize>,
    elf: Option<&std::path::Path>,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use magloc_train::inference::{write_predictions, QuantModel, Report};
    let start = std::time::Instant::now();
    let step = |k: usize, what: &str| {
        eprintln!(
            "\n== [{k}/5] {what} ({:.0} s so far)",
            start.elapsed().as_secs_f64()
        )
    };
    std::fs::create_dir_all(output).with_context(|| format!("creating {}", output.display()))?;
    // The configs are built in, so that the demo runs from anywhere.
    let (text, mut cfg_name) = match data {
        Some(_) => (
            include_str!("../../configs/ipin-floor0.toml"),
            "ipin-floor0",
        ),
        None => (include_str!("../../configs/sim.toml"), "sim"),
    };
    let mut text = text.to_string();
    if let Some(d) = data {
        let root = std::fs::canonicalize(d).with_context(|| format!("--data {}", d.display()))?;
        text = text.replace(
            "[data]\n",
            &format!("[data]\nroot = {:?}\n", root.display().to_string()),
        );
    }
    let cfg_path = output.join(format!("{cfg_name}.toml"));
    std::fs::write(&cfg_path, &text).with_context(|| format!("writing {}", cfg_path.display()))?;
    let cfg = magloc_train::config::Config::read(&cfg_path)?;
    cfg_name = if data.is_some() {
        "IPIN floor 0"
    } else {
        "the simulator"
    };
    step(1, &format!("data: {cfg_name}"));
    if data.is_none() {
        run_simulate(
            &magloc_train::sim::Config {
                seed: cfg.data.seed.unwrap_or(1),
                ..Default::default()
            },
            &output.join("sim"),
            true,
        )?;
    }
    let (_, test) = magloc_train::training::load_split(&cfg)?;
    eprintln!(
        "validation: {} (never trained on)",
        test.iter()
            .map(|t| t.recording.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    step(2, "training the CNN+GRU (burn, f32)");
    let model_dir = output.join("model");
    run_train(&cfg_path, &model_dir, epochs, None, None, None, None, false)?;
    step(
        3,
        "exporting to int8 (post-training quantization), with the path filter's map",
    );
    let weights = output.join("model.mlw");
    run_export(&model_dir, Some(&cfg_path), 2000, &weights, true)?;
    step(
        4,
        "int8 CNN+GRU + path filter on the host (magloc-shared, as the board runs it)",
    );
    let q = QuantModel::load(&weights)?;
    let (hds, hpred) = q.predict(
        &test,
        None,
        magloc_train::inference::DEFAULT_START_NOISE_M,
        magloc_train::inference::DEFAULT_SEED,
    )?;
    let host = Report::of(&cfg.name, &hds, &hpred);
    eprintln!(
        "host int8: mean {:.2} m, median {:.2} m over {} positions",
        host.overall.mean, host.overall.median, host.overall.n
    );
    step(
        5,
        "the firmware under QEMU (netduinoplus2), sensors replayed from the walks",
    );
    // The board needs the thumb target and qemu-system-arm; without them
    // the demo says so and stops after the host's int8 result.
    let board_run = magloc_train::board::firmware_elf(elf).and_then(|elf| {
        magloc_train::board::predict(&q, &elf, &test, None, std::time::Duration::from_secs(600))
    });
    let (bds, bpred, runs) = match board_run {
        Ok(r) => r,
        Err(e) => {
            write_predictions(&output.join("host.csv"), &test, &hds, &hpred)?;
            println!(
                "\nmagloc demo on {cfg_name}: host int8 mean error {:.2} m over {} positions; \
                 the board step did not run: {e:#}\n(it needs `rustup target add thumbv7em-none-eabihf` \
                 and `apt-get install qemu-system-arm`)",
                host.overall.mean, host.overall.n
            );
            return Ok(());
        }
    };
    anyhow::ensure!(
        runs.iter().all(|r| r.exit_code == Some(0)),
        "the firmware did not finish every walk cleanly (see above)"
    );
    write_predictions(&output.join("board.csv"), &test, &bds, &bpred)?;
    let board = Report::of(&cfg.name, &bds, &bpred);
    let bits = |v: &[[f32; 2]]| -> Vec<[u32; 2]> {
        v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
    };
    let same = bits(&bpred) == bits(&hpred);
    let png = output.join("board-paths.png");
    magloc_train::plot::predicted_paths(&bds, &bpred, &png)?;
    write_predictions(&output.join("host.csv"), &test, &hds, &hpred)?;
    println!(
        "\nmagloc demo on {cfg_name}: the board (QEMU) places the walker with a mean error of {:.2} m (median {:.2} m, p90 {:.2} m) over {} positions; host int8 {}; paths -> {}; {:.0} s in all",
        board.overall.mean,
        board.overall.median,
        board.overall.p90,
        board.overall.n,
        if same { "gives the same positions bit for bit" } else { "DIFFERS from the board" },
        png.display(),
        start.elapsed().as_secs_f64()
    );
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn run_align(
    reference: &[PathBuf],
    target: &[PathBuf],
    format: Option<Format>,
    method: &str,
    from: f32,
    to: f32,
    region: Option<&str>,
    epsilon: f32,
    k: usize,
    epochs: usize,
    hidden: usize,
    lr: f64,
    weights: &std::path::Path,
    output: &std::path::Path,
) -> anyhow::Result<()> {
    use magloc_train::align::{self, Segment};
    use magloc_train::inference::{read_inputs, QuantModel};
    let q = QuantModel::load(weights)?;
    let w = q.weights();
    let rate = w.sample_rate_hz as f64;
    let refs = read_inputs(reference, format, rate, w.origin)?;
    let tgts = read_inputs(target, format, rate, w.origin)?;
    let segment = match region {
        Some(r) => {
            let v: Vec<f32> = r
                .split(',')
                .map(|x| x.trim().parse::<f32>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--region {r:?}: expected X0,Y0,X1,Y1"))?;
            anyhow::ensure!(v.len() == 4, "--region {r:?}: expected X0,Y0,X1,Y1");
            Segment::Region([v[0], v[1], v[2], v[3]])
        }
        None => Segment::Time(from, to),
    };
    let method = match method {
        "linear" => align::Method::Linear,
        "deep" => align::Method::Deep { hidden, epochs, lr },
        m => anyhow::bail!("--method {m:?}: expected linear or deep"),
    };
    let a = align::align_weights(&w, &refs, &tgts, segment, k, epsilon, method)?;
    let (what, frame, bytes) = (&a.what, a.frame, &a.bytes);
    let (before, after) = (a.before, a.after);
    let (common, rest) = (a.common, a.held_out);
    println!(
        "{what}: field residual at matched positions (RMS): common segment {:.2} -> {:.2}, held out {:.2} -> {:.2} ({} / {} pairs)",
        before.0, after.0, before.1, after.1, common, rest
    );
    if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)?;
    }
    magloc_train::atomic::write_atomically(output, |f| Ok(f.write_all(bytes)?))?;
    let report = serde_json::json!({
        "method": what, "frame": format!("{frame:?}"), "pairs_common": common, "pairs_held_out": rest,
        "epsilon_m": epsilon, "k": k,
        "residual_common": {"before": before.0, "after": after.0},
        "residual_held_out": {"before": before.1, "after": after.1},
    });
    let rp = output.with_extension("json");
    magloc_train::atomic::write_atomically(&rp, |f| {
        Ok(f.write_all(serde_json::to_string_pretty(&report)?.as_bytes())?)
    })?;
    eprintln!(
        "aligned weights -> {}, report -> {}",
        output.display(),
        rp.display()
    );
    Ok(())
}

fn run_flash(
    weights: &std::path::Path,
    chip: Option<&str>,
    qemu_image: Option<&std::path::Path>,
    from: Option<&std::path::Path>,
    dry_run: bool,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use magloc_train::flash::{NUCLEO_F401RE, QEMU_BOARD};
    // Refuse what the board would refuse, before touching any flash.
    let q = magloc_train::inference::QuantModel::load(weights)?;
    let w = q.weights();
    magloc_shared::locator::BoardLocator::new(w.clone())
        .with_context(|| format!("{}: does not fit the board", weights.display()))?;
    anyhow::ensure!(
        w.self_test.is_some(),
        "{}: carries no self-test (export it with this magloc)",
        weights.display()
    );
    match (qemu_image, chip) {
        (Some(out), None) => {
            let layout = QEMU_BOARD;
            let mut image = match from {
                Some(p) => std::fs::read(p).with_context(|| format!("reading {}", p.display()))?,
                None => layout.erased(),
            };
            anyhow::ensure!(
                image.len() == layout.erased().len(),
                "{}: {} bytes, a QEMU slot image has {}",
                from.map_or("image".into(), |p| p.display().to_string()),
                image.len(),
                layout.erased().len()
            );
            let plan = layout.plan(&image, &q.bytes)?;
            print!("{}", layout.describe(&plan));
            if dry_run {
                println!("dry run: nothing written");
                return Ok(());
            }
            layout.apply_all(&mut image, &plan.steps);
            magloc_train::atomic::write_atomically(out, |f| Ok(f.write_all(&image)?))?;
            println!(
                "{} -> {} (load it with -device {})",
                weights.display(),
                out.display(),
                layout.loader_arg(out)
            );
            Ok(())
        }
        (None, Some(chip)) => flash_probe(&NUCLEO_F401RE, chip, &q.bytes, dry_run),
        (Some(_), Some(_)) => anyhow::bail!("give --chip or --qemu-image, not both"),
        (None, None) => {
            anyhow::bail!("give --chip CHIP (a board behind a debug probe) or --qemu-image OUT")
        }
    }
}

#[cfg(feature = "probe")]
fn flash_probe(
    layout: &magloc_train::flash::Layout,
    chip: &str,
    file: &[u8],
    dry_run: bool,
) -> anyhow::Result<()> {
    // The slots' current state is read from the board, so that the plan
    // writes the one not in service.
    let image = magloc_train::flash::read_slots(layout, chip)?;
    let plan = layout.plan(&image, file)?;
    print!("{}", layout.describe(&plan));
    if dry_run {
        println!("dry run: nothing written");
        return Ok(());
    }
    magloc_train::flash::program(layout, chip, &plan, true)?;
    println!("written and verified; the board uses it from its next boot (after its self-test)");
    Ok(())
}

#[cfg(not(feature = "probe"))]
fn flash_probe(_: &magloc_train::flash::Layout, _: &str, _: &[u8], _: bool) -> anyhow::Result<()> {
    anyhow::bail!("this magloc was built without the `probe` feature (probe-rs): use --qemu-image, or rebuild with default features")
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Images {
            method,
            size,
            metric,
            dimension,
            time_delay,
            bins,
            overlapping,
            precision,
            input,
            output,
        } => {
            let opts = images::Options {
                method,
                size,
                metric,
                dimension,
                time_delay,
                bins,
                overlapping,
                precision,
            };
            images::run(&opts, &input, &output)
                .map(|n| eprintln!("{n} images -> {}", output.display()))
        }
        Command::Import {
            format,
            input,
            output,
            rate,
            strict,
            origin,
            uncalibrated_mag,
            csv,
        } => run_import(
            format,
            &input,
            &output,
            rate,
            strict,
            origin,
            uncalibrated_mag,
            csv,
        ),
        Command::Attitude {
            traces,
            settle,
            kp,
            ki,
            kp_mag,
            per_trace,
        } => run_attitude(&traces, settle, kp, ki, kp_mag, per_trace),
        Command::Calibrate {
            trace,
            method,
            from,
            to,
            output,
        } => run_calibrate(&trace, method, from, to, output.as_deref()),
        Command::Simulate {
            seed,
            output,
            walkers,
            robots,
            shared_route,
            repeats,
            legs,
            intensity,
            inclination,
            declination,
            plot,
        } => {
            let cfg = magloc_train::sim::Config {
                seed,
                walkers,
                robots,
                shared_route,
                repeats,
                legs,
                earth: [intensity, inclination, declination],
                ..Default::default()
            };
            run_simulate(&cfg, &output, plot)
        }
        Command::Plot {
            trace,
            building,
            output,
        } => match (trace, building) {
            (Some(t), _) => {
                OwnedTrace::read(&t).and_then(|t| magloc_train::plot::trace_path(&t, &output))
            }
            (None, Some(b)) => magloc_train::sim::read_building(&b)
                .and_then(|b| magloc_train::plot::field_map(&b, &[], &output)),
            (None, None) => unreachable!("clap requires one of them"),
        },
        Command::Baseline {
            config,
            attitude,
            points,
        } => run_baseline(&config, &attitude, points),
        Command::Pathfilter {
            config,
            set,
            output,
            model,
            start_noise_m,
            seed,
        } => run_pathfilter(
            &config,
            &set,
            output.as_deref(),
            model.as_deref(),
            start_noise_m,
            seed,
        ),
        Command::Train {
            config,
            output,
            epochs,
            channels,
            levels,
            kind,
            motion,
            resume,
        } => run_train(
            &config, &output, epochs, channels, levels, kind, motion, resume,
        ),
        Command::Predict {
            model,
            input,
            format,
            start,
            output,
            map,
        } => run_predict(&model, &input, format, start, &output, map.as_deref()),
        Command::Eval {
            model,
            input,
            format,
            output,
            map,
        } => run_eval(&model, &input, format, &output, map.as_deref()),
        Command::Export {
            model,
            config,
            windows,
            output,
            path_filter,
        } => run_export(&model, config.as_deref(), windows, &output, path_filter),
        Command::Qemu {
            weights,
            trace,
            format,
            start,
            output,
            elf,
            timeout,
        } => run_qemu(
            &weights,
            &trace,
            format,
            start,
            &output,
            elf.as_deref(),
            timeout,
        ),
        Command::Demo {
            data,
            output,
            epochs,
            elf,
        } => run_demo(data.as_deref(), &output, epochs, elf.as_deref()),
        Command::Align {
            reference,
            target,
            format,
            method,
            from,
            to,
            region,
            epsilon,
            k,
            epochs,
            hidden,
            lr,
            weights,
            output,
        } => run_align(
            &reference,
            &target,
            format,
            &method,
            from,
            to,
            region.as_deref(),
            epsilon,
            k,
            epochs,
            hidden,
            lr,
            &weights,
            &output,
        ),
        Command::Flash {
            weights,
            chip,
            qemu_image,
            from,
            dry_run,
        } => run_flash(
            &weights,
            chip.as_deref(),
            qemu_image.as_deref(),
            from.as_deref(),
            dry_run,
        ),
        Command::Info { traces } => traces.iter().try_for_each(|t| {
            let tr = OwnedTrace::read(t)?;
            println!("{}", magloc_train::report::trace_summary(&tr));
            Ok(())
        }),
        Command::Csv { trace, output } => {
            OwnedTrace::read(&trace).and_then(|t| t.write_csv(&output))
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("magloc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
