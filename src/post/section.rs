//! Maps of a pore-unit field on a vertical section through the bed.
//!
//! The field (saturation, water pressure) is known at the pore-unit centres, scattered in 3-D. The
//! units whose centre lies within a band of half-width [`BAND_RADII`] mean grain radii of the
//! plane are projected onto it, and a 2-D Delaunay triangulation of the projected points
//! (`spade`) gives Sibson's natural-neighbour interpolation on a pixel grid: exact for a linear
//! field, continuous, and local (a pixel takes its value from the points whose Voronoi cells its
//! own would steal from). Outside the convex hull of the points a pixel is left blank. The grains
//! cut by the plane are drawn on top, as the circles of radius sqrt(R^2 - d^2) (d the distance of
//! the centre from the plane).

use super::PostError;
use plotters::prelude::*;
use plotters::style::colors::colormaps::ViridisRGB;
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};
use std::path::Path;

/// Half-width of the band of units projected onto the plane, in mean grain radii.
pub const BAND_RADII: f64 = 1.5;

/// A vertical plane: normal to x (`axis` = 0) or y (`axis` = 1), at `at` \[m\]. The map's
/// horizontal axis is the other of x and y, its vertical axis z.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    pub axis: usize,
    pub at: f64,
}

impl Plane {
    /// In-plane coordinates (u, z) of a point and its distance from the plane \[m\].
    pub fn project(&self, p: [f64; 3]) -> ([f64; 2], f64) {
        let u = if self.axis == 0 { p[1] } else { p[0] };
        ([u, p[2]], p[self.axis] - self.at)
    }

    /// The name of the normal axis.
    pub fn axis_name(&self) -> &'static str {
        ["x", "y"][self.axis]
    }
}

struct Sample {
    p: Point2<f64>,
    v: f64,
}

impl HasPosition for Sample {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.p
    }
}

/// Natural-neighbour interpolant of scattered values in the plane.
pub struct Interpolant {
    tri: DelaunayTriangulation<Sample>,
}

impl Interpolant {
    /// Triangulates `points` (u, v) with `values`; points at the same place keep the first value.
    pub fn new(points: &[[f64; 2]], values: &[f64]) -> Result<Interpolant, String> {
        let mut tri = DelaunayTriangulation::new();
        for (p, &v) in points.iter().zip(values) {
            if !(p[0].is_finite() && p[1].is_finite() && v.is_finite()) {
                continue;
            }
            tri.insert(Sample { p: Point2::new(p[0], p[1]), v }).map_err(|e| format!("cannot triangulate the section points: {e:?}"))?;
        }
        Ok(Interpolant { tri })
    }

    /// Sibson's natural-neighbour value at (u, v); `None` outside the convex hull (or with fewer
    /// than three points not on a line).
    pub fn at(&self, u: f64, v: f64) -> Option<f64> {
        self.tri.natural_neighbor().interpolate(|s| s.data().v, Point2::new(u, v))
    }

    /// Number of points triangulated.
    pub fn len(&self) -> usize {
        self.tri.num_vertices()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One panel of a map: the field on the plane at one time.
pub struct Panel {
    /// Title line (time, saturation).
    pub title: String,
    /// Unit centres (u, z) in the band and their values.
    pub points: Vec<[f64; 2]>,
    pub values: Vec<f64>,
    /// Grain circles cut by the plane: centre (u, z) and radius in the plane \[m\].
    pub circles: Vec<([f64; 2], f64)>,
}

/// The colour range and label of a map.
pub struct Scale {
    pub label: String,
    pub lo: f64,
    pub hi: f64,
}

/// Height of a panel's drawing area \[px\]; its width follows the aspect of the section.
const PANEL_HEIGHT: u32 = 620;
/// Width of the colour bar area \[px\].
const BAR_WIDTH: u32 = 110;

/// Draws `panels` side by side over the section `extent` ((u0, u1), (z0, z1)) \[m\] into a PNG at
/// `path`, coloured by `scale`, with a colour bar; `u_name` names the horizontal axis. Returns the
/// image size.
pub fn draw_map(path: &Path, title: &str, u_name: &str, extent: ((f64, f64), (f64, f64)), panels: &[Panel], scale: &Scale) -> Result<(u32, u32), PostError> {
    super::chart::fonts();
    let fail = |m: String| PostError::Write { path: path.to_path_buf(), message: m };
    let ((u0, u1), (z0, z1)) = extent;
    if !(u1 > u0 && z1 > z0) || panels.is_empty() {
        return Err(fail("empty section".into()));
    }
    // The plot area of a panel keeps the section's aspect ratio: one scale for u and z.
    let plot_h = PANEL_HEIGHT - 90;
    let px_per_m = plot_h as f64 / (z1 - z0);
    let plot_w = ((u1 - u0) * px_per_m).round().max(40.0) as u32;
    let panel_w = plot_w + 70;
    let size = (panel_w * panels.len() as u32 + BAR_WIDTH, PANEL_HEIGHT + 40);
    let e = |e: DrawingAreaErrorKind<<BitMapBackend as DrawingBackend>::ErrorType>| fail(e.to_string());
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(40);
    top.draw(&Text::new(title.to_string(), (10, 10), ("sans-serif", 20))).map_err(e)?;
    let (maps, bar) = body.split_horizontally(panel_w * panels.len() as u32);
    let areas = maps.split_evenly((1, panels.len()));
    let color = |v: f64| ViridisRGB::get_color_normalized(v.clamp(scale.lo, scale.hi), scale.lo, scale.hi);
    for (area, panel) in areas.iter().zip(panels) {
        let mut chart = ChartBuilder::on(area)
            .caption(&panel.title, ("sans-serif", 15))
            .margin_right(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(u0 * 1e3..u1 * 1e3, z0 * 1e3..z1 * 1e3)
            .map_err(e)?;
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(format!("{u_name} [mm]"))
            .y_desc("z [mm]")
            .label_style(("sans-serif", 13))
            .axis_desc_style(("sans-serif", 14))
            .x_labels(4)
            .draw()
            .map_err(e)?;
        let f = Interpolant::new(&panel.points, &panel.values).map_err(fail)?;
        // Cells of about 2 px.
        let (nx, nz) = ((plot_w / 2).max(2) as usize, (plot_h / 2).max(2) as usize);
        let (du, dz) = ((u1 - u0) / nx as f64, (z1 - z0) / nz as f64);
        let mut cells = Vec::with_capacity(nx * nz);
        for j in 0..nz {
            for i in 0..nx {
                let (u, z) = (u0 + (i as f64 + 0.5) * du, z0 + (j as f64 + 0.5) * dz);
                if let Some(v) = f.at(u, z) {
                    let a = ((u - 0.5 * du) * 1e3, (z - 0.5 * dz) * 1e3);
                    let b = ((u + 0.5 * du) * 1e3, (z + 0.5 * dz) * 1e3);
                    cells.push(Rectangle::new([a, b], color(v).filled()));
                }
            }
        }
        chart.draw_series(cells).map_err(e)?;
        let px = plot_w as f64 / ((u1 - u0) * 1e3);
        // The grains are solid: opaque, over the field of the void.
        chart
            .draw_series(panel.circles.iter().map(|&(c, r)| EmptyElement::at((c[0] * 1e3, c[1] * 1e3)) + Circle::new((0, 0), (r * 1e3 * px).round().max(1.0) as i32, RGBColor(205, 205, 205).filled())))
            .map_err(e)?;
        chart
            .draw_series(panel.circles.iter().map(|&(c, r)| EmptyElement::at((c[0] * 1e3, c[1] * 1e3)) + Circle::new((0, 0), (r * 1e3 * px).round().max(1.0) as i32, BLACK.stroke_width(1))))
            .map_err(e)?;
    }
    // Colour bar.
    let (_, bh) = bar.dim_in_pixel();
    let (x0, y0, h) = (14i32, 60i32, (bh as i32 - 150).max(50));
    for k in 0..h {
        let v = scale.hi - (scale.hi - scale.lo) * k as f64 / (h - 1) as f64;
        bar.draw(&Rectangle::new([(x0, y0 + k), (x0 + 22, y0 + k + 1)], color(v).filled())).map_err(e)?;
    }
    bar.draw(&Rectangle::new([(x0, y0), (x0 + 22, y0 + h)], BLACK.stroke_width(1))).map_err(e)?;
    for k in 0..=4 {
        let v = scale.hi - (scale.hi - scale.lo) * k as f64 / 4.0;
        let y = y0 + (h - 1) * k / 4;
        let label = if v.abs() >= 1e4 || (v != 0.0 && v.abs() < 1e-2) { format!("{v:.2e}") } else { format!("{v:.3}") };
        bar.draw(&Text::new(label, (x0 + 28, y - 7), ("sans-serif", 13))).map_err(e)?;
    }
    bar.draw(&Text::new(scale.label.clone(), (4, 30), ("sans-serif", 14))).map_err(e)?;
    root.present().map_err(e)?;
    Ok(size)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn natural_neighbours_reproduce_a_linear_field() {
        // Scattered points (a fixed pseudo-random set) of f = 2 + 3u - 5v.
        let mut x: u64 = 7;
        let mut r = || {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        let pts: Vec<[f64; 2]> = (0..300).map(|_| [r() * 3e-3, r() * 5e-3]).chain([[0.0, 0.0], [3e-3, 0.0], [0.0, 5e-3], [3e-3, 5e-3]]).collect();
        let f = |p: [f64; 2]| 2.0 + 3.0 * p[0] / 1e-3 - 5.0 * p[1] / 1e-3;
        let vals: Vec<f64> = pts.iter().map(|&p| f(p)).collect();
        let nn = Interpolant::new(&pts, &vals).unwrap();
        let mut worst: f64 = 0.0;
        for i in 0..=50 {
            for j in 0..=50 {
                let q = [3e-3 * i as f64 / 50.0, 5e-3 * j as f64 / 50.0];
                let v = nn.at(q[0], q[1]).expect("inside the hull");
                worst = worst.max((v - f(q)).abs());
            }
        }
        assert!(worst < 1e-11, "largest error {worst:e} on a field of size ~30");
        assert!(nn.at(-1e-3, 1e-3).is_none(), "outside the hull");
    }

    #[test]
    fn the_plane_projects_onto_its_in_plane_axes() {
        let p = Plane { axis: 1, at: 2e-3 };
        assert_eq!(p.project([1.0, 2.5e-3, 3.0]), ([1.0, 3.0], 0.5e-3));
        let q = Plane { axis: 0, at: 0.0 };
        assert_eq!(q.project([1.0, 2.0, 3.0]).0, [2.0, 3.0]);
    }
}
