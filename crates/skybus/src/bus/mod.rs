//! Typed topics over iceoryx2 shared memory.
//!
//! * **Single writer**: every topic's service is created with `max_publishers = 1`; a second
//!   [`Writer`] is refused with [`BusError::SecondWriter`].
//! * **Latest value, LET reads**: a [`Reader`] drains its iceoryx2 queue into a small fixed ring and
//!   answers "the newest valid sample whose `logical_ns` ≤ t" ([`Reader::read_at`]), so a consumer
//!   sees exactly what the logical timeline allows, however early the producer ran.
//! * **Safe overflow + history**: the queue overwrites its oldest entry instead of blocking the
//!   writer; a late subscriber gets the last value from the service's history.
//! * **Validation**: every received payload goes through [`Message::validate`]; rejected samples
//!   are counted per reader and never reach an algorithm. Writers validate too, so a fault inside a
//!   producer is refused before it is flown.
//! * **Stale detection**: [`Input::stale`] says the newest usable sample is older than the topic's
//!   expected period allows.
//! * **Isolation**: every deployment run lives in its own iceoryx2 [`Domain`] (file prefix), so
//!   parallel runs and tests never collide, and [`Domain::remove_leftovers`] clears a killed run.
//!
//! All QoS values live in [`qos`] and are used by every opener, because iceoryx2 fixes a
//! service's QoS at creation and treats openers' values as minimums.
//!
//! Time-triggered tasks poll at their release; they never wait on iceoryx2 events (≈ 14 µs per
//! hop on the reference VM against ≈ 1.3 µs for a polled receive).

mod domain;
mod lanes;
mod stats;

mod port_report;
mod raw;
mod receipt;
pub use domain::{user_root, Domain, DomainError};
pub use lanes::{LaneStats, Lanes, LANE_NAMES};
pub use port_report::PortReport;
pub(crate) use raw::write_header;
pub use raw::{header_of, RawInput, RawReader, RawWriter};
pub use receipt::{is_receipt_topic, receipt_topic, ReceiptLog};
pub use stats::{ReaderStats, WriterStats};

use crate::metrics::LatencyHistogram;
use crate::msg::{flags, Message, Reject};
use crate::time::monotonic_ns;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;

/// The QoS every topic is created and opened with.
pub mod qos {
    /// The largest queue a subscriber may ask for (the recorder uses it).
    pub const MAX_BUFFER: usize = 256;
    /// Queue depth of a task's reader: enough for 10 samples of a 10× faster producer plus slack.
    pub const TASK_BUFFER: usize = 32;
    /// Samples kept for late subscribers.
    pub const HISTORY: usize = 1;
    /// Subscribers a topic's service admits.
    pub const MAX_SUBSCRIBERS: usize = 8;
    /// Nodes that may open a topic's service.
    pub const MAX_NODES: usize = 16;
    /// Readers' local ring of accepted samples (must hold every sample between two releases of a
    /// 10× slower consumer plus the not-yet-valid ones).
    pub const RING: usize = 32;
}

/// A reader's ring storage: `qos::RING` samples plus the receiving slot.
const SLOTS: usize = qos::RING + 1;

/// Applies the QoS every topic is created and opened with (typed and raw ports alike).
pub(crate) fn with_qos<P, H>(
    b: iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service>,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service>
where
    P: core::fmt::Debug + iceoryx2::prelude::IceoryxSend + ?Sized,
    H: core::fmt::Debug + ZeroCopySend,
{
    b.max_publishers(1)
        .max_subscribers(qos::MAX_SUBSCRIBERS)
        .max_nodes(qos::MAX_NODES)
        .history_size(qos::HISTORY)
        .subscriber_max_buffer_size(qos::MAX_BUFFER)
        .enable_safe_overflow(true)
}

/// A second publisher is the single-writer rule at work; anything else is the port's failure.
pub(crate) fn writer_error(
    topic: &str,
    port: &'static str,
    e: iceoryx2::port::publisher::PublisherCreateError,
) -> BusError {
    match e {
        iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
            BusError::SecondWriter {
                topic: topic.into(),
            }
        }
        other => BusError::Port {
            topic: topic.into(),
            port,
            reason: format!("{other:?}"),
        },
    }
}

/// Topics whose writer is to publish corrupted values from a logical time on (`--inject
/// corrupt:TOPIC@S`), set once by the service runtime before its tasks are built.
static CORRUPT: std::sync::OnceLock<Vec<(String, u64)>> = std::sync::OnceLock::new();

/// Plans the `corrupt` faults of this process: (topic, from logical ns).
pub fn plan_corruption(faults: Vec<(String, u64)>) {
    let _ = CORRUPT.set(faults);
}

fn corruption_of(topic: &str) -> Option<u64> {
    CORRUPT
        .get()?
        .iter()
        .find(|(t, _)| t == topic)
        .map(|&(_, at)| at)
}

/// The iceoryx2 service name of a topic (what a foreign participant opens): `skybus/<topic>`.
pub fn service_name(topic: &str) -> String {
    format!("skybus/{topic}")
}

/// Errors of the bus.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The topic does not make a valid iceoryx2 service name.
    #[error("topic `{topic}`: invalid name: {reason}")]
    BadName {
        /// The topic.
        topic: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The iceoryx2 node cannot be created.
    #[error("cannot create iceoryx2 node `{node}`: {reason}")]
    Node {
        /// The node name.
        node: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The topic's iceoryx2 service can be neither opened nor created (e.g. incompatible QoS or
    /// payload type).
    #[error("topic `{topic}`: cannot open or create the service: {reason}")]
    Service {
        /// The topic.
        topic: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The topic already has its one writer.
    #[error("topic `{topic}` already has a writer; skybus topics are single-writer")]
    SecondWriter {
        /// The topic.
        topic: String,
    },
    /// A port cannot be created (for a writer: for another reason than a second writer).
    #[error("topic `{topic}`: cannot create the {port}: {reason}")]
    Port {
        /// The topic.
        topic: String,
        /// Which kind of port (`"writer"`, `"reader"`, `"raw writer"`, `"raw reader"`).
        port: &'static str,
        /// iceoryx2's reason.
        reason: String,
    },
    /// Loaning or sending a sample failed.
    #[error("topic `{topic}`: send failed: {reason}")]
    Send {
        /// The topic.
        topic: String,
        /// iceoryx2's reason.
        reason: String,
    },
    /// The writer refused a sample that fails [`Message::validate`].
    #[error("topic `{topic}`: refused to send an invalid sample: {reject}")]
    Refused {
        /// The topic.
        topic: String,
        /// Why the sample is invalid.
        reject: Reject,
    },
}

/// One process's (or one task thread's) attachment to a domain.
///
/// iceoryx2's `ipc` ports are single-threaded, so every task thread opens its own `Bus`.
pub struct Bus {
    pub(crate) node: Node<ipc::Service>,
    /// The [`PathOrigin`]s of this node's task, by the input topic they carry (see
    /// [`Bus::path_origin`]); filled while the task's ports are opened, never on a release.
    path_origins: std::sync::Mutex<std::collections::BTreeMap<String, PathOrigin>>,
}

/// The origin of the sample a task last read on one input, handed to the writer of the output
/// that continues a declared `[[chain]]` from it: that output then carries the *chain's* origin,
/// so a chain's measured latency follows the declared path, not the oldest input of each stage.
/// One relaxed atomic store per read and one load per send.
#[derive(Debug, Clone, Default)]
pub struct PathOrigin(std::sync::Arc<std::sync::atomic::AtomicU64>);

impl PathOrigin {
    fn set(&self, origin_ns: u64) {
        self.0
            .store(origin_ns, std::sync::atomic::Ordering::Relaxed);
    }

    fn get(&self) -> u64 {
        self.0.load(std::sync::atomic::Ordering::Relaxed)
    }
}

impl Bus {
    /// Opens a node in `domain`. Dead nodes' resources are cleaned up on creation (iceoryx2
    /// default), which is what lets a restarted single writer take its topic back.
    pub fn open(domain: &Domain, node_name: &str) -> Result<Self, BusError> {
        let name = NodeName::new(node_name).map_err(|e| BusError::Node {
            node: node_name.into(),
            reason: format!("{e:?}"),
        })?;
        let node = NodeBuilder::new()
            .name(&name)
            .config(domain.config())
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| BusError::Node {
                node: node_name.into(),
                reason: format!("{e:?}"),
            })?;
        // A restarted writer must not find its dead predecessor's port still registered.
        let _ = node.try_cleanup_dead_nodes();
        Ok(Self {
            node,
            path_origins: Default::default(),
        })
    }

    /// The [`PathOrigin`] of input topic `topic` of this node's task: its reader stores the
    /// origin of what it reads there, the writer that continues a chain from it sends that.
    pub fn path_origin(&self, topic: &str) -> PathOrigin {
        self.path_origins
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .entry(topic.to_string())
            .or_default()
            .clone()
    }

    fn service<T: Message>(
        &self,
        topic: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
        BusError,
    > {
        let name = ServiceName::new(&service_name(topic)).map_err(|e| BusError::BadName {
            topic: topic.into(),
            reason: format!("{e:?}"),
        })?;
        with_qos(self.node.service_builder(&name).publish_subscribe::<T>())
            .open_or_create()
            .map_err(|e| BusError::Service {
                topic: topic.into(),
                reason: format!("{e:?}"),
            })
    }

    /// The single writer of `topic`.
    pub fn writer<T: Message>(&self, topic: &str) -> Result<Writer<T>, BusError> {
        let service = self.service::<T>(topic)?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| writer_error(topic, "writer", e))?;
        Ok(Writer {
            topic: topic.to_string(),
            publisher,
            _service: service,
            seq: 0,
            stats: WriterStats::default(),
            live: crate::status::claim_port(topic, true),
            corrupt_from: corruption_of(topic),
            path: None,
        })
    }

    /// The log of one consumer's receipts of a foreign topic, on the receipt topic `topic`
    /// (see [`receipt_topic`]).
    pub fn receipt_log<T: Message>(&self, topic: &str) -> Result<ReceiptLog<T>, BusError> {
        ReceiptLog::new(self.service::<T>(topic)?, topic)
    }

    /// A reader of `topic` whose producer publishes every `period_ns`; the input counts as stale
    /// when its newest usable sample is older than `stale_after_ns`.
    pub fn reader<T: Message>(
        &self,
        topic: &str,
        stale_after_ns: u64,
        buffer: usize,
    ) -> Result<Reader<T>, BusError> {
        let service = self.service::<T>(topic)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer.min(qos::MAX_BUFFER))
            .history_request(qos::HISTORY)
            .create()
            .map_err(|e| BusError::Port {
                topic: topic.into(),
                port: "reader",
                reason: format!("{e:?}"),
            })?;
        Ok(Reader {
            topic: topic.to_string(),
            subscriber,
            _service: service,
            ring: [T::default(); SLOTS],
            ring_len: 0,
            ring_head: 0,
            last_logical: None,
            last_seq: None,
            consumed_seq: None,
            accepted: 0,
            drained: 0,
            stale_after_ns,
            was_stale: false,
            subsampling: false,
            stamp_on_receipt: false,
            receipts: None,
            read_time_ns: 0,
            stats: ReaderStats::default(),
            e2e: LatencyHistogram::new(),
            live: crate::status::claim_port(topic, false),
            path: None,
        })
    }
}

/// The single writer of a topic.
pub struct Writer<T: Message> {
    topic: String,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, T, ()>,
    _service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    seq: u64,
    stats: WriterStats,
    live: Option<&'static crate::status::PortSlot>,
    /// An injected fault: from this logical time on, samples go out wrong but valid-looking.
    corrupt_from: Option<u64>,
    /// This output continues a declared chain: it carries the chain input's origin.
    path: Option<PathOrigin>,
}

impl<T: Message> Writer<T> {
    /// The topic this writer publishes.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// This output continues a declared chain from the input whose reader holds `origin`: each
    /// sample sent carries that input's origin (what the chain's latency is measured from), in
    /// place of the one the task set.
    pub fn set_path_origin(&mut self, origin: PathOrigin) {
        self.path = Some(origin);
    }

    /// Connects to every subscriber that exists now and delivers history to them. Called once
    /// before the first release so that no connection work happens on the hot path.
    pub fn connect(&self) {
        let _ = self.publisher.update_connections();
    }

    /// Stamps the header (seq, publish time, VALID unless other flags were set), validates and
    /// sends `msg` zero-copy. The caller sets `logical_ns` and `origin_ns`.
    pub fn publish(&mut self, mut msg: T) -> Result<(), BusError> {
        let h = msg.header_mut();
        h.seq = self.seq;
        h.publish_ns = monotonic_ns();
        h.flags |= flags::VALID;
        if let Some(o) = self.path.as_ref().map(PathOrigin::get).filter(|&o| o != 0) {
            h.origin_ns = o;
        }
        if let Err(reject) = msg.validate() {
            self.stats.refused += 1;
            self.stats.mirror(self.live);
            return Err(BusError::Refused {
                topic: self.topic.clone(),
                reject,
            });
        }
        if self
            .corrupt_from
            .is_some_and(|at| msg.header().logical_ns >= at)
        {
            corrupt(&mut msg);
        }
        self.send_unchecked(msg)
    }

    /// Sends without validation: only for fault-injection tests that must put a bad sample on
    /// the wire to prove readers reject it.
    #[doc(hidden)]
    pub fn publish_unvalidated(&mut self, mut msg: T) -> Result<(), BusError> {
        let h = msg.header_mut();
        h.seq = self.seq;
        h.publish_ns = monotonic_ns();
        self.send_unchecked(msg)
    }

    fn send_unchecked(&mut self, msg: T) -> Result<(), BusError> {
        let sample = self.publisher.loan_uninit().map_err(|e| BusError::Send {
            topic: self.topic.clone(),
            reason: format!("{e:?}"),
        })?;
        let sample = sample.write_payload(msg);
        sample.send().map_err(|e| BusError::Send {
            topic: self.topic.clone(),
            reason: format!("{e:?}"),
        })?;
        self.seq += 1;
        self.stats.published += 1;
        self.stats.mirror(self.live);
        Ok(())
    }

    /// This writer's counters so far.
    pub fn stats(&self) -> WriterStats {
        self.stats
    }
}

/// Puts the first payload field 0.001 off (an f64 after the header, as every flight message
/// has): wrong, and still within every validation limit.
fn corrupt<T: Message>(msg: &mut T) {
    let at = core::mem::size_of::<crate::msg::Header>();
    if core::mem::size_of::<T>() >= at + 8 {
        // SAFETY: 8 bytes inside the message, read and written unaligned.
        unsafe {
            let p = (msg as *mut T as *mut u8).add(at) as *mut f64;
            p.write_unaligned(p.read_unaligned() + 1e-3);
        }
    }
}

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

/// A validating, latest-value reader of one topic.
pub struct Reader<T: Message> {
    topic: String,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, T, ()>,
    _service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    /// `qos::RING` accepted samples before `ring_head`, and the slot at `ring_head`, where the
    /// next sample is received and checked before it counts (so a rejected one evicts nothing).
    ring: [T; SLOTS],
    ring_len: usize,
    ring_head: usize,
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
    /// samples are stamped with the logical time of the release that first sees them.
    stamp_on_receipt: bool,
    /// Where every sample stamped on receipt is logged, as stamped (see [`ReceiptLog`]).
    receipts: Option<ReceiptLog<T>>,
    /// Logical time of the current `read_at` (what `stamp_on_receipt` stamps).
    read_time_ns: u64,
    stats: ReaderStats,
    e2e: LatencyHistogram,
    live: Option<&'static crate::status::PortSlot>,
    /// A declared chain continues from this input: the origin of what is read is kept here.
    path: Option<PathOrigin>,
}

impl<T: Message> Reader<T> {
    /// The topic this reader reads.
    pub fn topic(&self) -> &str {
        &self.topic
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
    pub fn set_stamp_on_receipt(&mut self, yes: bool) {
        self.stamp_on_receipt = yes;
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
                f(&self.ring[slot]);
            }
        }
        self.stats.mirror(self.live);
    }

    /// Takes the next sample off the iceoryx2 queue: `None` when it is empty (or failed),
    /// `Some(Some(slot))` when the sample was accepted into ring slot `slot`, `Some(None)` when
    /// it was rejected (counted).
    fn receive_one(&mut self) -> Option<Option<usize>> {
        let sample = match self.subscriber.receive() {
            Ok(Some(s)) => s,
            Ok(None) => return None,
            Err(_) => {
                self.stats.receive_errors += 1;
                return None;
            }
        };
        // One copy, straight into the ring slot; it becomes a sample only if accepted.
        let slot = self.ring_head;
        self.ring[slot] = *sample.payload();
        drop(sample);
        Some(self.accept(slot).then_some(slot))
    }

    /// Validates the sample in ring slot `slot` and, if it is fit, makes it the newest.
    fn accept(&mut self, slot: usize) -> bool {
        self.stats.received += 1;
        let stamp = self.stamp_on_receipt;
        let read_time = self.read_time_ns;
        let msg = &mut self.ring[slot];
        if stamp {
            let h = msg.header_mut();
            h.logical_ns = read_time;
            h.flags = flags::VALID;
            // The foreign clock is not ours: a sample is as old as the release that saw it.
            h.origin_ns = monotonic_ns();
            h.publish_ns = h.origin_ns;
        }
        let h = *msg.header();
        let verdict = msg.validate();
        // Sequence gaps are drops (queue overflow); a reset means the writer restarted.
        match self.last_seq {
            Some(prev) if h.seq > prev + 1 && self.subsampling => {
                self.stats.overwritten += h.seq - prev - 1
            }
            Some(prev) if h.seq > prev + 1 => self.stats.dropped += h.seq - prev - 1,
            Some(prev) if h.seq <= prev => self.stats.writer_restarts += 1,
            _ => {}
        }
        self.last_seq = Some(h.seq);
        let verdict = verdict.and_then(|()| match self.last_logical {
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
        if let Some(log) = &mut self.receipts {
            log.log(&self.ring[slot]);
        }
        self.accepted += 1;
        self.ring_head = (self.ring_head + 1) % SLOTS;
        self.ring_len = (self.ring_len + 1).min(qos::RING);
        true
    }

    /// The newest accepted sample valid at logical time `t` (ns since epoch), after polling.
    pub fn read_at(&mut self, t: u64) -> Input<T> {
        self.read_time_ns = t;
        self.poll();
        // Scan by reference; copy only the sample returned.
        let best: Option<T> = (0..self.ring_len)
            .map(|i| (self.ring_head + SLOTS - 1 - i) % SLOTS)
            .find(|&idx| self.ring[idx].header().logical_ns <= t)
            .map(|idx| self.ring[idx]);
        let (age_ns, stale, fresh) = match best {
            None => (u64::MAX, true, false),
            Some(m) => {
                let h = m.header();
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
        Input {
            value: best,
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
    /// overflow evicts the oldest and counts as `dropped`. No allocation.
    pub fn drain_at(&mut self, t: u64, mut f: impl FnMut(&T)) -> usize {
        self.read_time_ns = t;
        let mut handed = 0;
        // Accepted earlier (by a drain that stopped at them, or by `read_at`) and still in the
        // ring; what a `read_at` pushed out of the ring before any drain saw it is lost.
        let oldest = self.accepted - self.ring_len as u64;
        if self.drained < oldest {
            self.stats.dropped += oldest - self.drained;
            self.drained = oldest;
        }
        while self.drained < self.accepted {
            let back = (self.accepted - self.drained) as usize;
            let idx = (self.ring_head + SLOTS - back) % SLOTS;
            if self.ring[idx].header().logical_ns > t {
                self.stats.mirror(self.live);
                return handed;
            }
            self.hand_out(idx, &mut f);
            handed += 1;
        }
        while let Some(received) = self.receive_one() {
            let Some(slot) = received else { continue };
            if self.ring[slot].header().logical_ns > t {
                break;
            }
            self.hand_out(slot, &mut f);
            handed += 1;
        }
        self.stats.mirror(self.live);
        handed
    }

    /// Hands the ring's sample at `idx` to a drain's consumer: it is consumed.
    fn hand_out(&mut self, idx: usize, f: &mut impl FnMut(&T)) {
        let m = &self.ring[idx];
        let h = m.header();
        self.consumed_seq = Some((h.seq, h.logical_ns));
        self.e2e.record(monotonic_ns().saturating_sub(h.origin_ns));
        if let Some(p) = &self.path {
            p.set(h.origin_ns);
        }
        f(m);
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
