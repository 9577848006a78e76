//! Deployments: which services run, their tasks (period, deadline, WCET budget, core), how task
//! ports are wired to topics, and the sections their bundles own.
//!
//! Parsing is strict; every error names the file, the key and the fix. Loading a deployment
//! asks every service binary it names for its manifest (`--describe`), and every bundle among
//! them to check its sections (`--check-sections`, see [`bundle`]): the core itself knows no
//! bundle.

pub mod bundle;
pub mod catalog;
mod deployment;
pub mod fault;
pub mod group;
pub mod health;
mod overrides;
mod plan;
mod validate;

pub use bundle::{
    Bundle, BundleInfo, BundleRefusal, Evaluator, Files, NoEvaluation, Section, SectionInfo,
};
pub use catalog::{BundleEntry, Catalog, KindInfo, Manifest, PortInfo};
pub use deployment::*;
pub use fault::{InjectedFault, Injection};
pub use overrides::Override;
pub use plan::{Assignment, Plan};

use std::path::{Path, PathBuf};

/// A configuration error that says where and what.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ConfigError {
    /// A file cannot be read (or a binary asked about it cannot answer).
    #[error("{file}: cannot read: {reason}")]
    Read {
        /// The file.
        file: String,
        /// Why not.
        reason: String,
    },
    /// A file is not well-formed TOML for its schema.
    #[error("{file}: {message}")]
    Parse {
        /// The file.
        file: String,
        /// The parser's message (with the line, where known).
        message: String,
    },
    /// A value is refused.
    #[error("{file}: key `{key}`: {problem}; fix: {fix}")]
    Invalid {
        /// The file.
        file: String,
        /// The key, as a path into the file (`record.topics[0]`).
        key: String,
        /// What is wrong.
        problem: String,
        /// How to mend it.
        fix: String,
    },
}

/// A deployment with the files it refers to resolved and validated.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct LoadedDeployment {
    /// The file, as errors name it.
    pub origin: String,
    /// The directory its relative paths start from (`None`: a deployment without one, such as
    /// the one embedded in the `skybus` binary).
    pub base: Option<PathBuf>,
    /// The parsed and validated deployment.
    pub deployment: Deployment,
    /// Files the deployment's sections name, by key, as (origin, text): read once at load by
    /// the bundles, handed to the services in the plan.
    pub files: Files,
    /// The kinds the deployment can use, the binary of every service, the bundles.
    pub catalog: Catalog,
    /// What the bundles refused (a run and `check` stop at the first).
    #[serde(default)]
    pub refusals: Vec<BundleRefusal>,
    /// The `--set` overrides it was loaded with, as given.
    #[serde(default)]
    pub overrides: Vec<String>,
}

/// How to load: overrides of the file's values.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// `--set KEY=VALUE`, applied to the file's values before anything is checked.
    pub overrides: Vec<Override>,
}

/// Loads a deployment file; the files it names are relative to it.
pub fn load_file(path: &Path, opts: &LoadOptions) -> Result<LoadedDeployment, ConfigError> {
    let origin = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError::Read {
        file: origin.clone(),
        reason: e.to_string(),
    })?;
    let base = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => Path::new(".").to_path_buf(),
    };
    load_text(&text, &origin, Some(&base), opts)
}

/// Loads deployment `text`, named `origin` in errors; relative paths start at `base` (`None`:
/// it has no directory, and its bundles' files must be embedded in their binaries).
pub fn load_text(
    text: &str,
    origin: &str,
    base: Option<&Path>,
    opts: &LoadOptions,
) -> Result<LoadedDeployment, ConfigError> {
    let d = Deployment::parse_with(text, origin, &opts.overrides)?;
    finish(d, base, origin.to_string(), opts)
}

/// The catalog of a deployment: the manifest of every service binary it names (asked with
/// `--describe`), their kinds, messages and bundles.
pub fn catalog_for(d: &Deployment, base: &Path, origin: &str) -> Result<Catalog, ConfigError> {
    let mut c = Catalog::default();
    let binary_of = |s: &ServiceSpec| {
        let first = s.tasks.first().map(|t| t.kind.as_str()).unwrap_or("");
        catalog::resolve_binary(s.binary.as_deref(), first, base)
    };
    // Every binary is asked once, all at the same time.
    let manifests = catalog::describe_all(d.services.iter().map(binary_of).collect());
    for (i, s) in d.services.iter().enumerate() {
        let key_name = format!("service[{i}] ({}).binary", s.name);
        let invalid = |problem: String, fix: &str| ConfigError::Invalid {
            file: origin.into(),
            key: key_name.clone(),
            problem,
            fix: fix.into(),
        };
        let path = binary_of(s);
        // A binary beside skybus is named bare (found beside whichever skybus runs the plan,
        // `export systemd --bin-dir` included); one the file names by path, by its path.
        let key = match s.binary.as_deref() {
            Some(b) if b.contains('/') => path.display().to_string(),
            _ => path
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default(),
        };
        let m = manifests[&path].as_ref().map_err(|e| invalid(e.clone(), "name a skybus service binary (one that answers --describe), relative to the deployment file or beside skybus"))?;
        for k in &m.kinds {
            if let Some(prev) = c.kinds.get(&k.name) {
                if prev != k {
                    return Err(invalid(
                        format!(
                            "`{}` describes kind `{}` differently from another binary",
                            path.display(),
                            k.name
                        ),
                        "give kinds of different binaries different names",
                    ));
                }
            }
            c.kinds.insert(k.name.clone(), k.clone());
        }
        c.provides
            .entry(key.clone())
            .or_insert_with(|| m.kinds.iter().map(|k| k.name.clone()).collect());
        for l in &m.messages {
            c.messages.insert(l.type_name.clone(), l.clone());
        }
        if let Some(b) = &m.bundle {
            match c.bundles.get(&b.name) {
                Some(e) if e.info != *b => {
                    return Err(invalid(
                        format!(
                            "`{}` describes bundle `{}` differently from `{}`",
                            path.display(),
                            b.name,
                            e.binary
                        ),
                        "build every binary of a bundle from the same source",
                    ))
                }
                Some(_) => {}
                None => {
                    c.bundles.insert(
                        b.name.clone(),
                        BundleEntry {
                            info: b.clone(),
                            binary: key.clone(),
                        },
                    );
                }
            }
        }
        c.binaries.insert(s.name.clone(), key);
    }
    Ok(c)
}

/// Asks every bundle of `catalog` to check its sections of `d`: the files they read, merged,
/// and what they refuse.
fn check_bundles(
    d: &Deployment,
    base: Option<&Path>,
    origin: &str,
    catalog: &Catalog,
) -> Result<(Files, Vec<BundleRefusal>), ConfigError> {
    let mut files = Files::new();
    let mut refusals = Vec::new();
    let bin_dir = catalog::default_bin_dir();
    for (name, b) in &catalog.bundles {
        let binary = Catalog::binary_path(&b.binary, &bin_dir);
        let req = bundle::CheckRequest {
            origin: origin.into(),
            base: base.map(Path::to_path_buf),
            deployment: d.clone(),
        };
        let resp: bundle::CheckResponse =
            bundle::ask(&binary, "--check-sections", &req).map_err(|e| ConfigError::Read {
                file: origin.into(),
                reason: format!("bundle `{name}` could not check its sections: {e}"),
            })?;
        if let Some(e) = resp.error {
            return Err(e.into());
        }
        for (k, v) in resp.files {
            if files.contains_key(&k) {
                return Err(ConfigError::Invalid {
                    file: origin.into(),
                    key: k.clone(),
                    problem: format!(
                        "two bundles read a file under the same key (`{name}` is the second)"
                    ),
                    fix: "give the bundles' file keys their bundle's name as a prefix".into(),
                });
            }
            files.insert(k, v);
        }
        refusals.extend(resp.refusal);
    }
    Ok((files, refusals))
}

fn finish(
    deployment: Deployment,
    base: Option<&Path>,
    origin: String,
    opts: &LoadOptions,
) -> Result<LoadedDeployment, ConfigError> {
    let dot = PathBuf::from(".");
    let catalog = catalog_for(&deployment, base.unwrap_or(&dot), &origin)?;
    deployment.check_sections_claimed(&origin, &catalog)?;
    let (files, refusals) = check_bundles(&deployment, base, &origin, &catalog)?;
    deployment.validate_wiring(&origin, &catalog)?;
    Ok(LoadedDeployment {
        origin,
        base: base.map(Path::to_path_buf),
        deployment,
        files,
        catalog,
        refusals,
        overrides: opts.overrides.iter().map(|o| o.text.clone()).collect(),
    })
}
