//! `skybus analyze datalink`: the datalink paper's prediction errors for any motion, its
//! Tables 1–2 by default, and the error-vs-update-period plot.

use crate::algo::datalink::{
    constant_velocity_error, maneuver_aware_error, paper_cases, PAPER_MOTIONS,
};
use plotters::prelude::*;
use serde_json::{json, Value};
use std::path::Path;

/// One case as the CLI contract prints it.
pub fn case_json(speed: f64, accel: f64, turn_rate: f64, period: f64) -> Value {
    json!({
        "speed": speed,
        "accel": accel,
        "turn_rate": turn_rate,
        "period": period,
        "constant_velocity_error_m": constant_velocity_error(speed, accel, turn_rate, period),
        "maneuver_aware_error_m": maneuver_aware_error(speed, accel, turn_rate, period),
    })
}

/// Both of the paper's tables: `{"cases": [...]}` (Table 1, 36 s, then Table 2, 0.6 s).
pub fn tables_json() -> Value {
    let cases: Vec<Value> = paper_cases()
        .iter()
        .map(|c| case_json(c.speed, c.accel, c.turn_rate, c.period))
        .collect();
    json!({ "cases": cases })
}

/// Prediction error against update period (log–log) for the paper's three motions.
pub fn plot_error_vs_period(path: &Path) -> Result<(), String> {
    let periods: Vec<f64> = (0..=60)
        .map(|i| 10f64.powf(-1.0 + i as f64 * 3.0 / 60.0))
        .collect(); // 0.1 … 100 s
    let root = SVGBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "constant-course-and-speed prediction error ΔR (eq. 7) vs datalink update period",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(64)
        .build_cartesian_2d((0.1f64..100.0).log_scale(), (1e-4f64..1e4).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("update period, s (MLS 0.6 s, RSBN 36 s)")
        .y_desc("ΔR, m")
        .draw()
        .map_err(|e| e.to_string())?;
    for (i, &(w, a, om)) in PAPER_MOTIONS.iter().enumerate() {
        let c = [BLUE, GREEN, RED][i];
        chart
            .draw_series(LineSeries::new(
                periods
                    .iter()
                    .map(|&p| (p, constant_velocity_error(w, a, om, p).max(1e-4))),
                c.stroke_width(2),
            ))
            .map_err(|e| e.to_string())?
            .label(format!("W = {w} m/s, a = {a} m/s², ω = {om} rad/s"))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    for p in [0.6, 36.0] {
        chart
            .draw_series(LineSeries::new([(p, 1e-4), (p, 1e4)], BLACK.mix(0.4)))
            .map_err(|e| e.to_string())?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tables_have_the_contract_keys_and_the_paper_numbers() {
        let v = tables_json();
        let cases = v["cases"].as_array().unwrap();
        assert_eq!(cases.len(), 6);
        let printed = [28.1113, 113.6681, 355.5370, 0.0078, 0.0316, 0.0963];
        for (c, p) in cases.iter().zip(printed) {
            for k in [
                "speed",
                "accel",
                "turn_rate",
                "period",
                "constant_velocity_error_m",
                "maneuver_aware_error_m",
            ] {
                assert!(c[k].is_number(), "{k}");
            }
            let e = c["constant_velocity_error_m"].as_f64().unwrap();
            assert!((e - p).abs() < 5e-5, "{e} vs {p}");
        }
    }
}
