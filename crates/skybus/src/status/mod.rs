//! Live status pages: what `skybus top` and the launcher's health checks read while a deployment
//! flies, without a subscriber on any real-time path.
//!
//! Every service process maps one page (`/dev/shm/<domain prefix>status.<service>.<incarnation>`)
//! and its task threads and ports mirror their counters into it with relaxed atomic stores after
//! each release, send or read: no allocation, no lock, no syscall. The launcher maps one more
//! (`…status`) with the run's timeline and the platform monitor's stalls per core. The pages
//! carry the domain's prefix, so the domain's cleanup removes them with its shared memory; a
//! killed incarnation's page survives until then, counters and all.

mod page;

pub use page::*;

use std::cell::Cell;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::OnceLock;

/// A shared mapping of one page of type `T` (all atomics, valid when zeroed).
pub struct Mapped<T: 'static> {
    ptr: *mut T,
}

// SAFETY: T is made of atomics only; the mapping lives as long as the value.
unsafe impl<T> Send for Mapped<T> {}
unsafe impl<T> Sync for Mapped<T> {}

impl<T> Mapped<T> {
    /// Creates the file (owner-only, must not exist) and maps it read-write, zeroed.
    pub fn create(path: &Path) -> std::io::Result<Self> {
        use std::os::unix::fs::OpenOptionsExt;
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(path)?;
        f.set_len(std::mem::size_of::<T>() as u64)?;
        Self::map(&f, true)
    }

    /// Maps an existing page read-only.
    pub fn open(path: &Path) -> std::io::Result<Self> {
        Self::open_with(path, false)
    }

    /// Maps an existing page read-write (a page another process created for us).
    pub fn open_rw(path: &Path) -> std::io::Result<Self> {
        Self::open_with(path, true)
    }

    fn open_with(path: &Path, write: bool) -> std::io::Result<Self> {
        let f = std::fs::OpenOptions::new()
            .read(true)
            .write(write)
            .open(path)?;
        if f.metadata()?.len() < std::mem::size_of::<T>() as u64 {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                format!("{}: shorter than a status page", path.display()),
            ));
        }
        Self::map(&f, write)
    }

    fn map(f: &std::fs::File, write: bool) -> std::io::Result<Self> {
        use std::os::fd::AsRawFd;
        let prot = if write {
            libc::PROT_READ | libc::PROT_WRITE
        } else {
            libc::PROT_READ
        };
        // SAFETY: a fresh shared mapping of the whole file; checked for failure.
        let p = unsafe {
            libc::mmap(
                std::ptr::null_mut(),
                std::mem::size_of::<T>(),
                prot,
                libc::MAP_SHARED,
                f.as_raw_fd(),
                0,
            )
        };
        if p == libc::MAP_FAILED {
            return Err(std::io::Error::last_os_error());
        }
        Ok(Self { ptr: p.cast() })
    }

    /// The mapped page.
    pub fn get(&self) -> &T {
        // SAFETY: mapped for the lifetime of self, size_of::<T>() bytes, page-aligned; T is
        // atomics only, so any bytes (zero included) are a valid T, and shared access is sound.
        unsafe { &*self.ptr }
    }
}

impl<T> Drop for Mapped<T> {
    fn drop(&mut self) {
        // SAFETY: unmaps exactly what map() mapped.
        unsafe { libc::munmap(self.ptr.cast(), std::mem::size_of::<T>()) };
    }
}

/// Where a domain's pages live: tmpfs (no writeback, so a store never faults on a clean page).
fn dir() -> PathBuf {
    let shm = PathBuf::from("/dev/shm");
    if shm.is_dir() {
        shm
    } else {
        std::env::temp_dir()
    }
}

/// The launcher's page of the domain with `prefix`.
pub fn launcher_path(prefix: &str) -> PathBuf {
    dir().join(format!("{prefix}status"))
}

/// The page of one incarnation of a service.
pub fn service_path(prefix: &str, service: &str, incarnation: u32) -> PathBuf {
    dir().join(format!("{prefix}status.{service}.{incarnation}"))
}

/// The checkpoint page of a task (see [`CheckpointPage`]).
pub fn checkpoint_path(prefix: &str, service: &str, task: &str) -> PathBuf {
    dir().join(format!("{prefix}ckpt.{service}.{task}"))
}

/// Creates an empty checkpoint page for every (service, task): the launcher owns them, so they
/// outlive any incarnation of the task.
pub fn create_checkpoints(prefix: &str, tasks: &[(String, String)]) -> std::io::Result<()> {
    for (service, task) in tasks {
        let m = Mapped::<CheckpointPage>::create(&checkpoint_path(prefix, service, task))?;
        m.get().magic.store(MAGIC, Ordering::Release);
    }
    Ok(())
}

/// Every service page of the domain: (service, incarnation, path).
pub fn service_pages(prefix: &str) -> Vec<(String, u32, PathBuf)> {
    let head = format!("{prefix}status.");
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir()) {
        for e in rd.flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            let Some(rest) = name.strip_prefix(&head) else {
                continue;
            };
            if let Some((svc, inc)) = rest.rsplit_once('.') {
                if let Ok(inc) = inc.parse() {
                    out.push((svc.to_string(), inc, e.path()));
                }
            }
        }
    }
    out.sort();
    out
}

static SERVICE: OnceLock<Mapped<ServicePage>> = OnceLock::new();
/// (domain prefix, service name) of this service process, for its tasks' checkpoint pages.
static IDENTITY: OnceLock<(String, String)> = OnceLock::new();
static LAUNCHER: OnceLock<Mapped<LauncherPage>> = OnceLock::new();

thread_local! {
    /// The task slot of the calling task thread: ports created on it count for that task.
    static CURRENT_TASK: Cell<u64> = const { Cell::new(u64::MAX) };
}

/// Creates this service process's page and, when it exists, maps the launcher's read-only.
/// Without a page (tools, tests) every mirror below is a no-op.
pub fn install_service(prefix: &str, service: &str, incarnation: u32) -> std::io::Result<()> {
    let path = service_path(prefix, service, incarnation);
    // A restart after a launcher crash may find its own old page: start fresh.
    let _ = std::fs::remove_file(&path);
    let m = Mapped::<ServicePage>::create(&path)?;
    let p = m.get();
    p.pid.store(std::process::id() as u64, Ordering::Relaxed);
    p.incarnation.store(incarnation as u64, Ordering::Relaxed);
    p.name.set(service);
    p.magic.store(MAGIC, Ordering::Release);
    let _ = SERVICE.set(m);
    let _ = IDENTITY.set((prefix.to_string(), service.to_string()));
    if let Ok(l) = Mapped::<LauncherPage>::open(&launcher_path(prefix)) {
        let _ = LAUNCHER.set(l);
    }
    Ok(())
}

/// The checkpoint page the launcher made for `task` of this service, if any (mapped once, for
/// the life of the process).
pub fn checkpoint_page(task: &str) -> Option<&'static CheckpointPage> {
    let (prefix, service) = IDENTITY.get()?;
    let m = Mapped::<CheckpointPage>::open_rw(&checkpoint_path(prefix, service, task)).ok()?;
    let page: &'static Mapped<CheckpointPage> = Box::leak(Box::new(m));
    (page.get().magic.load(Ordering::Acquire) == MAGIC).then(|| page.get())
}

/// The checkpoint page of `task` of another service of this run (a sibling lane), read-only.
pub fn sibling_checkpoint(service: &str, task: &str) -> Option<&'static CheckpointPage> {
    let (prefix, _) = IDENTITY.get()?;
    let m = Mapped::<CheckpointPage>::open(&checkpoint_path(prefix, service, task)).ok()?;
    let page: &'static Mapped<CheckpointPage> = Box::leak(Box::new(m));
    Some(page.get())
}

/// Says in the page that the process's memory is locked.
pub fn set_memory_locked(yes: bool) {
    if let Some(m) = SERVICE.get() {
        m.get().memory_locked.store(yes as u64, Ordering::Relaxed);
    }
}

/// Sets this service's state (`STATE_*`).
pub fn set_service_state(state: u64) {
    if let Some(m) = SERVICE.get() {
        m.get().state.store(state, Ordering::Release);
    }
}

/// What a task slot is told about its task when claimed.
pub struct TaskIdentity<'a> {
    /// The task's name.
    pub name: &'a str,
    /// Its period.
    pub period_ns: u64,
    /// Its relative deadline.
    pub deadline_ns: u64,
    /// The core it runs on.
    pub core: usize,
    /// Its SCHED_FIFO priority (stored as 0 when negative).
    pub priority: i32,
    /// Its WCET budget.
    pub budget_ns: u64,
}

/// Claims the calling thread's task slot; ports created on this thread afterwards count for it.
pub fn claim_task(id: &TaskIdentity) -> Option<&'static TaskSlot> {
    let page = SERVICE.get()?.get();
    let i = page.claimed_tasks.fetch_add(1, Ordering::Relaxed) as usize;
    let slot = page.tasks.get(i)?;
    slot.name.set(id.name);
    slot.period_ns.store(id.period_ns, Ordering::Relaxed);
    slot.deadline_ns.store(id.deadline_ns, Ordering::Relaxed);
    slot.core.store(id.core as u64, Ordering::Relaxed);
    slot.priority
        .store(id.priority.max(0) as u64, Ordering::Relaxed);
    slot.budget_ns.store(id.budget_ns, Ordering::Relaxed);
    // SAFETY: gettid has no preconditions; the calling thread is the task's.
    slot.tid
        .store(unsafe { libc::gettid() } as u64, Ordering::Relaxed);
    slot.ready.store(1, Ordering::Release);
    CURRENT_TASK.with(|c| c.set(i as u64));
    Some(slot)
}

/// Claims a port slot for `topic` on the calling thread's task.
pub fn claim_port(topic: &str, output: bool) -> Option<&'static PortSlot> {
    let page = SERVICE.get()?.get();
    let i = page.claimed_ports.fetch_add(1, Ordering::Relaxed) as usize;
    let slot = page.ports.get(i)?;
    slot.topic.set(topic);
    slot.task
        .store(CURRENT_TASK.with(Cell::get), Ordering::Relaxed);
    slot.output.store(output as u64, Ordering::Relaxed);
    slot.ready.store(1, Ordering::Release);
    Some(slot)
}

/// At most how long `core` was stalled within [from, to] (CLOCK_MONOTONIC ns), from the last
/// [`page::RECENT_STALLS`] stalls the platform monitor recorded live. Read only on a missed
/// release: a few relaxed loads, no lock. A stall overwritten while being read can make this an
/// underestimate, never more than the release's own length.
/// On a core with SCHED_DEADLINE reservations, `(runtime, deadline)` ns each, only what of each
/// stall they cannot have run in counts ([`beyond_reservations`]).
#[inline]
pub fn core_stalled_within(
    core: usize,
    (from, to): (u64, u64),
    lead_ns: u64,
    reservations: &[(u64, u64)],
) -> u64 {
    LAUNCHER.get().map_or(0, |l| {
        stalled_within(l.get(), core, (from, to), lead_ns, reservations)
    })
}

/// Where a stall seen over [start, end] (counted from `lead_ns` before its start) begins once
/// the SCHED_DEADLINE reservations of its core, `(runtime, deadline)` ns each, are taken to
/// have run first and in full: each can take at most `(⌊len / D⌋ + 2) · C` of a window of
/// length `len`, the carried-in period included. `None` when they can have taken all of it.
/// Every reservation preempts the SCHED_FIFO platform monitor, so that is what is left that
/// only the platform can explain. The one rule for the report and the live count.
pub fn beyond_reservations(
    start: u64,
    end: u64,
    lead_ns: u64,
    reservations: &[(u64, u64)],
) -> Option<u64> {
    let len = end - start + lead_ns;
    let taken: u64 = reservations
        .iter()
        .map(|&(c, d)| (len / d.max(1) + 2) * c)
        .sum();
    (taken < len).then_some(start + taken)
}

/// [`core_stalled_within`], on the launcher page `page`.
fn stalled_within(
    page: &LauncherPage,
    core: usize,
    (from, to): (u64, u64),
    lead_ns: u64,
    reservations: &[(u64, u64)],
) -> u64 {
    let Some(c) = page.core(core) else {
        return 0;
    };
    if c.last_stall_end_ns.load(Ordering::Acquire) < from {
        return 0;
    }
    let n = c.stalls.load(Ordering::Acquire);
    let first = n.saturating_sub(page::RECENT_STALLS as u64);
    stalled_time(
        (first..n).filter_map(|k| {
            let e = &c.recent[(k % page::RECENT_STALLS as u64) as usize];
            let (start, end) = (
                e.start_ns.load(Ordering::Relaxed),
                e.end_ns.load(Ordering::Relaxed),
            );
            // An entry being overwritten may read end before start: skip it.
            let start = beyond_reservations(start, end.max(start), lead_ns, reservations)?;
            Some((start, end))
        }),
        from,
        to,
        lead_ns,
    )
}

/// How much of [from, to] the stalls `[(start, end)]` (in order of start) cover, each counted
/// from `lead_ns` before its start: a stall is seen when the platform monitor wakes late, and it
/// may have begun any time after the monitor's wake before. Overlaps count once. The one rule
/// for the live classification and the report's.
pub fn stalled_time(
    stalls: impl Iterator<Item = (u64, u64)>,
    from: u64,
    to: u64,
    lead_ns: u64,
) -> u64 {
    let mut covered_until = from;
    let mut total = 0;
    for (start, end) in stalls {
        let start = start.saturating_sub(lead_ns).max(covered_until);
        let end = end.min(to);
        if end > start {
            total += end - start;
            covered_until = end;
        }
    }
    total
}

/// The launcher's side: its page, shared with the platform monitor's threads.
pub struct LauncherStatus {
    page: Mapped<LauncherPage>,
}

impl LauncherStatus {
    /// Creates the domain's launcher page for a deployment flying on `cores`.
    pub fn create(prefix: &str, deployment: &str, cores: &[usize]) -> std::io::Result<Self> {
        let page = Mapped::<LauncherPage>::create(&launcher_path(prefix))?;
        let p = page.get();
        p.pid.store(std::process::id() as u64, Ordering::Relaxed);
        p.deployment.set(deployment);
        for (slot, &c) in p.cores.iter().zip(cores) {
            slot.core.store(c as u64, Ordering::Relaxed);
        }
        p.n_cores
            .store(cores.len().min(MAX_CORES) as u64, Ordering::Release);
        p.magic.store(MAGIC, Ordering::Release);
        Ok(Self { page })
    }

    /// The launcher's page.
    pub fn page(&self) -> &LauncherPage {
        self.page.get()
    }

    /// The run is flying (state `RUN_FLYING`): its epoch (CLOCK_MONOTONIC ns) and the logical
    /// time it ends at (ns after the epoch).
    pub fn set_flying(&self, epoch_ns: u64, end_ns: u64) {
        let p = self.page();
        p.epoch_ns.store(epoch_ns, Ordering::Relaxed);
        p.end_ns.store(end_ns, Ordering::Relaxed);
        p.state.store(RUN_FLYING, Ordering::Release);
    }

    /// The run has ended (state `RUN_ENDED`).
    pub fn set_ended(&self) {
        self.page().state.store(RUN_ENDED, Ordering::Release);
    }

    /// At most how long `core` was stalled within [from, to], from the stalls recorded live
    /// (as [`core_stalled_within`] answers a service).
    pub fn stalled_within(
        &self,
        core: usize,
        (from, to): (u64, u64),
        lead_ns: u64,
        reservations: &[(u64, u64)],
    ) -> u64 {
        stalled_within(self.page(), core, (from, to), lead_ns, reservations)
    }

    /// The platform monitor saw `core` stalled over [start, end].
    pub fn record_stall(&self, core: usize, start_ns: u64, end_ns: u64) {
        if let Some(c) = self.page().core(core) {
            let n = c.stalls.load(Ordering::Relaxed);
            let e = &c.recent[(n % page::RECENT_STALLS as u64) as usize];
            e.start_ns.store(start_ns, Ordering::Relaxed);
            e.end_ns.store(end_ns, Ordering::Relaxed);
            c.stalls.store(n + 1, Ordering::Release);
            let len = end_ns - start_ns;
            if len > c.max_stall_ns.load(Ordering::Relaxed) {
                c.max_stall_ns.store(len, Ordering::Relaxed);
            }
            c.last_stall_end_ns.store(end_ns, Ordering::Release);
        }
    }
}

/// Where a user's running deployments are listed for `skybus top`, under the user's skybus
/// root (`bus::user_root`): one file per launcher, named by its pid, holding the run directory.
fn runs_dir(root: &Path) -> PathBuf {
    root.join("runs")
}

/// Lists this launcher's run directory in `<root>/runs/`; removed again on drop.
pub struct RunIndexEntry(PathBuf);

impl RunIndexEntry {
    /// Writes `run_dir` into `<root>/runs/<pid of this process>`.
    pub fn create(root: &Path, run_dir: &Path) -> std::io::Result<Self> {
        let dir = runs_dir(root);
        std::fs::create_dir_all(&dir)?;
        let path = dir.join(std::process::id().to_string());
        std::fs::write(&path, run_dir.display().to_string())?;
        Ok(Self(path))
    }
}

impl Drop for RunIndexEntry {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

/// The run directories of this user's deployments whose launcher is alive: (pid, dir).
pub fn running_deployments(root: &Path) -> Vec<(u32, PathBuf)> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(runs_dir(root)) {
        for e in rd.flatten() {
            let Ok(pid) = e.file_name().to_string_lossy().parse::<u32>() else {
                continue;
            };
            // SAFETY: signal 0 only checks that the process exists.
            if !process_alive(pid) {
                let _ = std::fs::remove_file(e.path());
                continue;
            }
            if let Ok(dir) = std::fs::read_to_string(e.path()) {
                out.push((pid, PathBuf::from(dir.trim())));
            }
        }
    }
    out.sort();
    out
}

/// Does process `pid` exist (ours or another user's)?
pub fn process_alive(pid: u32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    let r = unsafe { libc::kill(pid as i32, 0) };
    pid != 0 && (r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM))
}
