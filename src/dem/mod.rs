//! Discrete element method for spherical grains (stage 1 of the paper's Fig. 2).
//!
//! Model: rigid spheres with soft Hertz-Mindlin contacts and Coulomb friction ([`contact`]), in a box of
//! six planar walls ([`walls`]), integrated by velocity Verlet for translation and rotation
//! (isotropic inertia, so no orientation is needed), with an O(N) cell-list/Verlet-list neighbour
//! search ([`neighbor`]). Damping is either viscous, in the contacts and calibrated from a
//! restitution coefficient, or Cundall's non-viscous local damping on each grain:
//!   F_k <- F_k - lambda |F_k| sign(v_k)   (and likewise for each torque component),
//! which removes kinetic energy at a rate proportional to the unbalanced force and is the usual
//! choice for quasi-static packing (Cundall 1987; Yade's NewtonIntegrator damping).
//!
//! Radii are state ([`grains::Grains::set_radius`]): the neighbour list and contact law stay exact when
//! grains grow (see [`neighbor`] for the rebuild criterion).
//!
//! Assumptions: no fluid forces on grains (the paper's Sect. 2); no rolling resistance. Not for:
//! non-spherical grains, cohesive contacts, very large overlaps (> about 10 % of a radius the
//! Hertz law itself is outside its range).

pub mod contact;
pub mod contacts;
pub mod grains;
pub mod halo;
pub mod material;
pub mod neighbor;
pub mod packing;
pub mod step;
pub mod timestep;
pub mod volume;
pub mod walls;

pub use contacts::Contacts;
pub use grains::Grains;
pub use step::{DemParams, DemPipeline, DemTimers, ExternalForce, StepReport};
pub use walls::{WallMask, WallPlanes, Walls};

/// Errors of the DEM stages.
#[derive(Debug, thiserror::Error)]
pub enum DemError {
    #[error("non-finite state of grain {id}: position {pos:?}, velocity {vel:?}")]
    NonFinite { id: u64, pos: [f64; 3], vel: [f64; 3] },
    #[error("packing file {path}, line {line}: {message}")]
    PackingFile { path: String, line: usize, message: String },
    #[error("the slabs of {ranks} ranks are thinner than the interaction range {range:.3e} m (largest diameter plus skin); run on fewer ranks")]
    SlabTooThin { ranks: usize, range: f64 },
    #[error("random placement: placed only {placed} of {wanted} grains without overlap after {attempts} attempts")]
    Placement { placed: usize, wanted: usize, attempts: u64 },
    #[error("grain {id} is owned here but has no external (fluid) force: it moved farther than a slab since the forces were set")]
    NoExternalForce { id: u64 },
}
