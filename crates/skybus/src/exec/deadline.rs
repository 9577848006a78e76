//! SCHED_DEADLINE for a task thread: a reservation (runtime = the task's WCET budget, deadline,
//! period) that the kernel's constant-bandwidth server enforces. A thread that spends its
//! runtime is throttled until its next period, so it cannot take another task's time; with
//! `SCHED_FLAG_DL_OVERRUN` the kernel also sends SIGXCPU, which is counted here as the task's
//! `budget_overruns`.
//!
//! A step still running at a SIGXCPU [`RUNAWAY_DEADLINES`] deadlines after it began — by the
//! time it had, less what the platform monitor saw its core stalled meanwhile — or that runs
//! through [`RUNAWAY_BUDGETS`] budgets without returning, is a runaway: the handler ends the
//! process with [`EXIT_RUNAWAY`] (async-signal-safe `_exit`), and the launcher restarts it from
//! its checkpoints. A SIGXCPU means the step spent its budget by the kernel's account, which a
//! host stall cannot make; taking the stalls out of its elapsed time, and asking for ten
//! deadlines, keeps a healthy step that overran once and was pushed past its deadline from
//! counting as one (with one deadline and the wall clock, a stall ended the longitudinal plant
//! in one run, and a fault-free run lost its gyro filter). Under `fifo` the launcher's health
//! monitor finds a runaway instead (`launch/health.rs`).
//! The kernel charges an overrun at its next scheduling event (another task's wake-up, or the
//! tick) and throttles the runaway for about (charge / budget) periods, and the signal is taken
//! only when the thread runs again: alone, this handler found a runaway 5–85 ms after its
//! release. The launcher's health monitor finds it sooner, by the CPU time the thread ran
//! through (it pokes the thread so that the kernel charges it at once, `exec::poke`), or by
//! the kernel's debt (`dl.runtime`) at ten deadlines (`launch/health.rs`); the handler is the
//! fallback when it cannot.
//! The kernel charges runtime at the scheduler tick unless `HRTICK_DL` is set, so a runaway
//! gets up to one tick (1–4 ms) beyond its runtime at once, repaid by a longer throttle (the
//! platform monitor's reservation on a partitioned core makes the kernel charge sooner when
//! it preempts the runaway, which it does not always). `skybus doctor` says whether this
//! kernel has `HRTICK_DL`.

use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};

/// The exit status of a service whose task ran away (a step through [`RUNAWAY_BUDGETS`]
/// budgets without returning).
pub const EXIT_RUNAWAY: i32 = 86;

/// Budgets a single step may run through before it is taken for a runaway.
pub const RUNAWAY_BUDGETS: u32 = 3;

/// Deadlines of its own time (the core's stalls taken out) past which a step still running
/// at a SIGXCPU is taken for a runaway. Not one: a healthy step that overran its budget once
/// (a peer's restart makes a writer map a new connection; this VM's noise) and that a stall
/// or the kernel's throttling pushed past its deadline is a deadline miss, not a runaway;
/// with one, a fault-free run under `deadline` lost its gyro filter to it.
pub const RUNAWAY_DEADLINES: u64 = 10;

thread_local! {
    /// SIGXCPUs since this thread's current step began.
    static STEP_OVERRUNS: Cell<u32> = const { Cell::new(0) };
    /// CLOCK_MONOTONIC when the current step began, ns; 0 between steps.
    static STEP_STARTED_NS: Cell<u64> = const { Cell::new(0) };
    /// The reservation's deadline, ns, and the core it runs on.
    static DEADLINE_NS: Cell<u64> = const { Cell::new(0) };
    static CORE: Cell<usize> = const { Cell::new(0) };
    /// SIGXCPUs over the thread's life.
    static OVERRUNS: Cell<u64> = const { Cell::new(0) };
    /// The thread is a deadline task thread (other threads block SIGXCPU).
    static RESERVED: Cell<bool> = const { Cell::new(false) };
    /// The task's live slot, for `top` and the launcher's health monitor.
    static SLOT: Cell<Option<&'static AtomicU64>> = const { Cell::new(None) };
}

/// Whether a runaway ends its process (the health table's `budget_overrun` action is not
/// `log`); else the kernel's throttling alone holds it to its budget.
static RUNAWAY_EXIT: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

/// Sets whether a runaway ends its process (exit [`EXIT_RUNAWAY`] after [`RUNAWAY_BUDGETS`]
/// budgets in one step: the health table's `budget_overrun` action is not `log`), or is left
/// to the kernel's throttling alone.
pub fn set_runaway_exit(exit: bool) {
    RUNAWAY_EXIT.store(exit, Ordering::Relaxed);
}

/// The `sched_attr` of SCHED_OTHER at nice 0: what a runaway's thread, and a condemned
/// process's threads, are moved to before they exit.
const NORMAL: libc::sched_attr = libc::sched_attr {
    size: core::mem::size_of::<libc::sched_attr>() as u32,
    sched_policy: libc::SCHED_OTHER as u32,
    sched_flags: 0,
    sched_nice: 0,
    sched_priority: 0,
    sched_runtime: 0,
    sched_deadline: 0,
    sched_period: 0,
};

/// SIGXCPUs that reached a thread without a reservation (the kernel sends the signal to the
/// process; it is meant for the overrunning thread, which is the one running).
pub static UNATTRIBUTED_OVERRUNS: AtomicU64 = AtomicU64::new(0);

extern "C" fn on_sigxcpu(_: libc::c_int) {
    // Only thread-locals of plain cells and atomics: nothing here allocates or locks.
    if !RESERVED.with(|r| r.get()) {
        UNATTRIBUTED_OVERRUNS.fetch_add(1, Ordering::Relaxed);
        return;
    }
    OVERRUNS.with(|c| c.set(c.get() + 1));
    if let Some(slot) = SLOT.with(|s| s.get()) {
        slot.fetch_add(1, Ordering::Relaxed);
    }
    let n = STEP_OVERRUNS.with(|c| {
        c.set(c.get() + 1);
        c.get()
    });
    let started = STEP_STARTED_NS.with(|c| c.get());
    if started != 0
        && (n >= RUNAWAY_BUDGETS || past_its_deadline(started))
        && RUNAWAY_EXIT.load(Ordering::Relaxed)
    {
        // The process's teardown runs on this thread: still a reservation, it would be
        // throttled to its budget per period (measured: exit took 68 ms for the 1 kHz filter's
        // 50 µs budget, 3 ms of work). Leave the reservation first. A raw syscall, and _exit,
        // are async-signal-safe; the launcher restarts the service.
        unsafe {
            libc::syscall(libc::SYS_sched_setattr, 0, &NORMAL as *const _, 0u32);
            libc::_exit(EXIT_RUNAWAY)
        };
    }
}

/// Whether the step that began at `started` is [`RUNAWAY_DEADLINES`] deadlines old by the time
/// it had: the time since it began, less what the platform monitor saw its core stalled
/// meanwhile (the live stall log on the launcher's page). A step a host stall pushed past its
/// deadline is not a runaway for that. Atomic loads and `clock_gettime` only:
/// async-signal-safe.
fn past_its_deadline(started: u64) -> bool {
    let now = crate::time::monotonic_ns();
    let stalled = crate::status::core_stalled_within(
        CORE.with(|c| c.get()),
        (started, now),
        super::monitor::PERIOD_NS,
        &[],
    );
    now.saturating_sub(started).saturating_sub(stalled)
        >= RUNAWAY_DEADLINES * DEADLINE_NS.with(|c| c.get())
}

/// Installs the SIGXCPU handler for the process and blocks SIGXCPU on the calling thread, so
/// that every thread spawned from it blocks it too and only deadline task threads (which
/// unblock it in [`reserve`]) receive it. Call first in a service's `main`, before any thread.
pub fn prepare_process() {
    super::rt::set_signal_handler(libc::SIGXCPU, on_sigxcpu);
    // SAFETY: sigset operations on a local set.
    unsafe {
        let mut set: libc::sigset_t = core::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGXCPU);
        libc::pthread_sigmask(libc::SIG_BLOCK, &set, core::ptr::null_mut());
    }
}

/// Makes the calling thread a SCHED_DEADLINE reservation of `runtime_ns` per `deadline_ns`
/// (a task's period is at least its deadline; see the comment on the kernel's period), with
/// `SCHED_FLAG_RESET_ON_FORK | SCHED_FLAG_DL_OVERRUN | SCHED_FLAG_RECLAIM`, and unblocks
/// SIGXCPU on it.
///
/// `SCHED_FLAG_RECLAIM` (GRUB, `Documentation/scheduler/sched-deadline.rst` §3.2): a
/// reservation past its runtime may go on in the bandwidth its core's reservations leave
/// unused, up to the kernel's limit for deadline tasks, before it is throttled; every other
/// reservation keeps its runtime per deadline, so what `check` admits still holds. Without it
/// a step that needed a little more than its budget once was throttled to its next period and
/// missed: the autopilot (200 µs) connecting to a restarted filter's new publisher missed 1–3
/// releases in about one run of four; with it, none in ten. The thread must already be confined to
/// one core's exclusive cpuset: the kernel refuses a reservation whose affinity is narrower
/// than its root domain (`Documentation/scheduler/sched-deadline.rst` §5).
pub fn reserve(
    runtime_ns: u64,
    deadline_ns: u64,
    core: usize,
    slot: Option<&'static AtomicU64>,
) -> Result<(), std::io::Error> {
    let flags =
        libc::SCHED_FLAG_RESET_ON_FORK | libc::SCHED_FLAG_DL_OVERRUN | libc::SCHED_FLAG_RECLAIM;
    let attr = reservation(runtime_ns, deadline_ns, flags as u64);
    // SAFETY: a valid sched_attr for the calling thread (pid 0).
    let r = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const _, 0u32) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    RESERVED.with(|c| c.set(true));
    SLOT.with(|c| c.set(slot));
    DEADLINE_NS.with(|c| c.set(deadline_ns));
    CORE.with(|c| c.set(core));
    // SAFETY: sigset operations on a local set, for the calling thread.
    unsafe {
        let mut set: libc::sigset_t = core::mem::zeroed();
        libc::sigemptyset(&mut set);
        libc::sigaddset(&mut set, libc::SIGXCPU);
        libc::pthread_sigmask(libc::SIG_UNBLOCK, &set, core::ptr::null_mut());
    }
    Ok(())
}

/// Whether this process may make reservations: a 100 µs / 10 ms one, tried on a short-lived
/// thread (which leaves it at once). Without `SCHED_FLAG_DL_OVERRUN`: the launcher has no
/// SIGXCPU handler, and the signal's default action would end it. The thread first asks for
/// every online CPU, since the kernel refuses a reservation whose CPUs do not span its root
/// domain (a launcher started under a narrower `taskset` would otherwise be told it lacks a
/// privilege).
pub fn probe() -> Result<(), std::io::Error> {
    std::thread::spawn(|| {
        super::rt::unpin();
        let r = reserve_untold(100_000, 10_000_000);
        super::rt::set_normal();
        r
    })
    .join()
    .unwrap_or_else(|_| Err(std::io::Error::other("probe thread failed")))
}

/// The `sched_attr` of a reservation of `runtime_ns` per `deadline_ns`, with `flags`.
fn reservation(runtime_ns: u64, deadline_ns: u64, flags: u64) -> libc::sched_attr {
    libc::sched_attr {
        size: core::mem::size_of::<libc::sched_attr>() as u32,
        sched_policy: libc::SCHED_DEADLINE as u32,
        sched_flags: flags,
        sched_nice: 0,
        sched_priority: 0,
        // The kernel's granularity: at least 1024 ns.
        sched_runtime: runtime_ns.max(1024),
        sched_deadline: deadline_ns,
        // The kernel's period is the deadline: a sporadic reservation of `runtime` per
        // deadline. With a kernel period of the task's own (longer) period, the kernel's
        // constrained-deadline rule throttles a wake-up that falls between its deadline and its
        // own next period, which its own phase (set by the first wake-up) does not keep aligned
        // with the timeline's releases (measured: a 10 ms deadline, 100 ms period task woke
        // 50 ms late at every release). The task sleeps between its releases, every period.
        sched_period: deadline_ns,
    }
}

/// Makes the calling thread a reservation of `runtime_ns` per `period_ns` that is throttled
/// at its runtime but not told (no SIGXCPU): the platform monitor's thread under the deadline
/// policy, already in its core's partition. Its wake-ups preempt a runaway reservation on the
/// core (its deadline is the nearer) and so make the kernel charge the runaway's CPU time there
/// and then, not at the next tick.
pub fn reserve_untold(runtime_ns: u64, period_ns: u64) -> Result<(), std::io::Error> {
    let attr = reservation(runtime_ns, period_ns, libc::SCHED_FLAG_RESET_ON_FORK as u64);
    // SAFETY: a valid sched_attr for the calling thread (pid 0).
    let r = unsafe { libc::syscall(libc::SYS_sched_setattr, 0, &attr as *const _, 0u32) };
    if r != 0 {
        return Err(std::io::Error::last_os_error());
    }
    Ok(())
}

/// A new step begins at `started_ns` (CLOCK_MONOTONIC): its budget count starts again.
/// Thread-local stores, no syscall.
#[inline]
pub fn step_begins(started_ns: u64) {
    STEP_OVERRUNS.with(|c| c.set(0));
    STEP_STARTED_NS.with(|c| c.set(started_ns));
}

/// The step returned: a SIGXCPU before the next one (the kernel charges at the tick, after the
/// step) finds no step running long.
#[inline]
pub fn step_ends() {
    STEP_STARTED_NS.with(|c| c.set(0));
}

/// Budget overruns the kernel reported on the calling thread so far.
#[inline]
pub fn overruns() -> u64 {
    OVERRUNS.with(|c| c.get())
}

/// Back from a reservation: SIGXCPU blocked again (the thread's teardown is no task's step).
pub fn release() {
    RESERVED.with(|c| c.set(false));
    SLOT.with(|c| c.set(None));
    STEP_STARTED_NS.with(|c| c.set(0));
}

/// Takes every thread of process `pid` out of its real-time class (SCHED_OTHER), before the
/// launcher kills it: a reservation the kernel is throttling would otherwise run its share of
/// the process's exit only at its budget per period (measured: a runaway filter killed by the
/// health monitor took 148 ms to exit). Best effort: a thread that is gone is skipped.
pub fn leave_realtime(pid: u32) {
    let Ok(tasks) = std::fs::read_dir(format!("/proc/{pid}/task")) else {
        return;
    };
    for tid in tasks
        .flatten()
        .filter_map(|e| e.file_name().to_str()?.parse::<i64>().ok())
    {
        // SAFETY: a valid sched_attr for thread `tid`.
        unsafe { libc::syscall(libc::SYS_sched_setattr, tid, &NORMAL as *const _, 0u32) };
    }
}

/// Whether this kernel has `HRTICK_DL` on (runtime charged at a high-resolution timer, not
/// only at the tick): `None` when `/sys/kernel/debug/sched/features` cannot be read.
pub fn hrtick_dl() -> Option<bool> {
    let f = std::fs::read_to_string("/sys/kernel/debug/sched/features")
        .or_else(|_| std::fs::read_to_string("/sys/kernel/debug/sched_features"))
        .ok()?;
    Some(f.split_whitespace().any(|w| w == "HRTICK_DL"))
}
