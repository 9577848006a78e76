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
];

/// Unknown top-level keys are refused by [`Deployment::parse`], which knows the bundles' sections.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Deployment {
    pub name: String,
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
    #[serde(default)]
    pub exec: ExecSettings,
    /// The tables a bundle owns (`[aircraft]`, `[imu]`, … for the flight bundle): kept as
    /// parsed, checked by their bundle, read by its tasks from the plan.
    #[serde(default, skip_serializing_if = "toml::Table::is_empty")]
    pub sections: toml::Table,
    #[serde(rename = "service")]
    pub services: Vec<ServiceSpec>,
    /// Participants skybus does not start (a Python console, a C tool): what they write and read.
    #[serde(rename = "external", default)]
    pub externals: Vec<ExternalSpec>,
    /// Processes the launcher starts, supervises and stops beside the services (a simulator
    /// bridge, a device emulator): not tasks, not scheduled, not on the bus.
    #[serde(rename = "helper", default)]
    pub helpers: Vec<HelperSpec>,
    #[serde(rename = "chain", default)]
    pub chains: Vec<ChainSpec>,
    #[serde(default)]
    pub record: RecordSpec,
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
}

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
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RealtimeMode {
    #[default]
    Auto,
    Require,
    Off,
}

/// One service process.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServiceSpec {
    pub name: String,
    #[serde(default)]
    pub restart: RestartPolicy,
    #[serde(default = "default_max_restarts")]
    pub max_restarts: u32,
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
    #[serde(rename = "task")]
    pub tasks: Vec<TaskSpec>,
}

/// See [`ServiceSpec::on_unhealthy`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum UnhealthyAction {
    #[default]
    Restart,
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
    100
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    #[default]
    OnFailure,
    Always,
}

/// One periodic task.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskSpec {
    pub name: String,
    /// A kind from the deployment's catalog (built-in, or described by the service's binary).
    pub kind: String,
    pub period_us: u64,
    /// Relative deadline = logical execution time: outputs become visible at release + deadline.
    /// Defaults to the period.
    #[serde(default)]
    pub deadline_us: Option<u64>,
    /// Worst-case execution-time budget used by the response-time analysis.
    pub wcet_us: u64,
    #[serde(default)]
    pub offset_us: u64,
    /// CPU id; omitted = let the partitioner choose.
    #[serde(default)]
    pub core: Option<usize>,
    /// Port name → topic name.
    #[serde(default)]
    pub inputs: BTreeMap<String, String>,
    #[serde(default)]
    pub outputs: BTreeMap<String, String>,
    /// `periodic` (SCHED_FIFO, in the response-time analysis) or `background` (SCHED_OTHER at
    /// low priority, outside the analysis: long computations that must never hold a core).
    #[serde(default)]
    pub class: TaskClass,
    /// Parameters for the task's kind (`[service.task.params]`), handed to its constructor.
    #[serde(default)]
    pub params: Option<toml::Table>,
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
    pub fn is_background(&self) -> bool {
        self.class == TaskClass::Background
    }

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
    pub name: String,
    pub topics: Vec<String>,
    /// The chain starts on another box: its first topic arrives through a gateway that keeps
    /// the remote logical and origin times, so its data age is not this box's timeline to
    /// compute (no analytical interval; the measured latency spans both boxes).
    #[serde(default)]
    pub remote: bool,
}

/// A helper process: `command` is run as is, after replacing `{python}` (the Python with the
/// project's packages), `{dir}` (the deployment file's directory), `{aircraft}` (the aircraft
/// file) and `{out}` (the run directory) in each argument.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HelperSpec {
    pub name: String,
    pub command: Vec<String>,
    #[serde(default = "never")]
    pub restart: RestartPolicy,
    /// The services start only once the helper has printed a line starting with this.
    #[serde(default)]
    pub ready: Option<String>,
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
    #[serde(default)]
    pub topics: Vec<String>,
}

/// A topic as the validated wiring sees it.
#[derive(Debug, Clone)]
pub struct TopicInfo {
    pub name: String,
    /// The message type: its type name and layout.
    pub layout: MessageLayout,
    /// (service, task) of the writer; ("external", name) for a foreign participant.
    pub writer: (String, String),
    /// Written by an external participant: consumers stamp its samples on receipt.
    pub external: bool,
    pub writer_period_us: u64,
    pub readers: Vec<(String, String)>,
}

impl Deployment {
    /// Parses and validates deployment text; `origin` names the file in errors.
    /// `sections` are the top-level tables the deployment's bundle owns: kept in
    /// [`Deployment::sections`] for the bundle to check; any other unknown key is refused.
    pub fn parse(text: &str, origin: &str, sections: &[&str]) -> Result<Self, ConfigError> {
        let parse_error = |e: toml::de::Error| ConfigError::Parse {
            file: origin.into(),
            message: e.to_string(),
        };
        let table: toml::Table = toml::from_str(text).map_err(parse_error)?;
        for key in table.keys() {
            if !DEPLOYMENT_KEYS.contains(&key.as_str()) && !sections.contains(&key.as_str()) {
                return Err(ConfigError::Invalid {
                    file: origin.into(),
                    key: key.clone(),
                    problem: "is not a key of a deployment".into(),
                    fix: format!(
                        "use one of {} or a section of the bundle ({})",
                        DEPLOYMENT_KEYS.join(", "),
                        sections.join(", ")
                    ),
                });
            }
        }
        // Parsed again from the text, so an error in the deployment's own keys has its line.
        let mut d: Deployment = toml::from_str(text).map_err(parse_error)?;
        d.sections = table
            .into_iter()
            .filter(|(k, _)| sections.contains(&k.as_str()))
            .collect();
        d.validate(origin)?;
        Ok(d)
    }

    pub fn duration_ns(&self) -> u64 {
        (self.duration_s * 1e9).round() as u64
    }

    /// Every task with its service, in file order.
    pub fn tasks(&self) -> impl Iterator<Item = (&ServiceSpec, &TaskSpec)> {
        self.services
            .iter()
            .flat_map(|s| s.tasks.iter().map(move |t| (s, t)))
    }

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
