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
    #[error("{file}: deployment refused: {message}; fix: {fix}")]
    Bundle {
        file: String,
        message: String,
        fix: String,
    },
    #[error("{file}: schedule: {source}")]
    Sched { file: String, source: SchedError },
    #[error(
        "{file}: deployment refused: task `{task}` (service `{service}`) on CPU {core} cannot meet its deadline: \
worst-case response time {response_us} µs exceeds the deadline {deadline_us} µs (WCET budget {wcet_us} µs, period {period_us} µs, \
priority {priority}); lower the WCET budgets, lengthen periods, or move tasks to another core"
    )]
    Unschedulable {
        file: String,
        task: String,
        service: String,
        core: usize,
        response_us: String,
        deadline_us: f64,
        wcet_us: f64,
        period_us: f64,
        priority: i32,
    },
}

/// Analyses `loaded` and refuses it if any deadline can be missed, or if its bundle refuses it
/// (the flight bundle: an autopilot design or bank commands the aircraft cannot fly).
pub fn admit(loaded: &LoadedDeployment) -> Result<Schedule, RefusalError> {
    loaded
        .bundle
        .admit(loaded)
        .map_err(|r| RefusalError::Bundle {
            file: r.file,
            message: r.message,
            fix: r.fix,
        })?;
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
    Ok(s)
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

/// Each `[[chain]]`'s data age and measured-latency interval (see [`ChainInterval`]): the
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
                    let i = crate::report::ChainInterval {
                        age_min_us: lo,
                        age_max_us: hi,
                        bound_min_us: (lo - wcrt(sensor)).max(0.0),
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
