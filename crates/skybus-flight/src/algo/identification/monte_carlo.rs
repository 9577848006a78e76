//! Monte-Carlo statistics of the estimates.

use super::*;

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

pub(super) fn summarize(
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
