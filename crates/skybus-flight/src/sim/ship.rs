//! Seeded maneuvering-ship simulator: the "truth" for the ship-motion datalink predictors
//! of `algo::datalink` (paper 3 of `docs/papers.md`, Muzylev–Shukailo–Amelin).
//!
//! # Model
//!
//! Axes and angles follow the paper's eq. (1)–(4): horizontal plane XOY, velocity
//! `W·(cos ψ, sin ψ)`; course ψ is measured from +X toward +Y (with X = north, Y = east this
//! is the nautical course).
//!
//! * **Commanded motion** (the paper's model): base speed `W_b` with acceleration `a`, base
//!   course `ψ_b` with turn rate `ω`, both piecewise constant and set by a scripted
//!   [`ManeuverStep`] schedule (`at_s` = time from which the step's `a`, `ω` hold). The base
//!   speed is clamped to `[min_speed_m_s, max_speed_m_s]`; at a limit the effective
//!   acceleration is zero.
//! * **Sea state** ([`SeaState`]): a course oscillation `A_ψ sin(Ω_ψ t + φ_ψ)` (yaw), a
//!   speed fluctuation `A_W sin(Ω_W t + φ_W)` (surge), and deck heave
//!   `Σ_i A_i sin(Ω_i t + φ_i)` over [`HEAVE_COMPONENTS`] components. Phases are uniform
//!   on `[0, 2π)`; each period gets a ±`period_jitter` relative jitter and each amplitude a
//!   `N(1, amplitude_jitter²)` factor (clamped to ≥ 0) — all drawn **once**, at
//!   construction, from `ChaCha8Rng::seed_from_u64(seed)`. The same seed therefore gives a
//!   bit-identical trajectory.
//! * **Truth** ([`ShipTruth`]): speed `W = W_b + surge`, course `ψ = ψ_b + yaw` (wrapped to
//!   `[0, 2π)`), turn rate `ω + A_ψ Ω_ψ cos(·)`, acceleration `a_eff + A_W Ω_W cos(·)`.
//!
//! # Integration
//!
//! [`ShipSim::step`] advances by `dt` in fixed sub-steps of at most `max_substep_s`, split
//! exactly at schedule times. Within a sub-step the velocity is a known function of time
//! (base linear + sinusoids), so the classical RK4 stage formula reduces to Simpson's rule on
//! `W(t)·(cos ψ(t), sin ψ(t))` — fourth-order accurate. A sub-step in which the base speed
//! would cross a limit is integrated with the clamped speed (first-order error at that one
//! instant; documented, small for `max_substep_s` ≲ 0.1 s).
//!
//! No allocation after construction: the schedule is read by index; all other state is
//! inline.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use std::f64::consts::TAU;

/// Number of sinusoidal components of the deck heave.
pub const HEAVE_COMPONENTS: usize = 3;

/// One entry of the scripted maneuver schedule: from `at_s` on, the base speed changes at
/// `accel_m_s2` and the base course at `turn_rate_deg_s`, until the next step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ManeuverStep {
    pub at_s: f64,
    pub accel_m_s2: f64,
    pub turn_rate_deg_s: f64,
}

/// Sea-state effects (all deterministic functions of time once the seed has drawn phases).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SeaState {
    /// Yaw (course oscillation) amplitude, degrees.
    pub course_osc_amp_deg: f64,
    /// Yaw period, s.
    pub course_osc_period_s: f64,
    /// Surge (speed fluctuation) amplitude, m/s.
    pub speed_fluct_amp_m_s: f64,
    /// Surge period, s.
    pub speed_fluct_period_s: f64,
    /// Heave component amplitudes, m.
    pub heave_amp_m: [f64; HEAVE_COMPONENTS],
    /// Heave component periods, s.
    pub heave_period_s: [f64; HEAVE_COMPONENTS],
    /// Relative jitter of every period, uniform in `[-j, +j]` (e.g. 0.1).
    pub period_jitter: f64,
    /// Standard deviation of the multiplicative amplitude factor `N(1, σ²)`.
    pub amplitude_jitter: f64,
}

impl SeaState {
    /// No sea: the ship follows the paper's constant-(a, ω) model exactly.
    pub fn calm() -> Self {
        SeaState {
            course_osc_amp_deg: 0.0,
            course_osc_period_s: 15.0,
            speed_fluct_amp_m_s: 0.0,
            speed_fluct_period_s: 20.0,
            heave_amp_m: [0.0; HEAVE_COMPONENTS],
            heave_period_s: [9.0, 7.0, 12.0],
            period_jitter: 0.0,
            amplitude_jitter: 0.0,
        }
    }

    /// A moderate sea for a large carrier: ±0.3° yaw at ~15 s, ±0.05 m/s surge at ~20 s,
    /// heave 0.6 + 0.3 + 0.15 m at ~9, 7, 12 s. (Illustrative values — the paper gives none.)
    pub fn moderate() -> Self {
        SeaState {
            course_osc_amp_deg: 0.3,
            course_osc_period_s: 15.0,
            speed_fluct_amp_m_s: 0.05,
            speed_fluct_period_s: 20.0,
            heave_amp_m: [0.6, 0.3, 0.15],
            heave_period_s: [9.0, 7.0, 12.0],
            period_jitter: 0.1,
            amplitude_jitter: 0.1,
        }
    }
}

/// Simulator configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShipParams {
    pub seed: u64,
    pub x0_m: f64,
    pub y0_m: f64,
    pub speed0_m_s: f64,
    pub course0_deg: f64,
    pub min_speed_m_s: f64,
    pub max_speed_m_s: f64,
    /// Largest integration sub-step, s.
    pub max_substep_s: f64,
    pub sea: SeaState,
    /// Sorted by `at_s` (non-decreasing). Steps with `at_s ≤ 0` apply from the start.
    pub schedule: Vec<ManeuverStep>,
}

impl ShipParams {
    /// A ship at the origin, course 0, speed `speed0_m_s`, calm sea, no maneuvers.
    pub fn steady(seed: u64, speed0_m_s: f64) -> Self {
        ShipParams {
            seed,
            x0_m: 0.0,
            y0_m: 0.0,
            speed0_m_s,
            course0_deg: 0.0,
            min_speed_m_s: 0.0,
            max_speed_m_s: 32.0,
            max_substep_s: 0.05,
            sea: SeaState::calm(),
            schedule: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum ShipSimError {
    #[error("ship parameter `{0}` is not finite")]
    NonFinite(&'static str),
    #[error(
        "speed limits must satisfy 0 ≤ min ≤ speed0 ≤ max (min {min}, speed0 {speed0}, max {max})"
    )]
    SpeedLimits { min: f64, speed0: f64, max: f64 },
    #[error("max_substep_s must be > 0, got {0}")]
    Substep(f64),
    #[error("sea-state periods must be > 0 and jitters in [0, 1)")]
    SeaState,
    #[error(
        "maneuver schedule must be sorted by at_s (entry {0} is earlier than its predecessor)"
    )]
    Unsorted(usize),
}

/// The simulator's true ship state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShipTruth {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    /// m/s
    pub speed: f64,
    /// rad, in `[0, 2π)`
    pub course: f64,
    /// rad/s
    pub turn_rate: f64,
    /// m/s²
    pub accel: f64,
    pub heave_m: f64,
}

/// One sinusoid `amp · sin(omega t + phase)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Sine {
    amp: f64,
    omega: f64,
    phase: f64,
}

impl Sine {
    fn value(&self, t: f64) -> f64 {
        self.amp * (self.omega * t + self.phase).sin()
    }
    fn rate(&self, t: f64) -> f64 {
        self.amp * self.omega * (self.omega * t + self.phase).cos()
    }
}

/// The seeded maneuvering-ship simulator.
#[derive(Debug, Clone)]
pub struct ShipSim {
    params: ShipParams,
    t: f64,
    x: f64,
    y: f64,
    base_speed: f64,
    base_course: f64,
    accel_cmd: f64,
    turn_cmd: f64,
    next_step: usize,
    yaw: Sine,
    surge: Sine,
    heave: [Sine; HEAVE_COMPONENTS],
}

fn draw_sine(rng: &mut ChaCha8Rng, amp: f64, period: f64, sea: &SeaState) -> Sine {
    let jitter = if sea.period_jitter > 0.0 {
        rng.gen_range(-sea.period_jitter..=sea.period_jitter)
    } else {
        0.0
    };
    let factor = if sea.amplitude_jitter > 0.0 {
        Normal::new(1.0, sea.amplitude_jitter)
            .map(|n| n.sample(rng))
            .unwrap_or(1.0)
            .max(0.0)
    } else {
        1.0
    };
    let phase = rng.gen_range(0.0..TAU);
    Sine {
        amp: amp * factor,
        omega: TAU / (period * (1.0 + jitter)),
        phase,
    }
}

/// Every parameter of `params` is finite.
fn check_finite(params: &ShipParams) -> Result<(), ShipSimError> {
    let scalars = [
        ("x0_m", params.x0_m),
        ("y0_m", params.y0_m),
        ("speed0_m_s", params.speed0_m_s),
        ("course0_deg", params.course0_deg),
        ("min_speed_m_s", params.min_speed_m_s),
        ("max_speed_m_s", params.max_speed_m_s),
        ("max_substep_s", params.max_substep_s),
        ("sea.course_osc_amp_deg", params.sea.course_osc_amp_deg),
        ("sea.course_osc_period_s", params.sea.course_osc_period_s),
        ("sea.speed_fluct_amp_m_s", params.sea.speed_fluct_amp_m_s),
        ("sea.speed_fluct_period_s", params.sea.speed_fluct_period_s),
        ("sea.period_jitter", params.sea.period_jitter),
        ("sea.amplitude_jitter", params.sea.amplitude_jitter),
    ];
    for (name, v) in scalars {
        if !v.is_finite() {
            return Err(ShipSimError::NonFinite(name));
        }
    }
    for i in 0..HEAVE_COMPONENTS {
        if !params.sea.heave_amp_m[i].is_finite() {
            return Err(ShipSimError::NonFinite("sea.heave_amp_m"));
        }
        if !params.sea.heave_period_s[i].is_finite() {
            return Err(ShipSimError::NonFinite("sea.heave_period_s"));
        }
    }
    for s in &params.schedule {
        if !(s.at_s.is_finite() && s.accel_m_s2.is_finite() && s.turn_rate_deg_s.is_finite()) {
            return Err(ShipSimError::NonFinite("schedule"));
        }
    }
    Ok(())
}

/// Speed limits in order around the initial speed, a positive sub-step, sea periods and
/// jitters in range, and the schedule sorted by time.
fn check_ranges(params: &ShipParams) -> Result<(), ShipSimError> {
    if !(0.0 <= params.min_speed_m_s
        && params.min_speed_m_s <= params.speed0_m_s
        && params.speed0_m_s <= params.max_speed_m_s)
    {
        return Err(ShipSimError::SpeedLimits {
            min: params.min_speed_m_s,
            speed0: params.speed0_m_s,
            max: params.max_speed_m_s,
        });
    }
    if params.max_substep_s <= 0.0 {
        return Err(ShipSimError::Substep(params.max_substep_s));
    }
    let sea = &params.sea;
    let periods_ok = sea.course_osc_period_s > 0.0
        && sea.speed_fluct_period_s > 0.0
        && sea.heave_period_s.iter().all(|&p| p > 0.0)
        && (0.0..1.0).contains(&sea.period_jitter)
        && sea.amplitude_jitter >= 0.0;
    if !periods_ok {
        return Err(ShipSimError::SeaState);
    }
    for i in 1..params.schedule.len() {
        if params.schedule[i].at_s < params.schedule[i - 1].at_s {
            return Err(ShipSimError::Unsorted(i));
        }
    }
    Ok(())
}

/// The yaw, surge and heave sinusoids of `sea`, drawn in that order from the seeded generator.
fn draw_sea(seed: u64, sea: &SeaState) -> (Sine, Sine, [Sine; HEAVE_COMPONENTS]) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let yaw = draw_sine(
        &mut rng,
        sea.course_osc_amp_deg.to_radians(),
        sea.course_osc_period_s,
        sea,
    );
    let surge = draw_sine(
        &mut rng,
        sea.speed_fluct_amp_m_s,
        sea.speed_fluct_period_s,
        sea,
    );
    let mut heave = [Sine {
        amp: 0.0,
        omega: 0.0,
        phase: 0.0,
    }; HEAVE_COMPONENTS];
    for (i, h) in heave.iter_mut().enumerate() {
        *h = draw_sine(&mut rng, sea.heave_amp_m[i], sea.heave_period_s[i], sea);
    }
    (yaw, surge, heave)
}

impl ShipSim {
    /// A simulator of `params`, checked; the seed draws the sea state once, here.
    pub fn new(params: ShipParams) -> Result<Self, ShipSimError> {
        check_finite(&params)?;
        check_ranges(&params)?;
        let (yaw, surge, heave) = draw_sea(params.seed, &params.sea);
        let mut sim = ShipSim {
            t: 0.0,
            x: params.x0_m,
            y: params.y0_m,
            base_speed: params.speed0_m_s,
            base_course: params.course0_deg.to_radians().rem_euclid(TAU),
            accel_cmd: 0.0,
            turn_cmd: 0.0,
            next_step: 0,
            yaw,
            surge,
            heave,
            params,
        };
        sim.apply_due_steps();
        Ok(sim)
    }

    pub fn params(&self) -> &ShipParams {
        &self.params
    }

    pub fn time_s(&self) -> f64 {
        self.t
    }

    fn apply_due_steps(&mut self) {
        while let Some(s) = self.params.schedule.get(self.next_step) {
            if s.at_s <= self.t {
                self.accel_cmd = s.accel_m_s2;
                self.turn_cmd = s.turn_rate_deg_s.to_radians();
                self.next_step += 1;
            } else {
                break;
            }
        }
    }

    /// Acceleration actually applied to the base speed (zero while pinned at a limit).
    fn effective_accel(&self) -> f64 {
        let (lo, hi) = (self.params.min_speed_m_s, self.params.max_speed_m_s);
        if (self.base_speed <= lo && self.accel_cmd < 0.0)
            || (self.base_speed >= hi && self.accel_cmd > 0.0)
        {
            0.0
        } else {
            self.accel_cmd
        }
    }

    /// Horizontal velocity at absolute time `t` inside the current sub-step that starts at
    /// `self.t` with effective acceleration `a`.
    fn velocity(&self, t: f64, a: f64) -> (f64, f64) {
        let tau = t - self.t;
        let (lo, hi) = (self.params.min_speed_m_s, self.params.max_speed_m_s);
        let w = (self.base_speed + a * tau).clamp(lo, hi) + self.surge.value(t);
        let psi = self.base_course + self.turn_cmd * tau + self.yaw.value(t);
        let (s, c) = psi.sin_cos();
        (w * c, w * s)
    }

    /// Advance the simulation by `dt` seconds (fixed sub-steps, split at schedule times).
    /// `dt ≤ 0` or non-finite is ignored.
    pub fn step(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let t_end = self.t + dt;
        // Guard against endless loops from rounding: stop when within 1e-12 s of the end.
        while t_end - self.t > 1e-12 {
            let mut h = (t_end - self.t).min(self.params.max_substep_s);
            if let Some(s) = self.params.schedule.get(self.next_step) {
                let to_event = s.at_s - self.t;
                if to_event > 0.0 && to_event < h {
                    h = to_event;
                }
            }
            let a = self.effective_accel();
            let t0 = self.t;
            let (vx0, vy0) = self.velocity(t0, a);
            let (vxm, vym) = self.velocity(t0 + 0.5 * h, a);
            let (vx1, vy1) = self.velocity(t0 + h, a);
            self.x += h / 6.0 * (vx0 + 4.0 * vxm + vx1);
            self.y += h / 6.0 * (vy0 + 4.0 * vym + vy1);
            self.base_speed = (self.base_speed + a * h)
                .clamp(self.params.min_speed_m_s, self.params.max_speed_m_s);
            self.base_course = (self.base_course + self.turn_cmd * h).rem_euclid(TAU);
            // Land exactly on the event / end time when it is the one that limited h.
            self.t = if t_end - (t0 + h) <= 1e-12 {
                t_end
            } else {
                t0 + h
            };
            if let Some(s) = self.params.schedule.get(self.next_step) {
                if (s.at_s - self.t).abs() <= 1e-12 {
                    self.t = self.t.max(s.at_s);
                }
            }
            self.apply_due_steps();
        }
    }

    /// The true state at the current time.
    pub fn truth(&self) -> ShipTruth {
        let t = self.t;
        let heave: f64 = self.heave.iter().map(|h| h.value(t)).sum();
        ShipTruth {
            t_s: t,
            x_m: self.x,
            y_m: self.y,
            speed: self.base_speed + self.surge.value(t),
            course: (self.base_course + self.yaw.value(t)).rem_euclid(TAU),
            turn_rate: self.turn_cmd + self.yaw.rate(t),
            accel: self.effective_accel() + self.surge.rate(t),
            heave_m: heave,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn maneuvering(seed: u64) -> ShipParams {
        ShipParams {
            sea: SeaState::moderate(),
            schedule: vec![
                ManeuverStep {
                    at_s: 10.0,
                    accel_m_s2: 0.05,
                    turn_rate_deg_s: 1.0,
                },
                ManeuverStep {
                    at_s: 60.0,
                    accel_m_s2: -0.02,
                    turn_rate_deg_s: -0.5,
                },
            ],
            ..ShipParams::steady(seed, 10.0)
        }
    }

    #[test]
    fn same_seed_same_trajectory_different_seed_differs() {
        let mut a = ShipSim::new(maneuvering(7)).unwrap();
        let mut b = ShipSim::new(maneuvering(7)).unwrap();
        let mut c = ShipSim::new(maneuvering(8)).unwrap();
        let mut differs = false;
        for _ in 0..2000 {
            a.step(0.05);
            b.step(0.05);
            c.step(0.05);
            let (ta, tb, tc) = (a.truth(), b.truth(), c.truth());
            assert_eq!(ta, tb);
            differs |= ta.heave_m != tc.heave_m || ta.x_m != tc.x_m;
        }
        assert!(differs);
    }

    #[test]
    fn schedule_applies_at_exact_time_and_speed_clamps() {
        let mut p = ShipParams::steady(1, 10.0);
        p.max_speed_m_s = 12.0;
        p.schedule = vec![ManeuverStep {
            at_s: 1.03,
            accel_m_s2: 1.0,
            turn_rate_deg_s: 0.0,
        }];
        let mut sim = ShipSim::new(p).unwrap();
        sim.step(1.0);
        assert_eq!(sim.truth().accel, 0.0);
        sim.step(0.1); // event at 1.03 inside this step
        let tr = sim.truth();
        assert!((tr.speed - (10.0 + 0.07)).abs() < 1e-12, "{}", tr.speed);
        assert!(
            (tr.x_m - (11.0 + 0.5 * 0.07 * 0.07)).abs() < 1e-9,
            "{}",
            tr.x_m
        );
        for _ in 0..100 {
            sim.step(0.1);
        }
        let tr = sim.truth();
        assert_eq!(tr.speed, 12.0);
        assert_eq!(tr.accel, 0.0);
    }

    #[test]
    fn invalid_params_rejected() {
        let mut p = ShipParams::steady(1, 10.0);
        p.schedule = vec![
            ManeuverStep {
                at_s: 5.0,
                accel_m_s2: 0.0,
                turn_rate_deg_s: 0.0,
            },
            ManeuverStep {
                at_s: 4.0,
                accel_m_s2: 0.0,
                turn_rate_deg_s: 0.0,
            },
        ];
        assert_eq!(ShipSim::new(p).unwrap_err(), ShipSimError::Unsorted(1));
        let mut p = ShipParams::steady(1, 40.0);
        p.max_speed_m_s = 32.0;
        assert!(matches!(
            ShipSim::new(p),
            Err(ShipSimError::SpeedLimits { .. })
        ));
        let mut p = ShipParams::steady(1, 10.0);
        p.x0_m = f64::NAN;
        assert_eq!(
            ShipSim::new(p).unwrap_err(),
            ShipSimError::NonFinite("x0_m")
        );
    }

    #[test]
    fn sea_state_truth_is_consistent() {
        // Turn rate and accel reported by truth() are the derivatives of course and speed.
        let mut sim = ShipSim::new(maneuvering(3)).unwrap();
        sim.step(20.0);
        let a = sim.truth();
        sim.step(1e-3);
        let b = sim.truth();
        let dpsi =
            (b.course - a.course + std::f64::consts::PI).rem_euclid(TAU) - std::f64::consts::PI;
        assert!((dpsi / 1e-3 - a.turn_rate).abs() < 1e-4);
        assert!(((b.speed - a.speed) / 1e-3 - a.accel).abs() < 1e-4);
        assert!(a.heave_m.abs() < 2.0);
    }
}
