//! The platform monitor: one high-priority SCHED_FIFO thread per deployment core that sleeps to
//! an absolute release every half millisecond and records every wake-up later than a threshold.
//!
//! Nothing skybus schedules outranks it, so when *it* is late the core was not available at all:
//! the hypervisor stole the vCPU, or a non-preemptible kernel section held it. On a core of the
//! deadline policy it is a reservation itself (every reservation outranks SCHED_FIFO) with a
//! 0.5 ms deadline, and what the core's other reservations may have delayed it by is not
//! counted as a stall (`stalled_within`'s reservations). A task's deadline miss that overlaps
//! a stall on its own core is the platform's, not the schedule's; the report counts the two
//! apart. This is cyclictest/hwlatdetect's idea, built into every run.

use super::clock::{monotonic_ns, sleep_until};
use super::rt;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Priority of the monitor threads: above every task band, below the kernel's own (99).
pub const MONITOR_PRIORITY: i32 = 95;
/// Wake-up period: short enough that any stall long enough to push a 1 ms task past its
/// deadline (≳ 0.9 ms) covers at least one monitor wake-up by ≥ 0.4 ms.
pub const PERIOD_NS: u64 = 500_000;
/// The monitor thread's reservation per [`PERIOD_NS`] on a core of the deadline policy, ns:
/// about 2.5 times the thread's own CPU time per wake-up, which is what the kernel charges it
/// (19–22 µs on this VM on 2026-12-24, `/proc/<pid>/task/<tid>/schedstat` over 4 s of the
/// default deployment: the timer, the switch, the look through the late watch), 10 % of the
/// core, which `check` counts in the core's admission. A wake-up that overruns it is
/// throttled to its next period, a late sample the stall log takes for a stall: at 25 µs the
/// monitor made 7 488–7 587 of its 8 000 wake-ups in 4 s, at 50 µs 7 886–8 002.
pub const MONITOR_RUNTIME_NS: u64 = 50_000;
/// A wake-up later than this is a stall.
pub const STALL_THRESHOLD_NS: u64 = 100_000;
/// Stalls kept per core (24 bytes each, allocated before the run): a loaded host stalls tens of
/// times a second, so this covers about an hour of the worst seen here. Stalls past it are
/// counted, and the report says the log was full.
const MAX_STALLS: usize = 1 << 16;

/// A time during which a core could run nothing we scheduled.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq)]
pub struct Stall {
    /// The stalled core.
    pub core: usize,
    /// CLOCK_MONOTONIC: when the monitor should have woken, and when it did.
    pub start_ns: u64,
    /// CLOCK_MONOTONIC when the monitor did wake, ns.
    pub end_ns: u64,
}

/// One monitor thread per core.
pub struct PlatformMonitor {
    stop: Arc<AtomicBool>,
    threads: Vec<(usize, JoinHandle<(Vec<Stall>, bool, u64)>)>,
    steal_before: Vec<u64>,
}

/// What the monitor saw.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct PlatformObservation {
    /// Every stall recorded, all cores.
    pub stalls: Vec<Stall>,
    /// Monitor threads that got SCHED_FIFO (without it the monitor proves nothing).
    pub realtime: bool,
    /// Hypervisor steal time per core during the run, ms (from /proc/stat).
    pub steal_ms: Vec<(usize, f64)>,
    /// Stalls past the log's capacity: seen, not kept (misses during them count as the task's).
    pub unrecorded_stalls: u64,
}

/// Makes the calling thread core `core`'s monitor: a reservation in the core's partition if it
/// is `partitioned` and the kernel admits it, else pinned at [`MONITOR_PRIORITY`] (said once).
/// Whether it got either.
fn take_the_core(core: usize, partitioned: bool) -> bool {
    if partitioned {
        let joined = super::cpuset::join(core);
        let reserved = joined.clone().and_then(|()| {
            super::deadline::reserve_untold(MONITOR_RUNTIME_NS, PERIOD_NS)
                .map_err(|e| format!("sched_setattr: {e}"))
        });
        match reserved {
            Ok(()) => return true,
            Err(e) => eprintln!(
                "skybus: warning: the platform monitor of CPU {core} is no reservation ({e}): \
                 it runs at SCHED_FIFO {MONITOR_PRIORITY}, below the core's reservations"
            ),
        }
        if joined.is_ok() {
            return rt::set_fifo(MONITOR_PRIORITY).is_ok();
        }
    }
    rt::pin_to_core(core);
    rt::set_fifo(MONITOR_PRIORITY).is_ok()
}

impl PlatformMonitor {
    /// Starts one monitor thread per core; each stall is also recorded live in `status` (the
    /// launcher's page, read by `skybus top` and by the services' live miss classification).
    /// At each wake-up a thread also looks through `late` for a release (of any core) past its
    /// deadline, and wakes the health monitor if it finds one.
    ///
    /// On the cores in `partitioned` (the deadline policy's per-core cpusets) the thread joins
    /// the core's partition and is a SCHED_DEADLINE reservation of [`MONITOR_RUNTIME_NS`] per
    /// [`PERIOD_NS`]: a reservation preempts every SCHED_FIFO thread, so a FIFO monitor there
    /// would take a runaway reservation's time for a host stall and wake only when the kernel
    /// throttled it. As a reservation of a 0.5 ms deadline it preempts every reservation whose
    /// absolute deadline is later, and preempting makes the kernel charge the task it
    /// preempts, sooner than the next tick (4 ms, without `HRTICK_DL`). Not always: a
    /// runaway's deadline is earlier than the monitor's once half a millisecond has passed
    /// since it was set, and one run's health monitor found a runaway owing 2.75 ms.
    pub fn start(
        cores: &[usize],
        status: Option<Arc<crate::status::LauncherStatus>>,
        late: Option<Arc<super::late::LateWatch>>,
        partitioned: &[usize],
    ) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let steal_before = cores.iter().map(|&c| steal_ticks(c)).collect();
        let threads = cores
            .iter()
            .map(|&core| {
                let stop = stop.clone();
                let status = status.clone();
                let late = late.clone();
                let partitioned = partitioned.contains(&core);
                let h = std::thread::Builder::new()
                    .name(format!("monitor-{core}"))
                    .spawn(move || {
                        let fifo = take_the_core(core, partitioned);
                        let mut stalls = Vec::with_capacity(MAX_STALLS);
                        let mut unrecorded = 0u64;
                        // Half a period out of phase with whole-millisecond task releases.
                        let mut next = (monotonic_ns() / PERIOD_NS + 1) * PERIOD_NS + PERIOD_NS / 2;
                        while !stop.load(Ordering::Relaxed) {
                            sleep_until(next);
                            let now = monotonic_ns();
                            if now > next + STALL_THRESHOLD_NS && stalls.len() == MAX_STALLS {
                                unrecorded += 1;
                            } else if now > next + STALL_THRESHOLD_NS {
                                stalls.push(Stall {
                                    core,
                                    start_ns: next,
                                    end_ns: now,
                                });
                                if let Some(s) = &status {
                                    s.record_stall(core, next, now);
                                }
                            }
                            if let Some(l) = &late {
                                l.look(core, now);
                            }
                            next += PERIOD_NS;
                            if now >= next {
                                next = (now / PERIOD_NS + 1) * PERIOD_NS + PERIOD_NS / 2;
                            }
                        }
                        (stalls, fifo, unrecorded)
                    })
                    .expect("spawn monitor thread");
                (core, h)
            })
            .collect();
        Self {
            stop,
            threads,
            steal_before,
        }
    }

    /// Stops and joins the monitor threads and returns what they saw, with each core's steal
    /// time since [`PlatformMonitor::start`].
    pub fn finish(self) -> PlatformObservation {
        self.stop.store(true, Ordering::Relaxed);
        let mut obs = PlatformObservation {
            realtime: true,
            ..Default::default()
        };
        for ((core, h), before) in self.threads.into_iter().zip(self.steal_before) {
            let (stalls, fifo, unrecorded) = h.join().unwrap_or_default();
            obs.realtime &= fifo;
            obs.unrecorded_stalls += unrecorded;
            obs.stalls.extend(stalls);
            let ticks = steal_ticks(core).saturating_sub(before);
            obs.steal_ms
                .push((core, ticks as f64 * 1000.0 / clock_ticks_per_s()));
        }
        obs.stalls.sort_by_key(|s| s.start_ns);
        obs
    }
}

impl PlatformObservation {
    /// An observation of `stalls`, `(start, end)` ns, on core 0 (for tests).
    #[cfg(test)]
    pub(crate) fn of_core_0(stalls: &[(u64, u64)]) -> Self {
        Self {
            stalls: stalls
                .iter()
                .map(|&(start_ns, end_ns)| Stall {
                    core: 0,
                    start_ns,
                    end_ns,
                })
                .collect(),
            realtime: true,
            ..Default::default()
        }
    }

    /// At most how long `core` was stalled within [from, to] (CLOCK_MONOTONIC ns). A stall is
    /// seen when the monitor wakes late; it may have begun any time after the monitor's wake
    /// before, so each counts from one monitor period before its late wake-up (the bound is the
    /// platform's benefit of the doubt, never more than one period per stall).
    pub fn stalled_ns(&self, core: usize, from: u64, to: u64) -> u64 {
        crate::status::stalled_time(
            self.stalls
                .iter()
                .filter(|s| s.core == core)
                .map(|s| (s.start_ns, s.end_ns)),
            from,
            to,
            PERIOD_NS,
        )
    }
}

impl PlatformObservation {
    /// The stalls on `core` that the core's SCHED_DEADLINE reservations, `(runtime, deadline)`
    /// ns each, cannot explain. Every reservation preempts the monitor, so a late wake-up on
    /// such a core may be their runtime: each stall (counted from one monitor period before its
    /// late wake-up, as [`PlatformObservation::stalled_ns`] does) loses, from its start, all
    /// the runtime the kernel lets them take in a window of its length — at most
    /// `(⌊len / D⌋ + 2) · C` for each, the carried-in period included — and what is left is the
    /// platform's. Strict: the reservations are taken to have run first and in full. (A task
    /// that overruns its runtime by up to a tick before the kernel throttles it is not bounded
    /// so; its overruns are the interference the report names.)
    pub fn beyond_reservations(&self, core: usize, reservations: &[(u64, u64)]) -> Self {
        let stalls = self
            .stalls
            .iter()
            .filter(|s| s.core == core)
            .filter_map(|s| {
                // The start moves by what they took; the lead still counts before it, so a
                // stall left shorter than the lead may start after its end here (only this
                // observation's `stalled_ns` reads it).
                let start_ns = crate::status::beyond_reservations(
                    s.start_ns,
                    s.end_ns,
                    PERIOD_NS,
                    reservations,
                )?;
                Some(Stall {
                    core,
                    start_ns,
                    end_ns: s.end_ns,
                })
            })
            .collect();
        Self {
            stalls,
            ..self.clone()
        }
    }
}

fn clock_ticks_per_s() -> f64 {
    let t = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    if t > 0 {
        t as f64
    } else {
        100.0
    }
}

/// The `steal` column of `/proc/stat` for one CPU, in clock ticks.
fn steal_ticks(core: usize) -> u64 {
    let Ok(text) = std::fs::read_to_string("/proc/stat") else {
        return 0;
    };
    let key = format!("cpu{core} ");
    text.lines()
        .find(|l| l.starts_with(&key))
        .and_then(|l| l.split_whitespace().nth(8))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stalled_time_is_per_core() {
        let obs = PlatformObservation {
            stalls: vec![Stall {
                core: 1,
                start_ns: PERIOD_NS + 100,
                end_ns: PERIOD_NS + 200,
            }],
            realtime: true,
            steal_ms: vec![],
            unrecorded_stalls: 0,
        };
        // Counted from one monitor period before the late wake-up.
        assert_eq!(obs.stalled_ns(1, 0, 10 * PERIOD_NS), PERIOD_NS + 100);
        assert_eq!(obs.stalled_ns(1, PERIOD_NS + 201, 10 * PERIOD_NS), 0);
        assert_eq!(
            obs.stalled_ns(0, 0, 10 * PERIOD_NS),
            0,
            "a stall on another core does not explain a miss"
        );
    }

    #[test]
    fn reservations_take_their_runtime_out_of_a_stall() {
        const MS: u64 = 1_000_000;
        let obs = PlatformObservation {
            stalls: vec![
                // Seen 0.2 ms late: 0.7 ms counted with the lead.
                Stall {
                    core: 0,
                    start_ns: 10 * MS,
                    end_ns: 10 * MS + MS / 5,
                },
                // Seen 5 ms late: 5.5 ms counted.
                Stall {
                    core: 0,
                    start_ns: 20 * MS,
                    end_ns: 25 * MS,
                },
                Stall {
                    core: 1,
                    start_ns: 20 * MS,
                    end_ns: 25 * MS,
                },
            ],
            realtime: true,
            steal_ms: vec![],
            unrecorded_stalls: 0,
        };
        // 50 µs per 1 ms and 200 µs per 10 ms: in 0.7 ms up to 2·50 + 2·200 = 500 µs, in
        // 5.5 ms up to 7·50 + 2·200 = 750 µs.
        let r = obs.beyond_reservations(0, &[(50_000, MS), (200_000, 10 * MS)]);
        assert_eq!(r.stalled_ns(0, 0, 11 * MS), 200_000);
        assert_eq!(r.stalled_ns(0, 19 * MS, 30 * MS), 5_500_000 - 750_000);
        assert_eq!(r.stalled_ns(1, 0, 30 * MS), 0, "only the core asked for");
        // Reservations that could fill a stall leave nothing of it.
        let r = obs.beyond_reservations(0, &[(MS, MS)]);
        assert_eq!(r.stalled_ns(0, 0, 30 * MS), 0);
    }

    /// The live count (a service's, from the launcher page's recent stalls) and the report's
    /// excuse the same part of a stall on a core with reservations.
    #[test]
    fn the_live_count_takes_the_reservations_out_as_the_report_does() {
        const MS: u64 = 1_000_000;
        let prefix = format!("skybusmonitortest{}_", std::process::id());
        let live = crate::status::LauncherStatus::create(&prefix, "t", &[0]).unwrap();
        let stalls = [(10 * MS, 10 * MS + MS / 5), (20 * MS, 25 * MS)];
        for (a, b) in stalls {
            live.record_stall(0, a, b);
        }
        let obs = PlatformObservation::of_core_0(&stalls);
        let reservations = [(50_000, MS), (200_000, 10 * MS)];
        let report = obs.beyond_reservations(0, &reservations);
        for (from, to) in [
            (0, 11 * MS),
            (19 * MS, 30 * MS),
            (21 * MS, 23 * MS),
            (0, 30 * MS),
        ] {
            assert_eq!(
                live.stalled_within(0, (from, to), PERIOD_NS, &reservations),
                report.stalled_ns(0, from, to),
                "[{from}, {to}]"
            );
        }
        assert_eq!(
            live.stalled_within(0, (19 * MS, 30 * MS), PERIOD_NS, &reservations),
            4_750_000
        );
        assert_eq!(
            live.stalled_within(0, (19 * MS, 30 * MS), PERIOD_NS, &[]),
            5_500_000
        );
        drop(live);
        let _ = std::fs::remove_file(crate::status::launcher_path(&prefix));
    }

    #[test]
    fn monitor_runs_and_stops() {
        let m = PlatformMonitor::start(&[0], None, None, &[]);
        std::thread::sleep(std::time::Duration::from_millis(30));
        let obs = m.finish();
        assert_eq!(obs.steal_ms.len(), 1);
        assert!(obs
            .stalls
            .iter()
            .all(|s| s.end_ns > s.start_ns + STALL_THRESHOLD_NS));
    }
}
