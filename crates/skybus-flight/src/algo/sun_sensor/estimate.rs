//! Estimation, eq. (1)–(2): least squares over the used detectors, the dark threshold, failure detection and isolation.

use super::*;

/// Residual FDI settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FdiConfig {
    /// False-alarm probability of the global χ² residual test per estimate.
    pub false_alarm: f64,
    /// At most this many detectors isolated per estimate.
    pub max_isolations: usize,
}

impl Default for FdiConfig {
    fn default() -> Self {
        FdiConfig {
            false_alarm: 1e-6,
            max_isolations: 4,
        }
    }
}

/// Allocation-free estimate: detector sets as 0-based bit masks.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FixedEstimate {
    /// Unit sun direction.
    pub direction: [f64; 3],
    /// The unnormalised least-squares solution of eq. (1).
    pub raw: [f64; 3],
    /// Eq. (2) over the used detectors, `σ_rel² E_Σ⁻¹` (covariance of `raw`).
    pub covariance: [[f64; 3]; 3],
    pub used: u64,
    /// Everything not used: manual ∪ dark ∪ isolated.
    pub excluded: u64,
    /// Below the threshold (shadow or dark failure).
    pub dark: u64,
    /// Excluded by the residual FDI.
    pub isolated: u64,
    /// rms of the residuals `y_i − e_iᵀ ê` over the used detectors (relative units).
    pub residual_rms: f64,
    /// `Σ r_i² / σ_rel²` of the final estimate.
    pub chi2: f64,
    /// Degrees of freedom of `chi2` (used − 3).
    pub dof: usize,
    /// The final residuals pass the χ² test (always true without FDI or with dof = 0).
    pub consistent: bool,
}

/// Estimate with index lists (allocates the lists; see [`estimate_fixed`] for the per-step form).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SunEstimate {
    pub direction: [f64; 3],
    pub raw: [f64; 3],
    pub covariance: [[f64; 3]; 3],
    /// 0-based.
    pub used: Vec<usize>,
    /// 0-based: manual ∪ dark ∪ isolated.
    pub excluded: Vec<usize>,
    pub dark: Vec<usize>,
    pub isolated: Vec<usize>,
    pub residual_rms: f64,
    pub chi2: f64,
    pub dof: usize,
    pub consistent: bool,
}

impl From<FixedEstimate> for SunEstimate {
    fn from(f: FixedEstimate) -> Self {
        SunEstimate {
            direction: f.direction,
            raw: f.raw,
            covariance: f.covariance,
            used: mask_to_indices(f.used),
            excluded: mask_to_indices(f.excluded),
            dark: mask_to_indices(f.dark),
            isolated: mask_to_indices(f.isolated),
            residual_rms: f.residual_rms,
            chi2: f.chi2,
            dof: f.dof,
            consistent: f.consistent,
        }
    }
}

pub(super) struct Solve {
    raw: Vector3<f64>,
    inv: Matrix3<f64>,
}

pub(super) fn solve(layout: &DetectorLayout, y: &[f64], mask: u64) -> Result<Solve, SunError> {
    let usable = mask.count_ones() as usize;
    if usable < 3 {
        return Err(SunError::TooFewDetectors { usable });
    }
    let mut b = Vector3::zeros();
    for (i, n) in layout.normals().iter().enumerate() {
        if mask >> i & 1 == 1 {
            b += v3(*n) * y[i];
        }
    }
    let inv = spd_inverse(&layout.gram(mask)).ok_or(SunError::NotSpanning { usable })?;
    Ok(Solve { raw: inv * b, inv })
}

/// Upper-tail standard normal quantile `z` with `P(Z > z) = alpha` (Acklam's rational
/// approximation, relative error < 1.2e-9).
pub fn normal_upper_quantile(alpha: f64) -> f64 {
    -inv_norm_cdf(alpha)
}

pub(super) fn inv_norm_cdf(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e+01,
        2.209460984245205e+02,
        -2.759285104469687e+02,
        1.38357751867269e+02,
        -3.066479806614716e+01,
        2.506628277459239e+00,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e+01,
        1.615858368580409e+02,
        -1.556989798598866e+02,
        6.680131188771972e+01,
        -1.328068155288572e+01,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-03,
        -3.223964580411365e-01,
        -2.400758277161838e+00,
        -2.549732539343734e+00,
        4.374664141464968e+00,
        2.938163982698783e+00,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-03,
        3.224671290700398e-01,
        2.445134137142996e+00,
        3.754408661907416e+00,
    ];
    let p = p.clamp(1e-300, 1.0 - 1e-16);
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Upper-tail χ² quantile for `dof` degrees of freedom at probability `alpha`: exact for
/// dof 1 and 2, Wilson–Hilferty above (within ~1 % at dof ≥ 3 for α ≥ 1e-9).
pub fn chi2_upper_quantile(dof: usize, alpha: f64) -> f64 {
    match dof {
        0 => f64::INFINITY,
        1 => normal_upper_quantile(alpha / 2.0).powi(2),
        2 => -2.0 * alpha.ln(),
        k => {
            let k = k as f64;
            let z = normal_upper_quantile(alpha);
            let c = 2.0 / (9.0 * k);
            k * (1.0 - c + z * c.sqrt()).powi(3)
        }
    }
}

/// Allocation-free estimate, eq. (1)–(2), over the detectors that are not in `excluded_mask`
/// and whose relative signal exceeds `threshold`; with `fdi`, iterative residual isolation.
pub fn estimate_fixed(
    layout: &DetectorLayout,
    signals: &[f64],
    threshold: f64,
    excluded_mask: u64,
    sigma_rel: f64,
    fdi: Option<&FdiConfig>,
) -> Result<FixedEstimate, SunError> {
    check_request(layout, signals, excluded_mask, sigma_rel)?;
    let all = layout.all();
    let dark = dark_detectors(signals, threshold, excluded_mask)?;
    let mut used = all & !excluded_mask & !dark;
    let mut isolated = 0u64;
    loop {
        let s = solve(layout, signals, used)?;
        let (ss, worst) = residuals(layout, signals, used, &s, sigma_rel);
        let sig2 = sigma_rel * sigma_rel;
        let m = used.count_ones() as usize;
        let dof = m - 3;
        let chi2 = ss / sig2;
        let consistent = match fdi {
            Some(cfg) if dof > 0 => chi2 <= chi2_upper_quantile(dof, cfg.false_alarm),
            _ => true,
        };
        let can_isolate = match fdi {
            Some(cfg) => dof >= 2 && (isolated.count_ones() as usize) < cfg.max_isolations,
            None => false,
        };
        if consistent || !can_isolate || worst.0 == usize::MAX {
            let norm = s.raw.norm();
            let dir = if norm > 0.0 { s.raw / norm } else { s.raw };
            return Ok(FixedEstimate {
                direction: a3(&dir),
                raw: a3(&s.raw),
                covariance: rows(&(s.inv * sig2)),
                used,
                excluded: all & !used,
                dark,
                isolated,
                residual_rms: (ss / m as f64).sqrt(),
                chi2,
                dof,
                consistent,
            });
        }
        isolated |= 1 << worst.0;
        used &= !(1 << worst.0);
    }
}

/// One signal per detector, a valid σ_rel, and an exclusion of the layout's detectors only.
fn check_request(
    layout: &DetectorLayout,
    signals: &[f64],
    excluded_mask: u64,
    sigma_rel: f64,
) -> Result<(), SunError> {
    let n = layout.len();
    if signals.len() != n {
        return Err(SunError::SignalCount {
            expected: n,
            got: signals.len(),
        });
    }
    check_sigma(sigma_rel)?;
    let all = layout.all();
    if excluded_mask & !all != 0 {
        let bad = (excluded_mask & !all).trailing_zeros() as usize;
        return Err(SunError::NoSuchDetector {
            detector: bad + 1,
            count: n,
        });
    }
    Ok(())
}

/// The detectors not excluded whose signal is at most `threshold` (every signal finite).
fn dark_detectors(signals: &[f64], threshold: f64, excluded_mask: u64) -> Result<u64, SunError> {
    let mut dark = 0u64;
    for (i, &y) in signals.iter().enumerate() {
        if !y.is_finite() {
            return Err(SunError::NonFiniteSignal { detector: i + 1 });
        }
        if y <= threshold && excluded_mask >> i & 1 == 0 {
            dark |= 1 << i;
        }
    }
    Ok(dark)
}

/// The residuals of the fit `s` over the `used` detectors: their sum of squares, and the
/// detector with the largest normalised residual |r| / (σ_rel √(1 − h)) with that value
/// (`usize::MAX` when none is positive).
fn residuals(
    layout: &DetectorLayout,
    signals: &[f64],
    used: u64,
    s: &Solve,
    sigma_rel: f64,
) -> (f64, (usize, f64)) {
    let mut ss = 0.0;
    let mut worst = (usize::MAX, 0.0f64);
    for (i, nrm) in layout.normals().iter().enumerate() {
        if used >> i & 1 == 0 {
            continue;
        }
        let e = v3(*nrm);
        let r = signals[i] - e.dot(&s.raw);
        ss += r * r;
        let h = (e.transpose() * s.inv * e)[0];
        let w = r.abs() / (sigma_rel * (1.0 - h).max(1e-12).sqrt());
        if w > worst.1 {
            worst = (i, w);
        }
    }
    (ss, worst)
}

/// Eq. (1)–(2) with threshold and manual exclusion (0-based `excluded`), no FDI.
pub fn estimate(
    layout: &DetectorLayout,
    signals: &[f64],
    threshold: f64,
    excluded: &[usize],
    sigma_rel: f64,
) -> Result<SunEstimate, SunError> {
    let mask = indices_to_mask(excluded, layout.len())?;
    estimate_fixed(layout, signals, threshold, mask, sigma_rel, None).map(SunEstimate::from)
}

/// As [`estimate`], plus residual FDI of stuck/biased detectors.
pub fn estimate_fdi(
    layout: &DetectorLayout,
    signals: &[f64],
    threshold: f64,
    excluded: &[usize],
    sigma_rel: f64,
    fdi: &FdiConfig,
) -> Result<SunEstimate, SunError> {
    let mask = indices_to_mask(excluded, layout.len())?;
    estimate_fixed(layout, signals, threshold, mask, sigma_rel, Some(fdi)).map(SunEstimate::from)
}

/// The paper's "failures not excluded" processing: eq. (1) over **all** detectors, whatever
/// their signal; returns the unnormalised `ê_c` (allocation-free).
pub fn estimate_not_excluded(
    layout: &DetectorLayout,
    signals: &[f64],
) -> Result<[f64; 3], SunError> {
    if signals.len() != layout.len() {
        return Err(SunError::SignalCount {
            expected: layout.len(),
            got: signals.len(),
        });
    }
    Ok(a3(&solve(layout, signals, layout.all())?.raw))
}

/// Eq. (2): `R_C = σ_rel² E_Σ⁻¹` over `mask`.
pub fn covariance(
    layout: &DetectorLayout,
    mask: u64,
    sigma_rel: f64,
) -> Result<[[f64; 3]; 3], SunError> {
    let usable = mask.count_ones() as usize;
    if usable < 3 {
        return Err(SunError::TooFewDetectors { usable });
    }
    let inv = spd_inverse(&layout.gram(mask)).ok_or(SunError::NotSpanning { usable })?;
    Ok(rows(&(inv * (sigma_rel * sigma_rel))))
}
