//! The regions of a rebuild (docs/method.md §10.4): the connected sets of cells that a new
//! triangulation changed. Two triangulations of the same points (or of nearly the same points)
//! differ in patches: the old cells that are gone and the new cells that are new cover the same
//! space, and they meet the kept cells on the same facets. So an old and a new changed cell that
//! share a facet (three vertices) lie in one patch, and the patch's water and void can move from
//! its old cells to its new ones without leaving it: the remap keeps each region's void and water,
//! which a transfer through single grains cannot (a grain's cells on the two sides of a flip hold
//! different shares of the patch).
//!
//! **Over ranks.** A region can lie on two slabs. Each rank joins its own changed cells by their
//! facets, labels each set by its smallest cell key (the same on any rank count), and swaps the
//! facets and labels with its two neighbours until no label changes; a set that met a facet of a
//! neighbour's is *shared*, and the sums of shared regions go to every rank item by item and are
//! added exactly, so a region's totals are bit for bit the same on any rank count. A region must
//! not reach past a neighbour's slab in one step of facets (the remap's assumption too).

use crate::par::{Comm, ExactSum};
use rustc_hash::FxHashMap;

/// A cell's key: its four vertex ids, ascending.
pub type Key = [u64; 4];

/// The facets of a cell (its vertices but one, still ascending).
fn facets(k: &Key) -> [[u64; 3]; 4] {
    [[k[1], k[2], k[3]], [k[0], k[2], k[3]], [k[0], k[1], k[3]], [k[0], k[1], k[2]]]
}

fn find(parent: &mut [usize], mut x: usize) -> usize {
    while parent[x] != x {
        parent[x] = parent[parent[x]];
        x = parent[x];
    }
    x
}

/// The regions of this rank's changed cells.
#[derive(Debug, Clone)]
pub struct Regions {
    /// Per item (in the order given): its region's label, the smallest key in the region.
    pub label: Vec<Key>,
    /// Per item: whether its region reaches another rank.
    pub shared: Vec<bool>,
    /// Rounds of the label exchange (1 when no region is shared).
    pub rounds: usize,
    keys: Vec<Key>,
}

impl Regions {
    /// Joins the changed cells `keys` (this rank's old cells that are gone and new cells that are
    /// new, in any order) into regions (collective).
    pub fn of(keys: &[Key], comm: &Comm) -> Self {
        let n = keys.len();
        let mut parent: Vec<usize> = (0..n).collect();
        let mut at: FxHashMap<[u64; 3], usize> = FxHashMap::default();
        for (i, k) in keys.iter().enumerate() {
            for f in facets(k) {
                match at.get(&f) {
                    Some(&j) => {
                        let (a, b) = (find(&mut parent, i), find(&mut parent, j));
                        if a != b {
                            parent[a.max(b)] = a.min(b);
                        }
                    }
                    None => {
                        at.insert(f, i);
                    }
                }
            }
        }
        let root: Vec<usize> = (0..n).map(|i| find(&mut parent, i)).collect();
        let mut label: FxHashMap<usize, Key> = FxHashMap::default();
        for (i, &r) in root.iter().enumerate() {
            let e = label.entry(r).or_insert(keys[i]);
            if keys[i] < *e {
                *e = keys[i];
            }
        }
        let mut shared: FxHashMap<usize, bool> = FxHashMap::default();
        // The facets and labels swap with the neighbours until the labels settle.
        let mut facet_list: Vec<([u64; 3], usize)> = at.iter().map(|(f, &i)| (*f, root[i])).collect();
        facet_list.sort_unstable();
        let mut rounds = 0;
        loop {
            rounds += 1;
            let mut buf = Vec::with_capacity(facet_list.len() * 7);
            for (f, r) in &facet_list {
                buf.extend(f.iter().map(|&v| v as f64));
                buf.extend(label[r].iter().map(|&v| v as f64));
            }
            let (below, above) = comm.exchange_chain(&buf, &buf);
            let mut changed = false;
            for rec in below.chunks_exact(7).chain(above.chunks_exact(7)) {
                let f = [rec[0] as u64, rec[1] as u64, rec[2] as u64];
                if let Some(&i) = at.get(&f) {
                    let r = root[i];
                    shared.insert(r, true);
                    let theirs = [rec[3] as u64, rec[4] as u64, rec[5] as u64, rec[6] as u64];
                    let mine = label.get_mut(&r).expect("every root has a label");
                    if theirs < *mine {
                        *mine = theirs;
                        changed = true;
                    }
                }
            }
            if !comm.any(changed) {
                break;
            }
        }
        Self {
            label: root.iter().map(|r| label[r]).collect(),
            shared: root.iter().map(|r| shared.get(r).copied().unwrap_or(false)).collect(),
            rounds,
            keys: keys.to_vec(),
        }
    }

    /// The totals per region of the items' values `v` (one row per item), for every region this
    /// rank has an item of; exact, so the same on any rank count (collective).
    pub fn sums<const K: usize>(&self, v: &[[f64; K]], comm: &Comm) -> FxHashMap<Key, [f64; K]> {
        let mut acc: FxHashMap<Key, [ExactSum; K]> = FxHashMap::default();
        let mut out_of_rank = Vec::new();
        for (i, row) in v.iter().enumerate() {
            let e = acc.entry(self.label[i]).or_insert_with(|| std::array::from_fn(|_| ExactSum::new()));
            if self.shared[i] {
                out_of_rank.extend(self.label[i].iter().map(|&x| x as f64));
                out_of_rank.extend_from_slice(row);
            } else {
                for k in 0..K {
                    e[k].add(row[k]);
                }
            }
        }
        // Shared regions: every rank's items of them, added where the region has items.
        let any_shared = comm.any(!out_of_rank.is_empty());
        if any_shared {
            let all = comm.all_gather_concat(&out_of_rank);
            for rec in all.chunks_exact(4 + K) {
                let l = [rec[0] as u64, rec[1] as u64, rec[2] as u64, rec[3] as u64];
                if let Some(e) = acc.get_mut(&l) {
                    for k in 0..K {
                        e[k].add(rec[4 + k]);
                    }
                }
            }
        }
        acc.into_iter().map(|(l, s)| (l, std::array::from_fn(|k| s[k].value()))).collect()
    }

    /// The number of regions and the cells of the largest, over all ranks (collective). A region
    /// is counted where its label's own cell is (the one item whose key is the label).
    pub fn counts(&self, comm: &Comm) -> (u64, u64) {
        let s = self.sums(&vec![[1.0]; self.label.len()], comm);
        let own = self.label.iter().zip(&self.keys).filter(|(l, k)| l == k).count() as u64;
        let largest = s.values().map(|v| v[0] as u64).max().unwrap_or(0);
        let mut n = [own];
        comm.sum_u64_in_place(&mut n);
        (n[0], comm.max_u64(largest))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_joined_by_facets_form_one_region_and_others_stay_apart() {
        let comm = Comm::local();
        // A 2-3 flip (old 0123, 1234; new 0124, 0134, 0234) and, apart, one lone cell 7 8 9 10.
        let keys = [[0, 1, 2, 3], [1, 2, 3, 4], [0, 1, 2, 4], [0, 1, 3, 4], [0, 2, 3, 4], [7, 8, 9, 10]];
        let r = Regions::of(&keys, &comm);
        assert!(r.label[..5].iter().all(|l| *l == [0, 1, 2, 3]));
        assert_eq!(r.label[5], [7, 8, 9, 10]);
        assert!(r.shared.iter().all(|s| !s));
        let s = r.sums(&[[1.0], [2.0], [3.0], [4.0], [5.0], [6.0]], &comm);
        assert_eq!(s[&[0, 1, 2, 3]], [15.0]);
        assert_eq!(r.counts(&comm), (2, 5));
    }
}
