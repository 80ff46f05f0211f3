//! The firmware application on the emulated STM32F405 (QEMU netduinoplus2)
//! against the host: a weight file exported from a CNN+GRU trained on IPIN
//! floor 0 (`tests/fixtures/ipin-floor0.mlw`, from `magloc export`), on real
//! IPIN walks it never trained on, read by the board over semihosting and
//! replayed through its real sensor drivers. The board's positions must be
//! `magloc predict`'s, bit for bit; bad weights must be refused without a
//! panic; the binary's sizes are pinned.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Duration;

use magloc_shared::board::contract::{board_argv, FaultSpan, FixLine};
use magloc_shared::format::signature::KeyId;
use magloc_tests::repo_root;
use magloc_train::flash::QEMU_BOARD;
use magloc_train::floor::Localiser;
use magloc_train::import::{self, Format, OwnedTrace};
use magloc_train::inference::{QuantModel, Start, DEFAULT_SEED, DEFAULT_START_NOISE_M};

const IPIN: &str = "ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)";

fn data() -> PathBuf {
    std::env::var_os("MAGLOC_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("../shared/data"))
}

fn elf() -> &'static Path {
    static ELF: OnceLock<PathBuf> = OnceLock::new();
    ELF.get_or_init(|| {
        magloc_train::board::build_firmware(&repo_root(), "magloc-firmware", true)
            .expect("firmware builds")
    })
}

fn model() -> QuantModel {
    QuantModel::load(&repo_root().join("tests/fixtures/ipin-floor0.mlw")).unwrap()
}

/// `file` signed with the development key (the firmware built from this
/// checkout trusts it) for `release`.
fn signed(file: &[u8], release: u32) -> Vec<u8> {
    magloc_train::keys::SecretKey::development()
        .sign(file, release)
        .unwrap()
}

/// The recording at `path` imported at `m`'s rate, in its frame.
fn recording(format: Format, path: &Path, m: &QuantModel) -> OwnedTrace {
    let w = m.weights();
    let opts = import::Options {
        rate: w.sample_rate_hz as f64,
        ..Default::default()
    };
    import::parse(format, path, &opts)
        .unwrap()
        .to_trace(w.sample_rate_hz as f64, w.origin)
        .unwrap()
}

/// A validation walk (repetition 3) up to `seconds` after its first
/// ground-truth point, in the model's frame.
fn walk(trial: u32, seconds: f32, m: &QuantModel) -> OwnedTrace {
    let p = data().join(IPIN).join(format!(
        "IPIN2023_T3_TrainingTrial{trial:02}_repetition03.txt"
    ));
    let mut t = recording(Format::Ipin, &p, m);
    let first = t
        .samples
        .iter()
        .find(|s| s.position.is_some())
        .expect("the walk has ground truth")
        .t;
    t.samples.retain(|s| s.t < first + seconds);
    t
}

/// The weight file `magloc export --config C --localiser L` makes for a
/// config, in a temporary directory.
fn localiser(config: &str, l: Localiser, dir: &Path) -> QuantModel {
    let cfg = repo_root().join("configs").join(config);
    localiser_of(std::fs::read_to_string(&cfg).unwrap(), config, l, dir)
}

/// ILC site2 `floor`'s recordings, by name (every 4th of them, from the
/// 4th, is a config's test walk).
fn ilc_walks(floor: &str) -> Vec<PathBuf> {
    let root = data()
        .join("indoor-location-competition-20-sample/data/site2")
        .join(floor)
        .join("path_data_files");
    let mut names: Vec<PathBuf> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    names.sort();
    names
}

/// The checked-in `config` written into `dir`, reading this test's data
/// root: a building's other floor's config beside the building's.
fn beside(config: &str, dir: &Path) {
    let text = std::fs::read_to_string(repo_root().join("configs").join(config)).unwrap();
    let text = text.replacen("[data]", &format!("[data]\nroot = {:?}", data()), 1);
    std::fs::write(dir.join(config), text).unwrap();
}

/// [`localiser`] of a config's text, written as `config` in `dir`.
fn localiser_of(mut text: String, config: &str, l: Localiser, dir: &Path) -> QuantModel {
    // The data root this test reads.
    text = text.replacen("[data]", &format!("[data]\nroot = {:?}", data()), 1);
    let local = dir.join(config);
    std::fs::write(&local, text).unwrap();
    let bytes = magloc_train::workflow::export::export_localiser(&local, Some(l)).unwrap();
    let file = dir.join(config.replace(".toml", ".mlw"));
    std::fs::write(&file, bytes).unwrap();
    QuantModel::load(&file).unwrap()
}

/// Host and board on `traces` from `start`: every run clean, the same bits
/// (positions, and the barometer's heights where the traces have pressure).
fn same_bits(m: &QuantModel, traces: &[OwnedTrace], start: Start) -> Vec<[f32; 2]> {
    let (hds, host) = m
        .predict(traces, start, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let (bds, board, runs) =
        magloc_train::board::predict(m, elf(), traces, start, Duration::from_secs(300)).unwrap();
    for r in &runs {
        assert_eq!(r.exit_code, Some(0), "{r:?}");
        assert!(r.problems.is_empty(), "{:?}", r.problems);
        // In real time at the NUCLEO's 84 MHz, no reading lost.
        let t = r.realtime.expect("the board reports its time");
        assert_eq!(t.lost, 0, "{t:?}");
        assert_eq!(t.clock_hz, 84_000_000);
    }
    assert_eq!(board.len(), host.len());
    assert!(!board.is_empty());
    for (k, (b, h)) in board.iter().zip(&host).enumerate() {
        assert_eq!(
            [b[0].to_bits(), b[1].to_bits()],
            [h[0].to_bits(), h[1].to_bits()],
            "position {k}: board {b:?}, host {h:?}"
        );
        assert_eq!(bds.windows[k].end, hds.windows[k].end);
        assert_eq!(
            bds.windows[k].height_m.map(f32::to_bits),
            hds.windows[k].height_m.map(f32::to_bits),
            "height {k}"
        );
        assert_eq!(bds.windows[k].floor, hds.windows[k].floor, "floor {k}");
    }
    board
}

/// The multi-floor IPIN walk (trial 51 repetition 2: floor 0 down through
/// -1 to -2 and back up, twice): the board reads the trace's pressure
/// through the replayed LPS22HB at its own 10 Hz, and its heights are the
/// host's bit for bit; they follow the recording's own floors (its `POSI`
/// reference points): floor -1 2 to 5 m below floor 0, floor -2 5 to 9 m
/// below (a floor is about 3 m in this museum). With the building's floors
/// in the weight file (version 12; a generic 3.5 m a floor, not this
/// museum's, which no source gives), the board says the floor, the host's
/// bit for bit, and the right one (the nearer reference point's) at more
/// than 85% of the positions (89.5% measured: the misses are on the
/// stairs, between reference points on two floors).
#[test]
fn the_barometer_is_read_on_the_board_and_its_height_follows_the_floors() {
    let m = model();
    let path =
        data().join("ipin2023-track3/multi-floor/IPIN2023_T3_TrainingTrial51_repetition02.txt");
    let t = recording(Format::Ipin, &path, &m);
    assert!(t.has_pressure);
    let traces = [t];
    same_bits(&m, &traces, Start::Noisy);
    let (ds, _) = m
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let mut by_floor: std::collections::BTreeMap<i16, Vec<f32>> = Default::default();
    for w in &ds.windows {
        let (Some(h), Some(f)) = (w.height_m, traces[0].samples[w.end].floor) else {
            continue;
        };
        by_floor.entry(f).or_default().push(h);
    }
    let median = |f: i16| {
        let mut v = by_floor[&f].clone();
        assert!(v.len() > 20, "floor {f}: {} fixes", v.len());
        v.sort_by(f32::total_cmp);
        v[v.len() / 2]
    };
    let (f0, f1, f2) = (median(0), median(-1), median(-2));
    assert!((2.0..5.0).contains(&(f0 - f1)), "{f0} {f1}");
    assert!((5.0..9.0).contains(&(f0 - f2)), "{f0} {f2}");
    // No floor without the building's floors in the file.
    assert!(ds.windows.iter().all(|w| w.floor.is_none()));

    let dir = tempfile::tempdir().unwrap();
    // The fixture predates sites (version 6): this walk's own, on the
    // survey's floor 0.
    assert!(m.frame().site.is_none());
    let mut site = magloc_train::site::SiteInfo::of_survey(&traces).unwrap();
    site.floor = Some(0);
    site.floors = vec![(-2, -7.0), (-1, -3.5), (0, 0.0)];
    let bytes = std::fs::read(repo_root().join("tests/fixtures/ipin-floor0.mlw")).unwrap();
    let stamped = magloc_train::site::stamp(&bytes, &site).unwrap();
    let file = dir.path().join("building.mlw");
    std::fs::write(&file, stamped).unwrap();
    let b = QuantModel::load(&file).unwrap();
    assert_eq!(b.weights().version, 12);
    same_bits(&b, &traces, Start::Noisy);
    let (ds, pred) = b
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let r = magloc_train::inference::Report::of("building", &ds, &pred);
    let f = r.floors.expect("floors said and known");
    assert!(f.scored > 200, "{f:?}");
    assert!(f.share() > 0.85, "{f:?}");
    let said: std::collections::BTreeSet<i16> = ds.windows.iter().filter_map(|w| w.floor).collect();
    assert_eq!(said, [-2, -1, 0].into());
    // Told the walk starts on floor -1 (`--start-floor`, the board's
    // `floor=`), both start there.
    let mut b = b;
    b.set_start_floor(-1).unwrap();
    same_bits(&b, &traces, Start::Noisy);
    let (ds, _) = b
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    assert_eq!(ds.windows[0].floor, Some(-1));
}

/// The building's weight file (`configs/ipin-building.toml`, version 13):
/// floor 0's and floor -2's place maps in one file, floor -1 with none.
/// On the multi-floor walk, board and host move to the other floor's map
/// when the barometer says the floor changed, and on floor -1 carry the
/// walker by steps alone, each fix saying `unmapped` there and nowhere
/// else (from the fix after the one that says the new floor: the map
/// changes from the next reading on); both bit for bit (positions, heights, floors, the flag). The
/// error on the right floor, measured: 3.5 m (1.9 m on floor 0, 1.6 m on
/// floor -2, 5.2 m by steps on floor -1); without steps on stairs the
/// steps overshoot the flights two to one (13.9 m).
#[test]
fn a_building_s_floors_are_followed_on_the_board_from_map_to_map() {
    let dir = tempfile::tempdir().unwrap();
    // Floor -2's config beside the building's, as the building names it.
    beside("ipin-floor-2.toml", dir.path());
    let b = localiser("ipin-building.toml", Localiser::Places, dir.path());
    let w = b.weights();
    assert_eq!(w.version, 13);
    assert!(w.place_map.is_some());
    let storeys = w.storeys.expect("floor -2's map");
    assert_eq!(storeys.len(), 1);
    assert!(storeys.find(-2).unwrap().place_map.is_some());
    let climb = w.climb.expect("the survey has pressure");
    assert!(
        climb.flat_sigma_mps > 0.01 && climb.flat_sigma_mps < 0.2,
        "{climb:?}"
    );
    let path =
        data().join("ipin2023-track3/multi-floor/IPIN2023_T3_TrainingTrial51_repetition02.txt");
    let traces = [recording(Format::Ipin, &path, &b)];
    let (bds, _, runs) =
        magloc_train::board::predict(&b, elf(), &traces, Start::Noisy, Duration::from_secs(300))
            .unwrap();
    same_bits(&b, &traces, Start::Noisy);
    let (ds, pred) = b
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    for (k, (h, bw)) in ds.windows.iter().zip(&bds.windows).enumerate() {
        assert_eq!(h.unmapped, bw.unmapped, "fix {k}");
        // Steps alone exactly where the floor has no map: from the fix
        // after the one that first says the floor (the map changes from
        // the next reading on).
        let changed = k > 0 && ds.windows[k - 1].floor != h.floor;
        if !changed {
            assert_eq!(h.unmapped, h.floor == Some(-1), "fix {k}: {:?}", h.floor);
        }
    }
    assert!(runs[0].unmapped.iter().any(|u| *u));
    let r = magloc_train::inference::Report::of("building", &ds, &pred);
    let f = r.floors.expect("floors said and known");
    assert!(f.share() > 0.85, "{f:?}");
    assert!(f.unmapped > 50, "{f:?}");
    // The maps hold the walker where it has them; steps on stairs carry it
    // between them.
    assert!(f.error_on_mapped_m < 3.0, "{f:?}");
    assert!(f.error_on_right_m < 5.0, "{f:?}");
}

/// ILC site2's F4 and F5 in one file (`configs/ilc-site2-building.toml`,
/// the floor localiser's maps packed: 48,039 B, where the two floors' grids
/// took 173,730 B): a walk of F5 started on floor 5 (`--start-floor 5`,
/// the board's `floor=5`) runs on F5's map and F5's own attitude gains,
/// the positions F5's file alone gives, bit for bit, on the board too.
#[test]
fn a_building_of_two_mall_floors_runs_each_floor_as_its_own_file() {
    let dir = tempfile::tempdir().unwrap();
    beside("ilc-site2-f5.toml", dir.path());
    let mut b = localiser("ilc-site2-building.toml", Localiser::Floor, dir.path());
    let alone = localiser("ilc-site2-f5.toml", Localiser::Floor, dir.path());
    let w = b.weights();
    assert_eq!(w.version, 13);
    assert!(w.floor_map.unwrap().packed.is_some());
    assert!(w.storeys.unwrap().find(5).unwrap().floor_map.is_some());
    assert!(magloc_train::board::board_file(&b).unwrap().len() < 60_000);
    let names = ilc_walks("F5");
    let traces = [recording(Format::Ilc, &names[3], &b)];
    // Without a start, the belief spans both floors' maps (the recording
    // has no pressure, so only a belief over both can say another floor
    // within the walk), the board's floors and positions the host's.
    same_bits(&b, &traces, Start::Unknown);
    let (ds, _) = b
        .predict(&traces, Start::Unknown, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let said: std::collections::BTreeSet<i16> = ds.windows.iter().filter_map(|w| w.floor).collect();
    assert_eq!(said, [4, 5].into(), "the floors said without a start");
    b.set_start_floor(5).unwrap();
    let board = same_bits(&b, &traces, Start::Noisy);
    let (_, own) = alone
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    assert_eq!(board.len(), own.len());
    for (k, (p, q)) in board.iter().zip(&own).enumerate() {
        assert_eq!(p.map(f32::to_bits), q.map(f32::to_bits), "position {k}");
    }
}

/// The simulator's building (three floors of floor maps, a lift; version
/// 14: where the floors connect): a visitor who rides the lift, from a
/// noisy start (on the truth's floor) and from none (the belief over the
/// three floors' maps until the barometer says the ride), on the board as
/// on the host, bit for bit, floors included; with a start, the floor said
/// at the end is the one the visitor rode to.
#[test]
fn a_simulated_building_s_visitor_rides_the_lift_on_the_board() {
    let dir = tempfile::tempdir().unwrap();
    beside("sim-building-1.toml", dir.path());
    beside("sim-building-2.toml", dir.path());
    let m = localiser("sim-building.toml", Localiser::Floor, dir.path());
    let w = m.weights();
    assert_eq!(w.version, 14);
    assert_eq!(w.connectors.unwrap().get(0), Some([22.8, 17.8]));
    assert_eq!(w.storeys.unwrap().len(), 2);
    let (_, visitors) = magloc_train::sim::building_protocol(1, 0);
    let traces = [visitors[0].clone()];
    same_bits(&m, &traces, Start::Noisy);
    same_bits(&m, &traces, Start::Unknown);
    let (ds, _) = m
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let (first, last) = (&ds.windows[0], ds.windows.last().unwrap());
    assert_ne!(first.true_floor, last.true_floor);
    assert_eq!(first.floor, first.true_floor);
    assert_eq!(last.floor, last.true_floor);
}

#[test]
fn the_floor_localiser_runs_bit_for_bit_on_the_board_with_and_without_a_start() {
    let dir = tempfile::tempdir().unwrap();
    let m = localiser("ilc-site2-f4.toml", Localiser::Floor, dir.path());
    let w = m.weights();
    assert!(w.floor_map.is_some() && w.path_map.is_none());
    assert!(matches!(w.head, magloc_shared::format::weights::Head::None));
    // An ILC test walk (every 4th trace by name), in the map's frame.
    let names = ilc_walks("F4");
    let t = recording(Format::Ilc, &names[3], &m);
    let traces = [t];
    let noisy = same_bits(&m, &traces, Start::Noisy);
    // A position every second from the first (not after a 7 s window).
    let step = w.features.step;
    assert_eq!(noisy.len(), traces[0].samples.len() / step);
    let nowhere = same_bits(&m, &traces, Start::Unknown);
    assert_ne!(noisy, nowhere);
    // From the truth's own start the first position is within a few metres
    // of it (the ground truth of the dataset).
    let first = traces[0].samples.iter().find_map(|s| s.position).unwrap();
    let at = same_bits(&m, &traces, Start::At(first));
    assert!(
        (at[0][0] - first[0]).hypot(at[0][1] - first[1]) < 3.0,
        "{:?} {first:?}",
        at[0]
    );
}

#[test]
fn the_path_filter_alone_runs_bit_for_bit_on_the_board_without_a_start() {
    let dir = tempfile::tempdir().unwrap();
    let m = localiser("ipin-floor0.toml", Localiser::Path, dir.path());
    let w = m.weights();
    assert!(w.path_map.is_some() && matches!(w.head, magloc_shared::format::weights::Head::None));
    let traces = [walk(2, 60.0, &m)];
    let noisy = same_bits(&m, &traces, Start::Noisy);
    let nowhere = same_bits(&m, &traces, Start::Unknown);
    assert_eq!(noisy.len(), nowhere.len());
    assert_ne!(noisy, nowhere);
}

#[test]
fn the_place_filter_runs_bit_for_bit_on_the_board_with_and_without_a_start() {
    // IPIN floor 0's config with the place filter as its localiser, every
    // parameter the fit would choose set here (the test's time), from its
    // weight file (`magloc export --config C`).
    let dir = tempfile::tempdir().unwrap();
    let src = repo_root().join("configs/ipin-floor0.toml");
    let text = std::fs::read_to_string(&src).unwrap()
        + "\n[places]\nsigma = 0.7\nturn_sigma = 0.15\nmerge_m = 0.5\np_turn_round = 0.03\n\
           heading_kappa = 4.0\noff_like = 0.0\ntrack_sigma_m = 5.0\nspeed_tau_s = 1.0\n\
           spacing_m = 0.5\nturn_blocks = 3\nstate_at = 1.0\n";
    let m = localiser_of(text, "places.toml", Localiser::Places, dir.path());
    let w = m.weights();
    assert!(w.place_map.is_some() && w.path_map.is_none() && w.floor_map.is_none());
    assert!(matches!(w.head, magloc_shared::format::weights::Head::None));
    // Version 11: the step model refuses the phone's handling (IPIN's
    // calibration figure, before the walk), and the board does too (version
    // 8), the states put the walker at the next place (9), the off-map
    // state is as likely as the mean state (10, the default), and the gait
    // says which way the device faces (11: IPIN's walkers' gait does).
    assert_eq!(w.version, 11);
    assert!(w.max_tilt_rate() > 0.0, "{}", w.max_tilt_rate());
    assert!(w.facing_gain() > 0.0, "{}", w.facing_gain());
    assert_eq!(w.place_map.unwrap().params.state_at, 1.0);
    assert_eq!(w.place_map.unwrap().params.off_rel, 1.0);
    let traces = [walk(2, 60.0, &m)];
    let noisy = same_bits(&m, &traces, Start::Noisy);
    let nowhere = same_bits(&m, &traces, Start::Unknown);
    assert_eq!(noisy.len(), nowhere.len());
    assert_ne!(noisy, nowhere);
    // Near the truth with a start: within 3 m at nine windows in ten of
    // this repeated route (the place filter's mean there is well under
    // 1 m); played backwards (the device still facing the survey's way)
    // too, which takes the gait turning the steps round (without it the
    // steps' heading points the wrong way: 32 m on floor 0's walks), on
    // the board as on the host, bit for bit.
    let far = |traces: &[OwnedTrace], got: &[[f32; 2]]| {
        let ds = magloc_train::dataset::Dataset::build(
            traces,
            &magloc_train::dataset::WindowSpec {
                features: w.features.clone(),
                attitude: magloc_train::dataset::AttitudeSource::Mahony,
            },
        )
        .unwrap();
        let n = got
            .iter()
            .zip(&ds.windows)
            .filter(|(p, win)| (p[0] - win.target[0]).hypot(p[1] - win.target[1]) > 3.0)
            .count();
        assert!(n * 10 < got.len(), "{n} of {} windows over 3 m", got.len());
    };
    far(&traces, &noisy);
    let back = [traces[0].played_backwards()];
    far(&back, &same_bits(&m, &back, Start::Noisy));
}

/// The place filter with a place recogniser (`magloc recognise
/// --output`): the CNN over each window's images scoring regions of the
/// map, weighing the belief every fourth window. Trained here for two
/// epochs (the test's time: the bits, not the skill, are what it checks;
/// `tools/recognise.sh` measures the skill). Version 15, and the board
/// computes the host's positions bit for bit, with and without a start,
/// in real time with no reading lost; the recogniser moves them (they are
/// not the place filter's alone).
#[test]
fn the_place_recogniser_runs_bit_for_bit_on_the_board_with_and_without_a_start() {
    use magloc_shared::format::weights::Head;
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(repo_root().join("configs/ipin-floor0.toml"))
        .unwrap()
        .replacen("[data]", &format!("[data]\nroot = {:?}", data()), 1)
        .replacen("epochs = 20", "epochs = 2", 1);
    let local = dir.path().join("recogniser.toml");
    std::fs::write(&local, text).unwrap();
    let cfg = magloc_train::config::Config::read(&local).unwrap();
    let (train, _) = magloc_train::split::load_split(&cfg).unwrap();
    let o = magloc_train::recognise::Options {
        cfg: cfg.clone(),
        region_m: 5.0,
        places: cfg.places,
        every: 4,
        // Weighed whatever the survey would choose (two epochs may not
        // help): one unit.
        weight: Some(1.0),
        offsets: false,
    };
    let mut r = magloc_train::recognise::train(&o, &train).unwrap();
    assert_eq!(r.weight, 4.0 / 7.0);
    // The gate as a survey may choose it.
    r.sure = 0.9;
    let map =
        magloc_train::placefilter::PlaceFilter::build(&train, cfg.features.attitude, cfg.places)
            .unwrap();
    let write = |name: &str, bytes: Vec<u8>| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        QuantModel::load(&p).unwrap()
    };
    let m = write("seeing.mlw", r.weight_file(&cfg, &train, &map).unwrap());
    let alone = write(
        "alone.mlw",
        magloc_train::workflow::export::place_file(&cfg, &train, &map).unwrap(),
    );
    let w = m.weights();
    assert_eq!((w.version, w.recognise_every), (15, 4));
    assert!(w.place_map.is_some() && matches!(w.head, Head::Landmarks { .. }));
    let traces = [walk(4, 40.0, &m)];
    let noisy = same_bits(&m, &traces, Start::Noisy);
    let nowhere = same_bits(&m, &traces, Start::Unknown);
    assert_ne!(noisy, nowhere);
    let (_, without) = alone
        .predict(&traces, Start::Unknown, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    assert_eq!(without.len(), nowhere.len());
    assert_ne!(without, nowhere);
}

#[test]
fn no_reading_is_lost_on_whole_walks_and_a_board_too_slow_counts_what_it_lost() {
    use magloc_shared::board::contract::clock_arg;
    let dir = tempfile::tempdir().unwrap();
    // The default weight file for IPIN floor 0, on all five repetition-3
    // walks, whole: host and board bit for bit, and (`same_bits`) no
    // reading lost at 50 Hz on an 84 MHz board.
    let m = localiser("ipin-floor0.toml", Localiser::Path, dir.path());
    let traces: Vec<OwnedTrace> = (1..=5).map(|k| walk(k, f32::INFINITY, &m)).collect();
    same_bits(&m, &traces, Start::Noisy);
    // The board's time is the recording's: each reading at its recorded
    // time (readings / rate seconds, to two reading periods: the end of the
    // trace is seen at the tick after its last reading).
    let (_, _, runs) = magloc_train::board::predict(
        &m,
        elf(),
        &traces[3..4],
        Start::Noisy,
        Duration::from_secs(300),
    )
    .unwrap();
    let t = runs[0].realtime.unwrap();
    let fed = (traces[3].samples.len() - runs[0].offset) as f64;
    let rate = f64::from(m.weights().sample_rate_hz);
    assert!(
        (t.seconds() - fed / rate).abs() <= 2.0 / rate,
        "{} s on the board for {fed} readings at {rate} Hz",
        t.seconds()
    );
    assert!(t.awake < t.total / 10, "{t:?}");
    // At 1 MHz the pipeline (about 0.7 M instructions every 10 readings)
    // cannot keep up: the queue fills and the board counts every reading
    // it lost, and still ends its trace.
    let (_, board, runs) = magloc_train::board::predict_with(
        &m,
        elf(),
        &traces[3..4],
        Start::Noisy,
        Duration::from_secs(300),
        &[clock_arg(1_000_000)],
    )
    .unwrap();
    assert_eq!(runs[0].exit_code, Some(0));
    let slow = runs[0].realtime.unwrap();
    assert!(slow.queue_full > 0, "{slow:?}");
    assert_eq!(slow.lost, slow.replaced + slow.queue_full);
    assert_eq!(slow.queue_peak, 63);
    assert!(slow.awake > slow.total * 9 / 10, "{slow:?}");
    // The board logs each run of readings it lost; the host, told of them,
    // gives the board's positions bit for bit (the same readings, the same
    // gaps), and they are not the positions of the whole walk.
    let gaps = &runs[0].gaps;
    assert!(!gaps.is_empty());
    let in_gaps: u32 = gaps.iter().map(|g| g.count).sum();
    assert!(
        in_gaps <= slow.lost,
        "{in_gaps} in gaps, {} lost",
        slow.lost
    );
    let (_, host) = m
        .predict_with_gaps(
            &traces[3..4],
            Start::Noisy,
            DEFAULT_START_NOISE_M,
            DEFAULT_SEED,
            std::slice::from_ref(gaps),
        )
        .unwrap();
    assert_eq!(board.len(), host.len());
    for (k, (b, h)) in board.iter().zip(&host).enumerate() {
        assert_eq!(
            [b[0].to_bits(), b[1].to_bits()],
            [h[0].to_bits(), h[1].to_bits()],
            "position {k}"
        );
    }
    let (_, whole) = m
        .predict(
            &traces[3..4],
            Start::Noisy,
            DEFAULT_START_NOISE_M,
            DEFAULT_SEED,
        )
        .unwrap();
    assert_ne!(whole, host);
}

#[test]
fn the_board_gives_the_hosts_positions_bit_for_bit_on_real_walks() {
    let m = model();
    let traces = [walk(2, 60.0, &m), walk(5, 60.0, &m)];
    let (hds, host) = m
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let (bds, board, runs) =
        magloc_train::board::predict(&m, elf(), &traces, Start::Noisy, Duration::from_secs(300))
            .unwrap();
    for r in &runs {
        assert_eq!(r.exit_code, Some(0), "{r:?}");
        assert!(r.problems.is_empty(), "{:?}", r.problems);
        assert!(r.summary.contains(", 0 errors"), "{}", r.summary);
    }
    // Both walks give positions (a 7 s window every second after the first).
    for tw in &bds.traces {
        assert!(tw.windows.len() >= 40, "{}: {}", tw.name, tw.windows.len());
    }
    assert_eq!(board.len(), host.len());
    for (k, (b, h)) in board.iter().zip(&host).enumerate() {
        assert_eq!(
            [b[0].to_bits(), b[1].to_bits()],
            [h[0].to_bits(), h[1].to_bits()],
            "position {k}: board {b:?}, host {h:?}"
        );
        assert_eq!(bds.windows[k].end, hds.windows[k].end);
    }
    // The fixture carries floor 0's path filter map; fused with it the
    // board follows the walks (truth: the recordings' POSI points).
    assert!(m.weights().path_map.is_some());
    let truth: Vec<[f32; 2]> = bds.windows.iter().map(|w| w.target).collect();
    let e = magloc_train::eval::Errors::of(&board, &truth);
    assert!(e.mean < 3.0, "board mean error {:.2} m", e.mean);

    // The same network without the map: the head's own positions, again
    // the same bits on both.
    let plain = {
        let mut w = m.weights();
        w.path_map = None;
        magloc_train::quantize::with_self_test(w).unwrap()
    };
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("plain.mlw");
    std::fs::write(&file, &plain).unwrap();
    let q = QuantModel::load(&file).unwrap();
    let one = [traces[0].clone()];
    let (_, host) = q
        .predict(&one, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let (_, board_plain, _) =
        magloc_train::board::predict(&q, elf(), &one, Start::Noisy, Duration::from_secs(300))
            .unwrap();
    let bits = |v: &[[f32; 2]]| {
        v.iter()
            .map(|p| [p[0].to_bits(), p[1].to_bits()])
            .collect::<Vec<_>>()
    };
    assert_eq!(bits(&board_plain), bits(&host));
    assert_ne!(
        bits(&board_plain),
        bits(&board[..board_plain.len()]),
        "the map changed nothing"
    );
}

#[test]
fn the_carried_gru_runs_bit_for_bit_on_the_board_with_and_without_the_path_filter() {
    // The fixture's layers as a GRU that carries its state (a version 4
    // file): one state for the walk (one step an update), with and without
    // the path filter, and the pair restarted in turn every 24 windows (two
    // steps an update); the states lie in the work area beside the path
    // filter's belief. The arithmetic is what the test is about, so the
    // fixture's trained layers serve.
    let fixture = model();
    let dir = tempfile::tempdir().unwrap();
    let traces = [walk(2, 60.0, &fixture)];
    let mut runs = Vec::new();
    for (restart, map) in [(0, true), (0, false), (24, true)] {
        let mut w = fixture.weights();
        w.head = w.head.carried(restart).unwrap();
        w.version = w.layout_version();
        if !map {
            w.path_map = None;
        }
        let file = dir.path().join(format!("carried-{restart}-{map}.mlw"));
        std::fs::write(&file, magloc_train::quantize::with_self_test(w).unwrap()).unwrap();
        let m = QuantModel::load(&file).unwrap();
        assert_eq!(m.weights().version, 4);
        let board = same_bits(&m, &traces, Start::Noisy);
        assert!(board.len() >= 40, "{} positions", board.len());
        runs.push(board);
    }
    // The re-run GRU on the same walk gives other positions once its
    // history is full: the state is carried, not re-run.
    let (_, rerun) = fixture
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    assert_eq!(rerun.len(), runs[0].len());
    assert_ne!(rerun, runs[0]);
    assert_ne!(runs[0], runs[1], "the path filter changed nothing");
    assert_ne!(runs[0], runs[2], "the restarts changed nothing");
}

/// The fixture with an alignment added (as `magloc align` adds one), as a
/// weight file on disk.
fn aligned(m: &QuantModel, deep: bool, dir: &Path) -> QuantModel {
    use magloc_shared::pipeline::alignment::{Aligned, Alignment, Frame, Linear};
    use magloc_train::align::DeepOwned;
    let mut w = m.weights();
    let (c, s) = (0.1f32.cos(), 0.1f32.sin());
    let owned = DeepOwned {
        norm: [
            [20.0, -5.0, -40.0],
            [10.0; 3],
            [20.0, -5.0, -40.0],
            [10.0; 3],
        ],
        hidden: 8,
        bytes: [24, 8, 64, 8, 24, 3].map(|n: usize| {
            (0..n)
                .flat_map(|k| ((k as f32 * 0.37).sin() * 0.3).to_le_bytes())
                .collect()
        }),
    };
    // The linear one in the device frame, the deep one in the world frame:
    // both places of the pipeline are exercised.
    w.alignment = Some(if deep {
        Aligned {
            frame: Frame::World,
            map: Alignment::Deep(owned.view()),
        }
    } else {
        Aligned {
            frame: Frame::Device,
            map: Alignment::Linear(Linear {
                rotation: [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]],
                scale: 1.02,
                offset: [1.0, -2.0, 0.5],
            }),
        }
    });
    let p = dir.join(if deep { "deep.mlw" } else { "linear.mlw" });
    std::fs::write(&p, magloc_train::quantize::with_self_test(w).unwrap()).unwrap();
    QuantModel::load(&p).unwrap()
}

#[test]
fn alignments_are_applied_alike_on_the_host_and_the_board() {
    let m = model();
    let traces = [walk(5, 30.0, &m)];
    let (_, plain) = m
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    for deep in [false, true] {
        let a = aligned(&m, deep, dir.path());
        let (_, host) = a
            .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
            .unwrap();
        let (_, board, runs) = magloc_train::board::predict(
            &a,
            elf(),
            &traces,
            Start::Noisy,
            Duration::from_secs(300),
        )
        .unwrap();
        assert_eq!(runs[0].exit_code, Some(0), "{:?}", runs[0]);
        let bits = |v: &[[f32; 2]]| -> Vec<[u32; 2]> {
            v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
        };
        assert!(!host.is_empty());
        assert_eq!(bits(&board), bits(&host), "deep = {deep}");
        // The alignment was applied: the positions moved.
        assert_ne!(bits(&host), bits(&plain), "deep = {deep}");
    }
}

const AALTO: &str = "aalto-solin2018-robot-magnetic/data";

/// The CNN+GRU trained on Aalto's InvenSense sequences 1-4
/// (`configs/aalto-invensense.toml`, `magloc export`; `tools/figures.sh
/// aalto` trains it again and says whether it is this file byte for byte).
fn aalto_model() -> QuantModel {
    QuantModel::load(&repo_root().join("tests/fixtures/aalto-invensense.mlw")).unwrap()
}

/// Aalto `sensor`'s sequence `seq` (world frame, no IMU), its first
/// `seconds` when given.
fn aalto(sensor: &str, seq: u32, seconds: Option<f32>, m: &QuantModel) -> OwnedTrace {
    let p = data()
        .join(AALTO)
        .join(sensor)
        .join(format!("{seq}-mag.csv"));
    let mut t = recording(Format::Aalto, &p, m);
    if let Some(s) = seconds {
        t.samples.retain(|x| x.t < s);
    }
    t
}

/// Host and board on `traces` with `m`: the same bits, every run clean;
/// the positions and their truth.
fn host_and_board_agree(m: &QuantModel, traces: &[OwnedTrace]) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let (_, host) = m
        .predict(traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let (bds, board, runs) =
        magloc_train::board::predict(m, elf(), traces, Start::Noisy, Duration::from_secs(300))
            .unwrap();
    for r in &runs {
        assert_eq!(r.exit_code, Some(0), "{r:?}");
        assert!(r.problems.is_empty(), "{:?}", r.problems);
        let health = r.notes.iter().find(|n| n.starts_with("health:")).unwrap();
        assert!(health.contains("implausible: 0"), "{health}");
    }
    let bits = |v: &[[f32; 2]]| -> Vec<[u32; 2]> {
        v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
    };
    assert_eq!(bits(&board), bits(&host));
    (board, bds.windows.iter().map(|w| w.target).collect())
}

#[test]
fn a_recording_without_an_imu_runs_alike_on_the_host_and_the_board() {
    // Aalto's robot has no accelerometer: its readings used to be judged
    // implausible (specific force 0 g) and every one was dropped.
    let m = aalto_model();
    assert_eq!(
        m.weights().attitude,
        magloc_shared::format::weights::Attitude::World
    );
    let t = aalto("invensense", 5, Some(60.0), &m);
    assert!(!t.has_imu);
    let (board, truth) = host_and_board_agree(&m, &[t]);
    // A 7 s window every second.
    assert!(board.len() >= 50, "{} positions", board.len());
    let e = magloc_train::eval::Errors::of(&board, &truth);
    // The whole of sequence 5 gives 0.88 m (docs/alignment.md); predicting the
    // training mean gives 1.1 m on this square.
    assert!(e.mean < 1.5, "mean error {:.2} m", e.mean);
}

#[test]
fn a_sensor_in_its_own_unit_is_aligned_alike_on_the_host_and_the_board() {
    use magloc_train::align::{align_weights, Method, Segment};
    let m = aalto_model();
    let refs: Vec<OwnedTrace> = (1..=4).map(|k| aalto("invensense", k, None, &m)).collect();
    let target = aalto("trivisio", 1, None, &m);
    assert_eq!(
        target.mag_unit,
        magloc_shared::format::trace::MagUnit::Arbitrary
    );
    let a = align_weights(
        &m.weights(),
        &refs,
        &[target],
        Segment::Time(0.0, 60.0),
        5,
        0.5,
        Method::Linear,
    )
    .unwrap();
    // docs/alignment.md's residual: 56.14 -> 8.12 held out.
    assert!(
        a.before.1 > 40.0 && a.after.1 < 10.0,
        "{:?} -> {:?}",
        a.before,
        a.after
    );
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("trivisio-linear.mlw");
    std::fs::write(&file, &a.bytes).unwrap();
    let q = QuantModel::load(&file).unwrap();
    let t = aalto("trivisio", 5, Some(60.0), &m);
    let (aligned, truth) = host_and_board_agree(&q, std::slice::from_ref(&t));
    assert!(aligned.len() >= 50, "{} positions", aligned.len());
    let e = magloc_train::eval::Errors::of(&aligned, &truth);
    assert!(e.mean < 1.5, "aligned: mean error {:.2} m", e.mean);
    // Without the alignment the field is in the wrong unit for the map:
    // positions still come, on both, and they are worse.
    let (raw, truth) = host_and_board_agree(&m, &[t]);
    let r = magloc_train::eval::Errors::of(&raw, &truth);
    assert!(
        r.mean > e.mean,
        "unaligned {:.2} m, aligned {:.2} m",
        r.mean,
        e.mean
    );
}

#[test]
fn a_trace_that_gives_no_position_is_an_error_with_its_counts() {
    let m = aalto_model();
    // Shorter than one 7 s window.
    let t = aalto("invensense", 5, Some(5.0), &m);
    let e = m
        .predict(
            std::slice::from_ref(&t),
            Start::At([0.0, 0.0]),
            DEFAULT_START_NOISE_M,
            DEFAULT_SEED,
        )
        .unwrap_err()
        .to_string();
    assert!(e.contains("invensense-5: no position"), "{e}");
    assert!(e.contains("a window needs 350 readings"), "{e}");
    let e = magloc_train::board::predict(
        &m,
        elf(),
        &[t],
        Start::At([0.0, 0.0]),
        Duration::from_secs(60),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no position from the board"), "{e}");
    assert!(e.contains("health:"), "{e}");
}

/// Boots the board on `image` (both slots) and `trace`, for `secs` at most,
/// with a new release store.
fn run_with_image(image: &[u8], trace: &OwnedTrace, secs: u64) -> magloc_qemu::Outcome {
    run_board(image, trace, secs, &[])
}

/// [`run_with_image`] with sensor faults.
fn run_board(
    image: &[u8],
    trace: &OwnedTrace,
    secs: u64,
    faults: &[FaultSpan],
) -> magloc_qemu::Outcome {
    let dir = tempfile::tempdir().unwrap();
    let store = dir.path().join("release.bin");
    std::fs::write(&store, []).unwrap();
    boot(image, trace, secs, faults, &store, None)
}

/// Boots the board on `image` and `trace` with the release store `store`
/// (a file that lasts across boots, as the flash sector does), a power cut
/// during its `cut`-th byte written when given.
fn boot(
    image: &[u8],
    trace: &OwnedTrace,
    secs: u64,
    faults: &[FaultSpan],
    store: &Path,
    cut: Option<u32>,
) -> magloc_qemu::Outcome {
    boot_on(elf(), image, trace, secs, faults, store, cut)
}

/// [`boot`] with another firmware ELF.
fn boot_on(
    elf: &Path,
    image: &[u8],
    trace: &OwnedTrace,
    secs: u64,
    faults: &[FaultSpan],
    store: &Path,
    cut: Option<u32>,
) -> magloc_qemu::Outcome {
    use magloc_shared::board::contract::{cut_arg, store_arg};
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("slots.bin");
    std::fs::write(&s, image).unwrap();
    let t = dir.path().join("trace.mlt");
    trace.write(&t).unwrap();
    let mut argv = board_argv(
        t.to_str().unwrap(),
        0,
        magloc_shared::board::contract::BoardStart::Default,
        faults,
    );
    argv.push(store_arg(store.to_str().unwrap()));
    argv.extend(cut.map(cut_arg));
    let qemu = magloc_qemu::Qemu {
        timeout: Duration::from_secs(secs),
        argv,
        extra_args: vec!["-device".into(), QEMU_BOARD.loader_arg(&s)],
        ..Default::default()
    };
    qemu.run(elf).unwrap()
}

fn log(out: &magloc_qemu::Outcome) -> Vec<String> {
    out.lines.iter().map(|l| l.to_string()).collect()
}

/// Slot A holds `good` (sequence 1); slot B is written with `file`
/// (sequence 2), its flash then damaged by `damage`. Both as flashed
/// (signed).
fn image_with_b(good: &[u8], file: &[u8], damage: impl Fn(&mut [u8])) -> Vec<u8> {
    let mut image = QEMU_BOARD.erased();
    let first = QEMU_BOARD.plan(&image, good).unwrap();
    QEMU_BOARD.apply_all(&mut image, &first.steps);
    let plan = QEMU_BOARD.plan_unchecked(&image, file).unwrap();
    assert_eq!(plan.slot, 1);
    QEMU_BOARD.apply_all(&mut image, &plan.steps);
    let at = (QEMU_BOARD.slots[1] - QEMU_BOARD.slots[0]) as usize;
    damage(&mut image[at..at + QEMU_BOARD.slot_len]);
    image
}

#[test]
fn a_bad_slot_b_leaves_the_board_on_slot_a_and_says_why() {
    let m = model();
    let trace = walk(2, 12.0, &m);
    let good = m.bytes.clone();
    let sign = |b: &[u8]| signed(b, 1);
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0x04;
    // The version varint right after the magic: the one after the newest
    // this build reads.
    let future = magloc_shared::format::weights::VERSION + 1;
    let mut version = good.clone();
    version[8] = u8::try_from(future).unwrap();
    let unsupported = format!("Refused(UnsupportedVersion({future}))");
    let cut = good[..good.len() / 3].to_vec();
    // Shapes beyond the board's buffers: a window of 1000 readings.
    let big = {
        let mut w = m.weights();
        w.features.window_len = 1000;
        w.to_bytes().unwrap()
    };
    let none = |_: &mut [u8]| {};
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        (
            "a bit flipped in flash",
            image_with_b(&sign(&good), &sign(&good), |s| s[4000] ^= 0x10),
            "BadBody",
        ),
        (
            "a cut write (no header)",
            image_with_b(&sign(&good), &sign(&good), |s| s[..32].fill(0xFF)),
            "slot B: empty",
        ),
        (
            "a torn header",
            image_with_b(&sign(&good), &sign(&good), |s| s[10] ^= 0x01),
            "BadHeader",
        ),
        // Files the owner signed as they are: the decoder's refusals.
        (
            "a flipped bit in the file",
            image_with_b(&sign(&good), &sign(&flipped), none),
            "Refused(BadCrc",
        ),
        (
            "a truncated file",
            image_with_b(&sign(&good), &sign(&cut), none),
            "Refused(BadCrc",
        ),
        (
            "a future version",
            image_with_b(&sign(&good), &sign(&version), none),
            unsupported.as_str(),
        ),
        (
            "a model too large for the build",
            image_with_b(&sign(&good), &sign(&big), none),
            "TooLarge",
        ),
    ];
    for (what, image, expect) in cases {
        let out = run_with_image(&image, &trace, 60);
        let l = log(&out);
        assert!(out.success(), "{what}: {l:#?}");
        assert!(
            l.iter().any(|x| x.contains(expect)),
            "{what}: nothing says {expect}: {l:#?}"
        );
        assert!(
            l.iter()
                .any(|x| x.starts_with("using slot A (release 1, sequence 1)")),
            "{what}: not on slot A: {l:#?}"
        );
        assert!(
            l.iter().filter_map(|x| FixLine::parse(x)).count() >= 4,
            "{what}: {l:#?}"
        );
    }
}

#[test]
fn with_no_usable_slot_the_board_waits_for_weights() {
    let m = model();
    let trace = walk(2, 10.0, &m);
    let mut image = QEMU_BOARD.erased();
    let out = run_with_image(&image, &trace, 4);
    let l = log(&out);
    assert!(out.timed_out, "{l:#?}");
    assert!(
        l.iter()
            .any(|x| x.contains("no usable weights in either slot")),
        "{l:#?}"
    );
    assert!(
        !l.iter()
            .any(|x| x.starts_with(FixLine::PREFIX) || x.contains("panic")),
        "{l:#?}"
    );
    // A file whose self-test does not hold on the board is not used either.
    let mut w = m.weights();
    let mut t = w.self_test.unwrap();
    t.expect[0] ^= 1;
    w.self_test = Some(t);
    let lie = signed(&w.to_bytes().unwrap(), 1);
    let plan = QEMU_BOARD.plan(&image, &lie).unwrap();
    QEMU_BOARD.apply_all(&mut image, &plan.steps);
    let out = run_with_image(&image, &trace, 4);
    let l = log(&out);
    assert!(out.timed_out, "{l:#?}");
    assert!(l.iter().any(|x| x.contains("SelfTest(Mismatch")), "{l:#?}");
}

/// A release store file in which the board, booted on slot A alone with
/// `a` (signed for release 2), has confirmed release 2.
fn store_at_release_2(a: &[u8], trace: &OwnedTrace, dir: &Path) -> PathBuf {
    let store = dir.join("confirmed-2.bin");
    std::fs::write(&store, []).unwrap();
    let image = magloc_train::board::slot_image(a).unwrap();
    let out = boot(&image, trace, 60, &[], &store, None);
    let l = log(&out);
    assert!(out.success(), "{l:#?}");
    assert!(
        l.iter()
            .any(|x| x.starts_with("release 2 confirmed (was 0")),
        "{l:#?}"
    );
    let bytes = std::fs::read(&store).unwrap();
    assert_eq!(bytes, magloc_shared::format::release::record(2));
    store
}

/// Only the owner's weights, and never backwards: with slot A holding the
/// owner's file (release 2, confirmed), slot B holding an unsigned file,
/// one signed by another key, one with a bit flipped after signing, a file
/// carrying another file's valid signature, or a validly signed older
/// release, the board refuses B with its reason and stays on A.
#[test]
fn the_board_takes_only_the_owners_weights_and_never_an_older_release() {
    use magloc_shared::format::signature::TRAILER_LEN;
    let m = model();
    let trace = walk(2, 12.0, &m);
    let dir = tempfile::tempdir().unwrap();
    let a = signed(&m.bytes, 2);
    let store = store_at_release_2(&a, &trace, dir.path());
    let stranger = magloc_train::keys::SecretKey::generate().unwrap();
    let with_start = |p: [f32; 2]| {
        let mut w = m.weights();
        w.start = Some(p);
        magloc_train::quantize::with_self_test(w).unwrap()
    };
    let (x, y) = (with_start([1.0, 2.0]), with_start([3.0, 4.0]));
    assert_eq!(x.len(), y.len());
    let mut spliced = y.clone();
    let sx = signed(&x, 3);
    spliced.extend_from_slice(&sx[sx.len() - TRAILER_LEN..]);
    let mut flipped = signed(&m.bytes, 3);
    let n = flipped.len();
    flipped[n / 2] ^= 0x08;
    let dev = KeyId::of(&magloc_train::keys::SecretKey::development().public());
    let cases: Vec<(&str, Vec<u8>, String)> = vec![
        (
            "an unsigned file",
            m.bytes.clone(),
            "Signature(Unsigned)".into(),
        ),
        (
            "a file signed by another key",
            stranger.sign(&m.bytes, 3).unwrap(),
            format!("Signature(UntrustedKey({}))", stranger.id()),
        ),
        (
            "one bit flipped after signing",
            flipped,
            format!("Signature(BadSignature({dev}))"),
        ),
        (
            "another file's valid signature",
            spliced,
            format!("Signature(BadSignature({dev}))"),
        ),
        (
            "a validly signed older release",
            signed(&m.bytes, 1),
            "Rollback { release: 1, confirmed: 2 }".into(),
        ),
    ];
    for (what, file, expect) in cases {
        let case_store = dir.path().join("case.bin");
        std::fs::copy(&store, &case_store).unwrap();
        let image = image_with_b(&a, &file, |_| {});
        let out = boot(&image, &trace, 60, &[], &case_store, None);
        let l = log(&out);
        assert!(out.success(), "{what}: {l:#?}");
        assert!(
            l.iter()
                .any(|x| x.contains("slot B passed over") && x.contains(&expect)),
            "{what}: nothing says {expect}: {l:#?}"
        );
        assert!(
            l.iter()
                .any(|x| x.starts_with("using slot A (release 2, sequence 1)")),
            "{what}: not on slot A: {l:#?}"
        );
        assert!(
            l.iter().filter_map(|x| FixLine::parse(x)).count() >= 4,
            "{what}: {l:#?}"
        );
        assert_eq!(
            std::fs::read(&case_store).unwrap(),
            std::fs::read(&store).unwrap()
        );
    }
    // The owner's newer release in B is taken, and confirmed.
    let image = image_with_b(&a, &signed(&m.bytes, 3), |_| {});
    let out = boot(&image, &trace, 60, &[], &store, None);
    let l = log(&out);
    assert!(
        l.iter()
            .any(|x| x.starts_with("using slot B (release 3, sequence 2)")),
        "{l:#?}"
    );
    assert!(
        l.iter()
            .any(|x| x.starts_with("release 3 confirmed (was 2")),
        "{l:#?}"
    );
}

/// A power cut while the board confirms a new release (during any byte of
/// its record) never lowers the confirmed release: at the next boot the
/// torn record is passed over, release 2 still holds, an older release is
/// still refused and the board stays on slot A; booted with the new
/// release again, it confirms it.
#[test]
fn a_power_cut_while_confirming_a_release_never_opens_a_rollback() {
    use magloc_shared::format::release::{record, Record, RECORD_LEN};
    let m = model();
    let trace = walk(2, 12.0, &m);
    let dir = tempfile::tempdir().unwrap();
    let a = signed(&m.bytes, 2);
    let store = store_at_release_2(&a, &trace, dir.path());
    let update = image_with_b(&a, &signed(&m.bytes, 3), |_| {});
    let rollback = image_with_b(&a, &signed(&m.bytes, 1), |_| {});
    for cut in 1..=RECORD_LEN as u32 {
        let s = dir.path().join(format!("cut{cut}.bin"));
        std::fs::copy(&store, &s).unwrap();
        let out = boot(&update, &trace, 60, &[], &s, Some(cut));
        let l = log(&out);
        assert_eq!(out.exit_code, Some(3), "cut {cut}: {l:#?}");
        assert!(
            l.iter().any(|x| x.contains("power cut (injected)")),
            "{l:#?}"
        );
        // Bytes past the file's end are erased flash.
        let mut bytes = std::fs::read(&s).unwrap();
        bytes.resize(2 * RECORD_LEN, 0xFF);
        assert_eq!(bytes[..RECORD_LEN], record(2), "cut {cut}");
        let torn: [u8; RECORD_LEN] = bytes[RECORD_LEN..2 * RECORD_LEN].try_into().unwrap();
        assert_eq!(Record::of(&torn), Record::Torn, "cut {cut}: {torn:02x?}");
        // An older release after the cut: still refused.
        let out = boot(&rollback, &trace, 60, &[], &s, None);
        let l = log(&out);
        assert!(out.success(), "cut {cut}: {l:#?}");
        for expect in [
            "release store: release 2 confirmed",
            "Rollback { release: 1, confirmed: 2 }",
            "using slot A (release 2, sequence 1)",
        ] {
            assert!(
                l.iter().any(|x| x.contains(expect)),
                "cut {cut}: {expect}: {l:#?}"
            );
        }
        assert!(l.iter().any(|x| x.contains("1 torn passed over")), "{l:#?}");
        if cut == 1 || cut == RECORD_LEN as u32 {
            // The update again: taken, and its release confirmed.
            let out = boot(&update, &trace, 60, &[], &s, None);
            let l = log(&out);
            assert!(
                l.iter()
                    .any(|x| x.starts_with("release 3 confirmed (was 2")),
                "cut {cut}: {l:#?}"
            );
            let bytes = std::fs::read(&s).unwrap();
            assert_eq!(bytes[2 * RECORD_LEN..], record(3));
        }
    }
}

/// The firmware as a fleet builds it, with its own key list
/// (`MAGLOC_TRUSTED_KEYS`): it takes the owner's signed file and gives the
/// host's positions bit for bit, does not warn of the development key, and
/// refuses a file signed with the development key.
#[test]
fn a_firmware_built_with_the_owners_key_takes_only_the_owners_weights() {
    use magloc_train::keys::SecretKey;
    let dir = tempfile::tempdir().unwrap();
    let (secret, public, id) = magloc_train::keys::keygen(dir.path(), "owner").unwrap();
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo_root().join("target"))
        .join("owner-key-firmware");
    let elf = magloc_train::board::build_firmware_with(
        &repo_root(),
        "magloc-firmware",
        true,
        &[
            ("MAGLOC_TRUSTED_KEYS", public.as_os_str()),
            ("CARGO_TARGET_DIR", target.as_os_str()),
        ],
    )
    .unwrap();
    let m = model();
    let key = SecretKey::read(&secret).unwrap();
    let file = dir.path().join("owner.mlw");
    std::fs::write(&file, key.sign(&m.bytes, 1).unwrap()).unwrap();
    let owner = QuantModel::load(&file).unwrap();
    assert_eq!(owner.signed.map(|s| s.1), Some(id));
    let traces = [walk(5, 30.0, &m)];
    let (_, host) = owner
        .predict(&traces, Start::Noisy, DEFAULT_START_NOISE_M, DEFAULT_SEED)
        .unwrap();
    let (_, board, runs) = magloc_train::board::predict(
        &owner,
        &elf,
        &traces,
        Start::Noisy,
        Duration::from_secs(300),
    )
    .unwrap();
    assert!(runs[0].problems.is_empty(), "{:?}", runs[0].problems);
    assert!(
        !runs[0].notes.iter().any(|n| n.contains("development key")),
        "{:?}",
        runs[0].notes
    );
    assert!(!board.is_empty());
    let bits = |v: &[[f32; 2]]| -> Vec<[u32; 2]> {
        v.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect()
    };
    assert_eq!(bits(&board), bits(&host));
    // The development key's file in B, newer: refused by this firmware.
    let store = dir.path().join("store.bin");
    std::fs::write(&store, []).unwrap();
    let image = image_with_b(
        &key.sign(&m.bytes, 1).unwrap(),
        &signed(&m.bytes, 2),
        |_| {},
    );
    let out = boot_on(&elf, &image, &traces[0], 60, &[], &store, None);
    let l = log(&out);
    let dev = KeyId::of(&SecretKey::development().public());
    assert!(
        l.iter()
            .any(|x| x.contains(&format!("Signature(UntrustedKey({dev}))"))),
        "{l:#?}"
    );
    assert!(
        l.iter()
            .any(|x| x.starts_with("using slot A (release 1, sequence 1)")),
        "{l:#?}"
    );
}

/// Every state an update passes through (cut after the erase, after each
/// page, before and after the header) boots a valid model: the old one
/// until the header is written, the new one after.
#[test]
fn an_update_cut_at_any_step_leaves_a_valid_model() {
    let m = model();
    let trace = walk(5, 10.0, &m);
    let old = signed(&m.bytes, 1);
    let new = {
        let mut w = m.weights();
        w.start = Some([1.0, 1.0]);
        signed(&magloc_train::quantize::with_self_test(w).unwrap(), 2)
    };
    let mut image = QEMU_BOARD.erased();
    let first = QEMU_BOARD.plan(&image, &old).unwrap();
    QEMU_BOARD.apply_all(&mut image, &first.steps);
    let plan = QEMU_BOARD.plan(&image, &new).unwrap();
    assert!(plan.steps.len() >= 5, "{} steps", plan.steps.len());
    for done in 0..=plan.steps.len() {
        let mut state = image.clone();
        QEMU_BOARD.apply_all(&mut state, &plan.steps[..done]);
        let out = run_with_image(&state, &trace, 60);
        let l = log(&out);
        assert!(out.success(), "after {done} steps: {l:#?}");
        let expect = if done == plan.steps.len() {
            "using slot B (release 2, sequence 2)"
        } else {
            "using slot A (release 1, sequence 1)"
        };
        assert!(
            l.iter().any(|x| x.starts_with(expect)),
            "after {done} steps: {l:#?}"
        );
    }
}

/// Sensor faults injected by the replayer, one after another on a real
/// walk: a bus fault shorter than a gap, a sensor that stops (a gap that
/// restarts the window), a stuck sensor, saturation, all-zero readings, and
/// a six-second outage (which re-bootstraps the GRU). The board must read
/// the whole trace without a panic or a hang, flag the positions whose
/// windows have holes, and give positions again after every fault.
#[test]
fn the_board_survives_sensor_faults_and_recovers() {
    let m = model();
    let trace = walk(2, 95.0, &m);
    let image = magloc_train::board::slot_image(&signed(&m.bytes, 1)).unwrap();
    let clean = run_board(&image, &trace, 120, &[]);
    let faults: Vec<FaultSpan> =
        "bus@500+20;notready@1000+40;stuck@1500+60;saturate@2050+30;zero@2550+30;notready@3050+300"
            .split(';')
            .map(|f| FaultSpan::parse(f).unwrap())
            .collect();
    let out = run_board(&image, &trace, 120, &faults);
    let l = log(&out);
    assert!(out.success(), "{l:#?}");
    assert!(!l.iter().any(|x| x.contains("panic")), "{l:#?}");
    let health = l
        .iter()
        .find(|x| x.starts_with("health: "))
        .expect("a health line");
    let count = |key: &str| -> u32 {
        let i = health
            .find(key)
            .unwrap_or_else(|| panic!("{key} in {health}"))
            + key.len();
        health[i..]
            .trim_start_matches(": ")
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap()
    };
    assert!(count("failed") >= 20 + 40 + 300, "{health}");
    assert!(count("stuck") >= 50, "{health}");
    assert!(count("implausible") >= 60, "{health}");
    assert!(count("restarts") >= 3, "{health}");
    assert!(count("rebootstraps") >= 1, "{health}");
    let fixes = |l: &[String]| -> Vec<(u32, [u32; 2], bool)> {
        l.iter()
            .filter_map(|x| FixLine::parse(x))
            .map(|f| (f.reading, f.bits(), f.degraded))
            .collect()
    };
    let (with, without) = (fixes(&l), fixes(&log(&clean)));
    // Before the first fault, exactly the fault-free positions.
    let early = |v: &[(u32, [u32; 2], bool)]| -> Vec<(u32, [u32; 2], bool)> {
        v.iter().filter(|f| f.0 < 500).cloned().collect()
    };
    assert!(!early(&with).is_empty());
    assert_eq!(early(&with), early(&without));
    // Degraded positions are flagged, and positions come after every fault.
    assert!(with.iter().any(|f| f.2), "no degraded position flagged");
    for end in [520, 1040, 1560, 2080, 2580, 3350] {
        assert!(
            with.iter().any(|f| f.0 > end && f.0 < end + 600),
            "no position within 12 s after the fault ending at reading {end}: {with:?}"
        );
    }
}

/// A recorded walk with NaN, infinite and unphysical values on single axes
/// among good readings (which the board's counts would have turned into a
/// plausible zero): the board drops each as implausible, as the host does,
/// and gives the host's positions bit for bit.
#[test]
fn unphysical_readings_among_good_ones_are_dropped_alike_on_the_host_and_the_board() {
    let m = model();
    let mut trace = walk(2, 60.0, &m);
    let mut bad = 0;
    for (k, s) in trace.samples.iter_mut().enumerate().skip(700) {
        let v = match k % 37 {
            0 => f32::NAN,
            1 if k % 3 == 0 => f32::INFINITY,
            2 if k % 5 == 0 => -1e9,
            _ => continue,
        };
        match k % 3 {
            0 => s.mag[k % 2] = v,
            1 => s.acc[2] = v,
            _ => s.gyro[0] = v,
        }
        bad += 1;
    }
    assert!(bad > 60, "{bad}");
    same_bits(&m, std::slice::from_ref(&trace), Start::Noisy);
    let image = magloc_train::board::slot_image(&signed(&m.bytes, 1)).unwrap();
    let out = run_board(&image, &trace, 120, &[]);
    let l = log(&out);
    assert!(out.success(), "{l:#?}");
    let health = l
        .iter()
        .find(|x| x.starts_with("health: "))
        .expect("a health line");
    let i = health.find("implausible").expect("implausible") + "implausible".len();
    let n: u32 = health[i..]
        .trim_start_matches(": ")
        .split(|c: char| !c.is_ascii_digit())
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert_eq!(n, bad, "{health}");
    eprintln!("{bad} unphysical readings among good ones: the board's implausible count {n}, its positions the host's bit for bit");
}

/// The address of the ELF `file`'s symbol `name` (the linker scripts'
/// `_slot_a_start`, ...).
fn symbol(file: &object::File<'_>, name: &str) -> u32 {
    use object::{Object, ObjectSymbol};
    file.symbols()
        .find(|s| s.name() == Ok(name))
        .unwrap_or_else(|| panic!("{name} in the ELF"))
        .address() as u32
}

/// The slots the linker scripts give each board are the ones declared in
/// `magloc_shared::format::slots` (from which the host's flash plans are built),
/// and the QEMU firmware was linked with them.
#[test]
fn the_linker_scripts_place_the_slots_where_shared_declares_them() {
    use magloc_shared::format::slots::{SlotMap, NUCLEO_F401RE, QEMU_BOARD as QEMU_SLOTS};
    fn region(script: &str, name: &str) -> (u32, u32) {
        let line = script
            .lines()
            .find(|l| l.trim_start().starts_with(&format!("{name} ")))
            .unwrap_or_else(|| panic!("no {name} region"));
        let field = |key: &str| {
            let v = line
                .split(key)
                .nth(1)
                .unwrap()
                .trim_start_matches([' ', '=']);
            v.split([',', ' ']).next().unwrap().to_string()
        };
        let origin = u32::from_str_radix(field("ORIGIN").trim_start_matches("0x"), 16).unwrap();
        let len = field("LENGTH");
        let len = match len.strip_suffix('K') {
            Some(k) => k.parse::<u32>().unwrap() * 1024,
            None => len.parse().unwrap(),
        };
        (origin, len)
    }
    for (file, map) in [
        ("memory-qemu.x", QEMU_SLOTS),
        ("memory-nucleo.x", NUCLEO_F401RE),
    ] {
        let script = std::fs::read_to_string(repo_root().join("firmware").join(file)).unwrap();
        let (a, la) = region(&script, "SLOT_A");
        let (b, lb) = region(&script, "SLOT_B");
        let (r, lr) = region(&script, "RELEASE");
        assert_eq!(
            SlotMap {
                starts: [a, b],
                len: la,
                release: [r, lr],
            },
            map,
            "{file}"
        );
        assert_eq!(la, lb, "{file}");
    }
    let bytes = std::fs::read(elf()).unwrap();
    let file = object::File::parse(&*bytes).unwrap();
    let sym = |n: &str| symbol(&file, n);
    assert_eq!(
        [sym("_slot_a_start"), sym("_slot_b_start"), sym("_slot_len")],
        [QEMU_SLOTS.starts[0], QEMU_SLOTS.starts[1], QEMU_SLOTS.len]
    );
    assert_eq!(QEMU_BOARD.slots.map(|s| s as u32), QEMU_SLOTS.starts);
}

/// Sizes of the firmware's sections (code and vector table, data, bss),
/// pinned as rtic pins its examples' (`ci/expected/*.size`): a change that
/// grows them fails until the file is updated on purpose.
#[test]
fn the_firmware_stays_within_its_pinned_sizes() {
    use object::{Object, ObjectSection, SectionKind};
    let bytes = std::fs::read(elf()).unwrap();
    let file = object::File::parse(&*bytes).unwrap();
    // `.rodata` holds source paths (panic locations of the path dependency
    // magloc-shared), whose length depends on where the checkout is: it is
    // counted against the flash budget (below, the real board's) but not
    // pinned. `.text` varies by a few bytes of alignment padding with the
    // checkout's path too (see the expected file), hence bounds rather
    // than exact sizes.
    let (mut text, mut data, mut bss) = (0u64, 0u64, 0u64);
    for s in file.sections() {
        let name = s.name().unwrap_or("");
        if s.address() == 0 || name.starts_with(".defmt") {
            continue;
        }
        match s.kind() {
            SectionKind::Text => text += s.size(),
            _ if name == ".vector_table" => text += s.size(),
            SectionKind::Data => data += s.size(),
            SectionKind::UninitializedData => bss += s.size(),
            _ => {}
        }
    }
    let path = repo_root().join("tests/expected/magloc-firmware.size");
    let expected = std::fs::read_to_string(&path).unwrap();
    let get = |key: &str| -> u64 {
        expected
            .lines()
            .find_map(|l| l.strip_prefix(key)?.trim().parse().ok())
            .unwrap_or_else(|| panic!("{}: no {key}", path.display()))
    };
    let now = format!("text {text}\ndata {data}\nbss {bss}\n");
    for (key, v) in [("text", text), ("data", data), ("bss", bss)] {
        assert!(
            v <= get(key),
            "{key} grew to {v} bytes (pinned {}): if on purpose, update {} to\n{now}",
            get(key),
            path.display()
        );
    }
    // The flash budget is the real board's: the NUCLEO-F401RE's code goes
    // in sectors 2-5, 224 KiB from `_stext` (`memory-nucleo.x`; its linker
    // refuses more), its vector table in sector 0, and nothing the linker
    // places may be in sector 1, the release store, which flashing the
    // firmware must not erase. The QEMU board's (640 KiB) also holds the
    // trace replayer, which the real board does not: its code and
    // constants are pinned above.
    let nucleo = magloc_train::board::build_firmware_args(
        &repo_root(),
        "nucleo",
        true,
        &[],
        &["--features", "nucleo"],
    )
    .expect("the NUCLEO firmware builds");
    let bytes = std::fs::read(nucleo).unwrap();
    let file = object::File::parse(&*bytes).unwrap();
    // Linked with its own layout (memory-nucleo.x, not the QEMU board's):
    // its slots, release store, code start and stack where the chip has them.
    {
        let nucleo = magloc_shared::format::slots::NUCLEO_F401RE;
        let sym = |n: &str| symbol(&file, n);
        assert_eq!(
            [sym("_slot_a_start"), sym("_slot_b_start"), sym("_slot_len")],
            [nucleo.starts[0], nucleo.starts[1], nucleo.len]
        );
        assert_eq!([sym("_release_start"), sym("_release_len")], nucleo.release);
        assert_eq!(sym("_stext"), nucleo.release[0] + nucleo.release[1]);
        // The F401RE's 96 KiB of SRAM: the stack starts at its top.
        assert_eq!(sym("_stack_start"), 0x2000_0000 + 96 * 1024);
    }
    let [release, release_len] = magloc_shared::format::slots::NUCLEO_F401RE.release;
    let (release, release_end) = (u64::from(release), u64::from(release + release_len));
    let mut flash = 0;
    for s in file.sections() {
        let name = s.name().unwrap_or("");
        if s.address() == 0 || name.starts_with(".defmt") {
            continue;
        }
        let (start, end) = (s.address(), s.address() + s.size());
        if s.kind() != SectionKind::UninitializedData && s.size() > 0 {
            assert!(
                end <= release || start >= release_end || start >= 0x2000_0000,
                "{name} at {start:#x}..{end:#x} is in the release store's sector"
            );
        }
        let code = name != ".vector_table"
            && matches!(
                s.kind(),
                SectionKind::Text | SectionKind::ReadOnlyData | SectionKind::ReadOnlyString
            );
        if code {
            assert!(
                start >= release_end,
                "{name} at {start:#x} is before the code's sectors"
            );
            flash += s.size();
        }
        if name == ".vector_table" {
            assert!(
                end <= release,
                "the vector table ends at {end:#x}, in the release store"
            );
        }
    }
    assert!(
        flash <= 224 * 1024,
        "the NUCLEO's code and constants: {flash} B of its 224 KiB"
    );
}
