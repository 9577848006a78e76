//! The 2-state Kalman baseline (β, drift) the paper argues against.

use super::*;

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
