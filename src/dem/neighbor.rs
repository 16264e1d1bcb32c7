//! Neighbour search: a cell list that builds a Verlet list with a skin, rebuilt only when needed.
//!
//! Build: grains are binned into cubic cells of edge h >= 2 r_max + skin (counting sort, O(N)), and
//! each grain is tested against the grains of the 27 surrounding cells; a pair enters the list when
//! |x_i - x_j| < r_i + r_j + skin. Grains within r + skin of a wall enter the wall list.
//!
//! Rebuild criterion, exact under growth: a pair missing from the list had a gap larger than the skin
//! at the last build; it can touch only after |dx_i| + dr_i + |dx_j| + dr_j exceeds the skin. So the
//! list stays complete while max_i (|dx_i| + dr_i) <= skin / 2 and every wall has moved less than
//! skin / 2 (dr = growth of the radius since the build). The skin is a fraction of the current
//! largest diameter, so it grows with swelling grains, and so does the cell edge.
//!
//! History carry-over: the tangential force of every touching pair and grain-wall contact is kept
//! across a rebuild, keyed by the grains' global ids, so it survives any reordering of grains.

use super::contacts::Contacts;
use super::grains::Grains;
use super::walls::Walls;
use nalgebra::Vector3;
use rustc_hash::FxHashMap;

/// Scratch memory of the cell list.
#[derive(Debug, Default)]
pub struct NeighborSearch {
    cell_start: Vec<u32>,
    cell_grains: Vec<u32>,
    grain_cell: Vec<u32>,
    history: FxHashMap<(u64, u64), Vector3<f64>>,
}

impl NeighborSearch {
    /// Whether the list in `c` may have missed a contact (see the module doc).
    pub fn needs_rebuild(c: &Contacts, g: &Grains, w: &Walls) -> bool {
        if c.ref_pos.len() != g.len() {
            return true;
        }
        let half = 0.5 * c.skin;
        for k in 0..6 {
            if (w.position[k] - c.ref_walls[k]).abs() > half {
                return true;
            }
        }
        for i in 0..g.len() {
            let dr = (g.radius[i] - c.ref_radius[i]).max(0.0);
            if dr > half {
                return true;
            }
            let room = half - dr;
            if (g.pos[i] - c.ref_pos[i]).norm_squared() > room * room {
                return true;
            }
        }
        false
    }

    /// Rebuilds the candidate lists with a skin of `skin_fraction` times the largest diameter.
    pub fn rebuild(&mut self, c: &mut Contacts, g: &Grains, w: &Walls, skin_fraction: f64) {
        let n = g.len();
        // Keep the history of touching pairs, keyed by ordered global ids (local indices are those of
        // the last build: grains are reordered or migrated only right before a rebuild).
        self.history.clear();
        for p in 0..c.pair_i.len() {
            if c.shear[p] != Vector3::zeros() {
                let (a, b) = (g.id[c.pair_i[p] as usize], g.id[c.pair_j[p] as usize]);
                self.history.insert(key(a, b), if a < b { c.shear[p] } else { -c.shear[p] });
            }
        }
        let mut wall_history: FxHashMap<(u64, u8), Vector3<f64>> = FxHashMap::default();
        for p in 0..c.wall_grain.len() {
            if c.wall_shear[p] != Vector3::zeros() {
                wall_history.insert((g.id[c.wall_grain[p] as usize], c.wall_id[p]), c.wall_shear[p]);
            }
        }

        let r_max = g.max_radius();
        let skin = skin_fraction * 2.0 * r_max;
        c.skin = skin;
        c.pair_i.clear();
        c.pair_j.clear();
        c.shear.clear();
        c.wall_grain.clear();
        c.wall_id.clear();
        c.wall_shear.clear();
        c.ref_pos.clone_from(&g.pos);
        c.ref_radius.clone_from(&g.radius);
        c.ref_walls = w.position;
        c.rebuilds += 1;
        if n == 0 {
            return;
        }

        // Grid over the grains' bounding box.
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for x in &g.pos {
            lo = lo.inf(x);
            hi = hi.sup(x);
        }
        let h = 2.0 * r_max + skin;
        let mut dims = [1usize; 3];
        for a in 0..3 {
            dims[a] = (((hi[a] - lo[a]) / h).floor() as usize).max(1);
        }
        // Never more cells than a few per grain (a sparse gas in a huge box).
        while dims[0] * dims[1] * dims[2] > 8 * n + 64 {
            let a = (0..3).max_by_key(|&a| dims[a]).unwrap();
            dims[a] = (dims[a] / 2).max(1);
        }
        let cell_of = |x: &Vector3<f64>| -> [usize; 3] {
            let mut ci = [0usize; 3];
            for a in 0..3 {
                let f = (x[a] - lo[a]) / (hi[a] - lo[a]).max(f64::MIN_POSITIVE) * dims[a] as f64;
                ci[a] = (f as usize).min(dims[a] - 1);
            }
            ci
        };
        let flat = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
        let ncell = dims[0] * dims[1] * dims[2];
        self.cell_start.clear();
        self.cell_start.resize(ncell + 1, 0);
        self.grain_cell.clear();
        for x in &g.pos {
            let cidx = flat(cell_of(x)) as u32;
            self.grain_cell.push(cidx);
            self.cell_start[cidx as usize + 1] += 1;
        }
        for k in 0..ncell {
            self.cell_start[k + 1] += self.cell_start[k];
        }
        self.cell_grains.clear();
        self.cell_grains.resize(n, 0);
        let mut fill: Vec<u32> = self.cell_start[..ncell].to_vec();
        for i in 0..n {
            let cidx = self.grain_cell[i] as usize;
            self.cell_grains[fill[cidx] as usize] = i as u32;
            fill[cidx] += 1;
        }

        for i in 0..n {
            let xi = g.pos[i];
            let ri = g.radius[i];
            let ci = cell_of(&xi);
            for dz in -1i64..=1 {
                let z = ci[2] as i64 + dz;
                if z < 0 || z >= dims[2] as i64 {
                    continue;
                }
                for dy in -1i64..=1 {
                    let y = ci[1] as i64 + dy;
                    if y < 0 || y >= dims[1] as i64 {
                        continue;
                    }
                    for dx in -1i64..=1 {
                        let x = ci[0] as i64 + dx;
                        if x < 0 || x >= dims[0] as i64 {
                            continue;
                        }
                        let cidx = flat([x as usize, y as usize, z as usize]);
                        let (s, e) = (self.cell_start[cidx] as usize, self.cell_start[cidx + 1] as usize);
                        for &j in &self.cell_grains[s..e] {
                            let j = j as usize;
                            if j <= i {
                                continue;
                            }
                            let reach = ri + g.radius[j] + skin;
                            if (g.pos[j] - xi).norm_squared() < reach * reach {
                                c.pair_i.push(i as u32);
                                c.pair_j.push(j as u32);
                                let (a, b) = (g.id[i], g.id[j]);
                                let s = self.history.get(&key(a, b)).map_or(Vector3::zeros(), |&v| if a < b { v } else { -v });
                                c.shear.push(s);
                            }
                        }
                    }
                }
            }
        }

        for i in 0..n {
            for k in 0..6 {
                if !w.is_active(k) {
                    continue;
                }
                let dist = (g.pos[i] - w.point(k)).dot(&w.inward(k));
                if dist < g.radius[i] + skin {
                    c.wall_grain.push(i as u32);
                    c.wall_id.push(k as u8);
                    c.wall_shear.push(wall_history.get(&(g.id[i], k as u8)).copied().unwrap_or_else(Vector3::zeros));
                }
            }
        }
    }
}

fn key(a: u64, b: u64) -> (u64, u64) {
    if a < b {
        (a, b)
    } else {
        (b, a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::case::WallSpec;
    use crate::dem::walls::ServoSettings;
    use rand::{Rng, SeedableRng};

    fn brute_force_pairs(g: &Grains, skin: f64) -> Vec<(u32, u32)> {
        let mut v = Vec::new();
        for i in 0..g.len() {
            for j in i + 1..g.len() {
                let reach = g.radius[i] + g.radius[j] + skin;
                if (g.pos[j] - g.pos[i]).norm_squared() < reach * reach {
                    v.push((i as u32, j as u32));
                }
            }
        }
        v
    }

    fn random_grains(n: usize, seed: u64, spread: f64) -> Grains {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut g = Grains::default();
        for i in 0..n {
            let x = Vector3::new(rng.gen::<f64>(), rng.gen::<f64>(), rng.gen::<f64>() * 0.5);
            let r = 0.03 * (1.0 + spread * (rng.gen::<f64>() - 0.5));
            g.push(i as u64, x, r, 1000.0, 0);
        }
        g
    }

    #[test]
    fn cell_list_finds_exactly_the_brute_force_pairs() {
        for (seed, spread) in [(1, 0.0), (2, 1.5)] {
            let g = random_grains(700, seed, spread);
            let w = Walls::new([WallSpec::Open; 6], [0.0; 3], [1.0; 3], ServoSettings::default());
            let mut c = Contacts::default();
            NeighborSearch::default().rebuild(&mut c, &g, &w, 0.1);
            let mut got: Vec<(u32, u32)> = c.pair_i.iter().zip(&c.pair_j).map(|(&a, &b)| (a.min(b), a.max(b))).collect();
            got.sort();
            assert_eq!(got, brute_force_pairs(&g, c.skin));
        }
    }

    #[test]
    fn rebuild_criterion_catches_growth_and_motion() {
        let mut g = random_grains(50, 3, 0.0);
        let w = Walls::new([WallSpec::Open; 6], [0.0; 3], [1.0; 3], ServoSettings::default());
        let mut c = Contacts::default();
        NeighborSearch::default().rebuild(&mut c, &g, &w, 0.1);
        assert!(!NeighborSearch::needs_rebuild(&c, &g, &w));
        let half = 0.5 * c.skin;
        g.radius[7] += 0.6 * half;
        assert!(!NeighborSearch::needs_rebuild(&c, &g, &w));
        g.pos[7].x += 0.5 * half;
        assert!(NeighborSearch::needs_rebuild(&c, &g, &w), "growth plus motion beyond half the skin");
    }
}
