//! `skybus doctor`: is this box fit for real time? Each check with its measured value and what
//! to change, and a wake-up-latency probe on every CPU.

use super::outln;
use clap::Args;
use std::process::ExitCode;

/// `skybus doctor`'s arguments.
#[derive(Args)]
pub struct DoctorArgs {
    /// Length of the wake-up-latency probe, s.
    #[arg(long, default_value_t = 5.0)]
    pub probe_seconds: f64,
    #[arg(long)]
    pub json: bool,
}

/// `skybus doctor`.
pub fn doctor(a: DoctorArgs) -> ExitCode {
    let (probe_seconds, json) = (a.probe_seconds, a.json);
    use skybus::exec::host;
    if !(probe_seconds.is_finite() && (0.0..=600.0).contains(&probe_seconds)) {
        eprintln!("skybus: --probe-seconds {probe_seconds}: give 0 to 600 s");
        return ExitCode::from(2);
    }
    let facts = host::HostFacts::probe();
    let mut advice = facts.advice();
    advice.extend(host::partitioning_checks());
    advice.extend(skybus::launch::limits::controller_checks());
    let steal = host::steal_share(500);
    let cpus: Vec<usize> = (0..facts.online_cpus).collect();
    let probe = if probe_seconds > 0.0 {
        host::wakeup_probe(&cpus, probe_seconds)
    } else {
        Vec::new()
    };
    if json {
        let v = serde_json::json!({
            "host": facts,
            "checks": advice.iter().map(|(c, v, ok, a)| serde_json::json!({"check": c, "value": v, "ok": ok, "advice": a})).collect::<Vec<_>>(),
            "steal_share": steal,
            "wakeup_probe": probe.iter().map(|(c, rt, p)| serde_json::json!({"cpu": c, "realtime": rt, "latency_us": p})).collect::<Vec<_>>(),
            "probe_seconds": probe_seconds,
        });
        outln!("{}", serde_json::to_string_pretty(&v).expect("serialises"));
        return ExitCode::SUCCESS;
    }
    outln!(
        "skybus doctor: kernel {}, {} CPUs",
        facts.kernel,
        facts.online_cpus
    );
    for (check, value, ok, a) in &advice {
        outln!(
            "{:<4} {:<24} {:<40} {}",
            if *ok { "ok" } else { "FIX" },
            check,
            value,
            a
        );
    }
    let worst = steal.iter().map(|s| s.1).fold(0.0, f64::max);
    outln!(
        "{:<4} {:<24} {:<40} {}",
        if worst < 0.01 { "ok" } else { "FIX" },
        "hypervisor steal",
        format!("{:.2} % (worst CPU, 0.5 s)", worst * 100.0),
        if worst < 0.01 {
            "the hypervisor is not taking this VM's CPUs"
        } else {
            "another guest is taking CPU time: dedicated vCPUs (pinning on the host) avoid it"
        }
    );
    for (cpu, rt, p) in &probe {
        outln!(
            "{:<4} {:<24} {:<40} {}",
            if p.p999 < 100.0 { "ok" } else { "FIX" },
            format!("wake-up latency cpu{cpu}"),
            format!(
                "p50 {:.1} p99 {:.1} p99.9 {:.1} max {:.1} µs",
                p.p50, p.p99, p.p999, p.max
            ),
            format!(
                "{} s of 1 kHz absolute sleeps{}",
                probe_seconds,
                if *rt {
                    " at SCHED_FIFO 90"
                } else {
                    " WITHOUT SCHED_FIFO (no CAP_SYS_NICE)"
                }
            )
        );
    }
    ExitCode::SUCCESS
}
