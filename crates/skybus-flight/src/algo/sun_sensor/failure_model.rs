//! The failure model, eq. (3)–(6): the error of the estimate when detectors fail.

use super::*;

/// Eq. (4)–(5), failed (dark) detectors **not excluded**, all detectors used in eq. (1):
/// returns `(bias, R_C1)` of the unnormalised estimate. With every detector lit, `bias = −q e_c`
/// and `R_C1 = q(1−q) E_Σ⁻¹ (Σ E_i E_C E_i) E_Σ⁻¹ + (1−q) σ² E_Σ⁻¹`. With detectors in shadow
/// the general form `bias = (1−q) E_Σ⁻¹ Σ a_i − e_c`, `Σ a_i a_iᵀ` with
/// `a_i = e_i max(0, e_iᵀe_c)` is used (shadow itself then biases the estimate).
/// `e_c` is normalised first.
pub fn failure_model(
    layout: &DetectorLayout,
    e_c: [f64; 3],
    q: f64,
    sigma_rel: f64,
) -> Result<([f64; 3], [[f64; 3]; 3]), SunError> {
    check_q(q)?;
    check_sigma(sigma_rel)?;
    let e_c = unit(e_c)?;
    let inv = spd_inverse(&layout.gram(layout.all())).ok_or(SunError::NotSpanning {
        usable: layout.len(),
    })?;
    let mut sa = Vector3::zeros();
    let mut saa = Matrix3::zeros();
    for n in layout.normals() {
        let a = v3(*n) * dot(n, &e_c).max(0.0);
        sa += a;
        saa += a * a.transpose();
    }
    let bias = inv * sa * (1.0 - q) - v3(e_c);
    let r = inv * saa * inv * (q * (1.0 - q)) + inv * ((1.0 - q) * sigma_rel * sigma_rel);
    Ok((a3(&bias), rows(&r)))
}

/// Eq. (6): `R_C1Σ = b bᵀ + R_C1` and the rms angle error (7), `√tr R_C1Σ`.
pub fn failure_model_rms(
    layout: &DetectorLayout,
    e_c: [f64; 3],
    q: f64,
    sigma_rel: f64,
) -> Result<([[f64; 3]; 3], f64), SunError> {
    let (b, r) = failure_model(layout, e_c, q, sigma_rel)?;
    let m = v3(b) * v3(b).transpose() + Matrix3::from_fn(|i, j| r[i][j]);
    let m = rows(&m);
    Ok((m, trace(&m).sqrt()))
}

/// "With exclusion" model: failed detectors excluded (and detectors with
/// `e_iᵀe_c ≤ threshold` never used); the rms error (7) is `√E[tr R_C(S)]` over the random
/// survivor set `S`, conditioned on `S` being usable. Exact enumeration over the lit
/// detectors (`None` if more than 20 are lit). Returns `(rms, P(unusable))`.
pub fn excluded_model_rms(
    layout: &DetectorLayout,
    e_c: [f64; 3],
    q: f64,
    sigma_rel: f64,
    threshold: f64,
) -> Result<Option<(f64, f64)>, SunError> {
    check_q(q)?;
    check_sigma(sigma_rel)?;
    let e_c = unit(e_c)?;
    let lit = mask_to_indices(layout.illuminated(e_c, threshold));
    let m = lit.len();
    if m > 20 {
        return Ok(None);
    }
    let (mut acc, mut p_ok) = (0.0, 0.0);
    for sub in 0u64..(1u64 << m) {
        let k = sub.count_ones() as i32;
        let p = (1.0 - q).powi(k) * q.powi(m as i32 - k);
        if p == 0.0 || k < 3 {
            continue;
        }
        let mut mask = 0u64;
        for (j, &i) in lit.iter().enumerate() {
            if sub >> j & 1 == 1 {
                mask |= 1 << i;
            }
        }
        if let Some(inv) = spd_inverse(&layout.gram(mask)) {
            acc += p * inv.trace();
            p_ok += p;
        }
    }
    if p_ok == 0.0 {
        return Ok(Some((f64::NAN, 1.0)));
    }
    Ok(Some(((acc / p_ok).sqrt() * sigma_rel, 1.0 - p_ok)))
}
