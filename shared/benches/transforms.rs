#![allow(missing_docs)] // criterion_group! generates undocumented items
//! Throughput of the image transforms on real magnetometer windows: the
//! paper's 12-channel stack (RP canberra, GASF, GADF, MTF of x, y, z) for a
//! 7 s window at 50 Hz (350 samples) reduced to 32 x 32, and each transform
//! alone. The windows are 20 consecutive 7 s windows (1 s step) of an IPIN
//! 2023 recording, read from `$MAGLOC_DATA` (default `../shared/data`).
//!
//! `python3 tools/bench_vs_pyts.py` runs this benchmark and pyts on the same
//! windows in one go and prints the ratio.

use std::hint::black_box;
use std::path::PathBuf;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use magloc_shared::transforms::gaf::{self, GafKind};
use magloc_shared::transforms::rp::{self, RpParams};
use magloc_shared::{transforms::mtf, FeatureSpec, Real};

const WINDOW: usize = 350;
const STEP: usize = 50;
const WINDOWS: usize = 20;
const SIZE: usize = 32;
/// Where the windows start in the recording's MAGN records (as in tools/bench_vs_pyts.py).
const FIRST: usize = 2000;

fn data_dir() -> PathBuf {
    std::env::var_os("MAGLOC_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../shared/data"))
}

/// MAGN readings (uT) of an IPIN logfile.
fn ipin_magn() -> Vec<[f64; 3]> {
    let path = data_dir().join(
        "ipin2023-track3/01 Logfiles/01 IPIN2023_T3_TrainingTrials (training)/IPIN2023_T3_TrainingTrial01_repetition01.txt",
    );
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .filter(|l| l.starts_with("MAGN;"))
        .map(|l| {
            let f: Vec<&str> = l.split(';').collect();
            let v = |i: usize| {
                f[i].parse::<f64>()
                    .unwrap_or_else(|e| panic!("{}: {l}: {e}", path.display()))
            };
            [v(3), v(4), v(5)]
        })
        .collect()
}

fn windows<F: Real>(all: &[[f64; 3]]) -> Vec<Vec<[F; 3]>> {
    (0..WINDOWS)
        .map(|w| {
            let a = FIRST + w * STEP;
            all[a..a + WINDOW]
                .iter()
                .map(|m| [F::from_f64(m[0]), F::from_f64(m[1]), F::from_f64(m[2])])
                .collect()
        })
        .collect()
}

fn stack<F: Real>(c: &mut Criterion, label: &str, all: &[[f64; 3]]) {
    let spec = FeatureSpec::paper(12, WINDOW, STEP, SIZE).unwrap();
    let wins = windows::<F>(all);
    let mut scratch = vec![F::ZERO; spec.scratch_len()];
    let mut out = vec![F::ZERO; spec.image_len()];
    let mut g = c.benchmark_group("stack12_350_to_32");
    g.throughput(Throughput::Elements(WINDOWS as u64));
    g.bench_function(label, |b| {
        b.iter(|| {
            for w in &wins {
                spec.compute(black_box(w), &mut scratch, &mut out).unwrap();
            }
            black_box(&out);
        })
    });
    g.finish();
}

fn single(c: &mut Criterion, all: &[[f64; 3]]) {
    let series: Vec<Vec<f32>> = windows::<f32>(all)
        .iter()
        .map(|w| w.iter().map(|m| m[0]).collect())
        .collect();
    let mut out = vec![0.0f32; SIZE * SIZE];
    let mut scratch = vec![0.0f32; WINDOW];
    let mut g = c.benchmark_group("single_350_to_32_f32");
    g.throughput(Throughput::Elements(WINDOWS as u64));
    let p = RpParams::default();
    g.bench_function("rp_canberra", |b| {
        b.iter(|| {
            for s in &series {
                rp::recurrence_plot(black_box(s), SIZE, &p, &mut out).unwrap();
            }
        })
    });
    g.bench_function("gasf", |b| {
        b.iter(|| {
            for s in &series {
                gaf::gramian_angular_field(black_box(s), SIZE, GafKind::Summation, &mut out)
                    .unwrap();
            }
        })
    });
    g.bench_function("gadf", |b| {
        b.iter(|| {
            for s in &series {
                gaf::gramian_angular_field(black_box(s), SIZE, GafKind::Difference, &mut out)
                    .unwrap();
            }
        })
    });
    g.bench_function("mtf_q8", |b| {
        b.iter(|| {
            for s in &series {
                mtf::markov_transition_field(black_box(s), SIZE, 8, &mut scratch, &mut out)
                    .unwrap();
            }
        })
    });
    g.finish();
}

fn benches(c: &mut Criterion) {
    let all = ipin_magn();
    assert!(
        all.len() >= FIRST + (WINDOWS - 1) * STEP + WINDOW,
        "recording too short"
    );
    stack::<f32>(c, "f32", &all);
    stack::<f64>(c, "f64", &all);
    single(c, &all);
}

criterion_group!(transforms, benches);
criterion_main!(transforms);
