//! Sun direction from a multi-detector (pyro-detector) sun sensor, its error with failed
//! detectors, and fault detection and isolation (FDI) of failed detectors.
//!
//! Seed paper 2 — Reutov & Shelomanov, "Reliability and robustness of navigation instruments
//! based on multi-component optical receivers" (`docs/papers.md`, paper 2). See
//! `docs/sun-sensor.md` for the English summary, the re-derivations, the departures from the
//! printed text and the numbers reproduced.
//!
//! # The paper's model
//!
//! Detector `i` has the unit aperture normal `e_i`; its output is
//! `u_i = u_m · max(0, e_iᵀ e_c) + η_i`, `η_i` white with standard deviation `σ_η`
//! (`u_m`: output at normal incidence). All signals here are **relative**: `y_i = u_i / u_m`,
//! and the noise is given as `σ_rel = σ_η / u_m` (the paper's 0.001).
//!
//! * Eq. (1), least squares over the used detectors `U`:
//!   `ê_c = E_Σ⁻¹ Σ_{i∈U} y_i e_i`, `E_Σ = Σ_{i∈U} e_i e_iᵀ`.
//! * Eq. (2): `R_C = σ_rel² E_Σ⁻¹` (unbiased while every used detector is lit and healthy).
//! * Eq. (3): failure model `v_i = f_i u_i`, `f_i = 0` with probability `q` (a failed detector
//!   is dark: zero output, noise included), 1 otherwise, independent.
//! * Eq. (4): failed detectors **not excluded**, all lit: mean error `−q e_c`.
//! * Eq. (5): `R_C1 = q(1−q) E_Σ⁻¹ (Σ E_i E_C E_i) E_Σ⁻¹ + (1−q) R_C`, `E_i = e_i e_iᵀ`,
//!   `E_C = e_c e_cᵀ` (re-derived; the printed intermediate line has `E_k` for `E_i` and a
//!   garbled cross term that averages to zero). In general (some detectors in shadow) this
//!   module uses `a_i = e_i max(0, e_iᵀe_c)` and `Σ a_i a_iᵀ`, which is the same when all are lit.
//! * Eq. (6): second moment `R_C1Σ = b bᵀ + R_C1`, `b = −q e_c` when all are lit.
//! * Eq. (7): `δθ = ‖ê_c − e_c‖` (of the *unnormalised* estimate); rms `= √tr(R)`.
//!
//! # Beyond the paper
//!
//! * Threshold exclusion of dark detectors (`y_i ≤ threshold`), manual exclusion.
//! * Residual FDI of detectors that fail *not dark* (stuck, biased): global χ² test of the
//!   least-squares residuals at false-alarm probability `α`; if it fails, the detector with the
//!   largest normalised residual `|r_i| / (σ √(1 − h_ii))` is excluded and the estimate is
//!   repeated, until the residuals are consistent, [`FdiConfig::max_isolations`] is reached,
//!   or only 4 detectors remain (with one redundant measurement a fault can be detected but
//!   not isolated: all normalised residuals are equal; reported as `consistent = false`).
//! * Monte Carlo of Fig. 4 with and without exclusion, and the exact "with exclusion" curve by
//!   enumeration of the failure patterns.
//!
//! # Allocation
//!
//! [`estimate_fixed`] (and [`estimate_not_excluded`]) are allocation-free: the detector sets are
//! `u64` bit masks ([`MAX_DETECTORS`] = 64), all matrices are nalgebra 3×3 on the stack.
//! [`estimate`] / [`estimate_fdi`] wrap it and return index `Vec`s for convenience. Layout
//! parsing, Monte Carlo and the JSON report allocate (not per step).
//!
//! Detector indices are 0-based in this API; the CLI and the JSON report use the paper's
//! 1-based numbers (`failed`, `used`, …).

// What the files below share (each starts with `use super::*`); one concern per file.
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

use std::path::Path;

/// Largest layout supported (detector sets are `u64` masks).
pub const MAX_DETECTORS: usize = 64;

/// Relative smallest/largest eigenvalue of `E_Σ` below which the used normals are taken as not
/// spanning 3-D.
pub const RANK_TOL: f64 = 1e-9;

/// The paper's noise `σ_η / u_m`.
pub const PAPER_SIGMA_REL: f64 = 0.001;

/// The paper's sun direction as printed, `(0.2, 0.959, 0.2)` (norm 0.99984; normalise it with
/// [`unit`] before use — every function here that takes `e_c` normalises it).
pub const PAPER_SUN: [f64; 3] = [0.2, 0.959, 0.2];

/// Default dark threshold for a noise level: `5 σ_rel`. The paper takes "practically zero";
/// with exactly zero a shaded detector passes half the time on its own noise.
pub fn default_threshold(sigma_rel: f64) -> f64 {
    5.0 * sigma_rel
}

mod error;
mod estimate;
mod failure_model;
mod layout;
mod monte_carlo;
mod signals;
mod vector;

pub use error::*;
pub use estimate::*;
pub use failure_model::*;
pub use layout::*;
pub use monte_carlo::*;
pub use signals::*;
pub use vector::*;

#[cfg(test)]
mod tests;
