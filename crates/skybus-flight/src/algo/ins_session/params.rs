//! The session's parameters (threshold, passes, Earth radius) and their checks.

use super::*;

pub(super) fn default_earth_radius() -> f64 {
    EARTH_RADIUS_KM
}
pub(super) fn default_passes() -> usize {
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
