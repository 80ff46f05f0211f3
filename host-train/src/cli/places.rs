//! `magloc places`: The map of places a config's survey makes (a visit
//! every `--spacing` metres along each walk's ground truth, visits of any
//! walk and direction within that distance pooled into one place, edges
//! both ways), beside the path filter's map of passes of the same survey.

use std::path::PathBuf;

use super::args::f32_in;

/// The arguments of `magloc places` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// A config: its training recordings are the survey.
    #[arg(long)]
    pub config: PathBuf,
    /// Metres between visits, and the radius that pools them.
    #[arg(long, default_value_t = 0.5, value_parser = f32_in(0.05, 10.0))]
    pub spacing: f32,
}

/// Runs the command.
///
/// # Errors
/// The config's, the recordings', the maps'.
pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = magloc_train::config::Config::read(&args.config)?;
    let (train, _) = magloc_train::split::load_split(&cfg)?;
    let map = magloc_train::places::Places::build(&train, cfg.features.attitude, args.spacing)?;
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
        args.spacing,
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
    Ok(())
}
