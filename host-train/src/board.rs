//! The firmware under QEMU on the host's traces (`magloc qemu`): the weight
//! file goes into the board's flash slot, the trace is read by the board
//! over semihosting and replayed through its real sensor drivers, and the
//! positions it logs (with their bits) come back in `magloc predict`'s
//! layout. The start is planned exactly as `magloc predict` plans it
//! ([`crate::inference::StartPlan`]), so the two agree bit for bit.

use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};

use crate::dataset::{Dataset, TraceWindows, Window};
use crate::import::OwnedTrace;
use crate::inference::{QuantModel, StartPlan};
use magloc_shared::board::contract::FixLine;

/// Where `memory-qemu.x` puts the weight slots on the QEMU board.
pub use crate::flash::QEMU_BOARD;

/// One trace's run on the board.
#[derive(Debug, Clone)]
pub struct BoardRun {
    /// Positions: (index of the reading that ended the window, counted from
    /// the first reading fed, position).
    pub fixes: Vec<(u32, [f32; 2])>,
    /// The barometer's height at each fix, metres above the walk's start
    /// (`None` without a barometer's pressure).
    pub heights: Vec<Option<f32>>,
    /// The floor at each fix, where the weights name floors.
    pub floors: Vec<Option<i16>>,
    /// Whether each fix's floor has no map (the steps alone).
    pub unmapped: Vec<bool>,
    /// The firmware's summary line.
    pub summary: String,
    /// Warnings and errors the firmware logged.
    pub problems: Vec<String>,
    /// Its memory, health and slot lines.
    pub notes: Vec<String>,
    /// The firmware's exit status (None: killed by the timeout).
    pub exit_code: Option<i32>,
    /// Readings skipped before the first fed.
    pub offset: usize,
    /// What the board measured of time (its `realtime: lost readings`
    /// line), when it got that far.
    pub realtime: Option<Realtime>,
    /// The runs of readings it lost, in order (its `lost FIRST+COUNT` lines):
    /// [`crate::inference::QuantModel::predict_with_gaps`] models them.
    pub gaps: Vec<magloc_shared::board::contract::GapLine>,
}

/// The board's account of time over a run (`app::Pipeline::report`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Realtime {
    /// Readings lost in all.
    pub lost: u32,
    /// Of those, replaced in the sensor before they were read.
    pub replaced: u32,
    /// Of those, dropped because the queue was full.
    pub queue_full: u32,
    /// The most readings the queue held.
    pub queue_peak: u32,
    /// The longest a reading waited in the sensor (ticks of the clock).
    pub longest_wait: u64,
    /// Ticks awake.
    pub awake: u64,
    /// Ticks in all, from the first reading to the last.
    pub total: u64,
    /// The board's clock: ticks a second.
    pub clock_hz: u32,
    /// Instructions of the sampling task in all.
    pub sampling: u64,
}

impl Realtime {
    /// The line `realtime: lost readings: N (replaced before they were read
    /// A, queue full B; ...); queue peak P of C; ...; longest wait in the
    /// sensor W ticks; awake X of Y ticks at H Hz; sampling task S
    /// instructions`, or `None` for another line.
    pub fn parse(line: &str) -> Option<Realtime> {
        let rest = line.strip_prefix("realtime: lost readings: ")?;
        // The number after the first `label` in `rest`.
        let num = |label: &str| -> Option<u64> {
            let t = &rest[rest.find(label)? + label.len()..];
            let j = t.find(|c: char| !c.is_ascii_digit()).unwrap_or(t.len());
            t[..j].parse().ok()
        };
        let awake = &rest[rest.find("awake ")?..];
        let total = awake.split(' ').nth(3)?.parse().ok()?;
        Some(Realtime {
            lost: rest.split(' ').next()?.parse().ok()?,
            replaced: num("replaced before they were read ")?.try_into().ok()?,
            queue_full: num("queue full ")?.try_into().ok()?,
            queue_peak: num("queue peak ")?.try_into().ok()?,
            longest_wait: num("longest wait in the sensor ")?,
            awake: num("awake ")?,
            total,
            clock_hz: num("ticks at ")?.try_into().ok()?,
            sampling: num("sampling task ")?,
        })
    }

    /// Fraction of the time awake.
    pub fn awake_fraction(&self) -> f64 {
        self.awake as f64 / self.total.max(1) as f64
    }

    /// Seconds of the board's time the run covered.
    pub fn seconds(&self) -> f64 {
        self.total as f64 / self.clock_hz.max(1) as f64
    }
}

/// The QEMU board's flash image of both slots: `file` (a signed weight
/// file) in slot A (sequence 1), slot B erased. Loaded at [`QEMU_BOARD`]'s
/// first slot.
///
/// # Errors
/// A weight file larger than a slot.
pub fn slot_image(file: &[u8]) -> Result<Vec<u8>> {
    let mut image = QEMU_BOARD.erased();
    let plan = QEMU_BOARD.plan(&image, file)?;
    QEMU_BOARD.apply_all(&mut image, &plan.steps);
    Ok(image)
}

/// What goes into the QEMU board's slot for `model`: its file as signed,
/// or, unsigned, signed with the development key for release 1 (the
/// firmware built from this checkout trusts that key; one built with a
/// fleet's keys refuses it, and says so).
///
/// # Errors
/// The signer's.
pub fn board_file(model: &QuantModel) -> Result<Vec<u8>> {
    match model.signed {
        Some(_) => Ok(model.file.clone()),
        None => crate::keys::SecretKey::development().sign(&model.bytes, 1),
    }
}

/// A new, empty release store file for a QEMU board run in `dir` (a board
/// that has confirmed no release), and its `store=` argument.
///
/// # Errors
/// The file not writable.
pub fn new_store(dir: &Path) -> Result<(PathBuf, String)> {
    let p = dir.join("release-store.bin");
    std::fs::write(&p, []).with_context(|| format!("writing {}", p.display()))?;
    let arg = magloc_shared::board::contract::store_arg(
        p.to_str()
            .with_context(|| format!("{}: not UTF-8", p.display()))?,
    );
    Ok((p, arg))
}

/// The firmware ELF: `elf` when given, else built from this checkout's
/// `firmware/` (release).
///
/// # Errors
/// The build's.
pub fn firmware_elf(elf: Option<&Path>) -> Result<PathBuf> {
    if let Some(e) = elf {
        return Ok(e.to_path_buf());
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    eprintln!(
        "building the firmware (firmware/, release; a few minutes the first time, seconds after) ..."
    );
    build_firmware(&root, "magloc-firmware", true)
}

/// Builds a firmware binary (`cargo build --bin BIN` in `firmware/`, release
/// when `release`) and returns the ELF's path, as cargo reports it.
///
/// # Errors
/// cargo's output when the build fails.
pub fn build_firmware(repo_root: &Path, bin: &str, release: bool) -> Result<PathBuf> {
    build_firmware_with(repo_root, bin, release, &[])
}

/// [`build_firmware`] with environment variables for the build: a fleet's
/// key list (`MAGLOC_TRUSTED_KEYS`), a target directory of its own.
///
/// # Errors
/// cargo's output when the build fails.
pub fn build_firmware_with(
    repo_root: &Path,
    bin: &str,
    release: bool,
    envs: &[(&str, &std::ffi::OsStr)],
) -> Result<PathBuf> {
    build_firmware_args(repo_root, bin, release, envs, &[])
}

/// The `--config` value every firmware build takes (`tools/test.sh`'s
/// too): the checkout's and cargo's home's paths in the panic locations
/// the binary holds remapped to `/magloc` and `/cargo` (appended to the
/// firmware's own rustflags), so that its code and constants are the same
/// size wherever it is built; the board's flash budget is measured on
/// them.
pub fn firmware_path_remap(repo_root: &Path) -> String {
    let root = std::fs::canonicalize(repo_root).unwrap_or_else(|_| repo_root.to_path_buf());
    let cargo_home = std::env::var_os("CARGO_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cargo")))
        .unwrap_or_default();
    format!(
        "target.thumbv7em-none-eabihf.rustflags=[\"--remap-path-prefix={}=/magloc\", \"--remap-path-prefix={}=/cargo\"]",
        root.display(),
        cargo_home.display()
    )
}

/// [`build_firmware_with`] with more arguments for cargo (`--features
/// nucleo` for the real board's binary).
///
/// # Errors
/// cargo's output when the build fails.
pub fn build_firmware_args(
    repo_root: &Path,
    bin: &str,
    release: bool,
    envs: &[(&str, &std::ffi::OsStr)],
    args: &[&str],
) -> Result<PathBuf> {
    let mut cmd =
        std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()));
    cmd.current_dir(repo_root.join("firmware")).args([
        "build",
        "--bin",
        bin,
        "--message-format=json-render-diagnostics",
    ]);
    if release {
        cmd.arg("--release");
    }
    cmd.args(["--config", &firmware_path_remap(repo_root)]);
    cmd.args(args);
    // The outer cargo's target selection must not leak into the firmware build.
    for var in ["CARGO_BUILD_TARGET", "RUSTFLAGS", "CARGO_ENCODED_RUSTFLAGS"] {
        cmd.env_remove(var);
    }
    for (k, v) in envs {
        cmd.env(k, v);
    }
    // cargo's progress and errors go to our stderr as it builds.
    let out = magloc_qemu::children::output_showing_stderr(&mut cmd)
        .context("running cargo for the firmware")?;
    if !out.status.success() {
        anyhow::bail!("building the firmware failed (cargo's messages above)");
    }
    let stdout = String::from_utf8_lossy(&out.stdout);
    let needle = "\"executable\":\"";
    stdout
        .lines()
        .filter(|l| l.contains("\"reason\":\"compiler-artifact\""))
        .filter_map(|l| {
            let i = l.find(needle)? + needle.len();
            let j = l[i..].find('"')?;
            Some(PathBuf::from(&l[i..i + j]))
        })
        .find(|p| p.file_name().is_some_and(|f| f == bin))
        .with_context(|| format!("cargo reported no executable named {bin}"))
}

/// Runs `trace` on the board with `model`'s weights, and more arguments
/// for the firmware (`clock=HZ`, ...) when given.
///
/// # Errors
/// QEMU missing or failing, the trace not writable to the temporary
/// directory.
pub fn run(
    model: &QuantModel,
    elf: &Path,
    trace: &OwnedTrace,
    plan: StartPlan,
    timeout: Duration,
    firmware_args: &[String],
) -> Result<BoardRun> {
    let dir = tempfile::tempdir().context("creating a temporary directory")?;
    let tpath = dir.path().join("trace.mlt");
    trace.write(&tpath)?;
    let spath = dir.path().join("slot.bin");
    std::fs::write(&spath, slot_image(&board_file(model)?)?)
        .with_context(|| format!("writing {}", spath.display()))?;
    let (_, store) = new_store(dir.path())?;
    let trace_arg = tpath
        .to_str()
        .with_context(|| format!("{}: not UTF-8", tpath.display()))?;
    let qemu = magloc_qemu::Qemu {
        timeout,
        argv: magloc_shared::board::contract::board_argv(
            trace_arg,
            plan.offset,
            if plan.unknown {
                magloc_shared::board::contract::BoardStart::Unknown
            } else {
                plan.start.map_or(
                    magloc_shared::board::contract::BoardStart::Default,
                    magloc_shared::board::contract::BoardStart::At,
                )
            },
            &[],
        )
        .into_iter()
        .chain(
            model
                .start_floor()
                .or(plan.floor)
                .map(magloc_shared::board::contract::floor_arg),
        )
        .chain([store])
        .chain(firmware_args.iter().cloned())
        .collect(),
        extra_args: vec!["-device".into(), QEMU_BOARD.loader_arg(&spath)],
        ..Default::default()
    };
    let out = qemu.run(elf)?;
    let mut run = BoardRun {
        fixes: Vec::new(),
        heights: Vec::new(),
        floors: Vec::new(),
        unmapped: Vec::new(),
        summary: String::new(),
        problems: Vec::new(),
        notes: Vec::new(),
        exit_code: out.exit_code,
        offset: plan.offset,
        realtime: None,
        gaps: Vec::new(),
    };
    for line in &out.lines {
        if let Some(f) = FixLine::parse(&line.message) {
            run.fixes.push((f.reading, f.position));
            run.heights.push(f.height_m);
            run.floors.push(f.floor);
            run.unmapped.push(f.unmapped);
        } else if let Some(r) = Realtime::parse(&line.message) {
            run.realtime = Some(r);
            run.notes.push(line.message.clone());
        } else if let Some(g) = magloc_shared::board::contract::GapLine::parse(&line.message) {
            run.gaps.push(g);
            run.problems.push(line.to_string());
        } else if line.message.starts_with("done:") {
            run.summary = line.message.clone();
        } else if [
            "memory:",
            "health:",
            "pressure:",
            "using slot",
            "pipeline state",
            "signature:",
            "realtime:",
            "magloc-firmware",
            "release",
            // The QEMU runs sign with that key on purpose (board_file).
            "this firmware trusts the development key",
        ]
        .iter()
        .any(|p| line.message.starts_with(p))
        {
            run.notes.push(line.message.clone());
        } else if matches!(line.level.as_deref(), Some("warn" | "error")) {
            run.problems.push(line.to_string());
        }
    }
    if out.timed_out {
        run.problems
            .push(format!("timed out after {} s", timeout.as_secs()));
    }
    Ok(run)
}

/// Runs every trace on the board, with starts planned as `magloc predict`
/// plans them (its seed and noise), printing the board's problems and
/// summaries; returns the positions as [`as_dataset`] does and each run.
///
/// # Errors
/// A trace with no start to plan, QEMU failing to run, or a trace that ran
/// to its end with no position (the board's counters of what it dropped).
pub fn predict(
    model: &QuantModel,
    elf: &Path,
    traces: &[OwnedTrace],
    start: crate::inference::Start,
    timeout: Duration,
) -> Result<(Dataset, Vec<[f32; 2]>, Vec<BoardRun>)> {
    predict_with(model, elf, traces, start, timeout, &[])
}

/// [`predict`] with more arguments for the firmware (`clock=HZ`, ...).
///
/// # Errors
/// As [`predict`].
pub fn predict_with(
    model: &QuantModel,
    elf: &Path,
    traces: &[OwnedTrace],
    start: crate::inference::Start,
    timeout: Duration,
    firmware_args: &[String],
) -> Result<(Dataset, Vec<[f32; 2]>, Vec<BoardRun>)> {
    use crate::inference::{DEFAULT_SEED, DEFAULT_START_NOISE_M};
    let w = model.weights();
    let mut rng = crate::sim::rng::Rng::new(DEFAULT_SEED ^ 0x5eed);
    let mut runs = Vec::new();
    for t in traces {
        let plan = StartPlan::of(t, &w, start, &mut rng, DEFAULT_START_NOISE_M)?;
        eprintln!("{}: running on the board ...", t.recording);
        let r = run(model, elf, t, plan, timeout, firmware_args)?;
        for p in r.notes.iter().chain(&r.problems) {
            eprintln!("  board: {p}");
        }
        eprintln!(
            "  board: {} (exit status {})",
            r.summary,
            r.exit_code.map_or("none, killed".into(), |c| c.to_string())
        );
        if r.fixes.is_empty() && r.exit_code == Some(0) {
            let health = r.notes.iter().find(|n| n.starts_with("health:"));
            anyhow::bail!(
                "{}: no position from the board: {}; {}",
                t.recording,
                r.summary,
                health.map_or("no health line", |h| h.as_str())
            );
        }
        runs.push(r);
    }
    let (ds, pred) = as_dataset(traces, &runs);
    Ok((ds, pred, runs))
}

/// The board's positions as a [`Dataset`] (windows with their times and
/// truth) and predictions, in `magloc predict`'s order.
pub fn as_dataset(traces: &[OwnedTrace], runs: &[BoardRun]) -> (Dataset, Vec<[f32; 2]>) {
    let mut ds = Dataset {
        windows: Vec::new(),
        traces: Vec::new(),
    };
    let mut pred = Vec::new();
    for (ti, (t, r)) in traces.iter().zip(runs).enumerate() {
        let mut tw = TraceWindows {
            name: t.recording.clone(),
            t0: t.t0,
            origin: t.origin,
            windows: Vec::new(),
        };
        for (i, &(index, p)) in r.fixes.iter().enumerate() {
            let end = r.offset + index as usize;
            let Some(s) = t.samples.get(end) else {
                continue;
            };
            tw.windows.push(ds.windows.len());
            ds.windows.push(Window {
                trace: ti,
                end,
                t: t.t0 + s.t as f64,
                target: s.position.unwrap_or([f32::NAN; 2]),
                images: Vec::new(),
                levels: Vec::new(),
                cues: [0.0; magloc_shared::pipeline::motion::CUES],
                height_m: r.heights.get(i).copied().flatten(),
                floor: r.floors.get(i).copied().flatten(),
                true_floor: s.floor,
                unmapped: r.unmapped.get(i).copied().unwrap_or(false),
            });
            pred.push(p);
        }
        ds.traces.push(tw);
    }
    (ds, pred)
}

#[cfg(test)]
mod tests {
    use super::Realtime;

    #[test]
    fn the_boards_realtime_line_parses() {
        // As `firmware/src/app.rs`'s `Pipeline::report` writes it.
        let line = "realtime: lost readings: 3 (replaced before they were read 1, queue full 2; gaps seen by the pipeline 3); queue peak 63 of 63; 14746 sampling ticks (7443 found nothing new); longest wait in the sensor 840789 ticks; awake 261379159 of 12280182280 ticks at 84000000 Hz; sampling task 25345746 instructions";
        let r = Realtime::parse(line).unwrap();
        assert_eq!(
            r,
            Realtime {
                lost: 3,
                replaced: 1,
                queue_full: 2,
                queue_peak: 63,
                longest_wait: 840_789,
                awake: 261_379_159,
                total: 12_280_182_280,
                clock_hz: 84_000_000,
                sampling: 25_345_746,
            }
        );
        assert!((r.seconds() - 146.19).abs() < 0.01);
        assert!(Realtime::parse("realtime: a reading every 1680000 cycles").is_none());
        assert!(Realtime::parse("health: Counters").is_none());
    }
}
