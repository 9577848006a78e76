//! Largest coefficients of a stable characteristic polynomial with its three leading
//! coefficients fixed — Kuznetsov & Nikolaev, "Analysis of the geometry of multidimensional
//! stability domains of linear feedback systems" (`docs/papers.md`, paper 1) — plus the
//! classical stability tests (Hurwitz minors, Liénard–Chipart, companion-matrix roots) the
//! stability monitor needs around it.
//!
//! # Convention
//!
//! `P(s) = a0 + a1·s + … + an·sⁿ`, ascending powers, `coeffs[i] = a_i` (paper eq. 1.1).
//! "Stable" means Hurwitz: every root strictly in the open left half-plane.
//!
//! # The theorem (English summary)
//!
//! Fix `a_{n-2}, a_{n-1}, a_n > 0` and let the other coefficients `a_0 … a_{n-3}` range over
//! the set for which `P` is stable. Every coordinate is bounded; the suprema are attained
//! (on the stability boundary) at one or two explicit points:
//!
//! * **Odd n = 2m+1 (Theorem 1, eqs. 1–2)** — one point ("max") where *all* of
//!   `a_0 … a_{n-3}` are simultaneously largest:
//!   `a_{2k} = C(m,k)·a_{n-1}·w^{2(m-k)}`, `a_{2k+1} = C(m,k)·a_n·w^{2(m-k)}`,
//!   `w² = 2a_{n-2}/((n-1)a_n)`. It is the polynomial `(a_n s + a_{n-1})(s² + w²)^m`:
//!   an m-fold pair of roots `±iw` on the imaginary axis plus the real root `−a_{n-1}/a_n`.
//! * **Even n = 2m (Theorem 2, eqs. 5–6)** — two points. At **A** the *even* coefficients
//!   `a_0, a_2, …, a_{n-4}` are largest; at **B** the *odd* ones `a_1, a_3, …, a_{n-3}` are.
//!   * A = `(s² + w_A²)^{m-1}·(a_n s² + a_{n-1} s + a_n w_A²)`, `w_A² = 2a_{n-2}/(n a_n)`:
//!     `a_{2k} = C(m,k)·a_n·w_A^{2(m-k)}`, `a_{2k+1} = C(m-1,k)·a_{n-1}·w_A^{2(m-1-k)}`.
//!   * B = `s·(s² + w_B²)^{m-1}·(a_n s + a_{n-1})`, `w_B² = 2a_{n-2}/((n-2) a_n)`:
//!     `a_0 = 0`, `a_{2k} = C(m-1,k-1)·a_n·w_B^{2(m-k)}`,
//!     `a_{2k+1} = C(m-1,k)·a_{n-1}·w_B^{2(m-1-k)}`.
//! * **Recurrent form (Corollaries 1–2, eqs. 3, 4, 7a, 7b)** — starting from the three fixed
//!   coefficients, `a_r = μ_r·a_{r+1}·a_{r+2}/a_{r+3}` for `r = n-3, …, 0`, with
//!   odd n: `μ_{2q} = 1`, `μ_{2q+1} = (1 − 1/(q+2))(1 − 2/(n−2q−1))`;
//!   A: `μ_{2q} = 1 − 2/(n−2q)`, `μ_{2q+1} = 1 − 1/(q+2)`;
//!   B: `μ_{2q} = (1 − 1/(q+1))(1 − 2/(n−2q))` (so `μ_0 = 0`), `μ_{2q+1} = 1`.
//!
//! Why it holds (our re-derivation, which also fixed the misprints below): by the
//! Hermite–Biehler theorem `P` is stable iff its even and odd parts, written as polynomials
//! in `x = −s²`, have real positive simple roots that interlace. The part that carries
//! `a_n` and `a_{n-2}` has a fixed root sum `Σx_i = a_{n-2}/a_n`, so by Maclaurin's
//! inequality each of its elementary symmetric functions is at most that of `m` equal roots
//! `x_i = w²`. The interlacing bounds the other part's roots by the first part's (odd n:
//! `y_i < x_i`; even n, point B: `y_j < x_{j+1}`, with `x_1 → 0`), so its coefficients are
//! bounded the same way. The bound is a supremum: it is reached only when roots merge on the
//! imaginary axis, i.e. *on* the stability boundary, never by a stable polynomial.
//!
//! # Departures from the printed text
//!
//! The OCR'd formulas contain errors; the worked examples (n = 7, n = 6) and the dimensional
//! check `a_k ∝ λ^k` under `s → s/λ` were the referee. See `docs/stability-domains.md`.
//!
//! 1. **(5a) lacks the factor `a_n`.** Printed `max a_{2k} = C(n/2,k)(2a_{n-2}/(n a_n))^{n/2-k}`
//!    is not homogeneous; the example's `max a_0 = a_4³/(27a_6²)` needs `a_n·(…)`.
//! 2. **(6b) has the wrong binomial and exponent.** Printed `C((n-2)/2,k)·a_n·w_B^{2((n-2)/2-k)}`
//!    gives `a_2 = a_4` for n = 6 (wrong dimension, contradicts the example `a_2 = a_4²/(4a_6)`).
//!    Correct: `a_{2k} = C((n-2)/2, k-1)·a_n·w_B^{2(n/2-k)}`.
//! 3. **Example n = 6, `a_1` at A and at B: `a_4` must be squared.** Printed `a_4a_5/(9a_6²)`
//!    and `a_4a_5/(4a_6²)` scale as `λ^{-3}`, not `λ^1`; eqs. (5b)/(6a) and the printed μ's
//!    give `a_4²a_5/(9a_6²)` (A) and `a_4²a_5/(4a_6²)` (B).
//! 4. **(7b) `μ_{2q+1} = 1` "for even q = 0, 2, 4, …" holds for every q** (the example itself
//!    has `μ_3 = 1`, q = 1). Probably "even n" garbled.
//! 5. **Corollary 1 cites "(1.1), (1.2)"**; it means eqs. (1), (2). The binomial in Theorem 1
//!    is printed `((n-1)/2)!/((n-1)/2−k)! k!`; it is the ordinary binomial coefficient.
//! 6. **Ranges.** (7a) prints `q = 0 … (n-2)/2`; only `r = 2q, 2q+1 ≤ n-3` are used.
//! 7. **"Inward step keeps it stable" is not what the theorem says, and it is false in
//!    general.** Decreasing one maximised coefficient from the extreme point gives a stable
//!    polynomial only when the imaginary root pair is simple (n = 3; n = 4 point A). For
//!    larger n the m-fold pair splits with one branch into the right half-plane, and at B
//!    the root `s = 0` stays. What holds instead (tested) is that the point is a limit of
//!    stable polynomials with the same three leading coefficients.
//!
//! # Numerical notes
//!
//! Roots come from the eigenvalues of the (balanced) companion matrix. A root of
//! multiplicity `k` is only determined to about `|root|·(n·u)^{1/k}` (`u` = 2.2e-16) by any
//! backward-stable method, so at the extreme points (k = m or m−1) the computed `max Re`
//! is ~1e-3 rather than 1e-16; the tests use that bound. Near such points the
//! floating-point Hurwitz minors cannot decide the sign either (`Δ_{n-1}` vanishes like
//! `δ^m`), so [`is_stable`] should be read with a tolerance there.

use nalgebra::DMatrix;
use serde::Serialize;

use thiserror::Error;

/// Errors of [`extreme_points`] / [`extreme_points_recurrent`].
#[derive(Debug, Clone, PartialEq, Error)]
pub enum StabilityError {
    /// The theorem needs three fixed leading coefficients and at least one free one.
    #[error("order {order} is too small: the extreme-point theorem needs n ≥ 3 (three fixed leading coefficients a_(n-2), a_(n-1), a_n and at least one free coefficient)")]
    OrderTooSmall { order: usize },
    /// A stable polynomial has all coefficients positive, so the fixed ones must be too.
    #[error("leading coefficient a_{index} = {value} must be > 0 (every coefficient of a stable polynomial with a_n > 0 is positive)")]
    NonPositiveLeading { index: usize, value: f64 },
    /// Input NaN/∞, or a result coefficient overflowed.
    #[error("coefficient a_{index} = {value} is not finite")]
    NonFinite { index: usize, value: f64 },
}

/// One extreme point of the stability domain.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ExtremePoint {
    /// "max" for odd n (Theorem 1); "A" (even coefficients maximal) or "B" (odd
    /// coefficients maximal) for even n (Theorem 2).
    pub name: String,
    /// `a_0 … a_n`, ascending, the three fixed leading ones included.
    pub coefficients: Vec<f64>,
}

impl ExtremePoint {
    /// Indices of the coefficients this point maximises (the theorem's "max" entries):
    /// all of `0..=n-3` for "max", the even ones for "A", the odd ones for "B".
    pub fn maximised_indices(&self) -> Vec<usize> {
        let n = self.coefficients.len() - 1;
        (0..=n - 3)
            .filter(|&i| match self.name.as_str() {
                "A" => i % 2 == 0,
                "B" => i % 2 == 1,
                _ => true,
            })
            .collect()
    }
}

/// Drop exact trailing zeros: the order of a polynomial is its last nonzero coefficient.
pub fn trim(coeffs: &[f64]) -> &[f64] {
    let mut n = coeffs.len();
    while n > 0 && coeffs[n - 1] == 0.0 {
        n -= 1;
    }
    &coeffs[..n]
}

/// The n×n Hurwitz matrix, `H[i][j] = a_{n-1-2j+i}` (0-based, zero outside `0..=n`):
/// first row `a_{n-1}, a_{n-3}, …`, second row `a_n, a_{n-2}, …`. With `a_n > 0` this is the
/// matrix whose leading minors are all positive iff `P` is stable.
fn hurwitz_matrix(coeffs: &[f64]) -> DMatrix<f64> {
    let n = coeffs.len().saturating_sub(1);
    DMatrix::from_fn(n, n, |i, j| {
        let idx = n as isize - 1 - 2 * j as isize + i as isize;
        if idx >= 0 && (idx as usize) <= n {
            coeffs[idx as usize]
        } else {
            0.0
        }
    })
}

/// Leading principal minors `Δ_1 … Δ_n` of the Hurwitz matrix of the polynomial as given
/// (n = `coeffs.len() − 1`, no trimming or sign normalisation; the stability reading of the
/// signs assumes `a_n > 0`). `Δ_1 = a_{n-1}`, `Δ_n = a_0·Δ_{n-1}`. Computed by LU with partial
/// pivoting, one determinant per order (O(n⁴), fine for characteristic polynomials).
pub fn hurwitz_minors(coeffs: &[f64]) -> Vec<f64> {
    let h = hurwitz_matrix(coeffs);
    let n = h.nrows();
    (1..=n)
        .map(|k| h.view((0, 0), (k, k)).clone_owned().determinant())
        .collect()
}

/// Liénard–Chipart test: with `a_n > 0` (a negative leading coefficient is normalised by
/// negating the polynomial, exact trailing zeros are dropped), `P` is stable iff every
/// `a_i > 0` and `Δ_{n-1} > 0, Δ_{n-3} > 0, …` — half the minors Hurwitz needs, because
/// positive coefficients already imply the others. Any order ≥ 1; a nonzero constant has no
/// roots and counts as stable; empty/zero/non-finite input is not stable.
pub fn is_stable(coeffs: &[f64]) -> bool {
    let c = trim(coeffs);
    if c.is_empty() || c.iter().any(|x| !x.is_finite()) {
        return false;
    }
    let sign = c[c.len() - 1].signum();
    let c: Vec<f64> = c.iter().map(|x| x * sign).collect();
    if c.iter().any(|&x| x <= 0.0) {
        return false;
    }
    let n = c.len() - 1;
    if n <= 2 {
        return true; // positive coefficients suffice up to order 2
    }
    let minors = hurwitz_minors(&c);
    // Δ_k for k = n-1, n-3, … ≥ 1 (minors[k-1]).
    (1..n).rev().step_by(2).all(|k| minors[k - 1] > 0.0)
}

/// Parlett–Reinsch balancing by powers of two (exact in floating point): it equalises row
/// and column norms of the companion matrix, which otherwise loses accuracy when the
/// coefficients span many decades.
fn balance(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    let radix = 2.0_f64;
    let mut converged = false;
    let mut sweeps = 0;
    while !converged && sweeps < 100 {
        converged = true;
        sweeps += 1;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += m[(j, i)].abs();
                    r += m[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            let mut f = 1.0;
            let mut g = r / radix;
            while c < g {
                f *= radix;
                c *= radix * radix;
            }
            g = r * radix;
            while c > g {
                f /= radix;
                c /= radix * radix;
            }
            if (c + r) / f < 0.95 * s {
                converged = false;
                for j in 0..n {
                    m[(i, j)] /= f;
                }
                for j in 0..n {
                    m[(j, i)] *= f;
                }
            }
        }
    }
}

/// Roots as `(re, im)`: eigenvalues of the balanced companion matrix of `P/a_n` via the
/// real Schur form (nalgebra). Exact trailing zeros are dropped first; non-finite input or a
/// constant gives no roots. Sorted by real part, then imaginary part, ascending (so the
/// last root has the largest real part).
pub fn roots(coeffs: &[f64]) -> Vec<(f64, f64)> {
    let c = trim(coeffs);
    if c.len() < 2 || c.iter().any(|x| !x.is_finite()) {
        return Vec::new();
    }
    let n = c.len() - 1;
    let an = c[n];
    // Companion matrix: sub-diagonal ones, last column −a_i/a_n.
    let mut m = DMatrix::<f64>::zeros(n, n);
    for i in 1..n {
        m[(i, i - 1)] = 1.0;
    }
    for i in 0..n {
        m[(i, n - 1)] = -c[i] / an;
    }
    balance(&mut m);
    let eig: Vec<(f64, f64)> = match m.clone().try_schur(f64::EPSILON, 100_000) {
        Some(schur) => schur
            .complex_eigenvalues()
            .iter()
            .map(|z| (z.re, z.im))
            .collect(),
        None => return Vec::new(),
    };
    let mut eig = eig;
    eig.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
    eig
}

/// Stability margin `−max Re(root)`: positive means stable with every mode decaying at
/// least as fast as `e^{−margin·t}`; zero is the stability boundary; negative unstable.
/// A constant (no roots) gives `+∞`; non-finite input gives NaN.
pub fn stability_margin(coeffs: &[f64]) -> f64 {
    let c = trim(coeffs);
    if c.iter().any(|x| !x.is_finite()) {
        return f64::NAN;
    }
    let r = roots(c);
    if r.is_empty() {
        return if c.is_empty() {
            f64::NAN
        } else {
            f64::INFINITY
        };
    }
    -r.iter().map(|z| z.0).fold(f64::NEG_INFINITY, f64::max)
}

/// Binomial coefficient as f64 (exact for the sizes used here).
fn binom(n: usize, k: usize) -> f64 {
    if k > n {
        return 0.0;
    }
    let k = k.min(n - k);
    (0..k).fold(1.0, |acc, i| acc * (n - i) as f64 / (i + 1) as f64)
}

fn validate(order: usize, leading: [f64; 3]) -> Result<(), StabilityError> {
    if order < 3 {
        return Err(StabilityError::OrderTooSmall { order });
    }
    for (j, &v) in leading.iter().enumerate() {
        let index = order - 2 + j;
        if !v.is_finite() {
            return Err(StabilityError::NonFinite { index, value: v });
        }
        if v <= 0.0 {
            return Err(StabilityError::NonPositiveLeading { index, value: v });
        }
    }
    Ok(())
}

fn check_finite(points: Vec<ExtremePoint>) -> Result<Vec<ExtremePoint>, StabilityError> {
    for p in &points {
        if let Some((index, &value)) = p
            .coefficients
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite())
        {
            return Err(StabilityError::NonFinite { index, value });
        }
    }
    Ok(points)
}

/// The theorem's closed form: Theorem 1 eqs. (1)–(2) for odd n, Theorem 2 eqs. (5a)–(6b)
/// (as corrected in the module doc) for even n. `leading = [a_{n-2}, a_{n-1}, a_n]`.
/// Returns `[max]` for odd n and `[A, B]` for even n.
pub fn extreme_points(
    order: usize,
    leading: [f64; 3],
) -> Result<Vec<ExtremePoint>, StabilityError> {
    validate(order, leading)?;
    let n = order;
    let [an2, an1, an] = leading;
    let mut pts = Vec::new();
    if n % 2 == 1 {
        let m = (n - 1) / 2;
        let w2 = 2.0 * an2 / ((n - 1) as f64 * an); // eq. (1)–(2): 2a_{n-2}/((n-1)a_n)
        let mut a = vec![0.0; n + 1];
        for k in 0..m {
            a[2 * k] = binom(m, k) * an1 * w2.powi((m - k) as i32); // (1)
            a[2 * k + 1] = binom(m, k) * an * w2.powi((m - k) as i32); // (2)
        }
        a[n - 2] = an2;
        a[n - 1] = an1;
        a[n] = an;
        pts.push(ExtremePoint {
            name: "max".into(),
            coefficients: a,
        });
    } else {
        let m = n / 2;
        // Point A, (5a) with the missing a_n restored, and (5b).
        let wa2 = 2.0 * an2 / (n as f64 * an);
        let mut a = vec![0.0; n + 1];
        for k in 0..m - 1 {
            a[2 * k] = binom(m, k) * an * wa2.powi((m - k) as i32); // (5a)
            a[2 * k + 1] = binom(m - 1, k) * an1 * wa2.powi((m - 1 - k) as i32);
            // (5b)
        }
        a[n - 2] = an2;
        a[n - 1] = an1;
        a[n] = an;
        pts.push(ExtremePoint {
            name: "A".into(),
            coefficients: a,
        });
        // Point B, (6a) and the corrected (6b); a_0 = 0.
        let wb2 = 2.0 * an2 / ((n - 2) as f64 * an);
        let mut b = vec![0.0; n + 1];
        for k in 0..m - 1 {
            b[2 * k + 1] = binom(m - 1, k) * an1 * wb2.powi((m - 1 - k) as i32); // (6a)
            if k >= 1 {
                b[2 * k] = binom(m - 1, k - 1) * an * wb2.powi((m - k) as i32); // (6b) corrected
            }
        }
        b[n - 2] = an2;
        b[n - 1] = an1;
        b[n] = an;
        pts.push(ExtremePoint {
            name: "B".into(),
            coefficients: b,
        });
    }
    check_finite(pts)
}

/// `μ_r` of the recurrent form, eqs. (4), (7a), (7b). `point` is "max", "A" or "B".
pub fn mu(order: usize, point: &str, r: usize) -> f64 {
    let n = order as f64;
    let q = (r / 2) as f64;
    match (point, r % 2) {
        ("max", 0) => 1.0, // (4), r = 2q
        ("max", _) => (1.0 - 1.0 / (q + 2.0)) * (1.0 - 2.0 / (n - 2.0 * q - 1.0)), // (4), r = 2q+1
        ("A", 0) => 1.0 - 2.0 / (n - 2.0 * q), // (7a)
        ("A", _) => 1.0 - 1.0 / (q + 2.0), // (7a)
        ("B", 0) => (1.0 - 1.0 / (q + 1.0)) * (1.0 - 2.0 / (n - 2.0 * q)), // (7b)
        _ => 1.0,          // (7b), every q
    }
}

/// The recurrent form (Corollaries 1–2, eq. 3): `a_r = μ_r·a_{r+1}a_{r+2}/a_{r+3}`,
/// `r = n−3 … 0`, from the three fixed coefficients. Same output layout as
/// [`extreme_points`]; an independent route to the same numbers.
pub fn extreme_points_recurrent(
    order: usize,
    leading: [f64; 3],
) -> Result<Vec<ExtremePoint>, StabilityError> {
    validate(order, leading)?;
    let n = order;
    let names: &[&str] = if n % 2 == 1 { &["max"] } else { &["A", "B"] };
    let pts = names
        .iter()
        .map(|&name| {
            let mut a = vec![0.0; n + 1];
            a[n - 2] = leading[0];
            a[n - 1] = leading[1];
            a[n] = leading[2];
            for r in (0..=n - 3).rev() {
                a[r] = mu(n, name, r) * a[r + 1] * a[r + 2] / a[r + 3];
            }
            ExtremePoint {
                name: name.into(),
                coefficients: a,
            }
        })
        .collect();
    check_finite(pts)
}

/// Whether two sets of extreme points agree to `tol` relative, coefficient by coefficient.
pub fn rel_agree(a: &[ExtremePoint], b: &[ExtremePoint], tol: f64) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(p, q)| {
            p.name == q.name
                && p.coefficients.len() == q.coefficients.len()
                && p.coefficients
                    .iter()
                    .zip(&q.coefficients)
                    .all(|(x, y)| (x - y).abs() <= tol * x.abs().max(y.abs()) || x == y)
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    const U: f64 = f64::EPSILON;

    fn close(x: f64, y: f64, tol: f64) -> bool {
        (x - y).abs() <= tol * x.abs().max(y.abs()).max(1e-300)
    }

    /// Multiply polynomials (ascending).
    fn pmul(a: &[f64], b: &[f64]) -> Vec<f64> {
        let mut c = vec![0.0; a.len() + b.len() - 1];
        for (i, x) in a.iter().enumerate() {
            for (j, y) in b.iter().enumerate() {
                c[i + j] += x * y;
            }
        }
        c
    }

    fn ppow(a: &[f64], k: usize) -> Vec<f64> {
        (0..k).fold(vec![1.0], |acc, _| pmul(&acc, a))
    }

    fn max_re(c: &[f64]) -> f64 {
        roots(c)
            .iter()
            .map(|z| z.0)
            .fold(f64::NEG_INFINITY, f64::max)
    }

    fn spectral_radius(c: &[f64]) -> f64 {
        roots(c).iter().map(|z| z.0.hypot(z.1)).fold(0.0, f64::max)
    }

    const TRIPLES: [[f64; 3]; 5] = [
        [1.0, 1.0, 1.0],
        [3.0, 2.0, 1.0],
        [10.0, 0.5, 2.0],
        [0.2, 7.0, 0.1],
        [42.0, 3.5, 1.5],
    ];

    /// The imaginary-axis frequency² of a point and the multiplicity of its pair ±iw.
    fn cluster(n: usize, name: &str, l: [f64; 3]) -> (f64, usize) {
        match name {
            "max" => (2.0 * l[0] / ((n - 1) as f64 * l[2]), (n - 1) / 2),
            "A" => (2.0 * l[0] / (n as f64 * l[2]), n / 2 - 1),
            _ => (2.0 * l[0] / ((n - 2) as f64 * l[2]), n / 2 - 1),
        }
    }

    // ---- paper examples -------------------------------------------------------------

    #[test]
    fn example_n7() {
        // Printed: max a0 = a5³a6/(27a7³), a1 = a5³/(27a7²), a2 = a5²a6/(3a7²),
        // a3 = a5²/(3a7), a4 = a5a6/a7; μ4..μ0 = 1, 1/3, 1, 1/3, 1. All as printed.
        for l in TRIPLES {
            let [a5, a6, a7] = l;
            let p = &extreme_points(7, l).unwrap()[0];
            assert_eq!(p.name, "max");
            let want = [
                a5.powi(3) * a6 / (27.0 * a7.powi(3)),
                a5.powi(3) / (27.0 * a7 * a7),
                a5 * a5 * a6 / (3.0 * a7 * a7),
                a5 * a5 / (3.0 * a7),
                a5 * a6 / a7,
                a5,
                a6,
                a7,
            ];
            for (i, (x, y)) in p.coefficients.iter().zip(want).enumerate() {
                assert!(close(*x, y, 1e-14), "a{i}: {x} vs {y}");
            }
        }
        let mus: Vec<f64> = (0..=4).rev().map(|r| mu(7, "max", r)).collect();
        let want = [1.0, 1.0 / 3.0, 1.0, 1.0 / 3.0, 1.0];
        for (x, y) in mus.iter().zip(want) {
            assert!(close(*x, y, 1e-15));
        }
    }

    #[test]
    fn example_n6() {
        for l in TRIPLES {
            let [a4, a5, a6] = l;
            let p = extreme_points(6, l).unwrap();
            assert_eq!((p[0].name.as_str(), p[1].name.as_str()), ("A", "B"));
            // Point A. Printed a1 = a4a5/(9a6²) is corrected to a4²a5/(9a6²).
            let a = [
                a4.powi(3) / (27.0 * a6 * a6),
                a4 * a4 * a5 / (9.0 * a6 * a6),
                a4 * a4 / (3.0 * a6),
                2.0 * a4 * a5 / (3.0 * a6),
            ];
            // Point B. Printed a1 = a4a5/(4a6²) is corrected to a4²a5/(4a6²).
            let b = [
                0.0,
                a4 * a4 * a5 / (4.0 * a6 * a6),
                a4 * a4 / (4.0 * a6),
                a4 * a5 / a6,
            ];
            for i in 0..4 {
                assert!(close(p[0].coefficients[i], a[i], 1e-14), "A a{i}");
                assert!(
                    close(p[1].coefficients[i], b[i], 1e-14) || b[i] == p[1].coefficients[i],
                    "B a{i}"
                );
            }
        }
        // Printed μ3, μ2, μ1, μ0: A = 2/3, 1/2, 1/2, 2/3; B = 1, 1/4, 1, 0.
        let a: Vec<f64> = (0..=3).rev().map(|r| mu(6, "A", r)).collect();
        let b: Vec<f64> = (0..=3).rev().map(|r| mu(6, "B", r)).collect();
        for (x, y) in a.iter().zip([2.0 / 3.0, 0.5, 0.5, 2.0 / 3.0]) {
            assert!(close(*x, y, 1e-15));
        }
        for (x, y) in b.iter().zip([1.0, 0.25, 1.0, 0.0]) {
            assert!((x - y).abs() < 1e-15);
        }
        // The printed μ's are the ratios a_r a_{r+3}/(a_{r+1}a_{r+2}) of the *corrected*
        // example coefficients, which is what proves the printed a1's misprinted.
        let p = extreme_points(6, [3.0, 2.0, 1.0]).unwrap();
        for (pt, want) in p.iter().zip([a, b]) {
            let c = &pt.coefficients;
            for r in 0..=3 {
                let ratio = c[r] * c[r + 3] / (c[r + 1] * c[r + 2]);
                assert!((ratio - want[3 - r]).abs() < 1e-14, "{} μ{r}", pt.name);
            }
        }
    }

    /// The closed forms are the coefficients of the factored boundary polynomials
    /// (our re-derivation): max = (a_n s + a_{n-1})(s²+w²)^m, A = (s²+w²)^{m-1}(a_n s² +
    /// a_{n-1}s + a_n w²), B = s(s²+w²)^{m-1}(a_n s + a_{n-1}).
    #[test]
    fn closed_form_is_factored_polynomial() {
        for n in 3..=12 {
            for l in TRIPLES {
                for p in extreme_points(n, l).unwrap() {
                    let (w2, _) = cluster(n, &p.name, l);
                    let f = match p.name.as_str() {
                        "max" => pmul(&[l[1], l[2]], &ppow(&[w2, 0.0, 1.0], (n - 1) / 2)),
                        "A" => pmul(&[l[2] * w2, l[1], l[2]], &ppow(&[w2, 0.0, 1.0], n / 2 - 1)),
                        _ => pmul(&[0.0, l[1], l[2]], &ppow(&[w2, 0.0, 1.0], n / 2 - 1)),
                    };
                    for (i, (x, y)) in p.coefficients.iter().zip(&f).enumerate() {
                        assert!(
                            close(*x, *y, 1e-12) || x == y,
                            "n={n} {} a{i}: {x} vs {y}",
                            p.name
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn closed_and_recurrent_agree() {
        for n in 3..=12 {
            for l in TRIPLES {
                let a = extreme_points(n, l).unwrap();
                let b = extreme_points_recurrent(n, l).unwrap();
                assert!(rel_agree(&a, &b, 1e-9), "n={n} {l:?}\n{a:?}\n{b:?}");
            }
        }
    }

    #[test]
    fn errors() {
        assert_eq!(
            extreme_points(2, [1.0; 3]),
            Err(StabilityError::OrderTooSmall { order: 2 })
        );
        assert!(matches!(
            extreme_points_recurrent(5, [1.0, 0.0, 1.0]),
            Err(StabilityError::NonPositiveLeading { index: 4, .. })
        ));
        assert!(matches!(
            extreme_points(5, [f64::NAN, 1.0, 1.0]),
            Err(StabilityError::NonFinite { index: 3, .. })
        ));
        let msg = StabilityError::NonPositiveLeading {
            index: 4,
            value: -1.0,
        }
        .to_string();
        assert!(msg.contains("a_4") && msg.contains("> 0"), "{msg}");
        assert!(extreme_points(400, [1e300, 1.0, 1e-300]).is_err()); // overflow reported
    }

    // ---- boundary ------------------------------------------------------------------

    /// Tolerance on |max Re| at a point whose imaginary pair has multiplicity k: a
    /// backward-stable eigensolver perturbs the coefficients by ~n·u relative, which moves a
    /// k-fold root by ~ρ·(n·u)^{1/k}; we allow a factor 1e3 in the perturbation for the
    /// companion-matrix norm.
    fn boundary_tol(n: usize, k: usize, rho: f64) -> f64 {
        rho * (1e3 * n as f64 * U).powf(1.0 / k as f64)
    }

    #[test]
    fn extreme_points_on_boundary() {
        let mut worst: f64 = 0.0;
        for n in 3..=12 {
            for l in TRIPLES {
                for p in extreme_points(n, l).unwrap() {
                    let c = &p.coefficients;
                    let (w2, k) = cluster(n, &p.name, l);
                    let w = w2.sqrt();
                    // (i) P(iw) = 0 to rounding: the root pair ±iw is exactly on the axis.
                    let (mut re, mut im, mut scale) = (0.0, 0.0, 0.0);
                    for (j, a) in c.iter().enumerate() {
                        let t = a * w.powi(j as i32);
                        scale += t.abs();
                        match j % 4 {
                            0 => re += t,
                            1 => im += t,
                            2 => re -= t,
                            _ => im -= t,
                        }
                    }
                    assert!(re.hypot(im) <= 1e-13 * scale, "n={n} {}: |P(iw)|", p.name);
                    // (ii) computed max Re ≈ 0 within the multiplicity-aware tolerance.
                    let rho = spectral_radius(c);
                    let mr = max_re(c);
                    let tol = boundary_tol(n, k, rho);
                    worst = worst.max(mr.abs() / tol);
                    assert!(
                        mr.abs() <= tol,
                        "n={n} {} {l:?}: max Re {mr} > tol {tol}",
                        p.name
                    );
                    // (iii) Δ_{n-1} ≈ 0 relative to Hadamard's bound for that minor (Δ_n too,
                    // trivially, at B where a0 = 0).
                    let h = hurwitz_matrix(c);
                    let had: f64 = (0..n - 1)
                        .map(|i| {
                            (0..n - 1)
                                .map(|j| h[(i, j)] * h[(i, j)])
                                .sum::<f64>()
                                .sqrt()
                        })
                        .product();
                    let d = hurwitz_minors(c)[n - 2];
                    assert!(
                        d.abs() <= 1e-12 * had,
                        "n={n} {}: Δ_(n-1) = {d}, bound {had}",
                        p.name
                    );
                }
            }
        }
        eprintln!("worst |max Re| / tol = {worst:.3}");
    }

    /// Numerical noise radius of the computed roots around ±iw: the largest distance of a
    /// k computed roots nearest to +iw from it. For a k-fold pair this is the
    /// ~ρ·(n·u)^{1/k} blur of any backward-stable eigensolver, measured rather than guessed.
    fn cluster_spread(c: &[f64], w: f64, k: usize) -> f64 {
        let mut d: Vec<f64> = roots(c)
            .iter()
            .filter(|z| z.1 >= 0.0)
            .map(|z| z.0.hypot(z.1 - w))
            .collect();
        d.sort_by(f64::total_cmp);
        d[k - 1]
    }

    /// Raising any maximised coefficient by 1e-6 (relative) leaves the closure of the
    /// stable set, so some root must be strictly in the right half-plane. We require its
    /// real part to exceed three times the measured noise radius of the unperturbed
    /// cluster (plus 1e-12·ρ for the simple-pair cases, where that radius is ~1e-16).
    #[test]
    fn outward_step_is_unstable() {
        let mut worst = f64::INFINITY;
        for n in 3..=12 {
            for l in TRIPLES {
                for p in extreme_points(n, l).unwrap() {
                    let (w2, k) = cluster(n, &p.name, l);
                    let noise = 3.0 * cluster_spread(&p.coefficients, w2.sqrt(), k)
                        + 1e-12 * spectral_radius(&p.coefficients);
                    for i in p.maximised_indices() {
                        let mut c = p.coefficients.clone();
                        c[i] *= 1.0 + 1e-6;
                        let mr = max_re(&c);
                        worst = worst.min(mr / noise);
                        assert!(
                            mr > noise,
                            "n={n} {} a{i} {l:?}: max Re {mr} not above noise {noise}",
                            p.name
                        );
                        if n <= 6 {
                            // Few enough roots that the float minors are decisive here.
                            assert!(!is_stable(&c), "n={n} {} a{i}", p.name);
                        }
                    }
                }
            }
        }
        eprintln!("outward: worst max Re / (3·noise) = {worst:.2}");
    }

    /// The theorem does not claim that a single-coordinate step inward is stable, and it is
    /// not in general: only where the imaginary pair is simple (n = 3, and n = 4 at A).
    #[test]
    fn inward_step_single_coordinate() {
        for l in TRIPLES {
            let p = &extreme_points(3, l).unwrap()[0];
            let mut c = p.coefficients.clone();
            c[0] *= 1.0 - 1e-6;
            assert!(is_stable(&c) && stability_margin(&c) > 0.0);
            let a = &extreme_points(4, l).unwrap()[0];
            let mut c = a.coefficients.clone();
            c[0] *= 1.0 - 1e-6;
            assert!(is_stable(&c) && stability_margin(&c) > 0.0);
            // n = 7: a0 decreased → the triple pair splits, a branch goes right.
            let p = &extreme_points(7, l).unwrap()[0];
            let mut c = p.coefficients.clone();
            c[0] *= 1.0 - 1e-6;
            let (w2, _) = cluster(7, "max", l);
            assert!(
                max_re(&c) > 3.0 * cluster_spread(&p.coefficients, w2.sqrt(), 3),
                "{l:?}"
            );
            // B keeps the root s = 0 (a0 = 0) whatever a_1 does.
            let b = &extreme_points(6, l).unwrap()[1];
            let mut c = b.coefficients.clone();
            c[1] *= 1.0 - 1e-6;
            assert!(!is_stable(&c));
        }
    }

    /// Stable polynomial from Hermite–Biehler data: `x` = roots (in −s²) of the part
    /// carrying a_n, `y` = those of the other part, strictly interlacing.
    fn hb_poly(n: usize, an: f64, an1: f64, x: &[f64], y: &[f64]) -> Vec<f64> {
        let prod = |r: &[f64]| {
            r.iter()
                .fold(vec![1.0], |acc, &ri| pmul(&acc, &[ri, 0.0, 1.0]))
        };
        let (even, odd) = if n % 2 == 1 {
            (pmul(&[an1], &prod(y)), pmul(&[0.0, an], &prod(x)))
        } else {
            (pmul(&[an], &prod(x)), pmul(&[0.0, an1], &prod(y)))
        };
        (0..=n)
            .map(|i| even.get(i).copied().unwrap_or(0.0) + odd.get(i).copied().unwrap_or(0.0))
            .collect()
    }

    /// "Inward" in the sense that does hold: each extreme point is the limit of stable
    /// polynomials with the same three leading coefficients (distance O(δ)).
    #[test]
    fn points_are_limits_of_stable_polynomials() {
        for n in 3..=10 {
            let m = n / 2; // odd: m = (n-1)/2 ; even: m = n/2
            for l in TRIPLES {
                for p in extreme_points(n, l).unwrap() {
                    let (w2, _) = cluster(n, &p.name, l);
                    for &d in &[1e-1, 3e-2, 1e-2] {
                        let c = |i: usize, cnt: usize| i as f64 - (cnt as f64 - 1.0) / 2.0;
                        let (x, y): (Vec<f64>, Vec<f64>) = match p.name.as_str() {
                            "max" => {
                                let x: Vec<f64> =
                                    (0..m).map(|i| w2 * (1.0 + d * c(i, m))).collect();
                                let y = x.iter().map(|xi| xi - d * d * w2).collect();
                                (x, y)
                            }
                            "A" => {
                                let x: Vec<f64> =
                                    (0..m).map(|i| w2 * (1.0 + d * c(i, m))).collect();
                                let y = x[..m - 1].iter().map(|xi| xi + d * d * w2).collect();
                                (x, y)
                            }
                            _ => {
                                let mut x = vec![d * w2];
                                x.extend((0..m - 1).map(|i| {
                                    w2 * (1.0 + d * c(i, m - 1)) - d * w2 / (m - 1) as f64
                                }));
                                let y = x[1..].iter().map(|xi| xi - d * d * w2).collect();
                                (x, y)
                            }
                        };
                        let q = hb_poly(n, l[2], l[1], &x, &y);
                        assert!(close(q[n - 2], l[0], 1e-12) && q[n - 1] == l[1] && q[n] == l[2]);
                        let mg = stability_margin(&q);
                        assert!(mg > 0.0, "n={n} {} δ={d}: margin {mg}", p.name);
                        // Liénard–Chipart in f64 too, except at δ = 0.01 for n ≥ 9 where
                        // Δ_{n-1} ~ 1e-24 is below its own rounding error (module doc).
                        if d >= 3e-2 || n <= 8 {
                            assert!(is_stable(&q), "n={n} {} δ={d}: LC", p.name);
                        }
                        // Relative distance; a coefficient that is 0 at the point (a_0 at B)
                        // is measured against its natural scale |a_{i+2}|·w².
                        let b = &p.coefficients;
                        let dist = (0..=n)
                            .map(|i| {
                                let scale =
                                    b[i].abs().max(b.get(i + 2).map_or(0.0, |v| v.abs() * w2));
                                (q[i] - b[i]).abs() / scale
                            })
                            .fold(0.0, f64::max);
                        assert!(dist < 20.0 * d, "n={n} {} δ={d}: dist {dist}", p.name);
                    }
                }
            }
        }
    }

    // ---- property tests --------------------------------------------------------------

    /// The bound the theorem gives each lower coefficient: odd n → the "max" point for
    /// all a_0..a_{n-3}; even n → A for even indices, B for odd indices.
    fn bounds(n: usize, l: [f64; 3]) -> Vec<f64> {
        let p = extreme_points(n, l).unwrap();
        (0..=n - 3)
            .map(|i| {
                if p.len() == 1 {
                    p[0].coefficients[i]
                } else {
                    p[i % 2].coefficients[i]
                }
            })
            .collect()
    }

    fn assert_within(c: &[f64], ctx: &str) {
        let n = c.len() - 1;
        let b = bounds(n, [c[n - 2], c[n - 1], c[n]]);
        for i in 0..=n - 3 {
            assert!(
                c[i] <= b[i] * (1.0 + 1e-12),
                "{ctx}: a{i} = {} > bound {}",
                c[i],
                b[i]
            );
        }
    }

    /// Random roots in the open left half-plane → a stable polynomial; its own three
    /// leading coefficients give the bounds.
    #[test]
    fn random_lhp_roots_within_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut ratio_max = vec![0.0_f64; 13];
        for _ in 0..3000 {
            let n = rng.gen_range(3..=12);
            let mut c = vec![rng.gen_range(0.1..5.0)];
            let mut deg = 0;
            while deg < n {
                let re = -rng.gen_range(1e-3..3.0_f64);
                if n - deg >= 2 && rng.gen_bool(0.6) {
                    let im = rng.gen_range(0.0..5.0_f64);
                    c = pmul(&c, &[re * re + im * im, -2.0 * re, 1.0]);
                    deg += 2;
                } else {
                    c = pmul(&c, &[-re, 1.0]);
                    deg += 1;
                }
            }
            assert!(is_stable(&c));
            assert_within(&c, &format!("n={n}"));
            let b = bounds(n, [c[n - 2], c[n - 1], c[n]]);
            ratio_max[n] = ratio_max[n].max(c[0] / b[0]);
        }
        eprintln!("max a0/bound by n: {:?}", &ratio_max[3..]);
    }

    /// Random stable polynomials with a *fixed* leading triple, sampled through
    /// Hermite–Biehler interlacing (this covers every stable polynomial with that triple).
    #[test]
    fn random_interlacing_within_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for _ in 0..3000 {
            let n = rng.gen_range(3..=12);
            let l = TRIPLES[rng.gen_range(0..TRIPLES.len())];
            let (nx, ny) = if n % 2 == 1 {
                ((n - 1) / 2, (n - 1) / 2)
            } else {
                (n / 2, n / 2 - 1)
            };
            // x: sorted, positive, sum a_{n-2}/a_n.
            let mut x: Vec<f64> = (0..nx).map(|_| rng.gen_range(1e-3..1.0)).collect();
            x.sort_by(f64::total_cmp);
            let s: f64 = x.iter().sum();
            x.iter_mut().for_each(|v| *v *= l[0] / l[2] / s);
            let y: Vec<f64> = (0..ny)
                .map(|i| {
                    let (lo, hi) = if n % 2 == 1 {
                        (if i == 0 { 0.0 } else { x[i - 1] }, x[i])
                    } else {
                        (x[i], x[i + 1])
                    };
                    lo + (hi - lo) * rng.gen_range(0.01..0.99)
                })
                .collect();
            let c = hb_poly(n, l[2], l[1], &x, &y);
            assert!(close(c[n - 2], l[0], 1e-12));
            assert!(is_stable(&c), "HB sample not stable: n={n}");
            assert_within(&c, &format!("interlacing n={n}"));
        }
    }

    /// Rejection sampling, independent of the Hermite–Biehler argument: uniform lower
    /// coefficients in [0, 1.3·bound], kept if Liénard–Chipart says stable (n = 3..6).
    #[test]
    fn rejection_sampling_within_bounds() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for n in 3..=6 {
            let l = [3.0, 2.0, 1.0];
            let b = bounds(n, l);
            let mut accepted = 0;
            let mut best = vec![0.0_f64; n - 2];
            for _ in 0..200_000 {
                let mut c: Vec<f64> = b.iter().map(|bi| rng.gen_range(0.0..1.3 * bi)).collect();
                c.extend_from_slice(&l);
                if is_stable(&c) && stability_margin(&c) > 0.0 {
                    accepted += 1;
                    assert_within(&c, &format!("rejection n={n}"));
                    for i in 0..n - 2 {
                        best[i] = best[i].max(c[i] / b[i]);
                    }
                }
            }
            assert!(accepted > 100, "n={n}: only {accepted} accepted");
            eprintln!("n={n}: accepted {accepted}, best coefficient/bound {best:?}");
        }
    }

    #[test]
    fn lienard_chipart_agrees_with_roots() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (mut stable, mut total) = (0, 0);
        for _ in 0..20_000 {
            let n = rng.gen_range(1..=10);
            // Mostly-positive coefficients so that a fair share is stable.
            let c: Vec<f64> = (0..=n)
                .map(|_| {
                    if rng.gen_bool(0.95) {
                        rng.gen_range(0.05..3.0)
                    } else {
                        rng.gen_range(-1.0..1.0)
                    }
                })
                .collect();
            let margin = stability_margin(&c);
            // Within ~1e-6·ρ of the axis the floating-point verdicts are not decisive.
            if margin.abs() < 1e-6 * spectral_radius(&c).max(1.0) {
                continue;
            }
            total += 1;
            let lc = is_stable(&c);
            assert_eq!(lc, margin > 0.0, "{c:?}: LC {lc}, margin {margin}");
            stable += lc as usize;
        }
        eprintln!("{stable}/{total} stable");
        assert!(stable > total / 10);
        // Negative leading coefficient and trailing zeros are normalised.
        assert!(is_stable(&[-2.0, -3.0, -1.0]));
        assert!(is_stable(&[2.0, 3.0, 1.0, 0.0]));
        assert!(!is_stable(&[]) && !is_stable(&[f64::NAN, 1.0]));
    }

    #[test]
    fn hurwitz_minors_small_orders() {
        // n = 3: Δ1 = a2, Δ2 = a2a1 − a3a0, Δ3 = a0Δ2.
        let c = [1.0, 2.0, 3.0, 4.0];
        let d = hurwitz_minors(&c);
        assert!(
            close(d[0], 3.0, 1e-15)
                && close(d[1], 3.0 * 2.0 - 4.0 * 1.0, 1e-15)
                && close(d[2], 2.0, 1e-15)
        );
        // roots of (s+1)(s+2)(s²+1)
        let r = roots(&pmul(&[2.0, 3.0, 1.0], &[1.0, 0.0, 1.0]));
        let want = [(-2.0, 0.0), (-1.0, 0.0), (0.0, -1.0), (0.0, 1.0)];
        for (a, b) in r.iter().zip(want) {
            assert!(
                (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12,
                "{r:?}"
            );
        }
    }

    /// The table in docs/stability-domains.md §4 (leading triple 3, 2, 1).
    #[test]
    fn documented_numbers() {
        let want7 = [2.0, 1.0, 6.0, 3.0, 6.0, 3.0, 2.0, 1.0];
        let want_a = [1.0, 2.0, 3.0, 4.0, 3.0, 2.0, 1.0];
        let want_b = [0.0, 4.5, 2.25, 6.0, 3.0, 2.0, 1.0];
        let p7 = extreme_points(7, [3.0, 2.0, 1.0]).unwrap();
        let p6 = extreme_points(6, [3.0, 2.0, 1.0]).unwrap();
        for (got, want) in [
            (&p7[0], &want7[..]),
            (&p6[0], &want_a[..]),
            (&p6[1], &want_b[..]),
        ] {
            for (x, y) in got.coefficients.iter().zip(want) {
                assert!(
                    (x - y).abs() < 1e-13,
                    "{}: {:?}",
                    got.name,
                    got.coefficients
                );
            }
        }
    }
}
