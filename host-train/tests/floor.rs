//! The floor localiser against ground truth on the simulator's new routes
//! (survey walkers on some routes, test walkers on routes through the same
//! corridors in other orders and directions): its motion noise fitted on
//! the survey's walks, against the filter's fixed defaults and against dead
//! reckoning from the same noisy starts, as `magloc localise --config
//! configs/sim-new-routes.toml --seeds 5` reports them.

use std::path::Path;

use magloc_train::config::Config;
use magloc_train::eval::Errors;
use magloc_train::floor::{self, Floor, FloorConfig, HEADING_DRIFTS, POS_NOISES_M};
use magloc_train::import::OwnedTrace;

/// Mean distance to the truth, once a second, of the floor localiser and
/// of dead reckoning over `seeds` noisy starts (the draws of `magloc
/// localise`).
fn errors(fl: &Floor, cfg: &Config, test: &[OwnedTrace], seeds: u32) -> (f64, f64) {
    let (mut d, mut d_dr) = (Vec::new(), Vec::new());
    let noise = cfg.train.start_noise_m;
    for seed in 1..=seeds {
        let mut rng = magloc_train::sim::rng::Rng::new(u64::from(seed) ^ 0x5eed);
        for t in test {
            let rate = t.sample_rate_hz.round() as usize;
            let first = t.samples.iter().find_map(|s| s.position).unwrap();
            let start = rng.around(first, noise);
            let att = cfg.features.attitude;
            let est = floor::locate(fl, t, att, Some(start), seed, rate).unwrap();
            let dr = floor::dead_reckoning(&fl.pdr, t, att, fl.mahony, start, rate).unwrap();
            for ((i, p), (_, q)) in est.iter().zip(&dr) {
                if let Some(g) = t.samples[*i].position {
                    d.push(f64::from((p[0] - g[0]).hypot(p[1] - g[1])));
                    d_dr.push(f64::from((q[0] - g[0]).hypot(q[1] - g[1])));
                }
            }
        }
    }
    (
        Errors::of_distances(&d).mean,
        Errors::of_distances(&d_dr).mean,
    )
}

/// The config's floor map with its motion fitted on the survey, and with
/// the filter's fixed defaults (`fit_motion = false`).
fn fitted_and_fixed(cfg: &Config, survey: &[OwnedTrace]) -> (Floor, Floor) {
    let fitted = Floor::build(survey, cfg.features.attitude, &cfg.floor, None).unwrap();
    let fixed = Floor::build(
        survey,
        cfg.features.attitude,
        &FloorConfig {
            fit_motion: false,
            ..cfg.floor.clone()
        },
        None,
    )
    .unwrap();
    (fitted, fixed)
}

#[test]
fn on_new_routes_the_motion_fitted_on_the_survey_beats_the_fixed_one_and_dead_reckoning() {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let cfg = Config::read(&repo.join("configs/sim-new-routes.toml")).unwrap();
    let (survey, test) = magloc_train::split::load_split(&cfg).unwrap();
    assert!(cfg.floor.fit_motion, "the config fits its motion");
    let (fitted, fixed) = fitted_and_fixed(&cfg, &survey);
    // The fit chose from its grid, and said so.
    assert!(HEADING_DRIFTS.contains(&fitted.filter.heading_drift));
    assert!(POS_NOISES_M.contains(&fitted.filter.pos_noise_m));
    assert!(fitted
        .summary
        .contains("motion fitted on the survey's walks"));
    assert_eq!(fixed.filter, cfg.floor.filter);
    let (with_fit, dr) = errors(&fitted, &cfg, &test, 5);
    let (without, dr_fixed) = errors(&fixed, &cfg, &test, 5);
    // Dead reckoning does not depend on the filter's noise.
    assert_eq!(dr, dr_fixed);
    // The target for this protocol is 1.5 m mean over five starts.
    assert!(with_fit < 1.5, "fitted motion: {with_fit:.2} m");
    assert!(
        with_fit < without,
        "fitted {with_fit:.2} m, fixed {without:.2} m"
    );
    assert!(
        with_fit < 0.5 * dr,
        "fitted {with_fit:.2} m, dead reckoning {dr:.2} m"
    );
}

/// The magnetometer gain is one of the fit's, the weight file carries the
/// gains the fit chose (the board runs them), and a config that keeps its
/// motion keeps the default gains.
#[test]
fn the_weight_file_carries_the_magnetometer_gain_the_fit_chose() {
    use magloc_shared::format::weights::{Attitude, Weights};
    use magloc_shared::pipeline::attitude::MahonyConfig;
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let path = repo.join("configs/sim-new-routes.toml");
    let cfg = Config::read(&path).unwrap();
    let (survey, _) = magloc_train::split::load_split(&cfg).unwrap();
    let (fitted, fixed) = fitted_and_fixed(&cfg, &survey);
    assert!(floor::KP_MAGS.contains(&fitted.mahony.kp_mag));
    assert!(
        fitted.summary.contains("magnetometer gain kp_mag"),
        "{}",
        fitted.summary
    );
    assert_eq!(
        MahonyConfig {
            kp_mag: MahonyConfig::default().kp_mag,
            ..fitted.mahony
        },
        MahonyConfig::default(),
        "only the magnetometer gain is chosen"
    );
    // The floor localiser's file of the same config.
    let bytes =
        magloc_train::workflow::export::export_localiser(&path, Some(floor::Localiser::Floor))
            .unwrap();
    let w = Weights::from_bytes(&bytes).unwrap();
    assert!(w.floor_map.is_some());
    assert_eq!(w.attitude, Attitude::Mahony(fitted.mahony));
    assert_eq!(fixed.mahony, MahonyConfig::default());
}
