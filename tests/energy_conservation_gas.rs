//! An undamped, frictionless gas of 500 SAP beads in a closed box of fixed walls.
//!
//! Expected physics: with elastic Hertz contacts, no friction and no damping the total energy
//! (kinetic plus the elastic energy (2/5) F delta stored in the contacts) is conserved; velocity
//! Verlet is symplectic, so its energy error stays bounded instead of drifting. The bound is
//! a relative drift below 1e-4 over 10^4 steps. Momentum is not conserved (the walls push back).

mod common;
use common::*;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use swell_hpc::case::{DampingSpec, WallSpec};
use swell_hpc::dem::packing::random_placement;
use swell_hpc::dem::walls::ServoSettings;
use swell_hpc::dem::Walls;

/// Relative drift of the total energy over 10^4 steps at `safety` x Rayleigh, and the worst excursion.
fn gas_drift(safety: f64) -> (f64, f64) {
    // 500 beads (diameters 460 um +- 20 %) in a 5 mm cube: solid fraction about 0.21, a dense gas.
    let size = [5.0e-3, 5.0e-3, 5.0e-3];
    let mut g = random_placement(500, 2.0 * R, 0.2, [0.0; 3], size, RHO, 11).unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    for v in g.vel.iter_mut() {
        *v = Vector3::new(rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5, rng.gen::<f64>() - 0.5) * 0.02;
    }
    let walls = Walls::new([WallSpec::Fixed; 6], [0.0; 3], size, ServoSettings::default());
    let mut w = World::new(g, walls, params(sap(0.0), DampingSpec::None, safety, Vector3::zeros()));
    let energy = |w: &World| w.g.kinetic_energy() + w.last.elastic_energy;
    w.step();
    let e0 = energy(&w);
    let (mut worst, mut collisions) = (0.0f64, 0u64);
    for _ in 0..10_000 {
        let r = w.step();
        collisions += r.contacts + r.wall_contacts;
        worst = worst.max((energy(&w) - e0).abs() / e0);
    }
    let drift = (energy(&w) - e0) / e0;
    eprintln!("500-bead gas, 10^4 steps at {safety} x Rayleigh: drift {drift:.3e}, worst excursion {worst:.3e}, contact-steps {collisions}");
    assert!(collisions > 50_000, "the gas must actually collide: {collisions} contact-steps");
    (drift, worst)
}

#[test]
fn total_energy_drift_is_below_1e4_over_10k_steps() {
    // At 0.1 x Rayleigh a collision at the gas's relative speeds (up to ~0.03 m/s) lasts about 30
    // steps. The bound is the issue's; seen: 6e-5.
    let (drift, worst) = gas_drift(0.1);
    assert!(drift.abs() < 1e-4, "relative energy drift {drift}");
    assert!(worst < 1e-3, "bounded excursion {worst}");
}

#[test]
fn energy_error_is_a_discretisation_error_that_vanishes_with_dt() {
    // The error comes from the Hertz force being non-smooth at first touch (its second derivative is
    // infinite at zero overlap), so it falls faster than dt^2 (seen: about dt^3 to dt^4). A bug in
    // the force or energy bookkeeping would leave an error that does not vanish with dt.
    let (coarse, _) = gas_drift(0.1);
    let (fine, _) = gas_drift(0.05);
    assert!(fine.abs() < coarse.abs() / 4.0, "drift at dt/2 {fine} vs at dt {coarse}: at least second order");
}
