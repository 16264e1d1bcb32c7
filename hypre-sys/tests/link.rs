//! Every binding links against the installed hypre and behaves as its header says.
//!
//! One process, one rank, one test function (MPI is initialised once per process). The system is
//! the 1-D Dirichlet Laplacian tridiag(-1, 2, -1) of size N with b = A * 1, whose exact solution is
//! x = 1; it is solved with BoomerAMG alone and as the preconditioner of PCG, GMRES and FlexGMRES.
//! A call with a null handle checks the error flag, its description and its reset.

use hypre_sys::*;
use std::ffi::CStr;
use std::os::raw::{c_char, c_void};
use std::ptr::null_mut;

const N: HYPRE_BigInt = 50;

fn ok(call: &str, code: HYPRE_Int) {
    assert_eq!(code, 0, "{call} returned error flag {code}");
}

struct System {
    a_ij: HYPRE_IJMatrix,
    b_ij: HYPRE_IJVector,
    x_ij: HYPRE_IJVector,
    a: HYPRE_ParCSRMatrix,
    b: HYPRE_ParVector,
    x: HYPRE_ParVector,
}

unsafe fn vector(comm: MPI_Comm, value: f64) -> (HYPRE_IJVector, HYPRE_ParVector) {
    let mut v: HYPRE_IJVector = null_mut();
    ok("IJVectorCreate", HYPRE_IJVectorCreate(comm, 0, N - 1, &mut v));
    ok("IJVectorSetObjectType", HYPRE_IJVectorSetObjectType(v, HYPRE_PARCSR));
    ok("IJVectorInitialize", HYPRE_IJVectorInitialize(v));
    let idx: Vec<HYPRE_BigInt> = (0..N).collect();
    let vals = vec![value; N as usize];
    ok("IJVectorSetValues", HYPRE_IJVectorSetValues(v, N as HYPRE_Int, idx.as_ptr(), vals.as_ptr()));
    ok("IJVectorAssemble", HYPRE_IJVectorAssemble(v));
    let mut obj: *mut c_void = null_mut();
    ok("IJVectorGetObject", HYPRE_IJVectorGetObject(v, &mut obj));
    (v, obj as HYPRE_ParVector)
}

unsafe fn system(comm: MPI_Comm) -> System {
    let mut a_ij: HYPRE_IJMatrix = null_mut();
    ok("IJMatrixCreate", HYPRE_IJMatrixCreate(comm, 0, N - 1, 0, N - 1, &mut a_ij));
    ok("IJMatrixSetObjectType", HYPRE_IJMatrixSetObjectType(a_ij, HYPRE_PARCSR));
    let (mut rows, mut ncols, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for i in 0..N {
        let mut n = 0;
        for (j, v) in [(i - 1, -1.0), (i, 2.0), (i + 1, -1.0)] {
            if (0..N).contains(&j) {
                cols.push(j);
                vals.push(v);
                n += 1;
            }
        }
        rows.push(i);
        ncols.push(n as HYPRE_Int);
    }
    let offd = vec![0 as HYPRE_Int; N as usize];
    ok("IJMatrixSetDiagOffdSizes", HYPRE_IJMatrixSetDiagOffdSizes(a_ij, ncols.as_ptr(), offd.as_ptr()));
    ok("IJMatrixInitialize", HYPRE_IJMatrixInitialize(a_ij));
    ok(
        "IJMatrixSetValues",
        HYPRE_IJMatrixSetValues(a_ij, N as HYPRE_Int, ncols.as_mut_ptr(), rows.as_ptr(), cols.as_ptr(), vals.as_ptr()),
    );
    ok("IJMatrixAssemble", HYPRE_IJMatrixAssemble(a_ij));
    let mut obj: *mut c_void = null_mut();
    ok("IJMatrixGetObject", HYPRE_IJMatrixGetObject(a_ij, &mut obj));
    let a = obj as HYPRE_ParCSRMatrix;
    // b = A * 1, computed by hypre's own matvec.
    let (one_ij, one) = vector(comm, 1.0);
    let (b_ij, b) = vector(comm, 0.0);
    ok("ParCSRMatrixMatvec", HYPRE_ParCSRMatrixMatvec(1.0, a, one, 0.0, b));
    ok("IJVectorDestroy", HYPRE_IJVectorDestroy(one_ij));
    let (x_ij, x) = vector(comm, 0.0);
    System { a_ij, b_ij, x_ij, a, b, x }
}

/// Largest |x_i - 1| over the vector, and resets x to 0 for the next solver.
unsafe fn error_and_reset(s: &System) -> f64 {
    let idx: Vec<HYPRE_BigInt> = (0..N).collect();
    let mut vals = vec![0.0; N as usize];
    ok("IJVectorGetValues", HYPRE_IJVectorGetValues(s.x_ij, N as HYPRE_Int, idx.as_ptr(), vals.as_mut_ptr()));
    ok("ParVectorSetConstantValues", HYPRE_ParVectorSetConstantValues(s.x, 0.0));
    vals.iter().map(|v| (v - 1.0).abs()).fold(0.0, f64::max)
}

unsafe fn amg_preconditioner() -> HYPRE_Solver {
    let mut amg: HYPRE_Solver = null_mut();
    ok("BoomerAMGCreate", HYPRE_BoomerAMGCreate(&mut amg));
    ok("BoomerAMGSetTol", HYPRE_BoomerAMGSetTol(amg, 0.0));
    ok("BoomerAMGSetMaxIter", HYPRE_BoomerAMGSetMaxIter(amg, 1));
    ok("BoomerAMGSetStrongThreshold", HYPRE_BoomerAMGSetStrongThreshold(amg, 0.25));
    ok("BoomerAMGSetCoarsenType", HYPRE_BoomerAMGSetCoarsenType(amg, 10));
    ok("BoomerAMGSetInterpType", HYPRE_BoomerAMGSetInterpType(amg, 6));
    ok("BoomerAMGSetPMaxElmts", HYPRE_BoomerAMGSetPMaxElmts(amg, 4));
    ok("BoomerAMGSetCycleRelaxType", HYPRE_BoomerAMGSetCycleRelaxType(amg, 8, 1));
    ok("BoomerAMGSetCycleRelaxType", HYPRE_BoomerAMGSetCycleRelaxType(amg, 8, 2));
    ok("BoomerAMGSetNumSweeps", HYPRE_BoomerAMGSetNumSweeps(amg, 1));
    ok("BoomerAMGSetAggNumLevels", HYPRE_BoomerAMGSetAggNumLevels(amg, 0));
    ok("BoomerAMGSetPrintLevel", HYPRE_BoomerAMGSetPrintLevel(amg, 0));
    amg
}

// Tolerances: every solve is asked for ||r|| / ||b|| < 1e-12 on a matrix with condition number
// ~ 4 N^2 / pi^2 = 1e3, so the error is at most ~1e-9; a wrong binding (bad argument order, wrong
// integer width) gives errors of order 1 or a non-zero error flag. 1e-8 separates the two.
const TOL: f64 = 1e-12;
const MAX_ERR: f64 = 1e-8;

#[test]
fn bindings_link_and_solve() {
    unsafe {
        ok("MPI_Init", mpi_sys::MPI_Init(null_mut(), null_mut()));
        let comm = mpi_sys::RSMPI_COMM_WORLD;
        ok("HYPRE_Init", HYPRE_Init());
        ok("ClearAllErrors", HYPRE_ClearAllErrors());
        let s = system(comm);

        // BoomerAMG as a solver.
        let mut amg: HYPRE_Solver = null_mut();
        ok("BoomerAMGCreate", HYPRE_BoomerAMGCreate(&mut amg));
        ok("BoomerAMGSetTol", HYPRE_BoomerAMGSetTol(amg, TOL));
        ok("BoomerAMGSetMaxIter", HYPRE_BoomerAMGSetMaxIter(amg, 100));
        ok("BoomerAMGSetup", HYPRE_BoomerAMGSetup(amg, s.a, s.b, s.x));
        ok("BoomerAMGSolve", HYPRE_BoomerAMGSolve(amg, s.a, s.b, s.x));
        let err = error_and_reset(&s);
        assert!(err < MAX_ERR, "BoomerAMG: max error {err:e}");
        ok("BoomerAMGDestroy", HYPRE_BoomerAMGDestroy(amg));

        // PCG + AMG.
        let amg = amg_preconditioner();
        let mut pcg: HYPRE_Solver = null_mut();
        ok("PCGCreate", HYPRE_ParCSRPCGCreate(comm, &mut pcg));
        ok("PCGSetTol", HYPRE_ParCSRPCGSetTol(pcg, TOL));
        ok("PCGSetMaxIter", HYPRE_ParCSRPCGSetMaxIter(pcg, 100));
        ok("PCGSetTwoNorm", HYPRE_ParCSRPCGSetTwoNorm(pcg, 1));
        ok("PCGSetPrintLevel", HYPRE_ParCSRPCGSetPrintLevel(pcg, 0));
        ok("PCGSetPrecond", HYPRE_ParCSRPCGSetPrecond(pcg, Some(HYPRE_BoomerAMGSolve), Some(HYPRE_BoomerAMGSetup), amg));
        ok("PCGSetup", HYPRE_ParCSRPCGSetup(pcg, s.a, s.b, s.x));
        ok("PCGSolve", HYPRE_ParCSRPCGSolve(pcg, s.a, s.b, s.x));
        let (mut it, mut res) = (0 as HYPRE_Int, f64::NAN);
        ok("PCGGetNumIterations", HYPRE_ParCSRPCGGetNumIterations(pcg, &mut it));
        ok("PCGGetFinalRelativeResidualNorm", HYPRE_ParCSRPCGGetFinalRelativeResidualNorm(pcg, &mut res));
        // AMG-PCG on a 1-D Laplacian: a handful of iterations, certainly between 1 and 30.
        assert!((1..=30).contains(&it), "PCG iterations {it}");
        assert!(res < TOL, "PCG final relative residual {res:e}");
        let err = error_and_reset(&s);
        assert!(err < MAX_ERR, "PCG: max error {err:e}");
        ok("PCGDestroy", HYPRE_ParCSRPCGDestroy(pcg));
        ok("BoomerAMGDestroy", HYPRE_BoomerAMGDestroy(amg));

        // GMRES + AMG.
        let amg = amg_preconditioner();
        let mut gm: HYPRE_Solver = null_mut();
        ok("GMRESCreate", HYPRE_ParCSRGMRESCreate(comm, &mut gm));
        ok("GMRESSetKDim", HYPRE_ParCSRGMRESSetKDim(gm, 30));
        ok("GMRESSetTol", HYPRE_ParCSRGMRESSetTol(gm, TOL));
        ok("GMRESSetMaxIter", HYPRE_ParCSRGMRESSetMaxIter(gm, 100));
        ok("GMRESSetPrintLevel", HYPRE_ParCSRGMRESSetPrintLevel(gm, 0));
        ok("GMRESSetPrecond", HYPRE_ParCSRGMRESSetPrecond(gm, Some(HYPRE_BoomerAMGSolve), Some(HYPRE_BoomerAMGSetup), amg));
        ok("GMRESSetup", HYPRE_ParCSRGMRESSetup(gm, s.a, s.b, s.x));
        ok("GMRESSolve", HYPRE_ParCSRGMRESSolve(gm, s.a, s.b, s.x));
        let (mut it, mut res) = (0 as HYPRE_Int, f64::NAN);
        ok("GMRESGetNumIterations", HYPRE_ParCSRGMRESGetNumIterations(gm, &mut it));
        ok("GMRESGetFinalRelativeResidualNorm", HYPRE_ParCSRGMRESGetFinalRelativeResidualNorm(gm, &mut res));
        assert!((1..=30).contains(&it), "GMRES iterations {it}");
        assert!(res < TOL, "GMRES final relative residual {res:e}");
        let err = error_and_reset(&s);
        assert!(err < MAX_ERR, "GMRES: max error {err:e}");
        ok("GMRESDestroy", HYPRE_ParCSRGMRESDestroy(gm));
        ok("BoomerAMGDestroy", HYPRE_BoomerAMGDestroy(amg));

        // FlexGMRES + AMG.
        let amg = amg_preconditioner();
        let mut fg: HYPRE_Solver = null_mut();
        ok("FlexGMRESCreate", HYPRE_ParCSRFlexGMRESCreate(comm, &mut fg));
        ok("FlexGMRESSetKDim", HYPRE_ParCSRFlexGMRESSetKDim(fg, 30));
        ok("FlexGMRESSetTol", HYPRE_ParCSRFlexGMRESSetTol(fg, TOL));
        ok("FlexGMRESSetMaxIter", HYPRE_ParCSRFlexGMRESSetMaxIter(fg, 100));
        ok("FlexGMRESSetPrintLevel", HYPRE_ParCSRFlexGMRESSetPrintLevel(fg, 0));
        ok(
            "FlexGMRESSetPrecond",
            HYPRE_ParCSRFlexGMRESSetPrecond(fg, Some(HYPRE_BoomerAMGSolve), Some(HYPRE_BoomerAMGSetup), amg),
        );
        ok("FlexGMRESSetup", HYPRE_ParCSRFlexGMRESSetup(fg, s.a, s.b, s.x));
        ok("FlexGMRESSolve", HYPRE_ParCSRFlexGMRESSolve(fg, s.a, s.b, s.x));
        let (mut it, mut res) = (0 as HYPRE_Int, f64::NAN);
        ok("FlexGMRESGetNumIterations", HYPRE_ParCSRFlexGMRESGetNumIterations(fg, &mut it));
        ok("FlexGMRESGetFinalRelativeResidualNorm", HYPRE_ParCSRFlexGMRESGetFinalRelativeResidualNorm(fg, &mut res));
        assert!((1..=30).contains(&it), "FlexGMRES iterations {it}");
        assert!(res < TOL, "FlexGMRES final relative residual {res:e}");
        let err = error_and_reset(&s);
        assert!(err < MAX_ERR, "FlexGMRES: max error {err:e}");
        ok("FlexGMRESDestroy", HYPRE_ParCSRFlexGMRESDestroy(fg));
        ok("BoomerAMGDestroy", HYPRE_BoomerAMGDestroy(amg));

        // Inner product and copy: <b, b> of b = A * 1 is 1 + 1 (the two end rows).
        let (c_ij, c) = vector(comm, 0.0);
        ok("ParVectorCopy", HYPRE_ParVectorCopy(s.b, c));
        let mut bb = f64::NAN;
        ok("ParVectorInnerProd", HYPRE_ParVectorInnerProd(c, c, &mut bb));
        assert_eq!(bb, 2.0);
        ok("IJVectorDestroy", HYPRE_IJVectorDestroy(c_ij));

        // The error flag: a null handle is an argument error on argument 1, described as such, and
        // sticky until cleared.
        let code = HYPRE_IJVectorInitialize(null_mut());
        assert_ne!(code & HYPRE_ERROR_ARG, 0, "null handle: flag {code}");
        assert_eq!(HYPRE_GetError(), code);
        let mut buf = [0 as c_char; 256];
        HYPRE_DescribeError(HYPRE_ERROR_ARG, buf.as_mut_ptr());
        let text = CStr::from_ptr(buf.as_ptr()).to_string_lossy();
        assert!(text.contains("argument 1"), "description {text:?}");
        HYPRE_ClearAllErrors();
        assert_eq!(HYPRE_GetError(), 0);

        ok("IJMatrixDestroy", HYPRE_IJMatrixDestroy(s.a_ij));
        ok("IJVectorDestroy", HYPRE_IJVectorDestroy(s.b_ij));
        ok("IJVectorDestroy", HYPRE_IJVectorDestroy(s.x_ij));
        ok("HYPRE_Finalize", HYPRE_Finalize());
        ok("MPI_Finalize", mpi_sys::MPI_Finalize());
    }
}
