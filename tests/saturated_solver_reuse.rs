//! The saturated solver as an object that lives across steps (in-process, on one rank; a test file
//! of its own because MPI initialised in a test process would leak into the `mpirun` children of
//! the other tests).
//!
//! Expected: after a 1 % change of the conductances on the same assembly, the solver reuses its AMG
//! setup, updates its matrix in place and gives the answer of a fresh solver to the tolerance.

mod common;

use common::packing;

const PERMEAMETER: &str = r#"walls.z_min = { kind = "water", pressure = 10.0 }
walls.z_max = { kind = "water", pressure = 0.0 }"#;

/// MPI once for the in-process solves of this file (hypre needs it, also on one rank).
fn mpi_once() {
    static INIT: std::sync::Once = std::sync::Once::new();
    INIT.call_once(|| std::mem::forget(mpi::initialize().expect("MPI initialises once")));
}

/// The solver object keeps its hypre matrix and AMG setup between solves: after a 1 % change of
/// every conductance on the same assembly, the second solve reuses the setup, updates the matrix
/// values in place, and gives the answer of a fresh solver to the tolerance (both solves reach a
/// relative residual of 1e-12 on a unit-diagonal system whose pressures are O(1), so they agree to
/// about 1e-10 of the drop; a solve on the unchanged matrix would differ by ~1e-3).
#[test]
fn saturated_solver_reuses_its_amg_setup_across_solves() {
    use swell_hpc::flow::{solve_saturated, SaturatedSolver};
    use swell_hpc::par::{slab::Slabs, Comm};
    mpi_once();
    let p = packing(400, 21);
    let comm = Comm::local();
    let s = swell_hpc::case::PoresSection { halo_diameters: 3.0, ..Default::default() };
    let mut a = swell_hpc::pore::build(&p.grains, &p.walls, &Slabs::single(2), &s, &comm).unwrap();
    let f: swell_hpc::case::FlowSection = toml::from_str(&format!("floating = \"exclude\"\n{PERMEAMETER}\nsolver = {{ tolerance = 1e-12 }}")).unwrap();
    let mut solver = SaturatedSolver::new();
    let first = solver.solve(&a, &p.walls, 1.0, &f, &comm).unwrap();
    assert!(!first.report.solve.setup_reused && !first.report.matrix_in_place);
    for (k, t) in a.throats.iter_mut().enumerate() {
        t.conductance_factor *= 1.0 + 0.01 * ((k * 7919) % 100) as f64 / 100.0;
    }
    let second = solver.solve(&a, &p.walls, 1.0, &f, &comm).unwrap();
    let fresh = solve_saturated(&a, &p.walls, 1.0, &f, &comm).unwrap();
    let dev = second.pressure.iter().zip(&fresh.pressure).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / 10.0;
    let moved = first.pressure.iter().zip(&fresh.pressure).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max) / 10.0;
    println!(
        "reuse: {} iterations (setup reused {}, matrix in place {}) vs fresh {} iterations; |p - p_fresh| / dP = {dev:.1e}; the change moved p by {moved:.1e}",
        second.report.solve.iterations, second.report.solve.setup_reused, second.report.matrix_in_place, fresh.report.solve.iterations
    );
    assert!(second.report.solve.setup_reused && second.report.solve.setup_time_s == 0.0, "{:?}", second.report);
    assert!(second.report.matrix_in_place, "{:?}", second.report);
    assert!(dev < 1e-9, "reused {dev:e}");
    assert!(moved > 1e-5, "the change must matter: {moved:e}");
    assert!((second.permeability.unwrap().k_m2 / fresh.permeability.unwrap().k_m2 - 1.0).abs() < 1e-9);
}
