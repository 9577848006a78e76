//! What a recording carries besides its samples: the deployment it was flown with, attached
//! to the MCAP file, so that `skybus replay FILE.mcap` needs nothing else — the deployment as
//! loaded (overrides applied), every file its bundles read (aircraft and model files, layouts),
//! and the catalog (every binary and every kind's layouts).

use crate::config::{Catalog, Deployment, Files, LoadedDeployment, Plan};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The attachment's name in the MCAP file.
pub const ATTACHMENT: &str = "skybus/deployment.json";

/// The deployment a recording was flown with.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FlownWith {
    /// Where the deployment was read from (its file, or `embedded default`).
    pub origin: String,
    /// The deployment, after overrides.
    pub deployment: Deployment,
    /// Every file its sections read, with its contents.
    pub files: Files,
    /// The message kinds and task kinds it was checked against.
    pub catalog: Catalog,
    #[serde(default)]
    /// The `--set KEY=VALUE` overrides applied.
    pub overrides: Vec<String>,
}

impl FlownWith {
    /// What `plan` flies.
    pub fn of(plan: &Plan) -> Self {
        Self {
            origin: plan.origin.clone(),
            deployment: plan.deployment.clone(),
            files: plan.files.clone(),
            catalog: plan.catalog.clone(),
            overrides: plan.overrides.clone(),
        }
    }

    /// The deployment again, as if loaded (its bundles checked it when it was flown).
    pub fn into_loaded(self) -> LoadedDeployment {
        LoadedDeployment {
            origin: self.origin,
            base: None,
            deployment: self.deployment,
            files: self.files,
            catalog: self.catalog,
            refusals: Vec::new(),
            overrides: self.overrides,
        }
    }
}

/// The attachment of `plan`'s recordings: (name, JSON).
pub fn attachment_of(plan: &Plan) -> (String, Vec<u8>) {
    (
        ATTACHMENT.to_string(),
        serde_json::to_vec(&FlownWith::of(plan)).expect("a plan serialises"),
    )
}

/// The deployment the recording at `path` was flown with, if it carries one.
pub fn flown_with(path: &Path) -> Result<Option<FlownWith>, String> {
    let name = path.display();
    let data = std::fs::read(path).map_err(|e| format!("{name}: {e}"))?;
    let reader =
        mcap::read::LinearReader::new(&data).map_err(|e| format!("{name}: not MCAP: {e}"))?;
    for record in reader {
        let record = record.map_err(|e| format!("{name}: {e}"))?;
        if let mcap::records::Record::Attachment { header, data, .. } = record {
            if header.name == ATTACHMENT {
                return serde_json::from_slice(&data)
                    .map(Some)
                    .map_err(|e| format!("{name}: attachment `{ATTACHMENT}`: {e}"));
            }
        }
    }
    Ok(None)
}

/// Where deployment `given` differs from `recorded`, one line per value (`services[2].tasks[0]
/// .period_us: recorded 1000, given 2000`), at most 20.
pub fn differences(recorded: &Deployment, given: &Deployment) -> Vec<String> {
    let a = serde_json::to_value(recorded).unwrap_or_default();
    let b = serde_json::to_value(given).unwrap_or_default();
    let mut out = Vec::new();
    diff_values("", &a, &b, &mut out);
    if out.len() > 20 {
        let more = out.len() - 20;
        out.truncate(20);
        out.push(format!("… and {more} more"));
    }
    out
}

/// A TOML table's text as JSON, if it is one (and not a bare word).
fn as_table(text: &str) -> Option<serde_json::Value> {
    let t: toml::Table = toml::from_str(text)
        .ok()
        .filter(|t: &toml::Table| !t.is_empty())?;
    serde_json::to_value(t).ok()
}

fn diff_values(path: &str, a: &serde_json::Value, b: &serde_json::Value, out: &mut Vec<String>) {
    use serde_json::Value;
    let join = |k: &str| {
        if path.is_empty() {
            k.to_string()
        } else {
            format!("{path}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            for k in keys {
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => diff_values(&join(k), p, q, out),
                    (Some(p), None) => {
                        out.push(format!("{}: recorded {p}, given nothing", join(k)))
                    }
                    (None, Some(q)) => {
                        out.push(format!("{}: recorded nothing, given {q}", join(k)))
                    }
                    (None, None) => {}
                }
            }
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => {
            for (i, (p, q)) in x.iter().zip(y).enumerate() {
                diff_values(&format!("{path}[{i}]"), p, q, out);
            }
        }
        // The bundles' sections are kept as TOML text: compared key by key, not as one string.
        (Value::String(x), Value::String(y)) if x != y => match (as_table(x), as_table(y)) {
            (Some(p), Some(q)) => diff_values(path, &p, &q, out),
            _ => out.push(format!("{path}: recorded {a}, given {b}")),
        },
        _ if a != b => out.push(format!("{path}: recorded {a}, given {b}")),
        _ => {}
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sections are TOML text in a deployment's JSON: a changed value is named by its key.
    #[test]
    fn a_changed_section_value_is_named_by_its_key() {
        let a = serde_json::json!({"duration_s": 4.0, "sections": "[gyro_filter]\nwindow = 5\nk = 1.0\n"});
        let b = serde_json::json!({"duration_s": 4.0, "sections": "[gyro_filter]\nwindow = 5\nk = 0.9\n"});
        let mut out = Vec::new();
        diff_values("", &a, &b, &mut out);
        assert_eq!(out, vec!["sections.gyro_filter.k: recorded 1.0, given 0.9"]);
        let mut out = Vec::new();
        let (c, d) = (
            serde_json::json!({"name": "a"}),
            serde_json::json!({"name": "b"}),
        );
        diff_values("", &c, &d, &mut out);
        assert_eq!(out, vec![r#"name: recorded "a", given "b""#]);
    }
}
