//! What the kernel is to enforce for a run beyond SCHED_FIFO: deadline reservations, the
//! per-core cpusets that pin them, and per-service memory and pids limits. Probed once before
//! the run, only for what the deployment asks. What the box cannot give is said once (in the
//! launcher's one privilege warning), recorded in the report's `privileges`, and taken out of
//! the deployment as flown, so every service runs exactly what the launcher could set up: its
//! tasks at SCHED_FIFO instead of reservations, no cgroup instead of limits. Under
//! `realtime = "require"` the run is refused instead.

use crate::config::{Deployment, Policy, RealtimeMode};
use crate::exec::rt::Enforced;

/// What a run asked the kernel to enforce, what it got, and what it goes without.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Enforcement {
    /// What was asked and got.
    pub granted: Enforced,
    /// What is missing, each with what the run does instead.
    shortfalls: Vec<(String, String)>,
}

/// The periodic tasks `(service, task)` of `d` under the deadline policy (none when
/// `realtime = "off"`).
fn deadline_tasks(d: &Deployment) -> impl Iterator<Item = (&str, &str)> {
    d.services
        .iter()
        .filter(move |s| d.exec.realtime != RealtimeMode::Off && d.policy_of(s) == Policy::Deadline)
        .flat_map(|s| {
            s.tasks
                .iter()
                .filter(|t| !t.is_background())
                .map(move |t| (s.name.as_str(), t.name.as_str()))
        })
}

/// Probes what `d` asks for. With `external_services` (systemd starts the services, and its
/// units carry the limits as `MemoryMax=` and `TasksMax=`) the launcher makes no cgroups, so
/// the limits are not its to probe.
pub fn probe(d: &Deployment, external_services: bool) -> Enforcement {
    use crate::exec::cpuset::{support, CpusetSupport, V1_ROOT};
    let mut e = Enforcement::default();
    if deadline_tasks(d).next().is_some() {
        let reserved = crate::exec::deadline::probe();
        let cpusets = support();
        e.granted.deadline = Some(reserved.is_ok());
        e.granted.cpusets = Some(cpusets == CpusetSupport::V1);
        let mut why = Vec::new();
        if let Err(err) = reserved {
            why.push(format!(
                "no SCHED_DEADLINE ({err}): needs root or CAP_SYS_NICE"
            ));
        }
        match cpusets {
            CpusetSupport::V1 => {}
            CpusetSupport::V2Only => why.push(
                "no per-core cpusets (only cgroup v2 is mounted, and partitions need the v1 cpuset hierarchy)".into(),
            ),
            CpusetSupport::None => why.push(format!(
                "no per-core cpusets ({V1_ROOT} is missing or not writable: needs root)"
            )),
        }
        if !why.is_empty() {
            e.no_deadline(&why.join(", "));
        }
    }
    let limited: Vec<_> = d
        .services
        .iter()
        .filter(|s| s.memory_limit_mib.is_some() || s.pids_limit.is_some())
        .collect();
    if !limited.is_empty() && !external_services {
        let available = super::limits::available(limited.iter().copied());
        e.granted.memory_limits = Some(available.is_ok());
        if let Err(err) = available {
            let names: Vec<_> = limited.iter().map(|s| s.name.as_str()).collect();
            e.shortfalls.push((
                format!("memory and pids limits cannot be enforced ({err})"),
                format!("{} run without them", names.join(", ")),
            ));
        }
    }
    e
}

impl Enforcement {
    /// Records that the deadline policy cannot be flown, and `why`.
    fn no_deadline(&mut self, why: &str) {
        self.shortfalls.push((
            format!("policy = \"deadline\" cannot be enforced: {why}"),
            "its tasks run as under policy = \"fifo\"".into(),
        ));
    }

    /// What is missing, one line each (a refusal's reason).
    pub fn missing(&self) -> Vec<String> {
        self.shortfalls
            .iter()
            .map(|(what, _)| what.clone())
            .collect()
    }

    /// What is missing and what the run does instead, one line each (the warning's).
    pub fn notes(&self) -> Vec<String> {
        self.shortfalls
            .iter()
            .map(|(what, instead)| format!("{what}; {instead}"))
            .collect()
    }

    /// Makes the per-core partitions of `d`'s deadline tasks (placed by `assigned`), when the
    /// probe found reservations and cpusets possible. Partitions a SIGKILLed launcher left are
    /// removed first, whatever this run asks. If they cannot be made after all, that is
    /// recorded as the cpusets' absence (and said), so the deployment is degraded as if the
    /// probe had found it.
    pub fn partition(
        &mut self,
        d: &Deployment,
        assigned: &[crate::config::Assignment],
    ) -> Option<crate::exec::cpuset::Partitions> {
        use crate::exec::cpuset::{CpusetSupport, Partitions};
        if crate::exec::cpuset::support() == CpusetSupport::V1 {
            Partitions::remove_stale();
        }
        if !self.granted.reservations() {
            return None;
        }
        let mut cores: Vec<usize> = assigned
            .iter()
            .filter(|a| deadline_tasks(d).any(|(s, t)| s == a.service && t == a.task))
            .map(|a| a.core)
            .collect();
        cores.sort_unstable();
        cores.dedup();
        if cores.is_empty() {
            return None;
        }
        Partitions::create(&cores)
            .map_err(|e| {
                self.granted.cpusets = Some(false);
                self.no_deadline(&format!("no per-core cpusets ({e})"));
            })
            .ok()
    }

    /// Takes out of `d` what cannot be enforced: the deadline policy (its tasks run at
    /// SCHED_FIFO, as `policy = "fifo"` would), and the limits.
    pub fn degrade(&self, d: &mut Deployment) {
        let g = &self.granted;
        if g.deadline == Some(false) || g.cpusets == Some(false) {
            d.exec.policy = Policy::Fifo;
            for s in &mut d.services {
                s.policy = None;
            }
        }
        if g.memory_limits == Some(false) {
            for s in &mut d.services {
                s.memory_limit_mib = None;
                s.pids_limit = None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deployment(extra: &str) -> Deployment {
        let text = format!(
            r#"
name = "t"
cores = [0]
duration_s = 1.0
seed = 1
base_tick_us = 100
[exec]
policy = "deadline"
[[service]]
name = "a"
{extra}
[[service.task]]
name = "a"
kind = "idle"
period_us = 10000
wcet_us = 100
core = 0
"#
        );
        Deployment::parse(&text, "t.toml").unwrap()
    }

    #[test]
    fn what_cannot_be_enforced_is_taken_out_of_the_flown_deployment() {
        let mut d = deployment("memory_limit_mib = 64\npids_limit = 16");
        let e = Enforcement {
            granted: Enforced {
                deadline: Some(true),
                cpusets: Some(false),
                memory_limits: Some(false),
            },
            shortfalls: vec![("x".into(), "y".into())],
        };
        assert!(!e.granted.complete());
        assert_eq!(
            (e.missing(), e.notes()),
            (vec!["x".into()], vec!["x; y".into()])
        );
        e.degrade(&mut d);
        assert_eq!(d.policy_of(&d.services[0]), Policy::Fifo);
        assert_eq!(d.services[0].memory_limit_mib, None);
        assert_eq!(d.services[0].pids_limit, None);
    }

    #[test]
    fn what_can_be_enforced_is_kept_and_what_is_not_asked_is_not_probed() {
        let mut d = deployment("memory_limit_mib = 64");
        let e = Enforcement {
            granted: Enforced {
                deadline: Some(true),
                cpusets: Some(true),
                memory_limits: None,
            },
            shortfalls: vec![],
        };
        assert!(e.granted.complete());
        e.degrade(&mut d);
        assert_eq!(d.policy_of(&d.services[0]), Policy::Deadline);
        assert_eq!(d.services[0].memory_limit_mib, Some(64));
        d.exec.realtime = RealtimeMode::Off;
        let probed = probe(&deployment(""), false);
        assert_eq!(probed.granted.memory_limits, None, "no limits asked");
        d.services[0].memory_limit_mib = None;
        let off = probe(&d, false);
        assert_eq!(
            (off.granted.deadline, off.granted.cpusets),
            (None, None),
            "realtime off asks nothing"
        );
    }
}
