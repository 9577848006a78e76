//! Ship-motion datalink: predicting the carrier's position between datalink updates.
//!
//! Seed paper 3 — Muzylev, Shukailo, Amelin, "MLS as a datalink for ship-motion parameters"
//! (`docs/papers.md`, paper 3). See `docs/datalink.md` for the English summary, the
//! re-derivations and the departures from the printed text.
//!
//! # The paper's model
//!
//! Horizontal plane XOY, ship speed `W`, acceleration `a` (along the velocity), course `ψ`
//! (from +X toward +Y), turn rate `ω`, datalink period `ΔT = T`.
//!
//! * Legacy prediction, constant course and speed, eq. (1)–(2): `Δx' = W cos ψ · T`,
//!   `Δy' = W sin ψ · T`.
//! * True motion with constant `a` and `ω`, eq. (3)–(4):
//!   `Δx = ∫₀ᵀ (W + a t) cos(ψ + ω t) dt`, `Δy = ∫₀ᵀ (W + a t) sin(ψ + ω t) dt`.
//! * Closed form for ψ = 0, eq. (5)–(6) (re-derived by parts; the printed (5) has `aT` for
//!   `aΔT`, otherwise correct):
//!   `Δx = (W + aT) sin(ωT)/ω + a (cos(ωT) − 1)/ω²`,
//!   `Δy = (W − (W + aT) cos(ωT))/ω + a sin(ωT)/ω²`.
//! * Error, eq. (7): `ΔR = √((Δx − Δx')² + (Δy − Δy')²)`.
//!
//! # Numerically stable form (used here)
//!
//! With `θ = ωT` and the entire functions `S(θ) = sin θ/θ`, `C(θ) = (1 − cos θ)/θ²`,
//! `D(θ) = (sin θ − θ cos θ)/θ²` (all finite at θ = 0, evaluated by Taylor series for
//! `|θ| < SERIES_THRESHOLD`):
//!
//! `Δx = T [W S + aT (S − C)]`, `Δy = T [W θ C + aT D]`,
//!
//! and the legacy error vector is `(T [W (S − 1) + aT (S − C)], Δy)` with `S − 1` also
//! evaluated by series, so eq. (7) loses no digits at small ωT (MLS period 0.6 s).
//!
//! # Predictors
//!
//! [`ConstantVelocityPredictor`] is eq. (1)–(2) from the last good update.
//! [`ManeuverAwarePredictor`] is skybus's: constant `a`, `ω` extrapolation with the exact
//! closed form ([`propagate`]), `a` and `ω` either transmitted or estimated by differencing
//! speed and course of the last two good updates (exact for the paper's motion model),
//! transport-delay compensation, a harmonic heave predictor, and an uncertainty that grows
//! with the age of the last good update. Both share the same update validation
//! ([`UpdateLimits`]): a rejected update returns `Err` and leaves the predictor predicting
//! from the last good one.
//!
//! Pure and allocation-free per update/prediction ([`paper_cases`] allocates its `Vec`).

use super::memory::{save_option, Memory, MemoryError, Source};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use std::f64::consts::{PI, TAU};

/// Below this `|ωT|` the S, C, D functions are evaluated by their Taylor series (5 terms;
/// truncation < 1e-20 relative), above it by their closed forms (cancellation ≲ 1e-13).
pub const SERIES_THRESHOLD: f64 = 0.05;

/// `sin θ / θ`.
fn s_fn(t: f64) -> f64 {
    if t.abs() < SERIES_THRESHOLD {
        let t2 = t * t;
        1.0 - t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)))
    } else {
        t.sin() / t
    }
}

/// `sin θ / θ − 1`.
fn s_minus_1(t: f64) -> f64 {
    if t.abs() < SERIES_THRESHOLD {
        let t2 = t * t;
        -t2 / 6.0 * (1.0 - t2 / 20.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0)))
    } else {
        t.sin() / t - 1.0
    }
}

/// `(1 − cos θ) / θ²`.
fn c_fn(t: f64) -> f64 {
    if t.abs() < SERIES_THRESHOLD {
        let t2 = t * t;
        0.5 * (1.0 - t2 / 12.0 * (1.0 - t2 / 30.0 * (1.0 - t2 / 56.0 * (1.0 - t2 / 90.0))))
    } else {
        let h = (0.5 * t).sin();
        2.0 * h * h / (t * t)
    }
}

/// `(sin θ − θ cos θ) / θ²`.
fn d_fn(t: f64) -> f64 {
    if t.abs() < SERIES_THRESHOLD {
        // Σ_{k≥1} (−1)^{k+1} 2k/(2k+1)! θ^{2k−1} = θ/3 − θ³/30 + θ⁵/840 − θ⁷/45360 + θ⁹/3991680
        let t2 = t * t;
        t * (1.0 / 3.0
            - t2 * (1.0 / 30.0 - t2 * (1.0 / 840.0 - t2 * (1.0 / 45360.0 - t2 / 3991680.0))))
    } else {
        (t.sin() - t * t.cos()) / (t * t)
    }
}

/// Horizontal ship motion of the paper's model: speed `W`, acceleration `a` along the
/// velocity, course `ψ` (rad, from +X toward +Y), turn rate `ω` (rad/s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShipMotion {
    pub speed_m_s: f64,
    pub accel_m_s2: f64,
    pub course_rad: f64,
    pub turn_rate_rad_s: f64,
}

/// Displacement over `t` in the frame of the initial course (ψ = 0): eq. (5)–(6).
fn body_displacement(w: f64, a: f64, omega: f64, t: f64) -> (f64, f64) {
    let th = omega * t;
    let s = s_fn(th);
    let c = c_fn(th);
    let d = d_fn(th);
    (t * (w * s + a * t * (s - c)), t * (w * th * c + a * t * d))
}

/// Exact propagation of the paper's motion (eq. 3–6, any ψ): position after `dt` (any
/// sign) and the motion then (`W + a·dt`, `ψ + ω·dt` wrapped to `[0, 2π)`, same `a`, `ω`).
/// No clamping: a decelerating ship's speed goes negative past `−W/a`, as in the model.
pub fn propagate(p0: [f64; 2], m: &ShipMotion, dt: f64) -> ([f64; 2], ShipMotion) {
    let (bx, by) = body_displacement(m.speed_m_s, m.accel_m_s2, m.turn_rate_rad_s, dt);
    let (sp, cp) = m.course_rad.sin_cos();
    let p = [p0[0] + cp * bx - sp * by, p0[1] + sp * bx + cp * by];
    let m1 = ShipMotion {
        speed_m_s: m.speed_m_s + m.accel_m_s2 * dt,
        accel_m_s2: m.accel_m_s2,
        course_rad: (m.course_rad + m.turn_rate_rad_s * dt).rem_euclid(TAU),
        turn_rate_rad_s: m.turn_rate_rad_s,
    };
    (p, m1)
}

/// ΔR of eq. (7) with ψ = 0: distance, after `period`, between the constant-course-and-speed
/// extrapolation (eq. 1–2) and the true position of a ship with constant `accel` and
/// `turn_rate` (eq. 5–6). Independent of ψ (rotation invariance).
pub fn constant_velocity_error(speed: f64, accel: f64, turn_rate: f64, period: f64) -> f64 {
    let t = period;
    let th = turn_rate * t;
    let s = s_fn(th);
    let c = c_fn(th);
    let ex = t * (speed * s_minus_1(th) + accel * t * (s - c));
    let ey = t * (speed * th * c + accel * t * d_fn(th));
    ex.hypot(ey)
}

/// The maneuver-aware predictor's error on the same motion, defined as: the ship has moved
/// with constant `accel` and `turn_rate` since before `−period`; the predictor (no transport
/// delay, no transmitted `a`/`ω`) receives two updates — position, speed, course — at
/// `t = −period` and `t = 0`, estimates `a` and `ω` by differencing, and predicts to
/// `t = +period`. The error is the distance to the true position then. The differencing is
/// exact for this motion, so the result is zero up to rounding (≈1e-12 m); the simulator
/// tests measure it under changing maneuvers and sea state.
pub fn maneuver_aware_error(speed: f64, accel: f64, turn_rate: f64, period: f64) -> f64 {
    let m0 = ShipMotion {
        speed_m_s: speed,
        accel_m_s2: accel,
        course_rad: 0.0,
        turn_rate_rad_s: turn_rate,
    };
    let (p_prev, m_prev) = propagate([0.0, 0.0], &m0, -period);
    let (p_true, _) = propagate([0.0, 0.0], &m0, period);
    let mut pred = ManeuverAwarePredictor::new(0.0);
    let mk = |t_s: f64, p: [f64; 2], m: &ShipMotion| DatalinkUpdate {
        t_s,
        x_m: p[0],
        y_m: p[1],
        speed_m_s: m.speed_m_s,
        course_rad: m.course_rad,
        heave_m: 0.0,
        accel_m_s2: None,
        turn_rate_rad_s: None,
    };
    let ok = pred.update(&mk(-period, p_prev, &m_prev)).is_ok()
        && pred.update(&mk(0.0, [0.0, 0.0], &m0)).is_ok();
    if !ok {
        return f64::NAN;
    }
    let p = pred.predict(period);
    (p.x_m - p_true[0]).hypot(p.y_m - p_true[1])
}

/// One row of the paper's Tables 1–2 with both predictors' errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PaperCase {
    pub speed: f64,
    pub accel: f64,
    pub turn_rate: f64,
    pub period: f64,
    pub constant_velocity_error_m: f64,
    pub maneuver_aware_error_m: f64,
}

/// The three cases (W m/s, a m/s², ω rad/s) of Tables 1 and 2. ω is the paper's rounded
/// radian value (0.0087, 0.0175, 0.035 rad/s for 0.5°, 1°, 2°/s): the printed ΔR values
/// are reproduced with these, not with the exact degree conversions.
pub const PAPER_MOTIONS: [(f64, f64, f64); 3] =
    [(5.0, 0.0, 0.0087), (10.0, 0.01, 0.0175), (15.0, 0.1, 0.035)];

/// Update periods of Table 1 (RSBN, 36 s) and Table 2 (MLS auxiliary data, 0.6 s).
pub const PAPER_PERIODS: [f64; 2] = [36.0, 0.6];

/// ΔR printed in Tables 1 and 2, m (same order as [`paper_cases`]).
pub const PAPER_PRINTED_ERRORS_M: [f64; 6] = [28.1113, 113.6681, 355.5370, 0.0078, 0.0316, 0.0963];

/// Table 1 (36 s) then Table 2 (0.6 s), three cases each.
pub fn paper_cases() -> Vec<PaperCase> {
    let mut v = Vec::with_capacity(6);
    for &period in &PAPER_PERIODS {
        for &(speed, accel, turn_rate) in &PAPER_MOTIONS {
            v.push(PaperCase {
                speed,
                accel,
                turn_rate,
                period,
                constant_velocity_error_m: constant_velocity_error(speed, accel, turn_rate, period),
                maneuver_aware_error_m: maneuver_aware_error(speed, accel, turn_rate, period),
            });
        }
    }
    v
}

// ---------------------------------------------------------------------------------------
// Predictors
// ---------------------------------------------------------------------------------------

/// One datalink message about the ship. `t_s` is the measurement time as known to the
/// receiver (see [`ManeuverAwarePredictor::new`] for links without a time stamp).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DatalinkUpdate {
    pub t_s: f64,
    pub x_m: f64,
    pub y_m: f64,
    pub speed_m_s: f64,
    pub course_rad: f64,
    pub heave_m: f64,
    pub accel_m_s2: Option<f64>,
    pub turn_rate_rad_s: Option<f64>,
}

/// Predicted ship state. Before the first good update all fields are NaN except
/// `sigma_m = +∞`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Prediction {
    pub x_m: f64,
    pub y_m: f64,
    pub heave_m: f64,
    /// 1-σ horizontal uncertainty, growing with the age of the last good update.
    pub sigma_m: f64,
}

impl Prediction {
    const NONE: Prediction = Prediction {
        x_m: f64::NAN,
        y_m: f64::NAN,
        heave_m: f64::NAN,
        sigma_m: f64::INFINITY,
    };
}

#[derive(Debug, Clone, PartialEq, Error)]
pub enum PredictorError {
    #[error("datalink field `{field}` is not finite")]
    NonFinite { field: &'static str },
    #[error("datalink update at t = {t_s} s is not after the last good one ({last_t_s} s)")]
    NotMonotonic { t_s: f64, last_t_s: f64 },
    #[error("ship speed {speed_m_s} m/s outside [0, {max_m_s}] m/s")]
    SpeedOutOfRange { speed_m_s: f64, max_m_s: f64 },
    #[error("transmitted `{field}` = {value} exceeds ±{limit}")]
    ManeuverOutOfRange {
        field: &'static str,
        value: f64,
        limit: f64,
    },
    #[error(
        "impossible jump: implied speed {implied_speed_m_s:.1} m/s > limit {limit_m_s:.1} m/s"
    )]
    ImpossibleJump {
        implied_speed_m_s: f64,
        limit_m_s: f64,
    },
}

/// Plausibility limits for datalink updates.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UpdateLimits {
    /// Largest credible ship speed, m/s (also the range check on `speed_m_s`).
    pub max_speed_m_s: f64,
    /// A position jump is impossible when `distance / Δt > jump_factor · max_speed +
    /// jump_margin_m / Δt`.
    pub jump_factor: f64,
    /// Absolute position slack (measurement noise, quantisation), m.
    pub jump_margin_m: f64,
    /// Range check on a transmitted acceleration, and clamp on an estimated one, m/s².
    pub max_accel_m_s2: f64,
    /// Range check on a transmitted turn rate, and clamp on an estimated one, rad/s.
    pub max_turn_rate_rad_s: f64,
    /// After this many consecutive jump rejections that are consistent with each other,
    /// the latest is accepted as a re-acquisition (the earlier "good" fix was the bad one).
    /// 0 disables re-acquisition.
    pub reacquire_after: u32,
}

impl Default for UpdateLimits {
    fn default() -> Self {
        UpdateLimits {
            max_speed_m_s: 30.0,
            jump_factor: 1.5,
            jump_margin_m: 10.0,
            max_accel_m_s2: 1.0,
            max_turn_rate_rad_s: 5f64.to_radians(),
            reacquire_after: 3,
        }
    }
}

/// Horizontal 1-σ uncertainty versus age τ of the last good fix:
/// `σ(τ) = √(σ₀² + (σ_v τ)² + (½ σ_a τ²)²)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SigmaModel {
    pub sigma0_m: f64,
    pub sigma_vel_m_s: f64,
    pub sigma_acc_m_s2: f64,
}

impl SigmaModel {
    pub fn at(&self, age_s: f64) -> f64 {
        let tau = age_s.abs();
        let v = self.sigma_vel_m_s * tau;
        let a = 0.5 * self.sigma_acc_m_s2 * tau * tau;
        (self.sigma0_m * self.sigma0_m + v * v + a * a).sqrt()
    }
}

/// A deck-position predictor fed by datalink updates.
pub trait DeckPredictor {
    /// Validate and absorb an update. On `Err` the predictor is unchanged (except for the
    /// re-acquisition bookkeeping) and keeps predicting from the last good update.
    fn update(&mut self, u: &DatalinkUpdate) -> Result<(), PredictorError>;
    /// Ship state at time `t_s` (same time base as [`DatalinkUpdate::t_s`]).
    fn predict(&self, t_s: f64) -> Prediction;
}

fn wrap_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

fn check_fields(u: &DatalinkUpdate, lim: &UpdateLimits) -> Result<(), PredictorError> {
    let fields = [
        ("t_s", u.t_s),
        ("x_m", u.x_m),
        ("y_m", u.y_m),
        ("speed_m_s", u.speed_m_s),
        ("course_rad", u.course_rad),
        ("heave_m", u.heave_m),
        ("accel_m_s2", u.accel_m_s2.unwrap_or(0.0)),
        ("turn_rate_rad_s", u.turn_rate_rad_s.unwrap_or(0.0)),
    ];
    for (field, v) in fields {
        if !v.is_finite() {
            return Err(PredictorError::NonFinite { field });
        }
    }
    if !(0.0..=lim.max_speed_m_s).contains(&u.speed_m_s) {
        return Err(PredictorError::SpeedOutOfRange {
            speed_m_s: u.speed_m_s,
            max_m_s: lim.max_speed_m_s,
        });
    }
    if let Some(a) = u.accel_m_s2 {
        if a.abs() > lim.max_accel_m_s2 {
            return Err(PredictorError::ManeuverOutOfRange {
                field: "accel_m_s2",
                value: a,
                limit: lim.max_accel_m_s2,
            });
        }
    }
    if let Some(w) = u.turn_rate_rad_s {
        if w.abs() > lim.max_turn_rate_rad_s {
            return Err(PredictorError::ManeuverOutOfRange {
                field: "turn_rate_rad_s",
                value: w,
                limit: lim.max_turn_rate_rad_s,
            });
        }
    }
    Ok(())
}

/// `Ok` if moving from `prev` to `u` is physically possible. Requires `u.t_s > prev.t_s`.
fn check_jump(
    prev: &DatalinkUpdate,
    u: &DatalinkUpdate,
    lim: &UpdateLimits,
) -> Result<(), PredictorError> {
    let dt = u.t_s - prev.t_s;
    let dist = (u.x_m - prev.x_m).hypot(u.y_m - prev.y_m);
    let implied = dist / dt;
    let limit = lim.jump_factor * lim.max_speed_m_s + lim.jump_margin_m / dt;
    if implied > limit {
        Err(PredictorError::ImpossibleJump {
            implied_speed_m_s: implied,
            limit_m_s: limit,
        })
    } else {
        Ok(())
    }
}

/// How an update was accepted by the [`Gate`].
#[derive(Debug, Clone, Copy, PartialEq)]
enum Accepted {
    /// First fix, or re-acquisition after consistent jumps: no usable predecessor.
    Fresh,
    /// Normal update; carries the previous good update.
    After(DatalinkUpdate),
}

/// Shared validation and last-good bookkeeping.
#[derive(Debug, Clone, PartialEq)]
struct Gate {
    limits: UpdateLimits,
    last: Option<DatalinkUpdate>,
    pending: Option<DatalinkUpdate>,
    pending_count: u32,
}

impl Gate {
    fn new(limits: UpdateLimits) -> Self {
        Gate {
            limits,
            last: None,
            pending: None,
            pending_count: 0,
        }
    }

    fn accept(&mut self, u: &DatalinkUpdate) -> Result<Accepted, PredictorError> {
        check_fields(u, &self.limits)?;
        let Some(prev) = self.last else {
            self.last = Some(*u);
            return Ok(Accepted::Fresh);
        };
        if u.t_s <= prev.t_s {
            // (both finite: checked above)
            return Err(PredictorError::NotMonotonic {
                t_s: u.t_s,
                last_t_s: prev.t_s,
            });
        }
        match check_jump(&prev, u, &self.limits) {
            Ok(()) => {
                self.pending = None;
                self.pending_count = 0;
                self.last = Some(*u);
                Ok(Accepted::After(prev))
            }
            Err(e) => {
                let consistent = match self.pending {
                    Some(p) if u.t_s > p.t_s => check_jump(&p, u, &self.limits).is_ok(),
                    _ => false,
                };
                self.pending_count = if consistent {
                    self.pending_count + 1
                } else {
                    1
                };
                self.pending = Some(*u);
                if self.limits.reacquire_after > 0
                    && self.pending_count >= self.limits.reacquire_after
                {
                    self.pending = None;
                    self.pending_count = 0;
                    self.last = Some(*u);
                    Ok(Accepted::Fresh)
                } else {
                    Err(e)
                }
            }
        }
    }
}

fn save_update(out: &mut dyn FnMut(f64), u: Option<DatalinkUpdate>) {
    out(u.is_some() as u8 as f64);
    let u = u.unwrap_or(DatalinkUpdate {
        t_s: 0.0,
        x_m: 0.0,
        y_m: 0.0,
        speed_m_s: 0.0,
        course_rad: 0.0,
        heave_m: 0.0,
        accel_m_s2: None,
        turn_rate_rad_s: None,
    });
    for v in [u.t_s, u.x_m, u.y_m, u.speed_m_s, u.course_rad, u.heave_m] {
        out(v);
    }
    save_option(out, u.accel_m_s2);
    save_option(out, u.turn_rate_rad_s);
}

fn load_update(s: &mut Source) -> Result<Option<DatalinkUpdate>, MemoryError> {
    let some = s.flag("update")?;
    let u = DatalinkUpdate {
        t_s: s.finite("t_s")?,
        x_m: s.finite("x_m")?,
        y_m: s.finite("y_m")?,
        speed_m_s: s.finite("speed_m_s")?,
        course_rad: s.finite("course_rad")?,
        heave_m: s.finite("heave_m")?,
        accel_m_s2: s.option("accel_m_s2")?,
        turn_rate_rad_s: s.option("turn_rate_rad_s")?,
    };
    Ok(some.then_some(u))
}

impl Gate {
    fn save(&self, out: &mut dyn FnMut(f64)) {
        save_update(out, self.last);
        save_update(out, self.pending);
        out(self.pending_count as f64);
    }

    fn load(&self, s: &mut Source) -> Result<Self, MemoryError> {
        Ok(Gate {
            limits: self.limits,
            last: load_update(s)?,
            pending: load_update(s)?,
            pending_count: s.index("pending_count", u32::MAX as usize)? as u32,
        })
    }
}

/// The last good update and the gate's pending one: a loaded predictor predicts, and accepts
/// or refuses the next update, exactly as the saved one would.
impl Memory for ConstantVelocityPredictor {
    fn save(&self, out: &mut dyn FnMut(f64)) {
        self.gate.save(out);
    }

    fn load(&mut self, next: &mut dyn FnMut() -> Option<f64>) -> Result<(), MemoryError> {
        self.gate = self.gate.load(&mut Source::new(next))?;
        Ok(())
    }
}

/// The gate, the maneuver terms and the heave fit of the last good update.
impl Memory for ManeuverAwarePredictor {
    fn save(&self, out: &mut dyn FnMut(f64)) {
        self.gate.save(out);
        out(self.accel);
        out(self.turn_rate);
        out(self.heave_mean);
        save_option(out, self.heave_fit.map(|f| f.0));
        out(self.heave_fit.map_or(0.0, |f| f.1));
    }

    fn load(&mut self, next: &mut dyn FnMut() -> Option<f64>) -> Result<(), MemoryError> {
        let mut s = Source::new(next);
        let gate = self.gate.load(&mut s)?;
        let (accel, turn_rate, heave_mean) = (
            s.finite("accel")?,
            s.finite("turn_rate")?,
            s.finite("heave_mean")?,
        );
        let a = s.option("heave_fit")?;
        let b = s.finite("heave_fit_b")?;
        self.gate = gate;
        self.accel = accel;
        self.turn_rate = turn_rate;
        self.heave_mean = heave_mean;
        self.heave_fit = a.map(|a| (a, b));
        Ok(())
    }
}

/// The legacy predictor of the paper, eq. (1)–(2): constant course and speed from the last
/// good update; heave held. Ignores transport delay and transmitted `a`, `ω`.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstantVelocityPredictor {
    gate: Gate,
    sigma: SigmaModel,
}

impl ConstantVelocityPredictor {
    /// Default σ model: σ₀ = 0.5 m, σ_v = 0.05 m/s, σ_a = 0.2 m/s² (unmodelled maneuver,
    /// ≈ W·ω for 10 m/s and 1°/s).
    pub fn new() -> Self {
        Self::with_config(
            UpdateLimits::default(),
            SigmaModel {
                sigma0_m: 0.5,
                sigma_vel_m_s: 0.05,
                sigma_acc_m_s2: 0.2,
            },
        )
    }

    pub fn with_config(limits: UpdateLimits, sigma: SigmaModel) -> Self {
        ConstantVelocityPredictor {
            gate: Gate::new(limits),
            sigma,
        }
    }

    pub fn last_good(&self) -> Option<&DatalinkUpdate> {
        self.gate.last.as_ref()
    }
}

impl Default for ConstantVelocityPredictor {
    fn default() -> Self {
        Self::new()
    }
}

impl DeckPredictor for ConstantVelocityPredictor {
    fn update(&mut self, u: &DatalinkUpdate) -> Result<(), PredictorError> {
        self.gate.accept(u).map(|_| ())
    }

    fn predict(&self, t_s: f64) -> Prediction {
        let Some(u) = self.gate.last else {
            return Prediction::NONE;
        };
        let dt = t_s - u.t_s;
        let (s, c) = u.course_rad.sin_cos();
        Prediction {
            x_m: u.x_m + u.speed_m_s * c * dt,
            y_m: u.y_m + u.speed_m_s * s * dt,
            heave_m: u.heave_m,
            sigma_m: self.sigma.at(dt),
        }
    }
}

/// Configuration of [`ManeuverAwarePredictor`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ManeuverAwareConfig {
    /// Known age of the data at its time stamp: the fields describe the ship at
    /// `t_s − transport_delay_s`, s.
    pub transport_delay_s: f64,
    pub limits: UpdateLimits,
    pub sigma: SigmaModel,
    /// Rates are estimated by differencing only if the two updates are at most this far
    /// apart, s; otherwise `a = ω = 0` until the next pair.
    pub max_rate_gap_s: f64,
    /// The constant-(a, ω) extrapolation is used up to this age, s; beyond it the ship
    /// continues at the then speed and course.
    pub max_horizon_s: f64,
    /// Dominant heave period assumed by the harmonic heave predictor, s.
    pub heave_period_s: f64,
    /// Time constant of the running heave mean, s.
    pub heave_mean_tau_s: f64,
}

impl ManeuverAwareConfig {
    pub fn with_delay(transport_delay_s: f64) -> Self {
        ManeuverAwareConfig {
            transport_delay_s,
            limits: UpdateLimits::default(),
            sigma: SigmaModel {
                sigma0_m: 0.5,
                sigma_vel_m_s: 0.05,
                sigma_acc_m_s2: 0.02,
            },
            max_rate_gap_s: 120.0,
            max_horizon_s: 120.0,
            heave_period_s: 9.0,
            heave_mean_tau_s: 60.0,
        }
    }
}

/// skybus's predictor: constant acceleration and turn rate (eq. 3–6) from the last good
/// update.
///
/// * **Rates**: a transmitted `accel_m_s2` / `turn_rate_rad_s` is used when present;
///   otherwise `a = ΔW/Δt`, `ω = wrap(Δψ)/Δt` over the last two good updates (the mean rate
///   over the interval — exact for constant `a`, `ω`), clamped to the [`UpdateLimits`].
///   A first fix or a re-acquisition starts with `a = ω = 0`.
/// * **Transport delay**: the data are taken as valid at `t_s − transport_delay_s`.
/// * **Speed floor**: a decelerating ship stops at zero speed instead of reversing.
/// * **Heave**: harmonic with the configured dominant period `P` (Ω = 2π/P) around a running
///   mean `h̄` (EMA, `heave_mean_tau_s`, starting at 0 — heave is zero-mean):
///   `h(τ) = h̄ + A cos Ωτ + B sin Ωτ` fitted exactly to the last two samples when their
///   spacing Δ satisfies `0.05 ≤ ΩΔ ≤ π/2`, tapered (cos²) to `h̄` between ages P/2 and P;
///   otherwise `h̄ + (h_last − h̄)·e^{−τ/(P/4)}` (hold decaying to the mean).
/// * **Uncertainty**: [`SigmaModel`] of the age of the last good measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct ManeuverAwarePredictor {
    cfg: ManeuverAwareConfig,
    gate: Gate,
    accel: f64,
    turn_rate: f64,
    heave_mean: f64,
    /// (A, B) of the harmonic heave fit at the last good update.
    heave_fit: Option<(f64, f64)>,
}

impl ManeuverAwarePredictor {
    /// `transport_delay_s`: the known age of the data at their time stamp. When the link
    /// carries no measurement time stamp (the MLS auxiliary words do not), the receiver
    /// stamps `t_s` on arrival and the data describe the ship at `t_s − transport_delay_s`.
    /// Pass 0 when `t_s` is a true measurement time.
    pub fn new(transport_delay_s: f64) -> Self {
        Self::with_config(ManeuverAwareConfig::with_delay(transport_delay_s))
    }

    pub fn with_config(cfg: ManeuverAwareConfig) -> Self {
        ManeuverAwarePredictor {
            gate: Gate::new(cfg.limits),
            cfg,
            accel: 0.0,
            turn_rate: 0.0,
            heave_mean: 0.0,
            heave_fit: None,
        }
    }

    pub fn last_good(&self) -> Option<&DatalinkUpdate> {
        self.gate.last.as_ref()
    }

    /// Current (acceleration m/s², turn rate rad/s) used for extrapolation.
    pub fn rates(&self) -> (f64, f64) {
        (self.accel, self.turn_rate)
    }

    fn heave_omega(&self) -> f64 {
        TAU / self.cfg.heave_period_s
    }
}

impl DeckPredictor for ManeuverAwarePredictor {
    fn update(&mut self, u: &DatalinkUpdate) -> Result<(), PredictorError> {
        let lim = self.cfg.limits;
        match self.gate.accept(u)? {
            Accepted::Fresh => {
                self.accel = u.accel_m_s2.unwrap_or(0.0);
                self.turn_rate = u.turn_rate_rad_s.unwrap_or(0.0);
                self.heave_fit = None;
            }
            Accepted::After(prev) => {
                let dt = u.t_s - prev.t_s;
                let usable = dt <= self.cfg.max_rate_gap_s;
                self.accel = match u.accel_m_s2 {
                    Some(a) => a,
                    None if usable => ((u.speed_m_s - prev.speed_m_s) / dt)
                        .clamp(-lim.max_accel_m_s2, lim.max_accel_m_s2),
                    None => 0.0,
                };
                self.turn_rate = match u.turn_rate_rad_s {
                    Some(w) => w,
                    None if usable => (wrap_pi(u.course_rad - prev.course_rad) / dt)
                        .clamp(-lim.max_turn_rate_rad_s, lim.max_turn_rate_rad_s),
                    None => 0.0,
                };
                // Heave: running mean, then the two-sample harmonic fit.
                let alpha = 1.0 - (-dt / self.cfg.heave_mean_tau_s).exp();
                self.heave_mean += alpha * (u.heave_m - self.heave_mean);
                let phi = self.heave_omega() * dt;
                self.heave_fit = if (0.05..=PI / 2.0).contains(&phi) {
                    let a = u.heave_m - self.heave_mean;
                    let b = (a * phi.cos() - (prev.heave_m - self.heave_mean)) / phi.sin();
                    Some((a, b))
                } else {
                    None
                };
            }
        }
        Ok(())
    }

    fn predict(&self, t_s: f64) -> Prediction {
        let Some(u) = self.gate.last else {
            return Prediction::NONE;
        };
        let age = t_s - (u.t_s - self.cfg.transport_delay_s);
        let m = ShipMotion {
            speed_m_s: u.speed_m_s,
            accel_m_s2: self.accel,
            course_rad: u.course_rad,
            turn_rate_rad_s: self.turn_rate,
        };
        let p0 = [u.x_m, u.y_m];
        let pos = if age <= 0.0 {
            propagate(p0, &m, age).0
        } else {
            // Segment 1: constant (a, ω) until the horizon or until the ship stops.
            let mut t1 = age.min(self.cfg.max_horizon_s);
            let mut stopped = false;
            if m.accel_m_s2 < 0.0 && m.speed_m_s + m.accel_m_s2 * t1 < 0.0 {
                t1 = -m.speed_m_s / m.accel_m_s2;
                stopped = true;
            }
            let (p1, m1) = propagate(p0, &m, t1);
            // Segment 2: constant velocity (or at rest).
            let rest = age - t1;
            let w = if stopped { 0.0 } else { m1.speed_m_s };
            let (s, c) = m1.course_rad.sin_cos();
            [p1[0] + w * c * rest, p1[1] + w * s * rest]
        };
        let om = self.heave_omega();
        let p = self.cfg.heave_period_s;
        let tau = age.max(0.0);
        let heave = match self.heave_fit {
            Some((a, b)) => {
                let taper = if tau <= 0.5 * p {
                    1.0
                } else if tau >= p {
                    0.0
                } else {
                    let x = (tau - 0.5 * p) / (0.5 * p) * PI / 2.0;
                    x.cos().powi(2)
                };
                self.heave_mean + taper * (a * (om * tau).cos() + b * (om * tau).sin())
            }
            None => self.heave_mean + (u.heave_m - self.heave_mean) * (-tau / (0.25 * p)).exp(),
        };
        Prediction {
            x_m: pos[0],
            y_m: pos[1],
            heave_m: heave,
            sigma_m: self.cfg.sigma.at(age),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::ship::{ManeuverStep, SeaState, ShipParams, ShipSim, ShipTruth};

    #[test]
    fn the_ship_simulator_in_a_calm_sea_flies_eq_5_and_6() {
        // Calm sea, constant a and ω from t = 0: the truth is the paper's eq. (5)–(6).
        let mut p = ShipParams::steady(1, 8.0);
        p.course0_deg = 30.0;
        p.schedule = vec![ManeuverStep {
            at_s: 0.0,
            accel_m_s2: 0.05,
            turn_rate_deg_s: 1.5,
        }];
        let mut sim = ShipSim::new(p).unwrap();
        for _ in 0..120 {
            sim.step(0.5);
        }
        let tr = sim.truth();
        let m = ShipMotion {
            speed_m_s: 8.0,
            accel_m_s2: 0.05,
            course_rad: 30f64.to_radians(),
            turn_rate_rad_s: 1.5f64.to_radians(),
        };
        let (pos, m1) = propagate([0.0, 0.0], &m, 60.0);
        assert!((tr.t_s - 60.0).abs() < 1e-9);
        assert!(
            (tr.x_m - pos[0]).abs() < 1e-6 && (tr.y_m - pos[1]).abs() < 1e-6,
            "{tr:?} {pos:?}"
        );
        assert!((tr.speed - m1.speed_m_s).abs() < 1e-9);
        assert!((tr.course - m1.course_rad).abs() < 1e-9);
        assert!((tr.turn_rate - 1.5f64.to_radians()).abs() < 1e-12);
        assert_eq!(tr.heave_m, 0.0);
    }

    #[test]
    fn tables_1_and_2_reproduced_to_four_decimals() {
        let cases = paper_cases();
        assert_eq!(cases.len(), 6);
        for (c, printed) in cases.iter().zip(PAPER_PRINTED_ERRORS_M) {
            let r = (c.constant_velocity_error_m * 1e4).round() / 1e4;
            println!(
                "W={:>4} a={:<5} ω={:<7} T={:<4}  ΔR={:.4} (printed {:.4})  maneuver-aware {:.3e}",
                c.speed,
                c.accel,
                c.turn_rate,
                c.period,
                c.constant_velocity_error_m,
                printed,
                c.maneuver_aware_error_m
            );
            assert!((r - printed).abs() < 1e-9, "{c:?} vs {printed}");
            assert!(c.maneuver_aware_error_m < 1e-9, "{c:?}");
        }
        // The exact degree conversions do NOT give the printed numbers (28.1969 ≠ 28.1113):
        let exact = constant_velocity_error(5.0, 0.0, 0.5f64.to_radians(), 36.0);
        assert!((exact - 28.1969).abs() < 1e-4, "{exact}");
    }

    #[test]
    fn error_matches_printed_formulas_5_6_7() {
        // Direct transcription of (5)–(7) with aT → aΔT, for cross-checking the stable form.
        for &(w, a, om) in &PAPER_MOTIONS {
            for &t in &PAPER_PERIODS {
                let dx = (w + a * t) / om * (om * t).sin() + a / (om * om) * ((om * t).cos() - 1.0);
                let dy = (w - (om * t).cos() * (w + a * t)) / om + a / (om * om) * (om * t).sin();
                let dr = (dx - w * t).hypot(dy);
                let ours = constant_velocity_error(w, a, om, t);
                assert!((dr - ours).abs() < 1e-9 * (1.0 + ours), "{dr} {ours}");
            }
        }
    }

    /// Fixed-step RK4 on the state (x, y, W, ψ) of eq. (3)–(4).
    fn rk4(p0: [f64; 2], m: &ShipMotion, t: f64, n: usize) -> [f64; 2] {
        let f = |s: [f64; 4]| {
            [
                s[2] * s[3].cos(),
                s[2] * s[3].sin(),
                m.accel_m_s2,
                m.turn_rate_rad_s,
            ]
        };
        let h = t / n as f64;
        let mut s = [p0[0], p0[1], m.speed_m_s, m.course_rad];
        let add = |s: [f64; 4], k: [f64; 4], c: f64| {
            [
                s[0] + c * k[0],
                s[1] + c * k[1],
                s[2] + c * k[2],
                s[3] + c * k[3],
            ]
        };
        for _ in 0..n {
            let k1 = f(s);
            let k2 = f(add(s, k1, h / 2.0));
            let k3 = f(add(s, k2, h / 2.0));
            let k4 = f(add(s, k3, h));
            for i in 0..4 {
                s[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
        [s[0], s[1]]
    }

    #[test]
    fn closed_form_matches_rk4() {
        let motions = [
            ShipMotion {
                speed_m_s: 15.0,
                accel_m_s2: 0.1,
                course_rad: 0.0,
                turn_rate_rad_s: 0.035,
            },
            ShipMotion {
                speed_m_s: 10.0,
                accel_m_s2: -0.05,
                course_rad: 2.0,
                turn_rate_rad_s: -0.02,
            },
            ShipMotion {
                speed_m_s: 8.0,
                accel_m_s2: 0.02,
                course_rad: 5.5,
                turn_rate_rad_s: 1e-7,
            },
            ShipMotion {
                speed_m_s: 12.0,
                accel_m_s2: 0.3,
                course_rad: 1.0,
                turn_rate_rad_s: 0.0,
            },
        ];
        for m in &motions {
            for &t in &[0.6, 36.0, 300.0, -36.0] {
                let (p, m1) = propagate([100.0, -50.0], m, t);
                let q = rk4([100.0, -50.0], m, t, 20_000);
                let err = (p[0] - q[0]).hypot(p[1] - q[1]);
                assert!(err < 1e-7, "{m:?} t={t}: {p:?} vs {q:?}");
                assert!((m1.speed_m_s - (m.speed_m_s + m.accel_m_s2 * t)).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn continuous_across_series_threshold_and_at_zero() {
        let t = 36.0;
        for &(w, a) in &[(10.0, 0.01), (15.0, 0.1), (5.0, 0.0)] {
            let om_thr = SERIES_THRESHOLD / t;
            for &sgn in &[1.0, -1.0] {
                let below = sgn * om_thr * (1.0 - 1e-12);
                let above = sgn * om_thr * (1.0 + 1e-12);
                let m = |om: f64| ShipMotion {
                    speed_m_s: w,
                    accel_m_s2: a,
                    course_rad: 0.3,
                    turn_rate_rad_s: om,
                };
                let (pb, _) = propagate([0.0, 0.0], &m(below), t);
                let (pa, _) = propagate([0.0, 0.0], &m(above), t);
                let scale = w * t;
                assert!(
                    (pb[0] - pa[0]).abs() < 1e-12 * scale && (pb[1] - pa[1]).abs() < 1e-12 * scale
                );
                let eb = constant_velocity_error(w, a, below, t);
                let ea = constant_velocity_error(w, a, above, t);
                assert!((eb - ea).abs() <= 1e-10 * ea.max(1e-3), "{eb} {ea}");
            }
            // ω = 0 exactly: straight line with acceleration.
            let m0 = ShipMotion {
                speed_m_s: w,
                accel_m_s2: a,
                course_rad: 0.0,
                turn_rate_rad_s: 0.0,
            };
            let (p0, _) = propagate([0.0, 0.0], &m0, t);
            assert!((p0[0] - (w * t + 0.5 * a * t * t)).abs() < 1e-9 && p0[1] == 0.0);
            assert!((constant_velocity_error(w, a, 0.0, t) - 0.5 * a * t * t).abs() < 1e-12);
            // Tiny ω: converges to the ω = 0 answer.
            let (pt, _) = propagate(
                [0.0, 0.0],
                &ShipMotion {
                    turn_rate_rad_s: 1e-12,
                    ..m0
                },
                t,
            );
            assert!((pt[0] - p0[0]).abs() < 1e-9 && pt[1].abs() < 1e-6);
        }
        // Series vs closed forms on both sides agree with each other at several θ.
        for &th in &[0.01, 0.049, 0.051, 0.2] {
            assert!((s_fn(th) - th.sin() / th).abs() < 1e-15);
            assert!((c_fn(th) - (1.0 - th.cos()) / (th * th)).abs() < 1e-11);
            assert!((d_fn(th) - (th.sin() - th * th.cos()) / (th * th)).abs() < 1e-11);
        }
    }

    fn upd(tr: &ShipTruth, t_s: f64) -> DatalinkUpdate {
        DatalinkUpdate {
            t_s,
            x_m: tr.x_m,
            y_m: tr.y_m,
            speed_m_s: tr.speed,
            course_rad: tr.course,
            heave_m: tr.heave_m,
            accel_m_s2: None,
            turn_rate_rad_s: None,
        }
    }

    struct RunStats {
        rms_cv: f64,
        rms_ma: f64,
        max_cv: f64,
        max_ma: f64,
        heave_rms_cv: f64,
        heave_rms_ma: f64,
    }

    /// Simulate, send truth every `period` s (`delay` s late, stamped on arrival), evaluate
    /// every `eval_dt` s in `[t_eval0, t_end]` outside the exclusion windows.
    #[allow(clippy::too_many_arguments)]
    fn run(
        params: ShipParams,
        period: f64,
        delay: f64,
        ma_delay: f64,
        eval_dt: f64,
        t_eval0: f64,
        t_end: f64,
        exclude: &[(f64, f64)],
        transmit_rates: bool,
    ) -> RunStats {
        let mut sim = ShipSim::new(params).unwrap();
        let mut cv = ConstantVelocityPredictor::new();
        let mut ma = ManeuverAwarePredictor::new(ma_delay);
        let n = (t_end / eval_dt).round() as usize;
        let k_period = (period / eval_dt).round() as usize;
        let k_delay = (delay / eval_dt).round() as usize;
        let mut pending: Option<DatalinkUpdate> = None;
        let (mut s_cv, mut s_ma, mut m_cv, mut m_ma, mut h_cv, mut h_ma, mut cnt) =
            (0.0, 0.0, 0.0f64, 0.0f64, 0.0, 0.0, 0usize);
        for k in 0..=n {
            let tr = sim.truth();
            let t = tr.t_s;
            if k.is_multiple_of(k_period) {
                let mut u = upd(&tr, t + delay);
                if transmit_rates {
                    u.accel_m_s2 = Some(tr.accel);
                    u.turn_rate_rad_s = Some(tr.turn_rate);
                }
                pending = Some(u);
            }
            if k >= k_delay && (k - k_delay).is_multiple_of(k_period) {
                if let Some(u) = pending.take() {
                    cv.update(&u).unwrap();
                    ma.update(&u).unwrap();
                }
            }
            let excluded = exclude.iter().any(|&(a, b)| t >= a && t < b);
            if t >= t_eval0 && !excluded {
                let pc = cv.predict(t);
                let pm = ma.predict(t);
                let ec = (pc.x_m - tr.x_m).hypot(pc.y_m - tr.y_m);
                let em = (pm.x_m - tr.x_m).hypot(pm.y_m - tr.y_m);
                s_cv += ec * ec;
                s_ma += em * em;
                m_cv = m_cv.max(ec);
                m_ma = m_ma.max(em);
                h_cv += (pc.heave_m - tr.heave_m).powi(2);
                h_ma += (pm.heave_m - tr.heave_m).powi(2);
                cnt += 1;
            }
            sim.step(eval_dt);
        }
        let c = cnt as f64;
        RunStats {
            rms_cv: (s_cv / c).sqrt(),
            rms_ma: (s_ma / c).sqrt(),
            max_cv: m_cv,
            max_ma: m_ma,
            heave_rms_cv: (h_cv / c).sqrt(),
            heave_rms_ma: (h_ma / c).sqrt(),
        }
    }

    fn turning_accelerating() -> ShipParams {
        ShipParams {
            sea: SeaState::moderate(),
            schedule: vec![ManeuverStep {
                at_s: 0.0,
                accel_m_s2: 0.01,
                turn_rate_deg_s: 1.0,
            }],
            ..ShipParams::steady(42, 8.0)
        }
    }

    #[test]
    fn rsbn_36s_maneuver_aware_is_ten_times_better() {
        let r = run(
            turning_accelerating(),
            36.0,
            0.0,
            0.0,
            0.6,
            72.0,
            72.0 + 36.0 * 15.0,
            &[],
            false,
        );
        println!(
            "36 s: RMS CV {:.3} m, MA {:.3} m (ratio {:.4}); max CV {:.3} m, MA {:.3} m; heave RMS CV {:.3} m, MA {:.3} m",
            r.rms_cv, r.rms_ma, r.rms_ma / r.rms_cv, r.max_cv, r.max_ma, r.heave_rms_cv, r.heave_rms_ma
        );
        assert!(
            r.rms_ma <= 0.1 * r.rms_cv,
            "MA {} vs CV {}",
            r.rms_ma,
            r.rms_cv
        );
        let t = run(
            turning_accelerating(),
            36.0,
            0.0,
            0.0,
            0.6,
            72.0,
            72.0 + 36.0 * 15.0,
            &[],
            true,
        );
        println!(
            "36 s, transmitted instantaneous a/ω: RMS MA {:.3} m",
            t.rms_ma
        );
    }

    #[test]
    fn mls_06s_both_under_10cm_except_at_maneuver_onset() {
        let params = ShipParams {
            sea: SeaState::moderate(),
            schedule: vec![
                ManeuverStep {
                    at_s: 60.0,
                    accel_m_s2: 0.05,
                    turn_rate_deg_s: 1.0,
                },
                ManeuverStep {
                    at_s: 180.0,
                    accel_m_s2: -0.05,
                    turn_rate_deg_s: -1.0,
                },
            ],
            ..ShipParams::steady(7, 10.0)
        };
        // Exclude 1.2 s (two MLS periods) after each maneuver change.
        let ex = [(60.0, 61.2), (180.0, 181.2)];
        let r = run(params.clone(), 0.6, 0.0, 0.0, 0.05, 1.2, 300.0, &ex, false);
        println!(
            "0.6 s: RMS CV {:.4} m, MA {:.4} m; max CV {:.4} m, MA {:.4} m; heave RMS CV {:.3} m, MA {:.3} m",
            r.rms_cv, r.rms_ma, r.max_cv, r.max_ma, r.heave_rms_cv, r.heave_rms_ma
        );
        assert!(r.max_cv < 0.1 && r.max_ma < 0.1);
        assert!(r.rms_ma < r.rms_cv);
        assert!(r.heave_rms_ma < r.heave_rms_cv);
        let all = run(params, 0.6, 0.0, 0.0, 0.05, 1.2, 300.0, &[], false);
        println!(
            "0.6 s incl. onsets: max CV {:.4} m, MA {:.4} m",
            all.max_cv, all.max_ma
        );
    }

    #[test]
    fn transport_delay_is_compensated() {
        // Data arrive 0.3 s after measurement and are stamped on arrival.
        let p = turning_accelerating();
        let with = run(p.clone(), 0.6, 0.3, 0.3, 0.05, 2.0, 120.0, &[], false);
        let without = run(p, 0.6, 0.3, 0.0, 0.05, 2.0, 120.0, &[], false);
        println!(
            "delay 0.3 s: MA RMS compensated {:.4} m, uncompensated {:.4} m, CV {:.4} m",
            with.rms_ma, without.rms_ma, with.rms_cv
        );
        assert!(with.rms_ma < 0.2 * without.rms_ma);
        assert!(with.max_ma < 0.1);
    }

    fn good(t: f64, x: f64) -> DatalinkUpdate {
        DatalinkUpdate {
            t_s: t,
            x_m: x,
            y_m: 0.0,
            speed_m_s: 10.0,
            course_rad: 0.0,
            heave_m: 0.2,
            accel_m_s2: None,
            turn_rate_rad_s: None,
        }
    }

    fn check_rejection<P: DeckPredictor + Clone + PartialEq + std::fmt::Debug>(mut p: P) {
        p.update(&good(0.0, 0.0)).unwrap();
        p.update(&good(0.6, 6.0)).unwrap();
        let reference = p.clone();
        let mut nan = good(1.2, 12.0);
        nan.course_rad = f64::NAN;
        assert_eq!(
            p.update(&nan),
            Err(PredictorError::NonFinite {
                field: "course_rad"
            })
        );
        let mut inf = good(1.2, 12.0);
        inf.turn_rate_rad_s = Some(f64::INFINITY);
        assert_eq!(
            p.update(&inf),
            Err(PredictorError::NonFinite {
                field: "turn_rate_rad_s"
            })
        );
        assert!(matches!(
            p.update(&good(1.2, 1012.0)),
            Err(PredictorError::ImpossibleJump { .. })
        ));
        assert!(matches!(
            p.update(&good(0.6, 6.0)),
            Err(PredictorError::NotMonotonic { .. })
        ));
        let mut fast = good(1.2, 12.0);
        fast.speed_m_s = 80.0;
        assert!(matches!(
            p.update(&fast),
            Err(PredictorError::SpeedOutOfRange { .. })
        ));
        let mut turn = good(1.2, 12.0);
        turn.turn_rate_rad_s = Some(1.0);
        assert!(matches!(
            p.update(&turn),
            Err(PredictorError::ManeuverOutOfRange { .. })
        ));
        // Predictions unchanged, still from the last good update, uncertainty growing.
        for &t in &[1.2, 3.0, 10.0] {
            assert_eq!(p.predict(t), reference.predict(t));
        }
        let pr = p.predict(1.2);
        assert!((pr.x_m - 12.0).abs() < 1e-9 && pr.y_m.abs() < 1e-9);
        assert!(p.predict(10.0).sigma_m > p.predict(1.2).sigma_m);
        assert!(p.predict(1.2).sigma_m > p.predict(0.6).sigma_m);
        // A good update is accepted again.
        p.update(&good(1.8, 18.0)).unwrap();
    }

    #[test]
    fn bad_updates_rejected_and_last_good_kept() {
        check_rejection(ConstantVelocityPredictor::new());
        check_rejection(ManeuverAwarePredictor::new(0.0));
    }

    #[test]
    fn consistent_jumps_reacquire() {
        // The first fix was wrong by 2 km; three consistent later fixes re-acquire.
        let mut p = ManeuverAwarePredictor::new(0.0);
        p.update(&good(0.0, 2000.0)).unwrap();
        assert!(p.update(&good(0.6, 6.0)).is_err());
        assert!(p.update(&good(1.2, 12.0)).is_err());
        p.update(&good(1.8, 18.0)).unwrap();
        assert_eq!(p.last_good().unwrap().x_m, 18.0);
        assert_eq!(p.rates(), (0.0, 0.0));
        // Inconsistent jumps never re-acquire.
        let mut q = ConstantVelocityPredictor::new();
        q.update(&good(0.0, 0.0)).unwrap();
        for (i, x) in [5000.0, -5000.0, 5000.0, -5000.0].iter().enumerate() {
            assert!(q.update(&good(0.6 * (i + 1) as f64, *x)).is_err());
        }
        assert_eq!(q.last_good().unwrap().x_m, 0.0);
    }

    #[test]
    fn before_first_update_and_stopping_ship() {
        let p = ManeuverAwarePredictor::new(0.0);
        let pr = p.predict(1.0);
        assert!(pr.x_m.is_nan() && pr.sigma_m.is_infinite());
        // Decelerating ship stops instead of reversing.
        let mut p = ManeuverAwarePredictor::new(0.0);
        let mut u = good(0.0, 0.0);
        u.speed_m_s = 2.0;
        u.accel_m_s2 = Some(-0.5);
        p.update(&u).unwrap();
        let stop = p.predict(4.0).x_m;
        assert!((stop - 4.0).abs() < 1e-12);
        assert!((p.predict(100.0).x_m - 4.0).abs() < 1e-12);
    }

    #[test]
    fn a_loaded_predictor_is_the_saved_one() {
        use crate::algo::memory::tests::round_trip;
        let mut cv = ConstantVelocityPredictor::new();
        let mut ma = ManeuverAwarePredictor::new(0.0);
        for k in 0..12 {
            let mut u = good(0.6 * k as f64, 6.0 * k as f64);
            u.heave_m = 0.3 * (0.7 * k as f64).sin();
            u.accel_m_s2 = Some(0.1);
            u.turn_rate_rad_s = Some(0.01);
            cv.update(&u).unwrap();
            ma.update(&u).unwrap();
        }
        // A jump the gate holds pending.
        let _ = cv.update(&good(7.8, 2000.0));
        let _ = ma.update(&good(7.8, 2000.0));
        let (mut cv2, mut ma2) = (
            ConstantVelocityPredictor::new(),
            ManeuverAwarePredictor::new(0.0),
        );
        round_trip(&cv, &mut cv2);
        round_trip(&ma, &mut ma2);
        assert_eq!(cv, cv2);
        assert_eq!(ma, ma2);
        assert_eq!(ma.predict(9.0), ma2.predict(9.0));
        // A saved NaN is refused and changes nothing.
        let mut saved = Vec::new();
        ma.save(&mut |v| saved.push(v));
        saved[1] = f64::NAN;
        let mut it = saved.into_iter();
        let mut ma3 = ManeuverAwarePredictor::new(0.0);
        assert!(ma3.load(&mut || it.next()).is_err());
        assert_eq!(ma3, ManeuverAwarePredictor::new(0.0));
    }
}
