//! One exclusive cpuset per core, so each core is a root domain of its own and a
//! SCHED_DEADLINE reservation can be pinned to it (partitioned EDF). The kernel refuses
//! `sched_setaffinity` for a deadline task and admits a reservation against its root domain's
//! bandwidth, so pinning goes through the cpuset (`Documentation/scheduler/sched-deadline.rst`
//! §5).
//!
//! cgroup v1 (the `cpuset` hierarchy): `skybus.coreN` under the root cpuset, `cpu_exclusive`,
//! with the root's `sched_load_balance` off while any exist (that is what splits the root
//! domain; other processes are not migrated between cores meanwhile). The launcher creates them
//! before the services start and removes them at the end; a partition left by a SIGKILLed
//! launcher is reused by the next run and removed at its end, as shared memory is. A task
//! thread joins its core's partition by writing its thread id to `tasks`.
//!
//! cgroup v2 partitions (`cpuset.cpus.partition = root`) are not used: a v2 partition takes its
//! CPUs from every process outside it (the root keeps one, which every other process of the
//! box then shares with that core's tasks), and threads of a
//! process join other cgroups only inside a threaded subtree, whose domain controller (memory)
//! then covers all of it, so per-core partitions and a memory limit per service exclude each
//! other.
//! Under v2 alone the deadline policy says so (`launch/enforcement.rs`) and the tasks run as
//! under `fifo`.

use std::path::{Path, PathBuf};

/// Where the cgroup v1 cpuset hierarchy is mounted.
pub const V1_ROOT: &str = "/sys/fs/cgroup/cpuset";

/// The directory of core `core`'s partition.
pub fn partition_dir(core: usize) -> PathBuf {
    Path::new(V1_ROOT).join(format!("skybus.core{core}"))
}

/// What this machine offers for per-core partitions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum CpusetSupport {
    /// A writable cgroup v1 cpuset hierarchy.
    V1,
    /// Only cgroup v2 (not supported yet).
    V2Only,
    /// No cpuset controller, or not writable (not root).
    None,
}

/// Probes the cpuset hierarchy.
pub fn support() -> CpusetSupport {
    let v1 = Path::new(V1_ROOT).join("cpuset.cpus");
    if v1.exists() {
        // SAFETY: access(2) on a valid C string.
        let p = std::ffi::CString::new(V1_ROOT).unwrap();
        if unsafe { libc::access(p.as_ptr(), libc::W_OK) } == 0 {
            return CpusetSupport::V1;
        }
        return CpusetSupport::None;
    }
    let v2 = std::fs::read_to_string("/sys/fs/cgroup/cgroup.controllers").unwrap_or_default();
    if v2.split_whitespace().any(|c| c == "cpuset") {
        CpusetSupport::V2Only
    } else {
        CpusetSupport::None
    }
}

/// The per-core partitions of a run, removed when dropped.
#[derive(Debug)]
pub struct Partitions {
    cores: Vec<usize>,
}

fn write(path: &Path, value: &str) -> Result<(), String> {
    std::fs::write(path, value).map_err(|e| format!("{}: writing `{value}`: {e}", path.display()))
}

impl Partitions {
    /// Creates (or reuses) an exclusive cpuset for each of `cores` and splits the root domain.
    pub fn create(cores: &[usize]) -> Result<Self, String> {
        if support() != CpusetSupport::V1 {
            return Err(match support() {
                CpusetSupport::V2Only => {
                    "only cgroup v2 is mounted; per-core partitions need the v1 cpuset hierarchy for now".into()
                }
                _ => format!("{V1_ROOT} is missing or not writable (needs root)"),
            });
        }
        let mems = std::fs::read_to_string(Path::new(V1_ROOT).join("cpuset.mems"))
            .map_err(|e| format!("{V1_ROOT}/cpuset.mems: {e}"))?;
        let mems = mems
            .trim()
            .split([',', '-'])
            .next()
            .unwrap_or("0")
            .to_string();
        let made = Self {
            cores: cores.to_vec(),
        };
        for &c in cores {
            let dir = partition_dir(c);
            if !dir.exists() {
                std::fs::create_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            }
            write(&dir.join("cpuset.cpus"), &c.to_string())?;
            write(&dir.join("cpuset.mems"), &mems)?;
            write(&dir.join("cpuset.cpu_exclusive"), "1")?;
            write(&dir.join("cpuset.sched_load_balance"), "1")?;
        }
        write(&Path::new(V1_ROOT).join("cpuset.sched_load_balance"), "0")?;
        Ok(made)
    }

    /// The cores partitioned.
    pub fn cores(&self) -> &[usize] {
        &self.cores
    }

    /// Removes partitions a previous run left (a SIGKILLed launcher) if nothing is in them, and
    /// gives the root domain back; partitions in use by a live run are kept.
    pub fn remove_stale() {
        remove_unused(&all_partitions());
    }
}

fn all_partitions() -> Vec<usize> {
    let Ok(entries) = std::fs::read_dir(V1_ROOT) else {
        return Vec::new();
    };
    entries
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.file_name()
                .to_str()?
                .strip_prefix("skybus.core")?
                .parse()
                .ok()
        })
        .collect()
}

fn remove_unused(cores: &[usize]) {
    for &c in cores {
        let dir = partition_dir(c);
        let busy = std::fs::read_to_string(dir.join("tasks"))
            .map(|t| !t.trim().is_empty())
            .unwrap_or(false);
        if !busy {
            let _ = std::fs::remove_dir(&dir);
        }
    }
    if all_partitions().is_empty() && Path::new(V1_ROOT).exists() {
        let _ = std::fs::write(Path::new(V1_ROOT).join("cpuset.sched_load_balance"), "1");
    }
}

impl Drop for Partitions {
    fn drop(&mut self) {
        remove_unused(&self.cores);
    }
}

/// Moves the calling thread into core `core`'s partition (its affinity becomes that core).
pub fn join(core: usize) -> Result<(), String> {
    // SAFETY: gettid has no preconditions.
    let tid = unsafe { libc::syscall(libc::SYS_gettid) };
    write(&partition_dir(core).join("tasks"), &tid.to_string())
}
