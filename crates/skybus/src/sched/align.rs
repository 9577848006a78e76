//! Phase alignment of a control chain: offsets (and, if asked, LETs) that make each stage read
//! its producer's output the moment it becomes visible.
//!
//! Under LET a stage released at `r` publishes values visible from `r + LET`; a consumer
//! released later than that waits for nothing, one released earlier reads the value before.
//! The shortest data age a chain can have with given LETs is the sum of its stages' LETs, and it
//! is reached when every stage is released exactly when its producer's output becomes visible:
//! `offset[i+1] = (offset[i] + LET[i]) mod period[i+1]`. The sensor keeps its offset.
//!
//! Shrinking the LETs is what buys milliseconds (a 10 ms task with a 10 ms LET costs 10 ms per
//! hop). A LET may not be shorter than the task's worst-case response time, or a release that
//! meets its deadline could still publish late; the proposal takes the response-time analysis's
//! WCRT, adds the user's margin for the platform (what this host's stalls need), rounds up to
//! the deployment's tick and never exceeds the period. Priorities are rate-monotonic, so the
//! analysis's WCRTs do not change with offsets or LETs: the proposal stays schedulable, and the
//! caller checks it again anyway.

use super::chain::Stage;

/// How LETs are chosen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AlignOptions {
    /// Every offset and LET is a multiple of this, ns.
    pub tick_ns: u64,
    /// Added to each stage's WCRT to make its LET, ns.
    pub margin_ns: u64,
    /// Shrink each stage's LET to WCRT + margin (else keep the LETs, align offsets only).
    pub shrink_lets: bool,
}

fn round_up(v: u64, tick: u64) -> u64 {
    if tick == 0 {
        v
    } else {
        v.div_ceil(tick) * tick
    }
}

/// The chain's stages (sensor first) and its final consumer, phase-aligned. `wcrt_ns[i]` is
/// stage `i`'s worst-case response time. The consumer's LET is not on the chain's path and is
/// kept.
pub fn phase_align(
    stages: &[Stage],
    wcrt_ns: &[u64],
    consumer: &Stage,
    opts: AlignOptions,
) -> (Vec<Stage>, Stage) {
    assert_eq!(stages.len(), wcrt_ns.len(), "one WCRT per stage");
    let mut out: Vec<Stage> = Vec::with_capacity(stages.len());
    let mut visible_at: Option<u64> = None;
    for (s, &wcrt) in stages.iter().zip(wcrt_ns) {
        let let_ns = if opts.shrink_lets {
            round_up(wcrt + opts.margin_ns, opts.tick_ns)
                .max(opts.tick_ns)
                .min(s.period_ns)
        } else {
            s.let_ns
        };
        let offset_ns = match visible_at {
            None => s.offset_ns,
            Some(t) => t % s.period_ns,
        };
        visible_at = Some(offset_ns + let_ns);
        out.push(Stage {
            period_ns: s.period_ns,
            offset_ns,
            let_ns,
        });
    }
    let consumer = Stage {
        offset_ns: visible_at.map_or(consumer.offset_ns, |t| t % consumer.period_ns),
        ..*consumer
    };
    (out, consumer)
}

#[cfg(test)]
mod tests {
    use super::super::chain::data_age;
    use super::*;

    const US: u64 = 1000;
    const MS: u64 = 1_000_000;

    fn st(period_ms: u64, offset_us: u64, let_us: u64) -> Stage {
        Stage {
            period_ns: period_ms * MS,
            offset_ns: offset_us * US,
            let_ns: let_us * US,
        }
    }

    fn opts(shrink: bool) -> AlignOptions {
        AlignOptions {
            tick_ns: 100 * US,
            margin_ns: 100 * US,
            shrink_lets: shrink,
        }
    }

    #[test]
    fn the_default_chain_shrinks_from_twelve_milliseconds_to_the_sum_of_its_lets() {
        // imu 1 kHz → filter 1 kHz → autopilot 100 Hz → plant 1 kHz, LET = period, offsets 0.
        let stages = [st(1, 0, 1000), st(1, 0, 1000), st(10, 0, 10_000)];
        let plant = st(1, 0, 1000);
        assert_eq!(data_age(&stages, &plant), Some((12 * MS, 12 * MS)));
        // WCRTs 50, 110, 260 µs: LETs 200, 300, 400 µs (WCRT + 100 µs, to the 100 µs tick).
        let (a, c) = phase_align(&stages, &[50 * US, 110 * US, 260 * US], &plant, opts(true));
        assert_eq!(
            a.iter()
                .map(|s| (s.offset_ns / US, s.let_ns / US))
                .collect::<Vec<_>>(),
            [(0, 200), (200, 300), (500, 400)]
        );
        assert_eq!(c.offset_ns, 900 * US);
        assert_eq!(c.let_ns, plant.let_ns, "the consumer's LET is kept");
        assert_eq!(data_age(&a, &c), Some((900 * US, 900 * US)));
    }

    #[test]
    fn offsets_alone_take_out_the_waiting_but_not_the_lets() {
        // A 10 ms producer's output is visible 2 ms into the period; a consumer released at
        // 3 ms reads it 3 ms old. Released at 2 ms it reads it 2 ms old; the LETs stay.
        let stages = [st(10, 0, 2000)];
        let consumer = st(10, 3000, 10_000);
        assert_eq!(data_age(&stages, &consumer), Some((3 * MS, 3 * MS)));
        let (a, c) = phase_align(&stages, &[500 * US], &consumer, opts(false));
        assert_eq!(a[0], stages[0]);
        assert_eq!(c.offset_ns, 2 * MS);
        assert_eq!(data_age(&a, &c), Some((2 * MS, 2 * MS)));
    }

    #[test]
    fn a_let_never_exceeds_its_period_and_offsets_wrap() {
        // A WCRT close to the period: the LET is the period. A producer whose output becomes
        // visible after the consumer's period wraps into it.
        let stages = [st(1, 900, 1000), st(2, 0, 2000)];
        let (a, c) = phase_align(&stages, &[950 * US, 300 * US], &st(1, 0, 1000), opts(true));
        assert_eq!(a[0].let_ns, MS, "min(period, WCRT + margin)");
        assert_eq!(a[1].offset_ns, (900 + 1000) * US % (2 * MS));
        assert_eq!(a[1].let_ns, 400 * US);
        assert_eq!(c.offset_ns, (1900 + 400) * US % MS);
        let (lo, hi) = data_age(&a, &c).unwrap();
        assert!(lo >= MS + 400 * US && hi <= 2 * MS + 400 * US, "{lo} {hi}");
    }
}
