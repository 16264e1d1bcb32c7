//! The saturated (single-phase) pressure solve on the pore units: Eq. 3 of Sweijen et al. (2020)
//! without volume change, with per-wall imposed pressures, and the boundary fluxes and intrinsic
//! permeability that follow from it (docs/method.md §7).

use super::clusters::clusters;
use super::network::FlowNetwork;
use super::system::{PressureSystem, SystemReport};
use super::{FlowError, Permeability};
use crate::case::{FloatingClusters, FlowSection, WallFlow};
use crate::dem::{WallMask, WallPlanes};
use crate::par::exact_sum::ExactSum;
use crate::par::Comm;
use crate::pore::{Assembly, PoreUnit};

/// Result of one saturated solve, as every rank holds it.
#[derive(Debug, Clone)]
pub struct SaturatedFlow {
    /// Pressure of every unit this rank owns \[Pa\] (0 for excluded units).
    pub pressure: Vec<f64>,
    /// Whether each owned unit was left out (floating cluster).
    pub excluded: Vec<bool>,
    /// Net outflow through each wall [m^3/s] (positive = leaving the packing).
    pub wall_flux: [f64; 6],
    /// Largest |sum_j k_ij (p_i - p_j)| over free units, over the mean |wall flux| [-].
    pub max_imbalance: f64,
    pub report: SystemReport,
    /// Number of units in the system and left out.
    pub units: u64,
    pub excluded_units: u64,
    /// Conductances clamped (if clamping is on).
    pub clamped: u64,
    /// Intrinsic permeability [m^2] and the wall pair and pressure drop it was computed for.
    pub permeability: Option<Permeability>,
    /// Assembly time \[s\].
    pub assembly_s: f64,
}

/// The imposed water pressure of a unit touching walls `walls`, if one of them has one \[Pa\].
fn imposed(bc: &[WallFlow; 6], walls: WallMask) -> Option<f64> {
    walls.iter().find_map(|w| bc[w].water_pressure(0.0))
}

/// The saturated solve as an object kept across calls: the network view and the pressure system
/// (with its hypre matrix and AMG setup) survive while the assembly's topology is the same, so a
/// second solve after a change of conductances reuses the setup and updates the matrix in place.
#[derive(Debug, Default)]
pub struct SaturatedSolver {
    net: Option<FlowNetwork>,
    system: Option<PressureSystem>,
    /// The previous solution, the next initial guess.
    last: Option<Vec<f64>>,
}

impl SaturatedSolver {
    pub fn new() -> Self {
        Self::default()
    }

    /// Whether `net` was built for the same units and throats as `a` holds.
    fn same_topology(net: &FlowNetwork, a: &Assembly) -> bool {
        net.units.len() == a.units.len()
            && net.throats.len() == a.throats.len()
            && net.units.iter().zip(&a.units).all(|(x, y)| x.gid == y.gid)
            && net.throats.iter().zip(&a.throats).all(|(x, y)| x.units == y.units)
    }

    /// Solves the saturated system on the assembly `a` in the box `walls` with the grains' total
    /// surface `solid_surface` [m^2] (for clamping). Collective. The stages: conductances, floating
    /// clusters, assembly of the system, solve, fluxes, permeability.
    pub fn solve(&mut self, a: &Assembly, walls: &WallPlanes, solid_surface: f64, f: &FlowSection, comm: &Comm) -> Result<SaturatedFlow, FlowError> {
        let t0 = std::time::Instant::now();
        let bc = f.walls.as_array();
        if !bc.iter().any(|b| b.water_pressure(0.0).is_some()) {
            return Err(FlowError::NoDirichlet);
        }
        // The network view (its units carry the current geometry) and, on a new topology, a new
        // system.
        let reuse = self.net.as_ref().is_some_and(|n| Self::same_topology(n, a));
        let net = if reuse {
            let n = self.net.as_mut().expect("checked");
            n.units.clone_from(&a.units);
            n.throats.clone_from(&a.throats);
            n
        } else {
            self.system = None;
            self.last = None;
            self.net.insert(FlowNetwork::new(a, comm))
        };
        let (k, clamped) = conductances(net, f, solid_surface, comm);
        let root: Vec<bool> = net.owned_units().iter().map(|u| imposed(&bc, u.walls).is_some()).collect();
        let all_conduct = f.clamp.is_some_and(|c| c.min > 0.0);
        let edges = net.edges(|t| all_conduct || net.throats[t].conductance_factor > 0.0);
        let cl = clusters(net.owned.clone(), &edges, &root, &net.halo, &net.halo_ids, comm);
        if cl.floating_units > 0 && f.floating == FloatingClusters::Error {
            return Err(FlowError::FloatingCluster { units: cl.floating_units as usize, clusters: cl.floating_clusters as usize });
        }
        // Floating flags of owned and halo units.
        let mut floating: Vec<f64> = cl.rooted.iter().map(|&r| (!r) as u8 as f64).collect();
        floating.resize(net.units.len(), 0.0);
        net.refresh_halo(&mut floating, 1, comm);
        let is_floating: Vec<bool> = floating.iter().map(|&x| x != 0.0).collect();
        let system = match self.system.as_mut() {
            Some(s) => s,
            None => self.system.insert(PressureSystem::new(net.owned.clone(), &f.solver, comm)?),
        };
        let (mat, rhs, scale) = assemble(net, &bc, &k, &is_floating, system, comm)?;
        system.set_matrix(mat)?;
        system.set_row_weights(scale[..net.n_owned()].iter().map(|d| 1.0 / d.sqrt()).collect());
        let assembly_s = t0.elapsed().as_secs_f64();
        let x0 = match &self.last {
            Some(y) if y.len() == rhs.len() => y.clone(),
            _ => vec![0.0; rhs.len()],
        };
        let (y, report) = system.solve(&rhs, &x0)?;
        let n = net.n_owned();
        let excluded: Vec<bool> = is_floating[..n].to_vec();
        let mut p: Vec<f64> = (0..net.units.len()).map(|i| if i < n && !excluded[i] { y[i] } else { 0.0 }).collect();
        net.refresh_halo(&mut p, 1, comm);
        self.last = Some(y);
        let wall_flux = wall_fluxes(net, &bc, &k, &p, comm);
        let max_imbalance = imbalance(net, &bc, &k, &p, &is_floating, &wall_flux, comm);
        Ok(SaturatedFlow {
            pressure: p[..n].to_vec(),
            excluded,
            wall_flux,
            max_imbalance,
            report,
            units: a.total_units,
            excluded_units: cl.floating_units,
            clamped,
            permeability: permeability(&bc, walls, f.viscosity, &wall_flux),
            assembly_s,
        })
    }
}

/// Solves the saturated system once; see [`SaturatedSolver::solve`]. Collective.
pub fn solve_saturated(a: &Assembly, walls: &WallPlanes, solid_surface: f64, f: &FlowSection, comm: &Comm) -> Result<SaturatedFlow, FlowError> {
    SaturatedSolver::new().solve(a, walls, solid_surface, f, comm)
}

/// Throat conductances k = factor / mu [m^3/(Pa s)] of this rank's throats, clamped to
/// [min, max] K_g if asked (K_g = L_mean V_void / (8 mu S_solid)); and the number clamped.
fn conductances(net: &FlowNetwork, f: &FlowSection, solid_surface: f64, comm: &Comm) -> (Vec<f64>, u64) {
    let mu = f.viscosity;
    let mut k: Vec<f64> = net.throats.iter().map(|t| t.conductance_factor / mu).collect();
    let Some(c) = &f.clamp else { return (k, 0) };
    let len = |e: &[usize; 2]| {
        let (p, q) = (net.units[e[0]].position, net.units[e[1]].position);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let mut sums = [ExactSum::new(), ExactSum::new(), ExactSum::new()];
    for e in &net.ends[..net.owned_throats] {
        sums[0].add(len(e));
        sums[1].add(1.0);
    }
    for u in net.owned_units() {
        sums[2].add(u.volume);
    }
    comm.sum_exact(&mut sums);
    let l_mean = sums[0].value() / sums[1].value().max(1.0);
    let kg = l_mean * sums[2].value() / (8.0 * mu * solid_surface);
    let mut clamped = [0u64];
    for (i, kv) in k.iter_mut().enumerate() {
        let v = kv.clamp(c.min * kg, c.max * kg);
        if v != *kv && i < net.owned_throats {
            clamped[0] += 1;
        }
        *kv = v;
    }
    comm.sum_u64_in_place(&mut clamped);
    (k, clamped[0])
}

/// The owned rows of the system: the matrix, the right-hand side, and the diagonal D of every
/// local unit (owned and halo). The solve measures its residual in the unit-diagonal scaling
/// D^(-1/2) (`PressureSystem::set_row_weights`), so that the tolerance bounds the mass imbalance
/// of every unit whatever the spread of the conductances, while the AMG is built on the unscaled
/// matrix, whose rows sum to zero (docs/performance.md, "The pressure solve at scale").
fn assemble(
    net: &FlowNetwork,
    bc: &[WallFlow; 6],
    k: &[f64],
    is_floating: &[bool],
    system: &PressureSystem,
    comm: &Comm,
) -> Result<(crate::linalg::DistMatrixBuilder, Vec<f64>, Vec<f64>), FlowError> {
    let n = net.n_owned();
    let mut diag = vec![0.0; net.units.len()];
    for (e, &kv) in net.ends.iter().zip(k) {
        for &i in e {
            if i < n {
                diag[i] += kv;
            }
        }
    }
    for (i, d) in diag[..n].iter_mut().enumerate() {
        if is_floating[i] || *d <= 0.0 {
            *d = 1.0;
        }
    }
    net.refresh_halo(&mut diag, 1, comm);
    let walls_of = |i: usize| net.units[i].walls;
    let mut m = system.builder();
    let mut rhs = vec![0.0; n];
    for (e, &kv) in net.ends.iter().zip(k) {
        if kv == 0.0 {
            continue;
        }
        for (me, other) in [(e[0], e[1]), (e[1], e[0])] {
            if me >= n {
                continue;
            }
            if is_floating[me] || is_floating[other] || imposed(bc, walls_of(me)).is_some() {
                continue;
            }
            match imposed(bc, walls_of(other)) {
                Some(p) => rhs[me] += kv * p,
                None => m.add(net.gid(me), net.gid(other), -kv)?,
            }
        }
    }
    for i in 0..n {
        let g = net.gid(i);
        m.add(g, g, diag[i])?;
        if is_floating[i] {
            rhs[i] = 0.0;
        } else if let Some(p) = imposed(bc, walls_of(i)) {
            rhs[i] = diag[i] * p;
        }
    }
    Ok((m, rhs, diag))
}

/// Net outflow through each wall with an imposed pressure [m^3/s]: the flow from the other units
/// into that wall's units (throats counted on the rank of their lower unit).
fn wall_fluxes(net: &FlowNetwork, bc: &[WallFlow; 6], k: &[f64], p: &[f64], comm: &Comm) -> [f64; 6] {
    let mut flux: [ExactSum; 6] = std::array::from_fn(|_| ExactSum::new());
    for (e, &kv) in net.ends[..net.owned_throats].iter().zip(k) {
        let (u0, u1) = (&net.units[e[0]], &net.units[e[1]]);
        let q01 = kv * (p[e[0]] - p[e[1]]);
        for w in (0..6).filter(|&w| bc[w].water_pressure(0.0).is_some()) {
            let on = |u: &PoreUnit| imposed(bc, u.walls).is_some() && u.walls.contains(w);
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
fn imbalance(net: &FlowNetwork, bc: &[WallFlow; 6], k: &[f64], p: &[f64], is_floating: &[bool], wall_flux: &[f64; 6], comm: &Comm) -> f64 {
    let n = net.n_owned();
    let mut q_net = vec![0.0; n];
    for (e, &kv) in net.ends.iter().zip(k) {
        let q = kv * (p[e[0]] - p[e[1]]);
        if e[0] < n {
            q_net[e[0]] += q;
        }
        if e[1] < n {
            q_net[e[1]] -= q;
        }
    }
    let mut worst = [(0..n)
        .filter(|&i| !is_floating[i] && imposed(bc, net.units[i].walls).is_none())
        .map(|i| q_net[i].abs())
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
fn permeability(bc: &[WallFlow; 6], walls: &WallPlanes, mu: f64, wall_flux: &[f64; 6]) -> Option<Permeability> {
    (0..3).find_map(|axis| {
        let (Some(p0), Some(p1)) = (bc[2 * axis].water_pressure(0.0), bc[2 * axis + 1].water_pressure(0.0)) else {
            return None;
        };
        let others = bc.iter().enumerate().filter(|(w, _)| w / 2 != axis).all(|(_, b)| matches!(b, WallFlow::NoFlow));
        if !others || p0 == p1 {
            return None;
        }
        let length = walls.extent(axis);
        let (a1, a2) = ((axis + 1) % 3, (axis + 2) % 3);
        let area = walls.extent(a1) * walls.extent(a2);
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
