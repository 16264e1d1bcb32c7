//! Regular (weighted Delaunay) triangulation in 3-D.
