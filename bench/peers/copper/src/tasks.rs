use cu29::bincode::{Decode, Encode};
use cu29::prelude::*;
use serde::{Deserialize, Serialize};

/// 64-byte payload. Note: std `Default` and serde only cover arrays up to [T; 32],
/// hence [[u8; 16]; 3] instead of [u8; 48] (or use a manual Default + serde-big-array).
#[derive(Default, Debug, Clone, Copy, PartialEq, Encode, Decode, Serialize, Deserialize, Reflect)]
#[bincode(crate = "cu29::bincode")]
pub struct Msg64 {
    pub seq: u64,
    pub stamp_ns: u64,
    pub pad: [[u8; 16]; 3],
}
const _: () = assert!(core::mem::size_of::<Msg64>() == 64);

// ---------------- source ----------------
#[derive(Default, Reflect)]
pub struct Src64 {
    seq: u64,
}
impl Freezable for Src64 {}

impl CuSrcTask for Src64 {
    type Resources<'r> = ();
    type Output<'m> = output_msg!(Msg64);

    fn new(_config: Option<&ComponentConfig>, _resources: Self::Resources<'_>) -> CuResult<Self>
    where
        Self: Sized,
    {
        Ok(Self::default())
    }

    fn process(&mut self, ctx: &CuContext, output: &mut Self::Output<'_>) -> CuResult<()> {
        let msg = Msg64 {
            seq: self.seq,
            stamp_ns: ctx.now().as_nanos(), // CuContext derefs to RobotClock
            ..Default::default()
        };
        output.set_payload(msg);
        self.seq += 1;
        Ok(())
    }
}

// ---------------- filter ----------------
#[derive(Default, Reflect)]
pub struct Filter64 {}
impl Freezable for Filter64 {}

impl CuTask for Filter64 {
    type Resources<'r> = ();
    type Input<'m> = input_msg!(Msg64);
    type Output<'m> = output_msg!(Msg64);

    fn new(_config: Option<&ComponentConfig>, _resources: Self::Resources<'_>) -> CuResult<Self>
    where
        Self: Sized,
    {
        Ok(Self {})
    }

    fn process(
        &mut self,
        _ctx: &CuContext,
        input: &Self::Input<'_>,
        output: &mut Self::Output<'_>,
    ) -> CuResult<()> {
        match input.payload() {
            Some(m) => {
                let mut m = *m;
                m.pad[0][0] = m.pad[0][0].wrapping_add(1);
                output.set_payload(m);
            }
            None => output.clear_payload(),
        }
        Ok(())
    }
}

// ---------------- sink ----------------
#[derive(Default, Reflect)]
pub struct Sink64 {
    lat_ns: Vec<u64>,
    period_ns: Vec<u64>,
    last_ns: Option<u64>,
    next_seq: Option<u64>,
    lost: u64,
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
            lat_ns: Vec::with_capacity(1 << 20),
            period_ns: Vec::with_capacity(1 << 20),
            ..Default::default()
        })
    }

    fn process(&mut self, ctx: &CuContext, input: &Self::Input<'_>) -> CuResult<()> {
        let now = ctx.now().as_nanos();
        if let Some(m) = input.payload() {
            if let Some(e) = self.next_seq {
                self.lost += m.seq.saturating_sub(e);
            }
            self.next_seq = Some(m.seq + 1);
            self.lat_ns.push(now.saturating_sub(m.stamp_ns));
        }
        if let Some(l) = self.last_ns {
            self.period_ns.push(now - l);
        }
        self.last_ns = Some(now);
        Ok(())
    }

    fn stop(&mut self, _ctx: &CuContext) -> CuResult<()> {
        report("copper latency", &mut self.lat_ns, self.lost);
        report("copper period", &mut self.period_ns, 0);
        Ok(())
    }
}

fn report(tag: &str, v: &mut [u64], lost: u64) {
    if v.is_empty() {
        println!("{tag}: no samples");
        return;
    }
    v.sort_unstable();
    let p = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize] as f64 / 1e3;
    println!(
        "{tag}: n={} lost={} us p50={:.2} p90={:.2} p99={:.2} p99.9={:.2} max={:.2}",
        v.len(), lost, p(0.5), p(0.9), p(0.99), p(0.999), p(1.0)
    );
}
