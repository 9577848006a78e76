//! A consumer of replicated lanes (COM/MON): one [`Reader`] per lane of the same command, read
//! at every release, compared bit for bit, and one value flown.
//!
//! At each release the lanes that have the newest sample (the same logical time) and are neither
//! stale nor isolated are *current*; they are compared on everything but the per-publisher
//! sequence number and the send time. With two lanes, a current lane flies (the first); a lane
//! that is not current (dead, stale, invalid) is isolated; two current lanes that disagree
//! disengage the pair for good (fail-passive: the consumer holds, as for a stale input). With
//! three, the majority flies and a disagreeing lane is isolated; three-way disagreement
//! disengages. An isolated lane rejoins once it is current and agrees with the lane flown.
//! All of it is comparisons of plain bytes: no allocation.

use super::{Input, Reader, ReaderStats};
use crate::msg::{Header, Message};

/// The lane letters, for reports.
pub const LANE_NAMES: [char; 3] = ['a', 'b', 'c'];

/// What the lanes did over a run.
#[derive(Debug, Clone, Copy, Default)]
pub struct LaneStats {
    /// Releases flown from each lane.
    pub flown: [u64; 3],
    /// Releases at which current lanes disagreed.
    pub disagreements: u64,
    /// Times a lane was isolated, and rejoined.
    pub isolations: u64,
    /// Times an isolated lane rejoined.
    pub rejoins: u64,
    /// The first disagreement: (logical ns, lane, the lane flown or compared with, byte offset
    /// of the first differing byte).
    pub first_disagreement: Option<(u64, usize, usize, usize)>,
    /// Logical time at which the lanes were disengaged (fail-passive).
    pub disengaged_at_ns: Option<u64>,
}

/// The lanes of one command.
pub struct Lanes<T: Message> {
    readers: Vec<Reader<T>>,
    isolated: [bool; 3],
    engaged: bool,
    stats: LaneStats,
}

/// Bytes of `m` that lanes must agree on: all but `seq` and `publish_ns`.
fn same<T: Message>(a: &T, b: &T) -> Option<usize> {
    // SAFETY: plain-old-data messages, read as bytes.
    let bytes = |m: &T| unsafe {
        core::slice::from_raw_parts(m as *const T as *const u8, core::mem::size_of::<T>())
    };
    let (x, y) = (bytes(a), bytes(b));
    let publish = core::mem::offset_of!(Header, publish_ns);
    let skip = |i: usize| i < 8 || (publish..publish + 8).contains(&i);
    (0..x.len()).find(|&i| !skip(i) && x[i] != y[i])
}

impl<T: Message> Lanes<T> {
    /// At most three lanes; one lane is a plain reader (nothing to compare).
    pub fn new(readers: Vec<Reader<T>>) -> Self {
        assert!((1..=3).contains(&readers.len()), "1 to 3 lanes");
        Self {
            readers,
            isolated: [false; 3],
            engaged: true,
            stats: LaneStats::default(),
        }
    }

    /// Number of lanes (1 to 3).
    pub fn len(&self) -> usize {
        self.readers.len()
    }

    /// No lanes (never true of a constructed `Lanes`).
    pub fn is_empty(&self) -> bool {
        self.readers.is_empty()
    }

    /// Polls every lane's reader (see [`Reader::poll`]).
    pub fn poll(&mut self) {
        for r in &mut self.readers {
            r.poll();
        }
    }

    /// What the lanes did so far.
    pub fn stats(&self) -> LaneStats {
        self.stats
    }

    /// The lanes' readers, lane by lane.
    pub fn readers(&self) -> &[Reader<T>] {
        &self.readers
    }

    /// The lanes' readers' counters, lane by lane.
    pub fn reader_stats(&self) -> impl Iterator<Item = ReaderStats> + '_ {
        self.readers.iter().map(|r| r.stats())
    }

    /// Reads every lane at `t` and returns the value to fly (stale when none may be flown).
    pub fn read_at(&mut self, t: u64) -> Input<T> {
        let mut inputs: [Option<Input<T>>; 3] = [None; 3];
        for (i, r) in self.readers.iter_mut().enumerate() {
            inputs[i] = Some(r.read_at(t));
        }
        let n = self.readers.len();
        if n == 1 {
            return inputs[0].unwrap();
        }
        let held = Input {
            value: inputs.iter().flatten().find_map(|i| i.value),
            age_ns: u64::MAX,
            stale: true,
            fresh: false,
        };
        if !self.engaged {
            return held;
        }
        // The newest logical time any usable lane has.
        let usable = |i: &Input<T>| i.value.is_some() && !i.stale;
        let Some(newest) = inputs[..n]
            .iter()
            .flatten()
            .filter(|i| usable(i))
            .filter_map(|i| i.value.map(|v| v.header().logical_ns))
            .max()
        else {
            return held;
        };
        let current: [bool; 3] = core::array::from_fn(|i| {
            i < n
                && inputs[i].is_some_and(|x| {
                    usable(&x) && x.value.is_some_and(|v| v.header().logical_ns == newest)
                })
        });
        let value = |i: usize| inputs[i].and_then(|x| x.value).unwrap();
        // Trusted: current and not isolated. An isolated lane must agree to be trusted again.
        let trusted: Vec<usize> = (0..n)
            .filter(|&i| current[i] && !self.isolated[i])
            .collect();
        let agree = |i: usize, j: usize| same(&value(i), &value(j)).is_none();
        let fly = match trusted.len() {
            0 => (0..n).find(|&i| current[i]),
            1 => Some(trusted[0]),
            2 if n == 2 => agree(trusted[0], trusted[1]).then_some(trusted[0]),
            _ => trusted
                .iter()
                .copied()
                .find(|&i| trusted.iter().any(|&j| j != i && agree(i, j))),
        };
        let Some(f) = fly else {
            // Trusted lanes that disagree, with no majority: fail-passive.
            self.stats.disagreements += 1;
            let (a, b) = (trusted[0], trusted[1]);
            let at = same(&value(a), &value(b)).unwrap_or(0);
            self.stats.first_disagreement.get_or_insert((t, b, a, at));
            self.engaged = false;
            self.stats.disengaged_at_ns = Some(t);
            return held;
        };
        let flown = value(f);
        for i in 0..n {
            let agrees = current[i] && same(&value(i), &flown).is_none();
            if agrees && self.isolated[i] {
                self.isolated[i] = false;
                self.stats.rejoins += 1;
            } else if !agrees && !self.isolated[i] {
                if current[i] {
                    self.stats.disagreements += 1;
                    let at = same(&value(i), &flown).unwrap_or(0);
                    self.stats.first_disagreement.get_or_insert((t, i, f, at));
                }
                self.isolated[i] = true;
                self.stats.isolations += 1;
            }
        }
        self.stats.flown[f] += 1;
        inputs[f].unwrap()
    }
}
