//! `magloc train`: Train a model from a config (configs/*.toml) and evaluate it
//! on the config's validation recordings in the deployable mode.

use std::path::PathBuf;

/// The arguments of `magloc train` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// The config.
    #[arg(long)]
    pub config: PathBuf,
    /// Output directory (model, metadata, report).
    #[arg(long)]
    pub output: PathBuf,
    /// Override the config's number of epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Override the config's channel set (1, 3, 9, 12; 0: levels only).
    #[arg(long)]
    pub channels: Option<usize>,
    /// Override: use level channels or not.
    #[arg(long)]
    pub levels: Option<bool>,
    /// Override the model kind (gru, fc, landmarks).
    #[arg(long)]
    pub kind: Option<magloc_train::model::ModelKind>,
    /// Override: feed the GRU the IMU's motion cues or not.
    #[arg(long)]
    pub motion: Option<bool>,
    /// Continue from OUTPUT/checkpoint (written after every epoch).
    #[arg(long)]
    pub resume: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        config,
        output,
        epochs,
        channels,
        levels,
        kind,
        motion,
        resume,
    } = args;
    magloc_train::workflow::train::train(
        &magloc_train::workflow::train::TrainOptions {
            config,
            output,
            epochs,
            channels,
            levels,
            kind,
            motion,
            resume,
        },
        &mut std::io::stdout().lock(),
    )
}
