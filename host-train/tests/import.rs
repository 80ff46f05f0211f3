//! Importers on slices of the real recordings in ../shared/data: sample
//! counts, the common clock, ground truth through every reference point,
//! malformed lines, and nothing half-written.

use std::path::PathBuf;

mod common;
use common::{data, ipin_slice, IPIN};
use std::process::Command;

use magloc_shared::format::trace::Geodetic;
use magloc_train::geo;
use magloc_train::import::{self, Format, Options, OwnedTrace};

fn first_last(text: &str, kind: &str) -> (f64, f64) {
    let ts: Vec<f64> = text
        .lines()
        .filter(|l| l.starts_with(kind))
        .map(|l| l.split(';').nth(1).unwrap().parse().unwrap())
        .collect();
    (ts[0], *ts.last().unwrap())
}

/// Position of the trace at time `t` (recording time base): interpolated
/// between the two samples around it, or, at the ends of the ground truth's
/// span (where one of them has none), the nearer sample's.
fn position_at(tr: &OwnedTrace, t: f64) -> [f64; 2] {
    let rel = t - tr.t0;
    let k = tr.samples.iter().position(|s| s.t as f64 >= rel).unwrap();
    let (a, b) = (&tr.samples[k - 1], &tr.samples[k]);
    match (a.position, b.position) {
        (Some(pa), Some(pb)) => {
            let w = (rel - a.t as f64) / (b.t as f64 - a.t as f64);
            [0, 1].map(|i| pa[i] as f64 + (pb[i] as f64 - pa[i] as f64) * w)
        }
        (Some(p), None) | (None, Some(p)) => p.map(|v| v as f64),
        (None, None) => panic!("no ground truth around t = {t}"),
    }
}

#[test]
fn ipin_slice_imports_on_one_clock_through_every_posi() {
    let dir = tempfile::tempdir().unwrap();
    let name = "IPIN2023_T3_TrainingTrial01_repetition01.txt";
    let text = ipin_slice(name, 120.0);
    let input = dir.path().join(name);
    std::fs::write(&input, &text).unwrap();
    let out = dir.path().join("traces");
    let done = import::import(Format::Ipin, &[input], &out, &Options::default()).unwrap();
    let tr = OwnedTrace::read(&done[0].output).unwrap();

    // The clock: from the latest first reading to the earliest last one, at 50 Hz.
    let spans = ["ACCE;", "GYRO;", "MAGN;"].map(|k| first_last(&text, k));
    let start = spans.iter().map(|s| s.0).fold(f64::MIN, f64::max);
    let end = spans.iter().map(|s| s.1).fold(f64::MAX, f64::min);
    assert_eq!(tr.t0, start);
    let expected = ((end - start) * 50.0).floor() as usize + 1;
    assert!(
        tr.samples.len().abs_diff(expected) <= 1,
        "{} vs {expected}",
        tr.samples.len()
    );
    assert_eq!(tr.sample_rate_hz, 50.0);
    for (k, s) in tr.samples.iter().enumerate() {
        assert!((s.t as f64 - k as f64 / 50.0).abs() < 1e-4);
    }
    assert_eq!(tr.device, "samsung SM-A520F");
    assert!(tr.has_imu && tr.has_orientation && tr.has_position);
    assert_eq!(tr.floor, Some(0));

    // Ground truth passes through every POSI reference point of the slice.
    let origin = tr.origin.unwrap();
    assert_eq!(
        origin,
        Geodetic {
            lat: 49.461,
            lon: 11.110
        }
    );
    let posi: Vec<(f64, f64, f64)> = text
        .lines()
        .filter(|l| l.starts_with("POSI;"))
        .map(|l| {
            let f: Vec<&str> = l.split(';').collect();
            (
                f[1].parse().unwrap(),
                f[3].parse().unwrap(),
                f[4].parse().unwrap(),
            )
        })
        .collect();
    assert!(posi.len() >= 5, "slice should hold several POSI points");
    for (t, lat, lon) in &posi {
        let want = geo::to_local(origin, *lat, *lon);
        let got = position_at(&tr, *t);
        let err = ((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt();
        // Between two samples 20 ms apart the path may turn at the point: at
        // walking speed that cuts the corner by at most a few centimetres.
        assert!(err < 0.05, "POSI at {t}: {got:?} vs {want:?} ({err} m)");
    }
    // And there is no ground truth before the first or after the last point.
    let before = tr
        .samples
        .iter()
        .filter(|s| tr.t0 + (s.t as f64) < posi[0].0 - 0.02);
    assert!(before.clone().count() > 0 && before.into_iter().all(|s| s.position.is_none()));
}

#[test]
fn malformed_lines_are_skipped_and_counted_or_refuse_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut text = ipin_slice("IPIN2023_T3_TrainingTrial02_repetition01.txt", 20.0);
    let n_lines = text.lines().count();
    text.push_str("MAGN;20.5;1.0;oops;2.0;3.0;0\nACCE;20.6;1.0\n");
    let input = dir.path().join("broken.txt");
    std::fs::write(&input, &text).unwrap();

    let out = dir.path().join("skip");
    let done = import::import(
        Format::Ipin,
        std::slice::from_ref(&input),
        &out,
        &Options::default(),
    )
    .unwrap();
    assert_eq!(done[0].issues.skipped, 2);
    assert!(done[0].issues.examples[0].starts_with(&format!("broken.txt:{}: MAGN", n_lines + 1)));

    let strict = dir.path().join("strict");
    let opts = Options {
        strict: true,
        ..Default::default()
    };
    let err = import::import(Format::Ipin, &[input], &strict, &opts).unwrap_err();
    let msg = format!("{err:#}");
    assert!(
        msg.contains(&format!("broken.txt:{}", n_lines + 1)) && msg.contains("oops"),
        "{msg}"
    );
    assert!(
        !strict.exists() || std::fs::read_dir(&strict).unwrap().count() == 0,
        "a trace was written"
    );
}

#[test]
fn ilc_trace_passes_through_every_waypoint() {
    let path = data().join("indoor-location-competition-20-sample/data/site2/F4/path_data_files/5dd3bbcb44333f00067aa7fa.txt");
    let dir = tempfile::tempdir().unwrap();
    let done = import::import(
        Format::Ilc,
        std::slice::from_ref(&path),
        dir.path(),
        &Options::default(),
    )
    .unwrap();
    let tr = &done[0].trace;
    assert_eq!(tr.floor, Some(4));
    assert!(tr.has_orientation && tr.has_imu && tr.origin.is_none());
    let text = std::fs::read_to_string(&path).unwrap();
    let mut inside = 0;
    for l in text.lines().filter(|l| l.contains("\tTYPE_WAYPOINT\t")) {
        let f: Vec<&str> = l.split('\t').collect();
        let t = f[0].parse::<f64>().unwrap() / 1000.0;
        let want = [f[2].parse::<f64>().unwrap(), f[3].parse::<f64>().unwrap()];
        if t <= tr.t0 || t >= tr.t0 + tr.samples.last().unwrap().t as f64 {
            continue; // outside the sensors' common span
        }
        let got = position_at(tr, t);
        let err = ((got[0] - want[0]).powi(2) + (got[1] - want[1]).powi(2)).sqrt();
        assert!(err < 0.05, "waypoint at {t}: {got:?} vs {want:?}");
        inside += 1;
    }
    assert!(inside >= 12, "{inside} waypoints inside the trace");
}

#[test]
fn aalto_slice_keeps_dense_positions_and_units() {
    let src = data().join("aalto-solin2018-robot-magnetic/data/trivisio");
    let dir = tempfile::tempdir().unwrap();
    let sensor = dir.path().join("trivisio");
    std::fs::create_dir(&sensor).unwrap();
    for part in ["time", "mag", "loc"] {
        let text = std::fs::read_to_string(src.join(format!("1-{part}.csv"))).unwrap();
        let head: String = text.lines().take(1000).map(|l| format!("{l}\n")).collect();
        std::fs::write(sensor.join(format!("1-{part}.csv")), head).unwrap();
    }
    let opts = Options {
        rate: 100.0,
        ..Default::default()
    };
    let done = import::import(
        Format::Aalto,
        &[sensor.join("1-mag.csv")],
        &dir.path().join("out"),
        &opts,
    )
    .unwrap();
    let tr = &done[0].trace;
    assert_eq!(tr.recording, "trivisio-1");
    assert_eq!(
        tr.mag_unit,
        magloc_shared::format::trace::MagUnit::Arbitrary
    );
    assert!(!tr.has_imu && tr.samples.iter().all(|s| s.position.is_some()));
    // Resampled at 100 Hz (Trivisio's own rate) over the slice's time span.
    let times: Vec<f64> = std::fs::read_to_string(sensor.join("1-time.csv"))
        .unwrap()
        .lines()
        .map(|l| l.parse().unwrap())
        .collect();
    let expected = ((times[999] - times[0]) * 100.0).floor() as usize + 1;
    assert!(
        tr.samples.len().abs_diff(expected) <= 1,
        "{} vs {expected}",
        tr.samples.len()
    );
    assert_eq!(tr.t0, times[0]);
    let loc = std::fs::read_to_string(sensor.join("1-loc.csv")).unwrap();
    let first: Vec<f64> = loc
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(|v| v.parse().unwrap())
        .collect();
    let p = tr.samples[0].position.unwrap();
    assert!((p[0] as f64 - first[0]).abs() < 1e-5 && (p[1] as f64 - first[1]).abs() < 1e-5);
}

#[test]
fn every_real_recording_imports() {
    let dir = tempfile::tempdir().unwrap();
    let glob = |sub: &str, ext: &str| -> Vec<PathBuf> {
        let mut v: Vec<PathBuf> = std::fs::read_dir(data().join(sub))
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.to_string_lossy().ends_with(ext))
            .collect();
        v.sort();
        v
    };
    let ipin = glob(IPIN, ".txt");
    assert_eq!(ipin.len(), 21);
    let ilc = glob(
        "indoor-location-competition-20-sample/data/site2/F4/path_data_files",
        ".txt",
    );
    assert_eq!(ilc.len(), 26);
    let mut aalto = Vec::new();
    for s in ["invensense", "nexus", "trivisio"] {
        aalto.extend(glob(
            &format!("aalto-solin2018-robot-magnetic/data/{s}"),
            "-mag.csv",
        ));
    }
    assert_eq!(aalto.len(), 27);
    for (format, files) in [
        (Format::Ipin, ipin),
        (Format::Ilc, ilc),
        (Format::Aalto, aalto),
    ] {
        let done = import::import(format, &files, dir.path(), &Options::default()).unwrap();
        assert_eq!(done.len(), files.len());
        for d in &done {
            assert!(d.trace.samples.len() > 100, "{}", d.input.display());
            assert!(d.trace.has_position, "{}", d.input.display());
        }
    }
}

#[test]
fn cli_import_then_csv() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("t.txt");
    std::fs::write(
        &input,
        ipin_slice("IPIN2023_T3_TrainingTrial03_repetition02.txt", 15.0),
    )
    .unwrap();
    let out = dir.path().join("o");
    let magloc = env!("CARGO_BIN_EXE_magloc");
    let st = Command::new(magloc)
        .args(["import", "--format", "ipin", "--input"])
        .arg(&input)
        .arg("--output")
        .arg(&out)
        .arg("--csv")
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let csv = std::fs::read_to_string(out.join("t.csv")).unwrap();
    let tr = OwnedTrace::read(&out.join("t.mlt")).unwrap();
    assert_eq!(csv.lines().count(), tr.samples.len() + 1);
    assert!(csv.starts_with("t,acc_x"));
    let bad = Command::new(magloc)
        .args(["import", "--format", "gpx", "--input", "x", "--output", "y"])
        .output()
        .unwrap();
    assert!(
        !bad.status.success() && String::from_utf8_lossy(&bad.stderr).contains("unknown format")
    );
}
