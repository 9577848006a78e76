//! Pass-through services for the scale and peers benchmarks: `relay-source` publishes a token at
//! every release; `relay` forwards the newest token it sees, one hop further; `relay-sink` takes
//! it. 64-byte messages (the 40-byte header and three words), so what is measured is skybus's
//! cost, not the work. Each keeps histograms for the report: the source how far the interval
//! between its releases is from its period (`period_error`), a relay and the sink the time from the token's publication to
//! their read of it (`hop`), and the sink the time from the source's stamp (`e2e`).

use skybus::bus::{Reader, Writer};
use skybus::component::{Context, Kind, Registry};
use skybus::exec::{Release, Task};
use skybus::metrics::LatencyHistogram;
use skybus::msg::Header;
use skybus::report::PortReport;
use skybus::time::monotonic_ns;

skybus::message! {
    #[type_name("example.RelayToken.v1")]
    /// A token passed down a chain of relays.
    pub struct RelayToken {
        /// Hops taken since the source.
        pub hops: u64,
        /// The source's release index.
        pub index: u64,
        pub reserved: u64,
    }
}

struct Source {
    out: Writer<RelayToken>,
    last_ns: u64,
    interval: LatencyHistogram,
}

impl Task for Source {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let now = monotonic_ns();
        if self.last_ns != 0 {
            self.interval
                .record((now - self.last_ns).abs_diff(r.period_ns));
        }
        self.last_ns = now;
        let _ = self.out.publish(RelayToken {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: monotonic_ns(),
                ..Default::default()
            },
            hops: 0,
            index: r.index,
            reserved: 0,
        });
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_writer(&self.out)]
    }

    fn histograms(&self) -> Vec<(String, LatencyHistogram)> {
        vec![("period_error".into(), self.interval.clone())]
    }
}

struct Relay {
    input: Reader<RelayToken>,
    out: Writer<RelayToken>,
    hop: LatencyHistogram,
}

impl Task for Relay {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let i = self.input.read_at(r.logical_ns);
        let Some(t) = i.value.filter(|_| i.fresh) else {
            return;
        };
        self.hop
            .record(monotonic_ns().saturating_sub(t.header.publish_ns));
        let _ = self.out.publish(RelayToken {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: t.header.origin_ns,
                ..Default::default()
            },
            hops: t.hops + 1,
            index: t.index,
            reserved: 0,
        });
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.input),
            PortReport::of_writer(&self.out),
        ]
    }

    fn histograms(&self) -> Vec<(String, LatencyHistogram)> {
        vec![("hop".into(), self.hop.clone())]
    }
}

struct Sink {
    input: Reader<RelayToken>,
    last_index: Option<u64>,
    received: u64,
    lost: u64,
    hop: LatencyHistogram,
    e2e: LatencyHistogram,
}

impl Task for Sink {
    fn step(&mut self, r: &Release) {
        let i = self.input.read_at(r.logical_ns);
        let Some(t) = i.value.filter(|_| i.fresh) else {
            return;
        };
        if self.last_index == Some(t.index) {
            return;
        }
        let now = monotonic_ns();
        if let Some(last) = self.last_index {
            self.lost += t.index.saturating_sub(last + 1);
        }
        self.last_index = Some(t.index);
        self.received += 1;
        self.hop.record(now.saturating_sub(t.header.publish_ns));
        self.e2e.record(now.saturating_sub(t.header.origin_ns));
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_reader(&self.input)]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![("received", self.received), ("lost", self.lost)]
    }

    fn histograms(&self) -> Vec<(String, LatencyHistogram)> {
        vec![
            ("hop".into(), self.hop.clone()),
            ("e2e".into(), self.e2e.clone()),
        ]
    }
}

fn main() -> std::process::ExitCode {
    Registry::new()
        .kind(
            Kind::new("relay-source", |ctx: &mut Context| {
                Ok(Source {
                    out: ctx.writer("out")?,
                    last_ns: 0,
                    interval: LatencyHistogram::new(),
                })
            })
            .output::<RelayToken>("out"),
        )
        .kind(
            Kind::new("relay", |ctx: &mut Context| {
                Ok(Relay {
                    input: ctx.reader("in")?,
                    out: ctx.writer("out")?,
                    hop: LatencyHistogram::new(),
                })
            })
            .input::<RelayToken>("in")
            .output::<RelayToken>("out"),
        )
        .kind(
            Kind::new("relay-sink", |ctx: &mut Context| {
                Ok(Sink {
                    input: ctx.reader("in")?,
                    last_index: None,
                    received: 0,
                    lost: 0,
                    hop: LatencyHistogram::new(),
                    e2e: LatencyHistogram::new(),
                })
            })
            .input::<RelayToken>("in"),
        )
        .main()
}
