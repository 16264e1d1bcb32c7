//! # swell-hpc
//!
//! A distributed-memory solver for unsaturated (air/water) flow in deforming packings of swelling
//! grains, after the grain-scale model of Sweijen, Hassanizadeh and Chareyre (2020, *Adv. Water
//! Resour.* 140, 103642): DEM for the grains, a pore-unit assembly on the regular triangulation of
//! their centres, IMPES for the two-phase flow, and grain swelling driven by the wetted surface.
//!
//! Modules follow the physics stages, dependencies pointing one way:
//! [`case`] (typed input) -> [`dem`] -> [`tri`] (regular triangulation) -> [`pore`] (pore units)
//! -> [`flow`] (pressure) -> [`sim`] (the time loop and protocols) -> [`io`] (HDF5, XDMF, text
//! packings, summaries) -> [`post`] (figures from a run's output), with [`par`] (communicator and reductions) and [`linalg`] (hypre, faer)
//! underneath. The binary (`src/main.rs`) holds no physics.

// Units are written in brackets after each quantity (`/// Young's modulus [Pa]`). A unit that is a
// single word (`[m]`, `[Pa]`, `[s]`, ...) is escaped as `\[m\]` in doc comments, since rustdoc would
// read it as a link to an item named m; every other bracket that rustdoc cannot resolve is a real
// broken link, and `cargo doc` (with -D warnings in jobs/test.sh) fails on it.

pub mod case;
pub mod dem;
pub mod flow;
pub mod io;
pub mod linalg;
pub mod par;
pub mod pore;
pub mod post;
pub mod sim;
pub mod swell;
pub mod tri;
