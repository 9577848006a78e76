//! Data age along a chain under LET: from the release at which the sensor task sampled, to the
//! release of the final consumer that first sees the value derived from it.
//!
//! Every task of the chain is periodic with an offset and a logical execution time (LET): its
//! outputs of the release at `r` are visible from `r + LET`, and a reader at `t` takes the newest
//! visible one. The timeline alone decides which sample each release reads, so the ages are
//! exact: the analysis walks back from every release of the final consumer over two
//! hyperperiods (the first warms the pipeline up) and keeps those at which a new value reaches
//! it, as the report's chain latency counts them (first consumption of each sample).

/// One stage's timing, ns.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stage {
    /// Release period.
    pub period_ns: u64,
    /// Offset of the first release from the epoch.
    pub offset_ns: u64,
    /// Logical execution time: outputs visible at release + this.
    pub let_ns: u64,
}

/// The latest release of `s` whose output is visible at `t`, if any.
fn latest_visible(s: &Stage, t: u64) -> Option<u64> {
    let first_visible = s.offset_ns + s.let_ns;
    if t < first_visible {
        return None;
    }
    let k = (t - first_visible) / s.period_ns;
    Some(s.offset_ns + k * s.period_ns)
}

/// (min, max) data age, ns, from the sensor stage's release to the consumer's release that first
/// sees the value, over the steady state; `None` if nothing reaches the consumer in two
/// hyperperiods. `stages` are the writers from the sensor on; `consumer` the final reader (its
/// LET is not used).
pub fn data_age(stages: &[Stage], consumer: &Stage) -> Option<(u64, u64)> {
    let periods = stages
        .iter()
        .chain(std::iter::once(consumer))
        .map(|s| s.period_ns);
    let h = super::hyperperiod(periods)?;
    let warm = stages
        .iter()
        .map(|s| s.offset_ns + s.let_ns + s.period_ns)
        .sum::<u64>()
        + h;
    let mut ages: Option<(u64, u64)> = None;
    let mut previous: Option<u64> = None;
    let mut k = 0u64;
    loop {
        let rc = consumer.offset_ns + k * consumer.period_ns;
        k += 1;
        if rc > warm + 2 * h {
            break;
        }
        // Walk back: which release of each stage does this consumer release see?
        let mut t = rc;
        let mut seen = Vec::with_capacity(stages.len());
        let mut ok = true;
        for s in stages.iter().rev() {
            match latest_visible(s, t) {
                Some(r) => {
                    seen.push(r);
                    t = r;
                }
                None => {
                    ok = false;
                    break;
                }
            }
        }
        if !ok {
            continue;
        }
        let last_stage = seen[0];
        let sensor = *seen.last().expect("at least one stage");
        let fresh = previous != Some(last_stage);
        previous = Some(last_stage);
        if rc < warm || !fresh {
            continue;
        }
        let age = rc - sensor;
        ages = Some(match ages {
            None => (age, age),
            Some((lo, hi)) => (lo.min(age), hi.max(age)),
        });
    }
    ages
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn st(period_ms: u64, offset_us: u64, let_us: u64) -> Stage {
        Stage {
            period_ns: period_ms * MS,
            offset_ns: offset_us * 1000,
            let_ns: let_us * 1000,
        }
    }

    #[test]
    fn one_let_per_hop_at_equal_periods() {
        // imu → filter → plant, all 1 kHz, LET = period: the sensor sample is 2 ms old when the
        // plant (the consumer) reads the filtered value — every time.
        let stages = [st(1, 0, 1000), st(1, 0, 1000)];
        assert_eq!(data_age(&stages, &st(1, 0, 1000)), Some((2 * MS, 2 * MS)));
    }

    #[test]
    fn the_default_gyro_to_surface_chain_is_twelve_milliseconds() {
        // imu 1 kHz → filter 1 kHz → autopilot 100 Hz (LET 10 ms) → plant 1 kHz: 1 + 1 + 10.
        let stages = [st(1, 0, 1000), st(1, 0, 1000), st(10, 0, 10_000)];
        assert_eq!(data_age(&stages, &st(1, 0, 1000)), Some((12 * MS, 12 * MS)));
    }

    #[test]
    fn phase_aligned_short_lets_chain_within_one_millisecond() {
        // Each stage released 200 µs after its producer with a 200 µs LET.
        let stages = [st(1, 0, 200), st(1, 200, 200), st(10, 400, 200)];
        assert_eq!(
            data_age(&stages, &st(1, 600, 200)),
            Some((600_000, 600_000))
        );
    }

    #[test]
    fn a_slower_consumer_samples_so_the_age_spreads() {
        // 1 kHz sensor with 1 ms LET read by a 3 ms consumer at offset 0.5 ms: it sees the
        // sample released 1.5 ms or 2.5 ms or … before — always the newest visible.
        let stages = [st(1, 0, 1000)];
        let (lo, hi) = data_age(&stages, &st(3, 500, 1000)).unwrap();
        assert_eq!((lo, hi), (1_500_000, 1_500_000));
        // A consumer whose period does not divide evenly into the sensor's phase sees a range.
        let stages = [st(2, 0, 2000)];
        let (lo, hi) = data_age(&stages, &st(3, 0, 3000)).unwrap();
        assert_eq!((lo, hi), (2 * MS, 3 * MS));
    }
}
