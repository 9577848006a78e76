//! The Monte-Carlo check of the failure model and the Fig. 4 curve.

use super::*;

/// Monte Carlo of random dark failures (probability `q` each), eq. (3).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MonteCarlo {
    pub trials: usize,
    /// rms of eq. (7), `‖ê − e_c‖`, unnormalised `ê` from all detectors (the paper's Fig. 4).
    pub not_excluded_rms_rad: f64,
    /// rms of eq. (7) with detectors at or below the threshold ([`default_threshold`]) excluded,
    /// over the trials where at least 3 spanning detectors survive.
    pub excluded_rms_rad: f64,
    /// Mean of `ê − e_c` without exclusion (eq. 4 predicts `−q e_c`).
    pub mean_bias: [f64; 3],
    /// Sample covariance of `ê − e_c` without exclusion (eq. 5 predicts `R_C1`).
    pub not_excluded_covariance: [[f64; 3]; 3],
    /// rms of the true angle between `ê/‖ê‖` and `e_c` without exclusion: the `−q e_c` bias is
    /// along `e_c` and disappears on normalisation, so this is smaller than eq. (7) (by ~15 %
    /// for the paper's case: the failure scatter `R_C1`, not the bias, dominates).
    pub not_excluded_angle_rms_rad: f64,
    /// rms true angle with exclusion.
    pub excluded_angle_rms_rad: f64,
    /// Trials where the excluded estimate was impossible (< 3 or coplanar survivors).
    pub excluded_unavailable: usize,
}

pub(super) fn angle(raw: &[f64; 3], e_c: &[f64; 3]) -> f64 {
    let n = dot(raw, raw).sqrt();
    if n == 0.0 {
        return std::f64::consts::PI;
    }
    // atan2 of |cross| and dot: accurate at small angles.
    let c = v3(*raw).cross(&v3(*e_c)).norm();
    c.atan2(dot(raw, e_c))
}

/// Monte Carlo, seeded `ChaCha8Rng::seed_from_u64(seed)`; `e_c` normalised first.
pub fn monte_carlo(
    layout: &DetectorLayout,
    e_c: [f64; 3],
    sigma_rel: f64,
    q: f64,
    trials: usize,
    seed: u64,
) -> Result<MonteCarlo, SunError> {
    check_q(q)?;
    check_sigma(sigma_rel)?;
    if trials == 0 {
        return Err(SunError::Parameter {
            name: "trials",
            value: 0.0,
            problem: "must be ≥ 1",
        });
    }
    let e_c = unit(e_c)?;
    let n = layout.len();
    let threshold = default_threshold(sigma_rel);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut y = vec![0.0; n];
    let (mut sum_ne, mut sum_ex, mut sum_na, mut sum_ea) = (0.0, 0.0, 0.0, 0.0);
    let mut sum_b = Vector3::zeros();
    let mut sum_bb = Matrix3::zeros();
    let (mut ok, mut bad) = (0usize, 0usize);
    for _ in 0..trials {
        let mut failed = 0u64;
        for i in 0..n {
            if rng.gen::<f64>() < q {
                failed |= 1 << i;
            }
        }
        simulate_signals_into(layout, e_c, sigma_rel, failed, &mut rng, &mut y);
        let raw = estimate_not_excluded(layout, &y)?;
        let d = v3(raw) - v3(e_c);
        sum_b += d;
        sum_bb += d * d.transpose();
        sum_ne += d.norm_squared();
        sum_na += angle(&raw, &e_c).powi(2);
        match estimate_fixed(layout, &y, threshold, 0, sigma_rel, None) {
            Ok(est) => {
                let d = v3(est.raw) - v3(e_c);
                sum_ex += d.norm_squared();
                sum_ea += angle(&est.raw, &e_c).powi(2);
                ok += 1;
            }
            Err(SunError::TooFewDetectors { .. }) | Err(SunError::NotSpanning { .. }) => bad += 1,
            Err(e) => return Err(e),
        }
    }
    let t = trials as f64;
    let mean = sum_b / t;
    let cov = if trials > 1 {
        (sum_bb - mean * mean.transpose() * t) / (t - 1.0)
    } else {
        Matrix3::zeros()
    };
    let okf = ok as f64;
    Ok(MonteCarlo {
        trials,
        not_excluded_rms_rad: (sum_ne / t).sqrt(),
        excluded_rms_rad: if ok > 0 {
            (sum_ex / okf).sqrt()
        } else {
            f64::NAN
        },
        mean_bias: a3(&mean),
        not_excluded_covariance: rows(&cov),
        not_excluded_angle_rms_rad: (sum_na / t).sqrt(),
        excluded_angle_rms_rad: if ok > 0 {
            (sum_ea / okf).sqrt()
        } else {
            f64::NAN
        },
        excluded_unavailable: bad,
    })
}

/// One point of Fig. 4 (rms angle error vs failure probability).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Fig4Point {
    pub q: f64,
    /// Eq. (5)–(7), not excluded.
    pub model_not_excluded_rms_rad: f64,
    /// Exact enumeration, excluded ([`excluded_model_rms`]); NaN if not computable.
    pub model_excluded_rms_rad: f64,
    pub mc_not_excluded_rms_rad: f64,
    pub mc_excluded_rms_rad: f64,
    pub mc_not_excluded_angle_rms_rad: f64,
}

/// Fig. 4 data for the `--plot` command (the plot itself belongs to the analyze layer).
/// `trials = 0` skips the Monte Carlo (its fields are NaN).
pub fn fig4_curve(
    layout: &DetectorLayout,
    e_c: [f64; 3],
    sigma_rel: f64,
    qs: &[f64],
    trials: usize,
    seed: u64,
) -> Result<Vec<Fig4Point>, SunError> {
    let thr = default_threshold(sigma_rel);
    qs.iter()
        .enumerate()
        .map(|(k, &q)| {
            let (_, model_ne) = failure_model_rms(layout, e_c, q, sigma_rel)?;
            let model_ex =
                excluded_model_rms(layout, e_c, q, sigma_rel, thr)?.map_or(f64::NAN, |m| m.0);
            let (a, b, c) = if trials > 0 {
                let mc = monte_carlo(
                    layout,
                    e_c,
                    sigma_rel,
                    q,
                    trials,
                    seed.wrapping_add(k as u64),
                )?;
                (
                    mc.not_excluded_rms_rad,
                    mc.excluded_rms_rad,
                    mc.not_excluded_angle_rms_rad,
                )
            } else {
                (f64::NAN, f64::NAN, f64::NAN)
            };
            Ok(Fig4Point {
                q,
                model_not_excluded_rms_rad: model_ne,
                model_excluded_rms_rad: model_ex,
                mc_not_excluded_rms_rad: a,
                mc_excluded_rms_rad: b,
                mc_not_excluded_angle_rms_rad: c,
            })
        })
        .collect()
}
