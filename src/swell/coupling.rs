//! The coupling of the grains' growth to the pore water (docs/method.md §10.2-§10.4), on the
//! cells of the pore units each rank owns: the wetted surface fraction f_w of every grain (the
//! paper's §3.1), the split of the water a grain absorbs over the wet units around it in proportion
//! to its wetted area there (so that the water taken from the pores equals the grains' volume
//! increase), and the conservative remap of the pore water onto a new triangulation.
//!
//! **Per-grain sums over ranks.** A grain's cells may belong to units owned by up to three
//! neighbouring ranks (its own and the two beside it). Each rank sums what its cells give per
//! grain, sends the sums of grains it does not own to both neighbours, and the owner adds them
//! up ([`sum_at_owners`]); the owner's figures then go back to the neighbours
//! ([`share_with_neighbours`]). A contribution nobody claims (a grain owned two slabs away) is an
//! error, never a silent loss.

use super::regions::{Key, Regions};
use crate::par::Comm;
use crate::pore::cells::CellRec;
use rustc_hash::FxHashMap;

/// Errors of the coupling.
#[derive(Debug, thiserror::Error)]
pub enum CouplingError {
    #[error(
        "{unclaimed} per-grain contributions from the pore cells reached no owner: a grain's cells lie two or more \
         slabs away from the rank that owns it (slabs thinner than the pore-unit margin); run on fewer ranks"
    )]
    Unclaimed { unclaimed: u64 },
    #[error("grain {grain}: {what}")]
    Grain { grain: u64, what: String },
}

/// Sums, at each grain's owner, the per-grain values `partials` (sorted by grain id) that the ranks
/// computed from their cells. Returns the totals of the grains this rank owns (`owns(id)`) that
/// any rank contributed to (collective).
pub fn sum_at_owners<const K: usize>(partials: &[(u64, [f64; K])], owns: &dyn Fn(u64) -> bool, comm: &Comm) -> Result<FxHashMap<u64, [f64; K]>, CouplingError> {
    let mut out: FxHashMap<u64, [f64; K]> = FxHashMap::default();
    let mut send = Vec::new();
    let mut sent = 0u64;
    for (g, v) in partials {
        if owns(*g) {
            let e = out.entry(*g).or_insert([0.0; K]);
            for k in 0..K {
                e[k] += v[k];
            }
        } else {
            send.push(*g as f64);
            send.extend_from_slice(v);
            sent += 1;
        }
    }
    let (below, above) = comm.exchange_chain(&send, &send);
    let mut claimed = 0u64;
    for r in below.chunks_exact(K + 1).chain(above.chunks_exact(K + 1)) {
        let g = r[0] as u64;
        if owns(g) {
            let e = out.entry(g).or_insert([0.0; K]);
            for k in 0..K {
                e[k] += r[1 + k];
            }
            claimed += 1;
        }
    }
    let mut c = [sent, claimed];
    comm.sum_u64_in_place(&mut c);
    if c[0] != c[1] {
        return Err(CouplingError::Unclaimed { unclaimed: c[0].saturating_sub(c[1]) });
    }
    Ok(out)
}

/// The values `own` of this rank's grains and those its two neighbours send, by grain id
/// (collective).
pub fn share_with_neighbours<const M: usize>(own: &[(u64, [f64; M])], comm: &Comm) -> FxHashMap<u64, [f64; M]> {
    let mut buf = Vec::with_capacity(own.len() * (M + 1));
    for (g, v) in own {
        buf.push(*g as f64);
        buf.extend_from_slice(v);
    }
    let (below, above) = comm.exchange_chain(&buf, &buf);
    let mut out: FxHashMap<u64, [f64; M]> = own.iter().copied().collect();
    for r in below.chunks_exact(M + 1).chain(above.chunks_exact(M + 1)) {
        let mut v = [0.0; M];
        v.copy_from_slice(&r[1..]);
        out.entry(r[0] as u64).or_insert(v);
    }
    out
}

/// A map's entries sorted by key (a deterministic order for sums and messages).
pub fn sorted<const K: usize>(m: FxHashMap<u64, [f64; K]>) -> Vec<(u64, [f64; K])> {
    let mut v: Vec<(u64, [f64; K])> = m.into_iter().collect();
    v.sort_unstable_by_key(|e| e.0);
    v
}

/// Surface area of grain vertex `k` of cell `c` inside the cell, R^2 Omega [m^2] (0 for a wall
/// vertex).
pub fn grain_area(c: &CellRec, k: usize) -> f64 {
    c.radius[k] * c.radius[k] * c.omega[k]
}

/// One grain's surface in one cell of an owned unit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrainInCell {
    /// Position of the cell among the cells of this rank's owned units.
    pub cell: u32,
    /// Grain id.
    pub grain: u64,
    /// Its surface area in the cell [m^2].
    pub area: f64,
    /// Whether the cell's unit holds water that the grain can take (not air-filled).
    pub wet: bool,
}

/// The grains' surfaces in the cells `cells` (those of this rank's owned units, each with its
/// unit's wetness), and the per-grain partial sums [wetted area, total area] [m^2].
pub fn grain_surfaces<'a>(cells: impl Iterator<Item = (&'a CellRec, bool)>) -> (Vec<GrainInCell>, Vec<(u64, [f64; 2])>) {
    let mut list = Vec::new();
    let mut sums: FxHashMap<u64, [f64; 2]> = FxHashMap::default();
    for (k, (c, wet)) in cells.enumerate() {
        for j in 0..4 {
            if c.radius[j] <= 0.0 {
                continue;
            }
            let a = grain_area(c, j);
            list.push(GrainInCell { cell: k as u32, grain: c.key[j], area: a, wet });
            let e = sums.entry(c.key[j]).or_insert([0.0; 2]);
            if wet {
                e[0] += a;
            }
            e[1] += a;
        }
    }
    (list, sorted(sums))
}

/// What one cell carries through a remap: water, void volume at the start of the interval, the
/// water the grains take from it over the interval, pressure times volume, and its phase as
/// fractions (interface, drained, all) so that a unit made of cells of one phase keeps it exactly.
pub const LOAD_LEN: usize = 8;

/// Indices into a load.
pub mod load {
    pub const WATER: usize = 0;
    pub const VOLUME: usize = 1;
    pub const SINK: usize = 2;
    pub const PRESSURE_VOLUME: usize = 3;
    pub const INTERFACE: usize = 4;
    pub const DRAINED: usize = 5;
    pub const ALL: usize = 6;
    /// The void that can hold water, max(V_void, 0) [m^3] (VOLUME is the signed void).
    pub const CAPACITY: usize = 7;
}

/// An old cell with its load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OldCell {
    pub key: [u64; 4],
    pub radius: [f64; 4],
    pub omega: [f64; 4],
    pub load: [f64; LOAD_LEN],
}

const OLD_LEN: usize = 4 + 4 + 4 + LOAD_LEN;

impl OldCell {
    fn pack(&self, out: &mut Vec<f64>) {
        out.extend(self.key.iter().map(|&k| k as f64));
        out.extend(self.radius);
        out.extend(self.omega);
        out.extend(self.load);
    }

    fn unpack(r: &[f64]) -> Self {
        let a4 = |o: usize| [r[o], r[o + 1], r[o + 2], r[o + 3]];
        let mut load = [0.0; LOAD_LEN];
        load.copy_from_slice(&r[12..12 + LOAD_LEN]);
        Self { key: [r[0] as u64, r[1] as u64, r[2] as u64, r[3] as u64], radius: a4(4), omega: a4(8), load }
    }

    fn grain_weights(&self) -> impl Iterator<Item = (u64, f64)> + '_ {
        (0..4).filter(|&j| self.radius[j] > 0.0).map(|j| (self.key[j], self.radius[j] * self.radius[j] * self.omega[j]))
    }
}

/// What a remap did, summed over ranks.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct RemapReport {
    /// New cells that are cells of the old triangulation too (their load moves unchanged).
    pub matched_cells: u64,
    /// Old cells that are gone; their load went through their grains to the new cells around them.
    pub old_unmatched: u64,
    /// New cells that took a share through their grains.
    pub new_unmatched: u64,
    /// Water that found no new cell around its grains and was spread over every new cell [m^3].
    pub pooled_water: f64,
    /// The part of `pooled_water` from old cells with no grain vertex (wall vertices only) [m^3].
    pub pooled_from_wall_cells: f64,
    /// Regions of changed cells (old cells gone and new cells new, joined by facets; see
    /// [`super::regions`]), summed over rebuilds.
    pub regions: u64,
    /// Cells (old and new) of the largest region, the largest over rebuilds.
    pub largest_region_cells: u64,
    /// New cells of regions with no old cell (they start dry at their own void) [-].
    pub new_only_region_cells: u64,
    /// The largest |V_new / V_old - 1| of a region's void over the interval [-].
    pub region_void_change_max: f64,
}

fn add<const K: usize>(to: &mut [f64; K], from: &[f64; K], f: f64) {
    for k in 0..K {
        to[k] += f * from[k];
    }
}

/// The water and void of the changed cells, kept per region ([`super::regions`]): sets WATER,
/// VOLUME and CAPACITY of the new cells that are new (`!matched_new`) in `loads`, where the grains'
/// transfer left its estimates, and puts the water and void of regions with no new cell into
/// `pool`. A new cell's start void is its own void less its share of the region's change over the
/// interval (a transfer through single grains moved void between units and made squeezes the
/// grains never made); its water is the grains' estimate of its saturation times that void,
/// corrected so that the region keeps its water within 0 <= water <= void. Returns the pooled
/// water of old cells of wall vertices only (collective).
#[allow(clippy::too_many_arguments)]
fn keep_regions(
    old: &[OldCell],
    new: &[&CellRec],
    matched_old: &[bool],
    matched_new: &[bool],
    loads: &mut [[f64; LOAD_LEN]],
    pool: &mut [f64; LOAD_LEN],
    rep: &mut RemapReport,
    comm: &Comm,
) -> f64 {
    // The grains' pool holds the water and void of old cells that are in regions now: only the
    // regions that keep nothing give theirs to the pool.
    pool[load::WATER] = 0.0;
    pool[load::VOLUME] = 0.0;
    pool[load::CAPACITY] = 0.0;
    let mut wall_cells_water = 0.0;
    let old_gone: Vec<usize> = (0..old.len()).filter(|&j| !matched_old[j]).collect();
    let new_new: Vec<usize> = (0..new.len()).filter(|&k| !matched_new[k]).collect();
    let keys: Vec<Key> = old_gone.iter().map(|&j| old[j].key).chain(new_new.iter().map(|&k| new[k].key)).collect();
    let reg = Regions::of(&keys, comm);
    let n_old = old_gone.len();
    // Per region: old void (signed), old water, new void (signed), old cells, new cells, new void
    // that can hold water.
    const X0: usize = 0;
    const W0: usize = 1;
    const X1: usize = 2;
    const N0: usize = 3;
    const N1: usize = 4;
    const P1: usize = 5;
    let rows: Vec<[f64; 6]> = old_gone
        .iter()
        .map(|&j| [old[j].load[load::VOLUME], old[j].load[load::WATER], 0.0, 1.0, 0.0, 0.0])
        .chain(new_new.iter().map(|&k| [0.0, 0.0, new[k].void_volume, 0.0, 1.0, new[k].void_volume.max(0.0)]))
        .collect();
    let tot = reg.sums(&rows, comm);
    // A region with no new cell keeps nothing: its water and void go to the pool.
    for (i, &j) in old_gone.iter().enumerate() {
        if tot[&reg.label[i]][N1] == 0.0 {
            let c = &old[j];
            pool[load::WATER] += c.load[load::WATER];
            pool[load::VOLUME] += c.load[load::VOLUME];
            pool[load::CAPACITY] += c.load[load::CAPACITY];
            if c.grain_weights().next().is_none() {
                wall_cells_water += c.load[load::WATER];
            }
        }
    }
    // A new cell's start void: its own, less its share of the region's change over the interval
    // (shared by the void that can hold water), so the region starts with its old void and
    // deforms by its own change, spread over its cells. Its water: the grains' estimate of its
    // saturation times that void (a cell among saturated cells only is full), then corrected below.
    let mut void_change = 0.0f64;
    let mut est = vec![[0.0; 3]; keys.len()];
    for (n, &k) in new_new.iter().enumerate() {
        let i = n_old + n;
        let t = &tot[&reg.label[i]];
        let x = new[k].void_volume;
        let l = &loads[k];
        let (v0, s) = if t[N0] == 0.0 {
            rep.new_only_region_cells += 1;
            (x, 0.0)
        } else {
            if t[X0] > 0.0 {
                void_change = void_change.max((t[X1] / t[X0] - 1.0).abs());
            }
            let share = if t[P1] > 0.0 { x.max(0.0) / t[P1] } else { 1.0 / t[N1] };
            let s = if l[load::INTERFACE] == 0.0 && l[load::DRAINED] == 0.0 {
                1.0
            } else if l[load::CAPACITY] > 0.0 {
                l[load::WATER] / l[load::CAPACITY]
            } else if t[X0] > 0.0 {
                t[W0] / t[X0]
            } else {
                0.0
            };
            (x + (t[X0] - t[X1]) * share, s.clamp(0.0, 1.0))
        };
        loads[k][load::VOLUME] = v0;
        loads[k][load::CAPACITY] = v0.max(0.0);
        let w = s * v0.max(0.0);
        est[i] = [w, v0.max(0.0) - w, w];
    }
    // The correction: what the estimates miss of the region's water goes into the cells' room
    // (void less water), what they have too much comes out of their water, each in proportion;
    // a region of new cells only starts dry. The region's water is kept in every case.
    let est_tot = reg.sums(&est, comm);
    for (n, &k) in new_new.iter().enumerate() {
        let i = n_old + n;
        let (t, e) = (&tot[&reg.label[i]], &est_tot[&reg.label[i]]);
        let [w, room, take] = est[i];
        let d = t[W0] - e[0];
        loads[k][load::WATER] = if t[N0] == 0.0 {
            0.0
        } else if d > 0.0 && d < e[1] {
            w + room * (d / e[1])
        } else if d > 0.0 && e[0] + e[1] > 0.0 {
            // More water than void: the region's sliver cells (V_void < 0, no water) take void
            // but give none. Every cell fills evenly beyond its void, and its unit starts full
            // of it (the flow squeezes the excess out over the interval).
            (w + room) * (t[W0] / (e[0] + e[1]))
        } else if d < 0.0 && e[2] > 0.0 {
            w + take * (d / e[2]).max(-1.0)
        } else {
            w
        };
    }
    let (regions, largest) = reg.counts(comm);
    rep.regions = regions;
    rep.largest_region_cells = largest;
    let mut vc = [void_change];
    comm.max_in_place(&mut vc);
    rep.region_void_change_max = vc[0];
    wall_cells_water
}

/// Moves the loads of the old cells (`old`: this rank's cells of its old owned units) onto the new
/// cells (`new`: this rank's cells of its new owned units, in order), conservatively: a new cell
/// that was an old cell (the same four vertices) takes that cell's load. The changed cells (old
/// cells that are gone, new cells that are new) form regions joined by their facets
/// ([`super::regions`]); each region keeps its void and water (`keep_regions`). The estimate and the
/// other loads (sink, p V, phase) go through the grains: the load of an old cell that is gone goes
/// to its grains in proportion to their surface in it, and each grain gives what it collected to
/// the new cells around it that were not old cells, in proportion to its share of their void (each
/// cell's void split among its grains by their surface in it); when those have no void, to all the
/// new cells around it. Only a grain with no cell of void around it (it left the triangulation)
/// passes those loads to every new unmatched cell in proportion to volume, and so does an old cell
/// of wall vertices only; a region with no new cell passes its water and void there too
/// (`pooled_water`). Returns the load of every new cell. `owns(id)` tells the grains this rank
/// owns (collective).
pub fn remap(old: &[OldCell], new: &[&CellRec], owns: &dyn Fn(u64) -> bool, comm: &Comm) -> Result<(Vec<[f64; LOAD_LEN]>, RemapReport), CouplingError> {
    // Every rank sees its neighbours' old cells: a new cell's old twin can be held one slab away.
    let mut buf = Vec::with_capacity(old.len() * OLD_LEN);
    for c in old {
        c.pack(&mut buf);
    }
    let (below, above) = comm.exchange_chain(&buf, &buf);
    let nb: [Vec<OldCell>; 2] = [below.chunks_exact(OLD_LEN).map(OldCell::unpack).collect(), above.chunks_exact(OLD_LEN).map(OldCell::unpack).collect()];
    let mut index: FxHashMap<[u64; 4], (u8, u32)> = FxHashMap::default();
    for (src, list) in [(0u8, old), (1, &nb[0][..]), (2, &nb[1][..])] {
        for (k, c) in list.iter().enumerate() {
            index.entry(c.key).or_insert((src, k as u32));
        }
    }
    let mut loads = vec![[0.0; LOAD_LEN]; new.len()];
    let mut twin = vec![[0.0; LOAD_LEN]; new.len()];
    let mut matched_new = vec![false; new.len()];
    let mut matched_old = vec![false; old.len()];
    let mut tell: [Vec<f64>; 2] = [Vec::new(), Vec::new()];
    let mut rep = RemapReport::default();
    for (k, c) in new.iter().enumerate() {
        if let Some(&(src, j)) = index.get(&c.key) {
            let from = match src {
                0 => {
                    matched_old[j as usize] = true;
                    &old[j as usize]
                }
                s => {
                    tell[s as usize - 1].push(j as f64);
                    &nb[s as usize - 1][j as usize]
                }
            };
            loads[k] = from.load;
            twin[k] = from.load;
            matched_new[k] = true;
            rep.matched_cells += 1;
        }
    }
    // The neighbours say which of this rank's old cells they matched.
    let (from_below, from_above) = comm.exchange_chain(&tell[0], &tell[1]);
    for &j in from_below.iter().chain(&from_above) {
        matched_old[j as usize] = true;
    }
    // Old cells that are gone: their loads to their grains.
    let mut budget: FxHashMap<u64, [f64; LOAD_LEN]> = FxHashMap::default();
    let mut pool = [0.0; LOAD_LEN];
    for (c, _) in old.iter().zip(&matched_old).filter(|(_, m)| !**m) {
        rep.old_unmatched += 1;
        let total: f64 = c.grain_weights().map(|(_, a)| a).sum();
        if !(total > 0.0) {
            // A cell of wall vertices only (at the box's edges) has no grain to pass its load on.
            add(&mut pool, &c.load, 1.0);
            continue;
        }
        for (g, a) in c.grain_weights() {
            add(budget.entry(g).or_insert([0.0; LOAD_LEN]), &c.load, a / total);
        }
    }
    let budget = sum_at_owners(&sorted(budget), owns, comm)?;
    // The new unmatched cells' void per grain: each cell's void shared among its grains by their
    // surface in it. A grain's load goes out by that share, so a cell takes water in proportion
    // to its void (the saturation around the grain carries over, where a share by surface would
    // overfill the cells whose void is small for their surface); a cell with no void takes none.
    let void_share = |c: &CellRec, j: usize| {
        let total: f64 = (0..4).filter(|&k| c.radius[k] > 0.0).map(|k| grain_area(c, k)).sum();
        if c.void_volume > 0.0 && total > 0.0 {
            c.void_volume * grain_area(c, j) / total
        } else {
            0.0
        }
    };
    // Per grain: its share of the void of the new unmatched cells, and of all new cells around it.
    let mut surf: FxHashMap<u64, [f64; 2]> = FxHashMap::default();
    for (c, &m) in new.iter().zip(&matched_new) {
        rep.new_unmatched += !m as u64;
        for j in 0..4 {
            if c.radius[j] > 0.0 {
                let e = surf.entry(c.key[j]).or_insert([0.0; 2]);
                e[1] += void_share(c, j);
                if !m {
                    e[0] += void_share(c, j);
                }
            }
        }
    }
    let surf_tot = sum_at_owners(&sorted(surf), owns, comm)?;
    // A grain's budget goes to the new unmatched cells around it; where those have no void, to all
    // the new cells around it (so the water stays next to the grain); only a grain with no new
    // cell of void around it (it left the triangulation) sends it to the pool.
    let (mut to_new, mut to_any) = (Vec::new(), Vec::new());
    for (g, b) in sorted(budget) {
        let s = surf_tot.get(&g).copied().unwrap_or([0.0; 2]);
        let (list, total) = if s[0] > 0.0 { (&mut to_new, s[0]) } else { (&mut to_any, s[1]) };
        if total > 0.0 {
            let mut r = b;
            for x in r.iter_mut() {
                *x /= total;
            }
            list.push((g, r));
        } else {
            add(&mut pool, &b, 1.0);
        }
    }
    let (to_new, to_any) = (share_with_neighbours(&to_new, comm), share_with_neighbours(&to_any, comm));
    for (k, c) in new.iter().enumerate() {
        for j in 0..4 {
            if c.radius[j] > 0.0 {
                let r = if matched_new[k] { None } else { to_new.get(&c.key[j]) };
                if let Some(r) = r.or_else(|| to_any.get(&c.key[j])) {
                    add(&mut loads[k], r, void_share(c, j));
                }
            }
        }
    }
    // Water and void stay in their regions; a kept cell keeps its own.
    for k in (0..new.len()).filter(|&k| matched_new[k]) {
        for q in [load::WATER, load::VOLUME, load::CAPACITY] {
            loads[k][q] = twin[k][q];
        }
    }
    let wall_cells_water = keep_regions(old, new, &matched_old, &matched_new, &mut loads, &mut pool, &mut rep, comm);
    // The pool over the new unmatched cells (every new cell if none), by void volume.
    // One reduction: the pool's loads, then the water of the wall-only cells in it.
    let mut p = pool.to_vec();
    p.push(wall_cells_water);
    comm.sum_in_place(&mut p);
    rep.pooled_from_wall_cells = p.pop().expect("pushed above");
    rep.pooled_water = p[load::WATER];
    if p.iter().any(|&x| x != 0.0) {
        let mut nu = [rep.new_unmatched];
        comm.sum_u64_in_place(&mut nu);
        let any_unmatched = nu[0] > 0;
        let take = |k: usize| !any_unmatched || !matched_new[k];
        let mut vol = [new.iter().enumerate().filter(|(k, _)| take(*k)).map(|(_, c)| c.void_volume.max(0.0)).sum::<f64>()];
        comm.sum_in_place(&mut vol);
        if vol[0] > 0.0 {
            for (k, c) in new.iter().enumerate() {
                if take(k) {
                    let f = c.void_volume.max(0.0) / vol[0];
                    for (x, &q) in loads[k].iter_mut().zip(&p) {
                        *x += f * q;
                    }
                }
            }
        }
    }
    let mut counts = [rep.matched_cells, rep.old_unmatched, rep.new_unmatched, rep.new_only_region_cells];
    comm.sum_u64_in_place(&mut counts);
    rep.new_only_region_cells = counts[3];
    rep.matched_cells = counts[0];
    rep.old_unmatched = counts[1];
    rep.new_unmatched = counts[2];
    Ok((loads, rep))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(key: [u64; 4], radius: [f64; 4], omega: [f64; 4], void: f64) -> CellRec {
        let mut c = CellRec::default();
        c.key = key;
        c.radius = radius;
        c.omega = omega;
        c.void_volume = void;
        c
    }

    #[test]
    fn a_remap_onto_the_same_cells_moves_nothing_and_a_flip_conserves_the_load() {
        let comm = Comm::local();
        let r = [1e-4; 4];
        let om = [0.5, 0.6, 0.7, 0.8];
        let ld = |w: f64, v: f64| [w, v, 0.1 * w, -2000.0 * v, 1.0, 0.0, 1.0, v];
        let old = vec![
            OldCell { key: [0, 1, 2, 3], radius: r, omega: om, load: ld(1e-12, 2e-12) },
            OldCell { key: [1, 2, 3, 4], radius: r, omega: om, load: ld(3e-12, 3e-12) },
        ];
        let a = rec([0, 1, 2, 3], r, om, 2e-12);
        let b = rec([1, 2, 3, 4], r, om, 3e-12);
        let (loads, rep) = remap(&old, &[&a, &b], &|_| true, &comm).unwrap();
        assert_eq!(loads[0], old[0].load);
        assert_eq!(loads[1], old[1].load);
        assert_eq!(rep.matched_cells, 2);
        // A 2-3 flip: the two cells become three around the edge (0, 4).
        let c: Vec<CellRec> = [[0, 1, 2, 4], [0, 1, 3, 4], [0, 2, 3, 4]].iter().map(|&k| rec(k, r, om, 1.5e-12)).collect();
        let refs: Vec<&CellRec> = c.iter().collect();
        let (loads, rep) = remap(&old, &refs, &|_| true, &comm).unwrap();
        assert_eq!((rep.matched_cells, rep.old_unmatched, rep.new_unmatched), (0, 2, 3));
        for q in 0..LOAD_LEN {
            let before: f64 = old.iter().map(|c| c.load[q]).sum();
            let after: f64 = loads.iter().map(|l| l[q]).sum();
            assert!((after - before).abs() <= 1e-15 * before.abs().max(1e-30), "{q}: {after} vs {before}");
        }
        assert_eq!(rep.pooled_water, 0.0);
    }

    /// Two flips apart, one among the cells of a saturated unit with a sliver (negative void), one
    /// among cells of a half-full unit whose void grew by 10 % over the interval; a kept cell
    /// between them. Each region keeps its void and its water; the saturated one stays full as a
    /// whole; no cell holds more water than void, or less than none; the kept cell keeps its load.
    #[test]
    fn each_region_keeps_its_void_and_water_and_a_saturated_one_stays_full() {
        let comm = Comm::local();
        let r = [1e-4; 4];
        let om = [0.5, 0.6, 0.7, 0.8];
        // [water, void (signed), sink, p V, interface, drained, all, capacity]
        // A saturated unit of void 3e-12 - 1e-12 holds 2e-12, split by the void that can hold it.
        let sat = |w: f64, v: f64| [w, v, 0.0, -2000.0 * v.max(0.0), 0.0, 0.0, 1.0, v.max(0.0)];
        let half = |v: f64| [0.5 * v, v, 0.0, -2500.0 * v, 1.0, 0.0, 1.0, v];
        let old = vec![
            OldCell { key: [0, 1, 2, 3], radius: r, omega: om, load: sat(2e-12, 3e-12) },
            OldCell { key: [1, 2, 3, 4], radius: r, omega: om, load: sat(0.0, -1e-12) },
            OldCell { key: [20, 21, 22, 23], radius: r, omega: om, load: half(2e-12) },
            OldCell { key: [21, 22, 23, 24], radius: r, omega: om, load: half(2e-12) },
            OldCell { key: [40, 41, 42, 43], radius: r, omega: om, load: sat(1e-12, 1e-12) },
        ];
        let mut new: Vec<CellRec> = [[0, 1, 2, 4], [0, 1, 3, 4], [0, 2, 3, 4]].iter().zip([1.2e-12, 1.0e-12, -0.2e-12]).map(|(&k, v)| rec(k, r, om, v)).collect();
        new.extend([[20, 21, 22, 24], [20, 21, 23, 24], [20, 22, 23, 24]].iter().map(|&k| rec(k, r, om, 4.4e-12 / 3.0)));
        new.push(rec([40, 41, 42, 43], r, om, 1.05e-12));
        let refs: Vec<&CellRec> = new.iter().collect();
        let (loads, rep) = remap(&old, &refs, &|_| true, &comm).unwrap();
        assert_eq!((rep.matched_cells, rep.old_unmatched, rep.new_unmatched, rep.regions), (1, 4, 6, 2));
        assert_eq!(rep.largest_region_cells, 5);
        let sum = |ks: std::ops::Range<usize>, q: usize| ks.map(|k| loads[k][q]).sum::<f64>();
        // The saturated region: its old void 2e-12 and water 2e-12, full as a whole.
        assert!((sum(0..3, load::VOLUME) - 2e-12).abs() < 1e-27);
        assert!((sum(0..3, load::WATER) - 2e-12).abs() < 1e-27);
        for l in &loads[0..3] {
            assert!(l[load::WATER] >= 0.0 && l[load::WATER] <= l[load::VOLUME].max(0.0) * (1.0 + 1e-15), "{l:?}");
        }
        // The half-full region: void 4e-12 at the start (its new cells' 4.4e-12 less the change),
        // water 2e-12, spread evenly.
        assert!((sum(3..6, load::VOLUME) - 4e-12).abs() < 1e-27);
        assert!((sum(3..6, load::WATER) - 2e-12).abs() < 1e-27);
        for l in &loads[3..6] {
            assert!(l[load::WATER] >= 0.0 && l[load::WATER] <= l[load::VOLUME], "{l:?}");
        }
        assert!((rep.region_void_change_max - 0.1).abs() < 1e-12, "{}", rep.region_void_change_max);
        assert_eq!(loads[6], old[4].load);
    }
}
