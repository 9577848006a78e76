//! The sensing papers as services, each sensor a service of its own: the pyro-detectors
//! (simulated, seeded, with failures) publish their signals and the sun sensor solves the
//! paper's least squares with dark-detector exclusion and residual-based isolation of stuck or
//! biased detectors; the astro sensor (simulated) publishes corrections of the INS and the INS
//! corrector processes them in sessions, predicting between sessions. A sensor's simulated truth
//! travels beside its measurement (`has_truth` 1), so the estimate can be scored; real hardware
//! publishing the same message without truth (`has_truth` 0) replaces the simulator without
//! touching the algorithm, and the run reports its estimates unscored.

use super::BuildCtx;
use crate::algo::ins_session::{Predictor, SessionParams, SessionProcessor};
use crate::algo::sun_sensor::{
    default_threshold, estimate_fixed, simulate_signals_into, DetectorLayout, FdiConfig,
};
use crate::msg::{AstroCorrection, InsCorrection, SunDetectorSignals, SunEstimate};
use crate::settings::{SunFailure, SunFailureKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use skybus::bus::{Reader, Writer};
use skybus::exec::clock::monotonic_ns;
use skybus::exec::{Release, Task};
use skybus::msg::Header;
use skybus::report::PortReport;

/// The sun sensor's detector layout: the deployment's file, or the paper's 13 detectors.
/// At most as many detectors as [`SunDetectorSignals`] carries.
fn detector_layout(ctx: &BuildCtx<'_>) -> Result<DetectorLayout, String> {
    let layout = match ctx.plan.files.get(crate::SUN_LAYOUT_FILE) {
        Some((origin, text)) => {
            DetectorLayout::from_toml_str(text, origin).map_err(|e| e.to_string())?
        }
        None => DetectorLayout::paper_default(),
    };
    let room = SunDetectorSignals::default().signals.len();
    if layout.len() > room {
        return Err(format!(
            "the detector layout has {} detectors; the signals message carries at most {room}",
            layout.len()
        ));
    }
    Ok(layout)
}

/// The simulated pyro-detectors (sun-sensor paper): the sun turning about the body y axis, each
/// detector's signal with its noise, and the scenario's failures (dark, stuck, biased). They
/// publish what detector electronics would, so real hardware can take their place.
pub struct SunDetectorsTask {
    out: Writer<SunDetectorSignals>,
    layout: DetectorLayout,
    sun0: [f64; 3],
    rate_rad_s: f64,
    noise: f64,
    failures: Vec<SunFailure>,
    rng: ChaCha8Rng,
}

impl SunDetectorsTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let s = &fs.sun_sensor;
        let n = s.sun.iter().map(|v| v * v).sum::<f64>().sqrt();
        Ok(Self {
            out: ctx.writer("signals")?,
            layout: detector_layout(&ctx)?,
            sun0: [s.sun[0] / n, s.sun[1] / n, s.sun[2] / n],
            rate_rad_s: s.rotation_deg_s.to_radians(),
            noise: s.noise,
            failures: s.failures.clone(),
            rng: ChaCha8Rng::seed_from_u64(ctx.plan.deployment.seed.wrapping_add(0x5A11)),
        })
    }

    /// The true sun direction at time t: e(0) turned about the body y axis.
    fn sun_at(&self, t_s: f64) -> [f64; 3] {
        let (s, c) = (self.rate_rad_s * t_s).sin_cos();
        let e = self.sun0;
        [c * e[0] + s * e[2], e[1], -s * e[0] + c * e[2]]
    }
}

impl Task for SunDetectorsTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let t = r.logical_ns as f64 * 1e-9;
        let truth = self.sun_at(t);
        let n = self.layout.len();
        let mut dark_mask = 0u64;
        for f in self
            .failures
            .iter()
            .filter(|f| f.at_s <= t && f.kind == SunFailureKind::Dark && f.detector <= n)
        {
            dark_mask |= 1 << (f.detector - 1);
        }
        let mut msg = SunDetectorSignals {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: monotonic_ns(),
                ..Default::default()
            },
            count: n as u32,
            has_truth: 1,
            true_direction: truth,
            ..Default::default()
        };
        simulate_signals_into(
            &self.layout,
            truth,
            self.noise,
            dark_mask,
            &mut self.rng,
            &mut msg.signals[..n],
        );
        for f in self
            .failures
            .iter()
            .filter(|f| f.at_s <= t && f.detector <= n)
        {
            let i = f.detector - 1;
            match f.kind {
                SunFailureKind::Dark => {}
                SunFailureKind::Stuck => msg.signals[i] = 1.0,
                SunFailureKind::Bias => msg.signals[i] += 20.0 * self.noise,
            }
        }
        let _ = self.out.publish(msg);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_writer(&self.out)]
    }
}

/// The sun sensor's processing (sun-sensor paper eq. 1–2): least squares over the detectors
/// whose signals are above threshold, isolation of stuck or biased ones from the residuals.
/// It reads the detectors' signals from the bus, whoever publishes them.
pub struct SunSensorTask {
    signals: Reader<SunDetectorSignals>,
    out: Writer<SunEstimate>,
    layout: DetectorLayout,
    noise: f64,
    fdi: FdiConfig,
    errors: u64,
    stale_releases: u64,
    wrong_count: u64,
}

impl SunSensorTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        Ok(Self {
            signals: ctx.reader("signals")?,
            out: ctx.writer("estimate")?,
            layout: detector_layout(&ctx)?,
            noise: fs.sun_sensor.noise,
            fdi: FdiConfig::default(),
            errors: 0,
            stale_releases: 0,
            wrong_count: 0,
        })
    }
}

impl Task for SunSensorTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn warm_up(&mut self) {
        self.signals.poll();
    }

    fn step(&mut self, r: &Release) {
        let input = self.signals.read_at(r.logical_ns);
        let Some(m) = input.value.filter(|_| input.fresh) else {
            self.stale_releases += 1; // nothing new from the detectors: no estimate
            return;
        };
        let n = self.layout.len();
        if m.count as usize != n {
            self.wrong_count += 1; // another sensor's signals: not this layout's to solve
            return;
        }
        let thr = default_threshold(self.noise);
        let Ok(e) = estimate_fixed(
            &self.layout,
            &m.signals[..n],
            thr,
            0,
            self.noise,
            Some(&self.fdi),
        ) else {
            self.errors += 1; // fewer than three usable detectors: nothing to publish
            return;
        };
        let mut cov = [0.0; 9];
        for i in 0..3 {
            for j in 0..3 {
                cov[3 * i + j] = e.covariance[i][j];
            }
        }
        let msg = SunEstimate {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: m.header.origin_ns,
                ..Default::default()
            },
            direction: e.direction,
            covariance: cov,
            used_mask: e.used,
            excluded_mask: e.excluded,
            isolated_mask: e.isolated,
            residual_rms: e.residual_rms,
            consistent: e.consistent as u32,
            has_truth: m.has_truth,
            true_direction: m.true_direction,
        };
        let _ = self.out.publish(msg);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.signals),
            PortReport::of_writer(&self.out),
        ]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("estimate_failures", self.errors),
            ("stale_releases", self.stale_releases),
            ("wrong_detector_count", self.wrong_count),
        ]
    }
}

/// The simulated astro sensor (INS paper): the INS error angle β (an initial misalignment and a
/// constant drift) measured with noise and occasional gross errors, one correction per release,
/// scenario time running at `dt_s` per release.
pub struct AstroSensorTask {
    out: Writer<AstroCorrection>,
    dt_s: f64,
    beta0: f64,
    drift: f64,
    noise: Normal<f64>,
    outlier_p: f64,
    rng: ChaCha8Rng,
}

impl AstroSensorTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let s = &fs.ins;
        let mut rng = ChaCha8Rng::seed_from_u64(ctx.plan.deployment.seed.wrapping_add(0x1A5));
        let beta0 = Normal::new(0.0, 1.0e-3)
            .map_err(|e| e.to_string())?
            .sample(&mut rng);
        let drift = Normal::new(0.0, 4.85e-7)
            .map_err(|e| e.to_string())?
            .sample(&mut rng);
        Ok(Self {
            out: ctx.writer("astro")?,
            dt_s: s.dt_s,
            beta0,
            drift,
            noise: Normal::new(0.0, s.noise_rad).map_err(|e| e.to_string())?,
            outlier_p: s.outlier_probability,
            rng,
        })
    }
}

impl Task for AstroSensorTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn step(&mut self, r: &Release) {
        let t = (r.index + 1) as f64 * self.dt_s;
        let truth = self.beta0 + self.drift * t;
        let mut z = truth + self.noise.sample(&mut self.rng);
        if self.rng.gen::<f64>() < self.outlier_p {
            let mag = self.rng.gen_range(2.0e-4..5.0e-3);
            z += if self.rng.gen::<bool>() { mag } else { -mag };
        }
        let _ = self.out.publish(AstroCorrection {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: monotonic_ns(),
                ..Default::default()
            },
            t_s: t,
            measured_beta_rad: z,
            true_beta_rad: truth,
            has_truth: 1,
            reserved: 0,
        });
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![PortReport::of_writer(&self.out)]
    }
}

/// The INS corrector (INS paper): session processing of the astro corrections it reads from the
/// bus (each once), and prediction of β with the last session's drift between sessions.
pub struct InsCorrectorTask {
    astro: Reader<AstroCorrection>,
    out: Writer<InsCorrection>,
    proc: SessionProcessor,
    predictor: Option<Predictor>,
    last_t_s: f64,
    sessions: u32,
    last_rejected: u64,
    stale_releases: u64,
}

impl InsCorrectorTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        let fs = ctx.settings()?;
        let s = &fs.ins;
        let params = SessionParams {
            n: s.n,
            dt_s: s.dt_s,
            d_km: s.d_km,
            ..Default::default()
        };
        Ok(Self {
            astro: ctx.reader("astro")?,
            out: ctx.writer("correction")?,
            proc: SessionProcessor::new(params).map_err(|e| format!("ins: {e}"))?,
            predictor: None,
            last_t_s: f64::NEG_INFINITY,
            sessions: 0,
            last_rejected: 0,
            stale_releases: 0,
        })
    }
}

impl Task for InsCorrectorTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn warm_up(&mut self) {
        self.astro.poll();
    }

    fn step(&mut self, r: &Release) {
        let input = self.astro.read_at(r.logical_ns);
        // Each correction once: a stale or repeated one is not a new measurement.
        let Some(a) = input.value.filter(|a| input.fresh && a.t_s > self.last_t_s) else {
            self.stale_releases += 1;
            return;
        };
        self.last_t_s = a.t_s;
        let (t, z) = (a.t_s, a.measured_beta_rad);
        let mut mode = if self.predictor.is_some() { 2 } else { 0 };
        if let Ok(Some(res)) = self.proc.push(t, z) {
            self.sessions += 1;
            self.last_rejected = res.rejected_mask;
            if res.quorum_ok {
                self.predictor = Some(Predictor::from_fixed(&res));
                mode = 1;
            }
        }
        let (beta, drift) = match &self.predictor {
            Some(p) => (p.predict(t), p.drift_rad_s),
            None => (z, 0.0),
        };
        let msg = InsCorrection {
            header: Header {
                logical_ns: r.valid_from_ns,
                origin_ns: a.header.origin_ns,
                ..Default::default()
            },
            t_s: t,
            measured_beta_rad: z,
            beta_rad: beta,
            drift_rad_s: drift,
            mode,
            sessions: self.sessions,
            rejected_mask: self.last_rejected,
            true_beta_rad: a.true_beta_rad,
            has_truth: a.has_truth,
            reserved: 0,
        };
        let _ = self.out.publish(msg);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.astro),
            PortReport::of_writer(&self.out),
        ]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![
            ("sessions", self.sessions as u64),
            ("stale_releases", self.stale_releases),
        ]
    }
}
