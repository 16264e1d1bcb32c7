//! Global stage of the assembly: cell adjacency, merging of cells into pore units, unit properties
//! and throats between units.
//!
//! **Merging (spec 2.3), order-independent.** The criterion schedule is the reference one: 110 levels,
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
//! **Throats.** Between two units that share several facets: conductance factors and fluid areas are
//! summed, the largest radius is kept (lowest entry pressure), or with `multi_facet = "first"` only
//! the first facet in canonical order counts. The radius is then capped at 0.9 r_b of both units
//! (the symmetric form of spec 2.3 step 7). Entry pressure c gamma / r. The saturated conductance of
//! a facet is A_f R_h^2 / (2 mu L) (spec 4.1); the factor stored here is A_f R_h^2 / (2 L) [m^3],
//! so k = factor / mu.

use super::cells::{CellRec, IdSpace};
use super::geom;
use super::shape::{shape, PcS};
use crate::case::{MultiFacet, PoresSection, WallCells};
use rustc_hash::FxHashMap;

const NONE: u32 = u32::MAX;
const MAX_ROUNDS: usize = 12;

/// One pore unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoreUnit {
    /// Global id (ascending along the slab axis, independent of the rank count).
    pub gid: u64,
    /// Position: power centre of the representative cell [m].
    pub position: [f64; 3],
    /// Slab-axis coordinate of the representative cell (decides the owning rank) [m].
    pub refc: f64,
    /// Void volume [m^3].
    pub volume: f64,
    /// Number of cells.
    pub cells: u32,
    /// Number of throats n (Eq. 1's shape selector), at least 4.
    pub n: u32,
    /// Body radius chi(n) V^(1/3) [m].
    pub body_radius: f64,
    /// Threshold (entry) pressure of the body 2 gamma / r_b [Pa].
    pub threshold_pressure: f64,
    /// Threshold saturation [-].
    pub threshold_saturation: f64,
    /// Walls this unit touches (bit w for wall w).
    pub walls: u8,
    /// Area through which the unit touches each wall [m^2].
    pub wall_area: [f64; 6],
}

/// A throat between two pore units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Throat {
    /// The two unit global ids, ascending.
    pub units: [u64; 2],
    /// Throat radius after the 0.9 r_b cap [m].
    pub radius: f64,
    /// Entry pressure c gamma / r [Pa].
    pub entry_pressure: f64,
    /// Fluid cross-section [m^2].
    pub fluid_area: f64,
    /// Saturated conductance times viscosity, sum over the facets A_f R_h^2 / (2 L) [m^3].
    pub conductance_factor: f64,
    /// Number of facets it combines.
    pub facets: u32,
}

/// What the assembly counted.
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

/// The global assembly, built from every cell's record.
#[derive(Debug, Clone, Default)]
pub struct Network {
    /// All cells, sorted by (slab coordinate, key): index = global cell id.
    pub cells: Vec<CellRec>,
    /// Unit of each cell, or u32::MAX for a cell outside the network.
    pub unit_of: Vec<u32>,
    pub units: Vec<PoreUnit>,
    pub throats: Vec<Throat>,
    pub stats: AssemblyStats,
}

fn facet_key(k: &[u64; 4], i: usize) -> [u64; 3] {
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

/// The merge criterion schedule: 110 levels from 200 down to `final_ratio` (spec 2.3 step 2).
pub fn criterion_schedule(final_ratio: f64) -> Vec<f64> {
    let mut c = 200.0;
    let mut out = vec![c];
    for level in 1..110 {
        c -= if level < 10 { (200.0 - 50.0) / 9.0 } else { (50.0 - final_ratio) / 100.0 };
        out.push(c);
    }
    out
}

impl Network {
    /// Builds the network from all cell records (any order) of the box `walls`.
    pub fn build(mut cells: Vec<CellRec>, walls: &[f64; 6], ids: IdSpace, s: &PoresSection) -> Self {
        cells.sort_by(|a, b| a.refc.total_cmp(&b.refc).then(a.key.cmp(&b.key)));
        let nc = cells.len();
        // Adjacency by facet keys.
        let mut map: FxHashMap<[u64; 3], u32> = FxHashMap::default();
        map.reserve(2 * nc);
        let mut partner = vec![[NONE; 4]; nc];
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
        let wall_mask = |rec: &CellRec| rec.key.iter().fold(0u8, |m, &g| m | ids.walls_of(g));
        let in_net: Vec<bool> = match s.walls {
            WallCells::InNetwork => vec![true; nc],
            WallCells::Excluded => cells.iter().map(|r| wall_mask(r) == 0).collect(),
        };
        let t0 = std::time::Instant::now();
        let (unit_of, rounds) = merge(&cells, &partner, &in_net, s);
        let merge_s = t0.elapsed().as_secs_f64();

        // Units in the order of their representative (lowest) cell id.
        let mut rep = vec![NONE; nc];
        let mut order: Vec<u32> = Vec::new();
        for c in 0..nc {
            let u = unit_of[c];
            if u != NONE && rep[u as usize] == NONE {
                rep[u as usize] = c as u32;
                order.push(u);
            }
        }
        let mut new_id = vec![NONE; nc];
        for (k, &u) in order.iter().enumerate() {
            new_id[u as usize] = k as u32;
        }
        let unit_of: Vec<u32> = unit_of.iter().map(|&u| if u == NONE { NONE } else { new_id[u as usize] }).collect();
        let nu = order.len();
        let mut vol = vec![0.0; nu];
        let mut count = vec![0u32; nu];
        let mut ext = vec![0u32; nu];
        let mut walls_bits = vec![0u8; nu];
        let mut wall_area = vec![[0.0; 6]; nu];
        for c in 0..nc {
            let u = unit_of[c];
            if u == NONE {
                continue;
            }
            let u = u as usize;
            vol[u] += cells[c].void_volume;
            count[u] += 1;
            for i in 0..4 {
                let p = partner[c][i];
                if p == NONE {
                    let m = facet_key(&cells[c].key, i).iter().fold(0x3f, |m, &g| m & ids.walls_of(g));
                    if m != 0 {
                        walls_bits[u] |= m;
                        wall_area[u][m.trailing_zeros() as usize] += cells[c].fluid_area[i];
                    }
                } else if unit_of[p as usize] == NONE {
                    let m = wall_mask(&cells[p as usize]);
                    walls_bits[u] |= m;
                    if m != 0 {
                        wall_area[u][m.trailing_zeros() as usize] += cells[c].fluid_area[i];
                    }
                } else if unit_of[p as usize] as usize != u {
                    ext[u] += 1;
                }
            }
        }
        let gamma = s.surface_tension;
        let units: Vec<PoreUnit> = (0..nu)
            .map(|u| {
                let r = &cells[rep[order[u] as usize] as usize];
                let n = ext[u].max(4);
                let law = PcS::new(vol[u].max(f64::MIN_POSITIVE), n, gamma);
                let (rb, pthr, sthr) = law.map_or((0.0, f64::INFINITY, 1.0), |l| (l.body_radius, l.p_thr, l.s_thr));
                PoreUnit {
                    gid: u as u64,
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
                }
            })
            .collect();

        // Throats.
        let mut acc: FxHashMap<(u32, u32), Throat> = FxHashMap::default();
        for c in 0..nc {
            let ua = unit_of[c];
            if ua == NONE {
                continue;
            }
            for i in 0..4 {
                let p = partner[c][i];
                if p == NONE || (p as usize) < c {
                    continue;
                }
                let ub = unit_of[p as usize];
                if ub == NONE || ub == ua {
                    continue;
                }
                let (a, b) = (cells[c], cells[p as usize]);
                let j = (0..4).find(|&j| partner[p as usize][j] == c as u32).unwrap_or(0);
                let hv = a.half_void[i] + b.half_void[j];
                let hs = a.half_surface[i] + b.half_surface[j];
                let rh = if hs > 0.0 && hv > 0.0 { geom::hydraulic_radius(hv, hs) } else { 0.0 };
                let dx = [a.centre[0] - b.centre[0], a.centre[1] - b.centre[1], a.centre[2] - b.centre[2]];
                let len = (dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2]).sqrt().max(s.throat_length_floor * 2.0 * rh);
                let k = if rh > 0.0 && len > 0.0 { a.fluid_area[i] * rh * rh / (2.0 * len) } else { 0.0 };
                let key = (ua.min(ub), ua.max(ub));
                let t = acc.entry(key).or_insert(Throat {
                    units: [key.0 as u64, key.1 as u64],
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
            let cap = 0.9 * units[t.units[0] as usize].body_radius.min(units[t.units[1] as usize].body_radius);
            if t.radius > cap {
                t.radius = cap;
                capped += 1;
            }
            t.entry_pressure = if t.radius > 0.0 { s.entry_factor * gamma / t.radius } else { f64::INFINITY };
        }
        let box_volume = (walls[1] - walls[0]) * (walls[3] - walls[2]) * (walls[5] - walls[4]);
        let stats = AssemblyStats {
            cells: nc,
            network_cells: in_net.iter().filter(|&&b| b).count(),
            units: nu,
            throats: throats.len(),
            merged_units: count.iter().filter(|&&c| c > 1).count(),
            capped_throats: capped,
            non_positive_cells: cells.iter().filter(|r| r.void_volume <= 0.0).count(),
            box_volume,
            tet_volume: crate::par::exact_sum::ExactSum::sum_of(cells.iter().map(|r| r.tet_volume)),
            void_volume: crate::par::exact_sum::ExactSum::sum_of(cells.iter().map(|r| r.void_volume)),
            network_void_volume: crate::par::exact_sum::ExactSum::sum_of(units.iter().map(|u| u.volume)),
            merge_rounds: rounds,
            merge_s,
        };
        Network { cells, unit_of, units, throats, stats }
    }
}

/// The order-independent merge (module doc). Returns the unit of each cell (its lowest member's
/// index before renumbering; NONE outside the network) and the number of rounds run.
///
/// Each unmerged cell keeps its best candidate (ratio, neighbour cell, neighbour's unit) over all
/// its facets; it is recomputed only when the cell's neighbourhood changed (a neighbour joined or
/// left a unit, or a neighbouring unit's V, n or size changed), so a round costs one pass over the
/// cells plus work proportional to the merges it made.
fn merge(cells: &[CellRec], partner: &[[u32; 4]], in_net: &[bool], s: &PoresSection) -> (Vec<u32>, usize) {
    let nc = cells.len();
    let mut unit: Vec<u32> = (0..nc as u32).map(|c| if in_net[c as usize] { c } else { NONE }).collect();
    if !s.merge {
        return (unit, 0);
    }
    let mut members: Vec<Vec<u32>> = (0..nc as u32).map(|c| vec![c]).collect();
    let scale = |v: f64, n: u32| shape(n).chi * v.max(0.0).cbrt();
    let mut body: Vec<f64> = (0..nc).map(|c| scale(cells[c].void_volume, 4)).collect();
    let cap = s.max_cells_per_unit as usize;
    let single = |unit: &[u32], members: &[Vec<u32>], c: usize| unit[c] == c as u32 && members[c].len() == 1;
    // Best candidate of singleton c in the current state: (ratio, neighbour cell, its unit).
    let eval = |unit: &[u32], members: &[Vec<u32>], body: &[f64], c: usize| -> (f64, u32, u32) {
        let mut best = (0.0, NONE, NONE);
        if !single(unit, members, c) {
            return best;
        }
        for i in 0..4 {
            let p = partner[c][i];
            if p == NONE || unit[p as usize] == NONE || unit[p as usize] == c as u32 {
                continue;
            }
            let t = unit[p as usize] as usize;
            if members[t].len() >= cap {
                continue;
            }
            let denom = body[c].min(body[t]);
            if denom <= 0.0 {
                continue;
            }
            let ratio = cells[c].throat_radius[i] / denom;
            if ratio > best.0 || (ratio == best.0 && p < best.1) {
                best = (ratio, p, t as u32);
            }
        }
        best
    };
    let mut best: Vec<(f64, u32, u32)> = (0..nc).map(|c| eval(&unit, &members, &body, c)).collect();
    let mut pick: Vec<(f64, u32, u32)> = vec![(0.0, NONE, NONE); nc];
    let mut rounds = 0;
    let mut dirty: Vec<u32> = Vec::new();
    for c_level in criterion_schedule(s.final_ratio) {
        for _ in 0..MAX_ROUNDS {
            rounds += 1;
            let mut any = false;
            for c in 0..nc {
                pick[c] = if best[c].1 != NONE && best[c].0 > c_level {
                    any = true;
                    best[c]
                } else {
                    (0.0, NONE, NONE)
                };
            }
            if !any {
                break;
            }
            // Apply every pick against the state at the start of the round (the target unit was
            // recorded with the pick, and `members` changes only after this loop).
            let mut moved: Vec<u32> = Vec::new();
            for c in 0..nc {
                let (_, p, t) = pick[c];
                if p == NONE {
                    continue;
                }
                if members[t as usize].len() > 1 {
                    unit[c] = t;
                    moved.push(c as u32);
                } else if pick[p as usize].1 == c as u32 && (c as u32) < p {
                    unit[p as usize] = c as u32;
                    moved.push(p);
                }
            }
            let mut changed: Vec<u32> = Vec::new();
            for &x in &moved {
                let u = unit[x as usize];
                members[u as usize].push(x);
                members[x as usize].clear();
                changed.push(u);
            }
            // Recompute V and n of the changed units and of their neighbours (whose external facet
            // counts changed), as the reference does after every merge.
            let mut touched = changed.clone();
            for &u in &changed {
                for &m in &members[u as usize] {
                    for &p in &partner[m as usize] {
                        if p != NONE && unit[p as usize] != NONE {
                            touched.push(unit[p as usize]);
                        }
                    }
                }
            }
            touched.sort_unstable();
            touched.dedup();
            dirty.clear();
            for &u in &touched {
                let u = u as usize;
                let mut v = 0.0;
                let mut ext = 0u32;
                for &m in &members[u] {
                    v += cells[m as usize].void_volume;
                    dirty.push(m);
                    for &p in &partner[m as usize] {
                        if p != NONE && unit[p as usize] != NONE {
                            dirty.push(p);
                            if unit[p as usize] != u as u32 {
                                ext += 1;
                            }
                        }
                    }
                }
                let n = if members[u].len() > 1 { ext.max(4) } else { 4 };
                body[u] = scale(v, n);
            }
            dirty.extend(moved.iter().copied());
            dirty.sort_unstable();
            dirty.dedup();
            for &c in &dirty {
                best[c as usize] = eval(&unit, &members, &body, c as usize);
            }
        }
    }
    (unit, rounds)
}
