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
pub const LOAD_LEN: usize = 7;

/// Indices into a load.
pub mod load {
    pub const WATER: usize = 0;
    pub const VOLUME: usize = 1;
    pub const SINK: usize = 2;
    pub const PRESSURE_VOLUME: usize = 3;
    pub const INTERFACE: usize = 4;
    pub const DRAINED: usize = 5;
    pub const ALL: usize = 6;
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
}

fn add<const K: usize>(to: &mut [f64; K], from: &[f64; K], f: f64) {
    for k in 0..K {
        to[k] += f * from[k];
    }
}

/// Moves the loads of the old cells (`old`: this rank's cells of its old owned units) onto the new
/// cells (`new`: this rank's cells of its new owned units, in order), conservatively: a new cell
/// that was an old cell (the same four vertices) takes that cell's load; the load of an old cell
/// that is gone goes to its grains in proportion to their surface in it, and each grain gives what
/// it collected to the new cells around it that were not old cells, in proportion to its share of
/// their void (each cell's void split among its grains by their surface in it); when those have
/// no void, to all the new cells around it. Only a grain with no cell of void around it (it left
/// the triangulation) passes its load to every new unmatched cell in proportion to volume
/// (`pooled_water`), and so does an old cell of wall vertices only. Returns the load of every new
/// cell. `owns(id)` tells the grains this rank owns (collective).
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
    let mut wall_cells_water = 0.0;
    for (c, _) in old.iter().zip(&matched_old).filter(|(_, m)| !**m) {
        rep.old_unmatched += 1;
        let total: f64 = c.grain_weights().map(|(_, a)| a).sum();
        if !(total > 0.0) {
            // A cell of wall vertices only (at the box's edges) has no grain to pass its load on.
            add(&mut pool, &c.load, 1.0);
            wall_cells_water += c.load[load::WATER];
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
    let mut counts = [rep.matched_cells, rep.old_unmatched, rep.new_unmatched];
    comm.sum_u64_in_place(&mut counts);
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
        let ld = |w: f64, v: f64| [w, v, 0.1 * w, -2000.0 * v, 1.0, 0.0, 1.0];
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
}
