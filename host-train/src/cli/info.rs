//! `magloc info`: Print a trace's header and a summary of its samples.

use std::path::PathBuf;

use magloc_train::import::OwnedTrace;

/// The arguments of `magloc info` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Trace files.
    #[arg(required = true)]
    pub traces: Vec<PathBuf>,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args { traces } = args;
    traces.iter().try_for_each(|t| {
        let tr = OwnedTrace::read(t)?;
        println!("{}", magloc_train::report::trace_summary(&tr));
        Ok(())
    })
}
