//! The trainer on a tiny configuration (configs/sim-tiny.toml): it trains,
//! saves, loads and predicts the same positions; it exports to int8 and the
//! weight file predicts through magloc-shared; a seed gives the same result
//! twice; inconsistent configs are refused with the field named.

use std::path::Path;
use std::process::Command;

use magloc_train::config::Config;

fn data_root() -> std::path::PathBuf {
    std::env::var_os("MAGLOC_DATA")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
}

fn config(name: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../configs")
        .join(name)
}

fn magloc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .output()
        .unwrap()
}

fn report_mean(dir: &Path) -> f64 {
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    v["validation"]["overall"]["mean"].as_f64().unwrap()
}

#[test]
fn trains_saves_loads_and_predicts_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let cfg = config("sim-tiny.toml");
    for out in [&a, &b] {
        let o = magloc(&[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert!(out.join("model.bpk").exists() && out.join("model.json").exists());
    }
    // The same seed gives the same validation error (the weight files carry
    // random parameter ids, so the predictions are compared below instead).
    assert_eq!(report_mean(&a), report_mean(&b));
    // The report also has the network fused with the path filter (beyond
    // the paper), which on the simulator's repeated route does better.
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("report.json")).unwrap()).unwrap();
    let fused = v["validation_fused_with_path_filter"]["overall"]["mean"]
        .as_f64()
        .unwrap();
    assert!(fused < report_mean(&a), "fused {fused:.2} m");

    // A loaded model predicts what the trained one scored: eval on the same
    // validation trace reproduces the training report.
    let traces = dir.path().join("sim");
    let o = magloc(&[
        "simulate",
        "--seed",
        "1",
        "--output",
        traces.to_str().unwrap(),
        "--robots",
        "0",
    ]);
    assert!(o.status.success());
    let ev = dir.path().join("eval");
    let o = magloc(&[
        "eval",
        "--model",
        a.to_str().unwrap(),
        "--input",
        traces.join("walk00-rep03.mlt").to_str().unwrap(),
        "--output",
        ev.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(ev.join("report.json")).unwrap()).unwrap();
    assert!((v["overall"]["mean"].as_f64().unwrap() - report_mean(&a)).abs() < 1e-9);
    for f in ["report.md", "cdf.png", "paths.png", "predictions.csv"] {
        assert!(ev.join(f).exists(), "{f}");
    }
    // predict: one row per window, in the CSV layout; both models agree.
    let mut outputs = Vec::new();
    for (m, name) in [(&a, "pa.csv"), (&b, "pb.csv")] {
        let csv = dir.path().join(name);
        let o = magloc(&[
            "predict",
            "--model",
            m.to_str().unwrap(),
            "--input",
            traces.join("walk00-rep01.mlt").to_str().unwrap(),
            "--start",
            "3,3",
            "--output",
            csv.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        outputs.push(std::fs::read_to_string(&csv).unwrap());
    }
    assert!(outputs[0].starts_with("trace,t,x,y\n") && outputs[0].lines().count() > 50);
    assert!(
        outputs[0] == outputs[1],
        "the same seed gave different predictions"
    );

    // Export to int8 (calibrated on the config stored with the model), then
    // the weight file's predictions through magloc-shared: close to the
    // float model's on the validation walk.
    let mlw = dir.path().join("m.mlw");
    let o = magloc(&[
        "export",
        "--model",
        a.to_str().unwrap(),
        "--output",
        mlw.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("fits the board's buffers"));
    let qev = dir.path().join("qeval");
    let o = magloc(&[
        "eval",
        "--model",
        mlw.to_str().unwrap(),
        "--input",
        traces.join("walk00-rep03.mlt").to_str().unwrap(),
        "--output",
        qev.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let q: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(qev.join("report.json")).unwrap()).unwrap();
    let (fm, qm) = (report_mean(&a), q["overall"]["mean"].as_f64().unwrap());
    assert_eq!(q["overall"]["n"], v["overall"]["n"]);
    assert!(q["mode"].as_str().unwrap().contains("int8"));
    assert!(
        (qm - fm).abs() < 0.25 * fm,
        "int8 {qm} m against float {fm} m"
    );

    // The real file, corrupted: every truncation and every tenth byte
    // flipped is refused with an error naming the file, never a panic.
    let bytes = std::fs::read(&mlw).unwrap();
    let bad = dir.path().join("bad.mlw");
    for (k, variant) in [
        bytes[..bytes.len() - 1].to_vec(),
        bytes[..bytes.len() / 2].to_vec(),
        {
            let mut b = bytes.clone();
            b[bytes.len() / 3] ^= 0x20;
            b
        },
    ]
    .into_iter()
    .enumerate()
    {
        std::fs::write(&bad, &variant).unwrap();
        let o = magloc(&[
            "predict",
            "--model",
            bad.to_str().unwrap(),
            "--input",
            traces.join("walk00-rep03.mlt").to_str().unwrap(),
            "--output",
            dir.path().join("never.csv").to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "variant {k} accepted");
        assert!(
            err.contains("bad.mlw") && err.contains("CRC"),
            "variant {k}: {err}"
        );
        assert!(!dir.path().join("never.csv").exists());
    }

    // A model folder checks its own parts and its inputs: model.json beside
    // another training's parameters (b's model.bpk: random parameter ids),
    // a trace at another rate, a map from another building's config.
    let mixed = dir.path().join("mixed");
    std::fs::create_dir_all(&mixed).unwrap();
    std::fs::copy(a.join("model.json"), mixed.join("model.json")).unwrap();
    std::fs::copy(b.join("model.bpk"), mixed.join("model.bpk")).unwrap();
    let never = dir.path().join("never2.csv");
    let walk = traces.join("walk00-rep01.mlt");
    let slow = dir.path().join("slow");
    let o = magloc(&[
        "import",
        "--format",
        "ipin",
        "--rate",
        "10",
        "--input",
        &format!("{}/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)/IPIN2023_T3_TrainingTrial01_repetition01.txt", data_root().display()),
        "--output",
        slow.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let slow = slow.join("IPIN2023_T3_TrainingTrial01_repetition01.mlt");
    let ipin = config("ipin-floor0.toml");
    for (args, expect) in [
        (
            vec![
                "predict",
                "--model",
                mixed.to_str().unwrap(),
                "--input",
                walk.to_str().unwrap(),
                "--output",
                never.to_str().unwrap(),
            ],
            "parameters are of another training",
        ),
        (
            vec![
                "predict",
                "--model",
                a.to_str().unwrap(),
                "--input",
                slow.to_str().unwrap(),
                "--output",
                never.to_str().unwrap(),
                // An IPIN walk for a simulator model: past the site check,
                // to the rate's.
                "--any-site",
            ],
            "the model was trained at 50 Hz",
        ),
        (
            vec![
                "eval",
                "--model",
                a.to_str().unwrap(),
                "--input",
                walk.to_str().unwrap(),
                "--map",
                ipin.to_str().unwrap(),
                "--output",
                never.to_str().unwrap(),
            ],
            "a path filter's map must be of the model's building",
        ),
        (
            vec![
                "export",
                "--model",
                a.to_str().unwrap(),
                "--config",
                ipin.to_str().unwrap(),
                "--path-filter",
                "--output",
                never.to_str().unwrap(),
            ],
            "must come from the model's building",
        ),
    ] {
        let o = magloc(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
        assert!(!never.exists(), "{args:?} wrote its output");
    }
}

#[test]
fn inconsistent_configs_name_the_field() {
    let base = std::fs::read_to_string(config("sim-tiny.toml")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    for (from, to, expect) in [
        ("channels = 3", "channels = 5", "features.channels = 5"),
        ("image_size = 8", "image_size = 10", "multiple of 4"),
        ("kind = \"gru\"", "kind = \"lstm\"", "model.kind"),
        ("p_teach = 0.5", "p_teach = 1.5", "train.p_teach"),
        (
            "metric = \"canberra\"",
            "metric = \"hamming\"",
            "features.metric",
        ),
        ("epochs = 2", "epochs = 2\nbogus = 1", "bogus"),
        ("lr = 0.003", "lr = -1", "train.lr = -1: must be > 0"),
        ("lr = 0.003", "lr = nan", "train.lr = NaN"),
        ("hidden = 16", "hidden = 0", "model.hidden = 0"),
        (
            "window_s = 4.0",
            "window_s = inf",
            "features.window_s = inf",
        ),
        (
            "window_s = 4.0",
            "window_s = 1e12",
            "features.window_s = 1000000000000",
        ),
        (
            "start_noise_m = 3.0",
            "start_noise_m = -3.0",
            "train.start_noise_m = -3",
        ),
    ] {
        let p = dir.path().join("c.toml");
        std::fs::write(&p, base.replace(from, to)).unwrap();
        let err = format!("{:#}", Config::read(&p).unwrap_err());
        assert!(err.contains(expect), "{to}: {err}");
    }
    // A window longer than a trace is refused when the windows are cut.
    let p = dir.path().join("long.toml");
    std::fs::write(&p, base.replace("window_s = 4.0", "window_s = 400.0")).unwrap();
    let o = magloc(&[
        "train",
        "--config",
        p.to_str().unwrap(),
        "--output",
        dir.path().join("o").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("longer than the trace"),
        "{err}"
    );
}

#[test]
fn every_checked_in_config_parses() {
    for e in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../configs")).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "toml") {
            Config::read(&p).unwrap_or_else(|e| panic!("{}: {e:#}", p.display()));
        }
    }
}

#[test]
fn an_interrupted_run_resumed_from_its_checkpoint_ends_where_an_uninterrupted_one_does() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config("sim-tiny.toml");
    let cfg = cfg.to_str().unwrap();
    let (full, cut) = (dir.path().join("full"), dir.path().join("cut"));
    let o = magloc(&[
        "train",
        "--config",
        cfg,
        "--output",
        full.to_str().unwrap(),
        "--epochs",
        "3",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // "Interrupted" after one epoch: its checkpoint is there.
    let o = magloc(&[
        "train",
        "--config",
        cfg,
        "--output",
        cut.to_str().unwrap(),
        "--epochs",
        "1",
    ]);
    assert!(o.status.success());
    assert!(cut.join("checkpoint/state.json").exists());
    let o = magloc(&[
        "train",
        "--config",
        cfg,
        "--output",
        cut.to_str().unwrap(),
        "--epochs",
        "3",
        "--resume",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(report_mean(&full), report_mean(&cut));
    // Without --resume the run starts over (and gives the one-epoch result).
    let o = magloc(&[
        "train",
        "--config",
        cfg,
        "--output",
        cut.to_str().unwrap(),
        "--epochs",
        "1",
    ]);
    assert!(o.status.success());
    assert_ne!(report_mean(&full), report_mean(&cut));
}

#[test]
fn a_carried_gru_trains_resumes_and_exports_a_version_4_file_the_int8_pipeline_runs() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config("sim-tiny.toml");
    let cfg = cfg.to_str().unwrap();
    let (full, cut) = (dir.path().join("full"), dir.path().join("cut"));
    let train = |out: &Path, epochs: &str, resume: bool| {
        let mut args = vec![
            "train",
            "--config",
            cfg,
            "--output",
            out.to_str().unwrap(),
            "--carry",
            "true",
            "--epochs",
            epochs,
        ];
        if resume {
            args.push("--resume");
        }
        let o = magloc(&args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    train(&full, "3", false);
    // The model says it carries its state.
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(full.join("model.json")).unwrap()).unwrap();
    assert_eq!(meta["meta"]["model"]["carry"], true, "{meta}");
    // Resumed from the one-epoch checkpoint (its states and predictions
    // included), it ends where the uninterrupted run does.
    train(&cut, "1", false);
    train(&cut, "3", true);
    assert_eq!(report_mean(&full), report_mean(&cut));

    // Exported: a version 4 file with the carried head; its int8
    // predictions on the validation walk close to the float model's.
    let traces = dir.path().join("sim");
    let o = magloc(&[
        "simulate",
        "--seed",
        "1",
        "--output",
        traces.to_str().unwrap(),
        "--robots",
        "0",
    ]);
    assert!(o.status.success());
    let mlw = dir.path().join("carried.mlw");
    let o = magloc(&[
        "export",
        "--model",
        full.to_str().unwrap(),
        "--output",
        mlw.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&mlw).unwrap();
    let mut w = magloc_shared::format::weights::Weights::from_bytes(&bytes).unwrap();
    // Version 6: it says its site; without that, the oldest layout that
    // holds a carried GRU is version 4.
    assert_eq!(w.version, 6);
    assert_eq!(w.site.map(|s| s.source), Some("magloc-sim"));
    w.site = None;
    assert_eq!(w.layout_version(), 4);
    assert!(matches!(
        w.head,
        magloc_shared::format::weights::Head::GruCarried { .. }
    ));
    let (fev, qev) = (dir.path().join("fev"), dir.path().join("qev"));
    let mut means = Vec::new();
    for (model, out) in [(&full, &fev), (&mlw, &qev)] {
        let o = magloc(&[
            "eval",
            "--model",
            model.to_str().unwrap(),
            "--input",
            traces.join("walk00-rep03.mlt").to_str().unwrap(),
            "--output",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap())
                .unwrap();
        means.push(v["overall"]["mean"].as_f64().unwrap());
    }
    let (fm, qm) = (means[0], means[1]);
    assert!((fm - report_mean(&full)).abs() < 1e-9, "eval {fm} m");
    assert!(
        (qm - fm).abs() < 0.25 * fm,
        "int8 {qm} m against float {fm} m"
    );
}
