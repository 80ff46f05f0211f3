//! `magloc csv`: Export a trace as CSV.

use std::path::PathBuf;

use magloc_train::import::OwnedTrace;

/// The arguments of `magloc csv` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Trace file.
    #[arg(long)]
    pub trace: PathBuf,
    /// CSV file to write.
    #[arg(long)]
    pub output: PathBuf,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args { trace, output } = args;
    OwnedTrace::read(&trace).and_then(|t| t.write_csv(&output))
}
