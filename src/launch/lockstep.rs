//! Lockstep: the whole deployment in one process on a virtual clock. Every task of every service
//! is built in one thread, on the real bus (its own iceoryx2 domain), and stepped release by
//! release in logical-time order — no sleeping, no scheduling, no deadline can be missed.
//!
//! Because readers follow the LET rule, a real multi-process run without deadline misses must
//! produce exactly the same streams as this; `tests/determinism.rs` checks that. Lockstep is
//! also how a test counts allocations on the real task path, and a fast way to fly a scenario.

use super::collect;
use super::plan::{admit, assignments, Plan, RefusalError};
use super::recorder::Taps;
use crate::bus::Domain;
use crate::config::LoadedDeployment;
use crate::exec::{Release, Task};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What a lockstep run produced.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct LockstepReport {
    pub mode: String,
    pub deployment: String,
    pub duration_s: f64,
    pub seed: u64,
    pub releases: u64,
    /// The sections the deployment's bundle scored (the flight bundle: `flight`).
    #[serde(flatten)]
    pub sections: std::collections::BTreeMap<String, serde_json::Value>,
    /// What a person reads of them (not in the JSON).
    #[serde(skip)]
    pub section_text: Vec<String>,
    /// What the recorder kept.
    pub recording: crate::report::RecordingReport,
}

/// One task with its timing, as the lockstep loop sees it.
pub struct SteppedTask {
    pub name: String,
    pub priority: i32,
    pub period_ns: u64,
    pub deadline_ns: u64,
    pub offset_ns: u64,
    /// Background class (may allocate and run long by design; outside the response-time analysis).
    pub background: bool,
    /// The topics it writes.
    pub outputs: Vec<String>,
    pub task: Box<dyn Task>,
}

/// Builds every task of the deployment in the calling thread (ordered by priority, highest first).
pub fn build_all(plan: &Plan, domain: &Domain) -> Result<Vec<SteppedTask>, String> {
    build_with(plan, |s, t| {
        let node = format!("lockstep.{}.{}", s.name, t.name);
        plan.bundle.build_task(plan, t, domain, &node)
    })
}

/// Builds every task with `make`, with its timing from the plan, connected and warmed up in
/// priority order (highest first).
pub fn build_with(
    plan: &Plan,
    mut make: impl FnMut(
        &crate::config::ServiceSpec,
        &crate::config::TaskSpec,
    ) -> Result<Box<dyn Task>, String>,
) -> Result<Vec<SteppedTask>, String> {
    let mut out = Vec::new();
    for (s, t) in plan.deployment.tasks() {
        let a = plan
            .assignment(&s.name, &t.name)
            .ok_or("missing assignment")?;
        out.push(SteppedTask {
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

/// Steps `st` if it is released at logical time `t`; says whether it was.
pub fn step_one(st: &mut SteppedTask, t: u64) -> bool {
    if t < st.offset_ns || (t - st.offset_ns) % st.period_ns != 0 {
        return false;
    }
    st.task.step(&Release {
        index: (t - st.offset_ns) / st.period_ns,
        logical_ns: t,
        valid_from_ns: t + st.deadline_ns,
        period_ns: st.period_ns,
    });
    true
}

/// A plan for an in-process run (no run directory needed by the tasks).
pub fn plan_for(loaded: &LoadedDeployment, domain: &Domain) -> Result<Plan, RefusalError> {
    let schedule = admit(loaded)?;
    Ok(Plan {
        deployment: loaded.deployment.clone(),
        files: loaded.files.clone(),
        catalog: loaded.catalog.clone(),
        domain_prefix: domain.prefix().to_string(),
        run_dir: String::new(),
        assignments: assignments(&schedule, &loaded.deployment),
        faults: Vec::new(),
        bundle: loaded.bundle,
    })
}

/// Flies `loaded` in lockstep, recording its `[record]` topics to `out/record/`.
pub fn run(
    loaded: &LoadedDeployment,
    duration_s: Option<f64>,
    out: &Path,
    record: Option<&Path>,
) -> Result<LockstepReport, String> {
    let mcap = record.map_or_else(|| out.join("record.mcap"), Path::to_path_buf);
    if let Some(h) = loaded.deployment.helpers.first() {
        return Err(format!(
            "--lockstep cannot step helper `{}`: it is a process of its own that runs in real time; fly this deployment with `run`",
            h.name
        ));
    }
    if !loaded.deployment.externals.is_empty() {
        let names: Vec<_> = loaded
            .deployment
            .externals
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        return Err(format!(
            "--lockstep cannot run this deployment: external participants {names:?} are not started by skybus and cannot follow a virtual clock; run it without --lockstep"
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
    // One process can build only the kinds compiled into it; any other binary's tasks are
    // stepped in their own processes, on the launcher's virtual clock.
    let in_process = loaded
        .deployment
        .tasks()
        .all(|(_, t)| loaded.bundle.builds(&t.kind));
    let domain = Domain::new_for_this_process().map_err(|e| e.to_string())?;
    domain.remove_leftovers();
    let result = (|| -> Result<LockstepReport, String> {
        if !in_process {
            return across_processes(&loaded, &domain, out, &mcap);
        }
        let plan = plan_for(&loaded, &domain).map_err(|e| e.to_string())?;
        let d = &plan.deployment;
        let mut rec = loaded.bundle.evaluator(&loaded.deployment);
        let mut taps = Taps::open(
            &domain,
            "lockstep.recorder",
            &recorded_topics(&plan),
            &out.join("record"),
            &mcap,
        )?
        .with_writer_thread()?;
        let mut tasks = build_all(&plan, &domain)?;
        let tick = d.base_tick_us * 1000;
        let end = d.duration_ns();
        let mut releases = 0;
        let mut t = 0;
        // Only the taps of topics whose writers released this tick have anything to read
        // (every task publishes within its step), in the order a full poll would read them.
        let writes: Vec<Vec<usize>> = tasks
            .iter()
            .map(|st| st.outputs.iter().filter_map(|o| taps.index_of(o)).collect())
            .collect();
        let mut due: Vec<usize> = Vec::with_capacity(writes.iter().map(Vec::len).sum());
        while t < end {
            due.clear();
            for (st, w) in tasks.iter_mut().zip(&writes) {
                if step_one(st, t) {
                    releases += 1;
                    due.extend_from_slice(w);
                }
            }
            due.sort_unstable();
            due.dedup();
            taps.poll_taps(&due, &mut rec);
            t += tick;
        }
        // Anything published outside a writer's own step (none today) is still recorded.
        taps.poll(&mut rec);
        drop(tasks);
        finish(d, "lockstep", releases, rec, taps, out)
    })();
    domain.remove_all();
    let r = result?;
    std::fs::write(
        out.join("lockstep.json"),
        serde_json::to_string_pretty(&r).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    Ok(r)
}

/// The `[record]` topics with their layouts.
pub fn recorded_topics(plan: &Plan) -> Vec<(String, crate::msg::MessageLayout)> {
    let topics = plan.deployment.topics(&plan.catalog);
    plan.deployment
        .record
        .topics
        .iter()
        .map(|t| (t.clone(), topics[t].layout.clone()))
        .collect()
}

/// Plots and the report of a finished lockstep run.
fn finish(
    d: &crate::config::Deployment,
    mode: &str,
    releases: u64,
    mut rec: Box<dyn crate::config::Evaluator>,
    taps: Taps,
    out: &Path,
) -> Result<LockstepReport, String> {
    let recording = taps.finish(&mut rec);
    if let Some(e) = &recording.error {
        return Err(format!("the recording is incomplete: {e}"));
    }
    let plots = collect::plots_dir(out)?;
    rec.plots(&plots, &format!("{} ({mode})", d.name))?;
    let sections = rec.sections(d);
    Ok(LockstepReport {
        mode: mode.into(),
        deployment: d.name.clone(),
        duration_s: d.duration_s,
        seed: d.seed,
        releases,
        section_text: sections.iter().map(|s| s.text.clone()).collect(),
        sections: sections.into_iter().map(|s| (s.name, s.value)).collect(),
        recording,
    })
}

/// Lockstep with every service in its own process: the launcher owns the virtual clock. At
/// each tick with a release it tells every service with a task due `STEP t` and waits until all
/// answer `DONE t`, then the recorder polls. Since every output is valid only from t + its LET,
/// the services step concurrently and the streams are those of the in-process lockstep.
fn across_processes(
    loaded: &LoadedDeployment,
    domain: &Domain,
    out: &Path,
    mcap: &Path,
) -> Result<LockstepReport, String> {
    use std::io::Write;
    use std::time::Duration;
    std::fs::create_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let run_dir = std::fs::canonicalize(out).map_err(|e| e.to_string())?;
    let mut plan = plan_for(loaded, domain).map_err(|e| e.to_string())?;
    plan.run_dir = run_dir.display().to_string();
    domain
        .install_global(&run_dir.join("iceoryx2.toml"))
        .map_err(|e| e.to_string())?;
    let plan_path = run_dir.join("plan.json");
    std::fs::write(
        &plan_path,
        serde_json::to_string_pretty(&plan).map_err(|e| e.to_string())?,
    )
    .map_err(|e| e.to_string())?;
    let d = &plan.deployment;
    let mut rec = loaded.bundle.evaluator(&loaded.deployment);
    let mut taps = Taps::open(
        domain,
        "lockstep.recorder",
        &recorded_topics(&plan),
        &out.join("record"),
        mcap,
    )?;
    let bin_dir = crate::config::catalog::default_bin_dir();
    let (tx, rx) = std::sync::mpsc::channel::<(usize, u32, String)>();
    let mut running = Vec::new();
    for i in 0..d.services.len() {
        running.push(Some(
            super::spawn_service(&bin_dir, &plan_path, &plan, i, 0, &tx)
                .map_err(|e| e.to_string())?,
        ));
    }
    // Waits until every service in `who` has said `word`.
    let wait_for = |who: &[usize],
                    word: &str,
                    running: &mut Vec<Option<super::Running>>|
     -> Result<(), String> {
        let mut pending: Vec<usize> = who.to_vec();
        while !pending.is_empty() {
            match rx.recv_timeout(Duration::from_secs(60)) {
                Ok((i, _, line)) if line.trim() == word => pending.retain(|&p| p != i),
                Ok(_) => {}
                Err(_) => {
                    super::stop_all(running);
                    let names: Vec<_> = pending
                        .iter()
                        .map(|&i| d.services[i].name.as_str())
                        .collect();
                    return Err(format!(
                        "lockstep: {names:?} did not answer `{word}` (crashed or hung)"
                    ));
                }
            }
        }
        Ok(())
    };
    let all: Vec<usize> = (0..d.services.len()).collect();
    let say = |running: &mut Vec<Option<super::Running>>, i: usize, text: &str| {
        if let Some(s) = running[i].as_mut().and_then(|r| r.stdin.as_mut()) {
            let _ = writeln!(s, "{text}");
            let _ = s.flush();
        }
    };
    let result = (|| -> Result<u64, String> {
        wait_for(&all, "READY", &mut running)?;
        for &i in &all {
            say(&mut running, i, "LOCKSTEP");
        }
        wait_for(&all, "CONNECTED", &mut running)?;
        let due = |i: usize, t: u64| {
            d.services[i]
                .tasks
                .iter()
                .filter(|k| {
                    let (o, p) = (k.offset_us * 1000, k.period_us * 1000);
                    t >= o && (t - o) % p == 0
                })
                .count() as u64
        };
        let (tick, end) = (d.base_tick_us * 1000, d.duration_ns());
        let mut releases = 0;
        let mut t = 0;
        while t < end {
            let now: Vec<usize> = all.iter().copied().filter(|&i| due(i, t) > 0).collect();
            if !now.is_empty() {
                for &i in &now {
                    say(&mut running, i, &format!("STEP {t}"));
                    releases += due(i, t);
                }
                wait_for(&now, &format!("DONE {t}"), &mut running)?;
                taps.poll(&mut rec);
            }
            t += tick;
        }
        for &i in &all {
            say(&mut running, i, "END");
        }
        for r in running.iter_mut().flatten() {
            r.stdin = None;
            let _ = r.child.wait();
        }
        Ok(releases)
    })();
    super::stop_all(&mut running);
    let releases = result?;
    finish(d, "lockstep-processes", releases, rec, taps, out)
}
