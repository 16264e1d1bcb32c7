//! Regression (found by `tests/fuzz_cases.rs`, issue 11): an output path of about 245 bytes or more
//! made Open MPI's MPI-IO abort the whole process inside `MPI_File_open` ("buffer overflow
//! detected", signal 6, exit 134), because ompio copies the path with `.locktest.RANK` appended
//! into a 256-byte stack buffer; from about 240 bytes the open failed with an error that did not
//! say why. Both a long `run.name` and a long `--out` folder did it. The run must instead stop
//! before its first step with exit code 1 and a message that names the path, its length and the
//! keys to shorten; a path just under the limit must still run.

mod common;
use common::run_bin;
use swell_hpc::io::MAX_MPIIO_PATH_BYTES;

const CASE: &str = "[run]\nname = \"NAME\"\nmax_steps = 2\n[grains]\ncount = 5\n[box]\nsize = [0.005, 0.005, 0.005]\n";

/// Runs a 5-grain, 2-step case with `run.name` = `name` and `--out` = `out`.
fn run(dir: &std::path::Path, name: &str, out: &std::path::Path) -> (bool, String) {
    let case = dir.join("case.toml");
    std::fs::write(&case, CASE.replace("NAME", name)).unwrap();
    let (ok, _, err) = run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    (ok, err)
}

#[test]
fn a_long_run_name_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("o");
    // NAME.h5 under `out`: 300 bytes of name, far past the 256-byte buffer. (The case checks may
    // refuse such a name before the run; either way the message names `run.name`.)
    let (ok, err) = run(dir.path(), &"x".repeat(300), &out);
    assert!(!ok, "a 300-byte run name ran");
    assert!(!err.contains("Signal: Aborted") && !err.contains("buffer overflow"), "aborted: {err}");
    assert!(err.contains("swell-hpc: error") && err.contains("run.name"), "{err}");
}

#[test]
fn a_long_output_folder_is_an_error_not_an_abort() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d".repeat(240));
    let (ok, err) = run(dir.path(), "a", &out);
    assert!(!ok, "a 240-byte output folder ran");
    assert!(!err.contains("Signal: Aborted") && !err.contains("buffer overflow"), "aborted: {err}");
    assert!(err.contains("swell-hpc: error") && err.contains("bytes long") && err.contains("--out"), "{err}");
}

#[test]
fn a_path_at_the_limit_still_runs() {
    let dir = tempfile::tempdir().unwrap();
    // OUT/a.h5 exactly MAX_MPIIO_PATH_BYTES long (no checkpoint is written in two steps).
    let room = MAX_MPIIO_PATH_BYTES - dir.path().as_os_str().len() - "/".len() - "/a.h5".len();
    let out = dir.path().join("d".repeat(room));
    let (ok, err) = run(dir.path(), "a", &out);
    assert!(ok, "a {MAX_MPIIO_PATH_BYTES}-byte path failed: {err}");
}
