//! The signal model: each detector's cosine-law signal, ideal or noisy.

use super::*;

/// Noise-free relative signals `y_i = max(0, e_iᵀ e_c)` into `out` (allocation-free).
pub fn ideal_signals_into(layout: &DetectorLayout, e_c: [f64; 3], out: &mut [f64]) {
    for (o, n) in out.iter_mut().zip(layout.normals().iter()) {
        *o = dot(n, &e_c).max(0.0);
    }
}

/// Relative signals with noise and dark failures, eq. (3): `y_i = f_i (max(0, e_iᵀe_c) + η_i)`,
/// `f_i = 0` for the detectors in `failed_mask`.
pub fn simulate_signals_into<R: Rng>(
    layout: &DetectorLayout,
    e_c: [f64; 3],
    sigma_rel: f64,
    failed_mask: u64,
    rng: &mut R,
    out: &mut [f64],
) {
    let noise = Normal::new(0.0, sigma_rel).expect("σ finite");
    for (i, (o, n)) in out.iter_mut().zip(layout.normals().iter()).enumerate() {
        let y = dot(n, &e_c).max(0.0) + noise.sample(rng);
        *o = if failed_mask >> i & 1 == 1 { 0.0 } else { y };
    }
}
