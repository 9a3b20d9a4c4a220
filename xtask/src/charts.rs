//! Line charts with min-max bands and grouped bar charts for the report (PNG via plotters).

use std::path::Path;

use anyhow::{Result, anyhow};
use plotters::prelude::*;

use spacebot_plot::register_font;

/// Twelve distinguishable colours: plotters' six primaries, then six darker or mixed ones, so a figure
/// with up to twelve series repeats none.
const PALETTE: [RGBColor; 12] = [
    BLUE,
    RED,
    GREEN,
    BLACK,
    MAGENTA,
    CYAN,
    RGBColor(255, 140, 0),
    RGBColor(128, 0, 128),
    RGBColor(0, 100, 0),
    RGBColor(139, 69, 19),
    RGBColor(128, 128, 128),
    RGBColor(0, 0, 128),
];

/// One curve, optionally with a band `(x, low, high)`.
pub struct Series {
    /// Legend text.
    pub name: String,
    /// The curve.
    pub points: Vec<(f64, f64)>,
    /// A shaded band around it.
    pub band: Option<Vec<(f64, f64, f64)>>,
    /// Draw points instead of a line.
    pub markers: bool,
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in values.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Writes a line chart to `path` (PNG).
pub fn lines(
    path: &Path,
    title: &str,
    x_label: &str,
    y_label: &str,
    series: &[Series],
    y_range: Option<(f64, f64)>,
) -> Result<()> {
    register_font()?;
    let root = BitMapBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (x0, x1) = range(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    let (y0, y1) = y_range.unwrap_or_else(|| {
        range(
            series
                .iter()
                .flat_map(|s| s.points.iter().map(|p| p.1).chain(s.band.iter().flatten().flat_map(|b| [b.1, b.2]))),
        )
    });
    let mut chart = ChartBuilder::on(&root)
        .margin(20)
        .caption(title, ("sans-serif", 18))
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(|e| anyhow!("{e}"))?;
    chart.configure_mesh().x_desc(x_label).y_desc(y_label).draw().map_err(|e| anyhow!("{e}"))?;
    for (k, s) in series.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        if let Some(band) = &s.band {
            let mut outline: Vec<(f64, f64)> = band.iter().map(|b| (b.0, b.2.clamp(y0, y1))).collect();
            outline.extend(band.iter().rev().map(|b| (b.0, b.1.clamp(y0, y1))));
            chart
                .draw_series(std::iter::once(Polygon::new(outline, colour.mix(0.15).filled())))
                .map_err(|e| anyhow!("{e}"))?;
        }
        let clipped: Vec<(f64, f64)> = s.points.iter().map(|p| (p.0, p.1.clamp(y0, y1))).collect();
        let drawn = if s.markers {
            chart
                .draw_series(clipped.iter().map(|p| Circle::new(*p, 4, colour.filled())))
                .map_err(|e| anyhow!("{e}"))?
        } else {
            chart.draw_series(LineSeries::new(clipped, colour.stroke_width(2))).map_err(|e| anyhow!("{e}"))?
        };
        drawn
            .label(s.name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerRight)
        .border_style(BLACK)
        .background_style(WHITE.mix(0.85))
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}

/// Writes a grouped bar chart to `path` (PNG): one group of bars per category, one bar per series,
/// with the legend in a column right of the plot, so that it hides no bar however tall.
pub fn bars(
    path: &Path,
    title: &str,
    y_label: &str,
    categories: &[String],
    series: &[(String, Vec<f64>)],
    y_range: (f64, f64),
) -> Result<()> {
    const PLOT_WIDTH: u32 = 900;
    register_font()?;
    let longest = series.iter().map(|(name, _)| name.chars().count()).max().unwrap_or(0);
    let legend_width = 40 + 7 * longest.min(120) as u32;
    let root = BitMapBackend::new(path, (PLOT_WIDTH + legend_width, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let (plot, side) = root.split_horizontally(PLOT_WIDTH);
    let n = categories.len().max(1);
    let mut chart = ChartBuilder::on(&plot)
        .margin(20)
        .caption(title, ("sans-serif", 18))
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..n as f64, y_range.0..y_range.1)
        .map_err(|e| anyhow!("{e}"))?;
    let labels: Vec<String> = categories.to_vec();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n * 2 + 1)
        .x_label_formatter(&|x| {
            let i = (x - 0.5).round();
            if (x - 0.5 - i).abs() < 1e-6 && i >= 0.0 {
                labels.get(i as usize).cloned().unwrap_or_default()
            } else {
                String::new()
            }
        })
        .y_desc(y_label)
        .draw()
        .map_err(|e| anyhow!("{e}"))?;
    let width = 0.8 / series.len().max(1) as f64;
    for (k, (name, values)) in series.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let rects = values.iter().enumerate().map(|(i, v)| {
            let x = i as f64 + 0.1 + k as f64 * width;
            let (lo, hi) = if *v >= 0.0 { (0.0f64.max(y_range.0), *v) } else { (*v, 0.0f64.min(y_range.1)) };
            Rectangle::new([(x, lo), (x + width * 0.9, hi)], colour.mix(0.8).filled())
        });
        chart.draw_series(rects).map_err(|e| anyhow!("{e}"))?;
        let y = 70 + 24 * k as i32;
        side.draw(&Rectangle::new([(6, y - 6), (22, y + 6)], colour.mix(0.8).filled())).map_err(|e| anyhow!("{e}"))?;
        side.draw(&Text::new(name.clone(), (30, y - 7), ("sans-serif", 14))).map_err(|e| anyhow!("{e}"))?;
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}
