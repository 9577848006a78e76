//! The three tasks: a source stamping a 64-byte message, a filter forwarding it stamped, a sink.
//! Copper runs them one after another in one thread per iteration, so a "hop" here is a call
//! within one process, not a transport between processes.

use cu29::bincode::{Decode, Encode};
use cu29::prelude::*;
use serde::{Deserialize, Serialize};

#[derive(
    Default, Debug, Clone, Copy, PartialEq, Encode, Decode, Serialize, Deserialize, Reflect,
)]
#[bincode(crate = "cu29::bincode")]
pub struct Msg64 {
    pub seq: u64,
    pub src_ns: u64,
    pub filter_ns: u64,
    pub pad: [u64; 5],
}
const _: () = assert!(core::mem::size_of::<Msg64>() == 64);

/// CLOCK_MONOTONIC, ns: the clock the skybus and dora runs are measured with.
pub fn now_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    t.tv_sec as u64 * 1_000_000_000 + t.tv_nsec as u64
}

/// Writes `{"name": [ns, …], …}` to `$BENCH_OUT/<node>.json`.
pub fn write_samples(node: &str, series: &[(&str, &[u64])], extra: &[(&str, u64)]) {
    let Ok(dir) = std::env::var("BENCH_OUT") else {
        return;
    };
    let mut s = String::from("{");
    for (i, (name, v)) in series.iter().enumerate() {
        if i > 0 {
            s.push(',');
        }
        s.push_str(&format!("\"{name}\":["));
        s.push_str(
            &v.iter()
                .map(|x| x.to_string())
                .collect::<Vec<_>>()
                .join(","),
        );
        s.push(']');
    }
    for (name, v) in extra {
        s.push_str(&format!(",\"{name}\":{v}"));
    }
    s.push('}');
    let _ = std::fs::write(format!("{dir}/{node}.json"), s);
}

#[derive(Default, Reflect)]
pub struct Src64 {
    seq: u64,
    last: Option<u64>,
    intervals: Vec<u64>,
}
impl Freezable for Src64 {}
impl CuSrcTask for Src64 {
    type Resources<'r> = ();
    type Output<'m> = output_msg!(Msg64);
    fn new(_config: Option<&ComponentConfig>, _resources: Self::Resources<'_>) -> CuResult<Self>
    where
        Self: Sized,
    {
        Ok(Self {
            intervals: Vec::with_capacity(1 << 20),
            ..Default::default()
        })
    }
    fn process(&mut self, _ctx: &CuContext, output: &mut Self::Output<'_>) -> CuResult<()> {
        let now = now_ns();
        if let Some(l) = self.last {
            self.intervals.push(now - l);
        }
        self.last = Some(now);
        output.set_payload(Msg64 {
            seq: self.seq,
            src_ns: now_ns(),
            ..Default::default()
        });
        self.seq += 1;
        Ok(())
    }
    fn stop(&mut self, _ctx: &CuContext) -> CuResult<()> {
        write_samples(
            "src",
            &[("interval_ns", &self.intervals)],
            &[("sent", self.seq)],
        );
        Ok(())
    }
}

#[derive(Default, Reflect)]
pub struct Filter64 {
    hop: Vec<u64>,
}
impl Freezable for Filter64 {}
impl CuTask for Filter64 {
    type Resources<'r> = ();
    type Input<'m> = input_msg!(Msg64);
    type Output<'m> = output_msg!(Msg64);
    fn new(_config: Option<&ComponentConfig>, _resources: Self::Resources<'_>) -> CuResult<Self>
    where
        Self: Sized,
    {
        Ok(Self {
            hop: Vec::with_capacity(1 << 20),
        })
    }
    fn process(
        &mut self,
        _ctx: &CuContext,
        input: &Self::Input<'_>,
        output: &mut Self::Output<'_>,
    ) -> CuResult<()> {
        match input.payload() {
            Some(m) => {
                let now = now_ns();
                self.hop.push(now.saturating_sub(m.src_ns));
                let mut m = *m;
                m.filter_ns = now_ns();
                output.set_payload(m);
            }
            None => output.clear_payload(),
        }
        Ok(())
    }
    fn stop(&mut self, _ctx: &CuContext) -> CuResult<()> {
        write_samples("filter", &[("hop_ns", &self.hop)], &[]);
        Ok(())
    }
}

#[derive(Default, Reflect)]
pub struct Sink64 {
    hop: Vec<u64>,
    e2e: Vec<u64>,
    next: Option<u64>,
    lost: u64,
    received: u64,
}
impl Freezable for Sink64 {}
impl CuSinkTask for Sink64 {
    type Resources<'r> = ();
    type Input<'m> = input_msg!(Msg64);
    fn new(_config: Option<&ComponentConfig>, _resources: Self::Resources<'_>) -> CuResult<Self>
    where
        Self: Sized,
    {
        Ok(Self {
            hop: Vec::with_capacity(1 << 20),
            e2e: Vec::with_capacity(1 << 20),
            ..Default::default()
        })
    }
    fn process(&mut self, _ctx: &CuContext, input: &Self::Input<'_>) -> CuResult<()> {
        if let Some(m) = input.payload() {
            let now = now_ns();
            if let Some(e) = self.next {
                self.lost += m.seq.saturating_sub(e);
            }
            self.next = Some(m.seq + 1);
            self.received += 1;
            self.hop.push(now.saturating_sub(m.filter_ns));
            self.e2e.push(now.saturating_sub(m.src_ns));
        }
        Ok(())
    }
    fn stop(&mut self, _ctx: &CuContext) -> CuResult<()> {
        write_samples(
            "sink",
            &[("hop_ns", &self.hop), ("e2e_ns", &self.e2e)],
            &[("received", self.received), ("lost", self.lost)],
        );
        Ok(())
    }
}
