//! Global stage of the assembly: cell adjacency, merging of cells into pore units, unit properties
//! and throats between units.
//!
//! **Merging (docs/method.md §6.2-6.3), order-independent.** The criterion schedule is the reference one: 110 levels,
//! C from 200 down to 50 in 9 levels, then to rho_max (default 0.9) in 100. A facet between cells of
//! different units is a candidate at level C when its throat radius over the smaller body radius
//! chi(n) V^(1/3) of the two units (their *current* merged n and V) exceeds C, when at least one side
//! is a single unmerged cell (two merged units never merge, as in the reference) and when the merged
//! side has fewer than `max_cells_per_unit` cells. Instead of sweeping the cells in storage order
//! (which makes the result depend on numbering), each level runs rounds in which every unmerged cell
//! picks its best candidate (largest ratio, ties to the lowest global cell id) from the state at the
//! start of the round; a cell whose pick is a merged unit joins it, two unmerged cells that pick each
//! other form a new unit, other picks wait for the next round. All picks of a round are applied
//! together, so the outcome is a function of the geometry and the global ids only: independent of
//! storage order and of the number of ranks.
//!
//! **Units.** n = number of facets from a unit's cells to cells of other units (walls and
//! excluded cells do not count), at least 4; chi(n), kappa(n) from [`super::shape`]; body radius
//! chi V^(1/3); threshold pressure 2 gamma / r_b; the unit's position is the power centre of its
//! representative cell, the member with the lowest global id.
//!
//! **Where it runs.** The merge needs every cell and runs once per topology build, on rank 0
//! ([`Network::build`]). Units and throats are built by [`build_units`] and [`build_throats`] from a
//! [`CellSet`]: the whole network on one rank, or on each rank the cells of its slab and a margin
//! around it, for the units it owns. Both follow the global cell order, so a unit's properties have
//! the same bits whichever rank builds them, and they are rebuilt from new cell geometry at every
//! geometry update without a new merge.
//!
//! **Throats.** Between two units that share several facets: conductance factors and fluid areas are
//! summed, the largest radius is kept (lowest entry pressure), or with `multi_facet = "first"` only
//! the first facet in canonical order counts. The radius is then capped at 0.9 r_b of both units
//! (symmetric in the two units, docs/method.md §6.7). Entry pressure c gamma / r. The saturated conductance of
//! a facet is A_f R_h^2 / (2 mu L) (docs/method.md §7.1); the factor stored here is A_f R_h^2 / (2 L) [m^3],
//! so k = factor / mu.

use super::cells::{CellRec, IdSpace};
use super::geom;
use super::merge::{merge, MergeSet};
use super::shape::{laplace_pressure, PcS};
use crate::case::{MultiFacet, PoresSection, WallCells};
use crate::dem::{WallMask, WallPlanes};
use crate::par::Comm;
use rustc_hash::FxHashMap;
use std::ops::Range;

const NONE: u32 = u32::MAX;


/// Partner of a facet on the hull of the box (no cell behind it).
pub const BOUNDARY: u32 = u32::MAX;
/// Partner of a facet whose cell behind it is not in the set (beyond a rank's margin).
pub const MISSING: u32 = u32::MAX - 1;
/// Unit of a cell outside the network.
pub const NO_UNIT: u64 = u64::MAX;

/// One pore unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoreUnit {
    /// Global id (ascending along the slab axis, independent of the rank count).
    pub gid: u64,
    /// Position: power centre of the representative cell \[m\].
    pub position: [f64; 3],
    /// Slab-axis coordinate of the representative cell (decides the owning rank) \[m\].
    pub refc: f64,
    /// Void volume [m^3].
    pub volume: f64,
    /// Number of cells.
    pub cells: u32,
    /// Number of throats n (Eq. 1's shape selector), at least 4.
    pub n: u32,
    /// Body radius chi(n) V^(1/3) \[m\].
    pub body_radius: f64,
    /// Threshold (entry) pressure of the body 2 gamma / r_b \[Pa\].
    pub threshold_pressure: f64,
    /// Threshold saturation [-].
    pub threshold_saturation: f64,
    /// Walls this unit touches.
    pub walls: WallMask,
    /// Area through which the unit touches each wall [m^2].
    pub wall_area: [f64; 6],
}

/// A throat between two pore units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Throat {
    /// The two unit global ids, ascending.
    pub units: [u64; 2],
    /// Throat radius after the 0.9 r_b cap \[m\].
    pub radius: f64,
    /// Entry pressure c gamma / r \[Pa\].
    pub entry_pressure: f64,
    /// Fluid cross-section [m^2].
    pub fluid_area: f64,
    /// Saturated conductance times viscosity, sum over the facets A_f R_h^2 / (2 L) [m^3].
    pub conductance_factor: f64,
    /// Number of facets it combines.
    pub facets: u32,
}

/// What the assembly counted (whole network, on rank 0).
#[derive(Debug, Clone, Default)]
pub struct AssemblyStats {
    pub cells: usize,
    pub network_cells: usize,
    pub units: usize,
    pub throats: usize,
    pub merged_units: usize,
    pub capped_throats: usize,
    pub non_positive_cells: usize,
    pub box_volume: f64,
    pub tet_volume: f64,
    pub void_volume: f64,
    pub network_void_volume: f64,
    pub merge_rounds: usize,
    pub merge_s: f64,
}

/// The merged network of all cells (rank 0): the cells in global order, their adjacency, the unit
/// of each cell and the cell-level figures. Units and throats are built from it with
/// [`Network::units_and_throats`] (one rank) or per rank from each rank's [`CellSet`].
#[derive(Debug, Clone, Default)]
pub struct Network {
    /// All cells, sorted by (slab coordinate, key): index = global cell id.
    pub cells: Vec<CellRec>,
    /// Per cell and facet: the neighbour cell, or [`BOUNDARY`].
    pub partner: Vec<[u32; 4]>,
    /// Unit global id of each cell, or [`NO_UNIT`] for a cell outside the network.
    pub unit_of: Vec<u64>,
    /// Number of cells of each unit.
    pub unit_cells: Vec<u32>,
    /// Cell-level figures; the unit and throat counts are the caller's to fill in.
    pub stats: AssemblyStats,
}

/// The three global ids of facet `i` (the face opposite vertex `i`) of a cell with vertices `k`.
pub fn facet_key(k: &[u64; 4], i: usize) -> [u64; 3] {
    let mut f = [0u64; 3];
    let mut m = 0;
    for (j, &x) in k.iter().enumerate() {
        if j != i {
            f[m] = x;
            m += 1;
        }
    }
    f
}

/// The merge criterion schedule: 110 levels from 200 down to `final_ratio` (docs/method.md §6.2).
pub fn criterion_schedule(final_ratio: f64) -> Vec<f64> {
    let mut c = 200.0;
    let mut out = vec![c];
    for level in 1..110 {
        c -= if level < 10 { (200.0 - 50.0) / 9.0 } else { (50.0 - final_ratio) / 100.0 };
        out.push(c);
    }
    out
}

/// Facet adjacency of cells with distinct keys: for each cell and facet, the index of the cell
/// sharing that facet, or [`BOUNDARY`].
pub fn adjacency(cells: &[CellRec]) -> Vec<[u32; 4]> {
    let mut map: FxHashMap<[u64; 3], u32> = FxHashMap::default();
    map.reserve(2 * cells.len());
    let mut partner = vec![[BOUNDARY; 4]; cells.len()];
    for (c, rec) in cells.iter().enumerate() {
        for i in 0..4 {
            let f = facet_key(&rec.key, i);
            if let Some(o) = map.remove(&f) {
                let (oc, oi) = ((o >> 2) as usize, (o & 3) as usize);
                partner[c][i] = oc as u32;
                partner[oc][oi] = c as u32;
            } else {
                map.insert(f, ((c as u32) << 2) | i as u32);
            }
        }
    }
    partner
}

impl Network {
    /// Merges all cell records (any order) of the box `walls` into pore units: sorts the cells into
    /// global order, finds their adjacency, runs the order-independent merge and numbers the units
    /// by their representative (lowest) cell.
    pub fn build(mut cells: Vec<CellRec>, walls: &WallPlanes, ids: IdSpace, s: &PoresSection) -> Self {
        cells.sort_by(|a, b| a.refc.total_cmp(&b.refc).then(a.key.cmp(&b.key)));
        let nc = cells.len();
        let partner = adjacency(&cells);
        let in_net: Vec<bool> = match s.walls {
            WallCells::InNetwork => vec![true; nc],
            WallCells::Excluded => cells.iter().map(|r| ids.cell_walls(&r.key).is_empty()).collect(),
        };
        let t0 = std::time::Instant::now();
        let gid: Vec<u64> = (0..nc as u64).collect();
        let near = vec![(false, false); nc];
        let set = MergeSet { cells: &cells, partner: &partner, in_net: &in_net, gid: &gid, owned: 0..nc, near: &near };
        let out = merge(set, s, &Comm::local()).expect("one rank holds every cell");
        let merge_s = t0.elapsed().as_secs_f64();
        let (unit_of, unit_cells, rounds, next) = (out.unit_of_owned, out.unit_cells, out.rounds, out.owned_units.end);
        let stats = AssemblyStats { units: next as usize, ..super::cell_stats(&cells, &in_net, walls, rounds, merge_s, &Comm::local()) };
        Network { cells, partner, unit_of, unit_cells, stats }
    }

    /// The whole network as one cell set.
    pub fn cell_set(&self) -> CellSet<'_> {
        CellSet { recs: &self.cells, partner: &self.partner, unit: &self.unit_of }
    }

    /// All units and all throats (on one rank, the network is the whole assembly).
    pub fn units_and_throats(&self, ids: IdSpace, s: &PoresSection) -> (Vec<PoreUnit>, Vec<Throat>, usize) {
        let set = self.cell_set();
        let all = 0..self.unit_cells.len() as u64;
        let units = build_units(&set, all.clone(), ids, s).expect("the whole network is complete");
        let (throats, capped) = build_throats(&set, all, &|g| units[g as usize].body_radius, s).expect("complete");
        (units, throats, capped)
    }
}

/// A set of cells in global cell order with their adjacency and units: the whole network, or the
/// cells one rank keeps (its slab and a margin).
#[derive(Debug, Clone, Copy)]
pub struct CellSet<'a> {
    pub recs: &'a [CellRec],
    /// Per cell and facet: the index of the neighbour cell in `recs`, [`BOUNDARY`], or [`MISSING`].
    pub partner: &'a [[u32; 4]],
    /// Unit global id of each cell, or [`NO_UNIT`].
    pub unit: &'a [u64],
}

/// A unit or throat needed a cell the set does not hold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Incomplete {
    /// The unit concerned.
    pub unit: u64,
}

/// The units with global ids in `owned` whose cells are in `set` (docs/method.md §6.4): void volume
/// (member cells summed in global order), cells, n, the pc(s) law, walls and wall areas.
/// Fails with the first unit one of whose cells has a neighbour outside the set.
pub fn build_units(set: &CellSet, owned: Range<u64>, ids: IdSpace, s: &PoresSection) -> Result<Vec<PoreUnit>, Incomplete> {
    let nu = (owned.end - owned.start) as usize;
    let mut rep = vec![NONE; nu];
    let mut vol = vec![0.0; nu];
    let mut count = vec![0u32; nu];
    let mut ext = vec![0u32; nu];
    let mut walls_bits = vec![WallMask::NONE; nu];
    let mut wall_area = vec![[0.0; 6]; nu];
    for (c, rec) in set.recs.iter().enumerate() {
        let g = set.unit[c];
        if !owned.contains(&g) {
            continue;
        }
        let u = (g - owned.start) as usize;
        if rep[u] == NONE {
            rep[u] = c as u32;
        }
        vol[u] += rec.void_volume;
        count[u] += 1;
        for i in 0..4 {
            let p = set.partner[c][i];
            if p == MISSING {
                return Err(Incomplete { unit: g });
            }
            if p == BOUNDARY {
                let m = ids.facet_walls(&facet_key(&rec.key, i));
                if let Some(w) = m.first() {
                    walls_bits[u] |= m;
                    wall_area[u][w] += rec.fluid_area[i];
                }
            } else if set.unit[p as usize] == NO_UNIT {
                let m = ids.cell_walls(&set.recs[p as usize].key);
                walls_bits[u] |= m;
                if let Some(w) = m.first() {
                    wall_area[u][w] += rec.fluid_area[i];
                }
            } else if set.unit[p as usize] != g {
                ext[u] += 1;
            }
        }
    }
    let gamma = s.surface_tension;
    (0..nu)
        .map(|u| {
            if rep[u] == NONE {
                return Err(Incomplete { unit: owned.start + u as u64 });
            }
            let r = &set.recs[rep[u] as usize];
            let n = ext[u].max(4);
            let law = PcS::new(vol[u].max(f64::MIN_POSITIVE), n, gamma);
            let (rb, pthr, sthr) = law.map_or((0.0, f64::INFINITY, 1.0), |l| (l.body_radius, l.p_thr, l.s_thr));
            Ok(PoreUnit {
                gid: owned.start + u as u64,
                position: r.centre,
                refc: r.refc,
                volume: vol[u],
                cells: count[u],
                n,
                body_radius: rb,
                threshold_pressure: pthr,
                threshold_saturation: sthr,
                walls: walls_bits[u],
                wall_area: wall_area[u],
            })
        })
        .collect()
}

/// The throats with at least one unit in `owned` (docs/method.md §6.7), sorted by unit pair, and the
/// number capped among those whose lower unit is in `owned`. `body_radius` gives the body radius of
/// any unit these throats touch. Each facet between two units is taken from the cell that comes
/// first in global order, so every rank computes a throat with the same bits.
pub fn build_throats(
    set: &CellSet,
    owned: Range<u64>,
    body_radius: &dyn Fn(u64) -> f64,
    s: &PoresSection,
) -> Result<(Vec<Throat>, usize), Incomplete> {
    let mut acc: FxHashMap<(u64, u64), Throat> = FxHashMap::default();
    for (c, a) in set.recs.iter().enumerate() {
        let ua = set.unit[c];
        if ua == NO_UNIT {
            continue;
        }
        for i in 0..4 {
            let p = set.partner[c][i];
            if p == BOUNDARY || (p != MISSING && (p as usize) < c) {
                continue;
            }
            if p == MISSING {
                if owned.contains(&ua) {
                    return Err(Incomplete { unit: ua });
                }
                continue;
            }
            let ub = set.unit[p as usize];
            if ub == NO_UNIT || ub == ua || !(owned.contains(&ua) || owned.contains(&ub)) {
                continue;
            }
            let b = &set.recs[p as usize];
            let j = (0..4).find(|&j| set.partner[p as usize][j] == c as u32).unwrap_or(0);
            let rh = geom::hydraulic_radius(a.half_void[i] + b.half_void[j], a.half_surface[i] + b.half_surface[j]);
            let dx = [a.centre[0] - b.centre[0], a.centre[1] - b.centre[1], a.centre[2] - b.centre[2]];
            let len = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt();
            let k = geom::pfv_conductance_factor(a.fluid_area[i], rh, len, s.throat_length_floor);
            let key = (ua.min(ub), ua.max(ub));
            let t = acc.entry(key).or_insert(Throat {
                units: [key.0, key.1],
                radius: 0.0,
                entry_pressure: 0.0,
                fluid_area: 0.0,
                conductance_factor: 0.0,
                facets: 0,
            });
            if s.multi_facet == MultiFacet::First && t.facets > 0 {
                t.facets += 1;
                continue;
            }
            t.radius = t.radius.max(a.throat_radius[i]);
            t.fluid_area += a.fluid_area[i];
            t.conductance_factor += k;
            t.facets += 1;
        }
    }
    let mut throats: Vec<Throat> = acc.into_values().collect();
    throats.sort_by_key(|t| t.units);
    let mut capped = 0;
    for t in &mut throats {
        let cap = 0.9 * body_radius(t.units[0]).min(body_radius(t.units[1]));
        if t.radius > cap {
            t.radius = cap;
            if owned.contains(&t.units[0]) {
                capped += 1;
            }
        }
        t.entry_pressure = laplace_pressure(s.entry_factor, s.surface_tension, t.radius);
    }
    Ok((throats, capped))
}
