//! Tests of session processing.
use super::*;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

/// δ = 1 km / 6370 km.
fn p14() -> SessionParams {
    SessionParams::default()
}

fn session(betas: &[f64], dt: f64) -> Vec<(f64, f64)> {
    betas
        .iter()
        .enumerate()
        .map(|(i, &b)| (i as f64 * dt, b))
        .collect()
}

#[test]
fn params_validate_and_deserialize() {
    assert!(p14().validate().is_ok());
    assert!(close(p14().threshold_rad(), 1.0 / 6370.0, 1e-15));
    let p: SessionParams = serde_json::from_str(r#"{"n":14,"dt_s":60,"d":2.0}"#).unwrap();
    assert_eq!(p.d_km, 2.0);
    assert_eq!(p.passes, 1);
    assert!(
        serde_json::from_str::<SessionParams>(r#"{"n":14,"dt_s":60,"d_km":1,"extra":1}"#).is_err()
    );
    for bad in [
        SessionParams { n: 2, ..p14() },
        SessionParams { n: 65, ..p14() },
        SessionParams { dt_s: 0.0, ..p14() },
        SessionParams {
            d_km: f64::NAN,
            ..p14()
        },
        SessionParams { passes: 0, ..p14() },
    ] {
        assert!(
            matches!(bad.validate(), Err(InsError::InvalidParam { .. })),
            "{bad:?}"
        );
    }
}

#[test]
fn quorum_cases() {
    let d = 1.0;
    // all agree
    let mut b = [0.0, 0.5, 0.9];
    let q = step_quorum(&mut b, d);
    assert!(q.ok && q.normalised.is_none() && q.agree == [true, true, true]);
    // one pair fails (1,3) but 2 agrees with both: accepted
    let mut b = [0.0, 0.8, 1.6];
    let q = step_quorum(&mut b, d);
    assert_eq!(
        (q.ok, q.normalised, q.agree),
        (true, None, [true, false, true])
    );
    // β2 disagrees with both: normalised to mean(β1, β3) + δ = 0.1 + 1
    let mut b = [0.0, 5.0, 0.2];
    let q = step_quorum(&mut b, d);
    assert_eq!((q.ok, q.normalised), (true, Some(1)));
    assert!(close(b[1], 1.1, 1e-12));
    // β1 disagrees, negative side: mean(β2, β3) − δ
    let mut b = [-7.0, 0.0, 0.4];
    let q = step_quorum(&mut b, d);
    assert_eq!(q.normalised, Some(0));
    assert!(close(b[0], 0.2 - 1.0, 1e-12));
    // no majority
    let mut b = [0.0, 3.0, 6.0];
    let q = step_quorum(&mut b, d);
    assert!(!q.ok && q.normalised.is_none());
    assert_eq!(b, [0.0, 3.0, 6.0]);
}

#[test]
fn jump_threshold_5_6() {
    let d = 1.0;
    let mut b = [0.0, 0.1, 0.2, 3.0, 0.4, -5.0, -5.5];
    let mut mask = 0;
    let c = step_jumps(&mut b, d, &mut mask);
    // 3.0 → 0.2 + 1 = 1.2; 0.4 ok (|0.4 − 1.2| = 0.8); −5 → 0.4 − 1 = −0.6; −5.5 → −1.6
    assert_eq!(c, 3);
    assert_eq!(mask, (1 << 3) | (1 << 5) | (1 << 6));
    let want = [0.0, 0.1, 0.2, 1.2, 0.4, -0.6, -1.6];
    for (x, w) in b.iter().zip(want) {
        assert!(close(*x, w, 1e-12), "{b:?}");
    }
    // the printed (6) |β_{i+1}| = |β_i| + δ would give −(0.4 + 1) = −1.4 at i = 5: a jump
    // of 1.8 > δ, which (5) would refuse again; the clip does not.
}

#[test]
fn half_sessions_7_8_paper_regular_session() {
    // n = 14, Δt = 60 s: t̄₂ − t̄₁ = 7 min = T/2 with T = nΔt = 14 min, so (8) = 2(β̄₂ − β̄₁)/T
    let b: Vec<f64> = (0..14).map(|i| if i < 7 { 1.0 } else { 3.0 }).collect();
    let t: Vec<f64> = (0..14).map(|i| i as f64 * 60.0).collect();
    let h = step_half_sessions(&t, &b);
    assert_eq!((h.n1, h.n2), (7, 7));
    assert!(close(h.t2_cp - h.t1_cp, 420.0, 1e-12));
    assert!(close(
        h.drift_rad_s,
        2.0 * (3.0 - 1.0) / (14.0 * 60.0),
        1e-12
    ));
    // odd n = 5: halves of 2 and 3, centroids 30 s and 180 s
    let h = step_half_sessions(&t[..5], &[0.0, 1.0, 2.0, 3.0, 4.0]);
    assert_eq!((h.n1, h.n2), (2, 3));
    assert!(close(h.drift_rad_s, (3.0 - 0.5) / 150.0, 1e-12));
}

#[test]
fn pair_drifts_variance_3sigma_9_14() {
    // hand-computed: 5 pair drifts 1,1,1,1,11 (units of 1/Δt), centre 1 →
    // D = 100/5 = 20, σ = 4.472, 3σ = 13.4: nothing normalised (masking of a lone pair);
    // with centre 0 and values 1,1,1,1,1,1,1,1,1,30 (10 pairs): D = (9 + 900)/10 = 90.9,
    // σ = 9.534, 3σ = 28.6 → 30 normalised to 28.6
    let mut v = [1.0, 1.0, 1.0, 1.0, 11.0];
    let s = variance_about(&v, 1.0).sqrt();
    assert!(close(s, 20f64.sqrt(), 1e-12));
    let mut m = 0;
    assert_eq!(normalise_3sigma(&mut v, 1.0, s, &mut m, 1), 0);
    let mut v = [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 30.0];
    let var = variance_about(&v, 0.0);
    assert!(close(var, 90.9, 1e-12));
    let s = var.sqrt();
    let mut m = 0;
    assert_eq!(normalise_3sigma(&mut v, 0.0, s, &mut m, 1), 1);
    assert_eq!(m, 1 << 10);
    assert!(close(v[9], 3.0 * 90.9f64.sqrt(), 1e-12));
    // (14) after normalisation
    assert!(close(mean(&v), (9.0 + 3.0 * 90.9f64.sqrt()) / 10.0, 1e-12));
    // (9) with timestamps
    let mut out = [0.0; 2];
    step_pair_drifts(&[0.0, 60.0, 120.0], &[0.0, 6.0, 18.0], &mut out);
    assert_eq!(out, [0.1, 0.2]);
}

#[test]
fn clean_linear_session_is_exact() {
    // β = β0 + v t exactly: every step is exact, nothing is normalised
    let (b0, v) = (1e-3, 5e-7);
    let m: Vec<(f64, f64)> = (0..14)
        .map(|i| (i as f64 * 60.0, b0 + v * i as f64 * 60.0))
        .collect();
    let r = process_session(&p14(), &m).unwrap();
    assert!(r.quorum_ok && r.rejected.is_empty());
    assert!(close(r.steps.half.drift_rad_s, v, 1e-9));
    assert!(close(r.drift_rad_s, v, 1e-9));
    for (i, b) in r.steps.beta_star.iter().enumerate() {
        assert!(close(*b, b0, 1e-12), "β*_{i}");
    }
    for (i, b) in r.beta_rad.iter().enumerate() {
        assert!(close(*b, m[i].1, 1e-12));
    }
    assert!(r.sigma.beta_rad < 1e-15);
}

/// A hand-computed 6-measurement session (Δt = 60 s, δ = 1/6370 ≈ 1.57e-4 rad) with one
/// β* outlier below δ but beyond 3σ_β.
#[test]
fn hand_computed_session_all_steps() {
    let u = 1e-5;
    // β: 0, 0, 0, 12, 0, 0 (×1e-5 rad); the jump 12e-5 < δ = 15.7e-5 passes (5)
    let m = session(&[0.0, 0.0, 0.0, 12.0 * u, 0.0, 0.0], 60.0);
    let r = process_session(&p14(), &m).unwrap();
    let s = &r.steps;
    assert!(s.quorum.ok && s.quorum.normalised.is_none() && s.jumps_normalised.is_empty());
    // (7): halves {0,0,0} and {12,0,0}: β̄₁ = 0, β̄₂ = 4u; t̄₁ = 60, t̄₂ = 240 → v½ = 4u/180
    assert!(close(s.half.beta2_cp, 4.0 * u, 1e-12));
    let vh = 4.0 * u / 180.0;
    assert!(close(s.half.drift_rad_s, vh, 1e-12));
    // (9): 0, 0, +12u/60, −12u/60, 0
    let a = 12.0 * u / 60.0;
    assert_eq!(s.pair_drifts.len(), 5);
    assert!(close(s.pair_drifts[2], a, 1e-12) && close(s.pair_drifts[3], -a, 1e-12));
    // (10): [3 vh² + (a − vh)² + (a + vh)²]/5
    let var = (3.0 * vh * vh + (a - vh).powi(2) + (a + vh).powi(2)) / 5.0;
    assert!(close(s.var_drift, var, 1e-12));
    // (12): max |v − vh| = a + vh = 2.22e-6 < 3σ = 3·1.41e-6: nothing normalised
    assert!(s.pairs_normalised.is_empty());
    // (14): mean of pair drifts telescopes to (β6 − β1)/(t6 − t1) = 0
    assert!(r.drift_rad_s.abs() < 1e-20);
    // (15)–(17): β* = β; mean 2u; D = (5·4u² + 100u²)/6 = 20u²; σ = 4.472u
    assert!(close(s.beta_cp, 2.0 * u, 1e-12));
    assert!(close(s.var_beta, 20.0 * u * u, 1e-12));
    // (18): |12u − 2u| = 10u ≤ 3σ = 13.4u → kept (the single-pass 3σ masks itself)
    assert!(s.beta_star_normalised_idx.is_empty());
    // with a 14-sample session the same outlier is caught: population σ ≤ (n−1)/√n·|dev|
    let mut b = vec![0.0; 14];
    b[6] = 12.0 * u;
    let r = process_session(&p14(), &session(&b, 60.0)).unwrap();
    // β̄* = 12u/14; σ² = (13·(12u/14)² + (12u − 12u/14)²)/14; |dev|/σ = 13/√13 = 3.606 > 3
    let mu = 12.0 * u / 14.0;
    let sig = ((13.0 * mu * mu + (12.0 * u - mu).powi(2)) / 14.0).sqrt();
    assert!(close(r.steps.sigma_beta, sig, 1e-12));
    assert_eq!(r.rejected, vec![6]);
    assert!(close(
        r.steps.beta_star_normalised[6],
        mu + 3.0 * sig,
        1e-12
    ));
    // (20): β̃_i = mean of normalised β* (+ v(t − t1), v = 0 here)
    let bcp = (13.0 * 0.0 + mu + 3.0 * sig) / 14.0;
    assert!(close(r.steps.beta_cp_normalised, bcp, 1e-12));
    assert!(r.beta_rad.iter().all(|&x| close(x, bcp, 1e-12)));
    // the literal (20) hands back the individual normalised β*
    assert!(close(r.steps.beta_literal_20[6], mu + 3.0 * sig, 1e-12));
    assert_eq!(r.steps.beta_literal_20[0], 0.0);
}

#[test]
fn reduction_15_restores_dt() {
    let t = [0.0, 60.0, 120.0];
    let mut out = [0.0; 3];
    step_reduce(&t, &[1.0, 1.6, 2.2], 0.01, &mut out);
    // β_i − v·(t_i − t_1) = β_i − 0.01·60·(i − 1): all 1.0 (the print's v·(i − 1) would
    // subtract 0.01 and 0.02)
    for x in out {
        assert!(close(x, 1.0, 1e-12));
    }
}

fn noisy(seed: u64, n: usize, sigma: f64, v: f64) -> Vec<(f64, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let e = Normal::new(0.0, sigma).unwrap();
    (0..n)
        .map(|i| {
            (
                i as f64 * 60.0,
                3e-4 + v * i as f64 * 60.0 + e.sample(&mut rng),
            )
        })
        .collect()
}

#[test]
fn gross_outlier_is_normalised_and_drift_moves_less_than_3sigma() {
    let p = p14();
    for seed in 0..50u64 {
        let clean = noisy(seed, 14, 2e-5, 4e-7);
        let rc = process_session(&p, &clean).unwrap();
        for k in [0usize, 1, 2, 4, 7, 10, 13] {
            for sign in [1.0, -1.0] {
                let mut m = clean.clone();
                m[k].1 += sign * 5e-3; // ≈ 32 δ: a gross astro-sight failure
                let r = process_session(&p, &m).unwrap();
                assert!(
                    r.rejected.contains(&k),
                    "seed {seed} k {k}: {:?}",
                    r.rejected
                );
                let dv = (r.drift_rad_s - rc.drift_rad_s).abs();
                assert!(
                    dv <= 3.0 * rc.sigma.drift_rad_s,
                    "seed {seed} k {k}: Δv {dv:e} vs 3σ {:e}",
                    3.0 * rc.sigma.drift_rad_s
                );
            }
        }
    }
}

#[test]
fn processor_matches_process_session_and_predicts() {
    let p = p14();
    let mut proc_ = SessionProcessor::new(p).unwrap();
    let mut m = noisy(7, 14, 2e-5, 4e-7);
    m[5].1 += 3e-3;
    let mut got = None;
    for (i, &(t, b)) in m.iter().enumerate() {
        let r = proc_.push(t, b).unwrap();
        assert_eq!(r.is_some(), i == 13);
        got = got.or(r);
    }
    let f = got.unwrap();
    let h = process_session(&p, &m).unwrap();
    assert_eq!(f.drift_rad_s, h.drift_rad_s);
    assert_eq!(f.beta(), &h.beta_rad[..]);
    assert_eq!(f.rejected().collect::<Vec<_>>(), h.rejected);
    assert_eq!(f.quorum_ok, h.quorum_ok);
    let pr = proc_.predictor().unwrap();
    assert_eq!(*pr, Predictor::from_result(&h));
    let t = 780.0 + 600.0;
    assert!(close(
        pr.predict(t),
        h.beta_rad[13] + h.drift_rad_s * 600.0,
        1e-12
    ));
    assert_eq!(proc_.len(), 0);
    // bad pushes refused, buffer unchanged
    proc_.push(1000.0, 0.0).unwrap();
    assert!(matches!(
        proc_.push(1000.0, 0.0),
        Err(InsError::TimeNotIncreasing { .. })
    ));
    assert!(matches!(
        proc_.push(1060.0, f64::NAN),
        Err(InsError::NonFiniteMeasurement {
            field: "beta_rad",
            ..
        })
    ));
    assert_eq!(proc_.len(), 1);
}

#[test]
fn kalman_converges_on_clean_line() {
    let cfg = KalmanConfig {
        meas_sigma_rad: 1e-6,
        drift_rw_rad_s_per_sqrt_s: 0.0,
        p0_beta_rad: 1e-2,
        p0_drift_rad_s: 1e-5,
        gate_sigma: None,
    };
    let mut kf = KalmanBetaDrift::new(cfg);
    for i in 0..14 {
        let t = i as f64 * 60.0;
        kf.update(t, 1e-3 + 5e-7 * t).unwrap();
    }
    let (b, v) = kf.estimate();
    assert!(close(b, 1e-3 + 5e-7 * 780.0, 1e-6), "{b}");
    assert!(close(v, 5e-7, 1e-5), "{v}");
    assert!(matches!(
        kf.update(0.0, 0.0),
        Err(InsError::TimeNotIncreasing { .. })
    ));
    // gated filter ignores a gross outlier
    let mut kg = KalmanBetaDrift::new(KalmanConfig {
        gate_sigma: Some(5.0),
        ..cfg
    });
    for i in 0..14 {
        let t = i as f64 * 60.0;
        let z = 1e-3 + 5e-7 * t + if i == 9 { 1e-3 } else { 0.0 };
        kg.update(t, z).unwrap();
    }
    assert_eq!(kg.gated_out(), 1);
}

#[test]
fn comparison_table_is_produced() {
    let p = p14();
    for prob in [0.0, 0.1] {
        let c = compare(&p, 2000, prob, 42).unwrap();
        let r = c.rms;
        for x in [
            r.session.beta,
            r.session.drift,
            r.kalman.beta,
            r.kalman.drift,
        ] {
            assert!(x.is_finite() && x > 0.0);
        }
        eprintln!(
            "p = {prob}: session β {:.3e} rad, v {:.3e} rad/s; kalman β {:.3e} rad, v {:.3e} rad/s; \
             literal-(20) β {:.3e}; outliers {}, quorum failures {}",
            r.session.beta, r.session.drift, r.kalman.beta, r.kalman.drift,
            c.session_literal_beta, c.outliers_injected, c.quorum_failures
        );
        if prob == 0.0 {
            // without outliers the Kalman filter (≈ least squares) must win
            assert!(r.kalman.drift < r.session.drift && r.kalman.beta < r.session.beta);
        } else {
            // gross failures wreck the ungated filter; the session method clips them
            assert!(r.session.drift < r.kalman.drift && r.session.beta < r.kalman.beta);
        }
    }
    // deterministic
    assert_eq!(
        compare(&p, 50, 0.1, 9).unwrap(),
        compare(&p, 50, 0.1, 9).unwrap()
    );
    assert!(matches!(
        compare(&p, 0, 0.1, 1),
        Err(InsError::BadComparison { .. })
    ));
    assert!(matches!(
        compare(&p, 10, 1.5, 1),
        Err(InsError::BadComparison { .. })
    ));
}

#[test]
fn csv_errors_name_the_problem() {
    let e = read_csv("t_s,beta_rad\n0,1\n60,2\n", "a.csv").unwrap_err();
    assert_eq!(
        e,
        InsError::CsvTooFewRows {
            origin: "a.csv".into(),
            rows: 2
        }
    );
    assert!(e.to_string().contains("a.csv") && e.to_string().contains("at least 3"));
    let e = read_csv("t_s,beta_rad\n0,1\n60,NaN\n120,2\n", "a.csv").unwrap_err();
    assert!(
        matches!(
            &e,
            InsError::NonFiniteCsv {
                line: 3,
                column: "beta_rad",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().starts_with("a.csv:3:"));
    let e = read_csv("t_s,beta_rad\n0,1\ninf,1\n120,2\n", "a.csv").unwrap_err();
    assert!(matches!(
        e,
        InsError::NonFiniteCsv {
            line: 3,
            column: "t_s",
            ..
        }
    ));
    let e = read_csv("time,beta\n0,1\n", "a.csv").unwrap_err();
    assert!(matches!(e, InsError::BadHeader { line: 1, .. }));
    let e = read_csv("t_s,beta_rad\n0,1\n60,x\n", "a.csv").unwrap_err();
    assert!(matches!(
        e,
        InsError::BadNumber {
            line: 3,
            column: "beta_rad",
            ..
        }
    ));
    let e = read_csv("t_s,beta_rad\n0,1\n60,1,2\n", "a.csv").unwrap_err();
    assert!(matches!(
        e,
        InsError::BadFieldCount {
            line: 3,
            found: 3,
            ..
        }
    ));
    let e = read_csv("t_s,beta_rad\n0,1\n0,1\n60,1\n", "a.csv").unwrap_err();
    assert!(matches!(e, InsError::CsvTimeNotIncreasing { line: 3, .. }));
    assert!(matches!(
        read_csv("\n# only\n", "a.csv"),
        Err(InsError::EmptyCsv { .. })
    ));
    // process_session's own checks
    assert_eq!(
        process_session(&p14(), &[(0.0, 0.0), (1.0, 0.0)]),
        Err(InsError::TooFewMeasurements { got: 2 })
    );
    assert!(matches!(
        process_session(&p14(), &[(0.0, 0.0), (1.0, f64::INFINITY), (2.0, 0.0)]),
        Err(InsError::NonFiniteMeasurement {
            index: 1,
            field: "beta_rad"
        })
    ));
}

#[test]
fn passes_option_iterates() {
    // n = 14, β = 0 except β_4 = 100u (below δ, so (5) lets it through): one pass of (19)
    // clips it to β̄* + 3σ_β = 7.14u + 77.3u; each further pass clips it again (σ_β shrinks).
    let u = 1e-6;
    let mut b = vec![0.0; 14];
    b[3] = 100.0 * u;
    let m = session(&b, 60.0);
    let r1 = process_session(&p14(), &m).unwrap();
    let r3 = process_session(&SessionParams { passes: 3, ..p14() }, &m).unwrap();
    assert_eq!(r1.rejected, vec![3]);
    assert_eq!(r3.rejected, vec![3]);
    let s1 = r1.steps.beta_star_normalised[3];
    let s3 = r3.steps.beta_star_normalised[3];
    let mu: f64 = 100.0 / 14.0;
    let sig = ((13.0 * mu * mu + (100.0 - mu) * (100.0 - mu)) / 14.0).sqrt(); // 25.75
    assert!(close(s1, (mu + 3.0 * sig) * u, 1e-9), "{s1:e}");
    assert!(s3 < s1);
    assert!(r3.steps.beta_cp_normalised.abs() < r1.steps.beta_cp_normalised.abs());
    // a 6-measurement session can never flag one sample: population z ≤ (n − 1)/√n = 2.04
    let m6 = session(&[0.0, 0.0, 0.0, 12.0 * u, 0.0, 0.0], 60.0);
    assert!(process_session(
        &SessionParams {
            passes: 10,
            ..p14()
        },
        &m6
    )
    .unwrap()
    .rejected
    .is_empty());
}
