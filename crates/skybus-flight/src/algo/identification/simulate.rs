//! The seeded flight-data simulator (RK4, excitations, measurement noise).

use super::*;

/// One elevator manoeuvre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Excitation {
    /// "3211" (3-2-1-1 multistep) or "doublet".
    pub kind: String,
    pub start_s: f64,
    /// Duration of the unit step.
    pub step_s: f64,
    pub amplitude_deg: f64,
}

impl Excitation {
    fn value(&self, t: f64) -> f64 {
        let pattern: &[(f64, f64)] = match self.kind.as_str() {
            "3211" => &[(3.0, 1.0), (2.0, -1.0), (1.0, 1.0), (1.0, -1.0)],
            _ => &[(1.0, 1.0), (1.0, -1.0)],
        };
        let mut t0 = self.start_s;
        for &(len, sign) in pattern {
            let t1 = t0 + len * self.step_s;
            if t >= t0 && t < t1 {
                return sign * self.amplitude_deg.to_radians();
            }
            t0 = t1;
        }
        0.0
    }
}

/// Simulation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    pub dt_s: f64,
    pub duration_s: f64,
    /// RK4 steps per sample interval.
    pub substeps: usize,
    pub excitation: Vec<Excitation>,
}

impl SimConfig {
    pub(crate) fn validate(&self) -> Result<()> {
        if !(self.dt_s > 0.0 && self.dt_s.is_finite())
            || !(self.duration_s > 0.0 && self.duration_s.is_finite())
        {
            return Err(IdError::Config(
                "dt_s and duration_s must be positive".into(),
            ));
        }
        if self.substeps == 0 {
            return Err(IdError::Config("substeps must be >= 1".into()));
        }
        for e in &self.excitation {
            if e.kind != "3211" && e.kind != "doublet" {
                return Err(IdError::Config(format!(
                    "excitation kind `{}` (want \"3211\" or \"doublet\")",
                    e.kind
                )));
            }
            if !(e.step_s > 0.0) || !e.amplitude_deg.is_finite() || !e.start_s.is_finite() {
                return Err(IdError::Config(
                    "excitation needs step_s > 0 and finite start/amplitude".into(),
                ));
            }
        }
        Ok(())
    }
    pub fn input(&self, t: f64) -> f64 {
        self.excitation.iter().map(|e| e.value(t)).sum()
    }
}

/// RK4 step matrices for ẇ = A w + B u with u constant over the step of length h, composed
/// `m` times: w(t+mh) = P w + Q u. (RK4 on a linear system with held input is exactly this.)
pub(super) fn rk4_discretise<const D: usize>(
    a: &SMatrix<f64, D, D>,
    bv: &SVector<f64, D>,
    h: f64,
    m: usize,
) -> (SMatrix<f64, D, D>, SVector<f64, D>) {
    let x = a * h;
    let x2 = x * x;
    let x3 = x2 * x;
    let x4 = x3 * x;
    let id = SMatrix::<f64, D, D>::identity();
    let p = id + x + x2 * 0.5 + x3 * (1.0 / 6.0) + x4 * (1.0 / 24.0);
    let q = (id + x * 0.5 + x2 * (1.0 / 6.0) + x3 * (1.0 / 24.0)) * bv * h;
    let mut pm = id;
    let mut qm = SVector::<f64, D>::zeros();
    for _ in 0..m {
        qm = p * qm + q;
        pm = p * pm;
    }
    (pm, qm)
}

/// The seeded flight test flown one sample at a time: from trim (x = 0), RK4 with the input
/// held over each sample interval, white measurement noise `sigma·noise_scale` on every
/// measured state. The `longitudinal-plant` service flies it sample by sample; [`simulate`]
/// collects a whole record from it. Stepping allocates nothing.
#[derive(Debug, Clone)]
pub struct LongitudinalFlight {
    p: Matrix4<f64>,
    q: Vector4<f64>,
    x: Vector4<f64>,
    sim: SimConfig,
    sigma: [f64; 4],
    noise_scale: f64,
    rng: ChaCha8Rng,
    std_n: Normal<f64>,
    index: usize,
    samples: usize,
}

/// One measured sample of the flight test.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlightSample {
    pub t_s: f64,
    /// Measured (V, θ, ω_z, α) deviations from trim.
    pub x: [f64; 4],
    /// Elevator, rad, held over [t, t + dt).
    pub u: f64,
}

impl LongitudinalFlight {
    pub fn new(
        k: &KnownElements,
        truth: &Unknowns,
        sim: &SimConfig,
        sigma: &[f64; 4],
        noise_scale: f64,
        seed: u64,
    ) -> Result<Self> {
        sim.validate()?;
        let samples = (sim.duration_s / sim.dt_s).round() as usize + 1;
        if samples < MIN_SAMPLES {
            return Err(IdError::TooShort(format!(
                "simulation of {samples} samples"
            )));
        }
        let (p, q) = rk4_discretise::<4>(
            &k.matrix(truth),
            &k.b_vec(),
            sim.dt_s / sim.substeps as f64,
            sim.substeps,
        );
        Ok(Self {
            p,
            q,
            x: Vector4::zeros(),
            sim: sim.clone(),
            sigma: *sigma,
            noise_scale,
            rng: ChaCha8Rng::seed_from_u64(seed),
            std_n: Normal::new(0.0, 1.0).map_err(|e| IdError::Invalid(e.to_string()))?,
            index: 0,
            samples,
        })
    }

    /// How many samples the whole flight test has (`duration_s / dt_s + 1`).
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The sample interval, s.
    pub fn dt_s(&self) -> f64 {
        self.sim.dt_s
    }

    /// The next sample, or `None` once the flight test is over.
    pub fn next_sample(&mut self) -> Option<FlightSample> {
        if self.index >= self.samples {
            return None;
        }
        let t = self.index as f64 * self.sim.dt_s;
        let u = self.sim.input(t);
        let mut meas = [0.0; 4];
        for j in 0..4 {
            meas[j] =
                self.x[j] + self.noise_scale * self.sigma[j] * self.std_n.sample(&mut self.rng);
        }
        self.x = self.p * self.x + self.q * u;
        self.index += 1;
        Some(FlightSample { t_s: t, x: meas, u })
    }
}

/// Simulate from trim (x = 0) with RK4 and add white measurement noise `sigma·noise_scale`.
pub fn simulate(
    k: &KnownElements,
    truth: &Unknowns,
    sim: &SimConfig,
    sigma: &[f64; 4],
    noise_scale: f64,
    seed: u64,
) -> Result<Record> {
    let mut flight = LongitudinalFlight::new(k, truth, sim, sigma, noise_scale, seed)?;
    let n = flight.samples();
    let mut rec = Record::with_capacity(n);
    while let Some(s) = flight.next_sample() {
        rec.t.push(s.t_s);
        rec.x.push(s.x);
        rec.u.push(s.u);
    }
    Ok(rec)
}

// ---------------------------------------------------------------------------------------------
// Estimation (eq. 10–11)
// ---------------------------------------------------------------------------------------------
