//! The simulator: deterministic, physically consistent readings, and plots.

use magloc_shared::pipeline::attitude::{quat, rotate, tilt_and_heading_difference, MahonyConfig};
use magloc_train::attitude::orientations;
use magloc_train::eval::percentile;
use magloc_train::sim::{self, Config};

fn small() -> Config {
    Config {
        legs: 4,
        repeats: 2,
        robots: 1,
        ..Default::default()
    }
}

#[test]
fn same_seed_same_bytes_other_seed_other_building() {
    let a = sim::simulate(&small());
    let b = sim::simulate(&small());
    assert_eq!(a.traces.len(), 4);
    for (x, y) in a.traces.iter().zip(&b.traces) {
        assert_eq!(x.encode().unwrap(), y.encode().unwrap(), "{}", x.recording);
    }
    let c = sim::simulate(&Config { seed: 2, ..small() });
    assert_ne!(a.traces[0].encode().unwrap(), c.traces[0].encode().unwrap());
}

#[test]
fn readings_are_consistent_with_the_motion_and_the_building() {
    let s = sim::simulate(&small());
    for t in &s.traces {
        let n = t.samples.len();
        assert!(n > 500, "{}: {n} samples", t.recording);
        // Accelerometer: on average it reads gravity.
        let mean_acc: f64 = t
            .samples
            .iter()
            .map(|s| {
                s.acc
                    .iter()
                    .map(|v| (*v as f64).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .sum::<f64>()
            / n as f64;
        assert!(
            (mean_acc - 9.81).abs() < 0.3,
            "{}: mean |acc| {mean_acc}",
            t.recording
        );
        // Speed from the ground truth.
        let (a, b) = (
            t.samples[0].position.unwrap(),
            t.samples[n - 1].position.unwrap(),
        );
        let mut dist = 0.0;
        for w in t.samples.windows(2) {
            let (p, q) = (w[0].position.unwrap(), w[1].position.unwrap());
            dist += ((q[0] - p[0]) as f64).hypot((q[1] - p[1]) as f64);
        }
        let speed = dist / (n as f64 / t.sample_rate_hz as f64);
        let pedestrian = t.recording.starts_with("walk");
        let range = if pedestrian { 1.0..1.6 } else { 0.35..0.65 };
        assert!(
            range.contains(&speed),
            "{}: speed {speed} ({a:?} -> {b:?})",
            t.recording
        );
        // The field, rotated by the true attitude, is the building's field at
        // the true position (plus the sensor noise), for pedestrians; robots
        // add their own footprint on top.
        if pedestrian {
            let mut err = Vec::new();
            for s0 in t.samples.iter().step_by(25) {
                let w = rotate(quat(s0.orientation.unwrap()), s0.mag);
                let p = s0.position.unwrap();
                // Height 1.2 m +- 3 cm of step bounce.
                let f = s.building.field([p[0] as f64, p[1] as f64, 1.2]);
                err.push(
                    (0..3)
                        .map(|k| (w[k] as f64 - f[k]).powi(2))
                        .sum::<f64>()
                        .sqrt(),
                );
            }
            assert!(
                percentile(&err, 50.0) < 1.5,
                "{}: median field error {}",
                t.recording,
                percentile(&err, 50.0)
            );
        }
    }
}

#[test]
fn attitude_filter_tracks_the_true_attitude_of_a_simulated_walk() {
    let s = sim::simulate(&small());
    let t = &s.traces[0];
    let q = orientations(t, MahonyConfig::default(), true);
    let tilts: Vec<f64> = t
        .samples
        .iter()
        .zip(&q)
        .skip(250)
        .map(|(s, q)| {
            tilt_and_heading_difference(quat(*q), quat(s.orientation.unwrap()))
                .0
                .to_degrees() as f64
        })
        .collect();
    assert!(
        percentile(&tilts, 50.0) < 2.0,
        "median tilt error {}",
        percentile(&tilts, 50.0)
    );
}

#[test]
fn writes_traces_building_and_plots() {
    let dir = tempfile::tempdir().unwrap();
    let s = sim::simulate(&small());
    let paths = sim::write(&s, dir.path()).unwrap();
    assert_eq!(paths.len(), 4);
    let back = magloc_train::import::OwnedTrace::read(&paths[0]).unwrap();
    assert_eq!(back.samples, s.traces[0].samples);
    let b = sim::read_building(&dir.path().join("building.json")).unwrap();
    assert_eq!(b.dipoles.len(), s.building.dipoles.len());
    let map = dir.path().join("map.png");
    magloc_train::plot::field_map(&b, &s.traces, &map).unwrap();
    let png = std::fs::read(&map).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let tp = dir.path().join("t.png");
    magloc_train::plot::trace_path(&back, &tp).unwrap();
    assert!(std::fs::metadata(&tp).unwrap().len() > 1000);
}

/// Three floors joined by a lift: each walker's route rides it once, so
/// its trace says two floors in turn (the first in the header), stands
/// still in the cabin through the ride, and its pressure, through the
/// pipeline's barometer at the board's rate, rises or falls by the floors'
/// height; each floor's steel is its own, the ground floor the one-floor
/// building's.
#[test]
fn a_building_of_floors_joined_by_a_lift() {
    use magloc_shared::pipeline::baro::{Barometer, RATE_HZ};
    let cfg = Config {
        floors: 3,
        walkers: 3,
        robots: 0,
        repeats: 1,
        legs: 6,
        ..Default::default()
    };
    let s = sim::simulate(&cfg);
    assert_eq!(s.floors.len(), 3);
    assert_eq!(
        serde_json::to_string(&s.floors[0]).unwrap(),
        serde_json::to_string(&sim::simulate(&small()).building).unwrap()
    );
    // The same corridor point on each floor: three fields.
    let p = [s.building.nodes[1][0], s.building.nodes[1][1], 1.2];
    let (b0, b1, b2) = (
        s.floors[0].field(p),
        s.floors[1].field(p),
        s.floors[2].field(p),
    );
    let d = |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>().sqrt();
    assert!(d(b0, b1) > 1.0 && d(b1, b2) > 1.0, "{b0:?} {b1:?} {b2:?}");
    assert_eq!(s.traces.len(), 3);
    for t in &s.traces {
        let floors: Vec<i16> = t.samples.iter().map(|s| s.floor.unwrap()).collect();
        let changes = floors.windows(2).filter(|w| w[0] != w[1]).count();
        assert_eq!(changes, 1, "{}", t.recording);
        let (first, last) = (floors[0], *floors.last().unwrap());
        assert_ne!(first, last);
        assert!((0..3).contains(&first) && (0..3).contains(&last));
        assert_eq!(t.floor, Some(first));
        // Still in the cabin: the same position through the ride (at least
        // 4 s) and the dwell after it (2 s; in the one before, the walker
        // turns round to face the door).
        let mut still = 0;
        let mut run = 0;
        for w in t.samples.windows(2) {
            run = if w[0].position == w[1].position {
                run + 1
            } else {
                0
            };
            still = still.max(run);
        }
        assert!(
            still as f32 / t.sample_rate_hz >= 6.0,
            "{}: {still}",
            t.recording
        );
        // The barometer, as the board reads it: the height walked.
        let every = (t.sample_rate_hz as u32 / RATE_HZ) as usize;
        let mut b = Barometer::new();
        for s in t.samples.iter().step_by(every) {
            assert!(b.push(s.pressure.unwrap()));
        }
        let want = f32::from(last - first) * cfg.floor_height_m as f32;
        let h = b.height_m().unwrap();
        assert!(
            (h - want).abs() < 0.75,
            "{}: {h} m, want {want}",
            t.recording
        );
    }
}

/// The building protocol (`sim = "building"`): each floor's survey stays on
/// its floor, walks its own routes (another floor's surveyors walk others),
/// twice each; the visitors are the same for every floor's config, two
/// starting on each floor, and each changes floor once.
#[test]
fn the_building_protocol_surveys_each_floor_and_sends_visitors_between_them() {
    let (s0, t0) = sim::building_protocol(1, 0);
    let (s2, t2) = sim::building_protocol(1, 2);
    assert_eq!((s0.len(), t0.len()), (8, 6));
    for (floor, survey) in [(0i16, &s0), (2, &s2)] {
        for t in survey {
            assert!(
                t.samples.iter().all(|s| s.floor == Some(floor)),
                "{}",
                t.recording
            );
            assert_eq!(t.floor, Some(floor));
        }
    }
    let route = |t: &magloc_train::import::OwnedTrace| {
        t.samples
            .iter()
            .step_by(50)
            .map(|s| s.position.unwrap())
            .collect::<Vec<_>>()
    };
    assert_ne!(route(&s0[0]), route(&s2[0]));
    for (a, b) in t0.iter().zip(&t2) {
        assert_eq!(a.recording, b.recording);
        assert_eq!(a.samples.len(), b.samples.len());
        assert_eq!(route(a), route(b));
    }
    let mut starts = [0; 3];
    for t in &t0 {
        let floors: Vec<i16> = t.samples.iter().map(|s| s.floor.unwrap()).collect();
        assert_eq!(floors.windows(2).filter(|w| w[0] != w[1]).count(), 1);
        starts[floors[0] as usize] += 1;
    }
    assert_eq!(starts, [2, 2, 2]);
}
