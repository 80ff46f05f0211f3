//! `magloc-shared` against pyts 0.14 and scipy (tools/golden.py), to
//! rtol = atol = 1e-5, in f64 and in the board's f32.

use magloc_tests::{allclose, load_golden, run_case, worst_margin};

const RTOL: f64 = 1e-5;
const ATOL: f64 = 1e-5;

/// Bray-Curtis divides by `sum |u + v|`, which cancels to nearly 0 for
/// points of opposite sign: its condition number is unbounded there, and
/// `f32` PAA means (relative error ~6e-8) cannot give 1e-5 after such a
/// division. Those cases are checked in `f64` only; on the board, prefer
/// canberra (the paper's best), or braycurtis on a one-signed projection.
fn ill_conditioned_in_f32(case: &magloc_tests::Case, input: &[f64]) -> bool {
    let lo = input.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = input.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    case.metric.as_deref() == Some("braycurtis") && lo < 0.0 && hi > 0.0
}

fn check<F: magloc_shared::Real>(label: &str, skip: fn(&magloc_tests::Case, &[f64]) -> bool) {
    let golden = load_golden().unwrap();
    assert!(golden.cases.len() > 500, "fixture lost its cases");
    let mut skipped = 0;
    let mut failures = Vec::new();
    let mut per_method: std::collections::BTreeMap<String, (usize, f64)> = Default::default();
    for case in &golden.cases {
        let input = &golden.series[&case.series];
        if skip(case, input) {
            skipped += 1;
            continue;
        }
        let got = run_case::<F>(case, input).unwrap();
        let (margin, at) = worst_margin(&got, &case.expected, RTOL);
        let entry = per_method
            .entry(case.method.clone())
            .or_insert((0, f64::NEG_INFINITY));
        entry.0 += 1;
        entry.1 = entry.1.max(margin);
        if !allclose(&got, &case.expected, RTOL, ATOL) {
            failures.push(format!(
                "{}: len {} vs {}, worst at {at}: got {} want {}",
                case.name,
                got.len(),
                case.expected.len(),
                got.get(at).copied().unwrap_or(f64::NAN),
                case.expected.get(at).copied().unwrap_or(f64::NAN)
            ));
        }
    }
    println!("{label}: {skipped} ill-conditioned cases left to the f64 check");
    assert!(
        skipped < golden.cases.len() / 20,
        "{label}: too many cases skipped"
    );
    for (m, (n, worst)) in &per_method {
        println!("{label} {m}: {n} cases, worst |a-e| - rtol|e| = {worst:.3e}");
    }
    assert!(
        failures.is_empty(),
        "{label}: {} of {} cases differ from pyts/scipy:\n{}",
        failures.len(),
        golden.cases.len(),
        failures.join("\n")
    );
}

#[test]
fn every_transform_matches_pyts_and_scipy_in_f64() {
    check::<f64>("f64", |_, _| false);
}

#[test]
fn every_transform_matches_pyts_and_scipy_in_f32() {
    check::<f32>("f32", ill_conditioned_in_f32);
}

#[test]
fn fixture_covers_every_method_metric_and_edge_case() {
    let g = load_golden().unwrap();
    for m in ["paa", "rp", "gasf", "gadf", "mtf"] {
        assert!(g.cases.iter().any(|c| c.method == m), "no {m} case");
    }
    for metric in magloc_shared::Metric::ALL {
        assert!(
            g.cases
                .iter()
                .any(|c| c.metric.as_deref() == Some(metric.name())),
            "no {} case",
            metric.name()
        );
    }
    for s in [
        "constant_350",
        "two_valued_350",
        "ipin_t01r01_x",
        "aalto_invensense1_norm",
    ] {
        assert!(g.series.contains_key(s), "no series {s}");
    }
    assert!(
        g.cases.iter().any(|c| c.dimension == Some(3)),
        "no time-delay case"
    );
    assert!(g.versions.contains_key("pyts"));
}
