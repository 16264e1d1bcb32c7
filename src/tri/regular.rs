//! The incremental regular triangulation (see the module doc of [`crate::tri`]).
//!
//! Cells are stored as four vertex indices and four neighbour cells; neighbour `i` is across the
//! facet opposite vertex `i`. A finite cell is positively oriented: `orient_3d(v0, v1, v2, v3) > 0`.
//! An infinite cell has [`INF`] at one position and is oriented so that putting a point beyond its
//! hull facet in that position gives a positive orientation.

use super::filter;
use geogram_predicates as gp;
use std::sync::Once;
use thiserror::Error;

/// The infinite vertex.
pub const INF: u32 = u32::MAX;
/// No cell (a hidden or not yet inserted vertex) / no vertex.
pub const NONE: u32 = u32::MAX - 1;

/// Largest |coordinate| \[m\] of a point. The exact predicates (Geogram PSM, expansion arithmetic)
/// multiply up to three coordinate differences and one difference of lifted coordinates
/// h = |x|^2 - w, of order |x|^5: beyond about 1e61 the products overflow and the signs are wrong
/// without a word, and beyond 1.3e154 h itself is infinite and `side4h_3d_exact_SOS` fails its
/// `Delta4_sign != ZERO` assertion, which aborts the process (found by `tests/fuzz_cases.rs`: a
/// packing with a grain at z = -1e200 or -1e300). 1e50 keeps every product below 1e252.
pub const MAX_COORDINATE: f64 = 1e50;
/// Largest |weight| \[m^2\] of a point (R^2 of a sphere), for the same reason.
pub const MAX_WEIGHT: f64 = 1e100;

static INIT: Once = Once::new();

pub(super) fn init_predicates() {
    INIT.call_once(gp::initialize);
}

#[derive(Debug, Clone, Copy, Error, PartialEq)]
pub enum TriError {
    #[error("triangulation needs at least 4 points that are not coplanar (got {points} points)")]
    Degenerate { points: usize },
    #[error("weights and points differ in length ({weights} weights, {points} points)")]
    Length { points: usize, weights: usize },
    #[error("point {index} is not finite")]
    NonFinite { index: usize },
    #[error(
        "point {index} is out of the range of the exact predicates: |coordinate| = {coordinate:e} m (at most \
         {MAX_COORDINATE:e}), weight = {weight:e} m^2 (at most {MAX_WEIGHT:e})"
    )]
    OutOfRange { index: usize, coordinate: f64, weight: f64 },
}

/// The first point that is not finite or out of the predicates' range.
fn check_points(points: &[[f64; 3]], weights: &[f64]) -> Result<(), TriError> {
    for (index, (p, &w)) in points.iter().zip(weights).enumerate() {
        if !(p.iter().all(|x| x.is_finite()) && w.is_finite()) {
            return Err(TriError::NonFinite { index });
        }
        let coordinate = p.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if coordinate > MAX_COORDINATE || w.abs() > MAX_WEIGHT {
            return Err(TriError::OutOfRange { index, coordinate, weight: w });
        }
    }
    Ok(())
}

/// What [`Triangulation::check_invariants`] counted; all error counts are zero for a valid
/// regular triangulation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Invariants {
    pub finite_cells: usize,
    pub infinite_cells: usize,
    pub vertices: usize,
    pub hidden: usize,
    /// Finite cells with orient_3d <= 0.
    pub bad_orientation: usize,
    /// Neighbour links that are not mirrored or whose shared facets differ.
    pub bad_adjacency: usize,
    /// Facets whose opposite vertex is in conflict with the cell on the other side.
    pub non_regular: usize,
    /// Vertices whose recorded incident cell is dead or does not contain them.
    pub bad_vertex_links: usize,
}

impl Invariants {
    pub fn ok(&self) -> bool {
        self.bad_orientation == 0 && self.bad_adjacency == 0 && self.non_regular == 0 && self.bad_vertex_links == 0
    }
}

/// A 3-D regular triangulation of weighted points (topology and the predicates' inputs only).
#[derive(Debug, Clone)]
pub struct Triangulation {
    /// Point coordinates \[m\] and lifted height |x|^2 - w \[m^2\] side by side (one cache line
    /// per point for the predicates), in the caller's order (which fixes the symbolic perturbation).
    ph: Vec<[f64; 4]>,
    /// Cells: vertices and neighbours together (half a cache line per cell for the walks).
    cl: Vec<Cell>,
    alive: Vec<bool>,
    free: Vec<u32>,
    /// One live cell incident to each vertex, or NONE when the point is hidden.
    vcell: Vec<u32>,
    // Scratch for insertion.
    stamp: Vec<u32>,
    conflict: Vec<bool>,
    gen: u32,
    rng: u64,
    last: u32,
    stack: Vec<u32>,
    dead: Vec<u32>,
    bnd: Vec<(u32, u32)>,
    links: EdgeTable,
    made: Vec<u32>,
    /// New cells of the cavity: vertices, outside neighbour, position of p, mirror index.
    news: Vec<([u32; 4], u32, u32, usize)>,
    /// Vertices of the deleted cells.
    old: Vec<u32>,
}

/// A cell: vertex i is `v[i]`; neighbour `n[i]` is across the facet opposite it.
#[derive(Debug, Clone, Copy)]
struct Cell {
    v: [u32; 4],
    n: [u32; 4],
}

/// A point and its lifted height |x|^2 - w \[m^2\].
fn lifted(p: &[f64; 3], w: f64) -> [f64; 4] {
    [p[0], p[1], p[2], p[0] * p[0] + p[1] * p[1] + p[2] * p[2] - w]
}

/// The new cells' facets around the cavity, matched by their edge on the cavity boundary: an
/// open-addressing hash table that is emptied in O(1) per insertion by a generation stamp.
#[derive(Debug, Clone, Default)]
struct EdgeTable {
    slots: Vec<(u64, u32, u32, u32)>,
    gen: u32,
    unpaired: usize,
}

impl EdgeTable {
    /// Empties the table for an insertion that names `entries` edges (each twice).
    fn start(&mut self, entries: usize) {
        let want = (2 * entries).next_power_of_two().max(64);
        if self.slots.len() < want {
            self.slots = vec![(0, 0, 0, 0); want];
            self.gen = 0;
        }
        self.gen = self.gen.wrapping_add(1);
        if self.gen == 0 {
            self.slots.iter_mut().for_each(|s| s.3 = 0);
            self.gen = 1;
        }
        self.unpaired = 0;
    }

    /// Records that facet `k` of cell `c` is across edge `key`; returns the facet named before
    /// for the same edge, if any.
    fn pair(&mut self, key: u64, c: u32, k: u32) -> Option<(u32, u32)> {
        let mask = self.slots.len() - 1;
        let mut h = (key.wrapping_mul(0x9e37_79b9_7f4a_7c15) >> 40) as usize & mask;
        loop {
            let s = &mut self.slots[h];
            if s.3 != self.gen {
                *s = (key, c, k, self.gen);
                self.unpaired += 1;
                return None;
            }
            if s.0 == key {
                self.unpaired -= 1;
                return Some((s.1, s.2));
            }
            h = (h + 1) & mask;
        }
    }
}

#[inline]
fn edge_key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

impl Triangulation {
    /// Builds the regular triangulation of `points` with `weights` [m^2] (R^2 for a sphere of
    /// radius R; zero weights give the Delaunay triangulation), inserting in [`super::brio_order`]
    /// with `seed`. The result does not depend on the seed, only the time it takes.
    pub fn build(points: &[[f64; 3]], weights: &[f64], seed: u64) -> Result<Self, TriError> {
        let order = super::brio_order(points, seed);
        Self::build_in_order(points, weights, &order)
    }

    /// Builds by inserting the points in the given `order` (a permutation of 0..n).
    pub fn build_in_order(points: &[[f64; 3]], weights: &[f64], order: &[u32]) -> Result<Self, TriError> {
        init_predicates();
        let n = points.len();
        if weights.len() != n {
            return Err(TriError::Length { points: n, weights: weights.len() });
        }
        check_points(points, weights)?;
        let ph = points.iter().zip(weights).map(|(p, &w)| lifted(p, w)).collect();
        let cap = 7 * n + 16;
        let mut t = Self {
            ph,
            cl: Vec::with_capacity(cap),
            alive: Vec::with_capacity(cap),
            free: Vec::new(),
            vcell: vec![NONE; n],
            stamp: Vec::with_capacity(cap),
            conflict: Vec::with_capacity(cap),
            gen: 0,
            rng: 0x9e37_79b9_7f4a_7c15,
            last: 0,
            stack: Vec::new(),
            dead: Vec::new(),
            bnd: Vec::new(),
            links: EdgeTable::default(),
            made: Vec::new(),
            news: Vec::new(),
            old: Vec::new(),
        };
        let first = t.initial_simplex(order)?;
        for &p in order {
            if !first.contains(&p) {
                t.insert(p);
            }
        }
        Ok(t)
    }

    /// Number of input points.
    pub fn num_points(&self) -> usize {
        self.ph.len()
    }

    /// Coordinates of point `i` \[m\].
    pub fn point(&self, i: u32) -> &[f64; 3] {
        self.pt(i)
    }

    #[inline(always)]
    fn pt(&self, i: u32) -> &[f64; 3] {
        let p = &self.ph[i as usize];
        <&[f64; 3]>::try_from(&p[..3]).unwrap_or(&[f64::NAN; 3])
    }

    /// Whether point `i` is a vertex (not hidden by its neighbours' weights, not a duplicate).
    pub fn is_vertex(&self, i: u32) -> bool {
        self.vcell[i as usize] != NONE
    }

    /// Number of hidden points.
    pub fn num_hidden(&self) -> usize {
        self.vcell.iter().filter(|&&c| c == NONE).count()
    }

    /// Number of cell slots (live or free); cell ids are below this.
    pub fn num_slots(&self) -> usize {
        self.cl.len()
    }

    pub fn is_alive(&self, c: u32) -> bool {
        self.alive[c as usize]
    }

    /// Vertices of cell `c` (may contain [`INF`]).
    pub fn cell(&self, c: u32) -> [u32; 4] {
        self.cl[c as usize].v
    }

    /// Vertices of cell `c` in ascending order (a key that does not depend on orientation or storage).
    pub fn sorted_cell(&self, c: u32) -> [u32; 4] {
        let mut v = self.cl[c as usize].v;
        v.sort_unstable();
        v
    }

    /// Every live finite cell as its sorted vertices, in ascending order: the triangulation as a
    /// set, for comparing triangulations.
    pub fn canonical_cells(&self) -> Vec<[u32; 4]> {
        let mut c: Vec<[u32; 4]> = self.finite_cells().map(|c| self.sorted_cell(c)).collect();
        c.sort_unstable();
        c
    }

    /// Neighbours of cell `c`; neighbour i is across the facet opposite vertex i.
    pub fn neighbours(&self, c: u32) -> [u32; 4] {
        self.cl[c as usize].n
    }

    pub fn is_finite(&self, c: u32) -> bool {
        !self.cl[c as usize].v.contains(&INF)
    }

    /// Ids of the live finite cells, ascending.
    pub fn finite_cells(&self) -> impl Iterator<Item = u32> + '_ {
        (0..self.cl.len() as u32).filter(move |&c| self.alive[c as usize] && self.is_finite(c))
    }

    /// Index of `c` in the neighbour list of `n` (n must be a neighbour of c).
    pub fn mirror_index(&self, c: u32, n: u32) -> usize {
        let k = self.cl[n as usize].n.iter().position(|&x| x == c);
        debug_assert!(k.is_some(), "cells {c} and {n} are not neighbours");
        k.unwrap_or(0)
    }

    fn next_rand(&mut self) -> u64 {
        // xorshift64*: only used to vary the walk's facet order.
        self.rng ^= self.rng >> 12;
        self.rng ^= self.rng << 25;
        self.rng ^= self.rng >> 27;
        self.rng.wrapping_mul(0x2545_f491_4f6c_dd1d)
    }

    fn new_cell(&mut self, v: [u32; 4]) -> u32 {
        if let Some(c) = self.free.pop() {
            self.cl[c as usize] = Cell { v, n: [NONE; 4] };
            self.alive[c as usize] = true;
            c
        } else {
            self.cl.push(Cell { v, n: [NONE; 4] });
            self.alive.push(true);
            self.stamp.push(0);
            self.conflict.push(false);
            (self.cl.len() - 1) as u32
        }
    }

    fn orient(&self, v: &[u32; 4]) -> i16 {
        let p = |i: usize| self.pt(v[i]);
        filter::orient_3d(p(0), p(1), p(2), p(3)).unwrap_or_else(|| gp::orient_3d(p(0), p(1), p(2), p(3)))
    }

    /// Finds four affinely independent points, in insertion order, and makes the first cells.
    fn initial_simplex(&mut self, order: &[u32]) -> Result<[u32; 4], TriError> {
        let err = TriError::Degenerate { points: self.ph.len() };
        let a = order.first().copied().ok_or(err)?;
        let pa = *self.pt(a);
        let b = order.iter().copied().find(|&i| *self.pt(i) != pa).ok_or(err)?;
        let c = order
            .iter()
            .copied()
            .find(|&i| !gp::points_are_colinear_3d(&pa, self.pt(b), self.pt(i)))
            .ok_or(err)?;
        let (d, o) = order
            .iter()
            .copied()
            .map(|i| (i, self.orient(&[a, b, c, i])))
            .find(|&(_, o)| o != 0)
            .ok_or(err)?;
        let v = if o > 0 { [a, b, c, d] } else { [b, a, c, d] };
        let t = self.new_cell(v);
        // The four infinite cells: vertex i replaced by INF and two others swapped, so that a point
        // beyond facet i in the INF position is positively oriented.
        let mut inf = [0u32; 4];
        for (i, slot) in inf.iter_mut().enumerate() {
            let mut w = v;
            w[i] = INF;
            w.swap((i + 1) % 4, (i + 2) % 4);
            *slot = self.new_cell(w);
        }
        for (i, &ic) in inf.iter().enumerate() {
            self.cl[t as usize].n[i] = ic;
            self.cl[ic as usize].n[i] = t;
        }
        // Infinite cells are neighbours of each other across their facets that contain INF.
        let all: Vec<u32> = inf.to_vec();
        self.link_by_facets(&all);
        for &x in &v {
            self.vcell[x as usize] = t;
        }
        self.last = t;
        Ok(v)
    }

    /// Sets the missing neighbour links among `cells` by matching equal facets.
    fn link_by_facets(&mut self, cells: &[u32]) {
        let mut keys: Vec<([u32; 3], u32, usize)> = Vec::new();
        for &c in cells {
            for i in 0..4 {
                if self.cl[c as usize].n[i] != NONE {
                    continue;
                }
                let mut f: Vec<u32> = (0..4).filter(|&k| k != i).map(|k| self.cl[c as usize].v[k]).collect();
                f.sort_unstable();
                keys.push(([f[0], f[1], f[2]], c, i));
            }
        }
        keys.sort_unstable();
        for w in keys.chunks_exact(2) {
            debug_assert_eq!(w[0].0, w[1].0);
            self.cl[w[0].1 as usize].n[w[0].2] = w[1].1;
            self.cl[w[1].1 as usize].n[w[1].2] = w[0].1;
        }
    }

    /// Whether point `p` conflicts with cell `c` (the new lifted point lies below the cell's
    /// lifted hyperplane; for an infinite cell: beyond its hull facet, or in the plane of the facet
    /// and inside its power circle).
    fn in_conflict(&self, c: u32, p: u32, oriented: bool) -> bool {
        let v = self.cl[c as usize].v;
        let pp = self.pt(p);
        if let Some(k) = v.iter().position(|&x| x == INF) {
            let mut w = v;
            w[k] = p;
            let o = self.orient(&w);
            if o != 0 {
                return o > 0;
            }
            // In the plane of the hull facet: the power of p restricted to that plane is the same
            // for this cell and for the finite cell under the facet, so ask the finite cell. This
            // keeps ties consistent, since both go through the same symbolically perturbed test.
            let under = self.cl[c as usize].n[k];
            self.in_conflict(under, p, oriented)
        } else {
            let l = |i: u32| &self.ph[i as usize];
            filter::conflict_lifted([l(v[0]), l(v[1]), l(v[2]), l(v[3]), l(p)], oriented).unwrap_or_else(|| {
                let q = |i: usize| self.pt(v[i]);
                let hq = |i: usize| self.ph[v[i] as usize][3];
                gp::orient_3dlifted_SOS(q(0), q(1), q(2), q(3), pp, hq(0), hq(1), hq(2), hq(3), l(p)[3])
            }) > 0
        }
    }

    /// A cell containing `p`, by a stochastic visibility walk from the last created cell.
    fn locate(&mut self, p: u32) -> u32 {
        let mut c = self.last;
        if !self.alive[c as usize] {
            c = (0..self.cl.len() as u32).find(|&x| self.alive[x as usize]).unwrap_or(0);
        }
        if let Some(k) = self.cl[c as usize].v.iter().position(|&x| x == INF) {
            // Start from the finite cell under an infinite one (testing all its facets).
            c = self.cl[c as usize].n[k];
        }
        let mut prev = NONE;
        let limit = 4 * self.cl.len() + 64;
        for _ in 0..limit {
            let v = self.cl[c as usize].v;
            if v.contains(&INF) {
                // Crossed a hull facet: p is beyond it, and this infinite cell conflicts with p.
                return c;
            }
            let r = (self.next_rand() & 3) as usize;
            let mut moved = false;
            for j in 0..4 {
                let i = (r + j) & 3;
                let n = self.cl[c as usize].n[i];
                if n == prev {
                    continue;
                }
                let mut w = v;
                w[i] = p;
                if self.orient(&w) < 0 {
                    prev = c;
                    c = n;
                    moved = true;
                    break;
                }
            }
            if !moved {
                return c;
            }
        }
        // The walk did not end (it cannot cycle with probability one; this is a safety net).
        (0..self.cl.len() as u32)
            .find(|&x| self.alive[x as usize] && self.is_finite(x) && self.contains(x, p))
            .unwrap_or(c)
    }

    fn contains(&self, c: u32, p: u32) -> bool {
        let v = self.cl[c as usize].v;
        (0..4).all(|i| {
            let mut w = v;
            w[i] = p;
            self.orient(&w) >= 0
        })
    }

    /// Inserts point `p`; returns false when it is hidden (or duplicates a vertex).
    fn insert(&mut self, p: u32) -> bool {
        let start = self.locate(p);
        let v = self.cl[start as usize].v;
        let pp = *self.pt(p);
        if v.iter().any(|&x| x != INF && *self.pt(x) == pp) {
            // An exact duplicate: the first copy stays (documented behaviour).
            return false;
        }
        if !self.in_conflict(start, p, true) {
            return false;
        }
        self.gen = self.gen.wrapping_add(1);
        let gen = self.gen;
        let mut stack = std::mem::take(&mut self.stack);
        let mut dead = std::mem::take(&mut self.dead);
        let mut bnd = std::mem::take(&mut self.bnd);
        stack.clear();
        dead.clear();
        bnd.clear();
        self.stamp[start as usize] = gen;
        self.conflict[start as usize] = true;
        stack.push(start);
        while let Some(c) = stack.pop() {
            dead.push(c);
            for i in 0..4 {
                let n = self.cl[c as usize].n[i];
                if self.stamp[n as usize] == gen {
                    if !self.conflict[n as usize] {
                        bnd.push((c, i as u32));
                    }
                    continue;
                }
                self.stamp[n as usize] = gen;
                let cf = self.in_conflict(n, p, true);
                self.conflict[n as usize] = cf;
                if cf {
                    stack.push(n);
                } else {
                    bnd.push((c, i as u32));
                }
            }
        }
        // New cells: each boundary facet joined to p. Read everything before freeing slots.
        let mut links = std::mem::take(&mut self.links);
        links.start(3 * bnd.len());
        let mut made = std::mem::take(&mut self.made);
        made.clear();
        let mut news = std::mem::take(&mut self.news);
        news.clear();
        news.extend(bnd.iter().map(|&(c, i)| {
            let mut w = self.cl[c as usize].v;
            w[i as usize] = p;
            let out = self.cl[c as usize].n[i as usize];
            let back = self.mirror_index(c, out);
            (w, out, i, back)
        }));
        let mut old = std::mem::take(&mut self.old);
        old.clear();
        for &c in &dead {
            old.extend(self.cl[c as usize].v.iter().copied().filter(|&x| x != INF));
            self.alive[c as usize] = false;
            self.free.push(c);
        }
        for &(w, out, i, back) in &news {
            let i = i as usize;
            let nc = self.new_cell(w);
            self.cl[nc as usize].n[i] = out;
            self.cl[out as usize].n[back] = nc;
            for k in (0..4).filter(|&k| k != i) {
                // The facet opposite w[k] contains p and the boundary-facet edge without w[k]: the
                // two positions other than i and k.
                let mut e = (0..4).filter(|&m| m != k && m != i);
                let (a, b) = (e.next().unwrap_or(0), e.next().unwrap_or(0));
                // Each edge of the cavity's boundary is on exactly two boundary facets: the
                // second new cell to name it is the first one's neighbour.
                if let Some((mc, mk)) = links.pair(edge_key(w[a], w[b]), nc, k as u32) {
                    self.cl[nc as usize].n[k] = mc;
                    self.cl[mc as usize].n[mk as usize] = nc;
                }
            }
            made.push(nc);
        }
        debug_assert_eq!(links.unpaired, 0, "cavity boundary is not closed");
        for &nc in &made {
            for &x in &self.cl[nc as usize].v {
                if x != INF {
                    self.vcell[x as usize] = nc;
                }
            }
        }
        // Vertices of deleted cells that are on no new cell are now hidden.
        for &x in &old {
            let vc = self.vcell[x as usize];
            if vc != NONE && !(self.alive[vc as usize] && self.cl[vc as usize].v.contains(&x)) {
                self.vcell[x as usize] = NONE;
            }
        }
        self.last = *made.last().unwrap_or(&self.last);
        self.stack = stack;
        self.dead = dead;
        self.bnd = bnd;
        self.links = links;
        self.made = made;
        self.news = news;
        self.old = old;
        true
    }

    /// Whether the facet of finite-or-infinite cell `c` opposite local vertex `i` is locally
    /// regular: the vertex of the neighbour opposite that facet is not in conflict with `c`.
    fn facet_regular(&self, c: u32, i: usize) -> bool {
        let n = self.cl[c as usize].n[i];
        let k = self.mirror_index(c, n);
        let q = self.cl[n as usize].v[k];
        if q == INF {
            // The opposite vertex is infinite: an infinite cell c' beyond a hull facet; nothing to test.
            return true;
        }
        !self.in_conflict(c, q, false)
    }

    /// Checks every invariant: orientation of every finite cell, adjacency symmetry (mirrored links
    /// across identical facets), the empty-orthosphere property of every facet (local regularity,
    /// which implies global regularity for a triangulation of a convex hull), and vertex-to-cell
    /// links. O(cells) exact predicates.
    pub fn check_invariants(&self) -> Invariants {
        let mut r = Invariants::default();
        for c in 0..self.cl.len() as u32 {
            if !self.alive[c as usize] {
                continue;
            }
            let v = self.cl[c as usize].v;
            if v.contains(&INF) {
                r.infinite_cells += 1;
            } else {
                r.finite_cells += 1;
                if self.orient(&v) <= 0 {
                    r.bad_orientation += 1;
                }
            }
            for i in 0..4 {
                let n = self.cl[c as usize].n[i];
                if n == NONE || !self.alive[n as usize] {
                    r.bad_adjacency += 1;
                    continue;
                }
                let Some(k) = self.cl[n as usize].n.iter().position(|&x| x == c) else {
                    r.bad_adjacency += 1;
                    continue;
                };
                let mut fa: Vec<u32> = (0..4).filter(|&m| m != i).map(|m| v[m]).collect();
                let w = self.cl[n as usize].v;
                let mut fb: Vec<u32> = (0..4).filter(|&m| m != k).map(|m| w[m]).collect();
                fa.sort_unstable();
                fb.sort_unstable();
                if fa != fb {
                    r.bad_adjacency += 1;
                    continue;
                }
                if !self.facet_regular(c, i) {
                    r.non_regular += 1;
                }
            }
        }
        for (x, &vc) in self.vcell.iter().enumerate() {
            if vc == NONE {
                r.hidden += 1;
            } else {
                r.vertices += 1;
                if !(self.alive[vc as usize] && self.cl[vc as usize].v.contains(&(x as u32))) {
                    r.bad_vertex_links += 1;
                }
            }
        }
        r
    }

    /// Replaces the coordinates and weights (same points, moved or grown) keeping the topology.
    pub fn update_points(&mut self, points: &[[f64; 3]], weights: &[f64]) -> Result<(), TriError> {
        if points.len() != self.ph.len() || weights.len() != self.ph.len() {
            return Err(TriError::Length { points: points.len(), weights: weights.len() });
        }
        check_points(points, weights)?;
        for (i, (p, w)) in points.iter().zip(weights).enumerate() {
            self.ph[i] = lifted(p, *w);
        }
        Ok(())
    }

    /// The exact rebuild criterion: after [`Self::update_points`], the number of finite cells that
    /// turned over (orient_3d <= 0) plus the number of facets that are no longer locally regular.
    /// Zero means the kept topology is exactly the regular triangulation of the new points (hidden
    /// points aside: a hidden point that has become visible is not detected; see `crate::pore`), so
    /// the pore-unit assembly can keep its cells and only recompute geometry. See
    /// [`Self::staleness`] for the criterion with a tolerance.
    pub fn count_non_regular(&self) -> usize {
        let r = self.check_invariants();
        r.bad_orientation + r.non_regular / 2
    }

    /// How far the kept topology is from the regular triangulation of the updated points: cells
    /// that turned over (exact orientation), facets that are not locally regular (exact power test),
    /// and among those the facets whose violation exceeds `tolerance`. The violation of a facet is
    /// how deep the neighbour's opposite vertex q lies inside the cell's orthosphere, in units of the
    /// cell's squared size: -pi(q) / L^2, with pi(q) = |q - z|^2 - w_q - rho^2 the power of q with
    /// respect to the orthosphere (centre z, squared radius rho^2) and L^2 the mean squared edge from
    /// the first vertex. A kept facet that is non-regular by a hair is a tie resolved the other way
    /// after a tiny motion (configurations such as a grain, its projection on a wall and another
    /// grain with its projection are exactly coplanar by construction); its cells still tile the
    /// hull, so it is harmless to keep.
    pub fn staleness(&self, tolerance: f64) -> Staleness {
        self.staleness_where(tolerance, |_| true)
    }

    /// [`Self::staleness`] over the cells `of(handle)` selects and the facets they have (a rank
    /// asks about the cells it owns, so that the decision does not depend on its halo's edge).
    pub fn staleness_where(&self, tolerance: f64, of: impl Fn(u32) -> bool) -> Staleness {
        let mut out = Staleness::default();
        for c in 0..self.cl.len() as u32 {
            if !self.alive[c as usize] {
                continue;
            }
            let v = self.cl[c as usize].v;
            if v.contains(&INF) {
                continue;
            }
            if of(c) && self.orient(&v) <= 0 {
                out.inverted += 1;
            }
            for i in 0..4 {
                let n = self.cl[c as usize].n[i];
                // Each facet between two finite cells once.
                if n == NONE || !self.alive[n as usize] || self.cl[n as usize].v.contains(&INF) || n < c {
                    continue;
                }
                if !of(c) && !of(n) {
                    continue;
                }
                if self.facet_regular(c, i) {
                    continue;
                }
                out.non_regular += 1;
                let q = self.cl[n as usize].v[self.mirror_index(c, n)];
                let violation = self.power_violation(&v, q);
                out.max_violation = out.max_violation.max(violation);
                if violation > tolerance {
                    out.beyond_tolerance += 1;
                }
            }
        }
        out
    }

    /// -pi(q) / L^2 for point q and the orthosphere of the finite cell with vertices `v` (see
    /// [`Self::staleness`]); +infinity for a flat cell.
    fn power_violation(&self, v: &[u32; 4], q: u32) -> f64 {
        let x = |i: usize| nalgebra::Vector3::from(*self.pt(v[i]));
        // Weight w = |x|^2 - h (h is the lifted height of the point).
        let w = |k: u32| {
            let p = nalgebra::Vector3::from(*self.pt(k));
            p.norm_squared() - self.ph[k as usize][3]
        };
        let x0 = x(0);
        let mut m = nalgebra::Matrix3::zeros();
        let mut b = nalgebra::Vector3::zeros();
        let mut l2 = 0.0;
        for i in 1..4 {
            let d = x(i) - x0;
            m.set_row(i - 1, &(2.0 * d).transpose());
            b[i - 1] = x(i).norm_squared() - w(v[i]) - x0.norm_squared() + w(v[0]);
            l2 += d.norm_squared() / 3.0;
        }
        let Some(z) = m.lu().solve(&b) else { return f64::INFINITY };
        let rho2 = (x0 - z).norm_squared() - w(v[0]);
        let pq = nalgebra::Vector3::from(*self.pt(q));
        let pi = (pq - z).norm_squared() - w(q) - rho2;
        -pi / l2
    }
}

/// How far a kept triangulation is from the regular one (see [`Triangulation::staleness`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Staleness {
    /// Largest violation among the non-regular facets [-] (0 when there is none).
    pub max_violation: f64,
    /// Finite cells that turned over.
    pub inverted: usize,
    /// Facets between finite cells that are not locally regular.
    pub non_regular: usize,
    /// Those whose violation exceeds the tolerance.
    pub beyond_tolerance: usize,
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn predicate_sign_conventions() {
        init_predicates();
        let a = [0.0, 0.0, 0.0];
        let b = [1.0, 0.0, 0.0];
        let c = [0.0, 1.0, 0.0];
        let d = [0.0, 0.0, 1.0];
        assert_eq!(gp::orient_3d(&a, &b, &c, &d), 1);
        let lift = |p: &[f64; 3]| p[0] * p[0] + p[1] * p[1] + p[2] * p[2];
        let inside = [0.2, 0.2, 0.2];
        let outside = [2.0, 2.0, 2.0];
        assert_eq!(gp::orient_3dlifted_SOS(&a, &b, &c, &d, &inside, 0.0, 1.0, 1.0, 1.0, lift(&inside)), 1);
        assert_eq!(gp::orient_3dlifted_SOS(&a, &b, &c, &d, &outside, 0.0, 1.0, 1.0, 1.0, lift(&outside)), -1);
        // The lifted test is normalised by the simplex orientation: +1 = in conflict, either way round.
        assert_eq!(gp::orient_3dlifted_SOS(&b, &a, &c, &d, &inside, 1.0, 0.0, 1.0, 1.0, lift(&inside)), 1);
    }

    /// Regression (found by `tests/fuzz_cases.rs`): a point at z = -1e300 made its lifted
    /// coordinate infinite and the exact predicates abort the whole process; points whose products
    /// overflow (1e60) gave no error at all. Both are now an error naming the point, in `build`
    /// and in `update_points`; a packing 1e6 m from the origin still builds.
    #[test]
    fn huge_coordinates_are_an_error_not_an_abort() {
        let mut pts = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.3, 0.3, 0.3]];
        let w = [0.0; 5];
        let mut t = Triangulation::build(&pts, &w, 1).unwrap();
        for far in [-1e300, -1e200, 1e60, 1.01 * MAX_COORDINATE] {
            pts[4] = [0.3, 0.3, far];
            let e = Triangulation::build(&pts, &w, 1).unwrap_err();
            assert!(matches!(e, TriError::OutOfRange { index: 4, .. }), "{far:e}: {e}");
            assert!(matches!(t.update_points(&pts, &w), Err(TriError::OutOfRange { index: 4, .. })), "{far:e}");
        }
        let heavy = [0.0, 0.0, 0.0, 0.0, 2.0 * MAX_WEIGHT];
        pts[4] = [0.3, 0.3, 0.3];
        assert!(matches!(Triangulation::build(&pts, &heavy, 1), Err(TriError::OutOfRange { index: 4, .. })));
        let far: Vec<[f64; 3]> = pts.iter().map(|p| p.map(|x| x + 1e6)).collect();
        assert!(Triangulation::build(&far, &w, 1).unwrap().check_invariants().ok());
    }

    #[test]
    fn random_points_are_regular() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let pts: Vec<[f64; 3]> = (0..2000).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect();
        let w: Vec<f64> = (0..2000).map(|_| rng.gen_range(0.0..0.002)).collect();
        let t = Triangulation::build(&pts, &w, 3).unwrap();
        let inv = t.check_invariants();
        assert!(inv.ok(), "{inv:?}");
        assert_eq!(inv.vertices + inv.hidden, 2000);
        // Insertion order does not change the result.
        let t2 = Triangulation::build(&pts, &w, 99).unwrap();
        assert_eq!(t.canonical_cells(), t2.canonical_cells());
    }

    #[test]
    fn cubic_lattice_is_regular() {
        let mut pts = Vec::new();
        for i in 0..8 {
            for j in 0..8 {
                for k in 0..8 {
                    pts.push([i as f64, j as f64, k as f64]);
                }
            }
        }
        let w = vec![0.0; pts.len()];
        let t = Triangulation::build(&pts, &w, 5).unwrap();
        let inv = t.check_invariants();
        assert!(inv.ok(), "{inv:?}");
        assert_eq!(inv.hidden, 0);
    }
}
