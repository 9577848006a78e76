//! Typed topics over iceoryx2 shared memory.
//!
//! * **Single writer**: every topic's service is created with `max_publishers = 1`; a second
//!   [`Writer`] is refused with [`BusError::SecondWriter`].
//! * **Latest value, LET reads**: a [`Reader`] drains its iceoryx2 queue into a small fixed ring
//!   of the samples themselves (held, not copied: `reader.rs`) and answers "the newest valid
//!   sample whose `logical_ns` ≤ t" ([`Reader::read_at`], or [`Reader::read_ref_at`] in place),
//!   so a consumer sees exactly what the logical timeline allows, however early the producer ran.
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
mod reader;
mod receipt;
pub use domain::{user_root, Domain, DomainError};
pub use lanes::{LaneStats, Lanes, LANE_NAMES};
pub use port_report::PortReport;
pub(crate) use raw::write_header;
pub use raw::{header_of, RawInput, RawReader, RawWriter};
pub use reader::{Input, InputRef, ProducerTimeline, Reader};
pub use receipt::{is_receipt_topic, receipt_topic, ReceiptLog};
pub use stats::{ReaderStats, WriterStats};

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
    /// Readers' ring of accepted samples (must hold every sample between two releases of a
    /// 10× slower consumer plus the not-yet-valid ones).
    pub const RING: usize = 32;
    /// Shared memory a topic's publisher may set aside for its samples: every subscriber's
    /// queue and held samples, the history and the publisher's loans. Payloads up to about
    /// 29 KiB get the full depths above within it; larger ones shallower queues and rings.
    pub const SEGMENT_BUDGET_BYTES: usize = 64 << 20;

    /// The depths of a topic, by its payload's size ([`depth`]).
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub struct Depth {
        /// The largest queue a subscriber may ask for.
        pub max_buffer: usize,
        /// Accepted samples a reader holds for LET reads.
        pub ring: usize,
    }

    impl Depth {
        /// Samples a subscriber may hold at once: its ring, the one that last fell out of it
        /// (released once the new one is handed out) and the one being received.
        pub const fn borrowed(&self) -> usize {
            self.ring + 2
        }
    }

    /// The depths of a topic whose payload is `bytes` long: [`MAX_BUFFER`] and [`RING`] while
    /// [`MAX_SUBSCRIBERS`] subscribers' worth fits [`SEGMENT_BUDGET_BYTES`]; past that, what
    /// fits, a quarter of it for the ring, never below 2 each (a 1 MiB frame: a queue of 4,
    /// a ring of 2).
    pub const fn depth(bytes: usize) -> Depth {
        let bytes = if bytes == 0 { 1 } else { bytes };
        let per_subscriber = SEGMENT_BUDGET_BYTES / (MAX_SUBSCRIBERS * bytes);
        if per_subscriber >= MAX_BUFFER + RING + 2 {
            return Depth {
                max_buffer: MAX_BUFFER,
                ring: RING,
            };
        }
        let ring = clamp(per_subscriber / 4, 2, RING);
        let max_buffer = clamp(per_subscriber.saturating_sub(ring + 2), 2, MAX_BUFFER);
        Depth { max_buffer, ring }
    }

    const fn clamp(v: usize, lo: usize, hi: usize) -> usize {
        if v < lo {
            lo
        } else if v > hi {
            hi
        } else {
            v
        }
    }
}

/// Applies the QoS every topic is created and opened with (typed and raw ports alike).
/// Applies the QoS every topic is created and opened with (typed and raw ports alike), for a
/// payload of `bytes`.
pub(crate) fn with_qos<P, H>(
    b: iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service>,
    bytes: usize,
) -> iceoryx2::service::builder::publish_subscribe::Builder<P, H, ipc::Service>
where
    P: core::fmt::Debug + iceoryx2::prelude::IceoryxSend + ?Sized,
    H: core::fmt::Debug + ZeroCopySend,
{
    let depth = qos::depth(bytes);
    b.max_publishers(1)
        .max_subscribers(qos::MAX_SUBSCRIBERS)
        .max_nodes(qos::MAX_NODES)
        .history_size(qos::HISTORY)
        .subscriber_max_buffer_size(depth.max_buffer)
        .subscriber_max_borrowed_samples(depth.borrowed())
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
        with_qos(
            self.node.service_builder(&name).publish_subscribe::<T>(),
            core::mem::size_of::<T>(),
        )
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
            .buffer_size(buffer.min(qos::depth(core::mem::size_of::<T>()).max_buffer))
            .history_request(qos::HISTORY)
            .create()
            .map_err(|e| BusError::Port {
                topic: topic.into(),
                port: "reader",
                reason: format!("{e:?}"),
            })?;
        Ok(Reader::new(topic, subscriber, service, stale_after_ns))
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
        self.stamp_and_check(&mut msg)?;
        self.send_unchecked(msg)
    }

    /// Stamps the header of `msg` (seq, publish time, VALID, the chain's origin), validates
    /// it, and corrupts it when an injected fault says so.
    fn stamp_and_check(&mut self, msg: &mut T) -> Result<(), BusError> {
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
            corrupt(msg);
        }
        Ok(())
    }

    /// Like [`Writer::publish`], with the message built in place in shared memory: the loaned
    /// sample starts as `T::default()` and `fill` writes it (for a large payload, where
    /// building it on the stack and copying it in would cost a memcpy). Stamped, validated and
    /// corrupted (when a fault says so) as `publish` does; a refused sample is not sent.
    pub fn publish_with(&mut self, fill: impl FnOnce(&mut T)) -> Result<(), BusError> {
        let mut sample = self.loan(T::default())?;
        fill(sample.payload_mut());
        self.stamp_and_check(sample.payload_mut())?;
        self.send(sample)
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
        let sample = self.loan(msg)?;
        self.send(sample)
    }

    /// A loaned sample of shared memory holding `msg`.
    fn loan(
        &self,
        msg: T,
    ) -> Result<iceoryx2::sample_mut::SampleMut<ipc::Service, T, ()>, BusError> {
        let sample = self.publisher.loan_uninit().map_err(|e| BusError::Send {
            topic: self.topic.clone(),
            reason: format!("{e:?}"),
        })?;
        Ok(sample.write_payload(msg))
    }

    /// Sends a loaned sample and counts it.
    fn send(
        &mut self,
        sample: iceoryx2::sample_mut::SampleMut<ipc::Service, T, ()>,
    ) -> Result<(), BusError> {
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
