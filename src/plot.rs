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
pub(crate) struct Series<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Points (x, y).
    pub points: Vec<(f64, f64)>,
    /// Line colour.
    pub color: RGBColor,
}

/// One chart with its own y axis.
pub(crate) struct Panel<'a> {
    /// Axis caption, with its unit.
    pub y_label: &'a str,
    /// The lines.
    pub series: Vec<Series<'a>>,
    /// Horizontal reference lines (value, label).
    pub marks: Vec<(f64, &'a str)>,
}

/// Distinguishable line colours.
pub(crate) const COLORS: [RGBColor; 5] = [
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
pub(crate) fn stacked(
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
pub(crate) fn paths(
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

/// The colour of a heat-map cell for an error of `percent`: green at 0, yellow at 3 %
/// (the targets' tolerance), red from 30 %; grey where there is no value.
fn error_color(percent: f64) -> RGBColor {
    if !percent.is_finite() {
        return RGBColor(200, 200, 200);
    }
    let a = percent.abs();
    let mix = |from: (f64, f64, f64), to: (f64, f64, f64), s: f64| {
        let s = s.clamp(0.0, 1.0);
        RGBColor(
            (from.0 + (to.0 - from.0) * s) as u8,
            (from.1 + (to.1 - from.1) * s) as u8,
            (from.2 + (to.2 - from.2) * s) as u8,
        )
    };
    if a <= 3.0 {
        mix((120.0, 200.0, 120.0), (250.0, 230.0, 110.0), a / 3.0)
    } else {
        mix(
            (250.0, 230.0, 110.0),
            (215.0, 60.0, 50.0),
            (a.log10() - 3f64.log10()) / 1.0,
        )
    }
}

/// The sweep's heat maps: one row per law; left the autonomous cycle's duration error, in
/// the middle the worst synchronization error over the user ratios, right the worst
/// standard deviation of the speed ratio (its smoothness, % of the user's ratio); cells are
/// n_y (rows) by residual friction (columns), each labelled with its value in %.
pub(crate) fn sweep_heat_maps(
    path: &Path,
    axes: &crate::cli::SweepAxes<'_>,
    results: &[sim::study::SweepResult],
) -> anyhow::Result<()> {
    register_font();
    let (laws, frictions, n_ys) = (axes.laws, axes.frictions, axes.n_ys);
    let root = BitMapBackend::new(path, (1600, 60 + 330 * laws.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| anyhow!("{e}"))?;
    let root = root
        .titled(
            "Sweep: cycle-duration error (autonomous), synchronization error and its smoothness (users), %",
            ("sans-serif", 20),
        )
        .map_err(|e| anyhow!("{e}"))?;
    let panels = root.split_evenly((laws.len(), 3));
    let same = |a: f64, b: f64| (a - b).abs() <= 1e-12 * a.abs().max(1.0);
    for (row, &law) in laws.iter().enumerate() {
        for column in 0..3 {
            let area = &panels[row * 3 + column];
            let title = match column {
                0 => format!("{}: cycle duration vs tau_s", law.as_str()),
                1 => format!("{}: worst |speed ratio / user ratio - 1|", law.as_str()),
                _ => format!("{}: worst std of the speed ratio", law.as_str()),
            };
            let area = area
                .titled(&title, ("sans-serif", 16))
                .map_err(|e| anyhow!("{e}"))?;
            let (w, h) = area.dim_in_pixel();
            let (left, top, bottom) = (90i32, 10i32, 40i32);
            let cw = (w as i32 - left - 10) / frictions.len().max(1) as i32;
            let ch = (h as i32 - top - bottom) / n_ys.len().max(1) as i32;
            for (j, &n_y) in n_ys.iter().enumerate() {
                let y0 = top + j as i32 * ch;
                area.draw(&Text::new(
                    format!("n_y {n_y:.0e}"),
                    (4, y0 + ch / 2 - 8),
                    ("sans-serif", 14),
                ))
                .map_err(|e| anyhow!("{e}"))?;
                for (i, &friction) in frictions.iter().enumerate() {
                    let x0 = left + i as i32 * cw;
                    let matching = results.iter().filter(|r| {
                        r.point.law == law
                            && same(r.point.friction, friction)
                            && same(r.point.n_y, n_y)
                            && r.point.user_ratio.is_some() == (column > 0)
                    });
                    let worst = |a: f64, b: f64| if a.is_nan() { b } else { a.max(b) };
                    let value = match column {
                        0 => matching
                            .map(|r| r.duration_error_percent)
                            .fold(f64::NAN, worst),
                        1 => matching
                            .map(|r| r.sync_error_percent.abs())
                            .fold(f64::NAN, worst),
                        _ => matching
                            .map(|r| r.speed_ratio_std_percent)
                            .fold(f64::NAN, worst),
                    };
                    area.draw(&Rectangle::new(
                        [(x0, y0), (x0 + cw - 2, y0 + ch - 2)],
                        error_color(value).filled(),
                    ))
                    .map_err(|e| anyhow!("{e}"))?;
                    let label = if value.is_finite() {
                        // No "-0.0 %" for a value that rounds to zero.
                        let shown = if value.abs() < 0.05 { 0.0 } else { value };
                        format!("{shown:.1} %")
                    } else {
                        "n/a".to_string()
                    };
                    area.draw(&Text::new(
                        label,
                        (x0 + cw / 2 - 24, y0 + ch / 2 - 8),
                        ("sans-serif", 15),
                    ))
                    .map_err(|e| anyhow!("{e}"))?;
                    if j + 1 == n_ys.len() {
                        area.draw(&Text::new(
                            format!("friction {:.0} %", friction * 100.0),
                            (x0 + cw / 2 - 40, y0 + ch + 6),
                            ("sans-serif", 14),
                        ))
                        .map_err(|e| anyhow!("{e}"))?;
                    }
                }
            }
        }
    }
    root.present().map_err(|e| anyhow!("{e}"))?;
    Ok(())
}
