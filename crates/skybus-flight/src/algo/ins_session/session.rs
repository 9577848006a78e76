//! The heap path: `process_session` with its per-step trace.

use super::*;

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
