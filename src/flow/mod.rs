//! Flow on the pore-unit network. This stage: the saturated (single-phase) pressure system, Eq. 3 of
//! Sweijen et al. (2020) without volume change, solved over all ranks with hypre, and the boundary
//! fluxes and intrinsic permeability that follow from it.
//!
//! **Model.** Water flows through the throat between units i and j at Q_ij = k_ij (p_i - p_j)
//! [m^3/s], with the PFV saturated conductance k_ij = sum over the throat's facets of
//! A_f R_h^2 / (2 mu L) (spec 4.1; [`crate::pore::Throat::conductance_factor`] / mu). Mass balance of
//! every unit that is not held at a fixed pressure, sum_j k_ij (p_i - p_j) = 0, gives A p = b with A
//! the weighted graph Laplacian. Units touching a wall with an imposed pressure are Dirichlet units:
//! their rows are d_i p_i = d_i P_wall with d_i = sum_j k_ij (scaled like the other rows, so that the
//! relative residual measures the free rows too), and their columns are moved to the right-hand side
//! of their free neighbours, which keeps A symmetric positive definite. Walls with no condition are
//! impermeable.
//!
//! **Clusters without a boundary condition** (units that no path of conducting throats links to a
//! Dirichlet unit) make A singular. They are found by a breadth-first search before assembly and are
//! either an error naming how many units they hold (default) or left out of the system
//! (`floating = "exclude"`: their pressure is not defined and is written as 0 with a flag).
//!
//! **Clamping** (optional, off by default; the reference code clamps by default): every throat's
//! conductance is limited to [min, max] x K_g, K_g = L_mean V_void / (8 mu S_solid), with L_mean the
//! mean throat length, V_void the network's void volume and S_solid the grains' surface.
//!
//! **Permeability.** With a pressure drop dP between two opposite walls a distance L apart and a
//! cross-section A, K = Q mu L / (A dP), Q the flow rate out through the low-pressure wall.

use crate::case::{FloatingClusters, FlowSection, WallFlow};
use crate::linalg::{DistMatrix, DistVector, HypreContext, LinalgError, SolveReport, Solver};
use crate::par::exact_sum::ExactSum;
use crate::par::Comm;
use crate::pore::Assembly;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum FlowError {
    #[error(transparent)]
    Linalg(#[from] LinalgError),
    #[error(
        "{units} pore units in {clusters} cluster(s) have no path to a wall with an imposed pressure, so their \
         pressure is undefined; give a wall a pressure, or set `flow.floating = \"exclude\"`"
    )]
    FloatingCluster { units: usize, clusters: usize },
    #[error("no wall has an imposed pressure (`flow.walls`): the saturated system has no solution")]
    NoDirichlet,
}

/// Result of one saturated solve, as every rank holds it.
#[derive(Debug, Clone)]
pub struct SaturatedFlow {
    /// Pressure of every unit this rank owns [Pa] (0 for excluded units).
    pub pressure: Vec<f64>,
    /// Whether each owned unit was left out (floating cluster).
    pub excluded: Vec<bool>,
    /// Net outflow through each wall [m^3/s] (positive = leaving the packing).
    pub wall_flux: [f64; 6],
    /// Largest |sum_j k_ij (p_i - p_j)| over free units, over the mean |wall flux| [-].
    pub max_imbalance: f64,
    pub report: SolveReport,
    /// Number of units in the system and left out.
    pub units: u64,
    pub excluded_units: u64,
    /// Conductances clamped (if clamping is on).
    pub clamped: u64,
    /// Intrinsic permeability [m^2] and the wall pair and pressure drop it was computed for.
    pub permeability: Option<Permeability>,
    /// Assembly time [s].
    pub assembly_s: f64,
}

#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Permeability {
    /// K [m^2].
    pub k_m2: f64,
    /// Flow rate out through the low-pressure wall [m^3/s].
    pub flow_rate_m3_s: f64,
    /// Flow rate in through the high-pressure wall [m^3/s].
    pub inflow_m3_s: f64,
    /// Axis of the flow (0, 1, 2).
    pub axis: usize,
    /// Length between the two walls [m] and cross-section [m^2].
    pub length_m: f64,
    pub area_m2: f64,
    /// Pressure drop [Pa].
    pub pressure_drop_pa: f64,
}

/// Kozeny-Carman permeability [m^2] of a packing of spheres of diameter `d` [m] at `porosity` n:
/// K = d^2 n^3 / (180 (1 - n)^2) (Carman 1937, Kozeny constant 5 with specific surface 6 / d).
pub fn kozeny_carman(d: f64, porosity: f64) -> f64 {
    d * d * porosity.powi(3) / (180.0 * (1.0 - porosity).powi(2))
}

fn imposed(bc: &[WallFlow; 6], walls: u8) -> Option<f64> {
    (0..6).find(|&w| walls & (1 << w) != 0 && matches!(bc[w], WallFlow::Pressure { .. })).map(|w| match bc[w] {
        WallFlow::Pressure { value } => value,
        WallFlow::NoFlow => unreachable!(),
    })
}

/// The units of this rank (owned, then halo) by global id.
struct Units<'a> {
    a: &'a Assembly,
    index: rustc_hash::FxHashMap<u64, usize>,
    /// First owned global id and number of owned units.
    lo: u64,
    n: usize,
}

impl<'a> Units<'a> {
    fn new(a: &'a Assembly, comm: &Comm) -> Self {
        let index = a.units.iter().enumerate().map(|(i, u)| (u.gid, i)).collect();
        let owned = &a.units[..a.owned_units];
        // Collective on every rank (a rank may own no unit); units have contiguous ids in rank order.
        let lo = comm.exclusive_offset(owned.len() as u64);
        debug_assert!(owned.first().is_none_or(|u| u.gid == lo));
        Self { a, index, lo, n: owned.len() }
    }
    fn get(&self, g: u64) -> &crate::pore::PoreUnit {
        &self.a.units[self.index[&g]]
    }
    /// Row of an owned unit, or None.
    fn row(&self, g: u64) -> Option<usize> {
        (g >= self.lo && g < self.lo + self.n as u64).then(|| (g - self.lo) as usize)
    }
    fn owned(&self) -> &'a [crate::pore::PoreUnit] {
        &self.a.units[..self.a.owned_units]
    }
}

/// Solves the saturated system on the assembly `a` in the box `walls` (positions [m]) with the
/// grains' total surface `solid_surface` [m^2] (for clamping). Collective. The stages:
/// conductances, floating clusters, assembly of the scaled system, solve, fluxes, permeability.
pub fn solve_saturated(a: &Assembly, walls: &[f64; 6], solid_surface: f64, f: &FlowSection, comm: &Comm) -> Result<SaturatedFlow, FlowError> {
    let t0 = std::time::Instant::now();
    let bc = f.walls.as_array();
    if !bc.iter().any(|b| matches!(b, WallFlow::Pressure { .. })) {
        return Err(FlowError::NoDirichlet);
    }
    let units = Units::new(a, comm);
    let (k, clamped) = conductances(&units, f, solid_surface, comm);
    let (floating, clusters) = floating_units(a, &bc, f, comm);
    if !floating.is_empty() && f.floating == FloatingClusters::Error {
        return Err(FlowError::FloatingCluster { units: floating.len(), clusters });
    }
    let is_floating = |g: u64| floating.binary_search(&g).is_ok();
    let ctx = HypreContext::new(comm)?;
    let part = ctx.partition(units.lo..units.lo + units.n as u64)?;
    let (mat, rhs, scale) = assemble(&units, &bc, &k, &is_floating, &part, comm)?;
    let b = DistVector::from_local(&part, &rhs)?;
    let mut x = DistVector::zeros(&part)?;
    let assembly_s = t0.elapsed().as_secs_f64();
    let mut solver = Solver::new(&ctx, f.solver.clone())?;
    let report = solver.solve(&mat, &b, &mut x)?;
    let owned = units.owned();
    let excluded: Vec<bool> = owned.iter().map(|u| is_floating(u.gid)).collect();
    let pressure: Vec<f64> = x
        .to_local()?
        .iter()
        .zip(owned)
        .zip(&excluded)
        .map(|((y, u), &e)| if e { 0.0 } else { y / scale[u.gid as usize].sqrt() })
        .collect();
    // Every unit's pressure on every rank, in global order (ranks own contiguous ranges).
    let all_p = comm.all_gather_concat(&pressure);
    let wall_flux = wall_fluxes(&units, &bc, &k, &all_p, comm);
    let max_imbalance = imbalance(&units, &bc, &k, &all_p, &is_floating, &wall_flux, comm);
    Ok(SaturatedFlow {
        pressure,
        excluded,
        wall_flux,
        max_imbalance,
        report,
        units: a.total_units,
        excluded_units: floating.len() as u64,
        clamped,
        permeability: permeability(&bc, walls, f.viscosity, &wall_flux),
        assembly_s,
    })
}

/// Throat conductances k = factor / mu [m^3/(Pa s)] of this rank's throats, clamped to
/// [min, max] K_g if asked (K_g = L_mean V_void / (8 mu S_solid)); and the number clamped.
fn conductances(units: &Units, f: &FlowSection, solid_surface: f64, comm: &Comm) -> (Vec<f64>, u64) {
    let a = units.a;
    let mu = f.viscosity;
    let mut k: Vec<f64> = a.throats.iter().map(|t| t.conductance_factor / mu).collect();
    let Some(c) = &f.clamp else { return (k, 0) };
    let len = |t: &crate::pore::Throat| {
        let (p, q) = (units.get(t.units[0]).position, units.get(t.units[1]).position);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let mut sums = [ExactSum::new(), ExactSum::new(), ExactSum::new()];
    for t in &a.throats[..a.owned_throats] {
        sums[0].add(len(t));
        sums[1].add(1.0);
    }
    for u in units.owned() {
        sums[2].add(u.volume);
    }
    comm.sum_exact(&mut sums);
    let l_mean = sums[0].value() / sums[1].value().max(1.0);
    let kg = l_mean * sums[2].value() / (8.0 * mu * solid_surface);
    let mut clamped = [0u64];
    for (i, kv) in k.iter_mut().enumerate() {
        let v = kv.clamp(c.min * kg, c.max * kg);
        if v != *kv && i < a.owned_throats {
            clamped[0] += 1;
        }
        *kv = v;
    }
    comm.sum_u64_in_place(&mut clamped);
    (k, clamped[0])
}

/// Units that no conducting path links to a Dirichlet unit (ascending global ids) and the number
/// of clusters they form: a breadth-first search on rank 0 over the whole network, broadcast.
fn floating_units(a: &Assembly, bc: &[WallFlow; 6], f: &FlowSection, comm: &Comm) -> (Vec<u64>, usize) {
    let mut out: Vec<f64> = Vec::new();
    if let Some(net) = &a.network {
        let nu = net.units.len();
        // A throat conducts when its conductance is positive after clamping (a positive lower
        // bound makes every throat conduct).
        let all_conduct = f.clamp.is_some_and(|c| c.min > 0.0);
        let conducts = |t: &crate::pore::Throat| all_conduct || t.conductance_factor > 0.0;
        let mut start = vec![0usize; nu + 1];
        for t in net.throats.iter().filter(|t| conducts(t)) {
            start[t.units[0] as usize + 1] += 1;
            start[t.units[1] as usize + 1] += 1;
        }
        for i in 0..nu {
            start[i + 1] += start[i];
        }
        let mut fill = start.clone();
        let mut adj = vec![0u32; start[nu]];
        for t in net.throats.iter().filter(|t| conducts(t)) {
            let (x, y) = (t.units[0] as usize, t.units[1] as usize);
            adj[fill[x]] = y as u32;
            fill[x] += 1;
            adj[fill[y]] = x as u32;
            fill[y] += 1;
        }
        let mut seen = vec![false; nu];
        let visit = |roots: Vec<u32>, seen: &mut Vec<bool>, out: Option<&mut Vec<f64>>| {
            let mut stack = roots;
            for &s in &stack {
                seen[s as usize] = true;
            }
            let mut got = Vec::new();
            while let Some(x) = stack.pop() {
                got.push(x as f64);
                for &y in &adj[start[x as usize]..start[x as usize + 1]] {
                    if !seen[y as usize] {
                        seen[y as usize] = true;
                        stack.push(y);
                    }
                }
            }
            if let Some(o) = out {
                o.extend(got);
            }
        };
        let roots: Vec<u32> = net.units.iter().filter(|u| imposed(bc, u.walls).is_some()).map(|u| u.gid as u32).collect();
        visit(roots, &mut seen, None);
        let mut clusters = 0usize;
        for s in 0..nu {
            if !seen[s] {
                clusters += 1;
                visit(vec![s as u32], &mut seen, Some(&mut out));
            }
        }
        out.sort_by(f64::total_cmp);
        out.push(clusters as f64);
    }
    comm.broadcast_f64(&mut out);
    let clusters = out.pop().unwrap_or(0.0) as usize;
    (out.iter().map(|&x| x as u64).collect(), clusters)
}

/// Assembles the owned rows of the diagonally scaled system: the matrix, the right-hand side, and
/// every unit's diagonal D (global order) so that p = y / D^(1/2). Scaling to a unit diagonal makes
/// the solver's relative residual bound the mass imbalance of every unit, whatever the spread of the
/// conductances.
fn assemble(
    units: &Units,
    bc: &[WallFlow; 6],
    k: &[f64],
    is_floating: &dyn Fn(u64) -> bool,
    part: &crate::linalg::RowPartition,
    comm: &Comm,
) -> Result<(DistMatrix, Vec<f64>, Vec<f64>), FlowError> {
    let a = units.a;
    let owned = units.owned();
    let mut diag = vec![0.0; owned.len()];
    for (t, &kv) in a.throats.iter().zip(k) {
        for g in t.units {
            if let Some(i) = units.row(g) {
                diag[i] += kv;
            }
        }
    }
    for (d, u) in diag.iter_mut().zip(owned) {
        if is_floating(u.gid) || *d <= 0.0 {
            *d = 1.0;
        }
    }
    let all_d = comm.all_gather_concat(&diag);
    let sq = |g: u64| all_d[g as usize].sqrt();
    let mut m = DistMatrix::builder(part);
    let mut rhs = vec![0.0; owned.len()];
    for (t, &kv) in a.throats.iter().zip(k) {
        if kv == 0.0 {
            continue;
        }
        for (me, other) in [(t.units[0], t.units[1]), (t.units[1], t.units[0])] {
            let Some(i) = units.row(me) else { continue };
            if is_floating(me) || is_floating(other) || imposed(bc, units.get(me).walls).is_some() {
                continue;
            }
            match imposed(bc, units.get(other).walls) {
                Some(p) => rhs[i] += kv * p,
                None => m.add(me, other, -kv / (sq(me) * sq(other)))?,
            }
        }
    }
    for (i, u) in owned.iter().enumerate() {
        let g = u.gid;
        m.add(g, g, 1.0)?;
        if is_floating(g) {
            rhs[i] = 0.0;
        } else if let Some(p) = imposed(bc, u.walls) {
            rhs[i] = diag[i] * p;
        }
        rhs[i] /= sq(g);
    }
    Ok((m.assemble()?, rhs, all_d))
}

/// Net outflow through each wall with an imposed pressure [m^3/s]: the flow from the other units
/// into that wall's units (throats counted on the rank of their lower unit).
fn wall_fluxes(units: &Units, bc: &[WallFlow; 6], k: &[f64], p: &[f64], comm: &Comm) -> [f64; 6] {
    let a = units.a;
    let mut flux: [ExactSum; 6] = std::array::from_fn(|_| ExactSum::new());
    for (t, &kv) in a.throats[..a.owned_throats].iter().zip(k) {
        let (u0, u1) = (units.get(t.units[0]), units.get(t.units[1]));
        let q01 = kv * (p[t.units[0] as usize] - p[t.units[1] as usize]);
        for w in (0..6).filter(|&w| matches!(bc[w], WallFlow::Pressure { .. })) {
            let on = |u: &crate::pore::PoreUnit| imposed(bc, u.walls).is_some() && u.walls & (1 << w) != 0;
            match (on(u0), on(u1)) {
                (false, true) => flux[w].add(q01),
                (true, false) => flux[w].add(-q01),
                _ => {}
            }
        }
    }
    comm.sum_exact(&mut flux);
    std::array::from_fn(|w| flux[w].value())
}

/// Largest |sum_j k_ij (p_i - p_j)| over the free units, relative to the mean wall flux.
fn imbalance(units: &Units, bc: &[WallFlow; 6], k: &[f64], p: &[f64], is_floating: &dyn Fn(u64) -> bool, wall_flux: &[f64; 6], comm: &Comm) -> f64 {
    let owned = units.owned();
    let mut net = vec![0.0; owned.len()];
    for (t, &kv) in units.a.throats.iter().zip(k) {
        let q = kv * (p[t.units[0] as usize] - p[t.units[1] as usize]);
        if let Some(i) = units.row(t.units[0]) {
            net[i] += q;
        }
        if let Some(i) = units.row(t.units[1]) {
            net[i] -= q;
        }
    }
    let mut worst = [owned
        .iter()
        .zip(&net)
        .filter(|(u, _)| !is_floating(u.gid) && imposed(bc, u.walls).is_none())
        .map(|(_, q)| q.abs())
        .fold(0.0, f64::max)];
    comm.max_in_place(&mut worst);
    let scale = wall_flux.iter().map(|q| q.abs()).sum::<f64>() / 2.0;
    if scale > 0.0 {
        worst[0] / scale
    } else {
        worst[0]
    }
}

/// K = Q mu L / (A dP) when exactly one pair of opposite walls has (different) imposed pressures
/// and the other walls are impermeable.
fn permeability(bc: &[WallFlow; 6], walls: &[f64; 6], mu: f64, wall_flux: &[f64; 6]) -> Option<Permeability> {
    (0..3).find_map(|axis| {
        let (WallFlow::Pressure { value: p0 }, WallFlow::Pressure { value: p1 }) = (bc[2 * axis], bc[2 * axis + 1]) else {
            return None;
        };
        let others = bc.iter().enumerate().filter(|(w, _)| w / 2 != axis).all(|(_, b)| matches!(b, WallFlow::NoFlow));
        if !others || p0 == p1 {
            return None;
        }
        let length = walls[2 * axis + 1] - walls[2 * axis];
        let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
        let area = (walls[2 * a1 + 1] - walls[2 * a1]) * (walls[2 * a2 + 1] - walls[2 * a2]);
        let (hi_w, lo_w) = if p0 > p1 { (2 * axis, 2 * axis + 1) } else { (2 * axis + 1, 2 * axis) };
        let dp = (p0 - p1).abs();
        let q = wall_flux[lo_w];
        Some(Permeability {
            k_m2: q * mu * length / (area * dp),
            flow_rate_m3_s: q,
            inflow_m3_s: -wall_flux[hi_w],
            axis,
            length_m: length,
            area_m2: area,
            pressure_drop_pa: dp,
        })
    })
}

#[cfg(test)]
mod tests {
    #[test]
    fn kozeny_carman_hand_value() {
        // d = 460 um, n = 0.38: 2.116e-7 * 0.054872 / (180 * 0.3844) = 1.678e-10 m^2 (spec 9.7: 1.7e-10).
        let k = super::kozeny_carman(460e-6, 0.38);
        assert!((k / 1.6781e-10 - 1.0).abs() < 1e-4, "{k}");
    }
}
