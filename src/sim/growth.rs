//! The growth stage of the time loop (stage 4 of the paper's Fig. 2): every owned grain grows by
//! its [`GrowthLaw`] over the DEM step about to be taken, with its mass at constant density and its
//! momentum and angular momentum kept (the water it takes in is at rest). It runs before the DEM
//! step, so the ghost grains take the new radii in that step's halo update before any force or
//! measurement uses them, and the neighbour list's skin criterion sees the growth, so the DEM step
//! stays exact.
//!
//! With `swelling.wetting = "submerged"` every grain has f_w = 1 and the water is unlimited (a bed
//! in excess water); the stage books the water taken in, writes its time series (`/swelling_series`)
//! and the swelling figures of `summary.json`.

use super::{RunIo, SimError, Simulation};
use crate::case::{SwellingSection, Wetting};
use crate::io::h5::Cell;
use crate::io::summary::Summary;
use crate::par::{Comm, ExactSum};
use crate::swell::{self, GrowthLaw, SwellingFigures};
use rustc_hash::FxHashMap;

/// The group of the swelling time series in the run file.
pub const SERIES: &str = "swelling_series";

pub struct GrowthStage {
    /// Eq. 12's rate k0 [1/s] and R_max / R0 [-]; each grain's R0 is its dry radius
    /// (`Grains::dry_radius`).
    k0: f64,
    ratio: f64,
    /// Grain density [kg/m^3], kept as the grains swell.
    density: f64,
    wetting: Wetting,
    /// Water taken in by this rank's grains since the run (or restart) started [m^3].
    absorbed: ExactSum,
    /// Bed height at the start of the run \[m\].
    pub bed_height_initial: f64,
    /// With `wetting = "pores"`: per grain id, [f_w, wetted area [m^2], radius at the start of the
    /// coupled interval \[m\]], for this rank's grains and its neighbours' (set by the coupled step
    /// at the start of each interval; a grain may change rank within it).
    pub per_grain: FxHashMap<u64, [f64; 3]>,
}

impl GrowthStage {
    /// The stage of `sw`. Every grain grows from its own dry radius: the radius it was given
    /// (placed, read from a packing, or kept by a checkpoint).
    pub fn new(sim: &Simulation, sw: &SwellingSection, comm: &Comm) -> Result<Self, SimError> {
        Ok(Self {
            k0: sw.k0,
            ratio: sw.max_radius_ratio,
            density: sim.case.grains.density,
            wetting: sw.wetting,
            absorbed: ExactSum::new(),
            bed_height_initial: bed_height(sim, comm),
            per_grain: FxHashMap::default(),
        })
    }

    /// Wetted fraction f_w of grain `id` [-] (0 for a grain the coupled step has no figure of: it
    /// is in no pore unit).
    fn wetted_fraction(&self, id: u64) -> f64 {
        match self.wetting {
            Wetting::Submerged => 1.0,
            Wetting::Pores => self.per_grain.get(&id).map_or(0.0, |v| v[0]),
        }
    }

    /// Grows every owned grain over the coming step `sim.params.dt`.
    pub fn run(&mut self, sim: &mut Simulation) {
        self.grow_over(sim, sim.params.dt);
    }

    /// Grows every owned grain over `dt` \[s\] at its wetted fraction.
    pub fn grow_over(&mut self, sim: &mut Simulation, dt: f64) {
        if self.k0 == 0.0 {
            return;
        }
        for i in 0..sim.grains.owned {
            let r0 = sim.grains.radius[i];
            let law = swell::law_of(self.k0, self.ratio, sim.grains.dry_radius[i]);
            let r1 = law.grow(r0, self.wetted_fraction(sim.grains.id[i]), dt);
            if r1 != r0 {
                let g = &mut sim.grains;
                let (m0, i0) = (g.mass[i], g.inertia[i]);
                g.set_radius(i, r1, self.density);
                // The water comes in at rest: momentum and angular momentum are kept.
                g.vel[i] *= m0 / g.mass[i];
                g.angvel[i] *= i0 / g.inertia[i];
                self.absorbed.add(swell::absorbed_water(r0, r1));
            }
        }
    }

    /// The swelling figures over all ranks (collective).
    pub fn figures(&self, sim: &Simulation, comm: &Comm) -> SwellingFigures {
        let g = &sim.grains;
        let mut sums = swell::local_sums(&g.radius[..g.owned], &g.dry_radius[..g.owned], |i| self.wetted_fraction(g.id[i]), self.k0, self.ratio);
        comm.sum_exact(&mut sums);
        swell::figures(&sums)
    }

    /// Water taken in by the grains since the run (or restart) started [m^3] (collective).
    pub fn absorbed_water(&self, comm: &Comm) -> f64 {
        let mut s = vec![self.absorbed.clone()];
        comm.sum_exact(&mut s);
        s[0].value()
    }

    /// One row of the swelling time series (collective).
    pub fn write_row(&self, sim: &Simulation, io: &mut RunIo, comm: &Comm) -> Result<(), SimError> {
        let f = self.figures(sim, comm);
        let row = [
            ("time", Cell::F64(sim.time)),
            ("step", Cell::U64(sim.step)),
            ("absorption_ratio", Cell::F64(f.absorption_ratio)),
            ("mean_radius_ratio", Cell::F64(f.mean_radius_ratio)),
            ("normalised_swelling_rate", Cell::F64(f.normalised_rate)),
            ("wetted_fraction", Cell::F64(f.wetted_fraction)),
            ("bed_height", Cell::F64(bed_height(sim, comm))),
        ];
        io.file.append_row(SERIES, &row, comm)?;
        Ok(())
    }

    /// The swelling figures of `summary.json` (collective).
    pub fn summary(&self, sim: &Simulation, s: &mut Summary, comm: &Comm) {
        let f = self.figures(sim, comm);
        s.set("final_absorption_ratio", f.absorption_ratio);
        s.set("final_mean_radius_ratio", f.mean_radius_ratio);
        s.set("final_normalised_swelling_rate", f.normalised_rate);
        s.set("final_wetted_fraction", f.wetted_fraction);
        s.set("bed_height_initial_m", self.bed_height_initial);
        s.set("bed_height_final_m", bed_height(sim, comm));
        s.set("absorbed_water_m3", self.absorbed_water(comm));
        s.set(
            "swelling",
            serde_json::json!({"k0_per_s": self.k0, "max_radius_ratio": self.ratio, "wetting": match self.wetting {
                Wetting::Submerged => "submerged",
                Wetting::Pores => "pores",
            }}),
        );
    }
}

/// Height of the bed \[m\]: from the bottom wall (or the lowest grain, without one) to the top of the
/// highest grain (collective).
pub fn bed_height(sim: &Simulation, comm: &Comm) -> f64 {
    let g = &sim.grains;
    let mut ext = [f64::NEG_INFINITY, f64::NEG_INFINITY];
    for i in 0..g.owned {
        ext[0] = ext[0].max(g.pos[i].z + g.radius[i]);
        ext[1] = ext[1].max(-(g.pos[i].z - g.radius[i]));
    }
    comm.max_in_place(&mut ext);
    let bottom = if sim.walls.is_active(4) { sim.walls.position.0[4] } else { -ext[1] };
    (ext[0] - bottom).max(0.0)
}
