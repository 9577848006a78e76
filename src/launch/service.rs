//! The service side of the launch protocol. Every service binary's `main` is one call to
//! [`service_main`]:
//!
//! 0. `--describe` instead prints the binary's manifest (its kinds, ports and message layouts,
//!    [`super::manifest::Manifest`]) and exits;
//! 1. read `--plan FILE --service NAME --incarnation N`, load the plan;
//! 2. lock memory, spawn one executor thread per task (each builds its ports), print `READY`;
//! 3. read `START <epoch_ns> <end_ns>` from stdin, release the tasks on that timeline;
//! 4. stop at the logical end, on SIGTERM/SIGINT, or when the launcher's pipe closes;
//! 5. write `DIR/metrics/<service>.<incarnation>.json` and exit.

use super::plan::Plan;
use crate::bus::Domain;
use crate::config::{Manifest, TaskSpec};
use crate::exec::{rt, Executor, TaskFactory, TaskRun, Timeline, STOP};
use crate::report::{ServiceMetrics, TaskRecord};
use std::io::{BufRead, Write};
use std::process::ExitCode;
use std::sync::atomic::Ordering;

/// Lockstep across processes: the launcher owns the virtual clock. It says `STEP <t>`; the
/// service steps every task released at logical t (concurrently: LET makes their order
/// irrelevant), waits for all of them and answers `DONE <t>`. `END` or a closed stdin ends it.
fn run_stepped(exec: Executor, runs: &[TaskRun]) -> Result<ExitCode, String> {
    let stepper = exec.stepped()?;
    let mut out = std::io::stdout();
    let say = |out: &mut std::io::Stdout, s: &str| -> Result<(), String> {
        writeln!(out, "{s}")
            .and_then(|()| out.flush())
            .map_err(|e| e.to_string())
    };
    say(&mut out, "CONNECTED")?;
    let stdin = std::io::stdin();
    let mut line = String::new();
    loop {
        line.clear();
        if stdin
            .lock()
            .read_line(&mut line)
            .map_err(|e| e.to_string())?
            == 0
        {
            break;
        }
        let mut parts = line.split_whitespace();
        match (parts.next(), parts.next()) {
            (Some("STEP"), Some(t)) => {
                let t: u64 = t
                    .parse()
                    .map_err(|_| format!("bad STEP `{}`", line.trim()))?;
                let mut n = 0;
                for (i, r) in runs.iter().enumerate() {
                    if t >= r.offset_ns && (t - r.offset_ns) % r.period_ns == 0 {
                        stepper.step(
                            i,
                            crate::exec::Release {
                                index: (t - r.offset_ns) / r.period_ns,
                                logical_ns: t,
                                valid_from_ns: t + r.deadline_ns,
                                period_ns: r.period_ns,
                            },
                        )?;
                        n += 1;
                    }
                }
                stepper.wait(n)?;
                say(&mut out, &format!("DONE {t}"))?;
            }
            (Some("END"), _) => break,
            _ => return Err(format!("lockstep: unexpected `{}`", line.trim())),
        }
    }
    drop(stepper);
    for o in exec.join() {
        o?;
    }
    Ok(ExitCode::SUCCESS)
}

/// Stops built task threads that will never fly (a start-up refusal): release them on an empty
/// timeline with STOP set, and reap them.
fn abort(exec: Executor) {
    STOP.store(true, Ordering::Relaxed);
    exec.start(Timeline {
        epoch_ns: 0,
        end_ns: 0,
    });
    exec.join();
}

/// How long after the logical end a service waits before tearing down.
const TEARDOWN_GRACE_NS: u64 = 20_000_000;

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::Relaxed);
}

/// Routes SIGTERM and SIGINT to [`STOP`].
pub fn install_stop_handlers() {
    // SAFETY: the handler only stores to an atomic (async-signal-safe).
    unsafe {
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
    }
}

struct Args {
    plan: String,
    service: String,
    /// None = `--incarnation auto`: the next after the ones that announced themselves in the
    /// run directory (a restart by systemd, which cannot count for us).
    incarnation: Option<u32>,
    /// Started by a unit (`skybus export systemd`): the timeline comes from this file, which the
    /// coordinating `skybus run --external-services` writes once every service is ready.
    start_file: Option<String>,
}

fn parse_args() -> Result<Args, String> {
    let mut plan = None;
    let mut service = None;
    let mut incarnation = Some(0);
    let mut start_file = None;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--plan" => plan = it.next(),
            "--service" => service = it.next(),
            "--start-file" => start_file = Some(it.next().ok_or("--start-file needs a path")?),
            "--incarnation" => {
                incarnation = match it.next().as_deref() {
                    Some("auto") => None,
                    Some(v) => Some(v.parse().map_err(|_| format!("bad --incarnation `{v}`"))?),
                    None => return Err("--incarnation needs N or `auto`".into()),
                }
            }
            other => return Err(format!("unknown argument `{other}`")),
        }
    }
    Ok(Args {
        plan: plan.ok_or("missing --plan FILE (services are started by `skybus run`)")?,
        service: service.ok_or("missing --service NAME")?,
        incarnation,
        start_file,
    })
}

/// The same task of every other lane of `service`'s lane group: (service, task).
fn lane_siblings(
    d: &crate::config::Deployment,
    service: &str,
    task: &str,
) -> Vec<(String, String)> {
    let Some(me) = d.services.iter().find(|s| s.name == service) else {
        return Vec::new();
    };
    let (Some(group), Some(index)) = (&me.lane_group, me.tasks.iter().position(|t| t.name == task))
    else {
        return Vec::new();
    };
    d.services
        .iter()
        .filter(|s| s.name != service && s.lane_group.as_ref() == Some(group))
        .filter_map(|s| s.tasks.get(index).map(|t| (s.name.clone(), t.name.clone())))
        .collect()
}

/// The directory where services announce that they are ready (`<service>.<incarnation>`), for
/// a coordinator that did not start them.
pub fn ready_dir(run_dir: &std::path::Path) -> std::path::PathBuf {
    run_dir.join("ready")
}

/// The next incarnation of `service` in `run_dir`: one after the highest announced.
fn next_incarnation(run_dir: &std::path::Path, service: &str) -> u32 {
    let head = format!("{service}.");
    std::fs::read_dir(ready_dir(run_dir))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            e.file_name()
                .to_string_lossy()
                .strip_prefix(&head)
                .and_then(|n| n.parse::<u32>().ok())
        })
        .max()
        .map_or(0, |n| n + 1)
}

/// Tells systemd (when it started us: `$NOTIFY_SOCKET`) that the service is ready, as
/// `sd_notify(0, "READY=1")` does.
pub fn notify_systemd(state: &str) {
    let Some(path) = std::env::var_os("NOTIFY_SOCKET") else {
        return;
    };
    let sock = match std::os::unix::net::UnixDatagram::unbound() {
        Ok(s) => s,
        Err(_) => return,
    };
    let bytes = path.as_encoded_bytes();
    let sent = if let Some(abstract_name) = bytes.strip_prefix(b"@") {
        use std::os::linux::net::SocketAddrExt;
        std::os::unix::net::SocketAddr::from_abstract_name(abstract_name)
            .and_then(|a| sock.send_to_addr(state.as_bytes(), &a))
    } else {
        sock.send_to(state.as_bytes(), std::path::Path::new(&path))
    };
    if let Err(e) = sent {
        eprintln!("skybus: warning: cannot notify systemd at {path:?}: {e}");
    }
}

/// Waits for the coordinator's `START <epoch> <end>` in `path` (it writes it atomically).
fn wait_for_start_file(path: &str) -> Result<String, String> {
    loop {
        if STOP.load(Ordering::Relaxed) {
            return Err("stopped before the start".into());
        }
        match std::fs::read_to_string(path) {
            Ok(s) if !s.trim().is_empty() => return Ok(s),
            Ok(_) => {}
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(format!("{path}: {e}")),
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Builds one task of the plan inside its thread: (plan, task, domain, iceoryx2 node name).
pub type TaskBuilder = std::sync::Arc<
    dyn Fn(&Plan, &TaskSpec, &Domain, &str) -> Result<Box<dyn crate::exec::Task>, String>
        + Send
        + Sync,
>;

/// The `main` of any service binary: answers `--describe` with `manifest`, or runs the service
/// the launcher names, building each of its tasks with `build`.
pub fn run(manifest: &Manifest, build: TaskBuilder) -> ExitCode {
    let me = std::env::args()
        .next()
        .map(|a| {
            std::path::Path::new(&a)
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or(a)
        })
        .unwrap_or_else(|| "service".into());
    if std::env::args().skip(1).any(|a| a == "--describe") {
        // A closed pipe (`… --describe | head`) is the reader's choice, not an error.
        let _ = writeln!(std::io::stdout(), "{}", manifest.to_json());
        return ExitCode::SUCCESS;
    }
    match run_service(manifest, build) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("{me}: error: {e}");
            ExitCode::from(2)
        }
    }
}

fn run_service(manifest: &Manifest, build: TaskBuilder) -> Result<ExitCode, String> {
    install_stop_handlers();
    let args = parse_args()?;
    let text = std::fs::read_to_string(&args.plan).map_err(|e| format!("{}: {e}", args.plan))?;
    let plan: Plan = serde_json::from_str(&text).map_err(|e| format!("{}: {e}", args.plan))?;
    let run_dir = std::path::PathBuf::from(&plan.run_dir);
    let incarnation = args
        .incarnation
        .unwrap_or_else(|| next_incarnation(&run_dir, &args.service));
    let d = &plan.deployment;
    let spec = d
        .services
        .iter()
        .find(|s| s.name == args.service)
        .ok_or_else(|| format!("service `{}` is not in the plan", args.service))?
        .clone();
    let try_rt = d.exec.realtime != crate::config::RealtimeMode::Off;
    let require_rt = d.exec.realtime == crate::config::RealtimeMode::Require;
    // Lock everything up front only where no limit applies: under a finite RLIMIT_MEMLOCK,
    // MCL_FUTURE would make the task threads' stacks and the peers' segments fail to map.
    let want_lock = try_rt && d.exec.lock_memory;
    let mut lock = rt::MemoryLock::None;
    let mut lock_error = None;
    if want_lock && rt::can_lock_all() {
        match rt::lock_all() {
            Ok(l) => lock = l,
            Err(e) => lock_error = Some(e.to_string()),
        }
    }
    let domain = Domain::with_prefix(&plan.domain_prefix).map_err(|e| e.to_string())?;
    // The live page first: task threads and ports claim their slots in it as they are built.
    if let Err(e) = crate::status::install_service(&plan.domain_prefix, &spec.name, incarnation) {
        eprintln!(
            "{}: warning: no live status page ({e}); `skybus top` will not see it",
            spec.name
        );
    }
    Domain::use_global(&std::path::Path::new(&plan.run_dir).join("iceoryx2.toml"))
        .map_err(|e| e.to_string())?;
    crate::bus::plan_corruption(
        plan.faults
            .iter()
            .filter_map(|f| match &f.what {
                crate::config::Injection::Corrupt { topic } => Some((topic.clone(), f.at_ns)),
                _ => None,
            })
            .collect(),
    );
    let mut tasks: Vec<(TaskRun, TaskFactory)> = Vec::new();
    for t in &spec.tasks {
        if !manifest.kinds.iter().any(|k| k.name == t.kind) {
            let runs: Vec<_> = manifest.kinds.iter().map(|k| k.name.as_str()).collect();
            return Err(format!(
                "task `{}` has kind `{}`, but this binary runs {runs:?}",
                t.name, t.kind
            ));
        }
        let a = plan
            .assignment(&spec.name, &t.name)
            .ok_or_else(|| format!("no assignment for task `{}`", t.name))?;
        let run = TaskRun {
            name: t.name.clone(),
            period_ns: t.period_us * 1000,
            deadline_ns: t.deadline_us() * 1000,
            offset_ns: t.offset_us * 1000,
            core: a.core,
            priority: a.priority,
            spin_margin_ns: d.exec.spin_margin_us * 1000,
            try_realtime: try_rt,
            require_realtime: require_rt,
            memory_locked: lock == rt::MemoryLock::All,
            background: t.is_background(),
            resync_from: lane_siblings(d, &spec.name, &t.name),
            overrun: plan.faults.iter().find_map(|f| match &f.what {
                crate::config::Injection::Overrun { task, spin_ns } if *task == t.name => {
                    Some((f.at_ns, *spin_ns))
                }
                _ => None,
            }),
        };
        let plan_c = plan.clone();
        let task_c = t.clone();
        let domain_c = domain.clone();
        let node = format!("{}.{}.{}", spec.name, t.name, incarnation);
        let build = build.clone();
        let factory: TaskFactory = Box::new(move || build(&plan_c, &task_c, &domain_c, &node));
        tasks.push((run, factory));
    }
    let runs: Vec<TaskRun> = tasks.iter().map(|(r, _)| r.clone()).collect();
    let exec = Executor::spawn(tasks)?;
    if want_lock && lock == rt::MemoryLock::None {
        // Everything is mapped now (stacks, ports, peers' segments): lock it if it fits.
        match rt::lock_current() {
            Ok(l) => lock = l,
            Err(e) => {
                lock_error.get_or_insert(format!(
                    "{e} (RLIMIT_MEMLOCK {} KiB)",
                    rt::memlock_limit().map_or(u64::MAX, |l| l / 1024)
                ));
            }
        }
    }
    if require_rt && want_lock && lock == rt::MemoryLock::None {
        abort(exec);
        return Err(format!(
            "realtime = \"require\" but memory could not be locked: {}",
            lock_error.unwrap_or_default()
        ));
    }
    crate::status::set_memory_locked(lock != rt::MemoryLock::None);
    println!("READY");
    let _ = std::io::stdout().flush();
    if args.start_file.is_some() {
        let dir = ready_dir(&run_dir);
        std::fs::create_dir_all(&dir)
            .and_then(|()| {
                std::fs::write(
                    dir.join(format!("{}.{incarnation}", spec.name)),
                    std::process::id().to_string(),
                )
            })
            .map_err(|e| format!("announcing readiness in {}: {e}", dir.display()))?;
        notify_systemd("READY=1");
    }

    let mut line = String::new();
    match &args.start_file {
        Some(path) => match wait_for_start_file(path) {
            Ok(l) => line = l,
            Err(e) => {
                abort(exec);
                return Err(e);
            }
        },
        None => {
            std::io::stdin()
                .lock()
                .read_line(&mut line)
                .map_err(|e| e.to_string())?;
        }
    }
    if line.trim() == "LOCKSTEP" {
        return run_stepped(exec, &runs);
    }
    let mut parts = line.split_whitespace();
    let tl = match (parts.next(), parts.next(), parts.next()) {
        (Some("START"), Some(e), Some(end)) => {
            if let Some(rt) = parts.next() {
                crate::exec::set_epoch_realtime_ns(
                    rt.parse().map_err(|_| "bad START realtime epoch")?,
                );
            }
            Timeline {
                epoch_ns: e.parse().map_err(|_| "bad START epoch")?,
                end_ns: end.parse().map_err(|_| "bad START end")?,
            }
        }
        _ => {
            abort(exec);
            return Err(format!(
                "expected `START <epoch> <end>` on stdin, got `{}`",
                line.trim()
            ));
        }
    };
    // The launcher closing our stdin (or saying STOP) stops the run: no orphaned services. (A
    // unit's service has no launcher on stdin; systemd stops it with SIGTERM.)
    let watch_stdin = args.start_file.is_none();
    std::thread::spawn(move || {
        if !watch_stdin {
            return;
        }
        let mut l = String::new();
        loop {
            l.clear();
            match std::io::stdin().lock().read_line(&mut l) {
                Ok(0) | Err(_) => break,
                Ok(_) if l.trim() == "STOP" => break,
                Ok(_) => {}
            }
        }
        STOP.store(true, Ordering::Relaxed);
    });
    exec.start(tl);
    crate::status::set_service_state(crate::status::STATE_FLYING);
    let outcomes = exec.join();
    crate::status::set_service_state(crate::status::STATE_FINISHED);
    // Tear down only after every task of every process has had its last release: a process
    // exiting (unmapping shared memory, removing its node) while a peer's release is running
    // costs that release up to a millisecond on a non-preemptible kernel.
    if !STOP.load(Ordering::Relaxed) {
        crate::exec::clock::sleep_until(
            tl.epoch_ns
                .saturating_add(tl.end_ns)
                .saturating_add(TEARDOWN_GRACE_NS),
        );
    }

    let mut metrics = ServiceMetrics {
        service: spec.name.clone(),
        incarnation: incarnation,
        pid: std::process::id(),
        tasks: Vec::new(),
        failures: Vec::new(),
        memory_lock: lock,
        memory_lock_error: lock_error,
    };
    for o in outcomes {
        match o {
            Ok(mut o) => {
                o.metrics.rt.memory_locked = lock != rt::MemoryLock::None;
                let mut record = TaskRecord::new(&o.metrics, o.ports, o.counters);
                record.notes = o.notes;
                if o.metrics.checkpoint_overflow {
                    record.notes.push(format!(
                        "its state is larger than a checkpoint page ({} bytes): not checkpointed, a restart starts from nothing",
                        crate::status::CHECKPOINT_BYTES
                    ));
                }
                record.histograms = o
                    .histograms
                    .iter()
                    .map(|(k, h)| (k.clone(), h.to_base64()))
                    .collect();
                metrics.tasks.push(record)
            }
            Err(e) => metrics.failures.push(e),
        }
    }
    let dir = std::path::Path::new(&plan.run_dir).join("metrics");
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let path = dir.join(format!("{}.{}.json", spec.name, incarnation));
    let json = serde_json::to_string(&metrics).map_err(|e| e.to_string())?;
    std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    let code = if metrics.failures.is_empty() {
        0
    } else {
        for f in &metrics.failures {
            eprintln!("skybus {}: task failed: {f}", spec.name);
        }
        1
    };
    let stuck = crate::exec::teardown_unfinished();
    if stuck > 0 {
        // Everything is reported; the kernel frees the rest. Skipping the exit-time
        // destructors keeps a thread stuck in its ports' teardown from holding the process.
        eprintln!(
            "skybus {}: {stuck} task thread(s) still tearing down after {:?}; exiting without them",
            spec.name,
            crate::exec::TEARDOWN_WAIT
        );
        // SAFETY: _exit ends the process at once; nothing after this point needs to run.
        unsafe { libc::_exit(code) };
    }
    Ok(ExitCode::from(code as u8))
}
