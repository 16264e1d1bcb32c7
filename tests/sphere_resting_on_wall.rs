//! A SAP bead resting on a fixed floor under gravity.
//!
//! Expected physics: at rest the Hertz force of the bead-wall contact carries the weight,
//! m g = (4/3) E* sqrt(R) delta^(3/2) with R* = R for a sphere on a plane and
//! E* = E / (2 (1 - nu^2)) for a wall of the bead's own material, so the static overlap is
//! delta = (3 m g / (4 E* sqrt(R)))^(2/3).

mod common;
use common::*;
use nalgebra::Vector3;
use swell_hpc::case::DampingSpec;
use swell_hpc::dem::Grains;

#[test]
fn static_overlap_matches_hertz() {
    for damping in [DampingSpec::Viscous { restitution: 0.3 }, DampingSpec::Local { fraction: 0.7 }] {
        let mut g = Grains::default();
        g.push(0, Vector3::new(0.0, 0.0, R * 1.01), R, RHO, 0);
        let mut w = World::new(g, floor_only(), params(sap(0.1), damping, 0.2, Vector3::new(0.0, 0.0, -9.81)));
        for _ in 0..40_000 {
            w.step();
        }
        let m = w.g.mass[0];
        let theory = (3.0 * m * 9.81 / (4.0 * e_star_sap() * R.sqrt())).powf(2.0 / 3.0);
        let overlap = R - w.g.pos[0].z;
        eprintln!("{damping:?}: overlap {overlap:.6e} m, Hertz {theory:.6e} m, rel. err {:.2e}", overlap / theory - 1.0);
        // Issue tolerance 1 %. At rest the discrete equilibrium is the continuous one; what is left is
        // the decay of the bounce after 40 000 steps (about 30 contact periods), far below 1e-3.
        assert!((overlap / theory - 1.0).abs() < 0.01, "{damping:?}: overlap {overlap}, Hertz {theory}");
        assert!(w.g.vel[0].norm() < 1e-6, "at rest: {}", w.g.vel[0].norm());
    }
}
