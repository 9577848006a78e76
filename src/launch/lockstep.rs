//! Lockstep: the whole deployment in one process on a virtual clock. Every task of every service
//! is built in one thread, on the real bus (its own iceoryx2 domain), and stepped release by
//! release in logical-time order — no sleeping, no scheduling, no deadline can be missed.
//!
//! Because readers follow the LET rule, a real multi-process run without deadline misses must
//! produce exactly the same streams as this; `tests/determinism.rs` checks that. Lockstep is
//! also how a test counts allocations on the real task path, and a fast way to fly a scenario.

use super::plan::{admit, assignments, Plan, RefusalError};
use super::recorder::{Recording, Taps};
use crate::bus::Domain;
use crate::config::LoadedDeployment;
use crate::exec::{Release, Task};
use crate::report::{build, FlightReport};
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
    pub flight: FlightReport,
    /// (topic, rows recorded).
    pub recorded: Vec<(String, u64)>,
}

/// One task with its timing, as the lockstep loop sees it.
pub struct SteppedTask {
    pub name: String,
    pub priority: i32,
    pub period_ns: u64,
    pub deadline_ns: u64,
    pub offset_ns: u64,
    pub task: Box<dyn Task>,
}

/// Builds every task of the deployment in the calling thread (ordered by priority, highest first).
pub fn build_all(plan: &Plan, domain: &Domain) -> Result<Vec<SteppedTask>, String> {
    let mut out = Vec::new();
    for (s, t) in plan.deployment.tasks() {
        let a = plan
            .assignment(&s.name, &t.name)
            .ok_or("missing assignment")?;
        let node = format!("lockstep.{}.{}", s.name, t.name);
        out.push(SteppedTask {
            name: t.name.clone(),
            priority: a.priority,
            period_ns: t.period_us * 1000,
            deadline_ns: t.deadline_us() * 1000,
            offset_ns: t.offset_us * 1000,
            task: crate::tasks::build(plan, t, domain, &node)?,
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
    let mut n = 0;
    for st in tasks.iter_mut() {
        if t >= st.offset_ns && (t - st.offset_ns) % st.period_ns == 0 {
            let index = (t - st.offset_ns) / st.period_ns;
            st.task.step(&Release {
                index,
                logical_ns: t,
                valid_from_ns: t + st.deadline_ns,
                period_ns: st.period_ns,
            });
            n += 1;
        }
    }
    n
}

/// A plan for an in-process run (no run directory needed by the tasks).
pub fn plan_for(loaded: &LoadedDeployment, domain: &Domain) -> Result<Plan, RefusalError> {
    let schedule = admit(loaded)?;
    Ok(Plan {
        deployment: loaded.deployment.clone(),
        aircraft_toml: loaded.aircraft_toml.clone(),
        aircraft_origin: loaded.aircraft_origin.clone(),
        files: loaded.files.clone(),
        catalog: loaded.catalog.clone(),
        domain_prefix: domain.prefix().to_string(),
        run_dir: String::new(),
        assignments: assignments(&schedule),
    })
}

/// Flies `loaded` in lockstep, recording its `[record]` topics to `out/record/`.
pub fn run(
    loaded: &LoadedDeployment,
    duration_s: Option<f64>,
    out: &Path,
) -> Result<LockstepReport, String> {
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
    // One process on a virtual clock can build only the kinds compiled into it.
    for (s, t) in loaded.deployment.tasks() {
        if crate::config::TaskKind::from_name(&t.kind).is_none() {
            return Err(format!(
                "--lockstep runs every task in this one process and can build only the flight bundle's kinds; task `{}` of service `{}` is kind `{}` from `{}`: run the deployment without --lockstep",
                t.name,
                s.name,
                t.kind,
                loaded.catalog.binaries.get(&s.name).map(String::as_str).unwrap_or("?")
            ));
        }
    }
    let mut loaded = loaded.clone();
    if let Some(d) = duration_s {
        loaded.deployment.duration_s = d;
        loaded
            .deployment
            .validate(&loaded.origin)
            .map_err(|e| e.to_string())?;
    }
    let domain = Domain::new_for_this_process().map_err(|e| e.to_string())?;
    domain.remove_leftovers();
    let result = (|| -> Result<LockstepReport, String> {
        let plan = plan_for(&loaded, &domain).map_err(|e| e.to_string())?;
        let d = &plan.deployment;
        let topics = d.topics(&plan.catalog);
        let record: Vec<_> = d
            .record
            .topics
            .iter()
            .filter_map(|t| Some((t.clone(), topics[t].msg?)))
            .collect();
        let mut rec = Recording::default();
        let mut taps = Taps::open(&domain, "lockstep.recorder", &record, &out.join("record"))?;
        let mut tasks = build_all(&plan, &domain)?;
        let tick = d.base_tick_us * 1000;
        let end = d.duration_ns();
        let mut releases = 0;
        let mut t = 0;
        while t < end {
            releases += step_tick(&mut tasks, t);
            taps.poll(&mut rec);
            t += tick;
        }
        drop(tasks);
        taps.finish(&mut rec);
        let plots = out.join("plots");
        std::fs::create_dir_all(&plots).map_err(|e| e.to_string())?;
        crate::report::plot::bank_capture(
            &plots.join("bank_capture.svg"),
            &format!("{} (lockstep): flown trajectory", d.name),
            &rec.trajectory(4000),
        )?;
        crate::report::plot::prediction_error(
            &plots.join("deck_prediction_error.svg"),
            &rec.prediction_errors(),
        )?;
        Ok(LockstepReport {
            mode: "lockstep".into(),
            deployment: d.name.clone(),
            duration_s: d.duration_s,
            seed: d.seed,
            releases,
            flight: build::flight(d, &rec),
            recorded: rec.rows.clone(),
        })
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
