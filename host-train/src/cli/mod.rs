//! The `magloc` command line: one module per command, each owning its
//! arguments (`Args`) and its `run`; what several commands share is here.

use std::path::PathBuf;

use clap::{Parser, Subcommand};
use magloc_shared::trace::Geodetic;
use magloc_shared::Metric;
use magloc_train::import::Format;

pub mod align;
pub mod attitude;
pub mod baseline;
pub mod calibrate;
pub mod csv;
pub mod demo;
pub mod eval;
pub mod export;
pub mod flash;
pub mod images;
pub mod import;
pub mod info;
pub mod pathfilter;
pub mod plot;
pub mod predict;
pub mod qemu;
pub mod simulate;
pub mod train;

/// The recordings a model runs on (`predict`, `eval`).
#[derive(clap::Args)]
pub struct Recordings {
    /// Traces, or raw recordings with --format.
    #[arg(long, num_args = 1.., required = true)]
    pub input: Vec<PathBuf>,
    /// Raw recording format (ipin, ilc, aalto).
    #[arg(long)]
    pub format: Option<Format>,
}

impl Recordings {
    /// The model at `model` (a model directory or a weight file) and these
    /// recordings, read at its sample rate in its frame.
    ///
    /// # Errors
    /// The model's and the recordings' read errors.
    pub fn read_for(
        &self,
        model: &std::path::Path,
    ) -> anyhow::Result<(
        magloc_train::inference::AnyModel,
        Vec<magloc_train::import::OwnedTrace>,
    )> {
        let m = magloc_train::inference::AnyModel::load(model)?;
        let (rate, origin) = m.rate_and_origin();
        let traces = magloc_train::inference::read_inputs(&self.input, self.format, rate, origin)?;
        Ok((m, traces))
    }
}

/// The path filter a float CNN+GRU is fused with (`predict`, `eval`).
#[derive(clap::Args)]
pub struct Fusion {
    /// Fuse a CNN+GRU with the path filter, its map built from this
    /// config's training recordings (the model's own config, as a rule).
    #[arg(long)]
    pub map: Option<PathBuf>,
}

/// The command line.
#[derive(Parser)]
#[command(
    name = "magloc",
    version,
    about = "Indoor positioning from the magnetic field: host tool"
)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

/// The commands.
#[derive(Subcommand)]
enum Command {
    /// Turn series (one per CSV line) into images (one per output line, row-major).
    Images(images::Args),
    /// Import real recordings into traces (one .mlt file per recording).
    Import(import::Args),
    /// Compare the attitude filter with the phones' own orientation (median and
    /// 95th percentile tilt and heading differences), 6-axis and 9-axis.
    Attitude(attitude::Args),
    /// Fit a hard/soft-iron calibration to a trace's magnetometer readings and
    /// report the spread of |m| before and after.
    Calibrate(calibrate::Args),
    /// Simulate a building and walks/drives through it, written as traces.
    Simulate(simulate::Args),
    /// Draw a trace's ground-truth path coloured by |m|, or a simulated
    /// building's field map (PNG).
    Plot(plot::Args),
    /// The yardsticks of ../shared/data/README.md on a config's split, measured
    /// by our code: kNN (k = 1) on |m| and on world-frame levels, and the mean.
    Baseline(baseline::Args),
    /// Locate a config's validation walks with the path filter (a hidden
    /// Markov model over the training walks' places), in the deployable mode.
    Pathfilter(pathfilter::Args),
    /// Train a model from a config (configs/*.toml) and evaluate it on the
    /// config's validation recordings in the deployable mode.
    Train(train::Args),
    /// Positions for traces (.mlt, or raw recordings with --format), in the
    /// deployable mode: CSV `trace,t,x,y[,lat,lon]`.
    Predict(predict::Args),
    /// Evaluate a model on traces with ground truth: report.json, report.md,
    /// predictions.csv, cdf.png, paths.png.
    Eval(eval::Args),
    /// Quantize a trained model to int8 (calibrated on its training windows)
    /// and write the weight file the board and `magloc predict` run.
    Export(export::Args),
    /// Run the firmware under QEMU (netduinoplus2) with a weight file on
    /// traces: the board's own positions, in predict's CSV layout.
    Qemu(qemu::Args),
    /// The whole chain end to end: simulate a building and walks (or, with
    /// --data, IPIN floor 0), train a CNN+GRU, export it to int8, run the
    /// firmware under QEMU on walks it never trained on, and report the
    /// board's error with a plot of its paths against the truth.
    Demo(demo::Args),
    /// Fit an alignment of a target sensor's field onto the reference
    /// sensor's (pairs matched by position), and store it in a weight file.
    Align(align::Args),
    /// Write a weight file into a board's inactive slot (A/B): erase,
    /// program page by page, verify, and activate by writing its header
    /// last. Through a debug probe (probe-rs), or into a QEMU flash image.
    Flash(flash::Args),
    /// Print a trace's header and a summary of its samples.
    Info(info::Args),
    /// Export a trace as CSV.
    Csv(csv::Args),
}

/// Runs the command `cli` names.
///
/// # Errors
/// The command's.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    match cli.command {
        Command::Images(a) => images::run(a),
        Command::Import(a) => import::run(a),
        Command::Attitude(a) => attitude::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Plot(a) => plot::run(a),
        Command::Baseline(a) => baseline::run(a),
        Command::Pathfilter(a) => pathfilter::run(a),
        Command::Train(a) => train::run(a),
        Command::Predict(a) => predict::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Export(a) => export::run(a),
        Command::Qemu(a) => qemu::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Align(a) => align::run(a),
        Command::Flash(a) => flash::run(a),
        Command::Info(a) => info::run(a),
        Command::Csv(a) => csv::run(a),
    }
}

pub(crate) fn parse_origin(s: &str) -> Result<Geodetic, String> {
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

pub(crate) fn parse_metric(s: &str) -> Result<Metric, String> {
    Metric::from_name(s).map_err(|_| {
        let names: Vec<&str> = Metric::ALL.iter().map(|m| m.name()).collect();
        format!(
            "unknown metric {s:?} (expected one of {})",
            names.join(", ")
        )
    })
}

pub(crate) fn parse_xy(s: &str) -> Result<[f32; 2], String> {
    let (x, y) = s.split_once(',').ok_or("expected X,Y")?;
    let coordinate = |v: &str| -> Result<f32, String> {
        let c: f32 = v
            .trim()
            .parse()
            .map_err(|_| format!("{v:?} is not a number"))?;
        if c.is_finite() {
            Ok(c)
        } else {
            Err(format!("{v:?} is not a finite number of metres"))
        }
    };
    Ok([coordinate(x)?, coordinate(y)?])
}

/// What `eval` writes into `dir`: predictions.csv, report.json, report.md,
/// cdf.png and paths.png; prints the Markdown table.
pub(crate) fn write_evaluation(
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

/// The model's predictions, fused with the path filter when `map` names a
/// config (its training recordings make the map); and the report's mode.
pub(crate) fn predict_maybe_fused(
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
