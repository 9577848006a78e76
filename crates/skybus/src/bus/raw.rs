//! Untyped topic ports: a topic opened by its [`MessageLayout`] alone, for infrastructure that
//! cannot know a user's Rust types at compile time — the recorder, gateways, replay.
//!
//! The bytes are exactly what a typed port sends (iceoryx2's custom-payload path, the one its own
//! language bindings use), so a raw reader sees a typed writer's samples and a typed reader
//! accepts a raw writer's. Every skybus message begins with its [`Header`], which is how these
//! ports stamp and read sequence numbers and logical time without knowing the payload.

use super::{qos, service_name, BusError, ReaderStats, WriterStats};
use crate::msg::{flags, Header, MessageLayout, Scalar};
use crate::time::monotonic_ns;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use iceoryx2::service::marker::{CustomHeaderMarker, CustomPayloadMarker};
use iceoryx2::service::static_config::message_type_details::{TypeDetail, TypeVariant};

type RawFactory<H> = iceoryx2::service::port_factory::publish_subscribe::PortFactory<
    ipc::Service,
    [CustomPayloadMarker],
    H,
>;

fn payload_detail(topic: &str, layout: &MessageLayout) -> Result<TypeDetail, BusError> {
    if layout.size < core::mem::size_of::<Header>() {
        return Err(BusError::Service {
            topic: topic.into(),
            reason: format!(
                "`{}` is {} bytes, smaller than the {}-byte header every message starts with",
                layout.type_name,
                layout.size,
                core::mem::size_of::<Header>()
            ),
        });
    }
    TypeDetail::__internal_new_from_parts(
        TypeVariant::FixedSize,
        &layout.type_name,
        layout.size,
        layout.align,
    )
    .map_err(|e| BusError::Service {
        topic: topic.into(),
        reason: format!("type name `{}`: {e:?}", layout.type_name),
    })
}

fn name(topic: &str) -> Result<ServiceName, BusError> {
    ServiceName::new(&service_name(topic)).map_err(|e| BusError::BadName {
        topic: topic.into(),
        reason: format!("{e:?}"),
    })
}

/// Reads the header at the start of a message's bytes.
pub fn header_of(bytes: &[u8]) -> Header {
    assert!(bytes.len() >= core::mem::size_of::<Header>());
    // SAFETY: length checked; Header is plain old data; read_unaligned needs no alignment.
    unsafe { core::ptr::read_unaligned(bytes.as_ptr() as *const Header) }
}

pub(crate) fn write_header(bytes: &mut [u8], h: &Header) {
    assert!(bytes.len() >= core::mem::size_of::<Header>());
    // SAFETY: as above.
    unsafe { core::ptr::write_unaligned(bytes.as_mut_ptr() as *mut Header, *h) }
}

/// A reader of any topic, delivering each sample's header and bytes. It validates the header
/// (flags, origin before publish) and that every float field is finite; range limits belong to
/// the typed readers that know them.
pub struct RawReader {
    topic: String,
    layout: MessageLayout,
    names: Vec<&'static str>,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [CustomPayloadMarker], ()>,
    _service: RawFactory<()>,
    last_seq: Option<u64>,
    last_logical: Option<u64>,
    /// Samples may share a logical time (a consumer's receipts: two foreign samples seen at
    /// one release); it still may not go backwards.
    equal_logical_ok: bool,
    /// Accepted samples for LET reads: `ring_depth` (`qos::depth(layout.size).ring`) messages
    /// of the layout's size, and headers. (Copies: a raw reader serves the recorder and
    /// layout-only consumers, which write or look at every byte anyway.)
    ring: Vec<u8>,
    ring_headers: [Header; qos::RING],
    ring_depth: usize,
    ring_len: usize,
    ring_head: usize,
    consumed: Option<(u64, u64)>,
    stale_after_ns: u64,
    was_stale: bool,
    stats: ReaderStats,
    live: Option<&'static crate::status::PortSlot>,
}

/// What a task sees of a raw input at its release (see [`super::Input`]).
#[derive(Debug, Clone, Copy)]
pub struct RawInput<'a> {
    /// The newest accepted sample with `logical_ns ≤ t`: header and bytes.
    pub value: Option<(Header, &'a [u8])>,
    /// `t − logical_ns` of the value (u64::MAX when there is none).
    pub age_ns: u64,
    /// No value, or the value is older than the reader's stale limit, or its producer was
    /// holding (flag HOLD).
    pub stale: bool,
    /// This sample was not returned by an earlier `read_at` (first consumption).
    pub fresh: bool,
}

impl super::Bus {
    fn raw_service(&self, topic: &str, layout: &MessageLayout) -> Result<RawFactory<()>, BusError> {
        let detail = payload_detail(topic, layout)?;
        // SAFETY: `detail` describes the fixed-size message every port of this topic exchanges;
        // iceoryx2 refuses to open the service if an existing one says otherwise.
        super::with_qos(
            unsafe {
                self.node
                    .service_builder(&name(topic)?)
                    .publish_subscribe::<[CustomPayloadMarker]>()
                    .__internal_set_payload_type_details(&detail)
            },
            layout.size,
        )
        .open_or_create()
        .map_err(|e| BusError::Service {
            topic: topic.into(),
            reason: format!("{e:?}"),
        })
    }

    /// A reader of `topic`, whose messages have `layout`.
    pub fn raw_reader(
        &self,
        topic: &str,
        layout: &MessageLayout,
        buffer: usize,
    ) -> Result<RawReader, BusError> {
        let service = self.raw_service(topic, layout)?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer.min(qos::depth(layout.size).max_buffer))
            .history_request(qos::HISTORY)
            .create()
            .map_err(|e| BusError::Port {
                topic: topic.into(),
                port: "raw reader",
                reason: format!("{e:?}"),
            })?;
        Ok(RawReader {
            topic: topic.into(),
            layout: layout.clone(),
            names: static_names(layout),
            subscriber,
            _service: service,
            last_seq: None,
            last_logical: None,
            equal_logical_ok: false,
            ring: vec![0; qos::depth(layout.size).ring * layout.size],
            ring_headers: [Header::default(); qos::RING],
            ring_depth: qos::depth(layout.size).ring,
            ring_len: 0,
            ring_head: 0,
            consumed: None,
            stale_after_ns: u64::MAX,
            was_stale: false,
            stats: ReaderStats::default(),
            live: crate::status::claim_port(topic, false),
        })
    }

    /// The single writer of `topic`, whose messages have `layout`.
    pub fn raw_writer(&self, topic: &str, layout: &MessageLayout) -> Result<RawWriter, BusError> {
        let detail = payload_detail(topic, layout)?;
        let unit = TypeDetail::new::<()>(TypeVariant::FixedSize);
        // SAFETY: as in `raw_service`; the user header is declared as the `()` every typed port
        // uses, so typed and raw ports open the same service.
        let service = super::with_qos(
            unsafe {
                self.node
                    .service_builder(&name(topic)?)
                    .publish_subscribe::<[CustomPayloadMarker]>()
                    .user_header::<CustomHeaderMarker>()
                    .__internal_set_user_header_type_details(&unit)
                    .__internal_set_payload_type_details(&detail)
            },
            layout.size,
        )
        .open_or_create()
        .map_err(|e| BusError::Service {
            topic: topic.into(),
            reason: format!("{e:?}"),
        })?;
        let publisher = service
            .publisher_builder()
            .create()
            .map_err(|e| super::writer_error(topic, "raw writer", e))?;
        Ok(RawWriter {
            topic: topic.into(),
            layout: layout.clone(),
            names: static_names(layout),
            publisher,
            _service: service,
            seq: 0,
            stats: WriterStats::default(),
            live: crate::status::claim_port(topic, true),
        })
    }
}

/// Why a message's bytes are not fit to fly, judged from its layout alone.
fn check_bytes(
    layout: &MessageLayout,
    names: &[&'static str],
    bytes: &[u8],
) -> Result<(), crate::msg::Reject> {
    let h = header_of(bytes);
    if h.flags & !flags::KNOWN != 0 || h.flags & flags::VALID == 0 {
        return Err(crate::msg::Reject::BadFlags { flags: h.flags });
    }
    if h.origin_ns > h.publish_ns {
        return Err(crate::msg::Reject::OriginAfterPublish {
            origin_ns: h.origin_ns,
            publish_ns: h.publish_ns,
        });
    }
    for (f, name) in layout.fields.iter().zip(names) {
        if !matches!(f.ty.scalar, Scalar::F32 | Scalar::F64) {
            continue;
        }
        for i in 0..f.ty.len {
            let v =
                f.ty.scalar
                    .read(bytes, f.offset + i * f.ty.scalar.size(), false);
            if !v.is_finite() {
                return Err(crate::msg::Reject::NonFinite { field: name });
            }
        }
    }
    Ok(())
}

/// `Reject` names fields with `&'static str`, and a layout's names are owned: a raw port interns
/// its layout's names once, when it is created (never on the hot path).
fn static_names(layout: &MessageLayout) -> Vec<&'static str> {
    layout
        .fields
        .iter()
        .map(|f| &*Box::leak(f.name.clone().into_boxed_str()))
        .collect()
}

impl RawReader {
    /// The topic this reader reads.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The layout of the topic's messages.
    pub fn layout(&self) -> &MessageLayout {
        &self.layout
    }

    /// The input counts as stale when its newest usable sample is older than this.
    pub fn set_stale_after(&mut self, ns: u64) {
        self.stale_after_ns = ns;
    }

    /// Drains the queue into the LET ring (no allocation).
    pub fn poll(&mut self) {
        self.poll_with(|_, _| {});
    }

    /// Accepts samples that share a logical time (never one that goes back): what a reader of
    /// a consumer's receipts ([`super::ReceiptLog`]) needs, as two foreign samples seen at one
    /// release carry that release's time.
    pub fn accept_equal_logical_times(&mut self) {
        self.equal_logical_ok = true;
    }

    /// The newest accepted sample valid at logical time `t`, after polling.
    pub fn read_at(&mut self, t: u64) -> RawInput<'_> {
        self.poll();
        let size = self.layout.size;
        let found = (0..self.ring_len)
            .map(|i| (self.ring_head + self.ring_depth - 1 - i) % self.ring_depth)
            .find(|&idx| self.ring_headers[idx].logical_ns <= t);
        let (value, age_ns, stale, fresh) = match found {
            None => (None, u64::MAX, true, false),
            Some(idx) => {
                let h = self.ring_headers[idx];
                let key = (h.seq, h.logical_ns);
                let fresh = self.consumed != Some(key);
                self.consumed = Some(key);
                let age = t - h.logical_ns;
                let stale = age > self.stale_after_ns || h.flags & flags::HOLD != 0;
                (
                    Some((h, &self.ring[idx * size..(idx + 1) * size])),
                    age,
                    stale,
                    fresh,
                )
            }
        };
        self.stats.count_read(&mut self.was_stale, stale, age_ns);
        self.stats.mirror(self.live);
        RawInput {
            value,
            age_ns,
            stale,
            fresh,
        }
    }

    /// Drains the queue, calling `f` with each accepted sample's header and bytes in arrival
    /// order (and keeping it for [`RawReader::read_at`]). Samples whose header or float fields
    /// are invalid, or whose logical time does not move forward, are counted, never delivered.
    pub fn poll_with(&mut self, mut f: impl FnMut(&Header, &[u8])) {
        loop {
            let sample = match self.subscriber.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(_) => {
                    self.stats.receive_errors += 1;
                    break;
                }
            };
            let payload = sample.payload();
            // SAFETY: a custom payload is a byte slice of the message's size.
            let bytes = unsafe {
                core::slice::from_raw_parts(payload.as_ptr() as *const u8, payload.len())
            };
            self.stats.received += 1;
            if bytes.len() != self.layout.size {
                self.stats.rejected += 1;
                continue;
            }
            let h = header_of(bytes);
            self.stats.count_sequence(&mut self.last_seq, h.seq, false);
            let verdict = check_bytes(&self.layout, &self.names, bytes).and_then(|()| {
                match self.last_logical {
                    Some(prev)
                        if h.logical_ns < prev
                            || (h.logical_ns == prev && !self.equal_logical_ok) =>
                    {
                        Err(crate::msg::Reject::LogicalTimeBackwards {
                            previous_ns: prev,
                            logical_ns: h.logical_ns,
                        })
                    }
                    _ => Ok(()),
                }
            });
            if let Err(reject) = verdict {
                self.stats.rejected += 1;
                self.stats.last_reject = Some(reject);
                continue;
            }
            self.last_logical = Some(h.logical_ns);
            let size = self.layout.size;
            let at = self.ring_head * size;
            self.ring[at..at + size].copy_from_slice(bytes);
            self.ring_headers[self.ring_head] = h;
            self.ring_head = (self.ring_head + 1) % self.ring_depth;
            self.ring_len = (self.ring_len + 1).min(self.ring_depth);
            f(&h, bytes);
        }
        self.stats.mirror(self.live);
    }

    /// This reader's counters so far.
    pub fn stats(&self) -> ReaderStats {
        self.stats
    }
}

/// The single writer of a topic, sending bytes laid out as its [`MessageLayout`] says.
pub struct RawWriter {
    topic: String,
    layout: MessageLayout,
    names: Vec<&'static str>,
    publisher: iceoryx2::port::publisher::Publisher<
        ipc::Service,
        [CustomPayloadMarker],
        CustomHeaderMarker,
    >,
    _service: RawFactory<CustomHeaderMarker>,
    seq: u64,
    stats: WriterStats,
    live: Option<&'static crate::status::PortSlot>,
}

impl RawWriter {
    /// The topic this writer publishes.
    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The layout of the topic's messages.
    pub fn layout(&self) -> &MessageLayout {
        &self.layout
    }

    /// See [`super::Writer::connect`].
    pub fn connect(&self) {
        let _ = self.publisher.update_connections();
    }

    /// Stamps the header in `bytes` (seq, publish time, VALID), checks it as a raw reader would
    /// and sends a copy. The caller sets `logical_ns` and `origin_ns`.
    pub fn publish(&mut self, bytes: &mut [u8]) -> Result<(), BusError> {
        if bytes.len() != self.layout.size {
            self.stats.refused += 1;
            return Err(BusError::Send {
                topic: self.topic.clone(),
                reason: format!(
                    "{} bytes given for `{}` of {} bytes",
                    bytes.len(),
                    self.layout.type_name,
                    self.layout.size
                ),
            });
        }
        let mut h = header_of(bytes);
        h.seq = self.seq;
        h.publish_ns = monotonic_ns();
        h.flags |= flags::VALID;
        write_header(bytes, &h);
        if let Err(reject) = check_bytes(&self.layout, &self.names, bytes) {
            self.stats.refused += 1;
            self.stats.mirror(self.live);
            return Err(BusError::Refused {
                topic: self.topic.clone(),
                reject,
            });
        }
        // SAFETY: one element of the fixed-size payload type, as the service declares.
        let mut sample =
            unsafe { self.publisher.loan_custom_payload(1) }.map_err(|e| BusError::Send {
                topic: self.topic.clone(),
                reason: format!("{e:?}"),
            })?;
        let dst = sample.payload_mut();
        assert_eq!(dst.len(), bytes.len());
        // SAFETY: `dst` is `bytes.len()` bytes of loaned shared memory.
        unsafe {
            core::ptr::copy_nonoverlapping(
                bytes.as_ptr(),
                dst.as_mut_ptr() as *mut u8,
                bytes.len(),
            );
        }
        // SAFETY: every byte was written above.
        let sample = unsafe { sample.assume_init() };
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
