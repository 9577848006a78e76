//! The real-time knobs of a task thread: SCHED_FIFO priority, core affinity, locked memory and a
//! pre-faulted stack. Each says whether it worked; without privilege the executor runs anyway.

use std::sync::atomic::{AtomicBool, Ordering};

/// What a thread actually got.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct RtStatus {
    /// The thread runs at SCHED_FIFO.
    pub fifo: bool,
    /// The thread is pinned to its core.
    pub pinned: bool,
    /// The process has locked its memory.
    pub memory_locked: bool,
    /// The thread runs as a SCHED_DEADLINE reservation (the deadline policy).
    #[serde(default)]
    pub deadline: bool,
}

impl RtStatus {
    /// All three: SCHED_FIFO (or a deadline reservation), pinned and memory locked.
    pub fn realtime(&self) -> bool {
        (self.fifo || self.deadline) && self.pinned && self.memory_locked
    }
}

/// How much of a process's memory is locked against paging.
#[derive(
    Debug,
    Clone,
    Copy,
    Default,
    PartialEq,
    Eq,
    PartialOrd,
    Ord,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum MemoryLock {
    /// Nothing: the limit is too small, or locking is off.
    #[default]
    None,
    /// Everything mapped once the tasks were built (stacks, ports, peers' segments); later
    /// mappings are not locked. What a finite `RLIMIT_MEMLOCK` allows.
    Current,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`: every page, now and later.
    All,
}

/// `RLIMIT_MEMLOCK` (soft) in bytes; `None` = unlimited.
pub fn memlock_limit() -> Option<u64> {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: valid out-pointer.
    if unsafe { libc::getrlimit(libc::RLIMIT_MEMLOCK, &mut r) } != 0
        || r.rlim_cur == libc::RLIM_INFINITY
    {
        None
    } else {
        Some(r.rlim_cur as u64)
    }
}

/// Does the calling process hold capability `bit` in its effective set (`/proc/self/status`)?
pub fn has_capability(bit: u32) -> bool {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        })
        .is_some_and(|caps| caps & (1u64 << bit) != 0)
}

/// `CAP_IPC_LOCK`: locking ignores `RLIMIT_MEMLOCK`.
const CAP_IPC_LOCK: u32 = 14;

/// May this process lock all of its memory, now and in future? Only then is `MCL_FUTURE` safe:
/// under a finite limit it makes every later mapping (a thread stack, a peer's segment) that
/// would cross the limit fail with EAGAIN.
pub fn can_lock_all() -> bool {
    memlock_limit().is_none() || has_capability(CAP_IPC_LOCK)
}

/// `mlockall(MCL_CURRENT | MCL_FUTURE)`: no page fault on a hot path after start-up. Call only
/// when [`can_lock_all`].
pub fn lock_all() -> Result<MemoryLock, std::io::Error> {
    // SAFETY: plain syscall.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        Ok(MemoryLock::All)
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// `mlockall(MCL_CURRENT)` once everything is mapped: locks what exists if it fits the limit,
/// and leaves nothing half-locked when it does not.
pub fn lock_current() -> Result<MemoryLock, std::io::Error> {
    // SAFETY: plain syscalls.
    if unsafe { libc::mlockall(libc::MCL_CURRENT) } == 0 {
        Ok(MemoryLock::Current)
    } else {
        let e = std::io::Error::last_os_error();
        unsafe { libc::munlockall() };
        Err(e)
    }
}

/// What this process may do, probed once (the launcher prints it before a run).
#[derive(Debug, Clone, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Privileges {
    /// SCHED_FIFO at the deployment's highest priority worked on a probe thread.
    pub sched_fifo: bool,
    /// Pinning a probe thread to a deployment core worked.
    pub affinity: bool,
    /// `RLIMIT_MEMLOCK` in bytes, `None` = unlimited.
    pub memlock_limit_bytes: Option<u64>,
    /// `CAP_IPC_LOCK` (locking ignores the limit).
    pub cap_ipc_lock: bool,
    /// Why something is missing, one line each.
    pub notes: Vec<String>,
    /// What the kernel was to enforce beyond SCHED_FIFO, and whether it could.
    #[serde(flatten)]
    pub enforced: Enforced,
}

/// What a run asked the kernel to enforce beyond SCHED_FIFO and got: `None` where it asked
/// nothing, `false` where the run went on without it (`launch::enforcement`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Enforced {
    /// SCHED_DEADLINE reservations (`false`: the deadline policy's tasks ran as under `fifo`).
    #[serde(default)]
    pub deadline: Option<bool>,
    /// The per-core cpusets that pin the reservations.
    #[serde(default)]
    pub cpusets: Option<bool>,
    /// The cgroups of the services' memory and pids limits (`false`: they ran without them).
    #[serde(default)]
    pub memory_limits: Option<bool>,
}

impl Enforced {
    /// Whether everything asked for was had.
    pub fn complete(&self) -> bool {
        [self.deadline, self.cpusets, self.memory_limits]
            .iter()
            .all(|x| x.unwrap_or(true))
    }

    /// Whether the deadline policy can be flown: reservations, and the cpusets that pin them.
    pub fn reservations(&self) -> bool {
        self.deadline == Some(true) && self.cpusets == Some(true)
    }
}

impl Privileges {
    /// Probes SCHED_FIFO at `priority` and affinity to `core` on a short-lived thread.
    pub fn probe(priority: i32, core: usize) -> Self {
        let (fifo, pinned) = std::thread::spawn(move || (set_fifo(priority), pin_to_core(core)))
            .join()
            .unwrap_or((Err(std::io::Error::other("probe thread failed")), false));
        let mut notes = Vec::new();
        if let Err(e) = &fifo {
            notes.push(format!(
                "no SCHED_FIFO ({e}): needs root, CAP_SYS_NICE or RLIMIT_RTPRIO >= {priority}"
            ));
        }
        if !pinned {
            notes.push(format!("cannot pin threads to CPU {core}"));
        }
        let limit = memlock_limit();
        let cap = has_capability(CAP_IPC_LOCK);
        if let (Some(l), false) = (limit, cap) {
            notes.push(format!(
                "RLIMIT_MEMLOCK is {} KiB and no CAP_IPC_LOCK: services lock their memory once built if it fits, else not at all",
                l / 1024
            ));
        }
        Self {
            sched_fifo: fifo.is_ok(),
            affinity: pinned,
            memlock_limit_bytes: limit,
            cap_ipc_lock: cap,
            notes,
            ..Self::default()
        }
    }
}

/// Installs `handler` for `signal` in the whole process, `SA_RESTART`, blocking nothing else
/// while it runs. The handler must be async-signal-safe (atomics, thread-local cells, raw
/// syscalls).
pub fn set_signal_handler(signal: libc::c_int, handler: extern "C" fn(libc::c_int)) {
    // SAFETY: a zeroed sigaction with a plain handler and an empty mask.
    unsafe {
        let mut sa: libc::sigaction = core::mem::zeroed();
        sa.sa_sigaction = handler as *const () as usize;
        sa.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(signal, &sa, core::ptr::null_mut());
    }
}

/// SCHED_FIFO at `priority` for the calling thread.
pub fn set_fifo(priority: i32) -> Result<(), std::io::Error> {
    let param = libc::sched_param {
        sched_priority: priority,
    };
    // SAFETY: valid param; 0 = calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

/// Back to SCHED_OTHER: a task thread's teardown (dropping its iceoryx2 ports unmaps segments and
/// removes files, about a millisecond) must not run at real-time priority over a peer's release.
pub fn set_normal() {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: plain syscall on the calling thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) };
}

/// SCHED_OTHER at nice 10 for the calling thread (a background task).
pub fn set_background() {
    set_normal();
    // SAFETY: plain syscalls on the calling thread (gettid names it for setpriority).
    unsafe {
        let tid = libc::syscall(libc::SYS_gettid) as libc::id_t;
        libc::setpriority(libc::PRIO_PROCESS, tid, 10);
    }
}

/// Lets the calling thread run on every CPU of the process's mask again (a helper thread of a
/// task, e.g. a network I/O thread, must not stay on the task's real-time core).
pub fn unpin() {
    // SAFETY: sysconf has no preconditions.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) }.max(1) as usize;
    set_thread_affinity(0, &cpu_set(0..n));
}

/// A CPU set of `cpus` (those past the set's size are left out).
pub fn cpu_set(cpus: impl IntoIterator<Item = usize>) -> libc::cpu_set_t {
    // SAFETY: a zeroed cpu_set_t is the empty set; CPU_SET is given indices within it.
    unsafe {
        let mut set: libc::cpu_set_t = core::mem::zeroed();
        for c in cpus.into_iter().filter(|&c| c < libc::CPU_SETSIZE as usize) {
            libc::CPU_SET(c, &mut set);
        }
        set
    }
}

/// The CPUs thread `tid` may run on (0: the calling thread).
pub fn thread_affinity(tid: libc::pid_t) -> Option<libc::cpu_set_t> {
    let mut set = cpu_set([]);
    // SAFETY: the kernel fills a cpu_set_t of the size given.
    let r =
        unsafe { libc::sched_getaffinity(tid, core::mem::size_of::<libc::cpu_set_t>(), &mut set) };
    (r == 0).then_some(set)
}

/// Lets thread `tid` (0: the calling thread) run on `set` only; whether the kernel agreed. One
/// system call, so it may be called between fork and exec.
pub fn set_thread_affinity(tid: libc::pid_t, set: &libc::cpu_set_t) -> bool {
    // SAFETY: a valid cpu_set_t of the size given.
    unsafe { libc::sched_setaffinity(tid, core::mem::size_of::<libc::cpu_set_t>(), set) == 0 }
}

/// Pins the calling thread to CPU `core`.
pub fn pin_to_core(core: usize) -> bool {
    core_affinity::set_for_current(core_affinity::CoreId { id: core })
}

/// Touches `bytes` of stack so the release loop never takes a stack page fault.
#[inline(never)]
pub fn prefault_stack(bytes: usize) {
    const CHUNK: usize = 16 * 1024;
    fn touch(remaining: usize) {
        let mut buf = [0u8; CHUNK];
        // SAFETY: writing our own local buffer; volatile so it is not optimised away.
        unsafe { core::ptr::write_volatile(buf.as_mut_ptr(), 1) };
        if remaining > CHUNK {
            touch(remaining - CHUNK);
        }
        core::hint::black_box(&buf);
    }
    touch(bytes);
}

/// Busy threads at SCHED_IDLE, one per core, until dropped: see `ExecSettings::keep_awake`.
pub struct KeepAwake {
    stop: std::sync::Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl KeepAwake {
    /// Starts one busy SCHED_IDLE thread pinned to each of `cores`.
    pub fn start(cores: &[usize]) -> Self {
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let threads = cores
            .iter()
            .map(|&core| {
                let stop = stop.clone();
                std::thread::Builder::new()
                    .name(format!("keep-awake-{core}"))
                    .spawn(move || {
                        pin_to_core(core);
                        let param = libc::sched_param { sched_priority: 0 };
                        // SAFETY: plain syscall on the calling thread.
                        unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) };
                        while !stop.load(Ordering::Relaxed) {
                            for _ in 0..1000 {
                                core::hint::spin_loop();
                            }
                        }
                    })
                    .expect("spawn keep-awake thread")
            })
            .collect();
        Self { stop, threads }
    }
}

impl Drop for KeepAwake {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}
