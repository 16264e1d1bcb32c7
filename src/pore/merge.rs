//! The order-independent merge of cells into pore units (docs/method.md §6.2-6.3), distributed
//! over the slabs: each rank merges the cells it keeps (its slab and a margin) and decides only for
//! the cells it owns; no rank holds the whole network.
//!
//! **The rule** (as in [`super::units`]): at each level C of the criterion schedule, rounds in which
//! every unmerged cell picks its best candidate (throat radius over the smaller body radius of the
//! two units, ties to the lowest global cell id) from the state at the start of the round; a cell
//! whose pick is a merged unit joins it, two unmerged cells that pick each other form a unit
//! labelled by the lower one, all picks of a round applied together.
//!
//! **Distribution.** A cell's pick depends on its neighbours' units (their cells, volume and
//! number of external facets), which lie within one unit's reach of the cell. So each rank
//! evaluates the picks of its own cells on its kept cells, and two messages per round keep the
//! halo copies exact: the picks of own cells whose target another rank owns (so that a pair across
//! a slab face is formed by both sides alike), and the new unit of every own cell that moved and
//! that a neighbour keeps. Whether any rank still has a pick is reduced over all ranks, so every
//! rank runs the same rounds as one rank would. A unit is *whole* on a rank when none of its
//! cells faces a cell beyond the kept ones; then its volume, facet count and size are exact there.
//! Every candidate an own cell computes while it is alone is checked to have read whole units
//! only, and the units of the own cells must be whole at the end; otherwise the merge names the
//! cell (the margin is too thin). The outcome is therefore the one-rank outcome bit for bit: a
//! function of the geometry and the global ids alone.
//!
//! **Numbering.** Units are numbered by their representative (lowest) cell in global cell order;
//! a rank owns the units whose representative it owns, so their ids are contiguous, and the owner
//! tells the neighbour the id of every unit that reaches into its slab.

use super::cells::CellRec;
use super::shape::shape;
use super::units::{criterion_schedule, BOUNDARY, MISSING, NO_UNIT};
use crate::case::PoresSection;
use crate::par::Comm;
use rustc_hash::FxHashMap;
use std::ops::Range;

const NONE: u32 = u32::MAX;
const MAX_ROUNDS: usize = 12;
/// Label of a cell outside the network.
const OUT: u64 = u64::MAX;

/// The cells one rank merges: the kept cells in global cell order.
#[derive(Debug, Clone)]
pub struct MergeSet<'a> {
    pub cells: &'a [CellRec],
    /// Per cell and facet: the neighbour's index in `cells`, [`BOUNDARY`] or [`MISSING`].
    pub partner: &'a [[u32; 4]],
    /// Whether the cell belongs to the network (`pores.walls`).
    pub in_net: &'a [bool],
    /// Global cell id of each kept cell, ascending.
    pub gid: &'a [u64],
    /// Positions of this rank's own cells in `cells`.
    pub owned: Range<usize>,
    /// For each own cell: whether the rank below / above keeps it.
    pub near: &'a [(bool, bool)],
}

/// What one rank learns from the merge.
#[derive(Debug, Clone, Default)]
pub struct MergeOutcome {
    /// Unit global id of each own cell, or [`NO_UNIT`].
    pub unit_of_owned: Vec<u64>,
    /// The units this rank owns (their representative cell is its own).
    pub owned_units: Range<u64>,
    /// Cells of each owned unit.
    pub unit_cells: Vec<u32>,
    /// Rounds run (the same on every rank).
    pub rounds: usize,
}

/// A unit reaches beyond the cells a rank keeps: the global id of one of its cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BeyondMargin {
    pub cell: u64,
}

#[derive(Debug, Clone)]
struct Unit {
    /// Kept members, ascending.
    members: Vec<u32>,
    /// chi(n) V^(1/3) \[m\].
    body: f64,
    /// No member faces a cell beyond the kept ones: V, n and the size are exact.
    whole: bool,
}

struct State<'a> {
    set: MergeSet<'a>,
    cap: usize,
    /// Label (global id of the founding cell) of each kept cell, or [`OUT`].
    label: Vec<u64>,
    /// Merged units (two cells or more) by label.
    units: FxHashMap<u64, Unit>,
    /// Body radius of each cell alone (n = 4).
    single: Vec<f64>,
    local: FxHashMap<u64, u32>,
}

fn body_radius(v: f64, n: u32) -> f64 {
    shape(n).chi * v.max(0.0).cbrt()
}

fn valid(p: u32) -> bool {
    p != BOUNDARY && p != MISSING
}

impl State<'_> {
    fn size(&self, label: u64) -> usize {
        self.units.get(&label).map_or(1, |u| u.members.len())
    }

    fn body(&self, label: u64, cell: usize) -> f64 {
        self.units.get(&label).map_or(self.single[cell], |u| u.body)
    }

    fn is_single(&self, c: usize) -> bool {
        self.label[c] == self.set.gid[c] && !self.units.contains_key(&self.label[c])
    }

    /// Best candidate of own cell `c`: (ratio, neighbour cell, its unit's label), and whether it
    /// read a unit that is not whole here (then it may differ from the one-rank candidate).
    fn eval(&self, c: usize) -> ((f64, u32, u64), bool) {
        let mut best = (0.0, NONE, OUT);
        if !self.is_single(c) {
            return (best, false);
        }
        let mut inexact = false;
        let gid = self.set.gid;
        for i in 0..4 {
            let p = self.set.partner[c][i];
            if !valid(p) {
                continue;
            }
            let t = self.label[p as usize];
            if t == OUT || t == self.label[c] {
                continue;
            }
            inexact |= self.units.get(&t).is_some_and(|u| !u.whole);
            if self.size(t) >= self.cap {
                continue;
            }
            let denom = self.single[c].min(self.body(t, p as usize));
            if denom <= 0.0 {
                continue;
            }
            let ratio = self.set.cells[c].throat_radius[i] / denom;
            if ratio > best.0 || (ratio == best.0 && (best.1 == NONE || gid[p as usize] < gid[best.1 as usize])) {
                best = (ratio, p, t);
            }
        }
        inexact |= self.set.partner[c].contains(&MISSING);
        (best, inexact)
    }

    /// Puts cell `x` into the unit `label` (it was alone).
    fn join(&mut self, x: u32, label: u64) {
        self.label[x as usize] = label;
        let founder = self.local.get(&label).copied().filter(|&f| self.label[f as usize] == label && f != x);
        let u = self.units.entry(label).or_insert_with(|| Unit { members: founder.into_iter().collect(), body: 0.0, whole: false });
        if let Err(i) = u.members.binary_search(&x) {
            u.members.insert(i, x);
        }
    }

    /// V and n of the unit `label` from its kept members, in global cell order.
    fn refresh(&mut self, label: u64) {
        let Some(u) = self.units.get(&label) else { return };
        let (mut v, mut ext, mut whole) = (0.0, 0u32, true);
        for &m in &u.members {
            v += self.set.cells[m as usize].void_volume;
            for &p in &self.set.partner[m as usize] {
                whole &= p != MISSING;
                if valid(p) && self.label[p as usize] != OUT && self.label[p as usize] != label {
                    ext += 1;
                }
            }
        }
        let u = self.units.get_mut(&label).expect("present");
        u.body = body_radius(v, ext.max(4));
        u.whole = whole;
    }

    /// Whether the unit of kept cell `c` is whole here.
    fn complete(&self, c: usize) -> bool {
        self.units.get(&self.label[c]).is_none_or(|u| u.whole)
    }
}

/// Routes `rec` to the rank below and/or above.
pub(crate) fn route(near: (bool, bool), rec: &[f64], down: &mut Vec<f64>, up: &mut Vec<f64>) {
    if near.0 {
        down.extend_from_slice(rec);
    }
    if near.1 {
        up.extend_from_slice(rec);
    }
}

/// Merges the kept cells of `set` (collective: every rank calls it with its own set).
pub fn merge(set: MergeSet, s: &PoresSection, comm: &Comm) -> Result<MergeOutcome, BeyondMargin> {
    let nc = set.cells.len();
    let (gid, near_of) = (set.gid, set.near);
    let owned = set.owned.clone();
    let label: Vec<u64> = (0..nc).map(|c| if set.in_net[c] && gid[c] != OUT { gid[c] } else { OUT }).collect();
    let single: Vec<f64> = set.cells.iter().map(|r| body_radius(r.void_volume, 4)).collect();
    let local: FxHashMap<u64, u32> = gid.iter().enumerate().filter(|(_, &g)| g != OUT).map(|(k, &g)| (g, k as u32)).collect();
    let mut st = State { set, cap: s.max_cells_per_unit as usize, label, units: FxHashMap::default(), single, local };
    let near = |c: usize| near_of[c - owned.start];
    let mut rounds = 0;
    // The lowest own cell whose candidate, while it was alone, read a unit not whole here.
    let mut beyond = OUT;
    if s.merge {
        let (mut best, mut inexact): (Vec<(f64, u32, u64)>, Vec<bool>) = owned.clone().map(|c| st.eval(c)).unzip();
        let mut pick: Vec<(u32, u64)> = vec![(NONE, OUT); owned.len()];
        for level in criterion_schedule(s.final_ratio) {
            for _ in 0..MAX_ROUNDS {
                rounds += 1;
                let mut any = false;
                let (mut down, mut up) = (Vec::new(), Vec::new());
                for (k, c) in owned.clone().enumerate() {
                    if inexact[k] {
                        beyond = beyond.min(gid[c]);
                    }
                    pick[k] = if best[k].1 != NONE && best[k].0 > level {
                        any = true;
                        let p = best[k].1 as usize;
                        // A pick into another rank's cell: that rank forms the pair too.
                        if !owned.contains(&p) {
                            route((p < owned.start, p >= owned.end), &[gid[c] as f64, gid[p] as f64], &mut down, &mut up);
                        }
                        (best[k].1, best[k].2)
                    } else {
                        (NONE, OUT)
                    };
                }
                if !comm.any(any) {
                    break;
                }
                let (below, above) = comm.exchange_chain(&down, &up);
                let mine = |p: usize| -> Option<usize> { owned.contains(&p).then(|| p - owned.start) };
                // Every pick against the state at the start of the round.
                let mut moved: Vec<(u32, u64)> = Vec::new();
                for (k, c) in owned.clone().enumerate() {
                    let (p, t) = pick[k];
                    if p == NONE {
                        continue;
                    }
                    if st.size(t) > 1 {
                        moved.push((c as u32, t));
                    } else if let Some(kp) = mine(p as usize) {
                        if pick[kp].0 == c as u32 && gid[c] < gid[p as usize] {
                            moved.push((p, gid[c]));
                        }
                    }
                }
                for r in below.chunks_exact(2).chain(above.chunks_exact(2)) {
                    let (cg, pg) = (r[0] as u64, r[1] as u64);
                    let (Some(&c), Some(&p)) = (st.local.get(&cg), st.local.get(&pg)) else { continue };
                    if let Some(kp) = mine(p as usize) {
                        if pick[kp].0 == c && cg < pg {
                            moved.push((p, cg));
                        }
                    }
                }
                // The new units of own cells that a neighbour keeps.
                let (mut down, mut up) = (Vec::new(), Vec::new());
                for &(x, l) in &moved {
                    route(near(x as usize), &[gid[x as usize] as f64, l as f64], &mut down, &mut up);
                }
                let (below, above) = comm.exchange_chain(&down, &up);
                for r in below.chunks_exact(2).chain(above.chunks_exact(2)) {
                    if let Some(&y) = st.local.get(&(r[0] as u64)) {
                        moved.push((y, r[1] as u64));
                    }
                }
                let mut changed: Vec<u64> = Vec::with_capacity(moved.len());
                for &(x, l) in &moved {
                    st.join(x, l);
                    changed.push(l);
                }
                // V and n of the changed units and of their neighbours (whose external facet
                // counts changed); then the picks of the cells around them.
                let mut touched = changed.clone();
                for &l in &changed {
                    for &m in &st.units[&l].members {
                        for &p in &st.set.partner[m as usize] {
                            if valid(p) && st.label[p as usize] != OUT {
                                touched.push(st.label[p as usize]);
                            }
                        }
                    }
                }
                touched.sort_unstable();
                touched.dedup();
                let mut dirty: Vec<u32> = moved.iter().map(|&(x, _)| x).collect();
                for &l in &touched {
                    st.refresh(l);
                    if let Some(u) = st.units.get(&l) {
                        for &m in &u.members {
                            dirty.push(m);
                            dirty.extend(st.set.partner[m as usize].iter().copied().filter(|&p| valid(p)));
                        }
                    } else if let Some(&c) = st.local.get(&l) {
                        dirty.push(c);
                        dirty.extend(st.set.partner[c as usize].iter().copied().filter(|&p| valid(p)));
                    }
                }
                dirty.sort_unstable();
                dirty.dedup();
                for &c in &dirty {
                    if let Some(k) = mine(c as usize) {
                        (best[k], inexact[k]) = st.eval(c as usize);
                    }
                }
            }
        }
    }
    // The units of the own cells must be whole here (their numbering and cell counts).
    for c in owned.clone() {
        if st.label[c] != OUT && !st.complete(c) {
            beyond = beyond.min(gid[c]);
        }
    }
    let beyond = comm.min_u64(beyond);
    if beyond != OUT {
        return Err(BeyondMargin { cell: beyond });
    }
    // Numbering by representative cell; the owner tells the neighbours of units reaching them.
    let rep = |c: usize| st.units.get(&st.label[c]).map_or(c as u32, |u| u.members[0]);
    let reps: Vec<usize> = owned.clone().filter(|&c| st.label[c] != OUT && rep(c) == c as u32).collect();
    let first = comm.exclusive_offset(reps.len() as u64);
    let mut id_of: FxHashMap<u64, u64> = FxHashMap::default();
    let (mut down, mut up) = (Vec::new(), Vec::new());
    let mut unit_cells = Vec::with_capacity(reps.len());
    for (k, &c) in reps.iter().enumerate() {
        let (l, id) = (st.label[c], first + k as u64);
        id_of.insert(l, id);
        let members = st.units.get(&l).map_or(&[][..], |u| &u.members[..]);
        unit_cells.push(members.len().max(1) as u32);
        let to = (members.iter().any(|&m| (m as usize) < owned.start), members.iter().any(|&m| m as usize >= owned.end));
        route(to, &[l as f64, id as f64], &mut down, &mut up);
    }
    let (below, above) = comm.exchange_chain(&down, &up);
    for r in below.chunks_exact(2).chain(above.chunks_exact(2)) {
        id_of.insert(r[0] as u64, r[1] as u64);
    }
    let unit_of_owned = owned.clone().map(|c| if st.label[c] == OUT { NO_UNIT } else { id_of[&st.label[c]] }).collect();
    Ok(MergeOutcome { unit_of_owned, owned_units: first..first + reps.len() as u64, unit_cells, rounds })
}
