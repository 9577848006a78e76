//! The identification paper as two services: the `longitudinal-plant` flies the Tu-154B-like
//! longitudinal flight test (the seeded simulator of `algo::identification`, one sample at a
//! time) and publishes its measured record frame by frame; the `identifier` collects the frames
//! from its queuing port and, once the record covers the flight test, identifies the four
//! unknown elements in the background. A flight-data playback or a HIL I/O process publishing
//! the same frames (truth flag zero) replaces the plant without touching the identifier.

use super::BuildCtx;
use crate::algo::identification::{
    identify, parse_config, parse_csv, IdentConfig, KChoice, LongitudinalFlight, Record,
};
use crate::msg::{IdentificationEstimate, LongitudinalFrame, FRAME_SAMPLES};
use skybus::bus::{Reader, Writer};
use skybus::exec::clock::monotonic_ns;
use skybus::exec::{Release, Task};
use skybus::msg::Header;
use skybus::report::PortReport;

/// The Tu-154B-like model file (known elements, truth, prior, noise, the flight test).
fn model() -> Result<IdentConfig, String> {
    parse_config(crate::TU154B_LONGITUDINAL).map_err(|e| format!("identifier model: {e}"))
}

/// The measurement noise the identifier weighs the record with: the model's (paper Table 2),
/// scaled as the deployment says.
fn noise_scale(ctx: &BuildCtx<'_>) -> Result<f64, String> {
    Ok(ctx.settings()?.identification.noise_scale.unwrap_or(1.0))
}

/// Flies the flight test: each release integrates the next `samples_per_frame` samples and
/// publishes them as one frame; after the last sample it publishes nothing. A restarted plant
/// flies the test again from its start.
pub struct LongitudinalPlantTask {
    out: Writer<LongitudinalFrame>,
    flight: LongitudinalFlight,
    per_frame: usize,
    truth: [f64; 4],
    flown: u64,
}

impl LongitudinalPlantTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let cfg = model()?;
        let settings = ctx.settings()?.identification;
        let flight = LongitudinalFlight::new(
            &cfg.known,
            &cfg.truth,
            &cfg.simulation,
            &cfg.noise.sigma,
            noise_scale(&ctx)?,
            ctx.plan.deployment.seed,
        )
        .map_err(|e| format!("longitudinal plant: {e}"))?;
        Ok(Self {
            out: ctx.writer("record")?,
            flight,
            per_frame: settings
                .samples_per_frame
                .map_or(FRAME_SAMPLES, |n| n as usize),
            truth: cfg.truth.to_array(),
            flown: 0,
        })
    }
}

impl Task for LongitudinalPlantTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let mut f = LongitudinalFrame {
            dt_s: self.flight.dt_s(),
            has_truth: 1,
            truth: self.truth,
            ..Default::default()
        };
        let mut n = 0;
        while n < self.per_frame {
            let Some(s) = self.flight.next_sample() else {
                break;
            };
            if n == 0 {
                f.t0_s = s.t_s;
            }
            f.speed_m_s[n] = s.x[0];
            f.path_angle_rad[n] = s.x[1];
            f.pitch_rate_rad_s[n] = s.x[2];
            f.alpha_rad[n] = s.x[3];
            f.elevator_rad[n] = s.u;
            n += 1;
        }
        if n == 0 {
            return;
        }
        f.count = n as u32;
        f.header = Header {
            logical_ns: r.valid_from_ns,
            origin_ns: monotonic_ns(),
            ..Default::default()
        };
        self.flown += n as u64;
        let _ = self.out.publish(f);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_writer(&self.out)]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![("samples_flown", self.flown)]
    }
}

/// Where the identifier's flight record comes from.
enum Source {
    /// Frames on the bus, collected into `record` until it covers the flight test.
    Frames {
        queue: Reader<LongitudinalFrame>,
        record: Record,
        /// How many samples make the whole flight test at the record's sample interval.
        wanted: usize,
        truth: Option<[f64; 4]>,
    },
    /// A recorded flight read from the deployment's CSV file.
    File(Option<Record>),
}

/// Background identification (identification paper): identifies the four unknown longitudinal
/// elements from a flight record — the frames on its `record` input, or the deployment's CSV
/// file — then republishes the estimate with its standard deviations at every release.
///
/// Collecting a frame allocates nothing (the record's storage is reserved when the task is
/// built); the analysis itself allocates and takes a few hundred milliseconds of CPU, which is
/// why the kind runs in the background class, never at SCHED_FIFO.
pub struct IdentifierTask {
    out: Writer<IdentificationEstimate>,
    source: Source,
    model: IdentConfig,
    sigma: [f64; 4],
    estimate: Option<IdentificationEstimate>,
    failure: Option<String>,
    frames: u64,
    /// Frames that did not continue the record (a plant restart, a lost frame): the record
    /// started over.
    record_restarts: u64,
    /// Frames of a flight test joined in its middle, waiting for one that starts it.
    frames_before_start: u64,
    /// Samples in the record when it was last looked at (the whole test once identified).
    record_samples: u64,
}

impl IdentifierTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let model = model()?;
        let scale = noise_scale(&ctx)?;
        let source = match ctx.queue::<LongitudinalFrame>("record")? {
            Some(queue) => {
                let sim = &model.simulation;
                let wanted = (sim.duration_s / sim.dt_s).round() as usize + 1;
                Source::Frames {
                    queue,
                    // The last frame may run past the test by up to a frame's samples.
                    record: Record::with_capacity(wanted + FRAME_SAMPLES),
                    wanted,
                    truth: None,
                }
            }
            None => {
                let (_, text) = ctx
                    .plan
                    .files
                    .get(crate::IDENTIFICATION_INPUT_FILE)
                    .ok_or("identifier: no flight record: wire input `record` or set [identification] input")?;
                Source::File(Some(
                    parse_csv(text).map_err(|e| format!("identifier: {e}"))?,
                ))
            }
        };
        Ok(Self {
            out: ctx.writer("estimate")?,
            source,
            sigma: model.noise.sigma.map(|s| s * scale),
            model,
            estimate: None,
            failure: None,
            frames: 0,
            record_restarts: 0,
            frames_before_start: 0,
            record_samples: 0,
        })
    }

    /// The estimate of `record`, with its standard deviations and splitting.
    fn identify(
        &self,
        record: &Record,
        truth: Option<[f64; 4]>,
    ) -> Result<IdentificationEstimate, String> {
        let m = &self.model;
        let est = identify(
            &m.known,
            &m.prior,
            record,
            &self.sigma,
            KChoice::LeastTrace,
            &m.estimation,
        )
        .map_err(|e| format!("identifier: {e}"))?;
        let cols = |c: (usize, usize)| [c.0 as u32, c.1 as u32];
        Ok(IdentificationEstimate {
            estimate: est.unknowns.to_array(),
            std: est.std.to_array(),
            truth: truth.unwrap_or_default(),
            has_truth: truth.is_some() as u32,
            k1_columns: cols(est.splitting.k1_columns),
            k2_columns: cols(est.splitting.k2_columns),
            ..Default::default()
        })
    }
}

/// Appends `f` to `record` if it continues it or starts a flight test; a frame that does
/// neither breaks the record, which starts over (with this frame, if it starts a test).
fn collect(record: &mut Record, f: &LongitudinalFrame) -> Collected {
    let starts = f.t0_s.abs() < 0.5 * f.dt_s;
    let mut broken = false;
    if let Some(&last) = record.t.last() {
        let dt = if record.t.len() > 1 {
            record.t[1] - record.t[0]
        } else {
            f.dt_s
        };
        let continues = (f.t0_s - (last + dt)).abs() < 1e-6 * dt && (f.dt_s - dt).abs() < 1e-9 * dt;
        if !continues {
            record.truncate(0);
            broken = true;
        }
    }
    if record.t.is_empty() && !starts {
        return if broken {
            Collected::Broken
        } else {
            Collected::BeforeStart
        };
    }
    for i in 0..(f.count as usize).min(FRAME_SAMPLES) {
        record.t.push(f.t0_s + i as f64 * f.dt_s);
        record.x.push([
            f.speed_m_s[i],
            f.path_angle_rad[i],
            f.pitch_rate_rad_s[i],
            f.alpha_rad[i],
        ]);
        record.u.push(f.elevator_rad[i]);
    }
    if broken {
        Collected::Broken
    } else {
        Collected::Appended
    }
}

enum Collected {
    Appended,
    /// The frame did not continue the record, which started over (with it, if it starts a
    /// flight test).
    Broken,
    BeforeStart,
}

impl Task for IdentifierTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let mut done: Option<(Record, Option<[f64; 4]>)> = None;
        match &mut self.source {
            Source::Frames {
                queue,
                record,
                wanted,
                truth,
            } => {
                if self.estimate.is_none() && self.failure.is_none() {
                    let (frames, restarts, early) = (
                        &mut self.frames,
                        &mut self.record_restarts,
                        &mut self.frames_before_start,
                    );
                    queue.drain_at(r.logical_ns, |f| {
                        *frames += 1;
                        if record.t.len() >= *wanted {
                            return;
                        }
                        match collect(record, f) {
                            Collected::Appended => {}
                            Collected::Broken => *restarts += 1,
                            Collected::BeforeStart => *early += 1,
                        }
                        if f.has_truth == 1 {
                            *truth = Some(f.truth);
                        }
                    });
                    self.record_samples = record.t.len().min(*wanted) as u64;
                    if record.t.len() >= *wanted {
                        record.truncate(*wanted);
                        done = Some((std::mem::take(record), *truth));
                    }
                } else {
                    // Keep the queue drained: the record is complete.
                    queue.drain_at(r.logical_ns, |_| {});
                }
            }
            Source::File(record) => {
                if let Some(rec) = record.take() {
                    done = Some((rec, None));
                }
            }
        }
        if let Some((rec, truth)) = done {
            match self.identify(&rec, truth) {
                Ok(e) => self.estimate = Some(e),
                Err(e) => self.failure = Some(e),
            }
        }
        let Some(mut e) = self.estimate else { return };
        e.header = Header {
            logical_ns: r.valid_from_ns,
            origin_ns: monotonic_ns(),
            ..Default::default()
        };
        let _ = self.out.publish(e);
    }

    fn ports(&self) -> Vec<PortReport> {
        let mut p = vec![PortReport::of_writer(&self.out)];
        if let Source::Frames { queue, .. } = &self.source {
            p.insert(0, PortReport::of_reader(queue));
        }
        p
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("identification_failed", self.failure.is_some() as u64),
            ("frames", self.frames),
            ("record_samples", self.record_samples),
            ("record_restarts", self.record_restarts),
            ("frames_before_start", self.frames_before_start),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(t0_s: f64, count: u32) -> LongitudinalFrame {
        let mut f = LongitudinalFrame {
            t0_s,
            dt_s: 0.05,
            count,
            ..Default::default()
        };
        for i in 0..count as usize {
            f.speed_m_s[i] = t0_s + i as f64 * 0.05;
        }
        f
    }

    fn len(r: &Record) -> usize {
        r.t.len()
    }

    #[test]
    fn frames_that_continue_the_record_are_appended_in_order() {
        let mut r = Record::default();
        assert!(matches!(
            collect(&mut r, &frame(0.0, 32)),
            Collected::Appended
        ));
        assert!(matches!(
            collect(&mut r, &frame(1.6, 32)),
            Collected::Appended
        ));
        assert!(matches!(
            collect(&mut r, &frame(3.2, 5)),
            Collected::Appended
        ));
        assert_eq!(len(&r), 69);
        for (i, (t, x)) in r.t.iter().zip(&r.x).enumerate() {
            assert!((t - i as f64 * 0.05).abs() < 1e-9, "sample {i} at {t}");
            assert!(
                (x[0] - t).abs() < 1e-9,
                "sample {i}'s payload follows its time"
            );
        }
    }

    #[test]
    fn a_lost_frame_or_a_restarted_test_starts_the_record_over() {
        let mut r = Record::default();
        collect(&mut r, &frame(0.0, 32));
        collect(&mut r, &frame(1.6, 32));
        // The frame at 3.2 s was lost: the record would not be uniformly sampled.
        assert!(matches!(
            collect(&mut r, &frame(4.8, 32)),
            Collected::Broken
        ));
        assert_eq!(len(&r), 0, "waits for the start of a test");
        assert!(matches!(
            collect(&mut r, &frame(6.4, 32)),
            Collected::BeforeStart
        ));
        // The plant restarted and flies the test again from its start.
        assert!(matches!(
            collect(&mut r, &frame(0.0, 32)),
            Collected::Appended
        ));
        collect(&mut r, &frame(1.6, 32));
        assert!(matches!(
            collect(&mut r, &frame(0.0, 32)),
            Collected::Broken
        ));
        assert_eq!(
            len(&r),
            32,
            "started over with the restarted test's first frame"
        );
        assert_eq!(r.t[0], 0.0);
    }

    /// The identifier stops collecting once the record covers the test, so the last frame runs
    /// past it by at most a frame less one sample: the storage reserved at build holds that,
    /// and collecting never reallocates.
    #[test]
    fn the_reserved_record_holds_the_last_frame_past_the_test() {
        let wanted = 100;
        let mut r = Record::with_capacity(wanted + FRAME_SAMPLES);
        let (p, cap) = (r.t.as_ptr(), r.t.capacity());
        let mut t0 = 0.0;
        while r.t.len() < wanted {
            collect(&mut r, &frame(t0, FRAME_SAMPLES as u32));
            t0 += FRAME_SAMPLES as f64 * 0.05;
        }
        assert_eq!(len(&r), 128, "four frames: 28 past the test");
        assert_eq!((r.t.as_ptr(), r.t.capacity()), (p, cap), "no reallocation");
        r.truncate(wanted);
        assert_eq!((r.t.len(), r.x.len(), r.u.len()), (wanted, wanted, wanted));
    }

    #[test]
    fn joining_a_test_in_its_middle_waits_for_its_start() {
        let mut r = Record::default();
        assert!(matches!(
            collect(&mut r, &frame(8.0, 32)),
            Collected::BeforeStart
        ));
        assert_eq!(len(&r), 0);
    }
}
