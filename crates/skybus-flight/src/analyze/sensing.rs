//! `skybus analyze sun-sensor` plotting (Fig. 4 of the sun-sensor paper); the numbers themselves
//! come from `algo::sun_sensor`.

use crate::algo::sun_sensor::{fig4_curve, DetectorLayout};
use plotters::prelude::*;
use std::path::Path;

/// The paper's sun direction e_c = (0.2, 0.959, 0.2).
pub const PAPER_SUN: [f64; 3] = [0.2, 0.959, 0.2];

/// Fig. 4: rms error against failure probability q, failed detectors not excluded (model and
/// Monte Carlo) and excluded.
pub fn plot_fig4(
    path: &Path,
    layout: &DetectorLayout,
    sun: [f64; 3],
    noise: f64,
    trials: usize,
    seed: u64,
) -> Result<(), String> {
    let qs: Vec<f64> = (0..=20).map(|i| 0.005 + i as f64 * 0.02).collect();
    let pts = fig4_curve(layout, sun, noise, &qs, trials, seed).map_err(|e| e.to_string())?;
    let root = SVGBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| e.to_string())?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "sun direction rms error vs detector failure probability (Fig. 4)",
            ("sans-serif", 20),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0f64..0.41, (1e-4f64..2.0).log_scale())
        .map_err(|e| e.to_string())?;
    chart
        .configure_mesh()
        .x_desc("failure probability q")
        .y_desc("rms error, rad")
        .draw()
        .map_err(|e| e.to_string())?;
    type Pick = fn(&crate::algo::sun_sensor::Fig4Point) -> f64;
    let series: [(&str, RGBColor, Pick); 4] = [
        ("not excluded, eq. (5)–(7)", RED, |p| {
            p.model_not_excluded_rms_rad
        }),
        ("not excluded, Monte Carlo", MAGENTA, |p| {
            p.mc_not_excluded_rms_rad
        }),
        ("excluded, exact", BLUE, |p| p.model_excluded_rms_rad),
        ("excluded, Monte Carlo", CYAN, |p| p.mc_excluded_rms_rad),
    ];
    for (name, c, f) in series {
        let data: Vec<(f64, f64)> = pts
            .iter()
            .map(|p| (p.q, f(p)))
            .filter(|(_, v)| v.is_finite() && *v > 0.0)
            .collect();
        if data.is_empty() {
            continue;
        }
        chart
            .draw_series(LineSeries::new(data, c.stroke_width(2)))
            .map_err(|e| e.to_string())?
            .label(name)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(|e| e.to_string())?;
    root.present().map_err(|e| e.to_string())
}
