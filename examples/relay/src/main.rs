//! Pass-through services for the scale and peers benchmarks: `relay-source` publishes a token at
//! every release; `relay` forwards every token it has not yet forwarded, oldest first, one hop further;
//! `relay-sink` takes each (both read queuing ports: `ctx.queue`, `Reader::drain_at`). 64-byte messages (the 40-byte header and three words), so what is measured is skybus's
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
        // A queuing port: every token not yet forwarded, oldest first, so one its producer
        // finished past its LET goes on at this release instead of being superseded. It keeps
        // the logical time of the release that was due to forward it: late, never on time.
        let (out, hop) = (&mut self.out, &mut self.hop);
        self.input.drain_at(r.logical_ns, |t| {
            hop.record(monotonic_ns().saturating_sub(t.header.publish_ns));
            let _ = out.publish(RelayToken {
                header: Header {
                    logical_ns: valid_from_of_due_release(r, t.header.logical_ns),
                    origin_ns: t.header.origin_ns,
                    ..Default::default()
                },
                hops: t.hops + 1,
                index: t.index,
                reserved: 0,
            });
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

/// When the outputs of the release due to read a sample of logical time `logical` become
/// valid: that of the first release at or after it, of the same task as `r` (periodic from
/// `r`'s own release times), never later than `r`'s.
fn valid_from_of_due_release(r: &Release, logical: u64) -> u64 {
    let first = r.logical_ns - r.index * r.period_ns;
    let n = logical.saturating_sub(first).div_ceil(r.period_ns);
    let due = first + n * r.period_ns;
    (due + (r.valid_from_ns - r.logical_ns)).min(r.valid_from_ns)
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
        // A queuing port, as the relay's: each token once, in order.
        let Self {
            input,
            last_index,
            received,
            lost,
            hop,
            e2e,
        } = self;
        input.drain_at(r.logical_ns, |t| {
            if last_index.is_some_and(|last| t.index <= last) {
                return;
            }
            let now = monotonic_ns();
            if let Some(last) = *last_index {
                *lost += t.index - (last + 1);
            }
            *last_index = Some(t.index);
            *received += 1;
            hop.record(now.saturating_sub(t.header.publish_ns));
            e2e.record(now.saturating_sub(t.header.origin_ns));
        });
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
                    input: ctx.queue("in")?,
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
                    input: ctx.queue("in")?,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A relay released at 100 µs past each millisecond with a 100 µs LET: a token valid at
    /// this release goes on with this release's stamp; one a period late keeps the stamp of
    /// the release that was due to forward it; none is stamped later than this release.
    #[test]
    fn a_late_token_keeps_the_stamp_of_the_release_due_to_forward_it() {
        let us = 1_000;
        let r = Release {
            index: 7,
            logical_ns: 7_100 * us,
            valid_from_ns: 7_200 * us,
            period_ns: 1_000 * us,
        };
        assert_eq!(valid_from_of_due_release(&r, 7_100 * us), 7_200 * us);
        assert_eq!(valid_from_of_due_release(&r, 7_050 * us), 7_200 * us);
        assert_eq!(valid_from_of_due_release(&r, 6_100 * us), 6_200 * us);
        assert_eq!(valid_from_of_due_release(&r, 6_050 * us), 6_200 * us);
        assert_eq!(valid_from_of_due_release(&r, 5_101 * us), 6_200 * us);
        assert_eq!(valid_from_of_due_release(&r, 0), 200 * us);
    }
}
