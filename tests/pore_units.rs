//! The pore-unit assembly against hand computations, conservation of volume, and rank-count
//! independence.
//!
//! Expected physics: four mutually touching equal spheres of radius R span a regular tetrahedron of
//! edge 2R, volume (2R)^3 / (6 sqrt 2), solid angle 3 acos(1/3) - pi at each vertex, so the void is
//! V_tet - 4 Omega R^3 / 3; three touching equal spheres leave a throat of inscribed radius
//! (2 / sqrt 3 - 1) R; the cells tile the box exactly, so the void volumes sum to the box volume
//! minus the union of the spheres inside it (pairwise lenses, caps beyond the walls); and the
//! assembly built on two ranks is the one built on one rank.

mod common;

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::f64::consts::PI;
use swell_hpc::case::{PoresSection, WallCells};
use swell_hpc::par::slab::Slabs;
use swell_hpc::par::Comm;
use swell_hpc::pore::cells::GrainPoint;
use swell_hpc::pore::{self, geom, rates};
use common::{packing, write_packing};

#[test]
fn four_touching_spheres_hand_computation() {
    let r = 1.0e-4;
    let a = 2.0 * r;
    let x = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(a, 0.0, 0.0),
        Vector3::new(0.5 * a, 0.75f64.sqrt() * a, 0.0),
        Vector3::new(0.5 * a, a / (2.0 * 3f64.sqrt()), (2.0f64 / 3.0).sqrt() * a),
    ];
    let v_tet = geom::tet_volume_signed(&x[0], &x[1], &x[2], &x[3]).abs();
    let v_hand = a.powi(3) / (6.0 * 2f64.sqrt());
    assert!((v_tet / v_hand - 1.0).abs() < 1e-13, "{v_tet} vs {v_hand}");
    let om = geom::solid_angles(&x);
    let om_hand = 3.0 * (1.0f64 / 3.0).acos() - PI;
    let sum: f64 = om.iter().sum();
    assert!((sum / (4.0 * om_hand) - 1.0).abs() < 1e-13, "solid angles {sum}");
    let void = rates::cell_void(&x, &[r; 4]);
    let void_hand = v_hand - 4.0 * om_hand * r.powi(3) / 3.0;
    println!("regular cell: V_tet {v_tet:.6e}, sum Omega {sum:.12}, void {void:.6e} (hand {void_hand:.6e}), porosity {:.5}", void / v_tet);
    assert!((void / void_hand - 1.0).abs() < 1e-12);
    // The void fraction of this cell: 1 - 4 Omega R^3 / (3 V_tet) = 0.2202 (tightest packing cell).
    assert!((void / v_tet - 0.22036).abs() < 1e-4);
    let rt = geom::inscribed_throat_radius(&[x[0], x[1], x[2]], &[r; 3]);
    assert!((rt / ((2.0 / 3f64.sqrt() - 1.0) * r) - 1.0).abs() < 1e-12, "throat {rt}");
}

fn settings() -> PoresSection {
    PoresSection::default()
}

#[test]
fn void_volumes_sum_to_box_minus_union_of_spheres() {
    let p = packing(300, 7);
    let comm = Comm::local();
    let a = pore::build(&p.grains, &p.walls, &Slabs::single(2), &settings(), &comm).unwrap();
    let st = &a.stats;
    let box_v = p.walls.volume();
    let expect = box_v - p.union_in_box;
    println!(
        "cells {}, units {}, throats {}, tet sum / box - 1 = {:.2e}, void {:.9e} vs box - union {:.9e}, rel {:.2e}",
        st.cells,
        st.units,
        st.throats,
        st.tet_volume / box_v - 1.0,
        st.void_volume,
        expect,
        st.void_volume / expect - 1.0
    );
    assert!((st.tet_volume / box_v - 1.0).abs() < 1e-12, "the cells tile the box");
    assert!((st.void_volume / expect - 1.0).abs() < 1e-10, "void {} vs {}", st.void_volume, expect);
    // Volume partition: the units hold all of the void.
    assert!((st.network_void_volume / st.void_volume - 1.0).abs() < 1e-12);
    // The assembly's own cross-checks (docs/method.md §6.9), which stop a run beyond 1e-9, sit at
    // round-off, and its solid from the grains is the test's union.
    let c = &a.checks;
    println!("cross-checks: largest difference {:.1e} of the box; solid {:.9e} vs the test's union {:.9e}", c.max_difference(), c.solid_volume, p.union_in_box);
    assert!(c.max_difference() < 1e-14, "{c:?}");
    assert!((c.solid_volume / p.union_in_box - 1.0).abs() < 1e-12);
    let unit_sum: f64 = a.units.iter().map(|u| u.volume).sum();
    assert!((unit_sum / st.void_volume - 1.0).abs() < 1e-12);
    // Every unit has at least 4 throats by definition and at most the cap in cells (+ one round).
    assert!(a.units.iter().all(|u| u.n >= 4 && u.cells >= 1));
    assert!(a.throats.iter().all(|t| t.units[0] < t.units[1] && t.radius >= 0.0));
    // Excluding the wall cells (the reference code's choice) loses the void next to the walls.
    let ex = PoresSection { walls: WallCells::Excluded, ..settings() };
    let b = pore::build(&p.grains, &p.walls, &Slabs::single(2), &ex, &comm).unwrap();
    let lost = 1.0 - b.stats.network_void_volume / st.void_volume;
    println!("excluding wall cells drops {:.1} % of the void", 100.0 * lost);
    assert!(lost > 0.1 && lost < 0.9);
}

#[test]
fn merging_does_not_depend_on_cell_order_and_hardly_on_grain_numbering() {
    use rand::seq::SliceRandom;
    let p = packing(250, 11);
    let comm = Comm::local();
    let a = pore::build(&p.grains, &p.walls, &Slabs::single(2), &settings(), &comm).unwrap();
    // The same cells handed over in any order give exactly the same units and throats.
    let mut recs = a.owned_cells.clone();
    recs.shuffle(&mut ChaCha8Rng::seed_from_u64(3));
    let nb = pore::Network::build(recs, &p.walls, a.ids, &settings());
    assert_eq!(a.owned_cell_units, nb.unit_of);
    let (units_b, throats_b, _) = nb.units_and_throats(a.ids, &settings());
    assert_eq!(a.units, units_b);
    assert_eq!(a.throats, throats_b);
    // Renumbering the grains changes only the order of floating-point operations (canonical vertex
    // order follows the ids), so a merge decision can flip only at a tie to round-off.
    let n = p.grains.len() as u64;
    let rev: Vec<GrainPoint> = p.grains.iter().rev().map(|g| GrainPoint { id: n - 1 - g.id, ..*g }).collect();
    let b = pore::build(&rev, &p.walls, &Slabs::single(2), &settings(), &comm).unwrap();
    let key = |u: &pore::PoreUnit| (u.cells, u.n, (u.volume * 1e22).round() as u64);
    let mut va: Vec<_> = a.units.iter().map(key).collect();
    let mut vc: Vec<_> = b.units.iter().map(key).collect();
    va.sort_unstable();
    vc.sort_unstable();
    let same = va.iter().filter(|x| vc.binary_search(x).is_ok()).count();
    println!("after renumbering the grains: {} of {} units identical, {} vs {} units", same, va.len(), va.len(), vc.len());
    assert!(same as f64 >= 0.98 * va.len() as f64);
    assert!((b.stats.void_volume / a.stats.void_volume - 1.0).abs() < 1e-12);
}

fn read_pores(h5: &std::path::Path) -> Vec<(String, Vec<f64>)> {
    let f = hdf5::File::open(h5).unwrap();
    let g = f.group("pores").unwrap();
    let mut names = g.member_names().unwrap();
    names.sort();
    names.into_iter().map(|n| {
        let ds = g.dataset(&n).unwrap();
        // Counts and ids are integers in the file; compare them as numbers.
        let v = swell_hpc::post::run::read_f64(&ds).unwrap();
        (n, v)
    }).collect()
}

#[test]
fn two_ranks_build_the_same_assembly_as_one() {
    let dir = tempfile::tempdir().unwrap();
    let p = packing(400, 5);
    let pk = dir.path().join("packing.txt");
    write_packing(&pk, &p);
    let case = common::rigid_case(dir.path(), "pores", &pk, "write_mesh = true\nhalo_diameters = 3", "");
    let o1 = dir.path().join("one");
    let o2 = dir.path().join("two");
    let (ok, _, err) = common::run_bin(&[case.to_str().unwrap(), "--out", o1.to_str().unwrap()]);
    assert!(ok, "{err}");
    let Some((ok, _, err)) = common::mpirun(2, &[case.to_str().unwrap(), "--out", o2.to_str().unwrap()]) else {
        eprintln!("mpirun not found: skipped");
        return;
    };
    assert!(ok, "{err}");
    let s1: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(o1.join("summary.json")).unwrap()).unwrap();
    let s2: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(o2.join("summary.json")).unwrap()).unwrap();
    assert_eq!(s2["ranks"], 2);
    for k in ["cells", "pore_units", "throats", "merged_units", "merge_rounds", "capped_throats", "void_volume_m3", "network_void_volume_m3", "throat_radius_m_quantiles", "unit_n_quantiles"] {
        assert_eq!(s1[k], s2[k], "{k}");
    }
    println!("1 and 2 ranks: {} cells, {} units, {} throats", s1["cells"], s1["pore_units"], s1["throats"]);
    let (a, b) = (read_pores(&o1.join("pores.h5")), read_pores(&o2.join("pores.h5")));
    assert_eq!(a.len(), b.len());
    for ((na, va), (nb, vb)) in a.iter().zip(&b) {
        assert_eq!(na, nb);
        assert_eq!(va.len(), vb.len(), "{na}");
        // Same bits: every value is computed from the same inputs in the same order on both runs.
        let diff = va.iter().zip(vb).filter(|(x, y)| x.to_bits() != y.to_bits()).count();
        assert_eq!(diff, 0, "{na}: {diff} values differ");
    }
    let xmf = std::fs::read_to_string(o2.join("pores.xmf")).unwrap();
    assert!(xmf.contains("pore_units") && xmf.contains("Tetrahedron"));
}

/// The kept topology serves moved grains while it stays regular: an update with the grains where
/// they were changes nothing. After a motion of 1e-6 radius the exact test finds facets that are no
/// longer regular, but only by ties (violations ~1e-14 of the cell size squared: the wall
/// construction makes coplanar quadruples, a grain, its wall projection and a neighbour with its
/// projection, whose symbolic tie-break a motion of a hair can flip); within the tolerance the
/// update keeps the cells, and the units it computes hold the same total void as a fresh build
/// (1e-12), unit by unit for nearly all of them. With the exact criterion the same motion asks for
/// a rebuild; a motion of 5 % of a radius makes facets clearly non-regular or turns cells over.
#[test]
fn geometry_update_keeps_the_topology_while_it_is_regular() {
    let p = packing(300, 7);
    let comm = Comm::local();
    let slabs = Slabs::single(2);
    let s = PoresSection { halo_diameters: 3.0, ..settings() };
    let mut st = pore::PoreState::build(&p.grains, &p.walls, &slabs, &s, &comm).unwrap();
    let before = st.assembly.clone();
    assert_eq!(st.update_geometry(&p.grains, &p.walls, &comm).unwrap(), None);
    assert_eq!(st.assembly.units, before.units);
    assert_eq!(st.assembly.throats, before.throats);
    let shake = |amp: f64, seed: u64| -> Vec<GrainPoint> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        p.grains.iter().map(|g| GrainPoint { pos: g.pos.map(|x| x + amp * g.radius * (2.0 * rng.gen::<f64>() - 1.0)), ..*g }).collect()
    };
    let moved = shake(1e-6, 9);
    assert_eq!(st.update_geometry(&moved, &p.walls, &comm).unwrap(), None, "ties only: the topology is kept");
    let ties = st.last_staleness;
    println!("1e-6 R motion: {} ties kept, largest violation {:.1e}", ties.non_regular, ties.max_violation);
    assert!(ties.non_regular > 0 && ties.max_violation < 1e-12, "{ties:?}");
    let fresh = pore::PoreState::build(&moved, &p.walls, &slabs, &s, &comm).unwrap();
    let total = |a: &pore::Assembly| a.units.iter().map(|u| u.volume).sum::<f64>();
    assert!((total(&st.assembly) / total(&fresh.assembly) - 1.0).abs() < 1e-12);
    let same = st.assembly.units.iter().filter(|u| {
        fresh.assembly.units.iter().any(|f| f.cells == u.cells && f.n == u.n && (f.volume - u.volume).abs() <= 1e-9 * u.volume.abs())
    });
    let share = same.count() as f64 / st.assembly.units.len() as f64;
    println!("units matching a fresh build: {:.1} %", 100.0 * share);
    assert!(share > 0.95);
    let exact = PoresSection { regularity_tolerance: 0.0, ..s.clone() };
    let mut strict = pore::PoreState::build(&p.grains, &p.walls, &slabs, &exact, &comm).unwrap();
    assert!(matches!(strict.update_geometry(&moved, &p.walls, &comm).unwrap(), Some(pore::Stale::NonRegular(_))));
    let kept = st.assembly.clone();
    match st.update_geometry(&shake(0.05, 10), &p.walls, &comm).unwrap() {
        Some(why @ (pore::Stale::Inverted(_) | pore::Stale::NonRegular(_))) => println!("a motion of 5 % of a radius: {why:?}"),
        other => panic!("expected a stale topology, got {other:?}"),
    }
    assert_eq!(st.assembly.units, kept.units, "a stale update leaves the assembly as it was");
}
