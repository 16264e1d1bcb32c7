//! Quasi-static drainage by invasion percolation (docs/method.md §9.9): the limit of the paper's
//! Fig. 5 in which the flow is much faster than anything else, so the water is in capillary
//! equilibrium at every capillary pressure pc = p_air - p_w.
//!
//! **Method.** As pc rises, air enters a unit touching the air reservoir when pc exceeds its
//! threshold pressure, and a unit next to an invaded one when pc exceeds the entry pressure of the
//! throat between them. With trapping (default), a cluster of water-filled units that no path of
//! water-filled units links to a water reservoir keeps its water. The exact event-driven sequence
//! is invasion percolation: always invade the accessible unit of lowest entry pressure; the
//! capillary pressure of an event is the running maximum of the entries. Trapping is applied after
//! the sequence by the reverse sweep of Masson (2016): adding the units back to the water phase in
//! reverse order with a union-find, a unit whose water cluster has no reservoir at the moment it was
//! invaded was in fact trapped (and so was every unit the air reached only through it), which
//! gives exactly the sequence of invasion percolation with trapping. An invaded unit holds the
//! saturation S_i(pc) of its own pc(s) law (Eq. 1, inverted); a water-filled unit, trapped or not,
//! holds s = 1.
//!
//! **Where it runs.** On rank 0 over the gathered units and throats (O(N log N)); the per-unit
//! result is scattered back. Every decision uses the assembly's values only, so the result is the
//! same on any rank count.

use super::clusters::UnionFind;
use super::two_phase::{Role, TwoPhase, UnitPhase};
use crate::case::{PcSteps, QuasiStaticSection};
use crate::par::Comm;
use crate::pore::shape::PcS;
use std::cmp::Reverse;
use std::collections::BinaryHeap;

/// A point of the pc-S curve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct CurvePoint {
    /// Capillary pressure \[Pa\].
    pub pc: f64,
    /// Global saturation [-].
    pub saturation: f64,
    /// Units invaded so far.
    pub invaded: u64,
}

/// The drainage as rank 0 computes it.
#[derive(Debug, Clone, Default)]
pub struct Drainage {
    /// The pc-S curve, by rising pc.
    pub curve: Vec<CurvePoint>,
    /// Capillary pressure at which each unit (global id) was invaded \[Pa\] (+inf: never).
    pub invaded_at: Vec<f64>,
    /// Units kept water-filled by trapping.
    pub trapped: Vec<bool>,
    /// pc at which the drainage ended \[Pa\].
    pub pc_end: f64,
    /// Capillary pressure at Sw = 0.5 \[Pa\] (NaN when the curve does not reach it).
    pub pc_at_sw_half: f64,
    /// Saturation at the end [-].
    pub residual_saturation: f64,
    /// Units that stayed water-filled because of trapping (not counting reservoir units).
    pub trapped_units: u64,
}

/// Units and throats as the percolation needs them (global, on rank 0).
struct Graph {
    volume: Vec<f64>,
    law: Vec<Option<PcS>>,
    /// 0 free, 1 reservoir, 2 closed.
    role: Vec<u8>,
    air: Vec<bool>,
    adj_start: Vec<usize>,
    adj: Vec<(u32, f64)>,
}

impl Graph {
    fn neighbours(&self, i: usize) -> &[(u32, f64)] {
        &self.adj[self.adj_start[i]..self.adj_start[i + 1]]
    }

    /// Saturation of unit i at capillary pressure pc, invaded or not.
    fn saturation(&self, i: usize, pc: f64, invaded: bool) -> f64 {
        match (invaded, self.law[i]) {
            (true, Some(l)) => l.saturation(pc),
            _ => 1.0,
        }
    }

    /// Global saturation at pc with the units invaded at or below it.
    fn sw(&self, pc: f64, invaded_at: &[f64]) -> f64 {
        let (mut w, mut v) = (0.0, 0.0);
        for i in 0..self.volume.len() {
            if self.role[i] == 2 {
                continue;
            }
            v += self.volume[i];
            w += self.volume[i] * self.saturation(i, pc, invaded_at[i] <= pc);
        }
        w / v
    }
}

/// Most curve points evaluated (each costs a pass over the units).
const MAX_POINTS: usize = 2000;

/// Gathers the units and throats on rank 0 (collective).
fn gather(tp: &TwoPhase, comm: &Comm) -> Option<Graph> {
    let net = &tp.net;
    let n = net.n_owned();
    let units: Vec<f64> = (0..n)
        .flat_map(|i| {
            let l = tp.law[i];
            let role = match tp.role[i] {
                Role::Free => 0.0,
                Role::Reservoir(_) => 1.0,
                Role::Closed => 2.0,
            };
            [net.units[i].volume, l.map_or(f64::NAN, |l| l.p_thr), l.map_or(f64::NAN, |l| l.kappa), l.map_or(f64::NAN, |l| l.s_thr), l.map_or(f64::NAN, |l| l.body_radius), role, tp.air_wall[i] as u8 as f64]
        })
        .collect();
    let throats: Vec<f64> = net.throats[..net.owned_throats].iter().flat_map(|t| [t.units[0] as f64, t.units[1] as f64, t.entry_pressure]).collect();
    let units = comm.gather_to_root(&units).concat();
    let throats = comm.gather_to_root(&throats).concat();
    if !comm.is_root() {
        return None;
    }
    let nu = units.len() / 7;
    let mut g = Graph { volume: Vec::with_capacity(nu), law: Vec::with_capacity(nu), role: Vec::with_capacity(nu), air: Vec::with_capacity(nu), adj_start: vec![0; nu + 1], adj: Vec::new() };
    for r in units.chunks_exact(7) {
        g.volume.push(r[0]);
        g.law.push((r[1].is_finite()).then_some(PcS { p_thr: r[1], kappa: r[2], s_thr: r[3], body_radius: r[4] }));
        g.role.push(r[5] as u8);
        g.air.push(r[6] != 0.0);
    }
    for t in throats.chunks_exact(3) {
        g.adj_start[t[0] as usize + 1] += 1;
        g.adj_start[t[1] as usize + 1] += 1;
    }
    for i in 0..nu {
        g.adj_start[i + 1] += g.adj_start[i];
    }
    let mut fill = g.adj_start.clone();
    g.adj = vec![(0, 0.0); g.adj_start[nu]];
    for t in throats.chunks_exact(3) {
        let (a, b, pe) = (t[0] as usize, t[1] as usize, t[2]);
        g.adj[fill[a]] = (b as u32, pe);
        fill[a] += 1;
        g.adj[fill[b]] = (a as u32, pe);
        fill[b] += 1;
    }
    Some(g)
}

/// Invasion percolation without trapping from the air reservoir: the units in invasion order,
/// each with the entry pressure it was invaded through.
fn invasion_order(g: &Graph, blocked: &[bool]) -> Vec<(u32, f64)> {
    let nu = g.volume.len();
    let mut heap: BinaryHeap<Reverse<(u64, u32)>> = BinaryHeap::new();
    // Entry pressures are positive: their bits order like their values (ties by unit id).
    let key = |p: f64| p.to_bits();
    let invadable = |i: usize| g.role[i] == 0 && g.law[i].is_some() && !blocked[i];
    for i in 0..nu {
        if g.air[i] && invadable(i) {
            heap.push(Reverse((key(g.law[i].expect("a law").p_thr), i as u32)));
        }
    }
    let mut done = vec![false; nu];
    let mut order = Vec::new();
    while let Some(Reverse((k, i))) = heap.pop() {
        let i = i as usize;
        if done[i] {
            continue;
        }
        done[i] = true;
        order.push((i as u32, f64::from_bits(k)));
        for &(j, pe) in g.neighbours(i) {
            let j = j as usize;
            if !done[j] && invadable(j) && pe.is_finite() && pe > 0.0 {
                heap.push(Reverse((key(pe), j as u32)));
            }
        }
    }
    order
}

/// The units a trapping-free invasion `order` invaded that were trapped at their turn (Masson 2016).
fn trapped_units(g: &Graph, order: &[(u32, f64)]) -> Vec<bool> {
    let nu = g.volume.len();
    let mut water = vec![true; nu];
    for &(i, _) in order {
        water[i as usize] = false;
    }
    let mut uf = UnionFind::new(nu);
    let mut outlet = vec![false; nu];
    for i in 0..nu {
        if g.role[i] == 1 {
            outlet[i] = true;
        }
    }
    let join = |uf: &mut UnionFind, outlet: &mut Vec<bool>, a: usize, b: usize| {
        let (ra, rb) = (uf.find(a as u32) as usize, uf.find(b as u32) as usize);
        if ra != rb {
            let o = outlet[ra] || outlet[rb];
            uf.union(ra as u32, rb as u32);
            let r = uf.find(a as u32) as usize;
            outlet[r] = o;
        }
    };
    for i in 0..nu {
        if water[i] && g.role[i] != 2 {
            for &(j, _) in g.neighbours(i) {
                let j = j as usize;
                if water[j] && g.role[j] != 2 && j > i {
                    join(&mut uf, &mut outlet, i, j);
                }
            }
        }
    }
    let mut trapped = vec![false; nu];
    for &(i, _) in order.iter().rev() {
        let i = i as usize;
        water[i] = true;
        for &(j, _) in g.neighbours(i) {
            let j = j as usize;
            if water[j] && g.role[j] != 2 {
                join(&mut uf, &mut outlet, i, j);
            }
        }
        let r = uf.find(i as u32) as usize;
        trapped[i] = !outlet[r];
    }
    trapped
}

/// Runs the quasi-static drainage of the units of `tp` with the settings `q` (collective); the
/// result is complete on rank 0, and every rank's state `tp.state` is set to the end of the
/// drainage.
pub fn drain(tp: &mut TwoPhase, q: &QuasiStaticSection, comm: &Comm) -> Drainage {
    let mut out = Drainage::default();
    let mut per_unit: Vec<f64> = Vec::new();
    if let Some(g) = gather(tp, comm) {
        let nu = g.volume.len();
        let none = vec![false; nu];
        let mut order = invasion_order(&g, &none);
        let trapped = if q.trapping { trapped_units(&g, &order) } else { none.clone() };
        if q.trapping {
            order.retain(|&(i, _)| !trapped[i as usize]);
        }
        // Event pressures: the running maximum of the entries.
        let mut invaded_at = vec![f64::INFINITY; nu];
        let mut pc = 0.0f64;
        let mut events = Vec::with_capacity(order.len());
        for &(i, e) in &order {
            pc = pc.max(e);
            invaded_at[i as usize] = pc;
            events.push(pc);
        }
        let pc_last = events.last().copied().unwrap_or(0.0);
        let pc_end = q.pc_max.unwrap_or(pc_last);
        // Curve points: every event (or every k-th), or the imposed steps.
        let pcs: Vec<f64> = match &q.steps {
            PcSteps::List(l) => l.iter().copied().filter(|&p| p <= pc_end.max(l[0])).collect(),
            PcSteps::Events(_) => {
                let mut distinct: Vec<f64> = events.clone();
                distinct.dedup();
                let stride = distinct.len().div_ceil(MAX_POINTS).max(1);
                let mut pts: Vec<f64> = distinct.iter().step_by(stride).copied().collect();
                if pts.last() != distinct.last() {
                    pts.extend(distinct.last());
                }
                if q.pc_max.is_some_and(|p| p > pc_last) {
                    pts.push(pc_end);
                }
                pts.retain(|&p| p <= pc_end);
                pts
            }
        };
        for &p in &pcs {
            let invaded = invaded_at.iter().filter(|&&a| a <= p).count() as u64;
            out.curve.push(CurvePoint { pc: p, saturation: g.sw(p, &invaded_at), invaded });
        }
        // pc at Sw = 0.5 by bisection on the monotone Sw(pc).
        out.pc_at_sw_half = f64::NAN;
        if g.sw(pc_end, &invaded_at) <= 0.5 {
            let (mut lo, mut hi) = (events.first().copied().unwrap_or(0.0), pc_end);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if g.sw(mid, &invaded_at) > 0.5 {
                    lo = mid;
                } else {
                    hi = mid;
                }
                if hi - lo <= 1e-12 * hi {
                    break;
                }
            }
            out.pc_at_sw_half = 0.5 * (lo + hi);
        }
        out.residual_saturation = g.sw(pc_end, &invaded_at);
        out.pc_end = pc_end;
        out.trapped_units = trapped.iter().filter(|&&t| t).count() as u64;
        per_unit = (0..nu).flat_map(|i| [invaded_at[i], trapped[i] as u8 as f64]).collect();
        out.invaded_at = invaded_at;
        out.trapped = trapped;
    }
    // Every rank's state at the end: invaded units on their curves, the rest water-filled.
    let mut head = [out.pc_end];
    comm.max_in_place(&mut head);
    let pc_end = head[0];
    comm.broadcast_f64(&mut per_unit);
    let net = &tp.net;
    let st = &mut tp.state;
    for i in 0..net.units.len() {
        let g = net.units[i].gid as usize;
        let (at, trapped) = (per_unit[2 * g], per_unit[2 * g + 1] != 0.0);
        if tp.role[i] != Role::Free {
            continue;
        }
        let law = tp.law[i].expect("a free unit has a law");
        let v = net.units[i].volume;
        if at <= pc_end {
            let s = law.saturation(pc_end);
            st.saturation[i] = s;
            st.water[i] = s * v;
            st.pressure[i] = tp.p_air - pc_end;
            st.phase[i] = if s < 1.0 { UnitPhase::Interface } else { UnitPhase::Saturated };
        } else {
            st.saturation[i] = 1.0;
            st.water[i] = v;
            st.phase[i] = UnitPhase::Saturated;
            if !trapped {
                st.pressure[i] = tp.p_air - pc_end;
            }
        }
    }
    out
}

/// Linear interpolation of the capillary pressure at saturation `sw` on a curve of falling Sw.
pub fn pc_at(curve: &[CurvePoint], sw: f64) -> Option<f64> {
    curve.windows(2).find(|w| w[0].saturation >= sw && w[1].saturation <= sw).map(|w| {
        let (a, b) = (w[0], w[1]);
        if a.saturation == b.saturation {
            a.pc
        } else {
            a.pc + (b.pc - a.pc) * (a.saturation - sw) / (a.saturation - b.saturation)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made network: unit 0 touches the air reservoir (P_thr 100), a branch 0-1-2 with entry
    /// pressures 300 and 200, a side unit 3 off unit 1 at 150, and unit 4 below unit 2 holding the
    /// water reservoir at 1000. Without trapping the air goes 0 (100), 1 (300), 3 (150, at pc 300),
    /// 2 (200, at pc 300); unit 4 is a reservoir and is never invaded.
    fn graph() -> Graph {
        let law = |p: f64| Some(PcS { p_thr: p, kappa: 3.8716, s_thr: 0.7, body_radius: 1e-4 });
        let edges = [(0usize, 1usize, 300.0), (1, 2, 200.0), (1, 3, 150.0), (2, 4, 1000.0)];
        let nu = 5;
        let mut adj_start = vec![0; nu + 1];
        for &(a, b, _) in &edges {
            adj_start[a + 1] += 1;
            adj_start[b + 1] += 1;
        }
        for i in 0..nu {
            adj_start[i + 1] += adj_start[i];
        }
        let mut fill = adj_start.clone();
        let mut adj = vec![(0u32, 0.0); adj_start[nu]];
        for &(a, b, p) in &edges {
            adj[fill[a]] = (b as u32, p);
            fill[a] += 1;
            adj[fill[b]] = (a as u32, p);
            fill[b] += 1;
        }
        Graph {
            volume: vec![1.0; nu],
            law: vec![law(100.0), law(120.0), law(130.0), law(140.0), law(150.0)],
            role: vec![0, 0, 0, 0, 1],
            air: vec![true, false, false, false, false],
            adj_start,
            adj,
        }
    }

    #[test]
    fn invasion_order_follows_the_lowest_accessible_entry() {
        let g = graph();
        let order = invasion_order(&g, &[false; 5]);
        assert_eq!(order, vec![(0, 100.0), (1, 300.0), (3, 150.0), (2, 200.0)]);
        // With trapping: unit 3 hangs off unit 1 only; once 1 is invaded, 3's water has no path to
        // the reservoir (unit 4): trapped. Unit 2 connects to 4: drains.
        let trapped = trapped_units(&g, &order);
        assert_eq!(trapped, vec![false, false, false, true, false]);
    }
}
