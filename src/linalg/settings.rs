//! Linear-solver settings, as read from the case file.
//!
//! Every struct denies unknown keys and every field has a default, so a case file states only what
//! differs. [`SolverSettings::validate`] checks ranges before any hypre object is made; its errors
//! name the key, the value and what is allowed. A case file section reads, for example:
//!
//! ```toml
//! tolerance = 1e-10
//! max_iterations = 500
//! method = { type = "pcg" }            # or { type = "gmres", restart = 30 }, "flexgmres", "direct"
//!
//! [amg]
//! strong_threshold = 0.25
//! coarsening = "hmis"                  # "falgout" | "pmis" | "hmis"
//! interpolation = "ext+i"              # "classical" | "direct" | "standard" | "ext+i"
//! relaxation = "l1-symmetric-gauss-seidel"
//!
//! [reuse]
//! max_solves = 20
//! iteration_growth = 1.5
//! ```

use super::LinalgError;
use serde::{Deserialize, Serialize};

/// How the pressure system is solved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverSettings {
    /// Krylov method (or the direct reference solve). Default: conjugate gradients, since the
    /// pressure matrix of a conductance network with Dirichlet rows eliminated symmetrically is
    /// symmetric positive definite.
    pub method: Method,
    /// Relative residual `||b - A x||_2 / ||b||_2` [-] the solve must reach; checked on the true
    /// residual after hypre returns. Default 1e-10: pressures to about ten digits, well above the
    /// ~1e-15 floor of double precision and below any tolerance the flow step needs.
    pub tolerance: f64,
    /// Iteration cap of one Krylov solve. Default 500: AMG-preconditioned CG takes 10 to 40
    /// iterations on these graphs; 500 leaves room for badly scaled networks and still stops a
    /// stagnating solve of a singular system in well under a second per million unknowns.
    pub max_iterations: u32,
    /// hypre's own output of the Krylov solver on stdout: 0 silent (default), 1 summary, 2 every
    /// iteration. For debugging only; the solver's [`super::SolveReport`] carries the results.
    pub print_level: u8,
    /// BoomerAMG, the preconditioner of every Krylov method.
    pub amg: AmgSettings,
    /// When the AMG setup is redone.
    pub reuse: SetupReuse,
}

impl Default for SolverSettings {
    fn default() -> Self {
        Self {
            method: Method::Pcg,
            tolerance: 1e-10,
            max_iterations: 500,
            print_level: 0,
            amg: AmgSettings::default(),
            reuse: SetupReuse::default(),
        }
    }
}

/// The Krylov method, a tagged table in the case file: `method = { type = "pcg" }`. Read through a
/// flat table (`MethodTable`), so that a key the chosen method does not have is refused (serde's
/// internally tagged enums let extra keys beside a unit variant pass).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "MethodTable", into = "MethodTable")]
pub enum Method {
    /// Conjugate gradients (hypre ParCSR PCG), stopping on the 2-norm of the residual. Needs a
    /// symmetric positive definite matrix and a symmetric preconditioner (every relaxation offered
    /// here is symmetric).
    Pcg,
    /// Restarted GMRES (hypre ParCSR GMRES), for non-symmetric systems.
    Gmres {
        /// Krylov subspace size before a restart. Default 30 (hypre's default).
        restart: u32,
    },
    /// Flexible GMRES (hypre ParCSR FlexGMRES): tolerates a preconditioner that changes between
    /// iterations.
    FlexGmres {
        /// Krylov subspace size before a restart. Default 30.
        restart: u32,
    },
    /// Sparse Cholesky factorisation (faer) of the whole matrix: one rank only, for small systems
    /// and as the reference of the iterative methods. The AMG settings are ignored.
    Direct,
}

/// Names of [`Method`] in the case file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum MethodType {
    #[serde(rename = "pcg")]
    Pcg,
    #[serde(rename = "gmres")]
    Gmres,
    #[serde(rename = "flexgmres")]
    FlexGmres,
    #[serde(rename = "direct")]
    Direct,
}

/// `method` as read: the type and every key of any type.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MethodTable {
    #[serde(rename = "type")]
    kind: MethodType,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    restart: Option<u32>,
}

impl TryFrom<MethodTable> for Method {
    type Error = String;
    fn try_from(t: MethodTable) -> Result<Self, String> {
        let restart = t.restart.unwrap_or_else(default_restart);
        match (t.kind, t.restart) {
            (MethodType::Gmres, _) => Ok(Method::Gmres { restart }),
            (MethodType::FlexGmres, _) => Ok(Method::FlexGmres { restart }),
            (k, Some(_)) => Err(format!(
                "unknown field `restart` for type = \"{}\", expected `type` (only gmres and flexgmres restart)",
                if k == MethodType::Pcg { "pcg" } else { "direct" }
            )),
            (MethodType::Pcg, None) => Ok(Method::Pcg),
            (MethodType::Direct, None) => Ok(Method::Direct),
        }
    }
}

impl From<Method> for MethodTable {
    fn from(m: Method) -> Self {
        match m {
            Method::Pcg => MethodTable { kind: MethodType::Pcg, restart: None },
            Method::Direct => MethodTable { kind: MethodType::Direct, restart: None },
            Method::Gmres { restart } => MethodTable { kind: MethodType::Gmres, restart: Some(restart) },
            Method::FlexGmres { restart } => MethodTable { kind: MethodType::FlexGmres, restart: Some(restart) },
        }
    }
}

fn default_restart() -> u32 {
    30
}

impl Method {
    /// The name used in the case file.
    pub fn name(&self) -> &'static str {
        match self {
            Method::Pcg => "pcg",
            Method::Gmres { .. } => "gmres",
            Method::FlexGmres { .. } => "flexgmres",
            Method::Direct => "direct",
        }
    }
}

/// BoomerAMG parameters (hypre reference manual, "BoomerAMG"); one V-cycle per application.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AmgSettings {
    /// Strength threshold theta [-]: `j` strongly influences `i` if `-a_ij >= theta max_k(-a_ik)`.
    /// Default 0.25. hypre recommends 0.25 for 2-D and 0.5 for 3-D grid Laplacians; the pore graph
    /// is the dual of a tetrahedralisation, 3-D but with four neighbours per pore unit, like the
    /// 2-D five-point stencil. Measured on a 22 000-node diamond lattice (3-D, four neighbours,
    /// conductances over three decades), default settings, one rank: 0.25 takes 9 PCG iterations
    /// (solve 22 ms, setup 34 ms), 0.5 takes 11 (solve 24 ms, setup 18 ms); on 6-neighbour lattices
    /// the solve times are equal and 0.5 halves the setup. With the setup reused across time
    /// steps the solve dominates, hence 0.25; for one-off solves 0.5 is faster overall.
    pub strong_threshold: f64,
    /// Coarsening algorithm. Default HMIS: parallel-independent, low operator complexity, the
    /// pairing hypre recommends with ext+i interpolation.
    pub coarsening: Coarsening,
    /// Interpolation operator. Default ext+i (extended+i), the long-range interpolation that keeps
    /// HMIS/PMIS coarsening convergent (De Sterck, Falgout, Nolting, Yang 2008).
    pub interpolation: Interpolation,
    /// Largest number of entries per row of the interpolation matrix [-]; 0 = no truncation.
    /// Default 4, hypre's recommendation for ext+i: bounds the operator complexity.
    pub p_max_elements: u32,
    /// Smoother on the down and up sweeps (the coarsest level is solved by Gaussian elimination).
    /// Default l1 symmetric hybrid Gauss-Seidel: symmetric, so the V-cycle is a valid CG
    /// preconditioner, and l1-scaled, so it stays convergent however many ranks share the rows
    /// (Baker, Falgout, Kolev, Yang 2011).
    pub relaxation: Relaxation,
    /// Smoothing sweeps on each down and up pass [-]. Default 1.
    pub sweeps: u32,
    /// Number of finest levels coarsened aggressively [-]. Default 0: the pore graph is sparse
    /// (about five entries per row), so the operator complexity is low without it, and aggressive
    /// coarsening costs iterations.
    pub aggressive_levels: u32,
    /// hypre's own BoomerAMG output on stdout: 0 silent (default), 1 setup statistics. For
    /// debugging only.
    pub print_level: u8,
}

impl Default for AmgSettings {
    fn default() -> Self {
        Self {
            strong_threshold: 0.25,
            coarsening: Coarsening::Hmis,
            interpolation: Interpolation::ExtPlusI,
            p_max_elements: 4,
            relaxation: Relaxation::L1SymmetricGaussSeidel,
            sweeps: 1,
            aggressive_levels: 0,
            print_level: 0,
        }
    }
}

/// BoomerAMG coarsening (`HYPRE_BoomerAMGSetCoarsenType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Coarsening {
    /// Falgout (Ruge-Stueben inside each rank, CLJP across): hypre code 6.
    Falgout,
    /// Parallel modified independent set: hypre code 8.
    Pmis,
    /// Hybrid modified independent set (Ruge-Stueben first pass, then PMIS): hypre code 10.
    Hmis,
}

impl Coarsening {
    /// hypre's integer code.
    pub fn hypre_code(self) -> i32 {
        match self {
            Coarsening::Falgout => 6,
            Coarsening::Pmis => 8,
            Coarsening::Hmis => 10,
        }
    }
}

/// BoomerAMG interpolation (`HYPRE_BoomerAMGSetInterpType`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Interpolation {
    /// Classical modified interpolation: hypre code 0.
    #[serde(rename = "classical")]
    Classical,
    /// Direct interpolation: hypre code 3.
    #[serde(rename = "direct")]
    Direct,
    /// Standard interpolation: hypre code 8.
    #[serde(rename = "standard")]
    Standard,
    /// Extended+i interpolation: hypre code 6.
    #[serde(rename = "ext+i")]
    ExtPlusI,
}

impl Interpolation {
    /// hypre's integer code.
    pub fn hypre_code(self) -> i32 {
        match self {
            Interpolation::Classical => 0,
            Interpolation::Direct => 3,
            Interpolation::Standard => 8,
            Interpolation::ExtPlusI => 6,
        }
    }
}

/// BoomerAMG smoother (`HYPRE_BoomerAMGSetCycleRelaxType` on the down and up sweeps). All are
/// symmetric over one V-cycle, as CG needs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Relaxation {
    /// Hybrid symmetric Gauss-Seidel (Jacobi across ranks): hypre code 6.
    SymmetricGaussSeidel,
    /// l1-scaled hybrid symmetric Gauss-Seidel: hypre code 8.
    L1SymmetricGaussSeidel,
    /// l1-scaled Jacobi: hypre code 18.
    L1Jacobi,
    /// Chebyshev polynomial smoother: hypre code 16.
    Chebyshev,
}

impl Relaxation {
    /// hypre's integer code.
    pub fn hypre_code(self) -> i32 {
        match self {
            Relaxation::SymmetricGaussSeidel => 6,
            Relaxation::L1SymmetricGaussSeidel => 8,
            Relaxation::L1Jacobi => 18,
            Relaxation::Chebyshev => 16,
        }
    }
}

/// When the AMG hierarchy built for one matrix is used again for the next one.
///
/// Between time steps the conductances change a little and the sparsity pattern not at all, so the
/// hierarchy of an earlier matrix (its coarse grids, interpolation and coarse operators) remains a
/// good preconditioner; only the finest-level smoother sees the new matrix. Its quality decays as
/// the matrix drifts, which shows as a growing iteration count. The setup is redone before a solve
/// when any of these holds: no setup exists yet; the row partition changed;
/// `max_solves` solves have used the present setup; the last solve took more than
/// `iteration_growth` times the iterations of the first solve on this setup. A reused setup that
/// fails to converge is redone at once and the solve repeated, so reuse never turns into an error.
/// The rule uses iteration counts only, which all ranks share, so every rank decides alike.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SetupReuse {
    /// Largest number of solves that share one setup [-]; 1 = a new setup for every solve.
    /// Default 20: bounds how stale the hierarchy may get even when iterations do not grow.
    pub max_solves: u32,
    /// Iteration growth factor that triggers a new setup [-], at least 1. Default 1.5: a BoomerAMG
    /// setup costs about as much as a fresh solve, so once staleness adds half again to the
    /// iterations, the next setup pays for itself within a few solves. The first solve's
    /// iterations count as at least 5, so that a warm-started solve going from two iterations to
    /// three does not trigger a setup.
    pub iteration_growth: f64,
}

impl Default for SetupReuse {
    fn default() -> Self {
        Self { max_solves: 20, iteration_growth: 1.5 }
    }
}

fn invalid(key: &str, value: impl std::fmt::Display, allowed: &str) -> LinalgError {
    LinalgError::InvalidParameter { key: key.to_string(), value: value.to_string(), allowed: allowed.to_string() }
}

impl SolverSettings {
    /// Checks every range; the error names the key (as in the case file), the value and what is
    /// allowed.
    pub fn validate(&self) -> Result<(), LinalgError> {
        let t = self.tolerance;
        if !(t.is_finite() && (1e-15..1.0).contains(&t)) {
            return Err(invalid("tolerance", t, "a relative residual in [1e-15, 1)"));
        }
        if self.max_iterations == 0 || self.max_iterations > i32::MAX as u32 {
            return Err(invalid("max_iterations", self.max_iterations, "an integer in [1, 2^31 - 1]"));
        }
        if self.print_level > 3 {
            return Err(invalid("print_level", self.print_level, "0, 1, 2 or 3"));
        }
        if let Method::Gmres { restart } | Method::FlexGmres { restart } = self.method {
            if !(1..=1000).contains(&restart) {
                return Err(invalid("method.restart", restart, "an integer in [1, 1000]"));
            }
        }
        let a = &self.amg;
        if !(a.strong_threshold.is_finite() && a.strong_threshold > 0.0 && a.strong_threshold < 1.0) {
            return Err(invalid("amg.strong_threshold", a.strong_threshold, "a number in (0, 1)"));
        }
        if a.p_max_elements > 100 {
            return Err(invalid("amg.p_max_elements", a.p_max_elements, "an integer in [0, 100] (0 = no truncation)"));
        }
        if !(1..=100).contains(&a.sweeps) {
            return Err(invalid("amg.sweeps", a.sweeps, "an integer in [1, 100]"));
        }
        if a.aggressive_levels > 25 {
            return Err(invalid("amg.aggressive_levels", a.aggressive_levels, "an integer in [0, 25]"));
        }
        if a.print_level > 3 {
            return Err(invalid("amg.print_level", a.print_level, "0, 1, 2 or 3"));
        }
        let r = &self.reuse;
        if r.max_solves == 0 {
            return Err(invalid("reuse.max_solves", r.max_solves, "an integer >= 1 (1 = no reuse)"));
        }
        if !(r.iteration_growth.is_finite() && r.iteration_growth >= 1.0) {
            return Err(invalid("reuse.iteration_growth", r.iteration_growth, "a finite number >= 1"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_an_empty_table_gives_them() {
        let s: SolverSettings = toml::from_str("").unwrap();
        assert_eq!(s, SolverSettings::default());
        s.validate().unwrap();
        assert_eq!(s.method, Method::Pcg);
        assert_eq!(s.amg.coarsening.hypre_code(), 10);
        assert_eq!(s.amg.interpolation.hypre_code(), 6);
        assert_eq!(s.amg.relaxation.hypre_code(), 8);
    }

    #[test]
    fn case_file_spelling() {
        let s: SolverSettings = toml::from_str(
            r#"
            tolerance = 1e-8
            method = { type = "gmres", restart = 50 }
            [amg]
            strong_threshold = 0.5
            coarsening = "pmis"
            interpolation = "ext+i"
            relaxation = "l1-jacobi"
            [reuse]
            max_solves = 1
            "#,
        )
        .unwrap();
        assert_eq!(s.method, Method::Gmres { restart: 50 });
        assert_eq!(s.amg.coarsening, Coarsening::Pmis);
        assert_eq!(s.amg.relaxation, Relaxation::L1Jacobi);
        assert_eq!(s.reuse.max_solves, 1);
        assert_eq!(s.reuse.iteration_growth, 1.5);
        let f: SolverSettings = toml::from_str(r#"method = { type = "flexgmres" }"#).unwrap();
        assert_eq!(f.method, Method::FlexGmres { restart: 30 });
        let d: SolverSettings = toml::from_str(r#"method = { type = "direct" }"#).unwrap();
        assert_eq!(d.method, Method::Direct);
    }

    #[test]
    fn unknown_keys_and_names_are_refused() {
        assert!(toml::from_str::<SolverSettings>("tolerence = 1e-8").is_err());
        assert!(toml::from_str::<SolverSettings>("[amg]\ntheta = 0.5").is_err());
        assert!(toml::from_str::<SolverSettings>(r#"method = { type = "bicgstab" }"#).is_err());
        assert!(toml::from_str::<SolverSettings>(r#"method = { type = "gmres", restrat = 5 }"#).is_err());
        assert!(toml::from_str::<SolverSettings>("[amg]\ncoarsening = \"cljp\"").is_err());
    }

    #[test]
    fn validation_names_key_value_and_range() {
        let s = SolverSettings { tolerance: 0.0, ..SolverSettings::default() };
        match s.validate() {
            Err(LinalgError::InvalidParameter { key, value, allowed }) => {
                assert_eq!(key, "tolerance");
                assert_eq!(value, "0");
                assert!(allowed.contains("[1e-15, 1)"));
            }
            other => panic!("expected InvalidParameter, got {other:?}"),
        }
        let mut s = SolverSettings::default();
        s.amg.strong_threshold = 1.0;
        assert!(matches!(s.validate(), Err(LinalgError::InvalidParameter { key, .. }) if key == "amg.strong_threshold"));
        let mut s = SolverSettings::default();
        s.reuse.iteration_growth = 0.5;
        assert!(matches!(s.validate(), Err(LinalgError::InvalidParameter { key, .. }) if key == "reuse.iteration_growth"));
        let s = SolverSettings { method: Method::Gmres { restart: 0 }, ..SolverSettings::default() };
        assert!(matches!(s.validate(), Err(LinalgError::InvalidParameter { key, .. }) if key == "method.restart"));
    }
}
