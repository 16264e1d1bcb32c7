//! The forces the fluids exert on the grains and the walls (issue 14; docs/method.md §12).
//!
//! **Model.** The pressure in a pore unit is uniform (the pore finite-volume model), so the force
//! the fluid of cell c exerts on the part of grain j's surface inside c is -p_c times the vector
//! area of that spherical patch. The patch and the flat sections of the ball by the cell's facets
//! through j's centre bound the region ball ∩ cell, whose vector area is zero; so the patch's
//! vector area is minus that of the sections, and
//!
//!   F_{j,c} = p_c Σ_{facets f of c through j} A^s_{f,j} n_{f,c},
//!
//! with A^s_{f,j} the area of grain j's section in facet f and n_{f,c} the unit normal of f
//! pointing out of c. Summed over the cells around a grain, each facet enters twice with opposite
//! normals: F_j = Σ_f A^s_{f,j} (p_c - p_c') n_{f,c}, zero for a uniform pressure (to round-off).
//!
//! The pressure force alone does not carry the whole pressure drop of a flow: the drop across a
//! throat also pushes on the fluid in the throat, A^w_f (p_c - p_c') n_f, which the fluid passes to
//! the solid walls of the throat as viscous shear (Chareyre et al. 2012, Transp. Porous Media 94,
//! 595). That drag is split among the facet's grains in proportion to the same section weights.
//! Together the two parts give each facet's whole area A_f = A^s_f + A^w_f to its grains, and the
//! sum over all cells of p_c Σ_f A_f n_{f,c} telescopes to the box boundary: the forces on the
//! grains and on the walls balance the pressure drop times the section exactly (in exact
//! arithmetic; to round-off here).
//!
//! **Which pressure.** Water pressure in saturated units, the air pressure in drained ones, and in
//! a unit with an interface the saturation-weighted mean s p_w + (1 - s) p_a: the wetted fraction
//! of the unit's surface sees the water, the rest the air (the caller decides, see
//! [`unit_pressure`]).
//!
//! **Sections.** A facet's solid area A^s_f = A_f - A^w_f uses the exact fluid area of the cell
//! geometry (`CellRec::fluid_area`); it is split among the facet's grains in proportion to their
//! sectors r^2 theta / 2 (theta the facet's angle at the grain), which are the sections themselves
//! when the grains do not overlap. A facet with no grain vertex (on the box hull, or between wall
//! vertices) gives its force to the walls its vertices lie on.

use crate::flow::UnitPhase;
use crate::pore::cells::{IdSpace, PointSet};
use crate::pore::geom::{facet_angles, triangle_area};
use crate::pore::cells::CellRec;
use nalgebra::Vector3;
use rustc_hash::FxHashMap;
use thiserror::Error;

/// Values per grain in [`FluidForces::grains`]: the pressure part (x, y, z) and the throat drag
/// part (x, y, z) \[N\], then the estimates of the stiffness \[N/m\] and of the drag coefficient
/// \[N s/m\] the fluid adds (§12.5).
pub const PER_GRAIN: usize = 8;

/// One rank's partial fluid forces over the cells it was given.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FluidForces {
    /// Per grain id, ascending: pressure part and throat drag part \[N\].
    pub grains: Vec<(u64, [f64; PER_GRAIN])>,
    /// Per wall (x_min, ..., z_max): the force on it \[N\].
    pub walls: [[f64; 3]; 6],
    /// The part of `walls` from the box hull's facets in each wall's plane: the traction of the
    /// fluid on the wall's open area \[N\] (at a pressure reservoir, the reservoir's push).
    pub hull: [[f64; 3]; 6],
}

#[derive(Debug, Clone, Error, PartialEq)]
pub enum ForceError {
    #[error("fluid forces: vertex {gid} of a cell is not among this rank's points (the halo is too thin)")]
    MissingPoint { gid: u64 },
}

/// The pressure the fluids exert in a unit \[Pa\]: the water pressure `p_w` when saturated, the air
/// pressure `p_a` when drained, s p_w + (1 - s) p_a with an interface.
pub fn unit_pressure(phase: UnitPhase, saturation: f64, p_w: f64, p_a: f64) -> f64 {
    match phase {
        UnitPhase::Saturated => p_w,
        UnitPhase::Drained => p_a,
        UnitPhase::Interface => {
            let s = saturation.clamp(0.0, 1.0);
            s * p_w + (1.0 - s) * p_a
        }
    }
}

/// The compliance of a unit's pressure against a change of its void volume at fixed water
/// \[Pa/m^3\], as felt by the grains: s^2 / (V ds/dp) with an interface (the unit's pc(s) law), 0
/// when saturated (incompressible water answers through the flow, a drag, not a stiffness) or
/// drained.
pub fn unit_compliance(phase: UnitPhase, saturation: f64, volume: f64, ds_dp: f64) -> f64 {
    if phase != UnitPhase::Interface || !(volume > 0.0) || !(ds_dp > 0.0) {
        return 0.0;
    }
    let s = saturation.clamp(0.0, 1.0);
    s * s / (volume * ds_dp)
}

/// One cell for [`on_cells`]: the cell, its unit's id, the unit's pressure \[Pa\],
/// [`unit_compliance`] \[Pa/m^3\] and flow resistance 1 / (sum of its throats' conductances)
/// \[Pa s/m^3\] (0 = none).
pub type CellLoad<'a> = (&'a CellRec, u64, f64, f64, f64);

/// The partial forces of the fluid in `cells` on the grains and walls, with the vertex positions
/// from `points` (this rank's points, sorted by id). Every cell of a unit must come from the same
/// rank (the unit's owner: the stiffness and drag estimates need the unit whole).
///
/// The estimates (§12.5): the force of unit u on grain j is p_u a_{j,u}, with a_{j,u} the sum of
/// the weighted facet area vectors A_f w_j n_f of u's cells at j (facets between two cells of u
/// cancel); by virtual work, moving j by dx changes u's void by -a_{j,u}·dx. A unit with
/// compliance K_u then adds the stiffness K_u a a^T, one with resistance R_u the drag R_u a a^T,
/// and over all the unit's grains the blocks K_u a_j a_k^T and R_u a_j a_k^T. The grain's estimates
/// are the block row sums Σ_u K_u |a_{j,u}| S_u and Σ_u R_u |a_{j,u}| S_u, with S_u = Σ_k |a_{k,u}|
/// over u's grains: a diagonal D with D ⪰ C for the whole matrix C (block Gershgorin), so a scheme
/// implicit in D is stable for every mode of C, the collective squeeze of a unit by all its grains
/// too (the trace Σ_u R_u |a_{j,u}|^2 bounds one grain's own block only, and fell short of that
/// squeeze by up to the number of the unit's grains).
pub fn on_cells<'a>(cells: impl Iterator<Item = CellLoad<'a>>, points: &PointSet, ids: IdSpace) -> Result<FluidForces, ForceError> {
    let pos = |gid: u64| -> Result<Vector3<f64>, ForceError> {
        let k = points.gid.binary_search(&gid).map_err(|_| ForceError::MissingPoint { gid })?;
        Ok(Vector3::from(points.pos[k]))
    };
    let mut grains: FxHashMap<u64, [f64; PER_GRAIN]> = FxHashMap::default();
    let mut walls = [[0.0; 3]; 6];
    let mut hull = [[0.0; 3]; 6];
    // Per (grain, unit): a_{j,u} [m^2] and the unit's compliance and resistance.
    let mut area_vectors: FxHashMap<(u64, u64), ([f64; 3], f64, f64)> = FxHashMap::default();
    for (c, unit, p, compliance, resistance) in cells {
        if p == 0.0 && compliance == 0.0 && resistance == 0.0 {
            continue;
        }
        let estimate = compliance > 0.0 || resistance > 0.0;
        let x: [Vector3<f64>; 4] = [pos(c.key[0])?, pos(c.key[1])?, pos(c.key[2])?, pos(c.key[3])?];
        for i in 0..4 {
            // The facet opposite vertex i, its vertices in ascending id (the order the cell on the
            // other side uses too, so both compute the same areas and opposite normals).
            let v: [usize; 3] = match i {
                0 => [1, 2, 3],
                1 => [0, 2, 3],
                2 => [0, 1, 3],
                _ => [0, 1, 2],
            };
            let xf = [x[v[0]], x[v[1]], x[v[2]]];
            let cross = (xf[1] - xf[0]).cross(&(xf[2] - xf[0]));
            let norm = cross.norm();
            if norm == 0.0 {
                continue;
            }
            let mut n = cross / norm;
            if n.dot(&(x[i] - xf[0])) > 0.0 {
                n = -n;
            }
            let area = triangle_area(&xf);
            let fluid = c.fluid_area[i].clamp(0.0, area);
            let solid = area - fluid;
            let theta = facet_angles(&xf[0], &xf[1], &xf[2]);
            let r = [c.radius[v[0]], c.radius[v[1]], c.radius[v[2]]];
            let s: [f64; 3] = std::array::from_fn(|k| 0.5 * r[k] * r[k] * theta[k]);
            let total: f64 = s.iter().sum();
            if total > 0.0 {
                for k in 0..3 {
                    if s[k] == 0.0 {
                        continue;
                    }
                    let w = s[k] / total;
                    let e = grains.entry(c.key[v[k]]).or_insert([0.0; PER_GRAIN]);
                    for a in 0..3 {
                        e[a] += p * solid * w * n[a];
                        e[3 + a] += p * fluid * w * n[a];
                    }
                    if estimate {
                        let av = area_vectors.entry((c.key[v[k]], unit)).or_insert(([0.0; 3], compliance, resistance));
                        for a in 0..3 {
                            av.0[a] += area * w * n[a];
                        }
                    }
                }
                continue;
            }
            // No grain: a facet in a wall's plane pushes on that wall; any other (between wall
            // vertices of different walls) is shared by the walls its vertices lie on.
            let key = [c.key[v[0]], c.key[v[1]], c.key[v[2]]];
            let plane = ids.facet_walls(&key);
            if let Some(w) = plane.iter().next() {
                for a in 0..3 {
                    walls[w][a] += p * area * n[a];
                    hull[w][a] += p * area * n[a];
                }
                continue;
            }
            for &g in &key {
                let on = ids.walls_of(g);
                let m = on.iter().count();
                for w in on.iter() {
                    for a in 0..3 {
                        walls[w][a] += p * area * n[a] / (3.0 * m as f64);
                    }
                }
            }
        }
    }
    let mut area_vectors: Vec<_> = area_vectors.into_iter().collect();
    for (grain, k, c) in row_sum_bounds(&mut area_vectors) {
        let e = grains.get_mut(&grain).expect("a grain with an area vector has a force entry");
        e[6] += k;
        e[7] += c;
    }
    let mut grains: Vec<(u64, [f64; PER_GRAIN])> = grains.into_iter().collect();
    grains.sort_unstable_by_key(|e| e.0);
    Ok(FluidForces { grains, walls, hull })
}

/// The stiffness and drag estimates of [`on_cells`] from the area vectors a_{j,u} \[m^2\] of
/// each (grain j, unit u) with u's compliance \[Pa/m^3\] and resistance \[Pa s/m^3\]: per grain,
/// Σ_u K_u |a_{j,u}| S_u \[N/m\] and Σ_u R_u |a_{j,u}| S_u \[N s/m\], S_u = Σ_k |a_{k,u}| over
/// u's grains (every grain of u must be in `area_vectors`). Sorted in place by (grain, unit), so
/// the sums do not depend on the order they came in; one row per (grain, unit).
pub fn row_sum_bounds(area_vectors: &mut [((u64, u64), ([f64; 3], f64, f64))]) -> Vec<(u64, f64, f64)> {
    area_vectors.sort_unstable_by_key(|e| e.0);
    let norm = |a: &[f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let mut unit_sum: FxHashMap<u64, f64> = FxHashMap::default();
    for ((_, unit), (a, _, _)) in area_vectors.iter() {
        *unit_sum.entry(*unit).or_insert(0.0) += norm(a);
    }
    area_vectors
        .iter()
        .map(|((grain, unit), (a, compliance, resistance))| {
            let row = norm(a) * unit_sum[unit];
            (*grain, row * compliance, row * resistance)
        })
        .collect()
}

/// The whole bed's fluid forces (collective; exact sums, so independent of the rank count).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct FluidTotals {
    /// Sum over the grains of the pressure part \[N\].
    pub grains_pressure: [f64; 3],
    /// Sum over the grains of the throat drag part \[N\].
    pub grains_drag: [f64; 3],
    /// Force on each wall \[N\].
    pub walls: [[f64; 3]; 6],
    /// Its part from the hull facets in the wall's plane \[N\] ([`FluidForces::hull`]).
    pub hull: [[f64; 3]; 6],
}

impl FluidTotals {
    /// The sums of every rank's partial forces `ff`.
    pub fn of(ff: &FluidForces, comm: &crate::par::Comm) -> Self {
        // The grains' six force components (pressure, drag), then the walls' and the hulls' 18 each.
        let mut sums = vec![crate::par::ExactSum::new(); 6 + 36];
        for (_, f) in &ff.grains {
            for k in 0..6 {
                sums[k].add(f[k]);
            }
        }
        for w in 0..6 {
            for a in 0..3 {
                sums[6 + 3 * w + a].add(ff.walls[w][a]);
                sums[24 + 3 * w + a].add(ff.hull[w][a]);
            }
        }
        comm.sum_exact(&mut sums);
        let v = |k: usize| sums[k].value();
        let xyz = |k: usize| [v(k), v(k + 1), v(k + 2)];
        Self {
            grains_pressure: xyz(0),
            grains_drag: xyz(3),
            walls: std::array::from_fn(|w| xyz(6 + 3 * w)),
            hull: std::array::from_fn(|w| xyz(24 + 3 * w)),
        }
    }

    /// The net force on the grains and all walls together \[N\]: zero, since every cell is closed
    /// (§12.3), up to round-off.
    pub fn closure(&self) -> [f64; 3] {
        let g = self.grains();
        std::array::from_fn(|a| g[a] + self.walls.iter().map(|w| w[a]).sum::<f64>())
    }

    /// Total force on the grains \[N\].
    pub fn grains(&self) -> [f64; 3] {
        std::array::from_fn(|a| self.grains_pressure[a] + self.grains_drag[a])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The drag matrix C = Σ_u R_u a_u a_u^T of grains around two units (random area vectors):
    /// the row-sum diagonal D bounds it, D - C positive semi-definite, so the implicit drag is
    /// stable for every mode; the per-grain traces do not (the squeeze of a unit by its grains).
    #[test]
    fn row_sums_bound_the_collective_drag_and_traces_do_not() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let units: [(u64, &[u64], f64); 2] = [(10, &[0, 1, 2, 3, 4, 5], 2.0), (11, &[3, 4, 5, 6], 0.5)];
        let mut av = Vec::new();
        for (u, grains, r) in units {
            for &g in grains {
                let a: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
                av.push(((g, u), (a, 0.0, r)));
            }
        }
        let n = 7;
        let mut c = nalgebra::DMatrix::<f64>::zeros(3 * n, 3 * n);
        for ((j, u), (aj, _, r)) in &av {
            for ((k, v), (ak, _, _)) in &av {
                if u == v {
                    for (x, y) in (0..3).flat_map(|x| (0..3).map(move |y| (x, y))) {
                        c[(3 * *j as usize + x, 3 * *k as usize + y)] += r * aj[x] * ak[y];
                    }
                }
            }
        }
        let mut rows = vec![0.0; n];
        let mut traces = vec![0.0; n];
        for ((g, _), (a, _, r)) in &av {
            traces[*g as usize] += r * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        }
        for (g, _, d) in row_sum_bounds(&mut av) {
            rows[g as usize] += d;
        }
        let least = |diag: &[f64]| {
            let d = nalgebra::DMatrix::<f64>::from_fn(3 * n, 3 * n, |x, y| if x == y { diag[x / 3] } else { 0.0 });
            (d - &c).symmetric_eigen().eigenvalues.min()
        };
        let scale = c.clone().symmetric_eigen().eigenvalues.max();
        assert!(least(&rows) >= -1e-12 * scale, "D - C has {}", least(&rows));
        assert!(least(&traces) < -0.1 * scale, "traces: {}", least(&traces));
    }

    #[test]
    fn unit_pressure_weights_the_phases() {
        assert_eq!(unit_pressure(UnitPhase::Saturated, 0.3, -100.0, 0.0), -100.0);
        assert_eq!(unit_pressure(UnitPhase::Drained, 0.3, -100.0, 0.0), 0.0);
        assert!((unit_pressure(UnitPhase::Interface, 0.25, -100.0, 20.0) - (-25.0 + 15.0)).abs() < 1e-12);
    }
}
