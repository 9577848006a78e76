//! Deployments: which services run, their tasks (period, deadline, WCET budget, core), how task
//! ports are wired to topics, and the algorithm and scenario settings.
//!
//! Parsing is strict (`deny_unknown_fields`); every error names the file, the key and the fix.
//! The default deployment (`config/default.toml`) and its aircraft are compiled into the binary.

pub mod catalog;
mod deployment;
pub mod fault;
mod kinds;
mod plan;

pub use catalog::{Catalog, KindInfo, Manifest, PortInfo};
pub use deployment::*;
pub use fault::{InjectedFault, Injection};
pub use kinds::{PortDir, PortSpec, TaskKind};
pub use plan::{Assignment, Plan};

use std::path::{Path, PathBuf};

/// The embedded default deployment.
pub const DEFAULT_DEPLOYMENT: &str = include_str!("../../config/default.toml");
/// The embedded default aircraft.
pub const DEFAULT_AIRCRAFT: &str = include_str!("../../config/aircraft/heavy-transport.toml");
/// The embedded Tu-154B-like longitudinal model for `analyze identification`.
pub const TU154B_LONGITUDINAL: &str =
    include_str!("../../config/aircraft/tu154b-longitudinal.toml");
/// Name under which the embedded default deployment reports itself in errors.
pub const DEFAULT_ORIGIN: &str = "<embedded>/config/default.toml";

/// A configuration error that says where and what.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{file}: cannot read: {reason}")]
    Read { file: String, reason: String },
    #[error("{file}: {message}")]
    Parse { file: String, message: String },
    #[error("{file}: key `{key}`: {problem}; fix: {fix}")]
    Invalid {
        file: String,
        key: String,
        problem: String,
        fix: String,
    },
}

/// A deployment with the files it refers to resolved and validated.
#[derive(Debug, Clone)]
pub struct LoadedDeployment {
    pub origin: String,
    pub deployment: Deployment,
    /// Text of the aircraft file, handed to the services so they need no file access.
    pub aircraft_toml: String,
    pub aircraft_origin: String,
    /// Other files the deployment names (sun-sensor layout, identification record), by key,
    /// as (origin, text): read once at load, handed to the services in the plan.
    pub files: std::collections::BTreeMap<String, (String, String)>,
    /// The kinds the deployment can use and the binary of every service.
    pub catalog: Catalog,
}

/// Keys of [`LoadedDeployment::files`].
pub const SUN_LAYOUT_FILE: &str = "sun_sensor.layout";
pub const IDENTIFICATION_INPUT_FILE: &str = "identification.input";

/// Loads the embedded default deployment.
pub fn load_default() -> Result<LoadedDeployment, ConfigError> {
    let d = Deployment::parse(DEFAULT_DEPLOYMENT, DEFAULT_ORIGIN)?;
    let aircraft_origin = "<embedded>/config/aircraft/heavy-transport.toml".to_string();
    finish(
        d,
        Path::new("."),
        DEFAULT_ORIGIN.into(),
        DEFAULT_AIRCRAFT.into(),
        aircraft_origin,
        Default::default(),
    )
}

/// Loads a deployment file; its aircraft path is relative to the deployment file.
pub fn load_file(path: &Path) -> Result<LoadedDeployment, ConfigError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        file: origin.clone(),
        reason: e.to_string(),
    })?;
    let d = Deployment::parse(&text, &origin)?;
    let (aircraft_toml, aircraft_origin) = if d.aircraft.file == EMBEDDED_AIRCRAFT {
        (
            DEFAULT_AIRCRAFT.to_string(),
            "<embedded>/config/aircraft/heavy-transport.toml".to_string(),
        )
    } else {
        let base = path
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_else(|| PathBuf::from("."));
        let ap = base.join(&d.aircraft.file);
        let t = std::fs::read_to_string(&ap).map_err(|e| ConfigError::Invalid {
            file: origin.clone(),
            key: "aircraft.file".into(),
            problem: format!("cannot read `{}`: {e}", ap.display()),
            fix: "give a path relative to the deployment file, or \"embedded:heavy-transport\""
                .into(),
        })?;
        (t, ap.display().to_string())
    };
    let base = path
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_else(|| PathBuf::from("."));
    let mut files = std::collections::BTreeMap::new();
    for (key, rel) in [
        (SUN_LAYOUT_FILE, d.sun_sensor.layout.clone()),
        (IDENTIFICATION_INPUT_FILE, d.identification.input.clone()),
    ] {
        let Some(rel) = rel else { continue };
        let p = base.join(&rel);
        let text = std::fs::read_to_string(&p).map_err(|e| ConfigError::Invalid {
            file: origin.clone(),
            key: key.into(),
            problem: format!("cannot read `{}`: {e}", p.display()),
            fix: "give a path relative to the deployment file".into(),
        })?;
        files.insert(key.to_string(), (p.display().to_string(), text));
    }
    finish(d, &base, origin, aircraft_toml, aircraft_origin, files)
}

/// `None` → the embedded default; `Some(path)` → that file.
pub fn load(path: Option<&Path>) -> Result<LoadedDeployment, ConfigError> {
    match path {
        None => load_default(),
        Some(p) => load_file(p),
    }
}

/// The catalog of a deployment: the flight bundle's kinds, plus the manifest of every service
/// binary that is not one of the bundle's (asked with `--describe`).
pub fn catalog_for(d: &Deployment, base: &Path, origin: &str) -> Result<Catalog, ConfigError> {
    let mut c = Catalog::builtin();
    for (i, s) in d.services.iter().enumerate() {
        let first = s.tasks.first().map(|t| t.kind.as_str()).unwrap_or("");
        let path = catalog::resolve_binary(s.binary.as_deref(), first, base);
        let bare = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let is_bundle = s.binary.as_deref().is_none_or(|b| !b.contains('/'))
            && TaskKind::ALL.iter().any(|k| k.binary() == bare);
        let key = if is_bundle {
            bare
        } else {
            path.display().to_string()
        };
        if !is_bundle && !c.provides.contains_key(&key) {
            let m = catalog::describe(&path).map_err(|e| ConfigError::Invalid {
                file: origin.into(),
                key: format!("service[{i}] ({}).binary", s.name),
                problem: e,
                fix: "name a skybus service binary (one that answers --describe), relative to the deployment file or beside skybus".into(),
            })?;
            for k in m.kinds {
                if let Some(prev) = c.kinds.get(&k.name) {
                    if prev != &k {
                        return Err(ConfigError::Invalid {
                            file: origin.into(),
                            key: format!("service[{i}] ({}).binary", s.name),
                            problem: format!(
                                "`{}` describes kind `{}` differently from another binary",
                                path.display(),
                                k.name
                            ),
                            fix: "give kinds of different binaries different names".into(),
                        });
                    }
                }
                c.provides
                    .entry(key.clone())
                    .or_default()
                    .push(k.name.clone());
                c.kinds.insert(k.name.clone(), k);
            }
        }
        c.binaries.insert(s.name.clone(), key);
    }
    Ok(c)
}

impl LoadedDeployment {
    /// The deployment flying another aircraft file (`run --aircraft FILE`): the file is checked
    /// as any aircraft file is, and the deployment's flight condition becomes the file's own.
    pub fn with_aircraft(mut self, path: &Path) -> Result<Self, ConfigError> {
        let origin = std::fs::canonicalize(path)
            .unwrap_or_else(|_| path.to_path_buf())
            .display()
            .to_string();
        let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
            file: origin.clone(),
            reason: e.to_string(),
        })?;
        let file =
            crate::sim::aircraft::AircraftFile::from_toml_str(&text, &origin).map_err(|e| {
                ConfigError::Parse {
                    file: origin.clone(),
                    message: e.to_string(),
                }
            })?;
        self.deployment.aircraft.file = origin.clone();
        self.deployment.aircraft.speed_m_s = file.flight.speed_m_s;
        self.deployment.aircraft.pitch_deg = file.flight.pitch_deg;
        self.aircraft_toml = text;
        self.aircraft_origin = origin;
        Ok(self)
    }
}

fn finish(
    deployment: Deployment,
    base: &Path,
    origin: String,
    aircraft_toml: String,
    aircraft_origin: String,
    files: std::collections::BTreeMap<String, (String, String)>,
) -> Result<LoadedDeployment, ConfigError> {
    // The aircraft file must parse and be physically sensible before anything starts.
    crate::sim::aircraft::AircraftFile::from_toml_str(&aircraft_toml, &aircraft_origin).map_err(
        |e| ConfigError::Parse {
            file: aircraft_origin.clone(),
            message: e.to_string(),
        },
    )?;
    // So must a sun-sensor layout and an identification record.
    if let Some((o, t)) = files.get(SUN_LAYOUT_FILE) {
        crate::algo::sun_sensor::DetectorLayout::from_toml_str(t, o).map_err(|e| {
            ConfigError::Parse {
                file: o.clone(),
                message: e.to_string(),
            }
        })?;
    }
    if let Some((o, t)) = files.get(IDENTIFICATION_INPUT_FILE) {
        crate::algo::identification::parse_csv(t).map_err(|e| ConfigError::Parse {
            file: o.clone(),
            message: e.to_string(),
        })?;
    }
    let catalog = catalog_for(&deployment, base, &origin)?;
    deployment.validate_wiring(&origin, &catalog)?;
    Ok(LoadedDeployment {
        origin,
        deployment,
        aircraft_toml,
        aircraft_origin,
        files,
        catalog,
    })
}

#[cfg(test)]
mod tests;
