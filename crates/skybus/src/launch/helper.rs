//! Helper processes (`[[helper]]`): programs the launcher starts before the services, restarts
//! by their policy, and stops after them — a simulator bridge, a device emulator. They are not
//! tasks: not scheduled, not on the bus; they talk to the deployment through its gateways.
//! Each one's stdout and stderr go to `DIR/helpers/<name>.log`.

use crate::config::{HelperSpec, RestartPolicy};
pub use crate::report::HelperReport;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The Python with the project's packages: `SKYBUS_PYTHON`, else `.venv/bin/python` in the
/// current directory if it exists, else `python3`.
pub fn python() -> PathBuf {
    if let Ok(p) = std::env::var("SKYBUS_PYTHON") {
        return p.into();
    }
    let venv = Path::new(".venv/bin/python");
    if venv.exists() {
        // Absolute, but not through its symlink: the venv's python is what has the packages.
        if let Ok(cwd) = std::env::current_dir() {
            return cwd.join(venv);
        }
    }
    "python3".into()
}

/// What `{…}` in a helper's command stands for.
#[derive(Debug, Clone)]
pub struct Substitutions {
    /// `{dir}`: the run directory.
    pub dir: PathBuf,
    /// `{KEY}` for every file the deployment's sections name (`{aircraft}`: the aircraft
    /// file), by key: its path.
    pub files: Vec<(String, String)>,
    /// `{out}`: the helper's output file.
    pub out: PathBuf,
}

impl Substitutions {
    fn apply(&self, arg: &str) -> String {
        let mut a = arg
            .replace("{python}", &python().display().to_string())
            .replace("{dir}", &self.dir.display().to_string())
            .replace("{out}", &self.out.display().to_string());
        for (key, path) in &self.files {
            a = a.replace(&format!("{{{key}}}"), path);
        }
        a
    }
}

/// The running helpers and their supervisor thread.
pub struct Helpers {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<Vec<HelperReport>>>,
}

fn spawn(
    spec: &HelperSpec,
    subs: &Substitutions,
    log: &Path,
) -> Result<(Child, mpsc::Receiver<String>), String> {
    let args: Vec<String> = spec.command.iter().map(|a| subs.apply(a)).collect();
    let mut child = Command::new(&args[0])
        .args(&args[1..])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("helper `{}`: cannot start `{}`: {e}", spec.name, args[0]))?;
    let (tx, rx) = mpsc::channel();
    let file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .map_err(|e| format!("{}: {e}", log.display()))?;
    let out = child.stdout.take().expect("piped");
    let err = child.stderr.take().expect("piped");
    for (pipe, tx) in [
        (Box::new(out) as Box<dyn std::io::Read + Send>, Some(tx)),
        (Box::new(err), None),
    ] {
        let mut file = file.try_clone().map_err(|e| e.to_string())?;
        std::thread::spawn(move || {
            for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                let _ = writeln!(file, "{line}");
                if let Some(tx) = &tx {
                    let _ = tx.send(line);
                }
            }
        });
    }
    Ok((child, rx))
}

fn status(s: std::process::ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (s.code(), s.signal()) {
        (Some(c), _) => format!("exit {c}"),
        (_, Some(sig)) => format!("signal {sig}"),
        _ => "unknown".into(),
    }
}

impl Helpers {
    /// Starts every helper and waits for each one's `ready` line (if it declares one).
    pub fn start(specs: &[HelperSpec], subs: &Substitutions) -> Result<Self, String> {
        let dir = subs.out.join("helpers");
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut running = Vec::new();
        for spec in specs {
            let log = dir.join(format!("{}.log", spec.name));
            let (mut child, lines) = spawn(spec, subs, &log)?;
            if let Some(ready) = &spec.ready {
                let until = Instant::now() + Duration::from_millis(spec.ready_timeout_ms);
                loop {
                    let left = until.saturating_duration_since(Instant::now());
                    match lines.recv_timeout(left.max(Duration::from_millis(1))) {
                        Ok(l) if l.starts_with(ready.as_str()) => break,
                        Ok(_) => {}
                        Err(_) => {
                            let _ = child.kill();
                            let why = match child.wait() {
                                Ok(s) if Instant::now() < until => {
                                    format!("it ended ({})", status(s))
                                }
                                _ => format!("not within {} ms", spec.ready_timeout_ms),
                            };
                            for (c, _, _) in running.iter_mut() {
                                let _ = Child::kill(c);
                            }
                            return Err(format!(
                                "helper `{}` never said it was ready (a line starting with `{ready}`): {why}; see {}",
                                spec.name,
                                log.display()
                            ));
                        }
                    }
                }
            }
            running.push((child, spec.clone(), log));
        }
        let stop = Arc::new(AtomicBool::new(false));
        let stop_c = stop.clone();
        let subs = subs.clone();
        let thread = std::thread::Builder::new()
            .name("helpers".into())
            .spawn(move || supervise(running, &subs, &stop_c))
            .map_err(|e| e.to_string())?;
        Ok(Self {
            stop,
            thread: Some(thread),
        })
    }

    /// Stops every helper (SIGTERM, then SIGKILL after 2 s) and says how each one fared.
    pub fn stop(mut self) -> Vec<HelperReport> {
        self.stop.store(true, Ordering::Relaxed);
        self.thread
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default()
    }
}

fn supervise(
    mut running: Vec<(Child, HelperSpec, PathBuf)>,
    subs: &Substitutions,
    stop: &AtomicBool,
) -> Vec<HelperReport> {
    let mut reports: Vec<HelperReport> = running
        .iter()
        .map(|(_, s, _)| HelperReport {
            name: s.name.clone(),
            ..Default::default()
        })
        .collect();
    let mut alive = vec![true; running.len()];
    while !stop.load(Ordering::Relaxed) {
        for (i, (child, spec, log)) in running.iter_mut().enumerate() {
            if !alive[i] {
                continue;
            }
            if let Ok(Some(s)) = child.try_wait() {
                reports[i].exits.push(status(s));
                let again = match spec.restart {
                    RestartPolicy::Always => true,
                    RestartPolicy::OnFailure => !s.success(),
                    RestartPolicy::Never => false,
                };
                alive[i] = false;
                if again && reports[i].restarts < 5 {
                    if let Ok((c, _)) = spawn(spec, subs, log) {
                        eprintln!("skybus: restarting helper `{}`", spec.name);
                        *child = c;
                        reports[i].restarts += 1;
                        alive[i] = true;
                    }
                }
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    for (i, (child, _, _)) in running.iter_mut().enumerate() {
        if alive[i] {
            // SAFETY: plain kill(2) on our own child.
            unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        }
    }
    let until = Instant::now() + Duration::from_secs(2);
    for (i, (child, _, _)) in running.iter_mut().enumerate() {
        if !alive[i] {
            continue;
        }
        loop {
            match child.try_wait() {
                Ok(Some(s)) => {
                    reports[i].exits.push(status(s));
                    break;
                }
                Ok(None) if Instant::now() < until => std::thread::sleep(Duration::from_millis(20)),
                _ => {
                    let _ = child.kill();
                    let _ = child.wait();
                    reports[i].exits.push("killed".into());
                    break;
                }
            }
        }
    }
    reports
}
