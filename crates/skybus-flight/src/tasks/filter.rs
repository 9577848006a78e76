//! The gyro filter service's task: the fixed-compensation filter (MEMS paper), or the classical
//! first-order filter it is compared with, on both axes.

use super::{BuildCtx, InputHealth};
use crate::algo::mems_filter::{FirstOrderFilter, FixedCompensationFilter, RateFilter};
use crate::msg::{FilteredRate, GyroSample};
use crate::settings::FilterKind;
use skybus::bus::{Reader, Writer};
use skybus::exec::{Release, StateIn, StateOut, Task};
use skybus::msg::Header;
use skybus::report::PortReport;

pub struct GyroFilterTask {
    raw: Reader<GyroSample>,
    out: Writer<FilteredRate>,
    // Built once at start-up; stepping through the trait object allocates nothing.
    roll: Box<dyn RateFilter + Send>,
    yaw: Box<dyn RateFilter + Send>,
    last: Option<FilteredRate>,
    health: InputHealth,
}

impl GyroFilterTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let s = &fs.gyro_filter;
        let rate_hz = 1e6 / ctx.spec.period_us as f64;
        let mk = || -> Result<Box<dyn RateFilter + Send>, String> {
            Ok(match s.filter {
                FilterKind::FixedCompensation => Box::new(
                    FixedCompensationFilter::with_relative(
                        s.window,
                        s.compensation_k,
                        s.sigma_deg_s.to_radians(),
                    )
                    .map_err(|e| format!("gyro_filter: {e}"))?,
                ),
                FilterKind::FirstOrder => Box::new(
                    FirstOrderFilter::from_time_constant(s.first_order_time_constant_s, rate_hz)
                        .map_err(|e| format!("gyro_filter: {e}"))?,
                ),
            })
        };
        Ok(Self {
            raw: ctx.reader("raw")?,
            out: ctx.writer("filtered")?,
            roll: mk()?,
            yaw: mk()?,
            last: None,
            health: InputHealth::default(),
        })
    }
}

impl Task for GyroFilterTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn warm_up(&mut self) {
        self.raw.poll();
    }

    fn step(&mut self, r: &Release) {
        let input = self.raw.read_at(r.logical_ns);
        let hold = self.health.hold(input.value.is_none(), input.stale);
        if hold {
            self.health.republish_held(&mut self.out, self.last, r);
            return;
        }
        let Some(g) = input.value else { return };
        if !input.fresh {
            return;
        }
        let msg = FilteredRate {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: g.header.origin_ns,
                ..Default::default()
            },
            roll_rate_rad_s: self.roll.step(g.roll_rate_rad_s),
            yaw_rate_rad_s: self.yaw.step(g.yaw_rate_rad_s),
        };
        if self.out.publish(msg).is_ok() {
            self.last = Some(msg);
        }
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.raw),
            PortReport::of_writer(&self.out),
        ]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        self.health.counters()
    }

    /// Both axes' filter memories (a warm window, no second warm-up), the last output (what a
    /// hold repeats) and whether the input was ever seen.
    fn checkpoint(&self, out: &mut StateOut) -> bool {
        super::save_memory(out, self.roll.as_ref());
        super::save_memory(out, self.yaw.as_ref());
        out.bool(self.health.armed).bool(self.last.is_some());
        if let Some(l) = &self.last {
            out.message(l);
        }
        true
    }

    fn restore(&mut self, state: &mut StateIn) -> Result<(), String> {
        let restored = (|| {
            super::load_memory(state, self.roll.as_mut())?;
            super::load_memory(state, self.yaw.as_mut())?;
            let armed = state.bool()?;
            let last = if state.bool()? {
                Some(state.message::<FilteredRate>()?)
            } else {
                None
            };
            state.finish()?;
            Ok((armed, last))
        })();
        match restored {
            Ok((armed, last)) => {
                self.health.armed = armed;
                self.last = last;
                Ok(())
            }
            Err(e) => {
                // Refused half-way: both axes start from nothing, as the task was built.
                self.roll.reset();
                self.yaw.reset();
                Err(e)
            }
        }
    }
}
