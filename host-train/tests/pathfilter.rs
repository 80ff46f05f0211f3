//! The path filter against ground truth: the simulator's walks and IPIN
//! floor 0's real repetitions (truth from the recordings' own POSI points),
//! causality (an estimate never depends on later readings), the walk offset
//! it follows, its fusion with a CNN+GRU, and its parameter checks.

use std::path::Path;

use magloc_train::config::Config;
use magloc_train::config::FilterConfig;
use magloc_train::dataset::{Dataset, WindowSpec};
use magloc_train::eval::Errors;
use magloc_train::import::OwnedTrace;
use magloc_train::pathfilter::{self, PathMap};

fn config(name: &str) -> Config {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut c = Config::read(&repo.join("configs").join(name)).unwrap();
    // The recordings: $MAGLOC_DATA, else ../shared/data beside the checkout.
    if c.data.root.is_none() {
        c.data.root = Some(
            std::env::var_os("MAGLOC_DATA")
                .map(std::path::PathBuf::from)
                .unwrap_or_else(|| repo.join("../shared/data")),
        );
    }
    c
}

/// The config's windows (ends and targets only: no images).
fn windows(cfg: &Config, traces: &[OwnedTrace]) -> Dataset {
    let mut c = cfg.clone();
    c.features.channels = 0;
    c.features.levels = true;
    let spec = WindowSpec {
        features: c.feature_spec().unwrap(),
        attitude: c.features.attitude,
    };
    Dataset::build(traces, &spec).unwrap()
}

fn truth(ds: &Dataset) -> Vec<[f32; 2]> {
    ds.windows.iter().map(|w| w.target).collect()
}

/// Mean error of the filter with `filter` on `cfg`'s split, and of the kNN
/// on world-frame levels (the data README's yardstick) on the same windows.
fn filter_and_knn(cfg: &Config, filter: FilterConfig) -> (Errors, Errors) {
    let (train, test) = magloc_train::split::load_split(cfg).unwrap();
    let map = PathMap::build(&train, cfg.features.attitude, filter).unwrap();
    let ds = windows(cfg, &test);
    let pred = pathfilter::predict(&map, &test, &ds, 3.0, cfg.train.seed, false).unwrap();
    let train_ds = windows(cfg, &train);
    let knn = magloc_train::knn::predict(
        &train_ds,
        &ds,
        cfg.features.image_size,
        magloc_train::knn::KnnInput::Levels,
    );
    (
        Errors::of(&pred, &truth(&ds)),
        Errors::of(&knn, &truth(&ds)),
    )
}

#[test]
fn locates_the_simulators_third_pass() {
    let cfg = config("sim.toml");
    let (f, knn) = filter_and_knn(&cfg, cfg.filter);
    // Measured 0.77 m (kNN 7.5 m): the simulator's truth is exact.
    assert!(f.mean < 1.5, "filter mean {:.2} m", f.mean);
    assert!(
        f.mean * 4.0 < knn.mean,
        "filter {:.2} m, kNN {:.2} m",
        f.mean,
        knn.mean
    );
}

#[test]
fn meets_the_target_on_ipin_floor_0() {
    // Repetitions 1-2 map, repetition 3 is located (the headline protocol),
    // truth interpolated from the recordings' POSI points.
    let cfg = config("ipin-floor0.toml");
    let (f, knn) = filter_and_knn(&cfg, cfg.filter);
    // Measured 0.48 m (1.03 m with the field alone); the trainer issue's
    // target is 3 m, the yardstick's
    // 12.6 m (our kNN on levels, same windows).
    assert!(f.mean < 3.0, "filter mean {:.2} m", f.mean);
    assert!(
        f.mean * 4.0 < knn.mean,
        "filter {:.2} m, kNN {:.2} m",
        f.mean,
        knn.mean
    );
    // Following the walk's field offset is what repetition 3 needs (its
    // phone reads m_z about 3 uT off): without it the error is larger.
    let off = FilterConfig {
        bias_tau_s: 0.0,
        ..cfg.filter
    };
    let (f0, _) = filter_and_knn(&cfg, off);
    assert!(
        f0.mean > f.mean,
        "offset off {:.2} m, on {:.2} m",
        f0.mean,
        f.mean
    );
}

#[test]
fn the_turn_cue_meets_the_target_on_ipin_floor_minus_2_and_finds_a_walker_with_no_start() {
    // The turn of each block (the world-frame gyroscope's vertical axis)
    // weighs the nodes beside the field: IPIN floor -2 (the localiser
    // issue's target 1.2 m; 1.38 m with the field alone), and floor 0 with
    // no start at all.
    let cfg = config("ipin-floor-2.toml");
    assert!(cfg.filter.turn_sigma > 0.0, "on by default");
    let (with, _) = filter_and_knn(&cfg, cfg.filter);
    let field_alone = FilterConfig {
        turn_sigma: 0.0,
        ..cfg.filter
    };
    let (without, _) = filter_and_knn(&cfg, field_alone);
    assert!(with.mean < 1.2, "with the turn {:.2} m", with.mean);
    assert!(
        with.mean < without.mean,
        "with the turn {:.2} m, field alone {:.2} m",
        with.mean,
        without.mean
    );
    let cfg = config("ipin-floor0.toml");
    let (train, test) = magloc_train::split::load_split(&cfg).unwrap();
    let ds = windows(&cfg, &test);
    let no_start = |filter: FilterConfig| {
        let map = PathMap::build(&train, cfg.features.attitude, filter).unwrap();
        let pred = pathfilter::predict(&map, &test, &ds, 3.0, cfg.train.seed, true).unwrap();
        Errors::of(&pred, &truth(&ds)).mean
    };
    let (with, without) = (
        no_start(cfg.filter),
        no_start(FilterConfig {
            turn_sigma: 0.0,
            ..cfg.filter
        }),
    );
    // The localiser issue's target with no start is 1.5 m over the whole
    // walk (2.85 m with the field alone).
    assert!(
        with < 1.5 && with < 0.8 * without,
        "no start: with the turn {with:.2} m, field alone {without:.2} m"
    );
}

#[test]
fn an_estimate_never_depends_on_later_readings() {
    let cfg = config("sim.toml");
    let (train, test) = magloc_train::split::load_split(&cfg).unwrap();
    let map = PathMap::build(&train, cfg.features.attitude, cfg.filter).unwrap();
    let t = &test[0];
    let at: Vec<usize> = (400..t.samples.len()).step_by(50).collect();
    let full = pathfilter::locate(&map, t, 350, Some([1.0, 2.0]), &at).unwrap();
    // The same walk cut after sample `cut`, and with every reading after it
    // replaced by nonsense: the estimates up to the cut are the same bits.
    let cut = at[at.len() / 2];
    let mut short = t.clone();
    short.samples.truncate(cut + 1);
    let mut garbled = t.clone();
    for s in &mut garbled.samples[cut + 1..] {
        s.mag = [500.0, -500.0, 500.0];
    }
    let n = at.iter().filter(|&&q| q <= cut).count();
    let a = pathfilter::locate(&map, &short, 350, Some([1.0, 2.0]), &at[..n]).unwrap();
    let b = pathfilter::locate(&map, &garbled, 350, Some([1.0, 2.0]), &at).unwrap();
    assert_eq!(a, full[..n]);
    assert_eq!(b[..n], full[..n]);
    assert_ne!(
        b[n..],
        full[n..],
        "the garbled readings were not read at all"
    );
}

#[test]
fn fused_with_a_cnn_gru_it_beats_the_network_alone() {
    let cfg_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sim-tiny.toml");
    let dir = tempfile::tempdir().unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(["train", "--config", cfg_path.to_str().unwrap(), "--output"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = magloc_train::inference::Model::load(dir.path()).unwrap();
    let magloc_train::model::Trained::Gru(net) = &m.net else {
        panic!("sim-tiny is a GRU config")
    };
    let cfg = config("sim-tiny.toml");
    let (train, test) = magloc_train::split::load_split(&cfg).unwrap();
    let spec = WindowSpec {
        features: m.saved.features.clone(),
        attitude: m.saved.attitude,
    };
    let ds = Dataset::build(&test, &spec).unwrap();
    let device = burn::tensor::Device::default();
    let alone = magloc_train::inference::predict(
        &m.net,
        &m.saved.meta,
        &ds,
        magloc_train::inference::Deploy {
            start_noise_m: 3.0,
            seed: 1,
            restart_from_truth: false,
        },
        &device,
    );
    let map = PathMap::build(&train, cfg.features.attitude, cfg.filter).unwrap();
    let fused = magloc_train::inference::predict_fused(
        &map,
        &test,
        net,
        &m.saved.meta,
        &ds,
        3.0,
        1,
        &device,
    )
    .unwrap();
    let (a, f) = (
        Errors::of(&alone, &truth(&ds)),
        Errors::of(&fused, &truth(&ds)),
    );
    assert!(
        f.mean < 1.5 && f.mean < a.mean / 2.0,
        "fused {:.2} m, GRU alone {:.2} m",
        f.mean,
        a.mean
    );
    // `magloc eval --map` on the simulator's written trace says the same.
    let sim = dir.path().join("sim");
    let magloc = |args: &[&std::ffi::OsStr]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_magloc"))
            .args(args)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    magloc(&[
        "simulate".as_ref(),
        "--seed".as_ref(),
        "1".as_ref(),
        "--output".as_ref(),
        sim.as_os_str(),
        "--robots".as_ref(),
        "0".as_ref(),
    ]);
    let ev = dir.path().join("eval");
    magloc(&[
        "eval".as_ref(),
        "--model".as_ref(),
        dir.path().as_os_str(),
        "--input".as_ref(),
        sim.join("walk00-rep03.mlt").as_os_str(),
        "--map".as_ref(),
        cfg_path.as_os_str(),
        "--output".as_ref(),
        ev.as_os_str(),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ev.join("report.json")).unwrap()).unwrap();
    assert_eq!(test.len(), 1, "the simulator's default has one walker");
    assert!((v["overall"]["mean"].as_f64().unwrap() - f.mean).abs() < 1e-9);
    assert!(v["mode"].as_str().unwrap().contains("path filter"));
}

#[test]
fn bad_parameters_name_the_field() {
    let d = FilterConfig::default();
    for (set, expect) in [
        ("sigma=-1", "filter.sigma"),
        ("p_jump=1.5", "filter.p_jump"),
        ("moves=[0, 0, 0, 0]", "filter.moves"),
        ("block=0", "filter.block"),
        ("bias_tau_s=-3", "filter.bias_tau_s"),
        ("turn_sigma=-0.1", "filter.turn_sigma"),
        ("turn_blocks=0", "filter.turn_blocks"),
        ("turn_blocks=9", "filter.turn_blocks"),
        ("nope=1", "nope"),
        ("sigma", "NAME=VALUE"),
        ("sigma=\"wide\"", "sigma"),
    ] {
        let err = format!(
            "{:#}",
            pathfilter::with_overrides(&d, &[set.to_string()]).unwrap_err()
        );
        assert!(err.contains(expect), "{set}: {err}");
    }
    // In a config file too, named with the file.
    let base = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs/sim-tiny.toml"),
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    // sim-tiny takes [filter] at its defaults (`defaults = [...]`): the
    // section written instead.
    let base = base.replace("defaults = [\"filter\", ", "defaults = [");
    std::fs::write(&p, format!("{base}\n[filter]\nsigma = 0.0\n")).unwrap();
    let err = format!("{:#}", Config::read(&p).unwrap_err());
    assert!(
        err.contains("filter.sigma") && err.contains("c.toml"),
        "{err}"
    );
}
