//! Pass-through services for the scale benchmark: `relay-source` publishes a token at every
//! release; `relay` forwards the newest token it sees, one hop further. 64-byte messages (the
//! 40-byte header and three words), so what grows with the number of services is skybus's cost,
//! not the work.

use skybus::bus::{Reader, Writer};
use skybus::component::{Context, Kind, Registry};
use skybus::exec::{Release, Task};
use skybus::msg::Header;
use skybus::report::PortReport;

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
}

impl Task for Source {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let _ = self.out.publish(RelayToken {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: skybus::time::monotonic_ns(),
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
}

struct Relay {
    input: Reader<RelayToken>,
    out: Writer<RelayToken>,
}

impl Task for Relay {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let i = self.input.read_at(r.logical_ns);
        let Some(t) = i.value.filter(|_| i.fresh) else { return };
        let _ = self.out.publish(RelayToken {
            header: Header { logical_ns: r.valid_from_ns, origin_ns: t.header.origin_ns, ..Default::default() },
            hops: t.hops + 1,
            index: t.index,
            reserved: 0,
        });
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_reader(&self.input), PortReport::of_writer(&self.out)]
    }
}

fn main() -> std::process::ExitCode {
    Registry::new()
        .kind(
            Kind::new("relay-source", |ctx: &mut Context| Ok(Source { out: ctx.writer("out")? }))
                .output::<RelayToken>("out"),
        )
        .kind(
            Kind::new("relay", |ctx: &mut Context| {
                Ok(Relay { input: ctx.reader("in")?, out: ctx.writer("out")? })
            })
            .input::<RelayToken>("in")
            .output::<RelayToken>("out"),
        )
        .main()
}
