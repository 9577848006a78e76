//! Plants and sensors: the heavy transport's lateral dynamics and the MEMS rate gyro.

pub mod aircraft;
pub mod gyro;
pub mod jsbsim;
pub mod lateral_nonlinear;
pub mod ship;
