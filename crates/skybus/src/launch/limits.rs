//! Memory and process limits per service (`memory_limit_mib`, `pids_limit`), through the
//! cgroup v1 memory and pids controllers: one cgroup per service of a run,
//! `/sys/fs/cgroup/{memory,pids}/skybus.<launcher pid>.<service>`, which every incarnation joins
//! before it executes (so every page it touches is charged to it). A service over its memory
//! limit is killed by the kernel's OOM killer inside its cgroup only; the launcher learns it
//! from the cgroup's `oom_kill` counter (`memory.oom_control`), not by guessing from a SIGKILL.
//!
//! Locked memory (`[exec] lock_memory`) is charged like any other: a service's limit must hold
//! what it locks (its binary, stacks, iceoryx2 segments it maps), or it is killed as soon as it
//! locks.

use std::ffi::CString;
use std::path::{Path, PathBuf};

/// The cgroup v1 hierarchies used.
const MEMORY_ROOT: &str = "/sys/fs/cgroup/memory";
const PIDS_ROOT: &str = "/sys/fs/cgroup/pids";

/// One service's cgroups, removed when dropped (after its processes are gone).
#[derive(Debug)]
pub struct ServiceLimits {
    dirs: Vec<PathBuf>,
    /// `cgroup.procs` of each, for the child to write itself into before exec.
    procs: Vec<CString>,
    memory: Option<PathBuf>,
    /// The memory limit, MiB.
    pub memory_limit_mib: Option<u64>,
    /// `oom_kill` when last read.
    seen_oom_kills: u64,
}

fn write(path: &Path, value: &str) -> Result<(), String> {
    std::fs::write(path, value).map_err(|e| format!("{}: writing `{value}`: {e}", path.display()))
}

/// This launcher's cgroup for `service` under `root`, made if missing.
fn cgroup_of(root: &str, service: &str) -> Result<PathBuf, String> {
    if !Path::new(root).join("cgroup.procs").exists() {
        return Err(format!("no cgroup v1 hierarchy at {root}"));
    }
    let dir = Path::new(root).join(dir_name(service));
    if !dir.exists() {
        std::fs::create_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    Ok(dir)
}

/// Whether this process can make cgroups for the limits `spec`s ask for: the hierarchies are
/// mounted and writable. The reason, naming the hierarchy, when not.
pub fn available<'a>(
    specs: impl IntoIterator<Item = &'a crate::config::ServiceSpec>,
) -> Result<(), String> {
    let (mut memory, mut pids) = (false, false);
    for s in specs {
        memory |= s.memory_limit_mib.is_some();
        pids |= s.pids_limit.is_some();
    }
    for (root, asked) in [(MEMORY_ROOT, memory), (PIDS_ROOT, pids)] {
        if !asked {
            continue;
        }
        if !Path::new(root).join("cgroup.procs").exists() {
            return Err(format!("no cgroup v1 hierarchy at {root}"));
        }
        let c = CString::new(root).expect("no NUL in a path");
        // SAFETY: access(2) on a valid C string.
        if unsafe { libc::access(c.as_ptr(), libc::W_OK) } != 0 {
            return Err(format!("{root} is not writable (needs root)"));
        }
    }
    Ok(())
}

fn dir_name(service: &str) -> String {
    format!("skybus.{}.{service}", std::process::id())
}

impl ServiceLimits {
    /// The cgroups of `spec`'s limits (none when it has none).
    pub fn create(spec: &crate::config::ServiceSpec) -> Result<Option<Self>, String> {
        if spec.memory_limit_mib.is_none() && spec.pids_limit.is_none() {
            return Ok(None);
        }
        let mut made = Self {
            dirs: Vec::new(),
            procs: Vec::new(),
            memory: None,
            memory_limit_mib: spec.memory_limit_mib,
            seen_oom_kills: 0,
        };
        let mut join = |root: &str| -> Result<PathBuf, String> {
            let dir = cgroup_of(root, &spec.name)?;
            made.procs.push(
                CString::new(dir.join("cgroup.procs").to_string_lossy().as_bytes())
                    .expect("no NUL in a path"),
            );
            made.dirs.push(dir.clone());
            Ok(dir)
        };
        let memory = match spec.memory_limit_mib {
            Some(mib) => {
                let dir = join(MEMORY_ROOT)?;
                write(&dir.join("memory.limit_in_bytes"), &(mib << 20).to_string())?;
                Some(dir)
            }
            None => None,
        };
        if let Some(n) = spec.pids_limit {
            let dir = join(PIDS_ROOT)?;
            write(&dir.join("pids.max"), &n.to_string())?;
        }
        made.memory = memory;
        made.seen_oom_kills = made.oom_kills();
        Ok(Some(made))
    }

    /// Makes `cmd`'s child join the cgroups between fork and exec.
    pub fn attach(&self, cmd: &mut std::process::Command) {
        use std::os::unix::process::CommandExt;
        let procs = self.procs.clone();
        // SAFETY: between fork and exec only async-signal-safe calls (open, write, close) on
        // paths built before the fork.
        unsafe {
            cmd.pre_exec(move || {
                for p in &procs {
                    let fd = libc::open(p.as_ptr(), libc::O_WRONLY);
                    if fd < 0 {
                        return Err(std::io::Error::last_os_error());
                    }
                    let ok = libc::write(fd, b"0\n".as_ptr().cast(), 2) == 2;
                    libc::close(fd);
                    if !ok {
                        return Err(std::io::Error::last_os_error());
                    }
                }
                Ok(())
            });
        }
    }

    /// The cgroup's OOM kills so far.
    pub fn oom_kills(&self) -> u64 {
        let Some(dir) = &self.memory else { return 0 };
        std::fs::read_to_string(dir.join("memory.oom_control"))
            .ok()
            .and_then(|t| {
                t.lines()
                    .find_map(|l| l.strip_prefix("oom_kill ")?.trim().parse().ok())
            })
            .unwrap_or(0)
    }

    /// The most memory the service's cgroup has used so far, MiB.
    pub fn peak_mib(&self) -> Option<u64> {
        let dir = self.memory.as_ref()?;
        let bytes: u64 = std::fs::read_to_string(dir.join("memory.max_usage_in_bytes"))
            .ok()?
            .trim()
            .parse()
            .ok()?;
        Some(bytes >> 20)
    }

    /// OOM kills since the last call: the kernel killed the service for its memory limit.
    pub fn new_oom_kills(&mut self) -> u64 {
        let now = self.oom_kills();
        let new = now.saturating_sub(self.seen_oom_kills);
        self.seen_oom_kills = now;
        new
    }

    /// Removes the cgroups of launchers that are gone (a SIGKILLed one leaves them).
    pub fn remove_stale() {
        for root in [MEMORY_ROOT, PIDS_ROOT] {
            let Ok(entries) = std::fs::read_dir(root) else {
                continue;
            };
            for e in entries.filter_map(|e| e.ok()) {
                let name = e.file_name().to_string_lossy().to_string();
                let Some(pid) = name
                    .strip_prefix("skybus.")
                    .and_then(|r| r.split('.').next())
                    .and_then(|p| p.parse::<i32>().ok())
                else {
                    continue;
                };
                // SAFETY: kill with signal 0 only probes whether the process exists.
                let alive = unsafe { libc::kill(pid, 0) } == 0;
                if !alive {
                    let _ = std::fs::remove_dir(e.path());
                }
            }
        }
    }
}

impl Drop for ServiceLimits {
    fn drop(&mut self) {
        for d in &self.dirs {
            let _ = std::fs::remove_dir(d);
        }
    }
}
