//! PNG figures of scenario traces (plotters, bitmap backend, an embedded font).

use std::path::Path;
use std::sync::Once;

use anyhow::{Context, anyhow};
use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// DejaVu Sans (Bitstream Vera licence, see assets/fonts/DejaVuSans.LICENSE), embedded so
/// that figures need no system fonts.
static FONT: &[u8] = include_bytes!("../assets/fonts/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

fn register_font() {
    REGISTER.call_once(|| {
        // The embedded font is a valid TrueType file; a failure would only lose the text.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

/// One line of a panel.
pub struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: RGBColor,
}

/// One chart with its own y axis.
pub struct Panel<'a> {
    /// Axis caption, with its unit.
    pub y_label: &'a str,
    /// The lines.
    pub series: Vec<Series<'a>>,
    /// Horizontal reference lines (value, label).
    pub marks: Vec<(f64, &'a str)>,
}

/// Distinguishable line colours.
pub const COLORS: [RGBColor; 5] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
];

fn bounds(points: impl Iterator<Item = (f64, f64)>) -> ((f64, f64), (f64, f64)) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 - x0 < 1e-12 {
        x1 = x0 + 1.0;
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    ((x0, x1), (y0 - pad, y1 + pad))
}

type Chart<'a> = ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// One labelled line.
fn line(
    chart: &mut Chart<'_>,
    points: impl IntoIterator<Item = (f64, f64)>,
    label: &str,
    color: RGBColor,
) -> anyhow::Result<()> {
    chart
        .draw_series(LineSeries::new(points, color.stroke_width(2)))
        .map_err(|e| anyhow!("{e}"))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    Ok(())
}

/// The legend box.
fn legend(chart: &mut Chart<'_>, position: SeriesLabelPosition) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 14))
        .position(position)
        .draw()
        .map_err(|e| anyhow!("{e}"))
}

/// Draws `panels` stacked vertically over a shared x axis into a PNG at `path`.
pub fn stacked(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[Panel<'_>],
) -> anyhow::Result<()> {
    register_font();
    let height = 40 + 260 * panels.len() as u32;
    let root = BitMapBackend::new(path, (1000, height)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| anyhow!("{e}"))?;
    let areas = root.split_evenly((panels.len(), 1));
    for (area, panel) in areas.iter().zip(panels) {
        let ((x0, x1), (mut y0, mut y1)) =
            bounds(panel.series.iter().flat_map(|s| s.points.iter().copied()));
        for (m, _) in &panel.marks {
            y0 = y0.min(*m);
            y1 = y1.max(*m);
        }
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(70)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(x_label)
            .y_desc(panel.y_label)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for (value, label) in &panel.marks {
            chart
                .draw_series(LineSeries::new(
                    vec![(x0, *value), (x1, *value)],
                    BLACK.mix(0.4),
                ))
                .map_err(|e| anyhow!("{e}"))?
                .label(*label)
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.4)));
        }
        for s in &panel.series {
            line(&mut chart, s.points.iter().copied(), s.label, s.color)?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    root.present()
        .with_context(|| format!("write {}", path.display()))?;
    Ok(())
}

/// Side-by-side projections of 3-D paths, one chart per entry of `views` (axis labels and
/// the two coordinates shown), with equal scales on both axes.
pub fn paths(
    path: &Path,
    title: &str,
    views: &[(&str, &str, usize, usize)],
    lines: &[(&str, Vec<[f64; 3]>, RGBColor)],
) -> anyhow::Result<()> {
    register_font();
    let root = BitMapBackend::new(path, (1000, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root
        .titled(title, ("sans-serif", 22))
        .map_err(|e| anyhow!("{e}"))?;
    let areas = root.split_evenly((1, views.len()));
    for (area, (xl, yl, a, b)) in areas.iter().zip(views) {
        let ((x0, x1), (y0, y1)) = bounds(
            lines
                .iter()
                .flat_map(|(_, pts, _)| pts.iter().map(|p| (p[*a], p[*b]))),
        );
        // Equal scales on both axes.
        let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
        let half = ((x1 - x0).max(y1 - y0) / 2.0) * 1.05;
        let mut chart = ChartBuilder::on(area)
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d((cx - half)..(cx + half), (cy - half)..(cy + half))
            .map_err(|e| anyhow!("{e}"))?;
        chart
            .configure_mesh()
            .x_desc(*xl)
            .y_desc(*yl)
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(|e| anyhow!("{e}"))?;
        for (label, pts, color) in lines {
            line(
                &mut chart,
                pts.iter().map(|p| (p[*a], p[*b])),
                label,
                *color,
            )?;
        }
        legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
    }
    root.present()
        .with_context(|| format!("write {}", path.display()))?;
    Ok(())
}
