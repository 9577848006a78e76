//! CLOCK_MONOTONIC, the one clock of a deployment. `clock_gettime` is served by the vDSO: no
//! syscall on the hot path.

/// Nanoseconds of CLOCK_MONOTONIC.
#[inline]
pub fn monotonic_ns() -> u64 {
    clock_ns(libc::CLOCK_MONOTONIC)
}

/// Nanoseconds of clock `clock` (0 if it does not exist): CLOCK_MONOTONIC, or a thread's CPU
/// clock (`CLOCK_THREAD_CPUTIME_ID`, `pthread_getcpuclockid`, which is a syscall).
#[inline]
pub fn clock_ns(clock: libc::clockid_t) -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid out-pointer; a clock that does not exist leaves it zero.
    unsafe { libc::clock_gettime(clock, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Nanoseconds of CLOCK_REALTIME (since 1970): what boxes with synchronised clocks share.
#[inline]
pub fn realtime_ns() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: ts is a valid out-pointer; CLOCK_REALTIME always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_REALTIME, &mut ts) };
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

std::thread_local! {
    /// Until when (CLOCK_MONOTONIC) a read of the calling task's release may wait for a sample
    /// the timeline says is due: the latest start that still meets its deadline. 0: never.
    static WAIT_LIMIT_NS: core::cell::Cell<u64> = const { core::cell::Cell::new(0) };
}

/// Sets how long reads of the release about to run may wait for a due sample (the executor
/// sets it before every step; see [`wait_limit_ns`]).
#[inline]
pub fn set_wait_limit_ns(until: u64) {
    WAIT_LIMIT_NS.with(|c| c.set(until));
}

/// Until when a read of the calling thread's current release may wait (0: it may not).
#[inline]
pub fn wait_limit_ns() -> u64 {
    WAIT_LIMIT_NS.with(core::cell::Cell::get)
}

/// Sleeps until the absolute CLOCK_MONOTONIC time `t_ns` (TIMER_ABSTIME, so the release does not
/// drift with the time spent computing it). Retries on EINTR.
pub fn sleep_until(t_ns: u64) {
    let ts = libc::timespec {
        tv_sec: (t_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (t_ns % 1_000_000_000) as libc::c_long,
    };
    loop {
        // SAFETY: valid timespec; remaining-time pointer unused with TIMER_ABSTIME.
        let r = unsafe {
            libc::clock_nanosleep(
                libc::CLOCK_MONOTONIC,
                libc::TIMER_ABSTIME,
                &ts,
                core::ptr::null_mut(),
            )
        };
        if r != libc::EINTR {
            return;
        }
    }
}

/// Sleeps until `release − margin`, then spins to `release`. On a VM whose idle vCPU halts, the
/// wake-up dominates jitter; spinning the last `margin` keeps the core awake for the release.
#[inline]
pub fn wait_for_release(release_ns: u64, spin_margin_ns: u64) {
    if spin_margin_ns == 0 {
        sleep_until(release_ns);
        return;
    }
    let wake = release_ns.saturating_sub(spin_margin_ns);
    if monotonic_ns() < wake {
        sleep_until(wake);
    }
    while monotonic_ns() < release_ns {
        core::hint::spin_loop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sleep_until_does_not_return_early() {
        let t = monotonic_ns() + 2_000_000;
        sleep_until(t);
        assert!(monotonic_ns() >= t);
        let t = monotonic_ns() + 1_000_000;
        wait_for_release(t, 200_000);
        assert!(monotonic_ns() >= t);
    }
}
