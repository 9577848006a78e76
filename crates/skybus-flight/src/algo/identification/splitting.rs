//! The splitting (eq. 3–8): admissible transforming matrices K, their noise traces.

use super::*;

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

pub(super) const PAIRS: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];

pub(super) fn pair_admissible(d: &Matrix4<f64>, (i, j): (usize, usize)) -> bool {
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
