//! `skybus analyze identification`'s JSON (identification paper): the estimates, their standard
//! deviations, the splitting chosen and its alternatives, the identified and reference modes,
//! and the Monte-Carlo statistics, from the library in `algo::identification`.

use crate::algo::identification::*;
use nalgebra::{Matrix4, Vector4};
use serde_json::{json, Value};

/// The four unknowns as `{"u24", "u31", "u33", "u34"}`.
fn unknowns_json(u: &Unknowns) -> Value {
    json!({"u24": u.u24, "u31": u.u31, "u33": u.u33, "u34": u.u34})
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
        out.insert("true".into(), unknowns_json(&cfg.truth));
    } else {
        // The model file's [truth], e.g. a third party's linearization: what a recorded flight's
        // estimates are compared with.
        out.insert("reference".into(), unknowns_json(&cfg.truth));
    }
    out.insert("estimated".into(), unknowns_json(&est.unknowns));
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
    out.insert("std".into(), unknowns_json(&est.std));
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
    let (acc, count) = new_state_noise_sums(cfg, ranked, noise_scale, trials, seed)?;
    let table = new_state_sigma_json(cfg, ranked, &acc, count, noise_scale);
    let est = estimate_statistics_json(cfg, noise_scale, trials, seed)?;
    Ok(
        json!({"trials": trials, "first_seed": seed, "new_state_sigma": table, "least_trace": est[0], "largest_trace": est[1]}),
    )
}

/// Sums of squares of the new state variables' noise η = Nσ ξ for each splitting over all
/// trials' samples, and the number of samples.
fn new_state_noise_sums(
    cfg: &IdentConfig,
    ranked: &[Splitting],
    noise_scale: f64,
    trials: usize,
    seed: u64,
) -> Result<(Vec<[f64; 4]>, usize)> {
    // noise in the new variables: η = Nσ ξ, sampled with the simulator's generator
    let mut acc = vec![[0.0f64; 4]; ranked.len()];
    let mut count = 0usize;
    // The noise-free record is the same for every trial.
    let clean = simulate(
        &cfg.known,
        &cfg.truth,
        &cfg.simulation,
        &cfg.noise.sigma,
        0.0,
        0,
    )?;
    for t in 0..trials {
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
    Ok((acc, count))
}

/// Each splitting's MC σ of the new state variables beside the analytic √diag(N D Nᵀ).
fn new_state_sigma_json(
    cfg: &IdentConfig,
    ranked: &[Splitting],
    acc: &[[f64; 4]],
    count: usize,
    noise_scale: f64,
) -> Vec<Value> {
    let dxi = Matrix4::from_diagonal(&Vector4::from(
        cfg.noise.sigma.map(|s| (s * noise_scale).powi(2)),
    ));
    ranked
        .iter()
        .zip(acc)
        .map(|(s, a)| {
            let c1 = s.n[0] * dxi * s.n[0].transpose();
            let c2 = s.n[1] * dxi * s.n[1].transpose();
            json!({
                "k1_columns": cols_json(s.k1_columns), "k2_columns": cols_json(s.k2_columns),
                "sigma_z": a.map(|v| (v / count as f64).sqrt()),
                "analytic_sigma_z": [c1[(0,0)].sqrt(), c1[(1,1)].sqrt(), c2[(0,0)].sqrt(), c2[(1,1)].sqrt()],
            })
        })
        .collect()
}

/// The estimates' MC mean, std and mean reported std for the least- and the largest-trace K.
fn estimate_statistics_json(
    cfg: &IdentConfig,
    noise_scale: f64,
    trials: usize,
    seed: u64,
) -> Result<Vec<Value>> {
    let sums = monte_carlo(
        cfg,
        noise_scale,
        trials,
        seed,
        &[KChoice::LeastTrace, KChoice::WorstTrace],
    )?;
    let arr = |a: [f64; 4]| unknowns_json(&Unknowns::from_array(a));
    Ok(sums
        .iter()
        .map(|s| {
            json!({
                "k1_columns": cols_json(s.k1_columns), "k2_columns": cols_json(s.k2_columns),
                "mean": arr(s.mean), "std": arr(s.std), "mean_reported_std": arr(s.mean_reported_std),
                "failures": s.failures,
            })
        })
        .collect())
}

// ---------------------------------------------------------------------------------------------
// Tests
// ---------------------------------------------------------------------------------------------

#[cfg(test)]
mod tests {
    use super::*;

    fn cfg() -> IdentConfig {
        parse_config(crate::sim::TU154B_LONGITUDINAL).unwrap()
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
