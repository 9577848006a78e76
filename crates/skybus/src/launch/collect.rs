//! Collecting a finished run into its report: merging the services' metrics files, the
//! recording and the platform monitor's observations, and writing it all out.

use super::plan::Plan;
use super::RunOutcome;
use crate::config::Section;
use crate::exec::monitor::{PlatformObservation, STALL_THRESHOLD_NS};
use crate::metrics::LatencyHistogram;
use crate::report::*;
use crate::sched::Schedule;
use std::collections::BTreeMap;
use std::path::Path;

fn read_metrics(run_dir: &Path) -> Result<Vec<ServiceMetrics>, String> {
    let dir = run_dir.join("metrics");
    let mut out = Vec::new();
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return Ok(out);
    };
    let mut paths: Vec<_> = entries.flatten().map(|e| e.path()).collect();
    paths.sort();
    for p in paths {
        let text = std::fs::read_to_string(&p).map_err(|e| format!("{}: {e}", p.display()))?;
        let m: ServiceMetrics =
            serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))?;
        out.push(m);
    }
    Ok(out)
}

/// Adds the incarnations that died without writing their metrics (SIGKILL, a crash), from the
/// live status pages they left in the domain: what they flew up to their death is not lost.
fn recover_killed(prefix: &str, metrics: &mut Vec<ServiceMetrics>) {
    use crate::status::{self, Mapped, ServicePage};
    use std::sync::atomic::Ordering::{Acquire, Relaxed};
    for (service, incarnation, path) in status::service_pages(prefix) {
        if metrics
            .iter()
            .any(|m| m.service == service && m.incarnation == incarnation)
        {
            continue;
        }
        let Ok(page) = Mapped::<ServicePage>::open(&path) else {
            continue;
        };
        let p = page.get();
        if p.magic.load(Acquire) != status::MAGIC {
            continue;
        }
        let locked = p.memory_locked.load(Relaxed) == 1;
        let n_tasks = (p.claimed_tasks.load(Relaxed) as usize).min(status::MAX_TASKS);
        let tasks = p.tasks[..n_tasks]
            .iter()
            .enumerate()
            .filter(|(_, slot)| slot.ready.load(Acquire) == 1)
            .map(|(i, slot)| task_from_page(p, i, slot, locked))
            .collect();
        metrics.push(ServiceMetrics {
            service,
            incarnation,
            pid: p.pid.load(Relaxed) as u32,
            tasks,
            failures: Vec::new(),
            memory_lock: if locked {
                crate::exec::rt::MemoryLock::All
            } else {
                crate::exec::rt::MemoryLock::None
            },
            memory_lock_error: None,
        });
    }
}

/// Task `i` of a killed incarnation's status page, as a record: its counters, its ports, and
/// the response histogram at the page's resolution (each bucket's count at its upper bound,
/// so percentiles are upper bounds, as `top` shows them).
fn task_from_page(
    p: &crate::status::ServicePage,
    i: usize,
    slot: &crate::status::TaskSlot,
    locked: bool,
) -> TaskRecord {
    use crate::status;
    use std::sync::atomic::Ordering::{Acquire, Relaxed};
    let mut response = LatencyHistogram::new();
    for (b, &c) in slot.buckets().iter().enumerate() {
        for _ in 0..c.min(1_000_000) {
            response.record(status::bucket_upper_ns(b));
        }
    }
    let bits = slot.rt_bits.load(Relaxed);
    let n_ports = (p.claimed_ports.load(Relaxed) as usize).min(status::MAX_PORTS);
    let ports = p.ports[..n_ports]
        .iter()
        .filter(|q| q.ready.load(Acquire) == 1 && q.task.load(Relaxed) == i as u64)
        .map(|q| PortReport {
            topic: q.topic.get(),
            dir: if q.output.load(Relaxed) == 1 {
                "out"
            } else {
                "in"
            }
            .into(),
            published: q.published.load(Relaxed),
            refused: q.refused.load(Relaxed),
            received: q.received.load(Relaxed),
            rejected: q.rejected.load(Relaxed),
            dropped: q.dropped.load(Relaxed),
            overwritten: q.overwritten.load(Relaxed),
            writer_restarts: q.writer_restarts.load(Relaxed),
            stale_reads: q.stale_reads.load(Relaxed),
            ..Default::default()
        })
        .collect();
    TaskRecord {
        name: slot.name.get(),
        releases: slot.releases.load(Relaxed),
        misses: slot.misses.load(Relaxed),
        overruns: slot.overruns.load(Relaxed),
        skipped: slot.skipped.load(Relaxed),
        budget_overruns: slot.budget_overruns.load(Relaxed),
        late_start: slot.late_start.load(Relaxed),
        first_miss_ns: None,
        miss_log: Vec::new(),
        unfinished_since_ns: Some(slot.running_since_ns.load(Relaxed)).filter(|&t| t != 0),
        rt: crate::exec::RtStatus {
            fifo: bits & 1 != 0,
            pinned: bits & 2 != 0,
            memory_locked: locked,
            deadline: bits & 4 != 0,
        },
        jitter_hdr: LatencyHistogram::new().to_base64(),
        exec_hdr: LatencyHistogram::new().to_base64(),
        response_hdr: response.to_base64(),
        ports,
        counters: Vec::new(),
        histograms: Vec::new(),
        restored_from_ns: None,
        resync: None,
        from_status_page: true,
        notes: Vec::new(),
        tid: slot.tid.load(Relaxed),
    }
}

/// The misses (and the releases skipped after them) that the platform explains: a miss is the
/// platform's only when the release would have met its deadline without the time its core was
/// stalled; a miss that overran on its own, with an unrelated short stall inside it, is the
/// task's. Misses beyond the miss log's capacity are counted as the task's own.
pub fn platform_misses(
    platform: &PlatformObservation,
    core: usize,
    miss_log: &[(u64, u64)],
    deadline_ns: u64,
    period_ns: u64,
) -> u64 {
    miss_log
        .iter()
        .filter(|&&(release, end)| {
            let response = end.saturating_sub(release);
            response.saturating_sub(platform.stalled_ns(core, release, end)) <= deadline_ns
        })
        .map(|&(release, end)| 1 + skipped_after(release, end, period_ns))
        .sum()
}

/// Releases the executor skipped after a release at `release` that ended at `end` (it resumes
/// at the next release still ahead, see `exec::run_releases`).
pub(crate) fn skipped_after(release: u64, end: u64, period_ns: u64) -> u64 {
    let next = release + period_ns;
    if period_ns == 0 || end <= next + period_ns {
        0
    } else {
        (end - next) / period_ns
    }
}

/// Builds the report of a finished run.
pub fn build(
    plan: &Plan,
    schedule: &Schedule,
    run_dir: &Path,
    outcome: &RunOutcome,
    sections: Vec<Section>,
    platform: &PlatformObservation,
    privileges: &crate::exec::rt::Privileges,
) -> Result<Report, String> {
    let d = &plan.deployment;
    let mut metrics = read_metrics(run_dir)?;
    recover_killed(&plan.domain_prefix, &mut metrics);
    let mut tasks = Vec::new();
    let mut all_ports: Vec<PortReport> = Vec::new();
    let mut realtime = true;
    let overruns = super::interference::overruns(plan, &metrics, outcome.epoch_ns, d.duration_ns());
    let judge = Judge {
        schedule,
        platform,
        overruns: &overruns,
    };
    for (s, t) in d.tasks() {
        let records = records_of(&metrics, &s.name, &t.name);
        let (task, ports) = task_report(plan, &judge, &records, s, t);
        realtime &= !records.is_empty() && task.realtime;
        tasks.push(task);
        all_ports.extend(ports);
    }
    Ok(Report {
        deployment: d.name.clone(),
        realtime,
        privileges: privilege_report(d, &metrics, privileges),
        cores: d.cores.clone(),
        duration_s: d.duration_s,
        seed: d.seed,
        tasks,
        chains: chain_reports(plan, schedule, &all_ports),
        topics: topic_reports(plan, &all_ports),
        services: service_reports(d, outcome, &metrics),
        platform: platform_report(d, outcome, platform),
        recording: Default::default(),
        expectations: Vec::new(),
        overrides: plan.overrides.clone(),
        helpers: Vec::new(),
        health: outcome.events.clone(),
        sections: Default::default(),
        section_text: Vec::new(),
    }
    .with_sections(sections))
}

/// What a task's misses are judged against: the analysis, the platform's stalls, and every
/// task's overruns.
struct Judge<'a> {
    schedule: &'a Schedule,
    platform: &'a PlatformObservation,
    overruns: &'a [super::interference::Overrun],
}

/// Task `t`'s logged misses split by cause: how many fell in a platform stall on its core, and
/// which overlapped another task's overrun (with the culprits).
fn attribute_misses(
    plan: &Plan,
    judge: &Judge,
    miss_log: &[(u64, u64)],
    s: &crate::config::ServiceSpec,
    t: &crate::config::TaskSpec,
    a: Option<&crate::config::Assignment>,
) -> (u64, super::interference::Interference) {
    let core = a.map(|a| a.core).unwrap_or(0);
    let reservations = plan.reservations_on(core);
    let beyond;
    let platform = if reservations.is_empty() {
        judge.platform
    } else {
        beyond = judge.platform.beyond_reservations(core, &reservations);
        &beyond
    };
    let stalled = |from: u64, to: u64| platform.stalled_ns(core, from, to);
    let in_stalls = platform_misses(
        platform,
        core,
        miss_log,
        t.deadline_us() * 1000,
        t.period_us * 1000,
    );
    let name = format!("{}/{}", s.name, t.name);
    let interference = super::interference::interference(
        judge.overruns,
        &super::interference::Victim {
            name: &name,
            core,
            priority: a.map(|a| a.priority).unwrap_or(0),
            position: crate::config::group::position(s, &t.name).map_or(0, |(_, p)| p),
            deadline_ns: t.deadline_us() * 1000,
            period_ns: t.period_us * 1000,
        },
        miss_log,
        stalled,
    );
    (in_stalls, interference)
}

/// Task `t` of service `s` over every incarnation's `records`: its report and its ports.
fn task_report(
    plan: &Plan,
    judge: &Judge,
    records: &[&TaskRecord],
    s: &crate::config::ServiceSpec,
    t: &crate::config::TaskSpec,
) -> (TaskReport, Vec<PortReport>) {
    let (m, ports, stale) = merge_task(records);
    let (counters, histograms) = crate::report::task_extras(records);
    // A background task is never at SCHED_FIFO, by design: it is real-time-safe when it is
    // pinned and its process locked.
    let task_rt = |r: &TaskRecord| {
        if t.is_background() {
            r.rt.pinned && r.rt.memory_locked
        } else {
            r.rt.realtime()
        }
    };
    let v = judge.schedule.verdict(&t.name);
    let a = plan.assignment(&s.name, &t.name);
    let core = a.map(|a| a.core).unwrap_or(0);
    let (in_stalls, interference) = attribute_misses(plan, judge, &m.miss_log, s, t, a);
    let max_stale = ports
        .iter()
        .map(|p| p.max_stale_detect_us)
        .fold(0.0, f64::max);
    let report = TaskReport {
        name: t.name.clone(),
        service: s.name.clone(),
        core,
        priority: a.map(|a| a.priority).unwrap_or(0),
        class: t.class,
        group: crate::config::group::position(s, &t.name).map(|(g, _)| g),
        threads: records.iter().map(|r| r.tid).collect(),
        period_us: t.period_us as f64,
        deadline_us: t.deadline_us() as f64,
        wcet_us: t.wcet_us as f64,
        wcrt_us: v.and_then(|v| v.wcrt_ns).map(|r| r as f64 / 1000.0),
        releases: m.releases,
        misses: m.misses,
        misses_in_stalls: in_stalls,
        misses_unclassified: m.misses.saturating_sub(m.miss_log.len() as u64),
        misses_interference: interference.misses,
        interference_from: interference.culprits,
        own_misses: (m.misses + m.skipped)
            .saturating_sub(in_stalls)
            .saturating_sub(interference.misses),
        overruns: m.overruns,
        skipped: m.skipped,
        budget_overruns: m.budget_overruns,
        deadline_reservation: m.rt.deadline,
        late_start: m.late_start,
        first_miss_s: m.first_miss_ns.map(|t| t as f64 * 1e-9),
        resumed_from_s: records
            .iter()
            .filter_map(|r| r.restored_from_ns)
            .map(|t| t as f64 * 1e-9)
            .collect(),
        lane_resyncs: records
            .iter()
            .filter_map(|r| r.resync)
            .map(Into::into)
            .collect(),
        incarnations_from_status_page: records.iter().filter(|r| r.from_status_page).count() as u32,
        notes: records.iter().flat_map(|r| r.notes.clone()).collect(),
        stale_releases: stale,
        realtime: records.iter().all(|r| task_rt(r)),
        jitter_us: m.jitter.summary_us(),
        exec_us: m.exec.summary_us(),
        response_us: m.response.summary_us(),
        max_stale_detect_us: max_stale,
        counters,
        histograms,
    };
    (report, ports)
}

/// Every topic of the deployment with the counters of every port on it.
fn topic_reports(plan: &Plan, all_ports: &[PortReport]) -> Vec<TopicReport> {
    let mut topics: BTreeMap<String, TopicReport> = BTreeMap::new();
    for (name, info) in plan.deployment.topics(&plan.catalog) {
        topics.insert(
            name.clone(),
            TopicReport {
                name,
                readers: info.readers.len(),
                ..Default::default()
            },
        );
    }
    for p in all_ports {
        let Some(t) = topics.get_mut(&p.topic) else {
            continue;
        };
        t.published += p.published;
        t.refused += p.refused;
        t.awaited += p.awaited;
        t.await_missed += p.await_missed;
        t.received += p.received;
        t.rejected += p.rejected;
        t.dropped += p.dropped;
        t.overwritten += p.overwritten;
    }
    topics.into_values().collect()
}

/// Every chain: the latency its last topic's readers measured (along the declared path), and
/// its interval by the timeline.
fn chain_reports(plan: &Plan, schedule: &Schedule, all_ports: &[PortReport]) -> Vec<ChainReport> {
    let d = &plan.deployment;
    let intervals = super::plan::chain_intervals(d, &plan.catalog, schedule);
    d.chains
        .iter()
        .map(|c| {
            let last = c.topics.last().cloned().unwrap_or_default();
            let mut h = LatencyHistogram::new();
            for p in all_ports
                .iter()
                .filter(|p| p.dir == "in" && p.topic == last)
            {
                if let Some(x) = p
                    .e2e_hdr
                    .as_deref()
                    .and_then(|b| LatencyHistogram::from_base64(b).ok())
                {
                    h.merge(&x);
                }
            }
            ChainReport {
                name: c.name.clone(),
                topics: c.topics.clone(),
                e2e_us: h.summary_us(),
                analytical: intervals
                    .iter()
                    .find(|(n, _)| n == &c.name)
                    .and_then(|(_, i)| *i),
            }
        })
        .collect()
}

/// Every service's restarts, exits and reported incarnations.
fn service_reports(
    d: &crate::config::Deployment,
    outcome: &RunOutcome,
    metrics: &[ServiceMetrics],
) -> Vec<ServiceReport> {
    d.services
        .iter()
        .enumerate()
        .map(|(i, s)| ServiceReport {
            name: s.name.clone(),
            restarts: outcome.restarts.get(i).copied().unwrap_or(0),
            exits: outcome.exits.get(i).cloned().unwrap_or_default(),
            incarnations_reported: metrics.iter().filter(|m| m.service == s.name).count() as u32,
        })
        .collect()
}

/// What the run's processes got: SCHED_FIFO, affinity, locked memory, and why not.
fn privilege_report(
    d: &crate::config::Deployment,
    metrics: &[ServiceMetrics],
    privileges: &crate::exec::rt::Privileges,
) -> PrivilegeReport {
    let all_records = || metrics.iter().flat_map(|m| m.tasks.iter());
    let mut notes = privileges.notes.clone();
    for m in metrics {
        if let Some(e) = &m.memory_lock_error {
            let line = format!("memory not locked: {e}");
            if !notes.contains(&line) {
                notes.push(line);
            }
        }
    }
    PrivilegeReport {
        sched_fifo: !metrics.is_empty()
            && all_records()
                .filter(|r| {
                    !d.tasks()
                        .any(|(_, t)| t.name == r.name && t.is_background())
                })
                .all(|r| r.rt.fifo),
        affinity: !metrics.is_empty() && all_records().all(|r| r.rt.pinned),
        memory_lock: metrics
            .iter()
            .map(|m| m.memory_lock)
            .min()
            .unwrap_or_default(),
        memlock_limit_bytes: privileges.memlock_limit_bytes,
        notes,
        enforced: privileges.enforced,
    }
}

fn platform_report(
    d: &crate::config::Deployment,
    outcome: &RunOutcome,
    p: &PlatformObservation,
) -> PlatformReport {
    let mut worst: Vec<_> = p
        .stalls
        .iter()
        .map(|s| {
            (
                s.core,
                (s.start_ns as f64 - outcome.epoch_ns as f64) * 1e-9,
                (s.end_ns - s.start_ns) as f64 / 1000.0,
            )
        })
        .collect();
    worst.sort_by(|a, b| b.2.total_cmp(&a.2));
    worst.truncate(20);
    PlatformReport {
        epoch_ns: outcome.epoch_ns,
        monitored: p.realtime,
        stall_threshold_us: STALL_THRESHOLD_NS as f64 / 1000.0,
        stall_count: p.stalls.len(),
        unrecorded_stalls: p.unrecorded_stalls,
        max_stall_us: worst.first().map(|w| w.2).unwrap_or(0.0),
        worst_stalls: worst,
        steal_ms: p.steal_ms.clone(),
        host: crate::exec::host::HostFacts::probe(),
        keep_awake: d.exec.keep_awake,
    }
}

/// Writes `report.json`, `report.txt`, the HdrHistogram logs (`histograms/<task>.hlog`) and the
/// latency plot (`plots/response_percentiles.svg`; the bundles wrote theirs when they
/// evaluated).
pub fn write(r: &Report, plan: &Plan, run_dir: &Path) -> Result<(), String> {
    let json = serde_json::to_string_pretty(r).map_err(|e| e.to_string())?;
    std::fs::write(run_dir.join("report.json"), json).map_err(|e| e.to_string())?;
    std::fs::write(run_dir.join("report.txt"), print_table(r)).map_err(|e| e.to_string())?;
    let merged = write_hlogs(plan, run_dir)?;
    let plots = plots_dir(run_dir)?;
    let curves: Vec<(String, &LatencyHistogram)> = merged
        .iter()
        .map(|(n, m)| (n.clone(), &m.response))
        .collect();
    crate::report::plot::percentiles(
        &plots.join("response_percentiles.svg"),
        "task response time (release → end)",
        &curves,
    )
}

/// Every bundle of `plan` that evaluates scores the recording at `mcap` (`BINARY --evaluate`)
/// and writes its plots into `plots`: the sections they wrote, and what failed, by bundle.
pub fn evaluate(
    plan: &Plan,
    mcap: &Path,
    plots: &Path,
    title: &str,
) -> (Vec<Section>, Vec<String>) {
    use crate::config::bundle::{ask, EvaluateRequest, EvaluateResponse};
    let bin_dir = crate::config::catalog::default_bin_dir();
    let (mut sections, mut errors) = (Vec::new(), Vec::new());
    for (name, b) in plan
        .catalog
        .bundles
        .iter()
        .filter(|(_, b)| b.info.evaluates)
    {
        let req = EvaluateRequest {
            deployment: plan.deployment.clone(),
            files: plan.files.clone(),
            recording: mcap.to_path_buf(),
            plots_dir: plots.to_path_buf(),
            title: title.to_string(),
        };
        let binary = crate::config::Catalog::binary_path(&b.binary, &bin_dir);
        match ask::<_, EvaluateResponse>(&binary, "--evaluate", &req) {
            Ok(r) => {
                if let Some(e) = r.plot_error {
                    errors.push(format!("bundle `{name}`'s plots: {e}"));
                }
                sections.extend(r.sections);
            }
            Err(e) => errors.push(format!("bundle `{name}` could not score the run: {e}")),
        }
    }
    (sections, errors)
}

/// `DIR/plots/`, created.
pub fn plots_dir(run_dir: &Path) -> Result<std::path::PathBuf, String> {
    let plots = run_dir.join("plots");
    std::fs::create_dir_all(&plots).map_err(|e| e.to_string())?;
    Ok(plots)
}

/// Every incarnation's record of task `task` of service `service`.
fn records_of<'a>(metrics: &'a [ServiceMetrics], service: &str, task: &str) -> Vec<&'a TaskRecord> {
    metrics
        .iter()
        .filter(|m| m.service == service)
        .flat_map(|m| m.tasks.iter())
        .filter(|r| r.name == task)
        .collect()
}

/// Writes one interval log per task; returns each task's merged metrics.
fn write_hlogs(
    plan: &Plan,
    run_dir: &Path,
) -> Result<Vec<(String, crate::exec::TaskMetrics)>, String> {
    use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
    use hdrhistogram::serialization::V2DeflateSerializer;
    let dir = run_dir.join("histograms");
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let metrics = read_metrics(run_dir)?;
    let mut merged = Vec::new();
    for (s, t) in plan.deployment.tasks() {
        let records = records_of(&metrics, &s.name, &t.name);
        let (m, _, _) = merge_task(&records);
        let mut buf = Vec::new();
        let mut ser = V2DeflateSerializer::new();
        {
            let mut w = IntervalLogWriterBuilder::new()
                .add_comment(&format!(
                    "skybus task {} (service {}), values in ns",
                    t.name, s.name
                ))
                .begin_log_with(&mut buf, &mut ser)
                .map_err(|e| e.to_string())?;
            let dur = std::time::Duration::from_secs_f64(plan.deployment.duration_s);
            for (tag, h) in [
                ("jitter", &m.jitter),
                ("exec", &m.exec),
                ("response", &m.response),
            ] {
                w.write_histogram(h.inner(), std::time::Duration::ZERO, dur, Tag::new(tag))
                    .map_err(|e| format!("{e:?}"))?;
            }
        }
        std::fs::write(dir.join(format!("{}.hlog", t.name)), buf).map_err(|e| e.to_string())?;
        merged.push((t.name.clone(), m));
    }
    Ok(merged)
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn platform(stalls: &[(u64, u64)]) -> PlatformObservation {
        PlatformObservation::of_core_0(stalls)
    }

    #[test]
    fn a_miss_is_the_platforms_only_if_the_stall_explains_it() {
        // A 1 ms deadline; a 5 ms stall inside a 5.5 ms response: the platform's, and so are
        // the four releases skipped after it (101..104 ms; the one at 105 ms runs late).
        let p = platform(&[(100 * MS, 105 * MS)]);
        assert_eq!(
            platform_misses(&p, 0, &[(100 * MS, 105 * MS + MS / 2)], MS, MS),
            1 + 4
        );
        // The same stall on the other core explains nothing.
        assert_eq!(
            platform_misses(&p, 1, &[(100 * MS, 105 * MS + MS / 2)], MS, MS),
            0
        );
        // A release that ran 3 ms on its own with a 150 µs stall inside: the task's.
        let p = platform(&[(201 * MS, 201 * MS + 150_000)]);
        assert_eq!(platform_misses(&p, 0, &[(200 * MS, 203 * MS)], MS, MS), 0);
        // A stall seen late by the monitor counts from its wake-up before (one period earlier):
        // a 0.9 ms stall seen as 0.5 ms still explains a 1.3 ms response.
        let p = platform(&[(300 * MS + 400_000, 300 * MS + 900_000)]);
        assert_eq!(
            platform_misses(&p, 0, &[(300 * MS, 300 * MS + 1_300_000)], MS, MS),
            1
        );
        // Two stalls, neither alone enough, together are.
        let p = platform(&[
            (400 * MS, 400 * MS + 600_000),
            (401 * MS, 401 * MS + 600_000),
        ]);
        assert_eq!(
            platform_misses(&p, 0, &[(400 * MS, 402 * MS)], MS, 10 * MS),
            1
        );
    }

    #[test]
    fn stalled_time_is_clipped_and_not_counted_twice() {
        let p = platform(&[(10 * MS, 12 * MS), (12 * MS + 100_000, 13 * MS)]);
        // The second stall's extension overlaps the first: counted once.
        assert_eq!(
            p.stalled_ns(0, 9 * MS, 20 * MS),
            13 * MS - (10 * MS - 500_000)
        );
        assert_eq!(p.stalled_ns(0, 11 * MS, 11 * MS + 1), 1);
        assert_eq!(p.stalled_ns(0, 14 * MS, 15 * MS), 0);
        assert_eq!(skipped_after(0, 3 * MS, MS), 2);
        assert_eq!(skipped_after(0, 2 * MS, MS), 0);
    }
}
