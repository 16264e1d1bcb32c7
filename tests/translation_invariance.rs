//! Translation invariance of the pore-unit assembly and the saturated flow, and the cross-checks
//! that stop a run whose geometry is nonsense.
//!
//! Expected: the assembly computes in coordinates relative to the box (docs/method.md §3.7), and
//! that shift is exact, so a packing moved by 1e3, 1e6 or -1e6 m gives the very same cells, units,
//! throats, porosities and permeability as at the origin, bit for bit, when the move itself is exact
//! on the input (coordinates on a grid of 2^-32 m, which stay representable below 2^20 m). Moved by
//! an amount that rounds its coordinates (1e6 m plus a third of a metre: a rounding of up to
//! 5.8e-11 m, 6e-7 of a radius), the result is that of the rounded packing: the same cells,
//! porosities to about the rounding relative to the box, and units that differ only where a
//! merge decision lies within that rounding of its threshold. Before the frame, the weights R^2 = 1e-8
//! m^2 vanished against |x|^2 = 1e12 m^2 in the lifted power test and the triangulation of the
//! packing at 1e6 m was that of other points. The cross-checks (docs/method.md §6.9) pass on these
//! packings with the differences at round-off (below 1e-14 of the box volume), and a grain outside
//! the box, whose cells no longer tile the box, is an error naming the check.

mod common;

use common::{packing, write_packing, Packing};
use swell_hpc::case::PoresSection;
use swell_hpc::par::slab::Slabs;
use swell_hpc::par::Comm;
use swell_hpc::pore::{self, cells::GrainPoint};

/// Grid spacing of the quantised packings [m]: 2^-32 m, a multiple of ulp(x) for |x| < 2^20 m.
const GRID: f64 = 1.0 / 4294967296.0;

fn on_grid(x: f64) -> f64 {
    (x / GRID).round() * GRID
}

/// `p` with its centres and walls on the grid (radii untouched).
fn quantised(p: &Packing) -> Packing {
    Packing {
        grains: p.grains.iter().map(|g| GrainPoint { pos: g.pos.map(on_grid), ..*g }).collect(),
        walls: swell_hpc::dem::WallPlanes(p.walls.0.map(on_grid)),
        union_in_box: p.union_in_box,
    }
}

/// `p` moved by `t` on every axis; with `exact`, asserts that the move rounds nothing.
fn moved(p: &Packing, t: f64, exact: bool) -> Packing {
    let shift = |x: f64| {
        let y = x + t;
        if exact {
            assert_eq!(y - t, x, "the move by {t} must be exact on {x}");
        }
        y
    };
    Packing {
        grains: p.grains.iter().map(|g| GrainPoint { pos: g.pos.map(shift), ..*g }).collect(),
        walls: swell_hpc::dem::WallPlanes(p.walls.0.map(shift)),
        union_in_box: p.union_in_box,
    }
}

fn settings() -> PoresSection {
    PoresSection { halo_diameters: 3.0, ..PoresSection::default() }
}

const MOVES: [f64; 3] = [1e3, 1e6, -1e6];

#[test]
fn an_exactly_moved_packing_gives_the_same_assembly_bit_for_bit() {
    let comm = Comm::local();
    let base = quantised(&packing(300, 7));
    let a0 = pore::build(&base.grains, &base.walls, &Slabs::single(2), &settings(), &comm).unwrap();
    let c0 = a0.checks;
    println!(
        "origin: {} cells, {} units, {} throats; porosity {:.15} from the cells, {:.15} from the grains; cross-checks within {:.1e} of the box",
        a0.total_cells,
        a0.total_units,
        a0.total_throats,
        c0.porosity_from_cells(),
        c0.porosity_from_grains(),
        c0.max_difference()
    );
    assert_eq!(a0.origin, [0.0; 3]);
    assert!(c0.max_difference() < 1e-14, "{c0:?}");
    for t in MOVES {
        let p = moved(&base, t, true);
        let a = pore::build(&p.grains, &p.walls, &Slabs::single(2), &settings(), &comm).unwrap();
        assert_eq!(a.origin, [t; 3], "the frame sits at the moved box's corner");
        assert_eq!((a.total_cells, a.total_units, a.total_throats), (a0.total_cells, a0.total_units, a0.total_throats), "t = {t}");
        // The frame's coordinates are those of the packing at the origin, so everything is equal.
        assert_eq!(a.units, a0.units, "t = {t}");
        assert_eq!(a.throats, a0.throats, "t = {t}");
        assert_eq!(a.owned_cells, a0.owned_cells, "t = {t}");
        assert_eq!(a.checks, a0.checks, "t = {t}");
        assert_eq!(a.owned_cell_units, a0.owned_cell_units);
        let (n, n0) = (&a.stats, &a0.stats);
        assert_eq!((n.void_volume, n.tet_volume, n.box_volume), (n0.void_volume, n0.tet_volume, n0.box_volume));
        // In user coordinates the unit positions are the moved ones, to the rounding of the move.
        let f = pore::Frame { origin: a.origin };
        for (u, u0) in a.units.iter().zip(&a0.units) {
            let (x, x0) = (f.to_user(&u.position), u0.position);
            for k in 0..3 {
                assert!((x[k] - (x0[k] + t)).abs() <= 2.0 * f64::EPSILON * t.abs(), "{x:?} vs {x0:?} + {t}");
            }
        }
        println!("moved by {t:e} m: identical ({} cells, {} units)", a.total_cells, a.total_units);
    }
}

#[test]
fn an_inexact_move_agrees_to_the_rounding_of_the_input() {
    let comm = Comm::local();
    let base = packing(300, 7);
    let a0 = pore::build(&base.grains, &base.walls, &Slabs::single(2), &settings(), &comm).unwrap();
    let t = 1e6 + 1.0 / 3.0;
    let p = moved(&base, t, false);
    let a = pore::build(&p.grains, &p.walls, &Slabs::single(2), &settings(), &comm).unwrap();
    let (c, c0) = (a.checks, a0.checks);
    let rel = |x: f64, y: f64| (x / y - 1.0).abs();
    println!(
        "moved by {t} m (coordinates rounded to 1.2e-10 m): {} vs {} cells, {} vs {} units; porosity from the cells {:.3e}, from the grains {:.3e} relative; box volume {:.3e}",
        a.total_cells,
        a0.total_cells,
        a.total_units,
        a0.total_units,
        rel(c.porosity_from_cells(), c0.porosity_from_cells()),
        rel(c.porosity_from_grains(), c0.porosity_from_grains()),
        rel(c.box_volume, c0.box_volume)
    );
    assert_eq!(a.total_cells, a0.total_cells, "the same topology");
    // The merge is a threshold process: a unit whose merge ratio lies within the input's rounding
    // of a level of the schedule can merge otherwise (5 of 807 units here), as after any other
    // perturbation of the geometry of that size.
    let du = (a.total_units as f64 - a0.total_units as f64).abs();
    assert!(du <= 0.01 * a0.total_units as f64, "{} vs {} units", a.total_units, a0.total_units);
    // The input moved each coordinate by up to 5.8e-11 m: 6e-7 of the smallest radius, 4e-8 of the
    // box; the porosities follow at that order (bounded here with a factor of 10).
    assert!(rel(c.porosity_from_cells(), c0.porosity_from_cells()) < 1e-6);
    assert!(rel(c.porosity_from_grains(), c0.porosity_from_grains()) < 1e-6);
    assert!(c.max_difference() < 1e-14, "the cross-checks hold in the frame: {c:?}");
}

fn summary(dir: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

/// The run's pore units in user coordinates.
fn unit_positions(h5: &std::path::Path) -> Vec<f64> {
    let f = hdf5::File::open(h5).unwrap();
    f.dataset("pores/unit_position").unwrap().read_raw::<f64>().unwrap()
}

#[test]
fn the_run_reports_the_same_cells_porosity_and_permeability_wherever_the_packing_is() {
    let dir = tempfile::tempdir().unwrap();
    let base = quantised(&packing(400, 21));
    let flow = "[flow]\nfloating = \"exclude\"\nwalls.z_min = { kind = \"water\", pressure = 10.0 }\nwalls.z_max = { kind = \"water\", pressure = 0.0 }\nsolver = { tolerance = 1e-13 }";
    let run = |t: f64| {
        let p = moved(&base, t, true);
        let tag = format!("t{}", t as i64);
        let pk = dir.path().join(format!("{tag}.txt"));
        write_packing(&pk, &p);
        let case = common::rigid_case(dir.path(), &tag, &pk, "halo_diameters = 3", flow);
        let out = dir.path().join(format!("out-{tag}"));
        let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", out.to_str().unwrap()]);
        assert!(ok, "t = {t}: {err}");
        (summary(&out), unit_positions(&out.join(format!("{tag}.h5"))))
    };
    let (s0, x0) = run(0.0);
    let k0 = s0["permeability_m2"].as_f64().unwrap();
    println!(
        "origin: {} cells, {} units, porosity {} (DEM) {} (cells) {} (grains), K = {k0:.9e} m^2",
        s0["cells"], s0["pore_units"], s0["porosity"], s0["porosity_from_cells"], s0["porosity_from_grains"]
    );
    for t in MOVES {
        let (s, x) = run(t);
        for key in ["cells", "pore_units", "throats", "merged_units", "porosity_from_cells", "porosity_from_grains", "void_volume_m3", "network_void_volume_m3", "solid_volume_m3", "permeability_m2", "throat_radius_m_quantiles"] {
            assert_eq!(s[key], s0[key], "t = {t}: {key}");
        }
        // The DEM's porosity sums lenses over centre differences in user coordinates: equal to
        // round-off (the differences are exact far away, rounded near the origin).
        let (p, p0) = (s["porosity"].as_f64().unwrap(), s0["porosity"].as_f64().unwrap());
        assert!((p / p0 - 1.0).abs() < 1e-12, "t = {t}: porosity {p} vs {p0}");
        let k = s["permeability_m2"].as_f64().unwrap();
        assert!((k / k0 - 1.0).abs() < 1e-9, "t = {t}: K {k} vs {k0}");
        assert_eq!(s["frame_origin_m"], serde_json::json!([t, t, t]));
        assert_eq!(x.len(), x0.len());
        assert!(x.iter().zip(&x0).all(|(a, b)| (a - (b + t)).abs() <= 2.0 * f64::EPSILON * t.abs()), "unit positions in user coordinates");
        println!("moved by {t:e} m: {} cells, {} units, K = {k:.9e} m^2 (identical)", s["cells"], s["pore_units"]);
    }
}

#[test]
fn a_grain_outside_the_box_fails_the_tiling_check_with_its_message() {
    let comm = Comm::local();
    let mut p = packing(300, 7);
    // Move one grain's centre half a radius beyond the x_max wall: the hull of the points is then
    // larger than the box, and the cells no longer tile it.
    let g = &mut p.grains[17];
    g.pos[0] = p.walls.0[1] + 0.5 * g.radius;
    let e = pore::build(&p.grains, &p.walls, &Slabs::single(2), &settings(), &comm).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("cross-check failed") && e.contains("tetrahedron volumes against the box volume") && e.contains("outside the box"), "{e}");
    // The same packing moved far away fails the same way.
    let far = moved(&p, 1e6, false);
    let e = pore::build(&far.grains, &far.walls, &Slabs::single(2), &settings(), &comm).unwrap_err().to_string();
    assert!(e.contains("tetrahedron volumes against the box volume"), "{e}");
}

#[test]
fn a_grain_larger_than_the_box_fails_the_porosity_range_check() {
    let comm = Comm::local();
    let mut p = packing(300, 7);
    let l = p.walls.extent(0);
    p.grains[3].radius = 2.0 * l;
    let e = pore::build(&p.grains, &p.walls, &Slabs::single(2), &settings(), &comm).unwrap_err().to_string();
    println!("{e}");
    assert!(e.contains("cross-check failed"), "{e}");
}
