//! `magloc baseline`: The yardsticks of ../shared/data/README.md on a config's
//! split, measured by our code: kNN (k = 1) on |m| and on world-frame levels,
//! the mean, and dead reckoning alone (the floor localiser's steps from the
//! same noisy start, no field, no walls).

use super::args::usize_in;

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
    #[arg(long, default_value_t = 32, value_parser = usize_in(1, 100_000))]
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
    let (train_traces, test_traces) = magloc_train::split::load_split(&cfg)?;
    let train = Dataset::build(&train_traces, &spec)?;
    let test = Dataset::build(&test_traces, &spec)?;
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
    // Dead reckoning: steps fitted on the survey with the attitude the
    // board has (Mahony), from the first ground truth plus the configs'
    // start noise, five draws; scored every second where there is truth.
    let mahony = AttitudeSource::Mahony;
    match magloc_train::floor::fit_pdr(&train_traces, mahony) {
        Ok((pdr, _)) => {
            let mut d = Vec::new();
            for seed in 1..=5u64 {
                let mut rng = magloc_train::sim::rng::Rng::new(seed ^ 0x5eed);
                for t in &test_traces {
                    let Some(first) = t.samples.iter().find_map(|s| s.position) else {
                        continue;
                    };
                    let start = rng.around(first, cfg.train.start_noise_m);
                    let every = t.sample_rate_hz.round().max(1.0) as usize;
                    for (i, p) in magloc_train::floor::dead_reckoning(
                        &pdr,
                        t,
                        mahony,
                        magloc_shared::pipeline::attitude::MahonyConfig::default(),
                        start,
                        every,
                    )? {
                        if let Some(g) = t.samples[i].position {
                            d.push(f64::from((p[0] - g[0]).hypot(p[1] - g[1])));
                        }
                    }
                }
            }
            let e = Errors::of_distances(&d);
            println!(
                "| dead reckoning alone (steps, Mahony heading, {} m start noise, 5 draws, every second) | {:.1} m | {:.1} m | {:.1} m | {:.1} m |",
                cfg.train.start_noise_m, e.mean, e.median, e.p75, e.p90
            );
        }
        Err(e) => println!("| dead reckoning alone | - ({e}) | | | |"),
    }
    Ok(())
}
