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

/// Simulate from trim (x = 0) with RK4 and add white measurement noise `sigma·noise_scale`.
pub fn simulate(
    k: &KnownElements,
    truth: &Unknowns,
    sim: &SimConfig,
    sigma: &[f64; 4],
    noise_scale: f64,
    seed: u64,
) -> Result<Record> {
    sim.validate()?;
    let n = (sim.duration_s / sim.dt_s).round() as usize + 1;
    if n < MIN_SAMPLES {
        return Err(IdError::TooShort(format!("simulation of {n} samples")));
    }
    let u_m = k.matrix(truth);
    let (p, q) = rk4_discretise::<4>(
        &u_m,
        &k.b_vec(),
        sim.dt_s / sim.substeps as f64,
        sim.substeps,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let std_n = Normal::new(0.0, 1.0).map_err(|e| IdError::Invalid(e.to_string()))?;
    let mut x = Vector4::zeros();
    let mut rec = Record {
        t: Vec::with_capacity(n),
        x: Vec::with_capacity(n),
        u: Vec::with_capacity(n),
    };
    for i in 0..n {
        let t = i as f64 * sim.dt_s;
        let u = sim.input(t);
        let mut meas = [0.0; 4];
        for j in 0..4 {
            meas[j] = x[j] + noise_scale * sigma[j] * std_n.sample(&mut rng);
        }
        rec.t.push(t);
        rec.x.push(meas);
        rec.u.push(u);
        x = p * x + q * u;
    }
    Ok(rec)
}

// ---------------------------------------------------------------------------------------------
// Estimation (eq. 10–11)
// ---------------------------------------------------------------------------------------------
