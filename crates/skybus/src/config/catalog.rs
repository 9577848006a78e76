//! The task kinds a deployment may use, with their ports and the exact message layout of each
//! port: the kinds the flight bundle's binaries provide, plus whatever every other service
//! binary says about itself when asked `BINARY --describe`.
//!
//! Wiring is checked against this catalog, so a user's binary built from another crate is held
//! to the same rules as a built-in one: every port wired, one writer per topic, and a reader's
//! message type the writer's (same type name and same layout, or an error naming both sides).

use crate::msg::MessageLayout;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One port of a kind.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PortInfo {
    /// The port's name (the key a task wires in `inputs` or `outputs`).
    pub name: String,
    /// "in" or "out".
    pub dir: String,
    /// May be left unwired.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub optional: bool,
    /// For an output: how old its newest sample may be before readers count it stale, when
    /// that is not the task's period (a gateway's device sends at its own rate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stale_after_us: Option<u64>,
    /// The port's message type and its exact layout.
    #[serde(flatten)]
    pub layout: MessageLayout,
}

impl PortInfo {
    /// The port is an input (`dir == "in"`).
    pub fn is_input(&self) -> bool {
        self.dir == "in"
    }
}

/// One task kind: which binary runs it and its ports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KindInfo {
    /// The kind's name (what a task's `kind` says).
    pub name: String,
    /// Its ports.
    pub ports: Vec<PortInfo>,
    /// The kind's ports are whatever each task wires, each typed by the task's
    /// `params.ports.<port>.type` (a gateway's: it carries any message type).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub declared_ports: bool,
    /// Its outputs come from outside the deployment (a device, a simulator across a socket):
    /// the recording always keeps them, and replay feeds them from it instead of running it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub boundary: bool,
}

impl KindInfo {
    /// The port called `name`, if the kind has one.
    pub fn port(&self, name: &str) -> Option<&PortInfo> {
        self.ports.iter().find(|p| p.name == name)
    }
}

/// What `BINARY --describe` prints: one JSON object.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    /// Every kind the binary can build (a bundle's binaries may each build all of its kinds:
    /// lockstep and replay then host a bundle's services in one process).
    pub kinds: Vec<KindInfo>,
    /// The bundle the binary belongs to, with the deployment sections it owns.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bundle: Option<super::BundleInfo>,
    /// Message types a deployment may name beside its kinds' ports (`[[external]] writes`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub messages: Vec<MessageLayout>,
    /// Commands the binary runs besides being a service (`skybus-aircraft from-jsbsim …`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub commands: Vec<String>,
}

impl Manifest {
    /// The manifest as the one-line JSON object `--describe` prints.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("manifest serialises")
    }

    /// Reads a manifest, checking that every layout is self-consistent (fields inside the
    /// message, sizes that add up): a foreign binary's word is not taken on trust.
    pub fn parse(text: &str) -> Result<Self, String> {
        let m: Manifest = serde_json::from_str(text).map_err(|e| format!("not a manifest: {e}"))?;
        for l in &m.messages {
            l.check()
                .map_err(|e| format!("message `{}`: {e}", l.type_name))?;
        }
        if let Some(b) = &m.bundle {
            if b.name.is_empty() {
                return Err("the bundle has an empty name".into());
            }
            for s in &b.sections {
                if super::DEPLOYMENT_KEYS.contains(&s.name.as_str()) {
                    return Err(format!(
                        "bundle `{}` claims section `{}`, a key of every deployment",
                        b.name, s.name
                    ));
                }
            }
        }
        for k in &m.kinds {
            if k.name.is_empty() {
                return Err("a kind has an empty name".into());
            }
            for p in &k.ports {
                if p.dir != "in" && p.dir != "out" {
                    return Err(format!(
                        "kind `{}` port `{}`: dir `{}` is not \"in\" or \"out\"",
                        k.name, p.name, p.dir
                    ));
                }
                p.layout
                    .check()
                    .map_err(|e| format!("kind `{}` port `{}`: {e}", k.name, p.name))?;
            }
        }
        Ok(m)
    }
}

/// Every kind a deployment can use, and the binary each service runs.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Catalog {
    /// Kind name → ports.
    pub kinds: BTreeMap<String, KindInfo>,
    /// Service name → the binary that runs it (resolved path).
    pub binaries: BTreeMap<String, String>,
    /// Binary path → the kinds it said it runs.
    pub provides: BTreeMap<String, Vec<String>>,
    /// Message types a deployment may name beside its kinds' ports (the bundles'), by type name.
    #[serde(default)]
    pub messages: BTreeMap<String, MessageLayout>,
    /// The bundles of the deployment's binaries, by name: what each owns and the binary that
    /// answers for it (the first service's binary of that bundle).
    #[serde(default)]
    pub bundles: BTreeMap<String, BundleEntry>,
}

/// A bundle as the catalog knows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BundleEntry {
    /// What the bundle's binaries say of it.
    pub info: super::BundleInfo,
    /// The binary asked `--check-sections` and `--evaluate` (as in [`Catalog::binaries`]).
    pub binary: String,
}

/// Default directory of the service binaries: beside the running executable (cargo puts all
/// of a workspace's binaries in one directory), or `SKYBUS_BIN_DIR`.
pub fn default_bin_dir() -> PathBuf {
    if let Ok(d) = std::env::var("SKYBUS_BIN_DIR") {
        return PathBuf::from(d);
    }
    std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(Path::to_path_buf))
        .unwrap_or_else(|| PathBuf::from("."))
}

/// The binary a `[[service]]` runs: `binary = "PATH"` relative to the deployment file when it
/// names a directory, a bare name beside the `skybus` binary, or by default `skybus-<kind>`.
pub fn resolve_binary(binary: Option<&str>, first_kind: &str, base: &Path) -> PathBuf {
    match binary {
        Some(b) if b.contains('/') => {
            let p = Path::new(b);
            if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            }
        }
        Some(b) => default_bin_dir().join(b),
        None => default_bin_dir().join(format!("skybus-{first_kind}")),
    }
}

/// Asks each of `binaries` `--describe` for its manifest, once per binary, all of them at the
/// same time (a deployment of fourteen services waits for one start-up, not fourteen).
pub fn describe_all(binaries: Vec<PathBuf>) -> BTreeMap<PathBuf, Result<Manifest, String>> {
    let unique: std::collections::BTreeSet<PathBuf> = binaries.into_iter().collect();
    let started: Vec<(PathBuf, std::io::Result<std::process::Child>)> = unique
        .into_iter()
        .map(|b| {
            let child = std::process::Command::new(&b)
                .arg("--describe")
                .stdin(std::process::Stdio::null())
                .stdout(std::process::Stdio::piped())
                .stderr(std::process::Stdio::piped())
                .spawn();
            (b, child)
        })
        .collect();
    started
        .into_iter()
        .map(|(b, child)| {
            let m = child
                .and_then(|c| c.wait_with_output())
                .map_err(|e| format!("cannot run `{} --describe`: {e}", b.display()))
                .and_then(|out| manifest_of(&b, &out));
            (b, m)
        })
        .collect()
}

/// The manifest in `binary --describe`'s output.
fn manifest_of(binary: &Path, out: &std::process::Output) -> Result<Manifest, String> {
    if !out.status.success() {
        return Err(format!(
            "`{} --describe` failed ({}): {}",
            binary.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    Manifest::parse(text.trim()).map_err(|e| format!("`{} --describe`: {e}", binary.display()))
}

impl Catalog {
    /// The path of a binary as [`Catalog::binaries`] names it (a bare name is beside skybus).
    pub fn binary_path(key: &str, bin_dir: &Path) -> PathBuf {
        if key.contains('/') {
            PathBuf::from(key)
        } else {
            bin_dir.join(key)
        }
    }

    /// The bundle that owns top-level section `name`.
    pub fn owner_of(&self, section: &str) -> Option<&str> {
        self.bundles
            .iter()
            .find(|(_, b)| b.info.sections.iter().any(|s| s.name == section))
            .map(|(n, _)| n.as_str())
    }

    /// Every section some bundle owns, sorted.
    pub fn section_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .bundles
            .values()
            .flat_map(|b| b.info.sections.iter().map(|s| s.name.clone()))
            .collect();
        v.sort();
        v
    }

    /// The layout of message type `type_name`: a built-in message, or one a kind's port uses.
    pub fn layout_of(&self, type_name: &str) -> Option<MessageLayout> {
        self.messages.get(type_name).cloned().or_else(|| {
            self.kinds
                .values()
                .flat_map(|k| k.ports.iter())
                .find(|p| p.layout.type_name == type_name)
                .map(|p| p.layout.clone())
        })
    }

    /// Every message type name the catalog knows (the bundle's and its kinds' ports), sorted.
    pub fn type_names(&self) -> Vec<String> {
        let mut names: std::collections::BTreeSet<String> = self.messages.keys().cloned().collect();
        for k in self.kinds.values() {
            names.extend(k.ports.iter().map(|p| p.layout.type_name.clone()));
        }
        names.into_iter().collect()
    }

    /// The ports of task `t`: its kind's, or for a kind with declared ports, one per wired
    /// input and output, typed by `params.ports.<port>.type`.
    pub fn ports_of(&self, t: &super::TaskSpec) -> Result<Vec<PortInfo>, String> {
        let kind = self
            .kinds
            .get(&t.kind)
            .ok_or_else(|| format!("unknown kind `{}`", t.kind))?;
        if !kind.declared_ports {
            return Ok(kind.ports.clone());
        }
        let declared = t
            .params
            .as_ref()
            .and_then(|p| p.get("ports"))
            .and_then(|p| p.as_table());
        let mut out = Vec::new();
        for (map, dir) in [(&t.inputs, "in"), (&t.outputs, "out")] {
            for port in map.keys() {
                let key = format!("params.ports.{port}.type");
                let type_name = declared
                    .and_then(|d| d.get(port))
                    .and_then(|p| p.get("type"))
                    .and_then(|v| v.as_str())
                    .ok_or_else(|| {
                        format!("`{key}` is missing: name the message type this port carries")
                    })?;
                let layout = self.layout_of(type_name).ok_or_else(|| {
                    format!(
                        "`{key}`: unknown message type `{type_name}` (known: {:?})",
                        self.type_names()
                    )
                })?;
                let stale_after_us = match declared
                    .and_then(|d| d.get(port))
                    .and_then(|p| p.get("stale_after_ms"))
                {
                    None => None,
                    Some(v) => match v.as_integer().or_else(|| v.as_float().map(|f| f as i64)) {
                        Some(ms) if ms > 0 && dir == "out" => Some(ms as u64 * 1000),
                        _ => {
                            return Err(format!("`params.ports.{port}.stale_after_ms` must be a positive number of milliseconds on an output port"))
                        }
                    },
                };
                out.push(PortInfo {
                    name: port.clone(),
                    dir: dir.into(),
                    optional: false,
                    stale_after_us,
                    layout,
                });
            }
        }
        if let Some(d) = declared {
            for port in d.keys() {
                if !t.inputs.contains_key(port) && !t.outputs.contains_key(port) {
                    return Err(format!("`params.ports.{port}` describes a port that is not wired in `inputs` or `outputs`"));
                }
            }
        }
        Ok(out)
    }
}
