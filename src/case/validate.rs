//! Range checks on a parsed case, run before any work.

use super::{Case, DampingSpec, InitialSpec, ProtocolSpec, WallSet, WallSpec};
use std::path::PathBuf;

/// Largest solid fraction that random sequential placement without overlap reliably reaches.
/// Random sequential addition of equal spheres jams near 0.38 (Widom 1966; Talbot et al. 1991); we
/// stop at 0.30 so that placement never crawls towards the jamming limit.
pub const MAX_RANDOM_PLACEMENT_FRACTION: f64 = 0.30;

/// Bounds of the keys, each with its reason. They are wide enough for any granular material a DEM
/// of spheres describes and narrow enough that no product of them overflows or underflows f64;
/// the bounds that depend on several keys at once (the time step, speeds, stresses, wall masses)
/// are checked from the physics in `sim::preflight`.
pub mod limits {
    /// Smallest grain diameter \[m\]: 1 um. Below it adhesion (van der Waals) dominates the
    /// contact, which no model here has.
    pub const MIN_DIAMETER: f64 = 1e-6;
    /// Largest grain diameter \[m\]: 1 m (boulders).
    pub const MAX_DIAMETER: f64 = 1.0;
    /// Grain density \[kg/m^3\]: from aerogel beads (~1) to beyond the densest metals (22 600).
    pub const DENSITY: (f64, f64) = (1.0, 1e5);
    /// Young's modulus \[Pa\]: from the softest hydrogels (~1 Pa) to diamond (1.2e12 Pa).
    pub const YOUNG_MODULUS: (f64, f64) = (1.0, 1.2e12);
    /// Largest number of grains: the triangulation and the contact lists use 32-bit handles, and a
    /// rank holds a few times its grains in cells.
    pub const MAX_GRAINS: usize = 1_000_000_000;
    /// Largest |coordinate| of the box in a run with DEM steps, in smallest diameters: f64 then
    /// still resolves 1e-6 of a diameter (2^-52 x 4e9 = 9e-7), enough for contact overlaps of
    /// 1e-4 d to be resolved to 1 %.
    pub const MAX_COORDINATE_DIAMETERS: f64 = 4e9;
    /// The same for a rigid scene (`run.max_steps = 0`): the pore assembly computes relative to the
    /// box, so only the input's own rounding (2^-52 x 1e12 = 2e-4 of a diameter) limits it.
    pub const MAX_COORDINATE_DIAMETERS_RIGID: f64 = 1e12;

    /// The coordinate bound of [`MAX_COORDINATE_DIAMETERS`] or [`MAX_COORDINATE_DIAMETERS_RIGID`].
    pub fn max_coordinate_diameters(dem_steps: bool) -> f64 {
        if dem_steps {
            MAX_COORDINATE_DIAMETERS
        } else {
            MAX_COORDINATE_DIAMETERS_RIGID
        }
    }
    /// Largest |pressure| of a water or air reservoir, of `flow.initial_pc` and of the drainage
    /// pressures \[Pa\]: 1e8 Pa (1000 bar). Beyond it water is not the incompressible fluid of the
    /// model (its compressibility, 4.6e-10 /Pa, changes its volume by 5 %).
    pub const MAX_PRESSURE: f64 = 1e8;
    /// Water viscosity \[Pa s\]: from gases (1.8e-5 for air) to pastes (1e6).
    pub const VISCOSITY: (f64, f64) = (1e-6, 1e6);
    /// Largest surface tension \[N/m\]: 1 N/m, above mercury's 0.485 (the highest common liquid).
    pub const MAX_SURFACE_TENSION: f64 = 1.0;
    /// Longest run name (it names files).
    pub const MAX_NAME_LEN: usize = 100;
}

/// Why a case was refused.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    #[error("cannot read {path}: {message}")]
    Io { path: PathBuf, message: String },
    #[error("case file: {0}")]
    Parse(String),
    #[error("case file: `{key}` = {value} is not allowed: {allowed}")]
    InvalidParameter { key: String, value: String, allowed: String },
}

fn bad(key: &str, value: impl std::fmt::Display, allowed: &str) -> CaseError {
    CaseError::InvalidParameter { key: key.to_string(), value: value.to_string(), allowed: allowed.to_string() }
}

/// `value` must be finite and > 0.
fn positive(key: &str, value: f64) -> Result<(), CaseError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(bad(key, num(value), "must be a finite number > 0"))
    }
}

/// A number as the case file would write it: shortest round-trip form, with an exponent when it
/// is very large or small (`1e-20`, not twenty zeros).
pub(crate) fn num(x: f64) -> String {
    format!("{x:?}")
}

/// `value` must be finite and inside the interval written in `allowed`, tested by `ok`.
fn within(key: &str, value: f64, ok: bool, allowed: &str) -> Result<(), CaseError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(bad(key, num(value), allowed))
    }
}

/// `value` must be finite and in [lo, hi].
fn between(key: &str, value: f64, (lo, hi): (f64, f64), unit: &str) -> Result<(), CaseError> {
    within(key, value, value >= lo && value <= hi, &format!("must be in [{lo:e}, {hi:e}] {unit}"))
}

/// A run name must be a plain file name: it names `NAME.h5` inside the output folder.
fn file_name(key: &str, name: &str) -> Result<(), CaseError> {
    let ok_char = |c: char| c.is_alphanumeric() || matches!(c, '-' | '_' | '.' | '+');
    let first_ok = name.chars().next().is_some_and(|c| c.is_alphanumeric() || c == '_');
    if first_ok && name.chars().all(ok_char) && name.chars().count() <= limits::MAX_NAME_LEN {
        Ok(())
    } else {
        Err(bad(
            key,
            format!("{name:?}"),
            &format!(
                "must be a plain file name of 1 to {} letters, digits, `-`, `_`, `.` or `+`, starting with a letter, \
                 a digit or `_` (it names NAME.h5 inside the output folder; no `/`, no `..`)",
                limits::MAX_NAME_LEN
            ),
        ))
    }
}

fn friction_angle(key: &str, deg: f64) -> Result<(), CaseError> {
    within(key, deg, (0.0..90.0).contains(&deg), "must be an angle in degrees in [0, 90)")
}

fn poisson(key: &str, nu: f64) -> Result<(), CaseError> {
    within(key, nu, nu > 0.0 && nu < 0.5, "must be in (0, 0.5)")
}

impl Case {
    /// Checks every range; the first violation is returned.
    pub fn validate(&self) -> Result<(), CaseError> {
        let r = &self.run;
        file_name("run.name", &r.name)?;
        if let Some(m) = r.max_memory_gb {
            positive("run.max_memory_gb", m)?;
        }
        if r.max_steps == 0 && self.pores.is_none() {
            return Err(bad("run.max_steps", 0, "must be >= 1 (0 only for a rigid scene with a [pores] section)"));
        }
        if let Some(t) = r.end_time {
            positive("run.end_time", t)?;
        }

        let g = &self.grains;
        positive("grains.diameter", g.diameter)?;
        between("grains.diameter", g.diameter, (limits::MIN_DIAMETER, limits::MAX_DIAMETER), "m")?;
        within("grains.diameter_spread", g.diameter_spread, (0.0..1.0).contains(&g.diameter_spread), "must be in [0, 1)")?;
        let (d_min, d_max) = (g.diameter * (1.0 - g.diameter_spread), g.diameter * (1.0 + g.diameter_spread));
        if d_min < limits::MIN_DIAMETER || d_max > limits::MAX_DIAMETER {
            let s_max = (1.0 - limits::MIN_DIAMETER / g.diameter).min(limits::MAX_DIAMETER / g.diameter - 1.0);
            return Err(bad(
                "grains.diameter_spread",
                num(g.diameter_spread),
                &format!(
                    "the diameters d (1 +- spread) = [{d_min:e}, {d_max:e}] m must lie in [{:e}, {:e}] m: a spread <= {s_max:.6} works",
                    limits::MIN_DIAMETER,
                    limits::MAX_DIAMETER
                ),
            ));
        }
        between("grains.density", g.density, limits::DENSITY, "kg/m^3")?;
        between("grains.young_modulus", g.young_modulus, limits::YOUNG_MODULUS, "Pa")?;
        poisson("grains.poisson_ratio", g.poisson_ratio)?;
        friction_angle("grains.friction_deg", g.friction_deg)?;
        within("grains.initial_speed", g.initial_speed, g.initial_speed >= 0.0, "must be a speed >= 0 in m/s")?;

        let b = &self.box_;
        let coord = limits::max_coordinate_diameters(r.max_steps > 0);
        let reach = coord * d_min;
        for k in 0..3 {
            let axis = ["x", "y", "z"][k];
            positive(&format!("box.size[{k}] ({axis})"), b.size[k])?;
            within(&format!("box.origin[{k}] ({axis})"), b.origin[k], true, "must be a finite number")?;
            let far = b.origin[k].abs().max((b.origin[k] + b.size[k]).abs());
            if !(far <= reach) {
                let (key, value) =
                    if b.origin[k].abs() > reach { (format!("box.origin[{k}] ({axis})"), b.origin[k]) } else { (format!("box.size[{k}] ({axis})"), b.size[k]) };
                return Err(bad(
                    &key,
                    num(value),
                    &format!(
                        "the box reaches {far:e} m from 0 on {axis}; coordinates must stay within {coord:e} smallest diameters \
                         = {reach:e} m of 0 (box.origin + box.size), where f64 still resolves the contacts"
                    ),
                ));
            }
        }
        if let Some(e) = b.wall_young_modulus {
            between("box.wall_young_modulus", e, limits::YOUNG_MODULUS, "Pa")?;
        }
        if let Some(nu) = b.wall_poisson_ratio {
            poisson("box.wall_poisson_ratio", nu)?;
        }
        if let Some(f) = b.wall_friction_deg {
            friction_angle("box.wall_friction_deg", f)?;
        }
        for (k, w) in b.walls.as_array().iter().enumerate() {
            let key = format!("box.walls.{}", WallSet::key(k));
            match *w {
                WallSpec::Servo { stress } => positive(&format!("{key}.stress"), stress)?,
                WallSpec::Free { mass, load } => {
                    positive(&format!("{key}.mass"), mass)?;
                    within(&format!("{key}.load"), load, true, "must be a finite force in N")?;
                }
                WallSpec::Fixed | WallSpec::Open => {}
            }
        }

        let d = &self.dem;
        within(
            "dem.time_step_safety",
            d.time_step_safety,
            d.time_step_safety >= 1e-5 && d.time_step_safety <= 1.0,
            "must be in [1e-5, 1] (and the step at most 0.4 of the Rayleigh critical step, checked with the packing)",
        )?;
        if let Some(dt) = d.time_step {
            positive("dem.time_step", dt)?;
        }
        within(
            "dem.skin_fraction",
            d.skin_fraction,
            d.skin_fraction > 0.0 && d.skin_fraction <= 2.0,
            "must be in (0, 2] (a fraction of the largest diameter)",
        )?;
        for k in 0..3 {
            within(&format!("dem.gravity[{k}]"), d.gravity[k], true, "must be a finite acceleration in m/s^2")?;
        }
        match d.damping {
            DampingSpec::None => {}
            DampingSpec::Viscous { restitution } => {
                within("dem.damping.restitution", restitution, restitution > 0.0 && restitution <= 1.0, "must be in (0, 1]")?
            }
            DampingSpec::Local { fraction } => within("dem.damping.fraction", fraction, (0.0..1.0).contains(&fraction), "must be in [0, 1)")?,
        }

        if let ProtocolSpec::Compaction {
            stress_tolerance,
            unbalanced_tolerance,
            compaction_friction_deg,
            target_porosity,
            check_interval,
            servo_gain,
            max_wall_speed,
        } = &self.protocol.procedure
        {
            let tol = |k: &str, v: f64| within(k, v, v > 0.0 && v < 1.0, "must be in (0, 1)");
            tol("protocol.procedure.stress_tolerance", *stress_tolerance)?;
            tol("protocol.procedure.unbalanced_tolerance", *unbalanced_tolerance)?;
            if let Some(f) = compaction_friction_deg {
                friction_angle("protocol.procedure.compaction_friction_deg", *f)?;
            }
            if let Some(n) = target_porosity {
                tol("protocol.procedure.target_porosity", *n)?;
            }
            if *check_interval == 0 {
                return Err(bad("protocol.procedure.check_interval", 0, "must be >= 1"));
            }
            within("protocol.procedure.servo_gain", *servo_gain, *servo_gain > 0.0 && *servo_gain <= 1.0, "must be in (0, 1]")?;
            positive("protocol.procedure.max_wall_speed", *max_wall_speed)?;
            if !b.walls.as_array().iter().any(|w| matches!(w, WallSpec::Servo { .. })) {
                return Err(bad("protocol.procedure.kind", "\"compaction\"", "needs at least one wall with mode = \"servo\" in [box.walls]"));
            }
        }

        if let ProtocolSpec::Dynamics { servo_gain, max_wall_speed } = &self.protocol.procedure {
            within("protocol.procedure.servo_gain", *servo_gain, *servo_gain > 0.0 && *servo_gain <= 1.0, "must be in (0, 1]")?;
            positive("protocol.procedure.max_wall_speed", *max_wall_speed)?;
        }

        if self.protocol.initial == InitialSpec::Random {
            if g.count == 0 || g.count > limits::MAX_GRAINS {
                return Err(bad("grains.count", g.count, &format!("must be in [1, {}]", limits::MAX_GRAINS)));
            }
            let edge = b.size.iter().copied().fold(f64::INFINITY, f64::min);
            if d_max >= edge {
                return Err(bad(
                    "grains.diameter",
                    num(g.diameter),
                    &format!(
                        "the largest grain, d (1 + spread) = {d_max:e} m, must be smaller than the smallest box edge {edge:e} m \
                         (box.size): a diameter < {:e} m works",
                        edge / (1.0 + g.diameter_spread)
                    ),
                ));
            }
            let fraction = self.random_placement_fraction();
            if fraction > MAX_RANDOM_PLACEMENT_FRACTION {
                return Err(bad(
                    "grains.count",
                    g.count,
                    &format!(
                        "too many grains for the box: they would fill {:.1} % of the box volume, \
                         random placement without overlap needs at most {:.0} % (enlarge box.size or lower grains.count)",
                        100.0 * fraction,
                        100.0 * MAX_RANDOM_PLACEMENT_FRACTION
                    ),
                ));
            }
        }

        let ck = &self.checkpoint;
        if let Some(t) = ck.sim_interval {
            positive("checkpoint.sim_interval", t)?;
        }
        within("checkpoint.wall_interval_s", ck.wall_interval_s, ck.wall_interval_s >= 0.0, "must be >= 0 (0 = off)")?;

        if let Some(p) = &self.pores {
            within(
                "pores.entry_factor",
                p.entry_factor,
                p.entry_factor > 0.0 && p.entry_factor <= 10.0,
                "must be in (0, 10] (2 for inscribed radii, 1 for MS-P)",
            )?;
            within(
                "pores.surface_tension",
                p.surface_tension,
                p.surface_tension > 0.0 && p.surface_tension <= limits::MAX_SURFACE_TENSION,
                &format!("must be in (0, {}] N/m", limits::MAX_SURFACE_TENSION),
            )?;
            within("pores.final_ratio", p.final_ratio, p.final_ratio > 0.0 && p.final_ratio <= 50.0, "must be in (0, 50]")?;
            within("pores.wall_gap_fraction", p.wall_gap_fraction, p.wall_gap_fraction >= 0.0, "must be >= 0")?;
            within("pores.throat_length_floor", p.throat_length_floor, p.throat_length_floor >= 0.0, "must be >= 0 (in hydraulic diameters)")?;
            within("pores.halo_diameters", p.halo_diameters, p.halo_diameters >= 1.0, "must be >= 1")?;
            within("pores.regularity_tolerance", p.regularity_tolerance, p.regularity_tolerance >= 0.0, "must be >= 0 (0 = exact regularity)")?;
            if p.max_cells_per_unit < 1 {
                return Err(bad("pores.max_cells_per_unit", 0, "must be >= 1"));
            }
        }

        if let Some(f) = &self.flow {
            if self.pores.is_none() {
                return Err(bad("flow", "present", "needs a [pores] section (the flow runs on the pore units)"));
            }
            between("flow.viscosity", f.viscosity, limits::VISCOSITY, "Pa s")?;
            let pmax = limits::MAX_PRESSURE;
            let pressure_ok = |key: &str, p: f64| {
                within(key, p, p.abs() <= pmax, &format!("must be a finite pressure with |p| <= {pmax:e} Pa (1000 bar; beyond it water is not incompressible)"))
            };
            use crate::case::{FlowModel, WallFlow};
            let walls = f.walls.as_array();
            for (name, w) in ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"].iter().zip(&walls) {
                match w {
                    WallFlow::Water { pressure, table } => match (pressure, table) {
                        (Some(p), None) => pressure_ok(&format!("flow.walls.{name}.pressure"), *p)?,
                        (None, Some(rows)) => {
                            let key = format!("flow.walls.{name}.table");
                            if rows.is_empty() {
                                return Err(bad(&key, "[]", "needs at least one (time [s], pressure [Pa]) row"));
                            }
                            for (k, r) in rows.iter().enumerate() {
                                if !(r[0].is_finite() && r[1].is_finite() && r[1].abs() <= pmax) {
                                    return Err(bad(
                                        &key,
                                        format!("row {k} = {r:?}"),
                                        &format!("finite (time [s], pressure [Pa]) rows with |p| <= {pmax:e} Pa"),
                                    ));
                                }
                                if k > 0 && r[0] <= rows[k - 1][0] {
                                    return Err(bad(&key, format!("row {k} at t = {}", r[0]), "times must increase from row to row"));
                                }
                            }
                        }
                        _ => return Err(bad(&format!("flow.walls.{name}"), "water", "needs exactly one of `pressure` (Pa) or `table` ((t, p) rows)")),
                    },
                    WallFlow::Air { pressure: p_air } => {
                        pressure_ok(&format!("flow.walls.{name}.pressure"), *p_air)?;
                        if f.model == FlowModel::Saturated {
                            return Err(bad(&format!("flow.walls.{name}"), "air", "needs a two-phase model (flow.model = \"quasi_static\" or \"dynamic\")"));
                        }
                    }
                    WallFlow::NoFlow => {}
                }
            }
            let air: Vec<f64> = walls.iter().filter_map(|w| w.air_pressure()).collect();
            if air.windows(2).any(|w| w[0] != w[1]) {
                return Err(bad("flow.walls", format!("air pressures {air:?}"), "every air reservoir at one pressure (the air phase is not solved for)"));
            }
            if f.model != FlowModel::Saturated {
                let coupled = self.swelling.as_ref().is_some_and(|s| s.wetting == crate::case::Wetting::Pores);
                if self.run.max_steps > 0 && !coupled {
                    return Err(bad(
                        "run.max_steps",
                        self.run.max_steps,
                        "0 with a two-phase flow model: two-phase flow runs on a rigid packing; the grains move with the swelling coupling (swelling.wetting = \"pores\")",
                    ));
                }
                if air.is_empty() {
                    return Err(bad("flow.walls", "no air reservoir", "a two-phase model needs a wall with `kind = \"air\"`, where air enters"));
                }
                positive("flow.initial_pc", f.initial_pc)?;
                pressure_ok("flow.initial_pc", f.initial_pc)?;
            }
            let q = &f.quasi_static;
            if let crate::case::PcSteps::Events(word) = &q.steps {
                if word != "events" {
                    return Err(bad("flow.quasi_static.steps", word, "\"events\" or a list of capillary pressures [Pa]"));
                }
            }
            if let crate::case::PcSteps::List(pcs) = &q.steps {
                if pcs.is_empty() || pcs.iter().any(|p| !(p.is_finite() && *p > 0.0 && *p <= pmax)) || pcs.windows(2).any(|w| w[1] <= w[0]) {
                    return Err(bad("flow.quasi_static.steps", format!("{pcs:?}"), &format!("positive capillary pressures <= {pmax:e} Pa, ascending")));
                }
            }
            if let Some(p) = q.pc_max {
                positive("flow.quasi_static.pc_max", p)?;
                pressure_ok("flow.quasi_static.pc_max", p)?;
            }
            let d = &f.dynamic;
            within(
                "flow.dynamic.max_saturation_change",
                d.max_saturation_change,
                d.max_saturation_change > 0.0 && d.max_saturation_change <= 0.5,
                "must be in (0, 0.5]",
            )?;
            if d.max_picard_iterations == 0 || d.max_picard_iterations > 100 {
                return Err(bad("flow.dynamic.max_picard_iterations", d.max_picard_iterations, "must be in [1, 100]"));
            }
            within("flow.dynamic.picard_tolerance", d.picard_tolerance, d.picard_tolerance > 0.0 && d.picard_tolerance < 1.0, "must be in (0, 1)")?;
            positive("flow.dynamic.initial_time_step", d.initial_time_step)?;
            positive("flow.dynamic.min_time_step", d.min_time_step)?;
            within(
                "flow.dynamic.max_time_step",
                d.max_time_step,
                d.max_time_step >= d.initial_time_step && d.max_time_step >= d.min_time_step,
                "must be >= flow.dynamic.initial_time_step and >= flow.dynamic.min_time_step",
            )?;
            within(
                "flow.dynamic.residual_saturation",
                d.residual_saturation,
                d.residual_saturation > 0.0 && d.residual_saturation < 0.5,
                "must be in (0, 0.5): the immobile water left in a drained unit",
            )?;
            within(
                "flow.dynamic.film_floor",
                d.film_floor,
                d.film_floor >= 0.0 && d.film_floor <= 1.0,
                "must be in [0, 1] (a fraction of the saturated conductance)",
            )?;
            within("flow.dynamic.steady_rate", d.steady_rate, d.steady_rate > 0.0, "must be > 0 [1/s]")?;
            within("flow.dynamic.entry_margin", d.entry_margin, (0.0..=1.0).contains(&d.entry_margin), "must be in [0, 1]")?;
            if d.max_steps == 0 {
                return Err(bad("flow.dynamic.max_steps", 0, "must be >= 1"));
            }
            if let Some(c) = &f.clamp {
                within("flow.clamp.min", c.min, c.min >= 0.0, "must be >= 0")?;
                within("flow.clamp.max", c.max, c.max > c.min, "must be > flow.clamp.min")?;
            }
            f.solver.validate().map_err(|e| match e {
                crate::linalg::LinalgError::InvalidParameter { key, value, allowed } => bad(&format!("flow.solver.{key}"), value, &allowed),
                e => bad("flow.solver", e, "see docs/case-reference.md"),
            })?;
        }

        if let Some(sw) = &self.swelling {
            within("swelling.k0", sw.k0, sw.k0.is_finite() && (0.0..=1e4).contains(&sw.k0), "must be in [0, 1e4] [1/s]")?;
            within(
                "swelling.max_radius_ratio",
                sw.max_radius_ratio,
                sw.max_radius_ratio > 1.0 && sw.max_radius_ratio <= 10.0,
                "must be in (1, 10] (R_max / R0; the paper's SAP: 3.6)",
            )?;
            match sw.wetting {
                crate::case::Wetting::Submerged => {
                    if r.max_steps == 0 {
                        return Err(bad("run.max_steps", 0, ">= 1 with swelling.wetting = \"submerged\": the swelling bed is a DEM scene"));
                    }
                    if self.flow.is_some() || self.pores.is_some() {
                        return Err(bad(
                            "swelling.wetting",
                            "submerged",
                            "no [pores] or [flow] section: a submerged bed has unlimited water and no pore network (for swelling from the pore water: swelling.wetting = \"pores\")",
                        ));
                    }
                }
                crate::case::Wetting::Pores => {
                    let Some(f) = &self.flow else {
                        return Err(bad("swelling.wetting", "pores", "needs [pores] and [flow] with flow.model = \"dynamic\""));
                    };
                    if self.pores.is_none() || f.model != crate::case::FlowModel::Dynamic {
                        return Err(bad(
                            "swelling.wetting",
                            "pores",
                            "needs [pores] and [flow] with flow.model = \"dynamic\" (the coupled step is dynamic IMPES)",
                        ));
                    }
                    if !(1..=100_000).contains(&sw.max_dem_substeps) {
                        return Err(bad("swelling.max_dem_substeps", sw.max_dem_substeps, "must be in [1, 100000]"));
                    }
                }
            }
        }

        if let Some(f) = &self.forces {
            if f.dem_step_halvings > 20 {
                return Err(bad("forces.dem_step_halvings", f.dem_step_halvings, "must be in [0, 20]"));
            }
        }
        if self.forces.is_some_and(|f| f.fluid) {
            let coupled = self.swelling.as_ref().is_some_and(|s| s.wetting == crate::case::Wetting::Pores);
            let saturated = self.flow.as_ref().is_some_and(|f| f.model == crate::case::FlowModel::Saturated);
            if !(coupled || saturated) {
                return Err(bad(
                    "forces.fluid",
                    true,
                    "needs a coupled swelling scene (swelling.wetting = \"pores\") or a saturated solve (flow.model = \"saturated\"): the forces come from the pore pressures",
                ));
            }
        }

        let o = &self.output;
        positive("output.progress_interval_s", o.progress_interval_s)?;
        between("output.flow_snapshot_saturation", o.flow_snapshot_saturation, (0.0, 1.0), "(0 = off)")?;
        if o.timeseries_every == 0 {
            return Err(bad("output.timeseries_every", 0, "must be >= 1"));
        }
        Ok(())
    }

    /// Solid fraction the random placement would need: expected solid volume (over the diameter
    /// distribution) over the box volume; infinite when the largest grain is wider than the box.
    pub fn random_placement_fraction(&self) -> f64 {
        let g = &self.grains;
        let dmax = g.diameter * (1.0 + g.diameter_spread);
        if self.box_.size.iter().any(|&s| s <= dmax) {
            return f64::INFINITY;
        }
        let volume: f64 = self.box_.size.iter().product();
        g.count as f64 * mean_sphere_volume(g.diameter, g.diameter_spread) / volume
    }
}

/// Mean volume [m^3] of spheres whose diameter is uniform in d (1 +- spread): pi/6 E[D^3].
pub fn mean_sphere_volume(d: f64, spread: f64) -> f64 {
    // E[D^3] for D uniform on [a, b] is (b^4 - a^4) / (4 (b - a)).
    let e_d3 = if spread == 0.0 {
        d.powi(3)
    } else {
        let (a, b) = (d * (1.0 - spread), d * (1.0 + spread));
        (b.powi(4) - a.powi(4)) / (4.0 * (b - a))
    };
    std::f64::consts::PI / 6.0 * e_d3
}
