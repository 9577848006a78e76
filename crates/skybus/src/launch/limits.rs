//! Memory and process limits per service (`memory_limit_mib`, `pids_limit`), through the
//! memory and pids cgroup controllers: one cgroup per service of a run, which every incarnation
//! joins before it executes (so every page it touches is charged to it). A service over its
//! memory limit is killed by the kernel's OOM killer inside its cgroup only; the launcher learns
//! it from the cgroup's own `oom_kill` counter, not by guessing from a SIGKILL.
//!
//! Both cgroup versions, whichever the box has for the controllers asked (v1 first):
//! - v1: `/sys/fs/cgroup/{memory,pids}/skybus.<launcher pid>.<service>`, `memory.limit_in_bytes`,
//!   `pids.max`, the kill count in `memory.oom_control`, the peak in `memory.max_usage_in_bytes`;
//! - v2 (the unified hierarchy, found in `/proc/self/mountinfo`):
//!   `<mount>/skybus.<launcher pid>.<service>`, with the controllers enabled in the root's
//!   `cgroup.subtree_control` (left on at the end); `memory.max` and `memory.swap.max = 0` (so
//!   the service is killed at its limit, not swapped: stricter than v1's `limit_in_bytes`,
//!   which does not cover swap where the box has any), `pids.max`, the kill count in
//!   `memory.events`, the peak in `memory.peak` (kernels ≥ 5.19).
//!
//! Locked memory (`[exec] lock_memory`) is charged like any other: a service's limit must hold
//! what it locks (its binary, stacks, iceoryx2 segments it maps), or it is killed as soon as it
//! locks.

use std::ffi::CString;
use std::path::{Path, PathBuf};

/// The cgroup v1 hierarchies used.
const MEMORY_ROOT: &str = "/sys/fs/cgroup/memory";
const PIDS_ROOT: &str = "/sys/fs/cgroup/pids";

/// The controllers that `memory` and `pids` limits need, by name.
fn controllers(memory: bool, pids: bool) -> Vec<&'static str> {
    [("memory", memory), ("pids", pids)]
        .into_iter()
        .filter_map(|(c, asked)| asked.then_some(c))
        .collect()
}

/// The cgroup v1 hierarchy of controller `c`.
fn v1_root(c: &str) -> &'static str {
    if c == "memory" {
        MEMORY_ROOT
    } else {
        PIDS_ROOT
    }
}

/// Where the services' cgroups go.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Hierarchy {
    /// One cgroup v1 hierarchy per controller.
    V1 {
        /// The memory hierarchy's root.
        memory: PathBuf,
        /// The pids hierarchy's root.
        pids: PathBuf,
    },
    /// The cgroup v2 hierarchy, mounted at `root`.
    V2 {
        /// Its mount point.
        root: PathBuf,
    },
}

/// The cgroup2 mount point in a `/proc/self/mountinfo` text, if any.
pub fn cgroup2_mount(mountinfo: &str) -> Option<PathBuf> {
    mountinfo.lines().find_map(|l| {
        let (left, right) = l.split_once(" - ")?;
        if right.split_whitespace().next()? != "cgroup2" {
            return None;
        }
        left.split_whitespace().nth(4).map(PathBuf::from)
    })
}

fn writable(dir: &Path) -> bool {
    let Ok(c) = CString::new(dir.to_string_lossy().as_bytes()) else {
        return false;
    };
    // SAFETY: access(2) on a valid C string.
    unsafe { libc::access(c.as_ptr(), libc::W_OK) == 0 }
}

impl Hierarchy {
    /// The hierarchy this box offers for the controllers asked: v1 where both are mounted as
    /// v1 (and writable), else v2 where its root lists them (and is writable). Why not, naming
    /// what was looked at.
    pub fn find(memory: bool, pids: bool) -> Result<Self, String> {
        let asked = controllers(memory, pids);
        let v1 = asked
            .iter()
            .all(|c| Path::new(v1_root(c)).join("cgroup.procs").exists());
        if v1 {
            return match asked
                .iter()
                .map(|c| v1_root(c))
                .find(|r| !writable(Path::new(r)))
            {
                Some(root) => Err(format!("{root} is not writable (needs root)")),
                None => Ok(Self::V1 {
                    memory: MEMORY_ROOT.into(),
                    pids: PIDS_ROOT.into(),
                }),
            };
        }
        let mountinfo = std::fs::read_to_string("/proc/self/mountinfo").unwrap_or_default();
        let Some(root) = cgroup2_mount(&mountinfo) else {
            return Err(format!(
                "no cgroup v1 hierarchy at {} and no cgroup v2 mount",
                asked
                    .iter()
                    .map(|c| v1_root(c))
                    .collect::<Vec<_>>()
                    .join(" or ")
            ));
        };
        Self::v2_at(&root, &asked)
    }

    /// The v2 hierarchy at `root`, if it offers `controllers` and is writable.
    fn v2_at(root: &Path, controllers: &[&str]) -> Result<Self, String> {
        let offered = std::fs::read_to_string(root.join("cgroup.controllers")).unwrap_or_default();
        if let Some(c) = controllers
            .iter()
            .find(|c| !offered.split_whitespace().any(|o| o == **c))
        {
            return Err(format!(
                "cgroup v2 at {} has no {c} controller (it has: {})",
                root.display(),
                offered.trim()
            ));
        }
        if !writable(root) {
            return Err(format!("{} is not writable (needs root)", root.display()));
        }
        Ok(Self::V2 { root: root.into() })
    }
}

/// `skybus doctor`'s lines for the memory and pids controllers, each as (check, value, ok,
/// advice): which hierarchy per-service limits would use, or why none.
pub fn controller_checks() -> Vec<(String, String, bool, String)> {
    [("memory", true, false), ("pids", false, true)]
        .into_iter()
        .map(|(c, memory, pids)| match Hierarchy::find(memory, pids) {
            Ok(h) => (
                format!("{c} controller"),
                match h {
                    Hierarchy::V1 { .. } => format!("/sys/fs/cgroup/{c} (cgroup v1)"),
                    Hierarchy::V2 { root } => format!("{} (cgroup v2)", root.display()),
                },
                true,
                format!("the {c} controller is there for per-service limits"),
            ),
            Err(e) => (
                format!("{c} controller"),
                e,
                false,
                format!("run as root on a box with the {c} controller (cgroup v1 or v2); without it the limits are not enforced"),
            ),
        })
        .collect()
}

/// Whether this process can make cgroups for the limits `spec`s ask for; the reason when not.
pub fn available<'a>(
    specs: impl IntoIterator<Item = &'a crate::config::ServiceSpec>,
) -> Result<Hierarchy, String> {
    let (mut memory, mut pids) = (false, false);
    for s in specs {
        memory |= s.memory_limit_mib.is_some();
        pids |= s.pids_limit.is_some();
    }
    let h = Hierarchy::find(memory, pids)?;
    if let Hierarchy::V2 { root } = &h {
        // Done here, not per service: a root that holds processes itself (a container's
        // namespace root) refuses it (EBUSY), and that must degrade the run, not end it.
        enable_v2(root, &controllers(memory, pids))?;
    }
    Ok(h)
}

/// One service's cgroups, removed when dropped (after its processes are gone).
#[derive(Debug)]
pub struct ServiceLimits {
    dirs: Vec<PathBuf>,
    /// `cgroup.procs` of each, for the child to write itself into before exec.
    procs: Vec<CString>,
    /// The memory cgroup, and whether it is v2's.
    memory: Option<(PathBuf, bool)>,
    /// The memory limit, MiB.
    pub memory_limit_mib: Option<u64>,
    /// `oom_kill` when last read.
    seen_oom_kills: u64,
}

fn write(path: &Path, value: &str) -> Result<(), String> {
    std::fs::write(path, value).map_err(|e| format!("{}: writing `{value}`: {e}", path.display()))
}

/// This launcher's cgroup for `service` under `root`, made if missing.
fn cgroup_of(root: &Path, service: &str) -> Result<PathBuf, String> {
    let dir = root.join(dir_name(service));
    if !dir.exists() {
        std::fs::create_dir(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    Ok(dir)
}

fn dir_name(service: &str) -> String {
    format!("skybus.{}.{service}", std::process::id())
}

/// Enables `controllers` for the children of v2's `root`, where not yet.
fn enable_v2(root: &Path, controllers: &[&str]) -> Result<(), String> {
    let control = root.join("cgroup.subtree_control");
    let on = std::fs::read_to_string(&control).unwrap_or_default();
    for c in controllers {
        if !on.split_whitespace().any(|o| o == *c) {
            write(&control, &format!("+{c}"))?;
        }
    }
    Ok(())
}

impl ServiceLimits {
    /// The cgroups of `spec`'s limits (none when it has none), on the box's hierarchy.
    pub fn create(spec: &crate::config::ServiceSpec) -> Result<Option<Self>, String> {
        if spec.memory_limit_mib.is_none() && spec.pids_limit.is_none() {
            return Ok(None);
        }
        let h = Hierarchy::find(spec.memory_limit_mib.is_some(), spec.pids_limit.is_some())?;
        Self::create_in(spec, &h).map(Some)
    }

    /// The cgroups of `spec`'s limits under `h`.
    pub fn create_in(spec: &crate::config::ServiceSpec, h: &Hierarchy) -> Result<Self, String> {
        let mut made = Self {
            dirs: Vec::new(),
            procs: Vec::new(),
            memory: None,
            memory_limit_mib: spec.memory_limit_mib,
            seen_oom_kills: 0,
        };
        let mut join = |root: &Path| -> Result<PathBuf, String> {
            let dir = cgroup_of(root, &spec.name)?;
            made.procs.push(
                CString::new(dir.join("cgroup.procs").to_string_lossy().as_bytes())
                    .expect("no NUL in a path"),
            );
            made.dirs.push(dir.clone());
            Ok(dir)
        };
        let bytes = spec.memory_limit_mib.map(|mib| (mib << 20).to_string());
        match h {
            Hierarchy::V1 { memory, pids } => {
                if let Some(b) = &bytes {
                    let dir = join(memory)?;
                    write(&dir.join("memory.limit_in_bytes"), b)?;
                    made.memory = Some((dir, false));
                }
                if let Some(n) = spec.pids_limit {
                    write(&join(pids)?.join("pids.max"), &n.to_string())?;
                }
            }
            Hierarchy::V2 { root } => {
                enable_v2(
                    root,
                    &controllers(bytes.is_some(), spec.pids_limit.is_some()),
                )?;
                let dir = join(root)?;
                if let Some(b) = &bytes {
                    write(&dir.join("memory.max"), b)?;
                    if dir.join("memory.swap.max").exists() {
                        write(&dir.join("memory.swap.max"), "0")?;
                    }
                    made.memory = Some((dir.clone(), true));
                }
                if let Some(n) = spec.pids_limit {
                    write(&dir.join("pids.max"), &n.to_string())?;
                }
            }
        }
        made.seen_oom_kills = made.oom_kills();
        Ok(made)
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

    /// The cgroup's OOM kills so far (`oom_kill` of v1's `memory.oom_control`, v2's
    /// `memory.events`).
    pub fn oom_kills(&self) -> u64 {
        let Some((dir, v2)) = &self.memory else {
            return 0;
        };
        let file = if *v2 {
            "memory.events"
        } else {
            "memory.oom_control"
        };
        std::fs::read_to_string(dir.join(file))
            .ok()
            .and_then(|t| {
                t.lines()
                    .find_map(|l| l.strip_prefix("oom_kill ")?.trim().parse().ok())
            })
            .unwrap_or(0)
    }

    /// The most memory the service's cgroup has used so far, MiB.
    pub fn peak_mib(&self) -> Option<u64> {
        let (dir, v2) = self.memory.as_ref()?;
        let file = if *v2 {
            "memory.peak"
        } else {
            "memory.max_usage_in_bytes"
        };
        let bytes: u64 = std::fs::read_to_string(dir.join(file))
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

    /// Removes the cgroups of launchers that are gone (a SIGKILLed one leaves them), under
    /// every hierarchy this box has.
    pub fn remove_stale() {
        let mut roots: Vec<PathBuf> = vec![MEMORY_ROOT.into(), PIDS_ROOT.into()];
        let mountinfo = std::fs::read_to_string("/proc/self/mountinfo").unwrap_or_default();
        roots.extend(cgroup2_mount(&mountinfo));
        for root in roots {
            remove_stale_under(&root);
        }
    }
}

fn remove_stale_under(root: &Path) {
    let Ok(entries) = std::fs::read_dir(root) else {
        return;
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

impl Drop for ServiceLimits {
    fn drop(&mut self) {
        for d in &self.dirs {
            let _ = std::fs::remove_dir(d);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `/proc/self/mountinfo` of a cgroup v2-only box (Debian 12, systemd), abridged.
    const V2_ONLY: &str = "\
22 28 0:21 / /sys rw,nosuid,nodev,noexec,relatime shared:7 - sysfs sysfs rw
26 22 0:23 / /sys/fs/cgroup rw,nosuid,nodev,noexec,relatime shared:9 - cgroup2 cgroup2 rw,nsdelegate,memory_recursiveprot
28 1 254:1 / / rw,relatime shared:1 - ext4 /dev/vda1 rw,errors=remount-ro
";
    /// This VM's: v1 hierarchies and a hybrid cgroup2 mount.
    const HYBRID: &str = "\
40 30 0:35 / /sys/fs/cgroup/memory rw,relatime - cgroup cgroup rw,memory
45 30 0:40 / /sys/fs/cgroup/unified rw,relatime - cgroup2 cgroup2 rw
";

    #[test]
    fn the_cgroup2_mount_is_found_in_mountinfo() {
        assert_eq!(cgroup2_mount(V2_ONLY), Some("/sys/fs/cgroup".into()));
        assert_eq!(cgroup2_mount(HYBRID), Some("/sys/fs/cgroup/unified".into()));
        assert_eq!(
            cgroup2_mount("28 1 254:1 / / rw - ext4 /dev/vda1 rw\n"),
            None
        );
    }

    fn spec(memory: Option<u64>, pids: Option<u64>) -> crate::config::ServiceSpec {
        let mut s: crate::config::ServiceSpec =
            toml::from_str("name = \"leaky\"\n[[task]]\nname = \"t\"\nkind = \"x\"\nperiod_us = 1000\nwcet_us = 10\n")
                .unwrap();
        s.memory_limit_mib = memory;
        s.pids_limit = pids;
        s
    }

    /// A directory shaped as a cgroup v2 root offering `controllers`: the files the kernel
    /// has, as plain files (what the launcher writes is read back; the kernel's enforcement is
    /// `tests/partitioning.rs`'s, on this box's v1).
    fn fake_v2_root(tag: &str, controllers: &str) -> PathBuf {
        let root = std::env::temp_dir().join(format!("skybus-v2-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        std::fs::write(root.join("cgroup.controllers"), controllers).unwrap();
        std::fs::write(root.join("cgroup.subtree_control"), "").unwrap();
        root
    }

    #[test]
    fn under_cgroup_v2_a_service_gets_one_cgroup_with_both_limits_and_its_own_kill_count() {
        let root = fake_v2_root("both", "cpuset cpu io memory hugetlb pids rdma misc\n");
        let h = Hierarchy::v2_at(&root, &["memory", "pids"]).unwrap();
        let mut l = ServiceLimits::create_in(&spec(Some(400), Some(64)), &h).unwrap();
        let dir = root.join(dir_name("leaky"));
        let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap();
        assert_eq!(read("memory.max"), (400u64 << 20).to_string());
        assert_eq!(read("pids.max"), "64");
        // The controllers were enabled for the root's children (the last write stands here).
        let control = std::fs::read_to_string(root.join("cgroup.subtree_control")).unwrap();
        assert_eq!(control, "+pids", "{control}");
        assert_eq!(l.procs.len(), 1, "one cgroup for both controllers");
        assert!(l.procs[0].to_str().unwrap().ends_with("/cgroup.procs"));
        // v2's counters.
        std::fs::write(
            dir.join("memory.events"),
            "low 0\nhigh 0\nmax 12\noom 1\noom_kill 1\noom_group_kill 0\n",
        )
        .unwrap();
        std::fs::write(dir.join("memory.peak"), (400u64 << 20).to_string()).unwrap();
        assert_eq!(l.new_oom_kills(), 1);
        assert_eq!(l.new_oom_kills(), 0, "counted once");
        assert_eq!(l.peak_mib(), Some(400));
        for f in ["memory.max", "pids.max", "memory.events", "memory.peak"] {
            std::fs::remove_file(dir.join(f)).unwrap();
        }
        drop(l);
        assert!(!dir.exists(), "removed with the limits");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn a_v2_root_without_the_controller_is_refused_by_name() {
        let root = fake_v2_root("nomem", "hugetlb\n");
        let e = Hierarchy::v2_at(&root, &["memory"]).unwrap_err();
        assert!(e.contains("no memory controller (it has: hugetlb)"), "{e}");
        let _ = std::fs::remove_dir_all(&root);
    }
}
