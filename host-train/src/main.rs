//! `magloc`: the host tool of magloc. Parses the command line, runs the
//! command (`cli/`, one module each), prints the error.

use std::process::ExitCode;

use clap::Parser as _;

mod cli;

fn main() -> ExitCode {
    // Interrupted, magloc ends the firmware build or the QEMU run it
    // started, rather than leave it running.
    if let Err(e) = ctrlc::set_handler(|| {
        magloc_qemu::children::end_all();
        eprintln!("magloc: interrupted");
        std::process::exit(130);
    }) {
        eprintln!("magloc: warning: no signal handler ({e}): an interrupted run may leave a child process");
    }
    match cli::run(cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("magloc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
