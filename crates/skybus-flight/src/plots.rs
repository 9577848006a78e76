//! The flight bundle's plots: the bank-capture transient and the deck-prediction error, as SVG.

use plotters::prelude::*;
use std::path::Path;

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

/// One sample of the flown trajectory: (t s, bank °, sideslip °, aileron °, rudder °, bank command °).
pub type TrajectoryPoint = (f64, f64, f64, f64, f64, f64);

/// Bank (with its command), sideslip and surfaces against time, three panels.
pub fn bank_capture(path: &Path, title: &str, pts: &[TrajectoryPoint]) -> PlotResult {
    if pts.is_empty() {
        return Ok(());
    }
    let root = SVGBackend::new(path, (1000, 800)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 22)).map_err(err)?;
    let panels = root.split_evenly((3, 1));
    let t_end = pts.last().map(|p| p.0).unwrap_or(1.0).max(1e-3);
    let range = |f: &dyn Fn(&TrajectoryPoint) -> f64| {
        let (lo, hi) = pts
            .iter()
            .map(f)
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
                (a.min(v), b.max(v))
            });
        let pad = ((hi - lo) * 0.1).max(0.05);
        (lo - pad)..(hi + pad)
    };
    let series: [(&str, Vec<(&str, RGBColor, fn(&TrajectoryPoint) -> f64)>); 3] = [
        (
            "bank, deg",
            vec![("bank", BLUE, |p| p.1), ("command", BLACK, |p| p.5)],
        ),
        ("sideslip, deg", vec![("sideslip", RED, |p| p.2)]),
        (
            "surfaces, deg",
            vec![("aileron", GREEN, |p| p.3), ("rudder", MAGENTA, |p| p.4)],
        ),
    ];
    for (area, (ylabel, lines)) in panels.iter().zip(series.iter()) {
        let lo_hi = lines
            .iter()
            .map(|(_, _, f)| range(f))
            .fold(f64::INFINITY..f64::NEG_INFINITY, |a, r| {
                a.start.min(r.start)..a.end.max(r.end)
            });
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(28)
            .y_label_area_size(56)
            .build_cartesian_2d(0.0..t_end, lo_hi)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc("t, s")
            .y_desc(*ylabel)
            .draw()
            .map_err(err)?;
        for (name, color, f) in lines {
            let c = *color;
            chart
                .draw_series(LineSeries::new(
                    pts.iter().map(|p| (p.0, f(p))),
                    c.stroke_width(2),
                ))
                .map_err(err)?
                .label(*name)
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(err)?;
    }
    root.present().map_err(err)
}

/// Horizontal prediction error of both deck predictors against time (log scale).
pub fn prediction_error(path: &Path, pts: &[(f64, f64, f64)]) -> PlotResult {
    if pts.is_empty() {
        return Ok(());
    }
    let t_end = pts.last().map(|p| p.0).unwrap_or(1.0).max(pts[0].0 + 1e-3);
    let hi = pts.iter().map(|p| p.1.max(p.2)).fold(1e-3, f64::max) * 2.0;
    let root = SVGBackend::new(path, (1000, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "deck position prediction error vs simulator truth",
            ("sans-serif", 22),
        )
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d(pts[0].0..t_end, (1e-4f64..hi).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t, s")
        .y_desc("horizontal error, m")
        .draw()
        .map_err(err)?;
    for (name, color, f) in [
        ("constant course & speed (paper eq. 1–2)", RED, 1usize),
        ("maneuver-aware (skybus)", BLUE, 2),
    ] {
        chart
            .draw_series(LineSeries::new(
                pts.iter()
                    .map(move |p| (p.0, if f == 1 { p.1 } else { p.2 }.max(1e-4))),
                color.stroke_width(2),
            ))
            .map_err(err)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
    root.present().map_err(err)
}
