//! An algorithm's memory as a flat sequence of numbers, so that a task can checkpoint it and a
//! restarted incarnation carry on exactly where its predecessor stopped.
//!
//! The algorithms stay free of any byte format: they hand their numbers to a sink in a fixed
//! order ([`Memory::save`]) and take them back from a source in the same order
//! ([`Memory::load`]), checking each (finite, in range) before anything is changed. Counts and
//! indices travel as `f64` (exact below 2⁵³). Closures through `&mut dyn`: no allocation.

use thiserror::Error;

/// Why a saved memory was not taken back.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum MemoryError {
    #[error("the saved memory ended early")]
    Short,
    #[error("saved value `{what}` is {value}, not {expected}")]
    Invalid {
        what: &'static str,
        value: f64,
        expected: &'static str,
    },
}

/// A state that can be saved as numbers and loaded back.
pub trait Memory {
    /// Hands every number of the state to `out`, in a fixed order.
    fn save(&self, out: &mut dyn FnMut(f64));
    /// Takes the state back from `next`, in the order [`Memory::save`] gave it. On an error
    /// the state is unchanged.
    fn load(&mut self, next: &mut dyn FnMut() -> Option<f64>) -> Result<(), MemoryError>;
}

/// Reading helpers over a source of numbers.
pub struct Source<'a> {
    next: &'a mut dyn FnMut() -> Option<f64>,
}

impl<'a> Source<'a> {
    pub fn new(next: &'a mut dyn FnMut() -> Option<f64>) -> Self {
        Self { next }
    }

    pub fn finite(&mut self, what: &'static str) -> Result<f64, MemoryError> {
        let v = (self.next)().ok_or(MemoryError::Short)?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(MemoryError::Invalid {
                what,
                value: v,
                expected: "finite",
            })
        }
    }

    /// A count or index, at most `max`.
    pub fn index(&mut self, what: &'static str, max: usize) -> Result<usize, MemoryError> {
        let v = (self.next)().ok_or(MemoryError::Short)?;
        if v >= 0.0 && v <= max as f64 && v.fract() == 0.0 {
            Ok(v as usize)
        } else {
            Err(MemoryError::Invalid {
                what,
                value: v,
                expected: "a whole number in range",
            })
        }
    }

    pub fn flag(&mut self, what: &'static str) -> Result<bool, MemoryError> {
        Ok(self.index(what, 1)? == 1)
    }

    /// An optional finite value, saved by [`save_option`].
    pub fn option(&mut self, what: &'static str) -> Result<Option<f64>, MemoryError> {
        let some = self.flag(what)?;
        let v = (self.next)().ok_or(MemoryError::Short)?;
        if !some {
            return Ok(None);
        }
        if v.is_finite() {
            Ok(Some(v))
        } else {
            Err(MemoryError::Invalid {
                what,
                value: v,
                expected: "finite",
            })
        }
    }
}

/// An optional value as two numbers (present, value).
pub fn save_option(out: &mut dyn FnMut(f64), v: Option<f64>) {
    out(v.is_some() as u8 as f64);
    out(v.unwrap_or(0.0));
}

#[cfg(test)]
pub mod tests {
    use super::*;

    /// Saves `m`, loads it into `fresh`, and returns the numbers saved.
    pub fn round_trip<M: Memory>(m: &M, fresh: &mut M) -> Vec<f64> {
        let mut saved = Vec::new();
        m.save(&mut |v| saved.push(v));
        let mut it = saved.clone().into_iter();
        fresh.load(&mut || it.next()).unwrap();
        assert_eq!(it.next(), None, "every saved number is read back");
        saved
    }

    #[test]
    fn a_source_refuses_what_was_not_saved() {
        let vals = [f64::NAN, 2.5, -1.0, 3.0, 1.0, f64::INFINITY];
        let mut it = vals.into_iter();
        let mut next = || it.next();
        let mut s = Source::new(&mut next);
        assert!(matches!(
            s.finite("a"),
            Err(MemoryError::Invalid { what: "a", .. })
        ));
        assert!(s.index("i", 10).is_err(), "2.5 is not an index");
        assert!(s.index("i", 10).is_err(), "-1 is not an index");
        assert!(s.index("i", 2).is_err(), "3 > 2");
        assert!(s.option("o").is_err(), "present but infinite");
        assert_eq!(s.finite("end"), Err(MemoryError::Short));
    }
}
