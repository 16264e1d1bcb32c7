//! The time loop: set-up from a case, the loop of stages, the end-of-run stages and the output.
//!
//! A run is [`Simulation::from_case`] (materials, time step, initial grains and walls) or
//! [`Simulation::from_checkpoint`], then [`Simulation::run`]. The loop
//! ([`Simulation::run_loop`]) is a table of contents: the case decides which stages are active
//! ([`Simulation::plan`]), and each pass runs them in the order of the paper's Fig. 2 (grains, pores,
//! flow) followed by output, progress, checkpoint and the protocol's stopping rule, each timed in
//! one [`Timers`] table. A rigid scene has no DEM stage; a DEM-only scene has no pore or flow
//! stage. Every decision is taken from globally reduced values, so all ranks take the same one.

mod coupled;
mod flow;
mod growth;
mod measure;
mod phase;
pub mod preflight;
mod stages;
mod summary;
mod timers;
pub mod timescales;

pub use measure::{balance, measure, Balance, Measurement, SeriesRow};
pub use phase::{Phase, ProtocolStage};
pub use timers::{StageId, Timers};
pub use timescales::{time_scales, TimeScales};

use crate::case::{Case, CaseError, InitialSpec, ProtocolSpec};
use crate::dem::material::Material;
use crate::dem::walls::ServoSettings;
use crate::dem::{packing, timestep, Contacts, DemError, DemParams, DemPipeline, Grains, Walls};
use crate::io::h5::RunFile;
use crate::io::{checkpoint, packing_txt, IoError};
use crate::par::Comm;
use nalgebra::Vector3;
use stages::{CheckpointStage, DemStage, OutputStage, ProgressStage, StepCtx};
use std::path::{Path, PathBuf};
use std::time::Instant;
use summary::RunFigures;

/// Errors of a run.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    #[error(transparent)]
    Case(#[from] CaseError),
    #[error("DEM step {step}: {source}")]
    DemStep { step: u64, source: DemError },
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
    #[error("no measurement of step {step}: its force evaluation did not record the per-grain sums")]
    NotRecorded { step: u64 },
    #[error("{0}")]
    Setup(String),
    #[error(
        "memory: the case needs about {needed_gb:.2} GB on the busiest rank ({grains} grains on {ranks} rank(s); \
         estimate of sim::preflight), more than {limit} allows: {advice}"
    )]
    Memory { needed_gb: f64, ranks: usize, grains: usize, limit: String, advice: String },
    #[error("{}", halo_message(.error, *.current, .needed))]
    HaloTooThin { error: String, current: f64, needed: Option<f64> },
    #[error(
        "checkpoint {path} was written by another case (physics fingerprint {theirs:016x}, this case {ours:016x}): \
         {differences}; restart only with the case file that wrote it (output, checkpoint, run.name, run.max_steps \
         and run.end_time may change)"
    )]
    OtherCase { path: PathBuf, theirs: u64, ours: u64, differences: String },
}

fn halo_message(error: &str, current: f64, needed: &Option<f64>) -> String {
    match needed {
        Some(h) => format!("{error}: `pores.halo_diameters` = {current} is too thin; {h} works (found by trial builds)"),
        None => format!(
            "{error}: `pores.halo_diameters` = {current} is too thin, and no halo up to the slab width works \
             (tried up to {:.1}): run on fewer ranks",
            current * 1.5f64.powi(HALO_TRIALS)
        ),
    }
}

/// Wider halos tried to find the one to name when `pores.halo_diameters` is too thin.
const HALO_TRIALS: i32 = 8;

/// Builds with the case's triangulation halo; when it is too thin, tries wider ones (1.5 x each)
/// to name the value that works in the error. The build is collective and its halo errors are
/// reduced, so every rank takes the same branch.
pub(crate) fn with_halo_hint<T>(
    ps: &crate::case::PoresSection,
    build: impl Fn(&crate::case::PoresSection) -> Result<T, crate::pore::PoreError>,
) -> Result<T, SimError> {
    use crate::pore::PoreError;
    let thin = |e: &PoreError| matches!(e, PoreError::HaloTooThin { .. } | PoreError::UnitBeyondMargin { .. } | PoreError::MergeBeyondMargin { .. });
    match build(ps) {
        Ok(t) => Ok(t),
        Err(e) if thin(&e) => {
            let mut trial = ps.clone();
            for _ in 0..HALO_TRIALS {
                trial.halo_diameters *= 1.5;
                match build(&trial) {
                    Ok(_) => {
                        let needed = (trial.halo_diameters * 100.0).ceil() / 100.0;
                        return Err(SimError::HaloTooThin { error: e.to_string(), current: ps.halo_diameters, needed: Some(needed) });
                    }
                    Err(e2) if thin(&e2) => continue,
                    Err(_) => break,
                }
            }
            Err(SimError::HaloTooThin { error: e.to_string(), current: ps.halo_diameters, needed: None })
        }
        Err(e) => Err(e.into()),
    }
}

/// Derived quantities of a case (what `swell-hpc info` prints).
#[derive(Debug, Clone, serde::Serialize)]
pub struct Derived {
    /// Critical time step of the smallest grain \[s\].
    pub critical_time_step: f64,
    /// Time step used \[s\].
    pub time_step: f64,
    /// Number of grains.
    pub grains: usize,
    /// Total solid volume of the grains [m^3].
    pub solid_volume: f64,
    /// Solid fraction of the initial box [-], for random placement (a packing file sets its own
    /// box and grains, which the case alone does not know).
    pub initial_solid_fraction: Option<f64>,
    /// Cube edge that holds the grains at the target porosity \[m\], if a target is set.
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
    /// Simulated time \[s\].
    pub time: f64,
    pub porosity: f64,
    pub unbalanced: f64,
    pub phase: Phase,
    /// Global saturation and the last flow step \[s\], in a flow run.
    pub flow: Option<(f64, f64)>,
    /// Share of the initial pore water the grains took [-], in a run that swells from the pores.
    pub water_used: Option<f64>,
    /// Wall-clock seconds since the run started.
    pub elapsed: f64,
    /// Estimated seconds to the step cap or end time.
    pub eta: Option<f64>,
}

/// A simulation: all state, plus the DEM pipeline's scratch and the stage timers.
pub struct Simulation {
    pub case: Case,
    pub grains: Grains,
    pub contacts: Contacts,
    pub walls: Walls,
    pub params: DemParams,
    pub pipeline: DemPipeline,
    /// Simulated time \[s\].
    pub time: f64,
    /// Steps taken since the start of the run (the one step counter, kept across restarts).
    pub step: u64,
    pub phase: Phase,
    /// Critical time step \[s\].
    pub critical_dt: f64,
    /// Time-series rows and snapshots the run file held at the checkpoint this run restarted from.
    pub restarted: Option<Restart>,
    /// Wall-clock time of each stage of the loop.
    pub timers: Timers,
}

/// Where a restarted run continues its run file.
#[derive(Debug, Clone)]
pub struct Restart {
    pub checkpoint: PathBuf,
    pub series: Vec<(String, u64)>,
    pub snapshots: u64,
    pub flow_snapshots: u64,
    /// The flow's state at the checkpoint.
    pub flow: Option<checkpoint::FlowBlock>,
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
    pub summary: crate::io::summary::Summary,
    pub last: SeriesRow,
    pub converged: bool,
    pub end: EndReason,
}

/// The files and clocks of one run, shared by the stages.
pub struct RunIo {
    pub file: RunFile,
    pub out: PathBuf,
    pub checkpoint: PathBuf,
    pub started: Instant,
    pub stop: Option<std::sync::Arc<std::sync::atomic::AtomicBool>>,
}

/// The stages a case runs: in the loop, and once at the end of the run.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Plan {
    pub step: Vec<StageId>,
    pub end: Vec<StageId>,
}

impl Simulation {
    /// Builds the initial state of `case` (random placement or a packing file) on every rank.
    /// The case is first checked from the physics ([`preflight::preflight`]: the packing file, the
    /// time step, loads, memory).
    pub fn from_case(case: &Case, comm: &Comm) -> Result<Simulation, SimError> {
        let pre = preflight::preflight(case, comm.size(), Some(comm.ranks_on_node()))?;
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
                let p = match pre.packing {
                    Some(p) => p,
                    None => packing_txt::read(path)?,
                };
                if let Some((lo, hi)) = p.bounds {
                    origin = lo;
                    size = std::array::from_fn(|a| hi[a] - lo[a]);
                }
                // Only this rank's contiguous block of the file's grains becomes grains here.
                let mut g = Grains::default();
                for k in block(p.pos.len(), comm) {
                    g.push(k as u64, p.pos[k], p.radius[k], gs.density, 0);
                }
                g
            }
        };
        // Every rank places the same seeded population, then keeps one contiguous block of it (a
        // packing file's rank keeps its block as it reads); the first neighbour-list build balances
        // the slabs and migrates every grain to the rank whose slab holds it.
        if matches!(case.protocol.initial, InitialSpec::Random) {
            grains = keep_block(grains, comm);
        }
        let walls = Walls::new(b.walls.as_array(), origin, size, servo_settings(case));
        let mut sim = Self::assemble(case, grains, walls, comm);
        if let ProtocolSpec::Compaction { compaction_friction_deg: Some(f), .. } = &case.protocol.procedure {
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
        let (ours, physics) = case.physics_fingerprint();
        if m.fingerprint != ours {
            return Err(SimError::OtherCase { path: path.to_path_buf(), theirs: m.fingerprint, ours, differences: differences(&m.physics, &physics) });
        }
        let mut walls = Walls::new(case.box_.walls.as_array(), case.box_.origin, case.box_.size, servo_settings(case));
        walls.position = crate::dem::WallPlanes(m.walls[0]);
        walls.velocity = m.walls[1];
        walls.force = m.walls[2];
        walls.stiffness = m.walls[3];
        let mut grains = r.grains;
        for r0 in grains.dry_radius.iter_mut().filter(|r| r.is_nan()) {
            *r0 = 0.5 * case.grains.diameter;
        }
        let mut sim = Self::assemble(case, grains, walls, comm);
        sim.params.set_grain_friction(m.friction);
        // The run's own step: a swollen bed's smallest grain would give another.
        if m.time_step > 0.0 {
            sim.params.dt = m.time_step;
        }
        sim.time = m.time;
        sim.step = m.step;
        sim.phase = Phase::from_code(m.phase).ok_or_else(|| IoError::file(path, format!("unknown phase code {}", m.phase)))?;
        sim.pipeline.resume(r.history);
        if m.slab_bounds.len() == comm.size() + 1 {
            sim.pipeline.slabs = Some(crate::par::slab::Slabs { axis: case.dem.slab_axis.index(), bounds: m.slab_bounds.clone() });
        }
        sim.restarted = Some(Restart {
            checkpoint: path.to_path_buf(),
            series: m.series.clone(),
            snapshots: m.snapshots,
            flow_snapshots: m.flow_snapshots,
            flow: r.flow.clone(),
        });
        Ok(sim)
    }

    /// A simulation at step 0 from this rank's grains and the walls: materials, the time step from
    /// the smallest grain on any rank, the protocol's first phase (collective).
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
        Simulation {
            case: case.clone(),
            grains,
            contacts: Contacts::default(),
            walls,
            params,
            pipeline: DemPipeline::new(case.dem.slab_axis.index()),
            time: 0.0,
            step: 0,
            phase: Phase::first(&case.protocol.procedure),
            critical_dt,
            restarted: None,
            timers: Timers::default(),
        }
    }

    /// Writes a checkpoint of the current state to `path`, with the flow's state `flow` if the run
    /// has one (collective, atomic).
    pub fn write_checkpoint(&self, path: &Path, file: &RunFile, flow: Option<&checkpoint::FlowBlock>, comm: &Comm) -> Result<(), IoError> {
        let w = &self.walls;
        let meta = checkpoint::Meta {
            step: self.step,
            time: self.time,
            phase: self.phase.code(),
            friction: self.params.pair[0].friction,
            seed: self.case.run.seed,
            fingerprint: self.case.physics_fingerprint().0,
            physics: self.case.physics_fingerprint().1,
            series: file.series_rows(),
            snapshots: file.snapshots().len() as u64,
            flow_snapshots: file.flow_snapshots() as u64,
            walls: [w.position.0, w.velocity, w.force, w.stiffness],
            slab_bounds: self.pipeline.slabs.as_ref().map(|s| s.bounds.clone()).unwrap_or_default(),
            time_step: self.params.dt,
        };
        checkpoint::write(path, &self.grains, &self.contacts, &meta, flow, comm)
    }

    /// Derived quantities of `case` without building it (no placement).
    pub fn derived(case: &Case) -> Derived {
        let gs = &case.grains;
        let r_min = 0.5 * gs.diameter * (1.0 - gs.diameter_spread);
        let critical = timestep::critical(case.dem.critical_step, r_min, gs.density, gs.young_modulus, gs.poisson_ratio);
        let solid = gs.count as f64 * crate::case::mean_sphere_volume(gs.diameter, gs.diameter_spread);
        let target = match case.protocol.procedure {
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
            initial_solid_fraction: matches!(case.protocol.initial, InitialSpec::Random)
                .then(|| solid / case.box_.size.iter().product::<f64>()),
            expected_box_edge: target.map(|n| (solid / (1.0 - n)).cbrt()),
            target_porosity: target,
            overlap_at_target_stress: overlap,
        }
    }

    /// Whether the grains swell from the pore water: the coupled step of Fig. 2.
    fn coupled(&self) -> bool {
        self.case.swelling.as_ref().is_some_and(|s| s.wetting == crate::case::Wetting::Pores)
    }

    /// Whether the case runs a two-phase flow model (in the loop, on a rigid packing).
    fn two_phase(&self) -> bool {
        self.case.flow.as_ref().is_some_and(|f| f.model != crate::case::FlowModel::Saturated)
    }

    /// The stages the case asks for: the DEM step when the run takes any step (a rigid scene
    /// takes none), the two-phase flow when a two-phase model is set, output, progress and
    /// checkpoints, the protocol check when the procedure has a goal; at the end, the pore-unit
    /// assembly when `[pores]` is given without a two-phase model, and the saturated solve when
    /// `[flow]` asks for it.
    pub fn plan(&self) -> Plan {
        let mut step = Vec::new();
        // Growth before the DEM step: the step's halo update then carries the new radii to the
        // ghosts before any force or measurement uses them.
        if self.case.swelling.is_some() {
            step.push(StageId::Growth);
        }
        if self.case.run.max_steps > 0 {
            step.push(StageId::Dem);
        }
        if self.coupled() {
            step.push(StageId::Geometry);
        }
        if self.two_phase() {
            step.push(StageId::Flow);
        }
        if !step.is_empty() {
            step.extend([StageId::Output, StageId::Progress, StageId::Checkpoint]);
            if matches!(self.case.protocol.procedure, ProtocolSpec::Compaction { .. }) && step.contains(&StageId::Dem) {
                step.push(StageId::Protocol);
            }
        }
        let mut end = Vec::new();
        if self.case.pores.is_some() && !self.two_phase() {
            end.push(StageId::PoreAssembly);
            if self.case.flow.is_some() {
                end.push(StageId::SaturatedFlow);
            }
        }
        Plan { step, end }
    }

    /// What the scene runs, in words, for `summary.json` (`physics`) and the start line.
    pub fn physics(&self) -> Vec<String> {
        let mut p = Vec::new();
        if self.case.run.max_steps > 0 {
            p.push("dem".to_string());
        }
        if let Some(sw) = &self.case.swelling {
            p.push(match sw.wetting {
                crate::case::Wetting::Submerged => format!("swelling (submerged: f_w = 1, unlimited water; k0 = {} 1/s)", sw.k0),
                crate::case::Wetting::Pores if sw.k0 == 0.0 => "no swelling (k0 = 0: the grains keep their size; no growth or absorption work)".to_string(),
                crate::case::Wetting::Pores => format!("swelling from the pore water (f_w from the wet units; k0 = {} 1/s)", sw.k0),
            });
        }
        if self.case.pores.is_some() {
            p.push("pore_units".to_string());
        }
        if let Some(f) = &self.case.flow {
            p.push(format!("flow ({})", serde_json::to_value(f.model).ok().and_then(|v| v.as_str().map(String::from)).unwrap_or_default()));
        }
        p
    }

    /// Whether the run has reached its step cap (of DEM steps, when it takes any), its end time
    /// or the protocol's goal.
    fn at_end(&self) -> bool {
        let end_time = self.case.run.end_time.unwrap_or(f64::INFINITY);
        let dem = self.case.run.max_steps > 0;
        (dem && self.step >= self.case.run.max_steps) || (dem && self.time >= end_time - 0.5 * self.params.dt) || self.phase == Phase::Done
    }

    /// Whether step `step` is the last DEM step (its state is measured for the end of the run).
    fn is_last(&self, step: u64) -> bool {
        let end_time = self.case.run.end_time.unwrap_or(f64::INFINITY);
        step >= self.case.run.max_steps || self.time + self.params.dt >= end_time - 0.5 * self.params.dt
    }

    /// Runs the protocol to its end, writing output under `opts.out_dir` and calling `progress` on
    /// rank 0 at the case's progress interval. Collective.
    pub fn run(&mut self, comm: &Comm, opts: &RunOptions, mut progress: impl FnMut(&Progress)) -> Result<RunResult, SimError> {
        let out = &opts.out_dir;
        if comm.is_root() {
            std::fs::create_dir_all(out).map_err(|e| IoError::file(out, e))?;
        }
        comm.barrier();
        let h5_path = out.join(format!("{}.h5", self.case.run.name));
        let file = match &self.restarted {
            Some(r) => RunFile::reopen(&h5_path, &r.series, r.snapshots, r.flow_snapshots, comm)?,
            None => RunFile::create(&h5_path, comm)?,
        };
        let mut io = RunIo { file, out: out.clone(), checkpoint: out.join("checkpoint.h5"), started: Instant::now(), stop: opts.stop.clone() };
        match self.run_with(&mut io, comm, &mut progress) {
            Ok(r) => Ok(r),
            Err(e) => {
                // Closing an MPI-IO file is collective: a rank that failed alone would wait in it for
                // ranks that are still stepping. Leave the handle open; the caller aborts the job.
                if comm.size() > 1 {
                    std::mem::forget(io.file);
                }
                Err(e)
            }
        }
    }

    fn run_with(&mut self, io: &mut RunIo, comm: &Comm, progress: &mut dyn FnMut(&Progress)) -> Result<RunResult, SimError> {
        let start_step = self.step;
        let mut st = Stages {
            dem: DemStage::new(self, comm)?,
            growth: None,
            flow: None,
            coupled: None,
            output: OutputStage::new(self),
            progress: ProgressStage::new(self),
            checkpoint: CheckpointStage::new(self),
            protocol: ProtocolStage::new(&self.case.protocol.procedure),
        };
        // Initial state: forces exist after one evaluation; measure and write it. A restart carries
        // its forces in the checkpoint and continues the run file where the checkpoint left it.
        if self.restarted.is_none() {
            self.pipeline.invalidate();
            self.pipeline.prime(&mut self.grains, &mut self.contacts, &mut self.walls, &self.params, comm)?;
            st.output.start(self, io, comm)?;
        }
        if let Some(sw) = self.case.swelling.clone() {
            let g = growth::GrowthStage::new(self, &sw, comm)?;
            if self.restarted.is_none() {
                g.write_row(self, io, comm)?;
            }
            st.growth = Some(g);
        }
        if self.two_phase() {
            if self.restarted.is_some() {
                // A restart holds its grains in blocks by id: the pore units are built over slabs.
                self.pipeline.distribute(&mut self.grains, &mut self.contacts, &self.walls, &self.params, comm)?;
            }
            let t = Instant::now();
            let f = flow::FlowStage::new(self, io, comm)?;
            self.timers.add(StageId::PoreAssembly, t.elapsed().as_secs_f64());
            if self.restarted.is_none() {
                st.output.start_flow(self, &f, io, comm)?;
            }
            st.flow = Some(f);
        }
        if self.coupled() {
            st.coupled = Some(coupled::CoupledStage::new(self, st.growth.as_mut().expect("a coupled scene grows"), comm)?);
            st.output.coupled = true;
            if self.restarted.is_none() {
                let (c, g, f) = (st.coupled.as_ref().expect("set"), st.growth.as_ref().expect("a coupled scene grows"), st.flow.as_ref().expect("and flows"));
                c.write_row(self, g, f, io, comm)?;
            }
        }
        let migrations_at_start = self.pipeline.counters.migrations_in;
        let end = match self.run_loop(&mut st, io, comm, progress) {
            Ok(end) => end,
            Err(e) => {
                self.error_summary(&st, io, &e, comm);
                return Err(e);
            }
        };
        let converged = match end {
            EndReason::Interrupted => false,
            EndReason::StepCap if st.flow.is_some() => false,
            // Plain dynamics end at the step cap or end time by design.
            _ => self.phase == Phase::Done || self.phase == Phase::Dynamics,
        };
        let end = if end == EndReason::Interrupted || converged { end } else { EndReason::StepCap };
        st.output.finish(self, st.flow.as_ref(), end, io, comm)?;
        if let (Some(g), false) = (&st.growth, end == EndReason::Interrupted || st.output.series_due(self.step)) {
            g.write_row(self, io, comm)?;
            if let (Some(c), Some(f)) = (&st.coupled, &st.flow) {
                c.write_row(self, g, f, io, comm)?;
            }
        }
        self.finish(&st, io, start_step, converged, end, migrations_at_start, comm)
    }

    /// `summary.json` of a run that stopped on `e`, from rank 0 alone (the other ranks may have
    /// stopped elsewhere, so nothing here is collective): `end` = "error" with the error, where
    /// the run was, the water balance and the saturation range as last checked, the fluid forces'
    /// run maxima, and the newest checkpoint (the last state written whole). Best effort: a
    /// failure to write it is printed.
    fn error_summary(&self, st: &Stages, io: &RunIo, e: &SimError, comm: &Comm) {
        if !comm.is_root() {
            return;
        }
        let mut s = crate::io::summary::Summary::default();
        s.set("case", &self.case.run.name);
        s.set("ranks", comm.size());
        s.set("peak_rss_bytes_rank0", crate::par::peak_rss_bytes());
        s.set("end", "error");
        s.set("error", e.to_string());
        s.set("steps", self.step);
        s.set("simulated_time_s", self.time);
        s.set("time_step_s", self.params.dt);
        s.set("wall_time_s", io.started.elapsed().as_secs_f64());
        s.set("timers_s", &self.timers);
        if let Some(f) = &st.flow {
            f.summary_local(&mut s);
        }
        if let Some(c) = &st.coupled {
            s.set("coupled_intervals", c.intervals);
            s.set("retriangulations", c.retriangulations);
            c.fluid_ratio_summary(&mut s);
        }
        s.set("last_checkpoint", io.checkpoint.exists().then(|| io.checkpoint.display().to_string()));
        let path = io.out.join("summary.json");
        if let Err(w) = s.write(&path) {
            eprintln!("swell-hpc: could not write {} after the error: {w}", path.display());
        }
    }

    /// The time loop: the plan's stages in order, each timed, until the run's end.
    pub fn run_loop(&mut self, st: &mut Stages, io: &mut RunIo, comm: &Comm, progress: &mut dyn FnMut(&Progress)) -> Result<EndReason, SimError> {
        let plan = self.plan().step;
        while !plan.is_empty() && !self.at_end() {
            self.step += 1;
            let measure = st.output.series_due(self.step) || st.protocol.due(self.step) || self.is_last(self.step);
            let mut ctx = StepCtx::default();
            for &stage in &plan {
                let t = Instant::now();
                if let Some(c) = st.coupled.as_mut() {
                    // The coupled interval's stages time themselves (the DEM steps and the growth
                    // inside them apart).
                    let (g, f) = (st.growth.as_mut().expect("a coupled scene grows"), st.flow.as_mut().expect("and flows"));
                    let end = match stage {
                        StageId::Growth => {
                            if flow::FlowStage::stop_asked(io, comm) {
                                // Stopped by a signal: the state to a checkpoint, on the
                                // triangulation a restart builds.
                                self.pipeline.drop_external(&mut self.grains);
                                let b = c.checkpoint_block(self, g, f, true, comm)?;
                                self.write_checkpoint(&io.checkpoint, &io.file, Some(&b), comm)?;
                                ctx.end = Some(EndReason::Interrupted);
                                break;
                            }
                            c.begin(self, g, f, comm)?;
                            Some(None)
                        }
                        StageId::Dem => c.move_grains(self, g, &mut st.dem, comm).map(|_| Some(None))?,
                        StageId::Geometry => {
                            // A rigid scene has no DEM stage: its grains grow in place here.
                            if !c.moves() {
                                c.move_grains(self, g, &mut st.dem, comm)?;
                            }
                            c.geometry(self, g, f, comm).map(|_| Some(None))?
                        }
                        StageId::Flow => Some(c.flow(self, f, comm)?),
                        _ => None,
                    };
                    if let Some(end) = end {
                        if end.is_some() {
                            ctx.end = end;
                        }
                        continue;
                    }
                }
                let end = match stage {
                    StageId::Dem => st.dem.run(self, measure, io, comm)?,
                    StageId::Growth => {
                        st.growth.as_mut().expect("a growth stage").run(self);
                        None
                    }
                    StageId::Flow => st.flow.as_mut().expect("a flow stage").run(self, io, comm)?,
                    StageId::Output => {
                        st.output.run(self, st.flow.as_ref(), st.protocol.due(self.step), &mut ctx, io, comm)?;
                        if let (Some(g), true) = (&st.growth, ctx.series_due) {
                            g.write_row(self, io, comm)?;
                            if let (Some(c), Some(f)) = (&st.coupled, &st.flow) {
                                c.write_row(self, g, f, io, comm)?;
                            }
                        }
                        None
                    }
                    StageId::Progress => {
                        st.progress.run(self, st.flow.as_ref(), &ctx, io, comm, progress);
                        None
                    }
                    StageId::Checkpoint => {
                        let coupled = st.coupled.as_mut().zip(st.growth.as_ref());
                        st.checkpoint.run(self, st.flow.as_mut(), coupled, &ctx, io, comm).map(|_| None)?
                    }
                    StageId::Protocol => {
                        st.protocol.run(self, ctx.row.as_ref());
                        None
                    }
                    StageId::PoreAssembly | StageId::SaturatedFlow => {
                        unreachable!("end-of-run stages")
                    }
                    StageId::Geometry | StageId::Retriangulation => {
                        unreachable!("stages of the coupled step")
                    }
                };
                self.timers.add(stage, t.elapsed().as_secs_f64());
                if let Some(end) = end {
                    ctx.end = Some(end);
                }
            }
            if let Some(end) = ctx.end {
                return Ok(end);
            }
        }
        Ok(EndReason::Finished)
    }

    /// The end of the run: final packing, the end-of-run stages (pore-unit assembly, saturated
    /// flow), `summary.json`.
    #[allow(clippy::too_many_arguments)]
    fn finish(
        &mut self,
        st: &Stages,
        io: &mut RunIo,
        start_step: u64,
        converged: bool,
        end: EndReason,
        migrations_at_start: u64,
        comm: &Comm,
    ) -> Result<RunResult, SimError> {
        let oc = self.case.output.clone();
        let h5_path = io.file.path().to_path_buf();
        let mut files = vec![h5_path.clone(), crate::io::xdmf::sidecar_path(&h5_path)];
        if oc.final_packing {
            let p = io.out.join("packing.txt");
            self.write_packing(&p, comm)?;
            files.push(p);
        }
        if io.checkpoint.exists() {
            files.push(io.checkpoint.clone());
        }
        let mut extra = crate::io::summary::Summary::default();
        if end != EndReason::Interrupted {
            self.end_stages(io, &mut extra, &st.output.last, comm)?;
        }
        if let Some(g) = &st.growth {
            g.summary(self, &mut extra, comm);
        }
        if let Some(fl) = &st.flow {
            summary::pore_summary(&mut extra, &fl.pores.assembly, 0.0, comm);
            fl.summary(&mut extra, comm);
            if let Some(c) = &st.coupled {
                c.summary(fl, &mut extra, comm);
                // The paper's time scales (Eqs. 13-18) of this case, as `swell-hpc info` gives
                // them: the run's place in the regime map of Fig. 5 (`swell-hpc plot`). Costs one
                // saturated solve on the initial packing.
                extra.set("time_scales", timescales::time_scales(&self.case, comm));
            }
            if let Some(c) = &fl.csv {
                files.push(c.clone());
            }
        }
        let f = RunFigures { row: &st.output.last, wall: io.started.elapsed().as_secs_f64(), start_step, converged, end, files: &files };
        let mut summary = self.run_summary(comm, &f, &st.protocol.phase_ends);
        summary.merge(extra);
        summary.set("stages", self.plan().step.iter().chain(&self.plan().end).map(|s| s.name()).collect::<Vec<_>>());
        summary.set("physics", self.physics());
        summary.set("migrations_during_run", comm.sum((self.pipeline.counters.migrations_in - migrations_at_start) as f64) as u64);
        if let Some((checked, drift)) = st.dem.monitor() {
            summary.set("conservation_checked_steps", self.step - f.start_step);
            summary.set("momentum_balance_checked", checked);
            summary.set("max_momentum_drift", drift);
        }
        if let Some(r) = &self.restarted {
            summary.set("restarted_from", r.checkpoint.display().to_string());
        }
        if comm.is_root() {
            let p = io.out.join("summary.json");
            let mut s = summary.clone();
            let mut all: Vec<String> = files.iter().map(|f| f.display().to_string()).collect();
            all.push(p.display().to_string());
            s.set("files", all);
            s.write(&p)?;
        }
        comm.barrier();
        Ok(RunResult { summary, last: *f.row, converged: f.converged, end: f.end })
    }

    /// The end-of-run stages of the plan: the pore-unit assembly of the final packing and the
    /// saturated solve on it, each written to the run file and summarised in `s`. `last` is the
    /// measurement of the final packing, whose porosity the assembly's is checked against.
    fn end_stages(&mut self, io: &mut RunIo, s: &mut crate::io::summary::Summary, last: &SeriesRow, comm: &Comm) -> Result<(), SimError> {
        let plan = self.plan().end;
        let (Some(ps), true) = (self.case.pores.clone(), plan.contains(&StageId::PoreAssembly)) else {
            return Ok(());
        };
        let t = Instant::now();
        let state = self.build_pore_state(&ps, comm)?;
        let a = &state.assembly;
        self.check_porosity(a, last)?;
        let build_s = t.elapsed().as_secs_f64();
        io.file.write_pores(a, ps.write_mesh, comm)?;
        self.timers.add(StageId::PoreAssembly, t.elapsed().as_secs_f64());
        summary::pore_summary(s, a, build_s, comm);
        let Some(fs) = self.case.flow.clone().filter(|_| plan.contains(&StageId::SaturatedFlow)) else {
            return Ok(());
        };
        let t = Instant::now();
        let g = &self.grains;
        let surface = comm.sum((0..g.owned).map(|i| 4.0 * std::f64::consts::PI * g.radius[i] * g.radius[i]).sum());
        let sol = crate::flow::solve_saturated(a, &self.walls.position, surface, &fs, comm)?;
        io.file.write_flow(a, &sol.pressure, &sol.excluded, comm)?;
        self.timers.add(StageId::SaturatedFlow, t.elapsed().as_secs_f64());
        if self.case.forces.is_some_and(|f| f.fluid) {
            let t = Instant::now();
            let totals = Self::saturated_fluid_forces(&state, &sol, comm)?;
            coupled::fluid_force_summary(s, &totals, t.elapsed().as_secs_f64(), comm);
            if let Some(k) = &sol.permeability {
                // Everything but the two reservoirs' push on their open area carries the pressure
                // drop times the section (docs/method.md §12.3).
                let axis = k.axis;
                let walls: f64 = (0..6).map(|w| totals.walls[w][axis]).sum::<f64>() - totals.hull[2 * axis][axis] - totals.hull[2 * axis + 1][axis];
                let carried = totals.grains()[axis] + walls;
                let expected = k.pressure_drop_pa * k.area_m2;
                s.set("fluid_force_balance_n", [carried, expected]);
                s.set("fluid_force_balance_rel", (carried.abs() - expected.abs()).abs() / expected.abs().max(f64::MIN_POSITIVE));
                let c = totals.closure();
                s.set("fluid_force_closure_rel", c.iter().fold(0.0f64, |m, x| m.max(x.abs())) / expected.abs().max(f64::MIN_POSITIVE));
            }
        }
        let n = comm.sum(self.grains.owned as f64);
        let d_mean = 2.0 * comm.sum(self.grains.radius[..self.grains.owned].iter().sum()) / n.max(1.0);
        let phi = a.stats.network_void_volume / a.stats.box_volume;
        summary::flow_summary(s, &sol, fs.solver.method.name(), d_mean, phi);
        Ok(())
    }

    /// The fluid forces of a saturated solve's pressures on the grains and walls (collective).
    fn saturated_fluid_forces(state: &crate::pore::PoreState, sol: &crate::flow::SaturatedFlow, comm: &Comm) -> Result<crate::flow::forces::FluidTotals, SimError> {
        let a = &state.assembly;
        let first = a.units.first().filter(|_| a.owned_units > 0).map_or(0, |u| u.gid);
        let cells = state.cells_of_owned_units().map(|(c, u)| (c, u, sol.pressure[(u - first) as usize], false));
        let ff = crate::flow::forces::on_cells(cells, &state.points, a.ids).map_err(|e| SimError::Setup(e.to_string()))?;
        Ok(crate::flow::forces::FluidTotals::of(&ff, comm))
    }

    /// The DEM's porosity of the measurement `row` (spheres less the lenses of its contact pairs
    /// and the caps of its wall contacts, over the box of the walls) against the porosity of the
    /// assembly's cells, when `row` measured the packing the assembly was built on and all six
    /// walls bound the box (an open wall's box is the grains' extent in the DEM, the wall plane in
    /// the assembly). An error beyond [`crate::pore::check::TOLERANCE`] (docs/method.md §6.9).
    fn check_porosity(&self, a: &crate::pore::Assembly, row: &SeriesRow) -> Result<(), SimError> {
        if row.step != self.step || !(0..6).all(|k| self.walls.is_active(k)) {
            return Ok(());
        }
        let tolerance = crate::pore::check::TOLERANCE;
        let cells = a.checks.porosity_from_cells();
        let rel = (row.porosity - cells).abs();
        if rel <= tolerance {
            return Ok(());
        }
        Err(crate::pore::PoreError::CrossCheck {
            what: "the porosity of the DEM measurement against the porosity of the cells",
            first: row.porosity,
            second: cells,
            rel,
            tolerance,
            hint: format!("the grains' own route gives {:.12e}", a.checks.porosity_from_grains()),
        }
        .into())
    }

    /// The pore-unit assembly of the current packing (collective).
    pub fn build_pores(&self, ps: &crate::case::PoresSection, comm: &Comm) -> Result<crate::pore::Assembly, SimError> {
        Ok(self.build_pore_state(ps, comm)?.assembly)
    }

    /// [`Self::build_pores`] with the rank's points, cells and units kept (collective).
    pub fn build_pore_state(&self, ps: &crate::case::PoresSection, comm: &Comm) -> Result<crate::pore::PoreState, SimError> {
        let owned = coupled::grain_points(self);
        let slabs = self.pipeline.slabs.clone().unwrap_or_else(|| crate::par::slab::Slabs::single(self.case.dem.slab_axis.index()));
        with_halo_hint(ps, |ps| crate::pore::PoreState::build(&owned, &self.walls.position, &slabs, ps, comm))
    }

    /// Moves the protocol to its next phase (restoring the grains' friction after a compaction
    /// with a reduced one).
    fn advance_phase(&mut self) {
        self.phase = match (self.phase, &self.case.protocol.procedure) {
            (Phase::Compacting, ProtocolSpec::Compaction { compaction_friction_deg: Some(_), .. }) => {
                self.params.set_grain_friction(self.case.grain_friction());
                self.pipeline.invalidate();
                Phase::Restoring
            }
            _ => Phase::Done,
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
        let w = &self.walls.position;
        packing_txt::write(path, &pos, &rad, (w.lo(), w.hi()))
    }
}

/// The stage objects of one run (each with its own state; the physical state is the
/// [`Simulation`]'s).
pub struct Stages {
    dem: DemStage,
    growth: Option<growth::GrowthStage>,
    flow: Option<flow::FlowStage>,
    coupled: Option<coupled::CoupledStage>,
    output: OutputStage,
    progress: ProgressStage,
    checkpoint: CheckpointStage,
    protocol: ProtocolStage,
}

/// The keys whose values differ between two canonical JSON texts of
/// [`Case::physics_fingerprint`], as `key = theirs there, ours here` (the first few).
fn differences(theirs: &str, ours: &str) -> String {
    fn flatten(prefix: &str, v: &serde_json::Value, out: &mut std::collections::BTreeMap<String, String>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    flatten(&if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") }, x, out);
                }
            }
            x => {
                out.insert(prefix.to_string(), x.to_string());
            }
        }
    }
    let parse = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap_or(serde_json::Value::Null);
    let (mut a, mut b) = (Default::default(), Default::default());
    flatten("", &parse(theirs), &mut a);
    flatten("", &parse(ours), &mut b);
    let keys: std::collections::BTreeSet<&String> = a.keys().chain(b.keys()).collect();
    let none = "(absent)".to_string();
    let diff: Vec<String> = keys
        .into_iter()
        .filter(|k| a.get(*k) != b.get(*k))
        .map(|k| format!("`{k}` = {} in the checkpoint, {} here", a.get(k).unwrap_or(&none), b.get(k).unwrap_or(&none)))
        .collect();
    match diff.len() {
        0 => "the physics keys differ".into(),
        n if n > 6 => format!("{} and {} more", diff[..6].join("; "), n - 6),
        _ => diff.join("; "),
    }
}

/// This rank's contiguous block of `len` grains in id order.
fn block(len: usize, comm: &Comm) -> std::ops::Range<usize> {
    let (r, n) = (comm.rank(), comm.size());
    r * len / n..(r + 1) * len / n
}

/// Keeps this rank's contiguous block of a population that every rank built in full.
fn keep_block(mut g: Grains, comm: &Comm) -> Grains {
    let len = g.len();
    if comm.size() == 1 {
        return g;
    }
    let ab = block(len, comm);
    let keep: Vec<bool> = (0..len).map(|k| ab.contains(&k)).collect();
    g.retain_owned(&keep);
    g
}

/// Servo settings of the case's protocol.
fn servo_settings(case: &Case) -> ServoSettings {
    match case.protocol.procedure {
        ProtocolSpec::Compaction { servo_gain, max_wall_speed, .. } | ProtocolSpec::Dynamics { servo_gain, max_wall_speed } => {
            ServoSettings { gain: servo_gain, max_speed: max_wall_speed }
        }
    }
}
