//! Initial packings: random placement without overlap (random sequential addition, seeded).

use super::grains::Grains;
use super::DemError;
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Places `count` grains with diameters uniform in `diameter` (1 +- `spread`) at random inside the box
/// [origin, origin + size] without overlap (each grain fully inside), at rest, with ids 0..count in
/// position order. Larger grains are placed first, which is what lets a polydisperse population
/// reach the same fill as a monodisperse one. Ids are then numbered by position (cells of one
/// diameter, z slowest, then y, then x), so that neighbours in space are near in memory and a slab
/// of the bed holds nearly one contiguous range of ids. The same `seed` gives the same packing bit
/// for bit.
pub fn random_placement(
    count: usize,
    diameter: f64,
    spread: f64,
    origin: [f64; 3],
    size: [f64; 3],
    density: f64,
    seed: u64,
) -> Result<Grains, DemError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut radii: Vec<f64> = (0..count).map(|_| 0.5 * diameter * (1.0 + spread * (2.0 * rng.gen::<f64>() - 1.0))).collect();
    radii.sort_by(|a, b| b.total_cmp(a));
    let r_max = radii.first().copied().unwrap_or(0.0);
    // Cells at least one largest diameter wide (a new grain can only overlap grains of its own and
    // the adjacent cells), and never more than 64 cells per grain: a sparse population in a
    // large box would otherwise ask for more cells than memory holds (or than usize counts).
    let h = 2.0 * r_max;
    let mut dims_f: [f64; 3] = std::array::from_fn(|a| (size[a] / h).floor().clamp(1.0, 1e15));
    let cap = 64.0 * count as f64 + 4096.0;
    while dims_f.iter().product::<f64>() > cap {
        let a = (0..3).max_by(|&a, &b| dims_f[a].total_cmp(&dims_f[b])).expect("three axes");
        dims_f[a] = (dims_f[a] / 2.0).floor().max(1.0);
    }
    let dims: [usize; 3] = dims_f.map(|d| d as usize);
    let mut cells: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
    let cell_of = |x: &Vector3<f64>| -> [usize; 3] {
        std::array::from_fn(|a| ((((x[a] - origin[a]) / size[a]) * dims[a] as f64) as usize).min(dims[a] - 1))
    };
    let flat = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
    let mut g = Grains::default();
    let max_attempts_per_grain = 100_000u64;
    let mut attempts = 0u64;
    for (id, &r) in radii.iter().enumerate() {
        let mut tries = 0u64;
        loop {
            tries += 1;
            attempts += 1;
            if tries > max_attempts_per_grain {
                return Err(DemError::Placement { placed: id, wanted: count, attempts });
            }
            let x = Vector3::from_fn(|a, _| origin[a] + r + (size[a] - 2.0 * r) * rng.gen::<f64>());
            let c = cell_of(&x);
            let mut free = true;
            'search: for dz in -1i64..=1 {
                for dy in -1i64..=1 {
                    for dx in -1i64..=1 {
                        let n = [c[0] as i64 + dx, c[1] as i64 + dy, c[2] as i64 + dz];
                        if (0..3).any(|a| n[a] < 0 || n[a] >= dims[a] as i64) {
                            continue;
                        }
                        for &j in &cells[flat([n[0] as usize, n[1] as usize, n[2] as usize])] {
                            let j = j as usize;
                            let reach = r + g.radius[j];
                            if (g.pos[j] - x).norm_squared() < reach * reach {
                                free = false;
                                break 'search;
                            }
                        }
                    }
                }
            }
            if free {
                cells[flat(c)].push(id as u32);
                g.push(id as u64, x, r, density, 0);
                break;
            }
        }
    }
    // Number by position: the cell's flat index (z slowest), ties by placement order.
    let mut order: Vec<usize> = (0..g.len()).collect();
    order.sort_by_key(|&i| (flat(cell_of(&g.pos[i])), i));
    let mut out = Grains::default();
    for (id, &i) in order.iter().enumerate() {
        out.push(id as u64, g.pos[i], g.radius[i], density, 0);
    }
    Ok(out)
}

/// Gives the grains seeded random velocities with root-mean-square speed `rms` [m/s], each
/// component normal with equal variance, and removes the mass-weighted mean so the total momentum
/// is zero (up to round-off).
pub fn random_velocities(g: &mut Grains, rms: f64, seed: u64) {
    if rms == 0.0 || g.is_empty() {
        return;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x9e37_79b9_7f4a_7c15);
    // Box-Muller normals.
    let mut normal = || {
        let (u1, u2): (f64, f64) = (rng.gen::<f64>().max(f64::MIN_POSITIVE), rng.gen());
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    };
    let sigma = rms / 3f64.sqrt();
    for v in g.vel.iter_mut() {
        *v = Vector3::new(normal(), normal(), normal()) * sigma;
    }
    let m: f64 = g.mass.iter().sum();
    let mean: Vector3<f64> = g.vel.iter().zip(&g.mass).map(|(v, &mi)| v * mi).sum::<Vector3<f64>>() / m;
    for v in g.vel.iter_mut() {
        *v -= mean;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn placement_has_no_overlap_stays_inside_and_is_seeded() {
        let g = random_placement(2000, 0.05, 0.3, [0.0; 3], [1.0, 1.0, 0.5], 1000.0, 7).unwrap();
        for i in 0..g.len() {
            for a in 0..3 {
                assert!(g.pos[i][a] - g.radius[i] >= 0.0);
            }
            assert!(g.pos[i].z + g.radius[i] <= 0.5);
            for j in i + 1..g.len() {
                assert!((g.pos[i] - g.pos[j]).norm() >= g.radius[i] + g.radius[j]);
            }
        }
        let again = random_placement(2000, 0.05, 0.3, [0.0; 3], [1.0, 1.0, 0.5], 1000.0, 7).unwrap();
        // A few grains in a box of 1e12 diameters: a handful of cells, not 1e36.
        let sparse = random_placement(3, 1e-6, 0.0, [0.0; 3], [1e6, 1e-5, 1e-5], 1000.0, 7).unwrap();
        assert_eq!(sparse.len(), 3);
        assert_eq!(g, again);
        let other = random_placement(2000, 0.05, 0.3, [0.0; 3], [1.0, 1.0, 0.5], 1000.0, 8).unwrap();
        assert_ne!(g.pos, other.pos);
    }
}
