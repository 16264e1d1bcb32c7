//! Output and input files: the run's HDF5 file with its XDMF sidecar, text packings, and
//! `summary.json`. Every file that replaces an earlier one is written atomically (temporary file,
//! then rename), so a crash never leaves a half-written file under the final name.

pub mod checkpoint;
pub mod h5;
pub mod meta;
pub mod packing_txt;
pub mod summary;
pub mod xdmf;

use std::path::{Path, PathBuf};

/// Errors of the I/O stage.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("HDF5 file {path}: {source}")]
    Hdf5 { path: PathBuf, source: hdf5::Error },
}

impl IoError {
    pub fn file(path: &Path, e: impl std::fmt::Display) -> Self {
        IoError::File { path: path.to_path_buf(), message: e.to_string() }
    }
}

/// How [`open_hdf5`] opens a file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OpenMode {
    /// Create, truncating an existing file.
    Create,
    /// Open an existing file for reading and writing.
    ReadWrite,
}

/// Longest path \[bytes\] that [`open_hdf5`] hands to MPI-IO. Open MPI 4.1 (ompio) copies the path,
/// with `.locktest.RANK` appended, into a 256-byte stack buffer without a bound when it opens a
/// file (`mca_sharedfp_lockedfile_component_file_query`): a path of about 245 bytes or more aborts
/// the process ("buffer overflow detected", signal 6), and from about 240 bytes another component
/// fails the open with "MPI_ERR_OTHER: known error not in list" (both seen with `run.name` and
/// with `--out`, found by `tests/fuzz_cases.rs`). 230 bytes leave room for rank numbers up to 99999.
pub const MAX_MPIIO_PATH_BYTES: usize = 230;

/// Opens an HDF5 file on every rank of `comm`: through the MPI-IO driver on an MPI communicator
/// (collective), with the default driver on [`crate::par::Comm::local`]. A path longer than
/// [`MAX_MPIIO_PATH_BYTES`] is refused on an MPI communicator (the same decision on every rank).
pub fn open_hdf5(path: &Path, mode: OpenMode, comm: &crate::par::Comm) -> Result<hdf5::File, IoError> {
    use mpi::traits::AsRaw;
    let h = |e| IoError::Hdf5 { path: path.to_path_buf(), source: e };
    let mut b = hdf5::File::with_options();
    if let Some(world) = comm.raw() {
        let n = path.as_os_str().len();
        if n > MAX_MPIIO_PATH_BYTES {
            return Err(IoError::file(
                path,
                format!(
                    "the path is {n} bytes long; MPI-IO takes at most {MAX_MPIIO_PATH_BYTES} (Open MPI aborts on longer ones): \
                     choose a shorter output folder (--out, output.dir) or run.name"
                ),
            ));
        }
        let raw = world.as_raw();
        b.with_fapl(|p| p.mpio(raw, None));
    }
    match mode {
        OpenMode::Create => b.create(path),
        OpenMode::ReadWrite => b.open_rw(path),
    }
    .map_err(h)
}

/// Writes `bytes` to `path` atomically: into `path.tmp` in the same directory, synced, then renamed.
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), IoError> {
    use std::io::Write;
    let tmp = path.with_extension(format!("{}.tmp", path.extension().and_then(|e| e.to_str()).unwrap_or("")));
    let mut f = std::fs::File::create(&tmp).map_err(|e| IoError::file(&tmp, e))?;
    f.write_all(bytes).map_err(|e| IoError::file(&tmp, e))?;
    f.sync_all().map_err(|e| IoError::file(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| IoError::file(path, e))
}
