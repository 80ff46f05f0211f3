//! `magloc eval`: Evaluate a model on traces with ground truth: report.json, report.md,

use std::path::PathBuf;

use magloc_train::import::Format;

use super::{predict_maybe_fused, write_evaluation, Fusion, Recordings};

/// The arguments of `magloc eval` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Model directory, or a weight file.
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub recordings: Recordings,
    /// Output directory.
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
        output,
        fusion: Fusion { map },
    } = args;
    run_eval(&model, &input, format, &output, map.as_deref())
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
