//! The online path: `SessionProcessor`, fixed buffers, no allocation per measurement or session.

use super::*;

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
