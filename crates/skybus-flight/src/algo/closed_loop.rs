//! Closed-loop state matrices of Kulikov's roll autopilot (`docs/papers.md`, paper 4): the
//! isolated roll loop (37), the isolated yaw/sideslip loop (43) and the full 6th-order lateral
//! loop (51), with their characteristic polynomials and roots.
//!
//! **Why numerically.** The printed matrices are OCR'd and sign-garbled ((49)/(50) carry a sign
//! error, (51) omits M̄x^δr, Z̄^ωy's effect on the rudder rows and any decoupling other than the
//! paper's). Here every matrix is assembled from
//!
//! * the plant matrices A, B of (15) ([`LinearLateralModel`]) at a flight condition, and
//! * the control laws *as implemented* — [`RollGains::aileron_law`] (PID-P (37) + cross-feed
//!   (20)) and [`SideslipGains::rudder_law`] ((42)/(50), with the gains' [`Decoupling`]) —
//!   probed as black boxes, one unit state at a time (the laws are linear and memoryless in
//!   their arguments; their integrators become states).
//!
//! So the roots below are those of the code that flies, whatever the printed formulas say.
//!
//! State orders (the paper's):
//! * roll loop (37): `[∫Δγ, γ, ωx]` with plant (23) `γ̇ = ωx`, `ω̇x = M̄x^ωx ωx + M̄x^δa δa`;
//! * yaw loop (43): `[ωy, β, ∫β]` with plant (40) (keeping the `1 + Z̄^ωy` of (15));
//! * full loop (51): `[∫Δγ, γ, ωx, ωy, β, ∫β]`, plant (15) with all its couplings;
//!
//! all for γ_cmd = 0 (free motion), `d/dt ∫Δγ = γ_cmd − γ`, `d/dt ∫β = β`.
//!
//! Polynomials are returned **highest power first, leading 1** (as the CLI prints them);
//! roots are `(re, im)` pairs sorted by decreasing real part, then increasing imaginary part.

use nalgebra::{DMatrix, SMatrix};

use crate::algo::roll_autopilot::RollGains;
use crate::algo::sideslip::SideslipGains;
use crate::sim::aircraft::{LateralCoefficients, LinearLateralModel};

/// Aileron law (37)+(20) as a function of the full-loop state `[∫Δγ, γ, ωx, ωy, β, ∫β]`.
fn aileron(rg: &RollGains, x: &[f64; 6]) -> f64 {
    rg.aileron_law(-x[1], x[1], x[2], x[3], x[0])
}

/// Rudder law (42)/(50) (+ feed-forward for `Decoupling::Full`) over the same state.
fn rudder(sg: &SideslipGains, x: &[f64; 6]) -> f64 {
    sg.rudder_law(x[4], x[3], x[1], x[2], x[5])
}

/// Full 6th-order closed loop (51), state `[∫Δγ, γ, ωx, ωy, β, ∫β]`: plant (15) at `coeffs`
/// with the roll law and the rudder law (decoupling as set in `sideslip`), γ_cmd = 0.
pub fn full_loop_matrix(
    coeffs: &LateralCoefficients,
    roll: &RollGains,
    sideslip: &SideslipGains,
) -> SMatrix<f64, 6, 6> {
    let plant = LinearLateralModel::from_coefficients(coeffs);
    let mut a = SMatrix::<f64, 6, 6>::zeros();
    a[(0, 1)] = -1.0; // d/dt ∫Δγ = γ_cmd − γ
    a[(5, 4)] = 1.0; // d/dt ∫β = β
    for j in 0..6 {
        let mut x = [0.0; 6];
        x[j] = 1.0;
        let (da, dr) = (aileron(roll, &x), rudder(sideslip, &x));
        for i in 0..4 {
            let mut v = plant.b[(i, 0)] * da + plant.b[(i, 1)] * dr;
            if (1..5).contains(&j) {
                v += plant.a[(i, j - 1)];
            }
            a[(i + 1, j)] = v;
        }
    }
    a
}

/// det(pI − A) of [`full_loop_matrix`], `[1, c5, c4, c3, c2, c1, c0]` (highest power first).
pub fn characteristic_polynomial_6(
    coeffs: &LateralCoefficients,
    roll: &RollGains,
    sideslip: &SideslipGains,
) -> [f64; 7] {
    let mut p = [0.0; 7];
    characteristic_polynomial(&full_loop_matrix(coeffs, roll, sideslip), &mut p);
    p
}

/// Roots of the full loop (51), sorted (module doc).
pub fn eigenvalues(
    coeffs: &LateralCoefficients,
    roll: &RollGains,
    sideslip: &SideslipGains,
) -> Vec<(f64, f64)> {
    matrix_roots(&full_loop_matrix(coeffs, roll, sideslip))
}

/// Isolated roll loop (37), state `[∫Δγ, γ, ωx]`: plant (23) + the roll law (the cross-feed
/// term sees ωy = 0 here).
pub fn roll_loop_matrix(coeffs: &LateralCoefficients, roll: &RollGains) -> SMatrix<f64, 3, 3> {
    let probe = |i: f64, gamma: f64, p: f64| roll.aileron_law(-gamma, gamma, p, 0.0, i);
    let (ki, kg, kp) = (
        probe(1.0, 0.0, 0.0),
        probe(0.0, 1.0, 0.0),
        probe(0.0, 0.0, 1.0),
    );
    let m = coeffs.mx_aileron;
    #[rustfmt::skip]
    let a = SMatrix::<f64, 3, 3>::new(
        0.0,     -1.0,    0.0,
        0.0,     0.0,     1.0,
        m * ki,  m * kg,  coeffs.mx_omega_x + m * kp,
    );
    a
}

/// Roots of (37); the paper's (39) is −0.286, −0.85 ± 0.527j for (38).
pub fn roll_loop_roots(coeffs: &LateralCoefficients, roll: &RollGains) -> Vec<(f64, f64)> {
    matrix_roots(&roll_loop_matrix(coeffs, roll))
}

/// Isolated yaw loop (43), state `[ωy, β, ∫β]`: plant (40) with `1 + Z̄^ωy` + the rudder law
/// with γ = ωx = 0 (so the decoupling terms are inactive).
pub fn yaw_loop_matrix(
    coeffs: &LateralCoefficients,
    sideslip: &SideslipGains,
) -> SMatrix<f64, 3, 3> {
    let law = |b: f64, w: f64, i: f64| sideslip.rudder_law(b, w, 0.0, 0.0, i);
    let (kw, kb, ki) = (law(0.0, 1.0, 0.0), law(1.0, 0.0, 0.0), law(0.0, 0.0, 1.0));
    let (m, z) = (coeffs.my_rudder, coeffs.z_rudder);
    #[rustfmt::skip]
    let a = SMatrix::<f64, 3, 3>::new(
        coeffs.my_omega_y + m * kw,       coeffs.my_beta + m * kb,  m * ki,
        1.0 + coeffs.z_omega_y + z * kw,  coeffs.z_beta + z * kb,   z * ki,
        0.0,                              1.0,                      0.0,
    );
    a
}

/// Roots of (43); the paper's (48) is −0.5, −0.567 ± 0.351j for (47).
pub fn yaw_loop_roots(coeffs: &LateralCoefficients, sideslip: &SideslipGains) -> Vec<(f64, f64)> {
    matrix_roots(&yaw_loop_matrix(coeffs, sideslip))
}

/// det(pI − A) by Faddeev–LeVerrier into `out` (length N + 1), highest power first.
pub fn characteristic_polynomial<const N: usize>(a: &SMatrix<f64, N, N>, out: &mut [f64]) {
    assert_eq!(
        out.len(),
        N + 1,
        "characteristic_polynomial: out must hold N + 1 coefficients"
    );
    let eye = SMatrix::<f64, N, N>::identity();
    out[0] = 1.0;
    let mut m = SMatrix::<f64, N, N>::zeros();
    for k in 1..=N {
        m = a * m + eye * out[k - 1];
        out[k] = -(a * m).trace() / k as f64;
    }
}

/// Eigenvalues of a square matrix as sorted `(re, im)` pairs (module doc).
pub fn matrix_roots<const N: usize>(a: &SMatrix<f64, N, N>) -> Vec<(f64, f64)> {
    let d = DMatrix::from_column_slice(N, N, a.as_slice());
    let mut r: Vec<(f64, f64)> = d
        .complex_eigenvalues()
        .iter()
        .map(|z| (z.re, z.im))
        .collect();
    sort_roots(&mut r);
    r
}

/// Sort by decreasing real part, then increasing imaginary part; tiny imaginary parts of real
/// roots (|im| < 1e-12·|re|, rounding of the eigen-solver) are set to 0.
pub fn sort_roots(r: &mut [(f64, f64)]) {
    for z in r.iter_mut() {
        if z.1.abs() <= 1e-12 * z.0.abs().max(1e-300) {
            z.1 = 0.0;
        }
    }
    r.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.total_cmp(&b.1)));
}

/// The paper's reference roots: (39) roll then (48) yaw, exact values of (38)/(47).
fn isolated_reference(roll: &RollGains, sideslip: &SideslipGains) -> [(f64, f64); 6] {
    let pair = |t: f64, xi: f64| (-xi / t, (1.0 - xi * xi).sqrt() / t);
    let (r, y) = (roll.dynamics, sideslip.dynamics);
    let (rr, ri) = pair(r.t_gamma, r.xi_gamma);
    let (yr, yi) = pair(y.t_beta, y.xi_beta);
    [
        (-1.0 / r.t_int, 0.0),
        (rr, ri),
        (rr, -ri),
        (-1.0 / y.t_beta_int, 0.0),
        (yr, yi),
        (yr, -yi),
    ]
}

/// How far the full loop's roots moved from the isolated ones (the paper's check after (52)):
/// each isolated root of (39)/(48) is matched with the nearest unused full-loop root; returns
/// the matched roots (in the order roll real, roll pair, yaw real, yaw pair) and the worst
/// relative deviation of the real parts and of the imaginary parts.
pub fn coupling_deviation(
    full_roots: &[(f64, f64)],
    roll: &RollGains,
    sideslip: &SideslipGains,
) -> ([(f64, f64); 6], f64, f64) {
    let iso = isolated_reference(roll, sideslip);
    let mut used = vec![false; full_roots.len()];
    let mut matched = [(0.0, 0.0); 6];
    let (mut dre, mut dim) = (0.0f64, 0.0f64);
    for (k, w) in iso.iter().enumerate() {
        let mut best = None;
        for (j, r) in full_roots.iter().enumerate() {
            if used[j] {
                continue;
            }
            let d = (r.0 - w.0).hypot(r.1 - w.1);
            if best.is_none_or(|(_, bd)| d < bd) {
                best = Some((j, d));
            }
        }
        let Some((j, _)) = best else { break };
        used[j] = true;
        let r = full_roots[j];
        matched[k] = r;
        dre = dre.max(((r.0 - w.0) / w.0).abs());
        if w.1 != 0.0 {
            dim = dim.max(((r.1 - w.1) / w.1).abs());
        }
    }
    (matched, dre, dim)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::sideslip::Decoupling;

    fn coeffs() -> LateralCoefficients {
        crate::sim::aircraft::test_aircraft().coefficients()
    }

    fn gains(c: &LateralCoefficients, d: Decoupling) -> (RollGains, SideslipGains) {
        (
            RollGains::design(c, 1.0, 0.85, 3.5).unwrap(), // (38)
            SideslipGains::design(c, 1.5, 0.85, 2.0)
                .unwrap()
                .with_decoupling(d), // (47)
        )
    }

    fn near(r: (f64, f64), re: f64, im: f64, tol: f64) -> bool {
        (r.0 - re).abs() <= tol && (r.1 - im).abs() <= tol
    }

    #[test]
    fn roll_loop_roots_are_39() {
        let c = coeffs();
        let (rg, _) = gains(&c, Decoupling::Full);
        let r = roll_loop_roots(&c, &rg);
        println!("(37) roots: {r:?}");
        assert_eq!(r.len(), 3);
        assert!(near(r[0], -0.286, 0.0, 5e-4));
        assert!(near(r[1], -0.85, -0.527, 5e-4) && near(r[2], -0.85, 0.527, 5e-4));
        // The polynomial is the desired one (28).
        let mut p = [0.0; 4];
        characteristic_polynomial(&roll_loop_matrix(&c, &rg), &mut p);
        for (a, b) in p.iter().zip(rg.desired_polynomial()) {
            assert!((a - b).abs() < 1e-12, "{p:?}");
        }
    }

    #[test]
    fn yaw_loop_roots_are_48() {
        let c = coeffs();
        for d in [Decoupling::None, Decoupling::TurnRate, Decoupling::Full] {
            let (_, sg) = gains(&c, d);
            let r = yaw_loop_roots(&c, &sg);
            println!("(43) roots ({d:?}): {r:?}");
            assert!(near(r[0], -0.5, 0.0, 1e-9));
            assert!(near(r[1], -0.567, -0.351, 5e-4) && near(r[2], -0.567, 0.351, 5e-4));
            let mut p = [0.0; 4];
            characteristic_polynomial(&yaw_loop_matrix(&c, &sg), &mut p);
            for (a, b) in p.iter().zip(sg.desired_polynomial()) {
                assert!((a - b).abs() < 1e-12, "{p:?}");
            }
        }
    }

    #[test]
    fn full_loop_roots_are_52_within_the_papers_margins() {
        let c = coeffs();
        let paper: [(f64, f64); 6] = [
            (-0.291, 0.0),
            (-0.823, 0.525),
            (-0.823, -0.525),
            (-0.494, 0.0),
            (-0.593, 0.333),
            (-0.593, -0.333),
        ];
        for (d, tol_im) in [(Decoupling::TurnRate, 0.055), (Decoupling::Full, 0.052)] {
            let (rg, sg) = gains(&c, d);
            let roots = eigenvalues(&c, &rg, &sg);
            let (m, dre, dim) = coupling_deviation(&roots, &rg, &sg);
            let dist = m
                .iter()
                .zip(&paper)
                .map(|(r, p)| (r.0 - p.0).hypot(r.1.abs() - p.1.abs()))
                .fold(0.0f64, f64::max);
            println!(
                "(51) {d:?}: {m:?}; vs (39)/(48): re {:.2} %, im {:.2} %; max distance to (52) {dist:.4}",
                dre * 100.0,
                dim * 100.0
            );
            assert!(dre <= 0.047, "{d:?}: real parts moved {:.2} %", dre * 100.0);
            assert!(
                dim <= tol_im,
                "{d:?}: imaginary parts moved {:.2} %",
                dim * 100.0
            );
            assert!(roots.iter().all(|r| r.0 < 0.0));
            // Polynomial and eigenvalues agree: p(λ) ≈ 0.
            let p = characteristic_polynomial_6(&c, &rg, &sg);
            assert_eq!(p[0], 1.0);
            for r in &roots {
                let z = nalgebra::Complex::new(r.0, r.1);
                let v = p
                    .iter()
                    .fold(nalgebra::Complex::new(0.0, 0.0), |acc, &k| acc * z + k);
                assert!(v.norm() < 1e-10, "p({z}) = {v}");
            }
        }
    }

    #[test]
    fn full_loop_matrix_has_the_structure_of_51() {
        // Rows 1, 2 and 6 are pure kinematics/integrators; the γ column of the β row carries
        // the gravity term Z̄^γ (plus the rudder's side force of the decoupling).
        let c = coeffs();
        let (rg, sg) = gains(&c, Decoupling::TurnRate);
        let a = full_loop_matrix(&c, &rg, &sg);
        assert_eq!(
            a.row(0).iter().copied().collect::<Vec<_>>(),
            [0.0, -1.0, 0.0, 0.0, 0.0, 0.0]
        );
        assert_eq!(a[(1, 2)], 1.0);
        assert_eq!(
            a.row(5).iter().copied().collect::<Vec<_>>(),
            [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
        );
        // (51) corrected: β row, γ column = Z̄^γ − μ k* κ (k* = Z̄^δr/M̄y^δr).
        let want = c.z_gamma - sg.mu_omega_y * sg.k_star * sg.turn_rate_gain;
        assert!((a[(4, 1)] - want).abs() < 1e-14, "{} vs {want}", a[(4, 1)]);
        // ωy row, γ column = −μκ (the damper's turn-rate correction, + in F = pI − A).
        assert!((a[(3, 1)] + sg.mu_omega_y * sg.turn_rate_gain).abs() < 1e-14);
    }
}
