//! The pressure system of the flow stage as an object that lives across solves: it owns the hypre
//! context, the row partition, the matrix, the vectors and the solver, so that the AMG setup is
//! reused between steps ([`crate::linalg::SetupReuse`]) and the matrix values are replaced in place
//! while its pattern holds (faer's split of symbolic and numeric work, in hypre's terms).

use super::FlowError;
use crate::linalg::{DistMatrix, DistMatrixBuilder, DistVector, HypreContext, RowPartition, SolveReport, Solver, SolverSettings};
use crate::par::Comm;
use std::ops::Range;

/// What one solve of the system reports: the solver's report and how the matrix was set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SystemReport {
    pub solve: SolveReport,
    /// Whether the matrix values were replaced in place (same pattern as the previous solve).
    pub matrix_in_place: bool,
    /// Whether the main method failed and the GMRES fallback gave the solution.
    pub fallback: bool,
    /// Whether the fallback too stopped short of the tolerance and its iterate was taken, its
    /// residual within [`PressureSystem::inexact`].
    pub inexact: bool,
}

/// A distributed linear system `A x = b` over the owned rows of every rank, kept across solves.
pub struct PressureSystem {
    ctx: HypreContext,
    part: RowPartition,
    matrix: Option<DistMatrix>,
    rhs: DistVector,
    x: DistVector,
    solver: Solver,
    /// Restarted GMRES with the same AMG, built at the first solve the main method fails
    /// (conjugate gradients break down where round-off or a degenerate unit leaves the matrix
    /// short of positive definite).
    fallback: Option<Solver>,
    /// Relative residual [-] at which the fallback's iterate is taken when it too stops short of
    /// the tolerance (0: never). A Newton iteration on a conservative flux form can: its next
    /// pass corrects the rest, and the water stays conserved whatever the pressures.
    pub inexact: f64,
    in_place: bool,
    /// Weights of the residual norm, this rank's rows ([`Solver::set_residual_weights`]).
    weights: Option<Vec<f64>>,
}

impl std::fmt::Debug for PressureSystem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "PressureSystem(rows {:?}, {:?})", self.part.rows(), self.solver)
    }
}

impl PressureSystem {
    /// A system whose rank owns rows `rows` (contiguous, in rank order), solved with `settings`.
    /// Collective.
    pub fn new(rows: Range<u64>, settings: &SolverSettings, comm: &Comm) -> Result<Self, FlowError> {
        let ctx = HypreContext::new(comm)?;
        let part = ctx.partition(rows)?;
        let solver = Solver::new(&ctx, settings.clone())?;
        let rhs = DistVector::zeros(&part)?;
        let x = DistVector::zeros(&part)?;
        Ok(Self { ctx, part, matrix: None, rhs, x, solver, fallback: None, inexact: 0.0, in_place: false, weights: None })
    }

    /// Measures the residual of the next solves with the weights `w` of this rank's rows: with
    /// w = D^(-1/2) the tolerance is that of the unit-diagonal system, while the AMG works on the
    /// unscaled matrix ([`Solver::set_residual_weights`]).
    pub fn set_row_weights(&mut self, w: Vec<f64>) {
        self.weights = Some(w);
    }

    /// Rows of this rank.
    pub fn rows(&self) -> Range<u64> {
        self.part.rows()
    }

    /// An empty matrix builder for this system's rows.
    pub fn builder(&self) -> DistMatrixBuilder {
        DistMatrix::builder(&self.part)
    }

    /// Sets the matrix: in place when the pattern is that of the current matrix, else a new one.
    /// Collective.
    pub fn set_matrix(&mut self, m: DistMatrixBuilder) -> Result<(), FlowError> {
        self.in_place = m.assemble_into(&mut self.matrix)?;
        Ok(())
    }

    /// The current matrix, if set.
    pub fn matrix(&self) -> Option<&DistMatrix> {
        self.matrix.as_ref()
    }

    /// Replaces the values of the current matrix (same pattern, CSR order) in place. Collective.
    pub fn update_values(&mut self, vals: &[f64]) -> Result<(), FlowError> {
        self.matrix.as_mut().expect("a matrix to update").update_values(vals)?;
        self.in_place = true;
        Ok(())
    }

    /// Solves with right-hand side `b` from the initial guess `x0` (this rank's rows) and returns
    /// the solution of this rank's rows. Collective.
    pub fn solve(&mut self, b: &[f64], x0: &[f64]) -> Result<(Vec<f64>, SystemReport), FlowError> {
        let m = self.matrix.as_ref().expect("set_matrix before solve");
        self.rhs.set_local(b)?;
        self.x.set_local(x0)?;
        let (mut fallback, mut inexact) = (false, false);
        self.solver.set_residual_weights(self.weights.clone());
        let solve = match self.solver.solve(m, &self.rhs, &mut self.x) {
            Ok(s) => s,
            // Conjugate gradients that stop short (no convergence, a non-finite iterate): once
            // more from x0 with GMRES, which needs no positive definiteness; its failure is the
            // caller's to handle (a shorter step).
            Err(crate::linalg::LinalgError::NoConvergence { .. } | crate::linalg::LinalgError::NonFinite { .. })
                if self.solver.settings().method == crate::linalg::Method::Pcg =>
            {
                if self.fallback.is_none() {
                    let mut s = self.solver.settings().clone();
                    s.method = crate::linalg::Method::Gmres { restart: 50 };
                    self.fallback = Some(Solver::new(&self.ctx, s)?);
                }
                self.x.set_local(x0)?;
                let f = self.fallback.as_mut().expect("built above");
                f.set_residual_weights(self.weights.clone());
                let r = f.solve(m, &self.rhs, &mut self.x);
                // The fallback's setup is of this matrix only.
                f.reset_setup();
                fallback = true;
                match r {
                    Ok(r) => r,
                    Err(crate::linalg::LinalgError::NoConvergence { iterations, residual }) if residual <= self.inexact => {
                        inexact = true;
                        SolveReport { iterations, relative_residual: residual, setup_time_s: 0.0, solve_time_s: 0.0, setup_reused: false }
                    }
                    Err(e) => return Err(e.into()),
                }
            }
            Err(e) => return Err(e.into()),
        };
        Ok((self.x.to_local()?, SystemReport { solve, matrix_in_place: self.in_place, fallback, inexact }))
    }

    /// Drops the AMG setup: the next solve builds a new one.
    pub fn reset_setup(&mut self) {
        self.solver.reset_setup();
    }

    /// The hypre context (for tests and other systems on the same ranks).
    pub fn context(&self) -> &HypreContext {
        &self.ctx
    }
}
