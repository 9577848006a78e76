//! The launcher's health monitor: reads every flying service's status page (its heartbeat is
//! each task's last release) and says when a task is hung — no release for its service's
//! heartbeat timeout: stopped, dead in a loop, starved — or overrunning — more deadline misses
//! in a row than the service allows — or running away: a release in progress past its deadline
//! whose thread, by the kernel's account of its CPU time, computed most of the time since the
//! monitor first saw it late, and more than its whole budget. The supervisor then acts by the
//! health table.
//!
//! The runaway check is what finds a task that never returns in milliseconds instead of a
//! heartbeat timeout. It cannot be fooled by the host: a vCPU the hypervisor took gives its
//! thread no CPU time (`/proc/…/schedstat` runs on the scheduler's task clock, which leaves
//! stolen time out where the kernel has paravirtual steal accounting; the platform monitor's
//! stalls are taken out too), and a task preempted by higher priorities gets none either; only
//! a release that is computing past its deadline is charged. The scheduler accounts a
//! computing thread only at its own events (its 4 ms tick here), so at every look at a late
//! release the monitor pokes its thread (`exec::poke`), and the next look reads what it ran
//! until then. Under SCHED_DEADLINE a runaway is throttled between its bursts, so it does not
//! compute most of the time; there a release two deadlines old whose thread ran through
//! [`RUNAWAY_BUDGETS`] budgets since it was seen late is a runaway, and the kernel's own books
//! on the reservation (`/proc/…/sched`: its runtime overdrawn by two budgets or more, ten
//! deadlines after its release) find one that the kernel throttled for long after a tick's
//! overrun. A reservation that overran once and finishes late is a miss, not a runaway. The
//! kernel's SIGXCPU finds it too (`exec::deadline`), but only when the throttled thread runs
//! again.
//!
//! The platform monitor's threads wake the supervisor as soon as a release is past its
//! deadline (`exec::late::LateWatch`), and every half millisecond while it stays late, so a
//! runaway is looked at within about half a millisecond of its deadline, not at the
//! supervisor's next tick (25 ms in steady flight).

use crate::config::Plan;
use crate::exec::deadline::{RUNAWAY_BUDGETS, RUNAWAY_DEADLINES};
use crate::exec::poke::thread_cpu_ns;
use crate::status::{self, Mapped, ServicePage};
use std::collections::HashMap;
use std::sync::atomic::Ordering::{Acquire, Relaxed};
use std::sync::Arc;

/// The shortest time between the two looks of the SCHED_FIFO runaway check: the thread must
/// compute most of it past its deadline (a healthy release that overran a little has ended).
const RUNAWAY_WINDOW_NS: u64 = 1_000_000;

/// Why a task is unhealthy.
#[derive(Debug, Clone, PartialEq)]
pub enum Unhealthy {
    /// The task's heartbeat stopped.
    Hung {
        /// The task.
        task: String,
        /// How long it has been silent.
        silent_ns: u64,
    },
    /// A reader of the task rejected more samples in a second than its table allows.
    Rejecting {
        /// The task.
        task: String,
        /// Rejections over the last second.
        per_second: u64,
    },
    /// A release of the task is running past its deadline and used more CPU than its budget
    /// since it was first seen late (most of the time, or, a reservation two deadlines late,
    /// [`RUNAWAY_BUDGETS`] budgets): it is overrunning its budget (or never returns).
    Runaway {
        /// The task.
        task: String,
        /// How far past its deadline the release is.
        late_ns: u64,
        /// CPU time its thread used between the two looks.
        cpu_ns: u64,
        /// Its budget.
        budget_ns: u64,
    },
    /// A release of the task, a SCHED_DEADLINE reservation, is still running ten deadlines
    /// after it began, and the kernel's books show it throttled owing two budgets or more.
    Throttled {
        /// The task.
        task: String,
        /// How far past its deadline the release is.
        late_ns: u64,
        /// CPU time it was charged past its budget, at least.
        past_budget_ns: u64,
        /// Its budget.
        budget_ns: u64,
    },
    /// The task missed its deadline more times in a row than the deployment allows.
    Overrunning {
        /// The task.
        task: String,
        /// Consecutive misses of its own.
        misses: u64,
    },
}

/// The pages of the incarnations being watched.
#[derive(Default)]
pub struct HealthMonitor {
    pages: HashMap<(usize, u32), Arc<Mapped<ServicePage>>>,
    /// Where the platform monitor watches the pages for a late release.
    late_watch: Option<Arc<crate::exec::late::LateWatch>>,
    /// Per incarnation and task slot: (start of the current second, rejections at its start).
    rejections: HashMap<(usize, u32, usize), (u64, u64)>,
    /// Tasks seen past their deadline.
    late: Late,
}

impl HealthMonitor {
    /// Lets the platform monitor watch the pages for a release past its deadline.
    pub fn set_late_watch(&mut self, watch: Arc<crate::exec::late::LateWatch>) {
        self.late_watch = Some(watch);
        self.share_pages();
    }

    /// Hands the pages being watched to the late watch.
    fn share_pages(&self) {
        if let Some(w) = &self.late_watch {
            w.set_pages(self.pages.values().cloned().collect());
        }
    }

    /// Maps the page of incarnation `inc` of service `i` if it exists and is not mapped yet.
    fn map(&mut self, plan: &Plan, i: usize, inc: u32) -> bool {
        if !self.pages.contains_key(&(i, inc)) {
            let spec = &plan.deployment.services[i];
            let path = status::service_path(&plan.domain_prefix, &spec.name, inc);
            let Ok(page) = Mapped::<ServicePage>::open(&path) else {
                return false;
            };
            self.pages.insert((i, inc), Arc::new(page));
            self.share_pages();
        }
        true
    }

    /// Checks incarnation `inc` of service `i`, flying since `since_ns` (CLOCK_MONOTONIC: the
    /// later of its start and the epoch), at `now`.
    pub fn check(
        &mut self,
        plan: &Plan,
        (i, inc, pid): (usize, u32, u32),
        since_ns: u64,
        now: u64,
        stalls: Option<&status::LauncherStatus>,
    ) -> Option<Unhealthy> {
        if !self.map(plan, i, inc) {
            return None;
        }
        let spec = &plan.deployment.services[i];
        let page = self.pages[&(i, inc)].clone();
        let p = page.get();
        if p.magic.load(Acquire) != status::MAGIC || p.state.load(Acquire) != status::STATE_FLYING {
            return None;
        }
        let n = (p.claimed_tasks.load(Relaxed) as usize).min(status::MAX_TASKS);
        for (t, slot) in p.tasks[..n].iter().enumerate() {
            if slot.ready.load(Acquire) != 1 {
                continue;
            }
            if let Some(runaway) = running_away(
                &mut self.late,
                slot,
                (i, inc, t),
                pid,
                (now, stalls.map(|s| (s, plan))),
            ) {
                return Some(runaway);
            }
            let name = slot.name.get();
            let period_us = slot.period_ns.load(Relaxed) / 1000;
            let heard = slot.last_release_ns.load(Relaxed).max(since_ns);
            let silent = now.saturating_sub(heard);
            let misses = slot.longest_miss_run.load(Relaxed);
            let hung = silent > spec.heartbeat_timeout_ns(period_us);
            let overrunning =
                spec.max_consecutive_misses > 0 && misses >= spec.max_consecutive_misses;
            // A task starved by a task above it on its core that is past its own deadline is
            // that task's victim: the culprit is found by its own heartbeat, and acted on.
            if (hung || overrunning) && self.late_above(slot, now).is_some() {
                continue;
            }
            if hung {
                return Some(Unhealthy::Hung {
                    task: name,
                    silent_ns: silent,
                });
            }
            if overrunning {
                return Some(Unhealthy::Overrunning { task: name, misses });
            }
        }
        let limit = plan
            .deployment
            .health_rule(spec, crate::config::ErrorKind::InputRejections)
            .per_second
            .unwrap_or(u64::MAX);
        rejecting(&mut self.rejections, p, (i, inc), limit, now)
    }

    /// Starts watching incarnation `inc` of service `i` (its page, once it exists), so that
    /// [`HealthMonitor::late_above`] sees its tasks before the first [`HealthMonitor::check`].
    pub fn watch(&mut self, plan: &Plan, i: usize, inc: u32) {
        self.map(plan, i, inc);
    }

    /// The task on `victim`'s core, above its priority, whose release in progress is past its
    /// deadline at `now` (its name), if any: under SCHED_FIFO it takes every lower task's time.
    pub fn late_above(&self, victim: &status::TaskSlot, now: u64) -> Option<String> {
        let (core, priority) = (victim.core.load(Relaxed), victim.priority.load(Relaxed));
        self.pages.values().find_map(|page| {
            let p = page.get();
            if p.magic.load(Acquire) != status::MAGIC
                || p.state.load(Acquire) != status::STATE_FLYING
            {
                return None;
            }
            let n = (p.claimed_tasks.load(Relaxed) as usize).min(status::MAX_TASKS);
            p.tasks[..n].iter().find_map(|s| {
                let since = s.running_since_ns.load(Relaxed);
                let late = since != 0 && now > since + s.deadline_ns.load(Relaxed);
                (s.ready.load(Acquire) == 1
                    && late
                    && s.core.load(Relaxed) == core
                    && s.priority.load(Relaxed) > priority)
                    .then(|| s.name.get())
            })
        })
    }

    /// Forgets an incarnation that ended.
    pub fn forget(&mut self, i: usize, inc: u32) {
        if self.pages.remove(&(i, inc)).is_some() {
            self.share_pages();
        }
        self.rejections.retain(|k, _| (k.0, k.1) != (i, inc));
        self.late.retain(|k, _| (k.0, k.1) != (i, inc));
    }
}

/// The input-rejections check of one incarnation's tasks: a task whose readers rejected more
/// than `limit` samples over the last second (a window per task, in `rejections`).
fn rejecting(
    rejections: &mut HashMap<(usize, u32, usize), (u64, u64)>,
    p: &ServicePage,
    (i, inc): (usize, u32),
    limit: u64,
    now: u64,
) -> Option<Unhealthy> {
    let n = (p.claimed_tasks.load(Relaxed) as usize).min(status::MAX_TASKS);
    let n_ports = (p.claimed_ports.load(Relaxed) as usize).min(status::MAX_PORTS);
    for (t, slot) in p.tasks[..n].iter().enumerate() {
        let rejected: u64 = p.ports[..n_ports]
            .iter()
            .filter(|q| q.ready.load(Acquire) == 1 && q.task.load(Relaxed) == t as u64)
            .map(|q| q.rejected.load(Relaxed))
            .sum();
        let window = rejections.entry((i, inc, t)).or_insert((now, rejected));
        if now - window.0 >= 1_000_000_000 {
            let per_second = rejected - window.1;
            *window = (now, rejected);
            if per_second > limit {
                return Some(Unhealthy::Rejecting {
                    task: slot.name.get(),
                    per_second,
                });
            }
        }
    }
    None
}

/// Whether a thread that used `used_ns` of CPU in `window_ns` computed most of the time, and
/// more than its budget: a runaway. A reservation that overran once is throttled to its budget
/// per period and finishes its release late, which is a miss, not this.
fn computing(used_ns: u64, window_ns: u64, budget_ns: u64) -> bool {
    used_ns > budget_ns.max(window_ns / 2)
}

/// Under the deadline policy, the age in deadlines from which a release still running is a
/// runaway once its thread has used [`RUNAWAY_BUDGETS`] budgets since it was first seen late.
/// Reclaiming its core's idle bandwidth, a healthy step that overran once (a page fault, a new
/// connection mapped after a peer's restart) by several budgets ends within its first
/// deadlines; a step that never returns ran bursts of about 0.4 ms every 1-2 ms here, unpoked
/// (the kernel charges a reclaiming reservation a fraction of what it runs), and a throttled one
/// that reclaims nothing owes the kernel what it ran past its budget at its tick, which the
/// kernel's books show (at [`RUNAWAY_DEADLINES`]).
const RUNAWAY_RESERVED_DEADLINES: u64 = 2;

/// A release seen past its deadline.
struct LateRelease {
    /// The release (its `running_since_ns`).
    release: u64,
    /// Its thread's CPU time when it was first seen late.
    first_ns: u64,
    /// When it was first seen late.
    at: u64,
}

/// Whether a reservation's release `age_ns` old (the core's stalls taken out), whose thread
/// used `used_ns` of CPU since it was first seen late, ran through [`RUNAWAY_BUDGETS`]
/// budgets: a runaway. The kernel throttles a reservation between its bursts, so it never
/// computes most of the time, as [`computing`] asks of a SCHED_FIFO one.
fn ran_through_budgets(age_ns: u64, used_ns: u64, deadline_ns: u64, budget_ns: u64) -> bool {
    age_ns >= RUNAWAY_RESERVED_DEADLINES * deadline_ns
        && used_ns >= u64::from(RUNAWAY_BUDGETS) * budget_ns
}

/// Per incarnation and task slot, its release in progress seen past its deadline.
type Late = HashMap<(usize, u32, usize), LateRelease>;

/// The runtime a SCHED_DEADLINE thread has left in its current period by the kernel's books
/// (`dl.runtime` of `/proc/<pid>/task/<tid>/sched`, on kernels with scheduler debugging), ns:
/// negative while it is throttled for CPU time charged past its budget, by that much. The
/// kernel charges at its tick, or when the thread is preempted or sleeps, the CPU time it ran
/// (scaled by the CPU's frequency and capacity where those vary: then less), so the debt is at
/// most what it took past its budget once charged. (Its `dl.deadline` is pushed a period per
/// budget overrun too, but it counts in the run queue's clock while `se.exec_start` counts in
/// its task clock, which leaves out the time stolen from the CPU since boot: they cannot be
/// compared.)
fn reservation_runtime_ns(pid: u32, tid: u64) -> Option<i64> {
    parse_reservation(&std::fs::read_to_string(format!("/proc/{pid}/task/{tid}/sched")).ok()?)
}

/// `dl.runtime` from the text of a `sched` file; none unless its policy is SCHED_DEADLINE.
fn parse_reservation(text: &str) -> Option<i64> {
    let field = |key: &str| {
        text.lines()
            .find(|l| l.split_whitespace().next() == Some(key))
            .and_then(|l| l.rsplit(':').next())
            .map(str::trim)
    };
    if field("policy")? != libc::SCHED_DEADLINE.to_string() {
        return None;
    }
    field("dl.runtime")?.parse::<i64>().ok()
}

/// The runaway check of one task: its release in progress is past its deadline, and
/// - under the deadline policy, it is [`RUNAWAY_RESERVED_DEADLINES`] deadlines old and its
///   thread used [`RUNAWAY_BUDGETS`] budgets since it was first seen late, or it is
///   [`RUNAWAY_DEADLINES`] deadlines old and the kernel's books show it throttled owing two
///   budgets or more. Not at the first look by the books: a healthy step that overran once (a
///   page fault, a new connection mapped after a peer's restart) is throttled owing the same
///   and late for as many periods as it owes, and taking it for a runaway at the first look
///   restarted a healthy filter in a CI run (before reservations reclaimed idle bandwidth);
/// - under either policy, it was past its deadline at an earlier look too, at least
///   [`RUNAWAY_WINDOW_NS`] before, and its thread computed more than the task's budget and
///   most of the time in between.
///
/// The thread is poked at every such look, so its CPU time is read as of the look before. What
/// the platform monitor saw the core stalled meanwhile is taken out, for a host whose kernel
/// charges stolen time to the thread that was running.
fn running_away(
    late: &mut Late,
    slot: &status::TaskSlot,
    key: (usize, u32, usize),
    pid: u32,
    (now, stalls): (u64, Option<(&status::LauncherStatus, &Plan)>),
) -> Option<Unhealthy> {
    let release = slot.running_since_ns.load(Relaxed);
    let deadline = slot.deadline_ns.load(Relaxed);
    if release == 0 || now <= release + deadline {
        late.remove(&key);
        return None;
    }
    let tid = slot.tid.load(Relaxed);
    let budget = slot.budget_ns.load(Relaxed).max(1);
    let core = slot.core.load(Relaxed) as usize;
    let stalled = |from: u64| {
        stalls.map_or(0, |(s, plan)| {
            let reservations = plan.reservations_on(core);
            s.stalled_within(
                core,
                (from, now),
                crate::exec::monitor::PERIOD_NS,
                &reservations,
            )
        })
    };
    let limit = u64::from(RUNAWAY_BUDGETS - 1) * budget;
    let throttled = |past_budget_ns: u64| Unhealthy::Throttled {
        task: slot.name.get(),
        late_ns: now - release - deadline,
        past_budget_ns,
        budget_ns: budget,
    };
    let reserved = reservation_runtime_ns(pid, tid);
    // Under the deadline policy only a release this old is judged by the kernel's books.
    let long_late = now.saturating_sub(release).saturating_sub(stalled(release))
        >= RUNAWAY_DEADLINES * deadline;
    if let (Some(runtime), true) = (reserved, long_late) {
        let owed = ((-runtime).max(0) as u64).saturating_sub(stalled(release));
        if owed >= limit {
            return Some(throttled(owed));
        }
    }
    // What the thread ran until the last look's poke; poked now, until now at the next.
    let cpu = thread_cpu_ns(pid, tid)?;
    crate::exec::poke::poke(pid, tid);
    let seen = match late.get(&key) {
        Some(seen) if seen.release == release => seen,
        _ => {
            let seen = LateRelease {
                release,
                first_ns: cpu,
                at: now,
            };
            late.insert(key, seen);
            return None;
        }
    };
    let at = seen.at;
    let used = cpu
        .saturating_sub(seen.first_ns)
        .saturating_sub(stalled(at));
    let runaway = || Unhealthy::Runaway {
        task: slot.name.get(),
        late_ns: now - release - deadline,
        cpu_ns: used,
        budget_ns: budget,
    };
    let age = now.saturating_sub(release).saturating_sub(stalled(release));
    if reserved.is_some() && ran_through_budgets(age, used, deadline, budget) {
        return Some(runaway());
    }
    if now < at + RUNAWAY_WINDOW_NS {
        return None;
    }
    computing(used, now - at, budget).then(runaway)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::time::monotonic_ns;

    /// A slot for a task of 1 ms deadline and budget whose release at `release` is in progress
    /// on thread `tid`.
    fn slot(name: &str, tid: u64, release: u64) -> status::TaskSlot {
        // SAFETY: a slot is atomics only, and all-zero is its empty state.
        let s: status::TaskSlot = unsafe { core::mem::zeroed() };
        s.name.set(name);
        s.deadline_ns.store(1_000_000, Relaxed);
        s.budget_ns.store(1_000_000, Relaxed);
        s.tid.store(tid, Relaxed);
        s.running_since_ns.store(release, Relaxed);
        s
    }

    #[test]
    fn a_runaway_computes_most_of_the_time_and_more_than_its_budget() {
        const MS: u64 = 1_000_000;
        assert!(computing(4 * MS, 5 * MS, 50_000), "a SCHED_FIFO runaway");
        assert!(
            !computing(250_000, 5 * MS, 50_000),
            "throttled to 50 us per ms"
        );
        assert!(
            !computing(MS / 2, 600_000, MS),
            "most of the time, not a budget"
        );
        assert!(
            !computing(0, 80 * MS, 50_000),
            "throttled for a whole tick's overrun"
        );
    }

    #[test]
    fn a_reservation_two_deadlines_late_through_three_budgets_ran_away() {
        const US: u64 = 1_000;
        let (deadline, budget) = (1_000 * US, 50 * US);
        assert!(ran_through_budgets(2_100 * US, 160 * US, deadline, budget));
        assert!(
            !ran_through_budgets(1_900 * US, 1_000 * US, deadline, budget),
            "a step that overran once by a millisecond may still end in its second deadline"
        );
        assert!(
            !ran_through_budgets(5_000 * US, 140 * US, deadline, budget),
            "throttled to under three budgets since it was seen late"
        );
    }

    /// Two real threads in a release 1 ms long that never returns: one computes, one is off
    /// the CPU (parked, as a task is when its vCPU is stolen or a task above it runs). The
    /// monitor reads each one's CPU time by the thread id on its slot; the one off the CPU is
    /// never running away, and the spinner is exactly when it computed most of the 60 ms
    /// between the looks (on a loaded host it may not have: then it is not, and that is said);
    /// a release that ends is forgotten.
    #[test]
    fn only_a_release_that_computes_past_its_deadline_is_running_away() {
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let (tx, rx) = std::sync::mpsc::channel();
        let spawn = |spin: bool| {
            let (stop, tx) = (stop.clone(), tx.clone());
            std::thread::spawn(move || {
                tx.send((spin, unsafe { libc::gettid() } as u64)).unwrap();
                while !stop.load(Relaxed) {
                    if spin {
                        std::hint::spin_loop();
                    } else {
                        std::thread::park();
                    }
                }
            })
        };
        let threads = [spawn(true), spawn(false)];
        let tids: Vec<(bool, u64)> = vec![rx.recv().unwrap(), rx.recv().unwrap()];
        let tid = |spin: bool| tids.iter().find(|t| t.0 == spin).unwrap().1;
        let (spinner, sleeper) = (tid(true), tid(false));
        let release = monotonic_ns();
        let pid = std::process::id();
        let (a, b) = (
            slot("spins", spinner, release),
            slot("sleeps", sleeper, release),
        );
        let mut late = Late::new();
        let look = |late: &mut Late, s: &status::TaskSlot, k: usize| {
            running_away(late, s, (0, 0, k), pid, (monotonic_ns(), None))
        };
        // Not yet past the deadline: nothing is remembered.
        assert_eq!(look(&mut late, &a, 0), None);
        assert!(late.is_empty());
        std::thread::sleep(std::time::Duration::from_millis(5));
        // First look past the deadline: remembered, not judged.
        assert_eq!(look(&mut late, &a, 0), None);
        assert_eq!(look(&mut late, &b, 1), None);
        assert_eq!(late.len(), 2);
        let (cpu0, t0) = (thread_cpu_ns(pid, spinner).unwrap(), monotonic_ns());
        std::thread::sleep(std::time::Duration::from_millis(60));
        let verdict = look(&mut late, &a, 0);
        let (cpu1, t1) = (thread_cpu_ns(pid, spinner).unwrap(), monotonic_ns());
        // The spinner's CPU time is read: it grew (a sixth of a core over 60 ms at least).
        assert!(
            cpu1 - cpu0 > 10_000_000,
            "the spinner ran {} ns",
            cpu1 - cpu0
        );
        match verdict {
            Some(Unhealthy::Runaway {
                task,
                cpu_ns,
                budget_ns,
                late_ns,
            }) => {
                assert_eq!(task, "spins");
                assert!(cpu_ns > budget_ns.max(30_000_000), "{cpu_ns} ns of CPU");
                assert!(late_ns >= 60_000_000, "{late_ns}");
            }
            None => {
                // Only if the host gave it less than half of the window (measured around it).
                assert!(
                    (cpu1 - cpu0) < (t1 - t0) / 2 + 5_000_000,
                    "the spinner computed {} of {} ns and was not found",
                    cpu1 - cpu0,
                    t1 - t0
                );
                eprintln!("note: the spinner got under half of a core: not a runaway");
            }
            other => panic!("{other:?}"),
        }
        assert_eq!(
            look(&mut late, &b, 1),
            None,
            "the sleeper is not running away"
        );
        // Its release ends: forgotten.
        b.running_since_ns.store(0, Relaxed);
        assert_eq!(look(&mut late, &b, 1), None);
        assert!(!late.contains_key(&(0, 0, 1)));
        stop.store(true, Relaxed);
        for t in threads {
            t.thread().unpark();
            t.join().unwrap();
        }
    }

    /// The `sched` file of a SCHED_DEADLINE thread, as kernel 7.3 writes it (trimmed).
    const DEADLINE_SCHED: &str = "\
python3 (1927, #threads: 1)
-------------------------------------------------------------------
se.exec_start                                :        125949.882109
se.sum_exec_runtime                          :            56.850287
nr_switches                                  :                   97
policy                                       :                    6
prio                                         :                   -1
dl.runtime                                   :             -2036742
dl.deadline                                  :         126019165145
clock-delta                                  :                   54
";

    #[test]
    fn the_kernels_books_give_a_deadline_threads_runtime_left() {
        assert_eq!(parse_reservation(DEADLINE_SCHED), Some(-2_036_742));
        let fifo = DEADLINE_SCHED.replace(":                    6", ":                    1");
        assert_eq!(parse_reservation(&fifo), None, "not a reservation");
        let cut = DEADLINE_SCHED.replace("dl.runtime", "dl.other");
        assert_eq!(parse_reservation(&cut), None, "no runtime shown");
    }

    #[test]
    fn a_throttled_deadline_runaway_is_found_at_one_look_and_a_sleeping_one_is_not() {
        use std::sync::atomic::AtomicBool;
        use std::sync::mpsc;
        let stop = std::sync::Arc::new(AtomicBool::new(false));
        let (tx, rx) = mpsc::channel();
        let spawn = |spin: bool| {
            let (stop, tx) = (stop.clone(), tx.clone());
            std::thread::spawn(move || {
                // Without the overrun signal, which this test process does not handle.
                let reserved = crate::exec::deadline::reserve_untold(50_000, 1_000_000);
                // SAFETY: gettid has no preconditions.
                tx.send((spin, unsafe { libc::gettid() } as u64, reserved.err()))
                    .unwrap();
                while !stop.load(Relaxed) {
                    if spin {
                        std::hint::spin_loop();
                    } else {
                        std::thread::sleep(std::time::Duration::from_micros(300));
                    }
                }
            })
        };
        let threads = [spawn(true), spawn(false)];
        let started: Vec<_> = (0..2).map(|_| rx.recv().unwrap()).collect();
        let release_all = || {
            for &(_, tid, _) in &started {
                // SAFETY: a valid sched_attr for thread `tid`.
                let normal = libc::sched_attr {
                    size: core::mem::size_of::<libc::sched_attr>() as u32,
                    ..unsafe { core::mem::zeroed() }
                };
                unsafe { libc::syscall(libc::SYS_sched_setattr, tid, &normal as *const _, 0u32) };
            }
            stop.store(true, Relaxed);
        };
        if let Some((_, _, Some(e))) = started.iter().find(|s| s.2.is_some()) {
            release_all();
            eprintln!("note: no SCHED_DEADLINE here ({e}): the kernel's books are not checked");
            threads.into_iter().for_each(|t| t.join().unwrap());
            return;
        }
        let tid = |spin: bool| started.iter().find(|t| t.0 == spin).unwrap().1;
        let pid = std::process::id();
        // Both releases began long ago (a 1 ms deadline): past their deadlines at every look.
        let release = monotonic_ns() - 10_000_000;
        let budget = |s: status::TaskSlot| {
            s.budget_ns.store(50_000, Relaxed);
            s
        };
        let spins = budget(slot("spins", tid(true), release));
        let sleeps = budget(slot("sleeps", tid(false), release));
        // One look at a time, each with nothing remembered: only the kernel's books can
        // answer, not the CPU time between two looks.
        let look = |s: &status::TaskSlot| {
            running_away(&mut Late::new(), s, (0, 0, 0), pid, (monotonic_ns(), None))
        };
        let t0 = monotonic_ns();
        let mut found = None;
        let mut sleeper_flagged = None;
        while monotonic_ns() - t0 < 3_000_000_000 && found.is_none() {
            std::thread::sleep(std::time::Duration::from_millis(1));
            found = look(&spins);
            sleeper_flagged = sleeper_flagged.or(look(&sleeps));
        }
        // The same throttled thread, in a release only three deadlines old: as a healthy step
        // that overran once would look; not judged by the books yet.
        let recent = budget(slot("recent", tid(true), monotonic_ns() - 3_000_000));
        let recent_flagged = look(&recent);
        let (sleeper_last, spinner_runtime) =
            (look(&sleeps), reservation_runtime_ns(pid, tid(true)));
        release_all();
        threads.into_iter().for_each(|t| t.join().unwrap());
        match found {
            Some(Unhealthy::Throttled {
                task, past_budget_ns, ..
            }) => {
                assert_eq!(task, "spins");
                assert!(past_budget_ns >= 100_000, "charged {past_budget_ns} ns past its budget");
            }
            other => panic!(
                "the spinning reservation was not found in 3 s: {other:?} (runtime {spinner_runtime:?})"
            ),
        }
        assert_eq!(
            sleeper_flagged, None,
            "a reservation that sleeps is no runaway"
        );
        assert_eq!(sleeper_last, None);
        assert_eq!(
            recent_flagged, None,
            "three deadlines late is not yet a runaway"
        );
    }
}
