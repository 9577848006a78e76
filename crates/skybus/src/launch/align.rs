//! `check --propose-offsets`: phase-aligned offsets (and LETs) for a deployment's chains, checked
//! by the same response-time analysis and chain walk as the deployment itself.

use super::plan::{chain_intervals, chain_stage, schedule};
use crate::config::{Catalog, Deployment};
use crate::report::ChainInterval;
use crate::sched::align::{phase_align, AlignOptions};
use crate::sched::chain::Stage;
use crate::sched::Schedule;
use serde::Serialize;
use std::collections::BTreeMap;

/// One task's proposed timing, beside what the deployment has.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct TimingChange {
    /// The task's service.
    pub service: String,
    /// The task.
    pub task: String,
    /// Proposed offset.
    pub offset_us: u64,
    /// Proposed deadline (LET).
    pub deadline_us: u64,
    /// The deployment's offset.
    pub was_offset_us: u64,
    /// The deployment's deadline.
    pub was_deadline_us: u64,
}

/// A chain's data age by the timeline, before and after.
#[derive(Debug, Clone, Serialize)]
pub struct ChainChange {
    /// The chain's name.
    pub chain: String,
    /// Data age with the deployment's timing (none: not a path).
    pub before: Option<ChainInterval>,
    /// Data age with the proposed timing.
    pub after: Option<ChainInterval>,
}

/// What `check --propose-offsets` proposes.
#[derive(Debug, Clone, Serialize)]
pub struct AlignmentProposal {
    /// Margin kept after each stage's response-time bound.
    pub margin_us: u64,
    /// Whether deadlines were shrunk to the bound plus margin.
    pub shrink_lets: bool,
    /// The tasks whose timing changes.
    pub changes: Vec<TimingChange>,
    /// Every chain, before and after.
    pub chains: Vec<ChainChange>,
    /// What the proposal could not do (a chain across boxes, a task two chains want
    /// differently).
    pub notes: Vec<String>,
}

/// Proposes offsets (and, with `opts.shrink_lets`, LETs) that phase-align every local chain,
/// and returns it with the deployment it makes. The first chain to reach a task decides its
/// timing; lanes of one group get the same. Refused if the result fails the response-time
/// analysis.
pub fn propose(
    d: &Deployment,
    catalog: &Catalog,
    current: &Schedule,
    opts: AlignOptions,
) -> Result<(AlignmentProposal, Deployment), String> {
    let (decided, notes) = decide(d, catalog, current, opts);
    let (proposed, changes) = apply(d, &decided);
    proposed
        .validate("<proposal>")
        .map_err(|e| format!("the proposal is not a valid deployment: {e}"))?;
    let after = schedule(&proposed).map_err(|e| format!("the proposal cannot be analysed: {e}"))?;
    if let Some(v) = after.first_failure() {
        return Err(format!(
            "the proposal fails the response-time analysis: task `{}` on CPU {} (deadline {} µs)",
            v.name,
            v.core,
            v.deadline_ns / 1000
        ));
    }
    let before: BTreeMap<_, _> = chain_intervals(d, catalog, current).into_iter().collect();
    let chains = chain_intervals(&proposed, catalog, &after)
        .into_iter()
        .map(|(chain, after)| ChainChange {
            before: before.get(&chain).cloned().flatten(),
            chain,
            after,
        })
        .collect();
    Ok((
        AlignmentProposal {
            margin_us: opts.margin_ns / 1000,
            shrink_lets: opts.shrink_lets,
            changes,
            chains,
            notes,
        },
        proposed,
    ))
}

/// The stage each chained task is given: (service, task) → (its release and LET, the chain that
/// decided it), the first chain to reach a task deciding it; and why chains or tasks were left.
type Decided = BTreeMap<(String, String), (Stage, String)>;

fn decide(
    d: &Deployment,
    catalog: &Catalog,
    current: &Schedule,
    opts: AlignOptions,
) -> (Decided, Vec<String>) {
    let topics = d.topics(catalog);
    let wcrt = |task: &str| current.verdict(task).and_then(|v| v.wcrt_ns);
    let stage = |service: &str, task: &str| chain_stage(d, service, task);
    let mut decided = Decided::new();
    let mut notes = Vec::new();
    for c in &d.chains {
        let Some(path) = chain_writers(c, &topics, &mut notes) else {
            continue;
        };
        let Some(last) = c.topics.last().and_then(|t| topics.get(t)) else {
            continue;
        };
        let stages: Option<Vec<Stage>> = path.iter().map(|(s, t)| stage(s, t)).collect();
        let wcrts: Option<Vec<u64>> = path.iter().map(|(_, t)| wcrt(t)).collect();
        let (Some(stages), Some(wcrts)) = (stages, wcrts) else {
            notes.push(format!(
                "chain {}: a stage is a background task or has no response time; not aligned",
                c.name
            ));
            continue;
        };
        for reader in &last.readers {
            let Some(consumer) = stage(&reader.0, &reader.1) else {
                continue;
            };
            let (aligned, consumer) = phase_align(&stages, &wcrts, &consumer, opts);
            for (task, s) in path.iter().zip(aligned).chain([(reader, consumer)]) {
                match decided.get(task) {
                    Some((first, by)) if *first != s => notes.push(format!(
                        "task {} (service {}): chain {} would release it at {} µs with LET {} µs; it keeps chain {by}'s {} µs / {} µs",
                        task.1,
                        task.0,
                        c.name,
                        s.offset_ns / 1000,
                        s.let_ns / 1000,
                        first.offset_ns / 1000,
                        first.let_ns / 1000
                    )),
                    Some(_) => {}
                    None => {
                        decided.insert(task.clone(), (s, c.name.clone()));
                    }
                }
            }
        }
    }
    (decided, notes)
}

/// The writers of chain `c`'s topics, in order; `None` (with a note) for a chain that starts on
/// another box or has a topic no task of this deployment writes.
fn chain_writers(
    c: &crate::config::ChainSpec,
    topics: &BTreeMap<String, crate::config::TopicInfo>,
    notes: &mut Vec<String>,
) -> Option<Vec<(String, String)>> {
    if c.remote {
        notes.push(format!(
            "chain {}: it starts on another box; not aligned",
            c.name
        ));
        return None;
    }
    let mut path = Vec::new();
    for t in &c.topics {
        match topics.get(t) {
            Some(info) if !info.external => path.push(info.writer.clone()),
            _ => {
                notes.push(format!(
                    "chain {}: topic `{t}` has no task of this deployment as its writer; not aligned",
                    c.name
                ));
                return None;
            }
        }
    }
    (!path.is_empty()).then_some(path)
}

/// The proposal as a deployment, and what it changes: lanes of a group move together.
fn apply(d: &Deployment, decided: &Decided) -> (Deployment, Vec<TimingChange>) {
    let mut proposed = d.clone();
    let mut changes = Vec::new();
    for ((service, task), (s, _)) in decided {
        let own = d.services.iter().find(|x| &x.name == service);
        let index = own.and_then(|x| x.tasks.iter().position(|t| &t.name == task));
        let group = own.and_then(|x| x.lane_group.clone());
        for svc in proposed
            .services
            .iter_mut()
            .filter(|x| &x.name == service || (group.is_some() && x.lane_group == group))
        {
            let Some(t) = index.and_then(|i| svc.tasks.get_mut(i)) else {
                continue;
            };
            let (offset_us, deadline_us) = (s.offset_ns / 1000, s.let_ns / 1000);
            if (t.offset_us, t.deadline_us()) == (offset_us, deadline_us) {
                continue;
            }
            changes.push(TimingChange {
                service: svc.name.clone(),
                task: t.name.clone(),
                offset_us,
                deadline_us,
                was_offset_us: t.offset_us,
                was_deadline_us: t.deadline_us(),
            });
            t.offset_us = offset_us;
            t.deadline_us = (deadline_us != t.period_us).then_some(deadline_us);
        }
    }
    changes.sort_by(|a, b| (&a.service, &a.task).cmp(&(&b.service, &b.task)));
    (proposed, changes)
}

impl std::fmt::Display for AlignmentProposal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.shrink_lets {
            writeln!(
                f,
                "proposal: every chain phase-aligned, each stage's LET = its WCRT + {} µs (to the tick, at most its period):",
                self.margin_us
            )?;
        } else {
            writeln!(f, "proposal: every chain phase-aligned, LETs kept:")?;
        }
        for c in &self.chains {
            let age = |i: &Option<ChainInterval>| {
                i.as_ref().map_or("—".to_string(), |i| {
                    format!("{:.1}–{:.1} µs", i.age_min_us, i.age_max_us)
                })
            };
            writeln!(
                f,
                "  chain {}: data age {} → {}",
                c.chain,
                age(&c.before),
                age(&c.after)
            )?;
        }
        if self.changes.is_empty() {
            writeln!(f, "  nothing to change: the chains are aligned already")?;
        }
        for c in &self.changes {
            writeln!(
                f,
                "  service {}, task {}: offset_us = {}, deadline_us = {}   (was {}, {})",
                c.service, c.task, c.offset_us, c.deadline_us, c.was_offset_us, c.was_deadline_us
            )?;
        }
        for n in &self.notes {
            writeln!(f, "  note: {n}")?;
        }
        writeln!(
            f,
            "  the proposal passes the response-time analysis on every core"
        )
    }
}
