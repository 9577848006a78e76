//! The exit watch: a thread that blocks until a child of the launcher has exited and then wakes
//! the supervisor, so that the supervisor can sleep through steady flight (25 ms between its
//! looks instead of 5 ms) and still reap a crashed service, and restart it, at once.
//!
//! It waits with `waitid(P_ALL, WEXITED | WNOWAIT)`, which leaves the exited child to whoever
//! reaps it (the supervisor's `try_wait`, or the `Command` that started a helper). It then waits
//! for that zombie to go before it waits again: every millisecond for the first 20 ms (the
//! supervisor reaps on the look it was woken for), then at the supervisor's steady tick.
//! Without children (`ECHILD`, between a service's exit and its restart) it looks every 5 ms.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::Thread;
use std::time::Duration;

/// A running exit watch (a detached thread); stopped when dropped.
pub(super) struct ExitWatch {
    stop: Arc<AtomicBool>,
}

impl ExitWatch {
    /// Watches this process's children for `supervisor`.
    pub(super) fn start(supervisor: Thread, steady: Duration) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        // Not joined: it may be blocked until the launcher's next child exits. Without the
        // thread the supervisor still looks at its tick.
        let _ = std::thread::Builder::new()
            .name("exit-watch".into())
            .spawn(move || watch(&supervisor, &flag, steady));
        Self { stop }
    }
}

impl Drop for ExitWatch {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

fn watch(supervisor: &Thread, stop: &AtomicBool, steady: Duration) {
    while !stop.load(Ordering::Relaxed) {
        let Some(pid) = exited_child() else {
            std::thread::sleep(Duration::from_millis(5));
            continue;
        };
        if stop.load(Ordering::Relaxed) {
            return;
        }
        supervisor.unpark();
        let mut waited = Duration::ZERO;
        while is_zombie(pid) && !stop.load(Ordering::Relaxed) {
            let step = if waited < Duration::from_millis(20) {
                Duration::from_millis(1)
            } else {
                steady
            };
            std::thread::sleep(step);
            waited += step;
        }
    }
}

/// A child that has exited and is not reaped yet, blocking until there is one; none without
/// children.
fn exited_child() -> Option<libc::pid_t> {
    let flags = libc::WEXITED | libc::WNOWAIT;
    // SAFETY: waitid fills `info`, a plain C struct, and reaps nothing (WNOWAIT).
    let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
    let r = unsafe { libc::waitid(libc::P_ALL, 0, &mut info, flags) };
    // SAFETY: for a waitid that returned 0, si_pid is the child's (0 when none is waitable).
    let pid = unsafe { info.si_pid() };
    (r == 0 && pid > 0).then_some(pid)
}

/// Whether child `pid` has exited and is still unreaped.
fn is_zombie(pid: libc::pid_t) -> bool {
    // SAFETY: as in `exited_child`, for one child.
    let mut info: libc::siginfo_t = unsafe { std::mem::zeroed() };
    let flags = libc::WEXITED | libc::WNOWAIT | libc::WNOHANG;
    let r = unsafe { libc::waitid(libc::P_PID, pid as libc::id_t, &mut info, flags) };
    r == 0 && unsafe { info.si_pid() } == pid
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Instant;

    /// A child that exits wakes a parked thread well before its park would time out; the watch
    /// reaps nothing (the child's status is still there for `try_wait`).
    #[test]
    fn a_child_exit_wakes_the_supervisor_and_is_left_to_reap() {
        let mut child = std::process::Command::new("sleep")
            .arg("0.2")
            .spawn()
            .unwrap();
        let _watch = ExitWatch::start(std::thread::current(), Duration::from_millis(25));
        let pid = child.id() as libc::pid_t;
        let t0 = Instant::now();
        // Spurious wake-ups are allowed: park until the child has exited, or 30 s.
        while t0.elapsed() < Duration::from_secs(30) && !is_zombie(pid) {
            std::thread::park_timeout(Duration::from_secs(30));
        }
        let woken = t0.elapsed();
        assert!(woken < Duration::from_secs(30), "never woken");
        let st = child
            .try_wait()
            .unwrap()
            .expect("exited, and not reaped by the watch");
        assert!(st.success());
    }
}
