//! The prediction mode between sessions: β(t) = β_end + v (t − t_end).

use super::*;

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
