//! The late watch: the flying services' task slots, handed by the launcher's health monitor to
//! the platform monitor's threads (`exec::monitor`), which wake every half millisecond anyway.
//! A thread that sees a release of any core past its deadline wakes the supervisor at once, so
//! the health monitor looks at a runaway within about half a millisecond of its deadline
//! instead of at its next 25 ms tick, and again every half millisecond while it stays late. No
//! wake-up is added: the looks ride on the monitor's own. Every thread looks at every core.
//!
//! The supervisor is an ordinary thread, and a runaway on its CPU starves it: SCHED_FIFO and
//! SCHED_DEADLINE outrank it, the kernel's fair server lets it run 50 ms a second, and under the
//! deadline policy the per-core partitions stop the load balancer from moving it (measured:
//! looks 120–160 ms apart under fifo, 107 ms under deadline). So a monitor thread that sees a
//! release late on another core first moves the supervisor onto its own core, then wakes it.

use super::rt::{cpu_set, set_thread_affinity, thread_affinity};
use crate::status::{Mapped, ServicePage, MAGIC, MAX_TASKS, STATE_FLYING};
use std::sync::atomic::Ordering::{Acquire, Relaxed};
use std::sync::atomic::{AtomicI32, AtomicU64, AtomicUsize};
use std::sync::{Arc, Mutex, OnceLock};
use std::thread::Thread;

/// How often at most a late release wakes the supervisor: each of the monitor's wake-ups.
const LOOK_GAP_NS: u64 = 500_000;

/// The pages to watch and whom to wake.
#[derive(Default)]
pub struct LateWatch {
    /// Replaced whole by the health monitor when an incarnation starts or ends; a monitor
    /// thread that finds it locked skips that look (it never blocks).
    pages: Mutex<Vec<Arc<Mapped<ServicePage>>>>,
    /// The supervisor's thread.
    waker: OnceLock<Thread>,
    /// When a late release last woke it (CLOCK_MONOTONIC ns).
    woken_ns: AtomicU64,
    /// The supervisor's thread id (0: not known yet).
    supervisor_tid: AtomicI32,
    /// The core the supervisor was last moved to (`usize::MAX`: never moved).
    moved_to: AtomicUsize,
    /// The supervisor's CPUs before any move (what the launcher was started with).
    allowed: OnceLock<libc::cpu_set_t>,
}

impl LateWatch {
    /// A watch of nothing yet.
    pub fn new() -> Arc<Self> {
        Arc::new(Self {
            moved_to: AtomicUsize::new(usize::MAX),
            ..Self::default()
        })
    }

    /// Wakes the calling thread (the supervisor, which parks between its ticks) on a late
    /// release, and moves it off a core where a release is late.
    pub fn wake_me(&self) {
        let _ = self.waker.set(std::thread::current());
        if let Some(set) = thread_affinity(0) {
            let _ = self.allowed.set(set);
        }
        // SAFETY: gettid has no preconditions.
        self.supervisor_tid
            .store(unsafe { libc::gettid() }, Relaxed);
    }

    /// The end of supervision: nothing is watched any more, and the supervisor gets its CPUs
    /// of before back.
    pub fn finish(&self) {
        self.set_pages(Vec::new());
        let tid = self.supervisor_tid.load(Relaxed);
        if let (Some(set), true) = (self.allowed.get(), tid != 0) {
            set_thread_affinity(tid, set);
            self.moved_to.store(usize::MAX, Relaxed);
        }
    }

    /// The mask of the cores (of the first 64) the supervisor may run on; every core when not
    /// known.
    fn allowed_mask(&self) -> u64 {
        let Some(set) = self.allowed.get() else {
            return u64::MAX;
        };
        // SAFETY: CPU_ISSET reads a valid set.
        (0..64).fold(0, |m, c| {
            m | (u64::from(unsafe { libc::CPU_ISSET(c, set) }) << c)
        })
    }

    /// Watches `pages` from now on.
    pub fn set_pages(&self, pages: Vec<Arc<Mapped<ServicePage>>>) {
        if let Ok(mut p) = self.pages.lock() {
            *p = pages;
        }
    }

    /// One look by core `own`'s monitor thread at `now`: if a release on any core is past its
    /// deadline and the supervisor was not woken in the last half millisecond (`LOOK_GAP_NS`),
    /// wakes it, after moving it onto core `own` if the late release is on another core.
    /// Returns whether it woke it. Atomic loads, a lock it only tries, and on a late release `sched_setaffinity`
    /// once per move.
    pub fn look(&self, own: usize, now: u64) -> bool {
        if now < self.woken_ns.load(Relaxed) + LOOK_GAP_NS {
            return false;
        }
        let Ok(pages) = self.pages.try_lock() else {
            return false;
        };
        let late = pages
            .iter()
            .fold(0u64, |m, page| m | late_cores(page.get(), now));
        drop(pages);
        if late == 0 {
            return false;
        }
        self.woken_ns.store(now, Relaxed);
        // Moved only off cores it may run on, and only onto one of them: a launcher started
        // on housekeeping CPUs stays there.
        let allowed = self.allowed_mask();
        let may_starve = late & allowed & !core_bit(own) != 0;
        if may_starve && allowed & core_bit(own) != 0 && self.moved_to.load(Relaxed) != own {
            self.move_supervisor(own);
        }
        if let Some(t) = self.waker.get() {
            t.unpark();
        }
        true
    }

    /// Pins the supervisor to core `core`.
    fn move_supervisor(&self, core: usize) {
        let tid = self.supervisor_tid.load(Relaxed);
        if tid != 0 && set_thread_affinity(tid, &cpu_set([core])) {
            self.moved_to.store(core, Relaxed);
        }
    }

    /// The core the supervisor was last moved to, if any.
    pub fn moved_to(&self) -> Option<usize> {
        Some(self.moved_to.load(Relaxed)).filter(|&c| c != usize::MAX)
    }
}

/// Core `core`'s bit in a mask of cores (the last bit stands for every core past 63).
fn core_bit(core: usize) -> u64 {
    1 << core.min(63)
}

/// The cores on which a flying task of page `p` is stepping a release past its deadline at
/// `now`, as a mask.
fn late_cores(p: &ServicePage, now: u64) -> u64 {
    if p.magic.load(Acquire) != MAGIC || p.state.load(Acquire) != STATE_FLYING {
        return 0;
    }
    let n = (p.claimed_tasks.load(Relaxed) as usize).min(MAX_TASKS);
    p.tasks[..n]
        .iter()
        .filter(|s| {
            let since = s.running_since_ns.load(Relaxed);
            s.ready.load(Acquire) == 1 && since != 0 && now > since + s.deadline_ns.load(Relaxed)
        })
        .fold(0, |m, s| m | core_bit(s.core.load(Relaxed) as usize))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;
    use std::time::Duration;

    fn page(name: &str, core: usize) -> (std::path::PathBuf, Arc<Mapped<ServicePage>>) {
        let path = std::env::temp_dir().join(format!(
            "skybus-late-{name}-{}-{:?}",
            std::process::id(),
            std::thread::current().id()
        ));
        let _ = std::fs::remove_file(&path);
        let m = Mapped::<ServicePage>::create(&path).unwrap();
        let p = m.get();
        p.claimed_tasks.store(1, Relaxed);
        let s = &p.tasks[0];
        s.core.store(core as u64, Relaxed);
        s.deadline_ns.store(1_000_000, Relaxed);
        s.ready.store(1, Relaxed);
        p.state.store(STATE_FLYING, Relaxed);
        p.magic.store(MAGIC, Relaxed);
        (path, Arc::new(m))
    }

    /// Two CPUs this process may run on, if it may run on two.
    fn two_cpus() -> Option<(usize, usize)> {
        let set = thread_affinity(0)?;
        // SAFETY: CPU_ISSET reads a valid set.
        let mut cpus = (0..64).filter(|&c| unsafe { libc::CPU_ISSET(c, &set) });
        Some((cpus.next()?, cpus.next()?))
    }

    /// A supervisor stand-in: parks until woken (or 30 s), then says where it woke. With
    /// `only`, it first confines itself to that CPU, as a launcher under `taskset` is.
    fn supervisor(
        watch: &Arc<LateWatch>,
        only: Option<usize>,
    ) -> (std::thread::JoinHandle<i32>, Arc<AtomicBool>) {
        let woke = Arc::new(AtomicBool::new(false));
        let (w, w2) = (woke.clone(), watch.clone());
        let (tx, rx) = std::sync::mpsc::channel();
        let h = std::thread::spawn(move || {
            if let Some(c) = only {
                assert!(crate::exec::rt::pin_to_core(c));
            }
            w2.wake_me();
            tx.send(()).unwrap();
            std::thread::park_timeout(Duration::from_secs(30));
            w.store(true, Relaxed);
            // SAFETY: sched_getcpu has no preconditions.
            unsafe { libc::sched_getcpu() }
        });
        rx.recv().unwrap();
        (h, woke)
    }

    const MS: u64 = 1_000_000;

    #[test]
    fn a_release_past_its_deadline_wakes_the_supervisor_once_a_half_millisecond() {
        let Some((own, other)) = two_cpus() else {
            eprintln!("note: one CPU allowed here: nothing to move the supervisor between");
            return;
        };
        let (path, m) = page("wake", other);
        let watch = LateWatch::new();
        let (parked, woke) = supervisor(&watch, None);
        watch.set_pages(vec![m.clone()]);
        let slot = &m.get().tasks[0];
        // Between releases, and in a release not yet past its deadline: nobody is woken.
        assert!(!watch.look(own, 100 * MS));
        slot.running_since_ns.store(100 * MS, Relaxed);
        assert!(!watch.look(own, 101 * MS), "at its deadline, not past it");
        // Late on the other CPU: this CPU's monitor moves the supervisor here, then wakes it.
        assert!(watch.look(own, 101 * MS + 1));
        let cpu = parked.join().unwrap();
        assert!(woke.load(Relaxed));
        assert_eq!(watch.moved_to(), Some(own));
        assert_eq!(
            cpu, own as i32,
            "the supervisor woke on the core it was moved to"
        );
        // Still late: again only half a millisecond later.
        assert!(!watch.look(own, 101 * MS + 400_000));
        // The late CPU's own monitor wakes it but leaves it where it is.
        assert!(watch.look(other, 101 * MS + 500_001));
        assert_eq!(watch.moved_to(), Some(own));
        // A page that is not flying is not watched.
        m.get().state.store(0, Relaxed);
        assert!(!watch.look(own, 110 * MS));
        // At the end it gets its CPUs of before back, and nothing is watched.
        m.get().state.store(STATE_FLYING, Relaxed);
        watch.finish();
        assert_eq!(watch.moved_to(), None);
        assert!(!watch.look(own, 120 * MS), "no pages after the end");
        let _ = std::fs::remove_file(path);
    }

    #[test]
    fn a_supervisor_kept_off_the_late_core_is_woken_but_not_moved() {
        let Some((own, other)) = two_cpus() else {
            eprintln!("note: one CPU allowed here: nothing to keep the supervisor off");
            return;
        };
        let (path, m) = page("kept-off", other);
        let watch = LateWatch::new();
        // Started on `own` only (a housekeeping CPU): a late release on `other` cannot starve it.
        let (parked, woke) = supervisor(&watch, Some(own));
        watch.set_pages(vec![m.clone()]);
        m.get().tasks[0].running_since_ns.store(100 * MS, Relaxed);
        assert!(watch.look(own, 101 * MS + 1));
        assert_eq!(parked.join().unwrap(), own as i32);
        assert!(woke.load(Relaxed));
        assert_eq!(
            watch.moved_to(),
            None,
            "not moved: it may not run on the late core"
        );
        // Nor onto a CPU it may not run on.
        assert!(watch.look(other, 103 * MS));
        assert_eq!(watch.moved_to(), None);
        let _ = std::fs::remove_file(path);
    }
}
