//! The DEM over MPI slabs, run through `mpirun` as a user would.
//!
//! Expected: the decomposition changes nothing but speed. Every pair force is computed with the
//! smaller global id first and every grain adds its contributions in partner-id order, and every
//! global sum is an exact sum, so 1 rank and N ranks produce *bit-identical* trajectories. This is
//! stronger than the 1e-12-of-the-box bound the issue asks for; the tests assert bitwise equality
//! and report the largest difference. The same holds across a checkpoint and restart, on the
//! same or another rank count.

mod common;
use common::*;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// A stirred bed: 1200 beads with random initial velocities (rms 0.05 m/s) in a closed frictionless
/// box under reduced gravity, lightly damped; grains cross the slab boundaries hundreds of times.
const STIRRED: &str = r#"
[run]
name = "stirred"
seed = 4
max_steps = 2000
[grains]
count = 1200
diameter_spread = 0.2
friction_deg = 20.0
initial_speed = 0.05
[box]
size = [0.005, 0.005, 0.01]
wall_friction_deg = 0.0
[dem]
gravity = [0.0, 0.0, -2.0]
damping = { model = "viscous", restitution = 0.98 }
[output]
snapshot_every = 500
timeseries_every = 100
progress_interval_s = 1000.0
"#;

fn case(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

fn run_mpi(n: usize, args: &[&str]) -> (bool, String) {
    let (ok, _out, err) = mpirun(n, args).expect("mpirun is not installed: run jobs/install-deps.sh");
    (ok, err)
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn read_f64(file: &Path, ds: &str) -> Vec<f64> {
    hdf5::File::open(file).unwrap().dataset(ds).unwrap().read_raw().unwrap()
}

/// Largest |a - b| over two packing files, and whether they are equal byte for byte.
fn compare_packings(a: &Path, b: &Path) -> (f64, bool) {
    let pa = swell_hpc::io::packing_txt::read(a).unwrap();
    let pb = swell_hpc::io::packing_txt::read(b).unwrap();
    assert_eq!(pa.pos.len(), pb.pos.len());
    let d = pa.pos.iter().zip(&pb.pos).map(|(x, y)| (x - y).abs().max()).fold(0.0, f64::max);
    (d, std::fs::read(a).unwrap() == std::fs::read(b).unwrap())
}

#[test]
fn one_and_two_ranks_give_the_same_trajectory_and_files() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "stirred.toml", STIRRED);
    let (o1, o2) = (dir.path().join("n1"), dir.path().join("n2"));
    let (ok, err) = run_mpi(1, &[c.to_str().unwrap(), "--out", o1.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (ok, err) = run_mpi(2, &[c.to_str().unwrap(), "--out", o2.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (d, same) = compare_packings(&o1.join("packing.txt"), &o2.join("packing.txt"));
    eprintln!("1 vs 2 ranks after 2000 steps: max position difference {d:e} m (box 1e-2 m), bitwise equal: {same}");
    // The issue's bound is 1e-12 of the box size; the canonical pair order makes it exact.
    assert!(d <= 1e-12 * 0.01);
    assert!(same, "bitwise-identical final packings");
    // Same contact count at every output step.
    let (h1, h2) = (o1.join("stirred.h5"), o2.join("stirred.h5"));
    let c1: Vec<u64> = hdf5::File::open(&h1).unwrap().dataset("timeseries/contacts").unwrap().read_raw().unwrap();
    let c2: Vec<u64> = hdf5::File::open(&h2).unwrap().dataset("timeseries/contacts").unwrap().read_raw().unwrap();
    assert_eq!(c1, c2);
    assert!(c1[1..].iter().all(|&n| n > 100), "a dense bed after the start: {c1:?}");
    // HDF5 files hold the same content (rows already in id order, so no sorting is needed).
    for ds in ["timeseries/kinetic_energy", "timeseries/porosity", "timeseries/wall_stress", "snapshots/s000004/position", "snapshots/s000004/velocity"] {
        assert_eq!(read_f64(&h1, ds), read_f64(&h2, ds), "{ds}");
    }
    let ids: Vec<u64> = hdf5::File::open(&h2).unwrap().dataset("snapshots/s000004/id").unwrap().read_raw().unwrap();
    assert_eq!(ids, (0..1200).collect::<Vec<u64>>());
    let s2 = summary(&o2);
    assert_eq!(s2["ranks"], 2);
    // Slabs re-balanced to within 10 % of the mean.
    let per: Vec<f64> = s2["grains_per_rank"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let mean = per.iter().sum::<f64>() / per.len() as f64;
    assert!(per.iter().all(|&n| (n / mean - 1.0).abs() < 0.10), "grains per rank {per:?}");
}

#[test]
fn three_ranks_agree_too() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "stirred.toml", &STIRRED.replace("max_steps = 2000", "max_steps = 800"));
    let (o1, o3) = (dir.path().join("n1"), dir.path().join("n3"));
    assert!(run_mpi(1, &[c.to_str().unwrap(), "--out", o1.to_str().unwrap()]).0);
    let (ok, err) = run_mpi(3, &[c.to_str().unwrap(), "--out", o3.to_str().unwrap()]);
    assert!(ok, "{err}");
    assert!(compare_packings(&o1.join("packing.txt"), &o3.join("packing.txt")).1);
}

#[test]
fn restart_equals_straight_run_on_the_same_and_another_rank_count() {
    let dir = tempfile::tempdir().unwrap();
    let full = case(dir.path(), "full.toml", &format!("{STIRRED}\n[checkpoint]\nevery_steps = 1000\nwall_interval_s = 0.0\n"));
    let half = case(dir.path(), "half.toml", &std::fs::read_to_string(&full).unwrap().replace("max_steps = 2000", "max_steps = 1000"));
    let straight = dir.path().join("straight");
    assert!(run_mpi(2, &[full.to_str().unwrap(), "--out", straight.to_str().unwrap()]).0);
    // N/2 steps on 2 ranks, checkpoint, restart on 2 ranks for the rest.
    let part = dir.path().join("part");
    assert!(run_mpi(2, &[half.to_str().unwrap(), "--out", part.to_str().unwrap()]).0);
    let ckpt = part.join("checkpoint.h5");
    let keep = dir.path().join("ckpt-1000.h5");
    std::fs::copy(&ckpt, &keep).unwrap();
    let (ok, err) = run_mpi(2, &[full.to_str().unwrap(), "--out", part.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (d, same) = compare_packings(&straight.join("packing.txt"), &part.join("packing.txt"));
    eprintln!("restart on the same rank count: max difference {d:e} m, bitwise {same}");
    assert!(same, "restart on the same rank count is bitwise equal to the straight run");
    // The continued run file equals the straight run's file.
    for ds in ["timeseries/time", "timeseries/kinetic_energy", "timeseries/wall_stress", "snapshots/s000004/position"] {
        assert_eq!(read_f64(&straight.join("stirred.h5"), ds), read_f64(&part.join("stirred.h5"), ds), "{ds}");
    }
    // The 2-rank checkpoint continued on 1 rank.
    let other = dir.path().join("other");
    let (ok, err) = run_mpi(1, &[full.to_str().unwrap(), "--out", other.to_str().unwrap(), "--restart", keep.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (d, same) = compare_packings(&straight.join("packing.txt"), &other.join("packing.txt"));
    eprintln!("restart on another rank count: max difference {d:e} m, bitwise {same}");
    assert!(d <= 1e-12 * 0.01 && same);
}

#[test]
fn a_run_killed_between_checkpoints_restarts_from_the_last_good_one() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!(
        "{}\n[checkpoint]\nevery_steps = 1500\nwall_interval_s = 0.0\n",
        STIRRED.replace("max_steps = 2000", "max_steps = 24000").replace("snapshot_every = 500", "snapshot_every = 3000")
    );
    let c = case(dir.path(), "long.toml", &text);
    let straight = dir.path().join("straight");
    assert!(run_mpi(2, &[c.to_str().unwrap(), "--out", straight.to_str().unwrap()]).0);
    // Start the same run, let it write a few checkpoints, then SIGKILL the whole job.
    let killed = dir.path().join("killed");
    let mut child = spawn_mpirun(2, &[c.to_str().unwrap(), "--out", killed.to_str().unwrap()]);
    let ckpt = killed.join("checkpoint.h5");
    wait_for(&ckpt, Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(700));
    let pgid = child.id() as i32;
    std::process::Command::new("kill").args(["-KILL", "--", &format!("-{pgid}")]).status().unwrap();
    let _ = child.wait();
    assert!(ckpt.exists(), "a checkpoint was written before the kill");
    assert!(!killed.join("summary.json").exists(), "the run was killed before its end");
    // The newest checkpoint under its final name is complete: the restart reads it.
    let (ok, err) = run_mpi(2, &[c.to_str().unwrap(), "--out", killed.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
    assert!(ok, "{err}");
    let s = summary(&killed);
    eprintln!("killed run restarted from step {}", err.lines().find(|l| l.contains("restarting")).unwrap_or(""));
    assert!(s["restarted_from"].is_string());
    assert!(compare_packings(&straight.join("packing.txt"), &killed.join("packing.txt")).1, "restart after SIGKILL is bitwise equal");
}

#[test]
fn sigterm_writes_a_checkpoint_that_continues_the_run_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let text = format!("{}\n[checkpoint]\nwall_interval_s = 0.0\n", STIRRED.replace("max_steps = 2000", "max_steps = 30000"));
    let c = case(dir.path(), "long.toml", &text);
    let straight = dir.path().join("straight");
    assert!(run_mpi(2, &[c.to_str().unwrap(), "--out", straight.to_str().unwrap()]).0);
    let stopped = dir.path().join("stopped");
    let child = spawn_mpirun(2, &[c.to_str().unwrap(), "--out", stopped.to_str().unwrap()]);
    // Once the run file exists the ranks are stepping; mpirun forwards SIGTERM to them.
    wait_for(&stopped.join("stirred.h5"), Duration::from_secs(60));
    std::thread::sleep(Duration::from_millis(500));
    std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "an interrupted run does not exit 0");
    assert!(err.contains("interrupted by a signal"), "{err}");
    let s = summary(&stopped);
    assert_eq!(s["end"], "interrupted");
    let step = s["steps"].as_u64().unwrap();
    assert!(step > 0 && step < 30000, "stopped midway: {step}");
    let ckpt = stopped.join("checkpoint.h5");
    let (ok, err) = run_mpi(2, &[c.to_str().unwrap(), "--out", stopped.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
    assert!(ok, "{err}");
    eprintln!("SIGTERM at step {step}: checkpoint written, restart continued to the end");
    assert!(compare_packings(&straight.join("packing.txt"), &stopped.join("packing.txt")).1, "bitwise equal after SIGTERM and restart");
}

#[test]
fn stirred_bed_migrates_with_conserved_grain_count_and_momentum_balance() {
    let dir = tempfile::tempdir().unwrap();
    let text = STIRRED.replace("max_steps = 2000", "max_steps = 5000").replace("seed = 4", "seed = 4\nconservation_check = true");
    let c = case(dir.path(), "stir.toml", &text);
    let out = dir.path().join("o");
    let (ok, err) = run_mpi(2, &[c.to_str().unwrap(), "--out", out.to_str().unwrap()]);
    assert!(ok, "{err}");
    let s = summary(&out);
    let migrations = s["migrations_during_run"].as_u64().unwrap();
    let drift = s["max_momentum_drift"].as_f64().unwrap();
    eprintln!("stirred bed: {migrations} migrations in 5000 steps, {} re-balances, momentum balance error {drift:e}", s["rebalances"]);
    assert_eq!(s["conservation_checked_steps"], 5000, "count and momentum checked every step");
    assert_eq!(s["momentum_balance_checked"], true);
    // Each grain crossed about once on average, many several times.
    assert!(migrations > 500, "{migrations} migrations");
    // Momentum balance P(t) - P(0) = wall and gravity impulse, to round-off (the run stops at 1e-10).
    assert!(drift < 1e-12, "{drift}");
}

#[test]
fn a_failing_rank_stops_the_whole_job_with_its_message() {
    let dir = tempfile::tempdir().unwrap();
    let c = case(dir.path(), "long.toml", &STIRRED.replace("max_steps = 2000", "max_steps = 10000000"));
    let t = Instant::now();
    let out = std::process::Command::new("timeout")
        .args(["120", "mpirun", "--oversubscribe", "-n", "2"])
        .env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .env("SWELL_HPC_FAULT", "1:300")
        .arg(bin())
        .args([c.to_str().unwrap(), "--out", dir.path().join("o").to_str().unwrap()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    eprintln!("failing rank: job ended after {:.1} s", t.elapsed().as_secs_f64());
    assert!(!out.status.success());
    // `timeout` exits 124 on a hang: the job must have ended by itself.
    assert_ne!(out.status.code(), Some(124), "the job hung: {err}");
    assert!(err.contains("rank 1 of 2") && err.contains("injected fault"), "{err}");
}
