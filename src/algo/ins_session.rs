//! Session processing of INS corrections (astro or azimuth-alignment corrections).
//!
//! Seed paper 6 — S. A. Cherenkov, I. L. Lisina, "Accuracy and noise immunity enhancement of
//! the aided inertial navigation system" (`docs/papers.md`, paper 6). See
//! `docs/ins-session.md` for the English walk-through, the re-derivations, the departures from
//! the printed text and the comparison with a Kalman filter.
//!
//! # The algorithm (one component β of the kinematic error, `n` measurements `Δt` apart)
//!
//! Notation: measurements `β_i` at `t_i`, `i = 1..n` (0-based `0..n` in code), threshold
//! `δ = D/R` with `D` the admissible astro-sight failure error in km and `R = 6370 km`.
//!
//! 1. **Threshold control.** Quorum (2-out-of-3) check of `β_1, β_2, β_3` against `δ`; then
//!    the jump check (5) `|β_{i+1} − β_i| ≤ δ` for the following measurements, a failing one
//!    being normalised (6) to `β_{i+1} := β_i + sgn(β_{i+1} − β_i)·δ`.
//! 2. **Drift.** Half-session means (7) and the drift (8)
//!    `v_½ = (β̄₂ − β̄₁)/(t̄₂ − t̄₁)` (= `2(β̄₂ − β̄₁)/T` for the paper's regular session);
//!    pairwise drifts (9) `v_i = (β_i − β_{i−1})/(t_i − t_{i−1})`; variance about `v_½` (10),
//!    σ_v (11); 3σ test (12) and normalisation (13) `v_i := v_½ + sgn(v_i − v_½)·3σ_v`;
//!    refined drift (14) `v = mean(v_i)`.
//! 3. **β.** Reduction to the first epoch (15) `β*_i = β_i − v (t_i − t_1)`; mean (16);
//!    variance and σ_β over `n` (17); 3σ test (18) and normalisation (19)
//!    `β*_i := β̄* + sgn(β*_i − β̄*)·3σ_β`; corrected estimate (20)
//!    `β̃_i = β̄*' + v (t_i − t_1)` with `β̄*'` the mean of the normalised `β*`.
//!
//! Departures from the print (details in the docs): (6), (13), (19) clip the *deviation* and
//! keep its sign (the printed `|x| = |ref| + k` only agrees when `x` and `ref` have the same
//! sign and `|x| > |ref|`); (15) and (20) lack the factor `Δt` (`v·(i − 1)` is rad/s × 1):
//! the code uses `v·(t_i − t_1)`; (20) uses the normalised mean `β̄*'` rather than the
//! individual `β*_i`, which would hand back the raw measurement (the literal form is kept in
//! [`SessionSteps::beta_literal_20`]). The 3σ steps can be repeated ([`SessionParams::passes`],
//! the "iterative processing of the same array" the paper's conclusion allows); the default,
//! one pass, is the print.
//!
//! After the session, [`Predictor`] is the "prediction" mode: `β(t) = β_end + v (t − t_end)`.
//!
//! [`process_session`] allocates its result (and the per-step trace). The online path,
//! [`SessionProcessor`], keeps fixed-capacity buffers ([`MAX_N`]) and allocates nothing per
//! measurement or per session. [`KalmanBetaDrift`] is the 2-state baseline the paper argues
//! against; [`compare`] runs both on seeded simulated sessions with gross outliers.

use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Capacity of the fixed buffers of [`SessionProcessor`]; also the largest `n`.
pub const MAX_N: usize = 64;

/// Earth radius of the paper's threshold `D/6370`, km.
pub const EARTH_RADIUS_KM: f64 = 6370.0;

/// Most 3σ-normalisation passes accepted by [`SessionParams::validate`].
pub const MAX_PASSES: usize = 10;

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// Everything that can go wrong here; messages name the offending field, index or line.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InsError {
    #[error("ins parameter `{field}` = {value}: {reason}")]
    InvalidParam {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("an INS session needs at least 3 measurements (quorum of the first three), got {got}")]
    TooFewMeasurements { got: usize },
    #[error("measurement {index}: `{field}` is not finite")]
    NonFiniteMeasurement { index: usize, field: &'static str },
    #[error("measurement {index}: time {t_s} s does not increase (previous {prev_t_s} s)")]
    TimeNotIncreasing {
        index: usize,
        t_s: f64,
        prev_t_s: f64,
    },
    #[error("{origin}: empty input, expected the header `t_s,beta_rad`")]
    EmptyCsv { origin: String },
    #[error("{origin}:{line}: bad header `{found}`, expected `t_s,beta_rad`")]
    BadHeader {
        origin: String,
        line: usize,
        found: String,
    },
    #[error("{origin}:{line}: expected 2 comma-separated fields `t_s,beta_rad`, found {found}")]
    BadFieldCount {
        origin: String,
        line: usize,
        found: usize,
    },
    #[error("{origin}:{line}: column `{column}`: cannot parse `{text}` as a number")]
    BadNumber {
        origin: String,
        line: usize,
        column: &'static str,
        text: String,
    },
    #[error("{origin}:{line}: column `{column}`: value {text} is not finite")]
    NonFiniteCsv {
        origin: String,
        line: usize,
        column: &'static str,
        text: String,
    },
    #[error("{origin}:{line}: t_s = {t_s} does not increase (previous row {prev_t_s})")]
    CsvTimeNotIncreasing {
        origin: String,
        line: usize,
        t_s: f64,
        prev_t_s: f64,
    },
    #[error(
        "{origin}: {rows} data row(s); an INS session needs at least 3 (quorum of the first three)"
    )]
    CsvTooFewRows { origin: String, rows: usize },
    #[error("comparison: {what}")]
    BadComparison { what: String },
}

// ---------------------------------------------------------------------------------------------
// Parameters
// ---------------------------------------------------------------------------------------------

fn default_earth_radius() -> f64 {
    EARTH_RADIUS_KM
}
fn default_passes() -> usize {
    1
}

/// Session parameters (config section, e.g. `[ins]`): `n`, `Δt`, `D`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SessionParams {
    /// Measurements per session (paper: 14 in a 15-minute session). 3 ≤ n ≤ [`MAX_N`].
    pub n: usize,
    /// Nominal period between corrections, s (paper: 60 s).
    pub dt_s: f64,
    /// `D` of the threshold `D/6370`: the admissible astro-sight failure error expressed as a
    /// distance on the Earth's surface, km (the paper writes `D_км/6370 км`). The paper gives
    /// no value; skybus's default is 1 km (δ = 1.57e-4 rad ≈ 32″).
    #[serde(alias = "d")]
    pub d_km: f64,
    /// Radius that turns `D` into an angle, km (paper: 6370).
    #[serde(default = "default_earth_radius")]
    pub earth_radius_km: f64,
    /// Number of 3σ normalisation passes in (12)–(13) and (18)–(19); 1 = the paper.
    #[serde(default = "default_passes")]
    pub passes: usize,
}

impl Default for SessionParams {
    fn default() -> Self {
        Self {
            n: 14,
            dt_s: 60.0,
            d_km: 1.0,
            earth_radius_km: EARTH_RADIUS_KM,
            passes: 1,
        }
    }
}

impl SessionParams {
    /// Jump threshold δ = D/R, rad.
    pub fn threshold_rad(&self) -> f64 {
        self.d_km / self.earth_radius_km
    }

    pub fn validate(&self) -> Result<(), InsError> {
        if self.n < 3 || self.n > MAX_N {
            return Err(InsError::InvalidParam {
                field: "n",
                value: self.n as f64,
                reason: "must be in 3..=64",
            });
        }
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return Err(InsError::InvalidParam {
                field: "dt_s",
                value: self.dt_s,
                reason: "must be finite and > 0",
            });
        }
        if !(self.d_km.is_finite() && self.d_km > 0.0) {
            return Err(InsError::InvalidParam {
                field: "d_km",
                value: self.d_km,
                reason: "must be finite and > 0",
            });
        }
        if !(self.earth_radius_km.is_finite() && self.earth_radius_km > 0.0) {
            return Err(InsError::InvalidParam {
                field: "earth_radius_km",
                value: self.earth_radius_km,
                reason: "must be finite and > 0",
            });
        }
        if self.passes < 1 || self.passes > MAX_PASSES {
            return Err(InsError::InvalidParam {
                field: "passes",
                value: self.passes as f64,
                reason: "must be in 1..=10",
            });
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// The steps, on slices (no allocation)
// ---------------------------------------------------------------------------------------------

/// Outcome of the quorum (2-out-of-3) check of the first three measurements.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct QuorumOutcome {
    /// A majority exists (at least one pair agrees).
    pub ok: bool,
    /// Agreement `|β_a − β_b| ≤ δ` of the pairs (1,2), (1,3), (2,3).
    pub agree: [bool; 3],
    /// 0-based index of the measurement that disagreed with both others and was normalised.
    pub normalised: Option<usize>,
}

/// `ref + sgn(x − ref)·k`: the deviation of `x` from `ref` clipped to `k`, sign kept.
#[inline]
fn clip_to(x: f64, reference: f64, k: f64) -> f64 {
    if x >= reference {
        reference + k
    } else {
        reference - k
    }
}

/// Step 1a: quorum check of `beta[0..3]` with threshold `delta`. A measurement that disagrees
/// with both others while those two agree is normalised to within `δ` of their mean (sign of
/// its deviation kept). With no agreeing pair there is no majority: `ok = false`, nothing is
/// changed. Panics if `beta.len() < 3`.
pub fn step_quorum(beta: &mut [f64], delta: f64) -> QuorumOutcome {
    let a12 = (beta[0] - beta[1]).abs() <= delta;
    let a13 = (beta[0] - beta[2]).abs() <= delta;
    let a23 = (beta[1] - beta[2]).abs() <= delta;
    let agree = [a12, a13, a23];
    let n_agree = agree.iter().filter(|&&a| a).count();
    let mut out = QuorumOutcome {
        ok: n_agree > 0,
        agree,
        normalised: None,
    };
    if n_agree == 1 {
        // the odd one out is the measurement not in the agreeing pair
        let (k, a, b) = if a12 {
            (2, 0, 1)
        } else if a13 {
            (1, 0, 2)
        } else {
            (0, 1, 2)
        };
        let m = 0.5 * (beta[a] + beta[b]);
        beta[k] = clip_to(beta[k], m, delta);
        out.normalised = Some(k);
    }
    out
}

/// Step 1b, eq. (5)–(6): for `i ≥ 3` (0-based; the first three are the quorum-verified base),
/// `|β_i − β_{i−1}| ≤ δ`, otherwise `β_i := β_{i−1} + sgn(β_i − β_{i−1})·δ`, comparing with
/// the already-normalised predecessor. Sets bit `i` of `mask` for each normalised `i`;
/// returns how many.
pub fn step_jumps(beta: &mut [f64], delta: f64, mask: &mut u64) -> usize {
    let mut count = 0;
    for i in 3..beta.len() {
        if (beta[i] - beta[i - 1]).abs() > delta {
            beta[i] = clip_to(beta[i], beta[i - 1], delta);
            *mask |= 1u64 << i.min(63);
            count += 1;
        }
    }
    count
}

/// Half-session statistics, eq. (7)–(8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct HalfSessions {
    /// Sizes `n⁽¹⁾ = ⌊n/2⌋`, `n⁽²⁾ = n − n⁽¹⁾`.
    pub n1: usize,
    pub n2: usize,
    /// Means β̄₁, β̄₂ (7), rad.
    pub beta1_cp: f64,
    pub beta2_cp: f64,
    /// Mean times of the halves, s (`t̄₂ − t̄₁ = T/2` for the paper's regular session).
    pub t1_cp: f64,
    pub t2_cp: f64,
    /// Drift (8), rad/s.
    pub drift_rad_s: f64,
}

/// Step 2a, eq. (7)–(8): `v_½ = (β̄₂ − β̄₁)/(t̄₂ − t̄₁)`.
pub fn step_half_sessions(t: &[f64], beta: &[f64]) -> HalfSessions {
    let n = beta.len();
    let n1 = n / 2;
    let n2 = n - n1;
    let beta1_cp = mean(&beta[..n1]);
    let beta2_cp = mean(&beta[n1..]);
    let t1_cp = mean(&t[..n1]);
    let t2_cp = mean(&t[n1..n]);
    HalfSessions {
        n1,
        n2,
        beta1_cp,
        beta2_cp,
        t1_cp,
        t2_cp,
        drift_rad_s: (beta2_cp - beta1_cp) / (t2_cp - t1_cp),
    }
}

/// Step 2b, eq. (9): `v[i−1] = (β_i − β_{i−1})/(t_i − t_{i−1})`, `i = 1..n` (0-based),
/// written into `v[..n−1]`.
pub fn step_pair_drifts(t: &[f64], beta: &[f64], v: &mut [f64]) {
    for i in 1..beta.len() {
        v[i - 1] = (beta[i] - beta[i - 1]) / (t[i] - t[i - 1]);
    }
}

/// `Σ (x − c)² / len` — (10) with `len = n − 1` pairs, (17) with `len = n` measurements.
pub fn variance_about(x: &[f64], c: f64) -> f64 {
    x.iter().map(|&xi| (xi - c) * (xi - c)).sum::<f64>() / x.len() as f64
}

/// Mean of a non-empty slice.
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// 3σ test and normalisation, eq. (12)–(13) and (18)–(19): every `x` with
/// `|x − c| > 3σ` becomes `c + sgn(x − c)·3σ`. Sets bit `i + offset` of `mask` for each
/// normalised `x[i]`; returns how many.
pub fn normalise_3sigma(x: &mut [f64], c: f64, sigma: f64, mask: &mut u64, offset: usize) -> usize {
    let lim = 3.0 * sigma;
    let mut count = 0;
    for (i, xi) in x.iter_mut().enumerate() {
        if (*xi - c).abs() > lim {
            *xi = clip_to(*xi, c, lim);
            *mask |= 1u64 << (i + offset).min(63);
            count += 1;
        }
    }
    count
}

/// Step 3a, eq. (15) with the `Δt` the print drops: `β*_i = β_i − v (t_i − t_1)`.
pub fn step_reduce(t: &[f64], beta: &[f64], v: f64, out: &mut [f64]) {
    for i in 0..beta.len() {
        out[i] = beta[i] - v * (t[i] - t[0]);
    }
}

/// Scalar results of a session (shared by the heap and the fixed-buffer paths).
#[derive(Debug, Clone, Copy, PartialEq)]
struct CoreOut {
    quorum: QuorumOutcome,
    jumps: usize,
    half: HalfSessions,
    var_v: f64,
    sigma_v: f64,
    drift: f64,
    beta_cp: f64,
    var_beta: f64,
    sigma_beta: f64,
    beta_cp_norm: f64,
    /// measurement indices normalised in steps 1 and 3
    mask: u64,
    /// pair indices (pair i = (i−1, i), 1-based in the measurement index) normalised in (13)
    pair_mask: u64,
}

/// Optional snapshots of the intermediate arrays (heap path only).
#[derive(Default)]
struct Snap {
    after_quorum: Vec<f64>,
    after_jumps: Vec<f64>,
    pair_drifts: Vec<f64>,
    beta_star: Vec<f64>,
}

/// Runs the whole session on `t`, `beta` (working copy, normalised in place), scratch `v`
/// (≥ n − 1) and `bstar` (≥ n). No allocation unless `snap` is `Some`.
fn run_core(
    p: &SessionParams,
    t: &[f64],
    beta: &mut [f64],
    v: &mut [f64],
    bstar: &mut [f64],
    mut snap: Option<&mut Snap>,
) -> CoreOut {
    let n = beta.len();
    let delta = p.threshold_rad();
    let mut mask = 0u64;
    // step 1
    let quorum = step_quorum(beta, delta);
    if let Some(k) = quorum.normalised {
        mask |= 1 << k;
    }
    if let Some(s) = snap.as_deref_mut() {
        s.after_quorum = beta.to_vec();
    }
    let jumps = step_jumps(beta, delta, &mut mask);
    if let Some(s) = snap.as_deref_mut() {
        s.after_jumps = beta.to_vec();
    }
    // step 2
    let half = step_half_sessions(t, beta);
    let v = &mut v[..n - 1];
    step_pair_drifts(t, beta, v);
    if let Some(s) = snap.as_deref_mut() {
        s.pair_drifts = v.to_vec();
    }
    let mut pair_mask = 0u64;
    let mut center = half.drift_rad_s;
    let mut var_v = variance_about(v, center);
    let mut sigma_v = var_v.sqrt();
    let mut drift = center;
    for pass in 0..p.passes {
        if pass > 0 {
            center = drift;
            var_v = variance_about(v, center);
            sigma_v = var_v.sqrt();
        }
        let changed = normalise_3sigma(v, center, sigma_v, &mut pair_mask, 1);
        drift = mean(v); // (14)
        if changed == 0 {
            break;
        }
    }
    // step 3
    let bstar = &mut bstar[..n];
    step_reduce(t, beta, drift, bstar);
    if let Some(s) = snap {
        s.beta_star = bstar.to_vec();
    }
    let mut beta_cp = mean(bstar); // (16)
    let mut var_beta = variance_about(bstar, beta_cp); // (17)
    let mut sigma_beta = var_beta.sqrt();
    let (beta_cp0, var_beta0, sigma_beta0) = (beta_cp, var_beta, sigma_beta);
    for pass in 0..p.passes {
        if pass > 0 {
            beta_cp = mean(bstar);
            var_beta = variance_about(bstar, beta_cp);
            sigma_beta = var_beta.sqrt();
        }
        if normalise_3sigma(bstar, beta_cp, sigma_beta, &mut mask, 0) == 0 {
            break;
        }
    }
    let beta_cp_norm = mean(bstar);
    let _ = (var_beta, sigma_beta);
    CoreOut {
        quorum,
        jumps,
        half,
        var_v,
        sigma_v,
        drift,
        beta_cp: beta_cp0,
        var_beta: var_beta0,
        sigma_beta: sigma_beta0,
        beta_cp_norm,
        mask,
        pair_mask,
    }
}

fn check_measurements(m: &[(f64, f64)]) -> Result<(), InsError> {
    if m.len() < 3 {
        return Err(InsError::TooFewMeasurements { got: m.len() });
    }
    for (i, &(t, b)) in m.iter().enumerate() {
        if !t.is_finite() {
            return Err(InsError::NonFiniteMeasurement {
                index: i,
                field: "t_s",
            });
        }
        if !b.is_finite() {
            return Err(InsError::NonFiniteMeasurement {
                index: i,
                field: "beta_rad",
            });
        }
        if i > 0 && t <= m[i - 1].0 {
            return Err(InsError::TimeNotIncreasing {
                index: i,
                t_s: t,
                prev_t_s: m[i - 1].0,
            });
        }
    }
    Ok(())
}

fn mask_indices(mask: u64, n: usize) -> Vec<usize> {
    (0..n.min(64))
        .filter(|&i| mask & (1u64 << i) != 0)
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Heap path: process_session
// ---------------------------------------------------------------------------------------------

/// σ of the session (from the first pass of (11) and (17), before normalisation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sigmas {
    /// σ_v (11), rad/s: spread of the pairwise drifts about `v_½`.
    pub drift_rad_s: f64,
    /// σ_β (17), rad: spread of the reduced measurements about their mean.
    pub beta_rad: f64,
}

/// Intermediate values of every step (for tests and docs). Indices are 0-based.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionSteps {
    /// δ = D/R, rad.
    pub threshold_rad: f64,
    pub quorum: QuorumOutcome,
    pub beta_after_quorum: Vec<f64>,
    /// Indices normalised by (6).
    pub jumps_normalised: Vec<usize>,
    pub beta_after_jumps: Vec<f64>,
    /// (7)–(8).
    pub half: HalfSessions,
    /// (9), before normalisation; `pair_drifts[i − 1]` belongs to the pair (i − 1, i).
    pub pair_drifts: Vec<f64>,
    /// (10), (11) (first pass).
    pub var_drift: f64,
    pub sigma_drift: f64,
    /// Measurement index `i` of each pair (i − 1, i) normalised by (13).
    pub pairs_normalised: Vec<usize>,
    /// (14): the refined drift.
    pub drift_rad_s: f64,
    /// (15), before normalisation.
    pub beta_star: Vec<f64>,
    /// (16), (17) (first pass).
    pub beta_cp: f64,
    pub var_beta: f64,
    pub sigma_beta: f64,
    /// Indices normalised by (19).
    pub beta_star_normalised_idx: Vec<usize>,
    /// β* after (19).
    pub beta_star_normalised: Vec<f64>,
    /// Mean of β* after (19): the epoch estimate of β at `t_1`.
    pub beta_cp_normalised: f64,
    /// (20) read literally, `β*_i + v (t_i − t_1)` with the individual normalised `β*_i`.
    pub beta_literal_20: Vec<f64>,
}

/// Result of one session.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SessionResult {
    /// ṽ = v^CP after (14), rad/s.
    pub drift_rad_s: f64,
    /// β̃_i (20), rad, one per measurement.
    pub beta_rad: Vec<f64>,
    /// 0-based indices of measurements normalised by the quorum, (6) or (19).
    pub rejected: Vec<usize>,
    /// The first three measurements had a majority.
    pub quorum_ok: bool,
    pub sigma: Sigmas,
    /// Time of the last measurement, s (start of prediction mode).
    pub t_end_s: f64,
    pub steps: SessionSteps,
}

/// Runs steps 1–3 on one session (all of `measurements`, ≥ 3, times strictly increasing;
/// `params.n` is the session length of the online [`SessionProcessor`] and the simulator, and
/// is not required here). Formulas use the actual timestamps; for the paper's regular session
/// they are the printed ones (with the `Δt` restored in (15) and (20)).
pub fn process_session(
    params: &SessionParams,
    measurements: &[(f64, f64)],
) -> Result<SessionResult, InsError> {
    params.validate()?;
    check_measurements(measurements)?;
    let n = measurements.len();
    let t: Vec<f64> = measurements.iter().map(|m| m.0).collect();
    let mut beta: Vec<f64> = measurements.iter().map(|m| m.1).collect();
    let mut v = vec![0.0; n - 1];
    let mut bstar = vec![0.0; n];
    let mut snap = Snap::default();
    let c = run_core(params, &t, &mut beta, &mut v, &mut bstar, Some(&mut snap));
    let t0 = t[0];
    let beta_tilde: Vec<f64> = t
        .iter()
        .map(|&ti| c.beta_cp_norm + c.drift * (ti - t0))
        .collect();
    let beta_literal: Vec<f64> = t
        .iter()
        .zip(&bstar)
        .map(|(&ti, &b)| b + c.drift * (ti - t0))
        .collect();
    let jumps_normalised: Vec<usize> = (3..n)
        .filter(|&i| snap.after_jumps[i] != snap.after_quorum[i])
        .collect();
    let mut star_mask = c.mask;
    // bits of the mask set by the quorum / (6) vs by (19): recompute (19)'s from the arrays
    for (i, (a, b)) in bstar.iter().zip(&snap.beta_star).enumerate() {
        if a == b {
            star_mask &= !(1u64 << i.min(63));
        }
    }
    let _ = c.jumps;
    let steps = SessionSteps {
        threshold_rad: params.threshold_rad(),
        quorum: c.quorum,
        beta_after_quorum: snap.after_quorum,
        jumps_normalised,
        beta_after_jumps: snap.after_jumps,
        half: c.half,
        pair_drifts: snap.pair_drifts,
        var_drift: c.var_v,
        sigma_drift: c.sigma_v,
        pairs_normalised: mask_indices(c.pair_mask, n),
        drift_rad_s: c.drift,
        beta_star: snap.beta_star,
        beta_cp: c.beta_cp,
        var_beta: c.var_beta,
        sigma_beta: c.sigma_beta,
        beta_star_normalised_idx: mask_indices(star_mask, n),
        beta_star_normalised: bstar,
        beta_cp_normalised: c.beta_cp_norm,
        beta_literal_20: beta_literal,
    };
    Ok(SessionResult {
        drift_rad_s: c.drift,
        beta_rad: beta_tilde,
        rejected: mask_indices(c.mask, n),
        quorum_ok: c.quorum.ok,
        sigma: Sigmas {
            drift_rad_s: c.sigma_v,
            beta_rad: c.sigma_beta,
        },
        t_end_s: t[n - 1],
        steps,
    })
}

// ---------------------------------------------------------------------------------------------
// Online path: SessionProcessor (fixed buffers)
// ---------------------------------------------------------------------------------------------

/// Result of a session from [`SessionProcessor`] (no heap).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SessionResultFixed {
    pub n: usize,
    pub drift_rad_s: f64,
    /// β̃_i (20) in `beta_rad[..n]`.
    pub beta_rad: [f64; MAX_N],
    /// Bit i set: measurement i normalised (quorum, (6) or (19)).
    pub rejected_mask: u64,
    pub quorum_ok: bool,
    pub sigma: Sigmas,
    pub t_end_s: f64,
}

impl SessionResultFixed {
    pub fn beta(&self) -> &[f64] {
        &self.beta_rad[..self.n]
    }
    pub fn rejected(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.n).filter(move |&i| self.rejected_mask & (1u64 << i) != 0)
    }
    /// β̃ at the last measurement.
    pub fn beta_end(&self) -> f64 {
        self.beta_rad[self.n - 1]
    }
}

/// Online session processing for a corrector receiving one correction every `Δt`: buffers
/// `params.n` measurements in fixed arrays and runs the session when the `n`-th arrives.
/// Allocation-free. After a session it keeps the [`Predictor`] of the last good session.
#[derive(Debug, Clone)]
pub struct SessionProcessor {
    params: SessionParams,
    t: [f64; MAX_N],
    beta: [f64; MAX_N],
    v: [f64; MAX_N],
    bstar: [f64; MAX_N],
    len: usize,
    predictor: Option<Predictor>,
}

impl SessionProcessor {
    pub fn new(params: SessionParams) -> Result<Self, InsError> {
        params.validate()?;
        Ok(Self {
            params,
            t: [0.0; MAX_N],
            beta: [0.0; MAX_N],
            v: [0.0; MAX_N],
            bstar: [0.0; MAX_N],
            len: 0,
            predictor: None,
        })
    }

    /// Measurements buffered in the current session.
    pub fn len(&self) -> usize {
        self.len
    }
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Drops the partial session (e.g. the corrector lost its star for too long).
    pub fn reset(&mut self) {
        self.len = 0;
    }

    /// Adds one correction. Non-finite values and non-increasing times are refused (the
    /// buffer is unchanged). Returns the session result when the `n`-th measurement arrives;
    /// a result with a quorum is also installed as the predictor.
    pub fn push(
        &mut self,
        t_s: f64,
        beta_rad: f64,
    ) -> Result<Option<SessionResultFixed>, InsError> {
        if !t_s.is_finite() {
            return Err(InsError::NonFiniteMeasurement {
                index: self.len,
                field: "t_s",
            });
        }
        if !beta_rad.is_finite() {
            return Err(InsError::NonFiniteMeasurement {
                index: self.len,
                field: "beta_rad",
            });
        }
        if self.len > 0 && t_s <= self.t[self.len - 1] {
            return Err(InsError::TimeNotIncreasing {
                index: self.len,
                t_s,
                prev_t_s: self.t[self.len - 1],
            });
        }
        self.t[self.len] = t_s;
        self.beta[self.len] = beta_rad;
        self.len += 1;
        if self.len < self.params.n {
            return Ok(None);
        }
        let n = self.len;
        self.len = 0;
        let c = run_core(
            &self.params,
            &self.t[..n],
            &mut self.beta[..n],
            &mut self.v,
            &mut self.bstar,
            None,
        );
        let mut out = SessionResultFixed {
            n,
            drift_rad_s: c.drift,
            beta_rad: [0.0; MAX_N],
            rejected_mask: c.mask,
            quorum_ok: c.quorum.ok,
            sigma: Sigmas {
                drift_rad_s: c.sigma_v,
                beta_rad: c.sigma_beta,
            },
            t_end_s: self.t[n - 1],
        };
        for i in 0..n {
            out.beta_rad[i] = c.beta_cp_norm + c.drift * (self.t[i] - self.t[0]);
        }
        if out.quorum_ok {
            self.predictor = Some(Predictor::from_fixed(&out));
        }
        Ok(Some(out))
    }

    /// Prediction mode from the last session with a quorum.
    pub fn predictor(&self) -> Option<&Predictor> {
        self.predictor.as_ref()
    }
}

// ---------------------------------------------------------------------------------------------
// Prediction mode
// ---------------------------------------------------------------------------------------------

/// "Prediction" mode: after a session, `β(t) = β_end + v (t − t_end)` while no corrections
/// arrive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Predictor {
    pub t_end_s: f64,
    pub beta_end_rad: f64,
    pub drift_rad_s: f64,
}

impl Predictor {
    pub fn new(t_end_s: f64, beta_end_rad: f64, drift_rad_s: f64) -> Self {
        Self {
            t_end_s,
            beta_end_rad,
            drift_rad_s,
        }
    }
    pub fn from_result(r: &SessionResult) -> Self {
        Self::new(r.t_end_s, *r.beta_rad.last().expect("n ≥ 3"), r.drift_rad_s)
    }
    pub fn from_fixed(r: &SessionResultFixed) -> Self {
        Self::new(r.t_end_s, r.beta_end(), r.drift_rad_s)
    }
    /// β predicted at `t_s`.
    pub fn predict(&self, t_s: f64) -> f64 {
        self.beta_end_rad + self.drift_rad_s * (t_s - self.t_end_s)
    }
}

// ---------------------------------------------------------------------------------------------
// Kalman baseline
// ---------------------------------------------------------------------------------------------

/// Tuning of the 2-state Kalman filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KalmanConfig {
    /// Measurement noise σ, rad.
    pub meas_sigma_rad: f64,
    /// Drift random-walk intensity, rad/s/√s (0: constant drift).
    pub drift_rw_rad_s_per_sqrt_s: f64,
    /// Prior σ of β and of the drift (prior mean 0).
    pub p0_beta_rad: f64,
    pub p0_drift_rad_s: f64,
    /// Innovation gate in σ of the innovation (None: the plain filter, the paper's baseline).
    pub gate_sigma: Option<f64>,
}

/// States β (rad) and drift v (rad/s); `β_{k+1} = β_k + v Δt`, `v_{k+1} = v_k + w`, `z = β + e`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KalmanBetaDrift {
    cfg: KalmanConfig,
    x: [f64; 2],
    p: [[f64; 2]; 2],
    t_last: Option<f64>,
    rejected: usize,
}

impl KalmanBetaDrift {
    pub fn new(cfg: KalmanConfig) -> Self {
        Self {
            cfg,
            x: [0.0, 0.0],
            p: [
                [cfg.p0_beta_rad * cfg.p0_beta_rad, 0.0],
                [0.0, cfg.p0_drift_rad_s * cfg.p0_drift_rad_s],
            ],
            t_last: None,
            rejected: 0,
        }
    }

    /// Propagates to `t_s` and fuses `z_rad`. Returns whether the measurement was used (false
    /// only when gated out).
    pub fn update(&mut self, t_s: f64, z_rad: f64) -> Result<bool, InsError> {
        if !t_s.is_finite() {
            return Err(InsError::NonFiniteMeasurement {
                index: 0,
                field: "t_s",
            });
        }
        if !z_rad.is_finite() {
            return Err(InsError::NonFiniteMeasurement {
                index: 0,
                field: "beta_rad",
            });
        }
        if let Some(tl) = self.t_last {
            if t_s < tl {
                return Err(InsError::TimeNotIncreasing {
                    index: 0,
                    t_s,
                    prev_t_s: tl,
                });
            }
            let dt = t_s - tl;
            let [b, v] = self.x;
            self.x = [b + v * dt, v];
            let p = self.p;
            // F P Fᵀ with F = [[1, dt], [0, 1]]
            let p00 = p[0][0] + dt * (p[1][0] + p[0][1]) + dt * dt * p[1][1];
            let p01 = p[0][1] + dt * p[1][1];
            let p11 = p[1][1];
            let q = self.cfg.drift_rw_rad_s_per_sqrt_s * self.cfg.drift_rw_rad_s_per_sqrt_s;
            self.p = [
                [p00 + q * dt * dt * dt / 3.0, p01 + q * dt * dt / 2.0],
                [p01 + q * dt * dt / 2.0, p11 + q * dt],
            ];
        }
        self.t_last = Some(t_s);
        let r = self.cfg.meas_sigma_rad * self.cfg.meas_sigma_rad;
        let y = z_rad - self.x[0];
        let s = self.p[0][0] + r;
        if let Some(g) = self.cfg.gate_sigma {
            if y * y > g * g * s {
                self.rejected += 1;
                return Ok(false);
            }
        }
        let k0 = self.p[0][0] / s;
        let k1 = self.p[1][0] / s;
        self.x = [self.x[0] + k0 * y, self.x[1] + k1 * y];
        let p = self.p;
        let p00 = (1.0 - k0) * p[0][0];
        let p01 = (1.0 - k0) * p[0][1];
        let p11 = p[1][1] - k1 * p[0][1];
        self.p = [[p00, p01], [p01, p11]];
        Ok(true)
    }

    /// (β, drift) at the time of the last update.
    pub fn estimate(&self) -> (f64, f64) {
        (self.x[0], self.x[1])
    }
    /// Covariance of (β, drift).
    pub fn covariance(&self) -> [[f64; 2]; 2] {
        self.p
    }
    /// Measurements gated out so far.
    pub fn gated_out(&self) -> usize {
        self.rejected
    }
}

// ---------------------------------------------------------------------------------------------
// Simulator and comparison
// ---------------------------------------------------------------------------------------------

/// What the simulated astro corrections look like (the paper gives no numbers; these are
/// skybus's, see the docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    /// σ of the true initial error β0 ~ N(0, σ²), rad.
    pub beta0_sigma_rad: f64,
    /// σ of the true (constant) drift ~ N(0, σ²), rad/s.
    pub drift_sigma_rad_s: f64,
    /// White measurement noise σ, rad.
    pub noise_sigma_rad: f64,
    /// Gross failure: added error of magnitude U(min, max), random sign, rad.
    pub outlier_min_rad: f64,
    pub outlier_max_rad: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            beta0_sigma_rad: 1.0e-3,    // ≈ 3.4′
            drift_sigma_rad_s: 4.85e-7, // ≈ 0.1 °/h
            noise_sigma_rad: 2.0e-5,    // ≈ 4″
            outlier_min_rad: 2.0e-4,    // ≈ 41″, above δ = 1 km / 6370 km
            outlier_max_rad: 5.0e-3,    // ≈ 17′
        }
    }
}

impl SimParams {
    fn validate(&self) -> Result<(), InsError> {
        let ok = |x: f64| x.is_finite() && x >= 0.0;
        if !(ok(self.beta0_sigma_rad)
            && ok(self.drift_sigma_rad_s)
            && ok(self.noise_sigma_rad)
            && ok(self.outlier_min_rad)
            && ok(self.outlier_max_rad)
            && self.outlier_min_rad <= self.outlier_max_rad)
        {
            return Err(InsError::BadComparison {
                what: "simulator sigmas must be finite and ≥ 0, outlier_min ≤ outlier_max".into(),
            });
        }
        Ok(())
    }
}

/// The Kalman tuning matched to a simulator: true noise σ, constant drift, diffuse prior on β
/// (10 × β0's σ) and on the drift (10 × its σ), no gate.
pub fn kalman_config_for(sim: &SimParams) -> KalmanConfig {
    KalmanConfig {
        meas_sigma_rad: sim.noise_sigma_rad,
        drift_rw_rad_s_per_sqrt_s: 0.0,
        p0_beta_rad: 10.0 * sim.beta0_sigma_rad.max(1e-12),
        p0_drift_rad_s: 10.0 * sim.drift_sigma_rad_s.max(1e-15),
        gate_sigma: None,
    }
}

/// One simulated session.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSession {
    pub beta0_rad: f64,
    pub drift_rad_s: f64,
    /// `(t_i, β_i)`, `t_i = i·Δt`, `i = 0..n`.
    pub measurements: Vec<(f64, f64)>,
    /// Indices carrying a gross failure.
    pub outliers: Vec<usize>,
}

impl SimSession {
    /// True β at `t_s`.
    pub fn truth(&self, t_s: f64) -> f64 {
        self.beta0_rad + self.drift_rad_s * t_s
    }
}

/// Simulates `params.n` measurements `β0 + v t_i + e_i` (+ a gross failure with probability
/// `outlier_prob` per measurement).
pub fn simulate_session(
    params: &SessionParams,
    sim: &SimParams,
    outlier_prob: f64,
    rng: &mut ChaCha8Rng,
) -> SimSession {
    let std = |s: f64| Normal::new(0.0, s).expect("σ ≥ 0");
    let beta0 = std(sim.beta0_sigma_rad).sample(rng);
    let drift = std(sim.drift_sigma_rad_s).sample(rng);
    let noise = std(sim.noise_sigma_rad);
    let mut measurements = Vec::with_capacity(params.n);
    let mut outliers = Vec::new();
    for i in 0..params.n {
        let t = i as f64 * params.dt_s;
        let mut z = beta0 + drift * t + noise.sample(rng);
        if rng.gen::<f64>() < outlier_prob {
            let a = sim.outlier_min_rad
                + (sim.outlier_max_rad - sim.outlier_min_rad) * rng.gen::<f64>();
            z += if rng.gen::<bool>() { a } else { -a };
            outliers.push(i);
        }
        measurements.push((t, z));
    }
    SimSession {
        beta0_rad: beta0,
        drift_rad_s: drift,
        measurements,
        outliers,
    }
}

/// RMS errors of one method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RmsPair {
    /// RMS of β̂(t_end) − β(t_end), rad.
    pub beta: f64,
    /// RMS of v̂ − v, rad/s.
    pub drift: f64,
}

/// `{session, kalman} × {beta, drift}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RmsTable {
    pub session: RmsPair,
    pub kalman: RmsPair,
}

/// Result of [`compare`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub rms: RmsTable,
    pub sessions: usize,
    pub outlier_prob: f64,
    pub seed: u64,
    /// Gross failures injected in all sessions.
    pub outliers_injected: usize,
    /// Sessions whose first three measurements had no majority.
    pub quorum_failures: usize,
    /// RMS β error at t_end of the literal (20), `β*_n + v (t_n − t_1)`, rad.
    pub session_literal_beta: f64,
}

/// [`compare_with`] with the default simulator and the matched, ungated Kalman filter.
pub fn compare(
    params: &SessionParams,
    sessions: usize,
    outlier_prob: f64,
    seed: u64,
) -> Result<Comparison, InsError> {
    let sim = SimParams::default();
    compare_with(
        params,
        &sim,
        &kalman_config_for(&sim),
        sessions,
        outlier_prob,
        seed,
    )
}

/// Runs `sessions` seeded sessions through [`process_session`] and [`KalmanBetaDrift`] and
/// returns the RMS errors of β at the end of the session (the epoch the one-shot correction
/// and the prediction mode start from) and of the drift.
pub fn compare_with(
    params: &SessionParams,
    sim: &SimParams,
    kcfg: &KalmanConfig,
    sessions: usize,
    outlier_prob: f64,
    seed: u64,
) -> Result<Comparison, InsError> {
    params.validate()?;
    sim.validate()?;
    if sessions == 0 {
        return Err(InsError::BadComparison {
            what: "--sessions must be ≥ 1".into(),
        });
    }
    if !(0.0..=1.0).contains(&outlier_prob) {
        return Err(InsError::BadComparison {
            what: format!("--outlier-prob {outlier_prob} must be in [0, 1]"),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut sb, mut sd, mut kb, mut kd, mut lb) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut injected = 0;
    let mut qfail = 0;
    for _ in 0..sessions {
        let s = simulate_session(params, sim, outlier_prob, &mut rng);
        injected += s.outliers.len();
        let t_end = s.measurements.last().expect("n ≥ 3").0;
        let truth_end = s.truth(t_end);
        let r = process_session(params, &s.measurements)?;
        if !r.quorum_ok {
            qfail += 1;
        }
        sb += (r.beta_rad.last().unwrap() - truth_end).powi(2);
        lb += (r.steps.beta_literal_20.last().unwrap() - truth_end).powi(2);
        sd += (r.drift_rad_s - s.drift_rad_s).powi(2);
        let mut kf = KalmanBetaDrift::new(*kcfg);
        for &(t, z) in &s.measurements {
            kf.update(t, z)?;
        }
        let (b, v) = kf.estimate();
        kb += (b - truth_end).powi(2);
        kd += (v - s.drift_rad_s).powi(2);
    }
    let m = sessions as f64;
    let rms = |x: f64| (x / m).sqrt();
    Ok(Comparison {
        rms: RmsTable {
            session: RmsPair {
                beta: rms(sb),
                drift: rms(sd),
            },
            kalman: RmsPair {
                beta: rms(kb),
                drift: rms(kd),
            },
        },
        sessions,
        outlier_prob,
        seed,
        outliers_injected: injected,
        quorum_failures: qfail,
        session_literal_beta: rms(lb),
    })
}

// ---------------------------------------------------------------------------------------------
// CSV and the analyze commands
// ---------------------------------------------------------------------------------------------

/// Reads `t_s,beta_rad` CSV: header first (after blank and `#` lines), then one measurement
/// per line. Errors name `origin` and the 1-based line. At least 3 rows, finite values, times
/// strictly increasing.
pub fn read_csv(text: &str, origin: &str) -> Result<Vec<(f64, f64)>, InsError> {
    let mut header_seen = false;
    let mut rows: Vec<(f64, f64)> = Vec::new();
    let mut prev_t: Option<f64> = None;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let l = raw.trim().trim_start_matches('\u{feff}');
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if !header_seen {
            if fields != ["t_s", "beta_rad"] {
                return Err(InsError::BadHeader {
                    origin: origin.into(),
                    line,
                    found: l.into(),
                });
            }
            header_seen = true;
            continue;
        }
        if fields.len() != 2 {
            return Err(InsError::BadFieldCount {
                origin: origin.into(),
                line,
                found: fields.len(),
            });
        }
        let mut vals = [0.0; 2];
        for (j, (col, txt)) in ["t_s", "beta_rad"].iter().zip(&fields).enumerate() {
            let x: f64 = txt.parse().map_err(|_| InsError::BadNumber {
                origin: origin.into(),
                line,
                column: col,
                text: (*txt).into(),
            })?;
            if !x.is_finite() {
                return Err(InsError::NonFiniteCsv {
                    origin: origin.into(),
                    line,
                    column: col,
                    text: (*txt).into(),
                });
            }
            vals[j] = x;
        }
        if let Some(p) = prev_t {
            if vals[0] <= p {
                return Err(InsError::CsvTimeNotIncreasing {
                    origin: origin.into(),
                    line,
                    t_s: vals[0],
                    prev_t_s: p,
                });
            }
        }
        prev_t = Some(vals[0]);
        rows.push((vals[0], vals[1]));
    }
    if !header_seen {
        return Err(InsError::EmptyCsv {
            origin: origin.into(),
        });
    }
    if rows.len() < 3 {
        return Err(InsError::CsvTooFewRows {
            origin: origin.into(),
            rows: rows.len(),
        });
    }
    Ok(rows)
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    /// δ = 1 km / 6370 km.
    fn p14() -> SessionParams {
        SessionParams::default()
    }

    fn session(betas: &[f64], dt: f64) -> Vec<(f64, f64)> {
        betas
            .iter()
            .enumerate()
            .map(|(i, &b)| (i as f64 * dt, b))
            .collect()
    }

    #[test]
    fn params_validate_and_deserialize() {
        assert!(p14().validate().is_ok());
        assert!(close(p14().threshold_rad(), 1.0 / 6370.0, 1e-15));
        let p: SessionParams = serde_json::from_str(r#"{"n":14,"dt_s":60,"d":2.0}"#).unwrap();
        assert_eq!(p.d_km, 2.0);
        assert_eq!(p.passes, 1);
        assert!(
            serde_json::from_str::<SessionParams>(r#"{"n":14,"dt_s":60,"d_km":1,"extra":1}"#)
                .is_err()
        );
        for bad in [
            SessionParams { n: 2, ..p14() },
            SessionParams { n: 65, ..p14() },
            SessionParams { dt_s: 0.0, ..p14() },
            SessionParams {
                d_km: f64::NAN,
                ..p14()
            },
            SessionParams { passes: 0, ..p14() },
        ] {
            assert!(
                matches!(bad.validate(), Err(InsError::InvalidParam { .. })),
                "{bad:?}"
            );
        }
    }

    #[test]
    fn quorum_cases() {
        let d = 1.0;
        // all agree
        let mut b = [0.0, 0.5, 0.9];
        let q = step_quorum(&mut b, d);
        assert!(q.ok && q.normalised.is_none() && q.agree == [true, true, true]);
        // one pair fails (1,3) but 2 agrees with both: accepted
        let mut b = [0.0, 0.8, 1.6];
        let q = step_quorum(&mut b, d);
        assert_eq!(
            (q.ok, q.normalised, q.agree),
            (true, None, [true, false, true])
        );
        // β2 disagrees with both: normalised to mean(β1, β3) + δ = 0.1 + 1
        let mut b = [0.0, 5.0, 0.2];
        let q = step_quorum(&mut b, d);
        assert_eq!((q.ok, q.normalised), (true, Some(1)));
        assert!(close(b[1], 1.1, 1e-12));
        // β1 disagrees, negative side: mean(β2, β3) − δ
        let mut b = [-7.0, 0.0, 0.4];
        let q = step_quorum(&mut b, d);
        assert_eq!(q.normalised, Some(0));
        assert!(close(b[0], 0.2 - 1.0, 1e-12));
        // no majority
        let mut b = [0.0, 3.0, 6.0];
        let q = step_quorum(&mut b, d);
        assert!(!q.ok && q.normalised.is_none());
        assert_eq!(b, [0.0, 3.0, 6.0]);
    }

    #[test]
    fn jump_threshold_5_6() {
        let d = 1.0;
        let mut b = [0.0, 0.1, 0.2, 3.0, 0.4, -5.0, -5.5];
        let mut mask = 0;
        let c = step_jumps(&mut b, d, &mut mask);
        // 3.0 → 0.2 + 1 = 1.2; 0.4 ok (|0.4 − 1.2| = 0.8); −5 → 0.4 − 1 = −0.6; −5.5 → −1.6
        assert_eq!(c, 3);
        assert_eq!(mask, (1 << 3) | (1 << 5) | (1 << 6));
        let want = [0.0, 0.1, 0.2, 1.2, 0.4, -0.6, -1.6];
        for (x, w) in b.iter().zip(want) {
            assert!(close(*x, w, 1e-12), "{b:?}");
        }
        // the printed (6) |β_{i+1}| = |β_i| + δ would give −(0.4 + 1) = −1.4 at i = 5: a jump
        // of 1.8 > δ, which (5) would refuse again; the clip does not.
    }

    #[test]
    fn half_sessions_7_8_paper_regular_session() {
        // n = 14, Δt = 60 s: t̄₂ − t̄₁ = 7 min = T/2 with T = nΔt = 14 min, so (8) = 2(β̄₂ − β̄₁)/T
        let b: Vec<f64> = (0..14).map(|i| if i < 7 { 1.0 } else { 3.0 }).collect();
        let t: Vec<f64> = (0..14).map(|i| i as f64 * 60.0).collect();
        let h = step_half_sessions(&t, &b);
        assert_eq!((h.n1, h.n2), (7, 7));
        assert!(close(h.t2_cp - h.t1_cp, 420.0, 1e-12));
        assert!(close(
            h.drift_rad_s,
            2.0 * (3.0 - 1.0) / (14.0 * 60.0),
            1e-12
        ));
        // odd n = 5: halves of 2 and 3, centroids 30 s and 180 s
        let h = step_half_sessions(&t[..5], &[0.0, 1.0, 2.0, 3.0, 4.0]);
        assert_eq!((h.n1, h.n2), (2, 3));
        assert!(close(h.drift_rad_s, (3.0 - 0.5) / 150.0, 1e-12));
    }

    #[test]
    fn pair_drifts_variance_3sigma_9_14() {
        // hand-computed: 5 pair drifts 1,1,1,1,11 (units of 1/Δt), centre 1 →
        // D = 100/5 = 20, σ = 4.472, 3σ = 13.4: nothing normalised (masking of a lone pair);
        // with centre 0 and values 1,1,1,1,1,1,1,1,1,30 (10 pairs): D = (9 + 900)/10 = 90.9,
        // σ = 9.534, 3σ = 28.6 → 30 normalised to 28.6
        let mut v = [1.0, 1.0, 1.0, 1.0, 11.0];
        let s = variance_about(&v, 1.0).sqrt();
        assert!(close(s, 20f64.sqrt(), 1e-12));
        let mut m = 0;
        assert_eq!(normalise_3sigma(&mut v, 1.0, s, &mut m, 1), 0);
        let mut v = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 30.0];
        let var = variance_about(&v, 0.0);
        assert!(close(var, 90.9, 1e-12));
        let s = var.sqrt();
        let mut m = 0;
        assert_eq!(normalise_3sigma(&mut v, 0.0, s, &mut m, 1), 1);
        assert_eq!(m, 1 << 10);
        assert!(close(v[9], 3.0 * 90.9f64.sqrt(), 1e-12));
        // (14) after normalisation
        assert!(close(mean(&v), (9.0 + 3.0 * 90.9f64.sqrt()) / 10.0, 1e-12));
        // (9) with timestamps
        let mut out = [0.0; 2];
        step_pair_drifts(&[0.0, 60.0, 120.0], &[0.0, 6.0, 18.0], &mut out);
        assert_eq!(out, [0.1, 0.2]);
    }

    #[test]
    fn clean_linear_session_is_exact() {
        // β = β0 + v t exactly: every step is exact, nothing is normalised
        let (b0, v) = (1e-3, 5e-7);
        let m: Vec<(f64, f64)> = (0..14)
            .map(|i| (i as f64 * 60.0, b0 + v * i as f64 * 60.0))
            .collect();
        let r = process_session(&p14(), &m).unwrap();
        assert!(r.quorum_ok && r.rejected.is_empty());
        assert!(close(r.steps.half.drift_rad_s, v, 1e-9));
        assert!(close(r.drift_rad_s, v, 1e-9));
        for (i, b) in r.steps.beta_star.iter().enumerate() {
            assert!(close(*b, b0, 1e-12), "β*_{i}");
        }
        for (i, b) in r.beta_rad.iter().enumerate() {
            assert!(close(*b, m[i].1, 1e-12));
        }
        assert!(r.sigma.beta_rad < 1e-15);
    }

    /// A hand-computed 6-measurement session (Δt = 60 s, δ = 1/6370 ≈ 1.57e-4 rad) with one
    /// β* outlier below δ but beyond 3σ_β.
    #[test]
    fn hand_computed_session_all_steps() {
        let u = 1e-5;
        // β: 0, 0, 0, 12, 0, 0 (×1e-5 rad); the jump 12e-5 < δ = 15.7e-5 passes (5)
        let m = session(&[0.0, 0.0, 0.0, 12.0 * u, 0.0, 0.0], 60.0);
        let r = process_session(&p14(), &m).unwrap();
        let s = &r.steps;
        assert!(s.quorum.ok && s.quorum.normalised.is_none() && s.jumps_normalised.is_empty());
        // (7): halves {0,0,0} and {12,0,0}: β̄₁ = 0, β̄₂ = 4u; t̄₁ = 60, t̄₂ = 240 → v½ = 4u/180
        assert!(close(s.half.beta2_cp, 4.0 * u, 1e-12));
        let vh = 4.0 * u / 180.0;
        assert!(close(s.half.drift_rad_s, vh, 1e-12));
        // (9): 0, 0, +12u/60, −12u/60, 0
        let a = 12.0 * u / 60.0;
        assert_eq!(s.pair_drifts.len(), 5);
        assert!(close(s.pair_drifts[2], a, 1e-12) && close(s.pair_drifts[3], -a, 1e-12));
        // (10): [3 vh² + (a − vh)² + (a + vh)²]/5
        let var = (3.0 * vh * vh + (a - vh).powi(2) + (a + vh).powi(2)) / 5.0;
        assert!(close(s.var_drift, var, 1e-12));
        // (12): max |v − vh| = a + vh = 2.22e-6 < 3σ = 3·1.41e-6: nothing normalised
        assert!(s.pairs_normalised.is_empty());
        // (14): mean of pair drifts telescopes to (β6 − β1)/(t6 − t1) = 0
        assert!(r.drift_rad_s.abs() < 1e-20);
        // (15)–(17): β* = β; mean 2u; D = (5·4u² + 100u²)/6 = 20u²; σ = 4.472u
        assert!(close(s.beta_cp, 2.0 * u, 1e-12));
        assert!(close(s.var_beta, 20.0 * u * u, 1e-12));
        // (18): |12u − 2u| = 10u ≤ 3σ = 13.4u → kept (the single-pass 3σ masks itself)
        assert!(s.beta_star_normalised_idx.is_empty());
        // with a 14-sample session the same outlier is caught: population σ ≤ (n−1)/√n·|dev|
        let mut b = vec![0.0; 14];
        b[6] = 12.0 * u;
        let r = process_session(&p14(), &session(&b, 60.0)).unwrap();
        // β̄* = 12u/14; σ² = (13·(12u/14)² + (12u − 12u/14)²)/14; |dev|/σ = 13/√13 = 3.606 > 3
        let mu = 12.0 * u / 14.0;
        let sig = ((13.0 * mu * mu + (12.0 * u - mu).powi(2)) / 14.0).sqrt();
        assert!(close(r.steps.sigma_beta, sig, 1e-12));
        assert_eq!(r.rejected, vec![6]);
        assert!(close(
            r.steps.beta_star_normalised[6],
            mu + 3.0 * sig,
            1e-12
        ));
        // (20): β̃_i = mean of normalised β* (+ v(t − t1), v = 0 here)
        let bcp = (13.0 * 0.0 + mu + 3.0 * sig) / 14.0;
        assert!(close(r.steps.beta_cp_normalised, bcp, 1e-12));
        assert!(r.beta_rad.iter().all(|&x| close(x, bcp, 1e-12)));
        // the literal (20) hands back the individual normalised β*
        assert!(close(r.steps.beta_literal_20[6], mu + 3.0 * sig, 1e-12));
        assert_eq!(r.steps.beta_literal_20[0], 0.0);
    }

    #[test]
    fn reduction_15_restores_dt() {
        let t = [0.0, 60.0, 120.0];
        let mut out = [0.0; 3];
        step_reduce(&t, &[1.0, 1.6, 2.2], 0.01, &mut out);
        // β_i − v·(t_i − t_1) = β_i − 0.01·60·(i − 1): all 1.0 (the print's v·(i − 1) would
        // subtract 0.01 and 0.02)
        for x in out {
            assert!(close(x, 1.0, 1e-12));
        }
    }

    fn noisy(seed: u64, n: usize, sigma: f64, v: f64) -> Vec<(f64, f64)> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let e = Normal::new(0.0, sigma).unwrap();
        (0..n)
            .map(|i| {
                (
                    i as f64 * 60.0,
                    3e-4 + v * i as f64 * 60.0 + e.sample(&mut rng),
                )
            })
            .collect()
    }

    #[test]
    fn gross_outlier_is_normalised_and_drift_moves_less_than_3sigma() {
        let p = p14();
        for seed in 0..50u64 {
            let clean = noisy(seed, 14, 2e-5, 4e-7);
            let rc = process_session(&p, &clean).unwrap();
            for k in [0usize, 1, 2, 4, 7, 10, 13] {
                for sign in [1.0, -1.0] {
                    let mut m = clean.clone();
                    m[k].1 += sign * 5e-3; // ≈ 32 δ: a gross astro-sight failure
                    let r = process_session(&p, &m).unwrap();
                    assert!(
                        r.rejected.contains(&k),
                        "seed {seed} k {k}: {:?}",
                        r.rejected
                    );
                    let dv = (r.drift_rad_s - rc.drift_rad_s).abs();
                    assert!(
                        dv <= 3.0 * rc.sigma.drift_rad_s,
                        "seed {seed} k {k}: Δv {dv:e} vs 3σ {:e}",
                        3.0 * rc.sigma.drift_rad_s
                    );
                }
            }
        }
    }

    #[test]
    fn processor_matches_process_session_and_predicts() {
        let p = p14();
        let mut proc_ = SessionProcessor::new(p).unwrap();
        let mut m = noisy(7, 14, 2e-5, 4e-7);
        m[5].1 += 3e-3;
        let mut got = None;
        for (i, &(t, b)) in m.iter().enumerate() {
            let r = proc_.push(t, b).unwrap();
            assert_eq!(r.is_some(), i == 13);
            got = got.or(r);
        }
        let f = got.unwrap();
        let h = process_session(&p, &m).unwrap();
        assert_eq!(f.drift_rad_s, h.drift_rad_s);
        assert_eq!(f.beta(), &h.beta_rad[..]);
        assert_eq!(f.rejected().collect::<Vec<_>>(), h.rejected);
        assert_eq!(f.quorum_ok, h.quorum_ok);
        let pr = proc_.predictor().unwrap();
        assert_eq!(*pr, Predictor::from_result(&h));
        let t = 780.0 + 600.0;
        assert!(close(
            pr.predict(t),
            h.beta_rad[13] + h.drift_rad_s * 600.0,
            1e-12
        ));
        assert_eq!(proc_.len(), 0);
        // bad pushes refused, buffer unchanged
        proc_.push(1000.0, 0.0).unwrap();
        assert!(matches!(
            proc_.push(1000.0, 0.0),
            Err(InsError::TimeNotIncreasing { .. })
        ));
        assert!(matches!(
            proc_.push(1060.0, f64::NAN),
            Err(InsError::NonFiniteMeasurement {
                field: "beta_rad",
                ..
            })
        ));
        assert_eq!(proc_.len(), 1);
    }

    #[test]
    fn kalman_converges_on_clean_line() {
        let cfg = KalmanConfig {
            meas_sigma_rad: 1e-6,
            drift_rw_rad_s_per_sqrt_s: 0.0,
            p0_beta_rad: 1e-2,
            p0_drift_rad_s: 1e-5,
            gate_sigma: None,
        };
        let mut kf = KalmanBetaDrift::new(cfg);
        for i in 0..14 {
            let t = i as f64 * 60.0;
            kf.update(t, 1e-3 + 5e-7 * t).unwrap();
        }
        let (b, v) = kf.estimate();
        assert!(close(b, 1e-3 + 5e-7 * 780.0, 1e-6), "{b}");
        assert!(close(v, 5e-7, 1e-5), "{v}");
        assert!(matches!(
            kf.update(0.0, 0.0),
            Err(InsError::TimeNotIncreasing { .. })
        ));
        // gated filter ignores a gross outlier
        let mut kg = KalmanBetaDrift::new(KalmanConfig {
            gate_sigma: Some(5.0),
            ..cfg
        });
        for i in 0..14 {
            let t = i as f64 * 60.0;
            let z = 1e-3 + 5e-7 * t + if i == 9 { 1e-3 } else { 0.0 };
            kg.update(t, z).unwrap();
        }
        assert_eq!(kg.gated_out(), 1);
    }

    #[test]
    fn comparison_table_is_produced() {
        let p = p14();
        for prob in [0.0, 0.1] {
            let c = compare(&p, 2000, prob, 42).unwrap();
            let r = c.rms;
            for x in [
                r.session.beta,
                r.session.drift,
                r.kalman.beta,
                r.kalman.drift,
            ] {
                assert!(x.is_finite() && x > 0.0);
            }
            eprintln!(
                "p = {prob}: session β {:.3e} rad, v {:.3e} rad/s; kalman β {:.3e} rad, v {:.3e} rad/s; \
                 literal-(20) β {:.3e}; outliers {}, quorum failures {}",
                r.session.beta, r.session.drift, r.kalman.beta, r.kalman.drift,
                c.session_literal_beta, c.outliers_injected, c.quorum_failures
            );
            if prob == 0.0 {
                // without outliers the Kalman filter (≈ least squares) must win
                assert!(r.kalman.drift < r.session.drift && r.kalman.beta < r.session.beta);
            } else {
                // gross failures wreck the ungated filter; the session method clips them
                assert!(r.session.drift < r.kalman.drift && r.session.beta < r.kalman.beta);
            }
        }
        // deterministic
        assert_eq!(
            compare(&p, 50, 0.1, 9).unwrap(),
            compare(&p, 50, 0.1, 9).unwrap()
        );
        assert!(matches!(
            compare(&p, 0, 0.1, 1),
            Err(InsError::BadComparison { .. })
        ));
        assert!(matches!(
            compare(&p, 10, 1.5, 1),
            Err(InsError::BadComparison { .. })
        ));
    }

    #[test]
    fn csv_errors_name_the_problem() {
        let e = read_csv("t_s,beta_rad\n0,1\n60,2\n", "a.csv").unwrap_err();
        assert_eq!(
            e,
            InsError::CsvTooFewRows {
                origin: "a.csv".into(),
                rows: 2
            }
        );
        assert!(e.to_string().contains("a.csv") && e.to_string().contains("at least 3"));
        let e = read_csv("t_s,beta_rad\n0,1\n60,NaN\n120,2\n", "a.csv").unwrap_err();
        assert!(
            matches!(
                &e,
                InsError::NonFiniteCsv {
                    line: 3,
                    column: "beta_rad",
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().starts_with("a.csv:3:"));
        let e = read_csv("t_s,beta_rad\n0,1\ninf,1\n120,2\n", "a.csv").unwrap_err();
        assert!(matches!(
            e,
            InsError::NonFiniteCsv {
                line: 3,
                column: "t_s",
                ..
            }
        ));
        let e = read_csv("time,beta\n0,1\n", "a.csv").unwrap_err();
        assert!(matches!(e, InsError::BadHeader { line: 1, .. }));
        let e = read_csv("t_s,beta_rad\n0,1\n60,x\n", "a.csv").unwrap_err();
        assert!(matches!(
            e,
            InsError::BadNumber {
                line: 3,
                column: "beta_rad",
                ..
            }
        ));
        let e = read_csv("t_s,beta_rad\n0,1\n60,1,2\n", "a.csv").unwrap_err();
        assert!(matches!(
            e,
            InsError::BadFieldCount {
                line: 3,
                found: 3,
                ..
            }
        ));
        let e = read_csv("t_s,beta_rad\n0,1\n0,1\n60,1\n", "a.csv").unwrap_err();
        assert!(matches!(e, InsError::CsvTimeNotIncreasing { line: 3, .. }));
        assert!(matches!(
            read_csv("\n# only\n", "a.csv"),
            Err(InsError::EmptyCsv { .. })
        ));
        // process_session's own checks
        assert_eq!(
            process_session(&p14(), &[(0.0, 0.0), (1.0, 0.0)]),
            Err(InsError::TooFewMeasurements { got: 2 })
        );
        assert!(matches!(
            process_session(&p14(), &[(0.0, 0.0), (1.0, f64::INFINITY), (2.0, 0.0)]),
            Err(InsError::NonFiniteMeasurement {
                index: 1,
                field: "beta_rad"
            })
        ));
    }

    #[test]
    fn passes_option_iterates() {
        // n = 14, β = 0 except β_4 = 100u (below δ, so (5) lets it through): one pass of (19)
        // clips it to β̄* + 3σ_β = 7.14u + 77.3u; each further pass clips it again (σ_β shrinks).
        let u = 1e-6;
        let mut b = vec![0.0; 14];
        b[3] = 100.0 * u;
        let m = session(&b, 60.0);
        let r1 = process_session(&p14(), &m).unwrap();
        let r3 = process_session(&SessionParams { passes: 3, ..p14() }, &m).unwrap();
        assert_eq!(r1.rejected, vec![3]);
        assert_eq!(r3.rejected, vec![3]);
        let s1 = r1.steps.beta_star_normalised[3];
        let s3 = r3.steps.beta_star_normalised[3];
        let mu: f64 = 100.0 / 14.0;
        let sig = ((13.0 * mu * mu + (100.0 - mu) * (100.0 - mu)) / 14.0).sqrt(); // 25.75
        assert!(close(s1, (mu + 3.0 * sig) * u, 1e-9), "{s1:e}");
        assert!(s3 < s1);
        assert!(r3.steps.beta_cp_normalised.abs() < r1.steps.beta_cp_normalised.abs());
        // a 6-measurement session can never flag one sample: population z ≤ (n − 1)/√n = 2.04
        let m6 = session(&[0.0, 0.0, 0.0, 12.0 * u, 0.0, 0.0], 60.0);
        assert!(process_session(
            &SessionParams {
                passes: 10,
                ..p14()
            },
            &m6
        )
        .unwrap()
        .rejected
        .is_empty());
    }
}
