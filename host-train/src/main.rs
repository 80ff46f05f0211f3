//! `magloc`: the host tool of magloc. Parses the command line, runs the
//! command (`cli/`, one module each), prints the error.

use std::process::ExitCode;

use clap::Parser as _;

mod cli;

fn main() -> ExitCode {
    match cli::run(cli::Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("magloc: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
