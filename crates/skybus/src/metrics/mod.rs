//! Latency histograms (HdrHistogram) for tasks, topics and chains; their summaries, their
//! interchange encoding, and merging across processes and restarts.
//!
//! A [`LatencyHistogram`] has fixed bounds (1 ns … 100 s, 3 significant digits) and never
//! resizes, so recording is allocation-free on the hot path.

use hdrhistogram::serialization::{Deserializer, Serializer, V2DeflateSerializer};
use hdrhistogram::Histogram;
use serde::{Deserialize, Serialize};

const HIGHEST_NS: u64 = 100_000_000_000;
const SIGFIG: u8 = 3;

/// A fixed-bounds nanosecond latency histogram.
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    h: Histogram<u64>,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self::new()
    }
}

impl LatencyHistogram {
    /// An empty histogram (1 ns … 100 s, 3 significant digits); allocates its counts once.
    pub fn new() -> Self {
        let mut h =
            Histogram::new_with_bounds(1, HIGHEST_NS, SIGFIG).expect("static bounds are valid");
        h.auto(false);
        Self { h }
    }

    /// Records `ns`, clamped into the histogram's range. No allocation.
    #[inline]
    pub fn record(&mut self, ns: u64) {
        self.h.saturating_record(ns.max(1));
    }

    /// Number of values recorded.
    pub fn len(&self) -> u64 {
        self.h.len()
    }

    /// Nothing recorded.
    pub fn is_empty(&self) -> bool {
        self.h.is_empty()
    }

    /// Adds all of `other`'s counts (both have the same bounds, so no resize and no allocation).
    pub fn merge(&mut self, other: &LatencyHistogram) {
        let _ = self.h.add(&other.h);
    }

    /// Clears every count (no allocation).
    pub fn reset(&mut self) {
        self.h.reset();
    }

    /// The underlying HdrHistogram, ns.
    pub fn inner(&self) -> &Histogram<u64> {
        &self.h
    }

    /// p50/p99/p99.9/p99.99/max in microseconds.
    pub fn summary_us(&self) -> Percentiles {
        if self.h.is_empty() {
            return Percentiles::default();
        }
        let q = |p: f64| self.h.value_at_quantile(p) as f64 / 1000.0;
        Percentiles {
            p50: q(0.50),
            p99: q(0.99),
            p999: q(0.999),
            p9999: q(0.9999),
            max: self.h.max() as f64 / 1000.0,
            count: self.h.len(),
        }
    }

    /// HdrHistogram's compressed V2 interchange encoding, base64 (what `.hlog` files contain).
    pub fn to_base64(&self) -> String {
        use base64::Engine as _;
        let mut buf = Vec::new();
        V2DeflateSerializer::new()
            .serialize(&self.h, &mut buf)
            .expect("in-memory serialisation");
        base64::engine::general_purpose::STANDARD.encode(buf)
    }

    /// Decodes what [`LatencyHistogram::to_base64`] encodes, into a histogram of these bounds.
    pub fn from_base64(s: &str) -> Result<Self, String> {
        use base64::Engine as _;
        let bytes = base64::engine::general_purpose::STANDARD
            .decode(s)
            .map_err(|e| e.to_string())?;
        let h: Histogram<u64> = Deserializer::new()
            .deserialize(&mut bytes.as_slice())
            .map_err(|e| format!("{e:?}"))?;
        let mut out = Self::new();
        out.h.add(&h).map_err(|e| format!("{e:?}"))?;
        Ok(out)
    }
}

/// The percentiles the report prints for every latency, in microseconds.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize, PartialEq)]
pub struct Percentiles {
    /// Median, µs.
    pub p50: f64,
    /// 99th percentile, µs.
    pub p99: f64,
    /// 99.9th percentile, µs.
    pub p999: f64,
    /// 99.99th percentile, µs.
    pub p9999: f64,
    /// Largest value, µs.
    pub max: f64,
    /// Number of values.
    pub count: u64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn percentiles_and_round_trip() {
        let mut h = LatencyHistogram::new();
        for v in 1..=10_000u64 {
            h.record(v * 1000);
        }
        let s = h.summary_us();
        assert!((s.p50 - 5000.0).abs() < 10.0, "{s:?}");
        assert!((s.max - 10_000.0).abs() < 10.0);
        let back = LatencyHistogram::from_base64(&h.to_base64()).unwrap();
        assert_eq!(back.summary_us(), s);
        let mut m = LatencyHistogram::new();
        m.merge(&h);
        m.merge(&back);
        assert_eq!(m.len(), 20_000);
    }

    #[test]
    fn out_of_range_is_clamped_not_lost() {
        let mut h = LatencyHistogram::new();
        h.record(0);
        h.record(u64::MAX);
        assert_eq!(h.len(), 2);
    }
}
