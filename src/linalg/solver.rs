//! The solver: a hypre Krylov method preconditioned by BoomerAMG (or the direct reference), with the
//! AMG setup kept across solves as [`SetupReuse`](super::SetupReuse) says, and every result checked.

use super::direct::DirectSolver;
use super::hypre::{check, describe, residual, DistMatrix, DistVector, HypreContext, RowPartition};
use super::settings::{AmgSettings, Method, SolverSettings};
use super::LinalgError;
use hypre_sys as h;
use std::ptr::null_mut;
use std::time::Instant;

/// Iterations below which a solve never counts as grown ([`super::SetupReuse`]): a warm-started
/// solve of a slowly changing system takes one to four iterations, and going from two to three is
/// no sign of a stale hierarchy.
const MIN_BASELINE: u32 = 5;

/// Restarts of the Krylov method from its last iterate when hypre reports convergence but the true
/// residual misses the tolerance (the recursively updated residual drifts from `b - A x`).
const MAX_RESTARTS: u32 = 2;
/// Passes with a tighter hypre tolerance when hypre's own stopping test (unweighted) is met but the
/// weighted residual is not ([`Solver::set_residual_weights`]).
const MAX_TIGHTENINGS: u32 = 8;

/// What one solve did. Every solve that returns `Ok` has met the tolerance on the true residual.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveReport {
    /// Krylov iterations, summed over restarts and over a repeated solve after a fresh setup; 0 for
    /// a zero right-hand side; refinement steps for the direct method.
    pub iterations: u32,
    /// True relative residual `||b - A x||_2 / ||b||_2` [-], computed after the solve (not
    /// hypre's recursively updated estimate).
    pub relative_residual: f64,
    /// AMG setup (or direct factorisation) time of this solve \[s\]; 0 when an earlier setup was used.
    pub setup_time_s: f64,
    /// Krylov iterations and residual checks \[s\].
    pub solve_time_s: f64,
    /// Whether the AMG setup (direct: the symbolic analysis) of an earlier solve was used.
    pub setup_reused: bool,
}

/// BoomerAMG configured as a preconditioner (one V-cycle, no tolerance).
struct Amg(h::HYPRE_Solver);

impl Amg {
    fn new(s: &AmgSettings) -> Result<Self, LinalgError> {
        let mut p: h::HYPRE_Solver = null_mut();
        // SAFETY: creates a solver object.
        check("HYPRE_BoomerAMGCreate", unsafe { h::HYPRE_BoomerAMGCreate(&mut p) })?;
        let amg = Amg(p);
        let relax = s.relaxation.hypre_code() as h::HYPRE_Int;
        // SAFETY (this block): `amg.0` is a live BoomerAMG object; parameters are in range
        // (validated settings).
        unsafe {
            check("HYPRE_BoomerAMGSetTol", h::HYPRE_BoomerAMGSetTol(amg.0, 0.0))?;
            check("HYPRE_BoomerAMGSetMaxIter", h::HYPRE_BoomerAMGSetMaxIter(amg.0, 1))?;
            check("HYPRE_BoomerAMGSetStrongThreshold", h::HYPRE_BoomerAMGSetStrongThreshold(amg.0, s.strong_threshold))?;
            check("HYPRE_BoomerAMGSetCoarsenType", h::HYPRE_BoomerAMGSetCoarsenType(amg.0, s.coarsening.hypre_code() as h::HYPRE_Int))?;
            check("HYPRE_BoomerAMGSetInterpType", h::HYPRE_BoomerAMGSetInterpType(amg.0, s.interpolation.hypre_code() as h::HYPRE_Int))?;
            check("HYPRE_BoomerAMGSetPMaxElmts", h::HYPRE_BoomerAMGSetPMaxElmts(amg.0, s.p_max_elements as h::HYPRE_Int))?;
            check("HYPRE_BoomerAMGSetCycleRelaxType", h::HYPRE_BoomerAMGSetCycleRelaxType(amg.0, relax, 1))?;
            check("HYPRE_BoomerAMGSetCycleRelaxType", h::HYPRE_BoomerAMGSetCycleRelaxType(amg.0, relax, 2))?;
            check("HYPRE_BoomerAMGSetNumSweeps", h::HYPRE_BoomerAMGSetNumSweeps(amg.0, s.sweeps as h::HYPRE_Int))?;
            check("HYPRE_BoomerAMGSetAggNumLevels", h::HYPRE_BoomerAMGSetAggNumLevels(amg.0, s.aggressive_levels as h::HYPRE_Int))?;
            check("HYPRE_BoomerAMGSetPrintLevel", h::HYPRE_BoomerAMGSetPrintLevel(amg.0, s.print_level as h::HYPRE_Int))?;
        }
        Ok(amg)
    }
}

impl Drop for Amg {
    fn drop(&mut self) {
        // SAFETY: created by HYPRE_BoomerAMGCreate, destroyed once (after the Krylov solver that
        // referred to it, see `Setup`).
        let code = unsafe { h::HYPRE_BoomerAMGDestroy(self.0) };
        warn_destroy("HYPRE_BoomerAMGDestroy", code);
    }
}

fn warn_destroy(call: &str, code: h::HYPRE_Int) {
    if code != 0 {
        tracing::warn!("{call}: {}", describe(code));
        // SAFETY: no arguments.
        unsafe { h::HYPRE_ClearAllErrors() };
    }
}

/// The hypre functions of one Krylov method.
#[derive(Clone, Copy)]
enum Kind {
    Pcg,
    Gmres,
    FlexGmres,
}

type ParFn = unsafe extern "C" fn(h::HYPRE_Solver, h::HYPRE_ParCSRMatrix, h::HYPRE_ParVector, h::HYPRE_ParVector) -> h::HYPRE_Int;

impl Kind {
    fn setup_fn(self) -> (&'static str, ParFn) {
        match self {
            Kind::Pcg => ("HYPRE_ParCSRPCGSetup", h::HYPRE_ParCSRPCGSetup),
            Kind::Gmres => ("HYPRE_ParCSRGMRESSetup", h::HYPRE_ParCSRGMRESSetup),
            Kind::FlexGmres => ("HYPRE_ParCSRFlexGMRESSetup", h::HYPRE_ParCSRFlexGMRESSetup),
        }
    }
    fn solve_fn(self) -> ParFn {
        match self {
            Kind::Pcg => h::HYPRE_ParCSRPCGSolve,
            Kind::Gmres => h::HYPRE_ParCSRGMRESSolve,
            Kind::FlexGmres => h::HYPRE_ParCSRFlexGMRESSolve,
        }
    }
}

/// A hypre Krylov solver with the AMG preconditioner plugged in.
struct Krylov {
    kind: Kind,
    h: h::HYPRE_Solver,
}

impl Krylov {
    fn new(ctx: &HypreContext, s: &SolverSettings, amg: &Amg) -> Result<Self, LinalgError> {
        let (tol, maxit, pl) = (s.tolerance, s.max_iterations as h::HYPRE_Int, s.print_level as h::HYPRE_Int);
        let (pre, pre_setup): (h::HYPRE_PtrToParSolverFcn, h::HYPRE_PtrToParSolverFcn) =
            (Some(h::HYPRE_BoomerAMGSolve), Some(h::HYPRE_BoomerAMGSetup));
        let mut p: h::HYPRE_Solver = null_mut();
        // SAFETY (this block): each branch creates a solver on the context's communicator, wraps it
        // at once (so it is destroyed on any error) and sets validated parameters; the AMG object
        // outlives the Krylov solver (drop order of `Setup`).
        unsafe {
            match s.method {
                Method::Pcg => {
                    check("HYPRE_ParCSRPCGCreate", h::HYPRE_ParCSRPCGCreate(ctx.raw(), &mut p))?;
                    let k = Krylov { kind: Kind::Pcg, h: p };
                    check("HYPRE_ParCSRPCGSetTol", h::HYPRE_ParCSRPCGSetTol(p, tol))?;
                    check("HYPRE_ParCSRPCGSetMaxIter", h::HYPRE_ParCSRPCGSetMaxIter(p, maxit))?;
                    // Stop on ||r||_2 / ||b||_2, the quantity checked afterwards, instead of hypre's
                    // default preconditioned norm.
                    check("HYPRE_ParCSRPCGSetTwoNorm", h::HYPRE_ParCSRPCGSetTwoNorm(p, 1))?;
                    check("HYPRE_ParCSRPCGSetPrintLevel", h::HYPRE_ParCSRPCGSetPrintLevel(p, pl))?;
                    check("HYPRE_ParCSRPCGSetPrecond", h::HYPRE_ParCSRPCGSetPrecond(p, pre, pre_setup, amg.0))?;
                    Ok(k)
                }
                Method::Gmres { restart } => {
                    check("HYPRE_ParCSRGMRESCreate", h::HYPRE_ParCSRGMRESCreate(ctx.raw(), &mut p))?;
                    let k = Krylov { kind: Kind::Gmres, h: p };
                    check("HYPRE_ParCSRGMRESSetKDim", h::HYPRE_ParCSRGMRESSetKDim(p, restart as h::HYPRE_Int))?;
                    check("HYPRE_ParCSRGMRESSetTol", h::HYPRE_ParCSRGMRESSetTol(p, tol))?;
                    check("HYPRE_ParCSRGMRESSetMaxIter", h::HYPRE_ParCSRGMRESSetMaxIter(p, maxit))?;
                    check("HYPRE_ParCSRGMRESSetPrintLevel", h::HYPRE_ParCSRGMRESSetPrintLevel(p, pl))?;
                    check("HYPRE_ParCSRGMRESSetPrecond", h::HYPRE_ParCSRGMRESSetPrecond(p, pre, pre_setup, amg.0))?;
                    Ok(k)
                }
                Method::FlexGmres { restart } => {
                    check("HYPRE_ParCSRFlexGMRESCreate", h::HYPRE_ParCSRFlexGMRESCreate(ctx.raw(), &mut p))?;
                    let k = Krylov { kind: Kind::FlexGmres, h: p };
                    check("HYPRE_ParCSRFlexGMRESSetKDim", h::HYPRE_ParCSRFlexGMRESSetKDim(p, restart as h::HYPRE_Int))?;
                    check("HYPRE_ParCSRFlexGMRESSetTol", h::HYPRE_ParCSRFlexGMRESSetTol(p, tol))?;
                    check("HYPRE_ParCSRFlexGMRESSetMaxIter", h::HYPRE_ParCSRFlexGMRESSetMaxIter(p, maxit))?;
                    check("HYPRE_ParCSRFlexGMRESSetPrintLevel", h::HYPRE_ParCSRFlexGMRESSetPrintLevel(p, pl))?;
                    check("HYPRE_ParCSRFlexGMRESSetPrecond", h::HYPRE_ParCSRFlexGMRESSetPrecond(p, pre, pre_setup, amg.0))?;
                    Ok(k)
                }
                Method::Direct => unreachable!("the direct method makes no hypre solver"),
            }
        }
    }

    /// hypre's stopping tolerance ||r||_2 / ||b||_2.
    fn set_tol(&self, tol: f64) -> Result<(), LinalgError> {
        // SAFETY: live solver; sets one double.
        let (name, code) = unsafe {
            match self.kind {
                Kind::Pcg => ("HYPRE_ParCSRPCGSetTol", h::HYPRE_ParCSRPCGSetTol(self.h, tol)),
                Kind::Gmres => ("HYPRE_ParCSRGMRESSetTol", h::HYPRE_ParCSRGMRESSetTol(self.h, tol)),
                Kind::FlexGmres => ("HYPRE_ParCSRFlexGMRESSetTol", h::HYPRE_ParCSRFlexGMRESSetTol(self.h, tol)),
            }
        };
        check(name, code)
    }

    /// Collective: the Krylov work vectors and the AMG hierarchy for `a`.
    fn setup(&self, a: &DistMatrix, b: &DistVector, x: &DistVector) -> Result<(), LinalgError> {
        let (name, f) = self.kind.setup_fn();
        // SAFETY: live solver, matrix and vectors on one partition.
        check(name, unsafe { f(self.h, a.parcsr(), b.par(), x.par()) })
    }

    /// Collective: one solve from the initial guess in `x`; returns hypre's raw error flag.
    fn solve(&self, a: &DistMatrix, b: &DistVector, x: &mut DistVector) -> h::HYPRE_Int {
        // SAFETY: live solver (set up on this partition), matrix and vectors. With a new matrix
        // the Krylov method and the finest AMG level use `a`; the coarse levels are the setup's.
        unsafe { (self.kind.solve_fn())(self.h, a.parcsr(), b.par(), x.par()) }
    }

    fn iterations(&self) -> Result<u32, LinalgError> {
        let mut it: h::HYPRE_Int = 0;
        // SAFETY: live solver; writes one integer.
        let (name, code) = unsafe {
            match self.kind {
                Kind::Pcg => ("HYPRE_ParCSRPCGGetNumIterations", h::HYPRE_ParCSRPCGGetNumIterations(self.h, &mut it)),
                Kind::Gmres => ("HYPRE_ParCSRGMRESGetNumIterations", h::HYPRE_ParCSRGMRESGetNumIterations(self.h, &mut it)),
                Kind::FlexGmres => ("HYPRE_ParCSRFlexGMRESGetNumIterations", h::HYPRE_ParCSRFlexGMRESGetNumIterations(self.h, &mut it)),
            }
        };
        check(name, code)?;
        Ok(it.max(0) as u32)
    }

    /// hypre's own (recursive) final relative residual, for the log.
    fn hypre_residual(&self) -> f64 {
        let mut r = f64::NAN;
        // SAFETY: live solver; writes one double.
        let code = unsafe {
            match self.kind {
                Kind::Pcg => h::HYPRE_ParCSRPCGGetFinalRelativeResidualNorm(self.h, &mut r),
                Kind::Gmres => h::HYPRE_ParCSRGMRESGetFinalRelativeResidualNorm(self.h, &mut r),
                Kind::FlexGmres => h::HYPRE_ParCSRFlexGMRESGetFinalRelativeResidualNorm(self.h, &mut r),
            }
        };
        if check("GetFinalRelativeResidualNorm", code).is_err() {
            return f64::NAN;
        }
        r
    }
}

impl Drop for Krylov {
    fn drop(&mut self) {
        // SAFETY: created by the matching Create, destroyed once.
        let (name, code) = unsafe {
            match self.kind {
                Kind::Pcg => ("HYPRE_ParCSRPCGDestroy", h::HYPRE_ParCSRPCGDestroy(self.h)),
                Kind::Gmres => ("HYPRE_ParCSRGMRESDestroy", h::HYPRE_ParCSRGMRESDestroy(self.h)),
                Kind::FlexGmres => ("HYPRE_ParCSRFlexGMRESDestroy", h::HYPRE_ParCSRFlexGMRESDestroy(self.h)),
            }
        };
        warn_destroy(name, code);
    }
}

/// An AMG hierarchy and the Krylov solver using it, with the bookkeeping of the reuse rule.
struct Setup {
    // Field order is drop order: the Krylov solver refers to the AMG object.
    krylov: Krylov,
    _amg: Amg,
    part: RowPartition,
    /// Solves that have used this setup.
    solves: u32,
    /// Iterations of the first solve on this setup.
    baseline: u32,
    /// Iterations of the latest solve on this setup.
    last: u32,
}

/// A linear solver for [`DistMatrix`] systems: owns the hypre solver objects and the AMG setup
/// between solves.
pub struct Solver {
    ctx: HypreContext,
    settings: SolverSettings,
    setup: Option<Setup>,
    /// Scratch for the true residual, on the partition of the last solve.
    residual: Option<DistVector>,
    direct: DirectSolver,
    /// Weights w of the residual norm ||w . r||_2 (this rank's rows), if set.
    weights: Option<Vec<f64>>,
    /// Scratch for the weighted vectors.
    weighted: Option<DistVector>,
    /// hypre's own tolerance, learned so that its unweighted test meets the weighted one.
    hypre_tol: f64,
}

impl std::fmt::Debug for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Solver({}, setup {})", self.settings.method.name(), if self.setup.is_some() { "held" } else { "none" })
    }
}

impl Solver {
    /// Validates `settings`; the direct method needs a single rank. Makes no hypre object yet.
    pub fn new(ctx: &HypreContext, settings: SolverSettings) -> Result<Self, LinalgError> {
        settings.validate()?;
        if settings.method == Method::Direct && ctx.size() > 1 {
            return Err(LinalgError::InvalidParameter {
                key: "method".into(),
                value: "direct".into(),
                allowed: format!("pcg, gmres or flexgmres on {} ranks (direct runs on one rank only)", ctx.size()),
            });
        }
        let direct = DirectSolver::new(settings.tolerance);
        let hypre_tol = settings.tolerance;
        Ok(Self { ctx: ctx.clone(), settings, setup: None, residual: None, direct, weights: None, weighted: None, hypre_tol })
    }

    /// Measures the residual as ||w . (b - A x)||_2 / ||w . b||_2 with the weights `w` of this
    /// rank's rows (`None`: unweighted). With w = D^(-1/2), D the diagonal, this is the relative
    /// residual of the unit-diagonal system D^(-1/2) A D^(-1/2) y = D^(-1/2) b, while the AMG
    /// hierarchy is built on A itself, whose rows of a conductance Laplacian sum to zero (the
    /// constant vector its interpolation is made to keep); built on the scaled matrix, the
    /// hierarchy loses that and the iterations grow with the bed's length (docs/performance.md,
    /// "The pressure solve at scale"). hypre stops on its unweighted ||r||_2 / ||b||_2, whose
    /// tolerance is tightened until the weighted test is met, and the tightening is kept for the
    /// next solves on the same AMG hierarchy.
    pub fn set_residual_weights(&mut self, w: Option<Vec<f64>>) {
        self.weights = w;
    }

    /// ||w . v||_2 (collective).
    fn norm(&mut self, v: &DistVector) -> Result<f64, LinalgError> {
        let Some(w) = &self.weights else { return Ok(v.dot(v)?.sqrt()) };
        let mut loc = v.to_local()?;
        if loc.len() != w.len() {
            return Err(LinalgError::Mismatch { what: format!("{} residual weights for {} rows", w.len(), loc.len()) });
        }
        for (x, wi) in loc.iter_mut().zip(w) {
            *x *= wi;
        }
        if self.weighted.as_ref().map(|s| s.partition() != v.partition()).unwrap_or(true) {
            self.weighted = Some(DistVector::zeros(v.partition())?);
        }
        let s = self.weighted.as_mut().expect("made above");
        s.set_local(&loc)?;
        Ok(s.dot(s)?.sqrt())
    }

    /// The relative residual of `x` (collective).
    fn relative_residual(&mut self, a: &DistMatrix, b: &DistVector, x: &DistVector, bnorm: f64) -> Result<f64, LinalgError> {
        let mut r = self.residual.take().expect("residual scratch exists");
        let out = residual(a, b, x, &mut r).and_then(|_| self.norm(&r)).map(|n| n / bnorm);
        self.residual = Some(r);
        out
    }

    pub fn settings(&self) -> &SolverSettings {
        &self.settings
    }

    /// Drops the AMG setup, so that the next solve builds a new one (for example after the
    /// topology of the network changed).
    pub fn reset_setup(&mut self) {
        self.setup = None;
    }

    /// Collective: solves `a x = b` from the initial guess in `x` (the previous time step's
    /// solution is a good one).
    ///
    /// Returns `Ok` only when the true relative residual `||b - A x||_2 / ||b||_2` (weighted, with
    /// [`Solver::set_residual_weights`]) is at most the tolerance; a zero `b` gives `x = 0` exactly, without a solve. Otherwise:
    /// [`LinalgError::NoConvergence`] with the residual reached (also for a singular system whose
    /// right-hand side is outside the range of `A`), [`LinalgError::NonFinite`] when the iterate
    /// became NaN or infinite (for example a singular coarse-grid solve), or
    /// [`LinalgError::Hypre`] for any other hypre error. Every rank gets the same outcome. After an
    /// error `x` holds the last iterate and the AMG setup is dropped.
    pub fn solve(&mut self, a: &DistMatrix, b: &DistVector, x: &mut DistVector) -> Result<SolveReport, LinalgError> {
        let part = a.partition().clone();
        if b.partition() != &part || x.partition() != &part || !part.context().same(&self.ctx) {
            return Err(LinalgError::Mismatch { what: "matrix, right-hand side, solution and solver must share one partition and context".into() });
        }
        if self.residual.as_ref().map(|r| r.partition() != &part).unwrap_or(true) {
            self.residual = Some(DistVector::zeros(&part)?);
        }
        let bnorm = self.norm(b)?;
        if !bnorm.is_finite() {
            return Err(LinalgError::NonFinite { what: "right-hand side norm".into() });
        }
        if bnorm == 0.0 {
            x.fill(0.0)?;
            return Ok(SolveReport { iterations: 0, relative_residual: 0.0, setup_time_s: 0.0, solve_time_s: 0.0, setup_reused: false });
        }
        let out = if self.settings.method == Method::Direct { self.solve_direct(a, b, x, bnorm) } else { self.solve_iterative(a, b, x, bnorm) };
        if out.is_err() {
            self.setup = None;
        }
        match &out {
            Ok(r) => tracing::debug!(
                method = self.settings.method.name(),
                iterations = r.iterations,
                residual = r.relative_residual,
                setup_s = r.setup_time_s,
                solve_s = r.solve_time_s,
                reused = r.setup_reused,
                "linear solve"
            ),
            Err(e) => tracing::debug!(method = self.settings.method.name(), "linear solve failed: {e}"),
        }
        out
    }

    /// Whether the reuse rule asks for a new setup before solving on `part`.
    fn needs_setup(&self, part: &RowPartition) -> bool {
        let Some(s) = &self.setup else { return true };
        let r = &self.settings.reuse;
        &s.part != part || s.solves >= r.max_solves || s.last as f64 > r.iteration_growth * s.baseline.max(MIN_BASELINE) as f64
    }

    /// `r`, taken by every rank alike: hypre's error flag is per process, so a call that fails on
    /// one rank alone would send that rank down the error path (a shorter flow step, a new
    /// attempt) while the others go on into the solve's collectives, and the run hangs. A 2-rank
    /// run of scene #4 with the fluid forces hung so, rank 0 in PCG's inner product and rank 1 in
    /// the next attempt's exchange. Every rank fails if any did (collective).
    fn agreed<T>(&self, call: &'static str, r: Result<T, LinalgError>) -> Result<T, LinalgError> {
        let mut failed = [r.is_err() as u64];
        self.ctx.max_u64(&mut failed);
        match r {
            Ok(_) if failed[0] != 0 => Err(LinalgError::Hypre { call, code: 0, description: "failed on another rank".into() }),
            r => r,
        }
    }

    fn new_setup(&mut self, a: &DistMatrix, b: &DistVector, x: &DistVector) -> Result<f64, LinalgError> {
        self.setup = None;
        let t = Instant::now();
        let built = (|| {
            let amg = Amg::new(&self.settings.amg)?;
            let krylov = Krylov::new(&self.ctx, &self.settings, &amg)?;
            krylov.setup(a, b, x)?;
            Ok((amg, krylov))
        })();
        let (amg, krylov) = self.agreed("Krylov and AMG setup", built)?;
        self.setup = Some(Setup { krylov, _amg: amg, part: a.partition().clone(), solves: 0, baseline: 0, last: 0 });
        Ok(t.elapsed().as_secs_f64())
    }

    fn solve_iterative(&mut self, a: &DistMatrix, b: &DistVector, x: &mut DistVector, bnorm: f64) -> Result<SolveReport, LinalgError> {
        let tol = self.settings.tolerance;
        let mut setup_time_s = 0.0;
        let mut reused = !self.needs_setup(a.partition());
        if !reused {
            // hypre's tolerance is learned anew on every hierarchy, so that a run restarted from
            // a checkpoint (which starts a new one) repeats the straight run's solves exactly.
            self.hypre_tol = tol;
            setup_time_s += self.new_setup(a, b, x)?;
        }
        let (mut total, mut on_this_setup, mut restarts, mut tightenings) = (0u32, 0u32, 0u32, 0u32);
        self.agreed("Krylov set tolerance", self.setup.as_ref().expect("a setup exists").krylov.set_tol(self.hypre_tol))?;
        // Setups redone inside the loop are timed as setup, not as solve.
        let mut setup_in_loop = 0.0;
        let t = Instant::now();
        loop {
            let s = self.setup.as_ref().expect("a setup exists");
            let code = s.krylov.solve(a, b, x);
            // The flag is per rank; take the union over ranks so that every rank decides alike.
            let mut flags = [code as u64];
            self.ctx.max_u64(&mut flags);
            let code_all = flags[0] as h::HYPRE_Int;
            let description = if code != 0 { describe(code) } else { String::new() };
            if code != 0 {
                // SAFETY: no arguments; the flag was read above.
                unsafe { h::HYPRE_ClearAllErrors() };
            }
            let iterations = self.agreed("Krylov iteration count", s.krylov.iterations())?;
            let hypre_res = s.krylov.hypre_residual();
            total += iterations;
            on_this_setup += iterations;
            let rel = self.relative_residual(a, b, x, bnorm)?;
            tracing::trace!(iterations, hypre_residual = hypre_res, true_residual = rel, reused, "krylov pass");
            if !rel.is_finite() {
                return Err(LinalgError::NonFinite { what: format!("solution after {total} iterations ({})", self.settings.method.name()) });
            }
            let other_bits = code_all & !h::HYPRE_ERROR_CONV;
            if other_bits != 0 {
                return Err(LinalgError::Hypre { call: "Krylov solve", code: code_all as i64, description });
            }
            if rel <= tol {
                // Far below the tolerance: loosen hypre's own for the next solves (never beyond
                // the tolerance itself).
                if rel < 0.05 * tol && self.hypre_tol < tol {
                    self.hypre_tol = (2.0 * self.hypre_tol).min(tol);
                }
                let s = self.setup.as_mut().expect("a setup exists");
                if s.solves == 0 {
                    s.baseline = on_this_setup;
                }
                s.solves += 1;
                s.last = on_this_setup;
                return Ok(SolveReport {
                    iterations: total,
                    relative_residual: rel,
                    setup_time_s,
                    solve_time_s: t.elapsed().as_secs_f64() - setup_in_loop,
                    setup_reused: reused,
                });
            }
            if self.weights.is_some() && code_all & h::HYPRE_ERROR_CONV == 0 && tightenings < MAX_TIGHTENINGS {
                // hypre's unweighted test was met, the weighted one not: tighten hypre's by the
                // shortfall and go on from the present iterate.
                tightenings += 1;
                self.hypre_tol = (self.hypre_tol * (0.5 * tol / rel).max(1e-4)).max(1e-300);
                self.agreed("Krylov set tolerance", self.setup.as_ref().expect("a setup exists").krylov.set_tol(self.hypre_tol))?;
                continue;
            }
            if reused {
                // A stale hierarchy: build a new one and continue from the present iterate.
                let st = self.new_setup(a, b, x)?;
                setup_time_s += st;
                setup_in_loop += st;
                self.agreed("Krylov set tolerance", self.setup.as_ref().expect("a setup exists").krylov.set_tol(self.hypre_tol))?;
                reused = false;
                on_this_setup = 0;
                continue;
            }
            if code_all & h::HYPRE_ERROR_CONV == 0 && restarts < MAX_RESTARTS {
                restarts += 1;
                continue;
            }
            return Err(LinalgError::NoConvergence { iterations: total, residual: rel });
        }
    }

    fn solve_direct(&mut self, a: &DistMatrix, b: &DistVector, x: &mut DistVector, bnorm: f64) -> Result<SolveReport, LinalgError> {
        let t = Instant::now();
        let rhs = b.to_local()?;
        let (sol, rep) = self.direct.solve_csr(a.csr(), &rhs)?;
        x.set_local(&sol)?;
        let rel = self.relative_residual(a, b, x, bnorm)?;
        if rel.is_nan() || rel > self.settings.tolerance {
            return Err(LinalgError::NoConvergence { iterations: rep.refinement_steps, residual: rel });
        }
        Ok(SolveReport {
            iterations: rep.refinement_steps,
            relative_residual: rel,
            setup_time_s: rep.factor_time_s,
            solve_time_s: t.elapsed().as_secs_f64() - rep.factor_time_s,
            setup_reused: rep.symbolic_reused,
        })
    }
}
