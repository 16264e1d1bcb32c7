//! The two-phase flow stages of the time loop (stage 3 of the paper's Fig. 2): the pore-unit
//! assembly built once at the start of the run, then the dynamic IMPES step of every pass, or the
//! quasi-static drainage in one pass. The stage owns the pore state and the flow state; its output
//! (a time-series row, the per-unit fields, the pc-S curve) goes through the run file.

use super::{EndReason, RunIo, SimError, Simulation};
use crate::case::{FlowModel, FlowSection};
use crate::flow::dynamic::StepReport;
use crate::flow::quasi_static::{self, Drainage};
use crate::flow::{DynamicFlow, FlowNetwork, Sources, TwoPhase, UnitPhase};
use crate::io::h5::{Cell, UnitColumn};
use crate::io::summary::Summary;
use crate::par::Comm;
use crate::pore::PoreState;
use std::time::Instant;

/// The flow model's state.
pub enum Model {
    Dynamic(Box<DynamicFlow>),
    QuasiStatic { tp: Box<TwoPhase>, result: Option<Drainage> },
}

/// The flow stage and its state.
pub struct FlowStage {
    pub pores: PoreState,
    pub model: Model,
    settings: FlowSection,
    /// Wall-clock seconds of the flow steps, and their number.
    pub step_seconds: f64,
    /// The last step's report.
    pub last: StepReport,
    /// Smallest, largest and summed accepted step [s].
    dt_range: (f64, f64, f64),
    /// Smallest and largest saturation of any unit seen.
    s_range: (f64, f64),
    /// Mean grain radius [m] (for the dimensionless capillary pressure).
    mean_radius: f64,
    /// Saturation at the last pass and the time of the last change above the steady rate.
    sw_last: f64,
    pub csv: Option<std::path::PathBuf>,
    /// Largest difference of the water in the cells against the water in the units, relative to
    /// the void volume, over the run's passes (docs/method.md §9.7).
    water_in_cells_max: f64,
}

/// The group of the flow time series in the run file.
pub const SERIES: &str = "flow_series";

/// Puts the state of a checkpoint's flow block `b` into the freshly built dynamic model `d`:
/// per-unit state by global id, counters and clock, and the water book (rank 0 takes the sums,
/// which were reduced when written). Collective.
fn restore(d: &mut DynamicFlow, b: &crate::io::checkpoint::FlowBlock, comm: &Comm) -> Result<(), String> {
    let net = &d.tp.net;
    if net.units.iter().any(|u| u.gid >= b.units) {
        return Err(format!("checkpoint holds {} pore units; this assembly has others (another packing?)", b.units));
    }
    // Only the rows of this rank's units and halo (a contiguous range of ids along the slabs).
    let lo = net.units.iter().map(|u| u.gid as usize).min().unwrap_or(0);
    let hi = net.units.iter().map(|u| u.gid as usize + 1).max().unwrap_or(0);
    let field = |n: &str| b.field_rows(n, lo..hi).ok_or_else(|| format!("checkpoint flow block without `{n}` rows {lo}..{hi}"));
    let (p, s, w, ph) = (field("pressure")?, field("saturation")?, field("water")?, field("phase")?);
    let st = &mut d.tp.state;
    for (i, u) in net.units.iter().enumerate() {
        let g = u.gid as usize - lo;
        st.pressure[i] = p[g];
        st.saturation[i] = s[g];
        st.water[i] = w[g];
        st.phase[i] = UnitPhase::from_code(ph[g] as u8).ok_or("bad phase code")?;
    }
    let sc = |n: &str| b.scalar(n).ok_or_else(|| format!("checkpoint flow block without `{n}`"));
    d.time = sc("time")?;
    d.dt = sc("dt")?;
    d.steps = sc("steps")? as u64;
    d.rejected = sc("rejected")? as u64;
    // Checkpoints before the causes were counted lack them: zero.
    for (c, n) in d.rejected_by.iter_mut().zip(crate::flow::dynamic::RejectCause::NAMES) {
        *c = b.scalar(&format!("rejected_{n}")).unwrap_or(0.0) as u64;
    }
    d.invasions = sc("invasions")? as u64;
    d.fills = sc("fills")? as u64;
    d.drains = sc("drains")? as u64;
    d.picard_iterations = sc("picard_iterations")? as u64;
    d.failed_solves = sc("failed_solves")? as u64;
    d.desaturated_held = b.scalar("desaturated_held").unwrap_or(0.0) as u64;
    d.book.initial = sc("initial_water")?;
    d.book.max_error = sc("max_error")?;
    let names = ["out_x_min", "out_x_max", "out_y_min", "out_y_max", "out_z_min", "out_z_max"];
    let get = |n: &str| {
        if comm.is_root() {
            b.sum(n).unwrap_or_default()
        } else {
            crate::par::ExactSum::new()
        }
    };
    for (k, n) in names.iter().enumerate() {
        d.book.out[k] = get(n);
    }
    d.book.truncated_removed = get("truncated_removed");
    d.book.truncated_added = get("truncated_added");
    d.book.absorbed = get("absorbed");
    // Checkpoints before the causes were booked lack them: zero.
    for (k, nm) in crate::flow::Truncation::NAMES.iter().enumerate() {
        d.book.by_cause[k] = get(&format!("truncated_{nm}"));
    }
    Ok(())
}

/// The water in the cells of this rank's owned units against the water in those units
/// ([`crate::flow::water_in_cells`]); the relative difference, or the error as a conservation
/// failure of step `step` (collective).
fn check_water_in_cells(pores: &PoreState, tp: &TwoPhase, step: u64, comm: &Comm) -> Result<f64, SimError> {
    let net = &tp.net;
    let st = &tp.state;
    let cells = pores.cells_of_owned_units().filter_map(|(c, g)| net.local(g).filter(|&i| i < net.n_owned()).map(|i| (c.void_volume, st.saturation[i])));
    crate::flow::water_in_cells(cells, &st.water[..net.n_owned()], comm).map_err(|e| SimError::Conservation { step, what: e.to_string() })
}

impl FlowStage {
    /// Builds the pore-unit assembly of the current packing and the initial flow state, and writes
    /// the assembly to the run file (collective).
    pub fn new(sim: &Simulation, io: &mut RunIo, comm: &Comm) -> Result<Self, SimError> {
        let ps = sim.case.pores.clone().expect("a flow model needs [pores] (validated)");
        let f = sim.case.flow.clone().expect("a flow stage has [flow]");
        let pores = sim.build_pore_state(&ps, comm)?;
        let g = &sim.grains;
        io.file.write_pores(&pores.assembly, ps.write_mesh, comm)?;
        let net = FlowNetwork::new(&pores.assembly, comm);
        let model = match f.model {
            FlowModel::Dynamic => Model::Dynamic(Box::new(DynamicFlow::new(net, &f, ps.surface_tension, comm)?)),
            FlowModel::QuasiStatic => Model::QuasiStatic { tp: Box::new(TwoPhase::new(net, &f, ps.surface_tension, comm)?), result: None },
            FlowModel::Saturated => unreachable!("the saturated model is an end-of-run stage"),
        };
        // Plain drainage needs air to enter at the start; a swelling bed raises the suction itself.
        if !sim.coupled() && sim.restarted.is_none() {
            let tp = match &model {
                Model::Dynamic(d) => &d.tp,
                Model::QuasiStatic { tp, .. } => tp,
            };
            tp.require_air_entry(f.initial_pc)?;
        }
        let n = comm.sum(g.owned as f64);
        let mean_radius = comm.sum(g.radius[..g.owned].iter().sum()) / n.max(1.0);
        let mut model = model;
        if let (Some(b), Model::Dynamic(d)) = (sim.restarted.as_ref().and_then(|r| r.flow.as_ref()), &mut model) {
            restore(d, b, comm).map_err(|what| crate::io::IoError::file(&sim.restarted.as_ref().expect("restarted").checkpoint, what))?;
        }
        let mut st = Self {
            pores,
            model,
            settings: f,
            step_seconds: 0.0,
            last: StepReport::default(),
            dt_range: (f64::INFINITY, 0.0, 0.0),
            s_range: (f64::INFINITY, f64::NEG_INFINITY),
            mean_radius,
            sw_last: f64::NAN,
            csv: None,
            water_in_cells_max: 0.0,
        };
        if let Some(b) = sim.restarted.as_ref().and_then(|r| r.flow.as_ref()) {
            let g = |n: &str, d: f64| b.scalar(n).unwrap_or(d);
            st.step_seconds = g("step_seconds", 0.0);
            st.dt_range = (g("dt_min", f64::INFINITY), g("dt_max", 0.0), g("dt_sum", 0.0));
            st.s_range = (g("s_min", f64::INFINITY), g("s_max", f64::NEG_INFINITY));
            st.sw_last = g("sw_last", f64::NAN);
            st.water_in_cells_max = g("water_in_cells_max", 0.0);
        }
        st.track_saturation_range(comm);
        Ok(st)
    }

    /// The two-phase setting of either model.
    fn tp(&self) -> &TwoPhase {
        match &self.model {
            Model::Dynamic(d) => &d.tp,
            Model::QuasiStatic { tp, .. } => tp,
        }
    }

    fn track_saturation_range(&mut self, comm: &Comm) {
        let tp = self.tp();
        let n = tp.net.n_owned();
        let mut r = [f64::INFINITY, f64::NEG_INFINITY];
        for i in 0..n {
            if tp.role[i] != crate::flow::Role::Closed {
                r[0] = r[0].min(tp.state.saturation[i]);
                r[1] = r[1].max(tp.state.saturation[i]);
            }
        }
        let mut m = [-r[0], r[1]];
        comm.max_in_place(&mut m);
        self.s_range = (self.s_range.0.min(-m[0]), self.s_range.1.max(m[1]));
    }

    /// The flow's state for a checkpoint: per-unit fields of the owned units, counters, and the
    /// water book's sums reduced over ranks (collective).
    pub fn checkpoint_block(&self, comm: &Comm) -> crate::io::checkpoint::FlowBlock {
        let d = match &self.model {
            Model::Dynamic(d) => Some(&**d),
            Model::QuasiStatic { .. } => None,
        };
        self.block_of(&self.pores.assembly, self.tp(), d, comm)
    }

    /// [`Self::checkpoint_block`] with the per-unit state of `tp` on the units of `a` and the
    /// clock, counters and water book of `d` (a copy of the run's flow moved onto other units, for
    /// the coupled step's checkpoints), this stage's own figures (collective).
    pub fn block_of(&self, a: &crate::pore::Assembly, tp: &TwoPhase, d: Option<&DynamicFlow>, comm: &Comm) -> crate::io::checkpoint::FlowBlock {
        let n = tp.net.n_owned();
        let st = &tp.state;
        let mut b = crate::io::checkpoint::FlowBlock {
            units: a.total_units,
            rows: a.owned_unit_rows(),
            fields: vec![
                ("pressure".into(), st.pressure[..n].to_vec()),
                ("saturation".into(), st.saturation[..n].to_vec()),
                ("water".into(), st.water[..n].to_vec()),
                ("phase".into(), st.phase[..n].iter().map(|p| p.code() as f64).collect()),
            ],
            ..Default::default()
        };
        b.scalars = vec![
            ("step_seconds".into(), self.step_seconds),
            ("dt_min".into(), self.dt_range.0),
            ("dt_max".into(), self.dt_range.1),
            ("dt_sum".into(), self.dt_range.2),
            ("s_min".into(), self.s_range.0),
            ("s_max".into(), self.s_range.1),
            ("sw_last".into(), self.sw_last),
            ("water_in_cells_max".into(), self.water_in_cells_max),
        ];
        if let Some(d) = d {
            b.scalars.extend([
                ("time".into(), d.time),
                ("dt".into(), d.dt),
                ("steps".into(), d.steps as f64),
                ("rejected".into(), d.rejected as f64),
                ("invasions".into(), d.invasions as f64),
                ("fills".into(), d.fills as f64),
                ("drains".into(), d.drains as f64),
                ("picard_iterations".into(), d.picard_iterations as f64),
                ("failed_solves".into(), d.failed_solves as f64),
                ("desaturated_held".into(), d.desaturated_held as f64),
                ("initial_water".into(), d.book.initial),
                ("max_error".into(), d.book.max_error),
            ]);
            let names = crate::flow::dynamic::RejectCause::NAMES;
            b.scalars.extend(names.iter().zip(d.rejected_by).map(|(n, c)| (format!("rejected_{n}"), c as f64)));
            let bk = &d.book;
            let mut sums: Vec<crate::par::ExactSum> = bk.out.to_vec();
            sums.extend([bk.truncated_removed.clone(), bk.truncated_added.clone(), bk.absorbed.clone()]);
            comm.sum_exact(&mut sums);
            let names = ["out_x_min", "out_x_max", "out_y_min", "out_y_max", "out_z_min", "out_z_max", "truncated_removed", "truncated_added", "absorbed"];
            b.sums = names.iter().zip(&sums).map(|(nm, s)| (nm.to_string(), s.to_limbs().to_vec())).collect();
            let mut causes = bk.by_cause.to_vec();
            comm.sum_exact(&mut causes);
            b.sums.extend(crate::flow::Truncation::NAMES.iter().zip(&causes).map(|(nm, s)| (format!("truncated_{nm}"), s.to_limbs().to_vec())));
        }
        b
    }

    /// After a checkpoint: the solves start a new AMG setup, as a run restarted from it does.
    pub fn checkpoint_written(&mut self) {
        if let Model::Dynamic(d) = &mut self.model {
            d.drop_solver_setup();
        }
    }

    /// The coupled step's flow (docs/method.md §10.3): dynamic steps with the sources `src` (rates
    /// per local unit) until the flow's clock reaches `until` \[s\], each as long as its step control
    /// allows and none beyond `until`; the water balance is verified after each (collective).
    pub fn integrate_to(&mut self, sim: &Simulation, src: &Sources, until: f64, comm: &Comm) -> Result<u32, SimError> {
        let t0 = Instant::now();
        let Model::Dynamic(d) = &mut self.model else { unreachable!("the coupled step runs the dynamic model (validated)") };
        let mut steps = 0u32;
        while d.time < until - 1e-12 * until.abs().max(1e-30) {
            // The last steps split what is left evenly rather than leave a sliver of time.
            let rest = until - d.time;
            d.dt = if d.dt >= 0.999 * rest {
                rest
            } else if d.dt > 0.5 * rest {
                0.5 * rest
            } else {
                d.dt.max(d.settings.min_time_step.min(rest))
            };
            let rep = d.step(src, comm)?;
            d.check_finite(comm)?;
            d.verify_balance(comm).map_err(|e| SimError::Conservation { step: sim.step, what: e.to_string() })?;
            self.dt_range = (self.dt_range.0.min(rep.dt), self.dt_range.1.max(rep.dt), self.dt_range.2 + rep.dt);
            self.last = rep;
            steps += 1;
        }
        // The clock lands on the interval's end (the last step was cut to it).
        d.time = until;
        self.step_seconds += t0.elapsed().as_secs_f64();
        self.track_saturation_range(comm);
        Ok(steps)
    }

    /// The dynamic model's step cap (`flow.dynamic.max_steps`).
    pub fn settings_max_steps(&self) -> u64 {
        self.settings.dynamic.max_steps
    }

    /// The share of the initial pore water that the grains took [-]; `None` unless the dynamic
    /// model runs with grains that took some (collective: every rank calls it alike).
    pub fn water_used(&self, comm: &Comm) -> Option<f64> {
        let Model::Dynamic(d) = &self.model else { return None };
        let [_, _, absorbed] = d.book.other_totals(comm);
        (absorbed > 0.0 && d.book.initial > 0.0).then(|| absorbed / d.book.initial)
    }

    /// The dynamic model (the coupled step runs no other).
    pub fn dynamic(&self) -> &DynamicFlow {
        match &self.model {
            Model::Dynamic(d) => d,
            Model::QuasiStatic { .. } => {
                unreachable!("the coupled step runs the dynamic model (validated)")
            }
        }
    }

    /// The dynamic model, mutable.
    pub fn dynamic_mut(&mut self) -> &mut DynamicFlow {
        match &mut self.model {
            Model::Dynamic(d) => d,
            Model::QuasiStatic { .. } => {
                unreachable!("the coupled step runs the dynamic model (validated)")
            }
        }
    }

    /// The water in the cells against the water in the units, recorded (collective).
    pub fn check_cells(&mut self, step: u64, comm: &Comm) -> Result<(), SimError> {
        let cells = check_water_in_cells(&self.pores, self.tp(), step, comm)?;
        self.water_in_cells_max = self.water_in_cells_max.max(cells);
        Ok(())
    }

    /// Whether a signal asked any rank to stop (collective).
    pub(super) fn stop_asked(io: &RunIo, comm: &Comm) -> bool {
        let mine = io.stop.as_ref().is_some_and(|f| f.load(std::sync::atomic::Ordering::Relaxed));
        comm.max_u64(mine as u64) == 1
    }

    /// One pass: a dynamic step, or the whole quasi-static drainage. Ends the run at the steady
    /// state, the end time or the step cap; on a signal, writes a checkpoint and stops
    /// (collective).
    pub fn run(&mut self, sim: &mut Simulation, io: &mut RunIo, comm: &Comm) -> Result<Option<EndReason>, SimError> {
        if Self::stop_asked(io, comm) {
            let block = self.checkpoint_block(comm);
            sim.write_checkpoint(&io.checkpoint, &io.file, Some(&block), comm)?;
            return Ok(Some(EndReason::Interrupted));
        }
        let t0 = Instant::now();
        let end_time = sim.case.run.end_time.unwrap_or(f64::INFINITY);
        let (rep, time, steps) = match &mut self.model {
            Model::Dynamic(d) => {
                if d.time + d.dt > end_time {
                    d.dt = (end_time - d.time).max(d.settings.min_time_step);
                }
                let rep = d.step(&Sources::default(), comm)?;
                d.check_finite(comm)?;
                d.verify_balance(comm).map_err(|e| SimError::Conservation { step: sim.step, what: e.to_string() })?;
                let cells = check_water_in_cells(&self.pores, &d.tp, sim.step, comm)?;
                self.water_in_cells_max = self.water_in_cells_max.max(cells);
                (rep, d.time, d.steps)
            }
            Model::QuasiStatic { tp, result } => {
                *result = Some(quasi_static::drain(tp, &self.settings.quasi_static, comm));
                let cells = check_water_in_cells(&self.pores, tp, sim.step, comm)?;
                self.water_in_cells_max = self.water_in_cells_max.max(cells);
                self.step_seconds += t0.elapsed().as_secs_f64();
                self.track_saturation_range(comm);
                self.write_curve(io, comm)?;
                return Ok(Some(EndReason::Finished));
            }
        };
        sim.time = time;
        self.last = rep;
        self.dt_range = (self.dt_range.0.min(rep.dt), self.dt_range.1.max(rep.dt), self.dt_range.2 + rep.dt);
        self.step_seconds += t0.elapsed().as_secs_f64();
        self.track_saturation_range(comm);
        let sw = self.figures(comm).saturation;
        let rate = ((sw - self.sw_last) / rep.dt).abs();
        self.sw_last = sw;
        let steady = rate < self.settings.dynamic.steady_rate && rep.invaded == 0 && rep.drained == 0 && rep.filled == 0;
        if steady || time >= end_time * (1.0 - 1e-12) {
            return Ok(Some(EndReason::Finished));
        }
        if steps >= self.settings.dynamic.max_steps {
            return Ok(Some(EndReason::StepCap));
        }
        Ok(None)
    }

    /// The averaged figures of the state now (collective).
    pub fn figures(&self, comm: &Comm) -> crate::flow::Figures {
        match &self.model {
            Model::Dynamic(d) => d.figures(comm),
            Model::QuasiStatic { tp, .. } => tp.figures(self.settings.dynamic.residual_saturation, comm),
        }
    }

    /// One row of the flow time series (collective).
    pub fn write_row(&self, sim: &Simulation, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        let Model::Dynamic(d) = &self.model else {
            return Ok(());
        };
        let f = self.figures(comm);
        let out = d.book.out_total(comm);
        let [removed, added, absorbed] = d.book.other_totals(comm);
        let row = [
            ("time", Cell::F64(d.time)),
            ("dt", Cell::F64(self.last.dt)),
            ("saturation", Cell::F64(f.saturation)),
            ("water_volume", Cell::F64(f.water_volume)),
            ("water_out", Cell::Vec(&out)),
            ("truncated_removed", Cell::F64(removed)),
            ("truncated_added", Cell::F64(added)),
            ("absorbed", Cell::F64(absorbed)),
            ("water_balance_error", Cell::F64(d.book.max_error)),
            ("water_pressure_volume_avg", Cell::F64(f.water_pressure_volume_avg)),
            ("water_pressure_interface_avg", Cell::F64(f.water_pressure_interface_avg)),
            ("capillary_pressure", Cell::F64(f.capillary_pressure)),
            ("interfacial_area", Cell::F64(f.interfacial_area)),
            ("interface_units", Cell::U64(f.interface_units)),
            ("drained_units", Cell::U64(f.drained_units)),
            ("invasions", Cell::U64(d.invasions)),
            ("rejected_steps", Cell::U64(d.rejected)),
            ("step", Cell::U64(sim.step)),
        ];
        io.file.append_row(SERIES, &row, comm)?;
        Ok(())
    }

    /// The per-unit pressure, saturation and phase of the owned units to the run file (collective).
    pub fn write_snapshot(&self, sim: &Simulation, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        let tp = self.tp();
        let a = &self.pores.assembly;
        let n = tp.net.n_owned();
        let st = &tp.state;
        let frame = crate::pore::Frame { origin: a.origin };
        let own = &a.units[..a.owned_units];
        let mut fields = vec![
            ("pressure", UnitColumn::F64(st.pressure[..n].to_vec())),
            ("saturation", UnitColumn::F64(st.saturation[..n].to_vec())),
            ("phase", UnitColumn::U8(st.phase[..n].iter().map(|p| p.code()).collect())),
            ("interface", UnitColumn::U8(st.phase[..n].iter().map(|&p| (p == UnitPhase::Interface) as u8).collect())),
            ("air_filled", UnitColumn::U8(st.phase[..n].iter().map(|&p| (p == UnitPhase::Drained) as u8).collect())),
        ];
        // Each snapshot carries the unit positions and volumes of its assembly: a coupled run
        // rebuilds the units (`/pores` holds the first assembly's).
        fields.push(("position", UnitColumn::Xyz(own.iter().flat_map(|u| frame.to_user(&u.position)).collect())));
        fields.push(("volume", UnitColumn::F64(own.iter().map(|u| u.volume).collect())));
        let time = match &self.model {
            Model::Dynamic(d) => d.time,
            Model::QuasiStatic { .. } => sim.time,
        };
        io.file.write_unit_snapshot(a.total_units as usize, a.owned_unit_rows(), sim.step, time, &fields, comm)?;
        Ok(())
    }

    /// The pc-S curve of the quasi-static drainage: `/flow_curve` in the run file and a CSV beside
    /// it (collective).
    fn write_curve(&mut self, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        let Model::QuasiStatic { result: Some(r), .. } = &self.model else {
            return Ok(());
        };
        let mut n = [r.curve.len() as f64];
        comm.max_in_place(&mut n);
        let mut flat: Vec<f64> = r.curve.iter().flat_map(|p| [p.pc, p.saturation, p.invaded as f64]).collect();
        comm.broadcast_f64(&mut flat);
        let scale = self.mean_radius / self.tp().gamma;
        for p in flat.chunks_exact(3) {
            let row = [
                ("pc", Cell::F64(p[0])),
                ("saturation", Cell::F64(p[1])),
                ("pc_dimensionless", Cell::F64(p[0] * scale)),
                ("invaded_units", Cell::U64(p[2] as u64)),
            ];
            io.file.append_row("flow_curve", &row, comm)?;
        }
        let csv = io.out.join(format!("{}-pc-s.csv", io.file.path().file_stem().and_then(|s| s.to_str()).unwrap_or("run")));
        if comm.is_root() {
            let mut text = String::from("# quasi-static primary drainage: capillary pressure pc [Pa], saturation Sw [-], pc R / gamma [-] (R = mean grain radius), invaded units\npc_pa,saturation,pc_dimensionless,invaded_units\n");
            for p in flat.chunks_exact(3) {
                text.push_str(&format!("{:.9e},{:.9e},{:.9e},{}\n", p[0], p[1], p[0] * scale, p[2] as u64));
            }
            crate::io::atomic_write(&csv, text.as_bytes())?;
        }
        self.csv = Some(csv);
        Ok(())
    }

    /// The flow's figures for `summary.json` (collective).
    /// The figures of `summary.json` this rank knows without a reduction (for a run that stopped
    /// on an error, when the other ranks may not be there to reduce with): the saturation range
    /// and the water balance as last checked, which every rank holds alike, and the counters.
    pub fn summary_local(&self, s: &mut Summary) {
        s.set("min_saturation", self.s_range.0);
        s.set("max_saturation", self.s_range.1);
        if let Model::Dynamic(d) = &self.model {
            s.set("water_balance_error", d.book.max_error);
            s.set("flow_steps", d.steps);
            s.set("flow_simulated_time_s", d.time);
            s.set("rejected_flow_steps", d.rejected);
            s.set("rejected_flow_steps_by_cause", by_name(&crate::flow::dynamic::RejectCause::NAMES, d.rejected_by));
            s.set("failed_linear_solves", d.failed_solves);
            s.set("initial_water_m3", d.book.initial);
        }
    }

    pub fn summary(&self, s: &mut Summary, comm: &Comm) {
        let f = self.figures(comm);
        let a = &self.pores.assembly;
        s.set(
            "flow_model",
            match self.settings.model {
                FlowModel::Dynamic => "dynamic",
                FlowModel::QuasiStatic => "quasi_static",
                FlowModel::Saturated => "saturated",
            },
        );
        s.set("pore_units", a.total_units);
        s.set("throats", a.total_throats);
        s.set("final_saturation", f.saturation);
        s.set("min_saturation", self.s_range.0);
        s.set("max_saturation", self.s_range.1);
        s.set("flow_figures", f);
        s.set("flow_wall_time_s", self.step_seconds);
        s.set("water_in_cells_max_difference", self.water_in_cells_max);
        match &self.model {
            Model::Dynamic(d) => {
                s.set("water_balance_error", d.book.max_error);
                s.set("flow_steps", d.steps);
                s.set("mean_flow_step_s", self.step_seconds / d.steps.max(1) as f64);
                s.set("flow_simulated_time_s", d.time);
                s.set("rejected_flow_steps", d.rejected);
                s.set("rejected_flow_steps_by_cause", by_name(&crate::flow::dynamic::RejectCause::NAMES, d.rejected_by));
                s.set("invasions", d.invasions);
                s.set("imbibition_completions", d.fills);
                s.set("drained_to_floor", d.drains);
                s.set("flow_time_step_s", serde_json::json!({"min": self.dt_range.0, "max": self.dt_range.1, "mean": self.dt_range.2 / d.steps.max(1) as f64}));
                s.set("water_out_m3", d.book.out_total(comm));
                let [removed, added, absorbed] = d.book.other_totals(comm);
                s.set("truncated_removed_m3", removed);
                s.set("truncated_added_m3", added);
                s.set("truncated_by_cause_m3", by_name(&crate::flow::Truncation::NAMES, d.book.by_cause_total(comm)));
                s.set("absorbed_m3", absorbed);
                s.set("initial_water_m3", d.book.initial);
                s.set("linear_solver_totals", d.solver_totals);
                s.set("picard_iterations", d.picard_iterations);
                s.set("failed_linear_solves", d.failed_solves);
            }
            Model::QuasiStatic { result, .. } => {
                let mut head = result.as_ref().map_or(vec![], |r| vec![r.pc_at_sw_half, r.residual_saturation, r.trapped_units as f64, r.pc_end]);
                comm.broadcast_f64(&mut head);
                if head.len() == 4 {
                    s.set("pc_at_sw_half_pa", head[0]);
                    s.set("residual_saturation", head[1]);
                    s.set("trapped_units", head[2] as u64);
                    s.set("pc_end_pa", head[3]);
                    s.set("pc_at_sw_half_dimensionless", head[0] * self.mean_radius / self.tp().gamma);
                }
                if let Some(r) = result {
                    s.set("pc_curve", r.curve.iter().map(|p| [p.pc, p.saturation]).collect::<Vec<_>>());
                }
                s.set("mean_grain_radius_m", self.mean_radius);
                if let Some(c) = &self.csv {
                    s.set("pc_curve_csv", c.display().to_string());
                }
            }
        }
    }
}

/// A JSON object of `values` keyed by `names` (the breakdowns by cause of `summary.json`).
fn by_name<T: Into<serde_json::Value>>(names: &[&str], values: impl IntoIterator<Item = T>) -> serde_json::Map<String, serde_json::Value> {
    names.iter().zip(values).map(|(n, v)| (n.to_string(), v.into())).collect()
}
