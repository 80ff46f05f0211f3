//! `magloc predict`: Positions for traces (.mlt, or raw recordings with --format), in the

use std::path::PathBuf;

use magloc_train::import::Format;

use super::{parse_xy, predict_maybe_fused, Fusion, Recordings};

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
    /// CSV to write.
    #[arg(long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub fusion: Fusion,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        model,
        recordings: Recordings { input, format },
        start,
        output,
        fusion: Fusion { map },
    } = args;
    run_predict(&model, &input, format, start, &output, map.as_deref())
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
