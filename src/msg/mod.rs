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
    OutOfRange { field: &'static str, value: f64, limit: f64 },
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
            Reject::OutOfRange { field, value, limit } => {
                write!(f, "field `{field}` = {value} is outside ±{limit}")
            }
            Reject::BadFlags { flags } => write!(f, "header flags {flags:#x} are not valid"),
            Reject::OriginAfterPublish { origin_ns, publish_ns } => {
                write!(f, "origin {origin_ns} ns is after publish {publish_ns} ns")
            }
            Reject::LogicalTimeBackwards { previous_ns, logical_ns } => {
                write!(f, "logical time {logical_ns} ns is not after {previous_ns} ns")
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
        return Err(Reject::OutOfRange { field, value, limit });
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
            return Err(Reject::OriginAfterPublish { origin_ns: h.origin_ns, publish_ns: h.publish_ns });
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
}

impl fmt::Display for MsgKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            MsgKind::AircraftState => "aircraft-state",
            MsgKind::GyroSample => "gyro-sample",
            MsgKind::FilteredRate => "filtered-rate",
            MsgKind::SurfaceCommand => "surface-command",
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
    const CSV_FIELDS: &'static [&'static str] =
        &["bank_rad", "roll_rate_rad_s", "yaw_rate_rad_s", "sideslip_rad", "aileron_rad", "rudder_rad", "sim_time_s"];
    fn header(&self) -> &Header { &self.header }
    fn header_mut(&mut self) -> &mut Header { &mut self.header }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("bank_rad", self.bank_rad, limits::ANGLE_RAD)?;
        check_range("roll_rate_rad_s", self.roll_rate_rad_s, limits::BODY_RATE_RAD_S)?;
        check_range("yaw_rate_rad_s", self.yaw_rate_rad_s, limits::BODY_RATE_RAD_S)?;
        check_range("sideslip_rad", self.sideslip_rad, limits::SIDESLIP_RAD)?;
        check_range("aileron_rad", self.aileron_rad, limits::SURFACE_RAD)?;
        check_range("rudder_rad", self.rudder_rad, limits::SURFACE_RAD)?;
        check_range("sim_time_s", self.sim_time_s, 1.0e7)?;
        Ok(())
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(out, self.bank_rad, self.roll_rate_rad_s, self.yaw_rate_rad_s, self.sideslip_rad,
            self.aileron_rad, self.rudder_rad, self.sim_time_s);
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
    fn header(&self) -> &Header { &self.header }
    fn header_mut(&mut self) -> &mut Header { &mut self.header }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("roll_rate_rad_s", self.roll_rate_rad_s, limits::BODY_RATE_RAD_S)?;
        check_range("yaw_rate_rad_s", self.yaw_rate_rad_s, limits::BODY_RATE_RAD_S)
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
    fn header(&self) -> &Header { &self.header }
    fn header_mut(&mut self) -> &mut Header { &mut self.header }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("roll_rate_rad_s", self.roll_rate_rad_s, limits::BODY_RATE_RAD_S)?;
        check_range("yaw_rate_rad_s", self.yaw_rate_rad_s, limits::BODY_RATE_RAD_S)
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
    fn header(&self) -> &Header { &self.header }
    fn header_mut(&mut self) -> &mut Header { &mut self.header }
    fn validate_payload(&self) -> Result<(), Reject> {
        check_range("aileron_rad", self.aileron_rad, limits::SURFACE_RAD)?;
        check_range("rudder_rad", self.rudder_rad, limits::SURFACE_RAD)?;
        check_range("bank_cmd_rad", self.bank_cmd_rad, limits::ANGLE_RAD)
    }
    fn write_csv(&self, out: &mut String) {
        csv_cells!(out, self.aileron_rad, self.rudder_rad, self.bank_cmd_rad);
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
        assert_eq!(g.validate(), Err(Reject::NonFinite { field: "roll_rate_rad_s" }));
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
        assert!(matches!(s.validate(), Err(Reject::BadFlags { .. })), "flags 0 lacks VALID");
        s.header.flags = flags::VALID | 0x80;
        assert!(matches!(s.validate(), Err(Reject::BadFlags { .. })));
        s.header.flags = flags::VALID;
        s.header.origin_ns = 10;
        s.header.publish_ns = 5;
        assert!(matches!(s.validate(), Err(Reject::OriginAfterPublish { .. })));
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
        let v: f64 = s.trim_start_matches(',').split(',').next().unwrap().parse().unwrap();
        assert_eq!(v.to_bits(), g.roll_rate_rad_s.to_bits());
    }
}
