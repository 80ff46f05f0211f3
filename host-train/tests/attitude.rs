//! The shared attitude filter against the phones' own orientation on slices
//! of real recordings. The bounds are loose (the full figures are in
//! docs/traces.md, from `magloc attitude`), but a wrong frame convention, an inverted
//! quaternion or a sign error in the corrections breaks them by far.

mod common;
use common::{data, ipin_slice};

use magloc_shared::pipeline::attitude::MahonyConfig;
use magloc_train::attitude::{world_field, Comparison};
use magloc_train::eval::percentile;
use magloc_train::import::{self, Format, Options, OwnedTrace};

fn ipin_trace(name: &str, until: f64) -> OwnedTrace {
    let slice = ipin_slice(name, until);
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join(name);
    std::fs::write(&input, slice).unwrap();
    import::import(Format::Ipin, &[input], dir.path(), &Options::default())
        .unwrap()
        .remove(0)
        .trace
}

#[test]
fn filter_agrees_with_the_phone_on_a_real_walk() {
    let t = ipin_trace("IPIN2023_T3_TrainingTrial02_repetition02.txt", 90.0);
    let nine = Comparison::of(&t, MahonyConfig::default(), true, 5.0);
    assert!(nine.tilt.len() > 3000);
    let (tilt, heading) = (
        percentile(&nine.tilt, 50.0),
        percentile(&nine.heading, 50.0),
    );
    assert!(tilt < 3.0, "median tilt difference {tilt} deg");
    assert!(heading < 10.0, "median heading difference {heading} deg");
    // Without the magnetometer the heading drifts, but the tilt does not.
    let six = Comparison::of(&t, MahonyConfig::default(), false, 5.0);
    assert!(percentile(&six.tilt, 50.0) < 3.0);
}

#[test]
fn ilc_walk_agrees_too() {
    let path = data().join("indoor-location-competition-20-sample/data/site2/F4/path_data_files/5dd3bbcb44333f00067aa7fa.txt");
    let dir = tempfile::tempdir().unwrap();
    let t = import::import(Format::Ilc, &[path], dir.path(), &Options::default())
        .unwrap()
        .remove(0)
        .trace;
    let c = Comparison::of(&t, MahonyConfig::default(), true, 5.0);
    assert!(percentile(&c.tilt, 50.0) < 4.0 && percentile(&c.heading, 50.0) < 10.0);
}

#[test]
fn world_field_matches_the_phones_rotation_of_it() {
    // The field rotated by the filter and by the phone's own orientation:
    // the vertical component and the horizontal magnitude must agree.
    let t = ipin_trace("IPIN2023_T3_TrainingTrial01_repetition01.txt", 90.0);
    let world = world_field(&t, MahonyConfig::default());
    let mut dz = Vec::new();
    let mut dh = Vec::new();
    for (s, w) in t.samples.iter().zip(&world).skip(250) {
        let q = magloc_shared::pipeline::attitude::quat(s.orientation.unwrap());
        let p = magloc_shared::pipeline::attitude::rotate(q, s.mag);
        dz.push((w[2] - p[2]).abs() as f64);
        dh.push((w[0].hypot(w[1]) - p[0].hypot(p[1])).abs() as f64);
    }
    let (z, h) = (percentile(&dz, 50.0), percentile(&dh, 50.0));
    println!("median |dz| {z:.3} uT, |dh| {h:.3} uT");
    assert!(z < 1.0 && h < 1.0, "median |dz| {z} uT, |dh| {h} uT");
}
