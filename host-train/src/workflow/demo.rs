//! `magloc demo`: simulate -> train -> export -> host int8 -> the board
//! under QEMU -> the comparison.

use std::io::Write;
use std::path::PathBuf;

use anyhow::Context as _;

use crate::inference::{write_predictions, QuantModel, Report};

/// What the demo runs on (`magloc demo`'s arguments).
#[derive(Debug, Clone, clap::Args)]
pub struct DemoOptions {
    /// Dataset root (for example ../shared/data): IPIN floor 0 instead of the simulator.
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Output directory.
    #[arg(long, default_value = "out/demo")]
    pub output: PathBuf,
    /// Training epochs (default: the config's).
    #[arg(long, value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..=10_000))]
    pub epochs: Option<usize>,
    /// A firmware ELF to run (default: build firmware/ in release).
    #[arg(long)]
    pub elf: Option<PathBuf>,
}

/// The whole chain end to end: simulate (or read IPIN floor 0 under
/// `opts.data`), train, export with the path filter, run the int8 pipeline on
/// the host and the firmware under QEMU on the validation walks, compare
/// them bit for bit and write the summary to `summary`.
///
/// # Errors
/// Any step's; a board step that cannot run (no thumb target, no QEMU) is
/// reported in the summary instead.
pub fn demo(opts: &DemoOptions, summary: &mut dyn Write) -> anyhow::Result<()> {
    let (data, output, epochs, elf) = (
        opts.data.as_deref(),
        opts.output.as_path(),
        opts.epochs,
        opts.elf.as_deref(),
    );
    let start = std::time::Instant::now();
    let step = |k: usize, what: &str| {
        eprintln!(
            "\n== [{k}/5] {what} ({:.0} s so far)",
            start.elapsed().as_secs_f64()
        )
    };
    std::fs::create_dir_all(output).with_context(|| format!("creating {}", output.display()))?;
    // The configs are built in, so that the demo runs from anywhere.
    let (text, mut cfg_name) = match data {
        Some(_) => (
            include_str!("../../../configs/ipin-floor0.toml"),
            "ipin-floor0",
        ),
        None => (include_str!("../../../configs/sim.toml"), "sim"),
    };
    let mut text = text.to_string();
    if let Some(d) = data {
        let root = std::fs::canonicalize(d).with_context(|| format!("--data {}", d.display()))?;
        text = text.replace(
            "[data]\n",
            &format!("[data]\nroot = {:?}\n", root.display().to_string()),
        );
    }
    let cfg_path = output.join(format!("{cfg_name}.toml"));
    std::fs::write(&cfg_path, &text).with_context(|| format!("writing {}", cfg_path.display()))?;
    let cfg = crate::config::Config::read(&cfg_path)?;
    cfg_name = if data.is_some() {
        "IPIN floor 0"
    } else {
        "the simulator"
    };
    step(1, &format!("data: {cfg_name}"));
    let building = if data.is_none() {
        Some(super::simulate::simulate(
            &crate::sim::Config {
                seed: cfg.data.seed.unwrap_or(1),
                ..Default::default()
            },
            &output.join("sim"),
            true,
        )?)
    } else {
        None
    };
    let (_, test) = crate::split::load_split(&cfg)?;
    eprintln!(
        "validation: {} (never trained on)",
        test.iter()
            .map(|t| t.recording.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );
    step(2, "training the CNN+GRU (burn, f32)");
    let model_dir = output.join("model");
    super::train::train(
        &super::train::TrainOptions {
            config: cfg_path.clone(),
            output: model_dir.clone(),
            epochs,
            channels: None,
            levels: None,
            kind: None,
            motion: None,
            carry: None,
            restart: None,
            resume: false,
        },
        summary,
    )?;
    step(
        3,
        "exporting to int8 (post-training quantization), with the path filter's map",
    );
    let weights = output.join("model.mlw");
    super::export::export(
        &super::export::ExportOptions {
            model: Some(model_dir.clone()),
            config: Some(cfg_path.clone()),
            windows: 2000,
            output: weights.clone(),
            path_filter: true,
            localiser: None,
            sign: None,
            release: None,
            force: false,
        },
        summary,
    )?;
    step(
        4,
        "int8 CNN+GRU + path filter on the host (magloc-shared, as the board runs it)",
    );
    let q = QuantModel::load(&weights)?;
    let (hds, hpred) = q.predict(
        &test,
        crate::inference::Start::Noisy,
        crate::inference::DEFAULT_START_NOISE_M,
        crate::inference::DEFAULT_SEED,
    )?;
    let host = Report::of(&cfg.name, &hds, &hpred);
    eprintln!(
        "host int8: mean {:.2} m, median {:.2} m over {} positions",
        host.overall.mean, host.overall.median, host.overall.n
    );
    step(
        5,
        "the firmware under QEMU (netduinoplus2), sensors replayed from the walks",
    );
    // The board needs the thumb target and qemu-system-arm; without them
    // the demo says so and stops after the host's int8 result.
    let board_run = crate::board::firmware_elf(elf).and_then(|elf| {
        crate::board::predict(
            &q,
            &elf,
            &test,
            crate::inference::Start::Noisy,
            std::time::Duration::from_secs(600),
        )
    });
    let (bds, bpred, runs) = match board_run {
        Ok(r) => r,
        Err(e) => {
            write_predictions(&output.join("host.csv"), &test, &hds, &hpred)?;
            writeln!(
                summary,
                "\nmagloc demo on {cfg_name}: host int8 mean error {:.2} m over {} positions; \
                 the board step did not run: {e:#}\n(it needs `rustup target add thumbv7em-none-eabihf` \
                 and `apt-get install qemu-system-arm`)",
                host.overall.mean, host.overall.n
            )?;
            return Ok(());
        }
    };
    anyhow::ensure!(
        runs.iter().all(|r| r.exit_code == Some(0)),
        "the firmware did not finish every walk cleanly (see above)"
    );
    write_predictions(&output.join("board.csv"), &test, &bds, &bpred)?;
    let board = Report::of(&cfg.name, &bds, &bpred);
    let bits = |v: &[[f32; 2]]| -> Vec<[u32; 2]> {
        v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
    };
    let same = bits(&bpred) == bits(&hpred);
    let png = output.join("board-paths.png");
    // The simulator's corridors; IPIN gives no floor plan.
    let backdrop = building.as_ref().map_or(
        crate::plot::Backdrop::Blank,
        crate::plot::Backdrop::Building,
    );
    crate::plot::predicted_paths(&bds, &bpred, backdrop, &png)?;
    write_predictions(&output.join("host.csv"), &test, &hds, &hpred)?;
    writeln!(
        summary,
        "\nmagloc demo on {cfg_name}: the board (QEMU) places the walker with a mean error of {:.2} m (median {:.2} m, p90 {:.2} m) over {} positions; host int8 {}; paths -> {}; {:.0} s in all",
        board.overall.mean,
        board.overall.median,
        board.overall.p90,
        board.overall.n,
        if same { "gives the same positions bit for bit" } else { "DIFFERS from the board" },
        png.display(),
        start.elapsed().as_secs_f64()
    )?;
    Ok(())
}
