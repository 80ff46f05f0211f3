//! Fitting a magnetometer calibration to readings taken while the sensor
//! turns (`magloc calibrate`).
//!
//! - `sphere`: hard iron only. `|m - b|^2 = R^2` is linear in
//!   `(b, R^2 - |b|^2)`: `2 b . m + c = |m|^2`, solved by least squares.
//! - `ellipsoid`: hard and soft iron. The quadric
//!   `m^T A m + 2 g . m = 1` (9 unknowns) by least squares (SVD); its centre
//!   is `b = -A^-1 g`, and with `A' = A / (1 + b^T A b)` the correction is
//!   `W = R sqrt(A')` (symmetric square root), which maps the ellipsoid onto
//!   a sphere of radius `R`, chosen as the mean corrected magnitude.
//! - `auto`: the ellipsoid where the readings cover enough directions for it
//!   to be well determined (`A'` positive definite, axis ratio below 3),
//!   otherwise the sphere. A phone held flat turns mostly about one axis:
//!   then only the offset can be trusted.

use anyhow::{bail, Result};
use magloc_shared::pipeline::calibration::Calibration;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Which model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Offset only.
    Sphere,
    /// Offset and soft-iron matrix.
    Ellipsoid,
    /// The ellipsoid where it is well determined, else the sphere.
    Auto,
}

impl std::str::FromStr for Method {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        Ok(match s {
            "sphere" => Method::Sphere,
            "ellipsoid" => Method::Ellipsoid,
            "auto" => Method::Auto,
            _ => bail!("unknown calibration method {s:?} (expected sphere, ellipsoid or auto)"),
        })
    }
}

/// A fitted calibration and what was fitted.
#[derive(Debug, Clone)]
pub struct Fit {
    /// The correction.
    pub calibration: Calibration,
    /// `Sphere` or `Ellipsoid` (what `Auto` chose).
    pub method: Method,
    /// Radius of the corrected sphere (the field magnitude).
    pub radius: f64,
}

fn sphere(m: &[[f64; 3]]) -> Result<Fit> {
    let n = m.len();
    let a = DMatrix::from_fn(n, 4, |i, j| if j < 3 { 2.0 * m[i][j] } else { 1.0 });
    let y = DVector::from_fn(n, |i, _| m[i].iter().map(|v| v * v).sum());
    let x = a
        .svd(true, true)
        .solve(&y, 1e-12)
        .map_err(|e| anyhow::anyhow!("sphere fit: {e}"))?;
    let b = [x[0], x[1], x[2]];
    let r2 = x[3] + b.iter().map(|v| v * v).sum::<f64>();
    if r2.is_nan() || r2 <= 0.0 {
        bail!("sphere fit is degenerate (the readings do not turn enough)");
    }
    Ok(Fit {
        calibration: Calibration {
            offset: b.map(|v| v as f32),
            matrix: Calibration::IDENTITY.matrix,
        },
        method: Method::Sphere,
        radius: r2.sqrt(),
    })
}

fn ellipsoid(m: &[[f64; 3]]) -> Result<(Fit, f64)> {
    let n = m.len();
    let row = |p: &[f64; 3]| {
        [
            p[0] * p[0],
            p[1] * p[1],
            p[2] * p[2],
            2.0 * p[0] * p[1],
            2.0 * p[0] * p[2],
            2.0 * p[1] * p[2],
            2.0 * p[0],
            2.0 * p[1],
            2.0 * p[2],
        ]
    };
    let d = DMatrix::from_fn(n, 9, |i, j| row(&m[i])[j]);
    let ones = DVector::from_element(n, 1.0);
    let v = d
        .svd(true, true)
        .solve(&ones, 1e-14)
        .map_err(|e| anyhow::anyhow!("ellipsoid fit: {e}"))?;
    let a = Matrix3::new(v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2]);
    let g = Vector3::new(v[6], v[7], v[8]);
    let Some(a_inv) = a.try_inverse() else {
        bail!("ellipsoid fit is singular")
    };
    let b = -(a_inv * g);
    let k = 1.0 + (b.transpose() * a * b)[0];
    let a1 = a / k;
    let eig = a1.symmetric_eigen();
    if eig.eigenvalues.iter().any(|&l| l.is_nan() || l <= 0.0) {
        bail!("ellipsoid fit is not an ellipsoid (the readings do not cover enough directions)");
    }
    let max = eig.eigenvalues.max();
    let min = eig.eigenvalues.min();
    let sqrt_a = eig.eigenvectors
        * Matrix3::from_diagonal(&eig.eigenvalues.map(f64::sqrt))
        * eig.eigenvectors.transpose();
    // Unit sphere after sqrt(A'); scale to the readings' own magnitude.
    let mean_raw: f64 = m
        .iter()
        .map(|p| (Vector3::from(*p) - b).norm())
        .sum::<f64>()
        / n as f64;
    let mean_unit: f64 = m
        .iter()
        .map(|p| (sqrt_a * (Vector3::from(*p) - b)).norm())
        .sum::<f64>()
        / n as f64;
    let r = mean_raw / mean_unit;
    let w = sqrt_a * r;
    let cal = Calibration {
        offset: [b.x as f32, b.y as f32, b.z as f32],
        matrix: [0, 1, 2].map(|i| [0, 1, 2].map(|j| w[(i, j)] as f32)),
    };
    Ok((
        Fit {
            calibration: cal,
            method: Method::Ellipsoid,
            radius: r,
        },
        (max / min).sqrt(),
    ))
}

/// Fits a calibration to `readings`.
///
/// # Errors
/// A reading with a non-finite axis (named by index), fewer than 20
/// readings, or a degenerate fit (readings that do not turn).
pub fn fit(readings: &[[f32; 3]], method: Method) -> Result<Fit> {
    if let Some(i) = readings
        .iter()
        .position(|r| !r.iter().all(|v| v.is_finite()))
    {
        bail!(
            "reading {i} is {:?}: a non-finite field cannot be fitted",
            readings[i]
        );
    }
    if readings.len() < 20 {
        bail!(
            "{} readings are too few to calibrate (need at least 20)",
            readings.len()
        );
    }
    let m: Vec<[f64; 3]> = readings.iter().map(|r| r.map(|v| v as f64)).collect();
    match method {
        Method::Sphere => sphere(&m),
        Method::Ellipsoid => ellipsoid(&m).map(|(f, _)| f),
        Method::Auto => match ellipsoid(&m) {
            Ok((f, ratio)) if ratio < 3.0 => Ok(f),
            _ => sphere(&m),
        },
    }
}

/// Mean and standard deviation of `|m|`.
pub fn magnitude_spread(readings: impl Iterator<Item = [f32; 3]>) -> (f64, f64) {
    let v: Vec<f64> = readings
        .map(|m| m.iter().map(|x| (*x as f64).powi(2)).sum::<f64>().sqrt())
        .collect();
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len().max(1) as f64;
    (mean, var.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Readings of a 48 uT field seen through a known distortion, over many directions.
    fn distorted() -> (Vec<[f32; 3]>, Matrix3<f64>, Vector3<f64>) {
        let soft = Matrix3::new(1.2, 0.05, 0.0, 0.05, 0.9, 0.02, 0.0, 0.02, 1.05);
        let hard = Vector3::new(12.0, -30.0, 55.0);
        let mut out = Vec::new();
        for i in 0..40 {
            for j in 0..20 {
                let (th, ph) = (i as f64 * 0.157, (j as f64 + 0.5) * 0.157);
                let u = Vector3::new(ph.sin() * th.cos(), ph.sin() * th.sin(), ph.cos()) * 48.0;
                let m = soft * u + hard;
                out.push([m.x as f32, m.y as f32, m.z as f32]);
            }
        }
        (out, soft, hard)
    }

    #[test]
    fn ellipsoid_recovers_offset_and_flattens_the_magnitude() {
        let (m, _, hard) = distorted();
        let f = fit(&m, Method::Ellipsoid).unwrap();
        for k in 0..3 {
            assert!(
                (f.calibration.offset[k] as f64 - hard[k]).abs() < 0.05,
                "{:?}",
                f.calibration.offset
            );
        }
        let (_, before) = magnitude_spread(m.iter().copied());
        let (mean, after) = magnitude_spread(m.iter().map(|r| f.calibration.apply(*r)));
        assert!(before > 5.0 && after < 0.05, "{before} -> {after}");
        assert!((mean - 48.0).abs() < 3.0, "{mean}");
        assert_eq!(fit(&m, Method::Auto).unwrap().method, Method::Ellipsoid);
    }

    #[test]
    fn sphere_finds_the_offset_of_a_pure_hard_iron() {
        let m: Vec<[f32; 3]> = (0..200)
            .map(|i| {
                let a = i as f32 * 0.1;
                [
                    40.0 * a.cos() * 0.8 + 5.0,
                    40.0 * a.sin() * 0.8 - 7.0,
                    24.0 + 3.0 * (0.37 * a).sin(),
                ]
            })
            .collect();
        let f = fit(&m, Method::Sphere).unwrap();
        assert!(
            (f.calibration.offset[0] - 5.0).abs() < 0.5
                && (f.calibration.offset[1] + 7.0).abs() < 0.5
        );
    }

    #[test]
    fn too_few_readings_are_refused() {
        assert!(fit(&[[1.0, 2.0, 3.0]; 5], Method::Auto).is_err());
    }
}
