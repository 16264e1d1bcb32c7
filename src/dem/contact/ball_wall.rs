//! Geometry of a sphere-plane (wall) contact. The wall is body j: infinite radius and mass, no spin.

use super::ContactGeometry;
use nalgebra::Vector3;

/// Contact geometry of a sphere (x, r) with the plane through `point` whose unit normal `inward`
/// points into the box; `None` without overlap. The normal of the contact points from the sphere
/// into the wall (-inward) and the contact point lies on the plane.
#[inline(always)]
pub fn geometry(x: &Vector3<f64>, r: f64, inward: &Vector3<f64>, point: &Vector3<f64>) -> Option<ContactGeometry> {
    let dist = (x - point).dot(inward);
    let overlap = r - dist;
    if overlap <= 0.0 {
        return None;
    }
    Some(ContactGeometry { normal: -inward, overlap, lever_i: dist, lever_j: 0.0, r_star: r })
}

/// Velocity of the wall relative to the sphere at the contact point [m/s].
#[inline(always)]
pub fn relative_velocity(g: &ContactGeometry, v: &Vector3<f64>, w: &Vector3<f64>, v_wall: &Vector3<f64>) -> Vector3<f64> {
    v_wall - v - (w * g.lever_i).cross(&g.normal)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sphere_on_floor() {
        let g = geometry(&Vector3::new(0.3, 0.2, 0.9), 1.0, &Vector3::z(), &Vector3::zeros()).unwrap();
        assert!((g.overlap - 0.1).abs() < 1e-15);
        assert_eq!(g.normal, -Vector3::z());
        assert!((g.lever_i - 0.9).abs() < 1e-15);
        assert!(geometry(&Vector3::new(0.0, 0.0, 1.0), 1.0, &Vector3::z(), &Vector3::zeros()).is_none());
    }

    #[test]
    fn rolling_sphere_has_no_slip_at_the_floor() {
        // v = omega x (r n_up): rolling in +x needs omega along +y... contact point velocity v + w x (-r z) = 0.
        let g = geometry(&Vector3::new(0.0, 0.0, 1.0 - 1e-9), 1.0, &Vector3::z(), &Vector3::zeros()).unwrap();
        let v = Vector3::new(1.0, 0.0, 0.0);
        let w = Vector3::new(0.0, 1.0, 0.0) / g.lever_i;
        let rel = relative_velocity(&g, &v, &w, &Vector3::zeros());
        assert!(rel.norm() < 1e-12, "{rel}");
    }
}
