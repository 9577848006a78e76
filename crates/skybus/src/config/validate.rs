//! The checks of a deployment: everything that can be checked without starting anything
//! ([`Deployment::validate`]), then the wiring against the catalog of kinds
//! ([`Deployment::validate_wiring`]). Each error names the file, the key and what is wrong.

use super::catalog::Catalog;
use super::*;
use crate::msg::MessageLayout;
use std::collections::HashMap;

impl Deployment {
    /// Checks everything that can be checked without starting anything: the deployment's own
    /// keys, `[exec]`, then every service and its tasks.
    pub fn validate(&self, file: &str) -> Result<(), ConfigError> {
        self.check_identity(file)?;
        self.check_exec(file)?;
        self.check_health(file)?;
        self.check_services(file)
    }

    /// The health-monitor tables: the deployment's names every kind, and no rule contradicts
    /// itself (a level that cannot take its action, a misplaced threshold); limits are positive.
    fn check_health(&self, file: &str) -> Result<(), ConfigError> {
        let fix = "see the book's Partitioning chapter for the levels and actions";
        if !self.health.is_empty() {
            if let Some((k, p)) = self.health.problems(true).into_iter().next() {
                return Err(invalid(file, format!("health.{k}"), p, fix));
            }
        }
        for s in &self.services {
            if let Some((k, p)) = s.health.problems(false).into_iter().next() {
                return Err(invalid(
                    file,
                    format!("service.{}.health.{k}", s.name),
                    p,
                    fix,
                ));
            }
            for (key, v) in [
                ("memory_limit_mib", s.memory_limit_mib),
                ("pids_limit", s.pids_limit),
            ] {
                if v == Some(0) {
                    return Err(invalid(
                        file,
                        format!("service.{}.{key}", s.name),
                        "0 leaves the service nothing".into(),
                        "give a positive limit, or leave it out for none",
                    ));
                }
            }
        }
        Ok(())
    }

    /// Name, cores, helpers, duration and base tick.
    fn check_identity(&self, file: &str) -> Result<(), ConfigError> {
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
        Ok(())
    }

    /// `[exec]`: the priority band, the start delay, the spin margin.
    fn check_exec(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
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
        Ok(())
    }

    /// Every service: its name, lane group, heartbeat and tasks.
    fn check_services(&self, file: &str) -> Result<(), ConfigError> {
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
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
            self.check_lane_group(file, si)?;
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
                if let Some(prev) = task_names.insert(t.name.clone(), s.name.clone()) {
                    return Err(bad(
                        format!("{tk}.name"),
                        format!("task name already used in service `{prev}`"),
                        "task names are unique in a deployment",
                    ));
                }
                self.check_task(file, &tk, t)?;
            }
            super::group::check(file, &sk, s, self.policy_of(s))?;
        }
        Ok(())
    }

    /// Service `si`'s lane group, if any: every lane of a group has the same tasks, task for
    /// task (kind, period, offset, deadline, class).
    fn check_lane_group(&self, file: &str, si: usize) -> Result<(), ConfigError> {
        let s = &self.services[si];
        let sk = format!("service[{si}] ({})", s.name);
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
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
        Ok(())
    }

    /// One task (key `tk`): name, period, deadline, WCET budget, offset, core.
    fn check_task(&self, file: &str, tk: &str, t: &TaskSpec) -> Result<(), ConfigError> {
        let bad = |key: String, problem: String, fix: &str| ConfigError::Invalid {
            file: file.into(),
            key,
            problem,
            fix: fix.into(),
        };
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
        Ok(())
    }

    /// Checks the wiring against the catalog of kinds: every task's kind is one its service's
    /// binary provides, every port is wired and no unknown one is, topics have one writer each,
    /// and every reader's message type is its writer's (type name and layout); then chains,
    /// expectations, externals' reads and the recorded topics.
    pub fn validate_wiring(&self, file: &str, catalog: &Catalog) -> Result<(), ConfigError> {
        for (si, s) in self.services.iter().enumerate() {
            for (ti, t) in s.tasks.iter().enumerate() {
                let tk = format!("service[{si}] ({}).task[{ti}] ({})", s.name, t.name);
                self.check_task_ports(file, catalog, s, t, &tk)?;
            }
        }
        let external_layouts = self.external_layouts(file, catalog)?;
        let writers = self.writers(file, catalog, &external_layouts)?;
        self.check_readers(file, catalog, &writers)?;
        for (i, c) in self.chains.iter().enumerate() {
            if c.topics.is_empty() {
                return Err(invalid(
                    file,
                    format!("chain[{i}].topics"),
                    "empty chain".into(),
                    "list the topics from sensor to actuator",
                ));
            }
            for topic in &c.topics {
                if !writers.contains_key(topic.as_str()) {
                    return Err(invalid(
                        file,
                        format!("chain[{i}] ({}).topics", c.name),
                        format!("unknown topic `{topic}`"),
                        "use topics the deployment writes",
                    ));
                }
            }
            self.check_chain_is_a_path(file, i)?;
        }
        self.check_expectations(file, catalog)?;
        for (i, e) in self.externals.iter().enumerate() {
            for topic in &e.reads {
                if !writers.contains_key(topic.as_str()) {
                    return Err(invalid(
                        file,
                        format!("external[{i}] ({}).reads", e.name),
                        format!("nobody writes topic `{topic}`"),
                        "read topics the deployment writes",
                    ));
                }
            }
        }
        for (i, topic) in self.record.topics.iter().enumerate() {
            if external_layouts.iter().any(|(t, _, _)| t == topic) {
                return Err(invalid(file, format!("record.topics[{i}]"), format!("topic `{topic}` is written by an external participant: its samples have no logical time until a task consumes them"), "record the consuming task's output instead"));
            }
            if !writers.contains_key(topic.as_str()) {
                return Err(invalid(
                    file,
                    format!("record.topics[{i}]"),
                    format!("unknown topic `{topic}`"),
                    "record only topics the deployment writes",
                ));
            }
        }
        Ok(())
    }

    /// Task `t` of service `s` (key `tk`): a kind its binary runs, every port wired to a topic
    /// name, no port its kind does not have.
    fn check_task_ports(
        &self,
        file: &str,
        catalog: &Catalog,
        s: &ServiceSpec,
        t: &TaskSpec,
        tk: &str,
    ) -> Result<(), ConfigError> {
        Self::check_task_kind(file, catalog, s, t, tk)?;
        let ports = catalog.ports_of(t).map_err(|e| {
            invalid(
                file,
                format!("{tk}.params"),
                e,
                &format!("kind `{}` carries the types its task declares", t.kind),
            )
        })?;
        Self::check_wiring(file, t, tk, &ports)
    }

    /// Task `t`'s kind is one of the catalog's, and one its service's binary runs.
    fn check_task_kind(
        file: &str,
        catalog: &Catalog,
        s: &ServiceSpec,
        t: &TaskSpec,
        tk: &str,
    ) -> Result<(), ConfigError> {
        let binary = catalog.binaries.get(&s.name).cloned().unwrap_or_default();
        if !catalog.kinds.contains_key(&t.kind) {
            let known: Vec<_> = catalog.kinds.keys().collect();
            return Err(invalid(file, format!("{tk}.kind"), format!("unknown kind `{}`", t.kind), &format!("use a kind of the deployment's bundle or of a binary named by `binary = \"PATH\"` on the service; known kinds: {known:?}")));
        };
        if let Some(p) = catalog.provides.get(&binary) {
            if !p.contains(&t.kind) {
                return Err(invalid(
                    file,
                    format!("{tk}.kind"),
                    format!(
                        "binary `{binary}` of this service does not run kind `{}` (it runs {p:?})",
                        t.kind
                    ),
                    "put tasks of other kinds in a service of their own binary",
                ));
            }
        }
        Ok(())
    }

    /// Every port of task `t`'s kind is wired to a topic name (or optional), and the task wires
    /// no port its kind lacks.
    fn check_wiring(
        file: &str,
        t: &TaskSpec,
        tk: &str,
        ports: &[PortInfo],
    ) -> Result<(), ConfigError> {
        for p in ports {
            let (map, table) = if p.is_input() {
                (&t.inputs, "inputs")
            } else {
                (&t.outputs, "outputs")
            };
            match map.get(&p.name) {
                None if p.optional => {}
                None => {
                    return Err(invalid(
                        file,
                        format!("{tk}.{table}.{}", p.name),
                        format!(
                            "port `{}` ({}) of kind `{}` is not wired",
                            p.name, p.layout.type_name, t.kind
                        ),
                        "map it to a topic name",
                    ))
                }
                Some(topic) if !valid_topic(topic) => {
                    return Err(invalid(
                        file,
                        format!("{tk}.{table}.{}", p.name),
                        format!("`{topic}` is not a topic name"),
                        "use letters, digits, '.', '-' and '_'",
                    ))
                }
                _ => {}
            }
        }
        for (map, table, input) in [(&t.inputs, "inputs", true), (&t.outputs, "outputs", false)] {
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
                    return Err(invalid(
                        file,
                        format!("{tk}.{table}.{port}"),
                        format!("kind `{}` has no {table} port `{port}`", t.kind),
                        &format!("its {table} ports are {known:?}"),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Every external participant's written topics: (topic, who, layout), each checked.
    fn external_layouts(
        &self,
        file: &str,
        catalog: &Catalog,
    ) -> Result<Vec<(&str, String, MessageLayout)>, ConfigError> {
        let mut out = Vec::new();
        for (i, e) in self.externals.iter().enumerate() {
            let ek = format!("external[{i}] ({})", e.name);
            if e.name.is_empty() || self.externals[..i].iter().any(|o| o.name == e.name) {
                return Err(invalid(
                    file,
                    format!("{ek}.name"),
                    "empty or duplicate name".into(),
                    "give every external participant its own name",
                ));
            }
            if e.stale_after_ms == 0 {
                return Err(invalid(
                    file,
                    format!("{ek}.stale_after_ms"),
                    "0".into(),
                    "give the time after which its topics count as stale",
                ));
            }
            for (topic, type_name) in &e.writes {
                if !valid_topic(topic) {
                    return Err(invalid(
                        file,
                        format!("{ek}.writes"),
                        format!("`{topic}` is not a topic name"),
                        "use letters, digits, '.', '-' and '_'",
                    ));
                }
                let Some(layout) = catalog.layout_of(type_name) else {
                    return Err(invalid(file, format!("{ek}.writes.{topic}"), format!("unknown message type `{type_name}`"), &format!("use a message type of the deployment's bundle or one a service binary declares; known: {:?}", catalog.type_names())));
                };
                out.push((topic.as_str(), format!("external `{}`", e.name), layout));
            }
        }
        Ok(out)
    }

    /// Topic → (its one writer, the layout it writes): externals, then tasks' outputs.
    fn writers<'a>(
        &'a self,
        file: &str,
        catalog: &Catalog,
        external_layouts: &[(&'a str, String, MessageLayout)],
    ) -> Result<HashMap<&'a str, (String, MessageLayout)>, ConfigError> {
        let mut writers: HashMap<&str, (String, MessageLayout)> = HashMap::new();
        for (topic, who, layout) in external_layouts {
            if let Some((other, _)) = writers.get(topic) {
                return Err(invalid(
                    file,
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
                    return Err(invalid(file, format!("service {}.task {}.outputs.{}", s.name, t.name, p.name), format!("topic `{topic}` already has a writer ({other}); topics are single-writer"), "give this output its own topic"));
                }
                writers.insert(topic, (side(catalog, s, t), p.layout));
            }
        }
        Ok(writers)
    }

    /// Every wired input reads a topic somebody writes, of its type name and layout.
    fn check_readers(
        &self,
        file: &str,
        catalog: &Catalog,
        writers: &HashMap<&str, (String, MessageLayout)>,
    ) -> Result<(), ConfigError> {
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
                    None => return Err(invalid(file, key, format!("nobody writes topic `{topic}`"), "wire it to a topic some task outputs, or add that task")),
                    Some((w, layout)) if layout.type_name != p.layout.type_name => return Err(invalid(file, key, format!("topic `{topic}` carries `{}` (written by {w}) but this port of {} reads `{}`", layout.type_name, side(catalog, s, t), p.layout.type_name), "wire the port to a topic of its type")),
                    Some((w, layout)) => {
                        if let Some(why) = layout.mismatch(&p.layout) {
                            return Err(invalid(file, key, format!("topic `{topic}`: the writer {w} and the reader {} disagree on the layout: {why}", side(catalog, s, t)), "rebuild both sides against the same message definition, or bump the type's version"));
                        }
                    }
                }
            }
        }
        Ok(())
    }
}

/// A configuration error of `file` at `key`.
fn invalid(file: &str, key: String, problem: String, fix: &str) -> ConfigError {
    ConfigError::Invalid {
        file: file.into(),
        key,
        problem,
        fix: fix.into(),
    }
}

/// A task as wiring errors name it: `service/task (binary B)`.
fn side(catalog: &Catalog, s: &ServiceSpec, t: &TaskSpec) -> String {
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
}

fn valid_topic(t: &str) -> bool {
    !t.is_empty()
        && t.len() <= 64
        && t.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '-' | '_'))
}

impl Deployment {
    /// Chain `i` is a path: each of its topics after the first is written by a task that reads
    /// the one before it. Otherwise what `check` analyses and what a run measures would be two
    /// different things; the error names the break and what the two topics are joined to.
    fn check_chain_is_a_path(&self, origin: &str, i: usize) -> Result<(), ConfigError> {
        let c = &self.chains[i];
        for w in c.topics.windows(2) {
            let (from, to) = (&w[0], &w[1]);
            let joined = self.tasks().any(|(_, t)| {
                t.inputs.values().any(|x| x == from) && t.outputs.values().any(|x| x == to)
            });
            if joined {
                continue;
            }
            let writer = self
                .tasks()
                .find(|(_, t)| t.outputs.values().any(|x| x == to))
                .map(|(s, t)| {
                    let reads: Vec<&String> = t.inputs.values().collect();
                    format!(
                        "`{to}` is written by {}/{}, which reads {reads:?}",
                        s.name, t.name
                    )
                })
                .unwrap_or_else(|| format!("`{to}` is written by an external participant"));
            let readers: Vec<String> = self
                .tasks()
                .filter(|(_, t)| t.inputs.values().any(|x| x == from))
                .map(|(s, t)| format!("{}/{}", s.name, t.name))
                .collect();
            return Err(ConfigError::Invalid {
                file: origin.into(),
                key: format!("chain[{i}] ({}).topics", c.name),
                problem: format!(
                    "not a path: no task reads `{from}` and writes `{to}` ({writer}; `{from}` is read by {readers:?})"
                ),
                fix: "list the topics a sample actually flows through, each written by a reader of the one before".into(),
            });
        }
        Ok(())
    }
}

impl Deployment {
    /// Every `[[expect]]` names one target that exists and at least one bound.
    fn check_expectations(&self, file: &str, catalog: &Catalog) -> Result<(), ConfigError> {
        let topics = self.topics(catalog);
        for (i, e) in self.expectations.iter().enumerate() {
            let key = format!("expect[{i}]");
            check_expectation_form(file, &key, e)?;
            if e.report.is_some() {
                continue;
            }
            let bad = |what: &str, problem: String, fix: &str| {
                invalid(file, format!("{key}{what}"), problem, fix)
            };
            let Some(topic) = &e.topic else {
                return Err(bad(".topic", "is missing".into(), "name the topic"));
            };
            let Some(info) = topics.get(topic) else {
                return Err(bad(
                    ".topic",
                    format!("`{topic}` is not a topic of the deployment"),
                    "name a topic some task or external participant writes",
                ));
            };
            if let Some(f) = &e.field {
                if info.layout.locate(f).is_none() {
                    let fields: Vec<&str> =
                        info.layout.fields.iter().map(|f| f.name.as_str()).collect();
                    return Err(bad(
                        ".field",
                        format!("`{topic}` ({}) has no field `{f}`", info.layout.type_name),
                        &format!("use one of {fields:?} (an array's element as name[i])"),
                    ));
                }
                if info.external {
                    return Err(bad(".topic", format!("`{topic}` is written by an external participant: its samples have no logical time of their own"), "expect on the consuming task's output"));
                }
            }
            if let Some(c) = &e.counter {
                if !super::TOPIC_COUNTERS.contains(&c.as_str()) {
                    return Err(bad(
                        ".counter",
                        format!("`{c}` is not a topic counter"),
                        &format!("use one of {:?}", super::TOPIC_COUNTERS),
                    ));
                }
            }
        }
        Ok(())
    }
}

/// An expectation's form, whatever the deployment: one target, a bound, finite numbers, a
/// window that does not end before it starts, a JSON pointer.
fn check_expectation_form(file: &str, key: &str, e: &ExpectSpec) -> Result<(), ConfigError> {
    let bad = |what: &str, problem: String, fix: &str| {
        invalid(file, format!("{key}{what}"), problem, fix)
    };
    let targets = [e.field.is_some(), e.counter.is_some(), e.report.is_some()]
        .iter()
        .filter(|x| **x)
        .count();
    if targets != 1 {
        return Err(bad("", "names no target, or more than one".into(), "give `topic` with `field` (recorded samples) or `counter` (the report's), or `report` (a JSON pointer into report.json)"));
    }
    if e.min.is_none() && e.max.is_none() && e.equals.is_none() && e.within.is_none() {
        return Err(bad(
            "",
            "has no bound".into(),
            "give `min`, `max`, `equals` or `within = { value, tolerance }`",
        ));
    }
    for (what, v) in [
        ("min", e.min),
        ("max", e.max),
        ("equals", e.equals),
        ("from_s", e.from_s),
        ("to_s", e.to_s),
    ] {
        if v.is_some_and(|v| !v.is_finite()) {
            return Err(bad(
                &format!(".{what}"),
                "is not a finite number".into(),
                "give a number",
            ));
        }
    }
    if let Some(w) = e.within {
        if !(w.value.is_finite() && w.tolerance.is_finite() && w.tolerance >= 0.0) {
            return Err(bad(
                ".within",
                format!("{w:?}"),
                "give a finite value and a tolerance ≥ 0",
            ));
        }
    }
    if let (Some(a), Some(b)) = (e.from_s, e.to_s) {
        if a > b {
            return Err(bad(
                ".from_s",
                format!("{a} s is after to_s {b} s"),
                "give from_s ≤ to_s",
            ));
        }
    }
    if let Some(r) = &e.report {
        if !r.starts_with('/') {
            return Err(bad(
                ".report",
                format!("`{r}` is not a JSON pointer"),
                "start it with `/`, e.g. \"/flight/captures/0/overshoot_deg\"",
            ));
        }
    }
    Ok(())
}
