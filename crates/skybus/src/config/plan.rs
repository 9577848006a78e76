//! The plan: everything a service process needs to join a run, written by the launcher as
//! `DIR/plan.json` and read by every service at start-up. It lives here, below the launcher, so
//! that task code (which reads it) and the launcher (which writes it) both depend on `config`
//! and not on each other.

use super::{Catalog, Deployment};
use serde::{Deserialize, Serialize};

/// Where and at what priority one task runs.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Assignment {
    /// The task's service.
    pub service: String,
    /// The task.
    pub task: String,
    /// CPU id.
    pub core: usize,
    /// SCHED_FIFO priority.
    pub priority: i32,
}

/// What every service process reads at start-up: the deployment, where each task runs, and the
/// run's domain and directory.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Plan {
    /// The deployment file, as errors name it.
    #[serde(default)]
    pub origin: String,
    /// The deployment being run.
    pub deployment: Deployment,
    /// Files the bundles' sections name (see `config::LoadedDeployment::files`).
    #[serde(default)]
    pub files: super::Files,
    /// Every kind's ports and every service's binary.
    pub catalog: Catalog,
    /// The run's iceoryx2 domain prefix (see [`crate::bus::Domain::with_prefix`]).
    pub domain_prefix: String,
    /// The run directory.
    pub run_dir: String,
    /// Core and priority of every task.
    pub assignments: Vec<Assignment>,
    /// Faults to inject (`run --inject`); the services carry out those inside a task
    /// (`overrun`), the launcher the others.
    #[serde(default)]
    pub faults: Vec<super::InjectedFault>,
    /// The `--set` overrides the deployment was loaded with, as given.
    #[serde(default)]
    pub overrides: Vec<String>,
    /// A replay: the consumers of external participants' topics read their own receipts of
    /// them, fed from the recording (see `bus::ReceiptLog`), instead of the topics themselves.
    #[serde(default)]
    pub externals_from_receipts: bool,
}

impl Plan {
    /// The assignment of task `task` of service `service`, if planned.
    pub fn assignment(&self, service: &str, task: &str) -> Option<&Assignment> {
        self.assignments
            .iter()
            .find(|a| a.service == service && a.task == task)
    }

    /// The deadline reservations on `core`, `(runtime, deadline)` ns each (none: no service
    /// there flies under the deadline policy). Every reservation preempts the SCHED_FIFO
    /// platform monitor, so a stall it saw on such a core may be their runtime: only what they
    /// cannot have taken is excused as the platform's, in the report
    /// (`PlatformObservation::beyond_reservations`) and live (`status::core_stalled_within`).
    pub fn reservations_on(&self, core: usize) -> Vec<(u64, u64)> {
        self.deployment
            .services
            .iter()
            .filter(|s| self.deployment.policy_of(s) == super::Policy::Deadline)
            .flat_map(|s| {
                s.tasks.iter().filter(move |t| {
                    !t.is_background()
                        && self.assignment(&s.name, &t.name).map(|a| a.core) == Some(core)
                })
            })
            .map(|t| (t.wcet_us * 1000, t.deadline_us() * 1000))
            .collect()
    }
}
