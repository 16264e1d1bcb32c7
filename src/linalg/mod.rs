//! Sparse linear algebra: hypre (BoomerAMG) wrapper and a direct reference solver.
