//! The coupled step of the paper's Fig. 2 for grains that swell from the pore water
//! (`swelling.wetting = "pores"`; docs/method.md §10.2-§10.4). One pass of the time loop is one
//! coupled interval of length dt_c, run as the plan's stages, each with its own timer:
//!
//! 1. **growth** (start of the interval): the wetted fraction f_w of every grain from the wet
//!    units around it (its surface R^2 Omega in cells of units that hold water over its surface in
//!    all units), and the interval: dt_c = n dt_DEM with n = floor(min(dt_flow, dt_rates) / dt_DEM)
//!    in [1, `swelling.max_dem_substeps`] (with a slack of 1e-6 in log2), where dt_flow is the
//!    flow's own next step (its accuracy control) and dt_rates keeps the saturation change that the
//!    last interval's sources would cause within `flow.dynamic.max_saturation_change`; a rigid
//!    scene takes dt_c = min(dt_flow, dt_rates);
//! 2. **dem**: n DEM steps, each after growing the grains by Eq. 12 at their f_w (integrated
//!    exactly; a rigid scene grows them in place over dt_c);
//! 3. **geometry**: the water each grain took, its volume increase, is split over the wet cells
//!    around it in proportion to its surface there; the cell, unit and throat geometry is updated on
//!    the kept triangulation, or, when that is no longer regular for the moved and grown grains, the
//!    triangulation and the units are rebuilt (**retriangulation**) and the water, the start volumes
//!    and the sinks are remapped onto the new units ([`crate::swell::coupling::remap`]);
//! 4. **flow**: IMPES steps over dt_c with the sources dV/dt = (V_new - V_start) / dt_c and
//!    A = (water taken) / dt_c per unit, then the units take their new geometry (pc(s) laws,
//!    throats) with their water.
//!
//! Water: initial = in the pores + truncated + absorbed, to round-off (`water_balance_error`); the
//! water the pores gave up equals the grains' volume increase to round-off
//! (`grain_water_balance_error`).

use super::flow::FlowStage;
use super::growth::{bed_height, GrowthStage};
use super::stages::DemStage;
use super::{EndReason, RunIo, SimError, Simulation, StageId};
use crate::case::InterfacePressure;
use crate::dem::grains::sphere_volume;
use crate::flow::{FlowNetwork, Role, Sources, Truncation, UnitPhase, UnitState};
use crate::io::h5::Cell;
use crate::io::summary::Summary;
use crate::par::{Comm, ExactSum};
use crate::pore::cells::{CellRec, GrainPoint};
use crate::pore::PoreState;
use crate::swell::coupling::{self, load, GrainInCell, OldCell, RemapReport, LOAD_LEN};
use rustc_hash::FxHashMap;
use std::time::Instant;

/// The group of the coupled time series in the run file.
pub const SERIES: &str = "coupled_series";

/// Water left in the pores, relative to the initial water, below which the run ends: the pore
/// water is used up.
const USED_UP: f64 = 1e-6;

/// Growth left to every grain, over its whole range, below which the run ends: the grains are at
/// R_max (Eq. 12 approaches it exponentially).
const AT_MAX: f64 = 1e-3;

/// Slack [in powers of two] of the choice of the interval against the flow's own next step.
const INTERVAL_SLACK: f64 = 1e-6;

/// The coupling interval with fluid forces stays below this fraction of the stable interval of
/// the menisci's stiffness held over it (§12.5).
const FLUID_INTERVAL_SAFETY: f64 = 0.5;

/// With fluid forces, a grain that moves more than this many of its radii in one interval stops
/// the run: the pressures threw it (§12.6; the blow-ups measured threw grains 1.8 radii and more).
const THROWN: f64 = 1.0;

/// With fluid forces, the interval is cut (down to one DEM step) so that the fastest grain, at its
/// mean velocity over the last interval, moves at most this many of its radii in it: the pore
/// geometry and the pressures are those of the interval's start (§12.5).
const FLUID_MOVE: f64 = 0.25;

/// With fluid forces, a saturated unit whose throats pass less than this fraction of its water over
/// an interval at its threshold pressure holds its water as a held cluster does (§12.5).
const HELD_FRACTION: f64 = 1e-3;

/// Why the triangulation was rebuilt: the kept one's staleness ([`crate::pore::Stale`]), or a
/// checkpoint (which holds the state on a new triangulation, the one a restart builds).
pub const REBUILD_REASONS: [&str; 6] = ["inverted", "non_regular", "grain_lost", "uncertified", "cross_check", "checkpoint"];
const CHECKPOINT_REASON: usize = 5;

fn reason_index(s: &crate::pore::Stale) -> usize {
    use crate::pore::Stale;
    match s {
        Stale::Inverted(_) => 0,
        Stale::NonRegular(_) => 1,
        Stale::GrainLost(_) => 2,
        Stale::Uncertified(_) => 3,
        Stale::CrossCheck(_) => 4,
    }
}

fn setup(e: impl std::fmt::Display) -> SimError {
    SimError::Setup(e.to_string())
}

/// The coupled stage's state across intervals.
pub struct CoupledStage {
    /// The grains' surfaces in the cells of the owned units at the start of the interval, and each
    /// such cell's unit (local index in the flow network).
    surfaces: Vec<GrainInCell>,
    cell_unit: Vec<usize>,
    /// This interval: its length \[s\], its DEM steps and their length \[s\] (the case's DEM step,
    /// or with the fluid forces that step halved where the menisci's stiffness needs it, §12.5),
    /// and the flow steps it took.
    pub interval: f64,
    pub substeps: u64,
    dem_step: f64,
    pub flow_steps: u32,
    /// The per-cell sinks of the interval [m^3] (cells of the owned units, in order).
    cell_sink: Vec<f64>,
    /// Intervals so far, rebuilds of the triangulation and what their remaps did.
    pub intervals: u64,
    pub retriangulations: u64,
    pub remap: RemapReport,
    /// Rebuilds by why they were needed, indexed as [`REBUILD_REASONS`].
    rebuilds_by: [u64; 6],
    /// Water the owned grains took in since the start [m^3] (their volume increase).
    absorbed_by_grains: ExactSum,
    /// The next interval's bound from the rates of the last one \[s\].
    rate_bound: f64,
    /// Whether the grains move (a DEM stage) and whether they grow.
    dem: bool,
    grows: bool,
    max_substeps: u64,
    /// Global wetted fraction of the grains' surface at the start of the interval [-].
    pub wetted_area_fraction: f64,
    /// Largest relative mismatch of pores' and grains' absorbed water seen [-].
    pub grain_balance_max: f64,
    /// Largest void volume seen that pairwise overlaps count too much, relative to the void
    /// volume (`pore::VolumeChecks::overlap_excess`) [-].
    pub overlap_excess_max: f64,
    /// Largest (R_max - R) / (R_max - R0) of the grains at the start of the interval [-].
    growth_left: f64,
    /// Why the run ended, in words.
    pub end_reason: Option<String>,
    /// The sources and the new network of stage 3, for stage 4.
    pending: Option<(Sources, FlowNetwork)>,
    /// What a unit with an interface presses on its grains with (`forces.interface`, §12.4).
    fluid_law: InterfacePressure,
    /// Per owned grain, its mean velocity over the last interval \[m/s\]: the motion the flow's
    /// pressures answered, about which the drag is linearised (§12.5). Empty at the start and after
    /// a checkpoint of the schedule (a restart has none either).
    mean_velocity: FxHashMap<u64, nalgebra::Vector3<f64>>,
    /// Whether the fluids push on the grains (`forces.fluid`), the whole bed's fluid forces at the
    /// start of the last interval, and the wall time spent computing them \[s\].
    fluid_forces: bool,
    fluid_totals: Option<crate::flow::forces::FluidTotals>,
    fluid_force_s: f64,
    /// Largest over grains and intervals [-]: the DEM step against the critical step of the
    /// menisci's added stiffness alone, dt / (2 sqrt(m / k_f)); the interval against the stable
    /// interval of that stiffness held over it ([`stable_held_interval`]); the interval against
    /// 2 m / c_f of the water's drag.
    fluid_stiffness_max: [f64; 3],
    /// Largest displacement of a grain over one interval, in its radii, with fluid forces [-].
    fluid_displacement_max: f64,
    /// The most cells whose unit's pressure the menisci bound held in one interval, and the largest
    /// pressure it took off \[Pa\] (§12.5).
    fluid_capped_max: (u64, f64),
    /// How many times an interval may halve the DEM step for the menisci's stiffness
    /// (`forces.dem_step_halvings`), the intervals that did, and the shortest DEM step taken \[s\].
    max_halvings: u32,
    fluid_shortened_intervals: u64,
    fluid_dem_step_min: f64,
    /// Per owned grain at the interval's start: the pore pressures' force F0 \[N\], c_f \[N s/m\]
    /// and the velocity v0 \[m/s\] the drag is linearised about (held: F0 + c_f (v0 - v)).
    fluid_held: FxHashMap<u64, [f64; 7]>,
    /// The largest water pressure above the air's that the grains felt at the interval's start,
    /// and over the run \[Pa\] (0 without the forces).
    fluid_overpressure: f64,
    fluid_overpressure_max: f64,
}

impl CoupledStage {
    /// The stage at the start of the run, or with the counters of the checkpoint a restart reads
    /// (its flow state went into `flow`; `growth` takes the bed's initial height).
    pub fn new(sim: &Simulation, growth: &mut GrowthStage, comm: &Comm) -> Result<Self, SimError> {
        let sw = sim.case.swelling.as_ref().expect("a coupled scene has [swelling]");
        let mut c = Self {
            surfaces: Vec::new(),
            cell_unit: Vec::new(),
            interval: 0.0,
            substeps: 0,
            dem_step: sim.params.dt,
            flow_steps: 0,
            cell_sink: Vec::new(),
            intervals: 0,
            retriangulations: 0,
            remap: RemapReport::default(),
            rebuilds_by: [0; 6],
            absorbed_by_grains: ExactSum::new(),
            rate_bound: f64::INFINITY,
            dem: sim.case.run.max_steps > 0,
            grows: sw.k0 > 0.0,
            max_substeps: sw.max_dem_substeps,
            wetted_area_fraction: f64::NAN,
            grain_balance_max: 0.0,
            overlap_excess_max: 0.0,
            growth_left: 1.0,
            end_reason: None,
            pending: None,
            fluid_forces: sim.case.forces.is_some_and(|f| f.fluid),
            fluid_law: sim.case.forces.map_or(InterfacePressure::default(), |f| f.interface),
            mean_velocity: FxHashMap::default(),
            fluid_totals: None,
            fluid_force_s: 0.0,
            fluid_stiffness_max: [0.0; 3],
            fluid_displacement_max: 0.0,
            fluid_capped_max: (0, 0.0),
            max_halvings: sim.case.forces.map_or(0, |f| f.dem_step_halvings),
            fluid_shortened_intervals: 0,
            fluid_dem_step_min: f64::INFINITY,
            fluid_held: FxHashMap::default(),
            fluid_overpressure: 0.0,
            fluid_overpressure_max: 0.0,
        };
        if let Some(r) = &sim.restarted {
            let b = r.flow.as_ref().ok_or_else(|| setup(format!("checkpoint {} holds no flow state", r.checkpoint.display())))?;
            c.restore(b, growth, comm).map_err(|what| crate::io::IoError::file(&r.checkpoint, what))?;
        }
        Ok(c)
    }

    /// Whether the grains move (the scene has a DEM stage).
    pub fn moves(&self) -> bool {
        self.dem
    }

    fn owned_ids(sim: &Simulation) -> FxHashMap<u64, usize> {
        let g = &sim.grains;
        (0..g.owned).map(|i| (g.id[i], i)).collect()
    }

    /// Stage 1: f_w of every grain from the wet units around it, and the interval (collective).
    pub fn begin(&mut self, sim: &mut Simulation, growth: &mut GrowthStage, flow: &FlowStage, comm: &Comm) -> Result<(), SimError> {
        let t = Instant::now();
        let d = flow.dynamic();
        let (net, tp) = (&d.tp.net, &d.tp);
        // A unit next to a water reservoir is always wet (the reservoir keeps it full).
        let wet = |u: u64| {
            net.local(u).is_some_and(|i| match tp.role[i] {
                Role::Free => tp.state.phase[i] != UnitPhase::Drained,
                Role::Reservoir(_) => true,
                Role::Closed => false,
            })
        };
        let cells: Vec<(&CellRec, u64)> = flow.pores.cells_of_owned_units().collect();
        self.cell_unit = cells.iter().map(|(_, u)| net.local(*u).expect("an owned unit is in the network")).collect();
        let (surfaces, partials) = coupling::grain_surfaces(cells.iter().map(|(c, u)| (*c, wet(*u))));
        self.surfaces = surfaces;
        let owned = Self::owned_ids(sim);
        let totals = coupling::sum_at_owners(&partials, &|id| owned.contains_key(&id), comm).map_err(setup)?;
        let g = &sim.grains;
        let mut own: Vec<(u64, [f64; 3])> = Vec::with_capacity(g.owned);
        let mut area = [0.0, 0.0];
        for i in 0..g.owned {
            let t = totals.get(&g.id[i]).copied().unwrap_or([0.0; 2]);
            let fw = if t[1] > 0.0 { (t[0] / t[1]).min(1.0) } else { 0.0 };
            area[0] += t[0];
            area[1] += t[1];
            own.push((g.id[i], [fw, t[0], g.radius[i]]));
        }
        own.sort_unstable_by_key(|e| e.0);
        comm.sum_in_place(&mut area);
        // How far the grain farthest from R_max still has to grow, over its whole range.
        let ratio = sim.case.swelling.as_ref().map_or(1.0, |s| s.max_radius_ratio);
        let mut left = [(0..g.owned).map(|i| (ratio * g.dry_radius[i] - g.radius[i]) / ((ratio - 1.0) * g.dry_radius[i])).fold(0.0f64, f64::max)];
        comm.max_in_place(&mut left);
        self.growth_left = left[0];
        self.wetted_area_fraction = if area[1] > 0.0 { area[0] / area[1] } else { 0.0 };
        growth.per_grain = coupling::share_with_neighbours(&own, comm);
        // The fluid forces of the interval's start (they bound the interval).
        let mut fluid_s = 0.0;
        let pushed = if self.fluid_forces {
            let t = Instant::now();
            let p = self.fluid_forces_now(sim, flow, &cells, &owned, comm)?;
            fluid_s = t.elapsed().as_secs_f64();
            Some(p)
        } else {
            None
        };
        // The interval.
        let end_time = sim.case.run.end_time.unwrap_or(f64::INFINITY);
        // A power of two times the DEM step: the choice does not move with the round-off of the
        // flow's step control (which differs with the rank count), only at its thresholds.
        let dt = sim.params.dt;
        let target = d.dt.min(self.rate_bound).max(d.settings.min_time_step);
        // The flow's step comes out of its last step, which was cut to the interval's end by a
        // subtraction of clocks: twice the interval may fall short of it by round-off, and the
        // interval would never grow. Hence the slack.
        let k = ((target / dt).log2() + INTERVAL_SLACK).floor();
        let left = end_time - sim.time;
        if self.dem {
            let n = if k >= 0.0 { 2f64.powi(k.min(62.0) as i32) as u64 } else { 1 };
            let n_left = ((left / dt).round() as u64).max(1);
            self.substeps = n.min(self.max_substeps).min(n_left);
            self.dem_step = dt;
            // The menisci's stiffness, held over the interval, bounds it (§12.5): fewer DEM steps,
            // and below one, a DEM step halved (at most `forces.dem_step_halvings` times). The
            // halvings are decided from collective figures, the same on every rank.
            if let Some(p) = &pushed {
                let held = FLUID_INTERVAL_SAFETY * p.stable_interval;
                while self.substeps > 1 && (self.substeps as f64 * dt > held || self.substeps as f64 * dt * p.speed > FLUID_MOVE) {
                    self.substeps /= 2;
                }
                let mut halvings = 0;
                while self.substeps == 1 && self.dem_step > held && halvings < self.max_halvings {
                    self.dem_step *= 0.5;
                    halvings += 1;
                }
                if halvings > 0 {
                    self.fluid_shortened_intervals += 1;
                }
                self.fluid_dem_step_min = self.fluid_dem_step_min.min(self.dem_step);
            }
            self.interval = self.substeps as f64 * self.dem_step;
        } else {
            self.substeps = 0;
            self.interval = (dt * 2f64.powi(k.clamp(-60.0, 60.0) as i32)).min(left).max(d.settings.min_time_step);
        }
        sim.timers.add(StageId::Growth, t.elapsed().as_secs_f64() - fluid_s);
        if let Some(p) = pushed {
            let t = Instant::now();
            self.push_grains(sim, p, comm)?;
            self.fluid_force_s += fluid_s + t.elapsed().as_secs_f64();
        }
        Ok(())
    }

    /// The fluid forces of the units around every owned grain at the start of the interval, to be
    /// held in the DEM over it (`flow::forces`; collective).
    fn fluid_forces_now(&mut self, sim: &Simulation, flow: &FlowStage, cells: &[(&CellRec, u64)], owned: &FxHashMap<u64, usize>, comm: &Comm) -> Result<Pushed, SimError> {
        use crate::flow::forces;
        let tp = &flow.dynamic().tp;
        // Each owned unit's conductance to its neighbours in the current state [m^3/(Pa s)]: a
        // saturated unit squeezed by a grain answers with a pressure of its volume rate over it.
        // The state's, not the saturated throats': a small unit held to its cluster by one thin
        // throat, its others towards drained units, answers a squeeze with 1e7 Pa where the
        // saturated conductances promise 1e2 (measured on scene #4's bed).
        let law = self.fluid_law;
        let throat_k = flow.dynamic().conductances();
        let mut cond = vec![0.0; tp.net.units.len()];
        for (&k, e) in throat_k.iter().zip(&tp.net.ends) {
            for &i in e {
                cond[i] += k;
            }
        }
        // A unit with an interface as the law of its pressure sees it (§12.4).
        let pc_throats = forces::meniscus_bounds(tp.net.units.len(), &tp.net.throats, &tp.net.ends, |j| tp.state.phase[j] != UnitPhase::Saturated && tp.role[j] != Role::Closed, |i| {
            tp.law[i].as_ref().map_or(0.0, |l| l.pc(1.0))
        });
        let meniscus = |i: usize| {
            let (s, pcs) = (tp.state.saturation[i], tp.law[i].as_ref());
            forces::Meniscus {
                saturation: s,
                pc: tp.p_air - tp.state.pressure[i],
                ds_dp: pcs.map_or(0.0, |l| l.ds_dp(s)),
                pc_full: pcs.map_or(0.0, |l| l.pc(1.0)),
                pc_throats: pc_throats[i],
            }
        };
        // A saturated unit next to air holds its water's pressure by menisci in its throats: no
        // more suction than the capillary pressure at which air enters it (the flow invades it
        // there, §9.5), no more pressure than the air's (water pushed past p_air bulges into the
        // air next to it). The flow's water pressure in a squeezed unit cut off by air has no such
        // bound (its throats to the drained units carry nothing, §9.4), so the grains feel it
        // within these bounds (§12.5).
        let thr = flow.dynamic().air_entry_thresholds();
        let held = flow.dynamic().held_units(&throat_k, comm);
        let mut capped = (0u64, 0.0f64);
        let mut over = 0.0f64;
        // The interval the pressures will be held over: the last one's length, at least a DEM step.
        let span = self.interval.max(sim.params.dt);
        let mut load = |u: u64| {
            let i = tp.net.local(u).expect("an owned unit is in the network");
            let phase = tp.state.phase[i];
            let mut p = forces::unit_pressure(law, phase, tp.state.pressure[i], tp.p_air, &meniscus(i));
            // Water held in a saturated cluster that touches neither a reservoir nor an interface
            // (its throats closed, or towards drained units) is water the flow cannot move; its
            // pressure is the one it was left with, which the menisci bound at the unit's own
            // threshold pressure.
            // So is a unit whose throats, at that pressure, pass less than HELD_FRACTION of its
            // water over an interval: the flow's pressure there is its void's change over
            // conductances of 1e-20 m^3/(Pa s), 1e6 to 1e12 Pa (scene #4's test bed, §12.6).
            let weak = |l: &crate::pore::shape::PcS| cond[i] * l.p_thr * span < HELD_FRACTION * tp.net.units[i].volume;
            let bound = if thr[i].is_finite() {
                Some(thr[i])
            } else {
                tp.law[i].as_ref().filter(|l| held[i] || weak(l)).map(|l| l.p_thr)
            };
            if let (UnitPhase::Saturated, Role::Free, Some(b)) = (phase, tp.role[i], bound) {
                let bounded = p.clamp(tp.p_air - b, tp.p_air);
                if bounded != p {
                    capped = (capped.0 + 1, capped.1.max((bounded - p).abs()));
                    p = bounded;
                }
            }
            match tp.role[i] {
                Role::Closed => (tp.p_air, false),
                // A reservoir holds its pressure whatever the grains do.
                Role::Reservoir(_) => (p, false),
                Role::Free => {
                    over = over.max(p - tp.p_air);
                    (p, phase != UnitPhase::Drained)
                }
            }
        };
        let mut ff = forces::on_cells(
            cells.iter().map(|(c, u)| {
                let (p, estimate) = load(*u);
                (*c, *u, p, estimate)
            }),
            &flow.pores.points,
            flow.pores.assembly.ids,
        )
        .map_err(setup)?;
        // The drag through the flow (§12.5): q = L^{-1} S over the saturated units the flow moves.
        // A saturated unit in a held cluster (no reservoir, no interface: L is singular there)
        // takes its own throats alone, q = S / g (its water cannot leave through the flow at all;
        // the menisci bound its pressure instead).
        let sums = forces::unit_area_sums(&ff.area_vectors);
        let n = tp.net.n_owned();
        let s: Vec<f64> = (0..n).map(|i| sums.get(&tp.net.gid(i)).copied().unwrap_or(0.0)).collect();
        let q = flow.dynamic().drag_potentials(&throat_k, &held, &s, comm).map_err(|e| SimError::Setup(format!("fluid forces: the drag through the flow: {e}")))?;
        ff.add_estimates(&sums, |u| {
            let i = tp.net.local(u).expect("an owned unit is in the network");
            let phase = tp.state.phase[i];
            let compliance = forces::unit_compliance(law, phase, tp.net.units[i].volume, &meniscus(i));
            let drag = if phase != UnitPhase::Saturated {
                0.0
            } else if q[i] > 0.0 {
                q[i]
            } else if cond[i] > 0.0 {
                s[i] / cond[i]
            } else {
                0.0
            };
            (compliance, drag)
        });
        // A unit of several cells is counted once per cell here: the count is of cells.
        let mut c = [capped.0];
        comm.sum_u64_in_place(&mut c);
        let mut e = [capped.1, over];
        comm.max_in_place(&mut e);
        self.fluid_overpressure = e[1];
        self.fluid_overpressure_max = self.fluid_overpressure_max.max(e[1]);
        self.fluid_capped_max = (self.fluid_capped_max.0.max(c[0]), self.fluid_capped_max.1.max(e[0]));
        self.fluid_totals = Some(forces::FluidTotals::of(&ff, comm));
        let totals = coupling::sum_at_owners(&ff.grains, &|id| owned.contains_key(&id), comm).map_err(setup)?;
        let g = &sim.grains;
        // The force of the units at the start of the interval comes from the grains' motion over
        // the last one (the squeezed water's drag) and from where they are (the menisci's
        // stiffness). The drag is linearised about the grain's mean velocity v0 over the last
        // interval, the motion those pressures answered: F0 + c_f (v0 - v),
        // with -c_f v implicit in the DEM, stable however overdamped the grain (c_f dt / m >> 1,
        // §12.5). The stiffness k_f stays explicit over the interval: it needs the interval below
        // max(c_f, 2 sqrt(m k_f)) / k_f (the overdamped and the inertial limits).
        // [DEM step against the inertial limit, smallest stable interval, largest c_f / (2 m),
        // largest |v0| / R]
        let mut bounds = [0.0f64, -f64::INFINITY, 0.0, 0.0];
        let own: Vec<(u64, [f64; 4])> = (0..g.owned)
            .map(|i| {
                let f = totals.get(&g.id[i]).copied().unwrap_or([0.0; forces::PER_GRAIN]);
                let (k, c, m) = (f[6], f[7], g.mass[i]);
                bounds[0] = bounds[0].max(critical_ratio(k, m, sim.params.dt));
                if k > 0.0 {
                    bounds[1] = bounds[1].max(-stable_held_interval(k, c, m));
                }
                bounds[2] = bounds[2].max(c / (2.0 * m));
                // The motion the pressures answered: the mean over the last interval (the
                // velocity at its end carries the contacts' vibrations, which a large c_f would
                // hold over the whole next interval).
                let v = self.mean_velocity.get(&g.id[i]).copied().unwrap_or(g.vel[i]);
                bounds[3] = bounds[3].max(v.norm() / g.radius[i]);
                (g.id[i], [f[0] + f[3] + c * v.x, f[1] + f[4] + c * v.y, f[2] + f[5] + c * v.z, c])
            })
            .collect();
        comm.max_in_place(&mut bounds);
        // What each grain's held force is made of, for the error that names a grain (§12.6).
        self.fluid_held = (0..g.owned)
            .map(|i| {
                let f = totals.get(&g.id[i]).copied().unwrap_or([0.0; forces::PER_GRAIN]);
                let v = self.mean_velocity.get(&g.id[i]).copied().unwrap_or(g.vel[i]);
                (g.id[i], [f[0] + f[3], f[1] + f[4], f[2] + f[5], f[7], v.x, v.y, v.z])
            })
            .collect();
        Ok(Pushed { own, dem_step_ratio: bounds[0], stable_interval: -bounds[1], drag_rate: bounds[2], speed: bounds[3] })
    }

    /// The fluid forces of [`CoupledStage::fluid_forces_now`] set in the DEM for the interval, and
    /// their ratios against it (collective).
    fn push_grains(&mut self, sim: &mut Simulation, p: Pushed, comm: &Comm) -> Result<(), SimError> {
        let ratio = [p.dem_step_ratio * self.dem_step / sim.params.dt, self.interval / p.stable_interval, self.interval * p.drag_rate];
        for k in 0..3 {
            self.fluid_stiffness_max[k] = self.fluid_stiffness_max[k].max(ratio[k]);
        }
        if ratio[1] > 1.0 {
            return Err(setup(format!(
                "fluid forces: one DEM step of {:.3e} s (the case's {:.3e} s halved {} times, at most forces.dem_step_halvings = {}) \
                 is still {:.2} times the stable interval of the menisci's stiffness, held over it \
                 (at most 1; docs/method.md §12.5); the grains would be thrown about by the pressures they cause. \
                 More halvings (forces.dem_step_halvings) or a smaller DEM step (dem.time_step_safety) shorten the interval",
                self.interval,
                sim.params.dt,
                (sim.params.dt / self.dem_step).log2().round(),
                self.max_halvings,
                ratio[1]
            )));
        }
        let near = coupling::share_with_neighbours(&p.own, comm);
        sim.pipeline.set_external_forces(Some(
            near.into_iter().map(|(id, f)| (id, crate::dem::ExternalForce { force: nalgebra::Vector3::new(f[0], f[1], f[2]), drag: f[3] })).collect(),
        ));
        Ok(())
    }

    /// Stage 2: the DEM steps of the interval, each after the growth over it; a rigid scene grows
    /// the grains in place over the interval. The pass's first step number was counted by the loop.
    pub fn move_grains(&mut self, sim: &mut Simulation, growth: &mut GrowthStage, dem: &mut DemStage, comm: &Comm) -> Result<(), SimError> {
        if !self.dem {
            let t = Instant::now();
            if self.grows {
                growth.grow_over(sim, self.interval);
            }
            sim.time += self.interval;
            sim.timers.add(StageId::Growth, t.elapsed().as_secs_f64());
            return Ok(());
        }
        // With fluid forces, each grain's displacement over the interval is watched (§12.5).
        let start: Option<FxHashMap<u64, nalgebra::Vector3<f64>>> =
            self.fluid_forces.then(|| (0..sim.grains.owned).map(|i| (sim.grains.id[i], sim.grains.pos[i])).collect());
        // The interval's DEM step (halved for the menisci, §12.5) for its steps alone: the case's
        // step is what the checkpoints, the summary and the next interval's choice start from.
        let case_step = sim.params.dt;
        sim.params.dt = self.dem_step;
        let mut stepped = Ok(());
        for k in 0..self.substeps {
            if k > 0 {
                sim.step += 1;
            }
            let t = Instant::now();
            if self.grows {
                growth.run(sim);
            }
            sim.timers.add(StageId::Growth, t.elapsed().as_secs_f64());
            let t = Instant::now();
            stepped = dem.step(sim, k + 1 == self.substeps, comm);
            sim.timers.add(StageId::Dem, t.elapsed().as_secs_f64());
            if stepped.is_err() {
                break;
            }
        }
        sim.params.dt = case_step;
        stepped?;
        if let Some(start) = start {
            let g = &sim.grains;
            // A grain that moved into this rank's slab over the interval started on a neighbour's.
            let mut mine: Vec<(u64, [f64; 3])> = start.iter().map(|(&id, x)| (id, [x.x, x.y, x.z])).collect();
            mine.sort_unstable_by_key(|e| e.0);
            let start: FxHashMap<u64, nalgebra::Vector3<f64>> =
                coupling::share_with_neighbours(&mine, comm).into_iter().map(|(id, x)| (id, nalgebra::Vector3::from(x))).collect();
            self.mean_velocity = (0..g.owned).filter_map(|i| start.get(&g.id[i]).map(|x0| (g.id[i], (g.pos[i] - x0) / self.interval))).collect();
            let mut worst = [0.0f64, 0.0];
            for i in 0..g.owned {
                if let Some(x0) = start.get(&g.id[i]) {
                    let r = (g.pos[i] - x0).norm() / g.radius[i];
                    if r > worst[0] {
                        worst = [r, g.id[i] as f64];
                    }
                }
            }
            // A grain pushed through a wall, by less than a radius in the interval, leaves the
            // pore geometry's box: the same cause, said as such (not as the cells' cross-check).
            let walls = &sim.walls;
            // The first such grain by id, with the wall it crossed (id * 8 + wall, reduced by min).
            let mut out = u64::MAX;
            for i in 0..g.owned {
                let x = [g.pos[i].x, g.pos[i].y, g.pos[i].z];
                let beyond = (0..6).find(|&k| walls.is_active(k) && if k % 2 == 0 { x[k / 2] < walls.position.0[k] } else { x[k / 2] > walls.position.0[k] });
                if let Some(k) = beyond {
                    out = out.min(g.id[i] * 8 + k as u64);
                }
            }
            let out = comm.min_u64(out);
            if out != u64::MAX {
                let (id, wall) = (out / 8, (out % 8) as usize);
                // How deep its centre is beyond the wall and how far it moved in the interval, in
                // its radii, and what it was held with towards the wall: F0 and c_f v0 [N], c_f
                // [N s/m] (from its owner at the end and at the start; NaN if they differ).
                let a = wall / 2;
                let outwards = if wall % 2 == 0 { -1.0 } else { 1.0 };
                let mut seen = [f64::NEG_INFINITY; 5];
                if let Some(i) = (0..g.owned).find(|&i| g.id[i] == id) {
                    let depth = (g.pos[i][a] - walls.position.0[wall]).abs();
                    let h = self.fluid_held.get(&id).copied().unwrap_or([f64::NAN; 7]);
                    seen = [
                        depth / g.radius[i],
                        start.get(&id).map_or(f64::NAN, |x0| (g.pos[i] - x0).norm() / g.radius[i]),
                        outwards * h[a],
                        outwards * h[3] * h[4 + a],
                        h[3],
                    ];
                }
                comm.max_in_place(&mut seen);
                return Err(setup(format!(
                    "fluid forces: the pore pressures pushed grain {id} through wall {} in one coupling interval \
                     (its centre {:.2} radii beyond it, after moving {:.2} radii in the interval; held towards the wall with \
                     the pressures' {:.3e} N and c_f v0 = {:.3e} N, c_f = {:.3e} N s/m); \
                     the pressures lag the grains by one interval (docs/method.md §12.6: such beds need the pressure solved with the grains' motion, \
                     not built; stiffer beads or a shorter DEM step go further)",
                    crate::case::WallSet::key(wall),
                    seen[0],
                    seen[1],
                    seen[2],
                    seen[3],
                    seen[4]
                )));
            }
            let mut all = [worst[0]];
            comm.max_in_place(&mut all);
            self.fluid_displacement_max = self.fluid_displacement_max.max(all[0]);
            if all[0] > THROWN {
                let mut id = [if worst[0] == all[0] { worst[1] } else { -1.0 }];
                comm.max_in_place(&mut id);
                let id = id[0] as u64;
                // What it was held with at the interval's start: |F0| [N], c_f [N s/m], |v0| [m/s]
                // (from its owner at the end and at the start; NaN if they differ).
                let mut seen = [f64::NEG_INFINITY; 3];
                if (0..g.owned).any(|i| g.id[i] == id) {
                    let h = self.fluid_held.get(&id).copied().unwrap_or([f64::NAN; 7]);
                    seen = [(h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt(), h[3], (h[4] * h[4] + h[5] * h[5] + h[6] * h[6]).sqrt()];
                }
                comm.max_in_place(&mut seen);
                return Err(setup(format!(
                    "fluid forces: grain {id} moved {:.2} radii in one coupling interval of {:.3e} s (at most {THROWN}), held with the pressures' \
                     {:.3e} N and c_f = {:.3e} N s/m, at {:.3e} m/s over the interval before; beyond the pore geometry and the pressures of the \
                     interval's start. The pressures lag the grains by one interval (docs/method.md §12.6: such beds need the pressure solved \
                     with the grains' motion, not built; stiffer beads or a shorter DEM step go further)",
                    all[0],
                    self.interval,
                    seen[0],
                    seen[1],
                    seen[2]
                )));
            }
        }
        Ok(())
    }

    /// The water every cell of an owned unit gives its grains over the interval [m^3]: each
    /// grain's volume increase split over its wet cells by surface (collective).
    fn sinks(&mut self, sim: &Simulation, growth: &GrowthStage, comm: &Comm) -> Result<(), SimError> {
        let g = &sim.grains;
        let mut rho = Vec::with_capacity(g.owned);
        let mut took = ExactSum::new();
        for i in 0..g.owned {
            let id = g.id[i];
            let pg = growth.per_grain.get(&id).ok_or_else(|| {
                setup(coupling::CouplingError::Grain { grain: id, what: "has no wetted fraction (it moved farther than a slab in one interval)".into() })
            })?;
            let dw = sphere_volume(g.radius[i]) - sphere_volume(pg[2]);
            took.add(dw);
            let r = if pg[1] > 0.0 {
                dw / pg[1]
            } else if dw == 0.0 {
                0.0
            } else {
                return Err(setup(coupling::CouplingError::Grain { grain: id, what: format!("grew by {dw:e} m^3 with no wetted surface") }));
            };
            rho.push((id, [r]));
        }
        self.absorbed_by_grains.merge(&took);
        let rho = coupling::share_with_neighbours(&rho, comm);
        let mut sink = vec![0.0; self.cell_unit.len()];
        for s in self.surfaces.iter().filter(|s| s.wet) {
            let r = rho.get(&s.grain).ok_or_else(|| {
                setup(coupling::CouplingError::Grain { grain: s.grain, what: "is in a cell here but no rank near sent its absorbed water".into() })
            })?;
            sink[s.cell as usize] += r[0] * s.area;
        }
        self.cell_sink = sink;
        Ok(())
    }

    /// Stage 3: the sinks, and the geometry of the moved and grown grains (or a rebuild with its
    /// remap); the flow's sources and the new network wait for stage 4 (collective).
    pub fn geometry(&mut self, sim: &mut Simulation, growth: &GrowthStage, flow: &mut FlowStage, comm: &Comm) -> Result<(), SimError> {
        let t_geo = Instant::now();
        self.sinks(sim, growth, comm)?;
        let dt_c = self.interval;
        let pts = grain_points(sim);
        let stale = flow.pores.update_geometry(&pts, &sim.walls.position, comm)?;
        // Start volumes, water and sinks on the units the flow steps on.
        let src = match stale {
            None => {
                sim.timers.add(StageId::Geometry, t_geo.elapsed().as_secs_f64());
                let d = flow.dynamic();
                let new_net = FlowNetwork::new(&flow.pores.assembly, comm);
                let v_new: FxHashMap<u64, f64> = new_net.units.iter().map(|u| (u.gid, u.volume)).collect();
                let net = &d.tp.net;
                let mut deformation = vec![0.0; net.units.len()];
                for (i, u) in net.units.iter().enumerate() {
                    deformation[i] = (v_new.get(&u.gid).copied().unwrap_or(u.volume) - u.volume) / dt_c;
                }
                let mut absorption = vec![0.0; net.n_owned()];
                for (k, &s) in self.cell_sink.iter().enumerate() {
                    absorption[self.cell_unit[k]] += s / dt_c;
                }
                (Sources { deformation, absorption }, new_net)
            }
            Some(why) => {
                self.rebuilds_by[reason_index(&why)] += 1;
                let t = Instant::now();
                let r = self.rebuild(sim, flow, &pts, dt_c, comm)?;
                sim.timers.add(StageId::Retriangulation, t.elapsed().as_secs_f64());
                r
            }
        };
        self.pending = Some(src);
        Ok(())
    }

    /// Stage 4: the flow over the interval with the sources of stage 3, then the units take their
    /// new geometry; the balances are checked (collective). Returns the end of the run, if reached.
    pub fn flow(&mut self, sim: &mut Simulation, flow: &mut FlowStage, comm: &Comm) -> Result<Option<EndReason>, SimError> {
        let (src, new_net) = self.pending.take().expect("stage 3 ran before stage 4");
        let t_flow = Instant::now();
        let until = sim.time;
        self.flow_steps = flow.integrate_to(sim, &src, until, comm)?;
        // The units take their new geometry, with their water.
        self.take_geometry(flow, new_net, comm)?;
        flow.dynamic_mut().verify_balance(comm).map_err(|e| SimError::Conservation { step: sim.step, what: e.to_string() })?;
        flow.check_cells(sim.step, comm)?;
        // The pores gave up what the grains took, to round-off.
        let [_, _, absorbed] = flow.dynamic().book.other_totals(comm);
        let mut all = [self.absorbed_by_grains.clone()];
        comm.sum_exact(&mut all);
        let initial = flow.dynamic().book.initial;
        self.grain_balance_max = self.grain_balance_max.max((all[0].value() - absorbed).abs() / initial.abs().max(f64::MIN_POSITIVE));
        self.overlap_excess_max = self.overlap_excess_max.max(overlap_excess_relative(flow));
        self.rate_bound = self.rate_bound_of(flow, &src, comm);
        self.intervals += 1;
        sim.timers.add(StageId::Flow, t_flow.elapsed().as_secs_f64());
        self.end(sim, flow, comm)
    }

    /// Whether the run has reached its end: the pore water used up, no wet grain surface left,
    /// nothing changing (no swelling, the flow steady), the end time.
    fn end(&mut self, sim: &Simulation, flow: &FlowStage, comm: &Comm) -> Result<Option<EndReason>, SimError> {
        let d = flow.dynamic();
        let w = d.tp.water_in_pores(comm);
        let end_time = sim.case.run.end_time.unwrap_or(f64::INFINITY);
        let why = if w <= USED_UP * d.book.initial {
            Some("the pore water is used up")
        } else if self.grows && self.wetted_area_fraction == 0.0 {
            Some("no grain touches pore water any more")
        } else if self.grows && self.growth_left < AT_MAX {
            Some("every grain has reached R_max")
        } else if !self.grows && flow.last.invaded == 0 && flow.last.max_ds < 1e-9 && self.intervals > 1 {
            Some("nothing changes any more (no swelling, the flow at rest)")
        } else if sim.time >= end_time * (1.0 - 1e-12) {
            Some("the end time")
        } else if d.steps >= flow.settings_max_steps() {
            self.end_reason = Some("the flow's step cap (flow.dynamic.max_steps)".into());
            return Ok(Some(EndReason::StepCap));
        } else {
            None
        };
        Ok(why.map(|w| {
            self.end_reason = Some(w.to_string());
            EndReason::Finished
        }))
    }

    /// The shortest time over which the last interval's sources alone would change a unit's
    /// saturation by the flow's bound \[s\] (collective).
    fn rate_bound_of(&self, flow: &FlowStage, src: &Sources, comm: &Comm) -> f64 {
        let d = flow.dynamic();
        let (net, st) = (&d.tp.net, &d.tp.state);
        let ds_max = d.settings.max_saturation_change;
        let mut best = f64::INFINITY;
        for i in 0..net.n_owned() {
            if d.tp.role[i] != Role::Free || st.phase[i] != UnitPhase::Interface {
                continue;
            }
            let v = net.units[i].volume;
            let a = src.absorption.get(i).copied().unwrap_or(0.0);
            let dv = src.deformation.get(i).copied().unwrap_or(0.0);
            // As the flow's own accuracy bound counts it: a unit smaller than the mean may swing
            // further (its water is a small part of what moves).
            let rate = (a + st.saturation[i] * dv).abs() / v.max(d.mean_volume()).max(f64::MIN_POSITIVE);
            if rate > 0.0 {
                best = best.min(ds_max / rate);
            }
        }
        let mut b = [best];
        comm.min_in_place(&mut b);
        b[0]
    }

    /// The flow's units take the geometry of `new_net` (the same units) with their water: a
    /// saturated unit stays full (the difference of round-off is truncated), an interface unit's
    /// pressure goes back on its new curve (collective).
    fn take_geometry(&self, flow: &mut FlowStage, new_net: FlowNetwork, comm: &Comm) -> Result<(), SimError> {
        let d = flow.dynamic_mut();
        let old = &d.tp;
        let idx: FxHashMap<u64, usize> = old.net.units.iter().enumerate().map(|(i, u)| (u.gid, i)).collect();
        let n = new_net.units.len();
        let mut st = UnitState { pressure: vec![0.0; n], saturation: vec![0.0; n], water: vec![0.0; n], phase: vec![UnitPhase::Saturated; n] };
        for (j, u) in new_net.units.iter().enumerate() {
            let i = idx[&u.gid];
            st.pressure[j] = old.state.pressure[i];
            st.water[j] = old.state.water[i];
            st.phase[j] = old.state.phase[i];
        }
        d.set_network(new_net, st, false, comm)?;
        settle_phases(d, comm);
        Ok(())
    }

    /// A new triangulation at the grains' current positions and radii, the start-of-interval
    /// water, volumes and sinks remapped onto its units, the flow put on them (collective).
    fn rebuild(&mut self, sim: &Simulation, flow: &mut FlowStage, pts: &[GrainPoint], dt_c: f64, comm: &Comm) -> Result<(Sources, FlowNetwork), SimError> {
        let r = remap_onto_new(sim, flow, pts, &self.cell_unit, &self.cell_sink, comm)?;
        let nl = r.true_net.units.len();
        let n_own = r.true_net.n_owned();
        let mut start_net = r.true_net.clone();
        for (u, &v) in start_net.units.iter_mut().zip(&r.v0) {
            u.volume = v;
        }
        let d = flow.dynamic_mut();
        if comm.is_root() {
            d.book.truncate(Truncation::Geometry, r.diff);
        }
        d.set_network(start_net, r.state, true, comm)?;
        d.tp.state.refresh_halo(&d.tp.net, comm);
        settle_phases(d, comm);
        // Sources on the new units.
        let deformation: Vec<f64> = (0..nl).map(|i| (r.true_net.units[i].volume - r.v0[i]) / dt_c).collect();
        let absorption: Vec<f64> = (0..n_own).map(|i| r.unit_sink[i] / dt_c).collect();
        flow.pores = r.pores;
        self.count_rebuild(&r.report);
        // The cells of the new owned units carry this interval's sinks (for the next rebuild, if
        // any, and the checks).
        self.cell_unit = r.cell_unit;
        self.cell_sink = r.cell_sink;
        Ok((Sources { deformation, absorption }, r.true_net))
    }

    fn count_rebuild(&mut self, rep: &RemapReport) {
        self.retriangulations += 1;
        self.remap.matched_cells += rep.matched_cells;
        self.remap.old_unmatched += rep.old_unmatched;
        self.remap.new_unmatched += rep.new_unmatched;
        self.remap.pooled_water += rep.pooled_water;
        self.remap.pooled_from_wall_cells += rep.pooled_from_wall_cells;
        self.remap.regions += rep.regions;
        self.remap.largest_region_cells = self.remap.largest_region_cells.max(rep.largest_region_cells);
        self.remap.new_only_region_cells += rep.new_only_region_cells;
        self.remap.region_void_change_max = self.remap.region_void_change_max.max(rep.region_void_change_max);
    }

    /// The current state moved onto a new triangulation of the grains where they are: a rebuild
    /// over no time, with no sinks. A restart builds that triangulation from the checkpoint's
    /// grains, so a checkpoint holds the state on it (collective).
    fn remap_at_rest(sim: &Simulation, flow: &FlowStage, comm: &Comm) -> Result<Remapped, SimError> {
        let net = &flow.dynamic().tp.net;
        let cell_unit: Vec<usize> = flow.pores.cells_of_owned_units().map(|(_, u)| net.local(u).expect("an owned unit is in the network")).collect();
        let sinks = vec![0.0; cell_unit.len()];
        remap_onto_new(sim, flow, &grain_points(sim), &cell_unit, &sinks, comm)
    }

    /// The flow's state moved onto a new triangulation of the grains where they are: the run
    /// continues on it as a restart from a checkpoint here does (collective).
    fn rebuild_at_rest(&mut self, sim: &Simulation, flow: &mut FlowStage, comm: &Comm) -> Result<(), SimError> {
        let r = Self::remap_at_rest(sim, flow, comm)?;
        let d = flow.dynamic_mut();
        if comm.is_root() {
            d.book.truncate(Truncation::Geometry, r.diff);
        }
        d.set_network(r.true_net, r.state, true, comm)?;
        d.tp.state.refresh_halo(&d.tp.net, comm);
        settle_phases(d, comm);
        flow.pores = r.pores;
        self.count_rebuild(&r.report);
        self.rebuilds_by[CHECKPOINT_REASON] += 1;
        Ok(())
    }

    /// The flow block of a checkpoint of the coupled run: the flow's state on the triangulation a
    /// restart builds (see [`Self::remap_at_rest`]), and this stage's counters. With `live` (a
    /// checkpoint of the case's schedule, or a stop) the run itself moves onto that triangulation,
    /// so a restart continues it bit for bit; otherwise (a checkpoint by wall-clock time) the run
    /// keeps its own, so its result does not depend on the machine's speed, and a restart from
    /// that checkpoint continues from the same water moved onto the new units (collective).
    pub fn checkpoint_block(
        &mut self,
        sim: &Simulation,
        growth: &GrowthStage,
        flow: &mut FlowStage,
        live: bool,
        comm: &Comm,
    ) -> Result<crate::io::checkpoint::FlowBlock, SimError> {
        let mut b = if live {
            self.rebuild_at_rest(sim, flow, comm)?;
            // A restart has no mean velocities of the last interval: the run continues without
            // them too (its next interval linearises the drag about the grains' velocities).
            self.mean_velocity.clear();
            flow.checkpoint_block(comm)
        } else {
            let r = Self::remap_at_rest(sim, flow, comm)?;
            let f = sim.case.flow.as_ref().expect("a coupled scene has [flow]");
            let gamma = sim.case.pores.as_ref().expect("and [pores]").surface_tension;
            let mut d = crate::flow::DynamicFlow::new(r.true_net.clone(), f, gamma, comm)?;
            d.copy_counters(flow.dynamic());
            if comm.is_root() {
                d.book.truncate(Truncation::Geometry, r.diff);
            }
            d.set_network(r.true_net, r.state, true, comm)?;
            d.tp.state.refresh_halo(&d.tp.net, comm);
            settle_phases(&mut d, comm);
            let mut b = flow.block_of(&r.pores.assembly, &d.tp, Some(&d), comm);
            // The copy's rebuild is counted in the checkpoint only.
            let mut me = self.counters();
            me.count_rebuild(&r.report);
            me.rebuilds_by[CHECKPOINT_REASON] += 1;
            me.put(&mut b, growth, comm);
            return Ok(b);
        };
        self.put(&mut b, growth, comm);
        Ok(b)
    }

    /// The stage's counters alone (for a checkpoint's copy).
    fn counters(&self) -> Self {
        Self {
            surfaces: Vec::new(),
            cell_unit: Vec::new(),
            cell_sink: Vec::new(),
            pending: None,
            mean_velocity: FxHashMap::default(),
            fluid_held: FxHashMap::default(),
            absorbed_by_grains: self.absorbed_by_grains.clone(),
            end_reason: self.end_reason.clone(),
            ..*self
        }
    }

    /// This stage's counters into a checkpoint's flow block (collective: the grains' absorbed
    /// water is reduced over ranks).
    fn put(&self, b: &mut crate::io::checkpoint::FlowBlock, growth: &GrowthStage, comm: &Comm) {
        let mut all = [self.absorbed_by_grains.clone()];
        comm.sum_exact(&mut all);
        b.sums.push(("coupled_absorbed_by_grains".into(), all[0].to_limbs().to_vec()));
        let r = &self.remap;
        b.scalars.extend([
            ("coupled_rate_bound".into(), self.rate_bound),
            // The last interval's length: the fluid forces' held-unit rule takes it (§12.5).
            ("coupled_interval".into(), self.interval),
            ("coupled_intervals".into(), self.intervals as f64),
            ("coupled_retriangulations".into(), self.retriangulations as f64),
            ("coupled_remap_matched_cells".into(), r.matched_cells as f64),
            ("coupled_remap_old_unmatched".into(), r.old_unmatched as f64),
            ("coupled_remap_new_unmatched".into(), r.new_unmatched as f64),
            ("coupled_remap_pooled_water".into(), r.pooled_water),
            ("coupled_remap_pooled_from_wall_cells".into(), r.pooled_from_wall_cells),
            ("coupled_remap_regions".into(), r.regions as f64),
            ("coupled_remap_largest_region_cells".into(), r.largest_region_cells as f64),
            ("coupled_remap_new_only_region_cells".into(), r.new_only_region_cells as f64),
            ("coupled_remap_region_void_change_max".into(), r.region_void_change_max),
            ("coupled_grain_balance_max".into(), self.grain_balance_max),
            ("coupled_overlap_excess_max".into(), self.overlap_excess_max),
            ("coupled_bed_height_initial".into(), growth.bed_height_initial),
        ]);
        b.scalars.extend(REBUILD_REASONS.iter().zip(self.rebuilds_by).map(|(n, c)| (format!("coupled_rebuilds_{n}"), c as f64)));
    }

    /// The counters of a checkpoint's flow block `b` (a restart; see [`Self::put`]).
    fn restore(&mut self, b: &crate::io::checkpoint::FlowBlock, growth: &mut GrowthStage, comm: &Comm) -> Result<(), String> {
        let sc = |n: &str| b.scalar(n).ok_or_else(|| format!("checkpoint flow block without `{n}` (written by a run that was not coupled?)"));
        if comm.is_root() {
            self.absorbed_by_grains = b.sum("coupled_absorbed_by_grains").ok_or("checkpoint flow block without `coupled_absorbed_by_grains`")?;
        }
        self.rate_bound = sc("coupled_rate_bound")?;
        // Checkpoints before the fluid forces' held-unit rule lack it: 0 (one DEM step).
        self.interval = b.scalar("coupled_interval").unwrap_or(0.0);
        self.intervals = sc("coupled_intervals")? as u64;
        self.retriangulations = sc("coupled_retriangulations")? as u64;
        self.remap = RemapReport {
            matched_cells: sc("coupled_remap_matched_cells")? as u64,
            old_unmatched: sc("coupled_remap_old_unmatched")? as u64,
            new_unmatched: sc("coupled_remap_new_unmatched")? as u64,
            pooled_water: sc("coupled_remap_pooled_water")?,
            pooled_from_wall_cells: sc("coupled_remap_pooled_from_wall_cells")?,
            // Checkpoints before the regions (commit 1548e45) lack their figures: zero.
            regions: b.scalar("coupled_remap_regions").unwrap_or(0.0) as u64,
            largest_region_cells: b.scalar("coupled_remap_largest_region_cells").unwrap_or(0.0) as u64,
            new_only_region_cells: b.scalar("coupled_remap_new_only_region_cells").unwrap_or(0.0) as u64,
            region_void_change_max: b.scalar("coupled_remap_region_void_change_max").unwrap_or(0.0),
        };
        self.grain_balance_max = sc("coupled_grain_balance_max")?;
        self.overlap_excess_max = sc("coupled_overlap_excess_max")?;
        growth.bed_height_initial = sc("coupled_bed_height_initial")?;
        for (c, n) in self.rebuilds_by.iter_mut().zip(REBUILD_REASONS) {
            *c = sc(&format!("coupled_rebuilds_{n}"))? as u64;
        }
        Ok(())
    }

    /// One row of the coupled time series (collective).
    pub fn write_row(&self, sim: &Simulation, growth: &GrowthStage, flow: &FlowStage, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        let f = flow.figures(comm);
        let sw = growth.figures(sim, comm);
        let d = flow.dynamic();
        let [removed, added, absorbed] = d.book.other_totals(comm);
        let porosity = flow.pores.assembly.checks.porosity_from_cells();
        let row = [
            ("time", Cell::F64(sim.time)),
            ("step", Cell::U64(sim.step)),
            ("interval", Cell::F64(self.interval)),
            ("dem_substeps", Cell::U64(self.substeps)),
            ("flow_steps", Cell::U64(self.flow_steps as u64)),
            ("absorption_ratio", Cell::F64(sw.absorption_ratio)),
            ("mean_radius_ratio", Cell::F64(sw.mean_radius_ratio)),
            ("normalised_swelling_rate", Cell::F64(sw.normalised_rate)),
            ("saturation", Cell::F64(f.saturation)),
            ("capillary_pressure_interface_avg", Cell::F64(d.tp.p_air - f.water_pressure_interface_avg)),
            ("capillary_pressure_volume_avg", Cell::F64(d.tp.p_air - f.water_pressure_volume_avg)),
            ("interfacial_area", Cell::F64(f.interfacial_area)),
            ("wetted_fraction", Cell::F64(self.wetted_area_fraction)),
            ("bed_height", Cell::F64(bed_height(sim, comm))),
            ("porosity", Cell::F64(porosity)),
            ("void_volume", Cell::F64(f.void_volume)),
            ("water_volume", Cell::F64(f.water_volume)),
            ("absorbed", Cell::F64(absorbed)),
            ("truncated_removed", Cell::F64(removed)),
            ("truncated_added", Cell::F64(added)),
            ("water_balance_error", Cell::F64(d.book.max_error)),
            ("grain_water_balance_error", Cell::F64(self.grain_balance_max)),
            ("retriangulations", Cell::U64(self.retriangulations)),
            ("overlap_excess_relative", Cell::F64(overlap_excess_relative(flow))),
            ("fluid_overpressure", Cell::F64(self.fluid_overpressure)),
        ];
        io.file.append_row(SERIES, &row, comm)?;
        Ok(())
    }

    /// The coupled figures of `summary.json` (collective).
    pub fn summary(&self, flow: &FlowStage, s: &mut Summary, comm: &Comm) {
        let mut all = [self.absorbed_by_grains.clone()];
        comm.sum_exact(&mut all);
        s.set("retriangulations", self.retriangulations);
        s.set("coupled_intervals", self.intervals);
        s.set("grain_water_balance_error", self.grain_balance_max);
        s.set("overlap_excess_max_relative", self.overlap_excess_max);
        s.set("absorbed_by_grains_m3", all[0].value());
        s.set("remap", self.remap);
        let by: serde_json::Map<String, serde_json::Value> = REBUILD_REASONS.iter().zip(self.rebuilds_by).map(|(n, c)| (n.to_string(), c.into())).collect();
        s.set("retriangulation_reasons", by);
        s.set("desaturated_held_units", flow.dynamic().desaturated_held);
        s.set("final_wetted_area_fraction", self.wetted_area_fraction);
        s.set("porosity_final", flow.pores.assembly.checks.porosity_from_cells());
        if let Some(r) = &self.end_reason {
            s.set("end_cause", r.as_str());
        }
        if let Some(t) = &self.fluid_totals {
            fluid_force_summary(s, t, self.fluid_force_s, comm);
        }
        self.fluid_ratio_summary(s);
    }

    /// The fluid forces' run maxima of `summary.json` (§12.5). Each is already the same on every
    /// rank (reduced when it was taken), so a run stopped by an error reports them from rank 0
    /// alone.
    pub fn fluid_ratio_summary(&self, s: &mut Summary) {
        s.set("fluid_forces", self.fluid_forces);
        if self.fluid_totals.is_some() {
            s.set("fluid_stiffness_dem_step_ratio_max", self.fluid_stiffness_max[0]);
            s.set("fluid_stiffness_interval_ratio_max", self.fluid_stiffness_max[1]);
            s.set("fluid_drag_interval_ratio_max", self.fluid_stiffness_max[2]);
            s.set("fluid_displacement_ratio_max", self.fluid_displacement_max);
            s.set("fluid_pressure_held_cells_max", self.fluid_capped_max.0 as f64);
            s.set("fluid_pressure_held_excess_max_pa", self.fluid_capped_max.1);
            s.set("fluid_dem_step_shortened_intervals", self.fluid_shortened_intervals);
            s.set("fluid_dem_step_min_s", self.fluid_dem_step_min.min(self.dem_step));
            s.set("fluid_overpressure_max_pa", self.fluid_overpressure_max);
        }
    }
}

/// A step `dt` \[s\] against the critical step 2 sqrt(m / k) of a grain of mass `m` \[kg\] on a
/// stiffness `k` \[N/m\] alone [-] (0 without one).
fn critical_ratio(k: f64, m: f64, dt: f64) -> f64 {
    if k > 0.0 && m > 0.0 {
        dt / (2.0 * (m / k).sqrt())
    } else {
        0.0
    }
}

/// The longest interval \[s\] over which a stiffness `k` \[N/m\] can be held on a grain of mass
/// `m` \[kg\] with the implicit drag `c` \[N s/m\]: max(c, 2 sqrt(m k)) / k; overdamped, an
/// explicit step of the relaxation time c / k, inertial, half the critical step 2 sqrt(m / k)
/// (§12.5).
fn stable_held_interval(k: f64, c: f64, m: f64) -> f64 {
    c.max(2.0 * (m * k).sqrt()) / k
}

/// The fluid forces of the interval's start, per owned grain (the held force F0 + c_f v0 \[N\]
/// and c_f \[N s/m\]), with the bounds they set on the interval (collective maxima and minima).
struct Pushed {
    own: Vec<(u64, [f64; 4])>,
    /// The DEM step against the inertial critical step of k_f [-].
    dem_step_ratio: f64,
    /// The smallest [`stable_held_interval`] \[s\] (infinite without menisci).
    stable_interval: f64,
    /// The largest c_f / (2 m) \[1/s\].
    drag_rate: f64,
    /// The largest |v0| / R of a grain \[1/s\].
    speed: f64,
}

/// The fluid-force figures of `summary.json` (issue 14), with this rank's wall time spent on them
/// `time_s` \[s\] (collective: the largest over ranks is reported).
pub(crate) fn fluid_force_summary(s: &mut Summary, t: &crate::flow::forces::FluidTotals, time_s: f64, comm: &Comm) {
    let mut ts = [time_s];
    comm.max_in_place(&mut ts);
    s.set("fluid_forces_time_s", ts[0]);
    s.set("fluid_force_on_grains_n", t.grains());
    s.set("fluid_pressure_force_on_grains_n", t.grains_pressure);
    s.set("fluid_drag_on_grains_n", t.grains_drag);
    s.set("fluid_force_on_walls_n", t.walls);
    s.set("fluid_force_closure_n", t.closure());
}

/// The grains this rank owns, as the pore assembly takes them.
pub(super) fn grain_points(sim: &Simulation) -> Vec<GrainPoint> {
    let g = &sim.grains;
    (0..g.owned).map(|i| GrainPoint { id: g.id[i], pos: [g.pos[i].x, g.pos[i].y, g.pos[i].z], radius: g.radius[i] }).collect()
}

/// A new triangulation with the state of the old one moved onto it.
struct Remapped {
    pores: PoreState,
    /// The flow network of the new units, with their true volumes.
    true_net: FlowNetwork,
    /// The start volume of each local new unit (owned, then halo): the old void moved onto it, or a
    /// saturated unit's water (see [`remap_onto_new`]) [m^3].
    v0: Vec<f64>,
    /// The state on the new units, on the volumes `v0` (owned units; the halo is refreshed by the
    /// caller).
    state: UnitState,
    /// Water before minus water after, over all ranks (the remap's round-off) [m^3].
    diff: f64,
    /// Per owned new unit, the sink moved onto it [m^3].
    unit_sink: Vec<f64>,
    /// Per cell of the owned new units, its unit (local index) and its sink [m^3].
    cell_unit: Vec<usize>,
    cell_sink: Vec<f64>,
    report: RemapReport,
}

/// The water, volumes and sinks of the flow's units (over their cells: `cell_unit` and
/// `cell_sink` per cell of the owned units, in order) moved onto a new triangulation of `pts`
/// (collective).
fn remap_onto_new(sim: &Simulation, flow: &FlowStage, pts: &[GrainPoint], cell_unit: &[usize], cell_sink: &[f64], comm: &Comm) -> Result<Remapped, SimError> {
    let d = flow.dynamic();
    let (net, st) = (&d.tp.net, &d.tp.state);
    // The old cells' loads. The start volume is each cell's void, signed: a sliver cell keeps its
    // V_void <= 0 in its unit's volume (§4.3), and a kept cell must carry the same void it had, or
    // the flow sees a squeeze of |V_void| at every rebuild that no grain made. The water is the
    // unit's split over its cells by max(V_void, 0): no cell carries water it cannot hold, and
    // none carries negative water (a new unit of slivers only is closed, and truncating a negative
    // water there would create water at every rebuild: ten times the initial water over run #4).
    let cells: Vec<(&CellRec, u64)> = flow.pores.cells_of_owned_units().collect();
    let mut unit_void = vec![0.0; net.n_owned()];
    for (k, (c, _)) in cells.iter().enumerate() {
        unit_void[cell_unit[k]] += c.void_volume.max(0.0);
    }
    let mut w_before = [ExactSum::new()];
    for &w in &st.water[..net.n_owned()] {
        w_before[0].add(w);
    }
    let old: Vec<OldCell> = cells
        .iter()
        .enumerate()
        .map(|(k, (c, _))| {
            let i = cell_unit[k];
            let void = c.void_volume.max(0.0);
            let share = if unit_void[i] > 0.0 { void / unit_void[i] } else { 0.0 };
            let mut l = [0.0; LOAD_LEN];
            l[load::WATER] = st.water[i] * share;
            l[load::VOLUME] = c.void_volume;
            l[load::SINK] = cell_sink[k];
            l[load::PRESSURE_VOLUME] = st.pressure[i] * void;
            l[load::INTERFACE] = (st.phase[i] == UnitPhase::Interface) as u8 as f64;
            l[load::DRAINED] = (st.phase[i] == UnitPhase::Drained) as u8 as f64;
            l[load::ALL] = 1.0;
            l[load::CAPACITY] = void;
            OldCell { key: c.key, radius: c.radius, omega: c.omega, load: l }
        })
        .collect();
    let ps = sim.case.pores.clone().expect("a coupled scene has [pores]");
    let slabs = sim.pipeline.slabs.clone().unwrap_or_else(|| crate::par::slab::Slabs::single(sim.case.dem.slab_axis.index()));
    let pores = super::with_halo_hint(&ps, |ps| PoreState::build(pts, &sim.walls.position, &slabs, ps, comm))?;
    let new_cells: Vec<(CellRec, u64)> = pores.cells_of_owned_units().map(|(c, u)| (*c, u)).collect();
    let refs: Vec<&CellRec> = new_cells.iter().map(|(c, _)| c).collect();
    let owned = CoupledStage::owned_ids(sim);
    let (loads, report) = coupling::remap(&old, &refs, &|id| owned.contains_key(&id), comm).map_err(setup)?;
    // Unit loads.
    let true_net = FlowNetwork::new(&pores.assembly, comm);
    let n_own = true_net.n_owned();
    let mut ul = vec![[0.0; LOAD_LEN]; n_own];
    for ((_, u), l) in new_cells.iter().zip(&loads) {
        let i = true_net.local(*u).expect("an owned unit");
        for q in 0..LOAD_LEN {
            ul[i][q] += l[q];
        }
    }
    let nl = true_net.units.len();
    let mut v0: Vec<f64> = (0..nl).map(|i| if i < n_own { ul[i][load::VOLUME] } else { 0.0 }).collect();
    let s_min = d.settings.residual_saturation;
    let mut state = UnitState { pressure: vec![0.0; nl], saturation: vec![0.0; nl], water: vec![0.0; nl], phase: vec![UnitPhase::Saturated; nl] };
    for i in 0..n_own {
        let l = &ul[i];
        let v = l[load::VOLUME];
        let mut w = l[load::WATER];
        let s = if v > 0.0 { w / v } else { 0.0 };
        let phase = if l[load::INTERFACE] == 0.0 && l[load::DRAINED] == 0.0 {
            UnitPhase::Saturated
        } else if l[load::DRAINED] == l[load::ALL] {
            UnitPhase::Drained
        } else if s >= 1.0 - 1e-12 {
            UnitPhase::Saturated
        } else if s <= s_min {
            UnitPhase::Drained
        } else {
            UnitPhase::Interface
        };
        // A saturated unit starts full of the water it got: its start volume is that water, and
        // the difference from its cells' start void (where sliver cells changed units, or the
        // region's water estimate) enters the interval's deformation, so the flow moves it instead
        // of a truncation removing or creating it. So does a unit given more water than void.
        let phase = if v > 0.0 && w > v { UnitPhase::Saturated } else { phase };
        let mut v = v;
        if phase == UnitPhase::Saturated && v > 0.0 {
            if w > 0.0 {
                v = w;
                v0[i] = w;
            } else {
                w = v;
            }
        }
        state.water[i] = w;
        state.saturation[i] = if v > 0.0 { w / v } else { 0.0 };
        state.phase[i] = phase;
        state.pressure[i] = if l[load::CAPACITY] > 0.0 { l[load::PRESSURE_VOLUME] / l[load::CAPACITY] } else { 0.0 };
    }
    true_net.refresh_halo(&mut v0, 1, comm);
    // The remap's own round-off, booked by the caller so that the balance stays exact.
    let mut w_after = [ExactSum::new()];
    for &w in &state.water[..n_own] {
        w_after[0].add(w);
    }
    comm.sum_exact(&mut w_before);
    comm.sum_exact(&mut w_after);
    let diff = w_before[0].value() - w_after[0].value();
    let cell_unit = new_cells.iter().map(|(_, u)| true_net.local(*u).expect("an owned unit")).collect();
    let cell_sink = loads.iter().map(|l| l[load::SINK]).collect();
    let unit_sink = ul.iter().map(|l| l[load::SINK]).collect();
    Ok(Remapped { pores, true_net, v0, state, diff, unit_sink, cell_unit, cell_sink, report })
}

/// The void that pairwise overlaps count too much (points in three grains), relative to the cells'
/// void volume [-] (docs/method.md §4.3).
fn overlap_excess_relative(flow: &FlowStage) -> f64 {
    let c = &flow.pores.assembly.checks;
    c.overlap_excess() / c.void_volume.max(f64::MIN_POSITIVE)
}

/// After the units took a new geometry: an interface unit beyond a bound of its new volume
/// becomes saturated (full) or drained (at the floor), the difference truncated; every interface
/// unit's pressure goes onto its new curve (collective).
fn settle_phases(d: &mut crate::flow::DynamicFlow, comm: &Comm) {
    let n = d.tp.net.n_owned();
    let s_min = d.settings.residual_saturation;
    for i in 0..n {
        match d.tp.role[i] {
            Role::Free => {}
            Role::Closed => continue,
            Role::Reservoir(wall) => {
                // Kept full by its reservoir, through its wall.
                let (v, st) = (d.tp.net.units[i].volume, &mut d.tp.state);
                d.book.out[wall].add(-(v - st.water[i]));
                st.water[i] = v;
                st.saturation[i] = 1.0;
                st.phase[i] = UnitPhase::Saturated;
                continue;
            }
        }
        let v = d.tp.net.units[i].volume;
        let st = &mut d.tp.state;
        let w = st.water[i];
        match st.phase[i] {
            UnitPhase::Saturated => {
                d.book.truncate(Truncation::Geometry, w - v);
                st.water[i] = v;
                st.saturation[i] = 1.0;
            }
            UnitPhase::Interface => {
                let s = w / v;
                if s >= 1.0 {
                    d.book.truncate(Truncation::Geometry, w - v);
                    st.water[i] = v;
                    st.saturation[i] = 1.0;
                    st.phase[i] = UnitPhase::Saturated;
                } else if s <= s_min {
                    st.saturation[i] = s.max(0.0);
                    if s < 0.0 {
                        d.book.truncate(Truncation::Geometry, w);
                        st.water[i] = 0.0;
                        st.saturation[i] = 0.0;
                    }
                    st.phase[i] = UnitPhase::Drained;
                } else {
                    st.saturation[i] = s;
                }
            }
            UnitPhase::Drained => {
                st.saturation[i] = if v > 0.0 { w / v } else { 0.0 };
            }
        }
    }
    for i in 0..n {
        if d.tp.role[i] == Role::Free && d.tp.state.phase[i] == UnitPhase::Interface {
            if let Some(p) = d.curve_pressure(i, d.tp.state.saturation[i]) {
                d.tp.state.pressure[i] = p;
            }
        }
    }
    d.tp.state.refresh_halo(&d.tp.net, comm);
}
