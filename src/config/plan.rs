//! The plan: everything a service process needs to join a run, written by the launcher as
//! `DIR/plan.json` and read by every service at start-up. It lives here, below the launcher, so
//! that task code (which reads it) and the launcher (which writes it) both depend on `config`
//! and not on each other.

use super::{Catalog, Deployment};
use serde::{Deserialize, Serialize};

/// Where and at what priority one task runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Assignment {
    pub service: String,
    pub task: String,
    /// CPU id.
    pub core: usize,
    pub priority: i32,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Plan {
    pub deployment: Deployment,
    pub aircraft_toml: String,
    pub aircraft_origin: String,
    /// Auxiliary files by key (see `config::LoadedDeployment::files`): (origin, text).
    #[serde(default)]
    pub files: std::collections::BTreeMap<String, (String, String)>,
    /// Every kind's ports and every service's binary.
    pub catalog: Catalog,
    pub domain_prefix: String,
    pub run_dir: String,
    pub assignments: Vec<Assignment>,
    /// Faults to inject (`run --inject`); the services carry out those inside a task
    /// (`overrun`), the launcher the others.
    #[serde(default)]
    pub faults: Vec<super::InjectedFault>,
}

impl Plan {
    pub fn assignment(&self, service: &str, task: &str) -> Option<&Assignment> {
        self.assignments
            .iter()
            .find(|a| a.service == service && a.task == task)
    }
}
