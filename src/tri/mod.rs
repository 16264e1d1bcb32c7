//! Regular (weighted Delaunay) triangulation in 3-D: the tetrahedral cells of the pore-unit assembly.
//!
//! **Model.** Each grain is a weighted point (centre x, weight w = R^2). The power of a point y with
//! respect to it is |y - x|^2 - w. The regular triangulation is the dual of the power (Laguerre)
//! diagram: four weighted points form a cell when no other weighted point has a smaller power at
//! their power centre than they do (the "empty orthosphere" property). Lifting every point to
//! (x, |x|^2 - w) in R^4, the cells are the lower convex hull of the lifted points projected back
//! (Edelsbrunner and Shah 1996). A weighted point whose lift lies above that hull is *hidden* (its
//! power cell is empty) and is not a vertex.
//!
//! **Algorithm.** Incremental insertion in the Bowyer-Watson form: locate the new point by a
//! stochastic visibility walk, collect the connected set of cells in conflict with it (a cell is in
//! conflict when the new lifted point lies below the hyperplane of its lifted vertices), delete them
//! and connect the point to the boundary of that cavity. Vertices that only belonged to deleted cells
//! become hidden. Points are inserted in a biased randomised order (BRIO: rounds of growing size,
//! each round in Morton order), which keeps building close to linear in practice (Amenta, Choi and
//! Rote 2003). The convex hull is closed by cells that share one *infinite* vertex ([`INF`]).
//!
//! **Predicates.** Every decision is exact: an inlined floating-point filter with a proven error
//! bound (`filter`) answers when the sign is certain, and Geogram's exact predicates (Shewchuk
//! expansions) answer the rest: `orient_3d` for orientation and `orient_3dlifted_SOS` for the power
//! test. Ties (cospherical or coplanar points, as in lattice packings) are broken by
//! simulation of simplicity (Edelsbrunner and Muecke 1990) on the order of the points in memory,
//! so degenerate input triangulates without failure and the result does not depend on the insertion
//! order. Callers that need the same triangulation on every rank give the points in the same
//! relative order (the assembly sorts them by global id). For a new point in the plane of a hull facet
//! the infinite cell defers to the finite cell under that facet (the power function restricted to the
//! plane is the same), so coplanar ties go through the same perturbed test.
//!
//! **Topology apart from geometry.** [`Triangulation`] holds only vertex indices and adjacency; the
//! coordinates are kept for the predicates. Volumes, areas and throats are computed elsewhere
//! (`crate::pore`). [`Triangulation::count_non_regular`] re-checks the empty-orthosphere property for
//! moved or grown points, which is the exact criterion for keeping the topology; see its doc.
//!
//! Not for: 2-D input (all points coplanar is an error), or dynamic deletion of points.

mod filter;
mod regular;
mod sort;

pub use regular::{Invariants, Staleness, TriError, Triangulation, INF, NONE};
pub use sort::brio_order;
