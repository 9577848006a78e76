//! Identification of the longitudinal dynamics by modal splitting — Kasyanov & Efremov,
//! "Identification of aircraft longitudinal dynamics by splitting" (`docs/papers.md`, row 7).
//!
//! Pure library: model, splitting (eq. 3–8), choice of the transforming matrix K by the trace
//! of the transformed noise covariance, Gauss–Newton estimation of each 2-state subsystem with
//! sensitivity equations and the estimate's covariance (eq. 10–11), Vieta + inversion to the
//! four poorly known elements, a seeded flight-data simulator, a CSV reader, and
//! [`analyze_json`] for `skybus analyze identification`. Full write-up: `docs/identification.md`.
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

use nalgebra::{Complex, Matrix2, Matrix4, SMatrix, SVector, Vector2, Vector4};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use serde_json::{json, Value};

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

/// The four poorly known elements of U.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Unknowns {
    pub u24: f64,
    pub u31: f64,
    pub u33: f64,
    pub u34: f64,
}

impl Unknowns {
    pub fn to_array(&self) -> [f64; 4] {
        [self.u24, self.u31, self.u33, self.u34]
    }
    pub fn from_array(a: [f64; 4]) -> Self {
        Unknowns {
            u24: a[0],
            u31: a[1],
            u33: a[2],
            u34: a[3],
        }
    }
    fn to_json(self) -> Value {
        json!({"u24": self.u24, "u31": self.u31, "u33": self.u33, "u34": self.u34})
    }
}

/// The known part of the model: a11, a12, a14, a21 and the control vector b.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct KnownElements {
    pub a11: f64,
    pub a12: f64,
    pub a14: f64,
    pub a21: f64,
    /// Control column b (response of V̇, θ̇, ω̇_z, α̇ to the elevator, per rad).
    pub b: [f64; 4],
}

impl KnownElements {
    /// The full state matrix U for given unknowns (structure in the module docs).
    pub fn matrix(&self, u: &Unknowns) -> Matrix4<f64> {
        Matrix4::new(
            self.a11, self.a12, 0.0, self.a14, //
            self.a21, 0.0, 0.0, u.u24, //
            u.u31, 0.0, u.u33, u.u34, //
            -self.a21, 0.0, 1.0, -u.u24,
        )
    }
    pub fn b_vec(&self) -> Vector4<f64> {
        Vector4::from(self.b)
    }
    fn validate(&self) -> Result<()> {
        let v = [
            self.a11, self.a12, self.a14, self.a21, self.b[0], self.b[1], self.b[2], self.b[3],
        ];
        if v.iter().any(|x| !x.is_finite()) {
            return Err(IdError::NonFinite("known elements / b".into()));
        }
        for (n, x) in [("a12", self.a12), ("a14", self.a14), ("a21", self.a21)] {
            if x.abs() < 1e-12 {
                return Err(IdError::Config(format!(
                    "{n} must be nonzero (the inversion divides by it)"
                )));
            }
        }
        if self.b.iter().all(|x| *x == 0.0) {
            return Err(IdError::Config(
                "b is zero: the elevator does not act".into(),
            ));
        }
        Ok(())
    }
}

/// Characteristic polynomial λ⁴ + a1λ³ + a2λ² + a3λ + a4 of U (closed form, module docs).
pub fn char_coeffs(k: &KnownElements, u: &Unknowns) -> [f64; 4] {
    let (a11, a12, a14, a21) = (k.a11, k.a12, k.a14, k.a21);
    let (u24, u31, u33, u34) = (u.u24, u.u31, u.u33, u.u34);
    let g = a21 * (a12 - a14);
    [
        -a11 + u24 - u33,
        a11 * u33 - g - u24 * (a11 + u33) - u34,
        a11 * u24 * u33 + a11 * u34 - a14 * u31 + g * u33,
        a12 * (a21 * u34 - u24 * u31),
    ]
}

/// Vieta: coefficients from the two complex pairs β1 ± iβ2 (fast) and γ1 ± iγ2 (slow).
pub fn vieta(fast: (f64, f64), slow: (f64, f64)) -> [f64; 4] {
    let (p1, q1) = (-2.0 * fast.0, fast.0 * fast.0 + fast.1 * fast.1);
    let (p2, q2) = (-2.0 * slow.0, slow.0 * slow.0 + slow.1 * slow.1);
    [p1 + p2, q1 + q2 + p1 * p2, p1 * q2 + p2 * q1, q1 * q2]
}

/// Result of the inversion coefficients → unknowns.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Inversion {
    /// Closed-form root nearest to the reference u24.
    pub unknowns: Unknowns,
    /// The other root of the quadratic (same characteristic polynomial).
    pub other: Unknowns,
    /// Newton solve of the four polynomial equations from the reference.
    pub numeric: Unknowns,
    /// max relative difference closed form vs numeric (NaN if Newton went to the other root).
    pub numeric_agreement: f64,
}

fn branch(k: &KnownElements, c: &[f64; 4], u24: f64) -> Unknowns {
    let (a11, a12, a14, a21) = (k.a11, k.a12, k.a14, k.a21);
    let s = c[0] + a11;
    let g = a21 * (a12 - a14);
    let a1c = -(c[1] + g + a11 * s);
    let a2c = -(c[2] - a11 * a1c);
    let u33 = u24 - s;
    let u34 = a1c - u24 * u33;
    let u31 = (a2c + g * u33) / a14;
    Unknowns { u24, u31, u33, u34 }
}

/// Closed-form inversion (quadratic in u24), root selection by `reference.u24`, Newton check.
pub fn invert_coefficients(
    k: &KnownElements,
    c: &[f64; 4],
    reference: &Unknowns,
) -> Result<Inversion> {
    if c.iter().any(|x| !x.is_finite()) {
        return Err(IdError::NonFinite("characteristic coefficients".into()));
    }
    let (a11, a12, a14, a21) = (k.a11, k.a12, k.a14, k.a21);
    let s = c[0] + a11;
    let g = a21 * (a12 - a14);
    let a1c = -(c[1] + g + a11 * s);
    let a2c = -(c[2] - a11 * a1c);
    let qa = -a12 * a21 / a14;
    let qb = -(a2c - a12 * a21 * s) / a14;
    let qc = a21 * a1c - c[3] / a12;
    let disc = qb * qb - 4.0 * qa * qc;
    let scale = (qb * qb).max((4.0 * qa * qc).abs()).max(f64::MIN_POSITIVE);
    if disc < -1e-10 * scale {
        return Err(IdError::Inversion(format!(
            "discriminant {disc:e} < 0: these coefficients are not reachable with the known a11,a12,a14,a21"
        )));
    }
    let sq = disc.max(0.0).sqrt();
    // numerically stable pair of roots
    let qq = -0.5 * (qb + qb.signum() * sq);
    let r1 = if qq != 0.0 { qc / qq } else { 0.0 };
    let r2 = qq / qa;
    let (near, far) = if (r1 - reference.u24).abs() <= (r2 - reference.u24).abs() {
        (r1, r2)
    } else {
        (r2, r1)
    };
    let unknowns = branch(k, c, near);
    let other = branch(k, c, far);
    let numeric = newton_invert(k, c, reference);
    let numeric_agreement = match numeric {
        Some(n) => rel_diff(&n, &unknowns),
        None => f64::NAN,
    };
    Ok(Inversion {
        unknowns,
        other,
        numeric: numeric.unwrap_or(unknowns),
        numeric_agreement,
    })
}

fn rel_diff(a: &Unknowns, b: &Unknowns) -> f64 {
    let (a, b) = (a.to_array(), b.to_array());
    (0..4)
        .map(|i| (a[i] - b[i]).abs() / b[i].abs().max(1e-12))
        .fold(0.0, f64::max)
}

/// Newton on char_coeffs(u) = c from `start` (analytic Jacobian). None if it fails.
pub fn newton_invert(k: &KnownElements, c: &[f64; 4], start: &Unknowns) -> Option<Unknowns> {
    let mut u = *start;
    for _ in 0..100 {
        let f = char_coeffs(k, &u);
        let r = Vector4::new(f[0] - c[0], f[1] - c[1], f[2] - c[2], f[3] - c[3]);
        let (a11, a12, a14, a21) = (k.a11, k.a12, k.a14, k.a21);
        let g = a21 * (a12 - a14);
        // columns: d/du24, d/du31, d/du33, d/du34
        let j = Matrix4::new(
            1.0,
            0.0,
            -1.0,
            0.0, //
            -(a11 + u.u33),
            0.0,
            a11 - u.u24,
            -1.0, //
            a11 * u.u33,
            -a14,
            a11 * u.u24 + g,
            a11, //
            -a12 * u.u31,
            -a12 * u.u24,
            0.0,
            a12 * a21,
        );
        let d = j.lu().solve(&r)?;
        let a = u.to_array();
        let n = [a[0] - d[0], a[1] - d[1], a[2] - d[2], a[3] - d[3]];
        u = Unknowns::from_array(n);
        if !n.iter().all(|x| x.is_finite()) {
            return None;
        }
        if (0..4).all(|i| d[i].abs() <= 1e-14 * (1.0 + n[i].abs())) {
            break;
        }
    }
    let f = char_coeffs(k, &u);
    let ok = (0..4).all(|i| (f[i] - c[i]).abs() <= 1e-9 * (1.0 + c[i].abs()));
    ok.then_some(u)
}

// ---------------------------------------------------------------------------------------------
// Eigenvalue groups and splitting (eq. 3–8)
// ---------------------------------------------------------------------------------------------

/// The two complex pairs of U, (re, im>0): fast (larger modulus) and slow.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EigenGroups {
    pub fast: (f64, f64),
    pub slow: (f64, f64),
}

/// Minimum relative distance |λ_fast − λ_slow| / |λ_fast| accepted as "separated".
pub const MIN_SEPARATION: f64 = 0.05;

pub fn eigen_groups(u: &Matrix4<f64>) -> Result<EigenGroups> {
    if u.iter().any(|x| !x.is_finite()) {
        return Err(IdError::NonFinite("state matrix U".into()));
    }
    let ev = u.complex_eigenvalues();
    let mut v: Vec<Complex<f64>> = ev.iter().cloned().collect();
    v.sort_by(|a, b| {
        b.norm()
            .partial_cmp(&a.norm())
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    let scale = v[0].norm().max(1e-300);
    for p in [&v[0..2], &v[2..4]] {
        let conj = (p[0] - p[1].conj()).norm() <= 1e-7 * scale;
        if !conj || p[0].im.abs() <= 1e-9 * scale {
            return Err(IdError::NotSeparated(format!(
                "eigenvalues {:?} are not two complex-conjugate pairs ordered by modulus",
                v.iter().map(|c| (c.re, c.im)).collect::<Vec<_>>()
            )));
        }
    }
    let mut dmin = f64::INFINITY;
    for a in &v[0..2] {
        for b in &v[2..4] {
            dmin = dmin.min((a - b).norm());
        }
    }
    if dmin / scale < MIN_SEPARATION {
        return Err(IdError::NotSeparated(format!(
            "min |λ_fast − λ_slow| / |λ_fast| = {:.3e} < {MIN_SEPARATION} (fast {:.4}±{:.4}i, slow {:.4}±{:.4}i)",
            dmin / scale, v[0].re, v[0].im.abs(), v[2].re, v[2].im.abs()
        )));
    }
    Ok(EigenGroups {
        fast: (v[0].re, v[0].im.abs()),
        slow: (v[2].re, v[2].im.abs()),
    })
}

/// Δ(U) = (U − λI)(U − λ̄I) = U² − 2Re λ·U + |λ|²·I for the *other* group's pair.
pub fn delta_matrix(u: &Matrix4<f64>, pair: (f64, f64)) -> Matrix4<f64> {
    u * u - u * (2.0 * pair.0) + Matrix4::identity() * (pair.0 * pair.0 + pair.1 * pair.1)
}

/// One admissible splitting: K = (K1^{i1 j1} K2^{i2 j2}), M = K⁻¹, Λσ, Lσ, Nσ = Lσ Mσ, Hσ = Nσ b.
#[derive(Debug, Clone, PartialEq)]
pub struct Splitting {
    /// 1-based column indices of Δ1(U) forming K1 (fast).
    pub k1_columns: (usize, usize),
    /// 1-based column indices of Δ2(U) forming K2 (slow).
    pub k2_columns: (usize, usize),
    pub k: Matrix4<f64>,
    pub m: Matrix4<f64>,
    pub lambda: [Matrix2<f64>; 2],
    /// (β1, β2) of each subsystem: eigenvalue β1 ± iβ2 of Λσ.
    pub beta: [(f64, f64); 2],
    pub l: [Matrix2<f64>; 2],
    pub n: [SMatrix<f64, 2, 4>; 2],
    pub h: [Vector2<f64>; 2],
    /// Nσ D_ξ Nσᵀ (per-sample noise covariance of the new variables).
    pub noise_cov: [Matrix2<f64>; 2],
    /// Cross covariance N1 D_ξ N2ᵀ.
    pub noise_cross: Matrix2<f64>,
    /// tr(N1 D N1ᵀ) + tr(N2 D N2ᵀ): the paper's choice criterion.
    pub noise_trace: f64,
}

const PAIRS: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

fn pair_admissible(d: &Matrix4<f64>, (i, j): (usize, usize)) -> bool {
    let c =
        SMatrix::<f64, 4, 2>::from_columns(&[d.column(i).into_owned(), d.column(j).into_owned()]);
    let sv = c.singular_values();
    let smax = sv.max();
    let dn = d.norm();
    smax > 0.0 && sv.min() > 1e-9 * dn
}

/// Build the splitting for 0-based column pairs; None if not admissible.
pub fn split_with(
    u: &Matrix4<f64>,
    b: &Vector4<f64>,
    groups: &EigenGroups,
    noise_var: &[f64; 4],
    c1: (usize, usize),
    c2: (usize, usize),
) -> Option<Splitting> {
    let d1 = delta_matrix(u, groups.slow);
    let d2 = delta_matrix(u, groups.fast);
    if !pair_admissible(&d1, c1) || !pair_admissible(&d2, c2) {
        return None;
    }
    let k = Matrix4::from_columns(&[
        d1.column(c1.0).into_owned(),
        d1.column(c1.1).into_owned(),
        d2.column(c2.0).into_owned(),
        d2.column(c2.1).into_owned(),
    ]);
    let m: Matrix4<f64> = k.try_inverse()?;
    if m.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let dxi = Matrix4::from_diagonal(&Vector4::from(*noise_var));
    let mut lambda = [Matrix2::zeros(); 2];
    let mut beta = [(0.0, 0.0); 2];
    let mut l = [Matrix2::zeros(); 2];
    let mut n = [SMatrix::<f64, 2, 4>::zeros(); 2];
    let mut h = [Vector2::zeros(); 2];
    let mut cov = [Matrix2::zeros(); 2];
    for s in 0..2 {
        let ks = k.fixed_view::<4, 2>(0, 2 * s).into_owned();
        let ms = m.fixed_view::<2, 4>(2 * s, 0).into_owned();
        let lam = ms * u * ks;
        let b1 = 0.5 * lam.trace();
        let det = lam.determinant();
        let b2sq = det - b1 * b1;
        if b2sq <= 0.0 || lam[(1, 0)].abs() < 1e-300 {
            return None;
        }
        let b2 = b2sq.sqrt();
        let ls = Matrix2::new(lam[(1, 0)], b1 - lam[(0, 0)], 0.0, b2);
        let ns = ls * ms;
        lambda[s] = lam;
        beta[s] = (b1, b2);
        l[s] = ls;
        n[s] = ns;
        h[s] = ns * b;
        cov[s] = ns * dxi * ns.transpose();
    }
    let noise_cross = n[0] * dxi * n[1].transpose();
    Some(Splitting {
        k1_columns: (c1.0 + 1, c1.1 + 1),
        k2_columns: (c2.0 + 1, c2.1 + 1),
        k,
        m,
        lambda,
        beta,
        l,
        n,
        h,
        noise_trace: cov[0].trace() + cov[1].trace(),
        noise_cov: cov,
        noise_cross,
    })
}

/// All admissible K (i<j column pairs for K1 and K2), ranked by the noise trace (least first).
pub fn rank_splittings(
    u: &Matrix4<f64>,
    b: &Vector4<f64>,
    noise_var: &[f64; 4],
) -> Result<Vec<Splitting>> {
    let groups = eigen_groups(u)?;
    let mut out = Vec::new();
    for c1 in PAIRS {
        for c2 in PAIRS {
            if let Some(s) = split_with(u, b, &groups, noise_var, c1, c2) {
                out.push(s);
            }
        }
    }
    if out.is_empty() {
        return Err(IdError::NoAdmissibleK(
            "no pair of columns of Δ1(U), Δ2(U) gives an invertible K".into(),
        ));
    }
    out.sort_by(|a, b| {
        a.noise_trace
            .partial_cmp(&b.noise_trace)
            .unwrap_or(std::cmp::Ordering::Equal)
    });
    Ok(out)
}

// ---------------------------------------------------------------------------------------------
// Records, simulator, CSV
// ---------------------------------------------------------------------------------------------

/// A uniformly sampled record; u is held constant over [t_k, t_k+1) (zero-order hold).
#[derive(Debug, Clone, PartialEq)]
pub struct Record {
    pub t: Vec<f64>,
    pub x: Vec<[f64; 4]>,
    pub u: Vec<f64>,
}

impl Record {
    pub fn dt(&self) -> f64 {
        self.t[1] - self.t[0]
    }
    pub fn duration(&self) -> f64 {
        self.t[self.t.len() - 1] - self.t[0]
    }
    /// Checks: length, finite values, strictly increasing uniform time.
    pub fn validate(&self) -> Result<()> {
        let n = self.t.len();
        if n != self.x.len() || n != self.u.len() {
            return Err(IdError::Invalid("t, x, u lengths differ".into()));
        }
        if n < MIN_SAMPLES {
            return Err(IdError::TooShort(format!("{n} samples < {MIN_SAMPLES}")));
        }
        for i in 0..n {
            if !self.t[i].is_finite()
                || !self.u[i].is_finite()
                || self.x[i].iter().any(|v| !v.is_finite())
            {
                return Err(IdError::NonFinite(format!(
                    "sample {i} (t = {})",
                    self.t[i]
                )));
            }
        }
        let dt = self.dt();
        if dt <= 0.0 {
            return Err(IdError::Invalid("time not increasing".into()));
        }
        for i in 1..n {
            let d = self.t[i] - self.t[i - 1];
            if (d - dt).abs() > 1e-6 * dt.max(1e-9) + 1e-9 {
                return Err(IdError::Invalid(format!(
                    "non-uniform sampling at sample {i}: dt {d} vs {dt}"
                )));
            }
        }
        Ok(())
    }
}

pub const MIN_SAMPLES: usize = 20;

/// Parse `t_s,x1,x2,x3,x4,u` CSV (header required; `#` comments and blank lines skipped).
pub fn parse_csv(text: &str) -> Result<Record> {
    let mut rec = Record {
        t: vec![],
        x: vec![],
        u: vec![],
    };
    let mut header_seen = false;
    let mut prev_t = f64::NEG_INFINITY;
    for (idx, raw) in text.lines().enumerate() {
        let line = idx + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = s.split(',').map(|x| x.trim()).collect();
        if !header_seen {
            let want = ["t_s", "x1", "x2", "x3", "x4", "u"];
            if f != want {
                return Err(IdError::Csv {
                    line,
                    msg: format!("header must be `t_s,x1,x2,x3,x4,u`, got `{s}`"),
                });
            }
            header_seen = true;
            continue;
        }
        if f.len() != 6 {
            return Err(IdError::Csv {
                line,
                msg: format!("expected 6 fields, got {}", f.len()),
            });
        }
        let mut v = [0.0; 6];
        for (k, fld) in f.iter().enumerate() {
            v[k] = fld.parse::<f64>().map_err(|e| IdError::Csv {
                line,
                msg: format!("field {} `{fld}`: {e}", k + 1),
            })?;
            if !v[k].is_finite() {
                return Err(IdError::Csv {
                    line,
                    msg: format!("field {} is not finite (`{fld}`)", k + 1),
                });
            }
        }
        if v[0] <= prev_t {
            return Err(IdError::Csv {
                line,
                msg: format!("time {} not after previous {}", v[0], prev_t),
            });
        }
        prev_t = v[0];
        rec.t.push(v[0]);
        rec.x.push([v[1], v[2], v[3], v[4]]);
        rec.u.push(v[5]);
    }
    if !header_seen {
        return Err(IdError::Csv {
            line: 0,
            msg: "empty file (no header)".into(),
        });
    }
    if rec.t.len() < MIN_SAMPLES {
        return Err(IdError::TooShort(format!(
            "{} data rows < {MIN_SAMPLES}",
            rec.t.len()
        )));
    }
    rec.validate()?;
    Ok(rec)
}

pub fn record_to_csv(rec: &Record) -> String {
    let mut s = String::from("t_s,x1,x2,x3,x4,u\n");
    for i in 0..rec.t.len() {
        let x = rec.x[i];
        s.push_str(&format!(
            "{},{:e},{:e},{:e},{:e},{:e}\n",
            rec.t[i], x[0], x[1], x[2], x[3], rec.u[i]
        ));
    }
    s
}

/// One elevator manoeuvre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Excitation {
    /// "3211" (3-2-1-1 multistep) or "doublet".
    pub kind: String,
    pub start_s: f64,
    /// Duration of the unit step.
    pub step_s: f64,
    pub amplitude_deg: f64,
}

impl Excitation {
    fn value(&self, t: f64) -> f64 {
        let pattern: &[(f64, f64)] = match self.kind.as_str() {
            "3211" => &[(3.0, 1.0), (2.0, -1.0), (1.0, 1.0), (1.0, -1.0)],
            _ => &[(1.0, 1.0), (1.0, -1.0)],
        };
        let mut t0 = self.start_s;
        for &(len, sign) in pattern {
            let t1 = t0 + len * self.step_s;
            if t >= t0 && t < t1 {
                return sign * self.amplitude_deg.to_radians();
            }
            t0 = t1;
        }
        0.0
    }
}

/// Simulation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimConfig {
    pub dt_s: f64,
    pub duration_s: f64,
    /// RK4 steps per sample interval.
    pub substeps: usize,
    pub excitation: Vec<Excitation>,
}

impl SimConfig {
    fn validate(&self) -> Result<()> {
        if !(self.dt_s > 0.0 && self.dt_s.is_finite())
            || !(self.duration_s > 0.0 && self.duration_s.is_finite())
        {
            return Err(IdError::Config(
                "dt_s and duration_s must be positive".into(),
            ));
        }
        if self.substeps == 0 {
            return Err(IdError::Config("substeps must be >= 1".into()));
        }
        for e in &self.excitation {
            if e.kind != "3211" && e.kind != "doublet" {
                return Err(IdError::Config(format!(
                    "excitation kind `{}` (want \"3211\" or \"doublet\")",
                    e.kind
                )));
            }
            if !(e.step_s > 0.0) || !e.amplitude_deg.is_finite() || !e.start_s.is_finite() {
                return Err(IdError::Config(
                    "excitation needs step_s > 0 and finite start/amplitude".into(),
                ));
            }
        }
        Ok(())
    }
    pub fn input(&self, t: f64) -> f64 {
        self.excitation.iter().map(|e| e.value(t)).sum()
    }
}

/// RK4 step matrices for ẇ = A w + B u with u constant over the step of length h, composed
/// `m` times: w(t+mh) = P w + Q u. (RK4 on a linear system with held input is exactly this.)
fn rk4_discretise<const D: usize>(
    a: &SMatrix<f64, D, D>,
    bv: &SVector<f64, D>,
    h: f64,
    m: usize,
) -> (SMatrix<f64, D, D>, SVector<f64, D>) {
    let x = a * h;
    let x2 = x * x;
    let x3 = x2 * x;
    let x4 = x3 * x;
    let id = SMatrix::<f64, D, D>::identity();
    let p = id + x + x2 * 0.5 + x3 * (1.0 / 6.0) + x4 * (1.0 / 24.0);
    let q = (id + x * 0.5 + x2 * (1.0 / 6.0) + x3 * (1.0 / 24.0)) * bv * h;
    let mut pm = id;
    let mut qm = SVector::<f64, D>::zeros();
    for _ in 0..m {
        qm = p * qm + q;
        pm = p * pm;
    }
    (pm, qm)
}

/// Simulate from trim (x = 0) with RK4 and add white measurement noise `sigma·noise_scale`.
pub fn simulate(
    k: &KnownElements,
    truth: &Unknowns,
    sim: &SimConfig,
    sigma: &[f64; 4],
    noise_scale: f64,
    seed: u64,
) -> Result<Record> {
    sim.validate()?;
    let n = (sim.duration_s / sim.dt_s).round() as usize + 1;
    if n < MIN_SAMPLES {
        return Err(IdError::TooShort(format!("simulation of {n} samples")));
    }
    let u_m = k.matrix(truth);
    let (p, q) = rk4_discretise::<4>(
        &u_m,
        &k.b_vec(),
        sim.dt_s / sim.substeps as f64,
        sim.substeps,
    );
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let std_n = Normal::new(0.0, 1.0).map_err(|e| IdError::Invalid(e.to_string()))?;
    let mut x = Vector4::zeros();
    let mut rec = Record {
        t: Vec::with_capacity(n),
        x: Vec::with_capacity(n),
        u: Vec::with_capacity(n),
    };
    for i in 0..n {
        let t = i as f64 * sim.dt_s;
        let u = sim.input(t);
        let mut meas = [0.0; 4];
        for j in 0..4 {
            meas[j] = x[j] + noise_scale * sigma[j] * std_n.sample(&mut rng);
        }
        rec.t.push(t);
        rec.x.push(meas);
        rec.u.push(u);
        x = p * x + q * u;
    }
    Ok(rec)
}

// ---------------------------------------------------------------------------------------------
// Estimation (eq. 10–11)
// ---------------------------------------------------------------------------------------------

/// Weight R of the criterion (10).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Weighting {
    /// R = I.
    Identity,
    /// R = (Nσ D Nσᵀ)⁻¹ (Markov weight; conformal-invariant like I).
    InverseNoise,
    /// R = diag(Nσ D Nσᵀ)⁻¹ — not rotation invariant: the only one for which K matters.
    DiagInverseNoise,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimationConfig {
    pub weighting: Weighting,
    /// RK4 steps per sample in the model/sensitivity integration.
    pub substeps: usize,
    pub max_gauss_newton: usize,
    pub max_outer: usize,
    /// Relative convergence tolerance of the outer (re-splitting) loop.
    pub tolerance: f64,
    /// The record must cover at least this many periods of the slow (a-priori) mode.
    pub min_slow_periods: f64,
}

impl Default for EstimationConfig {
    fn default() -> Self {
        EstimationConfig {
            weighting: Weighting::Identity,
            substeps: 10,
            max_gauss_newton: 60,
            max_outer: 60,
            tolerance: 1e-11,
            min_slow_periods: 1.0,
        }
    }
}

/// Which transforming matrix to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KChoice {
    /// Least trace of the noise covariance (the paper's proposal).
    LeastTrace,
    /// Largest trace among the admissible ones.
    WorstTrace,
    /// Explicit 1-based column pairs.
    Columns((usize, usize), (usize, usize)),
}

/// Fit of one subsystem: parameters p = (β1, β2, z01, z02).
#[derive(Debug, Clone, PartialEq)]
pub struct SubsystemFit {
    pub beta: (f64, f64),
    pub z0: [f64; 2],
    pub iterations: usize,
    pub rms_residual: f64,
    /// S = Σ Jᵀ R J and Σ Jᵀ R Σ R J (for the covariance).
    s: Matrix4<f64>,
    jac: Vec<SMatrix<f64, 2, 4>>,
    r: Matrix2<f64>,
}

const SUB_NAMES: [&str; 2] = ["fast", "slow"];

fn weight(w: Weighting, cov: &Matrix2<f64>) -> Matrix2<f64> {
    match w {
        Weighting::Identity => Matrix2::identity(),
        Weighting::InverseNoise => cov.try_inverse().unwrap_or_else(Matrix2::identity),
        Weighting::DiagInverseNoise => Matrix2::new(
            1.0 / cov[(0, 0)].max(1e-300),
            0.0,
            0.0,
            1.0 / cov[(1, 1)].max(1e-300),
        ),
    }
}

/// Model response and sensitivities: returns z_k and J_k = ∂z_k/∂p for all samples.
fn response(
    p: &[f64; 4],
    h: &Vector2<f64>,
    rec_u: &[f64],
    dt: f64,
    m: usize,
) -> (Vec<Vector2<f64>>, Vec<SMatrix<f64, 2, 4>>) {
    // augmented state w = (z, s_β1, s_β2, s_z01, s_z02), 10 states
    let (b1, b2) = (p[0], p[1]);
    let psi = Matrix2::new(b1, -b2, b2, b1);
    let jm = Matrix2::new(0.0, -1.0, 1.0, 0.0);
    let mut a = SMatrix::<f64, 10, 10>::zeros();
    for blk in 0..5 {
        a.fixed_view_mut::<2, 2>(2 * blk, 2 * blk).copy_from(&psi);
    }
    a.fixed_view_mut::<2, 2>(2, 0)
        .copy_from(&Matrix2::identity()); // ṡ_β1 = Ψ s + z
    a.fixed_view_mut::<2, 2>(4, 0).copy_from(&jm); // ṡ_β2 = Ψ s + J z
    let mut bv = SVector::<f64, 10>::zeros();
    bv[0] = h[0];
    bv[1] = h[1];
    let (pd, qd) = rk4_discretise::<10>(&a, &bv, dt / m as f64, m);
    let mut w = SVector::<f64, 10>::zeros();
    w[0] = p[2];
    w[1] = p[3];
    w[6] = 1.0; // s_z01(0) = e1
    w[9] = 1.0; // s_z02(0) = e2
    let n = rec_u.len();
    let mut z = Vec::with_capacity(n);
    let mut jac = Vec::with_capacity(n);
    // The augmented system is block lower triangular in 2×2 blocks (z drives both s_β; the
    // s_z0 evolve on their own, free of u), and so is its discretisation: step it by its seven
    // nonzero blocks (28 multiplications instead of the dense 100; this loop is most of the
    // identifier's time). The dense step stays for a discretisation that is not so structured.
    let blk = |r: usize, c: usize| pd.fixed_view::<2, 2>(2 * r, 2 * c).into_owned();
    let zero_blocks = [
        (0, 1),
        (0, 2),
        (0, 3),
        (0, 4),
        (1, 2),
        (1, 3),
        (1, 4),
        (2, 1),
    ]
    .into_iter()
    .chain([
        (2, 3),
        (2, 4),
        (3, 0),
        (3, 1),
        (3, 2),
        (3, 4),
        (4, 0),
        (4, 1),
        (4, 2),
        (4, 3),
    ]);
    let structured = zero_blocks
        .map(|(r, c)| blk(r, c))
        .chain([
            Matrix2::new(0.0, 0.0, qd[6], qd[7]),
            Matrix2::new(0.0, 0.0, qd[8], qd[9]),
        ])
        .all(|m| m.iter().all(|v| *v == 0.0));
    if structured {
        let (f0, f1, f2, f3, f4) = (blk(0, 0), blk(1, 1), blk(2, 2), blk(3, 3), blk(4, 4));
        let (c1, c2) = (blk(1, 0), blk(2, 0));
        let (q0, q1, q2) = (
            Vector2::new(qd[0], qd[1]),
            Vector2::new(qd[2], qd[3]),
            Vector2::new(qd[4], qd[5]),
        );
        let v = |i: usize| Vector2::new(w[i], w[i + 1]);
        let (mut z0, mut s1, mut s2, mut s3, mut s4) = (v(0), v(2), v(4), v(6), v(8));
        for &uk in rec_u.iter() {
            z.push(z0);
            jac.push(SMatrix::<f64, 2, 4>::new(
                s1[0], s2[0], s3[0], s4[0], s1[1], s2[1], s3[1], s4[1],
            ));
            let zn = f0 * z0 + q0 * uk;
            s1 = c1 * z0 + f1 * s1 + q1 * uk;
            s2 = c2 * z0 + f2 * s2 + q2 * uk;
            s3 = f3 * s3;
            s4 = f4 * s4;
            z0 = zn;
        }
    } else {
        for &uk in rec_u.iter() {
            z.push(Vector2::new(w[0], w[1]));
            jac.push(SMatrix::<f64, 2, 4>::new(
                w[2], w[4], w[6], w[8], w[3], w[5], w[7], w[9],
            ));
            w = pd * w + qd * uk;
        }
    }
    (z, jac)
}

fn criterion(zbar: &[Vector2<f64>], z: &[Vector2<f64>], r: &Matrix2<f64>) -> f64 {
    zbar.iter()
        .zip(z)
        .map(|(a, b)| {
            let e = a - b;
            (e.transpose() * r * e)[(0, 0)]
        })
        .sum()
}

/// Gauss–Newton on p = (β1, β2, z0) for one subsystem, from β at the splitting.
fn fit_subsystem(
    sub: usize,
    sp: &Splitting,
    rec: &Record,
    cfg: &EstimationConfig,
    start_beta: (f64, f64),
) -> Result<SubsystemFit> {
    let n_s = sp.n[sub];
    let zbar: Vec<Vector2<f64>> = rec.x.iter().map(|x| n_s * Vector4::from(*x)).collect();
    let r = weight(cfg.weighting, &sp.noise_cov[sub]);
    let dt = rec.dt();
    let mut p = [start_beta.0, start_beta.1, zbar[0][0], zbar[0][1]];
    // z0 is linear: one least-squares step on it first is implied by GN's first iteration.
    let (mut z, mut jac) = response(&p, &sp.h[sub], &rec.u, dt, cfg.substeps);
    let mut phi = criterion(&zbar, &z, &r);
    let mut iterations = 0;
    let mut converged = false;
    for it in 0..cfg.max_gauss_newton {
        iterations = it + 1;
        let mut s = Matrix4::zeros();
        let mut g = Vector4::zeros();
        for k in 0..zbar.len() {
            let jr = jac[k].transpose() * r;
            s += jr * jac[k];
            g += jr * (zbar[k] - z[k]);
        }
        check_identifiable(&s, SUB_NAMES[sub])?;
        let dp = s
            .clone()
            .cholesky()
            .map(|c| c.solve(&g))
            .or_else(|| s.lu().solve(&g))
            .ok_or(IdError::NotIdentifiable {
                subsystem: SUB_NAMES[sub],
                min_eig: 0.0,
            })?;
        let mut lam = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            let pn = [
                p[0] + lam * dp[0],
                p[1] + lam * dp[1],
                p[2] + lam * dp[2],
                p[3] + lam * dp[3],
            ];
            let (zn, jn) = response(&pn, &sp.h[sub], &rec.u, dt, cfg.substeps);
            let phin = criterion(&zbar, &zn, &r);
            if phin.is_finite() && phin <= phi * (1.0 + 1e-12) + 1e-300 {
                let small = (0..4).all(|i| (lam * dp[i]).abs() <= 1e-13 * (1.0 + pn[i].abs()));
                p = pn;
                z = zn;
                jac = jn;
                let rel = (phi - phin).abs() / phi.max(1e-300);
                phi = phin;
                accepted = true;
                if small || rel < 1e-15 || phi <= 1e-300 {
                    converged = true;
                }
                break;
            }
            lam *= 0.5;
        }
        if !accepted {
            converged = true; // no descent possible: at the minimum to rounding
        }
        if converged {
            break;
        }
    }
    if !p.iter().all(|v| v.is_finite()) {
        return Err(IdError::NonFinite(format!(
            "{} subsystem estimate",
            SUB_NAMES[sub]
        )));
    }
    if !converged {
        return Err(IdError::NoConvergence(format!(
            "Gauss–Newton, {} subsystem, {} iterations",
            SUB_NAMES[sub], iterations
        )));
    }
    if p[1] <= 0.0 {
        return Err(IdError::NotSeparated(format!(
            "{} subsystem estimate β2 = {} is not an oscillatory pair",
            SUB_NAMES[sub], p[1]
        )));
    }
    // final S at the estimate
    let mut s = Matrix4::zeros();
    for k in 0..zbar.len() {
        s += jac[k].transpose() * r * jac[k];
    }
    check_identifiable(&s, SUB_NAMES[sub])?;
    let rms = (phi / zbar.len() as f64).sqrt();
    Ok(SubsystemFit {
        beta: (p[0], p[1]),
        z0: [p[2], p[3]],
        iterations,
        rms_residual: rms,
        s,
        jac,
        r,
    })
}

fn check_identifiable(s: &Matrix4<f64>, subsystem: &'static str) -> Result<()> {
    let d: Vec<f64> = (0..4).map(|i| s[(i, i)]).collect();
    if d.iter().any(|v| !(v.is_finite()) || *v <= 0.0) {
        return Err(IdError::NotIdentifiable {
            subsystem,
            min_eig: 0.0,
        });
    }
    let mut sn = *s;
    for i in 0..4 {
        for j in 0..4 {
            sn[(i, j)] /= (d[i] * d[j]).sqrt();
        }
    }
    let ev = sn.symmetric_eigenvalues();
    let min = ev.min();
    if !(min > 1e-10) {
        return Err(IdError::NotIdentifiable {
            subsystem,
            min_eig: min,
        });
    }
    Ok(())
}

/// The identification result.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub unknowns: Unknowns,
    /// Covariance of (u24, u31, u33, u34), fixed-point corrected.
    pub cov: Matrix4<f64>,
    pub std: Unknowns,
    /// Estimated pairs (fast, slow) and the coefficients from Vieta.
    pub eig: EigenGroups,
    pub coeffs: [f64; 4],
    pub splitting: Splitting,
    pub fits: [SubsystemFit; 2],
    pub outer_iterations: usize,
    /// Closed form vs Newton check of the final inversion.
    pub inversion_check: f64,
}

fn choose(ranked: &[Splitting], choice: KChoice) -> Result<((usize, usize), (usize, usize))> {
    let s = match choice {
        KChoice::LeastTrace => &ranked[0],
        KChoice::WorstTrace => &ranked[ranked.len() - 1],
        KChoice::Columns(a, b) => ranked
            .iter()
            .find(|s| s.k1_columns == a && s.k2_columns == b)
            .ok_or_else(|| {
                IdError::NoAdmissibleK(format!("K1^{:?} K2^{:?} is not admissible", a, b))
            })?,
    };
    Ok((
        (s.k1_columns.0 - 1, s.k1_columns.1 - 1),
        (s.k2_columns.0 - 1, s.k2_columns.1 - 1),
    ))
}

struct Pass {
    unknowns: Unknowns,
    sp: Splitting,
    fits: [SubsystemFit; 2],
    eig: EigenGroups,
    coeffs: [f64; 4],
    check: f64,
}

/// One pass: split at `cur`, fit both subsystems, Vieta, invert (root nearest `cur.u24`).
fn one_pass(
    k: &KnownElements,
    cur: &Unknowns,
    cols: ((usize, usize), (usize, usize)),
    rec: &Record,
    var: &[f64; 4],
    cfg: &EstimationConfig,
) -> Result<Pass> {
    let um = k.matrix(cur);
    let groups = eigen_groups(&um)?;
    let sp = split_with(&um, &k.b_vec(), &groups, var, cols.0, cols.1).ok_or_else(|| {
        IdError::NoAdmissibleK(format!(
            "K1^{:?} K2^{:?} not admissible at the current estimate",
            cols.0, cols.1
        ))
    })?;
    let f0 = fit_subsystem(0, &sp, rec, cfg, sp.beta[0])?;
    let f1 = fit_subsystem(1, &sp, rec, cfg, sp.beta[1])?;
    let eig = EigenGroups {
        fast: f0.beta,
        slow: f1.beta,
    };
    let coeffs = vieta(eig.fast, eig.slow);
    let inv = invert_coefficients(k, &coeffs, cur)?;
    Ok(Pass {
        unknowns: inv.unknowns,
        sp,
        fits: [f0, f1],
        eig,
        coeffs,
        check: inv.numeric_agreement,
    })
}

fn unknowns_from_betas(k: &KnownElements, b: &[f64; 4], reference: &Unknowns) -> Result<Unknowns> {
    let c = vieta((b[0], b[1]), (b[2], b[3]));
    Ok(invert_coefficients(k, &c, reference)?.unknowns)
}

/// Relative fixed-point residual accepted when no further descent is possible.
pub const FIXED_POINT_FLOOR: f64 = 1e-7;

/// Full identification: a-priori split, K choice, outer fixed-point loop, covariance.
pub fn identify(
    k: &KnownElements,
    prior: &Unknowns,
    rec: &Record,
    sigma: &[f64; 4],
    choice: KChoice,
    cfg: &EstimationConfig,
) -> Result<Estimate> {
    k.validate()?;
    rec.validate()?;
    if prior.to_array().iter().any(|v| !v.is_finite())
        || sigma.iter().any(|v| !v.is_finite() || *v < 0.0)
    {
        return Err(IdError::NonFinite("prior or noise sigma".into()));
    }
    let var = [
        sigma[0].powi(2),
        sigma[1].powi(2),
        sigma[2].powi(2),
        sigma[3].powi(2),
    ];
    let var_split = var.map(|v| if v > 0.0 { v } else { 1.0 }); // ranking needs some metric
    let um0 = k.matrix(prior);
    let groups0 = eigen_groups(&um0)?;
    let slow_period = 2.0 * std::f64::consts::PI / groups0.slow.1;
    if rec.duration() < cfg.min_slow_periods * slow_period {
        return Err(IdError::TooShort(format!(
            "record {:.1} s < {} × slow-mode period {:.1} s",
            rec.duration(),
            cfg.min_slow_periods,
            slow_period
        )));
    }
    if rec.dt() * groups0.fast.0.hypot(groups0.fast.1) > 1.0 {
        return Err(IdError::Invalid(format!(
            "sampling dt {} s too coarse for the fast mode |λ| = {:.3}",
            rec.dt(),
            groups0.fast.0.hypot(groups0.fast.1)
        )));
    }
    let ranked = rank_splittings(&um0, &k.b_vec(), &var_split)?;
    let cols = choose(&ranked, choice)?;
    // Fixed point u* = F(u*) of "split at u, fit, Vieta, invert", solved by Newton on
    // F(u) − u = 0 (plain substitution is not a contraction here: see the doc).
    let sc = prior.to_array().map(|v| v.abs().max(1e-12));
    let resid = |r: &[f64; 4]| (0..4).map(|i| (r[i] / sc[i]).abs()).fold(0.0, f64::max);
    let mut cur = *prior;
    let mut f = one_pass(k, &cur, cols, rec, &var_split, cfg)?
        .unknowns
        .to_array();
    let mut r = sub4(&f, &cur.to_array());
    let mut rn = resid(&r);
    let mut outer = 1;
    let mut omega = 0.25;
    while rn > cfg.tolerance {
        if outer >= cfg.max_outer {
            return Err(IdError::NoConvergence(format!(
                "re-splitting fixed point: residual {rn:e} after {outer} steps"
            )));
        }
        outer += 1;
        let c0 = cur.to_array();
        let mut accepted = false;
        // Newton on F(u) − u = 0 once close; relaxed substitution u + ω(F(u) − u) far away.
        {
            if let Ok(g) = pass_jacobian(k, &cur, cols, rec, &var_split, cfg) {
                if let Some(d) = (g - Matrix4::identity()).lu().solve(&Vector4::from(r)) {
                    let mut lam = 1.0;
                    for _ in 0..8 {
                        let cand = Unknowns::from_array([0, 1, 2, 3].map(|i| c0[i] - lam * d[i]));
                        if let Ok(p) = one_pass(k, &cand, cols, rec, &var_split, cfg) {
                            let fr = p.unknowns.to_array();
                            let rr = sub4(&fr, &cand.to_array());
                            let rrn = resid(&rr);
                            if rrn < rn {
                                (cur, f, r, rn, accepted) = (cand, fr, rr, rrn, true);
                                break;
                            }
                        }
                        lam *= 0.5;
                    }
                }
            }
        }
        while !accepted && omega > 1e-4 {
            let cand = Unknowns::from_array([0, 1, 2, 3].map(|i| c0[i] + omega * r[i]));
            if let Ok(p) = one_pass(k, &cand, cols, rec, &var_split, cfg) {
                let fr = p.unknowns.to_array();
                let rr = sub4(&fr, &cand.to_array());
                let rrn = resid(&rr);
                if rrn < rn {
                    (cur, f, r, rn, accepted) = (cand, fr, rr, rrn, true);
                    omega = (omega * 1.5).min(0.5);
                    break;
                }
            }
            omega *= 0.5;
        }
        if !accepted {
            if rn <= FIXED_POINT_FLOOR {
                break; // at the rounding floor of the inner Gauss–Newton fits
            }
            return Err(IdError::NoConvergence(format!(
                "re-splitting fixed point: no descent at residual {rn:e}"
            )));
        }
    }
    let _ = f;
    // final pass at the fixed point (its fits / split are consistent with `cur`)
    let fin = one_pass(k, &cur, cols, rec, &var_split, cfg)?;
    let cov = covariance(k, &cur, &fin, cols, rec, &var, cfg)?;
    let std = Unknowns::from_array([0, 1, 2, 3].map(|i| cov[(i, i)].max(0.0).sqrt()));
    Ok(Estimate {
        unknowns: fin.unknowns,
        cov,
        std,
        eig: fin.eig,
        coeffs: fin.coeffs,
        splitting: fin.sp,
        fits: fin.fits,
        outer_iterations: outer,
        inversion_check: fin.check,
    })
}

fn sub4(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]
}

/// G = ∂F/∂u of one pass (central differences), data fixed.
fn pass_jacobian(
    k: &KnownElements,
    cur: &Unknowns,
    cols: ((usize, usize), (usize, usize)),
    rec: &Record,
    var: &[f64; 4],
    cfg: &EstimationConfig,
) -> Result<Matrix4<f64>> {
    let u0 = cur.to_array();
    let mut g = Matrix4::zeros();
    for j in 0..4 {
        let hstep = 1e-5 * u0[j].abs().max(1e-7);
        let mut upj = u0;
        let mut umj = u0;
        upj[j] += hstep;
        umj[j] -= hstep;
        let fp = one_pass(k, &Unknowns::from_array(upj), cols, rec, var, cfg)?
            .unknowns
            .to_array();
        let fm = one_pass(k, &Unknowns::from_array(umj), cols, rec, var, cfg)?
            .unknowns
            .to_array();
        for i in 0..4 {
            g[(i, j)] = (fp[i] - fm[i]) / (2.0 * hstep);
        }
    }
    Ok(g)
}

#[allow(dead_code)]
fn rel_change(a: &Unknowns, b: &Unknowns) -> f64 {
    let (a, b) = (a.to_array(), b.to_array());
    (0..4)
        .map(|i| (a[i] - b[i]).abs() / (a[i].abs() + b[i].abs()).max(1e-12))
        .fold(0.0, f64::max)
}

/// Covariance of the fixed-point estimate:
/// Cov_p = S⁻¹ (Σ Jᵀ R Σ R J) S⁻¹ per subsystem (cross terms via N1 D N2ᵀ), mapped through
/// the β → u Jacobian (Vieta + inversion, numeric), then by (I − G)⁻¹ with G = ∂(one pass)/∂u.
fn covariance(
    k: &KnownElements,
    cur: &Unknowns,
    fin: &Pass,
    cols: ((usize, usize), (usize, usize)),
    rec: &Record,
    var: &[f64; 4],
    cfg: &EstimationConfig,
) -> Result<Matrix4<f64>> {
    let sp = &fin.sp;
    // true noise covariances (with the real variances, not the ranking metric)
    let dxi = Matrix4::from_diagonal(&Vector4::from(*var));
    let sig = [
        sp.n[0] * dxi * sp.n[0].transpose(),
        sp.n[1] * dxi * sp.n[1].transpose(),
    ];
    let cross = sp.n[0] * dxi * sp.n[1].transpose();
    let sinv = [
        fin.fits[0]
            .s
            .try_inverse()
            .ok_or(IdError::NotIdentifiable {
                subsystem: "fast",
                min_eig: 0.0,
            })?,
        fin.fits[1]
            .s
            .try_inverse()
            .ok_or(IdError::NotIdentifiable {
                subsystem: "slow",
                min_eig: 0.0,
            })?,
    ];
    let mut cp = SMatrix::<f64, 8, 8>::zeros();
    for (a, b, sab) in [(0usize, 0usize, sig[0]), (1, 1, sig[1]), (0, 1, cross)] {
        let mut mid = Matrix4::zeros();
        let (fa, fb) = (&fin.fits[a], &fin.fits[b]);
        for t in 0..fa.jac.len() {
            mid += fa.jac[t].transpose() * fa.r * sab * fb.r * fb.jac[t];
        }
        let blk = sinv[a] * mid * sinv[b].transpose();
        cp.fixed_view_mut::<4, 4>(4 * a, 4 * b).copy_from(&blk);
        if a != b {
            cp.fixed_view_mut::<4, 4>(4 * b, 4 * a)
                .copy_from(&blk.transpose());
        }
    }
    // β covariance (β1f, β2f, β1s, β2s)
    let idx = [0usize, 1, 4, 5];
    let mut cb = Matrix4::zeros();
    for i in 0..4 {
        for j in 0..4 {
            cb[(i, j)] = cp[(idx[i], idx[j])];
        }
    }
    let b0 = [
        fin.eig.fast.0,
        fin.eig.fast.1,
        fin.eig.slow.0,
        fin.eig.slow.1,
    ];
    let mut jb = Matrix4::zeros();
    for j in 0..4 {
        let hstep = 1e-6 * b0[j].abs().max(1e-8);
        let mut bp = b0;
        let mut bm = b0;
        bp[j] += hstep;
        bm[j] -= hstep;
        let up = unknowns_from_betas(k, &bp, cur)?.to_array();
        let um = unknowns_from_betas(k, &bm, cur)?.to_array();
        for i in 0..4 {
            jb[(i, j)] = (up[i] - um[i]) / (2.0 * hstep);
        }
    }
    let c1 = jb * cb * jb.transpose();
    // fixed-point correction: u* = F(u*, data) ⇒ du = (I − G)⁻¹ ∂F/∂data dξ
    let g = pass_jacobian(
        k,
        cur,
        cols,
        rec,
        &var.map(|v| if v > 0.0 { v } else { 1.0 }),
        cfg,
    )?;
    let corr = (Matrix4::identity() - g).try_inverse().ok_or_else(|| {
        IdError::NoConvergence("re-splitting fixed point is not attracting (I − G singular)".into())
    })?;
    Ok(corr * c1 * corr.transpose())
}

// ---------------------------------------------------------------------------------------------
// Config (config/aircraft/tu154b-longitudinal.toml)
// ---------------------------------------------------------------------------------------------

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FlightCondition {
    pub description: String,
    pub altitude_m: f64,
    pub speed_mps: f64,
    pub mass_kg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseConfig {
    /// Measurement noise standard deviations of x1..x4 (paper Table 2).
    pub sigma: [f64; 4],
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentConfig {
    pub name: String,
    pub condition: FlightCondition,
    pub known: KnownElements,
    /// Values used by the simulator ("truth").
    pub truth: Unknowns,
    /// A-priori values that allow the first splitting.
    pub prior: Unknowns,
    pub noise: NoiseConfig,
    pub simulation: SimConfig,
    #[serde(default)]
    pub estimation: EstimationConfig,
}

impl Default for Weighting {
    fn default() -> Self {
        Weighting::Identity
    }
}

/// Parse and validate the aircraft identification config (TOML text).
pub fn parse_config(text: &str) -> Result<IdentConfig> {
    let c: IdentConfig = toml::from_str(text).map_err(|e| IdError::Config(e.to_string()))?;
    c.known.validate()?;
    c.simulation.validate()?;
    if c.noise.sigma.iter().any(|s| !s.is_finite() || *s < 0.0) {
        return Err(IdError::Config(
            "noise.sigma must be finite and >= 0".into(),
        ));
    }
    for u in [&c.truth, &c.prior] {
        if u.to_array().iter().any(|v| !v.is_finite()) {
            return Err(IdError::Config("truth/prior must be finite".into()));
        }
    }
    if c.estimation.substeps == 0
        || c.estimation.max_gauss_newton == 0
        || c.estimation.max_outer == 0
        || !(c.estimation.tolerance > 0.0)
    {
        return Err(IdError::Config(
            "estimation: substeps, max_* >= 1, tolerance > 0".into(),
        ));
    }
    eigen_groups(&c.known.matrix(&c.truth))?;
    eigen_groups(&c.known.matrix(&c.prior))?;
    Ok(c)
}

// ---------------------------------------------------------------------------------------------
// Monte Carlo and the analyze entry point
// ---------------------------------------------------------------------------------------------

/// Monte-Carlo summary for one K.
#[derive(Debug, Clone, PartialEq)]
pub struct McSummary {
    pub k1_columns: (usize, usize),
    pub k2_columns: (usize, usize),
    pub mean: [f64; 4],
    pub std: [f64; 4],
    pub mean_reported_std: [f64; 4],
    pub failures: usize,
}

fn summarize(
    cols: ((usize, usize), (usize, usize)),
    ests: &[Estimate],
    failures: usize,
) -> McSummary {
    let n = ests.len().max(1) as f64;
    let mut mean = [0.0; 4];
    let mut rep = [0.0; 4];
    for e in ests {
        let a = e.unknowns.to_array();
        let s = e.std.to_array();
        for i in 0..4 {
            mean[i] += a[i] / n;
            rep[i] += s[i] / n;
        }
    }
    let mut std = [0.0; 4];
    for e in ests {
        let a = e.unknowns.to_array();
        for i in 0..4 {
            std[i] += (a[i] - mean[i]).powi(2) / (n - 1.0).max(1.0);
        }
    }
    McSummary {
        k1_columns: cols.0,
        k2_columns: cols.1,
        mean,
        std: std.map(f64::sqrt),
        mean_reported_std: rep,
        failures,
    }
}

/// Monte Carlo over seeds `seed, seed+1, …` for the given K choices on simulated data.
pub fn monte_carlo(
    cfg: &IdentConfig,
    noise_scale: f64,
    trials: usize,
    seed: u64,
    choices: &[KChoice],
) -> Result<Vec<McSummary>> {
    let sigma = cfg.noise.sigma.map(|s| s * noise_scale);
    let mut per: Vec<(Vec<Estimate>, usize, ((usize, usize), (usize, usize)))> = choices
        .iter()
        .map(|_| (vec![], 0, ((0, 0), (0, 0))))
        .collect();
    for t in 0..trials {
        let rec = simulate(
            &cfg.known,
            &cfg.truth,
            &cfg.simulation,
            &cfg.noise.sigma,
            noise_scale,
            seed.wrapping_add(t as u64),
        )?;
        for (ci, ch) in choices.iter().enumerate() {
            match identify(&cfg.known, &cfg.prior, &rec, &sigma, *ch, &cfg.estimation) {
                Ok(e) => {
                    per[ci].2 = (e.splitting.k1_columns, e.splitting.k2_columns);
                    per[ci].0.push(e);
                }
                Err(_) => per[ci].1 += 1,
            }
        }
    }
    Ok(per
        .into_iter()
        .map(|(e, f, c)| summarize(c, &e, f))
        .collect())
}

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

fn cols_json(c: (usize, usize)) -> Value {
    json!([c.0, c.1])
}

/// `skybus analyze identification`: keys `true` (simulated only), `estimated`, `std`,
/// `k1_columns`, `k2_columns`, `alternatives`, and with trials > 0 `monte_carlo`.
pub fn analyze_json(input: IdentificationInput) -> Result<Value> {
    let cfg = &input.config;
    if !(input.noise_scale >= 0.0 && input.noise_scale.is_finite()) {
        return Err(IdError::Invalid(format!(
            "noise scale {}",
            input.noise_scale
        )));
    }
    let sigma = cfg.noise.sigma.map(|s| s * input.noise_scale);
    let (rec, simulated) = match &input.csv {
        Some(text) => (parse_csv(text)?, false),
        None => (
            simulate(
                &cfg.known,
                &cfg.truth,
                &cfg.simulation,
                &cfg.noise.sigma,
                input.noise_scale,
                input.seed,
            )?,
            true,
        ),
    };
    let est = identify(
        &cfg.known,
        &cfg.prior,
        &rec,
        &sigma,
        input.choice,
        &cfg.estimation,
    )?;
    let var = cfg
        .noise
        .sigma
        .map(|s| (s * input.noise_scale).powi(2))
        .map(|v| if v > 0.0 { v } else { 1.0 });
    let ranked = rank_splittings(&cfg.known.matrix(&cfg.prior), &cfg.known.b_vec(), &var)?;
    let alternatives: Vec<Value> = ranked
        .iter()
        .map(|s| json!({"k1_columns": cols_json(s.k1_columns), "k2_columns": cols_json(s.k2_columns), "noise_trace": s.noise_trace}))
        .collect();
    let mut out = serde_json::Map::new();
    if simulated {
        out.insert("true".into(), cfg.truth.to_json());
    } else {
        // The model file's [truth], e.g. a third party's linearization: what a recorded flight's
        // estimates are compared with.
        out.insert("reference".into(), cfg.truth.to_json());
    }
    out.insert("estimated".into(), est.unknowns.to_json());
    let modes = |u: &Unknowns| match eigen_groups(&cfg.known.matrix(u)) {
        Ok(g) => json!({"short_period": [g.fast.0, g.fast.1], "phugoid": [g.slow.0, g.slow.1]}),
        Err(e) => json!({"error": e.to_string()}),
    };
    // Each mode as (re, |im|) of its eigenvalue pair.
    out.insert(
        "eigenvalues".into(),
        json!({
            "estimated": modes(&est.unknowns),
            if simulated { "true" } else { "reference" }: modes(&cfg.truth),
        }),
    );
    out.insert("std".into(), est.std.to_json());
    out.insert("k1_columns".into(), cols_json(est.splitting.k1_columns));
    out.insert("k2_columns".into(), cols_json(est.splitting.k2_columns));
    out.insert("alternatives".into(), Value::Array(alternatives));
    if input.trials > 0 {
        out.insert(
            "monte_carlo".into(),
            monte_carlo_json(cfg, &ranked, input.noise_scale, input.trials, input.seed)?,
        );
    }
    Ok(Value::Object(out))
}

/// Table 1 analogue (MC std of the new state variables' noise for every admissible K) and the
/// estimates' MC statistics for the least- and the largest-trace K.
fn monte_carlo_json(
    cfg: &IdentConfig,
    ranked: &[Splitting],
    noise_scale: f64,
    trials: usize,
    seed: u64,
) -> Result<Value> {
    if noise_scale == 0.0 {
        return Err(IdError::Invalid(
            "--trials needs a nonzero noise scale".into(),
        ));
    }
    // noise in the new variables: η = Nσ ξ, sampled with the simulator's generator
    let mut acc = vec![[0.0f64; 4]; ranked.len()];
    let mut count = 0usize;
    for t in 0..trials {
        let clean = simulate(
            &cfg.known,
            &cfg.truth,
            &cfg.simulation,
            &cfg.noise.sigma,
            0.0,
            0,
        )?;
        let noisy = simulate(
            &cfg.known,
            &cfg.truth,
            &cfg.simulation,
            &cfg.noise.sigma,
            noise_scale,
            seed.wrapping_add(t as u64),
        )?;
        for k in 0..noisy.x.len() {
            let xi = Vector4::from(noisy.x[k]) - Vector4::from(clean.x[k]);
            for (si, s) in ranked.iter().enumerate() {
                let e1 = s.n[0] * xi;
                let e2 = s.n[1] * xi;
                let e = [e1[0], e1[1], e2[0], e2[1]];
                for i in 0..4 {
                    acc[si][i] += e[i] * e[i];
                }
            }
            count += 1;
        }
    }
    let dxi = Matrix4::from_diagonal(&Vector4::from(
        cfg.noise.sigma.map(|s| (s * noise_scale).powi(2)),
    ));
    let table: Vec<Value> = ranked
        .iter()
        .zip(&acc)
        .map(|(s, a)| {
            let c1 = s.n[0] * dxi * s.n[0].transpose();
            let c2 = s.n[1] * dxi * s.n[1].transpose();
            json!({
                "k1_columns": cols_json(s.k1_columns), "k2_columns": cols_json(s.k2_columns),
                "sigma_z": a.map(|v| (v / count as f64).sqrt()),
                "analytic_sigma_z": [c1[(0,0)].sqrt(), c1[(1,1)].sqrt(), c2[(0,0)].sqrt(), c2[(1,1)].sqrt()],
            })
        })
        .collect();
    let sums = monte_carlo(
        cfg,
        noise_scale,
        trials,
        seed,
        &[KChoice::LeastTrace, KChoice::WorstTrace],
    )?;
    let arr = |a: [f64; 4]| Unknowns::from_array(a).to_json();
    let est: Vec<Value> = sums
        .iter()
        .map(|s| {
            json!({
                "k1_columns": cols_json(s.k1_columns), "k2_columns": cols_json(s.k2_columns),
                "mean": arr(s.mean), "std": arr(s.std), "mean_reported_std": arr(s.mean_reported_std),
                "failures": s.failures,
            })
        })
        .collect();
    Ok(
        json!({"trials": trials, "first_seed": seed, "new_state_sigma": table, "least_trace": est[0], "largest_trace": est[1]}),
    )
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg_text() -> String {
        let p = concat!(
            env!("CARGO_MANIFEST_DIR"),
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

    #[test]
    fn csv_round_trip_and_analyze_json() {
        let c = cfg();
        let rec = simulate(&c.known, &c.truth, &c.simulation, &c.noise.sigma, 1.0, 11).unwrap();
        let csv = record_to_csv(&rec);
        let back = parse_csv(&csv).unwrap();
        assert_eq!(back.t.len(), rec.t.len());
        let input = IdentificationInput {
            config: c.clone(),
            csv: Some(csv),
            noise_scale: 1.0,
            trials: 0,
            seed: 11,
            choice: KChoice::LeastTrace,
        };
        let v = analyze_json(input).unwrap();
        let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
        assert!(!keys.contains(&&"true".to_string()));
        for k in [
            "estimated",
            "std",
            "k1_columns",
            "k2_columns",
            "alternatives",
            "reference",
        ] {
            assert!(v.get(k).is_some(), "{k}");
        }
        // A recorded flight's modes beside the model file's reference modes.
        let modes = &v["eigenvalues"];
        for which in ["estimated", "reference"] {
            for mode in ["short_period", "phugoid"] {
                assert!(modes[which][mode][1].as_f64().unwrap() > 0.0, "{v}");
            }
        }
        let input = IdentificationInput {
            config: c,
            csv: None,
            noise_scale: 1.0,
            trials: 2,
            seed: 5,
            choice: KChoice::LeastTrace,
        };
        let v = analyze_json(input).unwrap();
        let mut keys: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        keys.sort();
        assert_eq!(
            keys,
            [
                "alternatives",
                "eigenvalues",
                "estimated",
                "k1_columns",
                "k2_columns",
                "monte_carlo",
                "std",
                "true"
            ]
        );
    }
}
