//! Per-rank stage of the assembly: the weighted point set (grains and wall vertices), its regular
//! triangulation, and the geometry of every cell this rank owns.
//!
//! **Walls.** The six box walls are made part of the triangulation by *wall vertices* lying exactly
//! on the wall planes: the eight box corners, the projection onto a wall of every grain of the
//! outermost layer facing it (its gap to the wall exceeds the smallest grain-wall gap of the packing
//! by less than `wall_gap_fraction` x R; for a compacted packing the smallest gap is a contact, and
//! for a bed under a distant wall, such as a free top, the top layer is still projected), and for a
//! grain near two walls its projection onto their common edge. The hull of the point set is then the box itself, so the cells tile the
//! box exactly and the void between the outermost grains and a wall is part of the network. A wall
//! vertex has no solid (radius 0 in the geometry); for the combinatorics it carries the weight R^2
//! of the grain it was projected from, so that the grain, which touches the wall, does not hide it
//! (a zero weight would be hidden by any grain overlapping the wall). Corners have weight 0.
//!
//! **Void volume of a cell**, exact in sum: V_tet - sum_k Omega_k R_k^3 / 3 over its grain
//! vertices, plus for every edge between two overlapping grains the lens volume times
//! theta_edge / (2 pi) (the lens, counted once by each grain's sector, is rotationally symmetric
//! about that edge, so the cells around the edge share it by dihedral angle), plus for a grain that
//! crosses a wall its cap beyond the wall, shared among the grain's cells that have a vertex on that
//! wall in proportion to the grain's solid angle in them. Summed over all cells this is the box
//! volume minus the volume of the union of the spheres inside the box, provided no point lies in
//! three spheres (pairwise lenses) and no lens crosses a wall; per cell it is exact when no sphere
//! reaches the face opposite its centre.
//!
//! **Distribution.** A cell belongs to the rank whose slab contains the mean of its vertices' slab
//! coordinates (summed in global-id order, so every rank computes the same bits). Each rank
//! triangulates its grains plus the grains within a halo of its slab, sorted by global id (which fixes
//! the symbolic perturbation, so that degenerate ties resolve the same way on every rank), and
//! certifies every cell it owns: the cell's orthosphere (power centre, power radius) must not reach
//! beyond the halo, so no grain outside the halo could conflict with it. A failed certification is
//! an error naming the halo width, never a wrong mesh.

use super::geom;
use crate::case::{PoresSection, ThroatRadiusModel};
use crate::dem::{WallMask, WallPlanes};
use crate::tri::Triangulation;
use nalgebra::Vector3;

/// Number of f64 in one packed cell record.
pub const REC_LEN: usize = 34;

/// Global-id layout of the points: grains keep their ids (< base); then the 8 corners, then the
/// face vertices (6 blocks of `base`), then the edge vertices (12 blocks of `base`).
#[derive(Debug, Clone, Copy, Default)]
pub struct IdSpace {
    /// One more than the largest grain id.
    pub base: u64,
}

/// What a point is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PointKind {
    Grain,
    Corner(u8),
    /// On wall 0..6 (x_min, x_max, y_min, y_max, z_min, z_max).
    Face(u8),
    /// On box edge 0..12 (see [`EDGES`]).
    Edge(u8),
}

/// The 12 box edges as pairs of walls.
pub const EDGES: [(u8, u8); 12] = [(0, 2), (0, 3), (1, 2), (1, 3), (0, 4), (0, 5), (1, 4), (1, 5), (2, 4), (2, 5), (3, 4), (3, 5)];

impl IdSpace {
    pub fn corner(&self, k: u8) -> u64 {
        self.base + k as u64
    }
    pub fn face(&self, wall: u8, grain: u64) -> u64 {
        self.base + 8 + wall as u64 * self.base + grain
    }
    pub fn edge(&self, e: u8, grain: u64) -> u64 {
        self.base + 8 + 6 * self.base + e as u64 * self.base + grain
    }
    pub fn kind(&self, gid: u64) -> PointKind {
        if gid < self.base {
            PointKind::Grain
        } else if gid < self.base + 8 {
            PointKind::Corner((gid - self.base) as u8)
        } else if gid < self.base + 8 + 6 * self.base {
            PointKind::Face(((gid - self.base - 8) / self.base) as u8)
        } else {
            PointKind::Edge(((gid - self.base - 8 - 6 * self.base) / self.base) as u8)
        }
    }
    /// The walls a point lies on.
    pub fn walls_of(&self, gid: u64) -> WallMask {
        WallMask::from_bits(match self.kind(gid) {
            PointKind::Grain => 0,
            PointKind::Corner(k) => (1 << (k & 1)) | (1 << (2 + ((k >> 1) & 1))) | (1 << (4 + ((k >> 2) & 1))),
            PointKind::Face(w) => 1 << w,
            PointKind::Edge(e) => (1 << EDGES[e as usize].0) | (1 << EDGES[e as usize].1),
        })
    }

    /// The grain a point stands for: the grain itself, or the grain a face or edge vertex is the
    /// projection of; `None` for a box corner.
    pub fn grain_of(&self, gid: u64) -> Option<u64> {
        let b = self.base;
        match self.kind(gid) {
            PointKind::Grain => Some(gid),
            PointKind::Corner(_) => None,
            PointKind::Face(w) => Some(gid - b - 8 - w as u64 * b),
            PointKind::Edge(e) => Some(gid - b - 8 - 6 * b - e as u64 * b),
        }
    }

    /// Position \[m\] of point `gid` when its grain ([`IdSpace::grain_of`]) is at `grain` \[m\] and the
    /// walls at `walls`: the grain centre, its projection on a wall or on a box edge, or a corner.
    pub fn place(&self, gid: u64, grain: [f64; 3], walls: &WallPlanes) -> [f64; 3] {
        let mut p = grain;
        match self.kind(gid) {
            PointKind::Grain => {}
            PointKind::Corner(k) => {
                p = [walls[(k & 1) as usize], walls[2 + ((k >> 1) & 1) as usize], walls[4 + ((k >> 2) & 1) as usize]];
            }
            PointKind::Face(w) => p[w as usize / 2] = walls[w as usize],
            PointKind::Edge(e) => {
                let (a, b) = EDGES[e as usize];
                p[a as usize / 2] = walls[a as usize];
                p[b as usize / 2] = walls[b as usize];
            }
        }
        p
    }

    /// Walls a cell with vertices `key` (global ids) has a vertex on.
    pub fn cell_walls(&self, key: &[u64; 4]) -> WallMask {
        key.iter().fold(WallMask::NONE, |m, &g| m | self.walls_of(g))
    }

    /// Walls all three vertices of a facet lie on (the facet lies in such a wall's plane).
    pub fn facet_walls(&self, facet: &[u64; 3]) -> WallMask {
        facet.iter().fold(WallMask::ALL, |m, &g| m & self.walls_of(g))
    }
}

/// The weighted points of one rank, sorted by global id.
#[derive(Debug, Clone, Default)]
pub struct PointSet {
    pub gid: Vec<u64>,
    pub pos: Vec<[f64; 3]>,
    /// Sphere radius \[m\]; 0 for wall vertices.
    pub radius: Vec<f64>,
    /// Triangulation weight [m^2].
    pub weight: Vec<f64>,
}

/// A grain as the assembly sees it: global id, centre \[m\], radius \[m\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GrainPoint {
    pub id: u64,
    pub pos: [f64; 3],
    pub radius: f64,
}

/// Builds the point set of `grains` (owned and halo) inside the box `walls` (positions of x_min,
/// x_max, ..., z_max \[m\]); corners only where `keep_corner` says so.
/// `min_gap[w]` is the smallest gap between a grain surface and wall w over the whole packing \[m\]
/// (see [`min_wall_gaps`]).
pub fn point_set(
    grains: &[GrainPoint],
    walls: &WallPlanes,
    min_gap: &[f64; 6],
    ids: IdSpace,
    gap_fraction: f64,
    keep_corner: impl Fn(&[f64; 3]) -> bool,
) -> PointSet {
    let mut pts: Vec<(u64, [f64; 3], f64, f64)> = Vec::with_capacity(grains.len() * 2 + 8);
    for k in 0..8u8 {
        let c = ids.place(ids.corner(k), [0.0; 3], walls);
        if keep_corner(&c) {
            pts.push((ids.corner(k), c, 0.0, 0.0));
        }
    }
    for g in grains {
        let r = g.radius;
        let near = |w: usize| walls.inner_distance(w, &g.pos) - r - min_gap[w].max(0.0) < gap_fraction * r;
        pts.push((g.id, g.pos, r, r * r));
        for w in 0..6 {
            if near(w) {
                let id = ids.face(w as u8, g.id);
                pts.push((id, ids.place(id, g.pos, walls), 0.0, r * r));
            }
        }
        for (e, &(a, b)) in EDGES.iter().enumerate() {
            if near(a as usize) && near(b as usize) {
                let id = ids.edge(e as u8, g.id);
                pts.push((id, ids.place(id, g.pos, walls), 0.0, r * r));
            }
        }
    }
    pts.sort_unstable_by_key(|p| p.0);
    pts.dedup_by_key(|p| p.0);
    cap_wall_weights(&mut pts, grains);
    PointSet {
        gid: pts.iter().map(|p| p.0).collect(),
        pos: pts.iter().map(|p| p.1).collect(),
        radius: pts.iter().map(|p| p.2).collect(),
        weight: pts.iter().map(|p| p.3).collect(),
    }
}

/// Caps the weight of every wall vertex so that it hides no grain: grain i keeps its centre in its
/// own power cell against wall vertex p when w_p < |x_i - p|^2 + R_i^2, which R_g^2 (the weight of
/// the grain g it was projected from) meets whenever the grains are equal, but not for a small
/// grain beside the wall under a large grain's projection (a polydisperse bed). Only grains within
/// R_g of p can bind, found on a grid of cells one largest radius wide; with equal grains no weight
/// changes.
fn cap_wall_weights(pts: &mut [(u64, [f64; 3], f64, f64)], grains: &[GrainPoint]) {
    let r_max = grains.iter().map(|g| g.radius).fold(0.0, f64::max);
    if !(r_max > 0.0 && r_max.is_finite()) {
        return;
    }
    let key = |p: &[f64; 3]| p.map(|x| (x / r_max).floor() as i64);
    let mut grid: rustc_hash::FxHashMap<[i64; 3], Vec<u32>> = rustc_hash::FxHashMap::default();
    for (j, g) in grains.iter().enumerate() {
        grid.entry(key(&g.pos)).or_default().push(j as u32);
    }
    for p in pts.iter_mut().filter(|p| p.2 == 0.0 && p.3 > 0.0) {
        let k = key(&p.1);
        let mut cap = f64::INFINITY;
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    for &j in grid.get(&[k[0] + dx, k[1] + dy, k[2] + dz]).map_or(&[][..], |v| &v[..]) {
                        let g = &grains[j as usize];
                        let d2 = (0..3).map(|a| (g.pos[a] - p.1[a]).powi(2)).sum::<f64>();
                        cap = cap.min(d2 + g.radius * g.radius);
                    }
                }
            }
        }
        // The grain it came from bounds it by R_g^2 + h_g^2 > R_g^2: no change for it alone.
        p.3 = p.3.min(cap * (1.0 - 1e-9));
    }
}

/// Smallest gap between a grain surface and each wall (x_min, ..., z_max) among `grains` \[m\];
/// negative when a grain overlaps the wall, +inf without grains. Reduce with a minimum over ranks.
pub fn min_wall_gaps(grains: &[GrainPoint], walls: &WallPlanes) -> [f64; 6] {
    let mut g = [f64::INFINITY; 6];
    for p in grains {
        for (w, gw) in g.iter_mut().enumerate() {
            *gw = gw.min(walls.inner_distance(w, &p.pos) - p.radius);
        }
    }
    g
}

/// Geometry of one cell, in the canonical vertex order (ascending global id).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct CellRec {
    /// Vertex global ids, ascending.
    pub key: [u64; 4],
    /// Mean slab-axis coordinate of the vertices (ownership and ordering) \[m\].
    pub refc: f64,
    /// Tetrahedron volume [m^3].
    pub tet_volume: f64,
    /// Void volume (see the module doc) [m^3].
    pub void_volume: f64,
    /// Power centre \[m\] (the centroid if the cell is flat).
    pub centre: [f64; 3],
    /// Solid angle at each vertex \[sr\].
    pub omega: [f64; 4],
    /// Radius of each vertex \[m\] (0 for wall vertices).
    pub radius: [f64; 4],
    /// Per facet (opposite vertex i): throat radius \[m\].
    pub throat_radius: [f64; 4],
    /// Per facet: fluid area [m^2].
    pub fluid_area: [f64; 4],
    /// Per facet: signed void volume of the pyramid from the facet to this cell's power centre [m^3].
    pub half_void: [f64; 4],
    /// Per facet: signed solid surface inside that pyramid [m^2].
    pub half_surface: [f64; 4],
}

impl CellRec {
    pub fn pack(&self, out: &mut Vec<f64>) {
        out.extend(self.key.iter().map(|&k| k as f64));
        out.extend([self.refc, self.tet_volume, self.void_volume]);
        out.extend(self.centre);
        for a in [&self.omega, &self.radius, &self.throat_radius, &self.fluid_area, &self.half_void, &self.half_surface] {
            out.extend(a.iter());
        }
    }

    pub fn unpack(r: &[f64]) -> Self {
        let a4 = |o: usize| [r[o], r[o + 1], r[o + 2], r[o + 3]];
        Self {
            key: [r[0] as u64, r[1] as u64, r[2] as u64, r[3] as u64],
            refc: r[4],
            tet_volume: r[5],
            void_volume: r[6],
            centre: [r[7], r[8], r[9]],
            omega: a4(10),
            radius: a4(14),
            throat_radius: a4(18),
            fluid_area: a4(22),
            half_void: a4(26),
            half_surface: a4(30),
        }
    }
}

/// Counters of the local stage.
#[derive(Debug, Clone, Copy, Default)]
pub struct LocalStats {
    pub points: usize,
    pub wall_points: usize,
    pub hidden_grains: usize,
    pub local_cells: usize,
    pub owned_cells: usize,
    pub uncertified: usize,
    pub triangulation_s: f64,
    pub geometry_s: f64,
}

fn v3(p: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(p[0], p[1], p[2])
}

/// A cell of a rank's triangulation that the rank keeps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalCell {
    /// Handle in the triangulation.
    pub handle: u32,
    /// Vertices in canonical order: local point indices, ascending global id.
    pub verts: [u32; 4],
    /// Slab coordinate: the mean of the vertices' coordinates along the slab axis \[m\].
    pub refc: f64,
}

/// The regular triangulation of a point set. The points are sorted by global id, which fixes the
/// symbolic perturbation, so that every rank resolves degenerate ties alike (docs/method.md §3.2).
pub fn triangulate(ps: &PointSet) -> Result<Triangulation, crate::tri::TriError> {
    Triangulation::build(&ps.pos, &ps.weight, 0x5eed)
}

/// The finite cells of `tri` whose slab coordinate along `axis` satisfies `keep`, in global cell
/// order: by slab coordinate, then by vertex global ids. The slab coordinate is summed in canonical
/// vertex order, so every rank computes the same bits for the same cell.
pub fn select_cells(tri: &Triangulation, ps: &PointSet, axis: usize, keep: impl Fn(f64) -> bool) -> Vec<LocalCell> {
    let mut out: Vec<LocalCell> = tri
        .finite_cells()
        .filter_map(|c| {
            let v = tri.sorted_cell(c);
            let x = |k: usize| ps.pos[v[k] as usize][axis];
            let refc = ((x(0) + x(1)) + (x(2) + x(3))) * 0.25;
            keep(refc).then_some(LocalCell { handle: c, verts: v, refc })
        })
        .collect();
    // Local indices ascend with global ids, so comparing them compares the keys.
    out.sort_by(|a, b| a.refc.total_cmp(&b.refc).then(a.verts.cmp(&b.verts)));
    out
}

/// Volume of grain point `i` beyond wall `w` [m^3] (0 for a wall vertex).
fn cap_of(ps: &PointSet, walls: &WallPlanes, i: usize, w: usize) -> f64 {
    geom::sphere_plane_overlap(ps.radius[i], walls.inner_distance(w, &ps.pos[i]))
}

/// The wall caps a cell shares: (canonical vertex k, wall, cap volume) for each grain vertex that
/// crosses a wall the cell has a vertex on.
fn caps_in(ps: &PointSet, walls: &WallPlanes, v: &[u32; 4], wall_mask: WallMask) -> Vec<(usize, u8, f64)> {
    let mut out = Vec::new();
    if wall_mask.is_empty() {
        return out;
    }
    for (k, &vk) in v.iter().enumerate() {
        let i = vk as usize;
        if ps.radius[i] == 0.0 {
            continue;
        }
        for w in wall_mask.iter() {
            let cap = cap_of(ps, walls, i, w);
            if cap > 0.0 {
                out.push((k, w as u8, cap));
            }
        }
    }
    out
}

/// How the wall caps are shared (docs/method.md §4.3): for each grain vertex that crosses a wall,
/// its total solid angle in the cells of the triangulation that have a vertex on that wall. The
/// totals are exact sums, so they do not depend on the order of the cells, which differs between
/// the triangulations of different ranks.
#[derive(Debug, Clone, Default)]
pub struct CapShares(rustc_hash::FxHashMap<(u32, u8), f64>);

impl CapShares {
    /// The shares of every finite cell of `tri` (the points' stars must be complete for the grains
    /// whose cells are kept: the halo guarantees it).
    pub fn of(tri: &Triangulation, ps: &PointSet, walls: &WallPlanes, ids: IdSpace) -> Self {
        let mut sums: rustc_hash::FxHashMap<(u32, u8), crate::par::ExactSum> = Default::default();
        for c in tri.finite_cells() {
            let v = tri.sorted_cell(c);
            let mask = ids.cell_walls(&v.map(|i| ps.gid[i as usize]));
            let caps = caps_in(ps, walls, &v, mask);
            if caps.is_empty() {
                continue;
            }
            let om = geom::solid_angles(&v.map(|i| v3(&ps.pos[i as usize])));
            for (k, w, _) in caps {
                sums.entry((v[k], w)).or_default().add(om[k]);
            }
        }
        Self(sums.into_iter().map(|(k, s)| (k, s.value())).collect())
    }
}

/// The geometry of the cells `sel` of a rank's point set `ps` in the box `walls`
/// (docs/method.md §4), and for each whether it is certified: a cell whose orthosphere (power
/// centre, power radius) reaches beyond the halo `halo` = (axis, lower, upper bound of the
/// triangulated region) could conflict with a point outside the halo, so it may not be a cell of
/// the whole packing's triangulation.
pub fn cell_records(
    ps: &PointSet,
    walls: &WallPlanes,
    ids: IdSpace,
    sel: &[LocalCell],
    caps: &CapShares,
    settings: &PoresSection,
    halo: (usize, f64, f64),
) -> (Vec<CellRec>, Vec<bool>) {
    let (axis, h_lo, h_hi) = halo;
    let wmax = ps.weight.iter().copied().fold(0.0, f64::max);
    let mut certified = Vec::with_capacity(sel.len());
    let recs = sel
        .iter()
        .map(|lc| {
            let v = lc.verts;
            let x = v.map(|i| v3(&ps.pos[i as usize]));
            let r = v.map(|i| ps.radius[i as usize]);
            let w = v.map(|i| ps.weight[i as usize]);
            let key = v.map(|i| ps.gid[i as usize]);
            let om = geom::solid_angles(&x);
            let tet = geom::tet_volume_signed(&x[0], &x[1], &x[2], &x[3]).abs();
            let pc = geom::power_centre(&x, &w);
            certified.push(match pc {
                Some(p) => {
                    let rho2 = (p - x[0]).norm_squared() - w[0];
                    let d = (p[axis] - h_lo).min(h_hi - p[axis]);
                    d >= 0.0 && d * d - wmax >= rho2
                }
                None => !(h_lo.is_finite() || h_hi.is_finite()),
            });
            let centre = pc.unwrap_or((x[0] + x[1] + x[2] + x[3]) * 0.25);
            let mut void = super::rates::cell_void_with(&x, &r, &om, &geom::dihedral_angles(&x));
            for (k, wl, cap) in caps_in(ps, walls, &v, ids.cell_walls(&key)) {
                let tot = caps.0.get(&(v[k], wl)).copied().unwrap_or(0.0);
                if tot > 0.0 {
                    void += cap * om[k] / tot;
                }
            }
            let mut throat_radius = [0.0; 4];
            let mut fluid_area = [0.0; 4];
            let mut half_void = [0.0; 4];
            let mut half_surface = [0.0; 4];
            for i in 0..4 {
                let f: Vec<usize> = (0..4).filter(|&k| k != i).collect();
                let fx = [x[f[0]], x[f[1]], x[f[2]]];
                let fr = [r[f[0]], r[f[1]], r[f[2]]];
                throat_radius[i] = match settings.throat_radius {
                    ThroatRadiusModel::Inscribed => geom::inscribed_throat_radius(&fx, &fr),
                    ThroatRadiusModel::MayerStowePrincen => geom::msp_throat_radius(&fx, &fr),
                };
                fluid_area[i] = geom::facet_fluid_area(&fx, &fr);
                let side = geom::tet_volume_signed(&fx[0], &fx[1], &fx[2], &x[i]).signum();
                let h = geom::half_pyramid(&fx, &fr, &centre, side);
                half_void[i] = h.void_volume;
                half_surface[i] = h.solid_surface;
            }
            CellRec {
                key,
                refc: lc.refc,
                tet_volume: tet,
                void_volume: void,
                centre: [centre[0], centre[1], centre[2]],
                omega: om,
                radius: r,
                throat_radius,
                fluid_area,
                half_void,
                half_surface,
            }
        })
        .collect();
    (recs, certified)
}
