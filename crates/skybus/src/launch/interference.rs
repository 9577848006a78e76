//! Interference: a miss that another task's overrun caused is that task's, not the victim's.
//!
//! Under SCHED_FIFO a task that runs past its WCET budget takes the time of every task below
//! it on its core; the response-time analysis assumed it would not. So after a run each task's
//! *overruns* — the part of a release past its budget: `[release + budget, end]` for a release
//! that ended late, `[release + budget, next start]` for one that never ended (a runaway whose
//! process was killed) — are laid beside every other task's misses. A miss is **interference**
//! when the release would have met its deadline without the time that tasks above it on its
//! core spent past their budgets (and the time the platform stalled the core), and its culprit
//! is the highest-priority of them. Otherwise it stays the task's own. In a task group (one
//! thread, one priority) the members stepped before the victim are above it.
//!
//! Under the deadline policy the kernel throttles a reservation at its budget, so an overrun
//! there steals nothing; an overrun that ended within its own deadline is not in the miss log
//! and is not attributed (what it can steal is bounded by its deadline minus its budget).

use crate::config::Plan;
use crate::report::ServiceMetrics;

/// A task's release past its budget: the time it took beyond what the analysis assumed.
#[derive(Debug, Clone, PartialEq)]
pub struct Overrun {
    /// `service/task`.
    pub culprit: String,
    /// Its core and SCHED_FIFO priority.
    pub core: usize,
    /// Its priority.
    pub priority: i32,
    /// Its position in its task group (0 outside one).
    pub position: usize,
    /// CLOCK_MONOTONIC span past its budget.
    pub from_ns: u64,
    /// End of the span.
    pub to_ns: u64,
}

/// Every task's overruns in a run whose logical 0 was at `epoch_ns` and that lasted `end_ns`.
pub fn overruns(
    plan: &Plan,
    metrics: &[ServiceMetrics],
    epoch_ns: u64,
    end_ns: u64,
) -> Vec<Overrun> {
    let mut v = Vec::new();
    for (s, t) in plan.deployment.tasks() {
        let Some(a) = plan.assignment(&s.name, &t.name) else {
            continue;
        };
        let budget = t.wcet_us * 1000;
        let position = crate::config::group::position(s, &t.name).map_or(0, |(_, p)| p);
        let mut incarnations: Vec<(u32, &crate::report::TaskRecord)> = metrics
            .iter()
            .filter(|m| m.service == s.name)
            .flat_map(|m| m.tasks.iter().map(move |r| (m.incarnation, r)))
            .filter(|(_, r)| r.name == t.name)
            .collect();
        incarnations.sort_by_key(|(i, _)| *i);
        let mut push = |from: u64, to: u64| {
            if to > from {
                v.push(Overrun {
                    culprit: format!("{}/{}", s.name, t.name),
                    core: a.core,
                    priority: a.priority,
                    position,
                    from_ns: from,
                    to_ns: to,
                });
            }
        };
        for (k, (_, r)) in incarnations.iter().enumerate() {
            for &(release, end) in &r.miss_log {
                push(release + budget, end);
            }
            if let Some(since) = r.unfinished_since_ns {
                // It never ended: it ran until its process was replaced (the next incarnation's
                // first release) or the run ended.
                let until = incarnations
                    .get(k + 1)
                    .map_or(epoch_ns + end_ns, |(_, next)| {
                        epoch_ns + t.offset_us * 1000 + next.late_start * t.period_us * 1000
                    });
                push(since + budget, until);
            }
        }
    }
    v
}

/// The victim's side: how many of its misses (with the releases skipped after them) others'
/// overruns explain, and who caused them.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Interference {
    /// Misses and skipped releases explained by others' overruns.
    pub misses: u64,
    /// The culprits, each once, in order of first harm.
    pub culprits: Vec<String>,
}

/// The task whose misses are classified.
pub struct Victim<'a> {
    /// `service/task`.
    pub name: &'a str,
    /// Its core.
    pub core: usize,
    /// Its priority.
    pub priority: i32,
    /// Its position in its task group (0 outside one).
    pub position: usize,
    /// Its relative deadline.
    pub deadline_ns: u64,
    /// Its period.
    pub period_ns: u64,
}

/// Classifies the victim's `miss_log` against `overruns`; `stalled(from, to)` is the time the
/// platform stalled its core then (a miss the platform alone explains is not counted here).
pub fn interference(
    overruns: &[Overrun],
    victim: &Victim,
    miss_log: &[(u64, u64)],
    stalled: impl Fn(u64, u64) -> u64,
) -> Interference {
    let mut out = Interference::default();
    for &(release, end) in miss_log {
        let response = end.saturating_sub(release);
        let stall = stalled(release, end);
        if response.saturating_sub(stall) <= victim.deadline_ns {
            continue; // the platform's
        }
        let above: Vec<&Overrun> = overruns
            .iter()
            .filter(|o| {
                o.core == victim.core
                    && above_on_its_core(o, victim)
                    && o.culprit != victim.name
                    && o.from_ns < end
                    && o.to_ns > release
            })
            .collect();
        let stolen = union_within(&above, release, end);
        if response.saturating_sub(stall).saturating_sub(stolen) > victim.deadline_ns {
            continue; // its own
        }
        out.misses += 1 + super::collect::skipped_after(release, end, victim.period_ns);
        if let Some(c) = above.iter().max_by_key(|o| o.priority) {
            if !out.culprits.contains(&c.culprit) {
                out.culprits.push(c.culprit.clone());
            }
        }
    }
    out
}

/// The overrun's task runs before the victim on their core: at a higher priority, or at the
/// same one (a priority on a core is one task or one group) earlier in the group.
fn above_on_its_core(o: &Overrun, victim: &Victim) -> bool {
    (o.priority, std::cmp::Reverse(o.position))
        > (victim.priority, std::cmp::Reverse(victim.position))
}

/// Length of the union of the overruns' spans within `[from, to]`.
fn union_within(spans: &[&Overrun], from: u64, to: u64) -> u64 {
    let mut v: Vec<(u64, u64)> = spans
        .iter()
        .map(|o| (o.from_ns.max(from), o.to_ns.min(to)))
        .filter(|(a, b)| b > a)
        .collect();
    v.sort_unstable();
    let (mut total, mut reach) = (0, from);
    for (a, b) in v {
        let a = a.max(reach);
        if b > a {
            total += b - a;
            reach = b;
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;
    const MS: u64 = 1_000_000;

    fn filter(from: u64, to: u64) -> Overrun {
        Overrun {
            culprit: "gyro-filter/filter".into(),
            core: 0,
            priority: 80,
            position: 0,
            from_ns: from,
            to_ns: to,
        }
    }

    fn autopilot() -> Victim<'static> {
        Victim {
            name: "roll-autopilot/autopilot",
            core: 0,
            priority: 70,
            position: 0,
            deadline_ns: 10 * MS,
            period_ns: 10 * MS,
        }
    }

    /// A 400 ms overrun above: the victim's late release and the releases it skipped are the
    /// filter's; a miss of its own outside the overrun stays its own; the same overrun on
    /// another core, or below the victim, explains nothing.
    #[test]
    fn an_overrun_above_explains_the_misses_it_covers_and_no_others() {
        let o = [filter(3_000 * MS, 3_400 * MS)];
        let log = [(3_000 * MS, 3_405 * MS), (5_000 * MS, 5_030 * MS)];
        let i = interference(&o, &autopilot(), &log, |_, _| 0);
        // The late release, and the 39 releases skipped after it.
        assert_eq!(i.misses, 1 + skipped(3_000 * MS, 3_405 * MS, 10 * MS));
        assert_eq!(i.culprits, vec!["gyro-filter/filter".to_string()]);
        let mut other_core = filter(3_000 * MS, 3_400 * MS);
        other_core.core = 1;
        assert_eq!(
            interference(&[other_core], &autopilot(), &log, |_, _| 0).misses,
            0
        );
        let mut below = filter(3_000 * MS, 3_400 * MS);
        below.priority = 60;
        assert_eq!(
            interference(&[below], &autopilot(), &log, |_, _| 0).misses,
            0
        );
    }

    /// In a task group, a member stepped earlier on the thread is above the victim; a later one
    /// is not.
    #[test]
    fn an_earlier_member_of_the_victims_group_is_above_it() {
        let log = [(3_000 * MS, 3_405 * MS)];
        let mut victim = autopilot();
        victim.priority = 80;
        victim.position = 1;
        let mut earlier = filter(3_000 * MS, 3_400 * MS);
        assert_eq!(
            interference(&[earlier.clone()], &victim, &log, |_, _| 0).misses,
            1 + skipped(3_000 * MS, 3_405 * MS, 10 * MS)
        );
        earlier.position = 2;
        assert_eq!(interference(&[earlier], &victim, &log, |_, _| 0).misses, 0);
    }

    /// A miss that the overrun only partly explains (it would still have been late) stays the
    /// victim's own; a miss the platform alone explains is left to the platform's count.
    #[test]
    fn a_miss_later_than_the_overrun_explains_is_the_victims_own() {
        let o = [filter(3_000 * MS, 3_005 * MS)];
        let i = interference(&o, &autopilot(), &[(3_000 * MS, 3_030 * MS)], |_, _| 0);
        assert_eq!(i, Interference::default());
        let i = interference(&o, &autopilot(), &[(3_000 * MS, 3_012 * MS)], |_, _| 3 * MS);
        assert_eq!(i.misses, 0, "the platform's, counted there");
    }

    /// Two overlapping overruns are counted once.
    #[test]
    fn overlapping_overruns_are_a_union() {
        let a = filter(0, 10 * MS);
        let b = filter(5 * MS, 12 * MS);
        assert_eq!(union_within(&[&a, &b], 0, 20 * MS), 12 * MS);
        assert_eq!(union_within(&[&a, &b], 6 * MS, 8 * MS), 2 * MS);
    }

    fn skipped(release: u64, end: u64, period: u64) -> u64 {
        super::super::collect::skipped_after(release, end, period)
    }
}
