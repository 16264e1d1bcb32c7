//! Cross-checks of the assembly: quantities that two independent routes give, compared at every
//! assembly, with an error when they disagree beyond round-off (docs/method.md §6.9).
//!
//! 1. **Tiling.** The cells tile the box (§4.1), so the sum of their tetrahedron volumes is the box
//!    volume. It is not when a grain centre lies outside the box (the hull is then larger) or when
//!    cells overlap.
//! 2. **Void against solid.** The sum of the cells' void volumes (§4.3) is the box volume less the
//!    solid computed from the grains alone: the sum of the sphere volumes, less the lens of every
//!    overlapping pair (found here by a grid search, not from the triangulation) and the cap of every
//!    grain beyond each wall. The porosities 1 - V_solid / V_box ("from the grains") and
//!    sum V_void / V_box ("from the cells") are the two readings. The two routes are equal in exact
//!    arithmetic whenever every grain is a vertex of the triangulation and every overlapping pair
//!    an edge of it, which holds when no point lies in three spheres (overlaps below about 13 % of
//!    a diameter); they differ for hidden grains (a grain inside another, or larger than the box),
//!    which bring no solid to the cells.
//!    Whatever the two routes say, the porosity must lie in [0, 1]: pairwise lenses and caps count a
//!    point in three grains, or in a grain beyond two walls, twice, which a grain as large as the
//!    box makes absurd in both routes alike.
//! 3. **Units against cells.** The units hold the void of the network cells: the sum of the unit
//!    volumes is the sum of the void volumes of the cells in the network, and the units' cell
//!    counts add up to the number of network cells.
//!
//! Every sum is exact ([`ExactSum`]), so the only differences are the roundings of the terms:
//! measured 0 on the 300-grain tests and the dry packing, 1.1e-16 of the box volume on the dry
//! packing moved by 1e6 m. The tolerance,
//! [`TOLERANCE`] = 1e-9 of the box volume, leaves seven decades of margin for larger packings and
//! still catches a single missing grain of a million (a sphere of a 100-grain-wide box is 5e-7 of
//! it) or one lens of a 0.5 % overlap in a 10 000-grain box.

use super::cells::{CellRec, GrainPoint};
use super::geom;
use super::units::NO_UNIT;
use super::{PoreError, PoreUnit};
use crate::dem::volume::{cap_volume, lens_volume};
use crate::dem::WallPlanes;
use crate::par::{Comm, ExactSum};
use rustc_hash::FxHashMap;
use nalgebra::Vector3;
use std::f64::consts::PI;

/// Largest allowed difference between the two routes of a cross-check, relative to the box volume
/// [-]. See the module doc for why 1e-9.
pub const TOLERANCE: f64 = 1e-9;

/// The two routes of every cross-check, summed over all ranks (identical on every rank).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct VolumeChecks {
    /// Volume of the box the walls enclose [m^3].
    pub box_volume: f64,
    /// Sum of the cells' tetrahedron volumes [m^3].
    pub cell_volume: f64,
    /// Sum of the cells' void volumes [m^3].
    pub void_volume: f64,
    /// Solid volume inside the box from the grains alone: spheres less pairwise lenses and wall
    /// caps [m^3].
    pub solid_volume: f64,
    /// Sum of the void volumes of the cells in the network [m^3].
    pub network_cell_void: f64,
    /// Sum of the unit volumes [m^3].
    pub unit_volume: f64,
    /// Cells in the network, and the sum of the units' cell counts.
    pub network_cells: u64,
    pub unit_cells: u64,
    /// Grains that are no vertex of the triangulation.
    pub hidden_grains: u64,
    /// The void volume that pairwise lenses count too much: the volume of points in three grains
    /// ([`solid_volume`]) [m^3]. The cells' void volumes are too large, and both porosities too
    /// high, by this much (plus [`Self::wall_lens`]).
    pub triple_overlap: f64,
    /// The part of the lenses beyond a wall, which the caps count a second time [m^3].
    pub wall_lens: f64,
    /// The smallest triple of grain ids with a common point, if any (for the message).
    pub first_triple: Option<[u64; 3]>,
}

impl VolumeChecks {
    /// The void that pairwise overlaps count too much, triple overlaps plus lenses beyond walls
    /// [m^3].
    pub fn overlap_excess(&self) -> f64 {
        self.triple_overlap + self.wall_lens
    }

    /// 1 - V_solid / V_box [-].
    pub fn porosity_from_grains(&self) -> f64 {
        1.0 - self.solid_volume / self.box_volume
    }

    /// sum V_void / V_box [-].
    pub fn porosity_from_cells(&self) -> f64 {
        self.void_volume / self.box_volume
    }

    /// The differences of the three volume checks (tiling, void against solid, units against
    /// cells), each relative to the box volume [-].
    pub fn differences(&self) -> [f64; 3] {
        let b = self.box_volume;
        [
            (self.cell_volume - b).abs() / b,
            (self.void_volume - (b - self.solid_volume)).abs() / b,
            (self.unit_volume - self.network_cell_void).abs() / b,
        ]
    }

    /// The largest of [`Self::differences`] [-].
    pub fn max_difference(&self) -> f64 {
        self.differences().into_iter().fold(0.0, f64::max)
    }

    /// Checks the cell-level routes (tiling, void against solid) against `tolerance` (relative to
    /// the box volume); an error that names the check, both values and the likely causes.
    pub fn verify_cells(&self, tolerance: f64) -> Result<(), PoreError> {
        let d = self.differences();
        let b = self.box_volume;
        let fail = |what: &'static str, first: f64, second: f64, rel: f64, hint: String| {
            Err(PoreError::CrossCheck { what, first, second, rel, tolerance, hint })
        };
        if !(d[0] <= tolerance) {
            return fail(
                "the cells' tetrahedron volumes against the box volume",
                self.cell_volume,
                b,
                d[0],
                "the cells must tile the box; a grain centre outside the box makes the triangulation's hull larger".into(),
            );
        }
        if !(d[1] <= tolerance) {
            let hidden = if self.hidden_grains > 0 {
                format!("{} grains are hidden in the triangulation (a grain inside another, or larger than the box) and bring no solid to the cells", self.hidden_grains)
            } else {
                match self.first_triple {
                    Some([a, b, c]) => format!(
                        "an overlapping pair is not an edge of the triangulation: a point lies in three grains (grains {a}, {b} and {c} have a common point), \
                         overlaps beyond about 13 % of a diameter, where pairwise lenses no longer give the solid volume (docs/method.md §4.3)"
                    ),
                    None => "an overlapping pair is not an edge of the triangulation, though no three grains share a point: a pair overlapping by far more than \
                             a contact does (a grain nearly inside another), or grains beyond two walls at a corner of the box (docs/method.md §4.3)"
                        .into(),
                }
            };
            return fail(
                "the cells' void volume against the box volume less the grains' solid volume",
                self.void_volume,
                b - self.solid_volume,
                d[1],
                format!("porosity {:.9} from the cells, {:.9} from the grains; {hidden}", self.porosity_from_cells(), self.porosity_from_grains()),
            );
        }
        let phi = self.porosity_from_cells();
        if !(0.0..=1.0).contains(&phi) {
            return fail(
                "the porosity of the cells against the range [0, 1]",
                phi,
                if phi < 0.0 { 0.0 } else { 1.0 },
                f64::INFINITY,
                "the pairwise lens and cap volumes count a point in three grains, or a grain beyond two walls, twice; \
                 is a grain as large as the box, or are the overlaps far beyond contact?"
                    .into(),
            );
        }
        Ok(())
    }

    /// Checks the unit-level route (units against their cells) against `tolerance`.
    pub fn verify_units(&self, tolerance: f64) -> Result<(), PoreError> {
        let d = self.differences();
        if self.unit_cells != self.network_cells {
            return Err(PoreError::CrossCheck {
                what: "the units' cell counts against the network cells",
                first: self.unit_cells as f64,
                second: self.network_cells as f64,
                rel: f64::INFINITY,
                tolerance: 0.0,
                hint: "every network cell belongs to one unit (an internal error of the merge)".into(),
            });
        }
        if !(d[2] <= tolerance) {
            return Err(PoreError::CrossCheck {
                what: "the units' void volume against the void volume of their cells",
                first: self.unit_volume,
                second: self.network_cell_void,
                rel: d[2],
                tolerance,
                hint: "a unit's volume is the sum of its cells' (an internal error of the assembly)".into(),
            });
        }
        Ok(())
    }

    /// Both [`Self::verify_cells`] and [`Self::verify_units`].
    pub fn verify(&self, tolerance: f64) -> Result<(), PoreError> {
        self.verify_cells(tolerance)?;
        self.verify_units(tolerance)
    }
}

/// The solid volume [m^3] inside the box `walls` of the first `owned` grains of `all` (this rank's
/// grains, followed by the halo grains of the neighbour ranks), exactly summed: each sphere, less
/// its cap beyond each wall, less the lens it shares with every grain of higher id it overlaps
/// (so that a pair across two ranks counts once). The overlapping pairs are found on a grid of
/// cells one largest diameter wide, independently of the triangulation. Every partner of an owned
/// grain must be in `all`: the triangulation halo (at least one largest diameter) ensures it.
///
/// The second sum is what pairwise lenses and caps miss (docs/method.md §4.3): a point in three
/// grains, or in a lens beyond a wall, is subtracted once too often, so the solid is too small
/// (and the cells' void too large) by the volume of those regions. It adds the volume of every
/// triple intersection of grains with a common point ([`balls_meet`]; volume by
/// [`geom::triple_ball_volume`]) and, for every overlapping pair that crosses a wall, the part of
/// its lens beyond the wall ([`geom::lens_beyond_plane`]), which the two caps count again. Points
/// in four grains are counted in several triples, so the sum is an upper estimate there.
///
/// The third value is the triple of grain ids (sorted, the smallest such triple) of the first
/// three grains with a common point, if any.
pub fn solid_volume(owned: usize, all: &[GrainPoint], walls: &WallPlanes) -> (ExactSum, [ExactSum; 2], Option<[u64; 3]>) {
    let mut v = ExactSum::new();
    let mut bound = [ExactSum::new(), ExactSum::new()];
    let mut first: Option<[u64; 3]> = None;
    let d_max = 2.0 * all.iter().map(|g| g.radius).fold(0.0, f64::max);
    if !(d_max > 0.0 && d_max.is_finite()) {
        return (v, bound, first);
    }
    let key = |p: &[f64; 3]| p.map(|x| (x / d_max).floor() as i64);
    let mut grid: FxHashMap<[i64; 3], Vec<u32>> = FxHashMap::default();
    for (j, g) in all.iter().enumerate() {
        grid.entry(key(&g.pos)).or_default().push(j as u32);
    }
    let dist = |a: &GrainPoint, b: &GrainPoint| ((a.pos[0] - b.pos[0]).powi(2) + (a.pos[1] - b.pos[1]).powi(2) + (a.pos[2] - b.pos[2]).powi(2)).sqrt();
    let caps = |g: &GrainPoint| -> [f64; 6] { std::array::from_fn(|w| cap_volume(g.radius, g.radius - walls.inner_distance(w, &g.pos))) };
    // Partners of higher id that overlap an owned grain.
    let mut partners: Vec<usize> = Vec::new();
    for a in &all[..owned] {
        let r = a.radius;
        v.add(4.0 / 3.0 * PI * r * r * r);
        let cap_a = caps(a);
        for c in cap_a {
            v.add(-c);
        }
        partners.clear();
        let k = key(&a.pos);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let Some(list) = grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]) else { continue };
                    for &j in list {
                        let b = &all[j as usize];
                        if b.id <= a.id {
                            continue;
                        }
                        let d = dist(a, b);
                        if d < r + b.radius {
                            let lens = lens_volume(r, b.radius, d);
                            v.add(-lens);
                            partners.push(j as usize);
                        }
                    }
                }
            }
        }
        for (x, &j) in partners.iter().enumerate() {
            let b = &all[j];
            let cap_b = caps(b);
            for w in 0..6 {
                if cap_a[w] > 0.0 && cap_b[w] > 0.0 {
                    let (da, db) = (walls.inner_distance(w, &a.pos), walls.inner_distance(w, &b.pos));
                    let dpar = (dist(a, b).powi(2) - (da - db).powi(2)).max(0.0).sqrt();
                    bound[1].add(geom::lens_beyond_plane(a.radius, b.radius, da, db, dpar));
                }
            }
            for &l in &partners[x + 1..] {
                let c = &all[l];
                let d_bc = dist(b, c);
                if d_bc < b.radius + c.radius && balls_meet([a, b, c]) {
                    let p = [a, b, c].map(|g| Vector3::from(g.pos));
                    bound[0].add(geom::triple_ball_volume(&p, &[a.radius, b.radius, c.radius]));
                    let mut ids = [a.id, b.id, c.id];
                    ids.sort_unstable();
                    first = Some(first.map_or(ids, |f| f.min(ids)));
                }
            }
        }
    }
    (v, bound, first)
}

/// Whether three pairwise overlapping balls have a common point. Their intersection is convex and
/// symmetric about the plane of the centres, so it meets that plane: the question is whether the
/// three discs there (same centres and radii) meet. If they do, the common region is bounded by
/// arcs of one circle (a disc inside the other two, whose centre is then common) or of several,
/// whose corners are intersection points of two circles lying in the third disc. So the discs meet
/// iff one of the three centres or of the (up to six) pairwise circle intersections lies in all
/// three (relative slack 1e-12 on the squared radii).
pub fn balls_meet(g: [&GrainPoint; 3]) -> bool {
    let p = g.map(|x| Vector3::from(x.pos));
    let r = g.map(|x| x.radius);
    let inside = |q: &Vector3<f64>| (0..3).all(|k| (q - p[k]).norm_squared() <= r[k] * r[k] * (1.0 + 1e-12));
    if p.iter().any(|c| inside(c)) {
        return true;
    }
    let n = (p[1] - p[0]).cross(&(p[2] - p[0]));
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let e = p[j] - p[i];
        let d = e.norm();
        if d == 0.0 {
            continue;
        }
        let u = e / d;
        // Distance from i to the radical plane, and the circle's radius there.
        let a = (d * d + r[i] * r[i] - r[j] * r[j]) / (2.0 * d);
        let h2 = r[i] * r[i] - a * a;
        if h2 < 0.0 {
            continue;
        }
        let m = p[i] + u * a;
        // In the plane of the centres, perpendicular to the pair's axis (any direction when collinear).
        let w = n.cross(&u);
        let w = if w.norm_squared() > 0.0 {
            w.normalize()
        } else {
            let t = if u.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
            u.cross(&t).normalize()
        };
        let h = h2.sqrt();
        if inside(&(m + w * h)) || inside(&(m - w * h)) {
            return true;
        }
    }
    false
}

/// The cell-level figures over all ranks (collective): the box `walls`, this rank's owned cells
/// `cells`, its owned grains (the first `owned` of `all`, then the halo grains) and the number of
/// hidden grains (for the message). The unit-level figures are those of the cells until
/// [`VolumeChecks::add_units`] sets them.
pub fn gather_cells(walls: &WallPlanes, cells: &[CellRec], owned: usize, all: &[GrainPoint], hidden_grains: u64, comm: &Comm) -> VolumeChecks {
    let (solid, [triple, wall], first) = solid_volume(owned, all, walls);
    let mut sums = [ExactSum::new(), ExactSum::new(), solid, triple, wall];
    for c in cells {
        sums[0].add(c.tet_volume);
        sums[1].add(c.void_volume);
    }
    comm.sum_exact(&mut sums);
    VolumeChecks {
        box_volume: walls.volume(),
        cell_volume: sums[0].value(),
        void_volume: sums[1].value(),
        solid_volume: sums[2].value(),
        triple_overlap: sums[3].value(),
        wall_lens: sums[4].value(),
        hidden_grains,
        first_triple: if sums[3].value() > 0.0 { smallest_triple(first, comm) } else { None },
        ..Default::default()
    }
}

/// The lexicographically smallest of the ranks' triples (collective).
fn smallest_triple(mine: Option<[u64; 3]>, comm: &Comm) -> Option<[u64; 3]> {
    let m = mine.unwrap_or([u64::MAX; 3]);
    let mut out = [u64::MAX; 3];
    for k in 0..3 {
        let candidate = if m[..k] == out[..k] { m[k] } else { u64::MAX };
        out[k] = comm.min_u64(candidate);
    }
    (out[0] != u64::MAX).then_some(out)
}

impl VolumeChecks {
    /// Sets the unit-level figures (collective): this rank's owned cells `cells` with their units
    /// `cell_units` ([`NO_UNIT`] outside the network) and its owned units `units`.
    pub fn add_units(&mut self, cells: &[CellRec], cell_units: &[u64], units: &[PoreUnit], comm: &Comm) {
        let mut sums = [ExactSum::new(), ExactSum::new()];
        let mut counts = [0u64, 0u64];
        for (c, &u) in cells.iter().zip(cell_units) {
            if u != NO_UNIT {
                sums[0].add(c.void_volume);
                counts[0] += 1;
            }
        }
        for u in units {
            sums[1].add(u.volume);
            counts[1] += u.cells as u64;
        }
        comm.sum_exact(&mut sums);
        comm.sum_u64_in_place(&mut counts);
        self.network_cell_void = sums[0].value();
        self.unit_volume = sums[1].value();
        self.network_cells = counts[0];
        self.unit_cells = counts[1];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn consistent() -> VolumeChecks {
        VolumeChecks {
            box_volume: 1e-6,
            cell_volume: 1e-6,
            void_volume: 0.4e-6,
            solid_volume: 0.6e-6,
            network_cell_void: 0.4e-6,
            unit_volume: 0.4e-6,
            network_cells: 100,
            unit_cells: 100,
            hidden_grains: 0,
            triple_overlap: 0.0,
            wall_lens: 0.0,
            first_triple: None,
        }
    }

    #[test]
    fn consistent_figures_pass_and_each_corruption_fails_with_its_message() {
        let ok = consistent();
        assert!(ok.verify(TOLERANCE).is_ok());
        assert!((ok.porosity_from_cells() - 0.4).abs() < 1e-15 && (ok.porosity_from_grains() - 0.4).abs() < 1e-15);
        // Round-off passes: 1e-13 of the box on each route.
        let near = VolumeChecks { cell_volume: 1e-6 * (1.0 + 1e-13), void_volume: 0.4e-6 + 1e-19, ..ok };
        assert!(near.verify(TOLERANCE).is_ok());
        let cases: [(VolumeChecks, &str); 5] = [
            (VolumeChecks { cell_volume: 1.2e-6, ..ok }, "tetrahedron volumes against the box volume"),
            (VolumeChecks { void_volume: 0.41e-6, ..ok }, "less the grains' solid volume"),
            (VolumeChecks { void_volume: 0.41e-6, hidden_grains: 3, ..ok }, "3 grains are hidden"),
            (VolumeChecks { unit_volume: 0.39e-6, ..ok }, "units' void volume against"),
            (VolumeChecks { unit_cells: 99, ..ok }, "cell counts"),
        ];
        for (bad, msg) in cases {
            let e = bad.verify(TOLERANCE).unwrap_err().to_string();
            assert!(e.contains(msg) && e.contains("cross-check failed"), "{e}");
        }
        let e = VolumeChecks { void_volume: -0.1e-6, solid_volume: 1.1e-6, ..ok }.verify(TOLERANCE).unwrap_err().to_string();
        assert!(e.contains("range [0, 1]"), "{e}");
        // A non-finite figure never passes.
        assert!(VolumeChecks { void_volume: f64::NAN, ..ok }.verify(TOLERANCE).is_err());
    }

    #[test]
    fn solid_volume_of_a_pair_and_a_wall_cap_by_hand() {
        // Two unit spheres 1.5 apart (a lens), the first 0.5 from the x_min wall (a cap of height
        // 0.5), the second on another rank (a halo grain of higher id).
        let walls = WallPlanes([0.0, 10.0, -5.0, 5.0, -5.0, 5.0]);
        let a = GrainPoint { id: 0, pos: [0.5, 0.0, 0.0], radius: 1.0 };
        let b = GrainPoint { id: 1, pos: [2.0, 0.0, 0.0], radius: 1.0 };
        let sphere = 4.0 / 3.0 * PI;
        let expect = sphere - cap_volume(1.0, 0.5) - lens_volume(1.0, 1.0, 1.5);
        let v = solid_volume(1, &[a, b], &walls).0.value();
        assert!((v - expect).abs() < 1e-15, "{v} {expect}");
        // Both owned: the lens once, the second sphere whole.
        let v2 = solid_volume(2, &[a, b], &walls).0.value();
        assert!((v2 - (expect + sphere)).abs() < 1e-15);
        // The other rank owns b, with a as its halo grain: a's lens is not counted there.
        let v3 = solid_volume(1, &[b, a], &walls).0.value();
        assert!((v3 - sphere).abs() < 1e-15);
    }

    #[test]
    fn three_balls_meet_exactly_when_the_circumradius_fits() {
        // Equal balls at the corners of an equilateral triangle of side 1: pairwise overlapping for
        // r > 0.5, with a common point iff r >= 1/sqrt(3) (the circumcentre).
        let at = |r: f64| {
            let h = 3f64.sqrt() / 2.0;
            [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, h, 0.0]].map(|pos| GrainPoint { id: 0, pos, radius: r })
        };
        let rc = 1.0 / 3f64.sqrt();
        let g = at(rc * 1.001);
        assert!(balls_meet([&g[0], &g[1], &g[2]]));
        let g = at(rc * 0.999);
        assert!(!balls_meet([&g[0], &g[1], &g[2]]));
        // A small ball inside the lens of two large ones.
        let a = GrainPoint { id: 0, pos: [0.0, 0.0, 0.0], radius: 1.0 };
        let b = GrainPoint { id: 1, pos: [1.0, 0.0, 0.0], radius: 1.0 };
        let c = GrainPoint { id: 2, pos: [0.5, 0.1, 0.0], radius: 0.05 };
        assert!(balls_meet([&a, &b, &c]));
        // Collinear: the outer two overlap the middle one but not each other's lens.
        let c = GrainPoint { id: 2, pos: [1.9, 0.0, 0.0], radius: 0.5 };
        assert!(!balls_meet([&a, &b, &c]));
        let c = GrainPoint { id: 2, pos: [1.4, 0.0, 0.0], radius: 0.5 };
        assert!(balls_meet([&a, &b, &c]));
    }

    #[test]
    fn the_overlap_excess_is_the_triple_volume_and_zero_without_triples() {
        let walls = WallPlanes([-5.0, 5.0, -5.0, 5.0, -5.0, 5.0]);
        let h = 3f64.sqrt() / 2.0;
        let make = |r: f64| [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, h, 0.0]].iter().enumerate().map(|(i, &pos)| GrainPoint { id: i as u64, pos, radius: r }).collect::<Vec<_>>();
        // Pairwise overlaps without a common point: nothing.
        assert_eq!(solid_volume(3, &make(0.55), &walls).1[0].value(), 0.0);
        // Large overlaps: the triple volume, against a count on a midpoint grid.
        let g = make(0.7);
        let bound = solid_volume(3, &g, &walls).1[0].value();
        let n = 120;
        let (lo, hi) = ([-0.7, -0.7, -0.7], [1.7, 1.6, 0.7]);
        let step: Vec<f64> = (0..3).map(|k| (hi[k] - lo[k]) / n as f64).collect();
        let mut count = 0u64;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let q = [lo[0] + (i as f64 + 0.5) * step[0], lo[1] + (j as f64 + 0.5) * step[1], lo[2] + (k as f64 + 0.5) * step[2]];
                    let inn = |p: &[f64; 3]| (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2) + (q[2] - p[2]).powi(2) < 0.49;
                    count += g.iter().all(|x| inn(&x.pos)) as u64;
                }
            }
        }
        let triple = count as f64 * step[0] * step[1] * step[2];
        assert!(triple > 0.0 && (bound - triple).abs() < 0.02 * triple, "computed {bound} grid {triple}");
    }
}
