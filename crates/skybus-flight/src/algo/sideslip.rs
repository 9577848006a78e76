//! Astatic zero-sideslip rudder loop of Kulikov (`docs/papers.md`, paper 4), eq. (40)–(52).
//!
//! Design by modal control. The isolated yaw motion (40), here with the `1 + Z̄^ωy` of (15)
//! kept (the paper drops it, (22)):
//!
//! ```text
//! ω̇y = M̄y^ωy ωy + M̄y^β β + M̄y^δr δr
//! β̇  = (1 + Z̄^ωy) ωy + Z̄^β β + Z̄^δr δr                                        (40)
//! ```
//!
//! is closed by the PI(D) law (42), scaled by the *yaw* effectiveness of the rudder:
//!
//! ```text
//! δr = −(1/M̄y^δr)·[ μ_ωy ωy + η_β β + η_βи ∫β dt ]                               (42)
//! ```
//!
//! giving, with `k* = Z̄^δr/M̄y^δr`, `w = 1 + Z̄^ωy`, `e = M̄y^ωy`, `f = M̄y^β`, `z = Z̄^β`,
//! state `[ωy, β, ∫β]`, the closed matrix (43)
//!
//! ```text
//! | e − μ      f − η_β      −η_βи   |
//! | w − μk*    z − η_β k*   −η_βи k* |
//! | 0          1             0       |
//! ```
//!
//! whose characteristic polynomial (44, re-derived with sympy) is
//!
//! ```text
//! p³ + (μ + η_β k* − e − z) p²
//!    + (ez − fw + μ(fk* − z) + η_β(w − ek*) + η_βи k*) p
//!    + η_βи (w − ek*).
//! ```
//!
//! It is *linear* in (μ, η_β, η_βи) (the μ·η_β products cancel), so equating it with the desired
//! polynomial (41)/(45) `p³ + k_β̇ p² + k_β p + k_βи`,
//! `k_β̇ = (T + 2ξT_и)/(T T_и)`, `k_β = (T_и + 2ξT)/(T² T_и)`, `k_βи = 1/(T² T_и)`, gives (46):
//!
//! ```text
//! η_βи = k_βи / (w − ek*)
//! η_β  = [k_β − ez + fw − k* η_βи − (fk* − z)(k_β̇ + e + z)] / (w − ek* + zk* − fk*²)
//! μ_ωy = k_β̇ + e + z − k* η_β
//! ```
//!
//! For w = 1 the μ_ωy and η_β above equal the printed (46) identically (checked numerically in
//! the tests).
//!
//! **Decoupling from the roll channel (49)–(50), sign corrected.** In a turn the gravity term
//! Z̄^γ γ of the β̇ equation of (15) must be balanced by the trajectory yaw rate, so at β = 0 the
//! steady yaw rate is *negative* for positive bank: with β̇ = 0, ω̇y = 0 (rudder holding the yaw
//! damping moment, eq. 9) one gets `ωy_turn = −κ γ`, `κ = Z̄^γ/(w − ek*)` (≈ Z̄^γ; equal to it when
//! Z̄^ωy = Z̄^δr = 0). The yaw damper must act on the deviation from this rate only:
//!
//! ```text
//! Δ*ωy = ωy + κ γ        (printed (49): ωy − Z̄^γ γ, wrong sign)
//! δr = −(1/M̄y^δr)·[ μ Δ*ωy + η_β β + η_βи ∫β dt ]                                 (50)
//! ```
//!
//! With the printed sign the damper doubles the turn-rate error instead of removing it: the full
//! loop's roots move to −0.27 ± 0.11j, … and β reaches degrees. The printed 6th-order matrix (51)
//! (`+μZ̄^γ` in the ωy row, `−Z̄^γ(1 − μ*)` in the β row) is in fact the one of the *corrected* law
//! (F = pI − A_closed); only (49)/(50) carry the sign error.
//!
//! **Full decoupling (option, not in the paper).** [`Decoupling::TurnRate`] (the paper's (50))
//! leaves β ≈ 0.59° in the 30° capture on the example aircraft (paper's own aircraft: 0.36°).
//! [`Decoupling::Full`] makes the (Δ*ωy, β, ∫β) dynamics exactly (43) also during the roll, by
//! adding the rudder feed-forward that cancels the remaining bank/roll inputs of Δ*ω̇y:
//!
//! ```text
//! Δ*ω̇y = ω̇y + κ(ωx + Γ̄^ωy ωy) = … + (M̄y^ωx + κ) ωx + κΓ̄^ωy ωy − M̄y^ωy κ γ + M̄y^δr δr
//! δr_ff = −(1/M̄y^δr)·[ (M̄y^ωx + κ) ωx + κ Γ̄^ωy ωy − M̄y^ωy κ γ ]
//! ```
//!
//! The γ term is the turn trim rudder of (9) (δr0 = −M̄y^ωy ωy0/M̄y^δr with ωy0 = −κγ), the ωx term
//! the rate of change of the turn rate plus the adverse-yaw cross-feed (the yaw analogue of (20)).
//! What is left in β̇ is −k*·(ff moment), i.e. ~2 % side-force leakage; β stays ≈ 0.01°.
//! κ ignores Γ̄^ωy (zero at ϑ0 = 0, the example condition).
//!
//! Discrete implementation (as the roll autopilot): forward-Euler integrator at the loop rate,
//! output held between steps, deflection limit and optional rate limit, conditional integration
//! (the integrator is frozen while the output is limited and integrating would push it further).
//! A non-finite measurement or `dt` holds the last output and the integrator.

use crate::sim::aircraft::{LateralCoefficients, SurfaceLimits};

/// Why a sideslip-loop design was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SideslipDesignError {
    #[error("sideslip loop design: `{name}` = {value} must be positive and finite")]
    NotPositive { name: &'static str, value: f64 },
    #[error(
        "sideslip loop design: rudder yaw effectiveness M̄y^δr = {0} must be nonzero and finite"
    )]
    NoRudderAuthority(f64),
    #[error("sideslip loop design: coefficient `{name}` = {value} is not finite")]
    NonFinite { name: &'static str, value: f64 },
    /// The gains → polynomial map (44) is singular: the roots cannot be placed.
    #[error(
        "sideslip loop design: `{name}` = {value} is zero, the roots of (41) cannot be placed"
    )]
    Singular { name: &'static str, value: f64 },
}

/// Desired dynamics of the closed sideslip loop, eq. (41)/(47).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideslipDynamics {
    /// T_β, s.
    pub t_beta: f64,
    /// ξ_β.
    pub xi_beta: f64,
    /// T_βи, s — time constant of the integral root.
    pub t_beta_int: f64,
}

/// Which bank/roll signals the rudder law uses to stay out of the way of a turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Decoupling {
    /// Law (42) as designed on the isolated yaw motion: the damper fights every yaw rate,
    /// including the turn rate.
    None,
    /// Law (50) with the corrected sign of (49): the damper acts on ωy + κγ.
    #[default]
    TurnRate,
    /// (50) plus the rudder feed-forward of the turn trim and the roll-rate terms (module doc).
    Full,
}

/// Gains of the astatic zero-sideslip law (42)/(50).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SideslipGains {
    pub dynamics: SideslipDynamics,
    /// k_β̇ = (T + 2ξT_и)/(T T_и), 1/s (45).
    pub k_beta_rate: f64,
    /// k_β = (T_и + 2ξT)/(T² T_и), 1/s² (45).
    pub k_beta: f64,
    /// k_βи = 1/(T² T_и), 1/s³ (45).
    pub k_beta_int_desired: f64,
    /// μ_ωy, 1/s — yaw damper gain (46).
    pub mu_omega_y: f64,
    /// η_β, 1/s² — sideslip gain (46).
    pub eta_beta: f64,
    /// η_βи, 1/s³ — gain on ∫β (46).
    pub eta_beta_int: f64,
    /// M̄y^δr, 1/s² — the law is scaled by its inverse.
    pub rudder_effectiveness: f64,
    /// k* = Z̄^δr/M̄y^δr, s (44).
    pub k_star: f64,
    /// κ = Z̄^γ/(1 + Z̄^ωy − k* M̄y^ωy), 1/s: steady turn yaw rate is −κγ (49, sign corrected).
    pub turn_rate_gain: f64,
    /// M̄y^ωx + κ, 1/s — roll-rate feed-forward moment ([`Decoupling::Full`]).
    pub ff_roll_rate: f64,
    /// κ·Γ̄^ωy, 1/s — yaw-rate feed-forward moment ([`Decoupling::Full`]).
    pub ff_yaw_rate: f64,
    /// −M̄y^ωy·κ, 1/s² — bank (turn-trim) feed-forward moment ([`Decoupling::Full`]).
    pub ff_bank: f64,
    pub decoupling: Decoupling,
}

impl SideslipGains {
    /// Gains for the aircraft `coeffs` and the desired dynamics (T_β, ξ_β, T_βи) of (41), with
    /// the paper's decoupling (50) ([`Decoupling::TurnRate`]).
    pub fn design(
        coeffs: &LateralCoefficients,
        t_beta: f64,
        xi_beta: f64,
        t_beta_int: f64,
    ) -> Result<Self, SideslipDesignError> {
        for (name, value) in [
            ("t_beta", t_beta),
            ("xi_beta", xi_beta),
            ("t_beta_int", t_beta_int),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(SideslipDesignError::NotPositive { name, value });
            }
        }
        let mydr = coeffs.my_rudder;
        if !(mydr.is_finite() && mydr != 0.0) {
            return Err(SideslipDesignError::NoRudderAuthority(mydr));
        }
        for (name, value) in [
            ("my_omega_y", coeffs.my_omega_y),
            ("my_beta", coeffs.my_beta),
            ("my_omega_x", coeffs.my_omega_x),
            ("z_beta", coeffs.z_beta),
            ("z_omega_y", coeffs.z_omega_y),
            ("z_rudder", coeffs.z_rudder),
            ("z_gamma", coeffs.z_gamma),
            ("gamma_omega_y", coeffs.gamma_omega_y),
        ] {
            if !value.is_finite() {
                return Err(SideslipDesignError::NonFinite { name, value });
            }
        }
        let (t, xi, ti) = (t_beta, xi_beta, t_beta_int);
        let k2 = (t + 2.0 * xi * ti) / (t * ti);
        let k1 = (ti + 2.0 * xi * t) / (t * t * ti);
        let k0 = 1.0 / (t * t * ti);

        let (e, f, z) = (coeffs.my_omega_y, coeffs.my_beta, coeffs.z_beta);
        let w = 1.0 + coeffs.z_omega_y;
        let ks = coeffs.z_rudder / mydr;
        let d0 = w - e * ks;
        let d1 = d0 + z * ks - f * ks * ks;
        for (name, value) in [
            ("1 + Z̄^ωy − k*·M̄y^ωy", d0),
            ("1 + Z̄^ωy − k*·M̄y^ωy + k*·Z̄^β − k*²·M̄y^β", d1),
        ] {
            if value == 0.0 || !value.is_finite() {
                return Err(SideslipDesignError::Singular { name, value });
            }
        }
        let eta_beta_int = k0 / d0;
        let eta_beta = (k1 - e * z + f * w - ks * eta_beta_int - (f * ks - z) * (k2 + e + z)) / d1;
        let mu_omega_y = k2 + e + z - ks * eta_beta;
        let kappa = coeffs.z_gamma / d0;
        Ok(SideslipGains {
            dynamics: SideslipDynamics {
                t_beta,
                xi_beta,
                t_beta_int,
            },
            k_beta_rate: k2,
            k_beta: k1,
            k_beta_int_desired: k0,
            mu_omega_y,
            eta_beta,
            eta_beta_int,
            rudder_effectiveness: mydr,
            k_star: ks,
            turn_rate_gain: kappa,
            ff_roll_rate: coeffs.my_omega_x + kappa,
            ff_yaw_rate: kappa * coeffs.gamma_omega_y,
            ff_bank: -e * kappa,
            decoupling: Decoupling::TurnRate,
        })
    }

    /// The same gains with another decoupling mode.
    pub fn with_decoupling(mut self, decoupling: Decoupling) -> Self {
        self.decoupling = decoupling;
        self
    }

    /// The desired closed-loop polynomial (41) divided by T²T_и: `[1, k_β̇, k_β, k_βи]` (45).
    pub fn desired_polynomial(&self) -> [f64; 4] {
        [1.0, self.k_beta_rate, self.k_beta, self.k_beta_int_desired]
    }

    /// Unsaturated rudder command (rad) of law (42)/(50) (+ feed-forward for
    /// [`Decoupling::Full`]); `integral_rad_s` is ∫β dt. `roll_rate_rad_s` is used only by
    /// [`Decoupling::Full`].
    pub fn rudder_law(
        &self,
        sideslip_rad: f64,
        yaw_rate_rad_s: f64,
        bank_rad: f64,
        roll_rate_rad_s: f64,
        integral_rad_s: f64,
    ) -> f64 {
        let yaw_rate_dev = match self.decoupling {
            Decoupling::None => yaw_rate_rad_s,
            Decoupling::TurnRate | Decoupling::Full => {
                yaw_rate_rad_s + self.turn_rate_gain * bank_rad
            }
        };
        let mut moment = self.mu_omega_y * yaw_rate_dev
            + self.eta_beta * sideslip_rad
            + self.eta_beta_int * integral_rad_s;
        if self.decoupling == Decoupling::Full {
            moment += self.ff_roll_rate * roll_rate_rad_s
                + self.ff_yaw_rate * yaw_rate_rad_s
                + self.ff_bank * bank_rad;
        }
        -moment / self.rudder_effectiveness
    }
}

/// Rudder limits enforced by the loop. `rate_max_rad_s = f64::INFINITY` disables the rate limit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RudderLimits {
    pub max_rad: f64,
    pub rate_max_rad_s: f64,
}

impl RudderLimits {
    /// Deflection limit only.
    pub fn deflection(max_rad: f64) -> Self {
        RudderLimits {
            max_rad,
            rate_max_rad_s: f64::INFINITY,
        }
    }
}

impl From<&SurfaceLimits> for RudderLimits {
    fn from(l: &SurfaceLimits) -> Self {
        RudderLimits {
            max_rad: l.rudder_max_rad,
            rate_max_rad_s: l.rudder_rate_max_rad_s,
        }
    }
}

/// The discrete zero-sideslip rudder loop. Deterministic and allocation-free.
#[derive(Debug, Clone, PartialEq)]
pub struct SideslipLoop {
    gains: SideslipGains,
    limits: RudderLimits,
    /// ∫β dt, rad·s (the paper's β_и, started at t0 by `reset`).
    pub(crate) integral: f64,
    /// Last rudder command, rad.
    pub(crate) output: f64,
    /// Constant added to the law before limiting (e.g. δr0 of eq. 9).
    trim_rad: f64,
}

impl SideslipLoop {
    pub fn new(gains: SideslipGains, limits: RudderLimits) -> Self {
        SideslipLoop {
            gains,
            limits,
            integral: 0.0,
            output: 0.0,
            trim_rad: 0.0,
        }
    }

    /// One control tick of law (50): returns the rudder command (rad). The roll rate is taken
    /// as 0, so with [`Decoupling::Full`] the ωx feed-forward is absent — use
    /// [`SideslipLoop::step_with_roll_rate`] there.
    pub fn step(&mut self, sideslip_rad: f64, yaw_rate_rad_s: f64, bank_rad: f64, dt: f64) -> f64 {
        self.step_with_roll_rate(sideslip_rad, yaw_rate_rad_s, bank_rad, 0.0, dt)
    }

    /// One control tick with all measurements. The output is limited in deflection (and rate,
    /// if set); the integrator then advances by `β·dt` (forward Euler) unless the output is
    /// limited and integrating would push it further into the limit. Non-finite inputs or
    /// `dt` hold the previous output and the integrator; `dt ≤ 0` holds the integrator.
    pub fn step_with_roll_rate(
        &mut self,
        sideslip_rad: f64,
        yaw_rate_rad_s: f64,
        bank_rad: f64,
        roll_rate_rad_s: f64,
        dt: f64,
    ) -> f64 {
        let raw = self.trim_rad
            + self.gains.rudder_law(
                sideslip_rad,
                yaw_rate_rad_s,
                bank_rad,
                roll_rate_rad_s,
                self.integral,
            );
        if !raw.is_finite() || !dt.is_finite() {
            return self.output;
        }
        let mut out = raw.clamp(-self.limits.max_rad, self.limits.max_rad);
        if self.limits.rate_max_rad_s.is_finite() && dt > 0.0 {
            let d = self.limits.rate_max_rad_s * dt;
            out = out.clamp(self.output - d, self.output + d);
        }
        // Direction in which integrating moves the raw command.
        let push = -sideslip_rad * self.gains.eta_beta_int / self.gains.rudder_effectiveness;
        let winding_up = out != raw && (raw - out) * push > 0.0;
        if !winding_up && dt > 0.0 {
            self.integral += sideslip_rad * dt;
        }
        self.output = out;
        out
    }

    /// Last rudder command (rad).
    pub fn hold(&self) -> f64 {
        self.output
    }

    /// Clear the integrator and the held output (t0 of (42); the trim is kept).
    pub fn reset(&mut self) {
        self.integral = 0.0;
        self.output = 0.0;
    }

    /// Constant rudder added to the law before limiting (e.g. δr0 of eq. 9).
    pub fn set_trim(&mut self, rudder_rad: f64) {
        self.trim_rad = rudder_rad;
    }

    pub fn trim(&self) -> f64 {
        self.trim_rad
    }

    /// ∫β dt so far, rad·s.
    pub fn integral(&self) -> f64 {
        self.integral
    }

    pub fn gains(&self) -> &SideslipGains {
        &self.gains
    }

    pub fn limits(&self) -> &RudderLimits {
        &self.limits
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::roll_autopilot::{AileronLimits, RollAutopilot, RollGains};
    use crate::sim::aircraft::{AircraftFile, LateralState, LinearLateralModel};
    use nalgebra::{Complex, SMatrix};
    use std::collections::VecDeque;

    fn aircraft() -> AircraftFile {
        crate::sim::aircraft::test_aircraft()
    }

    fn paper_gains(c: &LateralCoefficients) -> SideslipGains {
        SideslipGains::design(c, 1.5, 0.85, 2.0).unwrap() // eq. (47)
    }

    fn paper_roll_gains(c: &LateralCoefficients) -> RollGains {
        RollGains::design(c, 1.0, 0.85, 3.5).unwrap() // eq. (38)
    }

    fn sorted(mut r: Vec<Complex<f64>>) -> Vec<Complex<f64>> {
        r.sort_by(|a, b| {
            b.re.partial_cmp(&a.re)
                .unwrap()
                .then(a.im.partial_cmp(&b.im).unwrap())
        });
        r
    }

    fn roots<const N: usize>(m: SMatrix<f64, N, N>) -> Vec<Complex<f64>> {
        let d = nalgebra::DMatrix::from_column_slice(N, N, m.as_slice());
        sorted(d.complex_eigenvalues().iter().copied().collect())
    }

    /// Gain row of the rudder law over [β, ωy, γ, ωx, ∫β], probed as a black box.
    fn rudder_row(g: &SideslipGains) -> [f64; 5] {
        let mut row = [0.0; 5];
        for (i, r) in row.iter_mut().enumerate() {
            let mut v = [0.0; 5];
            v[i] = 1.0;
            *r = g.rudder_law(v[0], v[1], v[2], v[3], v[4]);
        }
        row
    }

    /// Closed isolated yaw loop (43), state [ωy, β, ∫β], from the plant (40) (with the 1 + Z̄^ωy
    /// of (15)) and the law as a black box.
    fn isolated_yaw_loop(c: &LateralCoefficients, g: &SideslipGains) -> SMatrix<f64, 3, 3> {
        let [kb, kw, _, _, ki] = rudder_row(g);
        let (m, zr) = (c.my_rudder, c.z_rudder);
        #[rustfmt::skip]
        let a = SMatrix::<f64, 3, 3>::new(
            c.my_omega_y + m * kw,        c.my_beta + m * kb,   m * ki,
            1.0 + c.z_omega_y + zr * kw,  c.z_beta + zr * kb,   zr * ki,
            0.0,                          1.0,                  0.0,
        );
        a
    }

    /// Full 6th-order closed loop (51), state [∫Δγ, γ, ωx, ωy, β, ∫β]: the one the stability
    /// monitor checks (`algo::closed_loop`), built from plant (15) and both laws.
    fn full_loop(
        c: &LateralCoefficients,
        rg: &RollGains,
        sg: &SideslipGains,
    ) -> SMatrix<f64, 6, 6> {
        crate::algo::closed_loop::full_loop_matrix(c, rg, sg)
    }

    #[test]
    fn gains_of_example_47() {
        let c = aircraft().coefficients();
        let g = paper_gains(&c);
        println!(
            "(47): mu={:.6} eta_b={:.6} eta_bi={:.6} k*={:.6} kappa={:.6} (Z^g={:.6})",
            g.mu_omega_y, g.eta_beta, g.eta_beta_int, g.k_star, g.turn_rate_gain, c.z_gamma
        );
        assert!((g.mu_omega_y - 1.3536).abs() < 5e-5);
        assert!((g.eta_beta - 0.58507).abs() < 5e-6);
        assert!((g.eta_beta_int - 0.22210).abs() < 5e-6);
        assert!((g.k_beta_int_desired - 1.0 / 4.5).abs() < 1e-15);
        assert!((g.turn_rate_gain / c.z_gamma - 1.0).abs() < 0.005);
        assert_eq!(g.decoupling, Decoupling::TurnRate);
    }

    #[test]
    fn gains_equal_printed_46_for_unit_w_except_the_integral_sign() {
        // The paper's (46) assumes β̇ = ωy + … (Z̄^ωy dropped, eq. 22).
        let mut c = aircraft().coefficients();
        c.z_omega_y = 0.0;
        let g = paper_gains(&c);
        let (e, f, z, k) = (c.my_omega_y, c.my_beta, c.z_beta, g.k_star);
        let (kd, kb, ki) = (g.k_beta_rate, g.k_beta, g.k_beta_int_desired);
        let n = (k * e - 1.0) * (k * (k * f - z + e) - 1.0);
        let mu46 = ((ki + kd * e * e + e.powi(3) + kb * e + f * e) * k * k
            + (-kb - f - 2.0 * e * e - z * e - 2.0 * kd * e) * k
            + z
            + kd
            + e)
            / n;
        let eta46 = (f * e * (z + kd + e) * k * k
            + ((-z * (z + kd) - kb - 2.0 * f) * e - ki - f * (z + kd)) * k
            + z * (z + kd)
            + kb
            + f)
            / n;
        let etai46 = ki / (k * e - 1.0);
        println!(
            "w=1: mu {} vs (46) {mu46}; eta_b {} vs {eta46}; eta_bi {} vs {etai46}",
            g.mu_omega_y, g.eta_beta, g.eta_beta_int
        );
        assert!((g.mu_omega_y - mu46).abs() < 1e-12);
        assert!((g.eta_beta - eta46).abs() < 1e-12);
        // Printed η_βи = k_βи/(k*M̄y^ωy − 1) < 0 would make the free term of (44) negative.
        assert!((g.eta_beta_int + etai46).abs() < 1e-12);
    }

    #[test]
    fn isolated_yaw_loop_roots_match_48() {
        let c = aircraft().coefficients();
        let g = paper_gains(&c);
        let roots = roots(isolated_yaw_loop(&c, &g));
        println!("isolated yaw loop roots: {roots:?}");
        // (48): −0.5, −0.567 ± 0.351j; exact −1/T_и, (−ξ ± j√(1−ξ²))/T.
        let (re, im) = (-0.85 / 1.5, (1.0f64 - 0.85 * 0.85).sqrt() / 1.5);
        assert!((roots[0].re - -0.5).abs() < 1e-9 && roots[0].im.abs() < 1e-9);
        for r in &roots[1..] {
            assert!(
                (r.re - re).abs() < 1e-9 && (r.im.abs() - im).abs() < 1e-9,
                "{r}"
            );
            assert!((r.re - -0.567).abs() < 5e-4 && (r.im.abs() - 0.351).abs() < 5e-4);
        }
    }

    #[test]
    fn design_places_roots_for_other_aircraft_and_dynamics() {
        let mut c = aircraft().coefficients();
        c.z_omega_y = 0.08;
        c.z_rudder = 0.3; // |k*| ≈ 0.5, far from the example
        c.my_beta = -1.2;
        let g = SideslipGains::design(&c, 0.7, 0.6, 1.3).unwrap();
        let roots = roots(isolated_yaw_loop(&c, &g));
        let (re, im) = (-0.6 / 0.7, (1.0f64 - 0.36).sqrt() / 0.7);
        let want = [
            Complex::new(-1.0 / 1.3, 0.0),
            Complex::new(re, -im),
            Complex::new(re, im),
        ];
        let mut want = want.to_vec();
        want.sort_by(|a, b| {
            b.re.partial_cmp(&a.re)
                .unwrap()
                .then(a.im.partial_cmp(&b.im).unwrap())
        });
        for (r, w) in roots.iter().zip(&want) {
            assert!((r - w).norm() < 1e-9, "{r} vs {w}");
        }
    }

    /// (39) and (48): isolated roll roots then isolated yaw roots, exact.
    fn isolated_roots() -> [Complex<f64>; 6] {
        let roll = (
            -1.0 / 3.5,
            Complex::new(-0.85, (1.0f64 - 0.85 * 0.85).sqrt()),
        );
        let yaw = (
            -0.5,
            Complex::new(-0.85 / 1.5, (1.0f64 - 0.85 * 0.85).sqrt() / 1.5),
        );
        [
            Complex::new(roll.0, 0.0),
            roll.1,
            roll.1.conj(),
            Complex::new(yaw.0, 0.0),
            yaw.1,
            yaw.1.conj(),
        ]
    }

    /// Match each isolated root with the nearest closed-loop root; returns the matched roots
    /// and the worst relative deviation of real and imaginary parts.
    fn match_roots(roots: &[Complex<f64>]) -> ([Complex<f64>; 6], f64, f64) {
        let iso = isolated_roots();
        let mut used = [false; 6];
        let mut matched = [Complex::new(0.0, 0.0); 6];
        let (mut dre, mut dim) = (0.0f64, 0.0f64);
        for (k, want) in iso.iter().enumerate() {
            let (j, _) = roots
                .iter()
                .enumerate()
                .filter(|(j, _)| !used[*j])
                .min_by(|a, b| {
                    (a.1 - want)
                        .norm()
                        .partial_cmp(&(b.1 - want).norm())
                        .unwrap()
                })
                .unwrap();
            used[j] = true;
            matched[k] = roots[j];
            dre = dre.max(((roots[j].re - want.re) / want.re).abs());
            if want.im != 0.0 {
                dim = dim.max(((roots[j].im - want.im) / want.im).abs());
            }
        }
        (matched, dre, dim)
    }

    #[test]
    fn full_sixth_order_loop_51_matches_52() {
        let c = aircraft().coefficients();
        let (rg, sg) = (paper_roll_gains(&c), paper_gains(&c));
        let roots = roots(full_loop(&c, &rg, &sg));
        let (m, dre, dim) = match_roots(&roots);
        println!(
            "(51) roots: {m:?}; worst deviation from (39)/(48): re {:.2} %, im {:.2} %",
            dre * 100.0,
            dim * 100.0
        );
        // (52): −0.291, −0.823 ± 0.525j, −0.494, −0.593 ± 0.333j
        let paper = [
            Complex::new(-0.291, 0.0),
            Complex::new(-0.823, 0.525),
            Complex::new(-0.823, -0.525),
            Complex::new(-0.494, 0.0),
            Complex::new(-0.593, 0.333),
            Complex::new(-0.593, -0.333),
        ];
        for (r, p) in m.iter().zip(&paper) {
            assert!((r - p).norm() < 0.003, "{r} vs (52) {p}");
        }
        // Paper: real parts within 4.7 %, imaginary within 5.2 % of the isolated ones. Its own
        // (52) gives 5.1 % on Im p5,6 against the printed 0.351 (5.2 % against the exact
        // 0.35119); ours is 0.3322 → 5.4 %.
        assert!(dre <= 0.047, "real parts moved {:.2} %", dre * 100.0);
        assert!(dim <= 0.055, "imaginary parts moved {:.2} %", dim * 100.0);
        for r in &roots {
            assert!(r.re < 0.0);
        }
    }

    #[test]
    fn printed_sign_of_49_spoils_the_full_loop_and_full_decoupling_restores_48() {
        let c = aircraft().coefficients();
        let rg = paper_roll_gains(&c);
        let mut wrong = paper_gains(&c);
        wrong.turn_rate_gain = -c.z_gamma; // Δ*ωy = ωy − Z̄^γ γ as printed
        let (m, dre, dim) = match_roots(&roots(full_loop(&c, &rg, &wrong)));
        println!(
            "printed (49): {m:?} (re {:.0} %, im {:.0} %)",
            dre * 100.0,
            dim * 100.0
        );
        assert!(dre > 0.1 || dim > 0.1);
        let full = paper_gains(&c).with_decoupling(Decoupling::Full);
        let (m, dre, dim) = match_roots(&roots(full_loop(&c, &rg, &full)));
        println!(
            "full decoupling: {m:?} (re {:.2} %, im {:.2} %)",
            dre * 100.0,
            dim * 100.0
        );
        assert!(dre < 0.047 && dim < 0.052);
    }

    struct Capture {
        overshoot_deg: f64,
        bank_at_5s_deg: f64,
        worst_after_5s_deg: f64,
        final_bank_deg: f64,
        final_beta_deg: f64,
        max_beta_deg: f64,
        max_rudder_deg: f64,
        max_aileron_deg: f64,
    }

    /// 30° bank capture on the full 4-state model (15): plant RK4 at 1 kHz, autopilot (both
    /// loops) at 100 Hz, measurements `delay_ms` old (1 ms resolution).
    fn capture(ap: &mut RollAutopilot, delay_ms: usize, seconds: f64) -> Capture {
        let c = aircraft().coefficients();
        let model = LinearLateralModel::from_coefficients(&c);
        let cmd = 30f64.to_radians();
        let mut x = LateralState::default();
        let mut past: VecDeque<LateralState> = VecDeque::from(vec![x; delay_ms + 1]);
        let mut r = Capture {
            overshoot_deg: f64::MIN,
            bank_at_5s_deg: 0.0,
            worst_after_5s_deg: 0.0,
            final_bank_deg: 0.0,
            final_beta_deg: 0.0,
            max_beta_deg: 0.0,
            max_rudder_deg: 0.0,
            max_aileron_deg: 0.0,
        };
        let ticks = (seconds * 100.0).round() as usize;
        for tick in 0..ticks {
            let m = past[0];
            let (da, dr) = ap.step_full(
                cmd,
                m.bank_rad,
                m.roll_rate_rad_s,
                m.yaw_rate_rad_s,
                m.sideslip_rad,
                0.01,
            );
            r.max_aileron_deg = r.max_aileron_deg.max(da.abs().to_degrees());
            r.max_rudder_deg = r.max_rudder_deg.max(dr.abs().to_degrees());
            for ms in 0..10 {
                model.step_rk4(&mut x, [da, dr], 0.001);
                past.pop_front();
                past.push_back(x);
                let b = x.bank_rad.to_degrees();
                r.overshoot_deg = r.overshoot_deg.max(b - 30.0);
                r.max_beta_deg = r.max_beta_deg.max(x.sideslip_rad.abs().to_degrees());
                let t_ms = tick * 10 + ms + 1;
                if t_ms == 5000 {
                    r.bank_at_5s_deg = b;
                }
                if t_ms >= 5000 {
                    r.worst_after_5s_deg = r.worst_after_5s_deg.max((b - 30.0).abs());
                }
            }
        }
        r.final_bank_deg = x.bank_rad.to_degrees();
        r.final_beta_deg = x.sideslip_rad.abs().to_degrees();
        r
    }

    fn autopilot(decoupling: Decoupling) -> RollAutopilot {
        let file = aircraft();
        let c = file.coefficients();
        let lim = file.surface_limits();
        RollAutopilot::new(
            paper_roll_gains(&c),
            AileronLimits::deflection(lim.aileron_max_rad),
        )
        .with_sideslip(SideslipLoop::new(
            paper_gains(&c).with_decoupling(decoupling),
            RudderLimits::from(&lim),
        ))
    }

    fn report(name: &str, r: &Capture) {
        println!(
            "{name}: overshoot {:.4}°, bank(5 s) {:.4}°, worst |γ−30°| after 5 s {:.4}°, \
             final {:.5}°, max |β| {:.4}°, max |δr| {:.3}°, max |δa| {:.2}°",
            r.overshoot_deg,
            r.bank_at_5s_deg,
            r.worst_after_5s_deg,
            r.final_bank_deg,
            r.max_beta_deg,
            r.max_rudder_deg,
            r.max_aileron_deg
        );
    }

    #[test]
    fn bank_capture_with_papers_sideslip_loop() {
        for delay in [0, 12] {
            let mut ap = autopilot(Decoupling::TurnRate);
            let r = capture(&mut ap, delay, 30.0);
            report(&format!("paper law (50), delay {delay} ms"), &r);
            assert!(
                (0.0..=0.2).contains(&r.overshoot_deg),
                "overshoot {}",
                r.overshoot_deg
            );
            assert!(r.worst_after_5s_deg <= 0.5);
            assert!((r.final_bank_deg - 30.0).abs() < 0.01);
            // The paper's law leaves ≈ 0.59° on this aircraft (paper: 0.36°) — above 0.5°.
            assert!(r.max_beta_deg < 0.62, "max |β| {}", r.max_beta_deg);
        }
    }

    #[test]
    fn bank_capture_with_full_decoupling() {
        for delay in [0, 12] {
            let mut ap = autopilot(Decoupling::Full);
            let r = capture(&mut ap, delay, 30.0);
            report(&format!("full decoupling, delay {delay} ms"), &r);
            assert!(
                (0.0..=0.2).contains(&r.overshoot_deg),
                "overshoot {}",
                r.overshoot_deg
            );
            assert!(r.max_beta_deg <= 0.5, "max |β| {}", r.max_beta_deg);
            assert!(r.worst_after_5s_deg <= 0.5);
            assert!((r.final_bank_deg - 30.0).abs() < 0.01);
        }
    }

    #[test]
    fn without_sideslip_loop_the_bank_creeps() {
        // Reference for the two tests above: rudder fixed at 0.
        let file = aircraft();
        let c = file.coefficients();
        let mut ap = RollAutopilot::new(
            paper_roll_gains(&c),
            AileronLimits::deflection(file.surface_limits().aileron_max_rad),
        );
        let r = capture(&mut ap, 12, 30.0);
        report("no sideslip loop, delay 12 ms", &r);
        assert!(r.max_beta_deg > 1.0);
    }

    /// Response to a 10° rudder disturbance lasting `pulse_s`, added at the plant input (pilot
    /// intervention, fig. 5). Returns (max |β|, |β| at the end) in degrees.
    fn rudder_pulse(
        model: &LinearLateralModel,
        ap: &mut RollAutopilot,
        pulse_s: f64,
        seconds: f64,
    ) -> (f64, f64) {
        let mut x = LateralState::default();
        let mut max_beta = 0.0f64;
        for tick in 0..(seconds * 100.0).round() as usize {
            let (da, dr) = ap.step_full(
                0.0,
                x.bank_rad,
                x.roll_rate_rad_s,
                x.yaw_rate_rad_s,
                x.sideslip_rad,
                0.01,
            );
            let dist = if (tick as f64) * 0.01 < pulse_s {
                10f64.to_radians()
            } else {
                0.0
            };
            for _ in 0..10 {
                model.step_rk4(&mut x, [da, dr + dist], 0.001);
                max_beta = max_beta.max(x.sideslip_rad.abs());
            }
        }
        (max_beta.to_degrees(), x.sideslip_rad.abs().to_degrees())
    }

    #[test]
    fn sideslip_returns_to_zero_after_10_deg_rudder_pulse() {
        let file = aircraft();
        let c = file.coefficients();
        // Isolated yaw plant (40): roll decoupled, no gravity term.
        let mut iso = LinearLateralModel::from_coefficients(&c);
        for (r, col) in [(0, 2), (1, 2), (1, 3), (3, 0), (2, 1)] {
            iso.a[(r, col)] = 0.0;
        }
        iso.b[(1, 1)] = 0.0;
        let full = LinearLateralModel::from_coefficients(&c);
        for (name, model) in [("isolated (43)", &iso), ("full (15)", &full)] {
            for decoupling in [Decoupling::TurnRate, Decoupling::Full] {
                let mut ap = autopilot(decoupling);
                let (peak, end) = rudder_pulse(model, &mut ap, 1.0, 30.0);
                println!("10° rudder pulse 1 s, {name}, {decoupling:?}: max |β| {peak:.3}°, |β|(30 s) {end:.2e}°");
                assert!(peak > 0.5, "the pulse must disturb β");
                assert!(end < 0.01 * peak, "β must return to zero: {end}");
            }
        }
    }

    #[test]
    fn constant_rudder_disturbance_is_rejected_astatically() {
        // An asymmetry (e.g. engine out) modelled as a constant 10° rudder offset: the integral
        // of β drives the steady sideslip to zero.
        let c = aircraft().coefficients();
        let full = LinearLateralModel::from_coefficients(&c);
        let mut ap = autopilot(Decoupling::TurnRate);
        let (peak, end) = rudder_pulse(&full, &mut ap, f64::INFINITY, 60.0);
        let lp = ap.sideslip_loop().unwrap();
        println!(
            "constant 10° offset: max |β| {peak:.3}°, |β|(60 s) {end:.2e}°, δr {:.3}°",
            lp.hold().to_degrees()
        );
        assert!(end < 1e-3);
        assert!(
            (lp.hold().to_degrees() - -10.0).abs() < 0.1,
            "rudder cancels the offset"
        );
    }

    #[test]
    fn anti_windup_rate_limit_hold_reset_determinism() {
        let file = aircraft();
        let c = file.coefficients();
        let g = paper_gains(&c);
        let mut l = SideslipLoop::new(g, RudderLimits::deflection(1f64.to_radians()));
        // Large β saturates the output: the integrator must not wind up.
        let out = l.step(0.1, 0.0, 0.0, 0.01);
        assert_eq!(out.abs(), 1f64.to_radians());
        assert_eq!(l.integral(), 0.0);
        assert_eq!(l.hold(), out);
        // Integrating out of the limit is allowed: saturated high by the yaw rate while a
        // small negative β integrates the command back down.
        let out = l.step(-0.01, 0.5, 0.0, 0.01);
        assert_eq!(out, 1f64.to_radians());
        assert!(l.integral() < 0.0);
        l.reset();
        assert_eq!((l.hold(), l.integral()), (0.0, 0.0));
        // Non-finite input holds.
        let o = l.step(0.001, 0.0, 0.0, 0.01);
        assert_eq!(l.step(f64::NAN, 0.0, 0.0, 0.01), o);
        assert_eq!(l.step(0.001, 0.0, 0.0, f64::NAN), o);
        // Rate limit: 30°/s → 0.3° in 10 ms.
        let lim = RudderLimits::from(&file.surface_limits());
        let mut r = SideslipLoop::new(g, lim);
        let first = r.step(0.05, 0.0, 0.0, 0.01);
        assert!(
            (first.abs() - lim.rate_max_rad_s * 0.01).abs() < 1e-15,
            "{first}"
        );
        // Determinism: identical runs are bit-identical.
        let mut a = autopilot(Decoupling::Full);
        let mut b = a.clone();
        let (ra, rb) = (capture(&mut a, 12, 10.0), capture(&mut b, 12, 10.0));
        assert_eq!(ra.max_beta_deg.to_bits(), rb.max_beta_deg.to_bits());
        assert_eq!(a.rudder_rad().to_bits(), b.rudder_rad().to_bits());
    }

    #[test]
    fn anti_windup_in_a_long_saturated_capture() {
        // Rudder authority 1.15°: less than the ≈1.2° peak of the roll-in, more than the
        // 1.07° turn trim (δr0 of (9)). The loop saturates during the roll, the integrator is
        // held, and the capture settles with β → 0 inside the limit.
        let file = aircraft();
        let c = file.coefficients();
        let mut ap = RollAutopilot::new(
            paper_roll_gains(&c),
            AileronLimits::deflection(file.surface_limits().aileron_max_rad),
        )
        .with_sideslip(SideslipLoop::new(
            paper_gains(&c),
            RudderLimits::deflection(1.15f64.to_radians()),
        ));
        let r = capture(&mut ap, 0, 60.0);
        report("rudder limit 1.15°", &r);
        assert!((r.max_rudder_deg - 1.15).abs() < 1e-9, "must saturate");
        assert!((r.final_bank_deg - 30.0).abs() < 0.01);
        let lp = ap.sideslip_loop().unwrap();
        assert!(
            lp.hold().abs() < 1.15f64.to_radians(),
            "settles inside the limit"
        );
        assert!(r.final_beta_deg < 0.01, "final |β| {}", r.final_beta_deg);
    }

    #[test]
    fn design_rejects_bad_inputs() {
        let c = aircraft().coefficients();
        assert!(matches!(
            SideslipGains::design(&c, 0.0, 0.85, 2.0),
            Err(SideslipDesignError::NotPositive { name: "t_beta", .. })
        ));
        assert!(matches!(
            SideslipGains::design(&c, 1.5, f64::NAN, 2.0),
            Err(SideslipDesignError::NotPositive {
                name: "xi_beta",
                ..
            })
        ));
        let mut c0 = c;
        c0.my_rudder = 0.0;
        assert!(matches!(
            SideslipGains::design(&c0, 1.5, 0.85, 2.0),
            Err(SideslipDesignError::NoRudderAuthority(_))
        ));
        let mut c1 = c;
        c1.z_beta = f64::INFINITY;
        assert!(matches!(
            SideslipGains::design(&c1, 1.5, 0.85, 2.0),
            Err(SideslipDesignError::NonFinite { name: "z_beta", .. })
        ));
        let mut c2 = c;
        // w − e k* = 0: ∫β has no effect on the free term of (44)
        c2.z_omega_y = -1.0;
        c2.z_rudder = 0.0;
        assert!(matches!(
            SideslipGains::design(&c2, 1.5, 0.85, 2.0),
            Err(SideslipDesignError::Singular { .. })
        ));
    }
}
