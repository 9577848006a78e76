//! Carrying out `--inject` faults that need a participant of their own: a foreign writer of
//! garbage (refused by the topic's single-writer rule, or by every reader's validation) and a
//! slow reader (whose full queue must cost the writer and the other readers nothing). Kills and
//! stops the supervisor does itself; overruns the task's own executor.

use crate::bus::{Bus, Domain};
use crate::config::{InjectedFault, Injection, Plan};
use crate::report::HealthEvent;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

/// The faults of a run, in time order, each carried out once.
pub struct Injector {
    pending: Vec<InjectedFault>,
    threads: Vec<JoinHandle<HealthEvent>>,
    stop: Arc<AtomicBool>,
}

impl Injector {
    /// An injector that will fire `faults` at their logical times once started.
    pub fn new(faults: &[InjectedFault]) -> Self {
        let mut pending = faults.to_vec();
        pending.sort_by_key(|f| f.at_ns);
        Self {
            pending,
            threads: Vec::new(),
            stop: Arc::new(AtomicBool::new(false)),
        }
    }

    /// The logical time of the next fault due, if any.
    pub fn next_at_ns(&self) -> Option<u64> {
        self.pending.first().map(|f| f.at_ns)
    }

    /// The faults due at logical time `t`, removed from the pending ones.
    pub fn due(&mut self, t: u64) -> Vec<InjectedFault> {
        let n = self.pending.iter().take_while(|f| f.at_ns <= t).count();
        self.pending.drain(..n).collect()
    }

    /// Starts the participant a garbage or slow-reader fault needs; its event comes at the end.
    pub fn start_participant(&mut self, plan: &Plan, f: &InjectedFault) {
        let (topic, slow) = match &f.what {
            Injection::Garbage { topic } => (topic.clone(), false),
            Injection::SlowReader { topic } => (topic.clone(), true),
            _ => return,
        };
        let Some(info) = plan.deployment.topics(&plan.catalog).remove(&topic) else {
            return;
        };
        let prefix = plan.domain_prefix.clone();
        let stop = self.stop.clone();
        let at_s = f.at_ns as f64 * 1e-9;
        let what = f.to_string();
        let writer = format!("{}/{}", info.writer.0, info.writer.1);
        self.threads.push(std::thread::spawn(move || {
            let event = |detail: String| HealthEvent {
                logical_s: at_s,
                service: "(injected)".into(),
                task: None,
                event: "injected".into(),
                detail: format!("{what}: {detail}"),
                kind: None,
                level: None,
                action: None,
            };
            let bus = match Domain::with_prefix(&prefix)
                .map_err(|e| e.to_string())
                .and_then(|d| Bus::open(&d, if slow { "inject.slow-reader" } else { "inject.garbage" }).map_err(|e| e.to_string()))
            {
                Ok(b) => b,
                Err(e) => return event(format!("could not join the domain: {e}")),
            };
            if !slow {
                return match bus.raw_writer(&topic, &info.layout) {
                    Err(e) => event(format!("refused: {e} (`{writer}` keeps the topic)")),
                    Ok(mut w) => {
                        // The single writer was not there: the samples themselves must fail.
                        let mut bytes = vec![0xA5; info.layout.size];
                        match w.publish(&mut bytes) {
                            Err(e) => event(format!("got a writer, but its sample was refused: {e}")),
                            Ok(()) => event("a malformed sample was SENT".into()),
                        }
                    }
                };
            }
            let mut reader = match bus.raw_reader(&topic, &info.layout, 1) {
                Ok(r) => r,
                Err(e) => return event(format!("could not subscribe: {e}")),
            };
            let mut taken = 0u64;
            while !stop.load(Ordering::Relaxed) {
                reader.poll_with(|_, _| taken += 1);
                for _ in 0..20 {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    std::thread::sleep(Duration::from_millis(50));
                }
            }
            let s = reader.stats();
            event(format!(
                "a reader taking one sample a second with a queue of 1 took {taken} and lost {} to its own queue",
                s.dropped
            ))
        }));
    }

    /// Stops the participants and returns their events.
    pub fn finish(self) -> Vec<HealthEvent> {
        self.stop.store(true, Ordering::Relaxed);
        self.threads
            .into_iter()
            .filter_map(|h| h.join().ok())
            .collect()
    }
}
