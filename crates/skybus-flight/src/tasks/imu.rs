//! The MEMS rate gyro: true body rates plus seeded white + flicker noise; stamps `origin_ns`.
//! Scenario faults replace samples with NaN/±inf/out-of-range values, sent without the writer's
//! validation, so that the readers' rejection is what is tested.

use super::{BuildCtx, InputHealth};
use crate::msg::{AircraftState, GyroSample};
use crate::settings::{FaultKind, FaultSpec};
use crate::sim::gyro::{GyroNoise, GyroNoiseParams};
use skybus::bus::{Reader, Writer};
use skybus::exec::clock::monotonic_ns;
use skybus::exec::{Release, Task};
use skybus::msg::Header;
use skybus::report::PortReport;

pub struct ImuTask {
    truth: Reader<AircraftState>,
    gyro_out: Writer<GyroSample>,
    roll_noise: GyroNoise,
    yaw_noise: GyroNoise,
    faults: Vec<FaultSpec>,
    health: InputHealth,
    injected: u64,
}

impl ImuTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let s = &fs.imu;
        let params = GyroNoiseParams {
            white_sigma: s.white_sigma_deg_s.to_radians(),
            flicker_sigma: s.flicker_sigma_deg_s.to_radians(),
            bias: s.bias_deg_s.to_radians(),
            sample_rate_hz: 1e6 / ctx.spec.period_us as f64,
        };
        let seed = ctx.plan.deployment.seed;
        Ok(Self {
            truth: ctx.reader("truth")?,
            gyro_out: ctx.writer("gyro")?,
            roll_noise: GyroNoise::new(params, seed).map_err(|e| format!("imu: {e}"))?,
            yaw_noise: GyroNoise::new(params, seed.wrapping_add(1))
                .map_err(|e| format!("imu: {e}"))?,
            faults: fs.scenario.faults.clone(),
            health: InputHealth::default(),
            injected: 0,
        })
    }

    fn fault_at(&self, r: &Release) -> Option<FaultKind> {
        self.faults.iter().find_map(|f| {
            let k0 = (f.at_s * 1e9 / r.period_ns as f64).round() as u64;
            (r.index >= k0 && r.index < k0 + f.count as u64).then_some(f.kind)
        })
    }
}

impl Task for ImuTask {
    fn connect(&mut self) {
        self.gyro_out.connect();
    }

    fn warm_up(&mut self) {
        self.truth.poll();
    }

    fn step(&mut self, r: &Release) {
        let truth = self.truth.read_at(r.logical_ns);
        // The noise advances every release, so the sequence depends only on the release index.
        let n_roll = self.roll_noise.sample();
        let n_yaw = self.yaw_noise.sample();
        let hold = self.health.hold(truth.value.is_none(), truth.stale);
        let Some(t) = truth.value else { return };
        if hold {
            return; // a sensor without truth has nothing to say; consumers go stale
        }
        let mut g = GyroSample {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: monotonic_ns(),
                ..Default::default()
            },
            roll_rate_rad_s: t.roll_rate_rad_s + n_roll,
            yaw_rate_rad_s: t.yaw_rate_rad_s + n_yaw,
        };
        if let Some(kind) = self.fault_at(r) {
            g.roll_rate_rad_s = match kind {
                FaultKind::Nan => f64::NAN,
                FaultKind::PosInf => f64::INFINITY,
                FaultKind::NegInf => f64::NEG_INFINITY,
                FaultKind::OutOfRange => 1.0e3,
            };
            g.header.flags = skybus::msg::flags::VALID;
            self.injected += 1;
            let _ = self.gyro_out.publish_unvalidated(g);
            return;
        }
        let _ = self.gyro_out.publish(g);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.truth),
            PortReport::of_writer(&self.gyro_out),
        ]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut c = self.health.counters();
        c.push(("injected_faults", self.injected));
        c
    }
}
