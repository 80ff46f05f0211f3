//! `magloc budget`: whether a weight file fits a board, before it is
//! flashed: flash (code, read-only data, the weight slot), RAM (statics,
//! the peak stack, the pipeline's state), instructions per update and per
//! stage, the signature check at boot, and the time the core is awake, each
//! against its budget. Sizes come from the firmware ELF; RAM peaks and
//! instructions from a run of the QEMU board on a recording (`-icount`:
//! exact), the same application code the NUCLEO runs.

use std::path::PathBuf;

use anyhow::{bail, Context as _};
use magloc_train::import::Format;

use super::args::parse_xy;

/// Which board's budgets.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Board {
    /// The QEMU board (netduinoplus2, STM32F405 at 168 MHz, 128 KiB RAM).
    Qemu,
    /// NUCLEO-F401RE (STM32F401RE at 84 MHz, 96 KiB RAM).
    Nucleo,
}

/// The arguments of `magloc budget`.
#[derive(clap::Args)]
pub struct Args {
    /// Weight file (signed or not: the QEMU run signs it with the
    /// development key, as `magloc qemu` does).
    #[arg(long)]
    pub weights: PathBuf,
    /// A recording to run the board on (a trace, or a raw recording with
    /// --format), at the weights' rate.
    #[arg(long)]
    pub trace: PathBuf,
    /// Raw recording format (ipin, ilc, aalto).
    #[arg(long)]
    pub format: Option<Format>,
    /// Start position X,Y (metres) instead of the first ground truth plus noise.
    #[arg(long, value_parser = parse_xy, conflicts_with = "no_start")]
    pub start: Option<[f32; 2]>,
    /// No start position at all (a building's floor maps: the belief
    /// spans its floors).
    #[arg(long)]
    pub no_start: bool,
    /// The board whose budgets are shown.
    #[arg(long, value_enum, default_value = "qemu")]
    pub board: Board,
    /// Seconds before the QEMU run is killed.
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub timeout: u64,
    /// The microcontroller's supply current in Run mode at the board's
    /// clock, mA (from its datasheet): with --sleep-ma, the table adds the
    /// mean current and the charge an hour of use takes.
    #[arg(long, requires = "sleep_ma", value_parser = super::args::f64_in(0.0, 1000.0))]
    pub run_ma: Option<f64>,
    /// Its supply current in Sleep mode (WFI) at that clock, mA.
    #[arg(long, requires = "run_ma", value_parser = super::args::f64_in(0.0, 1000.0))]
    pub sleep_ma: Option<f64>,
}

/// A board's limits.
struct Limits {
    name: &'static str,
    binary: &'static str,
    features: &'static [&'static str],
    clock_hz: f64,
    /// The linker's room for code, read-only data and initialised data
    /// (the NUCLEO's from `_stext`: its vector table, counted in the
    /// measure too, is in a sector of its own, so the verdict is
    /// conservative by its few hundred bytes).
    code_region: u64,
    ram: u64,
}

const QEMU: Limits = Limits {
    name: "QEMU board (netduinoplus2)",
    binary: "magloc-firmware",
    features: &[],
    clock_hz: 168e6,
    code_region: 640 * 1024,
    ram: 128 * 1024,
};

const NUCLEO: Limits = Limits {
    name: "NUCLEO-F401RE",
    binary: "nucleo",
    features: &["--features", "nucleo"],
    clock_hz: 84e6,
    code_region: 224 * 1024,
    ram: 96 * 1024,
};

/// Instructions per update the issue sets for the default pipeline.
const UPDATE_BUDGET: u64 = 1_500_000;

/// The first number after `key` in `line`.
fn number_after(line: &str, key: &str) -> Option<u64> {
    let rest = &line[line.find(key)? + key.len()..];
    let digits: String = rest
        .trim_start()
        .chars()
        .take_while(|c| c.is_ascii_digit())
        .collect();
    digits.parse().ok()
}

/// Runs the command.
///
/// # Errors
/// The weight file's, the recording's, the firmware build's and the QEMU
/// run's; a run that does not finish cleanly.
pub fn run(args: Args) -> anyhow::Result<()> {
    use magloc_train::inference::{read_inputs, QuantModel, Start};
    let limits = match args.board {
        Board::Qemu => QEMU,
        Board::Nucleo => NUCLEO,
    };
    let q = QuantModel::load(&args.weights)?;
    let w = q.weights();
    magloc_train::quantize::board_takes(&w).with_context(|| {
        format!(
            "{}: {}",
            args.weights.display(),
            magloc_train::quantize::BOARD_REFUSES
        )
    })?;
    let traces = read_inputs(
        std::slice::from_ref(&args.trace),
        args.format,
        w.sample_rate_hz as f64,
        w.origin,
    )?;
    magloc_train::inference::check_rate(&traces, w.sample_rate_hz as f64, "the weights expect")?;
    let t = &traces[0];
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    eprintln!("building the firmware for the {} ...", limits.name);
    let elf_path =
        magloc_train::board::build_firmware_args(&root, limits.binary, true, &[], limits.features)?;
    let elf =
        std::fs::read(&elf_path).with_context(|| format!("reading {}", elf_path.display()))?;
    let sections = sizes(&elf).with_context(|| format!("{}", elf_path.display()))?;
    // The run is on the QEMU board's binary, whichever board is shown.
    let qemu_elf = if args.board == Board::Qemu {
        elf_path.clone()
    } else {
        magloc_train::board::build_firmware(&root, QEMU.binary, true)?
    };
    let start = match (args.start, args.no_start) {
        (_, true) => Start::Unknown,
        (Some(p), false) => Start::At(p),
        (None, false) => Start::Noisy,
    };
    // The QEMU board stands for this board's clock: readings arrive at
    // their recorded times on it.
    let (_, _, runs) = magloc_train::board::predict_with(
        &q,
        &qemu_elf,
        &traces,
        start,
        std::time::Duration::from_secs(args.timeout),
        &[magloc_shared::board::contract::clock_arg(
            limits.clock_hz as u32,
        )],
    )?;
    let r = &runs[0];
    if r.exit_code != Some(0) {
        bail!(
            "{}: the board did not finish the recording ({:?})",
            t.recording,
            r.exit_code
        );
    }
    let note = |p: &str| r.notes.iter().find(|n| n.starts_with(p)).cloned();
    let memory = note("memory:").context("the board printed no memory line")?;
    let state = note("pipeline state").context("the board printed no pipeline state")?;
    let sig = note("signature:");
    let s = &r.summary;
    let get = |line: &str, key: &str| {
        number_after(line, key).with_context(|| format!("no {key:?} in {line:?}"))
    };
    let peak = get(&memory, "peak stack")?;
    let state_bytes = get(&state, "):")?;
    let (mean, max) = (get(s, "mean")?, get(s, "max")?);
    let stages = [
        ("transforms", get(s, "(transforms")?),
        ("CNN", get(s, "CNN")?),
        ("head (network)", get(s, "head")?),
        (
            "the localiser: path, place or floor (with its work between updates)",
            get(s, "path filter")?,
        ),
    ];
    let between = get(s, "two updates")?;
    let signature = sig.as_deref().and_then(|l| number_after(l, "verified in"));
    let file = magloc_train::board::board_file(&q)?;
    let slot_room = (magloc_shared::format::slots::QEMU_BOARD.len as usize
        - magloc_shared::format::slots::BODY_OFFSET) as u64;
    let time = r.realtime.context(
        "the board printed no realtime line (a firmware older than the real-time board)",
    )?;
    let awake = time.awake_fraction();
    let per_s = time.awake as f64 / time.seconds().max(1e-9);

    let verdict = |ok: bool| if ok { "met" } else { "**missed**" };
    let kib = |b: u64| format!("{:.1} KiB ({b} B)", b as f64 / 1024.0);
    println!(
        "{}: {} on the {} ({} of {}; instructions from the QEMU board, -icount)\n",
        args.weights.display(),
        w.name,
        limits.name,
        r.summary
            .split(',')
            .next()
            .unwrap_or("")
            .trim_start_matches("done: "),
        t.recording
    );
    println!("| budget | limit | measured | |");
    println!("|---|---:|---:|---|");
    let flash = sections.code + sections.rodata + sections.data;
    println!(
        "| weight file (signed) in a slot | {} | {} | {} |",
        kib(slot_room),
        kib(file.len() as u64),
        verdict(file.len() as u64 <= slot_room)
    );
    if let Some(floors) = floor_sizes(&w, file.len()) {
        let largest = floors.iter().map(|(_, b)| *b).max().unwrap_or(1).max(1);
        let room = slot_room.saturating_sub(file.len() as u64) as usize;
        println!(
            "| - the building's floors | | {}: {} more floors the size of the largest would fit the slot | |",
            floors
                .iter()
                .map(|(f, b)| match f {
                    Some(f) => format!("floor {f} {b} B"),
                    None => format!("{b} B"),
                })
                .collect::<Vec<_>>()
                .join(", "),
            room / largest
        );
    }
    println!(
        "| code + read-only data + initialised data | {} | {} (code {}, rodata {}) | {} |",
        kib(limits.code_region),
        kib(flash),
        sections.code,
        sections.rodata,
        verdict(flash <= limits.code_region)
    );
    let ram = sections.data + sections.bss + peak;
    println!(
        "| static RAM + peak stack (boot included; the pipeline state inside it) | {} | {} (statics {} B, stack {} B, pipeline state {} B) | {} |",
        kib(limits.ram),
        kib(ram),
        sections.data + sections.bss,
        peak,
        state_bytes,
        verdict(ram <= limits.ram)
    );
    println!(
        "| instructions per update | {} | mean {}, max {} | {} |",
        UPDATE_BUDGET,
        mean,
        max,
        verdict(max <= UPDATE_BUDGET)
    );
    for (name, n) in stages {
        println!("| - {name} | | {n} | |");
    }
    println!("| instructions over the readings between two updates | | {between} | |");
    if let Some(n) = signature {
        println!(
            "| signature check at boot | | {n} ({:.0} ms at {:.0} MHz) | |",
            n as f64 / limits.clock_hz * 1e3,
            limits.clock_hz / 1e6
        );
    }
    println!(
        "| readings lost (replaced unread, or the queue of {} full) | 0 | {} ({} replaced, {} queue full; queue peak {}) | {} |",
        63,
        time.lost,
        time.replaced,
        time.queue_full,
        time.queue_peak,
        verdict(time.lost == 0)
    );
    println!(
        "| longest a reading waited in the sensor | one reading period ({:.1} ms) | {:.2} ms | {} |",
        1e3 / w.sample_rate_hz as f64,
        time.longest_wait as f64 / limits.clock_hz * 1e3,
        verdict((time.longest_wait as f64 / limits.clock_hz) < 1.0 / w.sample_rate_hz as f64)
    );
    println!(
        "| awake (measured: time out of WFI, sampling task included) | 100% | {:.2} M cycles a second of readings, {:.2}% at {:.0} MHz | {} |",
        per_s / 1e6,
        100.0 * awake,
        limits.clock_hz / 1e6,
        verdict(awake < 1.0)
    );
    println!(
        "| - of which the sampling task | | {:.2} M instructions a second | |",
        time.sampling as f64 / time.seconds().max(1e-9) / 1e6
    );
    if let (Some(run_ma), Some(sleep_ma)) = (args.run_ma, args.sleep_ma) {
        let ma = awake * run_ma + (1.0 - awake) * sleep_ma;
        println!(
            "| mean current of the microcontroller ({run_ma} mA run, {sleep_ma} mA sleep, as given) | | {ma:.2} mA, {ma:.2} mAh an hour of use | |"
        );
    }
    if args.board == Board::Nucleo {
        println!(
            "\nRAM peaks, instructions and time are the QEMU board's (the same application code, at the NUCLEO's clock, one instruction a cycle); code and data sizes are the NUCLEO binary's. On the NUCLEO the sampling task also waits on the I2C bus (400 kHz), which the QEMU board's replayer does not."
        );
    }
    Ok(())
}

/// The building's floors in `w` (a file of `len` bytes unsigned), each
/// with the bytes its map takes: the file's own floor the file less its
/// storeys, each storey its own file; None for a file that names no
/// building's floors.
fn floor_sizes(
    w: &magloc_shared::format::weights::Weights<'_>,
    len: usize,
) -> Option<Vec<(Option<i16>, usize)>> {
    w.floors?;
    let own = w.site.and_then(|s| s.floor);
    let mut out = Vec::new();
    let mut others = 0;
    // (The file was checked when it was loaded: every length holds.)
    for bytes in w.storeys.iter().flat_map(|s| s.raw()).flatten() {
        let floor = magloc_shared::format::weights::Weights::from_bytes(bytes)
            .ok()
            .and_then(|f| f.site.and_then(|s| s.floor));
        out.push((floor, bytes.len()));
        others += 4 + bytes.len();
    }
    out.insert(0, (own, len.saturating_sub(others)));
    Some(out)
}

/// Section sizes of an ELF, bytes.
struct Sections {
    code: u64,
    rodata: u64,
    data: u64,
    bss: u64,
}

fn sizes(elf: &[u8]) -> anyhow::Result<Sections> {
    use object::{Object, ObjectSection, SectionKind};
    let file = object::File::parse(elf).map_err(|e| anyhow::anyhow!("not an ELF: {e}"))?;
    let mut s = Sections {
        code: 0,
        rodata: 0,
        data: 0,
        bss: 0,
    };
    for sec in file.sections() {
        let name = sec.name().unwrap_or("");
        // Not loaded (debug info), or defmt's table (host-only strings).
        if sec.address() == 0 || name.starts_with(".defmt") {
            continue;
        }
        match (name, sec.kind()) {
            (".vector_table", _) | (_, SectionKind::Text) => s.code += sec.size(),
            (_, SectionKind::ReadOnlyData | SectionKind::ReadOnlyString) => s.rodata += sec.size(),
            (_, SectionKind::Data) => s.data += sec.size(),
            (_, SectionKind::UninitializedData) => s.bss += sec.size(),
            _ => {}
        }
    }
    Ok(s)
}
