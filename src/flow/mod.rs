//! Flow on the pore-unit network. This stage: the saturated (single-phase) pressure system, Eq. 3 of
//! Sweijen et al. (2020) without volume change, solved over all ranks with hypre, and the boundary
//! fluxes and intrinsic permeability that follow from it.
//!
//! **Model.** Water flows through the throat between units i and j at Q_ij = k_ij (p_i - p_j)
//! [m^3/s], with the PFV saturated conductance k_ij = sum over the throat's facets of
//! A_f R_h^2 / (2 mu L) (docs/method.md §7.1; [`crate::pore::Throat::conductance_factor`] / mu). Mass balance of
//! every unit that is not held at a fixed pressure, sum_j k_ij (p_i - p_j) = 0, gives A p = b with A
//! the weighted graph Laplacian. Units touching a wall with an imposed pressure are Dirichlet units:
//! their rows are d_i p_i = d_i P_wall with d_i = sum_j k_ij (weighted like the other rows in the
//! residual norm, so that the relative residual measures the free rows too), and their columns are moved to the right-hand side
//! of their free neighbours, which keeps A symmetric positive definite. Walls with no condition are
//! impermeable.
//!
//! **Clusters without a boundary condition** (units that no path of conducting throats links to a
//! Dirichlet unit) make A singular. They are found over all ranks before assembly
//! ([`clusters::clusters`]) and are either an error naming how many units they hold (default) or
//! left out of the system (`floating = "exclude"`: their pressure is not defined and is written as
//! 0 with a flag).
//!
//! **Across steps.** [`SaturatedSolver`] keeps the network view and the [`PressureSystem`] (hypre
//! matrix, vectors, solver with its AMG setup) between solves; [`FlowNetwork`] is one rank's view of
//! the units and throats, with the halo exchange of per-unit values.
//!
//! **Clamping** (optional, off by default; the reference code clamps by default): every throat's
//! conductance is limited to [min, max] x K_g, K_g = L_mean V_void / (8 mu S_solid), with L_mean the
//! mean throat length, V_void the network's void volume and S_solid the grains' surface.
//!
//! **Permeability.** With a pressure drop dP between two opposite walls a distance L apart and a
//! cross-section A, K = Q mu L / (A dP), Q the flow rate out through the low-pressure wall.

use crate::linalg::LinalgError;
use thiserror::Error;

pub mod clusters;
pub mod dynamic;
pub mod forces;
pub mod network;
pub mod quasi_static;
pub mod saturated;
pub mod system;
pub mod two_phase;

pub use network::FlowNetwork;
pub use saturated::{solve_saturated, SaturatedFlow, SaturatedSolver};
pub use system::{PressureSystem, SystemReport};
pub use dynamic::{DynamicFlow, Sources};
pub use two_phase::{water_in_cells, Figures, Role, Truncation, TwoPhase, UnitPhase, UnitState, WaterBook, WATER_TOLERANCE};

#[derive(Debug, Error)]
pub enum FlowError {
    #[error(transparent)]
    Linalg(#[from] LinalgError),
    #[error(
        "{units} pore units in {clusters} cluster(s) have no path to a wall with an imposed pressure, so their \
         pressure is undefined; give a wall a pressure, or set `flow.floating = \"exclude\"`"
    )]
    FloatingCluster { units: usize, clusters: usize },
    #[error("no wall has an imposed pressure (`flow.walls`): the saturated system has no solution")]
    NoDirichlet,
    #[error(
        "pore unit {unit} touches both a water reservoir (flow.walls.{water}) and an air reservoir \
         (flow.walls.{air}); give the two reservoirs walls that do not meet"
    )]
    ReservoirsMeet { unit: u64, water: &'static str, air: &'static str },
    #[error(
        "`flow.initial_pc` = {initial_pc} Pa is below the threshold pressure of every pore unit touching \
         the air reservoir, so no air can enter; the lowest is {lowest:.6e} Pa: set flow.initial_pc above it"
    )]
    NoAirEntry { initial_pc: f64, lowest: f64 },
    #[error(
        "the flow step at t = {time:.6e} s would have to be shorter than {dt:.3e} s (flow.dynamic.min_time_step = \
         {min:.3e} s) {}; raise the step floor or loosen the step control",
        step_blame(*.unit)
    )]
    StepTooShort {
        dt: f64,
        min: f64,
        /// The unit whose bound forced the step down; `u64::MAX` when no single unit did.
        unit: u64,
        time: f64,
    },
    #[error(
        "the pressure system at t = {time:.6e} s could not be solved even with a step of {dt:.3e} s (the floor \
         flow.dynamic.min_time_step halved once more): {source}. It is nearly singular: units cut off by air with little \
         storage, as a bed squeezed beyond the pore geometry's range makes (docs/method.md §10.3, failed solves; §12.6)"
    )]
    SolveAtFloor {
        time: f64,
        dt: f64,
        source: LinalgError,
    },
    #[error("the water balance is off by {error:.3e} of the initial water (allowed {tolerance:.0e}, docs/method.md §9.7): {terms}")]
    WaterBalance { error: f64, tolerance: f64, terms: String },
    #[error(
        "the water in the cells (void volume times their unit's saturation), {in_cells:.12e} m^3, differs from the water \
         in the units, {in_units:.12e} m^3, by {rel:.3e} of the void volume {void:.6e} m^3 (allowed {tolerance:.0e}, \
         docs/method.md §9.7)"
    )]
    WaterInCells { in_cells: f64, in_units: f64, void: f64, rel: f64, tolerance: f64 },
    #[error("pore unit {unit} has a non-finite {what} after the flow step to t = {time:.6e} s (the stiffest part of the scene; see its summary.json)")]
    NonFinite { unit: u64, what: &'static str, time: f64 },
}

#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Permeability {
    /// K [m^2].
    pub k_m2: f64,
    /// Flow rate out through the low-pressure wall [m^3/s].
    pub flow_rate_m3_s: f64,
    /// Flow rate in through the high-pressure wall [m^3/s].
    pub inflow_m3_s: f64,
    /// Axis of the flow (0, 1, 2).
    pub axis: usize,
    /// Length between the two walls \[m\] and cross-section [m^2].
    pub length_m: f64,
    pub area_m2: f64,
    /// Pressure drop \[Pa\].
    pub pressure_drop_pa: f64,
}

/// Kozeny-Carman permeability [m^2] of a packing of spheres of diameter `d` \[m\] at `porosity` n:
/// K = d^2 n^3 / (180 (1 - n)^2) (Carman 1937, Kozeny constant 5 with specific surface 6 / d).
pub fn kozeny_carman(d: f64, porosity: f64) -> f64 {
    d * d * porosity.powi(3) / (180.0 * (1.0 - porosity).powi(2))
}

/// What forced a flow step below its floor, for [`FlowError::StepTooShort`]: a unit's bounds, or
/// (`u64::MAX`) the iteration itself.
fn step_blame(unit: u64) -> String {
    if unit == u64::MAX {
        "for the Newton iteration and the linear solve to converge and every unit's saturation change to stay \
         within flow.dynamic.max_saturation_change (no single pore unit bounds it)"
            .to_string()
    } else {
        format!("to keep pore unit {unit} within its bounds")
    }
}

#[cfg(test)]
mod tests {
    use super::FlowError;

    /// Regression (found by `tests/fuzz_cases.rs`): a step that no single unit forced down named
    /// "pore unit 18446744073709551615", the `u64::MAX` that stands for none.
    #[test]
    fn a_step_floor_without_a_unit_names_none() {
        let e = FlowError::StepTooShort { dt: 6.25e-13, min: 1e-12, unit: u64::MAX, time: 1e-6 }.to_string();
        assert!(!e.contains(&u64::MAX.to_string()) && e.contains("no single pore unit"), "{e}");
        let e = FlowError::StepTooShort { dt: 6.25e-13, min: 1e-12, unit: 7, time: 1e-6 }.to_string();
        assert!(e.contains("pore unit 7 within its bounds"), "{e}");
    }

    #[test]
    fn kozeny_carman_hand_value() {
        // d = 460 um, n = 0.38: 2.116e-7 * 0.054872 / (180 * 0.3844) = 1.678e-10 m^2 (docs/paper-consistency.md).
        let k = super::kozeny_carman(460e-6, 0.38);
        assert!((k / 1.6781e-10 - 1.0).abs() < 1e-4, "{k}");
    }
}
