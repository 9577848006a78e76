//! The service runtime: the `main` of every service binary, built-in or not
//! ([`ServiceBinary::main`]). What the first argument asks for:
//!
//! - `--describe`: print the binary's [`Manifest`] (kinds, ports, message layouts, its bundle and
//!   the sections that bundle owns) and exit;
//! - `--check-sections`, `--evaluate`: answer for the binary's bundle (see
//!   [`crate::config::bundle`]);
//! - `--host …`: host services in one process for a stepped run ([`super::host`]);
//! - a command the binary registered (`skybus-aircraft from-jsbsim …`);
//! - otherwise run one service as the launcher says:
//!   1. read `--plan FILE --service NAME --incarnation N`, load the plan;
//!   2. lock memory, spawn one executor thread per task (each builds its ports), print `READY`;
//!   3. read `START <epoch_ns> <end_ns>` from stdin, release the tasks on that timeline;
//!   4. stop at the logical end, on SIGTERM/SIGINT, or when the launcher's pipe closes;
//!   5. write `DIR/metrics/<service>.<incarnation>.json` and exit.

use super::plan::Plan;
use crate::bus::Domain;
use crate::config::bundle::{CheckRequest, EvaluateRequest, RecordedTopic};
use crate::config::{Bundle, KindInfo, Manifest, TaskSpec};
use crate::exec::{rt, Executor, TaskFactory, TaskRun, Timeline, STOP};
use crate::report::{ServiceMetrics, TaskRecord};
use std::io::{BufRead, Write};
use std::process::ExitCode;
use std::sync::atomic::Ordering;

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
    /// `--cold`: start without the predecessor's checkpoints (the `restart_cold` action).
    cold: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut plan = None;
    let mut service = None;
    let mut incarnation = Some(0);
    let mut start_file = None;
    let mut cold = false;
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        match a.as_str() {
            "--plan" => plan = it.next(),
            "--service" => service = it.next(),
            "--start-file" => start_file = Some(it.next().ok_or("--start-file needs a path")?),
            "--cold" => cold = true,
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
        cold,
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

/// A command a service binary runs besides being a service: its arguments after the command's
/// name in, its exit code out.
pub type CommandFn = Box<dyn Fn(&[String]) -> ExitCode + Send + Sync>;

/// A service binary: the kinds it builds and how, the bundle it belongs to, the commands it
/// runs besides. Its [`ServiceBinary::main`] is the binary's `main`.
pub struct ServiceBinary {
    manifest: Manifest,
    build: TaskBuilder,
    bundle: Option<std::sync::Arc<dyn Bundle>>,
    commands: Vec<(String, CommandFn)>,
}

impl ServiceBinary {
    /// A binary that builds the kinds `kinds` with `build`.
    pub fn new(kinds: Vec<KindInfo>, build: TaskBuilder) -> Self {
        Self {
            manifest: Manifest {
                kinds,
                bundle: None,
                messages: Vec::new(),
                commands: Vec::new(),
            },
            build,
            bundle: None,
            commands: Vec::new(),
        }
    }

    /// The binary belongs to `bundle`: it owns the bundle's deployment sections (checked with
    /// `--check-sections`) and scores runs for it (`--evaluate`).
    pub fn bundle(mut self, bundle: std::sync::Arc<dyn Bundle>) -> Self {
        self.manifest.bundle = Some(bundle.info());
        self.manifest.messages = bundle.messages();
        self.bundle = Some(bundle);
        self
    }

    /// The binary also runs command `name` (`BINARY name ARGS…`): what `skybus name …` runs
    /// when this binary is `skybus-<name>`, or a command of its own.
    pub fn command(
        mut self,
        name: &str,
        run: impl Fn(&[String]) -> ExitCode + Send + Sync + 'static,
    ) -> Self {
        self.manifest.commands.push(name.to_string());
        self.commands.push((name.to_string(), Box::new(run)));
        self
    }

    /// What `--describe` prints.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The binary's `main` (see the module docs).
    pub fn main(self) -> ExitCode {
        let args: Vec<String> = std::env::args().collect();
        let me = args
            .first()
            .map(|a| {
                std::path::Path::new(a)
                    .file_name()
                    .map(|n| n.to_string_lossy().to_string())
                    .unwrap_or_else(|| a.clone())
            })
            .unwrap_or_else(|| "service".into());
        let first = args.get(1).map(String::as_str).unwrap_or("");
        let rest = args.get(2..).unwrap_or(&[]);
        let result = match first {
            "--describe" => {
                // A closed pipe (`… --describe | head`) is the reader's choice, not an error.
                let _ = writeln!(std::io::stdout(), "{}", self.manifest.to_json());
                Ok(ExitCode::SUCCESS)
            }
            "--check-sections" => self.check_sections(),
            "--evaluate" => self.evaluate(),
            "--host" => {
                super::host::HostArgs::parse(rest).and_then(|a| super::host::serve(&a, &self.build))
            }
            "--help" | "-h" => {
                println!("{}", self.usage(&me));
                Ok(ExitCode::SUCCESS)
            }
            c => match self.commands.iter().find(|(n, _)| n == c) {
                Some((_, run)) => return run(rest),
                None => run_service(&self.manifest, self.build.clone()),
            },
        };
        match result {
            Ok(code) => code,
            Err(e) => {
                eprintln!("{me}: error: {e}");
                ExitCode::from(2)
            }
        }
    }

    fn usage(&self, me: &str) -> String {
        let kinds: Vec<_> = self
            .manifest
            .kinds
            .iter()
            .map(|k| k.name.as_str())
            .collect();
        let mut u = format!(
            "{me}: a skybus service binary (kinds {kinds:?}); `skybus run` starts it.\n\
             usage: {me} --describe | --plan FILE --service NAME [--incarnation N]"
        );
        for (c, _) in &self.commands {
            u.push_str(&format!(" | {c} …"));
        }
        u
    }

    fn bundle_or_err(&self) -> Result<&dyn Bundle, String> {
        self.bundle
            .as_deref()
            .ok_or_else(|| "this binary belongs to no bundle".to_string())
    }

    /// `--check-sections`: a [`CheckRequest`] on stdin, the [`CheckResponse`] on stdout.
    fn check_sections(&self) -> Result<ExitCode, String> {
        let b = self.bundle_or_err()?;
        let req: CheckRequest = read_request()?;
        let resp = crate::config::bundle::answer_check(b, &req);
        write_response(&resp)
    }

    /// `--evaluate`: an [`EvaluateRequest`] on stdin, the [`EvaluateResponse`] on stdout.
    fn evaluate(&self) -> Result<ExitCode, String> {
        let b = self.bundle_or_err()?;
        let req: EvaluateRequest = read_request()?;
        let resp =
            crate::config::bundle::answer_evaluate(b, &req, |p, wants| {
                Ok(super::mcap_file::read_matching(p, |topic, layout| {
                    wants(topic, &layout.type_name)
                })?
                .into_iter()
                .map(|(topic, s)| RecordedTopic {
                    topic,
                    type_name: s.layout.type_name.clone(),
                    samples: s.samples.into_iter().map(|(_, b)| b).collect(),
                })
                .collect())
            })?;
        write_response(&resp)
    }
}

fn read_request<T: serde::de::DeserializeOwned>() -> Result<T, String> {
    let mut text = String::new();
    std::io::Read::read_to_string(&mut std::io::stdin(), &mut text).map_err(|e| e.to_string())?;
    serde_json::from_str(&text).map_err(|e| format!("bad request on stdin: {e}"))
}

fn write_response<T: serde::Serialize>(v: &T) -> Result<ExitCode, String> {
    let text = serde_json::to_string(v).map_err(|e| e.to_string())?;
    let mut out = std::io::stdout().lock();
    writeln!(out, "{text}")
        .and_then(|()| out.flush())
        .map_err(|e| e.to_string())?;
    Ok(ExitCode::SUCCESS)
}

/// The `main` of a service binary that belongs to no bundle: [`ServiceBinary::main`] with
/// `manifest`'s kinds and `build`.
pub fn run(manifest: &Manifest, build: TaskBuilder) -> ExitCode {
    ServiceBinary::new(manifest.kinds.clone(), build).main()
}

fn run_service(manifest: &Manifest, build: TaskBuilder) -> Result<ExitCode, String> {
    // Before any thread: SIGXCPU (a reservation's overrun) reaches deadline task threads only.
    crate::exec::deadline::prepare_process();
    crate::exec::poke::install();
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
    let mut memory = MemoryLocking::up_front(d);
    let domain = Domain::with_prefix(&plan.domain_prefix).map_err(|e| e.to_string())?;
    // The live page first: task threads and ports claim their slots in it as they are built.
    if let Err(e) = crate::status::install_service(&plan.domain_prefix, &spec.name, incarnation) {
        eprintln!(
            "{}: warning: no live status page ({e}); `skybus top` will not see it",
            spec.name
        );
    }
    Domain::use_global(&run_dir.join("iceoryx2.toml")).map_err(|e| e.to_string())?;
    arm_faults_and_overrun_rule(&plan, &spec);
    let mut tasks = task_runs(
        &plan,
        &spec,
        manifest,
        incarnation,
        &domain,
        &build,
        &memory,
    )?;
    for (run, _) in &mut tasks {
        run.cold = args.cold;
    }
    let exec = Executor::spawn(threads_of(&spec, tasks))?;
    if let Err(e) = memory.after_build() {
        abort(exec);
        return Err(e);
    }
    crate::status::set_memory_locked(memory.lock != rt::MemoryLock::None);
    announce_ready(&args, &run_dir, &spec.name, incarnation)?;
    let tl = match await_start(&args) {
        Ok(Some(tl)) => tl,
        Ok(None) => {
            // The launcher stopped the run before it started (another service failed to
            // start, and it says which): nothing of ours to report.
            abort(exec);
            return Ok(ExitCode::from(3));
        }
        Err(e) => {
            abort(exec);
            return Err(e);
        }
    };
    // The launcher closing our stdin (or saying STOP) stops the run: no orphaned services. (A
    // unit's service has no launcher on stdin; systemd stops it with SIGTERM.)
    if args.start_file.is_none() {
        std::thread::spawn(stop_when_the_launcher_goes);
    }
    start_leaking(&plan, &spec.name, incarnation, &tl);
    let outcomes = fly(exec, tl);
    let code = write_metrics(&plan, &spec.name, incarnation, memory, outcomes)?;
    exit_after_teardown(&spec.name, code)
}

/// The plan's corruptions for this process's readers, and whether a runaway ends the process:
/// under `log` it is left to the kernel's throttling.
fn arm_faults_and_overrun_rule(plan: &Plan, spec: &crate::config::ServiceSpec) {
    crate::bus::plan_corruption(
        plan.faults
            .iter()
            .filter_map(|f| match &f.what {
                crate::config::Injection::Corrupt { topic } => Some((topic.clone(), f.at_ns)),
                _ => None,
            })
            .collect(),
    );
    crate::exec::deadline::set_runaway_exit(
        plan.deployment
            .health_rule(spec, crate::config::ErrorKind::BudgetOverrun)
            .action
            != crate::config::HealthAction::Log,
    );
}

/// The exit once the metrics are written: a task thread stuck in its ports' teardown must not
/// hold the process.
fn exit_after_teardown(service: &str, code: i32) -> Result<ExitCode, String> {
    let stuck = crate::exec::teardown_unfinished();
    if stuck > 0 {
        // Everything is reported; the kernel frees the rest. Skipping the exit-time
        // destructors keeps a thread stuck in its ports' teardown from holding the process.
        eprintln!(
            "skybus {service}: {stuck} task thread(s) still tearing down after {:?}; exiting without them",
            crate::exec::TEARDOWN_WAIT
        );
        // SAFETY: _exit ends the process at once; nothing after this point needs to run.
        unsafe { libc::_exit(code) };
    }
    Ok(ExitCode::from(code as u8))
}

/// The injected memory leak (`--inject leak:SERVICE:MIB_PER_S@S`): from logical S on, a thread
/// of the service's first incarnation allocates and touches MIB_PER_S MiB a second, in tenths,
/// and never frees them (a restart is spared, as a fixed bug would be).
fn start_leaking(plan: &Plan, service: &str, incarnation: u32, tl: &crate::exec::Timeline) {
    let Some((at_ns, mib_per_s)) = plan.faults.iter().find_map(|f| match &f.what {
        crate::config::Injection::Leak {
            service: s,
            mib_per_s,
        } if s == service => Some((f.at_ns, *mib_per_s)),
        _ => None,
    }) else {
        return;
    };
    if incarnation > 0 {
        return;
    }
    let start = tl.epoch_ns + at_ns;
    std::thread::spawn(move || {
        crate::exec::rt::unpin();
        crate::time::sleep_until(start);
        let chunk = (mib_per_s << 20) / 10;
        let mut next = start;
        while !crate::exec::STOP.load(std::sync::atomic::Ordering::Relaxed) {
            let mut leaked = vec![0u8; chunk as usize];
            // Touch every page, so the memory is resident and charged.
            for i in (0..leaked.len()).step_by(4096) {
                leaked[i] = 1;
            }
            std::hint::black_box(&leaked);
            std::mem::forget(leaked);
            next += 100_000_000;
            crate::time::sleep_until(next);
        }
    });
}

/// How much of the service's memory is locked, and why not all of it.
struct MemoryLocking {
    want: bool,
    require: bool,
    lock: rt::MemoryLock,
    error: Option<String>,
}

impl MemoryLocking {
    /// Locks everything up front only where no limit applies: under a finite RLIMIT_MEMLOCK,
    /// MCL_FUTURE would make the task threads' stacks and the peers' segments fail to map.
    fn up_front(d: &crate::config::Deployment) -> Self {
        let try_rt = d.exec.realtime != crate::config::RealtimeMode::Off;
        let mut m = Self {
            want: try_rt && d.exec.lock_memory,
            require: d.exec.realtime == crate::config::RealtimeMode::Require,
            lock: rt::MemoryLock::None,
            error: None,
        };
        if m.want && rt::can_lock_all() {
            match rt::lock_all() {
                Ok(l) => m.lock = l,
                Err(e) => m.error = Some(e.to_string()),
            }
        }
        m
    }

    /// Everything is mapped now (stacks, ports, peers' segments): locks it if it fits; an
    /// error when `realtime = "require"` and nothing could be locked.
    fn after_build(&mut self) -> Result<(), String> {
        if self.want && self.lock == rt::MemoryLock::None {
            match rt::lock_current() {
                Ok(l) => self.lock = l,
                Err(e) => {
                    self.error.get_or_insert(format!(
                        "{e} (RLIMIT_MEMLOCK {} KiB)",
                        rt::memlock_limit().map_or(u64::MAX, |l| l / 1024)
                    ));
                }
            }
        }
        if self.require && self.want && self.lock == rt::MemoryLock::None {
            return Err(format!(
                "realtime = \"require\" but memory could not be locked: {}",
                self.error.clone().unwrap_or_default()
            ));
        }
        Ok(())
    }
}

/// Every task of `spec`: its timing, core and priority from the plan, and the factory that
/// builds it inside its own thread.
fn task_runs(
    plan: &Plan,
    spec: &crate::config::ServiceSpec,
    manifest: &Manifest,
    incarnation: u32,
    domain: &Domain,
    build: &TaskBuilder,
    memory: &MemoryLocking,
) -> Result<Vec<(TaskRun, TaskFactory)>, String> {
    let d = &plan.deployment;
    let try_rt = d.exec.realtime != crate::config::RealtimeMode::Off;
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
        let policy = d.policy_of(spec);
        let early = crate::config::group::groups(spec)
            .iter()
            .flat_map(|g| g.members.iter())
            .any(|m| m.task.name == t.name && m.early);
        let run = TaskRun {
            early,
            cold: false,
            policy,
            budget_ns: t.wcet_us * 1000,
            core_reservations: plan.reservations_on(a.core),
            name: t.name.clone(),
            period_ns: t.period_us * 1000,
            deadline_ns: t.deadline_us() * 1000,
            offset_ns: t.offset_us * 1000,
            core: a.core,
            priority: a.priority,
            // A reservation spends its runtime spinning: under deadline the thread sleeps.
            spin_margin_ns: match policy {
                crate::config::Policy::Fifo => d.exec.spin_margin_us * 1000,
                crate::config::Policy::Deadline => 0,
            },
            try_realtime: try_rt,
            require_realtime: memory.require,
            memory_locked: memory.lock == rt::MemoryLock::All,
            background: t.is_background(),
            resync_from: lane_siblings(d, &spec.name, &t.name),
            overrun: plan.faults.iter().find_map(|f| match &f.what {
                crate::config::Injection::Overrun { task, spin_ns } if *task == t.name => {
                    Some((f.at_ns, *spin_ns))
                }
                crate::config::Injection::Runaway { task } if *task == t.name => {
                    Some((f.at_ns, u64::MAX))
                }
                _ => None,
            }),
        };
        let (plan_c, domain_c) = (plan.clone(), domain.clone());
        let (service_c, task_c) = (spec.name.clone(), t.name.clone());
        let node = format!("{}.{}.{}", spec.name, t.name, incarnation);
        let build = build.clone();
        // The task is built from a reference into its plan, so its ports know their service.
        let factory: TaskFactory = Box::new(move || {
            let task = plan_c
                .deployment
                .find_task(&service_c, &task_c)
                .ok_or_else(|| format!("no task {service_c}/{task_c} in the plan"))?;
            build(&plan_c, task, &domain_c, &node)
        });
        tasks.push((run, factory));
    }
    Ok(tasks)
}

/// The service's tasks by thread: a task group's members on one, in their order; every other
/// task on its own.
fn threads_of(
    spec: &crate::config::ServiceSpec,
    tasks: Vec<(TaskRun, TaskFactory)>,
) -> Vec<Vec<(TaskRun, TaskFactory)>> {
    let mut slots: Vec<Option<(TaskRun, TaskFactory)>> = tasks.into_iter().map(Some).collect();
    let mut take = |name: &str| {
        slots
            .iter_mut()
            .find(|s| s.as_ref().is_some_and(|(r, _)| r.name == name))
            .and_then(Option::take)
    };
    let mut threads: Vec<Vec<(TaskRun, TaskFactory)>> = crate::config::group::groups(spec)
        .iter()
        .map(|g| {
            g.members
                .iter()
                .filter_map(|m| take(&m.task.name))
                .collect()
        })
        .collect();
    threads.extend(slots.into_iter().flatten().map(|t| vec![t]));
    threads
}

/// Says READY on stdout; a service started by a unit also announces itself in the run
/// directory and to systemd.
fn announce_ready(
    args: &Args,
    run_dir: &std::path::Path,
    service: &str,
    incarnation: u32,
) -> Result<(), String> {
    println!("READY");
    let _ = std::io::stdout().flush();
    if args.start_file.is_some() {
        let dir = ready_dir(run_dir);
        std::fs::create_dir_all(&dir)
            .and_then(|()| {
                std::fs::write(
                    dir.join(format!("{service}.{incarnation}")),
                    std::process::id().to_string(),
                )
            })
            .map_err(|e| format!("announcing readiness in {}: {e}", dir.display()))?;
        notify_systemd("READY=1");
    }
    Ok(())
}

/// The timeline from `START <epoch> <end> [<realtime epoch>]` (stdin, or the start file); `None`
/// when the launcher stopped the run before it started.
fn await_start(args: &Args) -> Result<Option<Timeline>, String> {
    let mut line = String::new();
    match &args.start_file {
        Some(path) => line = wait_for_start_file(path)?,
        None => {
            std::io::stdin()
                .lock()
                .read_line(&mut line)
                .map_err(|e| e.to_string())?;
        }
    }
    let mut parts = line.split_whitespace();
    match (parts.next(), parts.next(), parts.next()) {
        (Some("START"), Some(e), Some(end)) => {
            if let Some(rt) = parts.next() {
                crate::exec::set_epoch_realtime_ns(
                    rt.parse().map_err(|_| "bad START realtime epoch")?,
                );
            }
            Ok(Some(Timeline {
                epoch_ns: e.parse().map_err(|_| "bad START epoch")?,
                end_ns: end.parse().map_err(|_| "bad START end")?,
            }))
        }
        _ if line.is_empty() || STOP.load(Ordering::Relaxed) => Ok(None),
        _ => Err(format!(
            "expected `START <epoch> <end>` on stdin, got `{}`",
            line.trim()
        )),
    }
}

/// Sets [`STOP`] when the launcher closes our stdin or says `STOP`.
fn stop_when_the_launcher_goes() {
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
}

/// Releases the tasks on `tl` until its end and waits for them; tears down only after every
/// task of every process has had its last release (a process exiting — unmapping shared
/// memory, removing its node — while a peer's release runs costs that release up to a
/// millisecond on a non-preemptible kernel).
fn fly(exec: Executor, tl: Timeline) -> Vec<Result<crate::exec::TaskOutcome, String>> {
    exec.start(tl);
    crate::status::set_service_state(crate::status::STATE_FLYING);
    let outcomes = exec.join();
    crate::status::set_service_state(crate::status::STATE_FINISHED);
    if !STOP.load(Ordering::Relaxed) {
        crate::exec::clock::sleep_until(
            tl.epoch_ns
                .saturating_add(tl.end_ns)
                .saturating_add(TEARDOWN_GRACE_NS),
        );
    }
    outcomes
}

/// Writes `DIR/metrics/<service>.<incarnation>.json` from the tasks' outcomes; the exit code
/// (1 when a task failed, which is said on stderr).
fn write_metrics(
    plan: &Plan,
    service: &str,
    incarnation: u32,
    memory: MemoryLocking,
    outcomes: Vec<Result<crate::exec::TaskOutcome, String>>,
) -> Result<i32, String> {
    let locked = memory.lock != rt::MemoryLock::None;
    let mut metrics = ServiceMetrics {
        service: service.to_string(),
        incarnation,
        pid: std::process::id(),
        tasks: Vec::new(),
        failures: Vec::new(),
        memory_lock: memory.lock,
        memory_lock_error: memory.error,
    };
    for o in outcomes {
        match o {
            Ok(mut o) => {
                o.metrics.rt.memory_locked = locked;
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
    let path = dir.join(format!("{service}.{incarnation}.json"));
    let json = serde_json::to_string(&metrics).map_err(|e| e.to_string())?;
    std::fs::write(&path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    for f in &metrics.failures {
        eprintln!("skybus {service}: task failed: {f}");
    }
    Ok(if metrics.failures.is_empty() { 0 } else { 1 })
}
