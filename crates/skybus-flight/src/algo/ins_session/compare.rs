//! The seeded session simulator with gross outliers, and the comparison with the Kalman baseline.

use super::*;

/// What the simulated astro corrections look like (the paper gives no numbers; these are
/// skybus's, see the docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimParams {
    /// σ of the true initial error β0 ~ N(0, σ²), rad.
    pub beta0_sigma_rad: f64,
    /// σ of the true (constant) drift ~ N(0, σ²), rad/s.
    pub drift_sigma_rad_s: f64,
    /// White measurement noise σ, rad.
    pub noise_sigma_rad: f64,
    /// Gross failure: added error of magnitude U(min, max), random sign, rad.
    pub outlier_min_rad: f64,
    pub outlier_max_rad: f64,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            beta0_sigma_rad: 1.0e-3,    // ≈ 3.4′
            drift_sigma_rad_s: 4.85e-7, // ≈ 0.1 °/h
            noise_sigma_rad: 2.0e-5,    // ≈ 4″
            outlier_min_rad: 2.0e-4,    // ≈ 41″, above δ = 1 km / 6370 km
            outlier_max_rad: 5.0e-3,    // ≈ 17′
        }
    }
}

impl SimParams {
    fn validate(&self) -> Result<(), InsError> {
        let ok = |x: f64| x.is_finite() && x >= 0.0;
        if !(ok(self.beta0_sigma_rad)
            && ok(self.drift_sigma_rad_s)
            && ok(self.noise_sigma_rad)
            && ok(self.outlier_min_rad)
            && ok(self.outlier_max_rad)
            && self.outlier_min_rad <= self.outlier_max_rad)
        {
            return Err(InsError::BadComparison {
                what: "simulator sigmas must be finite and ≥ 0, outlier_min ≤ outlier_max".into(),
            });
        }
        Ok(())
    }
}

/// The Kalman tuning matched to a simulator: true noise σ, constant drift, diffuse prior on β
/// (10 × β0's σ) and on the drift (10 × its σ), no gate.
pub fn kalman_config_for(sim: &SimParams) -> KalmanConfig {
    KalmanConfig {
        meas_sigma_rad: sim.noise_sigma_rad,
        drift_rw_rad_s_per_sqrt_s: 0.0,
        p0_beta_rad: 10.0 * sim.beta0_sigma_rad.max(1e-12),
        p0_drift_rad_s: 10.0 * sim.drift_sigma_rad_s.max(1e-15),
        gate_sigma: None,
    }
}

/// One simulated session.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSession {
    pub beta0_rad: f64,
    pub drift_rad_s: f64,
    /// `(t_i, β_i)`, `t_i = i·Δt`, `i = 0..n`.
    pub measurements: Vec<(f64, f64)>,
    /// Indices carrying a gross failure.
    pub outliers: Vec<usize>,
}

impl SimSession {
    /// True β at `t_s`.
    pub fn truth(&self, t_s: f64) -> f64 {
        self.beta0_rad + self.drift_rad_s * t_s
    }
}

/// Simulates `params.n` measurements `β0 + v t_i + e_i` (+ a gross failure with probability
/// `outlier_prob` per measurement).
pub fn simulate_session(
    params: &SessionParams,
    sim: &SimParams,
    outlier_prob: f64,
    rng: &mut ChaCha8Rng,
) -> SimSession {
    let std = |s: f64| Normal::new(0.0, s).expect("σ ≥ 0");
    let beta0 = std(sim.beta0_sigma_rad).sample(rng);
    let drift = std(sim.drift_sigma_rad_s).sample(rng);
    let noise = std(sim.noise_sigma_rad);
    let mut measurements = Vec::with_capacity(params.n);
    let mut outliers = Vec::new();
    for i in 0..params.n {
        let t = i as f64 * params.dt_s;
        let mut z = beta0 + drift * t + noise.sample(rng);
        if rng.gen::<f64>() < outlier_prob {
            let a = sim.outlier_min_rad
                + (sim.outlier_max_rad - sim.outlier_min_rad) * rng.gen::<f64>();
            z += if rng.gen::<bool>() { a } else { -a };
            outliers.push(i);
        }
        measurements.push((t, z));
    }
    SimSession {
        beta0_rad: beta0,
        drift_rad_s: drift,
        measurements,
        outliers,
    }
}

/// RMS errors of one method.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RmsPair {
    /// RMS of β̂(t_end) − β(t_end), rad.
    pub beta: f64,
    /// RMS of v̂ − v, rad/s.
    pub drift: f64,
}

/// `{session, kalman} × {beta, drift}`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RmsTable {
    pub session: RmsPair,
    pub kalman: RmsPair,
}

/// Result of [`compare`].
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Comparison {
    pub rms: RmsTable,
    pub sessions: usize,
    pub outlier_prob: f64,
    pub seed: u64,
    /// Gross failures injected in all sessions.
    pub outliers_injected: usize,
    /// Sessions whose first three measurements had no majority.
    pub quorum_failures: usize,
    /// RMS β error at t_end of the literal (20), `β*_n + v (t_n − t_1)`, rad.
    pub session_literal_beta: f64,
}

/// [`compare_with`] with the default simulator and the matched, ungated Kalman filter.
pub fn compare(
    params: &SessionParams,
    sessions: usize,
    outlier_prob: f64,
    seed: u64,
) -> Result<Comparison, InsError> {
    let sim = SimParams::default();
    compare_with(
        params,
        &sim,
        &kalman_config_for(&sim),
        sessions,
        outlier_prob,
        seed,
    )
}

/// Runs `sessions` seeded sessions through [`process_session`] and [`KalmanBetaDrift`] and
/// returns the RMS errors of β at the end of the session (the epoch the one-shot correction
/// and the prediction mode start from) and of the drift.
pub fn compare_with(
    params: &SessionParams,
    sim: &SimParams,
    kcfg: &KalmanConfig,
    sessions: usize,
    outlier_prob: f64,
    seed: u64,
) -> Result<Comparison, InsError> {
    params.validate()?;
    sim.validate()?;
    if sessions == 0 {
        return Err(InsError::BadComparison {
            what: "--sessions must be ≥ 1".into(),
        });
    }
    if !(0.0..=1.0).contains(&outlier_prob) {
        return Err(InsError::BadComparison {
            what: format!("--outlier-prob {outlier_prob} must be in [0, 1]"),
        });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut sb, mut sd, mut kb, mut kd, mut lb) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut injected = 0;
    let mut qfail = 0;
    for _ in 0..sessions {
        let s = simulate_session(params, sim, outlier_prob, &mut rng);
        injected += s.outliers.len();
        let t_end = s.measurements.last().expect("n ≥ 3").0;
        let truth_end = s.truth(t_end);
        let r = process_session(params, &s.measurements)?;
        if !r.quorum_ok {
            qfail += 1;
        }
        sb += (r.beta_rad.last().unwrap() - truth_end).powi(2);
        lb += (r.steps.beta_literal_20.last().unwrap() - truth_end).powi(2);
        sd += (r.drift_rad_s - s.drift_rad_s).powi(2);
        let mut kf = KalmanBetaDrift::new(*kcfg);
        for &(t, z) in &s.measurements {
            kf.update(t, z)?;
        }
        let (b, v) = kf.estimate();
        kb += (b - truth_end).powi(2);
        kd += (v - s.drift_rad_s).powi(2);
    }
    let m = sessions as f64;
    let rms = |x: f64| (x / m).sqrt();
    Ok(Comparison {
        rms: RmsTable {
            session: RmsPair {
                beta: rms(sb),
                drift: rms(sd),
            },
            kalman: RmsPair {
                beta: rms(kb),
                drift: rms(kd),
            },
        },
        sessions,
        outlier_prob,
        seed,
        outliers_injected: injected,
        quorum_failures: qfail,
        session_literal_beta: rms(lb),
    })
}
