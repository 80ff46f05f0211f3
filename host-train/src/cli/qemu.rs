//! `magloc qemu`: Run the firmware under QEMU (netduinoplus2) with a weight
//! file on traces: the board's own positions, in predict's CSV layout.

use std::path::PathBuf;

use magloc_train::import::Format;

use super::args::parse_xy;

/// The arguments of `magloc qemu` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Weight file (from magloc export).
    #[arg(long)]
    pub weights: PathBuf,
    /// Traces, or raw recordings with --format.
    #[arg(long, num_args = 1.., required = true)]
    pub trace: Vec<PathBuf>,
    /// Raw recording format (ipin, ilc, aalto).
    #[arg(long)]
    pub format: Option<Format>,
    /// Start position X,Y (metres) instead of the first ground truth plus noise.
    #[arg(long, value_parser = parse_xy)]
    pub start: Option<[f32; 2]>,
    /// No start position at all (a path filter's or a floor map's weight
    /// file: the belief begins everywhere).
    #[arg(long, conflicts_with = "start")]
    pub no_start: bool,
    /// CSV to write.
    #[arg(long)]
    pub output: PathBuf,
    /// Run traces from another site than the weight file's (another
    /// source, or an origin kilometres away) instead of refusing them.
    #[arg(long)]
    pub any_site: bool,
    /// A firmware ELF to run (default: build firmware/ in release with
    /// cargo, which takes a few minutes the first time).
    #[arg(long)]
    pub elf: Option<PathBuf>,
    /// Seconds before a run is killed.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub timeout: u64,
    /// The clock (Hz) of the board the QEMU board stands for, one
    /// instruction a cycle: the trace's readings arrive at their recorded
    /// times on it, and one the board is too busy to read is lost
    /// [default: 84000000, the NUCLEO-F401RE's].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1_000_000..=1_000_000_000))]
    pub clock: Option<u32>,
    /// The floor walks start on (a weight file that names its building's
    /// floors; default: its survey's).
    #[arg(long, allow_hyphen_values = true)]
    pub start_floor: Option<i16>,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        weights,
        trace: input,
        format,
        start,
        no_start,
        output,
        elf,
        timeout,
        clock,
        any_site,
        start_floor,
    } = args;
    let start_xy = start;
    let start = magloc_train::inference::Start::of_args(start, no_start);
    let (weights, output, elf) = (weights.as_path(), output.as_path(), elf.as_deref());
    use magloc_train::inference::{write_predictions, QuantModel, Report};
    let mut m = QuantModel::load(weights)?;
    if let Some(f) = start_floor {
        m.set_start_floor(f)?;
    }
    if let Some(why) = m.board_misfit() {
        anyhow::bail!(
            "{}: the board cannot run this file ({why}); nothing run, nothing written",
            weights.display()
        );
    }
    let w = m.weights();
    if elf.is_none() {
        // The firmware is built from this code: a file its self-test
        // refuses would leave the board waiting for weights.
        use anyhow::Context as _;
        magloc_train::quantize::board_takes(&w).with_context(|| {
            format!(
                "{}: {}; nothing run, nothing written",
                weights.display(),
                magloc_train::quantize::BOARD_REFUSES
            )
        })?;
    }
    let frame = m.frame();
    magloc_train::site::check_start(start_xy, &frame)?;
    let traces = super::args::read_for_frame(
        &input,
        format,
        w.sample_rate_hz as f64,
        w.origin,
        &frame,
        any_site,
    )?;
    // What the board would refuse, before it runs (and before any output).
    magloc_train::inference::check_rate(&traces, w.sample_rate_hz as f64, "the weights expect")
        .map_err(|e| anyhow::anyhow!("{e}; nothing written"))?;
    let elf = magloc_train::board::firmware_elf(elf)?;
    let firmware_args: Vec<String> = clock
        .map(magloc_shared::board::contract::clock_arg)
        .into_iter()
        .collect();
    let (ds, pred, runs) = magloc_train::board::predict_with(
        &m,
        &elf,
        &traces,
        start,
        std::time::Duration::from_secs(timeout),
        &firmware_args,
    )?;
    // A run that timed out or failed gives part of a trace: no CSV then.
    if let Some((t, r)) = traces
        .iter()
        .zip(&runs)
        .find(|(_, r)| r.exit_code != Some(0))
    {
        anyhow::bail!(
            "{}: the firmware did not finish the trace ({}; see above); nothing written to {}",
            t.recording,
            r.exit_code
                .map_or(format!("killed after {timeout} s"), |c| format!(
                    "exit status {c}"
                )),
            output.display()
        );
    }
    write_predictions(output, &traces, &ds, &pred)?;
    eprintln!("{} positions -> {}", pred.len(), output.display());
    // Time on the board: every run reports it (a firmware that does not is
    // older than the real-time board).
    let times: Vec<_> = runs.iter().filter_map(|r| r.realtime).collect();
    if times.len() == runs.len() {
        let lost: u32 = times.iter().map(|r| r.lost).sum();
        let (awake, total) = times
            .iter()
            .fold((0u64, 0u64), |(a, t), r| (a + r.awake, t + r.total));
        println!(
            "lost readings: {lost} (of {} traces at {:.0} MHz; awake {:.2}% of the time)",
            runs.len(),
            times[0].clock_hz as f64 / 1e6,
            100.0 * awake as f64 / total.max(1) as f64
        );
    } else {
        println!("lost readings: not reported by this firmware");
    }
    if ds.windows.iter().any(|w| !w.target[0].is_nan()) {
        let r = Report::of(m.weights().name, &ds, &pred);
        println!(
            "board (QEMU): mean error {:.2} m, median {:.2} m over {} positions",
            r.overall.mean, r.overall.median, r.overall.n
        );
        if let Some(f) = r.floors {
            println!("board (QEMU): {}", f.sentence("positions"));
        }
    }
    Ok(())
}
