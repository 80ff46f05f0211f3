//! Bad input through the `magloc` binary, as a hostile but realistic user
//! gives it: every case must end with a clean error (exit status 1, or 2
//! for clap's usage errors; never a panic's 101 or a signal), a message
//! that names what was wrong, and no output file. A table of one bad value
//! per option and config key, and a seeded generator of bad values for
//! `import`, `images`, `baseline`, `predict` and `plot`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn magloc(args: &[String]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .env("MAGLOC_DATA", root().join("../shared/data"))
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `args`; checks a clean failure whose message has `expect`, and
/// that `output` was not written. Returns a description of what was wrong
/// with the outcome, if anything.
fn refused(args: &[String], expect: &str, output: &Path) -> Option<String> {
    let o = magloc(args);
    let code = o.status.code();
    let e = stderr(&o);
    let mut wrong = Vec::new();
    if !matches!(code, Some(1) | Some(2)) {
        wrong.push(format!("exit status {code:?}"));
    }
    if e.contains("panicked") {
        wrong.push("a panic".into());
    }
    if !e.contains(expect) {
        wrong.push(format!("no {expect:?} in the message"));
    }
    if output.exists() {
        wrong.push(format!("{} written", output.display()));
    }
    (!wrong.is_empty()).then(|| format!("{args:?}: {}; stderr: {e}", wrong.join(", ")))
}

struct Scene {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    trace: PathBuf,
    raw: PathBuf,
    series: PathBuf,
    weights: PathBuf,
}

fn scene() -> Scene {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().to_path_buf();
    let sim = d.join("sim");
    let o = magloc(&[
        "simulate".into(),
        "--walkers".into(),
        "1".into(),
        "--robots".into(),
        "0".into(),
        "--repeats".into(),
        "1".into(),
        "--legs".into(),
        "2".into(),
        "--output".into(),
        sim.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let trace = std::fs::read_dir(&sim)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mlt"))
        .unwrap();
    let series = d.join("series.csv");
    let line: Vec<String> = (0..64)
        .map(|i| format!("{}", (i as f64 * 0.3).sin()))
        .collect();
    std::fs::write(&series, line.join(",") + "\n").unwrap();
    Scene {
        trace,
        raw: root().join("../shared/data/ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)/IPIN2023_T3_TrainingTrial01_repetition01.txt"),
        series,
        weights: root().join("tests/fixtures/ipin-floor0.mlw"),
        dir: d,
        _dir: dir,
    }
}

/// A config from `configs/sim-tiny.toml` with `edit` applied, written into
/// the scene.
fn config(s: &Scene, name: &str, edit: impl Fn(String) -> String) -> String {
    let text = std::fs::read_to_string(root().join("configs/sim-tiny.toml")).unwrap();
    let p = s.dir.join(format!("{name}.toml"));
    std::fs::write(&p, edit(text)).unwrap();
    p.display().to_string()
}

fn set(key: &'static str, value: &'static str) -> impl Fn(String) -> String {
    move |t: String| {
        let mut done = false;
        let out: Vec<String> = t
            .lines()
            .map(|l| {
                if !done && l.split('=').next().is_some_and(|k| k.trim() == key) {
                    done = true;
                    format!("{key} = {value}")
                } else {
                    l.to_string()
                }
            })
            .collect();
        assert!(done, "{key} in sim-tiny.toml");
        out.join("\n")
    }
}

#[test]
fn every_bad_option_and_config_key_is_refused_by_name() {
    let s = scene();
    let out = s.dir.join("out.any");
    let o = out.display().to_string();
    let t = s.trace.display().to_string();
    let raw = s.raw.display().to_string();
    let series = s.series.display().to_string();
    let w = s.weights.display().to_string();
    let tiny = root().join("configs/sim-tiny.toml").display().to_string();
    let a = |v: &[&str]| -> Vec<String> { v.iter().map(|x| x.to_string()).collect() };

    let sim_building = s.trace.parent().unwrap().join("building.json");
    let b: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&sim_building).unwrap()).unwrap();
    let with = |name: &str, f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = b.clone();
        f(&mut v["building"]);
        let building = s.dir.join(format!("{name}.json"));
        std::fs::write(&building, v.to_string()).unwrap();
        building.display().to_string()
    };
    let not_elf = s.dir.join("not.elf");
    std::fs::write(&not_elf, b"hello").unwrap();
    // A real recording imported at another rate than the weights'.
    let slow_dir = s.dir.join("slow");
    let o10 = magloc(&a(&[
        "import",
        "--format",
        "ipin",
        "--rate",
        "10",
        "--input",
        &raw,
        "--output",
        &slow_dir.display().to_string(),
    ]));
    assert!(o10.status.success(), "{}", stderr(&o10));
    let slow = std::fs::read_dir(&slow_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mlt"))
        .unwrap();
    let mut cases: Vec<(Vec<String>, &str)> = vec![
        // simulate
        (
            a(&["simulate", "--legs", "1000000", "--output", &o]),
            "from 1 to 200",
        ),
        (
            a(&["simulate", "--intensity", "nan", "--output", &o]),
            "finite number",
        ),
        (
            a(&["simulate", "--intensity", "inf", "--output", &o]),
            "finite number",
        ),
        (
            a(&["simulate", "--inclination", "95", "--output", &o]),
            "-90 to 90",
        ),
        (
            a(&[
                "simulate",
                "--walkers",
                "0",
                "--robots",
                "0",
                "--output",
                &o,
            ]),
            "nothing to simulate",
        ),
        (
            a(&["simulate", "--repeats", "0", "--output", &o]),
            "from 1 to 20",
        ),
        (
            a(&["simulate", "--walkers", "x", "--output", &o]),
            "not a whole number",
        ),
        // import
        (
            a(&[
                "import", "--format", "ipin", "--rate", "1e9", "--input", &raw, "--output", &o,
            ]),
            "0.1 to 1000",
        ),
        (
            a(&[
                "import", "--format", "ipin", "--rate", "0", "--input", &raw, "--output", &o,
            ]),
            "0.1 to 1000",
        ),
        (
            a(&[
                "import", "--format", "ipin", "--rate", "nan", "--input", &raw, "--output", &o,
            ]),
            "finite number",
        ),
        // images
        (
            a(&[
                "images", "--method", "rp", "--size", "0", "--input", &series, "--output", &o,
            ]),
            "from 1 to 64",
        ),
        (
            a(&[
                "images", "--method", "rp", "--size", "1000", "--input", &series, "--output", &o,
            ]),
            "from 1 to 64",
        ),
        (
            a(&[
                "images", "--method", "mtf", "--size", "16", "--bins", "100", "--input", &series,
                "--output", &o,
            ]),
            "from 2 to 16",
        ),
        (
            a(&[
                "images",
                "--method",
                "rp",
                "--size",
                "16",
                "--dimension",
                "0",
                "--input",
                &series,
                "--output",
                &o,
            ]),
            "from 1 to 8",
        ),
        (
            a(&[
                "images",
                "--method",
                "rp",
                "--size",
                "16",
                "--time-delay",
                "0",
                "--input",
                &series,
                "--output",
                &o,
            ]),
            "from 1 to 1000",
        ),
        // attitude
        (a(&["attitude", &t, "--settle", "1e9"]), "0 to 3600"),
        (a(&["attitude", &t, "--kp", "1e30"]), "0 to 100"),
        (a(&["attitude", &t, "--ki", "nan"]), "finite number"),
        // calibrate
        (
            a(&["calibrate", "--trace", &t, "--from", "nan", "--output", &o]),
            "finite number",
        ),
        // baseline and the configs
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "inf", set("window_s", "inf")),
            ]),
            "features.window_s = inf",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "huge", set("window_s", "1e12")),
            ]),
            "features.window_s = 1000000000000",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "rate0", set("rate", "0.0")),
            ]),
            "data.rate = 0",
        ),
        (
            a(&["baseline", "--config", &config(&s, "lr", set("lr", "-1.0"))]),
            "train.lr = -1",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "lrnan", set("lr", "nan")),
            ]),
            "train.lr = NaN",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "hidden", set("hidden", "0")),
            ]),
            "model.hidden = 0",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "pteach", set("p_teach", "1.5")),
            ]),
            "train.p_teach",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "nomodel", |t| {
                    let i = t.find("[model]").unwrap();
                    let j = t.find("[train]").unwrap();
                    format!("{}{}", &t[..i], &t[j..])
                }),
            ]),
            "no [model] section",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "unknown", |t| t.replace("[model]", "[modle]")),
            ]),
            "modle",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "notrain", |t| {
                    let i = t.find("[train]").unwrap();
                    t[..i].to_string()
                }),
            ]),
            "no [train] section",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "bogus", |t| {
                    t.replacen(
                        "[data]",
                        "defaults = [\"filter\", \"floor\", \"bogus\"]\n[data]",
                        1,
                    )
                    .replacen("defaults = [\"filter\", \"floor\"]\n", "", 1)
                }),
            ]),
            "\"bogus\"",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "block", |t| {
                    t.replace(
                        "defaults = [\"filter\", \"floor\"]",
                        "defaults = [\"floor\"]",
                    ) + "\n[filter]\nblock = 0\n"
                }),
            ]),
            "filter.block",
        ),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "both", |t| t + "\n[filter]\nblock = 5\n"),
            ]),
            "one or the other",
        ),
        (a(&["baseline", "--config", &t]), "sim"),
        (
            a(&[
                "baseline",
                "--config",
                &config(&s, "points", |t| t),
                "--points",
                "0",
            ]),
            "from 1 to 100000",
        ),
        // localise, pathfilter
        (a(&["localise", "--config", &tiny, "--seeds", "0"]), "seeds"),
        (
            a(&["localise", "--config", &tiny, "--start-noise-m=-1"]),
            "0 to 1000",
        ),
        (
            a(&["localise", "--config", &tiny, "--fix-sigma-m", "inf"]),
            "finite number",
        ),
        (
            a(&["pathfilter", "--config", &tiny, "--start-noise-m", "nan"]),
            "finite number",
        ),
        // align
        (
            a(&[
                "align",
                "--reference",
                &t,
                "--target",
                &t,
                "--method",
                "linear",
                "--epsilon",
                "0",
                "--weights",
                &w,
                "--output",
                &o,
            ]),
            "0.001 to 10",
        ),
        (
            a(&[
                "align",
                "--reference",
                &t,
                "--target",
                &t,
                "--method",
                "deep",
                "--lr",
                "nan",
                "--weights",
                &w,
                "--output",
                &o,
            ]),
            "finite number",
        ),
        // predict, eval, export, train, demo
        (
            a(&[
                "predict", "--model", &w, "--input", &t, "--start", "nan,nan", "--output", &o,
            ]),
            "finite number of metres",
        ),
        (
            a(&[
                "predict", "--model", &w, "--input", &t, "--start", "inf,1", "--output", &o,
            ]),
            "finite number of metres",
        ),
        (
            a(&[
                "predict",
                "--model",
                &w,
                "--input",
                &raw,
                "--format",
                "ipin",
                "--start-floor",
                "0",
                "--output",
                &o,
            ]),
            "names no floors (its config has no [building])",
        ),
        (
            a(&[
                "predict",
                "--model",
                &w,
                "--input",
                &t,
                "--start-floor",
                "-x",
                "--output",
                &o,
            ]),
            "--start-floor",
        ),
        (
            a(&[
                "export",
                "--config",
                &config(&s, "building-no-levels", |t| {
                    t + "\n[building]\nfloors = [0, 1]\n"
                }),
                "--output",
                &o,
            ]),
            "building: give levels_m (one a floor) or floor_height_m",
        ),
        (
            a(&[
                "export",
                "--config",
                &config(&s, "building-not-its-floor", |t| {
                    t + "\n[building]\nfloors = [1, 2]\nfloor_height_m = 3.0\n"
                }),
                "--output",
                &o,
            ]),
            "does not name the survey's floor 0",
        ),
        (
            a(&[
                "export",
                "--config",
                &config(&s, "building-bad-connector", |t| {
                    t + "\n[building]\nfloors = [0, 1]\nfloor_height_m = 3.0\nconnectors = [[1.0, 2.0], [inf, 0.0]]\n"
                }),
                "--output",
                &o,
            ]),
            "building.connectors[1]: [inf, 0.0] is not a point in metres",
        ),
        (
            a(&[
                "predict",
                "--model",
                &w,
                "--input",
                &slow.display().to_string(),
                "--output",
                &o,
            ]),
            "10 Hz",
        ),
        (
            a(&["export", "--model", &w, "--config", &tiny, "--output", &o]),
            "this needs a model directory",
        ),
        (
            a(&[
                "export",
                "--config",
                &tiny,
                "--windows",
                "0",
                "--output",
                &o,
            ]),
            "0 is not in 1..=1000000",
        ),
        (
            a(&["train", "--config", &tiny, "--epochs", "0", "--output", &o]),
            "0 is not in 1..=100000",
        ),
        (
            a(&["demo", "--epochs", "0", "--output", &o]),
            "0 is not in 1..=10000",
        ),
        // plot
        (
            a(&[
                "plot",
                "--building",
                &with("zero", &|b| b["size"] = serde_json::json!([0.0, 30.0])),
                "--output",
                &o,
            ]),
            "size[0] = 0",
        ),
        (
            a(&[
                "plot",
                "--building",
                &with("negative", &|b| b["size"] = serde_json::json!([-5.0, 30.0])),
                "--output",
                &o,
            ]),
            "size[0] = -5",
        ),
        (
            a(&[
                "plot",
                "--building",
                &with("huge", &|b| b["size"] = serde_json::json!([1e9, 30.0])),
                "--output",
                &o,
            ]),
            "size[0] = 1000000000",
        ),
        (
            a(&[
                "plot",
                "--building",
                &with("edge", &|b| b["edges"] = serde_json::json!([[0, 9999]])),
                "--output",
                &o,
            ]),
            "edges[0] = (0, 9999)",
        ),
        (
            a(&["plot", "--trace", &t, "--output", "/nonexistent/dir/p.png"]),
            "/nonexistent/dir/p.png",
        ),
        // qemu
        (
            a(&[
                "qemu",
                "--weights",
                &w,
                "--trace",
                &t,
                "--timeout",
                "0",
                "--output",
                &o,
            ]),
            "--timeout",
        ),
        (
            a(&[
                "qemu",
                "--weights",
                &w,
                "--trace",
                &slow.display().to_string(),
                "--output",
                &o,
            ]),
            "10 Hz",
        ),
        (
            a(&[
                "qemu",
                "--weights",
                &w,
                "--trace",
                &t,
                "--elf",
                &not_elf.display().to_string(),
                "--output",
                &o,
                // A simulated walk on IPIN's map: run all the same.
                "--any-site",
            ]),
            "not an ELF file",
        ),
        // keys
        (
            a(&["keygen", "--output", &o, "--name", "../x"]),
            "without a path",
        ),
        (
            a(&[
                "sign",
                "--weights",
                &w,
                "--key",
                &w,
                "--release",
                "0",
                "--output",
                &o,
            ]),
            "--release",
        ),
        (
            a(&[
                "sign",
                "--weights",
                &w,
                "--key",
                &w,
                "--release",
                "1",
                "--output",
                &o,
            ]),
            "not a magloc secret key file",
        ),
        (
            a(&["verify", "--weights", &w, "--key", &w]),
            "not a public key line",
        ),
    ];
    // Values at the type's limits: refused, not written as inf or NaN.
    let huge = s.dir.join("huge.csv");
    let line: Vec<String> = (0..64)
        .map(|i| {
            if i == 5 {
                "1e308".into()
            } else {
                format!("{i}")
            }
        })
        .collect();
    std::fs::write(&huge, line.join(",") + "\n").unwrap();
    let huge = huge.display().to_string();
    cases.push((
        a(&[
            "images",
            "--method",
            "paa",
            "--size",
            "16",
            "--precision",
            "f32",
            "--input",
            &huge,
            "--output",
            &o,
        ]),
        "field 6: 1e308 does not fit",
    ));
    cases.push((
        a(&[
            "images",
            "--method",
            "gasf",
            "--size",
            "16",
            "--precision",
            "f32",
            "--input",
            &huge,
            "--output",
            &o,
        ]),
        "does not fit",
    ));
    let big = s.dir.join("big.csv");
    let line: Vec<String> = (0..64).map(|i| format!("{}e307", i % 9 + 1)).collect();
    std::fs::write(&big, line.join(",") + "\n").unwrap();
    cases.push((
        a(&[
            "images",
            "--method",
            "rp",
            "--size",
            "16",
            "--metric",
            "euclidean",
            "--precision",
            "f64",
            "--input",
            &big.display().to_string(),
            "--output",
            &o,
        ]),
        "too large",
    ));
    // A truncated weight file.
    let cut = s.dir.join("cut.mlw");
    let bytes = std::fs::read(&s.weights).unwrap();
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    cases.push((
        a(&[
            "predict",
            "--model",
            &cut.display().to_string(),
            "--input",
            &t,
            "--output",
            &o,
        ]),
        "truncated or corrupted",
    ));
    // A board run killed by the timeout: no CSV at all.
    let elf = magloc_train::board::build_firmware(&root(), "magloc-firmware", true).unwrap();
    let fast_dir = s.dir.join("fast");
    let o50 = magloc(&a(&[
        "import",
        "--format",
        "ipin",
        "--rate",
        "50",
        "--input",
        &raw,
        "--output",
        &fast_dir.display().to_string(),
    ]));
    assert!(o50.status.success(), "{}", stderr(&o50));
    let long = fast_dir
        .join("IPIN2023_T3_TrainingTrial01_repetition01.mlt")
        .display()
        .to_string();
    cases.push((
        a(&[
            "qemu",
            "--weights",
            &w,
            "--trace",
            &long,
            "--elf",
            &elf.display().to_string(),
            "--timeout",
            "1",
            "--output",
            &o,
        ]),
        "killed after 1 s; see above); nothing written",
    ));
    // A trace shorter than one window: no report of 0 m.
    let short = s.dir.join("short.mlt");
    let mut st = magloc_train::import::OwnedTrace::read(&s.trace).unwrap();
    st.samples.truncate(50);
    st.write(&short).unwrap();
    cases.push((
        a(&[
            "eval",
            "--model",
            &w,
            "--input",
            &short.display().to_string(),
            "--output",
            &o,
            "--any-site",
        ]),
        "no position",
    ));
    // An output where nothing can be written: named.
    cases.push((
        a(&[
            "predict",
            "--model",
            &w,
            "--input",
            &t,
            "--output",
            "/nonexistent/dir/p.csv",
            "--any-site",
        ]),
        "/nonexistent/dir/p.csv",
    ));
    // A missing firmware ELF is named once, with the OS's reason once.
    let missing = s.dir.join("missing.elf").display().to_string();
    cases.push((
        a(&[
            "qemu",
            "--weights",
            &w,
            "--trace",
            &t,
            "--elf",
            &missing,
            "--output",
            &o,
            "--any-site",
        ]),
        "cannot read the firmware ELF: No such file",
    ));
    let n = cases.len();
    let wrong: Vec<String> = cases
        .iter()
        .filter_map(|(args, expect)| refused(args, expect, &out))
        .collect();
    eprintln!(
        "{n} bad inputs tried, {} refused cleanly by name",
        n - wrong.len()
    );
    assert!(
        wrong.is_empty(),
        "{} of {n}:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}

/// Seeded bad values in every numeric option of five commands: a clean
/// error with a message, no output file, whatever the value.
#[test]
fn generated_bad_values_never_crash_and_never_write() {
    let s = scene();
    let out = s.dir.join("gen.out");
    let o = out.display().to_string();
    let t = s.trace.display().to_string();
    let raw = s.raw.display().to_string();
    let series = s.series.display().to_string();
    let w = s.weights.display().to_string();
    let tiny = root().join("configs/sim-tiny.toml").display().to_string();
    let bad = [
        "nan",
        "NaN",
        "inf",
        "-inf",
        "-1",
        "1e308",
        "-1e308",
        "1e400",
        "",
        "x",
        "0x10",
        "1,2,3",
        "18446744073709551616",
        "-0",
        "--",
        " ",
    ];
    let targets: Vec<(Vec<String>, &str)> = vec![
        (
            vec![
                "import".into(),
                "--format".into(),
                "ipin".into(),
                "--input".into(),
                raw.clone(),
                "--output".into(),
                o.clone(),
            ],
            "--rate",
        ),
        (
            vec![
                "images".into(),
                "--method".into(),
                "rp".into(),
                "--input".into(),
                series.clone(),
                "--output".into(),
                o.clone(),
                "--size".into(),
                "16".into(),
            ],
            "--dimension",
        ),
        (
            vec![
                "images".into(),
                "--method".into(),
                "mtf".into(),
                "--input".into(),
                series.clone(),
                "--output".into(),
                o.clone(),
                "--size".into(),
                "16".into(),
            ],
            "--bins",
        ),
        (
            vec![
                "images".into(),
                "--method".into(),
                "gasf".into(),
                "--input".into(),
                series.clone(),
                "--output".into(),
                o.clone(),
            ],
            "--size",
        ),
        (
            vec!["baseline".into(), "--config".into(), tiny.clone()],
            "--points",
        ),
        (
            vec![
                "predict".into(),
                "--model".into(),
                w.clone(),
                "--input".into(),
                t.clone(),
                "--output".into(),
                o.clone(),
            ],
            "--start",
        ),
        (
            vec![
                "plot".into(),
                "--trace".into(),
                t.clone(),
                "--output".into(),
            ],
            "",
        ),
    ];
    let mut rng = 0x2545_F491_4F6C_DD1Du64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut wrong = Vec::new();
    let mut n = 0;
    for round in 0..60 {
        let (base, opt) = &targets[round % targets.len()];
        let v = bad[(next() % bad.len() as u64) as usize];
        let mut args = base.clone();
        if opt.is_empty() {
            // plot: a bad output path instead of a bad number.
            args.push(format!("{}/{v}/p.png", s.dir.join("no-such-dir").display()));
        } else if *opt == "--start" {
            // Only values that are no finite number (-1,-1 is a place).
            let v = ["nan", "inf", "-inf", "1e400", "x", ""][(next() % 6) as usize];
            args.extend([opt.to_string(), format!("{v},{v}")]);
        } else {
            args.extend([opt.to_string(), v.to_string()]);
        }
        n += 1;
        if let Some(e) = refused(&args, "error", &out) {
            wrong.push(e);
        }
    }
    eprintln!(
        "{n} generated bad values, {} refused cleanly",
        n - wrong.len()
    );
    assert!(
        wrong.is_empty(),
        "{} of {n}:\n{}",
        wrong.len(),
        wrong.join("\n")
    );
}
