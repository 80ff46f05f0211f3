//! The map of places on IPIN floor 0's real survey: it grows with the
//! corridors walked, not with how often they were walked, and a walk
//! played backwards lands on the places it passed.

mod common;
use common::data;

use magloc_train::config::Config;
use magloc_train::places::Places;

/// `configs/ipin-floor0.toml` with its training recordings replaced.
fn survey(train: &str) -> Vec<magloc_train::import::OwnedTrace> {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("configs/ipin-floor0.toml")).unwrap();
    let mut lines: Vec<String> = Vec::new();
    for l in text.lines() {
        if l.starts_with("train = ") {
            lines.push(format!("train = {train}"));
        } else if l.starts_with("test = ") {
            lines.push(r#"test = ["IPIN2023_T3_TrainingTrial21_repetition03.txt"]"#.into());
        } else {
            lines.push(l.to_string());
        }
        if l == "[data]" {
            lines.push(format!("root = {:?}", data()));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    std::fs::write(&p, lines.join("\n")).unwrap();
    let cfg = Config::read(&p).unwrap();
    magloc_train::split::load_split(&cfg).unwrap().0
}

#[test]
fn places_grow_with_the_corridors_not_with_the_passes() {
    use magloc_train::dataset::AttitudeSource::Mahony;
    let two = survey(
        r#"["IPIN2023_T3_TrainingTrial0?_repetition01.txt", "IPIN2023_T3_TrainingTrial0?_repetition02.txt"]"#,
    );
    let three = survey(r#"["IPIN2023_T3_TrainingTrial0?_repetition0?.txt"]"#);
    assert_eq!((two.len(), three.len()), (10, 15));
    let a = Places::build(&two, Mahony, 0.5).unwrap();
    let b = Places::build(&three, Mahony, 0.5).unwrap();
    eprintln!(
        "reps 1-2: {} visits, {} places, {:.0} m; reps 1-3: {} visits, {} places, {:.0} m",
        a.visits,
        a.places.len(),
        a.corridor_m(),
        b.visits,
        b.places.len(),
        b.corridor_m()
    );
    // Half as many passes again, and (nearly) the same places.
    assert!(b.visits as f64 > 1.4 * a.visits as f64);
    assert!((b.places.len() as f64) < 1.15 * a.places.len() as f64);
    // Each place holds more than one pass on average: the routes overlap.
    assert!(a.visits as f64 > 1.8 * a.places.len() as f64);
    // A place is a place: its visits' field (both channels together)
    // agrees to within half the spread of the field across the floor.
    let mut within: Vec<f32> = b
        .places
        .iter()
        .filter(|p| p.visits > 1)
        .map(|p| p.spread[0].hypot(p.spread[1]))
        .collect();
    within.sort_by(f32::total_cmp);
    let n = b.places.len() as f32;
    let mean = [0, 1].map(|c| b.places.iter().map(|p| p.field[c]).sum::<f32>() / n);
    let across = (b
        .places
        .iter()
        .map(|p| (p.field[0] - mean[0]).powi(2) + (p.field[1] - mean[1]).powi(2))
        .sum::<f32>()
        / n)
        .sqrt();
    let median = within[within.len() / 2];
    eprintln!(
        "the field within a place (median): {median:.2} uT; across the floor: {across:.2} uT"
    );
    assert!(median < 0.5 * across, "{median} against {across}");
    // Walks played backwards pass the same places the other way: few new
    // places, and most places now known in both directions.
    let mut both = two.clone();
    both.extend(two.iter().map(|t| t.played_backwards()));
    let c = Places::build(&both, Mahony, 0.5).unwrap();
    assert!(
        (c.places.len() as f64) < 1.05 * a.places.len() as f64,
        "{} against {}",
        c.places.len(),
        a.places.len()
    );
    assert!(
        c.both_ways() as f64 > 0.8 * c.places.len() as f64,
        "{} of {}",
        c.both_ways(),
        c.places.len()
    );
    // Its turns against the axis are the forward walks' turns, negated.
    let (mut agree, mut n) = (0, 0);
    for p in &c.places {
        if let [Some(f), Some(r)] = p.turn {
            if f.abs() > 0.3 {
                n += 1;
                agree += usize::from(f * r < 0.0);
            }
        }
    }
    assert!(n > 20 && agree as f64 > 0.9 * n as f64, "{agree} of {n}");
}
