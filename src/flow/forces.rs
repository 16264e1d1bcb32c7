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

use crate::case::InterfacePressure;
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
    /// Per (grain, unit), sorted: the area vector a_{j,u} \[m^2\] of the units the estimates were
    /// asked for ([`on_cells`]).
    pub area_vectors: Vec<((u64, u64), [f64; 3])>,
}

#[derive(Debug, Clone, Error, PartialEq)]
pub enum ForceError {
    #[error("fluid forces: vertex {gid} of a cell is not among this rank's points (the halo is too thin)")]
    MissingPoint { gid: u64 },
}

/// A unit with an air-water interface as the laws of §12.4 see it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Meniscus {
    /// Saturation s [-].
    pub saturation: f64,
    /// Capillary pressure p_a - p_w \[Pa\].
    pub pc: f64,
    /// The unit's law's ds/dp at s \[1/Pa\].
    pub ds_dp: f64,
    /// Its capillary pressure when full, pc(1) \[Pa\].
    pub pc_full: f64,
    /// The largest entry pressure of its throats towards the air \[Pa\] ([`meniscus_bounds`]): a
    /// meniscus spanning a throat holds no more.
    pub pc_throats: f64,
}

impl Meniscus {
    /// The suction the grains feel under `law` \[Pa\] (p = p_a - suction).
    pub fn suction(&self, law: InterfacePressure) -> f64 {
        match law {
            InterfacePressure::Water => self.pc.min(self.pc_throats),
            InterfacePressure::Wetted => self.saturation.clamp(0.0, 1.0) * self.pc,
            InterfacePressure::Full => self.pc_full,
        }
    }
}

/// [`Meniscus::pc_throats`] of each of the `n` units of a network \[Pa\]: the largest entry pressure of its
/// throats that can hold a meniscus, those towards the air (`airy(j)`: the neighbour j is drained
/// or has an interface, and has a void) with a finite entry pressure. A throat that has closed
/// (radius 0, infinite entry pressure) or leads to saturated water holds none; a unit with no such
/// throat takes its own entry pressure `own(i)`, pc(1). Taken over every throat, closed ones
/// included, the bound was infinite wherever swelling had closed one throat of a unit, and its
/// nearly drained units pulled their grains with 2e4-7e4 Pa (scene #4, docs/results.md).
pub fn meniscus_bounds(
    n: usize,
    throats: &[crate::pore::units::Throat],
    ends: &[[usize; 2]],
    airy: impl Fn(usize) -> bool,
    own: impl Fn(usize) -> f64,
) -> Vec<f64> {
    let mut bound = vec![f64::NAN; n];
    for (th, e) in throats.iter().zip(ends) {
        if !th.entry_pressure.is_finite() {
            continue;
        }
        for (i, j) in [(e[0], e[1]), (e[1], e[0])] {
            if airy(j) {
                bound[i] = th.entry_pressure.max(bound[i]);
            }
        }
    }
    for (i, b) in bound.iter_mut().enumerate() {
        if b.is_nan() {
            *b = own(i);
        }
    }
    bound
}

/// The pressure the fluids exert in a unit \[Pa\]: the water pressure `p_w` when saturated, the air
/// pressure `p_a` when drained, and with an interface p_a less the suction of `law` (§12.4).
pub fn unit_pressure(law: InterfacePressure, phase: UnitPhase, p_w: f64, p_a: f64, m: &Meniscus) -> f64 {
    match phase {
        UnitPhase::Saturated => p_w,
        UnitPhase::Drained => p_a,
        UnitPhase::Interface => p_a - m.suction(law),
    }
}

/// A bound on the compliance of a unit's pressure under `law` against a change of its void volume V
/// \[m^3\] at fixed water, as felt by the grains \[Pa/m^3\] (§12.5): |dp/dV| with an interface,
/// from the saturation s = W / V, (s / V)|d suction / ds|, and from the law's threshold pressure,
/// which goes as V^(-1/3) (the suction over 3 V). 0 when saturated (incompressible water answers
/// through the flow, a drag, not a stiffness) or drained.
/// - `Water`: (s / V) / (ds/dp) below the throats' bound, 0 on it;
/// - `Wetted`: (s / V)|pc - s / (ds/dp)|, a negative stiffness (s pc grows with s);
/// - `Full`: no part of s.
pub fn unit_compliance(law: InterfacePressure, phase: UnitPhase, volume: f64, m: &Meniscus) -> f64 {
    if phase != UnitPhase::Interface || !(volume > 0.0) {
        return 0.0;
    }
    let s = m.saturation.clamp(0.0, 1.0);
    let slope = if m.ds_dp > 0.0 { s / m.ds_dp } else { 0.0 };
    let of_saturation = match law {
        InterfacePressure::Water if m.pc < m.pc_throats => slope,
        InterfacePressure::Water => 0.0,
        InterfacePressure::Wetted => s * (m.pc - slope).abs(),
        InterfacePressure::Full => 0.0,
    };
    let k = (of_saturation + m.suction(law).abs() / 3.0) / volume;
    if k.is_finite() {
        k
    } else {
        0.0
    }
}

/// One cell for [`on_cells`]: the cell, its unit's id, the unit's pressure \[Pa\], and whether the
/// unit's stiffness or drag is to be estimated (its area vectors kept, §12.5).
pub type CellLoad<'a> = (&'a CellRec, u64, f64, bool);

/// The partial forces of the fluid in `cells` on the grains and walls, with the vertex positions
/// from `points` (this rank's points, sorted by id). Every cell of a unit must come from the same
/// rank (the unit's owner: the stiffness and drag estimates need the unit whole).
///
/// For the estimates (§12.5) it keeps, per (grain j, unit u) of the units asked for, the area
/// vector a_{j,u}: the sum of the weighted facet area vectors A_f w_j n_f of u's cells at j (facets
/// between two cells of u cancel). u's pressure p_u gives j the force p_u a_{j,u}, so by virtual
/// work moving j by dx changes u's void by a_{j,u}·dx, and u's response to the grains' motion
/// gives them the stiffness and drag blocks of [`FluidForces::add_estimates`].
pub fn on_cells<'a>(cells: impl Iterator<Item = CellLoad<'a>>, points: &PointSet, ids: IdSpace) -> Result<FluidForces, ForceError> {
    let pos = |gid: u64| -> Result<Vector3<f64>, ForceError> {
        let k = points.gid.binary_search(&gid).map_err(|_| ForceError::MissingPoint { gid })?;
        Ok(Vector3::from(points.pos[k]))
    };
    let mut grains: FxHashMap<u64, [f64; PER_GRAIN]> = FxHashMap::default();
    let mut walls = [[0.0; 3]; 6];
    let mut hull = [[0.0; 3]; 6];
    let mut area_vectors: FxHashMap<(u64, u64), [f64; 3]> = FxHashMap::default();
    for (c, unit, p, estimate) in cells {
        if p == 0.0 && !estimate {
            continue;
        }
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
                        let av = area_vectors.entry((c.key[v[k]], unit)).or_insert([0.0; 3]);
                        for a in 0..3 {
                            av[a] += area * w * n[a];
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
    // Sorted by (grain, unit), so that sums over them do not depend on the order they came in.
    area_vectors.sort_unstable_by_key(|e| e.0);
    let mut grains: Vec<(u64, [f64; PER_GRAIN])> = grains.into_iter().collect();
    grains.sort_unstable_by_key(|e| e.0);
    Ok(FluidForces { grains, walls, hull, area_vectors })
}

fn norm3(a: &[f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// S_u = Σ_j |a_{j,u}| \[m^2\] of every unit u in `area_vectors` (per (grain, unit), sorted), over
/// u's grains.
pub fn unit_area_sums(area_vectors: &[((u64, u64), [f64; 3])]) -> FxHashMap<u64, f64> {
    let mut sums: FxHashMap<u64, f64> = FxHashMap::default();
    for ((_, unit), a) in area_vectors {
        *sums.entry(*unit).or_insert(0.0) += norm3(a);
    }
    sums
}

/// The block row sums of the stiffness and drag matrices over the grains (§12.5), one row per
/// (grain j, unit u) of `area_vectors` (sorted): |a_{j,u}| S_u K_u \[N/m\] and |a_{j,u}| q_u
/// \[N s/m\], with `sums` the S_u of [`unit_area_sums`] and `coefficients(u)` = (K_u \[Pa/m^3\],
/// q_u \[Pa s/m\]).
///
/// A unit of compliance K_u adds the blocks K_u a_{j,u} a_{k,u}^T, whose block row sum at j is
/// at most K_u |a_{j,u}| S_u. The drag couples the units through the flow: the grains' velocities
/// v change the saturated units' voids at the rates A v, the water comes in through L p = -A v (L
/// the conductance matrix of the saturated units, every other unit's pressure held), and the
/// grains feel A^T p = -A^T L^{-1} A v. L is an M-matrix, so L^{-1} >= 0 entrywise, and the block row sum
/// of A^T L^{-1} A at j is at most Σ_u |a_{j,u}| q_u with q = L^{-1} S
/// ([`crate::flow::DynamicFlow::drag_potentials`]). By the block Gershgorin theorem the diagonal D
/// of these sums bounds the whole matrix C, D ⪰ C: a scheme implicit in D is stable for every mode
/// of C, the squeeze of the whole bed too. q_u = S_u / g_u, with g_u the unit's own conductance,
/// bounds the blocks of one unit only (L replaced by its diagonal).
pub fn row_sum_bounds(area_vectors: &[((u64, u64), [f64; 3])], sums: &FxHashMap<u64, f64>, coefficients: impl Fn(u64) -> (f64, f64)) -> Vec<(u64, f64, f64)> {
    area_vectors
        .iter()
        .map(|((grain, unit), a)| {
            let (compliance, q) = coefficients(*unit);
            let norm = norm3(a);
            (*grain, norm * sums[unit] * compliance, norm * q)
        })
        .collect()
}

impl FluidForces {
    /// Adds the stiffness and drag estimates (values 6 and 7 of [`FluidForces::grains`]) of the
    /// units whose area vectors were kept, with their sums S_u ([`unit_area_sums`]) and
    /// `coefficients(u)` = (K_u \[Pa/m^3\], q_u \[Pa s/m\]) of [`row_sum_bounds`].
    pub fn add_estimates(&mut self, sums: &FxHashMap<u64, f64>, coefficients: impl Fn(u64) -> (f64, f64)) {
        for (grain, k, c) in row_sum_bounds(&self.area_vectors, sums, coefficients) {
            let at = self.grains.binary_search_by_key(&grain, |e| e.0).expect("a grain with an area vector has a force entry");
            self.grains[at].1[6] += k;
            self.grains[at].1[7] += c;
        }
    }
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

    /// Grains around a chain of five saturated units, the water leaving at one end only (the
    /// bed's bulk under its top): conductance matrix L, drag matrix C = A^T L^{-1} A (random area
    /// vectors). The row sums with q = L^{-1} S bound it, D - C positive semi-definite, so the
    /// implicit drag is stable for every mode; with each unit's own conductance alone (q = S / g_u,
    /// L's diagonal) they do not: the whole chain's squeeze drives its water through all of it.
    /// Unit 0 has an interface, with throats to a drained unit (entry 3000 Pa), to a saturated
    /// one (5000 Pa: water on both sides, no meniscus), to a drained one through a throat that
    /// swelling closed (radius 0: infinite entry) and to a closed unit (no void: 1e102 Pa). Its
    /// bound is the drained throat's; unit 4, whose one throat leads to saturated water, takes its
    /// own pc(1).
    #[test]
    fn the_menisci_hold_in_throats_towards_the_air_and_not_in_closed_ones() {
        let throat = |a: u64, b: u64, entry: f64| crate::pore::units::Throat {
            units: [a, b],
            radius: 1e-4,
            entry_pressure: entry,
            fluid_area: 1e-8,
            conductance_factor: 1e-12,
            facets: 1,
        };
        let throats = [throat(0, 1, 3000.0), throat(0, 2, 5000.0), throat(0, 3, f64::INFINITY), throat(0, 5, 1.383e102), throat(2, 4, 8000.0)];
        let ends = [[0, 1], [0, 2], [0, 3], [0, 5], [2, 4]];
        // Drained: 1, 3, 5 (5 closed); saturated: 2, 4; interface: 0.
        let airy = |j: usize| matches!(j, 0 | 1 | 3);
        let own = |i: usize| 100.0 * i as f64 + 1.0;
        let b = meniscus_bounds(6, &throats, &ends, airy, own);
        assert_eq!(b[0], 3000.0);
        assert_eq!(b[4], 401.0);
        // Unit 2 is saturated next to the interface unit 0: the throat between them holds a
        // meniscus (its bound is the flow's air-entry threshold, not this one).
        assert_eq!(b[2], 5000.0);
        assert!(b.iter().all(|x| x.is_finite()), "{b:?}");
    }

    #[test]
    fn row_sums_through_the_flow_bound_the_bed_s_drag_and_a_unit_s_own_do_not() {
        use nalgebra::{DMatrix, DVector};
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (units, grains_per, g) = (5usize, 6usize, 2.0);
        // Unit u has grains 3u .. 3u + 6: neighbours share three.
        let n = 3 * (units - 1) + grains_per;
        let mut av = Vec::new();
        for u in 0..units {
            for j in 3 * u..3 * u + grains_per {
                let a: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
                av.push(((j as u64, u as u64), a));
            }
        }
        av.sort_unstable_by_key(|e| e.0);
        // The chain, its last unit next to a unit of held pressure.
        let mut l = DMatrix::<f64>::zeros(units, units);
        for u in 0..units {
            l[(u, u)] = 2.0 * g;
            if u > 0 {
                l[(u, u - 1)] = -g;
                l[(u - 1, u)] = -g;
            }
        }
        l[(0, 0)] = g;
        let linv = l.clone().try_inverse().expect("L is regular");
        assert!(linv.iter().all(|&x| x >= 0.0), "L^-1 is not entrywise nonnegative");
        let mut a = DMatrix::<f64>::zeros(units, 3 * n);
        for ((j, u), v) in &av {
            for x in 0..3 {
                a[(*u as usize, 3 * *j as usize + x)] = v[x];
            }
        }
        let c = a.transpose() * &linv * &a;
        let sums = unit_area_sums(&av);
        let s = DVector::<f64>::from_fn(units, |u, _| sums[&(u as u64)]);
        let q = &linv * &s;
        let diag_of = |rows: Vec<(u64, f64, f64)>| {
            let mut d = vec![0.0; n];
            for (j, _, c) in rows {
                d[j as usize] += c;
            }
            d
        };
        let through_flow = diag_of(row_sum_bounds(&av, &sums, |u| (0.0, q[u as usize])));
        let own = diag_of(row_sum_bounds(&av, &sums, |u| (0.0, s[u as usize] / l[(u as usize, u as usize)])));
        let least = |diag: &[f64]| {
            let d = DMatrix::<f64>::from_fn(3 * n, 3 * n, |x, y| if x == y { diag[x / 3] } else { 0.0 });
            (d - &c).symmetric_eigen().eigenvalues.min()
        };
        let scale = c.clone().symmetric_eigen().eigenvalues.max();
        assert!(least(&through_flow) >= -1e-12 * scale, "D - C has {}", least(&through_flow));
        assert!(least(&own) < -0.1 * scale, "a unit's own conductance: {}", least(&own));
    }

    /// At fixed water, a squeeze of a unit with an interface raises its saturation. For the
    /// paper's law (Eq. 1) with the shapes of 4 to 20 throats and saturations 0.05 to 0.95, a
    /// squeeze of 1 % lowers the wetted law's pressure (s pc(s) grows with s: the unit pulls the
    /// grain that squeezes it further in) and not the full or water laws'; the compliance bound
    /// covers the wetted law's change.
    #[test]
    fn a_squeeze_lowers_the_wetted_law_s_pressure_and_not_the_others() {
        use crate::pore::shape::PcS;
        use InterfacePressure::*;
        let (v0, v1) = (1e-11, 0.99e-11);
        for n in [4, 6, 8, 10, 12, 20] {
            let pcs = PcS::new(v0, n, 0.0728).expect("a law");
            let at = |s: f64| Meniscus { saturation: s, pc: pcs.pc(s), ds_dp: pcs.ds_dp(s), pc_full: pcs.pc(1.0), pc_throats: f64::INFINITY };
            for k in 1..20 {
                let s0 = 0.05 * k as f64;
                let felt = |law, v: f64| unit_pressure(law, UnitPhase::Interface, -pcs.pc(s0 * v0 / v), 0.0, &at(s0 * v0 / v));
                let change = |law| felt(law, v1) - felt(law, v0);
                assert!(change(Wetted) < 0.0, "n {n}, s {s0}: wetted {}", change(Wetted));
                assert!(change(Full) == 0.0 && change(Water) > 0.0, "n {n}, s {s0}: full {}, water {}", change(Full), change(Water));
                for law in [Wetted, Water] {
                    let bound = unit_compliance(law, UnitPhase::Interface, v0, &at(s0)) * (v0 - v1);
                    assert!(change(law).abs() <= 1.05 * bound, "n {n}, s {s0}, {law:?}: {} against the bound {bound}", change(law));
                }
            }
        }
    }

    #[test]
    fn unit_pressure_weights_the_phases() {
        use InterfacePressure::*;
        let m = Meniscus { saturation: 0.25, pc: 120.0, ds_dp: 1e-3, pc_full: 50.0, pc_throats: 100.0 };
        for law in [Full, Wetted, Water] {
            assert_eq!(unit_pressure(law, UnitPhase::Saturated, -100.0, 20.0, &m), -100.0);
            assert_eq!(unit_pressure(law, UnitPhase::Drained, -100.0, 20.0, &m), 20.0);
        }
        assert!((unit_pressure(Wetted, UnitPhase::Interface, -100.0, 20.0, &m) - (20.0 - 30.0)).abs() < 1e-12);
        // The water's suction, held to what the throats' menisci hold.
        assert_eq!(unit_pressure(Water, UnitPhase::Interface, -100.0, 20.0, &m), -80.0);
        assert_eq!(unit_pressure(Full, UnitPhase::Interface, -100.0, 20.0, &m), -30.0);
    }
}
