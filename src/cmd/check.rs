//! `skybus check`: validate a deployment and print its schedulability analysis.

use super::{load, out, outln};
use clap::Args;
use skybus::config::Override;
use skybus::launch::{self, plan};
use std::path::PathBuf;
use std::process::ExitCode;

/// `skybus check`'s arguments.
#[derive(Args)]
pub struct CheckArgs {
    /// Deployment file (default: the embedded config/default.toml).
    pub config: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
    /// Replace a value of the deployment file (repeatable; see `run --set`).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<Override>,
    /// Propose offsets (and LETs) that phase-align every chain, checked by the same
    /// analysis; with --json, print the proposal.
    #[arg(long)]
    pub propose_offsets: bool,
    /// With --propose-offsets: each stage's LET is its WCRT plus this, µs (what the host's
    /// wake-up outliers need).
    #[arg(long, default_value_t = 100, value_name = "US")]
    pub let_margin_us: u64,
    /// With --propose-offsets: keep the LETs, align the offsets only.
    #[arg(long)]
    pub keep_lets: bool,
}

/// `skybus check`.
pub fn check(a: CheckArgs) -> ExitCode {
    let Some(loaded) = load(a.config.as_deref(), &a.set) else {
        return ExitCode::from(2);
    };
    let schedule = match plan::schedule(&loaded.deployment) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("skybus: {}: {e}", loaded.origin);
            return ExitCode::from(2);
        }
    };
    let proposal = if a.propose_offsets {
        let opts = skybus::sched::align::AlignOptions {
            tick_ns: loaded.deployment.base_tick_us * 1000,
            margin_ns: a.let_margin_us * 1000,
            shrink_lets: !a.keep_lets,
        };
        match launch::align::propose(&loaded.deployment, &loaded.catalog, &schedule, opts) {
            Ok((p, _)) => Some(p),
            Err(e) => {
                eprintln!("skybus: {}: {e}", loaded.origin);
                return ExitCode::from(1);
            }
        }
    } else {
        None
    };
    match (a.json, &proposal) {
        (true, Some(p)) => outln!(
            "{}",
            serde_json::to_string_pretty(p).expect("proposal serialises")
        ),
        (true, None) => outln!(
            "{}",
            serde_json::to_string_pretty(&check_json(&loaded, &schedule))
                .expect("schedule serialises")
        ),
        (false, _) => print_text(&loaded, &schedule, proposal.as_ref()),
    }
    match plan::admit(&loaded) {
        Ok(_) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("skybus: {e}");
            ExitCode::from(1)
        }
    }
}

/// The schedule, with every chain's data age and the interval a run's measurement must lie in.
fn check_json(
    loaded: &skybus::config::LoadedDeployment,
    schedule: &skybus::sched::Schedule,
) -> serde_json::Value {
    let mut v = serde_json::to_value(schedule).expect("schedule serialises");
    let chains: Vec<serde_json::Value> =
        plan::chain_intervals(&loaded.deployment, &loaded.catalog, schedule)
            .into_iter()
            .map(|(name, i)| {
                let topics = loaded
                    .deployment
                    .chains
                    .iter()
                    .find(|c| c.name == name)
                    .map(|c| c.topics.clone())
                    .unwrap_or_default();
                serde_json::json!({ "name": name, "topics": topics, "interval": i })
            })
            .collect();
    if let Some(o) = v.as_object_mut() {
        o.insert("chains".into(), chains.into());
        o.insert(
            "policy".into(),
            loaded.deployment.exec.policy.to_string().into(),
        );
        // The health-monitor table each service follows (its own rules over the deployment's,
        // over the built-in one).
        let d = &loaded.deployment;
        let health: serde_json::Map<String, serde_json::Value> = d
            .services
            .iter()
            .map(|s| {
                let rules: serde_json::Map<String, serde_json::Value> =
                    skybus::config::ErrorKind::ALL
                        .iter()
                        .map(|&k| {
                            (
                                k.key().to_string(),
                                serde_json::to_value(d.health_rule(s, k)).expect("rule"),
                            )
                        })
                        .collect();
                (s.name.clone(), rules.into())
            })
            .collect();
        o.insert("health".into(), health.into());
        if let Ok(cores) = reserved(loaded, schedule) {
            o.insert(
                "reservations".into(),
                serde_json::to_value(cores).expect("reservations serialise"),
            );
        }
    }
    v
}

/// The deadline policy's reservations per core (empty under fifo).
fn reserved(
    loaded: &skybus::config::LoadedDeployment,
    schedule: &skybus::sched::Schedule,
) -> Result<Vec<plan::ReservedCore>, plan::ReservationRefusal> {
    plan::deadline_admission(
        &loaded.deployment,
        schedule,
        skybus::sched::edf::KernelLimit::of_this_kernel(),
    )
}

fn print_text(
    loaded: &skybus::config::LoadedDeployment,
    schedule: &skybus::sched::Schedule,
    proposal: Option<&launch::align::AlignmentProposal>,
) {
    outln!(
        "deployment `{}` ({})",
        loaded.deployment.name,
        loaded.origin
    );
    out!("{schedule}");
    if let Ok(cores) = reserved(loaded, schedule) {
        for c in cores {
            outln!(
                "policy deadline on CPU {}: SCHED_DEADLINE reservations {} (runtime = WCET budget), bandwidth {:.4} of the kernel's {:.4}, partitioned EDF's demand test passes",
                c.core,
                c.tasks.join(", "),
                c.bandwidth,
                c.limit
            );
        }
    }
    for (s, t) in loaded.deployment.tasks().filter(|(_, t)| t.is_background()) {
        outln!(
            "background: {} (service {}) on CPU {}: SCHED_OTHER nice 10, period {} µs, deadline {} µs, not in the analysis",
            t.name,
            s.name,
            t.core.unwrap_or(loaded.deployment.cores[0]),
            t.period_us,
            t.deadline_us()
        );
    }
    for (name, i) in plan::chain_intervals(&loaded.deployment, &loaded.catalog, schedule) {
        match i {
            Some(i) => outln!(
                "chain {name}: data age {:.1}–{:.1} µs by the timeline (periods, offsets, LETs); measured end-to-end must lie in {:.1}–{:.1} µs without misses",
                i.age_min_us, i.age_max_us, i.bound_min_us, i.bound_max_us
            ),
            None => outln!("chain {name}: no data age (it starts on another box, or a stage is external or background)"),
        }
    }
    if let Some(p) = proposal {
        out!("{p}");
    }
}
