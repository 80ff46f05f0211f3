//! `magloc pathfilter`: Locate a config's validation walks with the path filter
//! (a hidden Markov model over the training walks' places), in the deployable
//! mode.

use super::args::f64_in;

use std::path::PathBuf;

use magloc_train::workflow::evaluate::write_evaluation;

/// The arguments of `magloc pathfilter` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// A training config (its data split, window ends and `[filter]`).
    #[arg(long)]
    pub config: PathBuf,
    /// Override a `[filter]` field, `NAME=VALUE` (TOML syntax), repeatable.
    #[arg(long = "set")]
    pub set: Vec<String>,
    /// Also write predictions.csv, report.json/.md and plots here.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// A trained CNN+GRU (`magloc train --output DIR`) to fuse with the
    /// filter: its prediction weighs the belief, the belief's estimate
    /// is fed back to it.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Standard deviation of the noise added to the true start, metres
    /// (default: the config's train.start_noise_m).
    #[arg(long, value_parser = f64_in(0.0, 1000.0))]
    pub start_noise_m: Option<f64>,
    /// Seed of the start noise's draws (default: the config's
    /// train.seed, or the model's).
    #[arg(long)]
    pub seed: Option<u64>,
    /// No start position: the belief begins uniform over the nodes (the
    /// filter alone, not with --model).
    #[arg(long, conflicts_with = "model")]
    pub no_start: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        config,
        set,
        output,
        model,
        start_noise_m,
        seed,
        no_start,
    } = args;
    run_pathfilter(
        &config,
        &set,
        output.as_deref(),
        model.as_deref(),
        start_noise_m,
        seed,
        no_start,
    )
}

fn run_pathfilter(
    config: &std::path::Path,
    set: &[String],
    output: Option<&std::path::Path>,
    model: Option<&std::path::Path>,
    start_noise_m: Option<f64>,
    seed: Option<u64>,
    no_start: bool,
) -> anyhow::Result<()> {
    use magloc_train::dataset::{Dataset, WindowSpec};
    use magloc_train::eval::Errors;
    let mut cfg = magloc_train::config::Config::read(config)?;
    cfg.filter = magloc_train::pathfilter::with_overrides(&cfg.filter, set)?;
    if let Some(n) = start_noise_m {
        anyhow::ensure!(
            n.is_finite() && n >= 0.0,
            "--start-noise-m {n}: must be 0 or positive"
        );
        cfg.train.start_noise_m = n;
    }
    if let Some(s) = seed {
        cfg.train.seed = s;
    }
    let (train, test) = magloc_train::split::load_split(&cfg)?;
    let started = std::time::Instant::now();
    let map = magloc_train::pathfilter::PathMap::build(&train, cfg.features.attitude, cfg.filter)?;
    let built = started.elapsed().as_secs_f64();
    let (ds, pred, what) = match model {
        None => {
            // Only the window ends are needed: no images.
            cfg.features.channels = 0;
            cfg.features.levels = true;
            let spec = WindowSpec {
                features: cfg.feature_spec()?,
                attitude: cfg.features.attitude,
            };
            let ds = Dataset::build(&test, &spec)?;
            let pred = magloc_train::pathfilter::predict(
                &map,
                &test,
                &ds,
                cfg.train.start_noise_m,
                cfg.train.seed,
                no_start,
            )?;
            let what = if no_start {
                "path filter, no start"
            } else {
                "path filter"
            };
            (ds, pred, what.to_string())
        }
        Some(dir) => {
            use anyhow::Context as _;
            let m = magloc_train::inference::Model::load(dir)?;
            magloc_train::workflow::evaluate::map_of_the_models_building(
                &m.saved, &cfg, "--config", config,
            )?;
            let net = m.gru().with_context(|| dir.display().to_string())?;
            let spec = WindowSpec {
                features: m.saved.features.clone(),
                attitude: m.saved.attitude,
            };
            let ds = Dataset::build(&test, &spec)?;
            let pred = magloc_train::inference::predict_fused(
                &map,
                &test,
                net,
                &m.saved.meta,
                &ds,
                start_noise_m.unwrap_or(m.saved.start_noise_m),
                seed.unwrap_or(m.saved.seed),
                &burn::tensor::Device::default(),
            )?;
            (
                ds,
                pred,
                format!("CNN+GRU ({}) + path filter", dir.display()),
            )
        }
    };
    let truth: Vec<[f32; 2]> = ds.windows.iter().map(|w| w.target).collect();
    let e = Errors::of(&pred, &truth);
    println!(
        "{} {what} ({} nodes, built in {built:.1} s, run in {:.1} s): deployable mean {:.2} m, median {:.2} m, p75 {:.2} m, p90 {:.2} m ({} windows)",
        cfg.name,
        map.len(),
        started.elapsed().as_secs_f64() - built,
        e.mean,
        e.median,
        e.p75,
        e.p90,
        e.n
    );
    if let Some(dir) = output {
        let name = format!("{} {what}", cfg.name);
        write_evaluation(
            &mut std::io::stdout().lock(),
            dir,
            &test,
            &ds,
            &pred,
            &name,
            "deployable".into(),
            None,
        )?;
    }
    Ok(())
}
