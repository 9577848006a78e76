//! How far ahead of one another the hosts of a stepped run may step.
//!
//! Stepping several hosts tick by tick costs a round trip through their pipes per release
//! instant (about 0.1 ms on this VM: 20 s of the yaw-damper example took 2.4 s). LET lets
//! them step apart instead, each through many instants per round, as conservative parallel
//! simulation does with its lookahead: a sample is valid only from its release plus its
//! writer's deadline, so a reader released at `r` needs only the writer's releases up to
//! `r - deadline`. Host `i` may therefore step every release before `p_j + deadline` of each
//! host `j` that writes a topic it reads, where `p_j` is how far `j` has stepped.
//!
//! A writer that steps far ahead of its readers fills their queues and rings, and a full
//! queue drops samples a miss-free run would have read. So a writer's host stays within
//! what its readers' queues hold of the reader's host (the reader's period and the writer's
//! deadline taken out), and no host steps more in one round than the recorder's queues hold
//! of any recorded topic. Where these leave no host room (a cycle of hosts with no room
//! either way), the hosts step the earliest release instant together, as tick by tick did.
//!
//! A replay's feed is published by the launcher up to each round's furthest horizon, so no
//! horizon may lie further ahead of a fed topic's reader than its queue and ring hold
//! ([`Pacing::of_replay`]).

use crate::bus::qos;
use crate::config::Plan;

/// Host `host` steps no release at or after `p[of] + ahead_ns`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Bound {
    /// The host bounded.
    pub host: usize,
    /// The host whose progress bounds it.
    pub of: usize,
    /// How far past that progress it may step, ns.
    pub ahead_ns: u64,
}

/// The bounds of one run's hosts.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Pacing {
    /// Every bound between two hosts.
    pub bounds: Vec<Bound>,
    /// The most any host steps in one round, ns.
    pub span_ns: u64,
}

/// How far ahead of a reader's release (of `reader_period` ns) a topic's samples (of `bytes`,
/// every `writer_period` ns) may already be published, ns: what its ring keeps besides the
/// sample it reads, and what its queue holds between two of its releases, less a margin. A
/// reader slower than half its queue's worth of samples (subsampling, as the service API
/// judges it) loses samples to its queue in a real run too, and needs only its ring; a
/// queuing reader's queue is the largest.
fn room_ns(bytes: usize, writer_period: u64, reader_period: u64) -> u64 {
    let d = qos::depth(bytes);
    let samples = |n: usize| n.saturating_sub(3) as u64 * writer_period;
    let ring = samples(d.ring.min(qos::RING));
    let subsampling = reader_period > writer_period * qos::TASK_BUFFER as u64 / 2;
    let queue = match subsampling {
        true => samples(d.max_buffer.min(qos::MAX_BUFFER)),
        false => samples(d.max_buffer.min(qos::TASK_BUFFER)),
    };
    ring.min(queue.saturating_sub(reader_period))
}

/// The host (of `hosts`, each the (service, task) pairs it steps) that steps `task` of
/// `service`, if one does.
fn host_of(hosts: &[Vec<(String, String)>], service: &str, task: &str) -> Option<usize> {
    hosts
        .iter()
        .position(|h| h.iter().any(|(s, t)| s == service && t == task))
}

/// A topic written by a task of one host and read by a task of another.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Link {
    /// The writer's host.
    pub writer: usize,
    /// The reader's host.
    pub reader: usize,
    /// The writer's period, ns.
    pub period_ns: u64,
    /// The writer's deadline (its LET), ns.
    pub deadline_ns: u64,
    /// The reader's period, ns.
    pub reader_period_ns: u64,
    /// The topic's payload, bytes.
    pub bytes: usize,
}

impl Pacing {
    /// The bounds of `plan`'s hosts, each given as the (service, task) pairs it steps, for a
    /// recording of `recorded` topics.
    pub fn of(plan: &Plan, hosts: &[Vec<(String, String)>], recorded: &[String]) -> Self {
        let host_of = |s: &str, t: &str| host_of(hosts, s, t);
        let d = &plan.deployment;
        let (mut links, mut taps) = (Vec::new(), Vec::new());
        for (name, info) in d.topics(&plan.catalog) {
            let (ws, wt) = &info.writer;
            let (Some(writer), Some(w)) = (host_of(ws, wt), d.find_task(ws, wt)) else {
                continue;
            };
            let (period_ns, bytes) = (w.period_us * 1000, info.layout.size);
            if recorded.contains(&name) {
                taps.push((period_ns, bytes));
            }
            for (rs, rt) in &info.readers {
                if let (Some(reader), Some(r)) = (host_of(rs, rt), d.find_task(rs, rt)) {
                    links.push(Link {
                        writer,
                        reader,
                        period_ns,
                        deadline_ns: w.deadline_us() * 1000,
                        reader_period_ns: r.period_us * 1000,
                        bytes,
                    });
                }
            }
        }
        Self::from_links(&links, &taps)
    }

    /// The bounds `links` set, no round longer than the recorder's queues of `taps` topics
    /// (writer's period, payload bytes) hold.
    pub fn from_links(links: &[Link], taps: &[(u64, usize)]) -> Self {
        let mut bounds = Vec::new();
        for l in links.iter().filter(|l| l.writer != l.reader) {
            bounds.push(Bound {
                host: l.reader,
                of: l.writer,
                ahead_ns: l.deadline_ns,
            });
            let room = room_ns(l.bytes, l.period_ns, l.reader_period_ns);
            bounds.push(Bound {
                host: l.writer,
                of: l.reader,
                ahead_ns: room.saturating_sub(l.deadline_ns),
            });
        }
        let span_ns = taps
            .iter()
            .map(|&(period, bytes)| qos::depth(bytes).max_buffer.saturating_sub(3) as u64 * period)
            .min()
            .unwrap_or(u64::MAX);
        Self { bounds, span_ns }
    }

    /// The bounds of `plan`'s hosts in a replay that feeds `fed` (published up to the
    /// furthest horizon before each round) and compares `compared`: those of
    /// [`Pacing::of`], and no host's horizon past what a reader of a fed topic holds of it
    /// ahead of that reader's progress. A feed of a foreign participant's receipts, which a
    /// reader stamps with the release that takes them off its queue, holds nothing ahead:
    /// its readers' hosts go release instant by instant, and so do all others.
    pub fn of_replay(
        plan: &Plan,
        hosts: &[Vec<(String, String)>],
        fed: &[String],
        compared: &[String],
    ) -> Self {
        let mut pacing = Self::of(plan, hosts, compared);
        let d = &plan.deployment;
        let topics = d.topics(&plan.catalog);
        let host_of = |s: &str, t: &str| host_of(hosts, s, t);
        for f in fed {
            // (reader's host, room) for every hosted reader of the feed.
            let readers: Vec<(usize, u64)> = match topics.get(f).filter(|i| !i.external) {
                Some(info) => {
                    let (ws, wt) = &info.writer;
                    let period = d
                        .find_task(ws, wt)
                        .map_or(info.writer_period_us, |w| w.period_us)
                        * 1000;
                    info.readers
                        .iter()
                        .filter_map(|(rs, rt)| Some((host_of(rs, rt)?, d.find_task(rs, rt)?)))
                        .map(|(k, r)| (k, room_ns(info.layout.size, period, r.period_us * 1000)))
                        .collect()
                }
                None => (0..hosts.len()).map(|k| (k, 0)).collect(),
            };
            for (k, room) in readers {
                for host in 0..hosts.len() {
                    pacing.bounds.push(Bound {
                        host,
                        of: k,
                        ahead_ns: room,
                    });
                }
            }
        }
        pacing
    }

    /// How far each host may step this round, given how far each has (`progress`, ns: every
    /// release before it stepped) and the run's `end`.
    pub fn horizons(&self, progress: &[u64], end: u64) -> Vec<u64> {
        let mut h: Vec<u64> = progress
            .iter()
            .map(|&p| p.saturating_add(self.span_ns).min(end))
            .collect();
        for b in &self.bounds {
            h[b.host] = h[b.host].min(progress[b.of].saturating_add(b.ahead_ns));
        }
        h
    }
}

impl Pacing {
    /// The next round of a run to `end` of hosts whose tasks have `timings` (offset, period per
    /// task, host by host) and have stepped as far as `progress`: each host to step and the
    /// horizon it steps to. A host with nothing to step before its horizon is as far as its
    /// horizon already (`progress` moves up). Where no host may move, the hosts with the
    /// earliest release instant step it. `None` once every release before `end` is stepped.
    pub fn next_round(
        &self,
        timings: &[Vec<(u64, u64)>],
        progress: &mut [u64],
        end: u64,
    ) -> Option<Vec<(usize, u64)>> {
        let next: Vec<Option<u64>> = timings
            .iter()
            .zip(progress.iter())
            .map(|(t, &p)| next_instant(t, p).filter(|&t| t < end))
            .collect();
        let earliest = next.iter().flatten().min().copied()?;
        let horizons = self.horizons(progress, end);
        let mut movers = Vec::new();
        for (i, (&n, &h)) in next.iter().zip(&horizons).enumerate() {
            match n {
                Some(t) if t < h => movers.push((i, h)),
                _ => progress[i] = progress[i].max(h),
            }
        }
        if movers.is_empty() {
            movers = (0..timings.len())
                .filter(|&i| next[i] == Some(earliest))
                .map(|i| (i, earliest + 1))
                .collect();
        }
        Some(movers)
    }
}

/// The first release at or after `t` of a task of `offset` and `period` (ns).
pub fn next_release(offset: u64, period: u64, t: u64) -> u64 {
    if t <= offset {
        return offset;
    }
    let period = period.max(1);
    offset + (t - offset).div_ceil(period) * period
}

/// The first release at or after `t` of any of `timings` (offset, period), if there is one.
pub fn next_instant(timings: &[(u64, u64)], t: u64) -> Option<u64> {
    timings.iter().map(|&(o, p)| next_release(o, p, t)).min()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn next_release_is_the_first_on_the_tasks_timeline_at_or_after_t() {
        assert_eq!(next_release(300, 1000, 0), 300);
        assert_eq!(next_release(300, 1000, 300), 300);
        assert_eq!(next_release(300, 1000, 301), 1300);
        assert_eq!(next_release(0, 1000, 5000), 5000);
        assert_eq!(next_instant(&[(0, 1000), (250, 500)], 1001), Some(1250));
        assert_eq!(next_instant(&[], 7), None);
    }

    /// Steps hosts of `timings` to `end` round by round as `pacing` says, and checks what a
    /// run relies on: every release stepped once, in order, and none of a reader before the
    /// writer's releases it reads (those up to its release less the writer's deadline) were
    /// stepped in an earlier round. Returns the rounds.
    fn simulate(pacing: &Pacing, timings: &[Vec<(u64, u64)>], links: &[Link], end: u64) -> u64 {
        let hosts = timings.len();
        let mut progress = vec![0; hosts];
        // Per host: (instant, round) of every instant stepped.
        let mut stepped: Vec<Vec<(u64, u64)>> = vec![Vec::new(); hosts];
        let mut rounds = 0;
        while let Some(movers) = pacing.next_round(timings, &mut progress, end) {
            assert!(!movers.is_empty());
            for &(i, h) in &movers {
                let mut t = progress[i];
                while let Some(r) = next_instant(&timings[i], t).filter(|&r| r < h && r < end) {
                    for l in links.iter().filter(|l| l.reader == i && l.writer != i) {
                        // The writer's last release valid at r, if it has one, stepped before.
                        if r >= l.deadline_ns {
                            let due = r - l.deadline_ns;
                            let done = stepped[l.writer]
                                .iter()
                                .any(|&(s, k)| s >= due && k < rounds)
                                || progress[l.writer] > due;
                            assert!(
                                done,
                                "host {i} at {r} before host {} reached {due}",
                                l.writer
                            );
                        }
                    }
                    stepped[i].push((r, rounds));
                    t = r + 1;
                }
            }
            for &(i, h) in &movers {
                progress[i] = h;
            }
            rounds += 1;
        }
        for (i, s) in stepped.iter().enumerate() {
            let mut expected = Vec::new();
            let mut t = 0;
            while let Some(r) = next_instant(&timings[i], t).filter(|&r| r < end) {
                expected.push(r);
                t = r + 1;
            }
            let got: Vec<u64> = s.iter().map(|&(r, _)| r).collect();
            assert_eq!(got, expected, "host {i}");
        }
        rounds
    }

    #[test]
    fn hosts_in_a_cycle_step_apart_yet_never_before_what_they_read() {
        let ms = 1_000_000;
        // Host 0 at 1 kHz writes a topic host 1 reads at 100 Hz, whose output host 0 reads.
        let timings = vec![vec![(0, ms)], vec![(0, 10 * ms)]];
        let link = |writer, reader, bytes| Link {
            writer,
            reader,
            period_ns: if writer == 0 { ms } else { 10 * ms },
            deadline_ns: if writer == 0 { ms } else { 10 * ms },
            reader_period_ns: if reader == 0 { ms } else { 10 * ms },
            bytes,
        };
        let end = 2_000 * ms;
        let small = [link(0, 1, 64), link(1, 0, 64)];
        let pacing = Pacing::from_links(&small, &[(ms, 64)]);
        let rounds = simulate(&pacing, &timings, &small, end);
        assert!(rounds < 2_000 / 4, "{rounds} rounds");
        // A 1 MiB frame each way: the queues hold two, so neither may lead, and the hosts
        // step instant by instant, as before.
        let large = [link(0, 1, 1 << 20), link(1, 0, 1 << 20)];
        let pacing = Pacing::from_links(&large, &[]);
        assert!(pacing.bounds.iter().any(|b| b.ahead_ns == 0));
        assert_eq!(simulate(&pacing, &timings, &large, end), 2_000);
        // Nothing between them: each host steps its whole run in one round.
        assert_eq!(
            simulate(&Pacing::from_links(&[], &[]), &timings, &[], end),
            1
        );
    }

    #[test]
    fn horizons_take_the_tightest_bound_the_span_and_the_end() {
        // Host 1 reads host 0's 1 ms-deadline topic; host 0 may lead host 1 by 19 ms.
        let pacing = Pacing {
            bounds: vec![
                Bound {
                    host: 1,
                    of: 0,
                    ahead_ns: 1_000_000,
                },
                Bound {
                    host: 0,
                    of: 1,
                    ahead_ns: 19_000_000,
                },
            ],
            span_ns: 250_000_000,
        };
        assert_eq!(pacing.horizons(&[0, 0], u64::MAX), [19_000_000, 1_000_000]);
        assert_eq!(
            pacing.horizons(&[19_000_000, 1_000_000], u64::MAX),
            [20_000_000, 20_000_000]
        );
        assert_eq!(pacing.horizons(&[0, 0], 500_000), [500_000, 500_000]);
        let tight = Pacing {
            span_ns: 0,
            ..pacing
        };
        assert_eq!(tight.horizons(&[5, 5], u64::MAX), [5, 5]);
    }
}
