//! The health monitor's poke: a signal (SIGURG) to the thread of a task whose release is past
//! its deadline. Its handler reads the thread's own CPU clock, and that read makes the
//! scheduler account the time the thread has run until now.
//!
//! Without it, the scheduler brings a computing thread's CPU time up to date only at its own
//! events: its tick (4 ms at HZ=250), a preemption, a sleep. So what another process reads
//! (`/proc/…/schedstat`, `/proc/…/sched`) is up to a tick stale. Measured 2026-12-25 on a
//! runaway filter under the deadline policy: the same value at looks 1.2, 1.6, 2.6 and 3.7 ms
//! after its release, then 4.3 ms more at 4.7 ms.
//!
//! A SCHED_DEADLINE reservation is charged by the same accounting. Without `HRTICK_DL` it is
//! throttled only when its overrun is charged, and until then it keeps the earliest deadline of
//! its core. Poked, it is charged at the poke and throttled there if its runtime is spent. The
//! kernel's clock of a thread of another process cannot be read fresh from outside it (the
//! kernel does that only within the thread's own process). A perf task-clock counter can, but
//! opening one on a running reservation took 8 ms here, and while it is open it costs the
//! thread at every context switch.
//!
//! SIGURG is ignored by default: a poked process that installed no handler (not a skybus
//! service) loses nothing. The handler is `SA_RESTART`, and a task thread's sleeps go on
//! after `EINTR` (`time::sleep_until`), so a poke that arrives after the step has ended is
//! harmless too.

/// The signal of a poke.
pub const POKE_SIGNAL: libc::c_int = libc::SIGURG;

extern "C" fn on_poke(_: libc::c_int) {
    // clock_gettime is async-signal-safe. The read itself is the point: the kernel updates the
    // calling thread's runtime to answer it.
    crate::time::clock_ns(libc::CLOCK_THREAD_CPUTIME_ID);
}

/// Installs the poke's handler for the process (a service's `main`, before its task threads).
pub fn install() {
    super::rt::set_signal_handler(POKE_SIGNAL, on_poke);
}

/// CPU time thread `tid` of process `pid` has run, ns, as another process reads it (the first
/// field of its `schedstat`): as of the thread's last scheduling event or poke.
pub fn thread_cpu_ns(pid: u32, tid: u64) -> Option<u64> {
    std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/schedstat"))
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}

/// Pokes thread `tid` of process `pid`: its CPU time is brought up to date as soon as it next
/// runs (at once if it is running: the kernel interrupts its CPU). Whether the signal was
/// sent.
pub fn poke(pid: u32, tid: u64) -> bool {
    // SAFETY: tgkill with a process and thread id; the thread must belong to the process,
    // so a reused id of another process is never signalled.
    unsafe {
        libc::syscall(
            libc::SYS_tgkill,
            pid as libc::pid_t,
            tid as libc::pid_t,
            POKE_SIGNAL,
        ) == 0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::os::unix::thread::JoinHandleExt;
    use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
    use std::sync::{mpsc, Arc};
    use std::time::Duration;

    /// How far a spinning thread's `schedstat` lags its CPU time (its own clock, read fresh
    /// from this process; that read also brings `schedstat` up to date, so each look's lag is
    /// at most the time since the one before), over 50 looks 2 ms apart, poking it 200 µs
    /// before each look or not: the median, ns.
    fn median_lag_ns(pid: u32, tid: u64, clock: libc::clockid_t, poking: bool) -> u64 {
        let mut lags: Vec<u64> = (0..50)
            .map(|_| {
                std::thread::sleep(Duration::from_micros(1_800));
                if poking {
                    assert!(poke(pid, tid), "tgkill refused");
                }
                std::thread::sleep(Duration::from_micros(200));
                let shown = thread_cpu_ns(pid, tid).expect("the spinner's schedstat");
                crate::time::clock_ns(clock).saturating_sub(shown)
            })
            .collect();
        lags.sort_unstable();
        lags[lags.len() / 2]
    }

    /// A spinning thread is charged only at its own scheduling events (its tick: 4 ms at
    /// HZ=250), so unpoked what another process reads of it lags what it ran by up to the
    /// time since the last event; poked, by the time since the poke. A stall of its vCPU
    /// gives it no CPU time, so it can only shorten the lag, poked or not.
    #[test]
    fn a_poked_thread_shows_the_cpu_time_it_has_run() {
        install();
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let spinner = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                // SAFETY: gettid has no preconditions.
                tx.send(unsafe { libc::gettid() } as u64).unwrap();
                while !stop.load(Relaxed) {
                    std::hint::spin_loop();
                }
            })
        };
        let tid = rx.recv().unwrap();
        let mut clock: libc::clockid_t = 0;
        // SAFETY: the pthread of a live thread; a valid out pointer.
        let got = unsafe { libc::pthread_getcpuclockid(spinner.as_pthread_t(), &mut clock) };
        assert_eq!(got, 0, "no CPU clock for the spinner");
        let pid = std::process::id();
        let unpoked = median_lag_ns(pid, tid, clock, false);
        let poked = median_lag_ns(pid, tid, clock, true);
        stop.store(true, Relaxed);
        spinner.join().unwrap();
        eprintln!("schedstat lags the spinner's clock by {unpoked} ns unpoked, {poked} ns poked (medians)");
        assert!(!poke(pid, u64::from(u32::MAX >> 2)), "no such thread");
        // Poked 200 µs before the look: a lag of a millisecond means the poke did nothing
        // (unpoked, it is the 2 ms since the last look, less the ticks and preemptions).
        assert!(poked < 1_000_000, "{poked} ns stale after a poke");
    }
}
