//! Sun direction from a multi-detector (pyro-detector) sun sensor, its error with failed
//! detectors, and fault detection and isolation (FDI) of failed detectors.
//!
//! Seed paper 2 — Reutov & Shelomanov, "Reliability and robustness of navigation instruments
//! based on multi-component optical receivers" (`docs/papers.md`, paper 2). See
//! `docs/sun-sensor.md` for the English summary, the re-derivations, the departures from the
//! printed text and the numbers reproduced.
//!
//! # The paper's model
//!
//! Detector `i` has the unit aperture normal `e_i`; its output is
//! `u_i = u_m · max(0, e_iᵀ e_c) + η_i`, `η_i` white with standard deviation `σ_η`
//! (`u_m`: output at normal incidence). All signals here are **relative**: `y_i = u_i / u_m`,
//! and the noise is given as `σ_rel = σ_η / u_m` (the paper's 0.001).
//!
//! * Eq. (1), least squares over the used detectors `U`:
//!   `ê_c = E_Σ⁻¹ Σ_{i∈U} y_i e_i`, `E_Σ = Σ_{i∈U} e_i e_iᵀ`.
//! * Eq. (2): `R_C = σ_rel² E_Σ⁻¹` (unbiased while every used detector is lit and healthy).
//! * Eq. (3): failure model `v_i = f_i u_i`, `f_i = 0` with probability `q` (a failed detector
//!   is dark: zero output, noise included), 1 otherwise, independent.
//! * Eq. (4): failed detectors **not excluded**, all lit: mean error `−q e_c`.
//! * Eq. (5): `R_C1 = q(1−q) E_Σ⁻¹ (Σ E_i E_C E_i) E_Σ⁻¹ + (1−q) R_C`, `E_i = e_i e_iᵀ`,
//!   `E_C = e_c e_cᵀ` (re-derived; the printed intermediate line has `E_k` for `E_i` and a
//!   garbled cross term that averages to zero). In general (some detectors in shadow) this
//!   module uses `a_i = e_i max(0, e_iᵀe_c)` and `Σ a_i a_iᵀ`, which is the same when all are lit.
//! * Eq. (6): second moment `R_C1Σ = b bᵀ + R_C1`, `b = −q e_c` when all are lit.
//! * Eq. (7): `δθ = ‖ê_c − e_c‖` (of the *unnormalised* estimate); rms `= √tr(R)`.
//!
//! # Beyond the paper
//!
//! * Threshold exclusion of dark detectors (`y_i ≤ threshold`), manual exclusion.
//! * Residual FDI of detectors that fail *not dark* (stuck, biased): global χ² test of the
//!   least-squares residuals at false-alarm probability `α`; if it fails, the detector with the
//!   largest normalised residual `|r_i| / (σ √(1 − h_ii))` is excluded and the estimate is
//!   repeated, until the residuals are consistent, [`FdiConfig::max_isolations`] is reached,
//!   or only 4 detectors remain (with one redundant measurement a fault can be detected but
//!   not isolated: all normalised residuals are equal; reported as `consistent = false`).
//! * Monte Carlo of Fig. 4 with and without exclusion, and the exact "with exclusion" curve by
//!   enumeration of the failure patterns.
//!
//! # Allocation
//!
//! [`estimate_fixed`] (and [`estimate_not_excluded`]) are allocation-free: the detector sets are
//! `u64` bit masks ([`MAX_DETECTORS`] = 64), all matrices are nalgebra 3×3 on the stack.
//! [`estimate`] / [`estimate_fdi`] wrap it and return index `Vec`s for convenience. Layout
//! parsing, Monte Carlo and the JSON report allocate (not per step).
//!
//! Detector indices are 0-based in this API; the CLI and the JSON report use the paper's
//! 1-based numbers (`failed`, `used`, …).

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use std::path::Path;

/// Largest layout supported (detector sets are `u64` masks).
pub const MAX_DETECTORS: usize = 64;

/// Relative smallest/largest eigenvalue of `E_Σ` below which the used normals are taken as not
/// spanning 3-D.
pub const RANK_TOL: f64 = 1e-9;

/// The paper's noise `σ_η / u_m`.
pub const PAPER_SIGMA_REL: f64 = 0.001;

/// The paper's sun direction as printed, `(0.2, 0.959, 0.2)` (norm 0.99984; normalise it with
/// [`unit`] before use — every function here that takes `e_c` normalises it).
pub const PAPER_SUN: [f64; 3] = [0.2, 0.959, 0.2];

/// Default dark threshold for a noise level: `5 σ_rel`. The paper takes "practically zero";
/// with exactly zero a shaded detector passes half the time on its own noise.
pub fn default_threshold(sigma_rel: f64) -> f64 {
    5.0 * sigma_rel
}

/// Errors. Layout errors name the origin (file) and the 1-based detector number.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SunError {
    #[error("{origin}: cannot parse sun-sensor layout: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: detector {detector} (1-based): {problem}")]
    Detector {
        origin: String,
        detector: usize,
        problem: String,
    },
    #[error("{origin}: {problem}")]
    Layout { origin: String, problem: String },
    #[error("{got} signals for a layout of {expected} detectors")]
    SignalCount { expected: usize, got: usize },
    #[error("signal of detector {detector} (1-based) is not finite")]
    NonFiniteSignal { detector: usize },
    #[error("detector {detector} (1-based) does not exist: the layout has {count} detectors")]
    NoSuchDetector { detector: usize, count: usize },
    #[error("only {usable} usable detectors (lit, above threshold, not excluded or failed); at least 3 are needed")]
    TooFewDetectors { usable: usize },
    #[error("the {usable} usable detectors' normals do not span 3-D (all in one plane); the sun direction is not observable")]
    NotSpanning { usable: usize },
    #[error("invalid parameter {name} = {value}: {problem}")]
    Parameter {
        name: &'static str,
        value: f64,
        problem: &'static str,
    },
}

// ---------------------------------------------------------------------------------------------
// Small vector helpers
// ---------------------------------------------------------------------------------------------

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn a3(v: &Vector3<f64>) -> [f64; 3] {
    [v[0], v[1], v[2]]
}

fn rows(m: &Matrix3<f64>) -> [[f64; 3]; 3] {
    let mut r = [[0.0; 3]; 3];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, x) in row.iter_mut().enumerate() {
            *x = m[(i, j)];
        }
    }
    r
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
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

fn check_q(q: f64) -> Result<(), SunError> {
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
fn spd_inverse(m: &Matrix3<f64>) -> Option<Matrix3<f64>> {
    let eig = SymmetricEigen::new(*m);
    let max = eig.eigenvalues.iter().cloned().fold(f64::MIN, f64::max);
    let min = eig.eigenvalues.iter().cloned().fold(f64::MAX, f64::min);
    if max.is_nan() || max <= 0.0 || min <= RANK_TOL * max {
        return None;
    }
    m.try_inverse()
}

// ---------------------------------------------------------------------------------------------
// Layout
// ---------------------------------------------------------------------------------------------

/// Detector aperture normals (stored as unit vectors).
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorLayout {
    normals: Vec<[f64; 3]>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct LayoutFile {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    name: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    description: Option<String>,
    detector: Vec<DetectorEntry>,
}

#[derive(Debug, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
struct DetectorEntry {
    normal: [f64; 3],
}

impl DetectorLayout {
    /// Validate and normalise: each normal finite and non-zero (any length; scaled to unit),
    /// 3 ≤ n ≤ [`MAX_DETECTORS`], the normals spanning 3-D. `origin` names the source in errors.
    pub fn new(normals: Vec<[f64; 3]>, origin: &str) -> Result<Self, SunError> {
        let n = normals.len();
        if n < 3 {
            return Err(SunError::Layout {
                origin: origin.into(),
                problem: format!("{n} detectors; at least 3 are needed"),
            });
        }
        if n > MAX_DETECTORS {
            return Err(SunError::Layout {
                origin: origin.into(),
                problem: format!("{n} detectors; at most {MAX_DETECTORS} are supported"),
            });
        }
        let mut out = Vec::with_capacity(n);
        for (i, v) in normals.iter().enumerate() {
            if v.iter().any(|x| !x.is_finite()) {
                return Err(SunError::Detector {
                    origin: origin.into(),
                    detector: i + 1,
                    problem: format!("normal {v:?} is not finite"),
                });
            }
            let len = dot(v, v).sqrt();
            if len <= 1e-12 {
                return Err(SunError::Detector {
                    origin: origin.into(),
                    detector: i + 1,
                    problem: format!("normal {v:?} is a zero vector"),
                });
            }
            out.push([v[0] / len, v[1] / len, v[2] / len]);
        }
        let layout = DetectorLayout { normals: out };
        if spd_inverse(&layout.gram(all_mask(n))).is_none() {
            return Err(SunError::Layout {
                origin: origin.into(),
                problem: format!("the {n} detector normals do not span 3-D (all in one plane)"),
            });
        }
        Ok(layout)
    }

    /// Parse the TOML layout format (see `config/sun-sensor-13.toml`):
    /// optional `name`, `description`, then one `[[detector]]` table per detector with
    /// `normal = [x, y, z]`. Unknown keys are errors.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, SunError> {
        let file: LayoutFile = toml::from_str(text).map_err(|e| SunError::Parse {
            origin: origin.into(),
            message: e.to_string(),
        })?;
        Self::new(
            file.detector.into_iter().map(|d| d.normal).collect(),
            origin,
        )
    }

    /// Read and parse a layout file.
    pub fn from_file(path: &Path) -> Result<Self, SunError> {
        let origin = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| SunError::Parse {
            origin: origin.clone(),
            message: e.to_string(),
        })?;
        Self::from_toml_str(&text, &origin)
    }

    /// The paper's 13-detector hemisphere (Fig. 3), symmetry axis `y`:
    /// `e_1 = (0, 1, 0)`; `e_i = (½ cos α_i, √3/2, ½ sin α_i)`, `α_i = π/3 (i−2)`, i = 2…7
    /// (30° from the axis); `e_i = (√3/2 cos α_i, ½, √3/2 sin α_i)`, `α_i = π/6 + π/3 (i−8)`,
    /// i = 8…13 (60° from the axis). `E_Σ = diag(3, 7, 3)`.
    pub fn paper_default() -> Self {
        let s3 = 3f64.sqrt() / 2.0;
        let mut n = vec![[0.0, 1.0, 0.0]];
        for i in 2..=7 {
            let a = std::f64::consts::PI / 3.0 * (i as f64 - 2.0);
            n.push([0.5 * a.cos(), s3, 0.5 * a.sin()]);
        }
        for i in 8..=13 {
            let a = std::f64::consts::PI / 6.0 + std::f64::consts::PI / 3.0 * (i as f64 - 8.0);
            n.push([s3 * a.cos(), 0.5, s3 * a.sin()]);
        }
        DetectorLayout::new(n, "paper_default").expect("paper layout is valid")
    }

    /// The layout as TOML in the format [`Self::from_toml_str`] reads.
    pub fn to_toml_string(&self, name: Option<&str>) -> String {
        let f = LayoutFile {
            name: name.map(str::to_string),
            description: None,
            detector: self
                .normals
                .iter()
                .map(|&normal| DetectorEntry { normal })
                .collect(),
        };
        toml::to_string(&f).expect("layout serialises")
    }

    pub fn normals(&self) -> &[[f64; 3]] {
        &self.normals
    }

    pub fn len(&self) -> usize {
        self.normals.len()
    }

    pub fn is_empty(&self) -> bool {
        self.normals.is_empty()
    }

    /// Mask of all detectors.
    pub fn all(&self) -> u64 {
        all_mask(self.len())
    }

    /// `E_Σ = Σ_{i∈mask} e_i e_iᵀ`.
    pub fn gram(&self, mask: u64) -> Matrix3<f64> {
        let mut m = Matrix3::zeros();
        for (i, n) in self.normals.iter().enumerate() {
            if mask >> i & 1 == 1 {
                let e = v3(*n);
                m += e * e.transpose();
            }
        }
        m
    }

    /// Detectors with `e_iᵀ e_c > threshold` (lit, and bright enough to pass the threshold
    /// without noise).
    pub fn illuminated(&self, e_c: [f64; 3], threshold: f64) -> u64 {
        let mut m = 0u64;
        for (i, n) in self.normals.iter().enumerate() {
            if dot(n, &e_c) > threshold {
                m |= 1 << i;
            }
        }
        m
    }
}

fn all_mask(n: usize) -> u64 {
    if n >= 64 {
        u64::MAX
    } else {
        (1u64 << n) - 1
    }
}

/// 0-based indices of the set bits.
pub fn mask_to_indices(mask: u64) -> Vec<usize> {
    (0..64).filter(|i| mask >> i & 1 == 1).collect()
}

/// Mask from 0-based indices; error names the offending (1-based) detector.
pub fn indices_to_mask(idx: &[usize], n: usize) -> Result<u64, SunError> {
    let mut m = 0u64;
    for &i in idx {
        if i >= n {
            return Err(SunError::NoSuchDetector {
                detector: i + 1,
                count: n,
            });
        }
        m |= 1 << i;
    }
    Ok(m)
}

// ---------------------------------------------------------------------------------------------
// Signal model
// ---------------------------------------------------------------------------------------------

/// Noise-free relative signals `y_i = max(0, e_iᵀ e_c)` into `out` (allocation-free).
pub fn ideal_signals_into(layout: &DetectorLayout, e_c: [f64; 3], out: &mut [f64]) {
    for (o, n) in out.iter_mut().zip(layout.normals.iter()) {
        *o = dot(n, &e_c).max(0.0);
    }
}

/// Relative signals with noise and dark failures, eq. (3): `y_i = f_i (max(0, e_iᵀe_c) + η_i)`,
/// `f_i = 0` for the detectors in `failed_mask`.
pub fn simulate_signals_into<R: Rng>(
    layout: &DetectorLayout,
    e_c: [f64; 3],
    sigma_rel: f64,
    failed_mask: u64,
    rng: &mut R,
    out: &mut [f64],
) {
    let noise = Normal::new(0.0, sigma_rel).expect("σ finite");
    for (i, (o, n)) in out.iter_mut().zip(layout.normals.iter()).enumerate() {
        let y = dot(n, &e_c).max(0.0) + noise.sample(rng);
        *o = if failed_mask >> i & 1 == 1 { 0.0 } else { y };
    }
}

// ---------------------------------------------------------------------------------------------
// Estimation, eq. (1)–(2), threshold exclusion, FDI
// ---------------------------------------------------------------------------------------------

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

struct Solve {
    raw: Vector3<f64>,
    inv: Matrix3<f64>,
}

fn solve(layout: &DetectorLayout, y: &[f64], mask: u64) -> Result<Solve, SunError> {
    let usable = mask.count_ones() as usize;
    if usable < 3 {
        return Err(SunError::TooFewDetectors { usable });
    }
    let mut b = Vector3::zeros();
    for (i, n) in layout.normals.iter().enumerate() {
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

fn inv_norm_cdf(p: f64) -> f64 {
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
    let mut dark = 0u64;
    for (i, &y) in signals.iter().enumerate() {
        if !y.is_finite() {
            return Err(SunError::NonFiniteSignal { detector: i + 1 });
        }
        if y <= threshold && excluded_mask >> i & 1 == 0 {
            dark |= 1 << i;
        }
    }
    let mut used = all & !excluded_mask & !dark;
    let mut isolated = 0u64;
    loop {
        let s = solve(layout, signals, used)?;
        let mut ss = 0.0;
        let mut worst = (usize::MAX, 0.0f64);
        let sig2 = sigma_rel * sigma_rel;
        for (i, nrm) in layout.normals.iter().enumerate() {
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

// ---------------------------------------------------------------------------------------------
// Failure model, eq. (3)–(6)
// ---------------------------------------------------------------------------------------------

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
    for n in &layout.normals {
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

// ---------------------------------------------------------------------------------------------
// Monte Carlo
// ---------------------------------------------------------------------------------------------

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

fn angle(raw: &[f64; 3], e_c: &[f64; 3]) -> f64 {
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

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    const SIG: f64 = PAPER_SIGMA_REL;

    /// Printed value `p` with two significant digits matches `x`.
    fn printed(x: f64, p: f64) -> bool {
        let e = 10f64.powf(p.abs().log10().floor());
        (x - p).abs() <= 0.5 * 0.1 * e * 1.0001 + 1e-30
    }

    fn mask_1b(d: &[usize]) -> u64 {
        d.iter().fold(0, |m, &i| m | 1 << (i - 1))
    }

    fn sun() -> [f64; 3] {
        unit(PAPER_SUN).unwrap()
    }

    #[test]
    fn paper_layout_geometry() {
        let l = DetectorLayout::paper_default();
        assert_eq!(l.len(), 13);
        let g = l.gram(l.all());
        let want = Matrix3::from_diagonal(&Vector3::new(3.0, 7.0, 3.0));
        assert!((g - want).abs().max() < 1e-12, "{g}");
        // all 13 lit at the paper's e_c (incidence ≤ 30° condition holds: √(0.04+0.04) ≤ 0.5)
        assert_eq!(l.illuminated(sun(), default_threshold(SIG)), l.all());
    }

    #[test]
    fn config_file_is_paper_layout() {
        let text = include_str!("../../config/sun-sensor-13.toml");
        let l = DetectorLayout::from_toml_str(text, "config/sun-sensor-13.toml").unwrap();
        let p = DetectorLayout::paper_default();
        for (a, b) in l.normals().iter().zip(p.normals()) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-15);
            }
        }
        assert_eq!(l.len(), 13);
        // round trip of the writer
        let again = DetectorLayout::from_toml_str(&p.to_toml_string(Some("x")), "rt").unwrap();
        assert_eq!(again, p);
    }

    #[test]
    fn r_c_without_failures_matches_paper() {
        let l = DetectorLayout::paper_default();
        let r = covariance(&l, l.all(), SIG).unwrap();
        // printed diag 3.3e-7, 1.4e-7, 3.3e-7; off-diagonals 1e-15 (round-off in the paper)
        assert!(printed(r[0][0], 3.3e-7) && printed(r[1][1], 1.4e-7) && printed(r[2][2], 3.3e-7));
        for i in 0..3 {
            for j in 0..3 {
                if i != j {
                    assert!(r[i][j].abs() < 1e-14);
                }
            }
        }
        // the same through the estimator on noise-free signals
        let mut y = vec![0.0; 13];
        ideal_signals_into(&l, sun(), &mut y);
        let e = estimate(&l, &y, default_threshold(SIG), &[], SIG).unwrap();
        assert_eq!(e.used.len(), 13);
        assert_eq!(e.covariance, r);
        for k in 0..3 {
            assert!((e.direction[k] - sun()[k]).abs() < 1e-12);
        }
    }

    fn check_printed(r: &[[f64; 3]; 3], p: &[[f64; 3]; 3], skip: &[(usize, usize)]) {
        for i in 0..3 {
            for j in 0..3 {
                if skip.contains(&(i, j)) {
                    continue;
                }
                assert!(
                    printed(r[i][j], p[i][j]),
                    "({i},{j}): {:e} vs printed {:e}",
                    r[i][j],
                    p[i][j]
                );
            }
        }
    }

    #[test]
    fn two_failures_reproduce_paper() {
        // Detectors 4 and 11 (1-based): the only pair out of 78 that reproduces all nine printed
        // entries (brute-force search in docs/sun-sensor.md).
        let l = DetectorLayout::paper_default();
        let p = [
            [4.3e-7, -4.2e-8, 3.3e-8],
            [-4.2e-8, 1.7e-7, 6.9e-9],
            [3.3e-8, 6.9e-9, 3.8e-7],
        ];
        let r = covariance(&l, l.all() & !mask_1b(&[4, 11]), SIG).unwrap();
        check_printed(&r, &p, &[]);
        // and it is the unique pair
        let mut hits = vec![];
        for a in 1..=13 {
            for b in a + 1..=13 {
                let r = covariance(&l, l.all() & !mask_1b(&[a, b]), SIG).unwrap();
                if (0..3).all(|i| (0..3).all(|j| printed(r[i][j], p[i][j]))) {
                    hits.push((a, b));
                }
            }
        }
        assert_eq!(hits, vec![(4, 11)]);
        // through the estimator: the two failed detectors are dark and excluded by threshold
        let mut y = vec![0.0; 13];
        ideal_signals_into(&l, sun(), &mut y);
        y[3] = 0.0;
        y[10] = 0.0;
        let e = estimate(&l, &y, default_threshold(SIG), &[], SIG).unwrap();
        assert_eq!(e.dark, vec![3, 10]);
        assert_eq!(e.covariance, r);
    }

    #[test]
    fn eight_failures_reproduce_paper() {
        // Failed 2,3,4,5,6,11,12,13 (survivors 1, 7, 8, 9, 10): best of all 1287 sets, 8 of the
        // 9 printed entries; the printed R_yy = 4.6e-7 is 4.42e-7 here (misprint, see docs).
        let l = DetectorLayout::paper_default();
        let p = [
            [8.7e-7, -9.6e-8, 1.1e-7],
            [-9.6e-8, 4.6e-7, -1.7e-7],
            [1.1e-7, -1.7e-7, 8.4e-7],
        ];
        let failed = mask_1b(&[2, 3, 4, 5, 6, 11, 12, 13]);
        let r = covariance(&l, l.all() & !failed, SIG).unwrap();
        check_printed(&r, &p, &[(1, 1)]);
        assert!((r[1][1] - 4.424e-7).abs() < 1e-10);
        // no other 8-failure set gets more than 5 of the 9 entries
        let mut best_other = 0;
        for f in 0u64..(1 << 13) {
            if f.count_ones() != 8 || f == failed {
                continue;
            }
            if let Ok(r) = covariance(&l, l.all() & !f, SIG) {
                let k = (0..3)
                    .flat_map(|i| (0..3).map(move |j| (i, j)))
                    .filter(|&(i, j)| printed(r[i][j], p[i][j]))
                    .count();
                best_other = best_other.max(k);
            }
        }
        assert!(best_other <= 5, "{best_other}");
        // paper's claim: component rms grows 1.6…1.8×
        let r0 = covariance(&l, l.all(), SIG).unwrap();
        for k in 0..3 {
            let g = (r[k][k] / r0[k][k]).sqrt();
            assert!((1.55..1.85).contains(&g), "{g}");
        }
    }

    #[test]
    fn bias_without_exclusion_is_minus_q_ec() {
        let l = DetectorLayout::paper_default();
        for q in [0.0, 0.01, 0.1, 0.3] {
            let (b, _) = failure_model(&l, PAPER_SUN, q, SIG).unwrap();
            for k in 0..3 {
                assert!((b[k] + q * sun()[k]).abs() < 1e-12);
            }
        }
        // eq. (5) with all lit equals the general (a_i a_iᵀ) form: check against its literal form
        let q = 0.05;
        let (_, r) = failure_model(&l, PAPER_SUN, q, SIG).unwrap();
        let inv = l.gram(l.all()).try_inverse().unwrap();
        let ec = v3(sun());
        let ecm = ec * ec.transpose();
        let mut s = Matrix3::zeros();
        for n in l.normals() {
            let ei = v3(*n) * v3(*n).transpose();
            s += ei * ecm * ei;
        }
        let lit = inv * s * inv * (q * (1.0 - q)) + inv * (SIG * SIG) * (1.0 - q);
        assert!((Matrix3::from_fn(|i, j| r[i][j]) - lit).abs().max() < 1e-15);
    }

    #[test]
    fn monte_carlo_agrees_with_eq_4_to_6() {
        let l = DetectorLayout::paper_default();
        let trials = 40_000;
        for (q, seed) in [(0.05, 1u64), (0.2, 2)] {
            let mc = monte_carlo(&l, PAPER_SUN, SIG, q, trials, seed).unwrap();
            let (b, r) = failure_model(&l, PAPER_SUN, q, SIG).unwrap();
            let (_, rms) = failure_model_rms(&l, PAPER_SUN, q, SIG).unwrap();
            for k in 0..3 {
                let se = (r[k][k] / trials as f64).sqrt();
                assert!(
                    (mc.mean_bias[k] - b[k]).abs() < 4.0 * se,
                    "q={q} k={k}: {} vs {}",
                    mc.mean_bias[k],
                    b[k]
                );
                assert!(
                    (mc.not_excluded_covariance[k][k] / r[k][k] - 1.0).abs() < 0.05,
                    "q={q} R[{k}{k}]"
                );
            }
            assert!(
                (mc.not_excluded_rms_rad / rms - 1.0).abs() < 0.02,
                "{} vs {rms}",
                mc.not_excluded_rms_rad
            );
            let (ex, p_bad) = excluded_model_rms(&l, PAPER_SUN, q, SIG, default_threshold(SIG))
                .unwrap()
                .unwrap();
            assert!(
                (mc.excluded_rms_rad / ex - 1.0).abs() < 0.02,
                "{} vs {ex}",
                mc.excluded_rms_rad
            );
            assert!(p_bad < 1e-4);
            // exclusion brings the error back to the no-failure level (paper's conclusion)
            assert!(
                mc.excluded_rms_rad < 1.2 * 1e-3 * (1.0 / 3.0 + 1.0 / 7.0 + 1.0 / 3.0f64).sqrt()
            );
            assert!(mc.not_excluded_rms_rad > 50.0 * mc.excluded_rms_rad);
        }
        // deterministic with the seed
        let a = monte_carlo(&l, PAPER_SUN, SIG, 0.1, 500, 7).unwrap();
        let b = monte_carlo(&l, PAPER_SUN, SIG, 0.1, 500, 7).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn fdi_isolates_stuck_detector() {
        let l = DetectorLayout::paper_default();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let mut y = vec![0.0; 13];
        let thr = default_threshold(SIG);
        for trial in 0..50 {
            simulate_signals_into(&l, sun(), SIG, 0, &mut rng, &mut y);
            let bad = trial % 13;
            y[bad] = 1.0; // stuck at full scale (≥ 41 σ from every detector's true 0.23…0.96)
            let plain = estimate(&l, &y, thr, &[], SIG).unwrap();
            let e = estimate_fdi(&l, &y, thr, &[], SIG, &FdiConfig::default()).unwrap();
            assert_eq!(e.isolated, vec![bad], "trial {trial}");
            assert_eq!(e.excluded, vec![bad]);
            assert!(e.consistent);
            let err = angle(&e.raw, &sun());
            assert!(err < 5.0 * 1e-3, "{err}");
            // eq. (7) error: the stuck detector costs ≥ 40 σ/‖·‖ before isolation
            let d7 = |r: &[f64; 3]| (v3(*r) - v3(sun())).norm();
            assert!(
                d7(&plain.raw) > 3.0 * d7(&e.raw),
                "{} vs {}",
                d7(&plain.raw),
                d7(&e.raw)
            );
        }
    }

    #[test]
    fn fdi_isolates_biased_detector_and_shaded_stuck() {
        let l = DetectorLayout::paper_default();
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let mut y = vec![0.0; 13];
        let thr = default_threshold(SIG);
        for trial in 0..50 {
            simulate_signals_into(&l, sun(), SIG, 0, &mut rng, &mut y);
            let bad = (trial * 5) % 13;
            y[bad] += 0.02; // 20 σ bias
            let e = estimate_fdi(&l, &y, thr, &[], SIG, &FdiConfig::default()).unwrap();
            assert_eq!(e.isolated, vec![bad], "trial {trial}");
        }
        // sun at 70° from the axis: some lower-ring detectors in shadow; one of them stuck lit
        let s = unit([0.94, 0.342, 0.0]).unwrap();
        let lit = l.illuminated(s, thr);
        let shaded = (0..13).find(|i| lit >> i & 1 == 0).unwrap();
        simulate_signals_into(&l, s, SIG, 0, &mut rng, &mut y);
        y[shaded] = 0.5;
        let e = estimate_fdi(&l, &y, thr, &[], SIG, &FdiConfig::default()).unwrap();
        assert_eq!(e.isolated, vec![shaded]);
        assert!(angle(&e.raw, &s) < 0.01);
        // combined: a dark failure, a manual exclusion and a stuck one, all reported
        simulate_signals_into(&l, sun(), SIG, 1 << 2, &mut rng, &mut y);
        y[8] = 0.1;
        let e = estimate_fdi(&l, &y, thr, &[0], SIG, &FdiConfig::default()).unwrap();
        assert_eq!(e.dark, vec![2]);
        assert_eq!(e.isolated, vec![8]);
        assert_eq!(e.excluded, vec![0, 2, 8]);
    }

    #[test]
    fn fdi_no_false_alarms_on_clean_signals() {
        let l = DetectorLayout::paper_default();
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let mut y = vec![0.0; 13];
        for _ in 0..2000 {
            simulate_signals_into(&l, sun(), SIG, 0, &mut rng, &mut y);
            let e = estimate_fdi(
                &l,
                &y,
                default_threshold(SIG),
                &[],
                SIG,
                &FdiConfig::default(),
            )
            .unwrap();
            assert!(e.isolated.is_empty() && e.consistent);
        }
    }

    #[test]
    fn fdi_with_four_detectors_detects_but_cannot_isolate() {
        let l = DetectorLayout::paper_default();
        let mut y = vec![0.0; 13];
        ideal_signals_into(&l, sun(), &mut y);
        y[0] += 0.05;
        let excl: Vec<usize> = (4..13).collect(); // 1,2,3,4 left (0-based 0..4)
        let e = estimate_fdi(&l, &y, 0.0, &excl, SIG, &FdiConfig::default()).unwrap();
        assert!(e.isolated.is_empty());
        assert!(!e.consistent);
        assert_eq!(e.used, vec![0, 1, 2, 3]);
    }

    #[test]
    fn chi2_quantiles() {
        assert!((normal_upper_quantile(0.025) - 1.959964).abs() < 1e-5);
        assert!((chi2_upper_quantile(1, 0.05) - 3.841459).abs() < 1e-4);
        assert!((chi2_upper_quantile(2, 0.05) - 5.991465).abs() < 1e-6);
        assert!((chi2_upper_quantile(10, 0.05) / 18.307038 - 1.0).abs() < 0.005);
        assert!((chi2_upper_quantile(10, 1e-6) / 48.14 - 1.0).abs() < 0.02);
    }

    #[test]
    fn bad_layouts_are_named() {
        let zero = "[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 0.0, 1.0]\n";
        let e = DetectorLayout::from_toml_str(zero, "bad.toml").unwrap_err();
        assert!(matches!(e, SunError::Detector { detector: 3, .. }), "{e}");
        let msg = e.to_string();
        assert!(
            msg.contains("bad.toml") && msg.contains("detector 3") && msg.contains("zero"),
            "{msg}"
        );

        let nan = "[[detector]]\nnormal = [nan, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 0.0, 1.0]\n";
        let msg = DetectorLayout::from_toml_str(nan, "nan.toml")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("detector 1") && msg.contains("not finite"),
            "{msg}"
        );

        let two =
            "[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n";
        let msg = DetectorLayout::from_toml_str(two, "two.toml")
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("2 detectors") && msg.contains("at least 3"),
            "{msg}"
        );

        let flat = "[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n[[detector]]\nnormal = [1.0, 1.0, 0.0]\n";
        let msg = DetectorLayout::from_toml_str(flat, "flat.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("span 3-D"), "{msg}");

        let unknown = "[[detector]]\nnormal = [0.0, 1.0, 0.0]\ngain = 2.0\n";
        let msg = DetectorLayout::from_toml_str(unknown, "u.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("u.toml") && msg.contains("gain"), "{msg}");

        let short = "[[detector]]\nnormal = [0.0, 1.0]\n";
        assert!(matches!(
            DetectorLayout::from_toml_str(short, "s.toml"),
            Err(SunError::Parse { .. })
        ));
        assert!(DetectorLayout::from_toml_str("name = \"x\"\n", "m.toml")
            .unwrap_err()
            .to_string()
            .contains("detector"));
    }

    #[test]
    fn too_few_usable_detectors() {
        let l = DetectorLayout::paper_default();
        let mut y = vec![0.0; 13];
        ideal_signals_into(&l, sun(), &mut y);
        let excl: Vec<usize> = (2..13).collect();
        let e = estimate(&l, &y, 0.0, &excl, SIG).unwrap_err();
        assert_eq!(e, SunError::TooFewDetectors { usable: 2 });
        assert!(e.to_string().contains("only 2 usable detectors"));
        // bad signals
        assert!(matches!(
            estimate(&l, &y[..5], 0.0, &[], SIG),
            Err(SunError::SignalCount { .. })
        ));
        y[4] = f64::NAN;
        assert_eq!(
            estimate(&l, &y, 0.0, &[], SIG).unwrap_err(),
            SunError::NonFiniteSignal { detector: 5 }
        );
    }

    #[test]
    fn fig4_curve_monotone() {
        let l = DetectorLayout::paper_default();
        let qs = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2];
        let c = fig4_curve(&l, PAPER_SUN, SIG, &qs, 0, 0).unwrap();
        for w in c.windows(2) {
            assert!(w[1].model_not_excluded_rms_rad > w[0].model_not_excluded_rms_rad);
        }
        // at q = 0 both curves are the no-failure √tr R_C
        let r0 = 1e-3 * (2.0 / 3.0 + 1.0 / 7.0f64).sqrt();
        assert!((c[0].model_not_excluded_rms_rad - r0).abs() < 1e-12);
        assert!((c[0].model_excluded_rms_rad - r0).abs() < 1e-12);
    }
}
