//! The launcher: admits a deployment (response-time analysis), starts every service as its own
//! process in a fresh iceoryx2 domain, supervises them (exit status; restart policy with
//! backoff), forwards Ctrl-C, stops them cleanly, records topics, merges every process's
//! histograms into the report and removes the domain's shared memory.

pub mod align;
pub mod collect;
pub mod connect;
pub mod enforcement;
mod exits;
pub mod expect;
mod external;
pub mod health;
pub mod helper;
pub mod host;
pub mod hosts;
pub mod inject;
pub mod interference;
pub mod limits;
pub mod lockstep;
pub mod machine;
pub mod mcap_file;
pub mod pacing;
pub mod plan;
mod process;
pub mod recorder;
pub mod recording;
pub mod replay;
pub mod service;
mod supervise;
pub mod systemd;

use crate::bus::Domain;
use crate::config::LoadedDeployment;
use crate::exec::STOP;
use crate::report::Report;
use plan::{admit, assignments, Plan, RefusalError};
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

#[derive(Debug, thiserror::Error)]
/// Why a run could not start or finish.
pub enum LaunchError {
    #[error(transparent)]
    /// The deployment failed admission (response-time analysis, privileges).
    Refused(#[from] RefusalError),
    #[error("{0}")]
    /// A file, a process or shared memory could not be made.
    Io(String),
    #[error("service `{service}` did not become ready: {reason}{}", stopped_line(.stopped))]
    /// A service failed before the start.
    NotReady {
        /// The service that failed.
        service: String,
        /// Its own error.
        reason: String,
        /// The services stopped before the start because of it.
        stopped: Vec<String>,
    },
    #[error("deployment refused: {0}")]
    /// The deployments already running leave no room for this one.
    MachineOverload(machine::Overload),
    #[error("realtime = \"require\", but {0}: refused")]
    /// `realtime = "require"` and the box cannot enforce what the deployment asks (deadline
    /// reservations, per-core cpusets, memory or pids limits).
    Unenforceable(String),
}

/// How to run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Where the report, metrics and recording go.
    pub out_dir: PathBuf,
    /// Overrides the deployment's duration.
    pub duration_s: Option<f64>,
    /// Where the service binaries are (default: next to the current executable).
    pub bin_dir: Option<PathBuf>,
    /// Print a progress bar.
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

pub use crate::config::catalog::default_bin_dir;

fn stopped_line(stopped: &[String]) -> String {
    if stopped.is_empty() {
        String::new()
    } else {
        format!(
            "; stopped {} other service(s) before the start because of it: {}",
            stopped.len(),
            stopped.join(", ")
        )
    }
}

/// The services of `d` other than `failed`, which a failed start stops.
fn others(d: &crate::config::Deployment, failed: &str) -> Vec<String> {
    d.services
        .iter()
        .map(|s| s.name.clone())
        .filter(|s| s != failed)
        .collect()
}

fn io<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> LaunchError + '_ {
    move |e| LaunchError::Io(format!("{what}: {e}"))
}

extern "C" fn on_sigint(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Runs a deployment to completion and returns its report (also written to `out_dir`): admit
/// it, prepare the run directory and the domain, start what flies beside the services
/// (recorder, keep-awake spinners, helpers, status page, platform monitor), supervise, and
/// report.
pub fn run(loaded: &LoadedDeployment, opts: &RunOptions) -> Result<Report, LaunchError> {
    let mut deployment = deployment_for(loaded, opts)?;
    let schedule = admit(loaded)?;
    for f in &opts.inject {
        f.check(&deployment, &loaded.catalog)
            .map_err(LaunchError::Io)?;
    }
    let assigned = assignments(&schedule, &loaded.deployment);
    let mut enforcement = enforcement::probe(&deployment, opts.external_services);
    // Made now, before any service is told its policy: what cannot be made is degraded below.
    let partitions = enforcement.partition(&deployment, &assigned);
    if deployment.exec.realtime == crate::config::RealtimeMode::Require
        && !enforcement.granted.complete()
    {
        return Err(LaunchError::Unenforceable(enforcement.missing().join("; ")));
    }
    enforcement.degrade(&mut deployment);
    let privileges = probe_privileges(&deployment, &enforcement);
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
    let run_dir = fresh_run_dir(&opts.out_dir)?;
    let domain = Domain::new_for_this_process().map_err(|e| LaunchError::Io(e.to_string()))?;
    let cleaned = domain.remove_leftovers();
    if cleaned > 0 {
        eprintln!("skybus: removed {cleaned} shared-memory leftovers of killed runs");
    }
    let plan = Plan {
        origin: loaded.origin.clone(),
        deployment: deployment.clone(),
        files: loaded.files.clone(),
        catalog: loaded.catalog.clone(),
        domain_prefix: domain.prefix().to_string(),
        run_dir: run_dir.display().to_string(),
        assignments: assigned,
        faults: opts.inject.clone(),
        overrides: loaded.overrides.clone(),
        externals_from_receipts: false,
    };
    let result = (|| {
        let plan_path = prepare(&plan, &domain, &run_dir)?;
        let mcap_path = opts
            .record
            .clone()
            .unwrap_or_else(|| run_dir.join("record.mcap"));
        let flown = fly(
            loaded, &plan, &plan_path, &domain, &mcap_path, opts, partitions,
        )?;
        report(&plan, &schedule, &privileges, &run_dir, &mcap_path, flown)
    })();
    domain.remove_all();
    result
}

/// The deployment as this run flies it (`--duration` applied, checked again).
fn deployment_for(
    loaded: &LoadedDeployment,
    opts: &RunOptions,
) -> Result<crate::config::Deployment, LaunchError> {
    let mut deployment = loaded.deployment.clone();
    if let Some(d) = opts.duration_s {
        deployment.duration_s = d;
        deployment
            .validate(&loaded.origin)
            .map_err(|e| LaunchError::Io(e.to_string()))?;
    }
    Ok(deployment)
}

/// The output directory, created, without what an old run left in it; its absolute path.
fn fresh_run_dir(out: &Path) -> Result<PathBuf, LaunchError> {
    std::fs::create_dir_all(out).map_err(io("creating the output directory"))?;
    let _ = std::fs::remove_file(out.join("start"));
    for sub in ["metrics", "pids", "record", "histograms", "ready"] {
        let p = out.join(sub);
        if p.exists() {
            std::fs::remove_dir_all(&p).map_err(io("clearing an old run"))?;
        }
    }
    std::fs::canonicalize(out).map_err(io("output directory"))
}

/// What every process of the run reads: the domain's iceoryx2 config, the checkpoints (owned
/// here, so they outlive the tasks' incarnations), `connect.json` and `plan.json` (its path).
fn prepare(plan: &Plan, domain: &Domain, run_dir: &Path) -> Result<PathBuf, LaunchError> {
    let d = &plan.deployment;
    domain
        .install_global(&run_dir.join("iceoryx2.toml"))
        .map_err(|e| LaunchError::Io(e.to_string()))?;
    let tasks: Vec<(String, String)> = d
        .tasks()
        .map(|(s, t)| (s.name.clone(), t.name.clone()))
        .collect();
    if let Err(e) = crate::status::create_checkpoints(domain.prefix(), &tasks) {
        eprintln!("skybus: warning: no checkpoints ({e}); a restarted task starts from nothing");
    }
    let connect = connect::Connect::new(d, &plan.catalog, &run_dir.join("iceoryx2.toml"));
    std::fs::write(
        run_dir.join("connect.json"),
        serde_json::to_string_pretty(&connect).expect("connect.json serialises"),
    )
    .map_err(io("writing connect.json"))?;
    let plan_path = run_dir.join("plan.json");
    std::fs::write(
        &plan_path,
        serde_json::to_string_pretty(plan).expect("plan serialises"),
    )
    .map_err(io("writing plan.json"))?;
    Ok(plan_path)
}

/// What a flown run leaves for its report.
struct Flown {
    outcome: RunOutcome,
    platform: crate::exec::monitor::PlatformObservation,
    recorded: crate::report::RecordingReport,
    helpers: Vec<crate::report::HelperReport>,
}

/// Flies the run: the recorder, keep-awake spinners, helpers, status page and platform
/// monitor around the supervised services, each stopped again in order.
fn fly(
    loaded: &LoadedDeployment,
    plan: &Plan,
    plan_path: &Path,
    domain: &Domain,
    mcap_path: &Path,
    opts: &RunOptions,
    partitions: Option<crate::exec::cpuset::Partitions>,
) -> Result<Flown, LaunchError> {
    let d = &plan.deployment;
    let run_dir = Path::new(&plan.run_dir);
    let recorder = recorder::Recorder::start(
        domain,
        lockstep::recorded_topics(plan),
        &run_dir.join("record"),
        mcap_path,
        recording::attachment_of(plan),
        (),
    )
    .map_err(LaunchError::Io)?;
    let keep_awake = d
        .exec
        .keep_awake
        .then(|| crate::exec::rt::KeepAwake::start(&d.cores));
    let helpers = match helper::Helpers::start(&d.helpers, &substitutions(loaded, run_dir)) {
        Ok(h) => h,
        Err(e) => {
            drop(keep_awake);
            let _ = recorder.finish();
            return Err(LaunchError::Io(e));
        }
    };
    let status = launcher_status(domain, d);
    let listed = crate::status::RunIndexEntry::create(&crate::bus::user_root(), run_dir).ok();
    // The health monitor's pages, watched by the platform monitor between its looks (systemd
    // supervises external services).
    let late = (!opts.external_services).then(crate::exec::late::LateWatch::new);
    let monitor = crate::exec::monitor::PlatformMonitor::start(
        &d.cores,
        status.clone(),
        late.clone(),
        partitions.as_ref().map_or(&[], |p| p.cores()),
    );
    let result = match &late {
        None => {
            // The domain, the plan and the pages exist: the units may start.
            service::notify_systemd("READY=1");
            external::supervise_external(plan, opts, status.as_deref())
        }
        Some(late) => {
            let r = supervise::supervise(plan, plan_path, opts, (status.as_deref(), late));
            late.finish();
            r
        }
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
    drop(partitions);
    let ((), recorded) = recorder.finish();
    if let Some(e) = &recorded.error {
        eprintln!("skybus: warning: the recording is incomplete: {e}");
    }
    Ok(Flown {
        outcome: result?,
        platform,
        recorded,
        helpers: helper_reports,
    })
}

/// What a helper's command line may name: the deployment's directory, its files, the run's.
fn substitutions(loaded: &LoadedDeployment, run_dir: &Path) -> helper::Substitutions {
    let dir = Path::new(&loaded.origin)
        .parent()
        .and_then(|p| {
            std::fs::canonicalize(if p.as_os_str().is_empty() {
                Path::new(".")
            } else {
                p
            })
            .ok()
        })
        .unwrap_or_else(|| PathBuf::from("."));
    helper::Substitutions {
        dir,
        files: loaded
            .files
            .iter()
            .map(|(k, (origin, _))| (k.clone(), origin.clone()))
            .collect(),
        out: run_dir.to_path_buf(),
    }
}

/// The launcher's live status page (what `skybus top` attaches to), if it can be made.
fn launcher_status(
    domain: &Domain,
    d: &crate::config::Deployment,
) -> Option<std::sync::Arc<crate::status::LauncherStatus>> {
    match crate::status::LauncherStatus::create(domain.prefix(), &d.name, &d.cores) {
        Ok(s) => Some(std::sync::Arc::new(s)),
        Err(e) => {
            eprintln!(
                "skybus: warning: no live status page ({e}); `skybus top` will not see this run"
            );
            None
        }
    }
}

/// The run's report: the bundles' sections from the recording, every process's metrics, the
/// expectations; written to the run directory.
fn report(
    plan: &Plan,
    schedule: &crate::sched::Schedule,
    privileges: &crate::exec::rt::Privileges,
    run_dir: &Path,
    mcap_path: &Path,
    flown: Flown,
) -> Result<Report, LaunchError> {
    let plots = collect::plots_dir(run_dir).map_err(LaunchError::Io)?;
    let (sections, evaluation_errors) =
        collect::evaluate(plan, mcap_path, &plots, &plan.deployment.name);
    for e in &evaluation_errors {
        eprintln!("skybus: warning: {e}");
    }
    let mut report = collect::build(
        plan,
        schedule,
        run_dir,
        &flown.outcome,
        sections,
        &flown.platform,
        privileges,
    )
    .map_err(LaunchError::Io)?;
    report.recording = flown.recorded;
    report.helpers = flown.helpers;
    report.expectations = expectations_of(plan, mcap_path, &report);
    collect::write(&report, plan, run_dir).map_err(LaunchError::Io)?;
    Ok(report)
}

/// The deployment's `[[expect]]` checked against the recording at `mcap` and `report` (whatever
/// serialises of it: bundles' sections included).
pub fn expectations_of(
    plan: &Plan,
    mcap: &Path,
    report: &impl serde::Serialize,
) -> Vec<crate::report::ExpectationResult> {
    let d = &plan.deployment;
    if d.expectations.is_empty() {
        return Vec::new();
    }
    let streams = if expect::recorded_topics(d).is_empty() {
        Default::default()
    } else {
        mcap_file::read(mcap).unwrap_or_default()
    };
    let json = serde_json::to_value(report).unwrap_or_default();
    expect::evaluate(d, &streams, &json)
}

/// Probes what real-time privileges this process has and says, once, what is missing, with
/// what of `enforced` the box cannot give.
fn probe_privileges(
    d: &crate::config::Deployment,
    enforced: &enforcement::Enforcement,
) -> crate::exec::rt::Privileges {
    use crate::config::RealtimeMode;
    let mut p = if d.exec.realtime == RealtimeMode::Off {
        crate::exec::rt::Privileges {
            notes: vec!["realtime = \"off\" in the deployment".into()],
            ..Default::default()
        }
    } else {
        crate::exec::rt::Privileges::probe(
            d.exec.priority_highest as i32,
            d.cores.first().copied().unwrap_or(0),
        )
    };
    let rt_missing = d.exec.realtime != RealtimeMode::Off && !p.notes.is_empty();
    let shortfalls = enforced.notes();
    let short = !shortfalls.is_empty();
    p.notes.extend(shortfalls);
    p.enforced = enforced.granted;
    if rt_missing || short {
        eprintln!(
            "skybus: warning: {}; {}",
            p.notes.join("; "),
            if rt_missing {
                "running without real-time guarantees (report: \"realtime\": false)"
            } else {
                "the run goes on without it (report: \"privileges\")"
            }
        );
    }
    p
}

/// How the services ended.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// Per service, how each incarnation ended ("exit 0", "signal 9", …).
    pub exits: Vec<Vec<String>>,
    /// Per service, how often it was restarted.
    pub restarts: Vec<u32>,
    /// CLOCK_MONOTONIC time of logical 0.
    pub epoch_ns: u64,
    /// Mode changes, in order (see [`crate::report::HealthEvent`]).
    pub events: Vec<crate::report::HealthEvent>,
}
