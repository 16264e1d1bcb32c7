//! Global measurements: energies, porosity, box size, wall stresses and the unbalanced-force ratio.
//! Every sum over grains is an exact sum reduced over ranks ([`crate::par::ExactSum`]), so the
//! measurements, and the protocol decisions taken from them, are bit-identical on any rank count.

use super::Simulation;
use crate::dem::step::{box_extents, net_force_sum, solid_volume};
use crate::io::h5::SeriesRow;
use crate::par::{Comm, ExactSum};
use nalgebra::Vector3;

/// A measurement and the raw sums it came from.
#[derive(Debug, Clone, Copy)]
pub struct Measurement {
    pub row: SeriesRow,
    /// Solid volume inside the box [m^3].
    pub solid_volume: f64,
    /// Total linear momentum of the grains [kg m/s].
    pub momentum: Vector3<f64>,
    /// Sum of m |v| over the grains [kg m/s], the scale for momentum round-off.
    pub momentum_scale: f64,
    /// Number of grains over all ranks.
    pub grains: u64,
    /// Total mass of the grains [kg].
    pub total_mass: f64,
}

/// Measures the state of `sim` over all ranks (collective).
///
/// - porosity = 1 - V_solid / V_box, with V_solid the union of the spheres (lenses and wall caps removed);
/// - unbalanced-force ratio = mean |net force on a grain| / mean |contact force| (Yade's
///   unbalancedForce definition), infinite while there is no contact.
pub fn measure(sim: &Simulation, comm: &Comm) -> Measurement {
    let g = &sim.grains;
    let pg = &sim.pipeline.per_grain;
    let owned = g.owned;
    let mut sums = vec![ExactSum::new(); 10];
    for i in 0..owned {
        sums[0].add(g.kinetic_energy_of(i));
        if i < pg.energy.len() {
            sums[1].add(pg.energy[i]);
            sums[4].add(pg.contact_force[i]);
        }
        for a in 0..3 {
            sums[5 + a].add(g.mass[i] * g.vel[i][a]);
        }
        sums[8].add(g.mass[i] * g.vel[i].norm());
        sums[9].add(g.mass[i]);
    }
    sums[2] = solid_volume(g, &sim.contacts, &sim.walls);
    sums[3] = net_force_sum(g);
    comm.sum_exact(&mut sums);
    let v: Vec<f64> = sums.iter().map(|s| s.value()).collect();
    let rep = sim.pipeline.last;
    let mut counts = [owned as u64, rep.contacts + rep.wall_contacts, rep.contacts];
    comm.sum_u64_in_place(&mut counts);
    let [n, nc, pairs] = counts;
    let (ke, ee, vs, fnet, fc) = (v[0], v[1], v[2], v[3], v[4]);
    let ext = box_extents(g, &sim.walls, comm);
    let vbox: f64 = ext.iter().product();
    let unbalanced = if nc > 0 && fc > 0.0 { (fnet / n as f64) / (fc / nc as f64) } else { f64::INFINITY };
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
            contacts: pairs,
        },
        solid_volume: vs,
        momentum: Vector3::new(v[5], v[6], v[7]),
        momentum_scale: v[8],
        total_mass: v[9],
        grains: n,
    }
}
