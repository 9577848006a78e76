//! Bundles: sets of service binaries that own deployment sections and score runs, plugged in
//! through the process boundary.
//!
//! The core (the schema, the launcher, the report) knows no task kind, no message type and no
//! section of any bundle. A service binary that belongs to a bundle says so in its manifest
//! ([`BundleInfo`]: the bundle's name, the top-level tables of a deployment file it owns with
//! their schema, whether it scores runs). The launcher then asks that binary, as a process:
//!
//! - `BINARY --check-sections` ([`CheckRequest`] on stdin, [`CheckResponse`] on stdout): check
//!   the bundle's sections of a deployment, read the files they name, and refuse what its
//!   services could not fly;
//! - `BINARY --evaluate` ([`EvaluateRequest`] / [`EvaluateResponse`]): read a run's recording
//!   and write the bundle's sections of the report, and its plots.
//!
//! The bundle's side of both is the [`Bundle`] trait, which a binary hands to the service
//! runtime (`launch::service::ServiceBinary::bundle`, or `component::Registry::bundle`). The
//! flight bundle plugs in exactly so; no binary is linked into `skybus`, and nothing is loaded
//! dynamically.

use super::{ConfigError, Deployment};
use crate::msg::MessageLayout;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Auxiliary files by key: (origin, text), read once at load and handed to the services in the
/// plan, so that no service needs file access.
pub type Files = BTreeMap<String, (String, String)>;

/// One top-level table of a deployment file that a bundle owns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SectionInfo {
    /// Its key in the file (`[aircraft]` → `aircraft`).
    pub name: String,
    /// What it configures, in a line.
    #[serde(default)]
    pub doc: String,
    /// Its keys as a JSON Schema (types, defaults, descriptions): what `check --json` and the
    /// book show, and what an editor can validate against.
    #[serde(default)]
    pub schema: serde_json::Value,
}

/// What a service binary's manifest says of the bundle it belongs to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleInfo {
    /// The bundle's name (`flight`); binaries of one bundle answer alike.
    pub name: String,
    /// The deployment sections it owns.
    #[serde(default)]
    pub sections: Vec<SectionInfo>,
    /// It writes report sections from a run's recording (`--evaluate`).
    #[serde(default)]
    pub evaluates: bool,
}

/// A refusal of a bundle's own, before anything starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleRefusal {
    /// The file to mend.
    pub file: String,
    /// What the bundle's services could not fly.
    pub message: String,
    /// How to mend it.
    pub fix: String,
}

/// One section of a run's report, produced by a bundle's [`Evaluator`].
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Section {
    /// Its key in `report.json`.
    pub name: String,
    /// Its value in `report.json`.
    pub value: serde_json::Value,
    /// What the printed report says of it.
    pub text: String,
}

/// Scores a run from what it recorded: sees every recorded sample, topic by topic in order,
/// then writes its report sections and plots.
pub trait Evaluator: Send {
    /// Whether it observes `topic` (message type `type_name`) at all. The recording's other
    /// topics are then not decoded for it: a 120 s lockstep recording is a million samples, and
    /// decoding the ones nobody scores was most of a lockstep run's time. Default: every topic.
    fn wants(&self, _topic: &str, _type_name: &str) -> bool {
        true
    }
    /// One recorded sample of `topic` (message type `type_name`), as its bytes.
    fn observe(&mut self, topic: &str, type_name: &str, bytes: &[u8]);
    /// The report sections of deployment `d` (none if the run had nothing to score).
    fn sections(&self, d: &Deployment) -> Vec<Section>;
    /// Writes its plots into `dir` (SVG); `title` names the run.
    fn plots(&self, _dir: &Path, _title: &str) -> Result<(), String> {
        Ok(())
    }
}

/// The evaluator of a bundle that scores nothing.
pub struct NoEvaluation;

impl Evaluator for NoEvaluation {
    fn wants(&self, _: &str, _: &str) -> bool {
        false
    }
    fn observe(&mut self, _: &str, _: &str, _: &[u8]) {}
    fn sections(&self, _: &Deployment) -> Vec<Section> {
        Vec::new()
    }
}

/// The bundle's side of the protocol: what a bundle's binaries answer. Every method but
/// [`Bundle::info`] has a default that adds nothing.
pub trait Bundle: Send + Sync {
    /// Its name, sections and whether it evaluates (what `--describe` prints).
    fn info(&self) -> BundleInfo;
    /// Message types a deployment may name by type name (`[[external]] writes`, declared
    /// ports) besides those on the kinds' ports.
    fn messages(&self) -> Vec<MessageLayout> {
        Vec::new()
    }
    /// Checks the bundle's sections of `d` and reads the files they name, relative to `base`
    /// (`None`: a deployment without a directory, e.g. one embedded in a binary, whose files
    /// must be embedded too). Errors name `origin` and the key.
    fn check(
        &self,
        _d: &Deployment,
        _base: Option<&Path>,
        _origin: &str,
    ) -> Result<Files, ConfigError> {
        Ok(Files::new())
    }
    /// Refuses a deployment the bundle's services could not fly (after it checked, with the
    /// files it read).
    fn admit(&self, _d: &Deployment, _files: &Files, _origin: &str) -> Result<(), BundleRefusal> {
        Ok(())
    }
    /// A fresh scorer for a run of `d` (with the files the run read).
    fn evaluator(&self, _d: &Deployment, _files: &Files) -> Box<dyn Evaluator> {
        Box::new(NoEvaluation)
    }
}

/// What `--check-sections` reads on stdin.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct CheckRequest {
    /// The deployment file, as errors name it.
    pub origin: String,
    /// The directory its relative paths start from (`None`: embedded).
    pub base: Option<PathBuf>,
    /// The deployment whose sections are checked.
    pub deployment: Deployment,
}

/// What `--check-sections` prints: the files read, or why the deployment is refused.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct CheckResponse {
    /// The files the sections name, read by the bundle.
    #[serde(default)]
    pub files: Files,
    /// A section is malformed (file, key, problem, fix).
    #[serde(default)]
    pub error: Option<ConfigErrorRecord>,
    /// The sections are well formed, but the bundle's services could not fly them.
    #[serde(default)]
    pub refusal: Option<BundleRefusal>,
}

/// A [`ConfigError`] as it crosses the process boundary.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum ConfigErrorRecord {
    /// [`ConfigError::Read`].
    Read {
        /// The file.
        file: String,
        /// Why it cannot be read.
        reason: String,
    },
    /// [`ConfigError::Parse`].
    Parse {
        /// The file.
        file: String,
        /// The parser's message.
        message: String,
    },
    /// [`ConfigError::Invalid`].
    Invalid {
        /// The file.
        file: String,
        /// The key.
        key: String,
        /// What is wrong.
        problem: String,
        /// How to mend it.
        fix: String,
    },
}

impl From<&ConfigError> for ConfigErrorRecord {
    fn from(e: &ConfigError) -> Self {
        match e.clone() {
            ConfigError::Read { file, reason } => Self::Read { file, reason },
            ConfigError::Parse { file, message } => Self::Parse { file, message },
            ConfigError::Invalid {
                file,
                key,
                problem,
                fix,
            } => Self::Invalid {
                file,
                key,
                problem,
                fix,
            },
        }
    }
}

impl From<ConfigErrorRecord> for ConfigError {
    fn from(e: ConfigErrorRecord) -> Self {
        match e {
            ConfigErrorRecord::Read { file, reason } => Self::Read { file, reason },
            ConfigErrorRecord::Parse { file, message } => Self::Parse { file, message },
            ConfigErrorRecord::Invalid {
                file,
                key,
                problem,
                fix,
            } => Self::Invalid {
                file,
                key,
                problem,
                fix,
            },
        }
    }
}

/// What `--evaluate` reads on stdin.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EvaluateRequest {
    /// The deployment that ran.
    pub deployment: Deployment,
    /// The files its sections named, as read at load.
    #[serde(default)]
    pub files: Files,
    /// The run's MCAP recording.
    pub recording: PathBuf,
    /// Where the plots go (SVG).
    pub plots_dir: PathBuf,
    /// What the plots' titles call the run.
    pub title: String,
}

/// What `--evaluate` prints.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct EvaluateResponse {
    /// The bundle's report sections.
    pub sections: Vec<Section>,
    /// The plots could not be written (the sections stand).
    #[serde(default)]
    pub plot_error: Option<String>,
}

/// The bundle side of `--check-sections`: answers `req` with `bundle`.
pub fn answer_check(bundle: &dyn Bundle, req: &CheckRequest) -> CheckResponse {
    match bundle.check(&req.deployment, req.base.as_deref(), &req.origin) {
        Err(e) => CheckResponse {
            error: Some((&e).into()),
            ..Default::default()
        },
        Ok(files) => {
            let refusal = bundle.admit(&req.deployment, &files, &req.origin).err();
            CheckResponse {
                files,
                error: None,
                refusal,
            }
        }
    }
}

/// The bundle side of `--evaluate`: reads the recording and scores it with `bundle`.
pub fn answer_evaluate(
    bundle: &dyn Bundle,
    req: &EvaluateRequest,
    read_recording: impl FnOnce(
        &Path,
        &dyn Fn(&str, &str) -> bool,
    ) -> Result<Vec<RecordedTopic>, String>,
) -> Result<EvaluateResponse, String> {
    let mut eval = bundle.evaluator(&req.deployment, &req.files);
    let topics = read_recording(&req.recording, &|topic, type_name| {
        eval.wants(topic, type_name)
    })?;
    for t in topics {
        for bytes in &t.samples {
            eval.observe(&t.topic, &t.type_name, bytes);
        }
    }
    let plot_error = std::fs::create_dir_all(&req.plots_dir)
        .map_err(|e| format!("{}: {e}", req.plots_dir.display()))
        .and_then(|()| eval.plots(&req.plots_dir, &req.title))
        .err();
    Ok(EvaluateResponse {
        sections: eval.sections(&req.deployment),
        plot_error,
    })
}

/// One topic of a recording as an evaluator sees it.
#[derive(Debug, Clone)]
pub struct RecordedTopic {
    /// The topic.
    pub topic: String,
    /// Its message type name.
    pub type_name: String,
    /// Its samples in recorded order.
    pub samples: Vec<Vec<u8>>,
}

/// Runs `binary --flag` with `request` as JSON on stdin and parses its JSON answer.
pub fn ask<Q: Serialize, A: serde::de::DeserializeOwned>(
    binary: &Path,
    flag: &str,
    request: &Q,
) -> Result<A, String> {
    use std::io::Write;
    use std::process::{Command, Stdio};
    let mut child = Command::new(binary)
        .arg(flag)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot run `{} {flag}`: {e}", binary.display()))?;
    let body = serde_json::to_vec(request).map_err(|e| e.to_string())?;
    let mut stdin = child.stdin.take().expect("piped");
    // Written from a thread: a large request must not deadlock against a full stdout pipe.
    let writer = std::thread::spawn(move || stdin.write_all(&body));
    let out = child
        .wait_with_output()
        .map_err(|e| format!("`{} {flag}`: {e}", binary.display()))?;
    let _ = writer.join();
    if !out.status.success() {
        return Err(format!(
            "`{} {flag}` failed ({}): {}",
            binary.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    serde_json::from_slice(&out.stdout).map_err(|e| {
        format!(
            "`{} {flag}` did not answer in JSON ({e}): {}",
            binary.display(),
            String::from_utf8_lossy(&out.stdout).trim()
        )
    })
}
