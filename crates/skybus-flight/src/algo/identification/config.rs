//! The model file: flight condition, known elements, truth, prior, noise, simulation, estimation.

use super::*;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightCondition {
    pub description: String,
    pub altitude_m: f64,
    pub speed_mps: f64,
    pub mass_kg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// Measurement noise standard deviations of x1..x4 (paper Table 2).
    pub sigma: [f64; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentConfig {
    pub name: String,
    pub condition: FlightCondition,
    pub known: KnownElements,
    /// Values used by the simulator ("truth").
    pub truth: Unknowns,
    /// A-priori values that allow the first splitting.
    pub prior: Unknowns,
    pub noise: NoiseConfig,
    pub simulation: SimConfig,
    #[serde(default)]
    pub estimation: EstimationConfig,
}

impl Default for Weighting {
    fn default() -> Self {
        Weighting::Identity
    }
}

/// Parse and validate the aircraft identification config (TOML text).
pub fn parse_config(text: &str) -> Result<IdentConfig> {
    let c: IdentConfig = toml::from_str(text).map_err(|e| IdError::Config(e.to_string()))?;
    c.known.validate()?;
    c.simulation.validate()?;
    if c.noise.sigma.iter().any(|s| !s.is_finite() || *s < 0.0) {
        return Err(IdError::Config(
            "noise.sigma must be finite and >= 0".into(),
        ));
    }
    for u in [&c.truth, &c.prior] {
        if u.to_array().iter().any(|v| !v.is_finite()) {
            return Err(IdError::Config("truth/prior must be finite".into()));
        }
    }
    if c.estimation.substeps == 0
        || c.estimation.max_gauss_newton == 0
        || c.estimation.max_outer == 0
        || !(c.estimation.tolerance > 0.0)
    {
        return Err(IdError::Config(
            "estimation: substeps, max_* >= 1, tolerance > 0".into(),
        ));
    }
    eigen_groups(&c.known.matrix(&c.truth))?;
    eigen_groups(&c.known.matrix(&c.prior))?;
    Ok(c)
}

// ---------------------------------------------------------------------------------------------
// Monte Carlo and the analyze entry point
// ---------------------------------------------------------------------------------------------
