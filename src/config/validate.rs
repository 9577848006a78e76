//! The checks of a deployment: everything that can be checked without starting anything
//! ([`Deployment::validate`]), then the wiring against the catalog of kinds
//! ([`Deployment::validate_wiring`]). Each error names the file, the key and what is wrong.

use super::catalog::Catalog;
use super::*;
use crate::msg::MessageLayout;
use std::collections::HashMap;

impl Deployment {
    /// Checks everything that can be checked without starting anything.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
        if self.name.trim().is_empty() {
            return Err(bad(
                "name".into(),
                "is empty".into(),
                "give the deployment a name",
            ));
        }
        if self.cores.is_empty() {
            return Err(bad(
                "cores".into(),
                "is empty".into(),
                "list the CPU ids to use, e.g. cores = [0, 1]",
            ));
        }
        for (i, h) in self.helpers.iter().enumerate() {
            let hk = format!("helper[{i}] ({})", h.name);
            if h.name.trim().is_empty() || self.helpers[..i].iter().any(|o| o.name == h.name) {
                return Err(bad(
                    format!("{hk}.name"),
                    "empty or duplicate name".into(),
                    "give every helper its own name",
                ));
            }
            if h.command.is_empty() || h.command[0].trim().is_empty() {
                return Err(bad(
                    format!("{hk}.command"),
                    "is empty".into(),
                    "give the program and its arguments, e.g. [\"{python}\", \"bridge.py\"]",
                ));
            }
        }
        let online = online_cpus();
        for (i, &c) in self.cores.iter().enumerate() {
            if c >= online {
                return Err(bad(
                    format!("cores[{i}]"),
                    format!(
                        "CPU {c} does not exist (this machine has CPUs 0..{})",
                        online - 1
                    ),
                    "use CPU ids below the number of online CPUs",
                ));
            }
            if self.cores[..i].contains(&c) {
                return Err(bad(
                    format!("cores[{i}]"),
                    format!("CPU {c} listed twice"),
                    "list each CPU once",
                ));
            }
        }
        if !(self.duration_s.is_finite() && self.duration_s > 0.0 && self.duration_s <= 86_400.0) {
            return Err(bad(
                "duration_s".into(),
                format!("{} is not a duration", self.duration_s),
                "give a positive number of seconds (at most one day)",
            ));
        }
        if self.base_tick_us == 0 {
            return Err(bad(
                "base_tick_us".into(),
                "is 0".into(),
                "use a positive tick, e.g. 100",
            ));
        }
        let e = &self.exec;
        if !(1..=99).contains(&e.priority_lowest)
            || !(1..=99).contains(&e.priority_highest)
            || e.priority_lowest > e.priority_highest
        {
            return Err(bad(
                "exec.priority_highest".into(),
                format!(
                    "band {}..{} is not a SCHED_FIFO band",
                    e.priority_highest, e.priority_lowest
                ),
                "use 1 ≤ priority_lowest ≤ priority_highest ≤ 99",
            ));
        }
        if !(100..=10_000).contains(&e.start_delay_ms) {
            return Err(bad(
                "exec.start_delay_ms".into(),
                format!("{} ms", e.start_delay_ms),
                "use 100..10000 ms (services warm up 50 ms before the epoch)",
            ));
        }
        if e.spin_margin_us > 1000 {
            return Err(bad(
                "exec.spin_margin_us".into(),
                format!("{} µs of spinning per release", e.spin_margin_us),
                "use at most 1000 µs",
            ));
        }
        // Services and tasks.
        if self.services.is_empty() {
            return Err(bad(
                "service".into(),
                "no services".into(),
                "add at least one [[service]]",
            ));
        }
        let mut task_names = HashMap::new();
        for (si, s) in self.services.iter().enumerate() {
            let sk = format!("service[{si}] ({})", s.name);
            if s.name.is_empty()
                || !s
                    .name
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
            {
                return Err(bad(
                    format!("{sk}.name"),
                    format!("`{}` is not a name", s.name),
                    "use letters, digits, '-' and '_'",
                ));
            }
            if let Some(g) = &s.lane_group {
                if let Some(first) = self.services[..si]
                    .iter()
                    .find(|o| o.lane_group.as_ref() == Some(g))
                {
                    let same = first.tasks.len() == s.tasks.len()
                        && first.tasks.iter().zip(&s.tasks).all(|(a, b)| {
                            a.kind == b.kind
                                && a.period_us == b.period_us
                                && a.offset_us == b.offset_us
                                && a.deadline_us() == b.deadline_us()
                                && a.is_background() == b.is_background()
                        });
                    if !same {
                        return Err(bad(
                            format!("{sk}.lane_group"),
                            format!("`{}` is in lane group `{g}` with `{}`, but its tasks differ in kind, period, offset or deadline", s.name, first.name),
                            "give every lane of a group the same tasks, task for task",
                        ));
                    }
                }
            }
            if s.heartbeat_timeout_ms
                .is_some_and(|ms| !(10..=3_600_000).contains(&ms))
            {
                return Err(bad(
                    format!("{sk}.heartbeat_timeout_ms"),
                    format!("{} ms", s.heartbeat_timeout_ms.unwrap_or(0)),
                    "give 10 … 3600000 ms (or leave it out: three periods + 100 ms, at least 500 ms)",
                ));
            }
            if self.services[..si].iter().any(|o| o.name == s.name) {
                return Err(bad(
                    format!("{sk}.name"),
                    "duplicate service name".into(),
                    "give every service its own name",
                ));
            }
            if s.tasks.is_empty() {
                return Err(bad(
                    format!("{sk}.task"),
                    "service has no tasks".into(),
                    "add a [[service.task]]",
                ));
            }
            for (ti, t) in s.tasks.iter().enumerate() {
                let tk = format!("{sk}.task[{ti}] ({})", t.name);
                if t.name.is_empty()
                    || !t
                        .name
                        .chars()
                        .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
                {
                    return Err(bad(
                        format!("{tk}.name"),
                        format!("`{}` is not a name", t.name),
                        "use letters, digits, '-' and '_'",
                    ));
                }
                if let Some(prev) = task_names.insert(t.name.clone(), s.name.clone()) {
                    return Err(bad(
                        format!("{tk}.name"),
                        format!("task name already used in service `{prev}`"),
                        "task names are unique in a deployment",
                    ));
                }
                if t.period_us == 0 {
                    return Err(bad(
                        format!("{tk}.period_us"),
                        "period 0".into(),
                        "use a positive period",
                    ));
                }
                if t.period_us % self.base_tick_us != 0 || t.offset_us % self.base_tick_us != 0 {
                    return Err(bad(
                        format!("{tk}.period_us"),
                        format!(
                            "period {} µs / offset {} µs are not multiples of base_tick_us = {}",
                            t.period_us, t.offset_us, self.base_tick_us
                        ),
                        "make periods and offsets multiples of the base tick",
                    ));
                }
                let d = t.deadline_us();
                if d == 0 {
                    return Err(bad(
                        format!("{tk}.deadline_us"),
                        "deadline 0".into(),
                        "use a positive deadline",
                    ));
                }
                if d > t.period_us {
                    return Err(bad(format!("{tk}.deadline_us"), format!("deadline {d} µs > period {} µs", t.period_us), "skybus uses constrained deadlines (deadline ≤ period); lengthen the period or shorten the deadline"));
                }
                if t.wcet_us == 0 || t.wcet_us > d {
                    return Err(bad(
                        format!("{tk}.wcet_us"),
                        format!(
                            "WCET budget {} µs is 0 or exceeds the deadline {d} µs",
                            t.wcet_us
                        ),
                        "give a measured WCET budget ≤ deadline",
                    ));
                }
                if t.offset_us >= t.period_us {
                    return Err(bad(
                        format!("{tk}.offset_us"),
                        format!("offset {} µs ≥ period {} µs", t.offset_us, t.period_us),
                        "use an offset smaller than the period",
                    ));
                }
                if let Some(c) = t.core {
                    if !self.cores.contains(&c) {
                        return Err(bad(
                            format!("{tk}.core"),
                            format!("core {c} is not in cores = {:?}", self.cores),
                            "pin to one of the deployment's cores or omit `core`",
                        ));
                    }
                }
            }
        }
        Ok(())
    }

    /// Checks the wiring against the catalog of kinds: every task's kind is one its service's
    /// binary provides, every port is wired and no unknown one is, topics have one writer each,
    /// and every reader's message type is its writer's (type name and layout).
    pub fn validate_wiring(&self, file: &str, catalog: &Catalog) -> Result<(), ConfigError> {
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
        for (si, s) in self.services.iter().enumerate() {
            let sk = format!("service[{si}] ({})", s.name);
            let binary = catalog.binaries.get(&s.name).cloned().unwrap_or_default();
            let provided = catalog.provides.get(&binary);
            for (ti, t) in s.tasks.iter().enumerate() {
                let tk = format!("{sk}.task[{ti}] ({})", t.name);
                if !catalog.kinds.contains_key(&t.kind) {
                    let known: Vec<_> = catalog.kinds.keys().collect();
                    return Err(bad(
                        format!("{tk}.kind"),
                        format!("unknown kind `{}`", t.kind),
                        &format!("use a kind of the deployment's bundle or of a binary named by `binary = \"PATH\"` on the service; known kinds: {known:?}"),
                    ));
                };
                if let Some(p) = provided {
                    if !p.contains(&t.kind) {
                        return Err(bad(
                            format!("{tk}.kind"),
                            format!("binary `{binary}` of this service does not run kind `{}` (it runs {p:?})", t.kind),
                            "put tasks of other kinds in a service of their own binary",
                        ));
                    }
                }
                let ports = catalog.ports_of(t).map_err(|e| {
                    bad(
                        format!("{tk}.params"),
                        e,
                        &format!("kind `{}` carries the types its task declares", t.kind),
                    )
                })?;
                for p in &ports {
                    let (map, table) = if p.is_input() {
                        (&t.inputs, "inputs")
                    } else {
                        (&t.outputs, "outputs")
                    };
                    match map.get(&p.name) {
                        None if p.optional => {}
                        None => {
                            return Err(bad(
                                format!("{tk}.{table}.{}", p.name),
                                format!(
                                    "port `{}` ({}) of kind `{}` is not wired",
                                    p.name, p.layout.type_name, t.kind
                                ),
                                "map it to a topic name",
                            ))
                        }
                        Some(topic) if !valid_topic(topic) => {
                            return Err(bad(
                                format!("{tk}.{table}.{}", p.name),
                                format!("`{topic}` is not a topic name"),
                                "use letters, digits, '.', '-' and '_'",
                            ))
                        }
                        _ => {}
                    }
                }
                for (map, table, input) in
                    [(&t.inputs, "inputs", true), (&t.outputs, "outputs", false)]
                {
                    for port in map.keys() {
                        if !ports
                            .iter()
                            .any(|p| &p.name == port && p.is_input() == input)
                        {
                            let known: Vec<_> = ports
                                .iter()
                                .filter(|p| p.is_input() == input)
                                .map(|p| p.name.as_str())
                                .collect();
                            return Err(bad(
                                format!("{tk}.{table}.{port}"),
                                format!("kind `{}` has no {table} port `{port}`", t.kind),
                                &format!("its {table} ports are {known:?}"),
                            ));
                        }
                    }
                }
            }
        }
        // Topics: one writer each, every read topic written, types agree.
        let side = |s: &ServiceSpec, t: &TaskSpec| {
            format!(
                "{}/{} (binary {})",
                s.name,
                t.name,
                catalog
                    .binaries
                    .get(&s.name)
                    .map(String::as_str)
                    .unwrap_or("?")
            )
        };
        let mut external_layouts = Vec::new();
        for (i, e) in self.externals.iter().enumerate() {
            let ek = format!("external[{i}] ({})", e.name);
            if e.name.is_empty() || self.externals[..i].iter().any(|o| o.name == e.name) {
                return Err(bad(
                    format!("{ek}.name"),
                    "empty or duplicate name".into(),
                    "give every external participant its own name",
                ));
            }
            if e.stale_after_ms == 0 {
                return Err(bad(
                    format!("{ek}.stale_after_ms"),
                    "0".into(),
                    "give the time after which its topics count as stale",
                ));
            }
            for (topic, type_name) in &e.writes {
                if !valid_topic(topic) {
                    return Err(bad(
                        format!("{ek}.writes"),
                        format!("`{topic}` is not a topic name"),
                        "use letters, digits, '.', '-' and '_'",
                    ));
                }
                let Some(layout) = catalog.layout_of(type_name) else {
                    return Err(bad(format!("{ek}.writes.{topic}"), format!("unknown message type `{type_name}`"), &format!("use a message type of the deployment's bundle or one a service binary declares; known: {:?}", catalog.type_names())));
                };
                external_layouts.push((topic.as_str(), format!("external `{}`", e.name), layout));
            }
        }
        let mut writers: HashMap<&str, (String, MessageLayout)> = HashMap::new();
        for (topic, who, layout) in &external_layouts {
            if let Some((other, _)) = writers.get(topic) {
                return Err(bad(
                    format!("external {who}.writes.{topic}"),
                    format!(
                        "topic `{topic}` already has a writer ({other}); topics are single-writer"
                    ),
                    "give it its own topic",
                ));
            }
            writers.insert(topic, (who.clone(), layout.clone()));
        }
        for (s, t) in self.tasks() {
            for p in catalog
                .ports_of(t)
                .unwrap_or_default()
                .into_iter()
                .filter(|p| !p.is_input())
            {
                let topic = &t.outputs[&p.name];
                if let Some((other, _)) = writers.get(topic.as_str()) {
                    return Err(bad(format!("service {}.task {}.outputs.{}", s.name, t.name, p.name), format!("topic `{topic}` already has a writer ({other}); topics are single-writer"), "give this output its own topic"));
                }
                writers.insert(topic, (side(s, t), p.layout));
            }
        }
        for (s, t) in self.tasks() {
            for p in catalog
                .ports_of(t)
                .unwrap_or_default()
                .into_iter()
                .filter(|p| p.is_input())
            {
                let Some(topic) = t.inputs.get(&p.name) else {
                    continue; // an optional port left unwired
                };
                let key = format!("service {}.task {}.inputs.{}", s.name, t.name, p.name);
                match writers.get(topic.as_str()) {
                    None => return Err(bad(key, format!("nobody writes topic `{topic}`"), "wire it to a topic some task outputs, or add that task")),
                    Some((w, layout)) if layout.type_name != p.layout.type_name => return Err(bad(key, format!("topic `{topic}` carries `{}` (written by {w}) but this port of {} reads `{}`", layout.type_name, side(s, t), p.layout.type_name), "wire the port to a topic of its type")),
                    Some((w, layout)) => {
                        if let Some(why) = layout.mismatch(&p.layout) {
                            return Err(bad(key, format!("topic `{topic}`: the writer {w} and the reader {} disagree on the layout: {why}", side(s, t)), "rebuild both sides against the same message definition, or bump the type's version"));
                        }
                    }
                }
            }
        }
        for (i, c) in self.chains.iter().enumerate() {
            if c.topics.is_empty() {
                return Err(bad(
                    format!("chain[{i}].topics"),
                    "empty chain".into(),
                    "list the topics from sensor to actuator",
                ));
            }
            for topic in &c.topics {
                if !writers.contains_key(topic.as_str()) {
                    return Err(bad(
                        format!("chain[{i}] ({}).topics", c.name),
                        format!("unknown topic `{topic}`"),
                        "use topics the deployment writes",
                    ));
                }
            }
        }
        for (i, e) in self.externals.iter().enumerate() {
            for topic in &e.reads {
                if !writers.contains_key(topic.as_str()) {
                    return Err(bad(
                        format!("external[{i}] ({}).reads", e.name),
                        format!("nobody writes topic `{topic}`"),
                        "read topics the deployment writes",
                    ));
                }
            }
        }
        for (i, topic) in self.record.topics.iter().enumerate() {
            if external_layouts.iter().any(|(t, _, _)| t == topic) {
                return Err(bad(format!("record.topics[{i}]"), format!("topic `{topic}` is written by an external participant: its samples have no logical time until a task consumes them"), "record the consuming task's output instead"));
            }
            match writers.get(topic.as_str()) {
                None => {
                    return Err(bad(
                        format!("record.topics[{i}]"),
                        format!("unknown topic `{topic}`"),
                        "record only topics the deployment writes",
                    ))
                }
                Some(_) => {}
            }
        }
        Ok(())
    }
}

fn valid_topic(t: &str) -> bool {
    !t.is_empty()
        && t.len() <= 64
        && t.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'))
}
