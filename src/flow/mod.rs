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

fn imposed(bc: &[WallFlow; 6], walls: u8) -> Option<f64> {
    (0..6).find(|&w| walls & (1 << w) != 0 && matches!(bc[w], WallFlow::Pressure { .. })).map(|w| match bc[w] {
        WallFlow::Pressure { value } => value,
        WallFlow::NoFlow => unreachable!(),
    })
}

/// Solves the saturated system on the assembly `a` in the box `walls` (positions [m]) with the
/// grains' total surface `solid_surface` [m^2] (for clamping). Collective.
pub fn solve_saturated(a: &Assembly, walls: &[f64; 6], solid_surface: f64, f: &FlowSection, comm: &Comm) -> Result<SaturatedFlow, FlowError> {
    let t0 = std::time::Instant::now();
    let bc = f.walls.as_array();
    if !bc.iter().any(|b| matches!(b, WallFlow::Pressure { .. })) {
        return Err(FlowError::NoDirichlet);
    }
    let mu = f.viscosity;
    let mut idx: rustc_hash::FxHashMap<u64, usize> = Default::default();
    for (i, u) in a.units.iter().enumerate() {
        idx.insert(u.gid, i);
    }
    // Conductances, with optional clamping against K_g.
    let len = |t: &crate::pore::Throat| {
        let (p, q) = (a.units[idx[&t.units[0]]].position, a.units[idx[&t.units[1]]].position);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let mut k: Vec<f64> = a.throats.iter().map(|t| t.conductance_factor / mu).collect();
    let mut clamped = 0u64;
    if let Some(c) = &f.clamp {
        let own_t = &a.throats[..a.owned_throats];
        let mut sums = [ExactSum::new(), ExactSum::new(), ExactSum::new()];
        for t in own_t {
            sums[0].add(len(t));
            sums[1].add(1.0);
        }
        for u in &a.units[..a.owned_units] {
            sums[2].add(u.volume);
        }
        comm.sum_exact(&mut sums);
        let l_mean = sums[0].value() / sums[1].value().max(1.0);
        let kg = l_mean * sums[2].value() / (8.0 * mu * solid_surface);
        for (i, kv) in k.iter_mut().enumerate() {
            let v = kv.clamp(c.min * kg, c.max * kg);
            if v != *kv && i < a.owned_throats {
                clamped += 1;
            }
            *kv = v;
        }
        let mut cl = [clamped];
        comm.sum_u64_in_place(&mut cl);
        clamped = cl[0];
    }
    // Floating clusters: breadth-first search on rank 0 over the whole network.
    let mut floating: Vec<f64> = Vec::new();
    let mut clusters = 0usize;
    if let Some(net) = &a.network {
        let nu = net.units.len();
        let mut adj_start = vec![0usize; nu + 1];
        // A throat conducts when its conductance is positive after clamping (a positive lower
        // bound makes every throat conduct).
        let all_conduct = f.clamp.is_some_and(|c| c.min > 0.0);
        let kk: Vec<f64> = net.throats.iter().map(|t| if all_conduct { 1.0 } else { t.conductance_factor }).collect();
        for (t, &kv) in net.throats.iter().zip(&kk) {
            if kv > 0.0 {
                adj_start[t.units[0] as usize + 1] += 1;
                adj_start[t.units[1] as usize + 1] += 1;
            }
        }
        for i in 0..nu {
            adj_start[i + 1] += adj_start[i];
        }
        let mut fill = adj_start.clone();
        let mut adj = vec![0u32; adj_start[nu]];
        for (t, &kv) in net.throats.iter().zip(&kk) {
            if kv > 0.0 {
                let (x, y) = (t.units[0] as usize, t.units[1] as usize);
                adj[fill[x]] = y as u32;
                fill[x] += 1;
                adj[fill[y]] = x as u32;
                fill[y] += 1;
            }
        }
        let mut seen = vec![false; nu];
        let mut stack: Vec<u32> = net.units.iter().filter(|u| imposed(&bc, u.walls).is_some()).map(|u| u.gid as u32).collect();
        for &s in &stack {
            seen[s as usize] = true;
        }
        while let Some(x) = stack.pop() {
            for &y in &adj[adj_start[x as usize]..adj_start[x as usize + 1]] {
                if !seen[y as usize] {
                    seen[y as usize] = true;
                    stack.push(y);
                }
            }
        }
        // Count the clusters among the unseen units.
        for s in 0..nu {
            if !seen[s] {
                clusters += 1;
                seen[s] = true;
                let mut st = vec![s as u32];
                while let Some(x) = st.pop() {
                    floating.push(x as f64);
                    for &y in &adj[adj_start[x as usize]..adj_start[x as usize + 1]] {
                        if !seen[y as usize] {
                            seen[y as usize] = true;
                            st.push(y);
                        }
                    }
                }
            }
        }
        floating.sort_by(f64::total_cmp);
        floating.push(clusters as f64);
    }
    comm.broadcast_f64(&mut floating);
    let clusters = floating.pop().unwrap_or(0.0) as usize;
    let floating: Vec<u64> = floating.iter().map(|&x| x as u64).collect();
    if !floating.is_empty() && f.floating == FloatingClusters::Error {
        return Err(FlowError::FloatingCluster { units: floating.len(), clusters });
    }
    let is_floating = |g: u64| floating.binary_search(&g).is_ok();

    // Assembly of the owned rows.
    let owned = &a.units[..a.owned_units];
    let lo = owned.first().map_or_else(|| comm.exclusive_offset(0), |u| u.gid);
    let ctx = HypreContext::new(comm)?;
    let part = ctx.partition(lo..lo + owned.len() as u64)?;
    let mut m = DistMatrix::builder(&part);
    let mut rhs = vec![0.0; owned.len()];
    let mut diag = vec![0.0; owned.len()];
    for (t, &kv) in a.throats.iter().zip(&k) {
        for me in t.units {
            if me >= lo && me < lo + owned.len() as u64 {
                diag[(me - lo) as usize] += kv;
            }
        }
    }
    // Diagonal scaling: the system is solved for y = D^(1/2) p with D the diagonal, so that every
    // row has a unit diagonal and the solver's relative residual bounds the mass imbalance of every
    // unit, whatever the spread of the conductances (they span many decades: a throat between two
    // nearly coincident power centres is very short).
    for (i, u) in owned.iter().enumerate() {
        if is_floating(u.gid) || diag[i] <= 0.0 {
            diag[i] = 1.0;
        }
    }
    let mut all_d: Vec<f64> = comm.gather_to_root(&diag).concat();
    comm.broadcast_f64(&mut all_d);
    let sq = |g: u64| all_d[g as usize].sqrt();
    for (t, &kv) in a.throats.iter().zip(&k) {
        if kv == 0.0 {
            continue;
        }
        for (me, other) in [(t.units[0], t.units[1]), (t.units[1], t.units[0])] {
            if me < lo || me >= lo + owned.len() as u64 {
                continue;
            }
            let ui = &a.units[idx[&me]];
            let uo = &a.units[idx[&other]];
            if is_floating(me) || is_floating(other) || imposed(&bc, ui.walls).is_some() {
                continue;
            }
            match imposed(&bc, uo.walls) {
                Some(p) => rhs[(me - lo) as usize] += kv * p,
                None => m.add(me, other, -kv / (sq(me) * sq(other)))?,
            }
        }
    }
    for (i, u) in owned.iter().enumerate() {
        let g = u.gid;
        m.add(g, g, 1.0)?;
        if is_floating(g) {
            rhs[i] = 0.0;
        } else if let Some(p) = imposed(&bc, u.walls) {
            rhs[i] = diag[i] * p;
        }
        rhs[i] /= sq(g);
    }
    let mat = m.assemble()?;
    let b = DistVector::from_local(&part, &rhs)?;
    let mut x = DistVector::zeros(&part)?;
    let assembly_s = t0.elapsed().as_secs_f64();
    let mut solver = Solver::new(&ctx, f.solver.clone())?;
    let report = solver.solve(&mat, &b, &mut x)?;
    let mut p_own = x.to_local()?;
    for (p, u) in p_own.iter_mut().zip(owned) {
        *p /= sq(u.gid);
    }
    let excluded: Vec<bool> = owned.iter().map(|u| is_floating(u.gid)).collect();
    for (p, &e) in p_own.iter_mut().zip(&excluded) {
        if e {
            *p = 0.0;
        }
    }
    // Every unit's pressure on every rank, in global order (ranks own contiguous ranges).
    let mut all_p: Vec<f64> = comm.gather_to_root(&p_own).concat();
    comm.broadcast_f64(&mut all_p);
    let pressure_of = |g: u64| all_p[g as usize];
    // Wall fluxes (throats counted on the rank of their lower unit) and unit imbalance.
    let mut flux = [ExactSum::new(), ExactSum::new(), ExactSum::new(), ExactSum::new(), ExactSum::new(), ExactSum::new()];
    for (t, &kv) in a.throats[..a.owned_throats].iter().zip(&k) {
        let (u0, u1) = (&a.units[idx[&t.units[0]]], &a.units[idx[&t.units[1]]]);
        for w in 0..6 {
            if !matches!(bc[w], WallFlow::Pressure { .. }) {
                continue;
            }
            let (in0, in1) = (imposed(&bc, u0.walls).is_some() && u0.walls & (1 << w) != 0, imposed(&bc, u1.walls).is_some() && u1.walls & (1 << w) != 0);
            let q01 = kv * (pressure_of(t.units[0]) - pressure_of(t.units[1]));
            if in1 && !in0 {
                flux[w].add(q01); // from unit 0 into the wall unit 1: out through wall w
            } else if in0 && !in1 {
                flux[w].add(-q01);
            }
        }
    }
    comm.sum_exact(&mut flux);
    let wall_flux: [f64; 6] = std::array::from_fn(|w| flux[w].value());
    let mut net = vec![0.0; owned.len()];
    for (t, &kv) in a.throats.iter().zip(&k) {
        let q = kv * (pressure_of(t.units[0]) - pressure_of(t.units[1]));
        if t.units[0] >= lo && t.units[0] < lo + owned.len() as u64 {
            net[(t.units[0] - lo) as usize] += q;
        }
        if t.units[1] >= lo && t.units[1] < lo + owned.len() as u64 {
            net[(t.units[1] - lo) as usize] -= q;
        }
    }
    let mut worst = [owned
        .iter()
        .zip(&net)
        .filter(|(u, _)| !is_floating(u.gid) && imposed(&bc, u.walls).is_none())
        .map(|(_, q)| q.abs())
        .fold(0.0, f64::max)];
    comm.max_in_place(&mut worst);
    let flux_scale = wall_flux.iter().map(|q| q.abs()).sum::<f64>() / 2.0;
    let max_imbalance = if flux_scale > 0.0 { worst[0] / flux_scale } else { worst[0] };
    // Permeability: one pair of opposite walls with imposed pressures.
    let permeability = (0..3).find_map(|axis| {
        let (Some(WallFlow::Pressure { value: p0 }), Some(WallFlow::Pressure { value: p1 })) = (bc.get(2 * axis).copied(), bc.get(2 * axis + 1).copied()) else {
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
    });
    Ok(SaturatedFlow {
        pressure: p_own,
        excluded,
        wall_flux,
        max_imbalance,
        report,
        units: a.total_units,
        excluded_units: floating.len() as u64,
        clamped,
        permeability,
        assembly_s,
    })
}
