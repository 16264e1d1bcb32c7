//! Benchmark of the triangulation and the full pore-unit assembly on one rank.
//!
//!   cargo run --release --example bench_pores -- out/dry-packing/packing.txt [REPEAT]
//!   cargo run --release --example bench_pores -- --grid 300000 [REPEAT]
//!   cargo run --release --example bench_pores -- --grid 300000 --write PATH   (only writes the packing)
//!
//! Prints, per stage, the median wall time over REPEAT runs (default 5) and points per second. The
//! grid packing is a jittered cubic arrangement of equal grains (radius 0.45 of the spacing) in a
//! box with walls, porosity about 0.62; it exists to measure scaling, not to be a physical packing.

use rand::{Rng, SeedableRng};
use std::time::Instant;
use swell_hpc::case::PoresSection;
use swell_hpc::par::slab::Slabs;
use swell_hpc::par::Comm;
use swell_hpc::pore::cells::GrainPoint;
use swell_hpc::tri::Triangulation;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (grains, walls) = if args.first().map(String::as_str) == Some("--grid") {
        let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(300_000);
        let m = (n as f64).cbrt().round() as usize;
        let h = 460e-6;
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut g = Vec::new();
        for i in 0..m {
            for j in 0..m {
                for k in 0..m {
                    let p = [i, j, k].map(|a| (a as f64 + 0.5) * h + rng.gen_range(-0.05..0.05) * h);
                    g.push(GrainPoint { id: g.len() as u64, pos: p, radius: 0.45 * h });
                }
            }
        }
        let l = m as f64 * h;
        (g, [0.0, l, 0.0, l, 0.0, l])
    } else {
        let path = args.first().map(String::as_str).unwrap_or("out/dry-packing/packing.txt");
        let p = swell_hpc::io::packing_txt::read(std::path::Path::new(path)).expect("read packing");
        let (lo, hi) = p.bounds.expect("the packing file has a `# box` line");
        let walls = [lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]];
        let g: Vec<GrainPoint> =
            p.pos.iter().zip(&p.radius).enumerate().map(|(i, (x, &r))| GrainPoint { id: i as u64, pos: [x.x, x.y, x.z], radius: r }).collect();
        (g, walls)
    };
    if let Some(i) = args.iter().position(|a| a == "--write") {
        let path = std::path::Path::new(&args[i + 1]);
        let pos: Vec<nalgebra::Vector3<f64>> = grains.iter().map(|g| nalgebra::Vector3::new(g.pos[0], g.pos[1], g.pos[2])).collect();
        let radius: Vec<f64> = grains.iter().map(|g| g.radius).collect();
        let bounds = ([walls[0], walls[2], walls[4]], [walls[1], walls[3], walls[5]]);
        swell_hpc::io::packing_txt::write(path, &pos, &radius, bounds).expect("write packing");
        println!("wrote {} grains to {}", grains.len(), path.display());
        return;
    }
    let repeat: usize = args.iter().rev().find_map(|s| s.parse().ok()).filter(|&r: &usize| r < 1000).unwrap_or(5);
    let n = grains.len();
    let pts: Vec<[f64; 3]> = grains.iter().map(|g| g.pos).collect();
    let w: Vec<f64> = grains.iter().map(|g| g.radius * g.radius).collect();
    let comm = Comm::local();
    let s = PoresSection::default();
    let (mut t_tri, mut t_full, mut t_walls_tri, mut t_geom, mut t_merge) = (vec![], vec![], vec![], vec![], vec![]);
    let mut cells = 0;
    let mut units = 0;
    for _ in 0..repeat {
        let t = Instant::now();
        let tri = Triangulation::build(&pts, &w, 1).unwrap();
        t_tri.push(t.elapsed().as_secs_f64());
        cells = tri.finite_cells().count();
        let t = Instant::now();
        let a = swell_hpc::pore::build(&grains, &swell_hpc::dem::WallPlanes(walls), &Slabs::single(2), &s, &comm).unwrap();
        t_full.push(t.elapsed().as_secs_f64());
        t_walls_tri.push(a.local.triangulation_s);
        t_geom.push(a.local.geometry_s);
        t_merge.push(a.stats.merge_s);
        units = a.total_units;
    }
    let (a, b, c, d, e) = (median(t_tri), median(t_full), median(t_walls_tri), median(t_geom), median(t_merge));
    println!("grains {n}, repeats {repeat}: grains-only triangulation {cells} cells");
    println!("  triangulation (grains only)        {:9.4} s  {:10.3e} points/s", a, n as f64 / a);
    println!("  triangulation (grains + walls)     {:9.4} s", c);
    println!("  cell and facet geometry            {:9.4} s", d);
    println!("  merge into {units} pore units        {:9.4} s", e);
    println!("  full assembly                      {:9.4} s  {:10.3e} grains/s", b, n as f64 / b);
    println!("RESULT {{\"grains\": {n}, \"tri_s\": {a}, \"tri_walls_s\": {c}, \"geometry_s\": {d}, \"merge_s\": {e}, \"assembly_s\": {b}, \"units\": {units}}}");
}
