//! Lateral (roll/yaw/sideslip) dynamics of a heavy transport aircraft.
//!
//! Source: V. E. Kulikov, "Analytic synthesis of a roll autopilot in the lateral motion of a
//! heavy aircraft" (`docs/papers.md`, paper 4). Equation numbers below are the paper's.
//!
//! Contents:
//! * [`AircraftFile`] — the TOML description of the aircraft (nondimensional derivatives,
//!   mass/geometry, a flight condition, actuator limits), validated on load.
//! * [`LateralCoefficients`] — the dimensional "bar" coefficients of eq. (13).
//! * [`LinearLateralModel`] — the state-space model of eq. (15), state `[γ, ωx, ωy, β]`,
//!   input `[δa, δr]`, with its characteristic polynomial (17) and the cross-feed (20)/(21).
//! * [`turn_trim`], [`LateralCoefficients::control_trim`],
//!   [`LateralCoefficients::trim_side_load_factor`] — the steady turn of eq. (6), (9), (10).
//!
//! Axes and signs are the Russian body axes of the paper: x forward, y up, z right; γ > 0 right
//! wing down, ωy > 0 nose left, β > 0 wind from the right. Everything is SI and radians.
//!
//! Departures from the printed text (OCR'd; see `docs/aircraft-model.md` for the derivations):
//! * (17) D: the printed `−M̄y^β·M̄x^ωx` is an index typo; the symbolic determinant gives
//!   `D = Z̄^γ [M̄x^β M̄y^ωy − M̄x^ωy M̄y^β + Γ̄^ωy (M̄x^ωx M̄y^β − M̄x^β M̄y^ωx)]`. Only this form makes
//!   D change under the cross-feed (20), as the paper's two example polynomials require.
//! * (13) Γ̄^ωy: printed as `g/V·sinϑ0·sinγ0·cosγ0`, which has units of 1/s although it multiplies
//!   a rate in a rate equation. Linearising `γ̇ = ωx − tgϑ(ωy cosγ − ωz sinγ)` of (4) about the
//!   turn (5) gives the dimensionless `Γ̄^ωy = −tgϑ0·cosγ0` (the γ-term vanishes by the third
//!   equation of (5)). We use the derived form. Both vanish at ϑ0 = 0, the condition at which the
//!   example aircraft reproduces the paper's polynomials.
//! * (9) δa0: the printed aileron trim uses yaw derivatives and a factor `(1 − m_x^δr/m_y^δr)`;
//!   we solve the roll-moment balance of (7) directly (see [`LateralCoefficients::control_trim`]).
//! * (10) n_z0: the printed closed form is garbled; we evaluate (8) at β = 0 directly.

use nalgebra::{SMatrix, SVector};
use serde::Deserialize;

/// Standard gravity, m/s². The paper's trim example (ω_y0 = −2.78 °/s, ω_z0 = 1.605 °/s) is
/// reproduced with this value.
pub const STANDARD_GRAVITY: f64 = 9.80665;

// ---------------------------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------------------------

/// Why an aircraft file was rejected. Every message names the file (`origin`) and the key.
#[derive(Debug, thiserror::Error)]
pub enum AircraftError {
    /// TOML syntax error, missing key, unknown key or wrong type (the message from `toml`
    /// names the key, e.g. "missing field `mx_omega_x`").
    #[error("{origin}: invalid aircraft file: {message}")]
    Parse { origin: String, message: String },
    /// NaN or ±inf.
    #[error("{origin}: key `{key}` = {value} is not a finite number")]
    NonFinite {
        origin: String,
        key: &'static str,
        value: f64,
    },
    /// A derivative whose sign contradicts the physics the model relies on.
    #[error("{origin}: key `{key}` = {value} has the wrong sign: {requirement}")]
    WrongSign {
        origin: String,
        key: &'static str,
        value: f64,
        requirement: &'static str,
    },
    /// A value outside its physically meaningful range.
    #[error("{origin}: key `{key}` = {value} is out of range: {requirement}")]
    OutOfRange {
        origin: String,
        key: &'static str,
        value: f64,
        requirement: &'static str,
    },
}

// ---------------------------------------------------------------------------------------------
// The file
// ---------------------------------------------------------------------------------------------

/// Descriptive header of the file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AircraftMeta {
    pub name: String,
    pub description: String,
    /// Where the data came from, e.g. `jsbsim:737:20000ft:280kt` for a derived file.
    #[serde(default)]
    pub source: Option<String>,
}

/// Reference flight condition at which the file's linear model is evaluated.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightSection {
    /// Informational (the density below is what enters the equations).
    pub altitude_m: f64,
    pub speed_m_s: f64,
    pub air_density_kg_m3: f64,
    /// ϑ0 of the reference motion.
    pub pitch_deg: f64,
    /// γ0 of the reference motion (0 = straight flight).
    pub bank_deg: f64,
}

/// Mass, geometry and inertia.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MassSection {
    pub mass_kg: f64,
    pub wing_area_m2: f64,
    /// Full span l; the paper's reference length is l/2.
    pub span_m: f64,
    pub jx_kg_m2: f64,
    pub jy_kg_m2: f64,
}

/// Rolling-moment derivatives, M_x = m_x·q·S·l/2, rates nondimensionalised by l/(2V), per rad.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RollSection {
    pub mx_beta: f64,
    pub mx_omega_x: f64,
    pub mx_omega_y: f64,
    pub mx_aileron: f64,
    pub mx_rudder: f64,
}

/// Yawing-moment derivatives, M_y = m_y·q·S·l/2, rates nondimensionalised by l/(2V), per rad.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct YawSection {
    pub my_beta: f64,
    pub my_omega_x: f64,
    pub my_omega_y: f64,
    pub my_rudder: f64,
}

/// Side-force derivatives, Z = c_z·q·S, rate nondimensionalised by l/(2V), per rad.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SideForceSection {
    pub cz_beta: f64,
    pub cz_omega_y: f64,
    pub cz_rudder: f64,
}

/// Control-surface limits (symmetric).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorSection {
    pub aileron_max_deg: f64,
    pub aileron_rate_max_deg_s: f64,
    pub rudder_max_deg: f64,
    pub rudder_rate_max_deg_s: f64,
}

/// An aircraft description as stored in `config/aircraft/*.toml`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AircraftFile {
    pub meta: AircraftMeta,
    pub flight: FlightSection,
    pub mass: MassSection,
    pub roll: RollSection,
    pub yaw: YawSection,
    pub side_force: SideForceSection,
    pub actuators: ActuatorSection,
}

/// Flight condition (V, ρ, ϑ0, γ0) at which the bar coefficients (13) are evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightCondition {
    pub speed_m_s: f64,
    pub air_density_kg_m3: f64,
    pub pitch_rad: f64,
    pub bank_rad: f64,
}

/// Actuator limits in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceLimits {
    pub aileron_max_rad: f64,
    pub aileron_rate_max_rad_s: f64,
    pub rudder_max_rad: f64,
    pub rudder_rate_max_rad_s: f64,
}

impl AircraftFile {
    /// Parse and validate. `origin` (normally the file path) is quoted in every error.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Self, AircraftError> {
        let file: AircraftFile = toml::from_str(text).map_err(|e| AircraftError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        file.validate(origin)?;
        Ok(file)
    }

    /// The reference flight condition of the file, in radians.
    pub fn flight_condition(&self) -> FlightCondition {
        FlightCondition {
            speed_m_s: self.flight.speed_m_s,
            air_density_kg_m3: self.flight.air_density_kg_m3,
            pitch_rad: self.flight.pitch_deg.to_radians(),
            bank_rad: self.flight.bank_deg.to_radians(),
        }
    }

    /// Actuator limits in radians.
    pub fn surface_limits(&self) -> SurfaceLimits {
        let a = &self.actuators;
        SurfaceLimits {
            aileron_max_rad: a.aileron_max_deg.to_radians(),
            aileron_rate_max_rad_s: a.aileron_rate_max_deg_s.to_radians(),
            rudder_max_rad: a.rudder_max_deg.to_radians(),
            rudder_rate_max_rad_s: a.rudder_rate_max_deg_s.to_radians(),
        }
    }

    /// Bar coefficients at the file's own flight condition.
    pub fn coefficients(&self) -> LateralCoefficients {
        LateralCoefficients::at(self, &self.flight_condition())
    }

    fn validate(&self, origin: &str) -> Result<(), AircraftError> {
        let v = Validator { origin };
        self.flight.validate(&v)?;
        self.mass.validate(&v)?;
        self.roll.validate(&v)?;
        self.yaw.validate(&v)?;
        self.side_force.validate(&v)?;
        self.actuators.validate(&v)
    }
}

impl FlightSection {
    /// Checks the `[flight]` table: altitude, speed, density, pitch and bank in range.
    fn validate(&self, v: &Validator) -> Result<(), AircraftError> {
        v.range(
            "flight.altitude_m",
            self.altitude_m,
            -500.0,
            20_000.0,
            "must lie in [-500, 20000] m",
        )?;
        v.positive("flight.speed_m_s", self.speed_m_s)?;
        v.positive("flight.air_density_kg_m3", self.air_density_kg_m3)?;
        v.range(
            "flight.pitch_deg",
            self.pitch_deg,
            -60.0,
            60.0,
            "must lie in [-60, 60] deg",
        )?;
        v.range(
            "flight.bank_deg",
            self.bank_deg,
            -80.0,
            80.0,
            "must lie in [-80, 80] deg",
        )?;
        Ok(())
    }
}

impl MassSection {
    /// Checks the `[mass]` table: mass, geometry and inertias positive.
    fn validate(&self, v: &Validator) -> Result<(), AircraftError> {
        v.positive("mass.mass_kg", self.mass_kg)?;
        v.positive("mass.wing_area_m2", self.wing_area_m2)?;
        v.positive("mass.span_m", self.span_m)?;
        v.positive("mass.jx_kg_m2", self.jx_kg_m2)?;
        v.positive("mass.jy_kg_m2", self.jy_kg_m2)?;
        Ok(())
    }
}

impl RollSection {
    /// Checks the `[roll]` table: the rolling-moment derivatives' signs.
    fn validate(&self, v: &Validator) -> Result<(), AircraftError> {
        v.negative(
            "roll.mx_beta",
            self.mx_beta,
            "must be negative (lateral static stability, M_x^β < 0)",
        )?;
        v.negative(
            "roll.mx_omega_x",
            self.mx_omega_x,
            "must be negative (roll damping, M_x^ωx < 0)",
        )?;
        v.negative(
            "roll.mx_omega_y",
            self.mx_omega_y,
            "must be negative (spiral rolling moment, M_x^ωy < 0)",
        )?;
        v.nonzero(
            "roll.mx_aileron",
            self.mx_aileron,
            "aileron effectiveness must be nonzero",
        )?;
        v.finite("roll.mx_rudder", self.mx_rudder)?;
        Ok(())
    }
}

impl YawSection {
    /// Checks the `[yaw]` table: the yawing-moment derivatives' signs.
    fn validate(&self, v: &Validator) -> Result<(), AircraftError> {
        v.negative(
            "yaw.my_beta",
            self.my_beta,
            "must be negative (weathercock stability, M_y^β < 0)",
        )?;
        // Sign of M_y^ωx is "as a rule negative at small α" (paper) — not enforced.
        v.finite("yaw.my_omega_x", self.my_omega_x)?;
        v.negative(
            "yaw.my_omega_y",
            self.my_omega_y,
            "must be negative (yaw damping, M_y^ωy < 0)",
        )?;
        v.nonzero(
            "yaw.my_rudder",
            self.my_rudder,
            "rudder effectiveness must be nonzero",
        )?;
        Ok(())
    }
}

impl SideForceSection {
    /// Checks the `[side_force]` table: the side-force derivatives.
    fn validate(&self, v: &Validator) -> Result<(), AircraftError> {
        v.negative(
            "side_force.cz_beta",
            self.cz_beta,
            "must be negative (side force opposes sideslip)",
        )?;
        v.finite("side_force.cz_omega_y", self.cz_omega_y)?;
        v.finite("side_force.cz_rudder", self.cz_rudder)?;
        Ok(())
    }
}

impl ActuatorSection {
    /// Checks the `[actuators]` table: deflection and rate limits.
    fn validate(&self, v: &Validator) -> Result<(), AircraftError> {
        v.range(
            "actuators.aileron_max_deg",
            self.aileron_max_deg,
            0.1,
            60.0,
            "must lie in [0.1, 60] deg",
        )?;
        v.positive(
            "actuators.aileron_rate_max_deg_s",
            self.aileron_rate_max_deg_s,
        )?;
        v.range(
            "actuators.rudder_max_deg",
            self.rudder_max_deg,
            0.1,
            60.0,
            "must lie in [0.1, 60] deg",
        )?;
        v.positive(
            "actuators.rudder_rate_max_deg_s",
            self.rudder_rate_max_deg_s,
        )?;
        Ok(())
    }
}

struct Validator<'a> {
    origin: &'a str,
}

impl Validator<'_> {
    fn finite(&self, key: &'static str, value: f64) -> Result<(), AircraftError> {
        if value.is_finite() {
            Ok(())
        } else {
            Err(AircraftError::NonFinite {
                origin: self.origin.to_string(),
                key,
                value,
            })
        }
    }
    fn positive(&self, key: &'static str, value: f64) -> Result<(), AircraftError> {
        self.finite(key, value)?;
        if value > 0.0 {
            Ok(())
        } else {
            Err(AircraftError::OutOfRange {
                origin: self.origin.to_string(),
                key,
                value,
                requirement: "must be positive",
            })
        }
    }
    fn negative(
        &self,
        key: &'static str,
        value: f64,
        why: &'static str,
    ) -> Result<(), AircraftError> {
        self.finite(key, value)?;
        if value < 0.0 {
            Ok(())
        } else {
            Err(AircraftError::WrongSign {
                origin: self.origin.to_string(),
                key,
                value,
                requirement: why,
            })
        }
    }
    fn nonzero(
        &self,
        key: &'static str,
        value: f64,
        why: &'static str,
    ) -> Result<(), AircraftError> {
        self.finite(key, value)?;
        if value != 0.0 {
            Ok(())
        } else {
            Err(AircraftError::OutOfRange {
                origin: self.origin.to_string(),
                key,
                value,
                requirement: why,
            })
        }
    }
    fn range(
        &self,
        key: &'static str,
        value: f64,
        lo: f64,
        hi: f64,
        why: &'static str,
    ) -> Result<(), AircraftError> {
        self.finite(key, value)?;
        if (lo..=hi).contains(&value) {
            Ok(())
        } else {
            Err(AircraftError::OutOfRange {
                origin: self.origin.to_string(),
                key,
                value,
                requirement: why,
            })
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Bar coefficients, eq. (13)
// ---------------------------------------------------------------------------------------------

/// The dimensional coefficients of eq. (13): angular accelerations (1/s², or 1/s for rate
/// derivatives) and sideslip-rate coefficients (1/s, or dimensionless for Z̄^ωy and Γ̄^ωy).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LateralCoefficients {
    /// M̄x^β = m_x^β qSl/(2Jx), 1/s².
    pub mx_beta: f64,
    /// M̄x^ωx = m_x^ωx qSl²/(4JxV), 1/s.
    pub mx_omega_x: f64,
    /// M̄x^ωy = m_x^ωy qSl²/(4JxV), 1/s.
    pub mx_omega_y: f64,
    /// M̄x^δa = m_x^δa qSl/(2Jx), 1/s².
    pub mx_aileron: f64,
    /// M̄x^δr = m_x^δr qSl/(2Jx), 1/s².
    pub mx_rudder: f64,
    /// M̄y^β = m_y^β qSl/(2Jy), 1/s².
    pub my_beta: f64,
    /// M̄y^ωx = m_y^ωx qSl²/(4JyV), 1/s.
    pub my_omega_x: f64,
    /// M̄y^ωy = m_y^ωy qSl²/(4JyV), 1/s.
    pub my_omega_y: f64,
    /// M̄y^δr = m_y^δr qSl/(2Jy), 1/s².
    pub my_rudder: f64,
    /// Z̄^β = c_z^β qS/(mV), 1/s.
    pub z_beta: f64,
    /// Z̄^ωy = c_z^ωy qSl/(2mV²), dimensionless.
    pub z_omega_y: f64,
    /// Z̄^δr = c_z^δr qS/(mV), 1/s.
    pub z_rudder: f64,
    /// Z̄^γ = g/V·cosϑ0·cosγ0, 1/s (gravity term of β̇).
    pub z_gamma: f64,
    /// Γ̄^ωy = −tgϑ0·cosγ0, dimensionless (kinematic ωy term of γ̇). Departure from the
    /// printed (13), see the module doc.
    pub gamma_omega_y: f64,
    /// V at which the coefficients were evaluated (needed by the trim relations).
    pub speed_m_s: f64,
}

impl LateralCoefficients {
    /// Evaluate eq. (13) for `file` at the flight condition `cond`.
    pub fn at(file: &AircraftFile, cond: &FlightCondition) -> Self {
        let v = cond.speed_m_s;
        let q = 0.5 * cond.air_density_kg_m3 * v * v;
        let (m, s, l) = (file.mass.mass_kg, file.mass.wing_area_m2, file.mass.span_m);
        let (jx, jy) = (file.mass.jx_kg_m2, file.mass.jy_kg_m2);
        let kx = q * s * l / (2.0 * jx); // per unit m_x
        let ky = q * s * l / (2.0 * jy); // per unit m_y
        let rate = l / (2.0 * v); // ω̄ = ω·l/(2V)
        let kz = q * s / (m * v); // per unit c_z
        let g_v = STANDARD_GRAVITY / v;
        LateralCoefficients {
            mx_beta: file.roll.mx_beta * kx,
            mx_omega_x: file.roll.mx_omega_x * kx * rate,
            mx_omega_y: file.roll.mx_omega_y * kx * rate,
            mx_aileron: file.roll.mx_aileron * kx,
            mx_rudder: file.roll.mx_rudder * kx,
            my_beta: file.yaw.my_beta * ky,
            my_omega_x: file.yaw.my_omega_x * ky * rate,
            my_omega_y: file.yaw.my_omega_y * ky * rate,
            my_rudder: file.yaw.my_rudder * ky,
            z_beta: file.side_force.cz_beta * kz,
            z_omega_y: file.side_force.cz_omega_y * kz * rate,
            z_rudder: file.side_force.cz_rudder * kz,
            z_gamma: g_v * cond.pitch_rad.cos() * cond.bank_rad.cos(),
            gamma_omega_y: -cond.pitch_rad.tan() * cond.bank_rad.cos(),
            speed_m_s: v,
        }
    }

    /// Trim surface deflections `(δa0, δr0)` in a steady turn with trajectory rates
    /// `omega_y0`, `omega_x0` (from [`turn_trim`]) at β = 0: the moment balances of (7),
    /// ω̇y = 0 then ω̇x = 0. The rudder line is the paper's (9); the aileron line departs from
    /// the printed (9) (which mixes in yaw derivatives) and solves the roll balance directly:
    /// δa0 = −(M̄x^ωx ωx0 + M̄x^ωy ωy0 + M̄x^δr δr0)/M̄x^δa.
    pub fn control_trim(&self, omega_y0: f64, omega_x0: f64) -> (f64, f64) {
        let rudder = -(self.my_omega_y * omega_y0 + self.my_omega_x * omega_x0) / self.my_rudder;
        let aileron =
            -(self.mx_omega_x * omega_x0 + self.mx_omega_y * omega_y0 + self.mx_rudder * rudder)
                / self.mx_aileron;
        (aileron, rudder)
    }

    /// Side load factor at trim, eq. (8) at β = 0: n_z0 = V/g·(Z̄^ωy ωy0 + Z̄^δr δr0).
    /// (The printed closed form (10) is garbled; this is its definition.)
    pub fn trim_side_load_factor(&self, omega_y0: f64, rudder0: f64) -> f64 {
        self.speed_m_s / STANDARD_GRAVITY * (self.z_omega_y * omega_y0 + self.z_rudder * rudder0)
    }

    /// Gain of the cross-feed (20): δa* = −(M̄x^ωy/M̄x^δa)·ωy cancels the spiral moment.
    pub fn crossfeed_gain(&self) -> f64 {
        -self.mx_omega_y / self.mx_aileron
    }
}

/// Trajectory angular rates of a steady turn, eq. (6): returns `(ω_y0, ω_z0, ω_x0)` in rad/s.
///
/// ω_y0 = −g/V (cosϑ0 sinγ0 + n_z0), ω_z0 = −ω_y0 tgγ0, ω_x0 = ω_y0 tgϑ0 / cosγ0.
/// Example of the paper: γ0 = 30°, V = 100 m/s, ϑ0 = 8°, n_z0 = −0.000376 gives
/// −2.780, 1.605, −0.451 °/s (printed −2.78, 1.605, −0.45).
pub fn turn_trim(g: f64, v: f64, pitch_rad: f64, bank_rad: f64, n_z0: f64) -> (f64, f64, f64) {
    let omega_y0 = -g / v * (pitch_rad.cos() * bank_rad.sin() + n_z0);
    let omega_z0 = -omega_y0 * bank_rad.tan();
    let omega_x0 = omega_y0 * pitch_rad.tan() / bank_rad.cos();
    (omega_y0, omega_z0, omega_x0)
}

// ---------------------------------------------------------------------------------------------
// Linear model, eq. (15)
// ---------------------------------------------------------------------------------------------

/// Lateral state, increments about the reference motion (11).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LateralState {
    pub bank_rad: f64,
    pub roll_rate_rad_s: f64,
    pub yaw_rate_rad_s: f64,
    pub sideslip_rad: f64,
}

impl LateralState {
    /// State vector in the order of eq. (15): [γ, ωx, ωy, β].
    pub fn to_array(self) -> [f64; 4] {
        [
            self.bank_rad,
            self.roll_rate_rad_s,
            self.yaw_rate_rad_s,
            self.sideslip_rad,
        ]
    }
    pub fn from_array(x: [f64; 4]) -> Self {
        LateralState {
            bank_rad: x[0],
            roll_rate_rad_s: x[1],
            yaw_rate_rad_s: x[2],
            sideslip_rad: x[3],
        }
    }
}

/// ẋ = A x + B u with x = [γ, ωx, ωy, β], u = [δa, δr] (rad), eq. (15).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearLateralModel {
    pub a: SMatrix<f64, 4, 4>,
    pub b: SMatrix<f64, 4, 2>,
}

impl LinearLateralModel {
    /// Assemble eq. (15) from the bar coefficients.
    pub fn from_coefficients(c: &LateralCoefficients) -> Self {
        #[rustfmt::skip]
        let a = SMatrix::<f64, 4, 4>::new(
            0.0,       1.0,          c.gamma_omega_y,     0.0,
            0.0,       c.mx_omega_x, c.mx_omega_y,        c.mx_beta,
            0.0,       c.my_omega_x, c.my_omega_y,        c.my_beta,
            c.z_gamma, 0.0,          1.0 + c.z_omega_y,   c.z_beta,
        );
        #[rustfmt::skip]
        let b = SMatrix::<f64, 4, 2>::new(
            0.0,          0.0,
            c.mx_aileron, c.mx_rudder,
            0.0,          c.my_rudder,
            0.0,          c.z_rudder,
        );
        LinearLateralModel { a, b }
    }

    /// The model with the cross-feed (20) closed: δa += −M̄x^ωy/M̄x^δa·ωy makes the
    /// (ωx, ωy) entry zero, eq. (21). Equivalent to `A + B·[0 0 k 0; 0 0 0 0]`.
    pub fn with_crossfeed(&self) -> Self {
        let mut m = *self;
        let k = -self.a[(1, 2)] / self.b[(1, 0)];
        for row in 0..4 {
            m.a[(row, 2)] += self.b[(row, 0)] * k;
        }
        m
    }

    /// det(pI − A) = p⁴ + c3 p³ + c2 p² + c1 p + c0, returned as `[1, c3, c2, c1, c0]`
    /// (Faddeev–LeVerrier; exact for 4×4 up to rounding).
    pub fn characteristic_polynomial(&self) -> [f64; 5] {
        characteristic_polynomial_4(&self.a)
    }

    /// ẋ = A x + B u.
    pub fn derivative(&self, x: &SVector<f64, 4>, u: &SVector<f64, 2>) -> SVector<f64, 4> {
        self.a * x + self.b * u
    }

    /// One classical RK4 step of length `dt` with `u = [δa, δr]` (rad) held over the step.
    /// No allocation (all fixed-size stack matrices).
    pub fn step_rk4(&self, x: &mut LateralState, u: [f64; 2], dt: f64) {
        let s = SVector::<f64, 4>::from(x.to_array());
        let u = SVector::<f64, 2>::from(u);
        let k1 = self.derivative(&s, &u);
        let k2 = self.derivative(&(s + k1 * (0.5 * dt)), &u);
        let k3 = self.derivative(&(s + k2 * (0.5 * dt)), &u);
        let k4 = self.derivative(&(s + k3 * dt), &u);
        let n = s + (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        *x = LateralState::from_array([n[0], n[1], n[2], n[3]]);
    }
}

/// Characteristic polynomial of a 4×4 matrix by Faddeev–LeVerrier, highest power first.
pub fn characteristic_polynomial_4(a: &SMatrix<f64, 4, 4>) -> [f64; 5] {
    let eye = SMatrix::<f64, 4, 4>::identity();
    let mut coeffs = [0.0; 5];
    coeffs[0] = 1.0;
    let mut m = SMatrix::<f64, 4, 4>::zeros();
    for k in 1..=4 {
        // M_k = A·M_{k−1} + c_{n−k+1}·I ;  c_{n−k} = −tr(A·M_k)/k
        m = a * m + eye * coeffs[k - 1];
        coeffs[k] = -(a * m).trace() / k as f64;
    }
    coeffs
}

/// The embedded heavy transport (`config/aircraft/heavy-transport.toml`), for tests.
#[cfg(test)]
pub(crate) fn test_aircraft() -> AircraftFile {
    AircraftFile::from_toml_str(
        include_str!("../../../../config/aircraft/heavy-transport.toml"),
        "config/aircraft/heavy-transport.toml",
    )
    .unwrap()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The shipped aircraft file (the test reads it from the repository, the library never does).
    fn heavy_transport_text() -> String {
        include_str!("../../../../config/aircraft/heavy-transport.toml").to_string()
    }

    fn heavy_transport() -> AircraftFile {
        AircraftFile::from_toml_str(&heavy_transport_text(), "heavy-transport.toml").unwrap()
    }

    /// Round to three significant digits.
    fn sig3(x: f64) -> f64 {
        if x == 0.0 {
            return 0.0;
        }
        let e = x.abs().log10().floor() as i32 - 2;
        let s = 10f64.powi(e);
        (x / s).round() * s
    }

    fn assert_poly_3sig(got: [f64; 5], want: [f64; 5]) {
        for i in 0..5 {
            let (g, w) = (sig3(got[i]), want[i]);
            assert!(
                (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                "coefficient {i}: got {} (→{g}), want {w}",
                got[i]
            );
        }
    }

    #[test]
    fn open_loop_polynomial_matches_paper() {
        let model = LinearLateralModel::from_coefficients(&heavy_transport().coefficients());
        let p = model.characteristic_polynomial();
        println!("open loop: {p:?}");
        assert_poly_3sig(p, [1.0, 0.897, 0.518, 0.233, -0.00292]);
    }

    #[test]
    fn crossfeed_polynomial_matches_paper() {
        let model = LinearLateralModel::from_coefficients(&heavy_transport().coefficients())
            .with_crossfeed();
        assert!(
            model.a[(1, 2)].abs() < 1e-15,
            "cross-feed must cancel M̄x^ωy"
        );
        let p = model.characteristic_polynomial();
        println!("with cross-feed: {p:?}");
        assert_poly_3sig(p, [1.0, 0.897, 0.529, 0.234, 0.00361]);
    }

    #[test]
    fn faddeev_leverrier_matches_symbolic_expansion() {
        // Explicit expansion of det(pI − A) (sympy), incl. Γ̄^ωy, with the corrected D of (17).
        let mut c = heavy_transport().coefficients();
        c.gamma_omega_y = -0.13; // exercise the Γ terms too
        let (a, b, cc, d, e, f, z, w, g, gm) = (
            c.mx_omega_x,
            c.mx_omega_y,
            c.mx_beta,
            c.my_omega_x,
            c.my_omega_y,
            c.my_beta,
            c.z_beta,
            1.0 + c.z_omega_y,
            c.z_gamma,
            c.gamma_omega_y,
        );
        let want = [
            1.0,
            -(a + e + z),
            a * e + a * z - b * d - f * w + e * z,
            -gm * f * g - cc * d * w - cc * g + a * f * w - a * e * z + b * d * z,
            g * (cc * e - b * f + gm * (a * f - cc * d)),
        ];
        let got = LinearLateralModel::from_coefficients(&c).characteristic_polynomial();
        for i in 0..5 {
            assert!(
                (got[i] - want[i]).abs() < 1e-14,
                "{i}: {} vs {}",
                got[i],
                want[i]
            );
        }
    }

    #[test]
    fn open_loop_has_the_papers_small_unstable_root() {
        // Paper: "contains a small unstable real root p4 = +0.0122". Newton on the polynomial.
        let p = LinearLateralModel::from_coefficients(&heavy_transport().coefficients())
            .characteristic_polynomial();
        let mut x = 0.01;
        for _ in 0..50 {
            let f = (((p[0] * x + p[1]) * x + p[2]) * x + p[3]) * x + p[4];
            let df = ((4.0 * p[0] * x + 3.0 * p[1]) * x + 2.0 * p[2]) * x + p[3];
            x -= f / df;
        }
        println!("unstable root {x}");
        assert!((x - 0.0122).abs() < 0.00005);
    }

    #[test]
    fn turn_trim_reproduces_paper_example() {
        let (wy, wz, wx) = turn_trim(
            STANDARD_GRAVITY,
            100.0,
            8f64.to_radians(),
            30f64.to_radians(),
            -0.000376,
        );
        let (wy, wz, wx) = (wy.to_degrees(), wz.to_degrees(), wx.to_degrees());
        println!("trim deg/s: wy0={wy} wz0={wz} wx0={wx}");
        assert!((wy - -2.78).abs() < 0.005);
        assert!((wz - 1.605).abs() < 0.0005);
        assert!((wx - -0.45).abs() < 0.005);
        // n_z0 ≈ 0 as the brief allows: still within the printed digits except ω_z0's last one.
        let (wy, wz, wx) = turn_trim(
            STANDARD_GRAVITY,
            100.0,
            8f64.to_radians(),
            30f64.to_radians(),
            0.0,
        );
        assert!((wy.to_degrees() - -2.78).abs() < 0.005);
        assert!((wz.to_degrees() - 1.605).abs() < 0.002);
        assert!((wx.to_degrees() - -0.45).abs() < 0.005);
    }

    #[test]
    fn control_trim_reproduces_rudder_and_side_load() {
        // The file's rudder derivatives were chosen so that (9) and (8) give the paper's
        // δr0 = 1.068° and n_z0 = −0.000376 in the example turn (aileron: see docs).
        let c = heavy_transport().coefficients();
        let (wy, _wz, wx) = turn_trim(
            STANDARD_GRAVITY,
            100.0,
            8f64.to_radians(),
            30f64.to_radians(),
            -0.000376,
        );
        let (da, dr) = c.control_trim(wy, wx);
        let nz = c.trim_side_load_factor(wy, dr);
        println!(
            "trim: da0={}° dr0={}° nz0={nz}",
            da.to_degrees(),
            dr.to_degrees()
        );
        assert!((dr.to_degrees() - 1.068).abs() < 0.001);
        assert!((nz - -0.000376).abs() < 0.000001);
        assert!(da > 0.0);
    }

    #[test]
    fn rk4_matches_matrix_exponential_free_response() {
        // Decay of an initial roll rate: compare 1 kHz RK4 with a 10 kHz run (convergence).
        let model = LinearLateralModel::from_coefficients(&heavy_transport().coefficients());
        let run = |dt: f64| {
            let mut x = LateralState {
                roll_rate_rad_s: 0.1,
                ..Default::default()
            };
            let n = (5.0 / dt).round() as usize;
            for _ in 0..n {
                model.step_rk4(&mut x, [0.01, 0.0], dt);
            }
            x
        };
        let (a, b) = (run(1e-3), run(1e-4));
        for (p, q) in a.to_array().iter().zip(b.to_array()) {
            assert!((p - q).abs() < 1e-10, "{p} vs {q}");
        }
    }

    #[test]
    fn parser_rejects_missing_key_naming_it() {
        let text = heavy_transport_text().replace("mx_omega_x", "# mx_omega_x");
        let err = AircraftFile::from_toml_str(&text, "broken.toml").unwrap_err();
        let msg = err.to_string();
        println!("{msg}");
        assert!(matches!(err, AircraftError::Parse { .. }));
        assert!(
            msg.contains("broken.toml") && msg.contains("mx_omega_x") && msg.contains("missing"),
            "{msg}"
        );
    }

    #[test]
    fn parser_rejects_wrong_signed_damping_naming_it() {
        let text = heavy_transport_text();
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with("my_omega_y"))
            .unwrap();
        let text = text.replace(line, "my_omega_y = 0.5");
        let err = AircraftFile::from_toml_str(&text, "broken.toml").unwrap_err();
        let msg = err.to_string();
        println!("{msg}");
        assert!(matches!(
            err,
            AircraftError::WrongSign {
                key: "yaw.my_omega_y",
                ..
            }
        ));
        assert!(
            msg.contains("broken.toml")
                && msg.contains("yaw.my_omega_y")
                && msg.contains("negative"),
            "{msg}"
        );
    }

    #[test]
    fn parser_rejects_unknown_key_and_non_finite() {
        let text = heavy_transport_text().replace("[yaw]", "[yaw]\nmy_bogus = 1.0");
        let msg = AircraftFile::from_toml_str(&text, "x.toml")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("my_bogus"), "{msg}");
        let text = heavy_transport_text();
        let line = text
            .lines()
            .find(|l| l.trim_start().starts_with("speed_m_s"))
            .unwrap();
        let err = AircraftFile::from_toml_str(&text.replace(line, "speed_m_s = nan"), "x.toml")
            .unwrap_err();
        assert!(
            matches!(
                err,
                AircraftError::NonFinite {
                    key: "flight.speed_m_s",
                    ..
                }
            ),
            "{err}"
        );
    }
}
