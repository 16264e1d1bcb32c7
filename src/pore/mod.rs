//! Pore-unit assembly on the regular triangulation.
pub mod geom;
pub mod shape;
