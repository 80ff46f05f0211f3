//! `magloc localise`: Locate a config's validation walks with the floor
//! localiser (steps, walls and the field's map, a particle filter), in the
//! deployable mode, with dead reckoning alone beside it.

use super::args::{f32_in, f64_in};

use std::path::PathBuf;

use anyhow::Result;
use magloc_train::eval::Errors;
use magloc_train::floor::{self, Floor};

/// The arguments of `magloc localise` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// A config (its data split, attitude and `[floor]`).
    #[arg(long)]
    pub config: PathBuf,
    /// No start position: the particles begin uniform over the walkable area.
    #[arg(long)]
    pub no_start: bool,
    /// Start draws (seeds 1..=N), each a new draw of the start's noise and
    /// of the filter's.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub seeds: u32,
    /// Standard deviation of the noise added to the first ground truth,
    /// metres (default: the config's train.start_noise_m).
    #[arg(long, value_parser = f64_in(0.0, 1000.0))]
    pub start_noise_m: Option<f64>,
    /// Override a `[floor]` or `[floor.filter]` field, `NAME=VALUE` (TOML
    /// syntax, `filter.NAME` for the filter's), repeatable.
    #[arg(long = "set")]
    pub set: Vec<String>,
    /// A trained CNN+GRU (`magloc train --output DIR`) as the filter's
    /// observation: at every window its position weighs the particles, the
    /// filter's estimate is fed back to it; reported beside the filter
    /// alone on the same windows and starts.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Standard deviation of the network's position as an observation, metres.
    #[arg(long, default_value_t = 6.0, value_parser = f32_in(0.01, 1000.0))]
    pub fix_sigma_m: f32,
    /// Write the first seed's positions here as CSV
    /// (`trace,t,x,y,dr_x,dr_y,true_x,true_y`).
    #[arg(long)]
    pub csv: Option<PathBuf>,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> Result<()> {
    let mut cfg = magloc_train::config::Config::read(&args.config)?;
    cfg.floor = magloc_train::config::floor_with_overrides(&cfg.floor, &args.set)?;
    let noise = args.start_noise_m.unwrap_or(cfg.train.start_noise_m);
    anyhow::ensure!(
        noise.is_finite() && noise >= 0.0,
        "--start-noise-m {noise}: must be 0 or positive"
    );
    anyhow::ensure!(args.seeds >= 1, "--seeds 0: at least one draw");
    let (train, test) = magloc_train::split::load_split(&cfg)?;
    let started = std::time::Instant::now();
    let plan = cfg.floor_plan_dir();
    let fl = Floor::build(&train, cfg.features.attitude, &cfg.floor, plan.as_deref())?;
    println!(
        "{}: floor map in {:.1} s, {} bytes: {}",
        cfg.name,
        started.elapsed().as_secs_f64(),
        fl.stored_bytes(),
        fl.summary
    );
    let (fit, prior, known, steps) = floor::map_fit(&fl, &test, cfg.features.attitude)?;
    println!(
        "  the map at the test walks' true places: {known} of {steps} steps where it knows the field; RMS |m_h| {:.2} (prior {:.2}), m_z {:.2} (prior {:.2})",
        fit[0], prior[0], fit[1], prior[1]
    );
    if let Some(dir) = &args.model {
        use anyhow::Context as _;
        let m = magloc_train::inference::Model::load(dir)?;
        let net = m.gru().with_context(|| dir.display().to_string())?;
        let spec = magloc_train::dataset::WindowSpec {
            features: m.saved.features.clone(),
            attitude: m.saved.attitude,
        };
        let ds = magloc_train::dataset::Dataset::build(&test, &spec)?.from_first_truth();
        let truth: Vec<[f32; 2]> = ds.windows.iter().map(|w| w.target).collect();
        let (mut with, mut without) = (Vec::new(), Vec::new());
        for seed in 1..=u64::from(args.seeds) {
            for (sigma, out) in [(Some(args.fix_sigma_m), &mut with), (None, &mut without)] {
                let p = magloc_train::inference::predict_floor_fused(
                    &fl,
                    &test,
                    net,
                    &m.saved.meta,
                    &ds,
                    cfg.features.attitude,
                    noise,
                    seed,
                    sigma,
                )?;
                out.extend(
                    p.iter()
                        .zip(&truth)
                        .filter(|(_, t)| !t[0].is_nan())
                        .map(|(p, t)| f64::from((p[0] - t[0]).hypot(p[1] - t[1]))),
                );
            }
        }
        for (what, d) in [
            (
                format!(
                    "with the CNN+GRU ({}) as its observation ({} m)",
                    dir.display(),
                    args.fix_sigma_m
                ),
                &with,
            ),
            (
                "alone, on the same windows and starts".to_string(),
                &without,
            ),
        ] {
            let e = Errors::of_distances(d);
            println!(
                "{} floor localiser {what} ({} seeds): mean {:.2} m, median {:.2} m, p75 {:.2} m, p90 {:.2} m ({} window ends)",
                cfg.name, args.seeds, e.mean, e.median, e.p75, e.p90, e.n
            );
        }
        return Ok(());
    }
    let mut all = Vec::new();
    let mut all_dr = Vec::new();
    let mut means = Vec::new();
    let mut dr_means = Vec::new();
    let mut rows = String::from("trace,t,x,y,dr_x,dr_y,true_x,true_y\n");
    for seed in 1..=args.seeds {
        let mut rng = magloc_train::sim::rng::Rng::new(u64::from(seed) ^ 0x5eed);
        let (mut d, mut d_dr) = (Vec::new(), Vec::new());
        for t in &test {
            let rate = t.sample_rate_hz.round().max(1.0) as usize;
            let Some(first) = t.samples.iter().find_map(|s| s.position) else {
                continue;
            };
            let start = rng.around(first, noise);
            let from = (!args.no_start).then_some(start);
            let est = floor::locate(&fl, t, cfg.features.attitude, from, seed, rate)?;
            let dr =
                floor::dead_reckoning(&fl.pdr, t, cfg.features.attitude, fl.mahony, start, rate)?;
            for ((i, p), (_, q)) in est.iter().zip(&dr) {
                if let Some(g) = t.samples[*i].position {
                    if seed == 1 {
                        rows.push_str(&format!(
                            "{},{:.2},{},{},{},{},{},{}\n",
                            t.recording, t.samples[*i].t, p[0], p[1], q[0], q[1], g[0], g[1]
                        ));
                    }
                    d.push(f64::from((p[0] - g[0]).hypot(p[1] - g[1])));
                    d_dr.push(f64::from((q[0] - g[0]).hypot(q[1] - g[1])));
                }
            }
        }
        let e = Errors::of_distances(&d);
        let e_dr = Errors::of_distances(&d_dr);
        println!(
            "  seed {seed}: floor localiser mean {:.2} m, median {:.2} m; dead reckoning mean {:.2} m ({} points)",
            e.mean, e.median, e_dr.mean, e.n
        );
        means.push(e.mean);
        dr_means.push(e_dr.mean);
        all.extend(d);
        all_dr.extend(d_dr);
    }
    if let Some(path) = &args.csv {
        magloc_train::atomic::write_atomically(path, |w| Ok(w.write_all(rows.as_bytes())?))?;
    }
    let e = Errors::of_distances(&all);
    let e_dr = Errors::of_distances(&all_dr);
    let what = if args.no_start {
        "no start"
    } else {
        "noisy start"
    };
    let range = |v: &[f64]| {
        let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        format!("{lo:.2}-{hi:.2}")
    };
    println!(
        "{} floor localiser ({what}, {} seeds): mean {:.2} m (per seed {}), median {:.2} m, p75 {:.2} m, p90 {:.2} m ({} points, every second)",
        cfg.name,
        args.seeds,
        e.mean,
        range(&means),
        e.median,
        e.p75,
        e.p90,
        e.n
    );
    println!(
        "{} dead reckoning alone (noisy start, {} seeds): mean {:.2} m (per seed {}), median {:.2} m, p75 {:.2} m, p90 {:.2} m; run in {:.1} s",
        cfg.name,
        args.seeds,
        e_dr.mean,
        range(&dr_means),
        e_dr.median,
        e_dr.p75,
        e_dr.p90,
        started.elapsed().as_secs_f64()
    );
    Ok(())
}
