//! The service side of stepped runs (`run --lockstep`, `replay`): one process hosts several
//! services' tasks of one binary, builds them in one thread and steps them on the launcher's
//! virtual clock.
//!
//! `BINARY --host --plan FILE --services a,b [--skip svc/task,…] [--mcap FILE]` builds every
//! task of the named services (but the skipped ones, which a replay feeds from its recording),
//! connects and warms them up, prints `CONNECTED` and reads, one per line:
//!
//! - `UNTIL <h>`: step every release before logical time h not stepped yet, instant by
//!   instant (at each, every task released then, highest priority first), and answer
//!   `DONE <h> <releases>`. LET makes the tasks of one instant independent, and lets hosts
//!   step apart: a lockstep run or a replay lets each host step as far ahead of the others as
//!   LET and its readers' queues allow ([`super::pacing`]).
//! - `RUN <end>`: a host alone in its run steps every tick before `end` itself, recording the
//!   plan's topics into `run_dir/record/` and the `--mcap` file, and answers
//!   `DONE <end> <releases>` then `RECORDED <json>` (the [`RecordingReport`]).
//! - `END`, or stdin closed: exit.
//!
//! Any binary built on the service runtime hosts its own kinds this way: the flight bundle's
//! binaries, which each build every flight kind, host the whole default deployment in one
//! process, and a user's binary hosts its services beside them.

use super::lockstep::{build_with, recorded_topics, step_at, Calendar, SteppedTask};
use super::recorder::Taps;
use super::service::TaskBuilder;
use crate::bus::Domain;
use crate::config::Plan;
use crate::report::RecordingReport;
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::process::ExitCode;

/// What `--host` was asked to do.
#[derive(Debug, Clone, Default)]
pub struct HostArgs {
    /// The launcher's plan file.
    pub plan: PathBuf,
    /// Services whose tasks this process builds.
    pub services: Vec<String>,
    /// (service, task) not to build: a replay feeds their outputs.
    pub skip: Vec<(String, String)>,
    /// Where `RUN` writes the MCAP recording.
    pub mcap: Option<PathBuf>,
}

impl HostArgs {
    /// Parses the arguments after `--host`.
    pub fn parse(args: &[String]) -> Result<Self, String> {
        let mut h = HostArgs::default();
        let mut plan = None;
        let mut it = args.iter();
        while let Some(a) = it.next() {
            let mut value = || it.next().cloned().ok_or(format!("{a} needs a value"));
            match a.as_str() {
                "--plan" => plan = Some(PathBuf::from(value()?)),
                "--services" => {
                    h.services = value()?.split(',').map(str::to_string).collect();
                }
                "--skip" => {
                    for st in value()?.split(',').filter(|s| !s.is_empty()) {
                        let (s, t) = st
                            .split_once('/')
                            .ok_or_else(|| format!("--skip `{st}`: give service/task"))?;
                        h.skip.push((s.into(), t.into()));
                    }
                }
                "--mcap" => h.mcap = Some(PathBuf::from(value()?)),
                other => return Err(format!("--host: unknown argument `{other}`")),
            }
        }
        h.plan = plan.ok_or("--host needs --plan FILE")?;
        Ok(h)
    }

    /// The arguments that make [`HostArgs::parse`] give back `self`.
    pub fn to_args(&self) -> Vec<String> {
        let mut v = vec![
            "--host".to_string(),
            "--plan".into(),
            self.plan.display().to_string(),
            "--services".into(),
            self.services.join(","),
        ];
        if !self.skip.is_empty() {
            v.push("--skip".into());
            v.push(
                self.skip
                    .iter()
                    .map(|(s, t)| format!("{s}/{t}"))
                    .collect::<Vec<_>>()
                    .join(","),
            );
        }
        if let Some(m) = &self.mcap {
            v.push("--mcap".into());
            v.push(m.display().to_string());
        }
        v
    }
}

fn say(out: &mut std::io::Stdout, s: &str) -> Result<(), String> {
    writeln!(out, "{s}")
        .and_then(|()| out.flush())
        .map_err(|e| format!("the launcher is gone: {e}"))
}

/// `--host`: builds the tasks and serves the launcher's steps (see the module docs).
pub fn serve(args: &HostArgs, build: &TaskBuilder) -> Result<ExitCode, String> {
    let text =
        std::fs::read_to_string(&args.plan).map_err(|e| format!("{}: {e}", args.plan.display()))?;
    let plan: Plan =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", args.plan.display()))?;
    for s in &args.services {
        if !plan.deployment.services.iter().any(|x| &x.name == s) {
            return Err(format!("service `{s}` is not in the plan"));
        }
    }
    let domain = Domain::with_prefix(&plan.domain_prefix).map_err(|e| e.to_string())?;
    Domain::use_global(&std::path::Path::new(&plan.run_dir).join("iceoryx2.toml"))
        .map_err(|e| e.to_string())?;
    let mut tasks = build_with(
        &plan,
        |s, t| {
            args.services.contains(&s.name)
                && !args.skip.contains(&(s.name.clone(), t.name.clone()))
        },
        |s, t| {
            let node = format!("host.{}.{}", s.name, t.name);
            build(&plan, t, &domain, &node)
        },
    )?;
    // Where `UNTIL` has stepped to.
    let mut calendar = Calendar::new(tasks.iter().map(|st| (st.offset_ns, st.period_ns)));
    let mut out = std::io::stdout();
    say(&mut out, "CONNECTED")?;
    let stdin = std::io::stdin();
    let mut line = String::new();
    loop {
        line.clear();
        if stdin
            .lock()
            .read_line(&mut line)
            .map_err(|e| e.to_string())?
            == 0
        {
            break;
        }
        let mut words = line.split_whitespace();
        match (words.next(), words.next().map(str::parse::<u64>)) {
            (Some("UNTIL"), Some(Ok(h))) => {
                let n = step_until(&mut tasks, &mut calendar, h);
                say(&mut out, &format!("DONE {h} {n}"))?;
            }
            (Some("RUN"), Some(Ok(end))) => {
                let (n, rec) = run_to(&plan, &domain, &mut tasks, end, args.mcap.as_ref())?;
                say(&mut out, &format!("DONE {end} {n}"))?;
                let json = serde_json::to_string(&rec).map_err(|e| e.to_string())?;
                say(&mut out, &format!("RECORDED {json}"))?;
            }
            (Some("END"), _) => break,
            _ => return Err(format!("--host: unexpected `{}`", line.trim())),
        }
    }
    drop(tasks);
    Ok(ExitCode::SUCCESS)
}

/// Steps every release before `h` not stepped yet, instant by instant; returns how many.
fn step_until(tasks: &mut [SteppedTask], calendar: &mut Calendar, h: u64) -> u64 {
    let mut n = 0;
    while let Some(t) = calendar.next_instant().filter(|&t| t < h) {
        for (i, st) in tasks.iter_mut().enumerate() {
            if calendar.take(i, t) {
                step_at(st, t);
                n += 1;
            }
        }
    }
    n
}

/// Steps every release before `end` and records the plan's topics meanwhile: the whole run, when
/// this host is the only one.
fn run_to(
    plan: &Plan,
    domain: &Domain,
    tasks: &mut [SteppedTask],
    end: u64,
    mcap: Option<&PathBuf>,
) -> Result<(u64, RecordingReport), String> {
    let run_dir = PathBuf::from(&plan.run_dir);
    let mcap = mcap.cloned().unwrap_or_else(|| run_dir.join("record.mcap"));
    let mut taps = Taps::open(
        domain,
        "host.recorder",
        &recorded_topics(plan),
        &run_dir.join("record"),
        &mcap,
    )?
    .with_attachment(super::recording::attachment_of(plan))?
    .with_writer_thread()?;
    // Only the taps of topics whose writers released this tick have anything to read (every
    // task publishes within its step), in the order a full poll would read them.
    let writes: Vec<Vec<usize>> = tasks
        .iter()
        .map(|st| st.outputs.iter().filter_map(|o| taps.index_of(o)).collect())
        .collect();
    let mut due: Vec<usize> = Vec::with_capacity(writes.iter().map(Vec::len).sum());
    let mut calendar = Calendar::new(tasks.iter().map(|st| (st.offset_ns, st.period_ns)));
    let mut releases = 0;
    while let Some(t) = calendar.next_instant().filter(|&t| t < end) {
        due.clear();
        for (i, (st, w)) in tasks.iter_mut().zip(&writes).enumerate() {
            if calendar.take(i, t) {
                step_at(st, t);
                releases += 1;
                due.extend_from_slice(w);
            }
        }
        due.sort_unstable();
        due.dedup();
        taps.poll_taps(&due, &mut ());
    }
    // Anything published outside a writer's own step is still recorded.
    taps.poll(&mut ());
    Ok((releases, taps.finish(&mut ())))
}
