//! Session processing of INS corrections (astro or azimuth-alignment corrections).
//!
//! Seed paper 6 — S. A. Cherenkov, I. L. Lisina, "Accuracy and noise immunity enhancement of
//! the aided inertial navigation system" (`docs/papers.md`, paper 6). See
//! `docs/ins-session.md` for the English walk-through, the re-derivations, the departures from
//! the printed text and the comparison with a Kalman filter.
//!
//! # The algorithm (one component β of the kinematic error, `n` measurements `Δt` apart)
//!
//! Notation: measurements `β_i` at `t_i`, `i = 1..n` (0-based `0..n` in code), threshold
//! `δ = D/R` with `D` the admissible astro-sight failure error in km and `R = 6370 km`.
//!
//! 1. **Threshold control.** Quorum (2-out-of-3) check of `β_1, β_2, β_3` against `δ`; then
//!    the jump check (5) `|β_{i+1} − β_i| ≤ δ` for the following measurements, a failing one
//!    being normalised (6) to `β_{i+1} := β_i + sgn(β_{i+1} − β_i)·δ`.
//! 2. **Drift.** Half-session means (7) and the drift (8)
//!    `v_½ = (β̄₂ − β̄₁)/(t̄₂ − t̄₁)` (= `2(β̄₂ − β̄₁)/T` for the paper's regular session);
//!    pairwise drifts (9) `v_i = (β_i − β_{i−1})/(t_i − t_{i−1})`; variance about `v_½` (10),
//!    σ_v (11); 3σ test (12) and normalisation (13) `v_i := v_½ + sgn(v_i − v_½)·3σ_v`;
//!    refined drift (14) `v = mean(v_i)`.
//! 3. **β.** Reduction to the first epoch (15) `β*_i = β_i − v (t_i − t_1)`; mean (16);
//!    variance and σ_β over `n` (17); 3σ test (18) and normalisation (19)
//!    `β*_i := β̄* + sgn(β*_i − β̄*)·3σ_β`; corrected estimate (20)
//!    `β̃_i = β̄*' + v (t_i − t_1)` with `β̄*'` the mean of the normalised `β*`.
//!
//! Departures from the print (details in the docs): (6), (13), (19) clip the *deviation* and
//! keep its sign (the printed `|x| = |ref| + k` only agrees when `x` and `ref` have the same
//! sign and `|x| > |ref|`); (15) and (20) lack the factor `Δt` (`v·(i − 1)` is rad/s × 1):
//! the code uses `v·(t_i − t_1)`; (20) uses the normalised mean `β̄*'` rather than the
//! individual `β*_i`, which would hand back the raw measurement (the literal form is kept in
//! [`SessionSteps::beta_literal_20`]). The 3σ steps can be repeated ([`SessionParams::passes`],
//! the "iterative processing of the same array" the paper's conclusion allows); the default,
//! one pass, is the print.
//!
//! After the session, [`Predictor`] is the "prediction" mode: `β(t) = β_end + v (t − t_end)`.
//!
//! [`process_session`] allocates its result (and the per-step trace). The online path,
//! [`SessionProcessor`], keeps fixed-capacity buffers ([`MAX_N`]) and allocates nothing per
//! measurement or per session. [`KalmanBetaDrift`] is the 2-state baseline the paper argues
//! against; [`compare`] runs both on seeded simulated sessions with gross outliers.

// What the files below share (each starts with `use super::*`); one concern per file.
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Capacity of the fixed buffers of [`SessionProcessor`]; also the largest `n`.
pub const MAX_N: usize = 64;

/// Earth radius of the paper's threshold `D/6370`, km.
pub const EARTH_RADIUS_KM: f64 = 6370.0;

/// Most 3σ-normalisation passes accepted by [`SessionParams::validate`].
pub const MAX_PASSES: usize = 10;

mod compare;
mod csv;
mod error;
mod kalman;
mod params;
mod predictor;
mod processor;
mod session;
mod steps;

pub use compare::*;
pub use csv::*;
pub use error::*;
pub use kalman::*;
pub use params::*;
pub use predictor::*;
pub use processor::*;
pub use session::*;
pub use steps::*;

#[cfg(test)]
mod tests;
