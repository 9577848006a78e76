//! Plots a person would rather look at than read: the bank-capture transient and the latency
//! percentile curves, as SVG (plotters' SVG backend needs no fonts on the machine).

use crate::metrics::LatencyHistogram;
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

/// Latency percentile curves (HdrHistogram style: x = 1/(1−p) on a log axis, y = µs, log).
pub fn percentiles(path: &Path, title: &str, curves: &[(String, &LatencyHistogram)]) -> PlotResult {
    let curves: Vec<_> = curves.iter().filter(|(_, h)| !h.is_empty()).collect();
    if curves.is_empty() {
        return Ok(());
    }
    const QS: [f64; 9] = [0.0, 0.5, 0.9, 0.99, 0.999, 0.9999, 0.99999, 0.999999, 1.0];
    let point = |h: &LatencyHistogram, q: f64| {
        let x = 1.0 / (1.0 - q.min(0.999999));
        let v = if q >= 1.0 {
            h.inner().max()
        } else {
            h.inner().value_at_quantile(q)
        };
        (x, (v as f64 / 1000.0).max(0.1))
    };
    let y_max = curves
        .iter()
        .map(|(_, h)| h.inner().max() as f64 / 1000.0)
        .fold(1.0, f64::max)
        * 2.0;
    let root = SVGBackend::new(path, (1000, 600)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(60)
        .build_cartesian_2d((1.0f64..1.0e6).log_scale(), (0.1f64..y_max).log_scale())
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("1/(1 − percentile): 10 = p90, 100 = p99, 1000 = p99.9 …")
        .y_desc("µs")
        .draw()
        .map_err(err)?;
    let palette = [BLUE, RED, GREEN, MAGENTA, CYAN, BLACK];
    for (i, (name, h)) in curves.iter().enumerate() {
        let c = palette[i % palette.len()];
        chart
            .draw_series(LineSeries::new(
                QS.iter().map(|&q| point(h, q)),
                c.stroke_width(2),
            ))
            .map_err(err)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(err)?;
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
