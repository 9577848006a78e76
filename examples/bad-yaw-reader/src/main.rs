//! Reads the yaw damper's topic with a message of the same type name but another layout (the
//! fields swapped and one dropped), as a crate built against a stale definition would.

use skybus::bus::Reader;
use skybus::component::{Context, Kind, Registry};
use skybus::exec::{Release, Task};

skybus::message! {
    #[type_name("example.YawDamperCommand.v1")]
    pub struct StaleYawDamperCommand {
        pub washed_yaw_rate_rad_s: f64 = 6.0,
    }
}

struct Reads(Reader<StaleYawDamperCommand>);

impl Task for Reads {
    fn step(&mut self, r: &Release) {
        let _ = self.0.read_at(r.logical_ns);
    }
}

fn main() -> std::process::ExitCode {
    Registry::new()
        .kind(
            Kind::new("stale-yaw-reader", |ctx: &mut Context| {
                Ok(Reads(ctx.reader("command")?))
            })
            .input::<StaleYawDamperCommand>("command"),
        )
        .main()
}
