//! The deadline table a person reads after a run.

use super::Report;
use std::fmt::Write as _;

/// Renders the report as the deadline table (tasks, chains, topics, services, flight).
pub fn print_table(r: &Report) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "skybus run `{}`: {:.1} s, cores {:?}, seed {}, realtime: {}",
        r.deployment, r.duration_s, r.cores, r.seed, r.realtime
    );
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
    let _ = writeln!(s, "\nTASKS (times in µs)");
    let _ = writeln!(
        s,
        "{:<16} {:<15} {:>4} {:>4} {:>8} {:>8} {:>8} {:>8} {:>6} {:>7} {:>6} | {:>7} {:>7} {:>7} {:>7} {:>7} | {:>7} {:>7} {:>7} {:>7}",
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
            "{:<16} {:<15} {:>4} {:>4} {:>8.0} {:>8.0} {:>8.0} {:>8} {:>6} {:>7} {:>6} | {:>7.1} {:>7.1} {:>7.1} {:>7.1} {:>7.1} | {:>7.1} {:>7.1} {:>7.1} {:>7.1}",
            t.name, t.service, t.core, if t.class == crate::config::TaskClass::Background { "bg".to_string() } else { t.priority.to_string() }, t.period_us, t.deadline_us, t.wcet_us, wcrt, t.releases,
            format!("{}/{}", t.own_misses, t.misses + t.skipped),
            t.stale_releases, t.response_us.p50, t.response_us.p99, t.response_us.p999, t.response_us.p9999,
            t.response_us.max, t.jitter_us.p50, t.jitter_us.p999, t.jitter_us.max, t.exec_us.p99
        );
    }
    let p = &r.platform;
    let _ = writeln!(
        s,
        "* misses: own/total (skipped releases included) — a miss is the platform's when the release would have \
met its deadline without its core's stalled time (monitor at SCHED_FIFO {}, stall = wake-up > {:.0} µs): {} stalls, \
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
    if !r.chains.is_empty() {
        let _ = writeln!(s, "\nCHAINS end-to-end (sensor origin → consumption), µs");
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
                    if e.count > 0 && e.max > i.bound_max_us {
                        " — measured max is outside (a miss or a stall)"
                    } else {
                        ""
                    }
                );
            }
        }
    }
    let _ = writeln!(s, "\nTOPICS");
    let _ = writeln!(
        s,
        "{:<18} {:>9} {:>9} {:>9} {:>8} {:>8} {:>11} {:>8}",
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
            "{:<18} {:>9} {:>9} {:>9} {:>8} {:>8} {:>11} {:>8}",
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
    let _ = writeln!(s, "\nSERVICES");
    for sv in &r.services {
        let _ = writeln!(
            s,
            "{:<16} restarts {:>2}   exits: {}",
            sv.name,
            sv.restarts,
            sv.exits.join(", ")
        );
    }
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
                let _ = writeln!(s, "{:<16} {}", t.name, nonzero.join(", "));
            }
            for (k, h) in &t.histograms {
                let _ = writeln!(
                    s,
                    "{:<16} {k}: p50 {:.1}, p99 {:.1}, p99.9 {:.1}, max {:.1} ({} samples)",
                    t.name, h.p50, h.p99, h.p999, h.max, h.count
                );
            }
        }
    }
    let f = &r.flight;
    if f.samples == 0
        && f.captures.is_empty()
        && f.datalink.is_none()
        && f.sun.is_none()
        && f.ins.is_none()
        && f.identification.is_none()
        && f.stability.is_none()
    {
        return s; // no flight in this deployment
    }
    let _ = writeln!(s, "\nFLIGHT");
    for c in &f.captures {
        let settle = c
            .settling_s
            .map(|v| format!("{v:.2} s"))
            .unwrap_or_else(|| "never".into());
        let _ = writeln!(
            s,
            "bank {:>6.1}° → {:>6.1}° at {:>5.1} s: overshoot {:.3}°, settles (±1°) in {}, final error {:.3}°",
            c.from_deg, c.to_deg, c.at_s, c.overshoot_deg, settle, c.final_error_deg
        );
    }
    let _ = writeln!(
        s,
        "max bank overshoot {:.3}°, max |sideslip| {:.3}°, held surface commands {}, disengaged {}",
        f.bank_overshoot_deg, f.max_sideslip_deg, f.held_commands, f.disengaged_commands
    );
    if let Some(st) = &f.stability {
        let _ = writeln!(
            s,
            "stability monitor (at {:.1} s): closed loop {} — margin {:.4} 1/s, domain ratio {:.3}, polynomial {:?}",
            st.at_s, st.verdict, st.margin, st.domain_ratio,
            st.coefficients.iter().map(|c| format!("{c:.4}")).collect::<Vec<_>>()
        );
    }
    if let Some(sun) = &f.sun {
        let _ = writeln!(
            s,
            "sun sensor: {} estimates, angle error RMS {:.2e} rad, max {:.2e} rad; isolated detectors {:?}",
            sun.estimates, sun.rms_angle_error_rad, sun.max_angle_error_rad, sun.isolated_detectors
        );
    }
    if let Some(ins) = &f.ins {
        let _ = writeln!(
            s,
            "INS corrector: {} sessions, corrected β error RMS {:.2e} rad, max {:.2e} rad; {} measurements normalised",
            ins.sessions, ins.beta_rms_error_rad, ins.beta_max_error_rad, ins.rejected_measurements
        );
    }
    if let Some(id) = &f.identification {
        let _ = writeln!(
            s,
            "identifier: u24, u31, u33, u34 = {:?} ± {:?}{}; splitting K1 {:?}, K2 {:?}",
            id.estimated.map(|v| (v * 1e4).round() / 1e4),
            id.std.map(|v| (v * 1e4).round() / 1e4),
            id.truth
                .map(|t| format!(" (true {t:?})"))
                .unwrap_or_default(),
            id.k1_columns,
            id.k2_columns
        );
    }
    if let Some(dl) = &f.datalink {
        let _ = writeln!(
            s,
            "deck prediction over {} ({:.3} s updates, {:.3} s delay), horizontal error RMS/max: constant course {:.4}/{:.4} m, \
maneuver-aware {:.4}/{:.4} m; away from maneuver onsets {:.4}/{:.4} vs {:.4}/{:.4} m; heave RMS {:.3} m; {} stale, {} rejected updates",
            dl.channel, dl.update_period_s, dl.transport_delay_s, dl.constant_velocity.rms_m, dl.constant_velocity.max_m,
            dl.maneuver_aware.rms_m, dl.maneuver_aware.max_m, dl.constant_velocity_steady.rms_m, dl.constant_velocity_steady.max_m,
            dl.maneuver_aware_steady.rms_m, dl.maneuver_aware_steady.max_m, dl.heave_rms_m, dl.stale_predictions, dl.rejected_updates
        );
    }
    s
}
