//! `magloc baseline`: The yardsticks of ../shared/data/README.md on a config's
//! split, measured by our code: kNN (k = 1) on |m| and on world-frame levels,
//! and the mean.

use std::path::PathBuf;

/// The arguments of `magloc baseline` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// A training config (its data split and window length/step are used).
    #[arg(long)]
    pub config: PathBuf,
    /// Attitude for the world frame: mahony (ours) or phone (the recording's own).
    #[arg(long, default_value = "phone")]
    pub attitude: String,
    /// PAA points per level series.
    #[arg(long, default_value_t = 32)]
    pub points: usize,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        config,
        attitude,
        points,
    } = args;
    run_baseline(&config, &attitude, points)
}

fn run_baseline(config: &std::path::Path, attitude: &str, points: usize) -> anyhow::Result<()> {
    use magloc_train::dataset::{AttitudeSource, Dataset, WindowSpec};
    use magloc_train::eval::Errors;
    use magloc_train::knn::{predict, predict_mean, KnnInput};
    let mut cfg = magloc_train::config::Config::read(config)?;
    cfg.features.image_size = points;
    cfg.features.channels = 1;
    cfg.features.attitude = match attitude {
        "phone" => AttitudeSource::Phone,
        "mahony" => AttitudeSource::Mahony,
        other => anyhow::bail!("--attitude {other:?}: expected phone or mahony"),
    };
    let spec = WindowSpec {
        features: cfg.feature_spec()?,
        attitude: cfg.features.attitude,
    };
    let (train, test) = magloc_train::split::load_split(&cfg)?;
    let train = Dataset::build(&train, &spec)?;
    let test = Dataset::build(&test, &spec)?;
    let truth: Vec<[f32; 2]> = test.windows.iter().map(|w| w.target).collect();
    println!(
        "{}: {} training windows, {} test windows ({attitude} attitude)",
        cfg.name,
        train.windows.len(),
        test.windows.len()
    );
    println!("| yardstick | mean | median | p75 | p90 |");
    println!("|---|---:|---:|---:|---:|");
    for (name, pred) in [
        (
            "kNN (k=1) on |m|",
            predict(&train, &test, points, KnnInput::Magnitude),
        ),
        (
            "kNN (k=1) on world-frame levels",
            predict(&train, &test, points, KnnInput::Levels),
        ),
        ("predict the training mean", predict_mean(&train, &test)),
    ] {
        let e = Errors::of(&pred, &truth);
        println!(
            "| {name} | {:.1} m | {:.1} m | {:.1} m | {:.1} m |",
            e.mean, e.median, e.p75, e.p90
        );
    }
    Ok(())
}
