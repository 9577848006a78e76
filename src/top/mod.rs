//! `skybus top`: a live view of a running deployment, read from its status pages
//! ([`skybus::status`]) — no subscriber, no port, nothing on any real-time path.
//!
//! [`Attached`] finds a run (its directory, or the only one this user has running), maps the
//! launcher's and every service incarnation's page, and turns them into a [`Snapshot`]: per task
//! rate, last and peak response, p99, misses (own and platform), stale reads, restarts and
//! health; per topic rates and losses. [`ui`] draws it with ratatui.

/// The topic table's columns, in the text snapshot and in the terminal UI alike.
pub(crate) const TOPIC_COLUMNS: [&str; 9] = [
    "TOPIC",
    "WRITER",
    "RATE Hz",
    "PUBLISHED",
    "RDRS",
    "RECEIVED",
    "DROPPED",
    "REJECTED",
    "STALE",
];
pub mod ui;

use skybus::config::Plan;
use skybus::exec::clock::monotonic_ns;
use skybus::status::{self, LauncherPage, Mapped, ServicePage};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering::{Acquire, Relaxed};

/// Why `top` cannot attach.
#[derive(Debug, thiserror::Error)]
pub enum TopError {
    #[error("no skybus deployment is running (as this user); start one with `skybus run`")]
    NothingRunning,
    #[error("{n} deployments are running; name one: {}", .dirs.join(", "))]
    Several { n: usize, dirs: Vec<String> },
    #[error("{dir}: not a running deployment's directory: {reason}")]
    NotARun { dir: String, reason: String },
}

/// The run directory to attach to: `dir` if given, else the only deployment running.
pub fn find_run(dir: Option<&Path>, root: &Path) -> Result<PathBuf, TopError> {
    if let Some(d) = dir {
        return Ok(d.to_path_buf());
    }
    let mut runs = status::running_deployments(root);
    match runs.len() {
        0 => Err(TopError::NothingRunning),
        1 => Ok(runs.remove(0).1),
        n => Err(TopError::Several {
            n,
            dirs: runs.iter().map(|(_, d)| d.display().to_string()).collect(),
        }),
    }
}

/// How a task is doing, as far as its page shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Health {
    /// Built, waiting for the epoch.
    Starting,
    /// Released on time (its heartbeat, the last release, is recent).
    Ok,
    /// No release for longer than four periods (at least 50 ms): hung, stopped or starved.
    Late,
    /// Its process is gone (a restart may follow).
    Dead,
    /// Finished at the logical end.
    Done,
}

impl Health {
    pub fn label(self) -> &'static str {
        match self {
            Health::Starting => "starting",
            Health::Ok => "ok",
            Health::Late => "LATE",
            Health::Dead => "DEAD",
            Health::Done => "done",
        }
    }
}

#[derive(Debug, Clone)]
pub struct TaskRow {
    pub service: String,
    pub task: String,
    pub core: u64,
    pub priority: u64,
    pub releases: u64,
    pub rate_hz: f64,
    pub last_us: f64,
    pub peak_us: f64,
    pub p99_us: Option<f64>,
    pub misses: u64,
    pub platform_misses: u64,
    /// Times the kernel throttled it at its budget (the deadline policy's SIGXCPU).
    pub budget_overruns: u64,
    pub stale_reads: u64,
    pub restarts: u32,
    pub health: Health,
}

#[derive(Debug, Clone)]
pub struct TopicRow {
    pub topic: String,
    pub writer: String,
    pub published: u64,
    pub rate_hz: f64,
    pub readers: usize,
    pub received: u64,
    pub dropped: u64,
    pub rejected: u64,
    pub stale_reads: u64,
}

/// One refresh.
#[derive(Debug, Clone)]
pub struct Snapshot {
    pub deployment: String,
    pub launcher_pid: u32,
    /// Logical time now and at the end, s (0 before the epoch).
    pub logical_s: f64,
    pub end_s: f64,
    pub ended: bool,
    pub stalls: u64,
    pub max_stall_us: f64,
    pub tasks: Vec<TaskRow>,
    pub topics: Vec<TopicRow>,
}

/// A running deployment, attached.
pub struct Attached {
    plan: Plan,
    launcher: Mapped<LauncherPage>,
    pages: BTreeMap<PathBuf, Mapped<ServicePage>>,
    /// (monotonic ns, per task key releases, per topic published) of the previous sample.
    previous: Option<(u64, BTreeMap<String, u64>, BTreeMap<String, u64>)>,
}

fn alive(pid: u64) -> bool {
    status::process_alive(pid as u32)
}

impl Attached {
    pub fn open(run_dir: &Path) -> Result<Self, TopError> {
        let not = |reason: String| TopError::NotARun {
            dir: run_dir.display().to_string(),
            reason,
        };
        let plan_path = run_dir.join("plan.json");
        let text = std::fs::read_to_string(&plan_path)
            .map_err(|e| not(format!("{}: {e}", plan_path.display())))?;
        let plan: Plan = serde_json::from_str(&text)
            .map_err(|e| not(format!("{}: {e}", plan_path.display())))?;
        let launcher = Mapped::<LauncherPage>::open(&status::launcher_path(&plan.domain_prefix))
            .map_err(|e| match e.kind() {
                std::io::ErrorKind::PermissionDenied => not(format!(
                    "the run belongs to another user: its shared memory is owner-only ({e})"
                )),
                std::io::ErrorKind::NotFound => {
                    not("its launcher's status page is gone: the run has ended".into())
                }
                _ => not(format!("its launcher's status page: {e}")),
            })?;
        let l = launcher.get();
        if l.magic.load(Acquire) != status::MAGIC {
            return Err(not("its launcher's status page is not initialised".into()));
        }
        if !alive(l.pid.load(Relaxed)) || l.state.load(Acquire) == status::RUN_ENDED {
            return Err(not("the run has ended".into()));
        }
        Ok(Self {
            plan,
            launcher,
            pages: BTreeMap::new(),
            previous: None,
        })
    }

    /// Has the deployment ended (the launcher said so, or it is gone)?
    pub fn ended(&self) -> bool {
        let l = self.launcher.get();
        l.state.load(Acquire) == status::RUN_ENDED || !alive(l.pid.load(Relaxed))
    }

    /// Reads every page now.
    pub fn sample(&mut self) -> Snapshot {
        let now = monotonic_ns();
        self.map_new_pages();
        let epoch = self.launcher.get().epoch_ns.load(Relaxed);
        let mut snap = self.launcher_summary(now, epoch);
        let dt_s = self
            .previous
            .as_ref()
            .map(|(t, _, _)| (now - t) as f64 / 1e9)
            .filter(|&d| d > 0.0);
        let (tasks, releases_now) = self.task_rows(now, epoch, snap.ended, dt_s);
        let (topics, published_now) = self.topic_rows(dt_s);
        snap.tasks = tasks;
        snap.topics = topics;
        self.previous = Some((now, releases_now, published_now));
        snap
    }

    /// Maps the service pages that appeared since the last sample.
    fn map_new_pages(&mut self) {
        let prefix = self.plan.domain_prefix.clone();
        for (_, _, path) in status::service_pages(&prefix) {
            if !self.pages.contains_key(&path) {
                if let Ok(m) = Mapped::<ServicePage>::open(&path) {
                    self.pages.insert(path, m);
                }
            }
        }
    }

    /// The launcher's part of the snapshot (no task or topic rows yet): logical time from
    /// `epoch`, whether the run ended, the platform's stalls.
    fn launcher_summary(&self, now: u64, epoch: u64) -> Snapshot {
        let l = self.launcher.get();
        let end_ns = l.end_ns.load(Relaxed);
        let ended = self.ended();
        let n_cores = (l.n_cores.load(Acquire) as usize).min(status::MAX_CORES);
        let cores = &l.cores[..n_cores];
        Snapshot {
            deployment: l.deployment.get(),
            launcher_pid: l.pid.load(Relaxed) as u32,
            logical_s: if epoch == 0 || now < epoch {
                0.0
            } else {
                ((now - epoch).min(end_ns)) as f64 / 1e9
            },
            end_s: end_ns as f64 / 1e9,
            ended,
            stalls: cores.iter().map(|c| c.stalls.load(Relaxed)).sum(),
            max_stall_us: cores
                .iter()
                .map(|c| c.max_stall_ns.load(Relaxed))
                .max()
                .unwrap_or(0) as f64
                / 1e3,
            tasks: Vec::new(),
            topics: Vec::new(),
        }
    }

    /// Every incarnation's page, by service, newest last.
    fn pages_by_service(&self) -> BTreeMap<String, Vec<&ServicePage>> {
        let mut by_service: BTreeMap<String, Vec<&ServicePage>> = BTreeMap::new();
        let mut incarnations: Vec<(&ServicePage, u64)> = self
            .pages
            .values()
            .map(|m| (m.get(), m.get().incarnation.load(Relaxed)))
            .filter(|(p, _)| p.magic.load(Acquire) == status::MAGIC)
            .collect();
        incarnations.sort_by_key(|&(_, i)| i);
        for (p, _) in incarnations {
            by_service.entry(p.name.get()).or_default().push(p);
        }
        by_service
    }

    /// A row per planned task, and each task's releases by its key (for the next rates).
    fn task_rows(
        &self,
        now: u64,
        epoch: u64,
        ended: bool,
        dt_s: Option<f64>,
    ) -> (Vec<TaskRow>, BTreeMap<String, u64>) {
        let by_service = self.pages_by_service();
        let mut rows = Vec::new();
        let mut releases_now = BTreeMap::new();
        for svc in &self.plan.deployment.services {
            let pages = by_service.get(&svc.name).cloned().unwrap_or_default();
            let restarts = pages
                .iter()
                .map(|p| p.incarnation.load(Relaxed))
                .max()
                .unwrap_or(0) as u32;
            for t in &svc.tasks {
                let key = format!("{}/{}", svc.name, t.name);
                let mut row = task_row(&svc.name, &t.name, &pages, restarts, now, epoch, ended);
                let previous = self.previous.as_ref().map(|p| &p.1);
                row.rate_hz = rate(dt_s, &key, row.releases, previous);
                releases_now.insert(key, row.releases);
                rows.push(row);
            }
        }
        (rows, releases_now)
    }

    /// A row per topic of the plan, and each topic's published count (for the next rates).
    fn topic_rows(&self, dt_s: Option<f64>) -> (Vec<TopicRow>, BTreeMap<String, u64>) {
        let mut rows = Vec::new();
        let mut published_now = BTreeMap::new();
        for (name, info) in self.plan.deployment.topics(&self.plan.catalog) {
            let mut row = TopicRow {
                topic: name.clone(),
                writer: format!("{}/{}", info.writer.0, info.writer.1),
                published: 0,
                rate_hz: 0.0,
                readers: info.readers.len(),
                received: 0,
                dropped: 0,
                rejected: 0,
                stale_reads: 0,
            };
            for m in self.pages.values() {
                add_topic_ports(&mut row, m.get(), &name);
            }
            let previous = self.previous.as_ref().map(|p| &p.2);
            row.rate_hz = rate(dt_s, &name, row.published, previous);
            published_now.insert(name, row.published);
            rows.push(row);
        }
        (rows, published_now)
    }
}

/// Per second since the previous sample (`dt_s` ago) of a counter now at `count`: 0 without a
/// previous sample or without `key` in it.
fn rate(dt_s: Option<f64>, key: &str, count: u64, prev: Option<&BTreeMap<String, u64>>) -> f64 {
    match (dt_s, prev.and_then(|m| m.get(key))) {
        (Some(dt), Some(&before)) => count.saturating_sub(before) as f64 / dt,
        _ => 0.0,
    }
}

/// The row of task `task` of `service` from its incarnations' `pages` (oldest first).
fn task_row(
    service: &str,
    task: &str,
    pages: &[&ServicePage],
    restarts: u32,
    now: u64,
    epoch: u64,
    ended: bool,
) -> TaskRow {
    let mut row = TaskRow {
        service: service.to_string(),
        task: task.to_string(),
        core: 0,
        priority: 0,
        releases: 0,
        rate_hz: 0.0,
        last_us: 0.0,
        peak_us: 0.0,
        p99_us: None,
        misses: 0,
        platform_misses: 0,
        budget_overruns: 0,
        stale_reads: 0,
        restarts,
        health: Health::Starting,
    };
    let mut buckets = [0u64; status::BUCKETS];
    let mut health = Health::Starting;
    for p in pages {
        let n = (p.claimed_tasks.load(Relaxed) as usize).min(status::MAX_TASKS);
        let Some((ti, s)) = p.tasks[..n]
            .iter()
            .enumerate()
            .find(|(_, s)| s.ready.load(Acquire) == 1 && s.name.get() == task)
        else {
            continue;
        };
        add_task_slot(&mut row, &mut buckets, p, ti, s);
        // The newest incarnation decides the health.
        health = task_health(p, s, now, epoch);
    }
    row.health = if ended && health != Health::Done {
        Health::Done
    } else {
        health
    };
    row.p99_us = status::quantile_ns(&buckets, 0.99).map(|v| v as f64 / 1e3);
    row
}

/// Adds one incarnation's slot `s` (task `ti` of page `p`) to the task's row and response
/// histogram.
fn add_task_slot(
    row: &mut TaskRow,
    buckets: &mut [u64; status::BUCKETS],
    p: &ServicePage,
    ti: usize,
    s: &status::TaskSlot,
) {
    row.core = s.core.load(Relaxed);
    row.priority = s.priority.load(Relaxed);
    row.releases += s.releases.load(Relaxed);
    row.misses += s.misses.load(Relaxed);
    row.platform_misses += s.platform_misses.load(Relaxed);
    row.budget_overruns += s.budget_overruns.load(Relaxed);
    row.last_us = s.last_response_ns.load(Relaxed) as f64 / 1e3;
    row.peak_us = row
        .peak_us
        .max(s.peak_response_ns.load(Relaxed) as f64 / 1e3);
    for (b, c) in buckets.iter_mut().zip(s.buckets()) {
        *b += c;
    }
    let np = (p.claimed_ports.load(Relaxed) as usize).min(status::MAX_PORTS);
    row.stale_reads += p.ports[..np]
        .iter()
        .filter(|q| q.ready.load(Acquire) == 1)
        .filter(|q| q.task.load(Relaxed) == ti as u64)
        .map(|q| q.stale_reads.load(Relaxed))
        .sum::<u64>();
}

/// The health of task slot `s` of incarnation `p` at `now`.
fn task_health(p: &ServicePage, s: &status::TaskSlot, now: u64, epoch: u64) -> Health {
    let last = s.last_release_ns.load(Relaxed);
    let period = s.period_ns.load(Relaxed).max(1);
    match p.state.load(Acquire) {
        status::STATE_FINISHED => Health::Done,
        _ if !alive(p.pid.load(Relaxed)) => Health::Dead,
        status::STATE_BUILT => Health::Starting,
        _ if epoch == 0 || now < epoch => Health::Starting,
        // Not released yet: starting within its first period, late after it.
        _ if s.releases.load(Relaxed) == 0 => {
            if now - epoch > period + 50_000_000 {
                Health::Late
            } else {
                Health::Starting
            }
        }
        _ if now.saturating_sub(last) > (4 * period).max(50_000_000) => Health::Late,
        _ => Health::Ok,
    }
}

/// Adds page `p`'s ports on topic `name` to the topic's row: the writer's published count,
/// the readers' received, dropped, rejected and stale reads.
fn add_topic_ports(row: &mut TopicRow, p: &ServicePage, name: &str) {
    let np = (p.claimed_ports.load(Relaxed) as usize).min(status::MAX_PORTS);
    for q in p.ports[..np]
        .iter()
        .filter(|q| q.ready.load(Acquire) == 1 && q.topic.get() == name)
    {
        if q.output.load(Relaxed) == 1 {
            row.published += q.published.load(Relaxed);
        } else {
            row.received += q.received.load(Relaxed);
            row.dropped += q.dropped.load(Relaxed);
            row.rejected += q.rejected.load(Relaxed);
            row.stale_reads += q.stale_reads.load(Relaxed);
        }
    }
}

impl Snapshot {
    /// The snapshot as plain text (`skybus top --once`, and what the terminal view shows).
    pub fn to_text(&self) -> String {
        let mut s = format!(
            "skybus top — `{}` (launcher pid {})  logical {:.2} / {:.2} s  platform stalls {} (max {:.0} µs){}\n",
            self.deployment,
            self.launcher_pid,
            self.logical_s,
            self.end_s,
            self.stalls,
            self.max_stall_us,
            if self.ended { "  ENDED" } else { "" }
        );
        s += &format!(
            "{:<34} {:>4} {:>4} {:>9} {:>9} {:>9} {:>9} {:>10} {:>6} {:>8} {:>7} {:>3} {:<8}\n",
            "TASK",
            "CORE",
            "PRIO",
            "RATE Hz",
            "LAST µs",
            "PEAK µs",
            "P99 µs",
            "MISS o/p",
            "BUDGET",
            "STALE",
            "RELS",
            "RST",
            "HEALTH"
        );
        for t in &self.tasks {
            s +=
                &format!(
                "{:<34} {:>4} {:>4} {:>9.1} {:>9.1} {:>9.1} {:>9} {:>10} {:>6} {:>8} {:>7} {:>3} {:<8}\n",
                format!("{}/{}", t.service, t.task),
                t.core,
                t.priority,
                t.rate_hz,
                t.last_us,
                t.peak_us,
                t.p99_us.map_or("-".into(), |v| format!("≤{v:.0}")),
                format!("{}/{}", t.misses - t.platform_misses.min(t.misses), t.platform_misses),
                t.budget_overruns,
                t.stale_reads,
                t.releases,
                t.restarts,
                t.health.label()
            );
        }
        s += &format!(
            "{:<28} {:<34} {:>9} {:>10} {:>4} {:>10} {:>8} {:>8} {:>8}\n",
            TOPIC_COLUMNS[0],
            TOPIC_COLUMNS[1],
            TOPIC_COLUMNS[2],
            TOPIC_COLUMNS[3],
            TOPIC_COLUMNS[4],
            TOPIC_COLUMNS[5],
            TOPIC_COLUMNS[6],
            TOPIC_COLUMNS[7],
            TOPIC_COLUMNS[8]
        );
        for t in &self.topics {
            s += &format!(
                "{:<28} {:<34} {:>9.1} {:>10} {:>4} {:>10} {:>8} {:>8} {:>8}\n",
                t.topic,
                t.writer,
                t.rate_hz,
                t.published,
                t.readers,
                t.received,
                t.dropped,
                t.rejected,
                t.stale_reads
            );
        }
        s
    }
}
