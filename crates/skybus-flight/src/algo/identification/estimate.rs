//! Gauss–Newton estimation of each 2-state subsystem with its sensitivity equations, the
//! fixed-point re-splitting, and the estimate's covariance (eq. 10–11).

use super::*;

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

pub(super) const SUB_NAMES: [&str; 2] = ["fast", "slow"];

pub(super) fn weight(w: Weighting, cov: &Matrix2<f64>) -> Matrix2<f64> {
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
pub(super) fn response(
    p: &[f64; 4],
    h: &Vector2<f64>,
    rec_u: &[f64],
    dt: f64,
    m: usize,
) -> (Vec<Vector2<f64>>, Vec<SMatrix<f64, 2, 4>>) {
    // augmented state w = (z, s_β1, s_β2, s_z01, s_z02), 10 states
    let (pd, qd) = augmented_discretisation(p, h, dt, m);
    let w = augmented_initial_state(p);
    // The augmented system is block lower triangular in 2×2 blocks (z drives both s_β; the
    // s_z0 evolve on their own, free of u), and so is its discretisation: step it by its seven
    // nonzero blocks (28 multiplications instead of the dense 100; this loop is most of the
    // identifier's time). The dense step stays for a discretisation that is not so structured.
    if is_block_lower_triangular(&pd, &qd) {
        step_by_blocks(&pd, &qd, &w, rec_u)
    } else {
        step_dense(&pd, &qd, w, rec_u)
    }
}

/// The augmented system (z and its sensitivities) discretised over `dt` by `m` RK4 substeps.
fn augmented_discretisation(
    p: &[f64; 4],
    h: &Vector2<f64>,
    dt: f64,
    m: usize,
) -> (SMatrix<f64, 10, 10>, SVector<f64, 10>) {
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
    rk4_discretise::<10>(&a, &bv, dt / m as f64, m)
}

/// The augmented state at the first sample: z(0) = z0, s_z0(0) = I, the s_β zero.
fn augmented_initial_state(p: &[f64; 4]) -> SVector<f64, 10> {
    let mut w = SVector::<f64, 10>::zeros();
    w[0] = p[2];
    w[1] = p[3];
    w[6] = 1.0; // s_z01(0) = e1
    w[9] = 1.0; // s_z02(0) = e2
    w
}

/// Whether the discretisation keeps the continuous system's 2×2 block structure exactly.
fn is_block_lower_triangular(pd: &SMatrix<f64, 10, 10>, qd: &SVector<f64, 10>) -> bool {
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
    zero_blocks
        .map(|(r, c)| blk(r, c))
        .chain([
            Matrix2::new(0.0, 0.0, qd[6], qd[7]),
            Matrix2::new(0.0, 0.0, qd[8], qd[9]),
        ])
        .all(|m| m.iter().all(|v| *v == 0.0))
}

/// The response from `w` over the inputs `rec_u`, stepped by the seven nonzero 2×2 blocks.
fn step_by_blocks(
    pd: &SMatrix<f64, 10, 10>,
    qd: &SVector<f64, 10>,
    w: &SVector<f64, 10>,
    rec_u: &[f64],
) -> (Vec<Vector2<f64>>, Vec<SMatrix<f64, 2, 4>>) {
    let n = rec_u.len();
    let mut z = Vec::with_capacity(n);
    let mut jac = Vec::with_capacity(n);
    let blk = |r: usize, c: usize| pd.fixed_view::<2, 2>(2 * r, 2 * c).into_owned();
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
    (z, jac)
}

/// The response from `w` over the inputs `rec_u`, stepped by the dense 10×10 discretisation.
fn step_dense(
    pd: &SMatrix<f64, 10, 10>,
    qd: &SVector<f64, 10>,
    mut w: SVector<f64, 10>,
    rec_u: &[f64],
) -> (Vec<Vector2<f64>>, Vec<SMatrix<f64, 2, 4>>) {
    let (pd, qd) = (*pd, *qd);
    let n = rec_u.len();
    let mut z = Vec::with_capacity(n);
    let mut jac = Vec::with_capacity(n);
    for &uk in rec_u.iter() {
        z.push(Vector2::new(w[0], w[1]));
        jac.push(SMatrix::<f64, 2, 4>::new(
            w[2], w[4], w[6], w[8], w[3], w[5], w[7], w[9],
        ));
        w = pd * w + qd * uk;
    }
    (z, jac)
}

pub(super) fn criterion(zbar: &[Vector2<f64>], z: &[Vector2<f64>], r: &Matrix2<f64>) -> f64 {
    zbar.iter()
        .zip(z)
        .map(|(a, b)| {
            let e = a - b;
            (e.transpose() * r * e)[(0, 0)]
        })
        .sum()
}

/// One subsystem's data for its fit: the record transformed by its N (z̄ = N x), the weight R,
/// the model's input column h, the inputs and their sampling.
struct SubsystemData<'a> {
    zbar: Vec<Vector2<f64>>,
    r: Matrix2<f64>,
    h: &'a Vector2<f64>,
    u: &'a [f64],
    dt: f64,
    substeps: usize,
}

impl SubsystemData<'_> {
    /// Model response and sensitivities at `p`.
    fn response(&self, p: &[f64; 4]) -> (Vec<Vector2<f64>>, Vec<SMatrix<f64, 2, 4>>) {
        response(p, self.h, self.u, self.dt, self.substeps)
    }
}

/// A Gauss–Newton iterate: p, its response z and sensitivities J, and the criterion (10).
struct Iterate {
    p: [f64; 4],
    z: Vec<Vector2<f64>>,
    jac: Vec<SMatrix<f64, 2, 4>>,
    phi: f64,
}

/// Gauss–Newton on p = (β1, β2, z0) for one subsystem, from β at the splitting.
pub(super) fn fit_subsystem(
    sub: usize,
    sp: &Splitting,
    rec: &Record,
    cfg: &EstimationConfig,
    start_beta: (f64, f64),
) -> Result<SubsystemFit> {
    let n_s = sp.n[sub];
    let zbar: Vec<Vector2<f64>> = rec.x.iter().map(|x| n_s * Vector4::from(*x)).collect();
    let d = SubsystemData {
        r: weight(cfg.weighting, &sp.noise_cov[sub]),
        h: &sp.h[sub],
        u: &rec.u,
        dt: rec.dt(),
        substeps: cfg.substeps,
        zbar,
    };
    let p = [start_beta.0, start_beta.1, d.zbar[0][0], d.zbar[0][1]];
    // z0 is linear: one least-squares step on it first is implied by GN's first iteration.
    let (z, jac) = d.response(&p);
    let phi = criterion(&d.zbar, &z, &d.r);
    let mut it = Iterate { p, z, jac, phi };
    let (iterations, converged) = gauss_newton(&d, &mut it, sub, cfg.max_gauss_newton)?;
    check_fit(sub, &it.p, converged, iterations)?;
    // final S at the estimate
    let mut s = Matrix4::zeros();
    for k in 0..d.zbar.len() {
        s += it.jac[k].transpose() * d.r * it.jac[k];
    }
    check_identifiable(&s, SUB_NAMES[sub])?;
    let rms = (it.phi / d.zbar.len() as f64).sqrt();
    Ok(SubsystemFit {
        beta: (it.p[0], it.p[1]),
        z0: [it.p[2], it.p[3]],
        iterations,
        rms_residual: rms,
        s,
        jac: it.jac,
        r: d.r,
    })
}

/// Gauss–Newton iterations on `it`, at most `max`: how many ran, and whether they converged.
fn gauss_newton(
    d: &SubsystemData,
    it: &mut Iterate,
    sub: usize,
    max: usize,
) -> Result<(usize, bool)> {
    let mut iterations = 0;
    let mut converged = false;
    for i in 0..max {
        iterations = i + 1;
        let dp = gauss_newton_step(d, it, sub)?;
        // no step accepted: no descent possible, at the minimum to rounding
        if line_search(d, it, &dp).unwrap_or(true) {
            converged = true;
            break;
        }
    }
    Ok((iterations, converged))
}

/// The Gauss–Newton step dp = S⁻¹ g at `it`, S = Σ Jᵀ R J, g = Σ Jᵀ R (z̄ − z).
fn gauss_newton_step(d: &SubsystemData, it: &Iterate, sub: usize) -> Result<Vector4<f64>> {
    let (zbar, z, jac, r) = (&d.zbar, &it.z, &it.jac, d.r);
    let mut s = Matrix4::zeros();
    let mut g = Vector4::zeros();
    for k in 0..zbar.len() {
        let jr = jac[k].transpose() * r;
        s += jr * jac[k];
        g += jr * (zbar[k] - z[k]);
    }
    check_identifiable(&s, SUB_NAMES[sub])?;
    s.clone()
        .cholesky()
        .map(|c| c.solve(&g))
        .or_else(|| s.lu().solve(&g))
        .ok_or(IdError::NotIdentifiable {
            subsystem: SUB_NAMES[sub],
            min_eig: 0.0,
        })
}

/// Halves the step along `dp` until the criterion does not grow and moves `it` there; says
/// whether that step converged (`None` when no step was accepted).
fn line_search(d: &SubsystemData, it: &mut Iterate, dp: &Vector4<f64>) -> Option<bool> {
    let p = it.p;
    let mut lam = 1.0;
    for _ in 0..30 {
        let pn = [
            p[0] + lam * dp[0],
            p[1] + lam * dp[1],
            p[2] + lam * dp[2],
            p[3] + lam * dp[3],
        ];
        let (zn, jn) = d.response(&pn);
        let phin = criterion(&d.zbar, &zn, &d.r);
        if phin.is_finite() && phin <= it.phi * (1.0 + 1e-12) + 1e-300 {
            let small = (0..4).all(|i| (lam * dp[i]).abs() <= 1e-13 * (1.0 + pn[i].abs()));
            let rel = (it.phi - phin).abs() / it.phi.max(1e-300);
            *it = Iterate {
                p: pn,
                z: zn,
                jac: jn,
                phi: phin,
            };
            return Some(small || rel < 1e-15 || it.phi <= 1e-300);
        }
        lam *= 0.5;
    }
    None
}

/// The fit's estimate is finite, converged and an oscillatory pair (β2 > 0).
fn check_fit(sub: usize, p: &[f64; 4], converged: bool, iterations: usize) -> Result<()> {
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
    Ok(())
}

pub(super) fn check_identifiable(s: &Matrix4<f64>, subsystem: &'static str) -> Result<()> {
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

pub(super) fn choose(
    ranked: &[Splitting],
    choice: KChoice,
) -> Result<((usize, usize), (usize, usize))> {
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

pub(super) struct Pass {
    unknowns: Unknowns,
    sp: Splitting,
    fits: [SubsystemFit; 2],
    eig: EigenGroups,
    coeffs: [f64; 4],
    check: f64,
}

/// One pass: split at `cur`, fit both subsystems, Vieta, invert (root nearest `cur.u24`).
pub(super) fn one_pass(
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

pub(super) fn unknowns_from_betas(
    k: &KnownElements,
    b: &[f64; 4],
    reference: &Unknowns,
) -> Result<Unknowns> {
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
    check_inputs(k, prior, rec, sigma)?;
    let var = [
        sigma[0].powi(2),
        sigma[1].powi(2),
        sigma[2].powi(2),
        sigma[3].powi(2),
    ];
    let var_split = var.map(|v| if v > 0.0 { v } else { 1.0 }); // ranking needs some metric
    let um0 = k.matrix(prior);
    let groups0 = eigen_groups(&um0)?;
    check_record_resolves_modes(rec, &groups0, cfg)?;
    let ranked = rank_splittings(&um0, &k.b_vec(), &var_split)?;
    let cols = choose(&ranked, choice)?;
    // Fixed point u* = F(u*) of "split at u, fit, Vieta, invert", solved by Newton on
    // F(u) − u = 0 (plain substitution is not a contraction here: see the doc).
    let fp = FixedPoint {
        k,
        cols,
        rec,
        var: &var_split,
        cfg,
        sc: prior.to_array().map(|v| v.abs().max(1e-12)),
    };
    let (cur, outer) = fp.solve(prior)?;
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

/// The known elements and the record are valid, the prior and the noise σ finite (σ ≥ 0).
fn check_inputs(k: &KnownElements, prior: &Unknowns, rec: &Record, sigma: &[f64; 4]) -> Result<()> {
    k.validate()?;
    rec.validate()?;
    if prior.to_array().iter().any(|v| !v.is_finite())
        || sigma.iter().any(|v| !v.is_finite() || *v < 0.0)
    {
        return Err(IdError::NonFinite("prior or noise sigma".into()));
    }
    Ok(())
}

/// The record lasts the configured number of slow-mode periods and samples the fast mode
/// finely enough (a-priori modes `groups0`).
fn check_record_resolves_modes(
    rec: &Record,
    groups0: &EigenGroups,
    cfg: &EstimationConfig,
) -> Result<()> {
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
    Ok(())
}

/// The re-splitting fixed point u = F(u), F = one pass ("split at u, fit, Vieta, invert") on
/// fixed data, with the scale `sc` of its residual.
struct FixedPoint<'a> {
    k: &'a KnownElements,
    cols: ((usize, usize), (usize, usize)),
    rec: &'a Record,
    var: &'a [f64; 4],
    cfg: &'a EstimationConfig,
    sc: [f64; 4],
}

/// A point u of the fixed-point iteration with its residual r = F(u) − u and r's scaled norm.
struct FixedPointIterate {
    u: Unknowns,
    r: [f64; 4],
    rn: f64,
}

impl FixedPoint<'_> {
    /// Largest residual component relative to the prior's scale.
    fn resid(&self, r: &[f64; 4]) -> f64 {
        (0..4)
            .map(|i| (r[i] / self.sc[i]).abs())
            .fold(0.0, f64::max)
    }

    /// F at `u`, and the residual there.
    fn at(&self, u: Unknowns) -> Result<FixedPointIterate> {
        let p = one_pass(self.k, &u, self.cols, self.rec, self.var, self.cfg)?;
        let fr = p.unknowns.to_array();
        let r = sub4(&fr, &u.to_array());
        let rn = self.resid(&r);
        Ok(FixedPointIterate { u, r, rn })
    }

    /// Iterates from `prior` until the residual is within tolerance (or at the floor of the
    /// inner fits): the fixed point and the number of outer steps.
    fn solve(&self, prior: &Unknowns) -> Result<(Unknowns, usize)> {
        let mut cur = self.at(*prior)?;
        let mut outer = 1;
        let mut omega = 0.25;
        while cur.rn > self.cfg.tolerance {
            let rn = cur.rn;
            if outer >= self.cfg.max_outer {
                return Err(IdError::NoConvergence(format!(
                    "re-splitting fixed point: residual {rn:e} after {outer} steps"
                )));
            }
            outer += 1;
            // Newton on F(u) − u = 0 once close; relaxed substitution u + ω(F(u) − u) far away.
            match self
                .newton_step(&cur)
                .or_else(|| self.relaxed_step(&cur, &mut omega))
            {
                Some(next) => cur = next,
                None if rn <= FIXED_POINT_FLOOR => break, // at the rounding floor of the inner Gauss–Newton fits
                None => {
                    return Err(IdError::NoConvergence(format!(
                        "re-splitting fixed point: no descent at residual {rn:e}"
                    )))
                }
            }
        }
        Ok((cur.u, outer))
    }

    /// A damped Newton step on F(u) − u = 0 from `cur` that lowers the residual, if any.
    fn newton_step(&self, cur: &FixedPointIterate) -> Option<FixedPointIterate> {
        let c0 = cur.u.to_array();
        let g = pass_jacobian(self.k, &cur.u, self.cols, self.rec, self.var, self.cfg).ok()?;
        let d = (g - Matrix4::identity())
            .lu()
            .solve(&Vector4::from(cur.r))?;
        let mut lam = 1.0;
        for _ in 0..8 {
            let cand = Unknowns::from_array([0, 1, 2, 3].map(|i| c0[i] - lam * d[i]));
            if let Ok(next) = self.at(cand) {
                if next.rn < cur.rn {
                    return Some(next);
                }
            }
            lam *= 0.5;
        }
        None
    }

    /// A relaxed substitution u + ω(F(u) − u) from `cur` that lowers the residual, halving ω
    /// until one does (and then widening it for the next step), if any.
    fn relaxed_step(&self, cur: &FixedPointIterate, omega: &mut f64) -> Option<FixedPointIterate> {
        let c0 = cur.u.to_array();
        while *omega > 1e-4 {
            let cand = Unknowns::from_array([0, 1, 2, 3].map(|i| c0[i] + *omega * cur.r[i]));
            if let Ok(next) = self.at(cand) {
                if next.rn < cur.rn {
                    *omega = (*omega * 1.5).min(0.5);
                    return Some(next);
                }
            }
            *omega *= 0.5;
        }
        None
    }
}

pub(super) fn sub4(a: &[f64; 4], b: &[f64; 4]) -> [f64; 4] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]]
}

/// G = ∂F/∂u of one pass (central differences), data fixed.
pub(super) fn pass_jacobian(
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
pub(super) fn rel_change(a: &Unknowns, b: &Unknowns) -> f64 {
    let (a, b) = (a.to_array(), b.to_array());
    (0..4)
        .map(|i| (a[i] - b[i]).abs() / (a[i].abs() + b[i].abs()).max(1e-12))
        .fold(0.0, f64::max)
}

/// Covariance of the fixed-point estimate:
/// Cov_p = S⁻¹ (Σ Jᵀ R Σ R J) S⁻¹ per subsystem (cross terms via N1 D N2ᵀ), mapped through
/// the β → u Jacobian (Vieta + inversion, numeric), then by (I − G)⁻¹ with G = ∂(one pass)/∂u.
pub(super) fn covariance(
    k: &KnownElements,
    cur: &Unknowns,
    fin: &Pass,
    cols: ((usize, usize), (usize, usize)),
    rec: &Record,
    var: &[f64; 4],
    cfg: &EstimationConfig,
) -> Result<Matrix4<f64>> {
    let cp = parameter_covariance(fin, var)?;
    let cb = beta_covariance(&cp);
    let jb = beta_to_unknowns_jacobian(k, fin, cur)?;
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

/// Cov_p of both subsystems' p = (β1, β2, z01, z02), 8×8: S⁻¹ (Σ Jᵀ R Σ R J) S⁻¹ per block,
/// the noise covariances Σ from the true variances `var`.
fn parameter_covariance(fin: &Pass, var: &[f64; 4]) -> Result<SMatrix<f64, 8, 8>> {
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
    Ok(cp)
}

/// The β part of Cov_p: (β1f, β2f, β1s, β2s).
fn beta_covariance(cp: &SMatrix<f64, 8, 8>) -> Matrix4<f64> {
    // β covariance (β1f, β2f, β1s, β2s)
    let idx = [0usize, 1, 4, 5];
    let mut cb = Matrix4::zeros();
    for i in 0..4 {
        for j in 0..4 {
            cb[(i, j)] = cp[(idx[i], idx[j])];
        }
    }
    cb
}

/// ∂u/∂β at the final pass's β (Vieta + inversion, central differences).
fn beta_to_unknowns_jacobian(
    k: &KnownElements,
    fin: &Pass,
    cur: &Unknowns,
) -> Result<Matrix4<f64>> {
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
    Ok(jb)
}

// ---------------------------------------------------------------------------------------------
// Config (config/aircraft/tu154b-longitudinal.toml)
// ---------------------------------------------------------------------------------------------
