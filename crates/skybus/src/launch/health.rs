//! The launcher's health monitor: reads every flying service's status page (its heartbeat is
//! each task's last release) and says when a task is hung — no release for its service's
//! heartbeat timeout: stopped, dead in a loop, starved — or overrunning — more deadline misses
//! in a row than the service allows. The supervisor then acts per `on_unhealthy`.

use crate::config::Plan;
use crate::status::{self, Mapped, ServicePage};
use std::collections::HashMap;
use std::sync::atomic::Ordering::{Acquire, Relaxed};

/// Why a task is unhealthy.
#[derive(Debug, Clone, PartialEq)]
pub enum Unhealthy {
    /// The task's heartbeat stopped.
    Hung {
        /// The task.
        task: String,
        /// How long it has been silent.
        silent_ns: u64,
    },
    /// A reader of the task rejected more samples in a second than its table allows.
    Rejecting {
        /// The task.
        task: String,
        /// Rejections over the last second.
        per_second: u64,
    },
    /// The task missed its deadline more times in a row than the deployment allows.
    Overrunning {
        /// The task.
        task: String,
        /// Consecutive misses of its own.
        misses: u64,
    },
}

/// The pages of the incarnations being watched.
#[derive(Default)]
pub struct HealthMonitor {
    pages: HashMap<(usize, u32), Mapped<ServicePage>>,
    /// Per incarnation and task slot: (start of the current second, rejections at its start).
    rejections: HashMap<(usize, u32, usize), (u64, u64)>,
}

impl HealthMonitor {
    /// Checks incarnation `inc` of service `i`, flying since `since_ns` (CLOCK_MONOTONIC: the
    /// later of its start and the epoch), at `now`.
    pub fn check(
        &mut self,
        plan: &Plan,
        i: usize,
        inc: u32,
        since_ns: u64,
        now: u64,
    ) -> Option<Unhealthy> {
        let spec = &plan.deployment.services[i];
        if !self.pages.contains_key(&(i, inc)) {
            let path = status::service_path(&plan.domain_prefix, &spec.name, inc);
            let page = Mapped::<ServicePage>::open(&path).ok()?;
            self.pages.insert((i, inc), page);
        }
        let p = self.pages[&(i, inc)].get();
        if p.magic.load(Acquire) != status::MAGIC || p.state.load(Acquire) != status::STATE_FLYING {
            return None;
        }
        let n = (p.claimed_tasks.load(Relaxed) as usize).min(status::MAX_TASKS);
        for slot in &p.tasks[..n] {
            if slot.ready.load(Acquire) != 1 {
                continue;
            }
            let name = slot.name.get();
            let period_us = slot.period_ns.load(Relaxed) / 1000;
            let heard = slot.last_release_ns.load(Relaxed).max(since_ns);
            let silent = now.saturating_sub(heard);
            let misses = slot.longest_miss_run.load(Relaxed);
            let hung = silent > spec.heartbeat_timeout_ns(period_us);
            let overrunning =
                spec.max_consecutive_misses > 0 && misses >= spec.max_consecutive_misses;
            // A task starved by a task above it on its core that is past its own deadline is
            // that task's victim: the culprit is found by its own heartbeat, and acted on.
            if (hung || overrunning) && self.late_above(slot, now).is_some() {
                continue;
            }
            if hung {
                return Some(Unhealthy::Hung {
                    task: name,
                    silent_ns: silent,
                });
            }
            if overrunning {
                return Some(Unhealthy::Overrunning { task: name, misses });
            }
        }
        let limit = plan
            .deployment
            .health_rule(spec, crate::config::ErrorKind::InputRejections)
            .per_second
            .unwrap_or(u64::MAX);
        let n_ports = (p.claimed_ports.load(Relaxed) as usize).min(status::MAX_PORTS);
        for (t, slot) in p.tasks[..n].iter().enumerate() {
            let rejected: u64 = p.ports[..n_ports]
                .iter()
                .filter(|q| q.ready.load(Acquire) == 1 && q.task.load(Relaxed) == t as u64)
                .map(|q| q.rejected.load(Relaxed))
                .sum();
            let window = self
                .rejections
                .entry((i, inc, t))
                .or_insert((now, rejected));
            if now - window.0 >= 1_000_000_000 {
                let per_second = rejected - window.1;
                *window = (now, rejected);
                if per_second > limit {
                    return Some(Unhealthy::Rejecting {
                        task: slot.name.get(),
                        per_second,
                    });
                }
            }
        }
        None
    }

    /// Starts watching incarnation `inc` of service `i` (its page, once it exists), so that
    /// [`HealthMonitor::late_above`] sees its tasks before the first [`HealthMonitor::check`].
    pub fn watch(&mut self, plan: &Plan, i: usize, inc: u32) {
        if !self.pages.contains_key(&(i, inc)) {
            let spec = &plan.deployment.services[i];
            let path = status::service_path(&plan.domain_prefix, &spec.name, inc);
            if let Ok(page) = Mapped::<ServicePage>::open(&path) {
                self.pages.insert((i, inc), page);
            }
        }
    }

    /// The task on `victim`'s core, above its priority, whose release in progress is past its
    /// deadline at `now` (its name), if any: under SCHED_FIFO it takes every lower task's time.
    pub fn late_above(&self, victim: &status::TaskSlot, now: u64) -> Option<String> {
        let (core, priority) = (victim.core.load(Relaxed), victim.priority.load(Relaxed));
        self.pages.values().find_map(|page| {
            let p = page.get();
            if p.magic.load(Acquire) != status::MAGIC
                || p.state.load(Acquire) != status::STATE_FLYING
            {
                return None;
            }
            let n = (p.claimed_tasks.load(Relaxed) as usize).min(status::MAX_TASKS);
            p.tasks[..n].iter().find_map(|s| {
                let since = s.running_since_ns.load(Relaxed);
                let late = since != 0 && now > since + s.deadline_ns.load(Relaxed);
                (s.ready.load(Acquire) == 1
                    && late
                    && s.core.load(Relaxed) == core
                    && s.priority.load(Relaxed) > priority)
                    .then(|| s.name.get())
            })
        })
    }

    /// Forgets an incarnation that ended.
    pub fn forget(&mut self, i: usize, inc: u32) {
        self.pages.remove(&(i, inc));
        self.rejections.retain(|k, _| (k.0, k.1) != (i, inc));
    }
}
