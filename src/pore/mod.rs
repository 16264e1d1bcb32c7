//! The pore-unit assembly: the second and third levels of the paper's meshing (Sweijen et al. 2020,
//! Sect. 2.1; method in `../shared/spec/pore-unit-assembly.md` sections 1-4).
//!
//! Stages, each a function over plain data:
//! 1. [`cells::point_set`]: grains plus wall vertices (the walls' representation), sorted by
//!    global id;
//! 2. [`cells::owned_cells`]: per rank, the regular triangulation ([`crate::tri`]) of its grains and
//!    halo, and the geometry of the cells it owns (void volume with lens and wall-cap corrections,
//!    solid angles, throat radii, fluid areas, half-pyramids for the hydraulic radius);
//! 3. [`units::Network::build`]: cell adjacency, the order-independent merge into pore units, unit
//!    shape (n, chi, kappa), body radius, threshold pressure and saturation, throats between units;
//! 4. [`rates::split_volume_change`]: the motion/growth split of each cell's void-volume change.
//!
//! **Distribution.** Stage 2 runs on every rank over its slab plus a halo; stage 3 runs on rank 0
//! over the gathered cell records (about 0.27 kB per cell: fine up to a few million cells; a
//! distributed merge is future work, see `docs/architecture.md`), and rank 0 broadcasts the unit and
//! throat tables, of which each rank keeps the units it owns plus one layer of halo units. Unit ids
//! follow the slab axis, so the units a rank owns have contiguous global ids, and neither ids nor
//! values depend on the number of ranks.
//!
//! [`shape`] holds the pore-unit shape library and the local pc(s) law of Eq. 1; [`geom`] the
//! geometry kernels.

pub mod cells;
pub mod geom;
pub mod rates;
pub mod shape;
pub mod units;

use crate::case::PoresSection;
use crate::par::slab::Slabs;
use crate::par::Comm;
use cells::{CellRec, GrainPoint, IdSpace, LocalStats, REC_LEN};
use thiserror::Error;
pub use units::{AssemblyStats, Network, PoreUnit, Throat};

#[derive(Debug, Error)]
pub enum PoreError {
    #[error("triangulation: {0}")]
    Triangulation(#[from] crate::tri::TriError),
    #[error(
        "{cells} owned cells have an orthosphere that reaches beyond the triangulation halo of \
         {halo_diameters} grain diameters; raise `pores.halo_diameters`"
    )]
    HaloTooThin { cells: usize, halo_diameters: f64 },
    #[error("slab of rank {rank} is thinner than the triangulation halo ({halo} m); use fewer ranks or a thinner halo")]
    SlabTooThin { rank: usize, halo: f64 },
}

/// The assembly as one rank holds it.
#[derive(Debug, Clone, Default)]
pub struct Assembly {
    /// The whole network (rank 0 only).
    pub network: Option<Network>,
    /// Units this rank owns (contiguous global ids `owned.0 .. owned.1`) followed by its halo units.
    pub units: Vec<PoreUnit>,
    /// Number of owned units at the front of `units`.
    pub owned_units: usize,
    /// Throats with at least one owned unit.
    pub throats: Vec<Throat>,
    /// This rank's owned cell records, in global cell order.
    pub owned_cells: Vec<CellRec>,
    /// Vertex coordinates of the owned cells, 4 per cell, canonical order [m] (only with
    /// `pores.write_mesh`).
    pub owned_cell_vertices: Vec<[f64; 3]>,
    /// Global id of this rank's first owned cell.
    pub first_cell: u64,
    /// Global id of this rank's first owned throat (throats ordered by their lower unit).
    pub first_throat: u64,
    /// Number of throats whose lower unit this rank owns (at the front of `throats`).
    pub owned_throats: usize,
    /// Local counters summed (or maxed, for times) over ranks.
    pub local: LocalStats,
    pub ids: IdSpace,
    /// Global counts (all ranks).
    pub total_units: u64,
    pub total_cells: u64,
    pub total_throats: u64,
}

impl Assembly {
    /// Global ids (= rows of the unit datasets and of the pressure system) of the units this rank
    /// owns.
    pub fn owned_unit_rows(&self) -> std::ops::Range<usize> {
        let lo = self.units.first().filter(|_| self.owned_units > 0).map_or(0, |u| u.gid as usize);
        lo..lo + self.owned_units
    }
}

const UNIT_LEN: usize = 20;
const THROAT_LEN: usize = 7;

fn pack_unit(u: &PoreUnit, out: &mut Vec<f64>) {
    out.extend([u.gid as f64, u.position[0], u.position[1], u.position[2], u.refc, u.volume, u.cells as f64, u.n as f64]);
    out.extend([u.body_radius, u.threshold_pressure, u.threshold_saturation, u.walls as f64]);
    out.extend(u.wall_area);
    out.extend([0.0, 0.0]);
}

fn unpack_unit(r: &[f64]) -> PoreUnit {
    PoreUnit {
        gid: r[0] as u64,
        position: [r[1], r[2], r[3]],
        refc: r[4],
        volume: r[5],
        cells: r[6] as u32,
        n: r[7] as u32,
        body_radius: r[8],
        threshold_pressure: r[9],
        threshold_saturation: r[10],
        walls: r[11] as u8,
        wall_area: [r[12], r[13], r[14], r[15], r[16], r[17]],
    }
}

fn pack_throat(t: &Throat, out: &mut Vec<f64>) {
    out.extend([t.units[0] as f64, t.units[1] as f64, t.radius, t.entry_pressure, t.fluid_area, t.conductance_factor, t.facets as f64]);
}

fn unpack_throat(r: &[f64]) -> Throat {
    Throat {
        units: [r[0] as u64, r[1] as u64],
        radius: r[2],
        entry_pressure: r[3],
        fluid_area: r[4],
        conductance_factor: r[5],
        facets: r[6] as u32,
    }
}

/// Builds the assembly of the grains each rank owns (`owned`, with global ids 0..N), in the box
/// whose wall planes are `walls` (x_min, x_max, y_min, y_max, z_min, z_max [m]). Collective.
pub fn build(owned: &[GrainPoint], walls: &[f64; 6], slabs: &Slabs, s: &PoresSection, comm: &Comm) -> Result<Assembly, PoreError> {
    let me = comm.rank();
    let mut ext = [owned.iter().map(|g| g.radius).fold(0.0, f64::max), owned.iter().map(|g| g.id as f64).fold(-1.0, f64::max)];
    comm.max_in_place(&mut ext);
    let (rmax, max_id) = (ext[0], ext[1]);
    let ids = IdSpace { base: (max_id + 1.0).max(0.0) as u64 };
    let axis = slabs.axis;
    let halo = s.halo_diameters * 2.0 * rmax;
    let (lo, hi) = (slabs.lo(me), slabs.hi(me));
    if comm.any(slabs.interior_thinner_than(me, halo)) {
        return Err(PoreError::SlabTooThin { rank: me, halo });
    }
    // Halo grains from the neighbours.
    let pack = |g: &GrainPoint, out: &mut Vec<f64>| out.extend([g.id as f64, g.pos[0], g.pos[1], g.pos[2], g.radius]);
    let (mut down, mut up) = (Vec::new(), Vec::new());
    for g in owned {
        let (to_down, to_up) = slabs.near_faces(me, g.pos[axis], halo);
        if to_down {
            pack(g, &mut down);
        }
        if to_up {
            pack(g, &mut up);
        }
    }
    let (below, above) = comm.exchange_chain(&down, &up);
    let mut all: Vec<GrainPoint> = owned.to_vec();
    for r in below.chunks_exact(5).chain(above.chunks_exact(5)) {
        all.push(GrainPoint { id: r[0] as u64, pos: [r[1], r[2], r[3]], radius: r[4] });
    }
    let (h_lo, h_hi) = (lo - halo, hi + halo);
    let mut min_gap = cells::min_wall_gaps(owned, walls);
    comm.min_in_place(&mut min_gap);
    let ps = cells::point_set(&all, walls, &min_gap, ids, s.wall_gap_fraction, |c| c[axis] >= h_lo && c[axis] <= h_hi);
    let (mut recs, local) = cells::owned_cells(&ps, walls, slabs, (h_lo, h_hi), s, ids, comm)?;
    let mut bad = [local.uncertified as u64];
    comm.sum_u64_in_place(&mut bad);
    if bad[0] > 0 {
        return Err(PoreError::HaloTooThin { cells: bad[0] as usize, halo_diameters: s.halo_diameters });
    }
    recs.sort_by(|a, b| a.refc.total_cmp(&b.refc).then(a.key.cmp(&b.key)));
    // Vertex coordinates only for the mesh output (the point set is sorted by global id).
    let owned_cell_vertices: Vec<[f64; 3]> = if s.write_mesh {
        recs.iter().flat_map(|r| r.key.map(|g| ps.pos[ps.gid.binary_search(&g).expect("cell vertex in the point set")])).collect()
    } else {
        Vec::new()
    };
    let first_cell = comm.exclusive_offset(recs.len() as u64);
    let mut buf = Vec::with_capacity(recs.len() * REC_LEN);
    for r in &recs {
        r.pack(&mut buf);
    }
    let gathered = comm.gather_to_root(&buf);
    let mut network = None;
    let mut table = Vec::new();
    if comm.is_root() {
        let all_recs: Vec<CellRec> = gathered.iter().flat_map(|b| b.chunks_exact(REC_LEN).map(CellRec::unpack)).collect();
        let net = Network::build(all_recs, walls, ids, s);
        table.push(net.units.len() as f64);
        for u in &net.units {
            pack_unit(u, &mut table);
        }
        for t in &net.throats {
            pack_throat(t, &mut table);
        }
        network = Some(net);
    }
    comm.broadcast_f64(&mut table);
    let nu = table[0] as usize;
    let all_units: Vec<PoreUnit> = table[1..1 + nu * UNIT_LEN].chunks_exact(UNIT_LEN).map(unpack_unit).collect();
    let all_throats: Vec<Throat> = table[1 + nu * UNIT_LEN..].chunks_exact(THROAT_LEN).map(unpack_throat).collect();
    let mine = |u: &PoreUnit| slabs.owner(u.refc) == me;
    let owned_ids: Vec<u64> = all_units.iter().filter(|u| mine(u)).map(|u| u.gid).collect();
    let owned_set = |g: u64| owned_ids.binary_search(&g).is_ok();
    let mut throats: Vec<Throat> =
        all_throats.iter().filter(|t| owned_set(t.units[0]) || owned_set(t.units[1])).copied().collect();
    // Owned throats (lower unit owned) first, in global order.
    throats.sort_by_key(|t| (!owned_set(t.units[0]), t.units));
    let owned_throats = throats.iter().filter(|t| owned_set(t.units[0])).count();
    let first_owned = owned_ids.first().copied().unwrap_or(u64::MAX);
    let first_throat = all_throats.partition_point(|t| t.units[0] < first_owned) as u64;
    let mut halo_ids: Vec<u64> = throats.iter().flat_map(|t| t.units).filter(|&g| !owned_set(g)).collect();
    halo_ids.sort_unstable();
    halo_ids.dedup();
    let mut units: Vec<PoreUnit> = owned_ids.iter().map(|&g| all_units[g as usize]).collect();
    let owned_units = units.len();
    units.extend(halo_ids.iter().map(|&g| all_units[g as usize]));
    let mut sums = [local.points as u64, local.wall_points as u64, local.hidden_grains as u64, local.local_cells as u64, recs.len() as u64];
    comm.sum_u64_in_place(&mut sums);
    let mut times = [local.triangulation_s, local.geometry_s];
    comm.max_in_place(&mut times);
    let local_sum = LocalStats {
        points: sums[0] as usize,
        wall_points: sums[1] as usize,
        hidden_grains: sums[2] as usize,
        local_cells: sums[3] as usize,
        owned_cells: sums[4] as usize,
        uncertified: 0,
        triangulation_s: times[0],
        geometry_s: times[1],
    };
    Ok(Assembly {
        network,
        total_units: nu as u64,
        total_cells: sums[4],
        total_throats: all_throats.len() as u64,
        units,
        owned_units,
        throats,
        owned_cells: recs,
        owned_cell_vertices,
        first_cell,
        first_throat,
        owned_throats,
        local: local_sum,
        ids,
    })
}

/// Quantiles (linear interpolation) of `xs` at the probabilities `ps`.
pub fn quantiles(xs: &mut [f64], ps: &[f64]) -> Vec<f64> {
    xs.sort_by(f64::total_cmp);
    ps.iter()
        .map(|&p| {
            if xs.is_empty() {
                return f64::NAN;
            }
            let x = p * (xs.len() - 1) as f64;
            let (i, f) = (x.floor() as usize, x - x.floor());
            let j = (i + 1).min(xs.len() - 1);
            xs[i] * (1.0 - f) + xs[j] * f
        })
        .collect()
}
