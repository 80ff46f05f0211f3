//! `magloc predict`: Positions for traces (.mlt, or raw recordings with
//! --format), in the deployable mode: CSV `trace,t,x,y[,lat,lon][,height_m]`.

use std::path::PathBuf;

use magloc_train::workflow::evaluate::predict_maybe_fused;

use super::args::{parse_xy, Fusion, Recordings};

/// The arguments of `magloc predict` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Model directory (from magloc train), or a weight file (from magloc export).
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub recordings: Recordings,
    /// Start position X,Y (metres) instead of the first ground truth plus noise.
    #[arg(long, value_parser = parse_xy)]
    pub start: Option<[f32; 2]>,
    /// No start position at all (a path filter's or a floor map's weight
    /// file: the belief begins everywhere).
    #[arg(long, conflicts_with = "start")]
    pub no_start: bool,
    /// The floor walks start on (a weight file that names its building's
    /// floors; default: its survey's).
    #[arg(long, allow_hyphen_values = true)]
    pub start_floor: Option<i16>,
    /// CSV to write.
    #[arg(long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub fusion: Fusion,
    /// Seed of the start noise's draws, for a weight file (default 1;
    /// several seeds give several noisy starts).
    #[arg(long, conflicts_with = "map")]
    pub seed: Option<u64>,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let (mut m, traces) = args.recordings.read_for(&args.model)?;
    super::args::set_start_floor(&mut m, args.start_floor)?;
    magloc_train::site::check_start(args.start, &m.frame())?;
    let (ds, pred, _) = predict_maybe_fused(
        &m,
        &traces,
        magloc_train::inference::Start::of_args(args.start, args.no_start),
        args.fusion.map.as_deref(),
        args.seed,
    )?;
    magloc_train::inference::write_predictions(&args.output, &traces, &ds, &pred)?;
    eprintln!("{} positions -> {}", pred.len(), args.output.display());
    Ok(())
}
