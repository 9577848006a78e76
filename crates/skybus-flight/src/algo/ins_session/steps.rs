//! The algorithm's steps (eq. 5–20) on slices, without allocation, and the core that runs them.

use super::*;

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
pub(super) fn clip_to(x: f64, reference: f64, k: f64) -> f64 {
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
pub(super) struct CoreOut {
    pub(super) quorum: QuorumOutcome,
    pub(super) jumps: usize,
    pub(super) half: HalfSessions,
    pub(super) var_v: f64,
    pub(super) sigma_v: f64,
    pub(super) drift: f64,
    pub(super) beta_cp: f64,
    pub(super) var_beta: f64,
    pub(super) sigma_beta: f64,
    pub(super) beta_cp_norm: f64,
    /// measurement indices normalised in steps 1 and 3
    pub(super) mask: u64,
    /// pair indices (pair i = (i−1, i), 1-based in the measurement index) normalised in (13)
    pub(super) pair_mask: u64,
}

/// Optional snapshots of the intermediate arrays (heap path only).
#[derive(Default)]
pub(super) struct Snap {
    pub(super) after_quorum: Vec<f64>,
    pub(super) after_jumps: Vec<f64>,
    pub(super) pair_drifts: Vec<f64>,
    pub(super) beta_star: Vec<f64>,
}

/// Runs the whole session on `t`, `beta` (working copy, normalised in place), scratch `v`
/// (≥ n − 1) and `bstar` (≥ n). No allocation unless `snap` is `Some`.
pub(super) fn run_core(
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
    let (var_v, sigma_v, drift) = step_drift(p.passes, v, half.drift_rad_s, &mut pair_mask);
    // step 3
    let bstar = &mut bstar[..n];
    step_reduce(t, beta, drift, bstar);
    if let Some(s) = snap {
        s.beta_star = bstar.to_vec();
    }
    let (beta_cp0, var_beta0, sigma_beta0, beta_cp_norm) =
        step_reduced_mean(p.passes, bstar, &mut mask);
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

/// Step 2's drift: variance (10) and σ_v (11) of the pair drifts `v` about the half-session
/// drift `center`, their 3σ test and normalisation (12)–(13) (marking `pair_mask`), repeated
/// about the refined drift up to `passes` times; returns the last variance, σ_v and drift (14).
fn step_drift(passes: usize, v: &mut [f64], center: f64, pair_mask: &mut u64) -> (f64, f64, f64) {
    let mut center = center;
    let mut var_v = variance_about(v, center);
    let mut sigma_v = var_v.sqrt();
    let mut drift = center;
    for pass in 0..passes {
        if pass > 0 {
            center = drift;
            var_v = variance_about(v, center);
            sigma_v = var_v.sqrt();
        }
        let changed = normalise_3sigma(v, center, sigma_v, pair_mask, 1);
        drift = mean(v); // (14)
        if changed == 0 {
            break;
        }
    }
    (var_v, sigma_v, drift)
}

/// Step 3's estimate over the reduced `bstar`: its mean (16), variance and σ_β (17) before
/// normalisation, and its mean after the 3σ test and normalisation (18)–(19) (marking `mask`),
/// repeated up to `passes` times.
fn step_reduced_mean(passes: usize, bstar: &mut [f64], mask: &mut u64) -> (f64, f64, f64, f64) {
    let mut beta_cp = mean(bstar); // (16)
    let mut var_beta = variance_about(bstar, beta_cp); // (17)
    let mut sigma_beta = var_beta.sqrt();
    let (beta_cp0, var_beta0, sigma_beta0) = (beta_cp, var_beta, sigma_beta);
    for pass in 0..passes {
        if pass > 0 {
            beta_cp = mean(bstar);
            var_beta = variance_about(bstar, beta_cp);
            sigma_beta = var_beta.sqrt();
        }
        if normalise_3sigma(bstar, beta_cp, sigma_beta, mask, 0) == 0 {
            break;
        }
    }
    let beta_cp_norm = mean(bstar);
    let _ = (var_beta, sigma_beta);
    (beta_cp0, var_beta0, sigma_beta0, beta_cp_norm)
}

pub(super) fn check_measurements(m: &[(f64, f64)]) -> Result<(), InsError> {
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

pub(super) fn mask_indices(mask: u64, n: usize) -> Vec<usize> {
    (0..n.min(64))
        .filter(|&i| mask & (1u64 << i) != 0)
        .collect()
}
