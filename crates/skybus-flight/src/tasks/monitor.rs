//! The stability monitor (stability-domain paper applied to the roll paper's autopilot): from
//! the design point and gains the autopilot publishes, rebuild the full 6th-order closed loop
//! (51) from the aircraft's matrices, and check its characteristic polynomial: Hurwitz
//! stability (roots), its margin, and whether every coefficient lies inside the stability
//! domain's extreme points for its three leading coefficients (Theorem 2, n = 6: A and B).
//!
//! The analysis runs only when the gains change (design-point changes are rare); every release
//! republishes the current verdict, so the steady-state release allocates nothing.

use super::BuildCtx;
use crate::algo::closed_loop::{characteristic_polynomial_6, full_loop_matrix, matrix_roots};
use crate::algo::roll_autopilot::RollGains;
use crate::algo::sideslip::{Decoupling, SideslipGains};
use crate::algo::stability::extreme_points;
use crate::msg::{AutopilotGains, StabilityVerdict};
use crate::sim::aircraft::{AircraftFile, LateralCoefficients};
use skybus::bus::{Reader, Writer};
use skybus::exec::{Release, Task};
use skybus::msg::Header;
use skybus::report::PortReport;

pub struct StabilityMonitorTask {
    gains: Reader<AutopilotGains>,
    out: Writer<StabilityVerdict>,
    aircraft: AircraftFile,
    last_gains: Option<AutopilotGains>,
    verdict: Option<StabilityVerdict>,
    analyses: u64,
}

/// The verdict on one set of gains (allocates: runs only when the gains change).
pub fn analyse(aircraft: &AircraftFile, g: &AutopilotGains) -> Result<StabilityVerdict, String> {
    let mut cond = aircraft.flight_condition();
    cond.speed_m_s = g.speed_m_s;
    cond.pitch_rad = g.pitch_rad;
    cond.bank_rad = 0.0;
    let c = LateralCoefficients::at(aircraft, &cond);
    let (roll, yaw) = flown_gains(&c, g)?;
    let (poly, roots, n) = closed_loop(&c, &roll, &yaw, g.sideslip_mode);
    let margin = -roots.iter().map(|r| r.0).fold(f64::NEG_INFINITY, f64::max);
    let domain_ratio = domain_ratio(&poly, n);
    let mut v = StabilityVerdict {
        stable: (margin > 0.0 && domain_ratio <= 1.0) as u32,
        order: n as u32,
        margin: if margin.is_finite() { margin } else { 0.0 },
        coefficients: {
            let mut c = [0.0; 7];
            c[..=n].copy_from_slice(&poly[6 - n..]);
            c
        },
        domain_ratio: if domain_ratio.is_finite() {
            domain_ratio
        } else {
            1.0e12
        },
        ..Default::default()
    };
    for (i, r) in roots.iter().take(6).enumerate() {
        v.roots_re[i] = r.0;
        v.roots_im[i] = r.1;
    }
    Ok(v)
}

/// The roll and sideslip gains the autopilot flies (published in `g`), in the designs' types.
fn flown_gains(
    c: &LateralCoefficients,
    g: &AutopilotGains,
) -> Result<(RollGains, SideslipGains), String> {
    let mut roll =
        RollGains::design(c, g.t_gamma_s, g.xi_gamma, g.t_integral_s).map_err(|e| e.to_string())?;
    // Check the gains actually flown, not a fresh design.
    roll.k_omega_x = g.k_omega_x;
    roll.k_error = g.k_error;
    roll.k_bank = g.k_bank;
    roll.k_integral = g.k_integral;
    let decoupling = match g.sideslip_mode {
        1 => Decoupling::None,
        2 => Decoupling::TurnRate,
        _ => Decoupling::Full,
    };
    let mut yaw = SideslipGains::design(c, g.t_beta_s, g.xi_beta, g.t_beta_integral_s)
        .map_err(|e| e.to_string())?
        .with_decoupling(decoupling);
    if g.sideslip_mode == 0 {
        // No rudder loop: zero gains leave the integrator as a pure (marginal) state.
        yaw.mu_omega_y = 0.0;
        yaw.eta_beta = 0.0;
        yaw.eta_beta_int = 0.0;
    } else {
        yaw.mu_omega_y = g.mu_omega_y;
        yaw.eta_beta = g.eta_beta;
        yaw.eta_beta_int = g.eta_beta_int;
    }
    Ok((roll, yaw))
}

/// The closed loop (51): its characteristic polynomial (highest power first, leading 1, order
/// `n` in the last n + 1 entries), its roots, and its order n (5 without the rudder loop).
fn closed_loop(
    c: &LateralCoefficients,
    roll: &RollGains,
    yaw: &SideslipGains,
    sideslip_mode: u32,
) -> ([f64; 7], Vec<(f64, f64)>, usize) {
    let mut poly = characteristic_polynomial_6(c, roll, yaw); // highest power first, leading 1
    let mut roots = matrix_roots(&full_loop_matrix(c, roll, yaw));
    let mut n = 6;
    if sideslip_mode == 0 {
        // Without the rudder loop its integrator state is disconnected: drop its root at 0 and
        // the factor λ it puts into the polynomial; the aircraft's loop is 5th order.
        if let Some(i) = roots
            .iter()
            .position(|r| r.0.abs() < 1e-9 && r.1.abs() < 1e-9)
        {
            roots.remove(i);
        }
        poly = [0.0, poly[0], poly[1], poly[2], poly[3], poly[4], poly[5]];
        n = 5;
    }
    (poly, roots, n)
}

/// The largest ratio of a coefficient to the stability domain's extreme point that maximises
/// it (Theorem 2): ≤ 1 inside the domain; infinite when the extreme points do not exist.
fn domain_ratio(poly: &[f64; 7], n: usize) -> f64 {
    // The domain check of the stability paper works on ascending coefficients a0..an.
    let ascending: Vec<f64> = poly.iter().skip(6 - n).rev().copied().collect();
    let leading = [ascending[n - 2], ascending[n - 1], ascending[n]];
    let mut domain_ratio: f64 = 0.0;
    if let Ok(points) = extreme_points(n, leading) {
        for p in &points {
            for i in p.maximised_indices() {
                if p.coefficients[i] > 0.0 {
                    domain_ratio = domain_ratio.max(ascending[i] / p.coefficients[i]);
                }
            }
        }
    } else {
        domain_ratio = f64::INFINITY;
    }
    domain_ratio
}

fn same_design(a: &AutopilotGains, b: &AutopilotGains) -> bool {
    let mut a = *a;
    a.header = b.header;
    a == *b
}

impl StabilityMonitorTask {
    pub fn new(ctx: BuildCtx<'_>) -> Result<Self, String> {
        Ok(Self {
            gains: ctx.reader("gains")?,
            out: ctx.writer("verdict")?,
            aircraft: ctx.aircraft()?,
            last_gains: None,
            verdict: None,
            analyses: 0,
        })
    }
}

impl Task for StabilityMonitorTask {
    fn connect(&mut self) {
        self.out.connect();
    }

    fn warm_up(&mut self) {
        self.gains.poll();
    }

    fn step(&mut self, r: &Release) {
        let input = self.gains.read_at(r.logical_ns);
        if let Some(g) = input.value {
            if !self.last_gains.is_some_and(|l| same_design(&l, &g)) {
                self.last_gains = Some(g);
                self.analyses += 1;
                self.verdict = analyse(&self.aircraft, &g).ok();
            }
        }
        let Some(mut v) = self.verdict else { return };
        v.header = Header {
            logical_ns: r.valid_from_ns,
            origin_ns: input.value.map(|g| g.header.origin_ns).unwrap_or(0),
            ..Default::default()
        };
        if input.stale {
            v.header.flags = skybus::msg::flags::HOLD;
        }
        let _ = self.out.publish(v);
    }

    fn ports(&self) -> Vec<PortReport> {
        vec![
            PortReport::of_reader(&self.gains),
            PortReport::of_writer(&self.out),
        ]
    }

    fn counters(&self) -> Vec<(&'static str, u64)> {
        vec![("analyses", self.analyses)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn default_gains(file: &AircraftFile) -> AutopilotGains {
        let c = file.coefficients();
        let roll = RollGains::design(&c, 1.0, 0.85, 3.5).unwrap();
        let yaw = SideslipGains::design(&c, 1.5, 0.85, 2.0).unwrap();
        AutopilotGains {
            speed_m_s: c.speed_m_s,
            pitch_rad: 0.0,
            t_gamma_s: 1.0,
            xi_gamma: 0.85,
            t_integral_s: 3.5,
            t_beta_s: 1.5,
            xi_beta: 0.85,
            t_beta_integral_s: 2.0,
            sideslip_mode: 2,
            k_omega_x: roll.k_omega_x,
            k_error: roll.k_error,
            k_bank: roll.k_bank,
            k_integral: roll.k_integral,
            mu_omega_y: yaw.mu_omega_y,
            eta_beta: yaw.eta_beta,
            eta_beta_int: yaw.eta_beta_int,
            ..Default::default()
        }
    }

    #[test]
    fn the_designed_loop_is_stable_and_inside_the_domain() {
        let file = AircraftFile::from_toml_str(crate::DEFAULT_AIRCRAFT, "t").unwrap();
        let v = analyse(&file, &default_gains(&file)).unwrap();
        assert_eq!(v.order, 6);
        assert_eq!(v.stable, 1, "{v:?}");
        // The slowest root of (52) is −0.291: the margin is that decay rate.
        assert!((v.margin - 0.291).abs() < 0.01, "margin {}", v.margin);
        assert!(v.domain_ratio < 1.0 && v.domain_ratio > 0.0);
        assert!((v.coefficients[0] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_destabilising_gain_is_caught() {
        let file = AircraftFile::from_toml_str(crate::DEFAULT_AIRCRAFT, "t").unwrap();
        let mut g = default_gains(&file);
        // Positive feedback on roll rate: the roll mode diverges.
        g.k_omega_x = -5.0;
        let v = analyse(&file, &g).unwrap();
        assert_eq!(v.stable, 0, "{v:?}");
        assert!(v.margin < 0.0);
    }
}
