//! The flight bundle's message types: the sixteen payloads its services exchange, their physical
//! limits, and [`MsgKind`], the list a deployment's type names are checked against.
//!
//! Each is declared with [`message!`](skybus::message), like any user's message: the core
//! (`skybus::msg`) knows none of them.

use core::fmt;
use skybus::message;
use skybus::msg::{Message, MessageLayout, Reject};

/// The message kinds a deployment can wire; used to type-check topics before anything starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum MsgKind {
    AircraftState,
    GyroSample,
    FilteredRate,
    SurfaceCommand,
    BankCommand,
    AutopilotGains,
    StabilityVerdict,
    ShipState,
    DatalinkMessage,
    DeckPrediction,
    SunEstimate,
    InsCorrection,
    IdentificationEstimate,
    SunDetectorSignals,
    AstroCorrection,
    LongitudinalFrame,
}

impl fmt::Display for MsgKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            MsgKind::AircraftState => "aircraft-state",
            MsgKind::GyroSample => "gyro-sample",
            MsgKind::FilteredRate => "filtered-rate",
            MsgKind::SurfaceCommand => "surface-command",
            MsgKind::BankCommand => "bank-command",
            MsgKind::AutopilotGains => "autopilot-gains",
            MsgKind::StabilityVerdict => "stability-verdict",
            MsgKind::ShipState => "ship-state",
            MsgKind::DatalinkMessage => "datalink-message",
            MsgKind::DeckPrediction => "deck-prediction",
            MsgKind::SunEstimate => "sun-estimate",
            MsgKind::InsCorrection => "ins-correction",
            MsgKind::IdentificationEstimate => "identification-estimate",
            MsgKind::SunDetectorSignals => "sun-detector-signals",
            MsgKind::AstroCorrection => "astro-correction",
            MsgKind::LongitudinalFrame => "longitudinal-frame",
        };
        f.write_str(s)
    }
}

impl MsgKind {
    pub const ALL: [MsgKind; 16] = [
        MsgKind::AircraftState,
        MsgKind::GyroSample,
        MsgKind::FilteredRate,
        MsgKind::SurfaceCommand,
        MsgKind::BankCommand,
        MsgKind::AutopilotGains,
        MsgKind::StabilityVerdict,
        MsgKind::ShipState,
        MsgKind::DatalinkMessage,
        MsgKind::DeckPrediction,
        MsgKind::SunEstimate,
        MsgKind::InsCorrection,
        MsgKind::IdentificationEstimate,
        MsgKind::SunDetectorSignals,
        MsgKind::AstroCorrection,
        MsgKind::LongitudinalFrame,
    ];

    /// The built-in message of this iceoryx2 type name, if it is one.
    pub fn from_type_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.layout().type_name == name)
    }

    /// The layout of the message type this kind names.
    pub fn layout(self) -> MessageLayout {
        match self {
            MsgKind::AircraftState => AircraftState::layout(),
            MsgKind::GyroSample => GyroSample::layout(),
            MsgKind::FilteredRate => FilteredRate::layout(),
            MsgKind::SurfaceCommand => SurfaceCommand::layout(),
            MsgKind::BankCommand => BankCommand::layout(),
            MsgKind::AutopilotGains => AutopilotGains::layout(),
            MsgKind::StabilityVerdict => StabilityVerdict::layout(),
            MsgKind::ShipState => ShipState::layout(),
            MsgKind::DatalinkMessage => DatalinkMessage::layout(),
            MsgKind::DeckPrediction => DeckPrediction::layout(),
            MsgKind::SunEstimate => SunEstimate::layout(),
            MsgKind::InsCorrection => InsCorrection::layout(),
            MsgKind::IdentificationEstimate => IdentificationEstimate::layout(),
            MsgKind::SunDetectorSignals => SunDetectorSignals::layout(),
            MsgKind::AstroCorrection => AstroCorrection::layout(),
            MsgKind::LongitudinalFrame => LongitudinalFrame::layout(),
        }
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

message! {
    #[type_name("skybus.AircraftState.v1")]
    /// True lateral state of the aircraft, published by the plant (the simulator's truth).
    pub struct AircraftState {
        /// Bank angle γ, rad (right wing down positive).
        pub bank_rad: f64 = limits::ANGLE_RAD,
        /// Body roll rate ω_x, rad/s.
        pub roll_rate_rad_s: f64 = limits::BODY_RATE_RAD_S,
        /// Body yaw rate ω_y, rad/s.
        pub yaw_rate_rad_s: f64 = limits::BODY_RATE_RAD_S,
        /// Sideslip β, rad.
        pub sideslip_rad: f64 = limits::SIDESLIP_RAD,
        /// Aileron deflection actually applied, rad.
        pub aileron_rad: f64 = limits::SURFACE_RAD,
        /// Rudder deflection actually applied, rad.
        pub rudder_rad: f64 = limits::SURFACE_RAD,
        /// Simulated time of this state, s (the plant's own fixed-step clock).
        pub sim_time_s: f64 = 1.0e7,
    }
}

message! {
    #[type_name("skybus.GyroSample.v1")]
    /// One rate-gyro measurement (roll and yaw axes), as the MEMS sensor reports it.
    pub struct GyroSample {
        pub roll_rate_rad_s: f64 = limits::BODY_RATE_RAD_S,
        pub yaw_rate_rad_s: f64 = limits::BODY_RATE_RAD_S,
    }
}

message! {
    #[type_name("skybus.FilteredRate.v1")]
    /// Filtered body rates, the gyro filter's output.
    pub struct FilteredRate {
        pub roll_rate_rad_s: f64 = limits::BODY_RATE_RAD_S,
        pub yaw_rate_rad_s: f64 = limits::BODY_RATE_RAD_S,
    }
}

message! {
    #[type_name("skybus.SurfaceCommand.v1")]
    /// Control-surface command from the autopilot to the actuators (the plant).
    pub struct SurfaceCommand {
        /// Commanded aileron deflection, rad.
        pub aileron_rad: f64 = limits::SURFACE_RAD,
        /// Commanded rudder deflection, rad.
        pub rudder_rad: f64 = limits::SURFACE_RAD,
        /// The bank angle the autopilot is flying to, rad (for scoring and display).
        pub bank_cmd_rad: f64 = limits::ANGLE_RAD,
    }
}

message! {
    #[type_name("skybus.BankCommand.v1")]
    /// A bank-angle command for the roll autopilot, e.g. from an operator console outside
    /// skybus. Within ±60°: a heavy transport's autopilot does not bank further.
    pub struct BankCommand {
        /// Commanded bank angle γ, rad (right wing down positive).
        pub bank_rad: f64 = 60.0f64.to_radians(),
    }
}

message! {
    #[type_name("skybus.AutopilotGains.v1")]
    /// The autopilot's design point and the gains it is flying, for the stability monitor.
    pub struct AutopilotGains {
        /// Flight condition the gains were designed for.
        pub speed_m_s: f64 = 400.0,
        pub pitch_rad: f64 = 1.0,
        /// Desired dynamics (roll paper eq. 27, 41).
        pub t_gamma_s: f64 = 1.0e3,
        pub xi_gamma: f64 = 1.0e3,
        pub t_integral_s: f64 = 1.0e3,
        pub t_beta_s: f64 = 1.0e3,
        pub xi_beta: f64 = 1.0e3,
        pub t_beta_integral_s: f64 = 1.0e3,
        /// 0 = rudder loop off; 1 = none, 2 = turn-rate, 3 = full decoupling.
        pub sideslip_mode: u32 = 3.0,
        pub reserved: u32,
        /// Roll law (29, 34–36): rate, error, bank and integral gains actually flown.
        pub k_omega_x: f64 = 1.0e4,
        pub k_error: f64 = 1.0e4,
        pub k_bank: f64 = 1.0e4,
        pub k_integral: f64 = 1.0e4,
        /// Sideslip law (42): yaw damper, sideslip and sideslip-integral gains actually flown.
        pub mu_omega_y: f64 = 1.0e4,
        pub eta_beta: f64 = 1.0e4,
        pub eta_beta_int: f64 = 1.0e4,
    }
    validate(m) {
        if m.speed_m_s <= 0.0 {
            return Err(Reject::Inconsistent { what: "speed must be positive" });
        }
        let dynamics = [m.t_gamma_s, m.xi_gamma, m.t_integral_s, m.t_beta_s, m.xi_beta, m.t_beta_integral_s];
        if dynamics.iter().any(|&v| v <= 0.0) {
            return Err(Reject::Inconsistent { what: "desired dynamics must be positive" });
        }
    }
}

message! {
    #[type_name("skybus.StabilityVerdict.v1")]
    /// The stability monitor's verdict on the autopilot's closed loop.
    pub struct StabilityVerdict {
        /// 1 = Hurwitz-stable and inside the stability domain's bounds for its leading coefficients.
        pub stable: u32 = 1.0,
        /// Order of the characteristic polynomial (6 with the rudder loop, 5 without… see monitor).
        pub order: u32 = 6.0,
        /// −max Re(root), 1/s (positive = stable).
        pub margin: f64 = 1.0e6,
        /// Characteristic polynomial, highest power first (leading 1), padded with 0.
        pub coefficients: [f64; 7] = 1.0e12,
        pub roots_re: [f64; 6] = 1.0e12,
        pub roots_im: [f64; 6] = 1.0e12,
        /// Largest ratio of a coefficient to the stability domain's maximum for it (< 1 inside).
        pub domain_ratio: f64 = 1.0e12,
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
use ship_limits::*;

message! {
    #[type_name("skybus.ShipState.v1")]
    /// The ship's true motion (the simulator's truth, used for scoring).
    pub struct ShipState {
        /// Simulated time of this state, s.
        pub t_s: f64 = TIME_S,
        /// Touchdown point, local level frame (x north, y east), m.
        pub x_m: f64 = POSITION_M,
        pub y_m: f64 = POSITION_M,
        pub speed_m_s: f64 = SPEED_M_S,
        pub course_rad: f64 = 1.0e4,
        pub turn_rate_rad_s: f64 = TURN_RATE_RAD_S,
        pub accel_m_s2: f64 = ACCEL_M_S2,
        /// Deck vertical displacement, m (up positive).
        pub heave_m: f64 = HEAVE_M,
    }
}

message! {
    #[type_name("skybus.DatalinkMessage.v1")]
    /// One datalink update as the aircraft receives it (RSBN or MLS auxiliary data), quantised.
    pub struct DatalinkMessage {
        /// Time the ship's state was measured, s (the message arrives a transport delay later).
        pub measured_t_s: f64 = TIME_S,
        pub x_m: f64 = POSITION_M,
        pub y_m: f64 = POSITION_M,
        pub speed_m_s: f64 = SPEED_M_S,
        pub course_rad: f64 = 1.0e4,
        pub heave_m: f64 = HEAVE_M,
        /// Transmitted maneuver data, valid when `has_maneuver` = 1.
        pub accel_m_s2: f64 = ACCEL_M_S2,
        pub turn_rate_rad_s: f64 = TURN_RATE_RAD_S,
        pub has_maneuver: u32 = 1.0,
        pub reserved: u32,
    }
}

message! {
    #[type_name("skybus.DeckPrediction.v1")]
    /// Where the deck's touchdown point is predicted to be now, by both predictors.
    pub struct DeckPrediction {
        /// The time the prediction is for, s (the predictor's release time).
        pub t_s: f64 = TIME_S,
        /// The paper's constant-course-and-speed extrapolation (eq. 1–2).
        pub cv_x_m: f64 = 2.0 * POSITION_M,
        pub cv_y_m: f64 = 2.0 * POSITION_M,
        pub cv_sigma_m: f64 = 2.0 * POSITION_M,
        /// skybus's maneuver-aware extrapolation (eq. 3–6, delay-compensated).
        pub ma_x_m: f64 = 2.0 * POSITION_M,
        pub ma_y_m: f64 = 2.0 * POSITION_M,
        pub ma_sigma_m: f64 = 2.0 * POSITION_M,
        pub heave_m: f64 = HEAVE_M,
        /// Age of the last good update, s.
        pub update_age_s: f64 = TIME_S,
        /// 1 = no update for 3 channel periods.
        pub link_stale: u32 = 1.0,
        /// Updates rejected by the predictors so far.
        pub rejected_updates: u32,
    }
}

message! {
    #[type_name("skybus.SunEstimate.v1")]
    /// The sun sensor's least-squares direction (sun-sensor paper eq. 1–2) and what it used.
    pub struct SunEstimate {
        /// Estimated unit sun direction, body axes.
        pub direction: [f64; 3] = 1.0 + 1e-6,
        /// Covariance of the estimate (eq. 2), row-major 3×3.
        pub covariance: [f64; 9] = 1.0,
        /// Detectors used / excluded (dark or isolated) / isolated by the residual test, bit i = detector i+1.
        pub used_mask: u64,
        pub excluded_mask: u64,
        pub isolated_mask: u64,
        pub residual_rms: f64 = 10.0,
        /// 1 = the residuals are consistent with the noise after isolation.
        pub consistent: u32 = 1.0,
        /// 1 = `true_direction` is the truth its detector signals carried; 0 when they carried none.
        pub has_truth: u32 = 1.0,
        /// The true direction (from the detector signals), for scoring.
        pub true_direction: [f64; 3] = 1.0 + 1e-6,
    }
}

message! {
    #[type_name("skybus.InsCorrection.v1")]
    /// The INS corrector's output (INS paper): the corrected error angle β and drift of the last
    /// session, carried forward in prediction mode.
    pub struct InsCorrection {
        /// Scenario time of this output (corrections one per `dt_s`, time-scaled), s.
        pub t_s: f64 = 1.0e9,
        /// The astro correction measured at this release, rad.
        pub measured_beta_rad: f64 = 1.0,
        /// β now: the last session's corrected estimate (eq. 20) carried forward with its drift.
        pub beta_rad: f64 = 1.0,
        pub drift_rad_s: f64 = 1.0e-2,
        /// 0 = first session still collecting (no estimate), 1 = a session just completed, 2 = predicting.
        pub mode: u32 = 2.0,
        /// Sessions completed so far.
        pub sessions: u32,
        /// Measurements normalised in the last session (bit i = measurement i).
        pub rejected_mask: u64,
        /// The true β (from the astro correction), for scoring.
        pub true_beta_rad: f64 = 1.0,
        /// 1 = `true_beta_rad` is the truth its astro correction carried; 0 when it carried none.
        pub has_truth: u32 = 1.0,
        pub reserved: u32,
    }
}

message! {
    #[type_name("skybus.IdentificationEstimate.v1")]
    /// The identifier's estimate of the four poorly known longitudinal elements (identification
    /// paper), with standard deviations and the transforming matrices it chose.
    pub struct IdentificationEstimate {
        /// u24, u31, u33, u34.
        pub estimate: [f64; 4] = 1.0e6,
        pub std: [f64; 4] = 1.0e6,
        /// The simulated record's true values (when `has_truth` = 1).
        pub truth: [f64; 4] = 1.0e6,
        pub has_truth: u32 = 1.0,
        /// Column pairs (1-based) of K1 and K2: the least-trace splitting.
        pub k1_columns: [u32; 2] = 4.0,
        pub k2_columns: [u32; 2] = 4.0,
        pub reserved: u32,
    }
    validate(m) {
        if m.k1_columns.iter().chain(&m.k2_columns).any(|&c| c == 0) {
            return Err(Reject::Inconsistent { what: "column numbers are 1..4" });
        }
    }
}

message! {
    #[type_name("skybus.SunDetectorSignals.v1")]
    /// The sun sensor's raw measurement (sun-sensor paper): each pyro-detector's signal
    /// normalised to the full-sun signal, u_i / u_m, as the detector electronics deliver it. The
    /// `sun-detectors` simulator publishes it; a HIL I/O process can publish the same.
    pub struct SunDetectorSignals {
        /// u_i / u_m of detectors 1..=count; the rest are zero.
        pub signals: [f64; 32] = 10.0,
        /// How many detectors the sensor has (its layout's), at most 32.
        pub count: u32 = 32.0,
        /// 1 = `true_direction` is the true sun direction (a simulator's, or a test rig's that
        /// knows it), so the run scores the estimates against it; 0 from real hardware.
        pub has_truth: u32 = 1.0,
        /// The true sun direction, body axes, when `has_truth` = 1.
        pub true_direction: [f64; 3] = 1.0 + 1e-6,
    }
    validate(m) {
        let norm = m.true_direction.iter().map(|v| v * v).sum::<f64>().sqrt();
        if m.has_truth == 1 && (norm - 1.0).abs() > 1e-6 {
            return Err(Reject::Inconsistent { what: "a true direction (has_truth 1) is a unit vector" });
        }
    }
}

message! {
    #[type_name("skybus.AstroCorrection.v1")]
    /// One astro correction of the INS (INS paper): the error angle β measured by the astro
    /// sensor against the INS output. The `astro-sensor` simulator publishes it; a HIL I/O
    /// process can publish the same.
    pub struct AstroCorrection {
        /// Scenario time of the correction, s.
        pub t_s: f64 = 1.0e9,
        /// The measured β, rad.
        pub measured_beta_rad: f64 = 1.0,
        /// The true β when `has_truth` = 1 (a simulator's), for scoring.
        pub true_beta_rad: f64 = 1.0,
        /// 1 = `true_beta_rad` is the truth; 0 from real hardware.
        pub has_truth: u32 = 1.0,
        pub reserved: u32,
    }
}

/// Samples one [`LongitudinalFrame`] can carry.
pub const FRAME_SAMPLES: usize = 32;

message! {
    #[type_name("skybus.LongitudinalFrame.v1")]
    /// Consecutive samples of a longitudinal flight record (identification paper), as a flight
    /// test instrumentation system delivers them in frames: the measured deviations from trim of
    /// speed, flight-path angle, pitch rate and angle of attack, and the elevator held over each
    /// sample interval. The `longitudinal-plant` simulator publishes it; a HIL I/O process or a
    /// flight-data playback can publish the same.
    pub struct LongitudinalFrame {
        /// Flight time of sample 0, s (0 at the start of the flight test).
        pub t0_s: f64 = 1.0e6,
        /// Sample interval, s.
        pub dt_s: f64 = 10.0,
        /// ΔV, m/s.
        pub speed_m_s: [f64; 32] = 200.0,
        /// Δθ, rad.
        pub path_angle_rad: [f64; 32] = limits::ANGLE_RAD,
        /// Δω_z, rad/s.
        pub pitch_rate_rad_s: [f64; 32] = limits::BODY_RATE_RAD_S,
        /// Δα, rad.
        pub alpha_rad: [f64; 32] = limits::ANGLE_RAD,
        /// Elevator δ_e, rad.
        pub elevator_rad: [f64; 32] = limits::SURFACE_RAD,
        /// Samples 0..count are filled, at most 32.
        pub count: u32 = 32.0,
        /// 1 when `truth` holds the simulated aircraft's unknowns; 0 from real hardware.
        pub has_truth: u32 = 1.0,
        /// The simulated aircraft's (u24, u31, u33, u34), for scoring.
        pub truth: [f64; 4] = 1.0e3,
    }
    validate(m) {
        if m.count == 0 || !(m.dt_s > 0.0) || m.t0_s < 0.0 {
            return Err(Reject::Inconsistent { what: "a frame holds 1..32 samples, dt_s > 0, t0_s >= 0" });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use skybus::msg::{flags, Header};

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
    fn a_claimed_truth_must_be_a_direction() {
        let mut m = valid(SunDetectorSignals {
            count: 13,
            ..Default::default()
        });
        assert!(m.validate().is_ok(), "no truth claimed, none needed");
        m.has_truth = 1;
        assert!(matches!(m.validate(), Err(Reject::Inconsistent { .. })));
        m.true_direction = [0.6, 0.0, 0.8];
        assert!(m.validate().is_ok());
        m.has_truth = 2;
        assert!(matches!(m.validate(), Err(Reject::OutOfRange { .. })));
    }

    #[test]
    fn layouts_have_no_holes() {
        assert_eq!(core::mem::size_of::<Header>(), 40);
        assert_eq!(core::mem::size_of::<GyroSample>(), 56);
        assert_eq!(core::mem::size_of::<AircraftState>(), 40 + 7 * 8);
    }

    #[test]
    fn layouts_give_every_byte_a_field() {
        for kind in MsgKind::ALL {
            let l = kind.layout();
            assert!(l.type_name.starts_with("skybus.") && l.type_name.ends_with(".v1"));
            // Fields tile the struct: each starts where the previous ended, none overlap, and
            // together they cover every byte (no implicit padding a foreign reader would miss).
            let mut at = 0;
            for f in &l.fields {
                assert_eq!(
                    f.offset, at,
                    "{}: field {} at {}",
                    l.type_name, f.name, f.offset
                );
                at += f.ty.size();
            }
            assert_eq!(at, l.size, "{}", l.type_name);
            assert_eq!(l.align, 8);
        }
        let sun = SunEstimate::layout();
        let cov = sun.fields.iter().find(|f| f.name == "covariance").unwrap();
        assert_eq!((cov.offset, cov.ty.to_string()), (64, "f64[9]".to_string()));
        assert_eq!(sun.fields[0].name, "header.seq");
        assert_eq!(
            MessageLayout::csv_columns::<SunEstimate>()[..4],
            [
                "direction[0]",
                "direction[1]",
                "direction[2]",
                "covariance[0]"
            ]
        );
    }

    #[test]
    fn limits_and_rules_from_the_declaration_are_enforced() {
        let mut v = valid(StabilityVerdict::default());
        assert!(v.validate().is_ok());
        v.coefficients[3] = f64::NAN;
        assert_eq!(
            v.validate(),
            Err(Reject::NonFinite {
                field: "coefficients"
            })
        );
        let mut g = valid(AutopilotGains {
            speed_m_s: 100.0,
            t_gamma_s: 1.0,
            xi_gamma: 1.0,
            t_integral_s: 1.0,
            t_beta_s: 1.0,
            xi_beta: 1.0,
            t_beta_integral_s: 1.0,
            ..Default::default()
        });
        assert!(g.validate().is_ok());
        g.sideslip_mode = 4;
        assert!(matches!(
            g.validate(),
            Err(Reject::OutOfRange {
                field: "sideslip_mode",
                ..
            })
        ));
        g.sideslip_mode = 3;
        g.xi_beta = -1.0;
        assert!(matches!(g.validate(), Err(Reject::Inconsistent { .. })));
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
