//! `magloc places`: The map of places a config's survey makes (a visit
//! every `--spacing` metres along each walk's ground truth, visits of any
//! walk and direction within that distance pooled into one place, edges
//! both ways), beside the path filter's map of passes of the same survey.

use std::path::PathBuf;

use super::args::f32_in;

/// The visits' spacing without `--spacing`, metres.
const DEFAULT_SPACING_M: f32 = 0.5;

/// The arguments of `magloc places` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// A config: its training recordings are the survey.
    #[arg(long)]
    pub config: PathBuf,
    /// Metres between visits, and the radius that pools them (default 0.5;
    /// with `--locate`, given here it is kept out of the fit, as a `--set
    /// spacing_m`).
    #[arg(long, value_parser = f32_in(0.05, 10.0))]
    pub spacing: Option<f32>,
    /// Also locate the config's validation walks with the place filter on
    /// this map (deployable mode) and print the errors.
    #[arg(long)]
    pub locate: bool,
    /// Override a place filter parameter, `NAME=VALUE` (TOML), repeatable.
    #[arg(long = "set", requires = "locate")]
    pub set: Vec<String>,
    /// Play the validation walks backwards first (`magloc backwards`).
    #[arg(long, requires = "locate")]
    pub backwards: bool,
    /// With --backwards, the device turned round too (`magloc backwards
    /// --turned`).
    #[arg(long, requires = "backwards")]
    pub turned: bool,
    /// No start position (uniform belief).
    #[arg(long, requires = "locate")]
    pub no_start: bool,
    /// Take the parameters as given (defaults and --set), not chosen on
    /// the survey.
    #[arg(long, requires = "locate")]
    pub no_fit: bool,
    /// Also write predictions.csv, report.json/.md and plots here.
    #[arg(long, requires = "locate")]
    pub output: Option<PathBuf>,
    /// Choose the parameters leaving each survey walk out with its twins
    /// too (the walks that cover half its places or more), so that walks
    /// off the map weigh in the choice.
    #[arg(long, requires = "locate", conflicts_with = "no_fit")]
    pub fit_routes: bool,
    /// Seed of the start noise's draws (default: the config's train.seed).
    #[arg(long, requires = "locate")]
    pub seed: Option<u64>,
}

/// Runs the command.
///
/// # Errors
/// The config's, the recordings', the maps'.
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = magloc_train::config::Config::read(&args.config)?;
    let (train, test) = magloc_train::split::load_split(&cfg)?;
    let spacing = args.spacing.unwrap_or(DEFAULT_SPACING_M);
    let map = magloc_train::places::Places::build(&train, cfg.features.attitude, spacing)?;
    let passes =
        magloc_train::pathfilter::PathMap::build(&train, cfg.features.attitude, cfg.filter)?;
    let mut spread: Vec<[f32; 2]> = map
        .places
        .iter()
        .filter(|p| p.visits > 1)
        .map(|p| p.spread)
        .collect();
    let median = |c: usize, v: &mut Vec<[f32; 2]>| -> f32 {
        v.sort_by(|a, b| a[c].total_cmp(&b[c]));
        v.get(v.len() / 2).map_or(f32::NAN, |x| x[c])
    };
    let pooled = map.places.iter().filter(|p| p.visits > 1).count();
    println!(
        "{}: {} survey recordings, {} visits every {} m -> {} places ({:.1} visits a place; {} pooled from more than one visit, {} walked both ways), {} edges, {:.0} m of corridor",
        cfg.name,
        train.len(),
        map.visits,
        spacing,
        map.places.len(),
        map.visits as f64 / map.places.len() as f64,
        pooled,
        map.both_ways(),
        map.edges.len(),
        map.corridor_m()
    );
    println!(
        "  the field's spread over a place's visits (median over the places pooled): |m_h| {:.2} uT, m_z {:.2} uT",
        median(0, &mut spread),
        median(1, &mut spread)
    );
    println!(
        "  the path filter's map of the same survey: {} nodes of passes (block = {} readings)",
        passes.len(),
        cfg.filter.block
    );
    if args.locate {
        locate(&cfg, &train, test, args)?;
    }
    Ok(())
}

fn locate(
    cfg: &magloc_train::config::Config,
    train: &[magloc_train::import::OwnedTrace],
    mut test: Vec<magloc_train::import::OwnedTrace>,
    args: Args,
) -> anyhow::Result<()> {
    use anyhow::Context as _;
    use magloc_train::dataset::{Dataset, WindowSpec};
    use magloc_train::placefilter::{PlaceConfig, PlaceFilter};
    let mut table = toml::Table::try_from(PlaceConfig {
        spacing_m: args.spacing.unwrap_or(DEFAULT_SPACING_M),
        ..PlaceConfig::default()
    })?;
    // The parameters set by hand are kept out of the fit.
    let mut keep: Vec<String> = Vec::new();
    if args.spacing.is_some() {
        keep.push("spacing_m".to_string());
    }
    for s in &args.set {
        let (k, v) = magloc_train::config::parse_override(s)?;
        keep.push(k.clone());
        table.insert(k, v);
    }
    let pc: PlaceConfig = table.try_into().context("--set")?;
    let pc = if args.no_fit {
        pc
    } else {
        let started = std::time::Instant::now();
        // The maps the board holds, as `magloc export` asks.
        let misfit = magloc_train::workflow::export::place_misfit(cfg, train)?;
        let (pc, line) = magloc_train::placefilter::fit(
            train,
            cfg.features.attitude,
            pc,
            &keep,
            args.fit_routes,
            &misfit,
        )?;
        println!("  ({:.0} s) {line}", started.elapsed().as_secs_f64());
        pc
    };
    if args.backwards {
        test = test
            .iter()
            .map(|t| {
                let b = t.played_backwards();
                if args.turned {
                    magloc_train::attitude::turned_round(&b)
                } else {
                    b
                }
            })
            .collect();
    }
    let map = PlaceFilter::build(train, cfg.features.attitude, pc)?;
    let mut c = cfg.clone();
    c.features.channels = 0;
    c.features.levels = true;
    let spec = WindowSpec {
        features: c.feature_spec()?,
        attitude: c.features.attitude,
    };
    let ds = Dataset::build(&test, &spec)?;
    let started = std::time::Instant::now();
    let pred = magloc_train::placefilter::predict(
        &map,
        &test,
        &ds,
        cfg.train.start_noise_m,
        args.seed.unwrap_or(cfg.train.seed),
        args.no_start,
    )?;
    let truth: Vec<[f32; 2]> = ds.windows.iter().map(|w| w.target).collect();
    let e = magloc_train::eval::Errors::of(&pred, &truth);
    let v = map.view();
    println!(
        "  place filter ({} places, {} states, {} B, hop {:.2} m, speed {:.2} m/s; run in {:.1} s): deployable mean {:.2} m, median {:.2} m, p90 {:.2} m ({} windows)",
        map.places(),
        map.len(),
        map.stored_bytes(),
        v.params.hop_m,
        v.params.speed_mps,
        started.elapsed().as_secs_f64(),
        e.mean,
        e.median,
        e.p90,
        e.n
    );
    if let Some(dir) = &args.output {
        let what = format!(
            "place filter{}{}",
            match (args.backwards, args.turned) {
                (true, true) => ", backwards facing the way walked",
                (true, false) => ", backwards",
                _ => "",
            },
            if args.no_start { ", no start" } else { "" }
        );
        magloc_train::workflow::evaluate::write_evaluation(
            &mut std::io::stdout().lock(),
            dir,
            &test,
            &ds,
            &pred,
            &format!("{} {what}", cfg.name),
            "deployable".into(),
            None,
        )?;
    }
    Ok(())
}
