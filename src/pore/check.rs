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
use super::units::NO_UNIT;
use super::{PoreError, PoreUnit};
use crate::dem::volume::{cap_volume, lens_volume};
use crate::dem::WallPlanes;
use crate::par::{Comm, ExactSum};
use rustc_hash::FxHashMap;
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
}

impl VolumeChecks {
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
                "an overlapping pair is not an edge of the triangulation: a point lies in three grains (overlaps beyond about 13 % of a diameter)".into()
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
pub fn solid_volume(owned: usize, all: &[GrainPoint], walls: &WallPlanes) -> ExactSum {
    let mut v = ExactSum::new();
    let d_max = 2.0 * all.iter().map(|g| g.radius).fold(0.0, f64::max);
    if !(d_max > 0.0 && d_max.is_finite()) {
        return v;
    }
    let key = |p: &[f64; 3]| p.map(|x| (x / d_max).floor() as i64);
    let mut grid: FxHashMap<[i64; 3], Vec<u32>> = FxHashMap::default();
    for (j, g) in all.iter().enumerate() {
        grid.entry(key(&g.pos)).or_default().push(j as u32);
    }
    for a in &all[..owned] {
        let r = a.radius;
        v.add(4.0 / 3.0 * PI * r * r * r);
        for w in 0..6 {
            v.add(-cap_volume(r, r - walls.inner_distance(w, &a.pos)));
        }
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
                        let d = ((a.pos[0] - b.pos[0]).powi(2) + (a.pos[1] - b.pos[1]).powi(2) + (a.pos[2] - b.pos[2]).powi(2)).sqrt();
                        if d < r + b.radius {
                            v.add(-lens_volume(r, b.radius, d));
                        }
                    }
                }
            }
        }
    }
    v
}

/// The cell-level figures over all ranks (collective): the box `walls`, this rank's owned cells
/// `cells`, its owned grains (the first `owned` of `all`, then the halo grains) and the number of
/// hidden grains (for the message). The unit-level figures are those of the cells until
/// [`VolumeChecks::add_units`] sets them.
pub fn gather_cells(walls: &WallPlanes, cells: &[CellRec], owned: usize, all: &[GrainPoint], hidden_grains: u64, comm: &Comm) -> VolumeChecks {
    let mut sums = [ExactSum::new(), ExactSum::new(), solid_volume(owned, all, walls)];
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
        hidden_grains,
        ..Default::default()
    }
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
        let v = solid_volume(1, &[a, b], &walls).value();
        assert!((v - expect).abs() < 1e-15, "{v} {expect}");
        // Both owned: the lens once, the second sphere whole.
        let v2 = solid_volume(2, &[a, b], &walls).value();
        assert!((v2 - (expect + sphere)).abs() < 1e-15);
        // The other rank owns b, with a as its halo grain: a's lens is not counted there.
        let v3 = solid_volume(1, &[b, a], &walls).value();
        assert!((v3 - sphere).abs() < 1e-15);
    }
}
