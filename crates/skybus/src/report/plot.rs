//! Plots a person would rather look at than read: the bank-capture transient and the latency
//! percentile curves, as SVG (plotters' SVG backend needs no fonts on the machine).

use crate::metrics::LatencyHistogram;
use plotters::prelude::*;
use std::path::Path;

type PlotResult = Result<(), String>;

fn err<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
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
