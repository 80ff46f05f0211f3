//! Helpers shared by magloc's integration tests: the golden fixtures made by
//! `tools/golden.py` (pyts and scipy), running them through `magloc-shared`,
//! and `allclose`-style comparison.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use magloc_shared::transforms::gaf::{self, GafKind};
use magloc_shared::transforms::paa::{self, Segmentation};
use magloc_shared::transforms::rp::{self, RpParams};
use magloc_shared::{transforms::mtf, Metric, Real};
use serde::Deserialize;

/// One golden case: a transform of one named series, and what pyts/scipy gave.
#[derive(Debug, Clone, Deserialize)]
pub struct Case {
    /// `series/transform-and-parameters`.
    pub name: String,
    /// `paa`, `rp`, `gasf`, `gadf` or `mtf`.
    pub method: String,
    /// Key into [`Golden::series`].
    pub series: String,
    /// Output side (PAA length).
    pub size: usize,
    /// RP metric (scipy's name).
    #[serde(default)]
    pub metric: Option<String>,
    /// RP embedding dimension.
    #[serde(default)]
    pub dimension: Option<usize>,
    /// RP time delay.
    #[serde(default)]
    pub time_delay: Option<usize>,
    /// MTF bins.
    #[serde(default)]
    pub bins: Option<usize>,
    /// PAA with overlapping segments.
    #[serde(default)]
    pub overlapping: Option<bool>,
    /// The reference output, row-major.
    pub expected: Vec<f64>,
}

/// The whole fixture file.
#[derive(Debug, Clone, Deserialize)]
pub struct Golden {
    /// Library versions that produced it.
    pub versions: HashMap<String, String>,
    /// Input series by name.
    pub series: HashMap<String, Vec<f64>>,
    /// The cases.
    pub cases: Vec<Case>,
}

/// The repository root (the parent of this crate).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ has a parent")
        .to_path_buf()
}

/// Loads `tests/fixtures/golden.json`.
///
/// # Errors
/// When the file is missing or malformed (with its path).
pub fn load_golden() -> Result<Golden> {
    let path = repo_root().join("tests/fixtures/golden.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Runs a case through `magloc-shared` in the float type `F`.
///
/// # Errors
/// An unknown method or metric, or the transform's own error.
pub fn run_case<F: Real>(case: &Case, input: &[f64]) -> Result<Vec<f64>> {
    let x: Vec<F> = input.iter().map(|&v| F::from_f64(v)).collect();
    let s = case.size;
    let mut out = vec![F::ZERO; s * s];
    let e = |e: magloc_shared::Error| anyhow::anyhow!("{}: {e}", case.name);
    let len = match case.method.as_str() {
        "paa" => {
            let mode = if case.overlapping.unwrap_or(false) {
                Segmentation::Overlapping
            } else {
                Segmentation::Disjoint
            };
            paa::paa(&x, s, mode, &mut out).map_err(e)?;
            s
        }
        "rp" => {
            let metric =
                Metric::from_name(case.metric.as_deref().unwrap_or("euclidean")).map_err(e)?;
            let p = RpParams {
                metric,
                dimension: case.dimension.unwrap_or(1),
                time_delay: case.time_delay.unwrap_or(1),
            };
            let side = rp::recurrence_plot(&x, s, &p, &mut out).map_err(e)?;
            side * side
        }
        "gasf" | "gadf" => {
            let kind = if case.method == "gasf" {
                GafKind::Summation
            } else {
                GafKind::Difference
            };
            gaf::gramian_angular_field(&x, s, kind, &mut out).map_err(e)?;
            s * s
        }
        "mtf" => {
            let mut scratch = vec![F::ZERO; x.len()];
            mtf::markov_transition_field(&x, s, case.bins.unwrap_or(8), &mut scratch, &mut out)
                .map_err(e)?;
            s * s
        }
        other => bail!("{}: unknown method {other}", case.name),
    };
    Ok(out[..len].iter().map(|v| v.to_f64()).collect())
}

/// The worst `|a - e| - rtol * |e|` margin over all elements, and its index:
/// `allclose(a, e, rtol, atol)` holds iff the margin is `<= atol`.
pub fn worst_margin(actual: &[f64], expected: &[f64], rtol: f64) -> (f64, usize) {
    let mut worst = (f64::NEG_INFINITY, 0);
    for (i, (a, e)) in actual.iter().zip(expected).enumerate() {
        let m = if a.is_nan() || e.is_nan() {
            f64::INFINITY
        } else {
            (a - e).abs() - rtol * e.abs()
        };
        if m > worst.0 {
            worst = (m, i);
        }
    }
    worst
}

/// numpy's `allclose`: every `|a - e| <= atol + rtol * |e|`, lengths equal.
pub fn allclose(actual: &[f64], expected: &[f64], rtol: f64, atol: f64) -> bool {
    actual.len() == expected.len() && worst_margin(actual, expected, rtol).0 <= atol
}
