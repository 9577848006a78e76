//! Task groups: tasks of one service with the same period on one core, run by one thread at one
//! wake-up per period instead of one per task.
//!
//! A group's round k releases its members at their own logical times `offset + k·period`, in
//! release order (offset, then deadline, then name). Every member keeps its own LET: it reads at
//! its own release and its outputs are visible from its own release + deadline, as if it had
//! its own thread. What the group saves is the wake-ups: a member whose every input is written
//! by an earlier member of its group is stepped right after its predecessor, even before its own
//! release time, because nothing it can read at its release can still change — its inputs'
//! only writer is this thread, and has run. Any other member waits for its release.
//!
//! At equal offsets, order does not change what a member reads: a producer's output of the same
//! round is visible only from its release + deadline, after the consumer's release.
//!
//! A round must end within the group's period (`offset − first offset + deadline ≤ period` for
//! every member), so rounds never overlap. The analysis (`crate::sched`) gives a group one
//! priority, and bounds a member's response by the budgets of the members before it and its own.

use super::{ConfigError, Policy, ServiceSpec, TaskSpec};

/// One group of a service, its members in execution order.
#[derive(Debug, Clone)]
pub struct TaskGroup<'a> {
    /// The group's name (unique in its service).
    pub name: &'a str,
    /// The members, in the order the group's thread steps them.
    pub members: Vec<GroupMember<'a>>,
}

/// One member of a [`TaskGroup`].
#[derive(Debug, Clone, Copy)]
pub struct GroupMember<'a> {
    /// The task.
    pub task: &'a TaskSpec,
    /// Stepped right after its predecessor, not at its release: it has inputs, and every one is
    /// written by an earlier member of the group.
    pub early: bool,
}

/// The groups of service `s`, each with its members in execution order; ungrouped tasks are in
/// none.
pub fn groups(s: &ServiceSpec) -> Vec<TaskGroup<'_>> {
    let mut names: Vec<&str> = Vec::new();
    for t in &s.tasks {
        if let Some(g) = t.group.as_deref() {
            if !names.contains(&g) {
                names.push(g);
            }
        }
    }
    names
        .into_iter()
        .map(|name| {
            let mut tasks: Vec<&TaskSpec> = s
                .tasks
                .iter()
                .filter(|t| t.group.as_deref() == Some(name))
                .collect();
            tasks.sort_by(|a, b| {
                a.offset_us
                    .cmp(&b.offset_us)
                    .then(a.deadline_us().cmp(&b.deadline_us()))
                    .then_with(|| a.name.cmp(&b.name))
            });
            let members = tasks
                .iter()
                .enumerate()
                .map(|(i, t)| GroupMember {
                    task: t,
                    early: i > 0
                        && !t.inputs.is_empty()
                        && t.inputs.values().all(|topic| {
                            tasks[..i]
                                .iter()
                                .any(|p| p.outputs.values().any(|o| o == topic))
                        }),
                })
                .collect();
            TaskGroup { name, members }
        })
        .collect()
}

/// How long before its own release task `task` of service `s` may start: an early member of a
/// group can follow its predecessors from the group's first release on (0 for any other task).
pub fn advance_us(s: &ServiceSpec, task: &str) -> u64 {
    groups(s)
        .iter()
        .find_map(|g| {
            let first = g.members[0].task.offset_us;
            g.members
                .iter()
                .find(|m| m.task.name == task && m.early)
                .map(|m| m.task.offset_us - first)
        })
        .unwrap_or(0)
}

/// Where task `task` of service `s` stands: its group's name and its position in it.
pub fn position(s: &ServiceSpec, task: &str) -> Option<(String, usize)> {
    groups(s).into_iter().find_map(|g| {
        g.members
            .iter()
            .position(|m| m.task.name == task)
            .map(|i| (format!("{}/{}", s.name, g.name), i))
    })
}

/// Refuses a group that one thread cannot run as the analysis assumes: members of different
/// periods or cores, a background member, a round longer than the period, or the deadline
/// policy (each reservation is one thread's).
pub fn check(file: &str, sk: &str, s: &ServiceSpec, policy: Policy) -> Result<(), ConfigError> {
    let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
        file: file.into(),
        key,
        problem,
        fix: fix.into(),
    };
    for g in groups(s) {
        let key = |t: &TaskSpec| {
            let i = s.tasks.iter().position(|x| x.name == t.name).unwrap_or(0);
            format!("{sk}.task[{i}] ({}).group", t.name)
        };
        let first = g.members[0].task;
        if !g
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            || g.name.is_empty()
        {
            return Err(bad(
                key(first),
                format!("`{}` is not a name", g.name),
                "use letters, digits, '-' and '_'",
            ));
        }
        if policy == Policy::Deadline {
            return Err(bad(
                key(first),
                format!("group `{}` under the deadline policy: a SCHED_DEADLINE reservation is one task's thread", g.name),
                "leave `group` out under policy = \"deadline\", or give the service policy = \"fifo\"",
            ));
        }
        for (i, m) in g.members.iter().enumerate() {
            let t = m.task;
            if t.await_inputs && i + 1 < g.members.len() {
                return Err(bad(
                    key(t).replace(".group", ".await_inputs"),
                    format!(
                        "`{}` awaits its inputs in group `{}`, before `{}`: its waits would delay the members after it, which the analysis does not count",
                        t.name, g.name, g.members[i + 1].task.name
                    ),
                    "await inputs only in a group's last member, or take the task out of the group",
                ));
            }
            if t.is_background() {
                return Err(bad(
                    key(t),
                    format!("`{}` is a background task in group `{}`", t.name, g.name),
                    "group periodic tasks only",
                ));
            }
            if t.period_us != first.period_us || t.core != first.core {
                return Err(bad(
                    key(t),
                    format!(
                        "`{}` (period {} µs, core {:?}) differs from `{}` (period {} µs, core {:?}) in group `{}`",
                        t.name, t.period_us, t.core, first.name, first.period_us, first.core, g.name
                    ),
                    "a group's tasks share one period and one core",
                ));
            }
            let round_end = t.offset_us - first.offset_us + t.deadline_us();
            if round_end > first.period_us {
                return Err(bad(
                    key(t),
                    format!(
                        "`{}`'s LET ends {round_end} µs after group `{}`'s first release, past its period of {} µs",
                        t.name, g.name, first.period_us
                    ),
                    "a group's round must end within its period: shorten the deadline or move the offset",
                ));
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn service(tasks: &str) -> ServiceSpec {
        toml::from_str(&format!("name = \"svc\"\n{tasks}")).unwrap()
    }

    const PIPELINE: &str = r#"
[[task]]
name = "sink"
kind = "k"
period_us = 1000
deadline_us = 100
offset_us = 200
wcet_us = 10
group = "pipe"
inputs = { in = "b" }
[[task]]
name = "source"
kind = "k"
period_us = 1000
deadline_us = 100
wcet_us = 10
group = "pipe"
outputs = { out = "a" }
[[task]]
name = "filter"
kind = "k"
period_us = 1000
deadline_us = 100
offset_us = 100
wcet_us = 10
group = "pipe"
inputs = { in = "a", other = "x" }
outputs = { out = "b" }
[[task]]
name = "alone"
kind = "k"
period_us = 1000
wcet_us = 10
"#;

    #[test]
    fn members_run_in_release_order_and_only_fed_ones_start_early() {
        let s = service(PIPELINE);
        let g = groups(&s);
        assert_eq!(g.len(), 1);
        let order: Vec<_> = g[0]
            .members
            .iter()
            .map(|m| (m.task.name.as_str(), m.early))
            .collect();
        // The filter also reads `x`, which no member writes: it waits for its release. The sink
        // reads only the filter's output: it follows the filter at once. The source has no input.
        assert_eq!(
            order,
            [("source", false), ("filter", false), ("sink", true)]
        );
        assert_eq!(position(&s, "sink"), Some(("svc/pipe".into(), 2)));
        assert_eq!(position(&s, "alone"), None);
        // The sink may read 200 µs before its release; the filter waits for its own.
        assert_eq!((advance_us(&s, "sink"), advance_us(&s, "filter")), (200, 0));
        check("f.toml", "service[0]", &s, Policy::Fifo).unwrap();
    }

    #[test]
    fn a_group_one_thread_cannot_run_is_refused_with_its_key() {
        let s = service(&PIPELINE.replace("offset_us = 200", "offset_us = 950"));
        let e = check("f.toml", "service[0]", &s, Policy::Fifo)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("service[0].task[0] (sink).group") && e.contains("past its period"),
            "{e}"
        );
        let s = service(&PIPELINE.replacen("period_us = 1000", "period_us = 2000", 1));
        let e = check("f.toml", "service[0]", &s, Policy::Fifo)
            .unwrap_err()
            .to_string();
        assert!(e.contains("share one period"), "{e}");
        let e = check("f.toml", "service[0]", &service(PIPELINE), Policy::Deadline)
            .unwrap_err()
            .to_string();
        assert!(e.contains("deadline policy"), "{e}");
        // The filter (not last) may not wait; the sink (last) may.
        let s = service(&PIPELINE.replace(
            "inputs = { in = \"a\", other = \"x\" }",
            "inputs = { in = \"a\", other = \"x\" }\nawait_inputs = true",
        ));
        let e = check("f.toml", "service[0]", &s, Policy::Fifo)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("(filter).await_inputs") && e.contains("delay the members after it"),
            "{e}"
        );
        let s = service(&PIPELINE.replace(
            "inputs = { in = \"b\" }",
            "inputs = { in = \"b\" }\nawait_inputs = true",
        ));
        check("f.toml", "service[0]", &s, Policy::Fifo).unwrap();
    }
}
