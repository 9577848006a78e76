//! Admission and the plan: the schedulability analysis of a deployment, the refusal of what
//! cannot meet its deadlines, and the per-task assignments that go into the [`Plan`].

pub use crate::config::{Assignment, Plan};
use crate::config::{Deployment, LoadedDeployment};
use crate::sched::{analyse, PriorityRange, SchedError, Schedule, TaskSpec as SchedTask};

/// Runs the schedulability analysis of a deployment over its cores and maps the analysis' core
/// indices back to CPU ids.
pub fn schedule(d: &Deployment) -> Result<Schedule, SchedError> {
    let tasks: Vec<SchedTask> = d
        .tasks()
        .filter(|(_, t)| !t.is_background())
        .map(|(s, t)| SchedTask {
            name: t.name.clone(),
            service: s.name.clone(),
            period_ns: t.period_us * 1000,
            deadline_ns: t.deadline_us() * 1000,
            wcet_ns: t.wcet_us * 1000,
            offset_ns: t.offset_us * 1000,
            core: t.core.map(|cpu| {
                d.cores
                    .iter()
                    .position(|&c| c == cpu)
                    .expect("validated core")
            }),
            group: crate::config::group::position(s, &t.name)
                .map(|(group, position)| crate::sched::GroupPlace { group, position }),
        })
        .collect();
    let prio = PriorityRange {
        highest: d.exec.priority_highest,
        lowest: d.exec.priority_lowest,
    };
    let mut s = analyse(&tasks, d.cores.len(), prio)?;
    for c in &mut s.cores {
        c.core = d.cores[c.core];
        for t in &mut c.tasks {
            t.core = d.cores[t.core];
        }
    }
    Ok(s)
}

/// Why a deployment may not run.
#[derive(Debug, thiserror::Error)]
pub enum RefusalError {
    /// A bundle refused its section (e.g. bank commands the aircraft cannot fly).
    #[error("{file}: deployment refused: {message}; fix: {fix}")]
    Bundle {
        /// The deployment file.
        file: String,
        /// What is wrong.
        message: String,
        /// What would pass.
        fix: String,
    },
    /// The schedule could not be analysed.
    #[error("{file}: schedule: {source}")]
    Sched {
        /// The deployment file.
        file: String,
        /// Why.
        source: SchedError,
    },
    /// A core's SCHED_DEADLINE reservations fail partitioned EDF or the kernel's bandwidth.
    #[error("{file}: deployment refused: policy deadline on CPU {core}: {failure}; lower the WCET budgets, lengthen periods or deadlines, or move tasks to another core")]
    Deadline {
        /// The deployment file.
        file: String,
        /// The CPU.
        core: usize,
        /// What fails.
        failure: crate::sched::edf::EdfFailure,
    },
    /// A SCHED_FIFO task cannot meet its deadline under a core's reservations (which preempt
    /// every SCHED_FIFO thread).
    #[error("{file}: deployment refused: task `{task}` at SCHED_FIFO on CPU {core} cannot meet its deadline under the core's SCHED_DEADLINE reservations: worst-case response {response_us:.1} µs beyond {deadline_us:.1} µs")]
    UnderReservations {
        /// The deployment file.
        file: String,
        /// The task.
        task: String,
        /// Its CPU.
        core: usize,
        /// Its response-time bound with the reservations as top-priority interference.
        response_us: f64,
        /// Its deadline.
        deadline_us: f64,
    },
    /// A task's worst-case response time exceeds its deadline.
    #[error(
        "{file}: deployment refused: task `{task}` (service `{service}`) on CPU {core} cannot meet its deadline: \
worst-case response time {response_us} µs exceeds the deadline {deadline_us} µs (WCET budget {wcet_us} µs, period {period_us} µs, \
priority {priority}); lower the WCET budgets, lengthen periods, or move tasks to another core"
    )]
    Unschedulable {
        /// The deployment file.
        file: String,
        /// The task.
        task: String,
        /// Its service.
        service: String,
        /// Its CPU.
        core: usize,
        /// Its worst-case response time (`unbounded` when the core is overloaded).
        response_us: String,
        /// Its deadline.
        deadline_us: f64,
        /// Its WCET budget.
        wcet_us: f64,
        /// Its period.
        period_us: f64,
        /// Its priority.
        priority: i32,
    },
}

/// Analyses `loaded` and refuses it if any deadline can be missed, or if one of its bundles
/// refused it when it was loaded (the flight bundle: an autopilot design or bank commands the
/// aircraft cannot fly).
pub fn admit(loaded: &LoadedDeployment) -> Result<Schedule, RefusalError> {
    if let Some(r) = loaded.refusals.first() {
        return Err(RefusalError::Bundle {
            file: r.file.clone(),
            message: r.message.clone(),
            fix: r.fix.clone(),
        });
    }
    let s = schedule(&loaded.deployment).map_err(|source| RefusalError::Sched {
        file: loaded.origin.clone(),
        source,
    })?;
    if let Some(t) = s.first_failure() {
        let response_us = match t.wcrt_ns {
            Some(r) => format!("{:.1}", r as f64 / 1000.0),
            None => format!("at least {:.1}", t.response_bound_ns as f64 / 1000.0),
        };
        return Err(RefusalError::Unschedulable {
            file: loaded.origin.clone(),
            task: t.name.clone(),
            service: t.service.clone(),
            core: t.core,
            response_us,
            deadline_us: t.deadline_ns as f64 / 1000.0,
            wcet_us: t.wcet_ns as f64 / 1000.0,
            period_us: t.period_ns as f64 / 1000.0,
            priority: t.priority,
        });
    }
    deadline_admission(
        &loaded.deployment,
        &s,
        crate::sched::edf::KernelLimit::of_this_kernel(),
    )
    .map_err(|e| e.refusal(&loaded.origin))?;
    Ok(s)
}

/// One core's SCHED_DEADLINE reservations, as `check` analysed them.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReservedCore {
    /// The CPU.
    pub core: usize,
    /// Its reservations' tasks, in the schedule's order, and last its platform monitor.
    pub tasks: Vec<String>,
    /// Σ runtime/period.
    pub bandwidth: f64,
    /// What the kernel admits per core.
    pub limit: f64,
}

/// Why [`deadline_admission`] refuses (without the file name).
#[derive(Debug)]
pub enum ReservationRefusal {
    /// See [`RefusalError::Deadline`].
    Edf(usize, crate::sched::edf::EdfFailure),
    /// See [`RefusalError::UnderReservations`].
    Fifo {
        /// The task.
        task: String,
        /// Its CPU.
        core: usize,
        /// Its response bound, ns.
        response_ns: u64,
        /// Its deadline, ns.
        deadline_ns: u64,
    },
}

impl ReservationRefusal {
    fn refusal(self, file: &str) -> RefusalError {
        match self {
            ReservationRefusal::Edf(core, failure) => RefusalError::Deadline {
                file: file.into(),
                core,
                failure,
            },
            ReservationRefusal::Fifo {
                task,
                core,
                response_ns,
                deadline_ns,
            } => RefusalError::UnderReservations {
                file: file.into(),
                task,
                core,
                response_us: response_ns as f64 / 1000.0,
                deadline_us: deadline_ns as f64 / 1000.0,
            },
        }
    }
}

/// The deadline policy's admission, per core: the reservations (runtime = WCET budget) pass
/// the kernel's bandwidth `limit` and partitioned EDF's processor-demand test, and every
/// SCHED_FIFO task left on the core still meets its deadline with the reservations as
/// interference above every priority. Empty when no service uses the policy.
pub fn deadline_admission(
    d: &Deployment,
    s: &Schedule,
    limit: crate::sched::edf::KernelLimit,
) -> Result<Vec<ReservedCore>, ReservationRefusal> {
    use crate::sched::edf::{check_core, utilisation, Reservation};
    let reserved = |service: &str| {
        d.services
            .iter()
            .find(|x| x.name == service)
            .is_some_and(|x| d.policy_of(x) == crate::config::Policy::Deadline)
    };
    let mut out = Vec::new();
    for c in &s.cores {
        let (dl, fifo): (Vec<_>, Vec<_>) = c.tasks.iter().partition(|t| reserved(&t.service));
        if dl.is_empty() {
            continue;
        }
        // The core's platform monitor is a reservation too (exec::monitor).
        let monitor = Reservation {
            runtime_ns: crate::exec::monitor::MONITOR_RUNTIME_NS,
            deadline_ns: crate::exec::monitor::PERIOD_NS,
            period_ns: crate::exec::monitor::PERIOD_NS,
        };
        let set: Vec<Reservation> = dl
            .iter()
            // What the kernel enforces: `runtime` per deadline (exec::deadline::reserve), which
            // is also all a runaway can take.
            .map(|t| Reservation {
                runtime_ns: t.wcet_ns,
                deadline_ns: t.deadline_ns,
                period_ns: t.deadline_ns,
            })
            .chain([monitor])
            .collect();
        check_core(&set, limit.per_core()).map_err(|f| ReservationRefusal::Edf(c.core, f))?;
        fifo_under_reservations(&set, &fifo, c.core)?;
        out.push(ReservedCore {
            core: c.core,
            tasks: dl
                .iter()
                .map(|t| t.name.clone())
                .chain(["(platform monitor)".to_string()])
                .collect(),
            bandwidth: utilisation(&set),
            limit: limit.per_core(),
        });
    }
    Ok(out)
}

/// The FIFO tasks `fifo` of core `core`, in priority order, each analysed under the core's
/// reservations `set` and the FIFO tasks above it.
fn fifo_under_reservations(
    set: &[crate::sched::edf::Reservation],
    fifo: &[&crate::sched::TaskVerdict],
    core: usize,
) -> Result<(), ReservationRefusal> {
    use crate::sched::{response_time, Interferer, ResponseTime};
    let mut higher: Vec<Interferer> = set
        .iter()
        .map(|r| Interferer {
            wcet_ns: r.runtime_ns,
            period_ns: r.period_ns,
        })
        .collect();
    for (i, t) in fifo.iter().enumerate() {
        // A group's member also waits for the members stepped before it on its thread.
        if let ResponseTime::DeadlineExceeded(r) =
            response_time(t.wcet_before_ns + t.wcet_ns, t.deadline_ns, &higher)
        {
            return Err(ReservationRefusal::Fifo {
                task: t.name.clone(),
                core,
                response_ns: r,
                deadline_ns: t.deadline_ns,
            });
        }
        // A group interferes below it as one task, once its last member is counted.
        let group_goes_on = t.group.is_some()
            && fifo.get(i + 1).is_some_and(|n| {
                n.group.as_ref().map(|g| &g.group) == t.group.as_ref().map(|g| &g.group)
            });
        if !group_goes_on {
            higher.push(Interferer {
                wcet_ns: t.wcet_before_ns + t.wcet_ns,
                period_ns: t.period_ns,
            });
        }
    }
    Ok(())
}

/// The per-task assignments of an admitted schedule.
/// Background tasks run at SCHED_OTHER: priority 0, on their core (or the first one).
pub fn assignments(s: &Schedule, d: &Deployment) -> Vec<Assignment> {
    let periodic = s.tasks().map(|t| Assignment {
        service: t.service.clone(),
        task: t.name.clone(),
        core: t.core,
        priority: t.priority,
    });
    let background = d
        .tasks()
        .filter(|(_, t)| t.is_background())
        .map(|(s, t)| Assignment {
            service: s.name.clone(),
            task: t.name.clone(),
            core: t.core.unwrap_or(d.cores[0]),
            priority: 0,
        });
    periodic.chain(background).collect()
}

/// Each `[[chain]]`'s data age and measured-latency interval (see [`ChainInterval`](crate::report::ChainInterval)): the
/// writers of its topics are the stages, every reader of its last topic a consumer (the interval
/// covers them all). `None` for a chain whose stages are not all periodic tasks.
/// A periodic task's timing as a chain stage (none for a background task or an unknown one).
pub fn chain_stage(
    d: &Deployment,
    service: &str,
    task: &str,
) -> Option<crate::sched::chain::Stage> {
    let t = d.find_task(service, task)?;
    (!t.is_background()).then(|| crate::sched::chain::Stage {
        period_ns: t.period_us * 1000,
        offset_ns: t.offset_us * 1000,
        let_ns: t.deadline_us() * 1000,
    })
}

/// Every chain's data-age interval by the timeline of `schedule` (none: the chain is not a path).
pub fn chain_intervals(
    d: &crate::config::Deployment,
    catalog: &crate::config::Catalog,
    schedule: &Schedule,
) -> Vec<(String, Option<crate::report::ChainInterval>)> {
    use crate::sched::chain::data_age;
    let topics = d.topics(catalog);
    let stage = |service: &str, task: &str| chain_stage(d, service, task);
    let wcrt =
        |task: &str| schedule.verdict(task).and_then(|v| v.wcrt_ns).unwrap_or(0) as f64 / 1000.0;
    d.chains
        .iter()
        .map(|c| {
            let interval = (|| {
                if c.remote {
                    return None;
                }
                let mut stages = Vec::new();
                for t in &c.topics {
                    let info = topics.get(t)?;
                    if info.external {
                        return None;
                    }
                    stages.push(stage(&info.writer.0, &info.writer.1)?);
                }
                let last = topics.get(c.topics.last()?)?;
                let sensor = &topics.get(c.topics.first()?)?.writer.1;
                let mut out: Option<crate::report::ChainInterval> = None;
                for (rs, rt) in &last.readers {
                    let (lo, hi) = data_age(&stages, &stage(rs, rt)?)?;
                    let (lo, hi) = (lo as f64 / 1000.0, hi as f64 / 1000.0);
                    // A consumer stepped early in its task group reads up to that much sooner.
                    let early = d
                        .services
                        .iter()
                        .find(|s| s.name == *rs)
                        .map_or(0, |s| crate::config::group::advance_us(s, rt))
                        as f64;
                    let i = crate::report::ChainInterval {
                        age_min_us: lo,
                        age_max_us: hi,
                        bound_min_us: (lo - wcrt(sensor) - early).max(0.0),
                        bound_max_us: hi + wcrt(rt),
                    };
                    out = Some(match out {
                        None => i,
                        Some(o) => crate::report::ChainInterval {
                            age_min_us: o.age_min_us.min(i.age_min_us),
                            age_max_us: o.age_max_us.max(i.age_max_us),
                            bound_min_us: o.bound_min_us.min(i.bound_min_us),
                            bound_max_us: o.bound_max_us.max(i.bound_max_us),
                        },
                    });
                }
                out
            })();
            (c.name.clone(), interval)
        })
        .collect()
}
