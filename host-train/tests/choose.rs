//! The default localiser chosen on the survey (`[floor] localiser =
//! "auto"`): each walk scored on a map without it, the least error's file
//! written, byte for byte the file of that localiser given by hand.

use std::cell::RefCell;
use std::path::Path;

use magloc_train::choose::{Folds, Locate};
use magloc_train::config::Config;
use magloc_train::floor::Localiser;
use magloc_train::import::OwnedTrace;
use magloc_train::workflow::export::{export_localiser, localiser_file};

fn tiny() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sim-tiny.toml")
}

/// Whether `t` is `o` or made from it (played backwards, turned round).
fn made_from(t: &OwnedTrace, o: &OwnedTrace) -> bool {
    t.recording == o.recording || t.recording.starts_with(&format!("{}-", o.recording))
}

#[test]
fn each_walk_is_scored_on_a_map_without_it_both_ways() {
    let cfg = Config::read(&tiny()).unwrap();
    let (survey, _) = magloc_train::split::load_split(&cfg).unwrap();
    let n = survey.len();
    assert!(n >= 2, "{n} survey walks");
    let folds = Folds::new(&survey, 3.0).unwrap();
    assert_eq!(folds.len(), n.min(magloc_train::choose::FOLDS));
    // A "localiser" that answers the truth moved by (3, 4) m: 5 m at every
    // point, and it sees each walk only on a map made without it.
    let located = RefCell::new(Vec::<(String, [f32; 2])>::new());
    let built = RefCell::new(0usize);
    let e = folds
        .error(|others: &[OwnedTrace]| {
            *built.borrow_mut() += 1;
            let others = others.to_vec();
            let located = &located;
            let locate: Locate<'_> = Box::new(move |t, from, start, at| {
                assert!(
                    others.iter().all(|o| !made_from(t, o)),
                    "{} located on a map with it",
                    t.recording
                );
                assert!(start.is_some() && from < t.samples.len());
                located
                    .borrow_mut()
                    .push((t.recording.clone(), start.unwrap()));
                Ok(at
                    .iter()
                    .map(|&i| {
                        let p = t.samples[i].position.unwrap();
                        [p[0] + 3.0, p[1] + 4.0]
                    })
                    .collect())
            });
            Ok(locate)
        })
        .unwrap();
    for m in [e.mean, e.walked, e.backwards] {
        assert!((m - 5.0).abs() < 1e-4, "{e}");
    }
    assert_eq!(*built.borrow(), folds.len());
    // Every survey walk, as walked and backwards, from START_DRAWS starts
    // each, all different.
    let draws = magloc_train::choose::START_DRAWS;
    let located = located.into_inner();
    assert_eq!(located.len(), 2 * n * draws, "{located:?}");
    for t in &survey {
        let starts: Vec<[f32; 2]> = located
            .iter()
            .filter(|r| r.0 == t.recording)
            .map(|r| r.1)
            .collect();
        assert_eq!(starts.len(), draws, "{}", t.recording);
        for (i, a) in starts.iter().enumerate() {
            assert!(
                starts[i + 1..].iter().all(|b| a != b),
                "{}: {starts:?}",
                t.recording
            );
        }
    }
}

#[test]
fn the_default_file_holds_the_localiser_the_survey_scores_best() {
    let (bytes, line) = localiser_file(&tiny(), None).unwrap();
    // "localiser: X chosen on the survey (...): places 0.44 m (0.40 as
    // walked / 0.48 backwards), path 14.01 m (...), floor 3.33 m (...)"
    let tail = line.rsplit("): ").next().unwrap();
    let score = |name: &str| -> f64 {
        let part = tail
            .split(", ")
            .find_map(|p| p.strip_prefix(&format!("{name} ")))
            .unwrap_or_else(|| panic!("{name} not scored: {line}"));
        part.split(" m (")
            .next()
            .unwrap()
            .parse()
            .unwrap_or_else(|e| panic!("{name}: {e}: {line}"))
    };
    let scores = [
        (Localiser::Places, score("places")),
        (Localiser::Path, score("path")),
        (Localiser::Floor, score("floor")),
    ];
    let best = scores.iter().min_by(|a, b| a.1.total_cmp(&b.1)).unwrap().0;
    let name = line
        .strip_prefix("localiser: ")
        .and_then(|r| r.split_whitespace().next())
        .unwrap();
    assert_eq!(
        name,
        match best {
            Localiser::Places => "places",
            Localiser::Path => "path",
            _ => "floor",
        },
        "{line}"
    );
    assert!(line.contains("chosen on the survey"), "{line}");
    // The same bytes as that localiser given by hand.
    assert!(export_localiser(&tiny(), Some(best)).unwrap() == bytes);
    let other = scores.iter().find(|s| s.0 != best).unwrap().0;
    assert!(export_localiser(&tiny(), Some(other)).unwrap() != bytes);
}
