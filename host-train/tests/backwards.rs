//! `magloc backwards`: a real walk played backwards passes the same places
//! in the opposite order, at mirrored times, with the gyroscope's rates
//! negated; played backwards again, it is the walk it was.

mod common;
use common::ipin_slice;

use magloc_train::import::OwnedTrace;

fn magloc(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .output()
        .unwrap()
}

/// 90 s of a real IPIN walk imported into `dir`: the trace's path.
fn imported(dir: &std::path::Path) -> std::path::PathBuf {
    let raw = dir.join("walk.txt");
    std::fs::write(
        &raw,
        ipin_slice("IPIN2023_T3_TrainingTrial02_repetition01.txt", 90.0),
    )
    .unwrap();
    let s = |p: &std::path::Path| p.display().to_string();
    let o = magloc(&[
        "import",
        "--format",
        "ipin",
        "--input",
        &s(&raw),
        "--output",
        &s(dir),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    dir.join("walk.mlt")
}

#[test]
fn a_walk_played_backwards_passes_the_same_places_the_other_way() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let fwd = imported(d);
    let s = |p: &std::path::Path| p.display().to_string();
    let back_dir = d.join("back");
    let o = magloc(&["backwards", "--input", &s(&fwd), "--output", &s(&back_dir)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let a = OwnedTrace::read(&fwd).unwrap();
    let b = OwnedTrace::read(&back_dir.join("walk-backwards.mlt")).unwrap();
    assert!(a.samples.iter().any(|s| s.position.is_some()));
    let n = a.samples.len();
    assert_eq!(b.samples.len(), n);
    let end = a.samples[n - 1].t;
    for (i, s) in b.samples.iter().enumerate() {
        let r = &a.samples[n - 1 - i];
        assert_eq!(s.t, end - r.t, "sample {i}");
        assert_eq!(s.gyro, r.gyro.map(|g| -g));
        assert_eq!(
            (s.acc, s.mag, s.orientation, s.position),
            (r.acc, r.mag, r.orientation, r.position)
        );
    }
    // Times run forwards, from 0.
    assert_eq!(b.samples[0].t, 0.0);
    assert!(b.samples.windows(2).all(|w| w[1].t > w[0].t));
    // Played backwards twice: the walk, its times within f32 rounding.
    let again = b.played_backwards();
    for (x, y) in again.samples.iter().zip(&a.samples) {
        assert!((x.t - y.t).abs() < 1e-3);
        assert_eq!((x.gyro, x.position), (y.gyro, y.position));
    }
}

#[test]
fn a_walk_turned_round_reads_the_same_field_facing_the_other_way() {
    use magloc_shared::pipeline::attitude::{quat, rotate};
    use magloc_shared::pipeline::pdr::{device_heading, wrap};
    use magloc_train::dataset::{attitudes, AttitudeSource::Mahony};
    let tmp = tempfile::tempdir().unwrap();
    let a = OwnedTrace::read(&imported(tmp.path())).unwrap();
    let b = magloc_train::attitude::turned_round(&a);
    assert_eq!(b.recording, format!("{}-turned", a.recording));
    let norm = |v: [f32; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    for (x, y) in a.samples.iter().zip(&b.samples) {
        // A rotation: the magnitudes as they were, the rates and the truth
        // untouched.
        assert!((norm(x.acc) - norm(y.acc)).abs() < 1e-3 * norm(x.acc).max(1.0));
        assert!((norm(x.mag) - norm(y.mag)).abs() < 1e-3 * norm(x.mag).max(1.0));
        assert_eq!((x.gyro, x.position, x.t), (y.gyro, y.position, y.t));
    }
    // The attitude filter, run on the turned readings, finds the same
    // heading-free field and a heading half a turn round.
    let (qa, qb) = (
        attitudes(&a, Mahony).unwrap(),
        attitudes(&b, Mahony).unwrap(),
    );
    let settled = 10 * a.sample_rate_hz as usize;
    let mut off: Vec<f32> = Vec::new();
    let mut field: Vec<f32> = Vec::new();
    for i in settled..a.samples.len() {
        off.push(wrap(device_heading(qb[i]) - device_heading(qa[i]) - std::f32::consts::PI).abs());
        let (wa, wb) = (
            rotate(quat(qa[i]), a.samples[i].mag),
            rotate(quat(qb[i]), b.samples[i].mag),
        );
        field.push(
            (wa[2] - wb[2])
                .abs()
                .max((wa[0].hypot(wa[1]) - wb[0].hypot(wb[1])).abs()),
        );
    }
    off.sort_by(f32::total_cmp);
    field.sort_by(f32::total_cmp);
    let (h, f) = (off[off.len() / 2].to_degrees(), field[field.len() / 2]);
    eprintln!(
        "turned: heading off half a turn by {h:.1} deg, heading-free field by {f:.2} uT (medians)"
    );
    assert!(h < 5.0, "{h} deg");
    assert!(f < 0.6, "{f} uT");
}
