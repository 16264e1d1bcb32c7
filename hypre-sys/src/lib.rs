//! Raw bindings to the subset of [hypre](https://github.com/hypre-space/hypre) that swell-hpc uses:
//! IJ matrices and vectors, the ParCSR objects behind them, BoomerAMG, and the ParCSR PCG, GMRES and
//! FlexGMRES Krylov solvers, plus hypre's error flag and library initialisation.
//!
//! Written by hand from the hypre 2.26 headers (`HYPRE_utilities.h`, `HYPRE_IJ_mv.h`,
//! `HYPRE_parcsr_mv.h`, `HYPRE_parcsr_ls.h`); nothing is bound that swell-hpc does not call. No
//! libclang is needed at build time. The build script finds hypre (see `README.md`) and reads
//! `HYPRE_config.h`, so the integer types below follow the installed library: `HYPRE_Int` is 64 bit
//! for a `--enable-bigint` build, `HYPRE_BigInt` for `--enable-bigint` or `--enable-mixedint`.
//! Single-precision, complex, sequential (no MPI) and GPU builds are refused by the build script.
//!
//! **Communicator.** `MPI_Comm` is [`mpi_sys::MPI_Comm`], the type rsmpi re-exports as
//! `mpi::ffi::MPI_Comm`; with rsmpi, pass `comm.as_raw()` (trait `mpi::raw::AsRaw`). It is a
//! `#[repr(transparent)]` newtype of the C handle (a pointer on Open MPI, an `int` on MPICH), so the
//! ABI is the C one. hypre must be linked against the same MPI library as rsmpi.
//!
//! **Errors.** Every function returns hypre's global error flag (0 = success; bit values
//! [`HYPRE_ERROR_GENERIC`], [`HYPRE_ERROR_MEMORY`], [`HYPRE_ERROR_ARG`] with the argument index in
//! bits 3..7, [`HYPRE_ERROR_CONV`]). The flag is sticky: it stays set until
//! [`HYPRE_ClearAllErrors`] is called.
//!
//! **Threads.** hypre keeps global state (the error flag, the handle created by [`HYPRE_Init`]); call
//! it from one thread at a time.
#![allow(non_camel_case_types, non_snake_case)]

use std::marker::{PhantomData, PhantomPinned};
use std::os::raw::{c_char, c_void};

pub use mpi_sys::MPI_Comm;

/// hypre's local integer (`HYPRE_Int`): `int`, or `long long` for a `--enable-bigint` build.
#[cfg(not(hypre_bigint))]
pub type HYPRE_Int = std::os::raw::c_int;
/// hypre's local integer (`HYPRE_Int`): `int`, or `long long` for a `--enable-bigint` build.
#[cfg(hypre_bigint)]
pub type HYPRE_Int = std::os::raw::c_longlong;

/// hypre's global index (`HYPRE_BigInt`): `int`, or `long long` for bigint and mixedint builds.
#[cfg(not(any(hypre_bigint, hypre_mixedint)))]
pub type HYPRE_BigInt = std::os::raw::c_int;
/// hypre's global index (`HYPRE_BigInt`): `int`, or `long long` for bigint and mixedint builds.
#[cfg(any(hypre_bigint, hypre_mixedint))]
pub type HYPRE_BigInt = std::os::raw::c_longlong;

/// `HYPRE_Real`: `double` (single and long-double builds are refused at build time).
pub type HYPRE_Real = f64;
/// `HYPRE_Complex`: equal to `HYPRE_Real` in a real build (complex builds are refused).
pub type HYPRE_Complex = f64;

/// The hypre release these bindings were built against, from `HYPRE_config.h` (e.g. `"2.26.0"`).
pub const HYPRE_RELEASE_VERSION: &str = env!("HYPRE_SYS_RELEASE_VERSION");

/// Object type of IJ matrices and vectors backed by ParCSR storage (`HYPRE.h`).
pub const HYPRE_PARCSR: HYPRE_Int = 5555;

/// Error flag bit: generic error.
pub const HYPRE_ERROR_GENERIC: HYPRE_Int = 1;
/// Error flag bit: unable to allocate memory.
pub const HYPRE_ERROR_MEMORY: HYPRE_Int = 2;
/// Error flag bit: argument error; bits 3..7 hold the (1-based) index of the argument.
pub const HYPRE_ERROR_ARG: HYPRE_Int = 4;
/// Error flag bit: the method did not converge as expected.
pub const HYPRE_ERROR_CONV: HYPRE_Int = 256;

macro_rules! opaque {
    ($($(#[$m:meta])* $name:ident),* $(,)?) => {$(
        $(#[$m])*
        #[repr(C)]
        pub struct $name {
            _data: [u8; 0],
            _marker: PhantomData<(*mut u8, PhantomPinned)>,
        }
    )*};
}

opaque!(
    /// Opaque `struct hypre_IJMatrix_struct`.
    hypre_IJMatrix_struct,
    /// Opaque `struct hypre_IJVector_struct`.
    hypre_IJVector_struct,
    /// Opaque `struct hypre_ParCSRMatrix_struct`.
    hypre_ParCSRMatrix_struct,
    /// Opaque `struct hypre_ParVector_struct`.
    hypre_ParVector_struct,
    /// Opaque `struct hypre_Solver_struct`.
    hypre_Solver_struct,
);

/// Handle of an IJ (row-wise assembled) matrix.
pub type HYPRE_IJMatrix = *mut hypre_IJMatrix_struct;
/// Handle of an IJ vector.
pub type HYPRE_IJVector = *mut hypre_IJVector_struct;
/// The ParCSR matrix an IJ matrix assembles into ([`HYPRE_IJMatrixGetObject`]).
pub type HYPRE_ParCSRMatrix = *mut hypre_ParCSRMatrix_struct;
/// The ParVector an IJ vector assembles into ([`HYPRE_IJVectorGetObject`]).
pub type HYPRE_ParVector = *mut hypre_ParVector_struct;
/// Handle of any solver or preconditioner.
pub type HYPRE_Solver = *mut hypre_Solver_struct;

/// `HYPRE_PtrToParSolverFcn`: a setup or solve function of a ParCSR solver, used to plug a
/// preconditioner into a Krylov method (pass `Some(HYPRE_BoomerAMGSolve)` and
/// `Some(HYPRE_BoomerAMGSetup)`).
pub type HYPRE_PtrToParSolverFcn =
    Option<unsafe extern "C" fn(HYPRE_Solver, HYPRE_ParCSRMatrix, HYPRE_ParVector, HYPRE_ParVector) -> HYPRE_Int>;

extern "C" {
    // ---- HYPRE_utilities.h: library set-up and the error flag ----------------------------------

    /// Initialises hypre's global handle; call once, after `MPI_Init`, before any other call.
    pub fn HYPRE_Init() -> HYPRE_Int;
    /// Frees hypre's global handle; call once, after every hypre object is destroyed, before
    /// `MPI_Finalize`.
    pub fn HYPRE_Finalize() -> HYPRE_Int;
    /// The current (sticky) error flag.
    pub fn HYPRE_GetError() -> HYPRE_Int;
    /// Clears the error flag.
    pub fn HYPRE_ClearAllErrors() -> HYPRE_Int;
    /// Writes a short description of `hypre_ierr` into `descr` (at least 64 bytes). hypre 2.26
    /// overwrites rather than appends, so only one set bit is described per call.
    pub fn HYPRE_DescribeError(hypre_ierr: HYPRE_Int, descr: *mut c_char);

    // ---- HYPRE_IJ_mv.h: IJ matrix ---------------------------------------------------------------

    /// Creates a square or rectangular matrix whose local rows are `ilower..=iupper` and whose
    /// diagonal-block columns are `jlower..=jupper` (inclusive, global indices).
    pub fn HYPRE_IJMatrixCreate(
        comm: MPI_Comm,
        ilower: HYPRE_BigInt,
        iupper: HYPRE_BigInt,
        jlower: HYPRE_BigInt,
        jupper: HYPRE_BigInt,
        matrix: *mut HYPRE_IJMatrix,
    ) -> HYPRE_Int;
    pub fn HYPRE_IJMatrixDestroy(matrix: HYPRE_IJMatrix) -> HYPRE_Int;
    pub fn HYPRE_IJMatrixSetObjectType(matrix: HYPRE_IJMatrix, type_: HYPRE_Int) -> HYPRE_Int;
    /// Preallocation: per local row, the number of entries in the diagonal block (columns in the
    /// local range) and off it.
    pub fn HYPRE_IJMatrixSetDiagOffdSizes(
        matrix: HYPRE_IJMatrix,
        diag_sizes: *const HYPRE_Int,
        offdiag_sizes: *const HYPRE_Int,
    ) -> HYPRE_Int;
    pub fn HYPRE_IJMatrixInitialize(matrix: HYPRE_IJMatrix) -> HYPRE_Int;
    /// Sets `ncols[k]` values of row `rows[k]` for `k < nrows`; `cols` and `values` hold the rows
    /// one after the other. `ncols` is not modified (the header lacks the `const`).
    pub fn HYPRE_IJMatrixSetValues(
        matrix: HYPRE_IJMatrix,
        nrows: HYPRE_Int,
        ncols: *mut HYPRE_Int,
        rows: *const HYPRE_BigInt,
        cols: *const HYPRE_BigInt,
        values: *const HYPRE_Complex,
    ) -> HYPRE_Int;
    /// Collective: exchanges off-process entries and builds the ParCSR object.
    pub fn HYPRE_IJMatrixAssemble(matrix: HYPRE_IJMatrix) -> HYPRE_Int;
    /// The assembled ParCSR matrix (owned by the IJ matrix; cast `*object` to [`HYPRE_ParCSRMatrix`]).
    pub fn HYPRE_IJMatrixGetObject(matrix: HYPRE_IJMatrix, object: *mut *mut c_void) -> HYPRE_Int;

    // ---- HYPRE_IJ_mv.h: IJ vector ---------------------------------------------------------------

    /// Creates a vector whose local entries are `jlower..=jupper` (inclusive, global indices).
    pub fn HYPRE_IJVectorCreate(
        comm: MPI_Comm,
        jlower: HYPRE_BigInt,
        jupper: HYPRE_BigInt,
        vector: *mut HYPRE_IJVector,
    ) -> HYPRE_Int;
    pub fn HYPRE_IJVectorDestroy(vector: HYPRE_IJVector) -> HYPRE_Int;
    pub fn HYPRE_IJVectorSetObjectType(vector: HYPRE_IJVector, type_: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_IJVectorInitialize(vector: HYPRE_IJVector) -> HYPRE_Int;
    /// Sets local entries directly (off-process ones are stashed until [`HYPRE_IJVectorAssemble`]).
    pub fn HYPRE_IJVectorSetValues(
        vector: HYPRE_IJVector,
        nvalues: HYPRE_Int,
        indices: *const HYPRE_BigInt,
        values: *const HYPRE_Complex,
    ) -> HYPRE_Int;
    /// Reads local entries.
    pub fn HYPRE_IJVectorGetValues(
        vector: HYPRE_IJVector,
        nvalues: HYPRE_Int,
        indices: *const HYPRE_BigInt,
        values: *mut HYPRE_Complex,
    ) -> HYPRE_Int;
    /// Collective.
    pub fn HYPRE_IJVectorAssemble(vector: HYPRE_IJVector) -> HYPRE_Int;
    /// The ParVector behind the IJ vector (owned by it; cast `*object` to [`HYPRE_ParVector`]).
    pub fn HYPRE_IJVectorGetObject(vector: HYPRE_IJVector, object: *mut *mut c_void) -> HYPRE_Int;

    // ---- HYPRE_parcsr_mv.h: ParCSR kernels (for the true residual) ------------------------------

    /// `y = alpha A x + beta y` (collective).
    pub fn HYPRE_ParCSRMatrixMatvec(
        alpha: HYPRE_Complex,
        A: HYPRE_ParCSRMatrix,
        x: HYPRE_ParVector,
        beta: HYPRE_Complex,
        y: HYPRE_ParVector,
    ) -> HYPRE_Int;
    /// `y = x` (same partition).
    pub fn HYPRE_ParVectorCopy(x: HYPRE_ParVector, y: HYPRE_ParVector) -> HYPRE_Int;
    /// Every entry set to `value`.
    pub fn HYPRE_ParVectorSetConstantValues(vector: HYPRE_ParVector, value: HYPRE_Complex) -> HYPRE_Int;
    /// Global inner product (collective).
    pub fn HYPRE_ParVectorInnerProd(x: HYPRE_ParVector, y: HYPRE_ParVector, prod: *mut HYPRE_Real) -> HYPRE_Int;

    // ---- HYPRE_parcsr_ls.h: BoomerAMG -----------------------------------------------------------

    pub fn HYPRE_BoomerAMGCreate(solver: *mut HYPRE_Solver) -> HYPRE_Int;
    pub fn HYPRE_BoomerAMGDestroy(solver: HYPRE_Solver) -> HYPRE_Int;
    /// Builds the hierarchy from `A` (`b` and `x` are ignored).
    pub fn HYPRE_BoomerAMGSetup(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    /// Solves, or applies one cycle as a preconditioner. The finest-level operator is the `A`
    /// passed here, the coarse levels are those of the last setup.
    pub fn HYPRE_BoomerAMGSolve(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    /// Convergence tolerance (0 when used as a preconditioner).
    pub fn HYPRE_BoomerAMGSetTol(solver: HYPRE_Solver, tol: HYPRE_Real) -> HYPRE_Int;
    /// Number of cycles (1 when used as a preconditioner).
    pub fn HYPRE_BoomerAMGSetMaxIter(solver: HYPRE_Solver, max_iter: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_BoomerAMGSetStrongThreshold(solver: HYPRE_Solver, strong_threshold: HYPRE_Real) -> HYPRE_Int;
    /// Coarsening algorithm (6 = Falgout, 8 = PMIS, 10 = HMIS, ...).
    pub fn HYPRE_BoomerAMGSetCoarsenType(solver: HYPRE_Solver, coarsen_type: HYPRE_Int) -> HYPRE_Int;
    /// Interpolation operator (0 = classical, 6 = extended+i, ...).
    pub fn HYPRE_BoomerAMGSetInterpType(solver: HYPRE_Solver, interp_type: HYPRE_Int) -> HYPRE_Int;
    /// Maximum number of entries per row of the interpolation (0 = no truncation).
    pub fn HYPRE_BoomerAMGSetPMaxElmts(solver: HYPRE_Solver, p_max_elmts: HYPRE_Int) -> HYPRE_Int;
    /// Smoother of one part of the cycle: `k` = 1 down sweep, 2 up sweep, 3 coarsest level
    /// (`relax_type` 6 = hybrid symmetric GS, 8 = l1 symmetric GS, 9 = Gaussian elimination,
    /// 16 = Chebyshev, 18 = l1 Jacobi, ...).
    pub fn HYPRE_BoomerAMGSetCycleRelaxType(solver: HYPRE_Solver, relax_type: HYPRE_Int, k: HYPRE_Int) -> HYPRE_Int;
    /// Number of smoothing sweeps on the down and up passes (1 on the coarsest level).
    pub fn HYPRE_BoomerAMGSetNumSweeps(solver: HYPRE_Solver, num_sweeps: HYPRE_Int) -> HYPRE_Int;
    /// Number of levels with aggressive coarsening.
    pub fn HYPRE_BoomerAMGSetAggNumLevels(solver: HYPRE_Solver, agg_num_levels: HYPRE_Int) -> HYPRE_Int;
    /// 0 = silent, 1 = setup statistics, 2 = cycle residuals, 3 = both.
    pub fn HYPRE_BoomerAMGSetPrintLevel(solver: HYPRE_Solver, print_level: HYPRE_Int) -> HYPRE_Int;

    // ---- HYPRE_parcsr_ls.h: ParCSR PCG ----------------------------------------------------------

    pub fn HYPRE_ParCSRPCGCreate(comm: MPI_Comm, solver: *mut HYPRE_Solver) -> HYPRE_Int;
    pub fn HYPRE_ParCSRPCGDestroy(solver: HYPRE_Solver) -> HYPRE_Int;
    /// Allocates the work vectors and calls the preconditioner's setup.
    pub fn HYPRE_ParCSRPCGSetup(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    /// Solves from the initial guess in `x`; sets [`HYPRE_ERROR_CONV`] when it stops unconverged.
    pub fn HYPRE_ParCSRPCGSolve(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    pub fn HYPRE_ParCSRPCGSetTol(solver: HYPRE_Solver, tol: HYPRE_Real) -> HYPRE_Int;
    pub fn HYPRE_ParCSRPCGSetMaxIter(solver: HYPRE_Solver, max_iter: HYPRE_Int) -> HYPRE_Int;
    /// 1: stop on `||r||_2 / ||b||_2`; 0 (hypre's default): on the preconditioned norm
    /// `sqrt(<Cr,r> / <Cb,b>)`.
    pub fn HYPRE_ParCSRPCGSetTwoNorm(solver: HYPRE_Solver, two_norm: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRPCGSetPrecond(
        solver: HYPRE_Solver,
        precond: HYPRE_PtrToParSolverFcn,
        precond_setup: HYPRE_PtrToParSolverFcn,
        precond_solver: HYPRE_Solver,
    ) -> HYPRE_Int;
    pub fn HYPRE_ParCSRPCGSetPrintLevel(solver: HYPRE_Solver, print_level: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRPCGGetNumIterations(solver: HYPRE_Solver, num_iterations: *mut HYPRE_Int) -> HYPRE_Int;
    /// The recursively updated relative residual in the norm chosen by [`HYPRE_ParCSRPCGSetTwoNorm`].
    pub fn HYPRE_ParCSRPCGGetFinalRelativeResidualNorm(solver: HYPRE_Solver, norm: *mut HYPRE_Real) -> HYPRE_Int;

    // ---- HYPRE_parcsr_ls.h: ParCSR GMRES --------------------------------------------------------

    pub fn HYPRE_ParCSRGMRESCreate(comm: MPI_Comm, solver: *mut HYPRE_Solver) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESDestroy(solver: HYPRE_Solver) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESSetup(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESSolve(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    /// Restart length.
    pub fn HYPRE_ParCSRGMRESSetKDim(solver: HYPRE_Solver, k_dim: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESSetTol(solver: HYPRE_Solver, tol: HYPRE_Real) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESSetMaxIter(solver: HYPRE_Solver, max_iter: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESSetPrecond(
        solver: HYPRE_Solver,
        precond: HYPRE_PtrToParSolverFcn,
        precond_setup: HYPRE_PtrToParSolverFcn,
        precond_solver: HYPRE_Solver,
    ) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESSetPrintLevel(solver: HYPRE_Solver, print_level: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESGetNumIterations(solver: HYPRE_Solver, num_iterations: *mut HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRGMRESGetFinalRelativeResidualNorm(solver: HYPRE_Solver, norm: *mut HYPRE_Real) -> HYPRE_Int;

    // ---- HYPRE_parcsr_ls.h: ParCSR flexible GMRES -----------------------------------------------

    pub fn HYPRE_ParCSRFlexGMRESCreate(comm: MPI_Comm, solver: *mut HYPRE_Solver) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESDestroy(solver: HYPRE_Solver) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESSetup(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESSolve(
        solver: HYPRE_Solver,
        A: HYPRE_ParCSRMatrix,
        b: HYPRE_ParVector,
        x: HYPRE_ParVector,
    ) -> HYPRE_Int;
    /// Restart length.
    pub fn HYPRE_ParCSRFlexGMRESSetKDim(solver: HYPRE_Solver, k_dim: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESSetTol(solver: HYPRE_Solver, tol: HYPRE_Real) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESSetMaxIter(solver: HYPRE_Solver, max_iter: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESSetPrecond(
        solver: HYPRE_Solver,
        precond: HYPRE_PtrToParSolverFcn,
        precond_setup: HYPRE_PtrToParSolverFcn,
        precond_solver: HYPRE_Solver,
    ) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESSetPrintLevel(solver: HYPRE_Solver, print_level: HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESGetNumIterations(solver: HYPRE_Solver, num_iterations: *mut HYPRE_Int) -> HYPRE_Int;
    pub fn HYPRE_ParCSRFlexGMRESGetFinalRelativeResidualNorm(solver: HYPRE_Solver, norm: *mut HYPRE_Real) -> HYPRE_Int;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The integer widths follow `HYPRE_config.h` as read by the build script.
    #[test]
    fn integer_widths_match_the_configuration() {
        let config = std::fs::read_to_string(concat!(env!("HYPRE_SYS_INCLUDE_DIR"), "/HYPRE_config.h")).unwrap();
        let defined = |m: &str| config.lines().any(|l| l.trim_start().starts_with(&format!("#define {m} ")) || l.trim() == format!("#define {m}"));
        let big = defined("HYPRE_BIGINT");
        let mixed = defined("HYPRE_MIXEDINT");
        assert_eq!(std::mem::size_of::<HYPRE_Int>(), if big { 8 } else { 4 });
        assert_eq!(std::mem::size_of::<HYPRE_BigInt>(), if big || mixed { 8 } else { 4 });
        assert!(!HYPRE_RELEASE_VERSION.is_empty());
    }
}
