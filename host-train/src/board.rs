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

/// Where `memory.x` puts the weight slots on the QEMU board.
pub use crate::flash::QEMU_BOARD;

/// One trace's run on the board.
#[derive(Debug, Clone)]
pub struct BoardRun {
    /// Positions: (index of the reading that ended the window, counted from
    /// the first reading fed, position).
    pub fixes: Vec<(u32, [f32; 2])>,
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
}

/// The QEMU board's flash image of both slots: `weights` in slot A
/// (sequence 1), slot B erased. Loaded at [`QEMU_BOARD`]'s first slot.
///
/// # Errors
/// A weight file larger than a slot.
pub fn slot_image(weights: &[u8]) -> Result<Vec<u8>> {
    let mut image = QEMU_BOARD.erased();
    let plan = QEMU_BOARD.plan(&image, weights)?;
    QEMU_BOARD.apply_all(&mut image, &plan.steps);
    Ok(image)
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
    eprintln!("building the firmware (firmware/, release) ...");
    Ok(magloc_qemu::build_firmware(&root, "magloc-firmware", true)?)
}

/// Parses `fix READING X Y bits XXXXXXXX YYYYYYYY [degraded]`.
fn parse_fix(line: &str) -> Option<(u32, [f32; 2])> {
    let rest = line.strip_prefix("fix ")?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    if !(f.len() == 6 || f.len() == 7 && f[6] == "degraded") || f[3] != "bits" {
        return None;
    }
    let bits = |s: &str| u32::from_str_radix(s, 16).ok().map(f32::from_bits);
    Some((f[0].parse().ok()?, [bits(f[4])?, bits(f[5])?]))
}

/// Runs `trace` on the board with `model`'s weights.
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
) -> Result<BoardRun> {
    let dir = tempfile::tempdir().context("creating a temporary directory")?;
    let tpath = dir.path().join("trace.mlt");
    trace.write(&tpath)?;
    let spath = dir.path().join("slot.bin");
    std::fs::write(&spath, slot_image(&model.bytes)?)
        .with_context(|| format!("writing {}", spath.display()))?;
    let mut args = format!("arg=magloc-firmware,arg={}", tpath.display());
    if plan.offset > 0 {
        args.push_str(&format!(",arg=skip={}", plan.offset));
    }
    if let Some(p) = plan.start {
        args.push_str(&format!(
            ",arg=start={:08x}:{:08x}",
            p[0].to_bits(),
            p[1].to_bits()
        ));
    }
    let qemu = magloc_qemu::Qemu {
        timeout,
        extra_args: vec![
            "-semihosting-config".into(),
            args,
            "-device".into(),
            QEMU_BOARD.loader_arg(&spath),
            "-icount".into(),
            "shift=0".into(),
        ],
        ..Default::default()
    };
    let out = qemu.run(elf)?;
    let mut run = BoardRun {
        fixes: Vec::new(),
        summary: String::new(),
        problems: Vec::new(),
        notes: Vec::new(),
        exit_code: out.exit_code,
        offset: plan.offset,
    };
    for line in &out.lines {
        if let Some(f) = parse_fix(&line.message) {
            run.fixes.push(f);
        } else if line.message.starts_with("done:") {
            run.summary = line.message.clone();
        } else if ["memory:", "health:", "using slot", "pipeline state"]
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
    start: Option<[f32; 2]>,
    timeout: Duration,
) -> Result<(Dataset, Vec<[f32; 2]>, Vec<BoardRun>)> {
    use crate::inference::{DEFAULT_SEED, DEFAULT_START_NOISE_M};
    let w = model.weights();
    let mut rng = crate::sim::rng::Rng::new(DEFAULT_SEED ^ 0x5eed);
    let mut runs = Vec::new();
    for t in traces {
        let plan = StartPlan::of(t, &w, start, &mut rng, DEFAULT_START_NOISE_M)?;
        eprintln!("{}: running on the board ...", t.recording);
        let r = run(model, elf, t, plan, timeout)?;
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
        for &(index, p) in &r.fixes {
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
                cues: [0.0; magloc_shared::motion::CUES],
            });
            pred.push(p);
        }
        ds.traces.push(tw);
    }
    (ds, pred)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fix_lines_parse_to_their_bits() {
        let p = parse_fix("fix 349 55.834053 9.173626 bits 425f5612 4112c72c").unwrap();
        assert_eq!(p.0, 349);
        assert_eq!(p.1[0].to_bits(), 0x425f5612);
        assert_eq!(p.1[1].to_bits(), 0x4112c72c);
        assert!(parse_fix("fix 1 2 3").is_none());
        assert!(parse_fix("done: 3 readings").is_none());
    }
}
