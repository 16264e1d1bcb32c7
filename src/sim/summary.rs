//! The figures of a run for `summary.json` (written by rank 0).

use super::{EndReason, SeriesRow, Simulation};
use crate::io::summary::Summary;
use crate::par::Comm;
use crate::pore::Assembly;
use std::path::PathBuf;

/// What the end of the loop hands to the summary.
pub struct RunFigures<'a> {
    pub row: &'a SeriesRow,
    /// Wall-clock seconds of the run.
    pub wall: f64,
    pub start_step: u64,
    pub converged: bool,
    pub end: EndReason,
    pub files: &'a [PathBuf],
}

impl Simulation {
    /// The run's figures: grains, steps, time, speed, the last measurement, the protocol, the
    /// distribution and the stage timers (collective).
    pub(crate) fn run_summary(&self, comm: &Comm, f: &RunFigures, phase_ends: &[(super::Phase, u64)]) -> Summary {
        let row = f.row;
        let n = comm.sum(self.grains.owned as f64);
        let steps = self.step - f.start_step;
        let mut s = Summary::default();
        s.set("case", &self.case.run.name);
        s.set("ranks", comm.size());
        // Each rank's peak resident memory, in rank order [bytes].
        let rss = comm.gather_to_root(&[crate::par::peak_rss_bytes() as f64]).concat();
        s.set("peak_rss_bytes", rss.iter().map(|&b| b as u64).collect::<Vec<u64>>());
        s.set("grains", n as u64);
        s.set("steps", self.step);
        s.set("simulated_time_s", self.time);
        s.set("time_step_s", self.params.dt);
        s.set("critical_time_step_s", self.critical_dt);
        s.set("wall_time_s", f.wall);
        s.set("grain_steps_per_second", n * steps as f64 / f.wall.max(1e-12));
        s.set("porosity", row.porosity);
        s.set("box_size_m", row.box_size);
        s.set("wall_stress_pa", row.wall_stress);
        s.set("unbalanced_force_ratio", row.unbalanced);
        s.set("kinetic_energy_j", row.kinetic_energy);
        s.set("contacts", row.contacts);
        s.set("coordination_number", 2.0 * row.contacts as f64 / n.max(1.0));
        s.set("measured_at_step", row.step);
        s.set("phase", self.phase);
        s.set("converged", f.converged);
        s.set("phase_end_steps", phase_ends.iter().map(|(p, k)| (p.name(), *k)).collect::<Vec<_>>());
        if let crate::case::ProtocolSpec::Compaction { target_porosity: Some(t), .. } = self.case.protocol.procedure {
            s.set("target_porosity", t);
        }
        s.set("neighbor_rebuilds", self.contacts.rebuilds);
        s.set("stage_times_s", self.pipeline.times);
        s.set("timers_s", &self.timers);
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
        // Per-rank DEM timers, to see load imbalance (a rank waiting for another shows up in halo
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
        s.set("end", f.end);
        s.set("files", f.files.iter().map(|f| f.display().to_string()).collect::<Vec<_>>());
        s
    }
}

/// The assembly's figures for `summary.json`: counts, volumes and, on rank 0, the quantiles of
/// throat radius, throats per unit and cells per unit gathered from every rank (collective).
pub(crate) fn pore_summary(s: &mut Summary, a: &Assembly, build_s: f64, comm: &Comm) {
    s.set("pore_build_time_s", build_s);
    s.set("triangulation_time_s", a.local.triangulation_s);
    s.set("cell_geometry_time_s", a.local.geometry_s);
    s.set("triangulation_points", a.local.points);
    s.set("wall_vertices", a.local.wall_points);
    s.set("hidden_grains", a.local.hidden_grains);
    s.set("cells", a.total_cells);
    s.set("pore_units", a.total_units);
    s.set("throats", a.total_throats);
    // The cross-checks (docs/method.md §6.9), which the assembly passed, and its frame (§3.7).
    s.set("solid_volume_m3", a.checks.solid_volume);
    s.set("porosity_from_grains", a.checks.porosity_from_grains());
    s.set("triple_overlap_m3", a.checks.triple_overlap);
    s.set("wall_lens_m3", a.checks.wall_lens);
    s.set("cross_check_max_difference", a.checks.max_difference());
    s.set("frame_origin_m", a.origin);
    let own = &a.units[..a.owned_units];
    let radii: Vec<f64> = a.throats[..a.owned_throats].iter().map(|t| t.radius).collect();
    let nc: Vec<f64> = own.iter().flat_map(|u| [u.n as f64, u.cells as f64]).collect();
    let radii = comm.gather_to_root(&radii).concat();
    let nc = comm.gather_to_root(&nc).concat();
    if !comm.is_root() {
        return;
    }
    let st = &a.stats;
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
    let mut r = radii;
    let mut n: Vec<f64> = nc.chunks_exact(2).map(|x| x[0]).collect();
    let mut c: Vec<f64> = nc.chunks_exact(2).map(|x| x[1]).collect();
    let mean_n = n.iter().sum::<f64>() / n.len().max(1) as f64;
    let q = |v: &mut Vec<f64>| {
        let q = crate::pore::quantiles(v, &ps);
        serde_json::json!({"min": q[0], "p05": q[1], "p25": q[2], "p50": q[3], "p75": q[4], "p95": q[5], "max": q[6]})
    };
    s.set("throat_radius_m_quantiles", q(&mut r));
    s.set("unit_n_quantiles", q(&mut n));
    s.set("unit_cells_quantiles", q(&mut c));
    s.set("unit_n_mean", mean_n);
}

/// The saturated solve's figures for `summary.json`, with the Kozeny-Carman estimate
/// ([`crate::flow::kozeny_carman`]) for the mean grain diameter and the network porosity phi.
pub(crate) fn flow_summary(s: &mut Summary, f: &crate::flow::SaturatedFlow, method: &str, d_mean: f64, phi: f64) {
    s.set("flow_units", f.units);
    s.set("flow_excluded_units", f.excluded_units);
    s.set("clamped_conductances", f.clamped);
    s.set("wall_flux_m3_s", f.wall_flux);
    s.set("max_unit_imbalance_rel", f.max_imbalance);
    s.set("flow_assembly_time_s", f.assembly_s);
    let r = &f.report.solve;
    s.set(
        "solver",
        serde_json::json!({
            "method": method,
            "iterations": r.iterations,
            "relative_residual": r.relative_residual,
            "setup_time_s": r.setup_time_s,
            "solve_time_s": r.solve_time_s,
            "setup_reused": r.setup_reused,
            "matrix_in_place": f.report.matrix_in_place,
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
