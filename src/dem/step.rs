//! One DEM step: the stages in order, each timed.

use super::contact::{self, ball_ball, ball_wall, restitution, PairParams};
use super::contacts::Contacts;
use super::grains::{sphere_volume, Grains};
use super::material::{effective_mass, effective_modulus, effective_shear_modulus, pair_friction, Material};
use super::halo::{self, HaloLists};
use super::neighbor::{outside_skin, walls_moved, History, NeighborSearch};
use super::volume::{cap_volume, lens_volume};
use super::walls::Walls;
use super::DemError;
use crate::case::DampingSpec;
use crate::par::{Comm, ExactSum, Slabs};
use nalgebra::Vector3;
use rustc_hash::FxHashMap;
use std::time::Instant;

/// Parameters of the DEM, fixed between set-up and the end of a stage.
#[derive(Debug, Clone, PartialEq)]
pub struct DemParams {
    /// Time step \[s\].
    pub dt: f64,
    /// Gravitational acceleration [m/s^2].
    pub gravity: Vector3<f64>,
    /// Grain materials, indexed by `Grains::material`.
    pub materials: Vec<Material>,
    /// Material of the walls.
    pub wall_material: Material,
    /// Mixed grain-grain parameters, `pair[a * n + b]` for materials a, b.
    pub pair: Vec<PairParams>,
    /// Mixed grain-wall parameters per grain material.
    pub wall_pair: Vec<PairParams>,
    /// Local damping fraction lambda [-] (0 = none).
    pub local_damping: f64,
    /// Verlet skin as a fraction of the largest diameter [-].
    pub skin_fraction: f64,
}

impl DemParams {
    /// Mixes the pair tables from the materials and the damping model.
    pub fn new(
        materials: Vec<Material>,
        wall_material: Material,
        damping: DampingSpec,
        dt: f64,
        gravity: Vector3<f64>,
        skin_fraction: f64,
    ) -> Self {
        let (zeta, local) = match damping {
            DampingSpec::None => (0.0, 0.0),
            DampingSpec::Viscous { restitution: e } => (restitution::damping_ratio(e), 0.0),
            DampingSpec::Local { fraction } => (0.0, fraction),
        };
        let mix = |a: &Material, b: &Material| PairParams {
            e_star: effective_modulus(a, b),
            g_star: effective_shear_modulus(a, b),
            friction: pair_friction(a, b),
            damping_ratio: zeta,
        };
        let pair = materials.iter().flat_map(|a| materials.iter().map(move |b| mix(a, b))).collect();
        let wall_pair = materials.iter().map(|a| mix(a, &wall_material)).collect();
        Self { dt, gravity, materials, wall_material, pair, wall_pair, local_damping: local, skin_fraction }
    }

    /// Sets the grain-grain friction coefficient of every pair [-] (walls keep theirs); used by the
    /// compaction protocol's reduced-friction stage.
    pub fn set_grain_friction(&mut self, mu: f64) {
        for m in &mut self.materials {
            m.friction = mu;
        }
        for p in &mut self.pair {
            p.friction = mu;
        }
    }
}

/// What one step measured on this rank (sums are local; reduce over ranks where needed).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepReport {
    /// Touching grain-grain pairs whose smaller-id grain is owned here (so each pair counts once
    /// over all ranks).
    pub contacts: u64,
    /// Touching contacts of owned grains with walls.
    pub wall_contacts: u64,
    /// Elastic energy of the contacts of owned grains, half of each pair to each grain \[J\] (local).
    pub elastic_energy: f64,
    /// Whether the neighbour list was rebuilt in this step.
    pub rebuilt: bool,
    /// Whether some rank asked to stop (a signal), reduced over ranks in this step.
    pub stop: bool,
}

/// Accumulated wall-clock time of each part of the DEM step \[s\].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct DemTimers {
    pub integrate: f64,
    pub walls: f64,
    /// Ghost updates, the global rebuild decision, migration and borders.
    pub halo: f64,
    pub neighbor: f64,
    pub forces: f64,
    pub reduce: f64,
}

/// Per-grain results of the last force evaluation, each summed in canonical (partner-id) order, so
/// that the global sums taken from them do not depend on the rank count.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PerGrain {
    /// Magnitudes of the contact forces attributed to the grain \[N\]: a pair's to its smaller-id
    /// grain, a wall contact's to its grain.
    pub contact_force: Vec<f64>,
    /// Elastic contact energy \[J\]: half of each pair's, all of each wall contact's.
    pub energy: Vec<f64>,
}

/// Counters of the distribution.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct HaloCounters {
    /// Grains that migrated into this rank.
    pub migrations_in: u64,
    /// Slab re-balances.
    pub rebalances: u64,
    /// Ghosts held after the last rebuild.
    pub ghosts: u64,
}

/// The DEM stage: scratch memory, the slab decomposition and timers; the physical state is passed in.
#[derive(Debug)]
pub struct DemPipeline {
    search: NeighborSearch,
    /// Whether forces exist for the current state (false before the first step or after a change).
    primed: bool,
    /// Timers of the parts of the step.
    pub times: DemTimers,
    /// Report of the last force evaluation.
    pub last: StepReport,
    /// Slab decomposition, set at the first rebuild and re-balanced when needed.
    pub slabs: Option<Slabs>,
    /// Axis of the slab cut (0 = x, 1 = y, 2 = z).
    pub axis: usize,
    /// Re-balance when the largest rank holds more than this times the mean number of grains.
    pub rebalance_above: f64,
    halo: HaloLists,
    halo_buf: [Vec<f64>; 4],
    /// Per-grain sums of the last force evaluation (owned grains first, as in `Grains`), filled only
    /// when `record_per_grain` is set (measurements need them; most steps do not).
    pub per_grain: PerGrain,
    /// Whether the per-grain sums of the last force evaluation were recorded.
    pub recorded: bool,
    /// Whether the next force evaluations fill `per_grain` and the report's sums. Default true; the
    /// time loop sets it only before the steps it measures.
    pub record_per_grain: bool,
    /// Distribution counters.
    pub counters: HaloCounters,
    wall_sums: Vec<ExactSum>,
    /// Rebuild at the next step whatever the displacements say (after a restart).
    force_rebuild: bool,
    /// Histories to merge at the next rebuild (from a checkpoint).
    pending_history: Option<History>,
    /// External forces by grain id (the fluid's, held over a coupled interval), and the same for
    /// the owned grains in their current order (empty until aligned after a rebuild).
    external: Option<FxHashMap<u64, ExternalForce>>,
    external_owned: Vec<ExternalForce>,
    /// The drag coefficients of `external_owned` (empty when none has one) \[N s/m\].
    external_drag: Vec<f64>,
    /// New external forces were set: the next step puts them in place of the old in the stored forces.
    external_swap: bool,
}

/// An external force on a grain through its centre: F - c v, with F held and the linear drag
/// -c v taken implicitly in the velocity update, so that it is stable for any c dt / m (a grain
/// overdamped by the water, docs/method.md §12.5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExternalForce {
    /// The held part F \[N\].
    pub force: Vector3<f64>,
    /// The drag coefficient c \[N s/m\] (0 = none).
    pub drag: f64,
}

impl Default for DemPipeline {
    fn default() -> Self {
        Self::new(2)
    }
}

impl DemPipeline {
    /// A pipeline that cuts the box into slabs along `axis`.
    pub fn new(axis: usize) -> Self {
        Self {
            search: NeighborSearch::default(),
            primed: false,
            times: DemTimers::default(),
            last: StepReport::default(),
            slabs: None,
            axis,
            rebalance_above: 1.05,
            halo: HaloLists::default(),
            halo_buf: Default::default(),
            per_grain: PerGrain::default(),
            record_per_grain: true,
            recorded: false,
            counters: HaloCounters::default(),
            wall_sums: vec![ExactSum::default(); 12],
            force_rebuild: false,
            pending_history: None,
            external: None,
            external_owned: Vec::new(),
            external_drag: Vec::new(),
            external_swap: false,
        }
    }

    /// Sets external forces on the grains, by id, from the next step on (the map must hold every
    /// grain this rank may own until the next call: its own and its neighbours'); `None` removes
    /// them.
    pub fn set_external_forces(&mut self, forces: Option<FxHashMap<u64, ExternalForce>>) {
        self.external = forces;
        self.external_swap = true;
    }

    /// Takes the external forces out of the stored forces of the owned grains and forgets them.
    /// Before a checkpoint that a restart is to continue bit for bit: a restart starts from the
    /// checkpoint's forces with no external ones, so the run does too, and the next
    /// [`Self::set_external_forces`] adds the new ones alike in both.
    pub fn drop_external(&mut self, g: &mut Grains) {
        if self.external_owned.len() == g.owned {
            for (f, e) in g.force[..g.owned].iter_mut().zip(&self.external_owned) {
                *f -= e.force;
            }
        }
        self.external_owned.clear();
        self.external_drag.clear();
        self.external = None;
        self.external_swap = false;
    }

    /// The new external forces in place of the old in the stored forces of the owned grains, so
    /// that the step's first half kick uses the new force with the new drag.
    fn swap_external(&mut self, g: &mut Grains) -> Result<(), DemError> {
        if !self.external_swap {
            return Ok(());
        }
        self.external_swap = false;
        let old = std::mem::take(&mut self.external_owned);
        self.align_external(g)?;
        let owned = g.owned;
        for i in 0..owned {
            let o = if old.len() == owned { old[i].force } else { Vector3::zeros() };
            let n = self.external_owned.get(i).map_or(Vector3::zeros(), |e| e.force);
            g.force[i] += n - o;
        }
        Ok(())
    }

    /// The external forces of the owned grains in their current order (after a rebuild moved them).
    fn align_external(&mut self, g: &Grains) -> Result<(), DemError> {
        if self.external_owned.len() == g.owned && self.external.is_some() {
            return Ok(());
        }
        self.external_owned.clear();
        self.external_drag.clear();
        let Some(map) = &self.external else { return Ok(()) };
        for &id in &g.id[..g.owned] {
            self.external_owned.push(*map.get(&id).ok_or(DemError::NoExternalForce { id })?);
        }
        if self.external_owned.iter().any(|e| e.drag != 0.0) {
            self.external_drag = self.external_owned.iter().map(|e| e.drag).collect();
        }
        Ok(())
    }

    /// Forgets the forces, so that the next step re-evaluates them first (after the state was changed
    /// from outside: grains added, friction changed).
    pub fn invalidate(&mut self) {
        self.primed = false;
    }

    /// Marks the stored forces as valid for the current state (after a restart, whose checkpoint holds
    /// the forces of the step it was written at), so that the next step does not evaluate them
    /// again; the neighbour list and the ghosts are rebuilt at that step.
    pub fn resume(&mut self, history: History) {
        self.primed = true;
        self.last = StepReport::default();
        self.slabs = None;
        self.force_rebuild = true;
        self.pending_history = Some(history);
    }

    /// Builds the distribution and the neighbour list and evaluates the forces of the current state,
    /// unless that was already done (collective). Measurements taken before the first step need it.
    pub fn prime(&mut self, g: &mut Grains, c: &mut Contacts, w: &mut Walls, p: &DemParams, comm: &Comm) -> Result<(), DemError> {
        if !self.primed {
            self.rebuild_all(g, c, w, p, comm)?;
            self.align_external(g)?;
            self.last = self.evaluate_forces(g, c, w, p, comm);
            self.primed = true;
            self.force_rebuild = false;
            self.external_swap = false;
        }
        Ok(())
    }

    /// Advances the state by one time step `p.dt` (velocity Verlet):
    /// half kick and drift of the owned grains, walls, ghost update, neighbour list (rebuilt with
    /// migration and new ghosts when any rank needs it), forces, reduction of the wall forces, half kick.
    /// `stop` is this rank's request to stop (a signal); the step reduces it over ranks.
    pub fn step(&mut self, g: &mut Grains, c: &mut Contacts, w: &mut Walls, p: &DemParams, comm: &Comm) -> Result<StepReport, DemError> {
        self.step_flagged(g, c, w, p, comm, false)
    }

    /// [`DemPipeline::step`] with this rank's stop request.
    pub fn step_flagged(
        &mut self,
        g: &mut Grains,
        c: &mut Contacts,
        w: &mut Walls,
        p: &DemParams,
        comm: &Comm,
        stop: bool,
    ) -> Result<StepReport, DemError> {
        self.prime(g, c, w, p, comm)?;
        let dt = p.dt;
        let t0 = Instant::now();
        self.swap_external(g)?;
        kick(g, p, 0.5 * dt, &self.external_drag);
        // Drift, and in the same pass the skin test of the neighbour list (see `neighbor`): a grain
        // whose displacement plus growth since the last build exceeds half the skin forces a rebuild.
        let half = 0.5 * c.skin;
        let listed = c.ref_pos.len() == g.owned;
        let mut moved_too_far = !listed;
        for i in 0..g.owned {
            let v = g.vel[i];
            g.pos[i] += v * dt;
            if listed {
                moved_too_far |= outside_skin(&g.pos[i], &c.ref_pos[i], g.radius[i], c.ref_radius[i], half);
            }
        }
        let t1 = Instant::now();
        let ext = box_extents(g, w, comm);
        w.advance(dt, ext, &p.gravity);
        let t2 = Instant::now();
        self.times.integrate += (t1 - t0).as_secs_f64();
        self.times.walls += (t2 - t1).as_secs_f64();

        halo::forward(g, &self.halo, comm, &mut self.halo_buf);
        let local = self.force_rebuild || moved_too_far || walls_moved(c, w);
        let flags = comm.max_u64(local as u64 | (stop as u64) << 1);
        self.times.halo += t2.elapsed().as_secs_f64();
        let rebuilt = flags & 1 != 0;
        if rebuilt {
            self.rebuild_all(g, c, w, p, comm)?;
            self.force_rebuild = false;
        }
        self.align_external(g)?;
        let mut report = self.evaluate_forces(g, c, w, p, comm);
        report.rebuilt = rebuilt;
        report.stop = flags & 2 != 0;

        let t3 = Instant::now();
        let check = kick(g, p, 0.5 * dt, &self.external_drag);
        self.times.integrate += t3.elapsed().as_secs_f64();
        if !check.is_finite() {
            let i = g.first_non_finite().unwrap_or(0);
            return Err(DemError::NonFinite {
                id: g.id.get(i).copied().unwrap_or(0),
                pos: g.pos.get(i).map_or([f64::NAN; 3], |x| [x.x, x.y, x.z]),
                vel: g.vel.get(i).map_or([f64::NAN; 3], |x| [x.x, x.y, x.z]),
            });
        }
        self.last = report;
        Ok(report)
    }

    /// Sends every grain to the rank of its slab, with its ghosts and the neighbour list, without
    /// evaluating forces (after a restart, whose forces are in the checkpoint; the next step
    /// rebuilds again). Collective.
    pub fn distribute(&mut self, g: &mut Grains, c: &mut Contacts, w: &Walls, p: &DemParams, comm: &Comm) -> Result<(), DemError> {
        self.rebuild_all(g, c, w, p, comm)
    }

    /// Histories out, migration (and re-balance), ghosts in, neighbour list. Collective.
    fn rebuild_all(&mut self, g: &mut Grains, c: &mut Contacts, w: &Walls, p: &DemParams, comm: &Comm) -> Result<(), DemError> {
        let t = Instant::now();
        self.external_owned.clear();
        self.external_drag.clear();
        let mut history = History::collect(c, g);
        if let Some(extra) = self.pending_history.take() {
            history.extend(extra);
        }
        g.clear_ghosts();
        let axis = self.axis;
        let mut slabs = match self.slabs.take() {
            Some(s) if s.bounds.len() == comm.size() + 1 => s,
            _ => {
                self.counters.rebalances += 1;
                Slabs::balanced(axis, &coords(g, axis), comm)
            }
        };
        let mut arrived = halo::migrate(g, &mut history, &slabs, comm);
        if comm.size() > 1 {
            let mut counts = [g.owned as f64, g.owned as f64];
            comm.sum_in_place(&mut counts[..1]);
            comm.max_in_place(&mut counts[1..]);
            let mean = counts[0] / comm.size() as f64;
            if counts[1] > self.rebalance_above * mean {
                slabs = Slabs::balanced(axis, &coords(g, axis), comm);
                self.counters.rebalances += 1;
                arrived += halo::migrate(g, &mut history, &slabs, comm);
            }
        }
        self.counters.migrations_in += arrived;
        if arrived > 0 {
            // Arrivals are appended: restore id order, which is spatial order for ids numbered by
            // position, so that the force loop walks memory in order.
            g.sort_owned_by_id();
        }
        let mut r_max = [g.max_radius()];
        comm.max_in_place(&mut r_max);
        let skin = p.skin_fraction * 2.0 * r_max[0];
        let range = 2.0 * r_max[0] + skin;
        self.halo = halo::borders(g, &slabs, range, comm)?;
        self.counters.ghosts = (g.len() - g.owned) as u64;
        self.slabs = Some(slabs);
        let t1 = Instant::now();
        self.times.halo += (t1 - t).as_secs_f64();
        self.search.rebuild(c, g, w, skin, &history);
        self.times.neighbor += t1.elapsed().as_secs_f64();
        Ok(())
    }

    /// Contact and gravity forces for the current positions and (half-step) velocities.
    fn evaluate_forces(&mut self, g: &mut Grains, c: &mut Contacts, w: &mut Walls, p: &DemParams, comm: &Comm) -> StepReport {
        let t = Instant::now();
        let dt = p.dt;
        let nmat = p.materials.len();
        let owned = g.owned;
        let mut rep = StepReport::default();
        for i in 0..g.len() {
            g.force[i] = if i < owned { p.gravity * g.mass[i] } else { Vector3::zeros() };
            g.torque[i] = Vector3::zeros();
        }
        // External forces act through the centres (a pressure adds no torque on a sphere).
        if self.external_owned.len() == owned {
            for (f, e) in g.force[..owned].iter_mut().zip(&self.external_owned) {
                *f += e.force;
            }
        }
        let record = self.record_per_grain;
        self.recorded = record;
        let pg = &mut self.per_grain;
        pg.contact_force.clear();
        pg.energy.clear();
        if record {
            pg.contact_force.resize(g.len(), 0.0);
            pg.energy.resize(g.len(), 0.0);
        }
        // Pairs in canonical order (smaller id first, sorted): each grain receives its contributions
        // in increasing order of partner id, on any number of ranks.
        for k in 0..c.pair_i.len() {
            let (i, j) = (c.pair_i[k] as usize, c.pair_j[k] as usize);
            let Some(geo) = ball_ball::geometry(&g.pos[i], g.radius[i], &g.pos[j], g.radius[j]) else {
                c.shear[k] = Vector3::zeros();
                continue;
            };
            let pp = &p.pair[g.material[i] as usize * nmat + g.material[j] as usize];
            let v_rel = ball_ball::relative_velocity(&geo, &g.vel[i], &g.angvel[i], &g.vel[j], &g.angvel[j]);
            let m_star = if pp.damping_ratio > 0.0 { effective_mass(g.mass[i], g.mass[j]) } else { 0.0 };
            let f = contact::resolve(&geo, &v_rel, pp, m_star, &mut c.shear[k], dt);
            let arm = geo.normal.cross(&f.tangential);
            g.force[i] += f.force_i;
            g.force[j] -= f.force_i;
            g.torque[i] += arm * geo.lever_i;
            g.torque[j] += arm * geo.lever_j;
            if i < owned {
                rep.contacts += 1;
            }
            if record {
                let mag = f.force_i.norm();
                pg.contact_force[i] += mag;
                pg.energy[i] += 0.5 * f.elastic_energy;
                pg.energy[j] += 0.5 * f.elastic_energy;
            }
        }
        for s in self.wall_sums.iter_mut() {
            *s = ExactSum::default();
        }
        for k in 0..c.wall_grain.len() {
            let i = c.wall_grain[k] as usize;
            let wk = c.wall_id[k] as usize;
            let Some(geo) = ball_wall::geometry(&g.pos[i], g.radius[i], &w.inward(wk), &w.point(wk)) else {
                c.wall_shear[k] = Vector3::zeros();
                continue;
            };
            let pp = &p.wall_pair[g.material[i] as usize];
            let v_rel = ball_wall::relative_velocity(&geo, &g.vel[i], &g.angvel[i], &w.velocity_vector(wk));
            let f = contact::resolve(&geo, &v_rel, pp, g.mass[i], &mut c.wall_shear[k], dt);
            g.force[i] += f.force_i;
            g.torque[i] += geo.normal.cross(&f.tangential) * geo.lever_i;
            self.wall_sums[wk].add(f.normal_force);
            self.wall_sums[6 + wk].add(f.normal_stiffness);
            rep.wall_contacts += 1;
            if record {
                let mag = f.force_i.norm();
                pg.contact_force[i] += mag;
                pg.energy[i] += f.elastic_energy;
            }
        }
        if record {
            rep.elastic_energy = pg.energy[..owned].iter().sum();
        }
        let t1 = Instant::now();
        self.times.forces += (t1 - t).as_secs_f64();
        comm.sum_exact(&mut self.wall_sums);
        for k in 0..6 {
            w.force[k] = self.wall_sums[k].value();
            w.stiffness[k] = self.wall_sums[6 + k].value();
        }
        self.times.reduce += t1.elapsed().as_secs_f64();
        rep
    }
}

/// Coordinates of the owned grains along `axis` \[m\].
fn coords(g: &Grains, axis: usize) -> Vec<f64> {
    g.pos[..g.owned].iter().map(|x| x[axis]).collect()
}

/// Half kick v += h a, with local damping applied to the acceleration and the external drag
/// coefficients `drag` of the owned grains (or none) implicit: v' = (v + h F / m) / (1 + h c / m),
/// backward Euler in the drag. Returns a sum of the new velocities that is non-finite exactly when
/// some velocity is (a free check for blow-ups).
fn kick(g: &mut Grains, p: &DemParams, h: f64, drag: &[f64]) -> f64 {
    let lambda = p.local_damping;
    let mut check = 0.0;
    for i in 0..g.owned {
        let mut f = g.force[i];
        let mut t = g.torque[i];
        if lambda > 0.0 {
            for a in 0..3 {
                f[a] -= lambda * f[a].abs() * signum0(g.vel[i][a]);
                t[a] -= lambda * t[a].abs() * signum0(g.angvel[i][a]);
            }
        }
        g.vel[i] += f * (h / g.mass[i]);
        if let Some(&c) = drag.get(i) {
            g.vel[i] /= 1.0 + h * c / g.mass[i];
        }
        g.angvel[i] += t * (h / g.inertia[i]);
        check += g.vel[i].x + g.vel[i].y + g.vel[i].z + g.angvel[i].x;
    }
    check
}

/// sign(x) with sign(0) = 0, as local damping needs (a grain at rest is not damped).
fn signum0(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// Extent of the box per axis \[m\], from the walls, or from all ranks' grains for an axis with an
/// open side (lowest grain bottom to highest grain top).
pub fn box_extents(g: &Grains, w: &Walls, comm: &Comm) -> [f64; 3] {
    let open_axis = (0..3).any(|a| !(w.is_active(2 * a) && w.is_active(2 * a + 1)));
    let mut fallback = [0.0; 3];
    if open_axis {
        let mut lohi = [f64::INFINITY; 6];
        for i in 0..g.owned {
            for a in 0..3 {
                lohi[a] = lohi[a].min(g.pos[i][a] - g.radius[i]);
                lohi[3 + a] = lohi[3 + a].min(-(g.pos[i][a] + g.radius[i]));
            }
        }
        comm.min_in_place(&mut lohi);
        for a in 0..3 {
            let lo = if w.is_active(2 * a) { w.position[2 * a] } else { lohi[a] };
            let hi = if w.is_active(2 * a + 1) { w.position[2 * a + 1] } else { -lohi[3 + a] };
            fallback[a] = (hi - lo).max(0.0);
        }
    }
    w.extents(fallback)
}

/// Volume of the solid inside the box held by this rank [m^3], as an exact sum: the owned grains'
/// sphere volumes, less the lenses of touching pairs whose smaller-id grain is owned here and the caps
/// cut by the walls (exact while no point lies in three grains at once, which the small overlaps of
/// Hertz contacts guarantee in practice).
pub fn solid_volume(g: &Grains, c: &Contacts, w: &Walls) -> ExactSum {
    let mut v = ExactSum::new();
    for &r in &g.radius[..g.owned] {
        v.add(sphere_volume(r));
    }
    for k in 0..c.pair_i.len() {
        let (i, j) = (c.pair_i[k] as usize, c.pair_j[k] as usize);
        if i >= g.owned {
            continue;
        }
        let d = (g.pos[j] - g.pos[i]).norm();
        v.add(-lens_volume(g.radius[i], g.radius[j], d));
    }
    for k in 0..c.wall_grain.len() {
        let i = c.wall_grain[k] as usize;
        let wk = c.wall_id[k] as usize;
        let dist = (g.pos[i] - w.point(wk)).dot(&w.inward(wk));
        if dist < g.radius[i] {
            v.add(-cap_volume(g.radius[i], g.radius[i] - dist));
        }
    }
    v
}

/// Sum over this rank's owned grains of the net force magnitude |F_i| \[N\] (numerator of the
/// unbalanced-force ratio), exact.
pub fn net_force_sum(g: &Grains) -> ExactSum {
    let mut s = ExactSum::new();
    for f in &g.force[..g.owned] {
        s.add(f.norm());
    }
    s
}
