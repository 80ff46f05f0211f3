//! `magloc simulate`: a building, people walking repeated routes through it
//! with a phone, and robots driving them, written as traces. The built-in
//! default for people with no recordings, and unlimited training data.
//!
//! Deterministic: one seed gives the same building, routes and readings
//! (SplitMix64, no dependency whose stream could change).

pub mod building;
pub mod motion;
pub mod rng;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use magloc_shared::format::trace::{Frame, MagUnit, Sample};

use crate::import::{resample::Stream, OwnedTrace};
use building::{earth_field, Building};
use motion::{Carrier, Footprint, Noise};
use rng::Rng;

/// What to simulate.
#[derive(Debug, Clone)]
pub struct Config {
    /// Seed.
    pub seed: u64,
    /// Floor size, metres.
    pub size: [f64; 2],
    /// Earth's field intensity (uT), inclination and declination (degrees).
    pub earth: [f64; 3],
    /// Pedestrian routes (each walked `repeats` times).
    pub walkers: usize,
    /// Robots (each drives its own route `repeats` times).
    pub robots: usize,
    /// All robots drive the first robot's route (each with its own
    /// footprint and speeds): a map made by one robot, used by another.
    pub shared_route: bool,
    /// Passes over each route.
    pub repeats: usize,
    /// Corridor segments per route.
    pub legs: usize,
    /// Output rate, Hz.
    pub rate: f64,
    /// Sensor errors.
    pub noise: Noise,
    /// Floors (1: the ground floor alone). Above one, each floor has its
    /// own steel (the same corridors), a lift joins them off the central
    /// junction, and each walker's route rides it once to another floor;
    /// robots stay on the ground floor.
    pub floors: usize,
    /// Floor to floor, metres.
    pub floor_height_m: f64,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            seed: 1,
            size: [40.0, 30.0],
            earth: [48.0, 64.0, 3.0],
            walkers: 1,
            robots: 2,
            shared_route: false,
            repeats: 3,
            legs: 8,
            rate: 50.0,
            noise: Noise::default(),
            floors: 1,
            floor_height_m: 3.5,
        }
    }
}

/// A simulation's output.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// The building (its ground floor).
    pub building: Building,
    /// Every floor, the ground floor first, where there are several.
    pub floors: Vec<Building>,
    /// Floor to floor, metres.
    pub floor_height_m: f64,
    /// The robots' footprints, by robot.
    pub footprints: Vec<Footprint>,
    /// The traces.
    pub traces: Vec<OwnedTrace>,
}

/// Runs a simulation.
pub fn simulate(cfg: &Config) -> Simulation {
    let mut rng = Rng::new(cfg.seed);
    let building = Building::generate(
        cfg.seed,
        cfg.size,
        earth_field(cfg.earth[0], cfg.earth[1], cfg.earth[2]),
    );
    let mut traces = Vec::new();
    let mut footprints = Vec::new();
    let make = |name: String, device: &str, samples| sim_trace(name, device, cfg.rate, samples);
    let floors = floors_of(cfg, &building);
    for w in 0..cfg.walkers {
        let mut r = rng.fork(100 + w as u64);
        let (path, levels_of) = if floors.is_empty() {
            (motion::route(&building, &mut r, cfg.legs), None)
        } else {
            let first = r.below(floors.len());
            let (path, to) =
                motion::route_with_lift(&building, &mut r, cfg.legs, first, floors.len());
            (path, Some((first, to)))
        };
        for k in 0..cfg.repeats {
            let mut rr = r.fork(k as u64);
            let speed = rr.range(1.0, 1.5);
            let lateral = rr.range(-0.3, 0.3);
            let rides = levels_of.map(|(_, to)| motion::Ride {
                at: motion::lift(&building).1,
                to,
            });
            let levels = match levels_of {
                None => motion::Levels::one(&building),
                Some((first, _)) => motion::Levels {
                    floors: &floors,
                    height_m: cfg.floor_height_m,
                    first,
                    rides: rides.as_slice(),
                },
            };
            let s = motion::traverse(
                &levels,
                &path,
                Carrier::Pedestrian,
                speed,
                lateral,
                cfg.rate,
                &cfg.noise,
                &mut rr,
            );
            let mut t = make(format!("walk{w:02}-rep{:02}", k + 1), "sim-phone", s);
            t.floor = t.samples.first().and_then(|s| s.floor);
            traces.push(t);
        }
    }
    let mut first_route = None;
    for b in 0..cfg.robots {
        let mut r = rng.fork(200 + b as u64);
        let fp = Footprint::random(&mut r);
        footprints.push(fp);
        let own = motion::route(&building, &mut r, cfg.legs);
        let path = match (&first_route, cfg.shared_route) {
            (Some(p), true) => Clone::clone(p),
            _ => own,
        };
        if first_route.is_none() {
            first_route = Some(path.clone());
        }
        for k in 0..cfg.repeats {
            let mut rr = r.fork(k as u64);
            let speed = rr.range(0.4, 0.6);
            let lateral = rr.range(-0.1, 0.1);
            let s = motion::traverse(
                &motion::Levels::one(&building),
                &path,
                Carrier::Robot(fp),
                speed,
                lateral,
                cfg.rate,
                &cfg.noise,
                &mut rr,
            );
            traces.push(make(format!("robot{b:02}-rep{:02}", k + 1), "sim-robot", s));
        }
    }
    Simulation {
        building,
        floors,
        floor_height_m: cfg.floor_height_m,
        footprints,
        traces,
    }
}

/// The floors of a simulation of several (none for one): the ground
/// floor `building`, and above it floors of the same corridors whose steel
/// comes from their own seeds.
fn floors_of(cfg: &Config, building: &Building) -> Vec<Building> {
    if cfg.floors <= 1 {
        return Vec::new();
    }
    (0..cfg.floors)
        .map(|f| {
            if f == 0 {
                building.clone()
            } else {
                Building::generate(
                    cfg.seed ^ (f as u64).wrapping_mul(0xF1_00F1_00F1),
                    cfg.size,
                    building.earth,
                )
            }
        })
        .collect()
}

/// Floors of the building protocol ([`building_protocol`]).
pub const BUILDING_FLOORS: usize = 3;

/// The building protocol: [`BUILDING_FLOORS`] floors of the same corridors,
/// each its own steel, a lift off the central junction (the building of
/// `magloc simulate --floors 3`). Floor `floor`'s survey: four walkers of
/// its own, each on a route of its own that stays on the floor, walked
/// twice (a floor surveyed as the new-routes protocol surveys its one).
/// The test walks are the building's visitors, the same for every floor's
/// config: six walkers, two starting on each floor, each on a route of its
/// own that rides the lift once to another floor. `(survey, test)`.
pub fn building_protocol(seed: u64, floor: usize) -> (Vec<OwnedTrace>, Vec<OwnedTrace>) {
    let cfg = Config {
        seed,
        floors: BUILDING_FLOORS,
        ..Config::default()
    };
    let ground = Building::generate(
        cfg.seed,
        cfg.size,
        earth_field(cfg.earth[0], cfg.earth[1], cfg.earth[2]),
    );
    let floors = floors_of(&cfg, &ground);
    let floor = floor.min(BUILDING_FLOORS - 1);
    // The survey's draws the floor's own, the visitors' the same for every
    // floor's config.
    let mut rng = Rng::new(seed ^ 0x6275_696c ^ ((floor as u64) << 40));
    let mut visitors = Rng::new(seed ^ 0x7669_7369);
    let walk = |name: String, path: &[[f64; 2]], levels: &motion::Levels<'_>, rng: &mut Rng| {
        let mut t = pedestrian(&cfg, name, path, levels, rng);
        t.floor = t.samples.first().and_then(|s| s.floor);
        t
    };
    let mut survey = Vec::new();
    let stay = motion::Levels {
        floors: &floors,
        height_m: cfg.floor_height_m,
        first: floor,
        rides: &[],
    };
    for w in 0..4 {
        let mut r = rng.fork(100 + w);
        let path = motion::route(&ground, &mut r, cfg.legs);
        for k in 0..2 {
            let mut rr = r.fork(k);
            let name = format!("floor{floor}-survey{w:02}-rep{:02}", k + 1);
            survey.push(walk(name, &path, &stay, &mut rr));
        }
    }
    let mut test = Vec::new();
    for w in 0..6 {
        let mut r = visitors.fork(w as u64);
        let first = w % BUILDING_FLOORS;
        let (path, to) = motion::route_with_lift(&ground, &mut r, cfg.legs, first, BUILDING_FLOORS);
        let rides = [motion::Ride {
            at: motion::lift(&ground).1,
            to,
        }];
        let levels = motion::Levels {
            floors: &floors,
            height_m: cfg.floor_height_m,
            first,
            rides: &rides,
        };
        test.push(walk(format!("visitor{w:02}"), &path, &levels, &mut r));
    }
    (survey, test)
}

/// The new-routes protocol: a survey of four walkers, each on a route of
/// its own walked twice, and test walks the survey never made: two walkers
/// on new routes (the mapped corridors in other orders) and the first
/// survey route walked backwards. `(survey, test)`.
pub fn new_routes(seed: u64) -> (Vec<OwnedTrace>, Vec<OwnedTrace>) {
    let cfg = Config {
        seed,
        ..Config::default()
    };
    let mut rng = Rng::new(seed ^ 0x006e_6577);
    let building = Building::generate(
        cfg.seed,
        cfg.size,
        earth_field(cfg.earth[0], cfg.earth[1], cfg.earth[2]),
    );
    let one = motion::Levels::one(&building);
    let walk =
        |name: String, path: &[[f64; 2]], rng: &mut Rng| pedestrian(&cfg, name, path, &one, rng);
    let (mut survey, mut test) = (Vec::new(), Vec::new());
    let mut first = Vec::new();
    for w in 0..4 {
        let mut r = rng.fork(100 + w);
        let path = motion::route(&building, &mut r, cfg.legs);
        for k in 0..2 {
            let mut rr = r.fork(k);
            survey.push(walk(
                format!("survey{w:02}-rep{:02}", k + 1),
                &path,
                &mut rr,
            ));
        }
        if w == 0 {
            first = path;
        }
    }
    for w in 0..2 {
        let mut r = rng.fork(200 + w);
        let path = motion::route(&building, &mut r, cfg.legs);
        test.push(walk(format!("new{w:02}"), &path, &mut r));
    }
    first.reverse();
    let mut r = rng.fork(300);
    test.push(walk("survey00-reversed".into(), &first, &mut r));
    (survey, test)
}

/// A pedestrian's pass over `path` through `levels` (the protocols'
/// walkers): a speed and a sideways offset of its own, drawn from `rng`.
fn pedestrian(
    cfg: &Config,
    name: String,
    path: &[[f64; 2]],
    levels: &motion::Levels<'_>,
    rng: &mut Rng,
) -> OwnedTrace {
    let speed = rng.range(1.0, 1.5);
    let lateral = rng.range(-0.3, 0.3);
    let s = motion::traverse(
        levels,
        path,
        Carrier::Pedestrian,
        speed,
        lateral,
        cfg.rate,
        &cfg.noise,
        rng,
    );
    sim_trace(name, "sim-phone", cfg.rate, s)
}

/// A simulated trace of `samples`.
pub(crate) fn sim_trace(name: String, device: &str, rate: f64, samples: Vec<Sample>) -> OwnedTrace {
    OwnedTrace {
        source: "magloc-sim".into(),
        recording: name,
        device: device.into(),
        sample_rate_hz: rate as f32,
        t0: 0.0,
        frame: Frame::Device,
        mag_unit: MagUnit::MicroTesla,
        has_imu: true,
        has_orientation: true,
        has_position: true,
        has_pressure: true,
        origin: None,
        floor: Some(0),
        samples,
        reference_points: Stream::default(),
    }
}

/// Writes the traces (`NAME.mlt`) and `building.json` into `dir`.
///
/// # Errors
/// I/O errors with the path.
pub fn write(sim: &Simulation, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut out = Vec::new();
    for t in &sim.traces {
        let p = dir.join(format!("{}.mlt", t.recording));
        t.write(&p)?;
        out.push(p);
    }
    let meta = if sim.floors.is_empty() {
        serde_json::json!({ "building": sim.building, "footprints": sim.footprints })
    } else {
        serde_json::json!({
            "building": sim.building,
            "footprints": sim.footprints,
            "floors": sim.floors,
            "floor_height_m": sim.floor_height_m,
        })
    };
    let p = dir.join("building.json");
    let text = serde_json::to_string(&meta)?;
    crate::atomic::write_atomically(&p, |w| Ok(w.write_all(text.as_bytes())?))?;
    Ok(out)
}

/// Reads the building of a simulation's `building.json`.
///
/// # Errors
/// Unreadable or malformed file, with its path.
pub fn read_building(path: &Path) -> Result<Building> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let b: Building = serde_json::from_value(v["building"].clone())
        .with_context(|| format!("{}: no valid \"building\"", path.display()))?;
    b.check()
        .with_context(|| format!("{}: building", path.display()))?;
    Ok(b)
}
