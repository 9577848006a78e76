//! Characterisation of the MEMS rate-gyro filters behind `skybus analyze mems-filter`
//! (issue 5): Galkin, Vorobyov & Kondratyev, "Study of micromechanical sensors output signal
//! filtering by its transient value fixed compensation" (`docs/papers.md`, paper 5).
//!
//! Everything here *drives* the existing pieces — [`FixedCompensationFilter`],
//! [`FirstOrderFilter`] (both through [`RateFilter`]) and [`GyroNoise`] — and measures them;
//! nothing is re-implemented.
//!
//! Set-up and assumptions (see `docs/mems-filter.md`, section 6):
//! * **Sample rate 1 kHz** ([`DEFAULT_SAMPLE_RATE_HZ`]). The paper never states its output
//!   rate f_и. 1 kHz is the only rate at which one two-link time constant reproduces *both*
//!   Table 2's 40 Hz amplitude ratio (0.77) and Table 3's two-link noise ratio (0.38); at
//!   500 Hz or 2 kHz the same fit gives 0.54 or 0.28 for the noise ratio.
//! * **Two-link time constant T = 2.8 ms** ([`PAPER_TIME_CONSTANT_S`]): at 1 kHz
//!   (β = 2.8) the discrete filter gives |H(40 Hz)| = 0.773 (Table 2: 0.7728–0.7729) and
//!   σ_out/σ_in = √(α/(2−α)) = 0.389 on white noise (Table 3: 0.38). Its lag at 5 Hz is 5.0°,
//!   not Table 3's 18°: that 18° is the admissible-lag bound of Fig. 6, and a T meeting it at
//!   5 Hz (10.4 ms) is reported separately in `table3`.
//! * **Noise**: `sigma_deg_s` is the total σ of the synthetic gyro noise, in °/s (GyroNoise is
//!   unit-agnostic; its docs say rad/s but it is linear). `white`: all white; `flicker`: all
//!   1/f; `mixed`: σ/√2 of each (equal variances, total σ). Δσ = `compensation`·σ.
//! * **Noise ratio** σ_out/σ_in: population standard deviations of output and input over the
//!   same samples, after a common warm-up of max(N, ⌈30β⌉) samples.
//! * **Sine response** (Tables 1–2, Fig. 5): clean input Ω·sin(2πf n/f_s) (no noise); after
//!   the warm-up plus one period, a window of max(4, ⌈f·1 s⌉) whole periods is measured:
//!   - `amplitude_ratio`: least-squares fundamental (a·sin + b·cos + c) amplitude / Ω;
//!   - `phase_lag_deg`: lag of the output's upward zero crossing behind the input's, per
//!     period (last crossing within ±¼ period of the input's), averaged — the quantity the
//!     paper's φ = arcsin(Δσ/Ω) describes. The crossing instant is located with the
//!     filter's [`CrossingModel`]: cubic interpolation of the output for the two-link
//!     filter; for the fixed-compensation filter, where the input equals the (held,
//!     piecewise-constant) correction x − y — the continuous-time crossing the paper's
//!     formula is about. `sampled_phase_lag_deg` is the plain cubic-on-output reading,
//!     which a branch switch between two samples can shift by a fraction of a sample;
//!   - `fundamental_phase_lag_deg`: phase of the fitted fundamental;
//!   - `crest_ratio`: half peak-to-peak of the output / Ω (sampled; for the two-link filter
//!     it is biased low by up to 1 − cos(πf/f_s) because the samples miss the crest).
//!
//!   For the linear two-link filter all three phase/amplitude measures agree with the
//!   analytic transfer function (tested); for the nonlinear fixed-compensation filter they
//!   differ, and the JSON gives them all.

use std::f64::consts::PI;
use std::path::Path;
use std::str::FromStr;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde_json::{json, Value};

use crate::algo::mems_filter::{FirstOrderFilter, FixedCompensationFilter, RateFilter};
use crate::sim::gyro::{GyroNoise, GyroNoiseParams};

/// Assumed gyro output rate f_и, Hz (not stated by the paper; see the module docs).
pub const DEFAULT_SAMPLE_RATE_HZ: f64 = 1000.0;
/// Two-link time constant fitted to Table 2 (40 Hz) and Table 3 (noise) at 1 kHz, s.
pub const PAPER_TIME_CONSTANT_S: f64 = 2.8e-3;
/// The paper's Tables 1–2 frequencies, Hz.
pub const PAPER_FREQUENCIES_HZ: [f64; 7] = [1.0, 2.0, 3.0, 4.0, 5.0, 10.0, 40.0];
/// The paper's Tables 1–2 amplitudes Ω, °/s.
pub const PAPER_AMPLITUDES_DEG_S: [f64; 3] = [6.0, 120.0, 240.0];
/// Table 1 as printed: rows = frequencies, columns = amplitudes 6, 120, 240 °/s.
pub const PAPER_TABLE1: [[f64; 3]; 7] = [
    [1.0, 1.0, 1.0],
    [1.0, 1.0, 1.0],
    [1.0, 0.999912513, 0.999956253],
    [1.0, 0.999941673, 0.999972917],
    [1.0, 0.999875022, 0.999937505],
    [0.997652629, 0.999875031, 0.999940007],
    [0.997523239, 0.999874786, 0.999937385],
];
/// Table 2 as printed (two-link filter), same layout.
pub const PAPER_TABLE2: [[f64; 3]; 7] = [
    [0.992024893, 0.999687555, 0.999729189],
    [0.993028676, 0.998991742, 0.999041685],
    [0.99418607, 0.997792007, 0.997833487],
    [0.99122433, 0.996125452, 0.99617923],
    [0.988356283, 0.994059373, 0.994094267],
    [0.974198818, 0.976997417, 0.977075782],
    [0.7703307, 0.772808548, 0.772873849],
];
/// Compensation sweep of `--sweep-compensation` and Fig. 3: k = Δσ/σ = 0, 0.1, …, 3.0.
pub const SWEEP_STEPS: usize = 30;
pub const SWEEP_MAX_K: f64 = 3.0;
/// Windows N drawn in Fig. 3 (besides the input's own).
pub const FIG3_WINDOWS: [usize; 3] = [17, 65, 257];
/// The admissible lag of Fig. 6 / Table 3, degrees at 5 Hz.
pub const ADMISSIBLE_LAG_DEG: f64 = 18.0;

/// Kind of synthetic gyro noise fed to the filters.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NoiseKind {
    White,
    Flicker,
    Mixed,
}

impl NoiseKind {
    pub fn as_str(&self) -> &'static str {
        match self {
            NoiseKind::White => "white",
            NoiseKind::Flicker => "flicker",
            NoiseKind::Mixed => "mixed",
        }
    }
}

impl FromStr for NoiseKind {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.to_ascii_lowercase().as_str() {
            "white" => Ok(NoiseKind::White),
            "flicker" => Ok(NoiseKind::Flicker),
            "mixed" => Ok(NoiseKind::Mixed),
            other => Err(format!(
                "noise must be white, flicker or mixed, got {other:?}"
            )),
        }
    }
}

/// Inputs of the `analyze mems-filter` computations.
#[derive(Debug, Clone, PartialEq)]
pub struct MemsInput {
    /// Total input noise σ, °/s (paper: 0.46).
    pub sigma_deg_s: f64,
    /// Moving-mean window N, samples (paper: 65).
    pub window: usize,
    /// Relative compensation k, Δσ = k·σ (paper: 1.0).
    pub compensation: f64,
    /// Noise samples for the noise-ratio computations (default 200 000 = 200 s at 1 kHz).
    pub samples: usize,
    /// Seed of [`GyroNoise`].
    pub seed: u64,
    pub noise: NoiseKind,
    /// Gyro output rate, Hz (assumed 1000, see module docs).
    pub sample_rate_hz: f64,
    /// Two-link filter time constant T, s (2.8 ms, see module docs).
    pub first_order_time_constant_s: f64,
}

impl Default for MemsInput {
    fn default() -> Self {
        Self {
            sigma_deg_s: 0.46,
            window: 65,
            compensation: 1.0,
            samples: 200_000,
            seed: 1,
            noise: NoiseKind::White,
            sample_rate_hz: DEFAULT_SAMPLE_RATE_HZ,
            first_order_time_constant_s: PAPER_TIME_CONSTANT_S,
        }
    }
}

impl MemsInput {
    /// Δσ = k·σ, °/s.
    pub fn delta_sigma(&self) -> f64 {
        self.compensation * self.sigma_deg_s
    }

    /// β = T·f_s of the two-link filter.
    pub fn beta(&self) -> f64 {
        self.first_order_time_constant_s * self.sample_rate_hz
    }

    /// Common warm-up excluded from every measurement: max(N, ⌈30β⌉) samples.
    pub fn warmup_samples(&self) -> usize {
        self.window.max((30.0 * self.beta()).ceil() as usize)
    }

    /// Checks the input; the `*_json` functions return `{"error": msg}` when this fails.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.sigma_deg_s.is_finite() && self.sigma_deg_s > 0.0) {
            return Err(format!(
                "sigma must be finite and > 0 °/s, got {}",
                self.sigma_deg_s
            ));
        }
        if !(self.compensation.is_finite() && self.compensation >= 0.0) {
            return Err(format!(
                "compensation must be finite and ≥ 0, got {}",
                self.compensation
            ));
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(format!(
                "sample rate must be finite and > 0 Hz, got {}",
                self.sample_rate_hz
            ));
        }
        // Constructing the filters checks the window (1 ..= 1024) and T.
        FixedCompensationFilter::new(self.window, self.delta_sigma()).map_err(|e| e.to_string())?;
        FirstOrderFilter::from_time_constant(self.first_order_time_constant_s, self.sample_rate_hz)
            .map_err(|e| e.to_string())?;
        let min = 10 * self.warmup_samples();
        if self.samples < min {
            return Err(format!(
                "samples must be at least {min} (10 × the warm-up of {} samples), got {}",
                self.warmup_samples(),
                self.samples
            ));
        }
        Ok(())
    }

    fn json(&self) -> Value {
        json!({
            "sigma_deg_s": self.sigma_deg_s,
            "window": self.window,
            "compensation": self.compensation,
            "delta_sigma_deg_s": self.delta_sigma(),
            "samples": self.samples,
            "seed": self.seed,
            "noise": self.noise.as_str(),
            "sample_rate_hz": self.sample_rate_hz,
            "first_order_time_constant_s": self.first_order_time_constant_s,
            "first_order_beta": self.beta(),
            "warmup_samples": self.warmup_samples(),
        })
    }

    fn fixed(&self, window: usize, delta: f64) -> FixedCompensationFilter {
        FixedCompensationFilter::new(window, delta).expect("validated")
    }

    fn first_order_with(&self, t: f64) -> FirstOrderFilter {
        FirstOrderFilter::from_time_constant(t, self.sample_rate_hz).expect("validated")
    }
}

// ---------------------------------------------------------------------------------------
// Noise suppression
// ---------------------------------------------------------------------------------------

/// The input's noise record: `samples` draws of [`GyroNoise`] with the input's kind and σ.
pub fn noise_series(input: &MemsInput) -> Vec<f64> {
    let s = input.sigma_deg_s;
    let (white, flicker) = match input.noise {
        NoiseKind::White => (s, 0.0),
        NoiseKind::Flicker => (0.0, s),
        NoiseKind::Mixed => (s / 2f64.sqrt(), s / 2f64.sqrt()),
    };
    let params = GyroNoiseParams {
        white_sigma: white,
        flicker_sigma: flicker,
        bias: 0.0,
        sample_rate_hz: input.sample_rate_hz,
    };
    let mut g = GyroNoise::new(params, input.seed).expect("validated σ and rate");
    (0..input.samples).map(|_| g.sample()).collect()
}

fn std_dev(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
}

/// σ_out/σ_in of `filter` on `noise`, both over `noise[skip..]`.
pub fn noise_ratio(filter: &mut dyn RateFilter, noise: &[f64], skip: usize) -> f64 {
    filter.reset();
    let out: Vec<f64> = noise.iter().map(|&x| filter.step(x)).collect();
    std_dev(&out[skip..]) / std_dev(&noise[skip..])
}

/// Fixed-compensation σ_out/σ_in against k = Δσ/σ for window `window` (k = 0 … 3 step 0.1),
/// on one common noise record.
fn sweep_curve(input: &MemsInput, noise: &[f64], window: usize) -> Vec<(f64, f64)> {
    let skip = input.warmup_samples().max(window);
    (0..=SWEEP_STEPS)
        .map(|i| {
            let k = SWEEP_MAX_K * i as f64 / SWEEP_STEPS as f64;
            let mut f = input.fixed(window, k * input.sigma_deg_s);
            (k, noise_ratio(&mut f, noise, skip))
        })
        .collect()
}

fn optimum(curve: &[(f64, f64)]) -> (f64, f64) {
    *curve
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .expect("non-empty")
}

fn error_json(e: String) -> Value {
    json!({ "error": e })
}

/// `{"noise_ratio": {"fixed_compensation", "first_order"}, "input": {...}}`.
pub fn noise_ratio_json(input: &MemsInput) -> Value {
    if let Err(e) = input.validate() {
        return error_json(e);
    }
    let noise = noise_series(input);
    let skip = input.warmup_samples();
    let fixed = noise_ratio(
        &mut input.fixed(input.window, input.delta_sigma()),
        &noise,
        skip,
    );
    let first = noise_ratio(
        &mut input.first_order_with(input.first_order_time_constant_s),
        &noise,
        skip,
    );
    json!({
        "noise_ratio": { "fixed_compensation": fixed, "first_order": first },
        "input": input.json(),
        "paper": {
            "fixed_compensation": 0.54,
            "first_order": 0.38,
            "fixed_compensation_adxr150_record": 0.65,
            "note": "Table 3 (0.54 vs 0.38) and Fig. 2 (−35 % on a real ADXR150 record, N = 65, Δσ = 1σ = 0.46 °/s); ours are on synthetic noise",
        },
    })
}

/// `{"sweep": [{"compensation", "noise_ratio"}], "optimum": {"compensation", "noise_ratio"}}`
/// for the input's window (Fig. 3's curve for that N).
pub fn sweep_json(input: &MemsInput) -> Value {
    if let Err(e) = input.validate() {
        return error_json(e);
    }
    let noise = noise_series(input);
    let curve = sweep_curve(input, &noise, input.window);
    let (k, r) = optimum(&curve);
    json!({
        "sweep": curve.iter().map(|&(k, r)| json!({ "compensation": k, "noise_ratio": r })).collect::<Vec<_>>(),
        "optimum": { "compensation": k, "noise_ratio": r, "delta_sigma_deg_s": k * input.sigma_deg_s },
        "input": input.json(),
    })
}

// ---------------------------------------------------------------------------------------
// Sine response
// ---------------------------------------------------------------------------------------

/// Steady-state response of a filter to a clean sine, see the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SineResponse {
    pub amplitude_ratio: f64,
    /// Zero-crossing lag under the filter's [`CrossingModel`].
    pub phase_lag_deg: f64,
    /// Zero-crossing lag with [`CrossingModel::Smooth`] (what cubic interpolation of the
    /// output samples alone gives); equals `phase_lag_deg` for the two-link filter.
    pub sampled_phase_lag_deg: f64,
    pub fundamental_phase_lag_deg: f64,
    pub crest_ratio: f64,
}

impl SineResponse {
    fn json(&self) -> Value {
        json!({
            "amplitude_ratio": self.amplitude_ratio,
            "phase_lag_deg": finite_or_null(self.phase_lag_deg),
            "sampled_phase_lag_deg": finite_or_null(self.sampled_phase_lag_deg),
            "fundamental_phase_lag_deg": self.fundamental_phase_lag_deg,
            "crest_ratio": self.crest_ratio,
        })
    }
}

fn finite_or_null(x: f64) -> Value {
    if x.is_finite() {
        json!(x)
    } else {
        Value::Null
    }
}

/// Root in [0, 1] (local coordinates: nodes u = −1, 0, 1, 2 ↔ samples i−2, i−1, i, i+1) of
/// the cubic through `p`, by Newton from the linear estimate between u = 0 and 1. `None` if
/// Newton leaves the interval or strays more than ¼ sample from the linear estimate.
fn cubic_root(p: [f64; 4]) -> Option<f64> {
    let lin = p[1] / (p[1] - p[2]);
    let poly = |u: f64| -> (f64, f64) {
        let l = [
            -u * (u - 1.0) * (u - 2.0) / 6.0,
            (u + 1.0) * (u - 1.0) * (u - 2.0) / 2.0,
            -(u + 1.0) * u * (u - 2.0) / 2.0,
            (u + 1.0) * u * (u - 1.0) / 6.0,
        ];
        let dl = [
            -(3.0 * u * u - 6.0 * u + 2.0) / 6.0,
            (3.0 * u * u - 4.0 * u - 1.0) / 2.0,
            -(3.0 * u * u - 2.0 * u - 2.0) / 2.0,
            (3.0 * u * u - 1.0) / 6.0,
        ];
        (
            (0..4).map(|k| p[k] * l[k]).sum(),
            (0..4).map(|k| p[k] * dl[k]).sum(),
        )
    };
    let mut u = lin;
    for _ in 0..30 {
        let (v, d) = poly(u);
        if d == 0.0 || !d.is_finite() {
            return None;
        }
        let step = v / d;
        u -= step;
        if step.abs() < 1e-15 {
            break;
        }
    }
    (u.is_finite() && (0.0..=1.0).contains(&u) && (u - lin).abs() < 0.25).then_some(u)
}

/// How the output between samples is reconstructed to time its zero crossings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CrossingModel {
    /// The output is smooth: cubic through the output samples i−2 … i+1 (linear fallback).
    /// Right for linear filters.
    Smooth,
    /// The output is the input minus a piecewise-constant correction `c = x − y` (the
    /// fixed-compensation filter: c ∈ {−Δσ, 0, +Δσ}), the correction decided at sample i
    /// holding over (i−1, i]: on that interval the output is x(t) − c(i), x the
    /// cubic-interpolated input. A jump of the correction at a sample instant that takes the
    /// output from ≤ 0 to > 0 counts as a crossing at that instant. Interpolating the output
    /// samples instead smears a branch switch into the crossing, or misses a crossing when
    /// the output's negative stretch falls between two samples (at 40 Hz, Ω = 6 °/s,
    /// Δσ = 0.92 °/s the Smooth model reads 1.1° for a continuous-time 8.8°).
    HeldCorrection,
}

/// Mean lag (degrees) of the output's upward zero crossing behind the input's, one per
/// period: the last upward crossing within ±¼ period of the input's (NaN if none in any
/// period).
fn zero_crossing_lag(
    x: &[f64],
    y: &[f64],
    period: f64,
    start: usize,
    len: usize,
    model: CrossingModel,
) -> f64 {
    let mut lags = Vec::new();
    let mut k = (start as f64 / period).ceil() as usize;
    loop {
        let t0 = k as f64 * period; // input upward zero crossing, in samples
        let lo = (t0 - period / 4.0).ceil().max(2.0) as usize;
        let hi = (t0 + period / 4.0).floor() as usize;
        if hi + 2 >= y.len() || t0 >= (start + len) as f64 {
            break;
        }
        let mut last = None;
        for i in lo.max(start)..=hi {
            let found = match model {
                CrossingModel::Smooth => (y[i - 1] <= 0.0 && y[i] > 0.0).then(|| {
                    let lin = y[i - 1] / (y[i - 1] - y[i]);
                    cubic_root([y[i - 2], y[i - 1], y[i], y[i + 1]]).unwrap_or(lin)
                }),
                CrossingModel::HeldCorrection => {
                    let c = x[i] - y[i];
                    let g0 = x[i - 1] - c; // output just after sample i−1
                    if y[i - 1] <= 0.0 && g0 > 0.0 {
                        Some(0.0) // upward jump at the sample instant
                    } else if g0 <= 0.0 && y[i] > 0.0 {
                        let lin = g0 / (g0 - y[i]);
                        Some(cubic_root([x[i - 2] - c, g0, y[i], x[i + 1] - c]).unwrap_or(lin))
                    } else {
                        None
                    }
                }
            };
            if let Some(u) = found {
                last = Some((i - 1) as f64 + u);
            }
        }
        if let Some(t) = last {
            lags.push((t - t0) / period * 360.0);
        }
        k += 1;
    }
    if lags.is_empty() {
        f64::NAN
    } else {
        lags.iter().sum::<f64>() / lags.len() as f64
    }
}

/// Drive `filter` (reset first) with Ω·sin(2πf n/f_s) and measure its steady state after
/// `warmup` samples plus one period.
pub fn sine_response(
    filter: &mut dyn RateFilter,
    omega: f64,
    freq_hz: f64,
    sample_rate_hz: f64,
    warmup: usize,
    model: CrossingModel,
) -> SineResponse {
    filter.reset();
    let period = sample_rate_hz / freq_hz; // samples, not necessarily integer
    let start = warmup + period.ceil() as usize;
    let cycles = (freq_hz * 1.0).ceil().max(4.0);
    let len = (cycles * period).round() as usize;
    let total = start + len + period.ceil() as usize;
    let w = 2.0 * PI * freq_hz / sample_rate_hz;
    let x: Vec<f64> = (0..total).map(|n| omega * (w * n as f64).sin()).collect();
    let y: Vec<f64> = x.iter().map(|&v| filter.step(v)).collect();

    // Least-squares fundamental over [start, start+len).
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    let mut r = nalgebra::Vector3::<f64>::zeros();
    for (n, &yn) in y.iter().enumerate().skip(start).take(len) {
        let th = w * n as f64;
        let b = nalgebra::Vector3::new(th.sin(), th.cos(), 1.0);
        m += b * b.transpose();
        r += b * yn;
    }
    let c = m.lu().solve(&r).expect("regular normal equations");
    let amp = c[0].hypot(c[1]);
    // y ≈ R·sin(θ − φ) = R cos φ sin θ − R sin φ cos θ.
    let fund_lag = (-c[1]).atan2(c[0]);

    let lag = zero_crossing_lag(&x, &y, period, start, len, model);
    let sampled = zero_crossing_lag(&x, &y, period, start, len, CrossingModel::Smooth);
    let win = &y[start..start + len];
    let (mx, mn) = win
        .iter()
        .fold((f64::MIN, f64::MAX), |(a, b), &v| (a.max(v), b.min(v)));
    SineResponse {
        amplitude_ratio: amp / omega,
        phase_lag_deg: lag,
        sampled_phase_lag_deg: sampled,
        fundamental_phase_lag_deg: fund_lag.to_degrees(),
        crest_ratio: (mx - mn) / 2.0 / omega,
    }
}

/// φ = arcsin(Δσ/Ω) in degrees (`None` if Δσ > Ω), and whether the derivation's regime holds
/// for a causal N-sample mean at (f, f_s): the moving mean is below zero at the output's
/// crossing, −A·sin(φ − ψ) > 0 with ψ = (N−1)πf/f_s, A = sin(Nπf/f_s)/(N sin(πf/f_s))
/// (docs/mems-filter.md §3.2). Outside the regime the lag is 0 instead.
pub fn arcsin_prediction(
    delta: f64,
    omega: f64,
    window: usize,
    freq_hz: f64,
    fs: f64,
) -> Option<(f64, bool)> {
    if delta > omega {
        return None;
    }
    let phi = (delta / omega).asin();
    let x = PI * freq_hz / fs;
    let n = window as f64;
    let psi = (n - 1.0) * x;
    let a = if window == 1 {
        1.0
    } else {
        (n * x).sin() / (n * x.sin())
    };
    Some((phi.to_degrees(), -a * (phi - psi).sin() > 0.0))
}

/// Discrete two-link time constant whose lag at `freq_hz` is `lag_deg` (lag of
/// H = α/(1 − (1−α)e^{−jθ}) is atan(β sinθ / (1 + β(1 − cosθ))), solved for β).
pub fn time_constant_for_lag(lag_deg: f64, freq_hz: f64, fs: f64) -> f64 {
    let th = 2.0 * PI * freq_hz / fs;
    let t = lag_deg.to_radians().tan();
    let beta = t / (th.sin() - t * (1.0 - th.cos()));
    beta / fs
}

struct Row {
    freq: f64,
    omega: f64,
    fixed: SineResponse,
    first: SineResponse,
    analytic: (f64, f64),
    arcsin: Option<(f64, bool)>,
}

fn table_rows(input: &MemsInput) -> Vec<Row> {
    let fs = input.sample_rate_hz;
    let warm = input.warmup_samples();
    let mut rows = Vec::new();
    for &freq in &PAPER_FREQUENCIES_HZ {
        for &omega in &PAPER_AMPLITUDES_DEG_S {
            let mut fixed = input.fixed(input.window, input.delta_sigma());
            let mut first = input.first_order_with(input.first_order_time_constant_s);
            let analytic = first.frequency_response(freq, fs);
            rows.push(Row {
                freq,
                omega,
                fixed: sine_response(
                    &mut fixed,
                    omega,
                    freq,
                    fs,
                    warm,
                    CrossingModel::HeldCorrection,
                ),
                first: sine_response(&mut first, omega, freq, fs, warm, CrossingModel::Smooth),
                analytic: (analytic.0, analytic.1.to_degrees()),
                arcsin: arcsin_prediction(input.delta_sigma(), omega, input.window, freq, fs),
            });
        }
    }
    rows
}

/// Tables 1–2 (rows for the paper's 7 frequencies × 3 amplitudes) and Table 3.
pub fn frequency_response_json(input: &MemsInput) -> Value {
    if let Err(e) = input.validate() {
        return error_json(e);
    }
    let rows = table_rows(input);
    let table = tables_1_2_json(&rows);
    let table3 = table3_json(input, &rows);
    json!({
        "frequency_response": table,
        "table3": table3,
        "input": input.json(),
    })
}

/// Tables 1–2: each row's measured responses next to the paper's printed amplitude ratios.
fn tables_1_2_json(rows: &[Row]) -> Vec<Value> {
    rows.iter()
        .enumerate()
        .map(|(i, r)| {
            let (fi, ai) = (i / 3, i % 3);
            let mut fixed = r.fixed.json();
            fixed["paper_amplitude_ratio"] = json!(PAPER_TABLE1[fi][ai]);
            let mut first = r.first.json();
            first["paper_amplitude_ratio"] = json!(PAPER_TABLE2[fi][ai]);
            first["analytic"] =
                json!({ "amplitude_ratio": r.analytic.0, "phase_lag_deg": r.analytic.1 });
            json!({
                "frequency_hz": r.freq,
                "amplitude_deg_s": r.omega,
                "fixed_compensation": fixed,
                "first_order": first,
                "arcsin_prediction_deg": r.arcsin.map(|a| json!(a.0)).unwrap_or(Value::Null),
                "arcsin_regime": r.arcsin.map(|a| json!(a.1)).unwrap_or(Value::Null),
            })
        })
        .collect()
}

/// Table 3: noise ratio, phase lag at 5 Hz and amplitude ratio at 40 Hz of both filters with
/// the paper's values, and the two-link filter whose lag at 5 Hz is the admissible 18°.
fn table3_json(input: &MemsInput, rows: &[Row]) -> Value {
    let fs = input.sample_rate_hz;
    let noise = noise_series(input);
    let skip = input.warmup_samples();
    let nr_fixed = noise_ratio(
        &mut input.fixed(input.window, input.delta_sigma()),
        &noise,
        skip,
    );
    let nr_first = noise_ratio(
        &mut input.first_order_with(input.first_order_time_constant_s),
        &noise,
        skip,
    );
    let at = |f: f64| rows.iter().filter(move |r| r.freq == f);
    let lag5: Vec<Value> = at(5.0)
        .map(|r| json!({ "amplitude_deg_s": r.omega, "phase_lag_deg": finite_or_null(r.fixed.phase_lag_deg),
                         "arcsin_prediction_deg": r.arcsin.map(|a| json!(a.0)).unwrap_or(Value::Null) }))
        .collect();
    let amp40: Vec<Value> = at(40.0)
        .map(|r| json!({ "amplitude_deg_s": r.omega, "amplitude_ratio": r.fixed.amplitude_ratio, "crest_ratio": r.fixed.crest_ratio }))
        .collect();
    let first5 = at(5.0).next().expect("5 Hz row").first;
    let first40 = at(40.0).next().expect("40 Hz row").first;
    let t18 = time_constant_for_lag(ADMISSIBLE_LAG_DEG, 5.0, fs);
    let f18 = input.first_order_with(t18);
    let nr18 = noise_ratio(
        &mut input.first_order_with(t18),
        &noise,
        input.window.max((30.0 * t18 * fs).ceil() as usize),
    );
    json!({
        "noise_ratio": {
            "fixed_compensation": nr_fixed,
            "first_order": nr_first,
            "paper": { "fixed_compensation": 0.54, "first_order": 0.38 },
        },
        "phase_lag_at_5hz_deg": {
            "fixed_compensation": lag5,
            "first_order": finite_or_null(first5.phase_lag_deg),
            "paper": { "fixed_compensation": "<1", "first_order": 18.0 },
        },
        "amplitude_ratio_at_40hz": {
            "fixed_compensation": amp40,
            "first_order": first40.amplitude_ratio,
            "paper": { "fixed_compensation": 0.99, "first_order": 0.77 },
        },
        "first_order_at_admissible_lag": {
            "note": "two-link filter whose lag at 5 Hz is the 18° bound of Fig. 6 (Table 3 row 2)",
            "time_constant_s": t18,
            "noise_ratio": nr18,
            "amplitude_ratio_at_40hz": f18.frequency_response(40.0, fs).0,
            "phase_lag_at_5hz_deg": f18.frequency_response(5.0, fs).1.to_degrees(),
        },
    })
}

// ---------------------------------------------------------------------------------------
// Plots
// ---------------------------------------------------------------------------------------

const COLORS: [RGBColor; 5] = [BLUE, RED, GREEN, MAGENTA, BLACK];

/// Writes `fig3_noise_vs_compensation.svg` (σ_out/σ_in vs Δσ/σ for N = 17, 65, 257 and the
/// input's N) and `fig5_frequency_response.svg` (phase lag and amplitude ratio vs frequency,
/// fixed compensation at Ω = 6, 120, 240 °/s and the two-link filter) into `dir`.
pub fn plots(input: &MemsInput, dir: &Path) -> Result<(), String> {
    input.validate()?;
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    plot_fig3(input, &dir.join("fig3_noise_vs_compensation.svg"))?;
    plot_fig5(input, &dir.join("fig5_frequency_response.svg"))
}

fn plot_fig3(input: &MemsInput, path: &Path) -> Result<(), String> {
    let noise = noise_series(input);
    let mut windows: Vec<usize> = FIG3_WINDOWS.to_vec();
    if !windows.contains(&input.window) {
        windows.push(input.window);
        windows.sort();
    }
    let curves: Vec<(usize, Vec<(f64, f64)>)> = windows
        .iter()
        .map(|&n| (n, sweep_curve(input, &noise, n)))
        .collect();
    let ymax = curves
        .iter()
        .flat_map(|c| c.1.iter().map(|p| p.1))
        .fold(1.0f64, f64::max)
        * 1.02;
    let root = SVGBackend::new(path, (900, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "Fig. 3: noise suppression vs compensation ({} noise, σ = {} °/s)",
                input.noise.as_str(),
                input.sigma_deg_s
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..SWEEP_MAX_K, 0.4f64.min(ymax - 0.5)..ymax)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("Δσ / σ")
        .y_desc("σ_out / σ_in")
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, (n, curve)) in curves.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        let width = if *n == input.window { 3 } else { 1 };
        let (k, r) = optimum(curve);
        chart
            .draw_series(LineSeries::new(
                curve.iter().copied(),
                c.stroke_width(width),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("N = {n} (optimum {r:.3} at Δσ = {k:.1}σ)"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

/// A curve of Fig. 5: its legend label and its (frequency, value) points.
type Curve = (String, Vec<(f64, f64)>);

fn plot_fig5(input: &MemsInput, path: &Path) -> Result<(), String> {
    let (lag_series, amp_series) = fig5_curves(input);
    let root = SVGBackend::new(path, (1000, 900)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let (top, bottom) = root.split_vertically(480);
    draw_fig5_phase_lag(input, &top, &lag_series)?;
    draw_fig5_amplitude_ratio(&bottom, &amp_series)?;
    root.present().map_err(|e| e.to_string())
}

/// Fig. 5's phase-lag and amplitude-ratio curves over 1 … 40 Hz: fixed compensation at each
/// of the paper's amplitudes (measured), then the two-link filter (analytic).
fn fig5_curves(input: &MemsInput) -> (Vec<Curve>, Vec<Curve>) {
    let freqs: Vec<f64> = (0..=32)
        .map(|i| 10f64.powf(i as f64 * 40f64.log10() / 32.0))
        .collect(); // 1 … 40 Hz
    let mut lag_series = Vec::new();
    let mut amp_series = Vec::new();
    for &omega in &PAPER_AMPLITUDES_DEG_S {
        let (lag, amp) = fixed_compensation_curves(input, &freqs, omega);
        lag_series.push(lag);
        amp_series.push(amp);
    }
    let (lag, amp) = two_link_curves(input, &freqs);
    lag_series.push(lag);
    amp_series.push(amp);
    (lag_series, amp_series)
}

/// The fixed-compensation filter's measured phase lag and amplitude ratio at `freqs` for a
/// sine of amplitude `omega`.
fn fixed_compensation_curves(input: &MemsInput, freqs: &[f64], omega: f64) -> (Curve, Curve) {
    let fs = input.sample_rate_hz;
    let warm = input.warmup_samples();
    let resp: Vec<(f64, SineResponse)> = freqs
        .iter()
        .map(|&f| {
            (
                f,
                sine_response(
                    &mut input.fixed(input.window, input.delta_sigma()),
                    omega,
                    f,
                    fs,
                    warm,
                    CrossingModel::HeldCorrection,
                ),
            )
        })
        .collect();
    let label = format!("fixed compensation, Ω = {omega} °/s");
    (
        (
            label.clone(),
            resp.iter()
                .map(|(f, r)| (*f, r.phase_lag_deg.max(1e-3)))
                .collect::<Vec<_>>(),
        ),
        (
            label,
            resp.iter()
                .map(|(f, r)| (*f, r.amplitude_ratio))
                .collect::<Vec<_>>(),
        ),
    )
}

/// The two-link filter's analytic phase lag and amplitude ratio at `freqs`.
fn two_link_curves(input: &MemsInput, freqs: &[f64]) -> (Curve, Curve) {
    let fs = input.sample_rate_hz;
    let fo = input.first_order_with(input.first_order_time_constant_s);
    let label = format!(
        "two-link, T = {:.1} ms (analytic)",
        input.first_order_time_constant_s * 1e3
    );
    (
        (
            label.clone(),
            freqs
                .iter()
                .map(|&f| (f, fo.frequency_response(f, fs).1.to_degrees()))
                .collect(),
        ),
        (
            label,
            freqs
                .iter()
                .map(|&f| (f, fo.frequency_response(f, fs).0))
                .collect(),
        ),
    )
}

/// Fig. 5's upper chart: the phase-lag curves, the arcsin(Δσ/Ω) predictions and the 18°
/// admissible lag.
fn draw_fig5_phase_lag(
    input: &MemsInput,
    top: &DrawingArea<SVGBackend<'_>, Shift>,
    lag_series: &[Curve],
) -> Result<(), String> {
    let fs = input.sample_rate_hz;
    let ymax = lag_series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .fold(1.0f64, f64::max)
        * 1.5;
    let mut chart = ChartBuilder::on(top)
        .caption(
            format!(
                "Fig. 5: phase lag, fixed compensation (N = {}, Δσ = {:.2} °/s) vs two-link",
                input.window,
                input.delta_sigma()
            ),
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((1.0f64..40.0).log_scale(), (0.05f64..ymax).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("frequency, Hz")
        .y_desc("phase lag (zero crossing), °")
        .x_labels(20)
        .light_line_style(WHITE)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, (label, pts)) in lag_series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    for (i, &omega) in PAPER_AMPLITUDES_DEG_S.iter().enumerate() {
        if let Some((phi, _)) = arcsin_prediction(input.delta_sigma(), omega, input.window, 1.0, fs)
        {
            let c = COLORS[i % COLORS.len()];
            chart
                .draw_series(LineSeries::new([(1.0, phi), (40.0, phi)], c.mix(0.35)))
                .map_err(|e| e.to_string())?;
        }
    }
    chart
        .draw_series(LineSeries::new(
            [(1.0, ADMISSIBLE_LAG_DEG), (40.0, ADMISSIBLE_LAG_DEG)],
            BLACK.mix(0.3),
        ))
        .map_err(|e| e.to_string())?
        .label("18° admissible lag (Fig. 6); faint lines: arcsin(Δσ/Ω)")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK.mix(0.3)));
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

/// Fig. 5's lower chart: the amplitude-ratio curves.
fn draw_fig5_amplitude_ratio(
    bottom: &DrawingArea<SVGBackend<'_>, Shift>,
    amp_series: &[Curve],
) -> Result<(), String> {
    let ymin = amp_series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .fold(1.0f64, f64::min)
        - 0.02;
    let mut chart = ChartBuilder::on(bottom)
        .caption(
            "amplitude ratio (fundamental) Ω_out / Ω_in",
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d((1.0f64..40.0).log_scale(), ymin..1.01f64)
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("frequency, Hz")
        .y_desc("Ω_out / Ω_in")
        .x_labels(20)
        .light_line_style(WHITE)
        .x_label_formatter(&|x| format!("{x:.0}"))
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, (label, pts)) in amp_series.iter().enumerate() {
        let c = COLORS[i % COLORS.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::mems_filter::three_way_rule;

    fn small(noise: NoiseKind) -> MemsInput {
        MemsInput {
            samples: 100_000,
            noise,
            ..MemsInput::default()
        }
    }

    #[test]
    fn input_parsing_and_validation() {
        assert_eq!("white".parse::<NoiseKind>().unwrap(), NoiseKind::White);
        assert_eq!("Flicker".parse::<NoiseKind>().unwrap(), NoiseKind::Flicker);
        assert_eq!("mixed".parse::<NoiseKind>().unwrap(), NoiseKind::Mixed);
        assert!("pink".parse::<NoiseKind>().is_err());
        assert!(MemsInput::default().validate().is_ok());
        for bad in [
            MemsInput {
                window: 0,
                ..MemsInput::default()
            },
            MemsInput {
                window: 5000,
                ..MemsInput::default()
            },
            MemsInput {
                sigma_deg_s: -1.0,
                ..MemsInput::default()
            },
            MemsInput {
                compensation: f64::NAN,
                ..MemsInput::default()
            },
            MemsInput {
                samples: 10,
                ..MemsInput::default()
            },
            MemsInput {
                sample_rate_hz: 0.0,
                ..MemsInput::default()
            },
            MemsInput {
                first_order_time_constant_s: -1.0,
                ..MemsInput::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
            assert!(noise_ratio_json(&bad)["error"].is_string());
            assert!(sweep_json(&bad)["error"].is_string());
            assert!(frequency_response_json(&bad)["error"].is_string());
        }
    }

    /// The filter's output equals the three-way rule (mean over the last N samples, current
    /// included) on hand-made sequences, after the pass-through warm-up.
    #[test]
    fn filter_output_is_the_three_way_rule_on_hand_made_sequences() {
        // N = 4, Δσ = 1: worked by hand.
        let input = [0.0, 0.0, 0.0, 0.0, 4.0, -4.0, 0.5, 2.0, 2.0, 2.0, 2.0, -1.0];
        // n=5: mean[0,0,0,4]=1, 4−1=3>1 → 3;  n=6: mean[0,0,4,−4]=0, −4+1=−3<0 → −3;
        // n=7: mean[0,4,−4,.5]=.125, inside → .5;  n=8: mean[4,−4,.5,2]=.625, 2−1=1>.625 → 1;
        // n=9: mean[−4,.5,2,2]=.125 → 1;  n=10: mean[.5,2,2,2]=1.625, inside → 2;
        // n=11: mean[2,2,2,2]=2 → 2;  n=12: mean[2,2,2,−1]=1.25, −1+1=0<1.25 → 0.
        let expected = [0.0, 0.0, 0.0, 0.0, 3.0, -3.0, 0.5, 1.0, 1.0, 2.0, 2.0, 0.0];
        let mut f = FixedCompensationFilter::new(4, 1.0).unwrap();
        let got: Vec<f64> = input.iter().map(|&x| f.step(x)).collect();
        assert_eq!(got, expected);
        // A staircase and a square wave checked against the pure rule with a brute-force mean.
        let stair: Vec<f64> = (0..60).map(|i| (i / 7) as f64 * 0.3 - 1.0).collect();
        let square: Vec<f64> = (0..60)
            .map(|i| if (i / 5) % 2 == 0 { 1.0 } else { -1.5 })
            .collect();
        for seq in [stair, square] {
            for (n, d) in [(3usize, 0.2), (8, 0.5)] {
                let mut f = FixedCompensationFilter::new(n, d).unwrap();
                for (i, &x) in seq.iter().enumerate() {
                    let y = f.step(x);
                    if i + 1 > n {
                        let mean = seq[i + 1 - n..=i].iter().sum::<f64>() / n as f64;
                        assert!((y - three_way_rule(x, mean, d)).abs() < 1e-12, "i={i}");
                    } else {
                        assert_eq!(y, x);
                    }
                }
            }
        }
    }

    #[test]
    fn json_shapes() {
        let input = small(NoiseKind::White);
        let v = noise_ratio_json(&input);
        for k in ["fixed_compensation", "first_order"] {
            assert!(v["noise_ratio"][k].as_f64().unwrap() > 0.0, "{k}");
        }
        assert_eq!(v["input"]["window"], 65);
        assert_eq!(v["input"]["noise"], "white");
        assert_eq!(v["input"]["sample_rate_hz"], 1000.0);

        let s = sweep_json(&input);
        let sweep = s["sweep"].as_array().unwrap();
        assert_eq!(sweep.len(), SWEEP_STEPS + 1);
        for p in sweep {
            assert!(p["compensation"].is_number() && p["noise_ratio"].is_number());
        }
        assert!(
            s["optimum"]["compensation"].is_number() && s["optimum"]["noise_ratio"].is_number()
        );

        let f = frequency_response_json(&input);
        let rows = f["frequency_response"].as_array().unwrap();
        assert_eq!(rows.len(), 21);
        for r in rows {
            assert!(r["frequency_hz"].is_number() && r["amplitude_deg_s"].is_number());
            for k in ["fixed_compensation", "first_order"] {
                assert!(r[k]["amplitude_ratio"].is_number(), "{k}");
                assert!(r[k]["phase_lag_deg"].is_number(), "{k}");
            }
            assert!(r["arcsin_prediction_deg"].is_number());
        }
        let t3 = &f["table3"];
        for k in [
            "noise_ratio",
            "phase_lag_at_5hz_deg",
            "amplitude_ratio_at_40hz",
        ] {
            assert!(
                t3[k]["fixed_compensation"].is_number() || t3[k]["fixed_compensation"].is_array(),
                "{k}"
            );
            assert!(t3[k]["first_order"].is_number(), "{k}");
            assert!(t3[k]["paper"].is_object(), "{k}");
        }
        // Deterministic for a seed.
        assert_eq!(noise_ratio_json(&input), v);
    }

    /// Fig. 3: σ_out/σ_in against Δσ falls from 1, reaches an interior minimum, then rises —
    /// for every noise kind.
    #[test]
    fn noise_suppression_has_an_interior_optimum() {
        for kind in [NoiseKind::White, NoiseKind::Mixed, NoiseKind::Flicker] {
            let input = small(kind);
            let s = sweep_json(&input);
            let sweep: Vec<(f64, f64)> = s["sweep"]
                .as_array()
                .unwrap()
                .iter()
                .map(|p| {
                    (
                        p["compensation"].as_f64().unwrap(),
                        p["noise_ratio"].as_f64().unwrap(),
                    )
                })
                .collect();
            let (k, r) = (
                s["optimum"]["compensation"].as_f64().unwrap(),
                s["optimum"]["noise_ratio"].as_f64().unwrap(),
            );
            eprintln!(
                "{kind:?}: optimum k = {k:.1}, ratio {r:.4}; curve {:?}",
                sweep
                    .iter()
                    .map(|p| (p.1 * 1000.0).round() / 1000.0)
                    .collect::<Vec<_>>()
            );
            let first = sweep[0].1;
            let last = sweep.last().unwrap().1;
            assert!((first - 1.0).abs() < 1e-12, "Δσ = 0 is the identity");
            assert!(
                k > 0.05 && k < SWEEP_MAX_K - 0.05,
                "optimum must be interior: {k}"
            );
            assert!(
                r < first - 0.05 && r < last - 0.05,
                "{kind:?}: {r} vs ends {first}, {last}"
            );
            if kind == NoiseKind::White {
                // Known-mean theory: optimum d* ≈ 0.88σ, ratio 0.583 (docs §3.1).
                assert!((0.6..=1.1).contains(&k), "{k}");
                assert!((r - 0.59).abs() < 0.02, "{r}");
            }
        }
    }

    /// φ = arcsin(Δσ/Ω) for the zero-crossing lag at every Table 1–2 frequency and
    /// amplitude (all inside the derivation's regime at N = 65, 1 kHz), within
    /// 0.1 % of φ + 0.0005° (observed: ≤ 0.012 %); hence independent of frequency. Outside
    /// the regime (N = 17, 1 Hz, 6 °/s: the mean tracks the sine) the lag is 0, as derived.
    #[test]
    fn phase_lag_follows_arcsin() {
        for (k, window) in [(1.0, 65usize), (2.0, 65), (1.0, 17)] {
            let input = MemsInput {
                compensation: k,
                window,
                ..MemsInput::default()
            };
            let rows = table_rows(&input);
            let mut checked = 0;
            for r in &rows {
                let (phi, regime) = r.arcsin.unwrap();
                let lag = r.fixed.phase_lag_deg;
                if regime {
                    checked += 1;
                    assert!(
                        (lag - phi).abs() <= 0.001 * phi + 0.0005,
                        "k={k} N={window} f={} Ω={}: lag {lag} vs arcsin {phi}",
                        r.freq,
                        r.omega
                    );
                } else {
                    assert!(lag.abs() < 0.002, "out of regime lag should be 0: {lag}");
                }
            }
            eprintln!(
                "k={k} N={window}: {checked}/21 rows in regime; lags {:?}",
                rows.iter()
                    .map(|r| format!(
                        "{}Hz/{}: {:.4}° (φ {:.4}°)",
                        r.freq,
                        r.omega,
                        r.fixed.phase_lag_deg,
                        r.arcsin.unwrap().0
                    ))
                    .collect::<Vec<_>>()
            );
            assert!(checked >= 18);
        }
    }

    /// The two-link filter's measured amplitude and phase are those of its transfer function
    /// H = α/(1 − (1−α)e^{−jθ}), at every table frequency, for several T.
    #[test]
    fn first_order_matches_analytic_transfer_function() {
        for t in [PAPER_TIME_CONSTANT_S, 10.3e-3, 50e-3] {
            let input = MemsInput {
                first_order_time_constant_s: t,
                ..MemsInput::default()
            };
            for &f in &PAPER_FREQUENCIES_HZ {
                let mut fo = input.first_order_with(t);
                let (mag, lag) = fo.frequency_response(f, 1000.0);
                let r = sine_response(
                    &mut fo,
                    120.0,
                    f,
                    1000.0,
                    input.warmup_samples(),
                    CrossingModel::Smooth,
                );
                assert_eq!(r.phase_lag_deg, r.sampled_phase_lag_deg);
                assert!(
                    (r.amplitude_ratio - mag).abs() < 1e-9,
                    "T={t} f={f}: {} vs {mag}",
                    r.amplitude_ratio
                );
                assert!(
                    (r.fundamental_phase_lag_deg - lag.to_degrees()).abs() < 1e-7,
                    "T={t} f={f}"
                );
                assert!(
                    (r.phase_lag_deg - lag.to_degrees()).abs() < 1e-3,
                    "T={t} f={f}: zc {} vs {}",
                    r.phase_lag_deg,
                    lag.to_degrees()
                );
                // The continuous 1/(Tp+1) is the small-θ limit (within 2 % of |H| to 10 Hz).
                let cont = 1.0 / (1.0 + (2.0 * PI * f * t).powi(2)).sqrt();
                if f <= 10.0 {
                    assert!((mag / cont - 1.0).abs() < 0.02, "T={t} f={f}");
                }
            }
        }
        // White-noise ratio √(α/(2−α)).
        let input = small(NoiseKind::White);
        let fo = input.first_order_with(input.first_order_time_constant_s);
        let a = fo.alpha();
        let v = noise_ratio_json(&input);
        let r = v["noise_ratio"]["first_order"].as_f64().unwrap();
        assert!((r / (a / (2.0 - a)).sqrt() - 1.0).abs() < 0.01, "{r}");
    }

    /// The chosen T = 2.8 ms at 1 kHz reproduces Table 2's 40 Hz ratio and Table 3's
    /// two-link noise ratio; the 18° bound of Table 3 needs T ≈ 10.4 ms.
    #[test]
    fn table2_and_table3_two_link_anchor() {
        let input = small(NoiseKind::White);
        let f = frequency_response_json(&input);
        let t3 = &f["table3"];
        let a40 = t3["amplitude_ratio_at_40hz"]["first_order"]
            .as_f64()
            .unwrap();
        let nr = t3["noise_ratio"]["first_order"].as_f64().unwrap();
        assert!((a40 - 0.7728).abs() < 0.005, "{a40}");
        assert!((nr - 0.38).abs() < 0.02, "{nr}");
        let t18 = t3["first_order_at_admissible_lag"]["time_constant_s"]
            .as_f64()
            .unwrap();
        let lag18 = t3["first_order_at_admissible_lag"]["phase_lag_at_5hz_deg"]
            .as_f64()
            .unwrap();
        assert!(
            (lag18 - 18.0).abs() < 1e-9 && (0.0100..0.0108).contains(&t18),
            "{t18} {lag18}"
        );
        // Fixed compensation: lag < 1° at 5 Hz for Ω = 120, 240 (Table 3 "<1"), not for 6 °/s.
        let lags = t3["phase_lag_at_5hz_deg"]["fixed_compensation"]
            .as_array()
            .unwrap();
        assert!(lags[0]["phase_lag_deg"].as_f64().unwrap() > 1.0);
        assert!(lags[1]["phase_lag_deg"].as_f64().unwrap() < 1.0);
        assert!(lags[2]["phase_lag_deg"].as_f64().unwrap() < 1.0);
        for r in f["frequency_response"].as_array().unwrap() {
            let g = |a: &str, b: &str| r[a][b].as_f64().unwrap_or(f64::NAN);
            eprintln!(
                "{:>4} Hz Ω={:>3}: FC amp {:.5} crest {:.5} (paper {:.6}) lag {:.4}° sampled {:.4}° fund {:.4}° arcsin {:.4}° | 2L amp {:.5} crest {:.5} (paper {:.6}) lag {:.3}°",
                r["frequency_hz"], r["amplitude_deg_s"],
                g("fixed_compensation", "amplitude_ratio"), g("fixed_compensation", "crest_ratio"), g("fixed_compensation", "paper_amplitude_ratio"),
                g("fixed_compensation", "phase_lag_deg"), g("fixed_compensation", "sampled_phase_lag_deg"), g("fixed_compensation", "fundamental_phase_lag_deg"),
                r["arcsin_prediction_deg"].as_f64().unwrap(),
                g("first_order", "amplitude_ratio"), g("first_order", "crest_ratio"), g("first_order", "paper_amplitude_ratio"), g("first_order", "phase_lag_deg"),
            );
        }
        eprintln!("table3: {}", serde_json::to_string_pretty(t3).unwrap());
    }

    /// The numbers quoted in docs/mems-filter.md §6, at the CLI defaults (200 000 samples,
    /// seed 1), for each noise kind.
    #[test]
    fn default_numbers() {
        for kind in [NoiseKind::White, NoiseKind::Mixed, NoiseKind::Flicker] {
            let input = MemsInput {
                noise: kind,
                ..MemsInput::default()
            };
            let v = noise_ratio_json(&input);
            let s = sweep_json(&input);
            let (fc, fo) = (
                v["noise_ratio"]["fixed_compensation"].as_f64().unwrap(),
                v["noise_ratio"]["first_order"].as_f64().unwrap(),
            );
            eprintln!(
                "{kind:?}: fixed {fc:.4}, first-order {fo:.4}; optimum k = {:.1} → {:.4}",
                s["optimum"]["compensation"].as_f64().unwrap(),
                s["optimum"]["noise_ratio"].as_f64().unwrap()
            );
            assert!(fc < 1.0 && fo < 1.0);
        }
    }

    #[test]
    fn plots_are_written() {
        let dir = std::env::temp_dir().join(format!("skybus-mems-plots-{}", std::process::id()));
        let input = MemsInput {
            samples: 50_000,
            ..MemsInput::default()
        };
        plots(&input, &dir).unwrap();
        for name in [
            "fig3_noise_vs_compensation.svg",
            "fig5_frequency_response.svg",
        ] {
            let s = std::fs::read_to_string(dir.join(name)).unwrap();
            assert!(
                s.starts_with("<svg") && s.contains("polyline") && s.len() > 2000,
                "{name}"
            );
        }
        if std::env::var_os("SKYBUS_KEEP_PLOTS").is_none() {
            std::fs::remove_dir_all(&dir).ok();
        } else {
            eprintln!("plots kept in {}", dir.display());
        }
    }
}
