//! The time loop: set-up from a case, the protocols, measurements reduced over ranks, output.
//!
//! A run is: [`Simulation::from_case`] (materials, time step, initial grains and walls), then
//! [`Simulation::run`], which steps the DEM and, at the case's intervals, measures the global state,
//! writes time-series rows and snapshots, reports progress and checks the protocol's stopping rule.
//! Every decision is taken from globally reduced values, so all ranks take the same one.

mod measure;

pub use measure::{measure, Measurement};

use crate::case::{Case, CaseError, InitialSpec, ProtocolSpec};
use crate::dem::material::Material;
use crate::dem::walls::ServoSettings;
use crate::dem::{packing, timestep, Contacts, DemError, DemParams, DemPipeline, Grains, Walls};
use crate::io::h5::{RunFile, SeriesRow};
use crate::io::summary::Summary;
use crate::io::{checkpoint, packing_txt, IoError};
use crate::par::Comm;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Case(#[from] CaseError),
    #[error(transparent)]
    Dem(#[from] DemError),
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Pore(#[from] crate::pore::PoreError),
    #[error(transparent)]
    Flow(#[from] crate::flow::FlowError),
    #[error("conservation check failed at step {step}: {what}")]
    Conservation { step: u64, what: String },
    #[error("injected fault on rank {rank} at step {step} (SWELL_HPC_FAULT)")]
    InjectedFault { rank: usize, step: u64 },
}

/// The saturated solve's figures for `summary.json`, with the Kozeny-Carman estimate
/// ([`crate::flow::kozeny_carman`]) for the mean grain diameter and the network porosity phi.
fn flow_summary(s: &mut Summary, f: &crate::flow::SaturatedFlow, method: &str, d_mean: f64, phi: f64) {
    s.set("flow_units", f.units);
    s.set("flow_excluded_units", f.excluded_units);
    s.set("clamped_conductances", f.clamped);
    s.set("wall_flux_m3_s", f.wall_flux);
    s.set("max_unit_imbalance_rel", f.max_imbalance);
    s.set("flow_assembly_time_s", f.assembly_s);
    s.set(
        "solver",
        serde_json::json!({
            "method": method,
            "iterations": f.report.iterations,
            "relative_residual": f.report.relative_residual,
            "setup_time_s": f.report.setup_time_s,
            "solve_time_s": f.report.solve_time_s,
        }),
    );
    if let Some(p) = &f.permeability {
        s.set("permeability_m2", p.k_m2);
        s.set("flow_rate_m3_s", p.flow_rate_m3_s);
        s.set("inflow_m3_s", p.inflow_m3_s);
        s.set("permeability_detail", p);
        s.set("kozeny_carman_m2", crate::flow::kozeny_carman(d_mean, phi));
    }
}

/// The assembly's figures for `summary.json` (rank 0 has the whole network).
fn pore_summary(s: &mut Summary, a: &crate::pore::Assembly, build_s: f64) {
    s.set("pore_build_time_s", build_s);
    s.set("triangulation_time_s", a.local.triangulation_s);
    s.set("cell_geometry_time_s", a.local.geometry_s);
    s.set("triangulation_points", a.local.points);
    s.set("wall_vertices", a.local.wall_points);
    s.set("hidden_grains", a.local.hidden_grains);
    s.set("cells", a.total_cells);
    s.set("pore_units", a.total_units);
    s.set("throats", a.total_throats);
    let Some(net) = &a.network else { return };
    let st = &net.stats;
    s.set("network_cells", st.network_cells);
    s.set("merged_units", st.merged_units);
    s.set("capped_throats", st.capped_throats);
    s.set("non_positive_void_cells", st.non_positive_cells);
    s.set("merge_rounds", st.merge_rounds);
    s.set("merge_time_s", st.merge_s);
    s.set("box_volume_m3", st.box_volume);
    s.set("cell_volume_sum_m3", st.tet_volume);
    s.set("void_volume_m3", st.void_volume);
    s.set("network_void_volume_m3", st.network_void_volume);
    s.set("porosity_from_cells", st.void_volume / st.box_volume);
    s.set("porosity_of_network", st.network_void_volume / st.box_volume);
    let ps = [0.0, 0.05, 0.25, 0.5, 0.75, 0.95, 1.0];
    let mut r: Vec<f64> = net.throats.iter().map(|t| t.radius).collect();
    let mut n: Vec<f64> = net.units.iter().map(|u| u.n as f64).collect();
    let mut c: Vec<f64> = net.units.iter().map(|u| u.cells as f64).collect();
    let q = |v: &mut Vec<f64>| {
        let q = crate::pore::quantiles(v, &ps);
        serde_json::json!({"min": q[0], "p05": q[1], "p25": q[2], "p50": q[3], "p75": q[4], "p95": q[5], "max": q[6]})
    };
    s.set("throat_radius_m_quantiles", q(&mut r));
    s.set("unit_n_quantiles", q(&mut n));
    s.set("unit_cells_quantiles", q(&mut c));
    let mean_n = net.units.iter().map(|u| u.n as f64).sum::<f64>() / net.units.len().max(1) as f64;
    s.set("unit_n_mean", mean_n);
}

/// A fault injected for testing failure handling: `SWELL_HPC_FAULT=RANK:STEP` makes that rank fail
/// alone at that step, as a rank that hit a bad file or a non-finite force would.
fn injected_fault(comm: &Comm) -> Option<u64> {
    let v = std::env::var("SWELL_HPC_FAULT").ok()?;
    let (r, s) = v.split_once(':')?;
    (r.trim().parse::<usize>().ok()? == comm.rank()).then(|| s.trim().parse().ok()).flatten()
}

/// Stage of the protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// Plain dynamics.
    Dynamics,
    /// Compacting (with the compaction friction, if one is set).
    Compacting,
    /// Re-equilibrating after the grains' own friction was restored.
    Restoring,
    /// The protocol's goal is reached.
    Done,
}

impl Stage {
    /// Code stored in checkpoints.
    pub fn code(self) -> u64 {
        match self {
            Stage::Dynamics => 0,
            Stage::Compacting => 1,
            Stage::Restoring => 2,
            Stage::Done => 3,
        }
    }

    pub fn from_code(c: u64) -> Option<Stage> {
        [Stage::Dynamics, Stage::Compacting, Stage::Restoring, Stage::Done].get(c as usize).copied()
    }

    pub fn name(self) -> &'static str {
        match self {
            Stage::Dynamics => "dynamics",
            Stage::Compacting => "compacting",
            Stage::Restoring => "restoring friction",
            Stage::Done => "done",
        }
    }
}

/// Derived quantities of a case (what `swell-hpc info` prints).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Derived {
    /// Critical time step of the smallest grain [s].
    pub critical_time_step: f64,
    /// Time step used [s].
    pub time_step: f64,
    /// Number of grains.
    pub grains: usize,
    /// Total solid volume of the grains [m^3].
    pub solid_volume: f64,
    /// Solid fraction of the initial box [-].
    pub initial_solid_fraction: f64,
    /// Cube edge that holds the grains at the target porosity [m], if a target is set.
    pub expected_box_edge: Option<f64>,
    /// Target porosity [-], if set.
    pub target_porosity: Option<f64>,
    /// Largest grain-grain overlap at the target stress, as a fraction of the diameter, estimated
    /// from Hertz with a contact force sigma d^2 (a guide for the soft SAP beads) [-].
    pub overlap_at_target_stress: Option<f64>,
}

/// Progress of a run, handed to the caller's observer on rank 0.
#[derive(Debug, Clone, Copy)]
pub struct Progress {
    pub step: u64,
    /// Simulated time [s].
    pub time: f64,
    pub porosity: f64,
    pub unbalanced: f64,
    pub stage: Stage,
    /// Wall-clock seconds since the run started.
    pub elapsed: f64,
    /// Estimated seconds to the step cap or end time.
    pub eta: Option<f64>,
}

/// A simulation: all state, plus the pipeline's scratch.
pub struct Simulation {
    pub case: Case,
    pub grains: Grains,
    pub contacts: Contacts,
    pub walls: Walls,
    pub params: DemParams,
    pub pipeline: DemPipeline,
    /// Simulated time [s].
    pub time: f64,
    pub step: u64,
    pub stage: Stage,
    /// Critical time step [s].
    pub critical_dt: f64,
    /// Time-series rows and snapshots the run file held at the checkpoint this run restarted from.
    pub restarted: Option<(PathBuf, u64, u64)>,
}

/// Where a run writes and how often it reports.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Output directory (created if missing).
    pub out_dir: PathBuf,
    /// Set from outside (a signal handler) to ask the run to write a checkpoint and stop.
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EndReason {
    /// The protocol reached its goal (or the dynamics their end time).
    Finished,
    /// The step cap was reached first.
    StepCap,
    /// A stop was requested (signal); a checkpoint was written.
    Interrupted,
}

/// The outcome of a run.
#[derive(Debug, Clone)]
pub struct RunResult {
    pub summary: Summary,
    pub last: SeriesRow,
    pub converged: bool,
    pub end: EndReason,
}

impl Simulation {
    /// Builds the initial state of `case` (random placement or a packing file) on every rank.
    pub fn from_case(case: &Case, comm: &Comm) -> Result<Simulation, SimError> {
        let gs = &case.grains;
        let b = &case.box_;
        let (mut origin, mut size) = (b.origin, b.size);
        let mut grains = match &case.protocol.initial {
            InitialSpec::Random => {
                let mut g = packing::random_placement(gs.count, gs.diameter, gs.diameter_spread, origin, size, gs.density, case.run.seed)?;
                packing::random_velocities(&mut g, gs.initial_speed, case.run.seed);
                g
            }
            InitialSpec::File { path } => {
                let p = packing_txt::read(path)?;
                if let Some((lo, hi)) = p.bounds {
                    origin = lo;
                    size = std::array::from_fn(|a| hi[a] - lo[a]);
                }
                let mut g = Grains::default();
                for (k, (x, r)) in p.pos.iter().zip(&p.radius).enumerate() {
                    g.push(k as u64, *x, *r, gs.density, 0);
                }
                g
            }
        };
        // Every rank builds the same initial population (seeded or read), then keeps one contiguous
        // block of it; the first neighbour-list build balances the slabs and migrates every grain to
        // the rank whose slab holds it.
        grains = keep_block(grains, comm);
        let walls = Walls::new(b.walls.as_array(), origin, size, servo_settings(case));
        let mut sim = Self::assemble(case, grains, walls, comm);
        if let ProtocolSpec::Compaction { compaction_friction_deg: Some(f), .. } = &case.protocol.stage {
            sim.params.set_grain_friction(f.to_radians().tan());
        }
        Ok(sim)
    }

    /// Rebuilds a simulation of `case` from a checkpoint written by any number of ranks (collective).
    /// The case gives the materials, the walls' modes, the time step rule and the protocol; the
    /// checkpoint gives the state.
    pub fn from_checkpoint(case: &Case, path: &Path, comm: &Comm) -> Result<Simulation, SimError> {
        let r = checkpoint::read(path, comm)?;
        let m = &r.meta;
        let mut walls = Walls::new(case.box_.walls.as_array(), case.box_.origin, case.box_.size, servo_settings(case));
        walls.position = m.walls[0];
        walls.velocity = m.walls[1];
        walls.force = m.walls[2];
        walls.stiffness = m.walls[3];
        let mut sim = Self::assemble(case, r.grains, walls, comm);
        sim.params.set_grain_friction(m.friction);
        sim.time = m.time;
        sim.step = m.step;
        sim.stage = Stage::from_code(m.stage).ok_or_else(|| IoError::file(path, format!("unknown stage code {}", m.stage)))?;
        sim.pipeline.resume(r.history);
        sim.restarted = Some((path.to_path_buf(), m.series_rows, m.snapshots));
        Ok(sim)
    }

    /// A simulation at step 0 from this rank's grains and the walls: materials, the time step from
    /// the smallest grain on any rank, the protocol's first stage (collective).
    fn assemble(case: &Case, grains: Grains, walls: Walls, comm: &Comm) -> Simulation {
        let gs = &case.grains;
        let b = &case.box_;
        let grain_mat = Material { young: gs.young_modulus, poisson: gs.poisson_ratio, friction: case.grain_friction(), density: gs.density };
        let wall_mat = Material {
            young: b.wall_young_modulus.unwrap_or(gs.young_modulus),
            poisson: b.wall_poisson_ratio.unwrap_or(gs.poisson_ratio),
            friction: b.wall_friction_deg.map_or(grain_mat.friction, |d| d.to_radians().tan()),
            density: 0.0,
        };
        let mut r_min = [-grains.min_radius()];
        comm.max_in_place(&mut r_min);
        let critical_dt = timestep::critical(case.dem.critical_step, -r_min[0], gs.density, gs.young_modulus, gs.poisson_ratio);
        let dt = case.dem.time_step.unwrap_or(case.dem.time_step_safety * critical_dt);
        let params = DemParams::new(vec![grain_mat], wall_mat, case.dem.damping, dt, Vector3::from(case.dem.gravity), case.dem.skin_fraction);
        let stage = match &case.protocol.stage {
            ProtocolSpec::Dynamics => Stage::Dynamics,
            ProtocolSpec::Compaction { .. } => Stage::Compacting,
        };
        Simulation {
            case: case.clone(),
            grains,
            contacts: Contacts::default(),
            walls,
            params,
            pipeline: DemPipeline::new(case.dem.slab_axis.index()),
            time: 0.0,
            step: 0,
            stage,
            critical_dt,
            restarted: None,
        }
    }

    /// Writes a checkpoint of the current state to `path` (collective, atomic).
    pub fn write_checkpoint(&self, path: &Path, file: &RunFile, comm: &Comm) -> Result<(), IoError> {
        let w = &self.walls;
        let meta = checkpoint::Meta {
            step: self.step,
            time: self.time,
            stage: self.stage.code(),
            friction: self.params.pair[0].friction,
            seed: self.case.run.seed,
            series_rows: file.rows() as u64,
            snapshots: file.snapshots().len() as u64,
            walls: [w.position, w.velocity, w.force, w.stiffness],
        };
        checkpoint::write(path, &self.grains, &self.contacts, &meta, comm)
    }

    /// Derived quantities of `case` without building it (no placement).
    pub fn derived(case: &Case) -> Derived {
        let gs = &case.grains;
        let r_min = 0.5 * gs.diameter * (1.0 - gs.diameter_spread);
        let critical = timestep::critical(case.dem.critical_step, r_min, gs.density, gs.young_modulus, gs.poisson_ratio);
        let solid = gs.count as f64 * crate::case::mean_sphere_volume(gs.diameter, gs.diameter_spread);
        let target = match case.protocol.stage {
            ProtocolSpec::Compaction { target_porosity, .. } => target_porosity,
            _ => None,
        };
        let stress = case.box_.walls.as_array().iter().find_map(|w| match w {
            crate::case::WallSpec::Servo { stress } => Some(*stress),
            _ => None,
        });
        let overlap = stress.map(|s| {
            // F = s d^2 on a pair of equal grains: delta = (3 F / (4 E* sqrt(R*)))^(2/3), R* = d/4.
            let m = Material { young: gs.young_modulus, poisson: gs.poisson_ratio, friction: 0.0, density: gs.density };
            let e = crate::dem::material::effective_modulus(&m, &m);
            let f = s * gs.diameter * gs.diameter;
            (3.0 * f / (4.0 * e * (0.25 * gs.diameter).sqrt())).powf(2.0 / 3.0) / gs.diameter
        });
        Derived {
            critical_time_step: critical,
            time_step: case.dem.time_step.unwrap_or(case.dem.time_step_safety * critical),
            grains: gs.count,
            solid_volume: solid,
            initial_solid_fraction: solid / case.box_.size.iter().product::<f64>(),
            expected_box_edge: target.map(|n| (solid / (1.0 - n)).cbrt()),
            target_porosity: target,
            overlap_at_target_stress: overlap,
        }
    }

    /// Global measurement of the current state (collective).
    pub fn measure(&self, comm: &Comm) -> SeriesRow {
        measure(self, comm).row
    }

    /// Runs the protocol to its end, writing output under `opts.out_dir` and calling `progress` on
    /// rank 0 at the case's progress interval. Collective.
    pub fn run(&mut self, comm: &Comm, opts: &RunOptions, progress: impl FnMut(&Progress)) -> Result<RunResult, SimError> {
        let out = &opts.out_dir;
        if comm.is_root() {
            std::fs::create_dir_all(out).map_err(|e| IoError::file(out, e))?;
        }
        comm.barrier();
        let h5_path = out.join(format!("{}.h5", self.case.run.name));
        let mut file = match &self.restarted {
            Some((_, rows, snaps)) => RunFile::reopen(&h5_path, *rows, *snaps, comm)?,
            None => RunFile::create(&h5_path, comm)?,
        };
        match self.run_with(&mut file, comm, opts, progress) {
            Ok(r) => Ok(r),
            Err(e) => {
                // Closing an MPI-IO file is collective: a rank that failed alone would wait in it for
                // ranks that are still stepping. Leave the handle open; the caller aborts the job.
                if comm.size() > 1 {
                    std::mem::forget(file);
                }
                Err(e)
            }
        }
    }

    fn run_with(&mut self, file: &mut RunFile, comm: &Comm, opts: &RunOptions, mut progress: impl FnMut(&Progress)) -> Result<RunResult, SimError> {
        let out = &opts.out_dir;
        let h5_path = file.path().to_path_buf();
        let ckpt_path = out.join("checkpoint.h5");
        let restarted = self.restarted.clone();
        let mut end = EndReason::Finished;
        let oc = self.case.output.clone();
        let started = Instant::now();
        let mut last_print = f64::NEG_INFINITY;
        let (check_every, stress_tol, unb_tol) = match self.case.protocol.stage {
            ProtocolSpec::Compaction { check_interval, stress_tolerance, unbalanced_tolerance, .. } => {
                (check_interval, stress_tolerance, unbalanced_tolerance)
            }
            ProtocolSpec::Dynamics => (u64::MAX, 0.0, 0.0),
        };
        let start_step = self.step;
        let end_time = self.case.run.end_time.unwrap_or(f64::INFINITY);
        let max_steps = self.case.run.max_steps;

        // Initial state: forces exist after one evaluation; measure and write it. A restart carries
        // its forces in the checkpoint and continues the run file where the checkpoint left it.
        let mut row = SeriesRow::default();
        if restarted.is_none() {
            self.pipeline.invalidate();
            self.pipeline.prime(&mut self.grains, &mut self.contacts, &mut self.walls, &self.params, comm)?;
            row = self.measure(comm);
            file.append_series(&row, comm)?;
            file.write_snapshot(&self.grains, self.step, self.time, comm)?;
        }
        let mut converged = false;
        let mut stage_steps: Vec<(Stage, u64)> = Vec::new();
        let fault_step = injected_fault(comm);
        let conservation = self.case.run.conservation_check;
        let mut monitor = conservation.then(|| ConservationMonitor::new(self, comm));
        let mut checkpoints = CheckpointSchedule::new(&self.case.checkpoint, self.time);
        let migrations_at_start = self.pipeline.counters.migrations_in;

        while self.step < max_steps && self.time < end_time - 0.5 * self.params.dt && self.stage != Stage::Done {
            let stop_asked = opts.stop.as_ref().is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed));
            // Per-grain sums are needed only for the states that are measured.
            let next = self.step + 1;
            self.pipeline.record_per_grain = conservation
                || next % oc.timeseries_every == 0
                || next % check_every == 0
                || next >= max_steps
                || self.time + self.params.dt >= end_time - 0.5 * self.params.dt;
            let rep = self.pipeline.step_flagged(&mut self.grains, &mut self.contacts, &mut self.walls, &self.params, comm, stop_asked)?;
            self.step += 1;
            self.time += self.params.dt;
            if rep.stop {
                self.write_checkpoint(&ckpt_path, file, comm)?;
                end = EndReason::Interrupted;
                break;
            }
            if fault_step == Some(self.step) {
                return Err(SimError::InjectedFault { rank: comm.rank(), step: self.step });
            }
            if let Some(m) = monitor.as_mut() {
                m.check(self, comm)?;
            }
            let series_due = self.step % oc.timeseries_every == 0;
            let check_due = self.step % check_every == 0;
            if series_due || check_due {
                row = self.measure(comm);
            }
            if series_due {
                file.append_series(&row, comm)?;
                let elapsed = started.elapsed().as_secs_f64();
                if comm.is_root() && elapsed - last_print >= oc.progress_interval_s {
                    last_print = elapsed;
                    let done = (self.step - start_step) as f64;
                    let rate = done / elapsed.max(1e-9);
                    let left_steps = (max_steps - self.step) as f64;
                    let left_time = if end_time.is_finite() { (end_time - self.time) / self.params.dt } else { f64::INFINITY };
                    let eta = left_steps.min(left_time) / rate;
                    progress(&Progress {
                        step: self.step,
                        time: self.time,
                        porosity: row.porosity,
                        unbalanced: row.unbalanced,
                        stage: self.stage,
                        elapsed,
                        eta: eta.is_finite().then_some(eta),
                    });
                }
            }
            if oc.snapshot_every > 0 && self.step % oc.snapshot_every == 0 {
                file.write_snapshot(&self.grains, self.step, self.time, comm)?;
            }
            if checkpoints.due(self.step, self.time, series_due, comm) {
                self.write_checkpoint(&ckpt_path, file, comm)?;
            }
            if check_due && self.protocol_goal_met(&row, stress_tol, unb_tol) {
                stage_steps.push((self.stage, self.step));
                self.advance_stage();
                if self.stage == Stage::Done {
                    converged = true;
                }
            }
        }
        if self.stage == Stage::Dynamics && end != EndReason::Interrupted {
            // Plain dynamics end at the step cap or end time by design.
            converged = true;
        }
        if end != EndReason::Interrupted && !converged {
            end = EndReason::StepCap;
        }
        // The end state, unless the last row and snapshot were already taken at this step. An
        // interrupted run stops at its checkpoint, so that a restart continues the same file.
        row = self.measure(comm);
        if end != EndReason::Interrupted {
            if self.step % oc.timeseries_every != 0 {
                file.append_series(&row, comm)?;
            }
            if file.snapshots().last().map(|s| s.step) != Some(self.step) {
                file.write_snapshot(&self.grains, self.step, self.time, comm)?;
            }
        }
        let wall = started.elapsed().as_secs_f64();

        let mut files = vec![h5_path.clone(), crate::io::xdmf::sidecar_path(&h5_path)];
        if oc.final_packing {
            let p = out.join("packing.txt");
            self.write_packing(&p, comm)?;
            files.push(p);
        }
        if ckpt_path.exists() {
            files.push(ckpt_path.clone());
        }
        let pores = match (&self.case.pores, end) {
            (Some(ps), e) if e != EndReason::Interrupted => {
                let t = Instant::now();
                let a = self.build_pores(ps, comm)?;
                let build_s = t.elapsed().as_secs_f64();
                file.write_pores(&a, ps.write_mesh, comm)?;
                let flow = match &self.case.flow {
                    Some(fs) => {
                        let g = &self.grains;
                        let surface = comm.sum((0..g.owned).map(|i| 4.0 * std::f64::consts::PI * g.radius[i] * g.radius[i]).sum());
                        let sol = crate::flow::solve_saturated(&a, &self.walls.position, surface, fs, comm)?;
                        file.write_flow(&a, &sol.pressure, &sol.excluded, comm)?;
                        Some(sol)
                    }
                    None => None,
                };
                Some((a, build_s, flow))
            }
            _ => None,
        };
        let mut summary = self.summary(comm, &row, wall, start_step, converged, &stage_steps, &files);
        if let Some((a, build_s, flow)) = &pores {
            pore_summary(&mut summary, a, *build_s);
            if let Some(f) = flow {
                let n = comm.sum(self.grains.owned as f64);
                let d_mean = 2.0 * comm.sum(self.grains.radius[..self.grains.owned].iter().sum()) / n.max(1.0);
                let phi = a.network.as_ref().map_or(f64::NAN, |net| net.stats.network_void_volume / net.stats.box_volume);
                flow_summary(&mut summary, f, self.case.flow.as_ref().map_or("pcg", |s| s.solver.method.name()), d_mean, phi);
            }
        }
        summary.set("migrations_during_run", comm.sum((self.pipeline.counters.migrations_in - migrations_at_start) as f64) as u64);
        if let Some(m) = &monitor {
            summary.set("conservation_checked_steps", self.step - start_step);
            summary.set("momentum_balance_checked", m.momentum_checked);
            summary.set("max_momentum_drift", m.max_drift);
        }
        summary.set("end", end);
        if let Some((p, _, _)) = &restarted {
            summary.set("restarted_from", p.display().to_string());
        }
        if comm.is_root() {
            let p = out.join("summary.json");
            let mut s = summary.clone();
            let mut all: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
            all.push(p.display().to_string());
            s.set("files", all);
            s.write(&p)?;
        }
        comm.barrier();
        Ok(RunResult { summary, last: row, converged, end })
    }

    /// The pore-unit assembly of the current packing (collective).
    pub fn build_pores(&self, ps: &crate::case::PoresSection, comm: &Comm) -> Result<crate::pore::Assembly, SimError> {
        let g = &self.grains;
        let owned: Vec<crate::pore::cells::GrainPoint> = (0..g.owned)
            .map(|i| crate::pore::cells::GrainPoint { id: g.id[i], pos: [g.pos[i].x, g.pos[i].y, g.pos[i].z], radius: g.radius[i] })
            .collect();
        let slabs = self.pipeline.slabs.clone().unwrap_or_else(|| crate::par::slab::Slabs::single(self.case.dem.slab_axis.index()));
        Ok(crate::pore::build(&owned, &self.walls.position, &slabs, ps, comm)?)
    }

    /// Whether the protocol's stopping rule holds for the measured `row`.
    fn protocol_goal_met(&self, row: &SeriesRow, stress_tol: f64, unb_tol: f64) -> bool {
        match self.stage {
            Stage::Compacting | Stage::Restoring => {
                let servo_ok = (0..6).all(|k| match self.walls.mode[k] {
                    crate::case::WallSpec::Servo { stress } => ((row.wall_stress[k] - stress) / stress).abs() < stress_tol,
                    _ => true,
                });
                servo_ok && row.unbalanced < unb_tol
            }
            Stage::Dynamics | Stage::Done => false,
        }
    }

    fn advance_stage(&mut self) {
        self.stage = match (self.stage, &self.case.protocol.stage) {
            (Stage::Compacting, ProtocolSpec::Compaction { compaction_friction_deg: Some(_), .. }) => {
                self.params.set_grain_friction(self.case.grain_friction());
                self.pipeline.invalidate();
                Stage::Restoring
            }
            _ => Stage::Done,
        };
    }

    /// Writes the grains as text on rank 0, in id order (gathered over ranks; end of run only).
    pub fn write_packing(&self, path: &Path, comm: &Comm) -> Result<(), IoError> {
        let g = &self.grains;
        let mut mine = Vec::with_capacity(5 * g.owned);
        for i in 0..g.owned {
            mine.extend_from_slice(&[f64::from_bits(g.id[i]), g.pos[i].x, g.pos[i].y, g.pos[i].z, g.radius[i]]);
        }
        let all = comm.gather_to_root(&mine);
        if !comm.is_root() {
            return Ok(());
        }
        let mut rows: Vec<&[f64]> = all.iter().flat_map(|v| v.chunks_exact(5)).collect();
        rows.sort_by_key(|r| r[0].to_bits());
        let pos: Vec<_> = rows.iter().map(|r| Vector3::new(r[1], r[2], r[3])).collect();
        let rad: Vec<_> = rows.iter().map(|r| r[4]).collect();
        let w = &self.walls;
        let lo = [w.position[0], w.position[2], w.position[4]];
        let hi = [w.position[1], w.position[3], w.position[5]];
        packing_txt::write(path, &pos, &rad, (lo, hi))
    }

    #[allow(clippy::too_many_arguments)]
    fn summary(
        &self,
        comm: &Comm,
        row: &SeriesRow,
        wall: f64,
        start_step: u64,
        converged: bool,
        stage_steps: &[(Stage, u64)],
        files: &[PathBuf],
    ) -> Summary {
        let n = comm.sum(self.grains.owned as f64);
        let steps = self.step - start_step;
        let mut s = Summary::default();
        s.set("case", &self.case.run.name);
        s.set("ranks", comm.size());
        s.set("grains", n as u64);
        s.set("steps", self.step);
        s.set("simulated_time_s", self.time);
        s.set("time_step_s", self.params.dt);
        s.set("critical_time_step_s", self.critical_dt);
        s.set("wall_time_s", wall);
        s.set("grain_steps_per_second", n * steps as f64 / wall.max(1e-12));
        s.set("porosity", row.porosity);
        s.set("box_size_m", row.box_size);
        s.set("wall_stress_pa", row.wall_stress);
        s.set("unbalanced_force_ratio", row.unbalanced);
        s.set("kinetic_energy_j", row.kinetic_energy);
        s.set("contacts", row.contacts);
        s.set("coordination_number", 2.0 * row.contacts as f64 / n.max(1.0));
        s.set("stage", self.stage);
        s.set("converged", converged);
        s.set("stage_end_steps", stage_steps.iter().map(|(st, k)| (st.name(), *k)).collect::<Vec<_>>());
        if let ProtocolSpec::Compaction { target_porosity: Some(t), .. } = self.case.protocol.stage {
            s.set("target_porosity", t);
        }
        s.set("neighbor_rebuilds", self.contacts.rebuilds);
        s.set("stage_times_s", self.pipeline.times);
        let c = &self.pipeline.counters;
        let mut dist = [c.migrations_in, c.ghosts];
        comm.sum_u64_in_place(&mut dist);
        let mut halo = [self.pipeline.times.halo];
        comm.max_in_place(&mut halo);
        s.set("migrations", dist[0]);
        s.set("ghosts", dist[1]);
        s.set("rebalances", c.rebalances);
        s.set("halo_time_per_step_s", halo[0] / steps.max(1) as f64);
        if let Some(sl) = &self.pipeline.slabs {
            s.set("slab_axis", sl.axis);
            s.set("slab_bounds_m", sl.bounds[1..sl.bounds.len() - 1].to_vec());
        }
        // Per-rank stage times, to see load imbalance (a rank waiting for another shows up in halo
        // and reduce).
        let t = self.pipeline.times;
        let mine = [t.integrate, t.walls, t.halo, t.neighbor, t.forces, t.reduce];
        let mut all = vec![0.0; 6 * comm.size()];
        all[6 * comm.rank()..6 * comm.rank() + 6].copy_from_slice(&mine);
        comm.sum_in_place(&mut all);
        let rows: Vec<serde_json::Value> = all
            .chunks(6)
            .map(|r| serde_json::json!({"integrate": r[0], "walls": r[1], "halo": r[2], "neighbor": r[3], "forces": r[4], "reduce": r[5]}))
            .collect();
        s.set("stage_times_per_rank_s", rows);
        let mut per_rank = vec![0u64; comm.size()];
        per_rank[comm.rank()] = self.grains.owned as u64;
        comm.sum_u64_in_place(&mut per_rank);
        s.set("grains_per_rank", per_rank);
        s.set("files", files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>());
        s
    }
}

/// Keeps this rank's contiguous block of a population that every rank built in full.
fn keep_block(mut g: Grains, comm: &Comm) -> Grains {
    let (r, n, len) = (comm.rank(), comm.size(), g.len());
    if n == 1 {
        return g;
    }
    let (a, b) = (r * len / n, (r + 1) * len / n);
    let keep: Vec<bool> = (0..len).map(|k| (a..b).contains(&k)).collect();
    g.retain_owned(&keep);
    g
}

/// The conservation check of `run.conservation_check`, every step: the grain count, and the momentum
/// balance P(t) - P(0) = integral of (wall forces + M g) dt, the wall forces taken with the trapezoid
/// rule, as velocity Verlet applies them. The balance holds to round-off when every force on the
/// grains is a pair force, a wall's normal force or gravity: so it is checked only with frictionless
/// walls (or none) and without local damping, which is not a pair force.
struct ConservationMonitor {
    reference: Measurement,
    momentum_checked: bool,
    prev_push: Vector3<f64>,
    impulse: Vector3<f64>,
    max_drift: f64,
}

impl ConservationMonitor {
    /// Relative momentum-balance error that stops the run: far above the round-off of many steps
    /// (seen: 3e-14 after 5000 steps), far below any real leak.
    const MAX_DRIFT: f64 = 1e-10;

    fn new(sim: &Simulation, comm: &Comm) -> Self {
        let frictionless = sim.params.wall_pair.iter().all(|p| p.friction == 0.0) || (0..6).all(|k| !sim.walls.is_active(k));
        Self {
            reference: measure(sim, comm),
            momentum_checked: frictionless && sim.params.local_damping == 0.0,
            prev_push: Self::wall_push(&sim.walls),
            impulse: Vector3::zeros(),
            max_drift: 0.0,
        }
    }

    /// Total force of the walls on the grains [N].
    fn wall_push(w: &Walls) -> Vector3<f64> {
        (0..6).map(|k| w.inward(k) * w.force[k]).sum()
    }

    fn check(&mut self, sim: &Simulation, comm: &Comm) -> Result<(), SimError> {
        let m = measure(sim, comm);
        let r0 = &self.reference;
        if m.grains != r0.grains {
            return Err(SimError::Conservation { step: sim.step, what: format!("{} grains, started with {}", m.grains, r0.grains) });
        }
        if self.momentum_checked {
            let dt = sim.params.dt;
            let now = Self::wall_push(&sim.walls);
            self.impulse += (self.prev_push + now) * (0.5 * dt) + sim.params.gravity * (r0.total_mass * dt);
            self.prev_push = now;
            let scale = (r0.momentum_scale + m.momentum_scale + self.impulse.norm()).max(f64::MIN_POSITIVE);
            let drift = (m.momentum - r0.momentum - self.impulse).norm() / scale;
            self.max_drift = self.max_drift.max(drift);
            if drift > Self::MAX_DRIFT {
                return Err(SimError::Conservation { step: sim.step, what: format!("momentum balance off by {drift:.3e} of its scale") });
            }
        }
        Ok(())
    }
}

/// When checkpoints are due: by steps and simulated time (the same decision on every rank), or by
/// rank 0's wall clock at a time-series row (shared through a reduction).
struct CheckpointSchedule {
    every_steps: u64,
    sim_interval: Option<f64>,
    wall_interval_s: f64,
    next_time: f64,
    last_wall: Instant,
}

impl CheckpointSchedule {
    fn new(c: &crate::case::CheckpointSection, time: f64) -> Self {
        Self {
            every_steps: c.every_steps,
            sim_interval: c.sim_interval,
            wall_interval_s: c.wall_interval_s,
            next_time: c.sim_interval.map_or(f64::INFINITY, |dt| time + dt),
            last_wall: Instant::now(),
        }
    }

    /// Whether a checkpoint is due after `step` at simulated `time`; collective when `series_row`.
    fn due(&mut self, step: u64, time: f64, series_row: bool, comm: &Comm) -> bool {
        let mut due = (self.every_steps > 0 && step % self.every_steps == 0) || time >= self.next_time;
        if series_row && self.wall_interval_s > 0.0 {
            let mine = comm.is_root() && self.last_wall.elapsed().as_secs_f64() >= self.wall_interval_s;
            due |= comm.max_u64(mine as u64) == 1;
        }
        if due {
            self.last_wall = Instant::now();
            if let Some(dt) = self.sim_interval {
                while self.next_time <= time {
                    self.next_time += dt;
                }
            }
        }
        due
    }
}

/// Servo settings of the case's protocol (defaults outside a compaction).
fn servo_settings(case: &Case) -> ServoSettings {
    match case.protocol.stage {
        ProtocolSpec::Compaction { servo_gain, max_wall_speed, .. } => ServoSettings { gain: servo_gain, max_speed: max_wall_speed },
        ProtocolSpec::Dynamics => ServoSettings::default(),
    }
}

