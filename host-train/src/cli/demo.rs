//! `magloc demo`: The whole chain end to end: simulate a building and walks
//! (or, with --data, IPIN floor 0), train a CNN+GRU, export it to int8, run the
//! firmware under QEMU on walks it never trained on, and report the board's
//! error with a plot of its paths against the truth.

/// The arguments of the command (its help is the variant's in [`super::Command`]).
pub use magloc_train::workflow::demo::DemoOptions as Args;

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    magloc_train::workflow::demo::demo(&args, &mut std::io::stdout().lock())
}
