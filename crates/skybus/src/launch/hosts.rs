//! The launcher's side of stepped runs: the host processes (see [`super::host`]), started one
//! per group of services that one binary can build, and stepped on the launcher's clock.

use super::host::HostArgs;
use super::pacing::Pacing;
use crate::config::{Catalog, Plan};
use crate::report::RecordingReport;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// How long a host may take to build its tasks, or one tick.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(120);

struct Host {
    binary: PathBuf,
    services: Vec<String>,
    /// (offset, period) of every task it steps.
    timings: Vec<(u64, u64)>,
    /// (service, task) of every task it steps, in the order of `timings`.
    tasks: Vec<(String, String)>,
    child: Child,
    stdin: Option<ChildStdin>,
}

/// The running hosts of one stepped run.
pub struct Hosts {
    hosts: Vec<Host>,
    /// (host, line) from every host's stdout; `None` when its stdout closed.
    rx: mpsc::Receiver<(usize, Option<String>)>,
}

/// The services of `plan` grouped by the binary that hosts them: a service joins the first
/// group whose binary builds all of its kinds (a bundle's binaries build every kind of the
/// bundle), else it starts a group with its own binary.
pub fn groups(plan: &Plan) -> Vec<(String, Vec<String>)> {
    let mut out: Vec<(String, Vec<String>)> = Vec::new();
    for s in &plan.deployment.services {
        let builds = |binary: &str| {
            let kinds = plan.catalog.provides.get(binary);
            s.tasks
                .iter()
                .all(|t| kinds.is_some_and(|k| k.contains(&t.kind)))
        };
        match out.iter_mut().find(|(b, _)| builds(b)) {
            Some((_, services)) => services.push(s.name.clone()),
            None => out.push((plan.catalog.binaries[&s.name].clone(), vec![s.name.clone()])),
        }
    }
    out
}

impl Hosts {
    /// Starts the hosts of `plan` (written at `plan_path`), without the tasks in `skip`, and
    /// waits until every one has built and connected its tasks. `mcap` is where a host alone
    /// records.
    pub fn start(
        plan: &Plan,
        plan_path: &Path,
        skip: &[(String, String)],
        mcap: Option<&Path>,
    ) -> Result<Self, String> {
        let bin_dir = crate::config::catalog::default_bin_dir();
        let (tx, rx) = mpsc::channel();
        let mut hosts = Vec::new();
        for (binary, services) in groups(plan) {
            let stepped: Vec<_> = plan
                .deployment
                .tasks()
                .filter(|(s, t)| {
                    services.contains(&s.name) && !skip.contains(&(s.name.clone(), t.name.clone()))
                })
                .collect();
            let timings: Vec<(u64, u64)> = stepped
                .iter()
                .map(|(_, t)| (t.offset_us * 1000, t.period_us * 1000))
                .collect();
            let tasks = stepped
                .iter()
                .map(|(s, t)| (s.name.clone(), t.name.clone()))
                .collect();
            if timings.is_empty() {
                continue;
            }
            let args = HostArgs {
                plan: plan_path.to_path_buf(),
                services: services.clone(),
                skip: skip.to_vec(),
                mcap: mcap.map(Path::to_path_buf),
            };
            let path = Catalog::binary_path(&binary, &bin_dir);
            let mut child = Command::new(&path)
                .args(args.to_args())
                .stdin(Stdio::piped())
                .stdout(Stdio::piped())
                .stderr(Stdio::inherit())
                .spawn()
                .map_err(|e| format!("cannot start host `{}`: {e}", path.display()))?;
            let stdout = child.stdout.take().expect("piped");
            let stdin = child.stdin.take();
            let i = hosts.len();
            let tx = tx.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                    let _ = tx.send((i, Some(line)));
                }
                let _ = tx.send((i, None));
            });
            hosts.push(Host {
                binary: path,
                services,
                timings,
                tasks,
                child,
                stdin,
            });
        }
        let mut me = Self { hosts, rx };
        let all: Vec<usize> = (0..me.hosts.len()).collect();
        me.wait_for(&all, |_| "CONNECTED".into())?;
        Ok(me)
    }

    /// How many hosts there are.
    pub fn len(&self) -> usize {
        self.hosts.len()
    }

    /// Whether there are none (every task was skipped).
    pub fn is_empty(&self) -> bool {
        self.hosts.is_empty()
    }

    fn say(&mut self, i: usize, text: &str) -> Result<(), String> {
        let h = &mut self.hosts[i];
        let s = h
            .stdin
            .as_mut()
            .ok_or_else(|| format!("host {:?} has no stdin", h.services))?;
        writeln!(s, "{text}").and_then(|()| s.flush()).map_err(|e| {
            format!(
                "host `{}` {:?} is gone: {e}",
                h.binary.display(),
                h.services
            )
        })
    }

    /// Waits until every host in `who` has said a line starting with `word(host)`; returns the
    /// rest of each such line, in `who`'s order.
    fn wait_for(
        &mut self,
        who: &[usize],
        word: impl Fn(usize) -> String,
    ) -> Result<Vec<String>, String> {
        let mut answers: Vec<Option<String>> = vec![None; self.hosts.len()];
        let mut pending: Vec<usize> = who.to_vec();
        while !pending.is_empty() {
            match self.rx.recv_timeout(ANSWER_TIMEOUT) {
                Ok((i, Some(line))) => {
                    let w = word(i);
                    if let Some(rest) = line.strip_prefix(&w) {
                        if pending.contains(&i) {
                            answers[i] = Some(rest.trim().to_string());
                            pending.retain(|&p| p != i);
                        }
                    }
                }
                Ok((i, None)) => {
                    let h = &mut self.hosts[i];
                    let status = h.child.wait().map(|s| s.to_string()).unwrap_or_default();
                    return Err(format!(
                        "host `{}` {:?} exited ({status}) instead of answering `{}`",
                        h.binary.display(),
                        h.services,
                        word(i)
                    ));
                }
                Err(_) => {
                    let names: Vec<_> = pending.iter().map(|&i| &self.hosts[i].services).collect();
                    return Err(format!(
                        "hosts {names:?} did not answer `{}` within {ANSWER_TIMEOUT:?} (hung)",
                        word(pending[0])
                    ));
                }
            }
        }
        Ok(who
            .iter()
            .map(|&i| answers[i].take().unwrap_or_default())
            .collect())
    }

    /// The pacing of these hosts in `plan`, for a recording of `recorded` topics.
    pub fn pacing(&self, plan: &Plan, recorded: &[String]) -> Pacing {
        Pacing::of(plan, &self.stepped(), recorded)
    }

    /// The (service, task) pairs each host steps, host by host.
    fn stepped(&self) -> Vec<Vec<(String, String)>> {
        self.hosts.iter().map(|h| h.tasks.clone()).collect()
    }

    /// The pacing of these hosts in a replay of `plan` feeding `fed` and comparing
    /// `compared` ([`Pacing::of_replay`]).
    pub fn replay_pacing(&self, plan: &Plan, fed: &[String], compared: &[String]) -> Pacing {
        Pacing::of_replay(plan, &self.stepped(), fed, compared)
    }

    /// Steps every release before `end`, the hosts apart as far as `pacing` lets them, in
    /// rounds: each host with a release before its horizon is told `UNTIL horizon`, the
    /// others are as far as their horizon already; `after_round` runs after each round that
    /// stepped something; `before_round` is told the furthest horizon of each round before
    /// it (a replay publishes its feed up to it). Where no host may move, the hosts step the
    /// earliest release instant together. Returns the releases and the rounds.
    pub fn run_paced(
        &mut self,
        pacing: &Pacing,
        end: u64,
        mut before_round: impl FnMut(u64),
        mut after_round: impl FnMut(),
    ) -> Result<(u64, u64), String> {
        let mut progress = vec![0u64; self.hosts.len()];
        let (mut releases, mut rounds) = (0, 0);
        let timings: Vec<Vec<(u64, u64)>> = self.hosts.iter().map(|h| h.timings.clone()).collect();
        while let Some(movers) = pacing.next_round(&timings, &mut progress, end) {
            before_round(movers.iter().map(|m| m.1).max().unwrap_or(0));
            for &(i, h) in &movers {
                self.say(i, &format!("UNTIL {h}"))?;
            }
            let who: Vec<usize> = movers.iter().map(|&(i, _)| i).collect();
            let horizon_of = |i: usize| movers.iter().find(|m| m.0 == i).map_or(0, |m| m.1);
            let done = self.wait_for(&who, |i| format!("DONE {} ", horizon_of(i)))?;
            for (&(i, h), n) in movers.iter().zip(&done) {
                progress[i] = h;
                releases += n.parse::<u64>().unwrap_or(0);
            }
            rounds += 1;
            after_round();
        }
        Ok((releases, rounds))
    }

    /// The one host steps the whole run to `end` and records it: (releases, what it recorded).
    pub fn run_alone(&mut self, end: u64) -> Result<(u64, RecordingReport), String> {
        assert_eq!(self.hosts.len(), 1, "run_alone needs exactly one host");
        self.say(0, &format!("RUN {end}"))?;
        let n = self.wait_for(&[0], |_| format!("DONE {end} "))?;
        let rec = self.wait_for(&[0], |_| "RECORDED ".into())?;
        let report: RecordingReport =
            serde_json::from_str(&rec[0]).map_err(|e| format!("host's recording report: {e}"))?;
        Ok((n[0].parse().unwrap_or(0), report))
    }

    /// Ends every host and waits for it; a host that failed is an error.
    pub fn end(mut self) -> Result<(), String> {
        for i in 0..self.hosts.len() {
            let _ = self.say(i, "END");
            self.hosts[i].stdin = None;
        }
        let mut first = Ok(());
        for h in &mut self.hosts {
            match h.child.wait() {
                Ok(s) if s.success() => {}
                Ok(s) => {
                    first = first.and(Err(format!(
                        "host `{}` {:?} ended with {s}",
                        h.binary.display(),
                        h.services
                    )))
                }
                Err(e) => first = first.and(Err(e.to_string())),
            }
        }
        self.hosts.clear();
        first
    }
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for h in &mut self.hosts {
            let _ = h.child.kill();
            let _ = h.child.wait();
        }
    }
}
