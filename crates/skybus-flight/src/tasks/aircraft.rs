//! The plant: the heavy transport's nonlinear lateral dynamics (roll paper eq. 2 with the
//! kinematics of eq. 4 and the aerodynamics of eq. 7–8, `sim::lateral_nonlinear`), fixed-step
//! RK4 at the task's period, flying the surfaces it is commanded within the actuators'
//! deflection and rate limits. The linear model (15) stays for analysis.

use super::{BuildCtx, InputHealth};
use crate::msg::{AircraftState, SurfaceCommand};
use crate::sim::aircraft::SurfaceLimits;
use crate::sim::lateral_nonlinear::{NonlinearLateralModel, NonlinearState};
use skybus::bus::{Lanes, Writer};
use skybus::exec::clock::monotonic_ns;
use skybus::exec::{Release, Task};
use skybus::msg::{flags, Header, Message};
use skybus::report::PortReport;

pub struct AircraftTask {
    /// The surface command: one lane, or two or three compared every release.
    surfaces: Lanes<SurfaceCommand>,
    state_out: Writer<AircraftState>,
    model: NonlinearLateralModel,
    limits: SurfaceLimits,
    x: NonlinearState,
    /// Surfaces actually applied (actuator positions), rad.
    applied: [f64; 2],
    /// Last commanded surfaces (held when the command goes stale).
    commanded: [f64; 2],
    health: InputHealth,
    sim_time_s: f64,
}

impl AircraftTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let file = ctx.aircraft()?;
        let model = NonlinearLateralModel::new(&file, &ctx.flight_condition()?);
        let x = NonlinearLateralModel::trim_state(model.reference());
        let mut lanes = vec![ctx.reader("surfaces")?];
        for port in ["surfaces_b", "surfaces_c"] {
            if ctx.spec.inputs.contains_key(port) {
                lanes.push(ctx.reader(port)?);
            }
        }
        Ok(Self {
            surfaces: Lanes::new(lanes),
            state_out: ctx.writer("state")?,
            model,
            limits: file.surface_limits(),
            x,
            applied: [0.0; 2],
            commanded: [0.0; 2],
            health: InputHealth::default(),
            sim_time_s: 0.0,
        })
    }

    fn state_msg(&self, logical_ns: u64, extra_flags: u32) -> AircraftState {
        let now = monotonic_ns();
        AircraftState {
            header: Header {
                logical_ns,
                origin_ns: now,
                flags: extra_flags,
                ..Default::default()
            },
            bank_rad: self.x.bank_rad,
            roll_rate_rad_s: self.x.roll_rate_rad_s,
            yaw_rate_rad_s: self.x.yaw_rate_rad_s,
            sideslip_rad: self.x.sideslip_rad,
            aileron_rad: self.applied[0],
            rudder_rad: self.applied[1],
            sim_time_s: self.sim_time_s,
        }
    }

    /// Moves an actuator toward its command within deflection and rate limits.
    fn actuate(current: f64, cmd: f64, max: f64, rate: f64, dt: f64) -> f64 {
        let target = cmd.clamp(-max, max);
        let step = rate * dt;
        current + (target - current).clamp(-step, step)
    }
}

impl Task for AircraftTask {
    fn connect(&mut self) {
        self.state_out.connect();
        // The initial state, valid from logical 0, so the sensor has truth at its first release.
        let init = self.state_msg(0, flags::INITIAL);
        let _ = self.state_out.publish(init);
    }

    fn warm_up(&mut self) {
        self.surfaces.poll();
    }

    fn step(&mut self, r: &Release) {
        let cmd = self.surfaces.read_at(r.logical_ns);
        let hold = self.health.hold(cmd.value.is_none(), cmd.stale);
        if let (Some(c), false) = (cmd.value, hold) {
            self.commanded = [c.aileron_rad, c.rudder_rad];
        }
        let dt = r.period_ns as f64 * 1e-9;
        let l = &self.limits;
        self.applied[0] = Self::actuate(
            self.applied[0],
            self.commanded[0],
            l.aileron_max_rad,
            l.aileron_rate_max_rad_s,
            dt,
        );
        self.applied[1] = Self::actuate(
            self.applied[1],
            self.commanded[1],
            l.rudder_max_rad,
            l.rudder_rate_max_rad_s,
            dt,
        );
        self.model.step_rk4(&mut self.x, self.applied, dt);
        self.sim_time_s = (r.index + 1) as f64 * dt;
        let msg = self.state_msg(r.valid_from_ns, 0);
        let _ = self.state_out.publish(msg);
    }

    fn ports(&self) -> Vec<PortReport> {
        let mut v: Vec<PortReport> = self
            .surfaces
            .readers()
            .iter()
            .map(PortReport::of_reader)
            .collect();
        v.push(PortReport::of_writer(&self.state_out));
        v
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        let mut c = self.health.counters();
        if self.surfaces.len() > 1 {
            let s = self.surfaces.stats();
            c.extend([
                ("lanes.flown_a", s.flown[0]),
                ("lanes.flown_b", s.flown[1]),
                ("lanes.flown_c", s.flown[2]),
                ("lanes.disagreements", s.disagreements),
                ("lanes.isolations", s.isolations),
                ("lanes.rejoins", s.rejoins),
                ("lanes.disengaged", s.disengaged_at_ns.is_some() as u64),
                ("lanes.disengaged_at_ns", s.disengaged_at_ns.unwrap_or(0)),
                (
                    "lanes.first_disagreement_ns",
                    s.first_disagreement.map_or(0, |d| d.0),
                ),
            ]);
        }
        c
    }

    fn notes(&self) -> Vec<String> {
        let s = self.surfaces.stats();
        let Some((t, lane, with, at)) = s.first_disagreement else {
            return Vec::new();
        };
        let layout = SurfaceCommand::layout();
        let field = layout
            .fields
            .iter()
            .rev()
            .find(|f| f.offset <= at)
            .map_or("?".to_string(), |f| f.name.clone());
        let topic = |i: usize| self.surfaces.readers()[i].topic().to_string();
        vec![format!(
            "lanes disagree at logical {:.6} s: `{}` (lane {}) differs from `{}` (lane {}) in field `{field}`; {}",
            t as f64 * 1e-9,
            topic(lane),
            skybus::bus::LANE_NAMES[lane],
            topic(with),
            skybus::bus::LANE_NAMES[with],
            match s.disengaged_at_ns {
                Some(d) => format!("disengaged at {:.6} s (fail-passive: the surfaces hold)", d as f64 * 1e-9),
                None => format!("lane {} isolated, the majority flies on", skybus::bus::LANE_NAMES[lane]),
            }
        )]
    }
}
