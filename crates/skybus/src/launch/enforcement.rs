//! What the kernel is to enforce for a run beyond SCHED_FIFO: deadline reservations, the
//! per-core cpusets that pin them, and per-service memory and pids limits. Probed once before
//! the run, only for what the deployment asks. What the box cannot give is said once (in the
//! launcher's one privilege warning), recorded in the report's `privileges`, and taken out of
//! the deployment as flown, so every service runs exactly what the launcher could set up: its
//! tasks at SCHED_FIFO instead of reservations, no cgroup instead of limits. Under
//! `realtime = "require"` the run is refused instead.

use crate::config::{Deployment, Policy, RealtimeMode};

/// What a run asked the kernel to enforce and got: `None` where it asked nothing.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Enforcement {
    /// SCHED_DEADLINE reservations could be made.
    pub deadline: Option<bool>,
    /// Per-core exclusive cpusets could be made.
    pub cpusets: Option<bool>,
    /// The memory and pids cgroups the limits need could be made.
    pub memory_limits: Option<bool>,
    /// What is missing and what the run does instead, one line each.
    pub notes: Vec<String>,
    /// What is missing, one line each (a refusal's reason).
    pub missing: Vec<String>,
}

/// Whether `d` runs any periodic task under the deadline policy.
fn asks_deadline(d: &Deployment) -> bool {
    d.exec.realtime != RealtimeMode::Off
        && d.services.iter().any(|s| {
            d.policy_of(s) == Policy::Deadline && s.tasks.iter().any(|t| !t.is_background())
        })
}

/// Probes what `d` asks for. With `external_services` (systemd starts the services, and its
/// units carry the limits as `MemoryMax=` and `TasksMax=`) the launcher makes no cgroups, so
/// the limits are not its to probe.
pub fn probe(d: &Deployment, external_services: bool) -> Enforcement {
    let mut e = Enforcement::default();
    if asks_deadline(d) {
        let reserved = crate::exec::deadline::probe();
        let cpusets = crate::exec::cpuset::support();
        e.deadline = Some(reserved.is_ok());
        e.cpusets = Some(cpusets == crate::exec::cpuset::CpusetSupport::V1);
        let mut why = Vec::new();
        if let Err(err) = reserved {
            why.push(format!(
                "no SCHED_DEADLINE ({err}): needs root or CAP_SYS_NICE"
            ));
        }
        if e.cpusets == Some(false) {
            why.push(match cpusets {
                crate::exec::cpuset::CpusetSupport::V2Only => {
                    "no per-core cpusets (only cgroup v2 is mounted, and partitions need the v1 cpuset hierarchy)".to_string()
                }
                _ => format!("no per-core cpusets ({} is missing or not writable: needs root)", crate::exec::cpuset::V1_ROOT),
            });
        }
        if !why.is_empty() {
            let missing = format!(
                "policy = \"deadline\" cannot be enforced: {}",
                why.join(", ")
            );
            e.notes.push(format!(
                "{missing}; its tasks run as under policy = \"fifo\""
            ));
            e.missing.push(missing);
        }
    }
    let limited: Vec<_> = d
        .services
        .iter()
        .filter(|s| s.memory_limit_mib.is_some() || s.pids_limit.is_some())
        .collect();
    if !limited.is_empty() && !external_services {
        let available = super::limits::available(limited.iter().copied());
        e.memory_limits = Some(available.is_ok());
        if let Err(err) = available {
            let names: Vec<_> = limited.iter().map(|s| s.name.as_str()).collect();
            let missing = format!("memory and pids limits cannot be enforced ({err})");
            e.notes
                .push(format!("{missing}: {} run without them", names.join(", ")));
            e.missing.push(missing);
        }
    }
    e
}

impl Enforcement {
    /// Makes the per-core partitions of `d`'s deadline tasks (placed by `assigned`), when the
    /// probe found reservations and cpusets possible. Partitions a SIGKILLed launcher left are
    /// removed first, whatever this run asks. If they cannot be made after all, that is recorded as the cpusets'
    /// absence (and said), so the deployment is degraded as if the probe had found it.
    pub fn partition(
        &mut self,
        d: &Deployment,
        assigned: &[crate::config::Assignment],
    ) -> Option<crate::exec::cpuset::Partitions> {
        use crate::exec::cpuset::{CpusetSupport, Partitions};
        if crate::exec::cpuset::support() == CpusetSupport::V1 {
            Partitions::remove_stale();
        }
        if !(self.deadline == Some(true) && self.cpusets == Some(true)) {
            return None;
        }
        let mut cores: Vec<usize> = assigned
            .iter()
            .filter(|a| {
                d.services.iter().any(|s| {
                    s.name == a.service
                        && d.policy_of(s) == Policy::Deadline
                        && s.tasks
                            .iter()
                            .any(|t| t.name == a.task && !t.is_background())
                })
            })
            .map(|a| a.core)
            .collect();
        cores.sort_unstable();
        cores.dedup();
        if cores.is_empty() {
            return None;
        }
        match Partitions::create(&cores) {
            Ok(p) => Some(p),
            Err(e) => {
                self.cpusets = Some(false);
                let missing =
                    format!("policy = \"deadline\" cannot be enforced: no per-core cpusets ({e})");
                self.notes.push(format!(
                    "{missing}; its tasks run as under policy = \"fifo\""
                ));
                self.missing.push(missing);
                None
            }
        }
    }

    /// Whether everything asked for can be had.
    pub fn complete(&self) -> bool {
        [self.deadline, self.cpusets, self.memory_limits]
            .iter()
            .all(|x| x.unwrap_or(true))
    }

    /// Takes out of `d` what cannot be enforced: the deadline policy (its tasks run at
    /// SCHED_FIFO, as `policy = "fifo"` would), and the limits.
    pub fn degrade(&self, d: &mut Deployment) {
        if self.deadline == Some(false) || self.cpusets == Some(false) {
            d.exec.policy = Policy::Fifo;
            for s in &mut d.services {
                s.policy = None;
            }
        }
        if self.memory_limits == Some(false) {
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
            deadline: Some(true),
            cpusets: Some(false),
            memory_limits: Some(false),
            notes: vec!["x".into()],
            missing: vec!["x".into()],
        };
        assert!(!e.complete());
        e.degrade(&mut d);
        assert_eq!(d.policy_of(&d.services[0]), Policy::Fifo);
        assert_eq!(d.services[0].memory_limit_mib, None);
        assert_eq!(d.services[0].pids_limit, None);
    }

    #[test]
    fn what_can_be_enforced_is_kept_and_what_is_not_asked_is_not_probed() {
        let mut d = deployment("memory_limit_mib = 64");
        let e = Enforcement {
            deadline: Some(true),
            cpusets: Some(true),
            memory_limits: None,
            notes: vec![],
            missing: vec![],
        };
        assert!(e.complete());
        e.degrade(&mut d);
        assert_eq!(d.policy_of(&d.services[0]), Policy::Deadline);
        assert_eq!(d.services[0].memory_limit_mib, Some(64));
        d.exec.realtime = RealtimeMode::Off;
        let probed = probe(&deployment(""), false);
        assert_eq!(probed.memory_limits, None, "no limits asked");
        d.services[0].memory_limit_mib = None;
        let off = probe(&d, false);
        assert_eq!(
            (off.deadline, off.cpusets),
            (None, None),
            "realtime off asks nothing"
        );
    }
}
