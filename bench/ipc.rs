//! One-way latency between two processes on two cores, skybus against what a user would
//! otherwise pick, in one run: a skybus topic (the full path: validation, LET ring, statistics),
//! raw iceoryx2 polled, iceoryx2 with event wake-up, a Unix-domain datagram socket (blocking and
//! busy-polling), UDP on loopback, and crossbeam between two threads as the in-process floor.
//! Payloads of 64 B, 4 KiB, 64 KiB (a terrain tile) and 1 MiB (a camera frame), back to back (a
//! message every 20 µs, or as fast as the sender builds them) and paced at 1 kHz with the
//! receiver idle between messages; sockets carry the first two only.
//!
//! The sender (this process, CPU 0) builds each message where its transport takes it (in the
//! loaned shared-memory sample for skybus, `Writer::publish_with`, and for raw iceoryx2; on the
//! stack for the others), then stamps CLOCK_MONOTONIC into it and sends; the receiver (a child
//! process, CPU 1; a thread for crossbeam) records `receive − send`, reading the stamp where the
//! sample lies. Both sides are pinned.
//! Receivers that block (event wake-up, sockets) run at SCHED_FIFO 50 when permitted, which is
//! their best case; receivers that busy-poll, and the sender, stay at normal priority: a
//! SCHED_FIFO thread that spins for seconds meets the kernel's RT throttling (95 % of each
//! second by default) and stalls 50 ms, which would be measuring the throttle. Each
//! configuration runs in two rounds interleaved with all the others, so the host's weather falls
//! on all of them alike; ratios come from the same run.
//!
//! `cargo bench --bench ipc [-- --quick] [-- --json]`

use iceoryx2::prelude::*;
use skybus::bus::{qos, Bus, Domain};
use skybus::metrics::LatencyHistogram;
use skybus::time::monotonic_ns;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixDatagram;
use std::process::{Command, Stdio};

skybus::message! {
    #[type_name("bench.Small.v1")]
    /// 64 bytes on the wire.
    pub struct Small {
        pub sent_ns: u64,
        pub pad: [u8; 16],
    }
}

skybus::message! {
    #[type_name("bench.Large.v1")]
    /// 4 KiB on the wire (the padding nested so that it has a `Default`).
    pub struct Large {
        pub sent_ns: u64,
        pub pad: [[u64; 23]; 22],
    }
}

const TRANSPORTS: [&str; 7] = [
    "skybus",
    "iceoryx2-poll",
    "iceoryx2-event",
    "uds-blocking",
    "uds-busy-poll",
    "udp-loopback",
    "crossbeam-threads",
];
const WARMUP: u64 = 200;
const STOP: u64 = u64::MAX;

skybus::message! {
    #[type_name("bench.Tile.v1")]
    /// 64 KiB on the wire (a terrain tile).
    pub struct Tile {
        pub sent_ns: u64,
        pub pad: [[[u64; 31]; 11]; 24],
        pub pad2: [u64; 2],
    }
}

skybus::message! {
    #[type_name("bench.Frame.v1")]
    /// 1 MiB on the wire (a camera frame).
    pub struct Frame {
        pub sent_ns: u64,
        pub pad: [[[[u64; 32]; 32]; 32]; 3],
        pub pad2: [[[u64; 32]; 32]; 31],
        pub pad3: [[u64; 32]; 31],
        pub pad4: [u64; 26],
    }
}

trait Msg: skybus::msg::Message + Send + 'static {
    const BYTES: usize;
    fn sent_ns_mut(&mut self) -> &mut u64;
    fn sent(&self) -> u64;
    /// Stamps the logical time, and the send time as late as the payload allows: now.
    fn stamp(&mut self, stop: bool, logical: u64) {
        let sent = if stop { STOP } else { monotonic_ns() };
        *self.sent_ns_mut() = sent;
        self.header_mut().logical_ns = logical;
        if !stop {
            self.header_mut().origin_ns = sent;
        }
    }
    /// A message built on the stack (for transports that copy it in).
    fn stamped(stop: bool, logical: u64) -> Self {
        let mut m = Self::default();
        m.stamp(stop, logical);
        m
    }
}
macro_rules! msg {
    ($($t:ty => $b:expr),*) => {$(
        impl Msg for $t {
            const BYTES: usize = $b;
            fn sent_ns_mut(&mut self) -> &mut u64 {
                &mut self.sent_ns
            }
            fn sent(&self) -> u64 {
                self.sent_ns
            }
        }
        const _: () = assert!(core::mem::size_of::<$t>() == $b);
    )*};
}
msg!(Small => 64, Large => 4096, Tile => 64 << 10, Frame => 1 << 20);

/// Payload sizes, bytes: every transport carries the first two; sockets are left out of the
/// larger ones (a UDP datagram ends at 65 507 bytes, and a Unix datagram of 1 MiB exceeds the
/// default socket buffer), where the choice is shared memory or nothing.
const PAYLOADS: [usize; 4] = [64, 4096, 64 << 10, 1 << 20];

fn carries(transport: &str, bytes: usize) -> bool {
    bytes <= 4096
        || matches!(
            transport,
            "skybus" | "iceoryx2-poll" | "iceoryx2-event" | "crossbeam-threads"
        )
}

/// Pins to `core`; SCHED_FIFO 50 only for a thread that blocks between messages.
fn realtime(core: usize, blocks: bool) {
    skybus::exec::rt::pin_to_core(core);
    if blocks {
        let _ = skybus::exec::rt::set_fifo(50);
    }
}

fn bytes_of<M: Msg>(m: &M) -> &[u8] {
    // SAFETY: plain old data.
    unsafe { std::slice::from_raw_parts(m as *const M as *const u8, M::BYTES) }
}

fn sent_of(bytes: &[u8]) -> u64 {
    // The send stamp follows the 40-byte header in both message types.
    u64::from_ne_bytes(bytes[40..48].try_into().unwrap())
}

/// Records `now − sent` after the warm-up, until the stop mark.
struct Rec {
    h: LatencyHistogram,
    n: u64,
}
impl Rec {
    fn new() -> Self {
        Self {
            h: LatencyHistogram::new(),
            n: 0,
        }
    }
    /// false at the stop mark.
    fn take(&mut self, sent: u64) -> bool {
        if sent == STOP {
            return false;
        }
        let now = monotonic_ns();
        self.n += 1;
        if self.n > WARMUP {
            self.h.record(now.saturating_sub(sent));
        }
        true
    }
}

fn node(domain: &Domain) -> Node<ipc::Service> {
    NodeBuilder::new()
        .config(domain.config())
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .unwrap()
}

fn raw_service<M: Msg>(
    node: &Node<ipc::Service>,
) -> iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, M, ()> {
    node.service_builder(&ServiceName::new(&format!("bench/raw{}", M::BYTES)).unwrap())
        .publish_subscribe::<M>()
        .subscriber_max_buffer_size(qos::depth(M::BYTES).max_buffer)
        .history_size(0)
        .enable_safe_overflow(true)
        .open_or_create()
        .unwrap()
}

fn event_service(
    node: &Node<ipc::Service>,
) -> iceoryx2::service::port_factory::event::PortFactory<ipc::Service> {
    node.service_builder(&ServiceName::new("bench/event").unwrap())
        .event()
        .open_or_create()
        .unwrap()
}

fn ready(extra: &str) {
    println!("READY {extra}");
    std::io::stdout().flush().unwrap();
}

fn child<M: Msg>(transport: &str, prefix: &str, sock: &str) -> LatencyHistogram {
    realtime(
        1,
        matches!(
            transport,
            "iceoryx2-event" | "uds-blocking" | "udp-loopback"
        ),
    );
    let mut rec = Rec::new();
    match transport {
        "skybus" => {
            let domain = Domain::with_prefix(prefix).unwrap();
            let bus = Bus::open(&domain, "bench.rx").unwrap();
            let mut r = bus
                .reader::<M>("bench.topic", u64::MAX, qos::MAX_BUFFER)
                .unwrap();
            ready("");
            let mut go = true;
            while go {
                r.poll_with(|m| go &= rec.take(m.sent()));
            }
        }
        "iceoryx2-poll" | "iceoryx2-event" => {
            let domain = Domain::with_prefix(prefix).unwrap();
            let n = node(&domain);
            let svc = raw_service::<M>(&n);
            let sub = svc
                .subscriber_builder()
                .buffer_size(qos::depth(M::BYTES).max_buffer)
                .create()
                .unwrap();
            let ev = event_service(&n);
            let listener = ev.listener_builder().create().unwrap();
            ready("");
            let event = transport == "iceoryx2-event";
            let mut go = true;
            while go {
                if event {
                    let _ = listener.blocking_wait(|_| {});
                }
                while let Ok(Some(s)) = sub.receive() {
                    go &= rec.take(s.payload().sent());
                }
            }
        }
        "uds-blocking" | "uds-busy-poll" => {
            let s = UnixDatagram::bind(sock).unwrap();
            let spin = transport == "uds-busy-poll";
            s.set_nonblocking(spin).unwrap();
            ready("");
            let mut buf = vec![0u8; M::BYTES];
            loop {
                match s.recv(&mut buf) {
                    Ok(_) => {
                        if !rec.take(sent_of(&buf)) {
                            break;
                        }
                    }
                    Err(_) if spin => {}
                    Err(e) => panic!("{e}"),
                }
            }
            let _ = std::fs::remove_file(sock);
        }
        "udp-loopback" => {
            let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            ready(&s.local_addr().unwrap().port().to_string());
            let mut buf = vec![0u8; M::BYTES];
            loop {
                let _ = s.recv(&mut buf).unwrap();
                if !rec.take(sent_of(&buf)) {
                    break;
                }
            }
        }
        other => panic!("no transport {other}"),
    }
    rec.h
}

/// The sending side of one transport: `send(stop, logical)`; each stamps the send time once the
/// payload is built, in shared memory where the transport allows it.
type Sender = Box<dyn FnMut(bool, u64)>;

fn sender<M: Msg>(
    transport: &str,
    domain: &Domain,
    sock: &str,
    port: &str,
) -> (Sender, Box<dyn std::any::Any>) {
    match transport {
        "skybus" => {
            let bus = Bus::open(domain, "bench.tx").unwrap();
            let mut w = bus.writer::<M>("bench.topic").unwrap();
            w.connect();
            (
                Box::new(move |stop, logical| {
                    w.publish_with(|m| m.stamp(stop, logical)).unwrap();
                }),
                Box::new(bus),
            )
        }
        "iceoryx2-poll" | "iceoryx2-event" => {
            use iceoryx2::port::update_connections::UpdateConnections;
            let n = node(domain);
            let svc = raw_service::<M>(&n);
            let p = svc.publisher_builder().create().unwrap();
            let _ = p.update_connections();
            let ev = event_service(&n);
            let notifier = ev.notifier_builder().create().unwrap();
            let event = transport == "iceoryx2-event";
            (
                Box::new(move |stop, logical| {
                    let mut sample = p.loan_uninit().unwrap().write_payload(M::default());
                    sample.payload_mut().stamp(stop, logical);
                    sample.send().unwrap();
                    if event {
                        let _ = notifier.notify();
                    }
                }),
                Box::new((svc, ev, n)),
            )
        }
        "uds-blocking" | "uds-busy-poll" => {
            let s = UnixDatagram::unbound().unwrap();
            let to = sock.to_string();
            (
                Box::new(move |stop, logical| {
                    let m = M::stamped(stop, logical);
                    s.send_to(bytes_of(&m), &to).unwrap();
                }),
                Box::new(()),
            )
        }
        "udp-loopback" => {
            let s = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
            let to = format!("127.0.0.1:{port}");
            (
                Box::new(move |stop, logical| {
                    let m = M::stamped(stop, logical);
                    s.send_to(bytes_of(&m), &to).unwrap();
                }),
                Box::new(()),
            )
        }
        other => panic!("no transport {other}"),
    }
}

/// Waits for `t` (paced: absolute sleep; back to back: spin).
fn wait_until(t: u64, paced: bool) {
    if paced {
        skybus::time::sleep_until(t);
    } else {
        while monotonic_ns() < t {
            std::hint::spin_loop();
        }
    }
}

fn run_one<M: Msg>(transport: &str, paced: bool, samples: u64) -> LatencyHistogram {
    let gap = if paced { 1_000_000 } else { 20_000 };
    if transport == "crossbeam-threads" {
        let (tx, rx) = crossbeam_channel::bounded::<M>(((64 << 20) / M::BYTES).min(1024));
        let h = std::thread::Builder::new()
            .stack_size(16 << 20)
            .spawn(move || {
                realtime(1, false);
                let mut rec = Rec::new();
                loop {
                    match rx.try_recv() {
                        Ok(m) => {
                            if !rec.take(m.sent()) {
                                break;
                            }
                        }
                        Err(crossbeam_channel::TryRecvError::Empty) => std::hint::spin_loop(),
                        Err(_) => break,
                    }
                }
                rec.h
            })
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(20));
        let mut t = monotonic_ns() + 1_000_000;
        for k in 0..samples + WARMUP {
            wait_until(t, paced);
            tx.send(M::stamped(false, k + 1)).unwrap();
            t += gap;
        }
        tx.send(M::stamped(true, samples + WARMUP + 1)).unwrap();
        return h.join().unwrap();
    }
    let domain = Domain::new_for_this_process().unwrap();
    let sock = format!("/tmp/skybus-bench-ipc-{}.sock", std::process::id());
    let _ = std::fs::remove_file(&sock);
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--child",
            transport,
            &M::BYTES.to_string(),
            domain.prefix(),
            &sock,
        ])
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
    let hello = lines.next().unwrap().unwrap();
    let port = hello
        .strip_prefix("READY")
        .expect("READY")
        .trim()
        .to_string();
    let (mut send, keep) = sender::<M>(transport, &domain, &sock, &port);
    std::thread::sleep(std::time::Duration::from_millis(20));
    let mut t = monotonic_ns() + 1_000_000;
    for k in 0..samples + WARMUP {
        wait_until(t, paced);
        send(false, k + 1);
        t += gap;
    }
    std::thread::sleep(std::time::Duration::from_millis(5));
    send(true, samples + WARMUP + 1);
    let line = lines.next().unwrap().unwrap();
    let _ = child.wait();
    drop(send);
    drop(keep);
    domain.remove_all();
    LatencyHistogram::from_base64(line.trim()).unwrap()
}

/// transport, payload bytes, paced, latency.
type Rows = Vec<(&'static str, usize, bool, LatencyHistogram)>;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if let Some(i) = args.iter().position(|a| a == "--child") {
        let (transport, bytes, prefix, sock) =
            (&args[i + 1], &args[i + 2], &args[i + 3], &args[i + 4]);
        let h = match bytes.as_str() {
            "64" => child::<Small>(transport, prefix, sock),
            "4096" => child::<Large>(transport, prefix, sock),
            "65536" => child::<Tile>(transport, prefix, sock),
            _ => child::<Frame>(transport, prefix, sock),
        };
        println!("{}", h.to_base64());
        return;
    }
    let quick = args.iter().any(|a| a == "--quick");
    let json = args.iter().any(|a| a == "--json");
    let (paced_n, b2b_n, rounds) = if quick {
        (250, 2_500, 2)
    } else {
        (2_500, 25_000, 2)
    };
    realtime(0, false);
    let rt = skybus::exec::rt::set_fifo(50).is_ok();
    skybus::exec::rt::set_normal();
    let results = measure(paced_n, b2b_n, rounds, json);
    let out = summary(&results, quick, rt);
    if json {
        println!("{}", serde_json::to_string(&out).unwrap());
        return;
    }
    print_table(&results, &out, rt);
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("target")
        .join("bench");
    let _ = std::fs::create_dir_all(&dir);
    let _ = std::fs::write(
        dir.join("ipc.json"),
        serde_json::to_string_pretty(&out).unwrap(),
    );
}

/// One histogram per transport, payload and pacing, over `rounds` interleaved rounds (so a
/// noisy minute is shared by every row, not one row's).
fn measure(paced_n: u64, b2b_n: u64, rounds: usize, json: bool) -> Rows {
    let mut results: Vec<(&str, usize, bool, LatencyHistogram)> = Vec::new();
    for &t in &TRANSPORTS {
        for bytes in PAYLOADS.into_iter().filter(|&b| carries(t, b)) {
            for paced in [false, true] {
                results.push((t, bytes, paced, LatencyHistogram::new()));
            }
        }
    }
    for round in 0..rounds {
        for (t, bytes, paced, h) in results.iter_mut() {
            if !json {
                eprint!(
                    "\rround {}/{rounds}: {t:<18} {bytes:>7} B {:<12}",
                    round + 1,
                    if *paced {
                        "paced 1 kHz"
                    } else {
                        "back to back"
                    }
                );
            }
            let n = if *paced { paced_n } else { b2b_n } / rounds as u64;
            let got = match *bytes {
                64 => run_one::<Small>(t, *paced, n),
                4096 => run_one::<Large>(t, *paced, n),
                65536 => run_one::<Tile>(t, *paced, n),
                _ => run_one::<Frame>(t, *paced, n),
            };
            h.merge(&got);
        }
    }
    if !json {
        eprintln!();
    }
    results
}

/// Every row's percentiles and the ratios the goals are stated in, as the JSON the bench writes.
fn summary(results: &Rows, quick: bool, rt: bool) -> serde_json::Value {
    let find = |t: &str, b: usize, p: bool| {
        results
            .iter()
            .find(|r| r.0 == t && r.1 == b && r.2 == p)
            .map(|r| r.3.summary_us())
    };
    let mut ratios = serde_json::Map::new();
    for (b, p, tag) in [
        (64, true, "64B_paced"),
        (64, false, "64B_b2b"),
        (4096, true, "4KiB_paced"),
        (4096, false, "4KiB_b2b"),
        (64 << 10, true, "64KiB_paced"),
        (64 << 10, false, "64KiB_b2b"),
        (1 << 20, true, "1MiB_paced"),
        (1 << 20, false, "1MiB_b2b"),
    ] {
        let s = find("skybus", b, p).unwrap();
        let i = find("iceoryx2-poll", b, p).unwrap();
        ratios.insert(
            format!("skybus_over_iceoryx2_p50_{tag}"),
            (s.p50 / i.p50).into(),
        );
        ratios.insert(
            format!("skybus_over_iceoryx2_p99_{tag}"),
            (s.p99 / i.p99).into(),
        );
        if let Some(u) = find("uds-blocking", b, p) {
            ratios.insert(format!("uds_over_skybus_p50_{tag}"), (u.p50 / s.p50).into());
            ratios.insert(format!("uds_over_skybus_p99_{tag}"), (u.p99 / s.p99).into());
        }
    }
    let rows: Vec<serde_json::Value> = results
        .iter()
        .map(|(t, b, p, h)| {
            let s = h.summary_us();
            serde_json::json!({"transport": t, "payload_bytes": b, "paced": p, "p50_us": s.p50, "p99_us": s.p99,
                "p999_us": s.p999, "p9999_us": s.p9999, "max_us": s.max, "samples": s.count})
        })
        .collect();
    serde_json::json!({
        "bench": "ipc", "quick": quick, "blocking_receivers_sched_fifo": rt,
        "machine": format!("{} CPUs, kernel {}", std::thread::available_parallelism().map(|n| n.get()).unwrap_or(0),
            std::fs::read_to_string("/proc/sys/kernel/osrelease").unwrap_or_default().trim()),
        "results": rows, "ratios": ratios,
    })
}

/// The table and the ratios, for a terminal.
fn print_table(results: &Rows, out: &serde_json::Value, rt: bool) {
    let ratios = out["ratios"].as_object().unwrap();
    println!("one-way latency between two processes on two cores, µs (blocking receivers at SCHED_FIFO: {rt})");
    println!(
        "{:<18} {:>8} {:<12} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
        "transport", "bytes", "mode", "p50", "p99", "p99.9", "p99.99", "max", "n"
    );
    for (t, b, p, h) in results {
        let s = h.summary_us();
        println!(
            "{:<18} {:>8} {:<12} {:>9.2} {:>9.2} {:>9.2} {:>9.2} {:>9.1} {:>7}",
            t,
            b,
            if *p { "paced 1 kHz" } else { "back to back" },
            s.p50,
            s.p99,
            s.p999,
            s.p9999,
            s.max,
            s.count
        );
    }
    for (k, v) in ratios {
        println!("{k:<40} {:.2}", v.as_f64().unwrap_or(f64::NAN));
    }
}
