//! The layout of the live status pages: plain `#[repr(C)]` structs of atomics, so one process
//! writes them (relaxed stores, no lock, no syscall) while others map the same page and read.
//!
//! A service's page holds one slot per task and per port; the launcher's page holds the run's
//! timeline and, per core, what the platform monitor has seen. Every page starts with a magic
//! and a layout version, written last, so a reader never trusts a half-initialised page.

use std::sync::atomic::{AtomicU64, Ordering};

/// `SKYSTAT` + layout version.
pub const MAGIC: u64 = u64::from_le_bytes(*b"SKYSTAT4");
/// Task slots in a service's page.
pub const MAX_TASKS: usize = 16;
/// Port slots in a service's page.
pub const MAX_PORTS: usize = 64;
/// Core slots in the launcher's page.
pub const MAX_CORES: usize = 64;
/// Response-time buckets: four per octave from 1 ns to 2^32 ns (4.3 s).
pub const BUCKETS: usize = 128;

/// A name of at most 63 bytes, NUL-padded, stored as eight words.
#[repr(C)]
#[derive(Default, Debug)]
pub struct Name([AtomicU64; 8]);

impl Name {
    /// Stores `s`, cut to 63 bytes.
    pub fn set(&self, s: &str) {
        let mut bytes = [0u8; 64];
        let n = s.len().min(63);
        bytes[..n].copy_from_slice(&s.as_bytes()[..n]);
        for (i, w) in self.0.iter().enumerate() {
            let mut b = [0u8; 8];
            b.copy_from_slice(&bytes[i * 8..i * 8 + 8]);
            w.store(u64::from_le_bytes(b), Ordering::Relaxed);
        }
    }

    /// The stored name, up to its first NUL (invalid UTF-8 replaced).
    pub fn get(&self) -> String {
        let mut bytes = Vec::with_capacity(64);
        for w in &self.0 {
            bytes.extend_from_slice(&w.load(Ordering::Relaxed).to_le_bytes());
        }
        let end = bytes.iter().position(|&b| b == 0).unwrap_or(bytes.len());
        String::from_utf8_lossy(&bytes[..end]).into_owned()
    }
}

/// Index of the bucket `ns` falls in (monotone in `ns`).
pub fn bucket_of(ns: u64) -> usize {
    if ns < 2 {
        return 0;
    }
    let octave = 63 - ns.leading_zeros() as usize; // floor(log2 ns)
                                                   // The two bits below the leading one pick the quarter of the octave.
    let quarter = if octave >= 2 {
        ((ns >> (octave - 2)) & 3) as usize
    } else {
        ((ns << (2 - octave)) & 3) as usize
    };
    (octave * 4 + quarter).min(BUCKETS - 1)
}

/// The largest value bucket `i` holds (an upper bound for every value in it).
pub fn bucket_upper_ns(i: usize) -> u64 {
    let octave = i / 4;
    let quarter = (i % 4) as u64;
    match octave {
        0 => 1,
        // Only 2 (quarter 0) and 3 (quarter 2) fall in octave 1.
        1 => 2 + quarter / 2,
        _ => (1u64 << octave) + (quarter + 1) * (1u64 << (octave - 2)) - 1,
    }
}

/// One task's live counters, written by its own thread after every release.
#[repr(C)]
#[derive(Debug)]
pub struct TaskSlot {
    /// Set (Release) once the constant fields below are written.
    pub ready: AtomicU64,
    /// The task's name.
    pub name: Name,
    /// Its period.
    pub period_ns: AtomicU64,
    /// Its relative deadline.
    pub deadline_ns: AtomicU64,
    /// The core it runs on.
    pub core: AtomicU64,
    /// Its SCHED_FIFO priority.
    pub priority: AtomicU64,
    /// Its WCET budget.
    pub budget_ns: AtomicU64,
    /// The kernel's id of its thread (where the health monitor reads what CPU it got).
    pub tid: AtomicU64,
    /// Releases run.
    pub releases: AtomicU64,
    /// Releases whose response time exceeded the deadline.
    pub misses: AtomicU64,
    /// The task's own deadline misses (not during a platform stall, not in its first releases)
    /// since the last release that met its deadline.
    pub consecutive_misses: AtomicU64,
    /// The longest such run so far (what a health check polling every few milliseconds must
    /// not miss between two looks).
    pub longest_miss_run: AtomicU64,
    /// Misses during which the platform monitor saw the task's core stalled (a live estimate;
    /// the report's classification, over the whole stall log, is the authoritative one).
    pub platform_misses: AtomicU64,
    /// Releases whose response time exceeded the period.
    pub overruns: AtomicU64,
    /// Releases not run because the task was more than a period behind (no catching up).
    pub skipped: AtomicU64,
    /// Times the kernel found the task past its reservation's runtime (the deadline policy's
    /// SIGXCPU, counted by the signal handler on the task's own thread).
    pub budget_overruns: AtomicU64,
    /// CLOCK_MONOTONIC time of the last release that ran: the task's heartbeat.
    pub last_release_ns: AtomicU64,
    /// CLOCK_MONOTONIC time of the release being stepped now, 0 between releases: who is past
    /// its budget at this moment (the health monitor's and the report's interference
    /// attribution).
    pub running_since_ns: AtomicU64,
    /// Response time (release → end of work) of the last release.
    pub last_response_ns: AtomicU64,
    /// Largest response time so far.
    pub peak_response_ns: AtomicU64,
    /// Releases of the timeline before this incarnation's first (a late start or a restart).
    pub late_start: AtomicU64,
    /// What the thread got: bit 0 SCHED_FIFO, bit 1 pinned (memory locking is the page's).
    pub rt_bits: AtomicU64,
    /// Response-time counts per bucket (see [`bucket_of`]).
    pub response_buckets: [AtomicU64; BUCKETS],
}

/// Single-writer increment: the owning thread is the only writer, so no locked instruction.
#[inline]
pub fn bump(a: &AtomicU64, by: u64) {
    a.store(
        a.load(Ordering::Relaxed).wrapping_add(by),
        Ordering::Relaxed,
    );
}

impl TaskSlot {
    /// Records one release's response time.
    #[inline]
    pub fn record_response(&self, release_ns: u64, response_ns: u64) {
        self.last_release_ns.store(release_ns, Ordering::Relaxed);
        self.last_response_ns.store(response_ns, Ordering::Relaxed);
        if response_ns > self.peak_response_ns.load(Ordering::Relaxed) {
            self.peak_response_ns.store(response_ns, Ordering::Relaxed);
        }
        bump(&self.response_buckets[bucket_of(response_ns)], 1);
        bump(&self.releases, 1);
    }

    /// The bucket counts (for quantiles over a whole run, or the difference of two reads for a
    /// window).
    pub fn buckets(&self) -> [u64; BUCKETS] {
        std::array::from_fn(|i| self.response_buckets[i].load(Ordering::Relaxed))
    }
}

/// An upper bound of the `q` quantile of `counts` (ns); `None` without samples.
pub fn quantile_ns(counts: &[u64; BUCKETS], q: f64) -> Option<u64> {
    let total: u64 = counts.iter().sum();
    if total == 0 {
        return None;
    }
    let rank = ((q * total as f64).ceil() as u64).clamp(1, total);
    let mut seen = 0;
    for (i, &c) in counts.iter().enumerate() {
        seen += c;
        if seen >= rank {
            return Some(bucket_upper_ns(i));
        }
    }
    Some(bucket_upper_ns(BUCKETS - 1))
}

/// One port's live counters: the bus's own statistics, mirrored after every send or read.
#[repr(C)]
#[derive(Default, Debug)]
pub struct PortSlot {
    /// Set (Release) once `topic`, `task` and `output` are written.
    pub ready: AtomicU64,
    /// The port's topic.
    pub topic: Name,
    /// Index of the owning task's slot.
    pub task: AtomicU64,
    /// 0 = input, 1 = output.
    pub output: AtomicU64,
    /// See [`WriterStats::published`](crate::bus::WriterStats::published).
    pub published: AtomicU64,
    /// See [`WriterStats::refused`](crate::bus::WriterStats::refused).
    pub refused: AtomicU64,
    /// See [`ReaderStats::received`](crate::bus::ReaderStats::received).
    pub received: AtomicU64,
    /// See [`ReaderStats::rejected`](crate::bus::ReaderStats::rejected).
    pub rejected: AtomicU64,
    /// See [`ReaderStats::dropped`](crate::bus::ReaderStats::dropped).
    pub dropped: AtomicU64,
    /// See [`ReaderStats::overwritten`](crate::bus::ReaderStats::overwritten).
    pub overwritten: AtomicU64,
    /// See [`ReaderStats::stale_reads`](crate::bus::ReaderStats::stale_reads).
    pub stale_reads: AtomicU64,
    /// See [`ReaderStats::writer_restarts`](crate::bus::ReaderStats::writer_restarts).
    pub writer_restarts: AtomicU64,
}

/// Service state in its page.
pub const STATE_BUILT: u64 = 0;
/// Service state: its tasks are being released.
pub const STATE_FLYING: u64 = 1;
/// Service state: its tasks have all returned.
pub const STATE_FINISHED: u64 = 2;

/// One service process's page.
#[repr(C)]
pub struct ServicePage {
    /// [`MAGIC`] once the page is initialised (written last).
    pub magic: AtomicU64,
    /// The service process's pid.
    pub pid: AtomicU64,
    /// Which incarnation of the service this is.
    pub incarnation: AtomicU64,
    /// The service's name.
    pub name: Name,
    /// `STATE_*`.
    pub state: AtomicU64,
    /// 1 once the process's memory is locked.
    pub memory_locked: AtomicU64,
    /// Slots handed out (may exceed the capacity; the excess is not tracked).
    pub claimed_tasks: AtomicU64,
    /// Port slots handed out (likewise).
    pub claimed_ports: AtomicU64,
    /// The task slots.
    pub tasks: [TaskSlot; MAX_TASKS],
    /// The port slots.
    pub ports: [PortSlot; MAX_PORTS],
}

/// The largest state a task can checkpoint.
pub const CHECKPOINT_BYTES: usize = 4096;

/// One copy of a task's state.
#[repr(C)]
pub struct CheckpointSlot {
    /// Logical time of the release after which it was taken.
    pub logical_ns: AtomicU64,
    /// Length of the state, bytes.
    pub len: AtomicU64,
    /// The state's bytes, eight per word, little-endian.
    pub words: [AtomicU64; CHECKPOINT_BYTES / 8],
}

/// A task's checkpoint, created by the launcher before the run and written by whichever
/// incarnation of the task is flying: two slots, written alternately, and `current` pointing at
/// the last complete one only after it is complete, so a process killed in the middle of a write
/// leaves the previous checkpoint intact.
#[repr(C)]
pub struct CheckpointPage {
    /// [`MAGIC`] once the launcher has created the page.
    pub magic: AtomicU64,
    /// 0 = nothing checkpointed yet; 1 or 2 = slot 0 or 1 is the latest.
    pub current: AtomicU64,
    /// Checkpoints written.
    pub writes: AtomicU64,
    /// The two slots, written alternately.
    pub slots: [CheckpointSlot; 2],
}

impl CheckpointSlot {
    fn bytes(&self) -> Vec<u8> {
        let n = (self.len.load(Ordering::Relaxed) as usize).min(CHECKPOINT_BYTES);
        let mut out = Vec::with_capacity(n);
        for w in &self.words[..n.div_ceil(8)] {
            out.extend_from_slice(&w.load(Ordering::Relaxed).to_le_bytes());
        }
        out.truncate(n);
        out
    }
}

impl std::fmt::Debug for CheckpointPage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CheckpointPage")
            .field("current", &self.current)
            .field("writes", &self.writes)
            .finish_non_exhaustive()
    }
}

impl CheckpointPage {
    /// Writes `bytes` (taken after the release at `logical_ns`) and makes them the latest.
    #[inline]
    pub fn write(&self, logical_ns: u64, bytes: &[u8]) {
        let n = bytes.len().min(CHECKPOINT_BYTES);
        let next = if self.current.load(Ordering::Relaxed) == 1 {
            1
        } else {
            0
        };
        let slot = &self.slots[next];
        // Mark the slot as being rewritten first, so `at` never pairs new bytes with an old time.
        slot.logical_ns.store(u64::MAX, Ordering::Relaxed);
        // (A seqlock: the mark is visible before any of the new words.)
        std::sync::atomic::fence(Ordering::Release);
        for (w, chunk) in slot.words.iter().zip(bytes[..n].chunks(8)) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            w.store(u64::from_le_bytes(b), Ordering::Relaxed);
        }
        slot.len.store(n as u64, Ordering::Relaxed);
        slot.logical_ns.store(logical_ns, Ordering::Release);
        self.current.store(next as u64 + 1, Ordering::Release);
        bump(&self.writes, 1);
    }

    /// The checkpoint taken after the release at exactly `logical_ns`, copied into `buf` (at
    /// least [`CHECKPOINT_BYTES`] long), if a slot still holds it (the two slots hold the last
    /// two releases): its length. Checked again after the copy, so a slot overwritten meanwhile
    /// is not returned. No allocation: a restarted lane calls it at its releases.
    #[inline]
    pub fn at_into(&self, logical_ns: u64, buf: &mut [u8]) -> Option<usize> {
        if self.magic.load(Ordering::Acquire) != MAGIC || self.current.load(Ordering::Acquire) == 0
        {
            return None;
        }
        for slot in &self.slots {
            if slot.logical_ns.load(Ordering::Acquire) != logical_ns {
                continue;
            }
            let n = (slot.len.load(Ordering::Relaxed) as usize)
                .min(CHECKPOINT_BYTES)
                .min(buf.len());
            for (w, chunk) in slot.words.iter().zip(buf[..n].chunks_mut(8)) {
                let b = w.load(Ordering::Relaxed).to_le_bytes();
                chunk.copy_from_slice(&b[..chunk.len()]);
            }
            std::sync::atomic::fence(Ordering::Acquire);
            if slot.logical_ns.load(Ordering::Acquire) == logical_ns {
                return Some(n);
            }
        }
        None
    }

    /// [`Self::at_into`], into a new buffer.
    #[cfg(test)]
    pub fn at(&self, logical_ns: u64) -> Option<Vec<u8>> {
        let mut buf = vec![0u8; CHECKPOINT_BYTES];
        let n = self.at_into(logical_ns, &mut buf)?;
        buf.truncate(n);
        Some(buf)
    }

    /// The latest checkpoint: (logical time, bytes), if any was written.
    pub fn latest(&self) -> Option<(u64, Vec<u8>)> {
        let cur = self.current.load(Ordering::Acquire);
        if cur == 0 || self.magic.load(Ordering::Acquire) != MAGIC {
            return None;
        }
        let slot = &self.slots[(cur - 1).min(1) as usize];
        Some((slot.logical_ns.load(Ordering::Relaxed), slot.bytes()))
    }
}

/// Stalls a core slot keeps for the services' live miss classification: enough to cover any
/// release a stall could excuse (the worst host seen here stalls a few times per 10 ms).
pub const RECENT_STALLS: usize = 16;

/// One stall in a core slot's ring: CLOCK_MONOTONIC [start, end].
#[repr(C)]
#[derive(Default)]
pub struct StallEntry {
    /// When the monitor should have woken.
    pub start_ns: AtomicU64,
    /// When it did.
    pub end_ns: AtomicU64,
}

/// What the platform monitor has seen on one core.
#[repr(C)]
#[derive(Default)]
pub struct CoreSlot {
    /// The core's CPU id.
    pub core: AtomicU64,
    /// Stalls seen so far; also the ring's write index.
    pub stalls: AtomicU64,
    /// Longest stall so far.
    pub max_stall_ns: AtomicU64,
    /// CLOCK_MONOTONIC end of the last stall.
    pub last_stall_end_ns: AtomicU64,
    /// The last [`RECENT_STALLS`] stalls, stall `n` at `n % RECENT_STALLS`.
    pub recent: [StallEntry; RECENT_STALLS],
}

/// Launcher state in its page.
pub const RUN_STARTING: u64 = 0;
/// Launcher state: the run's epoch is set and its services fly.
pub const RUN_FLYING: u64 = 1;
/// Launcher state: the run has ended.
pub const RUN_ENDED: u64 = 2;

/// The launcher's page: the run's timeline and the platform's weather.
#[repr(C)]
pub struct LauncherPage {
    /// [`MAGIC`] once the page is initialised (written last).
    pub magic: AtomicU64,
    /// The launcher's pid.
    pub pid: AtomicU64,
    /// `RUN_*`.
    pub state: AtomicU64,
    /// CLOCK_MONOTONIC of logical 0 (0 until set) and the logical end.
    pub epoch_ns: AtomicU64,
    /// Logical time the run ends at (ns after the epoch).
    pub end_ns: AtomicU64,
    /// The deployment's name.
    pub deployment: Name,
    /// Core slots in use.
    pub n_cores: AtomicU64,
    /// One slot per deployment core.
    pub cores: [CoreSlot; MAX_CORES],
}

impl LauncherPage {
    /// The slot of CPU `core`, if it is one of the deployment's.
    pub fn core(&self, core: usize) -> Option<&CoreSlot> {
        let n = (self.n_cores.load(Ordering::Acquire) as usize).min(MAX_CORES);
        self.cores[..n]
            .iter()
            .find(|c| c.core.load(Ordering::Relaxed) == core as u64)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_bound_their_values_and_are_monotone() {
        let mut last = 0;
        for ns in 1..200_000u64 {
            assert!(bucket_of(ns) >= last, "bucket order at {ns}");
            last = bucket_of(ns);
        }
        for ns in (1..200_000u64).chain([1 << 20, 999_999, 1_000_000, 5_000_000_000]) {
            let b = bucket_of(ns);
            assert!(
                bucket_upper_ns(b) >= ns.min(bucket_upper_ns(BUCKETS - 1)),
                "{ns} in {b}"
            );
            if ns >= 4 && b < BUCKETS - 1 {
                assert!(
                    bucket_upper_ns(b - 1) < ns,
                    "{ns}: bucket {b} is not the first that holds it"
                );
            }
            // Within a quarter octave: at most 25 % above the value.
            if ns >= 8 && b < BUCKETS - 1 {
                assert!(
                    bucket_upper_ns(b) as f64 <= ns as f64 * 1.25,
                    "{ns} → {}",
                    bucket_upper_ns(b)
                );
            }
        }
    }

    #[test]
    fn quantiles_come_from_the_counts() {
        let mut c = [0u64; BUCKETS];
        c[bucket_of(100_000)] = 99;
        c[bucket_of(3_000_000)] = 1;
        assert_eq!(
            quantile_ns(&c, 0.5),
            Some(bucket_upper_ns(bucket_of(100_000)))
        );
        assert_eq!(
            quantile_ns(&c, 0.99),
            Some(bucket_upper_ns(bucket_of(100_000)))
        );
        assert_eq!(
            quantile_ns(&c, 1.0),
            Some(bucket_upper_ns(bucket_of(3_000_000)))
        );
        assert_eq!(quantile_ns(&[0; BUCKETS], 0.5), None);
    }

    #[test]
    fn a_checkpoint_is_whole_or_the_previous_one() {
        // A zeroed page, as the launcher creates it.
        let page: Box<CheckpointPage> = unsafe { Box::new(std::mem::zeroed()) };
        page.magic.store(MAGIC, Ordering::Relaxed);
        assert_eq!(page.latest(), None);
        page.write(10, &[1, 2, 3]);
        assert_eq!(page.latest(), Some((10, vec![1, 2, 3])));
        page.write(20, &(0..=200).collect::<Vec<u8>>());
        assert_eq!(page.latest(), Some((20, (0..=200).collect())));
        // A writer killed half-way through the next write: the other slot is being written, the
        // latest stays the last complete one.
        let next = &page.slots[0];
        next.len.store(7, Ordering::Relaxed);
        next.words[0].store(u64::MAX, Ordering::Relaxed);
        assert_eq!(page.latest().unwrap().0, 20);
        page.write(30, &[9; 9]);
        assert_eq!(page.latest(), Some((30, vec![9; 9])));
        // The two last releases are both there, by their logical time.
        assert_eq!(page.at(20), Some((0..=200).collect()));
        assert_eq!(page.at(30), Some(vec![9; 9]));
        assert_eq!(page.at(10), None);
        assert_eq!(page.writes.load(Ordering::Relaxed), 3);
    }

    #[test]
    fn names_round_trip_and_truncate() {
        let n = Name::default();
        n.set("roll-autopilot");
        assert_eq!(n.get(), "roll-autopilot");
        n.set(&"x".repeat(80));
        assert_eq!(n.get().len(), 63);
    }
}
