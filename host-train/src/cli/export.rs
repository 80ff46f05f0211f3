//! `magloc export`: Quantize a trained model to int8 (calibrated on its
//! training windows) and write the weight file the board and `magloc predict`
//! run.

/// The arguments of the command (its help is the variant's in [`super::Command`]).
pub use magloc_train::workflow::export::ExportOptions as Args;

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    magloc_train::workflow::export::export(&args, &mut std::io::stdout().lock())
}
