//! Grains that grow by a factor 3.6 in radius, as the swelling SAP beads of the paper do.
//!
//! Expected: the neighbour list never misses a contact while radii grow (its rebuild criterion
//! counts growth as displacement, and the skin and cells scale with the current largest diameter),
//! so at every step the set of touching pairs equals the brute-force set; and with growth the
//! contact law stays finite and repulsive.

mod common;
use common::*;
use nalgebra::Vector3;
use swell_hpc::case::{DampingSpec, WallSpec};
use swell_hpc::dem::packing::random_placement;
use swell_hpc::dem::walls::ServoSettings;
use swell_hpc::dem::Walls;

fn brute_force_contacts(g: &swell_hpc::dem::Grains) -> u64 {
    let mut n = 0;
    for i in 0..g.len() {
        for j in i + 1..g.len() {
            if (g.pos[j] - g.pos[i]).norm() < g.radius[i] + g.radius[j] {
                n += 1;
            }
        }
    }
    n
}

#[test]
fn neighbour_list_stays_complete_while_radii_grow_3_6_times() {
    // 300 beads (460 um +- 30 %) at solid fraction 0.01 in a 12 mm cube: grown 3.6 x, the fraction
    // is 0.47, a jammed bed in which growth alone creates the contacts.
    let size = [12e-3; 3];
    let g = random_placement(300, 2.0 * R, 0.3, [0.0; 3], size, RHO, 3).unwrap();
    let walls = Walls::new([WallSpec::Fixed; 6], [0.0; 3], size, ServoSettings::default());
    let mut w = World::new(g, walls, params(sap(0.1), DampingSpec::Local { fraction: 0.3 }, 0.2, Vector3::zeros()));
    let r0 = w.g.radius.clone();
    let steps = 4000;
    let mut max_contacts = 0;
    for k in 1..=steps {
        // Exponential approach to 3.6 R0 (Eq. 12 of the paper with f_w = 1), reaching ~3.59 R0.
        let f = 1.0 + 2.6 * (1.0 - (-(k as f64) / 700.0).exp());
        for i in 0..w.g.len() {
            w.g.set_radius(i, r0[i] * f, RHO);
        }
        let rep = w.step();
        let brute = brute_force_contacts(&w.g);
        assert_eq!(rep.contacts, brute, "step {k}: list found {} contacts, brute force {brute}", rep.contacts);
        max_contacts = max_contacts.max(brute);
        assert!(w.g.first_non_finite().is_none());
    }
    let ratio = w.g.radius[0] / r0[0];
    eprintln!("grown to {ratio:.3} x R0; {} rebuilds; up to {max_contacts} contacts", w.c.rebuilds);
    assert!(ratio > 3.55, "grew to {ratio}");
    assert!(max_contacts > 80, "growth must create contacts: {max_contacts}");
}
