//! The map of places on IPIN floor 0's real survey: it grows with the
//! corridors walked, not with how often they were walked, and a walk
//! played backwards lands on the places it passed.

mod common;
use common::data;

use magloc_train::config::Config;
use magloc_train::places::Places;

/// `configs/ipin-floor0.toml` with its training recordings replaced.
fn survey(train: &str) -> Vec<magloc_train::import::OwnedTrace> {
    split(train, r#"["IPIN2023_T3_TrainingTrial21_repetition03.txt"]"#).0
}

/// `configs/ipin-floor0.toml` with its recordings replaced: its training
/// and validation walks.
fn split(
    train: &str,
    test: &str,
) -> (
    Vec<magloc_train::import::OwnedTrace>,
    Vec<magloc_train::import::OwnedTrace>,
) {
    let (_dir, cfg) = config("ipin-floor0.toml", Some((train, test)));
    magloc_train::split::load_split(&cfg).unwrap()
}

/// `configs/NAME` read from a copy in a temporary folder (returned, to
/// keep), its data root the test data's and, where given, its training and
/// validation recordings replaced.
fn config(name: &str, recordings: Option<(&str, &str)>) -> (tempfile::TempDir, Config) {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let text = std::fs::read_to_string(root.join("configs").join(name)).unwrap();
    let mut lines: Vec<String> = Vec::new();
    for l in text.lines() {
        match recordings {
            Some((train, _)) if l.starts_with("train = ") => lines.push(format!("train = {train}")),
            Some((_, test)) if l.starts_with("test = ") => lines.push(format!("test = {test}")),
            _ => lines.push(l.to_string()),
        }
        if l == "[data]" {
            lines.push(format!("root = {:?}", data()));
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    std::fs::write(&p, lines.join("\n")).unwrap();
    let cfg = Config::read(&p).unwrap();
    (dir, cfg)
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

/// The mean distance from the truth of estimates at a point a second of
/// `t`, from its true start.
fn mean_error(
    t: &magloc_train::import::OwnedTrace,
    locate: impl Fn(usize, [f32; 2], &[usize]) -> Vec<[f32; 2]>,
) -> f64 {
    let from = t.samples.iter().position(|s| s.position.is_some()).unwrap();
    let at: Vec<usize> = (from..t.samples.len())
        .step_by(50)
        .filter(|&i| t.samples[i].position.is_some())
        .collect();
    let est = locate(from, t.samples[from].position.unwrap(), &at);
    let e: f64 = at
        .iter()
        .zip(&est)
        .map(|(&i, e)| {
            let p = t.samples[i].position.unwrap();
            f64::from((e[0] - p[0]).hypot(e[1] - p[1]))
        })
        .sum();
    e / at.len() as f64
}

#[test]
fn the_place_filter_follows_the_survey_walked_the_other_way() {
    // The other way, facing the way walked (`magloc backwards --turned`):
    // the compass says so too.
    use magloc_train::dataset::AttitudeSource::Mahony;
    use magloc_train::placefilter::{PlaceConfig, PlaceFilter};
    let (survey, walks) = split(
        r#"["IPIN2023_T3_TrainingTrial0?_repetition01.txt", "IPIN2023_T3_TrainingTrial0?_repetition02.txt"]"#,
        r#"["IPIN2023_T3_TrainingTrial0?_repetition03.txt"]"#,
    );
    assert_eq!((survey.len(), walks.len()), (10, 5));
    let places = PlaceFilter::build(&survey, Mahony, PlaceConfig::default()).unwrap();
    let cfg = magloc_train::config::FilterConfig {
        block: 25,
        ..Default::default()
    };
    let passes = magloc_train::pathfilter::PathMap::build(&survey, Mahony, cfg).unwrap();
    let (mut p_sum, mut s_sum, mut p_fwd) = (0.0, 0.0, 0.0);
    for walk in &walks {
        let back = magloc_train::attitude::turned_round(&walk.played_backwards());
        let by_places = |t: &magloc_train::import::OwnedTrace| {
            mean_error(t, |from, start, at| {
                places.locate(t, from, Some(start), at).unwrap()
            })
        };
        let by_passes = |t: &magloc_train::import::OwnedTrace| {
            mean_error(t, |from, start, at| {
                magloc_train::pathfilter::locate(&passes, t, from, Some(start), at).unwrap()
            })
        };
        let (pf, pb, sb) = (by_places(walk), by_places(&back), by_passes(&back));
        eprintln!(
            "{}: places {pf:.2} m as walked, {pb:.2} m backwards; passes {sb:.2} m backwards",
            walk.recording
        );
        p_sum += pb / walks.len() as f64;
        s_sum += sb / walks.len() as f64;
        p_fwd += pf / walks.len() as f64;
    }
    eprintln!(
        "backwards: places {p_sum:.2} m ({} places, {} states, {} B), passes {s_sum:.2} m ({} nodes); as walked: places {p_fwd:.2} m",
        places.places(),
        places.len(),
        places.stored_bytes(),
        passes.len()
    );
    // The map of passes has no state for the other way; the map of places
    // does.
    assert!(
        p_sum < 0.4 * s_sum,
        "places {p_sum:.2} m, passes {s_sum:.2} m backwards"
    );
    assert!(
        p_sum < 2.0 && p_fwd < 2.0,
        "{p_sum:.2} m backwards, {p_fwd:.2} m as walked"
    );
    // Memory with the corridor: a few bytes a place, not a node a block.
    assert!(places.len() < passes.len() / 2);
    assert!(places.stored_bytes() < 24 * places.places());
}

#[test]
fn the_place_filter_in_a_weight_file_gives_the_host_filter_s_positions_bit_for_bit() {
    // The place filter as `magloc export` stores it, run by the pipeline the
    // board runs (`Locator`, here the host's build of it), on a real walk:
    // the positions `magloc places --locate` computes, bit for bit, with
    // and without a start.
    use magloc_shared::pipeline::locator::{HostLocator, Reading};
    use magloc_train::dataset::AttitudeSource::Mahony;
    use magloc_train::placefilter::{PlaceConfig, PlaceFilter};
    let (survey, walks) = split(
        r#"["IPIN2023_T3_TrainingTrial0?_repetition01.txt", "IPIN2023_T3_TrainingTrial0?_repetition02.txt"]"#,
        r#"["IPIN2023_T3_TrainingTrial02_repetition03.txt"]"#,
    );
    let map = PlaceFilter::build(&survey, Mahony, PlaceConfig::default()).unwrap();
    let walk = &walks[0];
    let rate = walk.sample_rate_hz;
    // 7 s windows, one a second (the config's).
    let features = magloc_shared::FeatureSpec::paper(1, 350, 50, 16).unwrap();
    let bytes = magloc_train::quantize::export_localiser(
        "places",
        rate,
        features,
        walk.origin,
        [0.0, 0.0],
        None,
        None,
        Some(map.view()),
        magloc_shared::pipeline::attitude::MahonyConfig::default(),
    )
    .unwrap();
    let w = magloc_shared::format::weights::Weights::from_bytes(&bytes).unwrap();
    // Version 11: the step model's tilt limit, fitted on the survey, is
    // carried to the file's filter (version 8), and so are the off-map
    // state's share of the mean state (10, the default's 1) and the
    // gait's facing gain and midpoint (11: IPIN's gait tells the facings
    // apart).
    assert_eq!(w.version, 11);
    assert_eq!(w.place_map.unwrap().params.off_rel, 1.0);
    assert_eq!(w.max_tilt_rate(), map.view().params.pdr.max_tilt_rate);
    assert!(w.max_tilt_rate() > 0.0);
    let pdr = map.view().params.pdr;
    assert!(w.facing_gain() > 0.0);
    assert_eq!(w.facing_gain(), pdr.facing_gain);
    assert_eq!(w.place_map.unwrap().params.pdr.facing_mid, pdr.facing_mid);
    let start = walk.samples[349..]
        .iter()
        .find_map(|s| s.position)
        .expect("ground truth");
    for at in [Some(start), None] {
        let mut loc = Box::new(HostLocator::new(w.clone()).unwrap());
        match at {
            Some(p) => loc.set_start(p),
            None => loc.clear_start(),
        }
        let (mut ends, mut board) = (Vec::new(), Vec::new());
        for s in &walk.samples {
            let r = Reading {
                acc: s.acc,
                gyro: s.gyro,
                mag: s.mag,
            };
            if let Some(f) = loc.push(r).unwrap() {
                ends.push(f.index as usize);
                board.push(f.position);
            }
        }
        assert!(board.len() > 100, "{} fixes", board.len());
        assert_eq!(ends[0], 349);
        let host = map.locate(walk, ends[0] + 1, at, &ends).unwrap();
        assert_eq!(host.len(), board.len());
        for (k, (b, h)) in board.iter().zip(&host).enumerate() {
            assert_eq!(
                [b[0].to_bits(), b[1].to_bits()],
                [h[0].to_bits(), h[1].to_bits()],
                "fix {k} (start {at:?}): locator {b:?}, host {h:?}"
            );
        }
    }
}

/// A small survey for the fit's tests: IPIN floor -2's trial 21, reps 1-2.
fn fit_survey() -> Vec<magloc_train::import::OwnedTrace> {
    split(
        r#"["IPIN2023_T3_TrainingTrial21_repetition01.txt", "IPIN2023_T3_TrainingTrial21_repetition02.txt"]"#,
        r#"["IPIN2023_T3_TrainingTrial22_repetition03.txt"]"#,
    )
    .0
}

/// A merge radius set by hand stays as set while the fit moves the places'
/// spacing (the fit scales its own merge radius with the spacing).
#[test]
fn the_fit_keeps_a_merge_radius_set_by_hand_when_it_moves_the_spacing() {
    use magloc_train::placefilter::{fit, PlaceConfig, CANDIDATES};
    let survey = fit_survey();
    let base = PlaceConfig {
        merge_m: 0.8,
        ..PlaceConfig::default()
    };
    // Everything but the spacing kept, the merge radius among them.
    let keep: Vec<String> = CANDIDATES
        .iter()
        .map(|(name, _)| name.to_string())
        .filter(|name| name != "spacing_m")
        .collect();
    assert!(keep.iter().any(|k| k == "merge_m"));
    let (chosen, line) = fit(
        &survey,
        magloc_train::dataset::AttitudeSource::Mahony,
        base,
        &keep,
        false,
        &|_| Ok(None),
    )
    .unwrap();
    assert_eq!(chosen.merge_m, 0.8, "{line}");
    assert!(CANDIDATES[0].1.contains(&chosen.spacing_m), "{line}");
    assert_eq!(
        PlaceConfig {
            spacing_m: base.spacing_m,
            ..chosen
        },
        base,
        "only the spacing may move: {line}"
    );
}

/// The fit tries no map the board cannot hold: with a board that holds
/// fewer states than the finest spacing's map has, that spacing is not
/// chosen, and the line says it was not tried and why.
#[test]
fn the_fit_tries_no_map_the_board_cannot_hold() {
    use magloc_train::placefilter::{fit, PlaceConfig, PlaceFilter, CANDIDATES};
    let survey = fit_survey();
    let attitude = magloc_train::dataset::AttitudeSource::Mahony;
    let finest = CANDIDATES[0].1[0];
    // The fit's maps: its merge radius keeps its share of the spacing.
    let d = PlaceConfig::default();
    let at = |spacing_m: f32| {
        let c = PlaceConfig {
            spacing_m,
            merge_m: spacing_m * d.merge_m / d.spacing_m,
            ..d
        };
        PlaceFilter::build(&survey, attitude, c).unwrap().len()
    };
    let (fine, default) = (at(finest), at(d.spacing_m));
    assert!(
        fine > default,
        "{fine} states at {finest} m, {default} at the default"
    );
    // Everything but the spacing kept.
    let keep: Vec<String> = CANDIDATES
        .iter()
        .map(|(name, _)| name.to_string())
        .filter(|name| name != "spacing_m")
        .collect();
    let misfit = |pf: &PlaceFilter| {
        Ok((pf.len() >= fine).then(|| format!("{} states, the board holds fewer", pf.len())))
    };
    let (chosen, line) = fit(
        &survey,
        attitude,
        PlaceConfig::default(),
        &keep,
        false,
        &misfit,
    )
    .unwrap();
    assert_ne!(chosen.spacing_m, finest, "{line}");
    assert!(
        line.contains(&format!(
            "not tried, the board cannot hold the map: spacing_m={finest}"
        )),
        "{line}"
    );
}

/// `magloc survey-check`'s findings on real surveys: IPIN floor 0 walked
/// once a route rests on one walk everywhere and every walk is off a map
/// of the others; walked twice, neither; ILC site2/F4's survey, whose
/// paths are never repeated, leaves most of its floor plan's corridors
/// out of reach.
#[test]
fn a_survey_check_says_what_a_thin_survey_misses() {
    use magloc_train::workflow::survey::{check, ONE_WALK_SHARE, UNKNOWN_SHARE, WALK_OFF_M};
    let test = r#"["IPIN2023_T3_TrainingTrial21_repetition03.txt"]"#;
    let (_d1, once) = config(
        "ipin-floor0.toml",
        Some((r#"["IPIN2023_T3_TrainingTrial0?_repetition01.txt"]"#, test)),
    );
    let (_d2, twice) = config(
        "ipin-floor0.toml",
        Some((
            r#"["IPIN2023_T3_TrainingTrial0?_repetition01.txt", "IPIN2023_T3_TrainingTrial0?_repetition02.txt"]"#,
            test,
        )),
    );
    let run = |cfg: &Config| {
        let (train, _) = magloc_train::split::load_split(cfg).unwrap();
        check(cfg, &train, false).unwrap()
    };
    let one = run(&once);
    // `magloc export` warns of the places one walk alone made.
    let (train, _) = magloc_train::split::load_split(&once).unwrap();
    let warning = magloc_train::workflow::survey::thin_places(&once, &train)
        .unwrap()
        .expect("a thin survey");
    assert!(warning.contains("rest on one walk alone"), "{warning}");
    for l in one.lines() {
        eprintln!("{l}");
    }
    let places = one.places.places.len();
    assert_eq!(one.walks.len(), 5);
    assert!(
        one.one_walk() as f64 > 0.9 * places as f64,
        "{}",
        one.one_walk()
    );
    assert!(
        one.walks.iter().all(|w| w.mean_m > WALK_OFF_M),
        "{:?}",
        one.walks
    );
    assert!(one.plan.is_none(), "IPIN has no floor plan");
    let found = one.findings();
    assert_eq!(found.len(), 2, "{found:?}");
    assert!(found[0].contains("one walk alone"), "{found:?}");
    assert!(found[1].contains("5 of 5 survey walks"), "{found:?}");
    let two = run(&twice);
    for l in two.lines() {
        eprintln!("{l}");
    }
    assert_eq!(two.walks.len(), 10);
    assert!(
        (two.one_walk() as f64) < ONE_WALK_SHARE * two.places.places.len() as f64,
        "{}",
        two.one_walk()
    );
    assert!(
        two.walks.iter().all(|w| w.mean_m < WALK_OFF_M),
        "{:?}",
        two.walks
    );
    assert!(two.findings().is_empty(), "{:?}", two.findings());
    let (train, _) = magloc_train::split::load_split(&twice).unwrap();
    assert_eq!(
        magloc_train::workflow::survey::thin_places(&twice, &train).unwrap(),
        None
    );
    // Every reference point's walk, twice, sees places the once-walked
    // survey has too.
    assert!(two.places.places.len() as f64 > 0.8 * places as f64);
    let (_d3, ilc) = config("ilc-site2-f4.toml", None);
    let c = run(&ilc);
    for l in c.lines() {
        eprintln!("{l}");
    }
    let plan = c.plan.as_ref().expect("ILC's floor has a plan");
    let (all, unknown) = (plan.walkable_m2(), plan.unknown_m2());
    assert!(all > 0.0 && unknown < all, "{all} {unknown}");
    assert!(unknown / all > UNKNOWN_SHARE, "{unknown} of {all}");
    // The plan and the survey's ground truth agree: most places stand on
    // the plan's walkable floor.
    let on = c
        .places
        .places
        .iter()
        .filter(|p| {
            let (ix, iy) = (
                (p.pos[0] / plan.cell_m) as usize,
                (p.pos[1] / plan.cell_m) as usize,
            );
            ix < plan.size[0] && iy < plan.size[1] && plan.cells[iy * plan.size[0] + ix].0
        })
        .count();
    eprintln!(
        "{on} of {} places on the plan's walkable floor",
        c.places.places.len()
    );
    assert!(on as f64 > 0.8 * c.places.places.len() as f64, "{on}");
    assert!(
        c.findings().iter().any(|f| f.contains("floor plan")),
        "{:?}",
        c.findings()
    );
}
