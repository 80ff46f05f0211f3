//! `magloc eval`: Evaluate a model on traces with ground truth: report.json,
//! report.md, predictions.csv, cdf.png, paths.png.

use std::path::PathBuf;

use magloc_train::workflow::evaluate::{predict_maybe_fused, write_evaluation};

use super::args::{Fusion, Recordings};

/// The arguments of `magloc eval` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Model directory, or a weight file.
    #[arg(long)]
    pub model: PathBuf,
    #[command(flatten)]
    pub recordings: Recordings,
    /// Output directory.
    #[arg(long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub fusion: Fusion,
    /// Seed of the start noise's draws, for a weight file (default 1;
    /// several seeds give several noisy starts).
    #[arg(long, conflicts_with = "map")]
    pub seed: Option<u64>,
    /// No start position at all (a path filter's or a floor map's weight
    /// file: the belief begins everywhere).
    #[arg(long)]
    pub no_start: bool,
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
    let (mut m, traces) = args.recordings.read_for(&args.model)?;
    super::args::set_start_floor(&mut m, args.start_floor)?;
    let without: Vec<String> = traces
        .iter()
        .enumerate()
        .filter(|(_, t)| !t.has_position)
        .map(|(k, t)| args.recordings.name_of(k, t))
        .collect();
    anyhow::ensure!(
        without.is_empty(),
        "eval needs traces with ground truth, and {} has none (magloc predict locates a walk without it); nothing written",
        without.join(", ")
    );
    let (ds, pred, mode) = predict_maybe_fused(
        &m,
        &traces,
        magloc_train::inference::Start::of_args(None, args.no_start),
        args.fusion.map.as_deref(),
        args.seed,
    )?;
    let weights = match &m {
        magloc_train::inference::AnyModel::Int8(q) => Some(q.weights()),
        magloc_train::inference::AnyModel::Float(_) => None,
    };
    let floor = weights.as_ref().and_then(|w| w.floor_map);
    write_evaluation(
        &mut std::io::stdout().lock(),
        &args.output,
        &traces,
        &ds,
        &pred,
        &m.name(),
        mode,
        floor.as_ref(),
    )?;
    // The longest walk shows the most.
    let longest = traces.iter().max_by_key(|t| t.samples.len());
    if let (Some(f), magloc_train::inference::AnyModel::Int8(q), Some(t)) =
        (floor.as_ref(), &m, longest)
    {
        let start = magloc_train::inference::Start::of_args(None, args.no_start);
        let moments = magloc_train::workflow::evaluate::floor_moments(q, t, start)?;
        let png = args.output.join("hypotheses.png");
        magloc_train::plot::hypotheses(&t.recording, &moments, f, &png)?;
        println!(
            "the particles at {} moments of {} -> {}",
            moments.len(),
            t.recording,
            png.display()
        );
    }
    if args.no_start {
        // How far each walk went before the estimate found it for good.
        for tw in &ds.traces {
            let truth: Vec<[f32; 2]> = tw.windows.iter().map(|&i| ds.windows[i].target).collect();
            let p: Vec<[f32; 2]> = tw.windows.iter().map(|&i| pred[i]).collect();
            match magloc_train::eval::metres_to_converge(&truth, &p, 2.0) {
                Some(m) => println!("{}: within 2 m for good after {m:.1} m walked", tw.name),
                None => println!("{}: not within 2 m at the walk's end", tw.name),
            }
        }
    }
    Ok(())
}
