//! What a run produced: every service's per-incarnation metrics file, the merged
//! `report.json`, the printed deadline table and the HdrHistogram logs.

pub mod plot;
mod table;

pub use table::print_table;

pub use crate::bus::PortReport;
use crate::exec::{RtStatus, TaskMetrics};
use crate::metrics::{LatencyHistogram, Percentiles};
use serde::{Deserialize, Serialize};

/// One task's metrics as a service writes them at exit.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskRecord {
    /// The task's name.
    pub name: String,
    /// Releases run.
    pub releases: u64,
    /// Releases whose response time exceeded the deadline.
    pub misses: u64,
    /// Releases whose response time exceeded the period.
    pub overruns: u64,
    /// Releases skipped because the task was more than a period behind.
    pub skipped: u64,
    /// Times the kernel found the task past its reservation (the deadline policy).
    #[serde(default)]
    pub budget_overruns: u64,
    /// Releases of the timeline before this incarnation's first.
    #[serde(default)]
    pub late_start: u64,
    /// Logical release time of the first miss, skip or missed start (where determinism ends), ns.
    pub first_miss_ns: Option<u64>,
    /// (release, end) CLOCK_MONOTONIC times of the first misses, ns.
    #[serde(default)]
    pub miss_log: Vec<(u64, u64)>,
    /// A killed incarnation's release that never ended: when it began (CLOCK_MONOTONIC).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unfinished_since_ns: Option<u64>,
    /// What the task thread got of SCHED_FIFO, affinity and memory locking.
    pub rt: RtStatus,
    /// Release jitter (release → start), HdrHistogram V2 base64, ns.
    pub jitter_hdr: String,
    /// Execution time (start → end), HdrHistogram V2 base64, ns.
    pub exec_hdr: String,
    /// Response time (release → end), HdrHistogram V2 base64, ns.
    pub response_hdr: String,
    /// The task's ports' counters.
    pub ports: Vec<PortReport>,
    /// Task-specific counters (name, value).
    pub counters: Vec<(String, u64)>,
    /// Task-specific histograms (name, HdrHistogram V2 base64), ns.
    #[serde(default)]
    pub histograms: Vec<(String, String)>,
    /// Logical time of the checkpoint this incarnation resumed from (it was a restart).
    #[serde(default)]
    pub restored_from_ns: Option<u64>,
    /// A restarted lane's resync with its siblings.
    #[serde(default)]
    pub resync: Option<crate::exec::ResyncOutcome>,
    /// Read from the incarnation's live status page because it died before writing its
    /// metrics: counters exact, the response histogram at quarter-octave resolution, no jitter
    /// or execution-time histogram, no task-specific counters.
    #[serde(default)]
    pub from_status_page: bool,
    /// What the task had to say (a fault it saw, in words).
    #[serde(default)]
    pub notes: Vec<String>,
    /// The kernel thread id it ran on (a task group's members share one).
    #[serde(default)]
    pub tid: u64,
}

impl TaskRecord {
    /// The record of a task's metrics, with its ports' and its own counters.
    pub fn new(m: &TaskMetrics, ports: Vec<PortReport>, counters: Vec<(String, u64)>) -> Self {
        Self {
            name: m.name.clone(),
            releases: m.releases,
            misses: m.misses,
            overruns: m.overruns,
            skipped: m.skipped,
            budget_overruns: m.budget_overruns,
            late_start: m.late_start,
            first_miss_ns: m.first_miss_ns,
            miss_log: m.miss_log.clone(),
            unfinished_since_ns: None,
            rt: m.rt,
            jitter_hdr: m.jitter.to_base64(),
            exec_hdr: m.exec.to_base64(),
            response_hdr: m.response.to_base64(),
            ports,
            counters,
            histograms: Vec::new(),
            restored_from_ns: m.restored_from_ns,
            resync: m.resync,
            from_status_page: false,
            notes: Vec::new(),
            tid: m.tid,
        }
    }
}

/// A task's own counters summed, and its own histograms merged, over its incarnations.
pub fn task_extras(
    records: &[&TaskRecord],
) -> (
    std::collections::BTreeMap<String, u64>,
    std::collections::BTreeMap<String, Percentiles>,
) {
    let mut counters = std::collections::BTreeMap::new();
    let mut hists: std::collections::BTreeMap<String, LatencyHistogram> = Default::default();
    for r in records {
        for (k, v) in &r.counters {
            *counters.entry(k.clone()).or_insert(0) += v;
        }
        for (k, b64) in &r.histograms {
            if let Ok(h) = LatencyHistogram::from_base64(b64) {
                hists.entry(k.clone()).or_default().merge(&h);
            }
        }
    }
    let summaries = hists
        .into_iter()
        .map(|(k, h)| (k, h.summary_us()))
        .collect();
    (counters, summaries)
}

/// What one incarnation of one service wrote (`DIR/metrics/<service>.<incarnation>.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ServiceMetrics {
    /// The service's name.
    pub service: String,
    /// Which incarnation wrote it.
    pub incarnation: u32,
    /// The incarnation's pid.
    pub pid: u32,
    /// One record per task.
    pub tasks: Vec<TaskRecord>,
    /// Task threads that failed (build error, panic).
    pub failures: Vec<String>,
    /// How much of the process's memory was locked, and why not more.
    #[serde(default)]
    pub memory_lock: crate::exec::rt::MemoryLock,
    /// Why memory could not be locked (more), if it could not.
    #[serde(default)]
    pub memory_lock_error: Option<String>,
}

/// The run report (`DIR/report.json`); the shape DESIGN.md gives.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Report {
    /// The deployment's name.
    pub deployment: String,
    /// Every incarnation of every task ran real-time: SCHED_FIFO, pinned and memory locked (a
    /// background task: pinned and locked).
    pub realtime: bool,
    /// Which real-time privileges the run had, each on its own.
    pub privileges: PrivilegeReport,
    /// The deployment's CPU ids.
    pub cores: Vec<usize>,
    /// Logical duration of the run, s.
    pub duration_s: f64,
    /// The deployment's seed.
    pub seed: u64,
    /// One row per task.
    pub tasks: Vec<TaskReport>,
    /// One row per declared chain.
    pub chains: Vec<ChainReport>,
    /// One row per topic.
    pub topics: Vec<TopicReport>,
    /// One row per service.
    pub services: Vec<ServiceReport>,
    /// The `[[helper]]` processes: restarts and exits.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub helpers: Vec<HelperReport>,
    /// Every mode change the launcher saw or caused, in order: injected faults, hung or
    /// overrunning tasks, exits, restarts, services declared failed.
    #[serde(default)]
    pub health: Vec<HealthEvent>,
    /// What the platform monitor saw, and the host's facts.
    pub platform: PlatformReport,
    /// What the recorder kept (`[record]` topics), and what it could not.
    #[serde(default)]
    pub recording: RecordingReport,
    /// The deployment's `[[expect]]`, checked after the run.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub expectations: Vec<ExpectationResult>,
    /// The `--set` overrides the deployment was flown with.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub overrides: Vec<String>,
    /// The sections the deployment's bundle scored (the flight bundle: `flight`), by name.
    #[serde(flatten)]
    pub sections: std::collections::BTreeMap<String, serde_json::Value>,
    /// What the printed table says of each section (not in report.json).
    #[serde(skip)]
    pub section_text: Vec<String>,
}

impl Report {
    /// The report with a bundle's scored sections.
    pub fn with_sections(mut self, sections: Vec<crate::config::Section>) -> Self {
        for s in sections {
            self.section_text.push(s.text);
            self.sections.insert(s.name, s.value);
        }
        self
    }
}

/// One mode change, at its logical time.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
pub struct HealthEvent {
    /// Logical time of the event, s.
    pub logical_s: f64,
    /// The service it concerns.
    pub service: String,
    /// The task it concerns, if one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub task: Option<String>,
    /// `injected`, `hung`, `overrunning`, `exited`, `restarted`, `failed`, `continued`.
    pub event: String,
    /// What happened, in words.
    pub detail: String,
    /// The error's kind, when the health-monitor table handled it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<crate::config::ErrorKind>,
    /// The level it was handled at.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub level: Option<crate::config::HealthLevel>,
    /// The action taken.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub action: Option<crate::config::HealthAction>,
}

/// A helper process's account (`[[helper]]`).
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct HelperReport {
    /// The helper's name.
    pub name: String,
    /// Times it was restarted.
    pub restarts: u32,
    /// Exit status of each incarnation ("exit 0", "signal 15", "killed").
    pub exits: Vec<String>,
}

/// The recorder's account of a run: where the files are, and per topic what was kept.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RecordingReport {
    /// The MCAP file.
    pub mcap: String,
    /// Every file was completed (an I/O error is in `error`).
    pub complete: bool,
    /// The I/O error that left a file incomplete, if any.
    pub error: Option<String>,
    /// Per recorded topic, what was kept.
    pub topics: Vec<RecordedTopic>,
}

/// One recorded topic.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct RecordedTopic {
    /// The topic.
    pub topic: String,
    /// Its message type name.
    pub type_name: String,
    /// Samples written (one CSV row and one MCAP message each).
    pub messages: u64,
    /// Samples the recorder's reader lost (queue overflow) or rejected: not in the files.
    pub lost: u64,
}

/// The real-time privileges a run had: each degrades on its own.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PrivilegeReport {
    /// Every task thread got SCHED_FIFO.
    pub sched_fifo: bool,
    /// Every task thread was pinned to its core.
    pub affinity: bool,
    /// The least any service process locked: "all", "current" or "none".
    pub memory_lock: crate::exec::rt::MemoryLock,
    /// `RLIMIT_MEMLOCK` of the launcher, bytes (null = unlimited).
    pub memlock_limit_bytes: Option<u64>,
    /// What the launcher's probe found missing, and what services could not lock.
    pub notes: Vec<String>,
    /// `deadline`, `cpusets`, `memory_limits`: enforced, not (the run went on without), or
    /// `null` when not asked.
    #[serde(flatten)]
    pub enforced: crate::exec::rt::Enforced,
}

/// What the platform monitor saw on the deployment's cores.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PlatformReport {
    /// CLOCK_MONOTONIC time of logical 0 (to relate platform.json and miss logs to the timeline).
    pub epoch_ns: u64,
    /// The monitor ran at SCHED_FIFO (otherwise its stalls mean little).
    pub monitored: bool,
    /// A monitor wake-up later than this is a stall, µs.
    pub stall_threshold_us: f64,
    /// Stalls recorded, all cores.
    pub stall_count: usize,
    /// Stalls seen after the monitor's log was full: not kept, so misses during them count as
    /// the tasks' own (0 in any run shorter than about an hour).
    #[serde(default)]
    pub unrecorded_stalls: u64,
    /// Longest stall, µs.
    pub max_stall_us: f64,
    /// The longest stalls: (core, logical time s, duration µs), at most 20.
    pub worst_stalls: Vec<(usize, f64, f64)>,
    /// Hypervisor steal time per core during the run, ms.
    pub steal_ms: Vec<(usize, f64)>,
    /// The deployment kept its cores awake (`exec.keep_awake`).
    pub keep_awake: bool,
    /// What the box is: preemption model, RT throttling, limits, governors (`skybus doctor`).
    #[serde(default)]
    pub host: crate::exec::host::HostFacts,
}

/// How a restarted lane caught up with its siblings.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LaneResync {
    /// Times the lane took a sibling's state.
    pub restores: u32,
    /// Logical time after which its state equalled its sibling's, s (None: it never did, and
    /// stayed isolated).
    pub in_step_from_s: Option<f64>,
    /// Releases at which its two siblings' states disagreed, so nothing was taken.
    pub no_majority: u32,
}

impl From<crate::exec::ResyncOutcome> for LaneResync {
    fn from(o: crate::exec::ResyncOutcome) -> Self {
        Self {
            restores: o.restores,
            in_step_from_s: o.agreed_at_ns.map(|t| t as f64 * 1e-9),
            no_majority: o.no_majority,
        }
    }
}

/// A task's row of the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct TaskReport {
    /// The task's name.
    pub name: String,
    /// Its service.
    pub service: String,
    /// The core it ran on.
    pub core: usize,
    /// SCHED_FIFO priority; 0 for a background task (SCHED_OTHER).
    pub priority: i32,
    /// Its scheduling class.
    #[serde(default)]
    pub class: crate::config::TaskClass,
    /// Its task group (`service/group`): one thread steps the group's members each period.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub group: Option<String>,
    /// The kernel thread ids its incarnations ran on, in order (0: not known).
    #[serde(default)]
    pub threads: Vec<u64>,
    /// Period, µs.
    pub period_us: f64,
    /// Relative deadline (LET), µs.
    pub deadline_us: f64,
    /// WCET budget, µs.
    pub wcet_us: f64,
    /// Worst-case response time from the response-time analysis with the WCET budgets.
    pub wcrt_us: Option<f64>,
    /// Releases run, all incarnations.
    pub releases: u64,
    /// Releases whose response time exceeded the deadline, all incarnations.
    pub misses: u64,
    /// Misses, and the releases skipped after them, that the platform explains: the release
    /// would have met its deadline without the time the monitor saw its core stalled
    /// (hypervisor steal, non-preemptible kernel). The platform's, not the schedule's.
    pub misses_in_stalls: u64,
    /// Misses past the miss log's capacity ([`crate::exec::MISS_LOG`] per incarnation): not
    /// classified, so counted as the task's own.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub misses_unclassified: u64,
    /// Misses, and the releases skipped after them, that tasks above it on its core caused by
    /// running past their WCET budgets (see [`crate::launch::interference`]): theirs.
    #[serde(default)]
    pub misses_interference: u64,
    /// Those tasks (`service/task`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub interference_from: Vec<String>,
    /// `misses + skipped − misses_in_stalls − misses_interference`: misses (and skipped
    /// releases) that nothing outside the task explains.
    pub own_misses: u64,
    /// Releases whose response time exceeded the period.
    pub overruns: u64,
    /// Releases skipped because the task was more than a period behind.
    pub skipped: u64,
    /// Times the kernel found the task past its reservation's runtime and throttled it (the
    /// deadline policy; 0 under fifo, where nothing stops an overrun).
    pub budget_overruns: u64,
    /// Whether its thread ran as a SCHED_DEADLINE reservation.
    pub deadline_reservation: bool,
    /// Releases before each incarnation's first release (a late start, or a restart rejoining).
    pub late_start: u64,
    /// Logical time of the first miss or skip, s (None = none).
    pub first_miss_s: Option<f64>,
    /// For each restart that resumed from a checkpoint: the checkpoint's logical time, s.
    #[serde(default)]
    pub resumed_from_s: Vec<f64>,
    /// For each restart of a lane: how it caught up with its siblings.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub lane_resyncs: Vec<LaneResync>,
    /// Incarnations killed before writing their metrics, whose counters (releases, misses,
    /// overruns, skips, response times) come from their live status page.
    #[serde(default)]
    pub incarnations_from_status_page: u32,
    /// What the task's incarnations had to say.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
    /// Releases at which at least one input was stale (the task held its safe output).
    pub stale_releases: u64,
    /// Every incarnation ran real-time (a background task: pinned and memory locked).
    pub realtime: bool,
    /// Release jitter (release → start), µs.
    pub jitter_us: Percentiles,
    /// Execution time (start → end), µs.
    pub exec_us: Percentiles,
    /// Response time (release → end), µs.
    pub response_us: Percentiles,
    /// Largest age of an input at the moment it was detected stale, µs.
    pub max_stale_detect_us: f64,
    /// The task's own counters (a gateway's datagrams by fate, a task's held outputs…).
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub counters: std::collections::BTreeMap<String, u64>,
    /// The task's own latency histograms, µs.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub histograms: std::collections::BTreeMap<String, Percentiles>,
}

/// A declared chain's row of the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ChainReport {
    /// The chain's name.
    pub name: String,
    /// Its topics, first to last.
    pub topics: Vec<String>,
    /// Measured end-to-end latency (origin → consumption of the last topic), µs.
    pub e2e_us: Percentiles,
    /// What `check` computes for the chain from periods, offsets and LETs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub analytical: Option<ChainInterval>,
}

/// A chain's data age by the timeline, and the interval its measured end-to-end latency must lie
/// in when no release misses: age − the sensor's WCRT (its sample is taken during its release)
/// to age + the consumer's WCRT (the value is consumed during its release). µs.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct ChainInterval {
    /// Smallest data age by the timeline.
    pub age_min_us: f64,
    /// Largest data age by the timeline.
    pub age_max_us: f64,
    /// Lower end of the interval: `age_min_us` − the sensor's WCRT.
    pub bound_min_us: f64,
    /// Upper end of the interval: `age_max_us` + the consumer's WCRT.
    pub bound_max_us: f64,
}

/// How one `[[expect]]` of the deployment came out (see `launch::expect`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExpectationResult {
    /// Its name (see [`ExpectSpec::name`](crate::config::ExpectSpec::name)).
    pub name: String,
    /// Every checked value was within its bounds.
    pub passed: bool,
    /// What was seen: the first violation, or what held.
    pub detail: String,
    /// Values checked (samples in the window, or 1).
    pub checked: u64,
}

/// A topic's row of the report: its ports' counters, summed.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct TopicReport {
    /// The topic.
    pub name: String,
    /// Samples its writer sent.
    pub published: u64,
    /// Refused by the writer's own validation (never sent).
    pub refused: u64,
    /// Summed over the topic's readers (the recorder excluded).
    pub received: u64,
    /// Samples that failed validation, summed over its readers.
    pub rejected: u64,
    /// Samples lost to queue overflow, summed over its readers.
    pub dropped: u64,
    /// Superseded samples on readers that subsample a faster producer by design.
    pub overwritten: u64,
    /// Tasks that read it.
    pub readers: usize,
    /// Reads of awaited inputs that waited for a late writer's due sample and got it.
    #[serde(default)]
    pub awaited: u64,
    /// Reads of awaited inputs whose due sample had not come when the wait had to end.
    #[serde(default)]
    pub await_missed: u64,
}

/// A service's row of the report.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ServiceReport {
    /// The service's name.
    pub name: String,
    /// Times it was restarted.
    pub restarts: u32,
    /// How each incarnation ended ("exit 0", "signal 9", …).
    pub exits: Vec<String>,
    /// Incarnations that wrote their metrics file.
    pub incarnations_reported: u32,
}

/// Merges one task's incarnations.
pub fn merge_task(records: &[&TaskRecord]) -> (TaskMetrics, Vec<PortReport>, u64) {
    let mut m = TaskMetrics::default();
    let mut ports: Vec<PortReport> = Vec::new();
    let mut stale = 0;
    let mut rt_all = true;
    for r in records {
        m.name = r.name.clone();
        m.releases += r.releases;
        m.misses += r.misses;
        m.overruns += r.overruns;
        m.skipped += r.skipped;
        m.budget_overruns += r.budget_overruns;
        m.late_start += r.late_start;
        m.miss_log.extend_from_slice(&r.miss_log);
        m.first_miss_ns = match (m.first_miss_ns, r.first_miss_ns) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        rt_all &= r.rt.realtime();
        m.rt = r.rt;
        for (hdr, h) in [
            (&r.jitter_hdr, &mut m.jitter),
            (&r.exec_hdr, &mut m.exec),
            (&r.response_hdr, &mut m.response),
        ] {
            if let Ok(x) = LatencyHistogram::from_base64(hdr) {
                h.merge(&x);
            }
        }
        for (k, v) in &r.counters {
            if k == "stale_releases" {
                stale += v;
            }
        }
        for p in &r.ports {
            match ports
                .iter_mut()
                .find(|q| q.topic == p.topic && q.dir == p.dir)
            {
                None => ports.push(p.clone()),
                Some(q) => {
                    q.published += p.published;
                    q.refused += p.refused;
                    q.received += p.received;
                    q.rejected += p.rejected;
                    q.dropped += p.dropped;
                    q.overwritten += p.overwritten;
                    q.writer_restarts += p.writer_restarts;
                    q.stale_reads += p.stale_reads;
                    q.awaited += p.awaited;
                    q.await_missed += p.await_missed;
                    q.stale_episodes += p.stale_episodes;
                    q.max_stale_detect_us = q.max_stale_detect_us.max(p.max_stale_detect_us);
                    if let (Some(a), Some(b)) = (&q.e2e_hdr, &p.e2e_hdr) {
                        if let (Ok(mut x), Ok(y)) = (
                            LatencyHistogram::from_base64(a),
                            LatencyHistogram::from_base64(b),
                        ) {
                            x.merge(&y);
                            q.e2e_hdr = Some(x.to_base64());
                        }
                    }
                }
            }
        }
    }
    m.rt.fifo &= rt_all;
    (m, ports, stale)
}

fn is_zero(v: &u64) -> bool {
    *v == 0
}
