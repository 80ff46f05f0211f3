//! `magloc simulate`: Simulate a building and walks/drives through it, written
//! as traces.

use super::args::{f64_in, usize_in};

use std::path::PathBuf;

/// The arguments of `magloc simulate` (its help is the variant's in [`super::Command`]).
#[derive(clap::Args)]
pub struct Args {
    /// Seed: the same seed gives the same building and the same traces.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory.
    #[arg(long, default_value = "out/sim")]
    pub output: PathBuf,
    /// Pedestrian routes.
    #[arg(long, default_value_t = 1, value_parser = usize_in(0, 50))]
    pub walkers: usize,
    /// Robots.
    #[arg(long, default_value_t = 2, value_parser = usize_in(0, 50))]
    pub robots: usize,
    /// All robots drive the first robot's route.
    #[arg(long)]
    pub shared_route: bool,
    /// Passes over each route.
    #[arg(long, default_value_t = 3, value_parser = usize_in(1, 20))]
    pub repeats: usize,
    /// Corridor segments per route.
    #[arg(long, default_value_t = 8, value_parser = usize_in(1, 200))]
    pub legs: usize,
    /// Earth's field intensity, uT.
    #[arg(long, default_value_t = 48.0, value_parser = f64_in(1.0, 100.0))]
    pub intensity: f64,
    /// Inclination, degrees (positive down).
    #[arg(long, default_value_t = 64.0, value_parser = f64_in(-90.0, 90.0))]
    pub inclination: f64,
    /// Declination, degrees.
    #[arg(long, default_value_t = 3.0, value_parser = f64_in(-180.0, 180.0))]
    pub declination: f64,
    /// Floors (1: the ground floor alone); above one, each walker rides the
    /// lift once to another floor, and the traces say the floor a sample.
    #[arg(long, default_value_t = 1, value_parser = usize_in(1, 20))]
    pub floors: usize,
    /// Floor to floor, metres.
    #[arg(long, default_value_t = 3.5, value_parser = f64_in(2.0, 10.0))]
    pub floor_height: f64,
    /// Also draw the field map and each trace (PNG).
    #[arg(long)]
    pub plot: bool,
}

/// Runs the command.
///
/// # Errors
/// The command's.
pub fn run(args: Args) -> anyhow::Result<()> {
    let Args {
        seed,
        output,
        walkers,
        robots,
        shared_route,
        repeats,
        legs,
        intensity,
        inclination,
        declination,
        floors,
        floor_height,
        plot,
    } = args;
    if walkers + robots == 0 {
        anyhow::bail!(
            "--walkers 0 --robots 0: nothing to simulate (give at least one walker or robot)"
        );
    }
    let cfg = magloc_train::sim::Config {
        seed,
        walkers,
        robots,
        shared_route,
        repeats,
        legs,
        earth: [intensity, inclination, declination],
        floors,
        floor_height_m: floor_height,
        ..Default::default()
    };
    magloc_train::workflow::simulate::simulate(&cfg, &output, plot).map(drop)
}
