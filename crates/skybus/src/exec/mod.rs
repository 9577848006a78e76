//! The rate-monotonic executor: one thread per task, pinned, SCHED_FIFO at the priority the
//! launcher computed, released at absolute CLOCK_MONOTONIC times on the deployment's logical
//! timeline.
//!
//! ## Scheduling model
//! Partitioned fixed-priority preemptive scheduling: every task is pinned to one core, and on
//! each core priorities are assigned deadline-monotonically (= rate-monotonically for implicit
//! deadlines) across *all* processes sharing that core (see [`crate::sched`]).
//!
//! ## Logical time (LET)
//! Release k of a task happens at logical time `t = offset + k·period` (ns since the epoch),
//! i.e. real time `epoch + t`. Its outputs are stamped `logical_ns = t + deadline`: they are
//! visible to readers from then on, never earlier ([`crate::bus::Reader::read_at`]). As long as
//! no deadline is missed, what every task reads is fixed by the timeline, not by how fast its
//! producers happened to run — so two runs with the same seed produce the same streams.
//!
//! ## Per release
//! release jitter (start − release), execution time (end − start) and response time
//! (end − release) go into histograms; response > deadline counts a miss, response > period an
//! overrun; releases that would start more than a period late are skipped and counted.

/// The clock lives below the bus and the executor, which both use it ([`crate::time`]).
pub use crate::time as clock;
pub mod cpuset;
pub mod deadline;
pub mod host;
pub mod late;
mod policy;
pub use policy::Policy;
pub mod monitor;
pub mod poke;
mod resync;
pub mod rt;
mod state;
pub use resync::{Resync, ResyncOutcome, RESYNC_RELEASES};
pub use state::{StateIn, StateOut};

use crate::metrics::LatencyHistogram;
use clock::{monotonic_ns, wait_for_release};
pub use rt::RtStatus;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;

/// Set by SIGTERM/SIGINT (or a closed launcher pipe): every task stops at its next release.
pub static STOP: AtomicBool = AtomicBool::new(false);

/// How long before the epoch [`Task::warm_up`] runs.
pub const WARM_UP_LEAD_NS: u64 = 50_000_000;

/// CLOCK_REALTIME of this process's logical 0 (i64::MIN until a launcher said it): what boxes
/// compare to put each other's logical times on their own timeline.
static EPOCH_REALTIME_NS: std::sync::atomic::AtomicI64 =
    std::sync::atomic::AtomicI64::new(i64::MIN);

/// The run's epoch on CLOCK_REALTIME, if the launcher gave it (`START <epoch> <end> <epoch_rt>`).
pub fn epoch_realtime_ns() -> Option<i64> {
    let v = EPOCH_REALTIME_NS.load(Ordering::Relaxed);
    (v != i64::MIN).then_some(v)
}

/// Records the run's epoch on CLOCK_REALTIME (the service runtime does, from `START`).
pub fn set_epoch_realtime_ns(ns: i64) {
    EPOCH_REALTIME_NS.store(ns, Ordering::Relaxed);
}

/// The logical timeline of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeline {
    /// CLOCK_MONOTONIC time of logical 0.
    pub epoch_ns: u64,
    /// Logical end: no release at or after this.
    pub end_ns: u64,
}

/// One release as a task sees it.
#[derive(Debug, Clone, Copy)]
pub struct Release {
    /// Release index k.
    pub index: u64,
    /// Logical release time t, ns since epoch.
    pub logical_ns: u64,
    /// When this release's outputs become visible: t + deadline.
    pub valid_from_ns: u64,
    /// Task period, ns (fixed-step algorithms integrate with it, never with wall-clock).
    pub period_ns: u64,
}

/// The work of one periodic task. Built inside its own thread (iceoryx2 ports are single-threaded).
pub trait Task {
    /// Writes the state a restarted incarnation needs (integrators, filter memories, slews…)
    /// into `out`, after every release; `false` (the default) means the task is stateless.
    /// Plain stores into a stack buffer: no allocation.
    fn checkpoint(&self, _out: &mut StateOut) -> bool {
        false
    }

    /// Resumes from `state`, the last checkpoint of a predecessor that died, before the first
    /// release. An error leaves the task as built (it starts from nothing) and is reported.
    fn restore(&mut self, _state: &mut StateIn) -> Result<(), String> {
        Ok(())
    }

    /// Called once before the first release: connect writers, deliver initial values.
    fn connect(&mut self) {}
    /// Called shortly before the first release, after every process has connected its writers:
    /// poll the readers once so mapping the peers' segments happens off the hot path.
    fn warm_up(&mut self) {}
    /// One release. Must not allocate, lock or block.
    fn step(&mut self, release: &Release);
    /// Port counters and histograms, at the end of the run.
    fn ports(&self) -> Vec<crate::bus::PortReport> {
        Vec::new()
    }
    /// Task-specific counters for the report (e.g. stale releases, held outputs).
    fn counters(&self) -> Vec<(&'static str, u64)> {
        Vec::new()
    }
    /// Task-specific latency histograms for the report (e.g. a gateway's receive → publish).
    fn histograms(&self) -> Vec<(String, crate::metrics::LatencyHistogram)> {
        Vec::new()
    }

    /// What the task has to say in the report (a fault it saw, in words), read once at the end.
    fn notes(&self) -> Vec<String> {
        Vec::new()
    }
}

/// How one task thread is run.
#[derive(Debug, Clone)]
pub struct TaskRun {
    /// The task's name, unique in its service.
    pub name: String,
    /// Release period.
    pub period_ns: u64,
    /// Relative deadline: the end of the task's LET, where its outputs become visible.
    pub deadline_ns: u64,
    /// First release, relative to the epoch.
    pub offset_ns: u64,
    /// CPU to pin to.
    pub core: usize,
    /// SCHED_FIFO priority.
    pub priority: i32,
    /// Sleep until this long before a release, then spin (keep-awake); 0 = sleep to the release.
    pub spin_margin_ns: u64,
    /// Try SCHED_FIFO / affinity (false = `realtime = "off"`).
    pub try_realtime: bool,
    /// Fail instead of degrading when real-time is not available.
    pub require_realtime: bool,
    /// The process has locked its memory.
    pub memory_locked: bool,
    /// A background task: SCHED_OTHER at nice 10 instead of SCHED_FIFO.
    pub background: bool,
    /// An injected fault: the release due at logical `.0` spins `.1` ns past its work
    /// (`--inject overrun:TASK:MICROS@S`); an incarnation started after it is spared.
    pub overrun: Option<(u64, u64)>,
    /// Sibling lanes' (service, task): a restarted lane takes its state from one of them.
    pub resync_from: Vec<(String, String)>,
    /// SCHED_FIFO at `priority`, or a SCHED_DEADLINE reservation of `budget_ns` per period.
    pub policy: Policy,
    /// The WCET budget: the reservation's runtime under the deadline policy.
    pub budget_ns: u64,
    /// The SCHED_DEADLINE reservations on its core, `(runtime, deadline)` ns each: the live
    /// miss count excuses only what of a stall they cannot have run in.
    pub core_reservations: Vec<(u64, u64)>,
    /// Start without the predecessor's checkpoint (a `restart_cold`).
    pub cold: bool,
    /// In a task group, stepped right after the member before it instead of at its release:
    /// every input it has is written by an earlier member ([`crate::config::group`]).
    pub early: bool,
}

impl TaskRun {
    /// A task that asks for no real-time treatment (tests, tools): SCHED_OTHER, unpinned,
    /// deadline = period, no offset.
    pub fn unprivileged(name: &str, period_ns: u64) -> Self {
        Self {
            name: name.to_string(),
            period_ns,
            deadline_ns: period_ns,
            offset_ns: 0,
            core: 0,
            priority: 1,
            spin_margin_ns: 0,
            try_realtime: false,
            require_realtime: false,
            memory_locked: false,
            background: false,
            overrun: None,
            resync_from: Vec::new(),
            policy: Policy::Fifo,
            budget_ns: period_ns,
            core_reservations: Vec::new(),
            cold: false,
            early: false,
        }
    }
}

/// Counters and histograms of one task.
#[derive(Debug, Clone, Default)]
pub struct TaskMetrics {
    /// The task's name.
    pub name: String,
    /// Releases run.
    pub releases: u64,
    /// Releases whose step ended after their deadline (own and platform misses together).
    pub misses: u64,
    /// Releases whose step ran longer than the task's WCET budget.
    pub overruns: u64,
    /// Releases skipped because the previous step was still running at their release time.
    pub skipped: u64,
    /// Times the kernel found the task past its reservation's runtime (SIGXCPU under the
    /// deadline policy; it was throttled until its next period each time).
    pub budget_overruns: u64,
    /// Releases of the timeline before this incarnation's first one (it started late, or it is a
    /// restart rejoining the timeline).
    pub late_start: u64,
    /// Logical release time of the first deadline miss (determinism holds before it).
    pub first_miss_ns: Option<u64>,
    /// (release, end) CLOCK_MONOTONIC times of the first [`MISS_LOG`] misses, so the report can
    /// tell the platform's misses (stalls) from the schedule's.
    pub miss_log: Vec<(u64, u64)>,
    /// Wake-up latency: actual start minus release time.
    pub jitter: LatencyHistogram,
    /// Execution time of each step.
    pub exec: LatencyHistogram,
    /// Response time: end of the step minus release time.
    pub response: LatencyHistogram,
    /// What real-time treatment the thread got.
    pub rt: RtStatus,
    /// The task's live status slot, mirrored after every release (none outside a service).
    pub live: Option<&'static crate::status::TaskSlot>,
    /// Where the task's state is checkpointed after every release (none: stateless, or not
    /// under a launcher).
    pub checkpoint: Option<&'static crate::status::CheckpointPage>,
    /// The logical time of the checkpoint this incarnation resumed from.
    pub restored_from_ns: Option<u64>,
    /// Sibling lanes' checkpoint pages, for an exact resync at the first release.
    pub siblings: Vec<&'static crate::status::CheckpointPage>,
    /// How a restarted lane's resync with its siblings went (none: not a restarted lane).
    pub resync: Option<ResyncOutcome>,
    /// The task's state did not fit a checkpoint page: it is not checkpointed.
    pub checkpoint_overflow: bool,
    /// The kernel thread id it runs on.
    pub tid: u64,
}

/// How many misses a task remembers in detail.
/// 8192 × 16 bytes, allocated before the first release: a 1 kHz task on a loaded shared host
/// missed ~400 times in 10 minutes (`cargo bench --bench e2e`), all of which must be classified.
pub const MISS_LOG: usize = 8192;

impl TaskMetrics {
    /// Empty metrics, with the miss log allocated before the first release.
    pub fn new(name: &str, rt: RtStatus) -> Self {
        Self {
            name: name.to_string(),
            rt,
            miss_log: Vec::with_capacity(MISS_LOG),
            ..Default::default()
        }
    }
}

/// Index of the first release at or after `now` (a restarted task rejoins the timeline).
fn first_release_index(run: &TaskRun, tl: &Timeline, now: u64) -> u64 {
    let first = tl.epoch_ns + run.offset_ns;
    if now <= first {
        0
    } else {
        (now - first).div_ceil(run.period_ns)
    }
}

/// The release loop of one task, on the calling thread. Returns when the logical end is reached
/// or [`STOP`] is set.
pub fn run_releases(task: &mut dyn Task, run: &TaskRun, tl: &Timeline, m: &mut TaskMetrics) {
    run_group(
        &mut [Member {
            task,
            run,
            metrics: m,
        }],
        tl,
    );
}

/// One task of a thread's group: its work, how it runs and what it measures.
pub struct Member<'a> {
    /// The work.
    pub task: &'a mut dyn Task,
    /// How it runs (all members of a group share period, core and priority).
    pub run: &'a TaskRun,
    /// Its counters and histograms.
    pub metrics: &'a mut TaskMetrics,
}

/// What a member carries from release to release.
struct MemberState {
    /// Releases of the whole timeline: nothing is counted past its end.
    total: u64,
    /// The injected overrun not yet run.
    overrun: Option<(u64, u64)>,
    /// A restarted lane's resync with its siblings, until finished.
    resync: Option<Resync>,
}

/// The release loop of a task group on the calling thread (a task alone is a group of one):
/// round k steps every member in order, each at its own release `offset + k·period` — or right
/// after the member before it if it is [`TaskRun::early`]. Returns when the logical end is
/// reached or [`STOP`] is set.
pub fn run_group(members: &mut [Member<'_>], tl: &Timeline) {
    let (period, first_offset) = (members[0].run.period_ns, members[0].run.offset_ns);
    // A restarted group joins at a round at least 1 ms ahead, after connecting.
    let mut k = first_release_index(members[0].run, tl, monotonic_ns() + 1_000_000);
    let mut states: Vec<MemberState> = members
        .iter_mut()
        .map(|mb| begin_member(mb, tl, k))
        .collect();
    loop {
        if first_offset + k * period >= tl.end_ns || STOP.load(Ordering::Relaxed) {
            break;
        }
        let mut round_end = 0;
        for (j, (mb, st)) in members.iter_mut().zip(states.iter_mut()).enumerate() {
            let t = mb.run.offset_ns + k * period;
            if t >= tl.end_ns || STOP.load(Ordering::Relaxed) {
                break;
            }
            let release = tl.epoch_ns + t;
            if !(j > 0 && mb.run.early) {
                wait_for_release(release, mb.run.spin_margin_ns);
            }
            round_end = step_member(mb, st, k, t, release);
        }
        k += 1;
        // Do not try to catch up a backlog: resume at the next round that is still ahead.
        let next = tl.epoch_ns + first_offset + k * period;
        if round_end > next + period {
            let behind = (round_end - next) / period;
            for (mb, st) in members.iter_mut().zip(states.iter()) {
                // Only releases that the timeline still has count as skipped.
                let n = behind.min(st.total.saturating_sub(k));
                mb.metrics.skipped += n;
                if let Some(l) = mb.metrics.live {
                    crate::status::bump(&l.skipped, n);
                }
                mb.metrics
                    .first_miss_ns
                    .get_or_insert(mb.run.offset_ns + (k - 1) * period);
            }
            k += behind;
        }
    }
    for (mb, st) in members.iter_mut().zip(states) {
        if let Some(r) = st.resync {
            mb.metrics.resync = Some(r.outcome());
        }
        mb.metrics.budget_overruns = deadline::overruns();
    }
}

/// A member about to join the timeline at round `k`: what it missed before, its fault and its
/// resync.
fn begin_member(mb: &mut Member<'_>, tl: &Timeline, k: u64) -> MemberState {
    let (run, m) = (mb.run, &mut *mb.metrics);
    let total = tl
        .end_ns
        .saturating_sub(run.offset_ns)
        .div_ceil(run.period_ns);
    m.late_start = k.min(total);
    if let Some(l) = m.live {
        l.late_start.store(m.late_start, Ordering::Relaxed);
    }
    if m.late_start > 0 {
        // The releases it never ran break determinism from the start of the timeline.
        m.first_miss_ns.get_or_insert(run.offset_ns);
    }
    MemberState {
        total,
        overrun: run.overrun,
        resync: (k > 0 && !m.siblings.is_empty()).then(|| Resync::new(&m.siblings, m.checkpoint)),
    }
}

/// Release `k` of a member, at logical `t` (absolute `release`): its step, measured, mirrored
/// and checkpointed. Returns when it ended.
fn step_member(mb: &mut Member<'_>, st: &mut MemberState, k: u64, t: u64, release: u64) -> u64 {
    let (run, m) = (mb.run, &mut *mb.metrics);
    if let Some(r) = st.resync.as_mut() {
        if resync_before(r, mb.task, t - run.period_ns, m) {
            m.resync = Some(r.outcome());
            st.resync = None;
        }
    }
    let start = monotonic_ns();
    if let Some(l) = m.live {
        l.running_since_ns.store(release, Ordering::Relaxed);
    }
    deadline::step_begins(start);
    // A read that awaits its due sample may wait as long as the step can still end in time.
    clock::set_wait_limit_ns((release + run.deadline_ns).saturating_sub(run.budget_ns));
    mb.task.step(&Release {
        index: k,
        logical_ns: t,
        valid_from_ns: t + run.deadline_ns,
        period_ns: run.period_ns,
    });
    if let Some((at, spin)) = st.overrun {
        // The one release due at that time: a later incarnation (a restart) is spared.
        if t >= at && t - at < run.period_ns {
            inject_overrun(start, spin);
            st.overrun = None;
        }
    }
    deadline::step_ends();
    let end = monotonic_ns();
    record_release(m, run, t, release, start, end);
    checkpoint_after(mb.task, m, t);
    end
}

/// A restarted lane, before the release after `before`: a sibling's state after that release
/// makes this release compute what the sibling computes; taken again until its own state is
/// found equal to the sibling's. True once the resync is finished.
fn resync_before(r: &mut Resync, task: &mut dyn Task, before: u64, m: &mut TaskMetrics) -> bool {
    if let Some(bytes) = r.before_release(before) {
        if task.restore(&mut StateIn::new(bytes)).is_ok() {
            m.restored_from_ns = Some(before);
        }
    }
    r.finished()
}

/// The injected overrun: busy past the work from `start` for `spin` ns, as a runaway
/// computation would be (a runaway, `spin = u64::MAX`, until the run stops).
fn inject_overrun(start: u64, spin: u64) {
    while monotonic_ns() < start.saturating_add(spin) && !STOP.load(Ordering::Relaxed) {
        std::hint::spin_loop();
    }
}

/// Counts one release at logical `t` (absolute `release`), stepped from `start` to `end`.
fn record_release(m: &mut TaskMetrics, run: &TaskRun, t: u64, release: u64, start: u64, end: u64) {
    // An early member of a group can end before its release: it met its deadline at once.
    let response = end.saturating_sub(release);
    m.releases += 1;
    m.jitter.record(start.saturating_sub(release));
    m.exec.record(end - start);
    m.response.record(response);
    if response > run.deadline_ns {
        m.misses += 1;
        m.first_miss_ns.get_or_insert(t);
        if m.miss_log.len() < m.miss_log.capacity() {
            m.miss_log.push((release, end));
        }
    }
    if response > run.period_ns {
        m.overruns += 1;
    }
    if let Some(l) = m.live {
        l.running_since_ns.store(0, Ordering::Relaxed);
        mirror_release(l, run, release, response);
    }
}

/// Writes the task's state after the release at logical `t` to its checkpoint page, if it has
/// one and the task keeps state.
fn checkpoint_after(task: &mut dyn Task, m: &mut TaskMetrics, t: u64) {
    let Some(c) = m.checkpoint else {
        return;
    };
    let mut buf = [0u8; crate::status::CHECKPOINT_BYTES];
    let mut out = StateOut::new(&mut buf);
    if task.checkpoint(&mut out) {
        if let Some(n) = out.len() {
            c.write(t, &buf[..n]);
        } else {
            // More state than a checkpoint page holds: said in the report, not retried.
            m.checkpoint_overflow = true;
            m.checkpoint = None;
        }
    } else {
        // A stateless task: no buffer to fill at its later releases.
        m.checkpoint = None;
    }
}

/// The first releases of an incarnation (a fresh process faulting its pages in, mapping its
/// peers' segments) do not count toward an overrun.
const OVERRUN_GRACE_RELEASES: u64 = 10;

/// One release into the task's live slot: relaxed stores and one atomic read of the launcher's
/// stall record for the core, nothing more.
#[inline]
fn mirror_release(l: &crate::status::TaskSlot, run: &TaskRun, release: u64, response: u64) {
    use crate::status::bump;
    l.record_response(release, response);
    if response > run.deadline_ns {
        bump(&l.misses, 1);
        let stalled = crate::status::core_stalled_within(
            run.core,
            (release, release + response),
            monitor::PERIOD_NS,
            &run.core_reservations,
        );
        if response - stalled <= run.deadline_ns {
            // The platform's miss, not the task's (it would have met its deadline without the
            // stalled time, the report's rule): it neither makes nor breaks a run.
            bump(&l.platform_misses, 1);
        } else if l.releases.load(Ordering::Relaxed) > OVERRUN_GRACE_RELEASES {
            bump(&l.consecutive_misses, 1);
            let run_len = l.consecutive_misses.load(Ordering::Relaxed);
            if run_len > l.longest_miss_run.load(Ordering::Relaxed) {
                l.longest_miss_run.store(run_len, Ordering::Relaxed);
            }
        }
    } else {
        l.consecutive_misses.store(0, Ordering::Relaxed);
    }
    if response > run.period_ns {
        bump(&l.overruns, 1);
    }
}

/// Applies affinity and SCHED_FIFO for the calling thread, degrading where the machine forbids
/// them. Each is recorded separately in the returned status; the launcher says once, before the
/// run, which privileges this machine gives ([`rt::Privileges::probe`]), and the report says
/// `"realtime": false` when any is missing.
pub fn enter_realtime(run: &TaskRun) -> Result<RtStatus, String> {
    let mut st = RtStatus {
        memory_locked: run.memory_locked,
        ..Default::default()
    };
    if run.background {
        // Never at real-time priority: it takes only what the periodic tasks leave.
        if run.try_realtime {
            st.pinned = rt::pin_to_core(run.core);
        }
        rt::set_background();
    } else if run.try_realtime {
        st.pinned = if run.policy == Policy::Deadline {
            // A reservation is pinned by its core's partition, never by affinity.
            match cpuset::join(run.core) {
                Ok(()) => true,
                Err(e) => {
                    eprintln!(
                        "skybus: task `{}`: not in CPU {}'s partition ({e}): it runs at SCHED_FIFO",
                        run.name, run.core
                    );
                    rt::pin_to_core(run.core)
                }
            }
        } else {
            rt::pin_to_core(run.core)
        };
        let fifo = rt::set_fifo(run.priority);
        st.fifo = fifo.is_ok();
        // Memory is locked per process, by the service, once its tasks are built.
        if run.require_realtime && !(st.fifo && st.pinned) {
            return Err(format!(
                "task `{}`: realtime = \"require\" but SCHED_FIFO {} ({}), pinned to CPU {} {}",
                run.name,
                run.priority,
                match &fifo {
                    Ok(()) => "ok".to_string(),
                    Err(e) => e.to_string(),
                },
                run.core,
                if st.pinned { "ok" } else { "failed" }
            ));
        }
    }
    rt::prefault_stack(256 * 1024);
    Ok(st)
}

/// Task threads [`Executor::join`] left still tearing down (see [`teardown_unfinished`]).
static TEARDOWN_UNFINISHED: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// How many task threads were still tearing down their ports when their process's executor
/// was joined. Such a process must not run its exit-time destructors: one waiting on a lock
/// that a half-torn-down port holds would keep it alive past its logical end.
pub fn teardown_unfinished() -> usize {
    TEARDOWN_UNFINISHED.load(Ordering::Relaxed)
}

/// How long [`Executor::join`] waits for task threads to tear down after their outcomes.
pub const TEARDOWN_WAIT: std::time::Duration = std::time::Duration::from_secs(2);

/// Result of one task thread.
pub struct TaskOutcome {
    /// Timing counters and histograms.
    pub metrics: TaskMetrics,
    /// Per-port counters (samples, rejections, losses).
    pub ports: Vec<crate::bus::PortReport>,
    /// The task's own counters ([`Task::counters`]).
    pub counters: Vec<(String, u64)>,
    /// The task's own histograms ([`Task::histograms`]).
    pub histograms: Vec<(String, crate::metrics::LatencyHistogram)>,
    /// What the task had to say ([`Task::notes`]).
    pub notes: Vec<String>,
}

/// How a built task thread runs.
pub enum Go {
    /// Released on the timeline, in real time.
    Timeline(Timeline),
}

/// A factory that builds a task inside its thread.
pub type TaskFactory = Box<dyn FnOnce() -> Result<Box<dyn Task>, String> + Send>;

/// The task threads of one process, between "built" and "finished".
pub struct Executor {
    starts: Vec<mpsc::Sender<Go>>,
    handles: Vec<std::thread::JoinHandle<()>>,
    /// Each thread's outcome, sent before it tears its task down: a teardown that hangs (an
    /// iceoryx2 port's drop, a peer's segment) cannot take the task's metrics with it.
    outcomes: Vec<mpsc::Receiver<Result<TaskOutcome, String>>>,
}

/// A task built in its thread, waiting for the timeline.
struct Built {
    run: TaskRun,
    task: Box<dyn Task>,
    live: Option<&'static crate::status::TaskSlot>,
    checkpoint: Option<&'static crate::status::CheckpointPage>,
    restored: Option<u64>,
}

/// Builds one task in the calling thread: claims its live slot (the ports its factory opens
/// count for it), builds it, and resumes it from a predecessor's checkpoint.
fn build_task(run: TaskRun, factory: TaskFactory) -> Result<Built, String> {
    let live = crate::status::claim_task(&crate::status::TaskIdentity {
        name: &run.name,
        period_ns: run.period_ns,
        deadline_ns: run.deadline_ns,
        core: run.core,
        priority: run.priority,
        budget_ns: run.budget_ns,
    });
    let mut task = factory()?;
    let checkpoint = crate::status::checkpoint_page(&run.name);
    let restored = if run.cold {
        None
    } else {
        resume(&run, task.as_mut(), checkpoint)
    };
    Ok(Built {
        run,
        task,
        live,
        checkpoint,
        restored,
    })
}

/// One thread — one task, or a task group's members in their order: enter real time, build
/// each task, say ready (once per task), then fly their releases on the timeline it is given
/// and deliver each outcome (before the tasks and their ports are torn down).
fn task_thread(
    tasks: Vec<(TaskRun, TaskFactory)>,
    ready_tx: &mpsc::Sender<Result<(), String>>,
    start_rx: &mpsc::Receiver<Go>,
    out_tx: &[mpsc::Sender<Result<TaskOutcome, String>>],
) -> Result<(), String> {
    let fail = |e: String| {
        let _ = ready_tx.send(Err(e.clone()));
        e
    };
    let rt = enter_realtime(&tasks[0].0).map_err(fail)?;
    let mut built = Vec::with_capacity(tasks.len());
    for (run, factory) in tasks {
        built.push(build_task(run, factory).map_err(fail)?);
        let _ = ready_tx.send(Ok(()));
    }
    let Go::Timeline(tl) = start_rx
        .recv()
        .map_err(|_| "executor dropped before start".to_string())?;
    let mut metrics: Vec<TaskMetrics> = built.iter().map(|b| prepared_metrics(b, rt)).collect();
    for b in &mut built {
        b.task.connect();
    }
    clock::sleep_until(tl.epoch_ns.saturating_sub(WARM_UP_LEAD_NS));
    for b in &mut built {
        b.task.warm_up();
    }
    let lone = built.len() == 1;
    if lone && built[0].run.policy == Policy::Deadline && !built[0].run.background && rt.pinned {
        // Built and warmed at SCHED_FIFO; the reservation starts with the releases.
        metrics[0].rt.deadline = reserve(&built[0].run, built[0].live);
        if let Some(l) = built[0].live {
            l.rt_bits
                .fetch_or((metrics[0].rt.deadline as u64) << 2, Ordering::Relaxed);
        }
    }
    {
        let mut members: Vec<Member<'_>> = built
            .iter_mut()
            .zip(metrics.iter_mut())
            .map(|(b, m)| Member {
                task: b.task.as_mut(),
                run: &b.run,
                metrics: m,
            })
            .collect();
        run_group(&mut members, &tl);
    }
    deadline::release();
    rt::set_normal();
    for ((b, m), tx) in built.iter().zip(metrics).zip(out_tx) {
        let outcome = TaskOutcome {
            metrics: m,
            ports: b.task.ports(),
            counters: b
                .task
                .counters()
                .into_iter()
                .map(|(k, v)| (k.to_string(), v))
                .collect(),
            histograms: b.task.histograms(),
            notes: b.task.notes(),
        };
        // Deliver first, then tear the tasks (and their ports) down.
        let _ = tx.send(Ok(outcome));
    }
    drop(built);
    Ok(())
}

/// A built task's metrics before its first release: its slot, checkpoint and siblings.
fn prepared_metrics(b: &Built, rt: RtStatus) -> TaskMetrics {
    let mut metrics = TaskMetrics::new(&b.run.name, rt);
    // SAFETY: gettid has no preconditions; this is the task's thread.
    metrics.tid = unsafe { libc::gettid() } as u64;
    metrics.live = b.live;
    if let Some(l) = b.live {
        l.rt_bits
            .store(rt.fifo as u64 | (rt.pinned as u64) << 1, Ordering::Relaxed);
    }
    metrics.checkpoint = b.checkpoint;
    metrics.restored_from_ns = b.restored;
    metrics.siblings = b
        .run
        .resync_from
        .iter()
        .filter_map(|(s, t)| crate::status::sibling_checkpoint(s, t))
        .collect();
    metrics
}

/// The task's SCHED_DEADLINE reservation: whether the kernel took it (if not, it is said once
/// and the task stays at SCHED_FIFO).
fn reserve(run: &TaskRun, live: Option<&'static crate::status::TaskSlot>) -> bool {
    match deadline::reserve(
        run.budget_ns,
        run.deadline_ns,
        run.core,
        live.map(|l| &l.budget_overruns),
    ) {
        Ok(()) => true,
        Err(e) => {
            eprintln!(
                "skybus: task `{}`: no SCHED_DEADLINE reservation ({e}; runtime {} µs, deadline {} µs, period {} µs): it runs at SCHED_FIFO {}",
                run.name,
                run.budget_ns / 1000,
                run.deadline_ns / 1000,
                run.period_ns / 1000,
                run.priority
            );
            false
        }
    }
}

/// Restores `task` from a predecessor's last checkpoint, if it died: the logical time it
/// resumes from (a checkpoint it cannot read is said, and the task starts from nothing).
fn resume(
    run: &TaskRun,
    task: &mut dyn Task,
    checkpoint: Option<&'static crate::status::CheckpointPage>,
) -> Option<u64> {
    let (at, bytes) = checkpoint.and_then(|c| c.latest())?;
    match task.restore(&mut StateIn::new(&bytes)) {
        Ok(()) => Some(at),
        Err(e) => {
            eprintln!(
                "skybus: task `{}`: its checkpoint of logical {:.3} s was not restored: {e}; starting from nothing",
                run.name,
                at as f64 * 1e-9
            );
            None
        }
    }
}

impl Executor {
    /// Spawns one thread per entry of `threads` (a task, or a task group's members in their
    /// order), builds each task inside its thread and waits until all are built (or one
    /// failed). The threads then wait for [`Executor::start`].
    pub fn spawn(threads: Vec<Vec<(TaskRun, TaskFactory)>>) -> Result<Self, String> {
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
        let mut starts = Vec::new();
        let mut handles = Vec::new();
        let mut outcomes = Vec::new();
        let n: usize = threads.iter().map(Vec::len).sum();
        for tasks in threads.into_iter().filter(|t| !t.is_empty()) {
            let (start_tx, start_rx) = mpsc::channel::<Go>();
            let (out_tx, out_rx): (Vec<_>, Vec<_>) = tasks
                .iter()
                .map(|_| mpsc::channel::<Result<TaskOutcome, String>>())
                .unzip();
            let ready_tx = ready_tx.clone();
            let h = std::thread::Builder::new()
                .name(tasks[0].0.name.clone())
                .stack_size(1024 * 1024)
                .spawn(move || {
                    if let Err(e) = task_thread(tasks, &ready_tx, &start_rx, &out_tx) {
                        for tx in &out_tx {
                            let _ = tx.send(Err(e.clone()));
                        }
                    }
                })
                .map_err(|e| format!("cannot spawn task thread: {e}"))?;
            starts.push(start_tx);
            handles.push(h);
            outcomes.extend(out_rx);
        }
        drop(ready_tx);
        for _ in 0..n {
            match ready_rx.recv() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    STOP.store(true, Ordering::Relaxed);
                    return Err(e);
                }
                Err(_) => return Err("a task thread died during start-up".into()),
            }
        }
        Ok(Self {
            starts,
            handles,
            outcomes,
        })
    }

    /// Releases every task on the timeline.
    pub fn start(&self, tl: Timeline) {
        for s in &self.starts {
            let _ = s.send(Go::Timeline(tl));
        }
    }

    /// Every task's outcome, in spawn order (the members of a group in their order). Waits for each thread's outcome, then for its
    /// teardown at most [`TEARDOWN_WAIT`]: a thread still tearing down after that is left to the
    /// process's exit, and its outcome is kept.
    pub fn join(self) -> Vec<Result<TaskOutcome, String>> {
        drop(self.starts);
        let results: Vec<_> = self
            .outcomes
            .iter()
            .map(|rx| {
                rx.recv()
                    .unwrap_or_else(|_| Err("task thread panicked".into()))
            })
            .collect();
        let until = std::time::Instant::now() + TEARDOWN_WAIT;
        for h in self.handles {
            while !h.is_finished() && std::time::Instant::now() < until {
                std::thread::sleep(std::time::Duration::from_millis(1));
            }
            if h.is_finished() {
                let _ = h.join();
            } else {
                TEARDOWN_UNFINISHED.fetch_add(1, Ordering::Relaxed);
            }
        }
        results
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Count(u64, Vec<u64>);
    impl Task for Count {
        fn step(&mut self, r: &Release) {
            self.0 += 1;
            if self.1.len() < self.1.capacity() {
                self.1.push(r.logical_ns);
            }
        }
    }

    fn run(period_ns: u64, offset_ns: u64) -> TaskRun {
        TaskRun {
            offset_ns,
            ..TaskRun::unprivileged("t", period_ns)
        }
    }

    #[test]
    fn releases_follow_the_logical_timeline() {
        let r = run(2_000_000, 500_000);
        // Far enough ahead that a stalled start-up still makes the first release.
        let epoch = monotonic_ns() + 50_000_000;
        let tl = Timeline {
            epoch_ns: epoch,
            end_ns: 20_000_000,
        };
        let mut task = Count(0, Vec::with_capacity(16));
        let mut m = TaskMetrics::default();
        run_releases(&mut task, &r, &tl, &mut m);
        // t = 0.5, 2.5, …, 18.5 ms: every release ran or, if the host stalled us past a whole
        // period, was counted as skipped; none ran off the grid.
        assert_eq!(task.0 + m.skipped + m.late_start, 10);
        assert_eq!(m.releases, task.0);
        assert_eq!(m.jitter.len(), task.0);
        assert!(task
            .1
            .iter()
            .all(|&t| t >= 500_000 && (t - 500_000) % 2_000_000 == 0));
        assert!(task.1.windows(2).all(|w| w[0] < w[1]));
    }

    /// A release that overruns far past the logical end skips only the releases the timeline
    /// still had (a stall of the host must not count releases that never existed).
    struct Stall;
    impl Task for Stall {
        fn step(&mut self, _: &Release) {
            std::thread::sleep(std::time::Duration::from_millis(30));
        }
    }

    #[test]
    fn skipped_releases_stop_at_the_logical_end() {
        let r = run(2_000_000, 0);
        let tl = Timeline {
            epoch_ns: monotonic_ns() + 50_000_000,
            end_ns: 10_000_000,
        };
        let mut m = TaskMetrics::default();
        run_releases(&mut Stall, &r, &tl, &mut m);
        assert_eq!(m.releases + m.skipped + m.late_start, 5, "{m:?}");
        assert!(m.releases >= 1 && m.misses >= 1);
    }

    /// A member of a group: when (CLOCK_MONOTONIC) and on which thread each release ran.
    struct Probe(Vec<(u64, u64, std::thread::ThreadId)>);
    impl Task for Probe {
        fn step(&mut self, r: &Release) {
            if self.0.len() < self.0.capacity() {
                self.0
                    .push((r.logical_ns, monotonic_ns(), std::thread::current().id()));
            }
        }
    }

    /// One thread steps the group's members in order each round; a member that waits for its
    /// release never starts before it, an early one follows its predecessor at once.
    #[test]
    fn a_group_steps_its_members_in_order_on_one_thread() {
        let ms = 1_000_000;
        let runs = [
            run(20 * ms, 0),
            TaskRun {
                name: "b".into(),
                ..run(20 * ms, ms)
            },
            TaskRun {
                name: "c".into(),
                early: true,
                ..run(20 * ms, 15 * ms)
            },
        ];
        let tl = Timeline {
            epoch_ns: monotonic_ns() + 50 * ms,
            end_ns: 200 * ms,
        };
        let mut probes: Vec<Probe> = (0..3).map(|_| Probe(Vec::with_capacity(16))).collect();
        let mut metrics: Vec<TaskMetrics> = (0..3).map(|_| TaskMetrics::default()).collect();
        let mut members: Vec<Member<'_>> = probes
            .iter_mut()
            .zip(&runs)
            .zip(metrics.iter_mut())
            .map(|((p, r), m)| Member {
                task: p,
                run: r,
                metrics: m,
            })
            .collect();
        run_group(&mut members, &tl);
        let [a, b, c] = [&probes[0].0, &probes[1].0, &probes[2].0];
        let me = std::thread::current().id();
        assert!(a.iter().chain(b).chain(c).all(|x| x.2 == me));
        // Every round a member ran in is on the grid, in order, and the waiting member b never
        // started before its release.
        for (i, p) in [a, b, c].iter().enumerate() {
            assert_eq!(
                p.len() as u64 + metrics[i].skipped + metrics[i].late_start,
                10
            );
            assert!(p.iter().all(|x| (x.0 - runs[i].offset_ns) % (20 * ms) == 0));
        }
        assert!(b.iter().all(|x| x.1 >= tl.epoch_ns + x.0));
        for x in c {
            let round = x.0 / (20 * ms) * (20 * ms);
            let before = b.iter().find(|y| y.0 / (20 * ms) * (20 * ms) == round);
            assert!(
                before.is_none_or(|y| y.1 <= x.1),
                "c ran before b in its round"
            );
        }
        // c followed b at once in (at least) one round: 14 ms before its release. Only a stall
        // of 14 ms in every one of ten rounds could hide it.
        assert!(c.iter().any(|x| x.1 < tl.epoch_ns + x.0), "{c:?}");
        assert!(metrics[2].response.len() == c.len() as u64);
    }

    #[test]
    fn a_late_joiner_starts_at_a_future_release() {
        let r = run(1_000_000, 0);
        let now = monotonic_ns();
        let tl = Timeline {
            epoch_ns: now - 10_500_000,
            end_ns: u64::MAX,
        };
        let k = first_release_index(&r, &tl, now);
        assert_eq!(k, 11);
        assert!(tl.epoch_ns + k * r.period_ns >= now);
    }
}
