//! Owned hypre objects: the communicator they live on, the row partition, distributed matrices and
//! vectors. Every type frees its hypre object on drop; every hypre return code becomes a
//! [`LinalgError`].

use super::csr::Csr;
use super::LinalgError;
use crate::par::Comm;
use hypre_sys as h;
use mpi::collective::SystemOperation;
use mpi::raw::AsRaw;
use mpi::topology::SimpleCommunicator;
use mpi::traits::*;
use std::ffi::CStr;
use std::ops::Range;
use std::os::raw::{c_char, c_void};
use std::ptr::null_mut;
use std::rc::Rc;
use std::sync::OnceLock;

/// Turns a hypre return code into a result. On an error the flag is described (every set bit) and
/// then cleared, since hypre's flag is sticky and would otherwise fail every later call.
pub(crate) fn check(call: &'static str, code: h::HYPRE_Int) -> Result<(), LinalgError> {
    if code == 0 {
        return Ok(());
    }
    let description = describe(code);
    // SAFETY: no arguments; resets hypre's global flag.
    unsafe { h::HYPRE_ClearAllErrors() };
    Err(LinalgError::Hypre { call, code: code as i64, description })
}

/// hypre's text for every bit set in `code`, joined. Must run before the flag is cleared (the
/// argument index of `HYPRE_ERROR_ARG` is read from the global flag).
pub(crate) fn describe(code: h::HYPRE_Int) -> String {
    let bits = [h::HYPRE_ERROR_GENERIC, h::HYPRE_ERROR_MEMORY, h::HYPRE_ERROR_ARG, h::HYPRE_ERROR_CONV];
    let mut parts = Vec::new();
    for bit in bits {
        if code & bit != 0 {
            let mut buf = [0 as c_char; 256];
            // SAFETY: hypre writes at most ~30 bytes and a terminating NUL into the 256-byte buffer.
            unsafe { h::HYPRE_DescribeError(bit, buf.as_mut_ptr()) };
            // SAFETY: the buffer is NUL-terminated (zero-initialised, written by sprintf).
            parts.push(unsafe { CStr::from_ptr(buf.as_ptr()) }.to_string_lossy().trim().to_string());
        }
    }
    let known = bits.iter().fold(0, |a, b| a | b) | (31 << 3);
    if code & !known != 0 {
        parts.push(format!("[unknown bits {:#x}]", code & !known));
    }
    parts.join(" ")
}

/// Calls `HYPRE_Init` once per process.
fn init_hypre() -> Result<(), LinalgError> {
    static INIT: OnceLock<(h::HYPRE_Int, String)> = OnceLock::new();
    let (code, description) = INIT.get_or_init(|| {
        // SAFETY: MPI is initialised (checked by the caller); runs once per process.
        let code = unsafe { h::HYPRE_Init() };
        let description = if code != 0 { describe(code) } else { String::new() };
        // SAFETY: no arguments.
        unsafe { h::HYPRE_ClearAllErrors() };
        (code, description)
    });
    if *code != 0 {
        return Err(LinalgError::Hypre { call: "HYPRE_Init", code: *code as i64, description: description.clone() });
    }
    Ok(())
}

struct ContextInner {
    /// A duplicate of the run's communicator, owned here so that hypre's messages never match the
    /// application's and the handle outlives every hypre object (each holds this `Rc`).
    comm: SimpleCommunicator,
    rank: usize,
    size: usize,
}

/// The communicator every hypre object of one solver lives on.
///
/// hypre needs MPI initialised, also on a single rank: with [`Comm::local`] (no MPI of its own) the
/// context uses `MPI_COMM_SELF`, which exists only once `mpi::initialize` has run in the process;
/// otherwise [`HypreContext::new`] returns [`LinalgError::MpiNotInitialized`]. `HYPRE_Init` is called
/// on first use; `HYPRE_Finalize` is not called (it would have to follow the destruction of every
/// hypre object and precede `MPI_Finalize`, an order a library cannot enforce; in host builds it
/// only frees the global handle, which process exit reclaims).
///
/// Every object made from a context must be dropped before MPI is finalised (before the rsmpi
/// `Universe` is dropped). Contexts and their objects are neither `Send` nor `Sync`: hypre has
/// global state and must be called from one thread at a time.
#[derive(Clone)]
pub struct HypreContext {
    inner: Rc<ContextInner>,
}

impl std::fmt::Debug for HypreContext {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "HypreContext(rank {} of {})", self.inner.rank, self.inner.size)
    }
}

impl HypreContext {
    /// Collective over `comm`: duplicates its communicator (`MPI_COMM_SELF` for [`Comm::local`],
    /// which gives a one-rank context on each process, also under `mpirun`).
    pub fn new(comm: &Comm) -> Result<Self, LinalgError> {
        if !mpi::environment::is_initialized() || mpi::environment::is_finalized() {
            return Err(LinalgError::MpiNotInitialized);
        }
        init_hypre()?;
        let comm = match comm.raw() {
            Some(world) => world.duplicate(),
            None => SimpleCommunicator::self_comm().duplicate(),
        };
        let (rank, size) = (comm.rank() as usize, comm.size() as usize);
        Ok(Self { inner: Rc::new(ContextInner { comm, rank, size }) })
    }

    /// This rank's number in the context's communicator.
    pub fn rank(&self) -> usize {
        self.inner.rank
    }

    /// Number of ranks.
    pub fn size(&self) -> usize {
        self.inner.size
    }

    /// The raw handle for hypre.
    pub(crate) fn raw(&self) -> h::MPI_Comm {
        self.inner.comm.as_raw()
    }

    pub(crate) fn same(&self, other: &HypreContext) -> bool {
        Rc::ptr_eq(&self.inner, &other.inner)
    }

    /// Element-wise minimum over ranks.
    pub(crate) fn min_u64(&self, x: &mut [u64]) {
        if self.size() > 1 {
            let send = x.to_vec();
            self.inner.comm.all_reduce_into(&send[..], x, SystemOperation::min());
        }
    }

    /// Element-wise maximum over ranks.
    pub(crate) fn max_u64(&self, x: &mut [u64]) {
        if self.size() > 1 {
            let send = x.to_vec();
            self.inner.comm.all_reduce_into(&send[..], x, SystemOperation::max());
        }
    }

    /// Collective: the row partition in which this rank owns global rows `rows` (`lo..hi`). The
    /// ranges of ranks 0, 1, ... must follow each other without gap from 0; the global size is the
    /// last `hi`. Empty ranges are allowed.
    pub fn partition(&self, rows: Range<u64>) -> Result<RowPartition, LinalgError> {
        let mine = [rows.start, rows.end];
        let mut all = vec![0u64; 2 * self.size()];
        if self.size() > 1 {
            self.inner.comm.all_gather_into(&mine[..], &mut all[..]);
        } else {
            all.copy_from_slice(&mine);
        }
        let mut expected = 0u64;
        let mut offsets = Vec::with_capacity(self.size() + 1);
        offsets.push(0);
        for (r, pair) in all.chunks(2).enumerate() {
            if pair[0] != expected || pair[1] < pair[0] {
                return Err(LinalgError::BadPartition {
                    rank: r,
                    lo: pair[0],
                    hi: pair[1],
                    expected_lo: expected,
                });
            }
            expected = pair[1];
            offsets.push(expected);
        }
        let n = expected;
        let big_max = h::HYPRE_BigInt::MAX as u64;
        let int_max = h::HYPRE_Int::MAX as u64;
        // Judged on the gathered ranges, so that every rank decides alike.
        let most_local = all.chunks(2).map(|p| p[1] - p[0]).max().unwrap_or(0);
        if n > big_max || most_local > int_max {
            return Err(LinalgError::IndexOverflow { what: format!("{n} unknowns (up to {most_local} on one rank)"), max: big_max.min(int_max) });
        }
        Ok(RowPartition { ctx: self.clone(), lo: rows.start, hi: rows.end, n, offsets: offsets.into() })
    }
}

/// The rows one rank owns, `lo..hi`, out of `n` on all ranks; made by [`HypreContext::partition`].
///
/// Two partitions are equal when they share the context and every rank's range is the same, so
/// that all ranks agree on the comparison.
#[derive(Clone, Debug)]
pub struct RowPartition {
    ctx: HypreContext,
    lo: u64,
    hi: u64,
    n: u64,
    /// First row of every rank, then `n`.
    offsets: Rc<[u64]>,
}

impl PartialEq for RowPartition {
    fn eq(&self, o: &Self) -> bool {
        self.ctx.same(&o.ctx) && (Rc::ptr_eq(&self.offsets, &o.offsets) || self.offsets == o.offsets)
    }
}

impl RowPartition {
    /// This rank's global rows.
    pub fn rows(&self) -> Range<u64> {
        self.lo..self.hi
    }

    /// Number of rows on this rank.
    pub fn local_len(&self) -> usize {
        (self.hi - self.lo) as usize
    }

    /// Number of rows on all ranks.
    pub fn global_len(&self) -> u64 {
        self.n
    }

    pub fn context(&self) -> &HypreContext {
        &self.ctx
    }

    /// hypre's inclusive bounds `(lower, upper)`; `upper = lower - 1` for an empty range.
    fn bounds(&self) -> (h::HYPRE_BigInt, h::HYPRE_BigInt) {
        (self.lo as h::HYPRE_BigInt, self.hi as h::HYPRE_BigInt - 1)
    }
}

/// Collects one rank's matrix entries; [`DistMatrixBuilder::assemble`] hands them to hypre.
#[derive(Debug)]
pub struct DistMatrixBuilder {
    part: RowPartition,
    entries: Vec<(u64, u64, f64)>,
}

/// A square sparse matrix distributed by rows (a hypre IJ matrix in ParCSR storage).
///
/// Each rank sets entries of its own rows `lo..hi` only; columns may be anywhere in `0..n`.
/// Entries added twice are summed. Every row needs a non-zero diagonal (the AMG smoothers divide by
/// it, and for the pressure systems of this crate a zero diagonal means an unknown without any
/// conductance: a singular matrix). The local rows are also kept in Rust (about the memory of
/// hypre's copy) for the direct method.
pub struct DistMatrix {
    part: RowPartition,
    ij: h::HYPRE_IJMatrix,
    parcsr: h::HYPRE_ParCSRMatrix,
    csr: Csr,
}

impl std::fmt::Debug for DistMatrix {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "DistMatrix(rows {:?} of {}, {} local entries)", self.part.rows(), self.part.n, self.csr.nnz())
    }
}

impl DistMatrix {
    /// An empty builder for the rows of `part`.
    pub fn builder(part: &RowPartition) -> DistMatrixBuilder {
        DistMatrixBuilder { part: part.clone(), entries: Vec::new() }
    }

    pub fn partition(&self) -> &RowPartition {
        &self.part
    }

    /// Number of stored entries in this rank's rows (duplicates merged).
    pub fn local_nnz(&self) -> usize {
        self.csr.nnz()
    }

    pub(crate) fn csr(&self) -> &Csr {
        &self.csr
    }

    /// Position of entry (`row`, `col`) among this rank's stored values (CSR order), if stored.
    pub fn position(&self, row: u64, col: u64) -> Option<usize> {
        let i = row.checked_sub(self.part.lo)? as usize;
        if i >= self.csr.n_rows() {
            return None;
        }
        let r = self.csr.row_ptr[i]..self.csr.row_ptr[i + 1];
        self.csr.cols[r.clone()].binary_search(&col).ok().map(|k| r.start + k)
    }

    /// Collective: replaces the values of this rank's stored entries with `vals`, in CSR order
    /// (see [`Self::position`]); the pattern, the hypre object and any solver setup on it stay.
    pub fn update_values(&mut self, vals: &[f64]) -> Result<(), LinalgError> {
        if vals.len() != self.csr.nnz() {
            return Err(LinalgError::Mismatch { what: format!("{} values for {} stored entries", vals.len(), self.csr.nnz()) });
        }
        if let Some(k) = vals.iter().position(|v| !v.is_finite()) {
            return Err(LinalgError::NonFinite { what: format!("matrix value {k} = {}", vals[k]) });
        }
        let mut csr = self.csr.clone();
        csr.vals.copy_from_slice(vals);
        self.set_values(csr)
    }

    pub(crate) fn parcsr(&self) -> h::HYPRE_ParCSRMatrix {
        self.parcsr
    }
}

impl Drop for DistMatrix {
    fn drop(&mut self) {
        // SAFETY: `ij` was created by HYPRE_IJMatrixCreate and is destroyed once, here; the ParCSR
        // object belongs to it.
        let code = unsafe { h::HYPRE_IJMatrixDestroy(self.ij) };
        if code != 0 {
            tracing::warn!("HYPRE_IJMatrixDestroy: {}", describe(code));
            // SAFETY: no arguments.
            unsafe { h::HYPRE_ClearAllErrors() };
        }
    }
}

impl DistMatrixBuilder {
    /// Room for `additional` more entries.
    pub fn reserve(&mut self, additional: usize) {
        self.entries.reserve(additional);
    }

    /// Adds `value` to entry (`row`, `col`); `row` must be one of this rank's rows. Local (no
    /// communication): an error here concerns this rank only, so a caller that cannot recover
    /// should stop every rank ([`Comm::abort`]) rather than skip the collective
    /// [`assemble`](Self::assemble).
    pub fn add(&mut self, row: u64, col: u64, value: f64) -> Result<(), LinalgError> {
        let p = &self.part;
        if !(p.lo..p.hi).contains(&row) || col >= p.n {
            return Err(LinalgError::EntryOutOfRange { row, col, rows: p.lo..p.hi, n: p.n });
        }
        if !value.is_finite() {
            return Err(LinalgError::NonFinite { what: format!("matrix entry ({row}, {col}) = {value}") });
        }
        self.entries.push((row, col, value));
        Ok(())
    }

    /// Collective: merges the entries, checks that every row has a non-zero diagonal (all ranks
    /// fail alike, naming the lowest such row), and builds the hypre matrix.
    pub fn assemble(self) -> Result<DistMatrix, LinalgError> {
        let part = self.part.clone();
        let csr = self.checked_csr()?;
        DistMatrix::create(part, csr)
    }

    /// Collective: as [`assemble`](Self::assemble), but when `into` holds a matrix of the same
    /// partition whose stored entries sit at the same positions on every rank, only its values are
    /// replaced (re-initialising the hypre matrix in place), so that the hypre object, and the solver
    /// set up on it, stays. Returns whether the values were updated in place.
    pub fn assemble_into(self, into: &mut Option<DistMatrix>) -> Result<bool, LinalgError> {
        let part = self.part.clone();
        let csr = self.checked_csr()?;
        let mine = into.as_ref().is_some_and(|m| m.part == part && m.csr.row_ptr == csr.row_ptr && m.csr.cols == csr.cols);
        let mut flags = [u64::from(!mine)];
        part.ctx.max_u64(&mut flags);
        if flags[0] == 0 {
            let m = into.as_mut().expect("checked above");
            m.set_values(csr)?;
            return Ok(true);
        }
        *into = Some(DistMatrix::create(part, csr)?);
        Ok(false)
    }

    /// The merged rows, with the collective zero-diagonal and size checks.
    fn checked_csr(self) -> Result<Csr, LinalgError> {
        let part = self.part;
        let csr = Csr::from_entries(part.lo, part.local_len(), self.entries);
        let mut flags = [csr.first_zero_diagonal().unwrap_or(u64::MAX)];
        part.ctx.min_u64(&mut flags);
        if flags[0] != u64::MAX {
            return Err(LinalgError::ZeroDiagonal { row: flags[0] });
        }
        Ok(csr)
    }
}

impl DistMatrix {
    /// Collective: a new hypre matrix of the rows `csr` on `part`.
    fn create(part: RowPartition, csr: Csr) -> Result<DistMatrix, LinalgError> {
        if csr.nnz() > h::HYPRE_Int::MAX as usize {
            return Err(LinalgError::IndexOverflow { what: format!("{} matrix entries on one rank", csr.nnz()), max: h::HYPRE_Int::MAX as u64 });
        }
        let (lower, upper) = part.bounds();
        let n_rows = csr.n_rows();
        let mut diag = vec![0 as h::HYPRE_Int; n_rows];
        let mut offd = vec![0 as h::HYPRE_Int; n_rows];
        let mut ncols = vec![0 as h::HYPRE_Int; n_rows];
        for i in 0..n_rows {
            let (c, _) = csr.row(i);
            let d = c.iter().filter(|&&j| (part.lo..part.hi).contains(&j)).count();
            diag[i] = d as h::HYPRE_Int;
            offd[i] = (c.len() - d) as h::HYPRE_Int;
            ncols[i] = c.len() as h::HYPRE_Int;
        }
        let rows: Vec<h::HYPRE_BigInt> = (part.lo..part.hi).map(|r| r as h::HYPRE_BigInt).collect();
        let cols: Vec<h::HYPRE_BigInt> = csr.cols.iter().map(|&c| c as h::HYPRE_BigInt).collect();

        let mut ij: h::HYPRE_IJMatrix = null_mut();
        // SAFETY: valid communicator and bounds; `ij` receives the new handle.
        check("HYPRE_IJMatrixCreate", unsafe { h::HYPRE_IJMatrixCreate(part.ctx.raw(), lower, upper, lower, upper, &mut ij) })?;
        // From here on the matrix is freed on every return.
        let mut m = DistMatrix { part: part.clone(), ij, parcsr: null_mut(), csr: Csr::default() };
        // SAFETY (this block): `m.ij` is a live IJ matrix; the arrays hold `n_rows` row counts and
        // sum(ncols) = cols.len() = vals.len() entries, as hypre reads them; hypre does not keep
        // the pointers.
        unsafe {
            check("HYPRE_IJMatrixSetObjectType", h::HYPRE_IJMatrixSetObjectType(m.ij, h::HYPRE_PARCSR))?;
            check("HYPRE_IJMatrixSetDiagOffdSizes", h::HYPRE_IJMatrixSetDiagOffdSizes(m.ij, diag.as_ptr(), offd.as_ptr()))?;
            check("HYPRE_IJMatrixInitialize", h::HYPRE_IJMatrixInitialize(m.ij))?;
            check(
                "HYPRE_IJMatrixSetValues",
                h::HYPRE_IJMatrixSetValues(m.ij, n_rows as h::HYPRE_Int, ncols.as_mut_ptr(), rows.as_ptr(), cols.as_ptr(), csr.vals.as_ptr()),
            )?;
            check("HYPRE_IJMatrixAssemble", h::HYPRE_IJMatrixAssemble(m.ij))?;
            let mut obj: *mut c_void = null_mut();
            check("HYPRE_IJMatrixGetObject", h::HYPRE_IJMatrixGetObject(m.ij, &mut obj))?;
            m.parcsr = obj as h::HYPRE_ParCSRMatrix;
        }
        m.csr = csr;
        Ok(m)
    }

    /// Collective: replaces the values of the stored entries (same pattern, checked by the caller).
    fn set_values(&mut self, csr: Csr) -> Result<(), LinalgError> {
        let n_rows = csr.n_rows();
        let mut ncols: Vec<h::HYPRE_Int> = (0..n_rows).map(|i| (csr.row_ptr[i + 1] - csr.row_ptr[i]) as h::HYPRE_Int).collect();
        let rows: Vec<h::HYPRE_BigInt> = (self.part.lo..self.part.hi).map(|r| r as h::HYPRE_BigInt).collect();
        let cols: Vec<h::HYPRE_BigInt> = csr.cols.iter().map(|&c| c as h::HYPRE_BigInt).collect();
        // SAFETY (this block): `self.ij` is a live, assembled IJ matrix; re-initialising it keeps its
        // structure (hypre's documented way to modify coefficients); the arrays hold `n_rows` row
        // counts and sum(ncols) = cols.len() = vals.len() entries, all at stored positions.
        unsafe {
            check("HYPRE_IJMatrixInitialize", h::HYPRE_IJMatrixInitialize(self.ij))?;
            check(
                "HYPRE_IJMatrixSetValues",
                h::HYPRE_IJMatrixSetValues(self.ij, n_rows as h::HYPRE_Int, ncols.as_mut_ptr(), rows.as_ptr(), cols.as_ptr(), csr.vals.as_ptr()),
            )?;
            check("HYPRE_IJMatrixAssemble", h::HYPRE_IJMatrixAssemble(self.ij))?;
            let mut obj: *mut c_void = null_mut();
            check("HYPRE_IJMatrixGetObject", h::HYPRE_IJMatrixGetObject(self.ij, &mut obj))?;
            self.parcsr = obj as h::HYPRE_ParCSRMatrix;
        }
        self.csr = csr;
        Ok(())
    }
}

/// A vector distributed like the rows of a [`DistMatrix`] (a hypre IJ vector in ParVector storage).
pub struct DistVector {
    part: RowPartition,
    ij: h::HYPRE_IJVector,
    par: h::HYPRE_ParVector,
    /// Global indices of the local entries, as hypre's get/set calls want them.
    idx: Vec<h::HYPRE_BigInt>,
}

impl std::fmt::Debug for DistVector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "DistVector(rows {:?} of {})", self.part.rows(), self.part.n)
    }
}

impl Drop for DistVector {
    fn drop(&mut self) {
        // SAFETY: `ij` was created by HYPRE_IJVectorCreate and is destroyed once, here.
        let code = unsafe { h::HYPRE_IJVectorDestroy(self.ij) };
        if code != 0 {
            tracing::warn!("HYPRE_IJVectorDestroy: {}", describe(code));
            // SAFETY: no arguments.
            unsafe { h::HYPRE_ClearAllErrors() };
        }
    }
}

impl DistVector {
    /// Collective: a vector of zeros on `part`.
    pub fn zeros(part: &RowPartition) -> Result<Self, LinalgError> {
        let (lower, upper) = part.bounds();
        let mut ij: h::HYPRE_IJVector = null_mut();
        // SAFETY: valid communicator and bounds.
        check("HYPRE_IJVectorCreate", unsafe { h::HYPRE_IJVectorCreate(part.ctx.raw(), lower, upper, &mut ij) })?;
        let idx = (part.lo..part.hi).map(|r| r as h::HYPRE_BigInt).collect();
        let mut v = DistVector { part: part.clone(), ij, par: null_mut(), idx };
        // SAFETY: `v.ij` is a live IJ vector; hypre's initialisation zero-fills (calloc).
        unsafe {
            check("HYPRE_IJVectorSetObjectType", h::HYPRE_IJVectorSetObjectType(v.ij, h::HYPRE_PARCSR))?;
            check("HYPRE_IJVectorInitialize", h::HYPRE_IJVectorInitialize(v.ij))?;
            check("HYPRE_IJVectorAssemble", h::HYPRE_IJVectorAssemble(v.ij))?;
            let mut obj: *mut c_void = null_mut();
            check("HYPRE_IJVectorGetObject", h::HYPRE_IJVectorGetObject(v.ij, &mut obj))?;
            v.par = obj as h::HYPRE_ParVector;
        }
        Ok(v)
    }

    /// Collective: a vector holding `local` (this rank's entries, in row order). A wrong length
    /// or a non-finite value on any rank fails on every rank.
    pub fn from_local(part: &RowPartition, local: &[f64]) -> Result<Self, LinalgError> {
        let mut v = Self::zeros(part)?;
        let mine = v.set_local(local);
        let mut flags = [mine.is_err() as u64];
        part.ctx.max_u64(&mut flags);
        // This rank's own error if it has one, else a note that another rank failed.
        mine?;
        if flags[0] != 0 {
            return Err(LinalgError::Mismatch { what: "another rank passed invalid vector values".into() });
        }
        Ok(v)
    }

    pub fn partition(&self) -> &RowPartition {
        &self.part
    }

    /// Local: overwrites this rank's entries.
    pub fn set_local(&mut self, local: &[f64]) -> Result<(), LinalgError> {
        self.check_len(local.len())?;
        if let Some(k) = local.iter().position(|v| !v.is_finite()) {
            return Err(LinalgError::NonFinite { what: format!("vector entry {} = {}", self.part.lo + k as u64, local[k]) });
        }
        // SAFETY: `idx` and `local` hold local_len entries of this rank's range; hypre writes them
        // straight into the assembled ParVector.
        check("HYPRE_IJVectorSetValues", unsafe {
            h::HYPRE_IJVectorSetValues(self.ij, local.len() as h::HYPRE_Int, self.idx.as_ptr(), local.as_ptr())
        })
    }

    /// Local: every entry of this rank set to `value`.
    pub fn fill(&mut self, value: f64) -> Result<(), LinalgError> {
        if !value.is_finite() {
            return Err(LinalgError::NonFinite { what: format!("fill value {value}") });
        }
        // SAFETY: `par` is the live ParVector of `ij`.
        check("HYPRE_ParVectorSetConstantValues", unsafe { h::HYPRE_ParVectorSetConstantValues(self.par, value) })
    }

    /// Local: this rank's entries into `out` (length [`RowPartition::local_len`]).
    pub fn copy_to_local(&self, out: &mut [f64]) -> Result<(), LinalgError> {
        self.check_len(out.len())?;
        // SAFETY: `idx` and `out` hold local_len entries of this rank's range.
        check("HYPRE_IJVectorGetValues", unsafe {
            h::HYPRE_IJVectorGetValues(self.ij, out.len() as h::HYPRE_Int, self.idx.as_ptr(), out.as_mut_ptr())
        })
    }

    /// Local: this rank's entries.
    pub fn to_local(&self) -> Result<Vec<f64>, LinalgError> {
        let mut out = vec![0.0; self.part.local_len()];
        self.copy_to_local(&mut out)?;
        Ok(out)
    }

    fn check_len(&self, len: usize) -> Result<(), LinalgError> {
        if len != self.part.local_len() {
            return Err(LinalgError::Mismatch { what: format!("{len} local values for the {} rows {:?}", self.part.local_len(), self.part.rows()) });
        }
        Ok(())
    }

    pub(crate) fn par(&self) -> h::HYPRE_ParVector {
        self.par
    }

    /// Collective: global inner product.
    pub(crate) fn dot(&self, other: &DistVector) -> Result<f64, LinalgError> {
        let mut d = f64::NAN;
        // SAFETY: both ParVectors are live and share the partition (callers check).
        check("HYPRE_ParVectorInnerProd", unsafe { h::HYPRE_ParVectorInnerProd(self.par, other.par, &mut d) })?;
        Ok(d)
    }

    /// Local: `self = other`.
    pub(crate) fn assign(&mut self, other: &DistVector) -> Result<(), LinalgError> {
        // SAFETY: both ParVectors are live and share the partition (callers check).
        check("HYPRE_ParVectorCopy", unsafe { h::HYPRE_ParVectorCopy(other.par, self.par) })
    }
}

/// Collective: `r = b - A x`.
pub(crate) fn residual(a: &DistMatrix, b: &DistVector, x: &DistVector, r: &mut DistVector) -> Result<(), LinalgError> {
    r.assign(b)?;
    // SAFETY: live objects on one partition (checked by the solver).
    check("HYPRE_ParCSRMatrixMatvec", unsafe { h::HYPRE_ParCSRMatrixMatvec(-1.0, a.parcsr, x.par, 1.0, r.par) })
}
