//! Sparse linear algebra: distributed matrices and vectors on hypre, BoomerAMG-preconditioned
//! Krylov solvers, and a direct reference solver.
//!
//! **Model.** The pressure step of the flow stage solves `A p = b`, where `A` is the weighted graph
//! Laplacian of the pore network (`a_ij = -g_ij` for a throat of conductance `g_ij` [m^3/(Pa s)],
//! `a_ii = sum_j g_ij`) with Dirichlet rows for pores at fixed pressure, eliminated symmetrically.
//! `A` is then symmetric positive definite as long as every connected cluster of pores touches a
//! fixed-pressure boundary.
//!
//! **Method.** Conjugate gradients preconditioned by one BoomerAMG V-cycle (hypre), by default;
//! GMRES and flexible GMRES are available for non-symmetric systems, and a sparse Cholesky
//! factorisation ([`direct`], faer) on one rank for small systems and as the reference in tests.
//! The AMG setup is kept across solves while the matrix changes little (see [`SetupReuse`]), as
//! faer keeps a symbolic factorisation while the pattern holds.
//!
//! **Contract.** Every solve checks the true residual `||b - A x||_2 / ||b||_2` against the
//! tolerance after hypre returns, reports iterations, residual and times in a [`SolveReport`], and
//! fails with a typed [`LinalgError`] (never a silent or NaN result): no convergence, a non-finite
//! iterate, a zero diagonal, or a hypre error code.
//!
//! **Distribution.** Each rank owns a contiguous range of global rows (a [`RowPartition`]); entries
//! of its rows may reference any column. Calls marked *collective* must be made by all ranks of the
//! context in the same order. hypre needs MPI initialised, also on one rank; see [`HypreContext`].
//!
//! **Use.**
//! ```no_run
//! # use swell_hpc::linalg::*;
//! # fn run(comm: &swell_hpc::par::Comm, lo: u64, hi: u64) -> Result<(), LinalgError> {
//! let ctx = HypreContext::new(comm)?;
//! let part = ctx.partition(lo..hi)?;
//! let mut a = DistMatrix::builder(&part);
//! for i in lo..hi {
//!     a.add(i, i, 1.0)?; // ... the rows of this rank
//! }
//! let a = a.assemble()?;
//! let b = DistVector::from_local(&part, &vec![1.0; part.local_len()])?;
//! let mut x = DistVector::zeros(&part)?;
//! let mut solver = Solver::new(&ctx, SolverSettings::default())?;
//! let report = solver.solve(&a, &b, &mut x)?;
//! # let _ = report; Ok(()) }
//! ```
//!
//! **Not for:** saddle-point or indefinite systems (every row needs a non-zero diagonal), complex
//! values, or GPU builds of hypre.

mod csr;
pub mod direct;
mod hypre;
mod settings;
mod solver;

pub use hypre::{DistMatrix, DistMatrixBuilder, DistVector, HypreContext, RowPartition};
pub use settings::{AmgSettings, Coarsening, Interpolation, Method, Relaxation, SetupReuse, SolverSettings};
pub use solver::{SolveReport, Solver};

use std::ops::Range;

/// Errors of the linear-algebra stage.
#[derive(Debug, thiserror::Error)]
pub enum LinalgError {
    /// A hypre call returned a non-zero error flag.
    #[error("hypre: {call} failed with error flag {code}: {description}")]
    Hypre { call: &'static str, code: i64, description: String },
    /// The solve stopped (iteration cap or breakdown) above the tolerance.
    #[error("linear solve did not converge: relative residual {residual:.3e} after {iterations} iterations")]
    NoConvergence { iterations: u32, residual: f64 },
    /// A NaN or infinity in the input or in the iterate.
    #[error("non-finite {what}")]
    NonFinite { what: String },
    /// A solver setting outside its range.
    #[error("linear solver: `{key}` = {value} is not allowed: {allowed}")]
    InvalidParameter { key: String, value: String, allowed: String },
    /// hypre needs MPI, also on one rank.
    #[error("hypre needs MPI to be initialised (mpi::initialize) and not yet finalised, also on one rank")]
    MpiNotInitialized,
    /// The rows of the ranks do not follow each other from 0.
    #[error("row partition: rank {rank} owns rows {lo}..{hi}, but its range must start at {expected_lo} (ranges in rank order, no gaps)")]
    BadPartition { rank: usize, lo: u64, hi: u64, expected_lo: u64 },
    /// More rows or entries than hypre's integer types hold.
    #[error("{what} exceed hypre's index range ({max}); use a hypre built with --enable-bigint")]
    IndexOverflow { what: String, max: u64 },
    /// An entry outside this rank's rows or outside the matrix.
    #[error("matrix entry ({row}, {col}) is outside this rank's rows {rows:?} or the {n} columns")]
    EntryOutOfRange { row: u64, col: u64, rows: Range<u64>, n: u64 },
    /// A row with a missing or zero diagonal: an unknown without any conductance (singular).
    #[error("row {row} has a zero or missing diagonal entry (an unknown with no connection: singular matrix)")]
    ZeroDiagonal { row: u64 },
    /// Operands that do not fit together.
    #[error("mismatched operands: {what}")]
    Mismatch { what: String },
    /// The direct solver's matrix is not symmetric positive definite.
    #[error("matrix is not symmetric positive definite: {why}")]
    NotSpd { why: String },
}
