//! Schedulability analysis for skybus task sets.
//!
//! # Scheduling model
//!
//! skybus runs every periodic task as a `SCHED_FIFO` thread pinned to one
//! core, so the analysis assumes exactly that:
//!
//! * **Fixed-priority preemptive** scheduling on each core. Priorities are
//!   machine-wide *per core*: tasks of different processes that share a core
//!   compete in one priority order, so priorities are assigned over all the
//!   tasks on a core, not per process.
//! * **Partitioned** multiprocessing: a task never migrates. Pinned tasks
//!   ([`TaskSpec::core`] = `Some(c)`) stay where they are told; unpinned ones
//!   are placed by first-fit decreasing utilisation, with exact response-time
//!   analysis as the admission test (see [`analyse`]).
//! * **Constrained deadlines** (`C ≤ D ≤ T`). Under the Logical Execution
//!   Time (LET) model the deadline *is* the LET: outputs are published at
//!   release + D, so a job is correct iff it finishes by D, and D is what the
//!   response time is checked against.
//! * **Deadline-monotonic** priority order: shorter relative deadline ⇒
//!   higher priority. With implicit deadlines (D = T) this is exactly
//!   rate-monotonic; with D < T it is the optimal fixed-priority ordering
//!   (Leung & Whitehead), i.e. the natural generalisation of RM. Ties are
//!   broken by period, then by task name, so the result is deterministic.
//! * **Offsets are ignored** in the response-time analysis. RTA assumes the
//!   critical instant (every task released at the same time), which is the
//!   worst case for any set of offsets, so the computed bound is pessimistic
//!   and therefore safe. Offsets are still carried into the verdicts.
//! * Blocking, release jitter and kernel overheads are not modelled; fold
//!   them into the WCET budget.
//! * **Task groups** ([`TaskSpec::group`]): the members of a group are one
//!   thread, stepped in their order each period. The group takes one
//!   priority level (that of its most urgent member) and is placed as one
//!   unit; to lower priorities it interferes as one task of C = Σ C_i. Member
//!   j's response is bounded by the RTA of `Σ_{i ≤ j} C_i` (the members before
//!   it and itself, all taken as released with it), checked against its own
//!   deadline. Rounds do not overlap (each member's LET ends within the
//!   group's period, `config::group`), so no earlier round adds to it.
//!
//! The response time of task *i* is the least fixed point of
//! `R = C_i + Σ_{j ∈ hp(i)} ⌈R / T_j⌉ · C_j` (Joseph & Pandya; Audsley et
//! al.), iterated from `R = C_i` in exact integer arithmetic (u128) and
//! abandoned as soon as `R > D_i`. The Liu–Layland bound `n(2^{1/n} − 1)` is
//! reported for information only: it is a sufficient test for D = T and says
//! nothing definite for D < T, so the verdicts come from RTA alone.
//!
//! # Example
//!
//! ```
//! use skybus::sched::{analyse, PriorityRange, TaskSpec};
//!
//! let ms = 1_000_000;
//! let task = |name: &str, c: u64, t: u64| TaskSpec {
//!     name: name.into(),
//!     service: "demo".into(),
//!     period_ns: t * ms,
//!     deadline_ns: t * ms,
//!     wcet_ns: c * ms,
//!     offset_ns: 0,
//!     core: Some(0),
//!     group: None,
//! };
//! let tasks = [task("fast", 1, 4), task("mid", 2, 6), task("slow", 3, 12)];
//! let schedule = analyse(&tasks, 1, PriorityRange { highest: 80, lowest: 10 }).unwrap();
//!
//! assert!(schedule.is_schedulable());
//! let slow = schedule.verdict("slow").unwrap();
//! assert_eq!(slow.wcrt_ns, Some(10 * ms));
//! assert_eq!(schedule.verdict("fast").unwrap().priority, 80);
//! println!("{schedule}");
//! ```

pub mod chain;
pub mod edf;

use std::cmp::Ordering;
use std::collections::HashSet;
use std::fmt;

use serde::Serialize;
use thiserror::Error;

/// One periodic task as the analysis sees it. Times in nanoseconds.
#[derive(Clone, Debug, Serialize)]
pub struct TaskSpec {
    /// Unique across the whole task set (verdicts are looked up by name).
    pub name: String,
    /// Owning service/process; informational, priorities ignore it.
    pub service: String,
    /// Release period T (> 0).
    pub period_ns: u64,
    /// Relative deadline D, which is also the LET (0 < D ≤ T).
    pub deadline_ns: u64,
    /// Worst-case execution time C (0 < C ≤ D).
    pub wcet_ns: u64,
    /// Release offset; ignored by RTA (critical instant is the safe worst case).
    pub offset_ns: u64,
    /// `Some(c)` pins to core `c`; `None` lets the partitioner choose.
    pub core: Option<usize>,
    /// The task group it belongs to, if any (members share a period and a core).
    pub group: Option<GroupPlace>,
}

/// A task's place in its task group: one thread steps the group's members in `position` order.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct GroupPlace {
    /// The group's name, unique in the task set.
    pub group: String,
    /// 0 for the member stepped first.
    pub position: usize,
}

/// The band of `SCHED_FIFO` priorities the analysis may hand out, e.g. 80
/// down to 10. Each core uses it independently, starting at `highest`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct PriorityRange {
    /// Priority given to the most urgent task on each core.
    pub highest: i32,
    /// Lowest priority that may be assigned (inclusive).
    pub lowest: i32,
}

impl PriorityRange {
    /// Number of distinct priority levels, i.e. the most tasks one core can hold.
    /// Zero when the range is inverted.
    pub fn levels(&self) -> usize {
        let span = i64::from(self.highest) - i64::from(self.lowest);
        if span < 0 {
            0
        } else {
            (span + 1) as usize
        }
    }
}

/// Result of the analysis: every task placed on a core, with its priority and
/// response-time verdict.
#[derive(Clone, Debug, Serialize)]
pub struct Schedule {
    /// One entry per core, `cores[c].core == c`, including empty cores.
    pub cores: Vec<CoreAnalysis>,
    /// Priority band the priorities were drawn from.
    pub priorities: PriorityRange,
    /// LCM of all periods; `None` for an empty set or on u64 overflow.
    pub hyperperiod_ns: Option<u64>,
}

/// Analysis of the tasks sharing one core.
#[derive(Clone, Debug, Serialize)]
pub struct CoreAnalysis {
    /// The core's CPU index.
    pub core: usize,
    /// Σ C/T over the core's tasks.
    pub utilisation: f64,
    /// Liu–Layland bound n(2^{1/n} − 1) for this core's task count (1.0 when empty).
    pub liu_layland_bound: f64,
    /// `utilisation ≤ liu_layland_bound`: sufficient (not necessary) for D = T
    /// only; informational, the verdicts come from RTA.
    pub within_liu_layland: bool,
    /// Every task on this core meets its deadline.
    pub schedulable: bool,
    /// Tasks in priority order, most urgent first.
    pub tasks: Vec<TaskVerdict>,
}

/// Priority, placement and response-time verdict of one task.
#[derive(Clone, Debug, Serialize)]
pub struct TaskVerdict {
    /// The task's name.
    pub name: String,
    /// Its service.
    pub service: String,
    /// The core it is placed on.
    pub core: usize,
    /// `SCHED_FIFO` priority; higher = more urgent.
    pub priority: i32,
    /// Period T.
    pub period_ns: u64,
    /// Relative deadline D.
    pub deadline_ns: u64,
    /// WCET C.
    pub wcet_ns: u64,
    /// Release offset (not used by the RTA).
    pub offset_ns: u64,
    /// Worst-case response time; `None` when the iteration passed the deadline.
    pub wcrt_ns: Option<u64>,
    /// Last value of the RTA iteration: the WCRT when schedulable, otherwise
    /// the first iterate that exceeded the deadline (a lower bound on the
    /// true response time; saturates at `u64::MAX`).
    pub response_bound_ns: u64,
    /// `wcrt_ns ≤ deadline_ns`.
    pub schedulable: bool,
    /// Its task group, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub group: Option<GroupPlace>,
    /// The WCET budgets of the group's members stepped before it (0 outside a group): its
    /// thread runs them first, so its response bound includes them.
    pub wcet_before_ns: u64,
}

/// Why a task set could not be analysed or partitioned. A set that *can* be
/// analysed but misses deadlines is not an error: see [`Schedule::first_failure`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum SchedError {
    /// There are no cores (`n_cores = 0`).
    #[error("no cores to schedule on (n_cores = 0)")]
    NoCores,
    /// The priority band is inverted.
    #[error("invalid priority range: highest {highest} is below lowest {lowest}")]
    InvalidPriorityRange {
        /// The band's highest priority.
        highest: i32,
        /// The band's lowest priority.
        lowest: i32,
    },
    /// A task's period is 0.
    #[error("task '{task}': period is 0 ns")]
    ZeroPeriod {
        /// The task.
        task: String,
    },
    /// A task's WCET is 0.
    #[error("task '{task}': WCET is 0 ns")]
    ZeroWcet {
        /// The task.
        task: String,
    },
    /// A task's deadline is 0.
    #[error("task '{task}': deadline is 0 ns")]
    ZeroDeadline {
        /// The task.
        task: String,
    },
    /// A task's deadline is longer than its period (only constrained deadlines are analysed).
    #[error("task '{task}': deadline {deadline_ns} ns exceeds period {period_ns} ns (only constrained deadlines are supported)")]
    DeadlineExceedsPeriod {
        /// The task.
        task: String,
        /// Its deadline.
        deadline_ns: u64,
        /// Its period.
        period_ns: u64,
    },
    /// A task's WCET is longer than its deadline.
    #[error("task '{task}': WCET {wcet_ns} ns exceeds deadline {deadline_ns} ns")]
    WcetExceedsDeadline {
        /// The task.
        task: String,
        /// Its WCET.
        wcet_ns: u64,
        /// Its deadline.
        deadline_ns: u64,
    },
    /// Two tasks have the same name.
    #[error("duplicate task name '{task}'")]
    DuplicateTask {
        /// The name.
        task: String,
    },
    /// A task is pinned to a core that does not exist.
    #[error("task '{task}' is pinned to core {core} but only {n_cores} core(s) exist")]
    CoreOutOfRange {
        /// The task.
        task: String,
        /// The core it is pinned to.
        core: usize,
        /// Cores available.
        n_cores: usize,
    },
    /// More tasks are pinned to a core than the band has priority levels.
    #[error(
        "core {core} has {tasks} pinned tasks but only {levels} priority level(s) are available"
    )]
    TooManyTasks {
        /// The core.
        core: usize,
        /// Tasks pinned to it.
        tasks: usize,
        /// Priority levels in the band.
        levels: usize,
    },
    /// Members of one task group differ in period or core.
    #[error("task '{task}' differs from task '{other}' of its group '{group}' in period or core (a group is one thread)")]
    GroupMismatch {
        /// The task.
        task: String,
        /// The group's first member.
        other: String,
        /// The group.
        group: String,
    },
    /// An unpinned task fits on no core without a deadline miss or running out of levels.
    #[error("task '{task}' (C = {wcet_ns} ns, T = {period_ns} ns, D = {deadline_ns} ns) fits on none of {n_cores} core(s) without a deadline miss or running out of priority levels")]
    Unplaceable {
        /// The task.
        task: String,
        /// Its WCET.
        wcet_ns: u64,
        /// Its period.
        period_ns: u64,
        /// Its deadline.
        deadline_ns: u64,
        /// Cores available.
        n_cores: usize,
    },
}

/// A higher-priority task as it interferes in the RTA recurrence.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Interferer {
    /// Its WCET C_j.
    pub wcet_ns: u64,
    /// Its period T_j.
    pub period_ns: u64,
}

/// Outcome of one response-time iteration.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ResponseTime {
    /// Fixed point reached at or before the deadline: this is the WCRT.
    Converged(u64),
    /// The iterate exceeded the deadline; carries that iterate (saturated).
    DeadlineExceeded(u64),
}

impl ResponseTime {
    /// The last iterate, whichever way the iteration ended.
    pub fn bound_ns(self) -> u64 {
        match self {
            ResponseTime::Converged(r) | ResponseTime::DeadlineExceeded(r) => r,
        }
    }
}

/// Exact response-time analysis for one task.
///
/// Iterates `R = C + Σ ⌈R/T_j⌉·C_j` from `R = C` in u128 (no floats, no
/// overflow: `R ≤ D ≤ u64::MAX` before each step) and stops at the first
/// fixed point or as soon as `R > deadline_ns`. The iterates are
/// non-decreasing and bounded by D, so it always terminates. An interferer
/// with period 0 would mean unbounded interference and yields
/// `DeadlineExceeded(u64::MAX)`.
pub fn response_time(wcet_ns: u64, deadline_ns: u64, higher: &[Interferer]) -> ResponseTime {
    if higher.iter().any(|j| j.period_ns == 0) {
        return ResponseTime::DeadlineExceeded(u64::MAX);
    }
    let c = u128::from(wcet_ns);
    let d = u128::from(deadline_ns);
    let mut r = c;
    loop {
        if r > d {
            return ResponseTime::DeadlineExceeded(u64::try_from(r).unwrap_or(u64::MAX));
        }
        let next = higher.iter().fold(c, |acc, j| {
            let releases = r.div_ceil(u128::from(j.period_ns));
            acc.saturating_add(releases * u128::from(j.wcet_ns))
        });
        if next == r {
            // r ≤ d ≤ u64::MAX here.
            return ResponseTime::Converged(r as u64);
        }
        r = next;
    }
}

/// Liu–Layland utilisation bound `n(2^{1/n} − 1)`; 1.0 for `n = 0`
/// (an empty core trivially passes).
pub fn liu_layland_bound(n: usize) -> f64 {
    if n == 0 {
        return 1.0;
    }
    let n = n as f64;
    n * (2f64.powf(1.0 / n) - 1.0)
}

/// LCM of `periods`. `None` when there are none, when one is 0, or when the
/// LCM does not fit in u64.
pub fn hyperperiod<I: IntoIterator<Item = u64>>(periods: I) -> Option<u64> {
    let mut acc: Option<u64> = None;
    for p in periods {
        if p == 0 {
            return None;
        }
        acc = Some(match acc {
            None => p,
            Some(l) => (l / gcd(l, p)).checked_mul(p)?,
        });
    }
    acc
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// Deadline-monotonic order: `Less` = more urgent. Ties on deadline go to the
/// shorter period (so D = T is exactly RM), then to the name, which is unique,
/// making the order total and the result independent of input order.
fn urgency(a: &TaskSpec, b: &TaskSpec) -> Ordering {
    a.deadline_ns
        .cmp(&b.deadline_ns)
        .then(a.period_ns.cmp(&b.period_ns))
        .then_with(|| a.name.cmp(&b.name))
}

fn validate(tasks: &[TaskSpec], n_cores: usize, prio: PriorityRange) -> Result<(), SchedError> {
    if n_cores == 0 {
        return Err(SchedError::NoCores);
    }
    if prio.levels() == 0 {
        return Err(SchedError::InvalidPriorityRange {
            highest: prio.highest,
            lowest: prio.lowest,
        });
    }
    let mut seen = HashSet::new();
    for t in tasks {
        let task = || t.name.clone();
        if t.period_ns == 0 {
            return Err(SchedError::ZeroPeriod { task: task() });
        }
        if t.wcet_ns == 0 {
            return Err(SchedError::ZeroWcet { task: task() });
        }
        if t.deadline_ns == 0 {
            return Err(SchedError::ZeroDeadline { task: task() });
        }
        if t.deadline_ns > t.period_ns {
            return Err(SchedError::DeadlineExceedsPeriod {
                task: task(),
                deadline_ns: t.deadline_ns,
                period_ns: t.period_ns,
            });
        }
        if t.wcet_ns > t.deadline_ns {
            return Err(SchedError::WcetExceedsDeadline {
                task: task(),
                wcet_ns: t.wcet_ns,
                deadline_ns: t.deadline_ns,
            });
        }
        if !seen.insert(t.name.as_str()) {
            return Err(SchedError::DuplicateTask { task: task() });
        }
        if let Some(g) = &t.group {
            let first = tasks
                .iter()
                .find(|o| o.group.as_ref().is_some_and(|x| x.group == g.group))
                .expect("t itself");
            if first.period_ns != t.period_ns || first.core != t.core {
                return Err(SchedError::GroupMismatch {
                    task: task(),
                    other: first.name.clone(),
                    group: g.group.clone(),
                });
            }
        }
        if let Some(core) = t.core {
            if core >= n_cores {
                return Err(SchedError::CoreOutOfRange {
                    task: task(),
                    core,
                    n_cores,
                });
            }
        }
    }
    Ok(())
}

/// What takes one priority level and one core: a task, or a task group's members in their order.
type Unit<'a> = Vec<&'a TaskSpec>;

/// The task set as units: ungrouped tasks alone, each group's members together, in position
/// order. Units keep the order of their first task in `tasks`.
fn units(tasks: &[TaskSpec]) -> Vec<Unit<'_>> {
    let mut out: Vec<Unit<'_>> = Vec::new();
    for t in tasks {
        match &t.group {
            None => out.push(vec![t]),
            Some(g) => {
                let same = |u: &Unit<'_>| u[0].group.as_ref().is_some_and(|x| x.group == g.group);
                match out.iter_mut().find(|u| same(u)) {
                    Some(u) => u.push(t),
                    None => out.push(vec![t]),
                }
            }
        }
    }
    for u in &mut out {
        u.sort_by_key(|t| t.group.as_ref().map_or(0, |g| g.position));
    }
    out
}

/// A unit's place in the deadline-monotonic order: that of its most urgent member.
fn most_urgent<'a>(u: &Unit<'a>) -> &'a TaskSpec {
    u.iter()
        .copied()
        .min_by(|a, b| urgency(a, b))
        .expect("a unit has a task")
}

/// Assigns priorities and runs RTA for the units on one core.
/// Caller guarantees `members.len() <= prio.levels()`.
fn analyse_core(core: usize, members: &[Unit<'_>], prio: PriorityRange) -> CoreAnalysis {
    let mut ordered: Vec<&Unit<'_>> = members.iter().collect();
    ordered.sort_by(|a, b| urgency(most_urgent(a), most_urgent(b)));

    let mut higher: Vec<Interferer> = Vec::with_capacity(ordered.len());
    let mut verdicts = Vec::new();
    for (rank, unit) in ordered.iter().enumerate() {
        let mut before = 0u64;
        for t in unit.iter() {
            let rt = response_time(before + t.wcet_ns, t.deadline_ns, &higher);
            let schedulable = matches!(rt, ResponseTime::Converged(_));
            verdicts.push(TaskVerdict {
                name: t.name.clone(),
                service: t.service.clone(),
                core,
                // rank < levels ≤ highest − lowest + 1, so this stays ≥ lowest.
                priority: (i64::from(prio.highest) - rank as i64) as i32,
                period_ns: t.period_ns,
                deadline_ns: t.deadline_ns,
                wcet_ns: t.wcet_ns,
                offset_ns: t.offset_ns,
                wcrt_ns: schedulable.then_some(rt.bound_ns()),
                response_bound_ns: rt.bound_ns(),
                schedulable,
                group: t.group.clone(),
                wcet_before_ns: before,
            });
            before += t.wcet_ns;
        }
        higher.push(Interferer {
            wcet_ns: before,
            period_ns: unit[0].period_ns,
        });
    }

    // (A float sum starts at −0.0: adding 0.0 makes an empty core's utilisation print as 0.)
    let utilisation: f64 = ordered
        .iter()
        .flat_map(|u| u.iter())
        .map(|t| t.wcet_ns as f64 / t.period_ns as f64)
        .sum::<f64>()
        + 0.0;
    let bound = liu_layland_bound(verdicts.len());
    CoreAnalysis {
        core,
        utilisation,
        liu_layland_bound: bound,
        within_liu_layland: utilisation <= bound,
        schedulable: verdicts.iter().all(|v| v.schedulable),
        tasks: verdicts,
    }
}

/// Exact comparison of a unit's Σ C / T, larger first, ties by its first task's name.
fn unit_by_utilisation_desc(a: &Unit<'_>, b: &Unit<'_>) -> Ordering {
    let c = |u: &Unit<'_>| u.iter().map(|t| t.wcet_ns).sum::<u64>();
    let ua = u128::from(c(a)) * u128::from(b[0].period_ns);
    let ub = u128::from(c(b)) * u128::from(a[0].period_ns);
    ub.cmp(&ua).then_with(|| a[0].name.cmp(&b[0].name))
}

/// Validates `tasks`, places them on `n_cores` cores, assigns deadline-monotonic
/// `SCHED_FIFO` priorities per core from `prio.highest` downward and runs exact
/// response-time analysis.
///
/// Placement: pinned tasks go to their core first (unconditionally — a miss
/// among them is reported in the verdicts, not as an error). Unpinned tasks are
/// then taken in decreasing utilisation (ties by name) and each goes to the
/// lowest-numbered core on which *every* task, old and new, still meets its
/// deadline and a priority level is free. If no core admits a task the whole
/// call fails with [`SchedError::Unplaceable`]. A task group is placed, and
/// takes a level, as one unit.
///
/// `Ok` therefore does not mean "schedulable": check
/// [`Schedule::is_schedulable`].
pub fn analyse(
    tasks: &[TaskSpec],
    n_cores: usize,
    prio: PriorityRange,
) -> Result<Schedule, SchedError> {
    validate(tasks, n_cores, prio)?;
    let levels = prio.levels();

    let all = units(tasks);
    let mut members: Vec<Vec<Unit<'_>>> = vec![Vec::new(); n_cores];
    for u in &all {
        if let Some(c) = u[0].core {
            members[c].push(u.clone());
        }
    }
    for (core, m) in members.iter().enumerate() {
        if m.len() > levels {
            return Err(SchedError::TooManyTasks {
                core,
                tasks: m.len(),
                levels,
            });
        }
    }

    let mut unpinned: Vec<&Unit<'_>> = all.iter().filter(|u| u[0].core.is_none()).collect();
    unpinned.sort_by(|a, b| unit_by_utilisation_desc(a, b));
    for u in unpinned {
        let admitted = (0..n_cores).find(|&c| {
            if members[c].len() >= levels {
                return false;
            }
            let mut trial = members[c].clone();
            trial.push(u.clone());
            analyse_core(c, &trial, prio).schedulable
        });
        match admitted {
            Some(c) => members[c].push(u.clone()),
            None => {
                let t = u
                    .iter()
                    .max_by_key(|t| t.wcet_ns)
                    .expect("a unit has a task");
                return Err(SchedError::Unplaceable {
                    task: t.name.clone(),
                    wcet_ns: t.wcet_ns,
                    period_ns: t.period_ns,
                    deadline_ns: t.deadline_ns,
                    n_cores,
                });
            }
        }
    }

    let cores = members
        .iter()
        .enumerate()
        .map(|(c, m)| analyse_core(c, m, prio))
        .collect();
    Ok(Schedule {
        cores,
        priorities: prio,
        hyperperiod_ns: hyperperiod(tasks.iter().map(|t| t.period_ns)),
    })
}

impl Schedule {
    /// Every task on every core meets its deadline.
    pub fn is_schedulable(&self) -> bool {
        self.cores.iter().all(|c| c.schedulable)
    }

    /// First deadline miss, by core then priority (most urgent first).
    pub fn first_failure(&self) -> Option<&TaskVerdict> {
        self.tasks().find(|v| !v.schedulable)
    }

    /// Verdict for the task named `task_name`.
    pub fn verdict(&self, task_name: &str) -> Option<&TaskVerdict> {
        self.tasks().find(|v| v.name == task_name)
    }

    /// All verdicts, by core then priority.
    pub fn tasks(&self) -> impl Iterator<Item = &TaskVerdict> {
        self.cores.iter().flat_map(|c| c.tasks.iter())
    }
}

/// Exact ns → µs with three decimals (no float rounding).
fn micros(ns: u64) -> String {
    format!("{}.{:03}", ns / 1000, ns % 1000)
}

impl fmt::Display for Schedule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let verdict = match self.first_failure() {
            None => "SCHEDULABLE".to_string(),
            Some(v) => format!(
                "NOT SCHEDULABLE (first miss: '{}' on core {})",
                v.name, v.core
            ),
        };
        let hyper = self
            .hyperperiod_ns
            .map_or_else(|| "n/a".to_string(), |h| format!("{} µs", micros(h)));
        writeln!(
            f,
            "schedule: {} core(s), priorities {}..{}, hyperperiod {hyper}: {verdict}",
            self.cores.len(),
            self.priorities.highest,
            self.priorities.lowest
        )?;

        let name_w = self
            .tasks()
            .map(|v| v.name.chars().count())
            .max()
            .unwrap_or(0)
            .max(4);
        let svc_w = self
            .tasks()
            .map(|v| v.service.chars().count())
            .max()
            .unwrap_or(0)
            .max(7);
        for core in &self.cores {
            writeln!(
                f,
                "core {}: {} task(s), U = {:.4} (LL bound {:.4}, {}), {}",
                core.core,
                core.tasks.len(),
                core.utilisation,
                core.liu_layland_bound,
                if core.within_liu_layland {
                    "within"
                } else {
                    "above"
                },
                if core.schedulable { "OK" } else { "MISS" },
            )?;
            if core.tasks.is_empty() {
                continue;
            }
            writeln!(
                f,
                "  {:<name_w$}  {:<svc_w$}  {:>4}  {:>14}  {:>14}  {:>15}  {:>14}  verdict",
                "task", "service", "prio", "period µs", "WCET µs", "WCRT µs", "deadline µs",
            )?;
            for v in &core.tasks {
                let wcrt = match v.wcrt_ns {
                    Some(r) => micros(r),
                    None => format!(">{}", micros(v.response_bound_ns)),
                };
                let group = v.group.as_ref().map_or(String::new(), |g| {
                    format!("  (group {}, step {})", g.group, g.position + 1)
                });
                writeln!(
                    f,
                    "  {:<name_w$}  {:<svc_w$}  {:>4}  {:>14}  {:>14}  {:>15}  {:>14}  {}{group}",
                    v.name,
                    v.service,
                    v.priority,
                    micros(v.period_ns),
                    micros(v.wcet_ns),
                    wcrt,
                    micros(v.deadline_ns),
                    if v.schedulable { "OK" } else { "MISS" },
                )?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const PRIO: PriorityRange = PriorityRange {
        highest: 80,
        lowest: 10,
    };

    /// Implicit-deadline task (D = T) in milliseconds.
    fn task(name: &str, c_ms: u64, t_ms: u64, core: Option<usize>) -> TaskSpec {
        TaskSpec {
            name: name.into(),
            service: format!("svc-{name}"),
            period_ns: t_ms * MS,
            deadline_ns: t_ms * MS,
            wcet_ns: c_ms * MS,
            offset_ns: 0,
            core,
            group: None,
        }
    }

    fn with_deadline(mut t: TaskSpec, d_ms: u64) -> TaskSpec {
        t.deadline_ns = d_ms * MS;
        t
    }

    #[test]
    fn an_empty_core_is_idle_not_negative() {
        let s = analyse(&[task("a", 1, 10, Some(0))], 2, PRIO).unwrap();
        let idle = &s.cores[1];
        assert!(idle.tasks.is_empty());
        assert!(idle.utilisation.is_sign_positive() && idle.utilisation == 0.0);
        assert!(
            format!("{s}").contains("core 1: 0 task(s), U = 0.0000"),
            "{s}"
        );
    }

    fn names(core: &CoreAnalysis) -> Vec<&str> {
        core.tasks.iter().map(|v| v.name.as_str()).collect()
    }

    // Classic set (C,T) = (1,4), (2,6), (3,12) ms, RM order a > b > c:
    // * a: R = 1 (no interference).
    // * b: R0 = 2 → 2 + ⌈2/4⌉·1 = 3 → 2 + ⌈3/4⌉·1 = 3. R = 3.
    // * c: R0 = 3 → 3 + ⌈3/4⌉·1 + ⌈3/6⌉·2 = 6
    //      → 3 + ⌈6/4⌉·1 + ⌈6/6⌉·2 = 7
    //      → 3 + ⌈7/4⌉·1 + ⌈7/6⌉·2 = 9
    //      → 3 + ⌈9/4⌉·1 + ⌈9/6⌉·2 = 10
    //      → 3 + ⌈10/4⌉·1 + ⌈10/6⌉·2 = 10. R = 10 ≤ 12.
    //
    // U = 1/4 + 2/6 + 3/12 = 0.8333 > LL(3) = 0.7798: RTA proves what LL cannot.
    #[test]
    fn classic_three_task_set() {
        let tasks = [
            task("c", 3, 12, Some(0)),
            task("a", 1, 4, Some(0)),
            task("b", 2, 6, Some(0)),
        ];
        let s = analyse(&tasks, 1, PRIO).unwrap();
        assert!(s.is_schedulable());
        assert!(s.first_failure().is_none());
        let core = &s.cores[0];
        assert_eq!(names(core), ["a", "b", "c"]);
        let wcrt: Vec<_> = core.tasks.iter().map(|v| v.wcrt_ns).collect();
        assert_eq!(wcrt, [Some(MS), Some(3 * MS), Some(10 * MS)]);
        assert_eq!(s.verdict("c").unwrap().response_bound_ns, 10 * MS);
        assert!((core.utilisation - 0.833_333_333).abs() < 1e-6);
        assert!((core.liu_layland_bound - 0.779_763_150).abs() < 1e-6);
        assert!(!core.within_liu_layland);
        assert_eq!(s.hyperperiod_ns, Some(12 * MS));
    }

    #[test]
    fn response_time_function_directly() {
        let hp = [
            Interferer {
                wcet_ns: 1,
                period_ns: 4,
            },
            Interferer {
                wcet_ns: 2,
                period_ns: 6,
            },
        ];
        assert_eq!(response_time(3, 12, &hp), ResponseTime::Converged(10));
        // Same task with D = 9: iterates 3, 6, 7, 9, 10 → 10 > 9.
        assert_eq!(response_time(3, 9, &hp), ResponseTime::DeadlineExceeded(10));
        assert_eq!(response_time(5, 5, &[]), ResponseTime::Converged(5));
        // Huge values must not overflow.
        let big = [Interferer {
            wcet_ns: u64::MAX / 2,
            period_ns: u64::MAX,
        }];
        assert_eq!(
            response_time(u64::MAX / 2, u64::MAX, &big),
            ResponseTime::Converged(u64::MAX / 2 * 2)
        );
        assert_eq!(
            response_time(
                1,
                1,
                &[Interferer {
                    wcet_ns: 1,
                    period_ns: 0
                }]
            ),
            ResponseTime::DeadlineExceeded(u64::MAX)
        );
    }

    /// (C,T) = (2,5), (4,7): U = 0.4 + 0.571 = 0.971 < 1, yet under fixed
    /// priorities 'slow' misses: R0 = 4 → 4 + ⌈4/5⌉·2 = 6 → 4 + ⌈6/5⌉·2 = 8 > 7.
    #[test]
    fn unschedulable_set_names_the_task() {
        let tasks = [task("fast", 2, 5, Some(0)), task("slow", 4, 7, Some(0))];
        let s = analyse(&tasks, 1, PRIO).unwrap();
        assert!(!s.is_schedulable());
        assert!(!s.cores[0].schedulable);
        let miss = s.first_failure().unwrap();
        assert_eq!(miss.name, "slow");
        assert!(!miss.schedulable);
        assert_eq!(miss.wcrt_ns, None);
        assert_eq!(miss.response_bound_ns, 8 * MS);
        assert_eq!(s.verdict("fast").unwrap().wcrt_ns, Some(2 * MS));
        let text = s.to_string();
        assert!(
            text.contains("NOT SCHEDULABLE (first miss: 'slow' on core 0)"),
            "{text}"
        );
        assert!(text.contains(">8000.000"), "{text}");
        assert!(text.contains("MISS"), "{text}");
    }

    #[test]
    fn utilisation_and_liu_layland_numbers() {
        assert_eq!(liu_layland_bound(0), 1.0);
        assert_eq!(liu_layland_bound(1), 1.0);
        assert!((liu_layland_bound(2) - 0.828_427_125).abs() < 1e-9); // 2(√2 − 1)
        assert!((liu_layland_bound(3) - 0.779_763_150).abs() < 1e-9);
        assert!((liu_layland_bound(1000) - std::f64::consts::LN_2).abs() < 1e-3);

        let tasks = [task("x", 1, 10, Some(0)), task("y", 2, 10, Some(0))];
        let s = analyse(&tasks, 2, PRIO).unwrap();
        assert!((s.cores[0].utilisation - 0.3).abs() < 1e-12);
        assert!(s.cores[0].within_liu_layland);
        assert_eq!(s.cores[1].utilisation, 0.0);
        assert!(s.cores[1].tasks.is_empty() && s.cores[1].schedulable);
    }

    /// Four unpinned tasks, all T = D = 10 ms, C = 6, 5, 4, 3 (FFD order a, b, c, d):
    /// * a → core 0.
    /// * b on core 0: R_b = 5 + 6 = 11 > 10 → core 1.
    /// * c on core 0: R_c = 4 + ⌈10/10⌉·6 = 10 ≤ 10 → core 0 (U = 1.0, exact RTA admits it).
    /// * d on core 0: R_d = 3 + 6 + 4 = 13 > 10; on core 1: R_d = 3 + 5 = 8 → core 1.
    #[test]
    fn partitions_four_unpinned_tasks_onto_two_cores() {
        let tasks = [
            task("d", 3, 10, None),
            task("b", 5, 10, None),
            task("c", 4, 10, None),
            task("a", 6, 10, None),
        ];
        let s = analyse(&tasks, 2, PRIO).unwrap();
        assert!(s.is_schedulable());
        assert_eq!(names(&s.cores[0]), ["a", "c"]);
        assert_eq!(names(&s.cores[1]), ["b", "d"]);
        assert_eq!(s.verdict("c").unwrap().wcrt_ns, Some(10 * MS));
        assert_eq!(s.verdict("d").unwrap().wcrt_ns, Some(8 * MS));
        assert_eq!(s.verdict("d").unwrap().core, 1);
        assert!((s.cores[0].utilisation - 1.0).abs() < 1e-12);
        // Each core numbers its own priorities from the top.
        assert_eq!(s.verdict("a").unwrap().priority, 80);
        assert_eq!(s.verdict("b").unwrap().priority, 80);
        assert_eq!(s.verdict("c").unwrap().priority, 79);
    }

    #[test]
    fn pinned_tasks_are_placed_first_and_respected() {
        // 'big' pinned to core 0 leaves no room there for 'u' (R = 5 + 6 > 10).
        let tasks = [task("u", 5, 10, None), task("big", 6, 10, Some(0))];
        let s = analyse(&tasks, 2, PRIO).unwrap();
        assert_eq!(s.verdict("big").unwrap().core, 0);
        assert_eq!(s.verdict("u").unwrap().core, 1);

        // A pinned overload is reported, not rejected; nothing unpinned joins it.
        let tasks = [
            task("p1", 6, 10, Some(0)),
            task("p2", 6, 10, Some(0)),
            task("u", 1, 100, None),
        ];
        let s = analyse(&tasks, 2, PRIO).unwrap();
        assert_eq!(s.first_failure().unwrap().name, "p2");
        assert_eq!(s.verdict("u").unwrap().core, 1);
    }

    #[test]
    fn unplaceable_task_is_an_error_naming_it() {
        let tasks = [
            task("t1", 6, 10, None),
            task("t2", 6, 10, None),
            task("t3", 6, 10, None),
        ];
        let err = analyse(&tasks, 2, PRIO).unwrap_err();
        assert!(matches!(&err, SchedError::Unplaceable { task, n_cores: 2, .. } if task == "t3"));
        assert!(err.to_string().contains("'t3'"), "{err}");
    }

    #[test]
    fn priorities_strictly_decrease_with_period() {
        let periods = [50, 3, 20, 7, 100, 12];
        let tasks: Vec<_> = periods
            .iter()
            .map(|&t| task(&format!("p{t}"), 0, t, Some(0)))
            .map(|mut t| {
                t.wcet_ns = 1000; // 1 µs: light enough to keep everything schedulable
                t
            })
            .collect();
        let s = analyse(&tasks, 1, PRIO).unwrap();
        let v = &s.cores[0].tasks;
        let expected_periods = [3, 7, 12, 20, 50, 100];
        for (i, verdict) in v.iter().enumerate() {
            assert_eq!(verdict.period_ns, expected_periods[i] * MS);
            assert_eq!(verdict.priority, 80 - i as i32);
        }
        assert!(v.windows(2).all(|w| w[0].priority > w[1].priority));
        assert!(s.is_schedulable());
    }

    #[test]
    fn deadline_monotonic_when_deadline_is_shorter_than_period() {
        // 'tight' has the longer period but the shorter deadline → higher priority.
        let tasks = [
            task("loose", 1, 10, Some(0)),
            with_deadline(task("tight", 1, 20, Some(0)), 5),
        ];
        let s = analyse(&tasks, 1, PRIO).unwrap();
        assert_eq!(names(&s.cores[0]), ["tight", "loose"]);
        assert_eq!(s.verdict("loose").unwrap().wcrt_ns, Some(2 * MS));
    }

    #[test]
    fn ties_are_broken_deterministically() {
        // Same deadline: shorter period first, then name; input order irrelevant.
        let base = [
            task("zeta", 1, 10, Some(0)),
            task("alpha", 1, 10, Some(0)),
            with_deadline(task("mid", 1, 20, Some(0)), 10),
            task("beta", 1, 10, Some(0)),
        ];
        let expected = ["alpha", "beta", "zeta", "mid"];
        let mut reversed = base.to_vec();
        reversed.reverse();
        for set in [base.to_vec(), reversed] {
            let s = analyse(&set, 1, PRIO).unwrap();
            assert_eq!(names(&s.cores[0]), expected);
            let prios: Vec<_> = s.cores[0].tasks.iter().map(|v| v.priority).collect();
            assert_eq!(prios, [80, 79, 78, 77]);
        }
        // Partitioning ties (equal utilisation) are broken by name too.
        let a = [task("q", 6, 10, None), task("p", 6, 10, None)];
        let mut b = a.to_vec();
        b.reverse();
        for set in [a.to_vec(), b] {
            let s = analyse(&set, 2, PRIO).unwrap();
            assert_eq!(s.verdict("p").unwrap().core, 0);
            assert_eq!(s.verdict("q").unwrap().core, 1);
        }
    }

    #[test]
    fn offsets_are_ignored_by_rta() {
        let mut b = task("b", 2, 6, Some(0));
        b.offset_ns = 3 * MS;
        let s = analyse(&[task("a", 1, 4, Some(0)), b], 1, PRIO).unwrap();
        let v = s.verdict("b").unwrap();
        assert_eq!(v.wcrt_ns, Some(3 * MS)); // same as with offset 0
        assert_eq!(v.offset_ns, 3 * MS);
    }

    #[test]
    fn invalid_inputs_are_rejected_with_names_and_numbers() {
        let run = |t: TaskSpec| analyse(&[t], 1, PRIO).unwrap_err();

        let mut t = task("zp", 1, 10, None);
        t.period_ns = 0;
        assert_eq!(run(t), SchedError::ZeroPeriod { task: "zp".into() });

        let mut t = task("zc", 1, 10, None);
        t.wcet_ns = 0;
        assert_eq!(run(t), SchedError::ZeroWcet { task: "zc".into() });

        let mut t = task("zd", 1, 10, None);
        t.deadline_ns = 0;
        assert_eq!(run(t), SchedError::ZeroDeadline { task: "zd".into() });

        let e = run(with_deadline(task("dt", 1, 10, None), 11));
        assert_eq!(
            e,
            SchedError::DeadlineExceedsPeriod {
                task: "dt".into(),
                deadline_ns: 11 * MS,
                period_ns: 10 * MS
            }
        );
        let msg = e.to_string();
        assert!(
            msg.contains("'dt'") && msg.contains("11000000") && msg.contains("10000000"),
            "{msg}"
        );

        let e = run(with_deadline(task("cd", 5, 10, None), 4));
        assert_eq!(
            e,
            SchedError::WcetExceedsDeadline {
                task: "cd".into(),
                wcet_ns: 5 * MS,
                deadline_ns: 4 * MS
            }
        );
        assert!(e.to_string().contains("5000000"));

        let dup = [task("same", 1, 10, None), task("same", 1, 20, None)];
        assert_eq!(
            analyse(&dup, 1, PRIO).unwrap_err(),
            SchedError::DuplicateTask {
                task: "same".into()
            }
        );

        let e = analyse(&[task("far", 1, 10, Some(2))], 2, PRIO).unwrap_err();
        assert_eq!(
            e,
            SchedError::CoreOutOfRange {
                task: "far".into(),
                core: 2,
                n_cores: 2
            }
        );
        assert!(e.to_string().contains("'far'") && e.to_string().contains("core 2"));

        assert_eq!(analyse(&[], 0, PRIO).unwrap_err(), SchedError::NoCores);
        let inverted = PriorityRange {
            highest: 10,
            lowest: 80,
        };
        assert_eq!(
            analyse(&[], 1, inverted).unwrap_err(),
            SchedError::InvalidPriorityRange {
                highest: 10,
                lowest: 80
            }
        );
    }

    #[test]
    fn too_many_tasks_for_priority_levels() {
        let narrow = PriorityRange {
            highest: 11,
            lowest: 10,
        };
        assert_eq!(narrow.levels(), 2);
        let pinned = [
            task("a", 1, 100, Some(0)),
            task("b", 1, 100, Some(0)),
            task("c", 1, 100, Some(0)),
        ];
        assert_eq!(
            analyse(&pinned, 1, narrow).unwrap_err(),
            SchedError::TooManyTasks {
                core: 0,
                tasks: 3,
                levels: 2
            }
        );
        // Unpinned: the third task spills onto core 1 instead.
        let unpinned: Vec<_> = pinned
            .iter()
            .cloned()
            .map(|mut t| {
                t.core = None;
                t
            })
            .collect();
        let s = analyse(&unpinned, 2, narrow).unwrap();
        assert_eq!(s.cores[0].tasks.len(), 2);
        assert_eq!(s.cores[1].tasks.len(), 1);
        assert_eq!(s.verdict("b").unwrap().priority, 10);
        assert!(matches!(
            analyse(&unpinned, 1, narrow).unwrap_err(),
            SchedError::Unplaceable { task, .. } if task == "c"
        ));
    }

    #[test]
    fn hyperperiod_is_lcm_and_detects_overflow() {
        assert_eq!(hyperperiod([4, 6, 12]), Some(12));
        assert_eq!(hyperperiod([10 * MS, 25 * MS, 4 * MS]), Some(100 * MS));
        assert_eq!(hyperperiod([7]), Some(7));
        assert_eq!(hyperperiod(std::iter::empty()), None);
        assert_eq!(hyperperiod([5, 0]), None);
        assert_eq!(hyperperiod([u64::MAX, u64::MAX - 1]), None);
        assert_eq!(hyperperiod([u64::MAX, u64::MAX]), Some(u64::MAX));
    }

    #[test]
    fn display_shows_a_table_per_core() {
        let tasks = [task("nav", 1, 4, None), task("log", 2, 6, None)];
        let s = analyse(&tasks, 2, PRIO).unwrap();
        let text = s.to_string();
        assert!(
            text.starts_with(
                "schedule: 2 core(s), priorities 80..10, hyperperiod 12000.000 µs: SCHEDULABLE"
            ),
            "{text}"
        );
        assert!(
            text.contains("core 0:") && text.contains("core 1:"),
            "{text}"
        );
        assert!(text.contains("LL bound"), "{text}");
        let nav = text
            .lines()
            .find(|l| l.trim_start().starts_with("nav"))
            .unwrap();
        for cell in ["svc-nav", "80", "4000.000", "1000.000", "OK"] {
            assert!(nav.contains(cell), "{nav}");
        }
    }

    #[test]
    fn schedule_serialises() {
        let s = analyse(&[task("a", 1, 4, None)], 1, PRIO).unwrap();
        let json = serde_json::to_string(&s).unwrap();
        assert!(json.contains("\"wcrt_ns\":1000000"), "{json}");
        assert!(json.contains("\"liu_layland_bound\":1.0"), "{json}");
    }

    fn member(name: &str, c_ms: u64, d_ms: u64, position: usize, core: Option<usize>) -> TaskSpec {
        let mut t = with_deadline(task(name, c_ms, 10, core), d_ms);
        t.service = "svc".into();
        t.group = Some(GroupPlace {
            group: "svc/g".into(),
            position,
        });
        t
    }

    /// A group is one thread: one priority (its most urgent member's place), each member's
    /// response over the budgets stepped before it, and one interferer of Σ C below it.
    #[test]
    fn a_group_takes_one_priority_and_its_members_wait_for_each_other() {
        let tasks = [
            task("x", 2, 6, Some(0)),
            member("g0", 1, 10, 0, Some(0)),
            member("g1", 2, 4, 1, Some(0)),
        ];
        let s = analyse(&tasks, 1, PRIO).unwrap();
        let (g0, g1, x) = (
            s.verdict("g0").unwrap(),
            s.verdict("g1").unwrap(),
            s.verdict("x").unwrap(),
        );
        assert_eq!((g0.priority, g1.priority, x.priority), (80, 80, 79));
        assert_eq!((g0.wcrt_ns, g1.wcrt_ns), (Some(MS), Some(3 * MS)));
        assert_eq!((g0.wcet_before_ns, g1.wcet_before_ns), (0, MS));
        // x waits for the whole group (C = 3 ms) once in 6 ms.
        assert_eq!(x.wcrt_ns, Some(5 * MS));
        assert_eq!(names(&s.cores[0]), ["g0", "g1", "x"]);
        // A longer first member makes the second miss, though it alone would fit.
        let tasks = [
            member("g0", 3, 10, 0, Some(0)),
            member("g1", 2, 4, 1, Some(0)),
        ];
        let s = analyse(&tasks, 1, PRIO).unwrap();
        assert!(!s.verdict("g1").unwrap().schedulable);
        assert_eq!(s.verdict("g1").unwrap().response_bound_ns, 5 * MS);
    }

    /// Unpinned, a group is placed as one unit and takes one level.
    #[test]
    fn a_group_is_placed_whole() {
        let tasks = [
            task("busy", 7, 10, Some(0)),
            member("g0", 1, 10, 0, None),
            member("g1", 2, 10, 1, None),
            member("g2", 1, 10, 2, None),
        ];
        // Only 2 levels: the group takes one.
        let prio = PriorityRange {
            highest: 80,
            lowest: 79,
        };
        let s = analyse(&tasks, 2, prio).unwrap();
        assert!(s.is_schedulable(), "{s}");
        // 7 + 4 > 10 on core 0: the whole group goes to core 1.
        assert_eq!(names(&s.cores[1]), ["g0", "g1", "g2"]);
        let mut split = tasks.clone();
        split[2].core = Some(1);
        assert!(matches!(
            analyse(&split, 2, PRIO),
            Err(SchedError::GroupMismatch { .. })
        ));
    }
}
pub mod align;
