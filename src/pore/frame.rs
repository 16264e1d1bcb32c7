//! The frame the assembly computes in: coordinates relative to the box, so that a packing gives the
//! same cells, units, throats and flow wherever a user puts it (docs/method.md §3.7).
//!
//! **Why.** The triangulation lifts every point to |x|^2 - w, with w = R^2 its weight. Far from the
//! origin |x|^2 swamps w: at 1e6 m, |x|^2 = 1e12 m^2 has a spacing of 1.2e-4 m^2, against
//! w = 4e-8 m^2 for a grain of radius 2e-4 m, so the weights vanish from the power test and the
//! triangulation is that of other points (measured on the dry packing moved by 1e6 m: 439 cells
//! instead of 22 496, 2963 of its 3000 grains hidden, a porosity of 0.99 from the cells). Power
//! centres, slab coordinates and the orthosphere certificate lose digits the same way.
//!
//! **The frame.** With s the smallest power of two at least the box's largest extent and lo the
//! box's lower corner, the origin of the frame is o_a = floor(lo_a / s) s on each axis where the box
//! lies at least 4 s from the origin (|lo_a| >= 4 s), and o_a = 0 where it is near it (its
//! coordinates are then already of the order of its size, and are used as they are). Every
//! coordinate enters the assembly as x - o, and that subtraction is exact for every point x of the
//! box: o is a multiple of s, hence of ulp(x), and 0 <= x - o < 2 s <= |x|, so x - o is a multiple
//! of ulp(x) no larger than |x| (Sterbenz's lemma in effect). The only rounding of a translated
//! packing is thus the rounding of its user coordinates themselves: a translation by a multiple of
//! s that is exact on the input (for example by a whole number of metres, for a box under 1 m with
//! coordinates on a grid of 2^-33 m below 2^20 m) gives bit-identical results; any other gives the
//! results of the packing with its coordinates rounded (docs/method.md §3.7 says how close).
//!
//! **Outputs** stay in user coordinates: [`super::Assembly::origin`] holds o, and the writers add it
//! back (unit positions, cell vertices). Lengths, volumes, areas and radii are the same in both.
//!
//! Not for: the DEM, which integrates in user coordinates (a far-away packing resolves its motion
//! only to ulp(|x|), 1.2e-10 m at 1e6 m).

use super::cells::GrainPoint;
use crate::dem::WallPlanes;
use crate::par::slab::Slabs;

/// A translation of the user coordinates to the assembly's coordinates: x_frame = x_user - origin.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Frame {
    /// Origin of the frame in user coordinates \[m\].
    pub origin: [f64; 3],
}

/// The smallest power of two at least `e` (1 for a non-positive or non-finite `e`).
fn pow2_at_least(e: f64) -> f64 {
    if !(e.is_finite() && e > 0.0) {
        return 1.0;
    }
    // The exponent of e, exactly: e = m 2^k with m in [1, 2).
    let k = e.log2().floor() as i32;
    let mut s = 2f64.powi(k);
    while s < e {
        s *= 2.0;
    }
    while s * 0.5 >= e {
        s *= 0.5;
    }
    s
}

impl Frame {
    /// The frame of the box `walls` (module doc): on each axis, its lower corner rounded down to a
    /// multiple of the smallest power of two s at least its largest extent, or 0 when the corner lies
    /// within 4 s of the origin. The identity for a box that is not finite.
    pub fn of_box(walls: &WallPlanes) -> Self {
        let lo = walls.lo();
        let extent = (0..3).map(|a| walls.extent(a)).fold(0.0, f64::max);
        if !(lo.iter().all(|x| x.is_finite()) && extent.is_finite()) {
            return Self::default();
        }
        let s = pow2_at_least(extent);
        Self { origin: lo.map(|x| if x.abs() < 4.0 * s { 0.0 } else { (x / s).floor() * s }) }
    }

    /// A point in frame coordinates \[m\].
    pub fn point(&self, x: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|a| x[a] - self.origin[a])
    }

    /// A point in user coordinates \[m\] (a zero origin leaves the bits alone, -0.0 included).
    pub fn to_user(&self, x: &[f64; 3]) -> [f64; 3] {
        std::array::from_fn(|a| if self.origin[a] == 0.0 { x[a] } else { x[a] + self.origin[a] })
    }

    /// The wall planes in frame coordinates.
    pub fn walls(&self, w: &WallPlanes) -> WallPlanes {
        WallPlanes(std::array::from_fn(|k| w.0[k] - self.origin[k / 2]))
    }

    /// The slabs in frame coordinates (the open outer bounds stay infinite).
    pub fn slabs(&self, s: &Slabs) -> Slabs {
        Slabs { axis: s.axis, bounds: s.bounds.iter().map(|&b| b - self.origin[s.axis]).collect() }
    }

    /// Grains in frame coordinates.
    pub fn grains(&self, g: &[GrainPoint]) -> Vec<GrainPoint> {
        g.iter().map(|p| GrainPoint { pos: self.point(&p.pos), ..*p }).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// The rounding error of a - b (Knuth's TwoSum): zero when the subtraction is exact.
    fn sub_error(a: f64, b: f64) -> f64 {
        let s = a - b;
        let bb = s - a;
        (a - (s - bb)) + (-b - bb)
    }

    #[test]
    fn powers_of_two() {
        assert_eq!(pow2_at_least(1.0), 1.0);
        assert_eq!(pow2_at_least(0.01), 1.0 / 64.0);
        assert_eq!(pow2_at_least(1.0 / 64.0), 1.0 / 64.0);
        assert_eq!(pow2_at_least(1.4e-3), 1.0 / 512.0);
        assert_eq!(pow2_at_least(3.0), 4.0);
        assert_eq!(pow2_at_least(0.0), 1.0);
    }

    #[test]
    fn a_box_near_the_origin_is_not_shifted() {
        let f = Frame::of_box(&WallPlanes::of_box([0.0, 1.2e-3, 0.0], [0.01, 0.0088, 0.01]));
        assert_eq!(f.origin, [0.0; 3]);
        let f = Frame::of_box(&WallPlanes::of_box([1e6, -1e6, 1e3], [0.01, 0.01, 0.01]));
        assert_eq!(f.origin, [1e6, -1e6, 1e3]);
        // 0.1 m = 6.4 s (s = 1/64 m): rounded down to 6 s.
        let f = Frame::of_box(&WallPlanes::of_box([0.1, -0.1, 0.05], [0.01, 0.01, 0.01]));
        assert_eq!(f.origin, [0.09375, -0.109375, 0.0]);
    }

    #[test]
    fn the_shift_is_exact_for_every_point_of_the_box() {
        // Random boxes at random places (near the origin, across it, far away, negative) and random
        // points in them: x - o has no rounding error, so x - o + o gives x back.
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for _ in 0..20_000 {
            let size: f64 = 10f64.powf(rng.gen_range(-5.0..1.0));
            let place = match rng.gen_range(0..4) {
                0 => rng.gen_range(-3.0..3.0) * size,
                1 => 10f64.powf(rng.gen_range(-3.0..7.0)),
                2 => -(10f64.powf(rng.gen_range(-3.0..7.0))),
                _ => 0.0,
            };
            let w = WallPlanes::of_box([place, -place, 0.5 * place], [size, 0.7 * size, 0.3 * size]);
            let f = Frame::of_box(&w);
            for _ in 0..4 {
                let x: [f64; 3] = std::array::from_fn(|a| w.0[2 * a] + rng.gen::<f64>() * w.extent(a));
                for a in 0..3 {
                    assert_eq!(sub_error(x[a], f.origin[a]), 0.0, "x {} o {} size {size}", x[a], f.origin[a]);
                    let r = x[a] - f.origin[a];
                    assert!(f.origin[a] == 0.0 || (r >= 0.0 && r <= 2.0 * pow2_at_least(size)), "{r}");
                }
                assert_eq!(f.to_user(&f.point(&x)), x);
            }
            for k in 0..6 {
                assert_eq!(sub_error(w.0[k], f.origin[k / 2]), 0.0);
            }
        }
    }
}
