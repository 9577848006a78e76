//! A run whose services someone else starts (the units of `skybus export systemd`, see
//! [`RunOptions::external_services`]): the launcher waits for every service to announce itself
//! in the run directory, writes the epoch into `DIR/start` (atomically), watches the announced
//! processes until the logical end, and says how each incarnation ended.

use super::process::choose_epoch;
use super::{io, service, LaunchError, Plan, RunOptions, RunOutcome};
use crate::exec::clock::monotonic_ns;
use crate::exec::STOP;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Duration;

/// How long a coordinator waits for units to announce their services.
const EXTERNAL_READY_WAIT_NS: u64 = 120_000_000_000;

/// Coordinates the run of `plan` whose services its units start.
pub(super) fn supervise_external(
    plan: &Plan,
    opts: &RunOptions,
    status: Option<&crate::status::LauncherStatus>,
) -> Result<RunOutcome, LaunchError> {
    let d = &plan.deployment;
    let run_dir = Path::new(&plan.run_dir);
    let board = Announcements {
        dir: service::ready_dir(run_dir),
        services: d.services.iter().map(|s| s.name.clone()).collect(),
    };
    board.wait_for_all()?;
    let end_ns = d.duration_ns();
    let chosen = choose_epoch(d, opts)?;
    let epoch = chosen.mono;
    let start = run_dir.join("start");
    let tmp = run_dir.join("start.tmp");
    std::fs::write(
        &tmp,
        format!("START {epoch} {end_ns} {}\n", chosen.realtime),
    )
    .and_then(|()| std::fs::rename(&tmp, &start))
    .map_err(io("writing the start file"))?;
    if let Some(s) = status {
        s.set_flying(epoch, end_ns);
    }
    board.watch_until(epoch + end_ns);
    let (exits, restarts) = board.endings(&run_dir.join("metrics"));
    Ok(RunOutcome {
        exits,
        restarts,
        epoch_ns: epoch,
        events: Vec::new(),
    })
}

fn alive(pid: i32) -> bool {
    // SAFETY: signal 0 only checks that the process exists.
    unsafe { libc::kill(pid, 0) == 0 }
}

/// The run directory's `ready/<service>.<incarnation>` files, each holding a pid.
struct Announcements {
    dir: PathBuf,
    services: Vec<String>,
}

impl Announcements {
    /// (incarnation, pid) of every announcement of service `i`, oldest first.
    fn of(&self, i: usize) -> Vec<(u32, i32)> {
        let head = format!("{}.", self.services[i]);
        let mut v: Vec<(u32, i32)> = std::fs::read_dir(&self.dir)
            .into_iter()
            .flatten()
            .flatten()
            .filter_map(|e| {
                let inc = e
                    .file_name()
                    .to_string_lossy()
                    .strip_prefix(&head)?
                    .parse()
                    .ok()?;
                let pid = std::fs::read_to_string(e.path())
                    .ok()?
                    .trim()
                    .parse()
                    .ok()?;
                Some((inc, pid))
            })
            .collect();
        v.sort();
        v
    }

    fn any_alive(&self) -> bool {
        (0..self.services.len())
            .flat_map(|i| self.of(i))
            .any(|(_, pid)| alive(pid))
    }

    /// Waits until every service has announced itself (or refuses after the wait).
    fn wait_for_all(&self) -> Result<(), LaunchError> {
        let deadline = monotonic_ns() + EXTERNAL_READY_WAIT_NS;
        while let Some(i) = (0..self.services.len()).find(|&i| self.of(i).is_empty()) {
            if STOP.load(Ordering::Relaxed) || monotonic_ns() > deadline {
                return Err(LaunchError::NotReady {
                    stopped: Vec::new(),
                    service: self.services[i].clone(),
                    reason: format!(
                        "no process announced it in {} within {} s (are its units started?)",
                        self.dir.display(),
                        EXTERNAL_READY_WAIT_NS / 1_000_000_000
                    ),
                });
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }

    /// Watches until the logical end `end` (monotonic) has passed and no service runs, or a
    /// while after it; on Ctrl-C, gives the units (which systemd stops with us) time to write
    /// their metrics.
    fn watch_until(&self, end: u64) {
        let hard_end = end + 10_000_000_000;
        loop {
            let now = monotonic_ns();
            if (now > end && !self.any_alive()) || now > hard_end {
                break;
            }
            if STOP.load(Ordering::Relaxed) {
                let until = now + 3_000_000_000;
                while monotonic_ns() < until && self.any_alive() {
                    std::thread::sleep(Duration::from_millis(20));
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Per service, how each announced incarnation ended, and the restarts (announcements
    /// after the first).
    fn endings(&self, metrics: &Path) -> (Vec<Vec<String>>, Vec<u32>) {
        let n = self.services.len();
        let (mut exits, mut restarts) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for i in 0..n {
            let a = self.of(i);
            restarts.push(a.len().saturating_sub(1) as u32);
            exits.push(
                a.iter()
                    .map(|(inc, pid)| {
                        let name = format!("{}.{inc}.json", self.services[i]);
                        match (metrics.join(name).exists(), alive(*pid)) {
                            (_, true) => "still running".to_string(),
                            (true, false) => "ended (metrics written)".to_string(),
                            (false, false) => "ended without metrics (killed?)".to_string(),
                        }
                    })
                    .collect(),
            );
        }
        (exits, restarts)
    }
}
