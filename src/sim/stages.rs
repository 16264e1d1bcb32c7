//! The stages of the time loop other than the protocol: each a small struct with its own state
//! (schedules, scratch, the last measurement), run by [`super::Simulation::run_loop`] in order.

use super::flow::FlowStage;
use super::measure::{balance, measure, Balance};
use super::{EndReason, Progress, RunIo, SeriesRow, SimError, Simulation};
use crate::dem::Walls;
use crate::par::Comm;
use nalgebra::Vector3;
use std::time::Instant;

/// What one pass of the loop hands from stage to stage.
#[derive(Debug, Clone, Default)]
pub struct StepCtx {
    /// This step's measurement, if a stage needed one.
    pub row: Option<SeriesRow>,
    /// Whether this step writes a time-series row.
    pub series_due: bool,
    /// The end of the run, when a stage asked for it (the pass still runs its other stages).
    pub end: Option<EndReason>,
}

/// A fault injected for testing failure handling: `SWELL_HPC_FAULT=RANK:STEP` makes that rank fail
/// alone at that step, as a rank that hit a bad file or a non-finite force would.
fn injected_fault(comm: &Comm) -> Option<u64> {
    let v = std::env::var("SWELL_HPC_FAULT").ok()?;
    let (r, s) = v.split_once(':')?;
    (r.trim().parse::<usize>().ok()? == comm.rank()).then(|| s.trim().parse().ok()).flatten()
}

/// The DEM stage: one step of the grains (stage 1 of the paper's Fig. 2), with the stop request of
/// a signal, the fault injection of the tests and the conservation monitor.
pub struct DemStage {
    fault_step: Option<u64>,
    monitor: Option<ConservationMonitor>,
}

impl DemStage {
    pub fn new(sim: &Simulation, comm: &Comm) -> Result<Self, SimError> {
        let monitor = if sim.case.run.conservation_check { Some(ConservationMonitor::new(sim, comm)?) } else { None };
        Ok(Self { fault_step: injected_fault(comm), monitor })
    }

    /// Steps the grains once; `record` asks for the per-grain sums a measurement of the new state
    /// needs. Ends the run (after a checkpoint) when a signal asked for it.
    pub fn run(&mut self, sim: &mut Simulation, record: bool, io: &mut RunIo, comm: &Comm) -> Result<Option<EndReason>, SimError> {
        let stop_asked = io.stop.as_ref().is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed));
        if self.step_inner(sim, record, stop_asked, comm)? {
            sim.write_checkpoint(&io.checkpoint, &io.file, None, comm)?;
            return Ok(Some(EndReason::Interrupted));
        }
        Ok(None)
    }

    /// One step inside a coupled interval (a stop request is taken at the interval's start).
    pub fn step(&mut self, sim: &mut Simulation, record: bool, comm: &Comm) -> Result<(), SimError> {
        self.step_inner(sim, record, false, comm).map(|_| ())
    }

    /// One step; whether a stop was asked for on any rank (then nothing else is checked).
    fn step_inner(&mut self, sim: &mut Simulation, record: bool, stop_asked: bool, comm: &Comm) -> Result<bool, SimError> {
        sim.pipeline.record_per_grain = record;
        let step = sim.step;
        let rep = sim
            .pipeline
            .step_flagged(&mut sim.grains, &mut sim.contacts, &mut sim.walls, &sim.params, comm, stop_asked)
            .map_err(|source| SimError::DemStep { step, source })?;
        sim.time += sim.params.dt;
        if rep.stop {
            return Ok(true);
        }
        if self.fault_step == Some(sim.step) {
            return Err(SimError::InjectedFault { rank: comm.rank(), step: sim.step });
        }
        if let Some(m) = self.monitor.as_mut() {
            m.check(sim, comm)?;
        }
        Ok(false)
    }

    /// The monitor's figures for `summary.json`.
    pub fn monitor(&self) -> Option<(bool, f64)> {
        self.monitor.as_ref().map(|m| (m.momentum_checked, m.max_drift))
    }
}

/// The output stage: a time-series row every `output.timeseries_every` steps and a snapshot every
/// `output.snapshot_every` steps. It also takes the measurement of any step another stage needs.
pub struct OutputStage {
    every: u64,
    /// A coupled scene advances several steps per pass: a row is due at the first pass past each
    /// multiple of `every` (and counts as written at the step it was).
    pub coupled: bool,
    row_step: u64,
    snapshot_every: u64,
    flow_snapshot_every: u64,
    flow_snapshot_saturation: f64,
    /// Step and bed saturation of the last flow snapshot.
    flow_snap: (u64, f64),
    /// Whether the run steps the grains (its DEM rows and snapshots follow the steps).
    dem: bool,
    /// The latest measurement.
    pub last: SeriesRow,
}

impl OutputStage {
    pub fn new(sim: &Simulation) -> Self {
        let o = &sim.case.output;
        Self {
            every: o.timeseries_every,
            snapshot_every: o.snapshot_every,
            flow_snapshot_every: o.flow_snapshot_every,
            flow_snapshot_saturation: o.flow_snapshot_saturation,
            flow_snap: (sim.step, f64::NAN),
            dem: sim.case.run.max_steps > 0,
            coupled: false,
            row_step: sim.step,
            last: SeriesRow::default(),
        }
    }

    /// The initial flow row and per-unit snapshot.
    pub fn start_flow(&mut self, sim: &Simulation, f: &FlowStage, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        f.write_row(sim, io, comm)?;
        self.flow_snapshot(sim, f, io, comm)
    }

    /// A flow snapshot now, with a grain snapshot of the same step unless one was written.
    fn flow_snapshot(&mut self, sim: &Simulation, f: &FlowStage, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        f.write_snapshot(sim, io, comm)?;
        self.flow_snap = (sim.step, f.figures(comm).saturation);
        if io.file.snapshots().last().map(|s| s.step) != Some(sim.step) {
            io.file.write_snapshot(&sim.grains, sim.step, sim.time, comm)?;
        }
        Ok(())
    }

    /// Whether a flow snapshot is due at `step` with bed saturation `sw`: the step crossed a
    /// multiple of `flow_snapshot_every`, or the saturation moved by `flow_snapshot_saturation`.
    /// A restarted run measures the saturation from its first step on.
    fn flow_snapshot_due(&mut self, step: u64, sw: impl FnOnce() -> f64) -> bool {
        let (last, s0) = self.flow_snap;
        let every = self.flow_snapshot_every;
        if every > 0 && step > last && step / every > last / every {
            return true;
        }
        if self.flow_snapshot_saturation > 0.0 && step > last {
            let s = sw();
            if s0.is_nan() {
                self.flow_snap.1 = s;
            }
            return (s - self.flow_snap.1).abs() >= self.flow_snapshot_saturation;
        }
        false
    }

    /// Whether `step` writes a time-series row.
    pub fn series_due(&self, step: u64) -> bool {
        if self.coupled {
            step == self.row_step || step / self.every > self.row_step / self.every
        } else {
            step % self.every == 0
        }
    }

    /// The initial state: its measurement, row and snapshot.
    pub fn start(&mut self, sim: &Simulation, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        self.last = measure(sim, comm)?.row;
        io.file.append_row(SeriesRow::GROUP, &self.last.columns(), comm)?;
        io.file.write_snapshot(&sim.grains, sim.step, sim.time, comm)?;
        Ok(())
    }

    /// Measures the step if `measure_due` or a row is due, and writes what is due.
    pub fn run(
        &mut self,
        sim: &Simulation,
        flow: Option<&FlowStage>,
        measure_due: bool,
        ctx: &mut StepCtx,
        io: &mut RunIo,
        comm: &Comm,
    ) -> Result<(), SimError> {
        ctx.series_due = self.series_due(sim.step);
        if ctx.series_due {
            self.row_step = sim.step;
        }
        if let Some(f) = flow {
            if ctx.series_due {
                f.write_row(sim, io, comm)?;
            }
            if ctx.end.is_none() && self.flow_snapshot_due(sim.step, || f.figures(comm).saturation) {
                self.flow_snapshot(sim, f, io, comm)?;
            }
        }
        if !self.dem {
            return Ok(());
        }
        if ctx.series_due || measure_due {
            self.last = measure(sim, comm)?.row;
            ctx.row = Some(self.last);
        }
        if ctx.series_due {
            io.file.append_row(SeriesRow::GROUP, &self.last.columns(), comm)?;
        }
        if self.snapshot_every > 0 && sim.step % self.snapshot_every == 0 {
            io.file.write_snapshot(&sim.grains, sim.step, sim.time, comm)?;
        }
        Ok(())
    }

    /// The end state, unless this step's row and snapshot were already written. An interrupted
    /// run stops at its checkpoint (so that a restart continues the same file) and keeps the last
    /// measurement, since the step it stopped at recorded no per-grain sums.
    pub fn finish(&mut self, sim: &Simulation, flow: Option<&FlowStage>, end: EndReason, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        if end == EndReason::Interrupted {
            return Ok(());
        }
        if let Some(f) = flow {
            if !self.series_due(sim.step) {
                f.write_row(sim, io, comm)?;
            }
            if self.flow_snap.0 != sim.step || sim.step == 0 {
                self.flow_snapshot(sim, f, io, comm)?;
            }
        }
        if !self.dem {
            // A rigid scene measured its packing at the start; nothing moved since.
            if self.last.step == 0 && self.last.time == 0.0 {
                self.last.step = sim.step;
                self.last.time = sim.time;
            }
            return Ok(());
        }
        self.last = measure(sim, comm)?.row;
        if !self.series_due(sim.step) {
            io.file.append_row(SeriesRow::GROUP, &self.last.columns(), comm)?;
        }
        if io.file.snapshots().last().map(|s| s.step) != Some(sim.step) {
            io.file.write_snapshot(&sim.grains, sim.step, sim.time, comm)?;
        }
        Ok(())
    }
}

/// The progress stage: a line on rank 0 at the first time-series row after each
/// `output.progress_interval_s`.
pub struct ProgressStage {
    interval: f64,
    last_print: f64,
    start_step: u64,
}

impl ProgressStage {
    pub fn new(sim: &Simulation) -> Self {
        Self { interval: sim.case.output.progress_interval_s, last_print: f64::NEG_INFINITY, start_step: sim.step }
    }

    pub fn run(&mut self, sim: &Simulation, flow: Option<&FlowStage>, ctx: &StepCtx, io: &RunIo, comm: &Comm, progress: &mut dyn FnMut(&Progress)) {
        let row = ctx.row.unwrap_or_default();
        if !ctx.series_due || (ctx.row.is_none() && flow.is_none()) {
            return;
        }
        let flow_figures = flow.map(|f| (f.figures(comm).saturation, f.last.dt));
        // The share of the initial pore water the grains took (a run that swells from the pores).
        let water_used = flow.and_then(|f| f.water_used(comm));
        let elapsed = io.started.elapsed().as_secs_f64();
        if !comm.is_root() || elapsed - self.last_print < self.interval {
            return;
        }
        self.last_print = elapsed;
        let done = (sim.step - self.start_step) as f64;
        let rate = done / elapsed.max(1e-9);
        let (max_steps, end_time) = (sim.case.run.max_steps, sim.case.run.end_time.unwrap_or(f64::INFINITY));
        let left_steps = if flow.is_some() { f64::INFINITY } else { max_steps.saturating_sub(sim.step) as f64 };
        let eta = match flow_figures {
            // A flow run: by simulated time, at the rate of simulated time so far; one that swells
            // from the pores ends when the water is used up, so also by the water used (linear, so
            // optimistic as f_w falls).
            Some(_) => {
                let by_time = (end_time - sim.time) / (sim.time / elapsed.max(1e-9));
                water_used.filter(|&u| u > 0.0).map_or(by_time, |u| by_time.min(elapsed * (1.0 - u).max(0.0) / u))
            }
            None => left_steps.min(if end_time.is_finite() { (end_time - sim.time) / sim.params.dt } else { f64::INFINITY }) / rate,
        };
        progress(&Progress {
            step: sim.step,
            time: sim.time,
            porosity: row.porosity,
            unbalanced: row.unbalanced,
            phase: sim.phase,
            flow: flow_figures,
            water_used,
            elapsed,
            eta: eta.is_finite().then_some(eta),
        });
    }
}

/// The first time of the schedule next, next + dt, next + 2 dt, ... \[s\] after `time`, summed
/// step by step; infinite once dt is below the round-off of the sum. The run's schedule starts at
/// dt and advances by this, so a run restarted at `time` keeps the straight run's schedule (a
/// restart's own time plus dt would shift every later checkpoint).
fn first_after(mut next: f64, dt: f64, time: f64) -> f64 {
    while next <= time {
        let n = next + dt;
        if !(n > next) {
            return f64::INFINITY;
        }
        next = n;
    }
    next
}

/// The checkpoint stage: when checkpoints are due, by steps and simulated time (the same decision
/// on every rank) or by rank 0's wall clock at a time-series row (shared through a reduction).
pub struct CheckpointStage {
    every_steps: u64,
    sim_interval: Option<f64>,
    wall_interval_s: f64,
    next_time: f64,
    last_wall: Instant,
    /// The step of the last pass (a coupled pass takes several DEM steps).
    last_step: u64,
}

impl CheckpointStage {
    pub fn new(sim: &Simulation) -> Self {
        let c = &sim.case.checkpoint;
        Self {
            every_steps: c.every_steps,
            sim_interval: c.sim_interval,
            wall_interval_s: c.wall_interval_s,
            next_time: c.sim_interval.map_or(f64::INFINITY, |dt| first_after(dt, dt, sim.time)),
            last_wall: Instant::now(),
            last_step: sim.step,
        }
    }

    /// Writes a checkpoint if one is due after this pass (collective when a row is due), with
    /// the flow's state if the run has a flow stage, and the coupled step's if it has one.
    pub fn run(
        &mut self,
        sim: &mut Simulation,
        flow: Option<&mut FlowStage>,
        coupled: Option<(&mut super::coupled::CoupledStage, &super::growth::GrowthStage)>,
        ctx: &StepCtx,
        io: &mut RunIo,
        comm: &Comm,
    ) -> Result<(), SimError> {
        let (due, scheduled) = self.due(sim.step, sim.time, ctx.series_due, comm);
        if !due {
            return Ok(());
        }
        // At a checkpoint of the case's schedule (steps, simulated time) the flow's solves start
        // a new AMG setup, as a run restarted there does: the restart then continues bit for bit.
        // A checkpoint by wall-clock time keeps the setup, so that the run's result does not
        // depend on the machine's speed; a restart from it agrees to the solver's tolerance. A
        // coupled run's checkpoint holds its state on the triangulation a restart builds (the
        // run moves onto it at a scheduled checkpoint, see `CoupledStage::checkpoint_block`).
        if scheduled {
            // The fluid forces held over the last interval out of the stored forces: a restart
            // has none (the next interval sets new ones in both).
            sim.pipeline.drop_external(&mut sim.grains);
        }
        let sim = &*sim;
        let block = match (flow, coupled) {
            (Some(f), Some((c, g))) => Some(c.checkpoint_block(sim, g, f, scheduled, comm)?),
            (Some(f), None) => {
                let b = f.checkpoint_block(comm);
                if scheduled {
                    f.checkpoint_written();
                }
                Some(b)
            }
            (None, _) => None,
        };
        sim.write_checkpoint(&io.checkpoint, &io.file, block.as_ref(), comm)?;
        Ok(())
    }

    /// Whether a checkpoint is due, and whether by the case's schedule (not only by wall time).
    fn due(&mut self, step: u64, time: f64, series_row: bool, comm: &Comm) -> (bool, bool) {
        let crossed = |every: u64| every > 0 && step / every > self.last_step / every;
        let scheduled = crossed(self.every_steps) || time >= self.next_time;
        self.last_step = step;
        let mut due = scheduled;
        if series_row && self.wall_interval_s > 0.0 {
            let mine = comm.is_root() && self.last_wall.elapsed().as_secs_f64() >= self.wall_interval_s;
            due |= comm.max_u64(mine as u64) == 1;
        }
        if due {
            self.last_wall = Instant::now();
            if let Some(dt) = self.sim_interval {
                // The case refuses intervals shorter than the time step, so this adds dt once or
                // twice.
                self.next_time = first_after(self.next_time, dt, time);
            }
        }
        (due, scheduled)
    }
}

/// The conservation check of `run.conservation_check`, every step: the grain count, and the momentum
/// balance P(t) - P(0) = integral of (wall forces + M g) dt, the wall forces taken with the trapezoid
/// rule, as velocity Verlet applies them, gravity on the mass of the step (growing grains gain mass
/// between steps, with their momentum kept). The balance holds to round-off when every force on the
/// grains is a pair force, a wall's normal force or gravity: so it is checked only with frictionless
/// walls (or none) and without local damping, which is not a pair force.
struct ConservationMonitor {
    reference: Balance,
    momentum_checked: bool,
    prev_push: Vector3<f64>,
    impulse: Vector3<f64>,
    max_drift: f64,
}

impl ConservationMonitor {
    /// Relative momentum-balance error that stops the run: far above the round-off of many steps
    /// (seen: 3e-14 after 5000 steps), far below any real leak.
    const MAX_DRIFT: f64 = 1e-10;

    fn new(sim: &Simulation, comm: &Comm) -> Result<Self, SimError> {
        let frictionless = sim.params.wall_pair.iter().all(|p| p.friction == 0.0) || (0..6).all(|k| !sim.walls.is_active(k));
        Ok(Self {
            reference: balance(sim, comm),
            momentum_checked: frictionless && sim.params.local_damping == 0.0,
            prev_push: Self::wall_push(&sim.walls),
            impulse: Vector3::zeros(),
            max_drift: 0.0,
        })
    }

    /// Total force of the walls on the grains \[N\].
    fn wall_push(w: &Walls) -> Vector3<f64> {
        (0..6).map(|k| w.inward(k) * w.force[k]).sum()
    }

    fn check(&mut self, sim: &Simulation, comm: &Comm) -> Result<(), SimError> {
        let m = balance(sim, comm);
        let r0 = &self.reference;
        if m.grains != r0.grains {
            return Err(SimError::Conservation { step: sim.step, what: format!("{} grains, started with {}", m.grains, r0.grains) });
        }
        if self.momentum_checked {
            let dt = sim.params.dt;
            let now = Self::wall_push(&sim.walls);
            self.impulse += (self.prev_push + now) * (0.5 * dt) + sim.params.gravity * (m.total_mass * dt);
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

#[cfg(test)]
mod tests {
    use super::first_after;

    #[test]
    fn a_restart_keeps_the_checkpoint_schedule() {
        // The straight run's schedule, summed step by step.
        let dt = 0.0005;
        let mut t = dt;
        let mut grid = Vec::new();
        while t < 0.003 {
            grid.push(t);
            t += dt;
        }
        // Restarted between two, at one and at the start: the next of the grid.
        assert_eq!(first_after(dt, dt, 0.0012462), grid[2]);
        assert_eq!(first_after(dt, dt, grid[3]), grid[4]);
        assert_eq!(first_after(dt, dt, 0.0), dt);
    }
}
