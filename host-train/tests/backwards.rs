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

#[test]
fn a_walk_played_backwards_passes_the_same_places_the_other_way() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let raw = d.join("walk.txt");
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
        &s(d),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let fwd = d.join("walk.mlt");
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
