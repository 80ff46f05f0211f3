//! The firmware, on the emulated STM32F405 (QEMU netduinoplus2), computes
//! golden cases of every transform; its images must equal the host's bit for
//! bit (same code, same IEEE-754 arithmetic) and pyts/scipy to 1e-5.

use std::collections::BTreeSet;
use std::time::Duration;

use magloc_tests::{allclose, load_golden, repo_root, run_case};

fn parse_bits(list: &str) -> Vec<u64> {
    list.trim()
        .trim_start_matches('[')
        .trim_end_matches(']')
        .split(',')
        .map(|v| {
            v.trim()
                .parse::<u64>()
                .unwrap_or_else(|e| panic!("bad value {v:?}: {e}"))
        })
        .collect()
}

#[test]
fn firmware_images_match_the_host_bit_for_bit_and_pyts_to_1e5() {
    let elf = magloc_train::board::build_firmware(&repo_root(), "transforms", true).unwrap();
    let qemu = magloc_qemu::Qemu {
        timeout: Duration::from_secs(120),
        ..Default::default()
    };
    let run = qemu.run(&elf).unwrap();
    let log: Vec<String> = run.lines.iter().map(|l| l.to_string()).collect();
    assert!(run.success(), "firmware did not exit 0: {run:?}");
    assert!(
        log.iter().any(|l| l.starts_with("done: 9 cases, 0 failed")),
        "no summary line in {log:#?}"
    );
    assert!(
        log.iter().any(|l| l
            .starts_with("dsp: 140 dot products, SMLAD and the portable reference differ in 0")),
        "no dsp line in {log:#?}"
    );

    let golden = load_golden().unwrap();
    let mut methods = BTreeSet::new();
    let mut compared = 0;
    for line in &run.lines {
        let Some(rest) = line.message.strip_prefix("case ") else {
            continue;
        };
        let mut parts = rest.splitn(3, ' ');
        let (name, ty, list) = (
            parts.next().unwrap(),
            parts.next().unwrap(),
            parts.next().unwrap(),
        );
        let case = golden
            .cases
            .iter()
            .find(|c| c.name == name)
            .unwrap_or_else(|| panic!("unknown case {name}"));
        let input = &golden.series[&case.series];
        let bits = parse_bits(list);
        let (board, host): (Vec<f64>, Vec<f64>) = match ty {
            "f32" => {
                let board: Vec<f64> = bits
                    .iter()
                    .map(|&b| f32::from_bits(b as u32) as f64)
                    .collect();
                (board, run_case::<f32>(case, input).unwrap())
            }
            "f64" => {
                let board: Vec<f64> = bits.iter().map(|&b| f64::from_bits(b)).collect();
                (board, run_case::<f64>(case, input).unwrap())
            }
            other => panic!("unknown float type {other}"),
        };
        assert_eq!(board.len(), host.len(), "{name} {ty}: length");
        for (i, (b, h)) in board.iter().zip(&host).enumerate() {
            assert!(
                b.to_bits() == h.to_bits(),
                "{name} {ty}[{i}]: board {b:e} != host {h:e}"
            );
        }
        assert!(
            allclose(&board, &case.expected, 1e-5, 1e-5),
            "{name} {ty}: differs from pyts/scipy"
        );
        methods.insert(case.method.clone());
        compared += 1;
    }
    assert_eq!(compared, 18, "expected 9 cases in f32 and f64");
    assert_eq!(
        methods.into_iter().collect::<Vec<_>>(),
        ["gadf", "gasf", "mtf", "paa", "rp"],
        "every transform ran on the board"
    );
}

#[test]
fn runner_reports_timeouts_and_missing_qemu() {
    let elf = magloc_train::board::build_firmware(&repo_root(), "transforms", true).unwrap();
    let run = magloc_qemu::Qemu {
        timeout: Duration::ZERO,
        ..Default::default()
    }
    .run(&elf)
    .unwrap();
    assert!(run.timed_out && run.exit_code.is_none() && !run.success());

    let err = magloc_qemu::Qemu {
        binary: "qemu-system-arm-that-does-not-exist".into(),
        ..Default::default()
    }
    .run(&elf)
    .unwrap_err();
    assert!(
        matches!(err, magloc_qemu::Error::QemuNotFound { .. }),
        "{err}"
    );
}

#[test]
fn runner_refuses_an_elf_without_defmt_table() {
    // Any host ELF without a .defmt section will do: this test binary itself.
    let me = std::env::current_exe().unwrap();
    let err = magloc_qemu::Qemu::default().run(&me).unwrap_err();
    assert!(
        matches!(err, magloc_qemu::Error::NoDefmtTable { .. }),
        "{err}"
    );
}
