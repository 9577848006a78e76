//! The errors of session processing, each naming what is wrong.

use super::*;

/// Everything that can go wrong here; messages name the offending field, index or line.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum InsError {
    #[error("ins parameter `{field}` = {value}: {reason}")]
    InvalidParam {
        field: &'static str,
        value: f64,
        reason: &'static str,
    },
    #[error("an INS session needs at least 3 measurements (quorum of the first three), got {got}")]
    TooFewMeasurements { got: usize },
    #[error("measurement {index}: `{field}` is not finite")]
    NonFiniteMeasurement { index: usize, field: &'static str },
    #[error("measurement {index}: time {t_s} s does not increase (previous {prev_t_s} s)")]
    TimeNotIncreasing {
        index: usize,
        t_s: f64,
        prev_t_s: f64,
    },
    #[error("{origin}: empty input, expected the header `t_s,beta_rad`")]
    EmptyCsv { origin: String },
    #[error("{origin}:{line}: bad header `{found}`, expected `t_s,beta_rad`")]
    BadHeader {
        origin: String,
        line: usize,
        found: String,
    },
    #[error("{origin}:{line}: expected 2 comma-separated fields `t_s,beta_rad`, found {found}")]
    BadFieldCount {
        origin: String,
        line: usize,
        found: usize,
    },
    #[error("{origin}:{line}: column `{column}`: cannot parse `{text}` as a number")]
    BadNumber {
        origin: String,
        line: usize,
        column: &'static str,
        text: String,
    },
    #[error("{origin}:{line}: column `{column}`: value {text} is not finite")]
    NonFiniteCsv {
        origin: String,
        line: usize,
        column: &'static str,
        text: String,
    },
    #[error("{origin}:{line}: t_s = {t_s} does not increase (previous row {prev_t_s})")]
    CsvTimeNotIncreasing {
        origin: String,
        line: usize,
        t_s: f64,
        prev_t_s: f64,
    },
    #[error(
        "{origin}: {rows} data row(s); an INS session needs at least 3 (quorum of the first three)"
    )]
    CsvTooFewRows { origin: String, rows: usize },
    #[error("comparison: {what}")]
    BadComparison { what: String },
}
