//! The `udp-gateway` task kind: maps topics to and from UDP datagrams, with LET semantics at the
//! boundary. Built on the public service API, as any user's service is.
//!
//! * **Inbound** (an output port, `listen = "ADDR"`): at each release the gateway drains its
//!   socket, decodes every datagram by the port's [`Wire`] layout and publishes the newest valid
//!   one, with the release's logical output time (`valid_from_ns`, as every task's output) and
//!   `origin_ns` its kernel receive time (`SO_TIMESTAMPNS`, mapped to CLOCK_MONOTONIC). Short,
//!   long, non-finite and out-of-range datagrams are counted per reason and never published;
//!   beyond `max_datagrams_per_release` a release counts the rest as `flood` and drops them. A
//!   device that goes quiet publishes nothing, so its topic goes stale and consumers hold.
//! * **Outbound** (an input port, `send_to = "ADDR"`): at each release the newest sample valid
//!   at that logical time, if not sent before, leaves as one datagram.
//!
//! The report gets per-port counters (`<port>.accepted`, `.short`, `.long`, `.non_finite`,
//! `.out_of_range`, `.flood`, `.superseded`, `.sent`, …) and each inbound port's receive →
//! publish latency histogram (`<port>.receive_to_publish`).

use super::wire::{PortSpec, Refusal, Wire};
use crate::bus::{header_of, PortReport, RawReader, RawWriter};
use crate::component::{Context, Kind};
use crate::config::PortInfo;
use crate::exec::{Release, Task};
use crate::metrics::LatencyHistogram;
use crate::msg::Header;
use crate::time::monotonic_ns;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;

/// The kind, for a service binary's registry.
pub fn kind() -> Kind {
    Kind::new("udp-gateway", UdpGateway::build)
        .declared_ports()
        .boundary()
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    /// Datagrams taken per inbound port and release; more are a flood.
    #[serde(default = "default_max")]
    max_datagrams_per_release: usize,
    ports: BTreeMap<String, PortSpec>,
}

fn default_max() -> usize {
    8
}

/// Interned counter names of one port (`&'static str`, made once at start-up).
fn names(port: &str, what: &[&str]) -> Vec<&'static str> {
    what.iter()
        .map(|w| &*Box::leak(format!("{port}.{w}").into_boxed_str()))
        .collect()
}

const IN_COUNTERS: [&str; 9] = [
    "accepted",
    "short",
    "long",
    "non_finite",
    "out_of_range",
    "flood",
    "superseded",
    "receive_errors",
    "publish_errors",
];
const OUT_COUNTERS: [&str; 5] = [
    "sent",
    "non_finite",
    "out_of_range",
    "send_errors",
    "stale_releases",
];

fn refusal_index(r: Refusal) -> usize {
    1 + Refusal::ALL.iter().position(|x| *x == r).unwrap()
}

struct Inbound {
    port: String,
    socket: UdpSocket,
    wire: Wire,
    writer: RawWriter,
    /// The message to publish (the newest valid datagram of this release) and a scratch one.
    msg: Vec<u8>,
    scratch: Vec<u8>,
    datagram: Vec<u8>,
    pending: Option<u64>,
    counts: [u64; 9],
    names: Vec<&'static str>,
    latency: LatencyHistogram,
}

struct Outbound {
    socket: UdpSocket,
    to: SocketAddr,
    wire: Wire,
    reader: RawReader,
    datagram: Vec<u8>,
    counts: [u64; 5],
    names: Vec<&'static str>,
}

/// The gateway task: its inbound and outbound ports.
pub struct UdpGateway {
    inbound: Vec<Inbound>,
    outbound: Vec<Outbound>,
    max_per_release: usize,
}

fn addr(port: &str, key: &str, text: &str) -> Result<SocketAddr, String> {
    text.parse().map_err(|e| {
        format!("params.ports.{port}.{key}: `{text}` is not an address like 127.0.0.1:5600: {e}")
    })
}

impl UdpGateway {
    fn build(ctx: &mut Context) -> Result<Self, String> {
        let p: Params = ctx.params()?;
        if p.max_datagrams_per_release == 0 {
            return Err("params.max_datagrams_per_release: must be at least 1".into());
        }
        let ports = ctx.ports().to_vec();
        let mut inbound = Vec::new();
        let mut outbound = Vec::new();
        for info in ports {
            let spec = p
                .ports
                .get(&info.name)
                .ok_or_else(|| format!("params.ports.{} is missing", info.name))?;
            let wire = Wire::compile(spec, &info.layout)
                .map_err(|e| format!("params.ports.{}: {e}", info.name))?;
            if info.is_input() {
                outbound.push(Self::outbound(ctx, &info, spec, wire)?);
            } else {
                inbound.push(Self::inbound(ctx, &info, spec, wire)?);
            }
        }
        for name in p.ports.keys() {
            if !ctx.ports().iter().any(|q| &q.name == name) {
                return Err(format!(
                    "params.ports.{name} describes a port that is not wired"
                ));
            }
        }
        Ok(Self {
            inbound,
            outbound,
            max_per_release: p.max_datagrams_per_release,
        })
    }

    /// An input port of the gateway: its samples leave as datagrams to `send_to`.
    fn outbound(
        ctx: &mut Context,
        info: &PortInfo,
        spec: &PortSpec,
        wire: Wire,
    ) -> Result<Outbound, String> {
        let Some(to) = &spec.send_to else {
            return Err(format!("params.ports.{}.send_to is missing: an input of the gateway leaves as datagrams to that address", info.name));
        };
        if spec.listen.is_some() {
            return Err(format!(
                "params.ports.{}.listen: an input port sends; `listen` belongs to output ports",
                info.name
            ));
        }
        let to = addr(&info.name, "send_to", to)?;
        let local: SocketAddr = if to.is_ipv4() {
            "0.0.0.0:0".parse().unwrap()
        } else {
            "[::]:0".parse().unwrap()
        };
        let socket = UdpSocket::bind(local)
            .map_err(|e| format!("params.ports.{}: cannot open a socket: {e}", info.name))?;
        socket.set_nonblocking(true).map_err(|e| e.to_string())?;
        Ok(Outbound {
            reader: ctx.raw_reader(&info.name)?,
            socket,
            to,
            datagram: vec![0; wire.len()],
            wire,
            counts: [0; 5],
            names: names(&info.name, &OUT_COUNTERS),
        })
    }

    /// An output port of the gateway: datagrams arriving at `listen` become its samples.
    fn inbound(
        ctx: &mut Context,
        info: &PortInfo,
        spec: &PortSpec,
        wire: Wire,
    ) -> Result<Inbound, String> {
        let Some(listen) = &spec.listen else {
            return Err(format!("params.ports.{}.listen is missing: an output of the gateway is fed by datagrams arriving at that address", info.name));
        };
        if spec.send_to.is_some() {
            return Err(format!("params.ports.{}.send_to: an output port receives; `send_to` belongs to input ports", info.name));
        }
        let at = addr(&info.name, "listen", listen)?;
        let socket = UdpSocket::bind(at)
            .map_err(|e| format!("params.ports.{}.listen: cannot bind {at}: {e}", info.name))?;
        socket.set_nonblocking(true).map_err(|e| e.to_string())?;
        enable_timestamps(&socket);
        outbound_guard(&wire)?;
        Ok(Inbound {
            writer: ctx.raw_writer(&info.name)?,
            port: info.name.clone(),
            socket,
            msg: vec![0; info.layout.size],
            scratch: vec![0; info.layout.size],
            // Room for a datagram longer than the layout, so "long" is seen as such.
            datagram: vec![0; wire.len() + 64],
            wire,
            pending: None,
            counts: [0; 9],
            names: names(&info.name, &IN_COUNTERS),
            latency: LatencyHistogram::new(),
        })
    }
}

fn outbound_guard(w: &Wire) -> Result<(), String> {
    if w.len() > 65_507 {
        return Err(format!("a {}-byte datagram does not fit in UDP", w.len()));
    }
    Ok(())
}

/// Asks the kernel to stamp every datagram with its receive time (CLOCK_REALTIME).
fn enable_timestamps(s: &UdpSocket) {
    let on: libc::c_int = 1;
    // SAFETY: valid fd and option value; failure only means no kernel timestamps.
    unsafe {
        libc::setsockopt(
            s.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_TIMESTAMPNS,
            &on as *const _ as *const libc::c_void,
            core::mem::size_of::<libc::c_int>() as libc::socklen_t,
        );
    }
}

enum Received {
    /// (the datagram's real length, kernel receive time CLOCK_REALTIME ns if stamped)
    Datagram(usize, Option<i128>),
    Nothing,
    Error,
}

/// One non-blocking `recvmsg`, with `MSG_TRUNC` so an over-long datagram reports its length.
fn receive(s: &UdpSocket, buf: &mut [u8]) -> Received {
    let mut iov = libc::iovec {
        iov_base: buf.as_mut_ptr() as *mut libc::c_void,
        iov_len: buf.len(),
    };
    let mut control = [0u64; 8];
    // SAFETY: zeroed msghdr is valid; pointers below outlive the call.
    let mut hdr: libc::msghdr = unsafe { core::mem::zeroed() };
    hdr.msg_iov = &mut iov;
    hdr.msg_iovlen = 1;
    hdr.msg_control = control.as_mut_ptr() as *mut libc::c_void;
    hdr.msg_controllen = core::mem::size_of_val(&control) as _;
    // SAFETY: valid fd, msghdr and buffers.
    let n = unsafe {
        libc::recvmsg(
            s.as_raw_fd(),
            &mut hdr,
            libc::MSG_TRUNC | libc::MSG_DONTWAIT,
        )
    };
    if n < 0 {
        let e = std::io::Error::last_os_error();
        return match e.raw_os_error() {
            Some(libc::EAGAIN) | Some(libc::EINTR) => Received::Nothing,
            _ => Received::Error,
        };
    }
    let mut stamp = None;
    // SAFETY: walking the control messages the kernel wrote into `control`.
    unsafe {
        let mut c = libc::CMSG_FIRSTHDR(&hdr);
        while !c.is_null() {
            if (*c).cmsg_level == libc::SOL_SOCKET && (*c).cmsg_type == libc::SCM_TIMESTAMPNS {
                let ts = core::ptr::read_unaligned(libc::CMSG_DATA(c) as *const libc::timespec);
                stamp = Some(ts.tv_sec as i128 * 1_000_000_000 + ts.tv_nsec as i128);
            }
            c = libc::CMSG_NXTHDR(&hdr, c);
        }
    }
    Received::Datagram(n as usize, stamp)
}

impl Task for UdpGateway {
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
        // CLOCK_REALTIME − CLOCK_MONOTONIC, to bring kernel receive stamps onto our clock.
        let mono = monotonic_ns();
        let offset = crate::time::realtime_ns() as i128 - mono as i128;
        let max = self.max_per_release;
        for port in &mut self.inbound {
            let mut taken = 0;
            loop {
                let (len, stamp) = match receive(&port.socket, &mut port.datagram) {
                    Received::Datagram(n, s) => (n, s),
                    Received::Nothing => break,
                    Received::Error => {
                        port.counts[7] += 1;
                        break;
                    }
                };
                taken += 1;
                if taken > max {
                    port.counts[5] += 1;
                    if taken > max * 8 {
                        break; // leave the rest to the next release: bounded work per release
                    }
                    continue;
                }
                // A datagram longer than the buffer arrives truncated to it: still too long.
                let d = &port.datagram[..len.min(port.datagram.len())];
                match port.wire.decode(d, &mut port.scratch) {
                    Ok(()) => {
                        if port.pending.is_some() {
                            port.counts[6] += 1;
                        }
                        core::mem::swap(&mut port.msg, &mut port.scratch);
                        let origin = stamp
                            .map(|s| (s - offset).clamp(0, mono as i128) as u64)
                            .unwrap_or_else(monotonic_ns);
                        port.pending = Some(origin);
                    }
                    Err(why) => port.counts[refusal_index(why)] += 1,
                }
            }
            if let Some(origin) = port.pending.take() {
                let h = Header {
                    logical_ns: r.valid_from_ns,
                    origin_ns: origin.min(monotonic_ns()),
                    ..Default::default()
                };
                // SAFETY: the message buffer starts with its Header (every skybus message does).
                unsafe {
                    core::ptr::write_unaligned(port.msg.as_mut_ptr() as *mut Header, h);
                }
                match port.writer.publish(&mut port.msg) {
                    Ok(()) => {
                        port.counts[0] += 1;
                        let sent = header_of(&port.msg);
                        port.latency
                            .record(sent.publish_ns.saturating_sub(sent.origin_ns));
                    }
                    Err(_) => port.counts[8] += 1,
                }
            }
        }
        for port in &mut self.outbound {
            let input = port.reader.read_at(r.logical_ns);
            if input.stale {
                port.counts[4] += 1;
            }
            let (Some((_, bytes)), true) = (input.value, input.fresh) else {
                continue;
            };
            match port.wire.encode(bytes, &mut port.datagram) {
                Ok(n) => match port.socket.send_to(&port.datagram[..n], port.to) {
                    Ok(_) => port.counts[0] += 1,
                    Err(_) => port.counts[3] += 1,
                },
                Err(Refusal::NonFinite) => port.counts[1] += 1,
                Err(_) => port.counts[2] += 1,
            }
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
            v.extend(i.names.iter().copied().zip(i.counts));
        }
        for o in &self.outbound {
            v.extend(o.names.iter().copied().zip(o.counts));
        }
        v
    }

    fn histograms(&self) -> Vec<(String, LatencyHistogram)> {
        self.inbound
            .iter()
            .map(|i| (format!("{}.receive_to_publish", i.port), i.latency.clone()))
            .collect()
    }
}
