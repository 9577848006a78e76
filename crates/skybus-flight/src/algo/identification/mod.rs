//! Identification of the longitudinal dynamics by modal splitting — Kasyanov & Efremov,
//! "Identification of aircraft longitudinal dynamics by splitting" (`docs/papers.md`, row 7).
//!
//! Pure library: model, splitting (eq. 3–8), choice of the transforming matrix K by the trace
//! of the transformed noise covariance, Gauss–Newton estimation of each 2-state subsystem with
//! sensitivity equations and the estimate's covariance (eq. 10–11), Vieta + inversion to the
//! four poorly known elements, a seeded flight-data simulator and a CSV reader, one concern per
//! file below; `analyze::identification` turns a run into `skybus analyze identification`'s
//! JSON. Full write-up: `docs/identification.md`.
//!
//! # Structure (settled by symbolic expansion, see the doc)
//!
//! State `x = (V, θ, ω_z, α)` (speed, flight-path angle, pitch rate, angle of attack),
//! elevator input `u = δ_e`:
//!
//! ```text
//!        | a11  a12  0    a14 |
//!    U = | a21  0    0    u24 |        b = (b1, b2, b3, b4)
//!        | u31  0    u33  u34 |
//!        | -a21 0    1   -u24 |
//! ```
//!
//! Rows 1–3 are literally the paper's statement (known a11, a12, a14, a21; unknowns u24, u31,
//! u33, u34; the rest zero) and a43 = 1. Row 4 is the kinematic identity α̇ = ω_z − θ̇, which
//! the paper's "the rest zero" glosses over. Read with a literal zero row 4 (`0 0 1 0`) the
//! characteristic polynomial is triangular in the unknowns (a1 → u33, a2 → u34, a3 → u31,
//! a4 → u24, all linear) and no quadratic can arise — but the paper inverts through a
//! *quadratic in u24* with leading coefficient `−a12·a21/a14`, `û34 = A1 − û24·û33` and a
//! constant term containing `â4/a12`. With row 4 as above,
//!
//! ```text
//! a1 = −a11 + u24 − u33
//! a2 = a11·u33 − a21(a12 − a14) − u24(a11 + u33) − u34
//! a3 = a11·u24·u33 + a11·u34 − a14·u31 + a21(a12 − a14)·u33
//! a4 = a12·(a21·u34 − u24·u31)
//! ```
//!
//! and the inversion is exactly of the paper's shape (signs re-derived; the print is garbled):
//!
//! ```text
//! s  = a1 + a11,          A1 = −[a2 + a21(a12 − a14) + a11·s],   A2 = −(a3 − a11·A1)
//! qa·u24² + qb·u24 + qc = 0,  qa = −a12·a21/a14,  qb = −(A2 − a12·a21·s)/a14,
//!                              qc = a21·A1 − a4/a12
//! u33 = u24 − s,  u34 = A1 − u24·u33,  u31 = (A2 + a21(a12 − a14)·u33)/a14
//! ```
//!
//! The root nearest to the reference (a-priori / current) u24 is taken; a Newton solve of the
//! four polynomial equations from the reference checks it.
//!
//! # Departures from the paper (details in the doc)
//!
//! * The splitting is iterated to a fixed point (re-split at the current estimate); the
//!   paper's one pass at the a-priori U is biased by the a-priori error. The reported
//!   covariance includes the fixed-point correction `(I − G)⁻¹`.
//! * K choice: the trace ranking is computed as the paper proposes, but with a conformal
//!   (identity or full inverse-noise) weight the estimate is *exactly invariant* to the
//!   choice of K: two admissible `N_σ` differ by a scaled rotation `aI + bJ` that commutes with
//!   `Ψ_σ`, scaling signal and noise alike. Only a non-conformal weight (e.g. the diagonal of
//!   the inverse noise covariance, [`Weighting::DiagInverseNoise`]) makes K matter.

// What the files below share (each starts with `use super::*`).
use nalgebra::{Complex, Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

mod config;
mod estimate;
mod model;
mod monte_carlo;
mod record;
mod simulate;
mod splitting;

pub use config::*;
pub use estimate::*;
pub use model::*;
pub use monte_carlo::*;
pub use record::*;
pub use simulate::*;
pub use splitting::*;

/// Errors of the identification pipeline. Every failure is explicit: no silent garbage.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum IdError {
    #[error("config: {0}")]
    Config(String),
    #[error("csv line {line}: {msg}")]
    Csv { line: usize, msg: String },
    #[error("non-finite value: {0}")]
    NonFinite(String),
    #[error("record too short: {0}")]
    TooShort(String),
    #[error("not identifiable ({subsystem} subsystem): normalised S matrix singular, min eigenvalue {min_eig:e} (input not exciting enough?)")]
    NotIdentifiable {
        subsystem: &'static str,
        min_eig: f64,
    },
    #[error("eigenvalue groups not separated: {0}")]
    NotSeparated(String),
    #[error("no admissible transforming matrix K: {0}")]
    NoAdmissibleK(String),
    #[error("inversion to u24,u31,u33,u34 failed: {0}")]
    Inversion(String),
    #[error("no convergence: {0}")]
    NoConvergence(String),
    #[error("invalid input: {0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, IdError>;

// ---------------------------------------------------------------------------------------------
// Model
// ---------------------------------------------------------------------------------------------

/// Input of `skybus analyze identification`.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentificationInput {
    pub config: IdentConfig,
    /// Recorded data (CSV text); None → simulate from `config.truth`.
    pub csv: Option<String>,
    pub noise_scale: f64,
    pub trials: usize,
    pub seed: u64,
    pub choice: KChoice,
}

impl IdentificationInput {
    pub fn new(
        config_toml: &str,
        csv: Option<String>,
        noise_scale: f64,
        trials: usize,
        seed: u64,
    ) -> Result<Self> {
        Ok(IdentificationInput {
            config: parse_config(config_toml)?,
            csv,
            noise_scale,
            trials,
            seed,
            choice: KChoice::LeastTrace,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg_text() -> String {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../..",
            "/config/aircraft/tu154b-longitudinal.toml"
        );
        std::fs::read_to_string(p).expect("config/aircraft/tu154b-longitudinal.toml")
    }

    fn cfg() -> IdentConfig {
        parse_config(&cfg_text()).unwrap()
    }

    fn rel(a: &Unknowns, b: &Unknowns) -> f64 {
        rel_diff(a, b)
    }

    #[test]
    fn char_coeffs_match_matrix() {
        let c = cfg();
        let um = c.known.matrix(&c.truth);
        let g = eigen_groups(&um).unwrap();
        let v = vieta(g.fast, g.slow);
        let a = char_coeffs(&c.known, &c.truth);
        for i in 0..4 {
            assert!(
                (v[i] - a[i]).abs() < 1e-10 * (1.0 + a[i].abs()),
                "{v:?} {a:?}"
            );
        }
    }

    #[test]
    fn inversion_round_trip_random() {
        let c = cfg();
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let un = rand_distr::Uniform::new(-1.0, 1.0);
        let mut tested = 0;
        for _ in 0..2000 {
            let f = |r: &mut ChaCha8Rng, base: f64| base * (1.0 + 0.8 * un.sample(r));
            let kn = KnownElements {
                a11: f(&mut rng, c.known.a11),
                a12: f(&mut rng, c.known.a12),
                a14: f(&mut rng, c.known.a14),
                a21: f(&mut rng, c.known.a21),
                b: c.known.b,
            };
            let u = Unknowns {
                u24: f(&mut rng, c.truth.u24),
                u31: f(&mut rng, c.truth.u31),
                u33: f(&mut rng, c.truth.u33),
                u34: f(&mut rng, c.truth.u34),
            };
            if eigen_groups(&kn.matrix(&u)).is_err() {
                continue; // not admissible (not two separated complex pairs)
            }
            let co = char_coeffs(&kn, &u);
            let inv = invert_coefficients(&kn, &co, &u).unwrap();
            assert!(
                rel(&inv.unknowns, &u) < 1e-8,
                "{:?} vs {:?}",
                inv.unknowns,
                u
            );
            assert!(inv.numeric_agreement < 1e-8, "numeric {:?}", inv.numeric);
            // the other root reproduces the same polynomial
            let co2 = char_coeffs(&kn, &inv.other);
            for i in 0..4 {
                assert!((co2[i] - co[i]).abs() < 1e-8 * (1.0 + co[i].abs()));
            }
            tested += 1;
        }
        assert!(tested > 200, "only {tested} admissible");
    }

    #[test]
    fn splitting_properties() {
        let c = cfg();
        let um = c.known.matrix(&c.truth);
        let var = c.noise.sigma.map(|s| s * s);
        let ranked = rank_splittings(&um, &c.known.b_vec(), &var).unwrap();
        assert!(ranked.len() >= 2);
        let g = eigen_groups(&um).unwrap();
        for s in &ranked {
            // U = K Λ M, Nσ U = Ψσ Nσ, β equal to the eigenvalues
            let mut lam = Matrix4::zeros();
            lam.fixed_view_mut::<2, 2>(0, 0).copy_from(&s.lambda[0]);
            lam.fixed_view_mut::<2, 2>(2, 2).copy_from(&s.lambda[1]);
            assert!((s.k * lam * s.m - um).norm() < 1e-9 * um.norm());
            for (i, pair) in [g.fast, g.slow].iter().enumerate() {
                let (b1, b2) = s.beta[i];
                assert!((b1 - pair.0).abs() < 1e-9 && (b2 - pair.1).abs() < 1e-9);
                let psi = Matrix2::new(b1, -b2, b2, b1);
                assert!((s.l[i] * s.lambda[i] * s.l[i].try_inverse().unwrap() - psi).norm() < 1e-9);
                assert!((s.n[i] * um - psi * s.n[i]).norm() < 1e-9 * s.n[i].norm() * um.norm());
            }
        }
    }

    #[test]
    fn noise_free_round_trip() {
        let c = cfg();
        let rec = simulate(&c.known, &c.truth, &c.simulation, &c.noise.sigma, 0.0, 1).unwrap();
        let e = identify(
            &c.known,
            &c.prior,
            &rec,
            &c.noise.sigma,
            KChoice::LeastTrace,
            &c.estimation,
        )
        .unwrap();
        let r = rel(&e.unknowns, &c.truth);
        assert!(r < 1e-6, "rel err {r:e}: {:?} vs {:?}", e.unknowns, c.truth);
        assert!(e.inversion_check < 1e-8);
        // also with the worst K
        let e2 = identify(
            &c.known,
            &c.prior,
            &rec,
            &c.noise.sigma,
            KChoice::WorstTrace,
            &c.estimation,
        )
        .unwrap();
        assert!(rel(&e2.unknowns, &c.truth) < 1e-6);
    }

    #[test]
    fn monte_carlo_unbiased_and_k_comparison() {
        let c = cfg();
        let trials = 12;
        let s = monte_carlo(
            &c,
            1.0,
            trials,
            1000,
            &[KChoice::LeastTrace, KChoice::WorstTrace],
        )
        .unwrap();
        let truth = c.truth.to_array();
        for m in &s {
            assert_eq!(m.failures, 0);
            for i in 0..4 {
                // mean within 3 standard errors of the truth
                let se = m.std[i] / (trials as f64).sqrt();
                assert!(
                    (m.mean[i] - truth[i]).abs() < 3.5 * se + 1e-12,
                    "param {i}: mean {} truth {} se {}",
                    m.mean[i],
                    truth[i],
                    se
                );
                // reported std agrees with the MC spread (loose at 12 trials; 40 trials: within 10 %)
                let ratio = m.mean_reported_std[i] / m.std[i];
                assert!(
                    ratio > 0.5 && ratio < 2.0,
                    "param {i}: reported/MC std {ratio}"
                );
            }
        }
        // Identity weight: the estimate is invariant to K (see module docs)
        for i in 0..4 {
            let r = s[1].std[i] / s[0].std[i];
            assert!(
                (r - 1.0).abs() < 1e-6,
                "param {i}: worst/best std ratio {r}"
            );
        }
    }

    #[test]
    fn bad_inputs_are_errors() {
        let c = cfg();
        // too short
        let mut sc = c.simulation.clone();
        sc.duration_s = 20.0;
        let rec = simulate(&c.known, &c.truth, &sc, &c.noise.sigma, 1.0, 3).unwrap();
        assert!(matches!(
            identify(
                &c.known,
                &c.prior,
                &rec,
                &c.noise.sigma,
                KChoice::LeastTrace,
                &c.estimation
            ),
            Err(IdError::TooShort(_))
        ));
        // no excitation: singular S
        let mut sc = c.simulation.clone();
        sc.excitation.clear();
        let rec = simulate(&c.known, &c.truth, &sc, &c.noise.sigma, 0.0, 3).unwrap();
        let r = identify(
            &c.known,
            &c.prior,
            &rec,
            &c.noise.sigma,
            KChoice::LeastTrace,
            &c.estimation,
        );
        assert!(matches!(r, Err(IdError::NotIdentifiable { .. })), "{r:?}");
        // non-finite
        let mut rec = simulate(&c.known, &c.truth, &c.simulation, &c.noise.sigma, 1.0, 3).unwrap();
        rec.x[10][2] = f64::NAN;
        assert!(matches!(
            identify(
                &c.known,
                &c.prior,
                &rec,
                &c.noise.sigma,
                KChoice::LeastTrace,
                &c.estimation
            ),
            Err(IdError::NonFinite(_))
        ));
        // CSV errors carry line numbers
        let e = parse_csv("t_s,x1,x2,x3,x4,u\n0,1,2,3,4,5\n0.1,1,2,inf,4,5\n").unwrap_err();
        assert!(matches!(e, IdError::Csv { line: 3, .. }), "{e}");
        let e = parse_csv("t_s,x1,x2,x3,x4,u\n0,1,2,3,4\n").unwrap_err();
        assert!(matches!(e, IdError::Csv { line: 2, .. }), "{e}");
        let e = parse_csv("time,a\n").unwrap_err();
        assert!(matches!(e, IdError::Csv { line: 1, .. }), "{e}");
        let e = parse_csv("t_s,x1,x2,x3,x4,u\n0,1,2,3,4,5\n").unwrap_err();
        assert!(matches!(e, IdError::TooShort(_)), "{e}");
        // eigenvalue groups not separated: make the two pairs coincide
        let mut kn = c.known;
        kn.a21 = 0.0;
        assert!(eigen_groups(&kn.matrix(&c.truth)).is_err() || kn.validate().is_err());
        let um = Matrix4::from_diagonal(&Vector4::new(-1.0, -1.0, -2.0, -2.0));
        assert!(matches!(eigen_groups(&um), Err(IdError::NotSeparated(_))));
        // pairs close together
        let blk = |re: f64, im: f64| Matrix2::new(re, -im, im, re);
        let mut um = Matrix4::zeros();
        um.fixed_view_mut::<2, 2>(0, 0).copy_from(&blk(-0.5, 1.0));
        um.fixed_view_mut::<2, 2>(2, 2).copy_from(&blk(-0.5, 1.01));
        assert!(matches!(eigen_groups(&um), Err(IdError::NotSeparated(_))));
        // config: unknown field rejected
        assert!(parse_config(&format!("{}\nbogus = 1\n", cfg_text())).is_err());
    }
}
