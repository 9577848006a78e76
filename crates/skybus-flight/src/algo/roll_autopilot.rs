//! Astatic PID-P roll autopilot of Kulikov (`docs/papers.md`, paper 4), eq. (20), (24)–(39).
//!
//! Design by the inverse-dynamics method: the closed isolated roll loop
//! `γ̇ = ωx, ω̇x = M̄x^ωx ωx + M̄x^δa δa` (23) must obey the desired equation (27)
//!
//! ```text
//! (T²p² + 2ξTp + 1)(T_и p + 1) Δγ = 0
//!   ⇔ p³ + k_γ̇ p² + k_Δγ p + k_и = 0,                                         (28)
//!     k_γ̇ = (T + 2ξT_и)/(T T_и),  k_Δγ = (T_и + 2ξT)/(T² T_и),  k_и = 1/(T² T_и).
//! ```
//!
//! The plain PID (29) puts the zero `k_Δγ p + k_и` into the reference path (31) and overshoots.
//! The PID-P splits the proportional gain into `k*_Δγ = 1/T²` on the error (34) and
//! `k_γ = 2ξ/(T T_и)` on the bank itself (36), so `k*_Δγ + k_γ = k_Δγ`: the characteristic
//! polynomial is unchanged, but the reference zero `(p + 1/T_и)/T²` now cancels the
//! integrator's real pole and γ_cmd → γ is exactly `1/(T²p² + 2ξTp + 1)` (35). Law, eq. (37):
//!
//! ```text
//! δa = (1/M̄x^δa)·[ −k_ωx ωx + k*_Δγ (γ_cmd − γ) − k_γ γ + k_и ∫(γ_cmd − γ) dt ]
//!      − (M̄x^ωy/M̄x^δa)·ωy                                    (cross-feed, eq. 20)
//! k_ωx = k_γ̇ + M̄x^ωx
//! ```
//!
//! Departures from the printed text:
//! * (29) prints `k_ωx = k_γ̇ − M_x^ωx`; substituting (25) into (24) gives `k_γ̇ + M̄x^ωx`, which
//!   is also what (26) and the paper's prose say (the feedback only tops up the natural damping
//!   −M̄x^ωx > 0 to the desired 2ξ/T).
//! * (28) names the p² coefficient `k_γ`; it is the rate gain `k_γ̇` (the name `k_γ` belongs to
//!   the bank feedback of (36)). The three formulas themselves check out.
//! * (37) is the isolated loop; we add the cross-feed (20) to the aileron command as the paper
//!   prescribes for the full lateral system, so on the full model the roll loop sees eq. (21).
//! * Discrete implementation: forward-Euler integrator at the autopilot rate, output held
//!   between steps; conditional integration for anti-windup (not discussed in the paper).
//!
//! Rudder: without a sideslip loop the autopilot commands the rudder trim (0 unless set) through
//! [`RollAutopilot::rudder_rad`]. With [`RollAutopilot::with_sideslip`] it owns the astatic
//! zero-sideslip loop (40)–(50) of [`crate::algo::sideslip`], run by [`RollAutopilot::step_full`].

use crate::algo::sideslip::SideslipLoop;
use crate::sim::aircraft::{LateralCoefficients, SurfaceLimits};

/// Why a roll-law design was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RollDesignError {
    #[error("roll autopilot design: `{name}` = {value} must be positive and finite")]
    NotPositive { name: &'static str, value: f64 },
    #[error("roll autopilot design: aileron effectiveness M̄x^δa = {0} must be nonzero and finite")]
    NoAileronAuthority(f64),
    #[error("roll autopilot design: coefficient `{name}` = {value} is not finite")]
    NonFinite { name: &'static str, value: f64 },
}

/// Desired dynamics of the closed roll loop, eq. (27)/(38).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollDynamics {
    /// T_γ, s.
    pub t_gamma: f64,
    /// ξ_γ.
    pub xi_gamma: f64,
    /// T_γи, s — time constant of the integral root.
    pub t_int: f64,
}

/// Gains of the PID-P law (37) plus the cross-feed (20).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollGains {
    pub dynamics: RollDynamics,
    /// k_γ̇ = (T + 2ξT_и)/(T T_и), 1/s — desired total roll damping (28).
    pub k_rate: f64,
    /// k*_Δγ = 1/T², 1/s² — gain on the bank error (34).
    pub k_error: f64,
    /// k_γ = 2ξ/(T T_и), 1/s² — compensating feedback on the bank itself (36).
    pub k_bank: f64,
    /// k_Δγи = 1/(T² T_и), 1/s³ — gain on the integral of the bank error (28).
    pub k_integral: f64,
    /// k_ωx = k_γ̇ + M̄x^ωx, 1/s — rate feedback actually applied (29, sign corrected).
    pub k_omega_x: f64,
    /// M̄x^δa, 1/s² — the law is scaled by its inverse.
    pub aileron_effectiveness: f64,
    /// −M̄x^ωy/M̄x^δa, s — aileron per unit yaw rate (20).
    pub k_crossfeed: f64,
}

impl RollGains {
    /// Gains for the aircraft `coeffs` and the desired dynamics (T_γ, ξ_γ, T_γи).
    pub fn design(
        coeffs: &LateralCoefficients,
        t_gamma: f64,
        xi_gamma: f64,
        t_int: f64,
    ) -> Result<Self, RollDesignError> {
        for (name, value) in [
            ("t_gamma", t_gamma),
            ("xi_gamma", xi_gamma),
            ("t_int", t_int),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(RollDesignError::NotPositive { name, value });
            }
        }
        let mxda = coeffs.mx_aileron;
        if !(mxda.is_finite() && mxda != 0.0) {
            return Err(RollDesignError::NoAileronAuthority(mxda));
        }
        for (name, value) in [
            ("mx_omega_x", coeffs.mx_omega_x),
            ("mx_omega_y", coeffs.mx_omega_y),
        ] {
            if !value.is_finite() {
                return Err(RollDesignError::NonFinite { name, value });
            }
        }
        let (t, xi, ti) = (t_gamma, xi_gamma, t_int);
        let k_rate = (t + 2.0 * xi * ti) / (t * ti);
        Ok(RollGains {
            dynamics: RollDynamics {
                t_gamma,
                xi_gamma,
                t_int,
            },
            k_rate,
            k_error: 1.0 / (t * t),
            k_bank: 2.0 * xi / (t * ti),
            k_integral: 1.0 / (t * t * ti),
            k_omega_x: k_rate + coeffs.mx_omega_x,
            aileron_effectiveness: mxda,
            k_crossfeed: -coeffs.mx_omega_y / mxda,
        })
    }

    /// The desired closed-loop polynomial (27) divided by T²T_и: `[1, k_γ̇, k*+k_γ, k_и]`.
    pub fn desired_polynomial(&self) -> [f64; 4] {
        [
            1.0,
            self.k_rate,
            self.k_error + self.k_bank,
            self.k_integral,
        ]
    }

    /// Unsaturated aileron command (rad) of law (37) + cross-feed (20).
    pub fn aileron_law(
        &self,
        bank_error_rad: f64,
        bank_rad: f64,
        roll_rate_rad_s: f64,
        yaw_rate_rad_s: f64,
        error_integral_rad_s: f64,
    ) -> f64 {
        let accel = -self.k_omega_x * roll_rate_rad_s + self.k_error * bank_error_rad
            - self.k_bank * bank_rad
            + self.k_integral * error_integral_rad_s;
        accel / self.aileron_effectiveness + self.k_crossfeed * yaw_rate_rad_s
    }
}

/// Aileron limits enforced by the autopilot. `rate_max_rad_s = f64::INFINITY` disables the rate
/// limit (the actuator model may apply its own).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AileronLimits {
    pub max_rad: f64,
    pub rate_max_rad_s: f64,
}

impl AileronLimits {
    /// Deflection limit only.
    pub fn deflection(max_rad: f64) -> Self {
        AileronLimits {
            max_rad,
            rate_max_rad_s: f64::INFINITY,
        }
    }
}

impl From<&SurfaceLimits> for AileronLimits {
    fn from(l: &SurfaceLimits) -> Self {
        AileronLimits {
            max_rad: l.aileron_max_rad,
            rate_max_rad_s: l.aileron_rate_max_rad_s,
        }
    }
}

/// The discrete roll autopilot. Deterministic and allocation-free; one `step` per control tick.
#[derive(Debug, Clone, PartialEq)]
pub struct RollAutopilot {
    gains: RollGains,
    limits: AileronLimits,
    /// ∫(γ_cmd − γ) dt, rad·s.
    integral: f64,
    /// Last aileron command, rad (what the actuator holds until the next step).
    output: f64,
    rudder_trim_rad: f64,
    /// Optional zero-sideslip rudder loop (40)–(50).
    sideslip: Option<SideslipLoop>,
}

impl RollAutopilot {
    /// The law's memory — its integrators and last outputs (aileron, then the rudder loop's) —
    /// what a restarted autopilot must resume from to fly on bumplessly.
    pub fn memory(&self) -> [f64; 4] {
        let (bi, bo) = self
            .sideslip
            .as_ref()
            .map_or((0.0, 0.0), |s| (s.integral, s.output));
        [self.integral, self.output, bi, bo]
    }

    /// Restores what [`RollAutopilot::memory`] returned.
    pub fn set_memory(&mut self, m: [f64; 4]) {
        self.integral = m[0];
        self.output = m[1];
        if let Some(s) = self.sideslip.as_mut() {
            s.integral = m[2];
            s.output = m[3];
        }
    }

    pub fn new(gains: RollGains, limits: AileronLimits) -> Self {
        RollAutopilot {
            gains,
            limits,
            integral: 0.0,
            output: 0.0,
            rudder_trim_rad: 0.0,
            sideslip: None,
        }
    }

    /// The autopilot with the zero-sideslip rudder loop; the current rudder trim is handed to
    /// the loop (added before its limiter).
    pub fn with_sideslip(mut self, mut sideslip: SideslipLoop) -> Self {
        sideslip.set_trim(self.rudder_trim_rad);
        self.sideslip = Some(sideslip);
        self
    }

    /// One control tick of both channels: `(aileron_rad, rudder_rad)`. The aileron is
    /// [`RollAutopilot::step`]; the rudder is the sideslip loop's output (all measurements,
    /// incl. the roll rate for its full decoupling), or the trim without a loop.
    pub fn step_full(
        &mut self,
        bank_cmd_rad: f64,
        bank_rad: f64,
        roll_rate_rad_s: f64,
        yaw_rate_rad_s: f64,
        sideslip_rad: f64,
        dt: f64,
    ) -> (f64, f64) {
        let aileron = self.step(bank_cmd_rad, bank_rad, roll_rate_rad_s, yaw_rate_rad_s, dt);
        let rudder = match &mut self.sideslip {
            Some(l) => {
                l.step_with_roll_rate(sideslip_rad, yaw_rate_rad_s, bank_rad, roll_rate_rad_s, dt)
            }
            None => self.rudder_trim_rad,
        };
        (aileron, rudder)
    }

    /// One control tick: returns the aileron command (rad), limited in deflection (and rate, if
    /// set). The integrator advances by `error·dt` after the output is formed (forward Euler),
    /// except while the output is limited and integrating would push it further into the limit
    /// (conditional integration). `dt ≤ 0` or non-finite `dt` holds the integrator.
    pub fn step(
        &mut self,
        bank_cmd_rad: f64,
        bank_rad: f64,
        roll_rate_rad_s: f64,
        yaw_rate_rad_s: f64,
        dt: f64,
    ) -> f64 {
        let error = bank_cmd_rad - bank_rad;
        let raw = self.gains.aileron_law(
            error,
            bank_rad,
            roll_rate_rad_s,
            yaw_rate_rad_s,
            self.integral,
        );
        let mut out = raw.clamp(-self.limits.max_rad, self.limits.max_rad);
        if self.limits.rate_max_rad_s.is_finite() && dt > 0.0 {
            let d = self.limits.rate_max_rad_s * dt;
            out = out.clamp(self.output - d, self.output + d);
        }
        // Direction in which integrating moves the raw command.
        let push = error * self.gains.k_integral / self.gains.aileron_effectiveness;
        let winding_up = out != raw && (raw - out) * push > 0.0;
        if !winding_up && dt.is_finite() && dt > 0.0 {
            self.integral += error * dt;
        }
        self.output = out;
        out
    }

    /// Last aileron command (rad).
    pub fn hold(&self) -> f64 {
        self.output
    }

    /// Clear the integrators and the held outputs of both channels (the rudder trim is kept).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.output = 0.0;
        if let Some(l) = &mut self.sideslip {
            l.reset();
        }
    }

    /// Rudder command (rad): the sideslip loop's last output, or the trim without a loop.
    pub fn rudder_rad(&self) -> f64 {
        match &self.sideslip {
            Some(l) => l.hold(),
            None => self.rudder_trim_rad,
        }
    }

    /// Set the rudder trim the autopilot commands (e.g. δr0 of a steady turn, eq. 9); with a
    /// sideslip loop it is added to the loop's law (takes effect at the next `step_full`).
    pub fn set_rudder_trim(&mut self, rudder_rad: f64) {
        self.rudder_trim_rad = rudder_rad;
        if let Some(l) = &mut self.sideslip {
            l.set_trim(rudder_rad);
        }
    }

    /// The zero-sideslip loop, if any.
    pub fn sideslip_loop(&self) -> Option<&SideslipLoop> {
        self.sideslip.as_ref()
    }

    /// ∫(γ_cmd − γ) dt so far, rad·s.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    pub fn gains(&self) -> &RollGains {
        &self.gains
    }

    pub fn limits(&self) -> &AileronLimits {
        &self.limits
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::aircraft::{AircraftFile, LateralState, LinearLateralModel};
    use nalgebra::SMatrix;

    fn aircraft() -> AircraftFile {
        crate::sim::aircraft::test_aircraft()
    }

    fn paper_gains(c: &LateralCoefficients) -> RollGains {
        RollGains::design(c, 1.0, 0.85, 3.5).unwrap() // eq. (38)
    }

    #[test]
    fn gains_of_example_38() {
        let g = paper_gains(&aircraft().coefficients());
        assert!((g.k_rate - (1.0 / 3.5 + 1.7)).abs() < 1e-12);
        assert!((g.k_error - 1.0).abs() < 1e-12);
        assert!((g.k_bank - 1.7 / 3.5).abs() < 1e-12);
        assert!((g.k_integral - 1.0 / 3.5).abs() < 1e-12);
        // (34) + (36) equals k_Δγ of (28).
        assert!((g.k_error + g.k_bank - (3.5 + 1.7) / 3.5).abs() < 1e-12);
    }

    /// Closed isolated roll loop (37) assembled from the plant (23) and the law as a black box:
    /// the gain row is obtained by probing `aileron_law`, not from the design formulas.
    fn isolated_closed_loop(c: &LateralCoefficients, g: &RollGains) -> SMatrix<f64, 3, 3> {
        // state [∫Δγ, γ, ωx], γ_cmd = 0 ⇒ Δγ = −γ.
        let probe = |i: f64, gamma: f64, p: f64| g.aileron_law(-gamma, gamma, p, 0.0, i);
        let (ki, kg, kp) = (
            probe(1.0, 0.0, 0.0),
            probe(0.0, 1.0, 0.0),
            probe(0.0, 0.0, 1.0),
        );
        #[rustfmt::skip]
        let a = SMatrix::<f64, 3, 3>::new(
            0.0,                  -1.0,                 0.0,
            0.0,                  0.0,                  1.0,
            c.mx_aileron * ki,    c.mx_aileron * kg,    c.mx_omega_x + c.mx_aileron * kp,
        );
        a
    }

    #[test]
    fn isolated_roll_loop_roots_match_39() {
        let c = aircraft().coefficients();
        let g = paper_gains(&c);
        let mut roots: Vec<_> = isolated_closed_loop(&c, &g)
            .complex_eigenvalues()
            .iter()
            .copied()
            .collect();
        roots.sort_by(|a, b| {
            b.re.partial_cmp(&a.re)
                .unwrap()
                .then(a.im.partial_cmp(&b.im).unwrap())
        });
        println!("isolated roll loop roots: {roots:?}");
        // (39): −0.286, −0.85 ± 0.527j
        assert!((roots[0].re - -0.286).abs() < 5e-4 && roots[0].im.abs() < 1e-9);
        for r in &roots[1..] {
            assert!((r.re - -0.85).abs() < 5e-4, "{r}");
            assert!((r.im.abs() - 0.527).abs() < 5e-4, "{r}");
        }
    }

    /// 30° bank capture; returns (max bank, final bank, max |β|, max |δa|) in degrees.
    fn capture(
        model: &LinearLateralModel,
        ap: &mut RollAutopilot,
        seconds: f64,
    ) -> (f64, f64, f64, f64) {
        let cmd = 30f64.to_radians();
        let mut x = LateralState::default();
        let (mut max_bank, mut max_beta, mut max_da) = (f64::MIN, 0.0f64, 0.0f64);
        let ticks = (seconds * 100.0).round() as usize;
        for _ in 0..ticks {
            // autopilot at 100 Hz, plant RK4 at 1 kHz with the command held
            let da = ap.step(cmd, x.bank_rad, x.roll_rate_rad_s, x.yaw_rate_rad_s, 0.01);
            let dr = ap.rudder_rad();
            for _ in 0..10 {
                model.step_rk4(&mut x, [da, dr], 0.001);
                max_bank = max_bank.max(x.bank_rad);
                max_beta = max_beta.max(x.sideslip_rad.abs());
            }
            max_da = max_da.max(da.abs());
        }
        (
            max_bank.to_degrees(),
            x.bank_rad.to_degrees(),
            max_beta.to_degrees(),
            max_da.to_degrees(),
        )
    }

    #[test]
    fn bank_capture_on_full_lateral_model() {
        let file = aircraft();
        let c = file.coefficients();
        // Plant: the raw eq. (15); the cross-feed is the autopilot's (20) term.
        let model = LinearLateralModel::from_coefficients(&c);
        let mut ap = RollAutopilot::new(
            paper_gains(&c),
            AileronLimits::deflection(file.surface_limits().aileron_max_rad),
        );
        let (max_bank, final_bank, max_beta, max_da) = capture(&model, &mut ap, 60.0);
        let overshoot = max_bank - 30.0;
        println!("full model: overshoot {overshoot:.4}°, final {final_bank:.5}°, max |β| {max_beta:.3}°, max |δa| {max_da:.2}°");
        assert!((0.0..=0.2).contains(&overshoot), "overshoot {overshoot}");
        assert!((final_bank - 30.0).abs() < 0.01, "final {final_bank}");
        assert!(max_da < 25.0, "the capture should stay linear");
    }

    #[test]
    fn bank_capture_on_isolated_roll_model_is_the_reference_model() {
        // Plant (23) only: γ follows 1/(T²p²+2ξTp+1); ξ = 0.85 → overshoot 0.63 % of 30° = 0.19°.
        let c = aircraft().coefficients();
        let mut iso = LinearLateralModel::from_coefficients(&c);
        for (r, col) in [(0, 2), (1, 2), (1, 3), (3, 0), (2, 1)] {
            iso.a[(r, col)] = 0.0;
        }
        let mut ap = RollAutopilot::new(paper_gains(&c), AileronLimits::deflection(1.0));
        let (max_bank, final_bank, _, _) = capture(&iso, &mut ap, 60.0);
        let ideal = 30.0 * (-std::f64::consts::PI * 0.85 / (1.0f64 - 0.85 * 0.85).sqrt()).exp();
        println!(
            "isolated model: overshoot {:.4}° (continuous 2nd order: {ideal:.4}°)",
            max_bank - 30.0
        );
        assert!((max_bank - 30.0 - ideal).abs() < 0.02);
        assert!(max_bank - 30.0 <= 0.2);
        assert!((final_bank - 30.0).abs() < 1e-3);
    }

    #[test]
    fn crossfeed_term_is_eq_20() {
        let c = aircraft().coefficients();
        let mut ap = RollAutopilot::new(paper_gains(&c), AileronLimits::deflection(1.0));
        let r = 0.01;
        let da = ap.step(0.0, 0.0, 0.0, r, 0.01);
        assert!((da - -c.mx_omega_y / c.mx_aileron * r).abs() < 1e-15);
    }

    #[test]
    fn anti_windup_freezes_integrator_in_saturation() {
        let file = aircraft();
        let c = file.coefficients();
        let model = LinearLateralModel::from_coefficients(&c);
        // 3° aileron limit: the 30° step saturates for several seconds.
        let mut ap = RollAutopilot::new(
            paper_gains(&c),
            AileronLimits::deflection(3f64.to_radians()),
        );
        let da = ap.step(30f64.to_radians(), 0.0, 0.0, 0.0, 0.01);
        assert_eq!(da.abs(), 3f64.to_radians());
        assert_eq!(
            ap.integral(),
            0.0,
            "integration must stop while pushing into the limit"
        );
        ap.reset();
        let (max_bank, final_bank, _, _) = capture(&model, &mut ap, 120.0);
        println!(
            "3° aileron limit: overshoot {:.3}°, final {final_bank:.4}°",
            max_bank - 30.0
        );
        assert!(max_bank - 30.0 < 1.0);
        assert!((final_bank - 30.0).abs() < 0.01);
    }

    #[test]
    fn rate_limit_and_determinism() {
        let file = aircraft();
        let c = file.coefficients();
        let model = LinearLateralModel::from_coefficients(&c);
        let limits = AileronLimits::from(&file.surface_limits());
        let mut a = RollAutopilot::new(paper_gains(&c), limits);
        let first = a.step(30f64.to_radians(), 0.0, 0.0, 0.0, 0.01);
        // The unlimited first command is ~20°; the rate limit allows 0.4° in 10 ms.
        assert!(
            (first.abs() - limits.rate_max_rad_s * 0.01).abs() < 1e-15,
            "{first}"
        );
        a.reset();
        let mut b = a.clone();
        let ra = capture(&model, &mut a, 40.0);
        let rb = capture(&model, &mut b, 40.0);
        assert_eq!(ra.0.to_bits(), rb.0.to_bits());
        assert_eq!(a.hold().to_bits(), b.hold().to_bits());
        println!("with 40°/s rate limit: overshoot {:.4}°", ra.0 - 30.0);
        assert!((ra.1 - 30.0).abs() < 0.05);
        a.reset();
        assert_eq!((a.hold(), a.integral()), (0.0, 0.0));
    }

    #[test]
    fn step_full_with_and_without_sideslip_loop() {
        use crate::algo::sideslip::{RudderLimits, SideslipGains};
        let file = aircraft();
        let c = file.coefficients();
        let mut plain = RollAutopilot::new(paper_gains(&c), AileronLimits::deflection(1.0));
        plain.set_rudder_trim(0.01);
        let mut reference = plain.clone();
        let (da, dr) = plain.step_full(0.3, 0.1, 0.02, 0.01, 0.005, 0.01);
        assert_eq!(da, reference.step(0.3, 0.1, 0.02, 0.01, 0.01));
        assert_eq!((dr, plain.rudder_rad()), (0.01, 0.01));

        let sg = SideslipGains::design(&c, 1.5, 0.85, 2.0).unwrap();
        let mut lp = SideslipLoop::new(sg, RudderLimits::deflection(0.4));
        lp.set_trim(0.01);
        let mut ap = RollAutopilot::new(paper_gains(&c), AileronLimits::deflection(1.0))
            .with_sideslip(SideslipLoop::new(sg, RudderLimits::deflection(0.4)));
        ap.set_rudder_trim(0.01);
        let (da2, dr2) = ap.step_full(0.3, 0.1, 0.02, 0.01, 0.005, 0.01);
        assert_eq!(da2, da, "the aileron channel is unchanged");
        assert_eq!(dr2, lp.step_with_roll_rate(0.005, 0.01, 0.1, 0.02, 0.01));
        assert_eq!(ap.rudder_rad(), dr2);
        assert_eq!(ap.sideslip_loop().unwrap().integral(), lp.integral());
        ap.reset();
        assert_eq!(ap.rudder_rad(), 0.0);
        assert_eq!(ap.sideslip_loop().unwrap().integral(), 0.0);
    }

    #[test]
    fn design_rejects_bad_inputs() {
        let c = aircraft().coefficients();
        assert!(matches!(
            RollGains::design(&c, 0.0, 0.85, 3.5),
            Err(RollDesignError::NotPositive {
                name: "t_gamma",
                ..
            })
        ));
        assert!(matches!(
            RollGains::design(&c, 1.0, f64::NAN, 3.5),
            Err(RollDesignError::NotPositive { .. })
        ));
        let mut c0 = c;
        c0.mx_aileron = 0.0;
        assert!(matches!(
            RollGains::design(&c0, 1.0, 0.85, 3.5),
            Err(RollDesignError::NoAileronAuthority(_))
        ));
    }
}
