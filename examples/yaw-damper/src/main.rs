//! A washed-out yaw damper as a skybus service of its own crate: it reads the aircraft's state,
//! high-passes the yaw rate (a washout, so steady turns are not opposed) and publishes a rudder
//! command of its own message type. Everything it uses is skybus's public API.

use skybus::bus::{Reader, Writer};
use skybus::component::{Context, Kind, Registry};
use skybus::exec::{Release, Task};
use skybus::msg::Header;
use skybus::flight::msg::AircraftState;
use skybus::report::PortReport;

skybus::message! {
    #[type_name("example.YawDamperCommand.v1")]
    /// Rudder command of the yaw damper, and the washed-out yaw rate it acts on.
    pub struct YawDamperCommand {
        pub rudder_rad: f64 = 0.5,
        pub washed_yaw_rate_rad_s: f64 = 6.0,
    }
}

/// `[service.task.params]`: damper gain (rad of rudder per rad/s) and washout time constant.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Params {
    gain: f64,
    washout_s: f64,
}

struct YawDamper {
    state: Reader<AircraftState>,
    command: Writer<YawDamperCommand>,
    p: Params,
    washed: f64,
    last_rate: Option<f64>,
}

impl Task for YawDamper {
    fn connect(&mut self) {
        self.command.connect();
    }

    fn step(&mut self, r: &Release) {
        let input = self.state.read_at(r.logical_ns);
        let Some(s) = input.value.filter(|_| input.fresh) else { return };
        // First-order washout, fixed step: y += a·(y + Δr) − y, a = τ/(τ + Δt).
        let a = self.p.washout_s / (self.p.washout_s + r.period_ns as f64 * 1e-9);
        let rate = s.yaw_rate_rad_s;
        self.washed = a * (self.washed + rate - self.last_rate.unwrap_or(rate));
        self.last_rate = Some(rate);
        let _ = self.command.publish(YawDamperCommand {
            header: Header { logical_ns: r.valid_from_ns, origin_ns: s.header.origin_ns, ..Default::default() },
            rudder_rad: (-self.p.gain * self.washed).clamp(-0.5, 0.5),
            washed_yaw_rate_rad_s: self.washed,
        });
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_reader(&self.state), PortReport::of_writer(&self.command)]
    }
}

fn main() -> std::process::ExitCode {
    Registry::new()
        .kind(
            Kind::new("yaw-damper", |ctx: &mut Context| {
                Ok(YawDamper {
                    state: ctx.reader("state")?,
                    command: ctx.writer("command")?,
                    p: ctx.params()?,
                    washed: 0.0,
                    last_rate: None,
                })
            })
            .input::<AircraftState>("state")
            .output::<YawDamperCommand>("command"),
        )
        .main()
}
