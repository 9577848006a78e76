//! Small 3-vector and matrix helpers, and the checks of σ, q and unit vectors.

use super::*;

pub(super) fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

pub(super) fn a3(v: &Vector3<f64>) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

pub(super) fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = m[(i, j)];
        }
    }
    r
}

pub(super) fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The trace of a 3×3 matrix (√ of a covariance's trace is eq. 7's rms angle error).
pub fn trace(m: &[[f64; 3]; 3]) -> f64 {
    m[0][0] + m[1][1] + m[2][2]
}

/// `a / ‖a‖`; error if zero or not finite.
pub fn unit(a: [f64; 3]) -> Result<[f64; 3], SunError> {
    let n = dot(&a, &a).sqrt();
    if !n.is_finite() || n == 0.0 {
        return Err(SunError::Parameter {
            name: "sun",
            value: n,
            problem: "sun vector must be finite and non-zero",
        });
    }
    Ok([a[0] / n, a[1] / n, a[2] / n])
}

/// Refuses a noise level that is not finite and positive.
pub fn check_sigma(sigma_rel: f64) -> Result<(), SunError> {
    if !(sigma_rel.is_finite() && sigma_rel > 0.0) {
        return Err(SunError::Parameter {
            name: "noise",
            value: sigma_rel,
            problem: "σ/u_m must be finite and > 0",
        });
    }
    Ok(())
}

pub(super) fn check_q(q: f64) -> Result<(), SunError> {
    if !(0.0..=1.0).contains(&q) {
        return Err(SunError::Parameter {
            name: "failure-prob",
            value: q,
            problem: "must be in [0, 1]",
        });
    }
    Ok(())
}

/// Inverse of `E_Σ` if the normals span 3-D (relative eigenvalue test), else `None`.
pub(super) fn spd_inverse(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let eig = SymmetricEigen::new(*m);
    let max = eig.eigenvalues.iter().cloned().fold(f64::MIN, f64::max);
    let min = eig.eigenvalues.iter().cloned().fold(f64::MAX, f64::min);
    if max.is_nan() || max <= 0.0 || min <= RANK_TOL * max {
        return None;
    }
    m.try_inverse()
}
