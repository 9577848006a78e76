//! Nonlinear lateral dynamics of the heavy transport: Kulikov's eq. (2) with the kinematics of
//! (4) and the aerodynamics of (7)–(8) (`docs/papers.md`, paper 4; equation numbers are the
//! paper's). The linear model (15) of [`crate::sim::aircraft`] is its linearisation about a
//! steady turn (5); this module is the plant the closed-loop autopilot is checked on when the
//! angles are not small (a 30° bank: sin 30° is 4.5 % below 30° in radians).
//!
//! # Equations
//!
//! State `x = [γ, ωx, ωy, β, ψ, ϑ]` (total values, not increments), input `u = [δa, δr]`:
//!
//! ```text
//! γ̇  = ωx − tgϑ·(ωy cosγ − ωz sinγ)                                          (2)/(4)
//! ω̇x = M̄x^β β + M̄x^ωx ωx + M̄x^ωy ωy + M̄x^δa δa + M̄x^δr δr                       (7)
//! ω̇y = M̄y^β β + M̄y^ωx ωx + M̄y^ωy ωy + M̄y^δr δr                                  (7)
//! β̇  = ωy + (g/V)·n_z cosβ + (g/V)·[(sinϑ − n_x) sinβ + cosϑ sinγ cosβ]          (2), α = 0
//!      (g/V)·n_z = c_z qS/(mV) = Z̄^β β + Z̄^ωy ωy + Z̄^δr δr                       (8)
//! ψ̇  = (ωy cosγ − ωz sinγ)/cosϑ                                                  (Euler)
//! ϑ̇  = ωy sinγ + ωz cosγ                              (third line of (4); see PitchChannel)
//! ```
//!
//! with the bar coefficients of (13) (they are just the dimensional factors of (7)/(8) at
//! constant V and ρ; only the gravity/kinematic ones, Z̄^γ and Γ̄^ωy, are replaced by the full
//! trigonometry above).
//!
//! # Modelling decisions (and departures from the printed paper)
//!
//! * **α = 0.** The paper's (4) sets sinα ≈ 0, cosα ≈ 1 ("small angles of attack for
//!   low-manoeuvrability aircraft"); we keep that (so β̇ has no ωx sinα term and n_y drops out),
//!   but we do *not* take its sinβ ≈ β, cosβ ≈ 1, sin(γ0 + Δγ) ≈ … simplifications: β and γ
//!   enter through their full sin/cos as in (2).
//! * **Constant speed, n_x = sinϑ0.** As (5) states for V0 = const. With ϑ ≡ ϑ0 the
//!   `(sinϑ − n_x) sinβ` term of (2) then vanishes identically; it survives only in the
//!   [`PitchChannel::Free`] mode.
//! * **Aerodynamics linear in the derivatives.** (7)/(8) are the paper's first-order Taylor
//!   expansions and that is all the aircraft file contains; we evaluate them with the *total*
//!   body rates (trajectory + rotational, as the paper does for the trim (9)).
//! * **No inertial cross-coupling.** (2) writes ω̇x = Mx/Jx, ω̇y = My/Jy (principal axes); the
//!   rigid-body terms (Jy − Jz)ωyωz/Jx, (Jz − Jx)ωzωx/Jy are dropped, as in the paper (J_z is not
//!   even in the file). In the 30° turn |ωy ωz| ≈ 1.4·10⁻³ rad²/s²; with J_z ≈ Jx + Jy it would
//!   add ≈ 4·10⁻³ rad/s² to ω̇x — absorbed by the astatic roll loop as a trim change.
//! * **Longitudinal motion.** The paper keeps "ϑ = ϑ0, ωz = ωz0" constant, which is consistent
//!   with the third line of (4) only in the reference turn. For a manoeuvre (wings level → 30°)
//!   something must give; [`PitchChannel`] offers the three readings. The default
//!   [`PitchChannel::Held`] assumes an ideal pitch channel holding ϑ ≡ ϑ0, so ϑ̇ = 0 defines the
//!   pitch rate ωz = −ωy tgγ (the pull of a level turn). At ϑ0 = 0 — the example aircraft's
//!   condition — all three readings give γ̇ = ωx and identical lateral motion. At ϑ0 ≠ 0 only
//!   [`PitchChannel::Frozen`] (ωz ≡ ωz0, ϑ ≡ ϑ0, the paper's literal assumption) linearises
//!   exactly to (15) with the derived `Γ̄^ωy = −tgϑ0 cosγ0` (tested); `Held` linearises to
//!   `Γ = −tgϑ0/cosγ0` plus a `−tgϑ0 ωy0 sinγ0/cos²γ0` bank term.
//! * **Heading ψ** is integrated for information only (nothing depends on it); its sign is the
//!   paper's: ψ > 0 to the left, so a right turn has ψ̇ = −g tgγ/V.

use crate::sim::aircraft::{
    turn_trim, AircraftFile, FlightCondition, LateralCoefficients, LateralState, STANDARD_GRAVITY,
};

/// How the (constant, by the paper's assumption) longitudinal motion is closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum PitchChannel {
    /// ϑ ≡ ϑ0 held by an ideal pitch channel: ωz = −ωy tgγ (ϑ̇ = 0 in (4)). Default.
    #[default]
    Held,
    /// ϑ ≡ ϑ0 and ωz ≡ ωz0 of the reference turn: the paper's assumption for (11)–(14),
    /// the third line of (4) ignored. Linearises exactly to (15).
    Frozen,
    /// ωz ≡ ωz0 and ϑ integrated by the third line of (4) (no pitch control at all).
    Free,
}

/// State of the nonlinear plant: total values (rad, rad/s), not increments.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NonlinearState {
    pub bank_rad: f64,
    pub roll_rate_rad_s: f64,
    pub yaw_rate_rad_s: f64,
    pub sideslip_rad: f64,
    /// ψ, positive to the left (informational).
    pub heading_rad: f64,
    /// ϑ; constant except in [`PitchChannel::Free`].
    pub pitch_rad: f64,
}

impl NonlinearState {
    /// `[γ, ωx, ωy, β, ψ, ϑ]`.
    pub fn to_array(self) -> [f64; 6] {
        [
            self.bank_rad,
            self.roll_rate_rad_s,
            self.yaw_rate_rad_s,
            self.sideslip_rad,
            self.heading_rad,
            self.pitch_rad,
        ]
    }

    pub fn from_array(x: [f64; 6]) -> Self {
        NonlinearState {
            bank_rad: x[0],
            roll_rate_rad_s: x[1],
            yaw_rate_rad_s: x[2],
            sideslip_rad: x[3],
            heading_rad: x[4],
            pitch_rad: x[5],
        }
    }

    /// The four lateral variables as totals, `[γ, ωx, ωy, β]` (what the sensors measure).
    pub fn lateral(&self) -> LateralState {
        LateralState {
            bank_rad: self.bank_rad,
            roll_rate_rad_s: self.roll_rate_rad_s,
            yaw_rate_rad_s: self.yaw_rate_rad_s,
            sideslip_rad: self.sideslip_rad,
        }
    }
}

/// A steady turn (5) of the nonlinear plant, self-consistent in n_z0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TurnTrim {
    pub bank_rad: f64,
    pub pitch_rad: f64,
    /// ω_y0, ω_z0, ω_x0 of (6), rad/s.
    pub omega_y0: f64,
    pub omega_z0: f64,
    pub omega_x0: f64,
    /// n_z0 of (8) at β = 0 (consistent with δr0: (6) needs n_z0, (8) gives it back).
    pub n_z0: f64,
    /// δa0, δr0 (rad): (9) for the rudder, the roll-moment balance for the aileron.
    pub aileron0: f64,
    pub rudder0: f64,
}

/// The nonlinear lateral plant at constant V, ρ and (by default) ϑ0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NonlinearLateralModel {
    /// Dimensional aerodynamic factors of (7)/(8) (the gravity entries are not used).
    coeffs: LateralCoefficients,
    g_over_v: f64,
    pitch0: f64,
    /// n_x = sinϑ0 (constant speed, (5)).
    n_x: f64,
    pitch_channel: PitchChannel,
    /// The reference turn at the condition's bank (straight flight for γ0 = 0).
    reference: TurnTrim,
}

impl NonlinearLateralModel {
    /// The plant of `file` at `cond` (V, ρ, ϑ0; `cond.bank_rad` is the bank of the reference
    /// turn used by [`Self::reference`] and [`Self::to_lateral`]), default [`PitchChannel::Held`].
    pub fn new(file: &AircraftFile, cond: &FlightCondition) -> Self {
        let coeffs = LateralCoefficients::at(file, cond);
        let mut m = NonlinearLateralModel {
            coeffs,
            g_over_v: STANDARD_GRAVITY / cond.speed_m_s,
            pitch0: cond.pitch_rad,
            n_x: cond.pitch_rad.sin(),
            pitch_channel: PitchChannel::Held,
            reference: TurnTrim {
                bank_rad: 0.0,
                pitch_rad: cond.pitch_rad,
                omega_y0: 0.0,
                omega_z0: 0.0,
                omega_x0: 0.0,
                n_z0: 0.0,
                aileron0: 0.0,
                rudder0: 0.0,
            },
        };
        m.reference = m.turn_trim(cond.bank_rad);
        m
    }

    /// The same plant with another longitudinal closure.
    pub fn with_pitch_channel(mut self, pitch_channel: PitchChannel) -> Self {
        self.pitch_channel = pitch_channel;
        self
    }

    pub fn pitch_channel(&self) -> PitchChannel {
        self.pitch_channel
    }

    /// The bar coefficients (13) at this condition (for the linear model / the laws).
    pub fn coefficients(&self) -> &LateralCoefficients {
        &self.coeffs
    }

    /// The reference turn (at the condition's bank).
    pub fn reference(&self) -> &TurnTrim {
        &self.reference
    }

    /// Steady turn at `bank_rad` and ϑ0: (6) with n_z0 iterated to agree with (8) at the trim
    /// rudder (9). n_z0 is tiny (−0.000376 in the example), the fixed point converges in a few
    /// iterations; 20 are done.
    pub fn turn_trim(&self, bank_rad: f64) -> TurnTrim {
        let c = &self.coeffs;
        let v = c.speed_m_s;
        let mut n_z0 = 0.0;
        let (mut wy, mut wz, mut wx, mut da, mut dr) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for _ in 0..20 {
            (wy, wz, wx) = turn_trim(STANDARD_GRAVITY, v, self.pitch0, bank_rad, n_z0);
            (da, dr) = c.control_trim(wy, wx);
            n_z0 = c.trim_side_load_factor(wy, dr);
        }
        TurnTrim {
            bank_rad,
            pitch_rad: self.pitch0,
            omega_y0: wy,
            omega_z0: wz,
            omega_x0: wx,
            n_z0,
            aileron0: da,
            rudder0: dr,
        }
    }

    /// The plant state of a trim (β = 0, ψ = 0).
    pub fn trim_state(trim: &TurnTrim) -> NonlinearState {
        NonlinearState {
            bank_rad: trim.bank_rad,
            roll_rate_rad_s: trim.omega_x0,
            yaw_rate_rad_s: trim.omega_y0,
            sideslip_rad: 0.0,
            heading_rad: 0.0,
            pitch_rad: trim.pitch_rad,
        }
    }

    /// Increments about the reference turn, the state of (11)/(15):
    /// `[γ − γ0, ωx − ωx0, ωy − ωy0, β]`.
    pub fn to_lateral(&self, x: &NonlinearState) -> LateralState {
        let r = &self.reference;
        LateralState {
            bank_rad: x.bank_rad - r.bank_rad,
            roll_rate_rad_s: x.roll_rate_rad_s - r.omega_x0,
            yaw_rate_rad_s: x.yaw_rate_rad_s - r.omega_y0,
            sideslip_rad: x.sideslip_rad,
        }
    }

    /// Inverse of [`Self::to_lateral`] (ψ = 0, ϑ = ϑ0).
    pub fn from_lateral(&self, dx: &LateralState) -> NonlinearState {
        let r = &self.reference;
        NonlinearState {
            bank_rad: r.bank_rad + dx.bank_rad,
            roll_rate_rad_s: r.omega_x0 + dx.roll_rate_rad_s,
            yaw_rate_rad_s: r.omega_y0 + dx.yaw_rate_rad_s,
            sideslip_rad: dx.sideslip_rad,
            heading_rad: 0.0,
            pitch_rad: self.pitch0,
        }
    }

    /// Pitch rate ωz used by the kinematics at state `x` (see [`PitchChannel`]).
    pub fn pitch_rate(&self, x: &NonlinearState) -> f64 {
        self.omega_z(x.bank_rad, x.yaw_rate_rad_s)
    }

    fn omega_z(&self, bank: f64, yaw_rate: f64) -> f64 {
        match self.pitch_channel {
            PitchChannel::Held => -yaw_rate * bank.tan(),
            PitchChannel::Frozen | PitchChannel::Free => self.reference.omega_z0,
        }
    }

    /// Side load factor n_z of (8) (body z, positive right).
    pub fn side_load_factor(&self, x: &NonlinearState, u: [f64; 2]) -> f64 {
        let c = &self.coeffs;
        (c.z_beta * x.sideslip_rad + c.z_omega_y * x.yaw_rate_rad_s + c.z_rudder * u[1])
            / self.g_over_v
    }

    /// ẋ for `x = [γ, ωx, ωy, β, ψ, ϑ]`, `u = [δa, δr]` (rad).
    pub fn derivative(&self, x: &[f64; 6], u: [f64; 2]) -> [f64; 6] {
        let c = &self.coeffs;
        let [gam, wx, wy, beta, _psi, th] = *x;
        let [da, dr] = u;
        let theta = match self.pitch_channel {
            PitchChannel::Free => th,
            PitchChannel::Held | PitchChannel::Frozen => self.pitch0,
        };
        let wz = self.omega_z(gam, wy);
        let (sg, cg) = gam.sin_cos();
        let (sb, cb) = beta.sin_cos();
        let (st, ct) = theta.sin_cos();
        let yaw_in_plane = wy * cg - wz * sg;
        let gam_dot = wx - st / ct * yaw_in_plane;
        let wx_dot = c.mx_beta * beta
            + c.mx_omega_x * wx
            + c.mx_omega_y * wy
            + c.mx_aileron * da
            + c.mx_rudder * dr;
        let wy_dot = c.my_beta * beta + c.my_omega_x * wx + c.my_omega_y * wy + c.my_rudder * dr;
        let side = c.z_beta * beta + c.z_omega_y * wy + c.z_rudder * dr; // (g/V)·n_z
        let beta_dot = wy + side * cb + self.g_over_v * ((st - self.n_x) * sb + ct * sg * cb);
        let psi_dot = yaw_in_plane / ct;
        let th_dot = match self.pitch_channel {
            PitchChannel::Free => wy * sg + wz * cg,
            PitchChannel::Held | PitchChannel::Frozen => 0.0,
        };
        [gam_dot, wx_dot, wy_dot, beta_dot, psi_dot, th_dot]
    }

    /// One classical RK4 step of length `dt`, `u = [δa, δr]` (rad) held over the step.
    /// Fixed-size arrays only: no allocation.
    pub fn step_rk4(&self, x: &mut NonlinearState, u: [f64; 2], dt: f64) {
        let s = x.to_array();
        let add = |a: &[f64; 6], k: &[f64; 6], h: f64| {
            let mut r = *a;
            for i in 0..6 {
                r[i] += k[i] * h;
            }
            r
        };
        let k1 = self.derivative(&s, u);
        let k2 = self.derivative(&add(&s, &k1, 0.5 * dt), u);
        let k3 = self.derivative(&add(&s, &k2, 0.5 * dt), u);
        let k4 = self.derivative(&add(&s, &k3, dt), u);
        let mut n = s;
        for i in 0..6 {
            n[i] += (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) * (dt / 6.0);
        }
        *x = NonlinearState::from_array(n);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::aircraft::LinearLateralModel;

    fn aircraft() -> AircraftFile {
        crate::sim::aircraft::test_aircraft()
    }

    fn turn_condition(file: &AircraftFile) -> FlightCondition {
        FlightCondition {
            speed_m_s: 100.0,
            air_density_kg_m3: file.flight.air_density_kg_m3,
            pitch_rad: 8f64.to_radians(),
            bank_rad: 30f64.to_radians(),
        }
    }

    /// Runs linear (15) and nonlinear plants side by side from the same reference with an
    /// aileron pulse; returns the worst error of each lateral variable relative to its peak.
    fn compare(model: &NonlinearLateralModel, pulse_deg: f64) -> [f64; 4] {
        let lin = LinearLateralModel::from_coefficients(&LateralCoefficients {
            // Z̄^γ, Γ̄^ωy of (13) at the model's condition; the rest is shared.
            ..*model.coefficients()
        });
        let r = *model.reference();
        let mut xn = NonlinearLateralModel::trim_state(&r);
        let mut xl = LateralState::default();
        let (mut err, mut peak) = ([0.0f64; 4], [0.0f64; 4]);
        let dt = 1e-3;
        for k in 0..10_000 {
            let t = k as f64 * dt;
            let da = if t < 1.0 { pulse_deg.to_radians() } else { 0.0 };
            model.step_rk4(&mut xn, [r.aileron0 + da, r.rudder0], dt);
            lin.step_rk4(&mut xl, [da, 0.0], dt);
            let dn = model.to_lateral(&xn).to_array();
            let dl = xl.to_array();
            for i in 0..4 {
                err[i] = err[i].max((dn[i] - dl[i]).abs());
                peak[i] = peak[i].max(dl[i].abs());
            }
        }
        let mut rel = [0.0; 4];
        for i in 0..4 {
            rel[i] = err[i] / peak[i];
        }
        rel
    }

    #[test]
    fn small_pulse_from_straight_flight_agrees_with_linear_15() {
        let file = aircraft();
        let model = NonlinearLateralModel::new(&file, &file.flight_condition());
        for ch in [PitchChannel::Held, PitchChannel::Frozen, PitchChannel::Free] {
            let rel = compare(&model.with_pitch_channel(ch), 0.5);
            println!(
                "0.5° aileron pulse, straight flight, {ch:?}: relative errors γ ωx ωy β = {rel:?}"
            );
            for e in rel {
                assert!(e < 0.02, "{e}");
            }
        }
    }

    #[test]
    fn small_pulse_in_the_turn_agrees_with_linear_15_using_the_derived_gamma_bar() {
        // About the paper's 30°/8° turn the Frozen reading is exactly what (14) linearises; the
        // linear model uses Γ̄^ωy = −tgϑ0 cosγ0 (derived) — with the printed
        // g/V sinϑ0 sinγ0 cosγ0 the γ trajectory would be off by far more than 2 %.
        let file = aircraft();
        let model = NonlinearLateralModel::new(&file, &turn_condition(&file))
            .with_pitch_channel(PitchChannel::Frozen);
        let rel = compare(&model, 0.5);
        println!("0.5° aileron pulse in the 30° turn, Frozen: {rel:?}");
        for e in rel {
            assert!(e < 0.02, "{e}");
        }
        // Printed Γ̄^ωy: show it fails.
        let mut c = *model.coefficients();
        let (th, g) = (8f64.to_radians(), 30f64.to_radians());
        c.gamma_omega_y = STANDARD_GRAVITY / 100.0 * th.sin() * g.sin() * g.cos();
        let lin = LinearLateralModel::from_coefficients(&c);
        let r = *model.reference();
        let (mut xn, mut xl) = (
            NonlinearLateralModel::trim_state(&r),
            LateralState::default(),
        );
        let (mut err, mut peak) = (0.0f64, 0.0f64);
        for k in 0..10_000 {
            let da = if k < 1000 { 0.5f64.to_radians() } else { 0.0 };
            model.step_rk4(&mut xn, [r.aileron0 + da, r.rudder0], 1e-3);
            lin.step_rk4(&mut xl, [da, 0.0], 1e-3);
            err = err.max((model.to_lateral(&xn).bank_rad - xl.bank_rad).abs());
            peak = peak.max(xl.bank_rad.abs());
        }
        println!("with the printed Γ̄^ωy: relative γ error {:.3}", err / peak);
        assert!(err / peak > 0.05);
    }

    #[test]
    fn steady_coordinated_30_deg_turn_is_held() {
        let file = aircraft();
        let model = NonlinearLateralModel::new(&file, &turn_condition(&file));
        let r = *model.reference();
        println!(
            "trim: wy0 {:.4}°/s wz0 {:.4}°/s wx0 {:.4}°/s nz0 {:.6} dr0 {:.4}° da0 {:.4}°",
            r.omega_y0.to_degrees(),
            r.omega_z0.to_degrees(),
            r.omega_x0.to_degrees(),
            r.n_z0,
            r.rudder0.to_degrees(),
            r.aileron0.to_degrees()
        );
        assert!((r.omega_y0.to_degrees() - -2.78).abs() < 0.005);
        assert!((r.omega_z0.to_degrees() - 1.605).abs() < 0.0005);
        assert!((r.omega_x0.to_degrees() - -0.45).abs() < 0.005);
        assert!((r.n_z0 - -0.000376).abs() < 2e-6);
        assert!((r.rudder0.to_degrees() - 1.068).abs() < 0.002);
        for ch in [PitchChannel::Held, PitchChannel::Frozen, PitchChannel::Free] {
            let m = model.with_pitch_channel(ch);
            let x0 = NonlinearLateralModel::trim_state(&r);
            assert!((m.pitch_rate(&x0) - r.omega_z0).abs() < 1e-15);
            let d = m.derivative(&x0.to_array(), [r.aileron0, r.rudder0]);
            for v in &d[..4] {
                assert!(v.abs() < 1e-15, "{ch:?}: derivative {d:?}");
            }
            let mut x = x0;
            for _ in 0..60_000 {
                m.step_rk4(&mut x, [r.aileron0, r.rudder0], 1e-3);
            }
            let (a, b) = (x.lateral().to_array(), x0.lateral().to_array());
            for i in 0..4 {
                assert!((a[i] - b[i]).abs() < 1e-9, "{ch:?} drifted: {a:?} vs {b:?}");
            }
            assert!((x.pitch_rad - x0.pitch_rad).abs() < 1e-9);
            // ψ̇ = (ωy0 cosγ − ωz0 sinγ)/cosϑ = ωy0/(cosγ cosϑ) = −(g/V) tgγ·(1 + n_z0/(cosϑ sinγ)):
            // the standard turn rate g·tgγ/V (to the right, ψ > 0 left) to within n_z0.
            let psi_rate = x.heading_rad / 60.0;
            let want = -STANDARD_GRAVITY * 30f64.to_radians().tan() / 100.0;
            assert!((psi_rate / want - 1.0).abs() < 2e-3, "{psi_rate} vs {want}");
        }
    }

    #[test]
    fn step_is_deterministic_and_converges() {
        let file = aircraft();
        let model = NonlinearLateralModel::new(&file, &file.flight_condition());
        let run = |dt: f64| {
            let mut x = NonlinearState {
                roll_rate_rad_s: 0.2,
                sideslip_rad: 0.05,
                ..Default::default()
            };
            for _ in 0..(5.0 / dt).round() as usize {
                model.step_rk4(&mut x, [0.05, -0.02], dt);
            }
            x
        };
        let (a, b) = (run(1e-3), run(1e-4));
        for (p, q) in a.to_array().iter().zip(b.to_array()) {
            assert!((p - q).abs() < 1e-9, "{p} vs {q}");
        }
        assert_eq!(run(1e-3), a);
    }
}
