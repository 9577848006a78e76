//! The launcher: admits a deployment (response-time analysis), starts every service as its own
//! process in a fresh iceoryx2 domain, supervises them (exit status; restart policy with
//! backoff), forwards Ctrl-C, stops them cleanly, records topics, merges every process's
//! histograms into the report and removes the domain's shared memory.

pub mod align;
pub mod collect;
pub mod connect;
pub mod health;
pub mod helper;
pub mod inject;
pub mod lockstep;
pub mod machine;
pub mod mcap_file;
pub mod plan;
pub mod recorder;
pub mod replay;
pub mod service;
pub mod systemd;

use crate::bus::Domain;
use crate::config::{LoadedDeployment, RestartPolicy};
use crate::exec::clock::monotonic_ns;
use crate::exec::STOP;
use crate::report::Report;
use plan::{admit, assignments, Plan, RefusalError};
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::Ordering;
use std::sync::mpsc;
use std::time::Duration;

#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    #[error(transparent)]
    Refused(#[from] RefusalError),
    #[error("{0}")]
    Io(String),
    #[error("service `{service}` did not become ready: {reason}")]
    NotReady { service: String, reason: String },
    #[error("deployment refused: {0}")]
    MachineOverload(machine::Overload),
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out_dir: PathBuf,
    /// Overrides the deployment's duration.
    pub duration_s: Option<f64>,
    /// Where the service binaries are (default: next to the current executable).
    pub bin_dir: Option<PathBuf>,
    pub progress: bool,
    /// The MCAP recording's path (default: `out_dir/record.mcap`).
    pub record: Option<PathBuf>,
    /// Someone else starts the services (the units of `skybus export systemd`): this run
    /// creates the domain, waits for every service to announce itself ready, sets the epoch in
    /// `out_dir/start`, records, monitors and reports.
    pub external_services: bool,
    /// Logical 0 at this CLOCK_REALTIME instant (ns) instead of `start_delay_ms` after the
    /// services are ready: several boxes given the same instant (and synchronised clocks) fly
    /// one timeline.
    pub epoch_realtime_ns: Option<i64>,
    /// Faults to inject, each at its logical time (`--inject`).
    pub inject: Vec<crate::config::InjectedFault>,
}

pub(crate) struct Running {
    incarnation: u32,
    pub(crate) child: Child,
    pub(crate) stdin: Option<ChildStdin>,
    started: bool,
    /// CLOCK_MONOTONIC when it was told to start.
    started_ns: u64,
}

pub use crate::config::catalog::default_bin_dir;

fn io<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> LaunchError + '_ {
    move |e| LaunchError::Io(format!("{what}: {e}"))
}

pub(crate) fn spawn_service(
    bin_dir: &Path,
    plan_path: &Path,
    plan: &Plan,
    idx: usize,
    incarnation: u32,
    lines: &mpsc::Sender<(usize, u32, String)>,
) -> Result<Running, LaunchError> {
    let spec = &plan.deployment.services[idx];
    let key = plan
        .catalog
        .binaries
        .get(&spec.name)
        .ok_or_else(|| LaunchError::Io(format!("no binary for service `{}`", spec.name)))?;
    // A bare name is one of the flight bundle's binaries, beside skybus; else a resolved path.
    let binary = if key.contains('/') {
        PathBuf::from(key)
    } else {
        bin_dir.join(key)
    };
    let mut child = Command::new(&binary)
        .arg("--plan")
        .arg(plan_path)
        .arg("--service")
        .arg(&spec.name)
        .arg("--incarnation")
        .arg(incarnation.to_string())
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| LaunchError::Io(format!("cannot start `{}`: {e}", binary.display())))?;
    let stdout = child.stdout.take().expect("piped");
    let tx = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send((idx, incarnation, line));
        }
    });
    let pid_dir = Path::new(&plan.run_dir).join("pids");
    let _ = std::fs::create_dir_all(&pid_dir);
    let _ = std::fs::write(
        pid_dir.join(format!("{}.{incarnation}", spec.name)),
        child.id().to_string(),
    );
    let stdin = child.stdin.take();
    Ok(Running {
        incarnation,
        child,
        stdin,
        started: false,
        started_ns: 0,
    })
}

/// The run's epoch: (CLOCK_MONOTONIC, CLOCK_REALTIME) of logical 0, from `--epoch-realtime` or
/// `start_delay_ms` from now.
fn choose_epoch(d: &crate::config::Deployment, opts: &RunOptions) -> Result<Epoch, LaunchError> {
    let realtime = crate::time::realtime_ns();
    let now = monotonic_ns();
    let offset = realtime - now as i64;
    match opts.epoch_realtime_ns {
        None => {
            let mono = now + d.exec.start_delay_ms * 1_000_000;
            Ok(Epoch {
                mono,
                realtime: mono as i64 + offset,
            })
        }
        Some(t) => {
            let mono = t - offset;
            if mono < now as i64 + 50_000_000 {
                return Err(LaunchError::Io(format!(
                    "--epoch-realtime {t}: that is {:.3} s from now, and the services are ready only now; give an instant at least 50 ms ahead",
                    (mono - now as i64) as f64 / 1e9
                )));
            }
            Ok(Epoch {
                mono: mono as u64,
                realtime: t,
            })
        }
    }
}

/// Logical 0 of a run on both clocks.
#[derive(Debug, Clone, Copy)]
struct Epoch {
    mono: u64,
    realtime: i64,
}

fn send_start(r: &mut Running, epoch: Epoch, end: u64) {
    if let Some(s) = r.stdin.as_mut() {
        let _ = writeln!(s, "START {} {end} {}", epoch.mono, epoch.realtime);
        let _ = s.flush();
        r.started = true;
        r.started_ns = monotonic_ns();
    }
}

fn describe(status: std::process::ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown".into(),
    }
}

extern "C" fn on_sigint(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Runs a deployment to completion and returns its report (also written to `out_dir`).
pub fn run(loaded: &LoadedDeployment, opts: &RunOptions) -> Result<Report, LaunchError> {
    let mut deployment = loaded.deployment.clone();
    if let Some(d) = opts.duration_s {
        deployment.duration_s = d;
        deployment
            .validate(&loaded.origin)
            .map_err(|e| LaunchError::Io(e.to_string()))?;
    }
    let schedule = admit(loaded)?;
    for f in &opts.inject {
        f.check(&deployment, &loaded.catalog)
            .map_err(LaunchError::Io)?;
    }
    let privileges = probe_privileges(&deployment);
    // Machine-wide: the union with every deployment already flying at SCHED_FIFO must still be
    // schedulable. Listed until this run ends.
    let _admitted = if privileges.sched_fifo {
        machine::admit(machine::tasks_of(&deployment.name, &schedule))
            .map_err(LaunchError::MachineOverload)?
    } else {
        None
    };
    // SAFETY: the handler only stores to an atomic.
    unsafe {
        libc::signal(libc::SIGINT, on_sigint as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_sigint as *const () as libc::sighandler_t);
    }
    let out = &opts.out_dir;
    std::fs::create_dir_all(out).map_err(io("creating the output directory"))?;
    let _ = std::fs::remove_file(out.join("start"));
    for sub in ["metrics", "pids", "record", "histograms", "ready"] {
        let p = out.join(sub);
        if p.exists() {
            std::fs::remove_dir_all(&p).map_err(io("clearing an old run"))?;
        }
    }
    let run_dir = std::fs::canonicalize(out).map_err(io("output directory"))?;
    let domain = Domain::new_for_this_process().map_err(|e| LaunchError::Io(e.to_string()))?;
    let cleaned = domain.remove_leftovers();
    if cleaned > 0 {
        eprintln!("skybus: removed {cleaned} shared-memory leftovers of killed runs");
    }
    let plan = Plan {
        deployment: deployment.clone(),
        files: loaded.files.clone(),
        catalog: loaded.catalog.clone(),
        domain_prefix: domain.prefix().to_string(),
        run_dir: run_dir.display().to_string(),
        assignments: assignments(&schedule, &loaded.deployment),
        faults: opts.inject.clone(),
        bundle: loaded.bundle,
    };
    domain
        .install_global(&run_dir.join("iceoryx2.toml"))
        .map_err(|e| LaunchError::Io(e.to_string()))?;
    // Every task's checkpoint, owned here so that it outlives the task's incarnations.
    let tasks: Vec<(String, String)> = deployment
        .tasks()
        .map(|(s, t)| (s.name.clone(), t.name.clone()))
        .collect();
    if let Err(e) = crate::status::create_checkpoints(domain.prefix(), &tasks) {
        eprintln!("skybus: warning: no checkpoints ({e}); a restarted task starts from nothing");
    }
    let connect =
        connect::Connect::new(&deployment, &loaded.catalog, &run_dir.join("iceoryx2.toml"));
    std::fs::write(
        run_dir.join("connect.json"),
        serde_json::to_string_pretty(&connect).expect("connect.json serialises"),
    )
    .map_err(io("writing connect.json"))?;
    let plan_path = run_dir.join("plan.json");
    std::fs::write(
        &plan_path,
        serde_json::to_string_pretty(&plan).expect("plan serialises"),
    )
    .map_err(io("writing plan.json"))?;

    let record = lockstep::recorded_topics(&plan);
    let recorder = recorder::Recorder::start(
        &domain,
        record,
        &run_dir.join("record"),
        &opts
            .record
            .clone()
            .unwrap_or_else(|| run_dir.join("record.mcap")),
        loaded.bundle.evaluator(&deployment),
    )
    .map_err(LaunchError::Io)?;

    let keep_awake = deployment
        .exec
        .keep_awake
        .then(|| crate::exec::rt::KeepAwake::start(&deployment.cores));
    let helpers = match helper::Helpers::start(
        &deployment.helpers,
        &helper::Substitutions {
            dir: std::path::Path::new(&loaded.origin)
                .parent()
                .and_then(|p| {
                    std::fs::canonicalize(if p.as_os_str().is_empty() {
                        Path::new(".")
                    } else {
                        p
                    })
                    .ok()
                })
                .unwrap_or_else(|| PathBuf::from(".")),
            files: loaded
                .files
                .iter()
                .map(|(k, (origin, _))| (k.clone(), origin.clone()))
                .collect(),
            out: run_dir.clone(),
        },
    ) {
        Ok(h) => h,
        Err(e) => {
            drop(keep_awake);
            let _ = recorder.finish();
            domain.remove_all();
            return Err(LaunchError::Io(e));
        }
    };
    let status = match crate::status::LauncherStatus::create(
        domain.prefix(),
        &deployment.name,
        &deployment.cores,
    ) {
        Ok(s) => Some(std::sync::Arc::new(s)),
        Err(e) => {
            eprintln!(
                "skybus: warning: no live status page ({e}); `skybus top` will not see this run"
            );
            None
        }
    };
    let listed = crate::status::RunIndexEntry::create(&crate::bus::user_root(), &run_dir).ok();
    let monitor = crate::exec::monitor::PlatformMonitor::start(&deployment.cores, status.clone());
    let result = if opts.external_services {
        // The domain, the plan and the pages exist: the units may start.
        service::notify_systemd("READY=1");
        supervise_external(&plan, opts, status.as_deref())
    } else {
        supervise(&plan, &plan_path, opts, status.as_deref())
    };
    if let Some(s) = &status {
        s.set_ended();
    }
    drop(listed);
    let helper_reports = helpers.stop();
    let platform = monitor.finish();
    let _ = std::fs::write(
        run_dir.join("platform.json"),
        serde_json::to_string(&platform).unwrap_or_default(),
    );
    drop(keep_awake);
    let (recording, recorded) = recorder.finish();
    if let Some(e) = &recorded.error {
        eprintln!("skybus: warning: the recording is incomplete: {e}");
    }
    let outcome = match result {
        Ok(v) => v,
        Err(e) => {
            domain.remove_all();
            return Err(e);
        }
    };
    let mut report = collect::build(
        &plan,
        &schedule,
        &run_dir,
        &outcome,
        recording.as_ref(),
        &platform,
        &privileges,
    )
    .map_err(LaunchError::Io)?;
    report.recording = recorded;
    report.helpers = helper_reports;
    collect::write(&report, &plan, &run_dir, recording.as_ref()).map_err(LaunchError::Io)?;
    domain.remove_all();
    Ok(report)
}

/// Probes what real-time privileges this process has and says, once, what is missing.
fn probe_privileges(d: &crate::config::Deployment) -> crate::exec::rt::Privileges {
    use crate::config::RealtimeMode;
    if d.exec.realtime == RealtimeMode::Off {
        return crate::exec::rt::Privileges {
            notes: vec!["realtime = \"off\" in the deployment".into()],
            ..Default::default()
        };
    }
    let p = crate::exec::rt::Privileges::probe(
        d.exec.priority_highest as i32,
        d.cores.first().copied().unwrap_or(0),
    );
    if !p.notes.is_empty() {
        eprintln!(
            "skybus: warning: {}; running without real-time guarantees (report: \"realtime\": false)",
            p.notes.join("; ")
        );
    }
    p
}

/// How the services ended.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// Per service, how each incarnation ended ("exit 0", "signal 9", …).
    pub exits: Vec<Vec<String>>,
    pub restarts: Vec<u32>,
    /// CLOCK_MONOTONIC time of logical 0.
    pub epoch_ns: u64,
    /// Mode changes, in order (see [`crate::report::HealthEvent`]).
    pub events: Vec<crate::report::HealthEvent>,
}

/// Starts, supervises and stops the services.
fn supervise(
    plan: &Plan,
    plan_path: &Path,
    opts: &RunOptions,
    status: Option<&crate::status::LauncherStatus>,
) -> Result<RunOutcome, LaunchError> {
    let d = &plan.deployment;
    let bin_dir = opts.bin_dir.clone().unwrap_or_else(default_bin_dir);
    let (tx, rx) = mpsc::channel::<(usize, u32, String)>();
    let n = d.services.len();
    let mut running: Vec<Option<Running>> = Vec::with_capacity(n);
    for i in 0..n {
        running.push(Some(spawn_service(&bin_dir, plan_path, plan, i, 0, &tx)?));
    }
    let mut exits: Vec<Vec<String>> = vec![Vec::new(); n];
    let mut restarts = vec![0u32; n];

    // Every service must have built its ports before the epoch is set.
    let ready_deadline = monotonic_ns() + 20_000_000_000;
    let mut ready = vec![false; n];
    while !ready.iter().all(|&r| r) {
        if let Ok((i, _, line)) = rx.recv_timeout(Duration::from_millis(20)) {
            if line.trim() == "READY" {
                ready[i] = true;
            }
        }
        for (i, r) in running.iter_mut().enumerate() {
            if let Some(r) = r {
                if let Ok(Some(st)) = r.child.try_wait() {
                    let reason = describe(st);
                    stop_all(&mut running);
                    return Err(LaunchError::NotReady {
                        service: d.services[i].name.clone(),
                        reason,
                    });
                }
            }
        }
        if monotonic_ns() > ready_deadline || STOP.load(Ordering::Relaxed) {
            let who = d
                .services
                .iter()
                .zip(&ready)
                .find(|(_, &r)| !r)
                .map(|(s, _)| s.name.clone())
                .unwrap_or_default();
            stop_all(&mut running);
            return Err(LaunchError::NotReady {
                service: who,
                reason: "timed out (20 s) or interrupted".into(),
            });
        }
    }
    let end_ns = d.duration_ns();
    let start = match choose_epoch(d, opts) {
        Ok(e) => e,
        Err(e) => {
            stop_all(&mut running);
            return Err(e);
        }
    };
    let epoch = start.mono;
    for r in running.iter_mut().flatten() {
        send_start(r, start, end_ns);
    }
    if let Some(s) = status {
        s.set_flying(epoch, end_ns);
    }

    let bar = if opts.progress {
        let b = indicatif::ProgressBar::new((end_ns / 1_000_000) as u64);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{spinner} flying [{bar:40}] {pos}/{len} ms logical {msg}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let mut pending: Vec<(usize, u64)> = Vec::new(); // (service, restart time)
    let mut interrupted = false;
    let hard_end = epoch + end_ns + 10_000_000_000;
    let mut events: Vec<crate::report::HealthEvent> = Vec::new();
    let mut health = health::HealthMonitor::default();
    let mut injector = inject::Injector::new(&plan.faults);
    // (when, service, pid) of each SIGCONT a stop fault owes.
    let mut continues: Vec<(u64, usize, u32)> = Vec::new();
    // Services the health policy declared failed: never restarted.
    let mut failed = vec![false; n];
    // Incarnations the monitor has already acted on (killed, not yet reaped).
    let mut condemned: std::collections::HashSet<(usize, u32)> = Default::default();
    let logical_s = |now: u64| now.saturating_sub(epoch) as f64 * 1e-9;
    let event = |now: u64, i: usize, task: Option<String>, what: &str, detail: String| {
        crate::report::HealthEvent {
            logical_s: logical_s(now),
            service: d.services[i].name.clone(),
            task,
            event: what.into(),
            detail,
        }
    };
    let service_of = |name: &str| d.services.iter().position(|s| s.name == name);
    loop {
        let now = monotonic_ns();
        if now >= epoch {
            for f in injector.due(now - epoch) {
                let pid_of = |running: &[Option<Running>], i: usize| {
                    running[i].as_ref().map(|r| r.child.id())
                };
                use crate::config::Injection;
                let detail = match &f.what {
                    Injection::Kill { service } => service_of(service).and_then(|i| {
                        let pid = pid_of(&running, i)?;
                        unsafe { libc::kill(pid as i32, libc::SIGKILL) };
                        Some((i, format!("{f}: SIGKILL to pid {pid}")))
                    }),
                    Injection::Stop { service, for_ns } => service_of(service).and_then(|i| {
                        let pid = pid_of(&running, i)?;
                        unsafe { libc::kill(pid as i32, libc::SIGSTOP) };
                        continues.push((now + for_ns, i, pid));
                        Some((i, format!("{f}: SIGSTOP to pid {pid}")))
                    }),
                    Injection::Overrun { task, .. } => d
                        .tasks()
                        .position(|(_, t)| &t.name == task)
                        .and_then(|_| d.services.iter().position(|s| s.tasks.iter().any(|t| &t.name == task)))
                        .map(|i| (i, format!("{f}: the task's release spins past its work"))),
                    Injection::Garbage { .. } | Injection::SlowReader { .. } => {
                        injector.start_participant(plan, &f);
                        None
                    }
                    Injection::Corrupt { topic } => d
                        .topics(&plan.catalog)
                        .get(topic)
                        .and_then(|info| service_of(&info.writer.0))
                        .map(|i| (i, format!("{f}: its writer's samples go out 0.001 off in their first field"))),
                };
                if let Some((i, detail)) = detail {
                    events.push(event(now, i, None, "injected", detail));
                }
            }
        }
        let mut k = 0;
        while k < continues.len() {
            let (at, i, pid) = continues[k];
            if now >= at {
                continues.remove(k);
                if running[i].as_ref().is_some_and(|r| r.child.id() == pid) {
                    unsafe { libc::kill(pid as i32, libc::SIGCONT) };
                    events.push(event(
                        now,
                        i,
                        None,
                        "continued",
                        format!("SIGCONT to pid {pid}"),
                    ));
                }
            } else {
                k += 1;
            }
        }
        if now > epoch && now < epoch + end_ns && !interrupted {
            for i in 0..n {
                let Some(r) = running[i].as_mut() else {
                    continue;
                };
                if !r.started || condemned.contains(&(i, r.incarnation)) {
                    continue;
                }
                let since = r.started_ns.max(epoch);
                let Some(bad) = health.check(plan, i, r.incarnation, since, now) else {
                    continue;
                };
                let (task, what, detail) = match bad {
                    health::Unhealthy::Hung { task, silent_ns } => (
                        task,
                        "hung",
                        format!(
                            "no release for {:.0} ms (heartbeat timeout {:.0} ms)",
                            silent_ns as f64 / 1e6,
                            d.services[i].heartbeat_timeout_ns(
                                d.services[i]
                                    .tasks
                                    .iter()
                                    .map(|t| t.period_us)
                                    .min()
                                    .unwrap_or(0)
                            ) as f64
                                / 1e6
                        ),
                    ),
                    health::Unhealthy::Overrunning { task, misses } => (
                        task,
                        "overrunning",
                        format!("{misses} deadline misses in a row"),
                    ),
                };
                let fail = d.services[i].on_unhealthy == crate::config::UnhealthyAction::Fail;
                events.push(event(
                    now,
                    i,
                    Some(task),
                    what,
                    format!(
                        "{detail}; {}",
                        if fail {
                            "killing it, not to be restarted"
                        } else {
                            "killing it for a restart"
                        }
                    ),
                ));
                failed[i] |= fail;
                unsafe { libc::kill(r.child.id() as i32, libc::SIGKILL) };
                condemned.insert((i, r.incarnation));
            }
        }
        if let Some(b) = &bar {
            b.set_position(now.saturating_sub(epoch).min(end_ns) / 1_000_000);
            let r: u32 = restarts.iter().sum();
            if r > 0 {
                b.set_message(format!("restarts: {r}"));
            }
        }
        if STOP.load(Ordering::Relaxed) && !interrupted {
            interrupted = true;
            for r in running.iter_mut().flatten() {
                unsafe { libc::kill(r.child.id() as i32, libc::SIGTERM) };
            }
        }
        while let Ok((i, inc, line)) = rx.try_recv() {
            if line.trim() == "READY" {
                if let Some(r) = running[i].as_mut() {
                    if r.incarnation == inc && !r.started {
                        send_start(r, start, end_ns);
                    }
                }
            }
        }
        for i in 0..n {
            let Some(r) = running[i].as_mut() else {
                continue;
            };
            let Ok(Some(st)) = r.child.try_wait() else {
                continue;
            };
            exits[i].push(describe(st));
            let inc = r.incarnation;
            running[i] = None;
            health.forget(i, inc);
            let spec = &d.services[i];
            let time_left = epoch + end_ns > now + 200_000_000;
            let wants = match spec.restart {
                RestartPolicy::Never => false,
                RestartPolicy::OnFailure => !st.success(),
                RestartPolicy::Always => true,
            };
            if !st.success() && now < epoch + end_ns {
                events.push(event(now, i, None, "exited", describe(st)));
            }
            if failed[i] {
                events.push(event(
                    now,
                    i,
                    None,
                    "failed",
                    "declared failed by the health policy (on_unhealthy = \"fail\"): not restarted; its consumers stay degraded".into(),
                ));
            } else if wants && time_left && !interrupted && restarts[i] < spec.max_restarts {
                pending.push((i, now + spec.backoff_ms * 1_000_000));
            }
        }
        let mut k = 0;
        while k < pending.len() {
            let (i, at) = pending[k];
            if now >= at {
                pending.remove(k);
                restarts[i] += 1;
                eprintln!(
                    "skybus: restarting service `{}` (restart {})",
                    d.services[i].name, restarts[i]
                );
                events.push(event(
                    now,
                    i,
                    None,
                    "restarted",
                    format!("restart {}", restarts[i]),
                ));
                running[i] = Some(spawn_service(
                    &bin_dir,
                    plan_path,
                    plan,
                    i,
                    restarts[i],
                    &tx,
                )?);
            } else {
                k += 1;
            }
        }
        if running.iter().all(Option::is_none) && pending.is_empty() {
            break;
        }
        if now > hard_end {
            for (i, r) in running.iter().enumerate() {
                if let Some(r) = r {
                    eprintln!(
                        "skybus: service `{}` (pid {}) did not stop at the logical end; its threads: {}",
                        d.services[i].name,
                        r.child.id(),
                        threads_of(r.child.id())
                    );
                }
            }
            eprintln!("skybus: services did not stop at the logical end; terminating them");
            stop_all(&mut running);
            for (i, r) in running.iter_mut().enumerate() {
                if let Some(r) = r.take() {
                    exits[i].push("terminated".into());
                    drop(r);
                }
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    events.extend(injector.finish());
    events.sort_by(|a, b| a.logical_s.total_cmp(&b.logical_s));
    Ok(RunOutcome {
        exits,
        restarts,
        epoch_ns: epoch,
        events,
    })
}

/// How long a coordinator waits for units to announce their services.
const EXTERNAL_READY_WAIT_NS: u64 = 120_000_000_000;

/// A run whose services someone else starts (see [`RunOptions::external_services`]).
fn supervise_external(
    plan: &Plan,
    opts: &RunOptions,
    status: Option<&crate::status::LauncherStatus>,
) -> Result<RunOutcome, LaunchError> {
    let d = &plan.deployment;
    let run_dir = Path::new(&plan.run_dir);
    let ready = service::ready_dir(run_dir);
    // (incarnation, pid) of every announcement of service `i`.
    let announced = |i: usize| -> Vec<(u32, i32)> {
        let head = format!("{}.", d.services[i].name);
        let mut v: Vec<(u32, i32)> = std::fs::read_dir(&ready)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let inc = e
                    .file_name()
                    .to_string_lossy()
                    .strip_prefix(&head)?
                    .parse()
                    .ok()?;
                let pid = std::fs::read_to_string(e.path())
                    .ok()?
                    .trim()
                    .parse()
                    .ok()?;
                Some((inc, pid))
            })
            .collect();
        v.sort();
        v
    };
    let n = d.services.len();
    let deadline = monotonic_ns() + EXTERNAL_READY_WAIT_NS;
    while let Some(i) = (0..n).find(|&i| announced(i).is_empty()) {
        if STOP.load(Ordering::Relaxed) || monotonic_ns() > deadline {
            return Err(LaunchError::NotReady {
                service: d.services[i].name.clone(),
                reason: format!(
                    "no process announced it in {} within {} s (are its units started?)",
                    ready.display(),
                    EXTERNAL_READY_WAIT_NS / 1_000_000_000
                ),
            });
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let end_ns = d.duration_ns();
    let chosen = choose_epoch(d, opts)?;
    let epoch = chosen.mono;
    let start = run_dir.join("start");
    let tmp = run_dir.join("start.tmp");
    std::fs::write(
        &tmp,
        format!("START {epoch} {end_ns} {}\n", chosen.realtime),
    )
    .and_then(|()| std::fs::rename(&tmp, &start))
    .map_err(io("writing the start file"))?;
    if let Some(s) = status {
        s.set_flying(epoch, end_ns);
    }
    let alive = |pid: i32| unsafe { libc::kill(pid, 0) } == 0;
    let hard_end = epoch + end_ns + 10_000_000_000;
    loop {
        let now = monotonic_ns();
        let past_end = now > epoch + end_ns;
        let running = (0..n).flat_map(announced).any(|(_, pid)| alive(pid));
        if (past_end && !running) || now > hard_end {
            break;
        }
        if STOP.load(Ordering::Relaxed) {
            // systemd stops the services with us (BindsTo=); give them time to write metrics.
            let until = now + 3_000_000_000;
            while monotonic_ns() < until && (0..n).flat_map(announced).any(|(_, p)| alive(p)) {
                std::thread::sleep(Duration::from_millis(20));
            }
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let metrics = run_dir.join("metrics");
    let mut exits = Vec::with_capacity(n);
    let mut restarts = Vec::with_capacity(n);
    for i in 0..n {
        let a = announced(i);
        restarts.push(a.len().saturating_sub(1) as u32);
        exits.push(
            a.iter()
                .map(|(inc, pid)| {
                    let name = format!("{}.{inc}.json", d.services[i].name);
                    match (metrics.join(name).exists(), alive(*pid)) {
                        (_, true) => "still running".to_string(),
                        (true, false) => "ended (metrics written)".to_string(),
                        (false, false) => "ended without metrics (killed?)".to_string(),
                    }
                })
                .collect(),
        );
    }
    Ok(RunOutcome {
        exits,
        restarts,
        epoch_ns: epoch,
        events: Vec::new(),
    })
}

/// Each thread of `pid` with where it waits in the kernel (`comm: wchan`), for a diagnosis.
fn threads_of(pid: u32) -> String {
    let mut out = Vec::new();
    for e in std::fs::read_dir(format!("/proc/{pid}/task"))
        .into_iter()
        .flatten()
        .flatten()
    {
        let read = |f: &str| {
            std::fs::read_to_string(e.path().join(f))
                .map(|s| s.trim().to_string())
                .unwrap_or_else(|_| "?".into())
        };
        out.push(format!(
            "{}: {} ({})",
            read("comm"),
            read("wchan"),
            read("stat").split(' ').nth(2).unwrap_or("?")
        ));
    }
    out.join(", ")
}

/// SIGTERM every service, give them 2 s, then SIGKILL; always reaps (a zombie would look alive
/// to iceoryx2).
pub(crate) fn stop_all(running: &mut [Option<Running>]) {
    for r in running.iter_mut().flatten() {
        unsafe { libc::kill(r.child.id() as i32, libc::SIGTERM) };
        r.stdin = None;
    }
    let until = monotonic_ns() + 2_000_000_000;
    for r in running.iter_mut().flatten() {
        loop {
            match r.child.try_wait() {
                Ok(Some(_)) | Err(_) => break,
                Ok(None) if monotonic_ns() > until => {
                    let _ = r.child.kill();
                    let _ = r.child.wait();
                    break;
                }
                Ok(None) => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }
}
