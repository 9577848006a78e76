//! The flight bundle: the services the default deployment flies (the seven papers' algorithms,
//! the plants and the sensors), on the same public API as any user's crate. The core below
//! (`msg`, `bus`, `exec`, `sched`, `metrics`, `config`, `launch`, `report`) knows none of it:
//! its binaries are processes that describe the bundle's kinds and sections (`--describe`),
//! check them (`--check-sections`) and score a run from its recording (`--evaluate`), exactly
//! as a user's bundle would.
//!
//! - [`msg`]: its message types; [`kinds`]: its task kinds and their ports;
//! - [`settings`]: its sections of a deployment file;
//! - [`record`], [`score`], [`plots`]: the report's `flight` section, from the recording;
//! - the task bodies are in `crate::tasks`, the algorithms in `crate::algo`, the plants and
//!   sensors in `crate::sim`.

pub mod algo;
pub mod analyze;
pub mod cli;
pub mod kinds;
pub mod msg;
pub mod plots;
pub mod record;
pub mod score;
pub mod settings;
pub mod sim;
pub mod tasks;
#[cfg(test)]
mod tests;

pub use kinds::TaskKind;
pub use settings::FlightSettings;

use skybus::bus::Domain;
use skybus::config::{
    Bundle, BundleInfo, BundleRefusal, ConfigError, Deployment, Evaluator, Files, Plan, Section,
    TaskSpec,
};
use skybus::exec::Task;
use skybus::launch::service::ServiceBinary;
use skybus::msg::MessageLayout;
use std::path::Path;

/// The embedded default deployment.
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../../config/default.toml");
/// Name under which the embedded default deployment reports itself in errors.
pub const DEFAULT_ORIGIN: &str = "<embedded>/config/default.toml";
pub use crate::sim::{DEFAULT_AIRCRAFT, TU154B_LONGITUDINAL};
const DEFAULT_AIRCRAFT_ORIGIN: &str = "<embedded>/config/aircraft/heavy-transport.toml";

/// Keys of the files the flight sections name (`LoadedDeployment::files`, `Plan::files`).
pub const AIRCRAFT_FILE: &str = "aircraft";
pub const SUN_LAYOUT_FILE: &str = "sun_sensor.layout";
pub const IDENTIFICATION_INPUT_FILE: &str = "identification.input";

/// The flight bundle.
pub struct Flight;

/// The flight bundle, as its binaries hand it to the service runtime.
pub static FLIGHT: Flight = Flight;

impl Bundle for Flight {
    fn info(&self) -> BundleInfo {
        BundleInfo {
            name: "flight".into(),
            sections: settings::section_infos(),
            evaluates: true,
        }
    }

    fn messages(&self) -> Vec<MessageLayout> {
        msg::MsgKind::ALL.iter().map(|k| k.layout()).collect()
    }

    fn check(
        &self,
        d: &Deployment,
        base: Option<&Path>,
        origin: &str,
    ) -> Result<Files, ConfigError> {
        let s = FlightSettings::parse(d, origin)?;
        let mut files = Files::new();
        // The embedded deployment flies the embedded aircraft (its file names the same one).
        let aircraft = if s.aircraft.file == settings::EMBEDDED_AIRCRAFT || base.is_none() {
            (
                DEFAULT_AIRCRAFT_ORIGIN.to_string(),
                DEFAULT_AIRCRAFT.to_string(),
            )
        } else {
            read_file(
                base,
                origin,
                "aircraft.file",
                &s.aircraft.file,
                "give a path relative to the deployment file, or \"embedded:heavy-transport\"",
            )?
        };
        // The aircraft file must parse and be physically sensible before anything starts.
        parse_aircraft(&aircraft.0, &aircraft.1)?;
        files.insert(AIRCRAFT_FILE.into(), aircraft);
        // So must a sun-sensor layout and an identification record.
        let relative = "give a path relative to the deployment file";
        if let Some(rel) = &s.sun_sensor.layout {
            let (o, t) = read_file(base, origin, SUN_LAYOUT_FILE, rel, relative)?;
            crate::algo::sun_sensor::DetectorLayout::from_toml_str(&t, &o).map_err(|e| {
                ConfigError::Parse {
                    file: o.clone(),
                    message: e.to_string(),
                }
            })?;
            files.insert(SUN_LAYOUT_FILE.into(), (o, t));
        }
        if let Some(rel) = &s.identification.input {
            let (o, t) = read_file(base, origin, IDENTIFICATION_INPUT_FILE, rel, relative)?;
            crate::algo::identification::parse_csv(&t).map_err(|e| ConfigError::Parse {
                file: o.clone(),
                message: e.to_string(),
            })?;
            files.insert(IDENTIFICATION_INPUT_FILE.into(), (o, t));
        }
        Ok(files)
    }

    /// An autopilot whose desired dynamics the aircraft cannot realise, or bank commands it
    /// cannot fly, are refused.
    fn admit(&self, d: &Deployment, files: &Files, origin: &str) -> Result<(), BundleRefusal> {
        if !d
            .tasks()
            .any(|(_, t)| t.kind == TaskKind::RollAutopilot.name())
        {
            return Ok(());
        }
        let design_fix =
            "choose desired dynamics (time constants, damping) the aircraft can realise";
        let refusal = |file: &str, message: String, fix: &str| BundleRefusal {
            file: file.into(),
            message,
            fix: fix.into(),
        };
        let s = FlightSettings::parse(d, origin)
            .map_err(|e| refusal(origin, e.to_string(), design_fix))?;
        let (aircraft_origin, text) = &files[AIRCRAFT_FILE];
        let file = crate::sim::aircraft::AircraftFile::from_toml_str(text, aircraft_origin)
            .map_err(|e| refusal(aircraft_origin, e.to_string(), design_fix))?;
        let cond = s.flight_condition(&file);
        crate::tasks::autopilot_design(&file, &cond, &s.roll_autopilot)
            .map_err(|e| refusal(origin, e.to_string(), design_fix))?;
        crate::tasks::check_bank_commands(
            &file,
            &cond,
            &s.scenario.bank_steps,
            s.roll_autopilot.bank_command_rate_deg_s,
        )
        .map_err(|r| refusal(origin, r.message, &r.fix))
    }

    fn evaluator(&self, d: &Deployment, _files: &Files) -> Box<dyn Evaluator> {
        Box::new(FlightEvaluation {
            settings: FlightSettings::of(d).ok(),
            rec: record::Recording::default(),
        })
    }
}

/// File `rel` of key `key`, relative to `base` (none: the deployment is embedded and names a
/// file it cannot have).
fn read_file(
    base: Option<&Path>,
    origin: &str,
    key: &str,
    rel: &str,
    fix: &str,
) -> Result<(String, String), ConfigError> {
    let invalid = |problem: String| ConfigError::Invalid {
        file: origin.into(),
        key: key.into(),
        problem,
        fix: fix.into(),
    };
    let base = base.ok_or_else(|| {
        invalid(format!(
            "`{rel}` cannot be read from an embedded deployment"
        ))
    })?;
    let p = base.join(rel);
    let text = std::fs::read_to_string(&p)
        .map_err(|e| invalid(format!("cannot read `{}`: {e}", p.display())))?;
    Ok((p.display().to_string(), text))
}

/// The flight's scorer: keeps what it needs of the recording, then writes the `flight` section.
struct FlightEvaluation {
    settings: Option<FlightSettings>,
    rec: record::Recording,
}

impl Evaluator for FlightEvaluation {
    fn wants(&self, _topic: &str, type_name: &str) -> bool {
        record::Recording::wants(type_name)
    }

    fn observe(&mut self, _topic: &str, type_name: &str, bytes: &[u8]) {
        self.rec.observe(type_name, bytes);
    }

    fn sections(&self, d: &Deployment) -> Vec<Section> {
        // A deployment that flies none of the bundle's kinds has no flight to score.
        let flies = d
            .tasks()
            .any(|(_, t)| TaskKind::from_name(&t.kind).is_some());
        let Some(s) = self.settings.as_ref().filter(|_| flies) else {
            return Vec::new();
        };
        let f = score::flight(d, s, &self.rec);
        vec![Section {
            name: "flight".into(),
            value: serde_json::to_value(&f).expect("the flight report serialises"),
            text: score::text(&f),
        }]
    }

    /// `bank_capture.svg` (the flown trajectory) and `deck_prediction_error.svg`.
    fn plots(&self, dir: &Path, title: &str) -> Result<(), String> {
        plots::bank_capture(
            &dir.join("bank_capture.svg"),
            &format!("{title}: flown trajectory"),
            &self.rec.trajectory(4000),
        )?;
        plots::prediction_error(
            &dir.join("deck_prediction_error.svg"),
            &self.rec.prediction_errors(),
        )
    }
}

/// An aircraft file, checked (it must parse and be physically sensible); errors name it.
fn parse_aircraft(
    origin: &str,
    text: &str,
) -> Result<crate::sim::aircraft::AircraftFile, ConfigError> {
    crate::sim::aircraft::AircraftFile::from_toml_str(text, origin).map_err(|e| {
        ConfigError::Parse {
            file: origin.into(),
            message: e.to_string(),
        }
    })
}

/// The catalog of a deployment of flight services only, known without running a binary (what
/// `--describe` of every flight binary adds up to): for tests and tools that build the
/// bundle's tasks in one process.
pub fn catalog() -> skybus::config::Catalog {
    let mut c = skybus::config::Catalog::default();
    for k in TaskKind::ALL {
        let binary = format!("skybus-{}", k.name());
        c.provides.insert(
            binary,
            TaskKind::ALL.iter().map(|k| k.name().to_string()).collect(),
        );
        c.kinds.insert(k.name().to_string(), k.info());
    }
    for m in FLIGHT.messages() {
        c.messages.insert(m.type_name.clone(), m);
    }
    c.bundles.insert(
        "flight".into(),
        skybus::config::BundleEntry {
            info: FLIGHT.info(),
            binary: "skybus-aircraft".into(),
        },
    );
    c
}

/// Builds task `spec` of any flight kind (`Err` naming the kind when it is not one).
pub fn build_task(
    plan: &Plan,
    spec: &TaskSpec,
    domain: &Domain,
    node: &str,
) -> Result<Box<dyn Task>, String> {
    let kind = TaskKind::from_name(&spec.kind)
        .ok_or_else(|| format!("kind `{}` is not one of the flight bundle's", spec.kind))?;
    crate::tasks::build(kind, plan, spec, domain, node)
}

/// The `main` of the flight bundle's service binary for `kind`. Every flight binary builds
/// every flight kind (so lockstep and replay host the bundle's services in one process),
/// belongs to the flight bundle and answers for it; the aircraft binary also derives aircraft
/// files from JSBSim (`skybus aircraft from-jsbsim …`).
pub fn service_main(kind: TaskKind) -> std::process::ExitCode {
    let kinds = TaskKind::ALL.iter().map(|k| k.info()).collect();
    let mut binary = ServiceBinary::new(
        kinds,
        std::sync::Arc::new(
            |plan: &Plan, spec: &TaskSpec, domain: &Domain, node: &str| {
                build_task(plan, spec, domain, node)
            },
        ),
    )
    .bundle(std::sync::Arc::new(Flight));
    if kind == TaskKind::Aircraft {
        binary = binary.command("from-jsbsim", cli::aircraft::from_jsbsim_main);
    }
    binary.main()
}
