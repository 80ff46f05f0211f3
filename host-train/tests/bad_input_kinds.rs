//! Bad input, second pass: the kinds of bad input (not only the cases found)
//! through the `magloc` binary, each with a seeded generator where the kind
//! has more than one instance: frames that do not agree, values outside the
//! physical world, NaN among good readings, two inputs for one output, files
//! the board cannot run, training that goes wrong, time that does not run
//! forwards, errors without their path, and mismatches. Every case ends
//! with a clear error or warning that names the file, line, field or option,
//! no crash, no hang, and no output left behind (exit status 1, or 2 for
//! clap's usage errors).

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use magloc_train::import::OwnedTrace;

mod common;
use common::{data, Rng, IPIN};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn ipin(trial: u32, rep: u32) -> PathBuf {
    data().join(IPIN).join(format!(
        "IPIN2023_T3_TrainingTrial{trial:02}_repetition{rep:02}.txt"
    ))
}

fn magloc<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .env("MAGLOC_DATA", data())
        .output()
        .unwrap()
}

fn err(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn out(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Checks a clean failure whose message has every one of `expect`, with
/// `output` not written; returns what was wrong, if anything.
fn refused(o: &Output, expect: &[&str], output: &Path) -> Option<String> {
    let code = o.status.code();
    let e = err(o);
    let mut wrong = Vec::new();
    if !matches!(code, Some(1) | Some(2)) {
        wrong.push(format!("exit status {code:?}"));
    }
    if e.contains("panicked") {
        wrong.push("a panic".into());
    }
    for x in expect {
        if !e.contains(x) {
            wrong.push(format!("no {x:?} in the message"));
        }
    }
    if output.exists() {
        wrong.push(format!("{} written", output.display()));
    }
    (!wrong.is_empty()).then(|| format!("{}; stderr: {e}", wrong.join(", ")))
}

fn assert_refused(o: &Output, expect: &[&str], output: &Path) {
    if let Some(w) = refused(o, expect, output) {
        panic!("{w}");
    }
}

/// `magloc import --format ipin` of `input` (a path's display) into
/// `output`, with `extra` options.
fn import_ipin(input: &str, output: &str, extra: &[&str]) -> Output {
    let mut args = vec![
        "import", "--format", "ipin", "--input", input, "--output", output,
    ];
    args.extend_from_slice(extra);
    magloc(&args)
}

/// The IPIN floor 0 default weight file, exported into `dir`.
fn ipin_weights(dir: &Path) -> PathBuf {
    let w = dir.join("ipin0.mlw");
    let o = magloc(&[
        "export",
        "--config",
        &s(&root().join("configs/ipin-floor0.toml")),
        "--localiser",
        "path",
        "--output",
        &s(&w),
    ]);
    assert!(o.status.success(), "{}", err(&o));
    w
}

/// The mean error `eval` reports on its last table line.
fn eval_mean(model: &Path, traces: &[PathBuf], dir: &Path) -> (f64, String) {
    let mut args = vec!["eval".into(), "--model".into(), s(model), "--input".into()];
    args.extend(traces.iter().map(|t| s(t)));
    args.extend(["--output".into(), s(dir)]);
    let o = magloc(&args);
    assert!(o.status.success(), "{}", err(&o));
    (common::eval_mean(&out(&o)), err(&o))
}

/// Frames: a walk imported on its own gets its own grid origin (trial 2's
/// first point is on the other side of a 0.001 degree line from the map's);
/// brought into the weight file's frame, it gives the figure of a walk
/// imported with the map's origin, and so does every origin a generator
/// draws within a few hundred metres. A trace from another site is refused
/// by name, and so is one with metres and no origin.
#[test]
fn a_walk_in_another_frame_is_brought_into_the_maps_and_another_site_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let w = ipin_weights(d);
    let import = |dir: &Path, origin: Option<String>| -> PathBuf {
        let mut args = vec![
            "import".into(),
            "--format".into(),
            "ipin".into(),
            "--input".into(),
            s(&ipin(2, 3)),
            "--output".into(),
            s(dir),
        ];
        if let Some(o) = origin {
            args.extend(["--origin".into(), o]);
        }
        let o = magloc(&args);
        assert!(o.status.success(), "{}", err(&o));
        dir.join("IPIN2023_T3_TrainingTrial02_repetition03.mlt")
    };
    let alone = import(&d.join("alone"), None);
    let framed = import(&d.join("framed"), Some("49.461,11.110".into()));
    let (m_alone, e_alone) = eval_mean(&w, std::slice::from_ref(&alone), &d.join("ev-alone"));
    let (m_framed, _) = eval_mean(&w, std::slice::from_ref(&framed), &d.join("ev-framed"));
    assert!(e_alone.contains("brought from its own frame"), "{e_alone}");
    assert!(m_framed < 1.0, "{m_framed}");
    assert!(
        (m_alone - m_framed).abs() < 0.011,
        "{m_alone} against {m_framed}"
    );
    // Origins drawn within +-0.004 degrees (+-450 m): the same figure.
    let mut g = Rng(0x5EED_F4A3);
    for k in 0..3 {
        let (lat, lon) = (
            49.461 + (g.unit() - 0.5) * 0.008,
            11.110 + (g.unit() - 0.5) * 0.008,
        );
        let t = import(
            &d.join(format!("drawn{k}")),
            Some(format!("{lat:.6},{lon:.6}")),
        );
        let (m, _) = eval_mean(&w, &[t], &d.join(format!("ev{k}")));
        assert!(
            (m - m_framed).abs() < 0.011,
            "origin {lat},{lon}: {m} against {m_framed}"
        );
    }
    // Another site: an Aalto map on an IPIN walk, and a simulated walk
    // (metres, no origin) on the IPIN map.
    let aalto = d.join("aalto.mlw");
    let o = magloc(&[
        "export",
        "--config",
        &s(&root().join("configs/aalto-invensense.toml")),
        "--localiser",
        "places",
        "--output",
        &s(&aalto),
    ]);
    assert!(o.status.success(), "{}", err(&o));
    let csv = d.join("p.csv");
    for cmd in ["predict", "eval"] {
        let flag = if cmd == "predict" {
            &csv
        } else {
            &d.join("ev-x")
        };
        let o = magloc(&[
            cmd,
            "--model",
            &s(&aalto),
            "--input",
            &s(&framed),
            "--output",
            &s(flag),
        ]);
        assert_refused(
            &o,
            &[
                "recorded by ipin2023-track3",
                "aalto-invensense",
                "another site",
                "--any-site",
            ],
            flag,
        );
    }
    let o = magloc(&[
        "predict",
        "--model",
        &s(&aalto),
        "--input",
        &s(&framed),
        "--output",
        &s(&csv),
        "--any-site",
    ]);
    assert!(o.status.success(), "--any-site runs it: {}", err(&o));
    std::fs::remove_file(&csv).unwrap();
    let st = sim_trace(d);
    let o = magloc(&[
        "predict",
        "--model",
        &s(&w),
        "--input",
        &s(&st),
        "--output",
        &s(&csv),
    ]);
    assert_refused(
        &o,
        &["recorded by magloc-sim", "ipin-floor0", "another site"],
        &csv,
    );
    let o = magloc(&[
        "predict",
        "--model",
        &s(&w),
        "--input",
        &s(&st),
        "--output",
        &s(&csv),
        "--any-site",
    ]);
    assert!(o.status.success(), "--any-site runs it: {}", err(&o));
    assert!(
        err(&o).contains(
            "warning: walk00-rep01: its ground truth is in metres with no geodetic origin"
        ),
        "{}",
        err(&o)
    );
    std::fs::remove_file(&csv).unwrap();
    // The map's own site, its origin lost: metres in an unknown frame.
    let mut lost = OwnedTrace::read(&framed).unwrap();
    lost.origin = None;
    let lp = d.join("lost.mlt");
    lost.write(&lp).unwrap();
    let o = magloc(&[
        "predict",
        "--model",
        &s(&w),
        "--input",
        &s(&lp),
        "--output",
        &s(&csv),
    ]);
    assert_refused(
        &o,
        &["no geodetic origin", "--origin 49.461000,11.110000"],
        &csv,
    );
}

/// Values outside the physical world: a seeded generator puts one into a
/// random sensor or reference-point field of a real recording; `import
/// --strict` names the file, the line and the field, and without
/// `--strict` the line is skipped and reported by its number. Starts far
/// from the map are refused by the option's name.
#[test]
fn values_outside_the_physical_world_are_refused_by_line_and_field() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let text = std::fs::read_to_string(ipin(2, 3)).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let records: Vec<usize> = lines
        .iter()
        .enumerate()
        .filter(|(_, l)| {
            ["ACCE;", "GYRO;", "MAGN;", "POSI;"]
                .iter()
                .any(|k| l.starts_with(k))
        })
        .map(|(i, _)| i)
        .collect();
    let values = ["999", "-1e9", "1e12", "-181", "1e300", "5000.5", "-70000"];
    let mut g = Rng(0xB0B5_1DE5);
    let mut n = 0;
    while n < 10 {
        let i = records[g.below(records.len())];
        let mut f: Vec<String> = lines[i].split(';').map(String::from).collect();
        // The value fields: x, y, z (fields 4-6) of a sensor; latitude,
        // longitude (4-5) of a reference point.
        let is_posi = f[0] == "POSI";
        let field = 3 + g.below(if is_posi { 2 } else { 3 });
        let v = values[g.below(values.len())];
        let x: f64 = v.parse().unwrap();
        let range = match (f[0].as_str(), field) {
            ("POSI", 3) => magloc_shared::limits::LATITUDE_DEG,
            ("POSI", _) => magloc_shared::limits::LONGITUDE_DEG,
            ("ACCE", _) => magloc_shared::limits::ACC_AXIS_MS2,
            ("GYRO", _) => magloc_shared::limits::GYRO_AXIS_RADS,
            _ => magloc_shared::limits::MAG_AXIS_UT,
        };
        if range.contains(x) {
            continue; // physical after all (a magnetometer axis of 999 uT)
        }
        n += 1;
        f[field] = v.to_string();
        let mut bad = lines.clone();
        let changed = f.join(";");
        bad[i] = &changed;
        let file = d.join(format!("bad{n}.txt"));
        std::fs::write(&file, bad.join("\n")).unwrap();
        let o_dir = d.join(format!("out{n}"));
        let o = import_ipin(&s(&file), &s(&o_dir), &["--strict"]);
        let at = format!("{}:{}:", file.display(), i + 1);
        let what = format!("field {} is ", field + 1);
        assert_refused(
            &o,
            &[&at, &what, "outside the physical world", range.name],
            &o_dir,
        );
        let o = import_ipin(&s(&file), &s(&o_dir), &[]);
        assert!(o.status.success(), "{}", err(&o));
        let e = err(&o);
        assert!(
            e.contains("1 malformed lines skipped")
                && e.contains(&format!("bad{n}.txt:{}:", i + 1)),
            "{e}"
        );
    }
    // Aalto's three CSVs: a position 1e9 m away, a field axis of 1e7 uT.
    let aalto = data().join("aalto-solin2018-robot-magnetic/data/invensense");
    for (file, row, value) in [("1-loc.csv", 40, "1e9,2.0"), ("1-mag.csv", 77, "1e7,0,0")] {
        let dir = d.join(format!("aalto-{file}/invensense"));
        std::fs::create_dir_all(&dir).unwrap();
        for f in ["1-loc.csv", "1-mag.csv", "1-time.csv"] {
            std::fs::copy(aalto.join(f), dir.join(f)).unwrap();
        }
        let path = dir.join(file);
        let text = std::fs::read_to_string(&path).unwrap();
        let mut lines: Vec<&str> = text.lines().collect();
        lines[row - 1] = value;
        std::fs::write(&path, lines.join("\n")).unwrap();
        let o_dir = d.join(format!("aalto-out-{file}"));
        let o = magloc(&[
            "import",
            "--strict",
            "--format",
            "aalto",
            "--input",
            &s(&dir.join("1-mag.csv")),
            "--output",
            &s(&o_dir),
        ]);
        assert_refused(
            &o,
            &[
                &format!("{}:{row}:", path.display()),
                "outside the physical world",
            ],
            &o_dir,
        );
    }
    // Starts: no finite number of metres, or far outside the survey.
    let w = ipin_weights(d);
    let t = d.join("out1/bad1.mlt");
    let csv = d.join("p.csv");
    for (start, expect) in [
        ("-1e30,-1e30", "finite number of metres"),
        ("5000,5000", "outside the area"),
    ] {
        let o = magloc(&[
            "predict",
            "--model",
            &s(&w),
            "--input",
            &s(&t),
            &format!("--start={start}"),
            "--output",
            &s(&csv),
        ]);
        assert_refused(&o, &["--start", expect], &csv);
    }
    let o = magloc(&[
        "import",
        "--format",
        "ipin",
        "--input",
        &s(&ipin(2, 3)),
        "--origin",
        "999,11",
        "--output",
        &s(&d.join("o")),
    ]);
    assert_refused(&o, &["--origin", "latitude from -90 to 90"], &d.join("o"));
}

/// NaN, infinities and unphysical values among good readings, put in by a
/// seeded generator (any sensor, any axis, scattered or in a run): the
/// int8 pipeline drops each as implausible and says how many; `info`
/// counts them; `calibrate` and `attitude` leave them out and finish.
#[test]
fn nan_among_good_readings_is_counted_and_kept_out_of_the_arithmetic() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let w = ipin_weights(d);
    let o = magloc(&[
        "import",
        "--format",
        "ipin",
        "--input",
        &s(&ipin(2, 3)),
        "--origin",
        "49.461,11.110",
        "--output",
        &s(d),
    ]);
    assert!(o.status.success(), "{}", err(&o));
    let clean = OwnedTrace::read(&d.join("IPIN2023_T3_TrainingTrial02_repetition03.mlt")).unwrap();
    let bad_values = [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, 1e30, -7e4];
    let mut g = Rng(0x00DD_BA11);
    for round in 0..4 {
        let mut t = clean.clone();
        let n = t.samples.len();
        let mut hit = std::collections::BTreeSet::new();
        // Scattered readings, then a run of them.
        for _ in 0..150 {
            hit.insert(3000 + g.below(n - 3000));
        }
        let run = 3000 + g.below(n - 3300);
        hit.extend(run..run + 50);
        for &k in &hit {
            let v = bad_values[g.below(bad_values.len())];
            let axis = g.below(3);
            let s = &mut t.samples[k];
            match g.below(3) {
                0 => s.mag[axis] = v,
                1 => s.acc[axis] = v,
                _ => s.gyro[axis] = v,
            }
        }
        let path = d.join(format!("nan{round}.mlt"));
        t.write(&path).unwrap();
        let info = magloc(&["info", &s(&path)]);
        assert!(info.status.success(), "{}", err(&info));
        let text = out(&info);
        assert!(!text.contains("NaN"), "{text}");
        let u = t.unphysical();
        assert_eq!(
            u.mag + u.acc + u.gyro,
            hit.len(),
            "each sample has one bad axis"
        );
        assert!(text.contains(&format!("{u}")), "{text}");
        let csv = d.join(format!("nan{round}.csv"));
        let o = magloc(&[
            "predict",
            "--model",
            &s(&w),
            "--input",
            &s(&path),
            "--output",
            &s(&csv),
        ]);
        assert!(o.status.success(), "{}", err(&o));
        let e = err(&o);
        let dropped: usize = e
            .split(" as implausible")
            .next()
            .and_then(|x| x.rsplit(", ").next())
            .and_then(|x| x.trim().parse().ok())
            .unwrap_or_else(|| panic!("no implausible count in {e}"));
        assert!(
            dropped >= hit.len(),
            "{dropped} dropped of {} bad: {e}",
            hit.len()
        );
        let p = std::fs::read_to_string(&csv).unwrap();
        assert!(!p.contains("NaN") && !p.contains("inf"), "{p}");
        let o = magloc(&["calibrate", "--trace", &s(&path)]);
        assert!(matches!(o.status.code(), Some(0) | Some(1)), "{}", err(&o));
        assert!(err(&o).contains("left out of the fit"), "{}", err(&o));
        let o = magloc(&["attitude", &s(&path)]);
        assert!(o.status.success(), "{}", err(&o));
        assert!(!out(&o).contains("NaN"), "{}", out(&o));
        assert!(
            err(&o).contains("unphysical readings left out"),
            "{}",
            err(&o)
        );
    }
}

/// Two inputs of one name (in two folders) would become one output: the
/// import is refused naming both, and nothing is written.
#[test]
fn two_inputs_for_one_output_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let mut g = Rng(0x00C0_FFEE);
    for k in 0..3 {
        // A random number of copies in random folders, two of one name.
        let name = format!("walk{}.txt", g.below(100));
        let mut inputs = Vec::new();
        for j in 0..2 + g.below(3) {
            let dir = d.join(format!("in{k}/{j}"));
            std::fs::create_dir_all(&dir).unwrap();
            let f = dir.join(if j < 2 {
                name.clone()
            } else {
                format!("other{j}.txt")
            });
            std::fs::copy(ipin(1, 1), &f).unwrap();
            inputs.push(s(&f));
        }
        let o_dir = d.join(format!("out{k}"));
        let mut args = vec![
            "import".to_string(),
            "--format".into(),
            "ipin".into(),
            "--input".into(),
        ];
        args.extend(inputs.iter().cloned());
        args.extend(["--output".into(), s(&o_dir)]);
        let o = magloc(&args);
        assert_refused(
            &o,
            &[&inputs[0], &inputs[1], "both become", "nothing written"],
            &o_dir,
        );
    }
}

/// Files the board cannot run: a map too large for the board is an error
/// at export (which budget, by how much), unless --force; `predict` warns,
/// `magloc qemu` refuses before it runs (no 600 s wait), and the file's
/// site stops it from running on another site's trace.
#[test]
fn a_file_the_board_cannot_run_is_refused_before_it_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // Every floor 0 recording, a node every 10 readings: a map the host
    // holds and the board does not.
    let cfg = std::fs::read_to_string(root().join("configs/ipin-floor0.toml"))
        .unwrap()
        .replace(
            r#"train = ["IPIN2023_T3_TrainingTrial0?_repetition01.txt", "IPIN2023_T3_TrainingTrial0?_repetition02.txt"]"#,
            r#"train = ["IPIN2023_T3_TrainingTrial0?_repetition0?.txt"]"#,
        )
        .replace(
            r#"test = ["IPIN2023_T3_TrainingTrial0?_repetition03.txt"]"#,
            r#"test = ["IPIN2023_T3_TrainingTrial21_repetition03.txt"]"#,
        )
        .replace("block = 25", "block = 10");
    assert!(cfg.contains("block = 10") && cfg.contains("repetition0?.txt\"]"));
    let cp = d.join("big.toml");
    std::fs::write(&cp, cfg).unwrap();
    let w = d.join("big.mlw");
    let (cp, ws) = (s(&cp), s(&w));
    let export = [
        "export",
        "--config",
        &cp,
        "--localiser",
        "path",
        "--output",
        &ws,
    ];
    let o = magloc(&export);
    assert_refused(
        &o,
        &[
            "big.mlw: nothing written: does not fit the board",
            "needs",
            "holds",
            "--force",
        ],
        &w,
    );
    let o = magloc(&[&export[..], &["--force"]].concat());
    assert!(o.status.success(), "{}", err(&o));
    assert!(
        out(&o).contains("does NOT fit the board (written with --force)"),
        "{}",
        out(&o)
    );
    let o = import_ipin(&s(&ipin(1, 3)), &s(d), &[]);
    assert!(o.status.success(), "{}", err(&o));
    let t = d.join("IPIN2023_T3_TrainingTrial01_repetition03.mlt");
    let csv = d.join("p.csv");
    let o = magloc(&[
        "predict",
        "--model",
        &s(&w),
        "--input",
        &s(&t),
        "--output",
        &s(&csv),
    ]);
    assert!(o.status.success(), "{}", err(&o));
    assert!(
        err(&o).contains("the board cannot run this file"),
        "{}",
        err(&o)
    );
    std::fs::remove_file(&csv).unwrap();
    let started = std::time::Instant::now();
    let o = magloc(&[
        "qemu",
        "--weights",
        &s(&w),
        "--trace",
        &s(&t),
        "--output",
        &s(&csv),
        "--timeout",
        "600",
    ]);
    assert_refused(
        &o,
        &["big.mlw", "the board cannot run this file", "nothing run"],
        &csv,
    );
    assert!(started.elapsed() < std::time::Duration::from_secs(60));
}

/// A trained sim-tiny model, its directory.
fn tiny_model(d: &Path) -> PathBuf {
    let m = d.join("tiny");
    let o = magloc(&[
        "train",
        "--config",
        &s(&root().join("configs/sim-tiny.toml")),
        "--output",
        &s(&m),
        "--epochs",
        "1",
    ]);
    assert!(o.status.success(), "{}", err(&o));
    m
}

/// Training that goes wrong: a resume with no checkpoint, from another
/// run's checkpoint (each field the generator changes is named), with a cut
/// optimizer state, and a loss that is not finite; a model whose
/// parameters cannot be checked. Each stops with an error and saves nothing.
#[test]
fn training_that_goes_wrong_stops_by_name_and_saves_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let tiny = root().join("configs/sim-tiny.toml");
    let text = std::fs::read_to_string(&tiny).unwrap();
    let m = tiny_model(d);
    let fresh = d.join("fresh");
    let o = magloc(&[
        "train",
        "--config",
        &s(&tiny),
        "--output",
        &s(&fresh),
        "--resume",
    ]);
    assert_refused(
        &o,
        &["--resume", "no checkpoint", "nothing to resume"],
        &fresh.join("model.json"),
    );
    // Another run's checkpoint: one field changed at a time.
    for (from, to, field) in [
        ("hidden = 16", "hidden = 12", "model.hidden"),
        ("conv = [4, 8]", "conv = [4, 6]", "model.conv"),
        ("image_size = 8", "image_size = 16", "image_size"),
        ("lr = 0.003", "lr = 0.001", "train.lr"),
    ] {
        let other = d.join("other.toml");
        assert!(text.contains(from), "{from}");
        std::fs::write(&other, text.replace(from, to)).unwrap();
        resume_fails(&other, &m, &["a checkpoint of another training", field]);
    }
    // A cut optimizer state.
    let ck = d.join("cut");
    copy_dir(&m, &ck);
    let op = ck.join("checkpoint/optim.bin");
    let b = std::fs::read(&op).unwrap();
    std::fs::write(&op, &b[..b.len() / 2]).unwrap();
    resume_fails(&tiny, &ck, &[&s(&op)]);
    // A loss that is not finite: a checkpoint whose weights are the
    // largest finite f32 (the tensors' data ends the file).
    let huge = d.join("huge");
    copy_dir(&m, &huge);
    let bp = huge.join("checkpoint/model.bpk");
    let mut b = std::fs::read(&bp).unwrap();
    let n = b.len();
    for x in &mut b[n - n / 3..] {
        *x = 0x7F;
    }
    std::fs::write(&bp, b).unwrap();
    resume_fails(&tiny, &huge, &["the training loss is", "nothing saved"]);
    // A model.json that cannot vouch for its parameters.
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(m.join("model.json")).unwrap()).unwrap();
    let mut stripped = json.clone();
    stripped.as_object_mut().unwrap().remove("bpk_crc32");
    std::fs::write(m.join("model.json"), stripped.to_string()).unwrap();
    let csv = d.join("p.csv");
    let o = magloc(&[
        "predict",
        "--model",
        &s(&m),
        "--input",
        &s(&sim_trace(d)),
        "--output",
        &s(&csv),
    ]);
    assert_refused(&o, &["model.json", "no bpk_crc32"], &csv);
}

/// Resumes the training in `dir` with `config` for two epochs: it must fail
/// (exit status 1, no panic) with every one of `expect` in its message and
/// leave `dir`'s model as it was.
fn resume_fails(config: &Path, dir: &Path, expect: &[&str]) {
    let before = std::fs::read(dir.join("model.json")).unwrap();
    let o = magloc(&[
        "train",
        "--config",
        &s(config),
        "--output",
        &s(dir),
        "--resume",
        "--epochs",
        "2",
    ]);
    let e = err(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(!e.contains("panicked"), "{e}");
    for x in expect {
        assert!(e.contains(x), "{x:?}: {e}");
    }
    assert_eq!(
        std::fs::read(dir.join("model.json")).unwrap(),
        before,
        "nothing saved"
    );
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let p = e.unwrap().path();
        let q = to.join(p.file_name().unwrap());
        if p.is_dir() {
            copy_dir(&p, &q);
        } else {
            std::fs::copy(&p, &q).unwrap();
        }
    }
}

fn sim_trace(d: &Path) -> PathBuf {
    let sim = d.join("sim-walk");
    if !sim.exists() {
        let o = magloc(&[
            "simulate",
            "--walkers",
            "1",
            "--robots",
            "0",
            "--repeats",
            "1",
            "--legs",
            "2",
            "--output",
            &s(&sim),
        ]);
        assert!(o.status.success(), "{}", err(&o));
    }
    std::fs::read_dir(&sim)
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "mlt"))
        .unwrap()
}

/// Time that does not run forwards: a recording whose sensor times are
/// reversed, or all one time, is named with what happened to its readings.
#[test]
fn time_that_does_not_run_forwards_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let text = std::fs::read_to_string(ipin(1, 1)).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let mut g = Rng(0x71DE);
    for k in 0..3 {
        let from = 1e4 * (1.0 + g.unit());
        let rewritten: Vec<String> = lines
            .iter()
            .map(|l| {
                let mut f: Vec<String> = l.split(';').map(String::from).collect();
                if ["ACCE", "GYRO", "MAGN"].contains(&f[0].as_str()) {
                    let t: f64 = f[1].parse().unwrap();
                    f[1] = match k {
                        // Reversed, identical, or running back from a random time.
                        0 => format!("{}", 10_000.0 - t),
                        1 => "12.5".into(),
                        _ => format!("{}", from - t),
                    };
                }
                f.join(";")
            })
            .collect();
        let file = d.join(format!("clock{k}.txt"));
        std::fs::write(&file, rewritten.join("\n")).unwrap();
        let o_dir = d.join(format!("o{k}"));
        let o = import_ipin(&s(&file), &s(&o_dir), &[]);
        assert_refused(&o, &["clock", "at distinct times, fewer than 2"], &o_dir);
    }
}

/// Errors that name their path and reason: an output on /proc or over a
/// file, a signed file cut short, an empty --from/--to span, two traces of
/// which one has no ground truth, a 20 MB line.
#[test]
fn errors_name_their_path_and_reason() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let w = ipin_weights(d);
    let o = import_ipin(&s(&ipin(2, 3)), &s(d), &[]);
    assert!(o.status.success(), "{}", err(&o));
    let t = d.join("IPIN2023_T3_TrainingTrial02_repetition03.mlt");
    let file = d.join("a-file");
    std::fs::write(&file, b"x").unwrap();
    for bad in [file.clone(), PathBuf::from("/proc/magloc-eval")] {
        let o = magloc(&[
            "eval",
            "--model",
            &s(&w),
            "--input",
            &s(&t),
            "--output",
            &s(&bad),
        ]);
        assert_eq!(o.status.code(), Some(1), "{}", err(&o));
        assert!(err(&o).contains(&s(&bad)), "{}", err(&o));
    }
    assert_eq!(std::fs::read(&file).unwrap(), b"x");
    // A signed file cut by one byte, and by more.
    let keys = d.join("keys");
    let o = magloc(&["keygen", "--output", &s(&keys)]);
    assert!(o.status.success(), "{}", err(&o));
    let key = keys.join("magloc.secret");
    let signed = d.join("signed.mlw");
    let o = magloc(&[
        "export",
        "--config",
        &s(&root().join("configs/ipin-floor0.toml")),
        "--localiser",
        "path",
        "--output",
        &s(&signed),
        "--sign",
        &s(&key),
        "--release",
        "1",
    ]);
    assert!(o.status.success(), "{}", err(&o));
    let bytes = std::fs::read(&signed).unwrap();
    for cut in [1, 17, 60] {
        let c = d.join(format!("cut{cut}.mlw"));
        std::fs::write(&c, &bytes[..bytes.len() - cut]).unwrap();
        let csv = d.join("p.csv");
        let o = magloc(&[
            "predict",
            "--model",
            &s(&c),
            "--input",
            &s(&t),
            "--output",
            &s(&csv),
        ]);
        assert_refused(
            &o,
            &[&s(&c), "cut short", &format!("last {cut} bytes")],
            &csv,
        );
    }
    let o = magloc(&["calibrate", "--trace", &s(&t), "--from", "20", "--to", "5"]);
    assert_refused(&o, &["--from 20 is not before --to 5"], &d.join("none"));
    let o = magloc(&[
        "calibrate",
        "--trace",
        &s(&t),
        "--from",
        "9000",
        "--to",
        "9100",
    ]);
    assert_refused(
        &o,
        &[
            "no readings between --from 9000 and --to 9100",
            "runs from 0 to",
        ],
        &d.join("none"),
    );
    // Two traces, one without ground truth: the one is named.
    let mut nt = OwnedTrace::read(&t).unwrap();
    nt.has_position = false;
    for s in &mut nt.samples {
        s.position = None;
    }
    let bare = d.join("bare.mlt");
    nt.write(&bare).unwrap();
    let ev = d.join("ev");
    let o = magloc(&[
        "eval",
        "--model",
        &s(&w),
        "--input",
        &s(&t),
        &s(&bare),
        "--output",
        &s(&ev),
    ]);
    assert_refused(&o, &["bare.mlt has none"], &ev);
    // A 20 MB line: the error quotes its start, not all of it.
    let mut huge = std::fs::read_to_string(ipin(1, 1)).unwrap();
    let at = huge.find("\nMAGN;").unwrap();
    huge.insert_str(at + 1, &format!("MAGN;{};", "9".repeat(20_000_000)));
    let hf = d.join("huge.txt");
    std::fs::write(&hf, huge).unwrap();
    let o = import_ipin(&s(&hf), &s(&d.join("h")), &["--strict"]);
    assert_refused(&o, &["huge.txt:", "bytes)"], &d.join("h"));
    assert!(err(&o).len() < 2_000, "{} bytes of message", err(&o).len());
}

/// Mismatches: the path filter's map of one building for a model of
/// another, --no-start for a network with no map, a flash image that is
/// not one.
#[test]
fn mismatches_are_refused_by_name() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    let m = tiny_model(d);
    let o = magloc(&[
        "pathfilter",
        "--config",
        &s(&root().join("configs/aalto-invensense.toml")),
        "--model",
        &s(&m),
    ]);
    assert_refused(
        &o,
        &[
            "--config",
            "aalto-invensense.toml",
            "sim-tiny",
            "must be of the model's building",
        ],
        &d.join("none"),
    );
    let net = d.join("net.mlw");
    let o = magloc(&[
        "export",
        "--model",
        &s(&m),
        "--output",
        &s(&net),
        "--windows",
        "50",
    ]);
    assert!(o.status.success(), "{}", err(&o));
    let csv = d.join("p.csv");
    let o = magloc(&[
        "predict",
        "--model",
        &s(&net),
        "--input",
        &s(&sim_trace(d)),
        "--no-start",
        "--output",
        &s(&csv),
    ]);
    assert_refused(&o, &["--no-start", "a network alone"], &csv);
    // Random bytes as the QEMU flash image to update.
    let keys = d.join("keys");
    assert!(magloc(&["keygen", "--output", &s(&keys)]).status.success());
    let key = keys.join("magloc.secret");
    let signed = d.join("signed.mlw");
    let o = magloc(&[
        "export",
        "--model",
        &s(&m),
        "--output",
        &s(&signed),
        "--windows",
        "50",
        "--sign",
        &s(&key),
        "--release",
        "1",
    ]);
    assert!(o.status.success(), "{}", err(&o));
    let mut g = Rng(0xF1A5);
    let noise: Vec<u8> = (0..256 * 1024).map(|_| g.next() as u8).collect();
    let from = d.join("noise.img");
    std::fs::write(&from, noise).unwrap();
    let img = d.join("out.img");
    let o = magloc(&[
        "flash",
        "--weights",
        &s(&signed),
        "--key",
        &s(&keys.join("magloc.pub")),
        "--qemu-image",
        &s(&img),
        "--from",
        &s(&from),
    ]);
    assert_refused(
        &o,
        &[
            "noise.img",
            "slot A",
            "neither erased flash nor a slot header",
            "nothing written",
        ],
        &img,
    );
}
