//! The linear solvers of `swell_hpc::linalg` on pressure problems with known answers.
//!
//! Expected physics: in a network of throats with conductances `g` [m^3/(Pa s)] and no sources, the
//! pressure is harmonic: in a chain between two fixed pressures it falls linearly in the cumulative
//! resistance `R(i) = sum_{m<i} 1/g_m`, `p_i = p_in - (p_in - p_out) R(i) / R_total`; in a uniform
//! lattice between two fixed opposite faces (the side faces closed) it is linear in the distance
//! between the faces and independent of the other two coordinates. A cluster of pores without any
//! fixed-pressure pore has no steady state under a net injection (the matrix is singular and the
//! right-hand side outside its range): the solver must say so, not return NaN or a number.
//!
//! Conductances are SI-sized (~1e-12 m^3/(Pa s)) and pressures ~1e5 Pa, so the tests also check that
//! nothing depends on the absolute scale. Fixed-pressure pores are kept as rows `a_ii p_i = a_ii p_D`
//! with `a_ii` the sum of their conductances, so that their rows are scaled like the others and do
//! not dominate `||b||` (with `a_ii = 1` the relative residual would be blind to the free rows).
//!
//! MPI can be initialised once per process and cargo runs tests on several threads, so every test
//! takes one global lock, the first initialises MPI (`MPI_THREAD_SERIALIZED`, legal with the lock)
//! and the universe is kept for the life of the process. The two-rank test starts this executable
//! under `mpirun` and runs the ignored test `two_ranks_child` there.

use mpi::topology::SimpleCommunicator;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::ops::Range;
use std::sync::{Mutex, MutexGuard, Once};
use swell_hpc::linalg::{direct, DistMatrix, DistVector, HypreContext, LinalgError, Method, SolveReport, Solver, SolverSettings};
use swell_hpc::par::Comm;

static MPI_LOCK: Mutex<()> = Mutex::new(());

/// Serialises the tests and initialises MPI once for the process.
fn mpi_lock() -> MutexGuard<'static, ()> {
    let guard = MPI_LOCK.lock().unwrap_or_else(|e| e.into_inner());
    static INIT: Once = Once::new();
    INIT.call_once(|| {
        let (universe, _) = mpi::initialize_with_threading(mpi::Threading::Serialized).expect("MPI initialises once");
        // Kept for the life of the process: dropping it would finalise MPI for the other tests.
        std::mem::forget(universe);
    });
    guard
}

/// A linear system `A p = b` with all rows, as (row, column, value) triplets.
struct System {
    n: usize,
    triplets: Vec<(usize, usize, f64)>,
    rhs: Vec<f64>,
}

/// The pressure system of a network: `edges` (i, j, conductance), `fixed` (pore, pressure [Pa]),
/// `sources` (pore, injected flow rate [m^3/s]). Fixed pores are eliminated symmetrically from
/// their neighbours' rows and kept as scaled identity rows.
fn network_system(n: usize, edges: &[(usize, usize, f64)], fixed: &[(usize, f64)], sources: &[(usize, f64)]) -> System {
    let mut p_fixed = vec![None; n];
    for &(i, p) in fixed {
        p_fixed[i] = Some(p);
    }
    let mut diag = vec![0.0; n];
    let mut rhs = vec![0.0; n];
    let mut triplets = Vec::new();
    for &(i, j, g) in edges {
        diag[i] += g;
        diag[j] += g;
        match (p_fixed[i], p_fixed[j]) {
            (None, None) => {
                triplets.push((i, j, -g));
                triplets.push((j, i, -g));
            }
            (None, Some(pj)) => rhs[i] += g * pj,
            (Some(pi), None) => rhs[j] += g * pi,
            (Some(_), Some(_)) => {}
        }
    }
    for i in 0..n {
        if diag[i] != 0.0 {
            triplets.push((i, i, diag[i]));
        }
        if let Some(p) = p_fixed[i] {
            rhs[i] = diag[i] * p;
        }
    }
    for &(i, q) in sources {
        rhs[i] += q;
    }
    System { n, triplets, rhs }
}

/// Assembles this rank's rows `rows` of `sys` and solves; returns this rank's part of the solution.
fn solve_rows(comm: &Comm, rows: Range<u64>, sys: &System, settings: &SolverSettings) -> Result<(Vec<f64>, SolveReport), LinalgError> {
    let ctx = HypreContext::new(comm)?;
    let part = ctx.partition(rows.clone())?;
    let mut a = DistMatrix::builder(&part);
    for &(i, j, v) in sys.triplets.iter().filter(|t| rows.contains(&(t.0 as u64))) {
        a.add(i as u64, j as u64, v)?;
    }
    let a = a.assemble()?;
    let b = DistVector::from_local(&part, &sys.rhs[rows.start as usize..rows.end as usize])?;
    let mut x = DistVector::zeros(&part)?;
    let mut solver = Solver::new(&ctx, settings.clone())?;
    let report = solver.solve(&a, &b, &mut x)?;
    Ok((x.to_local()?, report))
}

fn solve_all(sys: &System, settings: &SolverSettings) -> Result<(Vec<f64>, SolveReport), LinalgError> {
    solve_rows(&Comm::local(), 0..sys.n as u64, sys, settings)
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

const P_IN: f64 = 2.0e5;
const P_OUT: f64 = 1.0e5;

/// A `nx x ny x nz` lattice (index `x + nx (y + ny z)`) with conductance `g` on every bond and the
/// faces z = 0 and z = nz - 1 held at `P_IN` and `P_OUT`.
fn lattice(nx: usize, ny: usize, nz: usize, g: impl Fn(usize, usize) -> f64) -> System {
    let id = |x: usize, y: usize, z: usize| x + nx * (y + ny * z);
    let mut edges = Vec::new();
    for z in 0..nz {
        for y in 0..ny {
            for x in 0..nx {
                let i = id(x, y, z);
                for (dx, dy, dz) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                    let (a, b, c) = (x + dx, y + dy, z + dz);
                    if a < nx && b < ny && c < nz {
                        let j = id(a, b, c);
                        edges.push((i, j, g(i, j)));
                    }
                }
            }
        }
    }
    let mut fixed = Vec::new();
    for y in 0..ny {
        for x in 0..nx {
            fixed.push((id(x, y, 0), P_IN));
            fixed.push((id(x, y, nz - 1), P_OUT));
        }
    }
    network_system(nx * ny * nz, &edges, &fixed, &[])
}

/// Exact lattice pressure: linear in z.
fn lattice_exact(nx: usize, ny: usize, nz: usize) -> Vec<f64> {
    (0..nx * ny * nz).map(|i| P_IN - (P_IN - P_OUT) * (i / (nx * ny)) as f64 / (nz - 1) as f64).collect()
}

/// (a) A chain of 200 pores, conductances log-uniform over one decade, ends held at P_IN, P_OUT.
#[test]
fn chain_pressure_falls_linearly_in_cumulative_resistance() {
    let _mpi = mpi_lock();
    let n = 200;
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let k: Vec<f64> = (0..n - 1).map(|_| 1e-12 * 10f64.powf(rng.gen::<f64>())).collect();
    let edges: Vec<_> = (0..n - 1).map(|i| (i, i + 1, k[i])).collect();
    let sys = network_system(n, &edges, &[(0, P_IN), (n - 1, P_OUT)], &[]);
    let r_total: f64 = k.iter().map(|g| 1.0 / g).sum();
    let mut r = 0.0;
    let exact: Vec<f64> = (0..n)
        .map(|i| {
            let p = P_IN - (P_IN - P_OUT) * r / r_total;
            if i < n - 1 {
                r += 1.0 / k[i];
            }
            p
        })
        .collect();
    let settings = SolverSettings::default();
    let (p, rep) = solve_all(&sys, &settings).expect("chain solves");
    let err = max_abs_diff(&p, &exact) / (P_IN - P_OUT);
    println!("chain: {} iterations, residual {:.2e}, max error {:.2e} of the pressure drop, setup {:.1e} s, solve {:.1e} s",
        rep.iterations, rep.relative_residual, err, rep.setup_time_s, rep.solve_time_s);
    // The worst-case bound ||e|| / ||p|| <= cond(A) ||r|| / ||b|| is loose here (cond ~ n^2 times
    // the conductance ratio ~ 4e5); the error actually left by a residual of 1e-10 is measured at
    // 9e-11 of the drop (8 iterations, residual 1.8e-11, deterministic: seeded conductances, one
    // rank). 1e-9 of the drop keeps a factor 10 above that and fails for any wrong sign, stencil
    // or boundary elimination (errors of order 1e-2 to 1).
    assert!(err <= 1e-9, "max error {err:e}");
    // The report's residual is the true one and met the tolerance; it is not exactly zero for a
    // real solve (b != 0).
    assert!(rep.relative_residual <= settings.tolerance && rep.relative_residual > 0.0, "{rep:?}");
    // A chain needs one to a few AMG-PCG iterations; more than 20 means the preconditioner is off.
    assert!((1..=20).contains(&rep.iterations), "{rep:?}");
}

/// (b) A 20^3 lattice, uniform conductance, faces z = 0 and z = 19 fixed.
#[test]
fn lattice_between_two_fixed_faces_is_linear_in_z() {
    let _mpi = mpi_lock();
    let (nx, ny, nz) = (20, 20, 20);
    let sys = lattice(nx, ny, nz, |_, _| 3e-12);
    let exact = lattice_exact(nx, ny, nz);
    let settings = SolverSettings::default();
    let (p, rep) = solve_all(&sys, &settings).expect("lattice solves");
    let err = max_abs_diff(&p, &exact) / (P_IN - P_OUT);
    println!("lattice 20^3: {} iterations, residual {:.2e}, max error {:.2e} of the drop, setup {:.2e} s, solve {:.2e} s",
        rep.iterations, rep.relative_residual, err, rep.setup_time_s, rep.solve_time_s);
    // cond(A) ~ 12 / (pi / 19)^2 ~ 4e2, so a residual of 1e-10 bounds the relative 2-norm error by
    // ~4e-8; measured: 8e-11 of the drop (9 iterations, residual 8e-12, deterministic). 1e-9 of
    // the drop keeps a factor 10 above that; a wrong face condition or a lost bond gives errors of
    // order 1e-2 or more.
    assert!(err <= 1e-9, "max error {err:e}");
    assert!(rep.relative_residual <= settings.tolerance && rep.relative_residual > 0.0, "{rep:?}");
    // AMG-PCG on a 3-D Laplacian: typically 8-15 iterations to 1e-10, grid-independent; 40 would
    // mean a broken hierarchy.
    assert!((2..=40).contains(&rep.iterations), "{rep:?}");
}

/// A connected random network: a chain backbone plus random extra throats, conductances
/// log-uniform over four decades, a few pores at random fixed pressures.
fn random_network(n: usize, seed: u64) -> System {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut g = || 1e-14 * 10f64.powf(4.0 * rng.gen::<f64>());
    let mut edges: Vec<_> = (0..n - 1).map(|i| (i, i + 1, g())).collect();
    let mut rng2 = ChaCha8Rng::seed_from_u64(seed + 1000);
    for _ in 0..2 * n {
        let (i, j) = (rng2.gen_range(0..n), rng2.gen_range(0..n));
        if i != j {
            edges.push((i, j, 1e-14 * 10f64.powf(4.0 * rng2.gen::<f64>())));
        }
    }
    let fixed: Vec<_> = (0..10).map(|_| (rng2.gen_range(0..n), 1e5 * (1.0 + rng2.gen::<f64>()))).collect();
    network_system(n, &edges, &fixed, &[])
}

/// (c) hypre (every Krylov method, and the direct option through the same API) against faer.
#[test]
fn hypre_agrees_with_direct_on_random_spd_network() {
    let _mpi = mpi_lock();
    let sys = random_network(3000, 7);
    let reference = direct::solve_spd(sys.n, &sys.triplets, &sys.rhs).expect("SPD network factorises");
    let scale = reference.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for method in [Method::Pcg, Method::Gmres { restart: 30 }, Method::FlexGmres { restart: 30 }, Method::Direct] {
        let settings = SolverSettings { method, ..SolverSettings::default() };
        let (p, rep) = solve_all(&sys, &settings).unwrap_or_else(|e| panic!("{method:?}: {e}"));
        let err = max_abs_diff(&p, &reference) / scale;
        println!("random network n=3000, {:>9}: {:3} iterations, residual {:.2e}, max difference to faer {:.2e}",
            method.name(), rep.iterations, rep.relative_residual, err);
        // Both solve the same SPD system; faer's Cholesky to a residual of ~1e-15, hypre to 1e-10.
        // With conductances over four decades cond(A) is ~1e6-1e7, so the residual bounds the
        // difference only by ~1e-4; the error a Krylov method leaves lies mostly in the
        // well-conditioned part of the spectrum: measured 2e-10 (pcg) to 4.5e-10 (gmres), 0 for
        // the direct option (the same factorisation). 1e-8 keeps a factor 20 above that; an entry
        // placed or signed wrongly anywhere gives differences of order 1e-3 or more.
        assert!(err <= 1e-8, "{method:?}: max relative difference {err:e}");
        assert!(rep.relative_residual <= settings.tolerance && rep.relative_residual > 0.0, "{method:?}: {rep:?}");
    }
}

/// (d) Pores 0..50 form a chain between two fixed pressures; pores 50..60 form a separate cluster
/// with no fixed pore and a net injection: no solution exists.
#[test]
fn floating_cluster_without_boundary_is_an_error_not_nan() {
    let _mpi = mpi_lock();
    let mut edges: Vec<_> = (0..49).map(|i| (i, i + 1, 1e-12)).collect();
    edges.extend((50..59).map(|i| (i, i + 1, 1e-12)));
    let sys = network_system(60, &edges, &[(0, P_IN), (49, P_OUT)], &[(55, 1e-9)]);
    for method in [Method::Pcg, Method::Gmres { restart: 30 }, Method::Direct] {
        let settings = SolverSettings { method, ..SolverSettings::default() };
        match solve_all(&sys, &settings) {
            Ok((p, rep)) => panic!("{method:?}: a singular inconsistent system returned Ok: {rep:?}, finite = {}", p.iter().all(|v| v.is_finite())),
            Err(e) => {
                println!("floating cluster, {:>6}: {e}", method.name());
                match e {
                    // The residual cannot drop below the part of b outside the range of A: here
                    // the injection, ||q|| / ||b|| ~ 1e-9 / (2e5 * 2e-12 * sqrt 2) ~ 2e-3.
                    LinalgError::NoConvergence { residual, .. } => assert!(residual > 1e-6, "{method:?}: residual {residual:e}"),
                    LinalgError::NonFinite { .. } | LinalgError::NotSpd { .. } => {}
                    other => panic!("{method:?}: unexpected error {other:?}"),
                }
            }
        }
    }
    // An isolated pore (no throat at all) leaves a zero row: refused at assembly.
    let sys = network_system(3, &[(0, 1, 1e-12)], &[(0, P_IN)], &[]);
    match solve_all(&sys, &SolverSettings::default()) {
        Err(LinalgError::ZeroDiagonal { row }) => assert_eq!(row, 2),
        other => panic!("expected ZeroDiagonal, got {other:?}"),
    }
    // Non-finite input is refused where it enters.
    let ctx = HypreContext::new(&Comm::local()).unwrap();
    let part = ctx.partition(0..2).unwrap();
    let mut a = DistMatrix::builder(&part);
    assert!(matches!(a.add(0, 0, f64::NAN), Err(LinalgError::NonFinite { .. })));
    assert!(matches!(a.add(2, 0, 1.0), Err(LinalgError::EntryOutOfRange { .. })));
    assert!(matches!(DistVector::from_local(&part, &[1.0, f64::INFINITY]), Err(LinalgError::NonFinite { .. })));
}

/// (e) Time steps: the conductances change by up to 2 % between solves, the pattern not at all.
#[test]
fn amg_setup_is_reused_for_a_slightly_changed_matrix() {
    let _mpi = mpi_lock();
    let (nx, ny, nz) = (16, 16, 16);
    let ctx = HypreContext::new(&Comm::local()).unwrap();
    let part = ctx.partition(0..(nx * ny * nz) as u64).unwrap();
    let build = |sys: &System| {
        let mut a = DistMatrix::builder(&part);
        for &(i, j, v) in &sys.triplets {
            a.add(i as u64, j as u64, v).unwrap();
        }
        (a.assemble().unwrap(), DistVector::from_local(&part, &sys.rhs).unwrap())
    };
    let hash = |i: usize, j: usize| ((i * 7919 + j * 104729) % 1000) as f64 / 1000.0;
    let step = |t: f64| lattice(nx, ny, nz, move |i, j| 1e-12 * (1.0 + 0.5 * hash(i, j)) * (1.0 + 0.02 * t * hash(j, i)));
    let settings = SolverSettings::default();
    let mut solver = Solver::new(&ctx, settings.clone()).unwrap();
    let mut x = DistVector::zeros(&part).unwrap();
    let mut reports = Vec::new();
    for t in 0..4 {
        let sys = step(t as f64);
        let (a, b) = build(&sys);
        let rep = solver.solve(&a, &b, &mut x).unwrap();
        // Reference: a fresh solver (new setup) from a zero initial guess.
        let (fresh, _) = solve_all(&sys, &settings).unwrap();
        let err = max_abs_diff(&x.to_local().unwrap(), &fresh) / (P_IN - P_OUT);
        println!("reuse step {t}: reused {}, {} iterations, residual {:.2e}, setup {:.2e} s, solve {:.2e} s, differs from a fresh setup by {err:.1e}",
            rep.setup_reused, rep.iterations, rep.relative_residual, rep.setup_time_s, rep.solve_time_s);
        // Both met a relative residual of 1e-10 on a system with cond ~ 1e3 (the bound on their
        // difference is ~1e-7 of the drop); measured 3e-10 to 6e-10 for the reused setups, 0 for
        // step 0 (the same computation). 1e-8 keeps a factor 15; a solve on the previous step's
        // matrix would differ by ~1e-3.
        assert!(err <= 1e-8, "step {t}: {err:e}");
        assert!(rep.relative_residual <= settings.tolerance, "step {t}: {rep:?}");
        reports.push(rep);
    }
    assert!(!reports[0].setup_reused && reports[0].setup_time_s > 0.0);
    for r in &reports[1..] {
        // 2 % changes keep the hierarchy good: reused, with no setup time and not more than the
        // growth factor (1.5) times the first solve's iterations (plus one for rounding).
        assert!(r.setup_reused && r.setup_time_s == 0.0, "{r:?}");
        assert!(r.iterations as f64 <= 1.5 * reports[0].iterations as f64 + 1.0, "{r:?} vs {:?}", reports[0]);
    }

    // A drastic change (conductances over six decades) on the old hierarchy: either the reuse rule
    // or the fallback gives a new setup; the solve still converges.
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let wild: Vec<f64> = (0..nx * ny * nz * 3).map(|_| 1e-15 * 10f64.powf(6.0 * rng.gen::<f64>())).collect();
    let sys = lattice(nx, ny, nz, |i, j| wild[(i * 3 + j) % wild.len()]);
    let (a, b) = build(&sys);
    let rep = solver.solve(&a, &b, &mut x).unwrap();
    println!("reuse after a drastic change: reused {}, {} iterations, residual {:.2e}", rep.setup_reused, rep.iterations, rep.relative_residual);
    assert!(rep.relative_residual <= settings.tolerance, "{rep:?}");

    // max_solves = 1 means no reuse.
    let no_reuse = SolverSettings { reuse: swell_hpc::linalg::SetupReuse { max_solves: 1, iteration_growth: 1.5 }, ..SolverSettings::default() };
    let mut solver = Solver::new(&ctx, no_reuse).unwrap();
    let (a, b) = build(&step(0.0));
    for _ in 0..2 {
        let rep = solver.solve(&a, &b, &mut x).unwrap();
        assert!(!rep.setup_reused && rep.setup_time_s > 0.0, "{rep:?}");
    }
}

/// A zero right-hand side gives x = 0 exactly, without a solve; bad settings are refused.
#[test]
fn zero_rhs_and_invalid_settings() {
    let _mpi = mpi_lock();
    let ctx = HypreContext::new(&Comm::local()).unwrap();
    let part = ctx.partition(0..3).unwrap();
    let mut a = DistMatrix::builder(&part);
    for (i, j, v) in [(0, 0, 2.0), (0, 1, -1.0), (1, 0, -1.0), (1, 1, 2.0), (1, 2, -1.0), (2, 1, -1.0), (2, 2, 2.0)] {
        a.add(i, j, v).unwrap();
    }
    let a = a.assemble().unwrap();
    let b = DistVector::zeros(&part).unwrap();
    let mut x = DistVector::from_local(&part, &[1.0, 2.0, 3.0]).unwrap();
    let mut solver = Solver::new(&ctx, SolverSettings::default()).unwrap();
    let rep = solver.solve(&a, &b, &mut x).unwrap();
    assert_eq!(x.to_local().unwrap(), vec![0.0; 3]);
    assert_eq!((rep.iterations, rep.relative_residual), (0, 0.0));

    let bad = SolverSettings { tolerance: 2.0, ..SolverSettings::default() };
    assert!(matches!(Solver::new(&ctx, bad), Err(LinalgError::InvalidParameter { key, .. }) if key == "tolerance"));
    // A partition with a gap is refused (on one rank: it must start at 0).
    assert!(matches!(ctx.partition(1..3), Err(LinalgError::BadPartition { rank: 0, expected_lo: 0, .. })));
}

const CHILD: &str = "two_ranks_child";

/// (f) The 20^3 lattice with its rows split over two ranks gives the one-rank answer.
#[test]
fn two_ranks_match_one_rank() {
    use std::os::unix::process::CommandExt;
    use std::process::{Command, Stdio};
    if !Command::new("sh").args(["-c", "command -v mpirun"]).output().map(|o| o.status.success()).unwrap_or(false) {
        println!("mpirun not found: two-rank test skipped");
        return;
    }
    let exe = std::env::current_exe().expect("test executable");
    let mut cmd = Command::new("mpirun");
    // This process may be an MPI singleton (another test initialised MPI): keep its Open MPI and
    // PMIx variables away from the new job.
    for (k, _) in std::env::vars() {
        if ["OMPI_", "PMIX_", "OPAL_", "ORTE_"].iter().any(|p| k.starts_with(p)) {
            cmd.env_remove(k);
        }
    }
    cmd.env("OMPI_ALLOW_RUN_AS_ROOT", "1")
        .env("OMPI_ALLOW_RUN_AS_ROOT_CONFIRM", "1")
        .args(["--oversubscribe", "-n", "2"])
        .arg(&exe)
        .args(["--exact", CHILD, "--ignored", "--nocapture", "--test-threads=1"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .process_group(0);
    let child = cmd.spawn().expect("start mpirun");
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    let out = match rx.recv_timeout(std::time::Duration::from_secs(300)) {
        Ok(out) => out.expect("mpirun output"),
        Err(_) => {
            // Kill the whole job (mpirun and its ranks share the process group started above).
            let _ = Command::new("kill").args(["-KILL", "--", &format!("-{pid}")]).status();
            panic!("two-rank run did not finish in 300 s");
        }
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    println!("{stdout}");
    assert!(out.status.success(), "mpirun failed: {}\n{stdout}\n{stderr}", out.status);
    for rank in 0..2 {
        assert!(stdout.contains(&format!("rank {rank} of 2: ok")), "rank {rank} did not report\n{stdout}\n{stderr}");
    }
}

/// Runs only under `mpirun` (started by `two_ranks_match_one_rank`); elsewhere it does nothing.
#[test]
#[ignore]
fn two_ranks_child() {
    if std::env::var("OMPI_COMM_WORLD_SIZE").is_err() {
        println!("{CHILD}: not under mpirun, nothing to do");
        return;
    }
    // Before MPI is initialised, hypre refuses with a typed error.
    assert!(matches!(HypreContext::new(&Comm::local()), Err(LinalgError::MpiNotInitialized)));
    let universe = mpi::initialize().expect("MPI initialises");
    {
        let comm = Comm::new(SimpleCommunicator::world());
        let (rank, size) = (comm.rank(), comm.size());
        assert_eq!(size, 2);
        let (nx, ny, nz) = (20, 20, 20);
        let n = (nx * ny * nz) as u64;
        let sys = lattice(nx, ny, nz, |i, j| 1e-12 * (1.0 + ((i * 31 + j * 17) % 10) as f64 / 10.0));
        // Rows split at the plane z = 10 (rows are z-major).
        let rows = if rank == 0 { 0..n / 2 } else { n / 2..n };
        let settings = SolverSettings::default();
        let (mine, rep) = solve_rows(&comm, rows.clone(), &sys, &settings).expect("two-rank solve");
        // The one-rank answer, computed on this rank alone (MPI_COMM_SELF).
        let (one, rep1) = solve_all(&sys, &settings).expect("one-rank solve");
        let part_of_one = &one[rows.start as usize..rows.end as usize];
        let scale = part_of_one.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let err = max_abs_diff(&mine, part_of_one) / scale;
        println!(
            "rank {rank} of {size}: 2 ranks {} iterations (residual {:.2e}), 1 rank {} iterations (residual {:.2e}); max relative difference {err:.2e}",
            rep.iterations, rep.relative_residual, rep1.iterations, rep1.relative_residual
        );
        // Two ranks change the smoother (hybrid Gauss-Seidel is Jacobi across the rank boundary)
        // and the coarsening, hence the iterates, but both runs reach a residual of 1e-10 on a
        // system with cond ~ 1e3 (bound on the difference ~1e-7); measured 6e-10 (rank 0) and
        // 9e-10 (rank 1). 1e-8 keeps a factor 10; a lost or doubled coupling across the rank
        // boundary gives ~1e-2.
        assert!(err <= 1e-8, "rank {rank}: {err:e}");
        assert!(rep.relative_residual <= settings.tolerance);
        println!("rank {rank} of {size}: ok");
    }
    drop(universe);
}
