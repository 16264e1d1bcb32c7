//! Range checks on a parsed case, run before any work.

use super::{Case, DampingSpec, InitialSpec, ProtocolSpec, WallSet, WallSpec};
use std::path::PathBuf;

/// Largest solid fraction that random sequential placement without overlap reliably reaches.
/// Random sequential addition of equal spheres jams near 0.38 (Widom 1966; Talbot et al. 1991); we
/// stop at 0.30 so that placement never crawls towards the jamming limit.
pub const MAX_RANDOM_PLACEMENT_FRACTION: f64 = 0.30;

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
        Err(bad(key, value, "must be a finite number > 0"))
    }
}

/// `value` must be finite and inside the interval written in `allowed`, tested by `ok`.
fn within(key: &str, value: f64, ok: bool, allowed: &str) -> Result<(), CaseError> {
    if value.is_finite() && ok {
        Ok(())
    } else {
        Err(bad(key, value, allowed))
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
        if r.max_steps == 0 && self.pores.is_none() {
            return Err(bad("run.max_steps", 0, "must be >= 1 (0 only for a rigid scene with a [pores] section)"));
        }
        if let Some(t) = r.end_time {
            positive("run.end_time", t)?;
        }

        let g = &self.grains;
        positive("grains.diameter", g.diameter)?;
        within("grains.diameter_spread", g.diameter_spread, (0.0..1.0).contains(&g.diameter_spread), "must be in [0, 1)")?;
        positive("grains.density", g.density)?;
        positive("grains.young_modulus", g.young_modulus)?;
        poisson("grains.poisson_ratio", g.poisson_ratio)?;
        friction_angle("grains.friction_deg", g.friction_deg)?;
        within("grains.initial_speed", g.initial_speed, g.initial_speed >= 0.0, "must be a speed >= 0 in m/s")?;

        let b = &self.box_;
        for k in 0..3 {
            let axis = ["x", "y", "z"][k];
            positive(&format!("box.size[{k}] ({axis})"), b.size[k])?;
            within(&format!("box.origin[{k}] ({axis})"), b.origin[k], true, "must be a finite number")?;
        }
        if let Some(e) = b.wall_young_modulus {
            positive("box.wall_young_modulus", e)?;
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
        within("dem.time_step_safety", d.time_step_safety, d.time_step_safety > 0.0 && d.time_step_safety <= 1.0, "must be in (0, 1]")?;
        if let Some(dt) = d.time_step {
            positive("dem.time_step", dt)?;
        }
        within("dem.skin_fraction", d.skin_fraction, d.skin_fraction > 0.0 && d.skin_fraction <= 2.0, "must be in (0, 2] (a fraction of the largest diameter)")?;
        for k in 0..3 {
            within(&format!("dem.gravity[{k}]"), d.gravity[k], true, "must be a finite acceleration in m/s^2")?;
        }
        match d.damping {
            DampingSpec::None => {}
            DampingSpec::Viscous { restitution } => within(
                "dem.damping.restitution",
                restitution,
                restitution > 0.0 && restitution <= 1.0,
                "must be in (0, 1]",
            )?,
            DampingSpec::Local { fraction } => {
                within("dem.damping.fraction", fraction, (0.0..1.0).contains(&fraction), "must be in [0, 1)")?
            }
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
                return Err(bad(
                    "protocol.procedure.kind",
                    "\"compaction\"",
                    "needs at least one wall with mode = \"servo\" in [box.walls]",
                ));
            }
        }

        if self.protocol.initial == InitialSpec::Random {
            if g.count == 0 {
                return Err(bad("grains.count", 0, "must be >= 1"));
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
            positive("pores.entry_factor", p.entry_factor)?;
            positive("pores.surface_tension", p.surface_tension)?;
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
            positive("flow.viscosity", f.viscosity)?;
            use crate::case::{FlowModel, WallFlow};
            let walls = f.walls.as_array();
            for (name, w) in ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"].iter().zip(&walls) {
                match w {
                    WallFlow::Water { pressure, table } => match (pressure, table) {
                        (Some(p), None) => within(&format!("flow.walls.{name}.pressure"), *p, true, "must be a finite pressure [Pa]")?,
                        (None, Some(rows)) => {
                            let key = format!("flow.walls.{name}.table");
                            if rows.is_empty() {
                                return Err(bad(&key, "[]", "needs at least one (time [s], pressure [Pa]) row"));
                            }
                            for (k, r) in rows.iter().enumerate() {
                                if !(r[0].is_finite() && r[1].is_finite()) {
                                    return Err(bad(&key, format!("row {k} = {r:?}"), "finite (time [s], pressure [Pa]) rows"));
                                }
                                if k > 0 && r[0] <= rows[k - 1][0] {
                                    return Err(bad(&key, format!("row {k} at t = {}", r[0]), "times must increase from row to row"));
                                }
                            }
                        }
                        _ => return Err(bad(&format!("flow.walls.{name}"), "water", "needs exactly one of `pressure` (Pa) or `table` ((t, p) rows)")),
                    },
                    WallFlow::Air { pressure } => {
                        within(&format!("flow.walls.{name}.pressure"), *pressure, true, "must be a finite pressure [Pa]")?;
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
                if self.run.max_steps > 0 {
                    return Err(bad(
                        "run.max_steps",
                        self.run.max_steps,
                        "0 with a two-phase flow model: two-phase flow runs on a rigid packing; the grains move with the swelling coupling",
                    ));
                }
                if air.is_empty() {
                    return Err(bad("flow.walls", "no air reservoir", "a two-phase model needs a wall with `kind = \"air\"`, where air enters"));
                }
                positive("flow.initial_pc", f.initial_pc)?;
            }
            let q = &f.quasi_static;
            if let crate::case::PcSteps::Events(word) = &q.steps {
                if word != "events" {
                    return Err(bad("flow.quasi_static.steps", word, "\"events\" or a list of capillary pressures [Pa]"));
                }
            }
            if let crate::case::PcSteps::List(pcs) = &q.steps {
                if pcs.is_empty() || pcs.iter().any(|p| !(p.is_finite() && *p > 0.0)) || pcs.windows(2).any(|w| w[1] <= w[0]) {
                    return Err(bad("flow.quasi_static.steps", format!("{pcs:?}"), "positive capillary pressures [Pa], ascending"));
                }
            }
            if let Some(p) = q.pc_max {
                positive("flow.quasi_static.pc_max", p)?;
            }
            let d = &f.dynamic;
            within("flow.dynamic.max_saturation_change", d.max_saturation_change, d.max_saturation_change > 0.0 && d.max_saturation_change <= 0.5, "must be in (0, 0.5]")?;
            if d.max_picard_iterations == 0 || d.max_picard_iterations > 100 {
                return Err(bad("flow.dynamic.max_picard_iterations", d.max_picard_iterations, "must be in [1, 100]"));
            }
            within("flow.dynamic.picard_tolerance", d.picard_tolerance, d.picard_tolerance > 0.0 && d.picard_tolerance < 1.0, "must be in (0, 1)")?;
            positive("flow.dynamic.initial_time_step", d.initial_time_step)?;
            positive("flow.dynamic.min_time_step", d.min_time_step)?;
            within("flow.dynamic.max_time_step", d.max_time_step, d.max_time_step >= d.initial_time_step && d.max_time_step >= d.min_time_step, "must be >= flow.dynamic.initial_time_step and >= flow.dynamic.min_time_step")?;
            within("flow.dynamic.residual_saturation", d.residual_saturation, d.residual_saturation > 0.0 && d.residual_saturation < 0.5, "must be in (0, 0.5): the immobile water left in a drained unit")?;
            within("flow.dynamic.film_floor", d.film_floor, d.film_floor >= 0.0 && d.film_floor <= 1.0, "must be in [0, 1] (a fraction of the saturated conductance)")?;
            within("flow.dynamic.steady_rate", d.steady_rate, d.steady_rate > 0.0, "must be > 0 [1/s]")?;
            within("flow.dynamic.entry_margin", d.entry_margin, (0.0..=1.0).contains(&d.entry_margin), "must be in [0, 1]")?;
            if d.max_steps == 0 {
                return Err(bad("flow.dynamic.max_steps", 0, "must be >= 1"));
            }
            if let Some(c) = &f.clamp {
                within("flow.clamp.min", c.min, c.min >= 0.0, "must be >= 0")?;
                within("flow.clamp.max", c.max, c.max > c.min, "must be > flow.clamp.min")?;
            }
            f.solver.validate().map_err(|e| bad("flow.solver", e, "see docs/case-reference.md"))?;
        }

        if let Some(sw) = &self.swelling {
            within("swelling.k0", sw.k0, sw.k0.is_finite() && (0.0..=1e4).contains(&sw.k0), "must be in [0, 1e4] [1/s]")?;
            within(
                "swelling.max_radius_ratio",
                sw.max_radius_ratio,
                sw.max_radius_ratio > 1.0 && sw.max_radius_ratio <= 10.0,
                "must be in (1, 10] (R_max / R0; the paper's SAP: 3.6)",
            )?;
            if self.grains.diameter_spread > 0.0 {
                return Err(bad(
                    "grains.diameter_spread",
                    self.grains.diameter_spread,
                    "0 with [swelling]: R_max is max_radius_ratio x grains.diameter / 2 for every grain (per-grain dry radii are not kept yet)",
                ));
            }
            match sw.wetting {
                crate::case::Wetting::Submerged => {
                    if r.max_steps == 0 {
                        return Err(bad("run.max_steps", 0, ">= 1 with swelling.wetting = \"submerged\": the swelling bed is a DEM scene"));
                    }
                    if self.flow.is_some() || self.pores.is_some() {
                        return Err(bad(
                            "swelling.wetting",
                            "submerged",
                            "no [pores] or [flow] section: a submerged bed has unlimited water and no pore network (swelling from the pore water is not available yet)",
                        ));
                    }
                }
            }
        }

        let o = &self.output;
        positive("output.progress_interval_s", o.progress_interval_s)?;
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
