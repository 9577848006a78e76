//! A task's checkpointed state as bytes: a little-endian cursor each way, so a task writes
//! `out.f64(self.integral)` and reads `self.integral = state.f64()?` in the same order. Writing
//! goes to a caller's stack buffer and never allocates.

/// Writes state into a fixed buffer; past its end, [`StateOut::len`] says the state did not fit.
pub struct StateOut<'a> {
    buf: &'a mut [u8],
    at: usize,
    overflow: bool,
}

impl<'a> StateOut<'a> {
    /// A writer at the start of `buf`.
    pub fn new(buf: &'a mut [u8]) -> Self {
        Self {
            buf,
            at: 0,
            overflow: false,
        }
    }

    fn put(&mut self, bytes: &[u8]) -> &mut Self {
        match self.buf.get_mut(self.at..self.at + bytes.len()) {
            Some(dst) => {
                dst.copy_from_slice(bytes);
                self.at += bytes.len();
            }
            None => self.overflow = true,
        }
        self
    }

    /// An `f64`: its 8 bytes, little-endian.
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.put(&v.to_bits().to_le_bytes())
    }

    /// A `u64`: 8 bytes, little-endian.
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.put(&v.to_le_bytes())
    }

    /// A flag: one byte, 0 or 1.
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.put(&[v as u8])
    }

    /// An optional value: a presence byte, then the value.
    pub fn opt_f64(&mut self, v: Option<f64>) -> &mut Self {
        self.bool(v.is_some()).f64(v.unwrap_or(0.0))
    }

    /// A plain-data message (a `#[repr(C)]` skybus message: scalars and arrays of them).
    pub fn message<M: crate::msg::Message>(&mut self, m: &M) -> &mut Self {
        // SAFETY: messages are plain old data with no padding-dependent meaning; read as bytes.
        let bytes = unsafe {
            core::slice::from_raw_parts(m as *const M as *const u8, core::mem::size_of::<M>())
        };
        self.put(bytes)
    }

    /// Bytes written, or `None` if the state did not fit.
    pub fn len(&self) -> Option<usize> {
        (!self.overflow).then_some(self.at)
    }

    /// Nothing was written yet.
    pub fn is_empty(&self) -> bool {
        self.at == 0
    }
}

/// Reads state back in the order it was written.
pub struct StateIn<'a> {
    buf: &'a [u8],
    at: usize,
}

impl<'a> StateIn<'a> {
    /// A reader at the start of `buf`.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, at: 0 }
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        let b = self.buf.get(self.at..self.at + n).ok_or_else(|| {
            format!(
                "the checkpoint ends at byte {} but {n} more were expected (a different version of the task?)",
                self.buf.len()
            )
        })?;
        self.at += n;
        Ok(b)
    }

    /// An `f64` written by [`StateOut::f64`]; a non-finite value is an error.
    pub fn f64(&mut self) -> Result<f64, String> {
        let v = f64::from_bits(u64::from_le_bytes(self.take(8)?.try_into().unwrap()));
        if v.is_finite() {
            Ok(v)
        } else {
            Err(format!("a non-finite value ({v}) at byte {}", self.at - 8))
        }
    }

    /// A `u64` written by [`StateOut::u64`].
    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }

    /// A flag written by [`StateOut::bool`]; a byte other than 0 or 1 is an error.
    pub fn bool(&mut self) -> Result<bool, String> {
        match self.take(1)?[0] {
            0 => Ok(false),
            1 => Ok(true),
            b => Err(format!("{b} is not a flag at byte {}", self.at - 1)),
        }
    }

    /// An optional value written by [`StateOut::opt_f64`].
    pub fn opt_f64(&mut self) -> Result<Option<f64>, String> {
        let some = self.bool()?;
        let v = self.f64()?;
        Ok(some.then_some(v))
    }

    /// A message written by [`StateOut::message`], validated as the bus would.
    pub fn message<M: crate::msg::Message>(&mut self) -> Result<M, String> {
        let b = self.take(core::mem::size_of::<M>())?;
        // SAFETY: plain old data of the right size; read_unaligned needs no alignment.
        let m: M = unsafe { core::ptr::read_unaligned(b.as_ptr() as *const M) };
        // The payload is validated as the bus would; the header is the task's own copy (its
        // flags are stamped on publish), so it is checked as if it were sent.
        let mut sent = m;
        let h = sent.header_mut();
        h.flags |= crate::msg::flags::VALID;
        h.publish_ns = h.publish_ns.max(h.origin_ns);
        sent.validate()
            .map_err(|e| format!("a checkpointed {} is invalid: {e}", M::TYPE_NAME))?;
        Ok(m)
    }

    /// Every byte was read: the checkpoint is exactly what this version of the task writes.
    pub fn finish(&self) -> Result<(), String> {
        if self.at == self.buf.len() {
            Ok(())
        } else {
            Err(format!(
                "{} bytes of the checkpoint were left unread (a different version of the task?)",
                self.buf.len() - self.at
            ))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_round_trips_and_refuses_what_does_not_fit() {
        let mut buf = [0u8; 64];
        let mut out = StateOut::new(&mut buf);
        out.f64(1.5)
            .u64(7)
            .bool(true)
            .opt_f64(None)
            .opt_f64(Some(-2.0));
        let n = out.len().unwrap();
        let mut inp = StateIn::new(&buf[..n]);
        assert_eq!(inp.f64(), Ok(1.5));
        assert_eq!(inp.u64(), Ok(7));
        assert_eq!(inp.bool(), Ok(true));
        assert_eq!(inp.opt_f64(), Ok(None));
        assert_eq!(inp.opt_f64(), Ok(Some(-2.0)));
        assert!(inp.finish().is_ok());
        assert!(inp.f64().is_err(), "reading past the end is an error");

        let mut small = [0u8; 4];
        let mut out = StateOut::new(&mut small);
        out.f64(1.0);
        assert_eq!(out.len(), None, "8 bytes do not fit in 4");

        let nan = f64::NAN.to_bits().to_le_bytes();
        assert!(StateIn::new(&nan).f64().is_err(), "a NaN is never restored");
    }
}
