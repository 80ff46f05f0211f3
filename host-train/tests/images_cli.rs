//! `magloc images` end to end: every golden case of tools/golden.py (pyts
//! and scipy) through the real binary, and its refusals of bad input.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde::Deserialize;

#[derive(Deserialize)]
struct Case {
    method: String,
    series: String,
    size: usize,
    metric: Option<String>,
    dimension: Option<usize>,
    time_delay: Option<usize>,
    bins: Option<usize>,
    overlapping: Option<bool>,
    expected: Vec<f64>,
}

#[derive(Deserialize)]
struct Golden {
    series: BTreeMap<String, Vec<f64>>,
    cases: Vec<Case>,
}

fn magloc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .output()
        .unwrap()
}

fn golden() -> Golden {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/golden.json");
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn csv(series: &[&[f64]]) -> String {
    series
        .iter()
        .map(|s| {
            s.iter()
                .map(|v| format!("{v:?}"))
                .collect::<Vec<_>>()
                .join(",")
                + "\n"
        })
        .collect()
}

#[test]
fn every_golden_case_matches_pyts_and_scipy_to_1e5() {
    let g = golden();
    let dir = tempfile::tempdir().unwrap();
    // One run per parameter set, all its series in one input file.
    let mut groups: BTreeMap<Vec<String>, Vec<&Case>> = BTreeMap::new();
    for c in &g.cases {
        let mut key = vec![c.method.clone(), "--size".into(), c.size.to_string()];
        if let Some(m) = &c.metric {
            key.extend(["--metric".into(), m.clone()]);
        }
        if let Some(d) = c.dimension {
            key.extend(["--dimension".into(), d.to_string()]);
        }
        if let Some(t) = c.time_delay {
            key.extend(["--time-delay".into(), t.to_string()]);
        }
        if let Some(q) = c.bins {
            key.extend(["--bins".into(), q.to_string()]);
        }
        if c.overlapping == Some(true) {
            key.push("--overlapping".into());
        }
        groups.entry(key).or_default().push(c);
    }
    let mut checked = 0;
    for (i, (key, cases)) in groups.iter().enumerate() {
        let input: PathBuf = dir.path().join(format!("in{i}.csv"));
        let output: PathBuf = dir.path().join(format!("out{i}.csv"));
        let series: Vec<&[f64]> = cases
            .iter()
            .map(|c| g.series[&c.series].as_slice())
            .collect();
        std::fs::write(&input, csv(&series)).unwrap();
        let mut args = vec!["images", "--method"];
        args.extend(key.iter().map(String::as_str));
        args.extend([
            "--input",
            input.to_str().unwrap(),
            "--output",
            output.to_str().unwrap(),
        ]);
        let out = magloc(&args);
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = std::fs::read_to_string(&output).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), cases.len(), "{args:?}");
        for (line, case) in lines.iter().zip(cases) {
            let got: Vec<f64> = line.split(',').map(|v| v.parse().unwrap()).collect();
            assert_eq!(got.len(), case.expected.len(), "{args:?} {}", case.series);
            for (k, (a, e)) in got.iter().zip(&case.expected).enumerate() {
                assert!(
                    (a - e).abs() <= 1e-5 + 1e-5 * e.abs(),
                    "{args:?} {}[{k}]: {a} vs {e}",
                    case.series
                );
            }
            checked += 1;
        }
    }
    assert_eq!(checked, g.cases.len());
}

fn refused(input_text: &str, extra: &[&str], expect: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.csv");
    let output = dir.path().join("out.csv");
    std::fs::write(&input, input_text).unwrap();
    let mut args = vec!["images", "--method", "rp", "--size", "4"];
    args.extend(extra);
    args.extend([
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ]);
    let out = magloc(&args);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "accepted: {input_text:?}");
    for e in expect {
        assert!(err.contains(e), "error {err:?} does not mention {e:?}");
    }
    assert!(!output.exists(), "a partial output was left behind");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "stray temporary file"
    );
}

#[test]
fn bad_input_names_the_line_and_leaves_no_output() {
    refused(
        "1,2,3,4,5\n1,2,oops,4\n",
        &[],
        &["in.csv:2", "field 3", "oops"],
    );
    refused("1,2,3,4,5\n\n1,2,3,4\n", &[], &["in.csv:2", "empty line"]);
    refused(
        "1,2,3,4,5\n1,2,3\n",
        &[],
        &["in.csv:2", "series has 3 points"],
    );
    refused("", &[], &["no series"]);
    refused("1,2,3,4,5\n", &["--metric", "hamming"], &["unknown metric"]);
}

#[test]
fn a_failed_run_leaves_an_existing_output_untouched() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.csv");
    let output = dir.path().join("out.csv");
    std::fs::write(&output, "previous\n").unwrap();
    std::fs::write(&input, "1,2,3,4\nx\n").unwrap();
    let args = [
        "images",
        "--method",
        "gasf",
        "--size",
        "2",
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ];
    assert!(!magloc(&args).status.success());
    assert_eq!(std::fs::read_to_string(&output).unwrap(), "previous\n");
}

#[test]
fn f32_precision_is_what_the_board_computes() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.csv");
    let output = dir.path().join("out.csv");
    std::fs::write(&input, "40.5,41.25,39.75,40.0,42.5,41.0\n").unwrap();
    let args = [
        "images",
        "--method",
        "gasf",
        "--size",
        "3",
        "--precision",
        "f32",
        "--input",
        input.to_str().unwrap(),
        "--output",
        output.to_str().unwrap(),
    ];
    assert!(magloc(&args).status.success());
    let text = std::fs::read_to_string(&output).unwrap();
    let got: Vec<f32> = text.trim().split(',').map(|v| v.parse().unwrap()).collect();
    let x = [40.5f32, 41.25, 39.75, 40.0, 42.5, 41.0];
    let mut want = [0.0f32; 9];
    magloc_shared::transforms::gaf::gramian_angular_field(
        &x,
        3,
        magloc_shared::transforms::gaf::GafKind::Summation,
        &mut want,
    )
    .unwrap();
    assert_eq!(got, want);
}
