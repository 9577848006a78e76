//! `skybus-zenoh-gateway`: the `zenoh-gateway` task kind, on skybus's public service API.
//!
//! It bridges topics between boxes over Eclipse Zenoh without putting Zenoh on a real-time
//! path: the task thread only moves fixed-size frames through lock-free queues
//! ([`ArrayQueue`]), and a normal-priority I/O thread owns the Zenoh session.
//!
//! * **Out** (an input port of the task, `key = "…"`): at each release the sample valid at the
//!   release's logical time, if new, becomes one frame and is put on the key.
//! * **In** (an output port): every frame received on the key is checked (magic, layout, single
//!   writer, logical time) and published at the gateway's next release with its header's
//!   logical and origin times preserved, mapped onto this box's timeline by the two boxes'
//!   epochs on CLOCK_REALTIME (the same instant when both runs were given the same
//!   `--epoch-realtime`). A remote side that goes quiet publishes nothing, so the topic goes
//!   stale after the port's `stale_after_ms` and consumers hold.
//!
//! A frame is a 48-byte head — magic `SKYBUSZ1`, the writer's id, the layout's id, the sender's
//! epoch, publish time and the sample's origin (CLOCK_REALTIME ns) — and the message bytes as
//! the bus lays them out (little-endian, header first).

use crossbeam_queue::ArrayQueue;
use serde::Deserialize;
use skybus::bus::{header_of, PortReport, RawReader, RawWriter};
use skybus::component::{Context, Kind, Registry};
use skybus::config::PortInfo;
use skybus::exec::{Release, Task};
use skybus::metrics::LatencyHistogram;
use skybus::msg::{Header, MessageLayout};
use std::collections::BTreeMap;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Duration;
use zenoh::Wait;

pub const MAGIC: [u8; 8] = *b"SKYBUSZ1";
pub const HEAD: usize = 48;
/// The largest message a frame carries.
pub const MAX_MESSAGE: usize = 4096;
/// Frames queued per port between the task and the I/O thread.
const QUEUE: usize = 64;

fn main() -> ExitCode {
    Registry::new()
        .kind(
            Kind::new("zenoh-gateway", ZenohGateway::build)
                .declared_ports()
                .boundary(),
        )
        .main()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Zenoh mode: "peer" (default) or "client".
    #[serde(default = "peer")]
    mode: String,
    /// Endpoints to listen on, e.g. "tcp/10.0.0.1:7447".
    #[serde(default)]
    listen: Vec<String>,
    /// Endpoints to connect to (retried until they answer).
    #[serde(default)]
    connect: Vec<String>,
    ports: BTreeMap<String, PortSpec>,
}

fn peer() -> String {
    "peer".into()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PortSpec {
    #[serde(rename = "type")]
    type_name: String,
    /// The Zenoh key the topic is bridged on.
    key: String,
    /// In ports: how old the newest sample may be before consumers hold (the catalog reads it).
    #[serde(default)]
    stale_after_ms: Option<f64>,
}

/// One frame between the task and the I/O thread (fixed size: no allocation to move it).
#[derive(Clone, Copy)]
struct Frame {
    len: usize,
    /// CLOCK_REALTIME of its arrival (in frames only).
    received_rt: i64,
    bytes: [u8; HEAD + MAX_MESSAGE],
}

impl Frame {
    const EMPTY: Frame = Frame {
        len: 0,
        received_rt: 0,
        bytes: [0; HEAD + MAX_MESSAGE],
    };
}

fn word(b: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(b[i * 8..i * 8 + 8].try_into().unwrap())
}

use skybus::time::realtime_ns;

/// CLOCK_REALTIME − CLOCK_MONOTONIC now (ns).
fn realtime_offset() -> i64 {
    realtime_ns() - skybus::exec::clock::monotonic_ns() as i64
}

/// FNV-1a of a layout's type name, size and field list: both sides must agree on all three.
fn layout_id(l: &MessageLayout) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |s: &[u8]| {
        for &b in s {
            h ^= b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(l.type_name.as_bytes());
    eat(&(l.size as u64).to_le_bytes());
    for f in &l.fields {
        eat(f.name.as_bytes());
        eat(&(f.offset as u64).to_le_bytes());
    }
    h
}

const IN_COUNTERS: [&str; 10] = [
    "accepted",
    "bad_frame",
    "bad_layout",
    "second_writer",
    "before_epoch",
    "backwards",
    "overflow",
    "publish_errors",
    "stale_releases",
    // The last accepted frame again, byte for byte: a restarted sender re-sends the sample
    // iceoryx2's history gives it. Dropped, and not a clock going backwards.
    "duplicates",
];
const OUT_COUNTERS: [&str; 4] = ["sent", "overflow", "put_errors", "stale_releases"];

fn names(port: &str, what: &[&str]) -> Vec<&'static str> {
    what.iter()
        .map(|w| &*Box::leak(format!("{port}.{w}").into_boxed_str()))
        .collect()
}

/// A remote topic published here.
struct Inbound {
    port: String,
    writer: RawWriter,
    layout_id: u64,
    frames: Arc<ArrayQueue<Frame>>,
    overflow: Arc<AtomicU64>,
    msg: Vec<u8>,
    /// The accepted writer: (id, CLOCK_REALTIME of its last frame).
    writer_id: Option<(u64, i64)>,
    stale_after_ns: u64,
    last_logical: Option<u64>,
    last_accept_mono: Option<u64>,
    /// The message bytes of the last accepted frame, as received (to tell a duplicate).
    last_received: Vec<u8>,
    counts: [u64; 10],
    names: Vec<&'static str>,
    hop: LatencyHistogram,
    wait: LatencyHistogram,
}

/// A local topic sent to a key.
struct Outbound {
    reader: RawReader,
    layout_id: u64,
    frames: Arc<ArrayQueue<Frame>>,
    put_errors: Arc<AtomicU64>,
    frame: Frame,
    counts: [u64; 4],
    names: Vec<&'static str>,
}

pub struct ZenohGateway {
    inbound: Vec<Inbound>,
    outbound: Vec<Outbound>,
    writer_id: u64,
    io: std::thread::Thread,
    stop: Arc<AtomicBool>,
}

impl Drop for ZenohGateway {
    fn drop(&mut self) {
        self.stop.store(true, Relaxed);
        self.io.unpark();
    }
}

/// What the I/O thread serves.
struct IoPlan {
    config: zenoh::Config,
    /// (key, frames to put, put error count).
    out: Vec<(String, Arc<ArrayQueue<Frame>>, Arc<AtomicU64>)>,
    /// (key, frames received, overflow count).
    inn: Vec<(String, Arc<ArrayQueue<Frame>>, Arc<AtomicU64>)>,
}

fn quoted(s: &str) -> String {
    format!("{s:?}")
}

fn list(v: &[String]) -> String {
    format!(
        "[{}]",
        v.iter().map(|s| quoted(s)).collect::<Vec<_>>().join(",")
    )
}

fn zenoh_config(p: &Params) -> Result<zenoh::Config, String> {
    if !matches!(p.mode.as_str(), "peer" | "client") {
        return Err(format!(
            "params.mode: `{}` is not \"peer\" or \"client\"",
            p.mode
        ));
    }
    let mut c = zenoh::Config::default();
    for (key, value) in [
        ("mode", quoted(&p.mode)),
        ("listen/endpoints", list(&p.listen)),
        ("connect/endpoints", list(&p.connect)),
        // Explicit endpoints only: no multicast scouting between boxes that did not ask for it.
        ("scouting/multicast/enabled", "false".into()),
        // Do not wait for the other box at start-up; keep trying in the background.
        ("connect/timeout_ms", "0".into()),
        ("connect/exit_on_failure", "false".into()),
        (
            "connect/retry",
            "{ period_init_ms: 100, period_max_ms: 500, period_increase_factor: 2 }".into(),
        ),
    ] {
        c.insert_json5(key, &value)
            .map_err(|e| format!("zenoh config `{key}` = {value}: {e}"))?;
    }
    Ok(c)
}

/// The I/O thread: normal priority, on any CPU, so Zenoh's own runtime threads (spawned from
/// it) never inherit a real-time task's policy or core.
fn io_thread(
    plan: IoPlan,
    stop: Arc<AtomicBool>,
    ready: std::sync::mpsc::Sender<Result<(), String>>,
) {
    skybus::exec::rt::set_normal();
    skybus::exec::rt::unpin();
    let session = match zenoh::open(plan.config).wait() {
        Ok(s) => s,
        Err(e) => {
            let _ = ready.send(Err(format!("cannot open the Zenoh session: {e}")));
            return;
        }
    };
    let mut publishers = Vec::new();
    for (key, frames, errors) in plan.out {
        match session.declare_publisher(key.clone()).wait() {
            Ok(p) => publishers.push((p, frames, errors)),
            Err(e) => {
                let _ = ready.send(Err(format!(
                    "cannot declare a Zenoh publisher on `{key}`: {e}"
                )));
                return;
            }
        }
    }
    let mut subscribers = Vec::new();
    for (key, frames, overflow) in plan.inn {
        let sub = session
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                let payload = sample.payload().to_bytes();
                let mut f = Frame::EMPTY;
                let n = payload.len().min(f.bytes.len());
                f.bytes[..n].copy_from_slice(&payload[..n]);
                // An over-long frame keeps its true length, so the task rejects it.
                f.len = payload.len();
                f.received_rt = realtime_ns();
                if frames.push(f).is_err() {
                    overflow.fetch_add(1, Relaxed);
                }
            })
            .wait();
        match sub {
            Ok(s) => subscribers.push(s),
            Err(e) => {
                let _ = ready.send(Err(format!(
                    "cannot declare a Zenoh subscriber on `{key}`: {e}"
                )));
                return;
            }
        }
    }
    let _ = ready.send(Ok(()));
    while !stop.load(Relaxed) {
        for (p, frames, errors) in &publishers {
            while let Some(f) = frames.pop() {
                if p.put(&f.bytes[..f.len]).wait().is_err() {
                    errors.fetch_add(1, Relaxed);
                }
            }
        }
        std::thread::park_timeout(Duration::from_millis(50));
    }
    drop(subscribers);
    drop(publishers);
    let _ = session.close().wait();
}

impl ZenohGateway {
    fn build(ctx: &mut Context) -> Result<Self, String> {
        let p: Params = ctx.params()?;
        let config = zenoh_config(&p)?;
        let ports = ctx.ports().to_vec();
        for name in p.ports.keys() {
            if !ports.iter().any(|q| &q.name == name) {
                return Err(format!(
                    "params.ports.{name} describes a port that is not wired"
                ));
            }
        }
        let mut inbound = Vec::new();
        let mut outbound = Vec::new();
        let mut io = IoPlan {
            config,
            out: Vec::new(),
            inn: Vec::new(),
        };
        for info in ports {
            let spec = p
                .ports
                .get(&info.name)
                .ok_or_else(|| format!("params.ports.{} is missing", info.name))?;
            check_port(&info, spec)?;
            let frames = Arc::new(ArrayQueue::new(QUEUE));
            let count = Arc::new(AtomicU64::new(0));
            if info.is_input() {
                if spec.stale_after_ms.is_some() {
                    return Err(format!("params.ports.{}.stale_after_ms belongs to ports that bring a remote topic in", info.name));
                }
                io.out
                    .push((spec.key.clone(), frames.clone(), count.clone()));
                outbound.push(Outbound::new(ctx, &info, frames, count)?);
            } else {
                io.inn
                    .push((spec.key.clone(), frames.clone(), count.clone()));
                inbound.push(Inbound::new(ctx, &info, frames, count)?);
            }
        }
        let stop = Arc::new(AtomicBool::new(false));
        let io = start_io(io, stop.clone())?;
        Ok(Self {
            inbound,
            outbound,
            writer_id: writer_id(ctx),
            io,
            stop,
        })
    }
}

/// The port's params agree with its wiring: the same type, a message that fits a frame, and
/// a valid Zenoh key.
fn check_port(info: &PortInfo, spec: &PortSpec) -> Result<(), String> {
    if spec.type_name != info.layout.type_name {
        return Err(format!(
            "params.ports.{}.type: `{}` is not the port's `{}`",
            info.name, spec.type_name, info.layout.type_name
        ));
    }
    if info.layout.size > MAX_MESSAGE {
        return Err(format!("params.ports.{}: a {}-byte message is larger than a frame carries ({MAX_MESSAGE} bytes)", info.name, info.layout.size));
    }
    zenoh::key_expr::KeyExpr::try_from(spec.key.clone()).map_err(|e| {
        format!(
            "params.ports.{}.key: `{}` is not a Zenoh key: {e}",
            info.name, spec.key
        )
    })?;
    Ok(())
}

/// Starts the I/O thread on `io` and waits until its session and keys are declared: the
/// thread's handle, to wake it.
fn start_io(io: IoPlan, stop: Arc<AtomicBool>) -> Result<std::thread::Thread, String> {
    let (tx, rx) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("zenoh-io".into())
        .spawn(move || io_thread(io, stop, tx))
        .map_err(|e| format!("cannot start the Zenoh I/O thread: {e}"))?;
    rx.recv_timeout(Duration::from_secs(20))
        .map_err(|_| "the Zenoh session did not open within 20 s".to_string())??;
    Ok(handle.thread().clone())
}

/// Who writes: this deployment's task, the same across its restarts, different for any
/// other deployment or task publishing on the key.
fn writer_id(ctx: &Context) -> u64 {
    let who = format!("{}/{}", ctx.deployment_name(), ctx.spec().name);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in who.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0100_0000_01b3);
    }
    h | 1
}

impl Outbound {
    /// The local topic of input port `info`, sent through `frames`.
    fn new(
        ctx: &mut Context,
        info: &PortInfo,
        frames: Arc<ArrayQueue<Frame>>,
        put_errors: Arc<AtomicU64>,
    ) -> Result<Self, String> {
        Ok(Outbound {
            reader: ctx.raw_reader(&info.name)?,
            layout_id: layout_id(&info.layout),
            frames,
            put_errors,
            frame: Frame::EMPTY,
            counts: [0; 4],
            names: names(&info.name, &OUT_COUNTERS),
        })
    }

    /// Puts the sample valid at `logical_ns`, if new, on the queue as one frame: whether it
    /// was queued.
    fn send(&mut self, logical_ns: u64, writer_id: u64, c: &Clocks) -> bool {
        self.counts[2] = self.put_errors.load(Relaxed);
        let input = self.reader.read_at(logical_ns);
        if input.stale {
            self.counts[3] += 1;
        }
        let (Some((h, bytes)), true) = (input.value, input.fresh) else {
            return false;
        };
        let f = &mut self.frame;
        f.len = HEAD + bytes.len();
        f.bytes[..8].copy_from_slice(&MAGIC);
        let head = [
            writer_id,
            self.layout_id,
            c.epoch_rt as u64,
            c.now_rt as u64,
            (h.origin_ns as i64 + c.offset) as u64,
        ];
        for (i, w) in head.iter().enumerate() {
            f.bytes[8 + i * 8..16 + i * 8].copy_from_slice(&w.to_le_bytes());
        }
        f.bytes[HEAD..f.len].copy_from_slice(bytes);
        if self.frames.push(*f).is_err() {
            self.counts[1] += 1;
            false
        } else {
            self.counts[0] += 1;
            true
        }
    }
}

impl Inbound {
    /// The remote topic of output port `info`, received through `frames`.
    fn new(
        ctx: &mut Context,
        info: &PortInfo,
        frames: Arc<ArrayQueue<Frame>>,
        overflow: Arc<AtomicU64>,
    ) -> Result<Self, String> {
        Ok(Inbound {
            port: info.name.clone(),
            writer: ctx.raw_writer(&info.name)?,
            layout_id: layout_id(&info.layout),
            frames,
            overflow,
            msg: vec![0; info.layout.size],
            writer_id: None,
            stale_after_ns: info.stale_after_us.unwrap_or(1_000_000) * 1000,
            last_logical: None,
            last_accept_mono: None,
            last_received: vec![0; info.layout.size],
            counts: [0; 10],
            names: names(&info.name, &IN_COUNTERS),
            hop: LatencyHistogram::new(),
            wait: LatencyHistogram::new(),
        })
    }

    /// Publishes every frame received since the last release that passes the checks; counts
    /// a stale release when none did and the last accepted one is older than the stale limit.
    fn receive(&mut self, c: &Clocks) {
        self.counts[6] = self.overflow.load(Relaxed);
        let mut published = false;
        while let Some(f) = self.frames.pop() {
            if let Some(a) = self.admit(&f, c.epoch_rt) {
                published |= self.publish(&f, a, c);
            }
        }
        if !published
            && self
                .last_accept_mono
                .is_none_or(|t| c.now_mono - t > self.stale_after_ns)
        {
            self.counts[8] += 1;
        }
    }

    /// The checks of a received frame (magic and length, layout, single writer, logical time
    /// on this box's timeline, after the last published), each refusal counted.
    fn admit(&mut self, f: &Frame, epoch_rt: i64) -> Option<Admitted> {
        if f.len != HEAD + self.msg.len() || f.bytes[..8] != MAGIC {
            self.counts[1] += 1;
            return None;
        }
        let b = &f.bytes[..f.len];
        let (id, layout, remote_epoch, sent_rt, origin_rt) = (
            word(b, 1),
            word(b, 2),
            word(b, 3) as i64,
            word(b, 4) as i64,
            word(b, 5) as i64,
        );
        if layout != self.layout_id {
            self.counts[2] += 1;
            return None;
        }
        // One writer per key: another is refused while the first is alive (a restart of
        // the first is the same writer); after the first has been quiet beyond the stale
        // limit, another may take over (a standby box).
        match self.writer_id {
            Some((w, last)) if w != id && sent_rt - last < self.stale_after_ns as i64 => {
                self.counts[3] += 1;
                return None;
            }
            _ => self.writer_id = Some((id, sent_rt)),
        }
        let h = header_of(&b[HEAD..]);
        // The sender's logical time on this box's timeline.
        let logical = h.logical_ns as i64 + (remote_epoch - epoch_rt);
        if logical < 0 {
            self.counts[4] += 1;
            return None;
        }
        let logical = logical as u64;
        if self.last_logical.is_some_and(|l| logical <= l) {
            let duplicate =
                self.last_logical == Some(logical) && b[HEAD..] == self.last_received[..];
            self.counts[if duplicate { 9 } else { 5 }] += 1;
            return None;
        }
        Some(Admitted {
            logical,
            header: h,
            sent_rt,
            origin_rt,
        })
    }

    /// Publishes an admitted frame's message with its logical and origin times on this box's
    /// timeline: whether it was published.
    fn publish(&mut self, f: &Frame, a: Admitted, c: &Clocks) -> bool {
        self.msg.copy_from_slice(&f.bytes[HEAD..f.len]);
        let local = Header {
            logical_ns: a.logical,
            origin_ns: (a.origin_rt - c.offset).clamp(0, c.now_mono as i64) as u64,
            flags: a.header.flags,
            ..Default::default()
        };
        // SAFETY: every skybus message starts with its Header.
        unsafe { core::ptr::write_unaligned(self.msg.as_mut_ptr() as *mut Header, local) };
        match self.writer.publish(&mut self.msg) {
            Ok(()) => {
                self.counts[0] += 1;
                self.last_received.copy_from_slice(&f.bytes[HEAD..f.len]);
                self.last_logical = Some(a.logical);
                self.last_accept_mono = Some(c.now_mono);
                self.hop.record((f.received_rt - a.sent_rt).max(0) as u64);
                self.wait.record((c.now_rt - f.received_rt).max(0) as u64);
                true
            }
            Err(_) => {
                self.counts[7] += 1;
                false
            }
        }
    }
}

/// A received frame that passed the checks: its logical time here, its message's header, and
/// its send and origin times (CLOCK_REALTIME ns).
struct Admitted {
    logical: u64,
    header: Header,
    sent_rt: i64,
    origin_rt: i64,
}

/// The clocks of one release.
struct Clocks {
    /// CLOCK_REALTIME − CLOCK_MONOTONIC, ns.
    offset: i64,
    now_mono: u64,
    now_rt: i64,
    /// This box's epoch on CLOCK_REALTIME, as its launcher set it.
    epoch_rt: i64,
}

impl Task for ZenohGateway {
    fn connect(&mut self) {
        for i in &self.inbound {
            i.writer.connect();
        }
    }

    fn warm_up(&mut self) {
        for o in &mut self.outbound {
            o.reader.poll();
        }
    }

    fn step(&mut self, r: &Release) {
        let offset = realtime_offset();
        let now_mono = skybus::exec::clock::monotonic_ns();
        let clocks = Clocks {
            offset,
            now_mono,
            now_rt: now_mono as i64 + offset,
            // This box's epoch on CLOCK_REALTIME, as its launcher set it.
            epoch_rt: skybus::exec::epoch_realtime_ns().unwrap_or(0),
        };
        for port in &mut self.inbound {
            port.receive(&clocks);
        }
        let mut sent = false;
        for port in &mut self.outbound {
            sent |= port.send(r.logical_ns, self.writer_id, &clocks);
        }
        if sent {
            // The hand-off to the I/O thread (one futex wake): the gateway's IPC.
            self.io.unpark();
        }
    }

    fn ports(&self) -> Vec<PortReport> {
        let mut v: Vec<PortReport> = self
            .inbound
            .iter()
            .map(|i| PortReport::of_raw_writer(&i.writer))
            .collect();
        v.extend(
            self.outbound
                .iter()
                .map(|o| PortReport::of_raw_reader(&o.reader)),
        );
        v
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut v = Vec::new();
        for i in &self.inbound {
            let mut c = i.counts;
            c[6] = i.overflow.load(Relaxed);
            v.extend(i.names.iter().copied().zip(c));
        }
        for o in &self.outbound {
            let mut c = o.counts;
            c[2] = o.put_errors.load(Relaxed);
            v.extend(o.names.iter().copied().zip(c));
        }
        v
    }

    fn histograms(&self) -> Vec<(String, LatencyHistogram)> {
        let mut v = Vec::new();
        for i in &self.inbound {
            v.push((format!("{}.hop", i.port), i.hop.clone()));
            v.push((format!("{}.receive_to_publish", i.port), i.wait.clone()));
        }
        v
    }
}
