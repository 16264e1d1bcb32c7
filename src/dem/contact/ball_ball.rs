//! Geometry of a sphere-sphere contact.

use super::ContactGeometry;
use nalgebra::Vector3;

/// Contact geometry of spheres (xi, ri) and (xj, rj), or `None` when they do not overlap.
/// The contact point is taken midway through the overlap, so the lever arms are r - delta/2.
#[inline(always)]
pub fn geometry(xi: &Vector3<f64>, ri: f64, xj: &Vector3<f64>, rj: f64) -> Option<ContactGeometry> {
    let d = xj - xi;
    let sum = ri + rj;
    let d2 = d.norm_squared();
    if d2 >= sum * sum || d2 == 0.0 {
        return None;
    }
    let dist = d2.sqrt();
    let overlap = sum - dist;
    Some(ContactGeometry {
        normal: d / dist,
        overlap,
        lever_i: ri - 0.5 * overlap,
        lever_j: rj - 0.5 * overlap,
        r_star: ri * rj / sum, // effective_radius for two finite spheres
    })
}

/// Velocity of sphere j relative to sphere i at the contact point [m/s].
#[inline(always)]
pub fn relative_velocity(
    g: &ContactGeometry,
    vi: &Vector3<f64>,
    wi: &Vector3<f64>,
    vj: &Vector3<f64>,
    wj: &Vector3<f64>,
) -> Vector3<f64> {
    // Contact point seen from i: +lever_i n; from j: -lever_j n.
    vj - vi - (wj * g.lever_j + wi * g.lever_i).cross(&g.normal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlap_and_normal() {
        let g = geometry(&Vector3::zeros(), 1.0, &Vector3::new(1.5, 0.0, 0.0), 1.0).unwrap();
        assert!((g.overlap - 0.5).abs() < 1e-15);
        assert_eq!(g.normal, Vector3::x());
        assert!((g.lever_i - 0.75).abs() < 1e-15);
        assert!((g.r_star - crate::dem::material::effective_radius(1.0, 1.0)).abs() < 1e-15);
        assert!(geometry(&Vector3::zeros(), 1.0, &Vector3::new(2.0, 0.0, 0.0), 1.0).is_none());
    }

    #[test]
    fn rolling_without_slip_has_no_relative_velocity() {
        // Two equal spheres spinning in opposite senses like meshing gears: contact points move together.
        let g = geometry(&Vector3::zeros(), 1.0, &Vector3::new(2.0 - 1e-3, 0.0, 0.0), 1.0).unwrap();
        let w = Vector3::new(0.0, 0.0, 1.0);
        let v = relative_velocity(&g, &Vector3::zeros(), &w, &Vector3::zeros(), &(-w));
        assert!(v.norm() < 1e-15, "{v}");
    }
}
