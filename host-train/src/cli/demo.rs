//! `magloc demo`: The whole chain end to end: simulate a building and walks
//! (or, with --data, IPIN floor 0), train a CNN+GRU, export it to int8, run the
//! firmware under QEMU on walks it never trained on, and report the board's
//! error with a plot of its paths against the truth.

use std::path::PathBuf;

/// The arguments of `magloc demo` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Dataset root (for example ../shared/data): IPIN floor 0 instead of the simulator.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    pub output: PathBuf,
    /// Training epochs (default: the config's).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// A firmware ELF to run (default: build firmware/ in release).
    #[arg(long)]
    pub elf: Option<PathBuf>,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        data,
        output,
        epochs,
        elf,
    } = args;
    magloc_train::workflow::demo::demo(
        &magloc_train::workflow::demo::DemoOptions {
            data,
            output,
            epochs,
            elf,
        },
        &mut std::io::stdout().lock(),
    )
}
