//! What one task's port counted during a run, as its service writes it at exit: the bus's own
//! statistics, in the shape the report merges.

use super::{Reader, ReaderStats, Writer};
use crate::msg::Message;
use serde::{Deserialize, Serialize};

/// Counters of one port of a task, as written by the service.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PortReport {
    /// The port's topic.
    pub topic: String,
    /// "in" or "out".
    pub dir: String,
    /// Samples sent (writers; see [`WriterStats::published`](super::WriterStats::published)).
    pub published: u64,
    /// Samples refused before sending (writers).
    pub refused: u64,
    /// Samples taken off the queue (readers).
    pub received: u64,
    /// Samples that failed validation (readers).
    pub rejected: u64,
    /// Samples lost to queue overflow (readers).
    pub dropped: u64,
    /// Samples superseded on a subsampling reader (readers).
    #[serde(default)]
    pub overwritten: u64,
    /// Times the writer's sequence restarted (readers).
    pub writer_restarts: u64,
    /// Reads at which the input was stale (readers).
    pub stale_reads: u64,
    /// Transitions from fresh to stale (readers).
    pub stale_episodes: u64,
    /// Largest sample age at which staleness was detected, µs (readers).
    pub max_stale_detect_us: f64,
    /// End-to-end latency (sensor origin → consumption) of samples this reader consumed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub e2e_hdr: Option<String>,
    /// Reads that waited for a late producer's due sample and got it (an awaited input).
    #[serde(default)]
    pub awaited: u64,
    /// Reads whose due sample had not come by the latest start that still meets the deadline.
    #[serde(default)]
    pub await_missed: u64,
}

impl PortReport {
    fn writer(topic: &str, s: super::WriterStats) -> Self {
        Self {
            topic: topic.into(),
            dir: "out".into(),
            published: s.published,
            refused: s.refused,
            ..Default::default()
        }
    }

    fn reader(topic: &str, s: ReaderStats) -> Self {
        Self {
            topic: topic.into(),
            dir: "in".into(),
            received: s.received,
            rejected: s.rejected,
            dropped: s.dropped,
            overwritten: s.overwritten,
            writer_restarts: s.writer_restarts,
            stale_reads: s.stale_reads,
            stale_episodes: s.stale_episodes,
            max_stale_detect_us: s.max_stale_detect_ns as f64 / 1000.0,
            awaited: s.awaited,
            await_missed: s.await_missed,
            ..Default::default()
        }
    }

    /// The counters of a raw writer.
    pub fn of_raw_writer(w: &super::RawWriter) -> Self {
        Self::writer(w.topic(), w.stats())
    }

    /// The counters of a raw reader (no end-to-end histogram).
    pub fn of_raw_reader(r: &super::RawReader) -> Self {
        Self::reader(r.topic(), r.stats())
    }

    /// The counters of a typed writer.
    pub fn of_writer<T: Message>(w: &Writer<T>) -> Self {
        Self::writer(w.topic(), w.stats())
    }

    /// The counters of a typed reader, with its end-to-end latency histogram.
    pub fn of_reader<T: Message>(r: &Reader<T>) -> Self {
        Self {
            e2e_hdr: Some(r.e2e().to_base64()),
            ..Self::reader(r.topic(), r.stats())
        }
    }
}
