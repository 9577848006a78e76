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
    /// Files the bundle's sections name (see `config::LoadedDeployment::files`).
    #[serde(default)]
    pub files: super::Files,
    /// Every kind's ports and every service's binary.
    pub catalog: Catalog,
    pub domain_prefix: String,
    pub run_dir: String,
    pub assignments: Vec<Assignment>,
    /// Faults to inject (`run --inject`); the services carry out those inside a task
    /// (`overrun`), the launcher the others.
    #[serde(default)]
    pub faults: Vec<super::InjectedFault>,
    /// The bundle the launcher loaded the deployment with (in the launcher's process; a
    /// service reading `plan.json` builds its tasks with its own constructors).
    #[serde(skip, default = "super::bundle::no_bundle")]
    pub bundle: &'static dyn super::Bundle,
}

impl Plan {
    pub fn assignment(&self, service: &str, task: &str) -> Option<&Assignment> {
        self.assignments
            .iter()
            .find(|a| a.service == service && a.task == task)
    }
}
