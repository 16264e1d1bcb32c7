//! Volumes of overlapping spheres, for the solid volume and porosity of a packing.

use std::f64::consts::PI;

/// Volume of the lens shared by two spheres of radii r1, r2 whose centres are d apart [m^3]
/// (sphere-sphere intersection, e.g. Weisstein, "Sphere-Sphere Intersection"):
/// V = pi (r1 + r2 - d)^2 (d^2 + 2 d (r1 + r2) - 3 (r1 - r2)^2) / (12 d).
/// Zero when the spheres do not overlap; the smaller sphere's volume when one contains the other.
pub fn lens_volume(r1: f64, r2: f64, d: f64) -> f64 {
    if d >= r1 + r2 {
        return 0.0;
    }
    if d <= (r1 - r2).abs() {
        return super::grains::sphere_volume(r1.min(r2));
    }
    let h = r1 + r2 - d;
    PI * h * h * (d * d + 2.0 * d * (r1 + r2) - 3.0 * (r1 - r2).powi(2)) / (12.0 * d)
}

/// Volume of the cap of height h cut from a sphere of radius r by a plane [m^3]:
/// V = pi h^2 (3 r - h) / 3, for 0 <= h <= 2 r.
pub fn cap_volume(r: f64, h: f64) -> f64 {
    let h = h.clamp(0.0, 2.0 * r);
    PI * h * h * (3.0 * r - h) / 3.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lens_of_equal_spheres_is_two_caps() {
        // Two unit spheres 1.2 apart: each loses a cap of height 0.4.
        let lens = lens_volume(1.0, 1.0, 1.2);
        assert!((lens - 2.0 * cap_volume(1.0, 0.4)).abs() < 1e-14, "{lens}");
        assert_eq!(lens_volume(1.0, 1.0, 2.0), 0.0);
    }

    #[test]
    fn lens_of_unequal_spheres_against_monte_carlo_free_hand_value() {
        // r1 = 1, r2 = 0.5, d = 1: caps of heights h1 = (r2^2 - (d - r1)^2 ... ) computed by hand:
        // plane at x = (d^2 + r1^2 - r2^2)/(2d) = 0.875; cap of sphere 1 has h1 = 1 - 0.875 = 0.125,
        // cap of sphere 2 has h2 = r2 - (d - 0.875) = 0.375.
        let v = cap_volume(1.0, 0.125) + cap_volume(0.5, 0.375);
        assert!((lens_volume(1.0, 0.5, 1.0) - v).abs() < 1e-14);
    }
}
