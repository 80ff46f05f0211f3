//! `docs/your-building.md`, step by step, on the simulator: survey walks
//! recorded (`magloc simulate`), a config written by hand as the guide
//! writes it, the weight file made and checked on a withheld walk, signed,
//! the board's budgets, the board under QEMU against the host, and the
//! QEMU board's flash written.

use std::path::{Path, PathBuf};
use std::process::Output;

mod common;

fn magloc(args: &[&str]) -> Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_magloc"))
        .args(args)
        .output()
        .unwrap()
}

fn ok(o: &Output) -> String {
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(
        o.status.success(),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    out
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

/// The guide's config, as `docs/your-building.md` writes it, with its
/// `root` where the survey was recorded.
fn guide_config(root: &Path) -> String {
    let doc = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/your-building.md"),
    )
    .unwrap();
    let start = doc.find("```toml\n").expect("the guide has a config") + "```toml\n".len();
    let len = doc[start..].find("```").unwrap();
    let text = &doc[start..start + len];
    assert!(text.contains("root = \".\""), "{text}");
    text.replace("root = \".\"", &format!("root = {:?}", s(root)))
}

#[test]
fn the_guide_runs_end_to_end_on_the_simulator() {
    let tmp = tempfile::tempdir().unwrap();
    let d = tmp.path();
    // 1. The survey: three routes walked three times each (the guide's
    //    "two passes to map, one to check").
    let rec = d.join("recordings");
    ok(&magloc(&[
        "simulate",
        "--seed",
        "4",
        "--walkers",
        "3",
        "--robots",
        "0",
        "--repeats",
        "3",
        "--output",
        s(&rec),
    ]));
    // 2. The config, the guide's own text.
    let cfg = d.join("building.toml");
    std::fs::write(&cfg, guide_config(d)).unwrap();
    // 3. The survey checked before the file is made: two passes of every
    //    route are not thin, and a picture is drawn. One pass, or one
    //    route of three, is thin, and --strict says so.
    let check = d.join("check");
    let out = ok(&magloc(&[
        "survey-check",
        "--config",
        s(&cfg),
        "--strict",
        "--output",
        s(&check),
    ]));
    assert!(out.contains("the survey is not thin"), "{out}");
    // The simulation's corridors are its floor plan, all within reach.
    assert!(out.contains("m^2 walkable, 0 m^2 (0%) more than"), "{out}");
    assert!(check.join("survey-check.png").is_file());
    assert!(check.join("survey-check.txt").is_file());
    let text = guide_config(d);
    let both = "train = [\"walk*-rep01.mlt\", \"walk*-rep02.mlt\"]";
    assert!(text.contains(both), "{text}");
    for (train, finding) in [
        ("train = [\"walk*-rep01.mlt\"]", "from one walk alone"),
        (
            "train = [\"walk00-rep01.mlt\", \"walk00-rep02.mlt\"]",
            "more than 2 m from every place",
        ),
    ] {
        let thin = d.join("thin.toml");
        std::fs::write(&thin, text.replace(both, train)).unwrap();
        let o = magloc(&["survey-check", "--config", s(&thin), "--strict"]);
        let out = String::from_utf8_lossy(&o.stdout);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{train}: {out}");
        assert!(err.contains("the survey is thin"), "{train}: {err}");
        assert!(
            out.contains("THIN: ") && out.contains(finding),
            "{train}: {out}"
        );
    }
    // 4. The weight file, chosen on the survey's own walks.
    let w = d.join("building.mlw");
    let o = magloc(&["export", "--config", s(&cfg), "--output", s(&w)]);
    let out = ok(&o);
    let said = format!("{out}{}", String::from_utf8_lossy(&o.stderr));
    assert!(said.contains("localiser: "), "{said}");
    assert!(w.is_file());
    // 5. Checked on the walks the survey kept back: the guide's bar for a
    //    usable map is a mean under 2 m.
    let tests: Vec<PathBuf> = (0..3)
        .map(|k| rec.join(format!("walk{k:02}-rep03.mlt")))
        .collect();
    let mut args = vec!["eval", "--model", s(&w), "--output"];
    let ev = d.join("eval");
    args.push(s(&ev));
    args.extend(["--seed", "1", "--input"]);
    args.extend(tests.iter().map(|p| s(p)));
    let out = ok(&magloc(&args));
    let all = common::table_row(&out, "| all |");
    eprintln!("the withheld walks: {all}");
    assert!(common::eval_mean(&out) < 2.0, "{all}");
    assert!(ev.join("paths.png").is_file());
    // 6. Signed with the owner's key, and checked as a board checks it.
    let keys = d.join("keys");
    ok(&magloc(&[
        "keygen",
        "--output",
        s(&keys),
        "--name",
        "owner",
    ]));
    let signed = d.join("building-r1.mlw");
    ok(&magloc(&[
        "sign",
        "--weights",
        s(&w),
        "--key",
        s(&keys.join("owner.secret")),
        "--release",
        "1",
        "--output",
        s(&signed),
    ]));
    ok(&magloc(&[
        "verify",
        "--weights",
        s(&signed),
        "--key",
        s(&keys.join("owner.pub")),
    ]));
    // 7. The board's budgets, on a walk of the survey's.
    let out = ok(&magloc(&[
        "budget",
        "--weights",
        s(&w),
        "--trace",
        s(&tests[0]),
        "--board",
        "nucleo",
    ]));
    for row in [
        "| weight file (signed) in a slot",
        "| code + read-only data",
        "| static RAM + peak stack",
        "| instructions per update",
        "| readings lost",
    ] {
        let line = common::table_row(&out, row);
        assert!(line.ends_with("| met |"), "{line}");
    }
    // 8. The board under QEMU says what the host says, bit for bit.
    let host = d.join("host.csv");
    ok(&magloc(&[
        "predict",
        "--model",
        s(&w),
        "--input",
        s(&tests[0]),
        "--output",
        s(&host),
    ]));
    let board = d.join("board.csv");
    ok(&magloc(&[
        "qemu",
        "--weights",
        s(&w),
        "--trace",
        s(&tests[0]),
        "--output",
        s(&board),
    ]));
    let (h, b) = (
        std::fs::read_to_string(&host).unwrap(),
        std::fs::read_to_string(&board).unwrap(),
    );
    assert!(h.lines().count() > 10, "{h}");
    assert_eq!(h, b);
    // 9. The QEMU board's flash written with the signed file.
    let img = d.join("flash.img");
    ok(&magloc(&[
        "flash",
        "--weights",
        s(&signed),
        "--key",
        s(&keys.join("owner.pub")),
        "--qemu-image",
        s(&img),
    ]));
    assert!(img.is_file());
}
