//! `magloc train`: Train a model from a config (configs/*.toml) and evaluate it
//! on the config's validation recordings in the deployable mode.

/// The arguments of the command (its help is the variant's in [`super::Command`]).
pub use magloc_train::workflow::train::TrainOptions as Args;

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    magloc_train::workflow::train::train(&args, &mut std::io::stdout().lock())
}
