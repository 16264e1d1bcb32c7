//! Fluid forces on the grains (issue 14, `swell_hpc::flow::forces`, docs/method.md §12).
//!
//! Expected: in a uniform pressure every grain feels no net force (to round-off) and each wall
//! feels the pressure times its area, outwards; in a saturated permeameter the forces on the
//! grains and the side walls balance the pressure drop times the section (to round-off), with the
//! same forces on 1 and 2 ranks (to the solver's tolerance); in a coupled swelling bed the forces
//! act on the grains and are the same on 1 and 2 ranks; on scene #4 of Table 1 (400 grains of
//! 1 MPa) the suction holds the swelling bed lower and denser than the paper's model does.

mod common;

use common::coupled_bed;
use swell_hpc::case::PoresSection;
use swell_hpc::flow::forces::{self, FluidTotals};
use swell_hpc::par::slab::Slabs;
use swell_hpc::par::Comm;
use swell_hpc::pore::PoreState;

#[test]
fn uniform_pressure_pushes_no_grain_and_every_wall_by_p_times_its_area() {
    let p = common::packing(400, 21);
    let comm = Comm::local();
    let st = PoreState::build(&p.grains, &p.walls, &Slabs::single(2), &PoresSection::default(), &comm).unwrap();
    let pressure = 1234.5;
    let ff = forces::on_cells(st.cells_of_owned_units().map(|(c, u)| (c, u, pressure, false)), &st.points, st.assembly.ids).unwrap();
    assert_eq!(ff.grains.len(), p.grains.len(), "every grain is in some cell");
    let r = p.grains[0].radius;
    // The scale of one facet's force: p R^2.
    let scale = pressure * r * r;
    let worst = ff.grains.iter().map(|(_, f)| (0..3).map(|a| (f[a] + f[3 + a]).abs()).fold(0.0, f64::max)).fold(0.0, f64::max);
    println!("uniform pressure: largest net force component on a grain {worst:.3e} N, against p R^2 = {scale:.3e} N");
    assert!(worst < 1e-12 * scale, "a grain in a uniform pressure feels {worst:e} N");
    // Each wall: p times its area, along its outward normal.
    let w = &p.walls.0;
    let size = [w[1] - w[0], w[3] - w[2], w[5] - w[4]];
    for (k, f) in ff.walls.iter().enumerate() {
        let axis = k / 2;
        let area = size[(axis + 1) % 3] * size[(axis + 2) % 3];
        let expect = if k % 2 == 0 { -pressure * area } else { pressure * area };
        assert!((f[axis] - expect).abs() < 1e-12 * pressure * area, "wall {k}: {f:?} against {expect}");
        for b in (0..3).filter(|&b| b != axis) {
            assert!(f[b].abs() < 1e-12 * pressure * area, "wall {k}: tangential {f:?}");
        }
    }
    let t = FluidTotals::of(&ff, &comm);
    println!("uniform pressure: grains in total {:?} N, pressure part {:?}", t.grains(), t.grains_pressure);
}

fn vec3(v: &serde_json::Value) -> [f64; 3] {
    let a = v.as_array().unwrap();
    [0, 1, 2].map(|k| a[k].as_f64().unwrap())
}

#[test]
fn permeameter_forces_balance_the_pressure_drop_on_one_and_two_ranks() {
    let dir = tempfile::tempdir().unwrap();
    let p = common::packing(400, 21);
    let pk = dir.path().join("packing.txt");
    common::write_packing(&pk, &p);
    let case = common::rigid_case(
        dir.path(),
        "forces",
        &pk,
        "halo_diameters = 3",
        "[flow]\nfloating = \"exclude\"\nwalls.z_min = { kind = \"water\", pressure = 10.0 }\nwalls.z_max = { kind = \"water\", pressure = 0.0 }\n\
         solver = { tolerance = 1e-13 }\n[forces]\nfluid = true\n",
    );
    let (o1, o2) = (dir.path().join("one"), dir.path().join("two"));
    coupled_bed::run(&case, &o1);
    let Some((ok, _, err)) = common::mpirun(2, &[case.to_str().unwrap(), "--out", o2.to_str().unwrap()]) else {
        println!("mpirun not available: skipping the 2-rank run");
        return;
    };
    assert!(ok, "{err}");
    let (s1, s2) = (coupled_bed::summary(&o1), coupled_bed::summary(&o2));
    let mut grains = Vec::new();
    for s in [&s1, &s2] {
        let bal = s["fluid_force_balance_n"].as_array().unwrap();
        let rel = s["fluid_force_balance_rel"].as_f64().unwrap();
        let g = vec3(&s["fluid_force_on_grains_n"]);
        let (pres, drag) = (vec3(&s["fluid_pressure_force_on_grains_n"]), vec3(&s["fluid_drag_on_grains_n"]));
        println!(
            "permeameter on {} rank(s): grains + side walls {} N against dP A {} N (rel {rel:.2e}); grains {g:?} N = pressure {pres:?} + drag {drag:?}",
            s["ranks"], bal[0], bal[1]
        );
        assert!(rel < 1e-10, "the fluid forces do not balance the pressure drop: {rel:e}");
        // The flow pushes the grains along it (from z_min to z_max).
        assert!(g[2] > 0.0 && pres[2] > 0.0 && drag[2] > 0.0);
        grains.push(g);
    }
    let dev = (0..3).map(|a| (grains[0][a] - grains[1][a]).abs()).fold(0.0, f64::max) / grains[0][2].abs();
    println!("1 vs 2 ranks: force on the grains differs by {dev:.2e} of its size");
    assert!(dev < 1e-9);
}

/// The coupled test bed with the fluid forces on, run to `end_time` \[s\]. The suction of the bed
/// (2500 Pa) presses its top layer down with about pc times a grain's section, 250 times the
/// plate's 10 Pa: 10 kPa grains would overlap by most of a radius (docs/method.md §12.5). Stiffer
/// grains keep the contacts in the Hertz range.
fn forces_bed(dir: &std::path::Path, end_time: f64) -> std::path::PathBuf {
    let base = coupled_bed::case(dir, "bed", 1_000_000, 5.0, end_time);
    let text = std::fs::read_to_string(&base).unwrap().replace("young_modulus = 10e3", "young_modulus = 1e6") + "[forces]\nfluid = true\n";
    let case = dir.join("bed-forces.toml");
    std::fs::write(&case, text).unwrap();
    case
}

#[test]
fn coupled_bed_feels_the_suction_and_the_same_forces_on_one_and_two_ranks() {
    let dir = tempfile::tempdir().unwrap();
    // Two coupling intervals (of one DEM step each): the forces of the second come from the state
    // the forces of the first moved. They agree to the flow solver's tolerance (4.4e-10 measured:
    // the drag bound is a solve of its own, docs/method.md §12.5).
    // At the third, this bed's runs on 1 and 2 ranks part at a discrete event: an air entry (8
    // against 10 invasions) that the solver's round-off decides either way (docs/method.md §12.5).
    let case = forces_bed(dir.path(), 7.0e-6);
    let (o1, o2) = (dir.path().join("one"), dir.path().join("two"));
    coupled_bed::run(&case, &o1);
    let s1 = coupled_bed::summary(&o1);
    coupled_bed::check_balances(&s1);
    assert_eq!(s1["fluid_forces"], true);
    let g1 = vec3(&s1["fluid_force_on_grains_n"]);
    let walls = s1["fluid_force_on_walls_n"].as_array().unwrap();
    println!("coupled bed, 1 rank: grains {g1:?} N, walls {walls:?}, {} s of fluid forces", s1["fluid_forces_time_s"]);
    assert!(g1.iter().all(|x| x.is_finite()));
    let drag = s1["fluid_drag_interval_ratio_max"].as_f64().unwrap();
    // The drag through the flow (docs/method.md §12.5) makes even this bed's grains overdamped
    // within one DEM step (h c_f / 2m = 14 measured): the implicit drag takes that.
    assert!(drag > 0.0 && drag.is_finite(), "drag ratio {drag}");
    let Some((ok, _, err)) = common::mpirun(2, &[case.to_str().unwrap(), "--out", o2.to_str().unwrap()]) else {
        return;
    };
    assert!(ok, "{err}");
    let s2 = coupled_bed::summary(&o2);
    coupled_bed::check_balances(&s2);
    let g2 = vec3(&s2["fluid_force_on_grains_n"]);
    let scale = g1.iter().chain(&g2).map(|x| x.abs()).fold(0.0, f64::max).max(1e-30);
    let dev = (0..3).map(|a| (g1[a] - g2[a]).abs()).fold(0.0, f64::max) / scale;
    println!("coupled bed: 1 vs 2 ranks differ by {dev:.2e} of the largest component");
    assert!(dev < 1e-9, "{g1:?} vs {g2:?}");
}

#[test]
fn a_bed_that_rebuilds_keeps_its_grains_and_soft_beads_run_on_a_halved_dem_step() {
    // This bed rebuilds its triangulation at nearly every interval. With the remap that keeps void
    // and water per region of changed cells (docs/method.md §10.4) no rebuild makes a squeeze the
    // grains did not, and at 1 MPa no grain moves a radius in an interval over 1 ms; before it, a
    // grain was thrown at the 8th interval.
    let dir = tempfile::tempdir().unwrap();
    let case = forces_bed(dir.path(), 1e-3);
    let out = dir.path().join("out");
    coupled_bed::run(&case, &out);
    let s = coupled_bed::summary(&out);
    coupled_bed::check_balances(&s);
    let moved = s["fluid_displacement_ratio_max"].as_f64().unwrap();
    println!("1 MPa: {} rebuilds, largest displacement {moved:.3e} radii per interval", s["retriangulations"]);
    assert!(s["retriangulations"].as_u64().unwrap() > 5);
    assert!(moved < 1.0, "{moved}");
    // The paper's 10 kPa beads: the menisci's stiffness, bounded over all the modes of the bed
    // (§12.5: the block row sums), needs an interval shorter than one DEM step. With no halving of
    // the DEM step allowed, the run stops with the error that says so and names both keys. (With
    // the per-grain traces it ran on until the suction closed throats, squeezed units answered one
    // interval late with 1e6 Pa, and a grain was thrown or pushed through a wall, §12.6: errors of
    // their own.)
    let soft_text = std::fs::read_to_string(&case).unwrap().replace("young_modulus = 1e6", "young_modulus = 10e3");
    let soft = dir.path().join("soft.toml");
    std::fs::write(&soft, soft_text.replace("fluid = true\n", "fluid = true\ndem_step_halvings = 0\n")).unwrap();
    let (ok, _, err) = common::run_bin(&[soft.to_str().unwrap(), "--out", dir.path().join("soft").to_str().unwrap()]);
    println!("{}", err.lines().last().unwrap_or(""));
    assert!(!ok);
    assert!(
        err.contains("fluid forces:") && err.contains("forces.dem_step_halvings = 0") && err.contains("dem.time_step_safety") && err.contains("§12.5"),
        "{err}"
    );
    // Its summary.json keeps the forces' run maxima up to the stop: the interval bound it broke.
    let s = coupled_bed::summary(&dir.path().join("soft"));
    assert_eq!(s["end"], "error");
    assert_eq!(s["fluid_forces"], true);
    assert!(s["fluid_stiffness_interval_ratio_max"].as_f64().unwrap() > 1.0, "{s}");
    assert_eq!(s["fluid_dem_step_shortened_intervals"], 0);
    // With the default halvings the intervals that need it take a shorter DEM step and keep below
    // the bound, and the soft beads run their millisecond (docs/method.md §12.5).
    std::fs::write(&soft, &soft_text).unwrap();
    let (ok, _, err) = common::run_bin(&[soft.to_str().unwrap(), "--out", dir.path().join("soft-halved").to_str().unwrap()]);
    println!("{}", err.lines().last().unwrap_or(""));
    let s = coupled_bed::summary(&dir.path().join("soft-halved"));
    let get = |k: &str| s[k].as_f64().unwrap();
    println!(
        "10 kPa, halved: {} intervals of {} halved, DEM step down to {:.3e} of {:.3e} s, interval ratio up to {:.3}, largest displacement {:.3e} radii",
        s["fluid_dem_step_shortened_intervals"],
        s["coupled_intervals"],
        get("fluid_dem_step_min_s"),
        get("time_step_s"),
        get("fluid_stiffness_interval_ratio_max"),
        get("fluid_displacement_ratio_max")
    );
    assert!(ok, "{err}");
    coupled_bed::check_balances(&s);
    assert!(s["fluid_dem_step_shortened_intervals"].as_u64().unwrap() > 0, "{s}");
    assert!(get("fluid_dem_step_min_s") < 0.75 * get("time_step_s"), "{s}");
    assert!(get("fluid_stiffness_interval_ratio_max") <= 0.5 * (1.0 + 1e-12), "{s}");
    assert!(get("fluid_displacement_ratio_max") < 1.0, "{s}");
}

#[test]
fn a_run_with_the_forces_restarts_from_its_checkpoint_exactly() {
    // The forces come from the state at each interval's start; the drag's anchor (the grains'
    // mean velocities) is cleared at each scheduled checkpoint, and the checkpoint keeps the last
    // interval's length (the held-unit rule's, docs/method.md §12.5): the restart continues the
    // straight run bit for bit.
    let dir = tempfile::tempdir().unwrap();
    let base = forces_bed(dir.path(), 8e-4);
    let text = std::fs::read_to_string(&base).unwrap() + "[checkpoint]\nsim_interval = 0.0003\nwall_interval_s = 0.0\n";
    let full = dir.path().join("full.toml");
    std::fs::write(&full, &text).unwrap();
    let half = dir.path().join("half.toml");
    std::fs::write(&half, text.replace("end_time = 0.0008", "end_time = 0.0005")).unwrap();
    assert!(text.contains("end_time = 0.0008"), "{text}");
    let straight = dir.path().join("straight");
    coupled_bed::run(&full, &straight);
    let part = dir.path().join("part");
    coupled_bed::run(&half, &part);
    let ckpt = part.join("checkpoint.h5");
    let (ok, _, err) = common::run_bin(&[full.to_str().unwrap(), "--out", part.to_str().unwrap(), "--restart", ckpt.to_str().unwrap()]);
    assert!(ok, "{err}");
    let (s0, s1) = (coupled_bed::summary(&straight), coupled_bed::summary(&part));
    coupled_bed::check_balances(&s1);
    assert!(s1["restarted_from"].is_string());
    assert_eq!(s1["fluid_forces"], true);
    for k in ["final_absorption_ratio", "final_saturation", "bed_height_final_m", "retriangulations", "coupled_intervals", "flow_steps", "fluid_force_on_grains_n"] {
        assert_eq!(s0[k], s1[k], "{k} after the restart");
    }
    let (h0, h1) = (straight.join("bed.h5"), part.join("bed.h5"));
    for name in ["time", "absorption_ratio", "saturation", "bed_height", "fluid_overpressure"] {
        assert_eq!(coupled_bed::series(&h0, name), coupled_bed::series(&h1, name), "coupled_series/{name}");
    }
}

/// `cases/table1/NAME.toml` on a 400-grain dry packing of the protocol of `cases/dry-packing.toml`,
/// as `YOUNG=1e6 jobs/table1.sh` makes them (the box scaled to the count, the plate's mass and
/// load to its section), with beads of 1 MPa in the packing and the scene (a packing made at 10 kPa
/// would spring apart at 1 MPa), the run ended at `end_time` \[s\].
fn stiff_scene(dir: &std::path::Path, name: &str, end_time: f64) -> std::path::PathBuf {
    let pack = dir.join("pack");
    if !pack.join("packing.txt").exists() {
        let side = 0.01 * (400.0f64 / 3000.0).cbrt();
        let text = std::fs::read_to_string(common::root().join("cases/dry-packing.toml")).unwrap();
        let text = text
            .replace("count = 3000", "count = 400")
            .replace("young_modulus = 10e3", "young_modulus = 1e6")
            .replace("size = [0.01, 0.01, 0.01]", &format!("size = [{side}, {side}, {side}]"))
            .replace("dir = \"out/dry-packing\"", &format!("dir = \"{}\"", pack.display()));
        let case = dir.join("pack.toml");
        std::fs::write(&case, text).unwrap();
        let (ok, _, err) = common::run_bin(&[case.to_str().unwrap()]);
        assert!(ok, "{err}");
    }
    let f = (400.0f64 / 3000.0).powf(2.0 / 3.0);
    let text = std::fs::read_to_string(common::root().join(format!("cases/table1/{name}.toml"))).unwrap();
    let edits = [
        ("count = 3000", "count = 400".to_string()),
        ("young_modulus = 10e3", "young_modulus = 1e6".to_string()),
        ("end_time = 20.0", format!("end_time = {end_time:e}")),
        ("../../out/dry-packing/packing.txt", pack.join("packing.txt").display().to_string()),
        ("mass = 2e-5, load = 3.875e-4", format!("mass = {:e}, load = {:e}", 2e-5 * f, 3.875e-4 * f)),
    ];
    let text = edits.iter().fold(text, |t, (from, to)| {
        assert!(t.contains(from), "cases/table1/{name}.toml has no `{from}`");
        t.replace(from, to)
    });
    let case = dir.join(format!("{name}.toml"));
    std::fs::write(&case, text).unwrap();
    case
}

#[test]
fn the_suction_pulls_scene_4_together() {
    // Scene #4 of Table 1 on 400 grains of 1 MPa (docs/results.md, the comparison with and
    // without the forces): over its first 2 ms, with the forces on, the suction of the pore
    // water (2500 Pa) holds the swelling bed lower and denser than the paper's model does, at the
    // same absorbed water (0.16 g/g): -5.1 % measured. Over the whole scene the bed stands up to
    // 12 % lower (docs/results.md).
    let dir = tempfile::tempdir().unwrap();
    let mut figures = Vec::new();
    for name in ["run4", "run4-forces"] {
        let case = stiff_scene(dir.path(), name, 2e-3);
        let out = dir.path().join(name);
        coupled_bed::run(&case, &out);
        let s = coupled_bed::summary(&out);
        coupled_bed::check_balances(&s);
        assert_eq!(s["fluid_forces"], name.ends_with("forces"));
        let get = |k: &str| s[k].as_f64().unwrap();
        figures.push([get("final_absorption_ratio"), get("bed_height_final_m"), get("porosity_final")]);
    }
    let [[q0, h0, n0], [q, h, n]] = [figures[0], figures[1]];
    println!("scene #4 at 1 MPa, 2 ms, without / with the forces: absorption {q0:.4} / {q:.4} g/g, bed {h0:.4e} / {h:.4e} m ({:+.2} %), porosity {n0:.4} / {n:.4}", 100.0 * (h - h0) / h0);
    assert!((q - q0).abs() < 0.02 * q0, "absorption {q} against {q0}");
    assert!(h < 0.99 * h0, "bed with the forces {h} m, without {h0} m");
    assert!(n < n0 - 0.005, "porosity with the forces {n}, without {n0}");
    // The same scene with the forces on 2 ranks, through its flow snapshots: with the series rows
    // written by rank 0 alone, this run stopped at 1.64 ms in HDF5 (H5Gcreate2: MPI_Bcast failed,
    // MPI_ERR_TRUNCATE) at the group of its second snapshot (docs/results.md, "1 and 2 ranks").
    // The ranks part at an air entry (round-off), so the figures agree to 1e-2 only.
    let case = dir.path().join("run4-forces.toml");
    let out = dir.path().join("run4-forces-2");
    let Some((ok, _, err)) = common::mpirun(2, &[case.to_str().unwrap(), "--out", out.to_str().unwrap()]) else {
        return;
    };
    assert!(ok, "{err}");
    let s = coupled_bed::summary(&out);
    coupled_bed::check_balances(&s);
    let get = |k: &str| s[k].as_f64().unwrap();
    let (q2, h2) = (get("final_absorption_ratio"), get("bed_height_final_m"));
    println!("2 ranks: absorption {q2:.4} g/g, bed {h2:.4e} m");
    assert!((q2 - q).abs() < 1e-2 * q && (h2 - h).abs() < 1e-2 * h, "2 ranks: {q2}, {h2} against {q}, {h}");
    let file = hdf5::File::open(out.join("run4-forces.h5")).unwrap();
    let snaps = file.group("flow_snapshots").unwrap().member_names().unwrap().len();
    assert!(snaps >= 2, "{snaps} flow snapshots");
}

/// One grain in free space under an external force F with the drag coefficient c, stepped with
/// c dt / m from 1e-2 (inertial) to 1e4 (overdamped): the implicit drag takes it to the terminal
/// velocity F / c without overshoot, where an explicit drag would diverge beyond c dt / m = 2.
#[test]
fn implicit_drag_reaches_the_terminal_velocity_at_any_step() {
    use common::*;
    use nalgebra::Vector3;
    use rustc_hash::FxHashMap;
    use swell_hpc::dem::{ExternalForce, Grains};
    for a in [1e-2, 1.0, 10.0, 1e4] {
        let mut g = Grains::default();
        g.push(0, Vector3::new(0.0, 0.0, 0.5), R, RHO, 0);
        let mut w = World::new(g, open_walls(), params(sap(0.1), swell_hpc::case::DampingSpec::None, 0.2, Vector3::zeros()));
        let (m, dt) = (w.g.mass[0], w.p.dt);
        let c = a * m / dt;
        let f = Vector3::new(0.0, 0.0, -1e-4);
        let set = |pipe: &mut swell_hpc::dem::DemPipeline, f: Vector3<f64>| {
            pipe.set_external_forces(Some(FxHashMap::from_iter([(0u64, ExternalForce { force: f, drag: c })])))
        };
        set(&mut w.pipe, f);
        let n = (20.0 * (1.0 + 1.0 / a)).ceil() as usize * 10;
        let mut v_max = 0.0f64;
        for _ in 0..n {
            w.step();
            v_max = v_max.max(w.g.vel[0].norm());
        }
        let terminal = f.z / c;
        let v = w.g.vel[0].z;
        println!("c dt / m = {a:e}: v {v:.6e} m/s after {n} steps, terminal {terminal:.6e}, largest |v| {v_max:.6e}");
        assert!((v / terminal - 1.0).abs() < 1e-6, "{v} against {terminal}");
        assert!(v_max <= terminal.abs() * (1.0 + 1e-12), "overshoot {v_max}");
        // New forces take effect in the next step's first half kick: overdamped, the grain turns
        // round within that step.
        set(&mut w.pipe, -f);
        w.step();
        if a >= 1e4 {
            assert!((w.g.vel[0].z / -terminal - 1.0).abs() < 1e-3, "{} after the swap", w.g.vel[0].z);
        }
    }
}
