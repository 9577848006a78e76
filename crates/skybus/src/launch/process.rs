//! The service processes of a run: starting one (`--plan FILE --service NAME --incarnation N`,
//! its stdout read line by line on a thread of its own), telling it the timeline, stopping them
//! all, and describing how one ended.

use super::{LaunchError, Plan, RunOptions};
use crate::exec::clock::monotonic_ns;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::ExitStatusExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// One incarnation of a service process.
pub(crate) struct Running {
    pub(crate) incarnation: u32,
    pub(crate) child: Child,
    pub(crate) stdin: Option<ChildStdin>,
    pub(crate) started: bool,
    /// CLOCK_MONOTONIC when it was told to start.
    pub(crate) started_ns: u64,
}

/// Starts incarnation `incarnation` of service `idx` of `plan`; its stdout lines arrive on
/// `lines` as (service, incarnation, line).
pub(crate) fn spawn_service(
    bin_dir: &Path,
    plan_path: &Path,
    plan: &Plan,
    idx: usize,
    incarnation: u32,
    lines: &mpsc::Sender<(usize, u32, String)>,
    limits: Option<&super::limits::ServiceLimits>,
    cold: bool,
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
    let mut cmd = Command::new(&binary);
    keep_launch_affinity(&mut cmd);
    if let Some(l) = limits {
        l.attach(&mut cmd);
    }
    if cold {
        cmd.arg("--cold");
    }
    let mut child = cmd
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
pub(crate) fn choose_epoch(
    d: &crate::config::Deployment,
    opts: &RunOptions,
) -> Result<Epoch, LaunchError> {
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
pub(crate) struct Epoch {
    pub(crate) mono: u64,
    pub(crate) realtime: i64,
}

/// Tells `r` the timeline: `START <epoch> <end> <realtime epoch>`.
pub(crate) fn send_start(r: &mut Running, epoch: Epoch, end: u64) {
    if let Some(s) = r.stdin.as_mut() {
        let _ = writeln!(s, "START {} {end} {}", epoch.mono, epoch.realtime);
        let _ = s.flush();
        r.started = true;
        r.started_ns = monotonic_ns();
    }
}

/// How a process ended: `exit N` or `signal N` (`exit 86 (runaway: a step ran past its
/// deadline or through 3 budgets)` for a task the kernel's reservation found running away).
pub(crate) fn describe(status: std::process::ExitStatus) -> String {
    match (status.code(), status.signal()) {
        (Some(crate::exec::deadline::EXIT_RUNAWAY), _) => format!(
            "exit {} (runaway: a step ran past its deadline or through {} budgets)",
            crate::exec::deadline::EXIT_RUNAWAY,
            crate::exec::deadline::RUNAWAY_BUDGETS
        ),
        (Some(c), _) => format!("exit {c}"),
        (None, Some(s)) => format!("signal {s}"),
        _ => "unknown".into(),
    }
}

/// Each thread of `pid` with where it waits in the kernel (`comm: wchan`), for a diagnosis.
pub(crate) fn threads_of(pid: u32) -> String {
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
/// Stops every running service: SIGTERM and a closed stdin, SIGKILL after 2 s.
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

/// Gives `cmd`'s child the CPUs the launcher started with: the supervisor that spawns a restart
/// may have been pinned to one core since (`exec::late::LateWatch` moves it off a core where a
/// release runs late), and a child inherits its parent thread's affinity.
fn keep_launch_affinity(cmd: &mut Command) {
    use crate::exec::rt::{set_thread_affinity, thread_affinity};
    use std::os::unix::process::CommandExt;
    static AT_LAUNCH: std::sync::OnceLock<Option<libc::cpu_set_t>> = std::sync::OnceLock::new();
    let Some(set) = *AT_LAUNCH.get_or_init(|| thread_affinity(0)) else {
        return;
    };
    // SAFETY: between fork and exec, one system call on a set copied before the fork.
    unsafe {
        cmd.pre_exec(move || {
            set_thread_affinity(0, &set);
            Ok(())
        });
    }
}
