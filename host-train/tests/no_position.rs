//! A run that gives no position is an error that says why, through the
//! `magloc` binary, and leaves no output behind: a real Aalto recording cut
//! shorter than one window, with the committed Aalto weight file.

mod common;

use std::path::Path;
use std::process::Command;

/// The first `n` lines of each of Aalto InvenSense sequence 5's files, as
/// a recording of its own in `dir`.
fn aalto_cut(dir: &Path, n: usize) -> std::path::PathBuf {
    let src = common::data().join("aalto-solin2018-robot-magnetic/data/invensense");
    for part in ["mag", "loc", "time"] {
        let text = std::fs::read_to_string(src.join(format!("5-{part}.csv"))).unwrap();
        let cut: String = text.lines().take(n).map(|l| format!("{l}\n")).collect();
        std::fs::write(dir.join(format!("5-{part}.csv")), cut).unwrap();
    }
    dir.join("5-mag.csv")
}

#[test]
fn predict_and_eval_refuse_a_recording_with_no_position() {
    let dir = tempfile::tempdir().unwrap();
    // About 3 s at the robot's rate: shorter than the 7 s window.
    let input = aalto_cut(dir.path(), 300);
    let weights =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/aalto-invensense.mlw");
    let ev = dir.path().join("ev");
    let csv = dir.path().join("p.csv");
    for (cmd, out) in [("eval", &ev), ("predict", &csv)] {
        let o = Command::new(env!("CARGO_BIN_EXE_magloc"))
            .args([cmd, "--format", "aalto", "--model"])
            .arg(&weights)
            .arg("--input")
            .arg(&input)
            .arg("--output")
            .arg(out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{cmd}: {err}");
        assert!(err.contains("no position"), "{cmd}: {err}");
        assert!(err.contains("a window needs 350 readings"), "{cmd}: {err}");
        assert!(!out.exists(), "{cmd} wrote {}", out.display());
    }
}

#[test]
fn a_start_or_a_timeout_that_cannot_be_is_refused_by_name() {
    let weights =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/fixtures/aalto-invensense.mlw");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("p.csv");
    for (args, expect) in [
        (vec!["predict", "--start", "NaN,NaN"], "not a finite number"),
        (vec!["predict", "--start", "1,inf"], "not a finite number"),
        (vec!["qemu", "--timeout", "0"], "--timeout"),
    ] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_magloc"));
        cmd.args(&args);
        if args[0] == "predict" {
            cmd.arg("--model").arg(&weights).args(["--input", "x.mlt"]);
        } else {
            cmd.arg("--weights")
                .arg(&weights)
                .args(["--trace", "x.mlt"]);
        }
        let o = cmd.arg("--output").arg(&out).output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}: {err}");
        assert!(err.contains(expect), "{args:?}: {err}");
        assert!(!out.exists());
    }
}
