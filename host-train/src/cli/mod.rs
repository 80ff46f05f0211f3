//! The `magloc` command line: one module per command, each owning its
//! arguments (`Args`) and its `run`, calling the library (the orchestration
//! of train, export, simulate, demo, predict and eval is in
//! `magloc_train::workflow`); the argument groups several commands share are
//! in [`args`].

use clap::{Parser, Subcommand};

pub mod align;
pub mod args;
pub mod attitude;
pub mod backwards;
pub mod baseline;
pub mod budget;
pub mod calibrate;
pub mod csv;
pub mod demo;
pub mod eval;
pub mod export;
pub mod flash;
pub mod images;
pub mod import;
pub mod info;
pub mod keys;
pub mod localise;
pub mod pathfilter;
pub mod places;
pub mod plot;
pub mod predict;
pub mod qemu;
pub mod recognise;
pub mod simulate;
pub mod survey_check;
pub mod train;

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
    /// The map of places a config's survey makes (a visit every --spacing
    /// metres, visits of any walk and direction pooled into places, edges
    /// both ways), beside the path filter's map of passes.
    Places(places::Args),
    /// Whether a config's survey makes a map good enough to flash: the
    /// places one walk alone made, each survey walk located on a map of
    /// the others, the floor plan's walkable floor no place is near, and a
    /// picture; with --strict, an error where the survey is thin.
    SurveyCheck(survey_check::Args),
    /// A place recogniser (the paper's CNN over a window's images, scoring
    /// regions of the map of places) trained on a config's survey: its
    /// calibration on held-out survey walks, its skill on the validation
    /// walks, and the place filter with and without it.
    Recognise(recognise::Args),
    /// Locate a config's validation walks with the floor localiser (steps,
    /// walls and a map of the field over the floor, a particle filter), in
    /// the deployable mode, with dead reckoning alone beside it.
    Localise(localise::Args),
    /// Train a model from a config (configs/*.toml) and evaluate it on the
    /// config's validation recordings in the deployable mode.
    Train(train::Args),
    /// Positions for traces (.mlt, or raw recordings with --format), in the
    /// deployable mode: CSV `trace,t,x,y[,lat,lon][,height_m]`.
    Predict(predict::Args),
    /// Evaluate a model on traces with ground truth: report.json, report.md,
    /// predictions.csv, cdf.png, paths.png (and, for a floor map's weight
    /// file, hypotheses.png).
    Eval(eval::Args),
    /// Quantize a trained model to int8 (calibrated on its training windows)
    /// and write the weight file the board and `magloc predict` run; without
    /// --model, a localiser alone: the one the survey scores best (the place
    /// filter, the path filter or the floor localiser), or `--localiser L`.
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
    /// Whether a weight file fits a board, before flashing: flash, RAM,
    /// instructions per update and per stage, the signature check, the time
    /// awake, each against its budget (a QEMU run on a recording).
    Budget(budget::Args),
    /// Write a weight file into a board's inactive slot (A/B): erase,
    /// program page by page, verify, and activate by writing its header
    /// last. Through a debug probe (probe-rs), or into a QEMU flash image.
    Flash(flash::Args),
    /// Make a signing key pair: NAME.secret (owner-only) and NAME.pub.
    Keygen(keys::KeygenArgs),
    /// Sign a weight file (or sign it again) for a release.
    Sign(keys::SignArgs),
    /// Check a signed weight file as a board would: exit status 0 only for
    /// a good signature by a trusted key.
    Verify(keys::VerifyArgs),
    /// Print a trace's header and a summary of its samples.
    Info(info::Args),
    /// Export a trace as CSV.
    Csv(csv::Args),
    /// Play traces backwards (the same places in the opposite order:
    /// mirrored times, the gyroscope's rates negated), for the protocol of
    /// corridors walked the other way.
    Backwards(backwards::Args),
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
        Command::Places(a) => places::run(a),
        Command::SurveyCheck(a) => survey_check::run(a),
        Command::Recognise(a) => recognise::run(a),
        Command::Localise(a) => localise::run(a),
        Command::Train(a) => train::run(a),
        Command::Predict(a) => predict::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Export(a) => export::run(a),
        Command::Qemu(a) => qemu::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Align(a) => align::run(a),
        Command::Budget(a) => budget::run(a),
        Command::Flash(a) => flash::run(a),
        Command::Keygen(a) => keys::keygen(a),
        Command::Sign(a) => keys::sign(a),
        Command::Verify(a) => keys::verify(a),
        Command::Info(a) => info::run(a),
        Command::Csv(a) => csv::run(a),
        Command::Backwards(a) => backwards::run(a),
    }
}
