//! `magloc-qemu run --elf FIRMWARE`: boots magloc firmware in QEMU, prints
//! its defmt log, and exits with the firmware's status (124 on timeout).
//! It is the firmware's `cargo run` runner.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    version,
    about = "Run magloc firmware under qemu-system-arm and decode its defmt output"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Boot an ELF and print what it logs.
    Run {
        /// The firmware ELF (with its defmt table).
        #[arg(long)]
        elf: PathBuf,
        /// Seconds before QEMU is killed.
        #[arg(long, default_value_t = 120)]
        timeout: u64,
        /// QEMU machine.
        #[arg(long, default_value = "netduinoplus2")]
        machine: String,
        /// More QEMU arguments.
        #[arg(last = true)]
        qemu_args: Vec<String>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Cmd::Run {
            elf,
            timeout,
            machine,
            qemu_args,
        } => {
            let qemu = magloc_qemu::Qemu {
                machine,
                timeout: Duration::from_secs(timeout),
                extra_args: qemu_args,
                ..Default::default()
            };
            match qemu.run(&elf) {
                Ok(outcome) => {
                    for line in &outcome.lines {
                        println!("{line}");
                    }
                    if !outcome.qemu_stderr.trim().is_empty() {
                        eprintln!("qemu: {}", outcome.qemu_stderr.trim());
                    }
                    if outcome.timed_out {
                        eprintln!("magloc-qemu: timed out after {timeout} s");
                        return ExitCode::from(124);
                    }
                    let code = outcome.exit_code.unwrap_or(1);
                    eprintln!(
                        "magloc-qemu: firmware exited with status {code} after {:.1} s",
                        outcome.elapsed.as_secs_f64()
                    );
                    ExitCode::from(u8::try_from(code).unwrap_or(1))
                }
                Err(e) => {
                    eprintln!("magloc-qemu: {e}");
                    ExitCode::from(2)
                }
            }
        }
    }
}
