//! The before/after figure (SVG, plotters): per signal, the recording, the nominal
//! model and the corrected model, the mismatch windows shaded, the held-out part
//! marked, and the held-out errors in the titles.

use super::report::Report;
use super::Traces;
use plotters::prelude::*;

/// Most points drawn per line (the SVG stays small; the eye sees no difference).
const MAX_POINTS: usize = 4000;

/// Why a figure could not be drawn.
#[derive(Debug, thiserror::Error)]
#[error("plot: {0}")]
pub struct PlotError(String);

fn err<E: std::fmt::Display>(e: E) -> PlotError {
    PlotError(e.to_string())
}

/// Draw the figure as SVG text.
pub fn svg(traces: &Traces, report: &Report, title: &str) -> Result<String, PlotError> {
    let mut out = String::new();
    let panels = traces.signals.len().max(1);
    {
        let root =
            SVGBackend::with_string(&mut out, (1100, 360 * panels as u32 + 40)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let (head, body) = root.split_vertically(40);
        head.draw(&Text::new(
            format!("{title}: {:?}", report.verdict).to_lowercase(),
            (10, 10),
            ("sans-serif", 20).into_font(),
        ))
        .map_err(err)?;
        let areas = body.split_evenly((panels, 1));
        for (i, area) in areas.iter().enumerate() {
            panel(area, traces, report, i)?;
        }
        root.present().map_err(err)?;
    }
    Ok(out)
}

fn panel(
    area: &DrawingArea<SVGBackend, plotters::coord::Shift>,
    tr: &Traces,
    report: &Report,
    i: usize,
) -> Result<(), PlotError> {
    let s = tr.signals[i];
    let (scale, unit) = match s {
        super::data::Signal::X => (1e3, "mm"),
        super::data::Signal::Theta => (1e3, "mrad"),
    };
    let t_end = tr.t.last().copied().unwrap_or(1.0).max(1e-3);
    let series = [&tr.recorded[i], &tr.nominal[i], &tr.corrected[i]];
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    for v in series
        .iter()
        .flat_map(|s| s.iter())
        .filter(|v| v.is_finite())
    {
        lo = lo.min(v * scale);
        hi = hi.max(v * scale);
    }
    let rec = &tr.recorded[i];
    let (rlo, rhi) = rec.iter().fold((f64::MAX, f64::MIN), |(a, b), v| {
        (a.min(v * scale), b.max(v * scale))
    });
    // A diverging replay must not squash the recording: clip to thrice its span.
    let pad = (rhi - rlo).max(1e-6);
    lo = lo.max(rlo - pad).min(rlo - 0.05 * pad);
    hi = hi.min(rhi + pad).max(rhi + 0.05 * pad);
    let name = s.name();
    let before = report.fit.before.get(name).copied().unwrap_or(f64::NAN) * scale;
    let after = report.fit.after.get(name).copied().unwrap_or(f64::NAN) * scale;
    let caption = format!(
        "{name} ({unit}); held-out RMS error: nominal {before:.3}, corrected {after:.3} {unit}"
    );
    let mut chart = ChartBuilder::on(area)
        .caption(caption, ("sans-serif", 16))
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, lo..hi)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(unit)
        .draw()
        .map_err(err)?;
    // Held-out part, then the located windows of this signal.
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [(tr.held_out_from_s, lo), (t_end, hi)],
            RGBColor(120, 120, 120).mix(0.08).filled(),
        )))
        .map_err(err)?
        .label("held out (not fitted)")
        .legend(|(x, y)| {
            Rectangle::new(
                [(x, y - 5), (x + 20, y + 5)],
                RGBColor(120, 120, 120).mix(0.3).filled(),
            )
        });
    let wins: Vec<_> = report
        .mismatch
        .iter()
        .filter(|w| w.signal == name)
        .collect();
    if !wins.is_empty() {
        chart
            .draw_series(wins.iter().map(|w| {
                Rectangle::new(
                    [(w.t_start, lo), (w.t_end, hi)],
                    RGBColor(255, 165, 0).mix(0.25).filled(),
                )
            }))
            .map_err(err)?
            .label("mismatch window")
            .legend(|(x, y)| {
                Rectangle::new(
                    [(x, y - 5), (x + 20, y + 5)],
                    RGBColor(255, 165, 0).mix(0.5).filled(),
                )
            });
    }
    let stride = (tr.t.len() / MAX_POINTS).max(1);
    let colors = [
        (RGBColor(0, 0, 0), "recording"),
        (RGBColor(220, 40, 40), "nominal model"),
        (RGBColor(30, 90, 220), "corrected model"),
    ];
    for (data, (color, label)) in series.iter().zip(colors) {
        let pts =
            tr.t.iter()
                .zip(data.iter())
                .step_by(stride)
                .filter(|(_, v)| v.is_finite())
                .map(|(t, v)| (*t, (v * scale).clamp(lo, hi)));
        chart
            .draw_series(LineSeries::new(pts, color.stroke_width(1)))
            .map_err(err)?
            .label(label)
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(err)?;
    Ok(())
}
