//! Lockstep: the whole deployment on a virtual clock, in logical-time order — no sleeping, no
//! scheduling, no deadline can be missed.
//!
//! The launcher starts one *host* process per group of services one binary can build (see
//! [`super::host`]): the flight bundle's binaries each build every flight kind, so the default
//! deployment is one host, and a user's binary hosts its services beside it. A host alone steps
//! the whole run itself and records it; several hosts are stepped in rounds (`UNTIL h`, then
//! every `DONE h`), the launcher recording between rounds. Since every output is valid only
//! from t + its LET, a host may step ahead of the hosts it reads from by their writers'
//! deadlines ([`super::pacing`]), and the streams are those a miss-free real run must produce
//! (`tests/determinism.rs`). The bundles then score the recording as
//! they score a real run.

use super::collect;
use super::hosts::Hosts;
use super::plan::{admit, assignments, Plan, RefusalError};
use super::recorder::Taps;
use crate::bus::Domain;
use crate::config::{LoadedDeployment, ServiceSpec, TaskSpec};
use crate::exec::{Release, Task};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What a lockstep run produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LockstepReport {
    /// Always `lockstep`.
    pub mode: String,
    /// The deployment's name.
    pub deployment: String,
    /// Logical time stepped, s.
    pub duration_s: f64,
    /// The simulators' seed.
    pub seed: u64,
    /// Releases stepped over every task.
    pub releases: u64,
    /// Host processes that stepped it.
    pub hosts: usize,
    /// Rounds in which the launcher stepped them: 1 for a host alone, which steps the whole
    /// run itself; several step apart as far as LET allows ([`super::pacing`]), each round
    /// through many release instants.
    #[serde(default)]
    pub rounds: u64,
    /// The sections the deployment's bundles scored (the flight bundle: `flight`).
    #[serde(flatten)]
    pub sections: std::collections::BTreeMap<String, serde_json::Value>,
    /// What a person reads of them (not in the JSON).
    #[serde(skip)]
    pub section_text: Vec<String>,
    /// What the recorder kept.
    pub recording: crate::report::RecordingReport,
    /// The deployment's `[[expect]]`, checked against the recording and this report.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub expectations: Vec<crate::report::ExpectationResult>,
}

/// One task with its timing, as a stepping loop sees it.
pub struct SteppedTask {
    /// The service the task belongs to.
    pub service: String,
    /// The task's name.
    pub name: String,
    /// Rate-monotonic priority: orders the tasks released at one instant.
    pub priority: i32,
    /// Release period.
    pub period_ns: u64,
    /// End of the LET, where outputs become visible.
    pub deadline_ns: u64,
    /// First release.
    pub offset_ns: u64,
    /// Background class (may allocate and run long by design; outside the response-time analysis).
    pub background: bool,
    /// The topics it writes.
    pub outputs: Vec<String>,
    /// The task itself.
    pub task: Box<dyn Task>,
}

/// Builds the plan's tasks that `pick` selects with `make`, with their timing from the plan,
/// connected and warmed up in priority order (highest first).
pub fn build_with(
    plan: &Plan,
    mut pick: impl FnMut(&ServiceSpec, &TaskSpec) -> bool,
    mut make: impl FnMut(&ServiceSpec, &TaskSpec) -> Result<Box<dyn Task>, String>,
) -> Result<Vec<SteppedTask>, String> {
    let mut out = Vec::new();
    for (s, t) in plan.deployment.tasks().filter(|(s, t)| pick(s, t)) {
        let a = plan
            .assignment(&s.name, &t.name)
            .ok_or("missing assignment")?;
        out.push(SteppedTask {
            service: s.name.clone(),
            name: t.name.clone(),
            priority: a.priority,
            period_ns: t.period_us * 1000,
            deadline_ns: t.deadline_us() * 1000,
            offset_ns: t.offset_us * 1000,
            background: t.is_background(),
            outputs: t.outputs.values().cloned().collect(),
            task: make(s, t)?,
        });
    }
    out.sort_by(|a, b| b.priority.cmp(&a.priority).then(a.name.cmp(&b.name)));
    for t in out.iter_mut() {
        t.task.connect();
    }
    for t in out.iter_mut() {
        t.task.warm_up();
    }
    Ok(out)
}

/// Steps every task released at logical time `t` (ns). Returns the number of releases.
pub fn step_tick(tasks: &mut [SteppedTask], t: u64) -> u64 {
    tasks.iter_mut().map(|st| step_one(st, t) as u64).sum()
}

/// The releases of a set of tasks, `(offset, period)` ns each, in logical-time order: a
/// stepping loop goes from one instant with a release to the next instead of through every
/// base tick between them (most of a 100 µs grid under 1 kHz tasks releases nothing). The
/// instants are those [`released_at`] finds on the grid: offsets and periods are multiples
/// of the base tick (the deployment's validation refuses others).
#[derive(Debug, Clone)]
pub struct Calendar {
    /// Per task: its next release and its period.
    next: Vec<(u64, u64)>,
}

impl Calendar {
    /// The calendar of tasks of `timings` (offset, period), from logical time 0.
    pub fn new(timings: impl IntoIterator<Item = (u64, u64)>) -> Self {
        Self {
            next: timings.into_iter().map(|(o, p)| (o, p.max(1))).collect(),
        }
    }

    /// The next instant at which some task is released, if any task is.
    pub fn next_instant(&self) -> Option<u64> {
        self.next.iter().map(|&(t, _)| t).min()
    }

    /// Whether task `i` is released at `t` (the next instant, or earlier: never), and if so
    /// moves it on to its next release.
    pub fn take(&mut self, i: usize, t: u64) -> bool {
        let (next, period) = &mut self.next[i];
        if *next != t {
            return false;
        }
        *next += *period;
        true
    }
}

/// Whether a task of this timing is released at logical time `t`.
pub fn released_at(offset_ns: u64, period_ns: u64, t: u64) -> bool {
    t >= offset_ns && (t - offset_ns) % period_ns == 0
}

/// Steps `st` if it is released at logical time `t`; says whether it was.
pub fn step_one(st: &mut SteppedTask, t: u64) -> bool {
    let released = released_at(st.offset_ns, st.period_ns, t);
    if released {
        step_at(st, t);
    }
    released
}

/// Steps `st`'s release at logical time `t` (a [`Calendar`] said it is one).
pub fn step_at(st: &mut SteppedTask, t: u64) {
    st.task.step(&Release {
        index: (t - st.offset_ns) / st.period_ns,
        logical_ns: t,
        valid_from_ns: t + st.deadline_ns,
        period_ns: st.period_ns,
    });
}

/// A plan for a stepped run (lockstep, replay, tests that step tasks in one process).
pub fn plan_for(loaded: &LoadedDeployment, domain: &Domain) -> Result<Plan, RefusalError> {
    let schedule = admit(loaded)?;
    Ok(Plan {
        origin: loaded.origin.clone(),
        deployment: loaded.deployment.clone(),
        files: loaded.files.clone(),
        catalog: loaded.catalog.clone(),
        domain_prefix: domain.prefix().to_string(),
        run_dir: String::new(),
        assignments: assignments(&schedule, &loaded.deployment),
        faults: Vec::new(),
        overrides: loaded.overrides.clone(),
        externals_from_receipts: false,
    })
}

/// What a stepped run cannot step: processes that run in real time.
pub fn refuse_unsteppable(loaded: &LoadedDeployment, what: &str) -> Result<(), String> {
    if let Some(h) = loaded.deployment.helpers.first() {
        return Err(format!(
            "{what} cannot step helper `{}`: it is a process of its own that runs in real time; fly this deployment with `run`",
            h.name
        ));
    }
    Ok(())
}

/// Flies `loaded` in lockstep, recording its `[record]` topics to `out/record/` and the MCAP
/// file (`record`, default `out/record.mcap`).
pub fn run(
    loaded: &LoadedDeployment,
    duration_s: Option<f64>,
    out: &Path,
    record: Option<&Path>,
) -> Result<LockstepReport, String> {
    refuse_unsteppable(loaded, "--lockstep")?;
    if !loaded.deployment.externals.is_empty() {
        let names: Vec<_> = loaded
            .deployment
            .externals
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        return Err(format!(
            "--lockstep cannot run this deployment: external participants {names:?} are not started by skybus and cannot follow a virtual clock; run it without --lockstep (or replay its recording)"
        ));
    }
    let mut loaded = loaded.clone();
    if let Some(d) = duration_s {
        loaded.deployment.duration_s = d;
        loaded
            .deployment
            .validate(&loaded.origin)
            .map_err(|e| e.to_string())?;
    }
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let run_dir = std::fs::canonicalize(out).map_err(|e| e.to_string())?;
    let mcap = record.map_or_else(|| run_dir.join("record.mcap"), Path::to_path_buf);
    let mcap = std::path::absolute(&mcap).unwrap_or(mcap);
    let domain = Domain::new_for_this_process().map_err(|e| e.to_string())?;
    domain.remove_leftovers();
    let result = (|| {
        let mut plan = plan_for(&loaded, &domain).map_err(|e| e.to_string())?;
        plan.run_dir = run_dir.display().to_string();
        let plan_path = write_plan(&plan, &domain, &run_dir)?;
        let mut hosts = Hosts::start(&plan, &plan_path, &[], Some(&mcap))?;
        let (stepped, recording) = if hosts.len() == 1 {
            let (releases, recording) = hosts.run_alone(plan.deployment.duration_ns())?;
            let stepped = Stepped {
                releases,
                hosts: 1,
                rounds: 1,
            };
            (stepped, recording)
        } else {
            step_hosts(&plan, &domain, &mut hosts, &run_dir, &mcap)?
        };
        hosts.end()?;
        if let Some(e) = &recording.error {
            return Err(format!("the recording is incomplete: {e}"));
        }
        finish(&plan, "lockstep", stepped, recording, &mcap, &run_dir)
    })();
    domain.remove_all();
    let r = result?;
    std::fs::write(
        run_dir.join("lockstep.json"),
        serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    Ok(r)
}

/// Writes the run's iceoryx2 config and `plan.json`; returns the plan's path.
pub fn write_plan(
    plan: &Plan,
    domain: &Domain,
    run_dir: &Path,
) -> Result<std::path::PathBuf, String> {
    domain
        .install_global(&run_dir.join("iceoryx2.toml"))
        .map_err(|e| e.to_string())?;
    let plan_path = run_dir.join("plan.json");
    std::fs::write(
        &plan_path,
        serde_json::to_string_pretty(plan).map_err(|e| e.to_string())?,
    )
    .map_err(|e| format!("{}: {e}", plan_path.display()))?;
    Ok(plan_path)
}

/// Several hosts: paced apart as LET allows ([`super::pacing`]), the launcher recording after
/// every round.
fn step_hosts(
    plan: &Plan,
    domain: &Domain,
    hosts: &mut Hosts,
    run_dir: &Path,
    mcap: &Path,
) -> Result<(Stepped, crate::report::RecordingReport), String> {
    let mut taps = Taps::open(
        domain,
        "lockstep.recorder",
        &recorded_topics(plan),
        &run_dir.join("record"),
        mcap,
    )?
    .with_attachment(super::recording::attachment_of(plan))?
    .with_writer_thread()?;
    let recorded: Vec<String> = recorded_topics(plan).into_iter().map(|(t, _)| t).collect();
    let pacing = hosts.pacing(plan, &recorded);
    let end = plan.deployment.duration_ns();
    let (releases, rounds) = hosts.run_paced(
        &pacing,
        end,
        |_| {},
        || {
            taps.poll(&mut ());
        },
    )?;
    let stepped = Stepped {
        releases,
        hosts: hosts.len(),
        rounds,
    };
    Ok((stepped, taps.finish(&mut ())))
}

/// The `[record]` topics with their layouts, and every topic a replay must feed
/// ([`super::replay::boundary_topics`]: gateways' outputs, external participants' topics), so
/// that every recording replays.
pub fn recorded_topics(plan: &Plan) -> Vec<(String, crate::msg::MessageLayout)> {
    let topics = plan.deployment.topics(&plan.catalog);
    let mut names: Vec<String> = plan.deployment.record.topics.clone();
    let expected = super::expect::recorded_topics(&plan.deployment);
    for t in super::replay::boundary_topics(&plan.deployment, &plan.catalog)
        .into_iter()
        .chain(expected)
    {
        // An external participant's samples have no logical time of their own: its
        // consumers' receipts (below) are what a replay needs.
        let external = topics.get(&t).is_some_and(|i| i.external);
        if !names.contains(&t) && !external {
            names.push(t);
        }
    }
    let mut recorded: Vec<(String, crate::msg::MessageLayout)> = names
        .into_iter()
        .filter_map(|t| topics.get(&t).map(|i| (t, i.layout.clone())))
        .collect();
    recorded.extend(
        super::replay::receipts(&plan.deployment, &plan.catalog)
            .into_iter()
            .map(|r| (r.receipt, r.layout)),
    );
    recorded
}

/// How a stepped run was stepped.
struct Stepped {
    releases: u64,
    hosts: usize,
    rounds: u64,
}

/// Plots, the bundles' sections and the report of a finished stepped run.
fn finish(
    plan: &Plan,
    mode: &str,
    Stepped {
        releases,
        hosts,
        rounds,
    }: Stepped,
    recording: crate::report::RecordingReport,
    mcap: &Path,
    run_dir: &Path,
) -> Result<LockstepReport, String> {
    let d = &plan.deployment;
    let plots = collect::plots_dir(run_dir)?;
    let (sections, errors) = collect::evaluate(plan, mcap, &plots, &format!("{} ({mode})", d.name));
    if let Some(e) = errors.first() {
        return Err(e.clone());
    }
    let mut r = LockstepReport {
        mode: mode.into(),
        deployment: d.name.clone(),
        duration_s: d.duration_s,
        seed: d.seed,
        releases,
        hosts,
        rounds,
        section_text: sections.iter().map(|s| s.text.clone()).collect(),
        sections: sections.into_iter().map(|s| (s.name, s.value)).collect(),
        recording,
        expectations: Vec::new(),
    };
    r.expectations = super::expectations_of(plan, mcap, &r);
    Ok(r)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every (instant, task) a scan through every base tick finds, in the order it finds them.
    fn scanned(timings: &[(u64, u64)], tick: u64, end: u64) -> Vec<(u64, usize)> {
        let mut out = Vec::new();
        let mut t = 0;
        while t < end {
            for (i, &(o, p)) in timings.iter().enumerate() {
                if released_at(o, p, t) {
                    out.push((t, i));
                }
            }
            t += tick;
        }
        out
    }

    #[test]
    fn the_calendar_releases_what_a_scan_of_every_tick_releases_in_the_same_order() {
        let tick = 100_000;
        // Periods and offsets on the grid, as validation demands: 1 kHz, 100 Hz with an
        // offset, an odd period, a 100 µs task and one first released after the end.
        let timings = [
            (0, 1_000_000),
            (300_000, 10_000_000),
            (0, 700_000),
            (0, 100_000),
            (2_000_000, 1_300_000),
            (90_000_000, 1_000_000),
        ];
        let end = 50_000_000;
        let mut calendar = Calendar::new(timings);
        let mut found = Vec::new();
        while let Some(t) = calendar.next_instant().filter(|&t| t < end) {
            for i in 0..timings.len() {
                if calendar.take(i, t) {
                    found.push((t, i));
                }
            }
        }
        let expected = scanned(&timings, tick, end);
        assert_eq!(found.len(), expected.len());
        assert_eq!(found, expected);
        assert!(!found.iter().any(|&(_, i)| i == 5));
        assert_eq!(Calendar::new([]).next_instant(), None);
    }
}
