//! The pore-unit assembly: the second and third levels of the paper's meshing (Sweijen et al. 2020,
//! Sect. 2.1; the method in `docs/method.md` §4-§6, its distribution in §8.4).
//!
//! Stages, each a function over plain data:
//! 1. [`cells::point_set`]: grains plus wall vertices (the walls' representation), sorted by
//!    global id;
//! 2. [`cells::triangulate`], [`cells::select_cells`], [`cells::cell_records`]: per rank, the
//!    regular triangulation ([`crate::tri`]) of its grains and halo, and the geometry of the cells it
//!    keeps (void volume with lens and wall-cap corrections, solid angles, throat radii, fluid
//!    areas, half-pyramids for the hydraulic radius);
//! 3. [`units::Network::build`]: cell adjacency and the order-independent merge into pore units (on
//!    rank 0, over the gathered records of the cells each rank owns);
//! 4. [`units::build_units`], [`units::build_throats`]: per rank, the units it owns (shape n, chi,
//!    kappa, body radius, threshold pressure and saturation) and the throats touching them;
//! 5. [`rates::split_volume_change`]: the motion/growth split of each cell's void-volume change.
//!
//! **State across steps.** [`PoreState`] keeps the triangulation, the cells and the unit of every
//! cell between steps. [`PoreState::build`] is the rare topology build (stages 1-4);
//! [`PoreState::update_geometry`] moves the points to the grains' new positions and radii, asks the
//! triangulation whether it is still regular ([`crate::tri::Triangulation::count_non_regular`]) and,
//! if it is, recomputes cell, unit and throat geometry on the kept topology (stages 2 and 4 without
//! triangulating or merging). When it is not, the caller rebuilds.
//!
//! **Distribution.** A rank keeps the cells whose slab coordinate lies within a margin of its slab
//! (its halo width less one largest diameter); it owns the cells inside its slab and the units whose
//! representative (lowest) cell it owns. Unit ids follow the slab axis, so the units a rank owns
//! have contiguous global ids, and neither ids nor values depend on the number of ranks: every sum
//! runs in global cell order. Halo units (neighbours of owned units across a throat) are copied
//! from their owners. The merge itself runs on rank 0 (about 0.27 kB per cell; distributing it is
//! future work, see `docs/architecture.md`).
//!
//! **Frame and cross-checks.** Everything above runs in the box's [`Frame`] (coordinates relative
//! to the box, exact to subtract; docs/method.md §3.7), so the result does not depend on where the
//! packing sits; [`Assembly::origin`] turns positions back into user coordinates. Every build and
//! geometry update compares the cells' volumes with the box and with the solid from the grains
//! alone, and the units with their cells ([`check`], docs/method.md §6.9): a difference beyond
//! round-off is [`PoreError::CrossCheck`], never a silent porosity.
//!
//! [`shape`] holds the pore-unit shape library and the local pc(s) law of Eq. 1; [`geom`] the
//! geometry kernels.

pub mod cells;
pub mod check;
pub mod frame;
pub mod geom;
pub mod merge;
pub mod rates;
pub mod shape;
pub mod units;

use crate::case::{PoresSection, WallCells};
use crate::dem::{WallMask, WallPlanes};
use crate::par::slab::Slabs;
use crate::par::{Comm, ExactSum, GidHalo};
use crate::tri::Triangulation;
use cells::{CapShares, CellRec, GrainPoint, IdSpace, LocalCell, LocalStats, PointSet};
pub use check::VolumeChecks;
pub use frame::Frame;
use rustc_hash::FxHashMap;
use std::ops::Range;
use thiserror::Error;
pub use units::{AssemblyStats, CellSet, Network, PoreUnit, Throat};
use units::{BOUNDARY, MISSING, NO_UNIT};

#[derive(Debug, Error)]
pub enum PoreError {
    #[error("triangulation: {0}")]
    Triangulation(#[from] crate::tri::TriError),
    #[error(
        "{cells} cells of the ranks' own slabs have an orthosphere that reaches beyond the \
         triangulation halo of {halo_diameters} grain diameters; raise `pores.halo_diameters`"
    )]
    HaloTooThin { cells: usize, halo_diameters: f64 },
    #[error(
        "pore unit {unit} reaches beyond the cells its rank keeps (a margin of {margin_diameters} grain \
         diameters, the halo less one); raise `pores.halo_diameters`"
    )]
    UnitBeyondMargin { unit: u64, margin_diameters: f64 },
    #[error(
        "the pore unit around cell {cell} reaches beyond the cells its rank keeps (a margin of {margin_diameters} grain \
         diameters, the halo less one); raise `pores.halo_diameters`"
    )]
    MergeBeyondMargin { cell: u64, margin_diameters: f64 },
    #[error("slab of rank {rank} is thinner than the triangulation halo ({halo} m); use fewer ranks or a thinner halo")]
    SlabTooThin { rank: usize, halo: f64 },
    #[error(
        "cross-check failed: {what}: {first:.12e} against {second:.12e}, a relative difference of {rel:.2e} \
         (allowed {tolerance:.0e}, docs/method.md §6.9); {hint}"
    )]
    CrossCheck { what: &'static str, first: f64, second: f64, rel: f64, tolerance: f64, hint: String },
}

/// The assembly as one rank holds it: what the flow stage and the output read.
#[derive(Debug, Clone, Default)]
pub struct Assembly {
    /// Origin of the frame the assembly computes in, in user coordinates \[m\] ([`Frame`],
    /// docs/method.md §3.7): every position below (unit positions, cell centres and vertices, slab
    /// coordinates) is relative to it; add it for user coordinates. Lengths, areas and volumes are
    /// the same in both.
    pub origin: [f64; 3],
    /// The cross-checks of the last assembly ([`check`], docs/method.md §6.9).
    pub checks: VolumeChecks,
    /// The network's figures over all ranks (the same on every rank).
    pub stats: AssemblyStats,
    /// Units this rank owns (contiguous global ids) followed by its halo units, ascending.
    pub units: Vec<PoreUnit>,
    /// Number of owned units at the front of `units`.
    pub owned_units: usize,
    /// Throats with at least one owned unit: those whose lower unit is owned first, each part
    /// ordered by unit pair.
    pub throats: Vec<Throat>,
    /// This rank's owned cell records, in global cell order.
    pub owned_cells: Vec<CellRec>,
    /// Vertex coordinates of the owned cells, 4 per cell, canonical order \[m\] (only with
    /// `pores.write_mesh`).
    pub owned_cell_vertices: Vec<[f64; 3]>,
    /// Unit of each owned cell ([`units::NO_UNIT`] outside the network).
    pub owned_cell_units: Vec<u64>,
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
    pub fn owned_unit_rows(&self) -> Range<usize> {
        let lo = self.units.first().filter(|_| self.owned_units > 0).map_or(0, |u| u.gid as usize);
        lo..lo + self.owned_units
    }
}

const UNIT_LEN: usize = 19;

fn pack_unit(u: &PoreUnit, out: &mut Vec<f64>) {
    out.extend([u.gid as f64, u.position[0], u.position[1], u.position[2], u.refc, u.volume, u.cells as f64, u.n as f64]);
    out.extend([u.body_radius, u.threshold_pressure, u.threshold_saturation, u.walls.bits() as f64]);
    out.extend(u.wall_area);
    out.push(0.0);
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
        walls: WallMask::from_bits(r[11] as u8),
        wall_area: [r[12], r[13], r[14], r[15], r[16], r[17]],
    }
}

/// Why the kept topology cannot serve the new positions and radii: the caller rebuilds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Stale {
    /// Cells that turned over (summed over ranks).
    Inverted(usize),
    /// Facets whose regularity violation exceeds `pores.regularity_tolerance` (summed over ranks).
    NonRegular(usize),
    /// A grain of the point set is no longer within reach of this rank.
    GrainLost(u64),
    /// Cells whose orthosphere now reaches beyond the halo (summed over ranks).
    Uncertified(usize),
    /// The cells' cross-checks fail on the kept topology (the largest relative difference).
    CrossCheck(f64),
}

/// The pore-unit assembly kept across steps (one rank's part): the topology of the last build and
/// the geometry of the last update.
#[derive(Debug, Clone)]
pub struct PoreState {
    pub settings: PoresSection,
    /// The frame of the last build: the points, cells and units below are in its coordinates.
    pub frame: Frame,
    /// The slabs of the last build, in frame coordinates (cell and unit ownership stay with them
    /// until the next build).
    pub slabs: Slabs,
    /// This rank's points (owned and halo grains, wall vertices), by global id, in frame
    /// coordinates.
    pub points: PointSet,
    tri: Triangulation,
    /// The cells this rank keeps, in global cell order.
    cells: Vec<LocalCell>,
    /// Their geometry.
    recs: Vec<CellRec>,
    /// Their adjacency within the kept set.
    partner: Vec<[u32; 4]>,
    /// Their units.
    unit_of: Vec<u64>,
    /// Positions in `cells` of the cells this rank owns.
    owned_cells: Range<usize>,
    /// Global ids of the owned units and their cell counts from the merge.
    owned_units: Range<u64>,
    unit_cells: Vec<u32>,
    /// Halo unit ids, ascending, and the plan that copies them from their owners.
    halo_ids: Vec<u64>,
    halo: GidHalo,
    halo_width: f64,
    margin: f64,
    /// Owned throats whose radius the 0.9 r_b cap set, at the last assembly.
    capped: usize,
    /// Facets of the kept topology that are non-regular within the tolerance (all ranks), at the
    /// last update.
    pub kept_ties: u64,
    /// This rank's staleness figures at the last update.
    pub last_staleness: crate::tri::Staleness,
    max_diameter: f64,
    /// What the flow stage and the output read.
    pub assembly: Assembly,
}

/// Grains of the neighbour ranks within `halo` of this rank's slab faces, appended to `owned`
/// (collective).
fn with_halo_grains(owned: &[GrainPoint], slabs: &Slabs, halo: f64, comm: &Comm) -> Vec<GrainPoint> {
    let me = comm.rank();
    let pack = |g: &GrainPoint, out: &mut Vec<f64>| out.extend([g.id as f64, g.pos[0], g.pos[1], g.pos[2], g.radius]);
    let (mut down, mut up) = (Vec::new(), Vec::new());
    for g in owned {
        let (to_down, to_up) = slabs.near_faces(me, g.pos[slabs.axis], halo);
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
    all
}

/// Grains of this rank's slab that are no vertex of the triangulation `tri` of `ps`, summed over
/// ranks (collective).
fn hidden_owned_grains(tri: &Triangulation, ps: &PointSet, slabs: &Slabs, me: usize, comm: &Comm) -> u64 {
    let n = (0..ps.gid.len()).filter(|&i| ps.radius[i] > 0.0 && slabs.owner(ps.pos[i][slabs.axis]) == me && !tri.is_vertex(i as u32)).count();
    let mut h = [n as u64];
    comm.sum_u64_in_place(&mut h);
    h[0]
}

/// Adjacency of the kept cells through the triangulation: the kept neighbour across each canonical
/// facet, [`BOUNDARY`] for a facet on a wall of the box with no cell behind it, [`MISSING`] for a
/// neighbour the rank does not keep (or a local hull facet away from the walls).
fn kept_adjacency(tri: &Triangulation, ps: &PointSet, ids: IdSpace, cells: &[LocalCell]) -> Vec<[u32; 4]> {
    let index: FxHashMap<u32, u32> = cells.iter().enumerate().map(|(k, c)| (c.handle, k as u32)).collect();
    cells
        .iter()
        .map(|lc| {
            let tv = tri.cell(lc.handle);
            let nb = tri.neighbours(lc.handle);
            std::array::from_fn(|i| {
                let k = tv.iter().position(|&x| x == lc.verts[i]).expect("canonical vertex of the cell");
                let n = nb[k];
                if tri.is_finite(n) {
                    index.get(&n).copied().unwrap_or(MISSING)
                } else {
                    let key = lc.verts.map(|v| ps.gid[v as usize]);
                    if ids.facet_walls(&units::facet_key(&key, i)).is_empty() {
                        MISSING
                    } else {
                        BOUNDARY
                    }
                }
            })
        })
        .collect()
}

impl PoreState {
    /// Builds the assembly of the grains each rank owns (`owned`, with global ids 0..N), in the box
    /// whose wall planes are `walls`, cut into `slabs`, all in user coordinates; the assembly
    /// computes in the box's [`Frame`]. Ends with the cross-checks ([`check`]), whose failure is
    /// an error. Collective.
    pub fn build(owned: &[GrainPoint], walls: &WallPlanes, slabs: &Slabs, s: &PoresSection, comm: &Comm) -> Result<Self, PoreError> {
        let frame = Frame::of_box(walls);
        let (owned, walls, slabs) = (&frame.grains(owned), &frame.walls(walls), &frame.slabs(slabs));
        let me = comm.rank();
        let mut ext = [owned.iter().map(|g| g.radius).fold(0.0, f64::max), owned.iter().map(|g| g.id as f64).fold(-1.0, f64::max)];
        comm.max_in_place(&mut ext);
        let (rmax, max_id) = (ext[0], ext[1]);
        let ids = IdSpace { base: (max_id + 1.0).max(0.0) as u64 };
        let axis = slabs.axis;
        let d_max = 2.0 * rmax;
        let halo = s.halo_diameters * d_max;
        let margin = (s.halo_diameters - 1.0) * d_max;
        let (lo, hi) = (slabs.lo(me), slabs.hi(me));
        if comm.any(slabs.interior_thinner_than(me, halo)) {
            return Err(PoreError::SlabTooThin { rank: me, halo });
        }
        let all = with_halo_grains(owned, slabs, halo, comm);
        let (h_lo, h_hi) = (lo - halo, hi + halo);
        let mut min_gap = cells::min_wall_gaps(owned, walls);
        comm.min_in_place(&mut min_gap);
        let ps = cells::point_set(&all, walls, &min_gap, ids, s.wall_gap_fraction, |c| c[axis] >= h_lo && c[axis] <= h_hi);
        let t0 = std::time::Instant::now();
        let tri = cells::triangulate(&ps)?;
        let tri_s = t0.elapsed().as_secs_f64();
        let t1 = std::time::Instant::now();
        let mut kept = cells::select_cells(&tri, &ps, axis, |rc| rc >= lo - margin && rc < hi + margin);
        let caps = CapShares::of(&tri, &ps, walls, ids);
        let (mut recs, certified) = cells::cell_records(&ps, walls, ids, &kept, &caps, s, (axis, h_lo, h_hi));
        let geometry_s = t1.elapsed().as_secs_f64();
        // Every owned cell must be a cell of the whole packing's triangulation; an uncertified cell
        // of the margin is dropped (a unit that needs it fails below, naming the halo).
        let owned_bad = kept.iter().zip(&certified).filter(|(c, ok)| !**ok && slabs.owner(c.refc) == me).count();
        let mut bad = [owned_bad as u64];
        comm.sum_u64_in_place(&mut bad);
        if bad[0] > 0 {
            return Err(PoreError::HaloTooThin { cells: bad[0] as usize, halo_diameters: s.halo_diameters });
        }
        let mut ok = certified.iter();
        kept.retain(|_| *ok.next().expect("one flag per cell"));
        let mut ok = certified.iter();
        recs.retain(|_| *ok.next().expect("one flag per cell"));
        let first_owned = kept.partition_point(|c| c.refc < lo);
        let end_owned = kept.partition_point(|c| c.refc < hi);
        let owned_cells = first_owned..end_owned;
        debug_assert!(kept[owned_cells.clone()].iter().all(|c| slabs.owner(c.refc) == me));
        // The cells' cross-checks before anything is built on them (a grain outside the box would
        // otherwise show up as a unit beyond the margin).
        let hidden = hidden_owned_grains(&tri, &ps, slabs, me, comm);
        let mut checks = check::gather_cells(walls, &recs[owned_cells.clone()], owned.len(), &all, hidden, comm);
        checks.verify_cells(check::TOLERANCE)?;

        // Global cell ids: the own cells are contiguous in global cell order; the halo cells' ids
        // come from their owners (a kept cell nobody tells about is left out, its facets missing).
        let mut partner = kept_adjacency(&tri, &ps, ids, &kept);
        let first_cell = comm.exclusive_offset(owned_cells.len() as u64);
        let mut gid = vec![u64::MAX; kept.len()];
        for (k, g) in gid[owned_cells.clone()].iter_mut().enumerate() {
            *g = first_cell + k as u64;
        }
        let near: Vec<(bool, bool)> = owned_cells.clone().map(|k| slabs.near_faces(me, kept[k].refc, margin)).collect();
        let keyed = |value: &dyn Fn(usize) -> f64| {
            let (mut down, mut up) = (Vec::new(), Vec::new());
            for (j, k) in owned_cells.clone().enumerate() {
                let rec: Vec<f64> = recs[k].key.iter().map(|&g| g as f64).chain([value(k)]).collect();
                merge::route(near[j], &rec, &mut down, &mut up);
            }
            let (below, above) = comm.exchange_chain(&down, &up);
            below.chunks_exact(5).chain(above.chunks_exact(5)).map(|r| ([r[0] as u64, r[1] as u64, r[2] as u64, r[3] as u64], r[4])).collect::<Vec<_>>()
        };
        let by_key: FxHashMap<[u64; 4], usize> = recs.iter().enumerate().map(|(k, r)| (r.key, k)).collect();
        for (key, g) in keyed(&|k| gid[k] as f64) {
            if let Some(&k) = by_key.get(&key) {
                gid[k] = g as u64;
            }
        }
        for p in partner.iter_mut().flatten() {
            if *p != BOUNDARY && *p != MISSING && gid[*p as usize] == u64::MAX {
                *p = MISSING;
            }
        }
        let in_net: Vec<bool> = recs
            .iter()
            .zip(&gid)
            .map(|(r, &g)| g != u64::MAX && (s.walls == WallCells::InNetwork || ids.cell_walls(&r.key).is_empty()))
            .collect();
        let t_merge = std::time::Instant::now();
        let set = merge::MergeSet { cells: &recs, partner: &partner, in_net: &in_net, gid: &gid, owned: owned_cells.clone(), near: &near };
        let out = merge::merge(set, s, comm).map_err(|e| PoreError::MergeBeyondMargin { cell: e.cell, margin_diameters: s.halo_diameters - 1.0 })?;
        let merge_s = t_merge.elapsed().as_secs_f64();
        let stats = cell_stats(&recs[owned_cells.clone()], &in_net[owned_cells.clone()], walls, out.rounds, merge_s, comm);
        let owned_units = out.owned_units.clone();
        let mut unit_of = vec![u64::MAX - 1; kept.len()];
        unit_of[owned_cells.clone()].copy_from_slice(&out.unit_of_owned);
        let unit_cells = out.unit_cells;

        // Units of the kept cells the neighbours own.
        for (key, u) in keyed(&|k| unit_of[k] as f64) {
            if let Some(&k) = by_key.get(&key) {
                unit_of[k] = u as u64;
            }
        }
        let mut st = PoreState {
            settings: s.clone(),
            frame,
            slabs: slabs.clone(),
            points: ps,
            tri,
            cells: kept,
            recs,
            partner,
            unit_of,
            owned_cells,
            owned_units,
            unit_cells,
            halo_ids: Vec::new(),
            halo: GidHalo::default(),
            halo_width: halo,
            margin,
            capped: 0,
            kept_ties: 0,
            last_staleness: Default::default(),
            max_diameter: d_max,
            assembly: Assembly { origin: frame.origin, ids, stats, ..Default::default() },
        };
        st.mark_unknown_cells();
        st.halo_ids = st.neighbour_units();
        st.halo = GidHalo::new(st.owned_units.clone(), &st.halo_ids, comm);
        st.assemble(comm)?;
        st.assembly.local = st.local_stats(tri_s, geometry_s, comm);
        st.network_stats(comm);
        let (range, a) = (st.owned_cells.clone(), &st.assembly);
        checks.add_units(&st.recs[range.clone()], &st.unit_of[range], &a.units[..a.owned_units], comm);
        st.assembly.checks = checks;
        checks.verify_units(check::TOLERANCE)?;
        Ok(st)
    }

    /// Cells whose unit no rank reported become absent: their facets count as missing.
    fn mark_unknown_cells(&mut self) {
        let unknown: Vec<bool> = self.unit_of.iter().map(|&u| u == u64::MAX - 1).collect();
        for p in self.partner.iter_mut().flatten() {
            if *p != BOUNDARY && *p != MISSING && unknown[*p as usize] {
                *p = MISSING;
            }
        }
        for (u, bad) in self.unit_of.iter_mut().zip(&unknown) {
            if *bad {
                *u = NO_UNIT;
            }
        }
    }

    /// Units (not owned here) that share a facet with a cell of an owned unit, ascending.
    fn neighbour_units(&self) -> Vec<u64> {
        let mut out = Vec::new();
        for (c, &u) in self.unit_of.iter().enumerate() {
            if !self.owned_units.contains(&u) {
                continue;
            }
            for &p in &self.partner[c] {
                if p != BOUNDARY && p != MISSING {
                    let v = self.unit_of[p as usize];
                    if v != NO_UNIT && !self.owned_units.contains(&v) {
                        out.push(v);
                    }
                }
            }
        }
        out.sort_unstable();
        out.dedup();
        out
    }

    fn margin_error(&self, unit: u64) -> PoreError {
        PoreError::UnitBeyondMargin { unit, margin_diameters: self.margin / self.max_diameter }
    }

    /// Units and throats from the current cell geometry on the kept topology (collective: the halo
    /// units come from their owners).
    fn assemble(&mut self, comm: &Comm) -> Result<(), PoreError> {
        let s = &self.settings;
        let ids = self.assembly.ids;
        let set = CellSet { recs: &self.recs, partner: &self.partner, unit: &self.unit_of };
        let own = units::build_units(&set, self.owned_units.clone(), ids, s);
        let mut bad = [own.as_ref().err().map_or(u64::MAX, |e| e.unit)];
        if let Ok(us) = &own {
            if let Some(u) = us.iter().zip(&self.unit_cells).find(|(u, &c)| u.cells != c) {
                bad[0] = u.0.gid;
            }
        }
        bad[0] = comm.min_u64(bad[0]);
        if bad[0] != u64::MAX {
            return Err(self.margin_error(bad[0]));
        }
        let mut units = own.expect("checked above");
        let mut buf = Vec::with_capacity(units.len() * UNIT_LEN);
        for u in &units {
            pack_unit(u, &mut buf);
        }
        let halo = self.halo.exchange(&buf, UNIT_LEN, comm);
        units.extend(halo.chunks_exact(UNIT_LEN).map(unpack_unit));
        let n_owned = (self.owned_units.end - self.owned_units.start) as usize;
        let lookup: FxHashMap<u64, usize> = units.iter().enumerate().map(|(k, u)| (u.gid, k)).collect();
        let rb = |g: u64| lookup.get(&g).map_or(0.0, |&k| units[k].body_radius);
        let thr = units::build_throats(&set, self.owned_units.clone(), &rb, s);
        let mut bad = [thr.as_ref().err().map_or(u64::MAX, |e| e.unit)];
        bad[0] = comm.min_u64(bad[0]);
        if bad[0] != u64::MAX {
            return Err(self.margin_error(bad[0]));
        }
        let (mut throats, capped) = thr.expect("checked above");
        self.capped = capped;
        let owned_lower = |t: &Throat| self.owned_units.contains(&t.units[0]);
        throats.sort_by_key(|t| (!owned_lower(t), t.units));
        let owned_throats = throats.iter().filter(|t| owned_lower(t)).count();
        let a = &mut self.assembly;
        a.units = units;
        a.owned_units = n_owned;
        a.owned_throats = owned_throats;
        a.throats = throats;
        a.owned_cells = self.recs[self.owned_cells.clone()].to_vec();
        a.owned_cell_units = self.unit_of[self.owned_cells.clone()].to_vec();
        a.owned_cell_vertices = if s.write_mesh {
            let ps = &self.points;
            self.cells[self.owned_cells.clone()].iter().flat_map(|c| c.verts.map(|v| ps.pos[v as usize])).collect()
        } else {
            Vec::new()
        };
        let mut totals = [n_owned as u64, owned_throats as u64, self.owned_cells.len() as u64];
        a.first_cell = comm.exclusive_offset(totals[2]);
        a.first_throat = comm.exclusive_offset(totals[1]);
        comm.sum_u64_in_place(&mut totals);
        a.total_units = totals[0];
        a.total_throats = totals[1];
        a.total_cells = totals[2];
        Ok(())
    }

    /// Local counters summed (times maxed) over ranks.
    fn local_stats(&self, triangulation_s: f64, geometry_s: f64, comm: &Comm) -> LocalStats {
        let ps = &self.points;
        let hidden = (0..ps.gid.len() as u32).filter(|&i| ps.radius[i as usize] > 0.0 && !self.tri.is_vertex(i)).count();
        let local_cells = self.tri.finite_cells().count();
        let mut sums =
            [ps.gid.len() as u64, ps.radius.iter().filter(|&&r| r == 0.0).count() as u64, hidden as u64, local_cells as u64, self.owned_cells.len() as u64];
        comm.sum_u64_in_place(&mut sums);
        let mut times = [triangulation_s, geometry_s];
        comm.max_in_place(&mut times);
        LocalStats {
            points: sums[0] as usize,
            wall_points: sums[1] as usize,
            hidden_grains: sums[2] as usize,
            local_cells: sums[3] as usize,
            owned_cells: sums[4] as usize,
            uncertified: 0,
            triangulation_s: times[0],
            geometry_s: times[1],
        }
    }

    /// The unit and throat figures of the network, reduced over ranks.
    fn network_stats(&mut self, comm: &Comm) {
        let a = &self.assembly;
        let own = &a.units[..a.owned_units];
        let mut counts = [own.iter().filter(|u| u.cells > 1).count() as u64, self.capped as u64];
        comm.sum_u64_in_place(&mut counts);
        let mut vol = [ExactSum::new()];
        for u in own {
            vol[0].add(u.volume);
        }
        comm.sum_exact(&mut vol);
        let (units, throats) = (a.total_units as usize, a.total_throats as usize);
        let st = &mut self.assembly.stats;
        st.units = units;
        st.throats = throats;
        st.merged_units = counts[0] as usize;
        st.capped_throats = counts[1] as usize;
        st.network_void_volume = vol[0].value();
    }

    /// Moves the points to the grains' current positions and radii (`owned`, this rank's grains,
    /// ids as at the build) and the walls to `walls` (user coordinates, put in the build's frame),
    /// and recomputes cell, unit and throat geometry on the kept topology. Returns `Ok(Some(why))`,
    /// changing nothing the flow reads, when the topology no longer holds and must be rebuilt: also
    /// when the cells' cross-checks fail on it (a kept topology that is non-regular within the
    /// tolerance can miss a lens that a rebuild has). The units' cross-check failing is an error.
    /// Collective.
    pub fn update_geometry(&mut self, owned: &[GrainPoint], walls: &WallPlanes, comm: &Comm) -> Result<Option<Stale>, PoreError> {
        let t0 = std::time::Instant::now();
        let (owned, walls) = (&self.frame.grains(owned), &self.frame.walls(walls));
        let ids = self.assembly.ids;
        let all = with_halo_grains(owned, &self.slabs, self.halo_width, comm);
        let at: FxHashMap<u64, usize> = all.iter().enumerate().map(|(k, g)| (g.id, k)).collect();
        let ps = &self.points;
        let mut lost = u64::MAX;
        let mut pos = Vec::with_capacity(ps.gid.len());
        let mut weight = Vec::with_capacity(ps.gid.len());
        let mut radius = Vec::with_capacity(ps.gid.len());
        for &gid in &ps.gid {
            match ids.grain_of(gid) {
                None => {
                    pos.push(ids.place(gid, [0.0; 3], walls));
                    weight.push(0.0);
                    radius.push(0.0);
                }
                Some(g) => match at.get(&g) {
                    Some(&k) => {
                        let gr = &all[k];
                        pos.push(ids.place(gid, gr.pos, walls));
                        weight.push(gr.radius * gr.radius);
                        radius.push(if gid == g { gr.radius } else { 0.0 });
                    }
                    None => {
                        lost = lost.min(g);
                        pos.push([0.0; 3]);
                        weight.push(0.0);
                        radius.push(0.0);
                    }
                },
            }
        }
        let mut flag = [lost];
        flag[0] = comm.min_u64(flag[0]);
        if flag[0] != u64::MAX {
            return Ok(Some(Stale::GrainLost(flag[0])));
        }
        let mut moved = self.tri.clone();
        moved.update_points(&pos, &weight)?;
        let owned_handles: rustc_hash::FxHashSet<u32> = self.cells[self.owned_cells.clone()].iter().map(|c| c.handle).collect();
        let st = moved.staleness_where(self.settings.regularity_tolerance, |h| owned_handles.contains(&h));
        self.last_staleness = st;
        let mut bad = [st.inverted as u64, st.beyond_tolerance as u64, st.non_regular as u64];
        comm.sum_u64_in_place(&mut bad);
        if bad[0] > 0 {
            return Ok(Some(Stale::Inverted(bad[0] as usize)));
        }
        if bad[1] > 0 {
            return Ok(Some(Stale::NonRegular(bad[1] as usize)));
        }
        self.kept_ties = bad[2];
        let points = PointSet { gid: ps.gid.clone(), pos, radius, weight };
        let axis = self.slabs.axis;
        let me = comm.rank();
        let h = (axis, self.slabs.lo(me) - self.halo_width, self.slabs.hi(me) + self.halo_width);
        let caps = CapShares::of(&moved, &points, walls, ids);
        let (recs, certified) = cells::cell_records(&points, walls, ids, &self.cells, &caps, &self.settings, h);
        let mut bad = [certified.iter().filter(|&&c| !c).count() as u64];
        comm.sum_u64_in_place(&mut bad);
        if bad[0] > 0 {
            return Ok(Some(Stale::Uncertified(bad[0] as usize)));
        }
        let hidden = hidden_owned_grains(&moved, &points, &self.slabs, me, comm);
        let range = self.owned_cells.clone();
        let mut checks = check::gather_cells(walls, &recs[range.clone()], owned.len(), &all, hidden, comm);
        if checks.verify_cells(check::TOLERANCE).is_err() {
            return Ok(Some(Stale::CrossCheck(checks.max_difference())));
        }
        self.tri = moved;
        self.points = points;
        self.recs = recs;
        self.assemble(comm)?;
        let a = &self.assembly;
        checks.add_units(&self.recs[range.clone()], &self.unit_of[range], &a.units[..a.owned_units], comm);
        self.assembly.checks = checks;
        checks.verify_units(check::TOLERANCE)?;
        self.assembly.local.geometry_s = t0.elapsed().as_secs_f64();
        Ok(None)
    }

    /// The geometry of the cells this rank keeps, in global cell order.
    pub fn kept_cells(&self) -> &[CellRec] {
        &self.recs
    }

    /// The cells of the units this rank owns, each once with its unit's global id, in global cell
    /// order (the cells of a unit may lie in a neighbour's slab; the rank keeps them all).
    pub fn cells_of_owned_units(&self) -> impl Iterator<Item = (&CellRec, u64)> + '_ {
        self.recs.iter().zip(&self.unit_of).filter(|(_, u)| self.owned_units.contains(u)).map(|(c, &u)| (c, u))
    }
}

/// The cell-level figures of the network from each rank's own cells and whether each is in the
/// network (collective; volumes summed exactly, so independent of the rank count).
pub(crate) fn cell_stats(own: &[CellRec], in_net: &[bool], walls: &WallPlanes, rounds: usize, merge_s: f64, comm: &Comm) -> AssemblyStats {
    let mut counts = [own.len() as u64, in_net.iter().filter(|&&b| b).count() as u64, own.iter().filter(|r| r.void_volume <= 0.0).count() as u64];
    comm.sum_u64_in_place(&mut counts);
    let mut vol = [ExactSum::new(), ExactSum::new()];
    for r in own {
        vol[0].add(r.tet_volume);
        vol[1].add(r.void_volume);
    }
    comm.sum_exact(&mut vol);
    let mut t = [merge_s];
    comm.max_in_place(&mut t);
    AssemblyStats {
        cells: counts[0] as usize,
        network_cells: counts[1] as usize,
        non_positive_cells: counts[2] as usize,
        box_volume: walls.volume(),
        tet_volume: vol[0].value(),
        void_volume: vol[1].value(),
        merge_rounds: rounds,
        merge_s: t[0],
        ..Default::default()
    }
}

/// Builds the assembly of the grains each rank owns; see [`PoreState::build`]. Collective.
pub fn build(owned: &[GrainPoint], walls: &WallPlanes, slabs: &Slabs, s: &PoresSection, comm: &Comm) -> Result<Assembly, PoreError> {
    Ok(PoreState::build(owned, walls, slabs, s, comm)?.assembly)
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
