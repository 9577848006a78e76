//! Measurements from CSV, with errors naming the line.

use super::*;

/// Reads `t_s,beta_rad` CSV: header first (after blank and `#` lines), then one measurement
/// per line. Errors name `origin` and the 1-based line. At least 3 rows, finite values, times
/// strictly increasing.
pub fn read_csv(text: &str, origin: &str) -> Result<Vec<(f64, f64)>, InsError> {
    let mut header_seen = false;
    let mut rows: Vec<(f64, f64)> = Vec::new();
    let mut prev_t: Option<f64> = None;
    for (k, raw) in text.lines().enumerate() {
        let line = k + 1;
        let l = raw.trim().trim_start_matches('\u{feff}');
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l.split(',').map(str::trim).collect();
        if !header_seen {
            if fields != ["t_s", "beta_rad"] {
                return Err(InsError::BadHeader {
                    origin: origin.into(),
                    line,
                    found: l.into(),
                });
            }
            header_seen = true;
            continue;
        }
        if fields.len() != 2 {
            return Err(InsError::BadFieldCount {
                origin: origin.into(),
                line,
                found: fields.len(),
            });
        }
        let mut vals = [0.0; 2];
        for (j, (col, txt)) in ["t_s", "beta_rad"].iter().zip(&fields).enumerate() {
            let x: f64 = txt.parse().map_err(|_| InsError::BadNumber {
                origin: origin.into(),
                line,
                column: col,
                text: (*txt).into(),
            })?;
            if !x.is_finite() {
                return Err(InsError::NonFiniteCsv {
                    origin: origin.into(),
                    line,
                    column: col,
                    text: (*txt).into(),
                });
            }
            vals[j] = x;
        }
        if let Some(p) = prev_t {
            if vals[0] <= p {
                return Err(InsError::CsvTimeNotIncreasing {
                    origin: origin.into(),
                    line,
                    t_s: vals[0],
                    prev_t_s: p,
                });
            }
        }
        prev_t = Some(vals[0]);
        rows.push((vals[0], vals[1]));
    }
    if !header_seen {
        return Err(InsError::EmptyCsv {
            origin: origin.into(),
        });
    }
    if rows.len() < 3 {
        return Err(InsError::CsvTooFewRows {
            origin: origin.into(),
            rows: rows.len(),
        });
    }
    Ok(rows)
}
