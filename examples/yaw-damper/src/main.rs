//! A washed-out yaw damper as a skybus service of its own crate: it reads the aircraft's state,
//! high-passes the yaw rate (a washout, so steady turns are not opposed) and publishes a rudder
//! command of its own message type. Everything it uses is skybus's public API.
//!
//! It is also a bundle of its own, as the flight bundle is: it owns the deployment section
//! `[yaw_damper]` (checked by this binary when skybus asks `--check-sections`) and writes the
//! report's `yaw_damper` section from the run's recording (`--evaluate`).

use skybus::bus::{Reader, Writer};
use skybus::component::{Context, Kind, Registry};
use skybus::config::{
    Bundle, BundleInfo, ConfigError, Deployment, Evaluator, Files, Section as ReportSection,
    SectionInfo,
};
use skybus::exec::{Release, Task};
use skybus::msg::{Header, Message};
use skybus::report::PortReport;
use std::path::Path;

// ANCHOR: input
skybus::message! {
    #[type_name("skybus.AircraftState.v1")]
    /// The aircraft state the flight bundle's plant publishes on `aircraft.state`, declared
    /// here from its interface definition (the flight bundle's `msg.rs`): this crate depends on
    /// skybus's core alone. Same type name, same fields in the same order: `check` compares the
    /// two layouts field by field and refuses any difference (see examples/bad-yaw-reader).
    pub struct AircraftState {
        pub bank_rad: f64 = core::f64::consts::PI,
        pub roll_rate_rad_s: f64 = 6.0,
        pub yaw_rate_rad_s: f64 = 6.0,
        pub sideslip_rad: f64 = 0.6,
        pub aileron_rad: f64 = 0.7,
        pub rudder_rad: f64 = 0.7,
        pub sim_time_s: f64 = 1.0e7,
    }
}
// ANCHOR_END: input

// ANCHOR: task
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
    /// `[yaw_damper] rudder_limit_rad`.
    rudder_limit_rad: f64,
}

impl Task for YawDamper {
    fn connect(&mut self) {
        self.command.connect();
    }

    fn step(&mut self, r: &Release) {
        let limit = self.rudder_limit_rad;
        let input = self.state.read_at(r.logical_ns);
        let Some(s) = input.value.filter(|_| input.fresh) else {
            return;
        };
        // First-order washout, fixed step: y += a·(y + Δr) − y, a = τ/(τ + Δt).
        let a = self.p.washout_s / (self.p.washout_s + r.period_ns as f64 * 1e-9);
        let rate = s.yaw_rate_rad_s;
        self.washed = a * (self.washed + rate - self.last_rate.unwrap_or(rate));
        self.last_rate = Some(rate);
        let _ = self.command.publish(YawDamperCommand {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: s.header.origin_ns,
                ..Default::default()
            },
            rudder_rad: (-self.p.gain * self.washed).clamp(-limit, limit),
            washed_yaw_rate_rad_s: self.washed,
        });
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.state),
            PortReport::of_writer(&self.command),
        ]
    }
}
// ANCHOR_END: task

// ANCHOR: bundle
/// `[yaw_damper]`: the damper's rudder authority, a deployment-wide setting of this bundle.
#[derive(serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct Section {
    /// Largest rudder command, rad (the aircraft's rudder travels 0.7 rad).
    #[serde(default = "default_limit")]
    rudder_limit_rad: f64,
}

fn default_limit() -> f64 {
    0.5
}

impl Section {
    fn of(d: &Deployment) -> Result<Self, String> {
        let s: Section = match d.sections.get("yaw_damper") {
            None => toml::from_str("").map_err(|e| e.to_string())?,
            Some(v) => v
                .clone()
                .try_into()
                .map_err(|e: toml::de::Error| e.message().to_string())?,
        };
        if !(s.rudder_limit_rad > 0.0 && s.rudder_limit_rad <= 0.7) {
            return Err(format!(
                "rudder_limit_rad {} is outside (0, 0.7] rad",
                s.rudder_limit_rad
            ));
        }
        Ok(s)
    }
}

/// This crate as a bundle: its section and its report.
struct YawBundle;

impl Bundle for YawBundle {
    fn info(&self) -> BundleInfo {
        BundleInfo {
            name: "yaw-damper".into(),
            sections: vec![SectionInfo {
                name: "yaw_damper".into(),
                doc: "the yaw damper's rudder authority".into(),
                schema: serde_json::json!({
                    "type": "object",
                    "additionalProperties": false,
                    "properties": {
                        "rudder_limit_rad": {
                            "type": "number", "default": 0.5, "exclusiveMinimum": 0.0, "maximum": 0.7,
                            "description": "Largest rudder command, rad"
                        }
                    }
                }),
            }],
            evaluates: true,
        }
    }

    fn check(
        &self,
        d: &Deployment,
        _base: Option<&Path>,
        origin: &str,
    ) -> Result<Files, ConfigError> {
        Section::of(d).map_err(|problem| ConfigError::Invalid {
            file: origin.into(),
            key: "yaw_damper".into(),
            problem,
            fix: "give `rudder_limit_rad` in (0, 0.7] rad, the only key of [yaw_damper]".into(),
        })?;
        Ok(Files::new())
    }

    fn evaluator(&self, d: &Deployment, _files: &Files) -> Box<dyn Evaluator> {
        Box::new(YawScore {
            limit: Section::of(d).map(|s| s.rudder_limit_rad).unwrap_or(0.5),
            ..Default::default()
        })
    }
}

/// The report's `yaw_damper` section, from the recorded `yaw.damper` topic.
#[derive(Default)]
struct YawScore {
    limit: f64,
    commands: u64,
    saturated: u64,
    max_rudder: f64,
    sum_sq_rate: f64,
}

impl Evaluator for YawScore {
    fn wants(&self, _topic: &str, type_name: &str) -> bool {
        type_name == YawDamperCommand::TYPE_NAME
    }

    fn observe(&mut self, _topic: &str, type_name: &str, bytes: &[u8]) {
        if type_name != YawDamperCommand::TYPE_NAME
            || bytes.len() != std::mem::size_of::<YawDamperCommand>()
        {
            return;
        }
        // SAFETY: a message is plain old data; the length is checked.
        let c = unsafe { std::ptr::read_unaligned(bytes.as_ptr() as *const YawDamperCommand) };
        self.commands += 1;
        self.max_rudder = self.max_rudder.max(c.rudder_rad.abs());
        self.saturated += (c.rudder_rad.abs() >= self.limit) as u64;
        self.sum_sq_rate += c.washed_yaw_rate_rad_s * c.washed_yaw_rate_rad_s;
    }

    fn sections(&self, _d: &Deployment) -> Vec<ReportSection> {
        if self.commands == 0 {
            return Vec::new();
        }
        let rms = (self.sum_sq_rate / self.commands as f64).sqrt();
        vec![ReportSection {
            name: "yaw_damper".into(),
            value: serde_json::json!({
                "commands": self.commands,
                "max_rudder_rad": self.max_rudder,
                "rudder_limit_rad": self.limit,
                "saturated": self.saturated,
                "washed_yaw_rate_rms_rad_s": rms,
            }),
            text: format!(
                "yaw damper: {} commands, max |rudder| {:.4} rad of {:.2}, {} at the limit, washed yaw rate RMS {:.2e} rad/s\n",
                self.commands, self.max_rudder, self.limit, self.saturated, rms
            ),
        }]
    }
}

// ANCHOR_END: bundle

// ANCHOR: main
fn main() -> std::process::ExitCode {
    Registry::new()
        .bundle(YawBundle)
        .kind(
            Kind::new("yaw-damper", |ctx: &mut Context| {
                Ok(YawDamper {
                    state: ctx.reader("state")?,
                    command: ctx.writer("command")?,
                    p: ctx.params()?,
                    washed: 0.0,
                    last_rate: None,
                    rudder_limit_rad: ctx
                        .section::<Section>("yaw_damper")?
                        .map_or(0.5, |s| s.rudder_limit_rad),
                })
            })
            .input::<AircraftState>("state")
            .output::<YawDamperCommand>("command"),
        )
        .main()
}
// ANCHOR_END: main
