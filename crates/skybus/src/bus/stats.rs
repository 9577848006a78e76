//! Per-port counters, kept in the port and copied out for the report.

use crate::msg::Reject;
use crate::status::PortSlot;
use std::sync::atomic::Ordering::Relaxed;

/// Counters of one writer.
#[derive(Debug, Clone, Copy, Default)]
pub struct WriterStats {
    /// Samples sent.
    pub published: u64,
    /// Samples refused before sending because they failed validation.
    pub refused: u64,
}

/// Counters of one reader.
#[derive(Debug, Clone, Copy, Default)]
pub struct ReaderStats {
    /// Samples taken off the queue (accepted or not).
    pub received: u64,
    /// Samples that failed validation; never used.
    pub rejected: u64,
    /// Samples lost to queue overflow (gaps in the writer's sequence numbers).
    pub dropped: u64,
    /// Gaps on a reader that samples a faster producer by design (latest-value reads): the
    /// skipped samples were superseded, not lost.
    pub overwritten: u64,
    /// Times the writer's sequence restarted (the producing process was restarted).
    pub writer_restarts: u64,
    /// Receive calls that failed (connection problems).
    pub receive_errors: u64,
    /// Reads at which the input was stale.
    pub stale_reads: u64,
    /// Transitions from fresh to stale.
    pub stale_episodes: u64,
    /// Largest sample age at the moment staleness was detected, ns.
    pub max_stale_detect_ns: u64,
    /// The reason for the last rejection, for diagnostics.
    pub last_reject: Option<Reject>,
    /// Reads that waited for the sample the timeline said was due (an awaited input whose
    /// producer was late), and got it.
    pub awaited: u64,
    /// Reads whose due sample had still not come when the wait had to end.
    pub await_missed: u64,
}

impl ReaderStats {
    /// Counts one received sample's sequence number against the last one (`last_seq`, then
    /// updated): a gap is a drop (queue overflow), or superseded samples on a reader that
    /// `subsamples` a faster producer; a reset means the writer restarted.
    pub(crate) fn count_sequence(
        &mut self,
        last_seq: &mut Option<u64>,
        seq: u64,
        subsamples: bool,
    ) {
        match *last_seq {
            Some(prev) if seq > prev + 1 && subsamples => self.overwritten += seq - prev - 1,
            Some(prev) if seq > prev + 1 => self.dropped += seq - prev - 1,
            Some(prev) if seq <= prev => self.writer_restarts += 1,
            _ => {}
        }
        *last_seq = Some(seq);
    }

    /// Counts one read: a stale one, and the start of a stale episode with the age at which it
    /// was detected. `was_stale` is the reader's state from its previous read.
    pub(crate) fn count_read(&mut self, was_stale: &mut bool, stale: bool, age_ns: u64) {
        if stale {
            self.stale_reads += 1;
            if !*was_stale {
                self.stale_episodes += 1;
                if age_ns != u64::MAX {
                    self.max_stale_detect_ns = self.max_stale_detect_ns.max(age_ns);
                }
            }
        }
        *was_stale = stale;
    }
}

impl WriterStats {
    /// Mirrors the counters into the port's live status slot (relaxed stores only).
    #[inline]
    pub(crate) fn mirror(&self, slot: Option<&PortSlot>) {
        if let Some(p) = slot {
            p.published.store(self.published, Relaxed);
            p.refused.store(self.refused, Relaxed);
        }
    }
}

impl ReaderStats {
    /// Mirrors the counters into the port's live status slot (relaxed stores only).
    #[inline]
    pub(crate) fn mirror(&self, slot: Option<&PortSlot>) {
        if let Some(p) = slot {
            p.received.store(self.received, Relaxed);
            p.rejected.store(self.rejected, Relaxed);
            p.dropped.store(self.dropped, Relaxed);
            p.overwritten.store(self.overwritten, Relaxed);
            p.stale_reads.store(self.stale_reads, Relaxed);
            p.writer_restarts.store(self.writer_restarts, Relaxed);
        }
    }
}
