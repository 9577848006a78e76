//! The deployment file's schema (its checks are in `validate.rs`).

use super::catalog::Catalog;
use super::ConfigError;
use crate::msg::MessageLayout;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The deployment's own top-level keys (every other table belongs to a bundle, or is refused).
pub const DEPLOYMENT_KEYS: &[&str] = &[
    "name",
    "description",
    "cores",
    "duration_s",
    "seed",
    "base_tick_us",
    "exec",
    "service",
    "external",
    "helper",
    "chain",
    "record",
    "expect",
    "health",
];

/// A deployment file. Unknown top-level keys are refused unless a bundle of its services owns
/// them ([`Deployment::check_sections_claimed`]).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Deployment {
    /// The deployment's name.
    pub name: String,
    /// Free text describing it.
    #[serde(default)]
    pub description: String,
    /// CPU ids the deployment may use; tasks are pinned to these.
    pub cores: Vec<usize>,
    /// Logical duration of a run, s (a run ends by itself at this logical time).
    pub duration_s: f64,
    /// Seed of every simulator's random generator.
    pub seed: u64,
    /// Every period and offset is a multiple of this, so the hyperperiod is finite, µs.
    #[serde(default = "default_tick")]
    pub base_tick_us: u64,
    /// How the executor may use the machine (`[exec]`).
    #[serde(default)]
    pub exec: ExecSettings,
    /// The health-monitor table every service follows unless it has its own (`[health]`;
    /// empty: [`HealthTable::builtin`]).
    #[serde(default)]
    pub health: HealthTable,
    /// The tables a bundle owns (`[aircraft]`, `[imu]`, … for the flight bundle): kept as
    /// parsed, checked by their bundle, read by its tasks from the plan.
    /// As TOML text inside JSON (plans, requests to bundles, recordings): JSON has no NaN or
    /// infinity, and a bundle must see the value the file says to refuse it.
    #[serde(
        default,
        skip_serializing_if = "toml::Table::is_empty",
        with = "sections_as_toml"
    )]
    pub sections: toml::Table,
    /// The service processes (`[[service]]`).
    #[serde(rename = "service")]
    pub services: Vec<ServiceSpec>,
    /// Participants skybus does not start (a Python console, a C tool): what they write and read.
    #[serde(rename = "external", default)]
    pub externals: Vec<ExternalSpec>,
    /// Processes the launcher starts, supervises and stops beside the services (a simulator
    /// bridge, a device emulator): not tasks, not scheduled, not on the bus.
    #[serde(rename = "helper", default)]
    pub helpers: Vec<HelperSpec>,
    /// Declared end-to-end chains (`[[chain]]`), measured and analysed.
    #[serde(rename = "chain", default)]
    pub chains: Vec<ChainSpec>,
    /// What the launcher records (`[record]`).
    #[serde(default)]
    pub record: RecordSpec,
    /// What the run must show, evaluated after it from the recording and the report (JUnit
    /// test cases with `run --junit FILE`).
    #[serde(rename = "expect", default)]
    pub expectations: Vec<ExpectSpec>,
}

/// [`Deployment::sections`] as TOML text: every value survives the trip through JSON.
mod sections_as_toml {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer>(t: &toml::Table, s: S) -> Result<S::Ok, S::Error> {
        toml::to_string(t)
            .map_err(serde::ser::Error::custom)?
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<toml::Table, D::Error> {
        // TOML text from JSON; a table as TOML itself parses it (`[sections]` is refused by the
        // deployment's own keys, so only the text form ever reaches here from a file).
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Form {
            Text(String),
            Table(toml::Table),
        }
        match Form::deserialize(d)? {
            Form::Text(s) => toml::from_str(&s).map_err(serde::de::Error::custom),
            Form::Table(t) => Ok(t),
        }
    }
}

fn default_tick() -> u64 {
    100
}

/// How the executor may use the machine.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExecSettings {
    /// `auto`: use SCHED_FIFO/affinity/mlock when permitted, else warn once and run anyway;
    /// `require`: refuse to run without them; `off`: never try (report says not real-time).
    #[serde(default)]
    pub realtime: RealtimeMode,
    /// Sleep until release − margin, then spin (0 = pure sleep), µs.
    #[serde(default)]
    pub spin_margin_us: u64,
    /// `mlockall` the service processes.
    #[serde(default = "yes")]
    pub lock_memory: bool,
    /// SCHED_FIFO priority band handed out rate-monotonically, highest first.
    #[serde(default = "default_prio_high")]
    pub priority_highest: i32,
    /// Lowest SCHED_FIFO priority of that band.
    #[serde(default = "default_prio_low")]
    pub priority_lowest: i32,
    /// Delay between all services being ready and the logical epoch, ms.
    #[serde(default = "default_start_delay")]
    pub start_delay_ms: u64,
    /// Keep the deployment's cores from halting when idle: one SCHED_IDLE busy thread per core
    /// (the user-space equivalent of the kernel's `idle=poll`). On a VM an idle vCPU halts and its
    /// wake-up dominates release jitter; a SCHED_IDLE thread yields to everything else at once.
    #[serde(default)]
    pub keep_awake: bool,
    /// How periodic task threads are scheduled (overridable per service): `fifo`, rate-monotonic
    /// SCHED_FIFO priorities; `deadline`, a SCHED_DEADLINE reservation per task (runtime = its
    /// WCET budget, deadline, period) that the kernel enforces, on a cpuset per core.
    #[serde(default)]
    pub policy: Policy,
}

pub use super::health::{ErrorKind, HealthAction, HealthLevel, HealthRule, HealthTable};
pub use crate::exec::Policy;

/// `#[serde(default = …)]` for a flag that is on unless said otherwise.
pub fn yes() -> bool {
    true
}
fn default_prio_high() -> i32 {
    80
}
fn default_prio_low() -> i32 {
    40
}
fn default_start_delay() -> u64 {
    200
}

impl Default for ExecSettings {
    fn default() -> Self {
        Self {
            realtime: RealtimeMode::Auto,
            spin_margin_us: 0,
            lock_memory: true,
            priority_highest: default_prio_high(),
            priority_lowest: default_prio_low(),
            start_delay_ms: default_start_delay(),
            keep_awake: false,
            policy: Policy::Fifo,
        }
    }
}

/// See [`ExecSettings::realtime`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RealtimeMode {
    /// Use SCHED_FIFO, affinity and mlock when permitted, else warn once and run anyway.
    #[default]
    Auto,
    /// Refuse to run without them.
    Require,
    /// Never try (the report says the run was not real-time).
    Off,
}

/// One service process.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSpec {
    /// The service's name.
    pub name: String,
    /// When the launcher restarts the process after it exits.
    #[serde(default)]
    pub restart: RestartPolicy,
    /// Restarts allowed over a run.
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
    /// Delay between an exit and the restart, ms. None by default: a partition found failed is
    /// restarted at once (ARINC 653's warm start), while its consumers hold; `max_restarts`
    /// bounds a crash loop. A 100 ms backoff cost a runaway filter's autopilot its inputs for
    /// 250 ms (it disengaged); restarted at once, the filter is gone 50–130 ms and the
    /// autopilot holds.
    #[serde(default = "default_backoff")]
    pub backoff_ms: u64,
    /// The binary that runs this service: a path relative to the deployment file, a bare name
    /// found beside `skybus`, or (omitted) `skybus-<kind of its first task>`.
    #[serde(default)]
    pub binary: Option<String>,
    /// What the launcher does when a task of this service stops releasing (hung, stopped, dead
    /// in a loop) or keeps missing its deadline: `restart` (kill it; the restart policy
    /// decides, with its backoff and limit) or `fail` (kill it, never restart: its consumers
    /// stay in their degraded mode).
    #[serde(default)]
    pub on_unhealthy: UnhealthyAction,
    /// No release for this long means hung (default, per task: three periods + 100 ms, at
    /// least 500 ms, so a platform stall is never taken for a hang).
    #[serde(default)]
    pub heartbeat_timeout_ms: Option<u64>,
    /// This many of the task's own deadline misses in a row mean overrunning (0, the default:
    /// not checked). Misses during a platform stall, and in an incarnation's first ten
    /// releases, do not count.
    #[serde(default)]
    pub max_consecutive_misses: u64,
    /// Services of the same lane group are replicas (COM/MON lanes): the same kinds, periods,
    /// offsets and deadlines, task for task, each writing its own topics. A restarted replica
    /// takes its state from a sibling's checkpoint of the release just before its first, and so
    /// computes bit for bit what the siblings compute from there on.
    #[serde(default)]
    pub lane_group: Option<String>,
    /// The most memory its processes may use, MiB (the cgroup memory controller; locked memory
    /// counts). Over it the kernel kills the service, the launcher records a
    /// `memory_violation` and its restart policy decides.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub memory_limit_mib: Option<u64>,
    /// The most processes and threads it may have (the pids controller).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pids_limit: Option<u64>,
    /// Rules of the health-monitor table for this service, over the deployment's `[health]`.
    #[serde(default, skip_serializing_if = "HealthTable::is_empty")]
    pub health: HealthTable,
    /// This service's scheduling policy, instead of the deployment's `[exec] policy`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub policy: Option<Policy>,
    /// The service's tasks (`[[service.task]]`).
    #[serde(rename = "task")]
    pub tasks: Vec<TaskSpec>,
}

/// See [`ServiceSpec::on_unhealthy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UnhealthyAction {
    /// Kill the process; its restart policy decides whether it comes back.
    #[default]
    Restart,
    /// Kill the process and never restart it.
    Fail,
}

impl ServiceSpec {
    /// How long without a release of a task of period `period_us` means it is hung, ns.
    pub fn heartbeat_timeout_ns(&self, period_us: u64) -> u64 {
        match self.heartbeat_timeout_ms {
            Some(ms) => ms * 1_000_000,
            None => (3 * period_us * 1000 + 100_000_000).max(500_000_000),
        }
    }
}

fn default_max_restarts() -> u32 {
    3
}
fn default_backoff() -> u64 {
    0
}

/// When an exited process is restarted (within its limit, and while the run has time left).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    /// Never.
    Never,
    /// Only when it exited unsuccessfully.
    #[default]
    OnFailure,
    /// Whenever it exits.
    Always,
}

/// One periodic task.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    /// The task's name (unique within its service).
    pub name: String,
    /// A kind from the deployment's catalog (built-in, or described by the service's binary).
    pub kind: String,
    /// Release period, µs.
    pub period_us: u64,
    /// Relative deadline = logical execution time: outputs become visible at release + deadline.
    /// Defaults to the period.
    #[serde(default)]
    pub deadline_us: Option<u64>,
    /// Worst-case execution-time budget used by the response-time analysis.
    pub wcet_us: u64,
    /// Offset of the first release from the logical epoch (releases at epoch + offset + k·period),
    /// µs.
    #[serde(default)]
    pub offset_us: u64,
    /// CPU id; omitted = let the partitioner choose.
    #[serde(default)]
    pub core: Option<usize>,
    /// Port name → topic name.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    /// Port name → topic name.
    #[serde(default)]
    pub outputs: BTreeMap<String, String>,
    /// `periodic` (SCHED_FIFO, in the response-time analysis) or `background` (SCHED_OTHER at
    /// low priority, outside the analysis: long computations that must never hold a core).
    #[serde(default)]
    pub class: TaskClass,
    /// Parameters for the task's kind (`[service.task.params]`), handed to its constructor.
    #[serde(default)]
    pub params: Option<toml::Table>,
    /// A task group of its service: the group's tasks (same period, same core) run on one
    /// thread, one wake-up per period, in release order ([`super::group`]).
    #[serde(default)]
    pub group: Option<String>,
    /// Its inputs from periodic tasks are *awaited*: a read or drain whose due sample (the one
    /// the timeline says) has not arrived waits for it, up to the latest start that still meets
    /// this task's deadline (release + deadline − WCET budget). A late producer's token then
    /// still arrives at this release, where a sampling port would otherwise read its
    /// predecessor and a queuing port would take it at its next release.
    #[serde(default)]
    pub await_inputs: bool,
}

/// A task's scheduling class.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskClass {
    /// Released at SCHED_FIFO with a rate-monotonic priority; its WCET is in the analysis.
    #[default]
    Periodic,
    /// Released on its period at SCHED_OTHER (nice 10): it takes whatever the periodic tasks
    /// leave, never delays them, and is not in the analysis. Its outputs still carry
    /// release + deadline, so a background task that finishes late is a counted miss.
    Background,
}

impl TaskSpec {
    /// The task is of class [`TaskClass::Background`].
    pub fn is_background(&self) -> bool {
        self.class == TaskClass::Background
    }

    /// The relative deadline, µs: the one given, else the period.
    pub fn deadline_us(&self) -> u64 {
        self.deadline_us.unwrap_or(self.period_us)
    }
}

/// A participant that joins the running deployment through `connect.json` (not launched, not
/// lockstepped). Its written topics obey the single-writer rule like any task's; since it
/// cannot know the logical timeline, its samples are stamped where they are consumed.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalSpec {
    /// The participant's name.
    pub name: String,
    /// Topic → message type name (`skybus.BankCommand.v1`, or a type some binary declares).
    #[serde(default)]
    pub writes: BTreeMap<String, String>,
    /// Topics it reads (checked to exist).
    #[serde(default)]
    pub reads: Vec<String>,
    /// A written topic is stale when no sample arrived for this long (its consumers hold).
    #[serde(default = "default_external_stale_ms")]
    pub stale_after_ms: u64,
}

fn default_external_stale_ms() -> u64 {
    1000
}

/// An end-to-end chain: latency from the first topic's sensor origin to the consumption of the
/// last topic's samples.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChainSpec {
    /// The chain's name.
    pub name: String,
    /// The chain's topics, first to last.
    pub topics: Vec<String>,
    /// The chain starts on another box: its first topic arrives through a gateway that keeps
    /// the remote logical and origin times, so its data age is not this box's timeline to
    /// compute (no analytical interval; the measured latency spans both boxes).
    #[serde(default)]
    pub remote: bool,
}

/// An expectation on a run: one target, at least one bound.
///
/// Targets: a recorded `topic`'s `field` over a logical window (`from_s`…`to_s`, every sample in
/// it; arrays as `field[i]`, header fields as `header.flags`); a `topic`'s `counter` in the
/// report (`published`, `received`, `rejected`, `dropped`, `refused`, `overwritten`); or any
/// value of `report.json` by JSON pointer (`report = "/flight/bank_steps/0/overshoot_deg"`, a
/// bundle's section included).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExpectSpec {
    /// What the JUnit test case is called (default: the target and the bounds).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// The topic whose `field` or `counter` is checked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub topic: Option<String>,
    /// A field of the recorded topic (`field[i]` for arrays, `header.…` for header fields).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub field: Option<String>,
    /// A report counter of the topic (one of [`TOPIC_COUNTERS`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub counter: Option<String>,
    /// A JSON pointer into `report.json`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub report: Option<String>,
    /// The window of logical time a field's samples are checked in, s (default: the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_s: Option<f64>,
    /// End of that window, s (default: the end of the run).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to_s: Option<f64>,
    /// Lower bound: v ≥ min.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub min: Option<f64>,
    /// Upper bound: v ≤ max.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max: Option<f64>,
    /// Exact value: v = equals.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub equals: Option<f64>,
    /// `{ value, tolerance }`: |v − value| ≤ tolerance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub within: Option<Within>,
}

/// A value and how far from it is still within.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Within {
    /// The target value.
    pub value: f64,
    /// Largest allowed |v − value|.
    pub tolerance: f64,
}

/// The report counters of a topic an expectation may name.
pub const TOPIC_COUNTERS: &[&str] = &[
    "published",
    "received",
    "rejected",
    "dropped",
    "refused",
    "overwritten",
];

impl ExpectSpec {
    /// What it checks, in words (its default name).
    pub fn describe(&self) -> String {
        let target = match (&self.topic, &self.field, &self.counter, &self.report) {
            (Some(t), Some(f), _, _) => {
                let w = match (self.from_s, self.to_s) {
                    (None, None) => String::new(),
                    (a, b) => format!(
                        " from {} s to {} s",
                        a.map_or("0".into(), |v| v.to_string()),
                        b.map_or("the end".into(), |v| v.to_string())
                    ),
                };
                format!("{t}.{f}{w}")
            }
            (Some(t), None, Some(c), _) => format!("{t} {c}"),
            (_, _, _, Some(r)) => format!("report {r}"),
            _ => "nothing".into(),
        };
        format!("{target} {}", self.bounds())
    }

    /// Its bounds, in words (`within 0.02 of 0.5, ≤ 0.6`).
    pub fn bounds(&self) -> String {
        let mut bounds = Vec::new();
        if let Some(v) = self.equals {
            bounds.push(format!("= {v}"));
        }
        if let Some(w) = self.within {
            bounds.push(format!("within {} of {}", w.tolerance, w.value));
        }
        if let Some(v) = self.min {
            bounds.push(format!("≥ {v}"));
        }
        if let Some(v) = self.max {
            bounds.push(format!("≤ {v}"));
        }
        bounds.join(", ")
    }

    /// Whether `v` is inside every bound.
    pub fn holds(&self, v: f64) -> bool {
        v.is_finite()
            && self.equals.is_none_or(|e| v == e)
            && self
                .within
                .is_none_or(|w| (v - w.value).abs() <= w.tolerance)
            && self.min.is_none_or(|m| v >= m)
            && self.max.is_none_or(|m| v <= m)
    }
}

/// A helper process: `command` is run as is, after replacing `{python}` (the Python with the
/// project's packages), `{dir}` (the deployment file's directory), `{aircraft}` (the aircraft
/// file) and `{out}` (the run directory) in each argument.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HelperSpec {
    /// The helper's name (its log is `<name>.log`).
    pub name: String,
    /// Program and arguments, with the substitutions above.
    pub command: Vec<String>,
    /// When the helper is restarted after it exits (default: never).
    #[serde(default = "never")]
    pub restart: RestartPolicy,
    /// The services start only once the helper has printed a line starting with this.
    #[serde(default)]
    pub ready: Option<String>,
    /// How long to wait for the `ready` line, ms.
    #[serde(default = "default_ready_timeout")]
    pub ready_timeout_ms: u64,
}

fn never() -> RestartPolicy {
    RestartPolicy::Never
}

fn default_ready_timeout() -> u64 {
    30_000
}

/// Topics the launcher records to `DIR/record/<topic>.csv`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RecordSpec {
    /// The topics to record.
    #[serde(default)]
    pub topics: Vec<String>,
}

/// A topic as the validated wiring sees it.
#[derive(Debug, Clone)]
pub struct TopicInfo {
    /// The topic's name.
    pub name: String,
    /// The message type: its type name and layout.
    pub layout: MessageLayout,
    /// (service, task) of the writer; ("external", name) for a foreign participant.
    pub writer: (String, String),
    /// Written by an external participant: consumers stamp its samples on receipt.
    pub external: bool,
    /// The period readers expect samples at, µs: the writer port's `stale_after_us` or its
    /// task's period; an external writer's `stale_after_ms` in µs.
    pub writer_period_us: u64,
    /// (service, task) of every reader.
    pub readers: Vec<(String, String)>,
}

impl Deployment {
    /// The rule `service` follows for `kind`: its own, else the deployment's, else the built-in
    /// one (where `on_unhealthy = "fail"` makes a hang or repeated misses `stop`).
    pub fn health_rule(&self, service: &ServiceSpec, kind: ErrorKind) -> HealthRule {
        service
            .health
            .get(kind)
            .or_else(|| self.health.get(kind))
            .unwrap_or_else(|| {
                let mut r = HealthTable::builtin().get(kind).expect("complete");
                if service.on_unhealthy == UnhealthyAction::Fail
                    && matches!(kind, ErrorKind::Hung | ErrorKind::DeadlineMiss)
                {
                    r.action = HealthAction::Stop;
                }
                r
            })
    }

    /// The scheduling policy of `service`'s periodic tasks: its own, else the deployment's.
    pub fn policy_of(&self, service: &ServiceSpec) -> Policy {
        service.policy.unwrap_or(self.exec.policy)
    }

    /// Parses and validates deployment text; `origin` names the file in errors. Every
    /// top-level table that is not one of [`DEPLOYMENT_KEYS`] is kept in
    /// [`Deployment::sections`]: whether a bundle owns it is checked once the binaries are
    /// known ([`Deployment::check_sections_claimed`]).
    pub fn parse(text: &str, origin: &str) -> Result<Self, ConfigError> {
        Self::parse_with(text, origin, &[])
    }

    /// [`Deployment::parse`] with `--set` overrides applied to the file's values first.
    pub fn parse_with(
        text: &str,
        origin: &str,
        overrides: &[super::Override],
    ) -> Result<Self, ConfigError> {
        let parse_error = |e: toml::de::Error| ConfigError::Parse {
            file: origin.into(),
            message: e.to_string(),
        };
        let mut table: toml::Table = toml::from_str(text).map_err(parse_error)?;
        for o in overrides {
            o.apply(&mut table, origin)?;
        }
        for (key, value) in &table {
            if !DEPLOYMENT_KEYS.contains(&key.as_str()) && !value.is_table() {
                return Err(ConfigError::Invalid {
                    file: origin.into(),
                    key: key.clone(),
                    problem: "is not a key of a deployment".into(),
                    fix: format!(
                        "use one of {} (a bundle's section is a table)",
                        DEPLOYMENT_KEYS.join(", ")
                    ),
                });
            }
        }
        // Without overrides, parsed again from the text, so an error in the deployment's own
        // keys has its line.
        let mut d: Deployment = if overrides.is_empty() {
            toml::from_str(text).map_err(parse_error)?
        } else {
            toml::Value::Table(table.clone())
                .try_into()
                .map_err(parse_error)?
        };
        d.sections = table
            .into_iter()
            .filter(|(k, _)| !DEPLOYMENT_KEYS.contains(&k.as_str()))
            .collect();
        d.validate(origin)?;
        Ok(d)
    }

    /// Refuses a section no bundle of `catalog` owns, naming it.
    pub fn check_sections_claimed(
        &self,
        origin: &str,
        catalog: &Catalog,
    ) -> Result<(), ConfigError> {
        for key in self.sections.keys() {
            if catalog.owner_of(key).is_none() {
                let owned = catalog.section_names();
                return Err(ConfigError::Invalid {
                    file: origin.into(),
                    key: key.clone(),
                    problem: "is not a key of a deployment, and no bundle of its services owns it"
                        .into(),
                    fix: format!(
                        "use one of {}{}",
                        DEPLOYMENT_KEYS.join(", "),
                        if owned.is_empty() {
                            String::new()
                        } else {
                            format!(", or a section of its bundles ({})", owned.join(", "))
                        }
                    ),
                });
            }
        }
        Ok(())
    }

    /// [`Deployment::duration_s`] in ns.
    pub fn duration_ns(&self) -> u64 {
        (self.duration_s * 1e9).round() as u64
    }

    /// Every task with its service, in file order.
    pub fn tasks(&self) -> impl Iterator<Item = (&ServiceSpec, &TaskSpec)> {
        self.services
            .iter()
            .flat_map(|s| s.tasks.iter().map(move |t| (s, t)))
    }

    /// Task `task` of service `service`, if both exist.
    pub fn find_task(&self, service: &str, task: &str) -> Option<&TaskSpec> {
        self.services
            .iter()
            .find(|s| s.name == service)?
            .tasks
            .iter()
            .find(|t| t.name == task)
    }

    /// The topic table (writer, readers, type). Only valid after [`Deployment::validate_wiring`]
    /// with the same catalog.
    pub fn topics(&self, catalog: &Catalog) -> BTreeMap<String, TopicInfo> {
        let mut topics = BTreeMap::new();
        let ports = |t: &TaskSpec| catalog.ports_of(t).unwrap_or_default();
        for (s, t) in self.tasks() {
            for p in ports(t).iter().filter(|p| !p.is_input()) {
                if let Some(topic) = t.outputs.get(&p.name) {
                    topics.insert(
                        topic.clone(),
                        TopicInfo {
                            name: topic.clone(),
                            layout: p.layout.clone(),
                            writer: (s.name.clone(), t.name.clone()),
                            external: false,
                            writer_period_us: p.stale_after_us.unwrap_or(t.period_us),
                            readers: Vec::new(),
                        },
                    );
                }
            }
        }
        for e in &self.externals {
            for (topic, type_name) in &e.writes {
                if let Some(layout) = catalog.layout_of(type_name) {
                    topics.insert(
                        topic.clone(),
                        TopicInfo {
                            name: topic.clone(),
                            layout,
                            writer: ("external".into(), e.name.clone()),
                            external: true,
                            // The stale threshold its readers use.
                            writer_period_us: e.stale_after_ms * 1000,
                            readers: Vec::new(),
                        },
                    );
                }
            }
        }
        for (s, t) in self.tasks() {
            for p in ports(t).iter().filter(|p| p.is_input()) {
                if let Some(info) = t.inputs.get(&p.name).and_then(|tp| topics.get_mut(tp)) {
                    info.readers.push((s.name.clone(), t.name.clone()));
                }
            }
        }
        topics
    }
}

/// Number of CPUs the machine has online.
pub fn online_cpus() -> usize {
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if n < 1 {
        1
    } else {
        n as usize
    }
}
