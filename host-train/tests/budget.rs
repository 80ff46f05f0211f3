//! `magloc budget` through the binary: the QEMU board's table for a weight
//! file on a simulated walk, every budget row present with a measured
//! number, and a recording at another rate refused.

use std::path::Path;
use std::process::Command;

mod common;

fn magloc(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn budget_prints_every_row_measured_on_the_board() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let sim = d.join("sim");
    let o = magloc(&[
        "simulate",
        "--robots",
        "0",
        "--repeats",
        "1",
        "--output",
        &s(&sim),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let w = d.join("w.mlw");
    let o = magloc(&[
        "export",
        "--config",
        &s(&root.join("configs/sim.toml")),
        "--localiser",
        "path",
        "--output",
        &s(&w),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = magloc(&[
        "budget",
        "--weights",
        &s(&w),
        "--trace",
        &s(&sim.join("walk00-rep01.mlt")),
        "--start",
        "5,5",
        // Currents given on the command line (not a datasheet's): the
        // arithmetic of the row is checked below.
        "--run-ma",
        "10",
        "--sleep-ma",
        "4",
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for row in [
        "| weight file (signed) in a slot | 127.8 KiB (130816 B) |",
        "| code + read-only data + initialised data | 640.0 KiB (655360 B) |",
        "| static RAM + peak stack",
        "| instructions per update | 1500000 | mean ",
        "| signature check at boot | | ",
        "| readings lost (replaced unread, or the queue of 63 full) | 0 | 0 (",
        "| longest a reading waited in the sensor |",
        "| awake (measured: time out of WFI, sampling task included) | 100% |",
        "| mean current of the microcontroller (10 mA run, 4 mA sleep, as given) |",
    ] {
        let line = common::table_row(&out, row);
        assert!(
            line.ends_with("| met |") || row.contains("signature") || row.contains("current"),
            "{line}"
        );
    }
    // The instructions are the board's own count, not zero.
    let mean: u64 = out
        .split("mean ")
        .nth(1)
        .and_then(|r| r.split(',').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    assert!(mean > 10_000, "{out}");
    // The mean current is the awake fraction's mix of the two currents.
    let pct = |line: &str| -> f64 {
        let m = line.split("% at ").next().unwrap();
        m.rsplit(' ').next().unwrap().parse().unwrap()
    };
    let awake = pct(common::table_row(&out, "| awake"));
    assert!(awake > 0.0 && awake < 100.0, "{out}");
    let ma: f64 = out
        .lines()
        .find(|l| l.starts_with("| mean current"))
        .and_then(|l| l.split("| | ").nth(1))
        .and_then(|r| r.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap();
    let expect = awake / 100.0 * 10.0 + (1.0 - awake / 100.0) * 4.0;
    assert!(
        (ma - expect).abs() < 0.01,
        "{ma} mA, {expect} mA expected:\n{out}"
    );
}

#[test]
fn a_file_the_boards_self_test_refuses_is_named_before_any_board_runs() {
    // The fixture's weight file as this build exports it passes; the same
    // file with another position stored for its self-test (as a file
    // exported by a build whose pipeline computes otherwise) is refused by
    // `budget` and `qemu` before the firmware is built or run, naming the
    // file, instead of a board that passes over its slot and waits.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let bytes = std::fs::read(root.join("tests/fixtures/ipin-floor0.mlw")).unwrap();
    let w = magloc_shared::format::weights::Weights::from_bytes(&bytes).unwrap();
    magloc_train::quantize::board_takes(&w).unwrap();
    let mut other = w.clone();
    let mut t = other.self_test.unwrap();
    t.expect[0] ^= 1;
    other.self_test = Some(t);
    let err = magloc_train::quantize::board_takes(&other).unwrap_err();
    assert!(err.to_string().contains("self-test"), "{err}");
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("other-build.mlw");
    std::fs::write(&file, other.to_bytes().unwrap()).unwrap();
    let f = file.to_str().unwrap();
    let missing = dir.path().join("no-such-trace.mlt");
    let m = missing.to_str().unwrap();
    let out = dir.path().join("out");
    for args in [
        vec!["budget", "--weights", f, "--trace", m],
        vec![
            "qemu",
            "--weights",
            f,
            "--trace",
            m,
            "--output",
            out.to_str().unwrap(),
        ],
    ] {
        let o = magloc(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?}");
        assert!(
            err.contains(f) && err.contains("self-test") && err.contains("export it again"),
            "{args:?}: {err}"
        );
        assert!(!err.contains("building the firmware"), "{err}");
    }
    assert!(!out.exists());
}
