//! Machine-wide admission, as a partitioned avionics platform does it: a deployment that runs
//! tasks at SCHED_FIFO is admitted only if the union of its task set and those of every other
//! deployment already running on this machine passes the response-time analysis, core by core.
//! Each admitted launcher lists its tasks in `/dev/shm/skybus-admitted/<pid>.json` (a directory
//! every user may add to, like /tmp) while it runs; the check and the listing happen under one
//! file lock, so two launchers starting together cannot both squeeze in.

use crate::sched::{response_time, Interferer, ResponseTime, Schedule};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// One admitted periodic task, as other launchers see it.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AdmittedTask {
    /// The deployment it belongs to.
    pub deployment: String,
    /// The launcher's pid.
    pub pid: u32,
    /// The launcher's start time (`/proc/PID/stat` field 22): a listing whose pid now belongs
    /// to another process is not taken for a running deployment.
    #[serde(default)]
    pub started: u64,
    /// Its service.
    pub service: String,
    /// The task.
    pub task: String,
    /// The CPU it is pinned to.
    pub core: usize,
    /// SCHED_FIFO priority.
    pub priority: i32,
    /// Period.
    pub period_ns: u64,
    /// Deadline.
    pub deadline_ns: u64,
    /// WCET budget, as analysed.
    pub wcet_ns: u64,
    /// The budgets its task group steps before it on its thread (0 outside a group).
    #[serde(default)]
    pub wcet_before_ns: u64,
}

/// Why the machine cannot take the deployment.
#[derive(Debug, Clone, PartialEq)]
pub struct Overload {
    /// The task that would miss its deadline.
    pub victim: AdmittedTask,
    /// Its response-time bound with the union, ns.
    pub bound_ns: u64,
    /// The other deployments on its core.
    pub others: Vec<String>,
}

impl std::fmt::Display for Overload {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let v = &self.victim;
        write!(
            f,
            "on this machine, with {} already running, task `{}` (service `{}`, deployment `{}`) on CPU {} would miss its deadline: worst-case response time at least {:.1} µs exceeds {:.1} µs (WCET {:.1} µs, period {:.1} µs, priority {}); use other cores, or wait for the others to end",
            self.others.join(", "),
            v.task,
            v.service,
            v.deployment,
            v.core,
            self.bound_ns as f64 / 1e3,
            v.deadline_ns as f64 / 1e3,
            v.wcet_ns as f64 / 1e3,
            v.period_ns as f64 / 1e3,
            v.priority
        )
    }
}

/// The tasks of `schedule` as an admission listing.
pub fn tasks_of(deployment: &str, schedule: &Schedule) -> Vec<AdmittedTask> {
    schedule
        .tasks()
        .map(|t| AdmittedTask {
            deployment: deployment.to_string(),
            pid: std::process::id(),
            started: start_time(std::process::id()).unwrap_or(0),
            service: t.service.clone(),
            task: t.name.clone(),
            core: t.core,
            priority: t.priority,
            period_ns: t.period_ns,
            deadline_ns: t.deadline_ns,
            wcet_ns: t.wcet_ns,
            wcet_before_ns: t.wcet_before_ns,
        })
        .collect()
}

/// Checks `mine` against `theirs` (every task running elsewhere): every task of both must still
/// meet its deadline. A task is interfered with by every task on its core of higher priority,
/// and by the *other* deployments' tasks of equal priority (SCHED_FIFO serves equal priorities
/// in arrival order, so either may wait for the other).
pub fn check_union(mine: &[AdmittedTask], theirs: &[AdmittedTask]) -> Result<(), Overload> {
    let all: Vec<&AdmittedTask> = mine.iter().chain(theirs).collect();
    for v in &all {
        let higher: Vec<Interferer> = all
            .iter()
            .filter(|o| o.core == v.core && !std::ptr::eq(**o, *v))
            .filter(|o| o.priority > v.priority || (o.priority == v.priority && o.pid != v.pid))
            .map(|o| Interferer {
                wcet_ns: o.wcet_ns,
                period_ns: o.period_ns,
            })
            .collect();
        // Only a task that shares its core with another deployment can be hurt by the union.
        let shared = all.iter().any(|o| o.core == v.core && o.pid != v.pid);
        if !shared {
            continue;
        }
        if let ResponseTime::DeadlineExceeded(bound) =
            response_time(v.wcet_before_ns + v.wcet_ns, v.deadline_ns, &higher)
        {
            let mut others: Vec<String> = all
                .iter()
                .filter(|o| o.core == v.core && o.pid != v.pid)
                .map(|o| format!("`{}` (pid {})", o.deployment, o.pid))
                .collect();
            others.sort();
            others.dedup();
            return Err(Overload {
                victim: (*v).clone(),
                bound_ns: bound,
                others,
            });
        }
    }
    Ok(())
}

/// The machine's admission directory.
pub fn registry_dir() -> PathBuf {
    std::env::var_os("SKYBUS_ADMISSION_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/dev/shm/skybus-admitted"))
}

/// A process's start time in clock ticks since boot (`/proc/PID/stat` field 22).
fn start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    // The command name (field 2) is in parentheses and may hold spaces: count after it.
    let rest = &stat[stat.rfind(')')? + 2..];
    rest.split_whitespace().nth(19)?.parse().ok()
}

use crate::status::process_alive as alive;

/// Every task admitted by a live launcher other than this one; listings of dead ones are removed.
fn running(dir: &Path) -> Vec<AdmittedTask> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
        let name = e.file_name().to_string_lossy().to_string();
        let Some(pid) = name
            .strip_suffix(".json")
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if pid == std::process::id() {
            continue;
        }
        if !alive(pid) {
            let _ = std::fs::remove_file(e.path());
            continue;
        }
        if let Ok(tasks) = std::fs::read_to_string(e.path())
            .map_err(|e| e.to_string())
            .and_then(|t| serde_json::from_str::<Vec<AdmittedTask>>(&t).map_err(|e| e.to_string()))
        {
            let reused = tasks
                .first()
                .is_some_and(|t| t.started != 0 && start_time(pid).is_some_and(|s| s != t.started));
            if reused {
                let _ = std::fs::remove_file(e.path());
                continue;
            }
            out.extend(tasks);
        }
    }
    out
}

/// This launcher's listing; removed on drop.
pub struct Admitted(PathBuf);

impl Drop for Admitted {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// Admits `mine` machine-wide and lists it, or says who would miss a deadline. Without the
/// directory (a machine that forbids it) the deployment is admitted on its own analysis, with a
/// warning.
pub fn admit(mine: Vec<AdmittedTask>) -> Result<Option<Admitted>, Overload> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    let dir = registry_dir();
    if !dir.exists() {
        let made = std::fs::DirBuilder::new().mode(0o1777).create(&dir);
        if made.is_ok() {
            // The umask trimmed the mode: everyone may list, only owners remove (sticky).
            let _ = std::fs::set_permissions(&dir, std::fs::Permissions::from_mode(0o1777));
        }
    }
    let lock_path = dir.join(".lock");
    let lock = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&lock_path);
    let Ok(lock) = lock else {
        eprintln!(
            "skybus: warning: machine-wide admission unavailable ({} cannot be used); admitting on this deployment's own analysis",
            dir.display()
        );
        return Ok(None);
    };
    use std::os::fd::AsRawFd;
    // SAFETY: flock on an open fd; released when `lock` is closed.
    unsafe { libc::flock(lock.as_raw_fd(), libc::LOCK_EX) };
    let theirs = running(&dir);
    check_union(&mine, &theirs)?;
    let path = dir.join(format!("{}.json", std::process::id()));
    let listed = std::fs::write(&path, serde_json::to_string(&mine).unwrap_or_default());
    drop(lock);
    match listed {
        Ok(()) => Ok(Some(Admitted(path))),
        Err(e) => {
            eprintln!(
                "skybus: warning: cannot list this deployment in {}: {e}; other deployments will not see it",
                dir.display()
            );
            Ok(None)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn t(pid: u32, core: usize, prio: i32, period_us: u64, wcet_us: u64) -> AdmittedTask {
        AdmittedTask {
            deployment: format!("d{pid}"),
            pid,
            started: 0,
            service: "s".into(),
            task: format!("t{pid}-{prio}"),
            core,
            priority: prio,
            period_ns: period_us * 1000,
            deadline_ns: period_us * 1000,
            wcet_ns: wcet_us * 1000,
            wcet_before_ns: 0,
        }
    }

    #[test]
    fn the_union_is_analysed_core_by_core() {
        // Alone, each fits.
        let a = vec![t(1, 0, 80, 1000, 500)];
        let b = vec![t(2, 0, 80, 1000, 600)];
        assert!(check_union(&a, &[]).is_ok());
        assert!(check_union(&b, &[]).is_ok());
        // Together on core 0 at the same priority they do not: each may wait for the other.
        let e = check_union(&b, &a).unwrap_err();
        assert_eq!(e.victim.core, 0);
        assert!(e.to_string().contains("would miss its deadline"), "{e}");
        // On disjoint cores they do.
        let b1 = vec![t(2, 1, 80, 1000, 600)];
        assert!(check_union(&b1, &a).is_ok());
        // A lower-priority newcomer that fits in the slack is admitted, and it cannot hurt the
        // higher one.
        let c = vec![t(3, 0, 70, 10_000, 4000)];
        assert!(check_union(&c, &a).is_ok());
        // But one that would be starved is refused, naming itself.
        let d = vec![t(4, 0, 70, 10_000, 6000)];
        assert_eq!(check_union(&d, &a).unwrap_err().victim.pid, 4);
    }
}
