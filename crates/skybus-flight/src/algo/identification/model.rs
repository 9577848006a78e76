//! The model: the structure of U, its characteristic polynomial, Vieta and the inversion to
//! the four unknowns (eq. 12–14), and the separation of the eigenvalues into two groups.

use super::*;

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
    pub(crate) fn validate(&self) -> Result<()> {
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

pub(super) fn branch(k: &KnownElements, c: &[f64; 4], u24: f64) -> Unknowns {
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

pub(super) fn rel_diff(a: &Unknowns, b: &Unknowns) -> f64 {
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
