//! Runs magloc firmware under `qemu-system-arm` and decodes what it logs.
//!
//! The firmware logs with defmt over semihosting (`SYS_WRITE` to `:tt`), which
//! QEMU (`target=native`) writes to its own stdout. Everything else QEMU could
//! print is switched off (`-display none -monitor none -serial null`) or goes
//! to stderr, so stdout is the pure defmt stream. It is decoded with defmt's
//! own decoder (`defmt-decoder`) against the ELF's defmt table. A run has a
//! timeout, after which QEMU is killed; the firmware's semihosting exit code
//! becomes QEMU's.

use std::io::Read as _;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use defmt_decoder::{DecodeError, Table};

pub mod children;

/// Why a run could not be made or read.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// QEMU is not installed (or not at the configured path).
    #[error("{binary}: not found; install it (Debian: apt-get install qemu-system-arm)")]
    QemuNotFound {
        /// The QEMU binary that was looked for.
        binary: String,
    },
    /// Starting or waiting for QEMU failed.
    #[error("running {binary}")]
    Spawn {
        /// The QEMU binary.
        binary: String,
        /// The OS error.
        source: std::io::Error,
    },
    /// The firmware ELF could not be read.
    #[error("{path}: cannot read the firmware ELF")]
    Elf {
        /// The ELF file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is not an ELF executable.
    #[error("{path}: not an ELF file (give the firmware as cargo builds it: target/thumbv7em-none-eabihf/release/magloc-firmware)")]
    NotElf {
        /// The file.
        path: PathBuf,
    },
    /// The ELF carries no defmt table (not built with defmt, or stripped).
    #[error("{path}: no defmt table (was it linked with -Tdefmt.x?)")]
    NoDefmtTable {
        /// The ELF file.
        path: PathBuf,
    },
    /// The defmt table could not be parsed (often a defmt version mismatch).
    #[error("{path}: defmt table: {message}")]
    Table {
        /// The ELF file.
        path: PathBuf,
        /// The decoder's message.
        message: String,
    },
    /// The byte stream is not valid defmt for this ELF.
    #[error("defmt stream malformed after {decoded} frames ({remaining} bytes left undecoded)")]
    Malformed {
        /// Frames decoded before the bad one.
        decoded: usize,
        /// Bytes that could not be decoded.
        remaining: usize,
    },
}

/// One decoded defmt frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Line {
    /// `trace`, `debug`, `info`, `warn` or `error`; `None` for `println!`.
    pub level: Option<String>,
    /// The formatted message.
    pub message: String,
}

impl std::fmt::Display for Line {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match &self.level {
            Some(l) => write!(f, "{:<5} {}", l.to_uppercase(), self.message),
            None => f.write_str(&self.message),
        }
    }
}

/// How a run ended.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// Every frame, in order.
    pub lines: Vec<Line>,
    /// QEMU's exit code (the firmware's semihosting exit status); `None` when
    /// it was killed.
    pub exit_code: Option<i32>,
    /// True when the timeout killed QEMU.
    pub timed_out: bool,
    /// What QEMU itself printed on stderr.
    pub qemu_stderr: String,
    /// Wall time of the run.
    pub elapsed: Duration,
}

impl Outcome {
    /// True when the firmware exited by itself with status 0.
    pub fn success(&self) -> bool {
        !self.timed_out && self.exit_code == Some(0)
    }
}

/// How to start QEMU.
#[derive(Debug, Clone)]
pub struct Qemu {
    /// The QEMU binary.
    pub binary: String,
    /// The machine (a Cortex-M4 board QEMU models).
    pub machine: String,
    /// The CPU.
    pub cpu: String,
    /// Kill QEMU after this long.
    pub timeout: Duration,
    /// The firmware's command line (semihosting argv: its program name
    /// first), none when empty.
    pub argv: Vec<String>,
    /// More arguments (for example `-device loader,file=..,addr=..`).
    pub extra_args: Vec<String>,
    /// QEMU's `-icount` option: [`ICOUNT`] unless changed. Time on the
    /// board is instructions: one a nanosecond of virtual time, and a sleep
    /// (WFI) jumps to the next timer event, so that a run is the same
    /// however busy the host is.
    pub icount: Option<String>,
}

/// The board's clock: `-icount shift=0,sleep=off`.
pub const ICOUNT: &str = "shift=0,sleep=off";

impl Default for Qemu {
    fn default() -> Self {
        Qemu {
            binary: "qemu-system-arm".into(),
            machine: "netduinoplus2".into(),
            cpu: "cortex-m4".into(),
            timeout: Duration::from_secs(120),
            argv: Vec::new(),
            extra_args: Vec::new(),
            icount: Some(ICOUNT.into()),
        }
    }
}

impl Qemu {
    /// `-semihosting-config arg=A,arg=B,...` for [`Qemu::argv`] (a comma
    /// inside an argument doubled, as QEMU's option syntax wants).
    fn argv_option(&self) -> Vec<String> {
        if self.argv.is_empty() {
            return Vec::new();
        }
        let args: Vec<String> = self
            .argv
            .iter()
            .map(|a| format!("arg={}", a.replace(',', ",,")))
            .collect();
        vec!["-semihosting-config".into(), args.join(",")]
    }

    /// Boots `elf`, waits for it to exit (or the timeout), and decodes its
    /// defmt output.
    ///
    /// # Errors
    /// [`Error::QemuNotFound`], [`Error::Spawn`], the ELF and table errors of
    /// [`decode`], and [`Error::Malformed`].
    pub fn run(&self, elf: &Path) -> Result<Outcome, Error> {
        let elf_bytes = std::fs::read(elf).map_err(|source| Error::Elf {
            path: elf.to_path_buf(),
            source,
        })?;
        // Parse the table first: a bad ELF is refused before QEMU starts.
        if !elf_bytes.starts_with(b"\x7fELF") {
            return Err(Error::NotElf {
                path: elf.to_path_buf(),
            });
        }
        let table = parse_table(elf, &elf_bytes)?;
        let start = Instant::now();
        let mut child = Command::new(&self.binary)
            .args(["-machine", &self.machine, "-cpu", &self.cpu])
            .args(["-display", "none", "-monitor", "none", "-serial", "null"])
            .args(["-semihosting-config", "enable=on,target=native"])
            .args(self.argv_option())
            .args(self.icount.iter().flat_map(|i| ["-icount", i.as_str()]))
            .args(&self.extra_args)
            .arg("-kernel")
            .arg(elf)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|source| {
                if source.kind() == std::io::ErrorKind::NotFound {
                    Error::QemuNotFound {
                        binary: self.binary.clone(),
                    }
                } else {
                    self.spawn_error(source)
                }
            })?;
        // Drain both pipes while QEMU runs, so a long log cannot block it.
        let stdout = child.stdout.take().map(|mut o| {
            std::thread::spawn(move || {
                let mut buf = Vec::new();
                let _ = o.read_to_end(&mut buf);
                buf
            })
        });
        let stderr = child.stderr.take().map(|mut e| {
            std::thread::spawn(move || {
                let mut buf = String::new();
                let _ = e.read_to_string(&mut buf);
                buf
            })
        });
        // Held while it runs, so that a magloc that is interrupted ends it.
        let held = children::Held::new(child);
        let status = held
            .wait_for(Some(self.timeout.saturating_sub(start.elapsed())))
            .map_err(|e| self.spawn_error(e))?;
        let timed_out = status.is_none();
        let stream = stdout.and_then(|t| t.join().ok()).unwrap_or_default();
        let qemu_stderr = stderr.and_then(|t| t.join().ok()).unwrap_or_default();
        let lines = decode_stream(&table, &stream)?;
        Ok(Outcome {
            lines,
            exit_code: status.and_then(|s| s.code()),
            timed_out,
            qemu_stderr,
            elapsed: start.elapsed(),
        })
    }

    fn spawn_error(&self, source: std::io::Error) -> Error {
        Error::Spawn {
            binary: self.binary.clone(),
            source,
        }
    }
}

fn parse_table(elf: &Path, bytes: &[u8]) -> Result<Table, Error> {
    match Table::parse(bytes) {
        Ok(Some(t)) => Ok(t),
        Ok(None) => Err(Error::NoDefmtTable {
            path: elf.to_path_buf(),
        }),
        Err(e) => Err(Error::Table {
            path: elf.to_path_buf(),
            message: format!("{e:#}"),
        }),
    }
}

/// Decodes a defmt byte stream against the table of `elf` (its bytes).
///
/// # Errors
/// [`Error::NoDefmtTable`], [`Error::Table`], [`Error::Malformed`].
pub fn decode(elf: &Path, elf_bytes: &[u8], stream: &[u8]) -> Result<Vec<Line>, Error> {
    let table = parse_table(elf, elf_bytes)?;
    decode_stream(&table, stream)
}

fn decode_stream(table: &Table, stream: &[u8]) -> Result<Vec<Line>, Error> {
    let mut decoder = table.new_stream_decoder();
    decoder.received(stream);
    let mut lines = Vec::new();
    loop {
        match decoder.decode() {
            Ok(frame) => lines.push(Line {
                level: frame.level().map(|l| l.as_str().to_string()),
                message: frame.display_message().to_string(),
            }),
            // The end of the stream, or of a frame the firmware never finished
            // (a run killed by the timeout): what decoded so far stands.
            Err(DecodeError::UnexpectedEof) => break,
            Err(DecodeError::Malformed) => {
                return Err(Error::Malformed {
                    decoded: lines.len(),
                    remaining: stream.len(),
                })
            }
        }
    }
    Ok(lines)
}
