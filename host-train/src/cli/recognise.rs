//! `magloc recognise`: a place recogniser (the paper's CNN over a window's
//! images, a softmax over regions of the map of places) trained on a
//! config's survey, its calibration on held-out survey walks, its skill on
//! the config's validation walks, and the place filter on those walks with
//! and without it ([`magloc_train::recognise`]).

use std::path::PathBuf;

use anyhow::Context as _;
use magloc_train::dataset::{Dataset, WindowSpec};
use magloc_train::placefilter::PlaceFilter;
use magloc_train::recognise::{self, Options, Skill};

use super::args::f32_in;

/// Arguments.
#[derive(clap::Args)]
pub struct Args {
    /// The config (its survey, validation walks, features and network).
    #[arg(long)]
    pub config: PathBuf,
    /// Metres between regions' centres.
    #[arg(long, value_parser = f32_in(0.5, 100.0), default_value_t = 5.0)]
    pub region_m: f32,
    /// The network's training seed (the config's unless given).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Override the config's epochs.
    #[arg(long)]
    pub epochs: Option<usize>,
    /// The recogniser looks at every EVERY-th window's end (1: every one;
    /// 4 keeps IPIN's 9-channel CNN within 1.5 M instructions a second
    /// on the board).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u16).range(1..=60))]
    pub every: u16,
    /// The network reads the level channels too (the config's `levels`);
    /// by default the images alone, whose calibration holds on walks of
    /// another day (the levels carry the walk's field offset).
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub levels: bool,
    /// With the level channels: train on each window once more with its
    /// levels offset within the place filter's `bias_max`, as a walk of
    /// another day reads the field.
    #[arg(long, default_value_t = false, action = clap::ArgAction::Set)]
    pub offsets: bool,
    /// The weight, in units of `every * step / window` (one counts each
    /// reading once), instead of the one chosen on the survey's folds
    /// (with no floor and no gate).
    #[arg(long, value_parser = f32_in(0.0, 4.0))]
    pub weight: Option<f32>,
    /// Start draws of the place filter (seeds 1..=N).
    #[arg(long, default_value_t = 5)]
    pub draws: u64,
    /// The validation walks played backwards.
    #[arg(long)]
    pub backwards: bool,
    /// The place filter's parameters as the config sets them, not chosen on
    /// the survey.
    #[arg(long)]
    pub no_fit: bool,
    /// Write `DIR/recogniser.mlw` (the place filter with the recogniser)
    /// and `DIR/places.mlw` (the same place filter alone).
    #[arg(long)]
    pub output: Option<PathBuf>,
}

fn skill_line(what: &str, s: &Skill) -> String {
    format!(
        "{what}: {} windows, top-1 {:.1}%, top-5 {:.1}%, {:+.2} nats a window against the prior, calibration error {:.1} points",
        s.n,
        100.0 * s.top1,
        100.0 * s.top5,
        s.gain_nats,
        100.0 * s.ece
    )
}

/// Runs it.
///
/// # Errors
/// The config's, the recordings', training's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let mut cfg = magloc_train::config::Config::read(&args.config)?;
    if let Some(s) = args.seed {
        cfg.train.seed = s;
    }
    if let Some(e) = args.epochs {
        cfg.train.epochs = e;
    }
    cfg.features.levels = args.levels;
    let (train, mut test) = magloc_train::split::load_split(&cfg)?;
    if args.backwards {
        test = test.iter().map(|t| t.played_backwards()).collect();
    }
    let spec = WindowSpec {
        features: cfg.feature_spec()?,
        attitude: cfg.features.attitude,
    };
    let pc = if args.no_fit {
        cfg.places
    } else {
        let misfit = magloc_train::workflow::export::place_misfit(&cfg, &train)?;
        let (pc, line) = magloc_train::placefilter::fit(
            &train,
            cfg.features.attitude,
            cfg.places,
            &cfg.places_set,
            false,
            &misfit,
        )?;
        println!("{line}");
        pc
    };
    let o = Options {
        cfg: cfg.clone(),
        region_m: args.region_m,
        places: pc,
        every: args.every,
        weight: args.weight,
        offsets: args.offsets,
    };
    let r = recognise::train(&o, &train)?;
    println!(
        "{}: {} regions {} m apart, trained in {:.0} s (seed {}); temperature {:.2}, weight {:.3}, floor {}, sure {}, every {} window(s)",
        cfg.name,
        r.centres.len(),
        args.region_m,
        r.seconds,
        cfg.train.seed,
        r.temperature,
        r.weight,
        r.floor,
        r.sure,
        r.every
    );
    println!("  the weight and floor chosen on the held-out survey walks (mean error with a start, without one):");
    for t in &r.tried {
        let chosen = if (t.weight, t.floor, t.sure) == (r.weight, r.floor, r.sure) {
            "  <- chosen"
        } else {
            ""
        };
        println!(
            "    weight {:.3}, floor {}, sure {}: {:.2} m, {:.2} m{chosen}",
            t.weight, t.floor, t.sure, t.with_start_m, t.no_start_m
        );
    }
    println!(
        "  {}",
        skill_line("held-out survey walks, raw", &r.held_out[0])
    );
    println!(
        "  {}",
        skill_line("held-out survey walks, calibrated", &r.held_out[1])
    );
    println!("  reliability (calibrated): confidence bin, windows, mean confidence, accuracy");
    for b in r.held_out[1].bins.iter().filter(|b| b.n > 0) {
        println!(
            "    {:.1}-{:.1}  {:5}  {:.3}  {:.3}",
            b.lo, b.hi, b.n, b.confidence, b.accuracy
        );
    }
    let ds = Dataset::build(&test, &spec)?;
    let z = r.logits(&ds);
    let labelled: Vec<(Vec<f32>, usize)> = z
        .iter()
        .zip(&ds.windows)
        .map(|(z, w)| (z.clone(), recognise::region_of(&r.centres, w.target)))
        .collect();
    let validation = Skill::of(&labelled, r.temperature, &r.prior);
    println!(
        "  {}",
        skill_line("validation walks, calibrated", &validation)
    );
    let map = PlaceFilter::build(&train, cfg.features.attitude, pc)?;
    if let Some(dir) = &args.output {
        std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
        let png = dir.join("reliability.png");
        magloc_train::plot::reliability(
            &[
                (
                    "held-out survey walks",
                    &r.held_out[1].bins,
                    plotters::style::BLUE,
                ),
                ("validation walks", &validation.bins, plotters::style::RED),
            ],
            &png,
        )?;
        println!("  reliability diagram -> {}", png.display());
        let alone = magloc_train::workflow::export::place_file(&cfg, &train, &map)?;
        let with = if r.weight > 0.0 {
            r.weight_file(&cfg, &train, &map)?
        } else {
            println!("  the recogniser does not help on the held-out survey walks: recogniser.mlw is the place filter alone");
            alone.clone()
        };
        for (name, bytes) in [("recogniser.mlw", &with), ("places.mlw", &alone)] {
            let path = dir.join(name);
            magloc_train::atomic::write_atomically(&path, |w| Ok(w.write_all(bytes)?))?;
            println!("  {} B -> {}", bytes.len(), path.display());
        }
    }
    let looks = r.looks(&test, &ds, &z);
    let truth: Vec<[f32; 2]> = ds.windows.iter().map(|w| w.target).collect();
    for no_start in [false, true] {
        let draws = if no_start { 1 } else { args.draws };
        for with in [false, true] {
            let mut means = Vec::new();
            let mut first = None;
            let mut converged: Vec<String> = Vec::new();
            for seed in 1..=draws {
                let pred = magloc_train::recognise::locate(
                    &map,
                    &test,
                    &ds,
                    with.then_some(&looks),
                    cfg.train.start_noise_m,
                    seed,
                    no_start,
                )
                .context("the place filter")?;
                let e = magloc_train::eval::Errors::of(&pred, &truth);
                if no_start {
                    converged = ds
                        .traces
                        .iter()
                        .map(|tw| {
                            let t: Vec<[f32; 2]> =
                                tw.windows.iter().map(|&i| ds.windows[i].target).collect();
                            let p: Vec<[f32; 2]> = tw.windows.iter().map(|&i| pred[i]).collect();
                            magloc_train::eval::metres_to_converge(&t, &p, 2.0)
                                .map_or("never".to_string(), |m| format!("{m:.1}"))
                        })
                        .collect();
                }
                means.push(e.mean);
                first.get_or_insert(e);
            }
            let e = first.expect("at least one draw");
            println!(
                "  place filter{}{}: mean {:.2} m over {} draw(s) ({}), median {:.2} m, p90 {:.2} m (first draw)",
                if with { " + recogniser" } else { "" },
                if no_start { ", no start" } else { "" },
                means.iter().sum::<f64>() / means.len() as f64,
                means.len(),
                means
                    .iter()
                    .map(|m| format!("{m:.2}"))
                    .collect::<Vec<_>>()
                    .join(", "),
                e.median,
                e.p90
            );
            if no_start {
                println!(
                    "    within 2 m for good after {} m walked",
                    converged.join(", ")
                );
            }
        }
    }
    Ok(())
}
