//! Plants and sensors: the heavy transport's lateral dynamics and the MEMS rate gyro.

/// The embedded default aircraft (the heavy transport).
pub const DEFAULT_AIRCRAFT: &str = include_str!("../../../../config/aircraft/heavy-transport.toml");
/// The embedded Tu-154B-like longitudinal model (`analyze identification`, the identifier).
pub const TU154B_LONGITUDINAL: &str =
    include_str!("../../../../config/aircraft/tu154b-longitudinal.toml");

pub mod aircraft;
pub mod gyro;
pub mod jsbsim;
pub mod lateral_nonlinear;
pub mod ship;
