//! Global measurements: energies, porosity, box size, wall stresses and the unbalanced-force ratio.

use super::Simulation;
use crate::dem::step::{box_extents, net_force_sum, solid_volume};
use crate::io::h5::SeriesRow;
use crate::par::Comm;

/// A measurement and the raw sums it came from.
#[derive(Debug, Clone, Copy)]
pub struct Measurement {
    pub row: SeriesRow,
    /// Solid volume inside the box [m^3].
    pub solid_volume: f64,
}

/// Measures the state of `sim` over all ranks (collective).
///
/// - porosity = 1 - V_solid / V_box, with V_solid the union of the spheres (lenses and wall caps removed);
/// - unbalanced-force ratio = mean |net force on a grain| / mean |contact force| (Yade's
///   unbalancedForce definition), infinite while there is no contact.
pub fn measure(sim: &Simulation, comm: &Comm) -> Measurement {
    let g = &sim.grains;
    let rep = sim.pipeline.last;
    let mut sums = [
        g.kinetic_energy(),
        rep.elastic_energy,
        solid_volume(g, &sim.contacts, &sim.walls),
        net_force_sum(g),
        rep.contact_force_sum,
        g.len() as f64,
        (rep.contacts + rep.wall_contacts) as f64,
        rep.contacts as f64,
    ];
    comm.sum_in_place(&mut sums);
    let [ke, ee, vs, fnet, fc, n, nc, pairs] = sums;
    let ext = box_extents(g, &sim.walls, comm);
    let vbox: f64 = ext.iter().product();
    let unbalanced = if nc > 0.0 && fc > 0.0 { (fnet / n) / (fc / nc) } else { f64::INFINITY };
    let wall_stress = std::array::from_fn(|k| if sim.walls.is_active(k) { sim.walls.stress(k, ext) } else { 0.0 });
    Measurement {
        row: SeriesRow {
            step: sim.step,
            time: sim.time,
            kinetic_energy: ke,
            elastic_energy: ee,
            porosity: 1.0 - vs / vbox,
            box_size: ext,
            wall_stress,
            unbalanced,
            contacts: pairs as u64,
        },
        solid_volume: vs,
    }
}
