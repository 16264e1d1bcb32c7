//! Insertion order: biased randomised insertion order (BRIO) with Morton order inside each round.
//!
//! The points are shuffled (seeded, so the order is reproducible), split into rounds whose sizes grow
//! by a factor of 8 (the last round holds 7/8 of the points), and each round is sorted along a Morton
//! (Z-order) curve on a 2^21 grid over the bounding box. Random rounds keep the intermediate
//! triangulations well shaped; the curve keeps consecutive points close, so each walk is short.

use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Spreads the low 21 bits of `x` to every third bit.
fn spread3(mut x: u64) -> u64 {
    x &= 0x1f_ffff;
    x = (x | (x << 32)) & 0x1f00000000ffff;
    x = (x | (x << 16)) & 0x1f0000ff0000ff;
    x = (x | (x << 8)) & 0x100f00f00f00f00f;
    x = (x | (x << 4)) & 0x10c30c30c30c30c3;
    (x | (x << 2)) & 0x1249249249249249
}

/// Morton key of `p` on a 2^21 grid over the box [lo, lo + span].
fn morton(p: &[f64; 3], lo: &[f64; 3], scale: &[f64; 3]) -> u64 {
    let q = |a: usize| (((p[a] - lo[a]) * scale[a]).clamp(0.0, 2097151.0)) as u64;
    spread3(q(0)) | (spread3(q(1)) << 1) | (spread3(q(2)) << 2)
}

/// The BRIO insertion order of `points` (indices into it), reproducible for a given `seed`.
pub fn brio_order(points: &[[f64; 3]], seed: u64) -> Vec<u32> {
    let n = points.len();
    let mut order: Vec<u32> = (0..n as u32).collect();
    if n == 0 {
        return order;
    }
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(p[a]);
            hi[a] = hi[a].max(p[a]);
        }
    }
    let scale = std::array::from_fn(|a| {
        let span = hi[a] - lo[a];
        if span > 0.0 {
            2097151.0 / span
        } else {
            0.0
        }
    });
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    // Round boundaries: ..., n/64, n/8, n.
    let mut ends = vec![n];
    while *ends.last().unwrap() > 64 {
        let e = *ends.last().unwrap() / 8;
        ends.push(e);
    }
    ends.reverse();
    let mut start = 0;
    for &end in &ends {
        order[start..end].sort_by_cached_key(|&i| morton(&points[i as usize], &lo, &scale));
        start = end;
    }
    order
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_is_a_permutation_and_reproducible() {
        let pts: Vec<[f64; 3]> = (0..1000).map(|i| [(i % 10) as f64, ((i / 10) % 10) as f64, (i / 100) as f64]).collect();
        let a = brio_order(&pts, 7);
        let b = brio_order(&pts, 7);
        assert_eq!(a, b);
        let mut s = a.clone();
        s.sort_unstable();
        assert_eq!(s, (0..1000).collect::<Vec<u32>>());
    }

    #[test]
    fn morton_interleaves() {
        assert_eq!(spread3(0b11), 0b1001);
        let lo = [0.0; 3];
        let sc = [1.0; 3];
        assert_eq!(morton(&[1.0, 0.0, 0.0], &lo, &sc), 1);
        assert_eq!(morton(&[0.0, 1.0, 0.0], &lo, &sc), 2);
        assert_eq!(morton(&[0.0, 0.0, 1.0], &lo, &sc), 4);
    }
}
