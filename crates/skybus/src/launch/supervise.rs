//! Supervision of a run whose services the launcher starts: a small state machine. The
//! services are spawned, awaited until every one is READY, and told one epoch; then, every
//! 25 ms in steady flight and every 5 ms in transition ([`STEADY_TICK`], [`TICK`]; a child's
//! exit and a late release wake it sooner) until the logical end, the supervisor injects the
//! faults that are due, resumes stopped
//! processes, checks health, forwards Ctrl-C, starts restarted incarnations once they are
//! ready, reaps the dead and restarts them by their policy; services that do not stop at the
//! end are terminated.

use super::health;
use super::inject;
use super::process::{
    choose_epoch, describe, send_start, spawn_service, stop_all, threads_of, Epoch, Running,
};
use super::{others, LaunchError, Plan, RunOptions, RunOutcome};
use crate::config::{ErrorKind, HealthAction, Injection, RestartPolicy};
use crate::exec::clock::monotonic_ns;
use crate::exec::STOP;
use crate::report::HealthEvent;
use std::collections::HashSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Duration;

/// How long every service may take to build its ports before the epoch.
const READY_TIMEOUT_NS: u64 = 20_000_000_000;
/// How long after the logical end services may take to stop by themselves.
const STOP_GRACE_NS: u64 = 10_000_000_000;
/// The supervisor's period while anything is in transition: before the epoch and after the
/// logical end, while an incarnation starts (its READY comes over a channel), a restart waits
/// for its backoff or a stopped process for its SIGCONT.
const TICK: Duration = Duration::from_millis(5);
/// Its period in steady flight. Nothing it looks for then needs a sooner look: a child's exit
/// wakes it at once (`launch::exits`), a release past its deadline too (the platform monitor's
/// late watch), a fault's time is slept to exactly, and a heartbeat timeout is 500 ms at
/// least. Each look costs about 50 µs of CPU on this VM, half of it the wake-up: at 5 ms the
/// looks were about a seventh of the grouped peers pipeline's CPU (8 of 57 ticks in 6 s).
const STEADY_TICK: Duration = Duration::from_millis(25);

/// Starts, supervises and stops the services of `plan` (written at `plan_path`).
pub(super) fn supervise(
    plan: &Plan,
    plan_path: &Path,
    opts: &RunOptions,
    (status, late): (
        Option<&crate::status::LauncherStatus>,
        &Arc<crate::exec::late::LateWatch>,
    ),
) -> Result<RunOutcome, LaunchError> {
    let mut s = Supervisor::spawn(plan, plan_path, opts)?;
    // A late release wakes the loop before its tick (the platform monitor looks for one), and
    // so does a child's exit.
    late.wake_me();
    let _exits = super::exits::ExitWatch::start(std::thread::current(), STEADY_TICK);
    s.health.set_late_watch(late.clone());
    s.wait_ready()?;
    let start = match choose_epoch(&plan.deployment, opts) {
        Ok(e) => e,
        Err(e) => {
            stop_all(&mut s.running);
            return Err(e);
        }
    };
    s.start(start, status);
    let bar = progress_bar(opts.progress, s.end_ns);
    loop {
        let now = monotonic_ns();
        s.inject_due(now);
        s.resume_stopped(now);
        s.check_health(now, status);
        if let Some(b) = &bar {
            b.set_position(now.saturating_sub(s.epoch).min(s.end_ns) / 1_000_000);
            let r: u32 = s.restarts.iter().sum();
            if r > 0 {
                b.set_message(format!("restarts: {r}"));
            }
        }
        s.forward_stop();
        s.start_ready_incarnations();
        s.reap(now);
        s.restart_due(now)?;
        if s.running.iter().all(Option::is_none) && s.pending.is_empty() {
            break;
        }
        if now > s.epoch + s.end_ns + STOP_GRACE_NS {
            s.terminate_stuck();
            break;
        }
        std::thread::park_timeout(s.until_next_look(monotonic_ns()));
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(s.finish())
}

/// A progress bar of the logical time flown, when asked for.
fn progress_bar(show: bool, end_ns: u64) -> Option<indicatif::ProgressBar> {
    show.then(|| {
        let b = indicatif::ProgressBar::new(end_ns / 1_000_000);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} flying [{bar:40}] {pos}/{len} ms logical {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        b
    })
}

/// Everything the supervisor knows of the run.
struct Supervisor<'a> {
    plan: &'a Plan,
    plan_path: &'a Path,
    bin_dir: PathBuf,
    tx: mpsc::Sender<(usize, u32, String)>,
    rx: mpsc::Receiver<(usize, u32, String)>,
    /// The live incarnation of each service, if any.
    running: Vec<Option<Running>>,
    exits: Vec<Vec<String>>,
    restarts: Vec<u32>,
    /// (service, when) of each restart that waits for its backoff.
    pending: Vec<(usize, u64)>,
    /// The epoch every incarnation is told (set by [`Supervisor::start`]).
    start: Epoch,
    epoch: u64,
    end_ns: u64,
    interrupted: bool,
    events: Vec<HealthEvent>,
    health: health::HealthMonitor,
    injector: inject::Injector,
    /// (when, service, pid) of each SIGCONT a stop fault owes.
    continues: Vec<(u64, usize, u32)>,
    /// Services the health policy declared failed: never restarted.
    failed: Vec<bool>,
    /// Incarnations the monitor has already acted on (killed, not yet reaped).
    condemned: HashSet<(usize, u32)>,
    /// Each service's memory and pids cgroups (none without limits).
    limits: Vec<Option<super::limits::ServiceLimits>>,
    /// Services whose next incarnation starts without its checkpoints (`restart_cold`).
    cold: Vec<bool>,
    /// (service, incarnation, kind) already logged while it runs: said once.
    logged: HashSet<(usize, u32, ErrorKind)>,
}

impl<'a> Supervisor<'a> {
    /// Spawns incarnation 0 of every service.
    fn spawn(plan: &'a Plan, plan_path: &'a Path, opts: &RunOptions) -> Result<Self, LaunchError> {
        let n = plan.deployment.services.len();
        let bin_dir = opts.bin_dir.clone().unwrap_or_else(super::default_bin_dir);
        let (tx, rx) = mpsc::channel();
        super::limits::ServiceLimits::remove_stale();
        let limits = plan
            .deployment
            .services
            .iter()
            .map(super::limits::ServiceLimits::create)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| LaunchError::Io(format!("memory or pids limits: {e}")))?;
        let mut running = Vec::with_capacity(n);
        for (i, l) in limits.iter().enumerate() {
            running.push(Some(spawn_service(
                &bin_dir,
                plan_path,
                plan,
                i,
                0,
                &tx,
                l.as_ref(),
                false,
            )?));
        }
        Ok(Self {
            plan,
            plan_path,
            bin_dir,
            tx,
            rx,
            running,
            exits: vec![Vec::new(); n],
            restarts: vec![0; n],
            pending: Vec::new(),
            start: Epoch {
                mono: 0,
                realtime: 0,
            },
            epoch: 0,
            end_ns: plan.deployment.duration_ns(),
            interrupted: false,
            events: Vec::new(),
            health: health::HealthMonitor::default(),
            injector: inject::Injector::new(&plan.faults),
            continues: Vec::new(),
            failed: vec![false; n],
            condemned: HashSet::new(),
            limits,
            cold: vec![false; n],
            logged: HashSet::new(),
        })
    }

    fn name(&self, i: usize) -> &str {
        &self.plan.deployment.services[i].name
    }

    /// Waits until every service has built its ports (READY); a service that exits first, or
    /// a timeout, stops them all.
    fn wait_ready(&mut self) -> Result<(), LaunchError> {
        let d = &self.plan.deployment;
        let deadline = monotonic_ns() + READY_TIMEOUT_NS;
        let mut ready = vec![false; self.running.len()];
        while !ready.iter().all(|&r| r) {
            if let Ok((i, _, line)) = self.rx.recv_timeout(Duration::from_millis(20)) {
                if line.trim() == "READY" {
                    ready[i] = true;
                }
            }
            let exited = self.running.iter_mut().enumerate().find_map(|(i, r)| {
                r.as_mut()
                    .and_then(|r| r.child.try_wait().ok().flatten())
                    .map(|st| (i, describe(st)))
            });
            let (service, reason) = match exited {
                Some((i, reason)) => (d.services[i].name.clone(), reason),
                None if monotonic_ns() > deadline || STOP.load(Ordering::Relaxed) => {
                    let who = d.services.iter().zip(&ready).find(|(_, &r)| !r);
                    (
                        who.map(|(s, _)| s.name.clone()).unwrap_or_default(),
                        "timed out (20 s) or interrupted".into(),
                    )
                }
                None => continue,
            };
            stop_all(&mut self.running);
            return Err(LaunchError::NotReady {
                stopped: others(d, &service),
                service,
                reason,
            });
        }
        Ok(())
    }

    /// Tells every service the timeline.
    fn start(&mut self, start: Epoch, status: Option<&crate::status::LauncherStatus>) {
        self.start = start;
        self.epoch = start.mono;
        for r in self.running.iter_mut().flatten() {
            send_start(r, start, self.end_ns);
        }
        if let Some(s) = status {
            s.set_flying(self.epoch, self.end_ns);
        }
    }

    /// A health event of service `i` now.
    fn event(
        &self,
        now: u64,
        i: usize,
        task: Option<String>,
        what: &str,
        detail: String,
    ) -> HealthEvent {
        HealthEvent {
            logical_s: now.saturating_sub(self.epoch) as f64 * 1e-9,
            service: self.name(i).to_string(),
            task,
            event: what.into(),
            detail,
            kind: None,
            level: None,
            action: None,
        }
    }

    /// An error of `kind` on service `i`, handled by its health-monitor rule: recorded with
    /// the kind, level and action, and the action taken. `alive`: the process still runs (a
    /// hang, misses), so acting on it means killing it; otherwise it has ended.
    fn handle(
        &mut self,
        now: u64,
        i: usize,
        task: Option<String>,
        kind: ErrorKind,
        detail: String,
        alive: Option<(u32, (usize, u32))>,
    ) {
        let spec = &self.plan.deployment.services[i];
        let rule = self.plan.deployment.health_rule(spec, kind);
        if let (HealthAction::Log, Some((_, (_, inc)))) = (rule.action, alive) {
            if !self.logged.insert((i, inc, kind)) {
                return;
            }
        }
        let says = match rule.action {
            HealthAction::Log if alive.is_some() => "logged",
            HealthAction::Log => "logged; the service stays ended",
            HealthAction::RestartWarm => "restarting it from its checkpoints",
            HealthAction::RestartCold => "restarting it without its checkpoints",
            HealthAction::Stop => "stopping it, not to be restarted; its consumers stay degraded",
            HealthAction::StopDeployment => "stopping the deployment",
        };
        let what = kind.key();
        let mut e = self.event(now, i, task, what, format!("{detail}; {says}"));
        e.kind = Some(kind);
        e.level = Some(rule.level);
        e.action = Some(rule.action);
        self.events.push(e);
        match rule.action {
            HealthAction::Log => {
                if alive.is_none() {
                    self.failed[i] = true;
                }
                return;
            }
            HealthAction::RestartWarm => {}
            HealthAction::RestartCold => self.cold[i] = true,
            HealthAction::Stop => self.failed[i] = true,
            HealthAction::StopDeployment => {
                self.failed[i] = true;
                STOP.store(true, Ordering::Relaxed);
            }
        }
        if let Some((pid, key)) = alive {
            crate::exec::deadline::leave_realtime(pid);
            // SAFETY: a signal to a child of ours.
            unsafe { libc::kill(pid as i32, libc::SIGKILL) };
            self.condemned.insert(key);
        }
    }

    /// How long the loop may sleep: [`STEADY_TICK`] in steady flight, [`TICK`] while anything
    /// is in transition, and never past the next fault, SIGCONT or restart due.
    fn until_next_look(&self, now: u64) -> Duration {
        let steady = now >= self.epoch
            && now + (STEADY_TICK.as_nanos() as u64) < self.epoch + self.end_ns
            && !self.interrupted
            && self.pending.is_empty()
            && self.continues.is_empty()
            && self.running.iter().flatten().all(|r| r.started);
        let tick = if steady { STEADY_TICK } else { TICK }.as_nanos() as u64;
        let due = self
            .continues
            .iter()
            .map(|c| c.0)
            .chain(self.pending.iter().map(|p| p.1))
            .chain(self.injector.next_at_ns().map(|t| self.epoch + t));
        let wait = due.fold(tick, |w, t| w.min(t.saturating_sub(now)));
        Duration::from_nanos(wait)
    }

    fn service_of(&self, name: &str) -> Option<usize> {
        self.plan
            .deployment
            .services
            .iter()
            .position(|s| s.name == name)
    }

    fn pid_of(&self, i: usize) -> Option<u32> {
        self.running[i].as_ref().map(|r| r.child.id())
    }

    /// Carries out the injected faults due by now (the launcher's share of them).
    fn inject_due(&mut self, now: u64) {
        if now < self.epoch {
            return;
        }
        for f in self.injector.due(now - self.epoch) {
            if let Some((i, detail)) = self.inject(now, &f) {
                let e = self.event(now, i, None, "injected", detail);
                self.events.push(e);
            }
        }
    }

    /// One fault: which service it concerns and what was done.
    fn inject(&mut self, now: u64, f: &crate::config::InjectedFault) -> Option<(usize, String)> {
        let d = &self.plan.deployment;
        match &f.what {
            Injection::Kill { service } => {
                let i = self.service_of(service)?;
                let pid = self.pid_of(i)?;
                // SAFETY: a signal to a child of ours.
                unsafe { libc::kill(pid as i32, libc::SIGKILL) };
                Some((i, format!("{f}: SIGKILL to pid {pid}")))
            }
            Injection::Stop { service, for_ns } => {
                let i = self.service_of(service)?;
                let pid = self.pid_of(i)?;
                // SAFETY: a signal to a child of ours.
                unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
                self.continues.push((now + for_ns, i, pid));
                Some((i, format!("{f}: SIGSTOP to pid {pid}")))
            }
            Injection::Overrun { task, .. } => d
                .services
                .iter()
                .position(|s| s.tasks.iter().any(|t| &t.name == task))
                .map(|i| (i, format!("{f}: the task's release spins past its work"))),
            Injection::Leak { service, .. } => {
                let i = self.service_of(service)?;
                Some((i, format!("{f}: the service's process leaks memory")))
            }
            Injection::Runaway { task } => d
                .services
                .iter()
                .position(|s| s.tasks.iter().any(|t| &t.name == task))
                .map(|i| (i, format!("{f}: the task's release never returns"))),
            Injection::Garbage { .. } | Injection::SlowReader { .. } => {
                self.injector.start_participant(self.plan, f);
                None
            }
            Injection::Corrupt { topic } => d
                .topics(&self.plan.catalog)
                .get(topic)
                .and_then(|info| self.service_of(&info.writer.0))
                .map(|i| {
                    (
                        i,
                        format!("{f}: its writer's samples go out 0.001 off in their first field"),
                    )
                }),
        }
    }

    /// SIGCONT to every process a stop fault stopped whose time is up (if it still lives).
    fn resume_stopped(&mut self, now: u64) {
        let (due, later): (Vec<_>, Vec<_>) = self.continues.drain(..).partition(|c| now >= c.0);
        self.continues = later;
        for (_, i, pid) in due {
            if self.pid_of(i) == Some(pid) {
                // SAFETY: a signal to a child of ours.
                unsafe { libc::kill(pid as i32, libc::SIGCONT) };
                let e = self.event(now, i, None, "continued", format!("SIGCONT to pid {pid}"));
                self.events.push(e);
            }
        }
    }

    /// Kills every incarnation the health monitor finds hung or overrunning, during the run.
    fn check_health(&mut self, now: u64, status: Option<&crate::status::LauncherStatus>) {
        if !(now > self.epoch && now < self.epoch + self.end_ns && !self.interrupted) {
            return;
        }
        // Every flying incarnation first, so a victim is never judged before its culprit is
        // seen (HealthMonitor::late_above).
        for i in 0..self.running.len() {
            if let Some(r) = self.running[i].as_ref().filter(|r| r.started) {
                self.health.watch(self.plan, i, r.incarnation);
            }
        }
        for i in 0..self.running.len() {
            let Some(r) = self.running[i].as_ref() else {
                continue;
            };
            let key = (i, r.incarnation);
            if !r.started || self.condemned.contains(&key) {
                continue;
            }
            let since = r.started_ns.max(self.epoch);
            let (pid, incarnation) = (r.child.id(), r.incarnation);
            let Some(bad) = self
                .health
                .check(self.plan, (i, incarnation, pid), since, now, status)
            else {
                continue;
            };
            let (task, kind, detail) = self.describe_unhealthy(i, bad);
            let key = (i, incarnation);
            self.handle(now, i, Some(task), kind, detail, Some((pid, key)));
        }
    }

    /// (task, event, detail) of an unhealthy verdict on service `i`.
    fn describe_unhealthy(&self, i: usize, bad: health::Unhealthy) -> (String, ErrorKind, String) {
        let spec = &self.plan.deployment.services[i];
        match bad {
            health::Unhealthy::Hung { task, silent_ns } => {
                let shortest = spec.tasks.iter().map(|t| t.period_us).min().unwrap_or(0);
                let timeout = spec.heartbeat_timeout_ns(shortest);
                (
                    task,
                    ErrorKind::Hung,
                    format!(
                        "no release for {:.0} ms (heartbeat timeout {:.0} ms)",
                        silent_ns as f64 / 1e6,
                        timeout as f64 / 1e6
                    ),
                )
            }
            health::Unhealthy::Rejecting { task, per_second } => (
                task,
                ErrorKind::InputRejections,
                format!("its readers rejected {per_second} samples in the last second"),
            ),
            health::Unhealthy::Runaway {
                task,
                late_ns,
                cpu_ns,
                budget_ns,
            } => (
                task,
                ErrorKind::BudgetOverrun,
                format!(
                    "a release {:.1} ms past its deadline used {:.1} ms of CPU since it was first seen late (budget {:.3} ms)",
                    late_ns as f64 / 1e6,
                    cpu_ns as f64 / 1e6,
                    budget_ns as f64 / 1e6
                ),
            ),
            health::Unhealthy::Throttled {
                task,
                late_ns,
                past_budget_ns,
                budget_ns,
            } => (
                task,
                ErrorKind::BudgetOverrun,
                format!(
                    "a release {:.1} ms past its deadline was charged at least {:.2} ms of CPU past its budget of {:.3} ms by the kernel, and throttled",
                    late_ns as f64 / 1e6,
                    past_budget_ns as f64 / 1e6,
                    budget_ns as f64 / 1e6
                ),
            ),
            health::Unhealthy::Overrunning { task, misses } => (
                task,
                ErrorKind::DeadlineMiss,
                format!("{misses} deadline misses in a row"),
            ),
        }
    }

    /// Ctrl-C (or SIGTERM): pass it on to every service, once.
    fn forward_stop(&mut self) {
        if STOP.load(Ordering::Relaxed) && !self.interrupted {
            self.interrupted = true;
            for r in self.running.iter_mut().flatten() {
                // SAFETY: a signal to a child of ours.
                unsafe { libc::kill(r.child.id() as i32, libc::SIGTERM) };
            }
        }
    }

    /// A restarted incarnation that says READY is told the run's timeline: it rejoins at its
    /// next release.
    fn start_ready_incarnations(&mut self) {
        while let Ok((i, inc, line)) = self.rx.try_recv() {
            if line.trim() != "READY" {
                continue;
            }
            if let Some(r) = self.running[i].as_mut() {
                if r.incarnation == inc && !r.started {
                    send_start(r, self.start, self.end_ns);
                }
            }
        }
    }

    /// Every incarnation that ended: its exit, and a restart by its policy (after its backoff).
    fn reap(&mut self, now: u64) {
        for i in 0..self.running.len() {
            let Some(r) = self.running[i].as_mut() else {
                continue;
            };
            let Ok(Some(st)) = r.child.try_wait() else {
                continue;
            };
            let inc = r.incarnation;
            self.exits[i].push(describe(st));
            self.running[i] = None;
            self.health.forget(i, inc);
            let spec = &self.plan.deployment.services[i];
            let wants = match spec.restart {
                RestartPolicy::Never => false,
                RestartPolicy::OnFailure => !st.success(),
                RestartPolicy::Always => true,
            };
            let during = now < self.epoch + self.end_ns;
            if !st.success() && during {
                let e = self.event(now, i, None, "exited", describe(st));
                self.events.push(e);
            }
            // The kernel's word, from the cgroup, not a guess from the SIGKILL.
            let oom = self.limits[i].as_mut().and_then(|l| {
                let kills = l.new_oom_kills();
                (kills > 0).then(|| format!(
                    "killed by the kernel over its memory limit of {} MiB ({kills} OOM kill{} in its cgroup, peak {} MiB)",
                    l.memory_limit_mib.unwrap_or(0),
                    if kills == 1 { "" } else { "s" },
                    l.peak_mib().map_or("?".to_string(), |m| m.to_string())
                ))
            });
            let ours = self.condemned.remove(&(i, inc));
            if !st.success() && during && !ours && !self.interrupted {
                let (kind, detail) = match (oom, st.code()) {
                    (Some(d), _) => (ErrorKind::MemoryViolation, d),
                    (None, Some(crate::exec::deadline::EXIT_RUNAWAY)) => (
                        ErrorKind::BudgetOverrun,
                        format!(
                            "a step ran past its deadline or through {} budgets without returning",
                            crate::exec::deadline::RUNAWAY_BUDGETS
                        ),
                    ),
                    (None, _) => (ErrorKind::Crash, describe(st)),
                };
                self.handle(now, i, None, kind, detail, None);
            }
            let time_left = self.epoch + self.end_ns > now + 200_000_000;
            if self.failed[i] {
                let e = self.event(now, i, None, "failed", "stopped by its health-monitor rule: not restarted; its consumers stay degraded".into());
                self.events.push(e);
            } else if wants
                && time_left
                && !self.interrupted
                && self.restarts[i] < spec.max_restarts
            {
                self.pending.push((i, now + spec.backoff_ms * 1_000_000));
            }
        }
    }

    /// Starts every restart whose backoff is over.
    fn restart_due(&mut self, now: u64) -> Result<(), LaunchError> {
        let (due, later): (Vec<_>, Vec<_>) = self.pending.drain(..).partition(|p| now >= p.1);
        self.pending = later;
        for (i, _) in due {
            self.restarts[i] += 1;
            eprintln!(
                "skybus: restarting service `{}` (restart {})",
                self.name(i),
                self.restarts[i]
            );
            let e = self.event(
                now,
                i,
                None,
                "restarted",
                format!("restart {}", self.restarts[i]),
            );
            self.events.push(e);
            self.running[i] = Some(spawn_service(
                &self.bin_dir,
                self.plan_path,
                self.plan,
                i,
                self.restarts[i],
                &self.tx,
                self.limits[i].as_ref(),
                std::mem::take(&mut self.cold[i]),
            )?);
        }
        Ok(())
    }

    /// Services still running long after the logical end: said with where their threads wait,
    /// then terminated.
    fn terminate_stuck(&mut self) {
        for (i, r) in self.running.iter().enumerate() {
            if let Some(r) = r {
                eprintln!(
                    "skybus: service `{}` (pid {}) did not stop at the logical end; its threads: {}",
                    self.name(i),
                    r.child.id(),
                    threads_of(r.child.id())
                );
            }
        }
        eprintln!("skybus: services did not stop at the logical end; terminating them");
        stop_all(&mut self.running);
        for (i, r) in self.running.iter_mut().enumerate() {
            if r.take().is_some() {
                self.exits[i].push("terminated".into());
            }
        }
    }

    /// How the services ended, and every event in logical-time order.
    fn finish(mut self) -> RunOutcome {
        self.events.extend(self.injector.finish());
        self.events
            .sort_by(|a, b| a.logical_s.total_cmp(&b.logical_s));
        RunOutcome {
            exits: self.exits,
            restarts: self.restarts,
            epoch_ns: self.epoch,
            events: self.events,
        }
    }
}
