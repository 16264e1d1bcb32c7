//! Line and scatter charts with plotters: one function draws a chart on any backend, and
//! [`xy_chart`] writes it as PNG and SVG, with the plotted numbers as CSV beside them (so that a
//! figure can be redrawn, or checked, from what it shows). Fonts: DejaVu Sans, compiled in (the
//! `dejavu` crate), so that no system font library is needed.

use super::PostError;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Pixel size of every chart.
pub const CHART_SIZE: (u32, u32) = (900, 650);

/// How a curve is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Style {
    Line,
    Dashed,
    Markers,
}

/// One curve of a chart, in data units (log axes take positive values).
#[derive(Debug, Clone)]
pub struct Curve {
    pub label: String,
    pub points: Vec<(f64, f64)>,
    pub style: Style,
    /// Index into [`COLORS`]; `None` = black.
    pub color: Option<usize>,
}

/// Axis labels (with units) and scales.
#[derive(Debug, Clone, Default)]
pub struct Axes {
    pub x: String,
    pub y: String,
    pub x_log: bool,
    pub y_log: bool,
    /// Fixed ranges; `None` = from the data, with a margin.
    pub x_range: Option<(f64, f64)>,
    pub y_range: Option<(f64, f64)>,
    /// The legend in the lower right corner (default upper right).
    pub legend_lower: bool,
    /// Text placed at data coordinates (its top left corner).
    pub texts: Vec<((f64, f64), String)>,
}

/// Distinguishable colours (the "tab10" set), one per run.
pub const COLORS: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Registers the compiled-in font as plotters' "sans-serif" (once per process).
pub fn fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        // The font is valid (it ships with the crate); a failure would leave text undrawn, not panic.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, dejavu::sans::regular());
    });
}

/// The value on the plotted axis: log10 for a log axis.
fn to_axis(v: f64, log: bool) -> f64 {
    if log {
        v.log10()
    } else {
        v
    }
}

/// Tick label of a plotted value: 10^k on a log axis (only at whole decades), else a short number.
fn tick(v: f64, log: bool) -> String {
    if log {
        let k = v.round();
        if (v - k).abs() < 1e-6 {
            return format!("1e{}", k as i64);
        }
        return String::new();
    }
    let a = v.abs();
    if a == 0.0 {
        "0".into()
    } else if !(1e-3..1e4).contains(&a) {
        format!("{v:.1e}")
    } else {
        let s = format!("{v:.4}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// The range of `vals` with a 4 % margin (a unit span around a constant).
fn span(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if lo > hi {
        return None;
    }
    if hi - lo <= 1e-12 * hi.abs().max(lo.abs()).max(1e-300) {
        let d = if hi == 0.0 { 1.0 } else { 0.1 * hi.abs() };
        return Some((lo - d, hi + d));
    }
    let m = 0.04 * (hi - lo);
    Some((lo - m, hi + m))
}

/// Draws the chart on `root` (any backend).
pub fn draw<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, title: &str, axes: &Axes, curves: &[Curve], notes: &[String]) -> Result<(), String> {
    fonts();
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let pts = |c: &Curve| c.points.iter().map(|&(x, y)| (to_axis(x, axes.x_log), to_axis(y, axes.y_log))).filter(|(x, y)| x.is_finite() && y.is_finite()).collect::<Vec<_>>();
    let all: Vec<(f64, f64)> = curves.iter().flat_map(pts).collect();
    let xr = axes.x_range.map(|(a, b)| (to_axis(a, axes.x_log), to_axis(b, axes.x_log))).or_else(|| span(all.iter().map(|p| p.0))).ok_or("no finite point to plot")?;
    let yr = axes.y_range.map(|(a, b)| (to_axis(a, axes.y_log), to_axis(b, axes.y_log))).or_else(|| span(all.iter().map(|p| p.1))).ok_or("no finite point to plot")?;
    let mut chart = ChartBuilder::on(root)
        .caption(title, ("sans-serif", 22))
        .margin(14)
        .x_label_area_size(52)
        .y_label_area_size(78)
        .build_cartesian_2d(xr.0..xr.1, yr.0..yr.1)
        .map_err(e)?;
    let (xl, yl) = (axes.x_log, axes.y_log);
    let xf = move |v: &f64| tick(*v, xl);
    let yf = move |v: &f64| tick(*v, yl);
    chart
        .configure_mesh()
        .x_desc(axes.x.as_str())
        .y_desc(axes.y.as_str())
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style(("sans-serif", 15))
        .axis_desc_style(("sans-serif", 17))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(e)?;
    for c in curves {
        let color = c.color.map_or(BLACK, |k| COLORS[k % COLORS.len()]);
        let p = pts(c);
        let legend_style = color.stroke_width(2);
        let drawn = match c.style {
            Style::Line => chart.draw_series(LineSeries::new(p, color.stroke_width(2))).map_err(e)?,
            Style::Dashed => chart.draw_series(DashedLineSeries::new(p, 8, 5, color.stroke_width(2))).map_err(e)?,
            Style::Markers => chart.draw_series(p.into_iter().map(|q| Circle::new(q, 3, color.filled()))).map_err(e)?,
        };
        if !c.label.is_empty() {
            let style = c.style;
            drawn.label(c.label.as_str()).legend(move |(x, y)| -> DynElement<'static, DB, (i32, i32)> {
                if style == Style::Markers {
                    Circle::new((x + 10, y), 4, color.filled()).into_dyn()
                } else {
                    PathElement::new(vec![(x, y), (x + 20, y)], legend_style).into_dyn()
                }
            });
        }
    }
    for ((x, y), t) in &axes.texts {
        let at = (to_axis(*x, axes.x_log), to_axis(*y, axes.y_log));
        chart.draw_series(std::iter::once(Text::new(t.clone(), at, ("sans-serif", 15).into_font().color(&RGBColor(90, 90, 90))))).map_err(e)?;
    }
    if curves.iter().any(|c| !c.label.is_empty()) {
        chart
            .configure_series_labels()
            .position(if axes.legend_lower { SeriesLabelPosition::LowerRight } else { SeriesLabelPosition::UpperRight })
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(e)?;
    }
    for (k, n) in notes.iter().enumerate() {
        // Under the title, inside the plot's top left corner.
        root.draw(&Text::new(n.clone(), (100, 52 + 18 * k as i32), ("sans-serif", 14))).map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Writes the chart to `stem.png`, `stem.svg` and its points to `stem.csv`; returns the paths.
pub fn xy_chart(stem: &Path, title: &str, axes: &Axes, curves: &[Curve], notes: &[String]) -> Result<Vec<PathBuf>, PostError> {
    let (png, svg, csv) = (stem.with_extension("png"), stem.with_extension("svg"), stem.with_extension("csv"));
    let fail = |p: &Path, m: String| PostError::Write { path: p.to_path_buf(), message: m };
    {
        let root = BitMapBackend::new(&png, CHART_SIZE).into_drawing_area();
        draw(&root, title, axes, curves, notes).map_err(|m| fail(&png, m))?;
    }
    {
        let root = SVGBackend::new(&svg, CHART_SIZE).into_drawing_area();
        draw(&root, title, axes, curves, notes).map_err(|m| fail(&svg, m))?;
    }
    let mut text = format!("# {title}\n# x: {}; y: {}\ncurve,x,y\n", axes.x, axes.y);
    for c in curves {
        for &(x, y) in &c.points {
            text.push_str(&format!("{},{x:.12e},{y:.12e}\n", c.label.replace(',', ";")));
        }
    }
    crate::io::atomic_write(&csv, text.as_bytes()).map_err(|e| fail(&csv, e.to_string()))?;
    Ok(vec![png, svg, csv])
}
