//! Rate-gyro output filters from Galkin, Vorobyov & Kondratyev, "Study of micromechanical
//! sensors output signal filtering by its transient value fixed compensation" (`docs/papers.md`,
//! paper 5; patent RU 2654941).
//!
//! Two filters live here, both pure, deterministic, allocation-free per step and O(1) per
//! step (worst case, not amortised):
//!
//! * [`FixedCompensationFilter`] — the paper's method (Fig. 1): a moving mean over the last
//!   `N` samples is the "technological" reference; every sample is pulled towards it by a
//!   fixed amount `Δσ` when it lies farther than `Δσ` from it, otherwise passed unchanged
//!   (the three-way rule, [`three_way_rule`]).
//! * [`FirstOrderFilter`] — the classical "two-link" (first-order lag) digital filter the
//!   paper compares against, `ω̃(n) = β/(β+1)·ω̃(n−1) + 1/(β+1)·ω(n)`, `β = T·f_s`.
//!
//! Departures from the printed text (see `docs/mems-filter.md` for the derivations):
//!
//! 1. **Second comparison sign.** The paragraph under Fig. 1 prints the second test as
//!    "ω(n)+Δσ *greater* than the mean". Read literally the rule would push samples *away*
//!    from the mean and raise the noise; the paper's own later sentence (before Table 1)
//!    writes it as `ω(n)+Δσ(N) < ω_ср(n)`, and only that reading "compresses the tube of
//!    instantaneous values" as the paper says. We implement `<`.
//! 2. **Two-link filter recursion.** The printed formula has `ω(n−1)` (the *input*) on the
//!    right-hand side, which is a 2-tap FIR whose "time constant" `T` would not be a time
//!    constant. We read it as `ω̃(n−1)` (the tilde lost in typesetting): the backward-Euler
//!    discretisation of `1/(Tp+1)`, which is what a "filter with time constant T" means.
//! 3. **Warm-up.** The paper applies the rule "on the steps after N". Before the window is
//!    full we pass the input through unchanged (and, in self-calibrating mode, collect the
//!    first `N` samples to compute `σ(N)` exactly as Fig. 1 does).
//! 4. **Moving-mean window.** The paper does not say whether `ω_ср(n)` includes the current
//!    sample. We include it (samples `n−N+1 ..= n`): causal, and the natural reading of
//!    "moving mean of the input at step n".

use thiserror::Error;

/// Largest window the default [`FixedCompensationFilter`] accepts. 1024 samples is ~1 s at
/// 1 kHz; the paper's own choice is N = 65.
pub const DEFAULT_MAX_WINDOW: usize = 1024;

/// A causal, single-input single-output filter over a rate signal.
pub trait RateFilter: Memory {
    /// Feed one input sample, get the filtered output for the same instant.
    fn step(&mut self, x: f64) -> f64;
    /// Return to the freshly constructed state (history forgotten).
    fn reset(&mut self);
}

use super::memory::{Memory, MemoryError, Source};

/// Construction errors for the filters in this module.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum FilterError {
    #[error("moving-mean window must be at least 1 sample, got 0")]
    ZeroWindow,
    #[error("moving-mean window {window} exceeds the filter's fixed capacity {capacity}")]
    WindowTooLarge { window: usize, capacity: usize },
    #[error("compensation Δσ must be finite and ≥ 0 (rate units), got {0}")]
    BadCompensation(f64),
    #[error("relative compensation k (Δσ = k·σ) must be finite and ≥ 0, got {0}")]
    BadRelativeCompensation(f64),
    #[error("input noise σ must be finite and ≥ 0, got {0}")]
    BadSigma(f64),
    #[error("time constant T must be finite and ≥ 0 s, got {0}")]
    BadTimeConstant(f64),
    #[error("sample rate must be finite and > 0 Hz, got {0}")]
    BadSampleRate(f64),
    #[error("smoothing factor alpha must be in (0, 1], got {0}")]
    BadAlpha(f64),
}

/// The three-way rule of Fig. 1, as a pure function (departure 1 in the module docs).
///
/// * `x − Δσ > mean` → `x − Δσ` (sample far above the mean: pull it down);
/// * else `x + Δσ < mean` → `x + Δσ` (far below: pull it up);
/// * else → `x` (inside the tube `|x − mean| ≤ Δσ`: leave it).
#[inline]
pub fn three_way_rule(x: f64, mean: f64, delta_sigma: f64) -> f64 {
    if x - delta_sigma > mean {
        x - delta_sigma
    } else if x + delta_sigma < mean {
        x + delta_sigma
    } else {
        x
    }
}

/// Where Δσ comes from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Compensation {
    /// Fixed absolute Δσ in rate units.
    Absolute(f64),
    /// Fig. 1 verbatim: Δσ = k·σ(N), σ(N) the population standard deviation of the first N
    /// input samples. `current` is 0 until calibration completes.
    SelfCalibrating { k: f64, current: f64 },
}

/// Fixed-capacity moving sum over the last `window` samples, O(1) worst case per push.
///
/// Drift control: a plain running sum (`+new −oldest`) accumulates rounding error without
/// bound over hours of 1 kHz data. Alongside it we keep `fresh`, the plain sum of the
/// samples pushed since the last rebuild; after exactly `window` pushes `fresh` *is* the
/// sum of the current window computed without any subtraction, and replaces `sum`. So the
/// rounding error never stems from more than ~2·window additions — and every step still
/// costs O(1) (no periodic O(N) recomputation that would blow a worst-case deadline).
#[derive(Debug, Clone)]
struct MovingSum<const CAP: usize> {
    buf: [f64; CAP],
    window: usize,
    head: usize,
    len: usize,
    sum: f64,
    fresh: f64,
    since_rebuild: usize,
}

impl<const CAP: usize> MovingSum<CAP> {
    fn new(window: usize) -> Self {
        Self {
            buf: [0.0; CAP],
            window,
            head: 0,
            len: 0,
            sum: 0.0,
            fresh: 0.0,
            since_rebuild: 0,
        }
    }

    fn clear(&mut self) {
        *self = Self::new(self.window);
    }

    fn push(&mut self, x: f64) {
        if self.len == self.window {
            self.sum -= self.buf[self.head];
        } else {
            self.len += 1;
        }
        self.buf[self.head] = x;
        self.head = if self.head + 1 == self.window {
            0
        } else {
            self.head + 1
        };
        self.sum += x;
        self.fresh += x;
        self.since_rebuild += 1;
        if self.since_rebuild == self.window {
            // `fresh` now holds exactly the last `window` samples (len == window here,
            // since the first rebuild can only happen once the window has filled).
            self.sum = self.fresh;
            self.fresh = 0.0;
            self.since_rebuild = 0;
        }
    }

    fn is_full(&self) -> bool {
        self.len == self.window
    }

    fn mean(&self) -> f64 {
        self.sum / self.len as f64
    }

    /// Population standard deviation of the buffered samples (O(N); used once, at
    /// calibration, never in steady state).
    fn population_std(&self) -> f64 {
        let n = self.len as f64;
        let m = self.buf[..self.len].iter().sum::<f64>() / n;
        (self.buf[..self.len]
            .iter()
            .map(|v| (v - m) * (v - m))
            .sum::<f64>()
            / n)
            .sqrt()
    }
}

/// The fixed-compensation filter of Fig. 1.
///
/// `CAP` is the fixed ring-buffer capacity (largest usable window); the buffer lives inline,
/// so after construction nothing is ever allocated. Use [`FixedCompensationFilter::new`] for
/// the default capacity [`DEFAULT_MAX_WINDOW`], or
/// `FixedCompensationFilter::<CAP>::with_capacity` for another.
#[derive(Debug, Clone)]
pub struct FixedCompensationFilter<const CAP: usize = DEFAULT_MAX_WINDOW> {
    moving: MovingSum<CAP>,
    compensation: Compensation,
}

impl FixedCompensationFilter<DEFAULT_MAX_WINDOW> {
    /// Window `N` samples, absolute compensation `Δσ` in the signal's rate units.
    pub fn new(window: usize, compensation: f64) -> Result<Self, FilterError> {
        Self::with_capacity(window, compensation)
    }

    /// `Δσ = k·σ` with `σ` the known input-noise standard deviation (the paper's
    /// "Δσ = 1σ = 0.46 °/s" is `k = 1, sigma = 0.46`).
    pub fn with_relative(window: usize, k: f64, sigma: f64) -> Result<Self, FilterError> {
        Self::with_relative_capacity(window, k, sigma)
    }

    /// Fig. 1 verbatim: the first `N` samples are passed through and used to compute
    /// `σ(N)`; from then on `Δσ = k·σ(N)` is frozen (the "fixed" in fixed compensation).
    /// Only meaningful when the sensor is at rest (or steady) during those `N` samples.
    pub fn self_calibrating(window: usize, k: f64) -> Result<Self, FilterError> {
        Self::self_calibrating_capacity(window, k)
    }
}

impl<const CAP: usize> FixedCompensationFilter<CAP> {
    fn check_window(window: usize) -> Result<(), FilterError> {
        match window {
            0 => Err(FilterError::ZeroWindow),
            w if w > CAP => Err(FilterError::WindowTooLarge {
                window: w,
                capacity: CAP,
            }),
            _ => Ok(()),
        }
    }

    /// As [`FixedCompensationFilter::new`], with capacity `CAP`.
    pub fn with_capacity(window: usize, compensation: f64) -> Result<Self, FilterError> {
        Self::check_window(window)?;
        if !compensation.is_finite() || compensation < 0.0 {
            return Err(FilterError::BadCompensation(compensation));
        }
        Ok(Self {
            moving: MovingSum::new(window),
            compensation: Compensation::Absolute(compensation),
        })
    }

    /// As [`FixedCompensationFilter::with_relative`], with capacity `CAP`.
    pub fn with_relative_capacity(window: usize, k: f64, sigma: f64) -> Result<Self, FilterError> {
        if !k.is_finite() || k < 0.0 {
            return Err(FilterError::BadRelativeCompensation(k));
        }
        if !sigma.is_finite() || sigma < 0.0 {
            return Err(FilterError::BadSigma(sigma));
        }
        Self::with_capacity(window, k * sigma)
    }

    /// As [`FixedCompensationFilter::self_calibrating`], with capacity `CAP`.
    pub fn self_calibrating_capacity(window: usize, k: f64) -> Result<Self, FilterError> {
        Self::check_window(window)?;
        if !k.is_finite() || k < 0.0 {
            return Err(FilterError::BadRelativeCompensation(k));
        }
        Ok(Self {
            moving: MovingSum::new(window),
            compensation: Compensation::SelfCalibrating { k, current: 0.0 },
        })
    }

    /// Window length `N`.
    pub fn window(&self) -> usize {
        self.moving.window
    }

    /// The Δσ in force (0 while a self-calibrating filter is still collecting σ(N)).
    pub fn compensation(&self) -> f64 {
        match self.compensation {
            Compensation::Absolute(d) => d,
            Compensation::SelfCalibrating { current, .. } => current,
        }
    }

    /// The current moving mean `ω_ср(n)` (the "technological" mean; `None` before any
    /// sample). Exposed because the paper's phase-lag argument is about it.
    pub fn moving_mean(&self) -> Option<f64> {
        (self.moving.len > 0).then(|| self.moving.mean())
    }

    /// True once `N` samples have been seen and the three-way rule is being applied.
    pub fn is_warm(&self) -> bool {
        self.moving.is_full()
    }
}

/// The window's samples in buffer order and the sums' bookkeeping (and a self-calibrated Δσ):
/// loaded into a filter of the same window, it goes on bit for bit.
impl<const CAP: usize> Memory for FixedCompensationFilter<CAP> {
    fn save(&self, out: &mut dyn FnMut(f64)) {
        let m = &self.moving;
        for v in [m.window, m.len, m.head, m.since_rebuild] {
            out(v as f64);
        }
        out(m.sum);
        out(m.fresh);
        for &v in &m.buf[..m.window] {
            out(v);
        }
        if let Compensation::SelfCalibrating { current, .. } = self.compensation {
            out(current);
        }
    }

    fn load(&mut self, next: &mut dyn FnMut() -> Option<f64>) -> Result<(), MemoryError> {
        let mut s = Source::new(next);
        let window = self.moving.window;
        if s.index("window", CAP)? != window {
            return Err(MemoryError::Invalid {
                what: "window",
                value: window as f64,
                expected: "this filter's window",
            });
        }
        let mut m = MovingSum::<CAP>::new(window);
        m.len = s.index("len", window)?;
        m.head = s.index("head", window.saturating_sub(1))?;
        m.since_rebuild = s.index("since_rebuild", window.saturating_sub(1))?;
        m.sum = s.finite("sum")?;
        m.fresh = s.finite("fresh")?;
        for v in &mut m.buf[..window] {
            *v = s.finite("sample")?;
        }
        let mut compensation = self.compensation;
        if let Compensation::SelfCalibrating {
            ref mut current, ..
        } = compensation
        {
            *current = s.finite("compensation")?;
        }
        self.moving = m;
        self.compensation = compensation;
        Ok(())
    }
}

impl<const CAP: usize> RateFilter for FixedCompensationFilter<CAP> {
    fn step(&mut self, x: f64) -> f64 {
        let was_warm = self.moving.is_full();
        self.moving.push(x);
        if !was_warm {
            if self.moving.is_full() {
                if let Compensation::SelfCalibrating { k, ref mut current } = self.compensation {
                    // Fig. 1: Δσ = σ(N)·Δ from the first N samples.
                    *current = k * self.moving.population_std();
                }
            }
            // Departure 3: the rule applies only "on the steps after N".
            return x;
        }
        three_way_rule(x, self.moving.mean(), self.compensation())
    }

    fn reset(&mut self) {
        self.moving.clear();
        if let Compensation::SelfCalibrating {
            ref mut current, ..
        } = self.compensation
        {
            *current = 0.0;
        }
    }
}

/// The classical "two-link" first-order lag filter (departure 2 in the module docs):
///
/// `ω̃(n) = β/(β+1)·ω̃(n−1) + 1/(β+1)·ω(n)`, `β = T·f_s`,
///
/// i.e. `ω̃(n) = ω̃(n−1) + α·(ω(n) − ω̃(n−1))` with `α = 1/(β+1)`. Its transfer function is
/// `H(z) = α / (1 − (1−α) z⁻¹)`, see [`FirstOrderFilter::frequency_response`]. The first
/// sample initialises the state (no start-up transient from an arbitrary zero).
#[derive(Debug, Clone)]
pub struct FirstOrderFilter {
    alpha: f64,
    state: Option<f64>,
}

impl FirstOrderFilter {
    /// From the time constant `T` (s) and the output rate `f_s` (Hz): `β = T·f_s`.
    pub fn from_time_constant(
        time_constant_s: f64,
        sample_rate_hz: f64,
    ) -> Result<Self, FilterError> {
        if !time_constant_s.is_finite() || time_constant_s < 0.0 {
            return Err(FilterError::BadTimeConstant(time_constant_s));
        }
        if !sample_rate_hz.is_finite() || sample_rate_hz <= 0.0 {
            return Err(FilterError::BadSampleRate(sample_rate_hz));
        }
        let beta = time_constant_s * sample_rate_hz;
        Self::from_alpha(1.0 / (beta + 1.0))
    }

    /// From the smoothing factor `α = 1/(β+1)` directly (`α = 1` is a pass-through).
    pub fn from_alpha(alpha: f64) -> Result<Self, FilterError> {
        if !(alpha > 0.0 && alpha <= 1.0) {
            return Err(FilterError::BadAlpha(alpha));
        }
        Ok(Self { alpha, state: None })
    }

    pub fn alpha(&self) -> f64 {
        self.alpha
    }

    /// `β = T·f_s = 1/α − 1`.
    pub fn beta(&self) -> f64 {
        1.0 / self.alpha - 1.0
    }

    /// Analytic steady-state response at `freq_hz` for sample rate `sample_rate_hz`:
    /// `(|H|, phase lag in rad ≥ 0)` of `H(e^{jθ}) = α / (1 − (1−α)e^{−jθ})`, `θ = 2πf/f_s`.
    pub fn frequency_response(&self, freq_hz: f64, sample_rate_hz: f64) -> (f64, f64) {
        let theta = 2.0 * std::f64::consts::PI * freq_hz / sample_rate_hz;
        let b = 1.0 - self.alpha;
        // Denominator 1 − b·cosθ + j·b·sinθ.
        let re = 1.0 - b * theta.cos();
        let im = b * theta.sin();
        (self.alpha / re.hypot(im), im.atan2(re))
    }
}

/// The lag's state (none before the first sample).
impl Memory for FirstOrderFilter {
    fn save(&self, out: &mut dyn FnMut(f64)) {
        super::memory::save_option(out, self.state);
    }

    fn load(&mut self, next: &mut dyn FnMut() -> Option<f64>) -> Result<(), MemoryError> {
        self.state = Source::new(next).option("state")?;
        Ok(())
    }
}

impl RateFilter for FirstOrderFilter {
    fn step(&mut self, x: f64) -> f64 {
        let y = match self.state {
            None => x,
            Some(prev) => prev + self.alpha * (x - prev),
        };
        self.state = Some(y);
        y
    }

    fn reset(&mut self) {
        self.state = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};
    use std::f64::consts::PI;

    fn white(n: usize, sigma: f64, seed: u64) -> Vec<f64> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let d = Normal::new(0.0, sigma).unwrap();
        (0..n).map(|_| d.sample(&mut rng)).collect()
    }

    fn std_dev(v: &[f64]) -> f64 {
        let m = v.iter().sum::<f64>() / v.len() as f64;
        (v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64).sqrt()
    }

    /// σ_out/σ_in of the fixed-compensation filter on white noise, warm-up excluded.
    fn suppression(noise: &[f64], window: usize, delta: f64) -> f64 {
        let mut f = FixedCompensationFilter::new(window, delta).unwrap();
        let out: Vec<f64> = noise.iter().map(|&x| f.step(x)).collect();
        std_dev(&out[window..]) / std_dev(&noise[window..])
    }

    #[test]
    fn constructor_rejects_bad_arguments() {
        assert_eq!(
            FixedCompensationFilter::new(0, 0.1).unwrap_err(),
            FilterError::ZeroWindow
        );
        assert_eq!(
            FixedCompensationFilter::new(1025, 0.1).unwrap_err(),
            FilterError::WindowTooLarge {
                window: 1025,
                capacity: 1024
            }
        );
        assert!(FixedCompensationFilter::<8>::with_capacity(9, 0.1).is_err());
        assert!(FixedCompensationFilter::<8>::with_capacity(8, 0.1).is_ok());
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            assert!(matches!(
                FixedCompensationFilter::new(65, bad),
                Err(FilterError::BadCompensation(_))
            ));
            assert!(FixedCompensationFilter::with_relative(65, bad, 0.46).is_err());
            assert!(FixedCompensationFilter::with_relative(65, 1.0, bad).is_err());
            assert!(FixedCompensationFilter::self_calibrating(65, bad).is_err());
        }
        assert!(FirstOrderFilter::from_time_constant(-1.0, 100.0).is_err());
        assert!(FirstOrderFilter::from_time_constant(0.01, 0.0).is_err());
        assert!(FirstOrderFilter::from_alpha(0.0).is_err());
        assert!(FirstOrderFilter::from_alpha(1.5).is_err());
        let msg = FixedCompensationFilter::new(2000, 0.1)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("2000") && msg.contains("1024"), "{msg}");
    }

    #[test]
    fn three_way_rule_cases() {
        assert_eq!(three_way_rule(2.0, 0.0, 0.5), 1.5);
        assert_eq!(three_way_rule(-2.0, 0.0, 0.5), -1.5);
        assert_eq!(three_way_rule(0.3, 0.0, 0.5), 0.3);
        assert_eq!(three_way_rule(0.5, 0.0, 0.5), 0.5); // on the tube edge: unchanged
        assert_eq!(three_way_rule(-0.5, 0.0, 0.5), -0.5);
        assert_eq!(three_way_rule(11.0, 10.0, 0.25), 10.75);
    }

    /// Hand-made sequence, N = 3, Δσ = 0.5; the moving mean includes the current sample.
    #[test]
    fn hand_made_sequence_follows_the_rule() {
        let mut f = FixedCompensationFilter::<4>::with_capacity(3, 0.5).unwrap();
        let input = [1.0, 2.0, 3.0, 6.0, 0.0, 3.0, 3.0, -3.0];
        // Samples 1..=3 pass through (warm-up; sample 3 fills the window — departure 3).
        // Then, with the mean over the last 3 samples including the current one:
        //   n=4:  6 vs mean [2,3,6]=11/3:  6−0.5 = 5.5 > 3.67   → 5.5
        //   n=5:  0 vs mean [3,6,0]=3:     0+0.5 = 0.5 < 3      → 0.5
        //   n=6:  3 vs mean [6,0,3]=3:     inside the tube      → 3
        //   n=7:  3 vs mean [0,3,3]=2:     3−0.5 = 2.5 > 2      → 2.5
        //   n=8: −3 vs mean [3,3,−3]=1:   −3+0.5 = −2.5 < 1     → −2.5
        let expected = [1.0, 2.0, 3.0, 5.5, 0.5, 3.0, 2.5, -2.5];
        let got: Vec<f64> = input.iter().map(|&x| f.step(x)).collect();
        assert_eq!(got, expected);
        // Generic cross-check against the pure rule with a brute-force mean.
        let seq = white(500, 1.0, 7);
        let mut g = FixedCompensationFilter::<16>::with_capacity(5, 0.3).unwrap();
        for (n, &x) in seq.iter().enumerate() {
            let y = g.step(x);
            if n >= 5 {
                let mean = seq[n - 4..=n].iter().sum::<f64>() / 5.0;
                assert!((y - three_way_rule(x, mean, 0.3)).abs() < 1e-12, "n={n}");
            } else {
                assert_eq!(y, x);
            }
        }
        // Reset forgets history: replays identically.
        g.reset();
        let a: Vec<f64> = seq.iter().map(|&x| g.step(x)).collect();
        g.reset();
        let b: Vec<f64> = seq.iter().map(|&x| g.step(x)).collect();
        assert_eq!(a, b);
    }

    /// The moving sum does not drift over 10⁶ samples of a large offset + noise.
    #[test]
    fn moving_sum_does_not_drift() {
        let mut m = MovingSum::<128>::new(65);
        let noise = white(1_000_000, 1.0, 3);
        for (i, &x) in noise.iter().enumerate() {
            m.push(1.0e4 + x);
            if i % 99_991 == 0 || i == noise.len() - 1 {
                let lo = (i + 1).saturating_sub(65);
                let exact: f64 = noise[lo..=i].iter().map(|v| 1.0e4 + v).sum();
                assert!((m.sum - exact).abs() < 1e-8, "i={i}: {} vs {exact}", m.sum);
            }
        }
    }

    #[test]
    fn self_calibration_uses_sigma_of_first_window() {
        let noise = white(10_000, 0.46, 11);
        let mut f = FixedCompensationFilter::self_calibrating(65, 1.0).unwrap();
        for &x in &noise[..64] {
            assert_eq!(f.step(x), x);
        }
        assert_eq!(f.compensation(), 0.0);
        f.step(noise[64]);
        let expect = std_dev(&noise[..65]);
        assert!((f.compensation() - expect).abs() < 1e-12);
        // And it is then frozen.
        for &x in &noise[65..] {
            f.step(x);
        }
        assert!((f.compensation() - expect).abs() < 1e-12);
        f.reset();
        assert_eq!(f.compensation(), 0.0);
    }

    /// Ideal (known-mean) σ_out/σ_in of the rule on N(0,1) noise for Δσ = d·σ:
    /// V(d) = 2·[Φ(d) − ½ − 2dφ(d) + (1+d²)(1−Φ(d))]  (derived in docs/mems-filter.md).
    fn ideal_ratio(d: f64) -> f64 {
        // Φ by Simpson on φ over [0, d] — good to 1e-10 here.
        let phi = |x: f64| (-0.5 * x * x).exp() / (2.0 * PI).sqrt();
        let n = 2000;
        let h = d / n as f64;
        let mut s = phi(0.0) + phi(d);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * phi(i as f64 * h);
        }
        let big_phi = 0.5 + s * h / 3.0;
        (2.0 * (big_phi - 0.5 - 2.0 * d * phi(d) + (1.0 + d * d) * (1.0 - big_phi))).sqrt()
    }

    /// The paper's headline: Δσ = 1σ = 0.46 °/s, N = 65 → noise −35 % on a real ADXR150
    /// record. On pure white noise we get ≈ 0.60 (−40 %); we assert against the analytic
    /// white-noise value, not against the paper's figure (its record also had flicker noise).
    #[test]
    fn suppression_at_paper_operating_point() {
        let sigma = 0.46;
        let noise = white(200_000, sigma, 2024);
        let r = suppression(&noise, 65, 1.0 * sigma);
        let ideal = ideal_ratio(1.0);
        eprintln!(
            "N=65, Δσ=1σ=0.46: σ_out/σ_in = {r:.4} (ideal known-mean {ideal:.4}; paper 0.65)"
        );
        assert!((ideal - 0.5912).abs() < 1e-3, "ideal {ideal}");
        assert!((r - ideal).abs() < 0.02, "measured {r}, ideal {ideal}");
        // The filter must not bias a constant rate.
        let mut f = FixedCompensationFilter::new(65, sigma).unwrap();
        let out: Vec<f64> = noise.iter().map(|&x| f.step(x + 3.0)).collect();
        let mean_out = out[65..].iter().sum::<f64>() / (out.len() - 65) as f64;
        assert!((mean_out - 3.0).abs() < 0.01, "mean {mean_out}");
    }

    /// Fig. 3: σ_out/σ_in versus Δσ falls, reaches an optimum, then rises, for several N.
    #[test]
    fn suppression_has_interior_optimum_over_delta() {
        let sigma = 0.46;
        let noise = white(60_000, sigma, 99);
        let ks: Vec<f64> = (0..=14).map(|i| i as f64 * 0.2).collect(); // 0 … 2.8 σ
        for n in [17usize, 65, 257] {
            let curve: Vec<f64> = ks
                .iter()
                .map(|&k| suppression(&noise, n, k * sigma))
                .collect();
            let (imin, &rmin) = curve
                .iter()
                .enumerate()
                .min_by(|a, b| a.1.total_cmp(b.1))
                .unwrap();
            eprintln!(
                "N={n}: optimum k={:.1} ratio={rmin:.4}; curve {:?}",
                ks[imin],
                curve
                    .iter()
                    .map(|r| (r * 1000.0).round() / 1000.0)
                    .collect::<Vec<_>>()
            );
            assert!(
                (curve[0] - 1.0).abs() < 1e-12,
                "Δσ = 0 must be the identity"
            );
            assert!(imin > 0 && imin < ks.len() - 1, "optimum must be interior");
            assert!(rmin < 0.65 && curve[ks.len() - 1] > rmin + 0.1);
            assert!(
                (0.6..=1.2).contains(&ks[imin]),
                "white-noise optimum near 0.88σ"
            );
        }
    }

    /// Lag, in radians, of the output's last upward zero crossing behind the input's upward
    /// zero crossing, averaged over the periods after warm-up. Input Ω·sin(2πft).
    fn zero_crossing_lag(omega: f64, freq: f64, fs: f64, window: usize, delta: f64) -> f64 {
        let mut f = FixedCompensationFilter::new(window, delta).unwrap();
        let samples_per_period = fs / freq;
        let n = (samples_per_period * 12.0) as usize + window;
        let ys: Vec<f64> = (0..n)
            .map(|i| f.step(omega * (2.0 * PI * freq * i as f64 / fs).sin()))
            .collect();
        let mut lags = Vec::new();
        let first_period = (window as f64 / samples_per_period).ceil() as usize + 1;
        for p in first_period..11 {
            let t0 = p as f64 * samples_per_period; // input upward zero crossing (samples)
            let end = (t0 + samples_per_period / 4.0) as usize; // up to the input peak
            let mut last = None;
            for i in (t0.floor() as usize).max(1)..end {
                if ys[i - 1] <= 0.0 && ys[i] > 0.0 {
                    last = Some(i as f64 - 1.0 + ys[i - 1] / (ys[i - 1] - ys[i]));
                }
            }
            lags.push((last.expect("no crossing") - t0) / samples_per_period * 2.0 * PI);
        }
        lags.iter().sum::<f64>() / lags.len() as f64
    }

    /// φ = arcsin(Δσ/Ω), Ω the amplitude of the rate sine, independent of frequency — in
    /// the regime where the compensated branch is active at the output's zero crossing,
    /// i.e. the lagging moving mean is below zero there: A·sin(φ − ψ) < 0 with
    /// ψ = (N−1)πf/f_s the mean's lag and A = sin(Nπf/f_s)/(N·sin(πf/f_s)) its gain
    /// (derivation in docs/mems-filter.md). Outside it (low frequency, mean tracks the
    /// signal) the output crosses with the input: lag 0.
    #[test]
    fn phase_lag_follows_arcsin() {
        let fs = 1000.0;
        let n = 65usize;
        let mut covered = (0, 0);
        for (omega, delta) in [
            (6.0, 0.46),
            (6.0, 1.5),
            (2.0, 0.46),
            (120.0, 0.46),
            (240.0, 0.92),
        ] {
            let theory = f64::asin(delta / omega);
            for freq in [0.5, 1.0, 2.0, 5.0, 10.0] {
                let x = PI * freq / fs;
                let psi = (n as f64 - 1.0) * x;
                let gain = (n as f64 * x).sin() / (n as f64 * x.sin());
                let margin = -gain * (theory - psi).sin();
                let lag = zero_crossing_lag(omega, freq, fs, n, delta);
                eprintln!(
                    "Ω={omega:>5} Δσ={delta:.2} f={freq:>4} Hz: ψ={:.2}° lag {:.4}° vs arcsin {:.4}°",
                    psi.to_degrees(),
                    lag.to_degrees(),
                    theory.to_degrees()
                );
                if margin > 0.02 {
                    covered.0 += 1;
                    assert!(
                        (lag - theory).abs() < 0.002 * theory + 1e-5,
                        "Ω={omega} f={freq}"
                    );
                } else if margin < -0.02 {
                    covered.1 += 1;
                    assert!(
                        lag.abs() < 1e-3 * theory,
                        "Ω={omega} f={freq}: expected lag 0, got {lag}"
                    );
                }
            }
        }
        assert!(covered.0 >= 15 && covered.1 >= 2, "{covered:?}");
    }

    /// Table 1 (amplitude ratio vs frequency for Ω = 6, 120, 240 °/s): measured here on a
    /// clean sine at f_s = 1 kHz (the paper does not give its rate) as (a) crest ratio and
    /// (b) fundamental (DFT) ratio. Derived bound: the crest loses at most Δσ, and nothing
    /// when the mean tracks the crest, Ω(1 − A·cos ψ) ≤ Δσ (docs/mems-filter.md).
    #[test]
    fn amplitude_ratio_table_1() {
        let fs = 1000.0;
        let delta = 0.46;
        for omega in [6.0, 120.0, 240.0] {
            let (mut crest, mut fund) = (Vec::new(), Vec::new());
            for freq in [1.0f64, 2.0, 3.0, 4.0, 5.0, 10.0, 40.0] {
                let mut f = FixedCompensationFilter::new(65, delta).unwrap();
                let per = fs / freq;
                let periods = (2000.0 / per).ceil().max(4.0);
                let skip = (per * periods).round() as usize;
                let n = skip + (per * periods).round() as usize;
                let ys: Vec<f64> = (0..n)
                    .map(|i| f.step(omega * (2.0 * PI * freq * i as f64 / fs).sin()))
                    .collect();
                let peak = ys[skip..].iter().cloned().fold(f64::MIN, f64::max);
                let (mut s, mut c) = (0.0, 0.0);
                for (i, y) in ys.iter().enumerate().skip(skip) {
                    let th = 2.0 * PI * freq * i as f64 / fs;
                    s += y * th.sin();
                    c += y * th.cos();
                }
                let m = (n - skip) as f64;
                let r = peak / omega;
                crest.push(r);
                fund.push((2.0 * s / m).hypot(2.0 * c / m) / omega);
                // Sampling misses the crest by ≤ half a sample: 1 − cos(πf/f_s).
                let x = PI * freq / fs;
                let sampling = 1.0 - x.cos();
                assert!(
                    r <= 1.0 + 1e-12 && r >= 1.0 - delta / omega - sampling - 1e-9,
                    "Ω={omega} f={freq}: {r}"
                );
                let gain = (65.0 * x).sin() / (65.0 * x.sin());
                if omega * (1.0 - gain * (64.0 * x).cos()) < 0.9 * delta {
                    assert!(
                        r >= 1.0 - sampling - 1e-9,
                        "mean tracks the crest: Ω={omega} f={freq}: {r}"
                    );
                }
            }
            eprintln!("Table 1, Ω={omega}: f=1,2,3,4,5,10,40 Hz → crest {crest:.5?}");
            eprintln!("                      fundamental {fund:.5?}");
        }
    }

    /// Steady-state amplitude/phase of y against a unit sine at `freq`, by projection over
    /// whole periods after the transient.
    fn measured_response(filter: &mut impl RateFilter, freq: f64, fs: f64) -> (f64, f64) {
        let per = fs / freq;
        let periods = 20.0;
        // Whole periods, and long enough for a slow filter's transient (≥ 2000 samples).
        let skip = ((2000.0_f64 / per).ceil().max(10.0) * per).round() as usize;
        let n = (per * periods).round() as usize;
        let (mut c, mut s) = (0.0, 0.0);
        for i in 0..skip + n {
            let th = 2.0 * PI * freq * i as f64 / fs;
            let y = filter.step(th.sin());
            if i >= skip {
                s += y * th.sin();
                c += y * th.cos();
            }
        }
        let (a, b) = (2.0 * s / n as f64, 2.0 * c / n as f64);
        (a.hypot(b), -b.atan2(a))
    }

    #[test]
    fn first_order_matches_transfer_function() {
        let fs = 1000.0;
        for t in [0.0033, 0.0103, 0.05] {
            let mut f = FirstOrderFilter::from_time_constant(t, fs).unwrap();
            assert!((f.beta() - t * fs).abs() < 1e-9);
            for freq in [1.0, 5.0, 10.0, 40.0, 100.0] {
                f.reset();
                let (mag, lag) = measured_response(&mut f, freq, fs);
                let (amag, alag) = f.frequency_response(freq, fs);
                let cont = 1.0 / (1.0 + (2.0 * PI * freq * t).powi(2)).sqrt();
                eprintln!(
                    "T={t} f={freq}: |H| meas {mag:.5} analytic {amag:.5} (continuous {cont:.5}), lag meas {:.3}° analytic {:.3}°",
                    lag.to_degrees(),
                    alag.to_degrees()
                );
                assert!((mag - amag).abs() < 2e-3, "T={t} f={freq}");
                assert!((lag - alag).abs() < 2e-3, "T={t} f={freq}");
            }
        }
        // α = 1 is the identity.
        let mut id = FirstOrderFilter::from_alpha(1.0).unwrap();
        assert_eq!(id.step(3.5), 3.5);
        assert_eq!(id.step(-1.0), -1.0);
    }

    /// The paper's comparison (Table 3 / Fig. 7) on white noise: the two-link filter's
    /// suppression depends only on α: σ_out/σ_in = sqrt(α/(2−α)).
    #[test]
    fn first_order_noise_suppression_matches_theory() {
        let noise = white(100_000, 0.46, 5);
        for t in [0.0033, 0.0103] {
            let mut f = FirstOrderFilter::from_time_constant(t, 1000.0).unwrap();
            let out: Vec<f64> = noise.iter().map(|&x| f.step(x)).collect();
            let r = std_dev(&out[100..]) / std_dev(&noise[100..]);
            let a = f.alpha();
            let theory = (a / (2.0 - a)).sqrt();
            eprintln!("two-link T={t}s @1kHz: σ_out/σ_in = {r:.4} (theory {theory:.4})");
            assert!((r - theory).abs() < 0.01);
        }
    }

    #[test]
    fn a_loaded_filter_goes_on_bit_for_bit() {
        use crate::algo::memory::tests::round_trip;
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let noise = rand_distr::Normal::new(0.0, 0.01).unwrap();
        let mut input = move || 0.2 + rand::Rng::sample(&mut rng, noise);
        let mut a = FixedCompensationFilter::self_calibrating(65, 1.0).unwrap();
        let mut b = FirstOrderFilter::from_alpha(0.1).unwrap();
        // Mid-window and after several rebuilds.
        for _ in 0..(3 * 65 + 17) {
            let x = input();
            a.step(x);
            b.step(x);
        }
        let mut a2 = FixedCompensationFilter::self_calibrating(65, 1.0).unwrap();
        let mut b2 = FirstOrderFilter::from_alpha(0.1).unwrap();
        round_trip(&a, &mut a2);
        round_trip(&b, &mut b2);
        for _ in 0..500 {
            let x = input();
            assert_eq!(a.step(x).to_bits(), a2.step(x).to_bits());
            assert_eq!(b.step(x).to_bits(), b2.step(x).to_bits());
        }
        // Another window is refused, and leaves the filter as it was.
        let mut saved = Vec::new();
        a.save(&mut |v| saved.push(v));
        let mut other = FixedCompensationFilter::new(64, 0.01).unwrap();
        let mut it = saved.into_iter();
        assert!(other.load(&mut || it.next()).is_err());
        assert_eq!(other.step(1.0), 1.0, "still cold");
    }
}
