//! A flight record and its CSV form.

use super::*;

/// A uniformly sampled record; u is held constant over [t_k, t_k+1) (zero-order hold).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Record {
    pub t: Vec<f64>,
    pub x: Vec<[f64; 4]>,
    pub u: Vec<f64>,
}

impl Record {
    /// An empty record with room for `n` samples.
    pub fn with_capacity(n: usize) -> Self {
        Record {
            t: Vec::with_capacity(n),
            x: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
        }
    }

    /// Keeps the first `n` samples (none: `truncate(0)`).
    pub fn truncate(&mut self, n: usize) {
        self.t.truncate(n);
        self.x.truncate(n);
        self.u.truncate(n);
    }

    pub fn dt(&self) -> f64 {
        self.t[1] - self.t[0]
    }
    pub fn duration(&self) -> f64 {
        self.t[self.t.len() - 1] - self.t[0]
    }
    /// Checks: length, finite values, strictly increasing uniform time.
    pub fn validate(&self) -> Result<()> {
        let n = self.t.len();
        if n != self.x.len() || n != self.u.len() {
            return Err(IdError::Invalid("t, x, u lengths differ".into()));
        }
        if n < MIN_SAMPLES {
            return Err(IdError::TooShort(format!("{n} samples < {MIN_SAMPLES}")));
        }
        for i in 0..n {
            if !self.t[i].is_finite()
                || !self.u[i].is_finite()
                || self.x[i].iter().any(|v| !v.is_finite())
            {
                return Err(IdError::NonFinite(format!(
                    "sample {i} (t = {})",
                    self.t[i]
                )));
            }
        }
        let dt = self.dt();
        if dt <= 0.0 {
            return Err(IdError::Invalid("time not increasing".into()));
        }
        for i in 1..n {
            let d = self.t[i] - self.t[i - 1];
            if (d - dt).abs() > 1e-6 * dt.max(1e-9) + 1e-9 {
                return Err(IdError::Invalid(format!(
                    "non-uniform sampling at sample {i}: dt {d} vs {dt}"
                )));
            }
        }
        Ok(())
    }
}

pub const MIN_SAMPLES: usize = 20;

/// Parse `t_s,x1,x2,x3,x4,u` CSV (header required; `#` comments and blank lines skipped).
pub fn parse_csv(text: &str) -> Result<Record> {
    let mut rec = Record::default();
    let mut header_seen = false;
    let mut prev_t = f64::NEG_INFINITY;
    for (idx, raw) in text.lines().enumerate() {
        let line = idx + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = s.split(',').map(|x| x.trim()).collect();
        if !header_seen {
            let want = ["t_s", "x1", "x2", "x3", "x4", "u"];
            if f != want {
                return Err(IdError::Csv {
                    line,
                    msg: format!("header must be `t_s,x1,x2,x3,x4,u`, got `{s}`"),
                });
            }
            header_seen = true;
            continue;
        }
        if f.len() != 6 {
            return Err(IdError::Csv {
                line,
                msg: format!("expected 6 fields, got {}", f.len()),
            });
        }
        let mut v = [0.0; 6];
        for (k, fld) in f.iter().enumerate() {
            v[k] = fld.parse::<f64>().map_err(|e| IdError::Csv {
                line,
                msg: format!("field {} `{fld}`: {e}", k + 1),
            })?;
            if !v[k].is_finite() {
                return Err(IdError::Csv {
                    line,
                    msg: format!("field {} is not finite (`{fld}`)", k + 1),
                });
            }
        }
        if v[0] <= prev_t {
            return Err(IdError::Csv {
                line,
                msg: format!("time {} not after previous {}", v[0], prev_t),
            });
        }
        prev_t = v[0];
        rec.t.push(v[0]);
        rec.x.push([v[1], v[2], v[3], v[4]]);
        rec.u.push(v[5]);
    }
    if !header_seen {
        return Err(IdError::Csv {
            line: 0,
            msg: "empty file (no header)".into(),
        });
    }
    if rec.t.len() < MIN_SAMPLES {
        return Err(IdError::TooShort(format!(
            "{} data rows < {MIN_SAMPLES}",
            rec.t.len()
        )));
    }
    rec.validate()?;
    Ok(rec)
}

pub fn record_to_csv(rec: &Record) -> String {
    let mut s = String::from("t_s,x1,x2,x3,x4,u\n");
    for i in 0..rec.t.len() {
        let x = rec.x[i];
        s.push_str(&format!(
            "{},{:e},{:e},{:e},{:e},{:e}\n",
            rec.t[i], x[0], x[1], x[2], x[3], rec.u[i]
        ));
    }
    s
}
