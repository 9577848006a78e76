//! The health-monitor table, as ARINC 653 defines one: for each kind of error, the level it is
//! handled at and the action taken. A deployment's `[health]` table is its default (complete:
//! every kind named); a service's `health` table overrides kinds of it. Without either, the
//! table is today's behaviour ([`HealthTable::builtin`]).
//!
//! ```toml
//! [health]
//! deadline_miss    = { level = "service", action = "restart_warm" }
//! budget_overrun   = { level = "service", action = "restart_warm" }
//! hung             = { level = "service", action = "restart_warm" }
//! crash            = { level = "service", action = "restart_warm" }
//! memory_violation = { level = "service", action = "restart_cold" }
//! input_rejections = { level = "task", action = "log", per_second = 100 }
//! ```

use serde::{Deserialize, Serialize};

/// The kinds of error the health monitor handles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorKind {
    /// A task missed its deadline `max_consecutive_misses` times in a row (its own misses).
    DeadlineMiss,
    /// A step ran through its reservation's budget three times without returning (the
    /// deadline policy's runaway).
    BudgetOverrun,
    /// A task's heartbeat stopped (no release for the heartbeat timeout).
    Hung,
    /// The service's process ended unsuccessfully by itself.
    Crash,
    /// The kernel killed the service over its memory limit.
    MemoryViolation,
    /// A reader of the service rejected more than `per_second` samples in a second.
    InputRejections,
}

impl ErrorKind {
    /// Every kind, in the table's order.
    pub const ALL: [ErrorKind; 6] = [
        ErrorKind::DeadlineMiss,
        ErrorKind::BudgetOverrun,
        ErrorKind::Hung,
        ErrorKind::Crash,
        ErrorKind::MemoryViolation,
        ErrorKind::InputRejections,
    ];

    /// The kind's key in a table.
    pub fn key(self) -> &'static str {
        match self {
            ErrorKind::DeadlineMiss => "deadline_miss",
            ErrorKind::BudgetOverrun => "budget_overrun",
            ErrorKind::Hung => "hung",
            ErrorKind::Crash => "crash",
            ErrorKind::MemoryViolation => "memory_violation",
            ErrorKind::InputRejections => "input_rejections",
        }
    }
}

/// Where an error is handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HealthLevel {
    /// At the task: only logged (a task shares its process with the service's others).
    Task,
    /// At the service's process.
    Service,
    /// At the deployment.
    Deployment,
}

/// What is done.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HealthAction {
    /// Recorded in `report.health`, nothing else.
    Log,
    /// The service is killed (if it still runs) and restarted from its tasks' checkpoints, by
    /// its restart policy's backoff and limit.
    RestartWarm,
    /// The same, without the checkpoints: its tasks start from nothing.
    RestartCold,
    /// The service is killed and not restarted: its consumers stay in their degraded modes.
    Stop,
    /// The whole run is stopped.
    StopDeployment,
}

/// One row of the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HealthRule {
    /// Where the error is handled.
    pub level: HealthLevel,
    /// What is done.
    pub action: HealthAction,
    /// `input_rejections` only: the rejections per second (over one second) that make an error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub per_second: Option<u64>,
}

impl HealthRule {
    const fn new(level: HealthLevel, action: HealthAction) -> Self {
        Self {
            level,
            action,
            per_second: None,
        }
    }

    /// Why this rule for `kind` cannot be (a level that cannot take the action, a threshold
    /// missing or out of place).
    pub fn contradiction(&self, kind: ErrorKind) -> Option<String> {
        use HealthAction::*;
        use HealthLevel::*;
        match (self.level, self.action) {
            (Task, a) if a != Log => {
                return Some(format!(
                    "level \"task\" can only log (a task shares its process), not {a:?}"
                ))
            }
            (Deployment, a) if a != StopDeployment && a != Log => {
                return Some(format!(
                    "level \"deployment\" takes \"stop_deployment\" or \"log\", not {a:?}"
                ))
            }
            (Service, StopDeployment) => {
                return Some("action \"stop_deployment\" needs level \"deployment\"".into())
            }
            _ => {}
        }
        match (kind, self.per_second) {
            (ErrorKind::InputRejections, None) | (ErrorKind::InputRejections, Some(0)) => {
                Some("input_rejections needs per_second > 0".into())
            }
            (k, Some(_)) if k != ErrorKind::InputRejections => {
                Some("per_second belongs to input_rejections only".into())
            }
            _ => None,
        }
    }
}

/// A health-monitor table: a rule per kind (a service's may name only some).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HealthTable {
    /// See [`ErrorKind::DeadlineMiss`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline_miss: Option<HealthRule>,
    /// See [`ErrorKind::BudgetOverrun`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub budget_overrun: Option<HealthRule>,
    /// See [`ErrorKind::Hung`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hung: Option<HealthRule>,
    /// See [`ErrorKind::Crash`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub crash: Option<HealthRule>,
    /// See [`ErrorKind::MemoryViolation`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_violation: Option<HealthRule>,
    /// See [`ErrorKind::InputRejections`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub input_rejections: Option<HealthRule>,
}

impl HealthTable {
    /// The table skybus has always flown: a service that hangs, overruns, crashes or runs away
    /// is restarted warm; input rejections are only logged (over 100 a second).
    pub fn builtin() -> Self {
        use HealthAction::*;
        use HealthLevel::*;
        Self {
            deadline_miss: Some(HealthRule::new(Service, RestartWarm)),
            budget_overrun: Some(HealthRule::new(Service, RestartWarm)),
            hung: Some(HealthRule::new(Service, RestartWarm)),
            crash: Some(HealthRule::new(Service, RestartWarm)),
            memory_violation: Some(HealthRule::new(Service, RestartWarm)),
            input_rejections: Some(HealthRule {
                level: Task,
                action: Log,
                per_second: Some(100),
            }),
        }
    }

    /// The rule for `kind`, if this table names one.
    pub fn get(&self, kind: ErrorKind) -> Option<HealthRule> {
        match kind {
            ErrorKind::DeadlineMiss => self.deadline_miss,
            ErrorKind::BudgetOverrun => self.budget_overrun,
            ErrorKind::Hung => self.hung,
            ErrorKind::Crash => self.crash,
            ErrorKind::MemoryViolation => self.memory_violation,
            ErrorKind::InputRejections => self.input_rejections,
        }
    }

    /// Whether the table names no kind at all (none was written).
    pub fn is_empty(&self) -> bool {
        ErrorKind::ALL.iter().all(|k| self.get(*k).is_none())
    }

    /// What is wrong with the table as written: a kind missing from a deployment's (complete)
    /// table, or a contradictory rule, as (key, problem).
    pub fn problems(&self, complete: bool) -> Vec<(String, String)> {
        let mut v = Vec::new();
        for k in ErrorKind::ALL {
            match self.get(k) {
                None if complete => v.push((
                    k.key().to_string(),
                    "missing: a deployment's [health] table names every kind (deadline_miss, budget_overrun, hung, crash, memory_violation, input_rejections)".into(),
                )),
                None => {}
                Some(r) => {
                    if let Some(p) = r.contradiction(k) {
                        v.push((k.key().to_string(), p));
                    }
                }
            }
        }
        v
    }
}
