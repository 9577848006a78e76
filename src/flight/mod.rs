//! The flight bundle: the services the default deployment flies (the seven papers' algorithms,
//! the plants and the sensors), on the same public API as any user's crate. The core below
//! (`msg`, `bus`, `exec`, `sched`, `metrics`, `config`, `launch`, `report`) knows none of it:
//! it is handed [`FLIGHT`], a [`Bundle`], by the `skybus` binary.
//!
//! - [`msg`]: its message types; [`kinds`]: its task kinds and their ports;
//! - [`settings`]: its sections of a deployment file;
//! - [`record`], [`score`], [`plots`]: the report's `flight` section, from the recording;
//! - the task bodies are in `crate::flight::tasks`, the algorithms in `crate::algo`, the plants and
//!   sensors in `crate::sim`.

pub mod kinds;
pub mod msg;
pub mod plots;
pub mod record;
pub mod score;
pub mod settings;
pub mod tasks;
#[cfg(test)]
mod tests;

pub use kinds::TaskKind;
pub use settings::FlightSettings;

use crate::bus::Domain;
use crate::config::{
    Bundle, BundleRefusal, ConfigError, Deployment, Evaluator, Files, KindInfo, LoadedDeployment,
    Plan, Section, TaskSpec,
};
use crate::exec::Task;
use crate::msg::MessageLayout;
use std::path::Path;

/// The embedded default deployment.
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../config/default.toml");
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

/// The flight bundle, as the `skybus` binary hands it to the core.
pub static FLIGHT: Flight = Flight;

impl Bundle for Flight {
    fn name(&self) -> &'static str {
        "flight"
    }

    fn kinds(&self) -> Vec<(KindInfo, &'static str)> {
        TaskKind::ALL
            .iter()
            .map(|k| (k.info(), k.binary()))
            .collect()
    }

    fn messages(&self) -> Vec<MessageLayout> {
        msg::MsgKind::ALL.iter().map(|k| k.layout()).collect()
    }

    fn sections(&self) -> &'static [&'static str] {
        settings::SECTIONS
    }

    fn default_deployment(&self) -> Option<(&'static str, &'static str)> {
        Some((DEFAULT_ORIGIN, DEFAULT_DEPLOYMENT))
    }

    fn load(
        &self,
        d: &Deployment,
        base: Option<&Path>,
        origin: &str,
    ) -> Result<Files, ConfigError> {
        let s = FlightSettings::parse(d, origin)?;
        let mut files = Files::new();
        let read = |key: &str, rel: &str, fix: &str| -> Result<(String, String), ConfigError> {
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
        };
        // The embedded deployment flies the embedded aircraft (its file names the same one).
        let aircraft = if s.aircraft.file == settings::EMBEDDED_AIRCRAFT || base.is_none() {
            (
                DEFAULT_AIRCRAFT_ORIGIN.to_string(),
                DEFAULT_AIRCRAFT.to_string(),
            )
        } else {
            read(
                "aircraft.file",
                &s.aircraft.file,
                "give a path relative to the deployment file, or \"embedded:heavy-transport\"",
            )?
        };
        // The aircraft file must parse and be physically sensible before anything starts.
        parse_aircraft(&aircraft.0, &aircraft.1)?;
        files.insert(AIRCRAFT_FILE.into(), aircraft);
        // So must a sun-sensor layout and an identification record.
        if let Some(rel) = &s.sun_sensor.layout {
            let (o, t) = read(
                SUN_LAYOUT_FILE,
                rel,
                "give a path relative to the deployment file",
            )?;
            crate::algo::sun_sensor::DetectorLayout::from_toml_str(&t, &o).map_err(|e| {
                ConfigError::Parse {
                    file: o.clone(),
                    message: e.to_string(),
                }
            })?;
            files.insert(SUN_LAYOUT_FILE.into(), (o, t));
        }
        if let Some(rel) = &s.identification.input {
            let (o, t) = read(
                IDENTIFICATION_INPUT_FILE,
                rel,
                "give a path relative to the deployment file",
            )?;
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
    fn admit(&self, loaded: &LoadedDeployment) -> Result<(), BundleRefusal> {
        let d = &loaded.deployment;
        if !d
            .tasks()
            .any(|(_, t)| t.kind == TaskKind::RollAutopilot.name())
        {
            return Ok(());
        }
        let design_fix =
            "choose desired dynamics (time constants, damping) the aircraft can realise";
        let s = FlightSettings::parse(d, &loaded.origin).map_err(|e| BundleRefusal {
            file: loaded.origin.clone(),
            message: e.to_string(),
            fix: design_fix.into(),
        })?;
        let (origin, text) = &loaded.files[AIRCRAFT_FILE];
        let file =
            crate::sim::aircraft::AircraftFile::from_toml_str(text, origin).map_err(|e| {
                BundleRefusal {
                    file: origin.clone(),
                    message: e.to_string(),
                    fix: design_fix.into(),
                }
            })?;
        let cond = s.flight_condition(&file);
        crate::flight::tasks::autopilot_design(&file, &cond, &s.roll_autopilot).map_err(|e| {
            BundleRefusal {
                file: loaded.origin.clone(),
                message: e.to_string(),
                fix: design_fix.into(),
            }
        })?;
        crate::flight::tasks::check_bank_commands(
            &file,
            &cond,
            &s.scenario.bank_steps,
            s.roll_autopilot.bank_command_rate_deg_s,
        )
        .map_err(|message| BundleRefusal {
            file: loaded.origin.clone(),
            message,
            fix: "command banks and a slew rate this aircraft can fly".into(),
        })
    }

    fn build(
        &self,
        plan: &Plan,
        spec: &TaskSpec,
        domain: &Domain,
        node: &str,
    ) -> Option<Result<Box<dyn Task>, String>> {
        let kind = TaskKind::from_name(&spec.kind)?;
        Some(crate::flight::tasks::build(kind, plan, spec, domain, node))
    }

    fn evaluator(&self, d: &Deployment) -> Box<dyn Evaluator> {
        Box::new(FlightEvaluation {
            settings: FlightSettings::of(d).ok(),
            rec: record::Recording::default(),
        })
    }
}

/// The flight's scorer: keeps what it needs of the recording, then writes the `flight` section.
struct FlightEvaluation {
    settings: Option<FlightSettings>,
    rec: record::Recording,
}

impl Evaluator for FlightEvaluation {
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

/// `loaded` flying another aircraft file (`run --aircraft FILE`): the file is checked as any
/// aircraft file is, and the deployment's flight condition becomes the file's own.
pub fn with_aircraft(
    mut loaded: LoadedDeployment,
    path: &Path,
) -> Result<LoadedDeployment, ConfigError> {
    let origin = std::fs::canonicalize(path)
        .unwrap_or_else(|_| path.to_path_buf())
        .display()
        .to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        file: origin.clone(),
        reason: e.to_string(),
    })?;
    let file = parse_aircraft(&origin, &text)?;
    let sections = &mut loaded.deployment.sections;
    let aircraft = sections
        .entry("aircraft")
        .or_insert_with(|| toml::Value::Table(Default::default()));
    if let Some(a) = aircraft.as_table_mut() {
        a.insert("file".into(), toml::Value::String(origin.clone()));
        a.insert(
            "speed_m_s".into(),
            toml::Value::Float(file.flight.speed_m_s),
        );
        a.insert(
            "pitch_deg".into(),
            toml::Value::Float(file.flight.pitch_deg),
        );
    }
    loaded.files.insert(AIRCRAFT_FILE.into(), (origin, text));
    Ok(loaded)
}

/// The `main` of the flight bundle's service binary for `kind`.
pub fn service_main(kind: TaskKind) -> std::process::ExitCode {
    crate::launch::service::run(
        &kind.manifest(),
        std::sync::Arc::new(
            |plan: &Plan, spec: &TaskSpec, domain: &Domain, node: &str| {
                FLIGHT.build_task(plan, spec, domain, node)
            },
        ),
    )
}
