//! One DEM step: the stages in order, each timed.

use super::contact::{self, ball_ball, ball_wall, restitution, PairParams};
use super::contacts::Contacts;
use super::grains::{sphere_volume, Grains};
use super::material::{effective_mass, effective_modulus, effective_shear_modulus, pair_friction, Material};
use super::neighbor::NeighborSearch;
use super::volume::{cap_volume, lens_volume};
use super::walls::Walls;
use super::DemError;
use crate::case::DampingSpec;
use crate::par::Comm;
use nalgebra::Vector3;
use std::time::Instant;

/// Parameters of the DEM, fixed between set-up and the end of a stage.
#[derive(Debug, Clone, PartialEq)]
pub struct DemParams {
    /// Time step [s].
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
    /// Touching grain-grain pairs.
    pub contacts: u64,
    /// Touching grain-wall pairs.
    pub wall_contacts: u64,
    /// Sum of the magnitudes of all contact forces [N].
    pub contact_force_sum: f64,
    /// Elastic energy stored in all contacts [J].
    pub elastic_energy: f64,
    /// Whether the neighbour list was rebuilt in this step.
    pub rebuilt: bool,
}

/// Accumulated wall-clock time per stage [s].
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct StageTimes {
    pub integrate: f64,
    pub walls: f64,
    pub neighbor: f64,
    pub forces: f64,
    pub reduce: f64,
}

/// The DEM stage: scratch memory and timers only; all state is passed in.
#[derive(Debug, Default)]
pub struct DemPipeline {
    search: NeighborSearch,
    /// Whether forces exist for the current state (false before the first step or after a change).
    primed: bool,
    /// Stage timers.
    pub times: StageTimes,
    /// Steps done by this pipeline.
    pub steps: u64,
    /// Report of the last force evaluation.
    pub last: StepReport,
}

impl DemPipeline {
    /// Forgets the forces, so that the next step re-evaluates them first (after the state was changed
    /// from outside: grains added, friction changed, restart).
    pub fn invalidate(&mut self) {
        self.primed = false;
    }

    /// Advances the state by one time step `p.dt` (velocity Verlet):
    /// kick (half), drift, move walls, refresh the neighbour list, evaluate forces, reduce the wall
    /// forces over ranks, kick (half).
    pub fn step(&mut self, g: &mut Grains, c: &mut Contacts, w: &mut Walls, p: &DemParams, comm: &Comm) -> Result<StepReport, DemError> {
        self.prime(g, c, w, p, comm);
        let dt = p.dt;
        let t0 = Instant::now();
        kick(g, p, 0.5 * dt);
        for i in 0..g.len() {
            let v = g.vel[i];
            g.pos[i] += v * dt;
        }
        let t1 = Instant::now();
        let ext = box_extents(g, w, comm);
        w.advance(dt, ext, &p.gravity);
        let t2 = Instant::now();
        self.times.integrate += (t1 - t0).as_secs_f64();
        self.times.walls += (t2 - t1).as_secs_f64();

        let rebuilt = self.refresh_neighbors(g, c, w, p, false);
        let mut report = self.evaluate_forces(g, c, w, p, comm);
        report.rebuilt = rebuilt;

        let t3 = Instant::now();
        let check = kick(g, p, 0.5 * dt);
        self.times.integrate += t3.elapsed().as_secs_f64();
        self.steps += 1;
        if !check.is_finite() {
            let i = g.first_non_finite().unwrap_or(0);
            return Err(DemError::NonFinite {
                id: g.id.get(i).copied().unwrap_or(0),
                step: self.steps,
                pos: g.pos.get(i).map_or([f64::NAN; 3], |x| [x.x, x.y, x.z]),
                vel: g.vel.get(i).map_or([f64::NAN; 3], |x| [x.x, x.y, x.z]),
            });
        }
        self.last = report;
        Ok(report)
    }

    /// Builds the neighbour list and evaluates the forces of the current state, unless that was
    /// already done (collective). Measurements taken before the first step need it.
    pub fn prime(&mut self, g: &mut Grains, c: &mut Contacts, w: &mut Walls, p: &DemParams, comm: &Comm) {
        if !self.primed {
            self.refresh_neighbors(g, c, w, p, true);
            self.last = self.evaluate_forces(g, c, w, p, comm);
            self.primed = true;
        }
    }

    fn refresh_neighbors(&mut self, g: &Grains, c: &mut Contacts, w: &Walls, p: &DemParams, force: bool) -> bool {
        let t = Instant::now();
        let rebuild = force || NeighborSearch::needs_rebuild(c, g, w);
        if rebuild {
            self.search.rebuild(c, g, w, p.skin_fraction);
        }
        self.times.neighbor += t.elapsed().as_secs_f64();
        rebuild
    }

    /// Contact and gravity forces for the current positions and (half-step) velocities.
    fn evaluate_forces(&mut self, g: &mut Grains, c: &mut Contacts, w: &mut Walls, p: &DemParams, comm: &Comm) -> StepReport {
        let t = Instant::now();
        let dt = p.dt;
        let nmat = p.materials.len();
        let mut rep = StepReport::default();
        for i in 0..g.len() {
            g.force[i] = p.gravity * g.mass[i];
            g.torque[i] = Vector3::zeros();
        }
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
            rep.contacts += 1;
            rep.contact_force_sum += f.force_i.norm();
            rep.elastic_energy += f.elastic_energy;
        }
        let mut wall_force = [0.0f64; 12];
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
            wall_force[wk] += f.normal_force;
            wall_force[6 + wk] += f.normal_stiffness;
            rep.wall_contacts += 1;
            rep.contact_force_sum += f.force_i.norm();
            rep.elastic_energy += f.elastic_energy;
        }
        let t1 = Instant::now();
        self.times.forces += (t1 - t).as_secs_f64();
        comm.sum_in_place(&mut wall_force);
        w.force.copy_from_slice(&wall_force[..6]);
        w.stiffness.copy_from_slice(&wall_force[6..]);
        self.times.reduce += t1.elapsed().as_secs_f64();
        rep
    }
}

/// Half kick v += h a, with local damping applied to the acceleration; returns a sum of the new
/// velocities that is non-finite exactly when some velocity is (a free check for blow-ups).
fn kick(g: &mut Grains, p: &DemParams, h: f64) -> f64 {
    let lambda = p.local_damping;
    let mut check = 0.0;
    for i in 0..g.len() {
        let mut f = g.force[i];
        let mut t = g.torque[i];
        if lambda > 0.0 {
            for a in 0..3 {
                f[a] -= lambda * f[a].abs() * signum0(g.vel[i][a]);
                t[a] -= lambda * t[a].abs() * signum0(g.angvel[i][a]);
            }
        }
        g.vel[i] += f * (h / g.mass[i]);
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

/// Extent of the box per axis [m], from the walls, or from all ranks' grains for an axis with an
/// open side (lowest grain bottom to highest grain top).
pub fn box_extents(g: &Grains, w: &Walls, comm: &Comm) -> [f64; 3] {
    let open_axis = (0..3).any(|a| !(w.is_active(2 * a) && w.is_active(2 * a + 1)));
    let mut fallback = [0.0; 3];
    if open_axis {
        let mut lohi = [f64::INFINITY; 6];
        for i in 0..g.len() {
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

/// Volume of the solid inside the box on this rank [m^3]: sphere volumes less the lenses of touching
/// pairs and the caps cut by the walls (exact while no point lies in three grains at once, which the
/// small overlaps of Hertz contacts guarantee in practice).
pub fn solid_volume(g: &Grains, c: &Contacts, w: &Walls) -> f64 {
    let mut v: f64 = g.radius.iter().map(|&r| sphere_volume(r)).sum();
    for k in 0..c.pair_i.len() {
        let (i, j) = (c.pair_i[k] as usize, c.pair_j[k] as usize);
        let d = (g.pos[j] - g.pos[i]).norm();
        v -= lens_volume(g.radius[i], g.radius[j], d);
    }
    for k in 0..c.wall_grain.len() {
        let i = c.wall_grain[k] as usize;
        let wk = c.wall_id[k] as usize;
        let dist = (g.pos[i] - w.point(wk)).dot(&w.inward(wk));
        if dist < g.radius[i] {
            v -= cap_volume(g.radius[i], g.radius[i] - dist);
        }
    }
    v
}

/// Sum over this rank's grains of the net force magnitude |F_i| [N] (numerator of the unbalanced-force ratio).
pub fn net_force_sum(g: &Grains) -> f64 {
    g.force.iter().map(|f| f.norm()).sum()
}
