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
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime is async-signal-safe; a valid timespec. The read itself is the
    // point: the kernel updates the calling thread's runtime to answer it.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
}

/// Installs the poke's handler for the process (a service's `main`, before its task threads).
pub fn install() {
    // SAFETY: a zeroed sigaction with a plain handler that only reads a clock.
    unsafe {
        let mut sa: libc::sigaction = core::mem::zeroed();
        sa.sa_sigaction = on_poke as *const () as usize;
        sa.sa_flags = libc::SA_RESTART;
        libc::sigemptyset(&mut sa.sa_mask);
        libc::sigaction(POKE_SIGNAL, &sa, core::ptr::null_mut());
    }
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
    use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
    use std::sync::{mpsc, Arc};
    use std::time::Duration;

    /// CPU time of thread `tid` of this process, as another process reads it.
    fn schedstat_ns(tid: u64) -> u64 {
        std::fs::read_to_string(format!("/proc/self/task/{tid}/schedstat"))
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .parse()
            .unwrap()
    }

    /// Looks every 2 ms, 50 times, at a spinning thread's `schedstat`, poking it before each
    /// look or not; how many of the looks saw it grow.
    fn looks_that_grew(pid: u32, tid: u64, poking: bool) -> u32 {
        let mut last = schedstat_ns(tid);
        let mut grew = 0;
        for _ in 0..50 {
            if poking {
                assert!(poke(pid, tid), "tgkill refused");
            }
            std::thread::sleep(Duration::from_millis(2));
            let now = schedstat_ns(tid);
            grew += u32::from(now > last);
            last = now;
        }
        grew
    }

    /// A spinning SCHED_FIFO thread alone on its core is charged only at its tick (4 ms at
    /// HZ=250), so unpoked its `schedstat` grows at about every other 2 ms look; poked before
    /// each look, at every one.
    #[test]
    fn a_poked_thread_shows_the_cpu_time_it_has_run() {
        install();
        let (cores, pid) = (crate::exec::rt::cpu_set([0]), std::process::id());
        let stop = Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let spinner = {
            let stop = stop.clone();
            std::thread::spawn(move || {
                let fifo = crate::exec::rt::set_fifo(10).is_ok()
                    // SAFETY: gettid has no preconditions.
                    && crate::exec::rt::set_thread_affinity(unsafe { libc::gettid() }, &cores);
                // SAFETY: gettid has no preconditions.
                tx.send((unsafe { libc::gettid() } as u64, fifo)).unwrap();
                while !stop.load(Relaxed) {
                    std::hint::spin_loop();
                }
            })
        };
        let (tid, fifo) = rx.recv().unwrap();
        std::thread::sleep(Duration::from_millis(10));
        let unpoked = looks_that_grew(pid, tid, false);
        let poked = looks_that_grew(pid, tid, true);
        stop.store(true, Relaxed);
        spinner.join().unwrap();
        eprintln!("schedstat grew at {unpoked} of 50 looks unpoked, {poked} poked");
        assert!(!poke(pid, u64::from(u32::MAX >> 2)), "no such thread");
        if !fifo {
            eprintln!("note: no SCHED_FIFO here: other threads preempt the spinner too");
            return;
        }
        // A host stall may take a look's whole 2 ms from the spinner.
        assert!(poked >= 45, "the reading grew at {poked} of 50 poked looks");
    }
}
