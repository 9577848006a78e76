//! Deployments: which services run, their tasks (period, deadline, WCET budget, core), how task
//! ports are wired to topics, and the sections their bundle owns.
//!
//! Parsing is strict; every error names the file, the key and the fix. A deployment is loaded
//! with a [`Bundle`]: its kinds, its sections and the files they name (the flight bundle's
//! default deployment and aircraft are compiled into the binary).

pub mod bundle;
pub mod catalog;
mod deployment;
pub mod fault;
mod plan;
mod validate;

pub use bundle::{Bundle, BundleRefusal, Evaluator, Files, Section};
pub use catalog::{Catalog, KindInfo, Manifest, PortInfo};
pub use deployment::*;
pub use fault::{InjectedFault, Injection};
pub use plan::{Assignment, Plan};

use std::path::Path;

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
    /// Files the deployment's sections name, by key, as (origin, text): read once at load,
    /// handed to the services in the plan.
    pub files: Files,
    /// The kinds the deployment can use and the binary of every service.
    pub catalog: Catalog,
    /// The bundle it was loaded with.
    pub bundle: &'static dyn Bundle,
}

/// Loads `bundle`'s default deployment (the one flown without a file).
pub fn load_default(bundle: &'static dyn Bundle) -> Result<LoadedDeployment, ConfigError> {
    let Some((origin, text)) = bundle.default_deployment() else {
        return Err(ConfigError::Read {
            file: "<default>".into(),
            reason: format!(
                "bundle `{}` has no default deployment; name a file",
                bundle.name()
            ),
        });
    };
    let d = Deployment::parse(text, origin, bundle.sections())?;
    let files = bundle.load(&d, None, origin)?;
    finish(d, Path::new("."), origin.into(), files, bundle)
}

/// Loads a deployment file; the files it names are relative to it.
pub fn load_file(
    path: &Path,
    bundle: &'static dyn Bundle,
) -> Result<LoadedDeployment, ConfigError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        file: origin.clone(),
        reason: e.to_string(),
    })?;
    let d = Deployment::parse(&text, &origin, bundle.sections())?;
    let base = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => Path::new(".").to_path_buf(),
    };
    let files = bundle.load(&d, Some(&base), &origin)?;
    finish(d, &base, origin, files, bundle)
}

/// `None` → the bundle's default; `Some(path)` → that file.
pub fn load(
    path: Option<&Path>,
    bundle: &'static dyn Bundle,
) -> Result<LoadedDeployment, ConfigError> {
    match path {
        None => load_default(bundle),
        Some(p) => load_file(p, bundle),
    }
}

/// The catalog of a deployment: the flight bundle's kinds, plus the manifest of every service
/// binary that is not one of the bundle's (asked with `--describe`).
pub fn catalog_for(
    d: &Deployment,
    base: &Path,
    origin: &str,
    bundle: &dyn Bundle,
) -> Result<Catalog, ConfigError> {
    let mut c = Catalog::of_bundle(bundle);
    for (i, s) in d.services.iter().enumerate() {
        let first = s.tasks.first().map(|t| t.kind.as_str()).unwrap_or("");
        let path = catalog::resolve_binary(s.binary.as_deref(), first, base);
        let bare = path
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_default();
        let is_bundle =
            s.binary.as_deref().is_none_or(|b| !b.contains('/')) && c.provides.contains_key(&bare);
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

fn finish(
    deployment: Deployment,
    base: &Path,
    origin: String,
    files: Files,
    bundle: &'static dyn Bundle,
) -> Result<LoadedDeployment, ConfigError> {
    let catalog = catalog_for(&deployment, base, &origin, bundle)?;
    deployment.validate_wiring(&origin, &catalog)?;
    Ok(LoadedDeployment {
        origin,
        deployment,
        files,
        catalog,
        bundle,
    })
}
