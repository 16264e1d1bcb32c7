//! Typed case files.
//!
//! A case is a TOML file read with serde into the structs below. Every struct denies unknown keys and
//! every field has a documented SI default, so a short case file states only what differs from the
//! defaults. [`Case::validate`] checks ranges before any work starts; its errors name the key, the
//! value and the allowed range.
//!
//! Units: SI throughout (m, kg, s, Pa). Angles are given in degrees only here, in fields named `*_deg`,
//! and converted once by the accessors.

mod tables;
mod validate;

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

pub use tables::key_at;
pub use validate::{limits, mean_sphere_volume, CaseError, MAX_RANDOM_PLACEMENT_FRACTION};

/// A whole case file.
#[derive(Debug, Clone, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Case {
    /// Name, seed and run length.
    pub run: RunSection,
    /// Grain population and grain material.
    pub grains: GrainSection,
    /// The box: its initial extent and its six walls.
    #[serde(rename = "box")]
    pub box_: BoxSection,
    /// DEM controls: time step, neighbour list, damping, gravity.
    pub dem: DemSection,
    /// What the run does.
    pub protocol: ProtocolSection,
    /// What the run writes.
    pub output: OutputSection,
    /// When the run writes restartable checkpoints.
    pub checkpoint: CheckpointSection,
    /// The pore-unit assembly, built on the final packing; absent = no pore network.
    pub pores: Option<PoresSection>,
    /// Saturated flow through the pore units (needs `[pores]`); absent = no flow solve.
    pub flow: Option<FlowSection>,
    /// Swelling of the grains (Eq. 12); absent = the grains keep their size.
    pub swelling: Option<SwellingSection>,
    /// Forces of the fluids on the grains (issue 14); absent = none (the paper's model).
    pub forces: Option<ForcesSection>,
}

/// Forces of the fluids on the skeleton (`docs/method.md` §12): the pore pressures on the grains'
/// sections and the throats' drag, `flow::forces`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ForcesSection {
    /// Whether the fluids push on the grains: in a coupled swelling scene the forces act in the
    /// DEM over each coupling interval, the water's drag implicit in its steps; in a saturated
    /// solve they are computed and reported
    /// (`summary.json`: `fluid_force_on_grains_n`, `fluid_force_on_walls_n`). Default false.
    pub fluid: bool,
    /// What the fluids of a unit with an interface press on its grains with (docs/method.md
    /// §12.4). Default `"water"`.
    pub interface: InterfacePressure,
    /// In a coupled scene, how many times a coupling interval may halve the DEM step when one
    /// step of the case's is beyond the stable interval of the menisci's stiffness held over it
    /// (docs/method.md §12.5); beyond that the run stops with an error. 0 = stop at once.
    /// Default 6 (a step down to 1/64 of the case's), in [0, 20].
    pub dem_step_halvings: u32,
}

impl Default for ForcesSection {
    fn default() -> Self {
        Self { fluid: false, interface: InterfacePressure::default(), dem_step_halvings: 6 }
    }
}

/// The pressure a pore unit with an air-water interface exerts on its grains (docs/method.md
/// §12.4), p_a less a suction, with p_a the air's, p_w the unit's water pressure, s its saturation
/// and pc(s) its capillary law. At fixed water, a squeeze raises s; a law whose suction grows with s
/// pulls a grain that squeezes the unit further in (a negative stiffness).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum InterfacePressure {
    /// p_w, its suction no more than the largest entry pressure of the unit's open throats towards
    /// the air: the water is continuous with its wet neighbours', and meets the air in menisci
    /// across the throats to the drained units, which hold no more than their entry pressure. Its suction falls as
    /// the unit fills: stable.
    #[default]
    Water,
    /// s p_w + (1 - s) p_a: the wetted fraction s of the unit's surface sees the water (Bishop's
    /// effective stress with chi = s). Its suction s pc(s) grows with s for the paper's law
    /// (Eq. 1): a negative stiffness at every interface unit, which ejects the weakly held grains
    /// at a free top (docs/results.md).
    Wetted,
    /// p_a - pc(1): the unit holds its grains with the suction at which it is full, whatever its
    /// water. No stiffness of its saturation, but a jump against the water of its saturated
    /// neighbours.
    Full,
}

/// Where the water a swelling grain takes in comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Wetting {
    /// The bed is submerged in excess water: every grain is wetted all round (f_w = 1) and the
    /// water is unlimited; no pore network and no flow solve.
    Submerged,
    /// The grains take the pore water (the paper's model): f_w of a grain is its surface in wet
    /// pore units over its surface in all units, and the water it takes leaves the wet units
    /// around it. Needs `[pores]` and `flow.model = "dynamic"`.
    Pores,
}

/// Swelling of the grains by the first-order law of Eq. 12, dR/dt = f_w k0 (R_max - R)
/// (`docs/method.md` §10).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwellingSection {
    /// Rate constant k0 [1/s]. Default 1 (the paper's runs #1 and #3).
    pub k0: f64,
    /// Largest radius over the dry radius, R_max / R0 [-]. Default 3.6 (the paper). Each grain's
    /// dry radius R0 is the radius it starts with.
    pub max_radius_ratio: f64,
    /// Where the water comes from. Default `"submerged"`.
    pub wetting: Wetting,
    /// With `wetting = "pores"`: the most DEM steps inside one flow step (the coupled interval is
    /// a whole number of DEM steps, at most the flow's own step; docs/method.md §10.3). Default 200.
    pub max_dem_substeps: u64,
}

impl Default for SwellingSection {
    fn default() -> Self {
        Self { k0: 1.0, max_radius_ratio: 3.6, wetting: Wetting::Submerged, max_dem_substeps: 200 }
    }
}

/// Flow condition of one wall (docs/method.md §9.2), the table `{ kind = "...", ... }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "tables::WallFlowTable", into = "tables::WallFlowTable")]
pub enum WallFlow {
    /// Impermeable to water and air (default).
    NoFlow,
    /// A water reservoir behind a water-wet membrane: the units touching the wall hold the
    /// reservoir's water pressure and never let air through. Either a constant `pressure` \[Pa\] or a
    /// `table` of (time \[s\], pressure \[Pa\]) rows, interpolated linearly and held constant beyond
    /// its ends.
    Water { pressure: Option<f64>, table: Option<Vec<[f64; 2]>> },
    /// An air reservoir at `pressure` \[Pa\] (default 0, the reference of every water pressure): air
    /// enters a unit touching the wall when the capillary pressure exceeds the unit's threshold
    /// pressure. No water flows through the wall.
    Air { pressure: f64 },
}

impl Default for WallFlow {
    fn default() -> Self {
        WallFlow::NoFlow
    }
}

impl WallFlow {
    /// Water pressure of a water reservoir at time `t` \[Pa\]; `None` for other walls.
    pub fn water_pressure(&self, t: f64) -> Option<f64> {
        match self {
            WallFlow::Water { pressure: Some(p), .. } => Some(*p),
            WallFlow::Water { table: Some(rows), .. } => Some(interpolate(rows, t)),
            _ => None,
        }
    }

    /// Air pressure of an air reservoir \[Pa\]; `None` for other walls.
    pub fn air_pressure(&self) -> Option<f64> {
        match self {
            WallFlow::Air { pressure } => Some(*pressure),
            _ => None,
        }
    }
}

/// Linear interpolation in a table of (x, y) rows sorted by x, constant beyond its ends.
pub fn interpolate(rows: &[[f64; 2]], x: f64) -> f64 {
    match rows.iter().position(|r| r[0] > x) {
        None => rows.last().map_or(0.0, |r| r[1]),
        Some(0) => rows[0][1],
        Some(k) => {
            let (a, b) = (rows[k - 1], rows[k]);
            a[1] + (b[1] - a[1]) * (x - a[0]) / (b[0] - a[0])
        }
    }
}

/// Flow conditions of the six walls.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowWalls {
    pub x_min: WallFlow,
    pub x_max: WallFlow,
    pub y_min: WallFlow,
    pub y_max: WallFlow,
    pub z_min: WallFlow,
    pub z_max: WallFlow,
}

impl FlowWalls {
    pub fn as_array(&self) -> [WallFlow; 6] {
        [self.x_min.clone(), self.x_max.clone(), self.y_min.clone(), self.y_max.clone(), self.z_min.clone(), self.z_max.clone()]
    }
}

/// What to do with pore units that no conducting path links to an imposed pressure.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FloatingClusters {
    /// Stop with an error naming how many units they hold (default).
    Error,
    /// Leave them out of the system (they carry no flow).
    Exclude,
}

/// Bounds of the optional conductance clamp, as multiples of K_g (docs/method.md §7.5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ConductanceClamp {
    pub min: f64,
    pub max: f64,
}

impl Default for ConductanceClamp {
    fn default() -> Self {
        // The reference implementation's bounds.
        Self { min: 1e-4, max: 1e2 }
    }
}

/// Which flow model runs on the pore units (docs/method.md §7, §9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FlowModel {
    /// One steady single-phase solve (Eq. 3) at the end of the run: pressures, fluxes, permeability.
    Saturated,
    /// Quasi-static drainage by invasion percolation from the air reservoir (the limit
    /// tau_flow << tau_abs of the paper's Fig. 5): the whole pc-S curve.
    QuasiStatic,
    /// Dynamic two-phase flow by IMPES (Eqs. 3-11), in time.
    Dynamic,
}

/// How the dynamic model chooses its time step (docs/method.md §9.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TimeStepRule {
    /// Accuracy-controlled: a bound on each unit's saturation change and on the mismatch of its
    /// pressure with its pc(s) curve per step, bounds never crossed (the step is redone shorter).
    Accuracy,
    /// The reference code's rule: the time until the next unit reaches a threshold (its threshold
    /// saturation, empty, full), for comparison.
    Reference,
}

/// The pc sequence of a quasi-static drainage.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum PcSteps {
    /// `"events"`: the exact event-driven sequence, each invasion at the next lowest entry
    /// pressure the air can reach.
    Events(String),
    /// A list of imposed capillary pressures \[Pa\], ascending; at each, every throat the air can
    /// reach with a lower entry pressure is invaded.
    List(Vec<f64>),
}

/// The quasi-static drainage (`flow.model = "quasi_static"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct QuasiStaticSection {
    /// The pc sequence: `"events"` (default) or a list of pressures \[Pa\].
    pub steps: PcSteps,
    /// A cluster of saturated units cut off from every water reservoir keeps its water (default
    /// true).
    pub trapping: bool,
    /// Capillary pressure at which the drainage ends \[Pa\]; absent = after the last invasion the
    /// air can make (the residual state).
    pub pc_max: Option<f64>,
}

impl Default for QuasiStaticSection {
    fn default() -> Self {
        Self { steps: PcSteps::Events("events".into()), trapping: true, pc_max: None }
    }
}

/// The dynamic two-phase flow (`flow.model = "dynamic"`, docs/method.md §9.3-§9.7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DynamicSection {
    /// Time-step rule.
    pub time_step: TimeStepRule,
    /// Largest change of water in one unit in one step, over the larger of its void volume and
    /// the mean void volume of the units [-]. Default 0.05.
    pub max_saturation_change: f64,
    /// Most Newton iterations (linear solves) of one step (docs/method.md §9.3): 1 is the
    /// linearised IMPES of the paper's Eq. 9; more iterate the storage on each unit's pc(s) curve,
    /// in the mass-conservative form of Celia et al. (1990), until the step's water balance closes
    /// on the curves to `picard_tolerance`. Default 12; a step that does not converge is redone at
    /// half the length.
    pub max_picard_iterations: u32,
    /// Convergence of the iteration: for every interface unit, the difference between the
    /// saturation the fluxes leave in it and the saturation of its curve at the new pressure (the
    /// residual of its water balance on the curve), or the pressure change over P_thr that would
    /// close it, whichever is smaller [-]. Default 1e-3. The water itself is conserved whatever the
    /// tolerance (flux form); the tolerance sets how far the fluxes may be from the curves.
    pub picard_tolerance: f64,
    /// First time step \[s\]. Default 1e-6.
    pub initial_time_step: f64,
    /// Largest time step \[s\]. Default 1e-2.
    pub max_time_step: f64,
    /// Smallest time step \[s\]: a step that would have to be shorter stops the run with an error
    /// naming the unit. Default 1e-12.
    pub min_time_step: f64,
    /// Residual saturation floor s_min [-]: a unit that drains to it holds its remaining water
    /// immobile and leaves the pressure system. Default 1e-3 (the reference code; the paper's text
    /// says 1e-6).
    pub residual_saturation: f64,
    /// Floor of the film conductance, as a fraction of the throat's saturated conductance [-].
    /// Default 1e-6.
    pub film_floor: f64,
    /// Steady state: the run ends when the global saturation changes by less than this per second
    /// [1/s] in a step without events. Default 1e-4.
    pub steady_rate: f64,
    /// Cap on the number of flow steps. Default 10 000 000.
    pub max_steps: u64,
    /// Margin of the entry test [-]: a unit is invaded when p_air - p exceeds the entry pressure by
    /// this fraction (docs/method.md §9.5). Default 1e-2: it keeps decisions clear of the solver's
    /// round-off (the same on any rank count) and keeps a unit that a through-flow holds right at
    /// its entry pressure from being invaded and refilled at every step. 0 = the bare test.
    pub entry_margin: f64,
    /// Reproduce the reference code's lag: the pressure of an interface unit is set from its
    /// saturation of the previous step (docs/method.md §9.8). Default false.
    pub legacy_pc_lag: bool,
    /// Freeze each unit's threshold pressure at its initial value (the reference code). Default
    /// false: pc(s) follows the unit's volume.
    pub freeze_threshold_pressure: bool,
    /// Give every saturated neighbour of a unit that drained to the floor an interface without an
    /// entry test (a side rule of the reference code). Default false.
    pub invade_neighbours_of_drained: bool,
}

impl Default for DynamicSection {
    fn default() -> Self {
        Self {
            time_step: TimeStepRule::Accuracy,
            max_saturation_change: 0.05,
            max_picard_iterations: 12,
            picard_tolerance: 1e-3,
            initial_time_step: 1e-6,
            max_time_step: 1e-2,
            min_time_step: 1e-12,
            residual_saturation: 1e-3,
            film_floor: 1e-6,
            steady_rate: 1e-4,
            max_steps: 10_000_000,
            entry_margin: 1e-2,
            legacy_pc_lag: false,
            freeze_threshold_pressure: false,
            invade_neighbours_of_drained: false,
        }
    }
}

/// Flow on the pore units: the saturated solve, the quasi-static drainage or the dynamic
/// two-phase flow, with hypre.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FlowSection {
    /// The flow model. Default `"saturated"`.
    pub model: FlowModel,
    /// Water viscosity mu [Pa s]; default 1e-3 (water at 20 C; the reference code's default is 1).
    pub viscosity: f64,
    /// Per-wall conditions; walls not given are impermeable.
    pub walls: FlowWalls,
    /// Initial capillary pressure of the units touching an air reservoir \[Pa\] (two-phase models;
    /// the rest of the packing starts saturated at the water pressure p_air - initial_pc).
    /// Default 2500 Pa (the paper, Sect. 3.2).
    pub initial_pc: f64,
    /// Clamp the throat conductances (off by default; `clamp = {}` gives the reference bounds).
    pub clamp: Option<ConductanceClamp>,
    /// Units without a path to an imposed pressure (saturated model).
    pub floating: FloatingClusters,
    /// Linear solver (hypre BoomerAMG-PCG by default; `method = { type = "direct" }` on one rank).
    pub solver: crate::linalg::SolverSettings,
    /// The quasi-static drainage.
    pub quasi_static: QuasiStaticSection,
    /// The dynamic two-phase flow.
    pub dynamic: DynamicSection,
}

impl Default for FlowSection {
    fn default() -> Self {
        Self {
            model: FlowModel::Saturated,
            viscosity: 1e-3,
            walls: FlowWalls::default(),
            initial_pc: 2500.0,
            clamp: None,
            floating: FloatingClusters::Error,
            solver: crate::linalg::SolverSettings::default(),
            quasi_static: QuasiStaticSection::default(),
            dynamic: DynamicSection::default(),
        }
    }
}

/// How the wall regions enter the pore network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum WallCells {
    /// The void between the outermost grains and each wall is part of the network (default).
    InNetwork,
    /// Cells that touch a wall are left out, as in the reference implementation (for comparison).
    Excluded,
}

/// Which radius a throat gets (docs/method.md §4.6).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ThroatRadiusModel {
    /// Circle in the facet tangent to the three sphere sections (default; entry pressure 2 gamma / r).
    Inscribed,
    /// Mayer-Stowe-Princen radius of the facet (entry pressure gamma / r with factor 1).
    MayerStowePrincen,
}

/// Several facets between the same two pore units (docs/method.md §6.7).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MultiFacet {
    /// Sum the conductances and fluid areas, keep the largest radius (default).
    Combine,
    /// Keep only the first facet in canonical order (close to the reference code).
    First,
}

/// The pore-unit assembly: triangulation, cell geometry, merging into pore units.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoresSection {
    /// Whether the wall regions are part of the network.
    pub walls: WallCells,
    /// Throat radius model.
    pub throat_radius: ThroatRadiusModel,
    /// Entry-pressure factor c in P_e = c gamma / r; default 2 (the paper's 2 gamma / r).
    pub entry_factor: f64,
    /// Air-water surface tension [N/m]; default 0.0728 (water at 20 C).
    pub surface_tension: f64,
    /// Merge tetrahedra into pore units (docs/method.md §6.2); false = every cell is a unit.
    pub merge: bool,
    /// Largest number of cells a unit may reach before it stops growing; default 20 (docs/method.md §6.2).
    pub max_cells_per_unit: u32,
    /// Final merge criterion rho_max (throat radius over body radius); default 0.9.
    pub final_ratio: f64,
    /// Combination rule for several facets between two units.
    pub multi_facet: MultiFacet,
    /// A grain whose surface is closer to a wall than this fraction of its radius gets a wall vertex
    /// on that wall (its projection); default 1.
    pub wall_gap_fraction: f64,
    /// Width of the triangulation halo on each side of a rank's slab, in largest grain diameters;
    /// default 4 (checked: a too thin halo is an error, not a wrong mesh).
    pub halo_diameters: f64,
    /// Floor of a facet's throat length, in hydraulic diameters 2 R_h; default 1. The length is the
    /// distance between the two cells' power centres, which vanishes for nearly cospherical cells
    /// and would make their conductance A_f R_h^2 / (2 mu L) arbitrarily large (the reference code
    /// floors it at 1e-6 hydraulic diameters, which leaves conductances over 14 decades here).
    pub throat_length_floor: f64,
    /// How far the kept triangulation may drift from the regular triangulation of moved and grown
    /// grains before the assembly is rebuilt: the largest power violation of a kept facet, in units
    /// of the cell's squared size [-] (docs/method.md §3.5). Default 1e-3: exact ties of the wall
    /// construction that a motion of a hair resolves the other way do not force a rebuild, a
    /// facet that is clearly the wrong one does. 0 = the exact criterion. A cell that turns over
    /// always forces a rebuild.
    pub regularity_tolerance: f64,
    /// Also write the tetrahedral mesh with cell data.
    pub write_mesh: bool,
}

impl Default for PoresSection {
    fn default() -> Self {
        Self {
            walls: WallCells::InNetwork,
            throat_radius: ThroatRadiusModel::Inscribed,
            entry_factor: 2.0,
            surface_tension: 0.0728,
            merge: true,
            max_cells_per_unit: 20,
            final_ratio: 0.9,
            multi_facet: MultiFacet::Combine,
            wall_gap_fraction: 1.0,
            halo_diameters: 4.0,
            throat_length_floor: 1.0,
            regularity_tolerance: 1e-3,
            write_mesh: false,
        }
    }
}

/// Checkpoints: written atomically to `DIR/checkpoint.h5` whenever one of the intervals has passed,
/// and on SIGINT or SIGTERM before the run exits.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CheckpointSection {
    /// Steps between checkpoints; 0 = not by steps.
    pub every_steps: u64,
    /// Simulated time between checkpoints \[s\]; absent = not by simulated time.
    pub sim_interval: Option<f64>,
    /// Wall-clock time between checkpoints \[s\]; 0 = not by wall time. Default 600 s: a killed run
    /// loses at most ten minutes; checked at every time-series row.
    pub wall_interval_s: f64,
}

impl Default for CheckpointSection {
    fn default() -> Self {
        Self { every_steps: 0, sim_interval: None, wall_interval_s: 600.0 }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSection {
    /// Case name, used in file names and logs.
    pub name: String,
    /// Seed of every random draw (placement, initial velocities); same seed, same run.
    pub seed: u64,
    /// Hard cap on DEM steps; the run stops there even if the protocol has not finished.
    /// 0 = no DEM step at all (a rigid scene: only the pore-unit assembly is built).
    pub max_steps: u64,
    /// Optional cap on simulated time \[s\].
    pub end_time: Option<f64>,
    /// Check every step that no grain is lost or duplicated and, when no external force acts (no
    /// gravity, every wall open), that the total momentum is conserved; a violation stops the run.
    /// Costs two reductions per step; for tests and debugging.
    pub conservation_check: bool,
    /// Largest memory one rank may use \[GB, 1e9 bytes\]; absent = what the node has available
    /// (`MemAvailable` of `/proc/meminfo`, shared by the ranks on the node). The run is refused
    /// before its heavy stages when the estimate of `sim::preflight` exceeds it.
    pub max_memory_gb: Option<f64>,
}

impl Default for RunSection {
    fn default() -> Self {
        Self { name: "case".into(), seed: 1, max_steps: 2_000_000, end_time: None, conservation_check: false, max_memory_gb: None }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GrainSection {
    /// Number of grains (ignored when the initial state is read from a file).
    pub count: usize,
    /// Mean grain diameter \[m\]. Default: the paper's dry SAP bead, 460 um.
    pub diameter: f64,
    /// Relative half-width of a uniform diameter distribution, 0 = monodisperse [-].
    pub diameter_spread: f64,
    /// Grain density [kg/m^3]. Default: dry SAP, 1000 kg/m^3 (paper, Sect. 3.1).
    pub density: f64,
    /// Young's modulus \[Pa\]. Default: 10 kPa (paper, Sect. 3.1).
    pub young_modulus: f64,
    /// Poisson ratio [-], in (0, 0.5). Default 0.3: the paper does not give one; 0.3 is a common
    /// choice for DEM of soft polymer beads and only enters through G and E*.
    pub poisson_ratio: f64,
    /// Interparticle friction angle \[deg\], in [0, 90). Default 5.5 deg (paper, after Lorenz 1997).
    pub friction_deg: f64,
    /// Root-mean-square speed of seeded random initial velocities [m/s], net momentum removed;
    /// 0 = grains start at rest. Applies to random placement.
    pub initial_speed: f64,
}

impl Default for GrainSection {
    fn default() -> Self {
        Self {
            count: 3000,
            diameter: 460e-6,
            diameter_spread: 0.0,
            density: 1000.0,
            young_modulus: 10e3,
            poisson_ratio: 0.3,
            friction_deg: 5.5,
            initial_speed: 0.0,
        }
    }
}

/// How one wall behaves, the table `{ mode = "...", ... }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "tables::WallTable", into = "tables::WallTable")]
pub enum WallSpec {
    /// The wall stays where it is.
    Fixed,
    /// The wall moves to hold a target normal stress on itself.
    Servo {
        /// Target normal stress, compressive positive \[Pa\].
        stress: f64,
    },
    /// The wall moves under the grains' push, an applied load and gravity, as a rigid plate.
    Free {
        /// Mass of the plate \[kg\].
        mass: f64,
        /// Applied load pushing the wall into the box \[N\].
        load: f64,
    },
    /// No wall on this side.
    Open,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WallSet {
    pub x_min: WallSpec,
    pub x_max: WallSpec,
    pub y_min: WallSpec,
    pub y_max: WallSpec,
    pub z_min: WallSpec,
    pub z_max: WallSpec,
}

impl Default for WallSet {
    fn default() -> Self {
        Self { x_min: WallSpec::Fixed, x_max: WallSpec::Fixed, y_min: WallSpec::Fixed, y_max: WallSpec::Fixed, z_min: WallSpec::Fixed, z_max: WallSpec::Fixed }
    }
}

impl WallSet {
    /// The six specs in wall order x_min, x_max, y_min, y_max, z_min, z_max.
    pub fn as_array(&self) -> [WallSpec; 6] {
        [self.x_min, self.x_max, self.y_min, self.y_max, self.z_min, self.z_max]
    }
    /// Case-file key of wall `k` (same order as [`WallSet::as_array`]).
    pub fn key(k: usize) -> &'static str {
        ["x_min", "x_max", "y_min", "y_max", "z_min", "z_max"][k]
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BoxSection {
    /// Lower corner of the initial box \[m\].
    #[serde(deserialize_with = "tables::fixed")]
    pub origin: [f64; 3],
    /// Initial edge lengths \[m\]. Default: the paper's 10 mm cube.
    #[serde(deserialize_with = "tables::fixed")]
    pub size: [f64; 3],
    /// Young's modulus of the walls \[Pa\]; absent = same as the grains.
    pub wall_young_modulus: Option<f64>,
    /// Poisson ratio of the walls [-]; absent = same as the grains.
    pub wall_poisson_ratio: Option<f64>,
    /// Grain-wall friction angle \[deg\]; absent = same as grain-grain.
    pub wall_friction_deg: Option<f64>,
    /// The six walls.
    pub walls: WallSet,
}

impl Default for BoxSection {
    fn default() -> Self {
        Self { origin: [0.0; 3], size: [0.01; 3], wall_young_modulus: None, wall_poisson_ratio: None, wall_friction_deg: None, walls: WallSet::default() }
    }
}

/// Which critical time step the DEM step is a fraction of.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CriticalStep {
    /// Rayleigh-wave crossing time of the smallest grain (Li et al. 2005; Thornton 2011).
    Rayleigh,
    /// P-wave crossing time of the smallest grain, R sqrt(rho/E) (the "p-wave" step of Yade's PWaveTimeStep).
    PWave,
}

/// Damping model (selected with `model = "..."`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "tables::DampingTable", into = "tables::DampingTable")]
pub enum DampingSpec {
    /// No damping: energy is conserved up to the integrator's error (and friction).
    None,
    /// Viscous dashpots in the normal and tangential directions of each contact, sized so that a
    /// binary head-on collision rebounds with this coefficient of restitution [-], in (0, 1].
    Viscous { restitution: f64 },
    /// Non-viscous local damping (Cundall): each force and torque component is reduced by this
    /// fraction of its magnitude in the direction of the grain's velocity [-], in [0, 1).
    Local { fraction: f64 },
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemSection {
    /// Critical time step the step is a fraction of.
    pub critical_step: CriticalStep,
    /// Time step as a fraction of the critical one [-], in (0, 1]. Default 0.2: well inside the
    /// 0.3-0.5 usually quoted as stable for Hertz contacts, and small enough for the 1 % contact
    /// duration accuracy the validation tests demand.
    pub time_step_safety: f64,
    /// Explicit time step \[s\]; overrides the safety factor when given.
    pub time_step: Option<f64>,
    /// Verlet skin as a fraction of the largest grain diameter [-]. Default 0.1: a rebuild every
    /// few dozen steps in a quasi-static bed, and few extra pairs.
    pub skin_fraction: f64,
    /// Gravitational acceleration [m/s^2]. Default: none (the dry packing is isotropically compacted).
    #[serde(deserialize_with = "tables::fixed")]
    pub gravity: [f64; 3],
    /// Damping model.
    pub damping: DampingSpec,
    /// Axis along which the box is cut into one slab per rank: the bed's height by default.
    pub slab_axis: Axis,
}

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

impl Default for DemSection {
    fn default() -> Self {
        Self {
            critical_step: CriticalStep::Rayleigh,
            time_step_safety: 0.2,
            time_step: None,
            skin_fraction: 0.1,
            gravity: [0.0; 3],
            damping: DampingSpec::Local { fraction: 0.3 },
            slab_axis: Axis::Z,
        }
    }
}

/// Where the initial grains come from (`{ kind = "...", ... }`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "tables::InitialTable", into = "tables::InitialTable")]
pub enum InitialSpec {
    /// Random positions without overlap inside the initial box, grains at rest (seeded).
    Random,
    /// A packing text file (`x y z r` per line, SI) with its `# box x0 y0 z0 x1 y1 z1` line, which
    /// sets the box (required). A relative path is taken relative to the case file.
    File { path: PathBuf },
}

/// What the run does (the table `[protocol.procedure]`, `kind = "..."`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "tables::ProcedureTable", into = "tables::ProcedureTable")]
pub enum ProtocolSpec {
    /// Plain DEM dynamics until `run.end_time` or `run.max_steps`.
    Dynamics {
        /// Servo gain of any servo wall [-] (as for a compaction). Default 0.5.
        servo_gain: f64,
        /// Largest servo wall speed [m/s]. Default 0.02 m/s, as for a compaction. A servo wall that
        /// stands for a free top over a swelling bed must be allowed to follow the bed: Table 1's
        /// beds rise at up to about 0.1 m/s, and at 0.02 m/s the wall holds them down.
        max_wall_speed: f64,
    },
    /// Isotropic compaction by the servo walls to their target stress, until the stress is within
    /// `stress_tolerance` of the target and the unbalanced-force ratio below `unbalanced_tolerance`.
    Compaction {
        /// Relative stress tolerance on every servo wall [-]. Default 0.01.
        stress_tolerance: f64,
        /// Unbalanced-force ratio to reach [-]. Default 0.01.
        unbalanced_tolerance: f64,
        /// Friction angle used while compacting \[deg\]; the grains' own angle is restored afterwards
        /// and the packing re-equilibrated. Absent = compact with the grains' own friction.
        compaction_friction_deg: Option<f64>,
        /// Porosity the packing is expected to reach [-] (used by `info` for the expected box size,
        /// and reported beside the measured porosity).
        target_porosity: Option<f64>,
        /// Steps between convergence checks. Default 100.
        check_interval: u64,
        /// Servo gain [-]: fraction of the stress error, converted to a wall displacement through the
        /// wall's contact stiffness, that a servo wall moves per step. Default 0.5.
        servo_gain: f64,
        /// Largest servo wall speed [m/s]. Default 0.02 m/s, far below the wave speed sqrt(E/rho)
        /// (about 3 m/s for the SAP beads), so that compaction stays quasi-static.
        max_wall_speed: f64,
    },
}

pub(crate) fn default_tol() -> f64 {
    0.01
}
pub(crate) fn default_check() -> u64 {
    100
}
pub(crate) fn default_gain() -> f64 {
    0.5
}
pub(crate) fn default_speed() -> f64 {
    0.02
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ProtocolSection {
    /// Where the grains come from.
    pub initial: InitialSpec,
    /// What is done with them (the table `[protocol.procedure]`).
    pub procedure: ProtocolSpec,
}

impl Default for ProtocolSection {
    fn default() -> Self {
        Self { initial: InitialSpec::Random, procedure: ProtocolSpec::Dynamics { servo_gain: default_gain(), max_wall_speed: default_speed() } }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputSection {
    /// Output directory; relative to the working directory. `--out DIR` overrides it.
    pub dir: PathBuf,
    /// Steps between grain snapshots in the HDF5 file; 0 = first and last only.
    pub snapshot_every: u64,
    /// Steps between time-series rows. Default 100.
    pub timeseries_every: u64,
    /// Flow steps between snapshots of the per-unit flow state (pressure, saturation, phase);
    /// 0 = first and last only. Default 0.
    pub flow_snapshot_every: u64,
    /// Also a flow snapshot (and a grain snapshot with it) each time the bed saturation has moved
    /// by this much since the last one [-], so that a sequence of snapshots shows the air front
    /// whatever the run's speed; 0 = off. Default 0.
    pub flow_snapshot_saturation: f64,
    /// Wall-clock seconds between progress lines on rank 0. Default 5 s.
    pub progress_interval_s: f64,
    /// Write the final packing as text (`packing.txt`, x y z r per line, SI).
    pub final_packing: bool,
}

impl Default for OutputSection {
    fn default() -> Self {
        Self { dir: PathBuf::from("out/case"), snapshot_every: 0, timeseries_every: 100, flow_snapshot_every: 0, flow_snapshot_saturation: 0.0, progress_interval_s: 5.0, final_packing: true }
    }
}

impl Case {
    /// Parses TOML text and validates it. `base` is the directory relative paths refer to.
    pub fn from_toml_str(text: &str, base: &Path) -> Result<Case, CaseError> {
        let mut case: Case = toml::from_str(text).map_err(|e| CaseError::Parse(tables::parse_error(text, &e)))?;
        if let InitialSpec::File { path } = &mut case.protocol.initial {
            if path.is_relative() {
                *path = base.join(&*path);
            }
        }
        case.validate()?;
        Ok(case)
    }

    /// Reads, parses and validates a case file.
    pub fn from_file(path: &Path) -> Result<Case, CaseError> {
        let text = std::fs::read_to_string(path).map_err(|e| CaseError::Io { path: path.to_path_buf(), message: e.to_string() })?;
        let base = path.parent().unwrap_or(Path::new("."));
        Self::from_toml_str(&text, base)
    }

    /// The physics of the case, as canonical JSON (keys sorted), and its FNV-1a hash: every key
    /// except those that only name, bound or record the run (`run.name`, `run.max_steps`,
    /// `run.end_time`, `run.conservation_check`, `run.max_memory_gb`, `[output]`, `[checkpoint]`,
    /// `flow.dynamic.max_steps`, the solvers' print levels, `pores.write_mesh`), the slab axis
    /// (a decomposition, not physics) and the packing file's path (its grains are in the
    /// checkpoint). A checkpoint carries it, so that a restart continues only the case it came from.
    pub fn physics_fingerprint(&self) -> (u64, String) {
        let mut v = serde_json::to_value(self).unwrap_or(serde_json::Value::Null);
        let file = matches!(self.protocol.initial, InitialSpec::File { .. });
        let drop = |v: &mut serde_json::Value, path: &[&str]| {
            let (last, parents) = path.split_last().expect("a key");
            let mut at = Some(v);
            for p in parents {
                at = at.and_then(|x| x.get_mut(*p));
            }
            if let Some(serde_json::Value::Object(m)) = at {
                m.remove(*last);
            }
        };
        for path in [
            &["run", "name"][..],
            &["run", "max_steps"],
            &["run", "end_time"],
            &["run", "conservation_check"],
            &["run", "max_memory_gb"],
            &["output"],
            &["checkpoint"],
            &["dem", "slab_axis"],
            &["protocol", "initial", "path"],
            &["pores", "write_mesh"],
            &["flow", "dynamic", "max_steps"],
            &["flow", "solver", "print_level"],
            &["flow", "solver", "amg", "print_level"],
        ] {
            drop(&mut v, path);
        }
        if file {
            // Read from the file: the count and the initial speeds of random placement do not apply.
            drop(&mut v, &["grains", "count"]);
            drop(&mut v, &["grains", "initial_speed"]);
        }
        let text = v.to_string();
        let hash = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3));
        (hash, text)
    }

    /// Friction coefficient of grain-grain contacts, tan(friction angle) [-].
    pub fn grain_friction(&self) -> f64 {
        self.grains.friction_deg.to_radians().tan()
    }
}
