//! The errors, naming the origin (file) and the 1-based detector.

use super::*;

/// Errors. Layout errors name the origin (file) and the 1-based detector number.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SunError {
    #[error("{origin}: cannot parse sun-sensor layout: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: detector {detector} (1-based): {problem}")]
    Detector {
        origin: String,
        detector: usize,
        problem: String,
    },
    #[error("{origin}: {problem}")]
    Layout { origin: String, problem: String },
    #[error("{got} signals for a layout of {expected} detectors")]
    SignalCount { expected: usize, got: usize },
    #[error("signal of detector {detector} (1-based) is not finite")]
    NonFiniteSignal { detector: usize },
    #[error("detector {detector} (1-based) does not exist: the layout has {count} detectors")]
    NoSuchDetector { detector: usize, count: usize },
    #[error("only {usable} usable detectors (lit, above threshold, not excluded or failed); at least 3 are needed")]
    TooFewDetectors { usable: usize },
    #[error("the {usable} usable detectors' normals do not span 3-D (all in one plane); the sun direction is not observable")]
    NotSpanning { usable: usize },
    #[error("invalid parameter {name} = {value}: {problem}")]
    Parameter {
        name: &'static str,
        value: f64,
        problem: &'static str,
    },
}
