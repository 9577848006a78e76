//! The validating, latest-value reader of one topic: LET reads over the iceoryx2 samples
//! themselves.
//!
//! A reader holds the iceoryx2 samples it accepted (up to its ring's depth, see
//! [`qos::depth`]) instead of copying them out of shared memory: validation reads the sample in
//! place, [`Reader::read_ref_at`], [`Reader::drain_at`] and [`Reader::poll_with`] hand out
//! references into it, and only [`Reader::read_at`] copies, the one sample it returns. So a
//! 1 MiB camera frame costs a consumer the bytes it looks at, not a memcpy per sample. The
//! subscriber's view of the segment is read-only and the publisher never writes a sample it
//! sent, so what was validated is what is read.
//!
//! A reader of a foreign topic stamps each sample at the release that sees it
//! ([`Reader::set_stamp_on_receipt`]): the stamped header is kept beside the held sample, and
//! whatever hands such a sample out copies it once with that header in place.

use super::qos;
use super::{PathOrigin, ReaderStats, ReceiptLog};
use crate::metrics::LatencyHistogram;
use crate::msg::{flags, validate_header, Header, Message, Reject};
use crate::time::monotonic_ns;
use iceoryx2::prelude::*;

/// A sample the reader holds: the iceoryx2 sample, and its header as this reader sees it (the
/// sample's own, or stamped on receipt).
struct Held<T: Message> {
    sample: iceoryx2::sample::Sample<ipc::Service, T, ()>,
    header: Header,
}

/// Slots of the ring: the deepest ring any payload gets, plus the receiving slot (which may
/// still hold the sample that last fell out of the ring).
const SLOTS: usize = qos::RING + 1;

/// What a task sees of one input at its release.
#[derive(Debug, Clone, Copy)]
pub struct Input<T> {
    /// The newest valid sample with `logical_ns ≤ t`, if any ever arrived.
    pub value: Option<T>,
    /// `t − value.logical_ns` (u64::MAX when there is no value).
    pub age_ns: u64,
    /// No value, or the value is older than the reader's `stale_after_ns`, or its producer was
    /// itself holding (flag HOLD).
    pub stale: bool,
    /// This sample was not returned by an earlier `read_at` (first consumption).
    pub fresh: bool,
}

/// [`Input`] without the copy: the value is a reference into the shared-memory sample, valid
/// until the reader's next call.
#[derive(Debug, Clone, Copy)]
pub struct InputRef<'a, T> {
    /// The newest valid sample with `logical_ns ≤ t`, if any ever arrived, where it lies.
    pub value: Option<&'a T>,
    /// `t − value.logical_ns` (u64::MAX when there is no value).
    pub age_ns: u64,
    /// As [`Input::stale`].
    pub stale: bool,
    /// As [`Input::fresh`].
    pub fresh: bool,
}

/// A validating, latest-value reader of one topic.
pub struct Reader<T: Message> {
    pub(super) topic: String,
    pub(super) subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    pub(super) _service:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    /// `depth` accepted samples before `head`, oldest first; the slot at `head` holds nothing
    /// that counts (the next sample is checked before it takes it, so a rejected one evicts
    /// nothing; until then it may hold the last evicted sample, not yet released).
    ring: [Option<Held<T>>; SLOTS],
    /// Accepted samples the ring keeps (`qos::depth(size_of::<T>()).ring`); it uses one slot
    /// more ([`Reader::slots`]).
    depth: usize,
    len: usize,
    head: usize,
    last_logical: Option<u64>,
    last_seq: Option<u64>,
    consumed_seq: Option<(u64, u64)>,
    /// Samples accepted so far, and how many of them [`Reader::drain_at`] has handed out.
    accepted: u64,
    drained: u64,
    stale_after_ns: u64,
    was_stale: bool,
    subsampling: bool,
    /// The topic is written by a foreign participant that cannot know the logical timeline:
    /// samples are stamped with the logical time of the release that first sees them, and a
    /// stamped copy is what is handed out (`stamped`, allocated when this is set).
    stamp_on_receipt: bool,
    stamped: Option<Box<T>>,
    /// Where every sample stamped on receipt is logged, as stamped (see [`ReceiptLog`]).
    receipts: Option<ReceiptLog<T>>,
    /// Logical time of the current `read_at` (what `stamp_on_receipt` stamps).
    read_time_ns: u64,
    stats: ReaderStats,
    e2e: LatencyHistogram,
    live: Option<&'static crate::status::PortSlot>,
    /// A declared chain continues from this input: the origin of what is read is kept here.
    path: Option<PathOrigin>,
    /// An awaited input: its producer's timeline, to know which sample is due at a read.
    due: Option<ProducerTimeline>,
    /// The newest logical time when a wait last ran out: no read waits again until a newer
    /// sample shows the producer alive (a dead producer costs one wait, not one per release).
    await_gave_up_at: Option<Option<u64>>,
}

/// When a periodic producer's samples become valid: `offset + k·period + let` (its release k
/// plus its LET, the `logical_ns` it stamps).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ProducerTimeline {
    /// Its first release, ns after the epoch.
    pub offset_ns: u64,
    /// Its period.
    pub period_ns: u64,
    /// Its LET (deadline).
    pub let_ns: u64,
}

impl ProducerTimeline {
    /// The logical time of the newest sample valid at `t` in a run without misses (none
    /// before the first is valid).
    pub fn due_at(&self, t: u64) -> Option<u64> {
        let first = self.offset_ns + self.let_ns;
        (t >= first && self.period_ns > 0)
            .then(|| first + (t - first) / self.period_ns * self.period_ns)
    }
}

/// How long an awaited read sleeps between two looks at its queue.
const AWAIT_POLL_NS: u64 = 20_000;

impl<T: Message> Reader<T> {
    pub(super) fn new(
        topic: &str,
        subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
        service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
            ipc::Service,
            T,
            (),
        >,
        stale_after_ns: u64,
    ) -> Self {
        let depth = qos::depth(core::mem::size_of::<T>()).ring;
        Self {
            topic: topic.to_string(),
            subscriber,
            _service: service,
            ring: core::array::from_fn(|_| None),
            depth,
            len: 0,
            head: 0,
            last_logical: None,
            last_seq: None,
            consumed_seq: None,
            accepted: 0,
            drained: 0,
            stale_after_ns,
            was_stale: false,
            subsampling: false,
            stamp_on_receipt: false,
            stamped: None,
            receipts: None,
            read_time_ns: 0,
            stats: ReaderStats::default(),
            e2e: LatencyHistogram::new(),
            live: crate::status::claim_port(topic, false),
            path: None,
            due: None,
            await_gave_up_at: None,
        }
    }

    /// Makes this an *awaited* input of a producer on `timeline`: a read at logical `t` whose
    /// due sample (the one a miss-free run would read) has not arrived waits for it, sleeping
    /// between looks, until the release's wait limit (the latest start that still meets the
    /// consumer's deadline, set by the executor), then reads what is there. What is read is
    /// still chosen by logical time; waiting only lets a late producer's sample be the one the
    /// timeline says, instead of its predecessor.
    pub fn await_producer(&mut self, timeline: ProducerTimeline) {
        self.due = Some(timeline);
    }

    /// Waits, within the release's limit, until the sample due at `t` has been accepted.
    fn await_due(&mut self, t: u64) {
        let Some(due) = self.due.and_then(|d| d.due_at(t)) else {
            return;
        };
        let arrived = |r: &Self| r.last_logical.is_some_and(|l| l >= due);
        if arrived(self) || self.await_gave_up_at == Some(self.last_logical) {
            return;
        }
        self.await_gave_up_at = None;
        let limit = crate::time::wait_limit_ns();
        loop {
            let now = monotonic_ns();
            if now >= limit {
                self.stats.await_missed += 1;
                self.await_gave_up_at = Some(self.last_logical);
                return;
            }
            crate::time::sleep_until((now + AWAIT_POLL_NS).min(limit));
            self.poll();
            if arrived(self) {
                self.stats.awaited += 1;
                return;
            }
        }
    }

    /// The topic this reader reads.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// Ring slots in use: the accepted samples and the receiving slot.
    fn slots(&self) -> usize {
        self.depth + 1
    }

    /// Accepted samples this reader keeps for reads at earlier logical times: `qos::RING` for
    /// payloads up to about 29 KiB, fewer for larger ones ([`qos::depth`]).
    pub fn depth(&self) -> usize {
        self.depth
    }

    /// A declared chain continues from this input: the origin of every sample read is stored
    /// into `origin`, for the writer of the chain's next topic.
    pub fn set_path_origin(&mut self, origin: PathOrigin) {
        self.path = Some(origin);
    }

    /// Declares that this reader samples a faster producer (its consumer's period is longer):
    /// sequence gaps then count as `overwritten`, not `dropped`.
    pub fn set_subsampling(&mut self, yes: bool) {
        self.subsampling = yes;
    }

    /// Declares that a foreign participant writes this topic, as a gateway would: it fills the
    /// payload, and each sample is stamped VALID at the logical time of the release that first
    /// sees it. Payload validation is unchanged; logical time cannot go backwards by construction.
    /// What such a reader hands out is a stamped copy (one allocation, here).
    pub fn set_stamp_on_receipt(&mut self, yes: bool) {
        self.stamp_on_receipt = yes;
        if yes && self.stamped.is_none() {
            self.stamped = Some(Box::default());
        }
    }

    /// Logs every sample this reader stamps on receipt and accepts to `log`, as stamped, so a
    /// replay can feed the consumer what it saw when it saw it. Only for a reader that stamps
    /// on receipt ([`Reader::set_stamp_on_receipt`]).
    pub fn set_receipt_log(&mut self, log: ReceiptLog<T>) {
        self.receipts = Some(log);
    }

    /// Drains the iceoryx2 queue: validates each sample, counts rejects and gaps, and keeps the
    /// accepted ones in the ring. No allocation (iceoryx2 may allocate once after a peer restart,
    /// when it maps the new peer's segment).
    pub fn poll(&mut self) {
        self.poll_with(|_| {});
    }

    /// Like [`Reader::poll`], and calls `f` on every accepted sample in arrival order (the
    /// recorder uses this so it never loses a sample to the ring's size).
    pub fn poll_with(&mut self, mut f: impl FnMut(&T)) {
        while let Some(received) = self.receive_one() {
            if let Some(slot) = received {
                f(self.view(slot));
                self.release_evicted();
            }
        }
        self.stats.mirror(self.live);
    }

    /// Takes the next sample off the iceoryx2 queue: `None` when it is empty (or failed),
    /// `Some(Some(slot))` when the sample was accepted into ring slot `slot`, `Some(None)` when
    /// it was rejected (counted, and released at once).
    fn receive_one(&mut self) -> Option<Option<usize>> {
        let sample = match self.subscriber.receive() {
            Ok(Some(s)) => s,
            Ok(None) => return None,
            Err(_) => {
                self.stats.receive_errors += 1;
                return None;
            }
        };
        let mut header = *sample.payload().header();
        if self.stamp_on_receipt {
            header.logical_ns = self.read_time_ns;
            header.flags = flags::VALID;
            // The foreign clock is not ours: a sample is as old as the release that saw it.
            header.origin_ns = monotonic_ns();
            header.publish_ns = header.origin_ns;
        }
        if !self.accept(&header, sample.payload()) {
            return Some(None);
        }
        let slot = self.head;
        self.ring[slot] = Some(Held { sample, header });
        if let Some(log) = self.receipts.as_mut() {
            let stamped = Self::stamped_copy(&mut self.stamped, self.ring[slot].as_ref());
            log.log(stamped);
        }
        self.accepted += 1;
        self.head = (self.head + 1) % self.slots();
        self.len = (self.len + 1).min(self.depth);
        // The slot now at `head` holds the sample that fell out of the ring, if one did: it is
        // released once the new one has been handed out ([`Reader::release_evicted`]), or at
        // the latest when the next sample takes the slot.
        Some(Some(slot))
    }

    /// Releases the sample that last fell out of the ring. Called after a received sample was
    /// handed out, so that the release's write to the publisher's queue is not on the way.
    fn release_evicted(&mut self) {
        self.ring[self.head] = None;
    }

    /// Validates one received sample (its header as this reader sees it, then the payload in
    /// place) and counts it; true when it is fit to become the newest.
    fn accept(&mut self, h: &Header, msg: &T) -> bool {
        self.stats.received += 1;
        self.stats
            .count_sequence(&mut self.last_seq, h.seq, self.subsampling);
        let verdict = validate_header(h)
            .and_then(|()| msg.validate_payload())
            .and_then(|()| match self.last_logical {
                Some(prev) if h.logical_ns <= prev && !self.stamp_on_receipt => {
                    Err(Reject::LogicalTimeBackwards {
                        previous_ns: prev,
                        logical_ns: h.logical_ns,
                    })
                }
                _ => Ok(()),
            });
        if let Err(reject) = verdict {
            self.stats.rejected += 1;
            self.stats.last_reject = Some(reject);
            return false;
        }
        self.last_logical = Some(h.logical_ns);
        true
    }

    /// The header of the held sample in ring slot `idx`, as this reader sees it.
    fn header_at(&self, idx: usize) -> &Header {
        &self.ring[idx]
            .as_ref()
            .expect("an occupied ring slot")
            .header
    }

    /// The held sample in ring slot `idx` as this reader hands it out: in place, or (stamped
    /// on receipt) as a copy with its stamped header.
    fn view(&mut self, idx: usize) -> &T {
        if self.stamp_on_receipt {
            Self::stamped_copy(&mut self.stamped, self.ring[idx].as_ref())
        } else {
            self.ring[idx]
                .as_ref()
                .expect("an occupied ring slot")
                .sample
                .payload()
        }
    }

    /// Copies `held` into `scratch` with its stamped header in place.
    fn stamped_copy<'a>(scratch: &'a mut Option<Box<T>>, held: Option<&Held<T>>) -> &'a T {
        let held = held.expect("an occupied ring slot");
        let copy = scratch.get_or_insert_with(Box::default);
        **copy = *held.sample.payload();
        *copy.header_mut() = held.header;
        copy
    }

    /// The newest accepted sample valid at logical time `t` (ns since epoch), after polling,
    /// copied out (use [`Reader::read_ref_at`] for a large payload).
    pub fn read_at(&mut self, t: u64) -> Input<T> {
        let i = self.read_ref_at(t);
        Input {
            value: i.value.copied(),
            age_ns: i.age_ns,
            stale: i.stale,
            fresh: i.fresh,
        }
    }

    /// The newest accepted sample valid at logical time `t`, after polling, where it lies in
    /// shared memory: no copy.
    pub fn read_ref_at(&mut self, t: u64) -> InputRef<'_, T> {
        self.read_time_ns = t;
        self.poll();
        self.await_due(t);
        let best = (0..self.len)
            .map(|i| (self.head + self.slots() - 1 - i) % self.slots())
            .find(|&idx| self.header_at(idx).logical_ns <= t);
        let (age_ns, stale, fresh) = match best {
            None => (u64::MAX, true, false),
            Some(idx) => {
                let h = *self.header_at(idx);
                if let Some(p) = &self.path {
                    p.set(h.origin_ns);
                }
                let age = t - h.logical_ns;
                let key = (h.seq, h.logical_ns);
                let fresh = self.consumed_seq != Some(key);
                if fresh {
                    self.consumed_seq = Some(key);
                    let now = monotonic_ns();
                    self.e2e.record(now.saturating_sub(h.origin_ns));
                }
                (
                    age,
                    age > self.stale_after_ns || h.flags & flags::HOLD != 0,
                    fresh,
                )
            }
        };
        self.stats.count_read(&mut self.was_stale, stale, age_ns);
        self.stats.mirror(self.live);
        InputRef {
            value: best.map(|idx| self.view(idx)),
            age_ns,
            stale,
            fresh,
        }
    }

    /// Queuing read (an ARINC 653 queuing port, where [`Reader::read_at`] is a sampling port):
    /// calls `f` on every accepted sample valid at logical time `t` that no earlier `drain_at`
    /// handed out, oldest first, each exactly once. A sample not yet valid at `t` stops the
    /// drain and is handed out by a later one, so the logical timeline is kept. Samples are
    /// queued by iceoryx2 (open the reader with a buffer that holds a release's worth); an
    /// overflow evicts the oldest and counts as `dropped`. An awaited input
    /// ([`Reader::await_producer`]) first takes what has arrived into the ring and waits for
    /// the sample due at `t`, as a read does (its ring then bounds what a drain can still
    /// hand out after a long stall). No allocation.
    pub fn drain_at(&mut self, t: u64, mut f: impl FnMut(&T)) -> usize {
        if self.due.is_some() {
            self.poll();
            self.await_due(t);
        }
        self.read_time_ns = t;
        let mut handed = 0;
        // Accepted earlier (by a drain that stopped at them, or by `read_at`) and still in the
        // ring; what a `read_at` pushed out of the ring before any drain saw it is lost.
        let oldest = self.accepted - self.len as u64;
        if self.drained < oldest {
            self.stats.dropped += oldest - self.drained;
            self.drained = oldest;
        }
        while self.drained < self.accepted {
            let back = (self.accepted - self.drained) as usize;
            let idx = (self.head + self.slots() - back) % self.slots();
            if self.header_at(idx).logical_ns > t {
                self.stats.mirror(self.live);
                return handed;
            }
            self.hand_out(idx, &mut f);
            handed += 1;
        }
        while let Some(received) = self.receive_one() {
            let Some(slot) = received else { continue };
            if self.header_at(slot).logical_ns > t {
                self.release_evicted();
                break;
            }
            self.hand_out(slot, &mut f);
            self.release_evicted();
            handed += 1;
        }
        self.stats.mirror(self.live);
        handed
    }

    /// Hands the ring's sample at `idx` to a drain's consumer: it is consumed.
    fn hand_out(&mut self, idx: usize, f: &mut impl FnMut(&T)) {
        let h = *self.header_at(idx);
        self.consumed_seq = Some((h.seq, h.logical_ns));
        self.e2e.record(monotonic_ns().saturating_sub(h.origin_ns));
        if let Some(p) = &self.path {
            p.set(h.origin_ns);
        }
        f(self.view(idx));
        self.drained += 1;
    }

    /// This reader's counters so far.
    pub fn stats(&self) -> ReaderStats {
        self.stats
    }

    /// End-to-end latency (`origin_ns` → first consumption) of the samples this reader consumed.
    pub fn e2e(&self) -> &LatencyHistogram {
        &self.e2e
    }
}

#[cfg(test)]
mod tests {
    use super::ProducerTimeline;

    /// The sample due at a read is the producer's newest release whose LET has ended.
    #[test]
    fn the_due_sample_is_the_newest_whose_let_has_ended() {
        let ms = 1_000_000;
        let p = ProducerTimeline {
            offset_ns: 5 * ms,
            period_ns: 10 * ms,
            let_ns: 3 * ms,
        };
        assert_eq!(p.due_at(7 * ms), None, "nothing is valid before 8 ms");
        assert_eq!(p.due_at(8 * ms), Some(8 * ms));
        assert_eq!(p.due_at(17 * ms), Some(8 * ms));
        assert_eq!(p.due_at(18 * ms), Some(18 * ms));
        assert_eq!(p.due_at(1_000 * ms + 7 * ms), Some(998 * ms));
    }
}
