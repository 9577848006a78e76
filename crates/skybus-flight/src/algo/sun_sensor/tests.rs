//! Tests of the sun sensor.
use super::*;

const SIG: f64 = PAPER_SIGMA_REL;

/// Printed value `p` with two significant digits matches `x`.
fn printed(x: f64, p: f64) -> bool {
    let e = 10f64.powf(p.abs().log10().floor());
    (x - p).abs() <= 0.5 * 0.1 * e * 1.0001 + 1e-30
}

fn mask_1b(d: &[usize]) -> u64 {
    d.iter().fold(0, |m, &i| m | 1 << (i - 1))
}

fn sun() -> [f64; 3] {
    unit(PAPER_SUN).unwrap()
}

#[test]
fn paper_layout_geometry() {
    let l = DetectorLayout::paper_default();
    assert_eq!(l.len(), 13);
    let g = l.gram(l.all());
    let want = Matrix3::from_diagonal(&Vector3::new(3.0, 7.0, 3.0));
    assert!((g - want).abs().max() < 1e-12, "{g}");
    // all 13 lit at the paper's e_c (incidence ≤ 30° condition holds: √(0.04+0.04) ≤ 0.5)
    assert_eq!(l.illuminated(sun(), default_threshold(SIG)), l.all());
}

#[test]
fn config_file_is_paper_layout() {
    let text = include_str!("../../../../../config/sun-sensor-13.toml");
    let l = DetectorLayout::from_toml_str(text, "config/sun-sensor-13.toml").unwrap();
    let p = DetectorLayout::paper_default();
    for (a, b) in l.normals().iter().zip(p.normals()) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-15);
        }
    }
    assert_eq!(l.len(), 13);
    // round trip of the writer
    let again = DetectorLayout::from_toml_str(&p.to_toml_string(Some("x")), "rt").unwrap();
    assert_eq!(again, p);
}

#[test]
fn r_c_without_failures_matches_paper() {
    let l = DetectorLayout::paper_default();
    let r = covariance(&l, l.all(), SIG).unwrap();
    // printed diag 3.3e-7, 1.4e-7, 3.3e-7; off-diagonals 1e-15 (round-off in the paper)
    assert!(printed(r[0][0], 3.3e-7) && printed(r[1][1], 1.4e-7) && printed(r[2][2], 3.3e-7));
    for i in 0..3 {
        for j in 0..3 {
            if i != j {
                assert!(r[i][j].abs() < 1e-14);
            }
        }
    }
    // the same through the estimator on noise-free signals
    let mut y = vec![0.0; 13];
    ideal_signals_into(&l, sun(), &mut y);
    let e = estimate(&l, &y, default_threshold(SIG), &[], SIG).unwrap();
    assert_eq!(e.used.len(), 13);
    assert_eq!(e.covariance, r);
    for k in 0..3 {
        assert!((e.direction[k] - sun()[k]).abs() < 1e-12);
    }
}

fn check_printed(r: &[[f64; 3]; 3], p: &[[f64; 3]; 3], skip: &[(usize, usize)]) {
    for i in 0..3 {
        for j in 0..3 {
            if skip.contains(&(i, j)) {
                continue;
            }
            assert!(
                printed(r[i][j], p[i][j]),
                "({i},{j}): {:e} vs printed {:e}",
                r[i][j],
                p[i][j]
            );
        }
    }
}

#[test]
fn two_failures_reproduce_paper() {
    // Detectors 4 and 11 (1-based): the only pair out of 78 that reproduces all nine printed
    // entries (brute-force search in docs/sun-sensor.md).
    let l = DetectorLayout::paper_default();
    let p = [
        [4.3e-7, -4.2e-8, 3.3e-8],
        [-4.2e-8, 1.7e-7, 6.9e-9],
        [3.3e-8, 6.9e-9, 3.8e-7],
    ];
    let r = covariance(&l, l.all() & !mask_1b(&[4, 11]), SIG).unwrap();
    check_printed(&r, &p, &[]);
    // and it is the unique pair
    let mut hits = vec![];
    for a in 1..=13 {
        for b in a + 1..=13 {
            let r = covariance(&l, l.all() & !mask_1b(&[a, b]), SIG).unwrap();
            if (0..3).all(|i| (0..3).all(|j| printed(r[i][j], p[i][j]))) {
                hits.push((a, b));
            }
        }
    }
    assert_eq!(hits, vec![(4, 11)]);
    // through the estimator: the two failed detectors are dark and excluded by threshold
    let mut y = vec![0.0; 13];
    ideal_signals_into(&l, sun(), &mut y);
    y[3] = 0.0;
    y[10] = 0.0;
    let e = estimate(&l, &y, default_threshold(SIG), &[], SIG).unwrap();
    assert_eq!(e.dark, vec![3, 10]);
    assert_eq!(e.covariance, r);
}

#[test]
fn eight_failures_reproduce_paper() {
    // Failed 2,3,4,5,6,11,12,13 (survivors 1, 7, 8, 9, 10): best of all 1287 sets, 8 of the
    // 9 printed entries; the printed R_yy = 4.6e-7 is 4.42e-7 here (misprint, see docs).
    let l = DetectorLayout::paper_default();
    let p = [
        [8.7e-7, -9.6e-8, 1.1e-7],
        [-9.6e-8, 4.6e-7, -1.7e-7],
        [1.1e-7, -1.7e-7, 8.4e-7],
    ];
    let failed = mask_1b(&[2, 3, 4, 5, 6, 11, 12, 13]);
    let r = covariance(&l, l.all() & !failed, SIG).unwrap();
    check_printed(&r, &p, &[(1, 1)]);
    assert!((r[1][1] - 4.424e-7).abs() < 1e-10);
    // no other 8-failure set gets more than 5 of the 9 entries
    let mut best_other = 0;
    for f in 0u64..(1 << 13) {
        if f.count_ones() != 8 || f == failed {
            continue;
        }
        if let Ok(r) = covariance(&l, l.all() & !f, SIG) {
            let k = (0..3)
                .flat_map(|i| (0..3).map(move |j| (i, j)))
                .filter(|&(i, j)| printed(r[i][j], p[i][j]))
                .count();
            best_other = best_other.max(k);
        }
    }
    assert!(best_other <= 5, "{best_other}");
    // paper's claim: component rms grows 1.6…1.8×
    let r0 = covariance(&l, l.all(), SIG).unwrap();
    for k in 0..3 {
        let g = (r[k][k] / r0[k][k]).sqrt();
        assert!((1.55..1.85).contains(&g), "{g}");
    }
}

#[test]
fn bias_without_exclusion_is_minus_q_ec() {
    let l = DetectorLayout::paper_default();
    for q in [0.0, 0.01, 0.1, 0.3] {
        let (b, _) = failure_model(&l, PAPER_SUN, q, SIG).unwrap();
        for k in 0..3 {
            assert!((b[k] + q * sun()[k]).abs() < 1e-12);
        }
    }
    // eq. (5) with all lit equals the general (a_i a_iᵀ) form: check against its literal form
    let q = 0.05;
    let (_, r) = failure_model(&l, PAPER_SUN, q, SIG).unwrap();
    let inv = l.gram(l.all()).try_inverse().unwrap();
    let ec = v3(sun());
    let ecm = ec * ec.transpose();
    let mut s = Matrix3::zeros();
    for n in l.normals() {
        let ei = v3(*n) * v3(*n).transpose();
        s += ei * ecm * ei;
    }
    let lit = inv * s * inv * (q * (1.0 - q)) + inv * (SIG * SIG) * (1.0 - q);
    assert!((Matrix3::from_fn(|i, j| r[i][j]) - lit).abs().max() < 1e-15);
}

#[test]
fn monte_carlo_agrees_with_eq_4_to_6() {
    let l = DetectorLayout::paper_default();
    let trials = 40_000;
    for (q, seed) in [(0.05, 1u64), (0.2, 2)] {
        let mc = monte_carlo(&l, PAPER_SUN, SIG, q, trials, seed).unwrap();
        let (b, r) = failure_model(&l, PAPER_SUN, q, SIG).unwrap();
        let (_, rms) = failure_model_rms(&l, PAPER_SUN, q, SIG).unwrap();
        for k in 0..3 {
            let se = (r[k][k] / trials as f64).sqrt();
            assert!(
                (mc.mean_bias[k] - b[k]).abs() < 4.0 * se,
                "q={q} k={k}: {} vs {}",
                mc.mean_bias[k],
                b[k]
            );
            assert!(
                (mc.not_excluded_covariance[k][k] / r[k][k] - 1.0).abs() < 0.05,
                "q={q} R[{k}{k}]"
            );
        }
        assert!(
            (mc.not_excluded_rms_rad / rms - 1.0).abs() < 0.02,
            "{} vs {rms}",
            mc.not_excluded_rms_rad
        );
        let (ex, p_bad) = excluded_model_rms(&l, PAPER_SUN, q, SIG, default_threshold(SIG))
            .unwrap()
            .unwrap();
        assert!(
            (mc.excluded_rms_rad / ex - 1.0).abs() < 0.02,
            "{} vs {ex}",
            mc.excluded_rms_rad
        );
        assert!(p_bad < 1e-4);
        // exclusion brings the error back to the no-failure level (paper's conclusion)
        assert!(mc.excluded_rms_rad < 1.2 * 1e-3 * (1.0 / 3.0 + 1.0 / 7.0 + 1.0 / 3.0f64).sqrt());
        assert!(mc.not_excluded_rms_rad > 50.0 * mc.excluded_rms_rad);
    }
    // deterministic with the seed
    let a = monte_carlo(&l, PAPER_SUN, SIG, 0.1, 500, 7).unwrap();
    let b = monte_carlo(&l, PAPER_SUN, SIG, 0.1, 500, 7).unwrap();
    assert_eq!(a, b);
}

#[test]
fn fdi_isolates_stuck_detector() {
    let l = DetectorLayout::paper_default();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let mut y = vec![0.0; 13];
    let thr = default_threshold(SIG);
    for trial in 0..50 {
        simulate_signals_into(&l, sun(), SIG, 0, &mut rng, &mut y);
        let bad = trial % 13;
        y[bad] = 1.0; // stuck at full scale (≥ 41 σ from every detector's true 0.23…0.96)
        let plain = estimate(&l, &y, thr, &[], SIG).unwrap();
        let e = estimate_fdi(&l, &y, thr, &[], SIG, &FdiConfig::default()).unwrap();
        assert_eq!(e.isolated, vec![bad], "trial {trial}");
        assert_eq!(e.excluded, vec![bad]);
        assert!(e.consistent);
        let err = angle(&e.raw, &sun());
        assert!(err < 5.0 * 1e-3, "{err}");
        // eq. (7) error: the stuck detector costs ≥ 40 σ/‖·‖ before isolation
        let d7 = |r: &[f64; 3]| (v3(*r) - v3(sun())).norm();
        assert!(
            d7(&plain.raw) > 3.0 * d7(&e.raw),
            "{} vs {}",
            d7(&plain.raw),
            d7(&e.raw)
        );
    }
}

#[test]
fn fdi_isolates_biased_detector_and_shaded_stuck() {
    let l = DetectorLayout::paper_default();
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    let mut y = vec![0.0; 13];
    let thr = default_threshold(SIG);
    for trial in 0..50 {
        simulate_signals_into(&l, sun(), SIG, 0, &mut rng, &mut y);
        let bad = (trial * 5) % 13;
        y[bad] += 0.02; // 20 σ bias
        let e = estimate_fdi(&l, &y, thr, &[], SIG, &FdiConfig::default()).unwrap();
        assert_eq!(e.isolated, vec![bad], "trial {trial}");
    }
    // sun at 70° from the axis: some lower-ring detectors in shadow; one of them stuck lit
    let s = unit([0.94, 0.342, 0.0]).unwrap();
    let lit = l.illuminated(s, thr);
    let shaded = (0..13).find(|i| lit >> i & 1 == 0).unwrap();
    simulate_signals_into(&l, s, SIG, 0, &mut rng, &mut y);
    y[shaded] = 0.5;
    let e = estimate_fdi(&l, &y, thr, &[], SIG, &FdiConfig::default()).unwrap();
    assert_eq!(e.isolated, vec![shaded]);
    assert!(angle(&e.raw, &s) < 0.01);
    // combined: a dark failure, a manual exclusion and a stuck one, all reported
    simulate_signals_into(&l, sun(), SIG, 1 << 2, &mut rng, &mut y);
    y[8] = 0.1;
    let e = estimate_fdi(&l, &y, thr, &[0], SIG, &FdiConfig::default()).unwrap();
    assert_eq!(e.dark, vec![2]);
    assert_eq!(e.isolated, vec![8]);
    assert_eq!(e.excluded, vec![0, 2, 8]);
}

#[test]
fn fdi_no_false_alarms_on_clean_signals() {
    let l = DetectorLayout::paper_default();
    let mut rng = ChaCha8Rng::seed_from_u64(13);
    let mut y = vec![0.0; 13];
    for _ in 0..2000 {
        simulate_signals_into(&l, sun(), SIG, 0, &mut rng, &mut y);
        let e = estimate_fdi(
            &l,
            &y,
            default_threshold(SIG),
            &[],
            SIG,
            &FdiConfig::default(),
        )
        .unwrap();
        assert!(e.isolated.is_empty() && e.consistent);
    }
}

#[test]
fn fdi_with_four_detectors_detects_but_cannot_isolate() {
    let l = DetectorLayout::paper_default();
    let mut y = vec![0.0; 13];
    ideal_signals_into(&l, sun(), &mut y);
    y[0] += 0.05;
    let excl: Vec<usize> = (4..13).collect(); // 1,2,3,4 left (0-based 0..4)
    let e = estimate_fdi(&l, &y, 0.0, &excl, SIG, &FdiConfig::default()).unwrap();
    assert!(e.isolated.is_empty());
    assert!(!e.consistent);
    assert_eq!(e.used, vec![0, 1, 2, 3]);
}

#[test]
fn chi2_quantiles() {
    assert!((normal_upper_quantile(0.025) - 1.959964).abs() < 1e-5);
    assert!((chi2_upper_quantile(1, 0.05) - 3.841459).abs() < 1e-4);
    assert!((chi2_upper_quantile(2, 0.05) - 5.991465).abs() < 1e-6);
    assert!((chi2_upper_quantile(10, 0.05) / 18.307038 - 1.0).abs() < 0.005);
    assert!((chi2_upper_quantile(10, 1e-6) / 48.14 - 1.0).abs() < 0.02);
}

#[test]
fn bad_layouts_are_named() {
    let zero = "[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 0.0, 1.0]\n";
    let e = DetectorLayout::from_toml_str(zero, "bad.toml").unwrap_err();
    assert!(matches!(e, SunError::Detector { detector: 3, .. }), "{e}");
    let msg = e.to_string();
    assert!(
        msg.contains("bad.toml") && msg.contains("detector 3") && msg.contains("zero"),
        "{msg}"
    );

    let nan = "[[detector]]\nnormal = [nan, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n[[detector]]\nnormal = [0.0, 0.0, 1.0]\n";
    let msg = DetectorLayout::from_toml_str(nan, "nan.toml")
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("detector 1") && msg.contains("not finite"),
        "{msg}"
    );

    let two = "[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n";
    let msg = DetectorLayout::from_toml_str(two, "two.toml")
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("2 detectors") && msg.contains("at least 3"),
        "{msg}"
    );

    let flat = "[[detector]]\nnormal = [0.0, 1.0, 0.0]\n[[detector]]\nnormal = [1.0, 0.0, 0.0]\n[[detector]]\nnormal = [1.0, 1.0, 0.0]\n";
    let msg = DetectorLayout::from_toml_str(flat, "flat.toml")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("span 3-D"), "{msg}");

    let unknown = "[[detector]]\nnormal = [0.0, 1.0, 0.0]\ngain = 2.0\n";
    let msg = DetectorLayout::from_toml_str(unknown, "u.toml")
        .unwrap_err()
        .to_string();
    assert!(msg.contains("u.toml") && msg.contains("gain"), "{msg}");

    let short = "[[detector]]\nnormal = [0.0, 1.0]\n";
    assert!(matches!(
        DetectorLayout::from_toml_str(short, "s.toml"),
        Err(SunError::Parse { .. })
    ));
    assert!(DetectorLayout::from_toml_str("name = \"x\"\n", "m.toml")
        .unwrap_err()
        .to_string()
        .contains("detector"));
}

#[test]
fn too_few_usable_detectors() {
    let l = DetectorLayout::paper_default();
    let mut y = vec![0.0; 13];
    ideal_signals_into(&l, sun(), &mut y);
    let excl: Vec<usize> = (2..13).collect();
    let e = estimate(&l, &y, 0.0, &excl, SIG).unwrap_err();
    assert_eq!(e, SunError::TooFewDetectors { usable: 2 });
    assert!(e.to_string().contains("only 2 usable detectors"));
    // bad signals
    assert!(matches!(
        estimate(&l, &y[..5], 0.0, &[], SIG),
        Err(SunError::SignalCount { .. })
    ));
    y[4] = f64::NAN;
    assert_eq!(
        estimate(&l, &y, 0.0, &[], SIG).unwrap_err(),
        SunError::NonFiniteSignal { detector: 5 }
    );
}

#[test]
fn fig4_curve_monotone() {
    let l = DetectorLayout::paper_default();
    let qs = [0.0, 0.01, 0.02, 0.05, 0.1, 0.2];
    let c = fig4_curve(&l, PAPER_SUN, SIG, &qs, 0, 0).unwrap();
    for w in c.windows(2) {
        assert!(w[1].model_not_excluded_rms_rad > w[0].model_not_excluded_rms_rad);
    }
    // at q = 0 both curves are the no-failure √tr R_C
    let r0 = 1e-3 * (2.0 / 3.0 + 1.0 / 7.0f64).sqrt();
    assert!((c[0].model_not_excluded_rms_rad - r0).abs() < 1e-12);
    assert!((c[0].model_excluded_rms_rad - r0).abs() < 1e-12);
}
