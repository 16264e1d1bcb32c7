//! The regular triangulation on random, polydisperse, lattice and cospherical input.
//!
//! Expected: every invariant holds (positive orientation, mirrored adjacency, empty orthospheres);
//! on equal weights the cells are exactly those of an independent Delaunay code (TetGen, through
//! `tritet`) for points in general position; the cells of a point set tile its convex hull, so their
//! volumes sum to the hull volume (the box, for lattices) to round-off.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use swell_hpc::tri::Triangulation;

fn random_points(n: usize, seed: u64) -> Vec<[f64; 3]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| [rng.gen(), rng.gen(), rng.gen()]).collect()
}

fn volume_sum(t: &Triangulation) -> f64 {
    t.finite_cells()
        .map(|c| {
            let v = t.cell(c).map(|i| *t.point(i));
            let d = |k: usize, a: usize| v[k][a] - v[0][a];
            let det = d(1, 0) * (d(2, 1) * d(3, 2) - d(2, 2) * d(3, 1)) - d(1, 1) * (d(2, 0) * d(3, 2) - d(2, 2) * d(3, 0))
                + d(1, 2) * (d(2, 0) * d(3, 1) - d(2, 1) * d(3, 0));
            det / 6.0
        })
        .sum()
}

fn assert_valid(t: &Triangulation, what: &str) -> swell_hpc::tri::Invariants {
    let inv = t.check_invariants();
    assert!(inv.ok(), "{what}: {inv:?}");
    inv
}

#[test]
fn same_cells_as_tetgen_on_random_points() {
    for (n, seed) in [(500, 1), (5000, 2)] {
        let pts = random_points(n, seed);
        let t = Triangulation::build(&pts, &vec![0.0; n], 11).unwrap();
        let inv = assert_valid(&t, "random");
        assert_eq!(inv.hidden, 0, "no point is hidden with equal weights");
        let mut tg = tritet::Tetgen::new(n, None, None, None).unwrap();
        for (i, p) in pts.iter().enumerate() {
            tg.set_point(i, 0, p[0], p[1], p[2]).unwrap();
        }
        tg.generate_delaunay(false).unwrap();
        let mut theirs: Vec<[u32; 4]> = (0..tg.out_ncell())
            .map(|c| {
                let mut v = [0u32; 4];
                for (m, x) in v.iter_mut().enumerate() {
                    *x = tg.out_cell_point(c, m) as u32;
                }
                v.sort_unstable();
                v
            })
            .collect();
        theirs.sort_unstable();
        println!("{n} random points: {} cells here, {} cells in TetGen", inv.finite_cells, theirs.len());
        assert_eq!(inv.finite_cells, theirs.len());
        assert_eq!(t.canonical_cells(), theirs, "the cells themselves agree");
    }
}

#[test]
fn polydisperse_weights_hide_points_and_stay_regular() {
    let n = 4000;
    let pts = random_points(n, 3);
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    // Radii up to about one point spacing (n^(-1/3) = 0.063): heavy overlaps, some points hidden.
    let w: Vec<f64> = (0..n).map(|_| rng.gen_range(0.0f64..0.06).powi(2)).collect();
    let t = Triangulation::build(&pts, &w, 5).unwrap();
    let inv = assert_valid(&t, "polydisperse");
    println!("polydisperse: {inv:?}");
    assert!(inv.hidden > 0 && inv.hidden < n / 10, "hidden points: {}", inv.hidden);
    // Insertion order does not change the regular triangulation.
    let t2 = Triangulation::build(&pts, &w, 77).unwrap();
    assert_eq!(t.canonical_cells(), t2.canonical_cells());
    // Hull volume of random points in the unit cube: the cells tile it, whatever the weights.
    let t0 = Triangulation::build(&pts, &vec![0.0; n], 5).unwrap();
    let (v, v0) = (volume_sum(&t), volume_sum(&t0));
    assert!(((v - v0) / v0).abs() < 1e-12, "{v} vs {v0}");
}

fn lattice(kind: &str, m: usize) -> Vec<[f64; 3]> {
    let mut p = Vec::new();
    for i in 0..m {
        for j in 0..m {
            for k in 0..m {
                let b = [i as f64, j as f64, k as f64];
                p.push(b);
                if kind == "fcc" && i + 1 < m && j + 1 < m && k + 1 < m {
                    p.push([b[0] + 0.5, b[1] + 0.5, b[2]]);
                    p.push([b[0] + 0.5, b[1], b[2] + 0.5]);
                    p.push([b[0], b[1] + 0.5, b[2] + 0.5]);
                }
            }
        }
    }
    p
}

#[test]
fn cubic_and_fcc_lattices_triangulate_their_box() {
    for kind in ["cubic", "fcc"] {
        let m = 9;
        let pts = lattice(kind, m);
        for (label, w) in [("equal", 0.0), ("equal radius 0.3", 0.09)] {
            let t = Triangulation::build(&pts, &vec![w; pts.len()], 1).unwrap();
            let inv = assert_valid(&t, kind);
            assert_eq!(inv.hidden, 0, "{kind}: equal weights hide nothing");
            let v = volume_sum(&t);
            let box_v = ((m - 1) as f64).powi(3);
            println!("{kind} lattice ({label}), {} points: {} cells, volume {v}", pts.len(), inv.finite_cells);
            assert!((v - box_v).abs() < 1e-9 * box_v, "{kind}: volume {v} vs {box_v}");
        }
    }
}

#[test]
fn cospherical_and_coplanar_points() {
    // 200 points on one sphere plus its centre, and a 6x6 grid on each face of a cube.
    let mut pts = vec![[0.0, 0.0, 0.0]];
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..200 {
        let (u, v): (f64, f64) = (rng.gen_range(-1.0..1.0), rng.gen_range(0.0..std::f64::consts::TAU));
        let s = (1.0 - u * u).sqrt();
        pts.push([s * v.cos(), s * v.sin(), u]);
    }
    let t = Triangulation::build(&pts, &vec![0.0; pts.len()], 2).unwrap();
    let inv = assert_valid(&t, "sphere");
    assert_eq!(inv.hidden, 0);
    let mut face = Vec::new();
    for a in 0..3 {
        for s in [0.0, 5.0] {
            for i in 0..6 {
                for j in 0..6 {
                    let mut p = [i as f64, j as f64, (i + j) as f64 * 0.0];
                    p[2] = s;
                    p.rotate_right(a);
                    face.push(p);
                }
            }
        }
    }
    face.sort_by(|a, b| a.partial_cmp(b).unwrap());
    face.dedup();
    let t = Triangulation::build(&face, &vec![0.0; face.len()], 3).unwrap();
    assert_valid(&t, "cube faces");
    assert!((volume_sum(&t) - 125.0).abs() < 1e-9);
    // Duplicates: the first copy stays, the second is reported as not a vertex.
    let mut dup = random_points(100, 5);
    dup.push(dup[10]);
    let t = Triangulation::build(&dup, &vec![0.0; dup.len()], 1).unwrap();
    assert_valid(&t, "duplicates");
    assert_eq!(t.num_hidden(), 1);
}

#[test]
fn degenerate_and_bad_input_are_errors() {
    let flat: Vec<[f64; 3]> = (0..10).map(|i| [i as f64, (i * i) as f64, 0.0]).collect();
    assert!(Triangulation::build(&flat, &[0.0; 10], 1).is_err());
    let mut pts = random_points(10, 1);
    pts[3][1] = f64::NAN;
    assert!(Triangulation::build(&pts, &[0.0; 10], 1).is_err());
    assert!(Triangulation::build(&random_points(10, 1), &[0.0; 9], 1).is_err());
}

#[test]
fn moved_points_keep_or_lose_regularity() {
    let n = 2000;
    let pts = random_points(n, 8);
    let w = vec![0.0; n];
    let mut t = Triangulation::build(&pts, &w, 1).unwrap();
    assert_eq!(t.count_non_regular(), 0);
    // A tiny uniform translation keeps every predicate's sign: the topology stays valid.
    let shifted: Vec<[f64; 3]> = pts.iter().map(|p| [p[0] + 0.25, p[1] + 0.125, p[2]]).collect();
    t.update_points(&shifted, &w).unwrap();
    assert_eq!(t.count_non_regular(), 0);
    // Random jitter of a fraction of the spacing breaks some facets.
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let jit: Vec<[f64; 3]> = shifted.iter().map(|p| [p[0] + rng.gen_range(-0.02..0.02), p[1], p[2]]).collect();
    t.update_points(&jit, &w).unwrap();
    let bad = t.count_non_regular();
    println!("jitter 0.02: {bad} non-regular facets");
    assert!(bad > 0);
}
