//! MEMS rate-gyro noise model: white (angle random walk) + flicker (1/f, "bias
//! instability") + constant bias, in rad/s.
//!
//! Why this shape: the fixed-compensation paper (`docs/papers.md`, paper 5) says MEMS gyro
//! noise "may be white, flicker, or mixed"; the real ADXR150 record it used is not
//! available, so services and `analyze` commands need a reproducible stand-in with both
//! components.
//!
//! * **White**: i.i.d. N(0, `white_sigma²`) per sample.
//! * **Flicker**: sum of [`FLICKER_POLES`] first-order Gauss–Markov processes with corner
//!   frequencies spaced two per decade, each of equal variance. A Lorentzian of correlation
//!   time τ has one-sided PSD `4s²τ/(1+(2πfτ)²)`; at its corner it is `2s²τ ∝ τ ∝ 1/f_c`,
//!   so equal-variance poles at log-spaced corners tile a 1/f slope (small ripple at
//!   two poles per decade). The band is fixed relative to the sample rate: corners from
//!   `f_s/2π` (τ = 1 sample) down to `f_s/(2π·10⁴)` (τ = 10⁴ samples), i.e. 1/f over about
//!   four decades. `flicker_sigma` is the **total standard deviation** of the flicker
//!   component (each pole carries `flicker_sigma²/FLICKER_POLES`) — a bounded, testable
//!   definition; a datasheet "bias instability" B maps to it only for a stated band.
//! * **Bias**: constant, added to every sample.
//!
//! Determinism: `ChaCha8Rng::seed_from_u64` is specified bit-for-bit across platforms, and
//! the pole coefficients `a = e^{−1/τ}` are computed with [`portable_exp_neg`] (only IEEE
//! `+ − × ÷`, which Rust never fuses), so they do not depend on the platform's libm. The
//! residual platform dependence is `rand_distr`'s ziggurat, which calls `exp`/`ln` only in
//! its rare wedge/tail branches; a 1-ulp libm difference there could in principle change a
//! sample. The golden-value test pins the first samples for this crate version.
//!
//! No allocation after construction: all state is inline (`[f64; FLICKER_POLES]`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::Deserialize;
use thiserror::Error;

/// Number of Gauss–Markov poles synthesising the flicker component (two per decade over
/// four decades, inclusive ends).
pub const FLICKER_POLES: usize = 9;

/// Correlation time of the fastest pole, in samples. Successive poles are ×√10 slower.
const FASTEST_TAU_SAMPLES: f64 = 1.0;

/// Configuration of [`GyroNoise`]. All rates in rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroNoiseParams {
    /// Standard deviation of the white component, per sample (rad/s).
    pub white_sigma: f64,
    /// Total standard deviation of the flicker component over its synthesised band (rad/s).
    pub flicker_sigma: f64,
    /// Constant bias (rad/s).
    #[serde(default)]
    pub bias: f64,
    /// Output rate of the gyro (Hz); fixes the flicker band, see the module docs.
    pub sample_rate_hz: f64,
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum GyroNoiseError {
    #[error("white_sigma must be finite and ≥ 0 rad/s, got {0}")]
    BadWhiteSigma(f64),
    #[error("flicker_sigma must be finite and ≥ 0 rad/s, got {0}")]
    BadFlickerSigma(f64),
    #[error("bias must be finite (rad/s), got {0}")]
    BadBias(f64),
    #[error("sample_rate_hz must be finite and > 0, got {0}")]
    BadSampleRate(f64),
}

impl GyroNoiseParams {
    pub fn validate(&self) -> Result<(), GyroNoiseError> {
        let ok_sigma = |s: f64| s.is_finite() && s >= 0.0;
        if !ok_sigma(self.white_sigma) {
            return Err(GyroNoiseError::BadWhiteSigma(self.white_sigma));
        }
        if !ok_sigma(self.flicker_sigma) {
            return Err(GyroNoiseError::BadFlickerSigma(self.flicker_sigma));
        }
        if !self.bias.is_finite() {
            return Err(GyroNoiseError::BadBias(self.bias));
        }
        if !(self.sample_rate_hz.is_finite() && self.sample_rate_hz > 0.0) {
            return Err(GyroNoiseError::BadSampleRate(self.sample_rate_hz));
        }
        Ok(())
    }
}

/// One sample split into its components (for analysis and tests); `total()` is what
/// [`GyroNoise::sample`] returns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseSample {
    pub white: f64,
    pub flicker: f64,
    pub bias: f64,
}

impl NoiseSample {
    pub fn total(&self) -> f64 {
        self.white + self.flicker + self.bias
    }
}

/// `e^{−x}` for `x ≥ 0` from IEEE-exact operations only, so it is bit-identical on every
/// platform (unlike `f64::exp`, which defers to the system libm). Range reduction by
/// halving, a 20-term Taylor series, then squaring back; relative error ~1e-15.
pub fn portable_exp_neg(x: f64) -> f64 {
    debug_assert!(x >= 0.0 && x.is_finite());
    let mut r = x;
    let mut halvings = 0u32;
    while r > 0.5 {
        r *= 0.5;
        halvings += 1;
    }
    let (mut term, mut sum) = (1.0f64, 1.0f64);
    for k in 1..=20 {
        term *= -r / k as f64;
        sum += term;
    }
    for _ in 0..halvings {
        sum *= sum;
    }
    sum
}

/// Seeded MEMS rate-gyro noise generator, see the module docs.
#[derive(Debug, Clone)]
pub struct GyroNoise {
    params: GyroNoiseParams,
    rng: ChaCha8Rng,
    /// Pole coefficients a_k = e^{−1/τ_k} and driving gains s·√(1−a_k²).
    a: [f64; FLICKER_POLES],
    drive: [f64; FLICKER_POLES],
    state: [f64; FLICKER_POLES],
}

impl GyroNoise {
    pub fn new(params: GyroNoiseParams, seed: u64) -> Result<Self, GyroNoiseError> {
        params.validate()?;
        let pole_sigma = params.flicker_sigma / (FLICKER_POLES as f64).sqrt();
        let mut a = [0.0; FLICKER_POLES];
        let mut drive = [0.0; FLICKER_POLES];
        // τ_k = FASTEST_TAU · 10^{k/2}: build 10^{k/2} by exact-ish repeated products of
        // √10 (sqrt is IEEE-correctly-rounded, so this is portable too).
        let step = 10f64.sqrt();
        let mut tau = FASTEST_TAU_SAMPLES;
        for k in 0..FLICKER_POLES {
            a[k] = portable_exp_neg(1.0 / tau);
            drive[k] = pole_sigma * (1.0 - a[k] * a[k]).sqrt();
            tau *= step;
        }
        let mut g = Self {
            params,
            rng: ChaCha8Rng::seed_from_u64(seed),
            a,
            drive,
            state: [0.0; FLICKER_POLES],
        };
        g.start_stationary(pole_sigma);
        Ok(g)
    }

    /// Draw the initial pole states from their stationary distribution N(0, s²), so the
    /// sequence has no start-up transient (the slowest pole would take ~10⁴ samples).
    fn start_stationary(&mut self, pole_sigma: f64) {
        for k in 0..FLICKER_POLES {
            self.state[k] = pole_sigma * self.normal();
        }
    }

    #[inline]
    fn normal(&mut self) -> f64 {
        StandardNormal.sample(&mut self.rng)
    }

    /// Restart the sequence from `seed` with the same parameters.
    pub fn reseed(&mut self, seed: u64) {
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        let pole_sigma = self.params.flicker_sigma / (FLICKER_POLES as f64).sqrt();
        self.start_stationary(pole_sigma);
    }

    pub fn params(&self) -> &GyroNoiseParams {
        &self.params
    }

    /// Next sample, by component. Exactly `1 + FLICKER_POLES` normal draws per sample
    /// whatever the parameters, so changing a σ never shifts the random stream.
    pub fn sample_parts(&mut self) -> NoiseSample {
        let white = self.params.white_sigma * self.normal();
        let mut flicker = 0.0;
        for k in 0..FLICKER_POLES {
            let w = self.normal();
            self.state[k] = self.a[k] * self.state[k] + self.drive[k] * w;
            flicker += self.state[k];
        }
        NoiseSample {
            white,
            flicker,
            bias: self.params.bias,
        }
    }

    /// Next noise sample (white + flicker + bias), rad/s.
    pub fn sample(&mut self) -> f64 {
        self.sample_parts().total()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn params(white: f64, flicker: f64) -> GyroNoiseParams {
        GyroNoiseParams {
            white_sigma: white,
            flicker_sigma: flicker,
            bias: 0.0,
            sample_rate_hz: 1000.0,
        }
    }

    fn std_dev(v: &[f64]) -> f64 {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
    }

    #[test]
    fn validation_and_serde() {
        assert!(GyroNoise::new(params(-1.0, 0.0), 1).is_err());
        assert!(GyroNoise::new(params(f64::NAN, 0.0), 1).is_err());
        assert!(GyroNoise::new(params(0.0, f64::INFINITY), 1).is_err());
        let mut p = params(0.01, 0.0);
        p.sample_rate_hz = 0.0;
        assert_eq!(
            GyroNoise::new(p, 1).unwrap_err(),
            GyroNoiseError::BadSampleRate(0.0)
        );
        p.sample_rate_hz = 1000.0;
        p.bias = f64::NAN;
        assert!(matches!(p.validate(), Err(GyroNoiseError::BadBias(_))));

        let ok: GyroNoiseParams = toml::from_str(
            "white_sigma = 0.008\nflicker_sigma = 0.001\nbias = 0.002\nsample_rate_hz = 1000.0",
        )
        .unwrap();
        assert_eq!(ok.bias, 0.002);
        let bad = toml::from_str::<GyroNoiseParams>(
            "white_sigma = 0.008\nflicker_sigma = 0.001\nsample_rate_hz = 1000.0\nbais = 1.0",
        );
        assert!(bad.is_err(), "unknown field must be rejected");
    }

    #[test]
    fn portable_exp_matches_libm() {
        for x in [0.0, 1e-6, 0.1, 0.5, 1.0, 1.0 / 3.162, 3.0, 20.0] {
            let (p, l) = (portable_exp_neg(x), (-x).exp());
            assert!(((p - l) / l).abs() < 1e-14, "x={x}: {p} vs {l}");
        }
    }

    #[test]
    fn same_seed_same_sequence_different_seed_differs() {
        let p = GyroNoiseParams {
            bias: 0.003,
            ..params(0.008, 0.002)
        };
        let mut a = GyroNoise::new(p, 42).unwrap();
        let mut b = GyroNoise::new(p, 42).unwrap();
        let mut c = GyroNoise::new(p, 43).unwrap();
        let sa: Vec<f64> = (0..10_000).map(|_| a.sample()).collect();
        let sb: Vec<f64> = (0..10_000).map(|_| b.sample()).collect();
        let sc: Vec<f64> = (0..10_000).map(|_| c.sample()).collect();
        assert_eq!(
            sa.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            sb.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert!(sa.iter().zip(&sc).filter(|(x, y)| x != y).count() > 9_990);
        a.reseed(42);
        assert_eq!(a.sample().to_bits(), sa[0].to_bits());
    }

    /// Pins the stream for this generator + rand_chacha 0.3 + rand_distr 0.4: if it fails
    /// on another machine or after a dependency bump, recorded runs are no longer replayable.
    #[test]
    fn golden_values() {
        let p = GyroNoiseParams {
            bias: 0.001,
            ..params(0.01, 0.002)
        };
        let mut g = GyroNoise::new(p, 7).unwrap();
        let got: Vec<u64> = (0..3).map(|_| g.sample().to_bits()).collect();
        eprintln!(
            "golden: {got:#x?} = {:?}",
            got.iter().map(|b| f64::from_bits(*b)).collect::<Vec<_>>()
        );
        assert_eq!(got, GOLDEN);
    }
    const GOLDEN: [u64; 3] = [0x3f8f4bfdb7d42eee, 0xbf80235b81307c5a, 0x3f928961eb0a660a];

    #[test]
    fn white_sigma_and_bias() {
        let p = GyroNoiseParams {
            bias: 0.05,
            ..params(0.008, 0.0)
        };
        let mut g = GyroNoise::new(p, 1).unwrap();
        let parts: Vec<NoiseSample> = (0..100_000).map(|_| g.sample_parts()).collect();
        let w: Vec<f64> = parts.iter().map(|s| s.white).collect();
        let s = std_dev(&w);
        eprintln!("white σ over 1e5: {s:.6} (configured 0.008)");
        assert!((s / 0.008 - 1.0).abs() < 0.02);
        assert!(parts.iter().all(|s| s.flicker == 0.0 && s.bias == 0.05));
        let mean_total = parts.iter().map(|s| s.total()).sum::<f64>() / parts.len() as f64;
        assert!((mean_total - 0.05).abs() < 1e-4);
    }

    #[test]
    fn flicker_total_sigma() {
        let mut g = GyroNoise::new(params(0.0, 0.002), 3).unwrap();
        // The slowest pole has τ = 10⁴ samples: average over many independent starts.
        let mut var = 0.0;
        let runs = 40;
        for r in 0..runs {
            g.reseed(1000 + r);
            let v: Vec<f64> = (0..5_000).map(|_| g.sample()).collect();
            var += v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64; // mean is 0 by construction
        }
        let s = (var / runs as f64).sqrt();
        eprintln!("flicker σ (ensemble): {s:.6} (configured 0.002)");
        assert!((s / 0.002 - 1.0).abs() < 0.1);
    }

    /// Welch-averaged periodogram (Hann, 4096-sample segments, 50 % overlap) of the flicker
    /// component, evaluated by direct DFT in three bands a decade apart; the slope of
    /// log S vs log f must be ≈ −1 (white would give 0).
    #[test]
    fn flicker_psd_falls_as_one_over_f() {
        let fs = 1000.0;
        let seg = 4096usize;
        let mut g = GyroNoise::new(params(0.0, 0.002), 11).unwrap();
        let x: Vec<f64> = (0..seg * 24).map(|_| g.sample()).collect();
        let hann: Vec<f64> = (0..seg)
            .map(|i| 0.5 - 0.5 * (2.0 * PI * i as f64 / seg as f64).cos())
            .collect();
        let band_psd = |k0: usize, k1: usize| -> f64 {
            let mut acc = 0.0;
            let mut count = 0;
            let mut start = 0;
            while start + seg <= x.len() {
                let s = &x[start..start + seg];
                let m = s.iter().sum::<f64>() / seg as f64;
                for k in k0..k1 {
                    let (mut re, mut im) = (0.0, 0.0);
                    let w = 2.0 * PI * k as f64 / seg as f64;
                    for (i, v) in s.iter().enumerate() {
                        let y = (v - m) * hann[i];
                        re += y * (w * i as f64).cos();
                        im -= y * (w * i as f64).sin();
                    }
                    acc += re * re + im * im;
                    count += 1;
                }
                start += seg / 2;
            }
            acc / count as f64
        };
        // Bins k ↔ f = k·fs/seg ≈ 0.244·k Hz: bands around 1.2, 12 and 120 Hz.
        let bands = [(4usize, 6usize), (45, 55), (490, 510)];
        let f: Vec<f64> = bands
            .iter()
            .map(|&(a, b)| (a + b) as f64 / 2.0 * fs / seg as f64)
            .collect();
        let s: Vec<f64> = bands.iter().map(|&(a, b)| band_psd(a, b)).collect();
        let slope1 = (s[1] / s[0]).log10() / (f[1] / f[0]).log10();
        let slope2 = (s[2] / s[1]).log10() / (f[2] / f[1]).log10();
        eprintln!("flicker PSD slopes: {slope1:.3} (1.2→12 Hz), {slope2:.3} (12→120 Hz)");
        assert!((-1.3..=-0.7).contains(&slope1), "{slope1}");
        assert!((-1.3..=-0.7).contains(&slope2), "{slope2}");
    }

    /// Allan deviation of the flicker part is roughly flat (bias-instability floor) across
    /// τ = 10…1000 samples, while white noise falls as τ^{-1/2}.
    #[test]
    fn allan_deviation_flattens_for_flicker() {
        fn adev(x: &[f64], m: usize) -> f64 {
            let means: Vec<f64> = x
                .chunks_exact(m)
                .map(|c| c.iter().sum::<f64>() / m as f64)
                .collect();
            let d: f64 = means.windows(2).map(|w| (w[1] - w[0]).powi(2)).sum();
            (d / (2.0 * (means.len() - 1) as f64)).sqrt()
        }
        let mut g = GyroNoise::new(params(0.0, 0.002), 5).unwrap();
        let x: Vec<f64> = (0..400_000).map(|_| g.sample()).collect();
        let mut w = GyroNoise::new(params(0.002, 0.0), 5).unwrap();
        let xw: Vec<f64> = (0..400_000).map(|_| w.sample()).collect();
        let (f10, f100, f1000) = (adev(&x, 10), adev(&x, 100), adev(&x, 1000));
        let (w10, w1000) = (adev(&xw, 10), adev(&xw, 1000));
        eprintln!("ADEV flicker τ=10,100,1000: {f10:.3e} {f100:.3e} {f1000:.3e}; white τ=10,1000: {w10:.3e} {w1000:.3e}");
        assert!(
            (0.6..1.6).contains(&(f1000 / f10)),
            "flicker ADEV should be ~flat"
        );
        assert!(
            (0.06..0.14).contains(&(w1000 / w10)),
            "white ADEV falls as τ^-1/2 (0.1)"
        );
    }
}
