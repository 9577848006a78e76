//! The deadline table a person reads after a run.

use super::Report;
use std::fmt::Write as _;

/// Renders the report as the deadline table (tasks, platform, expectations, chains, topics,
/// services, recording, counters, the bundles' sections).
pub fn print_table(r: &Report) -> String {
    let mut s = String::new();
    header(&mut s, r);
    tasks(&mut s, r);
    platform(&mut s, r);
    expectations(&mut s, r);
    chains(&mut s, r);
    topics(&mut s, r);
    services(&mut s, r);
    recording(&mut s, r);
    counters(&mut s, r);
    for text in &r.section_text {
        s.push_str(text);
    }
    s
}

/// The width of a column: its longest entry, at least `min` (a user's long names keep the
/// table aligned).
fn widest(names: &mut dyn Iterator<Item = usize>, min: usize) -> usize {
    names.max().unwrap_or(0).max(min)
}

/// The run's first line, and the privileges it lacked.
fn header(s: &mut String, r: &Report) {
    let _ = writeln!(
        s,
        "skybus run `{}`: {:.1} s, cores {:?}, seed {}, realtime: {}",
        r.deployment, r.duration_s, r.cores, r.seed, r.realtime
    );
    if !r.overrides.is_empty() {
        let set: Vec<String> = r.overrides.iter().map(|o| format!("--set {o}")).collect();
        let _ = writeln!(s, "overrides: {}", set.join(" "));
    }
    if !r.realtime {
        let p = &r.privileges;
        let yes = |b: bool| if b { "yes" } else { "no" };
        let _ = writeln!(
            s,
            "privileges: SCHED_FIFO {}, affinity {}, memory lock {:?}{}",
            yes(p.sched_fifo),
            yes(p.affinity),
            p.memory_lock,
            p.notes
                .iter()
                .map(|n| format!("\n  - {n}"))
                .collect::<String>()
        );
    }
}

/// One row per task: timing, analysis, releases, misses, percentiles.
fn tasks(s: &mut String, r: &Report) {
    let tw = widest(&mut r.tasks.iter().map(|t| t.name.chars().count()), 16);
    let sw = widest(&mut r.tasks.iter().map(|t| t.service.chars().count()), 15);
    let _ = writeln!(s, "\nTASKS (times in µs)");
    let _ = writeln!(
        s,
        "{:<tw$} {:<sw$} {:>4} {:>4} {:>8} {:>8} {:>8} {:>8} {:>6} {:>7} {:>6} | {:>7} {:>7} {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} {:>7}",
        "task", "service", "core", "prio", "period", "deadline", "wcet", "wcrt", "rel", "miss*", "stale",
        "resp50", "resp99", "r99.9", "r99.99", "respmax", "jit50", "jit99.9", "jitmax", "exec99"
    );
    for t in &r.tasks {
        let wcrt = t
            .wcrt_us
            .map(|v| format!("{v:.0}"))
            .unwrap_or_else(|| "-".into());
        let _ = writeln!(
            s,
            "{:<tw$} {:<sw$} {:>4} {:>4} {:>8.0} {:>8.0} {:>8.0} {:>8} {:>6} {:>7} {:>6} | {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>7.1} | {:>7.1} {:>7.1} {:>7.1} {:>7.1}",
            t.name, t.service, t.core, if t.class == crate::config::TaskClass::Background { "bg".to_string() } else { t.priority.to_string() }, t.period_us, t.deadline_us, t.wcet_us, wcrt, t.releases,
            format!("{}/{}", t.own_misses, t.misses + t.skipped),
            t.stale_releases, t.response_us.p50, t.response_us.p99, t.response_us.p999, t.response_us.p9999,
            t.response_us.max, t.jitter_us.p50, t.jitter_us.p999, t.jitter_us.max, t.exec_us.p99
        );
    }
    for t in r.tasks.iter().filter(|t| t.misses_interference > 0) {
        let _ = writeln!(
            s,
            "* {}/{}: {} of its misses (skipped releases included) are interference from {}, \
             past its budget above it on core {}",
            t.service,
            t.name,
            t.misses_interference,
            t.interference_from.join(", "),
            t.core
        );
    }
}

/// What the platform monitor saw, and the host's facts.
fn platform(s: &mut String, r: &Report) {
    let p = &r.platform;
    let _ = writeln!(
        s,
        "* misses: own/total (skipped releases included) — a miss is the platform's when the release would have \
met its deadline without its core's stalled time, another task's (interference) when without the time tasks above it spent past their budgets (monitor at SCHED_FIFO {}, stall = wake-up > {:.0} µs): {} stalls, \
longest {:.0} µs; steal {:?} ms; keep_awake {}",
        crate::exec::monitor::MONITOR_PRIORITY, p.stall_threshold_us, p.stall_count, p.max_stall_us,
        p.steal_ms.iter().map(|(c, ms)| format!("cpu{c} {ms:.0}")).collect::<Vec<_>>(), p.keep_awake
    );
    if p.unrecorded_stalls > 0 {
        let _ = writeln!(
            s,
            "  ({} further stalls were not kept: the monitor's log was full; misses during them count as own)",
            p.unrecorded_stalls
        );
    }
    let h = &p.host;
    if !h.kernel.is_empty() {
        let _ = writeln!(
            s,
            "  host: kernel {}, preemption {}{}, rt runtime {}/{} µs, THP {} (`skybus doctor` says what to change)",
            h.kernel,
            h.preemption,
            if h.preempt_dynamic { " (PREEMPT_DYNAMIC)" } else { "" },
            h.rt_runtime_us,
            h.rt_period_us,
            h.transparent_hugepages
        );
    }
}

/// Every `[[expect]]` and how it came out.
fn expectations(s: &mut String, r: &Report) {
    if !r.expectations.is_empty() {
        let failed = r.expectations.iter().filter(|e| !e.passed).count();
        let _ = writeln!(
            s,
            "\nEXPECTATIONS {} of {} hold",
            r.expectations.len() - failed,
            r.expectations.len()
        );
        for e in &r.expectations {
            let _ = writeln!(
                s,
                "{} {}: {}",
                if e.passed { "ok  " } else { "FAIL" },
                e.name,
                e.detail
            );
        }
    }
}

/// Every chain's measured latency beside its interval by the timeline.
fn chains(s: &mut String, r: &Report) {
    if !r.chains.is_empty() {
        let _ = writeln!(
            s,
            "\nCHAINS end-to-end along the declared path (the first topic's origin → the last topic's consumption), µs"
        );
        for c in &r.chains {
            let e = &c.e2e_us;
            let _ = writeln!(
                s,
                "{:<20} p50 {:>8.1}  p99 {:>8.1}  p99.9 {:>8.1}  p99.99 {:>8.1}  max {:>8.1}  (n = {})  [{}]",
                c.name, e.p50, e.p99, e.p999, e.p9999, e.max, e.count, c.topics.join(" → ")
            );
            if let Some(i) = &c.analytical {
                let _ = writeln!(
                    s,
                    "{:<20} by the timeline: data age {:.1}–{:.1}, so {:.1}–{:.1} without misses{}",
                    "",
                    i.age_min_us,
                    i.age_max_us,
                    i.bound_min_us,
                    i.bound_max_us,
                    if e.count > 0 && (e.max > i.bound_max_us || e.p50 < i.bound_min_us) {
                        " — the measurement is outside (a miss or a stall)"
                    } else {
                        ""
                    }
                );
            }
        }
    }
}

/// One row per topic: published, refused, received, rejected, dropped, overwritten, readers.
fn topics(s: &mut String, r: &Report) {
    let pw = widest(&mut r.topics.iter().map(|t| t.name.chars().count()), 18);
    let _ = writeln!(s, "\nTOPICS");
    let _ = writeln!(
        s,
        "{:<pw$} {:>9} {:>9} {:>9} {:>8} {:>8} {:>11} {:>8}",
        "topic",
        "published",
        "refused",
        "received",
        "rejected",
        "dropped",
        "overwritten",
        "readers"
    );
    for t in &r.topics {
        let _ = writeln!(
            s,
            "{:<pw$} {:>9} {:>9} {:>9} {:>8} {:>8} {:>11} {:>8}",
            t.name,
            t.published,
            t.refused,
            t.received,
            t.rejected,
            t.dropped,
            t.overwritten,
            t.readers
        );
    }
}

/// Restarts and exits of every service.
fn services(s: &mut String, r: &Report) {
    let _ = writeln!(s, "\nSERVICES");
    let vw = widest(&mut r.services.iter().map(|v| v.name.chars().count()), 16);
    for sv in &r.services {
        let _ = writeln!(
            s,
            "{:<vw$} restarts {:>2}   exits: {}",
            sv.name,
            sv.restarts,
            sv.exits.join(", ")
        );
    }
}

/// What the recorder kept.
fn recording(s: &mut String, r: &Report) {
    let rc = &r.recording;
    if !rc.topics.is_empty() || rc.error.is_some() {
        let messages: u64 = rc.topics.iter().map(|t| t.messages).sum();
        let lost: u64 = rc.topics.iter().map(|t| t.lost).sum();
        let _ = writeln!(
            s,
            "\nRECORDING {} topics, {messages} messages, {lost} lost → {}{}",
            rc.topics.len(),
            rc.mcap,
            rc.error
                .as_ref()
                .map(|e| format!("  INCOMPLETE: {e}"))
                .unwrap_or_default()
        );
    }
}

/// Tasks' nonzero counters and their own histograms.
fn counters(s: &mut String, r: &Report) {
    let tw = widest(&mut r.tasks.iter().map(|t| t.name.chars().count()), 16);
    if r.tasks
        .iter()
        .any(|t| !t.counters.is_empty() || !t.histograms.is_empty())
    {
        let _ = writeln!(s, "\nTASK COUNTERS (nonzero) and histograms (µs)");
        for t in &r.tasks {
            let nonzero: Vec<String> = t
                .counters
                .iter()
                .filter(|(_, v)| **v > 0)
                .map(|(k, v)| format!("{k} {v}"))
                .collect();
            if !nonzero.is_empty() {
                let _ = writeln!(s, "{:<tw$} {}", t.name, nonzero.join(", "));
            }
            for (k, h) in &t.histograms {
                let _ = writeln!(
                    s,
                    "{:<tw$} {k}: p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1} ({} samples)",
                    t.name, h.p50, h.p99, h.p999, h.max, h.count
                );
            }
        }
    }
}
