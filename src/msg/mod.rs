//! Message types: `#[repr(C)]`, `Copy`, [`ZeroCopySend`] payloads that all start with one [`Header`].
//!
//! Every payload has an explicit, versioned `#[type_name]` so that two processes built from
//! different crates still agree on the type (iceoryx2 compares type names, and the default name is
//! the Rust path). Bump the version suffix whenever a field changes.
//!
//! Every payload implements [`Message::validate`]: the bus calls it on every received sample, and
//! before sending, so that a NaN or an out-of-range value is rejected and counted, never flown.

use core::fmt;
use iceoryx2::prelude::ZeroCopySend;

/// Validity bits of [`Header::flags`].
pub mod flags {
    /// The payload is a normal, valid output of its producer.
    pub const VALID: u32 = 1 << 0;
    /// The producer's inputs were stale; this is its last safe output held.
    pub const HOLD: u32 = 1 << 1;
    /// An initial value published before the first release (e.g. a plant's initial state).
    pub const INITIAL: u32 = 1 << 2;
    /// All bits a producer may set; anything else makes the header insane.
    pub const KNOWN: u32 = VALID | HOLD | INITIAL;
}

/// The header every payload starts with.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, ZeroCopySend)]
#[type_name("skybus.Header.v1")]
pub struct Header {
    /// Per-publisher sequence number, starting at 0 (gaps = drops; a reset = publisher restart).
    pub seq: u64,
    /// Logical time (ns since the deployment epoch) from which this sample is valid: the
    /// producer's release time plus its logical execution time (LET = deadline).
    pub logical_ns: u64,
    /// CLOCK_MONOTONIC time of the oldest sensor sample this value derives from.
    pub origin_ns: u64,
    /// CLOCK_MONOTONIC time at which the sample was sent.
    pub publish_ns: u64,
    /// Validity bits, see [`flags`].
    pub flags: u32,
    /// Explicit padding so the layout has no implicit holes.
    pub reserved: u32,
}

/// Why a sample was rejected.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reject {
    /// A field is NaN or infinite.
    NonFinite { field: &'static str },
    /// A field is finite but outside its physical range.
    OutOfRange {
        field: &'static str,
        value: f64,
        limit: f64,
    },
    /// The header's flags have unknown bits or lack [`flags::VALID`].
    BadFlags { flags: u32 },
    /// The sample claims to derive from a sensor reading after it was sent.
    OriginAfterPublish { origin_ns: u64, publish_ns: u64 },
    /// The logical time went backwards on this topic (duplicate or replayed sample).
    LogicalTimeBackwards { previous_ns: u64, logical_ns: u64 },
    /// A domain-specific consistency rule was violated.
    Inconsistent { what: &'static str },
}

impl fmt::Display for Reject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reject::NonFinite { field } => write!(f, "field `{field}` is not finite"),
            Reject::OutOfRange {
                field,
                value,
                limit,
            } => {
                write!(f, "field `{field}` = {value} is outside ±{limit}")
            }
            Reject::BadFlags { flags } => write!(f, "header flags {flags:#x} are not valid"),
            Reject::OriginAfterPublish {
                origin_ns,
                publish_ns,
            } => {
                write!(f, "origin {origin_ns} ns is after publish {publish_ns} ns")
            }
            Reject::LogicalTimeBackwards {
                previous_ns,
                logical_ns,
            } => {
                write!(
                    f,
                    "logical time {logical_ns} ns is not after {previous_ns} ns"
                )
            }
            Reject::Inconsistent { what } => write!(f, "inconsistent: {what}"),
        }
    }
}

/// Checks that `value` is finite and |value| ≤ `limit`.
#[inline]
pub fn check_range(field: &'static str, value: f64, limit: f64) -> Result<(), Reject> {
    if !value.is_finite() {
        return Err(Reject::NonFinite { field });
    }
    if value.abs() > limit {
        return Err(Reject::OutOfRange {
            field,
            value,
            limit,
        });
    }
    Ok(())
}

/// A payload that can travel on the bus.
pub trait Message: Copy + Default + fmt::Debug + ZeroCopySend + Send + 'static {
    /// Short kind name used in deployments to type-check topic wiring.
    const KIND: MsgKind;
    fn header(&self) -> &Header;
    fn header_mut(&mut self) -> &mut Header;
    /// Physical validity of the payload fields (the header is checked by the bus).
    fn validate_payload(&self) -> Result<(), Reject>;
    /// Writes the payload fields (not the header) as CSV cells, in [`Message::CSV_FIELDS`] order.
    /// f64 is printed in Rust's shortest round-trip form, so equal text means equal bits.
    fn write_csv(&self, out: &mut String);
    const CSV_FIELDS: &'static [&'static str];

    /// Header sanity plus payload validity.
    fn validate(&self) -> Result<(), Reject> {
        let h = self.header();
        if h.flags & !flags::KNOWN != 0 || h.flags & flags::VALID == 0 {
            return Err(Reject::BadFlags { flags: h.flags });
        }
        if h.origin_ns > h.publish_ns {
            return Err(Reject::OriginAfterPublish {
                origin_ns: h.origin_ns,
                publish_ns: h.publish_ns,
            });
        }
        self.validate_payload()
    }
}

/// The message kinds a deployment can wire; used to type-check topics before anything starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MsgKind {
    AircraftState,
    GyroSample,
    FilteredRate,
    SurfaceCommand,
    AutopilotGains,
    StabilityVerdict,
    ShipState,
    DatalinkMessage,
    DeckPrediction,
    SunEstimate,
    InsCorrection,
    IdentificationEstimate,
}

impl fmt::Display for MsgKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            MsgKind::AircraftState => "aircraft-state",
            MsgKind::GyroSample => "gyro-sample",
            MsgKind::FilteredRate => "filtered-rate",
            MsgKind::SurfaceCommand => "surface-command",
            MsgKind::AutopilotGains => "autopilot-gains",
            MsgKind::StabilityVerdict => "stability-verdict",
            MsgKind::ShipState => "ship-state",
            MsgKind::DatalinkMessage => "datalink-message",
            MsgKind::DeckPrediction => "deck-prediction",
            MsgKind::SunEstimate => "sun-estimate",
            MsgKind::InsCorrection => "ins-correction",
            MsgKind::IdentificationEstimate => "identification-estimate",
        };
        f.write_str(s)
    }
}

/// Physical limits used by validation. A heavy transport never rolls at 10 rad/s; a MEMS gyro
/// saturates near 300 °/s; a sample outside these is a fault, not flight data.
pub mod limits {
    pub const ANGLE_RAD: f64 = core::f64::consts::PI;
    pub const SIDESLIP_RAD: f64 = 0.6;
    pub const BODY_RATE_RAD_S: f64 = 6.0;
    pub const SURFACE_RAD: f64 = 0.7;
}

macro_rules! csv_cells {
    ($out:expr, $($v:expr),*) => {{
        use core::fmt::Write as _;
        $( let _ = write!($out, ",{}", $v); )*
    }};
}

/// True lateral state of the aircraft, published by the plant (the simulator's truth).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.AircraftState.v1")]
pub struct AircraftState {
    pub header: Header,
    /// Bank angle γ, rad (right wing down positive).
    pub bank_rad: f64,
    /// Body roll rate ω_x, rad/s.
    pub roll_rate_rad_s: f64,
    /// Body yaw rate ω_y, rad/s.
    pub yaw_rate_rad_s: f64,
    /// Sideslip β, rad.
    pub sideslip_rad: f64,
    /// Aileron deflection actually applied, rad.
    pub aileron_rad: f64,
    /// Rudder deflection actually applied, rad.
    pub rudder_rad: f64,
    /// Simulated time of this state, s (the plant's own fixed-step clock).
    pub sim_time_s: f64,
}

impl Message for AircraftState {
    const KIND: MsgKind = MsgKind::AircraftState;
    const CSV_FIELDS: &'static [&'static str] = &[
        "bank_rad",
        "roll_rate_rad_s",
        "yaw_rate_rad_s",
        "sideslip_rad",
        "aileron_rad",
        "rudder_rad",
        "sim_time_s",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("bank_rad", self.bank_rad, limits::ANGLE_RAD)?;
        check_range(
            "roll_rate_rad_s",
            self.roll_rate_rad_s,
            limits::BODY_RATE_RAD_S,
        )?;
        check_range(
            "yaw_rate_rad_s",
            self.yaw_rate_rad_s,
            limits::BODY_RATE_RAD_S,
        )?;
        check_range("sideslip_rad", self.sideslip_rad, limits::SIDESLIP_RAD)?;
        check_range("aileron_rad", self.aileron_rad, limits::SURFACE_RAD)?;
        check_range("rudder_rad", self.rudder_rad, limits::SURFACE_RAD)?;
        check_range("sim_time_s", self.sim_time_s, 1.0e7)?;
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(
            out,
            self.bank_rad,
            self.roll_rate_rad_s,
            self.yaw_rate_rad_s,
            self.sideslip_rad,
            self.aileron_rad,
            self.rudder_rad,
            self.sim_time_s
        );
    }
}

/// One rate-gyro measurement (roll and yaw axes), as the MEMS sensor reports it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.GyroSample.v1")]
pub struct GyroSample {
    pub header: Header,
    pub roll_rate_rad_s: f64,
    pub yaw_rate_rad_s: f64,
}

impl Message for GyroSample {
    const KIND: MsgKind = MsgKind::GyroSample;
    const CSV_FIELDS: &'static [&'static str] = &["roll_rate_rad_s", "yaw_rate_rad_s"];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range(
            "roll_rate_rad_s",
            self.roll_rate_rad_s,
            limits::BODY_RATE_RAD_S,
        )?;
        check_range(
            "yaw_rate_rad_s",
            self.yaw_rate_rad_s,
            limits::BODY_RATE_RAD_S,
        )
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(out, self.roll_rate_rad_s, self.yaw_rate_rad_s);
    }
}

/// Filtered body rates, the gyro filter's output.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.FilteredRate.v1")]
pub struct FilteredRate {
    pub header: Header,
    pub roll_rate_rad_s: f64,
    pub yaw_rate_rad_s: f64,
}

impl Message for FilteredRate {
    const KIND: MsgKind = MsgKind::FilteredRate;
    const CSV_FIELDS: &'static [&'static str] = &["roll_rate_rad_s", "yaw_rate_rad_s"];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range(
            "roll_rate_rad_s",
            self.roll_rate_rad_s,
            limits::BODY_RATE_RAD_S,
        )?;
        check_range(
            "yaw_rate_rad_s",
            self.yaw_rate_rad_s,
            limits::BODY_RATE_RAD_S,
        )
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(out, self.roll_rate_rad_s, self.yaw_rate_rad_s);
    }
}

/// Control-surface command from the autopilot to the actuators (the plant).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.SurfaceCommand.v1")]
pub struct SurfaceCommand {
    pub header: Header,
    /// Commanded aileron deflection, rad.
    pub aileron_rad: f64,
    /// Commanded rudder deflection, rad.
    pub rudder_rad: f64,
    /// The bank angle the autopilot is flying to, rad (for scoring and display).
    pub bank_cmd_rad: f64,
}

impl Message for SurfaceCommand {
    const KIND: MsgKind = MsgKind::SurfaceCommand;
    const CSV_FIELDS: &'static [&'static str] = &["aileron_rad", "rudder_rad", "bank_cmd_rad"];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("aileron_rad", self.aileron_rad, limits::SURFACE_RAD)?;
        check_range("rudder_rad", self.rudder_rad, limits::SURFACE_RAD)?;
        check_range("bank_cmd_rad", self.bank_cmd_rad, limits::ANGLE_RAD)
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(out, self.aileron_rad, self.rudder_rad, self.bank_cmd_rad);
    }
}

/// The autopilot's design point and the gains it is flying, for the stability monitor.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.AutopilotGains.v1")]
pub struct AutopilotGains {
    pub header: Header,
    /// Flight condition the gains were designed for.
    pub speed_m_s: f64,
    pub pitch_rad: f64,
    /// Desired dynamics (roll paper eq. 27, 41).
    pub t_gamma_s: f64,
    pub xi_gamma: f64,
    pub t_integral_s: f64,
    pub t_beta_s: f64,
    pub xi_beta: f64,
    pub t_beta_integral_s: f64,
    /// 0 = rudder loop off; 1 = none, 2 = turn-rate, 3 = full decoupling.
    pub sideslip_mode: u32,
    pub reserved: u32,
    /// Roll law (29, 34–36): rate, error, bank and integral gains actually flown.
    pub k_omega_x: f64,
    pub k_error: f64,
    pub k_bank: f64,
    pub k_integral: f64,
    /// Sideslip law (42): yaw damper, sideslip and sideslip-integral gains actually flown.
    pub mu_omega_y: f64,
    pub eta_beta: f64,
    pub eta_beta_int: f64,
}

impl Message for AutopilotGains {
    const KIND: MsgKind = MsgKind::AutopilotGains;
    const CSV_FIELDS: &'static [&'static str] = &[
        "speed_m_s",
        "pitch_rad",
        "t_gamma_s",
        "xi_gamma",
        "t_integral_s",
        "t_beta_s",
        "xi_beta",
        "t_beta_integral_s",
        "sideslip_mode",
        "k_omega_x",
        "k_error",
        "k_bank",
        "k_integral",
        "mu_omega_y",
        "eta_beta",
        "eta_beta_int",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("speed_m_s", self.speed_m_s, 400.0)?;
        if self.speed_m_s <= 0.0 {
            return Err(Reject::Inconsistent {
                what: "speed must be positive",
            });
        }
        check_range("pitch_rad", self.pitch_rad, 1.0)?;
        for (f, v) in [
            ("t_gamma_s", self.t_gamma_s),
            ("xi_gamma", self.xi_gamma),
            ("t_integral_s", self.t_integral_s),
            ("t_beta_s", self.t_beta_s),
            ("xi_beta", self.xi_beta),
            ("t_beta_integral_s", self.t_beta_integral_s),
        ] {
            check_range(f, v, 1.0e3)?;
            if v <= 0.0 {
                return Err(Reject::Inconsistent {
                    what: "desired dynamics must be positive",
                });
            }
        }
        if self.sideslip_mode > 3 {
            return Err(Reject::Inconsistent {
                what: "unknown sideslip mode",
            });
        }
        for (f, v) in [
            ("k_omega_x", self.k_omega_x),
            ("k_error", self.k_error),
            ("k_bank", self.k_bank),
            ("k_integral", self.k_integral),
            ("mu_omega_y", self.mu_omega_y),
            ("eta_beta", self.eta_beta),
            ("eta_beta_int", self.eta_beta_int),
        ] {
            check_range(f, v, 1.0e4)?;
        }
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(
            out,
            self.speed_m_s,
            self.pitch_rad,
            self.t_gamma_s,
            self.xi_gamma,
            self.t_integral_s,
            self.t_beta_s,
            self.xi_beta,
            self.t_beta_integral_s,
            self.sideslip_mode,
            self.k_omega_x,
            self.k_error,
            self.k_bank,
            self.k_integral,
            self.mu_omega_y,
            self.eta_beta,
            self.eta_beta_int
        );
    }
}

/// The stability monitor's verdict on the autopilot's closed loop.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.StabilityVerdict.v1")]
pub struct StabilityVerdict {
    pub header: Header,
    /// 1 = Hurwitz-stable and inside the stability domain's bounds for its leading coefficients.
    pub stable: u32,
    /// Order of the characteristic polynomial (6 with the rudder loop, 5 without… see monitor).
    pub order: u32,
    /// −max Re(root), 1/s (positive = stable).
    pub margin: f64,
    /// Characteristic polynomial, highest power first (leading 1), padded with 0.
    pub coefficients: [f64; 7],
    pub roots_re: [f64; 6],
    pub roots_im: [f64; 6],
    /// Largest ratio of a coefficient to the stability domain's maximum for it (< 1 inside).
    pub domain_ratio: f64,
}

impl Message for StabilityVerdict {
    const KIND: MsgKind = MsgKind::StabilityVerdict;
    const CSV_FIELDS: &'static [&'static str] = &["stable", "order", "margin", "domain_ratio"];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        if self.stable > 1 || self.order as usize > 6 {
            return Err(Reject::Inconsistent {
                what: "stable must be 0/1 and order ≤ 6",
            });
        }
        check_range("margin", self.margin, 1.0e6)?;
        check_range("domain_ratio", self.domain_ratio, 1.0e12)?;
        for v in self
            .coefficients
            .iter()
            .chain(&self.roots_re)
            .chain(&self.roots_im)
        {
            check_range("coefficients/roots", *v, 1.0e12)?;
        }
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(out, self.stable, self.order, self.margin, self.domain_ratio);
    }
}

/// Limits of the ship domain: a carrier operates within a few hundred km of its datum.
pub mod ship_limits {
    pub const POSITION_M: f64 = 1.0e6;
    pub const SPEED_M_S: f64 = 40.0;
    pub const ACCEL_M_S2: f64 = 5.0;
    pub const TURN_RATE_RAD_S: f64 = 0.2;
    pub const HEAVE_M: f64 = 20.0;
    pub const TIME_S: f64 = 1.0e7;
}

/// The ship's true motion (the simulator's truth, used for scoring).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.ShipState.v1")]
pub struct ShipState {
    pub header: Header,
    /// Simulated time of this state, s.
    pub t_s: f64,
    /// Touchdown point, local level frame (x north, y east), m.
    pub x_m: f64,
    pub y_m: f64,
    pub speed_m_s: f64,
    pub course_rad: f64,
    pub turn_rate_rad_s: f64,
    pub accel_m_s2: f64,
    /// Deck vertical displacement, m (up positive).
    pub heave_m: f64,
}

impl Message for ShipState {
    const KIND: MsgKind = MsgKind::ShipState;
    const CSV_FIELDS: &'static [&'static str] = &[
        "t_s",
        "x_m",
        "y_m",
        "speed_m_s",
        "course_rad",
        "turn_rate_rad_s",
        "accel_m_s2",
        "heave_m",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        use ship_limits::*;
        check_range("t_s", self.t_s, TIME_S)?;
        check_range("x_m", self.x_m, POSITION_M)?;
        check_range("y_m", self.y_m, POSITION_M)?;
        check_range("speed_m_s", self.speed_m_s, SPEED_M_S)?;
        check_range("course_rad", self.course_rad, 1.0e4)?;
        check_range("turn_rate_rad_s", self.turn_rate_rad_s, TURN_RATE_RAD_S)?;
        check_range("accel_m_s2", self.accel_m_s2, ACCEL_M_S2)?;
        check_range("heave_m", self.heave_m, HEAVE_M)
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(
            out,
            self.t_s,
            self.x_m,
            self.y_m,
            self.speed_m_s,
            self.course_rad,
            self.turn_rate_rad_s,
            self.accel_m_s2,
            self.heave_m
        );
    }
}

/// One datalink update as the aircraft receives it (RSBN or MLS auxiliary data), quantised.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.DatalinkMessage.v1")]
pub struct DatalinkMessage {
    pub header: Header,
    /// Time the ship's state was measured, s (the message arrives a transport delay later).
    pub measured_t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub speed_m_s: f64,
    pub course_rad: f64,
    pub heave_m: f64,
    /// Transmitted maneuver data, valid when `has_maneuver` = 1.
    pub accel_m_s2: f64,
    pub turn_rate_rad_s: f64,
    pub has_maneuver: u32,
    pub reserved: u32,
}

impl Message for DatalinkMessage {
    const KIND: MsgKind = MsgKind::DatalinkMessage;
    const CSV_FIELDS: &'static [&'static str] = &[
        "measured_t_s",
        "x_m",
        "y_m",
        "speed_m_s",
        "course_rad",
        "heave_m",
        "accel_m_s2",
        "turn_rate_rad_s",
        "has_maneuver",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        use ship_limits::*;
        check_range("measured_t_s", self.measured_t_s, TIME_S)?;
        check_range("x_m", self.x_m, POSITION_M)?;
        check_range("y_m", self.y_m, POSITION_M)?;
        check_range("speed_m_s", self.speed_m_s, SPEED_M_S)?;
        check_range("course_rad", self.course_rad, 1.0e4)?;
        check_range("heave_m", self.heave_m, HEAVE_M)?;
        check_range("accel_m_s2", self.accel_m_s2, ACCEL_M_S2)?;
        check_range("turn_rate_rad_s", self.turn_rate_rad_s, TURN_RATE_RAD_S)?;
        if self.has_maneuver > 1 {
            return Err(Reject::Inconsistent {
                what: "has_maneuver must be 0 or 1",
            });
        }
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(
            out,
            self.measured_t_s,
            self.x_m,
            self.y_m,
            self.speed_m_s,
            self.course_rad,
            self.heave_m,
            self.accel_m_s2,
            self.turn_rate_rad_s,
            self.has_maneuver
        );
    }
}

/// Where the deck's touchdown point is predicted to be now, by both predictors.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.DeckPrediction.v1")]
pub struct DeckPrediction {
    pub header: Header,
    /// The time the prediction is for, s (the predictor's release time).
    pub t_s: f64,
    /// The paper's constant-course-and-speed extrapolation (eq. 1–2).
    pub cv_x_m: f64,
    pub cv_y_m: f64,
    pub cv_sigma_m: f64,
    /// skybus's maneuver-aware extrapolation (eq. 3–6, delay-compensated).
    pub ma_x_m: f64,
    pub ma_y_m: f64,
    pub ma_sigma_m: f64,
    pub heave_m: f64,
    /// Age of the last good update, s.
    pub update_age_s: f64,
    /// 1 = no update for 3 channel periods.
    pub link_stale: u32,
    /// Updates rejected by the predictors so far.
    pub rejected_updates: u32,
}

impl Message for DeckPrediction {
    const KIND: MsgKind = MsgKind::DeckPrediction;
    const CSV_FIELDS: &'static [&'static str] = &[
        "t_s",
        "cv_x_m",
        "cv_y_m",
        "cv_sigma_m",
        "ma_x_m",
        "ma_y_m",
        "ma_sigma_m",
        "heave_m",
        "update_age_s",
        "link_stale",
        "rejected_updates",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        use ship_limits::*;
        check_range("t_s", self.t_s, TIME_S)?;
        for (f, v) in [
            ("cv_x_m", self.cv_x_m),
            ("cv_y_m", self.cv_y_m),
            ("ma_x_m", self.ma_x_m),
            ("ma_y_m", self.ma_y_m),
        ] {
            check_range(f, v, POSITION_M * 2.0)?;
        }
        for (f, v) in [
            ("cv_sigma_m", self.cv_sigma_m),
            ("ma_sigma_m", self.ma_sigma_m),
        ] {
            check_range(f, v, POSITION_M * 2.0)?;
        }
        check_range("heave_m", self.heave_m, HEAVE_M)?;
        check_range("update_age_s", self.update_age_s, TIME_S)?;
        if self.link_stale > 1 {
            return Err(Reject::Inconsistent {
                what: "link_stale must be 0 or 1",
            });
        }
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(
            out,
            self.t_s,
            self.cv_x_m,
            self.cv_y_m,
            self.cv_sigma_m,
            self.ma_x_m,
            self.ma_y_m,
            self.ma_sigma_m,
            self.heave_m,
            self.update_age_s,
            self.link_stale,
            self.rejected_updates
        );
    }
}

/// The sun sensor's least-squares direction (sun-sensor paper eq. 1–2) and what it used.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.SunEstimate.v1")]
pub struct SunEstimate {
    pub header: Header,
    /// Estimated unit sun direction, body axes.
    pub direction: [f64; 3],
    /// Covariance of the estimate (eq. 2), row-major 3×3.
    pub covariance: [f64; 9],
    /// Detectors used / excluded (dark or isolated) / isolated by the residual test, bit i = detector i+1.
    pub used_mask: u64,
    pub excluded_mask: u64,
    pub isolated_mask: u64,
    pub residual_rms: f64,
    /// 1 = the residuals are consistent with the noise after isolation.
    pub consistent: u32,
    pub reserved: u32,
    /// The simulated true direction (the sensor is simulated in the same task), for scoring.
    pub true_direction: [f64; 3],
}

impl Message for SunEstimate {
    const KIND: MsgKind = MsgKind::SunEstimate;
    const CSV_FIELDS: &'static [&'static str] = &[
        "dx",
        "dy",
        "dz",
        "used_mask",
        "excluded_mask",
        "isolated_mask",
        "residual_rms",
        "consistent",
        "tx",
        "ty",
        "tz",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        for v in self.direction.iter().chain(&self.true_direction) {
            check_range("direction", *v, 1.0 + 1e-6)?;
        }
        for v in &self.covariance {
            check_range("covariance", *v, 1.0)?;
        }
        check_range("residual_rms", self.residual_rms, 10.0)?;
        if self.consistent > 1 {
            return Err(Reject::Inconsistent {
                what: "consistent must be 0 or 1",
            });
        }
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        let d = self.direction;
        let t = self.true_direction;
        csv_cells!(
            out,
            d[0],
            d[1],
            d[2],
            self.used_mask,
            self.excluded_mask,
            self.isolated_mask,
            self.residual_rms,
            self.consistent,
            t[0],
            t[1],
            t[2]
        );
    }
}

/// The INS corrector's output (INS paper): the corrected error angle β and drift of the last
/// session, carried forward in prediction mode.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.InsCorrection.v1")]
pub struct InsCorrection {
    pub header: Header,
    /// Scenario time of this output (corrections one per `dt_s`, time-scaled), s.
    pub t_s: f64,
    /// The astro correction measured at this release, rad.
    pub measured_beta_rad: f64,
    /// β now: the last session's corrected estimate (eq. 20) carried forward with its drift.
    pub beta_rad: f64,
    pub drift_rad_s: f64,
    /// 0 = first session still collecting (no estimate), 1 = a session just completed, 2 = predicting.
    pub mode: u32,
    /// Sessions completed so far.
    pub sessions: u32,
    /// Measurements normalised in the last session (bit i = measurement i).
    pub rejected_mask: u64,
    /// The simulated true β (the astro sensor is simulated in the same task), for scoring.
    pub true_beta_rad: f64,
}

impl Message for InsCorrection {
    const KIND: MsgKind = MsgKind::InsCorrection;
    const CSV_FIELDS: &'static [&'static str] = &[
        "t_s",
        "measured_beta_rad",
        "beta_rad",
        "drift_rad_s",
        "mode",
        "sessions",
        "rejected_mask",
        "true_beta_rad",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("t_s", self.t_s, 1.0e9)?;
        check_range("measured_beta_rad", self.measured_beta_rad, 1.0)?;
        check_range("beta_rad", self.beta_rad, 1.0)?;
        check_range("drift_rad_s", self.drift_rad_s, 1.0e-2)?;
        check_range("true_beta_rad", self.true_beta_rad, 1.0)?;
        if self.mode > 2 {
            return Err(Reject::Inconsistent {
                what: "mode must be 0, 1 or 2",
            });
        }
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(
            out,
            self.t_s,
            self.measured_beta_rad,
            self.beta_rad,
            self.drift_rad_s,
            self.mode,
            self.sessions,
            self.rejected_mask,
            self.true_beta_rad
        );
    }
}

/// The identifier's estimate of the four poorly known longitudinal elements (identification
/// paper), with standard deviations and the transforming matrices it chose.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("skybus.IdentificationEstimate.v1")]
pub struct IdentificationEstimate {
    pub header: Header,
    /// u24, u31, u33, u34.
    pub estimate: [f64; 4],
    pub std: [f64; 4],
    /// The simulated record's true values (when `has_truth` = 1).
    pub truth: [f64; 4],
    pub has_truth: u32,
    /// Column pairs (1-based) of K1 and K2: the least-trace splitting.
    pub k1_columns: [u32; 2],
    pub k2_columns: [u32; 2],
    pub reserved: u32,
}

impl Message for IdentificationEstimate {
    const KIND: MsgKind = MsgKind::IdentificationEstimate;
    const CSV_FIELDS: &'static [&'static str] = &[
        "u24",
        "u31",
        "u33",
        "u34",
        "std_u24",
        "std_u31",
        "std_u33",
        "std_u34",
        "has_truth",
    ];
    fn header(&self) -> &Header {
        &self.header
    }
    fn header_mut(&mut self) -> &mut Header {
        &mut self.header
    }
    fn validate_payload(&self) -> Result<(), Reject> {
        for v in self.estimate.iter().chain(&self.std).chain(&self.truth) {
            check_range("estimate/std/truth", *v, 1.0e6)?;
        }
        if self.has_truth > 1
            || self
                .k1_columns
                .iter()
                .chain(&self.k2_columns)
                .any(|&c| c == 0 || c > 4)
        {
            return Err(Reject::Inconsistent {
                what: "has_truth 0/1 and column numbers 1..4",
            });
        }
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        let (e, s) = (self.estimate, self.std);
        csv_cells!(
            out,
            e[0],
            e[1],
            e[2],
            e[3],
            s[0],
            s[1],
            s[2],
            s[3],
            self.has_truth
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn valid<T: Message>(mut m: T) -> T {
        m.header_mut().flags = flags::VALID;
        m
    }

    #[test]
    fn nan_inf_and_range_are_rejected() {
        let mut g = valid(GyroSample::default());
        assert!(g.validate().is_ok());
        g.roll_rate_rad_s = f64::NAN;
        assert_eq!(
            g.validate(),
            Err(Reject::NonFinite {
                field: "roll_rate_rad_s"
            })
        );
        g.roll_rate_rad_s = f64::INFINITY;
        assert!(matches!(g.validate(), Err(Reject::NonFinite { .. })));
        g.roll_rate_rad_s = f64::NEG_INFINITY;
        assert!(matches!(g.validate(), Err(Reject::NonFinite { .. })));
        g.roll_rate_rad_s = 100.0;
        assert!(matches!(g.validate(), Err(Reject::OutOfRange { .. })));
    }

    #[test]
    fn header_sanity() {
        let mut s = SurfaceCommand::default();
        assert!(
            matches!(s.validate(), Err(Reject::BadFlags { .. })),
            "flags 0 lacks VALID"
        );
        s.header.flags = flags::VALID | 0x80;
        assert!(matches!(s.validate(), Err(Reject::BadFlags { .. })));
        s.header.flags = flags::VALID;
        s.header.origin_ns = 10;
        s.header.publish_ns = 5;
        assert!(matches!(
            s.validate(),
            Err(Reject::OriginAfterPublish { .. })
        ));
    }

    #[test]
    fn layouts_have_no_holes() {
        assert_eq!(core::mem::size_of::<Header>(), 40);
        assert_eq!(core::mem::size_of::<GyroSample>(), 56);
        assert_eq!(core::mem::size_of::<AircraftState>(), 40 + 7 * 8);
    }

    #[test]
    fn csv_round_trips_bits() {
        let mut g = valid(GyroSample::default());
        g.roll_rate_rad_s = 0.1 + 0.2;
        let mut s = String::new();
        g.write_csv(&mut s);
        let v: f64 = s
            .trim_start_matches(',')
            .split(',')
            .next()
            .unwrap()
            .parse()
            .unwrap();
        assert_eq!(v.to_bits(), g.roll_rate_rad_s.to_bits());
    }
}
