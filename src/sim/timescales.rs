//! The time scales of a case, for `swell-hpc info`: the paper's Eqs. 13-18 and its regime of
//! Fig. 5 ([`crate::swell::timescales`]) with the case's own inputs (`docs/method.md` §1.5).
//!
//! - tau_abs = 1 / (f_w k0) from `swelling.k0`, with f_w = 1: the bed starts saturated, every
//!   grain wetted all round (the paper's Sect. 3.2). No `[swelling]` or k0 = 0: infinite.
//! - tau_def = (D / 2) sqrt(rho / E) from `grains.diameter`, `grains.density` and
//!   `grains.young_modulus`. A rigid scene (`run.max_steps = 0`): infinite.
//! - tau_flow = l mu / (rho_w g K) with l the bed height (the z extent of the box the case starts
//!   in: the packing file's bounds, or `[box]`), mu = `flow.viscosity` (default 1e-3 Pa s) and K
//!   the permeability of a saturated solve on the pore units of the case's own initial packing,
//!   between water reservoirs on z_min and z_max, whatever the case's own flow walls
//!   ([`permeameter_section`]).

use super::{SimError, Simulation};
use crate::case::{Case, FloatingClusters, FlowModel, FlowSection, FlowWalls, WallFlow};
use crate::par::Comm;
use crate::swell::timescales::{self as ts, Comparison};

/// One time scale of a case.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Scale {
    /// The time \[s\]; `None` (JSON `null`) when infinite or unknown.
    pub seconds: Option<f64>,
    /// Whether the time is infinite (no swelling, a rigid packing).
    pub infinite: bool,
    /// The formula and its inputs, or why the time is infinite or unknown.
    pub note: String,
}

impl Scale {
    fn finite(t: f64, note: String) -> Scale {
        Scale { seconds: Some(t), infinite: false, note }
    }
    fn infinite(note: String) -> Scale {
        Scale { seconds: None, infinite: true, note }
    }
    /// The time as a number: infinite, or NaN when unknown.
    pub fn value(&self) -> f64 {
        match self.seconds {
            Some(t) => t,
            None if self.infinite => f64::INFINITY,
            None => f64::NAN,
        }
    }
}

/// The inputs of Eq. 14 and the permeameter that measured K.
#[derive(Debug, Clone, serde::Serialize)]
pub struct FlowInputs {
    /// Bed height l: the distance between the z_min and z_max walls \[m\].
    pub bed_height_m: f64,
    /// Water viscosity mu [Pa s].
    pub viscosity_pa_s: f64,
    /// rho_w [kg/m^3] and g [m/s^2] of Eq. 14.
    pub water_density_kg_m3: f64,
    pub gravity_m_s2: f64,
    /// Intrinsic permeability K along z [m^2].
    pub permeability_m2: f64,
    /// The saturated solve's figures, as `summary.json` has them (`sim::summary::flow_summary`).
    pub permeameter: serde_json::Value,
}

/// The time scales of a case, their ratios and the regime.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TimeScales {
    /// The wetted fraction f_w of Eq. 13 [-]: 1, the saturated bed at the start.
    pub wetted_fraction: f64,
    /// `swelling.k0` [1/s], if the case swells.
    pub k0_per_s: Option<f64>,
    /// Grain diameter D, density rho and Young's modulus E of Eq. 15 \[m\], [kg/m^3], \[Pa\].
    pub grain_diameter_m: f64,
    pub grain_density_kg_m3: f64,
    pub young_modulus_pa: f64,
    pub tau_abs: Scale,
    pub tau_def: Scale,
    pub tau_flow: Scale,
    /// The inputs of tau_flow, when K was measured.
    pub flow: Option<FlowInputs>,
    /// tau_flow / tau_abs, tau_def / tau_abs, tau_flow / tau_def (Eqs. 16-18) and their regimes.
    pub comparisons: [Comparison; 3],
    /// The case's place in Fig. 5, in words.
    pub fig5: String,
}

/// Loosest relative residual of the permeameter's solve [-]. 1e-12, as `cases/permeability.toml`:
/// at the solver's default 1e-10 the dry 3000-grain packing's K came out 1.2e-6 apart on 1 and 2
/// ranks (hypre stopped at different iterates); at 1e-12, 4e-8 apart.
pub const PERMEAMETER_TOLERANCE: f64 = 1e-12;

/// The flow section of the permeameter: the case's `[flow]` (or the defaults) for its viscosity,
/// clamp and solver, with water reservoirs at 1 Pa on z_min and 0 Pa on z_max, the other walls
/// impermeable, floating clusters left out (closed pores carry no flow), the saturated model, a
/// tolerance no looser than [`PERMEAMETER_TOLERANCE`] and hypre silent (its output would go into
/// the JSON on stdout).
pub fn permeameter_section(own: Option<&FlowSection>) -> FlowSection {
    let mut f = own.cloned().unwrap_or_default();
    f.model = FlowModel::Saturated;
    f.walls = FlowWalls {
        z_min: WallFlow::Water { pressure: Some(1.0), table: None },
        z_max: WallFlow::Water { pressure: Some(0.0), table: None },
        ..FlowWalls::default()
    };
    f.floating = FloatingClusters::Exclude;
    f.solver.tolerance = f.solver.tolerance.min(PERMEAMETER_TOLERANCE);
    f.solver.print_level = 0;
    f
}

/// The permeability K along z of the case's initial packing and the inputs of Eq. 14: the case's
/// initial state (packing file or placement), its pore-unit assembly (`[pores]` or the defaults)
/// and a saturated solve between z_min and z_max (collective).
pub fn permeameter(case: &Case, comm: &Comm) -> Result<FlowInputs, SimError> {
    let mut sim = Simulation::from_case(case, comm)?;
    // The first force evaluation builds the slabs and sends every grain to the rank whose slab
    // holds it, as at the start of a run.
    sim.pipeline.prime(&mut sim.grains, &mut sim.contacts, &mut sim.walls, &sim.params, comm)?;
    let ps = case.pores.clone().unwrap_or_default();
    let a = sim.build_pores(&ps, comm)?;
    let fs = permeameter_section(case.flow.as_ref());
    let g = &sim.grains;
    let surface = comm.sum((0..g.owned).map(|i| 4.0 * std::f64::consts::PI * g.radius[i] * g.radius[i]).sum());
    let sol = crate::flow::solve_saturated(&a, &sim.walls.position, surface, &fs, comm)?;
    let n = comm.sum(g.owned as f64);
    let d_mean = 2.0 * comm.sum(g.radius[..g.owned].iter().sum()) / n.max(1.0);
    let phi = a.stats.network_void_volume / a.stats.box_volume;
    let mut s = crate::io::summary::Summary::default();
    super::summary::flow_summary(&mut s, &sol, fs.solver.method.name(), d_mean, phi);
    s.set("mean_grain_diameter_m", d_mean);
    s.set("porosity_of_network", phi);
    let p = sol.permeability.as_ref().filter(|p| p.axis == 2).ok_or_else(|| SimError::Setup("the permeameter gave no permeability along z".into()))?;
    if !(p.k_m2 > 0.0 && p.k_m2.is_finite()) {
        return Err(SimError::Setup(format!("the permeameter's K = {:e} m^2: no water path between the z walls", p.k_m2)));
    }
    Ok(FlowInputs {
        bed_height_m: p.length_m,
        viscosity_pa_s: fs.viscosity,
        water_density_kg_m3: ts::WATER_DENSITY,
        gravity_m_s2: ts::GRAVITY,
        permeability_m2: p.k_m2,
        permeameter: s.to_value(),
    })
}

/// The time scales of `case` (collective: the permeameter). A permeameter that fails leaves
/// tau_flow unknown, its note saying why; the other times need no packing.
pub fn time_scales(case: &Case, comm: &Comm) -> TimeScales {
    let f_w = 1.0;
    let k0 = case.swelling.as_ref().map(|s| s.k0);
    let tau_abs = match k0 {
        Some(k) if k > 0.0 => Scale::finite(
            ts::tau_abs(f_w, k),
            format!(
                "1/(f_w k0) (Eq. 13), k0 = {k} 1/s, f_w = 1 at the start (the saturated bed: every grain wetted all round; \
                 it falls as the bed dries, and tau_abs grows)"
            ),
        ),
        Some(_) => Scale::infinite("no swelling: swelling.k0 = 0".into()),
        None => Scale::infinite("no swelling: no [swelling] section".into()),
    };
    let gs = &case.grains;
    let eq15 = ts::tau_def(gs.diameter, gs.density, gs.young_modulus);
    let inputs15 = format!("D = grains.diameter = {:e} m, rho = {} kg/m^3, E = {} Pa", gs.diameter, gs.density, gs.young_modulus);
    let tau_def = if case.run.max_steps == 0 {
        Scale::infinite(format!("rigid: no DEM (run.max_steps = 0); with DEM, (D/2) sqrt(rho/E) (Eq. 15) = {eq15:.4e} s ({inputs15})"))
    } else {
        Scale::finite(eq15, format!("(D/2) sqrt(rho/E) (Eq. 15), {inputs15}"))
    };
    let flow = permeameter(case, comm);
    let tau_flow = match &flow {
        Ok(f) => Scale::finite(
            ts::tau_flow(f.bed_height_m, f.viscosity_pa_s, f.permeability_m2),
            format!(
                "l mu/(rho_w g K) (Eq. 14), l = {:.6e} m (the bed height), mu = {} Pa s, rho_w g = {} Pa/m, \
                 K = {:.6e} m^2 (saturated solve of the case's packing, z_min to z_max)",
                f.bed_height_m,
                f.viscosity_pa_s,
                ts::WATER_DENSITY * ts::GRAVITY,
                f.permeability_m2
            ),
        ),
        Err(e) => Scale { seconds: None, infinite: false, note: format!("not computed: the permeameter failed: {e}") },
    };
    let (a, d, fl) = (tau_abs.value(), tau_def.value(), tau_flow.value());
    let comparisons = ts::comparisons(fl, a, d);
    let fig5 = ts::fig5_summary(&comparisons, a, d);
    TimeScales {
        wetted_fraction: f_w,
        k0_per_s: k0,
        grain_diameter_m: gs.diameter,
        grain_density_kg_m3: gs.density,
        young_modulus_pa: gs.young_modulus,
        tau_abs,
        tau_def,
        tau_flow,
        flow: flow.ok(),
        comparisons,
        fig5,
    }
}
